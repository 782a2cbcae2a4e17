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

from autopilot.tick.nav import l1_circle, l1_distance, l1_line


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
        return float(l1_distance(self.period_s, self.damping, ground_speed_mps))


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


def l1_waypoint(p: L1Params, a_n: float, a_e: float, b_n: float, b_e: float,
                pos_n: float, pos_e: float, vn_mps: float, ve_mps: float) -> L1Output:
    """L1 along the leg A → B from position ``pos`` with ground velocity (vn, ve) (SI).

    Behind A (more than L1 away and more than 45° behind): fly to A first; more than three
    seconds past B: fly back to B; otherwise follow the line (ArduPilot's three cases).
    The arithmetic: :func:`autopilot.tick.nav.l1_line`.
    """
    a, phi, xt, bearing = l1_line(p.period_s, p.damping, p.roll_limit_rad, p.g_mps2, a_n, a_e,
                                  b_n, b_e, pos_n, pos_e, vn_mps, ve_mps)
    return L1Output(a, phi, xt, bearing)


def l1_loiter(p: L1Params, c_n: float, c_e: float, radius_m: float, pos_n: float,
              pos_e: float, vn_mps: float, ve_mps: float) -> L1Output:
    """L1 loiter about the centre ``c`` with ``radius_m`` (> 0 clockwise, < 0 counter-clockwise)
    from position ``pos`` with ground velocity (vn, ve) (SI).  The arithmetic:
    :func:`autopilot.tick.nav.l1_circle`."""
    a, phi, xt, bearing, on_circle = l1_circle(p.period_s, p.damping, p.roll_limit_rad,
                                               p.g_mps2, c_n, c_e, radius_m, pos_n, pos_e,
                                               vn_mps, ve_mps)
    return L1Output(a, phi, xt, bearing, bool(on_circle))
