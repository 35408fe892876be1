"""Calibration of the simulated stand to the seed's reported results [reconstructed; issue 14].

The presets' valves and the stand's effects are reconstructions: the seed does not describe its
valves, supply or I/O, and its reported results are the only evidence about them. This module
uses that evidence openly: the *stand* (not the gains) is fitted to one table per actuator,
run with the seed's own gains read in the seed's units (:data:`famsim.experiments.run.SEED_UNITS`),
and the seed's other tables are then held-out checks, with the seed's gains and with gains tuned
on the calibrated stand. Gains are never fitted to the seed's numbers.

The calibrated stand is the ``realistic`` stand (:func:`famsim.stand.realistic_stand`: a 16-bit
DAC and ADCs, valve hysteresis, timing jitter, fill/vent asymmetry, supply droop, an orifice
valve's own critical pressure ratio, at typical datasheet values) with the reconstructed
parameters of :data:`FITTED` fitted (:data:`PARAMETERS`: the valve's capacity, lag and dead
band, its fill/vent asymmetry, the stand guide's friction and, for the hydraulic servo valve,
its laminar transition), at a controller latency of :data:`DELAY_KEY` samples (the experiment
file's, or one fixed per fit: ``famsim calibrate --delay``, scanned over whole samples since
the compass search moves real numbers).

The fit is a compass search (:func:`pattern_search`, at most :data:`MAX_EVALUATIONS`
candidate stands, every candidate a fixed number of closed-loop runs) from the realistic
stand, scored by the mean squared log-ratio of famsim's metrics to the seed's (a factor of 2
too high costs as much as one of 2 too low). Its result is shipped in
``famsim/experiments/data/calibration/stands.toml`` with the command that regenerates it, so
that ``famsim reproduce`` runs the calibrated stand without refitting it.
"""

from __future__ import annotations

import argparse
import dataclasses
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


@dataclass(frozen=True)
class FittedParameter:
    """One reconstructed stand parameter the fit moves: its unit (the stands file's), its
    bounds and the pattern search's first step (a factor when ``logarithmic``, else an
    increment). ``start`` ``None``: the experiment file's own value."""

    unit: str
    start: float | None
    low: float
    high: float
    step: float
    logarithmic: bool
    meaning: str


PARAMETERS: dict[str, FittedParameter] = {
    "valve_capacity": FittedParameter(
        "", 1.0, 0.4, 4.0, 1.5, True, "a factor on the preset valve's flow area (or linear flow gain)"
    ),
    "valve_bandwidth": FittedParameter("Hz", None, 20.0, 200.0, 1.6, True, "the valve's first-order lag"),
    "valve_dead_band": FittedParameter("V", 0.2, 0.0, 0.6, 0.1, False, "the half-width of its dead band"),
    "flow_asymmetry": FittedParameter(
        "", 0.1, -0.4, 0.4, 0.1, False, "filling x (1 + a), venting x (1 - a) (datasheets: within 10-20 %)"
    ),
    "valve_laminar_drop": FittedParameter(
        "Pa",
        None,
        5e4,
        1e6,
        2.0,
        True,
        "the servo valve's laminar transition: below it the flow is linear in the pressure drop",
    ),
    "valve_hysteresis": FittedParameter(
        "V", 0.1, 0.0, 0.3, 0.1, False, "the width of its hysteresis (a play on the command)"
    ),
    "guide_friction": FittedParameter(
        "N",
        0.0,
        0.0,
        20.0,
        4.0,
        False,
        "the guide's and seals' kinetic friction F_c (breakaway 1.3 F_c, Stribeck 2 mm/s)",
    ),
}
"""Every parameter a calibration can fit [reconstructed: the seed describes none of them].
The starts are the realistic stand's (:func:`famsim.stand.realistic_stand`), the bounds a
valve's datasheet ranges: capacity half the preset's valve to 4 times it, a corner frequency
of 20-200 Hz (proportional to servo valves), a dead band up to 6 % of 10 V, an asymmetry of
either sign up to 40 %, a laminar transition of 0.05-1 MPa (the HAM preset's 1 MPa is a
numerical choice, 14 % of its 7 MPa supply, that keeps the right-hand side Lipschitz), a
hysteresis up to 3 % of 10 V (servo and proportional valves quote 0.3-3 %), a guide friction
of 0-20 N (a slide with rod seals: 1-10 N typical)."""

