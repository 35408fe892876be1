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


def _solve(residual, guess: float) -> float:
    """A root of ``residual`` near ``guess`` by Newton's method with a numerical slope."""
    value = guess
    for _ in range(60):
        step = 1e-7 * abs(value)
        slope = (residual(value + step) - residual(value - step)) / (2 * step)
        change = residual(value) / slope
        value -= change
        if abs(change) < 1e-15 * abs(value):
            break
    return value


def test_chamber_coefficients_are_the_rate_of_a_liquid_of_constant_bulk_modulus():
    """A liquid with beta = rho dP/drho (rho = rho0 exp((P - P0)/beta)) flowing in at Q into
    a chamber V(t) = V0 + V_x xd t + V_P (P - P0): its mass rho V grows by rho Q. P(t) is
    solved from the mass here at t = +-h and differenced; drift + per_flow Q must be that rate."""
    pressure, volume, v_x, velocity, modulus, flow = 3e6, 2e-5, 1e-3, 0.02, 1e9, 4e-6
    for compliance in (0.0, 5e-15):

        def pressure_at(t, compliance=compliance):
            def residual(P):
                density = math.exp((P - pressure) / modulus)  # relative to rho0
                return density * (volume + v_x * velocity * t + compliance * (P - pressure)) - (
                    volume + flow * t
                )  # rho0 V0 + rho0 Q t: the mass that came in, first order in t

            return _solve(residual, pressure)

        h = 1e-6
        rate = (pressure_at(h) - pressure_at(-h)) / (2 * h)
        drift, per_flow = hydraulic.chamber_pressure_coefficients(volume, v_x, compliance, velocity, modulus)
        assert drift + per_flow * flow == pytest.approx(rate, rel=1e-6), compliance
        assert drift < 0.0 < per_flow
