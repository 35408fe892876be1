"""``famsim stand run``: one law on one trajectory of an experiment file, on a stand, in real time.

The law, its gains and the trajectory come from the experiment file exactly as ``famsim
run`` builds them (:mod:`famsim.experiments.run`); the stand is a :class:`HardwareStand`.
Each sample the loop wakes at its absolute deadline, reads the newest measurement, checks
the watchdog and the limits (:class:`SafetyLimits`), computes the command with the compiled
controller step (:meth:`famsim.control.Controller.step_in_place`) and sends it; a row of the
log goes into a preallocated ring buffer that another thread drains to disk. Any stop --
the watchdog, a limit, the stand's own report, Ctrl-C or SIGTERM -- sends the vent command
(every valve to exhaust) and ends the run with its reason; the log up to the stop is written.

``log.csv`` is written as the run goes (whole lines, every few tens of milliseconds), so a
run killed outright still leaves a readable log up to the kill; at the end it is rewritten
atomically with ``log.parquet`` beside it, in the columns ``famsim fit dynamic`` and
``famsim compare`` read (:mod:`famsim.data`).
"""

from __future__ import annotations

import io
import os
import signal
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from famsim.closed_loop import (
    COMMAND,
    CONTRACTION,
    DESIRED,
    DESIRED_VELOCITY,
    MEASURED_POSITION,
    MEASURED_PRESSURE,
    MEASURED_TENSION,
    PRESSURE,
    RECORD_COLUMNS,
    TENSION,
    TIME,
    ClosedLoopResult,
)
from famsim.config import ConfigError, to_si
from famsim.control.controller import Gains
from famsim.experiments.run import RunOutcome, command_limit, controller_for, run_metrics
from famsim.experiments.spec import ExperimentSpec, LawRun, TrajectorySpec
from famsim.files import atomic_write_bytes, column_name, write_csv, write_json
from famsim.hardware import protocol as wire
from famsim.hardware.realtime import (
    lower_this_thread,
    quieter_interpreter,
    release_realtime,
    request_realtime,
    thread_usage,
    timing_summary,
    usage_entries,
)
from famsim.hardware.stand import HardwareStand
from famsim.simulate import Status
from famsim.stand import Measurement
from famsim.trajectory import reference_at

# ---- safety limits ---------------------------------------------------------------------------------
SAFETY_KEYS = {
    "position_min": "m",
    "position_max": "m",
    "pressure_max": "Pa",
    "command_rate_max": "V/s",
    "watchdog_samples": "",
    "stale_samples": "",
}
"""The optional ``[safety]`` table of an experiment file, each key with its SI unit."""


@dataclass(frozen=True)
class SafetyLimits:
    """What stops a run on a stand: the measured contraction outside ``[position_min,
    position_max]`` [m], the measured pressure above ``pressure_max`` [Pa] gauge, a command
    changing faster than ``command_rate_max`` [V/s], no new measurement for
    ``watchdog_samples`` samples in a row, or the stand holding a command more than
    ``stale_samples`` commands older than the newest sent."""

    position_min: float
    position_max: float
    pressure_max: float
    command_rate_max: float
    watchdog_samples: int = 20
    stale_samples: int = 20

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def safety_limits(spec: ExperimentSpec) -> SafetyLimits:
    """The file's ``[safety]``, each key left out taken from the plant's limits: the stroke
    from 10% of the braid's contraction limit below the hard stop to that limit, 5% over
    the larger of the supply and rated pressures, and a full swing of the valve's command
    range in one sample (no limit a law within the valve's range can break)."""
    plant = spec.plant
    table = spec.document.get("safety", {})
    if not isinstance(table, dict):
        raise ConfigError(f"{spec.source}: `safety` must be a table ([safety])")
    limit = plant.geometry.contraction_limit
    values: dict = {
        "position_min": -0.1 * limit,
        "position_max": limit,
        "pressure_max": 1.05 * max(plant.fluid.supply_pressure, plant.fluid.rated_pressure),
        "command_rate_max": 2.0 * plant.valve.max_command / spec.sample_period,
        "watchdog_samples": 20,
        "stale_samples": 20,
    }
    examples = {"m": '"20 mm"', "Pa": '"600 kPa"', "V/s": '"2000 V/s"'}
    for key, raw in table.items():
        unit = SAFETY_KEYS[key]  # the keys were checked when the file was read
        where = f"{spec.source}: `safety.{key}`"
        if unit == "":
            if isinstance(raw, bool) or not isinstance(raw, int) or raw < 1:
                raise ConfigError(f"{where} ({raw!r}) must be a whole number of samples, at least 1")
            values[key] = raw
        else:
            values[key] = to_si(raw, unit, f"safety.{key}", examples[unit])
    if not values["position_min"] < values["position_max"]:
        raise ConfigError(f"{spec.source}: `safety.position_min` must be below `safety.position_max`")
    if values["pressure_max"] <= 0.0 or values["command_rate_max"] <= 0.0:
        raise ConfigError(
            f"{spec.source}: `safety.pressure_max` and `safety.command_rate_max` must be positive"
        )
    return SafetyLimits(**values)


