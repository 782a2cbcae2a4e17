"""Guidance: where the vehicle should go — the longitudinal reference a flight tracks
(:mod:`~autopilot.guidance.reference`) and the lateral guidance the autopilot core chains
before its lateral loop (:mod:`~autopilot.guidance.heading`)."""

from autopilot.guidance.heading import HeadingHold
from autopilot.guidance.reference import ReferenceSource

__all__ = ["HeadingHold", "ReferenceSource"]
