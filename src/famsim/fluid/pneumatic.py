"""Pneumatic chamber and valves [standard; seed 6.20-6.23 is the isothermal linear-valve case].

Chamber: a polytropic gas in the total volume ``V_t = V(L, b) + V_d``:

    Pd_abs = (gamma / V_t) (R T mdot - P_abs Vd_t)

``gamma = 1`` is isothermal (the seed), ``1.4`` adiabatic. ``P`` in force equations is gauge;
``P_abs = P + P_atm`` here. When the braid stretches with pressure the volume depends on
``P`` too, ``Vd_t = V_x xd + V_P Pd``, which this module folds in exactly:

    Pd (1 + gamma P_abs V_P / V_t) = (gamma / V_t) (R T mdot - P_abs V_x xd)

Valves return the mass flow per volt of command on one side of the valve (``side = +1``
filling from the supply, ``-1`` venting to the atmosphere), so that ``mdot = gain * u`` is
affine in ``u`` on each side, which is what the model-based control laws need.
"""

from __future__ import annotations

import math

from famsim._jit import njit

CRITICAL_PRESSURE_RATIO: float = 0.528
"""Downstream/upstream ratio at which an orifice chokes (air, k = 1.4)."""
CHOKED_FLOW_CONSTANT: float = 0.0404  # C1 [sqrt(K) s/m], ISO 6358 / Richer-Hurmuzlu, SI
SUBSONIC_FLOW_CONSTANT: float = 0.156  # C2 [sqrt(K) s/m]
HEAT_CAPACITY_RATIO: float = 1.4  # k of air, in the orifice equation
SUBSONIC_LINEAR_RATIO: float = 0.995
"""Above this pressure ratio the subsonic orifice flow is continued linearly to zero at
ratio 1. The exact law has an infinite slope there (``sqrt(1 - r^(2/7))``), which would make
the right-hand side non-Lipschitz as a chamber fills to its supply; the linear piece changes
the flow only within 0.5% of pressure equalization."""


@njit
def chamber_pressure_coefficients(
    pressure_abs: float,
    total_volume: float,
    volume_contraction_rate: float,
    volume_pressure_rate: float,
    velocity: float,
    polytropic_index: float,
    gas_constant: float,
    temperature: float,
):
    """``(drift [Pa/s], per_flow [Pa/kg])`` with ``Pd = drift + per_flow * mdot``.

    Parameters
    ----------
    pressure_abs : absolute pressure [Pa]
    total_volume : ``V_t`` [m^3]
    volume_contraction_rate : ``V_x = dV/dx`` [m^2]; equals ``A_G`` for a rigid braid, so it
        is positive below the neutral angle (contracting grows the volume)
    volume_pressure_rate : ``V_P = dV/dP`` [m^3/Pa] (braid stretch; zero for a rigid braid)
    velocity : ``xd`` [m/s]
    """
    # one division: gamma / (V_t + gamma P_abs V_P) equals gamma / V_t / (1 + gamma P_abs V_P / V_t)
    scale = polytropic_index / (total_volume + polytropic_index * pressure_abs * volume_pressure_rate)
    return -scale * pressure_abs * volume_contraction_rate * velocity, scale * gas_constant * temperature


@njit
def linear_valve_gain(
    pressure: float, side: float, flow_gain: float, supply_pressure: float, limit_band: float
) -> float:
    """Mass flow per volt [kg/(s V)] of the seed's linear valve ``mdot = Psi u`` [seed 6.23].

    [reconstructed limits] A real valve cannot fill above its supply nor vent below the
    atmosphere; the seed's linear law ignores both, so an open-loop square wave would drive
    the pressure without bound. The flow fades linearly to zero over ``limit_band`` [Pa]
    before either limit. Inside the working range it is exactly the seed's ``Psi``.
    """
    if side > 0.0:
        margin = supply_pressure - pressure
    else:
        margin = pressure
    fraction = min(max(margin / limit_band, 0.0), 1.0)
    return flow_gain * fraction


assert HEAT_CAPACITY_RATIO == 1.4  # _subsonic_shape's exponents are sevenths because of it
_EDGE_FLOW = (
    SUBSONIC_FLOW_CONSTANT
    * SUBSONIC_LINEAR_RATIO ** (1.0 / HEAT_CAPACITY_RATIO)
    * math.sqrt(1.0 - SUBSONIC_LINEAR_RATIO ** ((HEAT_CAPACITY_RATIO - 1.0) / HEAT_CAPACITY_RATIO))
)
"""The subsonic flux per unit ``P_up / sqrt(T)`` at :data:`SUBSONIC_LINEAR_RATIO`."""


@njit
def orifice_flow_function(upstream_abs: float, downstream_abs: float, temperature: float) -> float:
    """Mass flux per effective area [kg/(s m^2)] through an orifice, ISO 6358 form.

    Choked (``P_down / P_up <= 0.528``): ``C1 P_up / sqrt(T)``; subsonic:
    ``C2 (P_up / sqrt(T)) r^(1/k) sqrt(1 - r^((k-1)/k))``, continued linearly to zero above
    :data:`SUBSONIC_LINEAR_RATIO`. Flow reverses (negative) when downstream is higher.
    """
    direction = 1.0
    if downstream_abs > upstream_abs:
        direction = -1.0
        upstream_abs, downstream_abs = downstream_abs, upstream_abs
    scale = direction * upstream_abs / math.sqrt(temperature)
    ratio = downstream_abs / upstream_abs
    if ratio <= CRITICAL_PRESSURE_RATIO:
        return CHOKED_FLOW_CONSTANT * scale
    if ratio <= SUBSONIC_LINEAR_RATIO:
        return SUBSONIC_FLOW_CONSTANT * scale * _subsonic_shape(ratio)
    return scale * _EDGE_FLOW * (1.0 - ratio) / (1.0 - SUBSONIC_LINEAR_RATIO)


