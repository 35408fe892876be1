"""Parameters declared once: unit, TOML key, bounds and description of every field.

A parameter type is a frozen dataclass whose fields are made by :func:`declared` (a plain
``dataclasses.field`` carrying a :class:`Declaration` in its metadata). Everything else is
generated from those declarations, so that a quantity has one name and one description:

- the TOML reader (:mod:`famsim.config`): known keys, units and dimensions, bounds,
  choices, which keys a model choice needs or allows;
- ``famsim show`` and its ``--json``; the sweep's field names (``plant.tube.c1``); the names
  a fit reports and writes back; the parameter reference in the README
  (:func:`reference_markdown`);
- the **compiled mirror**: a tree of ``typing.NamedTuple`` s with the same field names,
  which numba compiles and the model functions read by name (``p.tube.c1``). Enums become
  their integer codes, flags stay booleans, variable-length tuples become fixed-length
  tuples padded with zeros plus a ``*_count`` field (one compiled type for every preset),
  text is left out, and a class may add derived quantities the inner loop wants
  precomputed (``COMPILED_DERIVED``: property names).

The mirror is a NamedTuple rather than the dataclass itself because numba compiles
NamedTuples (as Gymnasium's functional ``CartPoleParams``) and because a fixed layout gives
one compiled specialization for every preset; it is a value, so passing it through many
small inlined functions costs nothing (a flat array cost reference counting at every call).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass
from enum import Enum, IntEnum
from typing import Any, NamedTuple, get_type_hints

ALL = ("*",)
"""``needed_by`` / ``allowed_by`` value meaning "whatever the table's model choice is"."""


@dataclass(frozen=True)
class Declaration:
    """How one field is written, checked and described.

    Attributes
    ----------
    unit : SI unit the value converts to (``""`` dimensionless); ``None`` for text, choices
        and flags
    example : a value as a user writes it in TOML (``'"150 mm"'``)
    description : one line, for the reference and for error messages
    key : the TOML key and public name; default the attribute's name
    minimum, maximum : bounds in SI; ``strict`` makes the lower bound exclusive
    needed_by : values of the table's selector (its ``model`` or ``kind``) that require the
        key; :data:`ALL` for always; ``()`` for never (an optional key)
    allowed_by : values of the selector that accept the key (besides ``needed_by``);
        :data:`ALL` for any
    selector : the field is the table's model choice (an enum)
    integer : the value must be a whole number (``fiber_count``)
    in_toml : ``False`` for fields derived from others (``turns``), shown but not read
    aliases : older TOML keys still read, e.g. ``max_area``
    table : the TOML table it sits in, when not its dataclass's (``dead_volume``)
    """

    unit: str | None
    example: str
    description: str
    key: str = ""
    minimum: float | None = None
    maximum: float | None = None
    strict: bool = False
    needed_by: tuple[str, ...] = ()
    allowed_by: tuple[str, ...] = ALL
    selector: bool = False
    integer: bool = False
    in_toml: bool = True
    aliases: tuple[str, ...] = ()
    table: str = ""


def declared(default: Any = dataclasses.MISSING, **declaration: Any) -> Any:
    """A dataclass field carrying its :class:`Declaration` (keywords as its attributes)."""
    return dataclasses.field(default=default, metadata={"famsim": Declaration(**declaration)})


@dataclass(frozen=True)
class DeclaredField:
    """One declared field of a parameter class, with where it lives."""

    attribute: str
    declaration: Declaration
    annotation: Any

    @property
    def key(self) -> str:
        return self.declaration.key or self.attribute


def declared_fields(cls: type) -> list[DeclaredField]:
    """The declared fields of a parameter dataclass, in order."""
    hints = get_type_hints(cls)
    found = []
    for item in dataclasses.fields(cls):
        declaration = item.metadata.get("famsim")
        if declaration is not None:
            found.append(DeclaredField(item.name, declaration, hints[item.name]))
    return found


def enum_choices(enum: type[Enum]) -> dict[str, Enum]:
    """``{"mooney-rivlin": StiffnessModel.MOONEY_RIVLIN, ...}``: the names a file uses."""
    return {member.name.lower().replace("_", "-"): member for member in enum}


def choice_name(member: Enum) -> str:
    """The file's name of an enum member (``"mooney-rivlin"``)."""
    return member.name.lower().replace("_", "-")


