"""A flight as a PX4 ULog file, written by flywing's own writer (``fly --format ulog``).

Why ULog rather than ArduPilot's DataFlash: PX4's log format is self-describing. Each
message type is declared once with named, typed fields (double, float, integers, arrays),
and parameters, key/value information and text messages have their own records. Every
reader decodes it without a table of known messages: pyulog (the tests' independent
reader), PlotJuggler, Flight Review, QGroundControl's log download. DataFlash packs its
types into one-letter format codes with 16-character field lists, and carries units in
separate FMTU/UNIT messages that several readers ignore.

What the file holds (https://docs.px4.io/main/en/dev_log/ulog_file_format.html):

* information: ``sys_name`` "flywing", ``ver_sw`` (the flywing version), ``mission``,
  ``controller``, ``config``, and each field's SI unit as ``unit.<message>.<field>``;
* the parameters at start: the controller's (by their ArduPilot-style names), as floats;
* ``flywing_row``: every signal of the flight's row schema (its names and units are
  :mod:`autopilot.core.signals`), as doubles, at the flight's log rate;
* three messages named after PX4's uORB topics, with PX4's field names and conventions, for
  the tools that know them: ``vehicle_attitude`` (``q[4]``, Hamilton w-x-y-z, body to
  NED), ``vehicle_local_position`` (``x``, ``y``, ``z`` NED m from home, ``z`` = −height),
  ``airspeed_validated`` (``true_airspeed_m_s``);
* the flight's events as logged strings (level INFO, WARNING or ERROR), at their times.

A block of rows is packed as bytes in a few numpy calls: the messages' fixed headers from
a template, each field's bytes copied into its columns (``benchmarks/bench_ulog.py``).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.core.signals import Schema
from autopilot.output.rowlog import Block, RowBlocks

MAGIC = b"ULog\x01\x12\x35"
VERSION = 1
#: Message ids of the data messages (``A`` subscriptions).
ROW_ID, ATT_ID, POS_ID, ASPD_ID = 0, 1, 2, 3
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
    return _msg(b"F", (f"{name}:" + "".join(f"{t} {f};" for t, f in fields)).encode())


def _subscribe(msg_id: int, name: str) -> bytes:
    return _msg(b"A", struct.pack("<BH", 0, msg_id) + name.encode())


def _data_dtype(fields: list[tuple[str, str]]) -> np.dtype[Any]:
    """The packed record of a ``D`` message: header, msg_id, then the message's fields."""
    code = {"uint64_t": "<u8", "double": "<f8", "float": "<f4"}
    parts: list[tuple[str, str] | tuple[str, str, tuple[int]]] = [
        ("size", "<u2"), ("type", "u1"), ("msg_id", "<u2")]
    for t, f in fields:
        if t.endswith("]"):
            base, n = t[:-1].split("[")
            parts.append((f, code[base], (int(n),)))
        else:
            parts.append((f, code[t]))
    return np.dtype(parts)


