"""Columns of numbers → CSV text in one compiled pass, byte for byte as Python's ``%.Pg`` and ``repr``.

A CSV of a whole flight is millions of numbers; Python's ``%`` formats one in ~200 ns, which made
writing est.csv slower than estimating it. :func:`csv_rows` writes the rows of a block of columns
into one byte buffer with a numba kernel instead, and produces exactly what Python would:

- ``%.Pg`` (C's printf, ``P`` significant digits, trailing zeros removed, exponent form below
  1e-4 or from ``10**P``, at least two exponent digits): the ``P``-digit integer ``N`` nearest to
  ``|x| · 10^k`` is one IEEE multiply or divide by an exact power of ten (``|k| ≤ 22``), whose
  result is within half an ulp of the exact product, so rounding it gives the exact ``N``
  unless the exact product lies within a few ulps of a half (a tie, or too close to call);
- ``repr`` (the shortest digits that read back as the same double, Steele & White / Gay's
  mode 0, exponent form below 1e-4 or from 1e16): the correctly rounded ``P``-digit decimal for
  ``P = 1, 2, …, 15``, the first that reads back as ``x``; reading back ``N · 10^m`` is exact
  (one correctly rounded operation on exact operands, Clinger's fast path) for ``N < 2^53``;
- text columns as given (a small table of byte strings and a code per row).

A number the kernel cannot decide that way — a product too close to a half, an exponent outside
``±22``, more than 15 digits for ``repr``, a power of two for ``repr`` (its rounding interval is
lopsided), a subnormal — is left as a NUL byte and its place recorded; Python then formats
those few (about one in a million random doubles) and splices them in. ``tests/unit/test_csv_text.py``
compares with Python's own formatting on millions of values, ties and edges included.
"""

from __future__ import annotations

import math
from typing import BinaryIO

import numpy as np
from numba import njit

REPR = 0
"""Column kind: Python's ``repr`` of the float (``time_s`` of est.csv)."""
TEXT = -1
"""Column kind: text, a code per row into a table of byte strings."""

_POW10 = np.array([10.0**k for k in range(23)])
"""10^0 … 10^22, each exact in binary64."""
_POW10_INT = np.array([10**k for k in range(18)], dtype=np.int64)
_E_MIN, _E_MAX = -23, 38
"""Decimal exponents the kernel formats: ``p - 1 - X`` within ±22 for every ``p`` ≤ 17."""
_POW10_E = np.array([10.0**k for k in range(_E_MIN, _E_MAX + 2)])
"""10^k near enough for the first guess of ``X`` (the search corrects a guess one off)."""
_REL_ERROR = 2.0**-51
"""Four times the relative error bound of one correctly rounded operation (2^-53)."""
_TEN = np.uint64(10)
_ZERO = np.uint64(48)
"""Unsigned constants: numba makes a float of an unsigned and a signed integer."""
_HARD = 0
"""The byte left where Python formats the number."""
BLOCK_ROWS = 4096
"""Rows formatted per kernel call by :meth:`CsvBlock.write` (its work buffer: ~3 MB for est.csv)."""
_FIELD_MAX = 24
"""Bytes of the widest ``%.Pg`` field: '-1.2345678901234567e-308'."""


@njit(cache=True)
def _nearest_digits(a: float, p: int) -> tuple[int, int, bool]:
    """(N, X, ok): ``a`` > 0 rounded to ``p`` significant digits is ``N · 10^(X-p+1)``, with
    ``10^(p-1) ≤ N < 10^p``; ``ok`` False when one IEEE operation cannot decide it exactly."""
    _, ex = math.frexp(a)  # a in [2^(ex-1), 2^ex)
    e = ((ex - 1) * 78913) >> 18  # floor((ex - 1) log10 2): X or X - 1
    if e < _E_MIN or e > _E_MAX:
        return 0, 0, False
    if a >= _POW10_E[e + 1 - _E_MIN]:
        e += 1
    top = _POW10_INT[p]
    for _ in range(3):  # a guess one off, or rounding that carries to 10^p, is corrected
        k = p - 1 - e
        if k > 22 or k < -22:
            return 0, 0, False
        y = a * _POW10[k] if k >= 0 else a / _POW10[-k]
        whole = math.floor(y)
        frac = y - whole
        if abs(frac - 0.5) <= y * _REL_ERROR:
            return 0, 0, False
        n = int(whole) + (1 if frac > 0.5 else 0)
        if n >= top:
            e += 1
        elif n * 10 < top:
            e -= 1
        else:
            return n, e, True
    return 0, 0, False


