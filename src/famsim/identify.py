"""Fitting model constants to measurements, and the seed's accuracy metrics [seed 8.1.1, 10.1, app. A].

Three fits share one estimator (:func:`robust_least_squares`):

- :func:`fit_quasi_static`: the tube constants from quasi-static tests, free or loaded:
  ``C1, C2, C3`` of the Mooney-Rivlin tube, or ``k`` of the linear one, optionally with
  the Ogden-Roxburgh Mullins constants ``r, m, beta`` (:mod:`famsim.muscle.mullins`). The
  model contraction at each recorded pressure is the rest state of
  :mod:`famsim.quasistatic`, solved point by point in recorded order so that the Mullins
  history (the largest contraction so far) follows the test; residuals are displacements.
- :func:`fit_dynamic`: the load's ``damping``, the friction ``coefficient``, the valve's
  ``flow_gain`` (linear valve) or ``max_area`` (orifice, servo) and the ``dead_volume``, by
  simulating each recorded command with :func:`famsim.simulate.simulate_open_loop` from
  the recorded first state, and matching contraction and pressure.

The estimator: bounded least squares (scipy's ``least_squares``, trust-region reflective)
in scaled parameters; a first pass with the ordinary loss estimates each channel's noise
(``1.4826 * MAD`` of its residuals), then a second pass weights each channel by it and uses
the robust ``soft_l1`` loss with ``f_scale = 3`` noise levels, so outliers beyond about
three standard deviations count linearly, not quadratically. Confidence intervals are the
classical ones at the optimum: ``cov = s^2 (J^T J)^-1`` with ``J`` the Jacobian of the
weighted residuals and ``s^2`` their variance with ``n - p`` degrees of freedom, and
95% intervals ``+- t(0.975, n - p) sd``. They are linearised (exact for a linear model with
Gaussian noise); a parameter at a bound, or a Jacobian without full rank, is reported as
such instead of with an interval.

Accuracy as the seed states it (:func:`displacement_accuracy`): the displacement error of
model against data as a percentage of the maximum stroke, on the pressurizing and
depressurizing branches apart. The seed reached a maximum quasi-static error of 5% and a
mean dynamic error of 10% of the stroke; those are the thresholds reported against.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from famsim._jit import njit
from famsim.config import ConfigError
from famsim.data import DynamicData, QuasiStaticData
from famsim.geometry import BraidGeometry
from famsim.params import FrictionModel, PlantParameters, StiffnessModel, ValveModel
from famsim.quasistatic import EquilibriumError, static_residual
from famsim.quasistatic import _compiled_upper_bracket as _upper_bracket

QUASI_STATIC_THRESHOLD = 5.0
"""[% of max stroke] the seed's quasi-static accuracy: maximum error at most 5% [seed 8.1.1]."""
DYNAMIC_THRESHOLD = 10.0
"""[% of max stroke] the seed's dynamic accuracy: mean error at most 10% [seed 8.1.1, 10.1]."""


class FitError(ConfigError):
    """A fit that cannot be set up from the given preset and data (bad input: exit status 2)."""


# ---- the quasi-static model over a recorded test -----------------------------------------

_PIECEWISE = int(StiffnessModel.PIECEWISE)
_ROOT_ITERATIONS = 100


@njit(inline="never")
def _residual(contraction: float, pressure: float, sign: float, tension: float, p: tuple) -> float:
    # a call, not inlined: the force chain is compiled once instead of at every use below
    return static_residual(contraction, pressure, sign, tension, p)


# _upper_bracket: the reference solver's bracket search, compiled (in famsim.quasistatic),
# so that the whole rest-state solve runs inside compiled code


@njit(inline="never")
def _root(
    pressure: float,
    sign: float,
    tension: float,
    low: float,
    high: float,
    f_low: float,
    f_high: float,
    p: tuple,
) -> float:
    """Illinois regula falsi on a bracket with ``f_low > 0 > f_high``: superlinear and safe."""
    tolerance = 1e-15 * p.geometry.relaxed_length + 1e-16
    side = 0
    for _ in range(_ROOT_ITERATIONS):
        middle = (low * f_high - high * f_low) / (f_high - f_low)
        if not (low < middle < high):
            middle = 0.5 * (low + high)
        value = _residual(middle, pressure, sign, tension, p)
        if value > 0.0:
            low, f_low = middle, value
            if side == 1:
                f_high *= 0.5
            side = 1
        else:
            high, f_high = middle, value
            if side == -1:
                f_low *= 0.5
            side = -1
        if high - low <= tolerance or value == 0.0:
            break
    return 0.5 * (low + high) if high - low <= tolerance else middle


@njit(inline="never")
def _rest_contraction(pressure: float, sign: float, tension: float, p: tuple) -> float:
    """Contraction at rest [m], or NaN when there is none below the braid limit."""
    high = _upper_bracket(pressure, p)
    at_rest = _residual(0.0, pressure, sign, tension, p)
    if at_rest <= 0.0:
        if p.tube.model != _PIECEWISE:
            return 0.0
        longest = -(p.geometry.braid_length - p.geometry.relaxed_length) * (1.0 - 1e-9)
        low = max(-1e-3 * p.geometry.relaxed_length, longest)
        value = _residual(low, pressure, sign, tension, p)
        while not value > 0.0:
            if low <= longest:
                return math.nan
            low = max(2.0 * low, longest)
            value = _residual(low, pressure, sign, tension, p)
        return _root(pressure, sign, tension, low, 0.0, value, at_rest, p)
    stop = p.contraction_stop
    if 0.0 < stop < high and _residual(stop, pressure, sign, tension, p) >= 0.0:
        return stop  # held at the end stop
    at_limit = _residual(high, pressure, sign, tension, p)
    if not at_limit < 0.0:
        return math.nan
    return _root(pressure, sign, tension, 0.0, high, at_rest, at_limit, p)


