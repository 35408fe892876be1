"""The sampled-data closed loop of the antagonistic joint: a joint law on a simulated stand.

As :mod:`famsim.closed_loop` for the slider: every sample the sensors read the angle and
both pressures, the controller (:mod:`famsim.control.joint`) computes two commands, and
they are held over a whole number of integrator steps (N samples later with
``delay_samples = N``, 0 V before: :func:`famsim.signal.delayed_command`). The valve lag is part of the rig's state. Everything per sample
runs in one compiled loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from famsim._jit import njit
from famsim.control.joint import (
    CONTROLLER_STATE,
    JointController,
    joint_controller_settle,
    joint_controller_step,
)
from famsim.integrate import method as integration_method
from famsim.rigs import antagonist as rig
from famsim.signal import check_delay_samples, delayed_command, measure
from famsim.simulate import steps_per_sample
from famsim.trajectory import Trajectory, reference_at

(
    TIME,
    ANGLE,
    RATE,
    FLEXOR_PRESSURE,
    EXTENSOR_PRESSURE,
    FLEXOR_COMMAND,
    EXTENSOR_COMMAND,
    DESIRED,
    DESIRED_RATE,
    FLEXOR_TENSION,
    EXTENSOR_TENSION,
    SURFACE,
    MEASURED_ANGLE,
) = range(13)
RECORD_COLUMNS = 13
ANGLE_RESOLUTION, ANGLE_NOISE, PRESSURE_RESOLUTION, PRESSURE_NOISE, DELAY_SAMPLES = range(5)


@dataclass(frozen=True)
class JointSensors:
    """The joint stand's sensors: an encoder (``angle_resolution`` [rad], white noise of
    ``angle_noise`` [rad]), two pressure transducers (``pressure_resolution``,
    ``pressure_noise`` [Pa]), and ``delay_samples`` (0 to
    :data:`famsim.signal.MAX_DELAY_SAMPLES`) of computational delay: the commands computed at
    sample k act over sample k + N."""

    angle_resolution: float = 0.0
    angle_noise: float = 0.0
    pressure_resolution: float = 0.0
    pressure_noise: float = 0.0
    delay_samples: int = 0

    def __post_init__(self) -> None:
        try:
            check_delay_samples(self.delay_samples, "`sensors.delay_samples`")
        except ValueError as error:
            from famsim.config import ConfigError

            raise ConfigError(str(error)) from None

    def to_vector(self) -> np.ndarray:
        return np.array(
            [
                self.angle_resolution,
                self.angle_noise,
                self.pressure_resolution,
                self.pressure_noise,
                float(self.delay_samples),
            ]
        )


@njit(inline="never")
def _model_acceleration(time: float, z, p) -> float:
    torque = rig.net_torque(time, z[0], z[1], z[2], z[3], p)
    return rig._stopped_acceleration(z[0], z[1], torque, p)


@njit(inline="never")
def _controller_step(
    law: int,
    gains,
    coefficients,
    state,
    time: float,
    angle: float,
    flexor_pressure: float,
    extensor_pressure: float,
    reference,
    sample_period: float,
    p_model,
    exact: bool,
    exact_states,
):
    """The joint law's sample, compiled once and called once per sample (not inlined): its
    model (the affine form, the observer's torque) is most of the loop's compile time."""
    return joint_controller_step(
        law,
        gains,
        coefficients,
        state,
        time,
        angle,
        flexor_pressure,
        extensor_pressure,
        reference,
        sample_period,
        p_model,
        exact,
        exact_states,
    )


@njit(inline="never")
def _tensions(angle: float, rate: float, flexor_pressure: float, extensor_pressure: float, p):
    """The recorded tendon tensions, compiled once and called once per sample (compile time)."""
    return rig.tensions(angle, rate, flexor_pressure, extensor_pressure, p)


@njit(inline="never", nogil=True)
def run_joint_loop(
    p,
    p_model,
    z0,
    segments,
    law: int,
    gains,
    coefficients,
    exact: bool,
    sensors,
    noise,
    samples: int,
    steps: int,
    dt: float,
    a,
    b,
    c,
    stages: int,
):
    """The compiled loop. Returns ``(record (samples + 1, RECORD_COLUMNS), status, failed
    step, state)``; on a failure the record stops at the last good sample."""
    record = np.full((samples + 1, RECORD_COLUMNS), np.nan)
    z = z0.copy()
    rig.enforce_limits(z, p)
    work = np.zeros((rig.MAX_STAGES + 2, rig.STATE_COUNT))
    state = np.zeros(CONTROLLER_STATE)
    sample_period = steps * dt
    settled = measure(z[0], sensors[ANGLE_RESOLUTION], sensors[ANGLE_NOISE], noise[0, 0])
    joint_controller_settle(coefficients, state, settled)
    delay = int(sensors[DELAY_SAMPLES])
    history_f = np.zeros(max(delay, 1))  # each muscle's commands waiting out the delay
    history_e = np.zeros(max(delay, 1))
    status = rig.check_state(z, p)
    if status != 0:
        return record[:0], status, 0, z
    for k in range(samples + 1):
        time = k * sample_period
        reference = reference_at(segments, time)
        angle = measure(z[0], sensors[ANGLE_RESOLUTION], sensors[ANGLE_NOISE], noise[k, 0])
        flexor_pressure = measure(z[2], sensors[PRESSURE_RESOLUTION], sensors[PRESSURE_NOISE], noise[k, 1])
        extensor_pressure = measure(z[3], sensors[PRESSURE_RESOLUTION], sensors[PRESSURE_NOISE], noise[k, 2])
        exact_states = (0.0, 0.0, 0.0)
        if exact:
            exact_states = (z[0], z[1], _model_acceleration(time, z, p))
            angle, flexor_pressure, extensor_pressure = z[0], z[2], z[3]
        flexor, extensor, surface = _controller_step(
            law,
            gains,
            coefficients,
            state,
            time,
            angle,
            flexor_pressure,
            extensor_pressure,
            reference,
            sample_period,
            p_model,
            exact,
            exact_states,
        )
        applied_f = delayed_command(history_f, k, delay, flexor)
        applied_e = delayed_command(history_e, k, delay, extensor)
        tension_f, tension_e = _tensions(z[0], z[1], z[2], z[3], p)
        out = record[k]
        out[TIME] = time
        out[ANGLE] = z[0]
        out[RATE] = z[1]
        out[FLEXOR_PRESSURE] = z[2]
        out[EXTENSOR_PRESSURE] = z[3]
        out[FLEXOR_COMMAND] = applied_f
        out[EXTENSOR_COMMAND] = applied_e
        out[DESIRED] = reference[0]
        out[DESIRED_RATE] = reference[1]
        out[FLEXOR_TENSION] = tension_f
        out[EXTENSOR_TENSION] = tension_e
        out[SURFACE] = surface
        out[MEASURED_ANGLE] = angle
        if k == samples:
            break
        status, taken = rig.advance(time, applied_f, applied_e, p, dt, a, b, c, stages, steps, z, work)
        if status != 0:
            return record[: k + 1], status, k * steps + taken, z
    return record, 0, samples * steps, z


@dataclass
class JointLoopResult:
    """One closed-loop run of the joint, one row per sample (columns: this module's
    constants). ``status`` 0 is success (else :func:`famsim.rigs.antagonist.check_state`'s
    code), ``message`` says how it ended."""

    record: np.ndarray
    status: int
    message: str
    sample_period: float

    @property
    def ok(self) -> bool:
        return self.status == 0

    def column(self, index: int) -> np.ndarray:
        return self.record[:, index]

    @property
    def time(self) -> np.ndarray:
        return self.record[:, TIME]

    @property
    def angle(self) -> np.ndarray:
        return self.record[:, ANGLE]

    @property
    def desired(self) -> np.ndarray:
        return self.record[:, DESIRED]

    @property
    def error(self) -> np.ndarray:
        """``theta - theta_D`` [rad]."""
        return self.record[:, ANGLE] - self.record[:, DESIRED]


def simulate_joint_closed_loop(
    p: rig.JointParameters,
    controller: JointController,
    trajectory: Trajectory,
    *,
    model: rig.JointParameters,
    sensors: JointSensors = JointSensors(),
    dt: float,
    duration: float | None = None,
    seed: int = 0,
    method: str = "rk4",
    initial_state: np.ndarray | None = None,
) -> JointLoopResult:
    """Run the joint ``p`` under ``controller`` tracking the angle ``trajectory`` [rad].

    ``model`` is what the SMC observes with (the rig without the load it cannot know);
    ``dt`` the integrator step [s] (a whole fraction of the sample period); the run starts
    at rest at the trajectory's first angle with the chambers sharing the controller's
    pressure sum, unless ``initial_state`` is given.
    """
    sample_period = controller.sample_period
    steps = steps_per_sample(sample_period, dt, "controller sample period")
    duration = trajectory.duration if duration is None else float(duration)
    samples = steps_per_sample(duration, sample_period, "run duration")
    if initial_state is None:
        initial_state = rig.resting_state(p, trajectory.initial_position, controller.gains.pressure_sum)
    z0 = np.ascontiguousarray(initial_state, dtype=float)
    a, b, c, stages = integration_method(method).padded()
    noisy = sensors.angle_noise > 0.0 or sensors.pressure_noise > 0.0
    noise = (
        np.random.default_rng(seed).standard_normal((samples + 1, 3)) if noisy else np.zeros((samples + 1, 3))
    )
    gains = controller.gains.to_vector()
    from famsim.control.joint import MAX_COMMAND

    # the law saturates at the tighter of its own limit and the valves'
    gains[MAX_COMMAND] = min(gains[MAX_COMMAND], p.flexor.valve.max_command, p.extensor.valve.max_command)
    exact = controller.estimator.exact
    record, status, failed_step, state = run_joint_loop(
        p,
        model,
        z0,
        trajectory.segments,
        controller.code,
        gains,
        controller.estimator.coefficients(sample_period),
        exact,
        sensors.to_vector(),
        noise,
        samples,
        steps,
        dt,
        a,
        b,
        c,
        stages,
    )
    status = int(status)
    message = "completed" if status == 0 else rig.failure_message(status, failed_step * dt, np.asarray(state))
    return JointLoopResult(record, status, message, sample_period)
