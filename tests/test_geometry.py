"""Braid kinematics against identities and finite differences (MODEL.md section 2)."""

import math

import numpy as np
import pytest

from famsim.geometry import (
    NEUTRAL_BRAID_ANGLE,
    BraidGeometry,
    diameter,
    gaylord_area,
    minimum_length,
    volume,
    volume_braid_derivative,
    volume_length_derivative,
)
from famsim.muscle.force import gaylord_force

BRAID, TURNS = 0.18, 1.3
LENGTHS = np.linspace(0.11, 0.17, 7)


def central(function, x, h):
    return (function(x + h) - function(x - h)) / (2 * h)


@pytest.mark.parametrize("length", LENGTHS)
def test_volume_derivative_matches_finite_difference(length):
    numeric = central(lambda L: volume(L, BRAID, TURNS), length, 1e-6)
    assert volume_length_derivative(length, BRAID, TURNS) == pytest.approx(numeric, rel=1e-8)


@pytest.mark.parametrize("length", LENGTHS)
def test_volume_braid_derivative_matches_finite_difference(length):
    numeric = central(lambda b: volume(length, b, TURNS), BRAID, 1e-6)
    assert volume_braid_derivative(length, BRAID, TURNS) == pytest.approx(numeric, rel=1e-8)


@pytest.mark.parametrize("length", LENGTHS)
def test_gaylord_force_is_virtual_work(length):
    """F_G = -P dV/dL with dV/dL from a finite difference of the volume."""
    pressure = 4.2e5
    numeric = -pressure * central(lambda L: volume(L, BRAID, TURNS), length, 1e-6)
    assert gaylord_force(pressure, length, BRAID, TURNS) == pytest.approx(numeric, rel=1e-8)


def test_gaylord_force_vanishes_at_neutral_angle():
    assert math.degrees(NEUTRAL_BRAID_ANGLE) == pytest.approx(54.7356, abs=1e-4)
    length = BRAID * math.cos(NEUTRAL_BRAID_ANGLE)
    assert length == pytest.approx(minimum_length(BRAID), rel=1e-14)
    force_scale = 1e6 * BRAID**2 / (4 * math.pi * TURNS**2)
    assert abs(gaylord_force(1e6, length, BRAID, TURNS)) < 1e-12 * force_scale
    # and it changes sign there: pulls below the neutral angle, pushes above it
    assert (
        gaylord_force(1e6, length * 1.01, BRAID, TURNS) > 0 > gaylord_force(1e6, length * 0.99, BRAID, TURNS)
    )


def test_geometry_from_angle_and_from_braid_length_agree():
    by_angle = BraidGeometry.from_angle(0.15, 0.023, math.radians(25.0))
    by_length = BraidGeometry.from_braid_length(0.15, 0.023, by_angle.braid_length)
    assert by_length.relaxed_braid_angle == pytest.approx(math.radians(25.0), rel=1e-12)
    assert by_length.turns == pytest.approx(by_angle.turns, rel=1e-12)
    # the relaxed diameter is recovered by the braid's own kinematics
    assert diameter(0.15, by_angle.braid_length, by_angle.turns) == pytest.approx(0.023, rel=1e-12)
    assert by_angle.contraction_limit == pytest.approx(0.15 - by_angle.braid_length / math.sqrt(3), rel=1e-12)


def test_volume_is_cylinder_of_braid_diameter():
    length = 0.14
    d = diameter(length, BRAID, TURNS)
    assert volume(length, BRAID, TURNS) == pytest.approx(math.pi * d * d * length / 4, rel=1e-13)
    assert gaylord_area(length, BRAID, TURNS) == pytest.approx(
        -volume_length_derivative(length, BRAID, TURNS), rel=1e-13
    )
