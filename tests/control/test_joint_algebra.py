"""The joint laws' small pieces by hand: the reaching term through its boundary layer, the
valve side a demand picks, the command limit."""

import math

import numpy as np
import pytest

from famsim.control import joint


def _gains(eta: float, phi: float, reaching: str) -> np.ndarray:
    vector = np.zeros(joint.GAIN_SLOTS)
    vector[joint.ETA], vector[joint.PHI] = eta, phi
    vector[joint.REACHING] = joint.REACHING_FORMS[reaching]
    return vector


@pytest.mark.parametrize(
    "surface, proportional, classical",
    [
        (0.0, 0.0, 0.0),
        (0.1, 2 * 0.1 * 0.25, 2 * 0.25),
        (0.4, 2 * 0.4, 2.0),
        (1.5, 2 * 1.5, 2.0),
        (-0.8, -1.6, -2.0),
    ],
)
def test_the_joint_reaching_term_by_hand(surface, proportional, classical):
    """eta = 2, phi = 0.4: eta |s| sat(s/phi) and eta sat(s/phi)."""
    assert joint._reaching(surface, _gains(2.0, 0.4, "proportional")) == pytest.approx(
        proportional, rel=1e-14
    )
    assert joint._reaching(surface, _gains(2.0, 0.4, "classical")) == pytest.approx(classical, rel=1e-14)


def test_a_demand_is_divided_by_the_gain_of_its_own_valve_side():
    fill, vent = 4.0, 0.5
    for demand in (0.3, 2.0, 1e-9):
        assert joint._per_volt(demand, fill, vent) == pytest.approx(demand / fill, rel=1e-15)
    for demand in (-0.3, -2.0):
        assert joint._per_volt(demand, fill, vent) == pytest.approx(demand / vent, rel=1e-15)
    assert joint._per_volt(0.5, 0.0, vent) == 1e30  # no authority left: saturate towards the demand
    assert joint._per_volt(-0.5, fill, -1.0) == -1e30
    assert math.isnan(joint._per_volt(math.nan, fill, vent))


def test_the_joint_command_limit():
    assert (
        joint._limited(3.0, 2.0) == 2.0
        and joint._limited(-3.0, 2.0) == -2.0
        and joint._limited(1.5, 2.0) == 1.5
    )
    assert joint._limited(math.inf, 2.0) == 0.0 and joint._limited(math.nan, 2.0) == 0.0
