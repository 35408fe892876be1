"""``famsim stand run JOINT_EXPERIMENT``: a joint law on a joint trajectory, on a stand, in real time.

The law, its gains, the co-contraction and the trajectory come from the joint experiment
file exactly as ``famsim run`` builds them (:func:`famsim.experiments.joint.run_one`); the
stand is a :class:`~famsim.hardware.stand.HardwareStand` of two channels, the flexor on 0 and
the extensor on 1. Each sample the loop of :mod:`famsim.hardware.run` runs: it wakes at its
absolute deadline, takes the newest measurement (angle, both pressures and tensions), checks
the watchdog and the limits (:class:`JointSafetyLimits`), computes both commands with the
joint's compiled controller step (:class:`JointStep`, the very
:func:`famsim.control.joint.joint_controller_step` the joint's closed loop runs) and sends
them; its log rows go through the same ring buffer. Any stop vents both muscles.

``log.csv`` and ``log.parquet`` hold one column set per muscle (:data:`JOINT_LOG_COLUMNS`):
``famsim fit dynamic`` reads a slider's log only, so these are the documented columns of a
joint's log, not a fit's input; each muscle's contraction is the rig's kinematics of the
measured angle (``x_f = x0_f + r theta``, ``x_e = x0_e - r theta``).
"""

from __future__ import annotations

import io
import math
import signal
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from famsim.config import ConfigError, to_si
from famsim.control.joint import (
    CONTROLLER_STATE,
    JOINT_LAWS,
    MAX_COMMAND,
    JointGains,
    joint_controller_settle,
    joint_controller_step,
)
from famsim.experiments.joint import (
    METRIC_UNITS,
    JointExperimentSpec,
    JointLaw,
    JointRun,
    JointTrajectory,
    _activity,
    _metrics,
)
from famsim.files import atomic_write_bytes, atomic_write_text, column_name, write_csv, write_json
from famsim.hardware import protocol as wire
from famsim.hardware.realtime import (
    quieter_interpreter,
    release_realtime,
    request_realtime,
    thread_usage,
)
from famsim.hardware.run import RingLog, loop_times, run_status, run_timing, timing_figure, timing_lines
from famsim.hardware.stand import HardwareStand
from famsim.rigs import joint_loop
from famsim.simulate import steps_per_sample
from famsim.trajectory import reference_at

# ---- safety limits ---------------------------------------------------------------------------------
JOINT_SAFETY_KEYS = {
    "angle_min": "rad",
    "angle_max": "rad",
    "pressure_max": "Pa",
    "command_rate_max": "V/s",
    "watchdog_samples": "",
    "stale_samples": "",
}
"""The optional ``[safety]`` table of a joint experiment file, each key with its SI unit
(the keys: :data:`famsim.experiments.joint.SAFETY_KEYS`)."""


