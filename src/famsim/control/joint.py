"""Joint-angle control of the antagonistic joint (docs/joint.md, section "Control").

Two laws, each giving the two valve commands ``(u_f, u_e)`` [V] from the joint angle and
the chamber pressures, tracking an angle ``theta_D`` at a chosen co-contraction (the
pressure sum ``Sigma_D = P_f + P_e``, which sets the joint's stiffness):

- **joint-smc**: sliding mode on the rig's affine form [derived for famsim; MODEL.md 6
  style]. The angle's surface is the slider's, in radians:
  ``s = edd + 3 lam ed + 3 lam^2 e + lam^3 int(e)``, ``e = theta - theta_D``, and the law
  asks for the jerk ``v = theta_ddd_D - 3 lam edd - 3 lam^2 ed - lam^3 e - r(s)``. The
  common mode asks ``Sigma_d = -lam_c (Sigma - Sigma_D)``. With ``Pd_i = a_i + b_i u_i``
  and the torque's pressure sensitivities ``c_f > 0 > c_e``, the two demands

      c_f y_f + c_e y_e = I (v - f),      y_f + y_e = -lam_c (Sigma - Sigma_D) - a_f - a_e

  (``y_i = b_i u_i``: the valves' share of each pressure rate) have the unique solution
  ``y_f = (I (v - f) - c_e w) / (c_f - c_e)``, ``y_e = w - y_f``; then
  ``u_i = kp y_i / b_i`` with ``b_i`` on the side of the sign of ``y_i`` (``b_i > 0``, so
  the side is known before ``u_i`` is). On the nominal model ``sd = -r(s)``: the
  differential mode (torque) tracks the angle, the common mode holds the co-contraction.
- **joint-pid**: a cascade. PID on the angle asks for a pressure difference,
  ``dP_D = -(Kp e + Ki int(e) + D)`` [Pa] (filtered derivative as :mod:`famsim.control.pid`),
  an inner proportional loop gives the differential mode ``u_d = k_d (dP_D - (P_f - P_e))``
  (a flow valve integrates its command: without the inner loop the angle sees an
  integrator in series with the lightly damped joint), and a proportional co-contraction
  loop the common mode, ``u_c = k_c (Sigma_D - Sigma)``: ``u_f = u_c + u_d``,
  ``u_e = u_c - u_d``. A constant bias cannot hold a co-contraction with flow valves (it
  would fill both chambers to supply), hence the loop.

The SMC takes angle, rate and acceleration from the estimator's filtered differences, or,
with ``observer_rate > 0``, from a model-based extended-state observer
(:func:`joint_observer_step`; docs/joint.md section 4).

Both saturate each command to ``[-u_max, u_max]``, replace a non-finite command by 0 V,
and stop integrating ``e`` while a command sits at its limit in the direction the error
drives it (conditional integration).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from famsim._jit import njit
from famsim.control.base import GainSet
from famsim.rigs.antagonist import affine_form, net_torque
from famsim.signal import ESTIMATOR_STATE, EstimatorSettings, estimator_settle, estimator_step

# ---- gain vector slots (SI) -------------------------------------------------------------------
(
    LAMBDA,
    ETA,
    PHI,
    KP,
    KI,
    KD,
    DERIVATIVE_POLE,
    SUM_RATE,
    SUM_GAIN,
    PRESSURE_SUM,
    MAX_COMMAND,
    REACHING,
    DIFFERENCE_GAIN,
    OBSERVER_RATE,
) = range(14)
GAIN_SLOTS = 14
PROPORTIONAL_REACHING, CLASSICAL_REACHING = 0, 1
REACHING_FORMS = {"proportional": PROPORTIONAL_REACHING, "classical": CLASSICAL_REACHING}

# ---- controller state: the estimator's, then the law's ----------------------------------------
INTEGRAL_ERROR = ESTIMATOR_STATE  # int(e) [rad s]
PID_DERIVATIVE = ESTIMATOR_STATE + 1  # filtered derivative term [Pa]
PREVIOUS_ERROR = ESTIMATOR_STATE + 2  # e at the last sample [rad]
PREVIOUS_FLEXOR = ESTIMATOR_STATE + 3  # u_f at the last sample [V]
PREVIOUS_EXTENSOR = ESTIMATOR_STATE + 4  # u_e at the last sample [V]
OBSERVED_ANGLE = ESTIMATOR_STATE + 5  # the model-based observer's angle [rad]
OBSERVED_RATE = ESTIMATOR_STATE + 6  # its rate [rad/s]
OBSERVED_DISTURBANCE = ESTIMATOR_STATE + 7  # its unmodelled acceleration (load torque / I) [rad/s^2]
CONTROLLER_STATE = ESTIMATOR_STATE + 8

SMC_CODE, PID_CODE = 0, 1


@dataclass(frozen=True)
class JointLawSpec:
    """A joint law: compiled code, the gains it needs, whether it needs the rig's model."""

    name: str
    code: int
    required: tuple[str, ...]
    model_based: bool
    summary: str


