"""Explicit Runge-Kutta integration, methods as data [DESIGN.md principle 4].

A method is a Butcher tableau ``(A, b, c)`` of arrays; :data:`METHODS` maps names to them.
Two kinds of stepper read the same tableaus: each rig's own compiled ``advance`` (e.g.
:func:`famsim.rigs.slider.advance`: the rig's derivatives compiled in, so numba can cache it
and no function object or array view sits in the innermost loop; it takes the tableau
zero-padded to four stages and runs many steps per call), and :func:`make_stepper`, which
builds one for any other ``rhs_into(t, z, u, p, out)``: a user's model, or the linear
systems the tests integrate against matrix exponentials, from :func:`combine_stages` and
:func:`stage_state`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from famsim._jit import JIT_ENABLED, njit


@dataclass(frozen=True)
class Tableau:
    """An explicit Runge-Kutta method: ``A`` (s x s, strictly lower), weights ``b``, nodes ``c``."""

    name: str
    order: int
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray

    @property
    def stages(self) -> int:
        return int(self.b.shape[0])

    def padded(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """``(A, b, c, stages)`` with ``A``, ``b``, ``c`` zero-padded to :data:`MAX_STAGES`, as
        a rig's ``advance`` takes them."""
        a = np.zeros((MAX_STAGES, MAX_STAGES))
        b = np.zeros(MAX_STAGES)
        c = np.zeros(MAX_STAGES)
        a[: self.stages, : self.stages] = self.a
        b[: self.stages] = self.b
        c[: self.stages] = self.c
        return a, b, c, self.stages


MAX_STAGES = 4
"""The most stages a method of :data:`METHODS` may have (the plant stepper is unrolled to it)."""


def _tableau(name: str, order: int, a: list[list[float]], b: list[float]) -> Tableau:
    a_array = np.array(a, dtype=float)
    return Tableau(name, order, a_array, np.array(b, dtype=float), a_array.sum(axis=1))


METHODS: dict[str, Tableau] = {
    "euler": _tableau("euler", 1, [[0.0]], [1.0]),
    "heun": _tableau("heun", 2, [[0.0, 0.0], [1.0, 0.0]], [0.5, 0.5]),
    "rk3": _tableau("rk3", 3, [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [-1.0, 2.0, 0.0]], [1 / 6, 2 / 3, 1 / 6]),
    "rk4": _tableau(
        "rk4",
        4,
        [[0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]],
        [1 / 6, 1 / 3, 1 / 3, 1 / 6],
    ),
}
"""Fixed-step methods by name. ``rk4`` is the fast path."""


def method(name: str) -> Tableau:
    """The tableau called ``name``; a clear error listing the choices otherwise."""
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown integration method {name!r}; choose one of {', '.join(METHODS)}") from None


def work_array(tableau: Tableau, state_count: int) -> np.ndarray:
    """Scratch space for one stepper: a row per stage plus one for the stage state."""
    return np.empty((tableau.stages + 1, state_count))


@njit
def stage_state(z: np.ndarray, work: np.ndarray, a: np.ndarray, stage: int, dt: float) -> None:
    """Write the stage state ``z + dt sum_k a[stage, k] k_k`` into ``work``'s last row.

    Element by element: a row view per stage would cost reference counting in the innermost loop.
    """
    row = work.shape[0] - 1
    for j in range(z.shape[0]):
        total = z[j]
        for k in range(stage):
            total += dt * a[stage, k] * work[k, j]
        work[row, j] = total


@njit
def combine_stages(z: np.ndarray, work: np.ndarray, b: np.ndarray, dt: float, out: np.ndarray) -> None:
    """``out = z + dt sum_i b_i k_i``."""
    for j in range(z.shape[0]):
        total = z[j]
        for i in range(b.shape[0]):
            total += dt * b[i] * work[i, j]
        out[j] = total


def make_stepper(rhs: Callable[..., None]) -> Callable[..., None]:
    """A compiled explicit RK step for any ``rhs(t, z, u, p, out)``, reading an unpadded
    tableau and :func:`work_array`'s scratch. Not cached on disk (numba cannot cache closures)."""

    def step(time, z, command, p, dt, a, b, c, work, out):  # noqa: ANN001 - compiled signature
        stages = b.shape[0]
        for i in range(stages):
            stage_state(z, work, a, i, dt)
            rhs(time + c[i] * dt, work[stages], command, p, work[i])
        combine_stages(z, work, b, dt, out)

    if not JIT_ENABLED:
        return step
    import numba

    return numba.njit(step)
