"""famsim's closed loop against a plain C reference of the same loop, in the same run.

Issue 17 asks for famsim's single runs within 1.3 times plain C (linear PAM under qSMC) and
within 1.5 times for the full PAM and the full HAM. This benchmark builds
``benchmarks/c_reference/famsim_ref.c`` with the system's C compiler (``cc -std=c99 -O2
-ffp-contract=off``; without a compiler it prints a note and stops), then for each of
``bench_core.py``'s three cases

- ``pam-linear-qsmc-ideal``: ``pam-23mm-linear`` under qSMC, 20 s square-like reference,
  1 kHz control, 10 kHz RK4, ideal sensors, 300 Hz estimator filters;
- ``pam-full-qsmc``: ``pam-23mm-full`` (Mooney-Rivlin tube with C3, friction, stretching
  braid, orifice valve), 100 Hz valve lag, 1 um encoder, one sample of delay, same law;
- ``ham-full-smc``: ``ham-a12-full`` under model-based SMC (its affine form by central
  differences at every sample), 0.25 Hz sine, 1 um encoder, 100 Hz filters;

checks that the C run and famsim's agree (the record's contraction, command and pressure:
they are bit-identical when both round alike), then times, alternating in rounds so both see
the same machine load: famsim's public ``simulate_closed_loop`` (what a user pays, Python
set-up included), famsim's compiled loop alone (``run_closed_loop`` on prepared arguments),
and the C loop (``--repeat`` runs in one process, each timed by ``clock_gettime``) in two
builds: generic (the model codes read from the case file, branches at run time, as famsim's
compiled plant has them today) and specialised (the case's model codes and law fixed at
compile time, so the compiler drops every unused model: the machine's limit for this loop,
and what issue 17 part 1 asks famsim to become). Best and median over all rounds; the
ratios famsim / C of the medians (and of the bests), the headline one against the
specialised build.

Run: ``.venv/bin/python benchmarks/bench_c_reference.py [--repeat N] [--rounds R]
[--update-readme]``. Not a test: pytest never collects it (tests/test_c_reference.py checks
the agreement on a short run).
"""

from __future__ import annotations

import argparse
import gc
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
for folder in (HERE, HERE / "c_reference"):
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))

import c_reference as reference  # noqa: E402
from bench_open_loop import load_average, machine, update_readme  # noqa: E402

BEGIN_MARK = "<!-- c reference results:begin (written by bench_c_reference.py --update-readme) -->"
END_MARK = "<!-- c reference results:end -->"
TARGETS = {"pam-linear-qsmc-ideal": 1.3, "pam-full-qsmc": 1.5, "ham-full-smc": 1.5}


