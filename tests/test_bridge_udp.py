"""The bridge over real UDP on loopback, seen from a pymavlink ground station.

A fake vehicle (first-order, rate-limited approach to its setpoints) stands in
for the runner; simulated time runs at SPEED × wall clock.
"""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from bridge_client import HOME_ALT_M, FakeRunner, FakeVehicle, GroundStation
from pymavlink import mavutil

from mavlink_bridge import BridgeConfig, MavlinkBridge, Severity

M = mavutil.mavlink
SPEED = 5.0  # simulated seconds per wall-clock second


@dataclass
class Rig:
    gs: GroundStation
    vehicle: FakeVehicle
    bridge: MavlinkBridge
    runner: FakeRunner
    tlog: Path


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[Rig]:
    gs = GroundStation()
    vehicle = FakeVehicle()
    bridge = MavlinkBridge(vehicle, [gs.url], tlog_path=tmp_path / "bridge.tlog")
    runner = FakeRunner(bridge, vehicle, speed=SPEED).start()
    try:
        gs.wait("HEARTBEAT", timeout_s=2.0)  # a GCS only talks once it has heard the vehicle
        yield Rig(gs, vehicle, bridge, runner, tmp_path / "bridge.tlog")
    finally:
        runner.stop()
        gs.close()



def _seq_is(seq: int) -> Callable[[Any], bool]:
    """A wait predicate: the message's seq is ``seq``."""
    return lambda m: bool(m.seq == seq)

def test_heartbeat_within_two_seconds(rig: Rig) -> None:
    hb = rig.gs.wait("HEARTBEAT", timeout_s=2.0)
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert hb.type == M.MAV_TYPE_FIXED_WING and hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert (
        hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    )
    assert mavutil.mode_string_v10(hb) == "GUIDED" and hb.custom_mode == 15  # ArduPlane GUIDED
    assert hb.system_status == M.MAV_STATE_ACTIVE
    assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2


def test_telemetry_streams_carry_the_vehicle_state(rig: Rig) -> None:
    gs, v = rig.gs, rig.vehicle
    wanted = {
        "SYS_STATUS",
        "SYSTEM_TIME",
        "ATTITUDE",
        "GLOBAL_POSITION_INT",
        "VFR_HUD",
        "ALTITUDE",
        "HOME_POSITION",
        "EXTENDED_SYS_STATE",
        "NAV_CONTROLLER_OUTPUT",
        "SERVO_OUTPUT_RAW",
        "NAMED_VALUE_FLOAT",
    }
    seen: dict[str, object] = {}
    while not wanted <= seen.keys():
        msg = gs.recv(6.0)
        assert msg is not None, f"missing {wanted - seen.keys()}"
        seen.setdefault(msg.get_type(), msg)
    gpi = seen["GLOBAL_POSITION_INT"]
    assert gpi.relative_alt == pytest.approx((v.h_m - HOME_ALT_M) * 1000, abs=1)  # type: ignore[attr-defined]
    assert seen["HOME_POSITION"].altitude == round(HOME_ALT_M * 1000)  # type: ignore[attr-defined]
    assert seen["VFR_HUD"].airspeed == pytest.approx(v.v_mps, abs=0.01)  # type: ignore[attr-defined]
    assert seen["EXTENDED_SYS_STATE"].landed_state == M.MAV_LANDED_STATE_IN_AIR  # type: ignore[attr-defined]
    assert seen["NAMED_VALUE_FLOAT"].name in ("h_err", "v_err")  # type: ignore[attr-defined]
    # Timestamps are simulated time: SYSTEM_TIME's boot time matches the runner's clock.
    st = gs.wait("SYSTEM_TIME")
    assert 0 < st.time_boot_ms <= rig.vehicle.t_s * 1000 + 1


