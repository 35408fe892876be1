"""Explicit Runge-Kutta integration, methods as data [DESIGN.md principle 4].

A method is a Butcher tableau ``(A, b, c)`` of arrays; :data:`METHODS` maps names to them.
Two steppers read the same tableaus: :func:`plant_step`, famsim's plant compiled in (it
calls :func:`famsim.plant.derivatives` directly, so numba can cache it and no function
object or array view sits in the innermost loop; it takes the tableau zero-padded to four
stages), and :func:`make_stepper`, which builds one for any other ``rhs_into(t, z, u, p,
out)``: a user's model, or the linear systems the tests integrate against matrix
exponentials, from :func:`combine_stages` and :func:`stage_state`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from famsim._jit import JIT_ENABLED, njit
from famsim.plant import CONTRACTION, PRESSURE, VELOCITY, derivatives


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
        :func:`plant_step` takes them."""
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
        "rk4", 4,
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


@njit
def plant_step(
    time: float, z: np.ndarray, command: float, p: np.ndarray, dt: float, a: np.ndarray, b: np.ndarray,
    c: np.ndarray, stages: int, rates: np.ndarray, out: np.ndarray,
) -> None:
    """One explicit RK step of the famsim plant, command held over the step.

    ``a``, ``b``, ``c`` come from :meth:`Tableau.padded`; ``rates`` is a (4, 3) scratch array
    for the stage derivatives. The stage sums are written out over four stages with
    zero-padded coefficients instead of looping over a work array: measured on the linear
    PAM, 27 ms against 39 ms for 200,000 RK4 steps, with the same numbers to the last bit.
    """
    for stage in range(MAX_STAGES):
        rates[stage, 0] = 0.0
        rates[stage, 1] = 0.0
        rates[stage, 2] = 0.0
    x, v, pressure = z[CONTRACTION], z[VELOCITY], z[PRESSURE]
    for s in range(stages):
        stage_x = x + dt * (a[s, 0] * rates[0, 0] + a[s, 1] * rates[1, 0] + a[s, 2] * rates[2, 0])
        stage_v = v + dt * (a[s, 0] * rates[0, 1] + a[s, 1] * rates[1, 1] + a[s, 2] * rates[2, 1])
        stage_p = pressure + dt * (a[s, 0] * rates[0, 2] + a[s, 1] * rates[1, 2] + a[s, 2] * rates[2, 2])
        rate_x, rate_v, rate_p = derivatives(time + c[s] * dt, stage_x, stage_v, stage_p, command, p)
        rates[s, 0] = rate_x
        rates[s, 1] = rate_v
        rates[s, 2] = rate_p
    out[CONTRACTION] = x + dt * (b[0] * rates[0, 0] + b[1] * rates[1, 0] + b[2] * rates[2, 0] + b[3] * rates[3, 0])
    out[VELOCITY] = v + dt * (b[0] * rates[0, 1] + b[1] * rates[1, 1] + b[2] * rates[2, 1] + b[3] * rates[3, 1])
    out[PRESSURE] = pressure + dt * (b[0] * rates[0, 2] + b[1] * rates[1, 2] + b[2] * rates[2, 2]
                                     + b[3] * rates[3, 2])


def stage_rates() -> np.ndarray:
    """Scratch for :func:`plant_step`'s stage derivatives."""
    return np.zeros((MAX_STAGES, 3))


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
