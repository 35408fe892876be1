"""Measurement files: units converted once, and one clear message for each kind of bad file.

Contract (famsim.data): columns are ``quantity [unit]``; a bad file raises a DataError
that names the file, the row and the column and says what to do.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from famsim.config import ConfigError
from famsim.data import DataError, DataKind, detect_kind, read_dynamic, read_quasi_static


def write(tmp_path: Path, text: str, name: str = "test.csv") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_units_are_converted_to_si_and_branches_follow_the_pressure(tmp_path: Path) -> None:
    path = write(
        tmp_path, "pressure [kPa],contraction [mm],load [N]\n0,0,5\n100,10,5\n200,15,5\n100,12,5\n100,12,5\n"
    )
    data = read_quasi_static(path)
    np.testing.assert_allclose(data.pressure, [0, 1e5, 2e5, 1e5, 1e5])
    np.testing.assert_allclose(data.contraction, [0, 0.010, 0.015, 0.012, 0.012])
    np.testing.assert_allclose(data.load, 5.0)
    # a repeated pressure keeps the branch it was on
    assert data.pressurizing.tolist() == [True, True, True, False, False]


def test_other_units_of_the_same_dimension_are_accepted(tmp_path: Path) -> None:
    path = write(tmp_path, "pressure [psi],contraction [in]\n1,1\n")
    data = read_quasi_static(path)
    assert data.pressure[0] == pytest.approx(6894.757, rel=1e-6)
    assert data.contraction[0] == pytest.approx(0.0254, rel=1e-12)
    assert data.load.tolist() == [0.0]


def test_a_branch_column_overrides_the_order(tmp_path: Path) -> None:
    path = write(tmp_path, "pressure [Pa],contraction [m],branch\n0,0,depressurizing\n1,0.001,pressurizing\n")
    assert read_quasi_static(path).pressurizing.tolist() == [False, True]


def test_dynamic_file_is_shifted_to_start_at_zero_with_its_period(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "time [ms],command [V],pressure [bar],contraction [mm],force [N]\n"
        "10,5,0,0,1\n12,5,1,1,2\n14,-5,2,2,3\n",
    )
    run = read_dynamic(path)
    np.testing.assert_allclose(run.time, [0.0, 0.002, 0.004])
    assert run.sample_period == pytest.approx(0.002)
    np.testing.assert_allclose(run.pressure, [0, 1e5, 2e5])
    np.testing.assert_allclose(run.force, [1, 2, 3])
    assert detect_kind(path) == DataKind.DYNAMIC


def test_parquet_reads_like_csv(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = tmp_path / "run.parquet"
    pq.write_table(pa.table({"pressure [kPa]": [0.0, 50.0], "contraction [mm]": [0.0, 3.0]}), path)
    data = read_quasi_static(path)
    np.testing.assert_allclose(data.pressure, [0.0, 5e4])
    np.testing.assert_allclose(data.contraction, [0.0, 0.003])


def test_parquet_nan_is_named_by_row_and_column(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = tmp_path / "run.parquet"
    pq.write_table(
        pa.table({"pressure [kPa]": [0.0, 50.0, 60.0], "contraction [mm]": [0.0, math.nan, 1.0]}), path
    )
    with pytest.raises(
        DataError, match=r"run\.parquet, row 2, column 'contraction \[mm\]': nan is not finite"
    ):
        read_quasi_static(path)


# each kind of bad file, the message it gets (file, row, column named)
BAD_FILES = [
    ("missing column", "pressure [kPa]\n1\n", r"test\.csv: no contraction column; a quasi-static file needs"),
    (
        "unknown unit",
        "pressure [kPa],contraction [furlongs2]\n1,1\n",
        r"test\.csv, column 2 \('contraction \[furlongs2\]'\): 'furlongs2' is not a unit of contraction",
    ),
    (
        "wrong dimension",
        "pressure [mm],contraction [mm]\n1,1\n",
        r"column 1 \('pressure \[mm\]'\): 'mm' is not a unit of pressure \(SI: Pa\)",
    ),
    ("no unit", "pressure,contraction [mm]\n1,1\n", r"column 1 \('pressure'\): no unit in brackets"),
    (
        "unknown quantity",
        "presure [kPa],contraction [mm]\n1,1\n",
        r"column 1 \('presure \[kPa\]'\): unknown quantity 'presure'; did you mean `pressure`\?",
    ),
    (
        "NaN",
        "pressure [kPa],contraction [mm]\n1,1\n2,nan\n",
        r"test\.csv, row 2, column 'contraction \[mm\]': 'nan' is not finite",
    ),
    (
        "not a number",
        "pressure [kPa],contraction [mm]\n1,1\n2,\n",
        r"test\.csv, row 2, column 'contraction \[mm\]': '' is not a number",
    ),
    ("empty", "", r"test\.csv: the file is empty"),
    (
        "header only",
        "pressure [kPa],contraction [mm]\n",
        r"test\.csv: the file has a header but no data rows",
    ),
    (
        "ragged row",
        "pressure [kPa],contraction [mm]\n1,1\n2,2,3\n",
        r"row 2 \(line 3\): 3 cells for 2 columns",
    ),
    (
        "duplicate",
        "pressure [kPa],pressure [Pa],contraction [mm]\n1,1,1\n",
        r"column 2 .*a second pressure column",
    ),
    (
        "foreign column",
        "pressure [kPa],contraction [mm],time [s]\n1,1,0\n",
        r"column 3 \('time \[s\]'\): a quasi-static file does not take time",
    ),
    (
        "bad branch",
        "pressure [kPa],contraction [mm],branch\n1,1,up\n",
        r"row 1, column 'branch': 'up' is not",
    ),
]


@pytest.mark.parametrize("case, text, message", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_each_bad_quasi_static_file_gets_its_message(
    tmp_path: Path, case: str, text: str, message: str
) -> None:
    with pytest.raises(DataError, match=message) as caught:
        read_quasi_static(write(tmp_path, text))
    assert "\n" not in str(caught.value)


BAD_DYNAMIC = [
    (
        "time not increasing",
        "time [s],command [V],pressure [kPa],contraction [mm]\n0,1,0,0\n0.1,1,0,0\n0.1,1,0,0\n",
        r"test\.csv, row 3, column 'time \[s\]': time '0\.1' is not after the previous row's '0\.1'",
    ),
    (
        "time decreasing",
        "time [s],command [V],pressure [kPa],contraction [mm]\n0,1,0,0\n0.2,1,0,0\n0.1,1,0,0\n",
        r"row 3, column 'time \[s\]'",
    ),
    (
        "uneven time",
        "time [s],command [V],pressure [kPa],contraction [mm]\n0,1,0,0\n0.1,1,0,0\n0.2,1,0,0\n0.35,1,0,0\n",
        r"row 4, column 'time': 0\.35 s is off the uniform grid of 0\.1 s",
    ),
    (
        "missing command",
        "time [s],pressure [kPa],contraction [mm]\n0,0,0\n",
        r"no command column; a dynamic file",
    ),
    (
        "too short",
        "time [s],command [V],pressure [kPa],contraction [mm]\n0,1,0,0\n1,1,0,0\n",
        r"at least 3 samples",
    ),
]


@pytest.mark.parametrize("case, text, message", BAD_DYNAMIC, ids=[c[0] for c in BAD_DYNAMIC])
def test_each_bad_dynamic_file_gets_its_message(tmp_path: Path, case: str, text: str, message: str) -> None:
    with pytest.raises(DataError, match=message):
        read_dynamic(write(tmp_path, text))


def test_a_missing_file_and_a_corrupt_parquet_are_named(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"nowhere\.csv: no such file"):
        read_quasi_static(tmp_path / "nowhere.csv")
    broken = tmp_path / "broken.parquet"
    broken.write_bytes(b"not parquet at all")
    with pytest.raises(DataError, match=r"broken\.parquet: not a readable Parquet file"):
        read_quasi_static(broken)


def test_data_errors_are_bad_input_for_the_command_line() -> None:
    assert issubclass(DataError, ConfigError)  # cli.main maps ConfigError to exit status 2
