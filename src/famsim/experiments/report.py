"""What an experiment run writes: results.json, time series, figures in the seed's style,
and the Markdown section that puts famsim's numbers beside the seed's.

Layout under the output folder::

    results.json                      one object per run (experiment, law, trajectory, gains,
                                      status, metrics in SI, message, gain values)
    experiments/<name>/experiment.json  the file as read, the tuning, the resolved plant
    experiments/<name>/runs/<law>_<trajectory>_<gains>.csv   time series at the sample rate
    experiments/<name>/<trajectory>_<gains>.png               desired and actual, error below
    experiments/<name>/pushes_<gains>_stiffness.png           force against displacement
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from famsim.csvtext import table_text
from famsim.experiments.run import SEED, TUNED, ExperimentOutcome, RunOutcome, command_limit
from famsim.experiments.spec import METRIC_UNITS, Claim, ExperimentSpec
from famsim.experiments.tuning import LIMITS
from famsim.files import atomic_write_text, column_name, write_json
from famsim.metrics import VALVE_DEADBAND_SHARE, percent_improvement

_SCALE = {
    "m": (1e3, "mm"),
    "s": (1.0, "s"),
    "N/m": (1.0, "N/m"),
    "": (100.0, "%"),
    "1/s": (1.0, "1/s"),
    "V/s": (1.0, "V/s"),
}
_LABELS = {
    "saturated_fraction": "saturated",
    "sign_changes_per_s": "valve reversals",
    "command_variation_V_per_s": "command variation",
    "command_hf_fraction": "power above the valve bandwidth",
    "command_hf_rms_fraction": "RMS above the valve bandwidth",
}


def _value(metric: str, value: float | None) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    scale, _ = _SCALE[METRIC_UNITS[metric]]
    return f"{value * scale:.4g}"


def _metric_label(metric: str) -> str:
    if metric in _LABELS:
        return f"{_LABELS[metric]} [{_SCALE[METRIC_UNITS[metric]][1]}]"
    name = metric.rsplit("_", 1)[0] if metric.endswith(("_m", "_s")) else metric.replace("_n_per_m", "")
    return f"{name.replace('_', ' ')} [{_SCALE[METRIC_UNITS[metric]][1]}]"


# ---- files -----------------------------------------------------------------------------------------
def write_time_series(path: Path, outcome: RunOutcome) -> None:
    """The run's record at the sample rate, one row per sample."""
    result = outcome.result
    if result is None:
        return
    columns = {
        column_name("time", "s"): result.time,
        column_name("desired", "m"): result.desired,
        column_name("contraction", "m"): result.contraction,
        column_name("error", "m"): result.error,
        column_name("command", "V"): result.command,
        column_name("pressure", "Pa"): result.pressure,
        column_name("tension", "N"): result.tension,
        column_name("surface", "law unit"): result.surface,
    }
    # the text np.savetxt(fmt="%.10g", delimiter=",") writes, by a compiled loop (famsim.csvtext)
    body = table_text(np.column_stack(list(columns.values())), 10)
    atomic_write_text(path, ",".join(columns) + "\n" + body)


