"""Measurement files: CSV and Parquet whose column names carry their units.

A column is named ``"quantity [unit]"``, e.g. ``pressure [kPa]``, ``contraction [mm]``. The
quantities famsim reads, and the dimension each must have:

=============== ========== ======================================================
quantity        dimension  meaning
=============== ========== ======================================================
``pressure``    pressure   gauge pressure in the muscle
``contraction`` length     ``x = L0 - L``, positive when the muscle shortens
``load``        force      the whole static tension stretching the muscle (quasi-static)
``time``        time       sample time, strictly increasing (dynamic)
``command``     voltage    valve command held from this sample to the next (dynamic)
``force``       force      load-cell tension (dynamic, optional; carried, not fitted), or
                           the force at a held length (a quasi-static force map)
``relative contraction`` 1 ``(L0 - L) / L0``, instead of ``contraction`` (force maps)
``length``      length     ``L`` between the fittings, instead of ``contraction`` (force
                           maps; ``x = L0 - L`` with the preset's ``L0``)
=============== ========== ======================================================

A quasi-static file with a ``force`` column is a **force map**: the tension the muscle
pulls with at ``pressure`` while held at ``contraction`` (or ``relative contraction``,
converted with the preset's ``L0`` when fitted), as a datasheet's force/contraction diagram
gives it. Negative forces (the muscle pushed to hold a length) and negative contractions
(stretched past ``L0``) are allowed. A force map may carry ``time`` (a test machine's
record, rows in recorded order). Consecutive rows whose pressure stays within
:data:`HELD_PRESSURE_TOLERANCE` of their series' mean form one series (one held set value:
a regulator's ripple and drift stay in it; a datasheet's curves, one exact pressure each,
are one series each). A record that cycles the length (loading and unloading branches) is
reduced to its mid-line by :func:`famsim.forcemap.read_force_map`.

A quasi-static file holds ``pressure`` and ``contraction`` (and optionally ``load``, and a
text column ``branch`` of ``pressurizing``/``depressurizing``, as famsim's own
``free_contraction.csv`` has); its rows are in the order they were recorded, which matters
for the Mullins effect and decides the branch when no ``branch`` column is given. The
``load`` is all the tension there is: the preset's mounting (gravity) and environment spring
are not added to it, and without the column the test is free contraction. A dynamic
file holds ``time``, ``command``, ``pressure`` and ``contraction`` (and optionally
``force``), sampled at a uniform period. Values are converted to SI once, here.

Every problem is one :class:`DataError` naming the file, the row (1-based data row; in a
CSV the line is one more, after the header) and the column, with the fix. Reading never
writes anything.
"""

from __future__ import annotations

import csv
import difflib
import math
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import numpy as np

from famsim.config import ConfigError, to_si
from famsim.files import split_column_name


class DataError(ConfigError):
    """A measurement file famsim cannot use, worded for the person who recorded it (bad
    input, like a bad preset: the command line exits with status 2)."""


QUANTITY_UNITS: dict[str, str] = {
    "pressure": "Pa",
    "contraction": "m",
    "load": "N",
    "time": "s",
    "command": "V",
    "force": "N",
    "relative contraction": "",
    "length": "m",
}
"""Each known quantity and the SI unit it is converted to."""
MACHINE_LENGTH_NAMES = (
    "position",
    "travel",
    "extension",
    "displacement",
    "stroke",
    "elongation",
    "crosshead",
)
"""What test machines call a length column (a hint in the error: famsim cannot know their zero)."""
TEXT_COLUMNS = ("branch",)
BRANCH_NAMES = ("pressurizing", "depressurizing")


class DataKind(str, Enum):
    QUASI_STATIC = "quasi-static"
    DYNAMIC = "dynamic"


REQUIRED = {
    DataKind.QUASI_STATIC: ("pressure", "contraction"),  # or relative contraction (a force map)
    DataKind.DYNAMIC: ("time", "command", "pressure", "contraction"),
}
OPTIONAL = {
    DataKind.QUASI_STATIC: ("load", "branch", "force", "relative contraction", "length", "time"),
    DataKind.DYNAMIC: ("force",),
}


