"""The served vehicle over real UDP on loopback: a pymavlink ground station flies the JSBSim wing.

The server is stepped in the test's own thread (lockstep, faster than real
time); the ground station is a pymavlink connection on another port.
"""

from __future__ import annotations

import copy
import math
import socket
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from autopilot.app.serve import SERVE_DEFAULT, FlightVehicle, Server
from autopilot.core.frames import EARTH_R_M
from autopilot.flight.loop import Flight
from autopilot.mission.mission import parse_mission
from mavlink_bridge import MissionItem

mavlink = mavutil.mavlink


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Rig:
    """A server plus a ground-station connection, stepped together."""

    def __init__(self, mission: Path | None = None) -> None:
        port = _free_port()
        # the rig's ground station beats on simulated time: so does the failsafe's clock
        self.srv = Server(mission, [f"udpin:127.0.0.1:{port}"], "ccntsm-hsmo",
                          link_clock="simulated")
        self.gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                              source_component=190)
        self.msgs: list[Any] = []
        self.last: dict[str, Any] = {}

    def run(self, ticks: int, until: Callable[[Any], bool] | None = None) -> Any:
        for k in range(ticks):
            if k % 100 == 0:
                self.gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                            0, 0, 0)
            self.srv.step()
            while (m := self.gcs.recv_match(blocking=False)) is not None:
                if m.get_type() == "BAD_DATA":
                    continue
                self.msgs.append(m)
                self.last[m.get_type()] = m
                if until is not None and until(m):
                    return m
        return None

    def close(self) -> None:
        self.srv.close()
        self.gcs.close()


@pytest.fixture()
def rig() -> Any:
    r = Rig()
    r.run(200)
    yield r
    r.close()


def _acks(rig: Rig, command: int) -> list[Any]:
    return [m for m in rig.msgs if m.get_type() == "COMMAND_ACK" and m.command == command]


def test_heartbeat_and_fixed_wing_identity(rig: Rig) -> None:
    hb = rig.run(2000, lambda m: m.get_type() == "HEARTBEAT") or rig.last.get("HEARTBEAT")
    assert hb is not None, "no HEARTBEAT within 2 simulated seconds"
    assert hb.type == mavlink.MAV_TYPE_FIXED_WING
    # ArduPlane's identity and mode numbers, so that ground tools name the mode
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert mavutil.mode_string_v10(hb) == "GUIDED"


def test_change_altitude_and_speed_are_flown(rig: Rig) -> None:
    home = rig.srv.flight.plant.home[2]
    rig.gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_CHANGE_ALTITUDE, 0,
                                  120.0 - home, 0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                  0, 0, 0, 0)
    rig.gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_CHANGE_SPEED, 0,
                                  0, 28.0, -1, 0, 0, 0, 0)
    rig.run(500)
    for cmd in (mavlink.MAV_CMD_DO_CHANGE_ALTITUDE, mavlink.MAV_CMD_DO_CHANGE_SPEED):
        acks = _acks(rig, cmd)
        assert len(acks) == 1, f"command {cmd}: expected exactly one ACK, got {len(acks)}"
        assert acks[0].result == mavlink.MAV_RESULT_ACCEPTED
    # limits: climb ≤ 5 m/s and airspeed rate ≤ 1.5 m/s² with smooth corners → well within 25 s
    rig.run(25000)
    hud = rig.last["VFR_HUD"]
    assert hud.alt == pytest.approx(120.0, abs=0.5)
    assert hud.airspeed == pytest.approx(28.0, abs=0.2)


@pytest.mark.parametrize(
    "params",
    [
        (5.0, 0, mavlink.MAV_FRAME_GLOBAL, 0),  # 5 m MSL: below the floor
        (float("nan"), 0, mavlink.MAV_FRAME_GLOBAL, 0),
    ],
)
def test_out_of_envelope_altitude_is_denied_and_changes_nothing(
    rig: Rig, params: tuple[float, ...]
) -> None:
    before = rig.srv.flight.reference.target
    rig.gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_CHANGE_ALTITUDE, 0,
                                  params[0], 0, params[2], 0, 0, 0, 0)
    rig.run(300)
    acks = _acks(rig, mavlink.MAV_CMD_DO_CHANGE_ALTITUDE)
    assert len(acks) == 1
    assert acks[0].result == mavlink.MAV_RESULT_DENIED
    assert rig.srv.flight.reference.target == before


def test_airspeed_outside_envelope_denied(rig: Rig) -> None:
    rig.gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_CHANGE_SPEED, 0,
                                  0, 60.0, -1, 0, 0, 0, 0)
    rig.run(300)
    acks = _acks(rig, mavlink.MAV_CMD_DO_CHANGE_SPEED)
    assert [a.result for a in acks] == [mavlink.MAV_RESULT_DENIED]
    assert rig.srv.vehicle.setpoint[1] == pytest.approx(25.0, abs=0.01)


