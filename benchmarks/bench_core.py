"""Speed of the redesigned core against the commit before it, side by side in one run.

The core redesign (issue 10: typed parameter trees read by name, the slider rig with its valve
state, the Stand) must leave the slider's closed loop no slower. This benchmark times the same
closed loops in two famsim source trees, the working tree and a git revision (default
``7cd4426``, the last commit before the redesign, checked out into a temporary worktree), each
in its own fresh process with its own compile cache, alternating the two so that both see the
same machine load:

- ``pam-linear-qsmc-ideal``: ``pam-23mm-linear`` under qSMC on the square-like trajectory of
  seed table 7.1 (20 s), 1 kHz control, 10 kHz RK4, ideal sensors, no valve lag (the issue's
  23.6 ms case);
- ``pam-full-qsmc``: the experiment's full PAM stand (``pam-23mm-full``, 100 Hz valve, 1 um
  encoder, one sample of delay, 300 Hz filters), same law and trajectory;
- ``ham-full-smc``: ``ham-a12-full`` under SMC with its own model on the 0.25 Hz sine (20 s).

Each process compiles (or loads its cache) first, then runs ``--repeat`` times; best and
median are reported, with the ratio new/old. Run:
``.venv/bin/python benchmarks/bench_core.py [--revision REV] [--repeat N] [--update-readme]``.
Not a test: pytest never collects it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from bench_open_loop import machine, update_readme  # noqa: E402

README = HERE / "README.md"
BEGIN_MARK = "<!-- core results:begin (written by bench_core.py --update-readme) -->"
END_MARK = "<!-- core results:end -->"

# The timing script each process runs; it uses only the API both trees share.
TIMER = r"""
import json, statistics, sys, time
from famsim.closed_loop import simulate_closed_loop
from famsim.config import load_plant
from famsim.control import Controller, Gains
from famsim.signal import EstimatorSettings, SensorSettings
from famsim.trajectory import sine, square_like

repeat = int(sys.argv[1])
square = square_like(11.8e-3, 5.4e-3, 5.0, cycles=2)
cases = {
    "pam-linear-qsmc-ideal": dict(plant="pam-23mm-linear", law="qsmc", model=None, trajectory=square,
        gains=dict(lam=40.0, q=1.0, eta=50.0, phi=0.05, kp=0.001), sensors=SensorSettings(), bandwidth=0.0,
        estimator=EstimatorSettings(position_cutoff=300.0, derivative_cutoff=300.0)),
    "pam-full-qsmc": dict(plant="pam-23mm-full", law="qsmc", model=None, trajectory=square,
        gains=dict(lam=40.0, q=1.0, eta=50.0, phi=0.05, kp=0.001),
        sensors=SensorSettings(position_resolution=1e-6, delay_samples=1), bandwidth=100.0,
        estimator=EstimatorSettings(position_cutoff=300.0, derivative_cutoff=300.0)),
    "ham-full-smc": dict(plant="ham-a12-full", law="smc", model="ham-a12-full",
        trajectory=sine(16e-3, 5e-3, 0.25, 20.0),
        gains=dict(lam=60.0, eta=50.0, phi=0.1, kp=0.5), sensors=SensorSettings(position_resolution=1e-6),
        bandwidth=0.0, estimator=EstimatorSettings(position_cutoff=100.0, derivative_cutoff=100.0)),
}
out = {}
for name, case in cases.items():
    plant = load_plant(case["plant"])
    controller = Controller(case["law"], Gains(**case["gains"]), 1e-3, case["estimator"],
                            model=load_plant(case["model"]) if case["model"] else None)
    def run():
        return simulate_closed_loop(plant, controller, case["trajectory"], sensors=case["sensors"], dt=1e-4,
                                    seed=1, valve_bandwidth=case["bandwidth"])
    first = run()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        result = run()
        times.append(time.perf_counter() - start)
    out[name] = {"best_s": min(times), "median_s": statistics.median(times), "ok": bool(result.ok),
                 "final_contraction_m": float(result.contraction[-1])}
print(json.dumps(out))
"""


def time_tree(source: Path, repeat: int, cache: Path) -> dict:
    """Run the timer in a fresh process importing famsim from ``source`` (its ``src``)."""
    environment = dict(os.environ, PYTHONPATH=str(source / "src"), FAMSIM_CACHE_DIR=str(cache))
    done = subprocess.run(
        [sys.executable, "-c", TIMER, str(repeat)],
        env=environment,
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--revision", default="7cd4426", help="the commit to compare with (default: before issue 10)"
    )
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--rounds", type=int, default=2, help="alternations of the two trees")
    parser.add_argument("--update-readme", action="store_true")
    parser.add_argument(
        "--cache-old", help="the revision's compile cache folder (default: a new, temporary one)"
    )
    parser.add_argument(
        "--cache-new", help="the working tree's compile cache folder (default: a new, temporary one)"
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="famsim-bench-core-") as folder:
        old = Path(folder) / "old"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), args.revision],
            check=True,
            capture_output=True,
        )
        try:
            results: dict[str, list[dict]] = {"new": [], "old": []}
            for round_index in range(args.rounds):
                for label, tree in (("old", old), ("new", ROOT)):
                    cache = {"old": args.cache_old, "new": args.cache_new}[label] or Path(
                        folder
                    ) / f"cache-{label}"
                    results[label].append(time_tree(tree, args.repeat, Path(cache)))
                    print(f"round {round_index + 1}: {label} done", file=sys.stderr)
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], capture_output=True
            )
    box = machine()
    described = (
        ", ".join(f"{key} {value}" for key, value in box.items()) if isinstance(box, dict) else str(box)
    )
    lines = [
        f"Machine: {described}. Revision compared: `{args.revision}`"
        f"{' (before the redesign)' if args.revision == '7cd4426' else ''} against the "
        f"working tree; {args.rounds} alternating rounds of {args.repeat} runs each, fresh processes, "
        "best and median over all rounds.",
        "",
        "| case | before: best / median [ms] | after: best / median [ms] | after / before (median) | "
        "same final contraction |",
        "|---|---|---|---|---|",
    ]
    for case in results["new"][0]:

        def stats(label: str, case: str = case) -> tuple[float, float]:
            runs = [r[case] for r in results[label]]
            return min(r["best_s"] for r in runs) * 1e3, sorted(r["median_s"] for r in runs)[
                len(runs) // 2
            ] * 1e3

        old_best, old_median = stats("old")
        new_best, new_median = stats("new")
        same = (
            results["new"][0][case]["final_contraction_m"] == results["old"][0][case]["final_contraction_m"]
        )
        lines.append(
            f"| {case} | {old_best:.1f} / {old_median:.1f} | {new_best:.1f} / {new_median:.1f} | "
            f"{new_median / old_median:.2f} | {'yes' if same else 'no'} |"
        )
    text = "\n".join(lines)
    print(text)
    if args.update_readme:
        update_readme(text, BEGIN_MARK, END_MARK)


if __name__ == "__main__":
    main()
