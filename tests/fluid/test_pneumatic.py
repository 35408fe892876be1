"""Pneumatic valves (linear, ISO 6358 orifice) and the gas chamber (MODEL.md section 4)."""

import math

import numpy as np
import pytest

from famsim.fluid import pneumatic

T = 293.15


def test_orifice_constants_make_the_choked_and_subsonic_laws_meet():
    ratio = pneumatic.CRITICAL_PRESSURE_RATIO
    k = pneumatic.HEAT_CAPACITY_RATIO
    subsonic = pneumatic.SUBSONIC_FLOW_CONSTANT * ratio ** (1 / k) * math.sqrt(1 - ratio ** ((k - 1) / k))
    assert subsonic == pytest.approx(pneumatic.CHOKED_FLOW_CONSTANT, rel=2e-3)
    # and from the gas constant of air: C1 = sqrt(k/R (2/(k+1))^((k+1)/(k-1))), C2 = sqrt(2k/(R(k-1)))
    R = 287.058
    assert pneumatic.CHOKED_FLOW_CONSTANT == pytest.approx(
        math.sqrt(k / R * (2 / (k + 1)) ** ((k + 1) / (k - 1))), rel=2e-3
    )
    assert pneumatic.SUBSONIC_FLOW_CONSTANT == pytest.approx(math.sqrt(2 * k / (R * (k - 1))), rel=2e-3)


def test_orifice_flow_is_continuous_reversible_and_zero_at_balance():
    upstream = 7e5
    ratios = np.linspace(0.3, 1.0, 2001)
    flux = np.array([pneumatic.orifice_flow_function(upstream, r * upstream, T) for r in ratios])
    assert flux[-1] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.diff(flux) <= 1e-9)  # less flow as the pressures approach each other
    for join in (
        pneumatic.CRITICAL_PRESSURE_RATIO,
        pneumatic.SUBSONIC_LINEAR_RATIO,
    ):  # no step at either join
        below = pneumatic.orifice_flow_function(upstream, (join - 1e-10) * upstream, T)
        above = pneumatic.orifice_flow_function(upstream, (join + 1e-10) * upstream, T)
        assert above == pytest.approx(below, rel=3e-3)
    assert pneumatic.orifice_flow_function(3e5, 7e5, T) == pytest.approx(
        -pneumatic.orifice_flow_function(7e5, 3e5, T)
    )
    choked = pneumatic.orifice_flow_function(upstream, 0.2 * upstream, T)
    assert choked == pytest.approx(pneumatic.CHOKED_FLOW_CONSTANT * upstream / math.sqrt(T))


def test_linear_valve_is_the_seeds_inside_its_range_and_stops_at_its_limits():
    psi, supply, band = 2e-4, 6e5, 1e4
    assert pneumatic.linear_valve_gain(3e5, 1.0, psi, supply, band) == psi
    assert pneumatic.linear_valve_gain(3e5, -1.0, psi, supply, band) == psi
    assert pneumatic.linear_valve_gain(supply, 1.0, psi, supply, band) == 0.0
    assert pneumatic.linear_valve_gain(supply - band / 2, 1.0, psi, supply, band) == pytest.approx(psi / 2)
    assert pneumatic.linear_valve_gain(0.0, -1.0, psi, supply, band) == 0.0


def test_chamber_coefficients_are_the_gas_law():
    """Pd = gamma/V (R T mdot - P_abs Vd): split into drift and the part per unit mass flow."""
    drift, per_flow = pneumatic.chamber_pressure_coefficients(5e5, 1e-4, 2e-3, 0.0, 0.05, 1.4, 287.0, 300.0)
    assert drift == pytest.approx(-1.4 / 1e-4 * 5e5 * 2e-3 * 0.05)
    assert per_flow == pytest.approx(1.4 / 1e-4 * 287.0 * 300.0)


def test_orifice_valve_fills_from_supply_and_vents_to_atmosphere():
    """mdot = gain * u on each side: positive gain on both, so u > 0 fills and u < 0 vents."""
    area, cf, supply, atmosphere = 1.5e-7, 0.8, 6.2e5, 101_325.0
    fill = pneumatic.orifice_valve_gain(2e5, 1.0, area, cf, supply, atmosphere, T)
    vent = pneumatic.orifice_valve_gain(2e5, -1.0, area, cf, supply, atmosphere, T)
    assert fill == pytest.approx(
        cf * area * pneumatic.orifice_flow_function(supply + atmosphere, 2e5 + atmosphere, T)
    )
    assert vent == pytest.approx(cf * area * pneumatic.orifice_flow_function(2e5 + atmosphere, atmosphere, T))
    assert fill > 0 and vent > 0
    assert pneumatic.orifice_valve_gain(0.0, -1.0, area, cf, supply, atmosphere, T) == pytest.approx(
        0.0, abs=1e-15
    )
    assert pneumatic.orifice_valve_gain(supply, 1.0, area, cf, supply, atmosphere, T) == pytest.approx(
        0.0, abs=1e-15
    )


def test_chamber_with_a_stretching_braid_keeps_p_v_gamma():
    """With V = V(x, P), a closed chamber keeps P V^gamma: Pd V + gamma P (V_x xd + V_P Pd) = 0,
    so Pd = -gamma P V_x xd / (V + gamma P V_P)."""
    pressure, volume, v_x, v_p, velocity, gamma = 5e5, 1e-4, 2e-3, 3e-12, 0.05, 1.3
    drift, _ = pneumatic.chamber_pressure_coefficients(
        pressure, volume, v_x, v_p, velocity, gamma, 287.0, 300.0
    )
    assert drift == pytest.approx(
        -gamma * pressure * v_x * velocity / (volume + gamma * pressure * v_p), rel=1e-12
    )
