"""The MAVLink mission protocol, enough for ground stations' connection sequences.

Download (MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST(_INT) →
MISSION_ITEM(_INT) → MISSION_ACK), upload (MISSION_COUNT → MISSION_REQUEST_INT
… → MISSION_ACK) and clear (MISSION_CLEAR_ALL → MISSION_ACK) are
handshake-correct.  An uploaded mission is stored (and can be downloaded
again) but not flown: waypoint missions are not executed yet, and the upload's
final STATUSTEXT says so.  Fence and rally lists are always empty; uploading
them is refused as unsupported.  Guided-mode MISSION_ITEMs (current = 2 or 3)
are not handled here but by the bridge, as setpoints.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any, Protocol

from pymavlink.dialects.v20 import common as mavlink

from mavlink_bridge.types import Severity

M = mavlink
_MISSION = M.MAV_MISSION_TYPE_MISSION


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


@dataclass(slots=True)
class _Upload:
    origin: Any
    count: int
    items: list[Item]
    last_request_s: float
    retries: int = 0


def _is_global(frame: int) -> bool:
    return frame in (0, 3, 5, 6, 10, 11)


class MissionServer:
    """Serves the mission list to ground stations; replies through ``send``."""

    def __init__(
        self,
        send: Callable[[Any, Any], None],
        notify: Callable[[str, Severity], None],
        *,
        capacity: int,
        timeout_s: float,
        retries: int,
        clock: Callable[[], float],
    ) -> None:
        self._send = send
        self._notify = notify
        self._capacity = capacity
        self._timeout_s = timeout_s
        self._retries = retries
        self._clock = clock
        self.items: list[Item] = []
        self._upload: _Upload | None = None

    # -- download ---------------------------------------------------------------

    def on_request_list(self, origin: Origin, msg: Any) -> None:
        mission_type = getattr(msg, "mission_type", _MISSION)
        count = len(self.items) if mission_type == _MISSION else 0
        self._send(
            origin,
            M.MAVLink_mission_count_message(origin.sysid, origin.compid, count, mission_type),
        )

    def on_request(self, origin: Origin, msg: Any, as_int: bool) -> None:
        mission_type = getattr(msg, "mission_type", _MISSION)
        items = self.items if mission_type == _MISSION else []
        if not 0 <= msg.seq < len(items):
            self._ack(origin, M.MAV_MISSION_INVALID_SEQUENCE, mission_type)
            return
        it = items[msg.seq]
        if as_int:
            scale = 1e7 if _is_global(it.frame) else 1e4
            out = M.MAVLink_mission_item_int_message(
                origin.sysid,
                origin.compid,
                msg.seq,
                it.frame,
                it.command,
                it.current,
                it.autocontinue,
                *it.params,
                round(it.x * scale),
                round(it.y * scale),
                it.z,
                mission_type,
            )
        else:
            out = M.MAVLink_mission_item_message(
                origin.sysid,
                origin.compid,
                msg.seq,
                it.frame,
                it.command,
                it.current,
                it.autocontinue,
                *it.params,
                it.x,
                it.y,
                it.z,
                mission_type,
            )
        self._send(origin, out)

    def on_ack(self, origin: Origin, msg: Any) -> None:
        """A ground station's MISSION_ACK ends its download; nothing to do."""

    # -- upload and clear -------------------------------------------------------

    def on_count(self, origin: Origin, msg: Any) -> None:
        mission_type = getattr(msg, "mission_type", _MISSION)
        if msg.count == 0:
            if mission_type == _MISSION:
                self.items = []
            self._upload = None
            self._ack(origin, M.MAV_MISSION_ACCEPTED, mission_type)
            return
        if mission_type != _MISSION:
            self._ack(origin, M.MAV_MISSION_UNSUPPORTED, mission_type)
            self._notify("fence/rally upload refused: not supported", Severity.WARNING)
            return
        if msg.count > self._capacity:
            self._ack(origin, M.MAV_MISSION_NO_SPACE, mission_type)
            self._notify(
                f"mission of {msg.count} items refused: at most {self._capacity}", Severity.WARNING
            )
            return
        self._upload = _Upload(origin, msg.count, [], self._clock())
        self._request_next()

    def on_item(self, origin: Origin, msg: Any, as_int: bool) -> None:
        up = self._upload
        if up is None or origin != up.origin:
            return  # not an upload we are running: ignore (the sender will time out)
        if getattr(msg, "mission_type", _MISSION) != _MISSION:
            return
        expected = len(up.items)
        if msg.seq != expected:
            self._request_next()  # duplicate or out of order: ask again for the one we need
            return
        if as_int:
            scale = 1e-7 if _is_global(msg.frame) else 1e-4
            x, y = msg.x * scale, msg.y * scale
        else:
            x, y = msg.x, msg.y
        up.items.append(
            Item(
                msg.frame,
                msg.command,
                msg.current,
                msg.autocontinue,
                (msg.param1, msg.param2, msg.param3, msg.param4),
                x,
                y,
                msg.z,
            )
        )
        if len(up.items) < up.count:
            up.retries = 0
            self._request_next()
            return
        self.items = up.items
        self._upload = None
        self._ack(origin, M.MAV_MISSION_ACCEPTED, _MISSION)
        self._notify(
            f"mission of {len(self.items)} items stored, not flown: "
            "waypoint missions are not executed yet",
            Severity.NOTICE,
        )

    def on_clear_all(self, origin: Origin, msg: Any) -> None:
        mission_type = getattr(msg, "mission_type", _MISSION)
        if mission_type in (_MISSION, M.MAV_MISSION_TYPE_ALL):
            self.items = []
        self._upload = None
        self._ack(origin, M.MAV_MISSION_ACCEPTED, mission_type)

    def on_partial_list(self, origin: Origin, msg: Any) -> None:
        self._ack(origin, M.MAV_MISSION_UNSUPPORTED, getattr(msg, "mission_type", _MISSION))

    @property
    def busy(self) -> bool:
        """An upload is in progress (``tick`` may have to re-ask for an item)."""
        return self._upload is not None

    def tick(self) -> None:
        """Re-ask for the awaited item after a timeout; give up after a few tries."""
        up = self._upload
        if up is None or self._clock() - up.last_request_s < self._timeout_s:
            return
        if up.retries >= self._retries:
            self._upload = None
            self._ack(up.origin, M.MAV_MISSION_OPERATION_CANCELLED, _MISSION)
            self._notify("mission upload timed out", Severity.WARNING)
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
        self._send(
            o, M.MAVLink_mission_request_int_message(o.sysid, o.compid, len(up.items), _MISSION)
        )

    def _ack(self, origin: Origin, result: int, mission_type: int) -> None:
        self._send(
            origin, M.MAVLink_mission_ack_message(origin.sysid, origin.compid, result, mission_type)
        )
