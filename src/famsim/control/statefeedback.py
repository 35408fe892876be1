"""State feedback on the slider: a gain matrix ``K`` about an operating point, with an
optional integral state, so that a linear design (an LQR or a pole placement made in
python-control on :func:`famsim.interop.control.linearize`'s model) runs in famsim's
sampled-data runner, on a :class:`famsim.stand.Stand` and in experiments like any other law.

The law, at each sample, with the slider's state ``z = (x, xd, P, v)`` [m, m/s, Pa, V]:

    r     = x_D - x_0                                   (the reference's offset from the point)
    z_ref = z_0 + N_x r + (0, xd_D, 0, 0)               (the state that holds x_D, moving at xd_D)
    u_ref = u_0 + N_u r
    u     = u_ref - K (z_hat - z_ref) - k_i int(x - x_D) dt

``N_x``, ``N_u`` are the reference gains of the linear model (the equilibrium it predicts for
a contraction ``x_0 + r``: :meth:`StateFeedbackGains.from_design` solves for them), so that a
set point away from the operating point is held without waiting for the integral. A muscle's
holding pressure is not linear in its contraction (linearised at 17 mm, the PAM 23 mm's model
puts the pressure that holds 6.4 mm at 36 kPa; the muscle needs 47 kPa), and with a pressure
gain in ``K`` a wrong pressure reference is a position error (``K_x e_x = -K_P e_P`` at rest). So the
pressure entry of ``z_ref`` may come instead from a table of the rig's own holding pressures
over the stroke (``hold_contractions``, ``hold_pressures``; linear interpolation, held at the
ends): gain scheduling of the reference only, ``K`` stays the one design.

**What it acts on** is what the stand measures, as every famsim law: ``z_hat`` is

- ``x``: the estimator's filtered position (:mod:`famsim.signal`, LPF1 on the encoder);
- ``xd``: the estimator's filtered difference quotient of it (the same signal the SMC family
  uses for ``e_dot``);
- ``P``: the pressure transducer's reading as it comes (gauge, with its noise);
- ``v``: the valve's spool is not measured; the law runs the valve's first-order lag on its
  own commands (``valve_bandwidth`` [Hz], exactly, sample by sample, with the stand's
  ``command_delay`` of 0 or 1 samples) and feeds back that estimate. With a bandwidth of 0
  there is no valve state (the valve follows the command at once) and ``K`` has no valve
  entry.

The integral stops while the command sits at its limit and the error would drive it further
(:func:`famsim.control.base.integrate_unless_winding_up`), as PID's and PISMC's do. The
returned "surface" is the error ``x - x_D`` [m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from famsim._jit import njit
from famsim.control.base import (
    EXPONENT,
    GAIN_SLOTS,
    INTEGRAL_ERROR,
    INTEGRAL_SURFACE,
    MAX_COMMAND,
    PID_DERIVATIVE,
    PREVIOUS_COMMAND,
    REACHING,
    GainSet,
    integrate_unless_winding_up,
)

STATES = 4  # the slider's: contraction, velocity, pressure, valve
STATE_NAMES = ("contraction", "velocity", "pressure", "valve")

# slots after the shared ones (famsim.control.base) in the gain vector
STATE_GAIN = GAIN_SLOTS  # K, 4 slots [V/m, V s/m, V/Pa, V/V]
INTEGRAL_GAIN = STATE_GAIN + STATES  # k_i [V/(m s)]
OPERATING_STATE = INTEGRAL_GAIN + 1  # z_0, 4 slots [m, m/s, Pa, V]
OPERATING_COMMAND = OPERATING_STATE + STATES  # u_0 [V]
REFERENCE_STATE = OPERATING_COMMAND + 1  # N_x, 4 slots [1, s^-1 (0), Pa/m, V/m]
REFERENCE_COMMAND = REFERENCE_STATE + STATES  # N_u [V/m]
VALVE_RATE = REFERENCE_COMMAND + 1  # 2 pi f_v [1/s] of the law's valve model (0: no valve state)
COMMAND_DELAY = VALVE_RATE + 1  # samples (0 or 1) between a command and the valve receiving it
HOLD_COUNT = COMMAND_DELAY + 1  # points of the holding-pressure table (0: none)
HOLD_TABLE = HOLD_COUNT + 1  # MAX_HOLD_POINTS contractions [m], then as many pressures [Pa]
MAX_HOLD_POINTS = 64
STATE_FEEDBACK_SLOTS = HOLD_TABLE + 2 * MAX_HOLD_POINTS

# the law's own state slots: it uses none of the SMC or PID slots these names belong to
VALVE_ESTIMATE = INTEGRAL_SURFACE  # v_hat [V]
DELAYED_COMMAND = PID_DERIVATIVE  # the command the valve receives next, with a delay of one sample [V]


@dataclass(frozen=True)
class StateFeedbackGains(GainSet):
    """A state-feedback law's numbers, SI (see the module docstring for the law).

    Attributes
    ----------
    state_gain : ``K`` over (contraction, velocity, pressure, valve):
        [V/m, V s/m, V/Pa, V/V]
    integral_gain : ``k_i`` [V/(m s)] on ``int(x - x_D) dt``; 0 for none
    operating_state : ``z_0`` [m, m/s, Pa, V], where the design was linearised
    operating_command : ``u_0`` [V]
    reference_state : ``N_x`` per metre of reference offset [1, 1/s, Pa/m, V/m]
    reference_command : ``N_u`` [V/m]
    valve_bandwidth : [Hz] the valve's corner frequency the law's valve estimate runs at;
        0: the valve follows at once and ``state_gain[3]`` must be 0
    command_delay : samples (0 or 1) the stand holds a command before the valve gets it
    max_command : [V] the law's saturation
    hold_contractions, hold_pressures : [m], [Pa gauge] the rig's holding pressure at rest
        at increasing contractions (at most 64 points; empty: the linear ``N_x`` instead)
    """

    state_gain: tuple[float, float, float, float]
    operating_state: tuple[float, float, float, float]
    integral_gain: float = 0.0
    operating_command: float = 0.0
    reference_state: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    reference_command: float = 0.0
    valve_bandwidth: float = 0.0
    command_delay: int = 0
    max_command: float = 10.0
    hold_contractions: tuple[float, ...] = ()
    hold_pressures: tuple[float, ...] = ()
    # what famsim.control.check_gains reads of every gain set (no sliding surface here)
    reaching: str = "proportional"
    q: float = 1.0

    def __post_init__(self) -> None:
        for name in ("state_gain", "operating_state", "reference_state"):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != STATES:
                raise ValueError(
                    f"{name} needs {STATES} entries, one a slider state ({', '.join(STATE_NAMES)}); "
                    f"got {len(value)}"
                )
            if not all(math.isfinite(v) for v in value):
                raise ValueError(f"{name} must be finite (got {value})")
            object.__setattr__(self, name, value)
        for name in (
            "integral_gain",
            "operating_command",
            "reference_command",
            "valve_bandwidth",
            "max_command",
        ):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite (got {value!r})")
            object.__setattr__(self, name, value)
        if self.integral_gain < 0.0:
            raise ValueError(
                f"integral_gain must not be negative (got {self.integral_gain:g} V/(m s)): "
                "u = ... - k_i int(x - x_D) dt"
            )
        if self.valve_bandwidth < 0.0:
            raise ValueError(f"valve_bandwidth must be zero or positive (got {self.valve_bandwidth:g} Hz)")
        if self.valve_bandwidth == 0.0 and self.state_gain[3] != 0.0:
            raise ValueError(
                "state_gain has a valve entry but valve_bandwidth is 0 (no valve state); give the "
                "valve's bandwidth [Hz] or a zero valve gain"
            )
        if self.command_delay not in (0, 1):
            raise ValueError(f"command_delay must be 0 or 1 samples (got {self.command_delay!r})")
        if not self.max_command > 0.0:
            raise ValueError(f"max_command must be positive (got {self.max_command:g} V)")
        contractions = tuple(float(v) for v in self.hold_contractions)
        pressures = tuple(float(v) for v in self.hold_pressures)
        if (
            len(contractions) != len(pressures)
            or len(contractions) == 1
            or len(contractions) > MAX_HOLD_POINTS
        ):
            raise ValueError(
                f"the holding table needs as many pressures as contractions, 2 to {MAX_HOLD_POINTS} of "
                f"them or none (got {len(contractions)} and {len(pressures)})"
            )
        if not all(math.isfinite(v) for v in contractions + pressures) or any(
            later <= earlier for earlier, later in zip(contractions, contractions[1:])
        ):
            raise ValueError("hold_contractions must be finite and increasing, hold_pressures finite")
        object.__setattr__(self, "hold_contractions", contractions)
        object.__setattr__(self, "hold_pressures", pressures)

    @classmethod
    def from_design(
        cls,
        state_gain,  # noqa: ANN001 - (4,) or (3,) array-like
        a: np.ndarray,
        b: np.ndarray,
        operating_state,  # noqa: ANN001 - array-like
        operating_command: float,
        *,
        integral_gain: float = 0.0,
        valve_bandwidth: float = 0.0,
        command_delay: int = 0,
        max_command: float = 10.0,
        hold_contractions=(),  # noqa: ANN001 - array-like [m]
        hold_pressures=(),  # noqa: ANN001 - array-like [Pa]
    ) -> StateFeedbackGains:
        """A law from a continuous linear model's ``A`` and ``B`` (over the slider's states,
        or the first three when the valve has no lag) and a gain ``K`` on the same states:
        the reference gains ``N_x, N_u`` solve ``A N_x + B N_u = 0`` with ``N_x[0] = 1`` (the
        model's equilibrium one metre further along)."""
        a = np.atleast_2d(np.asarray(a, dtype=float))
        b = np.asarray(b, dtype=float).reshape(-1, 1)
        n = a.shape[0]
        gain = np.asarray(state_gain, dtype=float).reshape(-1)
        if n not in (STATES - 1, STATES) or gain.size != n or b.shape[0] != n:
            raise ValueError(
                f"the model must have the slider's 4 states, or 3 without a valve lag, and K as many "
                f"entries (A {a.shape}, B {b.shape}, K {gain.shape})"
            )
        system = np.zeros((n + 1, n + 1))
        system[:n, :n] = a
        system[:n, n:] = b
        system[n, 0] = 1.0
        right = np.zeros(n + 1)
        right[n] = 1.0
        solution = np.linalg.solve(system, right)
        pad = [0.0] * (STATES - n)
        state = np.asarray(operating_state, dtype=float).reshape(-1)
        if state.size == STATES - 1:
            state = np.append(state, operating_command)
        return cls(
            state_gain=tuple(gain.tolist() + pad),
            operating_state=tuple(state.tolist()),
            integral_gain=float(integral_gain),
            operating_command=float(operating_command),
            reference_state=tuple(solution[:n].tolist() + pad),
            reference_command=float(solution[n]),
            valve_bandwidth=float(valve_bandwidth),
            command_delay=int(command_delay),
            max_command=float(max_command),
            hold_contractions=tuple(np.asarray(hold_contractions, dtype=float).tolist()),
            hold_pressures=tuple(np.asarray(hold_pressures, dtype=float).tolist()),
        )

    def to_vector(self) -> np.ndarray:
        """The gain vector the compiled step reads (the shared slots, then this law's)."""
        vector = np.full(STATE_FEEDBACK_SLOTS, np.nan)
        vector[EXPONENT] = 1.0
        vector[REACHING] = 0.0
        vector[MAX_COMMAND] = self.max_command
        vector[STATE_GAIN : STATE_GAIN + STATES] = self.state_gain
        vector[INTEGRAL_GAIN] = self.integral_gain
        vector[OPERATING_STATE : OPERATING_STATE + STATES] = self.operating_state
        vector[OPERATING_COMMAND] = self.operating_command
        vector[REFERENCE_STATE : REFERENCE_STATE + STATES] = self.reference_state
        vector[REFERENCE_COMMAND] = self.reference_command
        vector[VALVE_RATE] = 2.0 * math.pi * self.valve_bandwidth
        vector[COMMAND_DELAY] = float(self.command_delay)
        count = len(self.hold_contractions)
        vector[HOLD_COUNT] = float(count)
        vector[HOLD_TABLE : HOLD_TABLE + count] = self.hold_contractions
        vector[HOLD_TABLE + MAX_HOLD_POINTS : HOLD_TABLE + MAX_HOLD_POINTS + count] = self.hold_pressures
        return vector


@njit
def holding_pressure(contraction: float, gains) -> float:
    """[Pa] the table's holding pressure at ``contraction`` [m]: linear between its points,
    held beyond its ends."""
    count = int(gains[HOLD_COUNT])
    first, last = HOLD_TABLE, HOLD_TABLE + count - 1
    if contraction <= gains[first]:
        return gains[first + MAX_HOLD_POINTS]
    if contraction >= gains[last]:
        return gains[last + MAX_HOLD_POINTS]
    index = first
    while gains[index + 1] < contraction:
        index += 1
    share = (contraction - gains[index]) / (gains[index + 1] - gains[index])
    low, high = gains[index + MAX_HOLD_POINTS], gains[index + 1 + MAX_HOLD_POINTS]
    return low + share * (high - low)


@njit
def statefeedback_command(
    state,
    position: float,
    velocity: float,
    pressure: float,
    desired: float,
    desired_velocity: float,
    sample_period: float,
    gains,
):
    """``(u [V] unsaturated, e [m])`` of the state-feedback law; advances the law's valve
    estimate and integral in ``state``."""
    rate = gains[VALVE_RATE]
    if rate > 0.0:  # the valve moved over the last sample toward the command it received
        received = state[DELAYED_COMMAND] if gains[COMMAND_DELAY] > 0.0 else state[PREVIOUS_COMMAND]
        decay = math.exp(-rate * sample_period)
        state[VALVE_ESTIMATE] = received + decay * (state[VALVE_ESTIMATE] - received)
    error = position - desired
    offset = desired - gains[OPERATING_STATE]
    measured = (position, velocity, pressure, state[VALVE_ESTIMATE])
    command = gains[OPERATING_COMMAND] + gains[REFERENCE_COMMAND] * offset
    for j in range(STATES):
        wanted = gains[OPERATING_STATE + j] + gains[REFERENCE_STATE + j] * offset
        if j == 1:
            wanted += desired_velocity
        elif j == 2 and gains[HOLD_COUNT] > 0.0:
            wanted = holding_pressure(desired, gains)
        command -= gains[STATE_GAIN + j] * (measured[j] - wanted)
    if gains[INTEGRAL_GAIN] != 0.0:
        integrate_unless_winding_up(state, INTEGRAL_ERROR, error, sample_period, gains)
        command -= gains[INTEGRAL_GAIN] * state[INTEGRAL_ERROR]
    state[DELAYED_COMMAND] = state[PREVIOUS_COMMAND]  # the valve gets this one next sample
    return command, error
