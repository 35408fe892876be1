"""Presets and user files: TOML with unit strings, validated and converted to SI once.

Every dimensional value is a string with its unit (``"150 mm"``, ``"7 MPa"``); it is
checked against the field's dimension and converted with pint. Unknown keys, keys the
chosen model does not use, missing keys and unrealizable geometry are errors that name the
field, the value and the fix [DESIGN.md principle 5]. Pressures are gauge, except
``fluid.atmospheric_pressure`` (absolute).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from dataclasses import dataclass
from enum import IntEnum
from functools import cache, lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

from famsim.fields import ALL, Declaration, declared_fields, enum_choices
from famsim.geometry import NEUTRAL_BRAID_ANGLE, BraidGeometry
from famsim.params import (
    MAX_DISTURBANCE_POINTS,
    TABLES,
    BraidParameters,
    EndParameters,
    FluidParameters,
    FrictionParameters,
    LoadParameters,
    MullinsParameters,
    PlantParameters,
    TubeParameters,
    ValveParameters,
)


class ConfigError(ValueError):
    """A configuration problem, worded for the person who wrote the file."""


MAX_QUANTITY_LENGTH = 200
"""Characters a quantity string may have (``"150 mm"``); pint's parser is not meant for pages."""
MAX_DIAMETER_RATIO = 2.0
"""The largest ``D0 / L0`` read [plausibility bound, not a law]: the model's cylinder between
two end caps stops describing a braid much shorter than it is wide."""
MIN_BRAID_ANGLE_DEG = 5.0
"""[deg] the smallest relaxed braid angle read. Below it the fully contracted diameter
``D0 / sin(theta0)`` passes 11 D0, which no tube stretches to, and the force per pressure
grows as ``1 / sin^2(theta0)`` without a bound: no equilibrium the model finds is a muscle."""


@dataclass(frozen=True)
class Spec:
    """One key of a table: ``unit`` is the SI unit it converts to (``""`` dimensionless,
    ``None`` for text, choices and flags); ``minimum`` with ``strict`` bounds it below. Lists
    and flags are read by :meth:`_Table.numbers` and :meth:`_Table.flag`."""

    unit: str | None
    example: str
    minimum: float | None = None
    strict: bool = False
    choices: tuple[str, ...] = ()
    maximum: float | None = None
    integer: bool = False


def _spec_of(declaration: Declaration) -> Spec:
    return Spec(
        declaration.unit,
        declaration.example,
        declaration.minimum,
        declaration.strict,
        maximum=declaration.maximum,
        integer=declaration.integer,
    )


def _schema() -> tuple[
    dict[str, dict[str, Spec]], dict[tuple[str, str], tuple[str, ...]], dict[tuple[str, str], tuple[str, ...]]
]:
    """The preset schema, generated from the parameter declarations (:mod:`famsim.params`):
    every TOML key with its unit and bounds, and for each model choice the keys it needs and
    the keys it also accepts."""
    schema: dict[str, dict[str, Spec]] = {
        "preset": {
            "name": Spec(None, '"my-muscle"'),
            "description": Spec(None, '"what this actuator is"'),
            "base": Spec(None, '"festo-dmsp-20"'),  # inheritance: merged by resolve_base before validation
        }
    }
    required: dict[tuple[str, str], tuple[str, ...]] = {}
    optional: dict[tuple[str, str], tuple[str, ...]] = {}
    for cls in (
        BraidGeometry,
        PlantParameters,
        EndParameters,
        LoadParameters,
        TubeParameters,
        FrictionParameters,
        BraidParameters,
        FluidParameters,
        ValveParameters,
        MullinsParameters,
    ):
        entries = [entry for entry in declared_fields(cls) if entry.declaration.in_toml]
        if not entries:
            continue
        selector = next((entry for entry in entries if entry.declaration.selector), None)
        for entry in entries:
            table = entry.declaration.table or TABLES[cls]
            spec = _spec_of(entry.declaration)
            if isinstance(entry.annotation, type) and issubclass(entry.annotation, IntEnum):
                spec = dataclasses.replace(spec, choices=tuple(enum_choices(entry.annotation)))
            schema.setdefault(table, {})[entry.key] = spec
            for alias in entry.declaration.aliases:
                schema[table][alias] = spec
        if selector is None:
            continue
        table = TABLES[cls]
        for choice in enum_choices(selector.annotation):
            needs = tuple(
                entry.key
                for entry in entries
                if entry is not selector
                and (entry.declaration.needed_by == ALL or choice in entry.declaration.needed_by)
            )
            accepts = tuple(
                entry.key
                for entry in entries
                if entry is not selector
                and entry.key not in needs
                and (entry.declaration.allowed_by == ALL or choice in entry.declaration.allowed_by)
            )
            required[(table, choice)] = needs
            optional[(table, choice)] = accepts
    return schema, required, optional


