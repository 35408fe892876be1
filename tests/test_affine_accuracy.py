"""The affine form's f and g to 1e-9 relative where the model is smooth, against partial
derivatives of the plant's force taken here by Richardson-extrapolated central differences
(error O(h^4), steps far above round-off), and the velocity partial of each friction form."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import PRESETS, with_changes
from famsim.config import load_plant
from famsim.params import FrictionModel
from famsim.plant import affine_form_sides, derivatives, net_force, pressure_rate_coefficients
from famsim.quasistatic import max_stroke


def richardson(function, h: float) -> float:
    """d function / d0 at 0 from central differences at h and h/2, extrapolated: O(h^4)."""

    def central(step: float) -> float:
        return (function(step) - function(-step)) / (2.0 * step)

    return (4.0 * central(0.5 * h) - central(h)) / 3.0


def reference_affine_form(p, plant, x, v, a, pressure):
    """``(f, g_fill, g_vent, scale)`` from the partials of net_force and Pd = a + b u of the
    plant's own derivatives at u = 0 and u = +-1 V; ``scale`` is the largest term of f."""
    mass = plant.load.moving_mass
    h_x = 1e-4 * plant.geometry.relaxed_length
    h_p = 1e-4 * plant.fluid.supply_pressure
    h_v = 1e-3  # m/s; the force is affine in the velocity unless the friction is Coulomb's
    if plant.friction.model == FrictionModel.COULOMB:
        h_v = 1e-3 * plant.friction.smoothing_velocity
    f_x = richardson(lambda d: net_force(0.0, x + d, v, pressure, p), h_x)
    f_v = richardson(lambda d: net_force(0.0, x, v + d, pressure, p), h_v)
    f_p = richardson(lambda d: net_force(0.0, x, v, pressure + d, p), h_p)
    drift = derivatives(0.0, x, v, pressure, 0.0, p)[2]
    fill = derivatives(0.0, x, v, pressure, 1.0, p)[2] - drift
    vent = drift - derivatives(0.0, x, v, pressure, -1.0, p)[2]
    terms = np.array([f_x * v, f_v * a, f_p * drift]) / mass
    return terms.sum(), f_p * fill / mass, f_p * vent / mass, np.abs(terms).max()


def states(plant, count=4, seed=0):
    rng = np.random.default_rng(seed)
    stroke = max_stroke(plant.compiled(), plant.fluid.rated_pressure)
    for _ in range(count):
        yield (
            rng.uniform(0.2, 0.8) * stroke,
            rng.uniform(-0.05, 0.05),
            rng.uniform(-5.0, 5.0),
            rng.uniform(0.2, 0.8) * plant.fluid.rated_pressure,
        )


@pytest.mark.parametrize("name", PRESETS)
def test_f_and_g_to_1e_9_of_richardson_differences(name):
    plant = load_plant(name)
    p = plant.compiled()
    for x, v, a, pressure in states(plant):
        f, g_fill, g_vent = affine_form_sides(0.0, x, v, a, pressure, p)
        expected_f, expected_fill, expected_vent, scale = reference_affine_form(p, plant, x, v, a, pressure)
        assert abs(f - expected_f) <= 1e-9 * scale, (name, f, expected_f, scale)
        assert g_fill == pytest.approx(expected_fill, rel=1e-9)
        assert g_vent == pytest.approx(expected_vent, rel=1e-9)


@pytest.mark.parametrize("friction", [FrictionModel.SEED, FrictionModel.COULOMB])
def test_the_velocity_partial_of_each_friction_form(friction):
    """f's velocity term alone (x and P fixed, xd changing): the Coulomb form near and far
    from zero sliding speed, where tanh bends most, and the seed's viscous form."""
    plant = load_plant("ham-a12-full")
    plant = with_changes(
        plant,
        friction={
            "model": friction,
            "coefficient": 0.3 if friction == FrictionModel.COULOMB else 2e-3,
            "smoothing_velocity": 2e-3,
        },
    )
    p = plant.compiled()
    stroke = max_stroke(p, plant.fluid.rated_pressure)
    x, pressure = 0.5 * stroke, 0.5 * plant.fluid.rated_pressure
    smoothing = plant.friction.smoothing_velocity
    for v in (0.0, 0.3 * smoothing, smoothing, 4 * smoothing, -0.02):
        # with xdd = 1 and xd = 0 in the x term, f's velocity part is F_xd / M
        drift = pressure_rate_coefficients(x, v, pressure, 1.0, p)[0]
        f_one, _, _ = affine_form_sides(0.0, x, v, 1.0, pressure, p)
        f_zero, _, _ = affine_form_sides(0.0, x, v, 0.0, pressure, p)
        h = 1e-3 * smoothing if friction == FrictionModel.COULOMB else 1e-3
        expected = (
            richardson(lambda d, v=v: net_force(0.0, x, v + d, pressure, p), h) / plant.load.moving_mass
        )
        assert f_one - f_zero == pytest.approx(expected, rel=1e-9), (v, drift)


def test_f_sees_the_extension_damping_of_a_stretched_piecewise_tube():
    from famsim.params import StiffnessModel

    full = load_plant("pam-23mm-full")
    tube = dataclasses.replace(
        full.tube, model=StiffnessModel.PIECEWISE, extension_stiffness=2e4, extension_damping=300.0
    )
    plant = dataclasses.replace(full, tube=tube)
    p = plant.compiled()
    for x in (-2e-3, 5e-3):  # stretched, and contracted (the load's damping)
        f_one = affine_form_sides(0.0, x, 0.01, 1.0, 1e5, p)[0]
        f_zero = affine_form_sides(0.0, x, 0.01, 0.0, 1e5, p)[0]
        expected = (
            richardson(lambda d, x=x: net_force(0.0, x, 0.01 + d, 1e5, p), 1e-3) / plant.load.moving_mass
        )
        assert f_one - f_zero == pytest.approx(expected, rel=1e-9)
    stretched = (
        affine_form_sides(0.0, -2e-3, 0.01, 1.0, 1e5, p)[0]
        - affine_form_sides(0.0, -2e-3, 0.01, 0.0, 1e5, p)[0]
    )
    assert stretched < -300.0 / plant.load.moving_mass * 0.99  # the extension damping is in it
