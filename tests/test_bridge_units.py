"""Unit tests of the bridge's pure parts: frames, conversions, framing, signing, encoding."""

from __future__ import annotations

import dataclasses
import hashlib
import math
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from mavlink_bridge import BridgeConfig, EndpointSpec, SetpointRequest, load_signing_key
from mavlink_bridge import setpoints as sp
from mavlink_bridge import telemetry as tm
from mavlink_bridge.bridge import _float32_decimal
from mavlink_bridge.transport import DatagramDecoder, SignatureChecker, signing_timestamp_now
from mavlink_bridge.types import BridgeCounters, VehicleTelemetry

HOME = 488.0


def telem(**kw: object) -> VehicleTelemetry:
    base: dict[str, object] = dict(
        time_s=12.5,
        lat_rad=math.radians(47.4),
        lon_rad=math.radians(8.5),
        alt_msl_m=HOME + 100,
        home_lat_rad=math.radians(47.39),
        home_lon_rad=math.radians(8.5),
        home_alt_msl_m=HOME,
        roll_rad=0.1,
        pitch_rad=0.05,
        yaw_rad=0.0,
        p_radps=0.0,
        q_radps=0.0,
        r_radps=0.0,
        airspeed_mps=20.0,
        vn_mps=20.0,
        ve_mps=0.0,
        vd_mps=-1.0,
        throttle=0.45,
        alt_setpoint_msl_m=HOME + 110,
        airspeed_setpoint_mps=22.0,
        elevator_rad=0.0,
        aileron_rad=0.0,
        rudder_rad=0.0,
        throttle_cmd=0.5,
        wind_n_mps=0.0,
        wind_e_mps=0.0,
    )
    base.update(kw)
    return VehicleTelemetry(**base)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- altitude frames


@pytest.mark.parametrize(
    ("frame", "expected"),
    [(0, 150.0), (5, 150.0), (3, HOME + 150.0), (6, HOME + 150.0)],
)
def test_global_frames(frame: int, expected: float) -> None:
    assert sp.altitude_msl(150.0, frame, telem()) == pytest.approx(expected)


@pytest.mark.parametrize("frame", [10, 11, 1, 7, 42])
def test_unsupported_altitude_frames_denied(frame: int) -> None:
    assert isinstance(sp.altitude_msl(150.0, frame, telem()), sp.Denied)


@pytest.mark.parametrize("alt", [math.nan, math.inf, -math.inf])
def test_non_finite_altitude_denied(alt: float) -> None:
    assert isinstance(sp.do_change_altitude(alt, 3, telem()), sp.Denied)


def test_mavproxy_changealt_is_relative_to_home() -> None:
    out = sp.do_change_altitude(120.0, 3.0, telem())
    assert isinstance(out, sp.Setpoints)
    assert out.altitude_msl_m == pytest.approx(HOME + 120.0)
    assert out.airspeed_mps is None


# --------------------------------------------------------------------------- speeds


@pytest.mark.parametrize(
    ("wind_n", "wind_e", "expected"),
    [
        (0.0, 0.0, 20.0),  # no wind: airspeed = ground speed
        (-5.0, 0.0, 25.0),  # flying north into a 5 m/s headwind
        (5.0, 0.0, 15.0),  # 5 m/s tailwind
        (0.0, 5.0, math.sqrt(20.0**2 + 5.0**2)),  # crosswind: crab, |air| = hypot
    ],
)
def test_groundspeed_to_airspeed_known_cases(wind_n: float, wind_e: float, expected: float) -> None:
    out = sp.groundspeed_to_airspeed(20.0, telem(wind_n_mps=wind_n, wind_e_mps=wind_e))
    assert out == pytest.approx(expected)


def test_groundspeed_conversion_closes_the_velocity_triangle() -> None:
    # Track 30° east of north, wind from an arbitrary direction: air + wind must give
    # the requested ground speed along the track (vector check, independent of the formula).
    track = math.radians(30.0)
    t = telem(
        vn_mps=18 * math.cos(track), ve_mps=18 * math.sin(track), wind_n_mps=3.0, wind_e_mps=-4.0
    )
    va = sp.groundspeed_to_airspeed(24.0, t)
    assert isinstance(va, float)
    # The air velocity's direction is free; find it from the law of cosines and check.
    wn, we = 3.0, -4.0
    best = min(
        (
            abs(math.hypot(va * math.cos(h) + wn, va * math.sin(h) + we) - 24.0)
            + abs(math.atan2(va * math.sin(h) + we, va * math.cos(h) + wn) - track),
            h,
        )
        for h in (math.radians(d / 10) for d in range(-1800, 1800))
    )
    assert best[0] < 0.02