@njit(cache=True)
def _rows_kernel(
    kinds: np.ndarray,
    numbers: np.ndarray,
    codes: np.ndarray,
    table: np.ndarray,
    table_start: np.ndarray,
    text: np.ndarray,
    text_start: np.ndarray,
    out: np.ndarray,
    hard: np.ndarray,
) -> tuple[int, int]:
    """Rows into ``out``, fields in ``kinds`` order, ``,`` between them, CRLF after each row:
    ``%.Pg`` fields from ``numbers`` ((n, F) float64), :data:`TEXT` fields from ``codes`` ((n, T)
    into ``table``), :data:`REPR` fields already formatted (``text`` bytes, the row's field ``r``
    at ``text_start[r, i] .. text_start[r, i+1]``). Returns (bytes written, undecided numbers);
    ``hard`` gets each undecided number's flat index ``row · F + column``.

    One function on purpose: numba counts references to an array passed to a helper, which cost
    more than the formatting itself.
    """
    n = numbers.shape[0]
    n_float = numbers.shape[1]
    pos = 0
    n_hard = 0
    for i in range(n):
        f = 0
        t = 0
        r = 0
        for j in range(kinds.shape[0]):
            if j:
                out[pos] = 44  # ,
                pos += 1
            p = kinds[j]
            if p == TEXT:
                c = codes[i, t]
                for b in range(table_start[c], table_start[c + 1]):
                    out[pos] = table[b]
                    pos += 1
                t += 1
                continue
            if p == REPR:
                for b in range(text_start[r, i], text_start[r, i + 1]):
                    out[pos] = text[b]
                    pos += 1
                r += 1
                continue
            # %.{p}g: the p-digit N and exponent X of |v|, trailing zeros dropped (sd digits left)
            v = numbers[i, f]
            f += 1
            if not math.isfinite(v):
                continue
            field = pos
            if v == 0.0 or v < 0.0:
                if math.copysign(1.0, v) < 0:  # -0.0 included
                    out[pos] = 45  # -
                    pos += 1
                if v == 0.0:
                    out[pos] = 48
                    pos += 1
                    continue
            a = abs(v)
            ok = a >= 2.2250738585072014e-308  # a subnormal is left to Python
            if ok:
                m, x, ok = _nearest_digits(a, p)
            if not ok:
                if n_hard < hard.shape[0]:
                    hard[n_hard] = i * n_float + f - 1
                n_hard += 1
                out[field] = _HARD
                pos = field + 1
                continue
            u = np.uint64(m)  # unsigned: C's division, not Python's floor (a new name: numba types a
            # name once, and int64 with uint64 would make it a float)
            sd = p
            while sd > 1 and u % _TEN == 0:
                u //= _TEN
                sd -= 1
            if x < -4 or x >= p:  # d.ddde±XX
                if sd > 1:
                    for b in range(pos + sd, pos + 1, -1):
                        out[b] = _ZERO + u % _TEN
                        u //= _TEN
                    out[pos + 1] = 46  # .
                    out[pos] = _ZERO + u
                    pos += sd + 1
                else:
                    out[pos] = _ZERO + u
                    pos += 1
                out[pos] = 101  # e
                out[pos + 1] = 45 if x < 0 else 43  # - +
                pos += 2
                x = abs(x)
                if x >= 100:
                    out[pos] = 48 + x // 100
                    pos += 1
                out[pos] = 48 + (x // 10) % 10
                out[pos + 1] = 48 + x % 10
                pos += 2
            elif x < 0:  # 0.000ddd
                out[pos] = 48
                out[pos + 1] = 46
                for b in range(pos + 2, pos + 1 - x):
                    out[b] = 48
                pos += 1 - x + sd
                for b in range(pos - 1, pos - 1 - sd, -1):
                    out[b] = _ZERO + u % _TEN
                    u //= _TEN
            elif sd <= x + 1:  # ddd000
                for b in range(pos + sd, pos + x + 1):
                    out[b] = 48
                for b in range(pos + sd - 1, pos - 1, -1):
                    out[b] = _ZERO + u % _TEN
                    u //= _TEN
                pos += x + 1
            else:  # ddd.ddd
                dot = pos + x + 1
                for b in range(pos + sd, dot, -1):
                    out[b] = _ZERO + u % _TEN
                    u //= _TEN
                out[dot] = 46
                for b in range(dot - 1, pos - 1, -1):
                    out[b] = _ZERO + u % _TEN
                    u //= _TEN
                pos += sd + 1
        out[pos] = 13
        out[pos + 1] = 10
        pos += 2
    return pos, n_hard


def _text_table(columns: list[np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Text columns → (codes (n, T) int64, table bytes, table offsets) over their distinct values."""
    if not columns:
        return np.zeros((n, 0), dtype=np.int64), np.zeros(1, dtype=np.uint8), np.zeros(1, dtype=np.int64)
    words: list[bytes] = []
    codes = []
    for col in columns:
        uniq, inverse = np.unique(np.asarray(col).astype(str), return_inverse=True)
        codes.append(inverse.astype(np.int64) + len(words))
        words += [w.encode() for w in uniq.tolist()]
    if any(b"\0" in w or b"," in w or b"\r" in w or b"\n" in w for w in words):
        raise ValueError("CsvBlock: a text field holds a NUL, comma or line break")
    start = np.zeros(len(words) + 1, dtype=np.int64)
    start[1:] = np.cumsum([len(w) for w in words])
    table = np.frombuffer(b"".join(words) or b"\0", dtype=np.uint8)
    return np.stack(codes, axis=1), table, start


def _repr_fields(columns: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """``repr`` of each float of ``columns`` (Python's own: the shortest digits that read back,
    which the kernel cannot find exactly beyond 15 digits) → (bytes, offsets (R, n+1))."""
    texts, starts, base = [], [], 0
    for col in columns:
        words = list(map(repr, col.tolist()))
        joined = "".join(words).encode()
        start = np.empty(len(words) + 1, dtype=np.int64)
        start[0] = base
        np.cumsum(np.fromiter(map(len, words), dtype=np.int64, count=len(words)), out=start[1:])
        start[1:] += base
        texts.append(joined)
        starts.append(start)
        base += len(joined)
    text = np.frombuffer(b"".join(texts) or b"\0", dtype=np.uint8)
    return text, (np.stack(starts) if starts else np.zeros((0, 1), dtype=np.int64))


class CsvBlock:
    """A table of columns ready to be written as CSV rows: :meth:`write` writes them to a file,
    :meth:`rows` formats rows ``first..end-1``.

    Args:
        columns: each a 1-D array of the same length: float columns (converted to float64) or
            text columns (any array of strings, kind :data:`TEXT`).
        kinds: per column :data:`REPR`, :data:`TEXT` or ``P`` (1..17) for ``%.Pg``; a
            non-finite number in a ``%.Pg`` column is an empty field (``repr`` writes ``nan``,
            ``inf``, ``-inf``).
    """

    def __init__(self, columns: list[np.ndarray], kinds: list[int]):
        if len(columns) != len(kinds) or not columns:
            raise ValueError("CsvBlock: one kind per column, at least one column")
        lengths = {len(c) for c in columns}
        if len(lengths) != 1:
            raise ValueError(f"CsvBlock: columns of different lengths {sorted(lengths)}")
        if any(not (k in (REPR, TEXT) or 1 <= k <= 17) for k in kinds):
            raise ValueError(f"CsvBlock: kinds {kinds} (0 = repr, -1 = text, 1..17 = %.Pg)")
        self.n = lengths.pop()
        self.kinds = np.asarray(kinds, dtype=np.int64)
        self.g_digits = [k for k in kinds if k > 0]
        self.floats = [np.asarray(c, dtype=np.float64) for c, k in zip(columns, kinds, strict=True) if k > 0]
        self.reprs = [
            np.asarray(c, dtype=np.float64) for c, k in zip(columns, kinds, strict=True) if k == REPR
        ]
        self.codes, self.table, self.table_start = _text_table(
            [c for c, k in zip(columns, kinds, strict=True) if k == TEXT], self.n
        )
        text_width = int(np.max(np.diff(self.table_start))) if len(self.table_start) > 1 else 0
        self.row_max = (
            (len(self.g_digits) + len(self.reprs)) * (_FIELD_MAX + 1)
            + self.codes.shape[1] * (text_width + 1)
            + 2
        )

    def rows(self, first: int, end: int) -> bytes:
        """Rows ``first .. end-1`` as bytes (CRLF line ends)."""
        return bytes(self._format(first, end, None))

    def write(self, fh: BinaryIO, block_rows: int = BLOCK_ROWS) -> int:
        """Write every row to the binary file ``fh``, ``block_rows`` at a time (one work buffer
        of ``block_rows · row_max`` bytes); returns the bytes written."""
        buffer = np.empty(min(self.n, block_rows) * self.row_max, dtype=np.uint8)
        written = 0
        for first in range(0, self.n, block_rows):
            text = self._format(first, min(self.n, first + block_rows), buffer)
            fh.write(text)
            written += len(text)
        return written

    def _format(self, first: int, end: int, buffer: np.ndarray | None) -> bytes | np.ndarray:
        """Rows ``first .. end-1``: a view of ``buffer`` (valid until its next use) or bytes."""
        rows = end - first
        if rows <= 0:
            return b""
        need = rows * self.row_max
        out = buffer if buffer is not None and len(buffer) >= need else np.empty(need, dtype=np.uint8)
        hard = np.empty(max(64, rows // 16), dtype=np.int64)
        numbers = np.empty((rows, len(self.floats)))  # the block's rows, the row's numbers together
        for j, col in enumerate(self.floats):
            numbers[:, j] = col[first:end]
        codes = self.codes[first:end]
        text, text_start = _repr_fields([c[first:end] for c in self.reprs])
        args = (self.kinds, numbers, codes, self.table, self.table_start, text, text_start, out)
        size, n_hard = _rows_kernel(*args, hard)
        if n_hard > len(hard):  # many undecided numbers (subnormals, say): again with room for all
            hard = np.empty(n_hard, dtype=np.int64)
            size, n_hard = _rows_kernel(*args, hard)
        if not n_hard:
            return out[:size]
        f = numbers.shape[1]
        fixes = [
            f"{float(numbers[k // f, k % f]):.{self.g_digits[k % f]}g}".encode()
            for k in hard[:n_hard].tolist()
        ]
        parts = out[:size].tobytes().split(b"\0")
        pieces = [parts[0]]
        for fix, part in zip(fixes, parts[1:], strict=True):
            pieces += [fix, part]
        return b"".join(pieces)


def csv_rows(columns: list[np.ndarray], kinds: list[int]) -> bytes:
    """All rows of ``columns`` as CSV bytes (see :class:`CsvBlock`); a large table is better
    written to its file with :meth:`CsvBlock.write`, a block of rows at a time."""
    block = CsvBlock(columns, kinds)
    return block.rows(0, block.n)


__all__ = ["BLOCK_ROWS", "REPR", "TEXT", "CsvBlock", "csv_rows", "warm_up"]


def warm_up() -> None:
    """Compile the kernel (or load it from numba's cache): ``python -m replay.csv_text``, as ``make`` does."""
    csv_rows([np.array([0.5, -1e-7]), np.array([1.25, math.nan]), np.array(["a", "b"])], [REPR, 9, TEXT])


if __name__ == "__main__":  # the module's own kernels, not __main__'s (numba caches them by module)
    from replay.csv_text import warm_up as _warm_up

    _warm_up()
