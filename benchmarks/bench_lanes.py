"""Speed of the lanes (famsim.lanes: runs in lock step, SIMD across runs) against single runs, side
by side in one run.

Issue 17 asks for 1,000 Monte Carlo runs of the PAM qSMC square-like experiment (20 s each,
1 kHz control, 10 kHz RK4) in at most 8 s on the linear stand and 15 s on the full one, on
2 cores. This benchmark draws ``--runs`` runs of each stand exactly as ``bench_sweep.py``'s
sweeps do (the same documents, seeds and drawn fields), then times, alternating the rows
round by round so that every row sees the same machine load:

- **single runs, 1 thread**: ``simulate_closed_loop`` for each run in a plain loop (the peer);
- **simulate_batch, 2 threads**: the same single runs on a thread pool (``lanes=False``: every run alone);
- **lanes, width W, T threads**: ``famsim.lanes.simulate_lanes`` with batches of ``W`` runs
  per compiled call spread over ``T`` threads.

Each row is timed in process CPU seconds (every thread of this process: the work of the
pool's threads included) and wall seconds; the CPU per run is the number that the machine's
other users (2 cores shared with other agents' work) disturb least. The projection for 1,000
runs on 2 cores is ``1000 * CPU per run / 2``: what the row would take with both cores to
itself. Before timing, every lanes result is compared with its single run, every column
of every row to the last bit.

``--jitter SECONDS`` gives every run that much controller timing jitter (the calibrated
stands' is 1e-4: each sample's update 0 or 1 integrator step late), which the lanes run
since issue 17's jitter work (before, each such run went alone).

Run: ``.venv/bin/python benchmarks/bench_lanes.py [--runs 48] [--rounds 3]
[--widths 8,16,32] [--stands linear,full] [--jitter 1e-4] [--update-readme] [--compile-only] [--c-only]
[--narrow]``; ``--narrow`` times narrow batches (widths 1,2,4,8,16 unless given) on the
experiments' stands against single runs: the numbers behind ``famsim.experiments.run.LANES_FROM``. Not a test: pytest never
collects it.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from bench_open_loop import load_average, machine, update_readme  # noqa: E402
from bench_sweep import STAND_TARGETS, document  # noqa: E402


def target_text(stand: str) -> str:
    """The stand's issue-17 target as a phrase (the HAM stands have none)."""
    target = STAND_TARGETS.get(stand)
    return (
        "no target" if target is None else f"target {target:g} s for {PROJECTED_RUNS} runs on {CORES} cores"
    )


BEGIN_MARK = "<!-- lanes results:begin (written by bench_lanes.py --update-readme) -->"
END_MARK = "<!-- lanes results:end -->"
PROJECTED_RUNS, CORES = 1000, 2


def stand_runs(stand: str, runs: int, jitter: float = 0.0) -> dict:
    """The sweep's runs of ``stand``: per-run plants, controllers, sensors and seeds, and the
    shared trajectory, step and method (as ``bench_sweep.py``'s plain loop builds them);
    ``jitter`` [s] > 0 gives every run's sensors that much timing jitter."""
    import dataclasses

    from famsim.control.controller import Controller
    from famsim.sweep.execute import expand
    from famsim.sweep.spec import apply_values, parse_sweep

    spec = parse_sweep(document(runs, stand), f"benchmark sweep ({stand} stand)")
    experiment, law = spec.experiment, spec.laws[0]
    base = experiment.plant_for(spec.trajectory)
    plants, controllers, sensors, seeds = [], [], [], []
    for case in expand(spec):
        plant, sensor, gains = apply_values(base, experiment.sensors, law.tuning_start, dict(case.values))
        plants.append(plant)
        controllers.append(
            Controller(law.law, gains, experiment.sample_period, experiment.estimator, model=law.model)
        )
        sensors.append(dataclasses.replace(sensor, timing_jitter=jitter) if jitter > 0.0 else sensor)
        seeds.append(case.noise_seed)
    return {
        "plants": plants,
        "controllers": controllers,
        "sensors": sensors,
        "seeds": seeds,
        "trajectory": spec.trajectory.trajectory,
        "dt": experiment.integrator_step,
        "method": experiment.method,
    }


