"""MAV_CMD_NAV_TAKEOFF as a mission item: the wing climbs wings level along the track it was
flying, the item ends at its altitude less NAV_ALT_TOL (announced), and the next item is
flown; the same from a mission file, from a ``QGC WPL 110`` file and from a ground station's
upload, and the same in compiled bursts as tick by tick."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from autopilot.flight.loop import Flight
from autopilot.guidance.navitems import NavItem
from autopilot.mission.mission import load_mission
from autopilot.mission.navfiles import NavFileError, load_wpl

M = mavutil.mavlink
REPO = Path(__file__).resolve().parent.parent
TAKEOFF_ALT_M = 130.0  # MSL; home at 0 m, the start at 60 m

MISSION = f"""
[mission]
name = "takeoff"
duration_s = 80.0
drag = "book"
controllers = ["ccntsm-hsmo"]
[initial]
h_m = 60.0
v_mps = 25.0
gamma_deg = 0.0
heading_deg = 30.0
[reference]
kind = "schedule"
shaped = true
altitude = {{ points = [[0.0, 60.0]] }}
airspeed = {{ points = [[0.0, 25.0]] }}
[[nav]]
kind = "takeoff"
alt_m = {TAKEOFF_ALT_M}
[[nav]]
kind = "waypoint"
north_m = 0.0
east_m = 1500.0
alt_m = {TAKEOFF_ALT_M}
"""


def _flight(tmp: Path) -> Flight:
    path = tmp / "takeoff.toml"
    path.write_text(MISSION, encoding="utf-8")
    return Flight(load_mission(path), "ccntsm-hsmo", None)


def _fly(fl: Flight, seconds: float, bursts: bool) -> list[tuple[float, float, float, float,
                                                                    int]]:
    """(t, north, east, h, the active item) every 0.1 s."""
    from autopilot.tick import step as burst

    out = []
    n_end = fl.sim.k + round(seconds / fl.dt_s)
    while fl.sim.k < n_end:
        if bursts and burst.AVAILABLE and fl.burst_reason() == "":
            fl.step_burst(min(100 - fl.sim.k % 100, n_end - fl.sim.k))
        else:
            fl.step()
        if fl.sim.k % 100 == 0:
            n, e = fl.sim.position_ne(fl.sim.state)
            out.append((fl.t_s, n, e, fl.sim.state.h_m, fl.navigator.current))
    return out


def test_a_takeoff_climbs_along_its_track_then_flies_on(tmp_path: Path) -> None:
    fl = _flight(tmp_path)
    track = _fly(fl, 80.0, bursts=True)
    texts = [(t, s) for t, s, _ in fl.events if "takeoff:" in s]
    assert len(texts) == 1, fl.events
    t_done = texts[0][0]
    tol = fl.navigator.params.alt_tolerance_m
    climb = [r for r in track if r[0] < t_done]
    after = [r for r in track if r[0] > t_done + 0.2]
    assert climb and after
    # done at its altitude less the tolerance: not before, and the next item at once
    assert max(h for _, _, _, h, _ in climb) < TAKEOFF_ALT_M - tol + 0.5
    h_done = next(h for t, _, _, h, _ in track if t >= t_done)
    assert h_done == pytest.approx(TAKEOFF_ALT_M - tol, abs=0.5)
    assert all(seq == 0 for *_, seq in climb) and after[0][4] == 1
    # wings level along the 30° track it was flying: the ground track stays on that line
    heading = math.radians(30.0)
    xt = [-n * math.sin(heading) + e * math.cos(heading) for _, n, e, _, _ in climb]
    assert max(abs(x) for x in xt) < 2.0
    # then toward the waypoint 1500 m east
    assert after[-1][2] > after[0][2] + 200.0


def test_a_takeoff_flies_the_same_in_bursts_as_tick_by_tick(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    from autopilot.tick import kernel
    from autopilot.tick import step as burst

    if kernel.COMPILED != "jit" and not burst.AVAILABLE:
        pytest.skip("bursts need a compiled kernel")
    monkeypatch.setattr(burst, "AVAILABLE", True)
    a, b = _flight(tmp_path), _flight(tmp_path)
    ta, tb = _fly(a, 30.0, bursts=True), _fly(b, 30.0, bursts=False)
    assert a.burst_ticks > 10_000
    assert np.array_equal(np.array(ta), np.array(tb))
    assert [e for e in a.events if "takeoff:" in e[1]] == \
        [e for e in b.events if "takeoff:" in e[1]]


def test_a_takeoff_item_needs_its_altitude_and_has_no_position() -> None:
    with pytest.raises(ValueError, match="needs its altitude"):
        NavItem("takeoff")
    with pytest.raises(ValueError, match="has no position"):
        NavItem("takeoff", 100.0, 0.0, 120.0)


def test_a_wpl_file_takeoff_is_read_at_its_altitude_above_home(tmp_path: Path) -> None:
    home = (math.radians(47.0), math.radians(8.0), 400.0)
    path = tmp_path / "t.waypoints"
    text = ("QGC WPL 110\n"
            "0\t1\t0\t16\t0\t0\t0\t0\t47.0\t8.0\t400.0\t1\n"
            "1\t0\t3\t22\t15\t0\t0\t0\t0\t0\t80.0\t1\n"
            "2\t0\t3\t16\t0\t0\t0\t0\t47.01\t8.0\t80.0\t1\n")
    path.write_text(text, encoding="utf-8")
    items = load_wpl(path, home)
    assert items[0] == NavItem("takeoff", alt_msl_m=480.0)
    bad = text.replace("1\t0\t3\t22", "1\t0\t2\t22")
    path.write_text(bad, encoding="utf-8")
    with pytest.raises(NavFileError, match="takeoff"):
        load_wpl(path, home)


def test_a_ground_station_uploads_a_takeoff_and_the_wing_climbs_then_goes_on() -> None:
    """Against `flywing serve` (its default flight at 100 m): an uploaded NAV_TAKEOFF to
    60 m above home (relative frame) then a waypoint; in AUTO the takeoff ends near 160 m
    MSL, announced in STATUSTEXT, and the waypoint follows."""
    from test_serve_nav import Rig, _offset, _upload

    r = Rig()
    try:
        assert r.run(5.0, lambda: r.home is not None)
        assert r.home is not None
        rel = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        wp = _offset(*r.home, 2000.0, 0.0)
        items = [(rel, M.MAV_CMD_NAV_TAKEOFF, 15.0, 0.0, 0.0, 0.0, 0.0, 160.0),
                 (rel, M.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 0.0, *wp, 160.0)]
        result, texts = _upload(r, items)
        assert result == M.MAV_MISSION_ACCEPTED, texts
        nav = r.srv.flight.navigator
        assert nav.mission[0] == NavItem("takeoff", alt_msl_m=160.0)
        r.gcs.mav.command_long_send(1, 1, M.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
        assert r.run(60.0, lambda: any("takeoff:" in t for _, t in r.texts)), r.texts
        tol = nav.params.alt_tolerance_m
        assert r.srv.flight.sim.state.h_m == pytest.approx(160.0 - tol, abs=1.0)
        assert nav.current == 1
    finally:
        r.close()