SCHEMA, REQUIRED_BY_CHOICE, OPTIONAL_BY_CHOICE = _schema()
"""Generated from the declarations; see :func:`_schema`."""
VALVES_FOR_FLUID = {"pneumatic": ("linear", "orifice"), "hydraulic": ("servo",)}
REQUIRED_TABLES = ("geometry", "load", "tube", "fluid", "valve")


@lru_cache(maxsize=1)
def _units() -> Any:
    import pint

    # offset units ("20 degC") convert to their base unit instead of being refused
    return pint.UnitRegistry(autoconvert_offset_to_baseunit=True)


def _suggest(word: str, known: list[str]) -> str:
    close = difflib.get_close_matches(word, known, n=1)
    return f"did you mean `{close[0]}`? " if close else ""


def _dimension_name(unit: str) -> str:
    return {
        "m": "a length",
        "m^2": "an area",
        "m^3": "a volume",
        "kg": "a mass",
        "Pa": "a pressure",
        "rad": "an angle",
        "s": "a time",
        "N": "a force",
        "V": "a voltage",
        "K": "a temperature",
        "N/m": "a stiffness",
        "N*s/m": "a damping coefficient",
        "m/s": "a velocity",
        "kg/(s*V)": "a mass flow per volt",
        "kg/m^3": "a density",
        "J/(kg*K)": "a specific gas constant",
        "s/m": "a friction coefficient in s/m",
    }.get(unit, unit)


def to_si(value: Any, unit: str, where: str, example: str) -> float:
    """Convert ``value`` (a unit string, or a plain number for dimensionless fields) to SI."""
    if isinstance(value, bool):
        raise ConfigError(f"`{where}`: {value!r} is a flag; give a value such as {example}")
    if isinstance(value, (int, float)):
        if unit == "":
            if not math.isfinite(value):
                raise ConfigError(f"`{where}`: {value!r} is not finite; give a finite value, e.g. {example}")
            return float(value)
        raise ConfigError(
            f"`{where}`: {value!r} has no unit; write it as a string with its unit, e.g. {example}"
        )
    if not isinstance(value, str):
        raise ConfigError(f"`{where}`: {value!r} is not a quantity; write e.g. {example}")
    known = _CONVERTED.get((value, unit))
    if known is not None:
        return known
    registry = _units()
    if len(value) > MAX_QUANTITY_LENGTH:
        raise ConfigError(
            f"`{where}`: a quantity of {len(value)} characters is not one; write e.g. {example}"
        )
    try:
        quantity = registry.Quantity(value.strip())
        if not isinstance(quantity, registry.Quantity):  # "" parses as a plain number
            raise ValueError(value)
    except Exception:
        raise ConfigError(
            f"`{where}`: cannot read {value!r} as a quantity with a unit; write e.g. {example}"
        ) from None
    if unit == "rad" and "radian" not in str(registry.get_root_units(quantity.units)[1]):
        # pint counts an angle as dimensionless: "25 %" would be 0.25 rad and "0.4" 0.4 rad
        raise ConfigError(f"`{where}`: {value!r} is not an angle; give it in deg or rad, e.g. {example}")
    try:
        converted = quantity.to(unit if unit else "dimensionless")
    except Exception:
        wanted = "a plain number" if unit == "" else _dimension_name(unit)
        raise ConfigError(
            f"`{where}`: {value!r} is not {wanted}; give it in {unit or 'no unit'} or a compatible unit, e.g. {example}"
        ) from None
    magnitude = float(converted.magnitude)
    if not math.isfinite(magnitude):
        raise ConfigError(f"`{where}`: {value!r} is not finite; give a finite value, e.g. {example}")
    if len(_CONVERTED) >= MAX_CONVERTED:
        _CONVERTED.clear()
    _CONVERTED[(value, unit)] = magnitude
    return magnitude


