"""Kinetic friction of the braid sliding on the tube [reconstructed from seed 6.36, 6.37, 6.45].

The normal load is the pressure on ``N`` contact points of area ``A_b`` each; the braid
slides on the tube at ``v_rel = b thetad cos(theta) + xd``. With the fibre length fixed,
``L = b cos(theta)`` gives ``b thetad = xd / sin(theta)``, so
``v_rel = xd (1 + cot(theta)) = xd (1 + L / sqrt(b^2 - L^2))``.

Two forms (:class:`famsim.params.FrictionModel`):

- seed form ``F_f = mu_k N A_b P v_rel`` (``mu_k`` in s/m, viscous in the sliding speed),
  which is what the seed's affine-form terms ``mu_k N A_b (b thetad cos(theta) + xd)`` imply;
- Coulomb form ``F_f = mu_k N A_b P tanh(v_rel / v_s)`` (``mu_k`` dimensionless), smoothed
  over ``v_s`` so the right-hand side stays Lipschitz. Only this form leaves hysteresis in
  quasi-static curves.

The normal load uses ``max(P, 0)``: below atmosphere the braid does not press on the tube.
"""

from __future__ import annotations

import math

from famsim._jit import njit

FRICTION_NONE = 0
FRICTION_SEED = 1
FRICTION_COULOMB = 2


@njit
def relative_braid_velocity(velocity: float, length: float, braid_length: float) -> float:
    """Sliding speed of braid on tube [m/s] for contraction rate ``velocity`` [m/s]."""
    return velocity * (1.0 + length / math.sqrt(braid_length * braid_length - length * length))


@njit
def friction_force(
    model: int,
    pressure: float,
    sliding_velocity: float,
    coefficient: float,
    contact_points: float,
    contact_area: float,
    smoothing_velocity: float,
) -> float:
    """Friction [N] opposing contraction (positive when ``sliding_velocity`` > 0)."""
    if model == FRICTION_NONE:
        return 0.0
    normal = coefficient * contact_points * contact_area * max(pressure, 0.0)
    if model == FRICTION_SEED:
        return normal * sliding_velocity
    return normal * math.tanh(sliding_velocity / smoothing_velocity)


@njit
def friction_force_limit(
    model: int, pressure: float, coefficient: float, contact_points: float, contact_area: float
) -> float:
    """The quasi-static (``v_rel`` -> +inf direction) friction magnitude [N].

    Zero for the seed's viscous form, ``mu_k N A_b P`` for the Coulomb form.
    """
    if model == FRICTION_COULOMB:
        return coefficient * contact_points * contact_area * max(pressure, 0.0)
    return 0.0


@njit
def guide_friction_force(
    velocity: float, kinetic: float, breakaway: float, stribeck_velocity: float, stick_velocity: float
) -> float:
    """Friction of the stand's guide and seals on the moving mass [N], opposing
    ``velocity`` [m/s] (positive when it is positive) [reconstructed stand effect].

    Stribeck's curve with a smoothed sign: ``(F_c + (F_s - F_c) exp(-(v/v_S)^2)) tanh(v/v_e)``
    with the kinetic (Coulomb) level ``kinetic`` = ``F_c`` [N], the breakaway level
    ``breakaway`` = ``F_s`` [N] (at most ``F_c``: no dip), the Stribeck velocity ``v_S``
    [m/s] over which the friction falls from ``F_s`` to ``F_c`` and the stick velocity
    ``v_e`` [m/s]. The reasoning: a real stand's linear guide and rod seals hold the mass
    until the net force passes ``F_s`` and then slip at the lower ``F_c`` (stick-slip, the
    spike of a tracking error where the velocity reverses); a stateless model keeps the rig's
    state count, and the smoothing ``tanh(v/v_e)`` makes sticking a creep below ``v_e``,
    a steep viscous band of slope ``F_s/v_e`` that the fixed-step integrator must resolve
    (RK4 needs ``F_s dt / (M v_e)`` below about 2.8; :mod:`famsim.calibrate` chooses
    ``v_e`` from it). Typical values for a slide with rod seals: ``F_c`` 1-10 N, ``F_s``
    1.2-1.5 ``F_c``, ``v_S`` 1-10 mm/s (lubricated contacts; Armstrong-Helouvry 1994).
    """
    level = kinetic
    if breakaway > kinetic:
        ratio = velocity / stribeck_velocity
        level += (breakaway - kinetic) * math.exp(-ratio * ratio)
    return level * math.tanh(velocity / stick_velocity)
