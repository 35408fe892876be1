"""Running an experiment file end to end: runs, metrics, results.json, claims, failures."""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from famsim.config import ConfigError
from famsim.control.controller import Gains
from famsim.experiments import run_and_write
from famsim.experiments.report import claim_verdict, render_report
from famsim.experiments.run import SEED, TUNED, StagedChecks, gains_key, run_experiment
from famsim.experiments.spec import METRIC_UNITS, Claim, load_experiment, parse_experiment
from famsim.experiments.tuning import Evaluation, tune

SMALL = Path(__file__).with_name("small.toml")


@pytest.fixture(scope="module")
def outcome():
    return run_experiment(load_experiment(SMALL))


def test_every_law_runs_on_every_trajectory_with_seed_and_tuned_gains(outcome):
    keys = {(r.law, r.trajectory, r.gains_kind) for r in outcome.runs}
    assert keys == {("qsmc", t, g) for t in ("move", "step") for g in (SEED, TUNED)}
    for run in outcome.runs:
        assert run.status == "success", run.message
        assert run.result.record.shape[0] == round(run.result.time[-1] / 1e-3) + 1


def test_tuning_improves_on_its_start_and_on_the_seed_gains(outcome):
    tuning = outcome.tunings["qsmc"]
    start = tuning.history[0].evaluation.rms_error_m
    assert tuning.objective <= start
    tuned_run, seeded_run = outcome.run("qsmc", "move", TUNED), outcome.run("qsmc", "move", SEED)

    def rms(run):  # the time-averaged RMS of the run's own error series (trapezoidal rule), by hand
        time, error = run.result.time, run.result.contraction - run.result.desired
        return math.sqrt(
            np.sum(np.diff(time) * (error[1:] ** 2 + error[:-1] ** 2) / 2) / (time[-1] - time[0])
        )

    tuned, seeded = rms(tuned_run), rms(seeded_run)
    assert tuned_run.metrics["rms_error_m"] == pytest.approx(tuned, rel=1e-9)
    assert seeded_run.metrics["rms_error_m"] == pytest.approx(seeded, rel=1e-9)
    assert tuning.objective == pytest.approx(tuned, rel=1e-9)  # the tuned run is the one the search scored
    assert tuned < seeded


def test_metrics_are_those_of_the_time_series(outcome):
    run = outcome.run("qsmc", "move", TUNED)
    error = run.result.error
    assert run.metrics["max_abs_error_m"] == pytest.approx(np.max(np.abs(error)))
    step = outcome.run("qsmc", "step", TUNED)
    assert step.metrics["lag_s"] is not None and step.metrics["lag_s"] > 0.0
    band = 0.02 * 2e-3
    outside = np.abs(step.result.contraction - 10e-3) > band
    settling = step.metrics["settling_time_s"]
    if settling is None:
        assert outside[-1]
    else:  # inside the band from 0.2 s + settling to the end
        assert not np.any(outside[step.result.time > 0.2 + settling + 1e-3])
    assert step.metrics["overshoot_m"] == pytest.approx(max(0.0, np.max(step.result.contraction - 10e-3)))


def test_claim_verdicts_follow_the_numbers(outcome):
    value = outcome.run("qsmc", "move", TUNED).metrics["max_abs_error_m"]
    above = Claim("x", "below", "max_abs_error_m", ("move",), laws=("qsmc",), value=value * 1.01)
    below = Claim("x", "below", "max_abs_error_m", ("move",), laws=("qsmc",), value=value * 0.99)
    assert claim_verdict(outcome, above)[0] == "holds"
    assert claim_verdict(outcome, below)[0] == "does not hold"
    lower = Claim("x", "lower", "rms_error_m", ("move",), law="qsmc", than="qsmc")
    assert claim_verdict(outcome, lower)[0] == "does not hold"  # not lower than itself


def test_results_json_and_report_files(tmp_path, outcome):
    spec = load_experiment(SMALL)
    outcomes = run_and_write([spec], tmp_path, nested=False)
    results = json.loads((tmp_path / "results.json").read_text())
    assert len(results) == 4
    for item in results:
        assert {"experiment", "law", "trajectory", "gains", "status", "metrics"} <= set(item)
        assert item["experiment"] == "small" and item["gains"] in ("seed", "tuned")
        assert set(item["metrics"]) <= set(METRIC_UNITS)
        expected = {
            "max_abs_error_m",
            "rms_error_m",
            "mean_error_m",
            "steady_state_error_m",
            "steady_state_band_m",
            "settling_time_s",
            "lag_s",
            "powered_max_error_m",
            "unpowered_max_error_m",
            "saturated_fraction",
            "sign_changes_per_s",
            "command_variation_V_per_s",
            "command_hf_fraction",
            "command_hf_rms_fraction",
        }
        if item["trajectory"] == "step" and item["status"] == "success":
            expected.add("overshoot_m")
        assert set(item["metrics"]) == expected
    assert (tmp_path / "move_tuned.png").stat().st_size > 1000
    header = (tmp_path / "runs" / "qsmc_move_tuned.csv").read_text().splitlines()[0]
    assert header.startswith("time [s],desired [m],contraction [m],error [m]")
    markdown = render_report(outcomes, "small", {"small": "."})
    assert "| move | qsmc | max abs error [mm] | 0.3 |" in markdown
    assert "qSMC keeps the error below 1 mm." in markdown


