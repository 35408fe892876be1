"""``famsim warmup``: compile the kernels ``famsim reproduce`` runs into the compile cache, in
several processes at once, so that the first reproduction on a new machine does not.

A new machine's first reproduction compiles some 90 s of thread CPU (the slider's closed
loop, the open loop, the joint's closed loop, the force maps; ``benchmarks/README.md``,
``bench_compile.py``). Here each group of kernels is compiled by calling what needs it once,
on a real input of the reproduction (a closed-loop run of each experiment file on its
stands, one preset's validation without figures, the Festo study's residuals and a joint
run), each group in a process of its own: the groups' compilations share nothing but the
cache they write, so N processes take about 1/N of the time on N free cores. What a group
misses compiles when first run, as without the warm-up. ``make reproduce`` runs it after the
install (``make test`` does not: the suite compiles what it calls).

Nothing is compiled when ``FAMSIM_NOJIT=1``; a group whose kernels are all in the cache
loads them (a second warm-up takes seconds).

A group that fails is named on standard error (exit status 1) and the others are compiled; a
process that dies (out of memory, say) costs only its own group. The processes are one per
core of this process's CPU affinity, and none where the system cannot start one (the groups
then compile here, one after another). Ctrl-C stops them all.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path


def compile_slider_loop() -> None:
    """The slider's closed loop on each experiment file's ideal and calibrated stands (one run
    of each file's first law on its first trajectory); reading the files compiles the rest
    states and the affine forms their checks use."""
    from famsim.calibrate import calibrated_spec, load_calibrations
    from famsim.experiments.run import simulate
    from famsim.experiments.spec import builtin_experiments, load_experiment

    calibrations = load_calibrations()
    for name in builtin_experiments():
        spec = load_experiment(name)
        for stand in (spec, calibrated_spec(spec, calibrations)):
            if stand is not None:
                law = stand.laws[0]
                simulate(stand, law, stand.trajectories[0], law.seed_gains or law.tuning_start)


def compile_open_loop() -> None:
    """The open loop and the quasi-static solvers: one preset of each kind validated as the
    reproduction validates it, without figures, into a temporary folder."""
    from famsim.config import load_plant, preset_names
    from famsim.reproduce import SETTINGS, braid_elongation
    from famsim.validation import run_validation

    kinds: dict[str, str] = {}
    for name in preset_names():
        kinds.setdefault(name.split("-")[0], name)
    with tempfile.TemporaryDirectory() as folder:
        for name in kinds.values():
            plant = load_plant(name)
            run_validation(plant, Path(folder) / name, SETTINGS, figures=False)
            if plant.braid.deformation:
                braid_elongation(plant)


def compile_force_maps() -> None:
    """The force-map fits' residuals of the Festo study, and the CSV writer's formatting
    (:mod:`famsim.csvtext`), which every reproduction's time series use."""
    import numpy as np

    from famsim import forcemap
    from famsim.config import load_plant
    from famsim.csvtext import table_text

    table_text(np.array([[0.5, -1e-40], [1e300, 3.0]]))

    festo = forcemap.compiled(load_plant("festo-dmsp-20"))
    points = np.array([2e5, 4e5])
    forcemap._forces(festo, points, np.array([0.01, 0.02]), np.ones(2))
    forcemap._holding_all(festo, points, np.array([100.0, 200.0]), np.array([0.01, 0.02]), 0.0, 0.05, 1e-3)


def compile_joint_loop() -> None:
    """The joint's closed loop and what the joint experiments call besides (a one-sample run
    of the joint SMC, a rest state, a stiffness)."""
    from famsim import trajectory as tr
    from famsim.control.joint import JointController, JointGains
    from famsim.rigs.antagonist import joint_stiffness, resting_pressures
    from famsim.rigs.antagonist_file import load_rig
    from famsim.rigs.joint_loop import simulate_joint_closed_loop
    from famsim.signal import EstimatorSettings

    p = load_rig("joint-pam-23mm").parameters()
    gains = JointGains(lam=30.0, eta=20.0, phi=2.0, kp=1.0, sum_rate=10.0, pressure_sum=600e3)
    controller = JointController("joint-smc", gains, 1e-3, EstimatorSettings())
    simulate_joint_closed_loop(p, controller, tr.sine(0.0, 0.1, 0.5, 1e-3), model=p, dt=1e-4)
    joint_stiffness(0.0, *resting_pressures(p, 0.0, 600e3), p)


GROUPS: dict[str, Callable[[], None]] = {
    "slider closed loop": compile_slider_loop,
    "joint closed loop": compile_joint_loop,
    "open loop and quasi-statics": compile_open_loop,
    "force maps": compile_force_maps,
    "sweep lanes": lambda: __import__("famsim.lanes", fromlist=["warm_up"]).warm_up(),
}
"""The groups of kernels, costliest first (the first process takes the first)."""

GROUP_NAMES = tuple(GROUPS)

ENDED_ABRUPTLY = "its process ended abruptly (out of memory, or killed)"
"""Why a group whose compiling process died is not compiled (:func:`warmup`)."""


def _compile_group(name: str) -> tuple[str, float, float]:
    """In a worker process: compile one group; its name, wall and CPU time [s]."""
    started, cpu = time.perf_counter(), time.process_time()
    GROUPS[name]()
    return name, time.perf_counter() - started, time.process_time() - cpu


def _cores() -> int:
    """The cores this process may run on (its CPU affinity, which a container or ``taskset``
    narrows; ``os.cpu_count`` counts the machine's)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not on every system
        return os.cpu_count() or 1


def default_processes() -> int:
    """One process per core this process may use, at most one per group."""
    return max(1, min(len(GROUPS), _cores()))


def _compile_in_processes(
    names: list[str],
    processes: int,
    times: dict[str, tuple[float, float]],
    failed: dict[str, str],
    progress,  # noqa: ANN001 - famsim.progress.Progress
) -> list[str]:
    """Compile ``names`` in ``processes`` processes into ``times`` (each done group's wall
    and CPU [s]) and ``failed`` (each failed group's error); returns the groups left
    undone because a process ended abruptly (which breaks the whole pool)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    from famsim.reproduce import _side_call, _side_process_start, _start_method, stop_processes

    def record(name: str, outcome: Callable[[], tuple[str, float, float]]) -> None:
        try:
            _, wall, cpu = outcome()
        except BrokenProcessPool:  # undone: the caller runs it again
            return
        except Exception as error:  # noqa: BLE001 - named, and the other groups compiled
            failed[name] = f"{type(error).__name__}: {' '.join(str(error).split())[:300]}"
            progress.advance(f"{name} failed")
            return
        times[name] = (wall, cpu)
        progress.advance(f"{name} ({wall:.0f} s)")

    try:
        pool = ProcessPoolExecutor(
            max_workers=min(processes, len(names)),
            mp_context=multiprocessing.get_context(_start_method()),
            initializer=_side_process_start,
        )
    except (OSError, ValueError, NotImplementedError):  # no processes here (no /dev/shm, a sandbox)
        for name in names:  # compiled in this process, one group after another
            record(name, lambda name=name: _compile_group(name))
        return []
    try:
        futures = {pool.submit(_side_call, _compile_group, name): name for name in names}
        for future in as_completed(futures):
            record(futures[future], future.result)
    except BaseException:  # Ctrl-C: no group compiles on after it
        stop_processes(pool)
        raise
    pool.shutdown(wait=True)
    return [name for name in names if name not in times and name not in failed]


def warmup(
    processes: int | None = None, names: tuple[str, ...] | None = None
) -> tuple[dict[str, tuple[float, float]], dict[str, str]]:
    """Compile the groups ``names`` (default: all) in ``processes`` processes (default: one
    per core); returns each compiled group's (wall, CPU) time [s] and each failed group's
    error. A group that fails leaves the others to compile. When a process ends abruptly
    (out of memory, a signal), the groups it left undone are compiled again, each in a
    process of its own, so that the one that ends its process is named. A progress line on
    standard error counts the groups done. Nothing when ``FAMSIM_NOJIT=1``."""
    from famsim._jit import JIT_ENABLED
    from famsim.progress import Progress

    if not JIT_ENABLED:
        return {}, {}
    names = tuple(GROUPS) if names is None else tuple(names)
    processes = max(1, processes or default_processes())
    times: dict[str, tuple[float, float]] = {}
    failed: dict[str, str] = {}
    with Progress(len(names), "compiling") as progress:
        undone = _compile_in_processes(list(names), processes, times, failed, progress)
        for name in undone:
            if _compile_in_processes([name], 1, times, failed, progress):
                failed[name] = ENDED_ABRUPTLY
                progress.advance(f"{name} failed")
    return times, failed


def cmd_warmup(args) -> int:  # noqa: ANN001 - argparse.Namespace
    """``famsim warmup``: compile, then one line with the time it took, and one line for each
    group that failed (exit status 1: its kernels compile when first run)."""
    from famsim.cli import EXIT_FAILED_RUN, EXIT_OK, UsageError, warn

    if args.processes is not None and args.processes < 1:
        raise UsageError(f"--processes: {args.processes} is not a number of processes; give 1 or more")
    started = time.perf_counter()
    times, failed = warmup(args.processes)
    if not times and not failed:
        print("famsim warmup: nothing to compile (FAMSIM_NOJIT is set)")
        return EXIT_OK
    cpu = sum(c for _, c in times.values())
    processes = min(args.processes or default_processes(), len(GROUPS))
    print(
        f"compiled {len(times)} of {len(times) + len(failed)} groups of kernels in "
        f"{time.perf_counter() - started:.1f} s ({cpu:.1f} s of CPU in {processes} processes)"
    )
    warn(
        [
            f"warmup: group {name!r} was not compiled ({why}); its kernels compile when first run"
            for name, why in failed.items()
        ]
    )
    return EXIT_FAILED_RUN if failed else EXIT_OK


def add_parser(commands) -> None:  # noqa: ANN001 - argparse's subparsers
    """The ``warmup`` subcommand (registered by :mod:`famsim.cli`)."""
    parser = commands.add_parser(
        "warmup", help="compile the kernels famsim reproduce runs into the cache (once after an install)"
    )
    parser.add_argument(
        "--processes",
        type=int,
        default=None,
        help=f"compiling processes (default: one per core, at most {len(GROUPS)})",
    )
    parser.set_defaults(handler=cmd_warmup)
