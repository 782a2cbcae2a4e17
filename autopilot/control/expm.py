"""Matrix exponentials for the discretisations (the reference shaper's and the ESO's
zero-order holds), looked up in a table computed once with scipy.

``scipy.linalg`` takes ~0.3 s to import on a quiet machine (seconds on a loaded one), and
a flight needs only a few small exponentials, the same ones every time.  So the ones the
missions and controllers use are computed with ``scipy.linalg.expm`` by
``tools/gen_expm_table.py`` and stored exactly (``float.hex``) in
:mod:`autopilot.control._expm_table`; :func:`expm` returns the stored result for an input
it holds bit for bit, and calls scipy for any other.  The result is therefore the same
bits either way; ``tests/test_expm_table.py`` checks every entry against scipy and that
every shipped mission and controller finds its exponentials in the table.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from autopilot.control._expm_table import ENTRIES

Mat = NDArray[np.float64]

#: Inputs (as the bytes of their float64 values, with their shape) → the stored results.
_TABLE: dict[tuple[tuple[int, ...], bytes], tuple[str, ...]] | None = None
#: Every input not found in the table, in order (tools/gen_expm_table.py reads it).
misses: list[Mat] = []


def _key(a: Mat) -> tuple[tuple[int, ...], bytes]:
    return a.shape, np.ascontiguousarray(a, dtype=np.float64).tobytes()


def _table() -> dict[tuple[tuple[int, ...], bytes], tuple[str, ...]]:
    global _TABLE
    if _TABLE is None:
        _TABLE = {}
        for shape, given, result in ENTRIES:
            a = np.array([float.fromhex(v) for v in given]).reshape(shape)
            _TABLE[_key(a)] = result
    return _TABLE


def expm(a: Mat) -> Mat:
    """e^a of a square float64 matrix: the stored ``scipy.linalg.expm(a)`` when the table
    holds ``a`` exactly, else scipy's, computed now."""
    a = np.asarray(a, dtype=np.float64)
    hit = _table().get(_key(a))
    if hit is not None:
        return np.array([float.fromhex(v) for v in hit]).reshape(a.shape)
    misses.append(a.copy())
    from scipy.linalg import expm as scipy_expm  # (~0.3 s to import: only on a miss)

    return np.asarray(scipy_expm(a), dtype=np.float64)


def entry(a: Mat) -> tuple[tuple[int, ...], tuple[str, ...], tuple[str, ...]]:
    """The table's entry for ``a``: (shape, a's values, scipy's e^a), as exact hex floats."""
    from scipy.linalg import expm as scipy_expm

    a = np.asarray(a, dtype=np.float64)
    e = np.asarray(scipy_expm(a), dtype=np.float64)
    return (a.shape, tuple(float(v).hex() for v in a.ravel()),
            tuple(float(v).hex() for v in e.ravel()))