@dataclass(frozen=True)
class JointSafetyLimits:
    """What stops a joint's run: the measured angle outside ``[angle_min, angle_max]`` [rad],
    either measured pressure above ``pressure_max`` [Pa] gauge, either command changing
    faster than ``command_rate_max`` [V/s], no new measurement for ``watchdog_samples``
    samples, or the stand holding a command more than ``stale_samples`` older than the newest."""

    angle_min: float
    angle_max: float
    pressure_max: float
    command_rate_max: float
    watchdog_samples: int = 20
    stale_samples: int = 20

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def joint_safety_limits(spec: JointExperimentSpec) -> JointSafetyLimits:
    """The file's ``[safety]``, each key left out taken from the rig: its hard stops widened
    by 5% of their span each way (the encoder's count and noise aside, the angle cannot pass
    a stop), 5% over the larger of either muscle's supply and rated pressures, and a full
    swing of the valves' command range in one sample."""
    rig = spec.rig
    span = rig.angle_max - rig.angle_min
    muscles = (rig.flexor, rig.extensor)
    max_command = max(m.valve.max_command for m in muscles)
    values: dict = {
        "angle_min": rig.angle_min - 0.05 * span,
        "angle_max": rig.angle_max + 0.05 * span,
        "pressure_max": 1.05 * max(max(m.fluid.supply_pressure, m.fluid.rated_pressure) for m in muscles),
        "command_rate_max": 2.0 * max_command / spec.sample_period,
        "watchdog_samples": 20,
        "stale_samples": 20,
    }
    examples = {"rad": '"45 deg"', "Pa": '"600 kPa"', "V/s": '"2000 V/s"'}
    for key, raw in spec.safety.items():
        unit = JOINT_SAFETY_KEYS[key]  # the keys were checked when the file was read
        where = f"{spec.source}: `safety.{key}`"
        if unit == "":
            if isinstance(raw, bool) or not isinstance(raw, int) or raw < 1:
                raise ConfigError(f"{where} ({raw!r}) must be a whole number of samples, at least 1")
            values[key] = raw
        else:
            values[key] = to_si(raw, unit, f"safety.{key}", examples[unit])
    if not values["angle_min"] < values["angle_max"]:
        raise ConfigError(f"{spec.source}: `safety.angle_min` must be below `safety.angle_max`")
    if values["pressure_max"] <= 0.0 or values["command_rate_max"] <= 0.0:
        raise ConfigError(
            f"{spec.source}: `safety.pressure_max` and `safety.command_rate_max` must be positive"
        )
    return JointSafetyLimits(**values)


# ---- the controller, one sample at a time ----------------------------------------------------------
class JointStep:
    """A joint law's compiled per-sample step, as the joint's closed loop calls it
    (:func:`famsim.rigs.joint_loop.run_joint_loop`): the same gain vector (the command limit
    the tighter of the law's and the valves'), estimator coefficients, model and sample
    period, on the measured angle and pressures (never the exact states: a stand has none)."""

    def __init__(self, spec: JointExperimentSpec, law: JointLaw, gains: JointGains) -> None:
        model = spec.rig.parameters()
        self.code = JOINT_LAWS[law.law].code
        self.gains = gains.to_vector()
        self.gains[MAX_COMMAND] = min(
            self.gains[MAX_COMMAND], spec.rig.flexor.valve.max_command, spec.rig.extensor.valve.max_command
        )
        self.coefficients = spec.estimator.coefficients(spec.sample_period)
        steps = steps_per_sample(spec.sample_period, spec.integrator_step, "controller sample period")
        self.sample_period = steps * spec.integrator_step  # the joint loop's
        self.model = model
        self.limit = float(self.gains[MAX_COMMAND])

    def init(self, angle: float) -> np.ndarray:
        """The controller's state at rest at the first measured ``angle`` [rad]."""
        state = np.zeros(CONTROLLER_STATE)
        joint_controller_settle(self.coefficients, state, float(angle))
        return state

    def step(
        self,
        state: np.ndarray,
        time: float,
        angle: float,
        flexor_pressure: float,
        extensor_pressure: float,
        reference: tuple[float, float, float, float],
    ) -> tuple[float, float]:
        """``(u_f, u_e)`` [V] for the sample at ``time`` [s]; ``state`` advanced in place."""
        flexor, extensor, _ = joint_controller_step(
            self.code,
            self.gains,
            self.coefficients,
            state,
            time,
            angle,
            flexor_pressure,
            extensor_pressure,
            reference,
            self.sample_period,
            self.model,
            False,
            (0.0, 0.0, 0.0),
        )
        return flexor, extensor


