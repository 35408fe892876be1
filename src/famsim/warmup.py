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
"""

from __future__ import annotations

import os
import sys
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
    """The force-map fits' residuals of the Festo study."""
    import numpy as np

    from famsim import forcemap
    from famsim.config import load_plant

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


def _compile_group(name: str) -> tuple[str, float, float]:
    """In a worker process: compile one group; its name, wall and CPU time [s]."""
    started, cpu = time.perf_counter(), time.process_time()
    GROUPS[name]()
    return name, time.perf_counter() - started, time.process_time() - cpu


def default_processes() -> int:
    """One process per core, at most one per group."""
    return max(1, min(len(GROUPS), os.cpu_count() or 1))


def warmup(
    processes: int | None = None, names: tuple[str, ...] = GROUP_NAMES
) -> dict[str, tuple[float, float]]:
    """Compile the groups ``names`` (default: all) in ``processes`` processes (default: one
    per core); returns each group's (wall, CPU) time [s]. A progress line on standard error
    counts the groups done."""
    from famsim._jit import JIT_ENABLED
    from famsim.progress import Progress

    if not JIT_ENABLED:
        return {}
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from famsim.reproduce import _end_with_parent, _start_method

    processes = max(1, processes or default_processes())
    times: dict[str, tuple[float, float]] = {}
    with Progress(len(names), "compiling") as progress:
        with ProcessPoolExecutor(
            max_workers=min(processes, len(names)),
            mp_context=multiprocessing.get_context(_start_method()),
            initializer=_end_with_parent if sys.platform.startswith("linux") else None,
        ) as pool:
            for future in as_completed([pool.submit(_compile_group, name) for name in names]):
                name, wall, cpu = future.result()
                times[name] = (wall, cpu)
                progress.advance(f"{name} ({wall:.0f} s)")
    return times


def cmd_warmup(args) -> int:  # noqa: ANN001 - argparse.Namespace
    """``famsim warmup``: compile, then one line with the time it took."""
    from famsim.cli import UsageError

    if args.processes is not None and args.processes < 1:
        raise UsageError(f"--processes: {args.processes} is not a number of processes; give 1 or more")
    started = time.perf_counter()
    times = warmup(args.processes)
    if not times:
        print("famsim warmup: nothing to compile (FAMSIM_NOJIT is set)")
        return 0
    cpu = sum(c for _, c in times.values())
    print(
        f"compiled {len(times)} groups of kernels in {time.perf_counter() - started:.1f} s "
        f"({cpu:.1f} s of CPU in {min(args.processes or default_processes(), len(times))} processes)"
    )
    return 0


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
