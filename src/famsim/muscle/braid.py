"""Braid deformation: fibres that stretch under load [reconstructed; MODEL.md section 3].

The braid carries the axial tension of the end caps, ``F_G + P pi D^2 / 4``, which by the
geometry of section 2 is exactly ``P L^2 / (2 pi n^2)``. Shared by ``N_b`` yarns at angle
``theta`` (``cos(theta) = L / b``), each yarn carries ``T = P L b / (2 pi n^2 N_b)``.
Hooke's law ``b = b0 (1 + T / (E_f A_f))`` with ``T`` evaluated at the stretched ``b``
is linear in ``b`` and solves in closed form:

    b = b0 / (1 - b0 P L / K),   K = 2 pi n^2 N_b E_f A_f     [K in N m]

The number of turns ``n`` is topological and stays fixed. A stretched braid lowers the
Gaylord force at a given length, so at high pressure the muscle contracts less (the seed
reports about 1.5 mm, 5% of a HAM's displacement at 7 MPa).
"""

from __future__ import annotations

import math

from famsim._jit import njit


@njit
def braid_axial_stiffness(turns: float, fiber_count: float, fiber_area: float, fiber_modulus: float) -> float:
    """``K = 2 pi n^2 N_b E_f A_f`` [N m]."""
    return 2.0 * math.pi * turns * turns * fiber_count * fiber_modulus * fiber_area


@njit
def stretched_braid_length(
    pressure: float, length: float, braid_length: float, axial_stiffness: float
) -> float:
    """Loaded fibre length ``b`` [m] at gauge ``pressure`` [Pa] and ``length`` [m].

    Returns ``inf`` when the load exceeds what the closed form can carry (``b0 P L >= K``),
    which the runner reports as a non-finite state.
    """
    load = max(pressure, 0.0)
    denominator = 1.0 - braid_length * load * length / axial_stiffness
    if denominator <= 0.0:
        return math.inf
    return braid_length / denominator


@njit
def stretched_braid_sensitivities(
    pressure: float, length: float, stretched_length: float, axial_stiffness: float
):
    """``(db/dP [m/Pa], db/dL [-])`` of :func:`stretched_braid_length` at its solution.

    From ``b = b0 / (1 - b0 P L / K)``: ``db/dP = b^2 L / K`` and ``db/dL = b^2 P / K``
    (zero below atmospheric pressure, where the braid is unloaded).
    """
    if pressure <= 0.0:
        return 0.0, 0.0
    scale = stretched_length * stretched_length / axial_stiffness
    return scale * length, scale * pressure
