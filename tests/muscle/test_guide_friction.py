"""The stand's guide friction (issue 14, a realistic stand effect): Stribeck's curve with a
smoothed sign, against hand values; in the plant's acceleration and nowhere else; off by
default."""

import dataclasses
import math

import pytest

from famsim import plant as plant_model
from famsim.config import load_plant
from famsim.muscle.friction import guide_friction_force
from famsim.params import LoadParameters

KINETIC, BREAKAWAY, STRIBECK, STICK = 5.0, 6.5, 2e-3, 5e-4


def test_stribeck_curve_hand_values():
    assert guide_friction_force(0.0, KINETIC, BREAKAWAY, STRIBECK, STICK) == 0.0
    # at the Stribeck velocity: (F_c + (F_s - F_c)/e) tanh(v_S/v_e) = (5 + 1.5/e) tanh(4)
    expected = (5.0 + 1.5 * math.exp(-1.0)) * math.tanh(4.0)
    assert guide_friction_force(STRIBECK, KINETIC, BREAKAWAY, STRIBECK, STICK) == pytest.approx(
        expected, 1e-14
    )
    # odd in the velocity, and the kinetic level far above v_S and v_e
    assert guide_friction_force(-STRIBECK, KINETIC, BREAKAWAY, STRIBECK, STICK) == pytest.approx(-expected)
    assert guide_friction_force(0.1, KINETIC, BREAKAWAY, STRIBECK, STICK) == pytest.approx(KINETIC, rel=1e-12)
    # the breakaway level near rest, before the smoothing's tanh is 1: F(v) / tanh(v/v_e) -> F_s
    slow = 1e-5
    level = guide_friction_force(slow, KINETIC, BREAKAWAY, STRIBECK, STICK) / math.tanh(slow / STICK)
    assert level == pytest.approx(BREAKAWAY, rel=1e-4)
    # no breakaway above F_c: plain smoothed Coulomb (the Stribeck velocity is not read)
    assert guide_friction_force(STICK, KINETIC, 0.0, 0.0, STICK) == pytest.approx(KINETIC * math.tanh(1.0))


def _with_guide(plant, friction=KINETIC):
    load = dataclasses.replace(
        plant.load,
        guide_friction=friction,
        guide_breakaway=1.3 * friction,
        stribeck_velocity=STRIBECK,
        stick_velocity=STICK,
    )
    return plant.replace(load=load)


@pytest.mark.parametrize("name", ["ham-a12-full", "pam-23mm-full"])
def test_the_guide_friction_enters_the_acceleration_only(name):
    plant = load_plant(name)
    guided = _with_guide(plant)
    state = (0.0, 0.012, 0.004, 0.6 * plant.fluid.supply_pressure)
    free = plant_model.acceleration(*state, plant.compiled())
    held = plant_model.acceleration(*state, guided.compiled())
    friction = guide_friction_force(0.004, KINETIC, 1.3 * KINETIC, STRIBECK, STICK)
    assert held == pytest.approx(free - friction / plant.load.moving_mass, rel=1e-12, abs=1e-12)
    # the muscle's force and its affine form (what a law's model sees) do not change
    assert plant_model.muscle_force(*state[1:], guided.compiled()) == plant_model.muscle_force(
        *state[1:], plant.compiled()
    )
    assert plant_model.affine_form_sides(*state[:3], 0.0, state[3], guided.compiled()) == (
        plant_model.affine_form_sides(*state[:3], 0.0, state[3], plant.compiled())
    )
    # resting on the hard stop, pushed into it: still held (the friction is 0 at rest)
    assert plant_model.acceleration(0.0, 0.0, 0.0, 0.0, guided.compiled()) == 0.0


def test_guide_friction_is_off_by_default_and_needs_its_smoothing():
    load = load_plant("ham-a12-full").load
    assert (load.guide_friction, load.guide_breakaway, load.stribeck_velocity, load.stick_velocity) == (
        0,
    ) * 4
    with pytest.raises(ValueError, match="stick_velocity must be positive"):
        dataclasses.replace(load, guide_friction=5.0)
    with pytest.raises(ValueError, match="stribeck_velocity must be positive"):
        dataclasses.replace(load, guide_friction=5.0, guide_breakaway=6.0, stick_velocity=STICK)
    assert isinstance(dataclasses.replace(load, guide_friction=5.0, stick_velocity=STICK), LoadParameters)


def test_a_preset_with_a_guide_friction_but_no_smoothing_is_refused_in_one_line(tmp_path, capsys):
    from importlib import resources

    from famsim.cli import main

    text = (resources.files("famsim") / "presets" / "ham-a12-full.toml").read_text(encoding="utf-8")
    path = tmp_path / "guided.toml"
    path.write_text(text.replace('damping = "200 N*s/m"', 'damping = "200 N*s/m"\nguide_friction = "5 N"'))
    assert main(["show", str(path)]) == 2
    error = capsys.readouterr().err
    assert "stick_velocity must be positive" in error and "Traceback" not in error
