"""Open-loop simulation of a plant under a sampled command, with one result type.

The command is a sequence of samples held for ``command_period`` each (zero-order hold);
the integrator takes a whole number of steps per sample (DESIGN.md principle 3: a grid that
does not divide is refused, not resampled). Two integrators stand behind the same
:class:`SimulationResult`: the compiled fixed-step methods of :mod:`famsim.integrate` (the
fast path) and scipy's adaptive ``solve_ivp`` (the accuracy reference).

A run that leaves the physical range stops there with a status, the time, the state and a
message [DESIGN.md principle 6]; ``raise_on_failure=True`` turns that into an exception.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from famsim import plant as plant_model
from famsim._jit import njit
from famsim.geometry import minimum_length
from famsim.integrate import method as integration_method
from famsim.params import PlantParameters
from famsim.rigs import slider


class Status(IntEnum):
    """How a run ended."""

    SUCCESS = plant_model.STATUS_SUCCESS
    NON_FINITE = plant_model.STATUS_NON_FINITE  #: a state became NaN or infinite
    NEGATIVE_PRESSURE = plant_model.STATUS_NEGATIVE_PRESSURE  #: absolute pressure below zero
    BRAID_LIMIT = plant_model.STATUS_BRAID_LIMIT  #: contraction reached the neutral braid angle
    SOLVER_FAILED = 10  #: the adaptive reference solver gave up
    ABANDONED = 11  #: stopped on purpose: the run's RMS error could no longer end below the caller's bound

    def describe(self) -> str:
        return {
            Status.SUCCESS: "completed",
            Status.NON_FINITE: "a state became non-finite",
            Status.NEGATIVE_PRESSURE: "the absolute pressure fell below zero",
            Status.BRAID_LIMIT: "the contraction reached the braid's limit (54.74 deg, zero Gaylord force)",
            Status.SOLVER_FAILED: "the adaptive solver failed",
            Status.ABANDONED: "abandoned: its RMS error over the whole run is already above the bound asked for",
        }[self]


class SimulationError(RuntimeError):
    """Raised for a failed run when ``raise_on_failure=True``; carries the result."""

    def __init__(self, result: SimulationResult) -> None:
        super().__init__(result.message)
        self.result = result


@dataclass
class SimulationResult:
    """Time series of one run and how it ended.

    Attributes
    ----------
    time : (N,) [s] sample times (the run's own start at 0)
    states : (N, 4) the slider's states at those times: contraction [m], velocity [m/s],
        gauge pressure [Pa], valve command [V] (:data:`famsim.rigs.slider.STATE_NAMES`)
    command : (N,) [V] command applied from each time on (after valve saturation)
    status : how the run ended; ``failure_time`` [s] and ``failure_state`` say where
    message : one line for a person
    """

    time: np.ndarray
    states: np.ndarray
    command: np.ndarray
    status: Status
    message: str
    failure_time: float = math.nan
    failure_state: np.ndarray = field(default_factory=lambda: np.full(slider.STATE_COUNT, np.nan))
    method: str = "rk4"

    @property
    def ok(self) -> bool:
        return self.status == Status.SUCCESS

    @property
    def contraction(self) -> np.ndarray:
        return self.states[:, slider.CONTRACTION]

    @property
    def velocity(self) -> np.ndarray:
        return self.states[:, slider.VELOCITY]

    @property
    def pressure(self) -> np.ndarray:
        return self.states[:, slider.PRESSURE]

    @property
    def valve(self) -> np.ndarray:
        """The command the valve has reached [V] (its lag's state)."""
        return self.states[:, slider.VALVE]


def _failure_message(status: Status, time: float, state: np.ndarray) -> str:
    if status == Status.SUCCESS:
        return "completed"
    return (
        f"stopped at t = {time:.6g} s: {status.describe()} "
        f"(x = {state[0]:.6g} m, xd = {state[1]:.6g} m/s, P = {state[2]:.6g} Pa)"
    )


@njit(inline="never")
def _run_fixed_step(
    p,
    z0: np.ndarray,
    commands: np.ndarray,
    steps_per_command: int,
    dt: float,
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    stages: int,
    record_every: int,
):
    """Integrate under held commands; record every ``record_every`` steps.

    Returns ``(states (M+1, 4), status, failed_step, failed_state)``.
    """
    total_steps = commands.shape[0] * steps_per_command
    records = total_steps // record_every + 1
    states = np.empty((records, z0.shape[0]))
    z = z0.copy()
    slider.enforce_stop(z, p)
    states[0] = z
    rates = np.zeros((slider.MAX_STAGES, slider.STATE_COUNT))
    status = slider.check_state(z, p)
    if status != 0:
        return states[:1], status, 0, z
    lag_rate = p.valve.lag_rate
    for sample in range(commands.shape[0]):
        first = sample * steps_per_command
        status, taken = slider.advance(
            first * dt,
            commands[sample],
            lag_rate,
            p,
            dt,
            a,
            b,
            c,
            stages,
            steps_per_command,
            rates,
            z,
            states,
            first,
            record_every,
        )
        if status != 0:
            failed = first + taken
            return states[: (failed - 1) // record_every + 1], status, failed, z
    return states, 0, total_steps, z


def steps_per_sample(sample_period: float, dt: float, what: str = "command period") -> int:
    """How many integrator steps of ``dt`` [s] make one ``sample_period`` [s]; refuses a
    period that is not a whole multiple of the step."""
    if dt <= 0.0 or sample_period <= 0.0:
        raise ValueError(f"the {what} ({sample_period} s) and the step ({dt} s) must be positive")
    ratio = sample_period / dt
    whole = round(ratio)
    if whole < 1 or abs(ratio - whole) > 1e-9 * max(1.0, ratio):
        raise ValueError(
            f"the {what} ({sample_period:g} s) is not a whole multiple of the step ({dt:g} s); "
            f"make it N times {dt:g} s"
        )
    return whole


def simulate_open_loop(
    plant: PlantParameters,
    z0: np.ndarray,
    commands: np.ndarray,
    command_period: float,
    dt: float,
    *,
    method: str = "rk4",
    record_period: float | None = None,
    rtol: float = 1e-8,
    atol: float | None = None,
    raise_on_failure: bool = False,
) -> SimulationResult:
    """Run the plant from ``z0`` under ``commands`` [V], each held ``command_period`` [s].

    Parameters
    ----------
    plant : the slider's parameters (or their compiled mirror, :meth:`PlantParameters.compiled`)
    z0 : initial state of the slider rig (contraction [m], velocity [m/s], gauge pressure
        [Pa], valve command [V]; :func:`famsim.rigs.slider.initial_state`)
    commands : (K,) command samples [V]; the run lasts ``K * command_period``
    command_period : [s]
    dt : integrator step [s] for the fixed-step methods; a whole divisor of the command
        period (and of ``record_period``). For the adaptive reference it sets only the
        output grid's spacing when ``record_period`` is not given.
    method : a name in :data:`famsim.integrate.METHODS`, or ``"RK45"``, ``"DOP853"``,
        ``"Radau"``, ``"BDF"``, ``"LSODA"`` for scipy's ``solve_ivp``
    record_period : spacing of the recorded samples [s]; default every ``dt``
    rtol, atol : tolerances of the adaptive solvers (``atol`` default: scaled per state)
    """
    commands = np.ascontiguousarray(commands, dtype=float)
    z0 = np.ascontiguousarray(z0, dtype=float)
    if z0.shape != (slider.STATE_COUNT,):
        raise ValueError(
            f"z0 must be the slider's {slider.STATE_COUNT} states {slider.STATE_NAMES}, not shape "
            f"{z0.shape}; build it with famsim.rigs.slider.initial_state"
        )
    params = plant.compiled() if isinstance(plant, PlantParameters) else plant
    per_command = steps_per_sample(command_period, dt)
    record_every = 1 if record_period is None else steps_per_sample(record_period, dt, "record period")
    if (commands.shape[0] * per_command) % record_every:
        raise ValueError(
            f"the run ({commands.shape[0] * command_period:g} s) is not a whole number of record "
            f"periods ({record_period:g} s); choose a record period that divides it"
        )
    limit = params.valve.max_command
    applied = np.clip(commands, -limit, limit)
    if method in _SCIPY_METHODS:
        result = _simulate_scipy(params, z0, applied, command_period, dt * record_every, method, rtol, atol)
    else:
        a, b, c, stages = integration_method(method).padded()
        states, status_code, failed_step, failed_state = _run_fixed_step(
            params,
            z0,
            applied,
            per_command,
            dt,
            a,
            b,
            c,
            stages,
            record_every,
        )
        status = Status(int(status_code))
        time = np.arange(states.shape[0]) * dt * record_every
        failure_time = failed_step * dt if status != Status.SUCCESS else math.nan
        failure_state = (
            failed_state.copy() if status != Status.SUCCESS else np.full(slider.STATE_COUNT, np.nan)
        )
        index = np.minimum((np.arange(states.shape[0]) * record_every) // per_command, applied.shape[0] - 1)
        result = SimulationResult(
            time,
            states,
            applied[index],
            status,
            _failure_message(status, failure_time, failure_state),
            failure_time,
            failure_state,
            method,
        )
    if raise_on_failure and not result.ok:
        raise SimulationError(result)
    return result


_SCIPY_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


def _simulate_scipy(
    p: tuple,
    z0: np.ndarray,
    commands: np.ndarray,
    command_period: float,
    record_period: float,
    method: str,
    rtol: float,
    atol: float | None,
) -> SimulationResult:
    """The adaptive reference: ``solve_ivp`` over each stretch of constant command, so that no
    step straddles a command change.

    Terminal events find, to the solver's accuracy, the moments the fixed-step runner checks
    after each step: the mass reaching the hard stop or the end stop (the state is projected
    onto it and the integration restarts, as :func:`famsim.rigs.slider.enforce_stop` does), the absolute pressure
    reaching zero and the braid reaching its neutral angle (both end the run).
    """
    from scipy.integrate import solve_ivp

    if atol is None:
        scale_pressure = max(abs(p.fluid.supply_pressure), 1e5)
        atol_vector = np.array([1e-9, 1e-8, 1e-6 * scale_pressure, 1e-9]) * max(rtol / 1e-8, 1e-3)
    else:
        atol_vector = np.full(slider.STATE_COUNT, atol)
    hard_stop = p.tube.model != plant_model.PIECEWISE_STIFFNESS

    def stop_event(t: float, y: np.ndarray, command: float, params: tuple) -> float:
        # offset by 0.1 pm: scipy counts a function that is zero at both ends of a step as a
        # crossing, which would re-trigger forever on a mass resting on the stop
        return y[slider.CONTRACTION] + 1e-13

    def vacuum_event(t: float, y: np.ndarray, command: float, params: tuple) -> float:
        return y[slider.PRESSURE] + p.fluid.atmospheric_pressure

    def braid_event(t: float, y: np.ndarray, command: float, params: tuple) -> float:
        length, braid_length = plant_model.braid_state(y[slider.CONTRACTION], y[slider.PRESSURE], p)
        return length - minimum_length(braid_length)

    end_stop = p.contraction_stop

    def end_stop_event(t: float, y: np.ndarray, command: float, params: tuple) -> float:
        return (end_stop + 1e-13 - y[slider.CONTRACTION]) if end_stop > 0.0 else 1.0

    failures = {1: Status.NEGATIVE_PRESSURE, 2: Status.BRAID_LIMIT}
    events = [stop_event, vacuum_event, braid_event, end_stop_event]
    for event in events:
        event.terminal, event.direction = True, -1.0
    if not hard_stop:
        stop_event.terminal = False  # a crossing of x = 0 is then just motion

    end_time = commands.shape[0] * command_period
    grid = np.arange(0.0, end_time + 0.5 * record_period, record_period)
    states = np.empty((grid.shape[0], slider.STATE_COUNT))
    z = z0.copy()
    slider.enforce_stop(z, p)
    states[0] = z
    filled = 1

    def partial(
        status: Status, time: float, state: np.ndarray, message: str | None = None
    ) -> SimulationResult:
        return SimulationResult(
            grid[:filled],
            states[:filled],
            _held(commands, grid[:filled], command_period),
            status,
            message or _failure_message(status, time, state),
            time,
            state.copy(),
            method,
        )

    initial = Status(int(slider.check_state(z, p)))
    if initial != Status.SUCCESS:
        return partial(initial, 0.0, z)
    change = np.flatnonzero(np.diff(commands)) + 1
    for first, last in zip(np.concatenate(([0], change)), np.concatenate((change, [commands.shape[0]]))):
        time, segment_end = first * command_period, last * command_period
        command = float(commands[first])
        if p.valve.lag_rate <= 0.0:
            z[slider.VALVE] = command  # no lag: the valve state is the command (its rate is zero)
        while time < segment_end - 1e-12:
            recorded = grid[(grid > time + 1e-12) & (grid <= segment_end + 1e-12)]
            points = np.minimum(np.append(recorded, segment_end), segment_end)
            solution = solve_ivp(
                slider.rhs,
                (time, segment_end),
                z,
                method=method,
                t_eval=np.unique(points),
                args=(command, p),
                events=events,
                rtol=rtol,
                atol=atol_vector,
            )
            if solution.status < 0:
                where = float(solution.t[-1]) if solution.t.size else time
                state = solution.y[:, -1] if solution.t.size else z
                return partial(
                    Status.SOLVER_FAILED,
                    where,
                    state,
                    f"stopped at t = {where:.6g} s: the adaptive solver failed ({solution.message})",
                )
            for k, sample_time in enumerate(solution.t):
                code = Status(int(slider.check_state(solution.y[:, k], p)))
                if code != Status.SUCCESS:
                    return partial(code, float(sample_time), solution.y[:, k])
                if filled < grid.shape[0] and abs(sample_time - grid[filled]) < 1e-9 * max(1.0, end_time):
                    # resting on the stop the solver may sit a rounding error below it (the event
                    # fires only past its 1e-13 m offset): project, as the fixed-step runner does
                    states[filled] = solution.y[:, k]
                    slider.enforce_stop(states[filled], p)
                    filled += 1
            if solution.status == 1:  # a terminal event
                index = next(
                    i for i, times in enumerate(solution.t_events) if times.size and events[i].terminal
                )
                event_time = float(solution.t_events[index][0])
                event_state = solution.y_events[index][0].copy()
                if index in failures:
                    return partial(failures[index], event_time, event_state)
                slider.enforce_stop(event_state, p)  # reached the stop: project, go on
                time, z = event_time, event_state
            else:
                time, z = segment_end, solution.y[:, -1].copy()
                slider.enforce_stop(z, p)
    return SimulationResult(
        grid, states, _held(commands, grid, command_period), Status.SUCCESS, "completed", method=method
    )


def _held(commands: np.ndarray, time: np.ndarray, command_period: float) -> np.ndarray:
    index = np.minimum((time / command_period + 1e-9).astype(int), commands.shape[0] - 1)
    return commands[index]
