"""L1 lateral guidance (Park, Deyst & How 2004) as ArduPilot's ``AP_L1_Control`` implements it.

Pure geometry: positions (m) north/east of home, the ground-velocity vector (m/s), out
comes a lateral acceleration demand a_lat (m/s², > 0 turns right) and from it the bank
command φ_cmd = atan(a_lat / g), limited to the roll limit.

Straight legs (:func:`l1_waypoint`): the reference point lies on the path at the L1
distance L1 = ζ·T·V/π ahead (T: NAVL1_PERIOD, ζ: NAVL1_DAMPING, V: ground speed);
a_lat = K·V²/L1·sin η with K = 4ζ² and η = η₁ + η₂ (η₁ = asin(e/L1): the cross-track
term, η₂: the velocity's angle to the path).  Linearised about the path the cross-track
error obeys  ë + 2ζω ė + ω² e = 0  with ω = 2π/T: T is the undamped period of the
path-capture motion and ζ its damping ratio, whatever the speed (tests check both).

Circles (:func:`l1_loiter`): a PD law on the radial error (ω² and 2ζω gains) plus the
centripetal term v_t²/r, switched from a capture law that points at the centre while
that demands the tighter turn — ArduPilot's ``update_loiter``.  On the circle
a_lat = V²/R, i.e. the steady bank is atan(V²/(g·R)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: ArduPilot's 1/π in L1 = (1/π)·ζ·T·V.
_INV_PI = 1.0 / math.pi


@dataclass(frozen=True, slots=True)
class L1Params:
    """L1 tuning (SI).  period_s: NAVL1_PERIOD; damping: NAVL1_DAMPING;
    roll_limit_rad: ROLL_LIMIT_DEG in rad; g_mps2: gravity."""

    period_s: float = 15.0
    damping: float = 0.75
    roll_limit_rad: float = math.radians(35.0)
    g_mps2: float = 9.81

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period_s) and 1.0 <= self.period_s <= 60.0):
            raise ValueError(f"period_s must be in [1, 60] s, got {self.period_s!r}")
        if not (math.isfinite(self.damping) and 0.6 <= self.damping <= 1.0):
            raise ValueError(f"damping must be in [0.6, 1], got {self.damping!r}")
        if not (math.isfinite(self.roll_limit_rad)
                and 0.0 < self.roll_limit_rad <= math.radians(60.0)):
            raise ValueError(f"roll_limit_rad must be in (0, 60°], got {self.roll_limit_rad!r}")

    def l1_distance_m(self, ground_speed_mps: float) -> float:
        """L1 = ζ·T·V/π (m) at ground speed V (floored at 1 m)."""
        return max(_INV_PI * self.damping * self.period_s * ground_speed_mps, 1.0)


@dataclass(frozen=True, slots=True)
class L1Output:
    """a_lat_mps2: lateral acceleration demand (> 0 right); phi_cmd_rad: the bank command,
    limited; xtrack_m: cross-track error (leg: > 0 right of the path, circle: distance
    outside the circle); nav_bearing_rad: the bearing L1 steers towards; on_circle: a loiter
    is on its circle law (not capturing)."""

    a_lat_mps2: float
    phi_cmd_rad: float
    xtrack_m: float
    nav_bearing_rad: float
    on_circle: bool = False


def _bank(p: L1Params, a: float) -> float:
    lim = p.roll_limit_rad
    return min(max(math.atan(a / p.g_mps2), -lim), lim)


def _speed(vn: float, ve: float) -> float:
    return max(math.hypot(vn, ve), 0.1)


def l1_waypoint(p: L1Params, a_n: float, a_e: float, b_n: float, b_e: float,
                pos_n: float, pos_e: float, vn_mps: float, ve_mps: float) -> L1Output:
    """L1 along the leg A → B from position ``pos`` with ground velocity (vn, ve) (SI).

    Behind A (more than L1 away and more than 45° behind): fly to A first; more than three
    seconds past B: fly back to B; otherwise follow the line (ArduPilot's three cases).
    """
    v = _speed(vn_mps, ve_mps)
    l1 = p.l1_distance_m(v)
    k = 4.0 * p.damping * p.damping
    ab_n, ab_e = b_n - a_n, b_e - a_e
    ab_len = math.hypot(ab_n, ab_e)
    if ab_len < 1e-6:  # a degenerate leg: the direction from here to B
        ab_n, ab_e = b_n - pos_n, b_e - pos_e
        ab_len = max(math.hypot(ab_n, ab_e), 1e-6)
    ab_n, ab_e = ab_n / ab_len, ab_e / ab_len
    pa_n, pa_e = pos_n - a_n, pos_e - a_e  # from A to the vehicle
    xtrack = pa_n * ab_e - pa_e * ab_n  # > 0: left of the path (ArduPilot's sign)
    dist_a = math.hypot(pa_n, pa_e)
    along = pa_n * ab_n + pa_e * ab_e
    if dist_a > l1 and along / max(dist_a, 1.0) < -0.7071:
        u_n, u_e = -pa_n / dist_a, -pa_e / dist_a  # towards A
        eta = math.atan2(vn_mps * u_e - ve_mps * u_n, vn_mps * u_n + ve_mps * u_e)
        bearing = math.atan2(u_e, u_n)
    elif along > math.hypot(b_n - a_n, b_e - a_e) + 3.0 * v:
        pb_n, pb_e = pos_n - b_n, pos_e - b_e
        d = max(math.hypot(pb_n, pb_e), 1e-6)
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
    return L1Output(a, _bank(p, a), -xtrack, bearing)


def l1_loiter(p: L1Params, c_n: float, c_e: float, radius_m: float, pos_n: float,
              pos_e: float, vn_mps: float, ve_mps: float) -> L1Output:
    """L1 loiter about the centre ``c`` with ``radius_m`` (> 0 clockwise, < 0 counter-clockwise)
    from position ``pos`` with ground velocity (vn, ve) (SI)."""
    direction = 1.0 if radius_m >= 0.0 else -1.0
    r = max(abs(radius_m), 1.0)
    v = _speed(vn_mps, ve_mps)
    omega = 2.0 * math.pi / p.period_s
    kx, kv = omega * omega, 2.0 * p.damping * omega
    k = 4.0 * p.damping * p.damping
    l1 = p.l1_distance_m(v)
    ra_n, ra_e = pos_n - c_n, pos_e - c_e
    d = math.hypot(ra_n, ra_e)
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
        return L1Output(a_cap, _bank(p, a_cap), xerr, out_bearing, False)
    # on the circle: the tangent the motion follows (clockwise: the bearing to the centre
    # turned a quarter anticlockwise; north of the centre that is east)
    return L1Output(a_circ, _bank(p, a_circ), xerr, out_bearing - direction * 0.5 * math.pi,
                    True)
