"""The robustness study of ``famsim reproduce``: each of the seed's experiments run again under
+-20 % on the tube constants, the braid friction and the load (the built-in sweeps in
``sweep/data``), with the gains the experiment has just been tuned to, and the report section
that answers the seed's question (8.2.1): is the model-free qSMC as robust as the model-based
SMC?

Robustness is judged first by how many drawn stands each law completes a run on (a run that
fails is worse than any error), then by the 95th percentile of the RMS tracking error over
the completed runs (how large the error gets when the stand is not the nominal one): two laws
are "as robust" when these are within 25 % of each other. The report gives beside it each law's degradation,
that percentile over the law's own nominal error (how much the law suffers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from famsim.sweep import SweepOutcome, run_sweep
from famsim.sweep.spec import SweepSpec, builtin_sweeps, load_sweep

SIMILAR = 1.25
"""Two errors (or degradations) within this factor of each other count as the same."""

COMPARED = (("qsmc", "smc"), ("pid", "smc"), ("lic", "smic"))
"""(model-free, model-based) pairs the report answers for, where a study has both."""


@dataclass
class RobustnessStudy:
    """One built-in robustness sweep, run, with the nominal (tuned, unperturbed) errors of its
    experiment's laws [m]."""

    spec: SweepSpec
    outcome: SweepOutcome
    nominal_rms: dict[str, float | None]
    folder: str


def studies_for(experiments: list[str]) -> list[SweepSpec]:
    """The built-in robustness sweeps of these experiments."""
    specs = [load_sweep(name) for name in builtin_sweeps()]
    return [spec for spec in specs if spec.experiment.name in experiments]


def run_studies(outcomes: list[Any], out: Path, progress: bool = True) -> list[RobustnessStudy]:
    """Run the robustness sweep of each experiment outcome (``ExperimentOutcome``) with its
    tuned gains, into ``out/robustness/<sweep>``."""
    by_name = {outcome.spec.name: outcome for outcome in outcomes}
    return [
        run_study(spec, by_name[spec.experiment.name], out, progress) for spec in studies_for(list(by_name))
    ]


def run_study(spec: SweepSpec, experiment: Any, out: Path, progress: bool = True) -> RobustnessStudy:  # noqa: ANN401
    """One robustness sweep ``spec`` with the tuned gains of its experiment's outcome
    (``ExperimentOutcome``; its runs' time series are not needed), into
    ``out/robustness/<sweep>``: one study of :func:`run_studies`, which ``famsim reproduce``
    runs as a side job as soon as the experiment is done."""
    gains = {law.name: experiment.tunings[law.name].gains for law in spec.laws}
    folder = f"robustness/{spec.name}"
    result = run_sweep(spec, Path(out) / folder, gains=gains, progress=progress, restart=True)
    nominal = {}
    for law in spec.laws:
        run = experiment.run(law.name, spec.trajectory.name, "tuned")
        nominal[law.name] = None if run is None else run.metrics.get("rms_error_m")
    return RobustnessStudy(spec, result, nominal, folder)


def _um(value: float | None) -> str:
    return "–" if value is None else f"{value * 1e6:.1f}"


def _group(study: RobustnessStudy, law: str) -> dict[str, Any]:
    return next(g for g in study.outcome.summary["groups"] if g["law"] == law and g["scenario"] == "nominal")


def degradation(study: RobustnessStudy, law: str) -> float | None:
    """The 95th percentile of the law's RMS error over the drawn stands, over its nominal RMS."""
    p95 = _group(study, law)["rms_error_m"]["p95"]
    nominal = study.nominal_rms.get(law)
    if p95 is None or not nominal:
        return None
    return p95 / nominal


