"""``famsim reproduce``: everything famsim can reproduce of the seed, into one folder.

First the open-loop validation of every preset (seed appendix A) and the model claims that
need no controller (the stroke targets the presets were built to, the braid-deformation
elongation of the HAMs, seed 8.1.3); then the seed's chapter-7 control experiments, every
built-in experiment file tuned and run (:mod:`famsim.experiments`). Writes
``DIR/report.md``, ``DIR/report.html``, ``DIR/validation.json``, ``DIR/results.json``, one
folder per preset under ``DIR/validation/`` and one per experiment under ``DIR/experiments/``.
Last, the robustness study (:mod:`famsim.sweep.robustness`): each experiment's tuned laws
under +-20 % on the tube, friction and load, into ``DIR/robustness/`` and
``DIR/robustness.json``.

Speed (issue 17): the parts that need nothing from the control experiments (the validation,
the Festo study, the joint experiments) and, as soon as each experiment is done, its run on the
calibrated stand, its robustness sweeps and its files and figures run in two side processes while
this one runs the experiments, then takes the side jobs still waiting (:class:`_SideWork`); the
work estimate checked before the start
is kept beside the compile cache (:func:`reproduce_steps`). ``famsim warmup`` (:mod:`famsim.warmup`) compiles the
kernels ahead, once after an install.
"""

from __future__ import annotations

import dataclasses
import os
import re
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from famsim.config import load_plant, preset_names
from famsim.files import atomic_write_text, write_json
from famsim.progress import Progress
from famsim.quasistatic import max_stroke
from famsim.report import markdown_to_html
from famsim.validation import SQUARE_WAVE_FREQUENCIES, ValidationSettings, frequency_label, run_validation

SETTINGS = ValidationSettings(
    duration=10.0, step=1e-4, command_period=1e-3, record_period=1e-3, amplitude=10.0
)
"""The validation runs of the report: 10 s at 10 kHz RK4, 1 kHz commands, full amplitude."""

STROKE_TARGETS_M = {"pam": 34e-3, "ham": 32.3e-3}
"""HAM: the seed's maximum stroke of 32.3 mm (8.2.2). PAM: 34 mm, the stroke whose 5% is the
seed's 1.7 mm (10.1, which does not say which actuator; the project takes it as the PAMs')."""


def braid_elongation(plant) -> float:  # noqa: ANN001 - PlantParameters
    """How much less the plant contracts at its rated pressure because its braid stretches [m]."""
    rigid = plant.replace(braid=dataclasses.replace(plant.braid, deformation=False))
    pressure = plant.fluid.rated_pressure
    return max_stroke(rigid, pressure) - max_stroke(plant, pressure)


def _end_with_parent() -> None:
    """In a child process, before it starts work: end it (SIGTERM) when the process that
    started it ends, however that ends (Linux's PR_SET_PDEATHSIG); nothing where that is not there."""
    try:
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)  # 1: PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class _Stopped(BaseException):
    """Raised in a side process's job when its parent stops it (SIGTERM): a BaseException, so
    that no ``except Exception`` of the job's keeps it going."""


_IN_JOB = False
"""Whether this (side) process is running a job (:func:`_side_call`) or waiting for one."""


def _stop_side_process(signum: int, frame: object) -> None:
    """A side process's SIGTERM: a job in progress unwinds first (every atomic write in flight
    removes its temporary file, :mod:`famsim.files`), then the process ends; one waiting for a
    job ends at once."""
    if _IN_JOB:
        raise _Stopped
    os._exit(128 + signum)


def _side_process_start() -> None:
    """A side process's initializer (reproduction and warm-up): it ends with its parent
    (Linux), stops on SIGTERM (:func:`_stop_side_process`) and leaves Ctrl-C to the parent.

    The terminal sends Ctrl-C's SIGINT to the whole process group: a side process waiting
    for a job would die with a traceback, and one running a job would pass the interruption
    back as the job's outcome and go on to its next job (concurrent.futures runs every job
    already queued), the parent waiting for it. Ignored here, the parent stops its side
    processes itself (:meth:`_SideWork.close`)."""
    import signal

    if sys.platform.startswith("linux"):
        _end_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _stop_side_process)


def _side_call(function: Callable[..., Any], *args: Any) -> Any:  # noqa: ANN401 - the function's
    """In a side process: ``function(*args)``, marked as a job in progress (:func:`_stop_side_process`);
    stopped, the process ends once the job has unwound."""
    global _IN_JOB
    _IN_JOB = True
    try:
        return function(*args)
    except _Stopped:
        os._exit(143)  # 128 + SIGTERM, as a process the signal ends
    finally:
        _IN_JOB = False


def stop_processes(pool: Any) -> None:  # noqa: ANN401 - a ProcessPoolExecutor
    """Stop ``pool``'s processes (SIGTERM: :func:`_stop_side_process`) and its queued jobs,
    without waiting for their work: what an interrupted or failed parent does."""
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        try:
            process.terminate()
        except (OSError, ValueError, AttributeError):  # already gone
            pass
    pool.shutdown(wait=True, cancel_futures=True)


