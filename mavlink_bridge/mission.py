"""The MAVLink mission protocol, both ways, with the items converted for the vehicle.

Upload (MISSION_COUNT → MISSION_REQUEST_INT … → MISSION_ACK, items as
MISSION_ITEM_INT or legacy MISSION_ITEM), download (MISSION_REQUEST_LIST →
MISSION_COUNT → MISSION_REQUEST(_INT) → MISSION_ITEM(_INT) → MISSION_ACK) and
clear (MISSION_CLEAR_ALL → MISSION_ACK).  Each uploaded item is checked as it
arrives (:func:`convert`): an item the vehicle cannot fly ends the upload at
once with the MISSION_ACK error code that names the problem and a STATUSTEXT
naming the item and the reason; the mission already loaded is kept.  A whole,
valid upload is handed to the vehicle (``Vehicle.load_mission``), which may
still refuse it (altitude outside the envelope, a point too far from home) —
again with the old mission kept.

Sequence numbers: seq 0 is the first item (the MAVLink convention), except
that a seq-0 NAV_WAYPOINT in frame GLOBAL (0) is taken as ArduPilot's *home
slot*, which ArduPilot ground tools (QGroundControl for an ArduPilot vehicle,
MAVProxy's ``wp`` files) always put there: it is stored and downloaded again
but not flown, and the vehicle's item i is then MAVLink seq i + 1.

The fence and rally lists (``mission_type`` FENCE, RALLY) go by the same protocol, each its
own :class:`MissionServer` with its own :class:`ListKind`: fence items are
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION/EXCLUSION (param1: the polygon's vertex count,
its vertices in a row), NAV_FENCE_CIRCLE_INCLUSION/EXCLUSION (param1: the radius, m) and
NAV_FENCE_RETURN_POINT; rally items are MAV_CMD_NAV_RALLY_POINT.  A vehicle without them
(no :class:`~mavlink_bridge.types.FenceVehicle` methods) has both lists empty and refuses
uploads as UNSUPPORTED.  Guided-mode MISSION_ITEMs (current = 2 or 3) are not handled here
but by the bridge.

Over a lossy link (docs/mavlink.md, "Lossy links"): the awaited item is
re-requested every ``timeout_s`` until it comes, and the upload is given up
with MISSION_ACK OPERATION_CANCELLED after ``retries`` re-requests of one
item.  An item already received again (a duplicate) is dropped; an item ahead
of the awaited one is dropped and the awaited one re-requested at once; a
repeated MISSION_COUNT from the uploader starts its upload again from seq 0;
the final MISSION_ACK of an upload the vehicle ended is sent again when the
ground station repeats an item of it (its copy was lost).  One upload at a
time: a MISSION_COUNT or MISSION_CLEAR_ALL from another ground station meanwhile
gets MISSION_ACK DENIED, and the upload in progress goes on.  Nothing of an
upload reaches the vehicle before its last item: the stored mission is the old
one or the whole new one, never a part.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any, Protocol

from pymavlink.dialects.v20 import common as mavlink

from mavlink_bridge.types import (
    FenceZoneData,
    MissionItem,
    RallyPointData,
    Result,
    Severity,
    Vehicle,
    VehicleTelemetry,
    change_speed_fields,
)

M = mavlink
_MISSION = M.MAV_MISSION_TYPE_MISSION

FRAME_GLOBAL, FRAME_MISSION, FRAME_GLOBAL_RELATIVE_ALT = 0, 2, 3
FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT = 5, 6
#: Frames a positioned item may use (altitude MSL or above home).
POSITION_FRAMES = (FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT,
                   FRAME_GLOBAL_RELATIVE_ALT_INT)
_RELATIVE = (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT)

#: The mission commands the vehicle flies.
SUPPORTED_COMMANDS = (
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TURNS,
    M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_LOITER_TO_ALT, M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_DO_JUMP, M.MAV_CMD_NAV_TAKEOFF,
)
_POSITIONED = (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TURNS,
               M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_LOITER_TO_ALT)
#: MISSION_ACK code for a refusal that names one field (Result.field).
FIELD_CODES = {
    "param1": M.MAV_MISSION_INVALID_PARAM1, "param2": M.MAV_MISSION_INVALID_PARAM2,
    "param3": M.MAV_MISSION_INVALID_PARAM3, "param4": M.MAV_MISSION_INVALID_PARAM4,
    "lat": M.MAV_MISSION_INVALID_PARAM5_X, "lon": M.MAV_MISSION_INVALID_PARAM6_Y,
    "alt": M.MAV_MISSION_INVALID_PARAM7,
}


class Origin(Hashable, Protocol):
    """Who sent a message (the bridge's reply address)."""

    @property
    def sysid(self) -> int: ...

    @property
    def compid(self) -> int: ...


@dataclass(frozen=True, slots=True)
class Item:
    """One stored mission item; x/y in degrees for global frames (as MISSION_ITEM)."""

    frame: int
    command: int
    current: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: float
    y: float
    z: float


@dataclass(frozen=True, slots=True)
class Refusal:
    """Why an item cannot be flown: the MISSION_ACK code (MAV_MISSION_RESULT) and the reason."""

    code: int
    reason: str


def command_name(command: int) -> str:
    """``NAV_WAYPOINT`` for 16; ``command 1234`` for a number MAVLink does not name."""
    entry = M.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else f"command {command}"


def is_home_slot(seq: int, it: Item) -> bool:
    """ArduPilot's home entry: a seq-0 NAV_WAYPOINT in frame GLOBAL (see the module docstring)."""
    return seq == 0 and it.command == M.MAV_CMD_NAV_WAYPOINT and it.frame == FRAME_GLOBAL


def _is_global(frame: int) -> bool:
    return frame in (0, 3, 5, 6, 10, 11)


def _param(it: Item, i: int) -> float:
    return it.params[i - 1]


def _finite_param(it: Item, i: int, what: str) -> float | Refusal:
    v = _param(it, i)
    if not math.isfinite(v):
        return Refusal(FIELD_CODES[f"param{i}"], f"{what} (param{i}) {v} is not a finite number")
    return v


def _position(it: Item, t: VehicleTelemetry, optional: bool
              ) -> tuple[float | None, float | None, float] | Refusal:
    """(lat_rad, lon_rad, alt_msl_m) of a positioned item; lat/lon None for 0, 0 if optional."""
    if it.frame not in POSITION_FRAMES:
        if it.frame in (10, 11):
            return Refusal(M.MAV_MISSION_UNSUPPORTED_FRAME,
                           f"frame {it.frame} (terrain altitude): no terrain data")
        return Refusal(M.MAV_MISSION_UNSUPPORTED_FRAME,
                       f"frame {it.frame} not supported (use 0, 3, 5 or 6: global, MSL or "
                       "above home)")
    if not (math.isfinite(it.x) and abs(it.x) <= 90.0):
        return Refusal(M.MAV_MISSION_INVALID_PARAM5_X, f"latitude {it.x} is not in [-90, 90] deg")
    if not (math.isfinite(it.y) and abs(it.y) <= 180.0):
        return Refusal(M.MAV_MISSION_INVALID_PARAM6_Y,
                       f"longitude {it.y} is not in [-180, 180] deg")
    if not math.isfinite(it.z):
        return Refusal(M.MAV_MISSION_INVALID_PARAM7, f"altitude {it.z} is not a finite number")
    alt = it.z + (t.home_alt_msl_m if it.frame in _RELATIVE else 0.0)
    if it.x == 0.0 and it.y == 0.0:
        if not optional:
            return Refusal(M.MAV_MISSION_INVALID_PARAM5_X,
                           "position 0, 0 (no position): a waypoint needs its latitude/longitude")
        return None, None, alt
    return math.radians(it.x), math.radians(it.y), alt


def convert(it: Item, t: VehicleTelemetry) -> MissionItem | Refusal:
    """The vehicle's item for MAVLink item ``it`` (x/y in degrees), or why it is refused.

    Altitudes become MSL with the telemetry's home; a loiter at lat = lon = 0
    loiters where the vehicle is when it starts (as ArduPilot).  DO_JUMP's
    target stays a MAVLink seq here (:class:`MissionServer` maps it).
    """
    c = it.command
    if c not in SUPPORTED_COMMANDS:
        return Refusal(M.MAV_MISSION_UNSUPPORTED,
                       "not supported (flown: NAV_WAYPOINT, NAV_LOITER_UNLIM/TURNS/TIME/TO_ALT, "
                       "NAV_TAKEOFF, NAV_RETURN_TO_LAUNCH, DO_CHANGE_SPEED, DO_JUMP)")
    if c == M.MAV_CMD_NAV_TAKEOFF:
        # ArduPlane's: climb to the altitude from where the vehicle is, along its track; the
        # pitch (param1) and the position are the autopilot's own
        if it.frame not in POSITION_FRAMES:
            return Refusal(M.MAV_MISSION_UNSUPPORTED_FRAME,
                           f"frame {it.frame}: a takeoff's altitude is MSL or above home "
                           "(frames 0, 3, 5, 6)")
        if not math.isfinite(it.z):
            return Refusal(M.MAV_MISSION_INVALID_PARAM7,
                           f"altitude {it.z} is not a finite number")
        return MissionItem("takeoff", None, None,
                           it.z + (t.home_alt_msl_m if it.frame in _RELATIVE else 0.0))
    if c in _POSITIONED:
        pos = _position(it, t, optional=c != M.MAV_CMD_NAV_WAYPOINT)
        if isinstance(pos, Refusal):
            return pos
        lat, lon, alt = pos
        if c == M.MAV_CMD_NAV_WAYPOINT:
            acc = _finite_param(it, 2, "acceptance radius")
            if isinstance(acc, Refusal):
                return acc
            if acc < 0.0:
                return Refusal(M.MAV_MISSION_INVALID_PARAM2,
                               f"acceptance radius (param2) {acc:g} m must be >= 0")
            pass_by = _finite_param(it, 3, "pass-by distance")
            if isinstance(pass_by, Refusal):
                return pass_by
            return MissionItem("waypoint", lat, lon, alt, acceptance_m=acc, pass_by_m=pass_by)
        radius_index = 2 if c == M.MAV_CMD_NAV_LOITER_TO_ALT else 3
        radius = _finite_param(it, radius_index, "loiter radius")
        if isinstance(radius, Refusal):
            return radius
        if c == M.MAV_CMD_NAV_LOITER_UNLIM:
            return MissionItem("loiter_unlim", lat, lon, alt, radius_m=radius)
        if c == M.MAV_CMD_NAV_LOITER_TO_ALT:
            return MissionItem("loiter_to_alt", lat, lon, alt, radius_m=radius)
        amount = _finite_param(it, 1, "turns" if c == M.MAV_CMD_NAV_LOITER_TURNS else "time")
        if isinstance(amount, Refusal):
            return amount
        if amount <= 0.0:
            return Refusal(M.MAV_MISSION_INVALID_PARAM1, f"param1 {amount:g} must be > 0")
        if c == M.MAV_CMD_NAV_LOITER_TURNS:
            return MissionItem("loiter_turns", lat, lon, alt, radius_m=radius, turns=amount)
        return MissionItem("loiter_time", lat, lon, alt, radius_m=radius, time_s=amount)
    if c == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return MissionItem("rtl")
    if c == M.MAV_CMD_DO_CHANGE_SPEED:
        fields = change_speed_fields(*it.params[:3])
        if isinstance(fields, tuple):
            return Refusal(FIELD_CODES[fields[0]], fields[1])
        return MissionItem("change_speed", **fields)
    # DO_JUMP: param1 the target seq, param2 the repeat count (-1 forever)
    target, repeat = it.params[0], it.params[1]
    if not (math.isfinite(target) and target >= 0 and target == round(target)):
        return Refusal(M.MAV_MISSION_INVALID_PARAM1,
                       f"jump target (param1) {target} is not an item number")
    if not (math.isfinite(repeat) and repeat >= -1 and repeat == round(repeat)):
        return Refusal(M.MAV_MISSION_INVALID_PARAM2,
                       f"repeat count (param2) {repeat} must be an integer >= -1")
    return MissionItem("jump", jump_to=int(target), repeat=int(repeat))


#: Fence item commands (MAV_CMD_NAV_FENCE_*).
_VERTEX_IN, _VERTEX_OUT = (M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                           M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
_CIRCLE_IN, _CIRCLE_OUT = M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
_RETURN_POINT = M.MAV_CMD_NAV_FENCE_RETURN_POINT
FENCE_COMMANDS = (_VERTEX_IN, _VERTEX_OUT, _CIRCLE_IN, _CIRCLE_OUT, _RETURN_POINT)


@dataclass(frozen=True, slots=True)
class FenceItem:
    """One fence item converted: its command, the polygon's vertex count or the circle's
    radius (m), and its point (rad)."""

    command: int
    amount: float
    lat_rad: float
    lon_rad: float


def _latlon(it: Item) -> tuple[float, float] | Refusal:
    if not (math.isfinite(it.x) and abs(it.x) <= 90.0):
        return Refusal(M.MAV_MISSION_INVALID_PARAM5_X, f"latitude {it.x} is not in [-90, 90] deg")
    if not (math.isfinite(it.y) and abs(it.y) <= 180.0):
        return Refusal(M.MAV_MISSION_INVALID_PARAM6_Y,
                       f"longitude {it.y} is not in [-180, 180] deg")
    if it.x == 0.0 and it.y == 0.0:
        return Refusal(M.MAV_MISSION_INVALID_PARAM5_X, "position 0, 0: a fence or rally point "
                       "needs its latitude/longitude")
    return math.radians(it.x), math.radians(it.y)


def convert_fence(it: Item, t: VehicleTelemetry) -> FenceItem | Refusal:
    """A fence item (MAV_CMD_NAV_FENCE_*), or why it is refused."""
    if it.command not in FENCE_COMMANDS:
        return Refusal(M.MAV_MISSION_UNSUPPORTED,
                       "not a fence item (NAV_FENCE_POLYGON_VERTEX_INCLUSION/EXCLUSION, "
                       "NAV_FENCE_CIRCLE_INCLUSION/EXCLUSION, NAV_FENCE_RETURN_POINT)")
    if not _is_global(it.frame):
        return Refusal(M.MAV_MISSION_UNSUPPORTED_FRAME,
                       f"frame {it.frame}: a fence item needs a global frame (0, 3, 5 or 6)")
    ll = _latlon(it)
    if isinstance(ll, Refusal):
        return ll
    amount = it.params[0]
    if it.command in (_VERTEX_IN, _VERTEX_OUT):
        if not (math.isfinite(amount) and amount == round(amount) and 3 <= amount <= 100):
            return Refusal(M.MAV_MISSION_INVALID_PARAM1,
                           f"vertex count (param1) {amount} must be a whole number in [3, 100]")
    elif it.command in (_CIRCLE_IN, _CIRCLE_OUT) and not (
            math.isfinite(amount) and 1.0 <= amount <= 1e6):
        return Refusal(M.MAV_MISSION_INVALID_PARAM1,
                       f"circle radius (param1) {amount} must be in [1, 1e+06] m")
    return FenceItem(it.command, amount, *ll)


def convert_rally(it: Item, t: VehicleTelemetry) -> RallyPointData | Refusal:
    """A rally point (MAV_CMD_NAV_RALLY_POINT), or why it is refused."""
    if it.command != M.MAV_CMD_NAV_RALLY_POINT:
        return Refusal(M.MAV_MISSION_UNSUPPORTED, "not a rally point (NAV_RALLY_POINT)")
    pos = _position(it, t, optional=False)
    if isinstance(pos, Refusal):
        return pos
    lat, lon, alt = pos
    assert lat is not None and lon is not None
    return RallyPointData(lat, lon, alt)


def fence_zones(items: list[Any]) -> tuple[list[FenceZoneData], tuple[float, float] | None] \
        | Refusal:
    """The zones and return point of a fence upload's items (FenceItem), or why not (the
    whole text): a polygon's vertices come in a row, each giving the same count, as many as
    it says."""
    zones: list[FenceZoneData] = []
    ret: tuple[float, float] | None = None
    i = 0
    while i < len(items):
        f: FenceItem = items[i]
        if f.command == _RETURN_POINT:
            if ret is not None:
                return Refusal(M.MAV_MISSION_INVALID,
                               f"fence refused: item {i} is a second return point (a fence "
                               "has one)")
            ret = (f.lat_rad, f.lon_rad)
            i += 1
        elif f.command in (_CIRCLE_IN, _CIRCLE_OUT):
            zones.append(FenceZoneData("circle", f.command == _CIRCLE_IN,
                                       ((f.lat_rad, f.lon_rad),), f.amount))
            i += 1
        else:
            n = int(f.amount)
            run = items[i:i + n]
            if len(run) < n or any(g.command != f.command or g.amount != f.amount for g in run):
                return Refusal(M.MAV_MISSION_INVALID_PARAM1,
                               f"fence refused: the polygon from item {i} announces {n} "
                               f"vertices, not followed by {n} items of the same command and "
                               "count in a row")
            zones.append(FenceZoneData("polygon", f.command == _VERTEX_IN,
                                       tuple((g.lat_rad, g.lon_rad) for g in run)))
            i += n
    return zones, ret


def _assemble_mission(items: list[Any], offset: int) -> list[Any] | Refusal:
    flown: list[MissionItem] = []
    for seq, item in enumerate(items):
        if item is None:
            continue
        if item.kind == "jump":
            target = item.jump_to - offset
            if not (0 <= target < len(items) - offset) or target == seq - offset:
                what = "the home slot" if offset and item.jump_to == 0 else (
                    "itself" if target == seq - offset else "a missing item")
                return Refusal(M.MAV_MISSION_INVALID_PARAM1,
                               f"item {seq} (DO_JUMP) refused: jump to {item.jump_to} is "
                               f"{what} (items 0..{len(items) - 1})")
            item = MissionItem("jump", jump_to=target, repeat=item.repeat)
        flown.append(item)
    if not flown:
        return Refusal(M.MAV_MISSION_INVALID,
                       "mission refused: nothing to fly besides the home slot")
    return flown


def _call(v: Vehicle, method: str, what: str, *args: Any) -> Result:
    """The vehicle's optional ``method`` (a FenceVehicle's) called with ``args``, or
    UNSUPPORTED when it has none."""
    call = getattr(v, method, None)
    if call is None:
        return Result(False, f"this vehicle has no {what}", unsupported=True)
    answer: Result = call(*args)
    return answer


def _load_fence(v: Vehicle, assembled: Any) -> Result:
    return _call(v, "load_fence", "geofence", *assembled)


def _load_rally(v: Vehicle, points: Any) -> Result:
    return _call(v, "load_rally", "rally points", points)


@dataclass(frozen=True, slots=True)
class ListKind:
    """What differs between the mission, fence and rally lists: the MAV_MISSION_TYPE, a name
    for messages, how an item is converted, whether seq 0 may be ArduPilot's home slot, how
    the converted items become what the vehicle loads (or (seq, why not)), and the vehicle's
    load (an empty list: a clear)."""

    mission_type: int
    name: str
    convert: Callable[[Item, VehicleTelemetry], Any]
    home_slot: bool
    assemble: Callable[[list[Any], int], Any]
    load: Callable[[Vehicle, Any], Result]
    clear: Callable[[Vehicle], Result]
    #: The vehicle method this list needs (None: every vehicle has the list).
    needs: str | None = None


MISSION_LIST = ListKind(_MISSION, "mission", convert, True, _assemble_mission,
                        lambda v, items: v.load_mission(items), lambda v: v.clear_mission())
FENCE_LIST = ListKind(M.MAV_MISSION_TYPE_FENCE, "fence", convert_fence, False,
                      lambda items, _o: fence_zones(items), _load_fence,
                      lambda v: _load_fence(v, ([], None)), "load_fence")
RALLY_LIST = ListKind(M.MAV_MISSION_TYPE_RALLY, "rally", convert_rally, False,
                      lambda items, _o: list(items), _load_rally, lambda v: _load_rally(v, []),
                      "load_rally")


@dataclass(slots=True)
class _Upload:
    origin: Any
    count: int
    items: list[Item]
    converted: list[Any]  # the list kind's items; None: the home slot
    last_request_s: float
    retries: int = 0
    legacy: bool = False  # the sender answers with MISSION_ITEM: ask with MISSION_REQUEST


@dataclass(frozen=True, slots=True)
class _Ended:
    """How the vehicle ended a ground station's last upload: its final MISSION_ACK.

    ``seq`` is the item whose arrival ended it (the last one when accepted, the
    refused one), or None when it timed out (then any item of it is answered).
    """

    count: int
    seq: int | None
    code: int


#: Ground stations whose last upload's final MISSION_ACK is remembered (to send it again).
_ENDED_KEPT = 8


class MissionServer:
    """Serves the mission list to ground stations and loads uploads into the vehicle.

    ``send`` replies to an origin, ``notify`` queues a STATUSTEXT, ``vehicle``
    and ``telemetry`` return the current vehicle and its latest telemetry
    (home, for relative altitudes); ``clock`` (seconds: the wall clock when
    served, simulated time in lockstep tests) times the upload's re-requests:
    every ``timeout_s`` without the awaited item, at most ``retries`` times for
    one item, after which the upload is given up.
    """

    def __init__(
        self,
        send: Callable[[Any, Any], None],
        notify: Callable[[str, Severity], None],
        *,
        capacity: int,
        timeout_s: float,
        retries: int,
        clock: Callable[[], float],
        vehicle: Callable[[], Vehicle],
        telemetry: Callable[[], VehicleTelemetry | None],
        kind: ListKind = MISSION_LIST,
    ) -> None:
        self.kind = kind
        self._type = kind.mission_type
        self._send = send
        self._notify = notify
        self._capacity = capacity
        self._timeout_s = timeout_s
        self._retries = retries
        self._clock = clock
        self._vehicle = vehicle
        self._telemetry = telemetry
        self.items: list[Item] = []
        #: 1 when the stored mission's seq 0 is the home slot (vehicle item i = seq i + 1).
        self.offset = 0
        self._upload: _Upload | None = None
        self._ended: OrderedDict[Any, _Ended] = OrderedDict()
        self.accepted = 0  # uploads loaded into the vehicle
        self.refused = 0  # uploads refused (by the bridge or the vehicle)

    # -- numbering --------------------------------------------------------------

    def seq_of(self, index: int) -> int:
        """MAVLink seq of the vehicle's item ``index``."""
        return index + self.offset

    def index_of(self, seq: int) -> int | None:
        """The vehicle's item index for MAVLink ``seq``; None if there is none (or the home slot).

        Seq 0 with a home slot means the first flown item, as ArduPilot treats it.
        """
        if not (0 <= seq < len(self.items)):
            return None
        if self.offset and seq == 0:
            return 0 if len(self.items) > 1 else None
        return seq - self.offset

    # -- download ---------------------------------------------------------------

    def on_request_list(self, origin: Origin, msg: Any) -> None:
        self._send(
            origin,
            M.MAVLink_mission_count_message(origin.sysid, origin.compid, len(self.items),
                                            self._type),
        )

    def on_request(self, origin: Origin, msg: Any, as_int: bool) -> None:
        mission_type = self._type
        items = self.items
        if not 0 <= msg.seq < len(items):
            self._ack(origin, M.MAV_MISSION_INVALID_SEQUENCE, mission_type)
            return
        it = items[msg.seq]
        if as_int:
            scale = 1e7 if _is_global(it.frame) else 1e4
            out = M.MAVLink_mission_item_int_message(
                origin.sysid, origin.compid, msg.seq, it.frame, it.command, it.current,
                it.autocontinue, *it.params, round(it.x * scale), round(it.y * scale), it.z,
                mission_type,
            )
        else:
            out = M.MAVLink_mission_item_message(
                origin.sysid, origin.compid, msg.seq, it.frame, it.command, it.current,
                it.autocontinue, *it.params, it.x, it.y, it.z, mission_type,
            )
        self._send(origin, out)

    def on_ack(self, origin: Origin, msg: Any) -> None:
        """A ground station's MISSION_ACK: the end of its download (nothing to do), or, with
        OPERATION_CANCELLED during its upload, the upload cancelled (previous mission kept)."""
        up = self._upload
        if (up is None or origin != up.origin
                or getattr(msg, "mission_type", _MISSION) != self._type
                or msg.type != M.MAV_MISSION_OPERATION_CANCELLED):
            return
        self._upload = None
        self._ended.pop(origin, None)  # the ground station ended it: nothing to say again
        name = self.kind.name
        self._notify(f"{name} upload cancelled by the ground station after {len(up.items)} "
                     f"of {up.count} items; previous {name} kept", Severity.WARNING)

    # -- upload and clear -------------------------------------------------------

    def _busy_with_another(self, origin: Origin, what: str) -> bool:
        """True (and ``origin`` told DENIED) if another ground station's upload is running."""
        up = self._upload
        if up is None or origin == up.origin:
            return False
        self._ack(origin, M.MAV_MISSION_DENIED, self._type)
        self._notify(f"{what} from {origin.sysid}/{origin.compid} refused: an upload from "
                     f"{up.origin.sysid}/{up.origin.compid} is in progress", Severity.WARNING)
        return True

    def on_count(self, origin: Origin, msg: Any) -> None:
        mission_type, name = self._type, self.kind.name
        if self._busy_with_another(origin, f"{name} upload of {msg.count} items"):
            return
        # A MISSION_COUNT from the uploader itself (its retry after our request was lost, a
        # duplicate, or a new upload) starts again from seq 0: what is stored then comes from
        # one upload attempt only, never half from an older one.
        self._upload = None
        self._ended.pop(origin, None)
        if msg.count == 0:
            self._clear(origin)
            return
        if self.kind.needs is not None and getattr(self._vehicle(), self.kind.needs,
                                                   None) is None:
            self.refused += 1
            self._ack(origin, M.MAV_MISSION_UNSUPPORTED, mission_type)
            self._notify(f"{name} upload refused: this vehicle has no {name} list",
                         Severity.WARNING)
            return
        if msg.count > self._capacity:
            self.refused += 1
            self._ack(origin, M.MAV_MISSION_NO_SPACE, mission_type)
            self._notify(
                f"{name} of {msg.count} items refused: at most {self._capacity}; "
                f"previous {name} kept", Severity.WARNING
            )
            return
        self._upload = _Upload(origin, msg.count, [], [], self._clock())
        self._request_next()

    def on_item(self, origin: Origin, msg: Any, as_int: bool) -> None:
        up = self._upload
        if up is None or origin != up.origin:
            ended = self._ended.get(origin)
            if ended is not None and 0 <= msg.seq < ended.count and ended.seq in (None, msg.seq):
                # the ground station repeats an item: our final MISSION_ACK was lost
                self._ack(origin, ended.code, self._type)
            return  # not an upload we are running: ignore
        mission_type = getattr(msg, "mission_type", _MISSION)
        if mission_type != self._type:
            self._refuse(f"item {msg.seq} refused: its mission_type {mission_type} is not "
                         f"that of the upload ({self._type}, {self.kind.name})",
                         M.MAV_MISSION_INVALID, msg.seq)
            return
        up.legacy = not as_int
        expected = len(up.items)
        if msg.seq < expected:
            return  # a duplicate of an item we have (the re-request timer covers a lost request)
        if msg.seq != expected:
            self._request_next()  # ahead of the awaited one: dropped, the awaited one asked again
            return
        if as_int:
            scale = 1e-7 if _is_global(msg.frame) else 1e-4
            x, y = msg.x * scale, msg.y * scale
        else:
            x, y = msg.x, msg.y
        it = Item(msg.frame, msg.command, msg.current, msg.autocontinue,
                  (msg.param1, msg.param2, msg.param3, msg.param4), x, y, msg.z)
        t = self._telemetry()
        if self.kind.home_slot and is_home_slot(msg.seq, it):
            converted: Any = None
        elif t is None:
            converted = Refusal(M.MAV_MISSION_ERROR, "no telemetry yet (home unknown)")
        else:
            converted = self.kind.convert(it, t)
        if isinstance(converted, Refusal):
            self._refuse(f"item {msg.seq} ({command_name(it.command)}) refused: "
                         f"{converted.reason}", converted.code, msg.seq)
            return
        up.items.append(it)
        up.converted.append(converted)
        if len(up.items) < up.count:
            up.retries = 0
            self._request_next()
            return
        self._finish(up)

    def _finish(self, up: _Upload) -> None:
        last = up.count - 1
        name = self.kind.name
        offset = 1 if up.converted and up.converted[0] is None else 0
        assembled = self.kind.assemble(up.converted, offset)
        if isinstance(assembled, Refusal):
            self._refuse(assembled.reason, assembled.code, last)
            return
        answer: Result = self.kind.load(self._vehicle(), assembled)
        if not answer.accepted:
            if answer.unsupported:
                self._refuse(f"{name} refused: {answer.reason}", M.MAV_MISSION_UNSUPPORTED,
                             last)
                return
            where = f"item {answer.item + offset}: " if answer.item >= 0 else ""
            code = FIELD_CODES.get(answer.field, M.MAV_MISSION_INVALID)
            self._refuse(f"{name} refused: {where}{answer.reason}", code, last)
            return
        self.items, self.offset = up.items, offset
        self._end(up, M.MAV_MISSION_ACCEPTED, last)
        self.accepted += 1
        home = " (item 0 is the home slot, not flown)" if offset else ""
        self._notify(f"{name} of {len(up.items)} items accepted{home}", Severity.INFO)

    def _end(self, up: _Upload, code: int, seq: int | None) -> None:
        """End the upload with MISSION_ACK ``code``, remembered to be said again if lost."""
        self._upload = None
        self._ended[up.origin] = _Ended(up.count, seq, code)
        self._ended.move_to_end(up.origin)
        while len(self._ended) > _ENDED_KEPT:
            self._ended.popitem(last=False)
        self._ack(up.origin, code, self._type)

    def _refuse(self, text: str, code: int, seq: int) -> None:
        up = self._upload
        assert up is not None
        self.refused += 1
        self._end(up, code, seq)
        self._notify(f"{text}; previous {self.kind.name} kept", Severity.WARNING)

    def _clear(self, origin: Origin, ack: bool = True) -> None:
        answer = self.kind.clear(self._vehicle())
        name = self.kind.name
        if answer.accepted or (answer.unsupported and not self.items):
            self.items, self.offset = [], 0
            if ack:
                self._ack(origin, M.MAV_MISSION_ACCEPTED, self._type)
            if answer.accepted:
                self._notify(f"{name} cleared", Severity.INFO)
        else:
            if ack:
                self._ack(origin, M.MAV_MISSION_DENIED, self._type)
            self._notify(f"{name} clear refused: {answer.reason}", Severity.WARNING)

    def on_clear_all(self, origin: Origin, msg: Any, ack: bool = True) -> None:
        """MISSION_CLEAR_ALL of this list (``ack`` False: one of the lists cleared by a
        MAV_MISSION_TYPE_ALL, the bridge acknowledges once)."""
        if self._busy_with_another(origin, "MISSION_CLEAR_ALL"):
            return
        up = self._upload
        if up is not None:  # the uploader clears: its upload ends with it
            self._upload = None
            self._notify(f"{self.kind.name} upload cancelled by MISSION_CLEAR_ALL after "
                         f"{len(up.items)} of {up.count} items", Severity.WARNING)
        self._ended.pop(origin, None)
        self._clear(origin, ack)

    def on_partial_list(self, origin: Origin, msg: Any) -> None:
        self._ack(origin, M.MAV_MISSION_UNSUPPORTED, self._type)

    def expects_item(self, origin: Origin, seq: int) -> bool:
        """An item ``seq`` from ``origin`` is this list's: its upload is in progress, or it
        ended the upload that item belongs to (whose final MISSION_ACK may have been lost)."""
        if self._upload is not None and self._upload.origin == origin:
            return True
        ended = self._ended.get(origin)
        return ended is not None and 0 <= seq < ended.count and ended.seq in (None, seq)

    @property
    def busy(self) -> bool:
        """An upload is in progress (``tick`` may have to re-ask for an item)."""
        return self._upload is not None

    def tick(self) -> None:
        """Re-ask for the awaited item after ``timeout_s``; give up after ``retries`` re-asks."""
        up = self._upload
        if up is None or self._clock() - up.last_request_s < self._timeout_s:
            return
        if up.retries >= self._retries:
            self._end(up, M.MAV_MISSION_OPERATION_CANCELLED, None)
            name = self.kind.name
            self._notify(f"{name} upload timed out waiting for item {len(up.items)} of "
                         f"{up.count}; previous {name} kept", Severity.WARNING)
            return
        up.retries += 1
        self._request_next()

    # -- helpers ----------------------------------------------------------------

    def _request_next(self) -> None:
        up = self._upload
        if up is None:
            return
        up.last_request_s = self._clock()
        o = up.origin
        request = (M.MAVLink_mission_request_message if up.legacy
                   else M.MAVLink_mission_request_int_message)
        self._send(o, request(o.sysid, o.compid, len(up.items), self._type))

    def _ack(self, origin: Origin, result: int, mission_type: int) -> None:
        self._send(
            origin, M.MAVLink_mission_ack_message(origin.sysid, origin.compid, result, mission_type)
        )
