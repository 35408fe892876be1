"""C3 against the actuator's geometry [seed 9.3, figures 9.2-9.4; the regression form is famsim's].

The seed fits its force constraint constant C3 per actuator and finds it falling with the
relaxed length ``L0``, growing like a power of the braid angle ``theta0`` and growing
with the diameter ``D0``; it leaves a formula to future work. A power law is the natural
form for all three (a straight line in log-log axes, positive by construction), so famsim
fits, by ordinary least squares on logarithms,

    ln C3 = a + b ln X                      for X = L0, theta0, D0 apart (figures 9.2-9.4)
    ln C3 = a + b_L ln L0 + b_t ln theta0 + b_D ln D0      combined

with ``L0`` in m, ``theta0`` in rad and ``D0`` in m. A variable that does not vary across
the actuators (the same braid angle on all) cannot be fitted and is left out of the
combined regression, which says so. The prediction for a new geometry is the combined
model's, with a 95% prediction interval from the residual variance and the coefficients'
covariance (``t`` with ``n - k`` degrees of freedom), transformed back from logarithms
(so it is a median, with an asymmetric interval).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from famsim.config import ConfigError
from famsim.params import PlantParameters, StiffnessModel

VARIABLES: tuple[str, ...] = ("relaxed_length", "braid_angle", "relaxed_diameter")
VARIABLE_LABELS = {"relaxed_length": "L0 [mm]", "braid_angle": "theta0 [deg]", "relaxed_diameter": "D0 [mm]"}
DISPLAY_SCALE = {"relaxed_length": 1e3, "braid_angle": 180.0 / math.pi, "relaxed_diameter": 1e3}


class C3RegressionError(ConfigError):
    """Too few or unsuitable actuators for a regression (bad input: exit status 2)."""


@dataclass(frozen=True)
class C3Sample:
    """One fitted actuator: ``name``, ``L0`` [m], ``theta0`` [rad], ``D0`` [m] and its ``c3`` [-]."""

    name: str
    relaxed_length: float
    braid_angle: float
    relaxed_diameter: float
    c3: float

    @classmethod
    def from_plant(cls, plant: PlantParameters) -> C3Sample:
        if plant.tube.model == StiffnessModel.LINEAR:
            raise C3RegressionError(f"{plant.name} has a linear tube, no C3; give Mooney-Rivlin presets")
        if plant.tube.c3 <= 0.0:
            raise C3RegressionError(f"{plant.name} has C3 = {plant.tube.c3:g}; a power law needs C3 > 0")
        g = plant.geometry
        return cls(plant.name, g.relaxed_length, g.relaxed_braid_angle, g.relaxed_diameter, plant.tube.c3)

    def value(self, variable: str) -> float:
        return float(getattr(self, variable))


@dataclass(frozen=True)
class PowerLaw:
    """``ln C3 = intercept + sum(exponents[v] ln v)``, fitted to ``samples`` actuators.

    ``standard_errors`` of the exponents (NaN without residual degrees of freedom),
    ``residual_sd`` in ln C3, ``r_squared`` of the log fit, ``covariance`` of
    ``(intercept, exponents...)`` in the order of ``exponents``.
    """

    variables: tuple[str, ...]
    intercept: float
    exponents: dict[str, float]
    standard_errors: dict[str, float]
    residual_sd: float
    r_squared: float
    samples: int
    covariance: np.ndarray

    def predict_log(self, values: dict[str, float]) -> float:
        return self.intercept + sum(self.exponents[v] * math.log(values[v]) for v in self.variables)

    def to_dict(self) -> dict:
        def clean(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {
            "variables": list(self.variables),
            "intercept": self.intercept,
            "exponents": self.exponents,
            "standard_errors": {k: clean(v) for k, v in self.standard_errors.items()},
            "residual_sd_log": clean(self.residual_sd),
            "r_squared": clean(self.r_squared),
            "samples": self.samples,
            "form": "ln C3 = intercept + sum(exponent * ln variable); SI units",
        }


@dataclass(frozen=True)
class C3Prediction:
    """C3 [-] predicted for a geometry: median ``value`` and a 95% prediction interval."""

    value: float
    low: float
    high: float
    geometry: dict[str, float]
    note: str = ""

    def to_dict(self) -> dict:
        return {
            "c3": self.value,
            "interval_95": [self.low, self.high],
            "geometry_si": self.geometry,
            "note": self.note,
        }


@dataclass(frozen=True)
class C3Regression:
    """Each variable's power law apart, the combined one, and the variables left out."""

    samples: tuple[C3Sample, ...]
    single: dict[str, PowerLaw]
    combined: PowerLaw
    constant: tuple[str, ...]

    def predict(self, relaxed_length: float, braid_angle: float, relaxed_diameter: float) -> C3Prediction:
        """C3 for ``L0`` [m], ``theta0`` [rad], ``D0`` [m] from the combined regression."""
        from scipy.stats import t as student

        values = {
            "relaxed_length": relaxed_length,
            "braid_angle": braid_angle,
            "relaxed_diameter": relaxed_diameter,
        }
        for name, value in values.items():
            if not value > 0.0:
                raise C3RegressionError(f"the geometry's {name} ({value:g}) must be positive")
        law = self.combined
        row = np.array([1.0] + [math.log(values[v]) for v in law.variables])
        centre = law.predict_log(values)
        dof = law.samples - row.size
        if dof < 1:
            raise C3RegressionError(
                f"{law.samples} actuators leave no degree of freedom for an uncertainty of the "
                f"combined regression ({row.size} coefficients); fit more actuators"
            )
        spread = math.sqrt(law.residual_sd**2 + float(row @ law.covariance @ row))
        half = float(student.ppf(0.975, dof)) * spread
        note = "; ".join(
            f"{v} is the same on every fitted actuator ({self.samples[0].value(v):.6g} SI) and is not "
            f"in the regression: the prediction holds for that value"
            for v in self.constant
        )
        return C3Prediction(math.exp(centre), math.exp(centre - half), math.exp(centre + half), values, note)

    def to_dict(self) -> dict:
        return {
            "samples": [
                {
                    "name": s.name,
                    "relaxed_length_m": s.relaxed_length,
                    "braid_angle_rad": s.braid_angle,
                    "relaxed_diameter_m": s.relaxed_diameter,
                    "c3": s.c3,
                }
                for s in self.samples
            ],
            "single": {v: law.to_dict() for v, law in self.single.items()},
            "combined": self.combined.to_dict(),
            "left_out_constant": list(self.constant),
        }


