"""The geofence, rally points and the GPS-loss failsafe (issue #29, item 2): the tick's test
against an independent point-in-polygon (matplotlib's), the records' refusals, the mission
file's tables, the flight's action at a breach (RTL begun within 1 s of the true crossing,
never 150 m beyond the fence), RTL to the nearest rally point, and RTL after FS_GPS_TIMEOUT
of dead reckoning."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.path import Path as PolygonPath

from autopilot.core.frames import EARTH_R_M
from autopilot.flight.loop import Flight
from autopilot.guidance.fence import Fence, FenceZone
from autopilot.guidance.navigator import Navigator, NavParams
from autopilot.mission.mission import MissionError, parse_mission
from autopilot.tick.fence import (
    F_BREACHED,
    FENCE_CHANGED,
    FENCE_SAME,
    TYPE_ALT_MAX,
    TYPE_ALT_MIN,
    TYPE_CIRCLE,
    TYPE_POLYGON,
    fence_breaches,
    fence_tick,
)

REPO = Path(__file__).resolve().parents[1]
SURVEY = REPO / "missions" / "long" / "survey.toml"
#: A concave inclusion polygon (north, east m): an L with a notch.
L_SHAPE = ((0.0, 0.0), (500.0, -100.0), (800.0, 300.0), (400.0, 200.0), (300.0, 600.0),
           (-100.0, 400.0))


def _centre(nav: Navigator) -> tuple[float, float]:
    """The centre (north, east m) of the circle the navigator flies."""
    path = nav.output().path
    assert path is not None and path[0] == "circle", path
    return float(path[1]), float(path[2])  # type: ignore[arg-type]


def _py(fn: Any) -> Any:
    """The interpreted source of a compiled tick function (itself when not compiled)."""
    return getattr(fn, "py_func", fn)


def test_the_polygon_test_is_matplotlibs_point_in_polygon() -> None:
    """20 000 random points about a concave polygon, an inclusion and then an exclusion zone:
    the tick's verdict is matplotlib's Path.contains_point's (an independent implementation),
    compiled and interpreted alike."""
    rng = np.random.default_rng(7)
    ref = PolygonPath(np.array([*L_SHAPE, L_SHAPE[0]]), closed=True)
    for inclusion in (True, False):
        v = Fence((FenceZone("polygon", inclusion, L_SHAPE),), None,
                  {"FENCE_ENABLE": 1}).vector(0.0)
        wrong = 0
        for n, e in rng.uniform((-300.0, -300.0), (900.0, 700.0), size=(10_000, 2)):
            inside = bool(ref.contains_point((n, e)))
            breached = fence_breaches(v, n, e, 0.0) == TYPE_POLYGON
            assert breached == (_py(fence_breaches)(v, n, e, 0.0) == TYPE_POLYGON)
            wrong += breached == (inside if inclusion else not inside)
        assert wrong == 0


def test_circles_altitudes_and_the_enabled_checks() -> None:
    """The circle about home (FENCE_RADIUS), inclusion/exclusion circles, the altitude limits
    above home, each reported as its FENCE_TYPE bit only when FENCE_TYPE enables it; all
    inclusion zones must hold the vehicle (ArduPilot's rule), none of the exclusion zones."""
    home = 500.0
    zones = (FenceZone("circle", True, centre_ne_m=(0.0, 0.0), radius_m=1000.0),
             FenceZone("circle", True, centre_ne_m=(800.0, 0.0), radius_m=500.0),
             FenceZone("circle", False, centre_ne_m=(600.0, 100.0), radius_m=50.0))
    f = Fence(zones, None, {"FENCE_ENABLE": 1, "FENCE_TYPE": 15, "FENCE_ALT_MAX": 120,
                            "FENCE_ALT_MIN": 30, "FENCE_RADIUS": 2000})
    v = f.vector(home)
    assert fence_breaches(v, 500.0, 0.0, home + 50.0) == 0.0  # in both, out of the hole
    assert fence_breaches(v, 200.0, 0.0, home + 50.0) == TYPE_POLYGON  # out of the second
    assert fence_breaches(v, 600.0, 120.0, home + 50.0) == TYPE_POLYGON  # in the hole
    assert fence_breaches(v, 500.0, 0.0, home + 121.0) == TYPE_ALT_MAX
    assert fence_breaches(v, 500.0, 0.0, home + 29.0) == TYPE_ALT_MIN
    far = fence_breaches(v, 1500.0, 1500.0, home + 200.0)
    assert far == TYPE_ALT_MAX | TYPE_CIRCLE | TYPE_POLYGON
    only_alt = Fence(zones, None, {"FENCE_ENABLE": 1, "FENCE_TYPE": TYPE_ALT_MAX}).vector(home)
    assert fence_breaches(only_alt, 1500.0, 1500.0, home + 200.0) == TYPE_ALT_MAX
    off = Fence(zones, None, {"FENCE_TYPE": 15}).vector(home)  # FENCE_ENABLE 0
    assert fence_tick(off, 1500.0, 1500.0, home + 900.0) == FENCE_SAME
    # the tick reports a change of breaches, against what the flight last acted on
    assert fence_tick(v, 200.0, 0.0, home + 50.0) == FENCE_CHANGED
    v[F_BREACHED] = TYPE_POLYGON
    assert fence_tick(v, 200.0, 0.0, home + 50.0) == FENCE_SAME
    assert fence_tick(v, math.nan, 0.0, home + 50.0) == FENCE_SAME  # no position: no verdict


@pytest.mark.parametrize(("make", "why"), [
    (lambda: FenceZone("polygon", True, ((0.0, 0.0), (1.0, 1.0))), "3 to 100 vertices"),
    (lambda: FenceZone("polygon", True, ((0.0, 0.0), (1.0, 1.0), (2.0, 2.0))),
     "must enclose an area"),
    (lambda: FenceZone("polygon", False, ((0.0, 0.0), (math.nan, 1.0), (2.0, 0.0))),
     "must be finite"),
    (lambda: FenceZone("circle", True, radius_m=0.0), "radius must be in [1, 1e+06] m"),
    (lambda: Fence(values={"FENCE_ACTION": 3}), "FENCE_ACTION must be one of 0"),
    (lambda: Fence(values={"FENCE_ENABLE": 0.5}), "FENCE_ENABLE must be 0 or 1"),
    (lambda: Fence(values={"FENCE_ALT_MIN": 200, "FENCE_ALT_MAX": 150}),
     "FENCE_ALT_MIN (200 m) must be below FENCE_ALT_MAX (150 m)"),
    (lambda: Fence(values={"FENCE_RADIUS": -1}), "FENCE_RADIUS must be in [30, 100000] m"),
    (lambda: Fence(values={"FS_GPS_TIMEOUT": 2}), "FS_GPS_TIMEOUT must be in [5, 3600]"),
])
def test_bad_fences_are_refused_saying_why(make: Any, why: str) -> None:
    with pytest.raises(ValueError, match=None) as exc:
        make()
    assert why in str(exc.value)


def _survey(**tables: Any) -> dict[str, Any]:
    doc = tomllib.loads(SURVEY.read_text(encoding="utf-8"))
    doc.update(tables)
    return doc


def test_the_mission_file_takes_a_fence_its_failsafes_and_rally_points() -> None:
    doc = _survey(
        failsafe={"FENCE_ENABLE": 1, "FENCE_ACTION": 6, "FS_GPS_TIMEOUT": 30},
        fence=[{"kind": "inclusion_polygon", "points_m": [[0, 0], [100, 0], [100, 100]]},
               {"kind": "exclusion_circle", "north_m": 50, "east_m": 50, "radius_m": 10},
               {"kind": "return_point", "north_m": 20, "east_m": 30}],
        rally=[{"north_m": 400, "east_m": -300, "alt_m": 150}, {"north_m": 0, "east_m": 900}])
    m = parse_mission(doc, SURVEY)
    assert m.fence.enabled and m.fence.action == 6 and m.fence.gps_timeout_s == 30.0
    assert [(z.kind, z.inclusion) for z in m.fence.zones] == [("polygon", True),
                                                               ("circle", False)]
    assert m.fence.return_point_ne_m == (20.0, 30.0)
    assert m.rally == ((400.0, -300.0, 150.0), (0.0, 900.0, None))


@pytest.mark.parametrize(("tables", "why"), [
    ({"failsafe": {"FENCE_WIDTH": 1}}, "[failsafe] unknown key"),
    ({"failsafe": {"FENCE_ACTION": 2}}, "FENCE_ACTION must be one of 0"),
    ({"fence": [{"kind": "polygon"}]}, "[fence[0].kind] must be one of"),
    ({"fence": [{"kind": "inclusion_polygon"}]}, "needs ['points_m']"),
    ({"fence": [{"kind": "inclusion_polygon", "points_m": [[0, 0], [1, 1]]}]},
     "3 to 100 vertices"),
    ({"fence": [{"kind": "inclusion_polygon", "points_m": [0, 1, 2]}]},
     "points_m must be a list of [north_m, east_m] pairs"),
    ({"fence": [{"kind": "return_point", "north_m": 0, "east_m": 0},
                {"kind": "return_point", "north_m": 1, "east_m": 0}]}, "one return point"),
    ({"rally": [{"north_m": 0}]}, "needs north_m and east_m"),
    ({"rally": [{"north_m": 0, "east_m": 0, "alt_m": 9000}]}, "[rally[0].alt_m]"),
])
def test_bad_fence_tables_are_refused_naming_the_key(tables: dict[str, Any], why: str) -> None:
    with pytest.raises(MissionError) as exc:
        parse_mission(_survey(**tables), SURVEY)
    assert why in str(exc.value), str(exc.value)


def _fly(doc: dict[str, Any], duration_s: float,
         each: Any = None) -> Flight:
    """Fly the survey document for ``duration_s`` as the runner does (bursts where it can),
    calling ``each(fl)`` after every tick or burst of at most 20 ticks."""
    doc["mission"]["duration_s"] = duration_s
    fl = Flight(parse_mission(doc, SURVEY), "ccntsm-hsmo")
    n = round(duration_s / fl.dt_s)
    while fl.sim.k < n:
        if fl.burst_reason():
            assert fl.step()
        else:
            assert fl.step_burst(min(20, n - fl.sim.k))
        if each is not None:
            each(fl)
    return fl


def _north_east(fl: Flight) -> tuple[float, float]:
    tr, (lat0, lon0, _) = fl.measurement, fl.plant.home
    return ((tr.lat_rad - lat0) * EARTH_R_M,
            (tr.lon_rad - lon0) * EARTH_R_M * math.cos(lat0))


#: An inclusion box the survey's first leg (north to 1500 m) leaves at 1000 m north.
BOX = [[-500, -500], [1000, -500], [1000, 700], [-500, 700]]


def test_a_fence_breach_begins_rtl_within_a_second_and_stays_within_150_m() -> None:
    """The survey (turbulence, 5 m/s crosswind, realistic sensors) with an inclusion box it
    leaves on its first leg: the breach is announced and RTL begun within 1 s of the true
    crossing; the wing never gets 150 m beyond the fence; once back inside it says so and
    keeps RTL; FENCE_STATUS's numbers (count, time) are the flight's."""
    seen: dict[str, float] = {}

    def each(fl: Flight) -> None:
        north, _ = _north_east(fl)
        if north > 1000.0:
            seen.setdefault("crossed_s", fl.t_s)
        seen["beyond_m"] = max(seen.get("beyond_m", 0.0), north - 1000.0)
        if fl.navigator.mode == "RTL":
            seen.setdefault("rtl_s", fl.t_s)

    fl = _fly(_survey(failsafe={"FENCE_ENABLE": 1}, fence=[
        {"kind": "inclusion_polygon", "points_m": BOX}]), 110.0, each)
    assert 35.0 < seen["crossed_s"] < 50.0, seen
    assert 0.0 <= seen["rtl_s"] - seen["crossed_s"] <= 1.0, seen
    assert seen["beyond_m"] <= 150.0, seen
    texts = [(t, text) for t, text, _ in fl.events if text.startswith("fence")]
    assert texts[0][1] == "fence breached (polygon/zone boundary): RTL", texts
    assert abs(texts[0][0] - seen["rtl_s"]) < 0.05
    assert texts[1][1].startswith("fence: inside again"), texts
    assert fl.navigator.mode == "RTL" and fl.fence_breach_count == 1
    assert fl.fence_breach_t_s == texts[0][0]


def test_report_only_and_guided_to_the_return_point() -> None:
    """FENCE_ACTION 0 only reports (AUTO flies on); 6 flies GUIDED to the fence's return point
    at FENCE_RET_ALT above home."""
    fl = _fly(_survey(failsafe={"FENCE_ENABLE": 1, "FENCE_ACTION": 0}, fence=[
        {"kind": "inclusion_polygon", "points_m": BOX}]), 50.0)
    assert fl.navigator.mode == "AUTO"
    assert any(text == "fence breached (polygon/zone boundary): reported only (FENCE_ACTION "
               "0)" for _, text, _ in fl.events)
    fl = _fly(_survey(failsafe={"FENCE_ENABLE": 1, "FENCE_ACTION": 6, "FENCE_RET_ALT": 90},
                      fence=[{"kind": "inclusion_polygon", "points_m": BOX},
                             {"kind": "return_point", "north_m": 300, "east_m": 100}]), 50.0)
    nav = fl.navigator
    assert nav.mode == "GUIDED"
    assert _centre(nav) == (300.0, 100.0)
    assert nav.alt_target_msl_m == pytest.approx(fl.plant.home[2] + 90.0)


def test_the_highest_altitude_is_a_breach_too() -> None:
    """FENCE_TYPE 1 with FENCE_ALT_MAX below the survey's 120 m: breached at once, RTL."""
    fl = _fly(_survey(failsafe={"FENCE_ENABLE": 1, "FENCE_TYPE": 1, "FENCE_ALT_MAX": 100}),
              8.0)
    assert fl.navigator.mode == "RTL"
    assert any(text == "fence breached (highest altitude): RTL" for _, text, _ in fl.events)


def test_rtl_goes_to_the_nearest_rally_point_within_the_limit() -> None:
    """RTL's point: the nearest rally point (home not counted unless RALLY_INCL_HOME), home when
    none is within RALLY_LIMIT_KM; the rally point's altitude, else RTL_ALTITUDE."""
    nav = Navigator(100.0)
    nav.set_rally([(2000.0, 0.0, 250.0), (-500.0, 300.0, None)])
    nav.update(0.0, 0.0, 0.0, 150.0, 25.0, 0.0)
    assert nav.rtl_point() == (-500.0, 300.0, None)
    nav.update(0.0, 1800.0, 0.0, 150.0, 25.0, 0.0)
    nav.return_to_launch()
    assert nav.mode == "RTL" and _centre(nav) == (2000.0, 0.0)
    assert nav.alt_target_msl_m == 250.0
    nav.params = NavParams.from_values({"RALLY_INCL_HOME": 1})
    nav.update(0.0, 100.0, 0.0, 150.0, 25.0, 0.0)
    assert nav.rtl_point() == (0.0, 0.0, None)  # home is nearer than either
    nav.params = NavParams.from_values({"RALLY_LIMIT_KM": 0.2})
    assert nav.rtl_point() == (0.0, 0.0, None)  # both farther than 200 m
    with pytest.raises(ValueError, match="rally point 0: north/east must be finite"):
        nav.set_rally([(math.inf, 0.0, None)])
    assert len(nav.rally) == 2  # (the refused set changed nothing)


def test_the_survey_rtl_item_flies_to_a_rally_point() -> None:
    """A [[rally]] point on the survey's way: after the fence breach, RTL heads there."""
    fl = _fly(_survey(failsafe={"FENCE_ENABLE": 1},
                      fence=[{"kind": "inclusion_polygon", "points_m": BOX}],
                      rally=[{"north_m": 600, "east_m": 600, "alt_m": 150}]), 45.0)
    assert fl.navigator.mode == "RTL"
    assert _centre(fl.navigator) == (600.0, 600.0)
    assert any("RTL to the rally point 600 m N, 600 m E" in text for _, text, _ in fl.events)


def test_rtl_after_fs_gps_timeout_of_dead_reckoning_and_the_fix_back() -> None:
    """The GPS off for 60 s from 75 s with FS_GPS_TIMEOUT 20: RTL at 20 s of dead reckoning
    (to the tick the estimator began), announced with the uncertainty then; when the fix is
    back the failsafe says so and RTL is kept.  With the default (90 s) the same outage
    leaves the survey in AUTO."""
    faults = [{"kind": "gps_dropout", "at_s": 75.0, "duration_s": 60.0}]
    fl = _fly(_survey(failsafe={"FS_GPS_TIMEOUT": 20}, sensor_fault=faults), 140.0)
    lost = [t for t, text, _ in fl.events if text.startswith("no GPS fix: dead reckoning")]
    rtl = [(t, text) for t, text, _ in fl.events if text.startswith("GPS failsafe: no fix")]
    assert len(lost) == 1 and 75.0 <= lost[0] <= 75.5, lost
    assert len(rtl) == 1 and rtl[0][0] == pytest.approx(lost[0] + 20.0, abs=1.5 * fl.dt_s)
    assert "(FS_GPS_TIMEOUT): RTL on dead reckoning (uncertainty 20 m)" in rtl[0][1]
    assert fl.navigator.mode == "RTL"
    assert any(text.startswith("GPS failsafe over: the fix is back; RTL is kept")
               for _, text, _ in fl.events)
    fl = _fly(_survey(sensor_fault=faults), 140.0)
    assert fl.navigator.mode == "AUTO"
    assert not any(text.startswith("GPS failsafe") for _, text, _ in fl.events)


# ------------------------------------------------------------------ over MAVLink (pymavlink)


def _offset_deg(home: tuple[float, float, float], north_m: float, east_m: float
                ) -> tuple[int, int]:
    """degE7 latitude and longitude of a point north/east of home."""
    lat0, lon0, _ = home
    return (round(math.degrees(lat0 + north_m / EARTH_R_M) * 1e7),
            round(math.degrees(lon0 + east_m / (EARTH_R_M * math.cos(lat0))) * 1e7))


def _upload(rig: Any, items: list[tuple[int, float, float, float]], mission_type: int) -> Any:
    """Upload (command, param1, north m, east m) items as MISSION_ITEM_INT of
    ``mission_type``, answering the vehicle's requests; its MISSION_ACK."""
    from pymavlink import mavutil

    mav = mavutil.mavlink
    home = rig.srv.flight.plant.home
    rig.gcs.mav.mission_count_send(1, 1, len(items), mission_type)
    while True:
        m = rig.run(2000, lambda m: m.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK")
                    and m.mission_type == mission_type)
        assert m is not None, "no request or ACK from the vehicle"
        if m.get_type() == "MISSION_ACK":
            return m
        cmd, p1, n, e = items[m.seq]
        lat, lon = _offset_deg(home, n, e)
        rig.gcs.mav.mission_item_int_send(1, 1, m.seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                          cmd, 0, 1, p1, 0, 0, 0, lat, lon, 100.0,
                                          mission_type)


def test_a_ground_station_uploads_a_fence_and_rally_points_and_the_breach_is_flown() -> None:
    """Against `flywing serve` (its default flight, heading north from home at 100 m): a fence
    upload (an inclusion box ±300 m about home, a return point) and a rally point are
    accepted and downloaded again as sent; MAV_CMD_DO_FENCE_ENABLE turns the fence on;
    FENCE_STATUS streams, and SYS_STATUS shows the geofence present, enabled and healthy; at
    the box's edge the vehicle announces the breach, switches to RTL (ArduPlane's custom mode
    11) toward the rally point, FENCE_STATUS counts it and SYS_STATUS's geofence turns
    unhealthy; a malformed fence upload is refused and the fence kept."""
    from pymavlink import mavutil
    from test_serve import Rig, _acks

    mav = mavutil.mavlink
    fence_t, rally_t = mav.MAV_MISSION_TYPE_FENCE, mav.MAV_MISSION_TYPE_RALLY
    vertex = mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    box = [(vertex, 4.0, n, e) for n, e in ((-300, -300), (300, -300), (300, 300), (-300, 300))]
    fence_items = [*box, (mav.MAV_CMD_NAV_FENCE_RETURN_POINT, 0.0, 0.0, 100.0)]
    rig = Rig()
    try:
        rig.run(200)
        assert _upload(rig, fence_items, fence_t).type == mav.MAV_MISSION_ACCEPTED
        assert _upload(rig, [(mav.MAV_CMD_NAV_RALLY_POINT, 0.0, -200.0, 50.0)],
                       rally_t).type == mav.MAV_MISSION_ACCEPTED
        fl = rig.srv.flight
        assert [z.kind for z in fl.fence.zones] == ["polygon"]
        assert fl.fence.return_point_ne_m == pytest.approx((0.0, 100.0), abs=0.05)
        assert len(fl.navigator.rally) == 1
        # downloaded again: the same items
        rig.gcs.mav.mission_request_list_send(1, 1, fence_t)
        count = rig.run(500, lambda m: m.get_type() == "MISSION_COUNT")
        assert count is not None and count.count == 5 and count.mission_type == fence_t
        rig.gcs.mav.mission_request_int_send(1, 1, 2, fence_t)
        item = rig.run(500, lambda m: m.get_type() == "MISSION_ITEM_INT")
        assert item is not None and item.command == vertex and item.param1 == 4.0
        assert (item.x, item.y) == _offset_deg(fl.plant.home, 300, 300)
        rig.gcs.mav.command_long_send(1, 1, mav.MAV_CMD_DO_FENCE_ENABLE, 0, 1, 0, 0, 0, 0, 0, 0)
        rig.run(300, lambda m: m.get_type() == "COMMAND_ACK")
        assert [a.result for a in _acks(rig, mav.MAV_CMD_DO_FENCE_ENABLE)] == [
            mav.MAV_RESULT_ACCEPTED]
        status = rig.run(3000, lambda m: m.get_type() == "FENCE_STATUS")
        assert status is not None and status.breach_status == 0 and status.breach_count == 0
        sys = rig.run(1500, lambda m: m.get_type() == "SYS_STATUS")
        g = mav.MAV_SYS_STATUS_GEOFENCE
        assert sys.onboard_control_sensors_present & g and sys.onboard_control_sensors_enabled \
            & g and sys.onboard_control_sensors_health & g
        hb = rig.run(20_000, lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == 11)
        assert hb is not None, "no RTL after the breach"
        north, _ = fl.sim.position_ne(fl.estimate)
        assert 300.0 < north < 330.0, north
        said = rig.run(2000, lambda m: m.get_type() == "STATUSTEXT"
                       and m.text.startswith("fence breached"))
        assert said is not None and said.text == "fence breached (polygon/zone boundary): RTL"
        assert _centre(fl.navigator) == pytest.approx((-200.0, 50.0), abs=0.05)
        status = rig.run(1500, lambda m: m.get_type() == "FENCE_STATUS")
        assert status.breach_status == 1 and status.breach_count == 1
        assert status.breach_type == mav.FENCE_BREACH_BOUNDARY and status.breach_time > 0
        sys = rig.run(1500, lambda m: m.get_type() == "SYS_STATUS")
        assert not sys.onboard_control_sensors_health & g
        # a polygon that announces 4 vertices and brings 3: refused, the fence kept
        ack = _upload(rig, [*box[:3], (mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 50.0, 0, 0)],
                      fence_t)
        assert ack.type == mav.MAV_MISSION_INVALID_PARAM1
        said = rig.run(2000, lambda m: m.get_type() == "STATUSTEXT"
                       and m.text.startswith("fence refused: the polygon from item 0"))
        assert said is not None
        assert len(fl.fence.zones) == 1 and len(fl.fence.zones[0].points_ne_m) == 4
    finally:
        rig.close()
