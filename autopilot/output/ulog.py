"""A flight as a PX4 ULog file, written by flywing's own writer (``fly --format ulog``,
``serve --log``).

Why ULog rather than ArduPilot's DataFlash: PX4's log format is self-describing. Each
message type is declared once with named, typed fields (double, float, integers, arrays),
and parameters, key/value information and text messages have their own records. Every
reader decodes it without a table of known messages: pyulog (the tests' independent
reader), PlotJuggler, Flight Review, QGroundControl's log download. DataFlash packs its
types into one-letter format codes with 16-character field lists, and carries units in
separate FMTU/UNIT messages that several readers ignore.

What the file holds (https://docs.px4.io/main/en/dev_log/ulog_file_format.html):

* information: ``sys_name`` "flywing", ``ver_sw`` (the flywing version), ``mission``,
  ``controller``, ``config``;
* the parameters at start (``P`` messages before the data, as float32, by their
  ArduPilot-style names): ``fly`` logs the controller's, ``serve`` every parameter it serves
  over MAVLink (controller, envelope, navigation, failsafe, SIM_*);
* units, all as information strings (ULog has no unit field): a message field's SI unit as
  ``unit.<message>.<field>`` (``unit.flywing_row.h_m`` = "m"), a parameter's as
  ``unit.param.<NAME>`` (``unit.param.ENV_ALT_MIN_M`` = "m"), the unit its declaration gives
  (:class:`~autopilot.core.parameters.Param`; "1" dimensionless, "" where it declares none);
* a parameter a ground station set in flight (``serve``): a ``P`` message in the data, at
  its time — pyulog's ``changed_parameters`` gives it the timestamp of the row at or just
  before the change (the rows are written before it, the later ones after);
* ``flywing_row``: every signal of the flight's row schema (its names and units are
  :mod:`autopilot.core.signals`), as doubles, at the flight's log rate;
* three messages named after PX4's uORB topics, with PX4's field names and conventions, for
  the tools that know them: ``vehicle_attitude`` (``q[4]``, Hamilton w-x-y-z, body to
  NED), ``vehicle_local_position`` (``x``, ``y``, ``z`` NED m from home, ``z`` = −height),
  ``airspeed_validated`` (``true_airspeed_m_s``), and in a flight with a battery
  ``battery_status`` (``voltage_v``, ``current_a``, ``discharged_mah``, ``warning``);
* ``mission_item``: the mission, the geofence and the rally points, one message per item
  (:class:`MissionRow`; ``mission_type`` 0, 1, 2 as MAVLink's MAV_MISSION_TYPE), each list
  whole at t = 0 and again whenever a ground station replaced or cleared it (``serve``); an
  empty list is one message with ``count`` 0 (``seq`` 0, ``command`` 0), so the latest
  messages of a ``mission_type`` are always the list the vehicle held.  The lists are
  written as the vehicle holds them (``seq``: its item index, ArduPilot's home slot not
  counted; a fence's zones, then its return point), not echoed from the upload;
* the flight's events as logged strings (level INFO, WARNING or ERROR), at their times.

A block of rows is packed as bytes in a few numpy calls: the messages' fixed headers from
a template, each field's bytes copied into its columns (``benchmarks/bench_ulog.py``).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from autopilot.core.parameters import Param
from autopilot.core.signals import Schema
from autopilot.guidance.fence import Fence
from autopilot.guidance.navigator import RallyPoint
from autopilot.guidance.navitems import NavItem, ne_to_latlon
from autopilot.mission.navfiles import MAV_CMDS
from autopilot.output.rowlog import Block, RowBlocks

if TYPE_CHECKING:
    from autopilot.flight.loop import Flight

MAGIC = b"ULog\x01\x12\x35"
VERSION = 1
#: Message ids of the data messages (``A`` subscriptions).
ROW_ID, ATT_ID, POS_ID, ASPD_ID, MISSION_ID, BATT_ID = 0, 1, 2, 3, 4, 5
#: ``mission_item.mission_type``: MAVLink's MAV_MISSION_TYPE of the list an item is of.
MISSION, FENCE, RALLY = 0, 1, 2
#: MAV_CMD of each navigation item kind (:data:`autopilot.mission.navfiles.MAV_CMDS`
#: reversed), of the fence's items and of a rally point.
NAV_COMMANDS: dict[str, int] = {kind: cmd for cmd, kind in MAV_CMDS.items()}
CMD_FENCE_RETURN_POINT, CMD_RALLY_POINT = 5000, 5100
#: MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION, _CIRCLE_INCLUSION / _EXCLUSION by
#: (kind, inclusion).
FENCE_COMMANDS: dict[tuple[str, bool], int] = {("polygon", True): 5001, ("polygon", False): 5002,
                                               ("circle", True): 5003, ("circle", False): 5004}
#: ULog logging levels (syslog's, as ASCII digits) for flywing's event levels.
LEVELS = {"error": b"3", "warn": b"4", "warning": b"4", "info": b"6"}


def _msg(kind: bytes, payload: bytes) -> bytes:
    """One ULog message: size (uint16, of the payload), type (one ASCII byte), payload."""
    if len(payload) > 0xFFFF:
        raise ValueError(f"a ULog message holds at most 65535 bytes, got {len(payload)}")
    return struct.pack("<HB", len(payload), kind[0]) + payload


def _key_value(type_name: str, key: str, value: bytes) -> bytes:
    k = f"{type_name} {key}".encode()
    return struct.pack("<B", len(k)) + k + value


def info(key: str, value: str) -> bytes:
    """An ``I`` (information) message with a string value."""
    v = value.encode()
    return _msg(b"I", _key_value(f"char[{len(v)}]", key, v))


def parameter(name: str, value: float) -> bytes:
    """A ``P`` (parameter) message: a float32 parameter."""
    return _msg(b"P", _key_value("float", name, struct.pack("<f", value)))


def _fmt(name: str, fields: Iterable[tuple[str, str]]) -> bytes:
    """An ``F`` (format) message: the message ``name`` and its (type, field) list."""
    return _msg(b"F", (f"{name}:" + "".join(f"{t} {f};" for t, f in fields)).encode())


def _subscribe(msg_id: int, name: str) -> bytes:
    """An ``A`` (subscription) message: data messages ``msg_id`` are of format ``name``."""
    return _msg(b"A", struct.pack("<BH", 0, msg_id) + name.encode())


def _data_dtype(fields: list[tuple[str, str]]) -> np.dtype[Any]:
    """The packed record of a ``D`` message: header, msg_id, then the message's fields."""
    code = {"uint64_t": "<u8", "double": "<f8", "float": "<f4", "uint8_t": "u1",
            "uint16_t": "<u2", "int32_t": "<i4"}
    parts: list[tuple[str, str] | tuple[str, str, tuple[int]]] = [
        ("size", "<u2"), ("type", "u1"), ("msg_id", "<u2")]
    for t, f in fields:
        if t.endswith("]"):
            base, n = t[:-1].split("[")
            parts.append((f, code[base], (int(n),)))
        else:
            parts.append((f, code[t]))
    return np.dtype(parts)


