"""The row keys of a flight of the paper's scheme (what a sink can expect to see); the
interface itself is :class:`autopilot.core.sink.Sink`."""

from __future__ import annotations

from typing import Final

from autopilot.controllers.paper import registry as _paper
from autopilot.core.signals import flight_schema

#: Keys a tick row may carry (SI units, radians): the columns of a flight of the paper's
#: scheme, from :mod:`autopilot.core.signals` (another controller brings its own signals and lacks
#: some of these).  A catalogue, not a requirement: sinks log what is present and skip what
#: is missing.
ROW_KEYS: Final[tuple[str, ...]] = flight_schema(_paper.CCNTSM_SIGNALS).names
