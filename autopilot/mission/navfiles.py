"""Navigation items from files: a mission's ``[[nav]]`` tables, QGroundControl ``.plan`` (JSON)
and the ``QGC WPL 110`` text format MAVProxy's ``wp save`` writes.

Every parser validates up front and raises :class:`NavFileError` (a ValueError) naming the
file, the item and the reason; nothing is half-loaded.  The MAVLink commands understood are
the navigator's items (:mod:`autopilot.guidance.navitems`):

==========================  ===  ====================================================
MAV_CMD                     id   parameters read
==========================  ===  ====================================================
NAV_WAYPOINT                16   p2 acceptance radius (m), p3 pass-by (m, + clockwise);
                                 p1 (hold time) must be 0
NAV_LOITER_UNLIM            17   p3 radius (m, + clockwise)
NAV_LOITER_TURNS            18   p1 turns, p3 radius
NAV_LOITER_TIME             19   p1 time (s), p3 radius
NAV_RETURN_TO_LAUNCH        20   —
NAV_TAKEOFF                 22   the altitude only: climb wings level along the track
                                 from where the vehicle is (p1 pitch and the position
                                 are the autopilot's, as ArduPlane)
NAV_LOITER_TO_ALT           31   p2 radius
DO_JUMP                     177  p1 target, p2 repeat count (-1 forever)
DO_CHANGE_SPEED             178  p1 0 airspeed, 1 min ground speed (2+ refused), p2
==========================  ===  ====================================================

anything else is refused with its number.  Frames: 0 (GLOBAL: altitude MSL), 3
(GLOBAL_RELATIVE_ALT: above home) and their _INT forms 5, 6; 2 (MISSION) for DO commands.
Home: ``QGC WPL 110`` files carry ArduPilot's home as item 0 (MAVProxy writes it so): it is
skipped (the flight's home is its start point) and DO_JUMP targets are counted with it, as
ArduPilot does (target 1 = the first item flown).  A ``.plan`` keeps home apart
(``plannedHomePosition``, not used) and DO_JUMP names a ``doJumpId``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from autopilot.guidance.navigator import NAV_MAX_ITEMS
from autopilot.guidance.navitems import NAV_KINDS, NavItem, latlon_to_ne
from mavlink_bridge.types import change_speed_fields

#: MAV_CMD numbers of the items the navigator flies.
MAV_CMDS: dict[int, str] = {16: "waypoint", 17: "loiter_unlim", 18: "loiter_turns",
                            19: "loiter_time", 20: "rtl", 22: "takeoff", 31: "loiter_to_alt",
                            177: "jump", 178: "change_speed"}
#: Frames: MAV_FRAME number → altitude reference ("msl", "home", or "none": no position).
FRAMES: dict[int, str] = {0: "msl", 3: "home", 5: "msl", 6: "home", 2: "none"}


class NavFileError(ValueError):
    """A navigation file or table that cannot be flown: file, item and reason."""


def _num(where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise NavFileError(f"{where}: must be a finite number, got {v!r}")
    return float(v)


def _make(where: str, **kw: Any) -> NavItem:
    try:
        return NavItem(**kw)
    except (ValueError, TypeError) as exc:
        raise NavFileError(f"{where}: {exc}") from None


def item_from_mavlink(where: str, command: int, frame: int, params: Sequence[Any],
                      home: tuple[float, float, float]) -> NavItem:
    """One MAVLink mission item (command, frame, p1…p4, lat deg, lon deg, alt m) as a NavItem.

    home: (lat rad, lon rad, alt MSL m).  Raises NavFileError naming ``where`` and the reason.
    """
    kind = MAV_CMDS.get(command)
    if kind is None:
        raise NavFileError(f"{where}: MAV_CMD {command} is not supported (supported: "
                           + ", ".join(f"{k} {v}" for k, v in MAV_CMDS.items()) + ")")
    if len(params) != 7:
        raise NavFileError(f"{where}: needs 7 parameters, got {len(params)}")
    p = [math.nan if v is None else v for v in params]  # QGC writes null for "unused"
    p1, p2, p3 = (float(x) if isinstance(x, int | float) and not isinstance(x, bool)
                  else math.nan for x in p[:3])
    if kind in ("jump", "change_speed"):
        if kind == "jump":
            return _make(where, kind="jump", jump_to=int(_num(f"{where} p1", p1)),
                         repeat=int(_num(f"{where} p2", p2)))
        # (as the MAVLink bridge takes it from a ground station: every speed type accepted,
        # what is not flown named; a missing speed type is an airspeed)
        fields = change_speed_fields(0.0 if math.isnan(p1) else p1, p2, p3)
        if isinstance(fields, tuple):
            raise NavFileError(f"{where}: DO_CHANGE_SPEED {fields[1]}")
        return _make(where, kind="change_speed", **fields)
    if kind == "rtl":
        return _make(where, kind="rtl")
    if kind == "takeoff":  # (its pitch, p1, and its position are the autopilot's, as ArduPlane)
        ref = FRAMES.get(frame)
        if ref is None or ref == "none":
            raise NavFileError(f"{where}: frame {frame} is not supported for a takeoff's "
                               "altitude (0, 3, 5 or 6)")
        alt = _num(f"{where} altitude", p[6])
        return _make(where, kind="takeoff", alt_msl_m=alt + (home[2] if ref == "home" else 0.0))
    ref = FRAMES.get(frame)
    if ref is None or ref == "none":
        raise NavFileError(f"{where}: frame {frame} is not supported for a position (0, 3, 5 "
                           "or 6: global, altitude MSL or above home)")
    lat_deg, lon_deg, alt = (_num(f"{where} latitude", p[4]), _num(f"{where} longitude", p[5]),
                             _num(f"{where} altitude", p[6]))
    if frame in (5, 6) and (abs(lat_deg) > 90.0 or abs(lon_deg) > 180.0):
        lat_deg, lon_deg = lat_deg * 1e-7, lon_deg * 1e-7  # degE7 integers
    if not (abs(lat_deg) <= 90.0 and abs(lon_deg) <= 180.0):
        raise NavFileError(f"{where}: latitude/longitude {lat_deg:g}, {lon_deg:g} out of range")
    n, e = latlon_to_ne(math.radians(lat_deg), math.radians(lon_deg), home[0], home[1])
    alt_msl = alt + (home[2] if ref == "home" else 0.0)
    kw: dict[str, Any] = {"kind": kind, "north_m": n, "east_m": e, "alt_msl_m": alt_msl}
    if kind == "waypoint":
        if not math.isnan(p1) and p1 != 0.0:
            raise NavFileError(f"{where}: NAV_WAYPOINT hold time {p1:g} s is not supported "
                               "(use a NAV_LOITER_TIME item)")
        kw["acceptance_m"] = 0.0 if math.isnan(p2) else p2
        kw["pass_by_m"] = 0.0 if math.isnan(p3) else p3
    elif kind == "loiter_to_alt":
        kw["radius_m"] = 0.0 if math.isnan(p2) else p2
    else:
        kw["radius_m"] = 0.0 if math.isnan(p3) else p3
        if kind == "loiter_turns":
            kw["turns"] = _num(f"{where} p1 (turns)", p1)
        elif kind == "loiter_time":
            kw["time_s"] = _num(f"{where} p1 (time)", p1)
    return _make(where, **kw)


def _read(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise NavFileError(f"{path}: no such file") from None
    except UnicodeDecodeError as exc:
        raise NavFileError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise NavFileError(f"{path}: cannot be read: {exc.strerror or exc}") from None


def _remap_jumps(path: Path, items: list[NavItem], targets: Mapping[int, int],
                 what: str) -> list[NavItem]:
    out = []
    for i, it in enumerate(items):
        if it.kind == "jump":
            if it.jump_to not in targets:
                raise NavFileError(f"{path}: item {i} (DO_JUMP): {what} {it.jump_to} is not an "
                                   "item of this mission")
            it = _make(f"{path}: item {i}", kind="jump", jump_to=targets[it.jump_to],
                       repeat=it.repeat)
        out.append(it)
    return out


def _limit(path: Path, n: int) -> None:
    if n > NAV_MAX_ITEMS:
        raise NavFileError(f"{path}: {n} items, at most {NAV_MAX_ITEMS}")


def load_plan(path: Path, home: tuple[float, float, float]) -> list[NavItem]:
    """A QGroundControl ``.plan`` file's mission items (home: lat rad, lon rad, alt MSL m)."""
    try:
        raw = json.loads(_read(path))
    except json.JSONDecodeError as exc:
        raise NavFileError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(raw, dict) or raw.get("fileType") != "Plan":
        raise NavFileError(f"{path}: not a QGroundControl plan (fileType \"Plan\" missing)")
    mission = raw.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise NavFileError(f"{path}: no mission.items list")
    entries = mission["items"]
    _limit(path, len(entries))
    items: list[NavItem] = []
    jump_ids: dict[int, int] = {}
    for i, ent in enumerate(entries):
        where = f"{path}: item {i}"
        if not isinstance(ent, dict):
            raise NavFileError(f"{where}: must be a JSON object")
        if ent.get("type") != "SimpleItem":
            raise NavFileError(f"{where}: item type {ent.get('type')!r} is not supported (only "
                               "SimpleItem: a survey or other complex item must be converted)")
        cmd, frame = ent.get("command"), ent.get("frame")
        if isinstance(cmd, bool) or not isinstance(cmd, int):
            raise NavFileError(f"{where}: command must be an integer, got {cmd!r}")
        if isinstance(frame, bool) or not isinstance(frame, int):
            raise NavFileError(f"{where}: frame must be an integer, got {frame!r}")
        params = ent.get("params")
        if not isinstance(params, list):
            raise NavFileError(f"{where}: params must be a list of 7")
        items.append(item_from_mavlink(where, cmd, frame, params, home))
        jid = ent.get("doJumpId")
        if isinstance(jid, int) and not isinstance(jid, bool):
            jump_ids[jid] = i
    return _remap_jumps(path, items, jump_ids, "doJumpId")