def _captured_call(function: Callable[..., Any], *args: Any) -> tuple[Any, str]:
    """In a side process: ``function(*args)`` and what it wrote to standard error (its
    progress lines, which would garble this process's, and its warnings, which are passed on)."""
    import contextlib
    import io

    stream = io.StringIO()
    try:
        with contextlib.redirect_stderr(stream):
            result = _side_call(function, *args)
    except BaseException:  # the warnings that came before the failure are not lost with it
        _pass_on(stream.getvalue())
        raise
    return result, stream.getvalue()


def _pass_on(errors: str) -> None:
    """A side job's standard error, its progress lines left out, onto this process's."""
    for line in errors.splitlines():
        if not _PROGRESS_LINE.search(line):  # warnings and the like, passed on
            print(line, file=sys.stderr, flush=True)


SIDE_PROCESSES = 2
"""Side processes of a reproduction (:class:`_SideWork`)."""


def _start_method() -> str:
    """How side processes start: forked on Linux while this process has one thread (they
    start at once, with what this one has loaded, and do not run the caller's main module
    again, which a script calling :func:`reproduce` without a ``__main__`` guard would need),
    otherwise spawned (a fresh interpreter: fork beside other threads can deadlock, and is
    unsafe on macOS)."""
    import threading

    return "fork" if sys.platform.startswith("linux") and threading.active_count() == 1 else "spawn"


class _SideWork:
    """Side processes for the parts of the reproduction that need nothing from the control
    experiments: the validation of every preset, the Festo study, the joint experiments, and
    the files and figures of each control experiment once it has run (matplotlib is most of
    that, and it holds the GIL: beside the experiments' compiled runs it would take turns
    with their Python parts in one process).

    The control experiments run in this process meanwhile, two runs at a time in two
    threads (the compiled loops release the GIL); each experiment's robustness sweeps, which
    need only its tunings, are side jobs as soon as it is done (run in the main process after
    every experiment, they left it the longest path: the side processes idled at the end), and
    its run on the calibrated stand, which needs only the tunings too, is a side job
    sent ahead of the jobs waiting (``urgent``: the
    longest jobs first, so that the last ones are short). A job is sent only when a side
    process is free, so that once this process's own work is done it takes the jobs still
    waiting (:meth:`take`, the last first) and the three processes end close together. Each
    job's result is the same as run here (the same functions on the same inputs, the
    experiment outcomes passed by pickling, which keeps every float). On a cold cache each
    process compiles what it runs (the side processes the joint loop, the open loop and the
    force maps, this one the slider's closed loop), each loading the others' work from the
    cache. When a side process cannot start or breaks, the jobs not done run here, in order.
    Ctrl-C is this process's alone (:func:`_side_process_start`): interrupted, or failed, the
    reproduction stops its side jobs and drops the queued ones (:meth:`close` with ``stop``).
    """

    def __init__(self, processes: int = SIDE_PROCESSES) -> None:
        import multiprocessing
        import threading
        from concurrent.futures import ProcessPoolExecutor

        self.processes = processes
        self.lock = threading.RLock()  # re-entered when a job is done by the time its callback is added
        self.waiting: list[_SideJob] = []  # submitted, not yet sent: the most urgent first
        self.sent = 0  # jobs sent and not yet done
        self.stopped = False
        self.pool = None
        try:
            self.pool = ProcessPoolExecutor(
                max_workers=processes,
                mp_context=multiprocessing.get_context(_start_method()),
                initializer=_side_process_start,
            )
        except (OSError, ValueError, NotImplementedError):
            self.pool = None

    def submit(self, function: Callable[..., Any], *args: Any, urgent: bool = False) -> _SideJob:
        """``function(*args)`` as a side job: sent to a side process as soon as one is free,
        an ``urgent`` one before the others waiting (each kind in the order submitted)."""
        job = _SideJob(function, args, None, self)
        with self.lock:
            if self.pool is not None and not self.stopped:
                place = len(self.waiting)
                if urgent:
                    place = next((i for i, other in enumerate(self.waiting) if not other.urgent), place)
                job.urgent = urgent
                self.waiting.insert(place, job)
                self._send()
        return job

    def _send(self) -> None:
        """Send waiting jobs while a side process is free (under ``lock``). A job is sent only
        when a process can start it, so that one waiting can still run here
        (:meth:`take`): the pool itself queues jobs ahead, beyond reach."""
        while self.waiting and self.pool is not None and not self.stopped and self.sent < self.processes:
            job = self.waiting.pop(0)
            try:
                job.future = self.pool.submit(_captured_call, job.function, *job.args)
            except RuntimeError:  # the pool broke before this job: it runs here when asked
                continue
            except OSError:  # a side process could not start (fork refused: memory, a process limit)
                pool, self.pool = self.pool, None  # every job from here on, and any not done, run here
                self.waiting.clear()
                stop_processes(pool)
                return
            self.sent += 1
            job.future.add_done_callback(self._done)

    def _done(self, future: Any) -> None:  # noqa: ANN401 - a concurrent.futures.Future
        """A sent job is done (from the pool's thread): the next waiting one goes."""
        with self.lock:
            self.sent -= 1
            self._send()

    def take(self) -> _SideJob | None:
        """The last job still waiting for a side process, taken out of the queue to be run
        here (:meth:`_SideJob.result`), or ``None``: what this process does once its own
        work is done, so that the last job ends earlier."""
        with self.lock:
            return self.waiting.pop() if self.waiting else None

    def _claim(self, job: _SideJob) -> bool:
        """Whether ``job`` is still waiting: then it is taken out of the queue to run here."""
        with self.lock:
            if job in self.waiting:
                self.waiting.remove(job)
                return True
            return False

    def close(self, stop: bool = False) -> None:
        """Wait for the jobs running and end the side processes; with ``stop`` (the
        reproduction was interrupted or failed), stop the running jobs and drop the queued
        ones instead (:func:`stop_processes`): no side work goes on, or keeps this process
        waiting, after Ctrl-C."""
        with self.lock:
            self.stopped = True
            self.waiting.clear()
        if self.pool is not None:
            if stop:
                stop_processes(self.pool)
            else:
                self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None


