"""Speed benchmark: a Monte Carlo sweep of the PAM qSMC experiment, on 1 and 2 threads and on
a Dask LocalCluster, beside a plain Python loop of single runs.

The target (the project's issue 5, "Speed"): 1,000 Monte Carlo runs of the PAM qSMC
square-like experiment (20 s each at 1 kHz control, 10 kHz integration) in at most 30 s on
this 2-core machine.

The experiment is ``pam-case-study-1`` as famsim ships it: the full PAM model
(``pam-23mm-full``: Mooney-Rivlin tube with C3, braid friction, ISO 6358 valve) as the
stand, qSMC with its tuning-start gains, the "square" trajectory (two square-like cycles,
5 s transitions: 20 s), 1 ms control, 0.1 ms RK4, 1 um encoder, pressure noise, one sample
of delay and a 100 Hz valve. Each run draws C1, C2, C3, the friction coefficient and the
moving mass uniformly within +-20 %.

Rows, in one process after compilation (the first sweep's compile or cache load is timed
on its own):

1. **Python loop**: ``simulate_closed_loop`` and the metrics, one run after another, in a
   plain ``for`` loop: what a user would write without famsim's sweeps (the peer);
2. **famsim sweep, 1 thread** and **2 threads**: ``famsim.sweep.run_sweep``, i.e. the whole
   thing: drawing, running, metrics, safe-range check, the journal line of every run, the
   Parquet table and summary (figures off), every run alone (``simulate_closed_loop``);
   **famsim sweep in lanes, 1 thread** and **2 threads**: the same sweep with its runs in
   lock step (``famsim.lanes``, SIMD across runs, ``famsim.sweep.execute.LANE_WIDTH`` runs a
   batch: what ``run_sweep`` does by default), the rows bit-identical to the single runs';
3. **famsim sweep on a Dask LocalCluster** (2 worker processes, 1 thread each, on loopback;
   the cluster's start-up is timed apart).

Every row also gives its CPU time per run split in two: the compiled loop's (the thread CPU
time of every ``run_closed_loop`` call, and of every ``famsim.lanes.run_lanes`` call of the
lanes rows, counted by a wrapper around it; numba runs it without the GIL, so each call's
thread time is that run's, or that batch's, loop alone) and the rest, the sweep's own
Python work (drawing, set-up, metrics, checks, journal, table, summary): the process's CPU
time less the loops'.

``--revision REV`` measures the rows for famsim as it is at the git revision ``REV`` too
(checked out into a temporary worktree, its own compile cache), before the working tree's,
each in a fresh process (``PYTHONPATH`` on that tree's ``src``), so that before and after
meet the same machine in the same run.

Run: ``.venv/bin/python benchmarks/bench_sweep.py [--runs 1000] [--rows loop,1,2,dask]
[--stands linear,full,ham,ham-smc] [--revision main] [--update-readme]`` (rows: ``loop,1,2,lanes1,lanes2,dask``);
``--robustness`` measures ``famsim reproduce``'s robustness sweeps instead, every run alone and in
lanes. Not a test: pytest never collects it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from bench_open_loop import load_average, machine, source_digest, update_readme  # noqa: E402

BEGIN_MARK = "<!-- sweep results:begin (written by bench_sweep.py --update-readme) -->"
END_MARK = "<!-- sweep results:end -->"
TARGET_RUNS, TARGET_SECONDS = 1000, 30.0
STAND_TARGETS = {"linear": 8.0, "full": 15.0}
"""Issue 17's targets for 1,000 runs on 2 cores [s], tighter than issue 5's 30 s for either."""
ROWS = {
    "loop": "Python loop of single runs",
    "1": "famsim sweep, 1 thread",
    "2": "famsim sweep, 2 threads",
    "lanes1": "famsim sweep in lanes, 1 thread",
    "lanes2": "famsim sweep in lanes, 2 threads",
}
"""Rows 1 and 2 run every run alone (``famsim.sweep.execute.LANE_WIDTH`` 0, where the tree
has lanes); the lanes rows run them in lock step (famsim.lanes, ``LANE_WIDTH`` as shipped)."""


_FULL_FIELDS = ("tube.c1", "tube.c2", "tube.c3", "friction.coefficient", "load.moving_mass")
STANDS = {
    "full": ("pam-case-study-1", _FULL_FIELDS, "qsmc", "square"),
    "linear": (
        str(HERE / "pam-qsmc-linear-stand.toml"),
        ("tube.stiffness", "load.moving_mass", "load.damping"),
        "qsmc",
        "square",
    ),
    "ham": ("ham-position", _FULL_FIELDS, "pid", "square-22"),
    "ham-smc": ("ham-position", _FULL_FIELDS, "smc", "square-22"),
}
"""``(experiment, fields drawn within +-20 %, law, trajectory)`` of each stand: the PAM
experiment's own stand (the full PAM model) and the linear PAM stand of the closed-loop
benchmark's PAM qSMC case under qSMC; the HAM position experiment's full HAM stand under its
PID and its model-based HAM SMC (the HAM stands' lanes: issue 17 part 2, second half)."""


def document(runs: int, stand: str) -> dict:
    experiment, fields, law, trajectory = STANDS[stand]
    vary = [{"field": f"plant.{field}", "relative": 0.2} for field in fields]
    return {
        "sweep": {
            "name": f"bench-{law}-{stand}",
            "experiment": experiment,
            "trajectory": trajectory,
            "laws": [law],
            "gains": "tuning-start",
            "samples": runs,
            "seed": 1,
            "chunk_size": 25,
        },
        "vary": vary,
    }


class LoopClock:
    """Sums the thread CPU time of every call of the compiled closed loop
    (``famsim.closed_loop.run_closed_loop``, and the lanes' ``famsim.lanes.run_lanes`` where
    the tree has them), in whatever thread it runs."""

    def __init__(self) -> None:
        import importlib

        self.seconds = 0.0
        self.lock = threading.Lock()
        for module_name, name in (("famsim.closed_loop", "run_closed_loop"), ("famsim.lanes", "run_lanes")):
            try:
                module = importlib.import_module(module_name)
            except ImportError:  # an older tree without lanes
                continue
            setattr(module, name, self.timed(getattr(module, name)))

    def timed(self, loop):  # noqa: ANN001, ANN201 - a compiled function and its timed wrapper
        def timed(*args):  # noqa: ANN002, ANN202
            started = time.thread_time()
            try:
                return loop(*args)
            finally:
                spent = time.thread_time() - started
                with self.lock:
                    self.seconds += spent

        return timed

    def take(self) -> float:
        """The seconds counted since the last take."""
        with self.lock:
            seconds, self.seconds = self.seconds, 0.0
        return seconds


def python_loop(spec) -> tuple[float, float]:  # noqa: ANN001 - SweepSpec
    """Wall-clock and process CPU seconds for the plain loop of single runs (simulate, then
    metrics)."""
    from famsim.closed_loop import simulate_closed_loop
    from famsim.control.controller import Controller
    from famsim.experiments.run import run_metrics
    from famsim.sweep.execute import expand
    from famsim.sweep.spec import apply_values

    experiment = spec.experiment
    law = spec.laws[0]
    base = experiment.plant_for(spec.trajectory)
    started, started_cpu = time.perf_counter(), time.process_time()
    for case in expand(spec):
        # the valve's bandwidth is the plant's own (plant.valve.bandwidth, from the stand's file)
        plant, sensors, gains = apply_values(base, experiment.sensors, law.tuning_start, dict(case.values))
        controller = Controller(
            law.law, gains, experiment.sample_period, experiment.estimator, model=law.model
        )
        result = simulate_closed_loop(
            plant,
            controller,
            spec.trajectory.trajectory,
            sensors=sensors,
            dt=experiment.integrator_step,
            seed=case.noise_seed,
            method=experiment.method,
        )
        run_metrics(spec.trajectory, result)
    return time.perf_counter() - started, time.process_time() - started_cpu


def sweep_seconds(
    spec,  # noqa: ANN001 - SweepSpec
    workers: int | None = None,
    scheduler: str | None = None,
    lanes: bool | None = None,
) -> tuple[float, int, float]:
    """``(wall-clock seconds, completed runs, this process's CPU seconds)`` of one sweep;
    ``lanes`` False runs every run alone, True in lanes (where the tree has them), None as
    the tree does by default."""
    import famsim.sweep.execute as execute
    from famsim.sweep import run_sweep

    shipped = getattr(execute, "LANE_WIDTH", None)
    if shipped is not None and lanes is False:
        execute.LANE_WIDTH = 0
    try:
        with tempfile.TemporaryDirectory() as folder:
            started_cpu = time.process_time()
            outcome = run_sweep(
                spec, folder, workers=workers, scheduler=scheduler, figures=False, progress=False
            )
            completed = sum(row["status"] == "success" for row in outcome.rows)
            sweep_seconds.last_runs = len(outcome.rows)  # type: ignore[attr-defined]
            return outcome.elapsed, completed, time.process_time() - started_cpu
    finally:
        if shipped is not None:
            execute.LANE_WIDTH = shipped


def bench_stand(stand: str, runs: int, distributed, chosen: list[str]) -> tuple[dict, float, float]:  # noqa: ANN001
    """``(rows: how -> (seconds, completed runs, CPU seconds of this process, of which the
    compiled loops' CPU seconds), first sweep's seconds, cluster start-up seconds)`` for the
    ``chosen`` rows (keys of :data:`ROWS`, or ``dask``)."""
    from famsim.sweep import parse_sweep

    spec = parse_sweep(document(runs, stand), f"benchmark sweep ({stand} stand)")
    warm = parse_sweep(document(4, stand), "warm-up sweep")
    started = time.perf_counter()
    sweep_seconds(warm, workers=1, lanes=False)
    if any(row.startswith("lanes") for row in chosen):
        sweep_seconds(warm, workers=1, lanes=True)  # the lanes' compilation or cache load
    first = time.perf_counter() - started
    clock = LoopClock()
    rows = {}
    clock.take()
    if "loop" in chosen:
        seconds, cpu = python_loop(spec)
        rows[ROWS["loop"]] = (seconds, runs, cpu, clock.take())
    for workers in (1, 2):
        if str(workers) in chosen:
            rows[ROWS[str(workers)]] = (*sweep_seconds(spec, workers=workers, lanes=False), clock.take())
    for workers in (1, 2):
        if f"lanes{workers}" in chosen:
            import famsim.sweep.execute as execute

            if getattr(execute, "LANE_WIDTH", 0) >= 2:
                rows[ROWS[f"lanes{workers}"]] = (
                    *sweep_seconds(spec, workers=workers, lanes=True),
                    clock.take(),
                )
    if "dask" not in chosen:
        return rows, first, float("nan")
    started = time.perf_counter()
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        cluster_start = time.perf_counter() - started
        sweep_seconds(warm, scheduler=cluster.scheduler_address)  # each worker loads the compile cache
        rows["famsim sweep, Dask LocalCluster (2 processes)"] = (
            *sweep_seconds(spec, scheduler=cluster.scheduler_address),
            float("nan"),  # the loops ran in the workers' processes
        )
    return rows, first, cluster_start


def bench_robustness(workers: int = 2) -> list[tuple[str, int, float, float, float, float, int]]:
    """``famsim reproduce``'s robustness sweeps (the built-in sweeps of ``famsim.sweep``'s
    data, every experiment's), each run with its laws' tuning-start gains (the tuned gains
    are what reproduce hands them; the cost per run is alike) every run alone and then in
    lanes, on ``workers`` threads: ``(sweep, runs, seconds alone, CPU seconds alone, seconds
    in lanes, CPU seconds in lanes, runs that went in lanes)`` per sweep."""
    import dataclasses

    from famsim import lanes
    from famsim.sweep.spec import builtin_sweeps, load_sweep

    laned = [0]
    run_batch = lanes.run_batch

    def counting(runs, *arguments):  # noqa: ANN001, ANN002, ANN202
        laned[0] += len(runs)
        return run_batch(runs, *arguments)

    lanes.run_batch = counting
    rows = []
    for name in builtin_sweeps():
        spec = dataclasses.replace(load_sweep(name), gain_source="tuning-start")
        alone, alone_cpu = sweep_seconds(spec, workers=workers, lanes=False)[::2]
        laned[0] = 0
        together, together_cpu = sweep_seconds(spec, workers=workers, lanes=True)[::2]
        runs = sweep_seconds.last_runs  # type: ignore[attr-defined]
        rows.append((name, runs, alone, alone_cpu, together, together_cpu, laned[0]))
        print(f"{name}: done", file=sys.stderr, flush=True)
    lanes.run_batch = run_batch
    return rows


def report_robustness(info: dict, rows: list) -> str:
    lines = [
        f"{info['date']}. famsim {info['revision']}, source digest {info['digest']}; load average at the start "
        f"{info['load_start']}, at the end {info['load_end']}. `famsim reproduce`'s robustness sweeps, tuning-start "
        "gains, 2 threads, each sweep every run alone, then in lanes (after a warm-up of both):",
        "",
        "| sweep | runs | alone: seconds | alone: CPU seconds | lanes: seconds | lanes: CPU seconds | runs in lanes |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, runs, alone, alone_cpu, together, together_cpu, laned in rows:
        lines.append(
            f"| {name} | {runs} | {alone:.1f} | {alone_cpu:.1f} | {together:.1f} | {together_cpu:.1f} | {laned} |"
        )
    totals = [sum(row[index] for row in rows) for index in (1, 2, 3, 4, 5, 6)]
    lines.append(
        f"| all | {totals[0]} | {totals[1]:.1f} | {totals[2]:.1f} | {totals[3]:.1f} | {totals[4]:.1f} | {totals[5]} |"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--runs", type=int, default=TARGET_RUNS, help=f"Monte Carlo runs (default {TARGET_RUNS})"
    )
    parser.add_argument(
        "--stands", default="linear,full", help="which stands, comma-separated (default linear,full)"
    )
    parser.add_argument(
        "--rows",
        default="loop,1,2,lanes1,lanes2,dask",
        help="which rows, comma-separated: loop (the Python loop, the peer), 1 and 2 (threads, every run "
        "alone), lanes1 and lanes2 (threads, runs in lanes), dask (default all)",
    )
    parser.add_argument(
        "--revision",
        help="also measure famsim at this git revision (before the working tree, fresh processes)",
    )
    parser.add_argument(
        "--update-readme", action="store_true", help="rewrite the sweep section of benchmarks/README.md"
    )
    parser.add_argument(
        "--robustness",
        action="store_true",
        help="instead: famsim reproduce's robustness sweeps, every run alone and in lanes (2 threads)",
    )
    parser.add_argument(
        "--json", action="store_true", help=argparse.SUPPRESS
    )  # one tree's rows, for --revision
    args = parser.parse_args(argv)
    if args.robustness:
        info = machine()
        info["digest"] = source_digest()
        rows = bench_robustness()  # the first sweeps' compilation: warm the cache before timing
        rows = bench_robustness()
        info["load_end"] = load_average()
        print(report_robustness(info, rows))
        return
    chosen = args.rows.split(",")
    stands = args.stands.split(",")

    distributed = None
    if "dask" in chosen:
        import distributed

    if args.json:
        results = {stand: bench_stand(stand, args.runs, distributed, chosen) for stand in stands}
        print(json.dumps({"digest": source_digest(), "results": results}))
        return
    info = machine()
    if args.revision:
        trees = compare_trees(args.revision, args.runs, args.rows, stands)
        info["digest"] = trees["working tree"]["digest"]
        info["load_end"] = load_average()
        text = report_trees(info, args.runs, args.revision, trees)
        print(text)
        print(json.dumps(trees))
    else:
        info["digest"] = source_digest()
        results = {stand: bench_stand(stand, args.runs, distributed, chosen) for stand in stands}
        info["load_end"] = load_average()
        if source_digest() != info["digest"]:
            raise SystemExit("famsim's source changed during the benchmark; run it again")
        text = report(info, args.runs, results)
        print(text)
        print(
            json.dumps(
                {
                    stand: {
                        name: {"seconds": s, "completed": c, "cpu_seconds": u, "loop_cpu_seconds": loop}
                        for name, (s, c, u, loop) in rows.items()
                    }
                    for stand, (rows, _, _) in results.items()
                }
            )
        )
    if args.update_readme:
        update_readme(text, BEGIN_MARK, END_MARK)


def run_tree(source: Path, cache: Path | None, runs: int, rows: str, stand: str) -> dict:
    """One stand's rows measured by this script in a fresh process on famsim from ``source``
    (compile cache ``cache``, default the usual one)."""
    environment = dict(os.environ, PYTHONPATH=str(source / "src"))
    if cache is not None:
        environment["FAMSIM_CACHE_DIR"] = str(cache)
    command = [sys.executable, str(Path(__file__).resolve()), "--json", "--runs", str(runs)]
    done = subprocess.run(
        [*command, "--rows", rows, "--stands", stand], env=environment, capture_output=True, text=True
    )
    if done.returncode != 0:
        raise SystemExit(f"the benchmark failed on {source}:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def compare_trees(revision: str, runs: int, rows: str, stands: list[str]) -> dict:
    """``{"revision" | "working tree": {"digest", "results": {stand: bench_stand's}}}``, the
    revision's rows of each stand measured just before the working tree's."""
    trees: dict[str, dict] = {"revision": {"results": {}}, "working tree": {"results": {}}}
    with tempfile.TemporaryDirectory(prefix="famsim-bench-sweep-") as folder:
        old = Path(folder) / "old"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), revision],
            check=True,
            capture_output=True,
        )
        try:
            for stand in stands:
                for label, tree, cache in (
                    ("revision", old, Path(folder) / "cache-old"),
                    ("working tree", ROOT, None),  # its usual compile cache
                ):
                    measured = run_tree(tree, cache, runs, rows, stand)
                    trees[label]["digest"] = measured["digest"]
                    trees[label]["results"][stand] = measured["results"][stand]
                    print(f"{stand}: {label} done", file=sys.stderr, flush=True)
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], capture_output=True
            )
    return trees