@njit(inline="never")
def _curve(p: tuple, pressures: np.ndarray, signs: np.ndarray, tensions: np.ndarray) -> np.ndarray:
    out = np.empty(pressures.shape[0])
    for index in range(pressures.shape[0]):
        out[index] = _rest_contraction(pressures[index], signs[index], tensions[index], p)
    return out


def quasi_static_contractions(plant: PlantParameters, tests: Sequence[QuasiStaticData]) -> np.ndarray:
    """Model contractions [m] at each recorded point of ``tests``, in order, concatenated.

    Each point is the rest state at its pressure [Pa] under its
    load [N] on its branch; the tests are taken as one history, in the order given (a tube
    remembers its largest contraction from one test to the next: with Mullins softening
    the prior maximum of each point is the largest contraction before it). NaN where the
    muscle has no rest state below the braid limit.
    """
    pressures = np.concatenate([t.pressure for t in tests])
    signs = np.concatenate([np.where(t.pressurizing, 1.0, -1.0) for t in tests])
    tensions = np.concatenate([t.load for t in tests])
    if plant.mullins.r <= 0.0:
        return _curve(plant.compiled(), pressures, signs, tensions)
    # sequential: the history variable changes the parameters of the points after it
    out = np.empty(pressures.shape[0])
    largest = plant.mullins.prior_contraction
    params = plant.compiled()
    for index in range(pressures.shape[0]):
        if largest != params.mullins.prior_contraction:
            params = plant.replace(
                mullins=dataclasses.replace(plant.mullins, prior_contraction=largest)
            ).compiled()
        out[index] = _rest_contraction(
            float(pressures[index]), float(signs[index]), float(tensions[index]), params
        )
        if out[index] > largest:
            largest = float(out[index])
    return out


# ---- the estimator -------------------------------------------------------------------------


@dataclass(frozen=True)
class Estimate:
    """One fitted parameter in SI units.

    ``low``/``high`` bound the 95% confidence interval; NaN when there is none (``at_bound``
    or a rank-deficient Jacobian). ``standard_error`` in the parameter's unit.
    """

    name: str
    unit: str
    value: float
    standard_error: float
    low: float
    high: float
    at_bound: bool
    initial: float

    def contains(self, truth: float) -> bool:
        """True when ``truth`` lies inside the 95% interval."""
        return bool(self.low <= truth <= self.high)

    def to_dict(self) -> dict:
        def clean(value: float) -> float | None:
            return float(value) if math.isfinite(value) else None

        return {
            "value": self.value,
            "unit": self.unit,
            "standard_error": clean(self.standard_error),
            "interval_95": [clean(self.low), clean(self.high)],
            "at_bound": self.at_bound,
            "initial": self.initial,
        }


@dataclass(frozen=True)
class LeastSquaresResult:
    """What :func:`robust_least_squares` found: values in SI, intervals, how it went."""

    estimates: dict[str, Estimate]
    success: bool
    message: str
    evaluations: int
    noise: dict[str, float]
    points: int
    rank_deficient: bool

    def values(self) -> dict[str, float]:
        return {name: e.value for name, e in self.estimates.items()}


@dataclass(frozen=True)
class Unknown:
    """A parameter to fit: its name, SI unit, start, bounds (SI) and typical size for scaling."""

    name: str
    unit: str
    initial: float
    lower: float
    upper: float
    scale: float


def robust_least_squares(
    channels: Callable[[np.ndarray], Sequence[np.ndarray]],
    unknowns: Sequence[Unknown],
    channel_names: Sequence[str],
) -> LeastSquaresResult:
    """Bounded, robust least squares with linearised 95% intervals (module docstring).

    ``channels(values)`` returns one residual array per channel [channel unit] for the SI
    parameter values ``values``; NaN residuals (no model answer) are replaced by a large
    penalty so the optimizer steps away from them.
    """
    from scipy.optimize import least_squares
    from scipy.special import stdtrit

    scale = np.array([u.scale for u in unknowns])
    lower = np.array([u.lower for u in unknowns]) / scale
    upper = np.array([u.upper for u in unknowns]) / scale
    inside = 1e-6 * (1.0 + np.abs(lower))  # least_squares needs a start strictly inside the bounds
    start = np.minimum(
        np.maximum(np.array([u.initial for u in unknowns]) / scale, lower + inside),
        np.where(np.isfinite(upper), upper * (1.0 - 1e-6), np.inf),
    )
    evaluations = 0

    def stacked(theta: np.ndarray, weights: np.ndarray) -> np.ndarray:
        nonlocal evaluations
        evaluations += 1
        parts = [np.asarray(r, dtype=float) / w for r, w in zip(channels(theta * scale), weights)]
        flat = np.concatenate(parts)
        return np.where(np.isfinite(flat), flat, 1e3)

    # first pass: channels in comparable units, each scaled by its residual at the start
    first_weights = np.array([_start_scale(np.asarray(r, dtype=float)) for r in channels(start * scale)])
    first = least_squares(
        stacked,
        start,
        bounds=(lower, upper),
        args=(first_weights,),
        x_scale=1.0,
        diff_step=1e-7,
        method="trf",
    )
    residuals = [np.asarray(r, dtype=float) for r in channels(first.x * scale)]
    noise = np.array([_noise_level(r) for r in residuals])
    second = least_squares(
        stacked,
        first.x,
        bounds=(lower, upper),
        args=(noise,),
        loss="soft_l1",
        f_scale=3.0,
        diff_step=1e-7,
        method="trf",
    )
    weighted = second.fun
    count, unknown_count = weighted.shape[0], len(unknowns)
    dof = max(count - unknown_count, 1)
    # each parameter judged on its own: one at its bound is held there, and the interval of
    # the others comes from the Jacobian of the free ones (a bound no longer blanks them all)
    free = np.flatnonzero(second.active_mask == 0)
    jacobian = second.jac[:, free]
    singular = np.linalg.svd(jacobian, compute_uv=False) if free.size else np.zeros(0)
    rank_deficient = bool(free.size and (singular.size < free.size or singular[-1] <= singular[0] * 1e-10))
    variance = float(weighted @ weighted) / dof
    covariance = np.full((unknown_count, unknown_count), np.nan)
    if free.size and not rank_deficient:
        covariance[np.ix_(free, free)] = variance * np.linalg.inv(jacobian.T @ jacobian)
    # Student's t quantile: scipy.stats.t.ppf(0.975, dof) is this function (its _ppf) times a
    # unit scale plus a zero location, the same bits (tests/test_identify.py), without
    # importing scipy.stats (a third of a second a process)
    quantile = float(stdtrit(dof, 0.975))
    estimates = {}
    for index, unknown in enumerate(unknowns):
        value = float(second.x[index] * scale[index])
        if second.active_mask[index] != 0:  # at its bound: written as the bound, not 3.4e-13 of it
            value = float(unknown.lower if second.active_mask[index] < 0 else unknown.upper)
        error = (
            float(math.sqrt(covariance[index, index]) * scale[index])
            if math.isfinite(covariance[index, index])
            else math.nan
        )
        at_bound = bool(second.active_mask[index] != 0)
        # the linearised interval, clipped to the bounds the parameter cannot leave
        low, high = (
            (max(value - quantile * error, unknown.lower), min(value + quantile * error, unknown.upper))
            if not at_bound
            else (math.nan, math.nan)
        )
        estimates[unknown.name] = Estimate(
            unknown.name, unknown.unit, value, error, low, high, at_bound, unknown.initial
        )
    return LeastSquaresResult(
        estimates,
        bool(second.success),
        str(second.message),
        evaluations,
        {name: float(level) for name, level in zip(channel_names, noise)},
        count,
        rank_deficient,
    )


