"""The sampled-data runner: grids, determinism, delay, failures, and equality with
stepping the controller and the plant by hand."""

from __future__ import annotations

import numpy as np
import pytest

from famsim import plant as plant_model
from famsim.closed_loop import resting_state, simulate_closed_loop
from famsim.config import load_plant
from famsim.control import Controller, Gains, Measurement
from famsim.integrate import method
from famsim.rigs import slider
from famsim.signal import EstimatorSettings, SensorSettings, measure, sensor_noise
from famsim.trajectory import transition

PLANT = load_plant("pam-23mm-linear")
ESTIMATOR = EstimatorSettings(position_cutoff=300.0, derivative_cutoff=300.0)
QSMC = Controller("qsmc", Gains(lam=25.0, q=1.0, eta=20.0, phi=0.05, kp=0.02), 1e-3, ESTIMATOR)
NOISY = SensorSettings(position_resolution=1e-6, position_noise=5e-6)
SHORT = transition(8e-3, 12e-3, 0.5)


def test_refuses_a_sample_period_that_is_not_a_whole_number_of_steps():
    with pytest.raises(ValueError, match="not a whole multiple"):
        simulate_closed_loop(PLANT, QSMC, SHORT, sensors=NOISY, dt=3e-4)


def test_refuses_a_duration_that_is_not_a_whole_number_of_samples():
    with pytest.raises(ValueError, match="run duration"):
        simulate_closed_loop(PLANT, QSMC, SHORT, sensors=NOISY, dt=1e-4, duration=0.2005)


def test_the_same_seed_gives_the_same_run_and_another_seed_another():
    first = simulate_closed_loop(PLANT, QSMC, SHORT, sensors=NOISY, dt=1e-4, seed=3)
    again = simulate_closed_loop(PLANT, QSMC, SHORT, sensors=NOISY, dt=1e-4, seed=3)
    other = simulate_closed_loop(PLANT, QSMC, SHORT, sensors=NOISY, dt=1e-4, seed=4)
    np.testing.assert_array_equal(first.record, again.record)
    assert not np.array_equal(first.record, other.record)


