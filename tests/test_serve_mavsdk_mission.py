"""End to end: MAVSDK's mission plugin flies a mission on ``flywing serve``, then RTL.

MAVSDK (the native 4.x binding, in this process) uploads a three-waypoint
mission, starts it, follows its progress to the end and then calls
``action.return_to_launch``, as a MAVSDK script would.  The evidence is what
MAVSDK returned and the served vehicle's .tlog (what MAVSDK sent, what the
bridge answered, where the wing flew).  Skipped when MAVSDK ≥ 4 is missing.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from bridge_client import free_udp_port
from pymavlink import mavutil

mavsdk = pytest.importorskip(
    "mavsdk", minversion="4",
    reason="MAVSDK ≥ 4 (the native binding) is not installed: pip install 'mavsdk>=4.1,<4.2'",
)
from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402
from test_serve_mavsdk import Session, _read_tlog, _wait  # noqa: E402

M = mavutil.mavlink
REPO = Path(__file__).resolve().parent.parent
SPEED = 3.0  # serve's pace (simulated seconds per wall-clock second)
EARTH_R_M = 6_371_000.0
#: (north m, east m, altitude above home m) of the mission's waypoints
WAYPOINTS = [(900.0, 0.0, 100.0), (900.0, 400.0, 110.0), (500.0, 400.0, 110.0)]
#: MissionItem.speed_m_s of the first waypoint (MAVSDK uploads it as DO_CHANGE_SPEED, speed
#: type 1: a ground speed; serve's default air is calm, so the airspeed to fly is the same)
SPEED_MPS = 27.0


def _offset(lat: float, lon: float, n: float, e: float) -> tuple[float, float]:
    return (lat + math.degrees(n / EARTH_R_M),
            lon + math.degrees(e / (EARTH_R_M * math.cos(math.radians(lat)))))


def _dist_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Haversine distance (m)."""
    p1, p2 = math.radians(lat1), math.radians(lat2)
    a = (math.sin((p2 - p1) / 2) ** 2
         + math.cos(p1) * math.cos(p2) * math.sin(math.radians(lon2 - lon1) / 2) ** 2)
    return 2 * EARTH_R_M * math.asin(math.sqrt(a))


def _fly(tmp: Path) -> tuple[Session, dict[str, Any]]:
    s = Session()
    r: dict[str, Any] = {"progress": []}
    tlog = tmp / "serve.tlog"
    port = free_udp_port()

    def on_log(level: Any, message: str, _file: Any, _line: int) -> bool:
        s.mavsdk_log.append(f"{level.name}: {message}")
        return True  # keep MAVSDK's coloured lines off the test output

    mavsdk.log_subscribe(on_log)
    drone = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    server = None
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out_path = tmp / "serve.out"
    try:
        assert drone.add_any_connection(f"udpin://127.0.0.1:{port}") == ConnectionResult.SUCCESS
        with out_path.open("w") as out:
            server = subprocess.Popen(
                [sys.executable, "-m", "autopilot.app.cli", "serve", "--mavlink",
                 f"udpout:127.0.0.1:{port}", "--speed", str(SPEED), "--duration", "600",
                 "--fs-timeout", str(5 * SPEED), "--tlog", str(tlog)],
                stdout=out, stderr=subprocess.STDOUT, cwd=tmp, env=env,
            )
        system = drone.first_autopilot(20.0)
        assert system is not None, "MAVSDK found no autopilot within 20 s"
        tel, action, mission = Telemetry(system), Action(system), Mission(system)
        home = _wait("home position", lambda: (
            h if math.isfinite((h := tel.home()).latitude_deg) else None), 10.0)
        r["home"] = (home.latitude_deg, home.longitude_deg)
        time.sleep(2.0)  # a few HEARTBEATs
        r["mode_before"] = tel.flight_mode()
        items = []
        for i, (n, e, alt) in enumerate(WAYPOINTS):
            lat, lon = _offset(home.latitude_deg, home.longitude_deg, n, e)
            items.append(MissionItem(latitude_deg=lat, longitude_deg=lon,
                                     relative_altitude_m=alt, is_fly_through=True,
                                     acceptance_radius_m=40.0,
                                     speed_m_s=SPEED_MPS if i == 0 else math.nan))
        r["targets"] = [(it.latitude_deg, it.longitude_deg) for it in items]
        mission.set_return_to_launch_after_mission(False)
        mission.upload_mission(MissionPlan(items))
        mission.start_mission()
        r["mode_auto"] = _wait("mission mode", lambda: (
            m if (m := tel.flight_mode()) == FlightMode.MISSION else None), 10.0)
        deadline = time.monotonic() + 150.0
        while time.monotonic() < deadline:
            p = mission.mission_progress()
            if not r["progress"] or r["progress"][-1] != (p.current, p.total):
                r["progress"].append((p.current, p.total))
            if mission.is_mission_finished():
                break
            time.sleep(0.1)
        r["finished"] = mission.is_mission_finished()
        r["mode_after_mission"] = tel.flight_mode()
        action.return_to_launch()
        r["mode_rtl"] = _wait("RTL mode", lambda: (
            m if (m := tel.flight_mode()) == FlightMode.RETURN_TO_LAUNCH else None), 10.0)
        pos = tel.position()
        r["d_rtl_start"] = _dist_m(pos.latitude_deg, pos.longitude_deg, *r["home"])
        time.sleep(25.0 / SPEED)  # the turn home and a little of the way back
        pos = tel.position()
        r["d_rtl_later"] = _dist_m(pos.latitude_deg, pos.longitude_deg, *r["home"])
    finally:
        if server is not None:
            server.send_signal(signal.SIGINT)
            try:
                s.serve_rc = server.wait(timeout=20)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait(timeout=5)
        drone.destroy()
        mavsdk.log_unsubscribe()
    s.serve_out = out_path.read_text()
    _read_tlog(tlog, s)
    return s, r


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> tuple[Session, dict[str, Any]]:
    return _fly(tmp_path_factory.mktemp("mavsdk_mission"))