_CONVERTED: dict[tuple[str, str], float] = {}
"""``(quantity text, SI unit) -> value`` of every conversion :func:`to_si` made in this
process: pint's own answer to the same question, kept (parsing a quantity costs pint about
0.15 ms, and a reproduction reads the same few dozen quantities of the presets and
experiment files hundreds of times). Only successes are kept; a text that fails is read
again, and its error written with its own field's name."""
MAX_CONVERTED = 4096
"""Conversions kept at most (the memory is emptied when full)."""


class _Table:
    """Read access to one TOML table that records what was used and reports errors by path."""

    def __init__(self, data: dict[str, Any], name: str) -> None:
        self.data = data
        self.name = name

    def has(self, key: str) -> bool:
        return key in self.data

    def _spec(self, key: str) -> Spec:
        return SCHEMA[self.name][key]

    def number(self, key: str, unit: str | None = None) -> float:
        spec = self._spec(key)
        where = f"{self.name}.{key}"
        if key not in self.data:
            raise ConfigError(f"`{where}` is missing; add it, e.g. {key} = {spec.example}")
        value = to_si(self.data[key], spec.unit if unit is None else unit, where, spec.example)
        if spec.minimum is not None:
            bad = value <= spec.minimum if spec.strict else value < spec.minimum
            if bad:
                bound = "greater than" if spec.strict else "at least"
                raise ConfigError(
                    f"`{where}` ({self.data[key]!r}) must be {bound} {spec.minimum:g}; correct it"
                )
        if spec.maximum is not None and value > spec.maximum:
            raise ConfigError(f"`{where}` ({self.data[key]!r}) must be at most {spec.maximum:g}; correct it")
        if spec.integer and value != int(value):
            raise ConfigError(f"`{where}` ({self.data[key]!r}) must be a whole number; correct it")
        return value

    def optional(self, key: str, default: float, unit: str | None = None) -> float:
        return self.number(key, unit) if key in self.data else default

    def numbers(self, key: str) -> tuple[float, ...]:
        spec = self._spec(key)
        where = f"{self.name}.{key}"
        values = self.data.get(key, [])
        if not isinstance(values, list):
            raise ConfigError(f"`{where}` must be a list, e.g. {key} = {spec.example}")
        return tuple(to_si(v, spec.unit or "", f"{where}[{i}]", spec.example) for i, v in enumerate(values))

    def choice(self, key: str) -> str:
        spec = self._spec(key)
        where = f"{self.name}.{key}"
        if key not in self.data:
            raise ConfigError(f"`{where}` is missing; add it, one of: {', '.join(spec.choices)}")
        value = self.data[key]
        if not isinstance(value, str) or value not in spec.choices:
            hint = _suggest(str(value), list(spec.choices))
            raise ConfigError(
                f"`{where}` ({value!r}) is not one of {', '.join(spec.choices)}; {hint}choose one"
            )
        return value

    def flag(self, key: str) -> bool:
        value = self.data.get(key, False)
        if not isinstance(value, bool):
            raise ConfigError(f"`{self.name}.{key}` ({value!r}) must be true or false")
        return value

    def text(self, key: str, default: str) -> str:
        value = self.data.get(key, default)
        if not isinstance(value, str):
            raise ConfigError(f"`{self.name}.{key}` ({value!r}) must be a string")
        return value


