"""Valves and chambers (MODEL.md section 4)."""

import math

import numpy as np
import pytest

from famsim.fluid import hydraulic, pneumatic

T = 293.15


def test_orifice_constants_make_the_choked_and_subsonic_laws_meet():
    ratio = pneumatic.CRITICAL_PRESSURE_RATIO
    k = pneumatic.HEAT_CAPACITY_RATIO
    subsonic = pneumatic.SUBSONIC_FLOW_CONSTANT * ratio ** (1 / k) * math.sqrt(1 - ratio ** ((k - 1) / k))
    assert subsonic == pytest.approx(pneumatic.CHOKED_FLOW_CONSTANT, rel=2e-3)
    # and from the gas constant of air: C1 = sqrt(k/R (2/(k+1))^((k+1)/(k-1))), C2 = sqrt(2k/(R(k-1)))
    R = 287.058
    assert pneumatic.CHOKED_FLOW_CONSTANT == pytest.approx(math.sqrt(k / R * (2 / (k + 1)) ** ((k + 1) / (k - 1))), rel=2e-3)
    assert pneumatic.SUBSONIC_FLOW_CONSTANT == pytest.approx(math.sqrt(2 * k / (R * (k - 1))), rel=2e-3)


def test_orifice_flow_is_continuous_reversible_and_zero_at_balance():
    upstream = 7e5
    ratios = np.linspace(0.3, 1.0, 2001)
    flux = np.array([pneumatic.orifice_flow_function(upstream, r * upstream, T) for r in ratios])
    assert flux[-1] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.diff(flux) <= 1e-9)  # less flow as the pressures approach each other
    for join in (pneumatic.CRITICAL_PRESSURE_RATIO, pneumatic.SUBSONIC_LINEAR_RATIO):  # no step at either join
        below = pneumatic.orifice_flow_function(upstream, (join - 1e-10) * upstream, T)
        above = pneumatic.orifice_flow_function(upstream, (join + 1e-10) * upstream, T)
        assert above == pytest.approx(below, rel=3e-3)
    assert pneumatic.orifice_flow_function(3e5, 7e5, T) == pytest.approx(-pneumatic.orifice_flow_function(7e5, 3e5, T))
    choked = pneumatic.orifice_flow_function(upstream, 0.2 * upstream, T)
    assert choked == pytest.approx(pneumatic.CHOKED_FLOW_CONSTANT * upstream / math.sqrt(T))


def test_linear_valve_is_the_seeds_inside_its_range_and_stops_at_its_limits():
    psi, supply, band = 2e-4, 6e5, 1e4
    assert pneumatic.linear_valve_gain(3e5, 1.0, psi, supply, band) == psi
    assert pneumatic.linear_valve_gain(3e5, -1.0, psi, supply, band) == psi
    assert pneumatic.linear_valve_gain(supply, 1.0, psi, supply, band) == 0.0
    assert pneumatic.linear_valve_gain(supply - band / 2, 1.0, psi, supply, band) == pytest.approx(psi / 2)
    assert pneumatic.linear_valve_gain(0.0, -1.0, psi, supply, band) == 0.0


def test_servo_valve_flow_is_the_seeds_square_root_law_and_smooth_below_transition():
    area, cd, supply, rho, laminar = 5e-8, 0.61, 7e6, 870.0, 1e6
    pressure = 2e6
    expected = area * cd * math.sqrt(2 * (supply - pressure) / rho)
    assert hydraulic.servo_valve_gain(pressure, 1.0, area, cd, supply, 0.0, rho, laminar) == pytest.approx(expected)
    assert hydraulic.servo_valve_gain(pressure, -1.0, area, cd, supply, 0.0, rho, laminar) == pytest.approx(
        area * cd * math.sqrt(2 * pressure / rho))
    below = hydraulic.orifice_velocity(laminar * (1 - 1e-9), rho, laminar)
    above = hydraulic.orifice_velocity(laminar * (1 + 1e-9), rho, laminar)
    assert below == pytest.approx(above, rel=1e-8)
    assert hydraulic.orifice_velocity(-2e6, rho, laminar) == pytest.approx(-hydraulic.orifice_velocity(2e6, rho, laminar))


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


def test_chamber_coefficients_are_the_gas_law():
    """Pd = gamma/V (R T mdot - P_abs Vd): split into drift and the part per unit mass flow."""
    drift, per_flow = pneumatic.chamber_pressure_coefficients(5e5, 1e-4, 2e-3, 0.0, 0.05, 1.4, 287.0, 300.0)
    assert drift == pytest.approx(-1.4 / 1e-4 * 5e5 * 2e-3 * 0.05)
    assert per_flow == pytest.approx(1.4 / 1e-4 * 287.0 * 300.0)
    drift, per_flow = hydraulic.chamber_pressure_coefficients(2e-5, 1e-3, 0.0, 0.02, 1e9)
    assert drift == pytest.approx(-1e9 / 2e-5 * 1e-3 * 0.02)
    assert per_flow == pytest.approx(1e9 / 2e-5)
