"""SMIC's closed loop against the target impedance it is derived to impose, and the noise its
force-rate term carries (the analysis behind the PAM impedance experiment's targets,
docs/calibration.md section 5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lsim

from conftest import with_changes
from famsim.closed_loop import simulate_closed_loop
from famsim.config import load_plant
from famsim.control import Controller, Gains
from famsim.signal import EstimatorSettings, SensorSettings, estimator_settle, estimator_step
from famsim.trajectory import hold

STIFFNESS = 876.0  # [N/m] the seed's Ke (5 lbf/in)
PUSH_START, PUSH_RAMP, PUSH = 0.1, 0.02, 1.0  # [s], [s], [N]: the tension ramps up and stays
HOLD_AT = 11.8e-3  # [m]


def _pushed_run(preset: str, sample_period: float, model: str | None = None, dt: float = 5e-5):
    """SMIC with exact states (no noise, no delay, no valve lag) holding ``HOLD_AT`` while the
    load cell's tension ramps to ``PUSH``; the target mass is the moving mass, critically
    damped. Returns the run and the target impedance's own response to the same force."""
    plant = load_plant(preset)
    mass = plant.load.moving_mass
    damping = 2.0 * math.sqrt(STIFFNESS * mass)
    times = (0.0, PUSH_START, PUSH_START + PUSH_RAMP)
    pushed = with_changes(plant, load={"disturbance_times": times, "disturbance_tensions": (0.0, 0.0, PUSH)})
    gains = Gains(
        kp=1.0,
        eta=100.0,
        phi=1.0,
        reaching="classical",
        virtual_mass=mass,
        virtual_damping=damping,
        virtual_stiffness=STIFFNESS,
    )
    controller = Controller(
        "smic", gains, sample_period, EstimatorSettings(exact=True), model=load_plant(model or preset)
    )
    run = simulate_closed_loop(pushed, controller, hold(HOLD_AT, 0.6), sensors=SensorSettings(), dt=dt)
    assert run.ok, run.message
    # Me edd + Be ed + Ke e = F_int = -tension: the target's response, exact for a piecewise-linear force
    force = -np.interp(run.time, times, (0.0, 0.0, PUSH))
    _, target, _ = lsim(([1.0], [mass, damping, STIFFNESS]), force, run.time)
    return run, target


@pytest.mark.parametrize(
    "preset, sample_periods, dt, share",
    [
        ("pam-23mm-full", (1e-3, 2.5e-4), 5e-5, 0.03),  # measured 2.0 % and 0.51 %
        ("ham-a12-full", (2.5e-4, 6.25e-5), 1.25e-5, 0.1),  # measured 7.2 % and 2.0 %: the oil's stiffness
    ],
)
def test_smic_on_its_full_model_follows_the_target_impedance_under_a_push(preset, sample_periods, dt, share):
    """On its full model the law makes sd = -r(s) at every sample and s starts at 0, so the
    error is the target's response to F_int - Me s: Me edd + Be ed + Ke e = F_int - Me s, off
    the target's response by at most Me max|s| / Ke (a critically damped target's impulse
    response is positive, of integral 1/Ke). What keeps s from 0 is the command held over a
    sample while the plant's jerk moves, an error in sd of the order of the sample period that
    the classical reaching term (eta/phi = 100 1/s inside the layer) keeps from adding up: the
    deviation is first order in the sample period (at least 3 times smaller for a 4 times
    shorter one) and, at the longer period, a small share of the push's deflection
    PUSH/Ke = 1.14 mm."""
    deviations = []
    for sample_period in sample_periods:
        run, target = _pushed_run(preset, sample_period, dt=dt)
        assert np.max(np.abs(run.command)) < load_plant(preset).valve.max_command  # unsaturated
        deviations.append(float(np.max(np.abs(run.error - target))))
    deflection = PUSH / STIFFNESS
    assert deviations[0] < share * deflection
    assert deviations[1] < deviations[0] / 3.0


def test_a_linear_stiffness_model_misses_the_target_impedance():
    """The check above can fail: SMIC observing with the PAM's linear-stiffness model on the
    full PAM misses the target's response by most of the push's deflection (measured 81 %)."""
    run, target = _pushed_run("pam-23mm-full", 1e-3, model="pam-23mm-linear")
    assert np.max(np.abs(run.error - target)) > 0.5 * PUSH / STIFFNESS


def test_the_load_cells_force_rate_noise_matches_its_derivation():
    """White load-cell noise sigma differenced over the sample T and low-passed by the
    first-order bilinear Butterworth b0 (1 + z^-1)/(1 + a1 z^-1): the impulse response of
    (b0/T)(1 - z^-2)/(1 + a1 z^-1) has a squared sum of exactly 2 (b0/T)^2, so the force
    rate's RMS is sqrt(2) b0 sigma / T, b0 = K/(1 + K), K = tan(pi fc T)."""
    sigma, period, cutoff = 0.2, 1e-3, 100.0
    coefficients = EstimatorSettings(derivative_cutoff=cutoff, derivative_order=1).coefficients(period)
    from famsim.control.base import CONTROLLER_STATE

    state = np.zeros(CONTROLLER_STATE)
    estimator_settle(coefficients, state, HOLD_AT, 0.0)
    noise = np.random.default_rng(5).normal(0.0, sigma, 40000)
    rates = np.array([estimator_step(coefficients, state, HOLD_AT, value, period)[5] for value in noise])
    warped = math.tan(math.pi * cutoff * period)
    expected = math.sqrt(2.0) * warped / (1.0 + warped) * sigma / period  # 69.4 N/s
    assert float(np.std(rates[100:])) == pytest.approx(expected, rel=0.02)