def _check_keys(document: dict[str, Any]) -> None:
    """Unknown tables and keys, and keys the chosen model does not use, are errors."""
    for table, content in document.items():
        if table not in SCHEMA:
            raise ConfigError(
                f"`{table}` is not a known table; {_suggest(table, list(SCHEMA))}"
                f"known tables: {', '.join(SCHEMA)}"
            )
        if not isinstance(content, dict):
            raise ConfigError(f"`{table}` must be a table ([{table}])")
        for key in content:
            if key not in SCHEMA[table]:
                raise ConfigError(
                    f"`{table}.{key}` is not a known key; {_suggest(key, list(SCHEMA[table]))}"
                    f"known keys: {', '.join(SCHEMA[table])}"
                )
    for table in REQUIRED_TABLES:
        if table not in document:
            raise ConfigError(f"the [{table}] table is missing; add it (see the presets for an example)")
    for table, selector in (("tube", "model"), ("friction", "model"), ("fluid", "kind"), ("valve", "model")):
        content = document.get(table, {})
        chosen = content.get(selector, "none" if table == "friction" else None)
        if not isinstance(chosen, str) or (table, chosen) not in REQUIRED_BY_CHOICE:
            continue  # the choice itself is reported when it is read
        allowed = set(REQUIRED_BY_CHOICE[(table, chosen)]) | set(OPTIONAL_BY_CHOICE.get((table, chosen), ()))
        for key in content:
            if key != selector and key not in allowed:
                raise ConfigError(
                    f"`{table}.{key}` is not used by the {chosen} {selector}; remove it "
                    f"(the {chosen} {selector} takes: {', '.join(sorted(allowed)) or 'nothing more'})"
                )
        for key in REQUIRED_BY_CHOICE[(table, chosen)]:
            if key not in content:
                spec = SCHEMA[table][key]
                raise ConfigError(
                    f"`{table}.{key}` is missing; the {chosen} {selector} needs it, "
                    f"e.g. {key} = {spec.example}"
                )


def _geometry(table: _Table) -> BraidGeometry:
    length = table.number("relaxed_length")
    diameter = table.number("relaxed_diameter")
    if table.has("braid_angle") == table.has("braid_length"):
        raise ConfigError(
            "give exactly one of `geometry.braid_angle` and `geometry.braid_length` "
            "(the other follows from `relaxed_length`)"
        )
    if table.has("braid_length"):
        braid = table.number("braid_length")
        if length >= braid:
            raise ConfigError(
                f"`geometry.relaxed_length` ({table.data['relaxed_length']}) must be shorter than the braid length "
                f"`geometry.braid_length` ({table.data['braid_length']}); lengthen the braid or shorten the muscle"
            )
        geometry = BraidGeometry.from_braid_length(length, diameter, braid)
    else:
        angle = table.number("braid_angle")
        if angle >= math.pi / 2:
            raise ConfigError(f"`geometry.braid_angle` ({table.data['braid_angle']}) must be below 90 deg")
        geometry = BraidGeometry.from_angle(length, diameter, angle)
    if diameter > MAX_DIAMETER_RATIO * length:
        raise ConfigError(
            f"`geometry.relaxed_diameter` ({table.data['relaxed_diameter']}) must be at most "
            f"{MAX_DIAMETER_RATIO:g} x `geometry.relaxed_length` ({table.data['relaxed_length']}): the model "
            f"is of a braided tube longer than about half its width (the presets have L0 of 5 to 19 D0); "
            f"check the units"
        )
    if math.degrees(geometry.relaxed_braid_angle) < MIN_BRAID_ANGLE_DEG:
        given = (
            f"`geometry.braid_angle` ({table.data['braid_angle']})"
            if table.has("braid_angle")
            else f"the braid angle from `geometry.braid_length` ({table.data['braid_length']}), "
            f"{math.degrees(geometry.relaxed_braid_angle):.3g} deg,"
        )
        raise ConfigError(
            f"{given} must be at least {MIN_BRAID_ANGLE_DEG:g} deg: a flatter braid would have to widen "
            f"past {1 / math.sin(math.radians(MIN_BRAID_ANGLE_DEG)):.0f} D0 to contract; muscles are "
            f"braided at 15 to 35 deg"
        )
    if geometry.relaxed_braid_angle >= NEUTRAL_BRAID_ANGLE:
        raise ConfigError(
            f"the relaxed braid angle ({math.degrees(geometry.relaxed_braid_angle):.2f} deg) must be below "
            f"54.74 deg, where the muscle stops pulling; use a smaller `geometry.braid_angle` or a braid "
            f"length below {length * math.sqrt(3):.4g} m (sqrt(3) L0)"
        )
    return geometry


