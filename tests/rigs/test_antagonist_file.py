"""Rig files: the built-in rigs load, bad input gets one line naming field, value and fix."""

from __future__ import annotations

import json
import tomllib

import pytest

from famsim.cli import main
from famsim.config import ConfigError
from famsim.rigs.antagonist_file import load_rig, parse_rig, rig_folder, rig_names


def _document(**joint_changes):
    document = tomllib.loads((rig_folder() / "joint-pam-23mm.toml").read_text())
    document["joint"].update(joint_changes)
    return document


def test_the_built_in_rigs_load_in_si():
    assert rig_names() == ["joint-ham-a12", "joint-pam-23mm"]
    rig = load_rig("joint-pam-23mm")
    assert rig.flexor_name == "pam-23mm-full" and rig.extensor.name == "pam-23mm-full"
    assert rig.pulley_radius == pytest.approx(0.015) and rig.angle_max == pytest.approx(0.6981317, rel=1e-6)
    assert load_rig("joint-ham-a12").flexor.fluid.supply_pressure == pytest.approx(7e6)


def test_a_precontraction_outside_the_stroke_is_refused():
    with pytest.raises(
        ConfigError,
        match=r"`joint.flexor_precontraction` \('40 mm'\) is outside the flexor's stroke "
        r"\(0 to 34 mm.*choose a pre-contraction inside it",
    ):
        parse_rig(_document(flexor_precontraction="40 mm"))


def test_a_pulley_too_large_for_the_strokes_is_refused_with_the_largest_radius():
    with pytest.raises(
        ConfigError, match=r"`joint.pulley_radius` \('30 mm'\).*outside its stroke.*at most 20.05 mm"
    ):
        parse_rig(_document(pulley_radius="30 mm"))


def test_a_missing_muscle_preset_is_refused():
    document = _document()
    document["muscles"]["extensor"] = "pam-23mm-ful"
    with pytest.raises(
        ConfigError,
        match=r"`muscles.extensor` \('pam-23mm-ful'\) is neither a muscle preset nor a "
        r"TOML file; did you mean `pam-23mm-full`",
    ):
        parse_rig(document)


def test_the_cli_lists_and_shows_rigs_and_exits_2_on_a_bad_rig(tmp_path, capsys):
    assert main(["presets"]) == 0
    assert "joint-pam-23mm" in capsys.readouterr().out
    assert main(["show", "joint-pam-23mm", "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["flexor_name"] == "pam-23mm-full" and shown["pulley_radius"] == pytest.approx(0.015)
    stiffness = shown["derived"]["joint_stiffness_at_rest_by_supply_share"]
    assert stiffness["0.5"] > stiffness["0.25"] > 0.0
    bad = tmp_path / "bad.toml"
    bad.write_text((rig_folder() / "joint-pam-23mm.toml").read_text().replace('"15 mm"', '"30 mm"'))
    assert main(["show", str(bad)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "joint.pulley_radius" in error and "Traceback" not in error