def test_parameters_fetch_set_read_and_refuse(rig: Rig) -> None:
    gs, v = rig.gs, rig.vehicle
    params = gs.fetch_params()
    # the vehicle's parameters, then the bridge's own failsafe timeout
    assert sorted(params) == sorted([*(p.name for p in v.params()), "FS_LONG_TIMEOUT"])
    assert {m.param_count for m in params.values()} == {len(v.params()) + 1}
    assert params["FS_LONG_TIMEOUT"].param_value == 5.0
    assert params["LAT_MODE"].param_type == M.MAV_PARAM_TYPE_INT32

    echo = gs.set_param("SHP_TAU_H_S", 1.5)
    assert echo.param_value == 1.5 and v.values["SHP_TAU_H_S"] == 1.5
    # The change is announced at a later tick (the echo goes at once): taken here, so that
    # the refusal below is not matched by an announcement a loaded host sent late.
    severity, why = gs.wait_text(lambda text: text.startswith("SHP_TAU_H_S"))
    assert why == "SHP_TAU_H_S = 1.5" and severity == Severity.INFO
    assert gs.read_param("SHP_TAU_H_S").param_value == 1.5
    gs.conn.mav.param_request_read_send(1, 1, b"", 0)  # by index
    by_index = gs.wait("PARAM_VALUE", lambda m: m.param_index == 0)
    assert by_index.param_id == "SHP_TAU_H_S" and by_index.param_value == 1.5

    echo = gs.set_param("SHP_TAU_H_S", 99.0)  # outside [0.2, 20]
    assert echo.param_value == 1.5 and v.values["SHP_TAU_H_S"] == 1.5
    severity, why = gs.wait_text(lambda text: "SHP_TAU_H_S" in text)
    assert "refused" in why and severity == Severity.WARNING

    echo = gs.set_param("LAT_MODE", 1.5)  # an integer parameter
    assert echo.param_value == 0 and v.values["LAT_MODE"] == 0
    assert gs.set_param("LAT_MODE", 2).param_value == 2 and v.values["LAT_MODE"] == 2
    c = rig.bridge.counters
    assert (c.params_set, c.params_refused) == (2, 2)