def test_groundspeed_refused_when_wind_unknown() -> None:
    out = sp.do_change_speed(1, 20.0, -1, 0, telem(wind_n_mps=None, wind_e_mps=None))
    assert isinstance(out, sp.Denied)
    assert "wind" in out.reason


def test_do_change_speed_as_tools_send_it() -> None:
    t = telem(wind_n_mps=-4.0)
    mavproxy = sp.do_change_speed(0, 28.0, 0, 0, t)  # MAVProxy setspeed
    assert isinstance(mavproxy, sp.Setpoints) and mavproxy.airspeed_mps == 28.0
    mavsdk = sp.do_change_speed(1, 20.0, -1, 0, t)  # MAVSDK set_current_speed
    assert isinstance(mavsdk, sp.Setpoints) and mavsdk.airspeed_mps == pytest.approx(24.0)
    assert any("ground speed" in n for n in mavsdk.notes)
    assert sp.do_change_speed(0, -1.0, -1, 0, t) is sp.NO_CHANGE
    for bad in [
        (0, math.nan, 0, 0),
        (0, 28.0, 50.0, 0),
        (0, 28.0, 0, 1),
        (2, 3.0, 0, 0),
        (0, -2.0, 0, 0),
        (0, -5.0, 0, 0),
    ]:
        assert isinstance(sp.do_change_speed(*bad, t), sp.Denied), bad


# --------------------------------------------------------------------------- other setpoint forms


def test_do_reposition_forms() -> None:
    t = telem()
    assert sp.do_reposition(-1, math.nan, math.nan, math.nan, 0, False, t) is sp.NO_CHANGE
    px4 = sp.do_reposition(-1, math.nan, math.nan, HOME + 140, 0, False, t)  # QGC PX4 change alt
    assert isinstance(px4, sp.Setpoints) and px4.altitude_msl_m == HOME + 140 and not px4.notes
    mavsdk = sp.do_reposition(math.nan, 473977420, 85455940, HOME + 150, 5, True, t)
    assert isinstance(mavsdk, sp.Setpoints) and mavsdk.altitude_msl_m == HOME + 150
    assert any("horizontal" in n for n in mavsdk.notes)
    rel = sp.do_reposition(-1, sp.INT32_MAX, sp.INT32_MAX, 60.0, 6, True, t)
    assert isinstance(rel, sp.Setpoints) and rel.altitude_msl_m == HOME + 60 and not rel.notes
    fast = sp.do_reposition(25.0, math.nan, math.nan, math.nan, 0, False, t)
    assert isinstance(fast, sp.Setpoints) and fast.airspeed_mps == pytest.approx(25.0)


def test_position_targets() -> None:
    t = telem()
    qgc_apm = sp.position_target_local(7, 0xFFF8, 0.0, 0.0, -20.0, t)  # change altitude +20
    assert isinstance(qgc_apm, sp.Setpoints) and qgc_apm.altitude_msl_m == t.alt_msl_m + 20
    assert not qgc_apm.notes
    local = sp.position_target_local(1, 0xFF8, 5.0, 0.0, -100.0, t)
    assert isinstance(local, sp.Setpoints) and local.altitude_msl_m == HOME + 100
    assert local.notes  # x = 5 m was asked for and ignored
    assert isinstance(sp.position_target_local(7, 0xFFF, 0, 0, -20, t), sp.Denied)  # z masked
    assert isinstance(sp.position_target_local(12, 0xFF8, 0, 0, -20, t), sp.Denied)
    glob = sp.position_target_global(6, 0xFF8, 473977420, 85455940, 120.0, t)
    assert isinstance(glob, sp.Setpoints) and glob.altitude_msl_m == HOME + 120
    assert isinstance(sp.position_target_global(6, 0xFFC, 0, 0, math.nan, t), sp.Denied)