@dataclass(frozen=True)
class QuasiStaticData:
    """A quasi-static test in recorded order, SI units.

    Attributes
    ----------
    source : the file it was read from
    pressure : (N,) [Pa] gauge
    contraction : (N,) [m]
    load : (N,) [N] external tension (zeros when the file has no ``load`` column)
    pressurizing : (N,) bool, True on the pressurizing branch
    """

    source: str
    pressure: np.ndarray
    contraction: np.ndarray
    load: np.ndarray
    pressurizing: np.ndarray


@dataclass(frozen=True)
class DynamicData:
    """A dynamic run sampled every ``sample_period``, SI units.

    Attributes
    ----------
    source : the file it was read from
    time : (N,) [s], uniform
    command : (N,) [V], held from each sample to the next
    pressure : (N,) [Pa] gauge
    contraction : (N,) [m]
    force : (N,) [N] load-cell tension, or None
    sample_period : [s]
    """

    source: str
    time: np.ndarray
    command: np.ndarray
    pressure: np.ndarray
    contraction: np.ndarray
    force: np.ndarray | None
    sample_period: float


MAX_MAGNITUDE = 1e9
"""Largest magnitude of a value in SI (1 GPa, 1e9 m, N, V, s): beyond any muscle test, and
far enough below overflow that sums and squares of a column stay finite."""
VACUUM_GAUGE = -101_325.0
"""[Pa] gauge pressure of a perfect vacuum at standard atmosphere: no measured gauge
pressure is lower (the absolute pressure would be negative)."""
CSV_BYTES_PER_VALUE = 40.0
"""Bytes of memory one CSV cell costs while read (its text, the cell, the parsed float), per byte of file."""
PARQUET_BYTES_PER_VALUE = 8.0
"""Memory per byte of a Parquet file read (its values decompressed and as Python floats, about)."""


def _one_line(error: object) -> str:
    """An error's text on one line (pyarrow's messages span several)."""
    return " ".join(str(error).split())


def _raw_columns(path: Path) -> tuple[list[str], list[list[object]]]:
    """Header names and the columns' cell values as read (strings for CSV)."""
    from famsim.budget import check_file_size
    from famsim.files import is_file, path_problem

    problem = path_problem(path)
    if problem:
        raise DataError(f"{str(path)[:60]}...: the path {problem}; give the path of a measurement file")
    if not is_file(path):
        raise DataError(f"{path}: no such file; give the path of a .csv or .parquet measurement file")
    parquet_file = path.suffix.lower() == ".parquet"
    try:
        size = path.stat().st_size
    except OSError as error:
        raise DataError(f"{path}: cannot be read ({error.strerror}); check the file") from None
    check_file_size(
        str(path),
        size,
        (PARQUET_BYTES_PER_VALUE * 8 if parquet_file else CSV_BYTES_PER_VALUE),
        "a measurement file",
    )
    if parquet_file:
        try:
            import pyarrow.parquet as parquet

            table = parquet.read_table(path)
            return list(table.column_names), [table.column(i).to_pylist() for i in range(table.num_columns)]
        except Exception as error:  # pyarrow raises several types for a corrupt file
            raise DataError(
                f"{path}: not a readable Parquet file ({_one_line(error)[:300]}); write it again"
            ) from None
    try:
        with path.open(newline="", encoding="utf-8-sig") as stream:
            reader = csv.reader(stream)
            rows = []
            try:
                for row in reader:
                    rows.append(row)
            except csv.Error as error:
                raise DataError(
                    f"{path}, line {reader.line_num}: not readable as CSV ({_one_line(error)}); a cell holds "
                    "one number (or a branch name): correct the line"
                ) from None
    except UnicodeDecodeError as error:
        raise DataError(
            f"{path}: not a UTF-8 text file ({error.reason} at byte {error.start}); save it as UTF-8 CSV"
        ) from None
    except OSError as error:
        raise DataError(f"{path}: cannot be read ({error.strerror}); check the file") from None
    rows = [row for row in rows if any(cell.strip() for cell in row)]
    if not rows:
        raise DataError(
            f"{path}: the file is empty; it needs a header such as "
            f"'pressure [kPa],contraction [mm]' and one row per sample"
        )
    header = [cell.strip() for cell in rows[0]]
    columns: list[list[object]] = [[] for _ in header]
    for number, row in enumerate(rows[1:], start=1):
        if len(row) != len(header):
            raise DataError(
                f"{path}, row {number} (line {number + 1}): {len(row)} cells for {len(header)} "
                f"columns; give every row one value per column"
            )
        for column, cell in zip(columns, row):
            column.append(cell)
    return header, columns


