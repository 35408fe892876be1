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
import os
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


def timed_runs(function, repeat: int) -> list[float]:
    """Seconds of ``repeat`` calls, the garbage collector off (as :mod:`timeit` does)."""
    times = []
    enabled = gc.isenabled()
    gc.collect()
    gc.disable()
    try:
        for _ in range(repeat):
            start = time.perf_counter()
            function()
            times.append(time.perf_counter() - start)
    finally:
        if enabled:
            gc.enable()
    return times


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
        prepared, agreements, case_files, specialised = {}, {}, {}, {}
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
            c_special = reference.run(specialised[name], case_file, 1, folder / f"{name}.special")
            agreements[name] = reference.agreement(result.record, c_run["record"])
            agreements[name]["identical"] = bool(
                np.array_equal(result.record, c_run["record"], equal_nan=True)
                and np.array_equal(result.record, c_special["record"], equal_nan=True)
            )
            prepared[name], case_files[name] = ready, case_file
        box = machine()
        times: dict[str, dict[str, list[float]]] = {
            n: {"famsim": [], "kernel": [], "c": [], "c_special": []} for n in names
        }
        for round_index in range(args.rounds):
            for name in names:
                ready = prepared[name]
                times[name]["famsim"] += timed_runs(ready.simulate, args.repeat)
                times[name]["kernel"] += timed_runs(ready.kernel, args.repeat)
                times[name]["c"] += reference.run(program, case_files[name], args.repeat)["times_s"]
                times[name]["c_special"] += reference.run(specialised[name], case_files[name], args.repeat)[
                    "times_s"
                ]
            print(f"round {round_index + 1} of {args.rounds} done", file=sys.stderr)
        load_end = load_average()

    def stats(values: list[float]) -> tuple[float, float]:
        return min(values) * 1e3, statistics.median(values) * 1e3

    described = ", ".join(f"{key} {value}" for key, value in box.items())
    lines = [
        f"Machine: {described}; load average at the end {load_end}. The machine was shared with other "
        f"agents' work while this ran (2 cores; see the load averages), so absolute times are "
        f"noisy; the ratios compare runs taken alternately under the same load. C: `{Path(cc).name} "
        f"{' '.join(reference.CFLAGS)}`. {args.rounds} alternating rounds of {args.repeat} runs per side "
        "and case; best and median over all rounds.",
        "",
        "| case | famsim `simulate_closed_loop` [ms] | famsim compiled loop [ms] | C generic [ms] | "
        "C specialised [ms] | famsim / C specialised | famsim / C generic | compiled loop / C specialised | "
        "target | agreement |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in names:
        famsim_best, famsim_median = stats(times[name]["famsim"])
        kernel_best, kernel_median = stats(times[name]["kernel"])
        c_best, c_median = stats(times[name]["c"])
        special_best, special_median = stats(times[name]["c_special"])
        agree = agreements[name]
        agreed = (
            "bit-identical (all 15 columns)"
            if agree["identical"]
            else f"max abs {agree['contraction_m']:.2g} m, {agree['command_V']:.2g} V, "
            f"{agree['pressure_Pa']:.2g} Pa"
        )
        ratio = famsim_median / special_median
        verdict = "met" if ratio <= TARGETS[name] else "missed"
        lines.append(
            f"| {name} | {famsim_best:.1f} / {famsim_median:.1f} | {kernel_best:.1f} / {kernel_median:.1f} | "
            f"{c_best:.1f} / {c_median:.1f} | {special_best:.1f} / {special_median:.1f} | "
            f"**{ratio:.2f}** ({famsim_best / special_best:.2f}) | {famsim_median / c_median:.2f} "
            f"({famsim_best / c_best:.2f}) | {kernel_median / special_median:.2f} | <= {TARGETS[name]} ({verdict}) "
            f"| {agreed} |"
        )
    lines += [
        "",
        "Times are best / median; ratios of the medians (of the bests in brackets).",
    ]
    text = "\n".join(lines)
    print(text)
    if args.update_readme:
        update_readme(text, BEGIN_MARK, END_MARK)
        print(f"wrote {HERE / 'README.md'}", file=sys.stderr)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    main()