_PROGRESS_LINE = re.compile(r" \[[#-]+\] \d+/\d+ ")
"""A line of :class:`famsim.progress.Progress` (a side job's progress is not shown)."""


class _SideJob:
    """One job of :class:`_SideWork`: ``result()`` waits for it, passes on its warnings, and
    runs it here when the side process could not, or when no side process has taken it yet."""

    def __init__(
        self, function: Callable[..., Any], args: tuple, future: Any, side: _SideWork | None = None
    ) -> None:
        self.function, self.args, self.future, self.side = function, args, future, side
        self.urgent = False
        self.ran_here, self.value = False, None

    def run_here(self) -> Any:  # noqa: ANN401 - the job's result
        """Run the job in this process (once) and keep its result."""
        if not self.ran_here:
            self.value, self.ran_here = self.function(*self.args), True
        return self.value

    def result(self) -> Any:
        from concurrent.futures import CancelledError
        from concurrent.futures.process import BrokenProcessPool

        if self.ran_here or (self.side is not None and self.side._claim(self)):  # taken, or still waiting
            return self.run_here()
        if self.future is not None:
            try:
                value, errors = self.future.result()
            except (BrokenProcessPool, CancelledError):  # dropped when the side processes could not start
                pass
            else:
                _pass_on(errors)
                return value
        return self.run_here()


def validate_presets(out: Path) -> tuple[list[dict], float]:
    """The open-loop validation of every preset into ``out/validation/<preset>/``: the
    report's rows and how long it took [s]."""
    names = preset_names()
    rows = []
    started = time.perf_counter()
    with Progress(len(names), "validating") as progress:
        for name in names:
            plant = load_plant(name)
            result = run_validation(plant, Path(out) / "validation" / name, SETTINGS)
            target = STROKE_TARGETS_M.get(name.split("-")[0])  # the Festo presets have their catalog instead
            rows.append(
                {
                    "preset": name,
                    "max_stroke_m": result.max_stroke,
                    "target_stroke_m": target,
                    "stroke_error_pct": None
                    if target is None
                    else 100.0 * (result.max_stroke - target) / target,
                    "braid_elongation_m": braid_elongation(plant) if plant.braid.deformation else None,
                    "square_waves": {
                        frequency_label(f): {
                            "status": r.status.name.lower(),
                            "message": r.message,
                            "max_contraction_m": float(r.contraction.max()),
                            "max_pressure_pa": float(r.pressure.max()),
                        }
                        for f, r in result.square_waves.items()
                    },
                }
            )
            progress.advance(name)
    return rows, time.perf_counter() - started


def _work_steps(chosen: list[str] | None) -> float:
    """Integrator steps of ``famsim reproduce`` (:mod:`famsim.budget`): the validation of
    every preset, each chosen experiment, its robustness sweep and the joint experiments."""
    from famsim.budget import experiment_steps, joint_steps, sweep_steps
    from famsim.experiments.joint import joint_experiments, load_joint_experiment
    from famsim.experiments.spec import builtin_experiments, load_experiment
    from famsim.sweep.robustness import studies_for
    from famsim.validation import SQUARE_WAVE_FREQUENCIES

    names = builtin_experiments() if chosen is None else [n for n in chosen if n in builtin_experiments()]
    joints = joint_experiments() if chosen is None else [n for n in chosen if n in joint_experiments()]
    steps = len(preset_names()) * len(SQUARE_WAVE_FREQUENCIES) * SETTINGS.duration / SETTINGS.step
    steps += sum(experiment_steps(load_experiment(name)) for name in names)
    steps += sum(sweep_steps(spec) for spec in studies_for(names))
    steps += sum(joint_steps(load_joint_experiment(name)) for name in joints)
    return steps


def _data_digest() -> str:
    """A hash of the package's TOML files (the presets, experiments, sweeps, joints, stands),
    which the source hash of the compile cache does not cover."""
    from famsim.experiments.spec import package_data_digest

    return package_data_digest()