# ---- the compiled mirror --------------------------------------------------------------------

_MIRRORS: dict[type, type] = {}
PADDED_LENGTH: dict[tuple[type, str], int] = {}
"""Fixed lengths of variable-length tuple fields in the mirror: ``(class, attribute) -> n``."""


def pad_to(cls: type, attribute: str, length: int) -> None:
    """Declare that tuple field ``attribute`` of ``cls`` is padded to ``length`` when compiled."""
    PADDED_LENGTH[(cls, attribute)] = length


def _is_parameter_class(annotation: Any) -> bool:
    return isinstance(annotation, type) and dataclasses.is_dataclass(annotation)


def mirror_type(cls: type) -> type:
    """The NamedTuple type compiled code reads for parameter class ``cls`` (made once)."""
    if cls in _MIRRORS:
        return _MIRRORS[cls]
    hints = get_type_hints(cls)
    entries: list[tuple[str, Any]] = []
    for item in dataclasses.fields(cls):
        annotation = hints[item.name]
        if annotation is str:
            continue
        if _is_parameter_class(annotation):
            entries.append((item.name, mirror_type(annotation)))
        elif (cls, item.name) in PADDED_LENGTH:
            entries.append((item.name, tuple))
            entries.append((f"{item.name}_count", int))
        elif isinstance(annotation, type) and issubclass(annotation, IntEnum):
            entries.append((item.name, int))
        else:
            entries.append((item.name, annotation))
    for name in getattr(cls, "COMPILED_DERIVED", ()):
        entries.append((name, float))
    mirror = NamedTuple(f"Compiled{cls.__name__}", entries)  # type: ignore[misc]
    mirror.__module__ = cls.__module__
    # importable under its name, so that numba's cache and pickle (Dask) can find it
    setattr(sys.modules[cls.__module__], mirror.__name__, mirror)
    mirror.__doc__ = (
        f"The compiled mirror of :class:`{cls.__module__}.{cls.__name__}` (same names, SI; "
        f"see :mod:`famsim.fields`)."
    )
    _MIRRORS[cls] = mirror
    return mirror


_LAYOUTS: dict[type, list[tuple[str, Any]]] = {}


def _layout(cls: type) -> list[tuple[str, Any]]:
    """``(attribute, annotation)`` of every field of ``cls``, resolved once (a run builds
    its compiled parameters from them; resolving the hints each time cost most of that)."""
    if cls not in _LAYOUTS:
        hints = get_type_hints(cls)
        _LAYOUTS[cls] = [(item.name, hints[item.name]) for item in dataclasses.fields(cls)]
    return _LAYOUTS[cls]


def compile_tree(value: Any) -> Any:
    """The compiled mirror of a parameter tree (a dataclass instance), as numba reads it."""
    cls = type(value)
    mirror = mirror_type(cls)
    values: list[Any] = []
    for name, annotation in _layout(cls):
        if annotation is str:
            continue
        field_value = getattr(value, name)
        if _is_parameter_class(annotation):
            values.append(compile_tree(field_value))
        elif (cls, name) in PADDED_LENGTH:
            length = PADDED_LENGTH[(cls, name)]
            items = tuple(float(v) for v in field_value)
            if len(items) > length:
                raise ValueError(f"`{name}` has {len(items)} entries; at most {length} are supported")
            values.append(items + (0.0,) * (length - len(items)))
            values.append(len(items))
        elif isinstance(field_value, IntEnum):
            values.append(int(field_value))
        elif isinstance(field_value, bool):
            values.append(bool(field_value))
        else:
            values.append(float(field_value))
    for name in getattr(cls, "COMPILED_DERIVED", ()):
        values.append(float(getattr(value, name)))
    return mirror(*values)


# ---- names, values and the reference --------------------------------------------------------


def flatten_mirror(tree: Any, prefix: str = "") -> dict[str, object]:
    """A compiled mirror (:func:`compile_tree`) as ``{"geometry.turns": 0.968, ...}``: every
    leaf by its dotted path, in the mirror's order (what a check of every field reads)."""
    out: dict[str, object] = {}
    for name in tree._fields:
        value = getattr(tree, name)
        if hasattr(value, "_fields"):
            out.update(flatten_mirror(value, f"{prefix}{name}."))
        else:
            out[f"{prefix}{name}"] = value
    return out


