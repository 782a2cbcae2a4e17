"""The mission protocol over lossy links and with odd ground stations (issue 31, item 5).

Each test runs over a seeded lossy link (``tests/lossy_link.py``: every message
dropped, duplicated, held back and delayed with its own random draws) at 0 %,
10 % and 30 % loss each way and several seeds, in simulated time: the bridge's
re-request timer runs on the vehicle's clock, so the outcome of a seed never
depends on the machine.  Every case starts from a *previous* mission uploaded
over a clean link and ends one of two ways, as the issue asks:

* a MISSION_ACK with the expected error, the previous mission intact on the
  vehicle and in a download; or
* the new mission complete on the vehicle and verified by a download over the
  same lossy link.

Never a half mission: after every simulated step the vehicle's stored mission,
and every mission it was ever given, must be one of the complete missions the
test allows (:class:`Watch`).

The ground stations retry 20 times without progress (the protocol recommends
5): at 30 % loss each way a round trip succeeds 49 % of the time, so 6 tries at
one download item all fail 1.8 % of the time, and a 20-item download would give
up on the ground station's side in one run of three — a limit of the ground
station, not of the vehicle under test.  With 20, one item fails 7e-7 of the time.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import pytest
from bridge_client import HOME_ALT_M, HOME_LAT_RAD, HOME_LON_RAD
from lossy_link import (
    MISSION,
    Behaviour,
    LinkProfile,
    LossyRig,
    Op,
    Station,
    WireItem,
    lossy,
)

from mavlink_bridge import BridgeConfig, MissionItem
from mavlink_bridge.mission import M

LAT0, LON0 = math.degrees(HOME_LAT_RAD), math.degrees(HOME_LON_RAD)
CLEAN = LinkProfile()
LOSSES = (0.0, 0.1, 0.3)
SEEDS = (1, 2, 3, 4)
LINKS = [pytest.param(loss, seed, id=f"loss{round(loss * 100)}-seed{seed}")
         for loss in LOSSES for seed in SEEDS]
GCS = {"retries": 20}  # see the module docstring
FRAME_REL_INT = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
FENCE = M.MAV_MISSION_TYPE_FENCE
VEHICLE_RETRIES = BridgeConfig().mission_retries

Signature = tuple[tuple[str, int, int, float], ...]


def mission(n: int, tag: int) -> list[WireItem]:
    """``n`` waypoints north of home; ``tag`` sets their longitude and altitude (which mission)."""
    return [WireItem(FRAME_REL_INT, M.MAV_CMD_NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0),
                     round((LAT0 + 0.001 * (i + 1)) * 1e7), round((LON0 + 0.0005 * tag) * 1e7),
                     100.0 + tag)
            for i in range(n)]


PREVIOUS = mission(3, 1)
NEW = mission(20, 2)


def wire_signature(items: list[WireItem]) -> Signature:
    """What the vehicle must hold for these waypoints: degE7 positions, altitude above home."""
    return tuple(("waypoint", it.x, it.y, round(it.z, 3)) for it in items)


def vehicle_signature(items: list[MissionItem]) -> Signature:
    """The vehicle's items in the terms of :func:`wire_signature` (radians, MSL → degE7, m)."""
    out = []
    for it in items:
        assert it.lat_rad is not None and it.lon_rad is not None and it.alt_msl_m is not None
        out.append((it.kind, round(math.degrees(it.lat_rad) * 1e7),
                    round(math.degrees(it.lon_rad) * 1e7), round(it.alt_msl_m - HOME_ALT_M, 3)))
    return tuple(out)


class Watch:
    """After every step: the vehicle holds, and was only ever given, a whole allowed mission."""

    def __init__(self, rig: LossyRig, *allowed: list[WireItem]) -> None:
        self.rig = rig
        self.allowed = {wire_signature(m) for m in allowed}
        self._seen = 0
        self.steps = 0

    def __call__(self) -> None:
        v = self.rig.vehicle
        held = vehicle_signature(v.mission)
        assert held in self.allowed, f"t = {v.t_s:.2f} s: the vehicle holds {len(held)} items " \
            f"that are no whole allowed mission"
        for t, what, items in v.events[self._seen:]:
            assert vehicle_signature(items) in self.allowed, \
                f"t = {t:.2f} s: the vehicle was given ({what}) {len(items)} items, no whole " \
                "allowed mission"
        self._seen = len(v.events)
        self.steps += 1

    def allow(self, *missions: list[WireItem]) -> None:
        self.allowed |= {wire_signature(m) for m in missions}


