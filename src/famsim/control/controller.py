"""Controllers as explicit-state, sampled objects, and the one compiled step they share.

A :class:`Controller` is a law (by name, from :data:`LAWS`), its :class:`Gains` in SI, a
sample period, an estimator (:class:`famsim.signal.EstimatorSettings`) and, for the
model-based laws, the plant model it observes with. ``init()`` gives a state and
``step(state, time, measurement, reference) -> (u, state)`` advances it (DESIGN.md
principle 2); the closed-loop runner calls the same compiled :func:`controller_step` in place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from famsim._jit import njit
from famsim.control import base
from famsim.control.impedance import lic_command, smic_command
from famsim.control.pid import pid_command
from famsim.control.smc import qsmc_command, smc_command
from famsim.control.statefeedback import StateFeedbackGains, statefeedback_command
from famsim.signal import EstimatorSettings, estimator_settle, estimator_step
from famsim.stand import Measurement

if TYPE_CHECKING:
    from famsim.params import PlantParameters


class LawCode(IntEnum):
    SMC = 0
    QSMC = 1
    LIC = 2
    SMIC = 3
    PID = 4
    STATEFEEDBACK = 5


@dataclass(frozen=True)
class LawSpec:
    """A control law: its compiled code, the gains it needs, and whether it needs a model."""

    name: str
    code: LawCode
    required: tuple[str, ...]
    model_based: bool
    summary: str


LAWS: dict[str, LawSpec] = {
    spec.name: spec
    for spec in (
        LawSpec(
            "smc",
            LawCode.SMC,
            ("lam", "eta", "phi", "kp"),
            True,
            "model-based SMC with observation (seed 6.32; 6.51 with the HAM model)",
        ),
        LawSpec(
            "ham-smc",
            LawCode.SMC,
            ("lam", "eta", "phi", "kp"),
            True,
            "HAM position SMC (seed 6.51): SMC fed by the full HAM model",
        ),
        LawSpec("qsmc", LawCode.QSMC, ("lam", "q", "eta", "phi", "kp"), False, "model-free qSMC (seed 6.31)"),
        LawSpec(
            "pismc",
            LawCode.QSMC,
            ("lam", "q", "eta", "phi", "kp", "ki"),
            False,
            "qSMC with integral action on the surface (seed table 7.3)",
        ),
        LawSpec(
            "lic",
            LawCode.LIC,
            ("kp", "virtual_mass", "virtual_damping", "virtual_stiffness"),
            False,
            "linear impedance control (seed 6.33)",
        ),
        LawSpec(
            "smic",
            LawCode.SMIC,
            ("kp", "eta", "phi", "virtual_mass", "virtual_damping", "virtual_stiffness"),
            True,
            "sliding mode impedance control (seed 6.38-6.43, re-derived); kp is Keq",
        ),
        LawSpec(
            "pid",
            LawCode.PID,
            ("kp", "ki", "kd", "derivative_pole"),
            False,
            "PID with filtered derivative and anti-windup (seed table 7.6)",
        ),
        LawSpec(
            "statefeedback",
            LawCode.STATEFEEDBACK,
            (),
            False,
            "state feedback u = u_ref - K (z - z_ref) - k_i int(e) (an LQR, say); gains: StateFeedbackGains",
        ),
    )
}

REACHING_FORMS = {"proportional": base.PROPORTIONAL_REACHING, "classical": base.CLASSICAL_REACHING}

GAIN_UNITS: dict[str, str] = {
    "lam": "1/s",
    "q": "",
    "eta": "depends on the reaching form",
    "phi": "surface unit",
    "kp": "depends on the law",
    "ki": "depends on the law",
    "kd": "V*s/m",
    "derivative_pole": "1/s",
    "virtual_mass": "kg",
    "virtual_damping": "N*s/m",
    "virtual_stiffness": "N/m",
    "desired_force": "N",
}


@dataclass(frozen=True)
class Gains(base.GainSet):
    """Every gain a famsim law may use, in SI (NaN: not given).

    ``lam`` [1/s]; ``q`` [-]; ``eta`` [1/s] with the seed's reaching term ``eta |s| sat(s/phi)``
    or [m/s^3] with the classical ``eta sat(s/phi)``; ``phi`` [m/s^2]; ``kp`` [-] for SMC and
    SMIC (``Keq``), [V s^3/m] for qSMC and PISMC, [V/N] for LIC, [V/m] for PID; ``ki``
    [1/s^2] for PISMC, [V/(m s)] for PID; ``kd`` [V s/m]; ``derivative_pole`` [1/s];
    ``virtual_mass`` [kg], ``virtual_damping`` [N s/m], ``virtual_stiffness`` [N/m],
    ``desired_force`` [N]; ``max_command`` [V].
    """

    lam: float = math.nan
    q: float = 1.0
    eta: float = math.nan
    phi: float = math.nan
    kp: float = math.nan
    ki: float = 0.0
    kd: float = 0.0
    derivative_pole: float = math.nan
    virtual_mass: float = math.nan
    virtual_damping: float = math.nan
    virtual_stiffness: float = math.nan
    desired_force: float = 0.0
    reaching: str = "proportional"
    max_command: float = 10.0

    def to_vector(self) -> np.ndarray:
        vector = np.zeros(base.GAIN_SLOTS)
        vector[base.LAMBDA] = self.lam
        vector[base.EXPONENT] = self.q
        vector[base.ETA] = self.eta
        vector[base.PHI] = self.phi
        vector[base.KP] = self.kp
        vector[base.KI] = self.ki
        vector[base.KD] = self.kd
        vector[base.DERIVATIVE_POLE] = self.derivative_pole
        vector[base.VIRTUAL_MASS] = self.virtual_mass
        vector[base.VIRTUAL_DAMPING] = self.virtual_damping
        vector[base.VIRTUAL_STIFFNESS] = self.virtual_stiffness
        vector[base.DESIRED_FORCE] = self.desired_force
        vector[base.REACHING] = REACHING_FORMS[self.reaching]
        vector[base.MAX_COMMAND] = self.max_command
        vector[base.SURFACE_RATE] = self.lam**self.q if math.isfinite(self.lam) else math.nan
        return vector


def check_gains(law: str, gains: Gains) -> None:
    """Refuse a law that is unknown or misses a gain it needs, naming the fix."""
    if law not in LAWS:
        raise ValueError(f"unknown control law {law!r}; choose one of {', '.join(LAWS)}")
    if (law == "statefeedback") != isinstance(gains, StateFeedbackGains):
        raise ValueError(
            f"law {law!r} and gains {type(gains).__name__} do not go together: the state-feedback law takes "
            "famsim.control.statefeedback.StateFeedbackGains (K and its operating point), every other law Gains"
        )
    if gains.reaching not in REACHING_FORMS:
        raise ValueError(
            f"reaching form {gains.reaching!r} is unknown; choose one of {', '.join(REACHING_FORMS)}"
        )
    for name in LAWS[law].required:
        value = getattr(gains, name)
        if not math.isfinite(value):
            raise ValueError(f"law {law!r} needs the gain {name!r} [{GAIN_UNITS[name]}]; add it to the gains")
        must_be_positive = (
            name in ("lam", "phi", "eta", "derivative_pole")
            or (name == "virtual_mass" and law == "smic")
            or (name == "kp" and law not in ("pid", "lic"))
        )
        if must_be_positive and value <= 0.0:
            raise ValueError(f"gain {name!r} of law {law!r} must be positive (got {value:g})")
        if value < 0.0:
            raise ValueError(f"gain {name!r} of law {law!r} must not be negative (got {value:g})")
    if gains.q < 1.0:
        raise ValueError(f"gain 'q' must be at least 1 (got {gains.q:g}); Lq = lam^q [MODEL.md 6]")
    if not gains.max_command > 0.0:
        raise ValueError(f"max_command must be positive (got {gains.max_command:g} V)")


@njit
def controller_step(
    law: int,
    gains: np.ndarray,
    coefficients: np.ndarray,
    state: np.ndarray,
    time: float,
    measured_position: float,
    measured_pressure: float,
    measured_tension: float,
    reference,
    sample_period: float,
    p_model,
    exact: bool,
    exact_states,
):
    """One sample of any famsim controller: ``(u [V] saturated, s)`` and ``state`` updated.

    ``reference`` is ``(x_D, xd_D, xdd_D, xddd_D)``; with ``exact`` the estimator is
    bypassed and ``exact_states`` ``(x, xd, xdd, tension rate)`` are used as observed.
    ``s`` is the law's surface (SMC family [m/s^2], SMIC [m/s^2]), LIC's impedance
    residual [N], or PID's error [m], for plots and tests.
    """
    if exact:
        position, velocity, accel = exact_states[0], exact_states[1], exact_states[2]
        observed_velocity, observed_accel, tension_rate = velocity, accel, exact_states[3]
    else:
        position, velocity, accel, observed_velocity, observed_accel, tension_rate = estimator_step(
            coefficients, state, measured_position, measured_tension, sample_period
        )
    desired, desired_velocity, desired_accel, desired_jerk = reference
    error = position - desired
    error_rate = velocity - desired_velocity
    error_accel = accel - desired_accel
    force = base.CONTROLLER_FORCE_SIGN * measured_tension
    force_rate = base.CONTROLLER_FORCE_SIGN * tension_rate
    if law == LawCode.SMC:
        command, surface = smc_command(
            state,
            time,
            error,
            error_rate,
            error_accel,
            desired_jerk,
            position,
            observed_velocity,
            observed_accel,
            measured_pressure,
            sample_period,
            gains,
            p_model,
        )
    elif law == LawCode.QSMC:
        command, surface = qsmc_command(
            state, error, error_rate, error_accel, desired_jerk, sample_period, gains
        )
    elif law == LawCode.LIC:
        command, surface = lic_command(force, error, error_rate, error_accel, gains)
    elif law == LawCode.SMIC:
        command, surface = smic_command(
            time,
            force,
            force_rate,
            error,
            error_rate,
            error_accel,
            desired_jerk,
            position,
            observed_velocity,
            observed_accel,
            measured_pressure,
            gains,
            p_model,
        )
    elif law == LawCode.STATEFEEDBACK:
        command, surface = statefeedback_command(
            state, position, velocity, measured_pressure, desired, desired_velocity, sample_period, gains
        )
    else:
        command, surface = pid_command(state, error, sample_period, gains)
    command = base.limited_command(command, gains)
    state[base.PREVIOUS_COMMAND] = command
    return command, surface


@njit
def controller_settle(coefficients: np.ndarray, state: np.ndarray, position: float, tension: float) -> None:
    """A controller state at rest at ``position`` [m] with the load cell at ``tension`` [N]."""
    for index in range(state.shape[0]):
        state[index] = 0.0
    state[base.PREVIOUS_ERROR] = math.nan  # PID: no previous sample yet (famsim.control.pid)
    estimator_settle(coefficients, state, position, tension)


@dataclass(frozen=True)
class Controller:
    """A control law with its gains, sample period [s], estimator and (model-based laws)
    the plant model it observes with."""

    law: str
    gains: Gains
    sample_period: float
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    model: PlantParameters | None = None

    def __post_init__(self) -> None:
        check_gains(self.law, self.gains)
        if not (math.isfinite(self.sample_period) and self.sample_period > 0.0):
            raise ValueError(f"the controller sample period must be positive (got {self.sample_period!r} s)")
        if LAWS[self.law].model_based and self.model is None:
            raise ValueError(
                f"law {self.law!r} is model-based: give the plant model it observes with (model=...)"
            )

    @property
    def code(self) -> int:
        return int(LAWS[self.law].code)

    def gain_vector(self) -> np.ndarray:
        """The gains as the compiled step reads them (a fresh copy: callers may change it)."""
        return self._compiled_gains.copy()

    @cached_property
    def _compiled_gains(self) -> np.ndarray:
        return self.gains.to_vector()

    def filter_coefficients(self) -> np.ndarray:
        return self._coefficients

    @cached_property
    def _coefficients(self) -> np.ndarray:
        return self.estimator.coefficients(self.sample_period)

    def model_tree(self, placeholder=None):  # noqa: ANN001, ANN201 - compiled plant mirrors
        """The observer model's compiled parameters, without its scripted disturbance (the
        controller cannot know it). A model-free law gets ``placeholder`` (any compiled
        plant; it is never read), so that every law shares one compiled step."""
        if self.model is None:
            return placeholder if placeholder is not None else _placeholder_model()
        return self._model_tree

    @cached_property
    def _model_tree(self):  # noqa: ANN202
        from famsim.params import without_disturbance

        return without_disturbance(self.model).compiled()

    def init(self, measurement: Measurement) -> np.ndarray:
        """The state of a controller at rest at this measurement."""
        state = np.zeros(base.CONTROLLER_STATE)
        controller_settle(
            self.filter_coefficients(), state, float(measurement.position), float(measurement.tension)
        )
        return state

    def step(
        self,
        state: np.ndarray,
        time: float,
        measurement: Measurement,
        reference: tuple[float, float, float, float],
    ) -> tuple[float, np.ndarray]:
        """``(u [V], new_state)``; ``state`` is not modified. The gains, filters and model
        are compiled once, when the controller is made."""
        new_state = np.array(state, dtype=float)
        command = self.step_in_place(new_state, time, measurement, reference)
        return command, new_state

    def step_in_place(
        self,
        state: np.ndarray,
        time: float,
        measurement: Measurement,
        reference: tuple[float, float, float, float],
    ) -> float:
        """:meth:`step` advancing ``state`` in place (no copy): the real-time loop's form."""
        command, _ = controller_step(
            self.code,
            self._compiled_gains,
            self._coefficients,
            state,
            float(time),
            float(measurement.position),
            float(measurement.pressure),
            float(measurement.tension),
            (float(reference[0]), float(reference[1]), float(reference[2]), float(reference[3])),
            self.sample_period,
            self.model_tree(),
            False,
            (0.0, 0.0, 0.0, 0.0),
        )
        return command


_PLACEHOLDER: list = []


def _placeholder_model():  # noqa: ANN202
    """A compiled plant for model-free laws to carry (never read): built once."""
    if not _PLACEHOLDER:
        from famsim.config import load_plant

        _PLACEHOLDER.append(load_plant("pam-23mm-linear").compiled())
    return _PLACEHOLDER[0]