# ---- the log -------------------------------------------------------------------------------------
TRACE_COLUMNS = (
    ("time", "s"),
    ("command", "V"),  # held by the stand from this sample to the next
    ("pressure", "Pa"),
    ("contraction", "m"),
    ("force", "N"),
    ("desired", "m"),
    ("desired velocity", "m/s"),
    ("computed command", "V"),
    ("sequence", "1"),
    ("stand time", "s"),
    ("fresh", "1"),
    ("wakeup latency", "s"),
    ("compute", "s"),
)
(
    T_TIME,
    T_HELD,
    T_PRESSURE,
    T_POSITION,
    T_FORCE,
    T_DESIRED,
    T_DESIRED_VELOCITY,
    T_COMPUTED,
    T_SEQUENCE,
    T_STAND_TIME,
    T_FRESH,
    T_WAKE,
    T_COMPUTE,
) = range(len(TRACE_COLUMNS))
LOG_HEADER = "time [s],command [V],pressure [kPa],contraction [mm],force [N]\n"
"""log.csv's columns: what ``famsim fit dynamic`` and ``famsim compare`` read."""


def slider_log_line(r: np.ndarray) -> str:
    """One line of a slider's log.csv from a row of :attr:`HardwareStand.table` (SI)."""
    return f"{r[0]:.12g},{r[1]:.12g},{r[2] * 1e-3:.12g},{r[3] * 1e3:.12g},{r[4]:.12g}\n"