@pytest.fixture
def rig() -> Iterator[LossyRig]:
    r = LossyRig()
    yield r
    r.close()


def start(rig: LossyRig, loss: float, seed: int, name: str = "A", sysid: int = 255,
          previous: list[WireItem] | None = PREVIOUS) -> Station:
    """A ground station; ``previous`` uploaded over a clean link first, then the link goes lossy."""
    st = rig.station(name, up=CLEAN, down=CLEAN, seed=seed, sysid=sysid, **GCS)
    if previous is not None:
        op = rig.finish(st.client.upload(previous, rig.now_s), "the previous mission's upload")
        assert op.result == M.MAV_MISSION_ACCEPTED
        assert vehicle_signature(rig.vehicle.mission) == wire_signature(previous)
    st.up.profile = st.down.profile = lossy(loss)
    return st


def download(rig: LossyRig, st: Station, mission_type: int = MISSION) -> list[WireItem]:
    """Download over ``st``'s (lossy) link; it must complete."""
    op = rig.finish(st.client.download(rig.now_s, mission_type), f"{st.name}'s download")
    assert op.result == M.MAV_MISSION_ACCEPTED and not op.protocol_errors, op
    assert op.count == len(op.items)
    return [WireItem.of(m) for m in op.items]


def verify(rig: LossyRig, st: Station, want: list[WireItem]) -> None:
    """The vehicle holds exactly ``want``, and a download over the lossy link says so."""
    assert vehicle_signature(rig.vehicle.mission) == wire_signature(want)
    assert download(rig, st) == want


def assert_lossy(loss: float, *stations: Station) -> None:
    """At a loss above 0 the link did lose messages (the test exercised what it says)."""
    if loss > 0.0:
        assert sum(st.up.dropped + st.down.dropped for st in stations) > 0


def heard_request(st: Station, seq: int) -> bool:
    """The vehicle has sent ``st`` a MISSION_REQUEST(_INT) for ``seq`` (whether it arrived)."""
    return any(m.get_type().startswith("MISSION_REQUEST") and m.seq == seq for _, m in st.heard)


def upload(rig: LossyRig, st: Station, items: list[WireItem], **kw: Any) -> Op:
    op = rig.finish(st.client.upload(items, rig.now_s, **kw), f"{st.name}'s upload")
    assert not op.protocol_errors, op.protocol_errors
    return op


# ----------------------------------------------------------------------------- uploads


@pytest.mark.parametrize(("loss", "seed"), LINKS)
def test_upload_and_download_complete_through_timeouts_and_retries(
        rig: LossyRig, loss: float, seed: int) -> None:
    a = start(rig, loss, seed)
    rig.checks.append(Watch(rig, PREVIOUS, NEW))
    op = upload(rig, a, NEW)
    assert op.result == M.MAV_MISSION_ACCEPTED
    assert rig.vehicle.events[-1][1] == "load" and len(rig.vehicle.events) == 2  # once
    verify(rig, a, NEW)
    assert_lossy(loss, a)


BEHAVIOURS = [pytest.param(Behaviour(twice=True), id="twice"),
              pytest.param(Behaviour(ahead=True), id="next-first"),
              pytest.param(Behaviour(stale=True), id="previous-first")]


@pytest.mark.parametrize("behaviour", BEHAVIOURS)
@pytest.mark.parametrize(("loss", "seed"), LINKS)
def test_duplicate_and_out_of_order_items_still_make_the_whole_mission(
        rig: LossyRig, loss: float, seed: int, behaviour: Behaviour) -> None:
    a = start(rig, loss, seed)
    rig.checks.append(Watch(rig, PREVIOUS, NEW))
    assert upload(rig, a, NEW, behaviour=behaviour).result == M.MAV_MISSION_ACCEPTED
    verify(rig, a, NEW)


