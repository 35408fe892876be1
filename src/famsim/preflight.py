"""Checks before any run: is the run affordable, and can the stand follow the trajectory?

Each check raises :class:`PreflightError` (a ValueError; the CLI exits 2 with its one line)
for what no run should try, and returns warnings, each naming its fix, for what a run may
try but a user should know:

- **Size** (:func:`check_run_size`): the samples a run keeps (estimated from the duration
  and the sample rate, :data:`BYTES_PER_SAMPLE` each) must fit in :data:`MEMORY_SHARE` of
  the machine's memory, and the integrator steps must finish in :data:`MAX_RUN_SECONDS`
  (estimated at :data:`SECONDS_PER_STAGE` per right-hand-side evaluation). A run expected to
  take more than :data:`SLOW_RUN_SECONDS` gets a warning with its estimate. Arithmetic only:
  nothing is allocated.
- **Frequency content** (:func:`check_trajectory`): a sine at or above the controller's
  Nyquist frequency, or a transition so short that its content (taken as ``2 / T`` for a
  transition of ``T`` s: the seventh-order shape has nearly all of its energy below) reaches
  it, is refused; content above the valve bandwidth is warned about.
- **Stroke**: every position of the reference must be one the stand can hold at rest with
  at most its supply pressure (:func:`famsim.closed_loop.resting_state`); a reference that
  leaves that stroke is refused with the largest contraction it can hold.
- **Flow** [estimate]: along the reference, the pressure that holds the load at each
  desired position changes at ``dP/dt``; the valve fully open (or fully venting) at that
  state gives at most ``Pd(+u_max)`` (or ``Pd(-u_max)``), with the chamber's volume change at
  the desired velocity included (:func:`famsim.plant.derivatives`). Where the need exceeds
  what the valve gives, the trajectory asks for more flow than the valve supplies: a
  warning, and the trajectory *demands saturation* (the tuning's command limits do not apply
  to it). Quasi-static: it leaves out the acceleration and the valve's lag, so it is a lower
  bound on the need. Venting below :data:`LOW_PRESSURE_SHARE` of the supply is not judged.
"""

from __future__ import annotations

import math
import os

import numpy as np

MEMORY_SHARE = 0.25
"""Share of the machine's memory one run may need."""

BYTES_PER_SAMPLE = 400
"""[B] per kept sample: the record (14 floats), the sensor noise (3), and the time-series
CSV text (about 130 characters a row) a run writes."""

SECONDS_PER_STAGE = 1.5e-7
"""[s] per plant right-hand-side evaluation: the full PAM and HAM take 80 to 124 ns
(benchmarks/README.md), plus the controller's share."""

SLOW_RUN_SECONDS = 5.0
"""[s] a run expected to take longer is announced, with its estimate."""

MAX_RUN_SECONDS = 600.0
"""[s] a single run expected to take longer is refused."""


LOW_PRESSURE_SHARE = 0.05
"""Below this share of the supply pressure the flow estimate does not judge venting: the
vent's flow vanishes with the pressure difference while the load extends the muscle itself."""


class PreflightError(ValueError):
    """A run that should not start; the message names the field, the value and the fix."""


