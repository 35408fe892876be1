"""End effects and non-ideal geometry of a real muscle: corrections to Gaylord's cylinder.

Gaylord's force ``F_G = P A_G(L)`` (MODEL.md section 2) assumes a thin-walled cylinder of
inextensible braid over the whole length. A commercial muscle (Festo DMSP) is not one: its
ends are held near ``D0`` by the fittings and its bladder has a wall. Two published
corrections are implemented, each as a change of the chamber volume ``V(L)`` so that the
force ``F = -P dV/dL`` and the volume the pressure dynamics see stay consistent
(docs/model-notes.md has the derivations):

``end_model = "tondu-lopez"`` [Tondu & Lopez, IEEE Control Systems Magazine 20(2), 2000,
"Modeling and control of McKibben artificial muscle robot actuators"]: the contraction of
Gaylord's formula is multiplied by a correction factor ``k >= 1``,

    F = pi r0^2 P [a (1 - k eps)^2 - b_T],   a = 3 / tan^2(theta0),  b_T = 1 / sin^2(theta0)

which is Gaylord's area at the effective length ``L_e = L0 - k x``. famsim reads ``k`` as
an effective active length: the braided section that deforms like a cylinder is
``L0 / k`` long, the rest (held by the end fittings) keeps its volume. The volume that
gives that force exactly is

    V(x) = V_G(L0) + (V_G(L0 - k x) - V_G(L0)) / k,   dV/dx = A_G(L0 - k x).

Tondu & Lopez let ``k`` depend on the pressure; famsim keeps it constant (one fitted
number), a simplification.

``end_model = "chou-hannaford"`` [Chou & Hannaford, IEEE Trans. Robotics and Automation
12(1), 1996, "Measurement and modeling of McKibben pneumatic artificial muscles", eq. 8]:
a bladder wall of thickness ``t`` inside the braid. With ``D_b = b / (n pi)`` (the braid's
diameter at 90 deg) and ``theta`` the current braid angle,

    F = P A_G(L) + pi P [D_b t (2 sin(theta) - 1 / sin(theta)) - t^2]

from the inner volume ``V = pi (D - 2 t)^2 L / 4 = V_G(L) - pi t L (D - t)`` at constant
``t`` (Chou & Hannaford's own assumption). The wall term is negative below 45 deg and
grows in magnitude as the muscle is stretched, which flattens the force per unit
pressure near and beyond ``L0``: the shape of the Festo catalog curves. famsim uses the
tube's ``wall_thickness`` for ``t``.

``end_model = "end-region"`` [reconstructed; no published form]: a force deficit of the
ends, largest at and beyond ``L0`` and fading over a few % of contraction,

    F = P [A_G(L) - a A0 exp(-eps / lambda)],   A0 = pi D0^2 / 4,  eps = x / L0

with ``a`` (``end_deficit``) and ``lambda`` (``end_decay``, a fraction of ``L0``) fitted. Its
volume is ``V(x) = V_G + integral_0^x dA dx' = V_G(L) - a A0 lambda L0 (1 - exp(-eps / lambda))``,
so ``dV/dx`` is that area exactly. The reasoning: the end fittings hold the braid's ends at
their own diameter, and the transition sections there (where the fibres bend from the
fitting onto the cylinder) keep the ideal cylinder from following Gaylord's kinematics near
the relaxed length, where the braid angle is smallest and the ends' share of the volume
change largest; as the middle bulges the cylinder dominates and the deficit fades. The
form is chosen to match the one systematic deviation of the Festo DMSP-20 catalog from
Gaylord's cylinder, its force per unit pressure flat from 4% of stretch to ``L0`` (2.56 to
2.53 N/kPa, where Gaylord's rises by 13%), and is no published model: it is labelled
reconstructed. The exponential form grows without bound in stretch; the braid straightens
first (``L = b``), and Festo rates the muscles for at most 5% of pretension.

All functions take floats in SI units and are numba-compiled, like :mod:`famsim.geometry`.
"""

from __future__ import annotations

import math
from enum import IntEnum

from famsim._jit import njit
from famsim.geometry import gaylord_area, volume


class EndModel(IntEnum):
    """Which correction to Gaylord's ideal cylinder (``[geometry] end_model``)."""

    NONE = 0  #: Gaylord's ideal cylinder (MODEL.md section 2)
    TONDU_LOPEZ = 1  #: contraction times a correction factor k [Tondu & Lopez 2000]
    CHOU_HANNAFORD = 2  #: bladder wall thickness [Chou & Hannaford 1996]
    END_REGION = 3  #: a force deficit of the ends near L0 [reconstructed]