@pytest.mark.parametrize(("loss", "seed"), LINKS)
def test_count_zero_clears_the_mission(rig: LossyRig, loss: float, seed: int) -> None:
    a = start(rig, loss, seed)
    rig.checks.append(Watch(rig, PREVIOUS, []))
    assert upload(rig, a, []).result == M.MAV_MISSION_ACCEPTED
    verify(rig, a, [])


@pytest.mark.parametrize("count", [BridgeConfig().mission_capacity + 1, 65535])
@pytest.mark.parametrize(("loss", "seed"), LINKS)
def test_count_beyond_the_limit_is_refused_and_the_mission_kept(
        rig: LossyRig, loss: float, seed: int, count: int) -> None:
    a = start(rig, loss, seed)
    rig.checks.append(Watch(rig, PREVIOUS))
    op = upload(rig, a, NEW, count=count)
    assert op.result == M.MAV_MISSION_NO_SPACE
    assert not any(m.get_type() == "MISSION_REQUEST_INT" for t, m in a.heard
                   if t >= op.started_s)  # refused at the count: no item was asked for
    assert a.said(f"mission of {count} items refused: at most")
    verify(rig, a, PREVIOUS)


@pytest.mark.parametrize(("loss", "seed"), LINKS)
def test_a_late_refused_item_ends_the_upload_and_keeps_the_mission(
        rig: LossyRig, loss: float, seed: int) -> None:
    a = start(rig, loss, seed)
    rig.checks.append(Watch(rig, PREVIOUS))
    bad = [*NEW[:-1], WireItem(FRAME_REL_INT, M.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, 0.0),
                               NEW[-1].x, NEW[-1].y, 100.0)]
    assert upload(rig, a, bad).result == M.MAV_MISSION_UNSUPPORTED
    assert a.said("item 19 (NAV_LAND) refused: not supported")
    verify(rig, a, PREVIOUS)


# ----------------------------------------------------------------------------- mission types


@pytest.mark.parametrize(("loss", "seed"), LINKS)
def test_mismatched_mission_types(rig: LossyRig, loss: float, seed: int) -> None:
    a = start(rig, loss, seed)
    rig.checks.append(Watch(rig, PREVIOUS))
    # a fence upload: not supported; the mission is not touched
    assert upload(rig, a, NEW, mission_type=FENCE).result == M.MAV_MISSION_UNSUPPORTED
    # a mission upload whose item 5 says it is a fence item: the upload ends there
    op = upload(rig, a, NEW, behaviour=Behaviour(item_types=((5, FENCE),)))
    assert op.result == M.MAV_MISSION_INVALID
    assert a.said("item 5 refused: its mission_type 1 is not that of the upload")
    # the fence list is empty, clearing it leaves the mission alone
    assert download(rig, a, FENCE) == []
    op = rig.finish(a.client.clear(rig.now_s, FENCE), "fence clear")
    assert op.result == M.MAV_MISSION_ACCEPTED
    verify(rig, a, PREVIOUS)


@pytest.mark.parametrize(("loss", "seed"), LINKS)
def test_a_fence_count_of_zero_does_not_cancel_a_mission_upload(
        rig: LossyRig, loss: float, seed: int) -> None:
    a = start(rig, loss, seed)
    b = start(rig, loss, seed + 100, "B", sysid=254, previous=None)
    rig.checks.append(Watch(rig, PREVIOUS, NEW))
    up = a.client.upload(NEW, rig.now_s)
    rig.run_until(lambda: heard_request(a, 5), "A's upload reaching item 5")
    fence = rig.finish(b.client.upload([], rig.now_s, mission_type=FENCE), "B's fence count 0")
    assert fence.result == M.MAV_MISSION_ACCEPTED
    assert rig.finish(up, "A's upload").result == M.MAV_MISSION_ACCEPTED
    verify(rig, a, NEW)


# ----------------------------------------------------------------------------- clear mid-upload