JOINT_LAWS: dict[str, JointLawSpec] = {
    spec.name: spec
    for spec in (
        JointLawSpec(
            "joint-smc",
            SMC_CODE,
            ("lam", "eta", "phi", "kp", "sum_rate", "pressure_sum"),
            True,
            "joint-angle SMC on the antagonist's affine form, common mode holding the pressure sum",
        ),
        JointLawSpec(
            "joint-pid",
            PID_CODE,
            ("kp", "ki", "kd", "derivative_pole", "sum_gain", "difference_gain", "pressure_sum"),
            False,
            "PID on the joint angle commanding a pressure difference (inner loop, differential "
            "mode) with a pressure-sum loop (common mode)",
        ),
    )
}
"""The joint laws famsim offers, by name."""

JOINT_GAIN_UNITS: dict[str, str] = {
    "lam": "1/s",
    "eta": "1/s (proportional reaching) or rad/s^3 (classical)",
    "phi": "rad/s^2",
    "kp": "- (joint-smc) or Pa/rad (joint-pid)",
    "ki": "Pa/(rad*s)",
    "kd": "Pa*s/rad",
    "derivative_pole": "1/s",
    "sum_rate": "1/s",
    "sum_gain": "V/Pa",
    "difference_gain": "V/Pa",
    "observer_rate": "1/s",
    "pressure_sum": "Pa",
    "max_command": "V",
}
"""SI unit of each joint gain."""


@dataclass(frozen=True)
class JointGains(GainSet):
    """Every gain a joint law may use, SI (NaN: not given); units in :data:`JOINT_GAIN_UNITS`.

    ``pressure_sum`` is the co-contraction ``Sigma_D = P_f + P_e`` [Pa] both laws hold.
    """

    lam: float = math.nan
    eta: float = math.nan
    phi: float = math.nan
    kp: float = math.nan
    ki: float = 0.0
    kd: float = 0.0
    derivative_pole: float = math.nan
    sum_rate: float = math.nan
    sum_gain: float = math.nan
    pressure_sum: float = math.nan
    max_command: float = 10.0
    reaching: str = "proportional"
    difference_gain: float = math.nan
    observer_rate: float = 0.0

    def to_vector(self) -> np.ndarray:
        vector = np.zeros(GAIN_SLOTS)
        for slot, value in (
            (LAMBDA, self.lam),
            (ETA, self.eta),
            (PHI, self.phi),
            (KP, self.kp),
            (KI, self.ki),
            (KD, self.kd),
            (DERIVATIVE_POLE, self.derivative_pole),
            (SUM_RATE, self.sum_rate),
            (SUM_GAIN, self.sum_gain),
            (PRESSURE_SUM, self.pressure_sum),
            (MAX_COMMAND, self.max_command),
            (DIFFERENCE_GAIN, self.difference_gain),
            (OBSERVER_RATE, self.observer_rate),
        ):
            vector[slot] = value
        vector[REACHING] = REACHING_FORMS[self.reaching]
        return vector