def reproduce_steps(chosen: list[str] | None) -> float:
    """Integrator steps of ``famsim reproduce`` with these ``--experiments`` (None: all),
    for the check before it starts (:func:`famsim.budget.check_work`).

    The estimate is arithmetic on the built-in files, but reading them costs seconds (each
    experiment file is checked as it is read: rest states, the valve's flow against each
    trajectory), and the reproduction then reads them again. The built-in files change only
    with famsim, so the estimate is kept beside the compiled code (a folder named after the
    source's hash, :func:`famsim._jit.cache_folder`), keyed by a hash of the TOML files and the
    choice of experiments; a cache that cannot be read or written is recomputed.
    """
    import json

    from famsim._jit import cache_folder

    # the choice as JSON: no name can pass for another choice ("*" for all, "a,b" for two)
    key = f"{_data_digest()}:{'*' if chosen is None else json.dumps(list(chosen))}"
    path = Path(cache_folder()) / "reproduce-steps.json"
    try:
        kept = json.loads(path.read_text())
    except (OSError, ValueError):
        kept = {}
    if not isinstance(kept, dict):
        kept = {}
    steps = kept.get(key)
    if isinstance(steps, (int, float)) and steps >= 0:
        return float(steps)
    steps = _work_steps(chosen)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps({**kept, key: steps}))
    except OSError:
        pass
    return steps


def reproduce(out: Path, experiments: list[str] | None = None, *, settle: bool = False) -> int:
    """Run it all into ``out``; ``experiments`` limits the control part to those built-in
    experiment names (default: all). ``settle`` (the CLI's): first settle this process's
    memory allocator and garbage collector for the run (:func:`_settle_process`), for good:
    a process that goes on after the reproduction should leave it False. Returns the exit
    status."""
    from famsim.experiments.joint import joint_experiments  # hook: joint experiments

    joint_names = [n for n in joint_experiments() if experiments is None or n in experiments]
    _load_before_fork()
    if settle:
        _settle_process()
    side = _SideWork()
    try:
        status = _reproduce(Path(out), experiments, joint_names, side)
    except BaseException:  # Ctrl-C or a failure: the side work stops with it
        side.close(stop=True)
        raise
    side.close()
    return status


HELD_FREE_MEMORY = 1 << 30
"""[bytes] Freed memory the C library keeps for reuse before it returns any to the system
during a reproduction (:func:`_settle_process`)."""

LARGE_ALLOCATION = 1 << 26
"""[bytes] Allocations from this size on are mapped from the system on their own
(:func:`_settle_process`); below it they come from the heap, and are reused."""

YOUNG_OBJECTS_PER_COLLECTION = 10_000
"""Allocations of container objects between two collections of the youngest generation
during a reproduction (Python's default: 700)."""


def _settle_process() -> None:
    """Settle this process for a long run of many like runs, for the rest of its life (its
    side processes inherit it).

    Nothing here changes a number. On a warm reproduction (benchmarks/README.md, "The ninth
    session") it took the page faults from 609,000 to 392,000 and the system time down in
    each of 7 alternating pairs (by 0.19-0.51 s); the wall time moved within the machine's
    noise (median -0.2 s, pairs +0.1 to -2.5 s), the peak resident memory by about +40 MB.

    - Memory: every closed-loop run allocates its record (megabytes) and frees it. With its
      defaults glibc maps such blocks from the system on their own and returns freed memory
      at the heap's top, so each run's record is faulted in and zeroed page by page again
      (about 1.5 % of the reproduction's CPU was the kernel's page faults). Blocks below
      :data:`LARGE_ALLOCATION` now come from the heap and up to :data:`HELD_FREE_MEMORY` of
      freed memory is kept for the next run. Linux's glibc only (``mallopt``); elsewhere
      nothing.
    - Python's collector: the imported modules' objects (numba's, scipy's, matplotlib's:
      about 183,000) are moved out of the collector's generations (``gc.freeze``),
      so no full collection walks them again, and the youngest generation is collected
      every :data:`YOUNG_OBJECTS_PER_COLLECTION` allocations instead of 700 (the figures
      allocate millions of short-lived objects): the collector's share of the CPU went
      from about 2.2 % to 0.9 % (perf, sampled over all processes).
    """
    import gc

    gc.collect()
    gc.freeze()
    _, middle, oldest = gc.get_threshold()
    gc.set_threshold(YOUNG_OBJECTS_PER_COLLECTION, middle, oldest)
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        mallopt = ctypes.CDLL(None).mallopt  # glibc's; musl has none
    except (OSError, AttributeError):
        return
    mallopt(-3, LARGE_ALLOCATION)  # M_MMAP_THRESHOLD
    mallopt(-1, HELD_FREE_MEMORY)  # M_TRIM_THRESHOLD


def _load_before_fork() -> None:
    """Load what every process of the reproduction loads (scipy's optimizers and filters,
    matplotlib, pint's unit registry) once, here, when the side processes are forked: each
    would load it again (about a second of CPU a process on this machine's cores), and a
    forked process starts with what this one has. Nothing when they are spawned."""
    if _start_method() != "fork":
        return
    import scipy.optimize  # noqa: F401 - loaded for the side processes
    import scipy.signal  # noqa: F401

    import famsim.plot  # noqa: F401 - matplotlib
    from famsim.config import _units

    _units()


