"""The tracking metrics' per-tick arithmetic, written once: one sample into its segment's sums
and the command-rate sums (:func:`metrics_sample`), a block of samples the same way
(:func:`metrics_block`, what a burst leaves), and the actuator counters (:func:`count_tick`).
:class:`~autopilot.flight.metrics.OnlineMetrics` and :class:`~autopilot.flight.loop.Flight`
hold the arrays and call these; a burst calls the same on the same arrays.

A segment is a float vector of :data:`SEGMENT_FIELDS` (NaN where there is no time yet); the
command rates are a float vector of :data:`RATE_FIELDS` (``prev_t`` NaN: no command yet).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from autopilot.tick import native as _native

Vec = NDArray[np.float64]

#: A segment's accumulating fields: ticks, Σe_h², Σe_v², max |e_h|, max |e_v| (m, m/s), the
#: first tick's time, and per channel the last time out of its settling band and the first
#: time back in after it (s; NaN: none).
SEGMENT_FIELDS = ("n", "ss_h", "ss_v", "max_h", "max_v", "first_t", "last_out_h",
                  "in_after_out_h", "last_out_v", "in_after_out_v")
SEG_N, SEG_SS_H, SEG_SS_V, SEG_MAX_H, SEG_MAX_V, SEG_FIRST_T = range(6)
SEG_LAST_OUT_H, SEG_IN_AFTER_H, SEG_LAST_OUT_V, SEG_IN_AFTER_V = range(6, 10)
SEG_SIZE = len(SEGMENT_FIELDS)
#: The command-rate state: the previous commanded sample (t, elevator, throttle; t NaN when
#: none), the largest rates (rad/s, 1/s) and the total variations (rad, -).
RATE_FIELDS = ("prev_t", "prev_elevator", "prev_throttle", "max_elevator_rate_radps",
               "max_throttle_rate_ps", "tv_elevator_rad", "tv_throttle")
RATE_SIZE = len(RATE_FIELDS)

#: A flight's actuator counters: saturated ticks, the current run of them, the longest run,
#: ticks with the gain guard active.  (A burst's counters array extends these.)
C_SAT, C_RUN, C_LONGEST, C_GUARD = range(4)
COUNTERS_SIZE = 4

_compile, COMPILED = _native.compiler()


def segment_reset() -> Vec:
    """A segment with no sample."""
    s = np.zeros(SEG_SIZE)
    s[SEG_FIRST_T:] = math.nan
    return s


def rates_reset() -> Vec:
    """Command rates before the first commanded sample."""
    r = np.zeros(RATE_SIZE)
    r[0] = math.nan
    return r


@_compile
def metrics_sample(seg: Vec, rates: Vec, t: float, e_h: float, e_v: float, elevator: float,
                   throttle: float, commanded: bool, band_h: float, band_v: float) -> None:
    """One sample at time t (s, increasing) into the segment ``seg`` it falls in: the errors
    e_h (m), e_v (m/s) and, when ``commanded``, the command (δe rad, δt) that produced them
    into ``rates``.  A sample with a non-finite value (a diverging last tick) is left out:
    its cause is reported, its values are not averaged."""
    if not math.isfinite(e_h + e_v + elevator + throttle):
        return
    if math.isnan(seg[SEG_FIRST_T]):
        seg[SEG_FIRST_T] = t
    seg[SEG_N] += 1.0
    seg[SEG_SS_H] += e_h * e_h
    seg[SEG_SS_V] += e_v * e_v
    ah, av = abs(e_h), abs(e_v)
    if ah > seg[SEG_MAX_H]:
        seg[SEG_MAX_H] = ah
    if av > seg[SEG_MAX_V]:
        seg[SEG_MAX_V] = av
    if ah > band_h:
        seg[SEG_LAST_OUT_H], seg[SEG_IN_AFTER_H] = t, math.nan
    elif not math.isnan(seg[SEG_LAST_OUT_H]) and math.isnan(seg[SEG_IN_AFTER_H]):
        seg[SEG_IN_AFTER_H] = t
    if av > band_v:
        seg[SEG_LAST_OUT_V], seg[SEG_IN_AFTER_V] = t, math.nan
    elif not math.isnan(seg[SEG_LAST_OUT_V]) and math.isnan(seg[SEG_IN_AFTER_V]):
        seg[SEG_IN_AFTER_V] = t
    if not commanded:
        return
    if not math.isnan(rates[0]) and t > rates[0]:
        dt = t - rates[0]
        de, dth = abs(elevator - rates[1]), abs(throttle - rates[2])
        rates[5] += de
        rates[6] += dth
        re, rt = de / dt, dth / dt
        if re > rates[3]:
            rates[3] = re
        if rt > rates[4]:
            rates[4] = rt
    rates[0], rates[1], rates[2] = t, elevator, throttle


@_compile
def metrics_block(rec: Any, i0: int, i1: int, seg: Vec, rates: Vec, band_h: float,
                  band_v: float) -> None:
    """Rows ``i0 … i1 − 1`` of ``rec`` (t, e_h, e_v, elevator, throttle; all in the segment
    ``seg``) as commanded samples, by :func:`metrics_sample`."""
    for i in range(i0, i1):
        metrics_sample(seg, rates, rec[i, 0], rec[i, 1], rec[i, 2], rec[i, 3], rec[i, 4], True,
                band_h, band_v)


@_compile
def count_tick(counters: Vec, saturated: bool, guard: bool) -> None:
    """One control tick into the counters (:data:`C_SAT` …): an actuator at a limit
    (``saturated``) extends the current run, else ends it; the guard's ticks are counted."""
    if saturated:
        counters[C_SAT] += 1.0
        counters[C_RUN] += 1.0
        counters[C_LONGEST] = max(counters[C_LONGEST], counters[C_RUN])
    else:
        counters[C_RUN] = 0.0
    if guard:
        counters[C_GUARD] += 1.0
