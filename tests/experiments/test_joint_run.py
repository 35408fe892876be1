"""The joint-pam experiment end to end: the real file's runs, results.json and figures, the
SMC's bound on the move, and the tuning's command rule on every run (no trajectory of the
file demands saturation)."""

from __future__ import annotations

import json
import math

import pytest

from famsim.experiments.joint import load_joint_experiment, run_and_write_joint
from famsim.experiments.tuning import LIMITS


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    spec = load_joint_experiment("joint-pam")
    out = tmp_path_factory.mktemp("joint-pam")
    run_and_write_joint(spec, out)
    return spec, out, json.loads((out / "results.json").read_text())


def test_results_hold_every_run_with_metrics_in_radians_and_the_figures(written):
    spec, out, document = written
    expected = {
        (law.name, t.name, total)
        for law in spec.laws
        for t in spec.trajectories
        for total in spec.pressure_sums
    }
    runs = {(r["law"], r["trajectory"], r["pressure_sum_pa"]): r for r in document["runs"]}
    assert set(runs) == expected and len(document["runs"]) == len(expected) == 12
    for run in runs.values():
        assert run["status"] == "success"
        assert math.isfinite(run["metrics"]["max_abs_error_rad"]) and run["metrics"]["rms_error_rad"] > 0.0
        assert run["metrics"]["rms_error_rad"] <= run["metrics"]["max_abs_error_rad"]
    for t in spec.trajectories:
        for total in spec.pressure_sums:
            assert (out / f"{t.name}_{total / 1e3:g}kPa.png").stat().st_size > 1000
    assert (out / "stiffness.png").is_file()


def test_the_smc_tracks_the_move_within_a_fifth_of_a_degree(written):
    _, _, document = written
    moves = [r for r in document["runs"] if r["law"] == "smc" and r["trajectory"] == "move"]
    assert len(moves) == 2
    for run in moves:
        assert math.degrees(run["metrics"]["max_abs_error_rad"]) < 0.2


def test_both_laws_keep_both_valves_within_the_command_rule_on_every_run(written):
    _, _, document = written
    for run in document["runs"]:
        for side in ("flexor", "extensor"):
            activity = {
                key[len(side) + 1 :]: value
                for key, value in run["command_activity"].items()
                if key.startswith(side + "_")
            }
            assert activity["command_hf_rms_fraction"] is not None
            assert LIMITS.violations(activity) == (0.0, ""), (run["law"], run["trajectory"], side)


def test_the_rule_would_reject_the_previous_smc(written):
    """The SMC before the observer (the estimator's differenced acceleration, lam 30): the same
    rule rejects it on the move, so the last test can fail."""
    spec, _, _ = written
    from famsim.experiments.joint import run_one

    smc = spec.laws[0]
    old = smc.__class__(
        smc.name,
        smc.law,
        smc.label,
        smc.gains.replace(lam=30.0, eta=20.0, phi=2.0, observer_rate=0.0),
        smc.gain_notes,
    )
    run = run_one(spec, old, spec.trajectories[0], spec.pressure_sums[0])
    activity = {
        key[len("flexor_") :]: value for key, value in run.activity.items() if key.startswith("flexor_")
    }
    assert LIMITS.violations(activity)[0] > 0.0


@pytest.mark.parametrize("delay", [1.5, "2", -1, 21])
def test_a_joint_delay_that_is_not_a_whole_number_of_samples_is_refused_by_name(tmp_path, delay):
    """The joint file's ``sensors.delay_samples`` goes to JointSensors' check as written: 1.5
    was read as 1 (``int``) before, silently."""
    import tomllib

    from famsim.config import ConfigError
    from famsim.experiments.joint import joint_experiment_folder, parse_joint_experiment

    source = joint_experiment_folder() / "joint-pam.toml"
    document = tomllib.loads(source.read_text(encoding="utf-8"))
    document.setdefault("sensors", {})["delay_samples"] = delay
    with pytest.raises(ConfigError, match=r"sensors\.delay_samples.*whole number"):
        parse_joint_experiment(document, "joint-pam", source.parent)
