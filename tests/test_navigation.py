"""Navigation without JSBSim: L1 guidance against known geometry, the Navigator's state
machine, the mission-file parsers (.plan, QGC WPL 110, [[nav]] tables).

The vehicle here is a separately integrated kinematic model (a point mass turning at
ψ̇ = g·tan φ / V with a first-order roll lag), not the flight code."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from autopilot.flight.navmetrics import planned_waypoints, waypoints_in_order
from autopilot.guidance.l1 import L1Params, l1_loiter, l1_waypoint
from autopilot.guidance.navigator import NAV_MAX_ITEMS, Navigator, NavParams, with_params
from autopilot.guidance.navitems import NavItem, latlon_to_ne, ne_to_latlon
from autopilot.mission.mission import MissionError, load_mission
from autopilot.mission.navfiles import NavFileError, load_nav_file, load_plan, load_wpl

G = 9.81


class Kinematic:
    """Point mass at constant airspeed with a roll lag τ, optional steady wind (SI)."""

    def __init__(self, n: float = 0.0, e: float = 0.0, psi: float = 0.0, v: float = 25.0,
                 tau_s: float = 0.0, wind: tuple[float, float] = (0.0, 0.0),
                 h: float = 100.0) -> None:
        self.n, self.e, self.psi, self.v, self.tau, self.wind = n, e, psi, v, tau_s, wind
        self.phi = 0.0
        self.h = h

    @property
    def vel(self) -> tuple[float, float]:
        return (self.v * math.cos(self.psi) + self.wind[0],
                self.v * math.sin(self.psi) + self.wind[1])

    def step(self, phi_cmd: float, dt: float) -> None:
        self.phi = phi_cmd if self.tau == 0.0 else self.phi + (phi_cmd - self.phi) * dt / self.tau
        self.psi += G * math.tan(self.phi) / self.v * dt
        vn, ve = self.vel
        self.n += vn * dt
        self.e += ve * dt


def fly(nav: Navigator, k: Kinematic, t_end: float, dt: float = 0.02,
        t0: float = 0.0, climb_tau_s: float = 5.0) -> list[tuple[float, float, float]]:
    """Fly the navigator's commands; the altitude follows its target with a lag."""
    track = []
    steps = round((t_end - t0) / dt)
    for i in range(steps):
        t = t0 + i * dt
        out = nav.update(t, k.n, k.e, k.h, *k.vel)
        if nav.alt_target_msl_m is not None:
            k.h += (nav.alt_target_msl_m - k.h) * dt / climb_tau_s
        k.step(out.phi_cmd_rad if out.phi_cmd_rad is not None else 0.0, dt)
        track.append((t, k.n, k.e))
    return track


# -- L1 against known geometry -------------------------------------------------------------

@pytest.mark.parametrize(("period", "damping", "v"), [(15.0, 0.75, 25.0), (20.0, 0.9, 30.0),
                                                      (12.0, 0.6, 18.0)])
def test_straight_leg_cross_track_decays_at_the_designed_period_and_damping(
        period: float, damping: float, v: float) -> None:
    """A small offset from a north-going leg follows ë + 2ζωė + ω²e = 0, ω = 2π/T."""
    p = L1Params(period, damping, math.radians(60.0))
    e0 = 1.0  # small: the linear regime
    k = Kinematic(e=e0, v=v)
    dt = 0.002
    w, z = 2.0 * math.pi / period, damping
    wd = w * math.sqrt(1.0 - z * z)
    worst = 0.0
    for i in range(round(2.0 * period / dt)):
        t = i * dt
        expected = e0 * math.exp(-z * w * t) * (math.cos(wd * t) + z * w / wd * math.sin(wd * t))
        o = l1_waypoint(p, -1000.0, 0.0, 5000.0, 0.0, k.n, k.e, *k.vel)
        assert o.xtrack_m == pytest.approx(k.e, abs=1e-9)  # > 0 right of a north-going leg
        worst = max(worst, abs(k.e - expected))
        k.step(o.phi_cmd_rad, dt)
    assert worst < 0.03 * e0, f"cross-track departs from the designed response by {worst:.4f} m"
    assert abs(k.e) < 0.05 * e0