GUIDE_BREAKAWAY_RATIO = 1.3
"""``F_s / F_c`` of a fitted guide friction [reconstructed: lubricated slides and seals show
1.2-1.5; the seed gives none], so that the fit moves one friction number, not three."""

GUIDE_STRIBECK_VELOCITY = 2e-3
"""[m/s] the fitted guide friction's Stribeck velocity (lubricated contacts: 1-10 mm/s)."""


def stick_velocity_for(breakaway: float, moving_mass: float, integrator_step: float) -> float:
    """[m/s] the guide friction's smoothing ``v_e`` that the fixed-step integrator resolves:
    the friction's slope at rest, ``F_s / v_e`` over the mass, times the step is 1
    (RK4 is stable to about 2.8), ``v_e = F_s dt / M``."""
    return breakaway * integrator_step / moving_mass


FITTED: dict[str, tuple[str, ...]] = {
    "pam": ("valve_capacity", "valve_bandwidth", "valve_dead_band", "flow_asymmetry", "guide_friction"),
    "ham": (
        "valve_capacity",
        "valve_bandwidth",
        "valve_dead_band",
        "flow_asymmetry",
        "valve_laminar_drop",
        "guide_friction",
    ),
}
"""The parameters each actuator's fit moves (the laminar transition belongs to the hydraulic
servo valve only)."""

MAX_EVALUATIONS = 60
"""Candidate stands a fit may judge (each a closed-loop run per (law, trajectory) of its
table): a compass search with few evaluations, where the former grid judged 30 fixed
candidates of three parameters."""

DELAY_KEY = "delay_samples"
"""The calibrated stand's controller latency [samples] (:class:`famsim.signal.SensorSettings`'
``delay_samples``): a whole number, so no compass-search parameter; a fit holds it fixed
(:func:`calibrate`'s ``delay``) and a scan (:func:`calibrate_delays`) fits the others at each
value [reconstructed: the seed gives its loop's rate, 1 kHz, not its latency]."""

DELAY_SCAN = (1, 2, 3, 4, 5, 6)
"""The latencies ``famsim calibrate --delay scan`` fits at [samples]: 1-6 ms at 1 kHz, a
PC/DAQ loop's one sample to a slow one's several."""

UNITS = {key: parameter.unit for key, parameter in PARAMETERS.items()} | {DELAY_KEY: ""}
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
            if key == DELAY_KEY:
                lines.append(f"{key} = {int(value)}")
            else:
                lines.append(f'{key} = "{value:.6g} {unit}"' if unit else f"{key} = {value:.6g}")
        lines += [f"cost = {self.cost:.6g}", f"runs = {self.runs}", f'command = "{self.command}"']
        return "\n".join(lines) + "\n"