def _start_scale(residuals: np.ndarray) -> float:
    finite = residuals[np.isfinite(residuals)]
    rms = float(np.sqrt(np.mean(finite**2))) if finite.size else 0.0
    return rms if rms > 0.0 else 1.0


def _noise_level(residuals: np.ndarray) -> float:
    """``1.4826 * MAD``: the standard deviation of Gaussian noise, robust to outliers."""
    finite = residuals[np.isfinite(residuals)]
    if finite.size == 0:
        return 1.0
    level = 1.4826 * float(np.median(np.abs(finite - np.median(finite))))
    # exact data (a model fitted to its own output) have no scatter; keep the weights finite
    return level if level > 0.0 else _start_scale(finite) * 1e-6 or 1e-300


# ---- accuracy --------------------------------------------------------------------------------


@dataclass(frozen=True)
class BranchAccuracy:
    """Displacement error on one branch, as % of the maximum stroke."""

    points: int
    max_abs_percent: float
    mean_abs_percent: float
    rms_percent: float

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Accuracy:
    """The seed's accuracy of a model against data [seed 8.1.1, 10.1].

    ``max_stroke`` [m] is the largest contraction in the data (the measured stroke);
    ``threshold`` [%] and ``criterion`` (``"max"`` for quasi-static, ``"mean"`` for dynamic)
    say what the seed reached; ``within_seed_accuracy`` is the verdict on all points.
    """

    kind: str
    max_stroke: float
    pressurizing: BranchAccuracy
    depressurizing: BranchAccuracy
    overall: BranchAccuracy
    threshold: float
    criterion: str

    @property
    def within_seed_accuracy(self) -> bool:
        value = self.overall.max_abs_percent if self.criterion == "max" else self.overall.mean_abs_percent
        return bool(value <= self.threshold)

    def to_dict(self) -> dict:
        return {
            "kind": self.kind,
            "max_stroke_m": self.max_stroke,
            "threshold_percent": self.threshold,
            "criterion": self.criterion,
            "rule": f"{self.criterion} |error| <= {self.threshold:g}% of max stroke",
            "within_seed_accuracy": self.within_seed_accuracy,
            "pressurizing": self.pressurizing.to_dict(),
            "depressurizing": self.depressurizing.to_dict(),
            "overall": self.overall.to_dict(),
        }

    def summary(self) -> str:
        verdict = "within" if self.within_seed_accuracy else "OUTSIDE"

        def branch_max(branch: BranchAccuracy) -> str:  # an empty branch has no error, not nan
            return f"{branch.max_abs_percent:.2f}" if branch.points else "no data"

        return (
            f"{self.kind} error, % of max stroke {self.max_stroke * 1e3:.3f} mm (the largest measured "
            f"contraction): max {self.overall.max_abs_percent:.2f}, mean {self.overall.mean_abs_percent:.2f} "
            f"(pressurizing max {branch_max(self.pressurizing)}, depressurizing max "
            f"{branch_max(self.depressurizing)}); {verdict} the seed's {self.criterion} "
            f"{self.threshold:g}%"
        )


def _branch(errors: np.ndarray, stroke: float) -> BranchAccuracy:
    if errors.size == 0:
        return BranchAccuracy(0, math.nan, math.nan, math.nan)
    percent = np.abs(errors) / stroke * 100.0
    percent = np.where(np.isfinite(percent), percent, np.inf)  # no model answer counts as unbounded error
    return BranchAccuracy(
        int(errors.size), float(percent.max()), float(percent.mean()), float(math.sqrt(np.mean(percent**2)))
    )