def _parse_header(path: Path, header: list[str]) -> dict[str, tuple[int, str]]:
    """quantity -> (column index, unit); text columns map to their index and ``""``."""
    found: dict[str, tuple[int, str]] = {}
    known = list(QUANTITY_UNITS) + list(TEXT_COLUMNS)
    for index, name in enumerate(header):
        where = f"{path}, column {index + 1} ({name!r})"
        if name in TEXT_COLUMNS:
            quantity, unit = name, ""
        else:
            try:
                quantity, unit = split_column_name(name)
            except ValueError:
                raise DataError(
                    f"{where}: no unit in brackets; name it like 'pressure [kPa]' "
                    f"(known quantities: {', '.join(QUANTITY_UNITS)})"
                ) from None
            if quantity not in QUANTITY_UNITS:
                close = difflib.get_close_matches(quantity, known, n=1)
                hint = f"did you mean `{close[0]}`? " if close else ""
                if quantity.lower() in MACHINE_LENGTH_NAMES:
                    hint = (
                        "if it is the muscle's length between the fittings, name it 'length [mm]'; if it is "
                        "the travel from the relaxed length, positive when shortening, 'contraction [mm]'; "
                    )
                raise DataError(f"{where}: unknown quantity {quantity!r}; {hint}known: {', '.join(known)}")
            try:
                to_si(
                    f"1 {unit}", QUANTITY_UNITS[quantity], name, f"'{quantity} [{_example_unit(quantity)}]'"
                )
            except ConfigError:
                raise DataError(
                    f"{where}: {unit!r} is not a unit of {quantity} (SI: {QUANTITY_UNITS[quantity]}); "
                    f"use e.g. '{quantity} [{_example_unit(quantity)}]'"
                ) from None
        if quantity in found:
            raise DataError(
                f"{where}: a second {quantity} column (the first is column {found[quantity][0] + 1}); "
                f"keep one"
            )
        found[quantity] = (index, unit)
    return found


def _example_unit(quantity: str) -> str:
    return {
        "pressure": "kPa",
        "contraction": "mm",
        "load": "N",
        "time": "s",
        "command": "V",
        "force": "N",
        "relative contraction": "1",
        "length": "mm",
    }[quantity]


def _numbers(path: Path, header: str, cells: list[object], unit: str, si_unit: str) -> np.ndarray:
    """A numeric column in SI; a cell that is not a finite number is an error naming its row."""
    factor = to_si(f"1 {unit}", si_unit, header, unit)
    values = np.empty(len(cells))
    for row, cell in enumerate(cells, start=1):
        try:
            value = float(cell) if not isinstance(cell, str) else float(cell.strip())
        except (TypeError, ValueError):
            raise DataError(
                f"{path}, row {row}, column {header!r}: {_short(cell)} is not a number; give a number in {unit}"
            ) from None
        if not math.isfinite(value):
            raise DataError(
                f"{path}, row {row}, column {header!r}: {_short(cell)} is not finite; remove the row "
                f"or fill in the value"
            )
        value *= factor
        if not abs(value) <= MAX_MAGNITUDE:
            raise DataError(
                f"{path}, row {row}, column {header!r}: {_short(cell)} {unit} is beyond any muscle test "
                f"(at most {MAX_MAGNITUDE:g} {si_unit or 'in SI'} in magnitude); correct the value or its unit"
            )
        if si_unit == "Pa" and value < VACUUM_GAUGE:
            raise DataError(
                f"{path}, row {row}, column {header!r}: {_short(cell)} {unit} is below vacuum "
                f"({VACUUM_GAUGE / 1e3:g} kPa gauge); pressures are gauge: correct the value or its unit"
            )
        values[row - 1] = value
    return values


