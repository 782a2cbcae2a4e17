"""VehicleTelemetry → MAVLink telemetry messages, and their stream rates.

Every timestamp comes from ``telemetry.time_s`` (simulated time since boot);
UNIX times are that plus a fixed epoch.  Scaled integers are rounded and
clamped to their field's range; a non-finite value becomes the field's
"unknown" marker where MAVLink has one, so a diverging estimate can never make
packing fail.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from mavlink_bridge.types import BridgeCounters, SimTruth, VehicleTelemetry

M = mavlink

# Message ids the bridge streams, with their default rates (Hz).
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 5.0,
    M.MAVLINK_MSG_ID_ALTITUDE: 5.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.2,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 5.0,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 5.0,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 5.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,  # built by the bridge (it knows the seq numbering)
    M.MAVLINK_MSG_ID_SIM_STATE: 10.0,  # when the vehicle gives its truth (VehicleTelemetry.truth)
    M.MAVLINK_MSG_ID_FENCE_STATUS: 1.0,  # while the vehicle's fence is enabled
    M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 1.0,  # when the vehicle knows its position's accuracy
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,  # when the vehicle has a battery
}

# REQUEST_DATA_STREAM groups (MAV_DATA_STREAM), following ArduPilot's grouping.
DATA_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (
        M.MAVLINK_MSG_ID_SYS_STATUS,
        M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
        M.MAVLINK_MSG_ID_MISSION_CURRENT,
        M.MAVLINK_MSG_ID_FENCE_STATUS,
        M.MAVLINK_MSG_ID_BATTERY_STATUS,
    ),
    M.MAV_DATA_STREAM_RC_CHANNELS: (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,),
    M.MAV_DATA_STREAM_RAW_SENSORS: (M.MAVLINK_MSG_ID_GPS_RAW_INT,),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_SIM_STATE),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD, M.MAVLINK_MSG_ID_ALTITUDE),
    M.MAV_DATA_STREAM_EXTRA3: (
        M.MAVLINK_MSG_ID_SYSTEM_TIME,
        M.MAVLINK_MSG_ID_HOME_POSITION,
        M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT,
        M.MAVLINK_MSG_ID_ESTIMATOR_STATUS,
    ),
}
DATA_STREAM_GROUPS[M.MAV_DATA_STREAM_ALL] = tuple(
    sorted({i for ids in DATA_STREAM_GROUPS.values() for i in ids})
)

#: SYS_STATUS sensors the simulated vehicle has (all of them simulated).
SENSORS_PRESENT = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_AHRS
)
#: Health bits cleared when the vehicle reports itself unhealthy (guard flags raised).
CONTROL_SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
)

#: AUTOPILOT_VERSION capability bits: only what the bridge really implements.
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
)

#: ArduPlane's custom_mode numbers (``Mode::Number`` in ArduPlane/mode.h) for our modes: the
#: HEARTBEAT says MAV_AUTOPILOT_ARDUPILOTMEGA so that QGroundControl, MAVProxy and MAVSDK name
#: and set the modes as they do for ArduPlane (see docs/mavlink.md).
PLANE_MODES: dict[str, int] = {"AUTO": 10, "RTL": 11, "LOITER": 12, "GUIDED": 15}
#: base_mode as ArduPlane sets it for these modes (GCS_MAVLINK_Plane::base_mode: GUIDED and
#: STABILIZE, never AUTO_ENABLED), plus CUSTOM_MODE_ENABLED.
MODE_FLAGS: dict[str, int] = {
    mode: M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    | M.MAV_MODE_FLAG_GUIDED_ENABLED
    for mode in PLANE_MODES
}

_UINT16_MAX = 65535


#: MAVLink's int32 range.
_I32 = (-(2**31), 2**31 - 1)


def scaled(value: float, scale: float, lo: int, hi: int, unknown: int) -> int:
    """round(value·scale) clamped to [lo, hi]; ``unknown`` for NaN or ±inf."""
    if not math.isfinite(value):
        return unknown
    return max(lo, min(hi, round(value * scale)))


def _wrap_pi(angle_rad: float) -> float:
    return (
        math.atan2(math.sin(angle_rad), math.cos(angle_rad))
        if math.isfinite(angle_rad)
        else angle_rad
    )


def _whole_degrees(angle_rad: float, per_degree: int, unknown: int) -> int:
    """Heading in [0, 360) degrees × ``per_degree``, rounded; ``unknown`` if not finite."""
    if not math.isfinite(angle_rad):
        return unknown
    return round(math.degrees(angle_rad) * per_degree) % (360 * per_degree)


def pwm(value: float, limit: float) -> int:
    """Servo PWM (µs): −limit..+limit → 1000..2000, centre 1500."""
    return scaled(1500.0 + 500.0 * value / limit, 1.0, 1000, 2000, 1500)


@dataclass(frozen=True, slots=True)
class TelemetryContext:
    """What the encoders need besides the telemetry."""

    epoch_unix_s: float  # UNIX time at simulated time 0
    surface_limit_rad: float  # surface deflection mapped to 1000/2000 µs
    software_version: tuple[int, int, int]
    uid: int


def _boot_ms(t: VehicleTelemetry) -> int:
    return scaled(t.time_s, 1000.0, 0, 2**63, 0) & 0xFFFFFFFF


def _usec(t: VehicleTelemetry) -> int:
    return scaled(t.time_s, 1e6, 0, 2**63, 0)


def heartbeat(t: VehicleTelemetry, ctx: TelemetryContext, c: BridgeCounters) -> Any:
    base = MODE_FLAGS[t.mode] | (M.MAV_MODE_FLAG_SAFETY_ARMED if t.armed else 0)
    if not t.healthy:
        status = M.MAV_STATE_CRITICAL
    elif t.armed:
        status = M.MAV_STATE_ACTIVE
    else:
        status = M.MAV_STATE_STANDBY
    return M.MAVLink_heartbeat_message(
        M.MAV_TYPE_FIXED_WING, M.MAV_AUTOPILOT_ARDUPILOTMEGA, base, PLANE_MODES[t.mode], status, 3
    )


#: SYS_STATUS's bit of each of VehicleTelemetry.failed_sensors' names.
_SENSOR_BIT = {"gps": M.MAV_SYS_STATUS_SENSOR_GPS,
               "airspeed": M.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE,
               "baro": M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
               "gyro": M.MAV_SYS_STATUS_SENSOR_3D_GYRO, "accel": M.MAV_SYS_STATUS_SENSOR_3D_ACCEL}


#: ESTIMATOR_STATUS flags of an estimate with everything (attitude, velocities, positions).
_ESTIMATOR_ALL = (M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_VELOCITY_HORIZ | M.ESTIMATOR_VELOCITY_VERT
                  | M.ESTIMATOR_POS_HORIZ_REL | M.ESTIMATOR_POS_HORIZ_ABS
                  | M.ESTIMATOR_POS_VERT_ABS | M.ESTIMATOR_PRED_POS_HORIZ_REL
                  | M.ESTIMATOR_PRED_POS_HORIZ_ABS)


def estimator_status(t: VehicleTelemetry) -> Any:
    """ESTIMATOR_STATUS: the horizontal position's accuracy (1 σ, m), and the flags of what
    is estimated — while dead-reckoning, no absolute horizontal position (POS_HORIZ_ABS
    cleared: the predicted one is kept).  The innovation ratios are not computed (0)."""
    flags = _ESTIMATOR_ALL & ~M.ESTIMATOR_POS_HORIZ_ABS if t.dead_reckoning else _ESTIMATOR_ALL
    acc = t.position_accuracy_m
    return M.MAVLink_estimator_status_message(
        _usec(t), flags, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0 if acc is None else acc, 0.0)


def gps_raw_int(t: VehicleTelemetry, ctx: TelemetryContext, c: BridgeCounters) -> Any:
    """GPS_RAW_INT: a 3D fix at the vehicle's position and ground velocity, with the
    receiver's horizontal accuracy (h_acc, when known), or none (fix type NO_FIX, no
    satellites) when the GPS has failed."""
    fix = "gps" not in t.failed_sensors
    h_acc = (scaled(t.gps_accuracy_m, 1000.0, 0, 2**32 - 1, 0)
             if fix and t.gps_accuracy_m is not None else 0)
    cog = math.degrees(math.atan2(t.ve_mps, t.vn_mps)) % 360.0
    return M.MAVLink_gps_raw_int_message(
        _usec(t), M.GPS_FIX_TYPE_3D_FIX if fix else M.GPS_FIX_TYPE_NO_FIX,
        scaled(math.degrees(t.lat_rad), 1e7, *_I32, 0) if fix else 0,
        scaled(math.degrees(t.lon_rad), 1e7, *_I32, 0) if fix else 0,
        scaled(t.alt_msl_m, 1000.0, *_I32, 0) if fix else 0, _UINT16_MAX, _UINT16_MAX,
        scaled(t.groundspeed_mps, 100.0, 0, _UINT16_MAX - 1, _UINT16_MAX) if fix
        else _UINT16_MAX, scaled(cog, 100.0, 0, 35999, _UINT16_MAX) if fix else _UINT16_MAX,
        10 if fix else 0, 0, h_acc)


def fence_status(t: VehicleTelemetry) -> Any:
    """FENCE_STATUS of the vehicle's fence (breached now, breaches so far, the last one's
    type and time since boot in ms, what was done)."""
    f = t.fence
    assert f is not None
    return M.MAVLink_fence_status_message(
        1 if f.breached else 0, min(f.breach_count, _UINT16_MAX), f.breach_type,
        scaled(f.breach_time_s, 1000.0, 0, 2**32 - 1, 0), f.mitigation)


def sys_status(t: VehicleTelemetry, ctx: TelemetryContext, c: BridgeCounters) -> Any:
    present = SENSORS_PRESENT
    enabled = (
        SENSORS_PRESENT if t.armed else SENSORS_PRESENT & ~M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    )
    health = SENSORS_PRESENT if t.healthy else SENSORS_PRESENT & ~CONTROL_SENSORS
    for name in t.failed_sensors:
        health &= ~_SENSOR_BIT[name]
    # The geofence: present and enabled as the vehicle's is; healthy unless breached now
    # (with no fence, good, as ArduPilot reports it: MAVProxy announces "fence breach"
    # otherwise).
    fence = t.fence
    if fence is not None:
        present |= M.MAV_SYS_STATUS_GEOFENCE
        if fence.enabled:
            enabled |= M.MAV_SYS_STATUS_GEOFENCE
    if fence is None or not (fence.enabled and fence.breached):
        health |= M.MAV_SYS_STATUS_GEOFENCE
    # The battery: present and enabled when modelled; healthy until its monitor is low.
    b = t.battery
    volt_mv, current_ca, remaining = _UINT16_MAX, -1, -1  # unknown: no battery modelled
    if b is not None:
        present |= M.MAV_SYS_STATUS_SENSOR_BATTERY
        enabled |= M.MAV_SYS_STATUS_SENSOR_BATTERY
        if b.level == 0:
            health |= M.MAV_SYS_STATUS_SENSOR_BATTERY
        volt_mv = scaled(b.voltage_v, 1000.0, 0, _UINT16_MAX - 1, _UINT16_MAX)
        current_ca = scaled(b.current_a, 100.0, 0, 32767, -1)
        remaining = scaled(b.remaining, 100.0, 0, 100, -1)
    errors = c.bad_datagrams + c.datagrams_over_budget
    drop = 0
    if c.datagrams_received:
        drop = min(10000, round(10000 * errors / c.datagrams_received))
    return M.MAVLink_sys_status_message(
        present,
        enabled,
        health,
        0,
        volt_mv,
        current_ca,
        remaining,
        drop,
        min(errors, _UINT16_MAX),
        0,
        0,
        0,
        0,
    )


#: BATTERY_STATUS charge states by the monitor's level (ok, low, critical).
_CHARGE_STATE = (M.MAV_BATTERY_CHARGE_STATE_OK, M.MAV_BATTERY_CHARGE_STATE_LOW,
                 M.MAV_BATTERY_CHARGE_STATE_CRITICAL)
_INT16_MAX = 32767


def battery_status(t: VehicleTelemetry) -> Any:
    """BATTERY_STATUS of the vehicle's battery (id 0, all functions, LiPo): each cell's
    voltage (the pack's shared evenly; up to 10 cells here, 4 more in the extension), the
    current, the charge and energy used, what is left, the charge state."""
    b = t.battery
    assert b is not None
    cell_mv = scaled(b.voltage_v / b.cells, 1000.0, 0, _UINT16_MAX - 1, _UINT16_MAX)
    cells = [cell_mv if i < b.cells else _UINT16_MAX for i in range(10)]
    ext = [cell_mv if 10 + i < b.cells else 0 for i in range(4)]  # 0: not a cell
    return M.MAVLink_battery_status_message(
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, _INT16_MAX, cells,
        scaled(b.current_a, 100.0, 0, 32767, -1), scaled(b.consumed_mah, 1.0, 0, 2**31 - 1, -1),
        scaled(b.energy_j, 0.01, 0, 2**31 - 1, -1), scaled(b.remaining, 100.0, 0, 100, -1),
        0, _CHARGE_STATE[min(max(b.level, 0), 2)], ext, 0, 0)


def system_time(t: VehicleTelemetry, ctx: TelemetryContext, c: BridgeCounters) -> Any:
    unix_us = scaled(ctx.epoch_unix_s + t.time_s, 1e6, 0, 2**63, 0)
    return M.MAVLink_system_time_message(unix_us, _boot_ms(t))


def attitude(t: VehicleTelemetry, ctx: TelemetryContext, c: BridgeCounters) -> Any:
    return M.MAVLink_attitude_message(
        _boot_ms(t), t.roll_rad, t.pitch_rad, _wrap_pi(t.yaw_rad), t.p_radps, t.q_radps, t.r_radps
    )


def global_position_int(t: VehicleTelemetry, ctx: TelemetryContext, c: BridgeCounters) -> Any:
    i16 = (-32767, 32767)
    return M.MAVLink_global_position_int_message(
        _boot_ms(t),
        scaled(math.degrees(t.lat_rad), 1e7, *_I32, 0),
        scaled(math.degrees(t.lon_rad), 1e7, *_I32, 0),
        scaled(t.alt_msl_m, 1000.0, *_I32, 0),
        scaled(t.alt_msl_m - t.home_alt_msl_m, 1000.0, *_I32, 0),
        scaled(t.vn_mps, 100.0, *i16, 0),
        scaled(t.ve_mps, 100.0, *i16, 0),
        scaled(t.vd_mps, 100.0, *i16, 0),
        _whole_degrees(t.yaw_rad, 100, _UINT16_MAX),
    )


def sim_state(truth: SimTruth) -> Any:
    """SIM_STATE of the simulator's truth: the attitude also as a quaternion (w, x, y, z;
    ZYX Euler angles), latitude and longitude in degrees (and in 1e-7 degrees), standard
    deviations 0 (it is the truth)."""
    cr, sr = math.cos(truth.roll_rad / 2), math.sin(truth.roll_rad / 2)
    cp, sp = math.cos(truth.pitch_rad / 2), math.sin(truth.pitch_rad / 2)
    cy, sy = math.cos(truth.yaw_rad / 2), math.sin(truth.yaw_rad / 2)
    lat_deg, lon_deg = math.degrees(truth.lat_rad), math.degrees(truth.lon_rad)
    return M.MAVLink_sim_state_message(
        cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy, truth.roll_rad, truth.pitch_rad, _wrap_pi(truth.yaw_rad),
        truth.acc_x_mps2, truth.acc_y_mps2, truth.acc_z_mps2, truth.p_radps, truth.q_radps,
        truth.r_radps, lat_deg, lon_deg, truth.alt_msl_m, 0.0, 0.0, truth.vn_mps, truth.ve_mps,
        truth.vd_mps, scaled(lat_deg, 1e7, *_I32, 0), scaled(lon_deg, 1e7, *_I32, 0))


def vfr_hud(t: VehicleTelemetry, ctx: TelemetryContext, c: BridgeCounters) -> Any:
    return M.MAVLink_vfr_hud_message(
        t.airspeed_mps,
        t.groundspeed_mps,
        _whole_degrees(t.yaw_rad, 1, 0),
        scaled(t.throttle, 100.0, 0, 100, 0),
        t.alt_msl_m,
        t.climb_mps,
    )


def altitude(t: VehicleTelemetry, ctx: TelemetryContext, c: BridgeCounters) -> Any:
    relative = t.alt_msl_m - t.home_alt_msl_m
    return M.MAVLink_altitude_message(
        _usec(t), t.alt_msl_m, t.alt_msl_m, relative, relative, math.nan, math.nan
    )


def home_position(t: VehicleTelemetry, ctx: TelemetryContext, c: BridgeCounters) -> Any:
    return M.MAVLink_home_position_message(
        scaled(math.degrees(t.home_lat_rad), 1e7, *_I32, 0),
        scaled(math.degrees(t.home_lon_rad), 1e7, *_I32, 0),
        scaled(t.home_alt_msl_m, 1000.0, *_I32, 0),
        0.0,
        0.0,
        0.0,  # home is the local origin
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        _usec(t),
    )


def extended_sys_state(t: VehicleTelemetry, ctx: TelemetryContext, c: BridgeCounters) -> Any:
    landed = M.MAV_LANDED_STATE_IN_AIR if t.in_air else M.MAV_LANDED_STATE_ON_GROUND
    return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, landed)


def nav_controller_output(t: VehicleTelemetry, ctx: TelemetryContext, c: BridgeCounters) -> Any:
    """Errors are setpoint − measurement (positive: climb / speed up needed), as ArduPlane."""
    target_rad = t.yaw_rad if t.heading_setpoint_rad is None else t.heading_setpoint_rad
    return M.MAVLink_nav_controller_output_message(
        math.degrees(t.roll_setpoint_rad),
        math.degrees(t.pitch_rad),  # the controller has no pitch target: report the attitude
        _whole_degrees(t.yaw_rad, 1, 0),
        _whole_degrees(target_rad, 1, 0),
        0,
        t.alt_setpoint_msl_m - t.alt_msl_m,
        t.airspeed_setpoint_mps - t.airspeed_mps,
        0.0,
    )


def servo_output_raw(t: VehicleTelemetry, ctx: TelemetryContext, c: BridgeCounters) -> Any:
    """Channels in ArduPilot's AETR order: 1 aileron, 2 elevator, 3 throttle, 4 rudder."""
    lim = ctx.surface_limit_rad
    return M.MAVLink_servo_output_raw_message(
        _usec(t) & 0xFFFFFFFF,
        0,
        pwm(t.aileron_rad, lim),
        pwm(t.elevator_rad, lim),
        scaled(1000.0 + 1000.0 * t.throttle_cmd, 1.0, 1000, 2000, 1000),
        pwm(t.rudder_rad, lim),
        0,
        0,
        0,
        0,
    )