def answer(study: RobustnessStudy, model_free: str = "qsmc", model_based: str = "smc") -> str | None:
    """The sentence that answers whether ``model_free`` is as robust as ``model_based``."""
    names = [law.name for law in study.spec.laws]
    if model_free not in names or model_based not in names:
        return None
    free, based = _group(study, model_free), _group(study, model_based)
    free_ratio, based_ratio = degradation(study, model_free), degradation(study, model_based)
    if free_ratio is None or based_ratio is None:
        return (
            f"No answer on {study.spec.experiment.name}: {model_free} or {model_based} has no nominal error to "
            "compare with (its nominal run failed or tracked exactly), or none of its perturbed runs completed."
        )
    free_p95, based_p95 = free["rms_error_m"]["p95"], based["rms_error_m"]["p95"]
    if (
        free["completed"] != based["completed"]
    ):  # a run that fails is worse than any error: fewer failures wins
        verdict = "more robust than" if free["completed"] > based["completed"] else "less robust than"
    elif free_p95 * SIMILAR < based_p95:
        verdict = "more robust than"
    elif free_p95 <= SIMILAR * based_p95:
        verdict = "as robust as"
    else:
        verdict = "less robust than"
    completed = (
        f"{free['completed']} of {free['runs']} {model_free} runs and {based['completed']} of "
        f"{based['runs']} {model_based} runs completed (the percentiles are over those)"
    )
    if free_ratio > SIMILAR * based_ratio:
        spread = "grows more than"
    elif based_ratio > SIMILAR * free_ratio:
        spread = "grows less than"
    else:
        spread = "grows about as much as"
    return (
        f"On this stand, the model-free {model_free} is **{verdict}** the model-based {model_based} under "
        f"+-20 % on the tube, friction and load, judged by the 95th-percentile RMS error over the drawn stands: "
        f"{_um(free_p95)} um against {_um(based_p95)} um (two within a factor {SIMILAR:g} count as equally robust). "
        f"Relative to "
        f"its own nominal error, {model_free}'s {spread} {model_based}'s: {free_ratio:.2f} times its nominal "
        f"{_um(study.nominal_rms[model_free])} um, against {based_ratio:.2f} times "
        f"{_um(study.nominal_rms[model_based])} um. {completed}; {free['safe']} and {based['safe']} stayed in the "
        "safe range."
    )


def render_section(studies: list[RobustnessStudy]) -> list[str]:
    """Markdown lines of the robustness section of the reproduction report."""
    if not studies:
        return []
    lines = [
        "## Robustness under model uncertainty",
        "",
        "Each experiment's laws, with the gains tuned on the nominal stand, run again on stands whose tube constants "
        "(C1, C2, C3), braid friction coefficient and load (moving mass and its damping) are each drawn uniformly "
        "within +-20 % of the preset's value; the controllers keep their nominal models. Every law meets the same "
        "drawn stands and the same sensor noise (a paired comparison). The seed (8.2.1) asks whether the model-free "
        "qSMC is as robust as the model-based SMC; 8.1.4 names the material constants as the main uncertainty. "
        "Errors in um; the degradation is the 95th percentile of the RMS error over its nominal value. "
        "Every run is in `robustness/<sweep>/runs.parquet`.",
        "",
    ]
    for study in studies:
        spec = study.spec
        lines += [
            f"### {spec.experiment.name}, {spec.trajectory.name}: {spec.samples} drawn stands",
            "",
            "| law | nominal RMS | median RMS | p95 RMS | max RMS | degradation | max abs error (max) | "
            "completed | safe |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for law in spec.laws:
            group = _group(study, law.name)
            rms, peak = group["rms_error_m"], group["max_abs_error_m"]
            ratio = degradation(study, law.name)
            lines.append(
                f"| {law.name} | {_um(study.nominal_rms.get(law.name))} | {_um(rms['median'])} | {_um(rms['p95'])} | "
                f"{_um(rms['max'])} | {'–' if ratio is None else f'{ratio:.2f}'} | {_um(peak['max'])} | "
                f"{group['completed']}/{group['runs']} | {group['safe']}/{group['runs']} |"
            )
            for excursion in group["excursions"][:3]:
                lines.append(
                    f"|  | run {excursion['run_id']} left the safe range: {excursion['reason']} "
                    "| | | | | | | |"
                )
        lines.append("")
        for model_free, model_based in COMPARED:
            sentence = answer(study, model_free, model_based)
            if sentence:
                lines += [sentence, ""]
        lines += [
            f"![error distributions]({study.folder}/error_distributions.png)",
            f"![worst runs]({study.folder}/worst_case.png)",
            "",
        ]
    return lines


def studies_document(studies: list[RobustnessStudy]) -> list[dict[str, Any]]:
    """What ``robustness.json`` holds: each study's summary, nominal errors and degradations."""
    return [
        {
            "sweep": s.spec.name,
            "experiment": s.spec.experiment.name,
            "trajectory": s.spec.trajectory.name,
            "nominal_rms_error_m": s.nominal_rms,
            "degradation": {law.name: degradation(s, law.name) for law in s.spec.laws},
            "answers": [text for pair in COMPARED if (text := answer(s, *pair))],
            "summary": s.outcome.summary,
            "elapsed_s": s.outcome.elapsed if math.isfinite(s.outcome.elapsed) else None,
        }
        for s in studies
    ]
