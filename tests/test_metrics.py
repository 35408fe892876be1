"""Tracking metrics against analytic answers: sine statistics, first-order steps, rests, fits."""

import json
import math

import numpy as np
import pytest

from famsim.metrics import (
    StiffnessFit,
    TrackingMetrics,
    apparent_stiffness,
    lag_time,
    max_abs_error,
    mean_error,
    percent_improvement,
    rest_windows,
    rms_error,
    settling_time,
    steady_state_band,
    steady_state_error,
    stroke_split_max_error,
    tracking_error,
    tracking_metrics,
)

DT = 1e-4  # [s] grid of the step-response tests
TAU = 0.05  # [s] time constant of the first-order responses


def first_order_step(time, *, start_time, initial, final, tau=TAU):
    """``initial`` until ``start_time``, then ``final - (final - initial) exp(-(t - t0)/tau)``."""
    elapsed = np.clip(time - start_time, 0.0, None)
    return final - (final - initial) * np.exp(-elapsed / tau)


# --- error and its statistics ----------------------------------------------------------


def test_tracking_error_is_actual_minus_desired():
    np.testing.assert_array_equal(
        tracking_error(np.array([0.003, 0.001]), np.array([0.001, 0.002])),
        np.array([0.003 - 0.001, 0.001 - 0.002]),
    )


def test_sine_error_over_whole_periods_has_rms_amplitude_over_root_two_and_zero_mean():
    amplitude = 40e-6  # [m]
    period = 0.5
    time = np.linspace(0.0, 3 * period, 3000, endpoint=False)
    error = amplitude * np.sin(2 * np.pi * time / period + 0.3)
    assert rms_error(error) == pytest.approx(amplitude / math.sqrt(2), rel=1e-12)
    assert mean_error(error) == pytest.approx(0.0, abs=1e-12 * amplitude)
    assert max_abs_error(error) == pytest.approx(amplitude, rel=1e-4)


def test_time_weighting_removes_the_bias_of_a_non_uniform_grid():
    """Dense samples in the positive half-period bias the sample mean; the time average is not fooled."""
    amplitude, period = 1e-3, 1.0
    time = np.unique(np.concatenate([np.linspace(0.0, 0.5, 2001), np.linspace(0.5, 1.0, 201)]))
    error = amplitude * np.sin(2 * np.pi * time / period)
    assert mean_error(error) > 0.3 * amplitude  # the plain sample mean is fooled
    assert mean_error(error, time=time) == pytest.approx(0.0, abs=1e-4 * amplitude)
    assert rms_error(error, time=time) == pytest.approx(amplitude / math.sqrt(2), rel=1e-4)


# --- step response: settling and lag ---------------------------------------------------


@pytest.mark.parametrize("initial, final", [(0.002, 0.012), (0.012, 0.002)])
def test_first_order_step_settles_in_tau_ln_50_and_lags_tau_ln_1_over_0_98(initial, final):
    start = 0.1
    time = np.arange(0.0, 1.0 + DT / 2, DT)
    response = first_order_step(time, start_time=start, initial=initial, final=final)
    step = {"start_time": start, "initial": initial, "final": final}
    assert settling_time(time, response, **step) == pytest.approx(TAU * math.log(50.0), abs=DT)
    assert lag_time(time, response, **step) == pytest.approx(TAU * math.log(1 / 0.98), abs=DT)
    assert settling_time(time, response, band=0.05, **step) == pytest.approx(TAU * math.log(20.0), abs=DT)


def test_a_delayed_step_lags_by_its_delay():
    start, delay = 0.1, 0.0237
    time = np.arange(0.0, 0.5 + DT / 2, DT)
    jump = np.where(time >= start + delay, 0.01, 0.0)
    assert lag_time(time, jump, start_time=start, initial=0.0, final=0.01) == pytest.approx(delay, abs=DT)
    delayed = first_order_step(time, start_time=start + delay, initial=0.0, final=0.01)
    expected = delay + TAU * math.log(1 / 0.98)
    assert lag_time(time, delayed, start_time=start, initial=0.0, final=0.01) == pytest.approx(
        expected, abs=DT
    )


