"""Quasi-static behaviour: the force balance at rest, and the free-contraction curve.

At rest (``xd = 0``) the contraction ``x`` [m] at gauge pressure ``P`` [Pa] solves

    F_G(P, L) - F_s(x, P) - s F_f,max(P) - F_ext = 0

where ``s = +1`` on the pressurizing branch (the muscle is contracting, friction holds it
back), ``s = -1`` on the depressurizing branch, and ``F_f,max`` is the Coulomb friction
magnitude (zero for the seed's viscous friction, whose branches therefore coincide). With
the hard stop, a negative force at ``x = 0`` leaves the muscle at ``x = 0``.

The residual falls with ``x`` over the valid range (the Gaylord area shrinks and the tube
stiffens), so a bracketing root finder (Brent) is used.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from scipy.optimize import brentq

from famsim._jit import njit
from famsim.geometry import minimum_length
from famsim.muscle.friction import friction_force_limit
from famsim.params import PlantParameters, StiffnessModel, compiled
from famsim.plant import braid_state, interaction_force, muscle_force


class EquilibriumError(ValueError):
    """A parameter set with no state of rest at the asked pressure."""


class Branch(str, Enum):
    PRESSURIZING = "pressurizing"
    DEPRESSURIZING = "depressurizing"

    @property
    def friction_sign(self) -> float:
        return 1.0 if self is Branch.PRESSURIZING else -1.0


@njit
def static_residual(
    contraction: float, pressure: float, friction_sign: float, external_tension: float, p
) -> float:
    """Net static force on the end cap along the contraction [N] (see the module docstring)."""
    force = muscle_force(contraction, 0.0, pressure, p)
    holding = friction_force_limit(
        p.friction.model, pressure, p.friction.coefficient, p.friction.contact_points, p.friction.contact_area
    )
    return force - friction_sign * holding - external_tension


def compiled_entry(function: Any, *args: Any) -> Any:
    """``function``'s compiled entry for the types of ``args`` (compiled, or loaded from the
    cache, by a first call when it has none yet): the same compiled code the dispatcher calls
    for them, without its typing of every argument at every call (a compiled plant is a tree
    of named tuples: typing it costs about 10 us, more than a small function's own work).
    Every call must pass arguments of the types of ``args``. Interpreted
    (``FAMSIM_NOJIT``), or when numba offers no entry, ``function`` itself."""
    overloads = getattr(function, "overloads", None)
    if overloads is None:
        return function
    signature = tuple(_numba_type(a) for a in args)
    found = overloads.get(signature)
    if found is None:
        function(*args)
        found = overloads.get(signature)
    entry = getattr(found, "entry_point", None)
    return function if entry is None else entry


_NUMBA_TYPES: dict[bytes, Any] = {}


def _numba_type(value: Any) -> Any:
    """numba's type of an argument, remembered by the fingerprint numba's own dispatcher
    keys its types by (as :func:`famsim.closed_loop.numba_type`, not imported from there so
    that a fit does not load the closed loop): typing a plant's tree afresh costs 0.25 ms."""
    from numba import typeof
    from numba._dispatcher import compute_fingerprint

    try:
        key = compute_fingerprint(value)
    except (TypeError, ValueError, NotImplementedError):
        return typeof(value)
    kind = _NUMBA_TYPES.get(key)
    if kind is None:
        kind = _NUMBA_TYPES[key] = typeof(value)
    return kind


def _upper_bracket(pressure: float, p) -> float:
    """A contraction just short of the braid limit, where the residual is negative."""
    low, high = 0.0, p.geometry.relaxed_length
    # the limit moves with a stretching braid: bisect on "L above b/sqrt(3)"
    for _ in range(80):
        middle = 0.5 * (low + high)
        length, braid_length = braid_state(middle, pressure, p)
        if length > minimum_length(braid_length) * (1.0 + 1e-9):
            low = middle
        else:
            high = middle
    return low


# compiled: from Python each of its 80 halvings crossed into numba twice (a millisecond a
# rest state, most of the validation's free-contraction curves); the same operations on the
# same floats, so the same bracket to the bit (tests/test_quasistatic.py compares them)
_compiled_upper_bracket = njit(inline="never")(_upper_bracket)


def equilibrium_contraction(
    p: PlantParameters,
    pressure: float,
    branch: Branch = Branch.PRESSURIZING,
    external_tension: float | None = None,
) -> float:
    """Contraction [m] at rest at gauge ``pressure`` [Pa].

    ``external_tension`` [N] defaults to the plant's own static load: gravity by mounting
    plus the environment spring and the disturbance at ``t = 0``; pass ``0.0`` for free
    contraction. A constant tension is meant; the environment spring is then ignored.
    """
    sign = branch.friction_sign
    p = compiled(p)
    static = compiled_entry(static_residual, 0.0, pressure, sign, 0.0, p)
    if external_tension is None:
        interaction = compiled_entry(interaction_force, 0.0, 0.0, p)

        def residual(x: float) -> float:
            return static(x, pressure, sign, p.load.gravity_force + interaction(0.0, x, p), p)
    else:
        tension = float(external_tension)

        def residual(x: float) -> float:
            return static(x, pressure, sign, tension, p)

    high = _compiled_upper_bracket(pressure, p)
    at_rest = residual(0.0)
    if at_rest <= 0.0:
        if p.tube.model != StiffnessModel.PIECEWISE:
            return 0.0  # held at the hard stop
        # stretched past L0: search outward, but not past the straight braid (L = b), where
        # the geometry ends
        longest = -(p.geometry.braid_length - p.geometry.relaxed_length) * (1.0 - 1e-9)
        low = max(-1e-3 * p.geometry.relaxed_length, longest)
        while not residual(low) > 0.0:
            if low <= longest:
                raise EquilibriumError(
                    f"no equilibrium at {pressure:g} Pa: the load and the tube's C3 term stretch the muscle past "
                    f"its straight braid (L = b = {p.geometry.braid_length:.4g} m); raise `tube.extension_stiffness` "
                    f"or lower `tube.c3` or the load"
                )
            low = max(2.0 * low, longest)
        return float(brentq(residual, low, 0.0, xtol=1e-13, rtol=1e-12))
    stop = p.contraction_stop
    if 0.0 < stop < high and residual(stop) >= 0.0:
        return stop  # held at the end stop
    if not residual(high) < 0.0:
        raise EquilibriumError(
            f"no equilibrium below the braid limit at {pressure:g} Pa: the muscle would "
            f"contract to the neutral braid angle; check the tube constants"
        )
    return float(brentq(residual, 0.0, high, xtol=1e-13, rtol=1e-12))


@dataclass(frozen=True)
class FreeContraction:
    """A quasi-static sweep 0 -> rated -> 0: ``pressure`` [Pa], ``contraction`` [m], ``branch``."""

    pressure: np.ndarray
    contraction: np.ndarray
    branch: tuple[Branch, ...]


def free_contraction_curve(p, rated_pressure: float, points_per_branch: int = 41) -> FreeContraction:
    """Free contraction (no external load) pressurizing to ``rated_pressure`` [Pa] and back."""
    up = np.linspace(0.0, rated_pressure, points_per_branch)
    down = up[::-1]
    pressures = np.concatenate((up, down))
    branches = (Branch.PRESSURIZING,) * points_per_branch + (Branch.DEPRESSURIZING,) * points_per_branch
    contraction = np.array(
        [equilibrium_contraction(p, P, b, external_tension=0.0) for P, b in zip(pressures, branches)]
    )
    return FreeContraction(pressures, contraction, branches)


def max_stroke(p, rated_pressure: float) -> float:
    """Free contraction [m] at the rated pressure, no load, pressurizing."""
    return equilibrium_contraction(p, rated_pressure, Branch.PRESSURIZING, external_tension=0.0)
