"""Sweep files: what they expand to, and every kind of bad file refused before a run, naming
the field, the value and the fix."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import pytest

from famsim.config import ConfigError
from famsim.sweep.spec import NOMINAL_SCENARIO, load_sweep, parse_sweep

HERE = Path(__file__).parent
SMALL = HERE / "small_sweep.toml"


def small_document() -> dict:
    return tomllib.loads(SMALL.read_text())


def parse(document: dict):
    return parse_sweep(document, "test.toml", HERE)


def test_small_sweep_counts_every_combination():
    spec = load_sweep(SMALL)
    # 2 grid values x 6 samples x 2 laws x (nominal + stuck valve)
    assert spec.grid_points == 2
    assert spec.run_count == 2 * 6 * 2 * 2
    assert [s.name for s in spec.scenarios] == [NOMINAL_SCENARIO, "stuck valve"]
    stiffness = next(v for v in spec.variations if v.field == "plant.tube.stiffness")
    nominal = spec.experiment.plant.tube.stiffness
    assert stiffness.low == pytest.approx(0.8 * nominal) and stiffness.high == pytest.approx(1.2 * nominal)
    lam = next(v for v in spec.variations if v.field == "gains.lam")
    assert lam.values == (20.0, 40.0) and lam.unit == "1/s"
    assert spec.tolerance == {"rms_error_m": pytest.approx(2e-4)}


def test_the_digest_follows_the_document():
    document = small_document()
    first = parse(document).digest()
    assert parse(copy.deepcopy(document)).digest() == first
    document["sweep"]["seed"] = 8
    assert parse(document).digest() != first


def _change(path: str, value) -> dict:  # noqa: ANN001
    document = small_document()
    keys = path.split(".")
    target = document
    for key in keys[:-1]:
        target = target[int(key)] if key.isdigit() else target.setdefault(key, {})
    if value is None:
        del target[keys[-1]]
    else:
        target[keys[-1]] = value
    return document


@pytest.mark.parametrize(
    "path, value, words",
    [
        ("sweep.experiment", "no-such-experiment", ["sweep.experiment", "no-such-experiment"]),
        ("sweep.trajectory", "mov", ["sweep.trajectory", "'mov'", "did you mean `move`"]),
        ("sweep.laws", ["smc", "pid"], ["sweep.laws", "'pid'", "choose from smc, qsmc"]),
        ("sweep.laws", ["smc", "smc"], ["names a law twice"]),
        ("sweep.gains", "best", ["sweep.gains", "'best'", "seed, tuning-start, tuned"]),
        ("sweep.gains", "seed", ["no gains for smc, qsmc"]),
        ("sweep.samples", 0, ["sweep.samples", "0", "whole number"]),
        ("sweep.samples", 2.5, ["sweep.samples", "2.5"]),
        ("sweep.scheduler", "localhost:8786", ["sweep.scheduler", "tcp://127.0.0.1:8786"]),
        ("sweep.speed", 3, ["sweep.speed", "not a known key"]),
        ("vary.0.field", "plant.tube.c9", ["vary[0].field", "plant.tube.c9", "did you mean"]),
        ("vary.0.field", "plant.geometry.relaxed_length", ["vary[0].field", "not a field a sweep can vary"]),
        ("vary.0.relative", 1.5, ["vary[0].relative", "1.5", "fraction between 0 and 1"]),
        ("vary.0.low", "1 N/mm", ["vary[0]", "relative", "low + high"]),
        ("vary.1.field", "plant.tube.stiffness", ["varies plant.tube.stiffness twice"]),
        ("vary.2.values", ["20 1/s", "20 1/s"], ["vary[2].values", "repeats a value"]),
        ("vary.2.values", ["20 mm"], ["vary[2].values[0]", "20 mm"]),
        ("vary.2.field", "gains.kd", ["does not use gain 'kd'"]),
        ("tolerance.rms_error", "1 mm", ["tolerance.rms_error", "did you mean `rms_error_m`"]),
        ("tolerance.rms_error_m", "1 s", ["tolerance.rms_error_m", "1 s", "a length"]),
        ("scenarios.0.faults", [], ["scenarios[0].faults", "non-empty list"]),
        (
            "scenarios.0.faults",
            [{"kind": "stuck-valve", "start": "5 s"}],
            ["starts at 5 s", "after the 2 s run ends"],
        ),
        (
            "scenarios.0.faults",
            [{"kind": "valve-on-fire", "start": "1 s"}],
            ["scenarios[0].faults[0]", "valve-on-fire"],
        ),
        ("scenarios.0.name", NOMINAL_SCENARIO, ["scenario names must be unique"]),
        ("safe.max_contraction", "-1 mm", ["safe", "must be below"]),
        ("vary.2.values", ["-20 1/s", "40 1/s"], ["vary[2].values[0]", "-20", "lam"]),
        ("vary.1.low", "-1 kg", ["vary[1]", "relative", "low + high"]),
        ("tolerance.settling_time_s", "1 s", ["tolerance.settling_time_s", "has no step", "no run reports"]),
        ("gains", {"smc": {"kd": "1 V*s/m"}}, ["gains.smc.kd", "does not use gain 'kd'"]),
    ],
)
def test_a_bad_field_is_named_with_its_value_and_fix(path, value, words):  # noqa: ANN001
    with pytest.raises(ConfigError) as caught:
        parse(_change(path, value))
    message = str(caught.value)
    assert message.startswith("test.toml: ")
    for word in words:
        assert word in message, (word, message)


def test_relative_spread_of_a_zero_field_is_refused():
    document = small_document()
    document["vary"][0]["field"] = "plant.friction.coefficient"  # the linear PAM has no friction
    with pytest.raises(ConfigError, match=r"vary\[0\].*is 0 on this stand.*give low and high instead"):
        parse(document)


def test_samples_without_anything_random_is_refused():
    document = small_document()
    document["vary"] = [document["vary"][2]]
    with pytest.raises(ConfigError, match="nothing is drawn at random"):
        parse(document)


def test_gain_overrides_are_converted_and_checked():
    document = small_document()
    document["gains"] = {"qsmc": {"eta": "30 1/s"}}
    spec = parse(document)
    assert spec.gain_overrides == {"qsmc": {"eta": 30.0}}
    document["gains"] = {"qsmc": {"eta": "-1 1/s"}}
    with pytest.raises(ConfigError, match="gains.qsmc"):
        parse(document)
    document["gains"] = {"pid": {"kp": "1 V/mm"}}
    with pytest.raises(ConfigError, match="`gains.pid` is not a law of this sweep"):
        parse(document)


def test_a_missing_or_broken_file_is_named(tmp_path):  # noqa: ANN001
    with pytest.raises(ConfigError, match="no such sweep file"):
        load_sweep(tmp_path / "absent.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[sweep\nname = 1\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_sweep(broken)


def test_a_bound_below_what_a_stand_can_be_is_refused():
    document = small_document()
    document["vary"][1] = {"field": "plant.load.moving_mass", "low": "-1 kg", "high": "1 kg"}
    with pytest.raises(
        ConfigError, match=r"vary\[1\].low.*must be greater than 0 for plant.load.moving_mass"
    ):
        parse(document)
    document["vary"][1] = {"field": "plant.load.moving_mass", "relative_std": 0.3}
    with pytest.raises(ConfigError, match=r"normal spread on plant.load.moving_mass reaches below 0"):
        parse(document)
    document["vary"][1] = {"field": "plant.load.moving_mass", "relative_std": 0.1}
    assert parse(document).variations[1].std == pytest.approx(0.1 * parse(document).variations[1].mean)


def test_a_relative_spread_on_a_gain_is_refused_with_tuned_gains():
    document = small_document()
    document["sweep"]["gains"] = "tuned"
    document["vary"][2] = {"field": "gains.eta", "relative": 0.2}
    with pytest.raises(ConfigError, match="about the tuning start, not the tuned value"):
        parse(document)


def test_the_digest_ignores_how_to_run_and_sees_the_plant_file(tmp_path):  # noqa: ANN001
    document = small_document()
    first = parse(document).digest()
    document["sweep"].update(workers=1, chunk_size=3, description="other words")
    assert parse(document).digest() == first
    # a stand whose plant is a file: editing that file changes the digest
    stand = (HERE / "stand.toml").read_text().replace('plant = "pam-23mm-linear"', 'plant = "mine.toml"')
    (tmp_path / "stand.toml").write_text(stand)
    from importlib import resources

    preset = (resources.files("famsim") / "presets" / "pam-23mm-linear.toml").read_text(encoding="utf-8")
    (tmp_path / "mine.toml").write_text(preset)
    before = parse_sweep(small_document(), "x", tmp_path).digest()
    (tmp_path / "mine.toml").write_text(preset.replace('moving_mass = "0.5 kg"', 'moving_mass = "5 kg"'))
    assert parse_sweep(small_document(), "x", tmp_path).digest() != before
