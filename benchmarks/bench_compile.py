"""How long a new machine's first run spends compiling, and on which compiled functions.

Runs a workload (default: ``famsim reproduce`` into a temporary folder) in a fresh process
whose numba cache is an empty temporary folder (``FAMSIM_CACHE_DIR``), so that every compiled
function is compiled, as on a machine that has never run famsim. numba announces every
compilation (the ``numba:compile`` event, nested when a function's compilation compiles a
function it calls); the script records each one's wall-clock and thread CPU time, inclusive
and exclusive of the compilations nested in it, and reports

- the whole workload's wall time and the time spent compiling (the outermost compilations'
  sum: what the user waits for);
- per compiled function: its signatures (``dispatcher.signatures``), how many compilations,
  and their exclusive time, the costliest first.

Then (``--warm``, default on) it runs the same workload again in a new process on the cache
the first one wrote: the difference is what compilation cost, the cache load included.

With ``--warmup`` it first runs ``famsim warmup`` (:mod:`famsim.warmup`, what ``make
reproduce`` runs after the install) in the empty cache, and reports its wall and CPU time
(its worker processes included) before the workload: the workload's compilation is then what
the warm-up left for the first run. ``famsim reproduce``'s side process (the validation, the
Festo study, the joint experiments and the figures: :mod:`famsim.reproduce`) compiles in a
process of its own, whose compilations the recorder does not see: its CPU time is in the
children's CPU, cold against warm.

Workloads: ``reproduce`` (the whole ``famsim reproduce``), ``reproduce-short`` (``famsim
reproduce --experiments pam-case-study-1``), or ``pytest:ARGS`` (a pytest run, e.g.
``pytest:tests/test_closed_loop.py``).

Run: ``.venv/bin/python benchmarks/bench_compile.py [--workload reproduce] [--json PATH]``.
Not a test: pytest never collects it.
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


def install_recorder() -> list[dict]:
    """Record every numba compilation: name, signature, wall and thread CPU seconds, the
    inclusive and the exclusive (own) share, nesting depth."""
    from numba.core import event

    records: list[dict] = []
    local = threading.local()

    class Recorder(event.Listener):
        def on_start(self, ev: event.Event) -> None:
            stack = getattr(local, "stack", None)
            if stack is None:
                stack = local.stack = []
            stack.append([time.perf_counter(), time.thread_time(), 0.0, 0.0])

        def on_end(self, ev: event.Event) -> None:
            stack = local.stack
            start, start_cpu, child_wall, child_cpu = stack.pop()
            wall = time.perf_counter() - start
            cpu = time.thread_time() - start_cpu
            if stack:
                stack[-1][2] += wall
                stack[-1][3] += cpu
            dispatcher = ev.data["dispatcher"]
            function = dispatcher.py_func
            records.append(
                {
                    "name": f"{function.__module__}.{function.__qualname__}",
                    "signature": str(tuple(ev.data["args"])),
                    "wall": wall,
                    "cpu": cpu,
                    "own_wall": wall - child_wall,
                    "own_cpu": cpu - child_cpu,
                    "depth": len(stack),
                }
            )

    event.register("numba:compile", Recorder())
    return records


def run_workload(workload: str) -> None:
    if workload.startswith("pytest:"):
        import pytest

        code = pytest.main(["-q", "-p", "no:cacheprovider", *workload[len("pytest:") :].split()])
        if code not in (0, 5):
            print(f"pytest exited with {code}", file=sys.stderr)
        return
    from famsim.reproduce import reproduce

    experiments = ["pam-case-study-1"] if workload == "reproduce-short" else None
    with tempfile.TemporaryDirectory() as out:
        reproduce(Path(out), experiments)


def child_main(args: argparse.Namespace) -> None:
    """In the measured process: record, run, write the JSON."""
    records = install_recorder()
    started = time.perf_counter()
    started_cpu = time.process_time()
    run_workload(args.workload)
    elapsed = time.perf_counter() - started
    import resource

    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    result = {
        "elapsed_s": elapsed,
        "cpu_s": time.process_time() - started_cpu,
        # processes the workload started and waited for (reproduce's side processes)
        "children_cpu_s": children.ru_utime + children.ru_stime,
        "compile_wall_s": sum(r["wall"] for r in records if r["depth"] == 0),
        "compile_cpu_s": sum(r["cpu"] for r in records if r["depth"] == 0),
        "records": records,
    }
    Path(args.child_json).write_text(json.dumps(result))


def run_warmup(cache: str) -> dict:
    """``famsim warmup`` into ``cache``: wall, and CPU of it and its worker processes [s]."""
    import resource

    env = dict(os.environ, FAMSIM_CACHE_DIR=cache, MPLBACKEND="Agg")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    subprocess.run([sys.executable, "-m", "famsim.cli", "warmup"], env=env, check=True, cwd=ROOT)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return {"elapsed_s": time.perf_counter() - started, "cpu_s": cpu}


def run_child(workload: str, cache: str, json_path: str) -> dict:
    env = dict(os.environ, FAMSIM_CACHE_DIR=cache, MPLBACKEND="Agg")
    command = [sys.executable, __file__, "--child-json", json_path, "--workload", workload]
    subprocess.run(command, env=env, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    return json.loads(Path(json_path).read_text())


def load_average() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def summarise(result: dict, top: int) -> list[str]:
    by_name: dict[str, dict] = {}
    for r in result["records"]:
        entry = by_name.setdefault(
            r["name"], {"signatures": set(), "count": 0, "own_wall": 0.0, "own_cpu": 0.0}
        )
        entry["signatures"].add(r["signature"])
        entry["count"] += 1
        entry["own_wall"] += r["own_wall"]
        entry["own_cpu"] += r["own_cpu"]
    lines = [
        f"workload wall {result['elapsed_s']:.1f} s (process CPU {result['cpu_s']:.1f} s, its child "
        f"processes' {result.get('children_cpu_s', 0.0):.1f} s); compiling in this process "
        f"{result['compile_wall_s']:.1f} s wall, {result['compile_cpu_s']:.1f} s thread CPU, "
        f"{len(result['records'])} compilations of {len(by_name)} functions",
        "",
        "| function | signatures | compilations | own CPU [s] | own wall [s] |",
        "|---|---:|---:|---:|---:|",
    ]
    ranked = sorted(by_name.items(), key=lambda kv: -kv[1]["own_cpu"])
    for name, entry in ranked[:top]:
        lines.append(
            f"| `{name}` | {len(entry['signatures'])} | {entry['count']} | {entry['own_cpu']:.2f} | "
            f"{entry['own_wall']:.2f} |"
        )
    rest = ranked[top:]
    if rest:
        lines.append(
            f"| {len(rest)} others | | {sum(e['count'] for _, e in rest)} | "
            f"{sum(e['own_cpu'] for _, e in rest):.2f} | {sum(e['own_wall'] for _, e in rest):.2f} |"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workload", default="reproduce", help="reproduce, reproduce-short or pytest:ARGS")
    parser.add_argument("--no-warm", action="store_true", help="skip the second run on the warm cache")
    parser.add_argument(
        "--warmup", action="store_true", help="run `famsim warmup` in the empty cache before the cold run"
    )
    parser.add_argument("--top", type=int, default=25, help="rows of the per-function table")
    parser.add_argument("--json", help="write every record here")
    parser.add_argument("--signatures", action="store_true", help="list each function's signatures")
    parser.add_argument(
        "--cache", help="compile into this (new, empty) folder and keep it, instead of a temporary one"
    )
    parser.add_argument("--child-json", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child_json:
        child_main(args)
        return
    print(f"load average at the start {load_average()}")
    with tempfile.TemporaryDirectory() as folder:
        cache = args.cache or str(Path(folder) / "cache")
        if Path(cache).exists() and any(Path(cache).iterdir()):
            parser.error(f"--cache {cache} is not empty: the first run must compile everything")
        warmup = None
        if args.warmup:
            warmup = run_warmup(cache)
            print(
                f"famsim warmup: {warmup['elapsed_s']:.1f} s wall, {warmup['cpu_s']:.1f} s CPU (its processes), "
                f"load average now {load_average()}"
            )
        cold = run_child(args.workload, cache, str(Path(folder) / "cold.json"))
        print(f"cold cache ({args.workload}), load average now {load_average()}:")
        print("\n".join(summarise(cold, args.top)))
        if args.signatures:
            seen: dict[str, list[str]] = {}
            for r in cold["records"]:
                seen.setdefault(r["name"], []).append(r["signature"])
            for name, signatures in sorted(seen.items(), key=lambda kv: -len(kv[1])):
                print(f"{name}: {len(signatures)}")
                for s in signatures:
                    print(f"    {s}")
        warm = None
        if not args.no_warm:
            warm = run_child(args.workload, cache, str(Path(folder) / "warm.json"))
            print(
                f"\nwarm cache: workload wall {warm['elapsed_s']:.1f} s (process CPU {warm['cpu_s']:.1f} s), "
                f"{len(warm['records'])} compilations; cold - warm: {cold['elapsed_s'] - warm['elapsed_s']:.1f} s "
                f"wall, {cold['cpu_s'] - warm['cpu_s']:.1f} s CPU in the process, "
                f"{cold.get('children_cpu_s', 0.0) - warm.get('children_cpu_s', 0.0):.1f} s in its children"
            )
        print(f"load average at the end {load_average()}")
        if args.json:
            Path(args.json).write_text(json.dumps({"warmup": warmup, "cold": cold, "warm": warm}))


if __name__ == "__main__":
    main()
