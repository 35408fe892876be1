"""The joint laws: the SMC's two demands hold on the rig itself, saturation and guards."""

from __future__ import annotations

import math

import numpy as np
import pytest

from famsim import trajectory as tr
from famsim.control.joint import (
    CONTROLLER_STATE,
    INTEGRAL_ERROR,
    MAX_COMMAND,
    PREVIOUS_EXTENSOR,
    PREVIOUS_FLEXOR,
    JointController,
    JointGains,
    check_joint_gains,
    joint_pid_command,
    joint_smc_command,
)
from famsim.rigs import antagonist as joint
from famsim.rigs.antagonist_file import load_rig
from famsim.rigs.joint_loop import simulate_joint_closed_loop
from famsim.signal import EstimatorSettings

SMC = JointGains(lam=30.0, eta=20.0, phi=2.0, kp=1.0, sum_rate=10.0, pressure_sum=600e3)
PID = JointGains(
    kp=2e5, ki=2e6, kd=1e4, derivative_pole=100.0, sum_gain=1e-4, difference_gain=2e-4, pressure_sum=600e3
)


@pytest.fixture(scope="module")
def p():
    return load_rig("joint-pam-23mm").parameters()._replace(valve_bandwidth=0.0)


def _jerk_and_sum_rate(p, z, u, h=1e-6):
    """``theta_ddd`` [rad/s^3] along the rig's own flow under held commands (central
    difference of its acceleration) and ``d(P_f + P_e)/dt`` [Pa/s]."""
    rate = joint.rhs(0.0, z, u, p)
    ahead = joint.rhs(0.0, z + h * rate, u, p)
    behind = joint.rhs(0.0, z - h * rate, u, p)
    return (ahead[1] - behind[1]) / (2 * h), rate[2] + rate[3]


def test_the_smc_commands_give_the_jerk_and_the_pressure_sum_rate_it_asks_for(p):
    z = np.array([0.1, 0.3, 330e3, 280e3, 0.0, 0.0])
    accel = joint.rhs(0.0, z, (0.0, 0.0), p)[1]
    gains = SMC.to_vector()
    state = np.zeros(CONTROLLER_STATE)
    error, error_rate, error_accel, desired_jerk = 0.002, -0.01, 0.05, 1.5
    u_f, u_e, surface = joint_smc_command(
        state, error, error_rate, error_accel, desired_jerk, z[0], z[1], accel, z[2], z[3], 1e-3, gains, p
    )
    assert abs(u_f) < 10 and abs(u_e) < 10 and u_f * u_e != 0.0
    lam = SMC.lam
    wanted_jerk = (
        desired_jerk
        - 3 * lam * error_accel
        - 3 * lam**2 * error_rate
        - lam**3 * error
        - SMC.eta * abs(surface) * max(-1.0, min(1.0, surface / SMC.phi))
    )
    wanted_sum_rate = -SMC.sum_rate * (z[2] + z[3] - SMC.pressure_sum)
    jerk, sum_rate = _jerk_and_sum_rate(p, z, (u_f, u_e))
    assert jerk == pytest.approx(wanted_jerk, rel=1e-4)
    assert sum_rate == pytest.approx(wanted_sum_rate, rel=1e-6)


def test_the_pid_splits_into_common_and_differential_modes(p):
    state = np.zeros(CONTROLLER_STATE)
    u_f, u_e, _ = joint_pid_command(state, 0.01, 300e3, 300e3, 1e-3, PID.to_vector())
    assert u_f < 0.0 < u_e  # angle too high: less flexor, more extensor
    assert u_f + u_e == pytest.approx(0.0, abs=1e-12)  # co-contraction on target: no common mode
    state = np.zeros(CONTROLLER_STATE)
    u_f, u_e, _ = joint_pid_command(state, 0.0, 200e3, 200e3, 1e-3, PID.to_vector())
    assert u_f == pytest.approx(u_e) and u_f == pytest.approx(PID.sum_gain * 200e3)


def test_integration_stops_while_a_command_sits_at_its_limit_in_the_error_direction(p):
    gains = PID.to_vector()
    state = np.zeros(CONTROLLER_STATE)
    state[PREVIOUS_FLEXOR], state[PREVIOUS_EXTENSOR] = -gains[MAX_COMMAND], gains[MAX_COMMAND]
    joint_pid_command(state, 0.05, 300e3, 300e3, 1e-3, gains)
    assert state[INTEGRAL_ERROR] == 0.0
    joint_pid_command(state, -0.05, 300e3, 300e3, 1e-3, gains)  # the other way unwinds
    assert state[INTEGRAL_ERROR] == pytest.approx(-0.05e-3)


def test_a_non_finite_measurement_gives_zero_volts_not_nan(p):
    controller = JointController("joint-smc", SMC, 1e-3, EstimatorSettings())
    state = controller.init(0.0)
    u_f, u_e, _ = controller.step(state, 0.0, 0.0, math.nan, 300e3, (0.0, 0.0, 0.0, 0.0), p)
    assert u_f == 0.0 and u_e == 0.0


def test_gains_are_checked_with_their_units():
    with pytest.raises(ValueError, match=r"needs the gain 'sum_rate' \[1/s\]"):
        check_joint_gains("joint-smc", SMC.replace(sum_rate=math.nan))
    with pytest.raises(ValueError, match="unknown joint law"):
        check_joint_gains("joint-lqr", SMC)


def test_the_smc_with_exact_states_tracks_a_move_closely_without_chattering(p):
    move = tr.transition(-math.radians(30), math.radians(30), 1.0).then(tr.hold(math.radians(30), 0.5))
    controller = JointController("joint-smc", SMC, 1e-3, EstimatorSettings(exact=True))
    result = simulate_joint_closed_loop(p, controller, move, model=p, dt=1e-4)
    assert result.ok, result.message
    assert np.max(np.abs(result.error)) < math.radians(0.1)
    commands = result.record[:, 5:7]
    assert np.mean(np.abs(commands) >= 10.0) < 0.05
