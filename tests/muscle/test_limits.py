"""The limits of the muscle's force laws, by hand: the braid unloaded below atmosphere and
its sensitivities just above it, the friction's quasi-static magnitude of each form."""

import math

import pytest
from relaxed_braid import L0, B, N

from famsim.muscle.braid import braid_axial_stiffness, stretched_braid_length, stretched_braid_sensitivities
from famsim.muscle.friction import FRICTION_COULOMB, FRICTION_NONE, FRICTION_SEED, friction_force_limit

K = braid_axial_stiffness(N, 24.0, 1e-7, 7e10)  # [N m]


def test_the_braid_sensitivities_just_above_and_below_atmospheric_pressure():
    """db/dP = b^2 L / K and db/dL = b^2 P / K for P > 0 (any P, however small); both zero
    for P <= 0, where the braid is unloaded."""
    length = 0.9 * L0
    for pressure in (0.5, 3.0, 2e5):
        b = stretched_braid_length(pressure, length, B, K)
        per_pressure, per_length = stretched_braid_sensitivities(pressure, length, b, K)
        assert per_pressure == pytest.approx(b * b * length / K, rel=1e-13)
        assert per_length == pytest.approx(b * b * pressure / K, rel=1e-13)
    for pressure in (-5e4, -0.5):
        assert stretched_braid_sensitivities(pressure, length, B, K) == (0.0, 0.0)
        assert stretched_braid_length(pressure, length, B, K) == B


def test_the_quasi_static_friction_is_coulombs_only():
    mu, points, area = 0.4, 48.0, 1e-6
    assert friction_force_limit(FRICTION_COULOMB, 3e5, mu, points, area) == pytest.approx(
        mu * points * area * 3e5
    )
    assert friction_force_limit(FRICTION_COULOMB, -3e5, mu, points, area) == 0.0
    assert friction_force_limit(FRICTION_SEED, 3e5, mu, points, area) == 0.0
    assert friction_force_limit(FRICTION_NONE, 3e5, mu, points, area) == 0.0
    assert math.isfinite(K) and K > 0.0