def load_wpl(path: Path, home: tuple[float, float, float]) -> list[NavItem]:
    """A ``QGC WPL 110`` file's items, item 0 (ArduPilot's home) skipped (see the module)."""
    lines = [ln for ln in _read(path).splitlines() if ln.strip()]
    if not lines or lines[0].split() != ["QGC", "WPL", "110"]:
        raise NavFileError(f"{path}: not a waypoint file (first line must be 'QGC WPL 110')")
    rows = lines[1:]
    if not rows:
        raise NavFileError(f"{path}: no items (not even home, item 0)")
    _limit(path, len(rows) - 1)
    items: list[NavItem] = []
    for ln_no, line in enumerate(rows, 2):
        f = line.split("\t") if "\t" in line else line.split()
        where = f"{path}: line {ln_no}"
        if len(f) != 12:
            raise NavFileError(f"{where}: needs 12 fields (seq current frame command p1 p2 p3 "
                               f"p4 lat lon alt autocontinue), got {len(f)}")
        try:
            seq, frame, cmd = int(f[0]), int(f[2]), int(f[3])
            vals = [float(x) for x in f[4:11]]
        except ValueError:
            raise NavFileError(f"{where}: fields must be numbers: {line.strip()!r}") from None
        if seq != ln_no - 2:
            raise NavFileError(f"{where}: item number {seq}, expected {ln_no - 2}")
        if seq == 0:
            continue  # ArduPilot's home
        items.append(item_from_mavlink(f"{where} (item {seq})", cmd, frame, vals, home))
    return _remap_jumps(path, items, {s: s - 1 for s in range(1, len(rows))}, "jump target")


