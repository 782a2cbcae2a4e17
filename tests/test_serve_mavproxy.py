"""End to end: ``flywing serve`` (JSBSim wing, real controller) driven by MAVProxy from PyPI.

MAVProxy's commands go in on its standard input as a user types them; the
evidence is MAVProxy's output and the served vehicle's .tlog.  The server is
stopped with SIGINT (Ctrl-C) and must exit cleanly with its files closed.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from bridge_client import free_udp_port, interrupt
from pymavlink import mavutil
from test_bridge_mavproxy import MAVPROXY, Console, pytestmark  # noqa: F401 - same skip rule

M = mavutil.mavlink
REPO = Path(__file__).resolve().parent.parent


def _stop(proxy: subprocess.Popen[str], server: subprocess.Popen[str] | None) -> str:
    """End MAVProxy (its console closed) and `flywing serve` (SIGINT); serve's output."""
    if proxy.stdin is not None:
        proxy.stdin.close()
    try:
        proxy.wait(timeout=15)
    except subprocess.TimeoutExpired:
        proxy.kill()
    if server is None:
        return ""
    out, ended = interrupt(server, 20.0)
    if not ended:
        pytest.fail("flywing serve did not stop on SIGINT")
    return out


def _mavproxy(tmp_path: Path, port: int
              ) -> tuple[dict[str, str], subprocess.Popen[str], Console]:
    """MAVProxy listening on ``port`` (its home and files in ``tmp_path``): the environment
    for ``flywing serve`` too, the process and its console."""
    env = dict(os.environ, HOME=str(tmp_path), MAVLINK20="1",
               PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proxy = subprocess.Popen(
        [sys.executable, str(MAVPROXY), f"--master=udpin:127.0.0.1:{port}",
         "--target-system=1", "--target-component=1"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        cwd=tmp_path, env=env,
    )
    return env, proxy, Console(proxy)


def _serve(tmp_path: Path, env: dict[str, str], port: int, *args: str
           ) -> subprocess.Popen[str]:
    """``flywing serve`` sending to MAVProxy's ``port``, with ``args`` (speed, duration,
    files) after its endpoint; its output piped."""
    return subprocess.Popen(
        [sys.executable, "-m", "autopilot.app.cli", "serve", "--mavlink",
         f"udpout:127.0.0.1:{port}", *args],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path, env=env,
    )


def test_mavproxy_flies_the_served_wing(tmp_path: Path) -> None:
    port = free_udp_port()
    tlog = tmp_path / "serve.tlog"
    env, proxy, console = _mavproxy(tmp_path, port)
    server = None
    try:
        console.expect(r"Waiting for heartbeat", timeout_s=30.0)
        server = _serve(
            tmp_path, env, port, "--speed", "2", "--duration", "300",
            "--tlog", str(tlog))
        console.expect(r"Detected vehicle 1:1", timeout_s=30.0)
        console.expect(r"Received \d+ parameters", timeout_s=60.0)
        console.send("param show L_OH")
        console.expect(r"L_OH\s+2000")
        console.send("param set L_OH 1500")
        console.expect(r"L_OH = 1500")
        console.send("param set L_OH -3")
        console.expect(r"L_OH -3 refused: L_OH must be in \(0, 1e\+06\]")
        console.send("setspeed 28")
        console.expect(r"Got COMMAND_ACK: DO_CHANGE_SPEED: ACCEPTED")
        console.send("changealt 120")  # 120 m above home
        console.expect(r"Got COMMAND_ACK: DO_CHANGE_ALTITUDE: ACCEPTED")
        console.send("setspeed 90")  # beyond the envelope
        console.expect(r"Got COMMAND_ACK: DO_CHANGE_SPEED: DENIED")
    finally:
        out = _stop(proxy, server)
    assert server.returncode == 0, out
    assert "stopped at t =" in out

    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    acks, texts = [], []
    while (m := log.recv_match()) is not None:
        if m.get_type() == "COMMAND_ACK":
            acks.append((m.command, m.result))
        elif m.get_type() == "STATUSTEXT":
            texts.append(m.text)
    assert (M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_RESULT_ACCEPTED) in acks
    assert (M.MAV_CMD_DO_CHANGE_ALTITUDE, M.MAV_RESULT_ACCEPTED) in acks
    assert (M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_RESULT_DENIED) in acks
    joined = " ".join(texts)
    assert "DO_CHANGE_ALTITUDE: alt 120" in joined or "alt 120.0 m" in joined, joined


# A WPL mission as MAVProxy's `wp save` writes it: line 0 the home slot (frame 0, absolute),
# then items in the relative frame.  North/east offsets (m) from home, on the home's sphere.
WP_NE_ALT = [(1000.0, 0.0, 100.0), (1000.0, 400.0, 110.0), (600.0, 400.0, 110.0)]
SPEED = 3.0  # serve's pace (the flight computes ~2.5-3x real time on one core)


def _wpl(home_lat: float, home_lon: float) -> str:
    lines = ["QGC WPL 110",
             f"0\t1\t0\t16\t0\t0\t0\t0\t{home_lat:.8f}\t{home_lon:.8f}\t0.000000\t1"]
    for i, (n, e, alt) in enumerate(WP_NE_ALT, start=1):
        lat = home_lat + math.degrees(n / 6_371_000.0)
        lon = home_lon + math.degrees(e / (6_371_000.0 * math.cos(math.radians(home_lat))))
        lines.append(f"{i}\t0\t3\t16\t0\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t{alt:.6f}\t1")
    return "\n".join(lines) + "\n"


def test_mavproxy_wp_load_and_auto_fly_the_mission_to_the_end(tmp_path: Path) -> None:
    from autopilot.world.plant import InitialState

    ic = InitialState()
    home_lat_rad, home_lon_rad = ic.lat_rad, ic.lon_rad
    port = free_udp_port()
    tlog = tmp_path / "serve.tlog"
    env, proxy, console = _mavproxy(tmp_path, port)
    server = None
    out = ""
    try:
        console.expect(r"Waiting for heartbeat", timeout_s=30.0)
        server = _serve(
            tmp_path, env, port, "--speed", str(SPEED), "--duration", "400",
            # the failsafe counts wall clock: generous, as a starved machine may hold
            # MAVProxy's 1-Hz heartbeat back for seconds
            "--fs-timeout", str(5 * SPEED), "--tlog", str(tlog))
        console.expect(r"Detected vehicle 1:1", timeout_s=30.0)
        console.expect(r"Received \d+ parameters", timeout_s=60.0)
        # the serve default starts over the plant's default home point
        home_lat, home_lon = math.degrees(home_lat_rad), math.degrees(home_lon_rad)
        wpl = tmp_path / "square.txt"
        wpl.write_text(_wpl(home_lat, home_lon))
        console.send(f"wp load {wpl}")
        console.expect(r"Sent all 4 waypoints", timeout_s=20.0)
        console.expect(r"mission of 4 items accepted \(item 0 is the home slot", timeout_s=20.0)
        console.send("mode auto")
        console.expect(r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED", timeout_s=20.0)
        console.expect(r"Mode AUTO", timeout_s=20.0)
        console.expect(r"waypoint 2", timeout_s=120.0)  # MAVProxy's MISSION_CURRENT readout
        console.expect(r"waypoint 3", timeout_s=120.0)
        # the end of the mission: the navigator loiters about the last point (MAVProxy shows
        # the HEARTBEAT's mode; the "[nav] mission complete" STATUSTEXT is checked in the
        # .tlog below: MAVProxy was once seen not to print the "AP:" lines of a busy run)
        console.expect(r"Mode LOITER", timeout_s=120.0)
    finally:
        out = _stop(proxy, server)
    assert server.returncode == 0, out

    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    uploaded, reached, current, acks, track, texts = [], [], [], [], [], []
    while (m := log.recv_match()) is not None:
        kind = m.get_type()
        if kind == "MISSION_ITEM_INT" and m.get_srcSystem() != 1:
            uploaded.append(m)
        elif kind == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
        elif kind == "MISSION_CURRENT":
            current.append(m.seq)
        elif kind == "MISSION_ACK" and m.get_srcSystem() == 1:
            acks.append(m.type)
        elif kind == "GLOBAL_POSITION_INT":
            track.append((m.lat * 1e-7, m.lon * 1e-7))
        elif kind == "STATUSTEXT" and m.get_srcSystem() == 1:
            texts.append(m.text)
    assert [m.seq for m in uploaded] == [0, 1, 2, 3] and uploaded[0].frame == 0
    assert acks == [M.MAV_MISSION_ACCEPTED]
    assert reached == [1, 2, 3], reached  # every waypoint, in order, in MAVLink numbering
    assert any(t.startswith("[nav] mission complete") for t in texts), texts
    first = [s for i, s in enumerate(current) if i == 0 or s != current[i - 1]]
    assert first[-3:] == [1, 2, 3], first
    # and the wing really went there: closest approach to each waypoint
    for (n, e, _), wp in zip(WP_NE_ALT, uploaded[1:], strict=True):
        lat, lon = wp.x * 1e-7, wp.y * 1e-7
        closest = min(math.hypot((la - lat) * 111_195.0,
                                 (lo - lon) * 111_195.0 * math.cos(math.radians(lat)))
                      for la, lo in track)
        assert closest < 100.0, f"waypoint {n:.0f} N {e:.0f} E: closest {closest:.0f} m"


def test_mavproxy_lists_and_downloads_the_served_log(tmp_path: Path) -> None:
    """``serve --log``: MAVProxy's ``log list`` shows the flight's ULog (and an earlier one
    in the folder), ``log download`` fetches it; the file it wrote is the log's bytes."""
    port = free_udp_port()
    logs = tmp_path / "logs"
    logs.mkdir()
    earlier = logs / "earlier.ulg"
    earlier.write_bytes(bytes(range(256)) * 40)  # 10 240 bytes
    os.utime(earlier, (1_700_000_000, 1_700_000_000))
    env, proxy, console = _mavproxy(tmp_path, port)
    server = None
    try:
        console.expect(r"Waiting for heartbeat", timeout_s=30.0)
        server = _serve(
            tmp_path, env, port, "--speed", "2", "--duration", "300",
            "--tlog", str(tmp_path / "serve.tlog"), "--log", str(logs / "flight.ulg"))
        console.expect(r"Detected vehicle 1:1", timeout_s=30.0)
        console.expect(r"Received \d+ parameters", timeout_s=60.0)
        console.send("log list")
        console.expect(r"Log 1\s+numLogs 2 lastLog 2 size 10240")
        console.expect(r"Log 2\s+numLogs 2 lastLog 2 size \d+")
        console.send("log download 1 got-earlier.bin")
        console.expect(r"Finished downloading got-earlier.bin \(10240 bytes", timeout_s=60.0)
        console.send("log download 2 got-flight.bin")
        console.expect(r"Finished downloading got-flight.bin \((\d+) bytes", timeout_s=60.0)
    finally:
        out = _stop(proxy, server)
    assert server is not None and server.returncode == 0, out
    assert (tmp_path / "got-earlier.bin").read_bytes() == earlier.read_bytes()
    got = (tmp_path / "got-flight.bin").read_bytes()
    flight = (logs / "flight.ulg").read_bytes()
    # the flight's log grew while it was fetched: MAVProxy has a prefix of it, from the start
    assert len(got) > 1000 and got == flight[:len(got)]
    assert got.startswith(b"ULog")


def test_mavproxy_fence_load_enable_and_the_breach_is_rtl(tmp_path: Path) -> None:
    """MAVProxy's ``fence load`` of a fence file in its own format (the return point, then the
    polygon, closed), ``param set FENCE_ENABLE 1`` (MAVProxy then says "fence enabled" from
    SYS_STATUS), and a ``guided`` go-to outside the fence: MAVProxy reports the breach, the
    vehicle turns to RTL and says why."""
    from autopilot.world.plant import InitialState

    ic = InitialState()
    lat0, lon0 = math.degrees(ic.lat_rad), math.degrees(ic.lon_rad)

    def at(n: float, e: float) -> tuple[float, float]:
        return (lat0 + math.degrees(n / 6_371_000.0),
                lon0 + math.degrees(e / (6_371_000.0 * math.cos(math.radians(lat0)))))

    box = [at(n, e) for n, e in ((-1000, -1000), (1000, -1000), (1000, 1000), (-1000, 1000))]
    fence = tmp_path / "fence.txt"
    fence.write_text("\n".join(f"{la:.7f} {lo:.7f}" for la, lo in [at(0, 200), *box, box[0]])
                     + "\n")
    port = free_udp_port()
    tlog = tmp_path / "serve.tlog"
    env, proxy, console = _mavproxy(tmp_path, port)
    server = None
    try:
        console.expect(r"Waiting for heartbeat", timeout_s=30.0)
        server = _serve(
            tmp_path, env, port, "--speed", str(SPEED), "--duration", "400",
            "--fs-timeout", str(5 * SPEED), "--tlog", str(tlog))
        console.expect(r"Detected vehicle 1:1", timeout_s=30.0)
        console.send("mode loiter")  # (inside the fence-to-be while MAVProxy gets ready)
        console.expect(r"Received \d+ parameters", timeout_s=60.0)
        console.send(f"fence load {fence}")
        console.expect(r"Loaded 5 fence items", timeout_s=20.0)
        console.expect(r"fence of 5 items accepted", timeout_s=20.0)
        console.send("param set FENCE_ENABLE 1")
        console.expect(r"fence enabled", timeout_s=20.0)
        la, lo = at(2500, 0)
        console.send(f"guided {la:.7f} {lo:.7f} 100")
        console.expect(r"fence breach", timeout_s=120.0)
        console.expect(r"Mode RTL", timeout_s=20.0)
    finally:
        out = _stop(proxy, server)
    assert server.returncode == 0, out
    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    acks, texts, statuses = [], [], []
    while (m := log.recv_match()) is not None:
        kind = m.get_type()
        if kind == "MISSION_ACK" and m.get_srcSystem() == 1:
            acks.append((m.mission_type, m.type))
        elif kind == "STATUSTEXT" and m.get_srcSystem() == 1:
            texts.append(m.text)
        elif kind == "FENCE_STATUS":
            statuses.append((m.breach_status, m.breach_count, m.breach_type))
    assert (M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_ACCEPTED) in acks, acks
    assert "fence breached (polygon/zone boundary): RTL" in texts, texts
    assert statuses[0] == (0, 0, 0) and (1, 1, M.FENCE_BREACH_BOUNDARY) in statuses, statuses


@pytest.mark.parametrize("speed", [8.0, 20.0])
def test_mavproxy_flies_a_wp_mission_at_speed_without_a_link_loss(tmp_path: Path,
                                                                   speed: float) -> None:
    """`serve --speed 8` and `--speed 20` with the link-loss failsafe at its default (5 s of
    the ground station's silence, counted in wall time: docs/mavlink.md): MAVProxy's
    `wp load` (acceptance radius 30 m on each item) and `mode auto` fly the mission to its
    end, every waypoint passed within 40 m, and its 1-Hz heartbeats never trip the
    failsafe however fast the simulated time runs."""
    from autopilot.world.plant import InitialState

    ic = InitialState()
    home_lat, home_lon = math.degrees(ic.lat_rad), math.degrees(ic.lon_rad)
    port = free_udp_port()
    tlog = tmp_path / "serve.tlog"
    env, proxy, console = _mavproxy(tmp_path, port)
    server = None
    try:
        console.expect(r"Waiting for heartbeat", timeout_s=30.0)
        server = _serve(
            tmp_path, env, port, "--speed", str(speed), "--duration", "1200",
            "--tlog", str(tlog))
        console.expect(r"Detected vehicle 1:1", timeout_s=30.0)
        console.send("mode loiter")  # (near home while MAVProxy gets the parameters)
        console.expect(r"Received \d+ parameters", timeout_s=60.0)
        wpl = tmp_path / "square.txt"
        # (param2, the acceptance radius: 30 m on each waypoint)
        wpl.write_text(_wpl(home_lat, home_lon).replace("\t16\t0\t0\t0\t0\t",
                                                        "\t16\t0\t30\t0\t0\t"))
        console.send(f"wp load {wpl}")
        console.expect(r"Sent all 4 waypoints", timeout_s=20.0)
        console.send("mode auto")
        console.expect(r"Mode AUTO", timeout_s=20.0)
        console.expect(r"Mode LOITER", timeout_s=120.0)  # the mission's end
    finally:
        out = _stop(proxy, server)
    assert server is not None and server.returncode == 0, out
    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    uploaded, reached, track, texts = [], [], [], []
    while (m := log.recv_match()) is not None:
        kind = m.get_type()
        if kind == "MISSION_ITEM_INT" and m.get_srcSystem() != 1:
            uploaded.append(m)
        elif kind == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
        elif kind == "SIM_STATE":
            track.append((m.lat, m.lon))
        elif kind == "STATUSTEXT" and m.get_srcSystem() == 1:
            texts.append(m.text)
    assert [it.param2 for it in uploaded[1:]] == [30.0, 30.0, 30.0]
    assert reached == [1, 2, 3], reached
    assert not any("link lost" in t for t in texts), texts
    for wp in uploaded[1:]:
        lat, lon = wp.x * 1e-7, wp.y * 1e-7
        closest = min(math.hypot((la - lat) * 111_195.0,
                                 (lo - lon) * 111_195.0 * math.cos(math.radians(lat)))
                      for la, lo in track)
        assert closest <= 40.0, f"waypoint {wp.seq}: closest {closest:.0f} m (true track)"