def test_settling_counts_the_last_entry_into_the_band_and_none_if_never_settled():
    """Within the band at 0.2 s, out again 0.5-0.6 s: it settles at 0.6 s, not at 0.2 s."""
    time = np.linspace(0.0, 1.0, 1001)
    response = np.interp(time, [0.0, 0.2, 0.5, 0.55, 0.6, 1.0], [0.0, 1.0, 1.0, 1.1, 1.0, 1.0])
    assert settling_time(time, response, start_time=0.0, initial=0.0, final=1.0) == pytest.approx(
        0.6 - 0.02 / 0.1 * 0.05
    )
    still_moving = first_order_step(time, start_time=0.0, initial=0.0, final=1.0, tau=0.5)  # needs 1.96 s
    assert settling_time(time, still_moving, start_time=0.0, initial=0.0, final=1.0) is None
    assert lag_time(time, np.zeros_like(time), start_time=0.0, initial=0.0, final=1.0) is None


def test_a_response_moving_the_wrong_way_has_no_lag():
    time = np.linspace(0.0, 1.0, 101)
    assert lag_time(time, -time, start_time=0.0, initial=0.0, final=1.0) is None


# --- rest windows and steady state -----------------------------------------------------


def piecewise_reference(time):
    """Rest 0-1 s, rise 1-2 s, rest 2-3.5 s, fall 3.5-4 s, rest 4-4.2 s; velocity in m/s."""
    velocity = np.zeros_like(time)
    velocity[(time > 1.0 + 1e-9) & (time < 2.0 - 1e-9)] = 0.004
    velocity[(time > 3.5 + 1e-9) & (time < 4.0 - 1e-9)] = -0.008
    return velocity


def test_rest_windows_of_a_piecewise_reference_have_the_right_bounds():
    step = 1e-3
    time = np.arange(0.0, 4.2 + step / 2, step)
    velocity = piecewise_reference(time)
    windows = rest_windows(time, velocity, min_duration=0.5)
    assert len(windows) == 2
    np.testing.assert_allclose(windows, [(0.0, 1.0), (2.0, 3.5)], atol=step * 1.01)
    with_the_short_one = rest_windows(time, velocity, min_duration=0.1)
    assert len(with_the_short_one) == 3
    np.testing.assert_allclose(with_the_short_one[2], (4.0, 4.2), atol=step * 1.01)
    assert rest_windows(time, velocity + 1.0, min_duration=0.0) == []


def test_steady_state_error_of_a_known_offset_after_a_transient():
    step = 1e-3
    time = np.arange(0.0, 4.2 + step / 2, step)
    windows = rest_windows(time, piecewise_reference(time), min_duration=0.5)
    offset, ripple = 15e-6, 3e-6
    error = np.full_like(time, 2e-3)  # large while moving
    for start, end in windows:
        inside = (time >= start) & (time <= end)
        transient = 1e-3 * np.exp(-(time[inside] - start) / 0.01)  # gone by mid-window
        alternating = ripple * np.where(np.arange(inside.sum()) % 2 == 0, 1.0, -1.0)
        error[inside] = offset + transient + alternating
    assert steady_state_error(time, error, windows) == pytest.approx(offset, abs=ripple / 100)
    assert steady_state_band(time, error, windows) == pytest.approx(offset + ripple, rel=1e-6)
    assert steady_state_error(time, error, []) is None
    assert steady_state_band(time, error, []) is None


def test_steady_state_pools_samples_over_windows():
    """Tails of 51 samples at 1 um and 101 samples at 4 um: the pooled mean weighs them by count."""
    time = np.linspace(0.0, 10.0, 1001)  # 0.01 s grid
    error = np.where(time < 5.0, 1e-6, 4e-6)
    windows = [(0.0, 1.0), (6.0, 8.0)]  # tails 0.5-1.0 s and 7.0-8.0 s
    expected = (51 * 1e-6 + 101 * 4e-6) / 152
    assert steady_state_error(time, error, windows) == pytest.approx(expected, rel=1e-9)
    assert steady_state_band(time, error, windows) == pytest.approx(4e-6)


# --- strokes, comparisons, stiffness ---------------------------------------------------


def test_stroke_split_takes_the_largest_error_of_each_stroke():
    velocity = np.array([0.0, 0.01, 0.02, 0.0, -0.01, -0.03, 0.0])
    error = np.array([9e-3, 1e-5, -3e-5, 9e-3, 2e-5, -7e-5, 9e-3])
    assert stroke_split_max_error(error, velocity) == pytest.approx((3e-5, 7e-5))
    powered, unpowered = stroke_split_max_error(error[:4], velocity[:4])
    assert powered == pytest.approx(3e-5) and math.isnan(unpowered)