def load_nav_file(path: Path, home: tuple[float, float, float]) -> list[NavItem]:
    """A ``.plan`` or ``QGC WPL 110`` file's items, told apart by their content."""
    text = _read(path)
    if text.lstrip().startswith("{"):
        return load_plan(path, home)
    if text.startswith("QGC WPL"):
        return load_wpl(path, home)
    raise NavFileError(f"{path}: neither a QGroundControl .plan (JSON) nor a 'QGC WPL 110' "
                       "file")


#: Keys of a mission's [[nav]] table and what they mean.
NAV_TABLE_KEYS = {
    "kind": f"one of {', '.join(NAV_KINDS)}",
    "north_m": "position north of home (m)", "east_m": "position east of home (m)",
    "lat_deg": "latitude (deg, instead of north_m)",
    "lon_deg": "longitude (deg, instead of east_m)",
    "alt_m": "altitude target MSL (m)", "acceptance_m": "waypoint acceptance radius (m)",
    "pass_by_m": "waypoint pass-by offset (m)",
    "radius_m": "loiter radius (m, > 0 clockwise)", "turns": "loiter_turns: turns",
    "time_s": "loiter_time: time (s)", "speed_mps": "change_speed: airspeed (m/s)",
    "ground_speed_mps": "change_speed: minimum ground speed from now on (m/s, instead of "
                        "speed_mps)",
    "jump_to": "jump: target item index", "repeat": "jump: repeat count (-1 forever)",
}


def items_from_tables(where: str, tables: Sequence[tuple[str, Mapping[str, Any]]],
                      home: tuple[float, float, float]) -> list[NavItem]:
    """[[nav]] tables (key for messages, table) as items; NavFileError names the key."""
    items = []
    for key, t in tables:
        unknown = sorted(set(t) - set(NAV_TABLE_KEYS))
        if unknown:
            raise NavFileError(f"{where}: [{key}] unknown key(s) {unknown}; allowed: "
                               f"{sorted(NAV_TABLE_KEYS)}")
        kw: dict[str, Any] = {}
        for k, v in t.items():
            if k == "kind":
                kw["kind"] = v
            elif k in ("jump_to", "repeat"):
                if isinstance(v, bool) or not isinstance(v, int):
                    raise NavFileError(f"{where}: [{key}.{k}] must be an integer, got {v!r}")
                kw[k] = v
            elif k not in ("lat_deg", "lon_deg"):
                kw["alt_msl_m" if k == "alt_m" else k] = _num(f"{where}: [{key}.{k}]", v)
        if "lat_deg" in t or "lon_deg" in t:
            if "north_m" in t or "east_m" in t:
                raise NavFileError(f"{where}: [{key}] give north_m/east_m or lat_deg/lon_deg, "
                                   "not both")
            if "lat_deg" not in t or "lon_deg" not in t:
                raise NavFileError(f"{where}: [{key}] lat_deg and lon_deg go together")
            lat = _num(f"{where}: [{key}.lat_deg]", t["lat_deg"])
            lon = _num(f"{where}: [{key}.lon_deg]", t["lon_deg"])
            if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
                raise NavFileError(f"{where}: [{key}] latitude/longitude out of range")
            kw["north_m"], kw["east_m"] = latlon_to_ne(math.radians(lat), math.radians(lon),
                                                       home[0], home[1])
        if "kind" not in kw:
            raise NavFileError(f"{where}: [{key}.kind] is required: {NAV_TABLE_KEYS['kind']}")
        items.append(_make(f"{where}: [{key}]", **kw))
    return items
