"""The controller latency scan of docs/calibration.md section 4.5 (issue 14): for each latency N
(samples at 1 kHz) the calibrated stand re-fitted at N (``famsim calibrate --delay N``), then
the four seed files on that stand, their laws tuned there as ``famsim reproduce`` tunes them
(:data:`famsim.calibrate.CALIBRATED_EVALUATIONS` runs from the ideal stand's tuned gains).

    .venv/bin/python benchmarks/latency_scan.py OUT_FOLDER [N ...]

Writes OUT_FOLDER/ideal.pkl (the ideal stand's tunings and factors, reused), fits.json (each
N's fit) and scan.json (each N's factors); prints the tables. Costly: about 1 min of CPU a
latency past the ideal stand's tuning (2 cores). Not a test, not a benchmark of speed: the
numbers of the doc, regenerated.
"""

from __future__ import annotations

import json
import pickle
import sys
import time
from pathlib import Path

from famsim.calibrate import ACTUATORS, CALIBRATED_EVALUATIONS, calibrate, calibrated_stand
from famsim.experiments.report import law_factors
from famsim.experiments.run import SEED_UNITS, TUNED, run_experiment, warm_started
from famsim.experiments.spec import load_experiment

FILES = {
    "pam-case-study-1": "pam",
    "pam-case-study-2": "pam",
    "ham-impedance": "ham",
    "ham-position": "ham",
}


def _summary(outcome) -> dict:  # noqa: ANN001 - an ExperimentOutcome
    """The factors of every law, both gain kinds, and the tuning trajectory's metrics."""
    spec = outcome.spec
    found: dict = {"factors": {}, "tuning": {}, "gains": {}}
    for law in spec.laws:
        for kind in (SEED_UNITS, TUNED):
            rows = law_factors(outcome, law.name, kind)
            if rows:
                found["factors"][f"{law.name}/{kind}"] = rows
            run = outcome.run(law.name, spec.tune_on, kind)
            if run is not None:
                found["tuning"][f"{law.name}/{kind}"] = {
                    key: run.metrics.get(key) for key in ("rms_error_m", "max_abs_error_m")
                }
        if law.name in outcome.tunings:
            found["gains"][law.name] = outcome.tunings[law.name].gains.to_dict()
    return found


def main(out: Path, delays: list[int]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    ideal_path = out / "ideal.pkl"
    if ideal_path.exists():
        ideal = pickle.loads(ideal_path.read_bytes())
    else:
        ideal = {}
        for name in FILES:
            started = time.perf_counter()
            outcome = run_experiment(load_experiment(name))
            ideal[name] = {"tunings": outcome.tunings, "summary": _summary(outcome)}
            print(f"ideal {name}: {time.perf_counter() - started:.1f} s", flush=True)
        ideal_path.write_bytes(pickle.dumps(ideal))
    fits_path, scan_path = out / "fits.json", out / "scan.json"
    fits = json.loads(fits_path.read_text()) if fits_path.exists() else {}
    scan = json.loads(scan_path.read_text()) if scan_path.exists() else {}
    for delay in delays:
        key = str(delay)
        if key not in fits:
            fits[key] = {}
            for actuator in ACTUATORS:
                started = time.perf_counter()
                fit = calibrate(actuator, delay=delay)
                fits[key][actuator] = {"values": fit.values, "cost": fit.cost, "runs": fit.runs}
                print(f"fit N={delay} {actuator}: cost {fit.cost:.4g} {fit.values} "
                      f"({time.perf_counter() - started:.0f} s)", flush=True)  # fmt: skip
            fits_path.write_text(json.dumps(fits, indent=1))
        if key not in scan:
            scan[key] = {}
            for name, actuator in FILES.items():
                started = time.perf_counter()
                values = fits[key][actuator]["values"]
                spec = calibrated_stand(load_experiment(name), values)
                spec = warm_started(spec, ideal[name]["tunings"], CALIBRATED_EVALUATIONS)
                scan[key][name] = _summary(run_experiment(spec))
                print(f"N={delay} {name}: {time.perf_counter() - started:.1f} s", flush=True)
            scan_path.write_text(json.dumps(scan, indent=1))


if __name__ == "__main__":
    main(Path(sys.argv[1]), [int(n) for n in sys.argv[2:]] or [1, 2, 3, 4, 5, 6])
