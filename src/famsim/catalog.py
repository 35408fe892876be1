"""Festo DMSP fluidic muscles: the catalog force maps, the fits behind the presets, and the study of
which end model fits them (issue 12).

The data (``famsim/data/festo/``, copied from the team's shared development data, README
there) are Festo datasheet force/contraction diagrams of the DMSP-20 and DMSP-40, as
digitised in the public repository Agile-and-Adaptive-Robotics/Bipedal_Robot
(Code/Matlab/Functions/FestoLookup.m): force at held relative contraction, 0 to 600 kPa.

:func:`catalog_study` fits each muscle with Gaylord's cylinder and with each end model
(:mod:`famsim.muscle.end_effects`), the tube with and without Yeoh's C20
(:mod:`famsim.muscle.stiffness`), at the braid angle estimated from the rated force (25 deg,
fixed) and with the braid angle fitted; :func:`held_out_prediction` fits the preset's model
on five pressure curves and predicts the other two. Every fit is on the catalog without its
misread points (:data:`SUSPECT_POINTS`, found by :func:`pressure_linearity_residuals`). ``tools/derive_festo_presets.py``
writes the presets from :func:`preset_fit`; ``famsim reproduce`` reports the study.
"""

from __future__ import annotations

import dataclasses
import math
from importlib import resources
from pathlib import Path

import numpy as np

from famsim.config import parse_plant
from famsim.data import ForceMapData, read_force_map
from famsim.forcemap import fit_force_map, force_map_accuracy
from famsim.identify import FitResult
from famsim.muscle.end_effects import END_MODEL_NAMES
from famsim.params import PlantParameters

MUSCLES = {
    # preset: (catalog file, bore, rated force at 600 kPa, valve area)
    "festo-dmsp-20": ("dmsp20_catalog.csv", "20 mm", "1500 N", "1.5 mm^2"),
    "festo-dmsp-40": ("dmsp40_catalog.csv", "40 mm", "6000 N", "4.5 mm^2"),
}
NOMINAL_LENGTH = "200 mm"
"""The presets' L0: the catalog curves hold for any nominal length (they are relative to L0)."""
RATED_ANGLE_DEG = 25.0
"""The braid angle a user would estimate from the rated force (issue 12): the fixed-angle start."""
PRESET_MODELS = {
    # preset: (end model, the tube's second-order term C20 on, the constants fitted)
    "festo-dmsp-20": (
        "end-region",
        True,
        ("braid_angle", "c1", "c2", "c3", "c20", "end_deficit", "end_decay"),
    ),
    "festo-dmsp-40": ("none", True, ("braid_angle", "c1", "c2", "c3", "c20")),
}
"""Each preset's model and fitted constants (the study's table says why: the DMSP-20's flat
force per unit pressure in stretch needs the end region's deficit, the DMSP-40's curves
follow Gaylord's cylinder); every constant fitted ends inside its bounds, with an interval."""
PRESET_END_MODEL = {muscle: model[0] for muscle, model in PRESET_MODELS.items()}
SUSPECT_POINTS = {"festo-dmsp-20": ((200.0, 0.12),)}
"""Catalog points (pressure [kPa], relative contraction [1]) left out of the fits and the
accuracy as misread from the datasheet. The evidence (:func:`pressure_linearity_residuals`):
at every held length the catalog's force is linear in the pressure to within a few N (median
2.3 N on the DMSP-20), as Gaylord's ``F = P A(L) - F_s(L)`` and every correction here have
it, except at the DMSP-20's 200 kPa point at 12%: 112 N where the other six curves at 12%
put 70 N (+42 N, 1.9% of max force, 18 times the median); its own curve is convex
everywhere but there (slopes -1830, -2960 and -1670 N per unit contraction either side of
it). The next largest residual is -24 N, on the P = 0 curve's end. No DMSP-40 point is off
by more than 1.1% of its max force (median 10.5 N of 9105 N): none is left out."""
HELD_OUT_PRESSURES_KPA = (200.0, 500.0)
HELD_OUT_CHECKS_KPA = ((100.0, 400.0), (300.0, 600.0), (100.0, 600.0))
"""Further pairs held out in the report: the lowest and the highest curve predicted, not fitted."""
ANGLE_STARTS_DEG = (20.0, 30.0)


