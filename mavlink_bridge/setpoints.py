"""How ground stations' setpoint messages map to altitude (m MSL) and airspeed (m/s).

Pure functions, no I/O: each takes the fields of one MAVLink command or
message plus the latest telemetry and returns either :class:`Setpoints` (what
to ask the vehicle for, with notes on anything ignored), :data:`NO_CHANGE`, or
:class:`Denied` with the reason.  Horizontal targets of DO_REPOSITION,
NAV_LOITER_UNLIM and guided MISSION_ITEMs are read by :func:`horizontal_target`
(the bridge sends the vehicle there); the SET_POSITION_TARGET_* streams only
set the altitude (their horizontal part is ignored, and said so); altitude is
always taken in the frame it was sent in.

Frames (MAV_FRAME): 0 GLOBAL and 5 GLOBAL_INT are altitudes above mean sea
level; 3 GLOBAL_RELATIVE_ALT and 6 GLOBAL_RELATIVE_ALT_INT are above home;
1 LOCAL_NED (and 8 BODY_NED, the same for positions) has z down from home;
7 LOCAL_OFFSET_NED and 9 BODY_OFFSET_NED have z down from the current
position.  Terrain frames (10, 11) are refused: the vehicle has no terrain
data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavlink_bridge.types import VehicleTelemetry

FRAME_GLOBAL = 0
FRAME_LOCAL_NED = 1
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_LOCAL_OFFSET_NED = 7
FRAME_BODY_NED = 8
FRAME_BODY_OFFSET_NED = 9
FRAME_GLOBAL_TERRAIN_ALT = 10
FRAME_GLOBAL_TERRAIN_ALT_INT = 11

SPEED_TYPE_AIRSPEED = 0
SPEED_TYPE_GROUNDSPEED = 1

INT32_MAX = 2**31 - 1
#: Below this ground speed the track is undefined; the heading is used instead.
_MIN_TRACK_SPEED_MPS = 1.0

# POSITION_TARGET_TYPEMASK bits ("ignore this field")
_IGNORE_X, _IGNORE_Y, _IGNORE_Z = 1, 2, 4
_IGNORE_VX, _IGNORE_VY = 8, 16


@dataclass(frozen=True, slots=True)
class Denied:
    """The request is refused; ``reason`` goes to the ground station."""

    reason: str


@dataclass(frozen=True, slots=True)
class Setpoints:
    """New setpoints to request (None = unchanged) and notes on ignored parts."""

    altitude_msl_m: float | None = None
    airspeed_mps: float | None = None
    notes: tuple[str, ...] = ()


class _NoChange:
    """The request is valid and asks for nothing (all fields "unchanged")."""

    def __repr__(self) -> str:
        return "NO_CHANGE"


NO_CHANGE = _NoChange()
Outcome = Setpoints | Denied | _NoChange


def altitude_msl(alt: float, frame: int, t: VehicleTelemetry) -> float | Denied:
    """Altitude above mean sea level for ``alt`` given in global ``frame``."""
    if not math.isfinite(alt):
        return Denied(f"altitude {alt} is not a finite number")
    if frame in (FRAME_GLOBAL, FRAME_GLOBAL_INT):
        return alt
    if frame in (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT):
        return t.home_alt_msl_m + alt
    if frame in (FRAME_GLOBAL_TERRAIN_ALT, FRAME_GLOBAL_TERRAIN_ALT_INT):
        return Denied("terrain-relative altitude refused: no terrain data")
    return Denied(f"altitude frame {frame} not supported (use 0, 3, 5 or 6)")


def groundspeed_to_airspeed(groundspeed_mps: float, t: VehicleTelemetry) -> float | Denied:
    """Airspeed that gives ``groundspeed_mps`` along the current track in the known wind
    (:func:`airspeed_on_track` of the telemetry's ground velocity, heading and wind)."""
    return airspeed_on_track(groundspeed_mps, t.vn_mps, t.ve_mps, t.yaw_rad, t.wind_n_mps,
                             t.wind_e_mps)


def airspeed_on_track(groundspeed_mps: float, vn_mps: float, ve_mps: float, yaw_rad: float,
                      wind_n_mps: float | None, wind_e_mps: float | None) -> float | Denied:
    """Airspeed (m/s) that gives ``groundspeed_mps`` along the current track in the wind
    (towards north/east, m/s; None: unknown).

    Ground velocity = air velocity + wind, so holding the track unit vector u (the ground
    velocity's direction; the heading ``yaw_rad`` below 1 m/s) at ground speed Vg needs the
    air velocity Vg·u − w, of magnitude |Vg·u − w|.  The conversion is done once, when it is
    asked for; it is not a ground-speed hold that follows later wind changes.
    """
    if not math.isfinite(groundspeed_mps) or groundspeed_mps <= 0.0:
        return Denied(f"ground speed {groundspeed_mps} m/s must be a finite number > 0")
    if wind_n_mps is None or wind_e_mps is None:
        return Denied("wind unknown: ground speed cannot be converted to airspeed")
    if math.hypot(vn_mps, ve_mps) >= _MIN_TRACK_SPEED_MPS:
        track = math.atan2(ve_mps, vn_mps)
    else:
        track = yaw_rad
    air_n = groundspeed_mps * math.cos(track) - wind_n_mps
    air_e = groundspeed_mps * math.sin(track) - wind_e_mps
    return math.hypot(air_n, air_e)


def _speed(speed_type: float, speed: float, t: VehicleTelemetry) -> float | Denied | None:
    """Airspeed for a (SPEED_TYPE, speed) pair; None = unchanged (speed −1)."""
    if not math.isfinite(speed):
        return Denied(f"speed {speed} m/s is not a finite number")
    if not math.isfinite(speed_type):
        return Denied(f"speed type {speed_type} is not a number")
    if speed == -1.0:
        return None
    if speed == -2.0:
        return Denied("return to default speed not supported: send the speed wanted")
    if speed_type == SPEED_TYPE_AIRSPEED:
        if speed <= 0.0:
            return Denied(f"airspeed {speed} m/s must be > 0")
        return speed
    if speed_type == SPEED_TYPE_GROUNDSPEED:
        return groundspeed_to_airspeed(speed, t)
    return Denied(f"speed type {speed_type:g} not supported (0 airspeed, 1 ground speed)")


def _pack(
    altitude: float | Denied | None, airspeed: float | Denied | None, notes: tuple[str, ...] = ()
) -> Outcome:
    if isinstance(altitude, Denied):
        return altitude
    if isinstance(airspeed, Denied):
        return airspeed
    if altitude is None and airspeed is None:
        return NO_CHANGE
    return Setpoints(altitude, airspeed, notes)


def do_change_speed(p1: float, p2: float, p3: float, p4: float, t: VehicleTelemetry) -> Outcome:
    """MAV_CMD_DO_CHANGE_SPEED: p1 speed type, p2 speed (−1 unchanged), p3 throttle %.

    MAVProxy ``setspeed`` sends (0, speed, 0, 0); MAVSDK ``set_current_speed``
    and QGroundControl send (1, speed, −1, 0).  The controller owns the
    throttle, so a throttle override (p3 > 0) is refused; p4 must be 0
    (absolute), as older tools used 1 for "relative".
    """
    if math.isfinite(p3) and p3 > 0.0:
        return Denied("throttle override refused: the controller owns the throttle")
    if not (p4 == 0.0 or math.isnan(p4)):
        return Denied("relative speed change refused: param4 must be 0 (absolute)")
    airspeed = _speed(p1, p2, t)
    return _pack(None, airspeed, _groundspeed_note(p1 == SPEED_TYPE_GROUNDSPEED, p2, airspeed))


def _groundspeed_note(
    is_groundspeed: bool, groundspeed: float, airspeed: object
) -> tuple[str, ...]:
    if is_groundspeed and isinstance(airspeed, float):
        return (f"ground speed {groundspeed:.1f} m/s = airspeed {airspeed:.1f} m/s in known wind",)
    return ()


def do_change_altitude(p1: float, p2: float, t: VehicleTelemetry) -> Outcome:
    """MAV_CMD_DO_CHANGE_ALTITUDE: p1 altitude, p2 its frame (MAVProxy: 3, or 0 for _abs)."""
    if not math.isfinite(p2):
        return Denied(f"altitude frame {p2} is not a number")
    return _pack(altitude_msl(p1, int(p2), t), None)


def _horizontal_note(given: bool) -> tuple[str, ...]:
    return ("horizontal target ignored: send DO_REPOSITION to go there",) if given else ()


#: Largest loiter radius a command may ask for (m), as the autopilot's items allow.
MAX_LOITER_RADIUS_M = 5000.0


def horizontal_target(x: float, y: float, is_int: bool) -> tuple[float, float] | Denied | None:
    """(lat_rad, lon_rad) of a command's x/y, None when no position is given, or why refused.

    COMMAND_INT carries degE7 integers (INT32_MAX = unchanged); COMMAND_LONG
    degrees as floats (NaN = unchanged).  0, 0 is "no position" (PX4 and
    ArduPilot use it so).
    """
    if is_int:
        if x == INT32_MAX or y == INT32_MAX or (x == 0 and y == 0):
            return None
        lat, lon = x * 1e-7, y * 1e-7
    else:
        if math.isnan(x) or math.isnan(y) or (x == 0.0 and y == 0.0):
            return None
        lat, lon = x, y
    if not (math.isfinite(lat) and abs(lat) <= 90.0):
        return Denied(f"latitude {lat} is not in [-90, 90] deg")
    if not (math.isfinite(lon) and abs(lon) <= 180.0):
        return Denied(f"longitude {lon} is not in [-180, 180] deg")
    return math.radians(lat), math.radians(lon)


def loiter_radius(radius_m: float) -> float | Denied:
    """A command's loiter radius (m; > 0 clockwise, < 0 counter-clockwise; 0 or NaN: default)."""
    if math.isnan(radius_m):
        return 0.0
    if not (math.isfinite(radius_m) and abs(radius_m) <= MAX_LOITER_RADIUS_M):
        return Denied(f"loiter radius {radius_m} m must be within ±{MAX_LOITER_RADIUS_M:g} m")
    return radius_m


def do_reposition(
    p1: float, x: float, y: float, z: float, frame: int, is_int: bool, t: VehicleTelemetry
) -> Outcome:
    """MAV_CMD_DO_REPOSITION: p1 ground speed (< 0 default), x/y lat/lon, z altitude.

    NaN altitude (and NaN or INT32_MAX lat/lon) mean "unchanged": PX4-style
    pause sends all NaN.  Over COMMAND_LONG there is no frame; z is MSL there
    (as PX4 and QGroundControl use it).
    """
    if is_int:
        given = not (x == INT32_MAX or y == INT32_MAX or (x == 0 and y == 0))
    else:
        given = math.isfinite(x) and math.isfinite(y) and not (x == 0.0 and y == 0.0)
    if math.isnan(z):
        altitude: float | Denied | None = None
    else:
        altitude = altitude_msl(z, frame, t)
    airspeed: float | Denied | None = None
    if math.isfinite(p1) and p1 > 0.0:
        airspeed = groundspeed_to_airspeed(p1, t)
    elif math.isinf(p1):
        airspeed = Denied(f"ground speed {p1} is not finite")
    notes = _horizontal_note(given) + _groundspeed_note(airspeed is not None, p1, airspeed)
    return _pack(altitude, airspeed, notes)


def _rate_note(rate: float) -> tuple[str, ...]:
    if math.isfinite(rate) and rate > 0.0:
        return ("rate ignored: the reference shaper sets it",)
    return ()


def guided_change_speed(p1: float, p2: float, p3: float, t: VehicleTelemetry) -> Outcome:
    """MAV_CMD_GUIDED_CHANGE_SPEED: p1 speed type, p2 target; the rate (p3) is the shaper's."""
    if not math.isfinite(p2) or p2 <= 0.0:
        return Denied(f"target speed {p2} m/s must be a finite number > 0")
    airspeed = _speed(p1, p2, t)
    notes = _groundspeed_note(p1 == SPEED_TYPE_GROUNDSPEED, p2, airspeed)
    return _pack(None, airspeed, notes + _rate_note(p3))


def guided_change_altitude(p3: float, z: float, frame: int, t: VehicleTelemetry) -> Outcome:
    """MAV_CMD_GUIDED_CHANGE_ALTITUDE: p7/z target altitude in ``frame``; rate (p3) ignored."""
    return _pack(altitude_msl(z, frame, t), None, _rate_note(p3))


def position_target_global(
    frame: int, type_mask: int, lat_int: int, lon_int: int, alt: float, t: VehicleTelemetry
) -> Outcome:
    """SET_POSITION_TARGET_GLOBAL_INT: only the altitude is used."""
    if type_mask & _IGNORE_Z:
        return Denied("position target without altitude: only altitude is used")
    given = (type_mask & (_IGNORE_X | _IGNORE_Y)) != (_IGNORE_X | _IGNORE_Y)
    given = given and not (lat_int == 0 and lon_int == 0)
    return _pack(altitude_msl(alt, frame, t), None, _horizontal_note(given))


def position_target_local(
    frame: int, type_mask: int, x: float, y: float, z: float, t: VehicleTelemetry
) -> Outcome:
    """SET_POSITION_TARGET_LOCAL_NED: only z is used (down, metres).

    QGroundControl's ArduPilot "change altitude" sends LOCAL_OFFSET_NED with
    x = y = 0 and z = −(altitude change).
    """
    if type_mask & _IGNORE_Z:
        return Denied("position target without z: only altitude is used")
    if not math.isfinite(z):
        return Denied(f"z {z} is not a finite number")
    if frame in (FRAME_LOCAL_NED, FRAME_BODY_NED):
        altitude: float | Denied = t.home_alt_msl_m - z
    elif frame in (FRAME_LOCAL_OFFSET_NED, FRAME_BODY_OFFSET_NED):
        altitude = t.alt_msl_m - z
    else:
        altitude = Denied(f"local frame {frame} not supported (use 1, 7, 8 or 9)")
    horizontal = (type_mask & (_IGNORE_X | _IGNORE_Y)) != (_IGNORE_X | _IGNORE_Y)
    given = horizontal and (x != 0.0 or y != 0.0)
    velocity = (type_mask & (_IGNORE_VX | _IGNORE_VY)) != (_IGNORE_VX | _IGNORE_VY)
    notes = _horizontal_note(given or velocity)
    return _pack(altitude, None, notes)


def guided_mission_item(frame: int, x: float, y: float, z: float, t: VehicleTelemetry) -> Outcome:
    """MISSION_ITEM(_INT) with current = 2 (go to) or 3 (change altitude, MAVProxy ``changealt``).

    Here only the altitude is used: the bridge sends a go-to with a position
    (x, y not both 0) to the vehicle instead.
    """
    return _pack(altitude_msl(z, frame, t), None)
