"""The geofence as a record: its zones, its return point and its FENCE_* values, checked
once and packed into the vector the tick tests (:mod:`autopilot.tick.fence`).

Zones are ArduPilot's (MAV_CMD_NAV_FENCE_*): inclusion and exclusion polygons (≥ 3
vertices, north/east m of home) and circles (centre m, radius m); the vehicle must stay inside
every inclusion zone and outside every exclusion zone.  FENCE_TYPE also enables the circle of
FENCE_RADIUS about home and the altitudes FENCE_ALT_MAX / FENCE_ALT_MIN above home.  What a
breach does (FENCE_ACTION) is decided by the flight (:mod:`autopilot.flight.loop`); the
semantics and the MAVLink side are in ``docs/failsafes.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from autopilot.core.parameters import FAILSAFE_PARAMS
from autopilot.tick.fence import (
    F_ALT_MAX,
    F_ALT_MIN,
    F_N_ZONES,
    F_RADIUS,
    F_TYPES,
    F_ZONES,
    TYPE_ALT_MAX,
    TYPE_ALT_MIN,
    TYPE_CIRCLE,
    TYPE_POLYGON,
    ZONE_EXCLUSION_CIRCLE,
    ZONE_EXCLUSION_POLYGON,
    ZONE_INCLUSION_CIRCLE,
    ZONE_INCLUSION_POLYGON,
)

#: Most vertices a polygon may have, and most zones a fence may hold.
MAX_VERTICES = 100
MAX_ZONES = 50
#: FENCE_ACTION's values that are flown (ArduPlane's for a plane).
ACTION_REPORT, ACTION_RTL, ACTION_GUIDED, ACTION_GUIDED_THR = 0, 1, 6, 7
ACTIONS = {ACTION_REPORT: "report only", ACTION_RTL: "RTL", ACTION_GUIDED: "GUIDED",
           ACTION_GUIDED_THR: "GUIDED"}
#: The names of the breach bits (TYPE_*), for messages.
BREACH_NAMES = ((TYPE_ALT_MAX, "highest altitude"), (TYPE_CIRCLE, "circle about home"),
                (TYPE_POLYGON, "polygon/zone boundary"), (TYPE_ALT_MIN, "lowest altitude"))

Kind = Literal["polygon", "circle"]


def breach_text(bits: int) -> str:
    """The breach bits as words ("highest altitude, polygon/zone boundary")."""
    return ", ".join(name for bit, name in BREACH_NAMES if bits & bit) or "none"


@dataclass(frozen=True, slots=True)
class FenceZone:
    """One zone: a polygon (``points_ne_m``: ≥ 3 vertices, north/east m of home) or a circle
    (``centre_ne_m``, ``radius_m``), kept inside (inclusion) or outside (exclusion)."""

    kind: Kind
    inclusion: bool
    points_ne_m: tuple[tuple[float, float], ...] = ()
    centre_ne_m: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 0.0

    def __post_init__(self) -> None:
        side = "inclusion" if self.inclusion else "exclusion"
        if self.kind == "polygon":
            n = len(self.points_ne_m)
            if not 3 <= n <= MAX_VERTICES:
                raise ValueError(f"an {side} polygon needs 3 to {MAX_VERTICES} vertices, got {n}")
            if not all(math.isfinite(a) and math.isfinite(b) and max(abs(a), abs(b)) <= 1e6
                       for a, b in self.points_ne_m):
                raise ValueError(f"an {side} polygon's vertices must be finite, within 1000 km "
                                 "of home")
            if abs(_area(self.points_ne_m)) < 1.0:
                raise ValueError(f"an {side} polygon must enclose an area (its vertices are "
                                 "on one line)")
        elif self.kind == "circle":
            c = self.centre_ne_m
            if not all(math.isfinite(x) and abs(x) <= 1e6 for x in c):
                raise ValueError(f"an {side} circle's centre must be finite, within 1000 km of "
                                 "home")
            if not (math.isfinite(self.radius_m) and 1.0 <= self.radius_m <= 1e6):
                raise ValueError(f"an {side} circle's radius must be in [1, 1e+06] m, got "
                                 f"{self.radius_m!r}")
        else:
            raise ValueError(f"unknown fence zone kind {self.kind!r}: polygon or circle")

    def code(self) -> float:
        """Its kind in the tick's vector (ZONE_*)."""
        if self.kind == "polygon":
            return ZONE_INCLUSION_POLYGON if self.inclusion else ZONE_EXCLUSION_POLYGON
        return ZONE_INCLUSION_CIRCLE if self.inclusion else ZONE_EXCLUSION_CIRCLE


def _area(points: Sequence[tuple[float, float]]) -> float:
    """The signed area of a polygon (m²; shoelace)."""
    return 0.5 * sum(a[0] * b[1] - b[0] * a[1]
                     for a, b in zip(points, (*points[1:], points[0]), strict=True))