def check_joint_gains(law: str, gains: JointGains) -> None:
    """Refuse an unknown joint law or a missing or out-of-range gain, naming the fix."""
    if law not in JOINT_LAWS:
        raise ValueError(f"unknown joint law {law!r}; choose one of {', '.join(JOINT_LAWS)}")
    if gains.reaching not in REACHING_FORMS:
        raise ValueError(
            f"reaching form {gains.reaching!r} is unknown; choose one of {', '.join(REACHING_FORMS)}"
        )
    for name in JOINT_LAWS[law].required:
        value = getattr(gains, name)
        if not math.isfinite(value):
            raise ValueError(
                f"law {law!r} needs the gain {name!r} [{JOINT_GAIN_UNITS[name]}]; add it to the gains"
            )
        if value < 0.0 or (
            value == 0.0
            and name in ("lam", "phi", "eta", "kp", "derivative_pole", "pressure_sum", "difference_gain")
        ):
            raise ValueError(f"gain {name!r} of law {law!r} must be positive (got {value:g})")
    if not (math.isfinite(gains.observer_rate) and gains.observer_rate >= 0.0):
        raise ValueError(
            f"gain 'observer_rate' must be 0 (no observer) or positive (got {gains.observer_rate:g} 1/s)"
        )
    if not gains.max_command > 0.0:
        raise ValueError(f"max_command must be positive (got {gains.max_command:g} V)")


@njit
def _saturation(value: float) -> float:
    return min(1.0, max(-1.0, value))


@njit
def _reaching(surface: float, gains) -> float:
    layer = _saturation(surface / gains[PHI])
    if int(gains[REACHING]) == CLASSICAL_REACHING:
        return gains[ETA] * layer
    return gains[ETA] * abs(surface) * layer


@njit
def _integrate_error(state, error: float, sample_period: float, gains) -> None:
    """Conditional integration: a positive error asks for less flexor and more extensor, so
    it would wind up while ``u_f`` sits at ``-u_max`` or ``u_e`` at ``+u_max`` (and the
    other way round for a negative error)."""
    limit = gains[MAX_COMMAND]
    flexor, extensor = state[PREVIOUS_FLEXOR], state[PREVIOUS_EXTENSOR]
    if error > 0.0 and (flexor <= -limit or extensor >= limit):
        return
    if error < 0.0 and (flexor >= limit or extensor <= -limit):
        return
    state[INTEGRAL_ERROR] += error * sample_period


@njit
def _limited(command: float, limit: float) -> float:
    """Saturated to ``[-limit, limit]`` [V]; a non-finite command becomes 0 V."""
    if not math.isfinite(command):
        return 0.0
    return min(limit, max(-limit, command))


@njit
def _per_volt(demand: float, fill: float, vent: float) -> float:
    """``demand / b`` on the side of the demand's sign; no authority left saturates; a
    non-finite demand stays non-finite (and becomes 0 V at the guard)."""
    if not math.isfinite(demand):
        return math.nan
    gain = fill if demand >= 0.0 else vent
    if gain <= 0.0 or not math.isfinite(gain):
        return math.copysign(1e30, demand)
    return demand / gain


@njit
def joint_smc_command(
    state,
    error: float,
    error_rate: float,
    error_accel: float,
    desired_jerk: float,
    angle: float,
    rate: float,
    accel: float,
    flexor_pressure: float,
    extensor_pressure: float,
    sample_period: float,
    gains,
    p_model,
):
    """``(u_f, u_e [V] unsaturated, s [rad/s^2])`` of the joint SMC (module docstring)."""
    lam = gains[LAMBDA]
    _integrate_error(state, error, sample_period, gains)
    surface = error_accel + 3.0 * lam * error_rate + 3.0 * lam**2 * error + lam**3 * state[INTEGRAL_ERROR]
    jerk = (
        desired_jerk
        - 3.0 * lam * error_accel
        - 3.0 * lam**2 * error_rate
        - lam**3 * error
        - _reaching(surface, gains)
    )
    f, c_f, c_e, a_f, a_e, b_f_fill, b_f_vent, b_e_fill, b_e_vent = affine_form(
        angle, rate, accel, flexor_pressure, extensor_pressure, p_model
    )
    sum_demand = -gains[SUM_RATE] * (flexor_pressure + extensor_pressure - gains[PRESSURE_SUM]) - a_f - a_e
    spread = c_f - c_e
    if not spread > 0.0:  # both tendons slack: no torque authority; hold the co-contraction
        flexor_share = 0.5 * sum_demand
    else:
        flexor_share = (p_model.inertia * (jerk - f) - c_e * sum_demand) / spread
    extensor_share = sum_demand - flexor_share
    kp = gains[KP]
    return (
        kp * _per_volt(flexor_share, b_f_fill, b_f_vent),
        kp * _per_volt(extensor_share, b_e_fill, b_e_vent),
        surface,
    )


