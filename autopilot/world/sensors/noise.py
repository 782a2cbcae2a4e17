"""Additive white measurement noise per signal (a mission's ``[noise]`` table)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields, replace

import numpy as np

from autopilot.core.messages import Measurement

_FIELDS = frozenset(f.name for f in fields(Measurement)) - {"t_s"}


class AdditiveNoise:
    """Each named signal plus noise drawn every tick: uniform in [−a, a], or Gaussian
    with standard deviation a (a in the signal's own unit).

    Draws, per tick, one value per signal with a > 0, in the table's order, from the
    flight's seeded generator: a seed gives the same noise bit for bit.
    """

    def __init__(self, kind: str, amplitude: Mapping[str, float],
                 rng: np.random.Generator) -> None:
        if kind not in ("uniform", "gaussian"):
            raise ValueError(f"noise kind must be 'uniform' or 'gaussian', got {kind!r}")
        unknown = sorted(set(amplitude) - _FIELDS)
        if unknown:
            raise ValueError(f"no measured signal(s) {unknown}; known: {sorted(_FIELDS)}")
        for k, a in amplitude.items():
            if not (math.isfinite(a) and a >= 0.0):
                raise ValueError(f"noise amplitude of {k} must be finite and ≥ 0, got {a!r}")
        self.kind = kind
        self._amp = {k: a for k, a in amplitude.items() if a > 0.0}
        self._gauss = kind == "gaussian"
        self._rng = rng

    def measure(self, truth: Measurement) -> Measurement:
        """``truth`` with this tick's noise added to each noisy signal."""
        rng = self._rng
        changes = {}
        for k, a in self._amp.items():
            n = rng.normal(0.0, a) if self._gauss else rng.uniform(-a, a)
            changes[k] = getattr(truth, k) + float(n)
        return replace(truth, **changes) if changes else truth