def load_calibrations(path: Path | None = None) -> dict[str, StandCalibration]:
    """The calibrations of a stands file (default the shipped one), by actuator: the fitted
    values it gives (keys of :data:`PARAMETERS`; another key is refused)."""
    from famsim.config import to_si

    path = calibration_path() if path is None else path
    document = tomllib.loads(path.read_text(encoding="utf-8"))
    found = {}
    for actuator, table in document.items():
        values = {}
        for key, raw in table.items():
            if key in ("fitted_on", "cost", "runs", "command"):
                continue
            if key not in UNITS:
                raise ConfigError(
                    f"{path}: `{actuator}.{key}` is no calibrated stand parameter; "
                    f"choose from {', '.join(UNITS)}"
                )
            unit = UNITS[key]
            if key == DELAY_KEY:
                try:
                    from famsim.signal import check_delay_samples

                    check_delay_samples(raw, f"{path}: `{actuator}.{key}`")
                except ValueError as error:
                    raise ConfigError(str(error)) from None
                values[key] = int(raw)
                continue
            values[key] = to_si(raw, unit, f"{actuator}.{key}", f'"1 {unit}"') if unit else float(raw)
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
    """``spec`` on the realistic stand with the fitted ``values`` (keys of
    :data:`PARAMETERS` and :data:`DELAY_KEY`; a key it lacks keeps the realistic stand's
    value, the latency the file's)."""
    from famsim.stand import StandSettings, realistic_stand

    plant, sensors = realistic_stand(spec.plant, spec.sensors)  # first: a fitted 0 stays 0
    capacity = values.get("valve_capacity", 1.0)
    valve = dataclasses.replace(
        plant.valve,
        max_area=plant.valve.max_area * capacity,
        flow_gain=plant.valve.flow_gain * capacity,
        bandwidth=values.get("valve_bandwidth", plant.valve.bandwidth),
        flow_asymmetry=values.get("flow_asymmetry", plant.valve.flow_asymmetry),
        laminar_pressure_drop=values.get("valve_laminar_drop", plant.valve.laminar_pressure_drop),
    )
    plant = plant.replace(valve=valve)
    friction = values.get("guide_friction", 0.0)
    if friction > 0.0:
        breakaway = GUIDE_BREAKAWAY_RATIO * friction
        load = dataclasses.replace(
            plant.load,
            guide_friction=friction,
            guide_breakaway=breakaway,
            stribeck_velocity=GUIDE_STRIBECK_VELOCITY,
            stick_velocity=stick_velocity_for(breakaway, plant.load.moving_mass, spec.integrator_step),
        )
        plant = plant.replace(load=load)
    sensors = dataclasses.replace(
        sensors,
        valve_dead_band=values.get("valve_dead_band", sensors.valve_dead_band),
        valve_hysteresis=values.get("valve_hysteresis", sensors.valve_hysteresis),
        delay_samples=int(values.get(DELAY_KEY, sensors.delay_samples)),
    )
    stand = StandSettings(
        plant, sensors, spec.sample_period, spec.integrator_step, spec.method, spec.noise_seed
    )
    return dataclasses.replace(spec, plant=plant, stand=stand)


def starting_values(spec: ExperimentSpec, keys: tuple[str, ...]) -> dict[str, float]:
    """The realistic stand's values of the fitted ``keys`` for ``spec`` (the search's start)."""
    plant = spec.plant
    own = {
        "valve_bandwidth": plant.valve.bandwidth,
        "valve_laminar_drop": plant.valve.laminar_pressure_drop,
    }  # the other parameters start at their PARAMETERS start
    values = {}
    for key in keys:
        parameter = PARAMETERS[key]
        start = parameter.start if parameter.start is not None else own[key]
        values[key] = min(max(start, parameter.low), parameter.high)
    return values