def test_straight_leg_captures_a_large_offset_without_overshooting_far() -> None:
    p = L1Params()
    k = Kinematic(e=300.0, psi=0.0)
    xs = []
    for _ in range(round(120.0 / 0.02)):
        o = l1_waypoint(p, 0.0, 0.0, 10_000.0, 0.0, k.n, k.e, *k.vel)
        assert abs(o.phi_cmd_rad) <= p.roll_limit_rad + 1e-12
        k.step(o.phi_cmd_rad, 0.02)
        xs.append(k.e)
    assert abs(xs[-1]) < 0.5
    assert min(xs) > -0.15 * 300.0  # the damped capture overshoots little


@pytest.mark.parametrize(("radius", "v"), [(110.0, 25.0), (-150.0, 25.0), (300.0, 30.0)])
def test_loiter_steady_bank_is_atan_v2_over_gr(radius: float, v: float) -> None:
    """On the circle, moving tangentially the right way: φ = ±atan(V²/(g·R))."""
    p = L1Params(roll_limit_rad=math.radians(60.0))
    sign = 1.0 if radius > 0 else -1.0
    # west point of the circle about (0, |R|): clockwise = moving north
    o = l1_loiter(p, 0.0, abs(radius), radius, 0.0, 0.0, sign * v, 0.0)
    assert o.on_circle
    assert o.phi_cmd_rad == pytest.approx(sign * math.atan(v * v / (G * abs(radius))), rel=1e-12)
    # flown: stays on the circle, bank settles at the formula
    k = Kinematic(psi=0.0 if sign > 0 else math.pi, v=v, tau_s=0.3)
    radial = []
    for _ in range(round(60.0 / 0.01)):
        o = l1_loiter(p, 0.0, abs(radius), radius, k.n, k.e, *k.vel)
        k.step(o.phi_cmd_rad, 0.01)
        radial.append(math.hypot(k.n, k.e - abs(radius)) - abs(radius))
    assert max(abs(x) for x in radial[-2000:]) < 0.5
    assert k.phi == pytest.approx(sign * math.atan(v * v / (G * abs(radius))), abs=2e-3)


def test_loiter_capture_from_far_flies_in_and_circles_the_right_way() -> None:
    p = L1Params()
    k = Kinematic(n=-2000.0, e=500.0, psi=math.radians(120.0))
    for _ in range(round(200.0 / 0.02)):
        o = l1_loiter(p, 0.0, 0.0, -120.0, k.n, k.e, *k.vel)
        k.step(o.phi_cmd_rad, 0.02)
    assert math.hypot(k.n, k.e) == pytest.approx(120.0, abs=1.0)
    vn, ve = k.vel
    assert k.n * ve - k.e * vn < 0.0  # counter-clockwise seen from above (north up, east right)


def test_l1_distance_and_parameter_checks() -> None:
    p = L1Params(17.0, 0.75)
    assert p.l1_distance_m(25.0) == pytest.approx(0.75 * 17.0 * 25.0 / math.pi)
    for bad in ({"period_s": 0.5}, {"damping": 1.5}, {"roll_limit_rad": 0.0},
                {"period_s": math.nan}):
        with pytest.raises(ValueError):
            L1Params(**bad)


def test_latlon_round_trip_and_scale() -> None:
    lat0, lon0 = math.radians(47.0), math.radians(8.0)
    n, e = latlon_to_ne(lat0 + 1e-4, lon0 + 2e-4, lat0, lon0)
    assert n == pytest.approx(1e-4 * 6371000.0)
    assert e == pytest.approx(2e-4 * 6371000.0 * math.cos(lat0))
    lat, lon = ne_to_latlon(n, e, lat0, lon0)
    assert (lat, lon) == pytest.approx((lat0 + 1e-4, lon0 + 2e-4), abs=1e-15)


# -- items ----------------------------------------------------------------------------------