class RingLog:
    """The loop's rows, written into a preallocated ring and drained by a thread into the
    run's full trace; the same thread appends the stand's samples received so far
    (``stand.table``, by sequence) to ``log.csv`` as whole lines.

    The loop only assigns into a row it was handed when the log was made (:meth:`row`) and
    advances :attr:`written`; the thread copies what is new every ``drain_period`` [s]. A
    sample is streamed once two newer ones are in (a late one may still land before); a
    sample never received is left out."""

    def __init__(
        self,
        rows: int,
        stream: Path,
        stand: HardwareStand,
        capacity: int = 8192,
        drain_period: float = 0.02,
        *,
        columns: int = len(TRACE_COLUMNS),
        header: str = LOG_HEADER,
        line=slider_log_line,  # noqa: ANN001 - a table row -> one line of log.csv
    ) -> None:
        self.header = header
        self.line = line
        self.ring = np.full((capacity, columns), 0.0)  # written now: no page first touched in the loop
        self._views = [self.ring[i] for i in range(capacity)]  # made once: no allocation per sample
        self.capacity = capacity
        self.record = np.full((rows, columns), np.nan)
        self.written = 0
        self.drained = 0
        self.streamed = 0  # stand samples up to here are in log.csv
        self.overrun = 0
        self.lowered = False  # the thread runs below the loop's SCHED_FIFO priority
        self.stand = stand
        self.drain_period = drain_period
        self.path = stream
        self.stream = -1
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._drain_loop, name="famsim-log", daemon=True)

    def start(self) -> None:
        """Open log.csv (its header) and start draining."""
        self.stream = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        os.write(self.stream, self.header.encode())
        self._thread.start()

    def row(self) -> np.ndarray:
        """The ring's next row, to be filled and then :meth:`commit`-ted."""
        return self._views[self.written % self.capacity]

    def commit(self) -> None:
        self.written += 1

    def _drain_loop(self) -> None:
        self.lowered = lower_this_thread()  # one notch below the loop it inherited its priority from
        while not self._stop.wait(self.drain_period):
            self._drain(final=False)
        self._drain(final=True)

    def _drain(self, final: bool) -> None:
        written = self.written
        start = self.drained
        if written - start > self.capacity:  # the loop lapped the ring: those rows are lost
            self.overrun += written - start - self.capacity
            start = written - self.capacity
        if written > start:
            index = np.arange(start, min(written, self.record.shape[0]))
            self.record[index] = self.ring[index % self.capacity]
            self.drained = written
        end = self.stand.newest + 1 if final else self.stand.newest - 1
        if end > self.streamed:
            table, got = self.stand.table, self.stand.got
            line = self.line
            lines = "".join(line(r) for r in table[self.streamed : end][got[self.streamed : end]])
            os.write(self.stream, lines.encode())
            self.streamed = end

    def close(self) -> np.ndarray:
        """Stop the thread after a last drain; the loop's rows, in order."""
        self._stop.set()
        self._thread.join()
        os.close(self.stream)
        return self.record[: min(self.written, self.record.shape[0])]


# ---- the run -------------------------------------------------------------------------------------
@dataclass
class StandRun:
    """What one run on a stand gives: the outcome as results.json holds it, the stop's
    ``reason`` (empty: the trajectory ran to its end), the log, timing and the limits."""

    outcome: RunOutcome
    reason: str
    trace: np.ndarray
    timing: dict
    limits: SafetyLimits
    result: ClosedLoopResult
    protocol_error: str = ""
    stand_samples: np.ndarray | None = None  # every stand sample received, by sequence (stand.TABLE_COLUMNS)


class _Stop(Exception):
    pass