def test_param_set_takes_effect_and_refusal_keeps_old_value(rig: Rig) -> None:
    rig.gcs.mav.param_set_send(1, 1, b"L_OH", 1500.0, mavlink.MAV_PARAM_TYPE_REAL32)
    rig.run(300)
    assert rig.srv.flight.config.hsmo_h.lipschitz == pytest.approx(1500.0)
    rig.gcs.mav.param_set_send(1, 1, b"L_OH", -5.0, mavlink.MAV_PARAM_TYPE_REAL32)
    rig.run(300)
    assert rig.srv.flight.config.hsmo_h.lipschitz == pytest.approx(1500.0)
    echoed = [m for m in rig.msgs if m.get_type() == "PARAM_VALUE" and m.param_id == "L_OH"]
    assert echoed and echoed[-1].param_value == pytest.approx(1500.0)
    texts = " ".join(m.text for m in rig.msgs if m.get_type() == "STATUSTEXT")
    assert "L_OH" in texts


def test_the_wing_keeps_flying_on_its_setpoint(rig: Rig) -> None:
    rig.run(5000)
    m = rig.srv.flight.measurement
    assert abs(m.h_m - 100.0) < 1.0 and abs(m.v_mps - 25.0) < 0.5
    assert math.isfinite(m.h_m)


def test_a_refused_setpoint_is_told_once_in_ascii(rig: Rig) -> None:
    """One STATUSTEXT per refusal (the bridge's; the flight log keeps its own copy), ASCII."""
    rig.gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 99.0, -1, 0, 0,
                                  0, 0)
    rig.run(300)
    texts = [m.text for m in rig.msgs if m.get_type() == "STATUSTEXT"]
    refused = [t for t in texts if "refused" in t]
    assert len(refused) == 1, texts
    assert "99" in refused[0] and "envelope" in "".join(texts)  # (in its second chunk)
    assert any("setpoint refused" in e[1] for e in rig.srv.flight.events)  # logged, not relayed
    for t in texts:
        assert t.isascii() and "?" not in t, t


def test_ascii_text_spells_out_the_symbols_our_messages_use() -> None:
    from mavlink_bridge.bridge import ascii_text

    assert ascii_text("need 5 m ≤ floor · 1 m/s² at 3°") == "need 5 m <= floor * 1 m/s^2 at 3 deg"
    assert ascii_text("caf\u00e9 ✓") == "cafe ?"


@pytest.mark.parametrize("value", ["0.5", "nan", "-1", "4000"])
def test_bad_fs_timeout_is_a_one_line_usage_error(value: str) -> None:
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "autopilot.app.cli", "serve", "--fs-timeout", value,
                          "--duration", "1"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "--fs-timeout must be 0 (off) or in [1, 3600]" in lines[0], lines


def _windy_vehicle(wind_ned_mps: list[float]) -> tuple[Flight, FlightVehicle]:
    """serve's default flight (north at 25 m/s airspeed) in a constant wind, as a vehicle."""
    doc = copy.deepcopy(SERVE_DEFAULT)
    doc["wind"] = [{"kind": "constant", "ned_mps": wind_ned_mps}]
    fl = Flight(parse_mission(doc, Path("<windy serve>")), "ccntsm-hsmo")
    return fl, FlightVehicle(fl)


@pytest.mark.parametrize(("ground_mps", "air_mps"), [(22.0, 27.0), (15.0, 25.0), (36.0, 35.0)])
def test_a_ground_speed_mission_item_is_a_minimum_ground_speed(ground_mps: float,
                                                               air_mps: float) -> None:
    """A change_speed item with a ground speed (MAVSDK's and QGC's speed type 1), reached
    flying north at 25 m/s into a 5 m/s north wind: ArduPlane's meaning, a minimum ground
    speed — the airspeed target rises to hold 22 m/s over the ground (27 m/s), stays at 25
    when 20 m/s over the ground is already above 15, and stops at the envelope's limit
    (ENV_SPD_MAX 35) for 36; the wing then flies that airspeed."""
    fl, veh = _windy_vehicle([-5.0, 0.0, 0.0])
    for _ in range(1000):
        fl.step()
    assert fl.measurement.vn_mps == pytest.approx(20.0, abs=0.5)  # 25 m/s air − 5 m/s wind
    lat0, lon0, h0 = fl.plant.home
    far_north = lat0 + 3000.0 / EARTH_R_M
    items = [MissionItem("change_speed", ground_speed_mps=ground_mps),
             MissionItem("waypoint", far_north, lon0, h0 + 100.0)]
    assert veh.load_mission(items).accepted
    assert veh.start_mission(0).accepted
    nav = fl.navigator
    assert nav is not None and nav.min_ground_speed_mps == ground_mps
    assert air_mps == min(max(25.0, ground_mps + 5.0), veh.envelope.airspeed_max_mps)
    for _ in range(100):
        fl.step()
    target = fl.reference.target
    assert target is not None and target[1] == pytest.approx(air_mps, abs=0.05)
    texts = [text for _, ev in nav.history if ev.kind == "text" for text in [ev.text]]
    assert any(t.startswith(f"item 0: minimum ground speed {ground_mps:.1f} m/s")
               for t in texts), texts
    for _ in range(20000):
        fl.step()
    assert fl.measurement.v_mps == pytest.approx(air_mps, abs=0.5)
    if 25.0 < air_mps < 35.0:
        gs = math.hypot(fl.measurement.vn_mps, fl.measurement.ve_mps)
        assert gs == pytest.approx(ground_mps, abs=0.5)
