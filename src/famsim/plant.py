"""The muscle and its load: forces, chamber, valve and affine form (MODEL.md sections 3-5).

These are the physics both rigs are built from (:mod:`famsim.rigs.slider`, one muscle on a
slider; :mod:`famsim.rigs.antagonist`, two on a joint). Every function takes the compiled
parameters ``p`` of one muscle and its load (:meth:`famsim.params.PlantParameters.compiled`)
and reads them by name; which models it combines is chosen by ``p.tube.model``,
``p.friction.model``, ``p.fluid.kind`` and ``p.valve.model``. Along the contraction
``x = L0 - L`` the load obeys

    M xdd = F_G(P, L) - F_s(x, P) - c xd - F_f(v_rel, P) - F_ext(t, x)

``F_ext`` is the external tension on the muscle: gravity by mounting, the environment spring
``k_env (x - x_env)`` and the scripted disturbance. Unless the piecewise stiffness is chosen,
``x = 0`` is a hard stop: the seed's integrators are limited to ``0 <= x`` (the rig applies
it). The command ``u`` [V] is clipped to ``[-u_max, u_max]`` by the valve.
"""

from __future__ import annotations

import math

from famsim._jit import njit
from famsim.fluid import hydraulic, pneumatic, supply
from famsim.geometry import (
    gaylord_area,
    minimum_length,
    volume,
    volume_braid_derivative,
    volume_length_derivative,
)
from famsim.muscle.braid import braid_axial_stiffness, stretched_braid_length, stretched_braid_sensitivities
from famsim.muscle.end_effects import corrected_area, corrected_volume
from famsim.muscle.friction import (
    FRICTION_COULOMB,
    FRICTION_SEED,
    friction_force,
    friction_force_limit,
    guide_friction_force,
    relative_braid_velocity,
)
from famsim.muscle.mullins import softening_factor
from famsim.muscle.stiffness import c3_constraint_force, linear_tube_force, mooney_rivlin_force, yeoh_force

PLANT_KINDS: dict[str, str] = {
    "pam-linear": "seed 6.19-6.23: linear tube stiffness, no friction, pneumatic chamber",
    "ham-linear": "seed 6.34-6.37: linear tube stiffness, braid friction, hydraulic chamber",
    "full": "Mooney-Rivlin tube with C3, friction and braid deformation, with either fluid",
    "custom": "any other combination of the models",
}
"""The named plants of MODEL.md; all are this one rhs with different model slots."""

# model codes as plain ints, for the compiled dispatch (same values as the enums in params)
_LINEAR_TUBE, _MOONEY_RIVLIN, _PIECEWISE = 0, 1, 2
PIECEWISE_STIFFNESS = _PIECEWISE
_PNEUMATIC, _HYDRAULIC = 0, 1
_LINEAR_VALVE, _ORIFICE_VALVE, _SERVO_VALVE = 0, 1, 2
_NO_FRICTION = 0

# central-difference steps for the affine form's partial derivatives, relative to the
# natural scale of each variable: about eps^(1/3), the step that balances truncation
# against round-off for a smooth function
_RELATIVE_STEP = 1e-6
_TIME_STEP = 1e-7  # s
# the velocity partial is analytic (see _velocity_partial)


def plant_kind(parameters) -> str:  # noqa: ANN001 - PlantParameters (import cycle)
    """Which of :data:`PLANT_KINDS` a set of parameters is."""
    from famsim.params import FluidKind, FrictionModel, StiffnessModel

    tube, friction, fluid = parameters.tube.model, parameters.friction.model, parameters.fluid.kind
    if tube == StiffnessModel.LINEAR and not parameters.braid.deformation:
        if fluid == FluidKind.PNEUMATIC and friction == FrictionModel.NONE:
            return "pam-linear"
        if fluid == FluidKind.HYDRAULIC:
            return "ham-linear"
    if tube != StiffnessModel.LINEAR and friction != FrictionModel.NONE and parameters.braid.deformation:
        return "full"
    return "custom"