def displacement_accuracy(
    model: np.ndarray, measured: np.ndarray, pressurizing: np.ndarray, kind: str
) -> Accuracy:
    """Error of ``model`` against ``measured`` contraction [m] as % of the largest measured one.

    ``pressurizing`` (bool per point) splits the branches; ``kind`` is ``"quasi-static"``
    (seed criterion: max error <= 5%) or ``"dynamic"`` (mean error <= 10%).
    """
    stroke = float(np.max(np.abs(measured)))
    if stroke <= 0.0:
        raise FitError("the data never contract: the maximum stroke, the scale of every error, is zero")
    errors = np.asarray(model, dtype=float) - np.asarray(measured, dtype=float)
    pressurizing = np.asarray(pressurizing, dtype=bool)
    threshold, criterion = (
        (QUASI_STATIC_THRESHOLD, "max") if kind == "quasi-static" else (DYNAMIC_THRESHOLD, "mean")
    )
    return Accuracy(
        kind,
        stroke,
        _branch(errors[pressurizing], stroke),
        _branch(errors[~pressurizing], stroke),
        _branch(errors, stroke),
        threshold,
        criterion,
    )


# ---- parameters: where each lives in the vector and in the typed parameters ----------------


@dataclass(frozen=True)
class Slot:
    """A fittable parameter: vector slot, typed location, SI unit, and its key in a preset file."""

    name: str
    section: str  # field of PlantParameters ("tube", "load", ...; "" for dead_volume)
    attribute: str
    unit: str
    table: str  # TOML table and key
    key: str
    file_unit: str  # unit written to TOML when the source had none ("" = plain number)


def _example_unit(example: str) -> str:
    """The unit of a declaration's example (``'"0.2 MPa"'`` -> ``"MPa"``; a plain number -> "")."""
    text = example.split('"')[1] if example.startswith('"') else ""
    return text.split(" ", 1)[1] if " " in text else ""


def _fittable_slots() -> dict[str, Slot]:
    """Every number of a preset a fit can estimate, by its one name: its TOML key (unique
    across the tables), with its place, SI unit and file unit, from the declarations."""
    from famsim.fields import field_paths

    slots = {}
    for name, (path, entry) in field_paths(PlantParameters).items():
        declaration = entry.declaration
        if entry.annotation is not float or not declaration.in_toml:
            continue
        table = declaration.table or (name.split(".")[0] if "." in name else "")
        section, attribute = (path[0], path[1]) if len(path) == 2 else ("", path[0])
        slots[entry.key] = Slot(
            entry.key,
            section,
            attribute,
            declaration.unit or "",
            table,
            entry.key,
            _example_unit(declaration.example),
        )
    return slots


SLOTS: dict[str, Slot] = _fittable_slots()
"""Every parameter a fit can estimate, by its TOML key (``c1``, ``damping``, ``max_area``,
``braid_angle``, ...): the one name a preset file, ``famsim show``, a sweep
(``plant.TABLE.KEY``) and a fit's JSON all use."""

FIT_ALIASES: dict[str, str] = {
    "k": "stiffness",
    "c": "damping",
    "mu_k": "coefficient",
    "psi": "flow_gain",
    "k_av": "max_area",
    "theta0": "braid_angle",
    "mullins_r": "r",
    "mullins_m": "m",
    "mullins_beta": "beta",
}
"""Older names of fit parameters, still accepted by ``--parameters`` (``k_av`` was the area
per volt; its one name is now the area at full command, ``max_area``)."""


def fit_name(name: str) -> str:
    """The one name of a fit parameter given by its name or an older alias."""
    return FIT_ALIASES.get(name, name)


def with_values(plant: PlantParameters, values: dict[str, float]) -> PlantParameters:
    """A copy of ``plant`` with the named parameters (SI) replaced."""
    changes: dict[str, object] = {}
    for name, value in values.items():
        if name in ("braid_angle", "relaxed_length"):  # b and n follow at fixed D0 (and L0 or angle)
            g = plant.geometry
            changes["geometry"] = BraidGeometry.from_angle(
                values.get("relaxed_length", g.relaxed_length),
                g.relaxed_diameter,
                values.get("braid_angle", g.relaxed_braid_angle),
            )
            continue
        slot = SLOTS[name]
        if slot.section == "":
            changes[slot.attribute] = value
            continue
        section = changes.get(slot.section, getattr(plant, slot.section))
        changes[slot.section] = dataclasses.replace(section, **{slot.attribute: value})
    return dataclasses.replace(plant, **changes)


def current_value(plant: PlantParameters, name: str) -> float:
    slot = SLOTS[name]
    return float(getattr(plant if slot.section == "" else getattr(plant, slot.section), slot.attribute))


def _channels_vector(plant: PlantParameters, names: Sequence[str]) -> Callable[[np.ndarray], PlantParameters]:
    """``values -> plant`` with the named parameters set (SI, in the order of ``names``)."""

    def vector(values: np.ndarray) -> PlantParameters:
        return with_values(plant, {name: float(value) for name, value in zip(names, values)})

    return vector


# ---- quasi-static fit ------------------------------------------------------------------------


@dataclass(frozen=True)
class FitResult:
    """A fit: the fitted plant, the estimates, and the model's accuracy on the fitting data."""

    kind: str
    plant: PlantParameters
    least_squares: LeastSquaresResult
    accuracy: Accuracy
    sources: tuple[str, ...]
    extra: dict = field(default_factory=dict)

    @property
    def estimates(self) -> dict[str, Estimate]:
        return self.least_squares.estimates

    def to_dict(self) -> dict:
        ls = self.least_squares
        return {
            "fit": self.kind,
            "data": list(self.sources),
            "preset": self.plant.name,
            "success": ls.success,
            "message": ls.message,
            "points": ls.points,
            "model_evaluations": ls.evaluations,
            "rank_deficient": ls.rank_deficient,
            "noise": ls.noise,
            "estimates": {name: e.to_dict() for name, e in ls.estimates.items()},
            "accuracy": self.accuracy.to_dict(),
            **self.extra,
        }


MULLINS_NAMES = ("r", "m", "beta")


