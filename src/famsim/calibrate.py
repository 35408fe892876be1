"""Calibration of the simulated stand to the seed's reported results [reconstructed; issue 14].

The presets' valves and the stand's effects are reconstructions: the seed does not describe its
valves, supply or I/O, and its reported results are the only evidence about them. This module
uses that evidence openly: the *stand* (not the gains) is fitted to one table per actuator,
run with the seed's own gains read in the seed's units (:data:`famsim.experiments.run.SEED_UNITS`),
and the seed's other tables are then held-out checks, with the seed's gains and with gains tuned
on the calibrated stand. Gains are never fitted to the seed's numbers.

The calibrated stand is the ``realistic`` stand (:func:`famsim.stand.realistic_stand`: a 16-bit
DAC and ADCs, valve hysteresis, timing jitter, fill/vent asymmetry, supply droop at typical
datasheet values) with three reconstructed parameters fitted:

- ``valve_capacity`` [-]: a factor on the preset valve's flow area (or linear flow gain): the
  seed names no valve, so its size is the least known of the stand's numbers;
- ``valve_bandwidth`` [Hz]: the valve's first-order lag;
- ``valve_dead_band`` [V]: the half-width of its dead band.

The fit is a bounded grid (:data:`GRID`, every candidate a fixed number of closed-loop runs)
scored by the mean squared log-ratio of famsim's metrics to the seed's (a factor of 2 too high
costs as much as one of 2 too low). Its result is shipped in
``famsim/experiments/data/calibration/stands.toml`` with the command that regenerates it, so
that ``famsim reproduce`` runs the calibrated stand without refitting it.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
import time
import tomllib
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from famsim.config import ConfigError

if TYPE_CHECKING:  # the experiment machinery loads when a calibration runs, not with the CLI
    from famsim.experiments.spec import ExperimentSpec, LawRun

GRID: dict[str, tuple[float, ...]] = {
    "valve_capacity": (0.5, 1.0, 2.0, 4.0, 7.0),
    "valve_bandwidth": (100.0, 40.0),
    "valve_dead_band": (0.0, 0.2, 0.5),
}
"""The candidates of each fitted parameter: 30 stands, each run on every (law with seed-units
gains, trajectory with a reported row) of the calibration table. The capacity spans half
the preset's valve to 7 times it (the issue's estimate for the PAM); the bandwidth a
servo valve's 100 Hz and a proportional valve's 40 Hz; the dead band none to 5 % of 10 V."""

UNITS = {"valve_capacity": "", "valve_bandwidth": "Hz", "valve_dead_band": "V"}
COMPARED = (
    "max_abs_error_m",
    "rms_error_m",
    "steady_state_band_m",
    "settling_time_s",
    "lag_s",
    "powered_max_error_m",
    "unpowered_max_error_m",
)
"""The seed's metrics a calibration compares: magnitudes, each positive (signed means and an
overshoot the seed reports as 0 cannot be read as a factor)."""

ACTUATORS = {"pam": "pam-case-study-1", "ham": "ham-impedance"}
"""The table each actuator's stand is fitted to: 7.1-7.2 (PAM SMC and qSMC) and 7.5 (HAM
LIC and SMIC); the seed's other tables (7.3-7.4, 7.6-7.7) are held out."""


def calibration_path() -> Path:
    """The shipped calibration file."""
    return Path(str(resources.files("famsim") / "experiments" / "data" / "calibration" / "stands.toml"))


@dataclass(frozen=True)
class StandCalibration:
    """A calibrated stand: the fitted values (SI, keys of :data:`UNITS`), where they were
    fitted, the fit's cost and the number of closed-loop runs it took."""

    actuator: str
    values: dict[str, float]
    fitted_on: str
    cost: float
    runs: int
    command: str

    def to_toml(self) -> str:
        lines = [f"[{self.actuator}]", f'fitted_on = "{self.fitted_on}"']
        for key, value in self.values.items():
            unit = UNITS[key]
            lines.append(f'{key} = "{value:.6g} {unit}"' if unit else f"{key} = {value:.6g}")
        lines += [f"cost = {self.cost:.6g}", f"runs = {self.runs}", f'command = "{self.command}"']
        return "\n".join(lines) + "\n"


def load_calibrations(path: Path | None = None) -> dict[str, StandCalibration]:
    """The calibrations of a stands file (default the shipped one), by actuator."""
    from famsim.config import to_si

    path = calibration_path() if path is None else path
    document = tomllib.loads(path.read_text(encoding="utf-8"))
    found = {}
    for actuator, table in document.items():
        values = {
            key: to_si(table[key], unit, f"{actuator}.{key}", '"1.0"') if unit else float(table[key])
            for key, unit in UNITS.items()
        }
        found[actuator] = StandCalibration(
            actuator,
            values,
            str(table["fitted_on"]),
            float(table["cost"]),
            int(table["runs"]),
            str(table["command"]),
        )
    return found


