"""Gaylord's actuation force [seed 6.19; MODEL.md section 3].

By virtual work the pressure ``P`` [Pa, gauge] pulls on the end caps with
``F_G = -P dV/dL = P A_G(L)`` [N]; positive (contracting) below the neutral braid angle.
"""

from __future__ import annotations

from famsim._jit import njit
from famsim.geometry import gaylord_area


@njit
def gaylord_force(pressure: float, length: float, braid_length: float, turns: float) -> float:
    """``F_G = P (3 L^2 - b^2) / (4 pi n^2)`` [N] for gauge ``pressure`` [Pa] at ``length`` [m]."""
    return pressure * gaylord_area(length, braid_length, turns)