def test_percent_improvement():
    assert percent_improvement(40e-6, 10e-6) == pytest.approx(75.0)
    assert percent_improvement(10e-6, 20e-6) == pytest.approx(-100.0)
    with pytest.raises(ValueError, match="baseline is zero"):
        percent_improvement(0.0, 1e-6)


def test_stiffness_fit_recovers_slope_and_offset_of_noisy_data():
    rng = np.random.default_rng(12345)
    displacement = np.linspace(0.0, 0.02, 200)  # [m]
    stiffness, offset, noise = 2500.0, 12.0, 0.5  # [N/m], [N], [N]
    force = stiffness * displacement + offset + rng.normal(0.0, noise, displacement.size)
    fit = apparent_stiffness(displacement, force)
    assert isinstance(fit, StiffnessFit)
    assert fit.stiffness == pytest.approx(stiffness, abs=30.0)  # ~5 standard errors (6 N/m)
    assert fit.offset == pytest.approx(offset, abs=0.35)
    assert 0.99 < fit.r_squared < 1.0
    exact = apparent_stiffness(displacement, -800.0 * displacement + 3.0)
    assert (exact.stiffness, exact.offset, exact.r_squared) == pytest.approx((-800.0, 3.0, 1.0))


def test_stiffness_needs_two_distinct_displacements():
    with pytest.raises(ValueError, match="2 distinct"):
        apparent_stiffness(np.full(5, 0.01), np.arange(5.0))


# --- all together ----------------------------------------------------------------------


def test_tracking_metrics_of_a_step_run():
    time = np.arange(0.0, 2.0 + DT / 2, DT)
    start, initial, final, offset = 0.1, 0.0, 0.01, 5e-6
    desired = np.where(time >= start, final, initial)
    velocity = np.zeros_like(time)  # a step reference: at rest either side of the jump
    actual = first_order_step(time, start_time=start, initial=initial, final=final) + offset
    actual[time < 0.01] += 0.05  # an initial transient, to be skipped
    metrics = tracking_metrics(
        time, actual, desired, velocity, rest_min_duration=0.05, step=(start, initial, final), skip_until=0.01
    )
    assert isinstance(metrics, TrackingMetrics)
    assert metrics.max_abs_error_m == pytest.approx(final, abs=3e-5)  # just after the jump
    # 0.01 exp(-t/tau) - offset = 2 % of the step; 0.01 (1 - exp(-t/tau)) + offset = 2 % of the step
    assert metrics.settling_time_s == pytest.approx(TAU * math.log(final / (0.02 * final + offset)), abs=DT)
    assert metrics.lag_s == pytest.approx(-TAU * math.log(1 - (0.02 * final - offset) / final), abs=DT)
    # one rest window, the whole kept record; its tail 1.005-2 s keeps e^-18 of the step
    assert metrics.steady_state_error_m == pytest.approx(offset, rel=1e-5)
    assert metrics.steady_state_band_m == pytest.approx(offset, rel=1e-5)
    assert math.isnan(metrics.powered_max_error_m) and math.isnan(metrics.unpowered_max_error_m)
    exported = metrics.to_dict()
    assert exported["powered_max_error_m"] is None and exported["settling_time_s"] > 0.0
    assert json.loads(json.dumps(exported)) == exported
    plain = tracking_metrics(time, actual, desired, velocity)
    assert plain.max_abs_error_m == pytest.approx(0.05 + offset)  # nothing skipped
    assert (plain.steady_state_error_m, plain.steady_state_band_m, plain.settling_time_s, plain.lag_s) == (
        None,
    ) * 4


def test_tracking_metrics_error_statistics_are_time_weighted_over_the_kept_part():
    time = np.linspace(0.0, 2.0, 4001)
    desired = 0.005 + 0.004 * np.sin(2 * np.pi * time)
    velocity = 0.004 * 2 * np.pi * np.cos(2 * np.pi * time)
    actual = desired + 20e-6 * np.sin(2 * np.pi * time)
    metrics = tracking_metrics(time, actual, desired, velocity, skip_until=1.0)
    assert metrics.rms_error_m == pytest.approx(20e-6 / math.sqrt(2), rel=1e-6)
    assert metrics.mean_error_m == pytest.approx(0.0, abs=1e-12)
    assert metrics.powered_max_error_m == pytest.approx(
        20e-6, rel=1e-4
    )  # contracting in the first and last quarters
    assert metrics.unpowered_max_error_m == pytest.approx(20e-6, rel=1e-4)


