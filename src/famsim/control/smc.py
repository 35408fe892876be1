"""Sliding mode position control of artificial muscles [MODEL.md 6; seed 6.24-6.32, 6.46-6.51].

The third-order integral sliding surface, with ``Lq = lam^q``:

    s = edd + 3 Lq ed + 3 Lq^2 e + Lq^3 int(e),      e = x - x_D

Every law below makes ``sd = -r(s)`` on its nominal model, so ``s sd <= 0``:

- **SMC** (seed 6.32, the PAM "traditional" law with observation; seed 6.51, the HAM
  position law): ``u = (Kp / g_hat)(xddd_D - f_hat - 3 lam edd - 3 lam^2 ed - lam^3 e - r(s))``
  with ``f_hat, g_hat`` from the controller's model at the observed states. The seed prints
  ``+ f_hat`` (6.30, 6.32); the sliding condition needs ``- f_hat``, which famsim uses.
  With the full PAM or HAM model as the controller's model this is also the seed's future
  work 9.4.
- **qSMC** (seed 6.31), model-free: ``u = Kp (xddd_D - 3 Lq edd - 3 Lq^2 ed - Lq^3 e - r(s))``.
- **PISMC** (seed table 7.3) [reconstructed]: qSMC (q = 2 there) with integral action on the
  surface, ``u = Kp (... - r(s) - Ki int(s))``; the seed gives only the gains and that
  differentiated signals pass a first-order low-pass, which the estimator provides.
"""

from __future__ import annotations

from famsim._jit import njit
from famsim.control.base import (
    INTEGRAL_ERROR,
    INTEGRAL_SURFACE,
    KI,
    KP,
    SURFACE_RATE,
    integrate_unless_winding_up,
    model_based_command,
    reaching_term,
)


@njit
def _surface_and_core(
    state,
    error: float,
    error_rate: float,
    error_acceleration: float,
    desired_jerk: float,
    sample_period: float,
    gains,
):
    """``(s, core)``: the surface and the jerk the law asks for, ``xddd_D - 3 Lq edd -
    3 Lq^2 ed - Lq^3 e - r(s)`` [m/s^3]. Integrates ``e`` first (with anti-windup)."""
    rate = gains[SURFACE_RATE]
    integrate_unless_winding_up(state, INTEGRAL_ERROR, error, sample_period, gains)
    surface = (
        error_acceleration + 3.0 * rate * error_rate + 3.0 * rate**2 * error + rate**3 * state[INTEGRAL_ERROR]
    )
    core = (
        desired_jerk
        - 3.0 * rate * error_acceleration
        - 3.0 * rate**2 * error_rate
        - rate**3 * error
        - reaching_term(surface, gains)
    )
    return surface, core


@njit
def smc_command(
    state,
    time: float,
    error: float,
    error_rate: float,
    error_acceleration: float,
    desired_jerk: float,
    position: float,
    observed_velocity: float,
    observed_acceleration: float,
    pressure: float,
    sample_period: float,
    gains,
    p_model,
):
    """Model-based SMC: ``(u [V] unsaturated, s [m/s^2])``."""
    surface, core = _surface_and_core(
        state, error, error_rate, error_acceleration, desired_jerk, sample_period, gains
    )
    command = model_based_command(
        core, gains[KP], time, position, observed_velocity, observed_acceleration, pressure, p_model
    )
    return command, surface


@njit
def qsmc_command(
    state,
    error: float,
    error_rate: float,
    error_acceleration: float,
    desired_jerk: float,
    sample_period: float,
    gains,
):
    """Model-free qSMC, and PISMC when ``Ki > 0``: ``(u [V] unsaturated, s [m/s^2])``."""
    surface, core = _surface_and_core(
        state, error, error_rate, error_acceleration, desired_jerk, sample_period, gains
    )
    if gains[KI] != 0.0:
        integrate_unless_winding_up(state, INTEGRAL_SURFACE, surface, sample_period, gains)
        core -= gains[KI] * state[INTEGRAL_SURFACE]
    return gains[KP] * core, surface
