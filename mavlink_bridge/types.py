"""The plain data the bridge and the runner exchange (SI units, radians).

The bridge knows nothing of JSBSim or of the control law.  Each control tick
the runner hands it one :class:`VehicleTelemetry`; in the other direction the
bridge calls the small :class:`Vehicle` protocol that the runner implements
(setpoints, parameters, arming, mode, missions and navigation).  Nothing here
imports pymavlink, so the runner can build these objects without it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any, Literal, Protocol

#: Flight modes the bridge can report and request.  GUIDED: flying to (and
#: loitering at) the point a ground station sent, holding its altitude/airspeed
#: setpoints; AUTO: flying the mission; LOITER: circling where it was; RTL:
#: returning to home and loitering over it.
MODES: tuple[str, ...] = ("GUIDED", "AUTO", "LOITER", "RTL")

#: The kinds of mission item the vehicle flies (the names of the autopilot's NavItem kinds).
MISSION_KINDS: tuple[str, ...] = (
    "waypoint", "loiter_unlim", "loiter_turns", "loiter_time", "loiter_to_alt", "rtl",
    "change_speed", "jump", "takeoff",
)

#: MAVLink limits that the runner's names must respect.
PARAM_NAME_MAX = 16
NAMED_VALUE_NAME_MAX = 10


class Severity(IntEnum):
    """STATUSTEXT severity (the values of MAVLink's MAV_SEVERITY)."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


#: The sensors a vehicle may report failed (VehicleTelemetry.failed_sensors).
SENSOR_NAMES = ("gps", "airspeed", "baro", "gyro", "accel")


@dataclass(frozen=True, slots=True)
class SimTruth:
    """The simulator's true state, streamed as SIM_STATE (as ArduPilot SITL streams its own)
    so that a ground-side test can score the vehicle's estimate against it; SI, radians, MSL.
    """

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    p_radps: float
    q_radps: float
    r_radps: float
    acc_x_mps2: float  # specific force, body axes
    acc_y_mps2: float
    acc_z_mps2: float
    lat_rad: float
    lon_rad: float
    alt_msl_m: float
    vn_mps: float
    ve_mps: float
    vd_mps: float


@dataclass(slots=True)
class VehicleTelemetry:
    """What the vehicle reports at one tick; SI units, radians, MSL altitudes.

    The bridge converts these to MAVLink's scaled integers.  Every MAVLink
    timestamp the bridge sends is derived from ``time_s``.  Slotted but not
    frozen (one is built every bridge tick; a frozen dataclass of this size
    costs about 3 µs more to build): treat it as immutable, make a new one
    with ``dataclasses.replace``.
    """

    time_s: float  # simulated time since boot
    lat_rad: float  # geodetic latitude
    lon_rad: float  # longitude
    alt_msl_m: float  # altitude above mean sea level
    home_lat_rad: float
    home_lon_rad: float
    home_alt_msl_m: float  # home altitude, the datum of "relative" frames
    roll_rad: float
    pitch_rad: float
    yaw_rad: float  # true heading, 0 = north, positive clockwise seen from above
    p_radps: float  # body roll rate
    q_radps: float  # body pitch rate
    r_radps: float  # body yaw rate
    airspeed_mps: float  # true airspeed
    vn_mps: float  # ground velocity north
    ve_mps: float  # ground velocity east
    vd_mps: float  # ground velocity down
    throttle: float  # engine throttle position δT in [0, 1]
    alt_setpoint_msl_m: float  # the setpoint being held (not the shaped reference)
    airspeed_setpoint_mps: float
    elevator_rad: float  # commanded surfaces, for SERVO_OUTPUT_RAW
    aileron_rad: float
    rudder_rad: float
    throttle_cmd: float  # commanded throttle δt in [0, 1]
    #: The wind the vehicle knows (towards north/east, m/s); None = unknown, in
    #: which case ground-speed requests are refused rather than guessed.
    wind_n_mps: float | None = None
    wind_e_mps: float | None = None
    roll_setpoint_rad: float = 0.0  # the lateral hold's roll target (wings level = 0)
    heading_setpoint_rad: float | None = None  # None: no heading target (wings level)
    #: Extra values streamed as NAMED_VALUE_FLOAT (observer estimates, sliding
    #: variables), names of at most 10 characters.
    named_values: Mapping[str, float] = field(default_factory=dict)
    armed: bool = True
    mode: str = "GUIDED"  # one of MODES
    healthy: bool = True  # False: controller/estimator guard flags raised
    in_air: bool = True
    #: Index of the active item in the mission handed to ``load_mission`` (−1: none).
    mission_current: int = -1
    #: Items (indices as ``mission_current``) reached since the previous telemetry, in order.
    mission_reached: tuple[int, ...] = ()
    #: The mission was flown to its end (and not restarted since).
    mission_complete: bool = False
    #: The simulator's truth (SIM_STATE); None: not sent.  The fields above are what the
    #: vehicle estimates.
    truth: SimTruth | None = None
    #: Sensors the vehicle knows to have failed, of :data:`SENSOR_NAMES` ("gps": no fix;
    #: "airspeed": the pitot declared failed): unhealthy in SYS_STATUS, and GPS_RAW_INT
    #: without a fix for the GPS.
    failed_sensors: tuple[str, ...] = ()
    #: The geofence (FENCE_STATUS, SYS_STATUS's geofence bits); None: the vehicle has none.
    fence: FenceStatus | None = None
    #: The estimate's horizontal position uncertainty, 1 σ per axis (m; ESTIMATOR_STATUS),
    #: and the GPS receiver's (GPS_RAW_INT h_acc); None: unknown (ideal sensors: exact).
    position_accuracy_m: float | None = None
    gps_accuracy_m: float | None = None
    #: The position is dead-reckoned (no GPS fix): ESTIMATOR_STATUS without POS_HORIZ_ABS.
    dead_reckoning: bool = False
    #: The battery (BATTERY_STATUS, SYS_STATUS); None: the vehicle has none modelled.
    battery: BatteryStatus | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time_s) and self.time_s >= 0.0):
            raise ValueError(f"time_s must be a finite number >= 0, got {self.time_s!r}")
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        bad = sorted(set(self.failed_sensors) - set(SENSOR_NAMES))
        if bad:
            raise ValueError(f"failed_sensors {bad}: known {SENSOR_NAMES}")
        for name in self.named_values:
            if not (0 < len(name) <= NAMED_VALUE_NAME_MAX and name.isascii()):
                raise ValueError(
                    f"named_values key {name!r} must be 1..{NAMED_VALUE_NAME_MAX} ASCII characters"
                )

    @property
    def groundspeed_mps(self) -> float:
        """Horizontal ground speed."""
        return math.hypot(self.vn_mps, self.ve_mps)

    @property
    def climb_mps(self) -> float:
        """Rate of climb (positive up)."""
        return -self.vd_mps


