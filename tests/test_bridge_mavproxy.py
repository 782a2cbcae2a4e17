"""MAVProxy from PyPI, driven on standard input as a user would, tunes and commands the vehicle.

The evidence is checked three ways: MAVProxy's own output, the fake vehicle's
setpoints and parameters, and the bridge's .tlog (read back with pymavlink).
Skipped, with the reason, only when MAVProxy is not installed.
"""

from __future__ import annotations

import importlib.util
import os
import queue
import re
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from bridge_client import HOME_ALT_M, FakeRunner, FakeVehicle, free_udp_port
from pymavlink import mavutil

from mavlink_bridge import MavlinkBridge

M = mavutil.mavlink
MAVPROXY = Path(sys.executable).with_name("mavproxy.py")

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("MAVProxy") is None or not MAVPROXY.exists(),
    reason="MAVProxy is not installed (pip install MAVProxy)",
)


class Console:
    """MAVProxy's stdin/stdout, with bounded waits for its output."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self.lines: queue.Queue[str] = queue.Queue()
        self.transcript: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line)

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.transcript.append(f">>> {command}")
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern: str, timeout_s: float = 20.0) -> re.Match[str]:
        deadline = time.monotonic() + timeout_s
        regex = re.compile(pattern)
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                tail = "".join(self.transcript[-40:])
                raise AssertionError(f"MAVProxy never printed /{pattern}/; last output:\n{tail}")
            try:
                line = self.lines.get(timeout=min(left, 0.5))
            except queue.Empty:
                continue
            self.transcript.append(line)
            if found := regex.search(line):
                return found


def _poll(cond: object, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():  # type: ignore[operator]
            return True
        time.sleep(0.05)
    return False


def test_mavproxy_tunes_and_commands(tmp_path: Path) -> None:
    port = free_udp_port()
    env = dict(os.environ, HOME=str(tmp_path), MAVLINK20="1")
    proc = subprocess.Popen(
        [
            sys.executable,
            str(MAVPROXY),
            f"--master=udpin:127.0.0.1:{port}",
            "--target-system=1",
            "--target-component=1",
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=tmp_path,
        env=env,
    )
    console = Console(proc)
    vehicle = FakeVehicle()
    tlog = tmp_path / "bridge.tlog"
    runner = None
    try:
        console.expect(r"Waiting for heartbeat", timeout_s=30.0)
        console.send("set flushlogs True")  # MAVProxy's mav.tlog is otherwise not flushed on exit
        bridge = MavlinkBridge(vehicle, [f"udpout:127.0.0.1:{port}"], tlog_path=tlog)
        runner = FakeRunner(bridge, vehicle, speed=2.0).start()
        console.expect(r"Detected vehicle 1:1")
        console.expect(r"Received 10 parameters", timeout_s=40.0)  # 9 + FS_LONG_TIMEOUT

        console.send("param show SHP_TAU_H_S")
        console.expect(r"SHP_TAU_H_S\s+2(\.0+)?\b")
        console.send("param set SHP_TAU_H_S 1.5")
        console.expect(r"SHP_TAU_H_S = 1\.5")  # our STATUSTEXT, as MAVProxy shows it ("AP: ...")
        assert _poll(lambda: vehicle.values["SHP_TAU_H_S"] == 1.5)
        console.send("param set SHP_TAU_H_S 99")  # outside [0.2, 20]: refused, old value kept
        console.expect(r"SHP_TAU_H_S 99 refused")
        assert vehicle.values["SHP_TAU_H_S"] == 1.5

        console.send("setspeed 28")
        console.expect(r"Got COMMAND_ACK: DO_CHANGE_SPEED: ACCEPTED")
        assert _poll(lambda: vehicle.v_sp_mps == 28.0)
        console.send("changealt 120")  # relative to home (MAVProxy sends frame 3)
        console.expect(r"Got COMMAND_ACK: DO_CHANGE_ALTITUDE: ACCEPTED")
        assert _poll(lambda: vehicle.h_sp_m == HOME_ALT_M + 120.0)
        console.send("param show SHP_TAU_H_S")
        console.expect(r"SHP_TAU_H_S\s+1\.5")
    finally:
        if proc.stdin is not None:
            proc.stdin.close()  # EOF: MAVProxy stops
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
        if runner is not None:
            runner.stop()

    # The .tlog as evidence of what MAVProxy really sent and what the vehicle answered.
    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    sent: list[tuple[Any, ...]] = []
    acks, items = [], []
    while (m := log.recv_match()) is not None:
        if m.get_srcSystem() == 255 and m.get_type() == "COMMAND_LONG":
            sent.append((m.command, m.param1, m.param2))
        elif m.get_srcSystem() == 255 and m.get_type() == "PARAM_SET":
            sent.append((m.param_id, m.param_value))
        elif m.get_srcSystem() == 255 and m.get_type() == "MISSION_ITEM":
            items.append((m.current, m.frame, m.z))
        elif m.get_srcSystem() == 1 and m.get_type() == "COMMAND_ACK":
            acks.append((m.command, m.result))
    assert (M.MAV_CMD_DO_CHANGE_SPEED, 0.0, 28.0) in sent
    assert (M.MAV_CMD_DO_CHANGE_ALTITUDE, 120.0, float(M.MAV_FRAME_GLOBAL_RELATIVE_ALT)) in sent
    assert ("SHP_TAU_H_S", 1.5) in sent
    assert (M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_RESULT_ACCEPTED) in acks
    assert (M.MAV_CMD_DO_CHANGE_ALTITUDE, M.MAV_RESULT_ACCEPTED) in acks
    # MAVProxy's first changealt also sends its fallback MISSION_ITEM (current = 3).
    assert items == [(3, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, 120.0)]
    # MAVProxy's own log saw the vehicle's acknowledgements too.
    theirs = mavutil.mavlink_connection(str(tmp_path / "mav.tlog"), dialect="common")
    their_acks = []
    while (m := theirs.recv_match(type="COMMAND_ACK")) is not None:
        their_acks.append((m.command, m.result))
    assert (M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_RESULT_ACCEPTED) in their_acks