def test_guided_commands_and_mission_item() -> None:
    t = telem()
    speed = sp.guided_change_speed(0, 26.0, 0.0, t)
    assert isinstance(speed, sp.Setpoints) and speed.airspeed_mps == 26.0 and not speed.notes
    alt = sp.guided_change_altitude(2.0, 130.0, 6, t)
    assert isinstance(alt, sp.Setpoints) and alt.altitude_msl_m == HOME + 130 and alt.notes
    item = sp.guided_mission_item(3, 0, 0, 120.0, t)  # MAVProxy changealt fallback
    assert isinstance(item, sp.Setpoints) and item.altitude_msl_m == HOME + 120 and not item.notes


def test_setpoint_request_validates() -> None:
    with pytest.raises(ValueError, match="altitude_msl_m"):
        SetpointRequest(altitude_msl_m=math.nan)
    with pytest.raises(ValueError, match="needs"):
        SetpointRequest()


def test_telemetry_validates() -> None:
    with pytest.raises(ValueError, match="mode"):
        telem(mode="ACRO")
    with pytest.raises(ValueError, match="time_s"):
        telem(time_s=math.nan)
    with pytest.raises(ValueError, match="named_values"):
        telem(named_values={"much_too_long_name": 1.0})


# --------------------------------------------------------------------------- encoding


def test_global_position_scaling() -> None:
    t = telem(yaw_rad=-0.1, vn_mps=12.34, ve_mps=-5.0, vd_mps=2.0)
    m = tm.global_position_int(t, _ctx(), BridgeCounters())
    assert m.lat == round(47.4 * 1e7)
    assert m.alt == round((HOME + 100) * 1000) and m.relative_alt == 100_000
    assert (m.vx, m.vy, m.vz) == (1234, -500, 200)
    assert m.hdg == round(math.degrees(2 * math.pi - 0.1) * 100)
    assert m.time_boot_ms == 12500
    nan = tm.global_position_int(
        telem(yaw_rad=math.nan, alt_msl_m=math.inf), _ctx(), BridgeCounters()
    )
    assert nan.hdg == 65535  # unknown, and packing works
    nan.pack(mavlink.MAVLink(None, 1, 1))


def test_servo_pwm_mapping() -> None:
    lim = math.radians(25)
    assert tm.pwm(lim, lim) == 2000 and tm.pwm(-lim, lim) == 1000 and tm.pwm(0, lim) == 1500
    assert tm.pwm(3 * lim, lim) == 2000 and tm.pwm(math.nan, lim) == 1500
    m = tm.servo_output_raw(
        telem(elevator_rad=lim / 2, throttle_cmd=0.25), _ctx(), BridgeCounters()
    )
    assert (m.servo2_raw, m.servo3_raw) == (1750, 1250)


def test_heartbeat_mode_and_status() -> None:
    hb = tm.heartbeat(telem(), _ctx(), BridgeCounters())
    assert hb.type == mavlink.MAV_TYPE_FIXED_WING
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == mavlink.MAV_STATE_ACTIVE
    auto = tm.heartbeat(telem(mode="AUTO", armed=False, healthy=False), _ctx(), BridgeCounters())
    assert not auto.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert auto.system_status == mavlink.MAV_STATE_CRITICAL


@pytest.mark.parametrize("mode", ["GUIDED", "AUTO", "LOITER", "RTL"])
def test_heartbeat_mode_is_named_as_ardupilot_tools_name_it(mode: str) -> None:
    """pymavlink's own decoder (what MAVProxy prints and its ``mode`` command uses) names the
    mode from the HEARTBEAT, and its ArduPlane table maps the name back to the same number."""
    from pymavlink import mavutil

    hb = tm.heartbeat(telem(mode=mode), _ctx(), BridgeCounters())
    assert mavutil.mode_string_v10(hb) == mode
    assert mavutil.mode_mapping_byname(mavlink.MAV_TYPE_FIXED_WING)[mode] == hb.custom_mode


def test_nav_controller_errors_are_setpoint_minus_measurement() -> None:
    m = tm.nav_controller_output(telem(), _ctx(), BridgeCounters())
    assert m.alt_error == pytest.approx(10.0) and m.aspd_error == pytest.approx(2.0)