@njit
def braid_state(contraction: float, pressure: float, p):
    """``(L [m], b [m])``: current length and (possibly stretched) fibre length."""
    length = p.geometry.relaxed_length - contraction
    braid_length = p.geometry.braid_length
    if p.braid.deformation:
        stiffness = braid_axial_stiffness(
            p.geometry.turns, p.braid.fiber_count, p.braid.fiber_area, p.braid.fiber_modulus
        )
        braid_length = stretched_braid_length(pressure, length, braid_length, stiffness)
    return length, braid_length


@njit
def tube_force(contraction: float, pressure: float, length: float, braid_length: float, p) -> float:
    """Tube stiffness force ``F_s`` [N] resisting contraction, by the chosen model."""
    model = p.tube.model
    if model == _LINEAR_TUBE:
        return linear_tube_force(contraction, p.tube.stiffness)
    constraint = c3_constraint_force(
        pressure, length, braid_length, p.geometry.turns, p.tube.wall_thickness, p.tube.c3
    )
    if model == _PIECEWISE and contraction <= 0.0:
        return linear_tube_force(contraction, p.tube.extension_stiffness) + constraint
    elastic = mooney_rivlin_force(
        length,
        braid_length,
        p.geometry.turns,
        p.geometry.relaxed_length,
        p.geometry.relaxed_diameter,
        p.tube.wall_thickness,
        p.tube.c1,
        p.tube.c2,
    )
    if p.tube.c20 != 0.0:  # Yeoh's second-order term (famsim.muscle.stiffness)
        elastic += yeoh_force(
            length,
            braid_length,
            p.geometry.turns,
            p.geometry.relaxed_length,
            p.geometry.relaxed_diameter,
            p.tube.wall_thickness,
            p.tube.c20,
        )
    if p.mullins.r > 0.0:  # Ogden-Roxburgh softening after a prior loading (famsim.muscle.mullins)
        elastic *= softening_factor(
            contraction,
            p.mullins.prior_contraction,
            length,
            braid_length,
            p.geometry.turns,
            p.geometry.relaxed_length,
            p.geometry.relaxed_diameter,
            p.tube.c1,
            p.tube.c2,
            p.mullins.r,
            p.mullins.m,
            p.mullins.beta,
        )
    return elastic + constraint


@njit
def damping_coefficient(contraction: float, p) -> float:
    """Viscous damping [N s/m] at ``contraction`` [m]: the load's, or the piecewise tube's
    extension damping while the muscle is stretched past its rest length (``x < 0``)."""
    if p.tube.model == _PIECEWISE and contraction < 0.0:
        return p.tube.extension_damping
    return p.load.damping


@njit
def muscle_force_at(
    contraction: float,
    velocity: float,
    pressure: float,
    length: float,
    braid_length: float,
    p,
) -> float:
    """:func:`muscle_force` for a braid state ``(L, b)`` the caller already has."""
    if p.ends.model == 0:
        actuation = pressure * gaylord_area(length, braid_length, p.geometry.turns)
    else:  # end effects and non-ideal geometry (famsim.muscle.end_effects)
        actuation = pressure * corrected_area(
            p.ends.model,
            length,
            braid_length,
            p.geometry.turns,
            p.geometry.relaxed_length,
            p.ends.factor,
            p.tube.wall_thickness,
            p.geometry.relaxed_diameter,
            p.ends.deficit,
            p.ends.decay,
        )
    damping = damping_coefficient(contraction, p)
    friction = 0.0
    model = p.friction.model
    if model != _NO_FRICTION:  # the sliding velocity costs a square root and a division
        sliding = relative_braid_velocity(velocity, length, braid_length)
        friction = friction_force(
            model,
            pressure,
            sliding,
            p.friction.coefficient,
            p.friction.contact_points,
            p.friction.contact_area,
            p.friction.smoothing_velocity,
        )
    return (
        actuation - tube_force(contraction, pressure, length, braid_length, p) - damping * velocity - friction
    )


