"""Speed benchmark: fitting C1, C2, C3 to 200 quasi-static points, famsim beside scipy's curve_fit.

The target (from the project's issue 4): famsim's quasi-static fit of C1, C2 and C3 to 200
points in at most 2 s on this machine, beside scipy's ``curve_fit`` on a plain-Python model
of the same form, in the same run.

The data: ``pam-23mm-full``'s free contraction, 100 pressures up to 620 kPa and 100 back
down, made by famsim's reference solver (``famsim.quasistatic.equilibrium_contraction``,
Brent) with Gaussian noise of 0.05 mm (seed 0). Every fit starts from C1 = 0.15 MPa,
C2 = 0.06 MPa, C3 = 3.0 (the truth: 0.25 MPa, 0.025 MPa, 3.94862).

Rows:

1. famsim: ``famsim.identify.fit_quasi_static`` (two bounded passes of ``least_squares``,
   the second with the soft_l1 loss, compiled rest-state solver, intervals). First call
   on its own (compilation, or loading the on-disk cache); then ``--repeat`` calls.
2. peer "curve_fit, plain-Python model": ``scipy.optimize.curve_fit`` (Levenberg-Marquardt,
   ordinary least squares, unbounded) on ``model(P, c1, c2, c3)`` that solves each rest state
   with ``equilibrium_contraction`` in a subprocess started with ``FAMSIM_NOJIT=1``, where
   all of famsim's model functions are plain Python: the same equations, interpreted.
3. peer "curve_fit, compiled model": the same ``curve_fit`` call in this process on the
   compiled model through ``equilibrium_contraction`` (Brent from Python), which separates
   the optimizer's cost from the model's.

Run: ``.venv/bin/python benchmarks/bench_fit.py``; ``--update-readme`` rewrites the fit
section of ``benchmarks/README.md`` with this run's numbers. Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_open_loop import load_average, machine, source_digest, summary, timed, update_readme  # noqa: E402

README = HERE / "README.md"
BEGIN_MARK = "<!-- fit-results:begin (written by bench_fit.py --update-readme) -->"
END_MARK = "<!-- fit-results:end -->"
PRESET = "pam-23mm-full"
POINTS_PER_BRANCH = 100
NOISE = 0.05e-3  # m
START = (0.15e6, 0.06e6, 3.0)
TARGET_SECONDS = 2.0


def data() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pressure [Pa], contraction [m], pressurizing) of the 200 noisy points."""
    from famsim.config import load_plant
    from famsim.quasistatic import free_contraction_curve

    plant = load_plant(PRESET)
    curve = free_contraction_curve(plant.compiled(), plant.fluid.rated_pressure, POINTS_PER_BRANCH)
    noisy = curve.contraction + np.random.default_rng(0).normal(0.0, NOISE, curve.contraction.size)
    return curve.pressure, noisy, np.array([b.value == "pressurizing" for b in curve.branch])


def curve_fit_model():  # noqa: ANN201
    """``model(P, c1, c2, c3) -> contraction`` through famsim's reference rest-state solver."""
    import dataclasses

    from famsim.config import load_plant
    from famsim.quasistatic import Branch, equilibrium_contraction

    plant = load_plant(PRESET)

    def model(pressure: np.ndarray, c1: float, c2: float, c3: float) -> np.ndarray:
        tube = dataclasses.replace(plant.tube, c1=c1, c2=c2, c3=c3)
        p = plant.replace(tube=tube).compiled()
        return np.array(
            [equilibrium_contraction(p, P, Branch.PRESSURIZING, external_tension=0.0) for P in pressure]
        )

    return model


def bench_curve_fit(repeat: int) -> dict:
    from scipy.optimize import curve_fit

    pressure, contraction, _ = data()
    model = curve_fit_model()
    calls = 0

    def counted(*args):  # noqa: ANN002, ANN202
        nonlocal calls
        calls += 1
        return model(*args)

    times, result = [], None
    for _ in range(repeat):
        calls = 0
        elapsed, result = timed(lambda: curve_fit(counted, pressure, contraction, p0=START, full_output=True))
        times.append(elapsed)
    values, covariance = result[0], result[1]
    return {
        **summary(times),
        "values": values.tolist(),
        "standard_errors": np.sqrt(np.diag(covariance)).tolist(),
        "model_calls": calls,
        "message": result[3],
    }


def bench_famsim(repeat: int) -> dict:
    from famsim.config import load_plant
    from famsim.data import QuasiStaticData
    from famsim.identify import fit_quasi_static, with_values

    pressure, contraction, pressurizing = data()
    test = QuasiStaticData("bench", pressure, contraction, np.zeros_like(pressure), pressurizing)
    start = with_values(load_plant(PRESET), dict(zip(("c1", "c2", "c3"), START)))
    first, fit = timed(lambda: fit_quasi_static(start, [test]))
    times = []
    for _ in range(repeat):
        elapsed, fit = timed(lambda: fit_quasi_static(start, [test]))
        times.append(elapsed)
    estimates = fit.estimates
    return {
        **summary(times),
        "first_s": first,
        "values": [estimates[k].value for k in ("c1", "c2", "c3")],
        "standard_errors": [estimates[k].standard_error for k in ("c1", "c2", "c3")],
        "intervals": [[estimates[k].low, estimates[k].high] for k in ("c1", "c2", "c3")],
        "model_calls": fit.least_squares.evaluations,
        "message": fit.least_squares.message,
        "max_error_percent": fit.accuracy.overall.max_abs_percent,
    }


