"""The slider rig: one muscle pulling a mass along its axis [MODEL.md sections 3-5].

The muscle, its chamber and valve and its load are :mod:`famsim.plant`'s model; this
module makes them a rig: named states, input and outputs, the parameter type
(:class:`famsim.params.PlantParameters`, compiled as its mirror), the right-hand side, the
hard stop and the limits. Everything that evolves in time is a state, the valve's lag
included, so that what is simulated is what is linearised:

    z = (contraction x [m], velocity xd [m/s], gauge pressure P [Pa], valve command v [V])

    xd = xd
    M xdd = F_G(P, L) - F_s(x, P) - c xd - F_f(v_rel, P) - F_ext(t, x)     (0 on the stop)
    Pd = a(x, xd, P) + b(x, xd, P, side) sat(v)
    vd = 2 pi f_v (u - v)                                                   [reconstructed]

With a valve bandwidth ``f_v = 0`` (``valve.bandwidth``, the presets' default) the valve
follows the command at once: ``sat(u)`` acts on the chamber and ``v`` is held equal to
``u`` by the runners, its rate zero. The first-order lag is reconstructed: the seed gives
no valve dynamics; proportional and servo valves of its class have corner frequencies near
100 Hz, and without any lag a simulated stand admits gains no real one would.

Unless the tube is piecewise, ``x = 0`` is a hard stop: the acceleration is held at zero
while the mass rests on it, and after every integrator step a state past it is projected
back (:func:`enforce_stop`). A positive ``contraction_stop`` (``[geometry]``) is an end stop
at the other end of the stroke, treated the same way.
"""

from __future__ import annotations

import math

import numpy as np

from famsim._jit import njit
from famsim.params import PlantParameters
from famsim.plant import PIECEWISE_STIFFNESS, STATUS_NON_FINITE, interaction_force, muscle_limits
from famsim.plant import derivatives as muscle_derivatives

NAME = "slider"
PARAMETERS = PlantParameters
STATE_NAMES: tuple[str, ...] = ("contraction", "velocity", "pressure", "valve")
STATE_UNITS: tuple[str, ...] = ("m", "m/s", "Pa", "V")
INPUT_NAMES: tuple[str, ...] = ("command",)
INPUT_UNITS: tuple[str, ...] = ("V",)
OUTPUT_NAMES: tuple[str, ...] = ("contraction", "pressure", "tension")
OUTPUT_UNITS: tuple[str, ...] = ("m", "Pa", "N")
CONTRACTION, VELOCITY, PRESSURE, VALVE = 0, 1, 2, 3
STATE_COUNT = 4
MAX_STAGES = 4


@njit
def derivatives(
    time: float,
    contraction: float,
    velocity: float,
    pressure: float,
    valve: float,
    command: float,
    lag_rate: float,
    p,
):
    """``(xd [m/s], xdd [m/s^2], Pd [Pa/s], vd [V/s])`` for command ``command`` [V] with the
    valve's lag rate ``lag_rate = 2 pi f_v`` [1/s] (0: the valve acts on the command at once)."""
    if lag_rate > 0.0:
        rate_x, rate_v, rate_p = muscle_derivatives(time, contraction, velocity, pressure, valve, p)
        return rate_x, rate_v, rate_p, lag_rate * (command - valve)
    rate_x, rate_v, rate_p = muscle_derivatives(time, contraction, velocity, pressure, command, p)
    return rate_x, rate_v, rate_p, 0.0


@njit
def rhs_into(time: float, z: np.ndarray, command: float, p, out: np.ndarray) -> None:
    """Write ``zdot`` for state ``z`` and command ``command`` [V] into ``out`` (no allocation)."""
    rates = derivatives(
        time, z[CONTRACTION], z[VELOCITY], z[PRESSURE], z[VALVE], command, p.valve.lag_rate, p
    )
    out[CONTRACTION] = rates[0]
    out[VELOCITY] = rates[1]
    out[PRESSURE] = rates[2]
    out[VALVE] = rates[3]


@njit
def rhs(time: float, z: np.ndarray, command: float, p) -> np.ndarray:
    """``zdot = rhs(t, z, u, p)``: the rig as a pure function of the compiled parameters."""
    out = np.empty(STATE_COUNT)
    rhs_into(time, z, command, p, out)
    return out


@njit
def outputs(time: float, z: np.ndarray, p):
    """What the stand's sensors see: ``(contraction [m], pressure [Pa], tension [N])``."""
    return z[CONTRACTION], z[PRESSURE], interaction_force(time, z[CONTRACTION], p)


@njit
def enforce_stop(z: np.ndarray, p) -> None:
    """Apply the stops to a state after an integrator step (in place): the hard stop at
    ``x = 0`` (unless the tube is piecewise) and the end stop at ``p.contraction_stop``
    (when it is positive). A state past a stop is projected onto it, moving no further in."""
    if p.tube.model != PIECEWISE_STIFFNESS and z[CONTRACTION] < 0.0:
        z[CONTRACTION] = 0.0
        if z[VELOCITY] < 0.0:
            z[VELOCITY] = 0.0
    stop = p.contraction_stop
    if stop > 0.0 and z[CONTRACTION] > stop:
        z[CONTRACTION] = stop
        if z[VELOCITY] > 0.0:
            z[VELOCITY] = 0.0