def run_on_stand(
    spec: ExperimentSpec,
    law: LawRun,
    trajectory: TrajectorySpec,
    gains: Gains,
    gains_kind: str,
    device: str,
    out: Path,
    *,
    realtime: bool = True,
    answer_timeout: float = 2.0,
) -> StandRun:
    """Run ``law`` with ``gains`` on ``trajectory`` on the stand at ``device``; the log
    streams into ``out/log.csv``. Raises :class:`famsim.hardware.stand.DeviceError` or
    :class:`famsim.hardware.protocol.ProtocolError` when the stand cannot be started."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    limits = safety_limits(spec)
    gains = gains.replace(max_command=command_limit(spec, gains))
    controller = controller_for(spec, law, gains)
    period = spec.sample_period
    samples = int(round(trajectory.trajectory.duration / period))
    segments = trajectory.trajectory.segments
    # compile (or load) the step and the reference before the stand's clock runs
    warm = controller.init(Measurement(trajectory.trajectory.initial_position))
    controller.step_in_place(
        warm, 0.0, Measurement(trajectory.trajectory.initial_position), reference_at(segments, 0.0)
    )
    stand = HardwareStand(device, period, answer_timeout=answer_timeout, samples=samples + 1)
    turns = 2 * (samples + 1)  # loop turns allowed: one per sample, and as many again without news
    log = RingLog(turns, out / "log.csv", stand)
    wake, deadline, ready, sent = loop_times(turns)
    signalled: list[str] = []

    def on_signal(number: int, frame: object) -> None:  # noqa: ARG001
        signalled.append(signal.Signals(number).name)

    previous_handlers = (
        {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
        if threading.current_thread() is threading.main_thread()
        else {}
    )
    # everything is made before the stand's first sample: from it on, the loop must keep up
    scheduling = request_realtime(realtime)
    try:
        measurement = stand.reset(spec.noise_seed)  # DeviceError / ProtocolError: nothing written
    except BaseException:
        release_realtime(scheduling)
        for sig, handler in previous_handlers.items():
            signal.signal(sig, handler)
        raise
    # started after: the thread inherits the loop's core and priority, so that the scheduler
    # does not preempt it for another process while it holds the interpreter's lock
    log.start()
    switch = quieter_interpreter()
    state = controller.init(measurement)
    reason, protocol_error = "", ""
    missing = 0
    previous_command = 0.0
    rate_step = limits.command_rate_max * period
    k = 0
    usage_before = thread_usage()
    try:
        for k in range(turns):
            if k > 0:
                measurement = stand.wait()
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
            # judged on fresh measurements only: a stand that sends nothing is the case above
            if stand.fresh and stand.sequence - latest.command_sequence > limits.stale_samples:
                raise _Stop(
                    f"watchdog: stale sequence: the stand holds command {latest.command_sequence}, "
                    f"{stand.sequence - latest.command_sequence} behind the newest sent ({stand.sequence})"
                )
            position, pressure = measurement.position, measurement.pressure
            if not limits.position_min <= position <= limits.position_max:
                raise _Stop(
                    f"limit: contraction {position * 1e3:.4g} mm outside [{limits.position_min * 1e3:.4g}, "
                    f"{limits.position_max * 1e3:.4g}] mm (safety.position_min/position_max)"
                )
            if pressure > limits.pressure_max:
                raise _Stop(
                    f"limit: pressure {pressure * 1e-3:.4g} kPa above {limits.pressure_max * 1e-3:.4g} kPa "
                    f"(safety.pressure_max)"
                )
            # the stand's clock is the run's: the sample measured is the time of the reference
            time_ = latest.sequence * period
            reference = reference_at(segments, time_)
            if stand.fresh or k == 0:
                command = controller.step_in_place(state, time_, measurement, reference)
            else:  # nothing new: the last command again (it keeps the stand's timeout at bay)
                command = previous_command
            if k > 0 and abs(command - previous_command) > rate_step:
                raise _Stop(
                    f"limit: the command changed by {abs(command - previous_command):.4g} V in one sample "
                    f"({abs(command - previous_command) / period:.4g} V/s, over safety.command_rate_max "
                    f"{limits.command_rate_max:.4g} V/s)"
                )
            previous_command = command
            stand.send(command)
            wake[k], deadline[k], ready[k], sent[k] = now, stand.deadline_ns, stand.ready_ns, stand.sent_ns
            row = log.row()
            row[T_TIME] = time_
            row[T_HELD] = latest.held[0]
            row[T_PRESSURE] = pressure
            row[T_POSITION] = position
            row[T_FORCE] = measurement.tension
            row[T_DESIRED] = reference[0]
            row[T_DESIRED_VELOCITY] = reference[1]
            row[T_COMPUTED] = command
            row[T_SEQUENCE] = latest.sequence
            row[T_STAND_TIME] = latest.stand_time_ns * 1e-9
            row[T_FRESH] = 1.0 if stand.fresh else 0.0
            row[T_WAKE] = (now - stand.deadline_ns) * 1e-9
            row[T_COMPUTE] = (stand.sent_ns - stand.ready_ns) * 1e-9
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
        T_FRESH,
        (wake, deadline, ready, sent),
        period,
        scheduling,
        stand,
        log,
        (usage_before, usage_after),
    )
    result = _result_from_trace(trace, period, reason)
    status = run_status(reason, protocol_error)
    metrics = (
        run_metrics(
            trajectory, result, command_limit=command_limit(spec, gains), valve_bandwidth=spec.valve_bandwidth
        )
        if rows >= 2
        else {}
    )
    message = reason or f"ran the trajectory to its end ({samples * period:g} s) on {device}"
    samples_received = stand.table[: stand.newest + 1][stand.got[: stand.newest + 1]]
    timing["stand_samples_received"] = int(samples_received.shape[0])
    timing["stand_samples_missing"] = int(stand.newest + 1 - samples_received.shape[0])
    outcome = RunOutcome(
        spec.name, law.name, trajectory.name, gains_kind, gains, status, message, metrics, result
    )
    return StandRun(outcome, reason, trace, timing, limits, result, protocol_error, samples_received)


def loop_times(turns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The loop's ``(wake, deadline, ready, sent)`` times [ns], one per turn, written now
    (``np.full``, not ``np.zeros``): no page of them is first touched inside the loop."""
    return tuple(np.full(turns, 0, dtype=np.int64) for _ in range(4))