def test_a_run_that_cannot_start_appears_with_its_status_and_message(tmp_path):
    document = tomllib.loads(SMALL.read_text())
    document["trajectories"].append(
        {
            "name": "beyond",
            "kind": "step",
            "initial": "45 mm",
            "final": "46 mm",
            "step_time": "0.1 s",
            "duration": "0.2 s",
        }
    )
    with pytest.raises(ConfigError, match=r"\(beyond\): the reference reaches 46 mm, beyond the"):
        parse_experiment(document, "small.toml", SMALL.parent)  # refused before any run now
    # a stand that cannot start (a sweep's drawn plant, say) is still recorded, not raised
    document["trajectories"].pop()
    spec = parse_experiment(document, "small.toml", SMALL.parent)
    from famsim.experiments.spec import TrajectorySpec
    from famsim.quasistatic import max_stroke
    from famsim.trajectory import step

    extra = TrajectorySpec("beyond", "beyond", step(45e-3, 46e-3, 0.1, 0.2), "step", None, None)
    plant = spec.plant
    assert max_stroke(plant.compiled(), plant.fluid.supply_pressure) < 45e-3  # so the start is out of reach
    spec = dataclasses.replace(spec, trajectories=spec.trajectories + (extra,))
    run_and_write([spec], tmp_path, nested=False, figures=False)
    results = json.loads((tmp_path / "results.json").read_text())
    refused = [r for r in results if r["trajectory"] == "beyond"]
    assert len(refused) == 2 and all(r["status"] == "refused" for r in refused)
    assert all("cannot hold" in r["message"] for r in refused)


def test_a_run_is_identical_under_the_same_seed(outcome):
    again = run_experiment(load_experiment(SMALL))
    for first, second in zip(outcome.runs, again.runs):
        np.testing.assert_array_equal(first.result.record, second.result.record)
    assert not math.isnan(outcome.tunings["qsmc"].objective)


# ---- the tuning's runs stopped early -----------------------------------------------------------


def test_abandoning_the_tunings_losing_runs_moves_no_number(outcome):
    """``run_experiment`` abandons the search's runs that cannot change it (the default): the
    tuned gains, the history's decisions and every final run are those of whole runs."""
    whole = run_experiment(load_experiment(SMALL), abandon=False)
    cut, full = outcome.tunings["qsmc"], whole.tunings["qsmc"]
    assert cut.abandoned > 0 and full.abandoned == 0
    assert (cut.gains, cut.objective, cut.evaluations) == (full.gains, full.objective, full.evaluations)
    assert [(s.stage, s.gain, s.kept) for s in cut.history] == [
        (s.stage, s.gain, s.kept) for s in full.history
    ]
    for a, b in zip(outcome.runs, whole.runs):
        assert (a.law, a.trajectory, a.gains_kind, a.status, a.metrics) == (
            b.law,
            b.trajectory,
            b.gains_kind,
            b.status,
            b.metrics,
        )
        np.testing.assert_array_equal(a.result.record, b.result.record)


def test_the_score_cache_runs_an_abandoned_set_again_under_a_looser_bound(monkeypatch):
    """An abandoned score is a lower bound valid for bounds at or below it: the cache answers
    those, and runs the set again for a looser one."""
    import famsim.experiments.run as run_module
    from famsim.experiments.tuning import TuningResult

    spec = load_experiment(SMALL)
    law = spec.laws[0]
    given = {}

    def capture(objective, start, free, **options):  # noqa: ANN001, ANN202
        given["many"] = options["evaluate_many"]
        return TuningResult(start, 0.0, 0)

    monkeypatch.setattr(run_module, "tune", capture)
    run_module.tune_law(spec, law)
    runs: list[list[float]] = []
    real = run_module.simulate_many

    def counted(spec, jobs, **options):  # noqa: ANN001, ANN202
        if jobs:  # the sets it has to run (none when the cache answers them all)
            runs.append(list(options["stops"]))
        return real(spec, jobs, **options)

    monkeypatch.setattr(run_module, "simulate_many", counted)
    gains = law.tuning_start.replace(lam=2.0 * law.tuning_start.lam)
    trajectory = spec.trajectory(spec.tune_on)
    rms = run_module._judged(
        spec, trajectory, run_module.simulate(spec, law, trajectory, gains), gains
    ).rms_error_m
    many = given["many"]
    first = many([gains], [0.5 * rms])[0]
    assert first.abandoned and 0.5 * rms <= first.rms_error_m < rms and len(runs) == 1
    assert many([gains], [0.4 * rms])[0] is first and len(runs) == 1  # a tighter bound: the score answers
    assert many([gains], [first.rms_error_m])[0] is first and len(runs) == 1
    again = many([gains], [2.0 * rms])[0]  # looser than its lower bound: run again, whole this time
    assert runs == [[0.5 * rms], [2.0 * rms]]
    assert not again.abandoned and again.rms_error_m == rms
    assert many([gains], [0.5 * rms])[0] is again and len(runs) == 2  # a whole run's score answers any bound


