"""The force balance at rest and the free-contraction curve."""

import math

import numpy as np
import pytest

from conftest import PRESETS, with_changes
from famsim.config import load_plant
from famsim.params import FrictionModel, Mounting, StiffnessModel
from famsim.quasistatic import (
    Branch,
    EquilibriumError,
    equilibrium_contraction,
    free_contraction_curve,
    max_stroke,
    static_residual,
)


@pytest.mark.parametrize("name", PRESETS)
def test_curve_points_satisfy_the_force_balance(name):
    plant = load_plant(name)
    p = plant.compiled()
    curve = free_contraction_curve(p, plant.fluid.rated_pressure, points_per_branch=11)
    blocked_force = plant.fluid.rated_pressure * math.pi * plant.geometry.relaxed_diameter**2 / 4
    for pressure, x, branch in zip(curve.pressure, curve.contraction, curve.branch):
        residual = static_residual(x, pressure, branch.friction_sign, 0.0, p)
        if x == 0.0:
            assert residual <= 1e-9 * blocked_force  # held at the stop
        elif x == plant.contraction_stop:
            assert residual >= -1e-9 * blocked_force  # held at the end stop: it pulls against it
        else:
            assert abs(residual) < 1e-8 * blocked_force
    assert np.all(np.diff(curve.contraction[:11]) >= -1e-12)  # contracts as pressure rises