def named_value_floats(t: VehicleTelemetry, ctx: TelemetryContext) -> list[Any]:
    ms = _boot_ms(t)
    return [
        M.MAVLink_named_value_float_message(ms, name.encode("ascii"), float(value))
        for name, value in t.named_values.items()
    ]


#: What a vehicle with a geofence and rally points (mavlink_bridge.FenceVehicle) adds.
FENCE_CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                      | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)


def autopilot_version(ctx: TelemetryContext, fence: bool = False) -> Any:
    """AUTOPILOT_VERSION: the capabilities (the fence and rally lists' with ``fence``), the
    software version, the uid."""
    major, minor, patch = ctx.software_version
    version = (major << 24) | (minor << 16) | (patch << 8) | M.FIRMWARE_VERSION_TYPE_DEV
    zeros = [0] * 8
    return M.MAVLink_autopilot_version_message(
        CAPABILITIES | (FENCE_CAPABILITIES if fence else 0), version, 0, 0, 0, zeros, zeros,
        zeros, 0, 0, ctx.uid
    )


#: The single-message encoders, by message id (NAMED_VALUE_FLOAT is separate: one per name).
Encoder = Callable[[VehicleTelemetry, TelemetryContext, BridgeCounters], Any]
ENCODERS: dict[int, Encoder] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
    M.MAVLINK_MSG_ID_ATTITUDE: attitude,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    M.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    M.MAVLINK_MSG_ID_ALTITUDE: altitude,
    M.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: nav_controller_output,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: servo_output_raw,
}


