"""The end models' chamber volume itself (not only its derivative): written out by hand from
V_G(L) = L (b^2 - L^2) / (4 pi n^2), the volume of the braid's cylinder."""

import math

import pytest
from relaxed_braid import D0, L0, WALL, B, N

from famsim.muscle.end_effects import EndModel, corrected_volume


def gaylord_volume(length: float) -> float:
    return length * (B * B - length * length) / (4 * math.pi * N * N)


@pytest.mark.parametrize("length", [0.12, 0.135, L0])
def test_the_tondu_lopez_volume_is_gaylords_at_the_effective_length_scaled_back(length):
    factor = 1.25
    effective = L0 - factor * (L0 - length)
    expected = gaylord_volume(L0) + (gaylord_volume(effective) - gaylord_volume(L0)) / factor
    got = corrected_volume(int(EndModel.TONDU_LOPEZ), length, B, N, L0, factor, WALL, D0, 0.0, 0.03)
    assert got == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("length", [0.12, 0.135, L0])
def test_the_chou_hannaford_volume_is_the_inner_cylinder_of_the_wall(length):
    """V = pi (D - 2 t)^2 L / 4 = V_G - pi t L (D - t) with D = sqrt(b^2 - L^2) / (n pi)."""
    diameter = math.sqrt(B * B - length * length) / (N * math.pi)
    expected = gaylord_volume(length) - math.pi * WALL * length * (diameter - WALL)
    got = corrected_volume(int(EndModel.CHOU_HANNAFORD), length, B, N, L0, 1.0, WALL, D0, 0.0, 0.03)
    assert got == pytest.approx(expected, rel=1e-12)
    assert corrected_volume(int(EndModel.NONE), length, B, N, L0, 1.0, WALL, D0, 0.0, 0.03) == pytest.approx(
        gaylord_volume(length), rel=1e-12
    )
