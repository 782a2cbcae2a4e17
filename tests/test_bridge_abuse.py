"""Abuse: garbage datagrams, a message flood and MAVLink 2 signing, over real UDP."""

from __future__ import annotations

import hashlib
import random
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import pytest
from bridge_client import HOME_ALT_M, FakeRunner, FakeVehicle, GroundStation
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from mavlink_bridge import BridgeConfig, MavlinkBridge
from mavlink_bridge.transport import signing_timestamp_now

M = mavutil.mavlink
SPEED = 5.0


def _pack(
    msg: object,
    sysid: int = 250,
    compid: int = 190,
    key: bytes | None = None,
    timestamp: int | None = None,
) -> bytes:
    mav = mavlink.MAVLink(None, sysid, compid)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = signing_timestamp_now() if timestamp is None else timestamp
    return bytes(msg.pack(mav))  # type: ignore[attr-defined]


def _command(command: int, *params: float) -> object:
    p = [*params, *([0.0] * (7 - len(params)))]
    return mavlink.MAVLink_command_long_message(1, 1, command, 0, *p)


@pytest.fixture
def flying() -> Iterator[tuple[GroundStation, FakeVehicle, MavlinkBridge, FakeRunner]]:
    gs = GroundStation()
    vehicle = FakeVehicle()
    bridge = MavlinkBridge(vehicle, [gs.url])
    runner = FakeRunner(bridge, vehicle, speed=SPEED).start()
    try:
        gs.wait("HEARTBEAT", timeout_s=2.0)
        yield gs, vehicle, bridge, runner
    finally:
        runner.stop()
        gs.close()


def _garbage(rng: random.Random, n: int) -> tuple[list[bytes], int]:
    """``n`` bad datagrams, and how many whole HEARTBEATs hide among them."""
    valid = [
        _pack(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)),
        _pack(_command(M.MAV_CMD_DO_CHANGE_ALTITUDE, 5000.0, 0)),
        _pack(mavlink.MAVLink_param_set_message(1, 1, b"SHP_TAU_H_S", 7.0, 9)),
    ]
    heartbeat = valid[0]
    out: list[bytes] = []
    hidden = 0
    for _ in range(n):
        kind = rng.random()
        if kind < 0.4:  # random bytes, with MAVLink magics sprinkled in
            data = bytearray(rng.randbytes(rng.randint(1, 400)))
            for _ in range(rng.randint(0, 4)):
                data[rng.randrange(len(data))] = rng.choice((0xFD, 0xFE))
            out.append(bytes(data))
        elif kind < 0.65:  # a real packet cut short
            pkt = rng.choice(valid)
            out.append(pkt[: rng.randint(1, len(pkt) - 1)])
        elif kind < 0.85:  # a real packet with one byte changed (the CRC catches it)
            changed = bytearray(rng.choice(valid))
            i = rng.randrange(1, len(changed))
            changed[i] = (changed[i] + rng.randint(1, 255)) % 256
            out.append(bytes(changed))
        elif kind < 0.97:  # a whole harmless packet followed by junk
            out.append(heartbeat + rng.randbytes(rng.randint(1, 60)))
            hidden += 1
        else:  # larger than the receive size
            out.append(rng.randbytes(rng.choice((3000, 8000))))
    return out, hidden


