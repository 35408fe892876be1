"""Force maps: a muscle's force at held lengths, as a datasheet gives it, and fitting to them.

A force map is a set of points ``(P, x, F)``: at gauge pressure ``P`` [Pa], held at
contraction ``x`` [m], the muscle pulls with ``F`` [N] (:class:`famsim.data.ForceMapData`).
The model's force there is the static force of :func:`famsim.quasistatic.static_residual`
with no external load: ``F_G - F_s`` (minus the holding friction on the pressurizing
branch, zero for the catalog presets). The length is imposed, so there is no hard stop:
contractions below zero (a stretched muscle) use the tube model as it is.

Two accuracies, both per series (one series per pressure) and over all points:

- **% of maximum force** (the literature's, e.g. Martens & Boblan on the DMSP-20): the force
  error at each point over the largest ``|F|`` in the data;
- **% of stroke** (the seed's): the displacement error. At each point the model's length
  that holds the measured force at that pressure (the root of ``F_model(P, x) = F`` on the
  muscle's valid range nearest the measured ``x``) minus the measured length, over the
  stroke, the largest contraction in the data. Where a curve is flat (the unpressurised
  tube at large contraction) a small force error is a large displacement error: the
  pressurised series are reported apart from the ``P = 0`` one for that reason.

The fit (:func:`fit_force_map`) minimises, by default, both errors (the holding-length
errors on the ``P > 0`` curves and the force errors on all) as two channels of the estimator
of :func:`famsim.identify.robust_least_squares`; a fit of the force alone leaves large
length errors where the curves are flat (low pressure), a fit of the length alone large
force errors where they are steep. The ``P = 0`` curve is left out of the % of stroke: it is
the unpressurised tube pushed together, whose force is nearly flat beyond a few % of
contraction (the DMSP-20's -270 N at 12.5% and -287 N at 25%), so the holding length of a
force there is undetermined (a 1% force error moves it by a third of the stroke), and a
compressed bladder buckles, which no model here describes. It stays in the force metric,
where it measures the tube's stiffness. The fit runs over the tube constants and, on request, the
geometry a user cannot measure: the braid angle ``theta0`` (``b`` and ``n`` follow at fixed
``L0`` and ``D0``), the wall thickness (Chou & Hannaford's end model), Tondu & Lopez's
factor ``k`` and the end region's deficit and decay (:mod:`famsim.muscle.end_effects`);
the tube's second-order term ``c20`` (:mod:`famsim.muscle.stiffness`) is fitted when named.

**Measured records** (a test machine's file: the length cycled in and out at each held
pressure, several cycles, :func:`read_force_map`) are fitted on their **mid-line**
(:func:`mid_line`): the model here has no hysteresis at a held length (its Coulomb friction
is a holding force of the pressurizing branch), so the curve fitted is the mean of the
shortening and the lengthening branch, and the half-band between them is reported beside
the errors (``hysteresis half-band``), not fitted. The first cycle of each pressure is left
out (Mullins softening: virgin rubber is stiffer on its first stretch) when there are two
or more; a branch never joins across series (each held pressure is reduced alone).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from famsim._jit import njit
from famsim.data import HELD_PRESSURE_TOLERANCE, DataError, ForceMapData
from famsim.data import read_force_map as read_force_map_file
from famsim.fields import PADDED_LENGTH, compile_tree
from famsim.geometry import BraidGeometry
from famsim.identify import (
    SLOTS,
    FitError,
    FitResult,
    LeastSquaresResult,
    Unknown,
    _channels_vector,
    robust_least_squares,
    with_values,
)
from famsim.muscle.end_effects import EndModel
from famsim.params import PlantParameters, StiffnessModel, compiled
from famsim.quasistatic import compiled_entry, static_residual

FORCE_MAP_THRESHOLD = 3.0
"""[%] the issue's target: max error at most 3% of stroke and 3% of maximum force."""


@njit(inline="never")
def _forces(p: tuple, pressures: np.ndarray, contractions: np.ndarray, signs: np.ndarray) -> np.ndarray:
    out = np.empty(pressures.shape[0])
    for index in range(pressures.shape[0]):
        out[index] = static_residual(contractions[index], pressures[index], signs[index], 0.0, p)
    return out


@njit(inline="never")
def _holding_contraction(
    p: tuple, pressure: float, force: float, measured: float, low: float, high: float, step: float
) -> float:
    """The contraction [m] nearest ``measured`` at which the model holds ``force`` [N] at
    ``pressure`` [Pa]: from ``measured``, steps of ``step`` [m] outwards on both sides
    (within ``[low, high]``) to the first sign change, refined by bisection; the nearer of
    the two roots, a tie to the longer contraction's (the ``+step`` side). NaN when the
    model never holds that force in range.

    The side the residual's sign at ``measured`` points to is searched first (the residual
    falls with the contraction: a positive one has its root at larger contractions), and
    the other side's walk stops once it is farther out than the root found: searching the
    ``+step`` side first, as before, walked a root on the other side's whole range first
    (150 steps on the Festo catalogs). The root chosen is the same either way, to the bit
    (``tests/test_forcemap.py`` compares it with the ``+step``-first search)."""
    start = static_residual(measured, pressure, 1.0, force, p)
    if start == 0.0:
        return measured
    best = math.nan
    first = 1.0 if start > 0.0 else -1.0
    for direction in (first, -first):
        a, fa = measured, start
        while True:
            b = a + direction * step
            if b < low or b > high:
                break
            fb = static_residual(b, pressure, 1.0, force, p)
            if math.isfinite(fb) and math.isfinite(fa) and (fb > 0.0) != (fa > 0.0):
                for _ in range(60):
                    middle = 0.5 * (a + b)
                    fm = static_residual(middle, pressure, 1.0, force, p)
                    ended = middle == a or middle == b
                    if (fm > 0.0) == (fa > 0.0):
                        a, fa = middle, fm
                    else:
                        b = middle
                    if ended:  # the halving is at its end: every further step leaves a and b as they are
                        break
                root = 0.5 * (a + b)
                if math.isnan(best):
                    best = root
                else:  # the second side's root: kept when nearer, or as near on the +step side
                    distance, nearest = abs(root - measured), abs(best - measured)
                    if distance < nearest or (distance == nearest and direction > 0.0):
                        best = root
                break
            a, fa = b, fb
            if not math.isnan(best):  # every root further out on this side is at least this far
                reach, nearest = abs(a - measured), abs(best - measured)
                if reach > nearest or (reach == nearest and direction < 0.0):
                    break  # the other side's root is nearer (or as near, and wins the tie)
    return best