def catalog_path(muscle: str) -> Path:
    return Path(str(resources.files("famsim") / "data" / "festo" / MUSCLES[muscle][0]))


def catalog(muscle: str) -> ForceMapData:
    """The catalog force map of ``muscle`` (a key of :data:`MUSCLES`)."""
    return read_force_map(catalog_path(muscle))


def pressure_linearity_residuals(data: ForceMapData) -> np.ndarray:
    """[N] per point: its force minus the straight line in pressure through the other curves'
    forces at its contraction (each curve read at that contraction by a monotone cubic through
    its own points, where it covers it); NaN where fewer than three other curves do.

    The physics of every model here is linear in the pressure at a held length
    (``F = P A(L) - F_s(L)``), and so are the catalog curves, to within a few N: a point far
    off that line was read off the datasheet wrongly (:data:`SUSPECT_POINTS`)."""
    from scipy.interpolate import PchipInterpolator

    pressure, contraction, force = data.pressure, data.contraction, data.force
    curves = {}
    for p in np.unique(pressure):
        keep = pressure == p
        order = np.argsort(contraction[keep])
        xs, fs = contraction[keep][order], force[keep][order]
        if xs.size >= 2:
            curves[float(p)] = (xs[0], xs[-1], PchipInterpolator(xs, fs))
    out = np.full(pressure.shape, np.nan)
    for i, (p_i, x_i, f_i) in enumerate(zip(pressure, contraction, force)):
        others = [
            (p, float(curve(x_i))) for p, (lo, hi, curve) in curves.items() if p != p_i and lo <= x_i <= hi
        ]
        if len(others) >= 3:
            ps, fs = np.array(others).T
            slope, intercept = np.polyfit(ps, fs, 1)
            out[i] = f_i - (intercept + slope * p_i)
    return out


def suspect(muscle: str, data: ForceMapData) -> np.ndarray:
    """Bool per point of ``data``: one of the muscle's :data:`SUSPECT_POINTS`."""
    out = np.zeros(data.pressure.shape, dtype=bool)
    for kpa, relative in SUSPECT_POINTS.get(muscle, ()):
        out |= np.isclose(data.pressure, kpa * 1e3) & np.isclose(data.contraction, relative)
    return out


def fitting_data(muscle: str, data: ForceMapData | None = None) -> ForceMapData:
    """The catalog (or ``data``) without the muscle's :data:`SUSPECT_POINTS`."""
    data = catalog(muscle) if data is None else data
    bad = suspect(muscle, data)
    if not bad.any():
        return data
    return data.select(~bad, f"{data.source} (without {int(bad.sum())} misread point)")


def start_document(
    muscle: str, end_model: str = "none", angle_deg: float = RATED_ANGLE_DEG, second_order: bool = False
) -> dict:
    """The preset document a fit starts from: Festo's bore, a 200 mm nominal length, a
    Mooney-Rivlin tube with C3 (and Yeoh's C20 with ``second_order``), shop air at 6 bar, no
    friction, a rigid braid."""
    _, bore, rated, area = MUSCLES[muscle]
    geometry = {
        "relaxed_length": NOMINAL_LENGTH,
        "relaxed_diameter": bore,
        "braid_angle": f"{angle_deg:.6g} deg",
        "dead_volume": "2 cm^3",
    }
    if end_model != "none":
        geometry["end_model"] = end_model
        if end_model == "tondu-lopez":
            geometry["end_factor"] = 1.05
        elif end_model == "end-region":
            geometry["end_deficit"] = 0.4
            geometry["end_decay"] = 0.03
    return {
        "preset": {
            "name": muscle,
            "description": f"Festo {muscle[6:].upper()} fluidic muscle ({bore} bore, "
            f"{rated} at 600 kPa), fitted to its catalog force map.",
        },
        "geometry": geometry,
        "load": {"moving_mass": "0.5 kg", "damping": "30 N*s/m", "mounting": "horizontal"},
        "tube": {
            "model": "mooney-rivlin",
            "c1": "0.3 MPa",
            "c2": "0 MPa",
            "c3": 0.5,
            **({"c20": "0 MPa"} if second_order else {}),  # the fit finds its sign
            "wall_thickness": "1 mm",
        },
        "fluid": {
            "kind": "pneumatic",
            "supply_pressure": "600 kPa",
            "rated_pressure": "600 kPa",
            "atmospheric_pressure": "101.325 kPa",
            "polytropic_index": 1.2,
            "temperature": "293.15 K",
        },
        "valve": {"model": "orifice", "max_command": "10 V", "max_area": area, "discharge_coefficient": 0.8},
    }


