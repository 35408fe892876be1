"""Elastic force of the rubber tube, ``F_s`` [N], resisting contraction (MODEL.md section 3).

Three models, chosen by :class:`famsim.params.StiffnessModel`:

1. **Linear** [seed 6.19]: ``F_s = k x``.
2. **Mooney-Rivlin tube with C3** [reconstructed; the seed's equation 4.22 is in a chapter we
   do not have]. An incompressible rubber tube of mean diameter ``D0`` and wall ``t`` has
   volume ``V_r = pi D0 t L0``. Its stretches follow the braid: axial ``lam_a = L / L0``,
   hoop ``lam_h = D(L) / D0``, radial ``lam_r = 1 / (lam_a lam_h)``. With the two-term
   strain energy density ``W = C1 (I1 - 3) + C2 (I2 - 3)`` the stored energy is
   ``U = V_r W`` and the force it exerts on the end caps against contraction is
   ``F_MR = dU/dx = -dU/dL``. The seed adds a fitted "force constraint constant" C3 that
   makes the model "not fully analytical" and grows with ``D0``; famsim's form is a hoop
   constraint ``F_C3 = C3 P pi D(L) t`` (C3 dimensionless), proportional to the pressure and
   to the tube's wall section. ``F_s = F_MR + F_C3``. With a stretching braid the stretches
   use the loaded fibre length ``b(P, L)`` but ``F_MR`` is ``-dU/dL`` at fixed ``b``: an
   approximation of second order in the fibre strain (under 1% for the presets).
   **Second-order term** (``tube.c20``, default 0) [Yeoh, "Some forms of the strain energy
   function for rubber", Rubber Chemistry and Technology 66(5), 1993]: the energy density gains
   ``C20 (I1 - 3)^2``, the second term of the Rivlin series that Yeoh's form keeps, so that
   ``F_Y = -V_r dW_Y/dL = -V_r 2 C20 (I1 - 3) dI1/dL``. It stiffens the tube at large stretch,
   where ``I1`` grows, on both sides of ``L0``: the Festo DMSP catalog curves at zero pressure
   (the tube alone) rise from 0 to 684 N over 4% of stretch on the DMSP-20, a steepening the
   two Mooney-Rivlin terms on braid-coupled stretches cannot follow together with the
   compressed side (docs/model-notes.md). ``C20`` may be negative (Yeoh's own fits of
   filled rubbers have ``C20 < 0``: a softening at moderate strain); the DMSP-40's catalog
   asks for that. The Mullins factor scales it as it scales ``F_MR``
   (its energy ratio uses C1 and C2 only: an approximation, Mullins and C20 are not fitted
   together anywhere).
3. **Piecewise** [seed 9.1]: ``F_MR + F_C3`` for ``x > 0`` and ``k_linear x + F_C3`` for
   ``x <= 0``, so heavy loads can stretch the muscle past ``L0`` instead of meeting a hard
   stop. The C3 term is kept on both sides so that the force is continuous at ``x = 0``
   (the seed's equation 9.1 lists the elastic term only).
"""

from __future__ import annotations

import math

from famsim._jit import njit
from famsim.geometry import diameter


@njit
def linear_tube_force(contraction: float, stiffness: float) -> float:
    """``k x`` [N] for contraction [m] and stiffness [N/m]."""
    return stiffness * contraction


@njit
def _stretches(
    length: float, braid_length: float, turns: float, relaxed_length: float, relaxed_diameter: float
):
    """Axial, hoop and radial stretches [-] and their derivatives with respect to L [1/m]."""
    root = math.sqrt(braid_length * braid_length - length * length)
    axial = length / relaxed_length
    hoop = root / (turns * math.pi * relaxed_diameter)
    radial = 1.0 / (axial * hoop)
    axial_rate = 1.0 / relaxed_length
    hoop_rate = -length / (root * turns * math.pi * relaxed_diameter)
    radial_rate = -radial * (axial_rate / axial + hoop_rate / hoop)
    return axial, hoop, radial, axial_rate, hoop_rate, radial_rate


@njit
def _rubber_volume(relaxed_length: float, relaxed_diameter: float, wall_thickness: float) -> float:
    """``V_r = pi D0 t L0`` [m^3]: the tube's rubber, incompressible."""
    return math.pi * relaxed_diameter * wall_thickness * relaxed_length


@njit
def mooney_rivlin_energy(
    length: float,
    braid_length: float,
    turns: float,
    relaxed_length: float,
    relaxed_diameter: float,
    wall_thickness: float,
    c1: float,
    c2: float,
) -> float:
    """Stored elastic energy of the tube ``U = V_r W`` [J] at ``length`` [m]."""
    density = mooney_rivlin_energy_density(
        length, braid_length, turns, relaxed_length, relaxed_diameter, c1, c2
    )
    return _rubber_volume(relaxed_length, relaxed_diameter, wall_thickness) * density


