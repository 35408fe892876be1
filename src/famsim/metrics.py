"""Tracking metrics of a closed-loop run: error statistics, rest, settling, lag, stiffness.

Every function takes 1-D numpy arrays in SI units (m, s, N); the series that carry a
``time`` [s] may be sampled on a uniform or a non-uniform grid, which must be strictly
increasing. The tracking error follows the contraction convention ``e = x - x_D``: positive
when the muscle has contracted more than the reference asks.

Inputs are checked at the door (one dimension, not empty, finite, equal lengths) and a
ValueError names the argument at fault. :func:`tracking_metrics` computes them all for one
run into a :class:`TrackingMetrics`, whose :meth:`~TrackingMetrics.to_dict` is ready for
:func:`famsim.files.write_json`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

RestWindow = tuple[float, float]  #: (start [s], end [s]) of an interval where the reference rests


# ---------------------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------------------


def _series(name: str, values: Any) -> np.ndarray:
    """``values`` as a 1-D float array that is not empty and holds only finite numbers."""
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers; got {type(values).__name__}") from None
    if array.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array; got one of shape {array.shape}")
    if array.size == 0:
        raise ValueError(f"{name} is empty; it needs at least one sample")
    # A finite sum proves every value finite (an infinity or a NaN makes the sum one) in one
    # pass without a temporary; only a sum that is not finite (a NaN, say, or an overflow)
    # needs the values looked at one by one.
    with np.errstate(over="ignore", invalid="ignore"):
        total = np.add.reduce(array)
    if math.isfinite(total):
        return array
    finite = np.isfinite(array)
    if not finite.all():
        index = int(np.flatnonzero(~finite)[0])
        raise ValueError(f"{name} has a non-finite value ({array[index]}) at index {index}")
    return array


def _time_grid(name: str, values: Any) -> np.ndarray:
    """A :func:`_series` of sample times [s] that strictly increases."""
    time = _series(name, values)
    # t[k+1] - t[k] <= 0 exactly when t[k+1] <= t[k] (finite times): compared without the difference
    not_after = time[1:] <= time[:-1]
    if not_after.any():
        index = int(np.flatnonzero(not_after)[0])
        raise ValueError(
            f"{name} must strictly increase; {name}[{index + 1}] = {time[index + 1]:.9g} s "
            f"does not come after {name}[{index}] = {time[index]:.9g} s"
        )
    return time


def _same_length(**arrays: np.ndarray) -> None:
    lengths = {name: array.shape[0] for name, array in arrays.items()}
    if len(set(lengths.values())) > 1:
        listed = ", ".join(f"{name} has {length}" for name, length in lengths.items())
        raise ValueError(f"the arrays must have the same number of samples: {listed}")


def _finite_number(name: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number; got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{name} must be a finite number; got {value!r}")
    return number


def _positive_number(name: str, value: Any) -> float:
    number = _finite_number(name, value)
    if number <= 0.0:
        raise ValueError(f"{name} must be positive; got {value!r}")
    return number


def _non_negative_number(name: str, value: Any) -> float:
    number = _finite_number(name, value)
    if number < 0.0:
        raise ValueError(f"{name} must not be negative; got {value!r}")
    return number


def _start_inside_record(time: np.ndarray, start_time: Any) -> float:
    start = _finite_number("start_time", start_time)
    if not time[0] <= start <= time[-1]:
        raise ValueError(
            f"start_time ({start:.9g} s) lies outside the record ({time[0]:.9g} s to {time[-1]:.9g} s)"
        )
    return start


def _step_span(initial: Any, final: Any) -> tuple[float, float, float]:
    """``(initial, final, |final - initial|)``, refusing a step of zero size."""
    initial = _finite_number("initial", initial)
    final = _finite_number("final", final)
    span = abs(final - initial)
    if span == 0.0:
        raise ValueError(f"initial and final are equal ({initial!r}); a step needs a change of value")
    return initial, final, span


# ---------------------------------------------------------------------------------------
# Error and its statistics
# ---------------------------------------------------------------------------------------


def tracking_error(actual: np.ndarray, desired: np.ndarray) -> np.ndarray:
    """Tracking error ``e = actual - desired`` (contraction convention ``e = x - x_D``).

    Parameters
    ----------
    actual : (N,) [m] measured or simulated contraction ``x``
    desired : (N,) [m] reference contraction ``x_D`` at the same times

    Returns
    -------
    (N,) [m] the error, positive where the muscle is contracted beyond the reference
    """
    actual = _series("actual", actual)
    desired = _series("desired", desired)
    _same_length(actual=actual, desired=desired)
    return actual - desired


def max_abs_error(error: np.ndarray) -> float:
    """Largest magnitude of the error, ``max |e|`` [m]."""
    return float(np.max(np.abs(_series("error", error))))


def _time_average(time: np.ndarray, values: np.ndarray) -> float:
    """Trapezoidal time average of ``values`` over ``time``; a single sample is its own average."""
    if values.shape[0] == 1:
        return float(values[0])
    return float(np.trapezoid(values, time) / (time[-1] - time[0]))


def rms_error(error: np.ndarray, *, time: np.ndarray | None = None) -> float:
    """Root-mean-square error [m].

    Parameters
    ----------
    error : (N,) [m] tracking error
    time : (N,) [s], optional. Without it every sample weighs the same; with it the
        square is averaged over time (trapezoidal rule), so that a non-uniform grid
        (an adaptive solver's output, dense where things change) does not bias the result.
    """
    error = _series("error", error)
    if time is None:
        return float(np.sqrt(np.mean(error**2)))
    time = _time_grid("time", time)
    _same_length(time=time, error=error)
    return math.sqrt(_time_average(time, error**2))


def mean_error(error: np.ndarray, *, time: np.ndarray | None = None) -> float:
    """Mean (signed) error [m]: the bias of the tracking.

    Parameters
    ----------
    error : (N,) [m] tracking error
    time : (N,) [s], optional; with it the mean is a time average (trapezoidal rule),
        as in :func:`rms_error`
    """
    error = _series("error", error)
    if time is None:
        return float(np.mean(error))
    time = _time_grid("time", time)
    _same_length(time=time, error=error)
    return _time_average(time, error)


# ---------------------------------------------------------------------------------------
# Rest windows and the steady state
# ---------------------------------------------------------------------------------------


def rest_windows(
    time: np.ndarray, desired_velocity: np.ndarray, *, min_duration: float, tolerance: float = 1e-9
) -> list[RestWindow]:
    """Intervals where the reference is at rest (``|desired_velocity| <= tolerance``).

    Parameters
    ----------
    time : (N,) [s] sample times
    desired_velocity : (N,) [m/s] velocity of the reference
    min_duration : [s] shortest rest that counts
    tolerance : [m/s] speed below which the reference counts as at rest

    Returns
    -------
    ``[(start, end), ...]`` [s], in time order: the times of the first and the last sample
    of each run of resting samples that lasts at least ``min_duration`` (measured between
    those two samples, so a rest is seen up to two grid steps shorter than it is). A rest
    still going at the end of the record counts, up to the last sample.
    """
    time = _time_grid("time", time)
    desired_velocity = _series("desired_velocity", desired_velocity)
    _same_length(time=time, desired_velocity=desired_velocity)
    min_duration = _non_negative_number("min_duration", min_duration)
    tolerance = _non_negative_number("tolerance", tolerance)
    return _rest_windows(time, desired_velocity, min_duration, tolerance)


def _rest_windows(
    time: np.ndarray, desired_velocity: np.ndarray, min_duration: float, tolerance: float
) -> list[RestWindow]:
    """:func:`rest_windows` of inputs already checked."""
    at_rest = np.abs(desired_velocity) <= tolerance
    edges = np.diff(np.concatenate(([0], at_rest.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1) - 1  # index of the last resting sample of each run
    return [
        (float(time[first]), float(time[last]))
        for first, last in zip(starts, stops)
        if time[last] - time[first] >= min_duration
    ]


def _settled_samples(
    time: np.ndarray, error: np.ndarray, windows: Sequence[RestWindow], settle_fraction: float
) -> np.ndarray | None:
    """The errors in the last ``1 - settle_fraction`` of each window, pooled; None if no windows."""
    time = _time_grid("time", time)
    error = _series("error", error)
    _same_length(time=time, error=error)
    settle_fraction = _finite_number("settle_fraction", settle_fraction)
    if not 0.0 <= settle_fraction < 1.0:
        raise ValueError(f"settle_fraction must lie in [0, 1); got {settle_fraction!r}")
    return _settled_checked(time, error, windows, settle_fraction)


def _settled_checked(
    time: np.ndarray, error: np.ndarray, windows: Sequence[RestWindow], settle_fraction: float
) -> np.ndarray | None:
    """:func:`_settled_samples` of a time grid and errors already checked."""
    windows = list(windows)
    if not windows:
        return None
    settled = np.zeros(time.shape[0], dtype=bool)
    for index, window in enumerate(windows):
        try:
            start, end = (float(bound) for bound in window)
        except (TypeError, ValueError):
            raise ValueError(
                f"windows[{index}] must be a pair (start, end) of times in s; got {window!r}"
            ) from None
        if not (math.isfinite(start) and math.isfinite(end) and start <= end):
            raise ValueError(f"windows[{index}] = {window!r} is not an interval (start <= end, both finite)")
        tail_start = start + settle_fraction * (end - start)
        settled |= (time >= tail_start) & (time <= end)
    if not settled.any():
        raise ValueError("no sample of time falls in the settled part of any of the windows")
    return error[settled]


def steady_state_error(
    time: np.ndarray, error: np.ndarray, windows: Sequence[RestWindow], *, settle_fraction: float = 0.5
) -> float | None:
    """Mean error once it has settled at rest [m].

    Parameters
    ----------
    time : (N,) [s] sample times
    error : (N,) [m] tracking error
    windows : rest windows ``[(start, end), ...]`` [s], as from :func:`rest_windows`
    settle_fraction : the leading part of each window left to the transient; the error
        is averaged over the remaining ``1 - settle_fraction`` of every window

    Returns
    -------
    The mean of the error over the samples in those tails, pooled over all windows (each
    sample weighs the same, so a longer rest weighs more); None if there are no windows.
    """
    settled = _settled_samples(time, error, windows, settle_fraction)
    return None if settled is None else float(np.mean(settled))


def steady_state_band(
    time: np.ndarray, error: np.ndarray, windows: Sequence[RestWindow], *, settle_fraction: float = 0.5
) -> float | None:
    """Half-width of the settled error, ``max |e|`` [m] over the same tails as
    :func:`steady_state_error` (the "± 15 µm" of a steady state); None if there are no windows."""
    settled = _settled_samples(time, error, windows, settle_fraction)
    return None if settled is None else float(np.max(np.abs(settled)))


# ---------------------------------------------------------------------------------------
# Step response: settling and lag
# ---------------------------------------------------------------------------------------


def settling_time(
    time: np.ndarray,
    actual: np.ndarray,
    *,
    start_time: float,
    initial: float,
    final: float,
    band: float = 0.02,
) -> float | None:
    """Settling time of a step response [s], relative to the command.

    Parameters
    ----------
    time : (N,) [s] sample times
    actual : (N,) [m] the response
    start_time : [s] when the step from ``initial`` to ``final`` was commanded; inside the record
    initial, final : [m] values before and after the step (they must differ)
    band : fraction of the step size ``|final - initial|`` the response must stay within

    Returns
    -------
    The time after ``start_time`` from which ``|actual - final| <= band * |final - initial|``
    holds until the end of the record, with the last entry into the band interpolated
    linearly between samples; 0 if the response is within the band from ``start_time`` on;
    None if the last sample is outside the band. The record must be long enough to show
    the response stays: the answer cannot see past its end.
    """
    time = _time_grid("time", time)
    actual = _series("actual", actual)
    _same_length(time=time, actual=actual)
    start = _start_inside_record(time, start_time)
    initial, final, span = _step_span(initial, final)
    half_width = _positive_number("band", band) * span

    first = int(np.searchsorted(time, start, side="left"))
    t = time[first:]
    deviation = actual[first:] - final
    outside = np.abs(deviation) > half_width
    if outside[-1]:
        return None
    if not outside.any():
        return 0.0
    last_out = int(np.flatnonzero(outside)[-1])
    edge = math.copysign(half_width, deviation[last_out])
    fraction = (deviation[last_out] - edge) / (deviation[last_out] - deviation[last_out + 1])
    entry = t[last_out] + fraction * (t[last_out + 1] - t[last_out])
    return float(entry - start)


def lag_time(
    time: np.ndarray,
    actual: np.ndarray,
    *,
    start_time: float,
    initial: float,
    final: float,
    threshold: float = 0.02,
) -> float | None:
    """Lag of the response after a command [s]: how long it takes to start moving.

    Parameters
    ----------
    time : (N,) [s] sample times
    actual : (N,) [m] the response
    start_time : [s] when the change from ``initial`` to ``final`` was commanded; inside the record
    initial, final : [m] values before and after (they must differ)
    threshold : fraction of ``|final - initial|`` the response must travel towards ``final``

    Returns
    -------
    The time from ``start_time`` until ``actual`` first lies ``threshold * |final - initial|``
    beyond ``initial`` in the direction of ``final``, interpolated linearly between samples;
    0 if it is already there at ``start_time``; None if it never gets there.
    """
    time = _time_grid("time", time)
    actual = _series("actual", actual)
    _same_length(time=time, actual=actual)
    start = _start_inside_record(time, start_time)
    initial, final, span = _step_span(initial, final)
    threshold = _positive_number("threshold", threshold)

    progress = (actual - initial) * math.copysign(1.0, final - initial)
    needed = threshold * span
    first = int(np.searchsorted(time, start, side="left"))
    reached = np.flatnonzero(progress[first:] >= needed)
    if reached.size == 0:
        return None
    hit = first + int(reached[0])
    if hit == 0 or progress[hit - 1] >= needed:  # already moved when the command came
        return 0.0
    fraction = (needed - progress[hit - 1]) / (progress[hit] - progress[hit - 1])
    crossing = time[hit - 1] + fraction * (time[hit] - time[hit - 1])
    return max(0.0, float(crossing - start))


# ---------------------------------------------------------------------------------------
# Strokes, comparisons, stiffness
# ---------------------------------------------------------------------------------------


def stroke_split_max_error(
    error: np.ndarray, desired_velocity: np.ndarray, *, tolerance: float = 0.0
) -> tuple[float, float]:
    """Largest ``|e|`` [m] on the powered and on the unpowered stroke.

    Parameters
    ----------
    error : (N,) [m] tracking error
    desired_velocity : (N,) [m/s] velocity of the reference
    tolerance : [m/s] a sample belongs to a stroke only if the reference moves faster than this

    Returns
    -------
    ``(powered, unpowered)``: max ``|e|`` while the reference contracts
    (``desired_velocity > tolerance``: the muscle is pressurized) and while it extends
    (``desired_velocity < -tolerance``: the return stroke); NaN for a stroke with no samples.
    """
    error = _series("error", error)
    desired_velocity = _series("desired_velocity", desired_velocity)
    _same_length(error=error, desired_velocity=desired_velocity)
    tolerance = _non_negative_number("tolerance", tolerance)
    return _stroke_split(error, desired_velocity, tolerance)


def _stroke_split(error: np.ndarray, desired_velocity: np.ndarray, tolerance: float) -> tuple[float, float]:
    """:func:`stroke_split_max_error` of inputs already checked."""

    def largest(mask: np.ndarray) -> float:
        return float(np.max(np.abs(error[mask]))) if mask.any() else math.nan

    return largest(desired_velocity > tolerance), largest(desired_velocity < -tolerance)


def percent_improvement(baseline: float, candidate: float) -> float:
    """``100 (baseline - candidate) / baseline`` [%]: positive when the candidate's error is smaller.

    Meant for error magnitudes (max ``|e|``, RMS) of two controllers on the same run;
    a ValueError if ``baseline`` is zero.
    """
    baseline = _finite_number("baseline", baseline)
    candidate = _finite_number("candidate", candidate)
    if baseline == 0.0:
        raise ValueError("baseline is zero; an improvement relative to it is undefined")
    return 100.0 * (baseline - candidate) / baseline


@dataclass(frozen=True)
class StiffnessFit:
    """Least-squares line ``force = stiffness * displacement + offset``.

    Attributes
    ----------
    stiffness : [N/m] slope
    offset : [N] force at zero displacement
    r_squared : fraction of the force's variance the line explains (1 is a perfect line);
        NaN if the force does not vary at all
    """

    stiffness: float
    offset: float
    r_squared: float


def apparent_stiffness(displacement: np.ndarray, force: np.ndarray) -> StiffnessFit:
    """Fit ``force = stiffness * displacement + offset`` by least squares.

    Parameters
    ----------
    displacement : (N,) [m] at least two distinct values
    force : (N,) [N] at those displacements
    """
    displacement = _series("displacement", displacement)
    force = _series("force", force)
    _same_length(displacement=displacement, force=force)
    if np.unique(displacement).size < 2:
        raise ValueError(
            f"displacement needs at least 2 distinct values to fit a stiffness; "
            f"got {np.unique(displacement).size} among {displacement.size} samples"
        )
    centred_displacement = displacement - displacement.mean()
    centred_force = force - force.mean()
    stiffness = float(centred_displacement @ centred_force / (centred_displacement @ centred_displacement))
    offset = float(force.mean() - stiffness * displacement.mean())
    residual = force - (stiffness * displacement + offset)
    total = float(centred_force @ centred_force)
    r_squared = math.nan if total == 0.0 else 1.0 - float(residual @ residual) / total
    return StiffnessFit(stiffness=stiffness, offset=offset, r_squared=r_squared)


# ---------------------------------------------------------------------------------------
# All of them for one run
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrackingMetrics:
    """How well one closed-loop run tracked its reference.

    Attributes
    ----------
    max_abs_error_m : [m] max ``|e|``
    rms_error_m : [m] RMS error (time-weighted)
    mean_error_m : [m] mean signed error (time-weighted)
    steady_state_error_m : [m] mean settled error at rest; None without rest windows
    steady_state_band_m : [m] max ``|e|`` settled at rest; None without rest windows
    settling_time_s : [s] 2 % settling time of the step; None without a step or if it never settles
    lag_s : [s] lag of the step; None without a step or if the response never moves
    powered_max_error_m : [m] max ``|e|`` while the reference contracts; NaN if it never does
    unpowered_max_error_m : [m] max ``|e|`` while the reference extends; NaN if it never does
    """

    max_abs_error_m: float
    rms_error_m: float
    mean_error_m: float
    steady_state_error_m: float | None
    steady_state_band_m: float | None
    settling_time_s: float | None
    lag_s: float | None
    powered_max_error_m: float
    unpowered_max_error_m: float

    def to_dict(self) -> dict[str, float | None]:
        """Plain floats for JSON; None stays None and NaN becomes None."""
        values: dict[str, float | None] = {}
        for item in fields(self):
            value = getattr(self, item.name)
            values[item.name] = None if value is None or math.isnan(value) else float(value)
        return values


def tracking_metrics(
    time: np.ndarray,
    actual: np.ndarray,
    desired: np.ndarray,
    desired_velocity: np.ndarray,
    *,
    rest_min_duration: float | None = None,
    step: tuple[float, float, float] | None = None,
    skip_until: float = 0.0,
) -> TrackingMetrics:
    """Every tracking metric of one run.

    Parameters
    ----------
    time : (N,) [s] sample times
    actual : (N,) [m] contraction ``x``
    desired : (N,) [m] reference ``x_D``
    desired_velocity : (N,) [m/s] velocity of the reference
    rest_min_duration : [s] if given, rests of the reference at least this long give the
        steady-state error and band (:func:`rest_windows`, :func:`steady_state_error`)
    step : ``(start_time [s], initial [m], final [m])`` if the run answers a step command;
        gives the settling time and the lag, computed on the whole record
    skip_until : [s] samples before this time are left out of the error statistics, the
        rest windows and the stroke split (an initial transient)
    """
    time = _time_grid("time", time)
    actual = _series("actual", actual)
    desired = _series("desired", desired)
    desired_velocity = _series("desired_velocity", desired_velocity)
    _same_length(time=time, actual=actual, desired=desired, desired_velocity=desired_velocity)
    skip_until = _finite_number("skip_until", skip_until)

    kept = time >= skip_until
    if not kept.any():
        raise ValueError(f"skip_until ({skip_until:.9g} s) is after the last sample ({time[-1]:.9g} s)")
    if kept.all():  # the same numbers as the copies below: every use reads values, not the layout
        kept_time, kept_actual, kept_desired, kept_velocity = time, actual, desired, desired_velocity
    else:
        kept_time, kept_actual, kept_desired = time[kept], actual[kept], desired[kept]
        kept_velocity = desired_velocity[kept]
    error = _series("error", kept_actual - kept_desired)  # a difference of finite numbers may overflow
    # Every input is checked once above; the metrics below are the public functions' own
    # arithmetic on the same arrays (the same numbers to the last bit), without checking
    # them again: the checks were a third of the metrics' cost in a sweep.

    steady_error: float | None = None
    steady_band: float | None = None
    if rest_min_duration is not None:
        windows = _rest_windows(
            kept_time, kept_velocity, _non_negative_number("rest_min_duration", rest_min_duration), 1e-9
        )
        settled = _settled_checked(kept_time, error, windows, 0.5)
        if settled is not None:
            steady_error = float(np.mean(settled))
            steady_band = float(np.max(np.abs(settled)))

    settling: float | None = None
    lag: float | None = None
    if step is not None:
        try:
            start_time, initial, final = step
        except (TypeError, ValueError):
            raise ValueError(f"step must be (start_time [s], initial [m], final [m]); got {step!r}") from None
        settling = settling_time(time, actual, start_time=start_time, initial=initial, final=final)
        lag = lag_time(time, actual, start_time=start_time, initial=initial, final=final)

    powered, unpowered = _stroke_split(error, kept_velocity, 0.0)
    return TrackingMetrics(
        max_abs_error_m=float(np.max(np.abs(error))),
        rms_error_m=math.sqrt(_time_average(kept_time, error**2)),
        mean_error_m=_time_average(kept_time, error),
        steady_state_error_m=steady_error,
        steady_state_band_m=steady_band,
        settling_time_s=settling,
        lag_s=lag,
        powered_max_error_m=powered,
        unpowered_max_error_m=unpowered,
    )


# ---------------------------------------------------------------------------------------
# Command activity: what the valve is asked to do
# ---------------------------------------------------------------------------------------

VALVE_DEADBAND_SHARE = 0.05
"""Half-width of the valve's dead band as a share of the command limit. A reversal of the
valve (fill to vent or back) counts only when the spool goes from below ``-b`` to above
``+b`` (or back), ``b`` this share of the limit. 5 % is the upper end of the 1-5 % of full
scale that proportional valves' dead bands span, and the 4-5 % of spool travel about the
centre over which even a critically lapped servo valve only meters pressure (its ports are
fully switched beyond it): a command that dithers inside this band, as a well-tuned law's
does around zero at rest with a noisy sensor, never switches the valve from fill to vent,
so a valve survives it."""

SIGN_DEADBAND_SHARE = VALVE_DEADBAND_SHARE  # the name of the first pass (1 % then)

SATURATION_TOLERANCE = 1e-6
"""A sample is at the command limit when ``|u| >= (1 - this) * limit``."""


@dataclass(frozen=True)
class CommandActivity:
    """How hard a run drives its valve.

    Attributes
    ----------
    saturated_fraction : share of samples at the command limit (0 to 1)
    sign_changes_per_s : [1/s] reversals of the valve per second: crossings of the dead band
        ``+-VALVE_DEADBAND_SHARE * limit`` by the command as the valve's spool follows it
        (:func:`valve_following`: a first-order lag at the valve bandwidth); a slow sine of
        f Hz gives 2 f
    command_variation_V_per_s : [V/s] total variation of the command per second,
        ``sum |u[k+1] - u[k]| / duration``
    command_hf_fraction : share of the power of the command's deviation from its mean that
        lies above the valve bandwidth (0 to 1); None when the bandwidth is 0 (no valve lag)
        or at or above the Nyquist frequency of the samples
    command_hf_rms_fraction : RMS of the command's content above the valve bandwidth as a
        share of the command limit (``sqrt(command_hf_fraction * variance) / limit``): what
        the valve is asked to do that it cannot follow, in absolute terms; None as
        ``command_hf_fraction``
    """

    saturated_fraction: float
    sign_changes_per_s: float
    command_variation_V_per_s: float
    command_hf_fraction: float | None
    command_hf_rms_fraction: float | None = None

    def to_dict(self) -> dict[str, float | None]:
        return {item.name: getattr(self, item.name) for item in fields(self)}


def valve_following(command: np.ndarray, sample_period: float, bandwidth: float) -> np.ndarray:
    """The valve's spool position [V] at each sample when it follows the zero-order-held
    ``command`` [V] as a first-order lag of corner ``bandwidth`` [Hz] (the model's valve
    state), starting at rest on the first command: exactly
    ``y[k+1] = a y[k] + (1 - a) u[k]``, ``a = exp(-2 pi bandwidth sample_period)``.
    The command itself when ``bandwidth`` is 0 (a valve without lag)."""
    command = _series("command", command)
    sample_period = _positive_number("sample_period", sample_period)
    bandwidth = _non_negative_number("bandwidth", bandwidth)
    return _valve_following(command, sample_period, bandwidth)


def _valve_following(command: np.ndarray, sample_period: float, bandwidth: float) -> np.ndarray:
    """:func:`valve_following` of inputs already checked."""
    if bandwidth == 0.0 or command.size < 2:
        return command.copy()
    from scipy.signal import lfilter

    decay = math.exp(-2.0 * math.pi * bandwidth * sample_period)
    # y[k] = a y[k-1] + (1 - a) u[k-1], y[0] = u[0]: filter u delayed by one sample
    following, _ = lfilter([0.0, 1.0 - decay], [1.0, -decay], command, zi=[command[0]])
    return following


def saturated_fraction(command: np.ndarray, limit: float) -> float:
    """Share of the samples of ``command`` [V] at ``limit`` [V] in magnitude (0 to 1)."""
    command = _series("command", command)
    limit = _positive_number("limit", limit)
    return _saturated_fraction(command, limit)


def _saturated_fraction(command: np.ndarray, limit: float) -> float:
    return float(np.count_nonzero(np.abs(command) >= (1.0 - SATURATION_TOLERANCE) * limit) / command.size)


def sign_changes(command: np.ndarray, deadband: float) -> int:
    """How often ``command`` [V] crosses from below ``-deadband`` to above ``+deadband`` [V]
    or back (a Schmitt trigger: samples inside the band keep the last side)."""
    command = _series("command", command)
    deadband = _non_negative_number("deadband", deadband)
    return _sign_changes(command, deadband)


def _sign_changes(command: np.ndarray, deadband: float) -> int:
    side = np.where(command > deadband, 1, np.where(command < -deadband, -1, 0))
    sides = side[side != 0]
    return int(np.count_nonzero(np.diff(sides))) if sides.size > 1 else 0


def high_frequency_fraction(command: np.ndarray, sample_period: float, cutoff: float) -> float | None:
    """Share of the power of ``command``'s deviation from its mean above ``cutoff`` [Hz].

    The periodogram of the whole record (no window, no averaging: every sample counts, and
    Parseval's identity makes the shares exact for the sampled signal); None when ``cutoff``
    is 0 or at or above the Nyquist frequency ``1 / (2 sample_period)``, and 0 for a
    constant command.
    """
    command = _series("command", command)
    sample_period = _positive_number("sample_period", sample_period)
    cutoff = _non_negative_number("cutoff", cutoff)
    return _high_frequency_fraction(command, sample_period, cutoff)


def _high_frequency_fraction(command: np.ndarray, sample_period: float, cutoff: float) -> float | None:
    """:func:`high_frequency_fraction` of inputs already checked."""
    if cutoff == 0.0 or cutoff >= 0.5 / sample_period or command.size < 2:
        return None
    spectrum = np.abs(np.fft.rfft(command - command.mean())) ** 2
    frequency = np.fft.rfftfreq(command.size, sample_period)
    # one-sided: every bin but DC and (for an even count) Nyquist stands for two of the full spectrum
    weight = np.full(spectrum.size, 2.0)
    weight[0] = 1.0
    if command.size % 2 == 0:
        weight[-1] = 1.0
    power = spectrum * weight
    total = float(power.sum())
    if total <= 0.0:
        return 0.0
    return float(power[frequency > cutoff].sum() / total)


def command_activity(
    time: np.ndarray, command: np.ndarray, *, limit: float, valve_bandwidth: float = 0.0
) -> CommandActivity:
    """Every command-activity metric of one run.

    Parameters
    ----------
    time : (N,) [s] uniform sample times (the controller's samples)
    command : (N,) [V] the command applied from each sample on
    limit : [V] the command limit (the tighter of the law's and the valve's)
    valve_bandwidth : [Hz] the valve's corner frequency; 0 for a valve without lag
    """
    time = _time_grid("time", time)
    command = _series("command", command)
    _same_length(time=time, command=command)
    limit = _positive_number("limit", limit)
    if command.size < 2:
        raise ValueError("command activity needs at least 2 samples")
    duration = float(time[-1] - time[0])
    sample_period = _positive_number("sample_period", duration / (time.size - 1))
    bandwidth = _non_negative_number("valve_bandwidth", valve_bandwidth)
    # the checked inputs go to the public functions' arithmetic without being checked again
    valve = _valve_following(command, sample_period, bandwidth)
    hf_share = _high_frequency_fraction(command, sample_period, bandwidth)
    hf_rms = None if hf_share is None else math.sqrt(hf_share * float(np.var(command))) / limit
    return CommandActivity(
        saturated_fraction=_saturated_fraction(command, limit),
        sign_changes_per_s=_sign_changes(
            valve, _non_negative_number("deadband", VALVE_DEADBAND_SHARE * limit)
        )
        / duration,
        command_variation_V_per_s=float(np.sum(np.abs(np.diff(command)))) / duration,
        command_hf_fraction=hf_share,
        command_hf_rms_fraction=hf_rms,
    )
