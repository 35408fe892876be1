"""famsim.csvtext: the compiled CSV text is byte for byte what ``%`` formatting gives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from famsim.csvtext import table_text
from famsim.files import write_csv

AWKWARD = [
    0.0,
    -0.0,
    math.nan,
    -math.nan,
    math.inf,
    -math.inf,
    5e-324,  # the smallest subnormal
    -5e-324,
    2.2250738585072014e-308,  # the smallest normal
    1.7976931348623157e308,
    1e16,
    -1e16,
    1e22,
    1e23,  # the double below 1e23: log10 rounds up to 23
    1e31,
    1e32,
    1e-13,
    1e-14,
    3.5e-35,
    1e-36,
    9.87654321e52,
    1e54,
    1e100,
    1e-100,
    9999999999.5,  # an exact tie at the 10th digit, carried into an 11th
    9999999999.4,
    1234567890.5,  # exact ties: %g rounds half to even
    1234567891.5,
    0.5,
    2.5,
    1e-5,  # the switch between fixed and exponent notation
    9.9999999995e-5,
    0.0001,
    0.00012345678905,
    99999.999995,
    999999999.95,
    1e9,
    1e10,
    1.23456789949999,
    12345.678905,
    123456789012345678.0,
    0.1,
    1 / 3,
    -2 / 3,
]


def plain(table: np.ndarray, precision: int) -> str:
    """What the straightforward row-by-row formatting writes."""
    return "".join(",".join(f"%.{precision}g" % v for v in row) + "\n" for row in table.tolist())


def samples() -> list[np.ndarray]:
    rng = np.random.default_rng(17)
    digits = rng.integers(10**9, 10**10, 20000)
    return [
        np.array(AWKWARD).reshape(-1, 1),
        np.array(AWKWARD).reshape(-1, 4),
        # decimal ties one place past the 10th digit, over 100 decades: the band Python decides
        ((digits + 0.5) * 10.0 ** rng.integers(-50, 50, digits.size)).reshape(-1, 4),
        # every magnitude from 1e-40 to 1e60 (scaled in one operation, in two, or by Python), both signs
        (rng.standard_normal(60000) * 10.0 ** rng.uniform(-40, 60, 60000)).reshape(-1, 8),
        # values with exactly 10 significant digits, and their neighbours one ulp away
        np.concatenate(
            [
                (v := np.round(rng.uniform(1, 10, 5000), 9) * 10.0 ** rng.integers(-6, 12, 5000)),
                np.nextafter(v, np.inf),
                np.nextafter(v, -np.inf),
            ]
        ).reshape(-1, 3),
    ]


@pytest.mark.parametrize("precision", [10, 12])
def test_table_text_is_percent_formatting(precision: int) -> None:
    for table in samples():
        assert table_text(table, precision) == plain(table, precision)


def test_table_text_shapes() -> None:
    assert table_text(np.zeros((0, 3))) == ""
    assert table_text(np.zeros((2, 0))) == "\n\n"
    assert table_text(np.array([[1.0, -2.5]], dtype=np.float32)) == "1,-2.5\n"
    with pytest.raises(ValueError, match="2-D"):
        table_text(np.zeros(3))


def test_write_csv_float_columns_as_row_by_row(tmp_path) -> None:  # noqa: ANN001
    values = np.array(AWKWARD)
    write_csv(tmp_path / "a.csv", {"x [m]": values, "y [s]": values[::-1].copy()})
    expected = "x [m],y [s]\n" + "".join(f"{a:.12g},{b:.12g}\n" for a, b in zip(values, values[::-1]))
    assert (tmp_path / "a.csv").read_text() == expected