def test_altitude_and_speed_commands_are_flown(rig: Rig) -> None:
    gs, v = rig.gs, rig.vehicle
    h0, rel0 = v.h_m, v.h_m - HOME_ALT_M
    ack = gs.command(M.MAV_CMD_DO_CHANGE_ALTITUDE, rel0 + 20.0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert (ack.target_system, ack.target_component) == (gs.sysid, gs.compid)
    ack = gs.command(M.MAV_CMD_DO_CHANGE_SPEED, 0, 28.0, 0, 0)  # as MAVProxy's setspeed
    assert ack.result == M.MAV_RESULT_ACCEPTED
    t_alt, t_speed = (t for t, _, _ in v.accepted[-2:])
    assert v.h_sp_m == pytest.approx(h0 + 20.0) and v.v_sp_mps == 28.0

    p = v.values
    bound_h = v.settle_time_bound_s(20.0, p["SHP_VZ_MAX_MPS"], p["SHP_TAU_H_S"], 0.5)
    bound_v = v.settle_time_bound_s(8.0, p["SHP_ACC_MAX"], p["SHP_TAU_V_S"], 0.3)
    reached: dict[str, float] = {}
    sim_ms = 0
    timeout = (max(bound_h, bound_v) + 3.0) / SPEED + 5.0
    while len(reached) < 2:
        msg = gs.recv(timeout)
        assert msg is not None, f"not reached: {reached}"
        if msg.get_type() == "GLOBAL_POSITION_INT":
            sim_ms = msg.time_boot_ms
        elif msg.get_type() == "VFR_HUD" and sim_ms:
            if "alt" not in reached and abs(msg.alt - (h0 + 20.0)) < 0.5:
                reached["alt"] = sim_ms / 1000 - t_alt
            if "speed" not in reached and abs(msg.airspeed - 28.0) < 0.3:
                reached["speed"] = sim_ms / 1000 - t_speed
    # Within what the limits allow (+ one 5 Hz telemetry period and a tick), and not faster
    # than the rate limits permit: the vehicle flew there, it did not jump.
    assert 19.5 / p["SHP_VZ_MAX_MPS"] <= reached["alt"] <= bound_h + 0.25
    assert 7.7 / p["SHP_ACC_MAX"] <= reached["speed"] <= bound_v + 0.25
    gs.assert_one_ack_each()


def test_out_of_envelope_and_nan_setpoints_are_denied(rig: Rig) -> None:
    gs, v = rig.gs, rig.vehicle
    h_sp, v_sp = v.h_sp_m, v.v_sp_mps
    cases = [
        (M.MAV_CMD_DO_CHANGE_ALTITUDE, (5.0, 3)),  # below the 30 m floor
        (M.MAV_CMD_DO_CHANGE_ALTITUDE, (9000.0, 0)),  # above the ceiling
        (M.MAV_CMD_DO_CHANGE_ALTITUDE, (math.nan, 3)),
        (M.MAV_CMD_DO_CHANGE_ALTITUDE, (120.0, 10)),  # terrain frame: no terrain data
        (M.MAV_CMD_DO_CHANGE_SPEED, (0, 50.0, -1, 0)),  # above the maximum airspeed
        (M.MAV_CMD_DO_CHANGE_SPEED, (0, 12.0, -1, 0)),  # below the stall margin
        (M.MAV_CMD_DO_CHANGE_SPEED, (0, math.nan, -1, 0)),
        (M.MAV_CMD_DO_CHANGE_SPEED, (0, 25.0, 60.0, 0)),  # throttle override
    ]
    for command, params in cases:
        ack = gs.command(command, *params)
        assert ack.result == M.MAV_RESULT_DENIED, (command, params)
        severity, _ = gs.wait_text(lambda text: "refused" in text)
        assert severity == Severity.WARNING
    assert (v.h_sp_m, v.v_sp_mps) == (h_sp, v_sp)
    assert not v.accepted
    assert rig.bridge.counters.setpoints_denied == len(cases)
    gs.assert_one_ack_each()


def test_every_command_gets_one_true_ack(rig: Rig) -> None:
    gs, v = rig.gs, rig.vehicle
    home = HOME_ALT_M
    expect = [
        ((M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_GUIDED_ENABLED | 16), M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_DO_SET_MODE, 1, 15), M.MAV_RESULT_ACCEPTED),  # ArduPlane GUIDED
        ((M.MAV_CMD_DO_SET_MODE, 1, 6, 0), M.MAV_RESULT_DENIED),  # ArduPlane FBWB: not offered
        ((M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED), M.MAV_RESULT_DENIED),
        ((M.MAV_CMD_COMPONENT_ARM_DISARM, 1), M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_COMPONENT_ARM_DISARM, 0), M.MAV_RESULT_DENIED),  # the fake refuses
        ((M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 50), M.MAV_RESULT_UNSUPPORTED),
        ((31010,), M.MAV_RESULT_UNSUPPORTED),
        ((M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION), M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_REQUEST_MESSAGE, 12345), M.MAV_RESULT_DENIED),
        ((M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1), M.MAV_RESULT_ACCEPTED),
        ((M.MAV_CMD_GET_HOME_POSITION,), M.MAV_RESULT_ACCEPTED),
        (
            (M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, math.nan, math.nan, math.nan),
            M.MAV_RESULT_ACCEPTED,
        ),  # PX4-style pause: nothing changes
        (
            (M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, math.nan, math.nan, home + 140),
            M.MAV_RESULT_ACCEPTED,
        ),  # QGroundControl (PX4) change altitude, MSL over COMMAND_LONG
        ((M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 25.0, 0), M.MAV_RESULT_ACCEPTED),
    ]
    for params, result in expect:
        ack = gs.command(*params)
        assert ack.result == result, (params, ack)
    assert v.mode == "GUIDED"
    versions = gs.seen("AUTOPILOT_VERSION")
    assert len(versions) == 2  # REQUEST_MESSAGE and REQUEST_AUTOPILOT_CAPABILITIES
    caps = versions[0].capabilities
    assert (
        caps & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 and caps & M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    )
    assert not caps & (
        M.MAV_PROTOCOL_CAPABILITY_FTP
        | M.MAV_PROTOCOL_CAPABILITY_TERRAIN
        | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    )
    assert v.h_sp_m == home + 140 and v.v_sp_mps == 25.0
    gs.assert_one_ack_each()


