"""End to end: MAVSDK's geofence plugin (and mission_raw's rally points) on ``flywing serve``.

MAVSDK (the native 4.x binding, in this process) uploads a geofence — an inclusion polygon
about home and an exclusion circle — downloads it again, uploads a rally point, enables the
fence with FENCE_ENABLE through its param plugin and sends the wing toward a point beyond the
fence: the vehicle breaches, turns to RTL (MAVSDK's RETURN_TO_LAUNCH) toward the rally point,
and says so.  The evidence is what MAVSDK returned and the served vehicle's .tlog.  Skipped
when MAVSDK ≥ 4 is missing.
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
from mavsdk.plugins.geofence import (  # noqa: E402
    Circle,
    FenceType,
    Geofence,
    GeofenceData,
    Point,
    Polygon,
)
from mavsdk.plugins.mission_raw import MissionItem as RawItem  # noqa: E402
from mavsdk.plugins.mission_raw import MissionRaw  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402
from test_serve_mavsdk import Session, _read_tlog, _wait  # noqa: E402
from test_serve_mavsdk_mission import _offset  # noqa: E402

M = mavutil.mavlink
REPO = Path(__file__).resolve().parent.parent
SPEED = 3.0  # serve's pace (simulated seconds per wall-clock second)
BOX_M = 1200.0  # the inclusion polygon: a square of ± this about home (m)
RALLY_NE_M = (-300.0, 200.0)  # the rally point (north, east m of home)


def _fly(tmp: Path) -> tuple[Session, dict[str, Any]]:
    s = Session()
    r: dict[str, Any] = {}
    tlog = tmp / "serve.tlog"
    port = free_udp_port()

    def on_log(level: Any, message: str, _file: Any, _line: int) -> bool:
        s.mavsdk_log.append(f"{level.name}: {message}")
        return True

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
        tel, action = Telemetry(system), Action(system)
        fence, raw, param = Geofence(system), MissionRaw(system), Param(system)
        home = _wait("home position", lambda: (
            h if math.isfinite((h := tel.home()).latitude_deg) else None), 10.0)
        lat0, lon0 = home.latitude_deg, home.longitude_deg
        corners = [_offset(lat0, lon0, n, e) for n, e in
                   ((-BOX_M, -BOX_M), (BOX_M, -BOX_M), (BOX_M, BOX_M), (-BOX_M, BOX_M))]
        hole = _offset(lat0, lon0, 0.0, -600.0)
        fence.upload_geofence(GeofenceData(
            polygons=[Polygon([Point(la, lo) for la, lo in corners], FenceType.INCLUSION)],
            circles=[Circle(Point(*hole), 80.0, FenceType.EXCLUSION)]))
        got = fence.download_geofence()
        r["polygons"] = [[(p.latitude_deg, p.longitude_deg) for p in poly.points]
                         for poly in got.polygons]
        r["circles"] = [(c.point.latitude_deg, c.point.longitude_deg, c.radius)
                        for c in got.circles]
        r["corners"], r["hole"] = corners, hole
        la, lo = _offset(lat0, lon0, *RALLY_NE_M)
        raw.upload_rally_points([RawItem(0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                         M.MAV_CMD_NAV_RALLY_POINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                                         round(la * 1e7), round(lo * 1e7), 100.0,
                                         M.MAV_MISSION_TYPE_RALLY)])
        param.set_param_float("FENCE_ENABLE", 1.0)
        r["enabled"] = param.get_param_float("FENCE_ENABLE")
        target = _offset(lat0, lon0, 3000.0, 0.0)
        action.goto_location(target[0], target[1], 100.0, 0.0)
        r["mode_rtl"] = _wait("RTL after the breach", lambda: (
            m if (m := tel.flight_mode()) == FlightMode.RETURN_TO_LAUNCH else None),
            2.5 * BOX_M / 25.0 / SPEED + 30.0)
        pos = tel.position()
        r["north_at_rtl_m"] = math.radians(pos.latitude_deg - lat0) * 6_371_000.0
        time.sleep(2.0)  # the breach's STATUSTEXT and FENCE_STATUS into the tlog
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


def test_mavsdk_uploads_a_geofence_and_rally_point_and_the_breach_is_rtl(
        tmp_path: Path) -> None:
    s, r = _fly(tmp_path)
    assert s.serve_rc == 0, s.serve_out
    # the geofence came back as sent (to the degE7 the protocol carries)
    assert len(r["polygons"]) == 1 and len(r["circles"]) == 1
    for (la, lo), (la0, lo0) in zip(r["polygons"][0], r["corners"], strict=True):
        assert abs(la - la0) < 2e-7 and abs(lo - lo0) < 2e-7
    la, lo, radius = r["circles"][0]
    assert abs(la - r["hole"][0]) < 2e-7 and abs(lo - r["hole"][1]) < 2e-7 and radius == 80.0
    assert r["enabled"] == 1.0
    assert r["mode_rtl"] == FlightMode.RETURN_TO_LAUNCH
    assert BOX_M - 50.0 < r["north_at_rtl_m"] < BOX_M + 150.0, r["north_at_rtl_m"]
    texts = [t for _, t in s.texts]
    # (4 vertices and a circle)
    assert "fence of 5 items accepted" in texts and "rally of 1 items accepted" in texts, texts
    assert "fence breached (polygon/zone boundary): RTL" in texts, texts
    assert "[nav] RTL to the rally point -300 m N, 200 m E" in texts, texts
    acks = [(m.mission_type, m.type) for _, m in s.sent_by_bridge
            if m.get_type() == "MISSION_ACK"]
    assert (M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_ACCEPTED) in acks
    assert (M.MAV_MISSION_TYPE_RALLY, M.MAV_MISSION_ACCEPTED) in acks
    status = [m for _, m in s.sent_by_bridge if m.get_type() == "FENCE_STATUS"]
    assert status and status[-1].breach_status == 1 and status[-1].breach_count == 1