def run_timing(
    trace: np.ndarray,
    fresh_column: int,
    times_ns: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    period: float,
    scheduling,  # noqa: ANN001 - realtime.Scheduling
    stand: HardwareStand,
    log: RingLog,
    usage: tuple,
) -> dict:
    """timing.json of a run whose ``trace`` has its rows and whether each measurement was
    fresh in ``fresh_column``: the loop's ``(wake, deadline, ready, sent)`` times [ns] per
    sample, what the stand and the log counted, and the loop thread's ``usage`` before and
    after its loop (:func:`famsim.hardware.realtime.thread_usage`)."""
    rows = trace.shape[0]
    wake, deadline, ready, sent = (times[:rows] for times in times_ns)
    timing = timing_summary(wake, deadline, ready, sent, period, scheduling)
    timing["deadlines_moved_to_the_stand_clock"] = stand.resynchronized
    timing["log_rows_lost"] = log.overrun
    timing["log_thread_below_the_loop"] = log.lowered
    timing["measurements_missing"] = int(np.count_nonzero(trace[:, fresh_column] == 0.0)) if rows else 0
    timing["measurements_out_of_order"] = stand.stale_dropped
    timing.update(usage_entries(*usage))
    return timing


def run_status(reason: str, protocol_error: str) -> str:
    """A stand run's status for results.json, from why it stopped (empty: it ran to its end)."""
    if reason.startswith("interrupted"):
        return "interrupted"
    if protocol_error:
        return "refused"
    return "stopped" if reason else "success"


def _result_from_trace(trace: np.ndarray, period: float, reason: str) -> ClosedLoopResult:
    """The run as a :class:`ClosedLoopResult` of what the stand measured (a real stand knows
    no true state: the measured contraction, pressure and tension stand in for it), so that
    its metrics are computed by the same code as ``famsim run``'s. One row per sample the
    loop had news of (a turn without a new measurement repeats one and is left out)."""
    trace = trace[trace[:, T_FRESH] == 1.0]
    record = np.full((trace.shape[0], RECORD_COLUMNS), np.nan)
    record[:, TIME] = trace[:, T_TIME]
    record[:, CONTRACTION] = record[:, MEASURED_POSITION] = trace[:, T_POSITION]
    record[:, PRESSURE] = record[:, MEASURED_PRESSURE] = trace[:, T_PRESSURE]
    record[:, TENSION] = record[:, MEASURED_TENSION] = trace[:, T_FORCE]
    record[:, COMMAND] = trace[:, T_HELD]
    record[:, DESIRED] = trace[:, T_DESIRED]
    record[:, DESIRED_VELOCITY] = trace[:, T_DESIRED_VELOCITY]
    status = Status.SUCCESS
    return ClosedLoopResult(record, status, reason or "success", period)