def test_garbage_is_counted_and_dropped(flying: tuple[Any, ...]) -> None:
    gs, vehicle, bridge, runner = flying
    h_sp, v_sp = vehicle.h_sp_m, vehicle.v_sp_mps
    datagrams, hidden = _garbage(random.Random(20250605), 10_000)
    before = bridge.counters
    target = bridge.local_addresses[0]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
        for start in range(0, len(datagrams), 32):
            batch = datagrams[start : start + 32]
            for data in batch:
                attacker.sendto(data, target)
            # Pace so that the kernel drops none: wait until the bridge has read the batch.
            deadline = time.monotonic() + 10.0
            read = start + len(batch)
            while bridge.counters.datagrams_received - before.datagrams_received < read:
                assert time.monotonic() < deadline, "bridge stopped reading"
                time.sleep(0.002)
    after = bridge.counters
    assert after.datagrams_received - before.datagrams_received == len(datagrams)
    # Every datagram is accounted for: bad, or cut short by the per-tick budget (a big
    # random one holds dozens of candidate packet starts) with its rest dropped unread.
    cut = after.datagrams_over_budget - before.datagrams_over_budget
    assert after.bad_datagrams - before.bad_datagrams + cut == len(datagrams)
    # The whole heartbeats hidden in front of junk were decoded (cut datagrams included).
    assert after.packets_received - before.packets_received == hidden
    assert after.crc_errors > before.crc_errors and after.truncated_frames > before.truncated_frames
    assert after.junk_bytes > before.junk_bytes
    assert after.handler_errors == 0 and runner.error is None
    # Still flying on its setpoint, and still answering.
    assert (vehicle.h_sp_m, vehicle.v_sp_mps) == (h_sp, v_sp)
    assert vehicle.values["SHP_TAU_H_S"] == 2.0
    # The ground station read nothing while the garbage went out, so its own socket may
    # have overflowed with telemetry: catch up, then command as a GCS does (with retries).
    gs.drain_until_heartbeat()
    ack = gs.command(M.MAV_CMD_DO_CHANGE_SPEED, 0, 24.0, -1, 0, retries=2)
    assert ack.result == M.MAV_RESULT_ACCEPTED and vehicle.v_sp_mps == 24.0
    sys_status = gs.wait("SYS_STATUS")
    assert sys_status.errors_comm == min(after.bad_datagrams + after.datagrams_over_budget, 65535)


_FLOOD = r"""
import signal, socket, sys, time
port, limit_s = int(sys.argv[1]), float(sys.argv[2])
datagrams = [bytes.fromhex(line) for line in sys.stdin.read().split()]
stop = []
signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(4)]
for s in socks:
    s.setblocking(False)
print("flooding", flush=True)
sent, end = 0, time.monotonic() + limit_s
while not stop and time.monotonic() < end:
    for s in socks:
        for d in datagrams:
            try:
                s.sendto(d, ("127.0.0.1", port))
                sent += 1
            except BlockingIOError:
                pass
print(sent, flush=True)
"""

#: The flood lasts at least this long (wall) and until the bridge has taken in this many
#: datagrams: on a loaded host the runner ticks slowly and takes in at most
#: max_datagrams_per_tick a tick, so a flood of fixed duration may reach it only thinly.
_FLOOD_MIN_S, _FLOOD_MIN_RECEIVED, _FLOOD_LIMIT_S = 2.0, 1000, 90.0


