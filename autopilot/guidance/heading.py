"""Lateral guidance of today: hold a heading, or the wings level.

The guidance stage of :class:`autopilot.flight.autopilot.Autopilot` turns the lateral
intent of a :class:`~autopilot.core.messages.Setpoint` into the heading the lateral
loop holds.  Path following (waypoints, loiter) is another guidance of the
same shape: ``heading_command(measurement, setpoint) -> heading or None``.
"""

from __future__ import annotations

from autopilot.core.messages import Measurement, Setpoint


class HeadingHold:
    """The setpoint's heading as it is (None: hold the wings level)."""

    def heading_command(self, m: Measurement, sp: Setpoint) -> float | None:
        """The heading to hold (rad, true, 0 = north), or None for wings level."""
        return sp.heading_rad
