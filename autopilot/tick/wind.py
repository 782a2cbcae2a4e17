"""The mission's wind terms summed at a time, written once (:func:`wind_sum`), and the wind
vector JSBSim is given (:func:`wind_vector`): :class:`~autopilot.world.scenario.Scenario`
and :class:`~autopilot.world.plant.FlywingPlant` call these, and a burst calls the same on the
scenario's own vector.

The wind vector (:data:`WIND_HEAD` + :data:`WIND_TERM` a term): the headwind's azimuth
(cos, sin), the number of terms, the wind last written (headwind, north, east, down in m/s;
NaN: none yet), then per term: kind, headwind (m/s), sine amplitude (m/s), ω (rad/s), phase
(rad), start (s), step time (s), extra north, east, down (m/s).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from autopilot.tick import native as _native

Vec = NDArray[np.float64]

WIND_HEAD = 7
WIND_TERM = 10
W_AZ_COS, W_AZ_SIN, W_N_TERMS, W_LAST = 0, 1, 2, 3
WIND_CONSTANT, WIND_SINE, WIND_STEP, WIND_OTHER = 0.0, 1.0, 2.0, 3.0

_compile, COMPILED = _native.compiler()


@_compile
def wind_sum(wind: Vec, t: float) -> tuple[float, float, float, float]:
    """(headwind, north, east, down) at t (s; m/s): every term summed.  A constant term
    blows always, a sine its amplitude·sin(ω·t + phase) from its start, a step its headwind
    and vector from its time; turbulence (JSBSim's own) adds nothing here."""
    h = 0.0
    n = e = d = 0.0
    for i in range(int(wind[W_N_TERMS])):
        j = WIND_HEAD + i * WIND_TERM
        kind = wind[j]
        if kind == WIND_CONSTANT:
            h += wind[j + 1]
        elif kind == WIND_SINE:
            h += 0.0 if t < wind[j + 5] else wind[j + 2] * math.sin(wind[j + 3] * t + wind[j + 4])
        elif kind == WIND_STEP:
            h += wind[j + 1] if t >= wind[j + 6] else 0.0
        if kind == WIND_CONSTANT or (kind == WIND_STEP and t >= wind[j + 6]):
            n, e, d = n + wind[j + 7], e + wind[j + 8], d + wind[j + 9]
    return h, n, e, d


@_compile
def wind_vector(headwind: float, n: float, e: float, d: float, az_cos: float,
                az_sin: float) -> tuple[float, float, float]:
    """The wind towards (north, east, down) in m/s: a headwind against the azimuth whose
    cosine and sine are given, plus the extra vector."""
    return -headwind * az_cos + n, -headwind * az_sin + e, d
