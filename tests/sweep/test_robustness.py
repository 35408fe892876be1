"""The robustness study's verdict, its report lines, and the built-in studies' files."""

from __future__ import annotations

import pytest

from famsim.sweep import SweepOutcome
from famsim.sweep.robustness import RobustnessStudy, answer, degradation, render_section
from famsim.sweep.spec import builtin_sweeps, load_sweep


def _study(nominal: dict[str, float], p95: dict[str, float]) -> RobustnessStudy:
    spec = load_sweep("pam-case-study-1-robustness")
    groups = [
        {
            "law": law.name,
            "scenario": "nominal",
            "runs": 24,
            "completed": 24,
            "safe": 24,
            "rms_error_m": {"median": p95[law.name] / 2, "p95": p95[law.name], "max": p95[law.name] * 1.5},
            "max_abs_error_m": {"median": 1e-4, "p95": 2e-4, "max": 3e-4},
            "excursions": [],
        }
        for law in spec.laws
    ]
    outcome = SweepOutcome(spec, [], {"groups": groups}, 0, 0, 1.0)
    return RobustnessStudy(spec, outcome, nominal, "robustness/x")


@pytest.mark.parametrize(
    "qsmc_nominal, qsmc_p95, verdict, spread",
    [
        (1e-5, 2.0e-5, "as robust as", "grows about as much as"),  # same error, same ratio
        (1e-5, 3.0e-5, "less robust than", "grows more than"),  # 3.0 against 2.0: beyond the 1.25 band
        (1e-5, 1.2e-5, "more robust than", "grows less than"),
        (
            0.5e-5,
            1.5e-5,
            "more robust than",
            "grows more than",
        ),  # lower error, though it grows more (3.0 vs 2.0)
        (1e-5, 2.4e-5, "as robust as", "grows about as much as"),  # 1.2x: within the band
    ],
)
def test_the_answer_judges_the_perturbed_error(qsmc_nominal, qsmc_p95, verdict, spread):  # noqa: ANN001
    study = _study(
        {"smc": 1e-5, "qsmc": qsmc_nominal, "smc-full": 1e-5},
        {"smc": 2e-5, "qsmc": qsmc_p95, "smc-full": 2e-5},
    )
    assert degradation(study, "qsmc") == pytest.approx(qsmc_p95 / qsmc_nominal)
    text = answer(study)
    assert f"**{verdict}**" in text and spread in text


def test_fewer_completed_runs_is_less_robust_whatever_the_errors():
    study = _study(
        {"smc": 1e-5, "qsmc": 1e-5, "smc-full": 1e-5}, {"smc": 2e-5, "qsmc": 1e-5, "smc-full": 2e-5}
    )
    next(g for g in study.outcome.summary["groups"] if g["law"] == "qsmc")["completed"] = 20
    text = answer(study)
    assert "**less robust than**" in text and "20 of 24 qsmc runs and 24 of 24 smc runs completed" in text


def test_no_answer_without_a_nominal_run():
    study = _study(
        {"smc": None, "qsmc": 1e-5, "smc-full": 1e-5}, {"smc": 2e-5, "qsmc": 2e-5, "smc-full": 2e-5}
    )
    assert degradation(study, "smc") is None
    assert answer(study).startswith("No answer")


def test_the_section_has_a_row_per_law():
    study = _study(
        {"smc": 1e-5, "qsmc": 1e-5, "smc-full": 1e-5}, {"smc": 2e-5, "qsmc": 2e-5, "smc-full": 4e-5}
    )
    lines = render_section([study])
    rows = [line for line in lines if line.startswith("| smc") or line.startswith("| qsmc")]
    assert len(rows) == 3
    assert "| smc-full | 10.0 | 20.0 | 40.0 | 60.0 | 4.00 |" in "\n".join(lines)


def test_every_builtin_study_is_valid_and_covers_its_experiments_laws():
    names = builtin_sweeps()
    assert len(names) == 5
    for name in names:
        spec = load_sweep(name)
        assert {law.name for law in spec.laws} == {law.name for law in spec.experiment.laws}
        assert {v.field for v in spec.variations} >= {
            "plant.tube.c1",
            "plant.tube.c2",
            "plant.friction.coefficient",
            "plant.load.moving_mass",
        }
        assert all(v.relative == 0.2 for v in spec.variations)