@njit(inline="never")
def _holding_all(
    p: tuple,
    pressures: np.ndarray,
    forces: np.ndarray,
    measured: np.ndarray,
    low: float,
    high: float,
    step: float,
) -> np.ndarray:
    out = np.empty(pressures.shape[0])
    for index in range(pressures.shape[0]):
        out[index] = _holding_contraction(
            p, pressures[index], forces[index], measured[index], low, high, step
        )
    return out


def model_forces(plant: PlantParameters, data: ForceMapData, relaxed_length: float) -> np.ndarray:
    """The model's force [N] at each point of ``data`` (``relaxed_length`` [m] converts a
    relative contraction); ``plant`` or its compiled mirror."""
    x = data.contraction_at(relaxed_length)
    return _forces(compiled(plant), data.pressure, x, np.ones_like(x))


def holding_contractions(
    plant: PlantParameters, data: ForceMapData, step_fraction: float = 2e-3
) -> np.ndarray:
    """The model's contraction [m] holding each measured force at its pressure, the root
    nearest the measured contraction (module docstring); ``step_fraction`` of ``L0`` is
    the search step. NaN on the ``P = 0`` points (not a stroke error: module docstring)."""
    p = plant.compiled()
    length = plant.geometry.relaxed_length
    low = -(plant.geometry.braid_length - length) * (1.0 - 1e-6)  # the straight braid, L = b
    high = plant.geometry.contraction_limit * (1.0 - 1e-6)
    measured = data.contraction_at(length)
    out = _holding_all(
        p,
        data.pressure.astype(float),
        data.force.astype(float),
        measured.astype(float),
        low,
        high,
        step_fraction * length,
    )
    return np.where(pressurised_points(data), out, np.nan)


@dataclass(frozen=True)
class SeriesAccuracy:
    """One series (one pressure): max |error| as % of stroke and % of max force."""

    pressure: float
    points: int
    max_stroke_percent: float
    max_force_percent: float

    def to_dict(self) -> dict:
        def clean(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "pressure_pa": self.pressure,
            "points": self.points,
            "max_abs_percent_of_stroke": clean(self.max_stroke_percent),
            "max_abs_percent_of_max_force": clean(self.max_force_percent),
        }


@dataclass(frozen=True)
class ForceMapAccuracy:
    """A model against a force map: errors per series and over all, in both measures.

    ``stroke`` [m] is the largest contraction in the data, ``max_force`` [N] the largest
    ``|F|``; ``pressurised`` are the series with ``P > 0`` (module docstring)."""

    stroke: float
    max_force: float
    series: tuple[SeriesAccuracy, ...]
    force_errors: np.ndarray  # [N] per point
    displacement_errors: np.ndarray  # [m] per point (NaN at P = 0 and where the model never holds the force)
    pressurised: np.ndarray  # bool per point: P > 0, the points the % of stroke is measured on
    pressures: np.ndarray | None = None  # [Pa] per point (its series' held value), to name the worst one
    relative_contractions: np.ndarray | None = None  # [-] per point, x / L0
    max_half_band: float | None = None  # [N] a measured record's largest hysteresis half-band (mid_line)
    notes: tuple[str, ...] = ()  # what reading did to the files' rows (mid_line)

    def _max(self, values: np.ndarray) -> float:
        values = np.abs(values)
        if values.size == 0:
            return math.nan
        return float(np.max(np.where(np.isfinite(values), values, np.inf)))

    @property
    def max_force_percent(self) -> float:
        return self._max(self.force_errors) / self.max_force * 100.0

    @property
    def rms_force_percent(self) -> float:
        return float(np.sqrt(np.mean(self.force_errors**2))) / self.max_force * 100.0

    @property
    def max_stroke_percent(self) -> float:
        """On the pressurised points (``P > 0``); a point the model never holds counts as unbounded."""
        return self._max(self.displacement_errors[self.pressurised]) / self.stroke * 100.0

    def max_stroke_percent_where(self, keep: np.ndarray) -> float:
        return self._max(self.displacement_errors[np.asarray(keep) & self.pressurised]) / self.stroke * 100.0

    @property
    def within_seed_accuracy(self) -> bool:
        """The seed's 5% of stroke on every pressurised series (what ``famsim fit`` warns on)."""
        return bool(self.max_stroke_percent <= 5.0)

    @property
    def within_target(self) -> bool:
        return bool(
            self.max_force_percent <= FORCE_MAP_THRESHOLD and self.max_stroke_percent <= FORCE_MAP_THRESHOLD
        )

    def to_dict(self) -> dict:
        return {
            "kind": "force-map",
            "stroke_m": self.stroke,
            "max_force_n": self.max_force,
            "stroke_is": "the largest contraction in the data; % of stroke on the P > 0 curves only "
            "(at P = 0 the curve is flat: the holding length is undetermined)",
            "max_force_is": "the largest |force| in the data",
            "max_abs_percent_of_stroke": self.max_stroke_percent,
            "max_abs_percent_of_max_force": self.max_force_percent,
            "rms_percent_of_max_force": self.rms_force_percent,
            "threshold_percent": FORCE_MAP_THRESHOLD,
            "within_target": self.within_target,
            "worst_stroke_point": self.worst_stroke_point() or None,
            "series": [s.to_dict() for s in self.series],
            **(
                {
                    "max_hysteresis_half_band_n": self.max_half_band,
                    "max_hysteresis_half_band_percent_of_max_force": self.max_half_band
                    / self.max_force
                    * 100.0,
                    "errors_are_against": "the mid-line between the loading and unloading branches",
                }
                if self.max_half_band is not None
                else {}
            ),
            **({"reading": list(self.notes)} if self.notes else {}),
        }

    def worst_stroke_point(self) -> str:
        """Where the largest % of stroke is, e.g. ``"200 kPa at 12.0% of L0"`` (empty if unknown)."""
        if self.pressures is None or self.relative_contractions is None or not self.pressurised.any():
            return ""
        errors = np.where(self.pressurised, np.abs(self.displacement_errors), -1.0)
        index = int(np.argmax(np.where(np.isfinite(errors), errors, np.inf)))
        return f"{self.pressures[index] / 1e3:g} kPa at {self.relative_contractions[index] * 100:.1f}% of L0"

    def summary(self) -> str:
        verdict = "within" if self.within_target else "OUTSIDE"
        worst = self.worst_stroke_point()
        return (
            f"force-map error: max {self.max_force_percent:.2f}% of max force {self.max_force:.0f} N "
            f"(RMS {self.rms_force_percent:.2f}%), max {self.max_stroke_percent:.2f}% of stroke "
            f"{self.stroke * 1e3:.2f} mm (the largest contraction in the data; P > 0 curves"
            + (f"; worst at {worst}" if worst else "")
            + f"); {verdict} {FORCE_MAP_THRESHOLD:g}% in both"
            + (
                f"; against the branches' mid-line, hysteresis half-band up to {self.max_half_band:.1f} N "
                f"({self.max_half_band / self.max_force * 100.0:.2f}% of max force) left by the model"
                if self.max_half_band is not None
                else ""
            )
        )