# ---- checks on the other trajectories in stages (StagedChecks) --------------------------------


def _fake_runs(excesses: dict[str, float], made: list[list[str]]):  # noqa: ANN202
    """``run`` for :meth:`StagedChecks.check`: each trajectory's judged run over the limits by
    ``excesses``, every call's names logged in ``made``."""

    def run(names: list[str]) -> dict[str, Evaluation]:
        made.append(list(names))
        return {n: Evaluation(0.0, excesses[n], f"{n}: over" if excesses[n] else "") for n in names}

    return run


def test_a_check_stopped_early_is_a_lower_bound_completed_under_a_looser_threshold():
    checks = StagedChecks(["a", "b", "c"])
    made: list[list[str]] = []
    first = checks.check(("one",), _fake_runs({"a": 0.0, "b": 2.0, "c": 0.0}, made))  # no stages: all
    assert made == [["a", "b", "c"]] and first.excess == 2.0 and checks.last_rejecting == "b"
    made.clear()
    excesses = {"a": 0.0, "b": 3.0, "c": 5.0}
    run = _fake_runs(excesses, made)
    strict = checks.check(("two",), run, lambda found: found.excess >= 1.0)
    assert made == [["b"]]  # the last rejecting trajectory alone, and that settles it
    assert strict.excess == 3.0 and not strict.accepted
    assert (
        strict.reason
        == "b: over (2 other trajectories not run: already too far over the limits to beat the best)"
    )
    assert checks.check(("two",), run, lambda found: found.excess >= 2.0) is not None and made == [["b"]]
    looser = checks.check(("two",), run, lambda found: found.excess >= 10.0)  # 3 no longer settles it
    assert made == [["b"], ["a", "c"]]  # only the trajectories it had not run
    whole = StagedChecks(["a", "b", "c"]).check(("two",), _fake_runs(excesses, []))
    assert looser == whole and looser.excess == 5.0 and looser.reason == "c: over"
    assert checks.check(("two",), run) == whole and len(made) == 2  # complete: given again, nothing run
    assert checks.runs == 3 + 3


def test_checks_in_stages_make_the_same_search_as_whole_checks():
    """A tuning whose sets the other trajectories reject by varied amounts: checked in stages
    (stopped where a rejection settles the set) it finds the same gains with the same counts
    and the same evaluations, and runs fewer checks; a stopped check's excess is at most the
    whole check's."""

    def objective(gains: Gains) -> Evaluation:
        x, y = math.log(gains.lam), math.log(gains.kp)
        return Evaluation(0.1 + (x + y - 4.0) ** 2 + 0.1 * (x - y) ** 2)

    def excesses(gains: Gains) -> dict[str, float]:
        return {
            "near": 0.0,
            "fast": max(0.0, gains.kp / 4.0 - 1.0),
            "slow": max(0.0, 0.5 * (gains.lam / 6.0 - 1.0)),
            "both": 0.3 if gains.kp * gains.lam > 30.0 else 0.0,
        }

    def tuned(staged: bool):  # noqa: ANN202
        checks = StagedChecks(["near", "fast", "slow", "both"])

        def verify(gains: Gains, settled=None) -> Evaluation:  # noqa: ANN001
            return checks.check(gains_key(gains), _fake_runs(excesses(gains), []), settled)

        options = dict(max_evaluations=80, starts=8, spread=20.0, restarts=2, verify=verify)
        return tune(
            objective, Gains(lam=1.0, kp=1.0), ["lam", "kp"], verify_in_stages=staged, **options
        ), checks

    (whole, whole_checks), (staged, staged_checks) = tuned(False), tuned(True)
    assert (staged.gains, staged.objective, staged.within_limits) == (whole.gains, whole.objective, True)
    assert (staged.evaluations, staged.verifications) == (whole.evaluations, whole.verifications)
    stopped = [s for s in staged.history if "not run" in s.evaluation.reason]
    assert stopped and staged_checks.runs < whole_checks.runs

    def entry(step) -> tuple:  # noqa: ANN001
        return (step.stage, step.gain, repr(step.value), step.evaluation.rms_error_m, step.kept)

    for a, b in zip(sorted(whole.history, key=entry), sorted(staged.history, key=entry), strict=True):
        assert entry(a) == entry(b)
        if "not run" in b.evaluation.reason:
            assert 0.0 < b.evaluation.excess <= a.evaluation.excess
        else:
            assert b.evaluation == a.evaluation
