"""Navigation items: what a mission (a TOML file, a QGC ``.plan``, a ``QGC WPL 110`` file or a
ground station's upload) asks the vehicle to do, in the vehicle's own frame.

Positions are metres north and east of home on the local tangent plane at home (the
flat-earth projection the simulation's ``position_ne`` uses: good to well under a metre
over the few kilometres a flight covers); altitudes are metres above mean sea level.
The MAVLink side converts latitude/longitude with :func:`latlon_to_ne`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

from autopilot.core.frames import EARTH_R_M

NavKind = Literal["waypoint", "loiter_unlim", "loiter_turns", "loiter_time",
                  "loiter_to_alt", "rtl", "change_speed", "jump", "takeoff"]
#: The item kinds, in the order of :data:`NavKind`.
NAV_KINDS: tuple[str, ...] = get_args(NavKind)
#: Kinds that fly to a position (north_m/east_m).
POSITION_KINDS = ("waypoint", "loiter_unlim", "loiter_turns", "loiter_time", "loiter_to_alt")
#: Kinds that circle (radius_m).
LOITER_KINDS = ("loiter_unlim", "loiter_turns", "loiter_time", "loiter_to_alt")
#: Longest distance of an item from home (m): beyond it the flat-earth frame is not meant.
MAX_RANGE_M = 50_000.0
#: Largest loiter radius (m) and acceptance / pass-by distance (m).
MAX_RADIUS_M = 5_000.0
#: Most loiter turns and longest loiter time (s) an item may ask for.
MAX_TURNS = 1000.0
MAX_TIME_S = 86_400.0


def _finite(name: str, v: float | None) -> None:
    if v is None:
        return
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {v!r}")


@dataclass(frozen=True, slots=True)
class NavItem:
    """One navigation item (SI units; see the module docstring for the frame).

    north_m, east_m: the item's position (both None: where the vehicle is when it starts);
    alt_msl_m: the altitude target from this item on (None: keep the current one);
    acceptance_m: waypoint reached within this distance (0: the WP_RADIUS parameter);
    pass_by_m: waypoint passed at this lateral offset, > 0 with the point on the right
    (clockwise sense, as MAVLink's NAV_WAYPOINT param 3), < 0 on the left (0: through it);
    radius_m: loiter radius (0: the WP_LOITER_RAD parameter), > 0 clockwise, < 0
    counter-clockwise (MAVLink's convention);
    turns: loiter_turns' number of full circles; time_s: loiter_time's time on the circle;
    speed_mps: change_speed's airspeed target, or ground_speed_mps: its minimum ground speed
    from now on (the airspeed raised against a headwind, ArduPlane's meaning), or neither;
    reset: change_speed back to the default ("airspeed": the flight's cruise airspeed;
    "ground_speed": no minimum ground speed; "": no reset); unflown: what a change_speed
    item asks that this vehicle does not fly (a climb or descent speed, a throttle), in
    words, announced when it is reached (the rest of the item is flown);
    jump_to, repeat: jump to item ``jump_to``
    ``repeat`` more times (-1: forever).  A takeoff climbs wings level along the track it
    starts on until ``alt_msl_m`` (less NAV_ALT_TOL), then the next item is flown.
    """

    kind: NavKind
    north_m: float | None = None
    east_m: float | None = None
    alt_msl_m: float | None = None
    acceptance_m: float = 0.0
    pass_by_m: float = 0.0
    radius_m: float = 0.0
    turns: float = 0.0
    time_s: float = 0.0
    speed_mps: float | None = None
    ground_speed_mps: float | None = None
    jump_to: int = -1
    repeat: int = 0
    reset: Literal["", "airspeed", "ground_speed"] = ""
    unflown: str = ""

    def __post_init__(self) -> None:
        if self.kind not in NAV_KINDS:
            raise ValueError(f"unknown navigation item kind {self.kind!r}; known: "
                             f"{', '.join(NAV_KINDS)}")
        for name in ("north_m", "east_m", "alt_msl_m", "acceptance_m", "pass_by_m", "radius_m",
                     "turns", "time_s", "speed_mps", "ground_speed_mps"):
            _finite(name, getattr(self, name))
        if (self.north_m is None) != (self.east_m is None):
            raise ValueError("north_m and east_m go together: give both or neither")
        if self.north_m is not None and self.east_m is not None:
            if self.kind not in POSITION_KINDS:
                raise ValueError(f"a {self.kind} item has no position")
            if math.hypot(self.north_m, self.east_m) > MAX_RANGE_M:
                raise ValueError(f"position {math.hypot(self.north_m, self.east_m):.0f} m from "
                                 f"home, beyond the {MAX_RANGE_M:.0f} m limit")
        if self.kind == "waypoint" and self.north_m is None:
            raise ValueError("a waypoint needs a position (north_m, east_m)")
        if self.alt_msl_m is not None and self.kind in ("change_speed", "jump"):
            raise ValueError(f"a {self.kind} item has no altitude")
        if self.kind in ("loiter_to_alt", "takeoff") and self.alt_msl_m is None:
            raise ValueError(f"a {self.kind} item needs its altitude (alt_msl_m)")
        for name in ("acceptance_m", "pass_by_m", "radius_m"):
            if abs(getattr(self, name)) > MAX_RADIUS_M:
                raise ValueError(f"|{name}| must be ≤ {MAX_RADIUS_M:.0f} m, got "
                                 f"{getattr(self, name)!r}")
        if self.acceptance_m < 0.0:
            raise ValueError(f"acceptance_m must be ≥ 0, got {self.acceptance_m!r}")
        if self.kind == "loiter_turns" and not 0.0 < self.turns <= MAX_TURNS:
            raise ValueError(f"a loiter_turns item needs turns in (0, {MAX_TURNS:g}], got "
                             f"{self.turns!r}")
        if self.kind == "loiter_time" and not 0.0 < self.time_s <= MAX_TIME_S:
            raise ValueError(f"a loiter_time item needs time_s in (0, {MAX_TIME_S:g}] s, got "
                             f"{self.time_s!r}")
        if self.kind == "change_speed":
            sets = (self.speed_mps is not None) + (self.ground_speed_mps is not None) + (
                self.reset != "")
            if sets > 1:
                raise ValueError("a change_speed item sets its airspeed (speed_mps), its ground "
                                 "speed (ground_speed_mps) or a reset, one of the three")
            if sets == 0 and not self.unflown:
                raise ValueError("a change_speed item needs its airspeed (speed_mps), its "
                                 "ground speed (ground_speed_mps) or a reset")
        if self.reset not in ("", "airspeed", "ground_speed"):
            raise ValueError(f"reset must be '', 'airspeed' or 'ground_speed', got "
                             f"{self.reset!r}")
        if (self.reset or self.unflown) and self.kind != "change_speed":
            raise ValueError(f"a {self.kind} item has no speed reset or unflown part")
        if (self.speed_mps is not None or self.ground_speed_mps is not None) \
                and self.kind != "change_speed":
            raise ValueError(f"a {self.kind} item has no speed (use a change_speed item)")
        if self.ground_speed_mps is not None and self.ground_speed_mps <= 0.0:
            raise ValueError(f"ground_speed_mps must be > 0, got {self.ground_speed_mps!r}")
        if self.kind == "jump":
            for name in ("jump_to", "repeat"):
                v = getattr(self, name)
                if isinstance(v, bool) or not isinstance(v, int):
                    raise ValueError(f"{name} must be an integer, got {v!r}")
            if self.jump_to < 0:
                raise ValueError(f"a jump item needs jump_to ≥ 0, got {self.jump_to!r}")
            if self.repeat < -1:
                raise ValueError(f"repeat must be ≥ 0 or -1 (forever), got {self.repeat!r}")

    @property
    def has_position(self) -> bool:
        """The item names its position (else it starts where the vehicle is)."""
        return self.north_m is not None


def latlon_to_ne(lat_rad: float, lon_rad: float, home_lat_rad: float,
                 home_lon_rad: float) -> tuple[float, float]:
    """(north_m, east_m) of a geodetic point from home: the local tangent plane on the planet's
    sphere, the projection :meth:`autopilot.world.sim.Simulation.position_ne` uses."""
    dlon = (lon_rad - home_lon_rad + math.pi) % (2.0 * math.pi) - math.pi
    return ((lat_rad - home_lat_rad) * EARTH_R_M,
            dlon * EARTH_R_M * math.cos(home_lat_rad))


def ne_to_latlon(north_m: float, east_m: float, home_lat_rad: float,
                 home_lon_rad: float) -> tuple[float, float]:
    """(lat_rad, lon_rad) of a point north/east of home: the inverse of :func:`latlon_to_ne`."""
    lat = home_lat_rad + north_m / EARTH_R_M
    lon = home_lon_rad + east_m / (EARTH_R_M * math.cos(home_lat_rad))
    return lat, (lon + math.pi) % (2.0 * math.pi) - math.pi