@njit
def _subsonic_shape(ratio: float) -> float:
    """``r^(1/k) sqrt(1 - r^((k-1)/k))`` for k = 1.4 = 7/5: both exponents (5/7 and 2/7) are
    powers of ``r^(1/7)``, so one logarithm and one exponential replace two general powers
    (this runs at every step of a filling or venting PAM)."""
    seventh = math.exp(math.log(ratio) * (1.0 / 7.0))
    two_sevenths = seventh * seventh
    return two_sevenths * two_sevenths * seventh * math.sqrt(1.0 - two_sevenths)


@njit
def valve_flow_function(
    upstream_abs: float, downstream_abs: float, temperature: float, critical_ratio: float
) -> float:
    """Mass flux per effective area [kg/(s m^2)] through a valve with its own critical
    pressure ratio ``b`` (ISO 6358-1:2013, the sonic conductance form) [standard; ``b`` of a
    real valve reconstructed, below].

    Choked (``r = P_down / P_up <= b``): ``C1 P_up / sqrt(T)``, the same choked flux as
    :func:`orifice_flow_function`, so that ``max_area`` keeps its meaning (the valve's sonic
    conductance expressed as an area); subsonic (``b < r < 1``):

        C1 (P_up / sqrt(T)) sqrt(1 - ((r - b) / (1 - b))^2)

    an ellipse that meets the choked flux at ``r = b`` and falls to zero at ``r = 1``. Above
    :data:`SUBSONIC_LINEAR_RATIO` it is continued linearly to zero, as the ideal nozzle's law
    is (the exact ellipse has an infinite slope at ``r = 1``). Flow reverses (negative) when
    downstream is higher.

    An ideal convergent nozzle has ``b = 0.528`` (:func:`orifice_flow_function`, the
    Saint-Venant law); a valve's internal passages choke later: ISO 6358 datasheets give
    ``b`` of 0.2-0.45 for spool and poppet valves (0.3 is typical of a 5/3 proportional spool
    valve). The seed names no valve, so the stand's ``b`` is a datasheet-typical value,
    not the seed's. A lower ``b`` lowers the flow near pressure equalisation (the end of a
    filling stroke, the venting of a chamber near atmospheric pressure) at the same choked
    capacity.
    """
    direction = 1.0
    if downstream_abs > upstream_abs:
        direction = -1.0
        upstream_abs, downstream_abs = downstream_abs, upstream_abs
    choked = direction * CHOKED_FLOW_CONSTANT * upstream_abs / math.sqrt(temperature)
    ratio = downstream_abs / upstream_abs
    if ratio <= critical_ratio:
        return choked
    if ratio <= SUBSONIC_LINEAR_RATIO:
        return choked * _elliptic_shape(ratio, critical_ratio)
    edge = _elliptic_shape(SUBSONIC_LINEAR_RATIO, critical_ratio)
    return choked * edge * (1.0 - ratio) / (1.0 - SUBSONIC_LINEAR_RATIO)


@njit
def _elliptic_shape(ratio: float, critical_ratio: float) -> float:
    """``sqrt(1 - ((r - b) / (1 - b))^2)``: ISO 6358's subsonic share of the choked flow."""
    reduced = (ratio - critical_ratio) / (1.0 - critical_ratio)
    return math.sqrt(max(1.0 - reduced * reduced, 0.0))


@njit
def orifice_valve_gain(
    pressure: float,
    side: float,
    area_gain: float,
    discharge_coefficient: float,
    supply_pressure: float,
    atmospheric_pressure: float,
    temperature: float,
    critical_ratio: float = 0.0,
) -> float:
    """Mass flow per volt [kg/(s V)] of a proportional valve whose effective area is
    ``area_gain |u|`` [m^2]: filling from ``supply_pressure`` (gauge) for ``side = +1``,
    venting to the atmosphere for ``side = -1``. ``mdot = gain * u`` on either side.

    ``critical_ratio`` ``b``: 0 (the default) is the ideal nozzle's law
    (:func:`orifice_flow_function`); a positive ``b`` the valve's own, ISO 6358's form
    (:func:`valve_flow_function`, a realistic stand's effect)."""
    chamber = pressure + atmospheric_pressure
    if critical_ratio > 0.0:
        if side > 0.0:
            flux = valve_flow_function(
                supply_pressure + atmospheric_pressure, chamber, temperature, critical_ratio
            )
        else:
            flux = valve_flow_function(chamber, atmospheric_pressure, temperature, critical_ratio)
        return discharge_coefficient * area_gain * flux
    if side > 0.0:
        flux = orifice_flow_function(supply_pressure + atmospheric_pressure, chamber, temperature)
    else:
        flux = orifice_flow_function(chamber, atmospheric_pressure, temperature)
    return discharge_coefficient * area_gain * flux