@pytest.mark.parametrize(("loss", "seed"), LINKS)
def test_clear_all_from_the_uploader_mid_upload(rig: LossyRig, loss: float, seed: int) -> None:
    a = start(rig, loss, seed)
    rig.checks.append(Watch(rig, PREVIOUS, []))  # never NEW, not even in part
    up = a.client.upload(NEW, rig.now_s)
    rig.run_until(lambda: heard_request(a, 8), "the upload reaching item 8")
    clear = rig.finish(a.client.clear(rig.now_s), "the clear")
    assert clear.result == M.MAV_MISSION_ACCEPTED and up.done and up.result is None
    rig.run_for(2.0)  # items still on the link arrive after the clear: nothing comes of them
    kinds = [what for _, what, _ in rig.vehicle.events]
    # the previous mission, then the clear (more than once if the link lost its ACK or
    # duplicated it: a clear is idempotent)
    assert kinds[0] == "load" and set(kinds[1:]) == {"clear"}
    verify(rig, a, [])


@pytest.mark.parametrize(("loss", "seed"), LINKS)
def test_clear_all_from_another_station_mid_upload(rig: LossyRig, loss: float, seed: int) -> None:
    a = start(rig, loss, seed)
    b = start(rig, loss, seed + 100, "B", sysid=254, previous=None)
    rig.checks.append(Watch(rig, PREVIOUS, NEW, []))
    up = a.client.upload(NEW, rig.now_s)
    rig.run_until(lambda: heard_request(a, 8), "A's upload reaching item 8")
    clear = rig.finish(b.client.clear(rig.now_s), "B's clear")
    assert rig.finish(up, "A's upload").result == M.MAV_MISSION_ACCEPTED  # not disturbed
    kinds = [what for _, what, _ in rig.vehicle.events]
    if loss == 0.0:
        assert clear.result == M.MAV_MISSION_DENIED and b.said(
            "MISSION_CLEAR_ALL from 254/190 refused: an upload from 255/190 is in progress")
    if clear.result == M.MAV_MISSION_DENIED:
        assert kinds == ["load", "load"]
        verify(rig, a, NEW)
    else:
        # B's clear (or its DENIED) was lost, and the clear, sent again, came after A's
        # upload: cleared then
        assert clear.result == M.MAV_MISSION_ACCEPTED
        assert kinds[:2] == ["load", "load"] and set(kinds[2:]) == {"clear"}
        verify(rig, a, [])


# ----------------------------------------------------------------------------- two stations


@pytest.mark.parametrize("b_starts_at_item", [0, 6])
@pytest.mark.parametrize(("loss", "seed"), LINKS)
def test_two_ground_stations_uploading_at_once(
        rig: LossyRig, loss: float, seed: int, b_starts_at_item: int) -> None:
    a = start(rig, loss, seed)
    b = start(rig, loss, seed + 100, "B", sysid=254, previous=None)
    mission_b = mission(12, 3)
    rig.checks.append(Watch(rig, PREVIOUS, NEW, mission_b))
    up_a = a.client.upload(NEW, rig.now_s)
    if b_starts_at_item:
        rig.run_until(lambda: heard_request(a, b_starts_at_item), "A's upload under way")
    up_b = b.client.upload(mission_b, rig.now_s)
    rig.run_until(lambda: up_a.done and up_b.done, "both uploads ending")
    assert not up_a.protocol_errors and not up_b.protocol_errors
    results = {up_a.result, up_b.result}
    assert results <= {M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_DENIED}, results
    assert M.MAV_MISSION_ACCEPTED in results
    # each mission reached the vehicle whole exactly when its upload was accepted; the last
    # one loaded is the one it holds, and both stations download it
    loaded = [vehicle_signature(items) for _, what, items in rig.vehicle.events[1:]]
    for op, items in ((up_a, NEW), (up_b, mission_b)):
        assert loaded.count(wire_signature(items)) == (op.result == M.MAV_MISSION_ACCEPTED)
    held = NEW if loaded[-1] == wire_signature(NEW) else mission_b
    if up_a.result == up_b.result:  # both accepted: the later one's DENIED was lost, it retried
        assert loss > 0.0
    verify(rig, a, held)
    verify(rig, b, held)


# ----------------------------------------------------------------------------- the ends