def _short(cell: object) -> str:
    text = repr(cell)
    return text if len(text) <= 40 else text[:37] + "..."


def read_columns(path: str | Path, kind: DataKind) -> dict[str, np.ndarray]:
    """The columns of a measurement file of ``kind``, SI units, checked (module docstring)."""
    path = Path(path)
    header, raw = _raw_columns(path)
    found = _parse_header(path, header)
    allowed = REQUIRED[kind] + OPTIONAL[kind]
    for quantity, (index, _) in found.items():
        if quantity not in allowed:
            raise DataError(
                f"{path}, column {index + 1} ({header[index]!r}): a {kind.value} file does not take "
                f"{quantity}; remove the column (a {kind.value} file takes: {', '.join(allowed)})"
            )
    if kind == DataKind.QUASI_STATIC:
        for quantity in ("time", "length"):
            if quantity in found and "force" not in found:
                index = found[quantity][0]
                raise DataError(
                    f"{path}, column {index + 1} ({header[index]!r}): a quasi-static file does not take "
                    f"{quantity} unless it is a force map (a force column, 'force [N]'); remove the column"
                )
        given = [q for q in ("contraction", "relative contraction", "length") if q in found]
        if len(given) > 1:
            raise DataError(f"{path}: both a {given[0]} and a {given[1]} column; keep one")
        if "length" in found:
            found["contraction"] = found.pop("length")
            found["absolute length"] = (found["contraction"][0], "")
    if kind == DataKind.QUASI_STATIC and "relative contraction" in found:
        if "force" not in found:
            raise DataError(
                f"{path}: a relative contraction is read in force maps only; add the force column "
                f"('force [N]') or give 'contraction [mm]'"
            )
        found["contraction"] = found.pop("relative contraction")
        found["relative"] = (found["contraction"][0], "")
    if "force" in found and "load" in found and kind == DataKind.QUASI_STATIC:
        raise DataError(
            f"{path}: a force map (force at a held length) takes no load column; keep one of them"
        )
    for quantity in REQUIRED[kind]:
        if quantity not in found:
            raise DataError(
                f"{path}: no {quantity} column; a {kind.value} file needs "
                f"{', '.join(REQUIRED[kind])}, e.g. '{quantity} [{_example_unit(quantity)}]'"
                + (
                    " (a force map may give 'relative contraction [1]' or 'length [mm]' instead)"
                    if quantity == "contraction" and "force" in found
                    else ""
                )
            )
    rows = len(raw[0]) if raw else 0
    if rows == 0:
        raise DataError(f"{path}: the file has a header but no data rows; add one row per sample")
    columns: dict[str, np.ndarray] = {}
    for quantity, (index, unit) in found.items():
        if quantity in ("relative", "absolute length"):
            continue
        if quantity in TEXT_COLUMNS:
            cells = [str(c).strip() for c in raw[index]]
            for row, cell in enumerate(cells, start=1):
                if cell not in BRANCH_NAMES:
                    raise DataError(
                        f"{path}, row {row}, column {header[index]!r}: {_short(cell)} is not "
                        f"{' or '.join(BRANCH_NAMES)}; correct it or remove the column"
                    )
            columns[quantity] = np.array(cells)
        else:
            si_unit = "" if (quantity == "contraction" and "relative" in found) else QUANTITY_UNITS[quantity]
            if quantity == "contraction" and "absolute length" in found:
                si_unit = "m"
            columns[quantity] = _numbers(path, header[index], raw[index], unit, si_unit)
    if "relative" in found:
        columns["relative"] = np.ones(rows, dtype=bool)
    if "absolute length" in found:
        columns["absolute length"] = np.ones(rows, dtype=bool)
    if "time" in columns:
        steps = np.diff(columns["time"])
        bad = np.flatnonzero(steps <= 0.0)
        if bad.size:
            row = int(bad[0]) + 2
            name = header[found["time"][0]]
            cells = raw[found["time"][0]]
            raise DataError(
                f"{path}, row {row}, column {name!r}: time {_short(cells[row - 1])} is not after the previous "
                f"row's {_short(cells[row - 2])}; time must increase: sort the rows or remove the repeated sample"
            )
    return columns


