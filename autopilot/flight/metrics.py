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
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: A :class:`Segment`'s accumulating fields as a float vector for compiled code (None: NaN).
SEGMENT_FIELDS = ("n", "ss_h", "ss_v", "max_h", "max_v", "first_t", "last_out_h",
                  "in_after_out_h", "last_out_v", "in_after_out_v")
#: The command-rate state as a float vector: the previous sample (t, elevator, throttle; t NaN
#: when none), then the maxima and total variations of :class:`OnlineMetrics`.
RATE_FIELDS = ("prev_t", "prev_elevator", "prev_throttle", "max_elevator_rate_radps",
               "max_throttle_rate_ps", "tv_elevator_rad", "tv_throttle")
#: accumulate(samples, i0, i1, segment, rates, band_h_m, band_v_mps) (see add_block).
BlockAccumulator = Callable[[Any, int, int, Any, Any, float, float], Any]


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
    """

    __slots__ = ("_band_h", "_band_v", "_bounds", "_cur", "_i", "_next", "_prev", "_rates_buf",
                 "_seg_buf", "max_elevator_rate_radps", "max_throttle_rate_ps", "segments",
                 "tv_elevator_rad", "tv_throttle")

    def __init__(self, boundaries_s: Sequence[float], band_h_m: float, band_v_mps: float
                 ) -> None:
        bounds = sorted({0.0, *(b for b in boundaries_s if math.isfinite(b) and b > 0.0)})
        self._bounds = bounds
        self.segments = [Segment(b) for b in bounds]
        self._i = 0
        self._cur = self.segments[0]
        self._next = bounds[1] if len(bounds) > 1 else math.inf
        self._band_h, self._band_v = band_h_m, band_v_mps
        self._prev: tuple[float, float, float] | None = None
        self.max_elevator_rate_radps = 0.0
        self.max_throttle_rate_ps = 0.0
        #: Total variation of the commands (Σ |Δδe| in rad, Σ |Δδt|): control activity.
        self.tv_elevator_rad = 0.0
        self.tv_throttle = 0.0
        self._seg_buf = np.empty(len(SEGMENT_FIELDS))  # add_block's vectors
        self._rates_buf = np.empty(len(RATE_FIELDS))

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
        s = self._cur
        if s.first_t is None:
            s.first_t = t
        s.n += 1
        s.ss_h += e_h * e_h
        s.ss_v += e_v * e_v
        ah, av = abs(e_h), abs(e_v)
        if ah > s.max_h:
            s.max_h = ah
        if av > s.max_v:
            s.max_v = av
        if ah > self._band_h:
            s.last_out_h, s.in_after_out_h = t, None
        elif s.last_out_h is not None and s.in_after_out_h is None:
            s.in_after_out_h = t
        if av > self._band_v:
            s.last_out_v, s.in_after_out_v = t, None
        elif s.last_out_v is not None and s.in_after_out_v is None:
            s.in_after_out_v = t
        if not commanded:
            return
        prev = self._prev
        if prev is not None and t > prev[0]:
            dt = t - prev[0]
            de, dth = abs(elevator - prev[1]), abs(throttle - prev[2])
            self.tv_elevator_rad += de
            self.tv_throttle += dth
            re, rt = de / dt, dth / dt
            if re > self.max_elevator_rate_radps:
                self.max_elevator_rate_radps = re
            if rt > self.max_throttle_rate_ps:
                self.max_throttle_rate_ps = rt
        self._prev = (t, elevator, throttle)

    def _next_segment(self) -> None:
        """Move on to the next segment (its end: the next boundary, or none)."""
        self._i += 1
        self._cur = self.segments[self._i]
        self._next = self._bounds[self._i + 1] if self._i + 1 < len(self._bounds) else math.inf

    def add_block(self, samples: Any, accumulate: BlockAccumulator) -> None:
        """:meth:`add` for every row of ``samples`` (n × 5 floats: t, e_h, e_v, elevator,
        throttle; t increasing), by ``accumulate`` — a compiled :meth:`add`
        (:func:`autopilot.tick.step.metrics_block`) that takes the rows ``i0 … i1 − 1``, all in
        one segment, that segment's sums as :data:`SEGMENT_FIELDS` and the command-rate
        sums as :data:`RATE_FIELDS` (None as NaN), and updates both arrays in place."""
        n = len(samples)
        if n == 0:
            return
        nan, p = math.nan, self._prev
        rates = self._rates_buf
        rates[:] = (*((nan, 0.0, 0.0) if p is None else p), self.max_elevator_rate_radps,
                    self.max_throttle_rate_ps, self.tv_elevator_rad, self.tv_throttle)
        seg = self._seg_buf
        i0 = 0
        while i0 < n:
            # the rows before the next boundary (add() moves on at the first t ≥ it)
            if self._next > samples[n - 1, 0]:
                i1 = n
            else:
                i1 = i0 + int(np.searchsorted(samples[i0:, 0], self._next, side="left"))
            if i1 > i0:
                s = self._cur
                seg[:] = (s.n, s.ss_h, s.ss_v, s.max_h, s.max_v,
                          nan if s.first_t is None else s.first_t,
                          nan if s.last_out_h is None else s.last_out_h,
                          nan if s.in_after_out_h is None else s.in_after_out_h,
                          nan if s.last_out_v is None else s.last_out_v,
                          nan if s.in_after_out_v is None else s.in_after_out_v)
                accumulate(samples, i0, i1, seg, rates, self._band_h, self._band_v)
                x = seg.tolist()
                s.n = int(x[0])
                s.ss_h, s.ss_v, s.max_h, s.max_v = x[1], x[2], x[3], x[4]
                s.first_t, s.last_out_h, s.in_after_out_h, s.last_out_v, s.in_after_out_v = (
                    None if v != v else v for v in x[5:])  # (v != v: NaN, None)
            if i1 < n:
                self._next_segment()
            i0 = i1
        r = rates.tolist()
        self._prev = None if r[0] != r[0] else (r[0], r[1], r[2])
        (self.max_elevator_rate_radps, self.max_throttle_rate_ps, self.tv_elevator_rad,
         self.tv_throttle) = r[3:]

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