class StreamSchedule:
    """Which streamed messages are due, by simulated time.

    ``interval_s[msg_id]`` is None when the stream is off.  A message is sent
    at most once per tick, so a rate above the tick rate is capped by it.
    """

    def __init__(self) -> None:
        self.interval_s: dict[int, float | None] = {k: 1.0 / v for k, v in DEFAULT_RATES_HZ.items()}
        self._next_s: dict[int, float] = {}
        self._earliest_s = -math.inf  # no stream is due before this time

    def set_rate(self, msg_id: int, rate_hz: float | None) -> None:
        """Rate in Hz, None or 0 = off; the next send happens at once."""
        self.interval_s[msg_id] = 1.0 / rate_hz if rate_hz else None
        self._next_s.pop(msg_id, None)
        self._earliest_s = -math.inf

    def reset_default(self, msg_id: int) -> None:
        self.set_rate(msg_id, DEFAULT_RATES_HZ[msg_id])

    def restart(self) -> None:
        """Forget the timing (simulated time went backwards: a new run)."""
        self._next_s.clear()
        self._earliest_s = -math.inf

    def next_due_s(self) -> float:
        """Simulated time before which no stream is due (−inf: unknown, ask ``due``)."""
        return self._earliest_s

    def due(self, time_s: float) -> list[int]:
        """Message ids due at ``time_s``; advances their next due time."""
        if time_s < self._earliest_s:
            return []  # the common case at a 100 Hz bridge tick: nothing is due
        out = []
        earliest = math.inf
        for msg_id, interval in self.interval_s.items():
            if interval is None:
                continue
            nxt = self._next_s.get(msg_id)
            if nxt is None or time_s >= nxt:
                out.append(msg_id)
                # Keep the phase when on time; after a stall, restart from now.
                base = nxt if nxt is not None and time_s - nxt < interval else time_s
                nxt = self._next_s[msg_id] = base + interval
            earliest = min(earliest, nxt)
        self._earliest_s = earliest
        return out