def timed_runs(function, repeat: int) -> tuple[list[float], list[float]]:
    """Wall-clock and thread CPU seconds of ``repeat`` calls, the garbage collector off (as
    :mod:`timeit` does)."""
    wall, cpu = [], []
    enabled = gc.isenabled()
    gc.collect()
    gc.disable()
    try:
        for _ in range(repeat):
            start, start_cpu = time.perf_counter(), time.thread_time()
            function()
            cpu.append(time.thread_time() - start_cpu)
            wall.append(time.perf_counter() - start)
    finally:
        if enabled:
            gc.enable()
    return wall, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15, help="timed runs per side, case and round")
    parser.add_argument("--rounds", type=int, default=3, help="alternations of famsim and C")
    parser.add_argument("--case", action="append", help="only these cases (default: all three)")
    parser.add_argument("--update-readme", action="store_true")
    args = parser.parse_args()

    cc = reference.compiler()
    if cc is None:
        print(
            "bench_c_reference: no C compiler found (cc, gcc, clang or $CC): the C reference is "
            "skipped and no ratio is measured. Install one (e.g. apt-get install gcc) to measure it."
        )
        return
    all_cases = reference.cases()
    names = args.case or list(all_cases)
    with tempfile.TemporaryDirectory(prefix="famsim-c-reference-") as scratch:
        folder = Path(scratch)
        program = reference.build(folder, cc)
        prepared, agreements, case_files, specialised, lean = {}, {}, {}, {}, {}
        for name in names:
            ready = reference.prepare(all_cases[name])
            result = ready.simulate()  # compiles, or loads the cache
            if not result.ok:
                raise SystemExit(f"famsim's run of {name} failed: {result.message}")
            case_file = folder / f"{name}.case"
            reference.write_case(case_file, ready)
            c_run = reference.run(program, case_file, 1, folder / f"{name}.record")
            if c_run["status"] != 0:
                raise SystemExit(f"the C reference's run of {name} failed with status {c_run['status']}")
            specialised[name] = reference.build(folder, cc, specialised_for=ready, name=f"-{name}")
            lean[name] = reference.build(
                folder, cc, specialised_for=ready, name=f"-lean-{name}", reciprocals=True
            )
            c_special = reference.run(specialised[name], case_file, 1, folder / f"{name}.special")
            c_lean = reference.run(lean[name], case_file, 1, folder / f"{name}.lean")
            agreements[name] = {
                "identical": bool(
                    np.array_equal(result.record, c_run["record"], equal_nan=True)
                    and np.array_equal(result.record, c_special["record"], equal_nan=True)
                ),
                "generic": reference.agreement(result.record, c_run["record"]),
                "lean": reference.agreement(result.record, c_lean["record"]),
                "lean_identical": bool(np.array_equal(result.record, c_lean["record"], equal_nan=True)),
            }
            prepared[name], case_files[name] = ready, case_file
        box = machine()
        sides = ("famsim", "kernel", "c", "c_special", "c_lean")
        times = {clock: {n: {side: [] for side in sides} for n in names} for clock in ("wall", "cpu")}
        for round_index in range(args.rounds):
            for name in names:
                ready = prepared[name]
                for side, function in (("famsim", ready.simulate), ("kernel", ready.kernel)):
                    wall, cpu = timed_runs(function, args.repeat)
                    times["wall"][name][side] += wall
                    times["cpu"][name][side] += cpu
                for side, binary in (
                    ("c", program),
                    ("c_special", specialised[name]),
                    ("c_lean", lean[name]),
                ):
                    c_times = reference.run(binary, case_files[name], args.repeat)
                    times["wall"][name][side] += c_times["times_s"]
                    times["cpu"][name][side] += c_times["cpu_s"]
            print(f"round {round_index + 1} of {args.rounds} done", file=sys.stderr)
        load_end = load_average()

    described = ", ".join(f"{key} {value}" for key, value in box.items())
    lines = [
        f"Machine: {described}; load average at the end {load_end}. The machine was shared with other "
        f"agents' work while this ran (2 cores; see the load averages): the tables give each run's "
        f"thread CPU time (the time it was on a core; what a quiet machine's wall clock would show, "
        f"less the cache and core sharing) and, second, its wall-clock time. C: `{Path(cc).name} "
        f"{' '.join(reference.CFLAGS)}`. {args.rounds} alternating rounds of {args.repeat} runs per side "
        "and case; best / median over all rounds, ratios of the medians (of the bests in brackets). "
        "C lean: the specialised build multiplying by reciprocals of constant divisors (rounds "
        "differently; see the agreement table).",
        "",
    ]
    for clock, title in (("cpu", "CPU time"), ("wall", "Wall-clock time")):
        lines += [
            f"{title}:",
            "",
            "| case | famsim `simulate_closed_loop` [ms] | famsim compiled loop [ms] | C generic [ms] | "
            "C specialised [ms] | C lean [ms] | famsim / C specialised | famsim / C lean | "
            "famsim / C generic | target (against C specialised) |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for name in names:
            measured = times[clock][name]
            best = {side: min(measured[side]) * 1e3 for side in sides}
            median = {side: statistics.median(measured[side]) * 1e3 for side in sides}

            def cell(side: str) -> str:
                return f"{best[side]:.1f} / {median[side]:.1f}"  # noqa: B023 - used at once

            def ratio(side: str) -> str:
                return f"{median['famsim'] / median[side]:.2f} ({best['famsim'] / best[side]:.2f})"  # noqa: B023

            headline = median["famsim"] / median["c_special"]
            verdict = "met" if headline <= TARGETS[name] else "missed"
            lines.append(
                f"| {name} | {cell('famsim')} | {cell('kernel')} | {cell('c')} | {cell('c_special')} | "
                f"{cell('c_lean')} | **{ratio('c_special')}** | {ratio('c_lean')} | {ratio('c')} | "
                f"<= {TARGETS[name]} ({verdict}) |"
            )
        lines.append("")
    lines += [
        "Agreement with famsim's record (20,001 samples): ",
        "",
        "| case | C generic and C specialised | C lean: max abs contraction, command, pressure (largest relative) |",
        "|---|---|---|",
    ]
    for name in names:
        agree = agreements[name]
        generic = agree["generic"]
        same = (
            "bit-identical (all 15 columns)"
            if agree["identical"]
            else f"max abs {generic['contraction_m']:.2g} m, {generic['command_V']:.2g} V, "
            f"{generic['pressure_Pa']:.2g} Pa"
        )
        lean_agree = agree["lean"]
        lean_text = (
            "bit-identical"
            if agree["lean_identical"]
            else f"{lean_agree['contraction_m']:.2g} m, {lean_agree['command_V']:.2g} V, "
            f"{lean_agree['pressure_Pa']:.2g} Pa ({lean_agree['relative']:.1g})"
        )
        lines.append(f"| {name} | {same} | {lean_text} |")
    disagreeing = [
        name
        for name in names
        if max(agreements[name]["generic"]["relative"], agreements[name]["lean"]["relative"]) > 1e-9
    ]
    if disagreeing:
        lines += [
            "",
            f"**The C reference disagrees with famsim beyond 1e-9 (relative) on {', '.join(disagreeing)}**: "
            "the model and the reference have drifted apart; the ratios compare different work.",
        ]
        print(f"bench_c_reference: the C reference disagrees with famsim on {disagreeing}", file=sys.stderr)
    text = "\n".join(lines).rstrip()
    print(text)
    if args.update_readme:
        update_readme(text, BEGIN_MARK, END_MARK)
        print(f"wrote {HERE / 'README.md'}", file=sys.stderr)


if __name__ == "__main__":
    main()
