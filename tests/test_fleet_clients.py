"""End to end: the ground tools' own clients fly ``flywing serve --count 4``.

* MAVProxy, with one link to each vehicle's port, sees four vehicles, and a command given
  after ``vehicle 3`` reaches vehicle 3 only (the tlogs say who received what).
* MAVSDK connects to each vehicle by its port (four ``Mavsdk`` instances in this process)
  and sends each to a different point at once; each wing gets to its own point.

Each is skipped, with the reason, when its client is not installed.
"""

from __future__ import annotations

import importlib.util
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from bridge_client import free_port_run, interrupt
from pymavlink import mavutil
from test_fleet import haversine_m

REPO = Path(__file__).resolve().parent.parent
MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
M = mavutil.mavlink
N = 4


def _fleet(tmp: Path, base: int, speed: float, *extra: str) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen(
        [sys.executable, "-m", "autopilot.app.cli", "serve", "--count", str(N), "--speed",
         str(speed), "--mavlink", f"udpout:127.0.0.1:{base}", "--tlog", str(tmp / "serve.tlog"),
         *extra],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp, env=env)


def _stop(fleet: subprocess.Popen[str]) -> str:
    """SIGINT (Ctrl-C) to the fleet; its output, after every vehicle has ended."""
    out, ended = interrupt(fleet, 120.0)
    if not ended:
        pytest.fail(f"the fleet did not stop on SIGINT:\n{out}")
    return out


def _commands(tlog: Path) -> list[int]:
    """The commands a vehicle received (COMMAND_LONG/INT from others than itself)."""
    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    out = []
    while (m := log.recv_match()) is not None:
        if m.get_type() in ("COMMAND_LONG", "COMMAND_INT"):
            out.append(int(m.command))
    return out


@pytest.mark.skipif(importlib.util.find_spec("MAVProxy") is None or not MAVPROXY.exists(),
                    reason="MAVProxy is not installed (pip install MAVProxy)")
def test_mavproxy_sees_four_vehicles_and_commands_the_one_it_chose(tmp_path: Path) -> None:
    from test_bridge_mavproxy import Console

    base = free_port_run(N, 10)
    env = dict(os.environ, HOME=str(tmp_path), MAVLINK20="1")
    proxy = subprocess.Popen(
        [sys.executable, str(MAVPROXY),
         *(f"--master=udpin:127.0.0.1:{base + 10 * i}" for i in range(N))],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        cwd=tmp_path, env=env)
    console = Console(proxy)
    fleet = None
    try:
        console.expect(r"Waiting for heartbeat", timeout_s=30.0)
        fleet = _fleet(tmp_path, base, 2.0)
        seen: set[tuple[int, int]] = set()
        while len(seen) < N:
            found = console.expect(r"Detected vehicle (\d+):1 on link (\d+)", timeout_s=120.0)
            seen.add((int(found.group(1)), int(found.group(2))))
        assert seen == {(1 + i, i) for i in range(N)}  # vehicle i+1 on the link to its port
        console.send("vehicle 3")
        console.expect(r"Set vehicle 3", timeout_s=20.0)
        console.send("changealt 130")
        console.expect(r"Got COMMAND_ACK: DO_CHANGE_ALTITUDE: ACCEPTED", timeout_s=30.0)
    finally:
        if proxy.stdin is not None:
            proxy.stdin.close()
        try:
            proxy.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proxy.kill()
        out = _stop(fleet) if fleet is not None else ""
    assert fleet.returncode == 0, out
    assert "4 of 4 vehicles ended cleanly" in out, out
    got = {s: _commands(tmp_path / f"vehicle{s}" / "serve.tlog") for s in range(1, N + 1)}
    assert M.MAV_CMD_DO_CHANGE_ALTITUDE in got[3]
    for s in (1, 2, 4):
        assert M.MAV_CMD_DO_CHANGE_ALTITUDE not in got[s], (s, got[s])


#: Where MAVSDK sends each vehicle: (north, east) m from where it is when asked.
TARGETS_NE_M = [(700.0, 0.0), (500.0, 500.0), (400.0, -500.0), (-300.0, 400.0)]
LOITER_RADIUS_M = 110.0  # WP_LOITER_RAD's default: the wing circles its point at this radius


def test_mavsdk_flies_each_vehicle_to_its_own_point_at_once(tmp_path: Path) -> None:
    mavsdk = pytest.importorskip(
        "mavsdk", minversion="4",
        reason="MAVSDK ≥ 4 (the native binding) is not installed: pip install 'mavsdk>=4.1,<4.2'")
    from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.telemetry import Telemetry

    mavsdk.log_subscribe(lambda *_a: True)  # keep MAVSDK's lines off the test output
    base = free_port_run(N, 10)
    drones = [Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
              for _ in range(N)]
    for i, d in enumerate(drones):
        assert d.add_any_connection(f"udpin://127.0.0.1:{base + 10 * i}") == \
            ConnectionResult.SUCCESS
    fleet = _fleet(tmp_path, base, 3.0)
    out = ""
    try:
        systems = [d.first_autopilot(120.0) for d in drones]
        assert all(s is not None for s in systems), "MAVSDK found no autopilot on a port"
        tels = [Telemetry(s) for s in systems]
        ids = [s.get_system_id() for s in systems]
        assert ids == [1 + i for i in range(N)]  # each port: its own vehicle
        deadline = time.monotonic() + 60.0
        while not all(math.isfinite(t.position().latitude_deg) for t in tels):
            assert time.monotonic() < deadline, "no valid position from every vehicle"
            time.sleep(0.1)
        targets = []
        for t, (dn, de) in zip(tels, TARGETS_NE_M, strict=True):
            p = t.position()
            lat = p.latitude_deg + math.degrees(dn / 6_371_000.0)
            lon = p.longitude_deg + math.degrees(
                de / (6_371_000.0 * math.cos(math.radians(p.latitude_deg))))
            targets.append((lat, lon))
        for s, (lat, lon) in zip(systems, targets, strict=True):  # all four, then watch
            Action(s).goto_location(lat, lon, 120.0, math.nan)
        closest = [math.inf] * N
        deadline = time.monotonic() + 240.0
        while time.monotonic() < deadline and not all(
                c < LOITER_RADIUS_M + 40.0 for c in closest):
            for i, t in enumerate(tels):
                p = t.position()
                closest[i] = min(closest[i], haversine_m((p.latitude_deg, p.longitude_deg),
                                                         targets[i]))
            time.sleep(0.1)
    finally:
        out = _stop(fleet)
    assert all(c < LOITER_RADIUS_M + 40.0 for c in closest), (closest, out)
    assert "4 of 4 vehicles ended cleanly" in out, out