def series_labels(held: np.ndarray) -> np.ndarray:
    """Series number of each row [0, 1, ...]: a new series starts where the held quantity
    (the load of a load-at-equilibrium file, the pressure of a force map) changes."""
    labels = np.zeros(held.shape[0], dtype=int)
    if held.shape[0]:
        labels[1:] = np.cumsum(held[1:] != held[:-1])
    return labels


HELD_PRESSURE_TOLERANCE = 20e3
"""[Pa] a force map's row belongs to the running series while its pressure is within this of
the series' mean so far (a regulator's ripple and drift, a few kPa, stay in one series; set
values 100 kPa apart, as test programmes and datasheets step them, are apart)."""


def held_series(pressure: np.ndarray, tolerance: float = HELD_PRESSURE_TOLERANCE) -> np.ndarray:
    """Series number of each row of a force map [0, 1, ...]: consecutive rows whose pressure
    is within ``tolerance`` [Pa] of the mean of their series so far (exact repeats, as a
    datasheet gives, are the special case)."""
    labels = np.zeros(pressure.shape[0], dtype=int)
    total, count = 0.0, 0
    for index, value in enumerate(pressure):
        if count and abs(value - total / count) > tolerance:
            labels[index] = labels[index - 1] + 1
            total, count = 0.0, 0
        elif index:
            labels[index] = labels[index - 1]
        total += float(value)
        count += 1
    return labels


def _pressurizing_from_order(pressure: np.ndarray, series: np.ndarray | None = None) -> np.ndarray:
    """True where the pressure last changed upwards within its series (the first rows of
    each series count as pressurizing: a branch never runs from one series into the next)."""
    flags = np.empty(pressure.shape[0], dtype=bool)
    rising = True
    for index in range(pressure.shape[0]):
        if index > 0 and series is not None and series[index] != series[index - 1]:
            rising = True
        elif index > 0 and pressure[index] != pressure[index - 1]:
            rising = pressure[index] > pressure[index - 1]
        flags[index] = rising
    return flags


@dataclass(frozen=True)
class ForceMapData:
    """Force at held lengths (a quasi-static force map), SI units, in file order.

    Attributes
    ----------
    source : the file it was read from
    pressure : (N,) [Pa] gauge
    contraction : (N,) [m], or relative [-] when ``relative`` (see :meth:`contraction_at`)
    force : (N,) [N] tension the muscle pulls with (negative: it has to be pushed)
    relative : True when the file gave ``relative contraction [1]``
    series : (N,) int, one series per held pressure (:func:`held_series`)
    absolute_length : True when the file gave ``length``: ``contraction`` holds ``L`` [m]
    time : (N,) [s] or None, a test machine's sample times
    band : (N,) [N] or None, the hysteresis half-band at each point of a mid-line
        (:func:`famsim.forcemap.mid_line`)
    note : what was done to the file's rows on reading (empty: nothing)
    """

    source: str
    pressure: np.ndarray
    contraction: np.ndarray
    force: np.ndarray
    relative: bool
    series: np.ndarray
    absolute_length: bool = False
    time: np.ndarray | None = None
    band: np.ndarray | None = None
    note: str = ""

    def contraction_at(self, relaxed_length: float) -> np.ndarray:
        """Contraction [m] for a muscle of ``relaxed_length`` [m]."""
        if self.absolute_length:
            return relaxed_length - self.contraction
        return self.contraction * relaxed_length if self.relative else self.contraction

    def select(self, keep: np.ndarray, source: str | None = None) -> ForceMapData:
        """The rows where ``keep`` is true (e.g. some pressures held out of a fit)."""
        keep = np.asarray(keep, dtype=bool)
        return ForceMapData(
            source or self.source,
            self.pressure[keep],
            self.contraction[keep],
            self.force[keep],
            self.relative,
            series_labels(self.series[keep]),
            self.absolute_length,
            None if self.time is None else self.time[keep],
            None if self.band is None else self.band[keep],
            self.note,
        )