def failsafe_values(values: Mapping[str, float]) -> dict[str, float]:
    """FAILSAFE_PARAMS values by name, the missing ones at their defaults; ValueError names a
    bad one (the range, and the values FENCE_ENABLE, FENCE_RET_RALLY, FENCE_TYPE and
    FENCE_ACTION may take)."""
    v = {p.name: p.default for p in FAILSAFE_PARAMS}
    v.update(FAILSAFE_PARAMS.check(values))
    for name in ("FENCE_ENABLE", "FENCE_RET_RALLY"):
        if v[name] not in (0.0, 1.0):
            raise ValueError(f"{name} must be 0 or 1, got {v[name]:g}")
    if v["FENCE_TYPE"] != int(v["FENCE_TYPE"]):
        raise ValueError(f"FENCE_TYPE must be a whole number of bits, got {v['FENCE_TYPE']:g}")
    if v["FENCE_ACTION"] not in ACTIONS:
        raise ValueError(f"FENCE_ACTION must be one of 0 (report), 1 (RTL), 6 or 7 (GUIDED to "
                         f"the return point), got {v['FENCE_ACTION']:g}")
    if v["FENCE_ALT_MIN"] >= v["FENCE_ALT_MAX"]:
        raise ValueError(f"FENCE_ALT_MIN ({v['FENCE_ALT_MIN']:g} m) must be below "
                         f"FENCE_ALT_MAX ({v['FENCE_ALT_MAX']:g} m)")
    return v


@dataclass(frozen=True, slots=True)
class Fence:
    """A geofence: its zones, its return point (north, east m of home; None: none) and its
    FAILSAFE_PARAMS values (FENCE_*, FS_GPS_TIMEOUT; missing ones at their defaults)."""

    zones: tuple[FenceZone, ...] = ()
    return_point_ne_m: tuple[float, float] | None = None
    values: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if len(self.zones) > MAX_ZONES:
            raise ValueError(f"{len(self.zones)} fence zones: at most {MAX_ZONES}")
        rp = self.return_point_ne_m
        if rp is not None and not all(math.isfinite(x) and abs(x) <= 1e6 for x in rp):
            raise ValueError("the fence's return point must be finite, within 1000 km of home")
        object.__setattr__(self, "values", failsafe_values(self.values))

    @property
    def enabled(self) -> bool:
        """FENCE_ENABLE is 1."""
        return self.values["FENCE_ENABLE"] == 1.0

    @property
    def action(self) -> int:
        """FENCE_ACTION."""
        return int(self.values["FENCE_ACTION"])

    @property
    def gps_timeout_s(self) -> float | None:
        """FS_GPS_TIMEOUT (s; None: never)."""
        t = self.values["FS_GPS_TIMEOUT"]
        return None if t == 0.0 else t

    def with_values(self, values: Mapping[str, float]) -> Fence:
        """This fence with some FAILSAFE_PARAMS changed (ValueError: a bad one)."""
        merged = dict(self.values)
        merged.update(values)
        return Fence(self.zones, self.return_point_ne_m, merged)

    def with_zones(self, zones: Sequence[FenceZone],
                   return_point_ne_m: tuple[float, float] | None) -> Fence:
        """This fence's values with other zones and return point."""
        return Fence(tuple(zones), return_point_ne_m, self.values)

    def return_alt_msl_m(self, home_alt_msl_m: float) -> float:
        """The altitude a GUIDED fence return flies at (m MSL): FENCE_RET_ALT, else halfway
        between the fence's altitudes."""
        v = self.values
        if v["FENCE_RET_ALT"] > 0.0:
            return home_alt_msl_m + v["FENCE_RET_ALT"]
        return home_alt_msl_m + 0.5 * (v["FENCE_ALT_MIN"] + v["FENCE_ALT_MAX"])

    def vector(self, home_alt_msl_m: float) -> NDArray[np.float64]:
        """The fence as the tick tests it (:data:`autopilot.tick.fence.FENCE` and its zones):
        the checks FENCE_TYPE enables if FENCE_ENABLE is 1, else none."""
        parts: list[float] = []
        for z in self.zones:
            if z.kind == "circle":
                parts += [z.code(), 1.0, *z.centre_ne_m, z.radius_m]
            else:
                parts += [z.code(), float(len(z.points_ne_m))]
                for a, b in z.points_ne_m:
                    parts += [a, b]
        v = np.zeros(F_ZONES + len(parts))
        v[F_ZONES:] = parts
        vals = self.values
        v[F_TYPES] = vals["FENCE_TYPE"] if self.enabled else 0.0
        v[F_ALT_MAX] = home_alt_msl_m + vals["FENCE_ALT_MAX"]
        v[F_ALT_MIN] = home_alt_msl_m + vals["FENCE_ALT_MIN"]
        v[F_RADIUS] = vals["FENCE_RADIUS"]
        v[F_N_ZONES] = float(len(self.zones))
        return v


__all__ = ["ACTIONS", "ACTION_GUIDED", "ACTION_GUIDED_THR", "ACTION_REPORT", "ACTION_RTL",
           "MAX_VERTICES", "MAX_ZONES", "TYPE_POLYGON", "Fence", "FenceZone", "breach_text",
           "failsafe_values"]
