"""``scipy.linalg.expm``, remembered on disk: the discretisations a flight starts with
(the reference shaper's, the ESO's zero-order hold) without importing scipy.linalg.

Why: importing scipy.linalg costs a fresh process ~0.3–0.5 s of CPU (it brings
numpy.f2py, numpy.ma and numpy.random along), as much as numpy and JSBSim together; once
the control kernel is loaded without numba (:mod:`autopilot.aot.native`) it was the largest
part of the time to a warm flight's first tick.  A flight needs a handful of exponentials
of small matrices, the same ones every run (the mission's bandwidths and step).  Each result
is stored under the SHA-256 of its input matrix (shape and bytes) and of the scipy and numpy
versions that computed it, in the per-user cache of :func:`autopilot.core.compile.cache_dir`, and
read back as those exact bytes: bit-for-bit what scipy returns, so flights do not change.
A missing, unreadable or malformed entry is simply computed again (and written atomically:
a temporary file renamed into place, safe with racing processes).  ``FLYWING_NATIVE=0``
(and ``NUMBA_DISABLE_JIT=1``) bypass the store: scipy every time, as before.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from functools import cache

import numpy as np
from numpy.typing import NDArray

from autopilot.core import compile as native


@cache
def _versions() -> bytes:
    return (native.package_version("scipy", "version.py") + "\0" + np.__version__).encode()


def expm(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """e^a of a square float64 matrix, as ``scipy.linalg.expm(a)`` computes it."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    if native.switch() == "off":
        return _scipy_expm(a)
    digest = hashlib.sha256(_versions() + b"\0" + repr(a.shape).encode() + b"\0"
                            + a.tobytes()).hexdigest()
    folder = native.cache_dir() / "expm"
    path = folder / f"{digest}.f8"
    with contextlib.suppress(OSError):
        raw = path.read_bytes()
        if len(raw) == a.nbytes:
            return np.frombuffer(raw, dtype=np.float64).reshape(a.shape).copy()
    e = _scipy_expm(a)
    with contextlib.suppress(OSError):
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(np.ascontiguousarray(e, dtype=np.float64).tobytes())
            os.replace(tmp, path)
        except OSError:
            os.unlink(tmp)
    return e


def _scipy_expm(a: NDArray[np.float64]) -> NDArray[np.float64]:
    from scipy.linalg import expm as scipy_expm  # (scipy.linalg: ~0.3–0.5 s to import)

    return np.asarray(scipy_expm(a), dtype=np.float64)