def test_mavsdk_flies_the_mission_to_the_end_then_rtl(flown: tuple[Session, dict[str, Any]]
                                                      ) -> None:
    s, r = flown
    assert s.serve_rc == 0, s.serve_out
    # MAVSDK names the ArduPlane modes: GUIDED (its OFFBOARD-like "hold" of a go-to) before,
    # MISSION while flying it, RETURN_TO_LAUNCH after the command
    assert r["mode_auto"] == FlightMode.MISSION
    assert r["mode_rtl"] == FlightMode.RETURN_TO_LAUNCH
    assert r["finished"], (r["progress"], s.texts[-10:])
    currents = [c for c, _ in r["progress"]]
    assert currents == sorted(currents) and currents[-1] == len(WAYPOINTS), r["progress"]
    # what MAVSDK uploaded: as many items as it was given (no home slot: frame 6 waypoints)
    items = [m for _, m in s.from_mavsdk("MISSION_ITEM_INT")]
    seqs = sorted({m.seq for m in items})
    acks = [m.type for _, m in s.from_bridge("MISSION_ACK")]
    assert acks and acks[-1] == M.MAV_MISSION_ACCEPTED, acks
    # the speed went up as MAVSDK sends it, a ground speed, taken as ArduPlane takes it (a
    # minimum ground speed: in calm air the airspeed rises to it), and the wing flies it
    speeds = [(m.param1, m.param2) for m in items if m.command == M.MAV_CMD_DO_CHANGE_SPEED]
    assert speeds and set(speeds) == {(1.0, SPEED_MPS)}, speeds
    assert any(f": minimum ground speed {SPEED_MPS:.1f} m/s" in text
               for _, text in s.texts), s.texts[-10:]
    held = [v for _, _, v in s.held_setpoints()]
    assert held and max(held) == pytest.approx(SPEED_MPS, abs=0.3), held[-5:]
    reached = [m.seq for _, m in s.from_bridge("MISSION_ITEM_REACHED")]
    nav_seqs = [m.seq for m in items if m.command == M.MAV_CMD_NAV_WAYPOINT]
    # every waypoint, in order (and the speed item, reached when done: docs/mavlink.md)
    assert set(nav_seqs) <= set(reached) <= set(seqs) and reached == sorted(reached), (
        reached, seqs)
    # the wing went to every waypoint
    track = [(m.lat * 1e-7, m.lon * 1e-7) for _, m in s.from_bridge("GLOBAL_POSITION_INT")]
    for lat, lon in r["targets"]:
        closest = min(_dist_m(la, lo, lat, lon) for la, lo in track)
        assert closest < 100.0, closest
    # start_mission and return_to_launch are ArduPlane mode changes (AUTO 10, RTL 11) for an
    # ArduPilot vehicle; MISSION_START follows the AUTO one
    modes = [int(m.param2) for _, m in s.commands(M.MAV_CMD_DO_SET_MODE)]
    assert modes == [10, 11], modes
    assert s.acks(M.MAV_CMD_DO_SET_MODE) == [M.MAV_RESULT_ACCEPTED] * 2
    assert s.acks(M.MAV_CMD_MISSION_START) == [M.MAV_RESULT_ACCEPTED]
    # RTL: it turns for home
    assert r["d_rtl_later"] < r["d_rtl_start"] - 100.0, (r["d_rtl_start"], r["d_rtl_later"])


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        session, res = _fly(Path(d))
        print({k: v for k, v in res.items() if k != "targets"})
        for t, m in session.sent_by_mavsdk:
            if m.get_type() in ("COMMAND_LONG", "COMMAND_INT", "MISSION_COUNT",
                                "MISSION_ITEM_INT", "SET_MODE", "MISSION_SET_CURRENT"):
                print(f"{t:7.2f} MAVSDK {m}")
        for t, m in session.sent_by_bridge:
            if m.get_type() in ("MISSION_ITEM_REACHED", "MISSION_CURRENT", "MISSION_ACK"):
                print(f"{t:7.2f} bridge {m}")
        for t, text in session.texts:
            print(f"{t:7.2f} TEXT {text}")