def test_stream_schedule_rates() -> None:
    sched = tm.StreamSchedule()
    counts: dict[int, int] = {}
    for k in range(1, 501):  # 10 s at 50 Hz
        for msg_id in sched.due(k * 0.02):
            counts[msg_id] = counts.get(msg_id, 0) + 1
    assert counts[mavlink.MAVLINK_MSG_ID_HEARTBEAT] == 10
    assert counts[mavlink.MAVLINK_MSG_ID_ATTITUDE] == 100
    assert counts[mavlink.MAVLINK_MSG_ID_HOME_POSITION] == 2
    sched.set_rate(mavlink.MAVLINK_MSG_ID_ATTITUDE, None)
    sched.set_rate(mavlink.MAVLINK_MSG_ID_VFR_HUD, 2.0)
    counts = {}
    for k in range(501, 1001):
        for msg_id in sched.due(k * 0.02):
            counts[msg_id] = counts.get(msg_id, 0) + 1
    assert mavlink.MAVLINK_MSG_ID_ATTITUDE not in counts
    assert counts[mavlink.MAVLINK_MSG_ID_VFR_HUD] == 20


def _ctx() -> tm.TelemetryContext:
    return tm.TelemetryContext(1.7e9, math.radians(25), (0, 1, 0), 1)


# --------------------------------------------------------------------------- framing and signing


def _packet(
    msg: object, key: bytes | None = None, sysid: int = 255, timestamp: int | None = None
) -> bytes:
    mav = mavlink.MAVLink(None, sysid, 190)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = signing_timestamp_now() if timestamp is None else timestamp
    return bytes(msg.pack(mav))  # type: ignore[attr-defined]


def _hb() -> object:
    return mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)


def test_decoder_splits_and_counts() -> None:
    c = BridgeCounters()
    dec = DatagramDecoder(c, None)
    one = _packet(_hb())
    cmd = _packet(mavlink.MAVLink_command_long_message(1, 1, 186, 0, 120, 3, 0, 0, 0, 0, 0))
    packets, bad, cut, _ = dec.decode(one + cmd, 100)
    assert [p.msg.get_type() for p in packets] == ["HEARTBEAT", "COMMAND_LONG"] and not bad
    assert not cut
    packets, bad, _, _ = dec.decode(b"\x00junk" + one, 100)
    assert len(packets) == 1 and bad and c.junk_bytes == 5
    packets, bad, _, _ = dec.decode(cmd[:-3], 100)
    assert not packets and bad and c.truncated_frames == 1
    corrupt = bytearray(cmd)
    corrupt[12] ^= 0xFF
    packets, bad, _, _ = dec.decode(bytes(corrupt), 100)
    assert not packets and bad and c.crc_errors == 1
    flags = bytearray(one)
    flags[2] = 0x80  # an incompatibility flag we do not know: must be dropped
    packets, bad, _, _ = dec.decode(bytes(flags), 100)
    assert not packets and bad
    packets, _, cut, _ = dec.decode(one * 5, 2)
    assert len(packets) == 2 and cut


def test_signature_checker() -> None:
    key = hashlib.sha256(b"flywing test").digest()
    checker = SignatureChecker(key)
    frame = _packet(_hb(), key)
    assert checker.verify(frame)
    assert not checker.verify(frame), "a replayed packet must be refused"
    newer = _packet(_hb(), key, timestamp=signing_timestamp_now() + 100)
    tampered = bytearray(newer)
    tampered[10] ^= 0x01
    assert not checker.verify(bytes(tampered))
    assert checker.verify(newer), "the forged copy must not have advanced the stream"
    assert not checker.verify(_packet(_hb(), hashlib.sha256(b"other").digest()))
    stale = _packet(_hb(), key, sysid=7, timestamp=signing_timestamp_now() - 100 * 100_000)
    assert not checker.verify(stale), "a new stream two minutes old is refused"
    assert not checker.verify(_packet(_hb()))  # unsigned


def test_signature_stream_table_is_bounded() -> None:
    key = bytes(range(32))
    checker = SignatureChecker(key, max_streams=4)
    for sysid in range(1, 50):
        assert checker.verify(_packet(_hb(), key, sysid=sysid))
    assert len(checker._streams) == 4