@njit
def muscle_force(contraction: float, velocity: float, pressure: float, p) -> float:
    """Force of the muscle on its load along the contraction [N]: ``F_G - F_s - c xd - F_f``."""
    length, braid_length = braid_state(contraction, pressure, p)
    return muscle_force_at(contraction, velocity, pressure, length, braid_length, p)


@njit
def disturbance_tension(time: float, p) -> float:
    """Scripted external tension [N] at ``time`` [s]: linear between points, held outside."""
    count = p.load.disturbance_times_count
    if count == 0:
        return 0.0
    return _tabulated_tension(time, count, p)


@njit(inline="never")
def _tabulated_tension(time: float, count: int, p) -> float:
    times, tensions = p.load.disturbance_times, p.load.disturbance_tensions
    if time <= times[0]:
        return tensions[0]
    for index in range(1, count):
        end = times[index]
        if time < end:
            start = times[index - 1]
            low = tensions[index - 1]
            high = tensions[index]
            return low + (time - start) / (end - start) * (high - low)
    return tensions[count - 1]


@njit
def interaction_force(time: float, contraction: float, p) -> float:
    """Force through the load cell [N], tension positive: environment spring plus disturbance."""
    spring = p.load.environment_stiffness * (contraction - p.load.environment_rest_contraction)
    return spring + disturbance_tension(time, p)


@njit
def net_force(time: float, contraction: float, velocity: float, pressure: float, p) -> float:
    """Net force on the moving mass along the contraction [N], ignoring the hard stop."""
    external = p.load.gravity_force + interaction_force(time, contraction, p)
    return muscle_force(contraction, velocity, pressure, p) - external


@njit
def acceleration(time: float, contraction: float, velocity: float, pressure: float, p) -> float:
    """``xdd`` [m/s^2], held at zero while the mass rests on the hard stop at ``x = 0``."""
    return _stopped_acceleration(
        contraction, velocity, net_force(time, contraction, velocity, pressure, p), p
    )


@njit
def _stopped_acceleration(contraction: float, velocity: float, force: float, p) -> float:
    """``xdd`` [m/s^2], held at zero while the mass rests on a stop it is pushed against: the
    hard stop at ``x = 0`` (unless the tube is piecewise) and the end stop at
    ``contraction_stop`` (when there is one). A stand's guide friction
    (``load.guide_friction``, off on the ideal stand) acts on ``force`` first: it is the
    stand's, not the muscle's, so it is outside the muscle force and its affine form."""
    if p.load.guide_friction > 0.0:
        force -= guide_friction_force(
            velocity,
            p.load.guide_friction,
            p.load.guide_breakaway,
            p.load.stribeck_velocity,
            p.load.stick_velocity,
        )
    if p.tube.model != _PIECEWISE and contraction <= 0.0 and velocity <= 0.0 and force < 0.0:
        return 0.0
    stop = p.contraction_stop
    if stop > 0.0 and contraction >= stop and velocity >= 0.0 and force > 0.0:
        return 0.0
    return force / p.load.moving_mass


@njit
def chamber_volume_at(contraction: float, pressure: float, length: float, braid_length: float, p):
    """``(V_t [m^3], dV/dx [m^2], dV/dP [m^3/Pa])`` of the chamber, dead volume included."""
    turns = p.geometry.turns
    if p.ends.model == 0:
        total = volume(length, braid_length, turns) + p.dead_volume
        along_length = volume_length_derivative(length, braid_length, turns)
    else:  # the same corrected volume whose -dV/dL is the force's area (famsim.muscle.end_effects);
        # the braid-stretch sensitivity below stays Gaylord's (a second-order term)
        model = p.ends.model
        total = (
            corrected_volume(
                model,
                length,
                braid_length,
                turns,
                p.geometry.relaxed_length,
                p.ends.factor,
                p.tube.wall_thickness,
                p.geometry.relaxed_diameter,
                p.ends.deficit,
                p.ends.decay,
            )
            + p.dead_volume
        )
        along_length = -corrected_area(
            model,
            length,
            braid_length,
            turns,
            p.geometry.relaxed_length,
            p.ends.factor,
            p.tube.wall_thickness,
            p.geometry.relaxed_diameter,
            p.ends.deficit,
            p.ends.decay,
        )
    if p.braid.deformation:
        stiffness = braid_axial_stiffness(
            turns, p.braid.fiber_count, p.braid.fiber_area, p.braid.fiber_modulus
        )
        braid_per_pressure, braid_per_length = stretched_braid_sensitivities(
            pressure, length, braid_length, stiffness
        )
        along_braid = volume_braid_derivative(length, braid_length, turns)
        return total, -(along_length + along_braid * braid_per_length), along_braid * braid_per_pressure
    return total, -along_length, 0.0


