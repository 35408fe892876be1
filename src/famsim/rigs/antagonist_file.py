"""Rig files of the antagonistic joint: TOML with unit strings, validated into a
:class:`famsim.rigs.antagonist.JointRig` once.

A rig file has three tables::

    [rig]      name, description, kind = "antagonist"
    [muscles]  flexor, extensor: preset names or TOML paths (relative to the rig file)
    [joint]    the fields of JOINT_FIELDS below, each with its unit

Every error names the field, the value and the fix, as famsim's other files do. Built-in
rigs live in ``famsim/rigs/data``; ``famsim presets`` lists them after the muscles.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

from famsim.config import ConfigError, _suggest, load_plant, preset_names, to_si
from famsim.fields import declared_fields
from famsim.rigs.antagonist import JointRig


class JointField(NamedTuple):
    """One ``[joint]`` key: SI unit, example, lower bound (strict or not), description."""

    unit: str
    example: str
    minimum: float | None
    strict: bool
    description: str


JOINT_FIELDS: dict[str, JointField] = {
    entry.key: JointField(
        entry.declaration.unit or "",
        entry.declaration.example,
        entry.declaration.minimum,
        entry.declaration.strict,
        entry.declaration.description,
    )
    for entry in declared_fields(JointRig)
    if entry.declaration.in_toml
}
"""The ``[joint]`` keys, from :class:`famsim.rigs.antagonist.JointRig`'s declarations."""

RIG_KEYS = ("name", "description", "kind")
MUSCLE_KEYS = ("flexor", "extensor")


def rig_folder() -> Path:
    return Path(str(resources.files("famsim") / "rigs" / "data"))


def rig_names() -> list[str]:
    """Names of the built-in rigs."""
    return sorted(path.stem for path in rig_folder().glob("*.toml"))


def is_rig(name_or_path: str | Path) -> bool:
    """True for a built-in rig's name or a TOML file with a ``[rig]`` table."""
    text = str(name_or_path)
    if text in rig_names():
        return True
    path = Path(text)
    if path.suffix == ".toml" and path.is_file():
        try:
            return "rig" in tomllib.loads(path.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError, OSError):
            return False
    return False


def _number(table: dict, key: str) -> float:
    spec = JOINT_FIELDS[key]
    where = f"joint.{key}"
    if key not in table:
        raise ConfigError(f"`{where}` is missing; add it ({spec.description}), e.g. {key} = {spec.example}")
    value = to_si(table[key], spec.unit, where, spec.example)
    if spec.minimum is not None and (value <= spec.minimum if spec.strict else value < spec.minimum):
        bound = "greater than" if spec.strict else "at least"
        raise ConfigError(f"`{where}` ({table[key]!r}) must be {bound} {spec.minimum:g}; correct it")
    return value


def _muscle(table: dict, key: str, folder: Path | None):
    where = f"muscles.{key}"
    if key not in table:
        raise ConfigError(f'`{where}` is missing; name a muscle preset, e.g. {key} = "pam-23mm-full"')
    reference = table[key]
    if not isinstance(reference, str):
        raise ConfigError(f"`{where}` ({reference!r}) must be a preset name or a TOML path in quotes")
    if reference in preset_names():
        return reference, load_plant(reference)
    path = Path(reference)
    if folder is not None and not path.is_absolute():
        path = folder / path
    if path.suffix != ".toml" or not path.is_file():
        raise ConfigError(
            f"`{where}` ({reference!r}) is neither a muscle preset nor a TOML file; "
            f"{_suggest(reference, preset_names())}presets: {', '.join(preset_names())}"
        )
    return reference, load_plant(path)


def parse_rig(document: dict[str, Any], source: str = "<document>", folder: Path | None = None) -> JointRig:
    """Validate a parsed rig document into a :class:`JointRig` (SI)."""
    try:
        return _parse(document, folder)
    except ConfigError as error:
        raise ConfigError(f"{source}: {error}") from None


def _check_keys(document: dict[str, Any]) -> None:
    known = {"rig": RIG_KEYS, "muscles": MUSCLE_KEYS, "joint": tuple(JOINT_FIELDS)}
    for table, content in document.items():
        if table not in known:
            raise ConfigError(
                f"`{table}` is not a table of a rig file; {_suggest(table, list(known))}"
                f"tables: {', '.join(known)}"
            )
        if not isinstance(content, dict):
            raise ConfigError(f"`{table}` must be a table ([{table}])")
        for key in content:
            if key not in known[table]:
                raise ConfigError(
                    f"`{table}.{key}` is not a known key; {_suggest(key, list(known[table]))}"
                    f"known keys: {', '.join(known[table])}"
                )
    for table in known:
        if table not in document:
            raise ConfigError(
                f"the [{table}] table is missing; add it (see the built-in rigs, e.g. joint-pam-23mm)"
            )


def _parse(document: dict[str, Any], folder: Path | None) -> JointRig:
    _check_keys(document)
    rig, muscles, joint = document["rig"], document["muscles"], document["joint"]
    kind = rig.get("kind", "antagonist")
    if kind != "antagonist":
        raise ConfigError(f'`rig.kind` ({kind!r}) is not a rig famsim knows; use "antagonist"')
    for key in ("name", "description"):
        if key in rig and not isinstance(rig[key], str):
            raise ConfigError(f"`rig.{key}` ({rig[key]!r}) must be a string")
    flexor_name, flexor = _muscle(muscles, "flexor", folder)
    extensor_name, extensor = _muscle(muscles, "extensor", folder)
    values = {key: _number(joint, key) for key in JOINT_FIELDS}
    if values["angle_min"] >= values["angle_max"]:
        raise ConfigError(
            f"`joint.angle_min` ({joint['angle_min']!r}) must be below `joint.angle_max` "
            f"({joint['angle_max']!r}); swap or correct them"
        )
    _check_strokes(values, joint, flexor, extensor)
    return JointRig(
        name=rig.get("name", "unnamed"),
        description=rig.get("description", ""),
        flexor_name=flexor_name,
        extensor_name=extensor_name,
        flexor=flexor,
        extensor=extensor,
        **values,
    )