def series_pressures(data: ForceMapData) -> np.ndarray:
    """[Pa] per point: the median pressure of its series (its held set value)."""
    out = np.empty(data.pressure.shape[0])
    for label in np.unique(data.series):
        keep = data.series == label
        out[keep] = float(np.median(data.pressure[keep]))
    return out


def pressurised_points(data: ForceMapData) -> np.ndarray:
    """Bool per point: its series is held above :data:`famsim.data.HELD_PRESSURE_TOLERANCE`
    (the % of stroke is measured there; an unpressurised series, set to 0 with a few kPa of
    ripple, is flat: module docstring)."""
    return series_pressures(data) > HELD_PRESSURE_TOLERANCE


def check_contractions(plant: PlantParameters, maps: Sequence[ForceMapData]) -> None:
    """Refuse a force map whose contractions the preset's geometry cannot reach (the muscle
    longer than its straight braid, or shorter than its braid allows): most often a file of
    lengths read with the wrong ``relaxed_length``."""
    length = plant.geometry.relaxed_length
    longest = plant.geometry.braid_length - length  # stretch [m] at which the braid is straight
    shortest = plant.geometry.contraction_limit
    for m in maps:
        x = m.contraction_at(length)
        if x.min() > -longest and x.max() < shortest:
            continue
        if m.absolute_length:
            given = f"lengths {m.contraction.min() * 1e3:.4g} to {m.contraction.max() * 1e3:.4g} mm"
            reach = f"lengths {(length - shortest) * 1e3:.4g} to {(length + longest) * 1e3:.4g} mm"
        else:
            given = f"contractions {x.min() * 1e3:.4g} to {x.max() * 1e3:.4g} mm"
            reach = f"contractions {-longest * 1e3:.4g} to {shortest * 1e3:.4g} mm"
        raise FitError(
            f"{m.source}: {given} are outside what preset {plant.name} reaches (relaxed length "
            f"{length * 1e3:.4g} mm: {reach}, from its shortest braid to its straight braid); set "
            f"`geometry.relaxed_length` to your muscle's length, e.g. a file with [preset] "
            f'base = "{plant.name}" and [geometry] relaxed_length = "300 mm"'
        )


def force_map_accuracy(plant: PlantParameters, maps: Sequence[ForceMapData]) -> ForceMapAccuracy:
    """Errors of ``plant`` on force maps, per series and over all (module docstring)."""
    check_contractions(plant, maps)
    length = plant.geometry.relaxed_length
    measured_x = np.concatenate([m.contraction_at(length) for m in maps])
    measured_f = np.concatenate([m.force for m in maps])
    series_ids = np.concatenate([m.series + 1000 * i for i, m in enumerate(maps)])
    force_errors = np.concatenate([model_forces(plant, m, length) for m in maps]) - measured_f
    displacement = np.concatenate([holding_contractions(plant, m) for m in maps]) - measured_x
    pressurised = np.concatenate([pressurised_points(m) for m in maps])
    held = np.concatenate([series_pressures(m) for m in maps])
    bands = [m.band for m in maps if m.band is not None]
    half_band = float(np.max(bands[0] if len(bands) == 1 else np.concatenate(bands))) if bands else None
    stroke = float(np.max(np.abs(measured_x)))
    max_force = float(np.max(np.abs(measured_f)))
    if stroke <= 0.0 or max_force <= 0.0:
        raise FitError("the force map never contracts or never pulls: the scale of its errors is zero")
    series = []
    for label in dict.fromkeys(series_ids.tolist()):
        keep = series_ids == label
        fe, de = np.abs(force_errors[keep]), np.abs(displacement[keep])
        pressure = float(held[keep][0])
        worst = (
            float(np.max(np.where(np.isfinite(de), de, np.inf))) / stroke * 100.0
            if pressurised[keep][0]
            else math.nan
        )
        series.append(SeriesAccuracy(pressure, int(keep.sum()), worst, float(fe.max()) / max_force * 100.0))
    return ForceMapAccuracy(
        stroke,
        max_force,
        tuple(series),
        force_errors,
        displacement,
        pressurised,
        held,
        measured_x / length,
        half_band,
        tuple(m.note for m in maps if m.note),
    )


# ---- fitting ---------------------------------------------------------------------------------

GEOMETRY_NAMES = ("braid_angle", "relaxed_length", "wall_thickness", "end_factor", "end_deficit", "end_decay")
TUBE_NAMES = ("c1", "c2", "c3", "c20")