@njit
def chamber_volume(contraction: float, pressure: float, p):
    """``(V_t [m^3], dV/dx [m^2], dV/dP [m^3/Pa])`` at a contraction [m] and pressure [Pa]."""
    length, braid_length = braid_state(contraction, pressure, p)
    return chamber_volume_at(contraction, pressure, length, braid_length, p)


@njit
def valve_gain(pressure: float, side: float, p, opening: float = 0.0) -> float:
    """Flow per volt on one side of the valve: kg/(s V) pneumatic, m^3/(s V) hydraulic.

    ``opening`` ``|u|/u_max`` (0-1) is what the supply's droop depends on
    (:mod:`famsim.fluid.supply`; the valve's ``supply_droop``, 0 by default, and its
    ``flow_asymmetry`` are the stand's flow-side effects, both off by default; so is an
    orifice valve's own ``critical_pressure_ratio``, :func:`famsim.fluid.pneumatic.valve_flow_function`)."""
    model = p.valve.model
    supply_pressure = p.fluid.supply_pressure
    if side > 0.0 and p.valve.supply_droop != 0.0:
        supply_pressure = supply.drooped_supply(supply_pressure, p.valve.supply_droop, opening)
    if model == _LINEAR_VALVE:
        gain = pneumatic.linear_valve_gain(
            pressure, side, p.valve.flow_gain, supply_pressure, p.valve.limit_band
        )
    elif model == _ORIFICE_VALVE:
        gain = pneumatic.orifice_valve_gain(
            pressure,
            side,
            p.valve.area_gain,
            p.valve.discharge_coefficient,
            supply_pressure,
            p.fluid.atmospheric_pressure,
            p.fluid.temperature,
            p.valve.critical_pressure_ratio,
        )
    else:
        gain = hydraulic.servo_valve_gain(
            pressure,
            side,
            p.valve.area_gain,
            p.valve.discharge_coefficient,
            supply_pressure,
            p.fluid.tank_pressure,
            p.fluid.density,
            p.valve.laminar_pressure_drop,
        )
    if p.valve.flow_asymmetry != 0.0:
        gain *= supply.asymmetry_factor(side, p.valve.flow_asymmetry)
    return gain


@njit
def pressure_rate_coefficients_at(
    contraction: float,
    velocity: float,
    pressure: float,
    side: float,
    length: float,
    braid_length: float,
    p,
    opening: float = 0.0,
):
    """:func:`pressure_rate_coefficients` for a braid state ``(L, b)`` the caller already has
    (``opening`` ``|u|/u_max``: for the supply's droop, :func:`valve_gain`)."""
    total, per_contraction, per_pressure = chamber_volume_at(contraction, pressure, length, braid_length, p)
    if p.fluid.kind == _PNEUMATIC:
        drift, per_flow = pneumatic.chamber_pressure_coefficients(
            pressure + p.fluid.atmospheric_pressure,
            total,
            per_contraction,
            per_pressure,
            velocity,
            p.fluid.polytropic_index,
            p.fluid.gas_constant,
            p.fluid.temperature,
        )
    else:
        modulus = hydraulic.effective_bulk_modulus(
            pressure + p.fluid.atmospheric_pressure,
            p.fluid.bulk_modulus,
            p.fluid.air_fraction,
            p.fluid.atmospheric_pressure,
        )
        drift, per_flow = hydraulic.chamber_pressure_coefficients(
            total,
            per_contraction,
            per_pressure,
            velocity,
            modulus,
        )
    return drift, per_flow * valve_gain(pressure, side, p, opening)


