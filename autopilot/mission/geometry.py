"""What a map of a mission shows: its positioned items and loiter circles, in metres from
home (the report's map and the live viewer draw these)."""

from __future__ import annotations

from autopilot.guidance.navigator import NavParams
from autopilot.mission.mission import Mission


def nav_geometry(mission: Mission) -> tuple[list[tuple[int, float, float, float, str]],
                                              list[tuple[float, float, float]]]:
    """What a map draws of the mission: the points (seq, north m, east m, acceptance or loiter
    radius m, kind) of the items with a position, and the loiter circles (north, east,
    radius m, > 0 clockwise).  Radii 0 in an item are the mission's parameters."""
    prm = NavParams.from_values(mission.nav_params)
    points: list[tuple[int, float, float, float, str]] = []
    circles: list[tuple[float, float, float]] = []
    for i, it in enumerate(mission.nav):
        if it.north_m is None or it.east_m is None:
            continue
        if it.kind == "waypoint":
            points.append((i, it.north_m, it.east_m, it.acceptance_m or prm.wp_radius_m, it.kind))
        else:
            r = it.radius_m or prm.loiter_radius_m
            points.append((i, it.north_m, it.east_m, abs(r), it.kind))
            circles.append((it.north_m, it.east_m, r))
    return points, circles