def write_experiment_files(outcome: ExperimentOutcome, folder: Path, *, figures: bool = True) -> None:
    """Everything of one experiment under ``folder`` (see the module docstring)."""
    spec = outcome.spec
    folder = Path(folder)
    write_json(
        folder / "experiment.json",
        {
            "name": spec.name,
            "source": spec.source,
            "document": spec.document,
            "plant": spec.plant.to_dict(),
            "model": spec.model.to_dict() if spec.model is not None else None,
            "tuning": {
                name: {
                    "gains": t.gains.to_dict(),
                    "objective_rms_error_m": t.objective,
                    "within_command_limits": t.within_limits,
                    "over_limits_because": t.reason,
                    "evaluations": t.evaluations,
                    "verification_runs": t.verifications,
                    "tuned_on": spec.tune_on,
                    "command_limits": dataclasses.asdict(LIMITS),
                    "history": [step.to_dict() for step in t.history],
                }
                for name, t in outcome.tunings.items()
            },
            "elapsed_s": outcome.elapsed,
        },
    )
    for run in outcome.runs:
        write_time_series(folder / "runs" / f"{run.law}_{run.trajectory}_{run.gains_kind}.csv", run)
    if figures:
        from famsim.plot import stiffness_figure, tracking_figure

        for trajectory in spec.trajectories:
            for kind in (SEED, TUNED):
                runs = [r for r in outcome.runs if r.trajectory == trajectory.name and r.gains_kind == kind]
                if not runs:
                    continue
                title = f"{spec.title}\n{trajectory.label}, {kind} gains"
                tracking_figure(
                    [(r.law, r.result, r.message) for r in runs],
                    title,
                    folder / f"{trajectory.name}_{kind}.png",
                    command_limit=max(command_limit(spec, r.gains) for r in runs),
                    valve_bandwidth=spec.valve_bandwidth,
                )
                if trajectory.pushes is not None:
                    stiffness_figure(
                        [(r.law, r.result, r.gains.virtual_stiffness) for r in runs],
                        title,
                        folder / f"{trajectory.name}_{kind}_stiffness.png",
                    )


def results_document(outcomes: list[ExperimentOutcome]) -> list[dict]:
    """results.json: one object per run, in file order."""
    return [run.to_dict() for outcome in outcomes for run in outcome.runs]


# ---- the report section ------------------------------------------------------------------------------
def tracking_verdict(spec: ExperimentSpec, run: RunOutcome) -> str:
    """Whether a run "tracks": its error once settled (the steady-state band where the
    reference rests, else the maximum error) within 10% of what the reference spans; for a
    run with pushes, whether its apparent stiffness is within 50% of the desired one."""
    trajectory = spec.trajectory(run.trajectory)
    if run.status != "success":
        return f"**fails** ({run.message})"
    if trajectory.pushes is not None:
        stiffness = run.metrics.get("apparent_stiffness_n_per_m")
        wanted = run.gains.virtual_stiffness
        if stiffness is None or not math.isfinite(wanted):
            return "completes"
        verdict = (
            "holds its stiffness"
            if abs(stiffness - wanted) <= 0.5 * wanted
            else "does not hold its stiffness"
        )
        return f"{verdict} ({stiffness:.4g} N/m against {wanted:.4g} N/m)"
    positions = trajectory.trajectory.evaluate(np.linspace(0, trajectory.trajectory.duration, 400)).position
    span = max(float(np.ptp(positions)), 1e-3)
    settled = run.metrics.get("steady_state_band_m")
    error = settled if settled is not None else run.metrics.get("max_abs_error_m") or 0.0
    what = "settled error" if settled is not None else "max |e|"
    verdict = "stable and tracking" if error < 0.1 * span else "stays bounded but does not track"
    return f"{verdict} ({what} {error * 1e3:.3g} mm over a {span * 1e3:.3g} mm span)"


def _seed_gain_verdict(outcome: ExperimentOutcome, law: str) -> str:
    runs = [r for r in outcome.runs if r.law == law and r.gains_kind == SEED]
    return "; ".join(f"{run.trajectory}: {tracking_verdict(outcome.spec, run)}" for run in runs)


