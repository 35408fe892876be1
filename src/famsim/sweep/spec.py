"""Sweep files: which experiment to run many times, what to vary, which faults to inject.

A sweep file is TOML. It names one of the seed's experiments (or an experiment file), one of
its trajectories and some of its laws, and then says what changes from run to run::

    [sweep]
    name = "pam-qsmc-robustness"
    experiment = "pam-case-study-1"   # a built-in experiment, or a path relative to this file
    trajectory = "square"
    laws = ["smc", "qsmc"]            # law runs of the experiment (default: all)
    gains = "tuning-start"            # "seed", "tuning-start" or "tuned" (tuned once, on the nominal stand)
    samples = 100                     # Monte Carlo draws per grid point
    seed = 2026

    [[vary]]                          # Monte Carlo: +-20 % about the preset's value
    field = "plant.tube.c1"
    relative = 0.2

    [[vary]]                          # a grid axis
    field = "gains.lam"
    values = ["20 1/s", "40 1/s"]

    [tolerance]                       # a run is in tolerance when each metric is at most this
    rms_error_m = "0.3 mm"

    [[scenarios]]                     # faults injected in every sample, one scenario a run
    name = "position dropout"
    faults = [{ kind = "sensor-dropout", sensor = "position", start = "8 s", duration = "50 ms" }]

Every run is one (grid point, Monte Carlo sample, law, scenario). The draws depend only on
the sweep's seed and the sample, so every grid point, law and scenario of a sample sees the
same plant and the same sensor noise (a paired comparison), and a resumed or distributed
sweep draws exactly what an uninterrupted one does.

Everything is checked here, before any run starts; an error names the field, the value and
the fix (DESIGN.md principle 5).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from famsim.config import ConfigError, _suggest, to_si
from famsim.control.controller import LAWS, Gains, check_gains
from famsim.experiments.spec import (
    _SENSOR_UNITS,
    METRIC_UNITS,
    ExperimentSpec,
    LawRun,
    TrajectorySpec,
    _check_keys,
    builtin_experiments,
    gain_unit,
    gains_from_table,
    load_experiment,
)
from famsim.faults import Fault, SafeRange, fault_from_table
from famsim.fields import field_paths, get_path, replace_path
from famsim.params import PlantParameters
from famsim.signal import SensorSettings

GAIN_SOURCES = ("seed", "tuning-start", "tuned")
STEP_METRICS = {
    "settling_time_s": "step",
    "lag_s": "step",
    "overshoot_m": "step",
    "apparent_stiffness_n_per_m": "pushes",
}
"""Metrics only a trajectory with a step (or pushes) reports."""
NOMINAL_SCENARIO = "nominal"
FIELD_ROOTS = ("plant", "gains", "sensors", "stand")
NORMAL_REACH = 4.0
"""A normal spread must keep this many standard deviations above a field's lower bound."""
RUN_ONLY_KEYS = ("workers", "chunk_size", "scheduler", "description")
"""Keys of ``[sweep]`` that say how to run it, not what the runs give (left out of the digest)."""

# plant sections a sweep may vary, and the SI unit of each float field (the preset schema's,
# under the dataclass field's name); geometry is left out because its fields depend on one
# another (vary a preset file instead)
_PLANT_SECTIONS = ("tube", "friction", "braid", "fluid", "valve", "load", "mullins")
"""The tables of a preset whose numbers a sweep may vary (the geometry's depend on each
other and are left alone), plus ``plant.dead_volume``."""
_UNITS_BY_MODEL = {"friction.coefficient"}  # s/m in the seed's form, none in Coulomb's: plain SI numbers
_LEGACY_FIELDS = {
    # older names still read: field -> (the declared field, its SI unit, factor from the old quantity)
    "plant.valve.area_gain": ("plant.valve.max_area", "m^2/V"),
    "plant.mullins.ratio": ("plant.mullins.r", ""),
    "plant.mullins.energy": ("plant.mullins.m", "Pa"),
    "stand.valve_bandwidth": ("plant.valve.bandwidth", "Hz"),
}


def _plant_fields() -> dict[str, tuple[tuple[str, ...], Any]]:
    """``plant.TABLE.KEY`` -> (attribute path, declaration) for every float a sweep may vary,
    from the parameter declarations."""
    found = {}
    for name, (path, entry) in field_paths(PlantParameters).items():
        table = name.split(".")[0] if "." in name else ""
        if (
            entry.annotation is float
            and entry.declaration.in_toml
            and (table in _PLANT_SECTIONS or not table)
        ):
            found[f"plant.{name}"] = (path, entry.declaration)
    return found