def start_plant(
    muscle: str, end_model: str = "none", angle_deg: float = RATED_ANGLE_DEG, second_order: bool = False
) -> PlantParameters:
    return parse_plant(start_document(muscle, end_model, angle_deg, second_order), f"catalog start {muscle}")


def _parameters(end_model: str, fit_angle: bool, second_order: bool = False) -> tuple[str, ...]:
    names = ["c1", "c2", "c3"]
    if end_model == "chou-hannaford":
        names = ["c1", "c3", "wall_thickness"]  # C2 sits at 0 with the wall
    elif end_model == "tondu-lopez":
        names.append("end_factor")
    elif end_model == "end-region":
        names += ["end_deficit", "end_decay"]
    if second_order:
        names.insert(3 if end_model != "chou-hannaford" else 2, "c20")
    return tuple((["braid_angle"] if fit_angle else []) + names)


def fit_catalog(
    muscle: str,
    end_model: str,
    fit_angle: bool,
    data: ForceMapData | None = None,
    metric: str = "both",
    second_order: bool = False,
) -> FitResult:
    """One fit of the study (module docstring) on ``data`` (default: the catalog without its
    :data:`SUSPECT_POINTS`); ``metric`` as :func:`famsim.forcemap.fit_force_map`,
    ``second_order`` adds the tube's C20."""
    return _fitted(
        muscle,
        end_model,
        second_order,
        fitting_data(muscle) if data is None else data,
        _parameters(end_model, fit_angle, second_order),
        ANGLE_STARTS_DEG if fit_angle else (),
        metric,
    )


def preset_fit(muscle: str, data: ForceMapData | None = None) -> FitResult:
    """The fit a preset is written from (:data:`PRESET_MODELS`), on lengths and forces
    together, on ``data`` (default: the catalog without its :data:`SUSPECT_POINTS`)."""
    end_model, second_order, names = PRESET_MODELS[muscle]
    return _fitted(
        muscle,
        end_model,
        second_order,
        fitting_data(muscle) if data is None else data,
        names,
        ANGLE_STARTS_DEG,
        "both",
    )


_FITS: dict[tuple, FitResult] = {}
"""The fits made in this process, by everything they depend on (:func:`_fitted`)."""
KEPT_FITS = 128


def _data_key(data: ForceMapData) -> tuple:
    """Every field of ``data``, arrays by their type, shape and bits."""
    key = []
    for item in dataclasses.fields(data):
        value = getattr(data, item.name)
        if isinstance(value, np.ndarray):
            value = (value.dtype.str, value.shape, value.tobytes())
        key.append(value)
    return tuple(key)


def _fitted(
    muscle: str,
    end_model: str,
    second_order: bool,
    data: ForceMapData,
    names: tuple[str, ...],
    starts_deg: tuple[float, ...],
    metric: str,
) -> FitResult:
    """:func:`famsim.forcemap.fit_force_map` from :func:`start_plant`, made once a process for
    the same muscle, model, data, parameters, starts and metric: each preset's fit
    (:func:`preset_fit`) is also one of the study's (:func:`catalog_study`, its model with the
    braid angle fitted), and ``famsim reproduce`` makes both. A deterministic computation,
    kept: the same result, value for value (the result is shared: read it, do not change it)."""
    key = (muscle, end_model, second_order, _data_key(data), tuple(names), tuple(starts_deg), metric)
    found = _FITS.get(key)
    if found is None:
        plant = start_plant(muscle, end_model, second_order=second_order)
        found = fit_force_map(plant, [data], names, starts_deg=starts_deg, metric=metric)
        if len(_FITS) >= KEPT_FITS:
            _FITS.clear()
        _FITS[key] = found
    return found