def _run_experiments(
    specs: list, out: Path, side: _SideWork
) -> tuple[list, list[_SideJob], list[tuple[int, _SideJob]], list[_SideJob]]:
    """Each experiment run here, and as soon as it is done, in the side processes while the
    next one runs: its run on the calibrated stand (:func:`_calibrated_one`, which needs
    only this experiment's tunings), its robustness sweeps
    (:func:`famsim.sweep.robustness.run_study`, which need only its tunings too) and its files
    and figures; ``out/results.json`` (as :func:`famsim.experiments.run_and_write` writes).
    Returns the outcomes, the writes, the calibrated jobs, each with its outcome's index, and
    the robustness studies' jobs in :func:`famsim.sweep.robustness.studies_for`'s order."""
    from famsim.experiments import run_experiment, work_units
    from famsim.experiments.report import results_document, write_experiment_files
    from famsim.sweep.robustness import run_study, studies_for

    sweeps = studies_for([spec.name for spec in specs])
    outcomes, writes, calibrated, studies = [], [], [], {}
    with Progress(sum(work_units(s) for s in specs), "experiments") as progress:
        for spec in specs:
            outcome = run_experiment(spec, on_progress=lambda count, what: progress.advance(what, count))
            light = _without_series(outcome)
            if spec.calibration:  # the longest job, ahead of every job waiting: it starts first
                job = side.submit(_calibrated_one, light, urgent=True)
                calibrated.append((len(outcomes), job))
            for index, sweep in enumerate(sweeps):
                if sweep.experiment.name == spec.name:
                    studies[index] = side.submit(run_study, sweep, light, out)
            writes.append(side.submit(write_experiment_files, outcome, out / "experiments" / spec.name))
            outcomes.append(outcome)
    write_json(out / "results.json", results_document(outcomes))
    return outcomes, writes, calibrated, [studies[index] for index in sorted(studies)]


def _reproduce(out: Path, experiments: list[str] | None, joint_names: list[str], side: _SideWork) -> int:
    from famsim.experiments import figure_folders
    from famsim.experiments.report import render_section
    from famsim.experiments.spec import builtin_experiments, load_experiment

    started = time.perf_counter()
    # the joint experiments first: on a cold cache their loop is the longest compilation
    joints = side.submit(_joint_sections, out, joint_names)
    validation = side.submit(validate_presets, out)
    festo_job = side.submit(festo_study)
    experiments = None if experiments is None else [n for n in experiments if n not in joint_names]
    specs = [
        load_experiment(name) for name in (builtin_experiments() if experiments is None else experiments)
    ]
    from famsim.cli import warn

    for spec in specs:
        warn([f"{spec.name}: {w}" for w in spec.warnings])
    outcomes, writes, calibrated_jobs, study_jobs = (
        _run_experiments(specs, out, side) if specs else ([], [], [], [])
    )
    from famsim.calibrate import load_calibrations, write_calibrated  # the calibrated stand (issue 14)
    from famsim.experiments.report import render_calibration
    from famsim.sweep.robustness import render_section as render_robustness
    from famsim.sweep.robustness import studies_document

    # this process's own work done: it takes the side jobs still waiting, the last first
    while (job := side.take()) is not None:
        job.run_here()
    studies = [job.result() for job in study_jobs]  # the robustness sweeps (run_studies's, in its order)
    if studies:
        write_json(out / "robustness.json", studies_document(studies))
    calibrated = [(outcomes[i], job.result()) for i, job in calibrated_jobs]
    calibrated = [(ideal, c) for ideal, c in calibrated if c is not None]
    if outcomes:
        write_calibrated(calibrated, out)
    rows, validation_elapsed = validation.result()
    festo = festo_job.result()
    joint_text = joints.result()  # hook: joint experiments
    for write in writes:
        write.result()
    elapsed = time.perf_counter() - started  # all of the work, the side processes' included
    write_json(
        out / "validation.json",
        {"settings": dataclasses.asdict(SETTINGS), "presets": rows, "elapsed_s": validation_elapsed},
    )
    markdown = render_markdown(rows, validation_elapsed)
    write_json(out / "festo.json", festo)
    markdown += "\n" + "\n".join(render_festo(festo))
    if outcomes:
        folders = figure_folders(outcomes, nested=True)
        markdown += "\n" + "\n".join(_control_preamble(outcomes, elapsed))
        for outcome in outcomes:
            markdown += "\n" + "\n".join(_demote(render_section(outcome, folders[outcome.spec.name])))
        markdown += "\n" + "\n".join(render_robustness(studies))
        if calibrated:
            markdown += "\n" + "\n".join(_demote(render_calibration(calibrated, load_calibrations())))
    markdown += joint_text
    atomic_write_text(out / "report.md", markdown)
    atomic_write_text(out / "report.html", markdown_to_html(markdown, "famsim reproduction report"))
    failed = [r["preset"] for r in rows for w in r["square_waves"].values() if w["status"] != "success"]
    runs = [run for outcome in outcomes for run in outcome.runs]
    print(f"wrote {out / 'report.html'} ({len(rows)} presets, {len(runs)} control runs, {elapsed:.1f} s)")
    if failed:
        print(f"failed runs: {', '.join(sorted(set(failed)))}")
        return 1
    return 0


