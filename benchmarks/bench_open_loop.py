"""Speed benchmark: famsim's compiled RK4 open-loop run against scipy's solve_ivp.

The target (from the project's issue): the full-model HAM's (``ham-a12-full``) open-loop
2 Hz square-wave response, 10 s at 10 kHz RK4 steps, in at most 50 ms after compilation on
this machine, reported beside scipy's ``solve_ivp`` (RK45, rtol 1e-8) with a plain-Python
right-hand side on the same model, in the same run.

What one run does, for each preset (``ham-a12-full`` first, then the extra rows):

1. famsim: ``simulate_open_loop(p, 0, square_wave(2 Hz, 10 V, 10 s, 1 ms), 1e-3, 1e-4,
   record_period=1e-3)``, RK4. The first call (compilation, or loading the on-disk cache)
   is timed on its own; then ``--repeat`` calls, best and median.
2. peer "scipy, plain-Python rhs": the same call with ``method="RK45", rtol=1e-8`` in a
   subprocess started with ``FAMSIM_NOJIT=1``, where famsim's model is plain Python.
3. peer "scipy, compiled rhs": the same RK45 call in this process, where ``solve_ivp``
   calls famsim's compiled ``famsim.rigs.slider.rhs`` from Python (solver overhead vs rhs).
4. accuracy: max |contraction difference| between the RK4 run and the plain-Python scipy
   reference at the common 1 ms sample times; and of both from an untimed, much tighter
   reference (DOP853, rtol 1e-12; ``--no-tight`` skips it).

By default this process compiles into a fresh, temporary numba cache folder
(``FAMSIM_CACHE_DIR``), so the "first call" is a real compilation; a subprocess then
measures a first call that loads that cache from disk. ``--use-cache`` keeps famsim's
ordinary cache instead.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_open_loop.py``;
``--update-readme`` rewrites the results section of ``benchmarks/README.md`` with this
run's numbers. Not a test: pytest never collects it.
"""

from __future__ import annotations

import argparse
import datetime
import gc
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
README = HERE / "README.md"
BEGIN_MARK = "<!-- results:begin (written by bench_open_loop.py --update-readme) -->"
END_MARK = "<!-- results:end -->"

TARGET_PRESET = "ham-a12-full"
PRESETS = (TARGET_PRESET, "ham-a15-full", "pam-23mm-full", "pam-23mm-linear")
TARGET_SECONDS = 0.050

FREQUENCY = 2.0  # Hz
AMPLITUDE = 10.0  # V
DURATION = 10.0  # s
COMMAND_PERIOD = 1e-3  # s
STEP = 1e-4  # s, RK4
RECORD_PERIOD = 1e-3  # s
RTOL = 1e-8


# --------------------------------------------------------------------------- helpers


def timed(function):
    """``(seconds, result)`` of one call, garbage collector off (as :mod:`timeit` does)."""
    gc.collect()
    enabled = gc.isenabled()
    gc.disable()
    try:
        start = time.perf_counter()
        result = function()
        elapsed = time.perf_counter() - start
    finally:
        if enabled:
            gc.enable()
    return elapsed, result


def commands(duration: float = DURATION) -> np.ndarray:
    from famsim.validation import square_wave

    return square_wave(FREQUENCY, AMPLITUDE, duration, COMMAND_PERIOD)


def run(p, u: np.ndarray, method: str = "rk4", rtol: float = RTOL, atol: float | None = None):
    from famsim.rigs import slider
    from famsim.simulate import simulate_open_loop

    if method == "rk4":
        return simulate_open_loop(
            p, slider.initial_state(), u, COMMAND_PERIOD, STEP, record_period=RECORD_PERIOD
        )
    return simulate_open_loop(
        p,
        slider.initial_state(),
        u,
        COMMAND_PERIOD,
        STEP,
        record_period=RECORD_PERIOD,
        method=method,
        rtol=rtol,
        atol=atol,
    )


TIGHT = {"method": "DOP853", "rtol": 1e-12, "atol": 1e-14}


def tight_reference(preset: str) -> dict:
    """An untimed, much tighter reference (DOP853, rtol 1e-12, atol 1e-14, compiled rhs), to say
    how far each of the two runs compared is from the solution."""
    p = vector(preset)
    elapsed, result = timed(lambda: run(p, commands(), **TIGHT))
    return {
        "preset": preset,
        **TIGHT,
        "seconds": elapsed,
        "status": result.status.name,
        "time": result.time.tolist(),
        "contraction": result.contraction.tolist(),
    }


