"""Blocks of float rows as CSV text, exactly as Python's ``'%.9g' % value`` writes them,
compiled with numba (ahead of time by :mod:`autopilot.aot.native` once that is built, else by
numba's JIT).

Python formats a float through its correctly rounded ``dtoa``: ~0.13 µs a value, 6–10 µs a
48-column row, more than the rest of a control tick.  :func:`format_block` writes a whole
block of rows into a byte buffer in one compiled call at a few tens of ns a value.

How it stays byte-identical to ``%.9g``: a value ``x`` is scaled to ``m = |x|·10^(8−e)``
with ``1e8 ≤ m < 1e9`` (``10^k`` is exact as a double for ``k ≤ 22``; beyond, two exact
factors are used, so ``m`` carries at most two roundings, an error below 2.3e-7 on
``m < 1e9``) and rounded to 9 digits.  Only when ``m``'s fraction lies within 1e-6 of one
half can that rounding differ from the exact one; such a row — and any row with a value
outside ``1e-36 ≤ |x| ≤ 1e50`` (subnormals among them) or a non-finite one — is flagged,
and :class:`BlockFormatter` formats that row with Python's own ``%`` instead.
``tests/test_csvformat.py`` compares the two on millions of values chosen to hit every
branch.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from autopilot.tick import native

#: The native module (autopilot.aot.native: format_block compiled ahead of time, numba not
#: imported), or None: then numba's JIT.
_NATIVE = native.load()
_compile, _mode = native.compiler(nogil=True)
#: Whether format_block is compiled (natively or by numba's JIT; not with
#: NUMBA_DISABLE_JIT=1 or without numba, where Python's own ``%`` is the faster writer).
COMPILED: bool = _mode != "interpreted"


#: The widest value: "-1.23456789e-100" and a separator.
MAX_VALUE_CHARS = 17

POW10 = np.array([10.0**k for k in range(23)])  # all exact in binary64
#: "0000" … "9999": four digits a row (two table look-ups give a value's nine digits).
QUADS = np.frombuffer("".join(f"{i:04d}" for i in range(10000)).encode(),
                       dtype=np.uint8).reshape(10000, 4).copy()


@_compile
def format_block(block: NDArray[np.float64], n_rows: int, out: NDArray[np.uint8],
                 row_end: NDArray[np.int64], pow10: NDArray[np.float64],
                 quads: NDArray[np.uint8]) -> int:
    """Rows ``block[:n_rows]`` as CSV lines into ``out``; ``row_end[i]`` is where row i's
    line ends, or −1 when that row must be formatted by Python (nothing of it is kept).
    Returns the number of bytes written.  ``out`` must hold ``n_rows · (17 · ncols + 1)``.

    One function with no calls inside the loop: a compiled call with array arguments
    pays their reference counting (~0.15 µs) on every value.
    """
    pos = 0
    ncols = block.shape[1]
    d = np.empty(9, dtype=np.uint8)  # one value's nine digits, most significant first
    for i in range(n_rows):
        start = pos
        ok = True
        for j in range(ncols):
            if j > 0:
                out[pos] = 44  # ','
                pos += 1
            x = block[i, j]
            if x == 0.0:
                if math.copysign(1.0, x) < 0.0:
                    out[pos] = 45  # '-'
                    pos += 1
                out[pos] = 48
                pos += 1
                continue
            a = abs(x)
            if not (1e-36 <= a <= 1e50):  # also NaN; Python formats these
                ok = False
                break
            # decimal exponent from the binary one (within one; corrected below)
            e = math.floor((math.frexp(a)[1] - 1) * 0.30102999566398120)
            m = 0.0
            for _ in range(3):
                k = 8 - e
                # one exact power of ten (≤ 22), or two: one rounding more
                if k > 22:
                    m = (a * 1e22) * pow10[k - 22]
                elif k >= 0:
                    m = a * pow10[k]
                elif k >= -22:
                    m = a / pow10[-k]
                else:
                    m = (a / 1e22) / pow10[-k - 22]
                if m < 1e8:
                    e -= 1
                elif m >= 1e9:
                    e += 1
                else:
                    break
            if not (1e8 <= m < 1e9):
                ok = False
                break
            fl = math.floor(m)
            frac = m - fl  # exact: m < 2**30
            if abs(frac - 0.5) < 1e-6:  # the one rounding of m may have crossed a tie
                ok = False
                break
            n = fl + (1 if frac > 0.5 else 0)
            if n >= 1000000000:  # 999999999.7 → 1.00000000e(e+1)
                n = 100000000
                e += 1
            hi = n // 10000  # 10000 … 99999
            lo = n - hi * 10000
            top = hi // 10000  # the first digit, 1 … 9
            mid = hi - top * 10000
            d[0] = 48 + top
            d[1], d[2], d[3], d[4] = quads[mid, 0], quads[mid, 1], quads[mid, 2], quads[mid, 3]
            d[5], d[6], d[7], d[8] = quads[lo, 0], quads[lo, 1], quads[lo, 2], quads[lo, 3]
            last = 8  # the last of the nine digits that is not a trailing zero
            while last > 0 and d[last] == 48:
                last -= 1
            if x < 0.0:
                out[pos] = 45
                pos += 1
            if -4 <= e < 9:  # fixed notation, 8 − e decimals, trailing zeros dropped
                if e < 0:
                    out[pos] = 48
                    out[pos + 1] = 46  # '.'
                    pos += 2
                    for _ in range(-e - 1):
                        out[pos] = 48
                        pos += 1
                for q in range(last + 1):
                    if q == e + 1 and e >= 0:
                        out[pos] = 46
                        pos += 1
                    out[pos] = d[q]
                    pos += 1
                for _ in range(last + 1, e + 1):  # integer digits that are zeros
                    out[pos] = 48
                    pos += 1
                continue
            out[pos] = d[0]
            pos += 1
            if last > 0:
                out[pos] = 46
                pos += 1
                for q in range(1, last + 1):
                    out[pos] = d[q]
                    pos += 1
            out[pos] = 101  # 'e'
            out[pos + 1] = 45 if e < 0 else 43
            pos += 2
            ae = -e if e < 0 else e
            if ae >= 100:
                out[pos] = 48 + ae // 100
                pos += 1
            out[pos] = 48 + (ae // 10) % 10
            out[pos + 1] = 48 + ae % 10
            pos += 2
        if ok:
            out[pos] = 10  # '\n'
            pos += 1
            row_end[i] = pos
        else:
            pos = start
            row_end[i] = -1
    return pos


class BlockFormatter:
    """Formats blocks of rows of one width as CSV text identical to ``row_format % row``."""

    def __init__(self, n_cols: int, row_format: str) -> None:
        self.n_cols = n_cols
        self._row_format = row_format
        self._out = np.empty(0, dtype=np.uint8)
        self._ends = np.empty(0, dtype=np.int64)

    def to_csv(self, block: NDArray[np.float64], n_rows: int) -> bytes:
        """The CSV lines (UTF-8 bytes) of ``block[:n_rows]``."""
        if n_rows <= 0:
            return b""
        block = np.asarray(block, dtype=np.float64)  # what format_block reads (no copy if so)
        if block.ndim != 2 or block.shape[0] < n_rows or block.shape[1] != self.n_cols:
            raise ValueError(f"need a block of ≥ {n_rows} rows of {self.n_cols} values, got "
                             f"shape {block.shape}")
        need = n_rows * MAX_VALUE_CHARS * self.n_cols + n_rows
        if self._out.size < need:
            self._out = np.empty(need, dtype=np.uint8)
            self._ends = np.empty(n_rows, dtype=np.int64)
        elif self._ends.size < n_rows:
            self._ends = np.empty(n_rows, dtype=np.int64)
        n = format_block(block, n_rows, self._out, self._ends, POW10, QUADS)
        ends = self._ends[:n_rows]
        if (ends >= 0).all():
            return self._out[:n].tobytes()
        # some rows need Python's own formatting: splice them in
        parts: list[bytes] = []
        prev = 0
        fmt = self._row_format
        for i in range(n_rows):
            e = int(ends[i])
            if e >= 0:
                parts.append(self._out[prev:e].tobytes())
                prev = e
            else:
                parts.append((fmt % tuple(block[i].tolist())).encode())
        return b"".join(parts)


def python_csv(block: NDArray[np.float64], n_rows: int, row_format: str) -> bytes:
    """The reference: each row through Python's ``%`` (what the tests compare against)."""
    return "".join(row_format % tuple(block[i].tolist()) for i in range(n_rows)).encode()