def _without_series(outcome: Any) -> Any:  # noqa: ANN401 - an ExperimentOutcome
    """``outcome`` without its runs' time series (what a side process needs of it, or sends
    back, is its spec, tunings and metrics: a few kB against megabytes)."""
    return dataclasses.replace(outcome, runs=[dataclasses.replace(r, result=None) for r in outcome.runs])


def _calibrated_one(outcome: Any) -> Any:  # noqa: ANN401 - ExperimentOutcomes
    """One experiment on its calibrated stand (:func:`famsim.calibrate.run_calibrated_one`),
    without its time series (the report and ``calibrated.json`` read its metrics), or
    ``None`` when its file names no calibrated stand. A side job of its own per experiment:
    :func:`famsim.calibrate.run_calibrated`'s outcomes, one at a time."""
    from famsim.calibrate import run_calibrated_one

    calibrated = run_calibrated_one(outcome)
    return None if calibrated is None else _without_series(calibrated)


def _joint_sections(out: Path, names: list[str]) -> str:
    """The joint experiments (famsim.experiments.joint), each into ``out/experiments/<name>/``."""
    from famsim.experiments.joint import load_joint_experiment, run_and_write_joint

    text = "\n## Joint experiments (famsim's; the seed has no joint)\n" if names else ""
    for name in names:
        _, section = run_and_write_joint(
            load_joint_experiment(name), out / "experiments" / name, figure_folder=f"experiments/{name}"
        )
        text += "\n" + "\n".join(_demote(section))
    return text


def _demote(lines: list[str]) -> list[str]:
    """An experiment's section one heading level down, under "Control experiments"."""
    return [("#" + line) if line.startswith("#") else line for line in lines]


def _control_preamble(outcomes: list, elapsed: float) -> list[str]:
    runs = [run for outcome in outcomes for run in outcome.runs]
    failed = [run for run in runs if run.status != "success"]
    return [
        "## Control experiments (seed chapter 7)",
        "",
        f"{len(outcomes)} experiment files, {len(runs)} closed-loop runs ({len(failed)} failed), every number in "
        "`results.json`. Each law runs with the seed's gains converted to SI (the seed tuned them on its hardware, in "
        "its signal units, so they need not suit famsim's stand: each section says whether they do), with the "
        "seed's gains read in the seed's units (seed-units: inch, lbf, the mm bracket; the section on the "
        "calibrated stand judges them) and with gains "
        "that famsim's tuning procedure finds on one trajectory; all are judged on every trajectory. Gains are never "
        "fitted to the seed's reported errors. famsim's stands are the nominal models with sensors, filters, one "
        "sample of delay and a first-order valve; the seed's hardware had effects no model here has, so famsim's "
        "errors are expected to be smaller than the seed's, and the claims that compare laws are the ones to read.",
        f"Total time of the reproduction: {elapsed:.1f} s.",
        "",
    ]


def _mm(value: float | None) -> str:
    return "–" if value is None else f"{value * 1e3:.3f}"


def _verdicts(rows: list[dict]) -> list[str]:
    lines = []
    for row in rows:
        if row["braid_elongation_m"] is None or not row["preset"].startswith("ham"):
            continue
        share = 100.0 * row["braid_elongation_m"] / row["max_stroke_m"]
        within = 0.5 <= row["braid_elongation_m"] / 1.5e-3 <= 2.0 and 0.5 <= share / 5.0 <= 2.0
        verdict = "within a factor of two of the seed's figures" if within else "not within a factor of two"
        lines.append(
            f"- Seed 8.1.3: braid deformation lengthens a HAM by about 1.5 mm at 7 MPa, about 5% of its "
            f"displacement. {row['preset']}: {_mm(row['braid_elongation_m'])} mm, {share:.1f}% of its "
            f"{_mm(row['max_stroke_m'])} mm stroke: {verdict}. A consistency check, not a prediction: the "
            f"seed gives no braid data, and the presets' aramid yarn section was chosen with this figure in mind."
        )
    return lines