def test_linear_model_matches_the_quadratic_solution():
    """P (3 (L0 - x)^2 - b^2) / (4 pi n^2) = k x is a quadratic in x."""
    plant = load_plant("pam-39mm-linear")
    g, k = plant.geometry, plant.tube.stiffness
    for pressure in (1e5, 3e5, 6.2e5):
        a = 3 * pressure / (4 * math.pi * g.turns**2)
        # a (L0 - x)^2 - a b^2 / 3 - k x = 0  ->  a x^2 - (2 a L0 + k) x + a (L0^2 - b^2 / 3) = 0
        qa, qb, qc = a, -(2 * a * g.relaxed_length + k), a * (g.relaxed_length**2 - g.braid_length**2 / 3)
        root = (-qb - math.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
        assert equilibrium_contraction(plant.compiled(), pressure, external_tension=0.0) == pytest.approx(
            root, rel=1e-10
        )


def test_coulomb_friction_opens_a_hysteresis_loop_and_seed_friction_does_not():
    plant = load_plant("pam-23mm-full")
    seed_curve = free_contraction_curve(plant.compiled(), 6e5, points_per_branch=7)
    up, down = seed_curve.contraction[:7], seed_curve.contraction[7:][::-1]
    assert np.array_equal(up, down)
    coulomb = with_changes(
        plant, friction={"model": FrictionModel.COULOMB, "coefficient": 0.3, "smoothing_velocity": 1e-3}
    )
    curve = free_contraction_curve(coulomb.compiled(), 6e5, points_per_branch=7)
    up, down = curve.contraction[:7], curve.contraction[7:][::-1]
    assert np.all(down[1:-1] > up[1:-1])  # friction holds it contracted on the way down
    assert set(curve.branch) == {Branch.PRESSURIZING, Branch.DEPRESSURIZING}


def test_piecewise_stiffness_lets_a_heavy_load_stretch_the_muscle():
    """Seed 9.1: k_linear x for x <= 0; a vented muscle under M g sits at -M g / k_linear."""
    plant = load_plant("pam-23mm-full")
    stretched = with_changes(
        plant,
        tube={"model": StiffnessModel.PIECEWISE, "extension_stiffness": 260e3, "extension_damping": 500.0},
        load={"moving_mass": 3.2, "mounting": Mounting.HANGING},
    )
    x = equilibrium_contraction(stretched.compiled(), 0.0)
    assert x == pytest.approx(-3.2 * 9.80665 / 260e3, rel=1e-9)
    hard = with_changes(plant, load={"moving_mass": 3.2, "mounting": Mounting.HANGING})
    assert equilibrium_contraction(hard.compiled(), 0.0) == 0.0  # the hard stop holds it instead


@pytest.mark.parametrize("name", [n for n in PRESETS if not n.startswith("festo")])  # Festo's: their catalog
def test_presets_reach_the_seeds_stroke(name):
    """The presets were built to the seed's strokes (HAM 32.3 mm at 7 MPa; PAM 34 mm)."""
    plant = load_plant(name)
    target = 32.3e-3 if name.startswith("ham") else 34e-3
    assert max_stroke(plant.compiled(), plant.fluid.rated_pressure) == pytest.approx(target, abs=1e-5)


@pytest.mark.parametrize("pressure", [1e5, 3e5, 6e5])
def test_mooney_rivlin_equilibrium_minimizes_the_potential_energy(pressure):
    """Without C3, friction or braid stretch the muscle is conservative: at rest it minimizes
    U(L) - P V(L) (rubber energy minus the work of the gas at constant pressure), computed here
    from the energy and volume functions, independently of the force code."""
    from scipy.optimize import minimize_scalar

    from famsim.geometry import volume
    from famsim.muscle.stiffness import mooney_rivlin_energy

    plant = with_changes(load_plant("pam-23mm-full"), tube={"c3": 0.0}, braid={"deformation": False})
    g, t = plant.geometry, plant.tube

    def potential(x: float) -> float:
        length = g.relaxed_length - x
        energy = mooney_rivlin_energy(
            length,
            g.braid_length,
            g.turns,
            g.relaxed_length,
            g.relaxed_diameter,
            t.wall_thickness,
            t.c1,
            t.c2,
        )
        return energy - pressure * volume(length, g.braid_length, g.turns)

    best = minimize_scalar(
        potential, bounds=(0.0, 0.99 * g.contraction_limit), method="bounded", options={"xatol": 1e-10}
    )
    assert equilibrium_contraction(plant.compiled(), pressure, external_tension=0.0) == pytest.approx(
        best.x, abs=1e-7
    )


def test_no_equilibrium_is_an_error_that_names_the_fix():
    plant = with_changes(
        load_plant("pam-23mm-full"),
        tube={"model": StiffnessModel.PIECEWISE, "extension_stiffness": 1.0, "extension_damping": 1.0},
        load={"moving_mass": 100.0, "mounting": Mounting.HANGING},
    )
    with pytest.raises(EquilibriumError, match="extension_stiffness"):
        equilibrium_contraction(plant.compiled(), 0.0)


def test_the_compiled_bracket_search_is_the_interpreted_one_to_the_bit():
    from famsim.quasistatic import _compiled_upper_bracket, _upper_bracket

    for name in PRESETS:
        p = load_plant(name).compiled()
        for pressure in np.linspace(0.0, p.fluid.supply_pressure, 7):
            assert _compiled_upper_bracket(float(pressure), p) == _upper_bracket(float(pressure), p)


def _rest_states(names):
    out = []
    for name in names:
        plant = load_plant(name)
        for pressure in np.linspace(0.0, plant.fluid.rated_pressure, 5)[1:]:
            for branch in Branch:
                for tension in (None, 0.0, 20.0):
                    try:
                        out.append(equilibrium_contraction(plant, pressure, branch, tension))
                    except EquilibriumError as error:
                        out.append(str(error))
    return out


def test_rest_states_through_compiled_entries_are_those_through_the_dispatcher(monkeypatch):
    import famsim.quasistatic as quasistatic

    names = PRESETS[:6]
    fast = _rest_states(names)
    monkeypatch.setattr(quasistatic, "compiled_entry", lambda function, *args: function)
    monkeypatch.setattr(quasistatic, "_compiled_upper_bracket", quasistatic._upper_bracket)
    slow = _rest_states(names)
    assert sum(isinstance(x, float) and x > 0.0 for x in fast) > 20

    def bits(values):
        return [float(x).hex() if not isinstance(x, str) else x for x in values]

    assert bits(fast) == bits(slow)


def test_a_compiled_entry_answers_as_its_dispatcher_for_the_same_types():
    from famsim.quasistatic import compiled_entry

    p = load_plant(PRESETS[0]).compiled()
    entry = compiled_entry(static_residual, 0.0, 2e5, 1.0, 0.0, p)
    assert entry is not static_residual or not hasattr(static_residual, "overloads")
    for x in (0.0, 0.003, 0.01, -0.002):
        assert entry(x, 2e5, 1.0, 5.0, p) == static_residual(x, 2e5, 1.0, 5.0, p)