def parse_plant(document: dict[str, Any], source: str = "<document>") -> PlantParameters:
    """Validate a TOML document (already parsed) and return the plant's parameters in SI."""
    try:
        return _parse(document)
    except ConfigError as error:
        raise ConfigError(f"{source}: {error}") from None


def _read(cls: type, table: _Table, skip: tuple[str, ...] = (), units: dict[str, str] | None = None) -> dict:
    """The declared TOML fields of ``cls`` from ``table``, in SI, by attribute: the generic
    half of the reader (units, bounds, choices, flags, lists and defaults all come from the
    declarations). Fields the table does not give keep their declared defaults."""
    values: dict[str, Any] = {}
    for entry in _declared(cls):
        declaration = entry.declaration
        if (
            not declaration.in_toml
            or entry.attribute in skip
            or (declaration.table or TABLES[cls]) != table.name
        ):
            continue
        key = entry.key
        present = [name for name in (key, *declaration.aliases) if table.has(name)]
        annotation = entry.annotation
        if isinstance(annotation, type) and issubclass(annotation, IntEnum):
            if present or declaration.needed_by == ALL:
                values[entry.attribute] = enum_choices(annotation)[table.choice(key)]
        elif annotation is bool:
            values[entry.attribute] = table.flag(key)
        elif annotation == tuple[float, ...]:
            values[entry.attribute] = table.numbers(key)
        elif present:
            values[entry.attribute] = table.number(present[0], (units or {}).get(entry.attribute))
        elif declaration.needed_by == ALL and cls not in _SELECTOR_CLASSES:
            table.number(key)  # reports the missing key
    return values


@cache
def _declared(cls: type) -> tuple:
    """:func:`famsim.fields.declared_fields` of ``cls``, resolved once a process (resolving
    the type hints was most of reading a preset once its quantities are known)."""
    return tuple(declared_fields(cls))


_SELECTOR_CLASSES = (TubeParameters, FrictionParameters, FluidParameters, ValveParameters)