# ---- writing ---------------------------------------------------------------------------------------
def log_columns(samples: np.ndarray) -> dict[str, np.ndarray]:
    """log.csv's columns from the stand's samples (:data:`famsim.hardware.stand.TABLE_COLUMNS`),
    in the units a stand's logs usually have (kPa, mm)."""
    return {
        "time [s]": samples[:, 0],
        "command [V]": samples[:, 1],
        "pressure [kPa]": samples[:, 2] * 1e-3,
        "contraction [mm]": samples[:, 3] * 1e3,
        "force [N]": samples[:, 4],
    }


def write_log(out: Path, samples: np.ndarray, trace: np.ndarray) -> None:
    """log.csv (atomically, over the one streamed during the run) and log.parquet: one row
    per sample of the stand received, by its sequence; trace.csv: one row per sample of the
    loop, every column."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = log_columns(samples)
    write_csv(out / "log.csv", columns)
    buffer = io.BytesIO()
    pq.write_table(
        pa.table({name: pa.array(values, pa.float64()) for name, values in columns.items()}), buffer
    )
    atomic_write_bytes(out / "log.parquet", buffer.getvalue())
    write_csv(
        out / "trace.csv",
        {column_name(name, unit): trace[:, i] for i, (name, unit) in enumerate(TRACE_COLUMNS)},
    )


def write_outputs(
    spec: ExperimentSpec,
    run: StandRun,
    out: Path,
    device: str,
    simulated: RunOutcome | None,
    figures: bool = True,
) -> dict:
    """Every file of a run in ``out``; returns the comparison with the simulation."""
    out = Path(out)
    write_log(out, run.stand_samples, run.trace)
    write_json(out / "results.json", [run.outcome.to_dict()])
    timing = dict(run.timing)
    timing["device"] = device
    timing["limits"] = run.limits.to_dict()
    write_json(out / "timing.json", timing)
    comparison = _comparison(run, simulated)
    write_json(out / "comparison.json", comparison)
    written_figures = []
    if figures and run.trace.shape[0] >= 2:
        written_figures = _figures(spec, run, simulated, out)
    from famsim.files import atomic_write_text
    from famsim.report import markdown_to_html

    markdown = _report(spec, run, device, comparison, written_figures)
    atomic_write_text(out / "report.md", markdown)
    atomic_write_text(out / "report.html", markdown_to_html(markdown, f"famsim stand run: {spec.title}"))
    return comparison


def _comparison(run: StandRun, simulated: RunOutcome | None) -> dict:
    hil = run.outcome.metrics.get("rms_error_m")
    sim = simulated.metrics.get("rms_error_m") if simulated is not None else None
    relative = None
    if hil is not None and sim is not None and sim > 0 and run.outcome.status == "success":
        relative = (hil - sim) / sim
    return {
        "stand_rms_error_m": hil,
        "simulated_rms_error_m": sim,
        "relative_difference": relative,
        "simulated_status": simulated.status if simulated is not None else None,
        "stand_status": run.outcome.status,
        "measurements_missing": run.timing.get("measurements_missing"),
        "missed_deadlines": run.timing.get("missed_deadlines"),
    }


def _figures(spec: ExperimentSpec, run: StandRun, simulated: RunOutcome | None, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    from famsim.plot import tracking_figure

    runs = [("on the stand", run.result, run.reason)]
    if simulated is not None and simulated.result is not None:
        runs.append(("famsim run (simulated)", simulated.result, simulated.message))
    tracking_figure(
        runs,
        f"{spec.title}\n{run.outcome.law} on {run.outcome.trajectory}, {run.outcome.gains_kind} gains",
        out / "overlay.png",
        command_limit=command_limit(spec, run.outcome.gains),
        valve_bandwidth=spec.valve_bandwidth,
    )
    timing_figure(run.trace[:, T_WAKE], run.trace[:, T_COMPUTE], spec.sample_period, out / "timing.png")
    return ["overlay.png", "timing.png"]


def timing_figure(wake: np.ndarray, compute: np.ndarray, period: float, path: Path) -> None:
    """The loop's timing histograms: wake-up latency and compute [s] of each turn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    axes[0].hist(wake * 1e6, bins=60, color="C0")
    axes[0].set_xlabel("wake-up latency [us]")
    axes[0].set_ylabel("samples")
    axes[0].set_yscale("log")
    axes[1].hist(compute * 1e6, bins=60, color="C1")
    axes[1].set_xlabel("compute, measurement in hand to command sent [us]")
    axes[1].set_yscale("log")
    figure.suptitle(f"loop timing, {wake.shape[0]} samples at {period * 1e3:g} ms")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{value * 1e3:.4g} ms"