def single_loop(case: dict) -> list:
    from famsim.closed_loop import simulate_closed_loop

    return [
        simulate_closed_loop(
            plant,
            controller,
            case["trajectory"],
            sensors=sensor,
            dt=case["dt"],
            seed=seed,
            method=case["method"],
        )
        for plant, controller, sensor, seed in zip(
            case["plants"], case["controllers"], case["sensors"], case["seeds"]
        )
    ]


def many(function, case: dict, **options) -> list:  # noqa: ANN001 - simulate_batch or simulate_lanes
    """``function`` (a batch runner) on the stand's runs, with ``options`` (workers, width)."""
    return function(
        case["plants"],
        case["controllers"],
        case["trajectory"],
        sensors=case["sensors"],
        dt=case["dt"],
        seeds=case["seeds"],
        method=case["method"],
        **options,
    )


def batch(case: dict, workers: int) -> list:
    from famsim.batch import simulate_batch

    return many(simulate_batch, case, workers=workers, lanes=False)


def lanes(case: dict, width: int, workers: int) -> list:
    from famsim.lanes import simulate_lanes

    return many(simulate_lanes, case, width=width, workers=workers)


def timed(run) -> tuple[float, float, list]:  # noqa: ANN001 - a callable
    """``(process CPU seconds, wall seconds, results)`` of ``run()``."""
    started_cpu, started = time.process_time(), time.perf_counter()
    results = run()
    return time.process_time() - started_cpu, time.perf_counter() - started, results


def identical(ours: list, singles: list) -> tuple[int, int]:
    """``(runs equal to the last bit in every column, status and failure, runs)``."""
    same = 0
    for mine, single in zip(ours, singles):
        same += int(
            mine.status == single.status
            and np.array_equal(mine.record, single.record, equal_nan=True)
            and np.array_equal(mine.failure_state, single.failure_state, equal_nan=True)
            and (
                mine.failure_time == single.failure_time
                or (np.isnan(mine.failure_time) and np.isnan(single.failure_time))
            )
        )
    return same, len(singles)


def bench_stand(stand: str, runs: int, rounds: int, widths: list[int], jitter: float = 0.0) -> dict:
    case = stand_runs(stand, runs, jitter)
    rows = {
        "single runs, 1 thread": lambda: single_loop(case),
        "simulate_batch, 2 threads": lambda: batch(case, 2),
    }
    for threads in (1, 2):
        for width in widths:
            rows[f"lanes, width {width}, {threads} thread{'s' if threads > 1 else ''}"] = (
                lambda width=width, threads=threads: lanes(case, width, threads)
            )
    # compile or load the cache, and the evidence: every lanes width against the single runs
    singles = single_loop(case)
    evidence = {width: identical(lanes(case, width, 2), singles) for width in widths}
    completed = sum(result.ok for result in singles)
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in rows}
    for _ in range(rounds):
        for name, run in rows.items():
            cpu, wall, _ = timed(run)
            times[name].append((cpu, wall))
    return {"case": case, "times": times, "evidence": evidence, "completed": completed}


def report(info: dict, runs: int, rounds: int, results: dict, load_end: str) -> str:
    lines = [
        f"Machine: {', '.join(f'{k} {v}' for k, v in info.items())}; load average at the end {load_end} "
        "(2 cores shared with other agents' work: CPU seconds are the figures to read).",
        "",
        f"{runs} runs per stand (bench_sweep.py's draws), {rounds} rounds, rows alternating within each "
        "round. CPU per run: process CPU (all threads) over the runs, best round / median round; "
        f"projection: {PROJECTED_RUNS} x best CPU per run / {CORES} cores.",
    ]
    for stand, result in results.items():
        times = result["times"]
        single_best = min(cpu for cpu, _ in times["single runs, 1 thread"]) / runs
        lines += [
            "",
            f"**{stand} stand** ({target_text(stand)}; "
            f"{result['completed']}/{runs} runs completed). Bit-identical to the single runs (every column, "
            "status, failure time and state): "
            + ", ".join(f"width {w}: {same}/{total}" for w, (same, total) in result["evidence"].items())
            + ".",
            "",
            "| how | CPU per run [ms]: best / median | vs. single runs | wall per run [ms]: best | "
            f"projected {PROJECTED_RUNS} runs on {CORES} cores [s] |",
            "|---|---:|---:|---:|---:|",
        ]
        for name, samples in times.items():
            cpus = [cpu / runs for cpu, _ in samples]
            walls = [wall / runs for _, wall in samples]
            best = min(cpus)
            lines.append(
                f"| {name} | {best * 1e3:.1f} / {statistics.median(cpus) * 1e3:.1f} | {single_best / best:.2f}x | "
                f"{min(walls) * 1e3:.1f} | {PROJECTED_RUNS * best / CORES:.1f} |"
            )
    return "\n".join(lines)