END_MODEL_NAMES = {
    "none": EndModel.NONE,
    "tondu-lopez": EndModel.TONDU_LOPEZ,
    "chou-hannaford": EndModel.CHOU_HANNAFORD,
    "end-region": EndModel.END_REGION,
}

_TONDU, _CHOU, _REGION = int(EndModel.TONDU_LOPEZ), int(EndModel.CHOU_HANNAFORD), int(EndModel.END_REGION)


@njit
def effective_length(length: float, relaxed_length: float, factor: float) -> float:
    """Tondu & Lopez's effective length ``L_e = L0 - k (L0 - L)`` [m]."""
    return relaxed_length - factor * (relaxed_length - length)


@njit
def wall_area(length: float, braid_length: float, turns: float, wall_thickness: float) -> float:
    """Chou & Hannaford's wall term ``pi [D_b t (2 sin(theta) - 1/sin(theta)) - t^2]`` [m^2],
    added to the Gaylord area (negative below 45 deg)."""
    sine = math.sqrt(braid_length * braid_length - length * length) / braid_length
    braid_diameter = braid_length / (turns * math.pi)
    return math.pi * (
        braid_diameter * wall_thickness * (2.0 * sine - 1.0 / sine) - wall_thickness * wall_thickness
    )


@njit
def wall_volume(length: float, braid_length: float, turns: float, wall_thickness: float) -> float:
    """The wall's share of the braid volume, ``-pi t L (D - t)`` [m^3] (negative)."""
    diameter = math.sqrt(braid_length * braid_length - length * length) / (turns * math.pi)
    return -math.pi * wall_thickness * length * (diameter - wall_thickness)


@njit
def end_region_area(
    length: float, relaxed_length: float, relaxed_diameter: float, deficit: float, decay: float
) -> float:
    """The end region's deficit ``-a A0 exp(-eps / lambda)`` [m^2], added to the Gaylord area."""
    strain = (relaxed_length - length) / relaxed_length
    return -deficit * 0.25 * math.pi * relaxed_diameter * relaxed_diameter * math.exp(-strain / decay)


@njit
def end_region_volume(
    length: float, relaxed_length: float, relaxed_diameter: float, deficit: float, decay: float
) -> float:
    """Its volume ``-a A0 lambda L0 (1 - exp(-eps / lambda))`` [m^3] (zero at ``L0``)."""
    strain = (relaxed_length - length) / relaxed_length
    area = 0.25 * math.pi * relaxed_diameter * relaxed_diameter
    return -deficit * area * decay * relaxed_length * (1.0 - math.exp(-strain / decay))


@njit
def corrected_area(
    model: int,
    length: float,
    braid_length: float,
    turns: float,
    relaxed_length: float,
    factor: float,
    wall_thickness: float,
    relaxed_diameter: float,
    deficit: float,
    decay: float,
) -> float:
    """Effective area ``-dV/dL`` [m^2] of the chosen end model (the Gaylord area for none);
    ``factor`` is Tondu & Lopez's, ``wall_thickness`` Chou & Hannaford's, ``deficit`` and
    ``decay`` the end region's (module docstring)."""
    if model == _TONDU:
        return gaylord_area(effective_length(length, relaxed_length, factor), braid_length, turns)
    area = gaylord_area(length, braid_length, turns)
    if model == _CHOU:
        area += wall_area(length, braid_length, turns, wall_thickness)
    elif model == _REGION:
        area += end_region_area(length, relaxed_length, relaxed_diameter, deficit, decay)
    return area


@njit
def corrected_volume(
    model: int,
    length: float,
    braid_length: float,
    turns: float,
    relaxed_length: float,
    factor: float,
    wall_thickness: float,
    relaxed_diameter: float,
    deficit: float,
    decay: float,
) -> float:
    """Chamber volume [m^3] of the chosen end model, without dead volume; its ``-d/dL`` is
    :func:`corrected_area` (the tests hold the two against each other)."""
    if model == _TONDU:
        relaxed = volume(relaxed_length, braid_length, turns)
        shifted = volume(effective_length(length, relaxed_length, factor), braid_length, turns)
        return relaxed + (shifted - relaxed) / factor
    total = volume(length, braid_length, turns)
    if model == _CHOU:
        total += wall_volume(length, braid_length, turns, wall_thickness)
    elif model == _REGION:
        total += end_region_volume(length, relaxed_length, relaxed_diameter, deficit, decay)
    return total
