"""Parameters declared once: the schema, the compiled mirror and the reference come from it."""

import dataclasses
from pathlib import Path

import pytest

from famsim import config
from famsim.config import load_plant
from famsim.fields import declared_fields, field_paths, mirror_type, reference_markdown, replace_path
from famsim.params import TABLES, LoadParameters, PlantParameters, ValveParameters

README = Path(__file__).resolve().parents[1] / "README.md"


def test_each_model_choice_needs_the_keys_the_physics_uses():
    # written out by hand from MODEL.md's models, independently of the declarations
    expected = {
        ("tube", "linear"): {"stiffness"},
        ("tube", "mooney-rivlin"): {"c1", "c2", "c3", "wall_thickness"},
        ("tube", "piecewise"): {
            "c1",
            "c2",
            "c3",
            "wall_thickness",
            "extension_stiffness",
            "extension_damping",
        },
        ("friction", "none"): set(),
        ("friction", "seed"): {"coefficient", "contact_points", "contact_area"},
        ("friction", "coulomb"): {"coefficient", "contact_points", "contact_area", "smoothing_velocity"},
        ("fluid", "pneumatic"): {
            "supply_pressure",
            "rated_pressure",
            "atmospheric_pressure",
            "polytropic_index",
            "temperature",
        },
        ("fluid", "hydraulic"): {
            "supply_pressure",
            "rated_pressure",
            "atmospheric_pressure",
            "bulk_modulus",
            "density",
            "tank_pressure",
        },
        ("valve", "linear"): {"max_command", "flow_gain", "limit_band"},
        ("valve", "orifice"): {"max_command", "max_area", "discharge_coefficient"},
        ("valve", "servo"): {"max_command", "max_area", "discharge_coefficient", "laminar_pressure_drop"},
    }
    assert {key: set(value) for key, value in config.REQUIRED_BY_CHOICE.items()} == expected
    assert set(config.OPTIONAL_BY_CHOICE[("fluid", "pneumatic")]) == {"gas_constant"}
    assert set(config.OPTIONAL_BY_CHOICE[("fluid", "hydraulic")]) == {"air_fraction"}
    assert set(config.OPTIONAL_BY_CHOICE[("valve", "orifice")]) == {
        "bandwidth",
        "flow_asymmetry",
        "supply_droop",
        "critical_pressure_ratio",
    }


def test_every_declared_key_is_read_with_its_unit():
    for cls, table in TABLES.items():
        for entry in declared_fields(cls):
            if not entry.declaration.in_toml:
                continue
            where = entry.declaration.table or table
            assert config.SCHEMA[where][entry.key].unit == entry.declaration.unit, (where, entry.key)


def test_mirror_has_the_dataclass_names_and_pads_tables():
    plant = load_plant("ham-a12-full")
    plant = plant.replace(
        load=dataclasses.replace(plant.load, disturbance_times=(0.0, 1.0), disturbance_tensions=(5.0, 7.0))
    )
    p = plant.compiled()
    assert p.tube.c3 == plant.tube.c3 and p.fluid.supply_pressure == plant.fluid.supply_pressure
    assert p.tube.model == int(plant.tube.model) and isinstance(p.tube.model, int)
    assert p.load.disturbance_times_count == 2
    assert p.load.disturbance_tensions[:3] == (5.0, 7.0, 0.0) and len(p.load.disturbance_times) == 32
    assert p.valve.area_gain == plant.valve.max_area / plant.valve.max_command
    assert set(mirror_type(ValveParameters)._fields) >= {f.name for f in dataclasses.fields(ValveParameters)}
    assert p.load.gravity_force == 0.0  # horizontal
    hanging = plant.replace(load=dataclasses.replace(plant.load, mounting=type(plant.load.mounting).HANGING))
    assert hanging.compiled().load.gravity_force == pytest.approx(plant.load.moving_mass * 9.80665)


def test_field_paths_reach_every_declared_number_by_its_public_name():
    paths = field_paths(PlantParameters)
    assert paths["tube.c1"][0] == ("tube", "c1")
    assert paths["geometry.braid_angle"][0] == ("geometry", "relaxed_braid_angle")  # the TOML's name
    assert paths["dead_volume"][0] == ("dead_volume",)
    plant = load_plant("pam-23mm-full")
    changed = replace_path(plant, paths["mullins.r"][0], 2.0)
    assert changed.mullins.r == 2.0 and plant.mullins.r == 0.0
    assert {f.name for f in dataclasses.fields(LoadParameters)} <= {
        name.split(".")[1] for name in paths if name.startswith("load.")
    }


def test_readme_parameter_reference_is_the_generated_one():
    text = README.read_text(encoding="utf-8")
    from famsim.rigs.antagonist import JointRig

    for table in (
        reference_markdown(PlantParameters, TABLES),
        reference_markdown(JointRig, {JointRig: "joint"}, recurse=False),
    ):
        assert table in text, "README.md's parameter reference is out of date: run tools/update_reference.py"