@dataclass(frozen=True, slots=True)
class SetpointRequest:
    """A ground station's request for new setpoints; None = leave unchanged.

    The vehicle treats a request atomically: it accepts all of it or none.
    Ground-speed requests arrive here already converted to airspeed (the
    bridge does that with the telemetry's wind and track, see docs/mavlink.md).
    """

    altitude_msl_m: float | None = None
    airspeed_mps: float | None = None
    source: str = ""  # what asked, for logs: "DO_CHANGE_ALTITUDE from 255/190"

    def __post_init__(self) -> None:
        if self.altitude_msl_m is None and self.airspeed_mps is None:
            raise ValueError("SetpointRequest needs altitude_msl_m or airspeed_mps")
        for name in ("altitude_msl_m", "airspeed_mps"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")


#: MAVLink's FAILURE_UNIT values by the names a vehicle is asked in (FailureRequest.unit).
FAILURE_UNITS = {0: "gyro", 1: "accel", 2: "mag", 3: "baro", 4: "gps", 5: "optical_flow",
                 6: "vio", 7: "distance_sensor", 8: "airspeed", 100: "battery", 101: "motor",
                 102: "servo", 103: "avoidance", 104: "rc_signal", 105: "mavlink_signal"}
#: MAVLink's FAILURE_TYPE values by name (FailureRequest.type).
FAILURE_TYPES = {0: "ok", 1: "off", 2: "stuck", 3: "garbage", 4: "wrong", 5: "slow",
                 6: "delayed", 7: "intermittent"}


@dataclass(frozen=True, slots=True)
class FailureRequest:
    """A ground station's MAV_CMD_INJECT_FAILURE: ``unit`` of :data:`FAILURE_UNITS`'s names,
    ``type`` of :data:`FAILURE_TYPES`' ('ok' ends the unit's failures), ``instance`` (0:
    all), ``value`` (param4, where the failure has one; 0: the vehicle's default)."""

    unit: str
    type: str
    instance: int = 0
    value: float = 0.0
    source: str = ""  # what asked, for logs: "INJECT_FAILURE from 255/190"


@dataclass(frozen=True, slots=True)
class Result:
    """The vehicle's answer to a request; ``reason`` says why when refused.

    For a refused mission, ``item`` is the index of the offending item (−1: the
    mission as a whole) and ``field`` the offending field ("lat", "lon", "alt",
    "param1".."param4", or "" when not one field), so that the MISSION_ACK can
    name it.
    """

    accepted: bool
    reason: str = ""
    item: int = -1
    field: str = ""
    #: Refused because the vehicle does not do what was asked at all (MAV_RESULT_UNSUPPORTED),
    #: rather than not now or not with these values (MAV_RESULT_DENIED).
    unsupported: bool = False


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One mission item as the bridge hands it to the vehicle (SI units, radians, MSL).

    The bridge has converted the MAVLink frame and scaling; the vehicle
    converts the position to its own frame and validates the rest.  ``kind``
    is one of :data:`MISSION_KINDS`.  lat/lon None: where the vehicle is when
    the item starts (loiters given at 0, 0); alt None: keep the altitude
    target.  A change_speed holds ``speed_mps`` (an airspeed) or ``ground_speed_mps``.
    ``radius_m`` > 0 clockwise, < 0 counter-clockwise, 0 the
    vehicle's default; ``acceptance_m`` 0 the default; ``pass_by_m`` 0 through
    the point.  ``jump_to`` is an index into the list handed to
    ``load_mission``; ``repeat`` −1 forever.
    """

    kind: str
    lat_rad: float | None = None
    lon_rad: float | None = None
    alt_msl_m: float | None = None
    acceptance_m: float = 0.0
    pass_by_m: float = 0.0
    radius_m: float = 0.0
    turns: float = 0.0
    time_s: float = 0.0
    speed_mps: float | None = None
    #: change_speed given as a ground speed (MAV_CMD_DO_CHANGE_SPEED speed type 1, as MAVSDK
    #: sends): the vehicle turns it into an airspeed when the item is reached.
    ground_speed_mps: float | None = None
    jump_to: int = -1
    repeat: int = 0
    #: change_speed back to the vehicle's default: "airspeed" (its cruise) or "ground_speed"
    #: (no minimum ground speed); "": none (MAV_CMD_DO_CHANGE_SPEED's speed −2).
    reset: str = ""
    #: What a change_speed asks that the vehicle does not fly (a climb or descent speed, a
    #: throttle), in words: announced when the item is reached, the rest flown.
    unflown: str = ""

    def __post_init__(self) -> None:
        if self.kind not in MISSION_KINDS:
            raise ValueError(f"mission item kind must be one of {MISSION_KINDS}, got {self.kind!r}")
        if (self.lat_rad is None) != (self.lon_rad is None):
            raise ValueError("lat_rad and lon_rad go together: give both or neither")


#: DO_CHANGE_SPEED's speed types (param1).
SPEED_TYPES = {0.0: "airspeed", 1.0: "ground speed", 2.0: "climb speed", 3.0: "descent speed"}


def change_speed_fields(kind: float, speed: float,
                        throttle: float) -> dict[str, Any] | tuple[str, str]:
    """MissionItem fields of a DO_CHANGE_SPEED, or (the parameter, why) it is refused.

    param1 the speed type (0 airspeed, 1 ground speed, 2 climb, 3 descent), param2 the speed
    (m/s; −1 no change, −2 the default), param3 the throttle (%; −1, −2 or 0 no change).
    Every item a ground tool builds is accepted, as ArduPlane takes them: an airspeed or a
    minimum ground speed is flown, the default restored; what is not flown here — a climb or
    descent speed, a throttle — is named in ``unflown`` and announced when the item is
    reached.  Refused: a speed type, speed or throttle that MAVLink does not define."""
    if kind not in SPEED_TYPES:
        return "param1", f"speed type (param1) {kind:g} is not 0, 1, 2 or 3"
    if not (math.isnan(speed) or speed > 0.0 or speed in (-1.0, -2.0)):
        return "param2", (f"{SPEED_TYPES[kind]} (param2) {speed:g} must be > 0, -1 (no "
                          "change) or -2 (the default)")
    if not (math.isnan(throttle) or -2.0 <= throttle <= 100.0):
        return "param3", f"throttle (param3) {throttle:g} must be in [0, 100] %, -1 or -2"
    what = SPEED_TYPES[kind]
    flown = kind in (0.0, 1.0)
    out: dict[str, Any] = {}
    unflown: list[str] = []
    if speed > 0.0:
        if flown:
            out["speed_mps" if kind == 0.0 else "ground_speed_mps"] = speed
        else:
            unflown.append(f"{what} {speed:g} m/s")
    elif speed == -2.0:
        if flown:
            out["reset"] = "airspeed" if kind == 0.0 else "ground_speed"
        else:
            unflown.append(f"{what} reset")
    if throttle > 0.0:
        unflown.append(f"throttle {throttle:g} %")
    if not out and not unflown:
        unflown.append(f"no change ({what} {speed:g})")
    if unflown:
        out["unflown"] = ", ".join(unflown)
    return out


@dataclass(frozen=True, slots=True)
class ParamInfo:
    """One tunable parameter as MAVLink shows it (name of at most 16 characters)."""

    name: str
    value: float
    is_int: bool = False
    doc: str = ""  # one line: meaning, unit and allowed range


class Vehicle(Protocol):
    """What the bridge asks of the runner.  Every call returns at once."""

    def request_setpoint(self, request: SetpointRequest) -> Result:
        """Validate against the flight envelope; if accepted, feed the reference shaper."""
        ...

    def params(self) -> Sequence[ParamInfo]:
        """All parameters, in a stable order (the order is the MAVLink parameter index)."""
        ...

    def set_param(self, name: str, value: float) -> Result:
        """Validate and apply (from the next tick); when refused the old value stays."""
        ...

    def set_armed(self, armed: bool) -> Result:
        """Arm or disarm."""
        ...

    def set_mode(self, mode: str) -> Result:
        """Switch to one of :data:`MODES` (AUTO resumes the mission at its current item)."""
        ...


    def load_mission(self, items: Sequence[MissionItem]) -> Result:
        """Replace the mission (not started: the mode is kept); when refused the old one stays."""
        ...

    def clear_mission(self) -> Result:
        """Forget the mission (in AUTO the vehicle loiters where it is)."""
        ...

    def set_current(self, index: int) -> Result:
        """Make item ``index`` the active one (flown at once in AUTO)."""
        ...

    def start_mission(self, first: int = 0) -> Result:
        """Switch to AUTO and fly the mission from item ``first``."""
        ...

    def pause(self) -> Result:
        """Loiter where it is (the mode is kept); ``resume`` carries on."""
        ...

    def resume(self) -> Result:
        """Carry on after ``pause``."""
        ...

    def goto(self, lat_rad: float, lon_rad: float, alt_msl_m: float | None,
             radius_m: float = 0.0) -> Result:
        """GUIDED: fly to the point and loiter there (alt None: keep the altitude target)."""
        ...

    def loiter_here(self, radius_m: float = 0.0) -> Result:
        """LOITER about the present position."""
        ...

    def return_to_launch(self) -> Result:
        """RTL: fly home and loiter over it."""
        ...


@dataclass(frozen=True, slots=True)
class FenceZoneData:
    """One geofence zone as a ground station uploaded it: a polygon's vertices
    (``vertices_rad``: (lat, lon) pairs) or a circle (its centre as the one vertex,
    ``radius_m``), kept inside (``inclusion``) or outside."""

    kind: Literal["polygon", "circle"]
    inclusion: bool
    vertices_rad: tuple[tuple[float, float], ...]
    radius_m: float = 0.0


@dataclass(frozen=True, slots=True)
class RallyPointData:
    """One rally point as uploaded: latitude, longitude (rad), altitude (m MSL)."""

    lat_rad: float
    lon_rad: float
    alt_msl_m: float


@dataclass(frozen=True, slots=True)
class FenceStatus:
    """The geofence as FENCE_STATUS and SYS_STATUS report it: whether it is enabled, breached
    now, how many breaches so far, the last one's MAVLink FENCE_BREACH type and its time
    (s of simulated time; 0: none yet), and what the vehicle did (FENCE_MITIGATE)."""

    enabled: bool
    breached: bool
    breach_count: int = 0
    breach_type: int = 0
    breach_time_s: float = 0.0
    mitigation: int = 0


@dataclass(frozen=True, slots=True)
class BatteryStatus:
    """The battery as BATTERY_STATUS and SYS_STATUS report it: the terminal voltage (V), its
    cells in series, the current (A), the charge and energy used (mAh, J), what is left of
    the capacity (0 … 1), and the monitor's failsafe level (0 ok, 1 low, 2 critical)."""

    voltage_v: float
    cells: int
    current_a: float
    consumed_mah: float
    energy_j: float
    remaining: float
    level: int = 0


class FenceVehicle(Protocol):
    """What a vehicle with a geofence and rally points adds to :class:`Vehicle` (optional: the
    bridge refuses fence and rally uploads as UNSUPPORTED to a vehicle without it)."""

    def load_fence(self, zones: Sequence[FenceZoneData],
                   return_point_rad: tuple[float, float] | None) -> Result:
        """Replace the fence's zones and return point; when refused the old ones stay."""
        ...

    def load_rally(self, points: Sequence[RallyPointData]) -> Result:
        """Replace the rally points; when refused the old ones stay."""
        ...

    def enable_fence(self, on: bool) -> Result:
        """Check the fence from now on, or stop (MAV_CMD_DO_FENCE_ENABLE; FENCE_ENABLE)."""
        ...


class FailureVehicle(Protocol):
    """What a vehicle that takes MAV_CMD_INJECT_FAILURE adds to :class:`Vehicle` (optional:
    the bridge answers UNSUPPORTED to a vehicle without it)."""

    def inject_failure(self, request: FailureRequest) -> Result:
        """Fail a unit from now on (or end its failures: type 'ok')."""
        ...


@dataclass(slots=True)
class BridgeCounters:
    """What the bridge has seen and done since it started (a snapshot when read)."""

    datagrams_received: int = 0
    bad_datagrams: int = 0  # held anything but whole, valid packets of known messages
    packets_received: int = 0  # valid packets decoded
    crc_errors: int = 0
    truncated_frames: int = 0
    junk_bytes: int = 0  # bytes skipped while looking for a packet start
    unknown_messages: int = 0  # structurally fine, message id not in the dialect
    not_for_us: int = 0  # addressed to another system or component
    unsigned_refused: int = 0  # signing on: unsigned message that needs a signature
    bad_signature: int = 0  # signing on: wrong signature or replayed timestamp
    datagrams_over_budget: int = 0  # cut short by the packet budget (the rest is dropped)
    ticks_over_budget: int = 0  # ticks that left datagrams waiting in the socket
    handler_errors: int = 0  # bugs or vehicle exceptions caught while handling a message
    commands_received: int = 0
    acks_sent: int = 0
    setpoints_accepted: int = 0
    setpoints_denied: int = 0
    params_set: int = 0
    params_refused: int = 0
    statustexts_sent: int = 0
    statustexts_dropped: int = 0  # queue full
    failsafes: int = 0  # link-loss failsafes triggered (no GCS HEARTBEAT for FS_LONG_TIMEOUT)
    packets_sent: int = 0  # datagrams sent (one may hold several streamed packets)
    send_errors: int = 0