def pattern_search(
    cost: Callable[[dict[str, float]], float],
    start: dict[str, float],
    *,
    max_evaluations: int = MAX_EVALUATIONS,
    shrink_limit: int = 2,
) -> tuple[dict[str, float], float, int]:
    """A compass search within :data:`PARAMETERS`' bounds: ``(best values, its cost,
    evaluations)``.

    From ``start``, each parameter in turn is moved one step up, then down (a factor for a
    logarithmic one, an increment otherwise, clipped to its bounds); the first move that
    lowers the cost is kept. After a sweep with no improvement every step shrinks (a factor's
    square root, half an increment), at most ``shrink_limit`` times. Deterministic; stops
    after ``max_evaluations`` (the start included)."""
    current = dict(start)
    best = cost(current)
    evaluations = 1
    steps = {key: PARAMETERS[key].step for key in current}
    shrinks = 0
    while evaluations < max_evaluations:
        improved = False
        for key in current:
            parameter = PARAMETERS[key]
            for direction in (1.0, -1.0):
                if parameter.logarithmic:
                    moved = current[key] * steps[key] ** direction
                else:
                    moved = current[key] + direction * steps[key]
                moved = min(max(moved, parameter.low), parameter.high)
                if moved == current[key] or evaluations >= max_evaluations:
                    continue
                trial = {**current, key: moved}
                trial_cost = cost(trial)
                evaluations += 1
                if trial_cost < best:
                    current, best, improved = trial, trial_cost, True
                    break
        if not improved:
            if shrinks >= shrink_limit:
                break
            shrinks += 1
            steps = {
                key: math.sqrt(step) if PARAMETERS[key].logarithmic else step / 2.0
                for key, step in steps.items()
            }
    return current, best, evaluations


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


def score(
    spec: ExperimentSpec,
    values: dict[str, float],
    laws: tuple[str, ...] | None = None,
    *,
    workers: int = 1,
) -> tuple:
    """``(cost, factors by (law, trajectory))`` of a candidate stand: the mean squared
    natural log of the factors; a failed run, or one with no metric, costs ``inf``."""
    from famsim.experiments.run import SEED_UNITS, outcome_of

    candidate = calibrated_stand(spec, values)
    jobs = [
        (law, trajectory)
        for law, trajectory in _calibration_runs(candidate)
        if laws is None or law.name in laws
    ]

    def run(job: tuple) -> object:
        law, trajectory = job
        return outcome_of(candidate, law, trajectory, law.seed_units_gains, SEED_UNITS)

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        outcomes = list(pool.map(run, jobs))
    logs, found = [], {}
    skipped = NOT_FITTED.get(spec.name, set())
    for (law, trajectory), outcome in zip(jobs, outcomes, strict=True):
        if outcome.status != "success":
            return math.inf, {}
        ratio = factors(candidate, law.name, trajectory.name, outcome.metrics)
        found[(law.name, trajectory.name)] = ratio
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
    actuator: str,
    *,
    workers: int = 2,
    on_candidate: Callable[[dict, float], None] | None = None,
    keys: tuple[str, ...] | None = None,
    max_evaluations: int = MAX_EVALUATIONS,
    delay: int | None = None,
    start: dict[str, float] | None = None,
) -> StandCalibration:
    """Fit ``actuator``'s stand (``keys``, default :data:`FITTED`) on its table
    (:data:`ACTUATORS`) by :func:`pattern_search` with at most ``max_evaluations``
    candidates; ``workers`` threads run each candidate's closed-loop runs. ``delay``
    [samples] holds the controller latency there (``None``: the file's, not written in the
    result); ``start`` overrides the realistic stand's starting values of some keys."""
    from famsim.experiments.spec import load_experiment

    if actuator not in ACTUATORS:
        raise ConfigError(f"no calibration table for {actuator!r}; choose one of {', '.join(ACTUATORS)}")
    spec = load_experiment(ACTUATORS[actuator])
    laws = CALIBRATION_LAWS[actuator]
    held = {} if delay is None else {DELAY_KEY: int(delay)}

    def judged(values: dict) -> float:
        cost, _ = score(spec, {**values, **held}, laws, workers=workers)
        if on_candidate is not None:
            on_candidate({**values, **held}, cost)
        return cost

    keys = FITTED[actuator] if keys is None else keys
    first = starting_values(spec, keys)
    first.update({k: v for k, v in (start or {}).items() if k in first})
    best, cost, evaluations = pattern_search(judged, first, max_evaluations=max_evaluations)
    runs = evaluations * sum(1 for law, _ in _calibration_runs(spec) if law.name in laws)
    option = "" if delay is None else f" --delay {int(delay)}"
    return StandCalibration(
        actuator,
        {**best, **held},
        spec.name,
        cost,
        runs,
        f"famsim calibrate {spec.name}{option} --out calibration",
    )