@pytest.mark.parametrize(("kw", "msg"), [
    ({"kind": "hover"}, "unknown navigation item kind"),
    ({"kind": "waypoint"}, "needs a position"),
    ({"kind": "waypoint", "north_m": math.nan, "east_m": 0.0}, "finite"),
    ({"kind": "waypoint", "north_m": 1.0}, "go together"),
    ({"kind": "waypoint", "north_m": 1e6, "east_m": 0.0}, "beyond"),
    ({"kind": "loiter_turns", "turns": 0.0}, "turns"),
    ({"kind": "loiter_time"}, "time_s"),
    ({"kind": "change_speed"}, "speed_mps"),
    ({"kind": "jump", "jump_to": -1}, "jump_to"),
    ({"kind": "jump", "jump_to": 0, "repeat": -2}, "repeat"),
    ({"kind": "loiter_to_alt"}, "altitude"),
    ({"kind": "rtl", "north_m": 0.0, "east_m": 0.0}, "no position"),
])
def test_bad_items_are_refused_with_a_reason(kw: dict[str, object], msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        NavItem(**kw)  # type: ignore[arg-type]


# -- the navigator's state machine ---------------------------------------------------------

def _square() -> list[NavItem]:
    return [NavItem("waypoint", 600.0, 0.0), NavItem("waypoint", 600.0, 400.0),
            NavItem("waypoint", 0.0, 400.0), NavItem("waypoint", 0.0, 0.0)]


def test_waypoints_reached_in_order_within_the_acceptance_radius() -> None:
    nav = Navigator(0.0)
    nav.load_mission(_square())
    nav.start_mission()
    fly(nav, Kinematic(), 150.0)
    assert [s for s, *_ in nav.reached_log] == [0, 1, 2, 3]
    assert all(how == "radius" and d <= nav.params.wp_radius_m for _s, _t, d, how
               in nav.reached_log)
    assert waypoints_in_order(_square(), nav.reached_log)
    kinds = [e.kind for e in nav.pop_events()]
    assert kinds.count("reached") == 4 and "mission_end" in kinds
    assert nav.mode == "LOITER"  # after the last item: loiter about it


def test_pass_by_offsets_the_leg_to_the_left_of_the_point() -> None:
    """pass_by_m = 50 (the point on the right): the leg runs 50 m to its left; the waypoint
    counts abeam the point, at that distance."""
    nav = Navigator(0.0)
    items = [NavItem("waypoint", 800.0, 0.0, acceptance_m=5.0, pass_by_m=50.0),
             NavItem("waypoint", 1600.0, 0.0)]
    nav.load_mission(items)
    nav.start_mission()
    track = fly(nav, Kinematic(), 45.0)
    seq, t_r, dist, how = nav.reached_log[0]
    assert (seq, how) == (0, "pass-by")
    assert dist == pytest.approx(50.0, abs=1.0)
    _t, n_r, e_r = min(track, key=lambda p: abs(p[0] - t_r))
    assert (n_r, e_r) == pytest.approx((800.0, -50.0), abs=1.0)  # west: the point on its right


def test_a_waypoint_out_of_reach_is_passed_at_its_finish_line() -> None:
    """60 m to the right, 30 m ahead, 5 m radius: the 91 m turn radius at 35 deg cannot
    reach it; crossing the line through it square to the leg counts it, not in order."""
    nav = Navigator(0.0)
    items = [NavItem("waypoint", 30.0, 60.0, acceptance_m=5.0), NavItem("waypoint", 30.0, 900.0)]
    nav.load_mission(items)
    nav.start_mission()
    fly(nav, Kinematic(), 20.0)
    seq, _t, dist, how = nav.reached_log[0]
    assert (seq, how) == (0, "finish line") and dist > 5.0
    assert not waypoints_in_order(items, nav.reached_log)


def test_loiter_turns_time_and_to_alt() -> None:
    r = 150.0
    v = 25.0
    lap = 2.0 * math.pi * r / v
    nav = Navigator(0.0)
    nav.load_mission([NavItem("loiter_turns", 0.0, r, turns=2.0, radius_m=r),
                      NavItem("loiter_time", 0.0, r, time_s=30.0, radius_m=r),
                      NavItem("loiter_to_alt", 0.0, r, alt_msl_m=160.0, radius_m=r),
                      NavItem("loiter_unlim", 0.0, r, radius_m=r)])
    nav.start_mission()
    k = Kinematic(v=v)  # on the circle already (west point, heading north, clockwise)
    fly(nav, k, 2.0 * lap + 40.0 + 60.0)
    hist = [(t, e.kind, e.seq) for t, e in nav.history if e.kind == "reached"]
    t_turns, t_time, t_alt = hist[0][0], hist[1][0], hist[2][0]
    assert t_turns == pytest.approx(2.0 * lap, abs=1.5)
    assert t_time - t_turns == pytest.approx(30.0, abs=0.5)  # captured at once
    # altitude lag 5 s from 100 m to 160 m: within 5 m after 5·ln(60/5) s
    assert t_alt - t_time == pytest.approx(5.0 * math.log(60.0 / 5.0), abs=0.2)
    assert nav.current == 3 and nav.mode == "AUTO"


def test_jump_repeats_then_goes_on() -> None:
    items = [NavItem("waypoint", 400.0, 0.0), NavItem("waypoint", 400.0, 400.0),
             NavItem("jump", jump_to=0, repeat=2), NavItem("waypoint", 0.0, 0.0)]
    assert planned_waypoints(items) == [0, 1, 0, 1, 0, 1, 3]
    nav = Navigator(0.0)
    nav.load_mission(items)
    nav.start_mission()
    fly(nav, Kinematic(), 400.0)
    assert [s for s, *_ in nav.reached_log] == [0, 1, 0, 1, 0, 1, 3]
    assert waypoints_in_order(items, nav.reached_log)
    assert planned_waypoints([NavItem("waypoint", 1.0, 0.0),
                              NavItem("jump", jump_to=0, repeat=-1)]) is None


def test_rtl_item_change_speed_and_events() -> None:
    nav = Navigator(0.0)
    nav.load_mission([NavItem("change_speed", speed_mps=28.0), NavItem("waypoint", 800.0, 0.0),
                      NavItem("rtl")])
    nav.start_mission()
    assert nav.speed_target_mps == 28.0 and nav.current == 1
    k = Kinematic()
    fly(nav, k, 200.0)
    assert nav.mode == "RTL"
    assert nav.alt_target_msl_m == pytest.approx(nav.params.rtl_alt_agl_m)
    assert math.hypot(k.n, k.e) == pytest.approx(nav.params.loiter_radius_m, abs=2.0)
    kinds = [(e.kind, e.seq) for _t, e in nav.history]
    assert ("reached", 0) in kinds and ("reached", 2) in kinds and ("mission_end", 2) in kinds


def test_set_current_pause_resume_goto_loiter_here_rtl() -> None:
    nav = Navigator(0.0)
    assert not nav.active and nav.mode == "GUIDED"
    with pytest.raises(ValueError, match="needs a mission"):
        nav.set_mode("AUTO")
    nav.load_mission(_square())
    with pytest.raises(ValueError, match="no item 9"):
        nav.set_current(9)
    nav.set_current(2)
    assert nav.current == 2 and nav.mode == "GUIDED"  # only set, not flown
    nav.set_mode("AUTO")
    k = Kinematic()
    out = nav.update(0.0, k.n, k.e, k.h, *k.vel)
    assert out.seq == 2 and out.path == ("line", 0.0, 0.0, 0.0, 400.0)
    fly(nav, k, 5.0)
    nav.pause()
    assert nav.paused and nav.mode == "AUTO" and nav.last.path is not None
    p = (k.n, k.e)
    fly(nav, k, 60.0, t0=5.0)
    assert math.hypot(k.n - p[0], k.e - p[1]) == pytest.approx(
        nav.params.loiter_radius_m, abs=3.0)  # circling where it paused
    nav.resume()
    assert not nav.paused and nav.current == 2
    nav.goto(1500.0, 0.0, 150.0)
    assert nav.mode == "GUIDED" and nav.alt_target_msl_m == 150.0
    fly(nav, k, 250.0, t0=60.0)
    assert math.hypot(k.n - 1500.0, k.e) == pytest.approx(nav.params.loiter_radius_m, abs=3.0)
    with pytest.raises(ValueError, match="envelope"):
        nav.goto(0.0, 0.0, 5000.0)
    assert nav.alt_target_msl_m == 150.0  # the refused goto changed nothing
    nav.loiter_here(-80.0)
    assert nav.mode == "LOITER" and nav.last.seq == -1
    nav.return_to_launch()
    assert nav.mode == "RTL"
    fly(nav, k, 400.0, t0=250.0)
    assert math.hypot(k.n, k.e) == pytest.approx(nav.params.loiter_radius_m, abs=3.0)
    modes = [e.text for _t, e in nav.history if e.kind == "mode"]
    assert modes == ["AUTO", "GUIDED", "LOITER", "RTL"]


def test_setting_the_mode_flown_already_changes_nothing() -> None:
    """set_mode of the mode flown already (a ground station repeating its command): the
    path, the item and the events stay as they were; GUIDED with no target stays idle."""
    nav = Navigator(0.0)
    nav.set_mode("GUIDED")
    assert not nav.active and nav.update(0.0, 5.0, 5.0, 100.0, 25.0, 0.0).path is None
    nav.load_mission(_square())
    k = Kinematic()
    t = 0.0
    for mode, enter in (("AUTO", nav.start_mission), ("LOITER", nav.loiter_here),
                        ("RTL", nav.return_to_launch)):
        enter()
        fly(nav, k, t + 20.0, t0=t)  # 500 m on: a restarted leg or circle would move
        t += 20.0
        before = nav.update(t, k.n, k.e, k.h, *k.vel)
        seen = len(nav.history)
        nav.set_mode(mode)
        after = nav.update(t, k.n, k.e, k.h, *k.vel)
        assert nav.mode == mode and after.path == before.path and after.seq == before.seq
        assert len(nav.history) == seen, nav.history[seen:]


def test_loiter_here_circles_the_present_point_at_the_radius_asked_or_wp_loiter_rad() -> None:
    """LOITER about where the vehicle is: radius 0 is WP_LOITER_RAD (clockwise), a radius
    given is flown as given, < 0 counter-clockwise."""
    for asked, flown in ((0.0, NavParams().loiter_radius_m), (80.0, 80.0), (-80.0, -80.0)):
        nav = Navigator(0.0)
        nav.update(0.0, 120.0, -40.0, 100.0, 25.0, 0.0)
        nav.loiter_here(asked)
        out = nav.update(0.02, 120.5, -40.0, 100.0, 25.0, 0.0)
        assert out.path == ("circle", 120.0, -40.0, flown), asked


def test_a_waypoint_is_reached_at_exactly_its_acceptance_radius() -> None:
    """Within the acceptance radius counts, its edge included (ArduPlane: distance <=
    radius): 30 m short of a last waypoint with a 30 m radius it is reached, 30.01 m not."""
    for short_m, reached in ((30.01, False), (30.0, True)):
        nav = Navigator(0.0)
        nav.load_mission([NavItem("waypoint", 600.0, 0.0, acceptance_m=30.0)])
        nav.start_mission()
        nav.update(0.0, 0.0, 0.0, 100.0, 25.0, 0.0)
        nav.update(0.02, 600.0 - short_m, 0.0, 100.0, 25.0, 0.0)
        assert [(s, how, d) for s, _t, d, how in nav.reached_log] == (
            [(0, "radius", short_m)] if reached else []), short_m


def test_refused_missions_keep_the_old_one() -> None:
    nav = Navigator(0.0)
    nav.load_mission(_square())
    bad = [
        ([NavItem("waypoint", 1.0, 1.0, alt_msl_m=2.0)], "item 0 \\(waypoint\\): altitude"),
        ([NavItem("change_speed", speed_mps=80.0)], "airspeed"),
        ([NavItem("waypoint", 1.0, 1.0), NavItem("jump", jump_to=5)], "jump target 5"),
        ([NavItem("jump", jump_to=0)], "itself"),
        ([NavItem("change_speed", speed_mps=20.0), NavItem("jump", jump_to=0)],
         "no navigation item between"),
        ([NavItem("waypoint", 1.0, 1.0)] * (NAV_MAX_ITEMS + 1), "at most"),
    ]
    for items, msg in bad:
        with pytest.raises(ValueError, match=msg):
            nav.load_mission(items)
        assert nav.mission == tuple(_square())
    nav.clear_mission()
    assert nav.mission == () and nav.current == -1


def test_non_finite_state_keeps_the_last_output() -> None:
    nav = Navigator(0.0)
    nav.load_mission(_square())
    nav.start_mission()
    good = nav.update(0.0, 10.0, 5.0, 100.0, 25.0, 0.0)
    assert nav.update(0.02, math.nan, 5.0, 100.0, 25.0, 0.0) is good


def test_with_params_sets_a_live_navigator_or_refuses() -> None:
    nav = Navigator(0.0)
    with_params(nav, {"WP_RADIUS": 30.0})
    assert nav.params.wp_radius_m == 30.0 and nav.params.l1.period_s == 15.0
    with pytest.raises(ValueError, match="NAVL1_DAMPING"):
        with_params(nav, {"WP_RADIUS": 50.0, "NAVL1_DAMPING": 2.0})
    assert nav.params.wp_radius_m == 30.0  # refused: nothing changed


def test_nav_params_from_values() -> None:
    p = NavParams.from_values({"WP_RADIUS": 30.0, "RTL_ALTITUDE": -1.0})
    assert p.wp_radius_m == 30.0 and p.rtl_alt_agl_m is None
    assert NavParams.from_values(p.values()) == p
    with pytest.raises(ValueError, match="ROLL_LIMIT_DEG"):
        NavParams.from_values({"ROLL_LIMIT_DEG": 80.0})


# -- files ------------------------------------------------------------------------------------

HOME = (math.radians(47.0), math.radians(8.0), 0.0)


def _latlon(n: float, e: float) -> tuple[float, float]:
    lat, lon = ne_to_latlon(n, e, HOME[0], HOME[1])
    return math.degrees(lat), math.degrees(lon)


def _plan_item(cmd: int, frame: int, params: list[float | None], jid: int) -> dict[str, object]:
    return {"type": "SimpleItem", "command": cmd, "frame": frame, "params": params,
            "doJumpId": jid, "autoContinue": True}


def test_plan_file(tmp_path: Path) -> None:
    la, lo = _latlon(500.0, 0.0)
    lb, lob = _latlon(500.0, 300.0)
    plan = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "mission": {"plannedHomePosition": [47.0, 8.0, 0.0], "items": [
                _plan_item(16, 3, [0, 25, 0, None, la, lo, 100], 1),
                _plan_item(178, 2, [1, 27, -1, 0, 0, 0, 0], 2),
                _plan_item(18, 3, [2, 0, -120, 0, lb, lob, 120], 3),
                _plan_item(177, 2, [1, 1, 0, 0, 0, 0, 0], 4),
                _plan_item(20, 2, [0, 0, 0, 0, 0, 0, 0], 5)]}}
    f = tmp_path / "m.plan"
    f.write_text(json.dumps(plan))
    items = load_nav_file(f, HOME)
    assert [i.kind for i in items] == ["waypoint", "change_speed", "loiter_turns", "jump", "rtl"]
    assert (items[0].north_m, items[0].east_m) == pytest.approx((500.0, 0.0), abs=1e-6)
    assert items[0].alt_msl_m == 100.0 and items[0].acceptance_m == 25.0
    # speed type 1 (QGC's and MAVSDK's): a minimum ground speed, as ArduPlane takes it
    assert items[1].ground_speed_mps == 27.0 and items[1].speed_mps is None
    assert items[2].radius_m == -120.0 and items[2].turns == 2.0
    assert items[3].jump_to == 0 and items[3].repeat == 1  # doJumpId 1 → index 0


