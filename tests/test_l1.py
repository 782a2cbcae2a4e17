"""L1 guidance's formulas and edges, each against its definition written out here (Park,
Deyst & How 2004; ArduPilot's AP_L1_Control): what a mutation run over
autopilot/guidance/l1.py found untested (docs/mutation.md)."""

from __future__ import annotations

import math

import pytest

from autopilot.guidance.l1 import L1Params, l1_loiter, l1_waypoint


def test_the_parameter_ranges_include_their_ends() -> None:
    for period in (1.0, 60.0):
        L1Params(period_s=period)
    for damping in (0.6, 1.0):
        L1Params(damping=damping)
    for bad in (math.nextafter(1.0, 0.0), math.nextafter(60.0, 99.0), math.nan):
        with pytest.raises(ValueError, match="period_s"):
            L1Params(period_s=bad)
    for bad in (math.nextafter(0.6, 0.0), math.nextafter(1.0, 2.0), math.nan):
        with pytest.raises(ValueError, match="damping"):
            L1Params(damping=bad)
    L1Params(roll_limit_rad=math.radians(60.0))
    for bad in (0.0, math.nextafter(math.radians(60.0), 2.0), math.nan):
        with pytest.raises(ValueError, match="roll_limit_rad"):
            L1Params(roll_limit_rad=bad)


def test_past_the_end_of_a_leg_by_more_than_three_seconds_it_turns_back() -> None:
    """Leg A (0, 0) → B (1000 m north, 0); flying north at 20 m/s, 10 m east of the line:
    2 s past B it still follows the line (nav bearing north); 4 s past B it flies back
    to B (bearing about south)."""
    p = L1Params()
    v = 20.0
    on_line = l1_waypoint(p, 0.0, 0.0, 1000.0, 0.0, 1000.0 + 2.0 * v, 10.0, v, 0.0)
    back = l1_waypoint(p, 0.0, 0.0, 1000.0, 0.0, 1000.0 + 4.0 * v, 10.0, v, 0.0)
    assert abs(on_line.nav_bearing_rad) < 0.5
    to_b = math.atan2(0.0 - 10.0, 1000.0 - (1000.0 + 4.0 * v))
    assert back.nav_bearing_rad == pytest.approx(to_b, abs=1e-12)


def test_the_line_law_is_k_v2_over_l1_sin_eta() -> None:
    """a = 4ζ²·V²/L1·sin(η₁ + η₂), L1 = ζTV/π, η₁ = asin(e/L1), η₂ the velocity's angle."""
    p = L1Params(period_s=17.0, damping=0.8)
    vn, ve = 21.0, 3.0
    v = math.hypot(vn, ve)
    l1 = 0.8 * 17.0 * v / math.pi
    out = l1_waypoint(p, 0.0, 0.0, 2000.0, 0.0, 300.0, -12.0, vn, ve)  # 12 m left (west)
    eta = math.asin(12.0 / l1) + math.atan2(vn * 0.0 - ve * 1.0, vn * 1.0 + ve * 0.0)
    assert out.a_lat_mps2 == pytest.approx(4 * 0.8 ** 2 * v * v / l1 * math.sin(eta),
                                           rel=1e-12)
    assert out.xtrack_m == pytest.approx(-12.0)


def test_inside_a_circle_the_loiter_law_is_pd_on_the_radius_plus_centripetal() -> None:
    """Radial error e < 0 (inside), no radial speed, tangential speed V: a = e·ω² + V²/(R + e)
    with ω = 2π/T, whatever the direction's sign; on the circle a = V²/R."""
    p = L1Params(period_s=20.0)
    r, v, e = 150.0, 22.0, -8.0
    w = 2.0 * math.pi / 20.0
    out = l1_loiter(p, 0.0, 0.0, r, r + e, 0.0, 0.0, v)  # north of the centre, moving east
    assert out.a_lat_mps2 == pytest.approx(e * w * w + v * v / (r + e), rel=1e-12)
    on = l1_loiter(p, 0.0, 0.0, r, r, 0.0, 0.0, v)
    assert on.a_lat_mps2 == pytest.approx(v * v / r, rel=1e-12) and on.on_circle
    ccw = l1_loiter(p, 0.0, 0.0, -r, r, 0.0, 0.0, -v)  # anticlockwise: moving west
    assert ccw.a_lat_mps2 == pytest.approx(-v * v / r, rel=1e-12)