@pytest.mark.parametrize(("loss", "seed"), LINKS)
def test_the_vehicle_gives_up_on_a_silent_ground_station(
        rig: LossyRig, loss: float, seed: int) -> None:
    a = start(rig, loss, seed)
    rig.checks.append(Watch(rig, PREVIOUS))
    a.client.upload(NEW, rig.now_s)
    rig.run_until(lambda: heard_request(a, 5), "the upload reaching item 5")
    a.client.silent = True  # before request 5 can arrive: item 5 never comes
    cancelled = lambda: any(m.get_type() == "MISSION_ACK"  # noqa: E731
                            and m.type == M.MAV_MISSION_OPERATION_CANCELLED for _, m in a.heard)
    rig.run_until(cancelled, "the vehicle giving up")
    requests = [t for t, m in a.heard if m.get_type() == "MISSION_REQUEST_INT" and m.seq == 5]
    assert len(requests) == 1 + VEHICLE_RETRIES
    assert a.said("mission upload timed out waiting for item 5 of 20; previous mission kept")
    rig.run_for(1.0)  # what is still on the link reaches a station that is not listening
    a.client.silent = False
    verify(rig, a, PREVIOUS)


@pytest.mark.parametrize(("loss", "seed"), LINKS)
def test_the_ground_station_cancels_its_upload(rig: LossyRig, loss: float, seed: int) -> None:
    a = start(rig, loss, seed)
    rig.checks.append(Watch(rig, PREVIOUS))
    op = a.client.upload(NEW, rig.now_s)
    rig.run_until(lambda: heard_request(a, 5), "the upload reaching item 5")
    a.client.cancel(rig.now_s)  # if lost, the next request is answered with the same
    rig.run_until(lambda: a.said("mission upload cancelled by the ground station"),
                  "the vehicle ending the upload")
    assert op.result == M.MAV_MISSION_OPERATION_CANCELLED
    verify(rig, a, PREVIOUS)


def _first_ack_lost(st: Station) -> None:
    lost: list[Any] = []

    def drop(msg: Any) -> bool:
        if msg.get_type() == "MISSION_ACK" and not lost:
            lost.append(msg)
            return True
        return False

    st.down.drop_if = drop


@pytest.mark.parametrize(("loss", "seed"), LINKS)
def test_a_lost_final_ack_is_sent_again(rig: LossyRig, loss: float, seed: int) -> None:
    a = start(rig, loss, seed)
    rig.checks.append(Watch(rig, PREVIOUS, NEW))
    _first_ack_lost(a)
    op = upload(rig, a, NEW)
    assert op.result == M.MAV_MISSION_ACCEPTED
    acks = [m for t, m in a.heard if m.get_type() == "MISSION_ACK" and t >= op.started_s]
    assert len(acks) >= 2 and {m.type for m in acks} == {M.MAV_MISSION_ACCEPTED}
    if loss == 0.0:
        assert op.resends == 1 and len(acks) == 2  # the last item once more, the ACK again
    verify(rig, a, NEW)


@pytest.mark.parametrize(("loss", "seed"), LINKS)
def test_a_lost_refusal_is_sent_again(rig: LossyRig, loss: float, seed: int) -> None:
    a = start(rig, loss, seed)
    rig.checks.append(Watch(rig, PREVIOUS))
    _first_ack_lost(a)
    bad = [*NEW[:3], WireItem(FRAME_REL_INT, M.MAV_CMD_DO_SET_SERVO, (1.0, 1500.0, 0.0, 0.0),
                              0, 0, 0.0), *NEW[4:]]
    op = upload(rig, a, bad)
    assert op.result == M.MAV_MISSION_UNSUPPORTED
    if loss == 0.0:
        assert op.resends == 1
    verify(rig, a, PREVIOUS)


@pytest.mark.parametrize(("loss", "seed"), LINKS)
def test_a_request_beyond_the_mission_gets_an_error(rig: LossyRig, loss: float, seed: int) -> None:
    a = start(rig, loss, seed)
    rig.checks.append(Watch(rig, PREVIOUS))
    for seq in (len(PREVIOUS), 999):
        op = rig.finish(a.client.request(seq, rig.now_s), f"the request for item {seq}")
        assert op.result == M.MAV_MISSION_INVALID_SEQUENCE and op.items == []
    op = rig.finish(a.client.request(len(PREVIOUS) - 1, rig.now_s), "the last item")
    assert [WireItem.of(m) for m in op.items] == PREVIOUS[-1:]
    verify(rig, a, PREVIOUS)