def calibrate_delays(
    actuator: str, delays: tuple[int, ...] = DELAY_SCAN, **options
) -> list[StandCalibration]:
    """:func:`calibrate` at each latency of ``delays`` [samples], every other fitted
    parameter re-fitted from the realistic stand at each: the fits in ``delays``' order (the
    table's cost against the latency; the best is the lowest cost)."""
    return [calibrate(actuator, delay=delay, **options) for delay in delays]


def parse_delays(text: str) -> tuple[int, ...]:
    """``--delay``'s value: one latency ``N``, a list ``1,3``, a range ``1-6`` or ``scan``
    (:data:`DELAY_SCAN`) [samples]; a bad one is refused in one line."""
    from famsim.signal import MAX_DELAY_SAMPLES

    if text.strip() == "scan":
        return DELAY_SCAN
    found: list[int] = []
    try:
        for part in text.split(","):
            low, _, high = part.strip().partition("-")
            first, last = int(low), int(high) if high else int(low)
            found += list(range(first, last + 1))
    except ValueError:
        found = []
    if not found or any(not 0 <= n <= MAX_DELAY_SAMPLES for n in found):
        raise ConfigError(
            f"--delay ({text!r}) must be whole samples from 0 to {MAX_DELAY_SAMPLES}: N, a list "
            "like 1,3, a range like 1-6, or scan"
        )
    return tuple(dict.fromkeys(found))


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
    delays = None if args.delay is None else parse_delays(args.delay)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[str] = []
    keys = FITTED[actuator] + (() if delays is None else (DELAY_KEY,))
    started = time.perf_counter()

    def seen(values: dict, cost: float) -> None:
        rows.append("| " + " | ".join(f"{values[k]:.4g}" for k in keys) + f" | {cost:.4g} |")
        print(f"  {len(rows)}: {values} cost {cost:.4g}", flush=True)

    if delays is None:
        fits = [calibrate(actuator, on_candidate=seen)]
    else:
        fits = calibrate_delays(actuator, delays, on_candidate=seen)
    result = min(fits, key=lambda fit: fit.cost)
    elapsed = time.perf_counter() - started
    atomic_write_text(out / "stands.toml", result.to_toml())
    header = "| " + " | ".join(f"{k} [{UNITS[k]}]" if UNITS[k] else k for k in keys) + " | cost |"
    text = "\n".join(
        [
            f"# Calibration of the {actuator} stand on {result.fitted_on}",
            "",
            f"Best: {result.values}, cost {result.cost:.4g} (mean squared log factor), "
            f"{sum(f.runs for f in fits)} closed-loop runs in {elapsed:.0f} s (a compass search: the "
            "candidates in the order judged).",
            "",
            *(
                [
                    "Cost against the controller latency (every other parameter re-fitted at each):",
                    "",
                    "| delay_samples | cost | " + " | ".join(FITTED[actuator]) + " |",
                    "|---|---|" + "---|" * len(FITTED[actuator]),
                    *(
                        f"| {int(f.values[DELAY_KEY])} | {f.cost:.4g} | "
                        + " | ".join(f"{f.values[k]:.4g}" for k in FITTED[actuator])
                        + " |"
                        for f in fits
                    ),
                    "",
                ]
                if delays is not None
                else []
            ),
            header,
            "|" + "---|" * (len(keys) + 1),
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
        "calibrate",
        help="fit the simulated stand (valve capacity, lag, dead band, asymmetry) to the seed's table",
    )
    parser.add_argument("experiment", help=f"the table's experiment: {', '.join(ACTUATORS.values())}")
    parser.add_argument("--out", default="calibration", help="output folder (default: calibration)")
    parser.add_argument(
        "--delay",
        default=None,
        help="the controller latency in samples to fit at: N, a list 1,3, a range 1-6 or scan "
        "(1-6; each re-fits the rest, the lowest cost is written); default the file's",
    )
    parser.set_defaults(handler=cmd_calibrate)


CALIBRATED_EVALUATIONS = 40
"""Tuning runs per law on the calibrated stand, from the ideal stand's tuned gains (a short
search, reported as such). 12 until the guide friction: with it, a 12-run search leaves the
PAM's PISMC where it stopped (x1-6 of the seed's maximum errors, steady-state bands x29-32, a
limit cycle at rest), a 40-run one reaches x0.6-2.5 and bands x3.7-4.5 (docs/calibration.md
section 4): the tuned numbers must be the tuning's, not the budget's."""


def calibrated_run_spec(outcome, calibrations: dict[str, StandCalibration] | None = None):  # noqa: ANN001, ANN201
    """``outcome``'s file on its calibrated stand, its laws warm-started from ``outcome``'s
    tunings (:data:`CALIBRATED_EVALUATIONS` runs each), or ``None`` when the file names no
    calibrated stand: what :func:`run_calibrated` runs for it."""
    from famsim.experiments.run import warm_started

    spec = calibrated_spec(outcome.spec, calibrations)
    return None if spec is None else warm_started(spec, outcome.tunings, CALIBRATED_EVALUATIONS)


def run_calibrated_one(
    outcome,  # noqa: ANN001 - an ExperimentOutcome on the ideal stand
    calibrations: dict[str, StandCalibration] | None = None,
    *,
    workers: int = 2,
    on_progress: Callable[[int, str], None] | None = None,
):  # noqa: ANN201 - an ExperimentOutcome or None
    """One experiment of :func:`run_calibrated`: ``outcome``'s file on its calibrated stand,
    its laws tuned there from ``outcome``'s tuned gains (the calibrated outcome), or ``None``
    when the file names no calibrated stand. It needs nothing but ``outcome`` (its spec and
    tunings), so a reproduction runs it as soon as that experiment is done."""
    from famsim.experiments.run import run_experiment

    spec = calibrated_run_spec(outcome, calibrations)
    if spec is None:
        return None
    return run_experiment(spec, workers=workers, on_progress=on_progress)


def write_calibrated(pairs: list[tuple], out: Path) -> None:
    """``out/calibrated.json``: every calibrated run of ``pairs`` (``(ideal, calibrated)``), in order."""
    from famsim.experiments.report import results_document
    from famsim.files import write_json

    write_json(Path(out) / "calibrated.json", results_document([c for _, c in pairs]))


def run_calibrated(outcomes: list, out: Path | None = None, *, workers: int = 2) -> list[tuple]:
    """Each outcome's file again on its calibrated stand (files without ``stand.calibration``
    are skipped), its laws tuned there from the ideal stand's tuned gains: ``(ideal,
    calibrated)`` pairs; with ``out``, every calibrated run into ``out/calibrated.json``
    (:func:`write_calibrated`). One experiment at a time (:func:`run_calibrated_one`)."""
    from famsim.experiments.run import work_units
    from famsim.progress import Progress

    calibrations = load_calibrations()
    jobs = [(outcome, calibrated_run_spec(outcome, calibrations)) for outcome in outcomes]
    jobs = [(outcome, spec) for outcome, spec in jobs if spec is not None]
    pairs = []
    with Progress(sum(work_units(spec) for _, spec in jobs), "calibrated stand") as progress:
        for outcome, _ in jobs:
            calibrated = run_calibrated_one(
                outcome,
                calibrations,
                workers=workers,
                on_progress=lambda count, what: progress.advance(what, count),
            )
            pairs.append((outcome, calibrated))
    if out is not None:
        write_calibrated(pairs, out)
    return pairs