def compile_child(json_path: str) -> None:
    """In a fresh process on an empty cache: record numba's compilations while a 2-lane batch
    of the linear stand compiles (0.1 s of trajectory), and write them to ``json_path``."""
    from bench_compile import install_recorder

    records = install_recorder()
    from famsim.config import load_plant
    from famsim.control import Controller, Gains
    from famsim.lanes import run_lanes, simulate_lanes
    from famsim.signal import EstimatorSettings, SensorSettings
    from famsim.trajectory import transition

    controller = Controller("qsmc", Gains(lam=40.0, eta=20.0, phi=0.05, kp=0.002), 1e-3, EstimatorSettings())
    plant = load_plant("pam-23mm-linear")
    from famsim.closed_loop import simulate_closed_loop

    move = transition(8e-3, 9e-3, 0.1)
    # the single loop first (its peer), so that what both use is compiled before the lanes
    simulate_closed_loop(plant, controller, move, sensors=SensorSettings(), dt=1e-4, seed=1)
    started, started_cpu = time.perf_counter(), time.thread_time()
    simulate_lanes([plant, plant], controller, move, sensors=SensorSettings(), dt=1e-4, seeds=[1, 2])
    result = {
        "wall_s": time.perf_counter() - started,
        "records": records,
        "signatures": len(run_lanes.signatures),
        "main_thread_cpu_s": time.thread_time() - started_cpu,
    }
    Path(json_path).write_text(json.dumps(result))


def compile_cost() -> dict:
    """The lanes' compilation on an empty cache: its own thread CPU and wall seconds
    (the functions it compiles apart excluded), and all of the first call's compiling."""
    with tempfile.TemporaryDirectory() as cache:
        json_path = os.path.join(cache, "compile.json")
        env = dict(os.environ, FAMSIM_CACHE_DIR=os.path.join(cache, "numba"))
        command = [sys.executable, __file__, "--compile-child", json_path]
        subprocess.run(command, env=env, check=True, cwd=HERE.parent)
        result = json.loads(Path(json_path).read_text())
    kernel = [r for r in result["records"] if ".lanes." in r["name"] or r["name"].startswith("famsim.lanes")]
    single = [r for r in result["records"] if r["name"].endswith("closed_loop.run_closed_loop")]
    return {
        "own_cpu_s": sum(r["own_cpu"] for r in kernel),
        "own_wall_s": sum(r["own_wall"] for r in kernel),
        "single_own_cpu_s": sum(r["own_cpu"] for r in single),
        "single_own_wall_s": sum(r["own_wall"] for r in single),
        "total_cpu_s": sum(r["cpu"] for r in result["records"] if r["depth"] == 0),
        "signatures": result["signatures"],
        "first_call_s": result["wall_s"],
    }


def map_list(function, items: list) -> list:  # noqa: ANN001 - a callable
    """``[function(item) for item in items]``."""
    return [function(item) for item in items]


EXPERIMENT_CASES = (("ham-position", "smc", "sine-0.25"), ("pam-case-study-1", "smc", "square"))
"""The experiments' stands on which ``famsim.experiments.run.LANES_FROM`` is measured."""