def test_command_int_and_position_targets(rig: Rig) -> None:
    gs, v = rig.gs, rig.vehicle
    # MAVSDK goto_location: DO_REPOSITION as COMMAND_INT, lat/lon in degE7, altitude MSL.
    gs.command_int(
        M.MAV_CMD_DO_REPOSITION,
        M.MAV_FRAME_GLOBAL_INT,
        math.nan,
        1,
        0,
        0.3,
        473977420,
        85455940,
        HOME_ALT_M + 150,
    )
    ack = gs.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_REPOSITION)
    assert ack.result == M.MAV_RESULT_ACCEPTED and v.h_sp_m == HOME_ALT_M + 150
    gs.wait_text(lambda text: "then loiter" in text)
    goto = [c for c in v.nav_calls if c[0] == "goto"]
    assert len(goto) == 1
    _, lat, lon, alt, radius = goto[0]
    assert (math.degrees(lat), math.degrees(lon)) == pytest.approx((47.397742, 8.545594), abs=1e-9)
    assert (alt, radius) == (HOME_ALT_M + 150, 0.0)
    # GUIDED_CHANGE_ALTITUDE over COMMAND_INT in the relative frame.
    gs.command_int(
        M.MAV_CMD_GUIDED_CHANGE_ALTITUDE,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        0,
        0,
        0,
        0,
        0,
        0,
        130.0,
    )
    ack = gs.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_GUIDED_CHANGE_ALTITUDE)
    assert ack.result == M.MAV_RESULT_ACCEPTED and v.h_sp_m == HOME_ALT_M + 130
    # QGroundControl's ArduPilot "change altitude": LOCAL_OFFSET_NED, z = -(change).
    n = len(v.accepted)
    gs.conn.mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_OFFSET_NED, 0xFFF8, 0, 0, -10.0, 0, 0, 0, 0, 0, 0, 0, 0
    )
    gs.wait_text(lambda text: "SET_POSITION_TARGET_LOCAL_NED" in text)
    ((_, h_then, req),) = v.accepted[n:]
    assert req.altitude_msl_m == pytest.approx(h_then + 10.0, abs=0.5)  # vehicle is climbing
    # SET_POSITION_TARGET_GLOBAL_INT, relative altitude; z masked out is refused.
    gs.conn.mav.set_position_target_global_int_send(
        0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0xFF8, 0, 0, 111.0, 0, 0, 0, 0, 0, 0, 0, 0
    )
    gs.wait_text(lambda text: "SET_POSITION_TARGET_GLOBAL_INT" in text)
    assert v.h_sp_m == HOME_ALT_M + 111
    # A ground-speed request is converted with the known wind (zero here).
    ack = gs.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 23.0, -1, 0)
    assert ack.result == M.MAV_RESULT_ACCEPTED and v.v_sp_mps == pytest.approx(23.0)
    gs.assert_one_ack_each()


def test_groundspeed_refused_without_known_wind(tmp_path: Path) -> None:
    gs = GroundStation()
    vehicle = FakeVehicle(wind_known=False)
    runner = FakeRunner(MavlinkBridge(vehicle, [gs.url]), vehicle, speed=SPEED).start()
    try:
        gs.wait("HEARTBEAT", timeout_s=2.0)
        ack = gs.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 23.0, -1, 0)  # MAVSDK set_current_speed
        assert ack.result == M.MAV_RESULT_DENIED
        _, why = gs.wait_text(lambda text: "refused" in text)
        assert "wind unknown" in why
        assert vehicle.v_sp_mps == 20.0 and not vehicle.accepted
    finally:
        runner.stop()
        gs.close()