def _parse(document: dict[str, Any]) -> PlantParameters:
    _check_keys(document)
    tables = {name: _Table(document.get(name, {}), name) for name in SCHEMA}
    preset, geo, tube, fric, braid, fluid, valve = (
        tables[k] for k in ("preset", "geometry", "tube", "friction", "braid", "fluid", "valve")
    )
    geometry = _geometry(geo)
    top = _read(PlantParameters, geo)  # dead_volume, contraction_stop
    if top.get("contraction_stop", 0.0) >= geometry.contraction_limit:
        raise ConfigError(
            f"`geometry.contraction_stop` ({geo.data['contraction_stop']}) must be below the braid's "
            f"contraction limit ({geometry.contraction_limit * 1e3:.4g} mm); lower it, or 0 for none"
        )

    tube_parameters = TubeParameters(**_read(TubeParameters, tube))
    tube_model = tube.choice("model")
    if tube_model != "linear" and tube_parameters.c1 + tube_parameters.c2 <= 0.0:
        raise ConfigError("`tube.c1` + `tube.c2` must be positive: the tube needs some stiffness")
    if tube_model != "linear" and tube_parameters.wall_thickness >= geometry.relaxed_diameter / 2:
        raise ConfigError(
            f"`tube.wall_thickness` ({tube.data['wall_thickness']}) must be less than half of "
            f"`geometry.relaxed_diameter` ({geo.data['relaxed_diameter']})"
        )

    friction_model = fric.choice("model") if fric.has("model") else "none"
    # the coefficient's unit is the model's: s/m in the seed's viscous form, none in Coulomb's
    friction = FrictionParameters(
        **_read(
            FrictionParameters,
            fric,
            units={"coefficient": {"seed": "s/m", "coulomb": "", "none": ""}[friction_model]},
        )
    )

    deformation = braid.flag("deformation")
    if deformation:
        for key in ("fiber_count", "fiber_area", "fiber_modulus"):
            braid.number(key)
    elif any(braid.has(k) for k in ("fiber_count", "fiber_area", "fiber_modulus")):
        raise ConfigError(
            "`braid` fibre properties are given but `braid.deformation` is false; "
            "set deformation = true or remove them"
        )
    braid_parameters = BraidParameters(**_read(BraidParameters, braid))

    kind = fluid.choice("kind")
    fluid_parameters = FluidParameters(**_read(FluidParameters, fluid))
    if fluid_parameters.air_fraction >= 1.0:
        raise ConfigError(
            f"`fluid.air_fraction` ({fluid.data['air_fraction']}) is a volume fraction below 1; "
            f"typical entrained air is 0.001 to 0.01"
        )
    if fluid_parameters.rated_pressure > fluid_parameters.supply_pressure:
        raise ConfigError(
            f"`fluid.rated_pressure` ({fluid.data['rated_pressure']}) must not exceed "
            f"`fluid.supply_pressure` ({fluid.data['supply_pressure']}); lower it or raise the supply"
        )
    if kind == "hydraulic" and fluid_parameters.tank_pressure >= fluid_parameters.supply_pressure:
        raise ConfigError(
            f"`fluid.tank_pressure` ({fluid.data['tank_pressure']}) must be below "
            f"`fluid.supply_pressure` ({fluid.data['supply_pressure']}); lower the tank pressure"
        )

    valve_model = valve.choice("model")
    if valve_model not in VALVES_FOR_FLUID[kind]:
        raise ConfigError(
            f"`valve.model` ({valve_model!r}) does not fit a {kind} chamber; "
            f"use {' or '.join(repr(v) for v in VALVES_FOR_FLUID[kind])}"
        )
    valve_parameters = ValveParameters(**_read(ValveParameters, valve))

    load = tables["load"]
    load_parameters = LoadParameters(**_read(LoadParameters, load))
    times, tensions = load_parameters.disturbance_times, load_parameters.disturbance_tensions
    if len(times) != len(tensions):
        raise ConfigError(
            f"`load.disturbance_times` has {len(times)} entries but `load.disturbance_tensions` "
            f"has {len(tensions)}; give one tension per time"
        )
    for index, (before, after) in enumerate(zip(times, times[1:])):
        if after <= before:
            raw = load.data["disturbance_times"]
            raise ConfigError(
                f"`load.disturbance_times` must increase strictly, but entry {index + 1} "
                f"({raw[index + 1]!r}) does not follow entry {index} ({raw[index]!r}); sort them"
            )
    if len(times) > MAX_DISTURBANCE_POINTS:
        raise ConfigError(
            f"`load.disturbance_times` has {len(times)} points; at most {MAX_DISTURBANCE_POINTS} "
            f"are supported; resample the disturbance more coarsely"
        )
    return PlantParameters(
        name=preset.text("name", "unnamed"),
        description=preset.text("description", ""),
        geometry=geometry,
        tube=tube_parameters,
        friction=friction,
        braid=braid_parameters,
        fluid=fluid_parameters,
        valve=valve_parameters,
        load=load_parameters,
        mullins=_mullins(tables["mullins"], tube_model, geometry),
        ends=_ends(geo, tube_model),
        **top,
    )


def _ends(table: _Table, tube_model: str) -> EndParameters:
    """``geometry.end_model`` and ``geometry.end_factor`` (famsim.muscle.end_effects)."""
    from famsim.muscle.end_effects import EndModel

    ends = EndParameters(**_read(EndParameters, table))
    model = ends.model
    if table.has("end_factor") and model != EndModel.TONDU_LOPEZ:
        raise ConfigError(
            "`geometry.end_factor` is Tondu & Lopez's correction factor; set "
            '`geometry.end_model` = "tondu-lopez" or remove it'
        )
    if model == EndModel.TONDU_LOPEZ and not table.has("end_factor"):
        raise ConfigError(
            "`geometry.end_factor` is missing; the tondu-lopez end model needs it, e.g. end_factor = 1.2"
        )
    for key in ("end_deficit", "end_decay"):
        if table.has(key) and model != EndModel.END_REGION:
            raise ConfigError(
                f'`geometry.{key}` belongs to the end region; set `geometry.end_model` = "end-region" or remove it'
            )
    if model == EndModel.CHOU_HANNAFORD and tube_model == "linear":
        raise ConfigError(
            "the chou-hannaford end model uses `tube.wall_thickness`; use `tube.model` = "
            '"mooney-rivlin" or "piecewise", or another `geometry.end_model`'
        )
    return ends