# ---- the log -------------------------------------------------------------------------------------
JOINT_TRACE_COLUMNS = (
    ("time", "s"),
    ("flexor command", "V"),  # held by the stand from this sample to the next
    ("extensor command", "V"),
    ("angle", "rad"),
    ("flexor pressure", "Pa"),
    ("extensor pressure", "Pa"),
    ("flexor force", "N"),
    ("extensor force", "N"),
    ("desired", "rad"),
    ("desired rate", "rad/s"),
    ("computed flexor command", "V"),
    ("computed extensor command", "V"),
    ("sequence", "1"),
    ("stand time", "s"),
    ("fresh", "1"),
    ("wakeup latency", "s"),
    ("compute", "s"),
)
(
    J_TIME,
    J_HELD_F,
    J_HELD_E,
    J_ANGLE,
    J_PRESSURE_F,
    J_PRESSURE_E,
    J_FORCE_F,
    J_FORCE_E,
    J_DESIRED,
    J_DESIRED_RATE,
    J_COMPUTED_F,
    J_COMPUTED_E,
    J_SEQUENCE,
    J_STAND_TIME,
    J_FRESH,
    J_WAKE,
    J_COMPUTE,
) = range(len(JOINT_TRACE_COLUMNS))
JOINT_LOG_COLUMNS = (
    "time [s]",
    "angle [rad]",
    "flexor command [V]",
    "flexor pressure [kPa]",
    "flexor contraction [mm]",
    "flexor force [N]",
    "extensor command [V]",
    "extensor pressure [kPa]",
    "extensor contraction [mm]",
    "extensor force [N]",
)
"""A joint's log.csv: the time, the measured angle, then per muscle the command held from the
sample on, its pressure, its contraction (the kinematics of the measured angle) and its tension."""


def joint_log_columns(samples: np.ndarray, spec: JointExperimentSpec) -> dict[str, np.ndarray]:
    """log.csv's columns from the stand's samples (:data:`famsim.hardware.stand.TABLE_COLUMNS`)."""
    rig = spec.rig
    angle = samples[:, 3]
    values = (
        samples[:, 0],
        angle,
        samples[:, 1],
        samples[:, 2] * 1e-3,
        (rig.flexor_precontraction + rig.pulley_radius * angle) * 1e3,
        samples[:, 4],
        samples[:, 5],
        samples[:, 6] * 1e-3,
        (rig.extensor_precontraction - rig.pulley_radius * angle) * 1e3,
        samples[:, 7],
    )
    return dict(zip(JOINT_LOG_COLUMNS, values))


def _log_line(spec: JointExperimentSpec):  # noqa: ANN202 - a table row -> one line of log.csv
    x0_f, x0_e, r = spec.rig.flexor_precontraction, spec.rig.extensor_precontraction, spec.rig.pulley_radius

    def line(row: np.ndarray) -> str:
        angle = row[3]
        return (
            f"{row[0]:.12g},{angle:.12g},{row[1]:.12g},{row[2] * 1e-3:.12g},{(x0_f + r * angle) * 1e3:.12g},"
            f"{row[4]:.12g},{row[5]:.12g},{row[6] * 1e-3:.12g},{(x0_e - r * angle) * 1e3:.12g},{row[7]:.12g}\n"
        )

    return line


# ---- the run -------------------------------------------------------------------------------------
@dataclass
class JointStandRun:
    """One joint run on a stand: ``entry`` as famsim run's joint results.json holds a run, the
    stop's ``reason`` (empty: ran to the end), the loop's trace, timing, the limits, the run
    as a :class:`~famsim.rigs.joint_loop.JointLoopResult` of what the stand measured, and
    every stand sample received (by sequence)."""

    entry: dict
    reason: str
    trace: np.ndarray
    timing: dict
    limits: JointSafetyLimits
    result: joint_loop.JointLoopResult
    protocol_error: str
    stand_samples: np.ndarray
    pressure_sum: float
    gains_kind: str


class _Stop(Exception):
    pass


