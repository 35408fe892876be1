"""Presets and user files: units, validation and the wording of every configuration error.

The requirement: loading a preset or a user's file validates it (realizable geometry,
positive masses, volumes and moduli, no unknown keys, units that convert), and each error
names the field, the value and the fix. Most tests take a preset's parsed TOML, change one
thing and check the ``ConfigError`` message by substrings.
"""

from __future__ import annotations

import copy
import json
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import pytest

from famsim.config import ConfigError, load_plant, parse_plant, preset_names
from famsim.fields import mirror_type
from famsim.geometry import NEUTRAL_BRAID_ANGLE
from famsim.params import FluidKind, Mounting, PlantParameters, StiffnessModel, ValveModel

PRESETS = (
    "ham-a12-full",
    "ham-a12-linear",
    "ham-a15-full",
    "ham-a15-linear",
    "pam-23mm-full",
    "pam-23mm-linear",
    "pam-39mm-full",
    "pam-39mm-linear",
    "festo-dmsp-10",
    "festo-dmsp-20",
    "festo-dmsp-40",
)


# ---- helpers ------------------------------------------------------------------------------


def preset_document(name: str) -> dict[str, Any]:
    """A fresh, mutable copy of a preset's parsed TOML."""
    text = (resources.files("famsim") / "presets" / f"{name}.toml").read_text(encoding="utf-8")
    return copy.deepcopy(tomllib.loads(text))


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML here")


def to_toml(document: dict[str, Any]) -> str:
    """A tiny TOML writer for documents of tables of scalars and lists (the preset form)."""
    lines: list[str] = []
    for table, content in document.items():
        lines.append(f"[{table}]")
        for key, value in content.items():
            lines.append(f"{key} = {_toml_value(value)}")
        lines.append("")
    return "\n".join(lines)


def config_error(document: dict[str, Any], source: str = "test-doc") -> str:
    """The message of the ConfigError ``parse_plant`` raises for ``document``."""
    with pytest.raises(ConfigError) as caught:
        parse_plant(document, source)
    message = str(caught.value)
    assert message.startswith(f"{source}: "), message  # every message names where it came from
    assert "\n" not in message, message  # one line, for the CLI
    return message


def assert_mentions(message: str, *parts: str) -> None:
    for part in parts:
        assert part in message, f"{part!r} not in {message!r}"


# ---- the presets load, and convert to SI ------------------------------------------------------


def test_preset_names_are_the_eight_presets() -> None:
    assert preset_names() == sorted(PRESETS)


@pytest.mark.parametrize("name", PRESETS)
def test_every_preset_loads_and_is_realizable(name: str) -> None:
    plant = load_plant(name)
    g = plant.geometry
    assert plant.name == name
    assert plant.description
    assert 0.0 < g.relaxed_length < g.braid_length
    assert 0.0 < g.relaxed_braid_angle < NEUTRAL_BRAID_ANGLE
    assert g.turns > 0.0 and g.relaxed_diameter > 0.0
    assert plant.load.moving_mass > 0.0
    assert plant.dead_volume >= 0.0
    assert 0.0 < plant.fluid.rated_pressure <= plant.fluid.supply_pressure
    assert type(plant.compiled()) is mirror_type(PlantParameters)  # one compiled layout for every preset


@pytest.mark.parametrize("name", PRESETS)
def test_preset_round_trips_through_a_written_file(name: str, tmp_path: Path) -> None:
    """The tiny TOML writer of these tests writes what tomllib reads back (used below)."""
    path = tmp_path / f"{name}-copy.toml"
    path.write_text(to_toml(preset_document(name)), encoding="utf-8")
    assert load_plant(path) == load_plant(name)