@dataclass(frozen=True, slots=True)
class MissionRow:
    """One item of a mission, fence or rally list, as a ``mission_item`` message holds it.

    command: its MAV_CMD (0: none — the one row of an empty list); lat_deg, lon_deg: its
    point (deg; NaN: none, e.g. a loiter where the vehicle is, a jump); alt_m: its altitude
    target (m MSL; NaN: none, keep the altitude held / RTL_ALTITUDE); radius_m: a loiter's
    radius (m, > 0 clockwise, 0 the default) or a fence circle's; acceptance_m, pass_by_m: a
    waypoint's (m); turns, time_s: a loiter's (1, s); speed_mps, ground_speed_mps: a
    change_speed's airspeed or minimum ground speed (m/s; NaN: none); jump_to, repeat: a
    jump's target index and repeat count (−1: none / forever); vertices: a fence polygon's
    vertex count (each vertex its own row, as MAVLink's fence items).
    """

    command: int = 0
    lat_deg: float = math.nan
    lon_deg: float = math.nan
    alt_m: float = math.nan
    radius_m: float = 0.0
    acceptance_m: float = 0.0
    pass_by_m: float = 0.0
    turns: float = 0.0
    time_s: float = 0.0
    speed_mps: float = math.nan
    ground_speed_mps: float = math.nan
    jump_to: int = -1
    repeat: int = 0
    vertices: int = 0


