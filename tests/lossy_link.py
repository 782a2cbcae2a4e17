"""A seeded lossy link and a ground station's mission client, in simulated time.

Used by ``tests/test_mission_lossy.py`` and ``benchmarks/bench_mission_loss.py``
to drive the bridge's mission protocol through loss, duplication, reordering
and delay, deterministically:

* :class:`LinkProfile` / :class:`Pipe`: one direction of a link.  Each message
  is dropped, duplicated, held back (so that later ones overtake it) and
  delayed with its own seeded random draws; the same seed gives the same link.
* :class:`MissionClient`: the ground-station side of the MAVLink mission
  protocol (upload, download, clear, a bare request), written from the
  protocol's description (mavlink.io, "Mission Protocol"), not from the
  bridge: a timeout on every message that needs an answer, the message sent
  again when it expires, given up after a number of tries without progress.
  It can also misbehave on purpose (items twice, out of order, of another
  mission type; silent).
* :class:`LossyRig`: the bridge (over loopback UDP, as served) and a fake
  vehicle that records every mission it is given, and any number of ground
  stations, each behind its own pair of pipes.  Time is the vehicle's
  simulated time, and the bridge's clock is that time too, so its re-request
  timeouts run in lockstep: nothing depends on how fast the machine is.

Every wait here is bounded in simulated time; the socket reads in a step wait
for the datagrams the bridge counted as sent (a wall-clock limit guards only
against a hang).
"""

from __future__ import annotations

import heapq
import math
import random
import select
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from bridge_client import FakeVehicle
from pymavlink.dialects.v20 import common as mavlink

from mavlink_bridge import BridgeConfig, MavlinkBridge, MissionItem, Result

M = mavlink
MISSION = M.MAV_MISSION_TYPE_MISSION
#: The mission protocol's messages (counted as "protocol messages" by the benchmark).
PROTOCOL_TYPES = frozenset({
    "MISSION_COUNT", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ITEM",
    "MISSION_ITEM_INT", "MISSION_ACK", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL",
})
#: A wall-clock guard against a hang while reading what the bridge sent (never reached
#: unless something is broken: loopback datagrams are there as soon as they are sent).
_SOCKET_GUARD_S = 30.0


# ----------------------------------------------------------------------------- the link


