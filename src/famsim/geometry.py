"""Braid kinematics of a McKibben muscle [standard; MODEL.md section 2].

Inextensible braid fibres of length ``b`` [m] wound ``n`` turns around a tube. At length
``L`` [m] the braid angle to the axis is ``theta = arccos(L / b)`` and

    D(L)   = sqrt(b^2 - L^2) / (n pi)             diameter [m]
    V(L)   = L (b^2 - L^2) / (4 pi n^2)           enclosed volume [m^3]
    A_G(L) = -dV/dL = (3 L^2 - b^2) / (4 pi n^2)  Gaylord effective area [m^2]

The force vanishes at ``theta = arccos(1/sqrt(3))`` (54.74 deg), the shortest length
``L_min = b / sqrt(3)``. All functions take floats in SI units and are numba-compiled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from famsim._jit import njit
from famsim.fields import declared

NEUTRAL_BRAID_ANGLE: float = math.acos(1.0 / math.sqrt(3.0))
"""Braid angle at which the Gaylord force vanishes [rad] (54.7356 deg)."""


@njit
def braid_angle(length: float, braid_length: float) -> float:
    """Braid angle to the muscle axis [rad] at ``length`` [m] for fibres ``braid_length`` [m]."""
    return math.acos(length / braid_length)


@njit
def diameter(length: float, braid_length: float, turns: float) -> float:
    """Braid diameter [m] at ``length`` [m]."""
    return math.sqrt(braid_length * braid_length - length * length) / (turns * math.pi)


@njit
def _per_area(turns: float) -> float:
    """``1 / (4 pi n^2)`` [-]: the volume, its derivatives and the Gaylord area all carry it.
    Written as one reciprocal so that the compiled plant divides once, not three times."""
    return 1.0 / (4.0 * math.pi * turns * turns)


@njit
def volume(length: float, braid_length: float, turns: float) -> float:
    """Volume enclosed by the braid [m^3] at ``length`` [m] (no dead volume)."""
    return length * (braid_length * braid_length - length * length) * _per_area(turns)


@njit
def volume_length_derivative(length: float, braid_length: float, turns: float) -> float:
    """dV/dL [m^2] at fixed braid length."""
    return (braid_length * braid_length - 3.0 * length * length) * _per_area(turns)


@njit
def volume_braid_derivative(length: float, braid_length: float, turns: float) -> float:
    """dV/db [m^2] at fixed muscle length: how much a stretching braid adds to the volume."""
    return braid_length * length / (2.0 * math.pi * turns * turns)


@njit
def gaylord_area(length: float, braid_length: float, turns: float) -> float:
    """Gaylord effective area ``A_G = -dV/dL`` [m^2]; positive below the neutral angle."""
    return (3.0 * length * length - braid_length * braid_length) * _per_area(turns)


_INVERSE_SQRT3 = 1.0 / math.sqrt(3.0)  # a multiplication in the range check after every step


@njit
def minimum_length(braid_length: float) -> float:
    """Length [m] at the neutral braid angle, where the Gaylord force vanishes."""
    return braid_length * _INVERSE_SQRT3


@dataclass(frozen=True)
class BraidGeometry:
    """The relaxed braid: what a user measures and what the model needs.

    Attributes
    ----------
    relaxed_length : float
        ``L0`` [m], unpressurized length of the braided section.
    relaxed_diameter : float
        ``D0`` [m], its diameter.
    braid_length : float
        ``b`` [m], length of one fibre from end cap to end cap.
    turns : float
        ``n`` [-], turns of one fibre around the axis.
    relaxed_braid_angle : float
        ``theta0`` [rad], braid angle to the axis at ``L0``.
    """

    relaxed_length: float = declared(
        unit="m",
        example='"150 mm"',
        description="L0, unpressurized length of the braided section",
        minimum=0.0,
        strict=True,
        needed_by=("*",),
    )
    relaxed_diameter: float = declared(
        unit="m",
        example='"23 mm"',
        description="D0, diameter at L0",
        minimum=0.0,
        strict=True,
        needed_by=("*",),
    )
    braid_length: float = declared(
        unit="m",
        example='"165 mm"',
        description="b, fibre length end cap to end cap (give it or braid_angle)",
        minimum=0.0,
        strict=True,
    )
    turns: float = declared(
        unit="", example="1.0", description="n, turns of one fibre around the axis (derived)", in_toml=False
    )
    relaxed_braid_angle: float = declared(
        unit="rad",
        example='"25 deg"',
        key="braid_angle",
        description="theta0, braid angle to the axis at L0 (give it or braid_length)",
        minimum=0.0,
        strict=True,
    )

    @classmethod
    def from_angle(
        cls, relaxed_length: float, relaxed_diameter: float, relaxed_braid_angle: float
    ) -> BraidGeometry:
        """Geometry from ``L0`` [m], ``D0`` [m] and ``theta0`` [rad]."""
        braid_length = relaxed_length / math.cos(relaxed_braid_angle)
        turns = braid_length * math.sin(relaxed_braid_angle) / (math.pi * relaxed_diameter)
        return cls(relaxed_length, relaxed_diameter, braid_length, turns, relaxed_braid_angle)

    @classmethod
    def from_braid_length(
        cls, relaxed_length: float, relaxed_diameter: float, braid_length: float
    ) -> BraidGeometry:
        """Geometry from ``L0`` [m], ``D0`` [m] and the fibre length ``b`` [m] (``L0 < b``)."""
        return cls.from_angle(relaxed_length, relaxed_diameter, math.acos(relaxed_length / braid_length))

    @property
    def contraction_limit(self) -> float:
        """Largest kinematically possible contraction ``L0 - b/sqrt(3)`` [m] (rigid braid)."""
        return self.relaxed_length - self.braid_length / math.sqrt(3.0)