def default_parameters(plant: PlantParameters, fit_geometry: bool) -> tuple[str, ...]:
    """The tube constants (C1, C2, C3, and Yeoh's C20 when the preset has one), and with
    ``fit_geometry`` the braid angle and the end model's own constant (the wall of Chou &
    Hannaford, Tondu & Lopez's factor).

    The relaxed length ``relaxed_length`` is fitted only when named, on files of lengths: a
    millimetre of error in ``L0`` is a millimetre of every contraction (3 mm on a 300 mm
    DMSP-20 puts its fit at 7% of max force), but fitted it takes up the mid-line's own small
    biases too (on the synthetic record, 0.04 mm off the truth with a 0.03 mm interval, and
    c1's interval then misses its truth by 1%): measure ``L0`` when you can."""
    names = ["c1", "c2", "c3"] + (["c20"] if plant.tube.c20 != 0.0 else [])
    if fit_geometry:
        names.insert(0, "braid_angle")
        if plant.ends.model == EndModel.CHOU_HANNAFORD:
            names.append("wall_thickness")
        elif plant.ends.model == EndModel.TONDU_LOPEZ:
            names.append("end_factor")
        elif plant.ends.model == EndModel.END_REGION:
            names += ["end_deficit", "end_decay"]
    return tuple(names)


RELAXED_LENGTH_RANGE = 0.1
"""A fitted relaxed length stays within this fraction of the preset's (the user's measure)."""


def force_map_unknowns(plant: PlantParameters, names: Sequence[str]) -> list[Unknown]:
    """Starts (the preset's values), bounds and scales of the named parameters."""
    if plant.tube.model == StiffnessModel.LINEAR:
        raise FitError(
            f"preset {plant.name} has a linear tube; a force map is fitted with a Mooney-Rivlin tube "
            f'(it is stretched past L0): start from a preset with tube.model = "mooney-rivlin"'
        )
    tube = plant.tube
    rubber = max(tube.c1 + tube.c2, 1e4)
    unknowns = []
    for name in names:
        if name == "braid_angle":
            unknowns.append(
                Unknown(
                    "braid_angle",
                    "rad",
                    plant.geometry.relaxed_braid_angle,
                    math.radians(5.0),
                    math.radians(50.0),
                    0.1,
                )
            )
        elif name == "relaxed_length":
            length = plant.geometry.relaxed_length
            unknowns.append(
                Unknown(
                    "relaxed_length",
                    "m",
                    length,
                    length * (1.0 - RELAXED_LENGTH_RANGE),
                    length * (1.0 + RELAXED_LENGTH_RANGE),
                    1e-3 * length,
                )
            )
        elif name == "c1":
            unknowns.append(
                Unknown("c1", "Pa", tube.c1 if tube.c1 > 0 else 0.5 * rubber, 0.0, np.inf, rubber)
            )
        elif name == "c2":
            unknowns.append(
                Unknown("c2", "Pa", tube.c2 if tube.c2 > 0 else 0.1 * rubber, 0.0, np.inf, rubber)
            )
        elif name == "c3":
            unknowns.append(
                Unknown("c3", "", tube.c3 if tube.c3 > 0 else 1.0, 0.0, np.inf, max(tube.c3, 1.0))
            )
        elif name == "c20":
            unknowns.append(
                # either sign (Yeoh's own fits have C20 < 0); its magnitude held below the
                # rubber's first-order constants, so that the tube keeps resisting in range
                Unknown("c20", "Pa", tube.c20, -rubber, rubber, 0.1 * rubber)
            )
        elif name == "wall_thickness":
            if plant.ends.model != EndModel.CHOU_HANNAFORD:
                raise FitError(
                    "the wall thickness is fitted with the chou-hannaford end model only (else it "
                    'only scales c1, c2 and c3); set `geometry.end_model` = "chou-hannaford"'
                )
            d0 = plant.geometry.relaxed_diameter
            unknowns.append(
                Unknown("wall_thickness", "m", tube.wall_thickness, 1e-3 * d0, 0.2 * d0, tube.wall_thickness)
            )
        elif name == "end_factor":
            if plant.ends.model != EndModel.TONDU_LOPEZ:
                raise FitError(
                    'end_factor is Tondu & Lopez\'s factor; set `geometry.end_model` = "tondu-lopez"'
                )
            unknowns.append(Unknown("end_factor", "", plant.ends.factor, 1.0, 3.0, 1.0))
        elif name in ("end_deficit", "end_decay"):
            if plant.ends.model != EndModel.END_REGION:
                raise FitError(f'{name} is the end region\'s; set `geometry.end_model` = "end-region"')
            if name == "end_deficit":
                unknowns.append(Unknown("end_deficit", "", plant.ends.deficit, 0.0, 5.0, 0.3))
            else:
                unknowns.append(Unknown("end_decay", "", plant.ends.decay, 0.003, 0.2, 0.03))
        else:
            raise FitError(
                f"{name!r} cannot be fitted to a force map; choose from "
                f"{', '.join(GEOMETRY_NAMES + TUBE_NAMES)}"
            )
    if not unknowns:
        raise FitError("nothing to fit: choose at least one of " + ", ".join(GEOMETRY_NAMES + TUBE_NAMES))
    return unknowns


def _compiled_beside(trial: PlantParameters, base: PlantParameters, base_mirror: tuple) -> tuple:
    """The compiled mirror of ``trial`` (:func:`famsim.fields.compile_tree`), built from
    ``base_mirror`` (``base``'s) by compiling only the sections ``trial`` does not share with
    ``base``: a fit's trial plant replaces one or two sections and keeps the other section
    objects, and building the whole tree at every residual evaluation was most of a force-map
    fit's own time. The same mirror, value for value; any other change (a top-level value)
    compiles the whole tree."""
    changes = {}
    for item in dataclasses.fields(trial):
        new, old = getattr(trial, item.name), getattr(base, item.name)
        if new is old:
            continue
        if dataclasses.is_dataclass(new) and item.name in base_mirror._fields:
            changes[item.name] = compile_tree(new)
        else:
            return trial.compiled()
    for name in getattr(type(trial), "COMPILED_DERIVED", ()):
        changes[name] = float(getattr(trial, name))
    return base_mirror._replace(**changes)