def render_markdown(rows: list[dict], elapsed: float) -> str:
    lines = [
        "# famsim reproduction report",
        "",
        "Open-loop validation of every preset (seed appendix A): quasi-static free contraction and the "
        "responses to square-wave valve commands at 0.5, 1 and 2 Hz "
        f"({SETTINGS.duration:g} s each, RK4 at {1 / SETTINGS.step:g} Hz, commands at "
        f"{1 / SETTINGS.command_period:g} Hz, amplitude {SETTINGS.amplitude:g} V). "
        f"Total time {elapsed:.1f} s.",
        "",
        "The seed does not give its actuators' dimensions; the presets' geometry and materials are "
        "representative choices, and one constant per preset (k or C3) was solved for so that the free "
        "contraction at the rated pressure matches the seed's stroke. The stroke column checks that solve; "
        "it is not an independent prediction.",
        "",
        "## Stroke at the rated pressure",
        "",
        "| preset | famsim max stroke [mm] | seed stroke [mm] | difference [%] | braid elongation [mm] |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        difference = "–" if row["stroke_error_pct"] is None else f"{row['stroke_error_pct']:+.3f}"
        lines.append(
            f"| {row['preset']} | {_mm(row['max_stroke_m'])} | {_mm(row['target_stroke_m'])} | "
            f"{difference} | {_mm(row['braid_elongation_m'])} |"
        )
    lines += ["", "## Model claims of the seed", ""] + _verdicts(rows)
    lines += [
        "",
        "## Square-wave responses",
        "",
        "A HAM's pressure can pass its supply pressure for a moment: when the valve closes on a moving mass, "
        "the mass compresses the oil, and the servo valve then flows back to supply.",
        "",
        "| preset | wave | status | max contraction [mm] | max pressure [kPa] |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        for label, wave in row["square_waves"].items():
            lines.append(
                f"| {row['preset']} | {label} | {wave['status']} | {_mm(wave['max_contraction_m'])} | "
                f"{wave['max_pressure_pa'] / 1e3:.1f} |"
            )
    lines += ["", "## Figures", ""]
    for row in rows:
        name = row["preset"]
        lines.append(f"### {name}")
        lines.append("")
        lines.append(f"![free contraction](validation/{name}/free_contraction.png)")
        for frequency in SQUARE_WAVE_FREQUENCIES:
            label = frequency_label(frequency)
            lines.append(f"![{label}](validation/{name}/square_{label}.png)")
        lines.append("")
    return "\n".join(lines) + "\n"


def festo_study() -> dict:
    """The Festo catalog study (famsim.catalog): every end model, fixed and fitted braid
    angle, both muscles; the presets' fits with their intervals; the held-out prediction."""
    import numpy as np

    from famsim.catalog import (
        HELD_OUT_CHECKS_KPA,
        HELD_OUT_PRESSURES_KPA,
        MUSCLES,
        PRESET_MODELS,
        catalog,
        catalog_study,
        held_out_prediction,
        preset_fit,
        pressure_linearity_residuals,
        suspect,
    )
    from famsim.forcemap import force_map_accuracy

    presets, evidence = {}, {}
    for muscle in MUSCLES:
        fit = preset_fit(muscle)
        data = catalog(muscle)
        end_model, second_order, _ = PRESET_MODELS[muscle]
        presets[muscle] = {
            "end_model": end_model,
            "tube": "Mooney-Rivlin + C3" + (" + Yeoh C20" if second_order else ""),
            "accuracy": fit.accuracy.to_dict(),
            "accuracy_with_every_catalog_point": force_map_accuracy(fit.plant, [data]).to_dict(),
            "estimates": {n: e.to_dict() for n, e in fit.estimates.items()},
        }
        residuals = pressure_linearity_residuals(data)
        bad = suspect(muscle, data)
        order = np.argsort(-np.abs(np.nan_to_num(residuals)))
        evidence[muscle] = {
            "median_abs_residual_n": float(np.nanmedian(np.abs(residuals))),
            "max_force_n": float(np.abs(data.force).max()),
            "largest": [
                {
                    "pressure_kpa": float(data.pressure[i] / 1e3),
                    "relative_contraction": float(data.contraction[i]),
                    "force_n": float(data.force[i]),
                    "residual_n": float(residuals[i]),
                    "left_out": bool(bad[i]),
                }
                for i in order[:3]
            ],
        }
    return {
        "study": catalog_study(),
        "presets": presets,
        "misread_points": evidence,
        "held_out": [
            held_out_prediction(muscle, pair)
            for muscle in MUSCLES
            for pair in (HELD_OUT_PRESSURES_KPA, *HELD_OUT_CHECKS_KPA)
        ],
    }


def render_festo(festo: dict) -> list[str]:
    """The report's section on the Festo presets (issue 12)."""
    import math

    lines = [
        "## Festo DMSP presets: fits to the catalog force maps",
        "",
        "Festo's datasheet force maps of the DMSP-20 and DMSP-40 (force at held relative contraction, 0 to "
        "600 kPa; `src/famsim/data/festo/`). Errors as % of the largest |force| in the data (the literature's "
        "measure) and as % of stroke, the stroke being Festo's rated 25% of L0 (the largest contraction in "
        "the data): the displacement from the measured length to the nearest length at which the model holds "
        "the measured force at that pressure, on the P > 0 curves only (at P = 0 the compressed tube's force is "
        "flat, -270 N at 12.5% and -287 N at 25% on the DMSP-20: the holding length is undetermined; that "
        "curve counts in the force measure). Every fit minimises both errors together (two channels weighted "
        "by their own noise level; famsim.forcemap.fit_force_map). Target of issue 12: 3% in both. "
        "`inf`: at some point the model holds that force at no length.",
        "",
        "One catalog point is left out as misread (famsim.catalog.SUSPECT_POINTS). At a held length every "
        "model here is linear in the pressure (F = P A(L) - F_s(L)), and so is the catalog: the force of each "
        "point against the straight line through the other curves' forces at its contraction "
        "(famsim.catalog.pressure_linearity_residuals), the three largest:",
        "",
    ]
    for muscle, e in festo["misread_points"].items():
        worst = "; ".join(
            f"{p['pressure_kpa']:g} kPa at {p['relative_contraction']:.1%}: {p['residual_n']:+.1f} N"
            + (" (left out)" if p["left_out"] else "")
            for p in e["largest"]
        )
        lines.append(
            f"- {muscle}: median |residual| {e['median_abs_residual_n']:.1f} N of {e['max_force_n']:.0f} N; {worst}."
        )
    lines += [
        "",
        "The DMSP-20's 200 kPa point at 12% (112 N) is 18 times the median off that line, 1.9% of the max "
        "force, and its own curve is convex everywhere but there (slopes -1830, -2960, -1670 N per unit "
        "contraction either side): a reading error. Nothing else is left out; the table below is on the "
        "catalogs without that point.",
        "",
        "Gaylord's cylinder against each correction (end model), the tube with and without Yeoh's C20, with "
        "the braid angle fixed at 25 deg (the rated-force estimate) and fitted:",
        "",
        "| muscle | end model | tube | braid angle | theta0 [deg] | max % of max force | RMS % of max force | "
        "max % of stroke (P > 0) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in festo["study"]:
        lines.append(
            f"| {row['muscle']} | {row['end_model']} | {row.get('tube', 'Mooney-Rivlin + C3')} | "
            f"{row['braid_angle']} | {row['theta0_deg']:.2f} | "
            f"{row['max_percent_of_max_force']:.2f} | {row['rms_percent_of_max_force']:.2f} | "
            f"{row['max_percent_of_stroke_pressurised']:.2f} |"
        )
    lines += ["", "The presets (braid angle fitted) and their 95% intervals:", ""]
    for muscle, preset in festo["presets"].items():
        parts = []
        for name, e in preset["estimates"].items():
            low, high = e["interval_95"]
            if name == "braid_angle":
                parts.append(
                    f"theta0 {math.degrees(e['value']):.3f} deg [{math.degrees(low):.3f}, {math.degrees(high):.3f}]"
                )
            else:
                parts.append(f"{name} {e['value']:.4g} [{low:.4g}, {high:.4g}] {e['unit']}".rstrip())
        a = preset["accuracy"]
        every = preset["accuracy_with_every_catalog_point"]
        lines.append(
            f"- {muscle} (end model {preset['end_model']}, tube {preset['tube']}): {'; '.join(parts)}. "
            f"Max {a['max_abs_percent_of_max_force']:.2f}% of max force, "
            f"{a['max_abs_percent_of_stroke']:.2f}% of stroke: "
            f"{'within' if a['within_target'] else 'outside'} the 3% target"
            + (
                f" (with the misread point: {every['max_abs_percent_of_max_force']:.2f}% and "
                f"{every['max_abs_percent_of_stroke']:.2f}%)."
                if every["max_abs_percent_of_stroke"] != a["max_abs_percent_of_stroke"]
                else "."
            )
        )
    lines += [
        "",
        "Fitted on five pressure curves, predicting the other two (target: 4% of stroke; 200 and 500 kPa "
        "first, then the lowest and the highest curves held out, predicted by extrapolation in pressure):",
        "",
    ]
    for held in festo["held_out"]:
        lines.append(
            f"- {held['muscle']}: held out {', '.join(f'{p:g}' for p in held['held_out_kpa'])} kPa: "
            f"max {held['held_out_max_percent_of_stroke']:.1f}% of stroke, "
            f"{held['held_out_max_percent_of_max_force']:.2f}% of max force (of the held-out curves' own "
            f"stroke {held['held_out_stroke_m'] * 1e3:.1f} mm and max force {held['held_out_max_force_n']:.0f} N)"
            f": {'met' if held['held_out_max_percent_of_stroke'] <= 4.0 else 'not met'}."
        )
    lines += [
        "",
        "What the corrections do: the DMSP-20's catalog force per unit pressure is flat in stretch (2.56 N/kPa "
        "from -4% to -1%, 2.53 at L0) where Gaylord's cylinder at any braid angle that fits the contracted "
        "side rises by 13%; Tondu & Lopez's factor (it goes to 1) and Chou & Hannaford's wall do not flatten "
        "it, the end region's deficit (reconstructed: docs/model-notes.md) does. The tube alone (P = 0) rises "
        "from 0 to 684 N over 4% of stretch and flattens to -287 N in compression: Yeoh's C20 follows that "
        "together with Mooney-Rivlin's C1 and C2 (positive on the DMSP-20, negative on the DMSP-40, as in "
        "Yeoh's own fits).",
        "",
        "The DMSP-10 preset has no curve: it is the DMSP-20's fit at a 10 mm bore, its "
        "braid angle solved for Festo's 630 N at 600 kPa (tools/derive_festo_presets.py).",
        "",
    ]
    return lines
