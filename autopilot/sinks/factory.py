"""The viewer sinks a command line asks for (``--rerun``, ``--rerun-connect``, ``--rrd``)."""

from __future__ import annotations

import math
from pathlib import Path

from autopilot.sinks.base import Sink


def viewer_sinks(spawn: bool = False, connect_url: str | None = None,
                 rrd_path: Path | None = None, rate_hz: float = 50.0) -> list[Sink]:
    """At most one Rerun sink: spawn a viewer, stream to ``connect_url``, or save ``rrd_path``.

    Raises ValueError for a rate that is not > 0 Hz.  Rerun is imported only here.
    """
    if not (spawn or connect_url or rrd_path):
        return []
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"--rerun-rate must be > 0 Hz, got {rate_hz}")
    from autopilot.sinks.rerun_sink import RerunSink

    if spawn:
        return [RerunSink("spawn", decimate_hz=rate_hz)]
    if connect_url:
        return [RerunSink("connect", connect_url, decimate_hz=rate_hz)]
    return [RerunSink("save", rrd_path, decimate_hz=rate_hz)]