def test_load_signing_key(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    hex_key = "ab" * 32
    (tmp_path / "k.hex").write_text(hex_key + "\n")
    assert load_signing_key(tmp_path / "k.hex") == bytes.fromhex(hex_key)
    (tmp_path / "k.txt").write_text("my passphrase")
    assert load_signing_key(tmp_path / "k.txt") == hashlib.sha256(b"my passphrase").digest()
    monkeypatch.setenv("FLYWING_KEY", "my passphrase")
    assert load_signing_key(env_var="FLYWING_KEY") == hashlib.sha256(b"my passphrase").digest()
    assert load_signing_key(env_var="FLYWING_NO_SUCH_VAR") is None
    (tmp_path / "empty").write_text("  ")
    with pytest.raises(ValueError, match="empty"):
        load_signing_key(tmp_path / "empty")
    with pytest.raises(ValueError, match="signing key file"):
        load_signing_key(tmp_path / "missing")


# --------------------------------------------------------------------------- configuration


def test_endpoint_parsing() -> None:
    assert EndpointSpec.parse("udpout:localhost:14550") == EndpointSpec(
        "udpout", "127.0.0.1", 14550
    )
    assert EndpointSpec.parse("udp::14540") == EndpointSpec("udpin", "127.0.0.1", 14540)
    for bad in [
        "tcp:127.0.0.1:5760",
        "udpout:127.0.0.1",
        "udpout:127.0.0.1:0",
        "udpin:127.0.0.1:70000",
        "udpout:127.0.0.1:x",
    ]:
        with pytest.raises(ValueError, match="endpoint"):
            EndpointSpec.parse(bad)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("sysid", 0),
        ("compid", 256),
        ("max_datagrams_per_tick", 0),
        ("max_rate_hz", math.nan),
        ("epoch_unix_s", -1.0),
        ("software_version", (1, 2)),
    ],
)
def test_config_refuses_bad_values(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(BridgeConfig(), **{field: value})  # type: ignore[arg-type]


def test_float32_decimal() -> None:
    as_f32 = struct.unpack("<f", struct.pack("<f", 0.1))[0]
    assert as_f32 != 0.1 and _float32_decimal(as_f32) == 0.1
    assert _float32_decimal(1.5) == 1.5
    third = struct.unpack("<f", struct.pack("<f", 1 / 3))[0]
    assert struct.pack("<f", _float32_decimal(third)) == struct.pack("<f", third)


_INT_RANGES = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767),
               "uint16_t": (0, 65535), "int32_t": (-2**31, 2**31 - 1),
               "uint32_t": (0, 2**32 - 1), "int64_t": (-2**63, 2**63 - 1),
               "uint64_t": (0, 2**64 - 1), "uint8_t_mavlink_version": (0, 255)}


def _random_field(rng: Any, ftype: str, length: int, zero: bool) -> Any:
    """A value of a MAVLink field: ``zero`` gives zeros (trailing ones are cut in MAVLink 2)."""
    def one() -> Any:
        if ftype in ("float", "double"):
            return 0.0 if zero else float(rng.choice([rng.normal() * 1e3, math.nan, -0.0, 1.5]))
        lo, hi = _INT_RANGES[ftype]
        return 0 if zero else int(rng.integers(lo, hi, endpoint=True, dtype=np.uint64)
                                  if lo == 0 and hi == 2**64 - 1 else rng.integers(lo, hi + 1))
    if ftype == "char":
        n = max(1, length)
        return b"" if zero else bytes(rng.integers(65, 91, int(rng.integers(1, n + 1))).tolist())
    return [one() for _ in range(length)] if length else one()