def test_the_runner_equals_stepping_controller_and_plant_by_hand():
    """The compiled loop is the Python protocol run fast: same commands, same states."""
    samples, steps, dt = 60, 10, 1e-4
    run = simulate_closed_loop(PLANT, QSMC, SHORT, sensors=NOISY, dt=dt, duration=samples * 1e-3, seed=5)
    p = PLANT.compiled()
    noise = sensor_noise(samples + 1, 5)
    a, b, c, stages = method("rk4").padded()
    rates, nowhere = slider.stage_rates(), np.empty((0, slider.STATE_COUNT))
    z = resting_state(PLANT.compiled(), SHORT.initial_position)
    state = QSMC.init(Measurement(measure(z[0], 1e-6, 5e-6, noise[0, 0])))
    for k in range(samples):
        time = k * 1e-3
        reference = tuple(
            float(v[0])
            for v in (lambda r: (r.position, r.velocity, r.acceleration, r.jerk))(SHORT.evaluate(time))
        )
        measured = Measurement(measure(z[0], 1e-6, 5e-6, noise[k, 0]), z[2], 0.0)
        command, state = QSMC.step(state, time, measured, reference)
        assert run.command[k] == pytest.approx(command, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(run.record[k, 1:4], z[:3], rtol=1e-12, atol=1e-15)
        for j in range(steps):  # one step per call, as a user stepping by hand would
            # the preset's valve has no lag (lag rate 0): it acts on the command at once
            status, _ = slider.advance(
                time + j * dt,
                command,
                PLANT.valve.lag_rate,
                p,
                dt,
                a,
                b,
                c,
                stages,
                1,
                rates,
                z,
                nowhere,
                0,
                0,
            )
            assert status == 0


def test_one_sample_of_delay_applies_each_command_one_sample_late():
    plain = simulate_closed_loop(PLANT, QSMC, SHORT, sensors=SensorSettings(), dt=1e-4)
    delayed = simulate_closed_loop(PLANT, QSMC, SHORT, sensors=SensorSettings(delay_samples=1), dt=1e-4)
    assert delayed.command[0] == 0.0
    # the plant has not moved yet after one sample, so the controller computes the same second
    # command in both runs: the plain run applies it at sample 1, the delayed one at sample 2
    assert abs(plain.command[1]) > 1e-6
    assert delayed.command[2] == pytest.approx(plain.command[1], rel=1e-9)
    assert not np.allclose(plain.command, delayed.command)


def test_the_run_starts_at_rest_where_the_reference_starts():
    z = resting_state(PLANT.compiled(), 8e-3)
    p = PLANT.compiled()
    assert plant_model.net_force(0.0, z[0], 0.0, z[2], p) == pytest.approx(0.0, abs=1e-6)
    run = simulate_closed_loop(PLANT, QSMC, SHORT, sensors=SensorSettings(), dt=1e-4)
    assert run.contraction[0] == pytest.approx(8e-3)
    assert run.error[0] == pytest.approx(0.0, abs=1e-15)


def test_a_reference_the_plant_cannot_hold_is_refused():
    with pytest.raises(ValueError, match="cannot hold"):
        resting_state(PLANT.compiled(), 0.045)


def test_a_run_that_leaves_the_physical_range_stops_with_a_status_time_and_state():
    """Thrown towards the braid limit (54.7 deg) faster than the muscle can brake."""
    from famsim.simulate import Status

    run = simulate_closed_loop(
        PLANT,
        QSMC,
        SHORT,
        sensors=SensorSettings(),
        dt=1e-4,
        initial_state=slider.initial_state(0.05, 10.0, 0.0),
    )
    assert run.status == Status.BRAID_LIMIT
    assert 0.0 < run.failure_time < 0.5 and "stopped at t =" in run.message
    assert run.failure_time - 1e-3 < run.time[-1] <= run.failure_time  # the last good sample
    assert np.all(np.isfinite(run.record))
    assert run.failure_state[0] >= PLANT.geometry.contraction_limit - 1e-6


def test_metrics_of_a_run_that_failed_before_its_step():
    """A failed run keeps the metrics of what it completed, even before the step it tracks."""
    from famsim.experiments.run import run_metrics
    from famsim.experiments.spec import TrajectorySpec
    from famsim.trajectory import step

    jump = step(8e-3, 10e-3, 0.3, 0.5)
    run = simulate_closed_loop(
        PLANT,
        QSMC,
        jump,
        sensors=SensorSettings(),
        dt=1e-4,
        initial_state=slider.initial_state(0.05, 5.0, 0.0),
    )
    assert not run.ok and 0.0 < run.time[-1] < 0.3
    metrics = run_metrics(TrajectorySpec("jump", "jump", jump, "step", (0.3, 8e-3, 10e-3), 0.1), run)
    assert metrics["max_abs_error_m"] > 0.0 and "overshoot_m" not in metrics


def test_a_plants_typed_list_has_the_type_the_list_would_find_itself():
    """plant_list makes its lists empty of a remembered type: the same numba type as a list
    that works it out from its first plant (else the loop would be compiled again)."""
    import dataclasses

    from numba.typed import List

    from famsim.closed_loop import numba_type, plant_list

    heavier = PLANT.replace(load=dataclasses.replace(PLANT.load, moving_mass=PLANT.load.moving_mass * 1.1))
    first, second = PLANT.compiled(), heavier.compiled()
    typed = plant_list((first, second))
    found = List()
    found.append(first)
    assert typed._numba_type_ == found._numba_type_
    assert list(typed) == [first, second] and numba_type(second) == numba_type(first)
    assert plant_list((first, second)) is typed  # remembered for this thread


def test_the_remembered_resting_state_and_noise_are_the_computed_ones():
    from famsim.closed_loop import _remembered_noise, _remembered_resting_state
    from famsim.signal import noise_for

    params = PLANT.compiled()
    first = _remembered_resting_state(params, 9e-3)
    np.testing.assert_array_equal(first, resting_state(params, 9e-3))
    first[2] = -1.0  # a copy: the next run's start is not changed
    np.testing.assert_array_equal(_remembered_resting_state(params, 9e-3), resting_state(params, 9e-3))
    assert _remembered_resting_state(params, 10e-3)[2] != resting_state(params, 9e-3)[2]
    np.testing.assert_array_equal(_remembered_noise(NOISY, 50, 7), noise_for(NOISY, 50, 7))
    assert _remembered_noise(NOISY, 50, 7) is _remembered_noise(NOISY, 50, 7)
    assert not np.array_equal(_remembered_noise(NOISY, 50, 8), noise_for(NOISY, 50, 7))
    np.testing.assert_array_equal(_remembered_noise(SensorSettings(), 50, 7), np.zeros((50, 3)))


def test_the_root_find_calls_the_same_compiled_net_force():
    """The resting state's root find calls the net force's compiled entry directly: the
    same numbers as through numba's dispatcher."""
    from famsim._jit import JIT_ENABLED
    from famsim.closed_loop import _compiled_for

    params = PLANT.compiled()
    resting_state(params, 9e-3)  # compiled (or loaded) for this plant by now
    direct = _compiled_for(plant_model._outlined_net_force, params)
    if JIT_ENABLED:
        assert direct is not plant_model._outlined_net_force  # the entry, not the dispatcher
    for pressure in (0.0, 1.234e5, 4.5e5):
        assert direct(0.0, 9e-3, 0.0, pressure, params) == plant_model._outlined_net_force(
            0.0, 9e-3, 0.0, pressure, params
        )


# ---- abandoning a run whose RMS error is sure to end above a bound ------------------------------

import math  # noqa: E402

from famsim.closed_loop import ABANDON_MARGIN  # noqa: E402
from famsim.metrics import rms_error  # noqa: E402
from famsim.simulate import Status  # noqa: E402

LONGER = transition(8e-3, 14e-3, 0.2)  # run for 0.6 s: the muscle moves, then holds
RUN = dict(sensors=NOISY, dt=1e-4, seed=2, duration=0.6)


def _first_stop(full, bound: float) -> int:
    """The first sample before the last at which the running trapezoid of e^2 (in units of half
    a sample period, summed in the loop's order) exceeds the bound's, or -1."""
    square = full.error**2
    sums = np.cumsum(square[1:] + square[:-1])  # sums[k - 1]: up to sample k
    samples = full.record.shape[0] - 1
    over = np.flatnonzero(sums[:-1] > 2.0 * samples * bound * bound * (1.0 + ABANDON_MARGIN))
    return int(over[0]) + 1 if over.size else -1


def test_an_abandoned_run_stops_where_its_bound_passes_and_is_the_full_runs_first_rows():
    full = simulate_closed_loop(PLANT, QSMC, LONGER, **RUN)
    rms = rms_error(full.error, time=full.time)
    for share in (0.3, 0.7, 0.95):
        bound = share * rms
        stop = _first_stop(full, bound)
        assert 0 < stop < full.record.shape[0] - 1
        cut = simulate_closed_loop(PLANT, QSMC, LONGER, **RUN, stop_at_rms=bound)
        assert cut.status == Status.ABANDONED and not cut.ok
        assert cut.record.shape[0] == stop + 1
        np.testing.assert_array_equal(cut.record, full.record[: stop + 1])
        assert cut.failure_time == pytest.approx(stop * 1e-3)
        # its bound is the trapezoid so far over the whole run: above the bound asked, below the run's
        duration = full.time[-1]
        expected = math.sqrt(np.trapezoid(cut.error**2, cut.time) / duration)
        assert cut.rms_error_bound == pytest.approx(expected, rel=1e-12)
        assert bound < cut.rms_error_bound <= rms
        assert f"abandoned at t = {cut.failure_time:.6g} s of 0.6 s" in cut.message


def test_a_bound_at_or_above_the_runs_rms_error_or_infinite_changes_nothing():
    full = simulate_closed_loop(PLANT, QSMC, LONGER, **RUN)
    rms = rms_error(full.error, time=full.time)
    for bound in (rms, 1.01 * rms, math.inf):
        same = simulate_closed_loop(PLANT, QSMC, LONGER, **RUN, stop_at_rms=bound)
        assert same.status == Status.SUCCESS and same.message == full.message
        np.testing.assert_array_equal(same.record, full.record)
        assert math.isnan(same.rms_error_bound)


@pytest.mark.parametrize("bound", [0.0, -1e-3, math.nan])
def test_a_bound_that_is_not_a_positive_error_is_refused(bound):
    with pytest.raises(ValueError, match="stop_at_rms must be a positive RMS error in m"):
        simulate_closed_loop(PLANT, QSMC, SHORT, sensors=NOISY, dt=1e-4, stop_at_rms=bound)