def claim_verdict(outcome: ExperimentOutcome, claim: Claim, gains_kind: str = TUNED) -> tuple[str, str]:
    """``(verdict, evidence)``: verdict is "holds", "does not hold" or "cannot be judged"."""
    evidence: list[str] = []
    holds = True
    for trajectory in claim.trajectories:
        if claim.kind == "lower":
            ours = outcome.run(claim.law, trajectory, gains_kind)
            theirs = outcome.run(claim.than, trajectory, gains_kind)
            a = ours.metrics.get(claim.metric) if ours and ours.status == "success" else None
            b = theirs.metrics.get(claim.metric) if theirs and theirs.status == "success" else None
            if a is None or b is None:
                return "cannot be judged", f"{trajectory}: a run failed or lacks {claim.metric}"
            a, b = abs(a), abs(b)  # signed errors (mean, steady state) compare by size
            holds &= a < b
            change = f", {percent_improvement(b, a):+.0f}%" if b != 0.0 else ""
            evidence.append(f"{trajectory}: {_value(claim.metric, a)} vs {_value(claim.metric, b)}{change}")
        else:
            for law in claim.laws:
                run = outcome.run(law, trajectory, gains_kind)
                value = run.metrics.get(claim.metric) if run and run.status == "success" else None
                if value is None:
                    return "cannot be judged", f"{law} on {trajectory}: failed or lacks {claim.metric}"
                value = abs(value)
                holds &= value <= claim.value
                evidence.append(f"{law} on {trajectory}: {_value(claim.metric, value)}")
    return ("holds" if holds else "does not hold"), f"{_metric_label(claim.metric)}: " + "; ".join(evidence)


def _gains_text(gains: dict) -> str:
    skip = {"reaching", "max_command", "q", "ki", "kd", "desired_force"}
    parts = [f"{k} {v:.4g}" for k, v in gains.items() if k not in skip and isinstance(v, float)]
    for key in ("q", "ki", "kd"):
        if key in gains and gains[key] not in (0.0, 1.0):
            parts.append(f"{key} {gains[key]:.4g}")
    reaching = f" ({gains.get('reaching', 'proportional')} reaching)" if "eta" in gains else ""
    return ", ".join(parts) + reaching