def _mullins(table: _Table, tube_model: str, geometry: BraidGeometry) -> MullinsParameters:
    """The optional [mullins] table: Ogden-Roxburgh r, m, beta and the prior loading."""
    if not table.data:
        return MullinsParameters()
    if tube_model == "linear":
        raise ConfigError(
            "the [mullins] table softens a Mooney-Rivlin tube; use `tube.model` = "
            '"mooney-rivlin" or "piecewise", or remove [mullins]'
        )
    prior = table.optional("prior_contraction", 0.0)
    if prior >= geometry.contraction_limit:
        raise ConfigError(
            f"`mullins.prior_contraction` ({table.data['prior_contraction']}) must be below the "
            f"braid's contraction limit ({geometry.contraction_limit * 1e3:.4g} mm); lower it"
        )
    return MullinsParameters(**_read(MullinsParameters, table))


def preset_names() -> list[str]:
    """Names of the built-in presets."""
    folder = resources.files("famsim") / "presets"
    return sorted(item.name[:-5] for item in folder.iterdir() if item.name.endswith(".toml"))


def load_plant(preset_or_path: str | Path) -> PlantParameters:
    """A built-in preset by name, or a TOML file by path, validated and in SI units."""
    document, source = read_document(preset_or_path)
    parameters = parse_plant(document, source)
    if parameters.name == "unnamed":
        path = Path(str(preset_or_path))
        parameters = parameters.replace(name=path.stem if source == str(path) else str(preset_or_path))
    return parameters


def read_document(preset_or_path: str | Path, _seen: tuple[str, ...] = ()) -> tuple[dict[str, Any], str]:
    """The parsed, not yet validated TOML of a preset or file, and where it came from."""
    from famsim.files import exists, path_problem

    text_name = str(preset_or_path)
    path = Path(text_name)
    problem = path_problem(text_name) if text_name not in preset_names() else None
    if problem:
        raise ConfigError(
            f"{text_name[:60]!r}...: the path {problem}; give a preset name or the path of a TOML file"
        )
    if text_name in preset_names():
        source = f"preset {text_name}"
        text = (resources.files("famsim") / "presets" / f"{text_name}.toml").read_text(encoding="utf-8")
    elif path.suffix == ".toml" or exists(path):
        if not path.is_file():
            raise ConfigError(
                f"{text_name}: no such file; give a preset name ({', '.join(preset_names())}) "
                f"or the path of a TOML file"
            )
        source = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as error:
            raise ConfigError(
                f"{source}: not a UTF-8 text file ({error.reason} at byte {error.start}); "
                f"save it as UTF-8 TOML"
            ) from None
        except OSError as error:
            raise ConfigError(f"{source}: cannot be read ({error.strerror})") from None
    else:
        hint = _suggest(text_name, preset_names())
        raise ConfigError(
            f"{text_name!r} is neither a preset nor a file; {hint}presets: {', '.join(preset_names())}"
        )
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{source}: not valid TOML ({error})") from None
    folder = path.parent if source == str(path) else None
    return resolve_base(document, source, folder, _seen), source


def resolve_base(
    document: dict[str, Any], source: str, folder: Path | None = None, _seen: tuple[str, ...] = ()
) -> dict[str, Any]:
    """Preset inheritance: a document whose ``[preset] base`` names a preset (or a TOML file,
    relative to ``folder``) is that base's document with this one's keys laid over it, table
    by table, key by key; ``base`` itself is dropped. Runs before validation, so the merged
    document is checked as a whole. A base may have a base; a cycle is an error."""
    base = document.get("preset", {}).get("base") if isinstance(document.get("preset"), dict) else None
    if base is None:
        return document
    if not isinstance(base, str) or not base.strip():
        raise ConfigError(
            f"{source}: `preset.base` ({base!r}) must be a preset name or the path of a TOML file"
        )
    reference = base.strip()
    if folder is not None and reference.endswith(".toml") and not Path(reference).is_absolute():
        reference = str(folder / reference)
    if reference in _seen or source in _seen:
        raise ConfigError(f"{source}: `preset.base` ({base!r}) leads back to itself; break the cycle")
    try:
        parent, _ = read_document(reference, _seen + (source,))
    except ConfigError as error:
        raise ConfigError(f"{source}: `preset.base`: {error}") from None
    merged = {
        table: dict(content) if isinstance(content, dict) else content for table, content in parent.items()
    }
    for table, content in document.items():
        if isinstance(content, dict) and isinstance(merged.get(table), dict):
            merged[table].update(content)
        else:
            merged[table] = content
    merged["preset"].pop("base", None)
    if "name" not in document.get("preset", {}):
        merged["preset"].pop("name", None)  # the file's own name (its stem), not the base's
    return merged


