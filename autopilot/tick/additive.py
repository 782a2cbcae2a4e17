"""A mission's ``[noise]`` table, written once: :func:`additive_tick` adds this tick's noise to
the named signals of the true measurement (uniform in [−a, a], or Gaussian with standard
deviation a, in the signal's own unit).
:class:`~autopilot.world.sensors.noise.AdditiveNoise` calls it tick by tick and a burst
(:mod:`autopilot.tick.step`) calls it on the same vector.

Each noisy signal draws from its own stream (:mod:`autopilot.tick.rng`, the stream number
:data:`STREAM0` + the signal's index in the measurement), draw ``n`` at the n-th measurement:
a signal's noise does not change when another signal is added to the table or taken away.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from autopilot.tick import native as _native
from autopilot.tick.kernel import Layout
from autopilot.tick.rng import normal, uniform

Vec = NDArray[np.float64]

_compile, COMPILED = _native.compiler()

#: The stream number of the measurement's first field (autopilot.tick.rng.stream_key).
STREAM0 = 0xADD000
#: The vector's head: Gaussian (1) or uniform (0), the number of measurements made so far;
#: then :data:`ENTRY` values per noisy signal: its index in the measurement
#: (autopilot.tick.plant_terms.M_FIELDS), its amplitude a, its stream's key.
NOISE = Layout("additive noise", (("gaussian", 1), ("count", 1)))
A_GAUSS, A_COUNT, A_HEAD = NOISE["gaussian"], NOISE["count"], NOISE.size
ENTRY = 3


@_compile
def additive_tick(nz: Vec, m: Vec, out: Vec) -> None:
    """``out`` = the measurement ``m`` (M_FIELDS) with this measurement's noise (``nz``:
    :data:`NOISE` and its entries) added; advances ``nz``'s count."""
    out[:] = m
    c = int(nz[A_COUNT])
    gauss = nz[A_GAUSS] != 0.0
    for e in range(A_HEAD, nz.shape[0], ENTRY):
        i, a, key = int(nz[e]), nz[e + 1], nz[e + 2]
        out[i] += a * normal(key, c) if gauss else a * (2.0 * uniform(key, c) - 1.0)
    nz[A_COUNT] = c + 1.0


__all__ = ["A_COUNT", "A_GAUSS", "A_HEAD", "ENTRY", "NOISE", "STREAM0", "additive_tick"]
