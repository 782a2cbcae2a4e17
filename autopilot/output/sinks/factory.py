"""The viewer sinks a command line asks for (``--rerun``, ``--rerun-connect``, ``--rrd``,
``--rerun-web``), and what is done with them after the flight (``--rerun-web-linger``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from autopilot.core.sink import Sink

if TYPE_CHECKING:
    from autopilot.output.sinks.rerun_sink import FleetView


def viewer_sinks(spawn: bool = False, connect_url: str | None = None,
                 rrd_path: Path | None = None, rate_hz: float = 50.0,
                 web: str | None = None, fleet: FleetView | None = None) -> list[Sink]:
    """At most one Rerun sink: spawn a viewer, stream to ``connect_url``, save ``rrd_path``,
    or serve browsers at ``web`` (``[ADDR:]PORT``; "" for 127.0.0.1:9090; None: not asked);
    ``fleet``: the sink is one vehicle of a fleet's shared recording.

    Raises ValueError (a one-line message) for a rate that is not > 0 Hz, and for a
    ``web`` address that is malformed, in use or not this machine's; then nothing is left
    listening.  Rerun is imported only here.
    """
    if not (spawn or connect_url or rrd_path or web is not None):
        return []
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"--rerun-rate must be > 0 Hz, got {rate_hz}")
    from autopilot.output.sinks.rerun_sink import RerunSink

    if spawn:
        return [RerunSink("spawn", decimate_hz=rate_hz, fleet=fleet)]
    if connect_url:
        return [RerunSink("connect", connect_url, decimate_hz=rate_hz, fleet=fleet)]
    if web is not None:
        return [RerunSink("serve", web or None, decimate_hz=rate_hz, fleet=fleet)]
    return [RerunSink("save", rrd_path, decimate_hz=rate_hz, fleet=fleet)]


def check_linger(seconds: float | None, web: str | None) -> None:
    """Raise ValueError unless ``seconds`` (``--rerun-web-linger``) is None or ≥ 0 with a web."""
    if seconds is None:
        return
    if web is None:
        raise ValueError("--rerun-web-linger needs --rerun-web")
    if not (math.isfinite(seconds) and seconds >= 0):
        raise ValueError(f"--rerun-web-linger must be ≥ 0 s, got {seconds}")


def linger(sinks: Sequence[Sink], seconds: float | None) -> None:
    """Keep serving browsers after the flight: ``seconds`` (None: until Ctrl-C).

    Only sinks that serve (``RerunSink`` in mode "serve") wait; the others return at once.
    """
    for sink in sinks:
        wait = getattr(sink, "linger", None)
        if wait is not None:
            wait(seconds)


def announce(sinks: Sequence[Sink]) -> None:
    """Print the page to open for every sink that serves browsers (stderr)."""
    import sys

    for sink in sinks:
        url = getattr(sink, "url", None)
        if url:
            print(f"flywing: watch in a browser: {url}", file=sys.stderr, flush=True)