class _TrialMirrors:
    """``values -> (geometry, compiled mirror)`` of a force-map fit's trial plants: what
    :func:`famsim.identify.with_values` and :func:`_compiled_beside` give, with each changed
    section built and compiled once per set of its own values.

    A finite-difference Jacobian moves one parameter at a time, so most of a trial's sections
    (the geometry, the tube, the end model) have the values of an earlier trial: they are
    taken from a small memory keyed by the bits of their values. A section is made as
    ``with_values`` makes it (the braid angle and ``L0`` through ``BraidGeometry.from_angle``,
    every other parameter by ``dataclasses.replace`` of the base plant's section), so the
    mirror is the same, value for value. ``None`` from
    :meth:`for_plant` when a name is not in a section (a top-level value): the fit then builds
    each trial plant whole."""

    KEPT = 64
    """Values of one section kept (a Jacobian needs two: the point's and one step's)."""

    def __init__(self, plant: PlantParameters, names: Sequence[str]) -> None:
        self.plant = plant
        self.base_mirror = plant.compiled()
        self.sections: dict[str, list[int]] = {}
        for index, name in enumerate(names):
            section = "geometry" if name in ("braid_angle", "relaxed_length") else SLOTS[name].section
            self.sections.setdefault(section, []).append(index)
        self.names = tuple(names)
        self.kept: dict[str, dict[bytes, tuple]] = {section: {} for section in self.sections}
        # the sections whose mirror is the base's with the fitted values put in (_plain_section)
        self.plain = {
            section: _plain_section(self.plant, section, [SLOTS[self.names[i]].attribute for i in indices])
            for section, indices in self.sections.items()
            if section != "geometry"
        }

    @classmethod
    def for_plant(cls, plant: PlantParameters, names: Sequence[str]) -> _TrialMirrors | None:
        mirror_fields = plant.compiled()._fields
        for name in names:
            section = "geometry" if name in ("braid_angle", "relaxed_length") else SLOTS[name].section
            if section in ("", "geometry") and name not in ("braid_angle", "relaxed_length"):
                return None  # a top-level value, or a geometry value with_values replaces alone
            if section not in mirror_fields:
                return None
        if getattr(type(plant), "COMPILED_DERIVED", ()):
            return None  # a derived top-level value would follow the sections: build it whole
        return cls(plant, names)

    def _section(self, section: str, indices: list[int], values: np.ndarray) -> tuple:
        key = values[indices].tobytes()
        kept = self.kept[section]
        found = kept.get(key)
        if found is None:
            own = {self.names[i]: float(values[i]) for i in indices}
            attributes = {SLOTS[name].attribute: value for name, value in own.items()}
            if self.plain.get(section):  # the base section's mirror, the fitted values put in
                made = None  # (only the geometry's object is read: __call__)
                mirror = getattr(self.base_mirror, section)._replace(**attributes)
            elif section == "geometry":
                g = self.plant.geometry
                made = BraidGeometry.from_angle(
                    own.get("relaxed_length", g.relaxed_length),
                    g.relaxed_diameter,
                    own.get("braid_angle", g.relaxed_braid_angle),
                )
                mirror = compile_tree(made)
            else:  # one replace of all its values: the object with_values's one at a time makes
                made = dataclasses.replace(getattr(self.plant, section), **attributes)
                mirror = compile_tree(made)
            if len(kept) >= self.KEPT:
                kept.clear()
            found = kept[key] = (made, mirror)
        return found

    def __call__(self, values: np.ndarray) -> tuple[BraidGeometry, tuple]:
        """The trial's geometry and its compiled mirror for SI ``values`` (in ``names`` order)."""
        values = np.asarray(values, dtype=float)
        geometry = self.plant.geometry
        changes = {}
        for section, indices in self.sections.items():
            made, mirror = self._section(section, indices, values)
            changes[section] = mirror
            if section == "geometry":
                geometry = made
        return geometry, self.base_mirror._replace(**changes)


def _plain_section(plant: PlantParameters, section: str, attributes: list[str]) -> bool:
    """Whether the compiled mirror of ``plant``'s ``section`` with new values of
    ``attributes`` is its base mirror with those values put in, value for value: what
    :func:`famsim.fields.compile_tree` makes of ``dataclasses.replace(section, ...)`` when the
    section's class checks and derives nothing (no ``__post_init__``, no compiled derived
    values) and each attribute is a plain float of the mirror (not a nested table, a padded
    tuple, a choice or a flag). Building and compiling each trial's section object was a
    third of a force-map fit's own time (tests/test_forcemap.py compares the two)."""
    from typing import get_type_hints

    value = getattr(plant, section, None)
    cls = type(value)
    if not dataclasses.is_dataclass(value) or hasattr(cls, "__post_init__"):
        return False
    if getattr(cls, "COMPILED_DERIVED", ()):
        return False
    hints = get_type_hints(cls)
    declared = {item.name for item in dataclasses.fields(cls)}
    return all(
        name in declared and hints[name] is float and (cls, name) not in PADDED_LENGTH for name in attributes
    )


class _CompiledEntry:
    """A compiled function called through its compiled entry for the types of its first
    call's arguments (:func:`famsim.quasistatic.compiled_entry`: a fit's residual called the
    kernels 15,000 times, typing the plant's tree each time). Every call must pass arguments
    of the first call's types, as a fit's residual does (the same arrays, and mirrors of one
    layout)."""

    def __init__(self, function) -> None:  # noqa: ANN001 - a numba dispatcher or a function
        self.function = function
        self.entry = None

    def __call__(self, *args):  # noqa: ANN002, ANN204
        if self.entry is None:
            self.entry = compiled_entry(self.function, *args)
        return self.entry(*args)


RECENT_ANSWERS = 8
"""Residuals a force-map fit keeps for the parameter values it was asked last."""

METRICS = ("both", "stroke", "force")
"""What a force-map fit minimises (module docstring)."""