@dataclass(frozen=True, slots=True)
class LinkProfile:
    """How one direction of a link mistreats each message (probabilities in [0, 1))."""

    drop: float = 0.0  # the message is lost
    duplicate: float = 0.0  # it arrives twice (each copy delayed on its own)
    reorder: float = 0.0  # it is held back, so that later messages overtake it
    latency_s: float = 0.02  # one-way delay of every message, s
    jitter_s: float = 0.01  # plus a uniform [0, jitter_s) s
    hold_s: float = 0.2  # a held-back message waits up to this much longer, s

    def __post_init__(self) -> None:
        for name in ("drop", "duplicate", "reorder"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value < 1.0):
                raise ValueError(f"{name} must be a probability in [0, 1), got {value!r}")
        for name in ("latency_s", "jitter_s", "hold_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 10.0):
                raise ValueError(f"{name} must be in [0, 10] s, got {value!r}")


def lossy(loss: float) -> LinkProfile:
    """The tests' link at ``loss``: that much dropped, a third as much duplicated and held back."""
    return LinkProfile(drop=loss, duplicate=loss / 3.0, reorder=loss / 3.0)


class Pipe:
    """One direction of a link: messages come out later, twice, out of order or never."""

    def __init__(self, profile: LinkProfile, seed: int) -> None:
        self.profile = profile
        self._rng = random.Random(seed)
        self._queue: list[tuple[float, int, Any]] = []
        self._serial = 0
        #: A test's own drop: called with each message, True drops it (counted in ``dropped``).
        self.drop_if: Callable[[Any], bool] | None = None
        self.sent = self.dropped = self.duplicated = self.held = 0

    def _delay_s(self) -> float:
        p = self.profile
        delay = p.latency_s + self._rng.random() * p.jitter_s
        if self._rng.random() < p.reorder:
            self.held += 1
            delay += self._rng.random() * p.hold_s
        return delay

    def put(self, now_s: float, msg: Any) -> None:
        """Send ``msg`` at ``now_s`` (simulated seconds)."""
        self.sent += 1
        p = self.profile
        lost = self._rng.random() < p.drop  # drawn for every message: the same seed, same fate
        if lost or (self.drop_if is not None and self.drop_if(msg)):
            self.dropped += 1
            return
        copies = 2 if self._rng.random() < p.duplicate else 1
        self.duplicated += copies - 1
        for _ in range(copies):
            self._serial += 1
            heapq.heappush(self._queue, (now_s + self._delay_s(), self._serial, msg))

    def due(self, now_s: float) -> list[Any]:
        """The messages that arrive by ``now_s``, in the order they arrive."""
        out = []
        while self._queue and self._queue[0][0] <= now_s:
            out.append(heapq.heappop(self._queue)[2])
        return out

    def __len__(self) -> int:
        return len(self._queue)


# ----------------------------------------------------------------------------- the client


@dataclass(frozen=True, slots=True)
class WireItem:
    """A mission item as MISSION_ITEM_INT carries it: x/y in degE7 for global frames."""

    frame: int
    command: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float

    @classmethod
    def of(cls, msg: Any) -> WireItem:
        """The item a received MISSION_ITEM_INT carries."""
        return cls(msg.frame, msg.command, (msg.param1, msg.param2, msg.param3, msg.param4),
                   msg.x, msg.y, msg.z)


@dataclass(slots=True)
class Op:
    """One mission operation of a ground station and how it ended."""

    kind: str  # "upload", "download", "clear", "request"
    started_s: float
    ended_s: float | None = None
    #: The MAV_MISSION_RESULT of the MISSION_ACK that ended it; None if it gave up (timeout)
    #: or, for "request", was answered with the item.
    result: int | None = None
    count: int | None = None  # download: the vehicle's MISSION_COUNT
    items: list[Any] = field(default_factory=list)  # download: the MISSION_ITEM_INTs, in order
    sent: int = 0  # protocol messages this ground station sent for it
    resends: int = 0  # of those, sent again because an answer did not come in time
    #: What the vehicle did wrong, as seen from here (an ACCEPTED before the last item, …).
    protocol_errors: list[str] = field(default_factory=list)

    @property
    def done(self) -> bool:
        return self.ended_s is not None

    @property
    def gave_up(self) -> bool:
        return self.done and self.result is None and self.kind != "request"


@dataclass(frozen=True, slots=True)
class Behaviour:
    """How a ground station answers MISSION_REQUEST(_INT) during its upload (all off: correct)."""

    twice: bool = False  # every item sent twice
    ahead: bool = False  # the next item sent first, then the one requested
    stale: bool = False  # the previous item sent first, then the one requested
    #: item seq -> the mission_type to put in that item (a mismatched item)
    item_types: tuple[tuple[int, int], ...] = ()


class MissionClient:
    """The ground-station side of the mission protocol, one operation at a time.

    ``send`` puts a message on the link.  Timeouts (simulated seconds) as the
    protocol recommends: ``timeout_s`` for an answer to MISSION_COUNT,
    MISSION_REQUEST_LIST, MISSION_CLEAR_ALL and an uploaded item, and
    ``item_timeout_s`` for a requested item during a download; the message is
    sent again when one expires, and the operation is given up after
    ``retries`` such re-sends in a row without progress.  While not uploading,
    a MISSION_REQUEST(_INT) is answered with MISSION_ACK OPERATION_CANCELLED
    (the idle state's error, as the protocol suggests), so that a vehicle never
    waits on a ground station that is no longer uploading.
    """

    def __init__(self, send: Callable[[Any], None], *, sysid: int, compid: int,
                 target: tuple[int, int] = (1, 1), timeout_s: float = 1.5,
                 item_timeout_s: float = 0.25, retries: int = 5) -> None:
        self._send_raw = send
        self.sysid, self.compid = sysid, compid
        self._ts, self._tc = target
        self.timeout_s, self.item_timeout_s, self.retries = timeout_s, item_timeout_s, retries
        self.op: Op | None = None
        self.ops: list[Op] = []
        self.silent = False  # True: hears nothing and sends nothing (gone away)
        self._deadline_s = math.inf
        self._tries = 0
        self._resend: Callable[[], None] = lambda: None
        # upload state
        self._items: list[WireItem] = []
        self._mission_type = MISSION
        self._behaviour = Behaviour()
        self._highest_sent = -1
        self._last_sent = -1
        # download / request state
        self._expected = 0
        self._request_seq = 0

    # -- starting operations ---------------------------------------------------

    def _start(self, kind: str, now_s: float) -> Op:
        if self.op is not None and not self.op.done:
            self.op.protocol_errors.append(f"abandoned for a {kind}")
            self.op.ended_s = now_s
        self.op = Op(kind, now_s)
        self.ops.append(self.op)
        self._tries = 0
        return self.op

    def upload(self, items: Sequence[WireItem], now_s: float, *, count: int | None = None,
               mission_type: int = MISSION, behaviour: Behaviour = Behaviour()) -> Op:
        """Upload ``items`` (MISSION_COUNT ``count``, by default their number)."""
        op = self._start("upload", now_s)
        self._items, self._mission_type, self._behaviour = list(items), mission_type, behaviour
        self._highest_sent = self._last_sent = -1
        n = len(self._items) if count is None else count

        def send_count() -> None:
            self._send(M.MAVLink_mission_count_message(self._ts, self._tc, n, mission_type))

        self._resend = send_count
        send_count()
        self._arm(now_s, self.timeout_s)
        return op

    def download(self, now_s: float, mission_type: int = MISSION) -> Op:
        """Download the vehicle's list of ``mission_type``."""
        op = self._start("download", now_s)
        self._mission_type = mission_type
        self._expected = 0

        def send_list() -> None:
            self._send(M.MAVLink_mission_request_list_message(self._ts, self._tc, mission_type))

        self._resend = send_list
        send_list()
        self._arm(now_s, self.timeout_s)
        return op

    def clear(self, now_s: float, mission_type: int = MISSION) -> Op:
        """MISSION_CLEAR_ALL (abandons an upload in progress)."""
        op = self._start("clear", now_s)
        self._mission_type = mission_type

        def send_clear() -> None:
            self._send(M.MAVLink_mission_clear_all_message(self._ts, self._tc, mission_type))

        self._resend = send_clear
        send_clear()
        self._arm(now_s, self.timeout_s)
        return op

    def request(self, seq: int, now_s: float) -> Op:
        """A bare MISSION_REQUEST_INT for ``seq``: ends with the item or a MISSION_ACK."""
        op = self._start("request", now_s)
        self._mission_type, self._request_seq = MISSION, seq

        def send_request() -> None:
            self._send(M.MAVLink_mission_request_int_message(self._ts, self._tc, seq, MISSION))

        self._resend = send_request
        send_request()
        self._arm(now_s, self.timeout_s)
        return op

    def cancel(self, now_s: float) -> None:
        """Cancel the upload in progress: MISSION_ACK OPERATION_CANCELLED, sent once."""
        assert self.op is not None and self.op.kind == "upload" and not self.op.done
        self._send(M.MAVLink_mission_ack_message(self._ts, self._tc,
                                                 M.MAV_MISSION_OPERATION_CANCELLED, MISSION))
        self._end(now_s, M.MAV_MISSION_OPERATION_CANCELLED)

    # -- the protocol ------------------------------------------------------------

    def _send(self, msg: Any) -> None:
        if self.op is not None and not self.op.done:
            self.op.sent += 1
        self._send_raw(msg)

    def _arm(self, now_s: float, timeout_s: float) -> None:
        self._deadline_s = now_s + timeout_s

    def _end(self, now_s: float, result: int | None) -> None:
        op = self.op
        assert op is not None
        op.ended_s, op.result = now_s, result
        self._deadline_s = math.inf

    def _active(self, kind: str) -> Op | None:
        op = self.op
        return op if op is not None and not op.done and op.kind == kind else None

    def poll(self, now_s: float) -> None:
        """Act on an expired timeout: send again, or give up after ``retries`` tries."""
        if self.silent or now_s < self._deadline_s:
            return
        op = self.op
        assert op is not None and not op.done
        if self._tries >= self.retries:
            if op.kind == "upload":  # tell the vehicle, which would otherwise wait on us
                self._send(M.MAVLink_mission_ack_message(
                    self._ts, self._tc, M.MAV_MISSION_OPERATION_CANCELLED, self._mission_type))
            self._end(now_s, None)
            return
        self._tries += 1
        op.resends += 1
        self._resend()
        waiting_for_item = op.kind == "download" and op.count is not None
        self._arm(now_s, self.item_timeout_s if waiting_for_item else self.timeout_s)

    def on_message(self, msg: Any, now_s: float) -> None:
        """A message from the vehicle, as this ground station receives it."""
        if self.silent:
            return
        kind = msg.get_type()
        if getattr(msg, "target_system", self.sysid) not in (0, self.sysid):
            return
        if kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
            self._on_request(msg, now_s)
        elif kind == "MISSION_ACK":
            self._on_ack(msg, now_s)
        elif kind == "MISSION_COUNT":
            self._on_count(msg, now_s)
        elif kind == "MISSION_ITEM_INT":
            self._on_item(msg, now_s)

    def _item_message(self, seq: int) -> Any:
        it = self._items[seq]
        mission_type = dict(self._behaviour.item_types).get(seq, self._mission_type)
        return M.MAVLink_mission_item_int_message(
            self._ts, self._tc, seq, it.frame, it.command, 0, 1, *it.params, it.x, it.y, it.z,
            mission_type)

    def _on_request(self, msg: Any, now_s: float) -> None:
        op = self._active("upload")
        if op is None:
            self._send_raw(M.MAVLink_mission_ack_message(
                self._ts, self._tc, M.MAV_MISSION_OPERATION_CANCELLED,
                getattr(msg, "mission_type", MISSION)))
            return
        seq = msg.seq
        if not 0 <= seq < len(self._items):
            op.protocol_errors.append(f"request for seq {seq} of {len(self._items)}")
            return
        b = self._behaviour
        before = [seq + 1] if b.ahead and seq + 1 < len(self._items) else []
        before += [seq - 1] if b.stale and seq > 0 else []
        for s in before:
            self._send(self._item_message(s))
        self._send(self._item_message(seq))
        if b.twice:
            self._send(self._item_message(seq))
        self._highest_sent = max(self._highest_sent, seq, *before)
        self._last_sent = seq

        def send_last() -> None:
            self._send(self._item_message(self._last_sent))

        self._resend = send_last
        self._tries = 0  # the vehicle is asking: progress
        self._arm(now_s, self.timeout_s)

    def _on_ack(self, msg: Any, now_s: float) -> None:
        op = self.op
        if op is None or op.done or getattr(msg, "mission_type", MISSION) != self._mission_type:
            return
        if op.kind == "upload":
            if msg.type == M.MAV_MISSION_ACCEPTED and self._highest_sent < len(self._items) - 1:
                op.protocol_errors.append(
                    f"ACCEPTED after items 0..{self._highest_sent} of {len(self._items)}")
            self._end(now_s, msg.type)
        elif op.kind != "download" or msg.type != M.MAV_MISSION_ACCEPTED:
            self._end(now_s, msg.type)  # a download ends with an error ACK only

    def _on_count(self, msg: Any, now_s: float) -> None:
        op = self._active("download")
        if (op is None or op.count is not None
                or getattr(msg, "mission_type", MISSION) != self._mission_type):
            return  # a duplicate, or not ours
        op.count = msg.count
        self._tries = 0
        if msg.count == 0:
            self._finish_download(now_s)
            return
        self._request_expected()
        self._resend = self._request_expected
        self._arm(now_s, self.item_timeout_s)

    def _request_expected(self) -> None:
        self._send(M.MAVLink_mission_request_int_message(self._ts, self._tc, self._expected,
                                                         self._mission_type))

    def _on_item(self, msg: Any, now_s: float) -> None:
        req = self._active("request")
        if req is not None and msg.seq == self._request_seq:
            req.items.append(msg)
            self._end(now_s, None)
            return
        op = self._active("download")
        if op is None or op.count is None or msg.seq != self._expected:
            return  # a duplicate or a stray: the timer asks again for the one we need
        op.items.append(msg)
        self._expected += 1
        self._tries = 0
        if self._expected == op.count:
            self._finish_download(now_s)
            return
        self._request_expected()
        self._arm(now_s, self.item_timeout_s)

    def _finish_download(self, now_s: float) -> None:
        self._send(M.MAVLink_mission_ack_message(self._ts, self._tc, M.MAV_MISSION_ACCEPTED,
                                                 self._mission_type))
        self._end(now_s, M.MAV_MISSION_ACCEPTED)


# ----------------------------------------------------------------------------- the rig


class RecordingVehicle(FakeVehicle):
    """The fake vehicle, keeping every mission it loaded and every clear, in order."""

    def __init__(self) -> None:
        super().__init__()
        self.events: list[tuple[float, str, list[MissionItem]]] = []  # (sim t, what, mission)

    def load_mission(self, items: Sequence[MissionItem]) -> Result:
        answer = super().load_mission(items)
        if answer.accepted:
            self.events.append((self.t_s, "load", list(items)))
        return answer

    def clear_mission(self) -> Result:
        answer = super().clear_mission()
        if answer.accepted:
            self.events.append((self.t_s, "clear", []))
        return answer


@dataclass
class Station:
    """A ground station behind its own pair of pipes."""

    name: str
    sock: socket.socket
    up: Pipe  # ground station -> vehicle
    down: Pipe  # vehicle -> ground station
    client: MissionClient
    encoder: Any
    decoder: Any
    #: The vehicle's mission-protocol messages to this station as sent (before the link):
    #: (simulated time, message).
    heard: list[tuple[float, Any]] = field(default_factory=list)
    #: The vehicle's STATUSTEXTs to this station as sent (chunks joined): (time, text).
    texts: list[tuple[float, str]] = field(default_factory=list)
    _chunks: dict[int, str] = field(default_factory=dict)

    def hear_text(self, now_s: float, msg: Any) -> None:
        """Keep a STATUSTEXT (its chunks joined: MAVLink 2 splits texts of over 50 characters)."""
        if msg.id == 0:
            self.texts.append((now_s, msg.text))
            return
        text = self._chunks.get(msg.id, "") + msg.text
        if len(msg.text) < 50:
            self._chunks.pop(msg.id, None)
            self.texts.append((now_s, text))
        else:
            self._chunks[msg.id] = text

    def said(self, part: str) -> bool:
        """Whether the vehicle sent this station a STATUSTEXT containing ``part``."""
        return any(part in text for _, text in self.texts)


class LossyRig:
    """The bridge, a recording fake vehicle and ground stations on lossy links, in lockstep.

    Each :meth:`step` advances simulated time by ``dt_s``: the messages due on
    the uplinks reach the bridge, the bridge ticks (its clock is the vehicle's
    simulated time), what it sent goes onto the downlinks, the messages due
    there reach the clients, and the clients act on expired timeouts.
    ``checks`` run after every step (the tests' invariants).
    """

    def __init__(self, config: BridgeConfig | None = None, dt_s: float = 0.02) -> None:
        self.vehicle = RecordingVehicle()
        self.bridge = MavlinkBridge(self.vehicle, ["udpin:127.0.0.1:0"], config=config,
                                    clock=lambda: self.vehicle.t_s)
        self.port = self.bridge.local_addresses[0][1]
        self.dt_s = dt_s
        self.stations: list[Station] = []
        self.checks: list[Callable[[], None]] = []
        self.bridge.tick(self.vehicle.telemetry())

    @property
    def now_s(self) -> float:
        return self.vehicle.t_s

    def station(self, name: str, *, up: LinkProfile, down: LinkProfile, seed: int,
                sysid: int = 255, compid: int = 190, **client: Any) -> Station:
        """A ground station; ``seed`` seeds its two pipes (each its own stream)."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.setblocking(False)
        encoder = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        decoder = M.MAVLink(None)
        decoder.robust_parsing = True
        up_pipe, down_pipe = Pipe(up, seed * 2 + 1), Pipe(down, seed * 2 + 2)
        c = MissionClient(lambda msg: up_pipe.put(self.now_s, msg), sysid=sysid, compid=compid,
                          **client)
        st = Station(name, sock, up_pipe, down_pipe, c, encoder, decoder)
        self.stations.append(st)
        return st

    def step(self) -> None:
        v, b = self.vehicle, self.bridge
        v.step(self.dt_s)
        now = v.t_s
        delivered = 0
        for st in self.stations:
            for msg in st.up.due(now):
                data = msg.pack(st.encoder)
                st.encoder.seq = (st.encoder.seq + 1) % 256
                st.sock.sendto(data, ("127.0.0.1", self.port))
                delivered += 1
        heard, sent = b.counters.datagrams_received, b.counters.packets_sent
        guard = time.monotonic() + _SOCKET_GUARD_S
        b.tick(v.telemetry())
        # the same simulated instant until the bridge has read all that was delivered
        while b.counters.datagrams_received - heard < delivered:
            if time.monotonic() > guard:
                raise RuntimeError("the bridge did not receive the datagrams sent to it")
            time.sleep(0.0005)
            b.tick(v.telemetry())
        self._read_downlinks(b.counters.packets_sent - sent, guard)
        for st in self.stations:
            for msg in st.down.due(now):
                st.client.on_message(msg, now)
            st.client.poll(now)
        for check in self.checks:
            check()

    def _read_downlinks(self, datagrams: int, guard_s: float) -> None:
        socks = {st.sock: st for st in self.stations}
        while datagrams > 0:
            ready, _, _ = select.select(list(socks), [], [], 0.05)
            if not ready and time.monotonic() > guard_s:
                raise RuntimeError(f"{datagrams} datagrams the bridge sent never arrived")
            for s in ready:
                st = socks[s]
                while True:
                    try:
                        data = s.recv(65536)
                    except BlockingIOError:
                        break
                    datagrams -= 1
                    for msg in st.decoder.parse_buffer(data) or []:
                        if msg.get_type() == "BAD_DATA":
                            continue
                        if msg.get_type() in PROTOCOL_TYPES:
                            st.heard.append((self.now_s, msg))
                        elif msg.get_type() == "STATUSTEXT":
                            st.hear_text(self.now_s, msg)
                        st.down.put(self.now_s, msg)

    def run_until(self, done: Callable[[], bool], what: str, limit_s: float = 120.0) -> None:
        """Step until ``done()``; fail naming ``what`` after ``limit_s`` of simulated time."""
        end = self.now_s + limit_s
        while not done():
            if self.now_s > end:
                raise AssertionError(f"{what}: not within {limit_s:g} s of simulated time")
            self.step()

    def run_for(self, duration_s: float) -> None:
        """Step for ``duration_s`` of simulated time."""
        end = self.now_s + duration_s
        while self.now_s < end - 1e-9:
            self.step()

    def finish(self, op: Op, what: str, limit_s: float = 120.0) -> Op:
        """Step until ``op`` has ended; returns it."""
        self.run_until(lambda: op.done, what, limit_s)
        return op

    def close(self) -> None:
        self.bridge.close()
        for st in self.stations:
            st.sock.close()