def run_joint_on_stand(
    spec: JointExperimentSpec,
    law: JointLaw,
    trajectory: JointTrajectory,
    gains: JointGains,
    gains_kind: str,
    device: str,
    out: Path,
    *,
    realtime: bool = True,
    answer_timeout: float = 2.0,
) -> JointStandRun:
    """Run ``law`` with ``gains`` (their ``pressure_sum`` the co-contraction) on ``trajectory``
    on the joint stand at ``device``; the log streams into ``out/log.csv``. Raises
    :class:`~famsim.hardware.stand.DeviceError` or :class:`~famsim.hardware.protocol.ProtocolError`
    when the stand cannot be started (a slider's stand included)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    limits = joint_safety_limits(spec)
    controller = JointStep(spec, law, gains)
    period = controller.sample_period
    samples = steps_per_sample(trajectory.trajectory.duration, spec.sample_period, "run duration")
    segments = trajectory.trajectory.segments
    start_angle = trajectory.trajectory.initial_position
    # compile (or load) the step and the reference before the stand's clock runs
    warm = controller.init(start_angle)
    controller.step(
        warm,
        0.0,
        start_angle,
        0.5 * gains.pressure_sum,
        0.5 * gains.pressure_sum,
        reference_at(segments, 0.0),
    )
    stand = HardwareStand(
        device, spec.sample_period, answer_timeout=answer_timeout, samples=samples + 1, muscles=2
    )
    turns = 2 * (samples + 1)
    log = RingLog(
        turns,
        out / "log.csv",
        stand,
        columns=len(JOINT_TRACE_COLUMNS),
        header=",".join(JOINT_LOG_COLUMNS) + "\n",
        line=_log_line(spec),
    )
    wake, deadline, ready, sent = loop_times(turns)
    signalled: list[str] = []

    def on_signal(number: int, frame: object) -> None:  # noqa: ARG001
        signalled.append(signal.Signals(number).name)

    previous_handlers = (
        {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
        if threading.current_thread() is threading.main_thread()
        else {}
    )
    scheduling = request_realtime(realtime)
    try:
        stand.reset(spec.noise_seed)  # DeviceError / ProtocolError: nothing written
    except BaseException:
        release_realtime(scheduling)
        for sig, handler in previous_handlers.items():
            signal.signal(sig, handler)
        raise
    log.start()
    switch = quieter_interpreter()
    state = controller.init(stand.latest.position)
    reason, protocol_error = "", ""
    missing = 0
    previous = (0.0, 0.0)
    rate_step = limits.command_rate_max * period
    usage_before = thread_usage()
    try:
        for k in range(turns):
            if k > 0:
                stand.wait()
            now = stand.wake_ns
            latest = stand.latest
            missing = 0 if stand.fresh else missing + 1
            if missing >= limits.watchdog_samples:
                raise _Stop(
                    f"watchdog: no measurement from the stand for {missing} samples "
                    f"({missing * period * 1e3:g} ms)"
                )
            if latest.status & wire.STATUS_RIG_STOPPED:
                raise _Stop(f"the stand reports its rig stopped (status {latest.rig_status})")
            if latest.status & wire.STATUS_VENTED and k > 0:
                why = "its command timeout" if latest.status & wire.STATUS_TIMEOUT else "its own decision"
                raise _Stop(f"the stand vented by {why}")
            if stand.fresh and stand.sequence - latest.command_sequence > limits.stale_samples:
                raise _Stop(
                    f"watchdog: stale sequence: the stand holds command {latest.command_sequence}, "
                    f"{stand.sequence - latest.command_sequence} behind the newest sent ({stand.sequence})"
                )
            angle = latest.position
            flexor_pressure, extensor_pressure = latest.pressure
            if not limits.angle_min <= angle <= limits.angle_max:
                raise _Stop(
                    f"limit: angle {math.degrees(angle):.6g} deg ({angle:.6g} rad) outside "
                    f"[{math.degrees(limits.angle_min):.4g}, {math.degrees(limits.angle_max):.4g}] deg "
                    f"(safety.angle_min/angle_max)"
                )
            for name, pressure in (("flexor", flexor_pressure), ("extensor", extensor_pressure)):
                if pressure > limits.pressure_max:
                    raise _Stop(
                        f"limit: {name} pressure {pressure * 1e-3:.4g} kPa above "
                        f"{limits.pressure_max * 1e-3:.4g} kPa (safety.pressure_max)"
                    )
            time_ = latest.sequence * period
            reference = reference_at(segments, time_)
            if stand.fresh or k == 0:
                commands = controller.step(state, time_, angle, flexor_pressure, extensor_pressure, reference)
            else:  # nothing new: the last commands again (they keep the stand's timeout at bay)
                commands = previous
            if k > 0:
                for name, command, before in zip(("flexor", "extensor"), commands, previous):
                    if abs(command - before) > rate_step:
                        raise _Stop(
                            f"limit: the {name} command changed by {abs(command - before):.4g} V in one "
                            f"sample ({abs(command - before) / period:.4g} V/s, over safety.command_rate_max "
                            f"{limits.command_rate_max:.4g} V/s)"
                        )
            previous = commands
            stand.send(commands[0], second=commands[1])
            wake[k], deadline[k], ready[k], sent[k] = now, stand.deadline_ns, stand.ready_ns, stand.sent_ns
            row = log.row()
            row[J_TIME] = time_
            row[J_HELD_F] = latest.held[0]
            row[J_HELD_E] = latest.held[1]
            row[J_ANGLE] = angle
            row[J_PRESSURE_F] = flexor_pressure
            row[J_PRESSURE_E] = extensor_pressure
            row[J_FORCE_F] = latest.tension[0]
            row[J_FORCE_E] = latest.tension[1]
            row[J_DESIRED] = reference[0]
            row[J_DESIRED_RATE] = reference[1]
            row[J_COMPUTED_F] = commands[0]
            row[J_COMPUTED_E] = commands[1]
            row[J_SEQUENCE] = latest.sequence
            row[J_STAND_TIME] = latest.stand_time_ns * 1e-9
            row[J_FRESH] = 1.0 if stand.fresh else 0.0
            row[J_WAKE] = (now - stand.deadline_ns) * 1e-9
            row[J_COMPUTE] = (stand.sent_ns - stand.ready_ns) * 1e-9
            log.commit()
            if signalled:
                raise _Stop(f"interrupted ({signalled[0]})")
            if latest.sequence >= samples:
                break
        else:
            raise _Stop(f"the stand sent {stand.newest} of {samples} samples in {turns} turns of the loop")
    except _Stop as stop:
        reason = str(stop)
    except wire.ProtocolError as error:
        reason = protocol_error = str(error)
    finally:
        usage_after = thread_usage()
        stand.vent(stop=True)
        stand.close()
        sys.setswitchinterval(switch)
        release_realtime(scheduling)
        for sig, handler in previous_handlers.items():
            signal.signal(sig, handler)
        trace = log.close()
    rows = trace.shape[0]
    timing = run_timing(
        trace,
        J_FRESH,
        (wake, deadline, ready, sent),
        period,
        scheduling,
        stand,
        log,
        (usage_before, usage_after),
    )
    result = _result_from_trace(trace, period, reason)
    status = run_status(reason, protocol_error)
    limit = min(controller.limit, spec.rig.flexor.valve.max_command, spec.rig.extensor.valve.max_command)
    metrics = _metrics(trajectory, result) if rows >= 2 else {}
    activity = _activity(result, limit, spec.rig.valve_bandwidth) if rows >= 2 else {}
    message = reason or f"ran the trajectory to its end ({samples * period:g} s) on {device}"
    entry = JointRun(
        law.name, trajectory.name, gains.pressure_sum, status, message, metrics, activity, gains
    ).to_dict(spec.name)
    samples_received = stand.table[: stand.newest + 1][stand.got[: stand.newest + 1]]
    timing["stand_samples_received"] = int(samples_received.shape[0])
    timing["stand_samples_missing"] = int(stand.newest + 1 - samples_received.shape[0])
    return JointStandRun(
        entry,
        reason,
        trace,
        timing,
        limits,
        result,
        protocol_error,
        samples_received,
        gains.pressure_sum,
        gains_kind,
    )


def _result_from_trace(trace: np.ndarray, period: float, reason: str) -> joint_loop.JointLoopResult:
    """The run as a :class:`~famsim.rigs.joint_loop.JointLoopResult` of what the stand measured
    (the measured angle and pressures stand in for the true ones a stand cannot know), so that
    its metrics come from the same code as ``famsim run``'s. One row per fresh sample."""
    trace = trace[trace[:, J_FRESH] == 1.0]
    record = np.full((trace.shape[0], joint_loop.RECORD_COLUMNS), np.nan)
    record[:, joint_loop.TIME] = trace[:, J_TIME]
    record[:, joint_loop.ANGLE] = record[:, joint_loop.MEASURED_ANGLE] = trace[:, J_ANGLE]
    record[:, joint_loop.FLEXOR_PRESSURE] = trace[:, J_PRESSURE_F]
    record[:, joint_loop.EXTENSOR_PRESSURE] = trace[:, J_PRESSURE_E]
    record[:, joint_loop.FLEXOR_COMMAND] = trace[:, J_HELD_F]
    record[:, joint_loop.EXTENSOR_COMMAND] = trace[:, J_HELD_E]
    record[:, joint_loop.DESIRED] = trace[:, J_DESIRED]
    record[:, joint_loop.DESIRED_RATE] = trace[:, J_DESIRED_RATE]
    record[:, joint_loop.FLEXOR_TENSION] = trace[:, J_FORCE_F]
    record[:, joint_loop.EXTENSOR_TENSION] = trace[:, J_FORCE_E]
    return joint_loop.JointLoopResult(record, 0, reason or "completed", period)