_PLANT_FIELDS = _plant_fields()


@dataclass(frozen=True)
class Variation:
    """One varied field: drawn at random (``kind`` "uniform" or "normal") or a grid axis
    (``kind`` "grid", over ``values``). Values are SI; ``unit`` names the SI unit (``None``
    when the field has none famsim knows, e.g. a gain whose unit differs between laws)."""

    field: str
    kind: str
    nominal: float
    unit: str | None
    low: float = math.nan
    high: float = math.nan
    mean: float = math.nan
    std: float = math.nan
    values: tuple[float, ...] = ()
    relative: float | None = None

    def draw(self, rng: np.random.Generator) -> float:
        """One random value (uniform on [low, high], or normal with mean and std)."""
        if self.kind == "uniform":
            return float(rng.uniform(self.low, self.high))
        return float(rng.normal(self.mean, self.std))

    def describe(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        if self.kind == "grid":
            return f"{self.field} over {len(self.values)} values from {min(self.values):.6g} to {max(self.values):.6g}{unit}"
        if self.relative is not None:
            spread = "+-" if self.kind == "uniform" else "std "
            return (
                f"{self.field} {self.kind} {spread}{self.relative * 100:g} % about {self.nominal:.6g}{unit}"
            )
        if self.kind == "uniform":
            return f"{self.field} uniform on [{self.low:.6g}, {self.high:.6g}]{unit}"
        return f"{self.field} normal, mean {self.mean:.6g}, std {self.std:.6g}{unit}"


@dataclass(frozen=True)
class Scenario:
    """A named set of faults injected together in one run (none: the nominal scenario)."""

    name: str
    faults: tuple[Fault, ...] = ()


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file, SI inside."""

    name: str
    description: str
    source: str
    experiment: ExperimentSpec
    experiment_name: str
    trajectory: TrajectorySpec
    laws: tuple[LawRun, ...]
    gain_source: str
    gain_overrides: dict[str, dict[str, float]]
    samples: int
    seed: int
    variations: tuple[Variation, ...]
    scenarios: tuple[Scenario, ...]
    tolerance: dict[str, float]
    safe: SafeRange
    safe_overrides: dict[str, float]
    chunk_size: int
    workers: int | None
    scheduler: str | None
    document: dict = field(default_factory=dict, repr=False)

    @property
    def random_variations(self) -> tuple[Variation, ...]:
        return tuple(v for v in self.variations if v.kind != "grid")

    @property
    def grid_variations(self) -> tuple[Variation, ...]:
        return tuple(v for v in self.variations if v.kind == "grid")

    @property
    def grid_points(self) -> int:
        return int(np.prod([len(v.values) for v in self.grid_variations])) if self.grid_variations else 1

    @property
    def run_count(self) -> int:
        return self.grid_points * self.samples * len(self.laws) * len(self.scenarios)

    def digest(self) -> str:
        """A fingerprint of everything that decides the runs' results, so that a folder is only
        resumed by the sweep that started it: the sweep document without the keys that only
        say how to run it, the experiment's document, the resolved stand and every law's
        model (a preset or plant file may change under the same names), and famsim's version."""
        from famsim import __version__

        sweep = {
            key: value for key, value in self.document.get("sweep", {}).items() if key not in RUN_ONLY_KEYS
        }
        canonical = json.dumps(
            {
                "sweep": {**self.document, "sweep": sweep},
                "experiment": self.experiment.document,
                "plant": self.experiment.plant.to_dict(),
                "models": {law.name: None if law.model is None else law.model.to_dict() for law in self.laws},
                "famsim": __version__,
            },
            sort_keys=True,
            default=str,
        )
        return hashlib.sha256(canonical.encode("utf-8")).hexdigest()[:16]


# ---- reading ---------------------------------------------------------------------------------------
_TABLES = {
    "sweep": (
        "name",
        "description",
        "experiment",
        "trajectory",
        "laws",
        "gains",
        "samples",
        "seed",
        "chunk_size",
        "workers",
        "scheduler",
        "nominal",
    ),
    "vary": (),
    "tolerance": (),
    "safe": ("min_contraction", "max_contraction", "max_pressure"),
    "scenarios": (),
    "gains": (),
}
_VARY_KEYS = ("field", "relative", "low", "high", "mean", "std", "relative_std", "distribution", "values")


def _integer(
    table: dict, key: str, where: str, default: int | None, low: int, high: int | None = None
) -> int | None:
    if key not in table:
        return default
    value = table[key]
    if (
        isinstance(value, bool)
        or not isinstance(value, int)
        or value < low
        or (high is not None and value > high)
    ):
        span = f"from {low} to {high}" if high is not None else f"at least {low}"
        raise ConfigError(f"`{where}.{key}` ({value!r}) must be a whole number {span}")
    return value


def _text(table: dict, key: str, where: str, default: str | None = None) -> str:
    if key not in table:
        if default is None:
            raise ConfigError(f'`{where}.{key}` is missing; add it, e.g. {key} = "..."')
        return default
    value = table[key]
    if not isinstance(value, str) or not value.strip():
        raise ConfigError(f"`{where}.{key}` ({value!r}) must be a non-empty string")
    return value


def field_names(experiment: ExperimentSpec) -> list[str]:
    """Every field a sweep over ``experiment`` may vary (for error messages and docs)."""
    names = list(_PLANT_FIELDS) + list(_LEGACY_FIELDS)
    names += [f"gains.{item.name}" for item in dataclasses.fields(Gains) if item.type in ("float", float)]
    names += [f"sensors.{name}" for name in _SENSOR_UNITS]
    return names


def _field_unit_and_nominal(
    path: str, spec: ExperimentSpec, laws: tuple[LawRun, ...], where: str, base_gains: dict[str, Gains]
) -> tuple[str | None, float]:
    """The SI unit of a varied field and its nominal value (the same for every law)."""
    known = field_names(spec)
    if path not in known:
        raise ConfigError(
            f"`{where}.field` ({path!r}) is not a field a sweep can vary; {_suggest(path, known)}"
            f"fields start with {', '.join(FIELD_ROOTS)} (e.g. plant.tube.c1, gains.eta, "
            f"sensors.position_noise, stand.valve_bandwidth)"
        )
    parts = path.split(".")
    if path in _LEGACY_FIELDS:
        declared_field, unit = _LEGACY_FIELDS[path]
        nominal = get_path(spec.plant, _PLANT_FIELDS[declared_field][0])
        if path == "plant.valve.area_gain":
            nominal = spec.plant.valve.area_gain
        return unit, float(nominal)
    if parts[0] == "plant":
        attributes, declaration = _PLANT_FIELDS[path]
        unit = None if path[len("plant.") :] in _UNITS_BY_MODEL else declaration.unit
        return unit, float(get_path(spec.plant, attributes))
    if parts[0] == "sensors":
        return _SENSOR_UNITS[parts[1]], float(getattr(spec.sensors, parts[1]))
    name = parts[1]
    unused = [law.name for law in laws if name not in LAWS[law.law].required and name != "max_command"]
    if unused:
        raise ConfigError(
            f"`{where}.field`: {', '.join(unused)} does not use gain {name!r}; vary it in a sweep of "
            "the laws that do, or leave it out"
        )
    units = {gain_unit(law.law, name, base_gains[law.name].reaching) for law in laws}
    nominals = {float(getattr(base_gains[law.name], name)) for law in laws}
    finite = {value for value in nominals if math.isfinite(value)}
    nominal = finite.pop() if len(finite) == 1 and len(nominals) == 1 else math.nan
    return (units.pop() if len(units) == 1 else None), nominal


def _value(raw: Any, unit: str | None, where: str) -> float:
    if unit is None:  # no single unit: a plain number in SI
        if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
            raise ConfigError(
                f"`{where}` ({raw!r}): this field has no single unit famsim knows (its unit differs "
                "between the laws, or depends on the model); give a plain number in SI"
            )
        return float(raw)
    example = f'"1 {unit}"' if unit else "1.0"
    return to_si(raw, unit, where, example)


def _lower_bound(path: str) -> tuple[float, bool] | None:
    """``(bound, strict)`` below which a field's values make no stand, if it has one."""
    parts = path.split(".")
    path = _LEGACY_FIELDS.get(path, (path,))[0]
    if path in _PLANT_FIELDS:
        declaration = _PLANT_FIELDS[path][1]
        if declaration.minimum is not None:
            return declaration.minimum, declaration.strict
        return None
    if parts[0] in ("plant", "sensors", "stand"):
        return 0.0, False
    return None


def _check_value(
    path: str, value: float, where: str, laws: tuple[LawRun, ...], base_gains: dict[str, Gains]
) -> None:
    """Refuse a value (a grid value or a bound) that no run could use, before any run."""
    bound = _lower_bound(path)
    if bound is not None:
        minimum, strict = bound
        if value < minimum or (strict and value == minimum):
            word = "greater than" if strict else "at least"
            raise ConfigError(
                f"`{where}` ({value:g} in SI) must be {word} {minimum:g} for {path}; correct it"
            )
    declared_path = _LEGACY_FIELDS.get(path, (path,))[0]
    if declared_path in _PLANT_FIELDS:
        declaration = _PLANT_FIELDS[declared_path][1]
        if declaration.maximum is not None and value > declaration.maximum:
            raise ConfigError(
                f"`{where}` ({value:g} in SI) must be at most {declaration.maximum:g} for {path}; correct it"
            )
        if declaration.integer and value != int(value):
            raise ConfigError(f"`{where}` ({value:g}) must be a whole number for {path}; correct it")
    if path.startswith("gains."):
        name = path.split(".")[1]
        for law in laws:
            try:
                check_gains(law.law, base_gains[law.name].replace(**{name: value}))
            except ValueError as error:
                raise ConfigError(f"`{where}` ({value:g} in SI): {error}") from None


def _variation(
    table: Any, index: int, spec: ExperimentSpec, laws: tuple[LawRun, ...], base_gains: dict[str, Gains]
) -> Variation:
    where = f"vary[{index}]"
    if not isinstance(table, dict):
        raise ConfigError(f'`{where}` must be a table ([[vary]] field = "plant.tube.c1", relative = 0.2)')
    _check_keys(table, _VARY_KEYS, where)
    path = _text(table, "field", where)
    unit, nominal = _field_unit_and_nominal(path, spec, laws, where, base_gains)
    given = {
        key for key in ("relative", "low", "high", "mean", "std", "relative_std", "values") if key in table
    }
    distribution = _text(
        table,
        "distribution",
        where,
        "grid" if "values" in given else ("normal" if given & {"mean", "std", "relative_std"} else "uniform"),
    )
    forms = {
        "uniform": (("relative",), ("low", "high")),
        "normal": (("relative_std",), ("mean", "std")),
        "grid": (("values",),),
    }
    if distribution not in forms:
        raise ConfigError(f"`{where}.distribution` ({distribution!r}) must be uniform, normal or grid")
    if not any(given == set(form) for form in forms[distribution]):
        wanted = " or ".join(" + ".join(form) for form in forms[distribution])
        raise ConfigError(
            f"`{where}` ({path}) gives {', '.join(sorted(given)) or 'no spread'}; a {distribution} "
            f"variation takes {wanted}"
        )

    def relative_of(key: str) -> float:
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 < value < 1.0:
            raise ConfigError(
                f"`{where}.{key}` ({value!r}) must be a fraction between 0 and 1, e.g. 0.2 for 20 %"
            )
        other = "low and high" if key == "relative" else "mean and std"
        if math.isnan(nominal):
            raise ConfigError(
                f"`{where}`: {path} has no single nominal value (the laws' values differ, or it is "
                f"not set), so there is nothing to spread about; give {other} instead"
            )
        if nominal == 0.0:
            raise ConfigError(
                f"`{where}`: {path} is 0 on this stand, so a relative spread varies "
                f"nothing; give {other} instead"
            )
        return float(value)

    if distribution == "grid":
        raw = table["values"]
        if not isinstance(raw, list) or not raw:
            raise ConfigError(
                f'`{where}.values` must be a non-empty list, e.g. values = ["20 1/s", "40 1/s"]'
            )
        values = tuple(_value(v, unit, f"{where}.values[{i}]") for i, v in enumerate(raw))
        for i, value in enumerate(values):
            _check_value(path, value, f"{where}.values[{i}]", laws, base_gains)
        if len(set(values)) != len(values):
            raise ConfigError(f"`{where}.values` ({raw!r}) repeats a value; list each once")
        return Variation(path, "grid", nominal, unit, values=values)
    if distribution == "uniform":
        if "relative" in table:
            spread = relative_of("relative")
            low, high = sorted((nominal * (1 - spread), nominal * (1 + spread)))
            for bound, value in (("low", low), ("high", high)):
                _check_value(path, value, f"{where}.relative (its {bound} end)", laws, base_gains)
            return Variation(path, "uniform", nominal, unit, low=low, high=high, relative=spread)
        low, high = _value(table["low"], unit, f"{where}.low"), _value(table["high"], unit, f"{where}.high")
        if not low < high:
            raise ConfigError(
                f"`{where}`: low ({table['low']!r}) must be below high ({table['high']!r}); swap them"
            )
        _check_value(path, low, f"{where}.low", laws, base_gains)
        _check_value(path, high, f"{where}.high", laws, base_gains)
        return Variation(path, "uniform", nominal, unit, low=low, high=high)
    if "relative_std" in table:
        spread = relative_of("relative_std")
        mean, std, relative = nominal, abs(nominal) * spread, spread
    else:
        mean, std = _value(table["mean"], unit, f"{where}.mean"), _value(table["std"], unit, f"{where}.std")
        relative = None
        if not std > 0.0:
            raise ConfigError(f"`{where}.std` ({table['std']!r}) must be positive")
    _check_value(path, mean, f"{where}.mean", laws, base_gains)
    bound = _lower_bound(path)
    if path.startswith("gains.") or (bound is not None and mean - NORMAL_REACH * std < bound[0]):
        floor = "zero" if bound is None else f"{bound[0]:g}"
        raise ConfigError(
            f"`{where}`: a normal spread on {path} reaches below {floor} ({NORMAL_REACH:g} std under "
            "the mean), where no run could use it; give a smaller std, or a uniform low/high"
        )
    return Variation(path, "normal", nominal, unit, mean=mean, std=std, relative=relative)


def _scenario(table: Any, index: int) -> Scenario:
    where = f"scenarios[{index}]"
    if not isinstance(table, dict):
        raise ConfigError(
            f'`{where}` must be a table ([[scenarios]] name = "...", faults = [{{ kind = ... }}])'
        )
    _check_keys(table, ("name", "faults"), where)
    name = _text(table, "name", where)
    faults = table.get("faults")
    if not isinstance(faults, list) or not faults:
        raise ConfigError(
            f"`{where}.faults` must be a non-empty list of fault tables, e.g. "
            'faults = [{ kind = "stuck-valve", start = "8 s", duration = "1 s" }]'
        )
    return Scenario(
        name, tuple(fault_from_table(item, f"{where}.faults[{i}]") for i, item in enumerate(faults))
    )


def gains_before_overrides(law: LawRun, source: str) -> Gains:
    """A law's gains from the file's source before overrides: the seed's, or the tuning start
    (also the stand-in for tuned gains until tuning has run)."""
    if source == "seed" and law.seed_gains is not None:
        return law.seed_gains
    return law.tuning_start


def parse_sweep(
    document: dict[str, Any], source: str = "<document>", folder: Path | None = None
) -> SweepSpec:
    """Validate a sweep document (parsed TOML) into SI; every error names its field."""
    try:
        return _parse(document, source, folder)
    except ConfigError as error:
        raise ConfigError(f"{source}: {error}") from None


def _parse(document: dict[str, Any], source: str, folder: Path | None) -> SweepSpec:
    for table in document:
        if table not in _TABLES:
            raise ConfigError(
                f"`{table}` is not a known table; {_suggest(table, list(_TABLES))}"
                f"known tables: {', '.join(_TABLES)}"
            )
    sweep = document.get("sweep")
    if not isinstance(sweep, dict):
        raise ConfigError("the [sweep] table is missing; add it with name, experiment and trajectory")
    _check_keys(sweep, _TABLES["sweep"], "sweep")
    name = _text(sweep, "name", "sweep")
    experiment_name = _text(sweep, "experiment", "sweep")
    reference = experiment_name
    if (
        experiment_name not in builtin_experiments()
        and folder is not None
        and not Path(reference).is_absolute()
    ):
        reference = str(folder / reference)
    try:
        experiment = load_experiment(reference)
    except ConfigError as error:
        raise ConfigError(f"`sweep.experiment`: {error}") from None
    trajectories = [t.name for t in experiment.trajectories]
    trajectory_name = _text(sweep, "trajectory", "sweep", experiment.tune_on)
    if trajectory_name not in trajectories:
        raise ConfigError(
            f"`sweep.trajectory` ({trajectory_name!r}) is not a trajectory of {experiment.name}; "
            f"{_suggest(trajectory_name, trajectories)}choose one of {', '.join(trajectories)}"
        )
    law_names = [law.name for law in experiment.laws]
    chosen = sweep.get("laws", law_names)
    if not isinstance(chosen, list) or not chosen or not all(isinstance(n, str) for n in chosen):
        raise ConfigError(
            f"`sweep.laws` ({chosen!r}) must be a non-empty list of law names, e.g. "
            f"laws = {json.dumps(law_names[:2])}"
        )
    for law_name in chosen:
        if law_name not in law_names:
            raise ConfigError(
                f"`sweep.laws`: {law_name!r} is not a law of {experiment.name}; "
                f"{_suggest(law_name, law_names)}choose from {', '.join(law_names)}"
            )
    if len(set(chosen)) != len(chosen):
        raise ConfigError(f"`sweep.laws` ({chosen!r}) names a law twice; list each once")
    laws = tuple(next(law for law in experiment.laws if law.name == n) for n in chosen)
    gain_source = _text(sweep, "gains", "sweep", "tuning-start")
    if gain_source not in GAIN_SOURCES:
        raise ConfigError(f"`sweep.gains` ({gain_source!r}) must be one of {', '.join(GAIN_SOURCES)}")
    if gain_source == "seed":
        missing = [law.name for law in laws if law.seed_gains is None]
        if missing:
            raise ConfigError(
                f'`sweep.gains` is "seed" but the seed gives no gains for {", ".join(missing)}; '
                'use "tuning-start" or "tuned", or leave those laws out'
            )
    overrides_table = document.get("gains", {})
    if not isinstance(overrides_table, dict):
        raise ConfigError('`gains` must be a table of per-law tables, e.g. [gains.qsmc] eta = "30 1/s"')
    overrides: dict[str, dict[str, float]] = {}
    base_gains: dict[str, Gains] = {}
    for law in laws:
        base_gains[law.name] = gains_before_overrides(law, gain_source)
    for law_name, table in overrides_table.items():
        if law_name not in chosen:
            raise ConfigError(
                f"`gains.{law_name}` is not a law of this sweep; {_suggest(law_name, chosen)}"
                f"laws: {', '.join(chosen)}"
            )
        law = next(item for item in laws if item.name == law_name)
        if not isinstance(table, dict):
            raise ConfigError(
                f'`gains.{law_name}` must be a table of gains, e.g. [gains.{law_name}] eta = "30 1/s"'
            )
        for key in table:
            if key in LAWS[law.law].required or key in ("max_command", "reaching"):
                continue
            raise ConfigError(
                f"`gains.{law_name}.{key}`: law {law.law!r} does not use gain {key!r}; it would change "
                f"nothing; set only {', '.join(LAWS[law.law].required)} or max_command"
            )
        parsed = gains_from_table(
            table, law.law, base_gains[law_name].reaching, f"gains.{law_name}", check=False
        )
        overrides[law_name] = {key: getattr(parsed, key) for key in table}
        base_gains[law_name] = base_gains[law_name].replace(**overrides[law_name])
        try:
            check_gains(law.law, base_gains[law_name])
        except ValueError as error:
            raise ConfigError(f"`gains.{law_name}`: {error}") from None
    samples = _integer(sweep, "samples", "sweep", 1, 1, 10_000_000)
    seed = _integer(sweep, "seed", "sweep", 0, 0)
    chunk_size = _integer(sweep, "chunk_size", "sweep", 20, 1, 100_000)
    workers = _integer(sweep, "workers", "sweep", None, 1, 1024)
    scheduler = sweep.get("scheduler")
    if scheduler is not None:
        check_scheduler(scheduler, "sweep.scheduler")

    vary = document.get("vary", [])
    if not isinstance(vary, list):
        raise ConfigError("`vary` must be an array of tables ([[vary]])")
    variations = tuple(_variation(item, i, experiment, laws, base_gains) for i, item in enumerate(vary))
    for index, variation in enumerate(variations):
        if variation.field.startswith("gains.") and variation.relative is not None and gain_source == "tuned":
            raise ConfigError(
                f"`vary[{index}]`: a relative spread on {variation.field} would be about the tuning "
                "start, not the tuned value (known only after tuning); give low and high, or values"
            )
    fields_seen = [v.field for v in variations]
    if len(set(fields_seen)) != len(fields_seen):
        twice = next(f for f in fields_seen if fields_seen.count(f) > 1)
        raise ConfigError(f"`vary` varies {twice} twice; give each field one [[vary]] table")
    grid_points = int(np.prod([len(v.values) for v in variations if v.kind == "grid"])) if variations else 1
    if samples > 1 and not any(v.kind != "grid" for v in variations):
        raise ConfigError(
            f"`sweep.samples` is {samples}, but nothing is drawn at random ([[vary]] with relative, "
            "low/high or mean/std): every sample would be the same run; set samples = 1"
        )

    tolerance_table = document.get("tolerance", {})
    if not isinstance(tolerance_table, dict):
        raise ConfigError('`tolerance` must be a table, e.g. [tolerance] rms_error_m = "0.3 mm"')
    tolerance: dict[str, float] = {}
    for key, raw in tolerance_table.items():
        if key not in METRIC_UNITS:
            raise ConfigError(
                f"`tolerance.{key}` is not a metric; {_suggest(key, list(METRIC_UNITS))}"
                f"metrics: {', '.join(METRIC_UNITS)}"
            )
        needs = STEP_METRICS.get(key)
        chosen_trajectory = experiment.trajectory(trajectory_name)
        if (needs == "step" and chosen_trajectory.step is None) or (
            needs == "pushes" and chosen_trajectory.pushes is None
        ):
            raise ConfigError(
                f"`tolerance.{key}`: trajectory {trajectory_name!r} has no {needs}, so no run reports "
                f"{key}; remove it or sweep a trajectory with a {needs}"
            )
        tolerance[key] = to_si(raw, METRIC_UNITS[key], f"tolerance.{key}", f'"1 {METRIC_UNITS[key]}"')
        if tolerance[key] < 0.0:
            raise ConfigError(f"`tolerance.{key}` ({raw!r}) must be zero or positive")

    safe_table = document.get("safe", {})
    if not isinstance(safe_table, dict):
        raise ConfigError('`safe` must be a table, e.g. [safe] max_contraction = "30 mm"')
    _check_keys(safe_table, _TABLES["safe"], "safe")
    default_safe = SafeRange.for_plant(experiment.plant)
    safe_units = {"min_contraction": "m", "max_contraction": "m", "max_pressure": "Pa"}
    safe_values = {
        key: to_si(raw, safe_units[key], f"safe.{key}", f'"1 {"mm" if safe_units[key] == "m" else "kPa"}"')
        for key, raw in safe_table.items()
    }
    low = safe_values.get("min_contraction", default_safe.min_contraction)
    high = safe_values.get("max_contraction", default_safe.max_contraction)
    if not low < high:
        raise ConfigError(
            f"`safe`: min_contraction ({low * 1e3:g} mm) must be below max_contraction "
            f"({high * 1e3:g} mm); correct one of them"
        )
    try:
        safe = dataclasses.replace(default_safe, **safe_values)
    except ValueError as error:
        raise ConfigError(f"`safe`: {error}") from None

    nominal = sweep.get("nominal", True)
    if not isinstance(nominal, bool):
        raise ConfigError(
            f"`sweep.nominal` ({nominal!r}) must be true or false (run a fault-free scenario too)"
        )
    scenario_list = document.get("scenarios", [])
    if not isinstance(scenario_list, list):
        raise ConfigError("`scenarios` must be an array of tables ([[scenarios]])")
    scenarios = tuple(_scenario(item, i) for i, item in enumerate(scenario_list))
    if nominal:
        scenarios = (Scenario(NOMINAL_SCENARIO),) + scenarios
    if not scenarios:
        raise ConfigError("`sweep.nominal` is false and there are no [[scenarios]]: nothing would run")
    scenario_names = [s.name for s in scenarios]
    if len(set(scenario_names)) != len(scenario_names):
        raise ConfigError(
            f"scenario names must be unique (got {', '.join(scenario_names)}; "
            f"{NOMINAL_SCENARIO!r} is the fault-free one)"
        )
    duration = experiment.trajectory(trajectory_name).trajectory.duration
    for scenario in scenarios:
        for fault in scenario.faults:
            if fault.start >= duration:
                raise ConfigError(
                    f"scenario {scenario.name!r}: a {fault.kind} fault starts at {fault.start:g} s, "
                    f"after the {duration:g} s run ends; start it earlier"
                )

    _check_stands(experiment, trajectory_name, variations, scenarios)

    spec = SweepSpec(
        name=name,
        description=_text(sweep, "description", "sweep", name),
        source=source,
        experiment=experiment,
        experiment_name=experiment_name,
        trajectory=experiment.trajectory(trajectory_name),
        laws=laws,
        gain_source=gain_source,
        gain_overrides=overrides,
        samples=samples,
        seed=seed,
        variations=variations,
        scenarios=scenarios,
        tolerance=tolerance,
        safe=safe,
        safe_overrides=safe_values,
        chunk_size=chunk_size,
        workers=workers,
        scheduler=scheduler,
        document=document,
    )
    if grid_points * samples * len(laws) * len(scenarios) > 10_000_000:
        raise ConfigError(
            f"the sweep has {spec.run_count} runs; famsim takes at most 10 million per sweep; split it"
        )
    return spec


def _extremes(variation: Variation) -> tuple[float, ...]:
    if variation.kind == "grid":
        return variation.values
    if variation.kind == "uniform":
        return (variation.low, variation.high)
    return (variation.mean - NORMAL_REACH * variation.std, variation.mean + NORMAL_REACH * variation.std)


def _check_stands(
    experiment: ExperimentSpec,
    trajectory_name: str,
    variations: tuple[Variation, ...],
    scenarios: tuple[Scenario, ...],
) -> None:
    """Before any run: the nominal stand and the stand at each end of every varied field
    (the others nominal) must be a stand famsim can build (:func:`famsim.config.check_plant`),
    and every scenario's faults must fit each (a slow-valve fault slower than the valve,
    say). Otherwise every run would be refused one by one and the sweep end having run none."""
    from famsim.config import check_plant
    from famsim.faults import encode_faults
    from famsim.simulate import steps_per_sample

    trajectory = experiment.trajectory(trajectory_name)
    nominal = experiment.plant_for(trajectory)
    gains = Gains()
    corners: list[tuple[str, PlantParameters]] = [("the nominal stand", nominal)]
    for index, variation in enumerate(variations):
        if not variation.field.startswith("plant.") and variation.field not in _LEGACY_FIELDS:
            continue
        for value in _extremes(variation):
            plant, _, _ = apply_values(nominal, experiment.sensors, gains, {variation.field: value})
            corners.append((f"`vary[{index}]` ({variation.field} = {value:g} in SI)", plant))
    try:
        samples = steps_per_sample(trajectory.trajectory.duration, experiment.sample_period, "run duration")
    except ValueError as error:
        raise ConfigError(f"`sweep.trajectory` ({trajectory_name}): {error}") from None
    for where, plant in corners:
        check_plant(plant, where)
        for scenario in scenarios:
            if not scenario.faults:
                continue
            try:
                encode_faults(
                    scenario.faults,
                    plant,
                    sample_period=experiment.sample_period,
                    samples=samples,
                    dt=experiment.integrator_step,
                    seed=0,
                )
            except ValueError as error:
                raise ConfigError(
                    f"scenario {scenario.name!r} on {where}: {' '.join(str(error).split())}"
                ) from None


def check_scheduler(address: Any, where: str) -> str:
    """A Dask scheduler address must be ``tcp://HOST:PORT`` (or ``tls://``, ``inproc://``)."""
    if not isinstance(address, str) or "://" not in address or not address.split("://", 1)[1]:
        raise ConfigError(
            f"`{where}` ({address!r}) must be a Dask scheduler address such as tcp://127.0.0.1:8786"
        )
    protocol = address.split("://", 1)[0]
    if protocol not in ("tcp", "tls", "inproc", "ws", "wss", "ucx"):
        raise ConfigError(
            f"`{where}` ({address!r}): {protocol!r} is not a Dask protocol; write tcp://HOST:PORT"
        )
    return address


def builtin_sweeps() -> list[str]:
    """Names of the built-in sweep files (the robustness studies of the seed's experiments)."""
    folder = resources.files("famsim") / "sweep" / "data"
    return sorted(item.name[:-5] for item in folder.iterdir() if item.name.endswith(".toml"))


def builtin_sweep_path(name: str) -> Path:
    return Path(str(resources.files("famsim") / "sweep" / "data" / f"{name}.toml"))


def load_sweep(path: str | Path) -> SweepSpec:
    """A built-in sweep by name, or a sweep file by path, validated (nothing runs)."""
    if str(path) in builtin_sweeps():
        path = builtin_sweep_path(str(path))
    path = Path(path)
    if not path.is_file():
        raise ConfigError(
            f"{path}: no such sweep file; {_suggest(str(path), builtin_sweeps())}give the path of a "
            f"sweep TOML file or a built-in sweep: {', '.join(builtin_sweeps())}"
        )
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{path}: not valid TOML ({error})") from None
    except UnicodeDecodeError as error:
        raise ConfigError(f"{path}: not a UTF-8 text file ({error.reason}); save it as UTF-8 TOML") from None
    return parse_sweep(document, str(path), path.parent)


def apply_values(
    plant: PlantParameters, sensors: SensorSettings, gains: Gains, values: dict[str, float]
) -> tuple[PlantParameters, SensorSettings, Gains]:
    """The stand, sensors and gains with ``values`` (field -> SI)."""
    sensor_changes: dict[str, float] = {}
    gain_changes: dict[str, float] = {}
    for path, value in values.items():
        parts = path.split(".")
        if path in _LEGACY_FIELDS:
            if path == "plant.valve.area_gain":
                value = value * plant.valve.max_command
            path = _LEGACY_FIELDS[path][0]
            parts = path.split(".")
        if parts[0] == "plant":
            plant = replace_path(plant, _PLANT_FIELDS[path][0], value)
        elif parts[0] == "sensors":
            sensor_changes[parts[1]] = value
        elif parts[0] == "gains":
            gain_changes[parts[1]] = value
    if sensor_changes:
        sensors = dataclasses.replace(sensors, **sensor_changes)
    if gain_changes:
        gains = gains.replace(**gain_changes)
    return plant, sensors, gains