def test_pam_23mm_linear_values_in_si() -> None:
    plant = load_plant("pam-23mm-linear")
    assert plant.geometry.relaxed_length == pytest.approx(0.150)  # "150 mm"
    assert plant.geometry.relaxed_diameter == pytest.approx(0.023)  # "23 mm"
    assert plant.geometry.relaxed_braid_angle == pytest.approx(math.radians(25.0))  # "25 deg"
    assert plant.dead_volume == pytest.approx(10e-6)  # "10 cm^3"
    assert plant.load.damping == pytest.approx(30.0)  # "30 N*s/m"
    assert plant.tube.model is StiffnessModel.LINEAR
    assert plant.tube.stiffness == pytest.approx(20093.5)
    assert plant.fluid.kind is FluidKind.PNEUMATIC
    assert plant.fluid.supply_pressure == pytest.approx(620e3)  # "620 kPa"
    assert plant.fluid.atmospheric_pressure == pytest.approx(101325.0)  # "101.325 kPa"
    assert plant.valve.model is ValveModel.LINEAR
    assert plant.valve.flow_gain == pytest.approx(0.21e-3)  # "0.21 g/(s*V)"
    assert plant.valve.limit_band == pytest.approx(10e3)


def test_ham_a12_full_values_in_si() -> None:
    plant = load_plant("ham-a12-full")
    assert plant.geometry.relaxed_length == pytest.approx(0.190)
    assert plant.fluid.supply_pressure == pytest.approx(7e6)  # "7 MPa"
    assert plant.fluid.bulk_modulus == pytest.approx(1.5e9)  # "1.5 GPa"
    assert plant.fluid.density == pytest.approx(870.0)
    assert plant.fluid.air_fraction == pytest.approx(0.005)
    assert plant.tube.c1 == pytest.approx(1e6)  # "1.0 MPa"
    assert plant.tube.wall_thickness == pytest.approx(3e-3)
    assert plant.braid.fiber_area == pytest.approx(0.25e-6)  # "0.25 mm^2"
    assert plant.braid.fiber_modulus == pytest.approx(70e9)  # "70 GPa"
    assert plant.friction.contact_area == pytest.approx(1e-6)
    assert plant.valve.model is ValveModel.SERVO
    assert plant.valve.area_gain == pytest.approx(0.5e-6 / 10.0)  # max_area / max_command
    assert plant.valve.laminar_pressure_drop == pytest.approx(1e6)


def test_other_units_convert_to_si() -> None:
    document = preset_document("pam-23mm-linear")
    document["geometry"].update(
        relaxed_length="0.5 in", relaxed_diameter="2.3 cm", braid_angle="0.4 rad", dead_volume="10 mL"
    )
    document["load"].update(moving_mass="500 g", damping="0.03 N*s/mm")
    document["fluid"].update(supply_pressure="6.2 bar", rated_pressure="6 bar", atmospheric_pressure="1 atm")
    plant = parse_plant(document)
    assert plant.geometry.relaxed_length == pytest.approx(0.0127)
    assert plant.geometry.relaxed_diameter == pytest.approx(0.023)
    assert plant.geometry.relaxed_braid_angle == pytest.approx(0.4)
    assert plant.dead_volume == pytest.approx(10e-6)
    assert plant.load.moving_mass == pytest.approx(0.5)
    assert plant.load.damping == pytest.approx(30.0)
    assert plant.fluid.supply_pressure == pytest.approx(620e3)
    assert plant.fluid.rated_pressure == pytest.approx(600e3)
    assert plant.fluid.atmospheric_pressure == pytest.approx(101325.0)


def test_dimensionless_field_takes_a_plain_number_or_a_unitless_string() -> None:
    document = preset_document("pam-23mm-full")
    document["tube"]["c3"] = "2.5"
    document["friction"]["contact_points"] = 24
    plant = parse_plant(document)
    assert plant.tube.c3 == pytest.approx(2.5)
    assert plant.friction.contact_points == pytest.approx(24.0)


def test_name_defaults_to_the_file_stem(tmp_path: Path) -> None:
    document = preset_document("pam-23mm-linear")
    del document["preset"]
    path = tmp_path / "my-muscle.toml"
    path.write_text(to_toml(document), encoding="utf-8")
    plant = load_plant(path)
    assert plant.name == "my-muscle"
    assert plant.description == ""


def test_disturbance_lists_convert() -> None:
    document = preset_document("pam-23mm-linear")
    document["load"].update(
        disturbance_times=["0 s", "500 ms", "2 s"],
        disturbance_tensions=["0 N", "1 kN", "5 N"],
        mounting="hanging",
    )
    plant = parse_plant(document)
    assert plant.load.disturbance_times == pytest.approx((0.0, 0.5, 2.0))
    assert plant.load.disturbance_tensions == pytest.approx((0.0, 1000.0, 5.0))
    assert plant.load.mounting is Mounting.HANGING