# ---- writing ---------------------------------------------------------------------------------------
def write_joint_outputs(
    spec: JointExperimentSpec,
    run: JointStandRun,
    out: Path,
    device: str,
    simulated: JointRun | None,
    figures: bool = True,
) -> dict:
    """Every file of a joint run in ``out``; returns the comparison with the simulation."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(out)
    columns = joint_log_columns(run.stand_samples, spec)
    write_csv(out / "log.csv", columns)
    buffer = io.BytesIO()
    pq.write_table(pa.table({name: pa.array(v, pa.float64()) for name, v in columns.items()}), buffer)
    atomic_write_bytes(out / "log.parquet", buffer.getvalue())
    write_csv(
        out / "trace.csv",
        {column_name(name, unit): run.trace[:, i] for i, (name, unit) in enumerate(JOINT_TRACE_COLUMNS)},
    )
    write_json(
        out / "results.json",
        {
            "experiment": spec.name,
            "title": spec.title,
            "rig": spec.rig.name,
            "metric_units": METRIC_UNITS,
            "runs": [run.entry],
        },
    )
    timing = dict(run.timing)
    timing["device"] = device
    timing["limits"] = run.limits.to_dict()
    write_json(out / "timing.json", timing)
    stand_rms = run.entry["metrics"].get("rms_error_rad")
    sim_rms = simulated.metrics.get("rms_error_rad") if simulated is not None else None
    relative = None
    if stand_rms is not None and sim_rms and run.entry["status"] == "success":
        relative = (stand_rms - sim_rms) / sim_rms
    comparison = {
        "stand_rms_error_rad": stand_rms,
        "simulated_rms_error_rad": sim_rms,
        "relative_difference": relative,
        "simulated_status": simulated.status if simulated is not None else None,
        "stand_status": run.entry["status"],
        "measurements_missing": run.timing.get("measurements_missing"),
        "missed_deadlines": run.timing.get("missed_deadlines"),
    }
    write_json(out / "comparison.json", comparison)
    names = []
    if figures and run.trace.shape[0] >= 2:
        _overlay(spec, run, simulated, out / "overlay.png")
        timing_figure(run.trace[:, J_WAKE], run.trace[:, J_COMPUTE], spec.sample_period, out / "timing.png")
        names = ["overlay.png", "timing.png"]
    from famsim.report import markdown_to_html

    markdown = _report(spec, run, device, comparison, names)
    atomic_write_text(out / "report.md", markdown)
    atomic_write_text(out / "report.html", markdown_to_html(markdown, f"famsim stand run: {spec.title}"))
    return comparison


def _overlay(spec: JointExperimentSpec, run: JointStandRun, simulated: JointRun | None, path: Path) -> None:
    """Angle, error, both pressures and both commands, on the stand and in famsim run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    runs = [("on the stand", run.result, "-")]
    if simulated is not None and simulated.result is not None:
        runs.append(("famsim run (simulated)", simulated.result, "--"))
    first = run.result
    axes[0].plot(first.time, np.degrees(first.desired), "k:", label="desired")
    for label, result, style in runs:
        record = result.record
        axes[0].plot(result.time, np.degrees(result.angle), style, label=label)
        axes[1].plot(result.time, np.degrees(result.error), style, label=label)
        axes[2].plot(
            result.time, record[:, joint_loop.FLEXOR_PRESSURE] / 1e3, style, label=f"{label}, flexor"
        )
        axes[2].plot(
            result.time, record[:, joint_loop.EXTENSOR_PRESSURE] / 1e3, style, label=f"{label}, extensor"
        )
        axes[3].plot(result.time, record[:, joint_loop.FLEXOR_COMMAND], style, label=f"{label}, flexor")
        axes[3].plot(result.time, record[:, joint_loop.EXTENSOR_COMMAND], style, label=f"{label}, extensor")
    for axis, label in zip(axes, ("angle [deg]", "error [deg]", "pressure [kPa]", "command [V]")):
        axis.set_ylabel(label)
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=7)
    axes[-1].set_xlabel("time [s]")
    e = run.entry
    axes[0].set_title(
        f"{spec.title}\n{e['law']} on {e['trajectory']}, pressure sum {run.pressure_sum / 1e3:g} kPa"
    )
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def _deg(value: float | None) -> str:
    return "-" if value is None else f"{math.degrees(value):.4f} deg"