@njit
def joint_pid_command(
    state, error: float, flexor_pressure: float, extensor_pressure: float, sample_period: float, gains
):
    """``(u_f, u_e [V] unsaturated, e [rad])`` of the joint PID: the angle PID asks for a
    pressure difference ``dP_D = -(Kp e + Ki int(e) + D)`` [Pa], an inner proportional loop
    on the measured difference gives the differential command ``u_d = k_d (dP_D - (P_f - P_e))``,
    the co-contraction loop the common one ``u_c = k_c (Sigma_D - Sigma)``."""
    _integrate_error(state, error, sample_period, gains)
    pole = gains[DERIVATIVE_POLE]
    derivative = (state[PID_DERIVATIVE] + gains[KD] * pole * (error - state[PREVIOUS_ERROR])) / (
        1.0 + pole * sample_period
    )
    state[PID_DERIVATIVE] = derivative
    state[PREVIOUS_ERROR] = error
    difference_demand = -(gains[KP] * error + gains[KI] * state[INTEGRAL_ERROR] + derivative)
    differential = gains[DIFFERENCE_GAIN] * (difference_demand - (flexor_pressure - extensor_pressure))
    common = gains[SUM_GAIN] * (gains[PRESSURE_SUM] - flexor_pressure - extensor_pressure)
    return common + differential, common - differential, error


@njit
def joint_observer_step(
    state,
    time: float,
    measured_angle: float,
    flexor_pressure: float,
    extensor_pressure: float,
    sample_period: float,
    gains,
    p_model,
):
    """``(theta [rad], theta_d [rad/s], theta_dd [rad/s^2])`` from the model-based observer.

    An extended-state observer on the joint's mechanics: the model's acceleration from the
    measured pressures, ``tau(theta_hat, theta_d_hat, P_f, P_e) / I`` (no load torque: the
    law cannot know it), plus an estimated unmodelled acceleration ``d_hat`` (the load, model
    errors), corrected by the encoder's innovation with all three poles at ``-w_o``
    (``l = 3 w_o, 3 w_o^2, w_o^3``), forward Euler at the sample period. The differenced
    encoder angle amplifies the count's quantisation by ``1 / T^2`` in the acceleration; the
    observer's acceleration carries the pressure noise through the torque instead (about
    ``r A / I`` per Pa), and its rate one integration of it.
    """
    rate_gain = gains[OBSERVER_RATE]
    observed_angle, observed_rate = state[OBSERVED_ANGLE], state[OBSERVED_RATE]
    disturbance = state[OBSERVED_DISTURBANCE]
    model_accel = (
        net_torque(time, observed_angle, observed_rate, flexor_pressure, extensor_pressure, p_model)
        / p_model.inertia
    )
    accel = model_accel + disturbance
    innovation = measured_angle - observed_angle
    state[OBSERVED_ANGLE] = observed_angle + sample_period * (observed_rate + 3.0 * rate_gain * innovation)
    state[OBSERVED_RATE] = observed_rate + sample_period * (accel + 3.0 * rate_gain**2 * innovation)
    state[OBSERVED_DISTURBANCE] = disturbance + sample_period * rate_gain**3 * innovation
    return observed_angle, observed_rate, accel


