"""Each law's algebra at one sample, against the formulas of its module docstring written out
by hand here (not famsim's own helpers): the reaching terms through the boundary layer,
qSMC's surface and command, PISMC's integral of the surface and its sign, PID's first
sample, LIC's residual, anti-windup and the command limit. Exact states, no plant needed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from famsim.control import Controller, Gains, Measurement, base
from famsim.control.controller import controller_step
from famsim.signal import EstimatorSettings

EXACT = EstimatorSettings(exact=True)
NO_LIMIT = 1e9  # [V]
PERIOD = 1e-3  # [s]


def _step(controller, state, time, x, v, a, reference, tension=0.0, tension_rate=0.0):
    """One sample with exact states ``(x, v, a)``: ``(u, s)``."""
    return controller_step(
        controller.code,
        controller.gain_vector(),
        controller.filter_coefficients(),
        state,
        time,
        x,
        0.0,
        tension,
        reference,
        controller.sample_period,
        controller.model_tree(),
        True,
        (x, v, a, tension_rate),
    )


@pytest.mark.parametrize(
    "surface, proportional, classical",
    [  # eta = 3, phi = 0.2: eta |s| sat(s/phi) and eta sat(s/phi), worked by hand
        (0.0, 0.0, 0.0),
        (0.05, 3 * 0.05 * 0.25, 3 * 0.25),
        (0.1, 3 * 0.1 * 0.5, 3 * 0.5),
        (0.2, 3 * 0.2, 3.0),
        (0.7, 3 * 0.7, 3.0),
        (-0.1, -3 * 0.1 * 0.5, -3 * 0.5),
        (-0.5, -3 * 0.5, -3.0),
    ],
)
def test_reaching_terms_by_hand_through_the_boundary_layer(surface, proportional, classical):
    """The knee sits at |s| = phi: a boundary layer of another width moves it."""
    for form, expected in (("proportional", proportional), ("classical", classical)):
        gains = Gains(lam=10.0, eta=3.0, phi=0.2, kp=1.0, reaching=form).to_vector()
        assert base.reaching_term(surface, gains) == pytest.approx(expected, rel=1e-14, abs=1e-300)


def test_the_boundary_layer_is_where_the_reaching_term_stops_growing_faster_than_s():
    """A property, not a value: with the classical form r(s) = eta sat(s/phi), r is linear
    with slope eta/phi inside the layer and flat outside; the knee is found by bisection."""
    for phi in (0.01, 0.05, 0.3):
        gains = Gains(lam=10.0, eta=2.0, phi=phi, kp=1.0, reaching="classical").to_vector()
        low, high = 0.0, 10.0
        for _ in range(80):  # the largest s at which r(s) is still below eta
            middle = 0.5 * (low + high)
            if base.reaching_term(middle, gains) < 2.0:
                low = middle
            else:
                high = middle
        assert low == pytest.approx(phi, rel=1e-9)
        assert base.reaching_term(0.5 * phi, gains) == pytest.approx(1.0, rel=1e-12)


def test_qsmc_surface_and_command_by_hand():
    lam, q, eta, phi, kp = 20.0, 2.0, 10.0, 0.05, 1e-5
    controller = Controller(
        "qsmc", Gains(lam=lam, q=q, eta=eta, phi=phi, kp=kp, max_command=NO_LIMIT), PERIOD, EXACT
    )
    rate = lam**q  # 400 1/s
    rng = np.random.default_rng(3)
    for _ in range(10):
        x, v, a = rng.uniform(0.005, 0.02), rng.uniform(-0.05, 0.05), rng.uniform(-1, 1)
        reference = (
            x + rng.uniform(-1e-3, 1e-3),
            rng.uniform(-0.05, 0.05),
            rng.uniform(-1, 1),
            rng.uniform(-5, 5),
        )
        state = controller.init(Measurement(x))
        u, s = _step(controller, state, 0.0, x, v, a, reference)
        e, ed, edd = x - reference[0], v - reference[1], a - reference[2]
        integral = e * PERIOD  # int(e) after this first sample
        surface = edd + 3 * rate * ed + 3 * rate**2 * e + rate**3 * integral
        reach = eta * abs(surface) * min(1.0, max(-1.0, surface / phi))
        command = kp * (reference[3] - 3 * rate * edd - 3 * rate**2 * ed - rate**3 * e - reach)
        assert s == pytest.approx(surface, rel=1e-12)
        assert u == pytest.approx(command, rel=1e-10)


@pytest.mark.parametrize("ki", [50.0, 1.0])
def test_pismc_subtracts_ki_times_the_integral_of_its_surface(ki):
    """u_PISMC = u_qSMC - Kp Ki int(s): with the same inputs both laws see the same surfaces,
    so the difference is the running sum of s T; a positive surface (too contracted, or
    contracting too fast) makes PISMC vent harder than qSMC, never less."""
    gains = Gains(lam=20.0, q=2.0, eta=10.0, phi=0.05, kp=1e-5, max_command=NO_LIMIT)
    qsmc = Controller("qsmc", gains, PERIOD, EXACT)
    pismc = Controller("pismc", gains.replace(ki=ki), PERIOD, EXACT)
    x, v, a = 0.011, 2e-3, 0.1
    reference = (0.010, 0.0, 0.0, 0.0)
    plain, integral = qsmc.init(Measurement(x)), pismc.init(Measurement(x))
    summed = 0.0
    for k in range(30):
        u_q, s_q = _step(qsmc, plain, k * PERIOD, x, v, a, reference)
        u_p, s_p = _step(pismc, integral, k * PERIOD, x, v, a, reference)
        assert s_p == s_q > 0.0
        summed += s_p * PERIOD
        assert u_p - u_q == pytest.approx(-gains.kp * ki * summed, rel=1e-9)
        assert u_p < u_q
    assert integral[base.INTEGRAL_SURFACE] == pytest.approx(summed, rel=1e-12)


def test_pid_first_sample_has_no_derivative_kick_and_then_differences_the_error():
    """A run that starts 5 mm off the reference: u(0) = -(Kp e0 + Ki e0 T), no Kd N e0 kick;
    then the backward-Euler filtered derivative D1 = Kd N (e1 - e0) / (1 + N T)."""
    kp, ki, kd, pole = 200.0, 50.0, 4.0, 100.0
    controller = Controller(
        "pid", Gains(kp=kp, ki=ki, kd=kd, derivative_pole=pole, max_command=NO_LIMIT), PERIOD, EXACT
    )
    state = controller.init(Measurement(0.010))
    reference = (0.015, 0.0, 0.0, 0.0)
    u0, e0 = _step(controller, state, 0.0, 0.010, 0.0, 0.0, reference)
    assert e0 == pytest.approx(-5e-3)
    assert u0 == pytest.approx(-(kp * e0 + ki * e0 * PERIOD), rel=1e-12)
    u1, e1 = _step(controller, state, PERIOD, 0.0102, 0.0, 0.0, reference)
    derivative = kd * pole * (e1 - e0) / (1 + pole * PERIOD)
    assert u1 == pytest.approx(-(kp * e1 + ki * (e0 + e1) * PERIOD + derivative), rel=1e-12)
    u2, e2 = _step(controller, state, 2 * PERIOD, 0.0102, 0.0, 0.0, reference)
    derivative = derivative / (1 + pole * PERIOD)  # e2 = e1: the filter only decays
    assert u2 == pytest.approx(-(kp * e2 + ki * (e0 + e1 + e2) * PERIOD + derivative), rel=1e-12)


def test_pid_through_the_estimator_starts_without_a_kick_too():
    """The same through Controller.step (the estimator settled at the measurement)."""
    controller = Controller("pid", Gains(kp=0.0, ki=0.0, kd=4.0, derivative_pole=100.0), PERIOD)
    state = controller.init(Measurement(0.010))
    u, _ = controller.step(state, 0.0, Measurement(0.010), (0.015, 0.0, 0.0, 0.0))
    assert u == 0.0


def test_lic_residual_and_command_by_hand():
    kp, me, be, ke, fd = 0.03, 0.5, 1e3, 2e4, 5.0
    controller = Controller(
        "lic",
        Gains(
            kp=kp,
            virtual_mass=me,
            virtual_damping=be,
            virtual_stiffness=ke,
            desired_force=fd,
            max_command=NO_LIMIT,
        ),
        PERIOD,
        EXACT,
    )
    state = controller.init(Measurement(0.01, 0.0, 12.0))
    x, v, a, tension = 0.0105, 0.01, 0.3, 12.0
    reference = (0.010, 0.002, 0.1, 0.0)
    u, residual = _step(controller, state, 0.0, x, v, a, reference, tension=tension)
    force = -tension  # the interaction force on the muscle is minus the load cell's tension
    expected = force - fd - me * (a - 0.1) - be * (v - 0.002) - ke * (x - 0.010)
    assert residual == pytest.approx(expected, rel=1e-12)
    assert u == pytest.approx(kp * expected, rel=1e-12)


def test_integration_stops_only_while_saturated_and_driven_further_in():
    gains = Gains(lam=10.0, eta=1.0, phi=1.0, kp=1.0, max_command=2.0).to_vector()
    cases = [  # (previous command, value, integral added?)
        (2.0, -1.0, False),  # at the upper limit, a value that drives u further up
        (-2.0, 1.0, False),
        (2.0, 1.0, True),  # at the limit, a value that brings u back
        (1.999, -1.0, True),  # below the limit
        (0.0, -1.0, True),
    ]
    for previous, value, added in cases:
        state = np.zeros(base.CONTROLLER_STATE)
        state[base.PREVIOUS_COMMAND] = previous
        state[base.INTEGRAL_ERROR] = 0.25
        base.integrate_unless_winding_up(state, base.INTEGRAL_ERROR, value, 0.01, gains)
        assert state[base.INTEGRAL_ERROR] == pytest.approx(0.25 + 0.01 * value if added else 0.25), (
            previous,
            value,
        )


def test_the_command_limit_clips_and_replaces_non_finite_commands_by_zero():
    gains = Gains(lam=10.0, eta=1.0, phi=1.0, kp=1.0, max_command=2.5).to_vector()
    for command, expected in (
        (1.0, 1.0),
        (-2.4, -2.4),
        (3.0, 2.5),
        (-7.0, -2.5),
        (math.nan, 0.0),
        (math.inf, 0.0),
    ):
        assert base.limited_command(command, gains) == expected
    assert base.saturation(0.3) == 0.3 and base.saturation(1.7) == 1.0 and base.saturation(-4.0) == -1.0
