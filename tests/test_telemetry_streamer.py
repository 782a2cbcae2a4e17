"""``flywing fly --mavlink`` (autopilot.app.serve.TelemetryStreamer) over real UDP.

The streamer ticks its bridge only when something is due (``MavlinkBridge.busy``)
and otherwise polls for ground-station requests every ``STREAMER_POLL_S`` of
simulated time.  Checked against the streamer ticking the bridge at every
bridge period (the poll set to the bridge period): the same messages go out,
and a request is answered within one poll.
"""

from __future__ import annotations

import math
import os
import socket
import tempfile
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from bridge_client import FakeVehicle

os.environ.setdefault("MAVLINK20", "1")
import itertools

from pymavlink.dialects.v20 import common as mavlink

import autopilot.app.serve as serve
from autopilot.mission.mission import load_mission
from autopilot.output.runner import Flight, fly
from mavlink_bridge import BridgeConfig, MavlinkBridge, Severity
from mavlink_bridge import telemetry as tm
from mavlink_bridge.bridge import MAX_DATAGRAM_BYTES, coalesce

REPO = Path(__file__).resolve().parents[1]
REQUEST_AT_TICK = 1503  # a request sent between two polls (t = 1.503 s)
POLL_TICKS = round(serve.STREAMER_POLL_S / 0.001)  # the idle poll, in the paper's 1 ms ticks


def _fly_streaming(duration_s: float) -> tuple[Counter[str], dict[str, Any]]:
    """Fly the paper mission's first seconds streaming to a local socket; count what arrives.

    At REQUEST_AT_TICK the "ground station" asks for parameter L_OH; the tick at which
    its PARAM_VALUE arrives is returned with the counts.
    """
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.setblocking(False)
    streamer = serve.TelemetryStreamer([f"udpout:127.0.0.1:{gcs.getsockname()[1]}"])
    parser = mavlink.MAVLink(None)
    asker = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    counts: Counter[str] = Counter()
    seen: dict[str, Any] = {"answered_at_tick": None}

    def hook(fl: Flight) -> None:
        streamer.on_tick(fl)
        assert streamer.bridge is not None
        vehicle = streamer.bridge.local_addresses[0]
        if fl.k == POLL_TICKS - 1:  # ATTITUDE at 40 Hz, a period the poll does not divide,
            # asked for just before a tick that polls in both modes (t = STREAMER_POLL_S)
            cmd = asker.command_long_encode(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                            mavlink.MAVLINK_MSG_ID_ATTITUDE, 25_000, 0, 0, 0,
                                            0, 0)
            gcs.sendto(cmd.pack(asker), vehicle)
        if fl.k == REQUEST_AT_TICK:
            req = asker.param_request_read_encode(1, 1, b"L_OH", -1)
            gcs.sendto(req.pack(asker), vehicle)
        while True:
            try:
                data = gcs.recv(65536)
            except BlockingIOError:
                break
            for msg in parser.parse_buffer(data) or []:
                counts[msg.get_type()] += 1
                if (msg.get_type() == "PARAM_VALUE" and msg.param_id == "L_OH"
                        and seen["answered_at_tick"] is None):
                    seen["answered_at_tick"] = fl.k
                    seen["value"] = msg.param_value

    ms = replace(load_mission(REPO / "missions" / "paper.toml"), duration_s=duration_s)
    try:
        fly(ms, "ccntsm-hsmo", keep_rows=False, on_tick=hook)
    finally:
        streamer.close()
        gcs.close()
    return counts, seen


