"""Files famsim writes and reads: atomic writes, and CSV whose headers carry units.

Every CSV column is named ``"quantity [unit]"`` (``"pressure [Pa]"``), so that famsim's own
outputs are valid inputs to its fitting tools. Every write goes to a temporary file in the
target folder and is renamed over the target, so an interrupted run never leaves a
half-written file behind.
"""

from __future__ import annotations

import csv
import errno
import io
import json
import math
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
    """Pretty JSON, written atomically (a value that is not finite is written as ``null``)."""
    atomic_write_text(path, json_text(data) + "\n")


def json_text(data: Any, indent: int | None = 2) -> str:
    """``data`` as JSON text that every JSON reader accepts: NaN and infinities (which
    ``json.dumps`` would print as ``NaN``, not JSON) become ``null``; numpy scalars and arrays
    and paths are converted."""
    return json.dumps(_finite(data), indent=indent, sort_keys=False, default=_json_default, allow_nan=False)


def _finite(value: Any) -> Any:
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(item) for item in value]
    if isinstance(value, np.ndarray):
        return _finite(value.tolist())
    return value


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} as JSON")


class OutputPathError(ValueError):
    """A place to write that cannot be one (bad input: the command line exits with status 2)."""


def exists(path: str | Path) -> bool:
    """``Path.exists`` that answers False for a path the system cannot even look up (a name
    longer than the file system allows, a NUL byte) instead of raising."""
    try:
        return Path(path).exists()
    except (OSError, ValueError):
        return False


def is_file(path: str | Path) -> bool:
    """``Path.is_file``, False for a path the system cannot look up (see :func:`exists`)."""
    try:
        return Path(path).is_file()
    except (OSError, ValueError):
        return False


def path_problem(path: str | Path) -> str | None:
    """Why ``path`` cannot name a file here (a part longer than the file system allows, a
    NUL byte), or None."""
    text = str(path)
    if "\x00" in text:
        return "contains a NUL character"
    limit = 255
    try:
        limit = os.pathconf(_existing_ancestor(Path(text)) or ".", "PC_NAME_MAX")
    except (OSError, ValueError):
        pass
    for part in Path(text).parts:
        if len(os.fsencode(part)) > limit:
            return (
                f"has a part of {len(os.fsencode(part))} bytes, longer than the {limit} a file name may have"
            )
    return None


def _existing_ancestor(path: Path) -> Path | None:
    for candidate in (path, *path.parents):
        if exists(candidate):
            return candidate
    return None


def check_output_folder(text: str, option: str = "--out") -> Path:
    """The folder ``text`` names, checked before any work: it is a folder (or can be made
    one) that this process can write into. Nothing is left behind by the check (a probe
    folder made to find out is removed again). Raises :class:`OutputPathError`."""
    if not str(text).strip():
        raise OutputPathError(f"{option} is empty; give a folder, e.g. {option} results (. for this folder)")
    problem = path_problem(text)
    if problem:
        raise OutputPathError(f"{option} ({str(text)[:60]}...) {problem}; choose a shorter path")
    folder = Path(text)
    if exists(folder):
        if not folder.is_dir():
            raise OutputPathError(f"{option} ({text}) is a file, not a folder; choose another path")
        if not os.access(folder, os.W_OK | os.X_OK):
            raise OutputPathError(f"{option} ({text}): the folder is not writable; choose another path")
        return folder
    _check_creatable(folder, text, option)
    return folder


def check_output_file(text: str, option: str = "--out") -> Path:
    """The file ``text`` names, checked like :func:`check_output_folder` (its folder must
    be one this process can write into, the file itself not a folder)."""
    if not str(text).strip():
        raise OutputPathError(f"{option} is empty; give the path of the file to write")
    problem = path_problem(text)
    if problem:
        raise OutputPathError(f"{option} ({str(text)[:60]}...) {problem}; choose a shorter path")
    path = Path(text)
    if path.is_dir():
        raise OutputPathError(f"{option} ({text}) is a folder; give the path of the file to write")
    check_output_folder(str(path.parent), option)
    return path


def _check_creatable(folder: Path, text: str, option: str) -> None:
    ancestor = _existing_ancestor(folder.absolute())
    if ancestor is None:  # pragma: no cover - the root always exists
        raise OutputPathError(f"{option} ({text}) cannot be created; choose another path")
    if not ancestor.is_dir():
        raise OutputPathError(
            f"{option} ({text}) cannot be created: {ancestor} is a file, not a folder; choose another path"
        )
    # the one way to know for sure (a read-only or virtual file system, permissions): make the
    # first missing folder and remove it again
    first = folder.absolute()
    while first.parent != ancestor:
        first = first.parent
    try:
        os.mkdir(first)
    except OSError as error:
        reason = error.strerror or str(error)
        if error.errno == errno.EEXIST:
            return
        raise OutputPathError(
            f"{option} ({text}) cannot be created ({reason}); choose another path"
        ) from None
    os.rmdir(first)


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
    arrays = [columns[h] for h in headers]
    if headers and all(isinstance(a, np.ndarray) and a.ndim == 1 and a.dtype.kind == "f" for a in arrays):
        # all floats: the same text as row by row below ("%.12g" is _format's f"{:.12g}"), compiled
        from famsim.csvtext import table_text

        buffer.write(table_text(np.column_stack(arrays), 12))
    else:
        for row in zip(*arrays):
            writer.writerow([_format(value) for value in row])
    atomic_write_text(path, buffer.getvalue())


def _format(value: Any) -> str:
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.12g}"
    return str(value)