class ULogWriter:
    """Rows of ``schema`` (the flight's) to ``path`` as ULog, a block at a time; ``meta``:
    information strings (mission, controller, config), ``params``: the parameters at start.
    :meth:`log_events` adds the flight's events (t_s, text, level)."""

    takes_raw_rows = True

    def __init__(self, path: Path, schema: Schema, meta: Mapping[str, str],
                 params: Mapping[str, float], version: str) -> None:
        self.path = Path(path)
        names = list(schema.names)
        self._col = {n: i for i, n in enumerate(names)}
        self._row_fields = [("uint64_t", "timestamp"), *(("double", n) for n in names)]
        self._att_fields = [("uint64_t", "timestamp"), ("float[4]", "q")]
        self._pos_fields = [("uint64_t", "timestamp"), ("float", "x"), ("float", "y"),
                            ("float", "z")]
        self._aspd_fields = [("uint64_t", "timestamp"), ("float", "true_airspeed_m_s")]
        self._dtypes = {i: _data_dtype(f) for i, f in ((ATT_ID, self._att_fields),
                                                        (POS_ID, self._pos_fields),
                                                        (ASPD_ID, self._aspd_fields))}
        # the row's doubles as one block of the record (the bytes the format declares field
        # by field): a block of rows goes in with one copy
        self._dtypes[ROW_ID] = _data_dtype([("uint64_t", "timestamp"),
                                            (f"double[{len(names)}]", "values")])
        head = [MAGIC, struct.pack("<BQ", VERSION, 0),
                _msg(b"B", bytes(40)),  # flag bits: no compatible/incompatible flags
                _fmt("flywing_row", self._row_fields), _fmt("vehicle_attitude", self._att_fields),
                _fmt("vehicle_local_position", self._pos_fields),
                _fmt("airspeed_validated", self._aspd_fields),
                info("sys_name", "flywing"), info("ver_sw", version)]
        head += [info(k, str(v)) for k, v in meta.items()]
        head += [info(f"unit.flywing_row.{s.name}", s.unit) for s in schema.signals]
        head += [info("unit.vehicle_local_position.x", "m"),
                 info("unit.airspeed_validated.true_airspeed_m_s", "m/s")]
        head += [parameter(k, float(v)) for k, v in params.items()]
        head += [_subscribe(ROW_ID, "flywing_row"), _subscribe(ATT_ID, "vehicle_attitude"),
                 _subscribe(POS_ID, "vehicle_local_position"),
                 _subscribe(ASPD_ID, "airspeed_validated")]
        self._tick = np.dtype([("row", self._dtypes[ROW_ID]), ("att", self._dtypes[ATT_ID]),
                               ("pos", self._dtypes[POS_ID]), ("aspd", self._dtypes[ASPD_ID])])
        tmpl = np.zeros(1, self._tick)
        for part, msg_id in (("row", ROW_ID), ("att", ATT_ID), ("pos", POS_ID),
                             ("aspd", ASPD_ID)):
            tmpl[part]["size"] = self._dtypes[msg_id].itemsize - 3
            tmpl[part]["type"] = ord("D")
            tmpl[part]["msg_id"] = msg_id
        self._template = tmpl.view(np.uint8)

        def at(part: str, field: str) -> int:
            """The byte offset of ``field`` of message ``part`` in a row's record."""
            msg_id = {"row": ROW_ID, "att": ATT_ID, "pos": POS_ID, "aspd": ASPD_ID}[part]
            outer, inner = self._tick.fields, self._dtypes[msg_id].fields
            assert outer is not None and inner is not None
            return int(outer[part][1] + inner[field][1])

        self._ts_offsets = [at(p, "timestamp") for p in ("row", "att", "pos", "aspd")]
        self._offsets = {"values": at("row", "values"), "q": at("att", "q"),
                         "xyz": at("pos", "x"), "tas": at("aspd", "true_airspeed_m_s")}
        self._fh = self.path.open("wb")
        self._fh.write(b"".join(head))
        self._blocks = RowBlocks(len(names), self._on_block)
        self.write = self._blocks.write
        self.write_array = self._blocks.write_array
        self._closed = False

    def _on_block(self, block: Block, n: int) -> None:
        rows = block[:n]
        c = self._col
        # a row's four messages side by side, built as bytes: the fixed headers from a
        # template, then each field's bytes (viewed as uint8) into its columns
        buf = np.empty((n, self._tick.itemsize), np.uint8)
        buf[:] = self._template
        ts = np.round(rows[:, c["t_s"]] * 1e6).astype("<u8").view(np.uint8).reshape(n, 8)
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
        self._fh.write(buf.data)
        self._blocks.give_back(block)

    def flush(self) -> None:
        """Write the rows gathered so far and flush the file."""
        self._blocks.flush()
        self._fh.flush()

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