def _us(value: float | None) -> str:
    return "-" if value is None else f"{value * 1e6:.1f} us"


def timing_lines(t: dict) -> list[str]:
    """The report's timing section from timing.json's entries."""
    lines = [
        "## Timing",
        "",
        "| | |",
        "|---|---|",
        f"| samples | {t['samples']} |",
        f"| period p50 / p99 / max | {_ms(t.get('period_p50_s'))} / {_ms(t.get('period_p99_s'))} / "
        f"{_ms(t.get('period_max_s'))} |",
        f"| wake-up latency p99 | {_us(t.get('wakeup_latency_p99_s'))} |",
        f"| compute p99 | {_us(t.get('compute_p99_s'))} |",
        f"| missed deadlines | {t.get('missed_deadlines')} ({t.get('missed_deadline_rule')}) |",
        f"| real-time priority | {t['realtime_priority']} |",
        f"| cores held out of deep idle states | {t.get('shallow_idle')} |",
        f"| memory locked (no page fault in the loop) | {t.get('memory_locked')} |",
        "",
    ]
    for note in t.get("scheduling_notes", []):
        lines.append(f"- {note}")
    if t.get("scheduling_notes"):
        lines.append("")
    return lines


def _report(spec: ExperimentSpec, run: StandRun, device: str, comparison: dict, figures: list[str]) -> str:
    o = run.outcome
    t = run.timing
    lines = [
        f"# famsim stand run: {spec.title}",
        "",
        f"{o.law} on {o.trajectory} ({o.gains_kind} gains) on the stand at `{device}`: **{o.status}**; {o.message}.",
        "",
        "| metric | on the stand | famsim run (simulated) |",
        "|---|---|---|",
    ]
    hil, sim = comparison["stand_rms_error_m"], comparison["simulated_rms_error_m"]
    lines.append(
        f"| RMS error | {'-' if hil is None else f'{hil * 1e6:.2f} um'} | {'-' if sim is None else f'{sim * 1e6:.2f} um'} |"
    )
    for key in ("max_abs_error_m", "steady_state_band_m"):
        value = o.metrics.get(key)
        lines.append(f"| {key} | {'-' if value is None else f'{value * 1e6:.2f} um'} | |")
    lines.append("")
    if comparison["relative_difference"] is not None:
        lines.append(
            f"The RMS error on the stand differs from famsim run's by {comparison['relative_difference']:+.2%}. "
            "The simulator on the wire is the same rig, sensors, noise seed and integrator as famsim run's; "
            "what differs: the stand's error is computed from the measured contraction (quantized, noisy), "
            "famsim run's from the true one, and a command that misses the stand's next sample "
            f"(missed deadlines: {t.get('missed_deadlines')}, measurements missing: "
            f"{t.get('measurements_missing')}) acts a sample later than in the simulation."
        )
        lines.append("")
    lines += timing_lines(t)
    lines.append("## Safety limits")
    lines.append("")
    for key, value in run.limits.to_dict().items():
        unit = SAFETY_KEYS[key]
        lines.append(f"- {key} = {value:.6g}{' ' + unit if unit else ''}")
    lines.append("")
    for figure in figures:
        lines.append(f"![{figure}]({figure})")
        lines.append("")
    return "\n".join(lines)
