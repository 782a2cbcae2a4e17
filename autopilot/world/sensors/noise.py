"""Additive white measurement noise per signal (a mission's ``[noise]`` table)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import astuple

import numpy as np

from autopilot.core.messages import Measurement
from autopilot.tick.additive import A_GAUSS, A_HEAD, ENTRY, STREAM0, additive_tick
from autopilot.tick.plant_terms import M_FIELDS
from autopilot.tick.rng import stream_key

_FIELDS = frozenset(M_FIELDS) - {"t_s"}


class AdditiveNoise:
    """Each named signal plus noise drawn every tick: uniform in [−a, a], or Gaussian
    with standard deviation a (a in the signal's own unit).

    The arithmetic is :func:`autopilot.tick.additive.additive_tick` on :attr:`vec`, which a
    burst advances in place.  Each noisy signal draws from its own stream keyed by ``seed``
    (the flight's): a seed gives the same noise bit for bit, and one signal's noise is the
    same whatever else the table holds.
    """

    def __init__(self, kind: str, amplitude: Mapping[str, float], seed: int) -> None:
        if kind not in ("uniform", "gaussian"):
            raise ValueError(f"noise kind must be 'uniform' or 'gaussian', got {kind!r}")
        unknown = sorted(set(amplitude) - _FIELDS)
        if unknown:
            raise ValueError(f"no measured signal(s) {unknown}; known: {sorted(_FIELDS)}")
        for k, a in amplitude.items():
            if not (math.isfinite(a) and a >= 0.0):
                raise ValueError(f"noise amplitude of {k} must be finite and ≥ 0, got {a!r}")
        self.kind = kind
        noisy = [(M_FIELDS.index(k), a) for k, a in amplitude.items() if a > 0.0]
        #: :data:`autopilot.tick.additive.NOISE` and an entry per noisy signal.
        self.vec = np.zeros(A_HEAD + ENTRY * len(noisy))
        self.vec[A_GAUSS] = 1.0 if kind == "gaussian" else 0.0
        for j, (i, a) in enumerate(noisy):
            e = A_HEAD + ENTRY * j
            self.vec[e:e + ENTRY] = (i, a, stream_key(seed, STREAM0 + i))
        self._out = np.zeros(len(M_FIELDS))

    def measure(self, truth: Measurement) -> Measurement:
        """``truth`` with this tick's noise added to each noisy signal."""
        additive_tick(self.vec, np.array(astuple(truth), dtype=float), self._out)
        return Measurement(*self._out.tolist())
