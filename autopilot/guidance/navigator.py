"""The mission executor: modes GUIDED / AUTO / LOITER / RTL over a list of :class:`NavItem`.

Pure code (no JSBSim, no MAVLink, no clock of its own): the Flight calls :meth:`Navigator.update`
once a tick with the position north/east of home (m), the altitude (m MSL), the ground
velocity (m/s) and the simulated time (s); it returns the bank command of the L1 guidance
(:mod:`autopilot.guidance.l1`) and the cross-track error, and holds the altitude and airspeed
targets the flight's reference shaper then takes the vehicle to.  Ground-station and mission
commands (``load_mission``, ``set_mode``, ``goto``, …) change what it flies; what happened
(item reached, current item, mode, mission end) is queued as :class:`NavEvent` and drained
with :meth:`Navigator.pop_events`.

Semantics (ArduPlane's where it has them, docs/navigation.md):

* a waypoint leg runs from the previous waypoint (or from where the vehicle was when the leg
  started) to the item's point; it is reached within its acceptance radius, or once past the
  finish line through the point square to the leg;
* loiter items, GUIDED go-to points, LOITER and RTL all fly the L1 loiter about their centre
  (its capture law flies straight at a far centre); turns, time and altitude of the loiter
  items count from the capture of the circle (radial error ≤ max(10 m, 10 % of the radius));
* after the last item the vehicle loiters about the last point in LOITER (PX4's hold; a ground
  station sends RTL if it wants it): events ``mission_end`` then ``mode``;
* an ``rtl`` item ends the mission in RTL; ``change_speed`` and ``jump`` act at once;
* with no mission, GUIDED without a target is "not navigating": the flight holds its
  heading exactly as a flight without navigation (``active`` is False).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from autopilot.core.parameters import NAV_PARAMS
from autopilot.guidance.l1 import L1Params
from autopilot.guidance.navitems import LOITER_KINDS, NavItem
from autopilot.tick.nav import (
    CHECK_ALT,
    CHECK_CLIMB,
    CHECK_LOITER,
    CHECK_NONE,
    CHECK_TIME,
    CHECK_TURNS,
    CHECK_WAYPOINT,
    HOW_NAMES,
    N_ALT_TOL,
    N_BEAR,
    N_CAPT,
    N_CHECK,
    N_DAMP,
    N_DIST,
    N_G,
    N_GOAL,
    N_HOW,
    N_ITEM,
    N_P,
    N_PASS_BY,
    N_PATH,
    N_PERIOD,
    N_PHI,
    N_ROLL,
    N_SEQ,
    N_SWEPT,
    N_SWITCH,
    N_XT,
    NAV,
    NAV_BAD_INPUT,
    NAV_DONE,
    PATH_CIRCLE,
    PATH_LINE,
    PATH_NONE,
    nav_tick,
)
from autopilot.world.envelope import FlightEnvelope

NAV_MODES = ("GUIDED", "AUTO", "LOITER", "RTL")
#: How far ahead a takeoff's line runs (m): the climb ends long before it.
TAKEOFF_LINE_M = 20_000.0
#: A rally point: north, east (m of home), altitude (m MSL; None: RTL_ALTITUDE above home).
RallyPoint = tuple[float, float, float | None]
#: Most items a mission may hold (ground stations are refused beyond it).
NAV_MAX_ITEMS = 500
#: Instantaneous items (change_speed, jump) processed in one tick at most; beyond: a jump
#: loop with no position item between, stopped with a text event.
_MAX_CHAIN = NAV_MAX_ITEMS + 1
#: Events kept for :meth:`Navigator.pop_events` when nobody drains them (the oldest go).
_MAX_QUEUED = 1000


@dataclass(frozen=True, slots=True)
class NavEvent:
    """What the navigator did: ``reached`` item ``seq``, ``current`` item is ``seq``, ``mode``
    changed (text: the mode), ``mission_end`` (seq: the last item), ``text`` (a message)."""

    kind: Literal["reached", "current", "mode", "mission_end", "text"]
    seq: int = -1
    text: str = ""


@dataclass(frozen=True, slots=True)
class NavParams:
    """The navigation parameters (SI; the NAV_PARAMS table gives names, ranges and defaults).

    rtl_alt_agl_m: RTL's altitude above home (None: keep the altitude target)."""

    l1: L1Params = field(default_factory=L1Params)
    wp_radius_m: float = NAV_PARAMS.get("WP_RADIUS").default
    loiter_radius_m: float = NAV_PARAMS.get("WP_LOITER_RAD").default
    rtl_alt_agl_m: float | None = NAV_PARAMS.get("RTL_ALTITUDE").default
    alt_tolerance_m: float = NAV_PARAMS.get("NAV_ALT_TOL").default
    rally_limit_m: float = 1000.0 * NAV_PARAMS.get("RALLY_LIMIT_KM").default
    rally_include_home: bool = NAV_PARAMS.get("RALLY_INCL_HOME").default == 1.0

    @classmethod
    def from_values(cls, values: Mapping[str, float]) -> NavParams:
        """From NAV_PARAMS values by name (missing: the default); ValueError names a bad one."""
        v = {p.name: p.default for p in NAV_PARAMS}
        v.update(NAV_PARAMS.check(values))
        if v["RALLY_INCL_HOME"] not in (0.0, 1.0):
            raise ValueError(f"RALLY_INCL_HOME must be 0 or 1, got {v['RALLY_INCL_HOME']:g}")
        rtl = v["RTL_ALTITUDE"]
        return cls(L1Params(v["NAVL1_PERIOD"], v["NAVL1_DAMPING"],
                            math.radians(v["ROLL_LIMIT_DEG"])),
                   v["WP_RADIUS"], v["WP_LOITER_RAD"], None if rtl == -1.0 else rtl,
                   v["NAV_ALT_TOL"], 1000.0 * v["RALLY_LIMIT_KM"], v["RALLY_INCL_HOME"] == 1.0)

    def values(self) -> dict[str, float]:
        """These parameters by NAV_PARAMS name."""
        return {"NAVL1_PERIOD": self.l1.period_s, "NAVL1_DAMPING": self.l1.damping,
                "ROLL_LIMIT_DEG": math.degrees(self.l1.roll_limit_rad),
                "WP_RADIUS": self.wp_radius_m, "WP_LOITER_RAD": self.loiter_radius_m,
                "RTL_ALTITUDE": -1.0 if self.rtl_alt_agl_m is None else self.rtl_alt_agl_m,
                "NAV_ALT_TOL": self.alt_tolerance_m, "RALLY_LIMIT_KM": self.rally_limit_m / 1000.0,
                "RALLY_INCL_HOME": 1.0 if self.rally_include_home else 0.0}