def document_to_toml(document: dict[str, Any], header: str = "") -> str:
    """TOML text of a preset document (tables of strings, numbers, flags and lists), the
    form :func:`read_document` reads; ``header`` lines become ``#`` comments on top."""
    import json

    def value(item: Any) -> str:
        if isinstance(item, bool):
            return "true" if item else "false"
        if isinstance(item, (int, float)):
            return (
                repr(item)
                if not isinstance(item, float) or math.isfinite(item)
                else ("nan" if item != item else ("inf" if item > 0 else "-inf"))
            )
        if isinstance(item, str):
            return json.dumps(item, ensure_ascii=False)
        if isinstance(item, list):
            return "[" + ", ".join(value(v) for v in item) + "]"
        raise TypeError(f"cannot write {type(item).__name__} to a preset file")

    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    for table, content in document.items():
        lines += [f"[{table}]"] + [f"{key} = {value(item)}" for key, item in content.items()] + [""]
    return "\n".join(lines)


def check_plant(plant: PlantParameters, where: str = "the plant") -> None:
    """The checks across fields that :func:`parse_plant` makes on a file, made on SI values
    (a sweep's drawn or gridded stand, before any run): a ConfigError naming the field.
    The per-field bounds of the declarations are checked where a value is read."""
    from famsim.params import FluidKind, StiffnessModel

    tube, geometry, fluid = plant.tube, plant.geometry, plant.fluid
    if tube.model != StiffnessModel.LINEAR:
        if tube.c1 + tube.c2 <= 0.0:
            raise ConfigError(
                f"{where}: `tube.c1` + `tube.c2` must be positive: the tube needs some stiffness"
            )
        if tube.wall_thickness >= geometry.relaxed_diameter / 2:
            raise ConfigError(
                f"{where}: `tube.wall_thickness` ({tube.wall_thickness * 1e3:g} mm) must be less than half of "
                f"`geometry.relaxed_diameter` ({geometry.relaxed_diameter * 1e3:g} mm)"
            )
    if fluid.air_fraction >= 1.0:
        raise ConfigError(
            f"{where}: `fluid.air_fraction` ({fluid.air_fraction:g}) is a volume fraction below 1"
        )
    if fluid.rated_pressure > fluid.supply_pressure:
        raise ConfigError(
            f"{where}: `fluid.rated_pressure` ({fluid.rated_pressure / 1e3:g} kPa) must not exceed "
            f"`fluid.supply_pressure` ({fluid.supply_pressure / 1e3:g} kPa)"
        )
    if fluid.kind == FluidKind.HYDRAULIC and fluid.tank_pressure >= fluid.supply_pressure:
        raise ConfigError(
            f"{where}: `fluid.tank_pressure` ({fluid.tank_pressure / 1e3:g} kPa) must be below "
            f"`fluid.supply_pressure` ({fluid.supply_pressure / 1e3:g} kPa)"
        )
    if plant.contraction_stop >= geometry.contraction_limit:
        raise ConfigError(
            f"{where}: `geometry.contraction_stop` ({plant.contraction_stop * 1e3:g} mm) must be below the "
            f"braid's contraction limit ({geometry.contraction_limit * 1e3:.4g} mm)"
        )
    if plant.mullins.enabled and plant.mullins.prior_contraction >= geometry.contraction_limit:
        raise ConfigError(
            f"{where}: `mullins.prior_contraction` ({plant.mullins.prior_contraction * 1e3:g} mm) must be "
            f"below the braid's contraction limit ({geometry.contraction_limit * 1e3:.4g} mm)"
        )