# ---- geometry ------------------------------------------------------------------------------


def test_theta0_and_turns_follow_from_the_braid_length() -> None:
    document = preset_document("pam-23mm-linear")
    del document["geometry"]["braid_angle"]
    document["geometry"]["braid_length"] = "165 mm"
    g = parse_plant(document).geometry
    assert g.braid_length == pytest.approx(0.165)
    assert g.relaxed_braid_angle == pytest.approx(math.acos(0.150 / 0.165))
    assert g.turns == pytest.approx(0.165 * math.sin(math.acos(0.150 / 0.165)) / (math.pi * 0.023))


def test_braid_length_and_turns_follow_from_the_braid_angle() -> None:
    g = load_plant("pam-23mm-linear").geometry
    theta = math.radians(25.0)
    assert g.braid_length == pytest.approx(0.150 / math.cos(theta))
    assert g.turns == pytest.approx(g.braid_length * math.sin(theta) / (math.pi * 0.023))
    assert math.acos(g.relaxed_length / g.braid_length) == pytest.approx(theta)


@pytest.mark.parametrize("braid_length", ["150 mm", "140 mm"])
def test_braid_length_not_longer_than_relaxed_length_is_rejected(braid_length: str) -> None:
    document = preset_document("pam-23mm-linear")
    del document["geometry"]["braid_angle"]
    document["geometry"]["braid_length"] = braid_length
    message = config_error(document)
    assert_mentions(
        message, "geometry.relaxed_length", "150 mm", "geometry.braid_length", braid_length, "shorter"
    )


@pytest.mark.parametrize("angle", ["60 deg", "54.74 deg", "1.2 rad"])
def test_braid_angle_at_or_above_the_neutral_angle_is_rejected(angle: str) -> None:
    document = preset_document("pam-23mm-linear")
    document["geometry"]["braid_angle"] = angle
    message = config_error(document)
    assert_mentions(message, "54.74 deg", "geometry.braid_angle")
    if angle == "60 deg":
        assert "60.00 deg" in message


def test_braid_angle_just_below_the_neutral_angle_is_accepted() -> None:
    document = preset_document("pam-23mm-linear")
    document["geometry"]["braid_angle"] = "54.7 deg"
    assert parse_plant(document).geometry.relaxed_braid_angle == pytest.approx(math.radians(54.7))


@pytest.mark.parametrize("angle", ["90 deg", "120 deg"])
def test_braid_angle_of_90_deg_or_more_is_rejected(angle: str) -> None:
    document = preset_document("pam-23mm-linear")
    document["geometry"]["braid_angle"] = angle
    assert_mentions(config_error(document), "geometry.braid_angle", angle, "below 90 deg")


@pytest.mark.parametrize("angle", ["0 deg", "-5 deg"])
def test_braid_angle_not_positive_is_rejected(angle: str) -> None:
    document = preset_document("pam-23mm-linear")
    document["geometry"]["braid_angle"] = angle
    assert_mentions(config_error(document), "geometry.braid_angle", angle, "greater than 0")


def test_braid_length_past_the_neutral_angle_suggests_a_shorter_braid() -> None:
    document = preset_document("pam-23mm-linear")
    del document["geometry"]["braid_angle"]
    document["geometry"]["braid_length"] = "300 mm"  # acos(150/300) = 60 deg
    message = config_error(document)
    assert_mentions(message, "60.00 deg", "54.74 deg")
    # b < sqrt(3) L0 = 259.8 mm keeps theta0 below 54.74 deg
    assert "braid length above" not in message
    assert any(
        word in message
        for word in ("braid length below", "braid length under", "shorter braid", "braid length shorter")
    )


def test_both_braid_angle_and_braid_length_is_rejected() -> None:
    document = preset_document("pam-23mm-linear")
    document["geometry"]["braid_length"] = "165 mm"
    assert_mentions(config_error(document), "exactly one of", "geometry.braid_angle", "geometry.braid_length")