def narrow_batches(widths: list[int], rounds: int = 3) -> str:
    """CPU per run of one batch of ``W`` lanes on one thread (``simulate_lanes``) against the
    same runs made singly (``famsim.experiments.run.simulate``), on :data:`EXPERIMENT_CASES`'
    stands with ``W`` gain sets (the tuning start's first gain stepped by 1 % a set): the
    numbers behind ``LANES_FROM``. Best of ``rounds``; every lanes result is first checked
    against its single run, to the last bit."""
    import dataclasses
    import functools

    from famsim.experiments.run import controller_for, simulate
    from famsim.experiments.spec import load_experiment
    from famsim.lanes import simulate_lanes

    lines = [
        "| experiment, law, trajectory | single run: CPU [ms] | "
        + " | ".join(f"{w} lanes" for w in widths)
        + " |"
    ]
    lines.append("|---|---:|" + "---:|" * len(widths))
    for name, law_name, trajectory_name in EXPERIMENT_CASES:
        spec = load_experiment(name)
        law = next(law for law in spec.laws if law.name == law_name)
        trajectory = next(t for t in spec.trajectories if t.name == trajectory_name)
        start = law.tuning_start
        first = next(iter(start.to_dict()))
        gains = [
            dataclasses.replace(start, **{first: getattr(start, first) * (1.0 + 0.01 * i)})
            for i in range(max(widths))
        ]

        def batch(sets: list, spec=spec, law=law, trajectory=trajectory) -> list:  # noqa: ANN001
            return simulate_lanes(
                [spec.plant_for(trajectory)] * len(sets),
                [controller_for(spec, law, g) for g in sets],
                trajectory.trajectory,
                sensors=spec.sensors,
                dt=spec.integrator_step,
                seeds=[spec.noise_seed] * len(sets),
                method=spec.method,
                workers=1,
            )

        singles = [simulate(spec, law, trajectory, g) for g in gains]
        for width in widths:
            same, total = identical(batch(gains[:width]), singles[:width])
            if same != total:
                raise SystemExit(f"{name}: {total - same} of {width} lanes differ from their single runs")
        single_cpu, lanes_cpu = [], {w: [] for w in widths}
        for _ in range(rounds):
            cpu, _, _ = timed(
                functools.partial(map_list, functools.partial(simulate, spec, law, trajectory), gains[:4])
            )
            single_cpu.append(cpu / 4)
            for width in widths:
                runs = width * max(1, -(-8 // width))  # at least 8 runs, in full batches
                cpu, _, _ = timed(functools.partial(map_list, batch, [gains[:width]] * (runs // width)))
                lanes_cpu[width].append(cpu / runs)
        best = min(single_cpu)
        lines.append(
            f"| {name}, {law_name}, {trajectory_name} | {best * 1e3:.1f} | "
            + " | ".join(f"{min(lanes_cpu[w]) / best:.2f}x" for w in widths)
            + " |"
        )
    return "\n".join(lines)


C_CASES = ("pam-linear-qsmc-ideal", "pam-full-qsmc")


def c_lanes(widths: list[int], repeat: int = 5) -> str:
    """The lanes build of the C reference (``c_reference/famsim_lanes.c``), the machine's floor
    for runs in lock step: for each of bench_c_reference.py's two PAM qSMC cases and each lane
    count, the CPU per run of ``LANES`` runs in lock step (best of ``repeat``) beside the
    scalar specialised loop's in the same process, built with gcc -O3 -march=native
    -ffp-contract=off -fno-math-errno, 256- and 512-bit vectors, and with libmvec's vector
    log/exp (``-DVECTOR_MATH``); whether each lane's record is the scalar loop's, bit for bit."""
    import subprocess
    import tempfile

    sys.path.insert(0, str(HERE / "c_reference"))
    import c_reference as reference

    cc = reference.compiler()
    if cc is None:
        return "C lanes: no C compiler found; nothing measured."
    lines = [
        "| case | lanes | vector width | C lanes: CPU per run [ms] | C scalar specialised [ms] | speed-up | "
        "lanes bit-identical to the scalar loop | largest difference (x [m], xd [m/s], P [Pa], u [V]) |",
        "|---|---:|---|---:|---:|---:|---|---|",
    ]
    with tempfile.TemporaryDirectory() as folder:
        for name in C_CASES:
            prepared = reference.prepare(reference.cases()[name])
            case_file = Path(folder) / f"{name}.case"
            reference.write_case(case_file, prepared)
            flags = reference.specialisation(prepared)
            builds = [(w, v, False) for w in widths for v in (256, 512)]
            if "-DSPEC_VALVE=1" in flags:
                builds.append((16, 512, True))
            for width, vector, vector_math in builds:
                program = Path(folder) / f"lanes-{name}-{width}-{vector}-{int(vector_math)}"
                command = [
                    cc,
                    "-std=c99",
                    "-O3",
                    "-march=native",
                    "-ffp-contract=off",
                    "-fno-math-errno",
                    f"-mprefer-vector-width={vector}",
                    f"-DLANES={width}",
                    *flags,
                ]
                if vector_math:
                    command.append("-DVECTOR_MATH")
                command += ["-o", str(program), str(HERE / "c_reference" / "famsim_lanes.c")]
                command += ["-lmvec", "-lm"] if vector_math else ["-lm"]
                subprocess.run(command, check=True, capture_output=True, text=True)
                done = subprocess.run(
                    [str(program), str(case_file), str(repeat), "check"],
                    capture_output=True,
                    text=True,
                    check=True,
                )
                result = json.loads(done.stdout)
                lanes_ms = min(result["cpu_s"]) / result["lanes"] * 1e3
                scalar_ms = min(result["scalar_cpu_s"]) * 1e3
                same = f"{result['identical']}/{result['lanes']}"
                lines.append(
                    f"| {name} | {width} | {vector} bit{' + libmvec log/exp' if vector_math else ''} | "
                    f"{lanes_ms:.2f} | {scalar_ms:.1f} | {scalar_ms / lanes_ms:.1f}x | {same} | "
                    + ", ".join(f"{value:.2g}" for value in result["max_abs"])
                    + " |"
                )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=48, help="runs per stand (default 48)")
    parser.add_argument("--rounds", type=int, default=3, help="timed rounds of every row (default 3)")
    parser.add_argument("--widths", default="8,16,32", help="lanes widths (default 8,16,32)")
    parser.add_argument("--stands", default="linear,full", help="stands: linear, full (default both)")
    parser.add_argument(
        "--jitter", type=float, default=0.0, help="every run's controller timing jitter [s] (default 0)"
    )
    parser.add_argument(
        "--update-readme", action="store_true", help="rewrite the results in benchmarks/README.md"
    )
    parser.add_argument(
        "--no-compile", action="store_true", help="skip the cold-cache compilation (about a minute)"
    )
    parser.add_argument("--compile-only", action="store_true", help="only the cold-cache compilation")
    parser.add_argument("--compile-child", help=argparse.SUPPRESS)
    parser.add_argument(
        "--c-only", action="store_true", help="only the C lanes reference (c_reference/famsim_lanes.c)"
    )
    parser.add_argument(
        "--narrow",
        action="store_true",
        help="only narrow batches on the experiments' stands against single runs (LANES_FROM's numbers)",
    )
    args = parser.parse_args(argv)
    if args.compile_child:
        compile_child(args.compile_child)
        return
    if args.c_only:
        print(c_lanes([8, 16, 32]))
        return
    if args.narrow:
        print(
            narrow_batches(
                [int(w) for w in (args.widths if args.widths != "8,16,32" else "1,2,4,8,16").split(",")],
                args.rounds,
            )
        )
        return
    compiled = None if args.no_compile else compile_cost()
    if args.compile_only:
        print(json.dumps(compiled))
        return
    info = machine()
    info["cpu_count"] = os.cpu_count()
    widths = [int(w) for w in args.widths.split(",")]
    results = {
        stand: bench_stand(stand, args.runs, args.rounds, widths, args.jitter)
        for stand in args.stands.split(",")
    }
    text = report(info, args.runs, args.rounds, results, load_average())
    if args.jitter > 0.0:
        text = f"Every run with {args.jitter:g} s of controller timing jitter.\n\n" + text
    if compiled is not None:
        text += (
            f"\n\nCompilation on an empty cache (a fresh process): the lanes (`run_lanes` and its passes) {compiled['own_cpu_s']:.1f} s of "
            f"thread CPU ({compiled['own_wall_s']:.1f} s wall), {compiled['signatures']} signature, against "
            f"`run_closed_loop`'s {compiled['single_own_cpu_s']:.1f} s ({compiled['single_own_wall_s']:.1f} s wall) "
            "in the same process (each its own work, the functions compiled apart excluded; the single loop ran "
            f"first). The first lanes call took {compiled['first_call_s']:.1f} s."
        )
    print(text)
    if args.update_readme:
        update_readme(text, BEGIN_MARK, END_MARK)


if __name__ == "__main__":
    main()
