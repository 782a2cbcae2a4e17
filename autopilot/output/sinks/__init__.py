"""Flight sinks: what the runner hands each tick to (Rerun viewer, CSV, summaries).

Importing this package does not import Rerun; :class:`RerunSink` imports it
when constructed.
"""

from autopilot.core.sink import EVENT_LEVELS, Sink, check_level
from autopilot.output.sinks.base import ROW_KEYS
from autopilot.output.sinks.rerun_sink import RerunSink

__all__ = ["EVENT_LEVELS", "ROW_KEYS", "RerunSink", "Sink", "check_level"]