def test_neither_braid_angle_nor_braid_length_is_rejected() -> None:
    document = preset_document("pam-23mm-linear")
    del document["geometry"]["braid_angle"]
    assert_mentions(config_error(document), "exactly one of", "geometry.braid_angle", "geometry.braid_length")


@pytest.mark.parametrize("key, value", [("relaxed_length", "0 mm"), ("relaxed_diameter", "-23 mm")])
def test_non_positive_lengths_are_rejected(key: str, value: str) -> None:
    document = preset_document("pam-23mm-linear")
    document["geometry"][key] = value
    assert_mentions(config_error(document), f"geometry.{key}", value, "greater than 0")


def test_negative_dead_volume_is_rejected_and_zero_accepted() -> None:
    document = preset_document("pam-23mm-linear")
    document["geometry"]["dead_volume"] = "-1 cm^3"
    assert_mentions(config_error(document), "geometry.dead_volume", "-1 cm^3", "at least 0")
    document["geometry"]["dead_volume"] = "0 cm^3"
    assert parse_plant(document).dead_volume == 0.0


def test_wall_thickness_of_half_the_diameter_is_rejected() -> None:
    document = preset_document("ham-a12-full")  # D0 = 12.7 mm
    document["tube"]["wall_thickness"] = "6.35 mm"
    assert_mentions(
        config_error(document),
        "tube.wall_thickness",
        "6.35 mm",
        "geometry.relaxed_diameter",
        "12.7 mm",
        "half",
    )
    document["tube"]["wall_thickness"] = "6.3 mm"
    assert parse_plant(document).tube.wall_thickness == pytest.approx(6.3e-3)


# ---- unknown, unused and missing keys and tables ---------------------------------------------


def test_unknown_table_is_rejected_with_a_suggestion() -> None:
    document = preset_document("pam-23mm-linear")
    document["geometri"] = {"relaxed_length": "150 mm"}
    assert_mentions(config_error(document), "`geometri`", "not a known table", "did you mean `geometry`")


def test_unknown_key_is_rejected_with_a_suggestion() -> None:
    document = preset_document("pam-23mm-linear")
    document["geometry"]["relaxd_length"] = document["geometry"].pop("relaxed_length")
    assert_mentions(
        config_error(document), "geometry.relaxd_length", "not a known key", "did you mean `relaxed_length`"
    )


def test_unknown_key_far_from_any_lists_the_known_keys() -> None:
    document = preset_document("pam-23mm-linear")
    document["load"]["colour"] = "red"
    message = config_error(document)
    assert_mentions(message, "load.colour", "not a known key", "moving_mass", "damping")
    assert "did you mean" not in message


def test_key_not_used_by_the_chosen_tube_model_is_rejected() -> None:
    document = preset_document("pam-23mm-full")  # mooney-rivlin
    document["tube"]["stiffness"] = "3 N/mm"
    assert_mentions(
        config_error(document),
        "tube.stiffness",
        "not used by the mooney-rivlin model",
        "remove it",
        "c1",
        "wall_thickness",
    )


def test_key_not_used_by_the_chosen_fluid_is_rejected() -> None:
    document = preset_document("pam-23mm-linear")  # pneumatic
    document["fluid"]["air_fraction"] = 0.005
    assert_mentions(
        config_error(document), "fluid.air_fraction", "not used by the pneumatic kind", "remove it"
    )


def test_friction_keys_without_a_friction_model_are_rejected() -> None:
    document = preset_document("pam-23mm-linear")
    document["friction"] = {"coefficient": "0.05 s/m"}  # model defaults to none
    assert_mentions(config_error(document), "friction.coefficient", "not used by the none model")


def test_missing_required_key_is_rejected_with_an_example() -> None:
    document = preset_document("pam-23mm-full")
    del document["tube"]["c3"]
    assert_mentions(config_error(document), "tube.c3", "missing", "mooney-rivlin model needs it", "c3 = 0.5")


@pytest.mark.parametrize(
    "table, key, example",
    [
        ("geometry", "relaxed_length", '"150 mm"'),
        ("load", "moving_mass", '"0.5 kg"'),
        ("load", "mounting", "horizontal"),
    ],
)
def test_missing_plain_key_is_rejected(table: str, key: str, example: str) -> None:
    document = preset_document("pam-23mm-linear")
    del document[table][key]
    assert_mentions(config_error(document), f"{table}.{key}", "missing", example)