@njit
def check_state(z: np.ndarray, p) -> int:
    """0 when ``z`` is physical, otherwise the code of the first limit it breaks."""
    for index in range(z.shape[0]):
        if not math.isfinite(z[index]):
            return STATUS_NON_FINITE
    return muscle_limits(z[CONTRACTION], z[PRESSURE], p)


@njit
def advance(
    time: float,
    command: float,
    lag_rate: float,
    p,
    dt: float,
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    stages: int,
    steps: int,
    rates: np.ndarray,
    state: np.ndarray,
    states: np.ndarray,
    first_step: int,
    record_every: int,
) -> tuple[int, int]:
    """Advance ``state`` (in place) by ``steps`` explicit RK steps of ``dt`` [s] from ``time``
    under a held ``command`` [V], with the hard stop and the range check after each step:
    the inner loop of every slider runner.

    The valve's lag ``vd = lag_rate (u - v)`` is the same ODE as :func:`rhs`'s, integrated
    by splitting: being linear with the command held, it is advanced exactly at the start of
    each step, ``v <- u + exp(-lag_rate dt) (v - u)``, and held over the step's stages, which
    integrate the muscle and load. This is first-order accurate in the coupling (RK's order
    in the rest) and converges to the coupled solution as ``dt`` shrinks (tests/rigs);
    it is the scheme famsim's runs have always used, so their numbers are unchanged.
    ``lag_rate`` [1/s] is the valve's (``p.valve.lag_rate``, or a slower one while a
    slow-valve fault acts); with 0 the valve follows the command at once.

    ``a``, ``b``, ``c``, ``stages`` come from :meth:`famsim.integrate.Tableau.padded` and
    ``rates`` from :func:`stage_rates`. With ``record_every > 0`` the state after global
    step ``n`` (counting from ``first_step``) goes to ``states[n // record_every]`` whenever
    ``record_every`` divides ``n``. Returns ``(status, steps taken)``; on a failure (status
    != 0) ``state`` holds the state that broke the check.

    The stage sums are written out over four zero-padded stages with the state in floats,
    in this one function: numba's inlining of a separate step function into this loop cost a
    third more time (linear PAM, 200,000 RK4 steps: 39 ms against 27 ms, the same numbers).
    """
    decay = math.exp(-lag_rate * dt) if lag_rate > 0.0 else 0.0
    x, v, P, valve = state[0], state[1], state[2], state[3]
    for step in range(steps):
        start = time + step * dt
        valve = command + decay * (valve - command)
        for stage in range(MAX_STAGES):
            rates[stage, 0] = 0.0
            rates[stage, 1] = 0.0
            rates[stage, 2] = 0.0
        for s in range(stages):
            stage_x = x + dt * (a[s, 0] * rates[0, 0] + a[s, 1] * rates[1, 0] + a[s, 2] * rates[2, 0])
            stage_v = v + dt * (a[s, 0] * rates[0, 1] + a[s, 1] * rates[1, 1] + a[s, 2] * rates[2, 1])
            stage_p = P + dt * (a[s, 0] * rates[0, 2] + a[s, 1] * rates[1, 2] + a[s, 2] * rates[2, 2])
            rate_x, rate_v, rate_p = muscle_derivatives(
                start + c[s] * dt, stage_x, stage_v, stage_p, valve, p
            )
            rates[s, 0] = rate_x
            rates[s, 1] = rate_v
            rates[s, 2] = rate_p
        state[0] = x + dt * (
            b[0] * rates[0, 0] + b[1] * rates[1, 0] + b[2] * rates[2, 0] + b[3] * rates[3, 0]
        )
        state[1] = v + dt * (
            b[0] * rates[0, 1] + b[1] * rates[1, 1] + b[2] * rates[2, 1] + b[3] * rates[3, 1]
        )
        state[2] = P + dt * (
            b[0] * rates[0, 2] + b[1] * rates[1, 2] + b[2] * rates[2, 2] + b[3] * rates[3, 2]
        )
        state[3] = valve
        enforce_stop(state, p)
        status = check_state(state, p)
        if status != 0:
            return status, step + 1
        x, v, P = state[0], state[1], state[2]
        if record_every > 0:
            taken = first_step + step + 1
            if taken % record_every == 0:
                row = taken // record_every
                for j in range(STATE_COUNT):
                    states[row, j] = state[j]
    return 0, steps


def stage_rates() -> np.ndarray:
    """Scratch for :func:`advance`'s stage derivatives."""
    return np.zeros((MAX_STAGES, STATE_COUNT))  # the valve's column stays 0: it is advanced exactly


def initial_state(
    contraction: float = 0.0, velocity: float = 0.0, pressure: float = 0.0, valve: float = 0.0
) -> np.ndarray:
    """A slider state ``(x [m], xd [m/s], P [Pa], v [V])``."""
    return np.array([contraction, velocity, pressure, valve], dtype=float)
