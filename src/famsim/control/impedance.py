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

  ``f`` is the *plant's* drift, and the plant's mass feels the load cell's force:
  ``M xdd = F_muscle - T`` with the tension ``T = -F_int``, so ``xddd`` holds ``dF_int/dt / M``.
  The controller's model knows its own load (its environment spring and scripted tension, none
  for a bare preset), not the stand's load cell, so the law takes the interaction force's rate
  from the measurement: ``f = f_model + (dF_int + dT_model)/M`` with ``dT_model`` the model's
  own tension rate (0 for a bare preset; the model's spring when it has one, which its
  ``f_model`` already holds). The command's force-rate term is then ``dF_int (1/Me - 1/M)``:
  zero for a target mass equal to the moving mass (no inertia shaping), ``dF_int/Me`` for the
  seed's ``Me = 4.5e-4 kg`` on a 2 kg load. Without the ``1/M`` part a push drives ``s`` at
  ``dT/M`` (found by tests/control/test_impedance.py: 0.42 mm off the target's response to a
  1 N push on the PAM with ``Me = M``; the seed's HAM targets move by ``Me/M = 2e-4`` of the term).

  The force-rate term is noise-limited [famsim's analysis, docs/calibration.md section 5]: the
  load cell's white noise ``sigma_F`` differenced over the sample ``T_s`` through the
  first-order bilinear low-pass (``b0 (1 + z^-1)/(1 + a1 z^-1)``) has an RMS of
  ``sqrt(2) b0 sigma_F / T_s`` (the filtered difference's impulse response has a squared sum of
  exactly 2), 69 N/s for 0.2 N at 1 kHz and 100 Hz, which puts
  ``Keq sqrt(2) b0 sigma_F / (T_s g) |1/Me - 1/M|`` volts of noise on the command.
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
from famsim.plant import interaction_force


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


_TENSION_RATE_STEP = 1e-6  # [s]: central difference of the model's own tension (linear in x, piecewise in t)


@njit
def load_cell_jerk(time: float, position: float, velocity: float, force_rate: float, p_model) -> float:
    """``(dF_int + dT_model) / M`` [m/s^3]: what the measured interaction force's rate
    ``force_rate`` [N/s] adds to the plant's jerk beyond the model's drift ``f``, which holds
    the model's own tension rate ``dT_model`` [N/s] (its environment spring and scripted
    tension) in its place; ``M`` [kg] is the model's moving mass."""
    step = _TENSION_RATE_STEP
    model_tension_rate = (
        interaction_force(time + step, position + velocity * step, p_model)
        - interaction_force(time - step, position - velocity * step, p_model)
    ) / (2.0 * step)
    return (force_rate + model_tension_rate) / p_model.load.moving_mass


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
        - load_cell_jerk(time, position, observed_velocity, force_rate, p_model)
    )
    command = model_based_command(
        core, gains[KP], time, position, observed_velocity, observed_acceleration, pressure, p_model
    )
    return command, surface
