"""Hydraulic chamber and servo valve [seed 6.35-6.37; reconstructed 4.66/4.67].

Chamber: ``Pd = (beta / V_t) (Q - Vd_t)`` with ``V_t = V(L, b) + V_d`` and, with a
stretching braid, ``Vd_t = V_x xd + V_P Pd``:

    Pd (1 + beta V_P / V_t) = (beta / V_t) (Q - V_x xd)

Servo valve: ``Q = K_av u C_D sqrt(2 dP / rho)``, ``dP = P_s - P`` for ``u >= 0`` and
``dP = P - P_t`` for ``u < 0``. Below the laminar transition ``dP_lam`` the square root is
replaced by the straight line through the origin that meets it at ``dP_lam``, so the
right-hand side stays Lipschitz as the chamber approaches supply or tank pressure; a
negative ``dP`` (chamber above supply) gives reverse flow.
"""

from __future__ import annotations

import math

from famsim._jit import njit


@njit
def chamber_pressure_coefficients(
    total_volume: float,
    volume_contraction_rate: float,
    volume_pressure_rate: float,
    velocity: float,
    bulk_modulus: float,
):
    """``(drift [Pa/s], per_flow [Pa/m^3])`` with ``Pd = drift + per_flow * Q``.

    ``total_volume`` ``V_t`` [m^3], ``volume_contraction_rate`` ``V_x`` [m^2],
    ``volume_pressure_rate`` ``V_P`` [m^3/Pa], ``velocity`` ``xd`` [m/s], ``bulk_modulus`` [Pa].
    """
    scale = bulk_modulus / total_volume / (1.0 + bulk_modulus * volume_pressure_rate / total_volume)
    return -scale * volume_contraction_rate * velocity, scale


@njit
def effective_bulk_modulus(
    pressure_abs: float, liquid_modulus: float, air_fraction: float, atmospheric_pressure: float
) -> float:
    """Bulk modulus [Pa] of oil carrying entrained air [standard; e.g. Merritt, Hydraulic
    Control Systems; isothermal air].

    ``air_fraction`` ``X0`` is the free-air volume fraction at atmospheric pressure. At
    absolute pressure ``P`` the air occupies ``X0 P_atm / P`` of its atmospheric volume, and
    the mixture's compliance is the volume-weighted sum of the two:

        beta_eff = beta_l (1 - X0 + X0 P_atm/P) / (1 - X0 + X0 P_atm/P * beta_l / P)

    It equals ``beta_l`` for ``X0 = 0`` and tends to it at high pressure; near atmospheric
    pressure a fraction of a percent of air lowers it by orders of magnitude, which is what
    keeps a suddenly opened HAM from ringing its oil column into cavitation. It falls to zero
    with the absolute pressure, so the pressure cannot be driven below vacuum.
    """
    if air_fraction <= 0.0:
        return liquid_modulus
    absolute = max(pressure_abs, 1.0)
    air = air_fraction * atmospheric_pressure / absolute
    liquid = 1.0 - air_fraction
    return liquid_modulus * (liquid + air) / (liquid + air * liquid_modulus / absolute)


@njit
def orifice_velocity(pressure_drop: float, density: float, laminar_pressure_drop: float) -> float:
    """``sqrt(2 dP / rho)`` [m/s], signed with ``dP`` [Pa], linear below ``dP_lam``."""
    magnitude = abs(pressure_drop)
    if magnitude >= laminar_pressure_drop:
        return math.copysign(math.sqrt(2.0 * magnitude / density), pressure_drop)
    return pressure_drop * math.sqrt(2.0 / (density * laminar_pressure_drop))


@njit
def servo_valve_gain(
    pressure: float,
    side: float,
    area_gain: float,
    discharge_coefficient: float,
    supply_pressure: float,
    tank_pressure: float,
    density: float,
    laminar_pressure_drop: float,
) -> float:
    """Volume flow per volt [m^3/(s V)]: ``Q = gain * u`` on the given side of the valve."""
    if side > 0.0:
        drop = supply_pressure - pressure
    else:
        drop = pressure - tank_pressure
    return area_gain * discharge_coefficient * orifice_velocity(drop, density, laminar_pressure_drop)
