"""Impedance control of a HAM [MODEL.md 6; seed 6.33, 6.38-6.43].

Sign of the force: the laws use ``F_int``, the interaction force *on the muscle* along its
contraction; the load cell reads the tension the muscle pulls against, so ``F_int = -tension``.
With that sign, ``Me edd + Be ed + Ke e = F_int - F_d`` is the behaviour both laws aim at: a
pull on the muscle (tension) lengthens it, as a spring of stiffness ``Ke`` would.

- **LIC** (seed 6.33, Hogan's form with a proportional gain):
  ``u = Kp (F_int - F_d - Me (xdd - xdd_d) - Be (xd - xd_d) - Ke (x - x_d))``.
- **SMIC** [re-derived from seed 6.38-6.43]: the impedance surface, per unit virtual mass so
  that it is an acceleration as the seed's ``phi`` [m/s^2] implies,
  ``s = (F_int - F_d)/Me - edd - (Be/Me) ed - (Ke/Me) e``. With ``eddd = f + g u - xddd_d``
  the law giving ``sd = -r(s)`` on the nominal model is
  ``u = (Keq / g) [xddd_d - f + (dF_int - dF_d - Be edd - Ke ed)/Me + r(s)]``.
  The seed's printed 6.41-6.43 (``sat(sgn(s)/phi)``, and both ``sd`` and ``Me eddd``
  subtracted) do not satisfy that; famsim implements the derived law.
"""

from __future__ import annotations

from famsim._jit import njit
from famsim.control.base import (
    DESIRED_FORCE,
    KP,
    VIRTUAL_DAMPING,
    VIRTUAL_MASS,
    VIRTUAL_STIFFNESS,
    model_based_command,
    reaching_term,
)


@njit
def lic_command(force: float, error: float, error_rate: float, error_acceleration: float, gains):
    """LIC: ``(u [V] unsaturated, impedance residual [N])``; ``force`` is ``F_int`` [N]."""
    residual = (
        force
        - gains[DESIRED_FORCE]
        - gains[VIRTUAL_MASS] * error_acceleration
        - gains[VIRTUAL_DAMPING] * error_rate
        - gains[VIRTUAL_STIFFNESS] * error
    )
    return gains[KP] * residual, residual


@njit
def smic_command(
    time: float,
    force: float,
    force_rate: float,
    error: float,
    error_rate: float,
    error_acceleration: float,
    desired_jerk: float,
    position: float,
    observed_velocity: float,
    observed_acceleration: float,
    pressure: float,
    gains,
    p_model,
):
    """SMIC: ``(u [V] unsaturated, s [m/s^2])``; ``force`` ``F_int`` [N], ``force_rate`` [N/s].
    ``KP`` holds the seed's ``Keq``."""
    mass = gains[VIRTUAL_MASS]
    surface = (
        (force - gains[DESIRED_FORCE]) / mass
        - error_acceleration
        - (gains[VIRTUAL_DAMPING] * error_rate + gains[VIRTUAL_STIFFNESS] * error) / mass
    )
    core = (
        desired_jerk
        + (force_rate - gains[VIRTUAL_DAMPING] * error_acceleration - gains[VIRTUAL_STIFFNESS] * error_rate)
        / mass
        + reaching_term(surface, gains)
    )
    command = model_based_command(
        core, gains[KP], time, position, observed_velocity, observed_acceleration, pressure, p_model
    )
    return command, surface