def fit_force_map(
    plant: PlantParameters,
    maps: Sequence[ForceMapData],
    parameters: Sequence[str] | None = None,
    fit_geometry: bool = False,
    starts_deg: Sequence[float] = (),
    metric: str = "both",
) -> FitResult:
    """Fit the named parameters (default :func:`default_parameters`) to force maps.

    ``metric`` says which residuals: ``"force"``, the force errors [N] at every point;
    ``"stroke"``, the holding-length errors [m] (:func:`holding_contractions`) on the
    ``P > 0`` points; ``"both"`` (default), the two as two channels, each weighted by its
    own noise level (:func:`famsim.identify.robust_least_squares`), so that neither unit
    dominates. The force channel keeps the ``P = 0`` points (the tube alone), the stroke
    channel cannot (a flat curve: module docstring). ``starts_deg`` adds
    starts of the braid angle [deg] besides the preset's (the braid angle's fit has local
    optima); the start with the smallest cost is kept. Returns a :class:`FitResult` of kind
    ``"force-map"`` whose ``accuracy`` is a :class:`ForceMapAccuracy`.
    """
    if not maps:
        raise FitError("no force-map data to fit")
    check_contractions(plant, maps)
    lengths = all(m.absolute_length for m in maps)
    names = tuple(parameters) if parameters else default_parameters(plant, fit_geometry)
    if "relaxed_length" in names and not lengths:
        raise FitError(
            "relaxed_length is fitted on force maps of lengths only ('length [mm]': then L0 moves every "
            "contraction); with contractions the file's zero is the relaxed length: leave it out"
        )
    unknowns = force_map_unknowns(plant, names)
    length = plant.geometry.relaxed_length
    measured = np.concatenate([m.force for m in maps])
    pressures = np.concatenate([m.pressure for m in maps])
    contractions = np.concatenate([m.contraction_at(length) for m in maps])
    signs = np.ones_like(pressures)
    vector = _channels_vector(plant, list(names))
    if metric not in METRICS:
        raise FitError(f"force-map metric {metric!r} is not one of {', '.join(METRICS)}")
    pressurised = np.concatenate([pressurised_points(m) for m in maps])
    if metric != "force" and not pressurised.any():
        raise FitError('a stroke metric needs force-map points at P > 0; use metric "force"')
    p_held, f_held, x_held = pressures[pressurised], measured[pressurised], contractions[pressurised]
    channel_names = {"force": ["force"], "stroke": ["stroke"], "both": ["stroke", "force"]}[metric]

    base_mirror = plant.compiled()
    trials = _TrialMirrors.for_plant(plant, names)
    holding_all, forces = _CompiledEntry(_holding_all), _CompiledEntry(_forces)
    # the last few answers by the bits of their values: the estimator asks again for points
    # it had (its start, each pass's end, the cost of each start below; 5 % of the calls)
    recent: dict[bytes, list[np.ndarray]] = {}

    def channels(values: np.ndarray) -> list[np.ndarray]:
        key = np.asarray(values, dtype=float).tobytes()
        found = recent.get(key)
        if found is None:
            found = answer(values)
            if RECENT_ANSWERS > 0:
                if len(recent) >= RECENT_ANSWERS:
                    del recent[next(iter(recent))]
                recent[key] = found
        return [r.copy() for r in found]

    def answer(values: np.ndarray) -> list[np.ndarray]:
        if trials is not None:
            geometry, p = trials(values)
        else:
            trial = vector(values)
            geometry, p = trial.geometry, _compiled_beside(trial, plant, base_mirror)
        out = []
        if "relaxed_length" in names:  # the data are lengths: every contraction moves with L0
            trial_length = geometry.relaxed_length
            x_all = np.concatenate([m.contraction_at(trial_length) for m in maps])
            x_hold = x_all[pressurised]
        else:
            trial_length, x_all, x_hold = length, contractions, x_held
        if metric != "force":
            low = -(geometry.braid_length - trial_length) * (1.0 - 1e-6)
            high = geometry.contraction_limit * (1.0 - 1e-6)
            out.append(holding_all(p, p_held, f_held, x_hold, low, high, 2e-3 * trial_length) - x_hold)
        if metric != "stroke":
            out.append(forces(p, pressures, x_all, signs) - measured)
        return out

    best: LeastSquaresResult | None = None
    best_cost = math.inf
    angles = [None] + [math.radians(a) for a in starts_deg] if "braid_angle" in names else [None]
    for angle in angles:
        trial = (
            unknowns
            if angle is None
            else [
                Unknown(u.name, u.unit, angle, u.lower, u.upper, u.scale) if u.name == "braid_angle" else u
                for u in unknowns
            ]
        )
        result = robust_least_squares(channels, trial, channel_names)
        residuals = channels(np.array([result.estimates[n].value for n in names]))
        cost = sum(
            float(np.sum(np.where(np.isfinite(r), r, 1e3) ** 2)) / result.noise[c] ** 2
            for r, c in zip(residuals, channel_names)
        )
        if cost < best_cost:
            best, best_cost = result, cost
    assert best is not None
    fitted = with_values(plant, best.values())
    accuracy = force_map_accuracy(fitted, maps)
    return FitResult(
        "force-map",
        fitted,
        best,
        accuracy,
        tuple(m.source for m in maps),
        {
            "parameters": list(names),
            "metric": metric,
            **({"reading": list(accuracy.notes)} if accuracy.notes else {}),
        },
    )


# ---- model against a force map (famsim compare) ----------------------------------------------

CURVE_POINTS = 80
"""Points of each modelled curve in the figures (the model is smooth between the data's lengths)."""


def model_curve(plant: PlantParameters, pressure: float, contractions: np.ndarray) -> np.ndarray:
    """The model's force [N] at gauge ``pressure`` [Pa] along ``contractions`` [m]."""
    x = np.asarray(contractions, dtype=float)
    return _forces(compiled(plant), np.full(x.shape[0], float(pressure)), x, np.ones_like(x))