# --- input checks ----------------------------------------------------------------------


def test_inputs_are_checked_and_the_culprit_named():
    time = np.linspace(0.0, 1.0, 11)
    with pytest.raises(ValueError, match="same number of samples: actual has 3, desired has 2"):
        tracking_error(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="error is empty"):
        rms_error(np.array([]))
    with pytest.raises(ValueError, match=r"error has a non-finite value \(nan\) at index 1"):
        max_abs_error(np.array([0.0, np.nan]))
    with pytest.raises(ValueError, match="desired must be a 1-D array"):
        tracking_error(np.zeros(2), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="time must strictly increase"):
        rest_windows(np.array([0.0, 0.2, 0.1]), np.zeros(3), min_duration=0.0)
    with pytest.raises(ValueError, match="min_duration must not be negative"):
        rest_windows(time, np.zeros(11), min_duration=-1.0)
    with pytest.raises(ValueError, match="start_time"):
        settling_time(time, time, start_time=2.0, initial=0.0, final=1.0)
    with pytest.raises(ValueError, match="initial and final are equal"):
        lag_time(time, time, start_time=0.0, initial=1.0, final=1.0)
    with pytest.raises(ValueError, match="band must be positive"):
        settling_time(time, time, start_time=0.0, initial=0.0, final=1.0, band=0.0)
    with pytest.raises(ValueError, match="settle_fraction"):
        steady_state_error(time, time, [(0.0, 1.0)], settle_fraction=1.0)
    with pytest.raises(ValueError, match=r"windows\[0\]"):
        steady_state_band(time, time, [(1.0, 0.0)])
    with pytest.raises(ValueError, match="force has a non-finite value"):
        apparent_stiffness(time, np.full(11, np.inf))
    with pytest.raises(ValueError, match="skip_until"):
        tracking_metrics(time, time, time, time, skip_until=5.0)
    with pytest.raises(ValueError, match="candidate must be a finite number"):
        percent_improvement(1.0, math.nan)


def test_finite_values_whose_sum_overflows_pass_and_a_non_finite_one_is_named():
    """The finite check looks at the sum first: a sum that overflows is no proof of a bad
    value (the values are then looked at one by one), and an infinity anywhere is found."""
    huge = np.array([1.7e308, 1.7e308, -1.0])
    assert max_abs_error(huge) == 1.7e308
    for bad, text in ((math.inf, "inf"), (-math.inf, "-inf"), (math.nan, "nan")):
        values = np.array([0.0, 1e308, 1e308, 0.0])
        values[3] = bad
        with pytest.raises(ValueError, match=rf"error has a non-finite value \({text}\) at index 3"):
            max_abs_error(values)
    with pytest.raises(ValueError, match=r"time must strictly increase; time\[2\]"):
        rms_error(np.zeros(3), time=np.array([0.0, 1.0, 1.0]))


def test_tracking_metrics_are_the_public_functions_to_the_last_bit():
    """tracking_metrics checks its inputs once and then runs the metrics' own arithmetic:
    every field must equal what the public function gives on the same kept samples."""
    rng = np.random.default_rng(4)
    time = np.linspace(0.0, 6.0, 6001)
    desired = np.where(time < 2.0, 0.01, np.where(time < 3.0, 0.01 + 0.004 * (time - 2.0), 0.014))
    desired_velocity = np.where((time >= 2.0) & (time < 3.0), 0.004, 0.0)
    actual = desired + 1e-5 * rng.standard_normal(time.size) + 2e-4 * np.exp(-time)
    skip = 0.5
    metrics = tracking_metrics(
        time, actual, desired, desired_velocity, rest_min_duration=0.5, skip_until=skip
    )
    kept = time >= skip
    error = actual[kept] - desired[kept]
    windows = rest_windows(time[kept], desired_velocity[kept], min_duration=0.5)
    assert len(windows) == 2
    powered, unpowered = stroke_split_max_error(error, desired_velocity[kept])
    assert metrics.max_abs_error_m == max_abs_error(error)
    assert metrics.rms_error_m == rms_error(error, time=time[kept])
    assert metrics.mean_error_m == mean_error(error, time=time[kept])
    assert metrics.steady_state_error_m == steady_state_error(time[kept], error, windows)
    assert metrics.steady_state_band_m == steady_state_band(time[kept], error, windows)
    assert metrics.powered_max_error_m == powered
    assert math.isnan(metrics.unpowered_max_error_m) and math.isnan(unpowered)
