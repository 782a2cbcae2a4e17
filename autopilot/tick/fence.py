"""The geofence's per-tick test, written once: which of its limits the position breaks
(:func:`fence_breaches`) and whether that changed since the flight last decided
(:func:`fence_tick`).

The fence is one vector: a :data:`FENCE` head (the checks enabled, as ArduPilot's FENCE_TYPE
bits; the altitude limits in m MSL; the radius of the circle about home in m; the breaches
the flight last acted on; how many zones follow), then its zones end to end, each
``[kind, n, …]``: a polygon's n vertices as (north, east) m of home, or a circle's centre
(north, east) m and radius m (n = 1).  :class:`autopilot.guidance.fence.Fence` packs it.
The flight and a burst (:mod:`autopilot.tick.step`) call :func:`fence_tick` every tick on the
position the autopilot knows (the estimate); a change is decided in Python (the action, the
event), at the tick it happens, and a burst leaves that tick to Python.

Semantics are ArduPilot's (AC_Fence, AC_PolyFence_loader): the vehicle must be inside every
inclusion zone and outside every exclusion zone; a point on a polygon's edge counts as
inside or outside as the crossing-number test's half-open rule gives it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from autopilot.tick import native as _native
from autopilot.tick.kernel import Layout

Vec = NDArray[np.float64]

_compile, COMPILED = _native.compiler()

#: The fence's head: the checks enabled (TYPE_* bits; 0: the fence is off), the highest and
#: lowest altitude (m MSL), the radius of the circle about home (m), the breaches the flight
#: last acted on (TYPE_* bits), the number of zones after the head.
FENCE = Layout("fence", (("types", 1), ("alt_max_msl_m", 1), ("alt_min_msl_m", 1),
                         ("radius_m", 1), ("breached", 1), ("n_zones", 1)))
F_TYPES, F_ALT_MAX, F_ALT_MIN = FENCE["types"], FENCE["alt_max_msl_m"], FENCE["alt_min_msl_m"]
F_RADIUS, F_BREACHED, F_N_ZONES = FENCE["radius_m"], FENCE["breached"], FENCE["n_zones"]
#: Where the first zone starts.
F_ZONES = FENCE.size

#: ArduPilot's FENCE_TYPE bits, also the breach bits: the highest altitude, the circle about
#: home, the zones (polygons and circles), the lowest altitude.
TYPE_ALT_MAX, TYPE_CIRCLE, TYPE_POLYGON, TYPE_ALT_MIN = 1, 2, 4, 8
TYPE_ALL = TYPE_ALT_MAX | TYPE_CIRCLE | TYPE_POLYGON | TYPE_ALT_MIN

#: Zone kinds (the MAVLink command numbers' order: 5001 … 5004; inclusions odd, circles ≥ 3).
ZONE_INCLUSION_POLYGON, ZONE_EXCLUSION_POLYGON = 1.0, 2.0
ZONE_INCLUSION_CIRCLE, ZONE_EXCLUSION_CIRCLE = 3.0, 4.0

#: What :func:`fence_tick` returns.
FENCE_SAME, FENCE_CHANGED = 0, 1


@_compile
def inside_polygon(fv: Vec, first: int, n: int, north_m: float, east_m: float) -> bool:
    """Whether (north, east) m lies inside the polygon of ``n`` vertices (north, east pairs)
    stored from ``fv[first]`` (crossing number: the edges a ray to the east crosses)."""
    inside = False
    j = n - 1
    for i in range(n):
        ni, ei = fv[first + 2 * i], fv[first + 2 * i + 1]
        nj, ej = fv[first + 2 * j], fv[first + 2 * j + 1]
        if (ni > north_m) != (nj > north_m):
            e_cross = ei + (north_m - ni) * (ej - ei) / (nj - ni)
            if east_m < e_cross:
                inside = not inside
        j = i
    return inside


@_compile
def fence_breaches(fv: Vec, north_m: float, east_m: float, h_m: float) -> float:
    """The limits of the fence ``fv`` (:data:`FENCE` and its zones) that the position north,
    east (m of home) and altitude h_m (m MSL) breaks, as TYPE_* bits (only the enabled ones)."""
    types = int(fv[F_TYPES])
    bits = 0
    if types & TYPE_ALT_MAX and h_m > fv[F_ALT_MAX]:
        bits |= TYPE_ALT_MAX
    if types & TYPE_ALT_MIN and h_m < fv[F_ALT_MIN]:
        bits |= TYPE_ALT_MIN
    if types & TYPE_CIRCLE and north_m * north_m + east_m * east_m > fv[F_RADIUS] * fv[F_RADIUS]:
        bits |= TYPE_CIRCLE
    if types & TYPE_POLYGON:
        o = F_ZONES
        for _ in range(int(fv[F_N_ZONES])):
            kind, n = fv[o], int(fv[o + 1])
            if kind >= ZONE_INCLUSION_CIRCLE:  # (circles: 3 and 4)
                dn, de, r = north_m - fv[o + 2], east_m - fv[o + 3], fv[o + 4]
                inside = dn * dn + de * de <= r * r
                o += 5
            else:
                inside = inside_polygon(fv, o + 2, n, north_m, east_m)
                o += 2 + 2 * n
            inclusion = int(kind) % 2 == 1  # (inclusions: 1 and 3)
            if inside != inclusion:
                bits |= TYPE_POLYGON
    return float(bits)


@_compile
def fence_tick(fv: Vec, north_m: float, east_m: float, h_m: float) -> int:
    """FENCE_CHANGED when the breaches at this position differ from those the flight last
    acted on (``fv[F_BREACHED]``, which the flight then sets), else FENCE_SAME; a non-finite
    position changes nothing (the last verdict holds)."""
    if fv[F_TYPES] == 0.0 or not math.isfinite(north_m + east_m + h_m):
        return FENCE_SAME
    return FENCE_CHANGED if fence_breaches(fv, north_m, east_m, h_m) != fv[F_BREACHED] \
        else FENCE_SAME