@pytest.mark.parametrize("table", ["geometry", "load", "tube", "fluid", "valve"])
def test_missing_table_is_rejected(table: str) -> None:
    document = preset_document("pam-23mm-linear")
    del document[table]
    assert_mentions(config_error(document), f"[{table}]", "missing")


def test_value_where_a_table_belongs_is_rejected() -> None:
    document = preset_document("pam-23mm-linear")
    document["load"] = "0.5 kg"
    assert_mentions(config_error(document), "`load`", "must be a table")


# ---- values: dimensions, units, numbers --------------------------------------------------


def test_wrong_dimension_is_rejected() -> None:
    document = preset_document("pam-23mm-linear")
    document["geometry"]["relaxed_length"] = "150 kg"
    assert_mentions(config_error(document), "geometry.relaxed_length", "'150 kg'", "not a length", '"150 mm"')


def test_pressure_given_as_a_force_is_rejected() -> None:
    document = preset_document("ham-a12-full")
    document["fluid"]["supply_pressure"] = "7 kN"
    assert_mentions(config_error(document), "fluid.supply_pressure", "'7 kN'", "not a pressure")


def test_unit_on_a_dimensionless_field_is_rejected() -> None:
    document = preset_document("pam-23mm-full")
    document["tube"]["c3"] = "2 mm"
    assert_mentions(config_error(document), "tube.c3", "'2 mm'", "not a plain number")


@pytest.mark.parametrize("value", [150, 0.15])
def test_bare_number_where_a_unit_is_needed_is_rejected(value: float) -> None:
    document = preset_document("pam-23mm-linear")
    document["geometry"]["relaxed_length"] = value
    assert_mentions(config_error(document), "geometry.relaxed_length", repr(value), "has no unit", '"150 mm"')


def test_string_without_a_unit_where_a_unit_is_needed_is_rejected() -> None:
    document = preset_document("pam-23mm-linear")
    document["geometry"]["relaxed_length"] = "150"
    assert_mentions(config_error(document), "geometry.relaxed_length", "'150'", "not a length")


@pytest.mark.parametrize("value", ["one hundred fifty mm", "150 furlongz", "", "150 mm)"])
def test_unparseable_string_is_rejected(value: str) -> None:
    document = preset_document("pam-23mm-linear")
    document["geometry"]["relaxed_length"] = value
    assert_mentions(config_error(document), "geometry.relaxed_length", repr(value), "cannot read", '"150 mm"')


@pytest.mark.parametrize("value", ["inf mm", "nan mm", "-inf mm", "1e400 mm"])
def test_non_finite_value_is_rejected(value: str) -> None:
    document = preset_document("pam-23mm-linear")
    document["geometry"]["relaxed_length"] = value
    assert_mentions(config_error(document), "geometry.relaxed_length", repr(value), "not finite")


@pytest.mark.parametrize("value", [math.inf, math.nan])
def test_non_finite_plain_number_is_rejected(value: float) -> None:
    document = preset_document("pam-23mm-full")
    document["tube"]["c3"] = value
    assert_mentions(config_error(document), "tube.c3", "not finite")


def test_flag_where_a_quantity_belongs_is_rejected() -> None:
    document = preset_document("pam-23mm-full")
    document["tube"]["c3"] = True
    assert_mentions(config_error(document), "tube.c3", "True", "is a flag")


def test_non_flag_for_braid_deformation_is_rejected() -> None:
    document = preset_document("pam-23mm-full")
    document["braid"]["deformation"] = "yes"
    assert_mentions(config_error(document), "braid.deformation", "'yes'", "true or false")


def test_non_string_name_is_rejected() -> None:
    document = preset_document("pam-23mm-full")
    document["preset"]["name"] = 42
    assert_mentions(config_error(document), "preset.name", "42", "must be a string")


def test_temperature_in_celsius_converts_to_kelvin() -> None:
    document = preset_document("pam-23mm-linear")
    document["fluid"]["temperature"] = "20 degC"
    assert parse_plant(document).fluid.temperature == pytest.approx(293.15)