def quasi_static_unknowns(
    plant: PlantParameters, stiffness: str, mullins: bool, tests: Sequence[QuasiStaticData]
) -> list[Unknown]:
    """What a quasi-static fit estimates, its starting values (the preset's) and bounds."""
    if stiffness == "linear":
        if mullins:
            raise FitError(
                "the Mullins effect softens a Mooney-Rivlin tube; fit it with --stiffness mooney-rivlin"
            )
        start = plant.tube.stiffness or _linear_stiffness_guess(plant, tests)
        return [Unknown("stiffness", "N/m", start, 0.0, np.inf, start)]
    if plant.tube.model == StiffnessModel.LINEAR or plant.tube.wall_thickness <= 0.0:
        raise FitError(
            f"preset {plant.name} has a linear tube; a Mooney-Rivlin fit needs the tube's "
            f'`tube.wall_thickness`: start from a preset with tube.model = "mooney-rivlin", '
            f"or fit --stiffness linear"
        )
    c1, c2, c3 = plant.tube.c1, plant.tube.c2, plant.tube.c3
    rubber = max(c1 + c2, 1e4)
    unknowns = [
        Unknown("c1", "Pa", c1 if c1 > 0 else 0.5 * rubber, 0.0, np.inf, rubber),
        Unknown("c2", "Pa", c2 if c2 > 0 else 0.1 * rubber, 0.0, np.inf, rubber),
        Unknown("c3", "", c3 if c3 > 0 else 1.0, 0.0, np.inf, max(c3, 1.0)),
    ]
    if mullins:
        mu = plant.mullins
        unknowns += [
            Unknown("r", "", mu.r if mu.enabled else 2.0, 1.0 + 1e-6, 1e3, 1.0),
            Unknown("m", "Pa", mu.m if mu.enabled else 0.05 * rubber, 1.0, np.inf, 0.05 * rubber),
            Unknown("beta", "", mu.beta if mu.enabled and mu.beta > 0 else 0.1, 0.0, 10.0, 0.1),
        ]
    return unknowns


def _linear_stiffness_guess(plant: PlantParameters, tests: Sequence[QuasiStaticData]) -> float:
    """``k`` [N/m] that balances the Gaylord force at the most contracted point: a start of
    the right size for the optimizer's scaling."""
    from famsim.geometry import gaylord_area

    g = plant.geometry
    contraction = np.concatenate([t.contraction for t in tests])
    pressure = np.concatenate([t.pressure for t in tests])
    index = int(np.argmax(contraction))
    if contraction[index] <= 0.0:
        raise FitError("the data never contract; a stiffness cannot be fitted to them")
    force = pressure[index] * gaylord_area(g.relaxed_length - contraction[index], g.braid_length, g.turns)
    return max(float(force / contraction[index]), 1.0)


RELOAD_TOLERANCE = 1e-3
"""[-] of the relaxed length: how far below the largest contraction so far a row must lie to
count as unloaded or reloaded (below it, measurement noise on a monotone loading)."""


def reloaded_rows(tests: Sequence[QuasiStaticData], prior_contraction: float = 0.0) -> int:
    """How many rows of ``tests`` (in their order, one history) lie below the largest
    contraction [m] reached before them (``prior_contraction`` before the first), by more
    than :data:`RELOAD_TOLERANCE` of the stroke seen: the rows on which the Ogden-Roxburgh
    softening acts. With none, the Mullins constants cannot change the fit (the tube is only
    ever loaded to a new maximum, where the softening factor is one)."""
    largest = max(float(prior_contraction), 0.0)
    stroke = max(
        largest, max((float(np.max(t.contraction)) for t in tests if t.contraction.size), default=0.0)
    )
    margin = RELOAD_TOLERANCE * stroke
    count = 0
    for test in tests:
        for value in test.contraction:
            if value < largest - margin:
                count += 1
            largest = max(largest, float(value))
    return count


def fit_quasi_static(
    plant: PlantParameters,
    tests: Sequence[QuasiStaticData],
    stiffness: str = "mooney-rivlin",
    mullins: bool = False,
) -> FitResult:
    """Estimate the tube constants from quasi-static tests (module docstring).

    Parameters
    ----------
    plant : the starting parameters (the preset's geometry, fluid, friction and load)
    tests : quasi-static tests, in the order they were run (one Mullins history)
    stiffness : ``"mooney-rivlin"`` (fits C1 [Pa], C2 [Pa], C3 [-]) or ``"linear"`` (k [N/m])
    mullins : also fit Ogden-Roxburgh r [-], m [Pa], beta [-]; the prior maximum contraction
        before the first test is the preset's ``mullins.prior_contraction`` (0: a virgin tube)

    Returns
    -------
    FitResult whose ``plant`` has the fitted constants; with ``mullins``, its
    ``prior_contraction`` is the largest contraction in the tests (the tube is now
    preconditioned to it).
    """
    if not tests:
        raise FitError("no quasi-static data to fit")
    if stiffness not in ("mooney-rivlin", "linear"):
        raise FitError(f"stiffness {stiffness!r} is not 'mooney-rivlin' or 'linear'")
    start = plant
    if stiffness == "linear" and plant.tube.model != StiffnessModel.LINEAR:
        start = plant.replace(
            tube=dataclasses.replace(plant.tube, model=StiffnessModel.LINEAR),
            mullins=dataclasses.replace(plant.mullins, r=0.0),
        )
    if mullins and not reloaded_rows(tests, plant.mullins.prior_contraction):
        raise FitError(
            "--mullins: the data carries no loading history to inform the Mullins softening (no row "
            "returns below the largest contraction reached before it, so r, m and beta change nothing the "
            "data shows); give a test that unloads or reloads below its maximum, or fit without --mullins"
        )
    if stiffness == "mooney-rivlin" and not mullins and plant.mullins.enabled:
        mullins = True  # a preset with Mullins softening is fitted with it
    unknowns = quasi_static_unknowns(start, stiffness, mullins, tests)
    names = [u.name for u in unknowns]
    vector = _channels_vector(start, names)
    measured = np.concatenate([t.contraction for t in tests])

    def channels(values: np.ndarray) -> list[np.ndarray]:
        return [quasi_static_contractions(vector(values), tests) - measured]

    result = robust_least_squares(channels, unknowns, ["contraction"])
    fitted = with_values(start, result.values())
    model = quasi_static_contractions(fitted, tests)
    if mullins:  # after these tests the tube has been loaded to their largest contraction
        largest = max(float(np.nanmax(model)), start.mullins.prior_contraction)
        fitted = fitted.replace(mullins=dataclasses.replace(fitted.mullins, prior_contraction=largest))
    pressurizing = np.concatenate([t.pressurizing for t in tests])
    accuracy = displacement_accuracy(model, measured, pressurizing, "quasi-static")
    return FitResult(
        "quasi-static",
        fitted,
        result,
        accuracy,
        tuple(t.source for t in tests),
        {"stiffness": stiffness, "mullins": mullins},
    )