@njit
def pressure_rate_coefficients(contraction: float, velocity: float, pressure: float, side: float, p):
    """``(a [Pa/s], b [Pa/(s V)])`` with ``Pd = a + b u`` on the given side of the valve."""
    length, braid_length = braid_state(contraction, pressure, p)
    return pressure_rate_coefficients_at(contraction, velocity, pressure, side, length, braid_length, p)


@njit
def saturate_command(command: float, p) -> float:
    """The command [V] the valve acts on: clipped to ``[-u_max, u_max]``."""
    limit = p.valve.max_command
    return min(max(command, -limit), limit)


@njit
def derivatives(time: float, contraction: float, velocity: float, pressure: float, command: float, p):
    """``(xd [m/s], xdd [m/s^2], Pd [Pa/s])`` at a state, for command ``command`` [V]."""
    command = saturate_command(command, p)
    side = 1.0 if command >= 0.0 else -1.0
    length, braid_length = braid_state(contraction, pressure, p)
    drift, gain = pressure_rate_coefficients_at(
        contraction, velocity, pressure, side, length, braid_length, p, abs(command) / p.valve.max_command
    )
    external = p.load.gravity_force + interaction_force(time, contraction, p)
    force = muscle_force_at(contraction, velocity, pressure, length, braid_length, p) - external
    return velocity, _stopped_acceleration(contraction, velocity, force, p), drift + gain * command


# status codes shared with famsim.simulate.Status
STATUS_SUCCESS, STATUS_NON_FINITE, STATUS_NEGATIVE_PRESSURE, STATUS_BRAID_LIMIT = 0, 1, 2, 3


@njit
def muscle_limits(contraction: float, pressure: float, p) -> int:
    """0 while one muscle is in its physical range at ``contraction`` [m] and gauge
    ``pressure`` [Pa], otherwise the code of the first limit it breaks (vacuum, a
    non-finite braid, the braid's neutral angle); every rig checks its muscles with it."""
    if pressure + p.fluid.atmospheric_pressure < 0.0:
        return STATUS_NEGATIVE_PRESSURE
    length, braid_length = braid_state(contraction, pressure, p)
    if not math.isfinite(braid_length):
        return STATUS_NON_FINITE
    if length <= minimum_length(braid_length):
        return STATUS_BRAID_LIMIT
    return STATUS_SUCCESS


@njit(inline="never")
def _outlined_net_force(time: float, contraction: float, velocity: float, pressure: float, p) -> float:
    """:func:`net_force` compiled once and called, not inlined: the affine form takes eight
    differences of it, and eight inlined copies of the whole force model cost half a
    minute of compilation."""
    return net_force(time, contraction, velocity, pressure, p)


@njit(inline="never")
def _velocity_partial(contraction: float, velocity: float, pressure: float, p) -> float:
    """``dF/dxd`` [N s/m] of :func:`net_force`, analytic: the force depends on the velocity
    only through the damping ``c xd`` and the friction ``F_f(v_rel)``, with
    ``v_rel = xd (1 + L / sqrt(b^2 - L^2))`` linear in ``xd`` (``L`` and ``b`` do not depend on
    it), so ``dF/dxd = -c - F_f'(v_rel) dv_rel/dxd``. The seed's friction is linear in
    ``v_rel`` (slope ``mu_k N A_b P``); the Coulomb form's slope is
    ``mu_k N A_b P (1 - tanh^2(v_rel / v_s)) / v_s``.

    The central difference with an absolute step of 1e-7 m/s (``_VELOCITY_STEP``) used
    before limited ``f`` to about 1e-8 of its largest term (round-off ``eps |F| / h``); a new
    friction form needs its slope here.
    """
    damping = damping_coefficient(contraction, p)
    model = p.friction.model
    if model == _NO_FRICTION:
        return -damping
    length, braid_length = braid_state(contraction, pressure, p)
    per_velocity = relative_braid_velocity(1.0, length, braid_length)  # dv_rel/dxd
    if model == FRICTION_SEED:  # linear in v_rel: its value at v_rel = 1 m/s is the slope
        slope = friction_force(
            model,
            pressure,
            1.0,
            p.friction.coefficient,
            p.friction.contact_points,
            p.friction.contact_area,
            p.friction.smoothing_velocity,
        )
    else:  # Coulomb's form (friction_force reads every code but none and the seed's as it)
        smoothing = p.friction.smoothing_velocity
        ratio = math.tanh(velocity * per_velocity / smoothing)
        limit = friction_force_limit(
            FRICTION_COULOMB,
            pressure,
            p.friction.coefficient,
            p.friction.contact_points,
            p.friction.contact_area,
        )
        slope = limit * (1.0 - ratio * ratio) / smoothing
    return -damping - slope * per_velocity