# ---- bounds: masses, damping, moduli, fractions --------------------------------------------


@pytest.mark.parametrize("value", ["0 kg", "-0.5 kg"])
def test_non_positive_mass_is_rejected(value: str) -> None:
    document = preset_document("pam-23mm-linear")
    document["load"]["moving_mass"] = value
    assert_mentions(config_error(document), "load.moving_mass", value, "greater than 0", "correct it")


def test_negative_damping_is_rejected_and_zero_accepted() -> None:
    document = preset_document("pam-23mm-linear")
    document["load"]["damping"] = "-30 N*s/m"
    assert_mentions(config_error(document), "load.damping", "-30 N*s/m", "at least 0")
    document["load"]["damping"] = "0 N*s/m"
    assert parse_plant(document).load.damping == 0.0


@pytest.mark.parametrize(
    "table, key, value",
    [
        ("fluid", "bulk_modulus", "0 GPa"),
        ("fluid", "density", "-870 kg/m^3"),
        ("braid", "fiber_modulus", "0 GPa"),
        ("braid", "fiber_area", "0 mm^2"),
        ("valve", "max_command", "0 V"),
        ("valve", "max_area", "-0.5 mm^2"),
        ("friction", "contact_area", "0 mm^2"),
    ],
)
def test_non_positive_modulus_area_or_command_is_rejected(table: str, key: str, value: str) -> None:
    document = preset_document("ham-a12-full")
    document[table][key] = value
    assert_mentions(config_error(document), f"{table}.{key}", value, "greater than 0")


def test_polytropic_index_below_one_is_rejected() -> None:
    document = preset_document("pam-23mm-full")
    document["fluid"]["polytropic_index"] = 0.9
    assert_mentions(config_error(document), "fluid.polytropic_index", "0.9", "at least 1")


@pytest.mark.parametrize("value", [1, 1.5])
def test_air_fraction_of_one_or_more_is_rejected(value: float) -> None:
    document = preset_document("ham-a12-full")
    document["fluid"]["air_fraction"] = value
    assert_mentions(config_error(document), "fluid.air_fraction", str(value), "below 1")


def test_negative_air_fraction_is_rejected() -> None:
    document = preset_document("ham-a12-full")
    document["fluid"]["air_fraction"] = -0.01
    assert_mentions(config_error(document), "fluid.air_fraction", "-0.01", "at least 0")


def test_mooney_rivlin_without_any_stiffness_is_rejected() -> None:
    document = preset_document("pam-23mm-full")
    document["tube"].update(c1="0 MPa", c2="0 MPa")
    assert_mentions(config_error(document), "tube.c1", "tube.c2", "positive")


# ---- choices and consistency -------------------------------------------------------------


def test_choice_not_in_the_list_is_rejected() -> None:
    document = preset_document("pam-23mm-linear")
    document["tube"]["model"] = "hookean"
    assert_mentions(config_error(document), "tube.model", "'hookean'", "linear", "mooney-rivlin", "piecewise")


def test_near_miss_choice_gets_a_suggestion() -> None:
    document = preset_document("pam-23mm-linear")
    document["load"]["mounting"] = "hangin"
    assert_mentions(config_error(document), "load.mounting", "'hangin'", "did you mean `hanging`")


def test_unknown_fluid_kind_is_rejected() -> None:
    document = preset_document("pam-23mm-linear")
    document["fluid"]["kind"] = "steam"
    assert_mentions(config_error(document), "fluid.kind", "'steam'", "pneumatic", "hydraulic")


@pytest.mark.parametrize(
    "table, key, value, a_choice",
    [
        ("tube", "model", ["linear"], "piecewise"),
        ("fluid", "kind", {"name": "pneumatic"}, "hydraulic"),
    ],
)
def test_non_string_choice_is_a_config_error(table: str, key: str, value: Any, a_choice: str) -> None:
    document = preset_document("pam-23mm-linear")
    document[table][key] = value
    assert_mentions(config_error(document), f"{table}.{key}", a_choice)


