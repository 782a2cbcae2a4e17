"""What a navigating flight is judged by, accumulated tick by tick (no rows needed): the
cross-track error on straight legs after capture, and the waypoints passed within their
acceptance radius in the order the mission plans them ([expect] keys ``xtrack_rms_max_m``,
``xtrack_capture_s``, ``waypoints_in_order``; missions/README.md)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from autopilot.guidance.navitems import NavItem

#: Default of [expect] xtrack_capture_s: a leg's first seconds (the turn onto it) do not count.
CAPTURE_S = 15.0


def planned_waypoints(items: Sequence[NavItem], limit: int = 10_000) -> list[int] | None:
    """The waypoint items in the order a mission flies them (jumps with their repeat counts
    unrolled), up to its end or its first loiter that does not end (loiter_unlim) or rtl;
    None if that order does not end within ``limit`` items (a jump forever)."""
    order: list[int] = []
    left: dict[int, int] = {}
    i = steps = 0
    while 0 <= i < len(items):
        steps += 1
        if steps > limit:
            return None
        it = items[i]
        if it.kind in ("loiter_unlim", "rtl"):
            break
        if it.kind == "waypoint":
            order.append(i)
        if it.kind == "jump":
            n = left.get(i, it.repeat)
            if n != 0:
                if n > 0:
                    left[i] = n - 1
                i = it.jump_to
                continue
            left.pop(i, None)
        i += 1
    return order


@dataclass
class NavScore:
    """The running score (see the module docstring)."""

    capture_s: float = CAPTURE_S
    xtrack_sq_sum: float = 0.0
    xtrack_n: int = 0
    xtrack_max_m: float = 0.0
    _leg: tuple[int, float] | None = None  # (seq, start time) of the leg flown

    def add(self, t_s: float, seq: int, on_leg: bool, xtrack_m: float) -> None:
        """One tick: the active item, whether it is a straight leg, its cross-track error."""
        if not on_leg:
            self._leg = None
            return
        if self._leg is None or self._leg[0] != seq:
            self._leg = (seq, t_s)
        if t_s - self._leg[1] >= self.capture_s and math.isfinite(xtrack_m):
            self.xtrack_sq_sum += xtrack_m * xtrack_m
            self.xtrack_n += 1
            self.xtrack_max_m = max(self.xtrack_max_m, abs(xtrack_m))

    @property
    def xtrack_rms_m(self) -> float:
        """RMS cross-track error on the legs after capture (m; NaN if no tick counted)."""
        return math.sqrt(self.xtrack_sq_sum / self.xtrack_n) if self.xtrack_n else math.nan


def waypoints_in_order(items: Sequence[NavItem],
                       reached: Sequence[tuple[int, float, float, str]]) -> bool:
    """Every planned waypoint reached within its acceptance radius (or, for a pass-by
    waypoint, abeam it at its offset) — not by the finish line — in the planned order
    (``reached``: the navigator's reached_log)."""
    plan = planned_waypoints(items)
    if plan is None:
        return False
    got = [seq for seq, _t, _d, _how in reached]
    return got[:len(plan)] == plan and all(how in ("radius", "pass-by") for _s, _t, _d, how
                                           in reached[:len(plan)])
