"""End to end: ``flywing serve`` (JSBSim wing, real controller) driven by MAVProxy from PyPI.

MAVProxy's commands go in on its standard input as a user types them; the
evidence is MAVProxy's output and the served vehicle's .tlog.  The server is
stopped with SIGINT (Ctrl-C) and must exit cleanly with its files closed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from bridge_client import free_udp_port
from pymavlink import mavutil
from test_bridge_mavproxy import MAVPROXY, Console, pytestmark  # noqa: F401 - same skip rule

M = mavutil.mavlink
REPO = Path(__file__).resolve().parent.parent


def test_mavproxy_flies_the_served_wing(tmp_path: Path) -> None:
    port = free_udp_port()
    tlog = tmp_path / "serve.tlog"
    env = dict(os.environ, HOME=str(tmp_path), MAVLINK20="1",
               PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proxy = subprocess.Popen(
        [sys.executable, str(MAVPROXY), f"--master=udpin:127.0.0.1:{port}",
         "--target-system=1", "--target-component=1"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        cwd=tmp_path, env=env,
    )
    console = Console(proxy)
    server = None
    try:
        console.expect(r"Waiting for heartbeat", timeout_s=30.0)
        server = subprocess.Popen(
            [sys.executable, "-m", "autopilot.cli", "serve", "--mavlink",
             f"udpout:127.0.0.1:{port}", "--speed", "2", "--duration", "300",
             "--tlog", str(tlog)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path, env=env,
        )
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
        if proxy.stdin is not None:
            proxy.stdin.close()
        try:
            proxy.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proxy.kill()
        if server is not None:
            server.send_signal(signal.SIGINT)
            try:
                out, _ = server.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                server.kill()
                pytest.fail("flywing serve did not stop on SIGINT")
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