def report(info: dict, ours: dict, plain: dict, compiled: dict, truth: tuple[float, float, float]) -> str:
    met = "**met**" if ours["median_s"] <= TARGET_SECONDS else "**missed**"

    def row(name: str, record: dict, first: str) -> str:
        c1, c2, c3 = record["values"]
        return (
            f"| {name} | {first} | {record['best_s']:.3f} | {record['median_s']:.3f} | {len(record['times_s'])} | "
            f"{record['model_calls']} | {c1 / 1e6:.5f} | {c2 / 1e6:.5f} | {c3:.5f} |"
        )

    lines = [
        f"Run of `benchmarks/bench_fit.py` on {info['date']}.",
        "",
        f"Machine: {info['nproc']} CPUs (`nproc`), {info['cpu']}, {info['platform']}; Python {info['python']}, "
        f"numpy {info['numpy']}, numba {info['numba']}, scipy {info['scipy']}.",
        f"famsim: commit {info['revision']}, source digest {info['digest']}. Load average at the start "
        f"{info['load_start']}, at the end {info['load_end']}.",
        "",
        f"Target: C1, C2, C3 from {2 * POINTS_PER_BRANCH} quasi-static points in at most {TARGET_SECONDS:g} s: "
        f"{met} (famsim median {ours['median_s']:.3f} s).",
        "",
        "| fit | first call [s] | best [s] | median [s] | runs | model evaluations | C1 [MPa] | C2 [MPa] | C3 [-] |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
        row(
            "famsim `fit_quasi_static` (2 passes, soft_l1, bounds, intervals)", ours, f"{ours['first_s']:.2f}"
        ),
        row("scipy `curve_fit`, plain-Python model", plain, "-"),
        row("scipy `curve_fit`, compiled model via Brent", compiled, "-"),
        f"| truth | | | | | | {truth[0] / 1e6:.5f} | {truth[1] / 1e6:.5f} | {truth[2]:.5f} |",
        "",
        "Model evaluations: curves of 200 rest states each (famsim's count includes both passes and "
        "the finite-difference Jacobians). famsim's 95% intervals: "
        + ", ".join(
            f"{name} [{low:.6g}, {high:.6g}]"
            for name, (low, high) in zip(("C1", "C2", "C3"), ours["intervals"])
        )
        + f"; its fit's largest error {ours['max_error_percent']:.2f}% of the stroke.",
        "",
        f"The compiled peer takes {compiled['median_s'] / plain['median_s']:.2f} times the plain-Python one's "
        "median: compiling the model buys a curve_fit little. Measured separately (not by this script), one "
        "rest state through `equilibrium_contraction` costs about 0.37 ms compiled against 0.23 ms interpreted: its "
        "bracket bisection (80 steps) and Brent steps each call compiled functions from Python, and passing them "
        "the 113-float parameter tuple (about 3 us a call) costs more than the interpreted arithmetic. famsim's own "
        "fit runs bracket and root finder inside compiled code, one call per curve.",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed famsim fits (default 5)")
    parser.add_argument(
        "--peer-repeat", type=int, default=2, help="timed curve_fit fits per peer (default 2)"
    )
    parser.add_argument(
        "--update-readme", action="store_true", help="rewrite the fit section of benchmarks/README.md"
    )
    parser.add_argument("--peer", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.peer:  # the plain-Python subprocess
        import types

        import famsim.quasistatic

        if not isinstance(famsim.quasistatic.static_residual, types.FunctionType):
            raise SystemExit("the plain-Python peer runs compiled code: FAMSIM_NOJIT=1 did not take effect")
        print(json.dumps(bench_curve_fit(args.peer_repeat)))
        return
    from famsim.config import load_plant

    info = machine()
    info["digest"] = source_digest()
    ours = bench_famsim(args.repeat)
    compiled = bench_curve_fit(args.peer_repeat)
    env = {**os.environ, "FAMSIM_NOJIT": "1"}
    completed = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--peer", "--peer-repeat", str(args.peer_repeat)],
        env=env,
        capture_output=True,
        text=True,
    )
    if completed.returncode != 0:
        sys.stderr.write(completed.stderr)
        raise SystemExit("the plain-Python peer failed")
    plain = json.loads(completed.stdout.strip().splitlines()[-1])
    info["load_end"] = load_average()
    tube = load_plant(PRESET).tube
    text = report(info, ours, plain, compiled, (tube.c1, tube.c2, tube.c3))
    print(text)
    if args.update_readme:
        update_readme(text, BEGIN_MARK, END_MARK)
        print(f"\nwrote the fit section of {README}")


if __name__ == "__main__":
    main()