def test_skipping_idle_bridge_ticks_sends_the_same_streams(monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    lazy, _ = _fly_streaming(3.0)
    monkeypatch.setattr(serve, "STREAMER_POLL_S", serve.BRIDGE_PERIOD_S)
    every, every_seen = _fly_streaming(3.0)
    streams = {mavlink.mavlink_map[i].msgname for i in tm.DEFAULT_RATES_HZ}
    assert {k: lazy[k] for k in streams} == {k: every[k] for k in streams}
    # the default 1 Hz heartbeat, and ATTITUDE at 10 Hz until the first poll, then at the 40 Hz
    # asked for (on the 10 ms bridge grid the 25 ms period comes out 40 per second)
    assert lazy["HEARTBEAT"] in (3, 4)
    assert 110 <= lazy["ATTITUDE"] <= 121
    assert every_seen["answered_at_tick"] is not None
    assert every_seen["answered_at_tick"] - REQUEST_AT_TICK <= 10  # the next bridge period


def test_a_request_is_answered_within_one_poll() -> None:
    _, seen = _fly_streaming(2.0)
    tick = seen["answered_at_tick"]
    assert tick is not None, "the L_OH request was never answered"
    assert 0 <= tick - REQUEST_AT_TICK <= POLL_TICKS
    assert math.isclose(seen["value"], 2000.0)  # the default configuration's L_oh


def test_busy_says_when_a_tick_has_something_to_send() -> None:
    sched = tm.StreamSchedule()
    assert sched.next_due_s() == -math.inf  # nothing known yet: tick
    first = sched.due(0.0)
    assert len(first) == len(tm.DEFAULT_RATES_HZ)
    nxt = sched.next_due_s()
    assert nxt == pytest.approx(min(1.0 / r for r in tm.DEFAULT_RATES_HZ.values()))
    # nothing is due strictly before next_due_s, and something is at it
    assert all(sched.due(t) == [] for t in (0.01, 0.05, nxt * 0.999))
    assert sched.due(nxt) != []
    sched.set_rate(mavlink.MAVLINK_MSG_ID_ATTITUDE, 50.0)
    assert sched.next_due_s() == -math.inf  # a new rate: look again at once


def test_busy_names_every_reason_a_tick_has_to_send() -> None:
    """MavlinkBridge.busy: a queued STATUSTEXT, a parameter list being sent, a mission
    upload waiting for its items, or a stream due — and nothing else."""
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    vehicle = FakeVehicle()
    bridge = MavlinkBridge(vehicle, [f"udpout:127.0.0.1:{gcs.getsockname()[1]}"],
                           config=BridgeConfig(param_values_per_tick=2))
    asker = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    to_vehicle = bridge.local_addresses[0]
    t = [0.0]

    def tick() -> None:
        vehicle.step(0.01)
        t[0] += 0.01
        bridge.tick(replace(vehicle.telemetry(), time_s=t[0]))

    def idle() -> None:  # tick until nothing is left to send, then stand between two streams
        for _ in range(200):
            tick()
            if not bridge.busy(t[0] + 0.001):
                return
        raise AssertionError("the bridge never went idle")

    try:
        tick()  # every stream is due at the first tick
        idle()
        assert not bridge.busy(t[0] + 0.001)
        assert bridge.busy(t[0] + 5.0)  # by then the 1 Hz streams are due again

        bridge.statustext("hello", Severity.INFO)
        assert bridge.busy(t[0] + 0.001)
        idle()

        gcs.sendto(asker.param_request_list_encode(1, 1).pack(asker), to_vehicle)
        tick()  # received: the list goes out 2 values a tick
        assert bridge.busy(t[0] + 0.001)
        idle()

        gcs.sendto(asker.mission_count_encode(1, 1, 2).pack(asker), to_vehicle)
        tick()  # an upload of 2 items starts: the bridge waits for item 0
        assert bridge.busy(t[0] + 0.001)
    finally:
        bridge.close()
        gcs.close()


def test_coalesce_keeps_order_and_the_size_limit() -> None:
    pkts = [bytes([i]) * n for i, n in enumerate((300, 500, 700, 90, 1500, 10, 10))]
    out = coalesce(pkts, 1400)
    assert b"".join(out) == b"".join(pkts)  # every byte, in order, no packet split
    assert [len(d) for d in out] == [800, 790, 1500, 20]  # 1500 > 1400 goes alone
    assert coalesce([], 1400) == []


def test_streams_due_at_one_tick_share_datagrams_packet_for_packet() -> None:
    """The first tick sends every stream: fewer datagrams than packets, each ≤ the limit,
    and the bytes received are exactly the .tlog's packets, in order — the same packets
    (sequence numbers, content) a send per packet would carry."""
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(2.0)
    with tempfile.TemporaryDirectory() as d:
        tlog = Path(d) / "t.tlog"
        vehicle = FakeVehicle()
        bridge = MavlinkBridge(vehicle, [f"udpout:127.0.0.1:{gcs.getsockname()[1]}"],
                               tlog_path=tlog)
        bridge.tick(replace(vehicle.telemetry(), time_s=0.0))
        sent = bridge.counters.packets_sent
        bridge.close()
        raw = tlog.read_bytes()
    datagrams = [gcs.recv(65536) for _ in range(sent)]
    gcs.close()
    packets, pos = [], 0
    while pos < len(raw):  # 8-byte stamp, then an unsigned MAVLink 2 packet
        n = 12 + raw[pos + 9]
        packets.append(raw[pos + 8:pos + 8 + n])
        pos += 8 + n
    assert b"".join(datagrams) == b"".join(packets)
    assert all(len(dg) <= MAX_DATAGRAM_BYTES for dg in datagrams)
    parser = mavlink.MAVLink(None)
    got = [m.get_type() for dg in datagrams for m in parser.parse_buffer(dg) or []]
    assert len(got) == len(packets) > len(datagrams)
    # every default stream (SIM_STATE only from a vehicle that gives its truth, FENCE_STATUS
    # from one with a fence, ESTIMATOR_STATUS from one that knows its accuracy,
    # BATTERY_STATUS from one with a battery: not this one)
    given = {"SIM_STATE", "FENCE_STATUS", "ESTIMATOR_STATUS", "BATTERY_STATUS"}
    assert {mavlink.mavlink_map[i].msgname for i in tm.DEFAULT_RATES_HZ} - given \
        <= set(got) and not given & set(got)
    assert [m.get_seq() for m in (mavlink.MAVLink(None).parse_buffer(b"".join(packets))
                                  or [])] == list(range(len(packets)))


def test_next_tick_names_exactly_the_next_tick_the_streamer_acts_at() -> None:
    """The loop flies the ticks before ``next_tick`` without calling the streamer (in bursts),
    so on_tick, called at every tick, must act (tick its bridge or send an event) at exactly
    the tick that next_tick named after the previous call, and at no other: through the
    first seconds (every stream's start), a ground station's heartbeat every second, and a
    throttle fault at 15.0234 s (its STATUSTEXT)."""
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.setblocking(False)
    streamer = serve.TelemetryStreamer([f"udpout:127.0.0.1:{gcs.getsockname()[1]}"])
    asker = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    acts = [0]
    acted_at: list[int] = []
    heard_at: list[int] = []
    wrong: list[tuple[int, int | None, bool]] = []
    predicted: list[int | None] = [None]

    def hook(fl: Flight) -> None:
        before = acts[0]
        streamer.on_tick(fl)
        bridge = streamer.bridge
        assert bridge is not None
        if not getattr(bridge, "_counted", False):  # count what the bridge is asked to do
            tick, text = bridge.tick, bridge.statustext

            def counted_tick(t: Any) -> int:
                acts[0] += 1
                heard = tick(t)
                if heard:
                    heard_at.append(round(t.time_s * 1000))
                return heard

            def counted_text(*a: Any, **kw: Any) -> None:
                acts[0] += 1
                text(*a, **kw)

            bridge.tick, bridge.statustext = counted_tick, counted_text  # type: ignore
            bridge._counted = True  # type: ignore[attr-defined]
        acted = acts[0] != before
        k = fl.sim.k
        if acted:
            acted_at.append(k)
        if predicted[0] is not None and acted != (k == predicted[0]):
            wrong.append((k, predicted[0], acted))
        nxt = predicted[0] = streamer.next_tick(fl)
        assert nxt > k
        if k % 1000 == 503:  # the ground station's heartbeat, between two bridge periods
            hb = asker.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                        0, 0, mavlink.MAV_STATE_ACTIVE)
            gcs.sendto(hb.pack(asker), bridge.local_addresses[0])
        while True:
            try:
                gcs.recv(65536)
            except BlockingIOError:
                break

    ms = load_mission(REPO / "missions" / "paper.toml")
    # the fault between two bridge periods: its event waits for the next one
    ms = replace(ms, duration_s=16.0, faults=(replace(ms.faults[0], at_s=15.0234),))
    try:
        fly(ms, "ccntsm-hsmo", keep_rows=False, on_tick=hook)
    finally:
        streamer.close()
        gcs.close()
    assert not wrong, f"ticks where on_tick and next_tick disagree (k, named, acted): {wrong[:5]}"
    # it acted on ~10 ticks a simulated second (10 Hz ATTITUDE, polling on its way) and ~1 more
    # after each heartbeat; at the period after the fault's tick (its STATUSTEXT is not held
    # back to a poll); never more than a poll apart
    assert 10 * 16 <= len(acted_at) <= 13 * 16
    assert 15030 in acted_at  # (neither a stream nor a poll is due then)
    gaps = [b - a for a, b in itertools.pairwise(acted_at)]
    assert max(gaps) <= round(serve.STREAMER_POLL_S / 0.001)  # a request waits at most a poll
    # every heartbeat was read (within a poll), and a tick that read something looks again at
    # the next bridge period: an exchange goes at the bridge's pace
    assert len(heard_at) == 16
    assert all(503 < h % 1000 <= 503 + round(serve.STREAMER_POLL_S / 0.001) for h in heard_at)
    assert all(h + 10 in acted_at for h in heard_at)