def calibrated_stand(spec: ExperimentSpec, values: dict[str, float]) -> ExperimentSpec:
    """``spec`` on the realistic stand with the fitted ``values`` (keys of :data:`UNITS`)."""
    from famsim.stand import StandSettings, realistic_stand

    plant, sensors = realistic_stand(spec.plant, spec.sensors)  # first: a fitted 0 stays 0
    capacity = values.get("valve_capacity", 1.0)
    valve = dataclasses.replace(
        plant.valve,
        max_area=plant.valve.max_area * capacity,
        flow_gain=plant.valve.flow_gain * capacity,
        bandwidth=values.get("valve_bandwidth", plant.valve.bandwidth),
    )
    plant = plant.replace(valve=valve)
    sensors = dataclasses.replace(
        sensors, valve_dead_band=values.get("valve_dead_band", sensors.valve_dead_band)
    )
    stand = StandSettings(
        plant, sensors, spec.sample_period, spec.integrator_step, spec.method, spec.noise_seed
    )
    return dataclasses.replace(spec, plant=plant, stand=stand)


def calibrated_spec(spec: ExperimentSpec, calibrations: dict[str, StandCalibration] | None = None):
    """``spec`` on its calibrated stand (its ``stand.calibration``), or ``None`` when the file
    names none."""
    if not spec.calibration:
        return None
    calibrations = load_calibrations() if calibrations is None else calibrations
    if spec.calibration not in calibrations:
        raise ConfigError(
            f"`stand.calibration` ({spec.calibration!r}) names no calibrated stand; "
            f"choose one of {', '.join(calibrations)}"
        )
    return calibrated_stand(spec, calibrations[spec.calibration].values)


def factors(spec: ExperimentSpec, law: str, trajectory: str, metrics: dict) -> dict[str, float]:
    """famsim's metric over the seed's, for each compared metric the seed reports."""
    found = {}
    for reported in spec.reported:
        if (reported.law, reported.trajectory) != (law, trajectory):
            continue
        for key, seed_value in reported.metrics.items():
            ours = metrics.get(key)
            if key in COMPARED and seed_value > 0.0 and ours is not None and math.isfinite(ours):
                found[key] = max(ours, 1e-12) / seed_value
    return found


def _calibration_runs(spec: ExperimentSpec) -> list[tuple[LawRun, object]]:
    pairs = {(r.law, r.trajectory) for r in spec.reported}
    return [
        (law, trajectory)
        for law in spec.laws
        if law.seed_units_gains is not None
        for trajectory in spec.trajectories
        if (law.name, trajectory.name) in pairs
    ]


def score(spec: ExperimentSpec, values: dict[str, float], laws: tuple[str, ...] | None = None) -> tuple:
    """``(cost, factors by (law, trajectory))`` of a candidate stand: the mean squared
    natural log of the factors; a failed run, or one with no metric, costs ``inf``."""
    from famsim.experiments.run import SEED_UNITS, outcome_of

    candidate = calibrated_stand(spec, values)
    logs, found = [], {}
    for law, trajectory in _calibration_runs(candidate):
        if laws is not None and law.name not in laws:
            continue
        outcome = outcome_of(candidate, law, trajectory, law.seed_units_gains, SEED_UNITS)
        if outcome.status != "success":
            return math.inf, {}
        ratio = factors(candidate, law.name, trajectory.name, outcome.metrics)
        found[(law.name, trajectory.name)] = ratio
        skipped = NOT_FITTED.get(spec.name, set())
        logs += [math.log(f) ** 2 for key, f in ratio.items() if (trajectory.name, key) not in skipped]
    return (sum(logs) / len(logs) if logs else math.inf), found


NOT_FITTED = {"ham-impedance": {("setpoint", "lag_s"), ("setpoint", "settling_time_s")}}
"""Metrics of a calibration table the fit leaves out, with the reason: the seed measures the
HAM's set-point lag and settling time "when the system powers on after 10 seconds" (7.2.1),
from the hydraulic supply's start, which no stand model here has (famsim's supply is at
pressure from the start). Fitting the valve to them would make the valve stand in for the
power unit's start-up; the report still shows their factors."""

CALIBRATION_LAWS = {"pam": ("smc",), "ham": ("lic",)}
"""The laws whose seed-units gains the fit runs: those with a reading the evidence supports.
The qSMC of table 7.1 and the SMIC of table 7.5 have none (their seed gains do not track under
any reading tried, on any candidate stand: the report gives their best factors), so fitting the
stand to them would fit the stand to a misreading of their gains."""