# ---- dynamic fit -----------------------------------------------------------------------------

MAX_INTEGRATOR_STEP = 1e-4
"""[s] the integrator step for simulating a recorded run is the sample period divided into
whole steps of at most this (RK4 at 10 kHz is stable for every preset)."""


def simulate_recorded(plant_vector: PlantParameters, run: DynamicData, initial_pressure: float | None = None):
    """The model's response to a recorded command, from rest.

    The command of each sample is held until the next (zero-order hold). The run is taken
    to start at rest: at ``initial_pressure`` [Pa] (default: the first recorded pressure)
    and the model's own rest contraction there, under the plant's static load. Returns the
    :class:`famsim.simulate.SimulationResult` on the data's time grid (its last sample is one
    period after the data's last).
    """
    from famsim.quasistatic import equilibrium_contraction
    from famsim.simulate import simulate_open_loop

    period = run.sample_period
    steps = max(1, math.ceil(period / MAX_INTEGRATOR_STEP - 1e-9))
    pressure = float(run.pressure[0]) if initial_pressure is None else float(initial_pressure)
    z0 = np.array([equilibrium_contraction(plant_vector, pressure), 0.0, pressure, 0.0])
    return simulate_open_loop(plant_vector, z0, run.command, period, period / steps, record_period=period)


