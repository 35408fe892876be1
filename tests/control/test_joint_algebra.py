"""The joint laws' small pieces by hand: the reaching term through its boundary layer, the
valve side a demand picks, the command limit."""

import math

import numpy as np
import pytest

from famsim.control import joint


def _gains(eta: float, phi: float, reaching: str) -> np.ndarray:
    vector = np.zeros(joint.GAIN_SLOTS)
    vector[joint.ETA], vector[joint.PHI] = eta, phi
    vector[joint.REACHING] = joint.REACHING_FORMS[reaching]
    return vector


@pytest.mark.parametrize(
    "surface, proportional, classical",
    [
        (0.0, 0.0, 0.0),
        (0.1, 2 * 0.1 * 0.25, 2 * 0.25),
        (0.4, 2 * 0.4, 2.0),
        (1.5, 2 * 1.5, 2.0),
        (-0.8, -1.6, -2.0),
    ],
)
def test_the_joint_reaching_term_by_hand(surface, proportional, classical):
    """eta = 2, phi = 0.4: eta |s| sat(s/phi) and eta sat(s/phi)."""
    assert joint._reaching(surface, _gains(2.0, 0.4, "proportional")) == pytest.approx(
        proportional, rel=1e-14
    )
    assert joint._reaching(surface, _gains(2.0, 0.4, "classical")) == pytest.approx(classical, rel=1e-14)


def test_a_demand_is_divided_by_the_gain_of_its_own_valve_side():
    fill, vent = 4.0, 0.5
    for demand in (0.3, 2.0, 1e-9):
        assert joint._per_volt(demand, fill, vent) == pytest.approx(demand / fill, rel=1e-15)
    for demand in (-0.3, -2.0):
        assert joint._per_volt(demand, fill, vent) == pytest.approx(demand / vent, rel=1e-15)
    assert joint._per_volt(0.5, 0.0, vent) == 1e30  # no authority left: saturate towards the demand
    assert joint._per_volt(-0.5, fill, -1.0) == -1e30
    assert math.isnan(joint._per_volt(math.nan, fill, vent))


def test_the_joint_command_limit():
    assert (
        joint._limited(3.0, 2.0) == 2.0
        and joint._limited(-3.0, 2.0) == -2.0
        and joint._limited(1.5, 2.0) == 1.5
    )
    assert joint._limited(math.inf, 2.0) == 0.0 and joint._limited(math.nan, 2.0) == 0.0


def test_the_joint_pid_by_hand_over_two_samples():
    """dP_D = -(Kp e + Ki int(e) + D) with the backward-Euler filtered derivative
    D_k = (D_(k-1) + Kd N (e_k - e_(k-1))) / (1 + N T); u_f, u_e = u_c +- u_d with
    u_d = k_d (dP_D - (P_f - P_e)) and u_c = k_c (Sigma_D - P_f - P_e)."""
    kp, ki, kd, pole, k_sum, k_diff, total, period = 2e5, 2e6, 1e4, 100.0, 1e-4, 2e-4, 600e3, 1e-3
    gains = joint.JointGains(
        kp=kp, ki=ki, kd=kd, derivative_pole=pole, sum_gain=k_sum, difference_gain=k_diff, pressure_sum=total
    ).to_vector()
    state = np.zeros(joint.CONTROLLER_STATE)
    derivative, integral, previous = 0.0, 0.0, 0.0
    for error, flexor, extensor in ((0.01, 320e3, 280e3), (0.013, 310e3, 260e3)):
        u_f, u_e, e = joint.joint_pid_command(state, error, flexor, extensor, period, gains)
        integral += error * period
        derivative = (derivative + kd * pole * (error - previous)) / (1 + pole * period)
        previous = error
        demand = -(kp * error + ki * integral + derivative)
        differential = k_diff * (demand - (flexor - extensor))
        common = k_sum * (total - flexor - extensor)
        assert e == error
        assert u_f == pytest.approx(common + differential, rel=1e-12)
        assert u_e == pytest.approx(common - differential, rel=1e-12)


def test_joint_gains_that_may_be_zero_are_accepted_and_negative_ones_refused():
    pid = joint.JointGains(
        kp=2e5, ki=0.0, kd=0.0, derivative_pole=100.0, sum_gain=1e-4, difference_gain=2e-4, pressure_sum=600e3
    )
    joint.check_joint_gains("joint-pid", pid)  # no integral, no derivative: a P controller
    with pytest.raises(ValueError, match="'ki' of law 'joint-pid' must be positive"):
        joint.check_joint_gains("joint-pid", pid.replace(ki=-1.0))


def test_a_slider_controller_refuses_a_command_limit_of_zero():
    from famsim.control import Controller, Gains

    with pytest.raises(ValueError, match="max_command must be positive"):
        Controller("pid", Gains(kp=1.0, ki=0.0, kd=0.0, derivative_pole=100.0, max_command=0.0), 1e-3)
    Controller("pid", Gains(kp=1.0, ki=0.0, kd=0.0, derivative_pole=100.0, max_command=1e-6), 1e-3)


def test_the_joint_smc_surface_by_hand():
    """s = edd + 3 lam ed + 3 lam^2 e + lam^3 int(e), int(e) = e T after the first sample."""
    from famsim.rigs import antagonist
    from famsim.rigs.antagonist_file import load_rig

    p = load_rig("joint-pam-23mm").parameters()._replace(valve_bandwidth=0.0)
    lam, period = 30.0, 1e-3
    gains = joint.JointGains(
        lam=lam, eta=20.0, phi=2.0, kp=1.0, sum_rate=10.0, pressure_sum=600e3
    ).to_vector()
    z = np.array([0.1, 0.3, 330e3, 280e3, 0.0, 0.0])
    accel = antagonist.rhs(0.0, z, (0.0, 0.0), p)[1]
    for error, error_rate, error_accel in ((0.002, -0.01, 0.05), (-0.004, 0.03, -0.2)):
        state = np.zeros(joint.CONTROLLER_STATE)
        _, _, surface = joint.joint_smc_command(
            state, error, error_rate, error_accel, 1.5, z[0], z[1], accel, z[2], z[3], period, gains, p
        )
        expected = error_accel + 3 * lam * error_rate + 3 * lam**2 * error + lam**3 * error * period
        assert surface == pytest.approx(expected, rel=1e-12)
