"""MavlinkBridge: the vehicle's MAVLink 2 face towards ground stations, over UDP.

The runner calls :meth:`MavlinkBridge.tick` once per control tick with the
latest :class:`~mavlink_bridge.types.VehicleTelemetry`.  Each tick the bridge

1. drains incoming datagrams within a fixed budget (so a flood cannot stall
   the flight or grow memory), checks signatures when signing is on, and
   dispatches each packet: setpoints, parameters, arming, modes, missions and
   navigation go to the :class:`~mavlink_bridge.types.Vehicle`; every
   COMMAND_LONG/COMMAND_INT gets exactly one COMMAND_ACK, sent to its sender;
2. continues any parameter list being streamed, a few values per tick;
3. watches the ground-station link (GCS HEARTBEATs, on simulated time or the wall clock,
   ``BridgeConfig.link_clock``): silence for FS_LONG_TIMEOUT after one was heard → RTL (the
   link-loss failsafe);
4. sends the telemetry that is due by its rate, in simulated time, and
   MISSION_CURRENT / MISSION_ITEM_REACHED when the mission progresses;
5. sends queued STATUSTEXTs (events, and why a request was refused).

It is single-threaded: call every method from the runner's thread.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import struct
import time
from collections import OrderedDict, deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from mavlink_bridge import setpoints as sp
from mavlink_bridge import telemetry as tm
from mavlink_bridge.logs import LogFiles, LogServer
from mavlink_bridge.mission import FENCE_LIST, MISSION_LIST, RALLY_LIST, MissionServer
from mavlink_bridge.transport import (
    Address,
    DatagramDecoder,
    Encoder,
    EndpointSpec,
    Packet,
    SignatureChecker,
    TlogWriter,
    UdpLink,
    signing_timestamp_now,
)
from mavlink_bridge.types import (
    FAILURE_TYPES,
    FAILURE_UNITS,
    PARAM_NAME_MAX,
    BridgeCounters,
    FailureRequest,
    ParamInfo,
    Result,
    SetpointRequest,
    Severity,
    Vehicle,
    VehicleTelemetry,
)

M = mavlink
log = logging.getLogger(__name__)

DEFAULT_ENDPOINTS: tuple[str, ...] = ("udpout:127.0.0.1:14550",)

#: With signing on, these may still arrive unsigned: they only read state.
UNSIGNED_OK = frozenset(
    {
        M.MAVLINK_MSG_ID_HEARTBEAT,
        M.MAVLINK_MSG_ID_PING,
        M.MAVLINK_MSG_ID_SYSTEM_TIME,
        M.MAVLINK_MSG_ID_TIMESYNC,
        M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
        M.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
        M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
        M.MAVLINK_MSG_ID_MISSION_REQUEST,
        M.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
        M.MAVLINK_MSG_ID_MISSION_ACK,
    }
)

# PX4 custom main/sub modes (custom_mode = main << 16 | sub << 24), for tools that treat the
# vehicle as PX4: OFFBOARD → GUIDED, AUTO.LOITER → LOITER, AUTO.MISSION → AUTO, AUTO.RTL → RTL.
_PX4_MAIN_AUTO, _PX4_MAIN_OFFBOARD = 4, 6
_PX4_SUB_LOITER, _PX4_SUB_MISSION, _PX4_SUB_RTL = 3, 4, 5
#: ArduPlane custom_mode → our mode (the numbers the HEARTBEAT reports, telemetry.PLANE_MODES).
_PLANE_MODES = {v: k for k, v in tm.PLANE_MODES.items()}
#: The failsafe parameter the bridge itself serves (after the vehicle's parameters).
FS_TIMEOUT_PARAM = "FS_LONG_TIMEOUT"
#: What the link-loss silence may be counted on (BridgeConfig.link_clock).
LINK_CLOCKS = ("simulated", "wall")
FS_TIMEOUT_MAX_S = 3600.0
#: Most items a fence or rally upload may hold (ArduPilot's FENCE_TOTAL/RALLY_TOTAL are of
#: this order).
FENCE_RALLY_CAPACITY = 200
#: ArduPlane's FS_LONG_TIMEOUT default (s).
DEFAULT_GCS_TIMEOUT_S = 5.0
# MISSION_STATE (MISSION_CURRENT.mission_state)
_MS_NO_MISSION, _MS_NOT_STARTED, _MS_ACTIVE, _MS_COMPLETE = 1, 2, 3, 5

_FTP_ACK, _FTP_NAK, _FTP_ERR_UNKNOWN_COMMAND = 128, 129, 7

_STATUSTEXT_LEN = 50
_STATUSTEXT_MAX = 200  # longer texts are cut (4 chunks)
_DEDUPE_S = 1.0  # an identical STATUSTEXT within this simulated time is not repeated
#: Symbols our texts use, as ground stations can show them (STATUSTEXT is ASCII in practice).
_ASCII = str.maketrans({
    "≤": "<=", "≥": ">=", "≠": "!=", "·": "*", "×": "x", "−": "-", "–": "-", "—": "-",
    "…": "...", "°": " deg", "²": "^2", "³": "^3", "⁴": "^4", "⁵": "^5", "±": "+/-",
    "→": "->", "←": "<-", "δ": "d", "Δ": "D", "γ": "gamma", "α": "alpha", "θ": "theta",
    "φ": "phi", "ψ": "psi", "ρ": "rho", "η": "eta", "λ": "lambda", "µ": "u", "μ": "u",
    "“": '"', "”": '"', "‘": "'", "’": "'",
})


#: The largest datagram the streamed packets are joined into (bytes): under an Ethernet
#: MTU's UDP payload (1472) and MAVSDK's 2048-byte receive buffer.  MAVLink over UDP is a
#: byte stream cut into datagrams (ArduPilot sends several packets a datagram too); every
#: receiver parses all the packets a datagram holds.
MAX_DATAGRAM_BYTES = 1400


def coalesce(packets: list[bytes], limit: int = MAX_DATAGRAM_BYTES) -> list[bytes]:
    """Consecutive packets joined into datagrams of at most ``limit`` bytes, in order (a
    packet is never split; one longer than ``limit`` goes alone)."""
    out: list[bytes] = []
    run: list[bytes] = []
    size = 0
    for p in packets:
        if run and size + len(p) > limit:
            out.append(b"".join(run))
            run, size = [], 0
        run.append(p)
        size += len(p)
    if run:
        out.append(b"".join(run))
    return out


def ascii_text(text: str) -> str:
    """``text`` in ASCII: known symbols spelled out, accents dropped, anything else '?'."""
    import unicodedata

    out = text.translate(_ASCII)
    if out.isascii():
        return out
    plain = unicodedata.normalize("NFKD", out)
    return "".join(c if c.isascii() else ("" if unicodedata.combining(c) else "?")
                   for c in plain)
_MAX_LOGGED_ERRORS = 10


@dataclass(frozen=True, slots=True)
class BridgeConfig:
    """Identity, budgets and conversions of the bridge (validated)."""

    sysid: int = 1  # MAVLink system id, 1..255
    compid: int = 1  # component id (1 = MAV_COMP_ID_AUTOPILOT1)
    max_datagrams_per_tick: int = 32  # received datagrams handled per tick
    max_packets_per_tick: int = 64  # packets decoded per tick (a datagram may hold many)
    param_values_per_tick: int = 10  # PARAM_VALUEs streamed per tick during a list fetch
    max_rate_hz: float = 50.0  # fastest stream rate a ground station may ask for
    surface_limit_rad: float = math.radians(25.0)  # deflection shown as 1000/2000 µs
    epoch_unix_s: float | None = None  # UNIX time at simulated t = 0; None: now
    max_peers: int = 8  # ground stations remembered per udpin endpoint (and param fetches)
    peer_timeout_s: float = 10.0  # wall-clock silence after which a udpin peer is dropped
    mission_capacity: int = 64  # items an uploaded mission may hold
    #: An upload's awaited item is re-requested after this long without it (the bridge's
    #: clock: wall clock when served), at most ``mission_retries`` times for one item before
    #: the upload is given up (OPERATION_CANCELLED).  250 ms is the MAVLink mission
    #: protocol's recommended item timeout; 20 re-requests span 5 s (PX4's protocol
    #: timeout) and keep an upload going through 30-40 % loss each way (docs/mavlink.md).
    mission_timeout_s: float = 0.25
    mission_retries: int = 20
    #: Ground-station link-loss failsafe: RTL after this long without a GCS HEARTBEAT (once
    #: one was heard); 0 = off.  Served as the FS_LONG_TIMEOUT parameter.
    gcs_timeout_s: float = DEFAULT_GCS_TIMEOUT_S
    #: The clock that silence is counted on: "simulated" (the vehicle's time: a ground station
    #: stepped with the flight, as in lockstep tests) or "wall" (the bridge's ``clock``: a
    #: real ground station, whose 1-Hz heartbeats are 1 s of wall clock apart at any
    #: ``--speed``; ``flywing serve`` counts on it).
    link_clock: str = "simulated"
    statustext_queue: int = 32  # waiting STATUSTEXTs; more are dropped and counted
    statustexts_per_tick: int = 8
    max_named_values: int = 32  # NAMED_VALUE_FLOATs per period
    software_version: tuple[int, int, int] = (0, 1, 0)

    def __post_init__(self) -> None:
        for name in ("sysid", "compid"):
            value = getattr(self, name)
            if not (isinstance(value, int) and 1 <= value <= 255):
                raise ValueError(f"{name} must be an integer in [1, 255], got {value!r}")
        for name in (
            "max_datagrams_per_tick",
            "max_packets_per_tick",
            "param_values_per_tick",
            "max_peers",
            "mission_capacity",
            "statustext_queue",
            "statustexts_per_tick",
            "max_named_values",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int) and 1 <= value <= 100_000):
                raise ValueError(f"{name} must be an integer in [1, 100000], got {value!r}")
        if not (isinstance(self.mission_retries, int) and 0 <= self.mission_retries <= 100):
            raise ValueError(
                f"mission_retries must be an integer in [0, 100], got {self.mission_retries!r}"
            )
        for name, lo, hi in (
            ("max_rate_hz", 0.1, 1000.0),
            ("surface_limit_rad", 1e-3, math.pi / 2),
            ("peer_timeout_s", 0.1, 3600.0),
            ("mission_timeout_s", 0.05, 60.0),
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"{name} must be in [{lo}, {hi}], got {value!r}")
        if self.link_clock not in LINK_CLOCKS:
            raise ValueError(f"link_clock must be one of {LINK_CLOCKS}, got {self.link_clock!r}")
        if not (math.isfinite(self.gcs_timeout_s)
                and (self.gcs_timeout_s == 0.0 or 1.0 <= self.gcs_timeout_s <= FS_TIMEOUT_MAX_S)):
            raise ValueError(f"gcs_timeout_s must be 0 (off) or in [1, {FS_TIMEOUT_MAX_S:g}] s, "
                             f"got {self.gcs_timeout_s!r}")
        if self.epoch_unix_s is not None and not (
            math.isfinite(self.epoch_unix_s) and self.epoch_unix_s >= 0.0
        ):
            raise ValueError(
                f"epoch_unix_s must be a finite number >= 0, got {self.epoch_unix_s!r}"
            )
        if len(self.software_version) != 3 or not all(0 <= v <= 255 for v in self.software_version):
            raise ValueError(
                f"software_version must be 3 integers in [0, 255], got {self.software_version!r}"
            )


@dataclass(frozen=True, slots=True)
class _Origin:
    """The sender of a message: where its replies go."""

    link: int  # index into the bridge's links
    addr: Address
    sysid: int
    compid: int


@dataclass(frozen=True, slots=True)
class _Command:
    """COMMAND_LONG and COMMAND_INT in one shape (x/y are ints for COMMAND_INT)."""

    command: int
    p1: float
    p2: float
    p3: float
    p4: float
    x: float
    y: float
    z: float
    frame: int | None  # None for COMMAND_LONG
    name: str


_Reply = tuple[int, str, list[Any]]  # (MAV_RESULT, STATUSTEXT or "", messages after the ACK)


def _command_name(command: int) -> str:
    entry = M.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else f"command {command}"


def _whole(x: float) -> bool:
    """``x`` is a finite whole number (a param carrying an enum or an index)."""
    return math.isfinite(x) and x == int(x)


def _float32_decimal(value: float) -> float:
    """The shortest decimal that a float32 ``value`` stands for (0.1f → 0.1)."""
    single = struct.unpack("<f", struct.pack("<f", value))[0]
    for digits in range(6, 10):
        text = f"{single:.{digits}g}"
        if struct.unpack("<f", struct.pack("<f", float(text)))[0] == single:
            return float(text)
    return float(single)


class MavlinkBridge:
    """MAVLink 2 over UDP for one vehicle; see the module docstring and docs/mavlink.md.

    ``endpoints`` are pymavlink-style URLs (``udpout:127.0.0.1:14550``,
    ``udpin:127.0.0.1:14540``); ``tlog_path`` records all traffic;
    ``signing_key`` (32 bytes, see :func:`~mavlink_bridge.transport.load_signing_key`)
    turns MAVLink 2 signing on; ``clock`` (wall-clock seconds) only times
    network matters: peer expiry, mission-upload retries and, with ``link_clock`` "wall",
    the ground station's silence; ``logs`` the vehicle's flight logs for MAVLink log download
    (:mod:`mavlink_bridge.logs`; None: none to offer).
    """

    def __init__(
        self,
        vehicle: Vehicle,
        endpoints: Iterable[str | EndpointSpec] = DEFAULT_ENDPOINTS,
        *,
        config: BridgeConfig | None = None,
        tlog_path: str | Path | None = None,
        signing_key: bytes | None = None,
        clock: Callable[[], float] = time.monotonic,
        logs: LogFiles | None = None,
    ) -> None:
        self._vehicle = vehicle
        self._cfg = cfg = config if config is not None else BridgeConfig()
        specs = [e if isinstance(e, EndpointSpec) else EndpointSpec.parse(e) for e in endpoints]
        if not specs:
            raise ValueError("at least one MAVLink endpoint is needed")
        if signing_key is not None and len(signing_key) != 32:
            raise ValueError(f"signing_key must be 32 bytes, got {len(signing_key)}")
        self._links: list[UdpLink] = []
        try:
            for spec in specs:
                self._links.append(
                    UdpLink(
                        spec,
                        max_peers=cfg.max_peers,
                        peer_timeout_s=cfg.peer_timeout_s,
                        clock=clock,
                    )
                )
        except OSError as exc:
            for link in self._links:
                link.close()
            raise OSError(f"cannot open MAVLink endpoint {spec}: {exc}") from exc
        # Each link signs as its own stream (link id = its index), so that a ground station
        # hearing two of them never sees one stream's timestamps go backwards.
        self._encoders = [
            Encoder(cfg.sysid, cfg.compid, signing_key, link_id=i) for i in range(len(self._links))
        ]
        self._checker = SignatureChecker(signing_key) if signing_key is not None else None
        self._counters = BridgeCounters()
        self._decoder = DatagramDecoder(self._counters, self._checker)
        self._tlog = TlogWriter(tlog_path) if tlog_path is not None else None
        epoch = cfg.epoch_unix_s if cfg.epoch_unix_s is not None else time.time()
        self._ctx = tm.TelemetryContext(
            epoch, cfg.surface_limit_rad, cfg.software_version, uid=cfg.sysid
        )
        self._schedule = tm.StreamSchedule()
        self._t: VehicleTelemetry | None = None
        self._statustexts: deque[tuple[int, str]] = deque()
        self._recent_texts: OrderedDict[str, float] = OrderedDict()
        self._statustext_id = 0
        self._param_streams: OrderedDict[_Origin, int] = OrderedDict()
        #: The mission, fence and rally lists, by MAV_MISSION_TYPE.
        self._lists = {kind.mission_type: MissionServer(
            self._send,
            self.statustext,
            capacity=cfg.mission_capacity if kind is MISSION_LIST else FENCE_RALLY_CAPACITY,
            timeout_s=cfg.mission_timeout_s,
            retries=cfg.mission_retries,
            clock=clock,
            vehicle=lambda: self._vehicle,
            telemetry=lambda: self._t,
            kind=kind,
        ) for kind in (MISSION_LIST, FENCE_LIST, RALLY_LIST)}
        self._mission = self._lists[MISSION_LIST.mission_type]
        self._logs = LogServer(logs, self._send, self.statustext, clock)
        self._gcs_timeout_s = cfg.gcs_timeout_s
        #: The time of the last GCS HEARTBEAT, on the link clock (simulated or wall).
        self._gcs_heard_s: float | None = None
        self._wall_link = cfg.link_clock == "wall"
        self._clock = clock
        self._link_lost = False
        self._mission_seq_sent: int | None = None  # the last MISSION_CURRENT seq sent
        self._errors_logged = 0
        self._closed = False
        self._handlers: dict[int, Callable[[_Origin, Any], None]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            M.MAVLINK_MSG_ID_PING: self._on_ping,
            M.MAVLINK_MSG_ID_TIMESYNC: self._on_timesync,
            M.MAVLINK_MSG_ID_COMMAND_LONG: self._on_command_long,
            M.MAVLINK_MSG_ID_COMMAND_INT: self._on_command_int,
            M.MAVLINK_MSG_ID_SET_MODE: self._on_set_mode,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self._on_param_request_list,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self._on_param_request_read,
            M.MAVLINK_MSG_ID_PARAM_SET: self._on_param_set,
            M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: self._on_request_data_stream,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT: self._on_position_target_global,
            M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: self._on_position_target_local,
            M.MAVLINK_MSG_ID_MISSION_ITEM: lambda o, m: self._on_mission_item(o, m, as_int=False),
            M.MAVLINK_MSG_ID_MISSION_ITEM_INT: lambda o, m: self._on_mission_item(
                o, m, as_int=True
            ),
            M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: lambda o, m: self._list_for(
                o, m, lambda s: s.on_request_list(o, m)),
            M.MAVLINK_MSG_ID_MISSION_REQUEST: lambda o, m: self._list_for(
                o, m, lambda s: s.on_request(o, m, as_int=False)),
            M.MAVLINK_MSG_ID_MISSION_REQUEST_INT: lambda o, m: self._list_for(
                o, m, lambda s: s.on_request(o, m, as_int=True)),
            M.MAVLINK_MSG_ID_MISSION_COUNT: lambda o, m: self._list_for(
                o, m, lambda s: s.on_count(o, m)),
            M.MAVLINK_MSG_ID_MISSION_ACK: lambda o, m: self._list_for(
                o, m, lambda s: s.on_ack(o, m), quiet=True),
            M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: self._on_mission_clear_all,
            M.MAVLINK_MSG_ID_MISSION_WRITE_PARTIAL_LIST: lambda o, m: self._list_for(
                o, m, lambda s: s.on_partial_list(o, m)),
            M.MAVLINK_MSG_ID_MISSION_SET_CURRENT: self._on_mission_set_current,
            M.MAVLINK_MSG_ID_SETUP_SIGNING: self._on_setup_signing,
            M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: self._on_ftp,
            M.MAVLINK_MSG_ID_LOG_REQUEST_LIST: self._logs.on_request_list,
            M.MAVLINK_MSG_ID_LOG_REQUEST_DATA: self._logs.on_request_data,
            M.MAVLINK_MSG_ID_LOG_REQUEST_END: self._logs.on_request_end,
            M.MAVLINK_MSG_ID_LOG_ERASE: self._logs.on_erase,
        }

    # ------------------------------------------------------------------ public API

    @property
    def config(self) -> BridgeConfig:
        """The bridge's identity, budgets and conversions (frozen)."""
        return self._cfg

    @property
    def counters(self) -> BridgeCounters:
        """A snapshot of the traffic counters."""
        return dataclasses.replace(self._counters)

    @property
    def local_addresses(self) -> list[Address]:
        """The (host, port) each endpoint's socket is bound to, in endpoint order."""
        return [link.local_address for link in self._links]

    @property
    def backlog(self) -> dict[str, int]:
        """Sizes of the internal queues (all bounded by the configuration)."""
        return {
            "statustexts": len(self._statustexts),
            "param_streams": len(self._param_streams),
            "recent_texts": len(self._recent_texts),
            "mission_items": sum(len(s.items) for s in self._lists.values()),
        }

    @property
    def gcs_link_lost(self) -> bool:
        """The link-loss failsafe is in force (no GCS HEARTBEAT for FS_LONG_TIMEOUT)."""
        return self._link_lost

    def tick(self, telemetry: VehicleTelemetry) -> int:
        """One control tick: receive and dispatch, then send what is due; returns how many
        datagrams it read (a caller that ticks only when something is due may look again
        sooner while a ground station is talking)."""
        if self._closed:
            raise RuntimeError("MavlinkBridge.tick() after close()")
        if not isinstance(telemetry, VehicleTelemetry):
            raise TypeError(f"tick() needs a VehicleTelemetry, got {type(telemetry).__name__}")
        if self._t is not None and telemetry.time_s < self._t.time_s:
            self._schedule.restart()
        self._t = telemetry
        if self._checker is not None:
            now = max(signing_timestamp_now(), self._checker.timestamp)
            for enc in self._encoders:
                enc.advance_signing_clock(now)
        heard = self._counters.datagrams_received
        self._receive()
        self._serve_param_streams()
        for lst in self._lists.values():
            lst.tick()
        self._logs.tick()
        self._watch_gcs_link(telemetry)
        self._send_mission_progress(telemetry)
        self._send_streams()
        self._flush_statustexts()
        if self._tlog is not None:
            self._tlog.maybe_flush()
        return self._counters.datagrams_received - heard

    @property
    def vehicle(self) -> Vehicle:
        """The vehicle the bridge answers for."""
        return self._vehicle

    @vehicle.setter
    def vehicle(self, vehicle: Vehicle) -> None:
        """Answer for another vehicle from now on (a new flight behind the same links)."""
        self._vehicle = vehicle

    def busy(self, time_s: float) -> bool:
        """Whether a tick at ``time_s`` has something to send besides answers to new input.

        True when a stream is due, a STATUSTEXT or a parameter list is waiting,
        or a mission upload is in progress.  A caller may skip a tick (and
        building its telemetry) when this is False and it does not need to look
        for ground-station traffic yet.
        """
        return (bool(self._statustexts) or bool(self._param_streams)
                or any(s.busy for s in self._lists.values())
                or self._logs.busy or time_s >= self._schedule.next_due_s()
                or self._gcs_due(time_s))

    def statustext(self, text: str, severity: Severity | int = Severity.INFO) -> None:
        """Queue an event for the ground stations (sent at the end of the tick).

        An identical text within one second of simulated time is not repeated;
        when the queue is full the text is dropped and counted.
        """
        sev = int(Severity(severity))
        text = str(text)
        now = self._t.time_s if self._t is not None else 0.0
        last = self._recent_texts.get(text)
        if last is not None and 0.0 <= now - last < _DEDUPE_S:
            return
        self._recent_texts[text] = now
        self._recent_texts.move_to_end(text)
        while len(self._recent_texts) > self._cfg.statustext_queue:
            self._recent_texts.popitem(last=False)
        if len(self._statustexts) >= self._cfg.statustext_queue:
            self._counters.statustexts_dropped += 1
            return
        log.log(logging.WARNING if sev <= Severity.WARNING else logging.INFO, "STATUSTEXT %s", text)
        self._statustexts.append((sev, text))

    def close(self) -> None:
        """Close the sockets and the .tlog (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for link in self._links:
            link.close()
        if self._tlog is not None:
            self._tlog.close()

    def __enter__(self) -> MavlinkBridge:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ receiving

    def _receive(self) -> None:
        cfg, c = self._cfg, self._counters
        datagram_budget = cfg.max_datagrams_per_tick
        packet_budget = cfg.max_packets_per_tick
        active = list(range(len(self._links)))
        while active and datagram_budget > 0 and packet_budget > 0:
            for i in tuple(active):
                if datagram_budget <= 0 or packet_budget <= 0:
                    break  # what is left waits in the socket for the next tick
                item = self._links[i].recv()
                if item is None:
                    active.remove(i)
                    continue
                datagram_budget -= 1
                data, addr = item
                c.datagrams_received += 1
                packets, bad, cut, attempts = self._decoder.decode(data, packet_budget)
                if cut:
                    c.datagrams_over_budget += 1  # its rest is unread: neither bad nor clean
                elif bad:
                    c.bad_datagrams += 1
                packet_budget -= attempts
                for packet in packets:
                    c.packets_received += 1
                    self._log(packet.raw)
                    self._dispatch(i, addr, packet)
        if active:
            c.ticks_over_budget += 1

    def _dispatch(self, link: int, addr: Address, packet: Packet) -> None:
        c, cfg = self._counters, self._cfg
        msg = packet.msg
        msg_id = msg.get_msgId()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src == (cfg.sysid, cfg.compid):
            c.not_for_us += 1  # our own packets reflected back
            return
        if self._checker is not None:
            if packet.signed and not packet.signature_ok:
                c.bad_signature += 1
                return
            if not packet.signed and msg_id not in UNSIGNED_OK:
                c.unsigned_refused += 1
                return
        target_system = getattr(msg, "target_system", 0)
        target_component = getattr(msg, "target_component", 0)
        if target_system not in (0, cfg.sysid) or target_component not in (0, cfg.compid):
            c.not_for_us += 1
            return
        self._links[link].heard_from(addr)
        handler = self._handlers.get(msg_id)
        if handler is None:
            return
        try:
            handler(_Origin(link, addr, *src), msg)
        except Exception:
            self._internal_error(f"handling {msg.get_type()}")

    def _internal_error(self, what: str) -> None:
        self._counters.handler_errors += 1
        if self._errors_logged < _MAX_LOGGED_ERRORS:
            self._errors_logged += 1
            log.exception("MAVLink bridge: error while %s", what)

    # ------------------------------------------------------------------ sending

    def _log(self, raw: bytes) -> None:
        if self._tlog is not None:
            now = self._t.time_s if self._t is not None else 0.0
            self._tlog.write(self._ctx.epoch_unix_s + now, raw)

    def _send(self, origin: _Origin, msg: Any) -> None:
        data = self._encoders[origin.link].pack(msg)
        self._transmit(origin.link, data, origin.addr)
        self._log(data)

    def _transmit(self, link: int, data: bytes, addr: Address) -> None:
        if self._links[link].send(data, addr):
            self._counters.packets_sent += 1
        else:
            self._counters.send_errors += 1

    def _live_links(self) -> list[tuple[int, list[Address]]]:
        """(index, destinations) of every link that has somewhere to send to."""
        return [(i, dests) for i, link in enumerate(self._links)
                if (dests := link.destinations())]

    def _broadcast(self, msg: Any) -> None:
        self._send_joined([msg], self._live_links())

    def _send_joined(self, msgs: list[Any], links: list[tuple[int, list[Address]]]) -> None:
        """``msgs`` packed in order for every link in ``links`` (each packet logged) and sent
        joined into datagrams of at most :data:`MAX_DATAGRAM_BYTES`, to each destination."""
        packets: list[list[bytes]] = [[] for _ in links]
        for msg in msgs:
            for (i, _), out in zip(links, packets, strict=True):
                data = self._encoders[i].pack(msg)
                self._log(data)
                out.append(data)
        for (i, dests), out in zip(links, packets, strict=True):
            for datagram in coalesce(out):
                for addr in dests:
                    self._transmit(i, datagram, addr)

    def _send_streams(self) -> None:
        """The streams due now, packed in order and sent a few datagrams a destination."""
        t = self._t
        assert t is not None
        due = self._schedule.due(t.time_s)
        if not due:
            return
        links = self._live_links()
        if links:  # (no messages are built for nobody)
            self._send_joined([m for msg_id in due for m in self._stream_messages(msg_id, t)],
                              links)

    def _stream_messages(self, msg_id: int, t: VehicleTelemetry) -> list[Any]:
        if msg_id == M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
            return tm.named_value_floats(t, self._ctx)[: self._cfg.max_named_values]
        if msg_id == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            return [self._mission_current(t)]
        if msg_id == M.MAVLINK_MSG_ID_SIM_STATE:
            return [] if t.truth is None else [tm.sim_state(t.truth)]
        if msg_id == M.MAVLINK_MSG_ID_ESTIMATOR_STATUS:
            return [] if t.position_accuracy_m is None else [tm.estimator_status(t)]
        if msg_id == M.MAVLINK_MSG_ID_FENCE_STATUS:
            return [] if t.fence is None or not t.fence.enabled else [tm.fence_status(t)]
        if msg_id == M.MAVLINK_MSG_ID_BATTERY_STATUS:
            return [] if t.battery is None else [tm.battery_status(t)]
        return [tm.ENCODERS[msg_id](t, self._ctx, self._counters)]

    def _flush_statustexts(self) -> None:
        for _ in range(min(len(self._statustexts), self._cfg.statustexts_per_tick)):
            severity, text = self._statustexts.popleft()
            raw = ascii_text(text).encode("ascii", "replace")[:_STATUSTEXT_MAX]
            if len(raw) <= _STATUSTEXT_LEN:
                chunks, text_id = [raw], 0
            else:
                self._statustext_id = self._statustext_id % 65535 + 1
                text_id = self._statustext_id
                chunks = [raw[i : i + _STATUSTEXT_LEN] for i in range(0, len(raw), _STATUSTEXT_LEN)]
                if len(chunks[-1]) == _STATUSTEXT_LEN:
                    chunks.append(b"")  # a full last chunk needs an empty one to end the text
            for seq, chunk in enumerate(chunks):
                self._broadcast(M.MAVLink_statustext_message(severity, chunk, text_id, seq))
            self._counters.statustexts_sent += 1

    # ------------------------------------------------------------------ simple messages

    def _on_ping(self, o: _Origin, m: Any) -> None:
        if m.target_system == 0:  # a request (a reply would name its requester)
            self._send(o, M.MAVLink_ping_message(m.time_usec, m.seq, o.sysid, o.compid))

    def _on_timesync(self, o: _Origin, m: Any) -> None:
        if m.tc1 == 0:  # a request: answer with our (simulated) clock in ns
            t = self._t
            assert t is not None
            now_ns = tm.scaled(t.time_s, 1e9, 1, 2**63 - 1, 1)
            self._send(o, M.MAVLink_timesync_message(now_ns, m.ts1))

    def _on_request_data_stream(self, o: _Origin, m: Any) -> None:
        ids = tm.DATA_STREAM_GROUPS.get(m.req_stream_id)
        if ids is None:
            return
        rate = min(float(m.req_message_rate), self._cfg.max_rate_hz) if m.start_stop else 0.0
        for msg_id in ids:
            self._schedule.set_rate(msg_id, rate if rate > 0.0 else None)

    def _on_ftp(self, o: _Origin, m: Any) -> None:
        """MAVLink FTP is not offered: NAK every request (UnknownCommand) so that tools fall
        back at once (MAVProxy tries FTP for the parameter list and waits ~12 s otherwise)."""
        request = bytes(m.payload)
        if len(request) < 12 or request[3] in (_FTP_ACK, _FTP_NAK):
            return  # not a request
        reply = bytearray(len(m.payload))
        seq = (int.from_bytes(request[0:2], "little") + 1) & 0xFFFF
        reply[0:2] = seq.to_bytes(2, "little")
        reply[2] = request[2]  # session
        reply[3] = _FTP_NAK
        reply[4] = 1  # data size
        reply[5] = request[3]  # the request's opcode
        reply[12] = _FTP_ERR_UNKNOWN_COMMAND
        self._send(o, M.MAVLink_file_transfer_protocol_message(0, o.sysid, o.compid, list(reply)))

    def _on_setup_signing(self, o: _Origin, m: Any) -> None:
        self.statustext(
            "SETUP_SIGNING refused: set the key where the bridge starts", Severity.WARNING
        )

    def _on_mission_set_current(self, o: _Origin, m: Any) -> None:
        """MISSION_SET_CURRENT (no ACK in MAVLink: the answer is MISSION_CURRENT, or a text)."""
        result, text, _ = self._set_current(m.seq, "MISSION_SET_CURRENT")
        if result == M.MAV_RESULT_ACCEPTED:
            self._mission_seq_sent = None  # announce the new current item at once
        if text:
            self.statustext(
                text, Severity.INFO if result == M.MAV_RESULT_ACCEPTED else Severity.WARNING
            )

    def _set_current(self, seq: float, name: str) -> _Reply:
        n = len(self._mission.items)
        if not (math.isfinite(seq) and seq == round(seq)):
            return M.MAV_RESULT_DENIED, f"{name} refused: item {seq} is not a number", []
        index = self._mission.index_of(int(seq))
        if index is None:
            have = f"items 0..{n - 1}" if n else "no mission loaded"
            return M.MAV_RESULT_DENIED, f"{name} refused: no item {int(seq)} ({have})", []
        answer = self._vehicle.set_current(index)
        if not answer.accepted:
            return M.MAV_RESULT_DENIED, f"{name} {int(seq)} refused: {answer.reason}", []
        return M.MAV_RESULT_ACCEPTED, f"current mission item {self._mission.seq_of(index)}", []

    # ------------------------------------------------------------------ link-loss failsafe

    def _on_heartbeat(self, o: _Origin, m: Any) -> None:
        """A ground station's HEARTBEAT keeps the link alive (other components' do not)."""
        if m.type != M.MAV_TYPE_GCS:
            return
        t = self._t
        self._gcs_heard_s = self._link_now(t.time_s if t is not None else 0.0)
        if self._link_lost:
            self._link_lost = False
            mode = t.mode if t is not None else "RTL"
            self.statustext(
                f"GCS link back: commands obeyed again; staying in {mode} until a mode is "
                "commanded", Severity.NOTICE)

    def _link_now(self, time_s: float) -> float:
        """Now on the link clock: the wall clock, or the simulated ``time_s``."""
        return self._clock() if self._wall_link else time_s

    def _gcs_due(self, time_s: float) -> bool:
        heard = self._gcs_heard_s
        return (heard is not None and not self._link_lost and self._gcs_timeout_s > 0.0
                and self._link_now(time_s) - heard >= self._gcs_timeout_s)

    def _watch_gcs_link(self, t: VehicleTelemetry) -> None:
        heard = self._gcs_heard_s
        now = self._link_now(t.time_s)
        if heard is not None and now < heard:
            self._gcs_heard_s = now  # simulated time went back (a new flight): restart
            return
        if not self._gcs_due(t.time_s):
            return
        assert heard is not None
        self._link_lost = True
        self._counters.failsafes += 1
        silence = now - heard
        try:
            answer = self._vehicle.return_to_launch()
        except Exception as exc:
            self._internal_error("starting the link-loss RTL")
            answer = Result(False, str(exc))
        if answer.accepted:
            self.statustext(f"GCS link lost: no heartbeat for {silence:.1f} s "
                            f"({FS_TIMEOUT_PARAM} {self._gcs_timeout_s:g} s): RTL",
                            Severity.CRITICAL)
        else:
            self.statustext(f"GCS link lost for {silence:.1f} s: RTL refused: {answer.reason}",
                            Severity.CRITICAL)

    # ------------------------------------------------------------------ mission progress

    def _mission_current(self, t: VehicleTelemetry) -> Any:
        mission = self._mission
        n = len(mission.items)
        seq = mission.seq_of(t.mission_current) if t.mission_current >= 0 else 0
        if n == 0:
            state = _MS_NO_MISSION
        elif t.mission_complete:
            state = _MS_COMPLETE
        elif t.mode == "AUTO" and t.mission_current >= 0:
            state = _MS_ACTIVE
        else:
            state = _MS_NOT_STARTED
        return M.MAVLink_mission_current_message(
            max(0, min(seq, 65535)), min(n, 65535), state, 1 if t.mode == "AUTO" else 2)

    def _send_mission_progress(self, t: VehicleTelemetry) -> None:
        for index in t.mission_reached:
            self._broadcast(M.MAVLink_mission_item_reached_message(
                max(0, min(self._mission.seq_of(index), 65535))))
        seq = self._mission.seq_of(t.mission_current) if t.mission_current >= 0 else -1
        if t.mission_complete:
            seq = -2 - seq  # a change of state worth announcing, not a new item
        if seq != self._mission_seq_sent:
            self._mission_seq_sent = seq
            if self._mission.items:
                self._broadcast(self._mission_current(t))

    def _on_set_mode(self, o: _Origin, m: Any) -> None:
        result, text, _ = self._set_mode(m.base_mode, m.custom_mode, 0, "SET_MODE")
        if text:
            self.statustext(
                text, Severity.INFO if result == M.MAV_RESULT_ACCEPTED else Severity.WARNING
            )

    # ------------------------------------------------------------------ commands

    def _on_command_long(self, o: _Origin, m: Any) -> None:
        self._command(
            o,
            _Command(
                m.command,
                m.param1,
                m.param2,
                m.param3,
                m.param4,
                m.param5,
                m.param6,
                m.param7,
                None,
                _command_name(m.command),
            ),
        )

    def _on_command_int(self, o: _Origin, m: Any) -> None:
        self._command(
            o,
            _Command(
                m.command,
                m.param1,
                m.param2,
                m.param3,
                m.param4,
                m.x,
                m.y,
                m.z,
                m.frame,
                _command_name(m.command),
            ),
        )

    def _command(self, o: _Origin, cmd: _Command) -> None:
        """Execute one command and send its one COMMAND_ACK (then any reply messages)."""
        self._counters.commands_received += 1
        try:
            result, text, replies = self._execute(o, cmd)
        except Exception as exc:
            self._internal_error(f"executing {cmd.name}")
            result, text, replies = M.MAV_RESULT_FAILED, f"{cmd.name} failed: {exc}", []
        self._send(o, M.MAVLink_command_ack_message(cmd.command, result, 0, 0, o.sysid, o.compid))
        self._counters.acks_sent += 1
        for reply in replies:
            self._send(o, reply)
        if text:
            self.statustext(
                text, Severity.INFO if result == M.MAV_RESULT_ACCEPTED else Severity.WARNING
            )

    def _execute(self, o: _Origin, cmd: _Command) -> _Reply:
        t = self._t
        assert t is not None
        c = cmd.command
        source = f"{cmd.name} from {o.sysid}/{o.compid}"
        if c == M.MAV_CMD_DO_CHANGE_SPEED:
            return self._setpoint(
                sp.do_change_speed(cmd.p1, cmd.p2, cmd.p3, cmd.p4, t), cmd.name, source
            )
        if c == M.MAV_CMD_DO_CHANGE_ALTITUDE:
            return self._setpoint(sp.do_change_altitude(cmd.p1, cmd.p2, t), cmd.name, source)
        if c == M.MAV_CMD_DO_REPOSITION:
            frame = sp.FRAME_GLOBAL if cmd.frame is None else cmd.frame
            point = sp.horizontal_target(cmd.x, cmd.y, cmd.frame is not None)
            if point is not None:
                return self._goto(cmd, point, frame, cmd.p3, source)
            outcome = sp.do_reposition(cmd.p1, cmd.x, cmd.y, cmd.z, frame, cmd.frame is not None, t)
            return self._setpoint(outcome, cmd.name, source)
        if c == M.MAV_CMD_NAV_LOITER_UNLIM:
            frame = sp.FRAME_GLOBAL if cmd.frame is None else cmd.frame
            point = sp.horizontal_target(cmd.x, cmd.y, cmd.frame is not None)
            if point is not None:
                return self._goto(cmd, point, frame, cmd.p3, source)
            radius = sp.loiter_radius(cmd.p3)
            if isinstance(radius, sp.Denied):
                return M.MAV_RESULT_DENIED, f"{cmd.name} refused: {radius.reason}", []
            return self._nav(cmd.name, lambda: self._vehicle.loiter_here(radius),
                             "loiter here")
        if c == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._nav(cmd.name, self._vehicle.return_to_launch, "return to launch")
        if c == M.MAV_CMD_MISSION_START:
            return self._mission_start(cmd)
        if c == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            return self._set_current(cmd.p1, cmd.name)
        if c == M.MAV_CMD_DO_PAUSE_CONTINUE:
            if cmd.p1 == 0.0:
                return self._nav(cmd.name, self._vehicle.pause, "paused: loitering")
            if cmd.p1 == 1.0:
                return self._nav(cmd.name, self._vehicle.resume, "continuing")
            return (M.MAV_RESULT_DENIED,
                    f"{cmd.name} refused: param1 must be 0 (pause) or 1 (continue)", [])
        if c == M.MAV_CMD_GUIDED_CHANGE_SPEED:
            return self._setpoint(
                sp.guided_change_speed(cmd.p1, cmd.p2, cmd.p3, t), cmd.name, source
            )
        if c == M.MAV_CMD_GUIDED_CHANGE_ALTITUDE:
            frame = sp.FRAME_GLOBAL if cmd.frame is None else cmd.frame
            return self._setpoint(
                sp.guided_change_altitude(cmd.p3, cmd.z, frame, t), cmd.name, source
            )
        if c == M.MAV_CMD_DO_SET_MODE:
            return self._set_mode(cmd.p1, cmd.p2, cmd.p3, cmd.name)
        if c == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm(cmd)
        if c == M.MAV_CMD_INJECT_FAILURE:
            return self._inject_failure(cmd, source)
        if c == M.MAV_CMD_DO_FENCE_ENABLE:
            return self._fence_enable(cmd)
        if c == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_message_interval(cmd)
        if c == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = int(cmd.p1) if math.isfinite(cmd.p1) else -1
            if msg_id in self._schedule.interval_s:
                interval = self._schedule.interval_s[msg_id]
                interval_us = -1 if interval is None else round(interval * 1e6)
            else:
                interval_us = 0  # not a stream of ours
            return (
                M.MAV_RESULT_ACCEPTED,
                "",
                [M.MAVLink_message_interval_message(max(msg_id, 0), interval_us)],
            )
        if c == M.MAV_CMD_REQUEST_MESSAGE:
            msg_id = int(cmd.p1) if math.isfinite(cmd.p1) else -1
            replies = self._one_shot(msg_id, t)
            if replies is None:
                return M.MAV_RESULT_DENIED, "", []
            return M.MAV_RESULT_ACCEPTED, "", replies
        if c == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            if cmd.p1 != 1.0:
                return M.MAV_RESULT_ACCEPTED, "", []  # param1 = 0: "do not send"
            return M.MAV_RESULT_ACCEPTED, "", [tm.autopilot_version(self._ctx, self._has_fence)]
        if c == M.MAV_CMD_GET_HOME_POSITION:
            return M.MAV_RESULT_ACCEPTED, "", [tm.home_position(t, self._ctx, self._counters)]
        return M.MAV_RESULT_UNSUPPORTED, "", []

    def _nav(self, name: str, call: Callable[[], Result], done: str) -> _Reply:
        """Run one navigation request on the vehicle and word the answer."""
        answer = call()
        if not answer.accepted:
            return M.MAV_RESULT_DENIED, f"{name} refused: {answer.reason}", []
        return M.MAV_RESULT_ACCEPTED, f"{name}: {done}", []

    def _goto(self, cmd: _Command, point: tuple[float, float] | sp.Denied, frame: int,
              radius_param: float, source: str) -> _Reply:
        """Fly to a point and loiter there (DO_REPOSITION, NAV_LOITER_UNLIM with a position)."""
        t = self._t
        assert t is not None
        name = cmd.name
        if isinstance(point, sp.Denied):
            return M.MAV_RESULT_DENIED, f"{name} refused: {point.reason}", []
        alt: float | sp.Denied | None = None
        if not math.isnan(cmd.z):
            alt = sp.altitude_msl(cmd.z, frame, t)
        radius = sp.loiter_radius(radius_param)
        speed: float | sp.Denied | None = None
        if cmd.command == M.MAV_CMD_DO_REPOSITION:
            if math.isfinite(cmd.p1) and cmd.p1 > 0.0:
                speed = sp.groundspeed_to_airspeed(cmd.p1, t)
            elif math.isinf(cmd.p1):
                speed = sp.Denied(f"ground speed {cmd.p1} is not finite")
        for part in (alt, radius, speed):
            if isinstance(part, sp.Denied):
                return M.MAV_RESULT_DENIED, f"{name} refused: {part.reason}", []
        assert not isinstance(alt, sp.Denied) and not isinstance(radius, sp.Denied)
        if isinstance(speed, float):
            answer = self._vehicle.request_setpoint(SetpointRequest(None, speed, source))
            if not answer.accepted:
                return M.MAV_RESULT_DENIED, f"{name} refused: {answer.reason}", []
        lat, lon = point
        answer = self._vehicle.goto(lat, lon, alt, radius)
        if not answer.accepted:
            return M.MAV_RESULT_DENIED, f"{name} refused: {answer.reason}", []
        where = f"{math.degrees(lat):.6f}, {math.degrees(lon):.6f}"
        height = f" at {alt:.1f} m MSL" if alt is not None else ""
        extra = f", airspeed {speed:.1f} m/s" if isinstance(speed, float) else ""
        return M.MAV_RESULT_ACCEPTED, f"{name}: to {where}{height}{extra}, then loiter", []

    def _mission_start(self, cmd: _Command) -> _Reply:
        mission = self._mission
        if not mission.items:
            return M.MAV_RESULT_DENIED, f"{cmd.name} refused: no mission loaded", []
        first = cmd.p1 if math.isfinite(cmd.p1) and cmd.p1 > 0 else 0.0
        if first != round(first):
            return (M.MAV_RESULT_DENIED, f"{cmd.name} refused: first item {first} is not a number",
                    [])
        index = mission.index_of(int(first))
        if index is None:
            return (M.MAV_RESULT_DENIED, f"{cmd.name} refused: no item {int(first)} (items "
                    f"0..{len(mission.items) - 1})", [])
        answer = self._vehicle.start_mission(index)
        if not answer.accepted:
            return M.MAV_RESULT_DENIED, f"{cmd.name} refused: {answer.reason}", []
        return M.MAV_RESULT_ACCEPTED, f"mission started at item {mission.seq_of(index)}", []

    def _one_shot(self, msg_id: int, t: VehicleTelemetry) -> list[Any] | None:
        """Messages answering REQUEST_MESSAGE, or None if we cannot produce ``msg_id``."""
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return [tm.autopilot_version(self._ctx, self._has_fence)]
        if msg_id in tm.ENCODERS or msg_id in (M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT,
                                               M.MAVLINK_MSG_ID_MISSION_CURRENT):
            return self._stream_messages(msg_id, t)
        return None

    def _set_message_interval(self, cmd: _Command) -> _Reply:
        msg_id = int(cmd.p1) if math.isfinite(cmd.p1) else -1
        interval_us = cmd.p2
        if msg_id not in tm.DEFAULT_RATES_HZ or msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return M.MAV_RESULT_DENIED, "", []  # not a stream of ours (HEARTBEAT stays 1 Hz)
        if interval_us == -1.0:
            self._schedule.set_rate(msg_id, None)
        elif interval_us == 0.0:
            self._schedule.reset_default(msg_id)
        elif math.isfinite(interval_us) and interval_us > 0.0:
            rate_hz = 1e6 / interval_us
            if rate_hz > self._cfg.max_rate_hz:
                return (
                    M.MAV_RESULT_DENIED,
                    f"{M.mavlink_map[msg_id].msgname} at {rate_hz:.0f} Hz refused: "
                    f"at most {self._cfg.max_rate_hz:g} Hz",
                    [],
                )
            self._schedule.set_rate(msg_id, rate_hz)
        else:
            return M.MAV_RESULT_DENIED, "", []
        return M.MAV_RESULT_ACCEPTED, "", []

    def _setpoint(self, outcome: sp.Outcome, name: str, source: str) -> _Reply:
        """Ask the vehicle for the setpoints of an interpreted request."""
        c = self._counters
        if isinstance(outcome, sp.Denied):
            c.setpoints_denied += 1
            return M.MAV_RESULT_DENIED, f"{name} refused: {outcome.reason}", []
        if not isinstance(outcome, sp.Setpoints):
            return M.MAV_RESULT_ACCEPTED, "", []  # NO_CHANGE: nothing asked, nothing to do
        request = SetpointRequest(outcome.altitude_msl_m, outcome.airspeed_mps, source)
        answer = self._vehicle.request_setpoint(request)
        if not answer.accepted:
            c.setpoints_denied += 1
            return M.MAV_RESULT_DENIED, f"{name} refused: {answer.reason}", []
        c.setpoints_accepted += 1
        for note in outcome.notes:
            self.statustext(f"{name}: {note}", Severity.NOTICE)
        parts = []
        if request.altitude_msl_m is not None:
            parts.append(f"alt {request.altitude_msl_m:.1f} m MSL")
        if request.airspeed_mps is not None:
            parts.append(f"airspeed {request.airspeed_mps:.1f} m/s")
        return M.MAV_RESULT_ACCEPTED, f"{name}: {', '.join(parts)}", []

    def _set_mode(self, base: float, custom: float, sub: float, name: str) -> _Reply:
        mode = self._requested_mode(base, custom, sub)
        if mode is None:
            numbers = ", ".join(f"{m} {n}" for m, n in tm.PLANE_MODES.items())
            return (
                M.MAV_RESULT_DENIED,
                f"{name} refused: modes are ArduPlane custom modes {numbers}",
                [],
            )
        answer = self._vehicle.set_mode(mode)
        if not answer.accepted:
            return M.MAV_RESULT_DENIED, f"{name} {mode} refused: {answer.reason}", []
        return M.MAV_RESULT_ACCEPTED, f"mode {mode}", []

    @staticmethod
    def _requested_mode(base: float, custom: float, sub: float) -> str | None:
        if not all(math.isfinite(v) for v in (base, custom, sub)):
            return None
        flags = int(base)
        if flags & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            number = int(custom)
            if number in _PLANE_MODES:
                return _PLANE_MODES[number]
            # PX4's packed SET_MODE custom_mode (main << 16 | sub << 24); small numbers are
            # ArduPlane's (we report ArduPilot), so PX4's DO_SET_MODE (p2 main, p3 sub) is not.
            main, subm = (number >> 16) & 0xFF, (number >> 24) & 0xFF
            if main == _PX4_MAIN_OFFBOARD:
                return "GUIDED"
            if main == _PX4_MAIN_AUTO:
                return {_PX4_SUB_LOITER: "LOITER", _PX4_SUB_MISSION: "AUTO",
                        _PX4_SUB_RTL: "RTL"}.get(subm)
            return None
        auto = bool(flags & M.MAV_MODE_FLAG_AUTO_ENABLED)
        guided = bool(flags & M.MAV_MODE_FLAG_GUIDED_ENABLED)
        if auto == guided:
            return None
        return "AUTO" if auto else "GUIDED"

    def _inject_failure(self, cmd: _Command, source: str) -> _Reply:
        """MAV_CMD_INJECT_FAILURE: param1 FAILURE_UNIT, param2 FAILURE_TYPE, param3 the
        instance (0: all), param4 the failure's value where it has one (a baro's step, m)."""
        unit = FAILURE_UNITS.get(int(cmd.p1)) if _whole(cmd.p1) else None
        kind = FAILURE_TYPES.get(int(cmd.p2)) if _whole(cmd.p2) else None
        if unit is None or kind is None:
            bad = ("param1 (FAILURE_UNIT)", cmd.p1) if unit is None else \
                ("param2 (FAILURE_TYPE)", cmd.p2)
            return M.MAV_RESULT_DENIED, f"{cmd.name} refused: {bad[0]} {bad[1]:g} unknown", []
        if not _whole(cmd.p3) or cmd.p3 < 0.0:
            return (M.MAV_RESULT_DENIED,
                    f"{cmd.name} refused: param3 (instance) must be 0 (all) or a unit's number, "
                    f"got {cmd.p3:g}", [])
        value = cmd.p4 if math.isfinite(cmd.p4) else 0.0
        inject = getattr(self._vehicle, "inject_failure", None)
        if inject is None:
            return M.MAV_RESULT_UNSUPPORTED, f"{cmd.name}: this vehicle injects no failures", []
        answer = inject(FailureRequest(unit, kind, int(cmd.p3), value, source))
        if not answer.accepted:
            code = M.MAV_RESULT_UNSUPPORTED if answer.unsupported else M.MAV_RESULT_DENIED
            return code, f"{cmd.name} {unit} {kind} refused: {answer.reason}", []
        return M.MAV_RESULT_ACCEPTED, answer.reason or f"failure injected: {unit} {kind}", []

    @property
    def _has_fence(self) -> bool:
        """The vehicle has a geofence and rally points (mavlink_bridge.FenceVehicle)."""
        return getattr(self._vehicle, "load_fence", None) is not None

    def _fence_enable(self, cmd: _Command) -> _Reply:
        """MAV_CMD_DO_FENCE_ENABLE: param1 1 on, 0 off (2, ArduPilot's "floor only", is
        refused: the floor is FENCE_TYPE's bit 8)."""
        if cmd.p1 not in (0.0, 1.0):
            return (M.MAV_RESULT_DENIED,
                    f"{cmd.name} refused: param1 must be 1 (enable) or 0 (disable), got "
                    f"{cmd.p1:g}", [])
        enable = getattr(self._vehicle, "enable_fence", None)
        if enable is None:
            return M.MAV_RESULT_UNSUPPORTED, f"{cmd.name}: this vehicle has no geofence", []
        answer: Result = enable(cmd.p1 == 1.0)
        if not answer.accepted:
            return M.MAV_RESULT_DENIED, f"{cmd.name} refused: {answer.reason}", []
        return M.MAV_RESULT_ACCEPTED, f"fence {'enabled' if cmd.p1 == 1.0 else 'disabled'}", []

    def _arm(self, cmd: _Command) -> _Reply:
        if cmd.p1 not in (0.0, 1.0):
            return (
                M.MAV_RESULT_DENIED,
                f"{cmd.name} refused: param1 must be 1 (arm) or 0 (disarm)",
                [],
            )
        armed = cmd.p1 == 1.0
        answer = self._vehicle.set_armed(armed)
        word = "arm" if armed else "disarm"
        if not answer.accepted:
            return M.MAV_RESULT_DENIED, f"{word} refused: {answer.reason}", []
        return M.MAV_RESULT_ACCEPTED, "armed" if armed else "disarmed", []

    # ------------------------------------------------------------------ setpoint messages

    def _position_target(self, o: _Origin, outcome: sp.Outcome, name: str) -> None:
        t = self._t
        assert t is not None
        if (
            isinstance(outcome, sp.Setpoints)
            and outcome.altitude_msl_m is not None
            and outcome.airspeed_mps is None
            and abs(outcome.altitude_msl_m - t.alt_setpoint_msl_m) < 1e-3
        ):
            return  # a streamed target repeating the setpoint already held
        result, text, _ = self._setpoint(outcome, name, f"{name} from {o.sysid}/{o.compid}")
        if text:
            self.statustext(
                text, Severity.INFO if result == M.MAV_RESULT_ACCEPTED else Severity.WARNING
            )

    def _on_position_target_global(self, o: _Origin, m: Any) -> None:
        t = self._t
        assert t is not None
        outcome = sp.position_target_global(
            m.coordinate_frame, m.type_mask, m.lat_int, m.lon_int, m.alt, t
        )
        self._position_target(o, outcome, "SET_POSITION_TARGET_GLOBAL_INT")

    def _on_position_target_local(self, o: _Origin, m: Any) -> None:
        t = self._t
        assert t is not None
        outcome = sp.position_target_local(m.coordinate_frame, m.type_mask, m.x, m.y, m.z, t)
        self._position_target(o, outcome, "SET_POSITION_TARGET_LOCAL_NED")

    def _list_for(self, o: _Origin, m: Any, call: Callable[[MissionServer], None],
                  quiet: bool = False) -> None:
        """Hand a mission-protocol message to the list of its mission_type; an unknown type
        gets MISSION_ACK UNSUPPORTED (``quiet``: nothing, for a MISSION_ACK)."""
        lst = self._lists.get(getattr(m, "mission_type", M.MAV_MISSION_TYPE_MISSION))
        if lst is not None:
            call(lst)
        elif not quiet:
            self._send(o, M.MAVLink_mission_ack_message(
                o.sysid, o.compid, M.MAV_MISSION_UNSUPPORTED, m.mission_type))

    def _on_mission_clear_all(self, o: _Origin, m: Any) -> None:
        """MISSION_CLEAR_ALL of one list, or of all three (MAV_MISSION_TYPE_ALL: one ACK)."""
        if getattr(m, "mission_type", 0) != M.MAV_MISSION_TYPE_ALL:
            self._list_for(o, m, lambda s: s.on_clear_all(o, m))
            return
        for lst in self._lists.values():
            lst.on_clear_all(o, m, ack=lst is self._mission)

    def _on_mission_item(self, o: _Origin, m: Any, as_int: bool) -> None:
        if m.current not in (2, 3) or getattr(m, "mission_type", 0) != 0:
            # an item of another list's type in the middle of this origin's upload goes to
            # that upload, which refuses it (the type does not match)
            # (or to the upload it ended, whose final ACK it may not have heard)
            own = self._lists.get(m.mission_type)
            if own is None or not own.expects_item(o, m.seq):
                other = next((s for s in self._lists.values() if s.expects_item(o, m.seq)),
                             None)
                if other is not None:
                    other.on_item(o, m, as_int)
                    return
            self._list_for(o, m, lambda s: s.on_item(o, m, as_int))
            return
        # ArduPilot's guided-mode items: 2 = go to (fly there and loiter), 3 = change altitude
        # (MAVProxy changealt).
        t = self._t
        assert t is not None
        name = "MISSION_ITEM guided" if m.current == 2 else "MISSION_ITEM change-alt"
        mission_type = getattr(m, "mission_type", M.MAV_MISSION_TYPE_MISSION)
        source = f"{name} from {o.sysid}/{o.compid}"
        try:
            if m.current == 2 and not (m.x == 0 and m.y == 0):
                x, y = (m.x, m.y) if as_int else (m.x * 1e7, m.y * 1e7)
                point = sp.horizontal_target(round(x) if math.isfinite(x) else x,
                                             round(y) if math.isfinite(y) else y, True)
                cmd = _Command(M.MAV_CMD_DO_REPOSITION, -1.0, 0.0, m.param3, math.nan,
                               m.x, m.y, m.z, m.frame, name)
                result, text, _ = self._goto(
                    cmd, point if point is not None else sp.Denied("no position"), m.frame,
                    m.param3, source)
            else:
                outcome = sp.guided_mission_item(m.frame, m.x, m.y, m.z, t)
                result, text, _ = self._setpoint(outcome, name, source)
        except Exception as exc:
            self._internal_error(f"executing {name}")
            result, text = M.MAV_RESULT_FAILED, f"{name} failed: {exc}"
        ack = M.MAV_MISSION_ACCEPTED if result == M.MAV_RESULT_ACCEPTED else M.MAV_MISSION_DENIED
        self._send(o, M.MAVLink_mission_ack_message(o.sysid, o.compid, ack, mission_type))
        if text:
            self.statustext(
                text, Severity.INFO if result == M.MAV_RESULT_ACCEPTED else Severity.WARNING
            )

    # ------------------------------------------------------------------ parameters

    def _fs_param(self) -> ParamInfo:
        return ParamInfo(
            FS_TIMEOUT_PARAM, self._gcs_timeout_s, False,
            "GCS link-loss failsafe: RTL after this long without a ground-station heartbeat "
            f"(s, {'wall clock' if self._wall_link else 'simulated time'}); 0 = off, else "
            f"[1, {FS_TIMEOUT_MAX_S:g}]")

    def _set_fs_timeout(self, value: float) -> Result:
        if not (value == 0.0 or 1.0 <= value <= FS_TIMEOUT_MAX_S):
            return Result(False, f"must be 0 (off) or in [1, {FS_TIMEOUT_MAX_S:g}] s")
        self._gcs_timeout_s = value
        return Result(True)

    def _params(self) -> list[ParamInfo]:
        params = [*self._vehicle.params(), self._fs_param()]
        seen: set[str] = set()
        for p in params:
            if not (0 < len(p.name) <= PARAM_NAME_MAX and p.name.isascii()) or p.name in seen:
                raise ValueError(
                    f"parameter name {p.name!r} must be unique and 1..{PARAM_NAME_MAX} "
                    "ASCII characters"
                )
            seen.add(p.name)
        return params

    @staticmethod
    def _param_value(p: ParamInfo, index: int, count: int) -> Any:
        kind = M.MAV_PARAM_TYPE_INT32 if p.is_int else M.MAV_PARAM_TYPE_REAL32
        return M.MAVLink_param_value_message(
            p.name.encode("ascii"), float(p.value), kind, count, index
        )

    def _on_param_request_list(self, o: _Origin, m: Any) -> None:
        self._param_streams[o] = 0
        self._param_streams.move_to_end(o)
        while len(self._param_streams) > self._cfg.max_peers:
            self._param_streams.popitem(last=False)

    def _serve_param_streams(self) -> None:
        if not self._param_streams:
            return
        try:
            params = self._params()
        except Exception:
            self._internal_error("reading the vehicle's parameters")
            self._param_streams.clear()
            return
        budget = self._cfg.param_values_per_tick
        while budget > 0 and self._param_streams:
            for origin in tuple(self._param_streams):
                index = self._param_streams[origin]
                if index >= len(params):
                    del self._param_streams[origin]
                    continue
                self._send(origin, self._param_value(params[index], index, len(params)))
                self._param_streams[origin] = index + 1
                budget -= 1
                if budget <= 0:
                    break

    def _on_param_request_read(self, o: _Origin, m: Any) -> None:
        params = self._params()
        if m.param_index >= 0:
            index = m.param_index
        else:
            index = next((i for i, p in enumerate(params) if p.name == m.param_id), -1)
        if 0 <= index < len(params):
            self._send(o, self._param_value(params[index], index, len(params)))
        else:
            self._param_error(o, m.param_id, m.param_index, M.MAV_PARAM_ERROR_DOES_NOT_EXIST)

    def _param_error(self, o: _Origin, name: str, index: int, error: int) -> None:
        """PARAM_ERROR to the asker (MAVSDK ≥ 4 waits for it; older tools ignore it)."""
        self._send(o, M.MAVLink_param_error_message(
            o.sysid, o.compid, str(name).encode("ascii", "replace")[:16],
            max(-1, min(int(index), 32767)), error,
        ))

    def _on_param_set(self, o: _Origin, m: Any) -> None:
        params = self._params()
        name = m.param_id
        index = next((i for i, p in enumerate(params) if p.name == name), -1)
        if index < 0:
            self.statustext(f"PARAM_SET {name}: no such parameter", Severity.WARNING)
            self._param_error(o, name, -1, M.MAV_PARAM_ERROR_DOES_NOT_EXIST)
            return
        param = params[index]
        value = _float32_decimal(m.param_value) if math.isfinite(m.param_value) else m.param_value
        answer: Result
        if not math.isfinite(value):
            answer = Result(False, f"{value} is not a finite number")
        elif param.is_int and value != round(value):
            answer = Result(False, f"{value:g} is not an integer")
        elif name == FS_TIMEOUT_PARAM:
            answer = self._set_fs_timeout(value)
        else:
            answer = self._vehicle.set_param(name, float(round(value)) if param.is_int else value)
        if answer.accepted:
            self._counters.params_set += 1
            params = self._params()
            self.statustext(f"{name} = {params[index].value:g}", Severity.INFO)
        else:
            self._counters.params_refused += 1
            self.statustext(f"{name} {value:g} refused: {answer.reason}", Severity.WARNING)
            self._param_error(o, name, index, M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
        self._send(o, self._param_value(params[index], index, len(params)))