@njit
def mooney_rivlin_energy_density(
    length: float,
    braid_length: float,
    turns: float,
    relaxed_length: float,
    relaxed_diameter: float,
    c1: float,
    c2: float,
) -> float:
    """Strain energy density ``W = C1 (I1 - 3) + C2 (I2 - 3)`` [Pa = J/m^3] at ``length`` [m]."""
    a, h, r, _, _, _ = _stretches(length, braid_length, turns, relaxed_length, relaxed_diameter)
    first = a * a + h * h + r * r
    second = 1.0 / (a * a) + 1.0 / (h * h) + 1.0 / (r * r)
    return c1 * (first - 3.0) + c2 * (second - 3.0)


@njit
def mooney_rivlin_force(
    length: float,
    braid_length: float,
    turns: float,
    relaxed_length: float,
    relaxed_diameter: float,
    wall_thickness: float,
    c1: float,
    c2: float,
) -> float:
    """``F_MR = -dU/dL`` [N]: the tube's elastic force resisting contraction.

    With ``a = L/L0``, ``h = sqrt(b^2 - L^2)/(n pi D0)``, ``r = 1/(a h)`` and
    ``q = L/(b^2 - L^2)``: ``a'/a = 1/L``, ``h'/h = -q``, ``r'/r = q - 1/L``, so

        dI1/dL = 2 (a^2/L - q h^2 + (q - 1/L) r^2)
        dI2/dL = -2 (1/(L a^2) - q/h^2 + (q - 1/L)/r^2)

    with ``1/r^2 = a^2 h^2`` and ``1/h^2 = a^2 r^2``: five divisions and no square root,
    for the inner loop of every full-model run. The tests hold it against finite
    differences of :func:`mooney_rivlin_energy`.
    """
    free = braid_length * braid_length - length * length  # (n pi D)^2, b^2 - L^2
    inverse_length = 1.0 / length
    q = length / free
    axial_squared = length * length / (relaxed_length * relaxed_length)
    hoop_squared = free / (turns * math.pi * relaxed_diameter) ** 2
    radial_squared = 1.0 / (axial_squared * hoop_squared)
    inverse_axial_squared = relaxed_length * relaxed_length * inverse_length * inverse_length
    inverse_hoop_squared = axial_squared * radial_squared  # 1/h^2 = a^2 r^2
    radial_rate = q - inverse_length
    first_rate = 2.0 * (axial_squared * inverse_length - q * hoop_squared + radial_rate * radial_squared)
    second_rate = -2.0 * (
        inverse_length * inverse_axial_squared
        - q * inverse_hoop_squared
        + radial_rate * axial_squared * hoop_squared
    )
    return -_rubber_volume(relaxed_length, relaxed_diameter, wall_thickness) * (
        c1 * first_rate + c2 * second_rate
    )


@njit
def c3_constraint_force(
    pressure: float,
    length: float,
    braid_length: float,
    turns: float,
    wall_thickness: float,
    c3: float,
) -> float:
    """``F_C3 = C3 P pi D(L) t`` [N] [reconstructed, see the module docstring]."""
    return c3 * pressure * math.pi * diameter(length, braid_length, turns) * wall_thickness


@njit
def yeoh_energy_density(
    length: float,
    braid_length: float,
    turns: float,
    relaxed_length: float,
    relaxed_diameter: float,
    c20: float,
) -> float:
    """Yeoh's second-order term ``C20 (I1 - 3)^2`` [Pa = J/m^3] at ``length`` [m]."""
    a, h, r, _, _, _ = _stretches(length, braid_length, turns, relaxed_length, relaxed_diameter)
    first = a * a + h * h + r * r - 3.0
    return c20 * first * first


@njit
def yeoh_force(
    length: float,
    braid_length: float,
    turns: float,
    relaxed_length: float,
    relaxed_diameter: float,
    wall_thickness: float,
    c20: float,
) -> float:
    """``F_Y = -V_r d(C20 (I1 - 3)^2)/dL`` [N], the second-order term's force resisting
    contraction (module docstring), with ``dI1/dL`` as in :func:`mooney_rivlin_force`; the
    tests hold it against finite differences of :func:`yeoh_energy_density`."""
    free = braid_length * braid_length - length * length
    inverse_length = 1.0 / length
    q = length / free
    axial_squared = length * length / (relaxed_length * relaxed_length)
    hoop_squared = free / (turns * math.pi * relaxed_diameter) ** 2
    radial_squared = 1.0 / (axial_squared * hoop_squared)
    first = axial_squared + hoop_squared + radial_squared - 3.0
    first_rate = 2.0 * (
        axial_squared * inverse_length - q * hoop_squared + (q - inverse_length) * radial_squared
    )
    return -_rubber_volume(relaxed_length, relaxed_diameter, wall_thickness) * 2.0 * c20 * first * first_rate
