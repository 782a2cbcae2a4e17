"""What a navigating flight is judged by, accumulated tick by tick (no rows needed): the
cross-track error on straight legs after capture, and the waypoints passed within their
acceptance radius in the order the mission plans them ([expect] keys ``xtrack_rms_max_m``,
``xtrack_capture_s``, ``waypoints_in_order``; missions/README.md)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from autopilot.guidance.navitems import NavItem
from autopilot.tick.nav import S_CAPTURE, S_MAX, S_N, S_SEQ, S_SQ, S_T0, SCORE, score_add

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


class NavScore:
    """The running score (see the module docstring), held in :attr:`vec`
    (:data:`autopilot.tick.nav.SCORE`) that :func:`~autopilot.tick.nav.score_add` advances,
    tick by tick here and in a burst in place."""

    def __init__(self, capture_s: float = CAPTURE_S) -> None:
        self.vec = np.zeros(SCORE.size)
        self.vec[S_CAPTURE], self.vec[S_T0], self.vec[S_SEQ] = capture_s, math.nan, -1.0

    def add(self, t_s: float, seq: int, on_leg: bool, xtrack_m: float) -> None:
        """One tick: the active item, whether it is a straight leg, its cross-track error."""
        score_add(self.vec, t_s, float(seq), on_leg, xtrack_m)

    @property
    def capture_s(self) -> float:
        """A leg's first seconds that do not count (s)."""
        return float(self.vec[S_CAPTURE])

    @property
    def xtrack_sq_sum(self) -> float:
        """Σ xtrack² over the ticks counted (m²)."""
        return float(self.vec[S_SQ])

    @property
    def xtrack_n(self) -> int:
        """The ticks counted."""
        return int(self.vec[S_N])

    @property
    def xtrack_max_m(self) -> float:
        """The largest |xtrack| counted (m)."""
        return float(self.vec[S_MAX])

    @property
    def xtrack_rms_m(self) -> float:
        """RMS cross-track error on the legs after capture (m; NaN if no tick counted)."""
        n = self.xtrack_n
        return math.sqrt(self.xtrack_sq_sum / n) if n else math.nan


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
