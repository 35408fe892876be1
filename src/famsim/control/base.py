"""What every control law shares: the slots of its gain vector and of its state, the
reaching term, and anti-windup.

Laws are small compiled functions over floats (DESIGN.md, Speed). A controller's gains are
one flat vector with the named slots below, so one compiled runner serves every law; the
typed, validated view of the same numbers is :class:`famsim.control.controller.Gains`.
"""

from __future__ import annotations

import math

from famsim._jit import njit
from famsim.plant import affine_form_sides
from famsim.signal import ESTIMATOR_STATE

# ---- gain vector slots (SI) -----------------------------------------------------------------
LAMBDA = 0  # lam [1/s], bandwidth of the sliding surface
EXPONENT = 1  # q [-], Lq = lam^q (qSMC, PISMC); 1 for the model-based laws
ETA = 2  # eta: [1/s] (proportional reaching) or [surface unit / s] (classical)
PHI = 3  # phi [surface unit], boundary layer
KP = 4  # proportional gain; unit by law
KI = 5  # integral gain; unit by law
KD = 6  # derivative gain [V s/m] (PID)
DERIVATIVE_POLE = 7  # N [1/s], PID derivative filter
VIRTUAL_MASS = 8  # Me [kg]
VIRTUAL_DAMPING = 9  # Be [N s/m]
VIRTUAL_STIFFNESS = 10  # Ke [N/m]
DESIRED_FORCE = 11  # F_d [N]
REACHING = 12  # 0: eta |s| sat(s/phi) [seed 6.29]; 1: eta sat(s/phi) (classical)
MAX_COMMAND = 13  # u_max [V], output saturation
SURFACE_RATE = 14  # Lq = lam^q [1/s], derived from LAMBDA and EXPONENT once, not per sample
GAIN_SLOTS = 15

CONTROLLER_FORCE_SIGN = -1.0
"""The laws use the interaction force on the muscle along its contraction; the load cell
reads the tension the muscle pulls against, its negative (see :mod:`famsim.control.impedance`)."""

PROPORTIONAL_REACHING = 0
CLASSICAL_REACHING = 1

# ---- controller state: the estimator's, then the law's ---------------------------------------
INTEGRAL_ERROR = ESTIMATOR_STATE  # int(e) [m s]
INTEGRAL_SURFACE = ESTIMATOR_STATE + 1  # int(s) [surface unit * s]
PID_DERIVATIVE = ESTIMATOR_STATE + 2  # filtered derivative term [V]
PREVIOUS_ERROR = ESTIMATOR_STATE + 3  # e at the last sample [m]
PREVIOUS_COMMAND = ESTIMATOR_STATE + 4  # u at the last sample [V]
CONTROLLER_STATE = ESTIMATOR_STATE + 5


class GainSet:
    """What every law's typed gains share (a frozen dataclass mixin): ``replace`` and the
    gains given, as a dictionary (NaN: not given, left out)."""

    def replace(self, **changes: object):  # noqa: ANN201 - the same gain type
        import dataclasses

        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        import dataclasses

        return {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if not (isinstance(getattr(self, f.name), float) and math.isnan(getattr(self, f.name)))
        }


@njit
def saturation(value: float) -> float:
    """``sat(value)``: clipped to [-1, 1]."""
    return min(1.0, max(-1.0, value))


@njit
def reaching_term(surface: float, gains) -> float:
    """The robust term ``r(s)`` that the laws subtract, so that ``sd = -r(s)`` on the nominal
    model and ``s sd <= 0`` [MODEL.md 6]: ``eta |s| sat(s/phi)`` as the seed writes it (6.29),
    or the classical ``eta sat(s/phi)``."""
    layer = saturation(surface / gains[PHI])
    if int(gains[REACHING]) == CLASSICAL_REACHING:
        return gains[ETA] * layer
    return gains[ETA] * abs(surface) * layer


@njit
def integrate_unless_winding_up(state, slot: int, value: float, sample_period: float, gains) -> None:
    """Add ``value * sample_period`` to the integral in ``slot``, except while the last
    command sat at its limit and this ``value`` would drive it further in (conditional
    integration). Every integrating law here commands ``u`` of the opposite sign to the
    integrated quantity, so "further in" is ``value * u_previous < 0``."""
    previous = state[PREVIOUS_COMMAND]
    if abs(previous) >= gains[MAX_COMMAND] and value * previous < 0.0:
        return
    state[slot] += value * sample_period


@njit
def limited_command(command: float, gains) -> float:
    """The command saturated to ``[-u_max, u_max]`` [V]; a non-finite command (a model
    gain of zero, say) becomes 0 V so that the valve never receives NaN."""
    if not math.isfinite(command):
        return 0.0
    limit = gains[MAX_COMMAND]
    return min(limit, max(-limit, command))


@njit(inline="never")
def observed_affine_form(
    time: float, position: float, velocity: float, acceleration: float, pressure: float, p_model
):
    """``(f, g_fill, g_vent)`` of the controller's model at the observed states [MODEL.md 5];
    compiled once here, not inlined, so the laws that call it stay small to compile."""
    return affine_form_sides(time, position, velocity, acceleration, pressure, p_model)


@njit
def model_based_command(
    core: float,
    gain: float,
    time: float,
    position: float,
    velocity: float,
    acceleration: float,
    pressure: float,
    p_model,
) -> float:
    """``gain (core - f) / g`` [V] with ``f, g`` of the model at the observed states, on the
    valve side given by the sign of the unconstrained command [MODEL.md 5].

    ``core`` [m/s^3] is what the law wants ``xddd`` to be. ``f`` is the same on both sides and
    ``g > 0`` on both, so the sign of ``core - f`` is the side. ``g <= 0`` (no authority
    left, e.g. at the supply pressure) gives a saturating command of the wanted sign.
    """
    f, g_fill, g_vent = observed_affine_form(time, position, velocity, acceleration, pressure, p_model)
    demand = core - f
    g = g_fill if demand >= 0.0 else g_vent
    if g <= 0.0 or not math.isfinite(g):
        return math.copysign(1e30, demand)
    return gain * demand / g