@dataclass(frozen=True, slots=True)
class NavOutput:
    """One tick of navigation.  phi_cmd_rad: the bank command (None: not navigating, hold the
    heading); xtrack_m: cross-track error of a leg (> 0 right of it) or radial error of a
    loiter (> 0 outside; NaN when not navigating); seq: the active item (-1: none);
    path: ("line", a_n, a_e, b_n, b_e) or ("circle", c_n, c_e, radius_m) or None."""

    phi_cmd_rad: float | None
    xtrack_m: float
    seq: int
    path: tuple[object, ...] | None = None


_IDLE = NavOutput(None, math.nan, -1)


class Navigator:
    """Modes and mission execution (see the module docstring).

    home_alt_msl_m: home's altitude (m MSL), the base of the envelope's altitude band and of
    RTL_ALTITUDE; envelope: what altitude and airspeed targets may be asked for.
    """

    def __init__(self, home_alt_msl_m: float = 0.0, envelope: FlightEnvelope | None = None,
                 params: NavParams | None = None, max_items: int = NAV_MAX_ITEMS) -> None:
        self.home_alt_msl_m = float(home_alt_msl_m)
        self.envelope = envelope or FlightEnvelope()
        self.params = params or NavParams()
        self.max_items = max_items
        self.mode: str = "GUIDED"
        self.mission: tuple[NavItem, ...] = ()
        self.current: int = -1
        self.paused = False
        #: Altitude (m MSL) and airspeed (m/s) targets set by navigation (None: never set).
        self.alt_target_msl_m: float | None = None
        self.speed_target_mps: float | None = None
        #: The minimum ground speed (m/s) a change_speed item with a ground speed set
        #: (ArduPlane's MIN_GNDSPD; None: none): the flight raises the airspeed target,
        #: within the envelope, to hold it against a headwind (Flight._nav_targets).
        self.min_ground_speed_mps: float | None = None
        #: The airspeed a change_speed's reset returns to (m/s; the flight's cruise: its
        #: airspeed at the start; None: unknown, the reset keeps the target).
        self.cruise_airspeed_mps: float | None = None
        #: (seq, t_s, distance to the point when reached (m), how) of every waypoint reached.
        self.reached_log: list[tuple[int, float, float, str]] = []
        self._events: list[NavEvent] = []
        #: Every event with the simulated time it happened at (the flight logs these; a
        #: ground-station runner drains :meth:`pop_events` instead).
        self.history: list[tuple[float, NavEvent]] = []
        self._pos = (0.0, 0.0)
        self._track = (0.0, 0.0)  # the ground velocity (north, east m/s) last flown on
        self._h_m = math.nan
        self._t_s = 0.0
        self._path: tuple[object, ...] | None = None  # None: not navigating
        self._last_point: tuple[float, float] | None = None  # last waypoint reached
        self._jumps: dict[int, int] = {}
        self._guided: tuple[float, float, float] | None = None  # GUIDED's point, radius
        #: Rally points (north m, east m of home, altitude m MSL or None: RTL_ALTITUDE): RTL
        #: goes to the nearest (:meth:`rtl_point`).
        self.rally: tuple[RallyPoint, ...] = ()
        #: The path, the active item's test and a loiter's capture and sweep, as
        #: :func:`autopilot.tick.nav.nav_tick` reads and advances them (a burst, in place):
        #: written from the Python state by :meth:`sync` whenever that changed.
        self.vec = np.zeros(NAV.size)
        self._synced: tuple[object, ...] | None = None
        self._reset_loiter()
        self.last: NavOutput = _IDLE

    # -- state read by the flight and the ground-station side -------------------------------
    @property
    def active(self) -> bool:
        """Navigation steers (False: GUIDED with no target, the flight holds its heading)."""
        return self._path is not None

    @property
    def item(self) -> NavItem | None:
        """The active mission item (AUTO only)."""
        if self.mode == "AUTO" and 0 <= self.current < len(self.mission):
            return self.mission[self.current]
        return None

    def pop_events(self) -> list[NavEvent]:
        """The events since the last call, in order (the runner drains them each tick)."""
        ev, self._events = self._events, []
        return ev

    # -- commands -----------------------------------------------------------------------------
    def check_item(self, i: int, it: NavItem, n: int) -> str | None:
        """None if item ``i`` of a mission of ``n`` items can be flown, else the reason."""
        reason = self.envelope.check(it.alt_msl_m, it.speed_mps, self.home_alt_msl_m)
        if reason is None and it.kind == "jump":
            if not 0 <= it.jump_to < n:
                reason = f"jump target {it.jump_to} is not an item of this mission (0…{n - 1})"
            elif it.jump_to == i:
                reason = "a jump to itself"
        return None if reason is None else f"item {i} ({it.kind}): {reason}"

    def load_mission(self, items: Sequence[NavItem]) -> None:
        """Replace the mission (ValueError naming the first refused item: the old one kept).

        In AUTO the vehicle goes on with the item of the same index (or the first)."""
        items = tuple(items)
        if len(items) > self.max_items:
            raise ValueError(f"{len(items)} items: at most {self.max_items}")
        for i, it in enumerate(items):
            if not isinstance(it, NavItem):
                raise ValueError(f"item {i}: not a NavItem ({type(it).__name__})")
            reason = self.check_item(i, it, len(items))
            if reason is not None:
                raise ValueError(reason)
        for i, it in enumerate(items):  # a backward jump needs something to fly in its loop
            if it.kind == "jump" and it.jump_to < i and not any(
                    x.kind not in ("jump", "change_speed") for x in items[it.jump_to:i]):
                raise ValueError(f"item {i} (jump): loops back to {it.jump_to} with no "
                                 "navigation item between")
        self.mission = items
        self._jumps = {}
        if not items:
            self.current = -1
            if self.mode == "AUTO":
                self._enter_loiter("mission cleared")
            return
        if self.mode == "AUTO":
            self._start_item(self.current if 0 <= self.current < len(items) else 0)
        else:
            self._set_current(0)

    def clear_mission(self) -> None:
        """No mission (in AUTO: loiter where the vehicle is)."""
        self.load_mission(())

    def set_current(self, seq: int) -> None:
        """Make item ``seq`` the active one (flown at once in AUTO); ValueError if out of range."""
        if not 0 <= seq < len(self.mission):
            raise ValueError(f"no item {seq}: the mission has {len(self.mission)}")
        if self.mode == "AUTO":
            self._last_point = None
            self._start_item(seq)
        else:
            self._set_current(seq)

    def set_mode(self, mode: str) -> None:
        """Switch to ``mode`` (ValueError if unknown, or AUTO without a mission).

        AUTO resumes the current item; LOITER circles the present point; RTL returns home;
        GUIDED loiters at the present point until a :meth:`goto`.  The mode flown already:
        nothing changes."""
        if mode not in NAV_MODES:
            raise ValueError(f"unknown mode {mode!r}; known: {', '.join(NAV_MODES)}")
        if mode == self.mode and (self.active or mode == "GUIDED"):
            return
        if mode == "AUTO":
            if not self.mission:
                raise ValueError("AUTO needs a mission: none is loaded")
            self.start_mission(self.current if self.current >= 0 else 0, reset_jumps=False)
        elif mode == "LOITER":
            self.loiter_here()
        elif mode == "RTL":
            self.return_to_launch()
        else:
            self._set_mode("GUIDED")
            self._loiter_path(self._pos, self.params.loiter_radius_m)

    def start_mission(self, first: int = 0, reset_jumps: bool = True) -> None:
        """AUTO from item ``first`` (ValueError without a mission or if out of range)."""
        if not self.mission:
            raise ValueError("no mission to start")
        if not 0 <= first < len(self.mission):
            raise ValueError(f"no item {first}: the mission has {len(self.mission)}")
        if reset_jumps:
            self._jumps = {}
        self._set_mode("AUTO")
        self.paused = False
        self._last_point = None
        self._start_item(first)

    def pause(self) -> None:
        """Loiter about the present point (the mode is kept; :meth:`resume` goes on)."""
        if not self.paused:
            self.paused = True
            self._loiter_path(self._pos, self.params.loiter_radius_m)
            self._text("paused: loitering")

    def resume(self) -> None:
        """Go on with what was paused (a waypoint leg restarts from the present point)."""
        if not self.paused:
            return
        self.paused = False
        self._text("resumed")
        if self.mode == "AUTO" and self.mission:
            self._last_point = None
            self._start_item(self.current)
        elif self.mode == "RTL":
            self.return_to_launch()
        elif self._guided is not None:
            n, e, r = self._guided
            self._loiter_path((n, e), r)

    def goto(self, north_m: float, east_m: float, alt_msl_m: float | None,
             radius_m: float = 0.0) -> None:
        """GUIDED: fly to the point (m north/east of home) and loiter there (radius 0:
        WP_LOITER_RAD); ValueError (nothing changed) on a bad point or altitude."""
        probe = NavItem("loiter_unlim", north_m, east_m, alt_msl_m, radius_m=radius_m)
        reason = self.envelope.check(alt_msl_m, None, self.home_alt_msl_m)
        if reason is not None:
            raise ValueError(reason)
        r = probe.radius_m or self.params.loiter_radius_m
        self._set_mode("GUIDED")
        self.paused = False
        self._guided = (north_m, east_m, r)
        if alt_msl_m is not None:
            self.alt_target_msl_m = alt_msl_m
        self._loiter_path((north_m, east_m), r)

    def loiter_here(self, radius_m: float = 0.0) -> None:
        """LOITER about the present point (radius 0: WP_LOITER_RAD; < 0 counter-clockwise)."""
        if not (math.isfinite(radius_m) and abs(radius_m) <= 5000.0):
            raise ValueError(f"loiter radius must be finite, |r| ≤ 5000 m, got {radius_m!r}")
        self._set_mode("LOITER")
        self.paused = False
        self._loiter_path(self._pos, radius_m or self.params.loiter_radius_m)

    def set_rally(self, points: Sequence[RallyPoint]) -> None:
        """The rally points RTL may go to (ValueError, nothing changed: a bad point)."""
        checked = []
        for i, (n, e, alt) in enumerate(points):
            if not (math.isfinite(n) and math.isfinite(e) and max(abs(n), abs(e)) <= 1e6):
                raise ValueError(f"rally point {i}: north/east must be finite, within 1000 km "
                                 f"of home, got {n!r}, {e!r}")
            reason = self.envelope.check(alt, None, self.home_alt_msl_m)
            if reason is not None:
                raise ValueError(f"rally point {i}: {reason}")
            checked.append((float(n), float(e), None if alt is None else float(alt)))
        if len(checked) > NAV_MAX_ITEMS:
            raise ValueError(f"{len(checked)} rally points: at most {NAV_MAX_ITEMS}")
        self.rally = tuple(checked)

    def rtl_point(self) -> RallyPoint:
        """Where RTL goes from here: the nearest rally point within RALLY_LIMIT_KM (home too
        with RALLY_INCL_HOME), else home; its altitude (m MSL; None: RTL_ALTITUDE's)."""
        p = self.params
        n0, e0 = self._pos
        best: RallyPoint = (0.0, 0.0, None)
        best_d = math.inf if self.rally and not p.rally_include_home else math.hypot(n0, e0)
        for n, e, alt in self.rally:
            d = math.hypot(n - n0, e - e0)
            if d < best_d and (p.rally_limit_m == 0.0 or d <= p.rally_limit_m):
                best, best_d = (n, e, alt), d
        return best

    def return_to_launch(self) -> None:
        """RTL: fly to the nearest rally point (else home) and loiter over it, at the rally
        point's altitude, else RTL_ALTITUDE above home."""
        n, e, alt = self.rtl_point()
        self._set_mode("RTL")
        self.paused = False
        if alt is not None:
            self.alt_target_msl_m = alt
        elif self.params.rtl_alt_agl_m is not None:
            self.alt_target_msl_m = self.home_alt_msl_m + self.params.rtl_alt_agl_m
        if (n, e) != (0.0, 0.0):
            self._text(f"RTL to the rally point {n:.0f} m N, {e:.0f} m E")
        self._loiter_path((n, e), self.params.loiter_radius_m)

    # -- one tick ---------------------------------------------------------------------------
    def update(self, t_s: float, north_m: float, east_m: float, h_m: float, vn_mps: float,
               ve_mps: float) -> NavOutput:
        """One tick: the bank command for the present position (m), altitude (m MSL) and ground
        velocity (m/s).  A non-finite input keeps the last output (the last good state)."""
        self.sync()
        v = self.vec
        got = nav_tick(v, t_s, north_m, east_m, h_m, vn_mps, ve_mps, True)
        if got == NAV_BAD_INPUT:
            return self.last
        self._pos, self._h_m, self._t_s = (north_m, east_m), h_m, t_s
        self._track = (vn_mps, ve_mps)
        if self._path is None:
            self.last = _IDLE
            return _IDLE
        if got == NAV_DONE:
            self._advance()
            self.sync()
            nav_tick(v, t_s, north_m, east_m, h_m, vn_mps, ve_mps, False)  # the new path's law
        self.last = self.output()
        return self.last

    def output(self) -> NavOutput:
        """The navigation output the state vector holds (of the last tick, or of a burst's)."""
        if self._path is None:
            return _IDLE
        v = self.vec
        return NavOutput(float(v[N_PHI]), float(v[N_XT]), int(v[N_SEQ]), self._path)

    def advanced(self, t_s: float, north_m: float, east_m: float, h_m: float,
                 vn_mps: float = 0.0, ve_mps: float = 0.0) -> None:
        """The vector was advanced in place (a burst) to the tick at t_s, flown from (north,
        east) m, h_m (m MSL) and the ground velocity (vn, ve) m/s: the last inputs and output
        as :meth:`update` leaves them."""
        self._pos, self._h_m, self._t_s = (north_m, east_m), h_m, t_s
        self._track = (vn_mps, ve_mps)
        self.last = self.output()

    def sync(self) -> None:
        """Write the path, the L1 parameters and the active item's test to :attr:`vec` (when
        any of them changed since the last call)."""
        key = (self._path, self.mission, self.params, self.current, self.mode, self.paused)
        old = self._synced
        if (old is not None and key[0] is old[0] and key[1] is old[1] and key[2] is old[2]
                and key[3:] == old[3:]):
            return
        self._synced = key
        v, p, l1 = self.vec, self._path, self.params.l1
        v[N_PERIOD], v[N_DAMP], v[N_ROLL], v[N_G] = (l1.period_s, l1.damping,
                                                     l1.roll_limit_rad, l1.g_mps2)
        if p is None:
            v[N_PATH] = PATH_NONE
        else:
            v[N_PATH] = PATH_LINE if p[0] == "line" else PATH_CIRCLE
            v[N_P:N_P + len(p) - 1] = [float(x) for x in p[1:]]  # type: ignore[arg-type]
        v[N_SEQ] = self.current if self.mode == "AUTO" else -1
        it = self.item if not self.paused else None
        v[N_CHECK] = CHECK_NONE
        if it is None or p is None:
            return
        if it.kind == "waypoint" and p[0] == "line":
            assert it.north_m is not None and it.east_m is not None
            _, an, ae, bn, be = p
            v[N_CHECK] = CHECK_WAYPOINT
            v[N_ITEM], v[N_ITEM + 1] = it.north_m, it.east_m
            v[N_SWITCH] = self._switch_distance(it.acceptance_m or self.params.wp_radius_m,
                                                ab_dir=(float(bn) - float(an),  # type: ignore[arg-type]
                                                        float(be) - float(ae)))  # type: ignore[arg-type]
            v[N_PASS_BY] = 1.0 if it.pass_by_m else 0.0
        elif it.kind == "loiter_turns":
            v[N_CHECK], v[N_GOAL] = CHECK_TURNS, 2.0 * math.pi * it.turns
        elif it.kind == "loiter_time":
            v[N_CHECK], v[N_GOAL] = CHECK_TIME, it.time_s
        elif it.kind == "loiter_to_alt":
            assert it.alt_msl_m is not None
            v[N_CHECK], v[N_GOAL] = CHECK_ALT, it.alt_msl_m
            v[N_ALT_TOL] = self.params.alt_tolerance_m
        elif it.kind == "takeoff" and p[0] == "line":
            assert it.alt_msl_m is not None
            v[N_CHECK], v[N_GOAL] = CHECK_CLIMB, it.alt_msl_m
            v[N_ALT_TOL] = self.params.alt_tolerance_m
        elif it.kind in LOITER_KINDS:
            v[N_CHECK] = CHECK_LOITER

    # -- inside ----------------------------------------------------------------------------
    def _advance(self) -> None:
        """The active item is done (:func:`~autopilot.tick.nav.nav_tick` said so): log it and
        start the next."""
        p, v = self._path, self.vec
        assert p is not None
        if v[N_HOW] != 0.0:  # a waypoint: how and how far from its point
            self.reached_log.append((self.current, self._t_s, float(v[N_DIST]),
                                     HOW_NAMES[int(v[N_HOW])]))
            self._last_point = (float(p[3]), float(p[4]))  # type: ignore[arg-type]
        elif v[N_CHECK] == CHECK_CLIMB:  # a takeoff: where the climb ended
            self._text(f"takeoff: {self._h_m:.0f} m reached")
            self._last_point = self._pos
        else:  # a loiter: about its centre
            self._last_point = (float(p[1]), float(p[2]))  # type: ignore[arg-type]
        self._emit(NavEvent("reached", self.current))
        self._next(self.current + 1)

    def _switch_distance(self, acc: float, ab_dir: tuple[float, float]) -> float:
        """ArduPilot's turn anticipation: the full radius before a turn of 90° or more onto the
        next waypoint's leg, proportionally less before a shallower one (a straight-on
        waypoint is reached at its finish line)."""
        nxt = self.current + 1
        if nxt >= len(self.mission) or self.mission[nxt].kind != "waypoint":
            return acc
        p = self._path
        assert p is not None
        it = self.mission[nxt]
        assert it.north_m is not None and it.east_m is not None
        cn, ce = it.north_m - float(p[3]), it.east_m - float(p[4])  # type: ignore[arg-type]
        if math.hypot(cn, ce) < 1e-6 or math.hypot(*ab_dir) < 1e-6:
            return acc
        turn = abs((math.atan2(ce, cn) - math.atan2(ab_dir[1], ab_dir[0]) + math.pi)
                   % (2.0 * math.pi) - math.pi)
        return acc * min(1.0, turn / (0.5 * math.pi))

    def _next(self, seq: int) -> None:
        if seq >= len(self.mission):
            last = len(self.mission) - 1
            self._emit(NavEvent("mission_end", last))
            self._enter_loiter("mission complete", self._last_point)
            return
        self._start_item(seq)

    def _enter_loiter(self, why: str, at: tuple[float, float] | None = None) -> None:
        self._set_mode("LOITER")
        self._text(f"{why}: loitering")
        self._loiter_path(at or self._pos, self.params.loiter_radius_m)

    def _start_item(self, seq: int) -> None:
        """Fly item ``seq``, acting on instantaneous items (speed, jump, rtl) at once."""
        for _ in range(_MAX_CHAIN):
            if seq >= len(self.mission):
                self._next(seq)
                return
            it = self.mission[seq]
            self._set_current(seq)
            if it.kind == "change_speed":
                self._change_speed(seq, it)
                self._emit(NavEvent("reached", seq))
                seq += 1
                continue
            if it.kind == "jump":
                left = self._jumps.get(seq, it.repeat)
                if left != 0:
                    if left > 0:
                        self._jumps[seq] = left - 1
                    self._last_point = None
                    seq = it.jump_to
                else:
                    self._jumps.pop(seq, None)  # an outer loop may run this one again
                    seq += 1
                continue
            if it.alt_msl_m is not None:
                self.alt_target_msl_m = it.alt_msl_m
            if it.kind == "rtl":
                self._emit(NavEvent("reached", seq))
                self._emit(NavEvent("mission_end", seq))
                self.return_to_launch()
                return
            centre = ((it.north_m, it.east_m) if it.north_m is not None
                      and it.east_m is not None else self._pos)
            if it.kind == "takeoff":  # wings level along the track flown now, far ahead
                n0, e0 = self._pos
                vn, ve = self._track
                speed = math.hypot(vn, ve)
                un, ue = (vn / speed, ve / speed) if speed > 1.0 else (1.0, 0.0)
                self._path = ("line", n0, e0, n0 + TAKEOFF_LINE_M * un,
                              e0 + TAKEOFF_LINE_M * ue)
                self._reset_loiter()
                return
            if it.kind == "waypoint":
                a = self._last_point or self._pos
                b = centre
                if it.pass_by_m:  # the leg moved sideways: the point |pass_by| on its right
                    dn, de = b[0] - a[0], b[1] - a[1]
                    d = max(math.hypot(dn, de), 1e-6)
                    off_n, off_e = de / d * it.pass_by_m, -dn / d * it.pass_by_m
                    a, b = (a[0] + off_n, a[1] + off_e), (b[0] + off_n, b[1] + off_e)
                self._path = ("line", a[0], a[1], b[0], b[1])
                self._reset_loiter()
            else:
                self._loiter_path(centre, it.radius_m or self.params.loiter_radius_m)
            return
        self._text("a jump loop with nothing to fly: loitering")
        self._enter_loiter("stopped")

    def _loiter_path(self, centre: tuple[float, float], radius_m: float) -> None:
        self._path = ("circle", centre[0], centre[1], radius_m)
        self._reset_loiter()

    def _reset_loiter(self) -> None:
        v = self.vec
        v[N_CAPT], v[N_SWEPT], v[N_BEAR] = math.nan, 0.0, math.nan

    def _set_current(self, seq: int) -> None:
        if seq != self.current:
            self.current = seq
            self._emit(NavEvent("current", seq))

    def _set_mode(self, mode: str) -> None:
        if mode != self.mode:
            self.mode = mode
            self._emit(NavEvent("mode", text=mode))
        if mode != "GUIDED":
            self._guided = None

    def _change_speed(self, seq: int, it: NavItem) -> None:
        """A change_speed item: its airspeed target, or (a ground speed) the minimum ground
        speed from now on, as ArduPlane takes a mission's ground speed: the airspeed target
        is kept, and raised when the ground speed would fall below it."""
        if it.unflown:
            self._text(f"item {seq}: {it.unflown} not flown (the autopilot sets its climb and "
                       "throttle)")
        g = it.ground_speed_mps
        if it.reset == "airspeed":
            if self.cruise_airspeed_mps is not None:
                self.speed_target_mps = self.cruise_airspeed_mps
                self._text(f"item {seq}: airspeed back to the cruise, "
                           f"{self.cruise_airspeed_mps:.1f} m/s")
        elif it.reset == "ground_speed":
            self.min_ground_speed_mps = None
            self._text(f"item {seq}: no minimum ground speed from now on")
        elif g is not None:
            self.min_ground_speed_mps = g
            self._text(f"item {seq}: minimum ground speed {g:.1f} m/s (the airspeed rises "
                       "within the envelope to hold it against a headwind)")
        elif it.speed_mps is not None:
            self.speed_target_mps = it.speed_mps

    def _text(self, text: str) -> None:
        self._emit(NavEvent("text", text=text))

    def _emit(self, ev: NavEvent) -> None:
        self.history.append((self._t_s, ev))
        self._events.append(ev)
        if len(self._events) > _MAX_QUEUED:  # nobody drains them (a headless flight)
            del self._events[:len(self._events) - _MAX_QUEUED]


def with_params(nav: Navigator, values: Mapping[str, float]) -> None:
    """Set NAV_PARAMS values on a navigator (ValueError naming a bad one; nothing changed)."""
    merged = nav.params.values()
    merged.update(values)
    nav.params = NavParams.from_values(merged)
