"""Files famsim writes and reads: atomic writes, and CSV whose headers carry units.

Every CSV column is named ``"quantity [unit]"`` (``"pressure [Pa]"``), so that famsim's own
outputs are valid inputs to its fitting tools. Every write goes to a temporary file in the
target folder and is renamed over the target, so an interrupted run never leaves a
half-written file behind.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()
_HEADER = re.compile(r"^\s*(?P<name>[^\[\]]+?)\s*\[(?P<unit>[^\[\]]*)\]\s*$")


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(handle, 0o666 & ~_UMASK)  # mkstemp's 0600 would survive the rename
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: Path, data: Any) -> None:
    """Pretty JSON, written atomically."""
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=False, default=_json_default) + "\n")


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} as JSON")


def column_name(name: str, unit: str) -> str:
    """``"pressure [Pa]"``."""
    return f"{name} [{unit}]"


def split_column_name(header: str) -> tuple[str, str]:
    """``"pressure [Pa]"`` -> ``("pressure", "Pa")``; a ValueError if there is no unit."""
    match = _HEADER.match(header)
    if not match:
        raise ValueError(f"column {header!r} has no unit in brackets; name it like 'pressure [kPa]'")
    return match.group("name"), match.group("unit")


def write_csv(path: Path, columns: Mapping[str, Sequence[Any]]) -> None:
    """Write equal-length columns atomically. Numeric columns are keyed ``"name [unit]"``;
    a text column (such as ``branch``) is keyed by its bare name.

    Floats are written with 12 significant digits (round-trips the physics, keeps files small).
    """
    headers = list(columns)
    for header in headers:
        values = columns[header]
        if len(values) and not isinstance(values[0], str):
            split_column_name(header)
    lengths = {len(values) for values in columns.values()}
    if len(lengths) > 1:
        raise ValueError(f"columns of different lengths: {sorted(lengths)}")
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(headers)
    rows = zip(*(columns[h] for h in headers))
    for row in rows:
        writer.writerow([_format(value) for value in row])
    atomic_write_text(path, buffer.getvalue())


def _format(value: Any) -> str:
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.12g}"
    return str(value)