def test_wpl_file_skips_home_and_counts_jumps_with_it(tmp_path: Path) -> None:
    la, lo = _latlon(400.0, 0.0)
    lb, lob = _latlon(400.0, 400.0)
    lines = ["QGC WPL 110",
             "0\t1\t0\t16\t0\t0\t0\t0\t47.0\t8.0\t0\t1",
             f"1\t0\t3\t16\t0\t0\t0\t0\t{la}\t{lo}\t100\t1",
             f"2\t0\t3\t16\t0\t0\t0\t0\t{lb}\t{lob}\t100\t1",
             "3\t0\t2\t177\t1\t3\t0\t0\t0\t0\t0\t1",
             "4\t0\t3\t17\t0\t0\t80\t0\t47.0\t8.0\t120\t1"]
    f = tmp_path / "m.waypoints"
    f.write_text("\n".join(lines) + "\n")
    items = load_wpl(f, HOME)
    assert [i.kind for i in items] == ["waypoint", "waypoint", "jump", "loiter_unlim"]
    assert items[2].jump_to == 0 and items[2].repeat == 3
    assert (items[1].north_m, items[1].east_m) == pytest.approx((400.0, 400.0), abs=1e-6)
    assert items[3].radius_m == 80.0


@pytest.mark.parametrize(("text", "msg"), [
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\t1\n1\t0\t3\t21\t0\t0\t0\t0\t47\t8\t50\t1\n",
     "MAV_CMD 21 is not supported"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\t1\n1\t0\t3\t16\t0\t0\t0\t0\tnan\t8\t50\t1\n",
     "latitude: must be a finite number"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\t1\n1\t0\t3\t16\t0\t0\t0\t0\t47\t8\n",
     "needs 12 fields"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\t1\n2\t0\t3\t16\t0\t0\t0\t0\t47\t8\t50\t1\n",
     "item number 2, expected 1"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\t1\n1\t0\t10\t16\t0\t0\t0\t0\t47\t8\t50\t1\n",
     "frame 10 is not supported"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\t1\n1\t0\t3\t16\t5\t0\t0\t0\t47\t8\t50\t1\n",
     "hold time"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\t1\n1\t0\t2\t177\t7\t1\t0\t0\t0\t0\t0\t1\n",
     "jump target 7"),
    ("QGC WPL 120\n", "first line must be 'QGC WPL 110'"),
    ("{not json", "not valid JSON"),
    ('{"fileType": "Plan", "mission": {"items": [{"type": "ComplexItem"}]}}',
     "ComplexItem' is not supported"),
    ('{"fileType": "Plan", "mission": {"items": [{"type": "SimpleItem", "command": 16, '
     '"frame": 3, "params": [0, 0, 0]}]}}', "needs 7 parameters"),
    ("hello", "neither a QGroundControl .plan"),
])
def test_malformed_files_are_refused(tmp_path: Path, text: str, msg: str) -> None:
    f = tmp_path / "bad.txt"
    f.write_text(text)
    with pytest.raises(NavFileError, match=msg) as exc:
        load_nav_file(f, HOME)
    assert "\n" not in str(exc.value) and str(f) in str(exc.value)


