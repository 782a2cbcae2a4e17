"""Tracking metrics accumulated online, at every control tick, in constant memory.

The mission's timeline is cut into segments at the scoring start, the
``[expect] after_s`` time and every mission event; each tick updates only the
segment it falls in (a few float operations), and every window the summary
reports — the scoring window, "after after_s", each event until the next — is
a union of whole segments.  So the summary is exact at the control rate,
whatever the logging rate, and a flight of any length needs the same memory.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from autopilot.tick.metrics import metrics_block, metrics_sample, rates_reset, segment_reset


@dataclass(slots=True)
class Segment:
    """Sums over the ticks with t in [t0, next boundary)."""

    t0: float
    n: int = 0
    ss_h: float = 0.0  # Σ e_h²
    ss_v: float = 0.0
    max_h: float = 0.0  # max |e_h|
    max_v: float = 0.0
    first_t: float | None = None
    last_out_h: float | None = None  # time of the last tick with |e_h| > band
    in_after_out_h: float | None = None  # first tick back in band after last_out_h
    last_out_v: float | None = None
    in_after_out_v: float | None = None


@dataclass(frozen=True, slots=True)
class WindowStats:
    """RMS and max of e_h (m), e_v (m/s) over a window, and settling times (s, None = never).

    A window without a tick (``n`` 0: the flight ended or diverged before it) has no figures:
    its RMS and max are None, never a 0 that reads as perfect tracking."""

    n: int
    e_h_rms_m: float | None
    e_h_max_m: float | None
    e_v_rms_mps: float | None
    e_v_max_mps: float | None
    settling_h_s: float | None
    settling_v_s: float | None


class OnlineMetrics:
    """Per-tick accumulation of e_h, e_v and command rates (see the module docstring).

    boundaries_s: times at which a new segment starts (any order, duplicates ignored).
    band_h_m, band_v_mps: settling bands.

    The sums live in arrays (a row of :attr:`seg` per segment, :attr:`rates`) that the
    compiled :func:`autopilot.tick.metrics.metrics_sample` updates, tick by tick here and for
    a burst's samples in :meth:`add_block`.
    """

    __slots__ = ("_band_h", "_band_v", "_bounds", "_cur", "_i", "_next", "rates", "seg")

    def __init__(self, boundaries_s: Sequence[float], band_h_m: float, band_v_mps: float
                 ) -> None:
        bounds = sorted({0.0, *(b for b in boundaries_s if math.isfinite(b) and b > 0.0)})
        self._bounds = bounds
        #: Each segment's sums (autopilot.tick.metrics.SEGMENT_FIELDS), one row a segment.
        self.seg = np.tile(segment_reset(), (len(bounds), 1))
        #: The command-rate sums (autopilot.tick.metrics.RATE_FIELDS).
        self.rates = rates_reset()
        self._i = 0
        self._cur = self.seg[0]
        self._next = bounds[1] if len(bounds) > 1 else math.inf
        self._band_h, self._band_v = band_h_m, band_v_mps

    @property
    def segments(self) -> list[Segment]:
        """The segments' sums as :class:`Segment` records (None where NaN)."""
        out = []
        for t0, x in zip(self._bounds, self.seg.tolist(), strict=True):
            first, lo_h, in_h, lo_v, in_v = (None if v != v else v for v in x[5:])
            out.append(Segment(t0, int(x[0]), x[1], x[2], x[3], x[4], first, lo_h, in_h, lo_v,
                               in_v))
        return out

    @property
    def max_elevator_rate_radps(self) -> float:
        """The largest |dδe/dt| between two commanded samples (rad/s)."""
        return float(self.rates[3])

    @property
    def max_throttle_rate_ps(self) -> float:
        """The largest |dδt/dt| between two commanded samples (1/s)."""
        return float(self.rates[4])

    @property
    def tv_elevator_rad(self) -> float:
        """Total variation of the elevator command, Σ |Δδe| (rad): control activity."""
        return float(self.rates[5])

    @property
    def tv_throttle(self) -> float:
        """Total variation of the throttle command, Σ |Δδt|."""
        return float(self.rates[6])

    def add(self, t: float, e_h: float, e_v: float, elevator: float, throttle: float,
            commanded: bool = True) -> None:
        """One sample at time t (s, increasing): errors and the command that produced them.

        ``commanded`` False (the initial state, before any command) counts the
        errors but not the command rates.
        """
        if not math.isfinite(e_h + e_v + elevator + throttle):
            return  # a diverging last tick: its cause is reported, its values are not averaged
        while t >= self._next:
            self._next_segment()
        metrics_sample(self._cur, self.rates, t, e_h, e_v, elevator, throttle, commanded,
                       self._band_h, self._band_v)

    def _next_segment(self) -> None:
        """Move on to the next segment (its end: the next boundary, or none)."""
        self._i += 1
        self._cur = self.seg[self._i]
        self._next = self._bounds[self._i + 1] if self._i + 1 < len(self._bounds) else math.inf

    def add_block(self, samples: Any) -> None:
        """:meth:`add` for every row of ``samples`` (n × 5 floats: t, e_h, e_v, elevator,
        throttle; t increasing; all commanded), a segment's rows at a time by
        :func:`autopilot.tick.metrics.metrics_block`."""
        n = len(samples)
        i0 = 0
        while i0 < n:
            # the rows before the next boundary (add() moves on at the first t ≥ it)
            if self._next > samples[n - 1, 0]:
                i1 = n
            else:
                i1 = i0 + int(np.searchsorted(samples[i0:, 0], self._next, side="left"))
            if i1 > i0:
                metrics_block(samples, i0, i1, self._cur, self.rates, self._band_h,
                              self._band_v)
            if i1 < n:
                self._next_segment()
            i0 = i1

    def window(self, t0: float, t1: float = math.inf) -> WindowStats:
        """Stats over [t0, t1); both must be segment boundaries (or t1 = inf)."""
        segs = [s for s in self.segments if t0 <= s.t0 < t1 and s.n > 0]
        n = sum(s.n for s in segs)
        if n == 0:
            return WindowStats(0, None, None, None, None, None, None)
        return WindowStats(
            n,
            math.sqrt(sum(s.ss_h for s in segs) / n), max(s.max_h for s in segs),
            math.sqrt(sum(s.ss_v for s in segs) / n), max(s.max_v for s in segs),
            _settling(segs, t0, "h"), _settling(segs, t0, "v"),
        )


def _settling(segs: Sequence[Segment], t0: float, ch: str) -> float | None:
    """Time after t0 until the error stays within its band to the window's end."""
    for j in range(len(segs) - 1, -1, -1):
        last_out = getattr(segs[j], f"last_out_{ch}")
        if last_out is None:
            continue
        back_in = getattr(segs[j], f"in_after_out_{ch}")
        if back_in is not None:
            return back_in - t0
        if j + 1 < len(segs) and segs[j + 1].first_t is not None:
            return segs[j + 1].first_t - t0  # type: ignore[operator]
        return None
    return 0.0