def _dynamic_response(
    vector: np.ndarray, run: DynamicData, initial_pressure: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Simulated (contraction, pressure) at the data's samples; NaN after a failed run."""
    try:
        result = simulate_recorded(vector, run, initial_pressure)
    except EquilibriumError:
        return np.full(run.time.shape[0], np.nan), np.full(run.time.shape[0], np.nan)
    count = run.time.shape[0]
    contraction = np.full(count, np.nan)
    pressure = np.full(count, np.nan)
    available = min(count, result.time.shape[0])
    contraction[:available] = result.contraction[:available]
    pressure[:available] = result.pressure[:available]
    return contraction, pressure


DYNAMIC_NAMES = ("damping", "coefficient", "valve", "dead_volume")


def dynamic_unknowns(plant: PlantParameters, which: Sequence[str] = DYNAMIC_NAMES) -> list[Unknown]:
    """Damping, friction (when the preset has friction), valve gain and dead volume."""
    unknowns: list[Unknown] = []
    for name in (fit_name(item) for item in which):
        if name == "damping":
            start = plant.load.damping or 10.0
            unknowns.append(Unknown("damping", "N*s/m", start, 0.0, np.inf, max(start, 1.0)))
        elif name == "coefficient":
            if plant.friction.model == FrictionModel.NONE:
                continue
            if plant.friction.model != FrictionModel.SEED:
                raise FitError(
                    "fitting the friction coefficient is implemented for the seed's friction form "
                    '(friction.model = "seed"); fit the others with --parameters damping,valve,dead_volume'
                )
            start = plant.friction.coefficient or 0.1
            unknowns.append(Unknown("coefficient", "s/m", start, 0.0, np.inf, max(start, 1e-3)))
        elif name == "valve":
            if plant.valve.model == ValveModel.LINEAR:
                unknowns.append(
                    Unknown(
                        "flow_gain", "kg/(s*V)", plant.valve.flow_gain, 0.0, np.inf, plant.valve.flow_gain
                    )
                )
            else:
                unknowns.append(
                    Unknown("max_area", "m^2", plant.valve.max_area, 0.0, np.inf, plant.valve.max_area)
                )
        elif name == "dead_volume":
            start = plant.dead_volume or 1e-6
            unknowns.append(Unknown("dead_volume", "m^3", start, 0.0, np.inf, max(start, 1e-7)))
        else:
            raise FitError(f"{name!r} is not a dynamic parameter; choose from {', '.join(DYNAMIC_NAMES)}")
    if not unknowns:
        raise FitError("nothing to fit: choose at least one of " + ", ".join(DYNAMIC_NAMES))
    return unknowns


def fit_dynamic(
    plant: PlantParameters, runs: Sequence[DynamicData], which: Sequence[str] = DYNAMIC_NAMES
) -> FitResult:
    """Estimate the load's ``damping`` [N s/m], the friction ``coefficient`` [s/m], the
    valve's gain (``flow_gain`` [kg/(s V)] or its effective area ``max_area`` [m^2]) and the
    ``dead_volume`` [m^3] from dynamic runs.

    Each run is simulated under its recorded command (:func:`simulate_recorded`); the
    residuals are the contraction [m] and pressure [Pa] errors at every sample, two
    channels weighted by their own noise (module docstring). ``which`` picks a subset of
    ``("damping", "coefficient", "valve", "dead_volume")`` (older names ``c``, ``mu_k``
    accepted); the coefficient is skipped for a preset without friction.
    """
    if not runs:
        raise FitError("no dynamic data to fit")
    unknowns = dynamic_unknowns(plant, which)
    names = [u.name for u in unknowns]
    vector = _channels_vector(plant, names)
    # each run's initial pressure is a nuisance parameter: a noisy first sample would
    # otherwise offset the whole simulated run and bias the valve gain and dead volume
    band = 0.01 * plant.fluid.supply_pressure
    for index, run in enumerate(runs):
        first = float(run.pressure[0])
        unknowns.append(
            Unknown(
                f"initial_pressure_{index}",
                "Pa",
                first,
                -plant.fluid.atmospheric_pressure,
                plant.fluid.supply_pressure + band,
                band,
            )
        )
    measured_x = np.concatenate([r.contraction for r in runs])
    measured_p = np.concatenate([r.pressure for r in runs])

    def channels(values: np.ndarray) -> list[np.ndarray]:
        p = vector(values[: len(names)])
        responses = [_dynamic_response(p, r, P0) for r, P0 in zip(runs, values[len(names) :])]
        return [
            np.concatenate([x for x, _ in responses]) - measured_x,
            np.concatenate([P for _, P in responses]) - measured_p,
        ]

    result = robust_least_squares(channels, unknowns, ["contraction", "pressure"])
    fitted = with_values(plant, {name: result.estimates[name].value for name in names})
    accuracy = dynamic_accuracy(fitted, runs)
    return FitResult(
        "dynamic", fitted, result, accuracy, tuple(r.source for r in runs), {"parameters": names}
    )


def dynamic_accuracy(plant: PlantParameters, runs: Sequence[DynamicData]) -> Accuracy:
    """The seed's dynamic accuracy of ``plant`` on recorded runs; the branches are the
    samples with a filling command (``u > 0``) and the rest (venting or closed). Each run
    starts at rest at its first recorded pressure (:func:`simulate_recorded`)."""
    vector = plant
    model = np.concatenate([_dynamic_response(vector, r)[0] for r in runs])
    measured = np.concatenate([r.contraction for r in runs])
    filling = np.concatenate([r.command > 0.0 for r in runs])
    return displacement_accuracy(model, measured, filling, "dynamic")


def check_rest_states(plant: PlantParameters, tests: Sequence[QuasiStaticData]) -> np.ndarray:
    """Model contractions for ``tests``; an EquilibriumError when some point has none."""
    model = quasi_static_contractions(plant, tests)
    missing = np.flatnonzero(~np.isfinite(model))
    if missing.size:
        raise EquilibriumError(
            f"{plant.name} has no rest state below the braid limit at "
            f"{np.concatenate([t.pressure for t in tests])[missing[0]]:g} Pa "
            f"(point {missing[0] + 1}); check the tube constants"
        )
    return model


# ---- the fitted preset file ------------------------------------------------------------------


def _in_unit_of(value: float, si_unit: str, original: object, fallback_unit: str) -> object:
    """``value`` [SI] written in the unit of the file's ``original`` entry (or ``fallback_unit``)."""
    from famsim.config import _units

    unit = fallback_unit
    if isinstance(original, str):
        try:
            unit = str(_units().Quantity(original.strip()).units)
        except Exception:  # an entry that does not parse keeps the default unit
            unit = fallback_unit
    if not unit or si_unit == "":
        return float(f"{value:.7g}")
    converted = _units().Quantity(value, si_unit).to(unit).magnitude
    return f"{converted:.7g} {_units().Unit(unit):~C}".replace("**", "^")


def fitted_document(document: dict, fit: FitResult, name: str) -> dict:
    """The preset ``document`` (as read from its TOML) with the fit's values written in,
    each in the unit the file had for it; a linear fit rewrites [tube], a Mullins fit
    writes [mullins]."""
    out = {table: dict(content) for table, content in document.items()}
    out.setdefault("preset", {})
    out["preset"]["name"] = name
    sources = ", ".join(fit.sources)
    base = out["preset"].get("description", "")
    out["preset"]["description"] = f"{base} Fitted by famsim fit {fit.kind} to {sources}.".strip()
    plant = fit.plant
    if fit.kind == "quasi-static" and fit.extra.get("stiffness") == "linear":
        out["tube"] = {"model": "linear", "stiffness": document.get("tube", {}).get("stiffness", "")}
        out.pop("mullins", None)
    for estimate in fit.estimates.values():
        slot = SLOTS.get(estimate.name)
        if slot is None or slot.table == "mullins":  # nuisance parameters and [mullins] (below)
            continue
        table = out.setdefault(slot.table, {})
        if estimate.name in ("braid_angle", "relaxed_length"):  # the angle replaces a given braid length
            table.pop("braid_length", None)
            angle = plant.geometry.relaxed_braid_angle
            table["braid_angle"] = _in_unit_of(angle, "rad", table.get("braid_angle"), "deg")
            if estimate.name == "braid_angle":
                continue
        table[slot.key] = _in_unit_of(estimate.value, slot.unit, table.get(slot.key), slot.file_unit)
    if plant.mullins.enabled:
        original = document.get("mullins", {})
        out["mullins"] = {
            "r": float(f"{plant.mullins.r:.7g}"),
            "m": _in_unit_of(plant.mullins.m, "Pa", original.get("m"), "kPa"),
            "beta": float(f"{plant.mullins.beta:.7g}"),
            "prior_contraction": _in_unit_of(
                plant.mullins.prior_contraction, "m", original.get("prior_contraction"), "mm"
            ),
        }
    return out


def fit_report_lines(fit: FitResult) -> list[str]:
    """What a person reads about a fit: values, 95% intervals, accuracy (SI units)."""
    lines = [
        f"famsim fit {fit.kind}: {fit.least_squares.points} residuals from {', '.join(fit.sources)}; "
        f"{fit.least_squares.message}"
    ]
    for estimate in fit.estimates.values():
        unit = f" {estimate.unit}" if estimate.unit else ""
        if estimate.at_bound:
            interval = "at its bound (no interval)"
        elif not math.isfinite(estimate.standard_error):
            interval = "not identifiable from these data (no interval)"
        else:
            interval = f"95% interval [{estimate.low:.6g}, {estimate.high:.6g}]{unit}"
        lines.append(f"  {estimate.name} = {estimate.value:.6g}{unit}, {interval}")
    lines.append(f"  {fit.accuracy.summary()}")
    for note in (fit.extra or {}).get("reading", ()):
        lines.append(f"  reading {note}")
    return lines


# ---- famsim compare --------------------------------------------------------------------------


def read_measurements(paths: Sequence[str]) -> tuple[list[QuasiStaticData], list[DynamicData], list]:
    """``(tests, runs, maps)``: the load-at-equilibrium tests, the dynamic runs and the force
    maps (:class:`famsim.data.ForceMapData`, quasi-static files with a force column) among
    ``paths``, every file read and checked before any work (a bad one stops all, nothing
    written)."""
    from famsim.data import (
        DataKind,
        detect_kind,
        is_force_map,
        read_dynamic,
        read_quasi_static,
    )
    from famsim.forcemap import read_force_map  # a test machine's record read as its mid-line

    tests: list[QuasiStaticData] = []
    runs: list[DynamicData] = []
    maps: list = []
    for path in paths:
        if is_force_map(path):
            maps.append(read_force_map(path))
        elif detect_kind(path) == DataKind.DYNAMIC:
            runs.append(read_dynamic(path))
        else:
            tests.append(read_quasi_static(path))
    return tests, runs, maps


def compare(
    plant: PlantParameters,
    tests: Sequence[QuasiStaticData],
    runs: Sequence[DynamicData],
    out,  # noqa: ANN001
    figures: bool = True,
    maps: Sequence = (),
) -> dict:
    """Model against measurements (:func:`read_measurements`): per file a CSV of data and
    model, the model-vs-data and error figures (seed figures A.1-A.4, A.11-A.14 for
    quasi-static files; A.5-A.10, A.15-A.20 style for dynamic ones; force against length,
    one curve per pressure, for force maps, :func:`famsim.forcemap.compare_force_maps`), and
    ``metrics.json`` with the seed's accuracy per file and per kind (force maps: % of stroke
    and % of maximum force), all under the folder ``out``. Quasi-static files are one
    loading history, in the order given. Returns the metrics."""
    from pathlib import Path

    from famsim.files import column_name, write_csv, write_json

    out = Path(out)
    metrics: dict = {"preset": plant.name, "files": {}, "written": []}
    written: list[Path] = []
    if tests:
        model = quasi_static_contractions(plant, tests)
        start = 0
        for test in tests:
            piece = model[start : start + test.pressure.shape[0]]
            start += test.pressure.shape[0]
            accuracy = displacement_accuracy(piece, test.contraction, test.pressurizing, "quasi-static")
            metrics["files"][test.source] = accuracy.to_dict()
            stem = Path(test.source).stem
            error = (piece - test.contraction) / accuracy.max_stroke * 100.0
            written.append(out / f"{stem}_comparison.csv")
            write_csv(
                written[-1],
                {
                    column_name("pressure", "Pa"): test.pressure,
                    column_name("contraction", "m"): test.contraction,
                    column_name("model contraction", "m"): piece,
                    column_name("error", "% of max stroke"): error,
                    "branch": ["pressurizing" if f else "depressurizing" for f in test.pressurizing],
                },
            )
            if figures:
                from famsim import plot

                written.append(
                    plot.quasi_static_comparison_figure(
                        test.pressure,
                        test.contraction,
                        piece,
                        test.pressurizing,
                        f"{plant.name} against {stem}",
                        out / f"{stem}_model.png",
                        load=test.load,
                    )
                )
                written.append(
                    plot.quasi_static_error_figure(
                        test.pressure,
                        error,
                        test.pressurizing,
                        QUASI_STATIC_THRESHOLD,
                        f"{plant.name} against {stem}: displacement error",
                        out / f"{stem}_error.png",
                    )
                )
        pressurizing = np.concatenate([t.pressurizing for t in tests])
        measured = np.concatenate([t.contraction for t in tests])
        metrics["quasi_static"] = displacement_accuracy(
            model, measured, pressurizing, "quasi-static"
        ).to_dict()
    if runs:
        vector = plant
        for run in runs:
            contraction, pressure = _dynamic_response(vector, run)
            accuracy = displacement_accuracy(contraction, run.contraction, run.command > 0.0, "dynamic")
            metrics["files"][run.source] = accuracy.to_dict()
            stem = Path(run.source).stem
            error = (contraction - run.contraction) / accuracy.max_stroke * 100.0
            written.append(out / f"{stem}_comparison.csv")
            write_csv(
                written[-1],
                {
                    column_name("time", "s"): run.time,
                    column_name("command", "V"): run.command,
                    column_name("pressure", "Pa"): run.pressure,
                    column_name("model pressure", "Pa"): pressure,
                    column_name("contraction", "m"): run.contraction,
                    column_name("model contraction", "m"): contraction,
                    column_name("error", "% of max stroke"): error,
                },
            )
            if figures:
                from famsim import plot

                written.append(
                    plot.dynamic_comparison_figure(
                        run.time,
                        run.command,
                        run.pressure,
                        pressure,
                        run.contraction,
                        contraction,
                        f"{plant.name} against {stem}",
                        out / f"{stem}_model.png",
                    )
                )
                written.append(
                    plot.dynamic_error_figure(
                        run.time,
                        error,
                        DYNAMIC_THRESHOLD,
                        f"{plant.name} against {stem}: displacement error",
                        out / f"{stem}_error.png",
                    )
                )
        metrics["dynamic"] = dynamic_accuracy(plant, runs).to_dict()
    if maps:
        from famsim.forcemap import compare_force_maps

        files, overall, paths = compare_force_maps(plant, maps, out, figures=figures)
        metrics["files"].update(files)
        metrics["force_map"] = overall
        written.extend(paths)
    written.append(out / "metrics.json")
    metrics["written"] = [str(p) for p in written]
    write_json(written[-1], metrics)
    return metrics
