"""The HAM valve-corner scan of docs/calibration.md section 4.6 (issue 14): the calibrated HAM
stand's first-order valve lag held at B Hz (the shipped fit ends at the class's lower bound,
20 Hz), every other HAM stand parameter re-fitted on table 7.5 at each B (the compass search of
``famsim calibrate ham-impedance``), then ``ham-position`` (table 7.7, held out) and
``ham-impedance`` with the seed's gains and with the laws tuned there as ``famsim reproduce``
tunes them (:data:`famsim.calibrate.CALIBRATED_EVALUATIONS` runs from the ideal stand's tunings).

    .venv/bin/python benchmarks/valve_bandwidth_scan.py OUT_FOLDER [B ...]

Writes OUT_FOLDER/ideal.pkl (the ideal stand's tunings, reused) and scan.json (each B's fit and
factors); prints each fit and a summary table. About 30-40 s a corner on 2 cores. Not a test,
not a benchmark of speed: the numbers of the doc, regenerated.
"""

from __future__ import annotations

import json
import pickle
import sys
import time
from pathlib import Path

from latency_scan import _summary

from famsim.calibrate import (
    ACTUATORS,
    CALIBRATED_EVALUATIONS,
    CALIBRATION_LAWS,
    FITTED,
    calibrated_stand,
    pattern_search,
    score,
    starting_values,
)
from famsim.experiments.run import run_experiment, warm_started
from famsim.experiments.spec import load_experiment

HAM_FILES = ("ham-position", "ham-impedance")
SINES = ("sine-0.25", "sine-0.5", "sine-1")


def fit_at(bandwidth: float) -> tuple[dict, float]:
    """The HAM stand fitted on table 7.5 with its valve corner held at ``bandwidth`` [Hz] and the
    latency at one sample: ``(values, cost)``."""
    spec = load_experiment(ACTUATORS["ham"])
    held = {"valve_bandwidth": bandwidth, "delay_samples": 1}
    keys = tuple(key for key in FITTED["ham"] if key != "valve_bandwidth")

    def cost(values: dict) -> float:
        return score(spec, {**values, **held}, CALIBRATION_LAWS["ham"], workers=2)[0]

    best, found, _ = pattern_search(cost, starting_values(spec, keys))
    return {**best, **held}, found


def _within_three(rows: dict) -> int:
    return sum(1 for metrics in rows.values() if all(1 / 3 <= f <= 3 for f in metrics.values()))


def print_table(scan: dict) -> None:
    print("| B [Hz] | cost on 7.5 | PID seed: sines' RMS | SMC seed: sines' maxima | PID tuned | SMC tuned "
          "| within 3 (PID, SMC) | PID tuned/seed on sine-0.25 (RMS) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for key in sorted(scan, key=float):
        entry = scan[key]
        factors = entry["ham-position"]["factors"]
        tuning = entry["ham-position"]["tuning"]
        pid_seed = [factors["pid/seed-units"][s]["rms_error_m"] for s in SINES]
        smc_seed = [factors["smc/seed-units"][s]["max_abs_error_m"] for s in SINES]
        pid = [f for m in factors["pid/tuned"].values() for f in m.values()]
        smc = [f for m in factors["smc/tuned"].values() for f in m.values()]
        ratio = tuning["pid/tuned"]["rms_error_m"] / tuning["pid/seed-units"]["rms_error_m"]
        print(
            f"| {key} | {entry['fit']['cost']:.4f} | x{min(pid_seed):.2f}-{max(pid_seed):.2f} "
            f"| x{min(smc_seed):.2f}-{max(smc_seed):.2f} | x{min(pid):.3g}-{max(pid):.3g} "
            f"| x{min(smc):.3g}-{max(smc):.3g} | {_within_three(factors['pid/tuned'])}, "
            f"{_within_three(factors['smc/tuned'])} of {len(factors['pid/tuned'])} | {ratio:.3g} |"
        )


def main(out: Path, bandwidths: list[float]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    ideal_path = out / "ideal.pkl"
    if ideal_path.exists():
        ideal = pickle.loads(ideal_path.read_bytes())
    else:
        ideal = {name: run_experiment(load_experiment(name)).tunings for name in HAM_FILES}
        ideal_path.write_bytes(pickle.dumps(ideal))
    scan_path = out / "scan.json"
    scan = json.loads(scan_path.read_text()) if scan_path.exists() else {}
    for bandwidth in bandwidths:
        key = f"{bandwidth:g}"
        if key in scan:
            continue
        started = time.perf_counter()
        values, cost = fit_at(bandwidth)
        print(f"B = {key} Hz: cost {cost:.4g} {values} ({time.perf_counter() - started:.0f} s)", flush=True)
        entry = {"fit": {"values": values, "cost": cost}}
        for name in HAM_FILES:
            spec = warm_started(
                calibrated_stand(load_experiment(name), values), ideal[name], CALIBRATED_EVALUATIONS
            )
            entry[name] = _summary(run_experiment(spec))
        scan[key] = entry
        scan_path.write_text(json.dumps(scan, indent=1))
    print_table(scan)


if __name__ == "__main__":
    main(Path(sys.argv[1]), [float(b) for b in sys.argv[2:]] or [2, 3, 4, 5, 7, 10, 14, 20])