def is_force_map(path: str | Path) -> bool:
    """True when a file has a ``force`` column and no ``command`` (force at a held length; a
    dynamic run's force is a load cell's, beside its valve command)."""
    header, _ = _raw_columns(Path(path))
    found = _parse_header(Path(path), header)
    return "force" in found and "command" not in found


def read_force_map(path: str | Path) -> ForceMapData:
    """A force map: ``pressure``, ``contraction`` or ``relative contraction [1]``, ``force``."""
    columns = read_columns(path, DataKind.QUASI_STATIC)
    if "force" not in columns:
        raise DataError(
            f"{path}: no force column; a force map gives the force at each held length, e.g. 'force [N]'"
        )
    pressure = columns["pressure"]
    return ForceMapData(
        str(path),
        pressure,
        columns["contraction"],
        columns["force"],
        "relative" in columns,
        held_series(pressure),
        absolute_length="absolute length" in columns,
        time=columns.get("time"),
    )


def read_quasi_static(path: str | Path) -> QuasiStaticData:
    """A quasi-static test (pressure, contraction, optional load and branch), SI units."""
    columns = read_columns(path, DataKind.QUASI_STATIC)
    if "force" in columns:
        raise DataError(
            f"{path}: a force map (force at a held length); read it with read_force_map "
            f"(famsim fit quasi-static and famsim compare do)"
        )
    pressure = columns["pressure"]
    load = columns.get("load", np.zeros_like(pressure))
    if "branch" in columns:
        pressurizing = columns["branch"] == "pressurizing"
    else:
        pressurizing = _pressurizing_from_order(pressure, series_labels(load))
    return QuasiStaticData(str(path), pressure, columns["contraction"], load, pressurizing)


UNIFORM_TOLERANCE = 1e-3
"""Largest deviation of a dynamic file's sample times from a uniform grid, as a fraction of the period."""


def read_dynamic(path: str | Path) -> DynamicData:
    """A dynamic run (time, command, pressure, contraction, optional force), SI units.

    The samples must be uniform (within :data:`UNIFORM_TOLERANCE` of the period): the model
    is run with the recorded command held for one period each, and a grid that does not fit
    is refused rather than silently resampled.
    """
    columns = read_columns(path, DataKind.DYNAMIC)
    time = columns["time"]
    if time.shape[0] < 3:
        raise DataError(f"{path}: a dynamic run needs at least 3 samples, not {time.shape[0]}; record longer")
    period = float(np.median(np.diff(time)))
    grid = time[0] + period * np.arange(time.shape[0])
    off = np.abs(time - grid) > UNIFORM_TOLERANCE * period
    if off.any():
        row = int(np.flatnonzero(off)[0]) + 1
        raise DataError(
            f"{path}, row {row}, column 'time': {time[row - 1]:.9g} s is off the uniform grid of "
            f"{period:.6g} s from {time[0]:.9g} s; resample the run to a uniform period"
        )
    return DynamicData(
        str(path),
        time - time[0],
        columns["command"],
        columns["pressure"],
        columns["contraction"],
        columns.get("force"),
        period,
    )


def detect_kind(path: str | Path) -> DataKind:
    """Dynamic when the file has a ``time`` column and is no force map (:func:`is_force_map`:
    a test machine's force map has sample times too), quasi-static otherwise."""
    header, _ = _raw_columns(Path(path))
    found = _parse_header(Path(path), header)
    if "time" in found and not ("force" in found and "command" not in found):
        return DataKind.DYNAMIC
    return DataKind.QUASI_STATIC