def calibrate(
    actuator: str, *, workers: int = 2, on_candidate: Callable[[dict, float], None] | None = None
) -> StandCalibration:
    """Fit ``actuator``'s stand over :data:`GRID` on its table (:data:`ACTUATORS`)."""
    from famsim.experiments.spec import load_experiment

    if actuator not in ACTUATORS:
        raise ConfigError(f"no calibration table for {actuator!r}; choose one of {', '.join(ACTUATORS)}")
    spec = load_experiment(ACTUATORS[actuator])
    laws = CALIBRATION_LAWS[actuator]
    candidates = [dict(zip(GRID, combo, strict=True)) for combo in itertools.product(*GRID.values())]

    def judged(values: dict) -> tuple[float, dict]:
        cost, _ = score(spec, values, laws)
        if on_candidate is not None:
            on_candidate(values, cost)
        return cost, values

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        results = list(pool.map(judged, candidates))
    cost, best = min(results, key=lambda item: item[0])
    runs = len(candidates) * sum(1 for law, _ in _calibration_runs(spec) if law.name in laws)
    return StandCalibration(
        actuator, best, spec.name, cost, runs, f"famsim calibrate {spec.name} --out calibration"
    )


def actuator_of(experiment: str) -> str:
    """The actuator whose stand ``experiment``'s table calibrates."""
    from famsim.experiments.spec import load_experiment

    for actuator, name in ACTUATORS.items():
        if name == experiment:
            return actuator
    spec = load_experiment(experiment)
    if spec.calibration:
        raise ConfigError(
            f"{experiment} is a held-out check of the {spec.calibration} stand, fitted on "
            f"{ACTUATORS[spec.calibration]}; calibrate that one"
        )
    raise ConfigError(
        f"{experiment} has no calibration table; calibrate one of {', '.join(ACTUATORS.values())}"
    )


def cmd_calibrate(args: argparse.Namespace) -> int:
    """``famsim calibrate EXPERIMENT --out DIR``: fit the stand, write DIR/stands.toml (the
    shipped file's form) and DIR/calibration.md (every candidate's cost)."""
    from famsim.files import atomic_write_text

    actuator = actuator_of(args.experiment)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[str] = []
    started = time.perf_counter()

    def seen(values: dict, cost: float) -> None:
        rows.append("| " + " | ".join(f"{values[k]:g}" for k in GRID) + f" | {cost:.4g} |")
        print(
            f"  {len(rows)}/{math.prod(len(v) for v in GRID.values())}: {values} cost {cost:.4g}", flush=True
        )

    result = calibrate(actuator, on_candidate=seen)
    elapsed = time.perf_counter() - started
    atomic_write_text(out / "stands.toml", result.to_toml())
    header = "| " + " | ".join(f"{k} [{UNITS[k]}]" if UNITS[k] else k for k in GRID) + " | cost |"
    text = "\n".join(
        [
            f"# Calibration of the {actuator} stand on {result.fitted_on}",
            "",
            f"Best: {result.values}, cost {result.cost:.4g} (mean squared log factor), "
            f"{result.runs} closed-loop runs in {elapsed:.0f} s.",
            "",
            header,
            "|" + "---|" * (len(GRID) + 1),
            *rows,
            "",
        ]
    )
    atomic_write_text(out / "calibration.md", text)
    print(
        f"wrote {out / 'stands.toml'} and {out / 'calibration.md'}; copy the [{actuator}] table into "
        f"{calibration_path()} to ship it"
    )
    return 0


def add_parser(commands) -> None:  # noqa: ANN001 - argparse's subparsers
    """The ``calibrate`` subcommand (registered by :mod:`famsim.cli`)."""
    parser = commands.add_parser(
        "calibrate", help="fit the simulated stand (valve capacity, lag, dead band) to the seed's table"
    )
    parser.add_argument("experiment", help=f"the table's experiment: {', '.join(ACTUATORS.values())}")
    parser.add_argument("--out", default="calibration", help="output folder (default: calibration)")
    parser.set_defaults(handler=cmd_calibrate)


CALIBRATED_EVALUATIONS = 12
"""Tuning runs per law on the calibrated stand, from the ideal stand's tuned gains: the
calibrated stand is a small change of the ideal one, and reproduce's budget is tens of
seconds (a short search, reported as such)."""


def run_calibrated(outcomes: list, out: Path | None = None, *, workers: int = 2) -> list[tuple]:
    """Each outcome's file again on its calibrated stand (files without ``stand.calibration``
    are skipped), its laws tuned there from the ideal stand's tuned gains: ``(ideal,
    calibrated)`` pairs; with ``out``, every calibrated run into ``out/calibrated.json``."""
    from famsim.experiments.report import results_document
    from famsim.experiments.run import run_experiment, warm_started, work_units
    from famsim.files import write_json
    from famsim.progress import Progress

    calibrations = load_calibrations()
    jobs = []
    for outcome in outcomes:
        spec = calibrated_spec(outcome.spec, calibrations)
        if spec is not None:
            jobs.append((outcome, warm_started(spec, outcome.tunings, CALIBRATED_EVALUATIONS)))
    pairs = []
    with Progress(sum(work_units(spec) for _, spec in jobs), "calibrated stand") as progress:
        for outcome, spec in jobs:
            calibrated = run_experiment(
                spec, workers=workers, on_progress=lambda count, what: progress.advance(what, count)
            )
            pairs.append((outcome, calibrated))
    if out is not None:
        write_json(Path(out) / "calibrated.json", results_document([c for _, c in pairs]))
    return pairs
