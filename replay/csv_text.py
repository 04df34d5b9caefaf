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
  mode 0, exponent form below 1e-4 or from 1e16): the correctly rounded ``P``-digit decimal
  for the least ``P`` that reads back as ``x``, found by bisection (``P`` digits reading back
  means ``P + 1`` do). Up to 15 digits as above, reading back ``N · 10^m`` being exact for
  ``N < 2^53`` (one correctly rounded operation on exact operands, Clinger's fast path); 16
  and 17 digits in 128-bit integers: ``x = m · 2^-s``, ``N = m · 10^k >> s`` rounded, and the
  remainder says whether ``N · 10^-k`` is within half the spacing of the doubles at ``x``;
- text columns as given (a small table of byte strings and a code per row).

A number the kernel cannot decide that way — a product too close to a half, an exponent outside
``±22``, for ``repr`` a power of two (its rounding interval is lopsided) or a magnitude outside
about 5e-4 … 9e15 needing 16 digits, a subnormal — is left as a NUL byte and its place
recorded; Python then formats those few and splices them in. ``tests/unit/test_csv_text.py``
compares with Python's own formatting on ties, edges and random bit patterns.
"""

from __future__ import annotations

import math
from typing import BinaryIO

import numpy as np

from estimator.jit import njit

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
_POW10_U64 = np.array([10**k for k in range(20)], dtype=np.uint64)
_TEN = np.uint64(10)
_ZERO = np.uint64(48)
_M32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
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
def _mul128(a: np.uint64, b: np.uint64) -> tuple[np.uint64, np.uint64]:
    """(high, low) 64-bit words of the 128-bit product ``a · b``."""
    a_lo, a_hi = a & _M32, a >> _S32
    b_lo, b_hi = b & _M32, b >> _S32
    p0, p1, p2, p3 = a_lo * b_lo, a_lo * b_hi, a_hi * b_lo, a_hi * b_hi
    mid = (p0 >> _S32) + (p1 & _M32) + (p2 & _M32)
    return p3 + (p1 >> _S32) + (p2 >> _S32) + (mid >> _S32), (p0 & _M32) | (mid << _S32)


_TIE = -1
"""_exact_digits status: ``a · 10^k`` is exactly half-way between two integers."""


@njit(cache=True)
def _exact_digits(a: float, p: int) -> tuple[int, int, bool, int]:
    """(N, X, reads back, status) for ``p`` ≤ 17 digits, in integers: ``a = m · 2^-s`` (53-bit
    ``m``, ``1 ≤ s ≤ 63``), ``N`` = ``m · 10^k >> s`` rounded (``k = p - 1 - X`` in 0..19), and
    ``N · 10^-k`` reads back as ``a`` when its distance to ``a``, ``d · 2^-s / 10^k``, is below
    half the spacing ``2^-s`` of the doubles there: ``2d < 10^k`` (``=`` too for an even ``m``).
    ``status`` 1 when decided, 0 outside those ranges, :data:`_TIE` on an exact tie (for a whole
    number ``a ≥ 10^p`` that is all it tells)."""
    f, ex = math.frexp(a)
    s = 53 - ex
    if s < 1 or s > 63:
        return 0, 0, False, 0
    m = np.uint64(f * 9007199254740992.0)  # f · 2^53, exact
    e = ((ex - 1) * 78913) >> 18
    if e < _E_MIN or e > _E_MAX:
        return 0, 0, False, 0
    if a >= _POW10_E[e + 1 - _E_MIN]:
        e += 1
    su = np.uint64(s)
    one = np.uint64(1)
    for _ in range(3):
        k = p - 1 - e
        if k < 0 and -k <= 17 and a < 9.2e18 and a == math.floor(a):  # a whole number: a tie?
            r = np.int64(a) % _POW10_INT[-k]
            return 0, 0, False, _TIE if r * 2 == _POW10_INT[-k] else 0
        if k < 0 or k > 19:
            return 0, 0, False, 0
        ten_k = _POW10_U64[k]
        hi, lo = _mul128(m, ten_k)
        if hi >> su:
            return 0, 0, False, 0  # N beyond 64 bits (cannot happen for p ≤ 17)
        n = (hi << (np.uint64(64) - su)) | (lo >> su)
        rem = lo & ((one << su) - one)
        half = one << (su - one)
        if rem == half:
            return 0, 0, False, _TIE
        d = rem
        if rem > half:
            n += one
            d = (one << su) - rem
        if n >= _POW10_U64[p]:
            e += 1
        elif n < _POW10_U64[p - 1]:
            e -= 1
        else:
            back = np.uint64(2) * d < ten_k or (np.uint64(2) * d == ten_k and (m & one) == 0)
            return np.int64(n), e, back, 1  # (int() of a uint64 stays unsigned)
    return 0, 0, False, 0


@njit(cache=True)
def _shortest_digits(a: float) -> tuple[int, int, int, bool]:
    """(N, X, P, ok): the fewest digits ``P`` whose nearest decimal ``N · 10^(X-P+1)`` reads back
    as ``a`` > 0 (Python's ``repr``); a binary search, as ``P`` digits reading back means ``P+1``
    do (not for a power of two, whose lower spacing is half its upper: below). ``ok`` False when
    undecided.

    A tie at ``P`` ≤ 15 digits (``a`` is a decimal of ``P + 1`` digits ending in 5) does not read
    back: both neighbours are half a unit of the ``P``-th digit away, more than 2^-53 · 10 · |a|."""
    f, _ = math.frexp(a)
    if f == 0.5:
        # a power of two: its exact decimal, when it has at most 15 digits (0.0625, 1024.0), as
        # no decimal of fewer digits is within 10^(X-14) > 2^-52 |a| of it; else undecided
        for p in range(1, 16):
            n, x, ok = _nearest_digits(a, p)
            m = x - p + 1
            if ok and -22 <= m <= 22:
                if (n * _POW10[m] if m >= 0 else n / _POW10[-m]) == a:  # an exact read-back
                    return n, x, p, True
            elif _exact_digits(a, p)[3] != _TIE:  # a tie does not read back (as below)
                return 0, 0, 0, False
        return 0, 0, 0, False
    lo, hi = 1, 17
    best_n, best_x, best_p = 0, 0, 0
    while lo < hi or best_p != lo:
        p = (lo + hi) // 2 if lo < hi else lo
        ok = False
        if p <= 15:
            n, x, ok = _nearest_digits(a, p)
            m = x - p + 1
            if ok and -22 <= m <= 22:
                back = (n * _POW10[m] if m >= 0 else n / _POW10[-m]) == a  # exact: n < 2^53
            else:
                ok = False
        if not ok:  # 16 or 17 digits, or a float product too close to a half
            n, x, back, status = _exact_digits(a, p)
            if status == _TIE and p <= 15:
                back = False
            elif status != 1:
                return 0, 0, 0, False
        if back:
            best_n, best_x, best_p = n, x, p
            hi = p
        elif lo < hi:
            lo = p + 1
        else:
            return 0, 0, 0, False  # 17 digits always read back: unreachable
    return best_n, best_x, best_p, True


@njit(cache=True)
def _rows_kernel(
    kinds: np.ndarray,
    numbers: np.ndarray,
    codes: np.ndarray,
    table: np.ndarray,
    table_start: np.ndarray,
    out: np.ndarray,
    hard: np.ndarray,
) -> tuple[int, int]:
    """Rows into ``out``, fields in ``kinds`` order, ``,`` between them, CRLF after each row:
    number fields (``%.Pg`` and :data:`REPR`) from ``numbers`` ((n, F) float64), :data:`TEXT`
    fields from ``codes`` ((n, T) into ``table``). Returns (bytes written, undecided numbers);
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
            v = numbers[i, f]
            f += 1
            if not math.isfinite(v):
                if p == REPR:  # nan, inf, -inf
                    if math.isnan(v):
                        out[pos], out[pos + 1], out[pos + 2] = 110, 97, 110
                    else:
                        if v < 0:
                            out[pos] = 45
                            pos += 1
                        out[pos], out[pos + 1], out[pos + 2] = 105, 110, 102
                    pos += 3
                continue  # %g: an empty field
            field = pos
            if v == 0.0 or v < 0.0:
                if math.copysign(1.0, v) < 0:  # -0.0 included
                    out[pos] = 45  # -
                    pos += 1
                if v == 0.0:
                    out[pos] = 48
                    pos += 1
                    if p == REPR:
                        out[pos] = 46
                        out[pos + 1] = 48
                        pos += 2
                    continue
            # the sd significant digits of N (trailing zeros dropped) and the exponent X of |v|;
            # exponent form when X < -4 or X ≥ sci_from; repr ends a whole number in ".0"
            a = abs(v)
            ok = a >= 2.2250738585072014e-308  # a subnormal is left to Python
            if ok:
                if p == REPR:
                    m, x, digits, ok = _shortest_digits(a)
                    sci_from = 16
                else:
                    m, x, ok = _nearest_digits(a, p)
                    if not ok:  # too close to a half for one float product: in integers
                        m, x, _, status = _exact_digits(a, p)
                        ok = status == 1
                    digits = p
                    sci_from = p
            if not ok:
                if n_hard < hard.shape[0]:
                    hard[n_hard] = i * n_float + f - 1
                n_hard += 1
                out[field] = _HARD
                pos = field + 1
                continue
            u = np.uint64(m)  # unsigned: C's division, not Python's floor (a new name: numba types a
            # name once, and int64 with uint64 would make it a float)
            sd = digits
            while sd > 1 and u % _TEN == 0:
                u //= _TEN
                sd -= 1
            if x < -4 or x >= sci_from:  # d.ddde±XX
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
                if p == REPR:
                    out[pos] = 46
                    out[pos + 1] = 48
                    pos += 2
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


def _python_text(v: float, kind: int) -> bytes:
    """What the kernel left undecided, formatted by Python itself (always finite)."""
    return (repr(v) if kind == REPR else f"{v:.{kind}g}").encode()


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
        self.float_kinds = [k for k in kinds if k != TEXT]
        self.floats = [
            np.asarray(c, dtype=np.float64) for c, k in zip(columns, kinds, strict=True) if k != TEXT
        ]
        self.codes, self.table, self.table_start = _text_table(
            [c for c, k in zip(columns, kinds, strict=True) if k == TEXT], self.n
        )
        text_width = int(np.max(np.diff(self.table_start))) if len(self.table_start) > 1 else 0
        self.row_max = len(self.floats) * (_FIELD_MAX + 1) + self.codes.shape[1] * (text_width + 1) + 2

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
        args = (self.kinds, numbers, codes, self.table, self.table_start, out)
        size, n_hard = _rows_kernel(*args, hard)
        if n_hard > len(hard):  # many undecided numbers (subnormals, say): again with room for all
            hard = np.empty(n_hard, dtype=np.int64)
            size, n_hard = _rows_kernel(*args, hard)
        if not n_hard:
            return out[:size]
        f = numbers.shape[1]
        fixes = [
            _python_text(float(numbers[k // f, k % f]), self.float_kinds[k % f])
            for k in hard[:n_hard].tolist()
        ]
        text = memoryview(out)
        pieces, prev = [], 0
        for at, fix in zip(np.flatnonzero(out[:size] == _HARD).tolist(), fixes, strict=True):
            pieces += [text[prev:at], fix]
            prev = at + 1
        pieces.append(text[prev:size])
        return b"".join(pieces)


def csv_rows(columns: list[np.ndarray], kinds: list[int]) -> bytes:
    """All rows of ``columns`` as CSV bytes (see :class:`CsvBlock`); a large table is better
    written to its file with :meth:`CsvBlock.write`, a block of rows at a time."""
    block = CsvBlock(columns, kinds)
    return block.rows(0, block.n)


__all__ = ["BLOCK_ROWS", "REPR", "TEXT", "CsvBlock", "csv_rows", "warm_up"]


def native_calls() -> list[tuple]:
    """The kernel :class:`CsvBlock` calls, with arguments of the types it makes (est.csv's: float and
    text columns), for ``python -m estimator.native.build``."""
    block = CsvBlock([np.array([0.5, -1e-7]), np.array(["a", "b"])], [REPR, TEXT])
    out, hard = np.empty(2 * block.row_max, dtype=np.uint8), np.empty(64, dtype=np.int64)
    args = (block.kinds, np.empty((2, 1)), block.codes[0:2], block.table, block.table_start, out, hard)
    return [(_rows_kernel, args)]


def warm_up() -> None:
    """Compile the kernel (or load it from numba's cache): ``python -m replay.csv_text``, as ``make`` does."""
    csv_rows([np.array([0.5, -1e-7]), np.array([1.25, math.nan]), np.array(["a", "b"])], [REPR, 9, TEXT])


if __name__ == "__main__":  # the module's own kernels, not __main__'s (numba caches them by module)
    from replay.csv_text import warm_up as _warm_up

    _warm_up()