def compare_force_maps(plant: PlantParameters, maps: Sequence[ForceMapData], out, figures: bool = True):  # noqa: ANN001, ANN201
    """``plant`` against force maps, for :func:`famsim.identify.compare`: per map a CSV of data
    and model, the force-map figure (force against contraction, one curve per pressure, data
    as markers and the model as lines, never a line from one pressure to the next) and its
    error figure, under the folder ``out``.

    Returns ``(files, overall, written)``: the accuracy per map and over all maps
    (:meth:`ForceMapAccuracy.to_dict`, both % of stroke and % of maximum force), and the paths
    written."""
    from pathlib import Path

    from famsim.files import column_name, write_csv

    out = Path(out)
    length = plant.geometry.relaxed_length
    files: dict = {}
    written: list[Path] = []
    for data in maps:
        accuracy = force_map_accuracy(plant, [data])
        files[data.source] = accuracy.to_dict()
        stem = Path(data.source).stem
        contraction = data.contraction_at(length)
        model_force = model_forces(plant, data, length)
        holding = holding_contractions(plant, data)
        force_error = (model_force - data.force) / accuracy.max_force * 100.0
        stroke_error = (holding - contraction) / accuracy.stroke * 100.0
        written.append(out / f"{stem}_comparison.csv")
        write_csv(
            written[-1],
            {
                column_name("pressure", "Pa"): data.pressure,
                column_name("contraction", "m"): contraction,
                column_name("force", "N"): data.force,
                column_name("model force", "N"): model_force,
                column_name("force error", "% of max force"): force_error,
                column_name("model holding contraction", "m"): holding,
                column_name("displacement error", "% of stroke"): stroke_error,
                column_name("series", "1"): data.series,
                **({column_name("hysteresis half-band", "N"): data.band} if data.band is not None else {}),
            },
        )
        if figures:
            from famsim import plot

            curves = []
            for label in dict.fromkeys(data.series.tolist()):
                keep = data.series == label
                pressure = float(np.median(data.pressure[keep]))
                grid = np.linspace(contraction[keep].min(), contraction[keep].max(), CURVE_POINTS)
                curves.append(
                    plot.ForceMapCurve(
                        pressure,
                        contraction[keep],
                        data.force[keep],
                        grid,
                        model_curve(plant, pressure, grid),
                        force_error[keep],
                        stroke_error[keep],
                    )
                )
            title = f"{plant.name} against {stem}"
            written.append(plot.force_map_figure(curves, length, title, out / f"{stem}_model.png"))
            written.append(
                plot.force_map_error_figure(
                    curves,
                    length,
                    FORCE_MAP_THRESHOLD,
                    f"{title}: errors ({accuracy.stroke * 1e3:.2f} mm stroke, {accuracy.max_force:.0f} N max force)",
                    out / f"{stem}_error.png",
                )
            )
    overall = force_map_accuracy(plant, maps).to_dict()
    return files, overall, written


# ---- a test machine's record: loading and unloading branches -> the mid-line ----------------

MID_LINE_BINS = 25
"""Bins of the held length per series in which the branches are averaged (a datasheet's
curve has 5 to 10 points; 25 resolve the DMSP's bend near L0 at a 20% range)."""
TURN_FRACTION = 0.02
"""A reversal of the length counts where it moves back by this fraction of the series'
range (above the length transducer's noise, below any real pass)."""
APPROACH_FRACTION = 0.5
"""A first or last pass shorter than this fraction of the range is an approach to the
cycle's start or a return (left out: it is not a branch of the cycle)."""
TRANSITION_FRACTION = 0.1
"""A series whose length spans less than this fraction of the widest series' is the pressure
changing at a held length between two set values (a test programme's ramp), not a curve."""
TURN_ZONE_FRACTION = 0.08
"""The bins within this fraction of the range from either end are where the branch leaving a
reversal is still crossing the band (friction's elements slipping one after another): there
the mid-line is the branch arriving at that end plus the half-band of the nearest bin inside."""