def render_section(outcome: ExperimentOutcome, figure_folder: str) -> list[str]:
    """Markdown lines of one experiment; figures referenced under ``figure_folder``."""
    spec = outcome.spec
    lines = [f"## {spec.title}", ""]
    if spec.seed_tables:
        lines += [f"Seed tables {', '.join(spec.seed_tables)}. {spec.description}", ""]
    else:  # famsim's own experiment (pam-impedance, the seed's future work): no table to cite
        lines += [spec.description, ""]
    lines += [_stand_text(spec), ""]
    lines += [
        "### Gains",
        "",
        "Seed gains converted to SI as the file notes; tuned gains from famsim's automated tuning "
        f"(the seed's one-gain-at-a-time procedure as a coordinate search, RMS error on `{spec.tune_on}`).",
        "",
        "| law | gains | values (SI) | note |",
        "|---|---|---|---|",
    ]
    for law in spec.laws:
        if law.seed_gains is not None:
            lines.append(
                f"| {law.name} | seed | {_gains_text(law.seed_gains.to_dict())} | {law.seed_gain_notes} |"
            )
        tuning = outcome.tunings[law.name]
        lines.append(
            f"| {law.name} | tuned | {_gains_text(tuning.gains.to_dict())} | {tuning.evaluations} runs, "
            f"RMS {tuning.objective * 1e3:.4g} mm on {spec.tune_on} |"
        )
    lines += ["", "### The seed's gains on the simulated stand", ""]
    for law in spec.laws:
        if law.seed_gains is None:
            lines.append(f"- {law.label}: the seed gives no gains (famsim's extension).")
        else:
            lines.append(f"- {law.label}: {_seed_gain_verdict(outcome, law.name)}.")
    if spec.reported:
        lines += [
            "",
            "### famsim beside the seed",
            "",
            "| trajectory | law | metric | seed | famsim, seed gains | famsim, tuned gains |",
            "|---|---|---|---|---|---|",
        ]
        for item in spec.reported:
            for metric, value in item.metrics.items():
                cells = []
                for kind in (SEED, TUNED):
                    run = outcome.run(item.law, item.trajectory, kind)
                    if run is None:
                        cells.append("–")
                    elif run.status != "success":
                        cells.append(run.status)
                    else:
                        cells.append(_value(metric, run.metrics.get(metric)))
                lines.append(
                    f"| {item.trajectory} | {item.law} | {_metric_label(metric)} | {_value(metric, value)} | "
                    f"{cells[0]} | {cells[1]} |"
                )
        lines += _misses(outcome)
    lines += _activity_section(outcome)
    if spec.claims:
        lines += [
            "",
            "### The seed's claims, judged on famsim's stand (tuned gains)",
            "",
            "A comparison gives the claimed law's value, the other law's, and the improvement in percent "
            "(positive when the claimed law is better).",
            "",
        ]
        for claim in spec.claims:
            verdict, evidence = claim_verdict(outcome, claim)
            lines.append(f'- "{claim.text}" **{verdict}**: {evidence}.')
    lines += [
        "",
        "### All runs",
        "",
        "| trajectory | law | gains | status | max abs error [mm] | RMS error [mm] | mean error [mm] | "
        "steady state [mm] | settling [s] | lag [s] | powered max [mm] | unpowered max [mm] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for run in outcome.runs:
        m = run.metrics
        cells = [
            _value(k, m.get(k))
            for k in (
                "max_abs_error_m",
                "rms_error_m",
                "mean_error_m",
                "steady_state_error_m",
                "settling_time_s",
                "lag_s",
                "powered_max_error_m",
                "unpowered_max_error_m",
            )
        ]
        lines.append(
            f"| {run.trajectory} | {run.law} | {run.gains_kind} | {run.status} | " + " | ".join(cells) + " |"
        )
    failures = [r for r in outcome.runs if r.status != "success"]
    if failures:
        lines += ["", "Failed runs:", ""] + [
            f"- {r.law} on {r.trajectory} ({r.gains_kind} gains): {r.message}" for r in failures
        ]
    pushes = [r for r in outcome.runs if "apparent_stiffness_n_per_m" in r.metrics]
    if pushes:
        lines += [
            "",
            "Apparent stiffness under the pushes (load-cell tension against lengthening, least squares):",
            "",
        ]
        for run in pushes:
            lines.append(
                f"- {run.law} ({run.gains_kind} gains): {run.metrics['apparent_stiffness_n_per_m']:.4g} N/m "
                f"against the desired Ke = {run.gains.virtual_stiffness:.4g} N/m"
            )
    lines += ["", "### Figures", ""]
    for trajectory in spec.trajectories:
        for kind in (SEED, TUNED):
            if any(r.trajectory == trajectory.name and r.gains_kind == kind for r in outcome.runs):
                lines.append(
                    f"![{trajectory.label}, {kind} gains]({figure_folder}/{trajectory.name}_{kind}.png)"
                )
                if trajectory.pushes is not None:
                    lines.append(
                        f"![stiffness, {kind} gains]({figure_folder}/{trajectory.name}_{kind}_stiffness.png)"
                    )
    lines.append("")
    return lines


_ACTIVITY = (
    "saturated_fraction",
    "sign_changes_per_s",
    "command_variation_V_per_s",
    "command_hf_fraction",
    "command_hf_rms_fraction",
)


def _activity_section(outcome: ExperimentOutcome) -> list[str]:
    """The command each tuned law asks of the valve, beside the errors it buys."""
    spec = outcome.spec
    lines = [
        "",
        "### What the valve is asked to do",
        "",
        f"The tuning rule: a gain set whose command, on `{spec.tune_on}` or on any other trajectory that does not "
        f"demand saturation, is at the command limit in more than {LIMITS.max_saturated_fraction:.0%} of its "
        f"samples, reverses the valve more than {LIMITS.max_sign_changes_per_s:g} times a second (the valve's "
        f"spool, following the command as a first-order lag at the valve bandwidth, crossing its dead band of "
        f"±{VALVE_DEADBAND_SHARE:.0%} of the limit from one side to the other), or has an RMS above the valve "
        f"bandwidth of more than {LIMITS.max_hf_rms_fraction:.0%} of the limit (content the valve cannot follow, "
        "larger than its dead band) is rejected, whatever its error; among the sets within these limits the "
        "lowest RMS error wins. Dither inside the dead band, a well-tuned law's answer to sensor noise at rest, "
        "never switches the valve from fill to vent, and is allowed.",
        "",
        "Each law with the seed's gains (where the seed gives them) and with the tuned ones.",
        "",
        "| law | gains | trajectory | demands saturation | saturated [%] | valve reversals [1/s] | "
        "command variation [V/s] | "
        "power above the valve bandwidth [%] | RMS above the valve bandwidth [% of limit] | RMS error [mm] | "
        "max abs error [mm] | within the limits |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    order = {law.name: index for index, law in enumerate(spec.laws)}
    for run in sorted(outcome.runs, key=lambda r: (order.get(r.law, 0), r.gains_kind != SEED)):
        trajectory = spec.trajectory(run.trajectory)
        m = run.metrics
        if run.status != "success" or "saturated_fraction" not in m:
            lines.append(
                f"| {run.law} | {run.gains_kind} | {run.trajectory} | – | {run.status} | | | | | | | |"
            )
            continue
        excess, _ = LIMITS.violations(m)
        within = "yes" if excess == 0.0 else ("no (demanded)" if trajectory.demands_saturation else "**no**")
        cells = [_value(k, m.get(k)) for k in _ACTIVITY + ("rms_error_m", "max_abs_error_m")]
        lines.append(
            f"| {run.law} | {run.gains_kind} | {run.trajectory} | "
            f"{'yes' if trajectory.demands_saturation else 'no'} | " + " | ".join(cells) + f" | {within} |"
        )
    for name, tuning in outcome.tunings.items():
        if not tuning.within_limits:
            lines.append(f"\n- {name}: the tuning found no gain set within the limits ({tuning.reason}).")
    for name, tuning in outcome.tunings.items():
        over = [
            step.evaluation
            for step in tuning.history
            if step.evaluation.reason
            and math.isfinite(step.evaluation.rms_error_m)
            and not step.evaluation.abandoned  # its RMS error only a lower bound
        ]
        best_over = min(over, key=lambda e: e.rms_error_m, default=None)
        if best_over is not None and best_over.rms_error_m < tuning.objective:
            lines.append(
                f"- {name}: the limits cost {tuning.objective / best_over.rms_error_m:.3g}x in RMS error on "
                f"`{spec.tune_on}`: {tuning.objective * 1e3:.4g} mm within them, against "
                f"{best_over.rms_error_m * 1e3:.4g} mm for the best set rejected ({best_over.reason})."
            )
    rejected = {name: t.rejected for name, t in outcome.tunings.items()}
    lines += [
        "",
        "Tuning evaluations rejected for their command (reasons in `experiment.json`): "
        + ", ".join(
            f"{name} {count} of {outcome.tunings[name].evaluations}" for name, count in rejected.items()
        )
        + ". Stopped early, since their error had already passed what they had to beat (not "
        + "known to be rejected or not): "
        + ", ".join(f"{name} {t.abandoned}" for name, t in outcome.tunings.items())
        + ".",
    ]
    if spec.warnings:
        lines += ["", "Checks before the runs:", ""] + [f"- {warning}" for warning in spec.warnings]
    return lines


def _limits_cost(tuning) -> float:  # noqa: ANN001 - TuningResult
    """The tuned RMS error over the best RMS error of a set rejected for its command (1 if none)."""
    over = [
        step.evaluation.rms_error_m
        for step in tuning.history
        if step.evaluation.reason and math.isfinite(step.evaluation.rms_error_m)
    ]
    return tuning.objective / min(over) if over and min(over) < tuning.objective else 1.0


def _misses(outcome: ExperimentOutcome) -> list[str]:
    """Where a tuned run's maximum error misses the seed's reported one, and why."""
    spec = outcome.spec
    lines = []
    for item, metric in (
        (i, m)
        for i in spec.reported
        for m in ("max_abs_error_m", "powered_max_error_m", "unpowered_max_error_m")
    ):
        reported = item.metrics.get(metric)
        run = outcome.run(item.law, item.trajectory, TUNED)
        if reported is None or run is None or run.status != "success":
            continue
        ours = run.metrics.get(metric)
        if ours is None or ours <= reported:
            continue
        trajectory = spec.trajectory(item.trajectory)
        why = [w for w in spec.warnings if f"({item.trajectory})" in w and "flow" in w]
        if why:
            reason = why[0].split(": ", 1)[1]
        elif trajectory.kind == "step":
            reason = "a true step: its maximum error is the step itself"
        elif _limits_cost(outcome.tunings[item.law]) > 2.0:
            reason = (
                "the command limits: every gain set the tuning found that tracks better breaks them "
                "(what they cost is below the table of what the valve is asked to do)"
            )
        else:
            reason = "not explained by the checks before the run (famsim's stand differs from the seed's)"
        what = {
            "max_abs_error_m": "maximum error",
            "powered_max_error_m": "maximum error of the powered stroke",
            "unpowered_max_error_m": "maximum error of the unpowered stroke",
        }[metric]
        lines.append(
            f"- {item.law} on {item.trajectory} misses the seed's {what} "
            f"({_value(metric, reported)} mm) with {_value(metric, ours)} mm: {reason}."
        )
    return ([""] + lines) if lines else []


def _stand_text(spec: ExperimentSpec) -> str:
    s = spec.sensors
    sensors = []
    if s.position_resolution:
        sensors.append(f"encoder {s.position_resolution * 1e6:g} um")
    if s.position_noise:
        sensors.append(f"position noise {s.position_noise * 1e6:g} um (1 sigma)")
    if s.pressure_noise:
        sensors.append(f"pressure noise {s.pressure_noise / 1e3:g} kPa")
    if s.force_noise:
        sensors.append(f"load-cell noise {s.force_noise:g} N")
    if s.delay_samples == 1:
        sensors.append("one sample of delay")
    elif s.delay_samples:
        sensors.append(f"{s.delay_samples} samples of delay")
    e = spec.estimator
    filters = [
        f"{label} {cutoff:g} Hz (order {order})"
        for label, cutoff, order in (
            ("position", e.position_cutoff, e.position_order),
            ("derivatives", e.derivative_cutoff, e.derivative_order),
            ("observer", e.observer_cutoff, e.observer_order),
        )
        if cutoff
    ]
    model = f", controller model {spec.model_name}" if spec.model_name else ""
    return (
        f"Stand: plant {spec.plant_name}{model}; control at {1 / spec.sample_period:g} Hz, "
        f"{spec.method.upper()} at {1 / spec.integrator_step:g} Hz; valve bandwidth {spec.valve_bandwidth:g} Hz; "
        f"sensors: {', '.join(sensors) or 'ideal'}; filters: {', '.join(filters) or 'none'}; noise seed "
        f"{spec.noise_seed}."
    )


def render_report(outcomes: list[ExperimentOutcome], heading: str, folder_of: dict[str, str]) -> str:
    lines = [f"# {heading}", ""]
    for outcome in outcomes:
        lines += render_section(outcome, folder_of[outcome.spec.name])
    return "\n".join(lines) + "\n"


# ---- the calibrated stand (issue 14) -----------------------------------------------------------------
MUST_TRACK = {
    ("pam-case-study-1", "smc"),
    ("ham-position", "smc"),
    ("ham-impedance", "lic"),
    ("ham-position", "pid"),
}
"""The laws whose seed gains, in the seed's units, must come within a factor 2 of the seed's
tables on the calibrated stand (issue 14); for the others the best factor and the reason."""
WITHIN_SEED_UNITS, WITHIN_TUNED = 2.0, 3.0


def _factor_row(spec: ExperimentSpec, run: RunOutcome | None, law: str, trajectory: str) -> dict[str, float]:
    from famsim.calibrate import factors

    if run is None or run.status != "success":
        return {}
    return factors(spec, law, trajectory, run.metrics)


def worst_factor(ratios: dict[str, float]) -> float:
    """The factor farthest from 1 of a set of ``ours / seed`` ratios, as ``>= 1`` (inf: none)."""
    if not ratios:
        return math.inf
    return max(max(r, 1.0 / r) for r in ratios.values())


def law_factors(outcome: ExperimentOutcome, law: str, gains_kind: str) -> dict[str, dict[str, float]]:
    """``{trajectory: {metric: ours / seed}}`` for every trajectory the seed reports ``law`` on;
    a failed run gives an empty dict (no factor)."""
    found = {}
    for reported in outcome.spec.reported:
        if reported.law != law or reported.trajectory in found:
            continue
        run = outcome.run(law, reported.trajectory, gains_kind)
        found[reported.trajectory] = _factor_row(outcome.spec, run, law, reported.trajectory)
    return found


def _within_text(rows: dict[str, dict[str, float]], limit: float, experiment: str) -> str:
    """Which trajectories are within ``limit`` (every metric) and which miss, and by what;
    metrics the calibration left out (:data:`famsim.calibrate.NOT_FITTED`) are named."""
    from famsim.calibrate import NOT_FITTED

    skipped = NOT_FITTED.get(experiment, set())
    misses = [
        f"{trajectory} (x{worst_factor(ratios):.3g})"
        for trajectory, ratios in rows.items()
        if worst_factor(ratios) > limit
    ]
    if not misses:
        return f"within the factor {limit:g} on every trajectory"
    text = f"**misses** the factor {limit:g} on {', '.join(misses)}; within it on {len(rows) - len(misses)} of {len(rows)}"
    unfitted = {
        trajectory: {k: v for k, v in ratios.items() if (trajectory, k) not in skipped}
        for trajectory, ratios in rows.items()
    }
    if skipped and unfitted != rows:
        rest = max((worst_factor(r) for r in unfitted.values()), default=math.inf)
        text += (
            f" (without the power-on metrics the fit leaves out, {', '.join(sorted(k for _, k in skipped))}: "
            f"worst x{rest:.3g})"
        )
    return text


def _factor_text(ratios: dict[str, float]) -> str:
    if not ratios:
        return "fails"
    return ", ".join(f"{_metric_label(k).split(' [')[0]} x{v:.2g}" for k, v in ratios.items())


def render_calibration(
    pairs: list[tuple[ExperimentOutcome, ExperimentOutcome]], calibrations: dict
) -> list[str]:
    """The report's section on the calibrated stand: ``pairs`` of (ideal, calibrated)
    outcomes of the same file; ``calibrations`` the stands (:mod:`famsim.calibrate`)."""
    from famsim.calibrate import ACTUATORS, CALIBRATED_EVALUATIONS, UNITS

    keys = [k for k in UNITS if any(k in c.values for c in calibrations.values())]
    from famsim.experiments.run import SEED_UNITS

    lines = [
        "## The calibrated stand (issue 14)",
        "",
        "The seed's gains read in the seed's units (inch, lbf, and the mm bracket of the model-based SMCs: "
        "each file's `seed_units_notes`), on the ideal stand and on a stand calibrated openly to the seed's "
        "hardware: the realistic stand (16-bit DAC and ADCs, valve hysteresis 0.1 V, 0.1 ms timing jitter, "
        "5 % supply droop, a pneumatic valve's critical pressure ratio 0.3: typical datasheet values, "
        "`famsim.stand`) with the valve's capacity, lag, dead band and fill/vent asymmetry, the stand guide's "
        "friction (and the hydraulic servo valve's laminar transition) fitted by a compass search on one "
        f"table per actuator ({', '.join(f'{a}: {n}' for a, n in ACTUATORS.items())}) with the seed's gains, "
        "at the controller latency of the stands file (`delay_samples`; the experiment file's one sample "
        "where it gives none). The other tables are "
        "held out. Gains are never fitted to the seed's numbers: the tuned gains are tuned on the calibrated "
        f"stand by famsim's procedure (a search of at most {CALIBRATED_EVALUATIONS} runs a law from the ideal stand's tuned "
        "gains). A factor is "
        "famsim's metric over the seed's (x1 is the seed's number). The calibrated stand's tunings and runs "
        f"took {sum(c.elapsed for _, c in pairs):.1f} s of this reproduction.",
        "",
        "| actuator | fitted on | "
        + " | ".join(f"{k} [{UNITS[k]}]" if UNITS[k] else k for k in keys)
        + " | cost | runs | regenerate |",
        "|---|---|" + "---|" * len(keys) + "---|---|---|",
    ]
    for actuator, calibration in calibrations.items():
        lines.append(
            f"| {actuator} | {calibration.fitted_on} | "
            + " | ".join(f"{calibration.values[k]:.3g}" if k in calibration.values else "-" for k in keys)
            + f" | {calibration.cost:.3g} | {calibration.runs} | `{calibration.command}` |"
        )
    lines.append("")
    fitted_on = {c.fitted_on for c in calibrations.values()}
    summary: list[str] = []
    for ideal, calibrated in pairs:
        spec = ideal.spec
        role = "calibration table" if spec.name in fitted_on else "held out"
        lines += [
            f"### {spec.name} ({', '.join(spec.seed_tables)}: {role})",
            "",
            "| law | trajectory | seed units, ideal | seed units, calibrated | tuned, ideal | tuned, calibrated |",
            "|---|---|---|---|---|---|",
        ]
        for law in spec.laws:
            rows = {
                (stand, kind): law_factors(outcome, law.name, kind)
                for stand, outcome in (("ideal", ideal), ("calibrated", calibrated))
                for kind in (SEED_UNITS, TUNED)
            }
            if not rows[("ideal", TUNED)]:
                continue
            for trajectory in rows[("ideal", TUNED)]:
                cells = [
                    _factor_text(rows[(stand, kind)].get(trajectory, {}))
                    if law.seed_units_gains is not None or kind == TUNED
                    else "–"
                    for kind in (SEED_UNITS, TUNED)
                    for stand in ("ideal", "calibrated")
                ]
                lines.append(f"| {law.name} | {trajectory} | " + " | ".join(cells) + " |")
            seed_rows = rows[("calibrated", SEED_UNITS)]
            tuned_rows = rows[("calibrated", TUNED)]
            worst_seed = max((worst_factor(r) for r in seed_rows.values()), default=math.inf)
            worst_tuned = max((worst_factor(r) for r in tuned_rows.values()), default=math.inf)
            if law.seed_units_gains is not None:
                if (spec.name, law.name) in MUST_TRACK:
                    summary.append(
                        f"- {spec.name}/{law.name}, seed gains on the calibrated stand: worst factor "
                        f"{worst_seed:.3g}, {_within_text(seed_rows, WITHIN_SEED_UNITS, spec.name)}."
                    )
                else:
                    best_ideal = max(
                        (worst_factor(r) for r in rows[("ideal", SEED_UNITS)].values()), default=math.inf
                    )
                    summary.append(
                        f"- {spec.name}/{law.name}, seed gains: best worst-factor {min(worst_seed, best_ideal):.3g} "
                        f"(calibrated {worst_seed:.3g}, ideal {best_ideal:.3g}); the reason: {law.seed_units_notes}"
                    )
            if spec.name not in fitted_on:
                summary.append(
                    f"- {spec.name}/{law.name} (held out), tuned on the calibrated stand: worst factor "
                    f"{worst_tuned:.3g}, {_within_text(tuned_rows, WITHIN_TUNED, spec.name)}."
                )
        lines.append("")
        claims = [c for c in spec.claims if c.kind == "lower"]
        if claims:
            lines += [
                "| the seed's ordering | seed units, ideal | seed units, calibrated | tuned, ideal | tuned, calibrated |",
                "|---|---|---|---|---|",
            ]
            for claim in claims:
                cells = [
                    claim_verdict(outcome, claim, kind)[0]
                    for kind in (SEED_UNITS, TUNED)
                    for outcome in (ideal, calibrated)
                ]
                lines.append(f"| {claim.text} | " + " | ".join(cells) + " |")
            lines.append("")
    return lines + ["### What the calibrated stand shows", "", *summary, ""]