def test_message_rates_follow_requests(rig: Rig) -> None:
    gs = rig.gs
    ack = gs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 500_000)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    _assert_spacing_ms([gs.wait("ATTITUDE").time_boot_ms for _ in range(6)], 500)
    gs.command_long(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
    assert gs.wait("MESSAGE_INTERVAL").interval_us == 500_000
    ack = gs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 1000)  # 1 kHz
    assert ack.result == M.MAV_RESULT_DENIED
    gs.conn.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 4, 1)
    gs.drain_until_heartbeat()
    _assert_spacing_ms([gs.wait("ATTITUDE").time_boot_ms for _ in range(6)], 250)
    gs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1)  # off
    for _ in range(3):
        gs.drain_until_heartbeat()
    types = {m.get_type() for m in list(gs.received)[-60:]}
    assert "ATTITUDE" not in types and "VFR_HUD" in types
    gs.assert_one_ack_each()


def _assert_spacing_ms(stamps: list[int], interval_ms: int) -> None:
    """Simulated-time spacing of a stream: each gap within one 20 ms tick, the mean on target."""
    gaps = [b - a for a, b in itertools.pairwise(stamps[1:])]  # the first may be off-phase
    assert all(abs(g - interval_ms) <= 21 for g in gaps), gaps
    assert abs(sum(gaps) / len(gaps) - interval_ms) <= 10, gaps


def test_mission_handshakes(rig: Rig) -> None:
    gs = rig.gs
    mav = gs.conn.mav
    mav.mission_request_list_send(1, 1)
    assert gs.wait("MISSION_COUNT").count == 0
    mav.mission_count_send(1, 1, 2)
    items = [(473977420 + 1000 * i, 85455940, 120.0 + 10 * i) for i in range(2)]
    for seq, (x, y, z) in enumerate(items):
        req = gs.wait("MISSION_REQUEST_INT")
        assert req.seq == seq
        mav.mission_item_int_send(
            1,
            1,
            seq,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            M.MAV_CMD_NAV_WAYPOINT,
            0,
            1,
            0,
            0,
            0,
            0,
            x,
            y,
            z,
        )
    assert gs.wait("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    gs.wait_text(lambda text: "mission of 2 items accepted" in text)
    mav.mission_request_list_send(1, 1)
    assert gs.wait("MISSION_COUNT").count == 2
    for seq, (x, y, z) in enumerate(items):
        mav.mission_request_int_send(1, 1, seq)
        item = gs.wait("MISSION_ITEM_INT", _seq_is(seq))
        assert (item.x, item.y, item.z) == (x, y, z)
    mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED)
    mav.mission_request_int_send(1, 1, 7)
    assert gs.wait("MISSION_ACK").type == M.MAV_MISSION_INVALID_SEQUENCE
    mav.mission_clear_all_send(1, 1)
    assert gs.wait("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    mav.mission_request_list_send(1, 1)
    assert gs.wait("MISSION_COUNT").count == 0
    mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_FENCE)
    assert gs.wait("MISSION_COUNT").count == 0


def test_long_statustext_is_chunked(rig: Rig) -> None:
    text = "fault injected: elevator effectiveness 40 % from t = 30 s, guard flag raised"
    rig.runner.call_soon(lambda: rig.bridge.statustext(text, Severity.CRITICAL))
    first = rig.gs.wait("STATUSTEXT", lambda m: m.text.startswith("fault"))
    second = rig.gs.wait("STATUSTEXT", lambda m: m.id == first.id)
    assert first.id != 0 and (first.chunk_seq, second.chunk_seq) == (0, 1)
    assert first.text + second.text == text and first.severity == Severity.CRITICAL