def _passes(contraction: np.ndarray) -> list[np.ndarray]:
    """Row indices of each monotone pass of a series (reversals beyond :data:`TURN_FRACTION`)."""
    span = float(np.ptp(contraction))
    if contraction.shape[0] < 3 or span == 0.0:
        return [np.arange(contraction.shape[0])]
    threshold = TURN_FRACTION * span
    turns: list[int] = []
    direction, extreme_index = 0, 0
    for index in range(1, contraction.shape[0]):
        value = contraction[index]
        if direction == 0:
            if abs(value - contraction[0]) > threshold:
                direction, extreme_index = (1 if value > contraction[0] else -1), index
            continue
        extreme = contraction[extreme_index]
        if direction * (value - extreme) > 0.0:  # a dwell at the extreme starts the next pass
            extreme_index = index
        elif abs(value - extreme) > threshold:
            turns.append(extreme_index)
            direction, extreme_index = -direction, index
    bounds = [0] + [t + 1 for t in turns] + [contraction.shape[0]]
    return [np.arange(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


def mid_line(data: ForceMapData) -> ForceMapData:
    """A test machine's record reduced to the mid-line between its branches (module
    docstring); ``data`` itself when no series reverses (a datasheet's curves).

    Per series (one held pressure, never across series): the monotone passes of the length;
    an approach (a first or last pass shorter than :data:`APPROACH_FRACTION` of the range)
    left out; with two or more cycles, the first cycle (its first two passes) left out
    (Mullins); each pass a branch, shortening (contraction rising) or lengthening. In each of
    :data:`MID_LINE_BINS` bins of the length, the least-squares plane
    ``F = a_branch + s (x - x_c) + k (P - P_c)`` through both branches' rows (one slope in
    length and in pressure, an offset per branch) gives the branches' forces at the bin's
    centre ``x_c`` and mean pressure ``P_c``; the mid-line point is their mean, the half-band
    half their difference. Near the ends (:data:`TURN_ZONE_FRACTION`) the branch arriving
    there plus the nearest inner half-band. Raises :class:`famsim.data.DataError` when a
    series has one direction only (no mid-line)."""
    x_all = data.contraction if not data.absolute_length else -data.contraction  # rising = shortening
    series_passes = {}
    for label in np.unique(data.series):
        rows = np.flatnonzero(data.series == label)
        series_passes[int(label)] = (rows, _passes(x_all[rows]))
    if all(len(passes) < 2 for _, passes in series_passes.values()):
        return data
    widest = max(float(np.ptp(x_all[rows])) for rows, _ in series_passes.values())
    pressure_out, x_out, force_out, band_out, series_out = [], [], [], [], []
    cycles_seen, approaches, dropped_first, transitions = set(), 0, 0, 0
    series_band: list[tuple[float, float]] = []  # (held pressure [Pa], median half-band [N])
    for label, (rows, passes) in series_passes.items():
        x = x_all[rows]
        span = float(np.ptp(x))
        if span < TRANSITION_FRACTION * widest:
            transitions += 1  # the pressure changing at a held length between two set values
            continue
        kept = list(passes)
        while kept and np.ptp(x[kept[0]]) < APPROACH_FRACTION * span:
            kept.pop(0)
            approaches += 1
        while kept and np.ptp(x[kept[-1]]) < APPROACH_FRACTION * span:
            kept.pop()
            approaches += 1
        held_kpa = float(np.median(data.pressure[rows])) / 1e3
        first_row = int(rows[0]) + 1
        if len(kept) < 2:
            raise DataError(
                f"{data.source}, rows {first_row}-{int(rows[-1]) + 1} (the series at {held_kpa:.4g} kPa): "
                f"the length moves one way only; a record needs both branches (in and out) at each held "
                f"pressure for the mid-line, or give the series as a datasheet curve (no time column, one pass)"
            )
        cycles_seen.add(len(kept) // 2)
        if len(kept) >= 4:
            kept = kept[2:]
            dropped_first += 1
        directions = [1 if x[p[-1]] > x[p[0]] else -1 for p in kept]
        low, high = min(x[p].min() for p in kept), max(x[p].max() for p in kept)
        edges = np.linspace(low, high, MID_LINE_BINS + 1)
        centres = 0.5 * (edges[1:] + edges[:-1])
        branch_of = np.concatenate([np.full(p.shape[0], d) for p, d in zip(kept, directions)])
        local = np.concatenate(kept)
        xs, ps, fs = x[local], data.pressure[rows][local], data.force[rows][local]
        which = np.clip(np.searchsorted(edges, xs, side="right") - 1, 0, MID_LINE_BINS - 1)
        offsets = np.full((MID_LINE_BINS, 2), np.nan)  # [bin, (shortening, lengthening)]
        bin_pressure = np.full(MID_LINE_BINS, np.nan)
        for b in range(MID_LINE_BINS):
            inside = which == b
            shortening = inside & (branch_of > 0)
            lengthening = inside & (branch_of < 0)
            if not inside.any():
                continue
            bin_pressure[b] = float(np.mean(ps[inside]))
            columns = [shortening.astype(float)[inside], lengthening.astype(float)[inside]]
            used = [c for c in columns if c.any()]
            design = np.column_stack(
                used + [(xs[inside] - centres[b]) / span, (ps[inside] - bin_pressure[b]) / 1e5]
            )
            solution = np.linalg.lstsq(design, fs[inside], rcond=1e-9)[0]
            slot = 0
            for column_index, c in enumerate(columns):
                if c.any():
                    offsets[b, column_index] = solution[slot]
                    slot += 1
        half = 0.5 * (offsets[:, 1] - offsets[:, 0])
        middle = 0.5 * (offsets[:, 0] + offsets[:, 1])
        zone = TURN_ZONE_FRACTION * span
        inner = np.flatnonzero(np.isfinite(half) & (centres > low + zone) & (centres < high - zone))
        if inner.size == 0:
            raise DataError(
                f"{data.source}, rows {first_row}-{int(rows[-1]) + 1} (the series at {held_kpa:.4g} kPa): "
                f"the branches never cover the same lengths; record both directions over the same range"
            )
        for b in range(MID_LINE_BINS):
            if low + zone <= centres[b] <= high - zone:
                if not math.isfinite(middle[b]):
                    continue
                band, force = half[b], middle[b]
            else:
                nearest = inner[np.argmin(np.abs(centres[inner] - centres[b]))]
                band = half[nearest]
                # at the shortest end the shortening branch arrives, at the longest the lengthening one
                arriving = 0 if centres[b] > 0.5 * (low + high) else 1
                if not math.isfinite(offsets[b, arriving]):
                    continue
                force = offsets[b, arriving] + (band if arriving == 0 else -band)
            pressure_out.append(bin_pressure[b])
            x_out.append(centres[b])
            force_out.append(force)
            band_out.append(abs(band))
            series_out.append(label)
        series_band.append((float(np.median(data.pressure[rows])), float(np.nanmedian(np.abs(half[inner])))))
    x_out = np.array(x_out)
    bands = np.array(band_out)
    held, medians = np.array(series_band).T
    line = ""
    if held.shape[0] >= 2 and np.ptp(held) > 0.0:
        slope, intercept = np.polyfit(held / 1e3, medians, 1)
        line = f", about {intercept:.3g} N + {slope:.3g} N/kPa x P"
    note = (
        f"{data.source}: a record of {len(series_passes) - transitions} held pressures (rows within "
        f"{HELD_PRESSURE_TOLERANCE / 1e3:g} kPa of their series' mean form one series), "
        f"{max(cycles_seen)} cycles at most; left out: "
        + (f"the first cycle of {dropped_first} series (Mullins softening)" if dropped_first else "no cycle")
        + (f", {approaches} approach passes" if approaches else "")
        + (
            f", {transitions} transitions between set values (pressure changing at a held length)"
            if transitions
            else ""
        )
        + f"; fitted on the mid-line of the two branches ({x_out.shape[0]} points, {MID_LINE_BINS} bins "
        f"a series); hysteresis half-band {bands.min():.1f} to {bands.max():.1f} N{line}, not in the model"
    )
    return ForceMapData(
        data.source,
        np.array(pressure_out),
        -x_out if data.absolute_length else x_out,
        np.array(force_out),
        data.relative,
        np.array(series_out),
        data.absolute_length,
        None,
        bands,
        note,
    )


def read_force_map(path) -> ForceMapData:  # noqa: ANN001
    """A force-map file (:func:`famsim.data.read_force_map`), a test machine's record reduced
    to its mid-line (:func:`mid_line`); what fits and comparisons read."""
    return mid_line(read_force_map_file(path))
