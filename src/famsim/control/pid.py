"""PID position control [seed table 7.6]: ``Kp + Ki/s + Kd s N/(s + N)``.

Acts on ``-e = x_D - x``. The derivative is filtered (pole ``N``) and discretized by the
backward Euler rule, which is stable for every ``N``; the integral stops while the output
is saturated and the error would drive it further (conditional integration, anti-windup).
The previous error starts undefined (NaN, :func:`famsim.control.controller.controller_settle`)
and the first sample takes its own error for it: a run that starts off the reference gets
no derivative kick ``Kd N e(0)`` at its first sample.
"""

from __future__ import annotations

import math

from famsim._jit import njit
from famsim.control.base import (
    DERIVATIVE_POLE,
    INTEGRAL_ERROR,
    KD,
    KI,
    KP,
    PID_DERIVATIVE,
    PREVIOUS_ERROR,
    integrate_unless_winding_up,
)


@njit
def pid_command(state, error: float, sample_period: float, gains):
    """``(u [V] unsaturated, e [m])``."""
    integrate_unless_winding_up(state, INTEGRAL_ERROR, error, sample_period, gains)
    pole = gains[DERIVATIVE_POLE]
    previous = state[PREVIOUS_ERROR]
    if math.isnan(previous):  # the first sample: no difference yet, so no derivative kick
        previous = error
    derivative = (state[PID_DERIVATIVE] + gains[KD] * pole * (error - previous)) / (
        1.0 + pole * sample_period
    )
    state[PID_DERIVATIVE] = derivative
    state[PREVIOUS_ERROR] = error
    return -(gains[KP] * error + gains[KI] * state[INTEGRAL_ERROR] + derivative), error
