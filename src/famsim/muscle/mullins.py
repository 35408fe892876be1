"""Mullins softening of the rubber tube: Ogden-Roxburgh pseudo-elasticity [reconstructed].

The seed (8.1.4, 9.1, 10.1) finds that the tube's material constants depend on its loading
history, names the Mullins effect as the main source of model uncertainty, and leaves its
modelling to future work. famsim uses the standard pseudo-elastic model of Ogden and
Roxburgh (1999): the virgin strain energy density ``W0 = C1 (I1 - 3) + C2 (I2 - 3)`` is
scaled by a damage variable

    eta = 1 - (1 / r) erf((W_max - W0) / (m + beta W_max)),     0 < 1 - 1/r <= eta <= 1

where ``W_max`` is the largest ``W0`` the tube has had. On the first loading ``W0 = W_max``
and ``eta = 1`` (the virgin curve); below an earlier maximum the tube is softer, so a later
cycle to the same pressure contracts further than the first, as the seed describes. The
elastic force is ``F_MR,soft = eta F_MR`` (the pseudo-elastic stress ``eta dW0/dF``); the C3
term, which is proportional to the pressure, is left as it is.

What is and is not modelled (a simplification, stated so it is not mistaken for more):

- The history variable is the **largest contraction** ``x_max`` seen so far, and
  ``W_max = W0(L0 - x_max)``. For ``x > 0`` ``W0`` grows monotonically with the contraction,
  so this is the largest energy for a rigid braid; with a stretching braid both energies
  are evaluated with the present fibre length.
- The plant state stays ``(x, xd, P)``: a dynamic simulation does not update ``x_max``. It
  uses the preset's ``[mullins] prior_contraction``, i.e. it simulates a tube preconditioned
  to that contraction. Beyond it the tube follows the virgin curve (``eta = 1``) but the
  new maximum is not remembered within the run. Quasi-static curves
  (:func:`famsim.identify.quasi_static_contractions`) are sequential and track ``x_max``
  over the whole history.
- No permanent set, no viscoelastic recovery of the damage, no rate dependence; the
  extension branch of the piecewise stiffness (``x <= 0``) is not softened.
"""

from __future__ import annotations

import math

from famsim._jit import njit
from famsim.muscle.stiffness import mooney_rivlin_energy_density


@njit
def ogden_roxburgh_factor(
    energy: float, max_energy: float, ratio: float, energy_scale: float, beta: float
) -> float:
    """Damage variable ``eta`` [-] at energy density ``energy`` [Pa] after a maximum ``max_energy`` [Pa].

    ``ratio`` r [-] (> 1), ``energy_scale`` m [Pa], ``beta`` [-].
    """
    if energy >= max_energy:
        return 1.0
    return 1.0 - math.erf((max_energy - energy) / (energy_scale + beta * max_energy)) / ratio


@njit
def softening_factor(
    contraction: float,
    max_contraction: float,
    length: float,
    braid_length: float,
    turns: float,
    relaxed_length: float,
    relaxed_diameter: float,
    c1: float,
    c2: float,
    ratio: float,
    energy_scale: float,
    beta: float,
) -> float:
    """``eta`` [-] at ``contraction`` [m] for a tube loaded before to ``max_contraction`` [m].

    ``length`` [m] and ``braid_length`` [m] are the present braid state; ``W_max`` is taken at
    ``L0 - max(max_contraction, contraction)`` with the same fibre length (module docstring).
    """
    if contraction >= max_contraction:
        return 1.0
    energy = mooney_rivlin_energy_density(
        length, braid_length, turns, relaxed_length, relaxed_diameter, c1, c2
    )
    max_energy = mooney_rivlin_energy_density(
        relaxed_length - max_contraction,
        braid_length,
        turns,
        relaxed_length,
        relaxed_diameter,
        c1,
        c2,
    )
    return ogden_roxburgh_factor(energy, max_energy, ratio, energy_scale, beta)