def muscle_stroke(muscle) -> float:  # noqa: ANN001 - PlantParameters
    """A muscle's stroke [m]: its free contraction at the rated pressure. Past it the muscle
    pulls at no pressure, so a joint that needs more contraction goes slack there."""
    from famsim.quasistatic import max_stroke

    return max_stroke(muscle, muscle.fluid.rated_pressure)


def _check_strokes(values: dict[str, float], joint: dict, flexor, extensor) -> None:  # noqa: ANN001
    """Pre-contractions inside the strokes, and the joint range inside them at this pulley."""
    r, low, high = values["pulley_radius"], values["angle_min"], values["angle_max"]
    for name, muscle, sign in (("flexor", flexor, 1.0), ("extensor", extensor, -1.0)):
        key = f"{name}_precontraction"
        stroke = muscle_stroke(muscle)
        x0 = values[key]
        if not 0.0 < x0 < stroke:
            raise ConfigError(
                f"`joint.{key}` ({joint[key]!r}) is outside the {name}'s stroke (0 to "
                f"{stroke * 1e3:.4g} mm at its rated pressure); choose a pre-contraction inside it"
            )
        # the contraction x0 + sign r theta must stay in [0, stroke] over [angle_min, angle_max]
        most = x0 + r * max(sign * low, sign * high)
        least = x0 + r * min(sign * low, sign * high)
        if most > stroke or least < 0.0:
            reach = max(abs(low), abs(high))
            largest = min(
                (stroke - x0) / max(sign * low, sign * high, 1e-300),
                x0 / max(-sign * low, -sign * high, 1e-300),
            )
            raise ConfigError(
                f"`joint.pulley_radius` ({joint['pulley_radius']!r}): over the joint range "
                f"{math.degrees(low):.4g} to {math.degrees(high):.4g} deg the {name}'s contraction would run from "
                f"{least * 1e3:.4g} to {most * 1e3:.4g} mm, outside its stroke (0 to {stroke * 1e3:.4g} mm); use a "
                f"pulley radius of at most {largest * 1e3:.4g} mm, a narrower range than +-{math.degrees(reach):.4g} "
                f"deg, or another pre-contraction"
            )


def load_rig(name_or_path: str | Path) -> JointRig:
    """A built-in rig by name, or a rig file by path, validated and in SI."""
    text = str(name_or_path)
    if text in rig_names():
        path, source = rig_folder() / f"{text}.toml", f"rig {text}"
    else:
        path, source = Path(text), text
        if not path.is_file():
            raise ConfigError(
                f"{text!r} is neither a built-in rig nor a file; {_suggest(text, rig_names())}"
                f"rigs: {', '.join(rig_names())}"
            )
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{source}: not valid TOML ({error})") from None
    except (UnicodeDecodeError, OSError) as error:
        raise ConfigError(f"{source}: cannot be read ({error})") from None
    rig = parse_rig(document, source, path.parent)
    return rig if rig.name != "unnamed" else rig.replace(name=path.stem)


def show_rig(name_or_path: str | Path, as_json: bool) -> str:
    """What ``famsim show RIG [--json]`` prints: the rig in SI and derived quantities."""
    import json

    from famsim.rigs.antagonist import joint_stiffness, resting_pressures

    rig = load_rig(name_or_path)
    data = rig.to_dict()
    p = rig.parameters()
    stiffness = {}
    for share in (0.25, 0.5):
        total = share * (rig.flexor.fluid.supply_pressure + rig.extensor.fluid.supply_pressure)
        flexor, extensor = resting_pressures(p, 0.0, total)
        stiffness[f"{share:g}"] = joint_stiffness(0.0, flexor, extensor, p)
    data["derived"] = {
        "flexor_stroke": muscle_stroke(rig.flexor),
        "extensor_stroke": muscle_stroke(rig.extensor),
        "joint_stiffness_at_rest_by_supply_share": stiffness,
    }
    if as_json:
        return json.dumps(data, indent=2)
    d = data["derived"]
    lines = [
        f"{rig.name} (antagonist): {rig.description}",
        f"  flexor   {rig.flexor_name:16s} stroke {d['flexor_stroke'] * 1e3:7.3f} mm, "
        f"pre-contraction {rig.flexor_precontraction * 1e3:.3f} mm",
        f"  extensor {rig.extensor_name:16s} stroke {d['extensor_stroke'] * 1e3:7.3f} mm, "
        f"pre-contraction {rig.extensor_precontraction * 1e3:.3f} mm",
        "  [joint]  (SI units)",
    ]
    lines += [
        f"    {key} = {getattr(rig, key)}    # [{spec.unit}] {spec.description}"
        for key, spec in JOINT_FIELDS.items()
    ]
    lines += [
        f"  stiffness at rest, theta = 0, pressure sum {float(share) * 100:g}% of the supplies: "
        f"{value:.4g} N m/rad"
        for share, value in stiffness.items()
    ]
    return "\n".join(lines)