def _report(
    spec: JointExperimentSpec, run: JointStandRun, device: str, comparison: dict, figures: list[str]
) -> str:
    e = run.entry
    lines = [
        f"# famsim stand run: {spec.title}",
        "",
        f"{e['law']} on {e['trajectory']} at a pressure sum of {run.pressure_sum / 1e3:g} kPa "
        f"({run.gains_kind} gains) on the joint stand at `{device}` (flexor channel 0, extensor 1): "
        f"**{e['status']}**; {e['message']}.",
        "",
        "| metric | on the stand | famsim run (simulated) |",
        "|---|---|---|",
        f"| RMS error | {_deg(comparison['stand_rms_error_rad'])} | {_deg(comparison['simulated_rms_error_rad'])} |",
    ]
    for key in ("max_abs_error_rad", "final_error_rad"):
        lines.append(f"| {key} | {_deg(e['metrics'].get(key))} | |")
    lines.append("")
    if comparison["relative_difference"] is not None:
        t = run.timing
        lines.append(
            f"The RMS error on the stand differs from famsim run's by {comparison['relative_difference']:+.2%}. "
            "The simulator on the wire is the same joint, sensors, noise seed and integrator as famsim run's; "
            "what differs: the stand's error is computed from the measured angle (the encoder's count), "
            "famsim run's from the true one, and a command that misses the stand's next sample "
            f"(missed deadlines: {t.get('missed_deadlines')}, measurements missing: "
            f"{t.get('measurements_missing')}) acts a sample later than in the simulation."
        )
        lines.append("")
    lines += timing_lines(run.timing)
    lines += ["## Safety limits", ""]
    for key, value in run.limits.to_dict().items():
        unit = JOINT_SAFETY_KEYS[key]
        lines.append(f"- {key} = {value:.6g}{' ' + unit if unit else ''}")
    lines.append("")
    for figure in figures:
        lines += [f"![{figure}]({figure})", ""]
    return "\n".join(lines)
