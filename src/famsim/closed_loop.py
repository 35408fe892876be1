"""The sampled-data runner: a continuous plant under a discrete controller.

At each sample ``k`` (every ``controller.sample_period``) the sensors read the plant, the
controller computes a command, and the command is held (zero-order hold) over a whole
number of integrator steps; with one sample of computational delay the command computed at
``k`` is applied from ``k + 1``. A sample period that is not a whole multiple of the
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
    SENSOR_KINDS, Fault, apply_sensor_faults, encode_faults, no_faults, valve_faults_at,
)
from famsim.integrate import method as integration_method
from famsim.integrate import plant_advance
from famsim.params import ATMOSPHERIC_PRESSURE, PARAMETER_COUNT, SUPPLY_PRESSURE, PlantParameters, model_parameters
from famsim.signal import (
    DELAY_SAMPLES, FORCE_NOISE, FORCE_RESOLUTION, POSITION_NOISE, POSITION_RESOLUTION, PRESSURE_NOISE,
    PRESSURE_RESOLUTION, SensorSettings, measure, noise_for,
)
from famsim.simulate import SimulationError, Status, _failure_message, steps_per_sample
from famsim.trajectory import Trajectory, reference_at

# Columns of the record the compiled loop writes, one row per sample.
(TIME, CONTRACTION, VELOCITY, PRESSURE, COMMAND, DESIRED, DESIRED_VELOCITY, DESIRED_ACCELERATION, DESIRED_JERK,
 MEASURED_POSITION, MEASURED_PRESSURE, MEASURED_TENSION, SURFACE, TENSION) = range(14)
RECORD_COLUMNS = 14
_RATE_STEP = 1e-6  # [s] central difference of the load-cell force for the exact-state estimator

if JIT_ENABLED:
    from numba.np.unsafe.ndarray import to_fixed_tuple as parameter_tuple
else:
    def parameter_tuple(vector: np.ndarray, length: int) -> tuple[float, ...]:
        """The first ``length`` entries of ``vector`` as a tuple (compiled: numba's to_fixed_tuple)."""
        return tuple(float(value) for value in vector[:length])


@njit(inline="never")
def _outlined_acceleration(time: float, contraction: float, velocity: float, pressure: float, p) -> float:
    """The plant's acceleration for the exact-state estimator, compiled once rather than
    inlined as a second copy of the force model (compilation time)."""
    return plant_model.acceleration(time, contraction, velocity, pressure, p)


@njit(inline="never", nogil=True)
def run_closed_loop(
    p, p_model, z0: np.ndarray, segments: np.ndarray, law: int, gains: np.ndarray, coefficients: np.ndarray,
    exact: bool, sensors: np.ndarray, noise: np.ndarray, samples: int, steps: int, dt: float,
    a: np.ndarray, b: np.ndarray, c: np.ndarray, stages: int, valve_lag: float, faults: np.ndarray,
    burst_noise: np.ndarray, plant_variants: np.ndarray, phase_starts: np.ndarray, phase_variants: np.ndarray,
):
    """The compiled loop. ``valve_lag`` is the valve's first-order decay per integrator step
    (0: the valve follows the command at once). ``faults`` and ``burst_noise`` are
    :class:`famsim.faults.EncodedFaults`' (no rows: no faults). The run goes in phases over
    which the simulated plant is fixed: phase ``i`` starts at sample ``phase_starts[i]`` on
    ``plant_variants[phase_variants[i]]`` (plant faults; a run without them is one phase on
    ``p``). Returns ``(record (samples + 1, RECORD_COLUMNS), status, failed step, failed
    state)``; on a failure the record stops at the last good sample.

    The plant tuple is built from its row once per phase, not chosen per sample: a plant
    chosen per sample cost 7 % of a run without faults (20 s PAM qSMC, 30.1 ms against 28.0
    ms, measured), and the variants as a tuple of tuples indexed at run time cost
    compilation time in proportion to their number (4 s for eight)."""
    record = np.full((samples + 1, RECORD_COLUMNS), np.nan)
    z = z0.copy()
    plant_model.enforce_stop(z, p)
    rates = np.zeros((4, 3))
    no_record = np.empty((0, 3))
    sample_period = steps * dt
    tension = plant_model.interaction_force(0.0, z[0], p)
    state = np.zeros(CONTROLLER_STATE)
    settled_position = measure(z[0], sensors[POSITION_RESOLUTION], sensors[POSITION_NOISE], noise[0, 0])
    settled_tension = measure(tension, sensors[FORCE_RESOLUTION], sensors[FORCE_NOISE], noise[0, 2])
    controller_settle(coefficients, state, settled_position, settled_tension)
    delayed = int(sensors[DELAY_SAMPLES]) == 1
    pending = 0.0
    valve = 0.0  # the command the valve has reached [V] (first-order lag of the held command)
    # Sensor faults: this sample's readings, the sample before's (a stuck sensor holds them; before
    # sample 0, what the estimator settled on) and each stuck sensor's value.
    readings = np.zeros(3)
    previous = np.zeros(3)
    held = np.zeros(faults.shape[0])
    previous[0] = settled_position
    previous[1] = measure(z[2], sensors[PRESSURE_RESOLUTION], sensors[PRESSURE_NOISE], noise[0, 1])
    previous[2] = settled_tension
    fault_count = faults.shape[0]  # without faults, no fault work per sample
    status = plant_model.check_state(z, p)
    if status != 0:
        return record[:0], status, 0, z
    phases = phase_starts.shape[0]
    for phase in range(phases):
        plant = parameter_tuple(plant_variants[phase_variants[phase]], PARAMETER_COUNT)
        last = phase_starts[phase + 1] if phase + 1 < phases else samples + 1
        for k in range(phase_starts[phase], last):
            time = k * sample_period
            reference = reference_at(segments, time)
            tension = plant_model.interaction_force(time, z[0], plant)
            row = min(k, noise.shape[0] - 1)
            measured_position = measure(z[0], sensors[POSITION_RESOLUTION], sensors[POSITION_NOISE], noise[row, 0])
            measured_pressure = measure(z[2], sensors[PRESSURE_RESOLUTION], sensors[PRESSURE_NOISE], noise[row, 1])
            measured_tension = measure(tension, sensors[FORCE_RESOLUTION], sensors[FORCE_NOISE], noise[row, 2])
            exact_states = (0.0, 0.0, 0.0, 0.0)
            if exact:
                accel = _outlined_acceleration(time, z[0], z[1], z[2], plant)
                rate = (plant_model.interaction_force(time + _RATE_STEP, z[0] + z[1] * _RATE_STEP, plant)
                        - plant_model.interaction_force(time - _RATE_STEP, z[0] - z[1] * _RATE_STEP, plant)) / (
                            2 * _RATE_STEP)
                exact_states = (z[0], z[1], accel, rate)
                measured_position, measured_pressure, measured_tension = z[0], z[2], tension
            if fault_count > 0:
                readings[0], readings[1], readings[2] = measured_position, measured_pressure, measured_tension
                apply_sensor_faults(faults, k, burst_noise, held, readings, previous)
                measured_position, measured_pressure, measured_tension = readings[0], readings[1], readings[2]
            command, surface = controller_step(law, gains, coefficients, state, time, measured_position,
                                               measured_pressure, measured_tension, reference, sample_period, p_model,
                                               exact, exact_states)
            applied = command
            if delayed:
                applied = pending
                pending = command
            out = record[k]
            out[TIME] = time
            out[CONTRACTION] = z[0]
            out[VELOCITY] = z[1]
            out[PRESSURE] = z[2]
            out[COMMAND] = plant_model.saturate_command(applied, p)
            out[DESIRED] = reference[0]
            out[DESIRED_VELOCITY] = reference[1]
            out[DESIRED_ACCELERATION] = reference[2]
            out[DESIRED_JERK] = reference[3]
            out[MEASURED_POSITION] = measured_position
            out[MEASURED_PRESSURE] = measured_pressure
            out[MEASURED_TENSION] = measured_tension
            out[SURFACE] = surface
            out[TENSION] = tension
            if k == samples:
                break
            valve_command, lag = applied, valve_lag
            if fault_count > 0:
                lag, stuck = valve_faults_at(faults, k, valve_lag)
                if stuck:  # the valve's target is where it is: held exactly, at any lag
                    valve_command = valve
            status, taken, valve = plant_advance(time, valve_command, valve, lag, plant, dt, a, b, c, stages, steps,
                                                 rates, z, no_record, 0, 0)
            if status != 0:
                return record[: k + 1], status, k * steps + taken, z
    return record, 0, samples * steps, z


def _valve_lag(bandwidth: float, dt: float) -> float:
    if not (math.isfinite(bandwidth) and bandwidth >= 0.0):
        raise ValueError(f"the valve bandwidth must be zero or positive (got {bandwidth!r} Hz)")
    return 0.0 if bandwidth == 0.0 else math.exp(-2.0 * math.pi * bandwidth * dt)


def resting_state(p: np.ndarray, contraction: float) -> np.ndarray:
    """The state at rest at ``contraction`` [m]: zero velocity and the gauge pressure [Pa]
    whose force holds the load there (0 at the hard stop when nothing pulls harder)."""
    params = model_parameters(p)

    def net(pressure: float) -> float:
        return plant_model.net_force(0.0, contraction, 0.0, pressure, params)

    low, high = 0.0, params[SUPPLY_PRESSURE]
    if net(low) >= 0.0:
        if contraction > 0.0:
            raise ValueError(f"the plant cannot rest at {contraction * 1e3:.4g} mm: it contracts further even "
                             "unpressurized; start the reference lower")
        return np.array([contraction, 0.0, 0.0])
    if net(high) < 0.0:
        raise ValueError(
            f"the plant cannot hold {contraction * 1e3:.4g} mm at rest even at the supply pressure "
            f"({high / 1e3:.4g} kPa gauge); start the reference lower or lighten the load")
    pressure = brentq(net, low, high, xtol=1e-9 * max(high, params[ATMOSPHERIC_PRESSURE]))
    return np.array([contraction, 0.0, pressure])


@dataclass
class ClosedLoopResult:
    """One closed-loop run, sampled at the controller's rate.

    ``record`` has one row per sample and the columns named by this module's constants;
    the properties below name them. ``status``, ``message``, ``failure_time`` [s] and
    ``failure_state`` say how the run ended (DESIGN.md principle 6).
    """

    record: np.ndarray
    status: Status
    message: str
    sample_period: float
    failure_time: float = math.nan
    failure_state: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))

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
    valve_bandwidth: float = 0.0,
    faults: Sequence[Fault] = (),
    raise_on_failure: bool = False,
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
    initial_state : default: at rest at the trajectory's start (:func:`resting_state`)
    valve_bandwidth : [Hz] the valve reaches a held command as a first-order lag with this
        corner frequency (0: at once). [reconstructed] The seed gives no valve dynamics;
        proportional and servo valves of its class have corner frequencies near 100 Hz, and
        without any lag a simulated stand admits gains no real one would.
    faults : :class:`famsim.faults.Fault` s injected into the run, switching at sample
        boundaries (see :mod:`famsim.faults` for what each does); sensor faults need the
        stand's estimator, not an exact one. Without faults the run is exactly the run
        without this argument.
    """
    sample_period = controller.sample_period
    steps = steps_per_sample(sample_period, dt, "controller sample period")
    duration = trajectory.duration if duration is None else float(duration)
    samples = steps_per_sample(duration, sample_period, "run duration") if duration > 0 else 0
    if samples < 1:
        raise ValueError(f"the run must last at least one sample period ({sample_period:g} s)")
    vector = plant.to_vector()
    params = model_parameters(vector)
    if initial_state is None:
        initial_state = resting_state(vector, trajectory.initial_position)
    z0 = np.ascontiguousarray(initial_state, dtype=float)
    a, b, c, stages = integration_method(method).padded()
    noise = noise_for(sensors, samples + 1, seed)
    gains = controller.gain_vector()
    # the law's saturation and anti-windup act at the tighter of its own limit and the valve's
    gains[MAX_COMMAND_GAIN] = min(gains[MAX_COMMAND_GAIN], plant.valve.max_command)
    valve_lag = _valve_lag(valve_bandwidth, dt)
    faults = tuple(faults)
    if faults:
        if controller.estimator.exact and any(fault.kind in SENSOR_KINDS for fault in faults if isinstance(fault, Fault)):
            raise ValueError("sensor faults act on the readings, which an exact estimator does not use (it hands the "
                             "law the plant's true states); give the controller the stand's estimator")
        encoded = encode_faults(faults, params, sample_period=sample_period, samples=samples, dt=dt, seed=seed,
                                valve_bandwidth=valve_bandwidth)
    else:
        encoded = no_faults(params)
    record, status_code, failed_step, failed_state = run_closed_loop(
        params, controller.model_tuple(), z0, trajectory.segments, controller.code, gains,
        controller.filter_coefficients(), controller.estimator.exact, sensors.to_vector(), noise, samples, steps,
        dt, a, b, c, stages, valve_lag, encoded.table, encoded.burst_noise, encoded.plant_variants,
        encoded.phase_starts, encoded.phase_variants,
    )
    status = Status(int(status_code))
    failed = status != Status.SUCCESS
    failure_time = failed_step * dt if failed else math.nan
    failure_state = np.array(failed_state) if failed else np.full(3, np.nan)
    result = ClosedLoopResult(record, status, _failure_message(status, failure_time, failure_state), sample_period,
                              failure_time, failure_state)
    if raise_on_failure and failed:
        raise SimulationError(result)  # type: ignore[arg-type]
    return result