def test_too_many_items(tmp_path: Path) -> None:
    rows = ["QGC WPL 110", "0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\t1"]
    rows += [f"{i}\t0\t3\t16\t0\t0\t0\t0\t47.001\t8\t50\t1" for i in range(1, NAV_MAX_ITEMS + 2)]
    f = tmp_path / "big.waypoints"
    f.write_text("\n".join(rows))
    with pytest.raises(NavFileError, match=f"at most {NAV_MAX_ITEMS}"):
        load_wpl(f, HOME)
    g = tmp_path / "big.plan"
    g.write_text(json.dumps({"fileType": "Plan", "mission": {"items": [
        _plan_item(16, 3, [0, 0, 0, 0, 47.001, 8.0, 50], i) for i in range(NAV_MAX_ITEMS + 1)]}}))
    with pytest.raises(NavFileError, match="at most"):
        load_plan(g, HOME)


# -- mission files ----------------------------------------------------------------------------

BASE = """
[mission]
name = "t"
duration_s = 10.0
[initial]
h_m = 100.0
[reference]
kind = "schedule"
altitude = { kind = "steps", points = [[0.0, 100.0]] }
airspeed = { kind = "steps", points = [[0.0, 25.0]] }
"""


@pytest.mark.parametrize(("extra", "msg"), [
    ('[[nav]]\nkind = "waypoint"\nnorth_m = 1.0\neast_m = 0.0\nheight = 3\n',
     "unknown key\\(s\\) \\['height'\\]"),
    ('[[nav]]\nkind = "warp"\n', "unknown navigation item kind"),
    ('[[nav]]\nkind = "waypoint"\nnorth_m = nan\neast_m = 0.0\n', "finite"),
    ('[[nav]]\nkind = "waypoint"\nnorth_m = 1.0\neast_m = 0.0\nalt_m = 3000.0\n',
     "outside the envelope"),
    ('[[nav]]\nkind = "waypoint"\nnorth_m = 1.0\nlat_deg = 47.0\nlon_deg = 8.0\n', "not both"),
    ('[navigation]\nWP_RADIUS = -3\n[[nav]]\nkind = "loiter_unlim"\n', "WP_RADIUS"),
    ('[navigation]\nBOGUS = 1\n', "unknown key"),
    ('[navigation]\nfile = "nowhere.plan"\n', "no such file"),
    ('[expect]\nxtrack_rms_max_m = 3.0\n', "need navigation items"),
])
def test_mission_nav_tables_are_validated(tmp_path: Path, extra: str, msg: str) -> None:
    f = tmp_path / "m.toml"
    f.write_text(BASE + extra)
    with pytest.raises(MissionError, match=msg) as exc:
        load_mission(f)
    assert "\n" not in str(exc.value)