def test_flood_leaves_it_flying_and_bounded(flying: tuple[Any, ...]) -> None:
    gs, vehicle, bridge, runner = flying
    h_sp, v_sp = vehicle.h_sp_m, vehicle.v_sp_mps
    nan = float("nan")
    packets = [
        _pack(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)),
        _pack(mavlink.MAVLink_param_request_list_message(1, 1)),
        _pack(_command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)),
        _pack(_command(M.MAV_CMD_DO_CHANGE_SPEED, 0, nan, -1, 0)),  # DENIED + STATUSTEXT
        _pack(_command(M.MAV_CMD_DO_CHANGE_ALTITUDE, 9000.0, 0)),  # out of the envelope
        _pack(mavlink.MAVLink_mission_request_list_message(1, 1)),
        _pack(mavlink.MAVLink_ping_message(0, 1, 0, 0)),
        _pack(mavlink.MAVLink_param_set_message(1, 1, b"SHP_TAU_H_S", 99.0, 9)),  # refused
    ]
    datagrams = [*packets, b"".join(packets * 8)]  # one datagram packed with 64 packets
    ticks_before, before = runner.ticks, bridge.counters
    flood = subprocess.Popen(
        [sys.executable, "-c", _FLOOD, str(bridge.local_addresses[0][1]), str(_FLOOD_LIMIT_S)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert flood.stdin is not None and flood.stdout is not None
    flood.stdin.write("\n".join(d.hex() for d in datagrams))
    flood.stdin.close()
    assert flood.stdout.readline().strip() == "flooding"
    start = time.monotonic()
    while flood.poll() is None:
        took = bridge.counters.datagrams_received - before.datagrams_received
        if time.monotonic() - start >= _FLOOD_MIN_S and took > _FLOOD_MIN_RECEIVED:
            break
        time.sleep(0.05)
    flood.terminate()
    out = flood.stdout.read()
    assert flood.wait(timeout=30) == 0, flood.returncode
    sent = int(out.split()[-1])
    ticks_during = runner.ticks - ticks_before
    after = bridge.counters
    received = after.datagrams_received - before.datagrams_received
    assert sent > 2000 and received > 1000, (sent, received)
    assert ticks_during >= 20, "the runner kept ticking through the flood"
    # Every tick stayed within its budget, and the queues stay bounded.
    cfg = BridgeConfig()
    assert received <= ticks_during * cfg.max_datagrams_per_tick + 2 * cfg.max_datagrams_per_tick
    assert bridge.backlog["statustexts"] <= cfg.statustext_queue
    assert bridge.backlog["param_streams"] <= cfg.max_peers
    assert bridge.backlog["recent_texts"] <= cfg.statustext_queue
    assert after.handler_errors == 0 and runner.error is None
    # Flying on its setpoint, nothing changed by the flood...
    assert (vehicle.h_sp_m, vehicle.v_sp_mps) == (h_sp, v_sp)
    assert abs(vehicle.h_m - h_sp) < 0.5 and vehicle.values["SHP_TAU_H_S"] == 2.0
    # ...and serving its ground station again.  (Datagrams queued in either socket during
    # the flood may still be dropped by the kernel for a moment: retry like a GCS does.)
    gs.wait("HEARTBEAT", timeout_s=2.0)
    ack = gs.command(M.MAV_CMD_DO_CHANGE_ALTITUDE, 110.0, 3, timeout_s=1.0, retries=4)
    assert ack.result == M.MAV_RESULT_ACCEPTED and vehicle.h_sp_m == HOME_ALT_M + 110
    assert len(gs.fetch_params()) == len(vehicle.params()) + 1  # + the bridge's FS_LONG_TIMEOUT


KEY = hashlib.sha256(b"flywing signing test").digest()


def test_signing_refuses_unsigned_and_forged_commands() -> None:
    signed, unsigned = GroundStation(signing_key=KEY), GroundStation(sysid=254)
    vehicle = FakeVehicle()
    bridge = MavlinkBridge(vehicle, [signed.url, unsigned.url], signing_key=KEY)
    runner = FakeRunner(bridge, vehicle, speed=SPEED).start()
    try:
        hb = signed.wait("HEARTBEAT", timeout_s=2.0)
        assert hb._signed, "the vehicle signs what it sends"
        unsigned.wait("HEARTBEAT", timeout_s=2.0)  # without a key pymavlink accepts it unchecked
        h_sp = vehicle.h_sp_m

        # Unsigned DO_CHANGE_ALTITUDE and PARAM_SET: refused, not acknowledged, counted.
        unsigned.command_long(M.MAV_CMD_DO_CHANGE_ALTITUDE, 150.0, 3)
        unsigned.conn.mav.param_set_send(1, 1, b"SHP_TAU_H_S", 1.0, 9)
        unsigned.drain_until_heartbeat()
        unsigned.drain_until_heartbeat()
        assert not unsigned.acks and vehicle.h_sp_m == h_sp and vehicle.values["SHP_TAU_H_S"] == 2.0
        assert bridge.counters.unsigned_refused == 2
        # Reading stays open to unsigned ground stations.
        assert len(unsigned.fetch_params()) == len(vehicle.params()) + 1  # + FS_LONG_TIMEOUT

        # Signed with the wrong key, and a replay of a genuine signed command: refused.
        forged = _pack(
            _command(M.MAV_CMD_DO_CHANGE_ALTITUDE, 150.0, 3),
            254,
            190,
            hashlib.sha256(b"wrong key").digest(),
        )
        unsigned.conn.write(forged)
        genuine = _pack(_command(M.MAV_CMD_DO_CHANGE_ALTITUDE, 140.0, 3), 255, 191, KEY)
        signed.conn.write(genuine)
        ack = signed.wait("COMMAND_ACK")
        assert ack.result == M.MAV_RESULT_ACCEPTED and vehicle.h_sp_m == HOME_ALT_M + 140
        signed.conn.write(genuine)  # replayed
        signed.drain_until_heartbeat()
        signed.drain_until_heartbeat()
        assert signed.acks[M.MAV_CMD_DO_CHANGE_ALTITUDE] == 1
        assert bridge.counters.bad_signature == 2

        # The keyed ground station commands and tunes normally.
        ack = signed.command(M.MAV_CMD_DO_CHANGE_ALTITUDE, 130.0, 3)
        assert ack.result == M.MAV_RESULT_ACCEPTED and vehicle.h_sp_m == HOME_ALT_M + 130
        assert signed.set_param("SHP_TAU_H_S", 1.25).param_value == 1.25
        assert vehicle.values["SHP_TAU_H_S"] == 1.25
    finally:
        runner.stop()
        signed.close()
        unsigned.close()