def machine_memory() -> int:
    """[B] the machine's physical memory (8 GiB if the system does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def _size(bytes_: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if bytes_ >= scale:
            return f"{bytes_ / scale:.3g} {unit}"
    return f"{bytes_ / 1e3:.3g} kB"


def _duration(seconds: float) -> str:
    if seconds >= 86400:
        return f"{seconds / 86400:.3g} days"
    if seconds >= 3600:
        return f"{seconds / 3600:.3g} h"
    if seconds >= 60:
        return f"{seconds / 60:.3g} min"
    return f"{seconds:.3g} s"


def check_run_size(
    duration: float,
    record_period: float,
    integrator_step: float,
    *,
    stages: int = 4,
    runs: int = 1,
    where: str = "the run",
    memory: int | None = None,
) -> list[str]:
    """Refuse a run too large for the machine; warn about a slow one.

    Parameters
    ----------
    duration : [s] simulated time of one run
    record_period : [s] spacing of the samples the run keeps (the controller's sample period)
    integrator_step : [s] fixed integrator step
    stages : right-hand-side evaluations per step (4 for RK4)
    runs : how many such runs the command makes (for the time estimate of the warning)
    where : the field or option named in the messages
    memory : [B] the machine's memory (default :func:`machine_memory`)

    Returns
    -------
    Warnings (one line each), empty when the run is quick.
    """
    for value, name in (
        (duration, "duration"),
        (record_period, "sample period"),
        (integrator_step, "integrator step"),
    ):
        if not (math.isfinite(value) and value > 0.0):
            raise PreflightError(f"{where}: the {name} must be a positive number of seconds (got {value!r})")
    memory = machine_memory() if memory is None else memory
    samples = duration / record_period + 1
    need = samples * BYTES_PER_SAMPLE
    if need > MEMORY_SHARE * memory:
        raise PreflightError(
            f"{where}: {_duration(duration)} at {1 / record_period:g} samples/s keeps {samples:.3g} samples, about "
            f"{_size(need)}, more than {MEMORY_SHARE:.0%} of this machine's {_size(memory)}; shorten it (at most "
            f"about {_duration(MEMORY_SHARE * memory / BYTES_PER_SAMPLE * record_period)}) or sample less often"
        )
    steps = duration / integrator_step
    seconds = steps * stages * SECONDS_PER_STAGE
    if seconds > MAX_RUN_SECONDS:
        fastest = duration * stages * SECONDS_PER_STAGE / MAX_RUN_SECONDS
        raise PreflightError(
            f"{where}: {steps:.3g} integrator steps of {integrator_step:.3g} s over {_duration(duration)} would take "
            f"about {_duration(seconds)} per run; raise the integrator step (0.1 ms is the seed's; at least "
            f"{fastest:.2g} s to finish within {_duration(MAX_RUN_SECONDS)}) or shorten the run"
        )
    if seconds * runs > SLOW_RUN_SECONDS:
        return [
            f"{where}: {runs} run(s) of {steps:.3g} integrator steps each, expected to take about "
            f"{_duration(seconds * runs)} in all (a coarser integrator step or a shorter run is quicker)"
        ]
    return []


def content_frequency(trajectory) -> float:  # noqa: ANN001 - famsim.trajectory.Trajectory
    """[Hz] the highest frequency a trajectory's reference carries (estimate): a sine's own
    frequency, ``2 / T`` for a transition of ``T`` s, 0 for holds and steps (a step is a set
    point, not a shape to follow)."""
    from famsim.trajectory import END, KIND, SINE, START, THIRD, TRANSITION

    highest = 0.0
    for row in trajectory.segments:
        kind = int(row[KIND])
        if kind == SINE:
            highest = max(highest, float(row[THIRD]))
        elif kind == TRANSITION:
            highest = max(highest, 2.0 / float(row[END] - row[START]))
    return highest


def check_frequency(trajectory, sample_period: float, valve_bandwidth: float, where: str) -> list[str]:  # noqa: ANN001
    """Refuse content at or above the Nyquist frequency; warn above the valve bandwidth."""
    content = content_frequency(trajectory)
    nyquist = 0.5 / sample_period
    if content >= nyquist:
        raise PreflightError(
            f"{where}: the reference carries content up to {content:.4g} Hz, at or above the controller's Nyquist "
            f"frequency {nyquist:.4g} Hz (a {sample_period:g} s sample period): the controller cannot see it; "
            f"lower its frequency below {nyquist / 5:.3g} Hz or sample faster"
        )
    if valve_bandwidth > 0.0 and content > valve_bandwidth:
        return [
            f"{where}: the reference carries content up to {content:.4g} Hz, above the valve's "
            f"{valve_bandwidth:.4g} Hz bandwidth: the valve cannot follow it; slow the reference"
        ]
    return []


def holdable_stroke(plant) -> float:  # noqa: ANN001 - famsim.params.PlantParameters
    """[m] the largest contraction the stand holds at rest with at most its supply pressure
    (bisection on :func:`famsim.closed_loop.resting_state`, to 1 um)."""
    from famsim.closed_loop import resting_state

    vector = plant.compiled()
    low, high = 0.0, plant.geometry.contraction_limit
    for _ in range(60):
        if high - low < 1e-6:
            break
        middle = 0.5 * (low + high)
        try:
            resting_state(vector, middle)
        except ValueError:
            high = middle
        else:
            low = middle
    return low


def check_stroke(plant, trajectory, where: str, positions: np.ndarray) -> None:  # noqa: ANN001
    """Refuse a reference that goes below 0 or beyond :func:`holdable_stroke`."""
    from famsim.closed_loop import resting_state

    vector = plant.compiled()
    lowest, highest = float(positions.min()), float(positions.max())
    if lowest < 0.0:
        raise PreflightError(
            f"{where}: the reference reaches {lowest * 1e3:.4g} mm; a contraction cannot be "
            "negative: raise the offset or lower the amplitude"
        )
    try:
        resting_state(vector, highest)
    except ValueError:
        stroke = holdable_stroke(plant)
        raise PreflightError(
            f"{where}: the reference reaches {highest * 1e3:.4g} mm, beyond the {stroke * 1e3:.4g} mm the stand "
            f"can hold with its supply pressure ({plant.fluid.supply_pressure / 1e3:.4g} kPa gauge): the muscle "
            f"would sit on its limit with the valve saturated; keep offset + amplitude below "
            f"{stroke * 1e3:.4g} mm"
        ) from None


def flow_demand(plant, trajectory, points: int = 200) -> tuple[float, float]:  # noqa: ANN001
    """[estimate] ``(peak share, time [s])``: the largest ratio of the pressure rate the
    reference needs to the rate the valve gives fully open in that direction, and when.

    A share above 1 means the reference asks for more flow than the valve supplies. See the
    module docstring for the reasoning; quasi-static, so a lower bound."""
    from famsim.closed_loop import resting_state
    from famsim.plant import derivatives

    vector = plant.compiled()
    params = vector
    time = np.linspace(0.0, trajectory.duration, points)
    reference = trajectory.evaluate(time)
    # a reference holds its positions for a while: about half of the points repeat one before,
    # and each rest is a root find (the same answer for the same position, bit for bit)
    # (keyed by the bits: 0.0 and -0.0 stay apart, a NaN finds itself)
    rests: dict[str, float] = {}
    pressures = []
    for x in reference.position.tolist():
        key = x.hex()
        found = rests.get(key)
        if found is None:
            found = rests[key] = float(resting_state(vector, x)[2])
        pressures.append(found)
    pressure = np.array(pressures)
    needed = np.gradient(pressure, time)
    limit = plant.valve.max_command
    low_pressure = LOW_PRESSURE_SHARE * plant.fluid.supply_pressure
    peak, when = 0.0, 0.0
    for k in range(points):
        if reference.velocity[k] == 0.0 and needed[k] == 0.0:
            continue
        if needed[k] < 0.0 and pressure[k] < low_pressure:  # venting near zero gauge: the load does the work
            continue
        command = limit if needed[k] > 0.0 else -limit
        given = derivatives(
            float(time[k]),
            float(reference.position[k]),
            float(reference.velocity[k]),
            float(pressure[k]),
            command,
            params,
        )[2]
        if given == 0.0 or (given > 0.0) != (needed[k] > 0.0):
            share = math.inf if needed[k] != 0.0 else 0.0
        else:
            share = needed[k] / given
        if share > peak:
            peak, when = share, float(time[k])
    return peak, when


def check_trajectory(
    plant,
    trajectory,
    *,
    sample_period: float,
    valve_bandwidth: float,  # noqa: ANN001
    where: str,
) -> tuple[list[str], bool]:
    """Every check of a trajectory on a stand: ``(warnings, demands saturation)``; raises
    :class:`PreflightError` for a trajectory no run should try."""
    warnings = check_frequency(trajectory, sample_period, valve_bandwidth, where)
    positions = trajectory.evaluate(np.linspace(0.0, trajectory.duration, 2001)).position
    positions = np.concatenate([positions, trajectory.segments[:, 3]])  # the set points of holds too
    check_stroke(plant, trajectory, where, positions)
    share, when = flow_demand(plant, trajectory)
    demands = share > 1.0
    if demands:
        shown = "more than" if math.isinf(share) else f"{share:.3g} times"
        warnings.append(
            f"{where}: the reference asks for {shown} the flow the valve supplies (estimate, at "
            f"{when:.3g} s): the valve will saturate and the muscle lag; slow it (a longer transition, "
            "a lower frequency or a smaller amplitude) unless that is the point"
        )
    return warnings, demands