def test_on_the_circle_the_nav_bearing_is_the_tangent_it_flies() -> None:
    """North of the centre a clockwise loiter flies east (π/2), an anticlockwise one west."""
    p = L1Params()
    cw = l1_loiter(p, 0.0, 0.0, 120.0, 120.0, 0.0, 0.0, 20.0)
    ccw = l1_loiter(p, 0.0, 0.0, -120.0, 120.0, 0.0, 0.0, -20.0)
    assert cw.on_circle and ccw.on_circle
    assert math.cos(cw.nav_bearing_rad - math.pi / 2) == pytest.approx(1.0)
    assert math.cos(ccw.nav_bearing_rad + math.pi / 2) == pytest.approx(1.0)


def test_over_the_centre_the_radial_direction_is_the_velocitys() -> None:
    """At the centre (d < 0.1 m) the law takes the velocity's direction as radial: flying
    north at V there it is moving straight out with no tangential speed, radial error −R,
    so a = −R·ω² + V·2ζω (the PD law; the centripetal term is 0)."""
    p = L1Params()
    w = 2.0 * math.pi / p.period_s
    at = l1_loiter(p, 0.0, 0.0, 100.0, 0.0, 0.0, 20.0, 0.0)
    assert at.a_lat_mps2 == pytest.approx(-100.0 * w * w + 20.0 * 2.0 * p.damping * w,
                                          rel=1e-12)


@pytest.mark.parametrize("heading_deg", [45.0, 90.0, 200.0, -60.0])
def test_over_the_centre_the_law_is_the_same_whatever_the_heading(heading_deg: float) -> None:
    """A circle has no preferred direction: at its centre, flying at V on any heading, the
    velocity is radial (no tangential part), so a = −R·ω² + V·2ζω as flying north, and
    the nav bearing turns with the heading."""
    p = L1Params()
    w = 2.0 * math.pi / p.period_s
    psi = math.radians(heading_deg)
    at = l1_loiter(p, 0.0, 0.0, 100.0, 0.0, 0.0, 20.0 * math.cos(psi), 20.0 * math.sin(psi))
    north = l1_loiter(p, 0.0, 0.0, 100.0, 0.0, 0.0, 20.0, 0.0)
    assert at.a_lat_mps2 == pytest.approx(-100.0 * w * w + 20.0 * 2.0 * p.damping * w,
                                          rel=1e-12)
    assert at.xtrack_m == pytest.approx(north.xtrack_m, abs=1e-12)
    turned = (at.nav_bearing_rad - north.nav_bearing_rad - psi + math.pi) % (2 * math.pi)
    assert turned - math.pi == pytest.approx(0.0, abs=1e-12)


#: (pos_n, pos_e, vn, ve) on the leg A (0, 0) → B (1000 m, 0) at 20 m/s: behind A (flying
#: to A), on the line, 2 s past B (still the line), 4 s past B (back to B); each velocity off
#: the axes.
_CASES = [(-300.0, 40.0, 12.0, 16.0), (400.0, -15.0, 19.0, 6.245), (1040.0, 10.0, 16.0, -12.0),
          (1080.0, 10.0, 12.0, 16.0)]


@pytest.mark.parametrize("case", range(len(_CASES)))
@pytest.mark.parametrize("turn_deg", [37.0, 123.0, -150.0])
def test_each_case_is_the_same_law_on_a_leg_of_any_direction(case: int, turn_deg: float
                                                             ) -> None:
    """The geometry turned about A by an angle: the lateral acceleration, bank and cross-track
    error are the same, and the nav bearing turns by that angle."""
    p = L1Params()
    c, s_ = math.cos(math.radians(turn_deg)), math.sin(math.radians(turn_deg))

    def turn(n: float, e: float) -> tuple[float, float]:
        return c * n - s_ * e, s_ * n + c * e

    pn, pe, vn, ve = _CASES[case]
    base = l1_waypoint(p, 0.0, 0.0, 1000.0, 0.0, pn, pe, vn, ve)
    out = l1_waypoint(p, 0.0, 0.0, *turn(1000.0, 0.0), *turn(pn, pe), *turn(vn, ve))
    assert out.a_lat_mps2 == pytest.approx(base.a_lat_mps2, rel=1e-9, abs=1e-9)
    assert out.phi_cmd_rad == pytest.approx(base.phi_cmd_rad, rel=1e-9, abs=1e-12)
    assert out.xtrack_m == pytest.approx(base.xtrack_m, rel=1e-9, abs=1e-9)
    d = out.nav_bearing_rad - base.nav_bearing_rad - math.radians(turn_deg)
    assert math.remainder(d, 2.0 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert abs(base.a_lat_mps2) > 0.1  # each case turns: the law is exercised