def report_trees(info: dict, runs: int, revision: str, trees: dict) -> str:
    """The before (``revision``) and after (working tree) table of every stand and row."""
    lines = [
        f"{info['date']}. Machine: {info['cpu']}, {info['nproc']} cores, {info['platform']}; Python {info['python']}, "
        f"numba {info['numba']}; famsim {info['revision']} (source digest {info['digest']}) against `{revision}` "
        f"(digest {trees['revision']['digest']}), each stand's rows in a fresh process for the revision, then "
        f"one for the working tree; load average at the start {info['load_start']}, at the end {info['load_end']}.",
        "",
        f"{runs} Monte Carlo runs of qSMC on the square trajectory (20 s each at 1 kHz control and 10 kHz RK4, "
        "encoder, pressure noise, one sample of delay, 100 Hz valve). CPU per run: the process's CPU time over "
        "the runs; the compiled loop's: the thread CPU time of its `run_closed_loop` calls; the rest is the "
        "sweep's own Python work.",
        "",
        "| stand | how | famsim | seconds | per 1,000 runs [s] | completed | CPU per run [ms] | compiled loop "
        "[ms] | the rest [ms] |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for stand in trees["working tree"]["results"]:
        for name in trees["working tree"]["results"][stand][0]:
            for label in ("revision", "working tree"):
                seconds, completed, cpu, loop = trees[label]["results"][stand][0][name]
                which = f"`{revision}`" if label == "revision" else "this tree"
                lines.append(
                    f"| {stand} | {name} | {which} | {seconds:.1f} | {seconds * TARGET_RUNS / runs:.1f} | "
                    f"{completed}/{runs} | {cpu / runs * 1e3:.1f} | {loop / runs * 1e3:.1f} | "
                    f"{(cpu - loop) / runs * 1e3:.1f} |"
                )
    lines.append("")
    for stand, target in STAND_TARGETS.items():
        if stand not in trees["working tree"]["results"]:
            continue
        best = min(row[0] for row in trees["working tree"]["results"][stand][0].values())
        verdict = "met" if best * TARGET_RUNS / runs <= target else "not met"
        lines.append(
            f"Target (issue 17), {stand} stand: {TARGET_RUNS} runs in at most {target:g} s on 2 cores; fastest "
            f"here (this tree): {best * TARGET_RUNS / runs:.1f} s: **{verdict}**."
        )
    return "\n".join(lines)


STAND_TEXT = {
    "linear": "the linear PAM stand (`pam-23mm-linear`, the closed-loop benchmark's PAM qSMC case; stiffness, "
    "moving mass and damping drawn within +-20 %)",
    "full": "the experiment's own full PAM stand (`pam-case-study-1`: `pam-23mm-full`, Mooney-Rivlin tube with C3, "
    "friction, braid deformation, ISO 6358 valve; C1, C2, C3, friction and moving mass drawn within +-20 %)",
    "ham": "the HAM position experiment's full HAM stand (`ham-position`: `ham-a12-full`, Mooney-Rivlin tube with "
    "C3, friction, braid deformation, hydraulic chamber with entrained air, servo valve with its laminar band, "
    "100 Hz; C1, C2, C3, friction and moving mass drawn within +-20 %) under PID (its tuning start) on the 20 s "
    "square-22",
    "ham-smc": "the same full HAM stand under the model-based HAM SMC (6.51, observing with the full HAM model; "
    "its tuning start) on the 20 s square-22",
}


def report(info: dict, runs: int, results: dict) -> str:
    lines = [
        f"{info['date']}. Machine: {info['cpu']}, {info['nproc']} cores, {info['platform']}; Python {info['python']}, "
        f"numba {info['numba']}; famsim {info['revision']}, source digest {info['digest']}; "
        f"load average at the start {info['load_start']}, at the end {info['load_end']}.",
        "",
        f"{runs} Monte Carlo runs of each stand's law on a square-like trajectory (20 s each at 1 kHz control and "
        "10 kHz RK4, encoder, pressure noise, one sample of delay, 100 Hz valve).",
    ]
    for stand, (rows, first, cluster_start) in results.items():
        loop = rows.get(ROWS["loop"], (float("nan"),))[0]
        best = min(row[0] for row in rows.values())
        cluster = "" if cluster_start != cluster_start else f"; LocalCluster start-up {cluster_start:.1f} s"
        lines += [
            "",
            f"**{stand.capitalize()} stand**: {STAND_TEXT[stand]}. First 4-run sweep, including compilation "
            f"or the cache load: {first:.1f} s{cluster} (not counted).",
            "",
            "| how | seconds | runs/s | vs. the Python loop | completed runs | CPU seconds (main process) | "
            "CPU per run: compiled loop + the rest [ms] |",
            "|---|---|---|---|---|---|---|",
        ]
        for name, (seconds, completed, cpu, loop_cpu) in rows.items():
            ratio = "not run" if loop != loop else f"{loop / seconds:.2f}x"  # without the loop row
            lines.append(
                f"| {name} | {seconds:.1f} | {runs / seconds:.1f} | {ratio} | "
                f"{completed}/{runs} | {cpu:.1f} | {loop_cpu / runs * 1e3:.1f} + {(cpu - loop_cpu) / runs * 1e3:.1f} |"
            )
        scaled = best * TARGET_RUNS / runs
        measured = "" if runs == TARGET_RUNS else f" (scaled from {runs} runs)"
        lines.append("")
        targets = ((TARGET_SECONDS, "issue 5"), (STAND_TARGETS.get(stand), "issue 17"))
        for target, issue in [(target, issue) for target, issue in targets if target is not None]:
            verdict = "met" if scaled <= target else "not met"
            lines.append(
                f"Target ({issue}): {TARGET_RUNS} runs in at most {target:g} s. Fastest here: {scaled:.1f} s "
                f"per {TARGET_RUNS}{measured}: **{verdict}**."
            )
    return "\n".join(lines)


if __name__ == "__main__":
    main()
