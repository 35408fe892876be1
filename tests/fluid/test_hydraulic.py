"""Hydraulic servo valve, entrained air and the liquid chamber (MODEL.md section 4)."""

import math

import pytest

from famsim.fluid import hydraulic


def test_servo_valve_flow_is_the_seeds_square_root_law_and_smooth_below_transition():
    area, cd, supply, rho, laminar = 5e-8, 0.61, 7e6, 870.0, 1e6
    pressure = 2e6
    expected = area * cd * math.sqrt(2 * (supply - pressure) / rho)
    assert hydraulic.servo_valve_gain(pressure, 1.0, area, cd, supply, 0.0, rho, laminar) == pytest.approx(
        expected
    )
    assert hydraulic.servo_valve_gain(pressure, -1.0, area, cd, supply, 0.0, rho, laminar) == pytest.approx(
        area * cd * math.sqrt(2 * pressure / rho)
    )
    below = hydraulic.orifice_velocity(laminar * (1 - 1e-9), rho, laminar)
    above = hydraulic.orifice_velocity(laminar * (1 + 1e-9), rho, laminar)
    assert below == pytest.approx(above, rel=1e-8)
    assert hydraulic.orifice_velocity(-2e6, rho, laminar) == pytest.approx(
        -hydraulic.orifice_velocity(2e6, rho, laminar)
    )


def test_effective_bulk_modulus_is_the_compliance_of_the_mixture():
    """beta_eff = -V dP/dV of a mixture of (1 - X0) liquid and X0 P_atm/P of isothermal air."""
    liquid, fraction, atmosphere = 1.5e9, 0.005, 101_325.0
    for absolute in (1.2e5, 5e5, 2e6, 7e6):

        def mixture(P):
            return (1 - fraction) * math.exp(-(P - atmosphere) / liquid) + fraction * atmosphere / P

        h = absolute * 1e-6
        slope = (mixture(absolute + h) - mixture(absolute - h)) / (2 * h)
        expected = -mixture(absolute) / slope
        got = hydraulic.effective_bulk_modulus(absolute, liquid, fraction, atmosphere)
        assert got == pytest.approx(expected, rel=2e-3)  # the model holds the liquid volume constant
    assert hydraulic.effective_bulk_modulus(3e5, liquid, 0.0, atmosphere) == liquid
    assert hydraulic.effective_bulk_modulus(1e5, liquid, fraction, atmosphere) < 0.02 * liquid
    assert hydraulic.effective_bulk_modulus(7e6, liquid, fraction, atmosphere) > 0.3 * liquid


def test_chamber_coefficients_are_the_liquid_compliance():
    """Pd = beta/V (Q - Vd): split into drift and the part per unit volume flow."""
    drift, per_flow = hydraulic.chamber_pressure_coefficients(2e-5, 1e-3, 0.0, 0.02, 1e9)
    assert drift == pytest.approx(-1e9 / 2e-5 * 1e-3 * 0.02)
    assert per_flow == pytest.approx(1e9 / 2e-5)
