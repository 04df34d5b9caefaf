"""replay.csv_text: the compiled CSV formatter writes exactly what Python's ``%.Pg`` and ``repr`` write."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from replay.csv_text import REPR, TEXT, CsvBlock, csv_rows


def _python_rows(columns, kinds) -> bytes:
    """The same rows formatted by Python, one value at a time (the independent truth)."""
    lines = []
    for i in range(len(columns[0])):
        fields = []
        for col, kind in zip(columns, kinds, strict=True):
            v = col[i]
            if kind == TEXT:
                fields.append(str(v))
            elif kind == REPR:
                fields.append(repr(float(v)))
            else:
                fields.append(f"{float(v):.{kind}g}" if math.isfinite(v) else "")
        lines.append(",".join(fields) + "\r\n")
    return "".join(lines).encode()


def _hard_values(rng, n: int) -> np.ndarray:
    """Doubles that stress a formatter: every magnitude, ties at 7 and 9 digits, short decimals,
    powers of ten and two and their neighbours, subnormals, ±0, NaN, ±inf."""
    parts = [
        rng.normal(0, 1, n) * 10.0 ** rng.integers(-40, 40, n),  # any magnitude (some beyond ±22)
        rng.integers(1, 10**9, n) * 10.0 + 5.0,  # %.9g ties (exact halves)
        (rng.integers(0, 10**7, n) * 10.0 + 5) / 10.0 ** rng.integers(0, 12, n),  # near-ties
        np.round(rng.normal(0, 100, n) * 1e4) / 1e4,  # short decimals
        rng.integers(0, 10**9, n) * 1e-6,  # vehicle times in µs
        np.arange(n) * 0.0025,
    ]
    edges = [0.0, -0.0, math.nan, math.inf, -math.inf, 5e-324, -2.2e-308, 2.2250738585072014e-308]
    edges += [1.7976931348623157e308, 0.1, 0.5, 1e16, 1e15, 9.9999999995, 9.999999995, 99999999.95]
    for k in range(-30, 31):
        for x in (10.0**k, 2.0**k):
            edges += [x, -x, np.nextafter(x, 0), np.nextafter(x, np.inf)]
    values = np.concatenate(parts + [np.array(edges, dtype=np.float64)])
    rng.shuffle(values)
    return values


@pytest.mark.parametrize("digits", [1, 3, 7, 9, 12, 15, 17])
def test_g_format_is_pythons(digits):
    rng = np.random.default_rng(digits)
    values = _hard_values(rng, 40_000)
    assert csv_rows([values], [digits]) == _python_rows([values], [digits])


def test_repr_is_pythons():
    """The shortest round-trip digits, 1 to 17 of them (16 and 17 in exact integers): vehicle times
    in µs and ms, a 400 Hz clock, random magnitudes, random bit patterns, whole numbers, powers
    of two, and the edges."""
    rng = np.random.default_rng(17)
    n = 60_000
    mantissas = rng.integers(1, 2**52, n, dtype=np.int64) | (1 << 52)
    values = np.concatenate(
        [
            rng.integers(0, 10**10, n) * 1e-6,
            rng.integers(0, 10**8, n) * 1e-3,
            np.arange(n) / 400.0,
            mantissas.astype(np.float64) * 2.0 ** rng.integers(-75, 20, n).astype(np.float64),
            np.frombuffer(rng.integers(0, 2**63, n, dtype=np.int64).tobytes(), dtype=np.float64),
            -_hard_values(rng, 2_000),
            np.arange(5_000) * 5.0,  # whole numbers with a tie at fewer digits: 15.0, 125.0
            2.0 ** np.arange(-60.0, 70.0),
        ]
    )
    assert csv_rows([values], [REPR]) == _python_rows([values], [REPR])


def test_a_table_of_every_kind_is_pythons_row_for_row():
    rng = np.random.default_rng(15)
    n = 30_000
    columns = [
        rng.random(n) * 1e5,  # repr
        _hard_values(rng, n)[:n],
        rng.choice(["pad", "boost", "coast", "drogue"], n),
        _hard_values(rng, n)[:n],
        np.where(rng.random(n) < 0.3, np.nan, rng.normal(0, 50, n)),
    ]
    specials = [math.nan, math.inf, -math.inf, -0.0, 0.0, 5e-324, 0.5]
    columns[0][::97] = np.resize(specials, len(columns[0][::97]))
    kinds = [REPR, 9, TEXT, 7, 7]
    block = CsvBlock(columns, kinds)
    ours = io.BytesIO()
    assert block.write(ours, block_rows=4096) == len(ours.getvalue())
    assert ours.getvalue() == block.rows(0, n)
    ours = ours.getvalue()
    assert ours == _python_rows(columns, kinds)


def test_a_block_of_undecided_numbers_only():
    """Every number left to Python (subnormals, ties): more than the kernel's first record holds."""
    n = 5_000
    values = np.concatenate([np.full(n, 5e-324), np.arange(n) * 10.0 + 0.5e9 + 5.0])
    assert csv_rows([values, values[::-1]], [9, 9]) == _python_rows([values, values[::-1]], [9, 9])


def test_empty_and_bad_tables():
    assert csv_rows([np.zeros(0), np.array([], dtype=str)], [9, TEXT]) == b""
    with pytest.raises(ValueError, match="different lengths"):
        CsvBlock([np.zeros(2), np.zeros(3)], [9, 9])
    with pytest.raises(ValueError, match="kinds"):
        CsvBlock([np.zeros(2)], [18])
    with pytest.raises(ValueError, match="comma"):
        CsvBlock([np.array(["a,b", "c"])], [TEXT])
