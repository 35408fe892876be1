"""A table of floats as CSV text, byte for byte what ``"%.10g"`` formatting gives, compiled.

The time series a reproduction writes hold about 11 million values; Python's ``%`` costs
about 170 ns a value (correctly rounded decimal conversion, one value at a time), 1.9 s of
CPU. Here a compiled loop finds each value's digits and writes them, and hands the values
it cannot decide exactly back to Python's own formatting, so that the text is the same:

- A value ``a`` is scaled to ``s = a * 10**k`` with ``10**(p - 1) <= s < 10**p`` for ``p``
  significant digits, in one correctly rounded operation (``10**|k|`` is exact for
  ``|k| <= 22``), or two for ``22 < |k| <= 44`` (by ``10**22``, then the rest), so ``s``
  is within ``10**p * 2**-52`` of the exact product (one rounding: half that). Its ``p``
  digits are ``s`` rounded to an integer, unless its fraction is within ``10**p * 2**-50``
  of one half, where the exact product could round either way (or is an exact tie, which
  ``%g`` rounds to even).
- Those values, the ones whose ``k`` is out of that range (below about ``1e-35`` or above
  ``1e53`` at 10 digits, subnormals among them), NaN and the infinities are formatted by
  Python's ``"%.*g"`` and copied in.

The rest follows ``%g``'s rules: fixed notation for a decimal exponent from -4 to ``p - 1``,
otherwise ``d.ddde+XX``; trailing zeros and a bare decimal point removed; ``-0`` for
negative zero. ``tests/test_csvtext.py`` compares the bytes with ``%`` formatting on
awkward values. With ``FAMSIM_NOJIT=1`` (nothing compiled) the text is made by ``%`` as a
whole (the same bytes; an interpreted loop would take minutes).
"""

from __future__ import annotations

import numpy as np

from famsim._jit import JIT_ENABLED, njit

_POWERS_OF_TEN = np.array([10.0**k for k in range(23)])
"""``10**k`` for ``k = 0..22``: every one exactly a double."""


@njit
def _scaled(a, k, powers):  # noqa: ANN001, ANN202 - floats
    """``a * 10**k`` for ``|k| <= 44``: one correctly rounded operation for ``|k| <= 22``, two beyond."""
    if k >= 0:
        return a * powers[k] if k <= 22 else (a * powers[22]) * powers[k - 22]
    return a / powers[-k] if k >= -22 else (a / powers[22]) / powers[-k - 22]


@njit(inline="never")
def _digits(values, precision, powers):  # noqa: ANN001, ANN202 - arrays
    """Each value's ``precision`` digits as an integer and its decimal exponent, and whether
    they were decided here (zero is, with digits 0)."""
    count = values.shape[0]
    mantissa = np.zeros(count, dtype=np.int64)
    exponent = np.zeros(count, dtype=np.int64)
    decided = np.zeros(count, dtype=np.bool_)
    lower = powers[precision - 1]
    upper = powers[precision]
    band = upper * 2.0**-50
    smallest = np.int64(10) ** (precision - 1)
    largest = np.int64(10) ** precision
    for i in range(count):
        x = values[i]
        if x == 0.0:
            decided[i] = True
            continue
        if not np.isfinite(x):
            continue
        a = abs(x)
        e = int(np.floor(np.log10(a)))
        k = precision - 1 - e
        if k > 44 or k < -44:
            continue
        scaled = _scaled(a, k, powers)
        # log10 can be one off next to a power of ten: one step back (the rounding below
        # settles a scaled value that lands on the other side of the range)
        step = 1 if scaled >= upper else (-1 if scaled < lower else 0)
        if step:
            e += step
            k -= step
            if k > 44 or k < -44:
                continue
            scaled = _scaled(a, k, powers)
        whole = np.floor(scaled)
        fraction = scaled - whole
        if abs(fraction - 0.5) <= band:
            continue  # the exact value may round either way: Python decides
        m = np.int64(whole) + (1 if fraction > 0.5 else 0)
        if m == largest:
            m = smallest
            e += 1
        if m < smallest or m > largest:
            continue
        mantissa[i] = m
        exponent[i] = e
        decided[i] = True
    return mantissa, exponent, decided


