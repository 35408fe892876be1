"""Braid-on-tube friction and the braid's sliding velocity (MODEL.md section 3)."""

import math

import pytest
from relaxed_braid import B

from famsim.muscle.friction import (
    FRICTION_COULOMB,
    FRICTION_NONE,
    FRICTION_SEED,
    friction_force,
    friction_force_limit,
    relative_braid_velocity,
)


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
