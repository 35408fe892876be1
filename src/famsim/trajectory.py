"""Reference trajectories: position and its first three derivatives, analytic [MODEL.md 7].

Every model-based law needs the desired jerk ``xddd_D``, so every piece here is at least
jerk-continuous inside itself: seventh-order rest-to-rest transitions (zero velocity,
acceleration and jerk at both ends), holds and sines. A trajectory is a table of segments
(one row each: start, end, kind, four numbers) that both Python and the compiled runner read;
after the last segment the reference holds its final value.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from famsim._jit import njit

# ---- segment table columns and kinds ---------------------------------------------------------
START, END, KIND, FIRST, SECOND, THIRD, FOURTH = range(7)
SEGMENT_COLUMNS = 7
HOLD = 0  #: x = FIRST
TRANSITION = 1  #: seventh-order rest-to-rest from FIRST to SECOND over [START, END]
SINE = 2  #: x = FIRST + SECOND sin(2 pi THIRD (t - START) + FOURTH)


@njit
def transition_shape(tau: float):
    """The seventh-order rest-to-rest polynomial and its derivatives in ``tau`` in [0, 1].

    ``s = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7``: s(0) = 0, s(1) = 1, and its first
    three derivatives vanish at both ends [MODEL.md 7].
    """
    t2 = tau * tau
    t3 = t2 * tau
    t4 = t3 * tau
    shape = t4 * (35.0 - 84.0 * tau + 70.0 * t2 - 20.0 * t3)
    slope = t3 * (140.0 - 420.0 * tau + 420.0 * t2 - 140.0 * t3)
    curvature = t2 * (420.0 - 1680.0 * tau + 2100.0 * t2 - 840.0 * t3)
    jerk = tau * (840.0 - 5040.0 * tau + 8400.0 * t2 - 4200.0 * t3)
    return shape, slope, curvature, jerk


@njit
def segment_value(row: np.ndarray, time: float):
    """``(x [m], xd [m/s], xdd [m/s^2], xddd [m/s^3])`` of one segment at ``time`` [s]."""
    kind = int(row[KIND])
    if kind == TRANSITION:
        duration = row[END] - row[START]
        tau = min(max((time - row[START]) / duration, 0.0), 1.0)
        shape, slope, curvature, jerk = transition_shape(tau)
        rise = row[SECOND] - row[FIRST]
        return (
            row[FIRST] + rise * shape,
            rise * slope / duration,
            rise * curvature / duration**2,
            rise * jerk / duration**3,
        )
    if kind == SINE:
        omega = 2.0 * math.pi * row[THIRD]
        angle = omega * (min(time, row[END]) - row[START]) + row[FOURTH]
        amplitude = row[SECOND]
        if time > row[END]:  # held at the end: position only
            return row[FIRST] + amplitude * math.sin(angle), 0.0, 0.0, 0.0
        return (
            row[FIRST] + amplitude * math.sin(angle),
            amplitude * omega * math.cos(angle),
            -amplitude * omega**2 * math.sin(angle),
            -amplitude * omega**3 * math.cos(angle),
        )
    return row[FIRST], 0.0, 0.0, 0.0


@njit
def reference_at(segments: np.ndarray, time: float):
    """The reference ``(x, xd, xdd, xddd)`` [m, m/s, m/s^2, m/s^3] at ``time`` [s]."""
    count = segments.shape[0]
    for index in range(count):
        if time < segments[index, END]:
            return segment_value(segments[index], time)
    return segment_value(segments[count - 1], time)


@njit(inline="never")
def _evaluate(segments: np.ndarray, times: np.ndarray) -> np.ndarray:
    out = np.empty((times.shape[0], 4))
    for i in range(times.shape[0]):
        x, xd, xdd, xddd = reference_at(segments, times[i])
        out[i, 0] = x
        out[i, 1] = xd
        out[i, 2] = xdd
        out[i, 3] = xddd
    return out


@dataclass(frozen=True)
class ReferenceSamples:
    """A trajectory sampled at ``time`` [s]: ``position`` [m], ``velocity`` [m/s],
    ``acceleration`` [m/s^2], ``jerk`` [m/s^3]."""

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray


@dataclass(frozen=True)
class Trajectory:
    """A desired contraction as a table of segments.

    Attributes
    ----------
    segments : (K, 7) rows ``start [s], end [s], kind, four numbers`` (see the module)
    name : a short label for reports
    """

    segments: np.ndarray
    name: str = "trajectory"

    def __post_init__(self) -> None:
        table = np.ascontiguousarray(self.segments, dtype=float)
        if table.ndim != 2 or table.shape[1] != SEGMENT_COLUMNS or table.shape[0] == 0:
            raise ValueError(f"a trajectory needs a (K, {SEGMENT_COLUMNS}) segment table with K >= 1")
        if np.any(table[:, END] <= table[:, START]):
            raise ValueError("every trajectory segment must end after it starts")
        if np.any(np.abs(table[1:, START] - table[:-1, END]) > 1e-12):
            raise ValueError("trajectory segments must follow each other without gaps")
        object.__setattr__(self, "segments", table)

    @property
    def duration(self) -> float:
        """End of the last segment [s]."""
        return float(self.segments[-1, END])

    @property
    def initial_position(self) -> float:
        """Desired contraction at t = 0 [m]."""
        return float(reference_at(self.segments, 0.0)[0])

    def evaluate(self, time: np.ndarray | Sequence[float] | float) -> ReferenceSamples:
        """The reference at the given times [s]."""
        times = np.atleast_1d(np.asarray(time, dtype=float))
        values = _evaluate(self.segments, times)
        return ReferenceSamples(times, values[:, 0], values[:, 1], values[:, 2], values[:, 3])

    def then(self, other: Trajectory, name: str | None = None) -> Trajectory:
        """This trajectory followed by ``other`` (shifted to start where this one ends)."""
        shifted = other.segments.copy()
        shifted[:, [START, END]] += self.duration - other.segments[0, START]
        return Trajectory(np.vstack([self.segments, shifted]), name or f"{self.name}+{other.name}")


def _row(
    start: float,
    end: float,
    kind: int,
    first: float,
    second: float = 0.0,
    third: float = 0.0,
    fourth: float = 0.0,
) -> list[float]:
    return [start, end, float(kind), first, second, third, fourth]


def _positive(value: float, what: str) -> float:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{what} must be a positive number of seconds (got {value!r})")
    return float(value)


def hold(position: float, duration: float, name: str = "hold") -> Trajectory:
    """Stay at ``position`` [m] for ``duration`` [s]."""
    return Trajectory(np.array([_row(0.0, _positive(duration, "the hold time"), HOLD, position)]), name)


def transition(initial: float, final: float, duration: float, name: str = "transition") -> Trajectory:
    """A seventh-order rest-to-rest move from ``initial`` to ``final`` [m] in ``duration`` [s]."""
    return Trajectory(
        np.array([_row(0.0, _positive(duration, "the transition time"), TRANSITION, initial, final)]), name
    )


def square_like(
    offset: float,
    amplitude: float,
    transition_time: float,
    cycles: int,
    *,
    rest_time: float = 0.0,
    name: str = "square-like",
) -> Trajectory:
    """Alternate between ``offset - amplitude`` and ``offset + amplitude`` [m].

    Starts at rest at the low set point; each cycle rises and falls with seventh-order
    transitions of ``transition_time`` [s], holding each set point for ``rest_time`` [s]
    (0: no rest). The seed's "0.2 Hz transitions with a 0.1 Hz rest" are a 5 s transition
    and a 10 s rest.
    """
    if cycles < 1:
        raise ValueError(f"a square-like wave needs at least one cycle (got {cycles})")
    _positive(transition_time, "the transition time")
    low, high = offset - amplitude, offset + amplitude
    rows: list[list[float]] = []
    time = 0.0
    for _ in range(cycles):
        for start_point, end_point in ((low, high), (high, low)):
            if rest_time > 0.0:
                rows.append(_row(time, time + rest_time, HOLD, start_point))
                time += rest_time
            rows.append(_row(time, time + transition_time, TRANSITION, start_point, end_point))
            time += transition_time
    if rest_time > 0.0:
        rows.append(_row(time, time + rest_time, HOLD, low))
    return Trajectory(np.array(rows), name)


def sine(
    offset: float, amplitude: float, frequency: float, duration: float, *, name: str = "sine"
) -> Trajectory:
    """``offset - amplitude cos(2 pi f t)`` [m]: a sine of ``frequency`` [Hz] that starts at
    rest at its lowest point, so the run starts without a velocity error."""
    _positive(frequency, "the sine frequency (Hz)")
    return Trajectory(
        np.array(
            [_row(0.0, _positive(duration, "the duration"), SINE, offset, amplitude, frequency, -math.pi / 2)]
        ),
        name,
    )


def step(initial: float, final: float, step_time: float, duration: float, name: str = "step") -> Trajectory:
    """Hold ``initial`` [m] until ``step_time`` [s], then ``final`` until ``duration`` [s]. A
    true step: its derivatives are zero (the jump itself has none)."""
    if not 0.0 < step_time < duration:
        raise ValueError(f"the step time ({step_time} s) must lie inside the run (0, {duration} s)")
    return Trajectory(
        np.array([_row(0.0, step_time, HOLD, initial), _row(step_time, duration, HOLD, final)]), name
    )


def setpoints(
    values: Sequence[float],
    hold_times: Sequence[float],
    *,
    transition_time: float = 0.0,
    name: str = "set points",
) -> Trajectory:
    """A sequence of set points [m], each held for its ``hold_times`` entry [s]; joined by
    steps, or by seventh-order transitions of ``transition_time`` [s] when it is positive."""
    if len(values) == 0 or len(values) != len(hold_times):
        raise ValueError("set points need as many hold times as values, at least one")
    rows: list[list[float]] = []
    time = 0.0
    for index, (value, held) in enumerate(zip(values, hold_times)):
        if index > 0 and transition_time > 0.0:
            rows.append(_row(time, time + transition_time, TRANSITION, values[index - 1], value))
            time += transition_time
        rows.append(_row(time, time + _positive(held, "each hold time"), HOLD, value))
        time += held
    return Trajectory(np.array(rows), name)