@njit
def joint_controller_step(
    law: int,
    gains,
    coefficients,
    state,
    time: float,
    measured_angle: float,
    measured_flexor_pressure: float,
    measured_extensor_pressure: float,
    reference,
    sample_period: float,
    p_model,
    exact: bool,
    exact_states,
):
    """One sample of a joint law: ``(u_f, u_e [V] saturated, s)``, ``state`` updated.

    ``reference`` is ``(theta_D, theta_d_D, theta_dd_D, theta_ddd_D)``; with ``exact`` the
    estimator is bypassed and ``exact_states`` ``(theta, theta_d, theta_dd)`` are used.
    """
    if exact:
        angle, rate, accel = exact_states[0], exact_states[1], exact_states[2]
        observed_rate, observed_accel = rate, accel
    else:
        angle, rate, accel, observed_rate, observed_accel, _ = estimator_step(
            coefficients, state, measured_angle, 0.0, sample_period
        )
        if law == SMC_CODE and gains[OBSERVER_RATE] > 0.0:
            angle, rate, accel = joint_observer_step(
                state,
                time,
                measured_angle,
                measured_flexor_pressure,
                measured_extensor_pressure,
                sample_period,
                gains,
                p_model,
            )
            observed_rate, observed_accel = rate, accel
    desired, desired_rate, desired_accel, desired_jerk = reference
    error = angle - desired
    if law == SMC_CODE:
        flexor, extensor, surface = joint_smc_command(
            state,
            error,
            rate - desired_rate,
            accel - desired_accel,
            desired_jerk,
            angle,
            observed_rate,
            observed_accel,
            measured_flexor_pressure,
            measured_extensor_pressure,
            sample_period,
            gains,
            p_model,
        )
    else:
        flexor, extensor, surface = joint_pid_command(
            state, error, measured_flexor_pressure, measured_extensor_pressure, sample_period, gains
        )
    limit = gains[MAX_COMMAND]
    flexor = _limited(flexor, limit)
    extensor = _limited(extensor, limit)
    state[PREVIOUS_FLEXOR] = flexor
    state[PREVIOUS_EXTENSOR] = extensor
    return flexor, extensor, surface


@njit
def joint_controller_settle(coefficients, state, angle: float) -> None:
    """A controller state at rest at ``angle`` [rad]."""
    for index in range(state.shape[0]):
        state[index] = 0.0
    estimator_settle(coefficients, state, angle, 0.0)
    state[OBSERVED_ANGLE] = angle


@dataclass(frozen=True)
class JointController:
    """A joint law (:data:`JOINT_LAWS`), its gains, sample period [s] and estimator (the
    angle through the same filters as the slider's position)."""

    law: str
    gains: JointGains
    sample_period: float
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)

    def __post_init__(self) -> None:
        check_joint_gains(self.law, self.gains)
        if not (math.isfinite(self.sample_period) and self.sample_period > 0.0):
            raise ValueError(f"the controller sample period must be positive (got {self.sample_period!r} s)")

    @property
    def code(self) -> int:
        return JOINT_LAWS[self.law].code

    def init(self, angle: float) -> np.ndarray:
        state = np.zeros(CONTROLLER_STATE)
        joint_controller_settle(self.estimator.coefficients(self.sample_period), state, float(angle))
        return state

    def step(
        self,
        state: np.ndarray,
        time: float,
        angle: float,
        flexor_pressure: float,
        extensor_pressure: float,
        reference: tuple[float, float, float, float],
        model,
    ) -> tuple[float, float, np.ndarray]:
        """``(u_f, u_e [V], new_state)`` for one sample; ``model``: the rig's
        :class:`~famsim.rigs.antagonist.JointParameters` the SMC observes with."""
        new_state = np.array(state, dtype=float)
        flexor, extensor, _ = joint_controller_step(
            self.code,
            self.gains.to_vector(),
            self.estimator.coefficients(self.sample_period),
            new_state,
            float(time),
            float(angle),
            float(flexor_pressure),
            float(extensor_pressure),
            tuple(float(r) for r in reference),
            self.sample_period,
            model,
            False,
            (0.0, 0.0, 0.0),
        )
        return flexor, extensor, new_state