@njit(inline="never")
def _write(values, mantissa, exponent, decided, extra, offsets, columns, precision, out):  # noqa: ANN001, ANN202
    """The text of ``values`` (rows of ``columns``) into ``out``: its length in bytes."""
    position = 0
    undecided = 0
    column = 0
    digits = np.empty(precision, dtype=np.uint8)
    for i in range(values.shape[0]):
        if not decided[i]:
            for j in range(offsets[undecided], offsets[undecided + 1]):
                out[position] = extra[j]
                position += 1
            undecided += 1
        else:
            if np.signbit(values[i]):
                out[position] = 45  # "-"
                position += 1
            m = mantissa[i]
            if m == 0:
                out[position] = 48
                position += 1
            else:
                for j in range(precision - 1, -1, -1):
                    quotient = m // 10  # one division a digit (m is positive)
                    digits[j] = 48 + (m - 10 * quotient)
                    m = quotient
                kept = precision
                while kept > 1 and digits[kept - 1] == 48:
                    kept -= 1
                e = exponent[i]
                if -4 <= e < precision:
                    if e >= 0:
                        for j in range(e + 1):
                            out[position] = digits[j]
                            position += 1
                        if kept > e + 1:
                            out[position] = 46  # "."
                            position += 1
                            for j in range(e + 1, kept):
                                out[position] = digits[j]
                                position += 1
                    else:
                        out[position] = 48
                        out[position + 1] = 46
                        position += 2
                        for _ in range(-e - 1):
                            out[position] = 48
                            position += 1
                        for j in range(kept):
                            out[position] = digits[j]
                            position += 1
                else:
                    out[position] = digits[0]
                    position += 1
                    if kept > 1:
                        out[position] = 46
                        position += 1
                        for j in range(1, kept):
                            out[position] = digits[j]
                            position += 1
                    out[position] = 101  # "e"
                    out[position + 1] = 45 if e < 0 else 43
                    position += 2
                    size = abs(e)
                    if size >= 100:
                        out[position] = 48 + size // 100
                        position += 1
                    out[position] = 48 + (size // 10) % 10
                    out[position + 1] = 48 + size % 10
                    position += 2
        column += 1
        if column == columns:  # "\n" after a row, "," between values
            out[position] = 10
            column = 0
        else:
            out[position] = 44
        position += 1
    return position


def table_text(table: np.ndarray, precision: int = 10) -> str:
    """The rows of the 2-D ``table`` as CSV lines, each value as ``"%.{precision}g"`` formats
    it, values separated by ``","``, each row ended by ``"\\n"`` (``np.savetxt``'s text with
    ``fmt="%.10g", delimiter=","``). ``precision`` is 1 to 15 significant digits."""
    table = np.asarray(table, dtype=np.float64)
    if table.ndim != 2:
        raise ValueError(f"table_text takes a 2-D table, got {table.ndim} dimensions")
    if not 1 <= precision <= 15:
        raise ValueError(f"precision must be 1 to 15 significant digits, got {precision}")
    rows, columns = table.shape
    if columns == 0:
        return "\n" * rows
    if rows == 0:
        return ""
    if not JIT_ENABLED:
        row = ",".join([f"%.{precision}g"] * columns) + "\n"
        return (row * rows) % tuple(table.ravel().tolist())
    values = np.ascontiguousarray(table).reshape(-1)
    mantissa, exponent, decided = _digits(values, precision, _POWERS_OF_TEN)
    left = values[~decided].tolist()
    texts = [(f"%.{precision}g" % value).encode("ascii") for value in left]
    offsets = np.zeros(len(texts) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum([len(text) for text in texts], dtype=np.int64)
    # read-only whether empty or not: one compiled version of _write
    extra = np.frombuffer(b"".join(texts), dtype=np.uint8)
    out = np.empty(values.shape[0] * (precision + 8) + extra.shape[0], dtype=np.uint8)
    length = _write(values, mantissa, exponent, decided, extra, offsets, columns, precision, out)
    return out[:length].tobytes().decode("ascii")