def test_mission_nav_in_lat_lon_and_from_a_file(tmp_path: Path) -> None:
    la, lo = _latlon(300.0, -200.0)
    f = tmp_path / "m.toml"
    f.write_text(BASE + f'[[nav]]\nkind = "waypoint"\nlat_deg = {la}\nlon_deg = {lo}\n'
                 'alt_m = 120.0\n')
    m = load_mission(f)
    assert (m.nav[0].north_m, m.nav[0].east_m) == pytest.approx((300.0, -200.0), abs=1e-6)
    (tmp_path / "w.waypoints").write_text(
        "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\t1\n"
        f"1\t0\t3\t16\t0\t0\t0\t0\t{la}\t{lo}\t80\t1\n")
    g = tmp_path / "n.toml"
    g.write_text(BASE + '[navigation]\nfile = "w.waypoints"\nWP_RADIUS = 50.0\n')
    m2 = load_mission(g)
    assert m2.nav[0].alt_msl_m == 80.0 and m2.nav_params == {"WP_RADIUS": 50.0}


def test_shipped_nav_missions_load() -> None:
    root = Path(__file__).resolve().parents[1] / "missions"
    for name in ("square.toml", "square_wind.toml", "loiter.toml"):
        m = load_mission(root / name)
        assert m.nav and "e_h_rms_max_m" in m.expect
    sq = load_mission(root / "square.toml")
    assert planned_waypoints(sq.nav) == list(range(len(sq.nav)))
    assert np.isclose(sq.expect["xtrack_rms_max_m"], 5.0)


