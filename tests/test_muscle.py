"""Tube stiffness, friction and braid deformation (MODEL.md section 3)."""

import math

import numpy as np
import pytest

from famsim.geometry import diameter, gaylord_area
from famsim.muscle.braid import braid_axial_stiffness, stretched_braid_length, stretched_braid_sensitivities
from famsim.muscle.friction import (
    FRICTION_COULOMB, FRICTION_NONE, FRICTION_SEED, friction_force, friction_force_limit, relative_braid_velocity,
)
from famsim.muscle.stiffness import c3_constraint_force, linear_tube_force, mooney_rivlin_energy, mooney_rivlin_force

L0, D0 = 0.15, 0.023
THETA0 = math.radians(25.0)
B = L0 / math.cos(THETA0)
N = B * math.sin(THETA0) / (math.pi * D0)
WALL = 1.6e-3


def energy(length, c1=2.5e5, c2=2.5e4):
    return mooney_rivlin_energy(length, B, N, L0, D0, WALL, c1, c2)


@pytest.mark.parametrize("constants", [(2.5e5, 2.5e4), (3e5, 0.0), (0.0, 1e5)])
@pytest.mark.parametrize("length", [0.115, 0.125, 0.135, 0.145, 0.149])
def test_mooney_rivlin_force_is_energy_derivative(length, constants):
    """F_MR = -dU/dL, with dU/dL from a central difference of the stored energy."""
    c1, c2 = constants
    h = 1e-7
    numeric = -(energy(length + h, c1, c2) - energy(length - h, c1, c2)) / (2 * h)
    analytic = mooney_rivlin_force(length, B, N, L0, D0, WALL, c1, c2)
    assert analytic == pytest.approx(numeric, rel=1e-6, abs=1e-9)


def test_mooney_rivlin_is_unstressed_at_rest_and_resists_contraction():
    assert energy(L0) == pytest.approx(0.0, abs=1e-15)
    assert mooney_rivlin_force(L0, B, N, L0, D0, WALL, 2.5e5, 2.5e4) == pytest.approx(0.0, abs=1e-9)
    forces = [mooney_rivlin_force(L, B, N, L0, D0, WALL, 2.5e5, 2.5e4) for L in np.linspace(0.12, 0.1499, 10)]
    assert all(f > 0 for f in forces)
    assert all(a > b for a, b in zip(forces, forces[1:]))  # stiffer the more it contracts


def test_c3_force_is_hoop_section_times_pressure():
    length, pressure, c3 = 0.13, 4e5, 2.5
    expected = c3 * pressure * math.pi * diameter(length, B, N) * WALL
    assert c3_constraint_force(pressure, length, B, N, WALL, c3) == pytest.approx(expected, rel=1e-14)
    assert linear_tube_force(0.01, 2e4) == pytest.approx(200.0)


def test_relative_velocity_matches_braid_kinematics():
    """v_rel = b thetad cos(theta) + xd, with thetad from a finite difference of theta(L(t))."""
    velocity, length, h = 0.07, 0.13, 1e-7

    def angle_at(t):
        return math.acos((length - velocity * t) / B)  # x grows at `velocity`, L falls

    angle_rate = (angle_at(h) - angle_at(-h)) / (2 * h)
    expected = B * angle_rate * math.cos(angle_at(0.0)) + velocity
    assert relative_braid_velocity(velocity, length, B) == pytest.approx(expected, rel=1e-7)


def test_friction_forms():
    kwargs = dict(coefficient=0.8, contact_points=48, contact_area=1e-6, smoothing_velocity=1e-3)
    normal = 0.8 * 48 * 1e-6 * 5e5
    args = lambda v, P=5e5: (P, v, *kwargs.values())  # noqa: E731
    assert friction_force(FRICTION_NONE, *args(0.2)) == 0.0
    assert friction_force(FRICTION_SEED, *args(0.2)) == pytest.approx(normal * 0.2)
    assert friction_force(FRICTION_SEED, *args(-0.2)) == pytest.approx(-normal * 0.2)
    assert friction_force(FRICTION_COULOMB, *args(0.2)) == pytest.approx(normal, rel=1e-12)
    assert friction_force(FRICTION_COULOMB, *args(-0.2)) == pytest.approx(-normal, rel=1e-12)
    assert friction_force(FRICTION_COULOMB, *args(1e-3)) == pytest.approx(normal * math.tanh(1.0))
    assert friction_force(FRICTION_SEED, *args(0.2, P=-5e4)) == 0.0  # no normal load below atmosphere
    assert friction_force_limit(FRICTION_COULOMB, 5e5, 0.8, 48, 1e-6) == pytest.approx(normal)
    assert friction_force_limit(FRICTION_SEED, 5e5, 0.8, 48, 1e-6) == 0.0


def test_stretched_braid_satisfies_hookes_law_with_its_own_tension():
    """b = b0 (1 + T / (E A)) where T is the yarn tension (F_G + P pi D^2/4) / (N_b cos theta)
    evaluated on the stretched braid, with F_G from the Gaylord area of that braid."""
    fiber_count, fiber_area, modulus = 48, 0.25e-6, 70e9
    stiffness = braid_axial_stiffness(N, fiber_count, fiber_area, modulus)
    pressure, length = 7e6, 0.13
    stretched = stretched_braid_length(pressure, length, B, stiffness)
    assert stretched > B
    d = diameter(length, stretched, N)
    axial = pressure * gaylord_area(length, stretched, N) + pressure * math.pi * d * d / 4
    tension = axial / (fiber_count * length / stretched)
    assert stretched == pytest.approx(B * (1 + tension / (modulus * fiber_area)), rel=1e-12)


def test_stretched_braid_sensitivities_match_finite_differences():
    stiffness = braid_axial_stiffness(N, 48, 0.25e-6, 70e9)
    pressure, length = 5e6, 0.13
    b = stretched_braid_length(pressure, length, B, stiffness)
    per_pressure, per_length = stretched_braid_sensitivities(pressure, length, b, stiffness)
    dp, dl = 10.0, 1e-7
    numeric_p = (stretched_braid_length(pressure + dp, length, B, stiffness)
                 - stretched_braid_length(pressure - dp, length, B, stiffness)) / (2 * dp)
    numeric_l = (stretched_braid_length(pressure, length + dl, B, stiffness)
                 - stretched_braid_length(pressure, length - dl, B, stiffness)) / (2 * dl)
    assert per_pressure == pytest.approx(numeric_p, rel=1e-6)
    assert per_length == pytest.approx(numeric_l, rel=1e-6)


def test_overloaded_braid_reports_infinite_length():
    assert math.isinf(stretched_braid_length(1e9, 0.13, B, 1.0))