def test_servo_valve_on_a_pneumatic_chamber_is_rejected() -> None:
    document = preset_document("pam-23mm-linear")
    document["valve"] = {
        "model": "servo",
        "max_command": "10 V",
        "max_area": "0.5 mm^2",
        "discharge_coefficient": 0.61,
        "laminar_pressure_drop": "1 MPa",
    }
    assert_mentions(config_error(document), "valve.model", "'servo'", "pneumatic", "'linear' or 'orifice'")


def test_orifice_valve_on_a_hydraulic_chamber_is_rejected() -> None:
    document = preset_document("ham-a12-full")
    document["valve"] = {
        "model": "orifice",
        "max_command": "10 V",
        "max_area": "0.5 mm^2",
        "discharge_coefficient": 0.61,
    }
    assert_mentions(config_error(document), "valve.model", "'orifice'", "hydraulic", "'servo'")


def test_rated_pressure_above_supply_pressure_is_rejected() -> None:
    document = preset_document("pam-23mm-linear")
    document["fluid"]["rated_pressure"] = "700 kPa"
    assert_mentions(
        config_error(document), "fluid.rated_pressure", "700 kPa", "fluid.supply_pressure", "620 kPa"
    )


def test_tank_pressure_at_supply_pressure_is_rejected() -> None:
    document = preset_document("ham-a12-full")
    document["fluid"]["tank_pressure"] = "7 MPa"
    message = config_error(document)
    assert_mentions(message, "fluid.tank_pressure", "fluid.supply_pressure")
    assert_mentions(message, "7 MPa")


def test_braid_fibre_keys_with_deformation_false_are_rejected() -> None:
    document = preset_document("pam-23mm-full")
    document["braid"]["deformation"] = False
    assert_mentions(
        config_error(document), "braid", "deformation", "false", "set deformation = true or remove them"
    )


def test_braid_deformation_without_fibre_keys_is_rejected() -> None:
    document = preset_document("pam-23mm-full")
    document["braid"] = {"deformation": True}
    assert_mentions(config_error(document), "braid.fiber_count", "missing")


def test_disturbance_lists_of_different_lengths_are_rejected() -> None:
    document = preset_document("pam-23mm-linear")
    document["load"].update(disturbance_times=["0 s", "1 s"], disturbance_tensions=["0 N", "5 N", "9 N"])
    assert_mentions(
        config_error(document), "load.disturbance_times", "2 entries", "load.disturbance_tensions", "has 3"
    )


def test_disturbance_times_not_increasing_are_rejected() -> None:
    document = preset_document("pam-23mm-linear")
    document["load"].update(
        disturbance_times=["0 s", "2 s", "1 s"], disturbance_tensions=["0 N", "5 N", "9 N"]
    )
    message = config_error(document)
    assert_mentions(message, "load.disturbance_times", "increase")
    assert "2 s" in message and "1 s" in message


def test_disturbance_times_repeated_are_rejected() -> None:
    document = preset_document("pam-23mm-linear")
    document["load"].update(disturbance_times=["1 s", "1 s"], disturbance_tensions=["0 N", "5 N"])
    assert_mentions(config_error(document), "load.disturbance_times", "increase strictly")


def test_disturbance_not_a_list_is_rejected() -> None:
    document = preset_document("pam-23mm-linear")
    document["load"].update(disturbance_times="0 s", disturbance_tensions="5 N")
    assert_mentions(config_error(document), "load.disturbance_times", "must be a list")


def test_disturbance_entry_with_the_wrong_unit_names_its_index() -> None:
    document = preset_document("pam-23mm-linear")
    document["load"].update(disturbance_times=["0 s", "1 s"], disturbance_tensions=["0 N", "5 kg"])
    assert_mentions(config_error(document), "load.disturbance_tensions[1]", "'5 kg'", "not a force")


def test_too_many_disturbance_points_is_a_config_error() -> None:
    document = preset_document("pam-23mm-linear")
    document["load"].update(
        disturbance_times=[f"{i} s" for i in range(33)], disturbance_tensions=["1 N"] * 33
    )
    assert_mentions(config_error(document), "load.disturbance_times", "33", "32")


# ---- files and names ---------------------------------------------------------------------


