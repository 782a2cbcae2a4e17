"""The mission protocol, navigation commands, modes and the link-loss failsafe, in lockstep.

A pymavlink ground station talks to the bridge over loopback UDP; the test
ticks the bridge itself (the fake vehicle's simulated time advances 20 ms a
tick), so every step is deterministic and runs far faster than real time.
The evidence is what the ground station received and what the fake vehicle
was asked to do (its ``mission`` and ``nav_calls``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from bridge_client import HOME_ALT_M, HOME_LAT_RAD, HOME_LON_RAD, FakeVehicle
from pymavlink import mavutil

from mavlink_bridge import BridgeConfig, MavlinkBridge, MissionItem

M = mavutil.mavlink
DT_S = 0.02
LAT0, LON0 = math.degrees(HOME_LAT_RAD), math.degrees(HOME_LON_RAD)
NAN = math.nan


def _seq_is(seq: int) -> Callable[[Any], bool]:
    return lambda m: bool(m.seq == seq)


class Rig:
    """Bridge + fake vehicle + pymavlink GCS, stepped together by the test."""

    def __init__(self, config: BridgeConfig | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.vehicle = FakeVehicle()
        self.bridge = MavlinkBridge(self.vehicle, ["udpin:127.0.0.1:0"], config=config,
                                    clock=clock)
        port = self.bridge.local_addresses[0][1]
        self.gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                              source_component=190, dialect="common")
        self.mav = self.gcs.mav
        self.msgs: list[Any] = []
        self.heartbeats = True  # a GCS heartbeat every simulated second
        self._next_hb_s = 0.0
        self.run(5)

    def run(self, ticks: int, until: Callable[[Any], bool] | None = None) -> Any:
        """Tick ``ticks`` times (or until a received message satisfies ``until``)."""
        for _ in range(ticks):
            v = self.vehicle
            if self.heartbeats and v.t_s >= self._next_hb_s:
                self.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self._next_hb_s = v.t_s + 1.0
            v.step(DT_S)
            self.bridge.tick(v.telemetry())
            while (m := self.gcs.recv_match(blocking=False)) is not None:
                if m.get_type() == "BAD_DATA":
                    continue
                self.msgs.append(m)
                if until is not None and until(m):
                    return m
        return None

    def wait(self, mtype: str, cond: Callable[[Any], bool] = lambda m: True,
             ticks: int = 100) -> Any:
        m = self.run(ticks, lambda m: m.get_type() == mtype and cond(m))
        assert m is not None, f"no {mtype} within {ticks} ticks"
        return m

    def texts(self) -> list[str]:
        """The STATUSTEXTs received so far, chunks joined (after a few more ticks)."""
        self.run(3)
        out: list[str] = []
        chunks: dict[int, str] = {}
        for m in self.msgs:
            if m.get_type() != "STATUSTEXT":
                continue
            if m.id == 0:
                out.append(m.text)
                continue
            chunks[m.id] = chunks.get(m.id, "") + m.text
            if len(m.text) < 50:
                out.append(chunks.pop(m.id))
        return out

    def command(self, command: int, *params: float) -> Any:
        p = [*params, *[0.0] * (7 - len(params))]
        self.mav.command_long_send(1, 1, command, 0, *p)
        return self.wait("COMMAND_ACK", lambda m: m.command == command)

    def command_int(self, command: int, frame: int, p1: float, p2: float, p3: float, p4: float,
                    x: int, y: int, z: float) -> Any:
        self.mav.command_int_send(1, 1, frame, command, 0, 0, p1, p2, p3, p4, x, y, z)
        return self.wait("COMMAND_ACK", lambda m: m.command == command)

    def upload(self, items: list[tuple[Any, ...]], legacy: bool = False) -> Any:
        """Upload (frame, command, p1..p4, x, y, z) items; x/y degrees.  The final MISSION_ACK."""
        self.mav.mission_count_send(1, 1, len(items))
        while True:
            req = self.run(100, lambda m: m.get_type() in (
                "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"))
            assert req is not None, "no MISSION_REQUEST(_INT) or MISSION_ACK"
            if req.get_type() == "MISSION_ACK":
                return req
            assert (req.get_type() == "MISSION_REQUEST") == (legacy and req.seq > 0), req
            frame, cmd, p1, p2, p3, p4, x, y, z = items[req.seq]
            current = 1 if req.seq == 0 else 0
            if legacy:
                self.mav.mission_item_send(1, 1, req.seq, frame, cmd, current, 1, p1, p2, p3,
                                           p4, x, y, z)
            else:
                self.mav.mission_item_int_send(1, 1, req.seq, frame, cmd, current, 1, p1, p2,
                                               p3, p4, round(x * 1e7), round(y * 1e7), z)

    def download(self) -> list[Any]:
        self.mav.mission_request_list_send(1, 1)
        count = self.wait("MISSION_COUNT").count
        out = []
        for seq in range(count):
            self.mav.mission_request_int_send(1, 1, seq)
            out.append(self.wait("MISSION_ITEM_INT", _seq_is(seq)))
        self.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED)
        return out

    def close(self) -> None:
        self.bridge.close()
        self.gcs.close()


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    yield r
    r.close()


REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT
HOME_ITEM = (M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, LAT0, LON0, HOME_ALT_M)
D_LAT = 0.005  # about 556 m


def _square() -> list[tuple[Any, ...]]:
    """A MAVProxy-style mission: home slot, speed, three waypoints, a loiter, a jump, RTL."""
    return [
        HOME_ITEM,
        (M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, 0, 24.0, -1, 0, 0, 0, 0),
        (REL, M.MAV_CMD_NAV_WAYPOINT, 0, 40.0, 0, 0, LAT0 + D_LAT, LON0, 120.0),
        (REL, M.MAV_CMD_NAV_WAYPOINT, 0, 0, 25.0, NAN, LAT0 + D_LAT, LON0 + D_LAT, 130.0),
        (M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_LOITER_TURNS, 2, 0, -90.0, 0, LAT0, LON0 + D_LAT,
         HOME_ALT_M + 110.0),
        (REL, M.MAV_CMD_NAV_LOITER_TIME, 30, 0, 0, 0, 0, 0, 100.0),  # 0, 0: where it is
        (M.MAV_FRAME_MISSION, M.MAV_CMD_DO_JUMP, 2, 1, 0, 0, 0, 0, 0),
        (M.MAV_FRAME_MISSION, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0),
    ]


def test_upload_is_converted_for_the_vehicle_and_downloads_back(rig: Rig) -> None:
    items = _square()
    ack = rig.upload(items)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    got = rig.vehicle.mission
    assert [it.kind for it in got] == ["change_speed", "waypoint", "waypoint", "loiter_turns",
                                       "loiter_time", "jump", "rtl"]  # the home slot not flown
    assert got[0].speed_mps == 24.0
    wp = got[1]
    # degE7 → radians (to the 1e-7° of the integer encoding), relative altitude → MSL
    assert wp.lat_rad == pytest.approx(math.radians(LAT0 + D_LAT), abs=math.radians(1e-7))
    assert wp.lon_rad == pytest.approx(HOME_LON_RAD, abs=math.radians(1e-7))
    assert wp.alt_msl_m == pytest.approx(HOME_ALT_M + 120.0)
    assert (wp.acceptance_m, wp.pass_by_m) == (40.0, 0.0)
    assert got[2].pass_by_m == 25.0 and got[2].alt_msl_m == pytest.approx(HOME_ALT_M + 130.0)
    turns = got[3]
    assert (turns.turns, turns.radius_m, turns.alt_msl_m) == (2.0, -90.0, HOME_ALT_M + 110.0)
    assert got[4].lat_rad is None and got[4].time_s == 30.0  # loiter where it is
    # DO_JUMP to MAVLink seq 2 = the vehicle's item 1 (seq - 1 with the home slot)
    assert (got[5].jump_to, got[5].repeat) == (1, 1)
    assert any("8 items accepted (item 0 is the home slot" in t for t in rig.texts())
    down = rig.download()
    assert [(m.seq, m.command, m.frame) for m in down] == [
        (i, it[1], it[0]) for i, it in enumerate(items)]
    assert [round(m.x) for m in down] == [round(it[6] * 1e7) for it in items]


def test_legacy_mission_item_upload_is_asked_with_mission_request(rig: Rig) -> None:
    items = [(REL, M.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, LAT0 + D_LAT, LON0, 100.0),
             (REL, M.MAV_CMD_NAV_LOITER_UNLIM, 0, 0, 60.0, 0, LAT0, LON0, 100.0)]
    ack = rig.upload(items, legacy=True)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert [it.kind for it in rig.vehicle.mission] == ["waypoint", "loiter_unlim"]
    assert rig.vehicle.mission[1].radius_m == 60.0
    assert rig.bridge._mission.offset == 0  # seq 0 in a relative frame is a real item


def _wp(**kw: Any) -> tuple[Any, ...]:
    d = dict(frame=REL, cmd=M.MAV_CMD_NAV_WAYPOINT, p1=0.0, p2=0.0, p3=0.0, p4=0.0,
             x=LAT0 + D_LAT, y=LON0, z=100.0)
    d.update(kw)
    return tuple(d.values())


BAD = [
    pytest.param([_wp(cmd=M.MAV_CMD_NAV_LAND)], M.MAV_MISSION_UNSUPPORTED,
                 "item 0 (NAV_LAND) refused: not supported", id="unknown-item"),
    pytest.param([_wp(), _wp(cmd=M.MAV_CMD_DO_SET_SERVO)], M.MAV_MISSION_UNSUPPORTED,
                 "item 1 (DO_SET_SERVO) refused", id="unknown-do-item"),
    pytest.param([_wp(frame=M.MAV_FRAME_GLOBAL_TERRAIN_ALT)], M.MAV_MISSION_UNSUPPORTED_FRAME,
                 "terrain", id="terrain-frame"),
    pytest.param([_wp(frame=M.MAV_FRAME_LOCAL_NED)], M.MAV_MISSION_UNSUPPORTED_FRAME,
                 "frame 1 not supported", id="local-frame"),
    pytest.param([_wp(z=NAN)], M.MAV_MISSION_INVALID_PARAM7, "altitude nan", id="nan-alt"),
    pytest.param([_wp(p2=-5.0)], M.MAV_MISSION_INVALID_PARAM2, "acceptance", id="neg-accept"),
    pytest.param([_wp(x=0.0, y=0.0)], M.MAV_MISSION_INVALID_PARAM5_X, "needs its latitude",
                 id="waypoint-without-position"),
    pytest.param([_wp(), _wp(cmd=M.MAV_CMD_DO_JUMP, p1=7, p2=1)], M.MAV_MISSION_INVALID_PARAM1,
                 "jump to 7 is a missing item", id="jump-to-missing"),
    pytest.param([_wp(cmd=M.MAV_CMD_DO_CHANGE_SPEED, p1=7, p2=3)], M.MAV_MISSION_INVALID_PARAM1,
                 "speed type (param1) 7 is not 0, 1, 2 or 3", id="unknown-speed-type"),
    pytest.param([_wp(cmd=M.MAV_CMD_DO_CHANGE_SPEED, p1=1, p2=-3)], M.MAV_MISSION_INVALID_PARAM2,
                 "ground speed (param2) -3 must be > 0, -1 (no change) or -2 (the default)",
                 id="negative-ground-speed"),
    pytest.param([_wp(cmd=M.MAV_CMD_DO_CHANGE_SPEED, p1=0, p2=25, p3=250)],
                 M.MAV_MISSION_INVALID_PARAM3, "throttle (param3) 250 must be in [0, 100] %",
                 id="throttle-beyond-100"),
    pytest.param([_wp(z=5000.0)], M.MAV_MISSION_INVALID_PARAM7, "item 0: altitude 5488.0 m",
                 id="alt-outside-envelope"),
    pytest.param([_wp(cmd=M.MAV_CMD_NAV_LOITER_TURNS, p1=0)], M.MAV_MISSION_INVALID_PARAM1,
                 "param1 0 must be > 0", id="zero-turns"),
]



def test_a_ground_speed_item_goes_to_the_vehicle_as_one_and_downloads_back(rig: Rig) -> None:
    """MAVSDK's mission items carry their speed as DO_CHANGE_SPEED speed type 1 (ground
    speed), throttle −1: the upload is accepted, the vehicle gets a change_speed with the
    ground speed (its airspeed is the vehicle's to find, when the item is reached), and the
    download gives back what was sent."""
    items = [(M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, 1, 22.0, -1, 0, 0, 0, 0),
             (REL, M.MAV_CMD_NAV_WAYPOINT, 0, 40.0, 0, 0, LAT0 + D_LAT, LON0, 120.0)]
    assert rig.upload(items).type == M.MAV_MISSION_ACCEPTED
    speed = rig.vehicle.mission[0]
    assert speed.kind == "change_speed"
    assert speed.ground_speed_mps == 22.0 and speed.speed_mps is None
    got = rig.download()
    assert (got[0].command, got[0].param1, got[0].param2) == (M.MAV_CMD_DO_CHANGE_SPEED, 1.0,
                                                              22.0)


def test_every_speed_type_a_ground_tool_sends_is_accepted_and_what_is_not_flown_named(
        rig: Rig) -> None:
    """DO_CHANGE_SPEED as QGroundControl, MAVProxy and MAVSDK build it — a climb or descent
    speed (types 2, 3), a throttle, a speed of -1 (no change) or -2 (the default) — is
    accepted with the rest of the mission: the vehicle gets the part it flies, and the part
    it does not is named (announced when the item is reached)."""
    cs = M.MAV_CMD_DO_CHANGE_SPEED
    items = [(M.MAV_FRAME_MISSION, cs, 2, 3.0, -1, 0, 0, 0, 0),
             (M.MAV_FRAME_MISSION, cs, 0, 26.0, 60, 0, 0, 0, 0),
             (M.MAV_FRAME_MISSION, cs, 0, -2.0, -1, 0, 0, 0, 0),
             (M.MAV_FRAME_MISSION, cs, 1, -2.0, -1, 0, 0, 0, 0),
             (M.MAV_FRAME_MISSION, cs, 3, -1.0, -1, 0, 0, 0, 0),
             (REL, M.MAV_CMD_NAV_WAYPOINT, 0, 40.0, 0, 0, LAT0 + D_LAT, LON0, 120.0)]
    assert rig.upload(items).type == M.MAV_MISSION_ACCEPTED
    got = [(it.speed_mps, it.ground_speed_mps, it.reset, it.unflown)
           for it in rig.vehicle.mission[:5]]
    assert got == [(None, None, "", "climb speed 3 m/s"),
                   (26.0, None, "", "throttle 60 %"),
                   (None, None, "airspeed", ""),
                   (None, None, "ground_speed", ""),
                   (None, None, "", "no change (descent speed -1)")]


@pytest.mark.parametrize(("items", "code", "text"), BAD)
def test_bad_mission_is_refused_with_its_code_and_the_old_one_kept(
        rig: Rig, items: list[tuple[Any, ...]], code: int, text: str) -> None:
    good = [_wp(), _wp(cmd=M.MAV_CMD_NAV_LOITER_UNLIM, x=LAT0, y=LON0)]
    assert rig.upload(good).type == M.MAV_MISSION_ACCEPTED
    before = list(rig.vehicle.mission)
    ack = rig.upload(items)
    assert ack.type == code, (ack, rig.texts()[-3:])
    rig.run(3)
    refusal = [t for t in rig.texts() if "refused" in t]
    assert refusal and text in refusal[-1] and "previous mission kept" in refusal[-1], refusal
    assert rig.vehicle.mission == before
    assert [m.command for m in rig.download()] == [it[1] for it in good]


def test_nan_coordinates_of_a_legacy_item_are_refused(rig: Rig) -> None:
    ack = rig.upload([_wp(x=NAN)], legacy=True)
    assert ack.type == M.MAV_MISSION_INVALID_PARAM5_X
    assert rig.vehicle.mission == []


def test_too_many_items_are_refused_at_the_count(rig: Rig) -> None:
    n = BridgeConfig().mission_capacity + 1
    rig.mav.mission_count_send(1, 1, n)
    ack = rig.wait("MISSION_ACK")
    assert ack.type == M.MAV_MISSION_NO_SPACE
    rig.run(2)
    assert any(f"mission of {n} items refused: at most {n - 1}" in t for t in rig.texts())


def test_mission_start_current_and_reached(rig: Rig) -> None:
    assert rig.upload(_square()).type == M.MAV_MISSION_ACCEPTED
    v = rig.vehicle
    assert rig.command(M.MAV_CMD_MISSION_START, 0, 0).result == M.MAV_RESULT_ACCEPTED
    assert v.mode == "AUTO" and ("start", 0) in v.nav_calls  # seq 0 (home slot) → first item
    cur = rig.wait("MISSION_CURRENT", lambda m: m.seq == 1 and m.mission_state == 3,
                   ticks=100)  # MISSION_STATE_ACTIVE
    assert cur.total == 8 and cur.mission_mode == 1
    v.reach(0)
    reached = rig.wait("MISSION_ITEM_REACHED")
    assert reached.seq == 1
    assert rig.wait("MISSION_CURRENT", lambda m: m.seq == 2)
    # MISSION_SET_CURRENT seq 4 → the vehicle's item 3; a missing item is refused, named
    rig.mav.mission_set_current_send(1, 1, 4)
    assert rig.wait("MISSION_CURRENT", lambda m: m.seq == 4) and v.current == 3
    rig.mav.mission_set_current_send(1, 1, 42)
    rig.run(5)
    assert any("MISSION_SET_CURRENT refused: no item 42 (items 0..7)" in t for t in rig.texts())
    assert v.current == 3
    ack = rig.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 2)
    assert ack.result == M.MAV_RESULT_ACCEPTED and v.current == 1
    assert rig.command(M.MAV_CMD_MISSION_START, 99).result == M.MAV_RESULT_DENIED


def test_mission_start_without_a_mission_is_denied(rig: Rig) -> None:
    ack = rig.command(M.MAV_CMD_MISSION_START, 0, 0)
    assert ack.result == M.MAV_RESULT_DENIED
    rig.run(2)
    assert any("no mission loaded" in t for t in rig.texts())


@pytest.mark.parametrize(("custom", "mode"), [(15, "GUIDED"), (10, "AUTO"), (12, "LOITER"),
                                               (11, "RTL")])
def test_ardupilot_custom_modes_are_set_and_reported(rig: Rig, custom: int, mode: str) -> None:
    assert rig.upload([_wp()]).type == M.MAV_MISSION_ACCEPTED  # AUTO needs a mission
    flags = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert rig.command(M.MAV_CMD_DO_SET_MODE, flags, custom).result == M.MAV_RESULT_ACCEPTED
    assert rig.vehicle.mode == mode
    hb = rig.wait("HEARTBEAT", lambda m: m.custom_mode == custom, ticks=200)
    assert mavutil.mode_string_v10(hb) == mode
    rig.command(M.MAV_CMD_DO_SET_MODE, flags, 15)  # back to GUIDED, then the SET_MODE message
    rig.mav.set_mode_send(1, flags, custom)
    rig.run(3)
    assert rig.vehicle.mode == mode


def test_unknown_modes_are_denied(rig: Rig) -> None:
    flags = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    for custom in (0, 5, 13):  # MANUAL, FBWA, TAKEOFF
        assert rig.command(M.MAV_CMD_DO_SET_MODE, flags, custom).result == M.MAV_RESULT_DENIED
    assert rig.vehicle.mode == "GUIDED"


def test_navigation_commands(rig: Rig) -> None:
    v = rig.vehicle
    assert rig.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == M.MAV_RESULT_ACCEPTED
    assert v.mode == "RTL"
    assert rig.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 0).result == M.MAV_RESULT_ACCEPTED
    assert v.paused
    assert rig.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 1).result == M.MAV_RESULT_ACCEPTED
    assert not v.paused
    assert rig.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 2).result == M.MAV_RESULT_DENIED
    # NAV_LOITER_UNLIM without a position: loiter here, radius p3
    assert rig.command(M.MAV_CMD_NAV_LOITER_UNLIM, 0, 0, -70.0).result == M.MAV_RESULT_ACCEPTED
    assert v.mode == "LOITER" and v.nav_calls[-1] == ("loiter", -70.0)
    # … with one (COMMAND_INT, relative altitude): go there and loiter
    ack = rig.command_int(M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                          0, 0, 80.0, NAN, round((LAT0 + D_LAT) * 1e7), round(LON0 * 1e7), 150.0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    _, lat, lon, alt, radius = v.nav_calls[-1]
    assert (math.degrees(lat), math.degrees(lon)) == pytest.approx((LAT0 + D_LAT, LON0), abs=1e-7)
    assert (alt, radius, v.mode) == (HOME_ALT_M + 150.0, 80.0, "GUIDED")


def test_reposition_goes_to_the_point_and_bad_points_are_denied(rig: Rig) -> None:
    v = rig.vehicle
    x, y = round((LAT0 + 0.01) * 1e7), round((LON0 - 0.01) * 1e7)
    ack = rig.command_int(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_INT, -1, 1, 0, NAN, x, y,
                          HOME_ALT_M + 120.0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert v.nav_calls[-1][0] == "goto" and v.nav_calls[-1][3] == HOME_ALT_M + 120.0
    # NaN altitude: the altitude target is kept
    rig.command_int(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_INT, -1, 1, 0, NAN, x, y, NAN)
    assert v.nav_calls[-1][3] is None
    calls = len(v.nav_calls)
    for lat_e7, z in ((910_000_000, 100.0), (x, 9000.0)):  # latitude 91°, far above the ceiling
        ack = rig.command_int(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_INT, -1, 1, 0, NAN,
                              lat_e7, y, z)
        assert ack.result == M.MAV_RESULT_DENIED
    assert len(v.nav_calls) == calls  # nothing changed
    rig.run(3)
    assert any("latitude 91.0 is not in [-90, 90]" in t for t in rig.texts())


def test_guided_mission_item_goes_to_the_point(rig: Rig) -> None:
    """QGroundControl's and MAVProxy's ArduPilot "fly to here": MISSION_ITEM_INT, current = 2."""
    v = rig.vehicle
    rig.mav.mission_item_int_send(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                  M.MAV_CMD_NAV_WAYPOINT, 2, 1, 0, 0, 0, 0,
                                  round((LAT0 + D_LAT) * 1e7), round(LON0 * 1e7), 90.0)
    ack = rig.wait("MISSION_ACK")
    assert ack.type == M.MAV_MISSION_ACCEPTED
    _, lat, _, alt, _ = v.nav_calls[-1]
    assert math.degrees(lat) == pytest.approx(LAT0 + D_LAT, abs=1e-7)
    assert alt == HOME_ALT_M + 90.0 and v.mode == "GUIDED"
    assert v.mission == []  # a guided item is not a mission upload


def test_link_loss_failsafe_in_simulated_time(rig: Rig) -> None:
    v = rig.vehicle
    assert rig.upload([_wp()]).type == M.MAV_MISSION_ACCEPTED
    rig.command(M.MAV_CMD_MISSION_START)
    assert v.mode == "AUTO"
    rig.run(100)  # 2 s with heartbeats: nothing happens
    assert v.mode == "AUTO" and not rig.bridge.gcs_link_lost
    rig.heartbeats = False
    t_silent = v.t_s
    rig.run(int(4.5 / DT_S))
    assert v.mode == "AUTO", "no failsafe before FS_LONG_TIMEOUT (5 s) of silence"
    text = rig.wait("STATUSTEXT", lambda m: "GCS link lost" in m.text, ticks=int(1.5 / DT_S))
    assert text.severity == M.MAV_SEVERITY_CRITICAL and v.mode == "RTL"
    # the last heartbeat came at most 1 s before the silence began
    assert 5.0 <= v.t_s - (t_silent - 1.0) <= 6.0 + DT_S
    assert rig.bridge.counters.failsafes == 1
    rig.run(100)
    assert rig.bridge.counters.failsafes == 1  # once, not every tick
    rig.heartbeats = True
    rig.wait("STATUSTEXT", lambda m: "GCS link back" in m.text, ticks=100)
    assert any(t.startswith("GCS link back: commands obeyed again; staying in RTL until a mode "
                            "is commanded") for t in rig.texts())
    assert v.mode == "RTL" and not rig.bridge.gcs_link_lost
    assert rig.command(M.MAV_CMD_DO_SET_MODE, 1, 10).result == M.MAV_RESULT_ACCEPTED
    assert v.mode == "AUTO"  # control is back



@pytest.mark.parametrize("speed", [1.0, 8.0, 50.0])
def test_link_loss_failsafe_on_the_wall_clock_at_any_speed(speed: float) -> None:
    """link_clock "wall" (``flywing serve``): a ground station beating at 1 Hz of wall clock
    while the flight runs at 1, 8 or 50x real time (at 8x a heartbeat every 8 simulated s,
    beyond the 5 s timeout) keeps the link; FS_LONG_TIMEOUT of wall-clock silence starts the
    RTL, whatever the speed."""
    wall = [0.0]
    rig = Rig(BridgeConfig(link_clock="wall"), clock=lambda: wall[0])
    try:
        v = rig.vehicle
        rig.heartbeats = False
        last_hb = -math.inf

        def fly_until(wall_s: float, beat: bool) -> None:
            """Tick (``speed`` x real time: DT_S / speed of wall clock a tick) until the wall
            clock is at wall_s, the ground station beating every wall-clock second if
            ``beat``."""
            nonlocal last_hb
            while wall[0] < wall_s:
                if beat and wall[0] >= last_hb + 1.0:
                    rig.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                    last_hb = wall[0]
                wall[0] += DT_S / speed
                rig.run(1)

        fly_until(1.0, True)
        assert rig.upload([_wp()]).type == M.MAV_MISSION_ACCEPTED
        rig.command(M.MAV_CMD_MISSION_START)
        t0 = v.t_s
        fly_until(7.0, True)
        # 6 wall-clock s of flight, heartbeats `speed` simulated s apart: the link kept
        assert v.t_s - t0 > 5.5 * speed
        assert v.mode == "AUTO" and not rig.bridge.gcs_link_lost
        assert rig.bridge.counters.failsafes == 0
        fly_until(last_hb + 4.9, False)
        assert v.mode == "AUTO", "no failsafe before 5 s of wall-clock silence"
        fly_until(last_hb + 5.2, False)
        assert v.mode == "RTL" and rig.bridge.gcs_link_lost
        lost = [t for t in rig.texts() if t.startswith("GCS link lost: no heartbeat for")]
        assert len(lost) == 1, rig.texts()
        silence = float(lost[0].split("for ")[1].split(" s")[0])
        assert 5.0 <= silence <= 5.1, lost[0]  # from the last heartbeat, on the wall clock
    finally:
        rig.close()


def test_no_failsafe_before_a_gcs_was_heard_or_when_off() -> None:
    r = Rig()
    try:
        r.heartbeats = False  # one GCS heartbeat was sent (the first tick); then only a
        # non-GCS component's: it does not keep the link alive
        for _ in range(8):
            r.mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0)
            r.run(int(1 / DT_S))
        assert r.vehicle.mode == "RTL" and r.bridge.counters.failsafes == 1
    finally:
        r.close()
    r = Rig()
    try:
        r.heartbeats = False
        r.mav.param_set_send(1, 1, b"FS_LONG_TIMEOUT", 0.0, M.MAV_PARAM_TYPE_REAL32)
        r.wait("PARAM_VALUE", lambda m: m.param_id == "FS_LONG_TIMEOUT" and m.param_value == 0)
        r.run(int(8 / DT_S))
        assert r.vehicle.mode == "GUIDED" and r.bridge.counters.failsafes == 0  # 0 = off
        r.mav.param_set_send(1, 1, b"FS_LONG_TIMEOUT", 0.5, M.MAV_PARAM_TYPE_REAL32)
        r.run(5)
        assert any("FS_LONG_TIMEOUT 0.5 refused: must be 0 (off) or in [1, 3600] s" in t
                   for t in r.texts())
    finally:
        r.close()
    # never heard a GCS (nor any other heartbeat type counts): no failsafe
    v = FakeVehicle()
    bridge = MavlinkBridge(v, ["udpin:127.0.0.1:0"])
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{bridge.local_addresses[0][1]}",
                                     source_system=255, dialect="common")
    try:
        gcs.mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0)
        for _ in range(int(8 / DT_S)):
            v.step(DT_S)
            bridge.tick(v.telemetry())
        assert v.mode == "GUIDED" and bridge.counters.failsafes == 0
    finally:
        bridge.close()
        gcs.close()


def test_mission_item_rejects_bad_kinds() -> None:
    with pytest.raises(ValueError, match="kind"):
        MissionItem("land")
    with pytest.raises(ValueError, match="together"):
        MissionItem("waypoint", 0.1, None)