def test_the_encoder_frames_every_message_of_the_dialect_as_pymavlink_does() -> None:
    """Encoder.pack (its own MAVLink 2 framing when unsigned) gives pymavlink's bytes for
    every message of the common dialect, with random fields, all-zero ones (a payload cut
    to one byte), zero tails (cut), NaN and −0.0; sequence numbers wrap alike."""
    from mavlink_bridge.transport import Encoder, _mcrf4xx

    if _mcrf4xx is None:
        pytest.skip("without fastcrc every packet goes through pymavlink")
    rng = np.random.default_rng(20261222)
    ours = Encoder(1, 1, None)
    assert ours._fast
    ref = mavlink.MAVLink(None, 1, 1)
    classes = sorted(mavlink.mavlink_map.values(), key=lambda c: c.id)
    assert len(classes) > 200
    n = 0
    for cls in classes:
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
        for case in ("random", "zeros", "zero tail"):
            args = []
            for i, name in enumerate(cls.fieldnames):
                zero = case == "zeros" or (case == "zero tail" and i >= len(cls.fieldnames) // 2)
                args.append(_random_field(rng, types[name], lengths[name], zero))
            msg = cls(*args)
            expected = msg.pack(ref)
            ref.seq = (ref.seq + 1) % 256
            got = ours.pack(msg)
            assert got == expected, f"{cls.msgname} ({case}): {got.hex()} != {expected.hex()}"
            n += 1
    assert n == 3 * len(classes) and ours.mav.seq == n % 256


# --------------------------------------------------------------------------- from a mutation run
# (issue #31: each test below failed a mutant of setpoints.py / telemetry.py the others passed)


def test_horizontal_target_reads_dege7_or_degrees_and_knows_no_position() -> None:
    """COMMAND_INT x/y are degE7 integers, INT32_MAX in either meaning "unchanged";
    COMMAND_LONG's are degrees, NaN "unchanged"; 0, 0 is no position (PX4 and ArduPilot),
    one 0 alone is a place (the equator or the prime meridian)."""
    lat, lon = math.radians(47.397742), math.radians(8.545594)
    assert sp.horizontal_target(473977420, 85455940, True) == pytest.approx((lat, lon))
    assert sp.horizontal_target(47.397742, 8.545594, False) == pytest.approx((lat, lon))
    assert sp.horizontal_target(0, 85455940, True) == pytest.approx((0.0, lon))
    assert sp.horizontal_target(473977420, 0, True) == pytest.approx((lat, 0.0))
    for x, y in ((sp.INT32_MAX, 85455940), (473977420, sp.INT32_MAX),
                 (sp.INT32_MAX, sp.INT32_MAX), (0, 0)):
        assert sp.horizontal_target(x, y, True) is None, (x, y)
    for fx, fy in ((math.nan, 8.5), (47.4, math.nan), (0.0, 0.0)):
        assert sp.horizontal_target(fx, fy, False) is None, (fx, fy)
    out_of_range: list[tuple[float, float, bool]] = [
        (910000000, 0, True), (0, 1810000000, True), (-90.5, 8.5, False),
        (47.4, math.inf, False)]
    for bx, by, is_int in out_of_range:
        assert isinstance(sp.horizontal_target(bx, by, is_int), sp.Denied), (bx, by)


def test_do_reposition_notes_a_horizontal_target_only_when_one_was_given() -> None:
    t = telem()
    for x, y in ((0, 0), (sp.INT32_MAX, 85455940), (473977420, sp.INT32_MAX)):
        out = sp.do_reposition(-1, x, y, HOME + 140, 0, True, t)
        assert isinstance(out, sp.Setpoints) and not out.notes, (x, y)
    for x, y in ((0, 85455940), (473977420, 0)):
        out = sp.do_reposition(-1, x, y, HOME + 140, 0, True, t)
        assert isinstance(out, sp.Setpoints) and any("horizontal" in n for n in out.notes)
    for fx, fy in ((0.0, 0.0), (math.nan, 8.5)):
        out = sp.do_reposition(-1, fx, fy, HOME + 140, 0, False, t)
        assert isinstance(out, sp.Setpoints) and not out.notes, (fx, fy)


def test_global_position_target_notes_the_position_it_ignores() -> None:
    """type_mask bits 1 and 2 ignore x and y (POSITION_TARGET_TYPEMASK): with either one
    used and a position given the note says it is ignored; both masked, or 0, 0: none."""
    t = telem()
    for mask, lat, lon, noted in ((0xFF8, 473977420, 85455940, True),
                                  (0xFF9, 473977420, 85455940, True),  # y used
                                  (0xFFA, 473977420, 85455940, True),  # x used
                                  (0xFFB, 473977420, 85455940, False),  # both ignored
                                  (0xFF8, 0, 0, False)):
        out = sp.position_target_global(6, mask, lat, lon, 120.0, t)
        assert isinstance(out, sp.Setpoints) and out.altitude_msl_m == HOME + 120
        assert bool(out.notes) == noted, hex(mask)
        assert all("horizontal" in n for n in out.notes)


def test_sys_status_drop_rate_is_errors_over_datagrams_in_centipercent() -> None:
    """drop_rate_comm is in c% (MAVLink: 10000 = all dropped); errors_comm counts them."""
    c = BridgeCounters(datagrams_received=200, bad_datagrams=3, datagrams_over_budget=1)
    m = tm.sys_status(telem(), _ctx(), c)
    assert (m.drop_rate_comm, m.errors_comm) == (200, 4)  # 4 of 200 = 2 % = 200 c%
    none = tm.sys_status(telem(), _ctx(), BridgeCounters())  # nothing received yet
    assert (none.drop_rate_comm, none.errors_comm) == (0, 0)
    worst = tm.sys_status(telem(), _ctx(), BridgeCounters(datagrams_received=5,
                                                           bad_datagrams=5))
    assert worst.drop_rate_comm == 10000


def test_home_position_is_the_local_origin_level_and_north() -> None:
    """HOME_POSITION: home's lat/lon in degE7 and altitude in mm, the local origin (x, y, z 0),
    q the identity quaternion (w, x, y, z) = (1, 0, 0, 0): level ground, heading north."""
    m = tm.home_position(telem(), _ctx(), BridgeCounters())
    assert (m.latitude, m.longitude, m.altitude) == (473900000, 85000000, 488000)
    assert (m.x, m.y, m.z) == (0.0, 0.0, 0.0)
    assert list(m.q) == [1.0, 0.0, 0.0, 0.0]
    assert m.time_usec == 12_500_000


def test_servo_throttle_is_1000_to_2000_and_idle_when_unknown() -> None:
    """Channel 3 (throttle): 0..1 → 1000..2000 µs, clamped; a non-finite command reports
    the idle 1000 µs (the motor off), never a value above it."""
    for cmd, us in ((0.0, 1000), (1.0, 2000), (0.25, 1250), (-0.3, 1000), (1.7, 2000),
                    (math.nan, 1000), (math.inf, 1000)):
        m = tm.servo_output_raw(telem(throttle_cmd=cmd), _ctx(), BridgeCounters())
        assert m.servo3_raw == us, cmd


def test_autopilot_version_reports_the_software_and_no_hardware() -> None:
    """flight_sw_version packs (major, minor, patch, FIRMWARE_VERSION_TYPE) one byte each, as
    MAVLink's AUTOPILOT_VERSION defines it; middleware, OS, board, vendor and product do
    not exist here: 0, "not reported"."""
    ctx = tm.TelemetryContext(1.7e9, math.radians(25), (2, 7, 13), 0x1234)
    m = tm.autopilot_version(ctx)
    v = m.flight_sw_version
    assert (v >> 24, (v >> 16) & 0xFF, (v >> 8) & 0xFF, v & 0xFF) == (
        2, 7, 13, mavlink.FIRMWARE_VERSION_TYPE_DEV)
    assert (m.middleware_sw_version, m.os_sw_version, m.board_version, m.vendor_id,
            m.product_id) == (0, 0, 0, 0, 0)
    assert m.uid == 0x1234 and m.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2


def test_a_loiter_radius_beyond_its_limit_is_refused_either_way_round() -> None:
    """0 or NaN: the default (0.0); within ±MAX_LOITER_RADIUS_M: as given, the sign the
    direction; beyond it, or not finite: refused with the limit in the message."""
    lim = sp.MAX_LOITER_RADIUS_M
    assert sp.loiter_radius(math.nan) == 0.0 and sp.loiter_radius(0.0) == 0.0
    for r in (80.0, -80.0, lim, -lim):
        assert sp.loiter_radius(r) == r
    for r in (math.nextafter(lim, math.inf), -lim - 1.0, 1e9, math.inf, -math.inf):
        out = sp.loiter_radius(r)
        assert isinstance(out, sp.Denied), r
        assert f"±{lim:g} m" in out.reason