@njit
def affine_form_sides(time: float, contraction: float, velocity: float, accel: float, pressure: float, p):
    """``(f [m/s^3], g_fill, g_vent [m/(s^3 V)])`` with ``xddd = f + g u`` [MODEL.md section 5],
    ``g`` on the filling (``u >= 0``) and the venting side of the valve.

    Differentiating ``M xdd = F(t, x, xd, P)`` and substituting ``Pd = a + b u``:

        M xddd = F_t + F_x xd + F_xd xdd + F_P (a + b u)

    The partial derivatives of the plant's own force are taken by central differences, so
    every model (and any a user adds) gets its affine form without hand-typed formulas.
    ``accel`` is the acceleration the caller has (measured, estimated, or the model's own);
    a law picks the side by the sign of its unconstrained command. The hard stop and
    the command saturation are outside this form, and so is the switch of the piecewise
    stiffness at ``x = 0``: within one difference step (``1e-6 L0``) of it the partial
    derivatives straddle two models and ``f`` is meaningless.
    """
    scale_x = _RELATIVE_STEP * p.geometry.relaxed_length
    scale_p = _RELATIVE_STEP * max(abs(p.fluid.supply_pressure), p.fluid.atmospheric_pressure)
    d_time = 0.0
    if p.load.disturbance_times_count > 0:  # only the scripted tension depends on time
        d_time = (
            _outlined_net_force(time + _TIME_STEP, contraction, velocity, pressure, p)
            - _outlined_net_force(time - _TIME_STEP, contraction, velocity, pressure, p)
        ) / (2.0 * _TIME_STEP)
    d_contraction = (
        _outlined_net_force(time, contraction + scale_x, velocity, pressure, p)
        - _outlined_net_force(time, contraction - scale_x, velocity, pressure, p)
    ) / (2.0 * scale_x)
    d_velocity = _velocity_partial(contraction, velocity, pressure, p)
    d_pressure = (
        _outlined_net_force(time, contraction, velocity, pressure + scale_p, p)
        - _outlined_net_force(time, contraction, velocity, pressure - scale_p, p)
    ) / (2.0 * scale_p)
    # the drift of Pd = a + b u is the same on both valve sides; only the valve's gain differs
    drift, gain_fill = pressure_rate_coefficients(contraction, velocity, pressure, 1.0, p)
    gain_vent = pressure_rate_coefficients(contraction, velocity, pressure, -1.0, p)[1]
    per_volt = d_pressure / p.load.moving_mass
    f = (d_time + d_contraction * velocity + d_velocity * accel + d_pressure * drift) / p.load.moving_mass
    return f, per_volt * gain_fill, per_volt * gain_vent


@njit
def affine_form(
    time: float, contraction: float, velocity: float, accel: float, pressure: float, side: float, p
):
    """``(f [m/s^3], g [m/(s^3 V)])`` on one valve side (``side`` +1 filling, -1 venting);
    see :func:`affine_form_sides`."""
    f, g_fill, g_vent = affine_form_sides(time, contraction, velocity, accel, pressure, p)
    return f, (g_fill if side >= 0.0 else g_vent)
