"""The sampled-data runner: a continuous plant under a discrete controller.

At each sample ``k`` (every ``controller.sample_period``) the sensors read the plant, the
controller computes a command, and the command is held (zero-order hold) over a whole
number of integrator steps; with a computational delay of N samples (``delay_samples``) the
command computed at ``k`` is applied over sample ``k + N`` (0 V before), and the record's
command column holds the applied command. A sample period that is not a whole multiple of the
integrator step is refused (DESIGN.md principle 3). Everything per sample and per sub-step
runs in one compiled loop: no interpreted Python runs inside a run (DESIGN.md, Speed).

The plant starts at rest where the reference starts, holding its load with the pressure
that balances it, so a run begins without an initial error.

Faults (:mod:`famsim.faults`) enter the same loop as data: a table with one row per fault,
the noise of any bursts drawn up front, and the plant under each combination of plant
faults; they switch at sample boundaries. A run without faults skips all of it.

DESIGN.md names ``simulate.py`` for this runner; it has its own module because the open-loop
runner and its scipy reference already fill that one, and a newcomer looks for "closed loop".
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from famsim import plant as plant_model
from famsim._jit import JIT_ENABLED, njit
from famsim.control.base import CONTROLLER_STATE
from famsim.control.base import MAX_COMMAND as MAX_COMMAND_GAIN
from famsim.control.controller import Controller, controller_settle, controller_step
from famsim.faults import (
    SENSOR_KINDS,
    Fault,
    apply_sensor_faults,
    encode_faults,
    no_faults,
    valve_faults_at,
)
from famsim.integrate import method as integration_method
from famsim.params import PlantParameters
from famsim.rigs import slider
from famsim.signal import (
    DAC_RESOLUTION,
    DELAY_SAMPLES,
    FORCE_NOISE,
    FORCE_RESOLUTION,
    POSITION_NOISE,
    POSITION_RESOLUTION,
    PRESSURE_NOISE,
    PRESSURE_RESOLUTION,
    TIMING_JITTER,
    VALVE_DEAD_BAND,
    VALVE_HYSTERESIS,
    SensorSettings,
    dead_band,
    delayed_command,
    jitter_steps,
    measure,
    noise_for,
    play,
    quantize,
)
from famsim.simulate import SimulationError, Status, _failure_message, steps_per_sample
from famsim.trajectory import Trajectory, reference_at

# Columns of the record the compiled loop writes, one row per sample.
(
    TIME,
    CONTRACTION,
    VELOCITY,
    PRESSURE,
    COMMAND,
    DESIRED,
    DESIRED_VELOCITY,
    DESIRED_ACCELERATION,
    DESIRED_JERK,
    MEASURED_POSITION,
    MEASURED_PRESSURE,
    MEASURED_TENSION,
    SURFACE,
    TENSION,
    VALVE,
) = range(15)
RECORD_COLUMNS = 15


@njit
def write_sample(
    out: np.ndarray,
    time: float,
    z,  # noqa: ANN001 - the slider's state (x, xd, P, v), any indexable of floats
    command: float,
    reference,  # noqa: ANN001 - (x_D, xd_D, xdd_D, xddd_D)
    measured_position: float,
    measured_pressure: float,
    measured_tension: float,
    surface: float,
    tension: float,
) -> None:
    """One sample of a closed-loop record into ``out`` (the columns above): ``time`` [s],
    the state, the saturated ``command`` [V], the reference, the readings [m, Pa, N], the
    law's ``surface`` and the load cell's ``tension`` [N]. The one row layout of every
    slider runner (this module's loop and :mod:`famsim.lanes`)."""
    out[TIME] = time
    out[CONTRACTION] = z[0]
    out[VELOCITY] = z[1]
    out[PRESSURE] = z[2]
    out[COMMAND] = command
    out[DESIRED] = reference[0]
    out[DESIRED_VELOCITY] = reference[1]
    out[DESIRED_ACCELERATION] = reference[2]
    out[DESIRED_JERK] = reference[3]
    out[MEASURED_POSITION] = measured_position
    out[MEASURED_PRESSURE] = measured_pressure
    out[MEASURED_TENSION] = measured_tension
    out[SURFACE] = surface
    out[TENSION] = tension
    out[VALVE] = z[3]


ABANDONED = int(Status.ABANDONED)  # the compiled loop's status code of an abandoned run
ABANDON_MARGIN = 1e-9
"""The relative margin by which the running lower bound of a run's mean square error must
exceed ``stop_at_rms^2`` before :func:`run_closed_loop` abandons it: far above the rounding
by which the loop's sum differs from the trapezoid of :func:`famsim.metrics.rms_error`
(summation order, the sample times' rounding: about 1e-11 relative for 20,000 samples), so
that an abandoned run's RMS error recomputed from its record is above the bound too."""

_RATE_STEP = 1e-6  # [s] central difference of the load-cell force for the exact-state estimator


_PLANT_LISTS = threading.local()
_NUMBA_TYPES: dict[bytes, object] = {}


def numba_type(value: object) -> object:
    """numba's type of ``value`` (a compiled plant), remembered by the fingerprint numba's
    own dispatcher keys its types by (the mirror's class and every field's kind): working
    the type of a plant's tree out afresh costs 0.2-0.3 ms, its fingerprint 0.03 ms."""
    from numba import typeof
    from numba._dispatcher import compute_fingerprint

    try:
        key = compute_fingerprint(value)
    except (TypeError, ValueError, NotImplementedError):  # a value numba fingerprints not
        return typeof(value)
    kind = _NUMBA_TYPES.get(key)
    if kind is None:
        kind = _NUMBA_TYPES[key] = typeof(value)
    return kind


def plant_list(plants: tuple) -> object:
    """Compiled plants as the loop takes its variants: a numba typed list (one compiled
    type whatever their number), or a plain list without the compiler. Remembered per
    thread (a run of a batch or sweep meets the same plants again; each thread keeps its
    own, so that no list is shared by concurrent runs). A new list is made empty of the
    plants' remembered type (:func:`numba_type`): letting the list work out its type from
    its first item cost 0.4-1.4 ms a run of a sweep, whose every run has a new plant."""
    if not JIT_ENABLED:
        return list(plants)
    cache = getattr(_PLANT_LISTS, "cache", None)
    if cache is None:
        cache = _PLANT_LISTS.cache = {}
    typed = cache.get(plants)
    if typed is None:
        from numba.typed import List

        kinds = {numba_type(item) for item in plants}
        typed = List.empty_list(kinds.pop()) if len(kinds) == 1 else List()
        for item in plants:
            typed.append(item)
        if len(cache) >= 64:
            cache.clear()
        cache[plants] = typed
    return typed


@njit(inline="never")
def _outlined_acceleration(time: float, contraction: float, velocity: float, pressure: float, p) -> float:
    """The plant's acceleration for the exact-state estimator, compiled once rather than
    inlined as a second copy of the force model (compilation time)."""
    return plant_model.acceleration(time, contraction, velocity, pressure, p)


@njit(inline="never", nogil=True)
def run_closed_loop(
    p_model,
    z0: np.ndarray,
    segments: np.ndarray,
    law: int,
    gains: np.ndarray,
    coefficients: np.ndarray,
    exact: bool,
    sensors: np.ndarray,
    noise: np.ndarray,
    samples: int,
    steps: int,
    dt: float,
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    stages: int,
    faults: np.ndarray,
    burst_noise: np.ndarray,
    plant_variants,
    phase_starts: np.ndarray,
    phase_variants: np.ndarray,
    jitter: np.ndarray,
    stop_at_rms: float,
):
    """The compiled loop over the slider rig (:mod:`famsim.rigs.slider`, the valve's lag a
    state). ``plant_variants`` are compiled plants, the healthy one first; ``faults`` and
    ``burst_noise`` are
    :class:`famsim.faults.EncodedFaults`' (no rows: no faults). The run goes in phases over
    which the simulated plant is fixed: phase ``i`` starts at sample ``phase_starts[i]`` on
    ``plant_variants[phase_variants[i]]`` (plant faults; a run without them is one phase on
    plant). ``jitter`` holds, per sample, the integrator steps by which its command update
    comes late (:func:`famsim.signal.jitter_steps`). Returns ``(record (samples + 1,
    RECORD_COLUMNS), status, failed step, failed
    state)``; on a failure the record stops at the last good sample.

    ``stop_at_rms`` [m] abandons the run (status :data:`ABANDONED`, the record up to the
    sample it stopped at, bit for bit the full run's first rows) once its RMS tracking error
    over the whole run can no longer end at or below it: the running trapezoid of ``e^2``
    (``e`` the record's contraction minus its desired contraction, the samples ``k *
    sample_period`` apart) over the samples so far, divided by the whole run's duration, is
    a lower bound of the run's mean square (every term is >= 0), and the run stops at the
    first sample before the last where that bound exceeds ``stop_at_rms^2`` by the relative
    margin :data:`ABANDON_MARGIN`. ``inf`` never stops. The check is one multiply-add and a
    compare a sample.

    The plant is picked once per phase, not per sample: a plant chosen per sample cost 7 %
    of a run without faults (20 s PAM qSMC, 30.1 ms against 28.0 ms, measured)."""
    p = plant_variants[0]
    record = np.full((samples + 1, RECORD_COLUMNS), np.nan)
    z = z0.copy()
    slider.enforce_stop(z, p)
    rates = np.zeros((slider.MAX_STAGES, slider.STATE_COUNT))
    no_record = np.empty((0, slider.STATE_COUNT))
    sample_period = steps * dt
    tension = plant_model.interaction_force(0.0, z[0], p)
    state = np.zeros(CONTROLLER_STATE)
    settled_position = measure(z[0], sensors[POSITION_RESOLUTION], sensors[POSITION_NOISE], noise[0, 0])
    settled_tension = measure(tension, sensors[FORCE_RESOLUTION], sensors[FORCE_NOISE], noise[0, 2])
    controller_settle(coefficients, state, settled_position, settled_tension)
    delay = int(sensors[DELAY_SAMPLES])
    history = np.zeros(max(delay, 1))  # the law's commands waiting out the delay (0 V at the start)
    lag_rate = p.valve.lag_rate
    # the command path's stand effects (famsim.signal.SensorSettings), each skipped when off
    dac = sensors[DAC_RESOLUTION]
    valve_dead_band = sensors[VALVE_DEAD_BAND]
    valve_hysteresis = sensors[VALVE_HYSTERESIS]
    shaped = valve_dead_band > 0.0 or valve_hysteresis > 0.0
    jittered = sensors[TIMING_JITTER] > 0.0
    spool = 0.0  # the hysteresis' output: the valve rests closed
    target = 0.0  # the valve's target over the sample before (what a late update holds)
    # Sensor faults: this sample's readings, the sample before's (a stuck sensor holds them; before
    # sample 0, what the estimator settled on) and each stuck sensor's value.
    readings = np.zeros(3)
    previous = np.zeros(3)
    held = np.zeros(faults.shape[0])
    previous[0] = settled_position
    previous[1] = measure(z[2], sensors[PRESSURE_RESOLUTION], sensors[PRESSURE_NOISE], noise[0, 1])
    previous[2] = settled_tension
    fault_count = faults.shape[0]  # without faults, no fault work per sample
    status = slider.check_state(z, p)
    if status != 0:
        return record[:0], status, 0, z
    # twice the trapezoid of e^2 in units of the sample period, against twice the whole run's
    # samples times the bound's square (inf: never)
    stop_square_sum = 2.0 * samples * stop_at_rms * stop_at_rms * (1.0 + ABANDON_MARGIN)
    square_sum = 0.0
    previous_square = 0.0
    phases = phase_starts.shape[0]
    for phase in range(phases):
        plant = plant_variants[phase_variants[phase]]
        last = phase_starts[phase + 1] if phase + 1 < phases else samples + 1
        for k in range(phase_starts[phase], last):
            time = k * sample_period
            reference = reference_at(segments, time)
            tension = plant_model.interaction_force(time, z[0], plant)
            row = min(k, noise.shape[0] - 1)
            measured_position = measure(
                z[0], sensors[POSITION_RESOLUTION], sensors[POSITION_NOISE], noise[row, 0]
            )
            measured_pressure = measure(
                z[2], sensors[PRESSURE_RESOLUTION], sensors[PRESSURE_NOISE], noise[row, 1]
            )
            measured_tension = measure(
                tension, sensors[FORCE_RESOLUTION], sensors[FORCE_NOISE], noise[row, 2]
            )
            exact_states = (0.0, 0.0, 0.0, 0.0)
            if exact:
                accel = _outlined_acceleration(time, z[0], z[1], z[2], plant)
                rate = (
                    plant_model.interaction_force(time + _RATE_STEP, z[0] + z[1] * _RATE_STEP, plant)
                    - plant_model.interaction_force(time - _RATE_STEP, z[0] - z[1] * _RATE_STEP, plant)
                ) / (2 * _RATE_STEP)
                exact_states = (z[0], z[1], accel, rate)
                measured_position, measured_pressure, measured_tension = z[0], z[2], tension
            if fault_count > 0:
                readings[0], readings[1], readings[2] = measured_position, measured_pressure, measured_tension
                apply_sensor_faults(faults, k, burst_noise, held, readings, previous)
                measured_position, measured_pressure, measured_tension = readings[0], readings[1], readings[2]
            command, surface = controller_step(
                law,
                gains,
                coefficients,
                state,
                time,
                measured_position,
                measured_pressure,
                measured_tension,
                reference,
                sample_period,
                p_model,
                exact,
                exact_states,
            )
            if dac > 0.0:
                command = quantize(command, dac)
            applied = delayed_command(history, k, delay, command)
            write_sample(
                record[k], time, z, plant_model.saturate_command(applied, p), reference,
                measured_position, measured_pressure, measured_tension, surface, tension,
            )  # fmt: skip
            deviation = z[0] - reference[0]
            square = deviation * deviation
            if k > 0:
                square_sum += square + previous_square
            previous_square = square
            if k == samples:
                break
            if square_sum > stop_square_sum:
                return record[: k + 1], ABANDONED, k * steps, z
            valve_command, lag = applied, lag_rate
            if shaped:
                limit = plant.valve.max_command
                spool = play(min(max(applied, -limit), limit), spool, valve_hysteresis)
                valve_command = dead_band(spool, valve_dead_band, limit)
            if fault_count > 0:
                lag, stuck = valve_faults_at(faults, k, lag_rate)
                if stuck:  # the valve's target is where it is: held exactly, at any lag
                    valve_command = z[slider.VALVE]
            late = jitter[k] if jittered else 0
            # The sample in (at most) two parts: when the update comes late, its first `late`
            # steps hold the target before; then the new target. One call site of the
            # integrator, not two: each is a whole inlined copy of the plant (compile time).
            for part in range(0 if late > 0 else 1, 2):
                if part == 0:
                    start, held_command, count, done = time, target, late, 0
                else:
                    start, held_command, count, done = time + late * dt, valve_command, steps - late, late
                status, taken = slider.advance(
                    start, held_command, lag, plant, dt, a, b, c, stages, count, rates, z, no_record, 0, 0
                )
                if status != 0:
                    return record[: k + 1], status, k * steps + done + taken, z
            target = valve_command
    return record, 0, samples * steps, z


def with_valve_bandwidth(plant: PlantParameters, bandwidth: float | None) -> PlantParameters:
    """``plant`` with its valve's corner frequency set to ``bandwidth`` [Hz] (``None``: as it is)."""
    if bandwidth is None:
        return plant
    if not (math.isfinite(bandwidth) and bandwidth >= 0.0):
        raise ValueError(f"the valve bandwidth must be zero or positive (got {bandwidth!r} Hz)")
    import dataclasses

    return plant.replace(valve=dataclasses.replace(plant.valve, bandwidth=float(bandwidth)))


def _compiled_for(function, params):  # noqa: ANN001, ANN202 - a numba dispatcher and its compiled entry
    """``function`` (a compiled function of ``(float, float, float, float, params)``) as
    the compiled entry for this kind of ``params``, once it has been compiled for it: the
    same machine code, called without the dispatcher working out the arguments' types
    (13-33 us a call of a plant's tree, 1 us without; the root find calls it about ten
    times). Before the first compilation, and without the compiler, ``function`` itself."""
    if not JIT_ENABLED:
        return function
    from numba import types

    compiled = function.overloads.get((types.float64,) * 4 + (numba_type(params),))
    return function if compiled is None else compiled.entry_point


def resting_state(plant: PlantParameters, contraction: float) -> np.ndarray:
    """The slider's state at rest at ``contraction`` [m]: zero velocity, the gauge pressure
    [Pa] whose force holds the load there (0 at the hard stop when nothing pulls harder)
    and a closed valve."""
    params = plant.compiled() if isinstance(plant, PlantParameters) else plant
    # the outlined copy, which the affine form compiles anyway: one compilation fewer
    net_force = _compiled_for(plant_model._outlined_net_force, params)

    def net(pressure: float) -> float:
        return net_force(0.0, contraction, 0.0, pressure, params)

    low, high = 0.0, params.fluid.supply_pressure
    if net(low) >= 0.0:
        if contraction > 0.0:
            raise ValueError(
                f"the plant cannot rest at {contraction * 1e3:.4g} mm: it contracts further even "
                "unpressurized; start the reference lower"
            )
        return slider.initial_state(contraction)
    if net(high) < 0.0:
        raise ValueError(
            f"the plant cannot hold {contraction * 1e3:.4g} mm at rest even at the supply pressure "
            f"({high / 1e3:.4g} kPa gauge); start the reference lower or lighten the load"
        )
    pressure = brentq(net, low, high, xtol=1e-9 * max(high, params.fluid.atmospheric_pressure))
    return slider.initial_state(contraction, 0.0, pressure)


class _Remembered:
    """The last few values of a costly pure function, by key, shared by the threads of a
    batch or sweep (whose runs of one drawn stand, under several laws, scenarios or gains,
    need the same resting state and the same seeded noise)."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.values: dict[object, object] = {}
        self.lock = threading.Lock()

    def get(self, key: object, make):  # noqa: ANN001, ANN202 - any pure function of the key
        with self.lock:
            value = self.values.get(key)
        if value is None:
            value = make()
            with self.lock:
                if len(self.values) >= self.size:
                    self.values.pop(next(iter(self.values)))  # the oldest
                self.values[key] = value
        return value


_RESTING_STATES = _Remembered(32)
_NOISE = _Remembered(8)  # 0.5 MB each for 20,000 samples


def _remembered_resting_state(params, contraction: float) -> np.ndarray:  # noqa: ANN001 - a compiled plant
    """:func:`resting_state` (a copy), remembered by the compiled plant's values; a plant
    whose values cannot be hashed is worked out each time."""
    try:
        key = (type(params), params, float(contraction))
        hash(key)
    except TypeError:
        return resting_state(params, contraction)
    return _RESTING_STATES.get(key, lambda: resting_state(params, contraction)).copy()


def _remembered_noise(sensors: SensorSettings, samples: int, seed: int) -> np.ndarray:
    """:func:`famsim.signal.noise_for`, remembered by ``(samples, seed)`` when a sensor is
    noisy (which is all it depends on). The array is shared: the compiled loop only reads it."""
    if not sensors.noisy:
        return noise_for(sensors, samples, seed)
    return _NOISE.get((int(samples), int(seed)), lambda: noise_for(sensors, samples, seed))


@dataclass
class ClosedLoopResult:
    """One closed-loop run, sampled at the controller's rate.

    ``record`` has one row per sample and the columns named by this module's constants;
    the properties below name them. ``status``, ``message``, ``failure_time`` [s] and
    ``failure_state`` say how the run ended (DESIGN.md principle 6). A run abandoned on
    ``stop_at_rms`` (:func:`simulate_closed_loop`, status ``ABANDONED``) has its record up to
    where it stopped and ``rms_error_bound`` [m], the lower bound of the whole run's RMS
    error it stopped on (NaN for any other run).
    """

    record: np.ndarray
    status: Status
    message: str
    sample_period: float
    failure_time: float = math.nan
    failure_state: np.ndarray = field(default_factory=lambda: np.full(slider.STATE_COUNT, np.nan))
    rms_error_bound: float = math.nan

    @property
    def ok(self) -> bool:
        return self.status == Status.SUCCESS

    def column(self, index: int) -> np.ndarray:
        return self.record[:, index]

    @property
    def time(self) -> np.ndarray:
        """[s]"""
        return self.record[:, TIME]

    @property
    def contraction(self) -> np.ndarray:
        """True contraction [m]."""
        return self.record[:, CONTRACTION]

    @property
    def desired(self) -> np.ndarray:
        """Desired contraction [m]."""
        return self.record[:, DESIRED]

    @property
    def desired_velocity(self) -> np.ndarray:
        """[m/s]"""
        return self.record[:, DESIRED_VELOCITY]

    @property
    def error(self) -> np.ndarray:
        """Tracking error ``e = x - x_D`` [m] of the true contraction."""
        return self.record[:, CONTRACTION] - self.record[:, DESIRED]

    @property
    def command(self) -> np.ndarray:
        """Command applied from each sample on [V]."""
        return self.record[:, COMMAND]

    @property
    def pressure(self) -> np.ndarray:
        """Gauge pressure [Pa]."""
        return self.record[:, PRESSURE]

    @property
    def surface(self) -> np.ndarray:
        """The law's sliding surface (or LIC residual, PID error) at each sample."""
        return self.record[:, SURFACE]

    @property
    def tension(self) -> np.ndarray:
        """True load-cell tension [N]."""
        return self.record[:, TENSION]

    @property
    def valve(self) -> np.ndarray:
        """The command the valve has reached at each sample [V] (its lag's state)."""
        return self.record[:, VALVE]


def simulate_closed_loop(
    plant: PlantParameters,
    controller: Controller,
    trajectory: Trajectory,
    *,
    sensors: SensorSettings,
    dt: float,
    duration: float | None = None,
    seed: int = 0,
    method: str = "rk4",
    initial_state: np.ndarray | None = None,
    valve_bandwidth: float | None = None,
    faults: Sequence[Fault] = (),
    raise_on_failure: bool = False,
    stop_at_rms: float = math.inf,
) -> ClosedLoopResult:
    """Run ``plant`` under ``controller`` tracking ``trajectory``.

    Parameters
    ----------
    plant : the simulated stand
    controller : law, gains, sample period and estimator
    trajectory : the desired contraction
    sensors : the stand's sensors (``SensorSettings()`` for ideal ones)
    dt : integrator step [s]; the controller's sample period must be a whole multiple
    duration : [s], default the trajectory's; a whole number of sample periods
    seed : seeds the sensor noise; the same seed gives the same run
    method : fixed-step integrator (:data:`famsim.integrate.METHODS`)
    initial_state : the slider's state (:mod:`famsim.rigs.slider`); default: at rest at the
        trajectory's start (:func:`resting_state`)
    valve_bandwidth : [Hz] when given, replaces the stand's ``valve.bandwidth``: the valve
        reaches a held command as a first-order lag with this corner frequency (0: at once;
        a state of the rig, :mod:`famsim.rigs.slider`).
    faults : :class:`famsim.faults.Fault` s injected into the run, switching at sample
        boundaries (see :mod:`famsim.faults` for what each does); sensor faults need the
        stand's estimator, not an exact one. Without faults the run is exactly the run
        without this argument.
    raise_on_failure : raise :class:`famsim.simulate.SimulationError` for a run that does
        not complete (an abandoned one included)
    stop_at_rms : [m] abandon the run as soon as its RMS tracking error over the whole
        duration (:func:`famsim.metrics.rms_error` with the time, the number a search
        compares) is sure to end above this: the running trapezoid of the squared error
        over the whole duration is a lower bound of the mean square, and the run stops at
        the first sample where it exceeds ``stop_at_rms^2`` (by a relative
        :data:`ABANDON_MARGIN`). The result then has status ``ABANDONED``, its record up to
        that sample (the full run's first rows, bit for bit) and ``rms_error_bound``.
        Default ``inf``: never; the run is then exactly the run without this argument
    """
    sample_period = controller.sample_period
    steps = steps_per_sample(sample_period, dt, "controller sample period")
    duration = trajectory.duration if duration is None else float(duration)
    samples = steps_per_sample(duration, sample_period, "run duration") if duration > 0 else 0
    if samples < 1:
        raise ValueError(f"the run must last at least one sample period ({sample_period:g} s)")
    plant = with_valve_bandwidth(plant, valve_bandwidth)
    params = plant.compiled()
    if initial_state is None:
        initial_state = _remembered_resting_state(params, trajectory.initial_position)
    z0 = np.ascontiguousarray(initial_state, dtype=float)
    stop_at_rms = float(stop_at_rms)
    if not stop_at_rms > 0.0:
        raise ValueError(
            f"stop_at_rms must be a positive RMS error in m, or inf for never (got {stop_at_rms!r})"
        )
    a, b, c, stages = integration_method(method).padded()
    noise = _remembered_noise(sensors, samples + 1, seed)
    gains = controller.gain_vector()
    # the law's saturation and anti-windup act at the tighter of its own limit and the valve's
    gains[MAX_COMMAND_GAIN] = min(gains[MAX_COMMAND_GAIN], plant.valve.max_command)
    faults = tuple(faults)
    if faults:
        if controller.estimator.exact and any(
            fault.kind in SENSOR_KINDS for fault in faults if isinstance(fault, Fault)
        ):
            raise ValueError(
                "sensor faults act on the readings, which an exact estimator does not use (it hands the "
                "law the plant's true states); give the controller the stand's estimator"
            )
        encoded = encode_faults(faults, plant, sample_period=sample_period, samples=samples, dt=dt, seed=seed)
    else:
        encoded = no_faults(plant)
    record, status_code, failed_step, failed_state = run_closed_loop(
        controller.model_tree(params),
        z0,
        trajectory.segments,
        controller.code,
        gains,
        controller.filter_coefficients(),
        controller.estimator.exact,
        sensors.to_vector(),
        noise,
        samples,
        steps,
        dt,
        a,
        b,
        c,
        stages,
        encoded.table,
        encoded.burst_noise,
        plant_list(tuple(encoded.plant_variants)),
        encoded.phase_starts,
        encoded.phase_variants,
        jitter_steps(sensors, samples + 1, dt, steps, seed),
        stop_at_rms,
    )
    status = Status(int(status_code))
    failed = status != Status.SUCCESS
    failure_time = failed_step * dt if failed else math.nan
    failure_state = np.array(failed_state) if failed else np.full(slider.STATE_COUNT, np.nan)
    message = _failure_message(status, failure_time, failure_state)
    bound = math.nan
    if status == Status.ABANDONED:
        error = record[:, CONTRACTION] - record[:, DESIRED]
        bound = math.sqrt(float(np.trapezoid(error**2, record[:, TIME])) / (samples * sample_period))
        message = (
            f"abandoned at t = {failure_time:.6g} s of {samples * sample_period:.6g} s: its RMS error "
            f"over the whole run is already at least {bound:.6g} m, above the bound {stop_at_rms:.6g} m"
        )
    result = ClosedLoopResult(
        record,
        status,
        message,
        sample_period,
        failure_time,
        failure_state,
        bound,
    )
    if raise_on_failure and failed:
        raise SimulationError(result)  # type: ignore[arg-type]
    return result