def test_udpin_endpoint_replies_to_each_sender() -> None:
    vehicle = FakeVehicle()
    bridge = MavlinkBridge(vehicle, ["udpin:127.0.0.1:0"], config=BridgeConfig(peer_timeout_s=5.0))
    port = bridge.local_addresses[0][1]
    runner = FakeRunner(bridge, vehicle, speed=SPEED).start()
    a = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=200, dialect="common")
    b = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=201, dialect="common")
    try:
        for gcs in (a, b):
            gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            assert gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=3.0) is not None
        a.mav.command_long_send(1, 1, M.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
        ack = a.recv_match(type="COMMAND_ACK", blocking=True, timeout=3.0)
        assert ack is not None and ack.target_system == 200
        # b gets telemetry but not a's ACK: read b until two heartbeats have passed.
        seen = []
        for _ in range(2):
            while (m := b.recv_match(blocking=True, timeout=3.0)) is not None:
                seen.append(m.get_type())
                if m.get_type() == "HEARTBEAT":
                    break
        assert "COMMAND_ACK" not in seen and "ATTITUDE" in seen
    finally:
        runner.stop()
        a.close()
        b.close()


def test_two_endpoints_both_served() -> None:
    g1, g2 = GroundStation(), GroundStation()
    vehicle = FakeVehicle()
    runner = FakeRunner(MavlinkBridge(vehicle, [g1.url, g2.url]), vehicle, speed=SPEED).start()
    try:
        for gs in (g1, g2):
            gs.wait("HEARTBEAT", timeout_s=2.0)
            ack = gs.command(M.MAV_CMD_DO_CHANGE_SPEED, 0, 24.0, -1, 0)
            assert ack.result == M.MAV_RESULT_ACCEPTED
        g1.assert_one_ack_each()
        g2.assert_one_ack_each()
    finally:
        runner.stop()
        g1.close()
        g2.close()


def test_tlog_is_readable_by_mavlogdump(rig: Rig) -> None:
    gs = rig.gs
    gs.command(M.MAV_CMD_DO_CHANGE_SPEED, 0, 26.0, -1, 0)
    gs.drain_until_heartbeat()
    rig.runner.stop()  # closes the bridge and its .tlog
    log = mavutil.mavlink_connection(str(rig.tlog), dialect="common")
    types: dict[str, int] = {}
    commands, acks = [], []
    while (m := log.recv_match()) is not None:
        types[m.get_type()] = types.get(m.get_type(), 0) + 1
        if m.get_type() == "COMMAND_LONG":
            commands.append((m.get_srcSystem(), m.command, m.param2))
        elif m.get_type() == "COMMAND_ACK":
            acks.append((m.command, m.result))
    assert "BAD_DATA" not in types and types["HEARTBEAT"] >= 1
    assert commands == [(gs.sysid, M.MAV_CMD_DO_CHANGE_SPEED, 26.0)]
    assert acks == [(M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_RESULT_ACCEPTED)]
    dump = Path(sys.executable).with_name("mavlogdump.py")
    if dump.exists():
        out = subprocess.run(
            [sys.executable, str(dump), "--types", "COMMAND_ACK", str(rig.tlog)],
            capture_output=True,
            text=True,
            timeout=60,
            check=True,
        )
        assert "COMMAND_ACK" in out.stdout and "result : 0" in out.stdout


def test_ftp_requests_get_a_nak(rig: Rig) -> None:
    # MAVProxy asks for the parameter file over MAVLink FTP first; the bridge has no FTP and
    # says so at once (NAK, UnknownCommand) instead of letting the tool time out.
    request = bytearray(251)
    request[0:2] = (41).to_bytes(2, "little")  # sequence number
    request[2], request[3], request[4] = 7, 4, 13  # session, OpenFileRO, size
    request[12:25] = b"@PARAM/param.pck"[:13]
    rig.gs.conn.mav.file_transfer_protocol_send(0, 1, 1, list(request))
    reply = bytes(rig.gs.wait("FILE_TRANSFER_PROTOCOL").payload)
    assert int.from_bytes(reply[0:2], "little") == 42 and reply[2] == 7
    assert (reply[3], reply[4], reply[5], reply[12]) == (129, 1, 4, 7)


def test_ping_and_timesync_answered_in_simulated_time(rig: Rig) -> None:
    gs = rig.gs
    gs.conn.mav.ping_send(123456, 7, 0, 0)
    pong = gs.wait("PING")
    assert (pong.time_usec, pong.seq, pong.target_system, pong.target_component) == (
        123456,
        7,
        gs.sysid,
        gs.compid,
    )
    gs.conn.mav.timesync_send(0, 987654321)
    sync = gs.wait("TIMESYNC", lambda m: m.ts1 == 987654321)
    boot_ms = gs.wait("SYSTEM_TIME").time_boot_ms
    assert 0 < sync.tc1 <= boot_ms * 1_000_000  # ns of simulated time, not of the wall clock
