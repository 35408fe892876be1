"""Hypothesis strategies for famsim's inputs: values as a user might type them (right, wrong
or hostile), documents mutated from a valid one, measurement files and command lines."""

from __future__ import annotations

import copy
import math
from typing import Any

from hypothesis import strategies as st

UNITS = [
    "mm",
    "m",
    "kPa",
    "MPa",
    "bar",
    "deg",
    "rad",
    "%",
    "s",
    "ms",
    "Hz",
    "1/s",
    "V",
    "N",
    "kg",
    "cm^3",
    "mm^2",
    "K",
    "degC",
    "furlong",
    "",
]

numbers = st.one_of(
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 0.5, 1e-12, 1e12, 1e300, -1e300, 48.5, 1e9, 2000, 200000]),
)
quantities = st.one_of(
    st.builds(
        lambda n, u: f"{n:g} {u}".strip(), st.floats(-1e6, 1e6, allow_nan=False), st.sampled_from(UNITS)
    ),
    st.builds(lambda n, u: f"{n} {u}", numbers, st.sampled_from(UNITS)),
    st.sampled_from(
        ["", " ", "nan s", "inf mm", "1e400 m", "1 mm mm", "--", "1/0 s", "2 ** 1000 m", "25 %", "0.4"]
    ),
    st.text(max_size=12),
)
values = st.one_of(
    quantities,
    numbers,
    st.booleans(),
    st.lists(st.one_of(quantities, numbers), max_size=4),
    st.just({}),
    st.just({"x": 1}),
)


def mutate_document(document: dict, draw: Any) -> dict:
    """One to three changes to a TOML document: a value replaced, a key removed, a key or
    a table added, or a table replaced by a value."""
    document = copy.deepcopy(document)
    for _ in range(draw(st.integers(1, 3))):
        tables = [name for name, value in document.items() if isinstance(value, dict)]
        arrays = [
            name
            for name, value in document.items()
            if isinstance(value, list) and value and isinstance(value[0], dict)
        ]
        action = draw(st.sampled_from(["replace", "replace", "replace", "remove", "add", "table", "array"]))
        if action == "array" and arrays:
            items = document[draw(st.sampled_from(arrays))]
            target = items[draw(st.integers(0, len(items) - 1))]
        elif tables:
            target = document[draw(st.sampled_from(tables))]
        else:
            target = document
        keys = list(target)
        if action in ("replace", "array") and keys:
            target[draw(st.sampled_from(keys))] = copy.deepcopy(draw(values))
        elif action == "remove" and keys:
            del target[draw(st.sampled_from(keys))]
        elif action == "add":
            key = draw(st.sampled_from(["bogus", "name", "cycles", "duration", "seed", "samples"]))
            target[key] = copy.deepcopy(draw(values))
        elif action == "table":
            name = draw(st.sampled_from(list(document) + ["bogus"]))
            document[name] = copy.deepcopy(draw(values))
    return document


def toml_text(document: Any) -> str:
    """A document as TOML (a table of tables, arrays of tables, scalars and lists)."""
    import json

    def value(item: Any) -> str:
        if isinstance(item, bool):
            return "true" if item else "false"
        if isinstance(item, float):
            if math.isnan(item):
                return "nan"
            if math.isinf(item):
                return "inf" if item > 0 else "-inf"
            return repr(item)
        if isinstance(item, int):
            return str(item)
        if isinstance(item, str):
            return json.dumps(item)
        if isinstance(item, list):
            return "[" + ", ".join(value(v) for v in item) + "]"
        if isinstance(item, dict):
            return "{ " + ", ".join(f"{json.dumps(k)} = {value(v)}" for k, v in item.items()) + " }"
        raise TypeError(type(item))

    lines: list[str] = []
    scalars = {k: v for k, v in document.items() if not isinstance(v, dict) and not _table_array(v)}
    lines += [f"{json.dumps(k)} = {value(v)}" for k, v in scalars.items()]
    for name, content in document.items():
        if isinstance(content, dict):
            lines.append(f"[{json.dumps(name)}]")
            lines += [f"{json.dumps(k)} = {value(v)}" for k, v in content.items()]
        elif _table_array(content):
            for item in content:
                lines.append(f"[[{json.dumps(name)}]]")
                lines += [f"{json.dumps(k)} = {value(v)}" for k, v in item.items()]
    return "\n".join(lines) + "\n"


def _table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(item, dict) for item in value)


QUANTITY_HEADERS = [
    "time",
    "command",
    "pressure",
    "contraction",
    "load",
    "force",
    "relative contraction",
    "branch",
    "speed",
]
HEADER_UNITS = ["s", "ms", "V", "Pa", "kPa", "bar", "m", "mm", "N", "1", "", "kg", "furlong"]
cells = st.one_of(
    st.floats(-1e4, 1e4, allow_nan=False).map(lambda x: f"{x:.6g}"),
    st.integers(0, 1000).map(str),
    st.sampled_from(
        [
            "",
            "nan",
            "inf",
            "-1e300",
            "1e197",
            "pressurizing",
            "depressurizing",
            "x",
            "1,5",
            '"',
            "\x00",
            "1" * 200,
        ]
    ),
)


@st.composite
def measurement_files(draw: Any) -> str:
    """CSV text: mostly a plausible header and rows, sometimes a broken one."""
    kind = draw(st.sampled_from(["dynamic", "quasi-static", "force-map", "random"]))
    columns = {
        "dynamic": ["time [s]", "command [V]", "pressure [kPa]", "contraction [mm]"],
        "quasi-static": ["pressure [kPa]", "contraction [mm]"],
        "force-map": ["pressure [kPa]", "contraction [mm]", "force [N]"],
        "random": [],
    }[kind]
    if kind == "random" or draw(st.booleans()):
        extra = draw(
            st.lists(
                st.builds(
                    lambda q, u: f"{q} [{u}]" if q != "branch" else q,
                    st.sampled_from(QUANTITY_HEADERS),
                    st.sampled_from(HEADER_UNITS),
                ),
                min_size=0 if columns else 1,
                max_size=3,
            )
        )
        columns = columns + extra
    rows = draw(st.integers(0, 12))
    period = draw(st.sampled_from([0.001, 0.01, 1.0, 1e-9]))
    body = []
    for row in range(rows):
        line = []
        for name in columns:
            if name.startswith("time") and draw(st.integers(0, 9)) > 0:
                line.append(f"{row * period:.9g}")
            elif draw(st.integers(0, 5)) > 0:
                line.append(f"{draw(st.floats(0, 300, allow_nan=False)):.6g}")
            else:
                line.append(draw(cells))
        if draw(st.integers(0, 20)) == 0:
            line = line[:-1]  # a short row
        body.append(",".join(line))
    return "\n".join([",".join(columns)] + body) + "\n"
