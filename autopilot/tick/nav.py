"""Navigation's per-tick arithmetic, written once: the L1 guidance laws (:func:`l1_line`,
:func:`l1_circle`), one tick of the navigator on its state vector (:func:`nav_tick`: the L1
law of the path flown, the capture and sweep of a loiter, the test of the active item) and
the cross-track score (:func:`score_add`).

:class:`~autopilot.guidance.navigator.Navigator` keeps its path and item test in a
:data:`NAV` vector and calls :func:`nav_tick` every tick; what it *decides* — the next item,
a mode, an event — stays in Python, at the tick :func:`nav_tick` reports an item done.  A
burst (:mod:`autopilot.tick.step`) calls the same function on the navigator's own vector and
leaves such a tick to Python.  The laws themselves, their sources and their properties are
described in :mod:`autopilot.guidance.l1`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from autopilot.tick import native as _native
from autopilot.tick.kernel import Layout

Vec = NDArray[np.float64]

_compile, COMPILED = _native.compiler()

#: ArduPilot's 1/π in L1 = (1/π)·ζ·T·V.
_INV_PI = 1.0 / math.pi

#: The navigator's state: the path flown (kind and its four numbers: a line's A and B, a
#: circle's centre and radius, m), the L1 parameters (period s, damping, roll limit rad, g
#: m/s²), the item test (its kind, the item's point m, the switch distance m, pass-by 1/0, the
#: goal: turns in rad, seconds or altitude m MSL, the altitude tolerance m), the loiter's
#: capture time (s; NaN: not captured), last bearing from the centre (rad; NaN: none) and
#: swept angle (rad), the last good inputs (t s, north, east, altitude m), the active item
#: reported (-1: none), the output (bank command rad, cross-track error m, on the circle 1/0,
#: the L1 bearing rad) and the test's verdict (how, the distance to the point m).
NAV = Layout("navigator", (
    ("path", 1), ("p", 4), ("period_s", 1), ("damping", 1), ("roll_limit_rad", 1),
    ("g_mps2", 1), ("check", 1), ("item_ne", 2), ("switch_m", 1), ("pass_by", 1),
    ("goal", 1), ("alt_tol_m", 1), ("captured_t", 1), ("bearing", 1), ("swept_rad", 1),
    ("t_s", 1), ("pos", 2), ("h_m", 1), ("seq", 1), ("phi_cmd", 1), ("xtrack_m", 1),
    ("on_circle", 1), ("nav_bearing", 1), ("how", 1), ("dist_m", 1),
))
N_PATH, N_P = NAV["path"], NAV["p"]
N_PERIOD, N_DAMP, N_ROLL, N_G = NAV["period_s"], NAV["damping"], NAV["roll_limit_rad"], \
    NAV["g_mps2"]
N_CHECK, N_ITEM, N_SWITCH, N_PASS_BY = NAV["check"], NAV["item_ne"], NAV["switch_m"], \
    NAV["pass_by"]
N_GOAL, N_ALT_TOL = NAV["goal"], NAV["alt_tol_m"]
N_CAPT, N_BEAR, N_SWEPT = NAV["captured_t"], NAV["bearing"], NAV["swept_rad"]
N_T, N_POS, N_H, N_SEQ = NAV["t_s"], NAV["pos"], NAV["h_m"], NAV["seq"]
N_PHI, N_XT, N_ON_CIRCLE, N_NAV_BEARING = NAV["phi_cmd"], NAV["xtrack_m"], NAV["on_circle"], \
    NAV["nav_bearing"]
N_HOW, N_DIST = NAV["how"], NAV["dist_m"]

#: Path kinds.
PATH_NONE, PATH_LINE, PATH_CIRCLE = 0.0, 1.0, 2.0
#: Item tests: none (not in AUTO, paused, or no item), a waypoint, the three loiters that
#: end (turns, time, altitude), a loiter that does not, a takeoff's climb (done at its
#: altitude less the tolerance, on its line).
CHECK_NONE, CHECK_WAYPOINT, CHECK_TURNS, CHECK_TIME, CHECK_ALT, CHECK_LOITER, CHECK_CLIMB = (
    0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
#: How a waypoint was reached (HOW_NAMES: the navigator's words).
HOW_NONE, HOW_RADIUS, HOW_FINISH, HOW_PASS_BY = 0.0, 1.0, 2.0, 3.0
HOW_NAMES = ("", "radius", "finish line", "pass-by")
#: What :func:`nav_tick` found.
NAV_OK, NAV_DONE, NAV_BAD_INPUT = 0, 1, 2

#: The cross-track score: capture time (s), the leg flown (seq; start time s, NaN: none),
#: Σ xtrack², the ticks counted, max |xtrack| (m).
SCORE = Layout("nav score", (("capture_s", 1), ("leg_seq", 1), ("leg_t0", 1), ("sq_sum", 1),
                             ("n", 1), ("max_m", 1)))
S_CAPTURE, S_SEQ, S_T0, S_SQ, S_N, S_MAX = (SCORE["capture_s"], SCORE["leg_seq"],
                                            SCORE["leg_t0"], SCORE["sq_sum"], SCORE["n"],
                                            SCORE["max_m"])


@_compile
def l1_distance(period_s: float, damping: float, ground_speed_mps: float) -> float:
    """L1 = ζ·T·V/π (m) at ground speed V (floored at 1 m)."""
    return max(_INV_PI * damping * period_s * ground_speed_mps, 1.0)


@_compile
def _bank(roll_limit_rad: float, g: float, a: float) -> float:
    return min(max(math.atan(a / g), -roll_limit_rad), roll_limit_rad)


@_compile
def l1_line(period_s: float, damping: float, roll_limit_rad: float, g: float, a_n: float,
            a_e: float, b_n: float, b_e: float, pos_n: float, pos_e: float, vn_mps: float,
            ve_mps: float) -> tuple[float, float, float, float]:
    """(a_lat m/s², bank command rad, cross-track error m (> 0 right), L1 bearing rad) along
    the leg A → B from ``pos`` with ground velocity (vn, ve): :func:`autopilot.guidance.l1.
    l1_waypoint`."""
    v = max(math.sqrt(vn_mps * vn_mps + ve_mps * ve_mps), 0.1)
    l1 = l1_distance(period_s, damping, v)
    k = 4.0 * damping * damping
    ab_n, ab_e = b_n - a_n, b_e - a_e
    ab_len = math.sqrt(ab_n * ab_n + ab_e * ab_e)
    if ab_len < 1e-6:  # a degenerate leg: the direction from here to B
        ab_n, ab_e = b_n - pos_n, b_e - pos_e
        ab_len = max(math.sqrt(ab_n * ab_n + ab_e * ab_e), 1e-6)
    ab_n, ab_e = ab_n / ab_len, ab_e / ab_len
    pa_n, pa_e = pos_n - a_n, pos_e - a_e  # from A to the vehicle
    xtrack = pa_n * ab_e - pa_e * ab_n  # > 0: left of the path (ArduPilot's sign)
    dist_a = math.sqrt(pa_n * pa_n + pa_e * pa_e)
    along = pa_n * ab_n + pa_e * ab_e
    leg_len = math.sqrt((b_n - a_n) * (b_n - a_n) + (b_e - a_e) * (b_e - a_e))
    if dist_a > l1 and along / max(dist_a, 1.0) < -0.7071:
        u_n, u_e = -pa_n / dist_a, -pa_e / dist_a  # towards A
        eta = math.atan2(vn_mps * u_e - ve_mps * u_n, vn_mps * u_n + ve_mps * u_e)
        bearing = math.atan2(u_e, u_n)
    elif along > leg_len + 3.0 * v:
        pb_n, pb_e = pos_n - b_n, pos_e - b_e
        d = max(math.sqrt(pb_n * pb_n + pb_e * pb_e), 1e-6)
        u_n, u_e = -pb_n / d, -pb_e / d  # back towards B
        eta = math.atan2(vn_mps * u_e - ve_mps * u_n, vn_mps * u_n + ve_mps * u_e)
        bearing = math.atan2(u_e, u_n)
    else:
        eta2 = math.atan2(vn_mps * ab_e - ve_mps * ab_n, vn_mps * ab_n + ve_mps * ab_e)
        eta1 = math.asin(min(max(xtrack / max(l1, 0.1), -0.7071), 0.7071))
        eta = eta1 + eta2
        bearing = math.atan2(ab_e, ab_n) + eta1
    eta = min(max(eta, -0.5 * math.pi), 0.5 * math.pi)
    # the velocity cross the path is > 0 when it points left of it: steer right (a > 0)
    a = k * v * v / l1 * math.sin(eta)
    return a, _bank(roll_limit_rad, g, a), -xtrack, bearing


@_compile
def l1_circle(period_s: float, damping: float, roll_limit_rad: float, g: float, c_n: float,
              c_e: float, radius_m: float, pos_n: float, pos_e: float, vn_mps: float,
              ve_mps: float) -> tuple[float, float, float, float, bool]:
    """(a_lat m/s², bank command rad, radial error m (> 0 outside), L1 bearing rad, on the
    circle law) of the loiter about ``c`` with ``radius_m`` (> 0 clockwise) from ``pos`` with
    ground velocity (vn, ve): :func:`autopilot.guidance.l1.l1_loiter`."""
    direction = 1.0 if radius_m >= 0.0 else -1.0
    r = max(abs(radius_m), 1.0)
    v = max(math.sqrt(vn_mps * vn_mps + ve_mps * ve_mps), 0.1)
    omega = 2.0 * math.pi / period_s
    kx, kv = omega * omega, 2.0 * damping * omega
    k = 4.0 * damping * damping
    l1 = l1_distance(period_s, damping, v)
    ra_n, ra_e = pos_n - c_n, pos_e - c_e
    d = math.sqrt(ra_n * ra_n + ra_e * ra_e)
    if d > 0.1:
        u_n, u_e = ra_n / d, ra_e / d
    else:  # on the centre: any radial direction, the velocity's
        u_n, u_e = vn_mps / v, ve_mps / v
    xvel_cap = u_n * ve_mps - u_e * vn_mps  # the velocity's tangential part (> 0 clockwise)
    lvel_cap = -(vn_mps * u_n + ve_mps * u_e)  # its part towards the centre
    eta = min(max(math.atan2(xvel_cap, lvel_cap), -0.5 * math.pi), 0.5 * math.pi)
    a_cap = k * v * v / l1 * math.sin(eta)
    xerr = d - r
    xvel = -lvel_cap  # outward speed
    a_pd = xerr * kx + xvel * kv
    v_tan = xvel_cap * direction
    if lvel_cap < 0.0 and v_tan < 0.0:  # moving out and the wrong way round: no outward pull
        a_pd = max(a_pd, 0.0)
    a_ctr = v_tan * v_tan / max(0.5 * r, r + xerr)
    a_circ = direction * (a_pd + a_ctr)
    out_bearing = math.atan2(-u_e, -u_n)
    if xerr > 0.0 and direction * a_cap < direction * a_circ:
        return a_cap, _bank(roll_limit_rad, g, a_cap), xerr, out_bearing, False
    # on the circle: the tangent the motion follows (clockwise: the bearing to the centre
    # turned a quarter anticlockwise; north of the centre that is east)
    return (a_circ, _bank(roll_limit_rad, g, a_circ), xerr,
            out_bearing - direction * 0.5 * math.pi, True)


@_compile
def nav_tick(nav: Vec, t_s: float, north_m: float, east_m: float, h_m: float, vn_mps: float,
             ve_mps: float, check: bool) -> int:
    """One tick of the navigator on ``nav`` (:data:`NAV`) at position (north, east) m of home,
    altitude h_m (m MSL), ground velocity (vn, ve) m/s: the output of the path's L1 law, a
    loiter's capture and sweep, and (``check``) the test of the active item.  NAV_DONE: the
    item is done (its verdict in ``how``/``dist_m``; the navigator moves on, in Python);
    NAV_BAD_INPUT: a non-finite input, nothing changed (the last output holds)."""
    if not math.isfinite(north_m + east_m + h_m + vn_mps + ve_mps + t_s):
        return NAV_BAD_INPUT
    nav[N_T], nav[N_POS], nav[N_POS + 1], nav[N_H] = t_s, north_m, east_m, h_m
    nav[N_HOW] = HOW_NONE
    kind = nav[N_PATH]
    if kind == PATH_NONE:
        nav[N_PHI] = nav[N_XT] = math.nan
        nav[N_ON_CIRCLE] = 0.0
        return NAV_OK
    p = N_P
    if kind == PATH_LINE:
        _, phi, xt, bearing = l1_line(nav[N_PERIOD], nav[N_DAMP], nav[N_ROLL], nav[N_G],
                                      nav[p], nav[p + 1], nav[p + 2], nav[p + 3], north_m,
                                      east_m, vn_mps, ve_mps)
        on_circle = False
    else:
        cn, ce, r = nav[p], nav[p + 1], nav[p + 2]
        _, phi, xt, bearing, on_circle = l1_circle(nav[N_PERIOD], nav[N_DAMP], nav[N_ROLL],
                                                   nav[N_G], cn, ce, r, north_m, east_m,
                                                   vn_mps, ve_mps)
        # the capture of the circle, then the angle swept about its centre
        b = math.atan2(east_m - ce, north_m - cn)
        if math.isnan(nav[N_CAPT]):
            if on_circle and abs(xt) <= max(10.0, 0.1 * abs(r)):
                nav[N_CAPT] = t_s
                nav[N_BEAR] = b
        else:
            if not math.isnan(nav[N_BEAR]):
                d = (b - nav[N_BEAR] + math.pi) % (2.0 * math.pi) - math.pi
                nav[N_SWEPT] += d if r >= 0.0 else -d
            nav[N_BEAR] = b
    nav[N_PHI], nav[N_XT], nav[N_NAV_BEARING] = phi, xt, bearing
    nav[N_ON_CIRCLE] = 1.0 if on_circle else 0.0
    test = nav[N_CHECK]
    if not check or test == CHECK_NONE:
        return NAV_OK
    done = False
    if test == CHECK_WAYPOINT and kind == PATH_LINE:
        dn, de = north_m - nav[N_ITEM], east_m - nav[N_ITEM + 1]
        dist = math.sqrt(dn * dn + de * de)  # to the item's own point
        ab_n, ab_e = nav[p + 2] - nav[p], nav[p + 3] - nav[p + 1]
        past = (north_m - nav[p + 2]) * ab_n + (east_m - nav[p + 3]) * ab_e > 0.0
        how = HOW_NONE
        if nav[N_PASS_BY] != 0.0:  # flown by at its offset: counted abeam the point
            if past:
                how = HOW_PASS_BY
        elif dist <= nav[N_SWITCH]:
            how = HOW_RADIUS
        elif past:
            how = HOW_FINISH
        if how != HOW_NONE:
            nav[N_HOW], nav[N_DIST] = how, dist
            done = True
    elif test == CHECK_CLIMB:
        done = h_m >= nav[N_GOAL] - nav[N_ALT_TOL]
    elif not math.isnan(nav[N_CAPT]):
        if test == CHECK_TURNS:
            done = nav[N_SWEPT] >= nav[N_GOAL]
        elif test == CHECK_TIME:
            done = t_s - nav[N_CAPT] >= nav[N_GOAL]
        elif test == CHECK_ALT:
            done = abs(h_m - nav[N_GOAL]) <= nav[N_ALT_TOL]
    return NAV_DONE if done else NAV_OK


@_compile
def score_add(score: Vec, t_s: float, seq: float, on_leg: bool, xtrack_m: float) -> None:
    """One tick of the cross-track score (:data:`SCORE`): the active item ``seq``, whether it
    is a straight leg, its cross-track error (m).  A leg's first ``capture_s`` do not count."""
    if not on_leg:
        score[S_T0] = math.nan
        return
    if math.isnan(score[S_T0]) or score[S_SEQ] != seq:
        score[S_SEQ], score[S_T0] = seq, t_s
    if t_s - score[S_T0] >= score[S_CAPTURE] and math.isfinite(xtrack_m):
        score[S_SQ] += xtrack_m * xtrack_m
        score[S_N] += 1.0
        score[S_MAX] = max(score[S_MAX], abs(xtrack_m))