#: ``mission_item``'s fields after its header (timestamp, mission_type, seq, count): ULog
#: type, field, SI unit (every one of :class:`MissionRow`'s).
MISSION_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("uint16_t", "command", "1"), ("double", "lat_deg", "deg"), ("double", "lon_deg", "deg"),
    ("float", "alt_m", "m"), ("float", "radius_m", "m"), ("float", "acceptance_m", "m"),
    ("float", "pass_by_m", "m"), ("float", "turns", "1"), ("float", "time_s", "s"),
    ("float", "speed_mps", "m/s"), ("float", "ground_speed_mps", "m/s"),
    ("int32_t", "jump_to", "1"), ("int32_t", "repeat", "1"), ("uint16_t", "vertices", "1"))


@dataclass(frozen=True, slots=True)
class ParamChange:
    """A parameter set in flight: when (s of flight time), its name, its new value."""

    t_s: float
    name: str
    value: float


@dataclass(frozen=True, slots=True)
class ListChange:
    """A mission, fence or rally list replaced (or cleared: no rows) in flight: when (s),
    which (``mission_type``: :data:`MISSION`, :data:`FENCE`, :data:`RALLY`), its items now."""

    t_s: float
    mission_type: int
    rows: tuple[MissionRow, ...]


class ULogWriter:
    """Rows of ``schema`` (the flight's) to ``path`` as ULog, a block at a time; ``meta``:
    information strings (mission, controller, config), ``params``: the parameters at start,
    ``units``: their units by name (``unit.param.<NAME>``; those missing: none written),
    ``lists``: the mission, fence and rally lists at t = 0 (by ``mission_type``).
    :meth:`log_parameter`, :meth:`log_list` (or :meth:`log_change`) add a change at its time
    (after the rows written so far); :meth:`log_events` adds the flight's events (t_s, text,
    level)."""

    takes_raw_rows = True

    def __init__(self, path: Path, schema: Schema, meta: Mapping[str, str],
                 params: Mapping[str, float], version: str, *,
                 units: Mapping[str, str] | None = None,
                 lists: Mapping[int, Sequence[MissionRow]] | None = None) -> None:
        self.path = Path(path)
        names = list(schema.names)
        self._col = {n: i for i, n in enumerate(names)}
        self._row_fields = [("uint64_t", "timestamp"), *(("double", n) for n in names)]
        self._att_fields = [("uint64_t", "timestamp"), ("float[4]", "q")]
        self._pos_fields = [("uint64_t", "timestamp"), ("float", "x"), ("float", "y"),
                            ("float", "z")]
        self._aspd_fields = [("uint64_t", "timestamp"), ("float", "true_airspeed_m_s")]
        # PX4's battery_status, in a flight with a battery (its columns in the row)
        self._batt = "batt_v" in self._col
        batt_fields = [("uint64_t", "timestamp"), ("float", "voltage_v"), ("float", "current_a"),
                       ("float", "discharged_mah"), ("uint8_t", "warning")]
        mission_fields = [("uint64_t", "timestamp"), ("uint8_t", "mission_type"),
                          ("uint16_t", "seq"), ("uint16_t", "count"),
                          *((t, f) for t, f, _ in MISSION_FIELDS)]
        self._mission_dtype = _data_dtype(mission_fields)
        self._dtypes = {i: _data_dtype(f) for i, f in ((ATT_ID, self._att_fields),
                                                        (POS_ID, self._pos_fields),
                                                        (ASPD_ID, self._aspd_fields),
                                                        (BATT_ID, batt_fields))}
        # the row's doubles as one block of the record (the bytes the format declares field
        # by field): a block of rows goes in with one copy
        self._dtypes[ROW_ID] = _data_dtype([("uint64_t", "timestamp"),
                                            (f"double[{len(names)}]", "values")])
        head = [MAGIC, struct.pack("<BQ", VERSION, 0),
                _msg(b"B", bytes(40)),  # flag bits: no compatible/incompatible flags
                _fmt("flywing_row", self._row_fields), _fmt("vehicle_attitude", self._att_fields),
                _fmt("vehicle_local_position", self._pos_fields),
                _fmt("airspeed_validated", self._aspd_fields),
                _fmt("mission_item", mission_fields),
                *([_fmt("battery_status", batt_fields)] if self._batt else []),
                info("sys_name", "flywing"), info("ver_sw", version)]
        head += [info(k, str(v)) for k, v in meta.items()]
        head += [info(f"unit.flywing_row.{s.name}", s.unit) for s in schema.signals]
        head += [info("unit.vehicle_local_position.x", "m"),
                 info("unit.airspeed_validated.true_airspeed_m_s", "m/s")]
        head += [info(f"unit.mission_item.{f}", u) for _, f, u in MISSION_FIELDS]
        if self._batt:
            head += [info(f"unit.battery_status.{f}", u) for f, u in (
                ("voltage_v", "V"), ("current_a", "A"), ("discharged_mah", "mAh"),
                ("warning", "0 none, 1 low, 2 critical (PX4's BATTERY_WARNING_*)"))]
        head += [parameter(k, float(v)) for k, v in params.items()]
        units = units or {}
        head += [info(f"unit.param.{k}", units[k]) for k in params if k in units]
        head += [_subscribe(ROW_ID, "flywing_row"), _subscribe(ATT_ID, "vehicle_attitude"),
                 _subscribe(POS_ID, "vehicle_local_position"),
                 _subscribe(ASPD_ID, "airspeed_validated"),
                 _subscribe(MISSION_ID, "mission_item")]
        parts = {"row": ROW_ID, "att": ATT_ID, "pos": POS_ID, "aspd": ASPD_ID}
        if self._batt:
            head.append(_subscribe(BATT_ID, "battery_status"))
            parts["batt"] = BATT_ID
        self._tick = np.dtype([(part, self._dtypes[i]) for part, i in parts.items()])
        tmpl = np.zeros(1, self._tick)
        for part, msg_id in parts.items():
            tmpl[part]["size"] = self._dtypes[msg_id].itemsize - 3
            tmpl[part]["type"] = ord("D")
            tmpl[part]["msg_id"] = msg_id
        self._template = tmpl.view(np.uint8)

        def at(part: str, field: str) -> int:
            """The byte offset of ``field`` of message ``part`` in a row's record."""
            msg_id = parts[part]
            outer, inner = self._tick.fields, self._dtypes[msg_id].fields
            assert outer is not None and inner is not None
            return int(outer[part][1] + inner[field][1])

        self._ts_offsets = [at(p, "timestamp") for p in parts]
        self._offsets = {"values": at("row", "values"), "q": at("att", "q"),
                         "xyz": at("pos", "x"), "tas": at("aspd", "true_airspeed_m_s")}
        if self._batt:
            self._offsets["batt"] = at("batt", "voltage_v")  # then current, discharged: floats
            self._offsets["warning"] = at("batt", "warning")
        #: The timestamp of the last row written to the file (µs; -1: none yet).
        self._last_row_us = -1
        self._fh = self.path.open("wb")
        self._fh.write(b"".join(head))
        self._blocks = RowBlocks(len(names), self._on_block)
        self.write = self._blocks.write
        self.write_array = self._blocks.write_array
        self._closed = False
        for mission_type, rows in (lists or {}).items():
            self.log_list(0.0, mission_type, rows)

    def _on_block(self, block: Block, n: int) -> None:
        rows = block[:n]
        c = self._col
        # a row's four messages side by side, built as bytes: the fixed headers from a
        # template, then each field's bytes (viewed as uint8) into its columns
        buf = np.empty((n, self._tick.itemsize), np.uint8)
        buf[:] = self._template
        us = np.round(rows[:, c["t_s"]] * 1e6).astype("<u8")
        ts = us.view(np.uint8).reshape(n, 8)
        for off in self._ts_offsets:
            buf[:, off:off + 8] = ts
        o = self._offsets
        buf[:, o["values"]:o["values"] + 8 * rows.shape[1]] = (
            np.ascontiguousarray(rows, "<f8").view(np.uint8).reshape(n, -1))
        q = _quaternions(rows[:, c["phi_rad"]], rows[:, c["theta_rad"]], rows[:, c["psi_rad"]])
        buf[:, o["q"]:o["q"] + 16] = q.astype("<f4").view(np.uint8).reshape(n, 16)
        xyz = np.column_stack((rows[:, c["x_n_m"]], rows[:, c["y_e_m"]], -rows[:, c["h_m"]]))
        buf[:, o["xyz"]:o["xyz"] + 12] = xyz.astype("<f4").view(np.uint8).reshape(n, 12)
        buf[:, o["tas"]:o["tas"] + 4] = (
            rows[:, c["v_mps"]].astype("<f4").view(np.uint8).reshape(n, 4))
        if self._batt:
            vam = np.column_stack((rows[:, c["batt_v"]], rows[:, c["batt_a"]],
                                   rows[:, c["batt_mah"]]))
            buf[:, o["batt"]:o["batt"] + 12] = vam.astype("<f4").view(np.uint8).reshape(n, 12)
            buf[:, o["warning"]] = rows[:, c["batt_level"]].astype(np.uint8)
        self._fh.write(buf.data)
        self._last_row_us = int(us[-1])
        self._blocks.give_back(block)

    def flush(self) -> None:
        """Write the rows gathered so far and flush the file."""
        self._blocks.flush()
        self._fh.flush()

    def _at(self, t_s: float) -> int:
        """The rows gathered so far written, then ``t_s`` as a timestamp (µs): ValueError if
        a row after it is in the file already (what follows would be misplaced in time)."""
        if not (math.isfinite(t_s) and t_s >= 0.0):
            raise ValueError(f"a change's time must be a finite t >= 0 s, got {t_s!r}")
        self._blocks.flush()
        ts = round(t_s * 1e6)
        if ts < self._last_row_us:
            raise ValueError(f"a change at t = {t_s:.6f} s after the row of "
                             f"t = {self._last_row_us * 1e-6:.6f} s was written")
        return ts

    def log_parameter(self, t_s: float, name: str, value: float) -> None:
        """Parameter ``name`` set to ``value`` at ``t_s`` (s): a ``P`` message in the data,
        after the rows up to then (a reader dates it by the last of them)."""
        self._at(t_s)
        self._fh.write(parameter(name, float(value)))

    def log_list(self, t_s: float, mission_type: int, rows: Sequence[MissionRow]) -> None:
        """The mission, fence or rally list (``mission_type``) as it is from ``t_s`` (s) on:
        one ``mission_item`` message per item, after the rows up to then; no items: one
        message with count 0 (seq 0, command 0)."""
        ts = self._at(t_s)
        if len(rows) > 0xFFFF:
            raise ValueError(f"a list of at most 65535 items, got {len(rows)}")
        n = max(1, len(rows))
        recs = np.zeros(n, self._mission_dtype)
        recs["size"] = self._mission_dtype.itemsize - 3
        recs["type"] = ord("D")
        recs["msg_id"] = MISSION_ID
        recs["timestamp"] = ts
        recs["mission_type"] = mission_type
        recs["count"] = len(rows)
        recs["seq"] = np.arange(n)
        empty = MissionRow()
        for _, f, _u in MISSION_FIELDS:
            recs[f] = [getattr(r, f) for r in rows] if rows else getattr(empty, f)
        self._fh.write(recs.tobytes())

    def log_change(self, change: ParamChange | ListChange) -> None:
        """A change recorded in flight (:meth:`log_parameter` or :meth:`log_list`)."""
        if isinstance(change, ParamChange):
            self.log_parameter(change.t_s, change.name, change.value)
        else:
            self.log_list(change.t_s, change.mission_type, change.rows)

    def log_events(self, events: Iterable[tuple[float, str, str]]) -> None:
        """The flight's events (t_s, text, level 'info' | 'warn' | 'error') as logged strings."""
        for t_s, text, level in events:
            ts = round(t_s * 1e6) if math.isfinite(t_s) and t_s >= 0.0 else 0
            self._fh.write(_msg(b"L", LEVELS.get(level, b"6") + struct.pack("<Q", ts)
                                + text.encode()[:60000]))

    def close(self) -> None:
        """Write what is left and close the file."""
        if self._closed:
            return
        self._closed = True
        try:
            self._blocks.close()
        finally:
            self._fh.close()