STUDY_TUBES = (("Mooney-Rivlin + C3", False), ("+ Yeoh C20", True))


def catalog_study() -> list[dict]:
    """Every muscle x end model x tube (Mooney-Rivlin with C3, and with Yeoh's C20) x (fixed
    25 deg, fitted) braid angle: the fit's errors on the catalog without its
    :data:`SUSPECT_POINTS`."""
    rows = []
    for muscle in MUSCLES:
        data = fitting_data(muscle)
        for end_model in END_MODEL_NAMES:
            for tube, second_order in STUDY_TUBES:
                for fit_angle in (False, True):
                    fit = fit_catalog(muscle, end_model, fit_angle, data, second_order=second_order)
                    a = fit.accuracy
                    rows.append(
                        {
                            "muscle": muscle,
                            "end_model": end_model,
                            "tube": tube,
                            "braid_angle": "fitted" if fit_angle else "fixed 25 deg",
                            "theta0_deg": math.degrees(fit.plant.geometry.relaxed_braid_angle),
                            "max_percent_of_max_force": a.max_force_percent,
                            "rms_percent_of_max_force": a.rms_force_percent,
                            "max_percent_of_stroke_pressurised": a.max_stroke_percent,
                            "parameters": {n: e.to_dict() for n, e in fit.estimates.items()},
                        }
                    )
    return rows


def held_out_prediction(muscle: str, held_out_kpa: tuple[float, ...] = HELD_OUT_PRESSURES_KPA) -> dict:
    """Fit the preset's model on the other pressure curves; errors on the held-out ones."""
    data = fitting_data(muscle)
    held = np.isin(np.round(data.pressure / 1e3), held_out_kpa)
    fit = preset_fit(muscle, data.select(~held, f"{data.source} (fitting curves)"))
    predicted = force_map_accuracy(fit.plant, [data.select(held, f"{data.source} (held out)")])
    return {
        "muscle": muscle,
        "held_out_kpa": list(held_out_kpa),
        "fitting_max_percent_of_stroke": fit.accuracy.max_stroke_percent,
        "fitting_max_percent_of_max_force": fit.accuracy.max_force_percent,
        "held_out_max_percent_of_stroke": predicted.max_stroke_percent,
        "held_out_max_percent_of_max_force": predicted.max_force_percent,
        "held_out_series": [s.to_dict() for s in predicted.series],
        # the scales of the held-out errors are the held-out curves' own stroke and max force
        "held_out_stroke_m": predicted.stroke,
        "held_out_max_force_n": predicted.max_force,
    }


def scaled_dmsp10(dmsp20: PlantParameters) -> tuple[PlantParameters, float]:
    """DMSP-10 from the DMSP-20 fit (no catalog curve for it): bore 10 mm, wall halved, the
    tube constants kept (intensive), and the braid angle solved so that the force at
    ``L0`` and 600 kPa is Festo's 630 N. Returns the plant and that angle [rad]."""
    from scipy.optimize import brentq

    from famsim.geometry import BraidGeometry
    from famsim.plant import muscle_force

    g = dmsp20.geometry
    tube = dataclasses.replace(dmsp20.tube, wall_thickness=dmsp20.tube.wall_thickness * 0.5)

    def plant_at(angle: float) -> PlantParameters:
        return dmsp20.replace(geometry=BraidGeometry.from_angle(g.relaxed_length, 0.010, angle), tube=tube)

    def excess(angle: float) -> float:
        return muscle_force(0.0, 0.0, 600e3, plant_at(angle).compiled()) - 630.0

    angle = brentq(excess, math.radians(10.0), math.radians(40.0), xtol=1e-12)
    return plant_at(angle), angle