def test_cli_nav_file_errors_are_one_line_usage_errors(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    from autopilot.app.cli import main

    bad = tmp_path / "bad.waypoints"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\t1\n"
                   "1\t0\t3\t84\t0\t0\t0\t0\t47\t8\t50\t1\n")
    root = Path(__file__).resolve().parents[1]
    rc = main(["fly", str(root / "missions" / "square.toml"), "--nav", str(bad),
               "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err.count("\n") == 0 and "MAV_CMD 84 is not supported" in err
    assert not (tmp_path / "out").exists()


def test_a_ground_speed_item_sets_a_minimum_ground_speed_and_keeps_the_airspeed() -> None:
    """As ArduPlane takes a mission's DO_CHANGE_SPEED of speed type 1: the ground speed is a
    minimum from then on (the flight raises the airspeed to hold it), and the airspeed
    target an earlier item set is kept; a NavItem holds one speed."""
    wp = NavItem("waypoint", 2000.0, 0.0)
    nav = Navigator(0.0)
    nav.load_mission([NavItem("change_speed", speed_mps=27.0),
                      NavItem("change_speed", ground_speed_mps=20.0), wp])
    assert nav.min_ground_speed_mps is None
    nav.start_mission()
    assert nav.speed_target_mps == 27.0 and nav.min_ground_speed_mps == 20.0
    texts = [e.text for e in nav.pop_events() if e.kind == "text"]
    assert any(t.startswith("item 1: minimum ground speed 20.0 m/s") for t in texts), texts
    with pytest.raises(ValueError, match="needs its airspeed"):
        NavItem("change_speed")
    for bad in ({"speed_mps": 25.0, "ground_speed_mps": 20.0},
                {"speed_mps": 25.0, "reset": "airspeed"}):
        with pytest.raises(ValueError, match="one of the three"):
            NavItem("change_speed", **bad)
    with pytest.raises(ValueError, match="ground_speed_mps must be > 0"):
        NavItem("change_speed", ground_speed_mps=0.0)
    with pytest.raises(ValueError, match="has no speed"):
        NavItem("waypoint", 100.0, 0.0, ground_speed_mps=20.0)


def test_a_speed_reset_and_what_a_speed_item_does_not_fly() -> None:
    """A change_speed with a part this vehicle does not fly (a climb speed, a throttle) flies
    the rest and says what it did not; a reset returns the airspeed to the cruise (the
    flight's airspeed at its start) and ends a minimum ground speed."""
    wp = NavItem("waypoint", 2000.0, 0.0)
    nav = Navigator(0.0)
    nav.cruise_airspeed_mps = 24.0
    nav.load_mission([NavItem("change_speed", speed_mps=28.0, unflown="throttle 60 %"),
                      NavItem("change_speed", ground_speed_mps=20.0),
                      NavItem("change_speed", unflown="climb speed 3 m/s"),
                      NavItem("change_speed", reset="ground_speed"),
                      NavItem("change_speed", reset="airspeed"), wp])
    nav.start_mission()
    assert nav.speed_target_mps == 24.0 and nav.min_ground_speed_mps is None
    texts = [e.text for e in nav.pop_events() if e.kind == "text"]
    assert texts == [
        "item 0: throttle 60 % not flown (the autopilot sets its climb and throttle)",
        "item 1: minimum ground speed 20.0 m/s (the airspeed rises within the envelope to "
        "hold it against a headwind)",
        "item 2: climb speed 3 m/s not flown (the autopilot sets its climb and throttle)",
        "item 3: no minimum ground speed from now on",
        "item 4: airspeed back to the cruise, 24.0 m/s"], texts
    with pytest.raises(ValueError, match="no speed reset"):
        NavItem("waypoint", 100.0, 0.0, unflown="x")