def test_missing_file_is_rejected(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.toml"
    with pytest.raises(ConfigError) as caught:
        load_plant(path)
    assert_mentions(str(caught.value), str(path), "no such file", "ham-a12-full")


def test_folder_instead_of_a_file_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as caught:
        load_plant(tmp_path)
    assert_mentions(str(caught.value), str(tmp_path), "no such file")


def test_near_miss_preset_name_gets_a_suggestion() -> None:
    with pytest.raises(ConfigError) as caught:
        load_plant("ham-a12-ful")
    assert_mentions(
        str(caught.value),
        "'ham-a12-ful'",
        "neither a preset nor a file",
        "did you mean `ham-a12-full`",
        "pam-39mm-linear",
    )


def test_unknown_name_lists_the_presets() -> None:
    with pytest.raises(ConfigError) as caught:
        load_plant("bicycle")
    message = str(caught.value)
    assert_mentions(message, "'bicycle'", "neither a preset nor a file", *PRESETS)
    assert "did you mean" not in message


def test_invalid_toml_is_rejected_with_the_file_and_position(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text('[geometry]\nrelaxed_length = "150 mm\n', encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        load_plant(path)
    message = str(caught.value)
    assert_mentions(message, str(path), "not valid TOML", "line 2")
    assert "\n" not in message


def test_validation_error_in_a_file_names_the_file(tmp_path: Path) -> None:
    document = preset_document("pam-23mm-linear")
    document["load"]["moving_mass"] = "-1 kg"
    path = tmp_path / "heavy.toml"
    path.write_text(to_toml(document), encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        load_plant(path)
    assert str(caught.value).startswith(f"{path}: ")
    assert_mentions(str(caught.value), "load.moving_mass", "-1 kg")


def test_file_that_is_not_utf8_is_a_config_error(tmp_path: Path) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'[preset]\nname = "M\xfcller"\n')
    with pytest.raises(ConfigError) as caught:
        load_plant(path)
    assert str(path) in str(caught.value)
    assert "utf-8" in str(caught.value).lower()


QUANTITIES = [
    ("20 degC", "K"),  # offset units: pint's autoconvert to the base unit
    ("68 degF", "K"),
    ("-40 degC", "K"),
    ("25 deg", "rad"),
    ("0.436 rad", "rad"),
    ("101.325 kPa", "Pa"),
    ("6 bar", "Pa"),
    ("87 psi", "Pa"),
    ("1.5 mm^2", "m^2"),
    ("2 cm^3", "m^3"),
    ("30 N*s/m", "N*s/m"),
    ("3 N/mm", "N/m"),
    ("0.5 kg", "kg"),
    ("1e-3 kg/(s*V)", "kg/(s*V)"),
    ("300 Hz", "Hz"),
    ("25 %", ""),
    (" 12.5 mm ", "m"),
    ("0.1 in", "m"),
]


@pytest.mark.parametrize("text, unit", QUANTITIES)
def test_a_remembered_conversion_is_pints_own_to_the_bit(text: str, unit: str) -> None:
    from famsim.config import _CONVERTED, _units, to_si

    registry = _units()
    pint_value = float(registry.Quantity(text.strip()).to(unit or "dimensionless").magnitude)
    _CONVERTED.pop((text, unit), None)
    first = to_si(text, unit, "table.key", '"1 m"')
    assert (text, unit) in _CONVERTED  # the second reading is the memory's
    second = to_si(text, unit, "table.key", '"1 m"')
    assert first.hex() == pint_value.hex() == second.hex()


def test_a_quantity_that_fails_fails_again_with_its_own_field() -> None:
    from famsim.config import _CONVERTED, to_si

    for where in ("geometry.braid_angle", "tube.c3"):
        with pytest.raises(ConfigError, match=rf"`{where}`: '25 %' is not an angle"):
            to_si("25 %", "rad", where, '"25 deg"')
    assert ("25 %", "rad") not in _CONVERTED
    to_si("5 mm", "m", "geometry.relaxed_length", '"5 mm"')
    with pytest.raises(ConfigError, match=r"`load.moving_mass`: '5 mm' is not a mass"):
        to_si("5 mm", "kg", "load.moving_mass", '"1 kg"')  # the same text, another unit