def _quaternions(phi: np.ndarray[Any, Any], theta: np.ndarray[Any, Any],
                 psi: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """Hamilton quaternions (w, x, y, z) of the 3-2-1 Euler angles (rad), one row each."""
    cr, sr = np.cos(phi / 2), np.sin(phi / 2)
    cp, sp = np.cos(theta / 2), np.sin(theta / 2)
    cy, sy = np.cos(psi / 2), np.sin(psi / 2)
    return np.column_stack((cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy))


def flight_ulog(path: Path, fl: Flight, meta: Mapping[str, str],
                params: Iterable[tuple[Param, float]], version: str) -> ULogWriter:
    """A :class:`ULogWriter` for flight ``fl``: ``params`` (each with its value) the
    parameters at start with their declared units, the flight's mission, fence and rally
    lists at t = 0 (:func:`flight_lists`)."""
    pairs = list(params)
    return ULogWriter(path, fl.schema, meta, {p.name: v for p, v in pairs}, version,
                      units={p.name: p.unit for p, _ in pairs}, lists=flight_lists(fl))


def flight_lists(fl: Flight) -> dict[int, tuple[MissionRow, ...]]:
    """The mission (the navigator's items), the geofence and the rally points ``fl`` flies
    now, as rows by ``mission_type``."""
    home = fl.plant.home
    nav = fl.navigator
    return {MISSION: nav_rows(nav.mission, home), FENCE: fence_rows(fl.fence, home),
            RALLY: rally_rows(nav.rally, home)}


def _latlon_deg(north_m: float | None, east_m: float | None,
                home: tuple[float, float, float]) -> tuple[float, float]:
    """(lat, lon) in degrees of a point north/east of home (m); NaN, NaN for none."""
    if north_m is None or east_m is None:
        return math.nan, math.nan
    lat, lon = ne_to_latlon(north_m, east_m, home[0], home[1])
    return math.degrees(lat), math.degrees(lon)


def _or_nan(v: float | None) -> float:
    return math.nan if v is None else float(v)


def nav_rows(items: Sequence[NavItem], home: tuple[float, float, float]
             ) -> tuple[MissionRow, ...]:
    """Navigation items (north/east of ``home``: lat rad, lon rad, alt m MSL) as rows."""
    out = []
    for it in items:
        lat, lon = _latlon_deg(it.north_m, it.east_m, home)
        out.append(MissionRow(
            NAV_COMMANDS.get(it.kind, 0), lat, lon, _or_nan(it.alt_msl_m), it.radius_m,
            it.acceptance_m, it.pass_by_m, it.turns, it.time_s, _or_nan(it.speed_mps),
            _or_nan(it.ground_speed_mps), it.jump_to, it.repeat))
    return tuple(out)


def fence_rows(fence: Fence, home: tuple[float, float, float]) -> tuple[MissionRow, ...]:
    """A geofence's zones, then its return point, as rows (MAVLink's fence items: a
    polygon's vertices in a row, each with the vertex count; a circle's centre and radius)."""
    out = []
    for z in fence.zones:
        cmd = FENCE_COMMANDS[(z.kind, z.inclusion)]
        if z.kind == "polygon":
            out += [MissionRow(cmd, *_latlon_deg(n, e, home), vertices=len(z.points_ne_m))
                    for n, e in z.points_ne_m]
        else:
            out.append(MissionRow(cmd, *_latlon_deg(*z.centre_ne_m, home),
                                  radius_m=z.radius_m))
    if fence.return_point_ne_m is not None:
        out.append(MissionRow(CMD_FENCE_RETURN_POINT,
                              *_latlon_deg(*fence.return_point_ne_m, home)))
    return tuple(out)


def rally_rows(points: Sequence[RallyPoint], home: tuple[float, float, float]
               ) -> tuple[MissionRow, ...]:
    """Rally points (north, east m of ``home``; altitude m MSL or None) as rows."""
    return tuple(MissionRow(CMD_RALLY_POINT, *_latlon_deg(n, e, home), _or_nan(alt))
                 for n, e, alt in points)
