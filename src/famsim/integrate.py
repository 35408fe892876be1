"""Explicit Runge-Kutta integration, methods as data [DESIGN.md principle 4].

A method is a Butcher tableau ``(A, b, c)`` of arrays; :data:`METHODS` maps names to them.
Two steppers read the same tableaus: :func:`plant_advance`, famsim's plant compiled in (it
calls :func:`famsim.plant.derivatives` directly, so numba can cache it and no function
object or array view sits in the innermost loop; it takes the tableau zero-padded to four
stages and runs many steps per call), and :func:`make_stepper`, which builds one for any other ``rhs_into(t, z, u, p,
out)``: a user's model, or the linear systems the tests integrate against matrix
exponentials, from :func:`combine_stages` and :func:`stage_state`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from famsim._jit import JIT_ENABLED, njit
from famsim.plant import check_state, derivatives, enforce_stop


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
        :func:`plant_advance` takes them."""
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
def plant_advance(
    time: float, command: float, valve: float, valve_lag: float, p: np.ndarray, dt: float, a: np.ndarray,
    b: np.ndarray, c: np.ndarray, stages: int, steps: int, rates: np.ndarray, state: np.ndarray,
    states: np.ndarray, first_step: int, record_every: int,
) -> tuple[int, int, float]:
    """Advance ``state`` (in place) by ``steps`` explicit RK steps of ``dt`` [s] from ``time``
    under a held ``command`` [V], with the hard stop and the range check after each step:
    the inner loop of both runners.

    The valve reaches the command as a first-order lag: before each step the valve's
    command moves from ``valve`` [V] towards ``command`` by ``1 - valve_lag`` of the gap
    (``valve_lag = 0``: at once), and is held over the step.

    ``a``, ``b``, ``c``, ``stages`` come from :meth:`Tableau.padded` and ``rates`` from
    :func:`stage_rates`. With ``record_every > 0`` the state after global step ``n``
    (counting from ``first_step``) goes to ``states[n // record_every]`` whenever
    ``record_every`` divides ``n``. Returns ``(status, steps taken)``; on a failure
    (status != 0) ``state`` holds the state that broke the check. The third value is the
    valve's command at the end [V].

    The stage sums are written out over four zero-padded stages with the state in floats,
    in this one function: numba's inlining of a separate step function into this loop cost a
    third more time (linear PAM, 200,000 RK4 steps: 39 ms against 27 ms, the same numbers).
    """
    x, v, P = state[0], state[1], state[2]
    for step in range(steps):
        start = time + step * dt
        valve = command + valve_lag * (valve - command)
        for stage in range(MAX_STAGES):
            rates[stage, 0] = 0.0
            rates[stage, 1] = 0.0
            rates[stage, 2] = 0.0
        for s in range(stages):
            stage_x = x + dt * (a[s, 0] * rates[0, 0] + a[s, 1] * rates[1, 0] + a[s, 2] * rates[2, 0])
            stage_v = v + dt * (a[s, 0] * rates[0, 1] + a[s, 1] * rates[1, 1] + a[s, 2] * rates[2, 1])
            stage_p = P + dt * (a[s, 0] * rates[0, 2] + a[s, 1] * rates[1, 2] + a[s, 2] * rates[2, 2])
            rate_x, rate_v, rate_p = derivatives(start + c[s] * dt, stage_x, stage_v, stage_p, valve, p)
            rates[s, 0] = rate_x
            rates[s, 1] = rate_v
            rates[s, 2] = rate_p
        state[0] = x + dt * (b[0] * rates[0, 0] + b[1] * rates[1, 0] + b[2] * rates[2, 0] + b[3] * rates[3, 0])
        state[1] = v + dt * (b[0] * rates[0, 1] + b[1] * rates[1, 1] + b[2] * rates[2, 1] + b[3] * rates[3, 1])
        state[2] = P + dt * (b[0] * rates[0, 2] + b[1] * rates[1, 2] + b[2] * rates[2, 2] + b[3] * rates[3, 2])
        enforce_stop(state, p)
        status = check_state(state, p)
        if status != 0:
            return status, step + 1, valve
        x, v, P = state[0], state[1], state[2]
        if record_every > 0:
            taken = first_step + step + 1
            if taken % record_every == 0:
                row = taken // record_every
                states[row, 0] = x
                states[row, 1] = v
                states[row, 2] = P
    return 0, steps, valve


def stage_rates() -> np.ndarray:
    """Scratch for :func:`plant_advance`'s stage derivatives."""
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