def field_paths(cls: type, prefix: str = "") -> dict[str, tuple[tuple[str, ...], DeclaredField]]:
    """Every declared numeric field under ``cls`` by its public dotted name
    (``"tube.c1"``), with the attribute path that reaches it."""
    found: dict[str, tuple[tuple[str, ...], DeclaredField]] = {}
    hints = get_type_hints(cls)
    declared_by_name = {f.attribute: f for f in declared_fields(cls)}
    for item in dataclasses.fields(cls):
        annotation = hints[item.name]
        if _is_parameter_class(annotation):
            for name, (path, entry) in field_paths(annotation, f"{prefix}{item.name}.").items():
                found[name] = ((item.name,) + path, entry)
        elif item.name in declared_by_name:
            entry = declared_by_name[item.name]
            found[f"{prefix}{entry.key}"] = ((item.name,), entry)
    return found


def get_path(tree: Any, path: tuple[str, ...]) -> Any:
    for name in path:
        tree = getattr(tree, name)
    return tree


def replace_path(tree: Any, path: tuple[str, ...], value: Any) -> Any:
    """A copy of ``tree`` with the field at ``path`` replaced (every level immutable)."""
    if len(path) == 1:
        return dataclasses.replace(tree, **{path[0]: value})
    return dataclasses.replace(tree, **{path[0]: replace_path(getattr(tree, path[0]), path[1:], value)})


def format_bound(declaration: Declaration) -> str:
    parts = []
    if declaration.minimum is not None:
        parts.append(f"{'>' if declaration.strict else '>='} {declaration.minimum:g}")
    if declaration.maximum is not None:
        parts.append(f"<= {declaration.maximum:g}")
    return ", ".join(parts)


def reference_rows(
    cls: type, table_of: dict[type, str], recurse: bool = True
) -> list[tuple[str, str, str, str, str, str]]:
    """``(table, key, unit, bounds, used by, description)`` for every TOML field under ``cls``,
    in declaration order (``recurse=False``: its own fields only)."""
    rows = []
    hints = get_type_hints(cls)
    declared_by_name = {entry.attribute: entry for entry in declared_fields(cls)}
    for item in dataclasses.fields(cls):
        annotation = hints[item.name]
        if _is_parameter_class(annotation):
            if recurse:
                rows += reference_rows(annotation, table_of)
            continue
        entry = declared_by_name.get(item.name)
        if entry is None or not entry.declaration.in_toml:
            continue
        declaration = entry.declaration
        table = declaration.table or table_of.get(cls, "")
        if declaration.needed_by == ALL:
            used = "always"
        elif declaration.needed_by:
            used = "required by " + ", ".join(declaration.needed_by)
        else:
            used = "optional"
        if declaration.allowed_by != ALL:
            extra = [value for value in declaration.allowed_by if value not in declaration.needed_by]
            if extra:
                used += ("; " if declaration.needed_by else " for ") + ", ".join(extra)
        unit = "-" if declaration.unit == "" else (declaration.unit or "")
        bounds = format_bound(declaration)
        if isinstance(entry.annotation, type) and issubclass(entry.annotation, Enum):
            bounds = " / ".join(f"`{name}`" for name in enum_choices(entry.annotation))
        elif entry.annotation is bool:
            bounds = "`true` / `false`"
        rows.append((table, entry.key, unit, bounds, used, declaration.description))
    return rows


def reference_markdown(cls: type, table_of: dict[type, str], recurse: bool = True) -> str:
    """The parameter reference table (Markdown) for the README."""
    lines = ["| table | key | SI unit | bounds | when | meaning |", "|---|---|---|---|---|---|"]
    for table, key, unit, bounds, used, description in reference_rows(cls, table_of, recurse):
        lines.append(f"| `{table}` | `{key}` | {unit} | {bounds} | {used} | {description} |")
    return "\n".join(lines)


def finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


if __name__ == "__main__":  # python -m famsim.fields: the README's parameter reference
    from famsim.params import TABLES, PlantParameters

    print(reference_markdown(PlantParameters, TABLES))
