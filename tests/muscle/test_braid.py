"""Braid deformation: fibres that stretch under the end-cap load (MODEL.md section 3)."""

import math

import pytest
from relaxed_braid import B, N

from famsim.geometry import diameter, gaylord_area
from famsim.muscle.braid import braid_axial_stiffness, stretched_braid_length, stretched_braid_sensitivities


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
    numeric_p = (
        stretched_braid_length(pressure + dp, length, B, stiffness)
        - stretched_braid_length(pressure - dp, length, B, stiffness)
    ) / (2 * dp)
    numeric_l = (
        stretched_braid_length(pressure, length + dl, B, stiffness)
        - stretched_braid_length(pressure, length - dl, B, stiffness)
    ) / (2 * dl)
    assert per_pressure == pytest.approx(numeric_p, rel=1e-6)
    assert per_length == pytest.approx(numeric_l, rel=1e-6)


def test_overloaded_braid_reports_infinite_length():
    assert math.isinf(stretched_braid_length(1e9, 0.13, B, 1.0))