def _log_fit(samples: Sequence[C3Sample], variables: tuple[str, ...]) -> PowerLaw:
    target = np.log([s.c3 for s in samples])
    design = np.column_stack(
        [np.ones(len(samples))] + [np.log([s.value(v) for s in samples]) for v in variables]
    )
    coefficients, *_ = np.linalg.lstsq(design, target, rcond=None)
    residuals = target - design @ coefficients
    dof = len(samples) - design.shape[1]
    variance = float(residuals @ residuals) / dof if dof > 0 else math.nan
    covariance = (
        variance * np.linalg.inv(design.T @ design) if dof > 0 else np.full((design.shape[1],) * 2, np.nan)
    )
    spread = float(np.sum((target - target.mean()) ** 2))
    r_squared = 1.0 - float(residuals @ residuals) / spread if spread > 0 else math.nan
    errors = np.sqrt(np.diag(covariance))
    return PowerLaw(
        variables,
        float(coefficients[0]),
        {v: float(c) for v, c in zip(variables, coefficients[1:])},
        {v: float(e) for v, e in zip(variables, errors[1:])},
        math.sqrt(variance),
        r_squared,
        len(samples),
        covariance,
    )


def fit_c3_regression(samples: Sequence[C3Sample]) -> C3Regression:
    """Power laws of C3 against each geometric variable and combined (module docstring).

    Needs at least 3 actuators; the combined regression needs more actuators than
    coefficients (1 + the number of variables that vary) to give an uncertainty.
    """
    samples = tuple(samples)
    if len(samples) < 3:
        raise C3RegressionError(f"a C3 regression needs at least 3 fitted actuators, not {len(samples)}")
    varying = tuple(v for v in VARIABLES if np.ptp(np.log([s.value(v) for s in samples])) > 1e-9)
    constant = tuple(v for v in VARIABLES if v not in varying)
    if not varying:
        raise C3RegressionError(
            "all the actuators have the same L0, theta0 and D0; C3 cannot be related to geometry"
        )
    single = {v: _log_fit(samples, (v,)) for v in varying}
    design = np.column_stack(
        [np.ones(len(samples))] + [np.log([s.value(v) for s in samples]) for v in varying]
    )
    if np.linalg.matrix_rank(design) < design.shape[1]:
        raise C3RegressionError(
            f"the actuators' {', '.join(varying)} vary together (one is a power of the others), so the combined "
            f"regression cannot separate them; add actuators that vary them independently"
        )
    return C3Regression(samples, single, _log_fit(samples, varying), constant)
