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


def _solve(residual, guess: float) -> float:
    """A root of ``residual`` near ``guess`` by Newton's method with a numerical slope."""
    value = guess
    for _ in range(60):
        step = 1e-6 * abs(value)
        slope = (residual(value + step) - residual(value - step)) / (2 * step)
        change = residual(value) / slope
        value -= change
        if abs(change) < 1e-15 * abs(value):
            break
    return value


def test_chamber_coefficients_are_the_rate_of_a_closed_polytropic_chamber():
    """Closed (no flow), moving and stretching: P_abs V^gamma stays at its value while the
    volume V(t) = V0 + V_x xd t + V_P (P(t) - P0) changes. P(t) is solved from that here at
    t = +-h and differenced; the drift must be that rate."""
    absolute, volume, v_x, v_p, velocity = 4e5, 1e-4, 2e-3, 3e-12, 0.05
    for gamma, compliance in ((1.0, 0.0), (1.4, 0.0), (1.3, v_p)):
        kept = absolute * volume**gamma

        def pressure_at(t, gamma=gamma, compliance=compliance, kept=kept):
            return _solve(
                lambda P: P * (volume + v_x * velocity * t + compliance * (P - absolute)) ** gamma - kept,
                absolute,
            )

        h = 1e-5
        rate = (pressure_at(h) - pressure_at(-h)) / (2 * h)
        drift, _ = pneumatic.chamber_pressure_coefficients(
            absolute, volume, v_x, compliance, velocity, gamma, 287.0, 300.0
        )
        assert drift == pytest.approx(rate, rel=1e-7), gamma
        assert drift < 0.0  # a growing volume lowers the pressure


def test_chamber_coefficients_are_the_rate_of_an_isothermal_filling():
    """Isothermal gas filling a rigid, then a stretching, chamber: P_abs V = m R T with
    m(t) = m0 + mdot t; the rate per unit mass flow must be that of P(t) solved here."""
    absolute, volume, mdot, gas, temperature = 3e5, 8e-5, 2e-4, 287.0, 293.0
    mass = absolute * volume / (gas * temperature)
    for compliance in (0.0, 4e-12):

        def pressure_at(t, compliance=compliance):
            return _solve(
                lambda P: P * (volume + compliance * (P - absolute)) - (mass + mdot * t) * gas * temperature,
                absolute,
            )

        h = 1e-4
        rate = (pressure_at(h) - pressure_at(-h)) / (2 * h)
        drift, per_flow = pneumatic.chamber_pressure_coefficients(
            absolute, volume, 0.0, compliance, 0.0, 1.0, gas, temperature
        )
        assert drift == 0.0
        assert per_flow * mdot == pytest.approx(rate, rel=1e-7)


def test_an_adiabatic_filling_raises_the_pressure_gamma_times_faster():
    """Energy balance of a rigid chamber filled with gas at T: d(P V)/dt / (gamma - 1)
    = gamma R T mdot / (gamma - 1), so Pd = gamma R T mdot / V (gamma times the isothermal)."""
    args = (3e5, 8e-5, 0.0, 0.0, 0.0)
    _, isothermal = pneumatic.chamber_pressure_coefficients(*args, 1.0, 287.0, 293.0)
    _, adiabatic = pneumatic.chamber_pressure_coefficients(*args, 1.4, 287.0, 293.0)
    assert isothermal == pytest.approx(287.0 * 293.0 / 8e-5, rel=1e-14)
    assert adiabatic == pytest.approx(1.4 * isothermal, rel=1e-14)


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


@pytest.mark.parametrize("b", [0.2, 0.3, 0.45])
def test_valve_with_its_own_critical_ratio_is_iso_6358(b):
    upstream = 7e5
    choked = pneumatic.CHOKED_FLOW_CONSTANT * upstream / math.sqrt(T)
    # choked below b, the same choked flux as the ideal nozzle's
    assert pneumatic.valve_flow_function(upstream, 0.9 * b * upstream, T, b) == pytest.approx(choked)
    # ISO 6358's ellipse by hand at r = (1 + b) / 2: sqrt(1 - 0.5^2) of the choked flux
    middle = pneumatic.valve_flow_function(upstream, (1 + b) / 2 * upstream, T, b)
    assert middle == pytest.approx(choked * math.sqrt(0.75), rel=1e-12)
    ratios = np.linspace(0.05, 1.0, 4001)
    flux = np.array([pneumatic.valve_flow_function(upstream, r * upstream, T, b) for r in ratios])
    assert flux[-1] == pytest.approx(0.0, abs=1e-12) and np.all(np.diff(flux) <= 1e-9)
    for join in (b, pneumatic.SUBSONIC_LINEAR_RATIO):  # continuous at the choke and the linear piece
        below = pneumatic.valve_flow_function(upstream, (join - 1e-10) * upstream, T, b)
        above = pneumatic.valve_flow_function(upstream, (join + 1e-10) * upstream, T, b)
        assert above == pytest.approx(below, rel=1e-5)
    assert pneumatic.valve_flow_function(3e5, 7e5, T, b) == pytest.approx(
        -pneumatic.valve_flow_function(7e5, 3e5, T, b)
    )


def test_a_lower_critical_ratio_passes_less_near_equalisation_and_zero_is_the_ideal_law():
    upstream = 7e5
    ideal = pneumatic.orifice_flow_function(upstream, 0.8 * upstream, T)
    real = pneumatic.valve_flow_function(upstream, 0.8 * upstream, T, 0.3)
    assert real < 0.9 * ideal  # 0.70 of the choked flux against the nozzle's 0.82
    args = (2e5, -1.0, 1e-7, 0.8, 6e5, 101325.0, T)
    assert pneumatic.orifice_valve_gain(*args) == pneumatic.orifice_valve_gain(*args, 0.0)
    assert pneumatic.orifice_valve_gain(*args, 0.3) == pytest.approx(
        0.8 * 1e-7 * pneumatic.valve_flow_function(2e5 + 101325.0, 101325.0, T, 0.3)
    )