def vector(preset: str):  # noqa: ANN201 - the compiled mirror
    from famsim.config import load_plant

    return load_plant(preset).compiled()


def count_rhs_calls(p, u: np.ndarray) -> int | None:
    """How many times ``solve_ivp`` evaluates the rhs in one RK45 run (an extra, untimed run
    through a counting wrapper around ``famsim.rigs.slider.rhs``; ``None`` if that is not possible)."""
    from famsim.rigs import slider as plant_model

    original = plant_model.rhs
    calls = 0

    def counting(*args):
        nonlocal calls
        calls += 1
        return original(*args)

    plant_model.rhs = counting
    try:
        run(p, u, "RK45")
    finally:
        plant_model.rhs = original
    return calls or None


def rhs_call_cost(p, result, calls: int = 20000) -> float:
    """Seconds per call of ``famsim.rigs.slider.rhs`` from Python, over states of the run itself."""
    from famsim.rigs import slider as plant_model

    values = p  # the compiled mirror
    picks = np.linspace(0, result.time.size - 1, 200).astype(int)
    states = [np.ascontiguousarray(result.states[k]) for k in picks]
    inputs = [float(result.command[k]) for k in picks]
    times = [float(result.time[k]) for k in picks]
    rhs = plant_model.rhs
    rounds = max(1, calls // len(states))

    def loop():
        for _ in range(rounds):
            for t, z, c in zip(times, states, inputs):
                rhs(t, z, c, values)

    elapsed, _ = timed(loop)
    return elapsed / (rounds * len(states))


def source_digest() -> str:
    """A hash of famsim's ``.py`` files as they are on disk now (the same recipe as the folder
    name of famsim's numba cache), to catch an edit of the source in the middle of a run."""
    import hashlib

    import famsim

    digest = hashlib.sha256()
    package = Path(famsim.__file__).resolve().parent
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def load_average() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "unknown"


def revision() -> str:
    """The git commit of the source tree and whether ``src/`` differs from it."""
    root = HERE.parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", "src"],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return f"{commit}" + (" with uncommitted changes in src/" if dirty else " (src/ clean)")


def summary(times: list[float]) -> dict:
    return {"best_s": min(times), "median_s": float(np.median(times)), "times_s": times}


# --------------------------------------------------------------------------- famsim side


def bench_famsim(preset: str, repeat: int) -> dict:
    p = vector(preset)
    u = commands()
    first, result = timed(lambda: run(p, u))
    times = []
    for _ in range(repeat):
        elapsed, result = timed(lambda: run(p, u))
        times.append(elapsed)
    return {
        "preset": preset,
        "first_call_s": first,
        **summary(times),
        "repeat": repeat,
        "status": result.status.name,
        "samples": int(result.time.size),
        "steps": round(DURATION / STEP),
        "max_contraction_m": float(result.contraction.max()),
        "_result": result,
    }


# --------------------------------------------------------------------------- scipy peers


def bench_scipy(preset: str, repeat: int, budget: float, prefix: float) -> dict:
    """Time ``simulate_open_loop(..., method="RK45", rtol=1e-8)`` on ``preset``.

    Whether the rhs is compiled or plain Python depends on ``FAMSIM_NOJIT`` at import. A
    ``prefix`` [s] run comes first (in the compiled case it also compiles the rhs); if the
    full run, projected from it, would exceed ``budget`` [s], the prefix is timed instead and
    scaled to the full duration, and the record says so.
    """
    import famsim._jit
    from famsim.rigs import slider as plant_model

    p = vector(preset)
    full = commands()
    short = full[: round(prefix / COMMAND_PERIOD)]
    warmup, _ = timed(lambda: run(p, full[:10], "RK45"))  # compiles the rhs when jitted
    probe, _ = timed(lambda: run(p, short, "RK45"))
    projected = probe * DURATION / prefix
    if projected <= budget:
        measured_on, u, scale = "full", full, 1.0
        repeat = max(1, min(repeat, int(budget // max(projected, 1e-9))))
    else:
        measured_on, u, scale = "prefix", short, DURATION / prefix
        repeat = max(1, min(repeat, int(budget // max(probe, 1e-9))))
    times = []
    for _ in range(repeat):
        elapsed, result = timed(lambda: run(p, u, "RK45"))
        times.append(elapsed * scale)
    calls = count_rhs_calls(p, u)
    per_call = rhs_call_cost(p, result)
    return {
        "preset": preset,
        "jit_enabled": famsim._jit.JIT_ENABLED,
        "rhs_kind": type(plant_model.rhs).__module__ + "." + type(plant_model.rhs).__qualname__,
        "warmup_s": warmup,
        "probe_s": probe,
        "prefix_s": prefix,
        "projected_full_s": projected,
        "measured_on": measured_on,
        "measured_duration_s": float(u.size * COMMAND_PERIOD),
        "scale": scale,
        **summary(times),
        "repeat": repeat,
        "status": result.status.name,
        "rhs_calls": calls,
        "rhs_call_s": per_call,
        "time": result.time.tolist(),
        "contraction": result.contraction.tolist(),
    }


def peer_main(args: argparse.Namespace) -> None:
    """The subprocess: one JSON object on stdout."""
    records = [bench_scipy(preset, args.peer_repeat, args.budget, args.prefix) for preset in args.presets]
    import numba
    import scipy

    print(
        "\n"
        + json.dumps(
            {
                "records": records,
                "source_digest": source_digest(),
                "versions": {"scipy": scipy.__version__, "numba": numba.__version__},
            }
        )
    )


def cache_load_main(args: argparse.Namespace) -> None:
    """The subprocess: time the first RK4 call of a fresh process (loads the on-disk cache)."""
    p = vector(args.presets[0])
    u = commands()
    first, _ = timed(lambda: run(p, u))
    second, _ = timed(lambda: run(p, u))
    print(
        "\n" + json.dumps({"first_call_s": first, "second_call_s": second, "source_digest": source_digest()})
    )


def subprocess_json(arguments: list[str], env: dict[str, str]) -> dict:
    completed = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), *arguments],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if completed.returncode != 0:
        sys.stderr.write(completed.stderr)
        raise SystemExit(f"subprocess {' '.join(arguments)} failed with status {completed.returncode}")
    return json.loads(completed.stdout.strip().splitlines()[-1])  # the JSON is the last line


# --------------------------------------------------------------------------- comparison


def max_difference(
    time_a: np.ndarray, x_a: np.ndarray, time_b: np.ndarray, x_b: np.ndarray
) -> tuple[float, float, int]:
    """Max |x_a - x_b| over the sample times both runs have (matched on the 1 ms grid);
    also the time where it occurs and how many times were compared."""
    index_a = np.rint(np.asarray(time_a) / RECORD_PERIOD).astype(np.int64)
    index_b = np.rint(np.asarray(time_b) / RECORD_PERIOD).astype(np.int64)
    common, at_a, at_b = np.intersect1d(index_a, index_b, assume_unique=True, return_indices=True)
    if common.size == 0:
        return float("nan"), float("nan"), 0
    difference = np.abs(np.asarray(x_a)[at_a] - np.asarray(x_b)[at_b])
    worst = int(np.argmax(difference))
    return float(difference[worst]), float(common[worst] * RECORD_PERIOD), int(common.size)


# --------------------------------------------------------------------------- machine and report


def machine() -> dict:
    import numba
    import scipy

    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    try:
        nproc = subprocess.run(["nproc"], capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        nproc = str(usable)
    return {
        "date": datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z"),
        "revision": revision(),
        "load_start": load_average(),
        "nproc": nproc,
        "cpu": cpu,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "scipy": scipy.__version__,
    }


def ms(seconds: float) -> str:
    return f"{seconds * 1e3:.1f}"


def s(seconds: float) -> str:
    return f"{seconds:.2f}" if seconds >= 0.1 else f"{seconds:.3f}"


def measured(record: dict) -> str:
    if record["measured_on"] == "full":
        return f"full {DURATION:g} s"
    return f"**{record['measured_duration_s']:g} s prefix x{record['scale']:g}**"


def report(
    info: dict,
    famsim_rows: list[dict],
    plain: list[dict],
    compiled: list[dict],
    cache_load: dict | None,
    fresh_cache: bool,
    command: str,
    tight: list[dict],
) -> str:
    lines = []
    add = lines.append
    add(f"Run of `{command}` on {info['date']}.")
    add("")
    add(
        f"Machine: {info['nproc']} CPUs (`nproc`), {info['cpu']} (`/proc/cpuinfo` model name), {info['platform']}; "
        f"Python {info['python']}, numpy {info['numpy']}, numba {info['numba']}, scipy {info['scipy']}."
    )
    add(
        f"famsim: commit {info['revision']}, source digest {info['digest_start']}. "
        f"Load average (1, 5, 15 min) at the start {info['load_start']}, at the end {info['load_end']}."
    )
    if info["digests_seen"] != [info["digest_start"]]:
        add("")
        add(
            f"**Warning: famsim's source changed during this run** (digests seen: {', '.join(info['digests_seen'])}); "
            f"the rows may mix versions of the code and a subprocess may have recompiled. Run it again."
        )
    add("")
    target = next((row for row in famsim_rows if row["preset"] == TARGET_PRESET), None)
    if target is None:
        add(
            f"Target (`{TARGET_PRESET}` in at most {TARGET_SECONDS * 1e3:g} ms): not judged, the preset was not run."
        )
    else:
        verdict = "**met**" if target["median_s"] <= TARGET_SECONDS else "**not met**"
        add(
            f"Target: `{TARGET_PRESET}`, 2 Hz square wave, {DURATION:g} s at {1 / STEP:g} Hz RK4 steps, "
            f"at most {TARGET_SECONDS * 1e3:g} ms after compilation: {verdict} "
            f"(median {ms(target['median_s'])} ms, best {ms(target['best_s'])} ms of {target['repeat']} runs)."
        )
    target = famsim_rows[0]
    add("")
    add(
        f"famsim RK4, {target['steps']} steps of {STEP:g} s, {target['samples']} recorded samples "
        f"({target['repeat']} timed runs after the first call):"
    )
    add("")
    kind = (
        "compilation into an empty cache" if fresh_cache else "famsim's ordinary on-disk cache (may be warm)"
    )
    add("| preset | first call [s] | best [ms] | median [ms] | status | max contraction [mm] |")
    add("|---|---:|---:|---:|---|---:|")
    for row in famsim_rows:
        add(
            f"| {row['preset']} | {s(row['first_call_s'])} | {ms(row['best_s'])} | {ms(row['median_s'])} | "
            f"{row['status'].lower()} | {row['max_contraction_m'] * 1e3:.3f} |"
        )
    add("")
    add(
        f"First call: {kind}. The presets share one compiled specialization (the parameters are a "
        f"tuple of floats), so only the first row compiles; the later rows' first calls are warm."
    )
    if cache_load is not None:
        add(
            f"A fresh process loading that cache from disk: first call {s(cache_load['first_call_s'])} s, "
            f"second {ms(cache_load['second_call_s'])} ms (`{famsim_rows[0]['preset']}`)."
        )
    add("")
    add(
        f"scipy `solve_ivp` RK45, rtol {RTOL:g} (famsim's default per-state atol), through "
        f'`simulate_open_loop(..., method="RK45")`: `solve_ivp` over each constant-command stretch, with '
        f"famsim's terminal events (hard stop, vacuum, braid limit); "
        f"the same {DURATION:g} s run, times scaled to {DURATION:g} s where only a prefix was timed:"
    )
    add("")
    add(
        "| preset | rhs | best [s] | median [s] | runs | measured on | rhs calls | rhs call [us] | rhs share | "
        "median / famsim median |"
    )
    add("|---|---|---:|---:|---:|---|---:|---:|---:|---:|")
    for row in famsim_rows:
        for label, records in (("plain Python", plain), ("compiled (numba)", compiled)):
            record = next(r for r in records if r["preset"] == row["preset"])
            calls = record["rhs_calls"]
            share = (
                f"{calls * record['rhs_call_s'] * record['scale'] / record['median_s']:.0%}"
                if calls
                else "n/a"
            )
            add(
                f"| {row['preset']} | {label} | {s(record['best_s'])} | {s(record['median_s'])} | {record['repeat']} | "
                f"{measured(record)} | {calls if calls else 'n/a'} | {record['rhs_call_s'] * 1e6:.2f} | {share} | "
                f"{record['median_s'] / row['median_s']:.0f}x |"
            )
    add("")
    add(
        "rhs calls: evaluations in one run (an extra, untimed run through a counting wrapper); "
        "rhs call: cost of one call of `famsim.rigs.slider.rhs` from Python, over states of the run; "
        "rhs share: calls x cost / median, the part of the scipy run spent in the rhs, the rest being "
        "`solve_ivp`'s own Python overhead and famsim's event functions. For scale, RK4 makes "
        f"{4 * target['steps']} model evaluations per run, inside compiled code."
    )
    add(
        f"The compiled-rhs peer's first call (compiles `rhs` for a tuple of parameters, `{compiled[0]['preset']}`): "
        f"{s(compiled[0]['warmup_s'])} s."
    )
    add("")
    add(
        "Accuracy: max |contraction difference| between two runs at their common 1 ms sample times "
        "(both record every 1 ms; matched by time)."
    )
    if tight:
        add(
            f"The last two columns compare both with a much tighter reference ({TIGHT['method']}, "
            f"rtol {TIGHT['rtol']:g}, atol {TIGHT['atol']:g}, compiled rhs, untimed)."
        )
    add("")
    header = "| preset | RK4 vs scipy RK45 (plain rhs) [m] | at t [s] | samples | scipy compiled vs plain rhs [m] |"
    rule = "|---|---:|---:|---:|---:|"
    if tight:
        header += f" RK4 vs {TIGHT['method']} [m] | RK45 vs {TIGHT['method']} [m] |"
        rule += "---:|---:|"
    add(header)
    add(rule)
    for row in famsim_rows:
        reference = next(r for r in plain if r["preset"] == row["preset"])
        other = next(r for r in compiled if r["preset"] == row["preset"])
        result = row["_result"]
        rk4, at, count = max_difference(
            result.time, result.contraction, reference["time"], reference["contraction"]
        )
        peers, _, _ = max_difference(
            other["time"], other["contraction"], reference["time"], reference["contraction"]
        )
        line = f"| {row['preset']} | {rk4:.2e} | {at:.3f} | {count} | {peers:.1e} |"
        if tight:
            best = next(r for r in tight if r["preset"] == row["preset"])
            to_rk4, _, _ = max_difference(result.time, result.contraction, best["time"], best["contraction"])
            to_rk45, _, _ = max_difference(
                reference["time"], reference["contraction"], best["time"], best["contraction"]
            )
            line += f" {to_rk4:.2e} | {to_rk45:.2e} |"
        add(line)
    scaled = [r for r in plain + compiled if r["measured_on"] != "full"]
    if scaled:
        add("")
        add(
            f"**Scaled:** {len(scaled)} scipy measurement(s) timed only a {scaled[0]['prefix_s']:g} s prefix of the "
            f"command (the full run was projected above the budget) and were multiplied by "
            f"{scaled[0]['scale']:g}; their rhs calls count the prefix and their accuracy rows compare that prefix only."
        )
    return "\n".join(lines)


def update_readme(text: str, begin_mark: str = BEGIN_MARK, end_mark: str = END_MARK) -> None:
    """Replace what stands between the two markers of ``benchmarks/README.md`` with ``text``."""
    content = README.read_text(encoding="utf-8")
    start, end = content.find(begin_mark), content.find(end_mark)
    if start < 0 or end < start:
        raise SystemExit(f"{README}: the markers {begin_mark!r} and {end_mark!r} are missing; add them")
    content = content[: start + len(begin_mark)] + "\n\n" + text + "\n\n" + content[end:]
    README.write_text(content, encoding="utf-8")


# --------------------------------------------------------------------------- main


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=20, help="timed famsim runs per preset (default 20)")
    parser.add_argument(
        "--peer-repeat", type=int, default=3, help="timed scipy runs per preset and peer (default 3)"
    )
    parser.add_argument(
        "--budget",
        type=float,
        default=300.0,
        help="seconds one full scipy run may take before a prefix is timed and scaled "
        "(also caps the repeats; default 300)",
    )
    parser.add_argument(
        "--prefix",
        type=float,
        default=1.0,
        help="seconds of command timed first by the peers, and instead of the full run "
        "when that would exceed the budget (default 1)",
    )
    parser.add_argument(
        "--presets",
        nargs="+",
        default=list(PRESETS),
        help=f"presets to run, the target first (default: {' '.join(PRESETS)})",
    )
    parser.add_argument(
        "--use-cache",
        action="store_true",
        help="use famsim's ordinary numba cache instead of a fresh temporary one",
    )
    parser.add_argument(
        "--no-tight",
        action="store_true",
        help=f"skip the untimed tight reference ({TIGHT['method']}, rtol {TIGHT['rtol']:g})",
    )
    parser.add_argument("--json", type=Path, help="also write the measurements to this JSON file")
    parser.add_argument(
        "--update-readme",
        action="store_true",
        help=f"rewrite the results section of {README.relative_to(HERE.parent)}",
    )
    parser.add_argument("--peer", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--cache-load", action="store_true", help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = parse(argv)
    if args.peer:
        return peer_main(args)
    if args.cache_load:
        return cache_load_main(args)

    command = " ".join(["benchmarks/bench_open_loop.py", *(sys.argv[1:] if argv is None else argv)])
    cache = None
    if not args.use_cache:
        cache = tempfile.mkdtemp(prefix="famsim-bench-cache-")
        os.environ["FAMSIM_CACHE_DIR"] = cache  # before famsim is imported
    os.environ.pop("FAMSIM_NOJIT", None)
    try:
        import famsim._jit

        if not famsim._jit.JIT_ENABLED:
            raise SystemExit("famsim's jit is disabled in this process; unset FAMSIM_NOJIT")
        info = machine()
        info["digest_start"] = source_digest()
        digests = [info["digest_start"]]
        print(f"famsim open-loop benchmark, {info['date']}, {info['nproc']} CPUs, {info['cpu']}", flush=True)

        famsim_rows = []
        for preset in args.presets:
            print(f"  famsim RK4 {preset} ...", end="", flush=True)
            row = bench_famsim(preset, args.repeat)
            famsim_rows.append(row)
            print(
                f" first {s(row['first_call_s'])} s, best {ms(row['best_s'])} ms, "
                f"median {ms(row['median_s'])} ms",
                flush=True,
            )

        print("  famsim RK4, first call in a new process (on-disk cache) ...", end="", flush=True)
        cache_load = subprocess_json(["--cache-load", "--presets", args.presets[0]], dict(os.environ))
        print(f" first call {s(cache_load['first_call_s'])} s", flush=True)
        digests.append(cache_load["source_digest"])

        compiled = []
        for preset in args.presets:
            print(f"  scipy RK45, compiled rhs, {preset} ...", end="", flush=True)
            record = bench_scipy(preset, args.peer_repeat, args.budget, args.prefix)
            compiled.append(record)
            print(f" median {s(record['median_s'])} s ({record['measured_on']})", flush=True)

        print(
            f"  scipy RK45, plain-Python rhs (subprocess, FAMSIM_NOJIT=1), {' '.join(args.presets)} ...",
            end="",
            flush=True,
        )
        peer_arguments = [
            "--peer",
            "--peer-repeat",
            str(args.peer_repeat),
            "--budget",
            str(args.budget),
            "--prefix",
            str(args.prefix),
            "--presets",
            *args.presets,
        ]
        peer = subprocess_json(peer_arguments, {**os.environ, "FAMSIM_NOJIT": "1"})
        plain = peer["records"]
        digests.append(peer["source_digest"])
        wrong = [r["preset"] for r in plain if r["jit_enabled"] or "numba" in r["rhs_kind"]]
        if wrong:
            raise SystemExit(f"the plain-Python peer ran a compiled rhs for {', '.join(wrong)}")
        print(
            " " + ", ".join(f"{r['preset']} {s(r['median_s'])} s ({r['measured_on']})" for r in plain),
            flush=True,
        )

        tight = []
        if not args.no_tight:
            for preset in args.presets:
                print(
                    f"  tight reference {TIGHT['method']} rtol {TIGHT['rtol']:g}, {preset} (untimed) ...",
                    end="",
                    flush=True,
                )
                tight.append(tight_reference(preset))
                print(f" {s(tight[-1]['seconds'])} s", flush=True)

        digests.append(source_digest())
        info["digests_seen"] = list(dict.fromkeys(digests))
        info["load_end"] = load_average()
        text = report(info, famsim_rows, plain, compiled, cache_load, cache is not None, command, tight)
        print()
        print(text)
        if args.json:
            args.json.write_text(
                json.dumps(
                    {
                        "machine": info,
                        "famsim": [
                            {k: v for k, v in r.items() if not k.startswith("_")} for r in famsim_rows
                        ],
                        "cache_load": cache_load,
                        "scipy_compiled_rhs": compiled,
                        "scipy_plain_rhs": plain,
                        "tight_reference": tight,
                    },
                    indent=1,
                ),
                encoding="utf-8",
            )
        if args.update_readme:
            update_readme(text)
            print(f"\nwrote the results section of {README}")
    finally:
        if cache is not None:
            shutil.rmtree(cache, ignore_errors=True)


if __name__ == "__main__":
    main()
