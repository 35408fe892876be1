"""Festo DMSP fluidic muscles: the catalog force maps, the fits behind the presets, and the study of
which end model fits them (issue 12).

The data (``famsim/data/festo/``, copied from the team's shared development data, README
there) are Festo datasheet force/contraction diagrams of the DMSP-20 and DMSP-40, as
digitised in the public repository Agile-and-Adaptive-Robotics/Bipedal_Robot
(Code/Matlab/Functions/FestoLookup.m): force at held relative contraction, 0 to 600 kPa.

:func:`catalog_study` fits each muscle with Gaylord's cylinder and with each end model
(:mod:`famsim.muscle.end_effects`), at the braid angle estimated from the rated force
(25 deg, fixed) and with the braid angle fitted; :func:`held_out_prediction` fits the
preset's model on five pressure curves and predicts the other two. ``tools/derive_festo_presets.py``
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
PRESET_END_MODEL = "none"
"""The presets' end model: on the catalog curves, fitted on lengths and forces together, no
correction beats Gaylord's cylinder by more than a few tenths of a percent (the study's
table), so the presets keep the simpler model."""
PRESET_PARAMETERS = {
    "festo-dmsp-20": ("braid_angle", "c1"),  # C2 and C3 go to their bound 0: held there
    "festo-dmsp-40": ("braid_angle", "c1", "c2", "c3"),
}
"""What each preset fits: every constant left free ends inside its bounds, with an interval."""
HELD_OUT_PRESSURES_KPA = (200.0, 500.0)
ANGLE_STARTS_DEG = (20.0, 30.0)


def catalog_path(muscle: str) -> Path:
    return Path(str(resources.files("famsim") / "data" / "festo" / MUSCLES[muscle][0]))


def catalog(muscle: str) -> ForceMapData:
    """The catalog force map of ``muscle`` (a key of :data:`MUSCLES`)."""
    return read_force_map(catalog_path(muscle))


def start_document(muscle: str, end_model: str = "none", angle_deg: float = RATED_ANGLE_DEG) -> dict:
    """The preset document a fit starts from: Festo's bore, a 200 mm nominal length, a
    Mooney-Rivlin tube with C3, shop air at 6 bar, no friction, a rigid braid."""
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


def start_plant(muscle: str, end_model: str = "none", angle_deg: float = RATED_ANGLE_DEG) -> PlantParameters:
    return parse_plant(start_document(muscle, end_model, angle_deg), f"catalog start {muscle}")


def _parameters(end_model: str, fit_angle: bool) -> tuple[str, ...]:
    names = ["c1", "c2", "c3"]
    if end_model == "chou-hannaford":
        names = ["c1", "c3", "wall_thickness"]  # C2 sits at 0 with the wall (PRESET_PARAMETERS)
    elif end_model == "tondu-lopez":
        names.append("end_factor")
    return tuple((["braid_angle"] if fit_angle else []) + names)


def fit_catalog(
    muscle: str, end_model: str, fit_angle: bool, data: ForceMapData | None = None, metric: str = "both"
) -> FitResult:
    """One fit of the study (module docstring); ``metric`` as :func:`famsim.forcemap.fit_force_map`."""
    plant = start_plant(muscle, end_model)
    return fit_force_map(
        plant,
        [catalog(muscle) if data is None else data],
        _parameters(end_model, fit_angle),
        starts_deg=ANGLE_STARTS_DEG if fit_angle else (),
        metric=metric,
    )


def preset_fit(muscle: str, data: ForceMapData | None = None) -> FitResult:
    """The fit a preset is written from (:data:`PRESET_END_MODEL`, :data:`PRESET_PARAMETERS`),
    on lengths and forces together."""
    plant = start_plant(muscle, PRESET_END_MODEL)
    return fit_force_map(
        plant,
        [catalog(muscle) if data is None else data],
        PRESET_PARAMETERS[muscle],
        starts_deg=ANGLE_STARTS_DEG,
        metric="both",
    )


def catalog_study() -> list[dict]:
    """Every muscle x end model x (fixed 25 deg, fitted) braid angle: the fit's errors."""
    rows = []
    for muscle in MUSCLES:
        data = catalog(muscle)
        for end_model in END_MODEL_NAMES:
            for fit_angle in (False, True):
                fit = fit_catalog(muscle, end_model, fit_angle, data)
                a = fit.accuracy
                rows.append(
                    {
                        "muscle": muscle,
                        "end_model": end_model,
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
    data = catalog(muscle)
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
