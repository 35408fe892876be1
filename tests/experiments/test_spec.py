"""Experiment files: the built-in ones parse, bad ones are refused naming the field and fix."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import pytest

from famsim.config import ConfigError
from famsim.experiments.spec import builtin_experiments, load_experiment, parse_experiment

SMALL = Path(__file__).with_name("small.toml")


def _small() -> dict:
    return tomllib.loads(SMALL.read_text())


def test_the_four_seed_case_studies_and_the_pam_impedance_file_are_built_in_and_valid():
    names = builtin_experiments()
    assert names == ["ham-impedance", "ham-position", "pam-case-study-1", "pam-case-study-2", "pam-impedance"]
    for name in names:
        spec = load_experiment(name)
        assert spec.tune_on in [t.name for t in spec.trajectories]
        assert all(law.tuning_free for law in spec.laws)


def test_seed_gains_are_converted_to_si():
    spec = load_experiment("ham-position")
    pid = next(law for law in spec.laws if law.law == "pid")
    assert pid.seed_gains.kp == pytest.approx(3940.0)  # 3.94 V/mm
    assert pid.seed_gains.ki == pytest.approx(79.0)  # 0.079 V/(mm s)
    assert pid.seed_gains.kd == pytest.approx(3.94)  # 3.94e-3 V s/mm
    smc = next(law for law in spec.laws if law.law == "ham-smc")
    assert smc.seed_gains.phi == pytest.approx(2540.0)  # 2.54e6 mm/s^2
    assert smc.seed_gains.reaching == "classical"


def test_pushes_go_into_the_plant_disturbance_table():
    spec = load_experiment("ham-impedance")
    pushes = spec.trajectory("pushes")
    load = spec.plant_for(pushes).load
    assert len(load.disturbance_times) == 1 + 3 * pushes.pushes.count
    assert max(abs(f) for f in load.disturbance_tensions) <= pushes.pushes.max_force
    assert spec.plant_for(spec.trajectory("sine-0.25")).load.disturbance_times == ()


def test_pushes_that_do_not_fit_apart_are_refused():
    document = tomllib.loads(
        load_experiment("ham-impedance").source
        and Path(
            str(__import__("famsim.experiments.spec", fromlist=["x"]).builtin_path("ham-impedance"))
        ).read_text()
    )
    pushes = document["trajectories"][3]["pushes"]
    pushes.update(count=8, duration="1.2 s")
    with pytest.raises(ConfigError, match="do not fit apart"):
        parse_experiment(document, "ham-impedance.toml")
    pushes.update(count=6, duration="0 s")
    with pytest.raises(ConfigError, match="pushes.duration"):
        parse_experiment(document, "ham-impedance.toml")


def test_push_tables_always_increase():
    spec = load_experiment("ham-impedance")
    times = spec.plant_for(spec.trajectory("pushes")).load.disturbance_times
    assert all(later > earlier for earlier, later in zip(times, times[1:]))


def _broken(edit) -> dict:
    document = copy.deepcopy(_small())
    edit(document)
    return document


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.update(stnad={}), "`stnad` is not a known table; did you mean `stand`"),
        (lambda d: d["laws"][0].update(law="lqr"), "`laws[0].law` ('lqr') is not a famsim law"),
        (lambda d: d["laws"][0]["seed_gains"].pop("eta"), "needs the gain 'eta'"),
        (lambda d: d["laws"][0]["seed_gains"].update(lam="10 mm"), "`laws[0].seed_gains.lam`"),
        (lambda d: d["stand"].update(integrator_step="0.3 ms"), "not a whole multiple"),
        (
            lambda d: d["trajectories"][0].update(kind="zigzag"),
            "`trajectories[0].kind` ('zigzag') is not a trajectory kind",
        ),
        (lambda d: d["trajectories"][0].pop("amplitude"), "`trajectories[0].amplitude` is missing"),
        (lambda d: d["trajectories"][0].update(offset="1 mm"), "cannot be negative"),
        (lambda d: d["claims"][0].update(trajectories=["nope"]), "names trajectory 'nope'"),
        (lambda d: d["experiment"].update(tune_on="nope"), "`experiment.tune_on` ('nope')"),
        (lambda d: d["estimator"].update(position_cutoff="600 Hz"), "Nyquist"),
        (lambda d: d["laws"][0]["tuning"].update(free=["ki"]), "does not use gain 'ki'"),
        (lambda d: d["stand"].update(plant="pam-23mm-lineer"), "did you mean `pam-23mm-linear`"),
        (lambda d: d["laws"][0].update(law="smc"), "model-based"),
        (lambda d: d["sensors"].update(delay_samples=21), "`sensors.delay_samples` (21)"),
        (lambda d: d["sensors"].update(delay_samples=1.5), "`sensors.delay_samples` (1.5)"),
        (
            lambda d: d["sensors"].update(position_noise="-1 um"),
            "`sensors`: sensor position_noise must be zero or positive",
        ),
        (
            lambda d: d["trajectories"][0].update(amplitude="-1 mm"),
            "`trajectories[0].amplitude` ('-1 mm') must not be negative",
        ),
        (lambda d: d["trajectories"][1].update(duration="3.0005 s"), "not a whole number of sample periods"),
        (lambda d: d["stand"].update(valve_bandwidth="-5 Hz"), "`stand.valve_bandwidth`"),
        (
            lambda d: d["laws"][0]["seed_gains"].update(eta="-10.2 mm/s^3"),
            "gain 'eta' of law 'qsmc' must be positive",
        ),
        (lambda d: d["laws"][0]["seed_gains"].update(q=0.5), "gain 'q' must be at least 1"),
        (lambda d: d["laws"][0]["tuning"].update(free=["lam", "lam"]), "names a gain twice"),
        (lambda d: d["laws"][0]["tuning"].update(free=["kd"]), "does not use gain 'kd'"),
        (lambda d: d["experiment"].update(seed_tables="7.1"), "`experiment.seed_tables`"),
        (
            lambda d: d["claims"][0].update(kind="lower", law="qsmc", than="qsmc"),
            "compares two different laws",
        ),
    ],
)
def test_bad_files_are_refused_with_the_field_and_the_fix(edit, message):
    with pytest.raises(ConfigError, match=None) as caught:
        parse_experiment(_broken(edit), "small.toml", SMALL.parent)
    assert message in str(caught.value)
    assert str(caught.value).startswith("small.toml: ")


def test_a_builtin_experiment_is_read_once_until_the_package_data_change(monkeypatch):  # noqa: ANN001
    """The same spec object for the same built-in name; another spec, of equal content, once
    the package's TOML files hash differently (an edited preset or experiment file)."""
    import pickle

    import famsim.experiments.spec as spec_module

    first = load_experiment("pam-impedance")
    assert load_experiment("pam-impedance") is first
    assert load_experiment("ham-position") is not first
    monkeypatch.setattr(spec_module, "package_data_digest", lambda: "an edited package")
    again = load_experiment("pam-impedance")
    assert again is not first
    assert pickle.dumps(again) == pickle.dumps(first)  # read again: the same values
    assert load_experiment("pam-impedance") is again


def test_the_package_data_digest_follows_every_toml_file(tmp_path, monkeypatch):  # noqa: ANN001
    import famsim.experiments.spec as spec_module

    assert spec_module.package_data_digest() == spec_module.package_data_digest()
    fake = tmp_path / "famsim"
    (fake / "experiments").mkdir(parents=True)
    (fake / "presets").mkdir()
    (fake / "presets" / "a.toml").write_text("x = 1\n")
    monkeypatch.setattr(spec_module, "__file__", str(fake / "experiments" / "spec.py"))
    before = spec_module.package_data_digest()
    (fake / "presets" / "a.toml").write_text("x = 2\n")
    assert spec_module.package_data_digest() != before


def test_an_experiment_file_given_by_path_is_read_every_time(tmp_path):  # noqa: ANN001
    path = tmp_path / "mine.toml"
    path.write_text(SMALL.read_text())
    first = load_experiment(path)
    assert load_experiment(path) is not first
    text = SMALL.read_text()
    changed = text.replace('name = "small"', 'name = "changed"')
    assert changed != text
    path.write_text(changed)
    assert load_experiment(path).name == "changed"
