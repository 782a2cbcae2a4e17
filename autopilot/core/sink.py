"""The one-page interface every flight sink implements (Rerun, CSV, summaries).

The runner hands each sink the same calls, in this order::

    for each controller flown:
        begin(controller, meta)           # once, before its first tick
        log_tick(row)   (many times)      # every control tick, in increasing t_s
        log_event(t_s, text, level)       # whenever something happens
        end()                             # after its last tick
    close()                               # once, after the last controller

A sink may decimate ticks; it must accept rows that lack some keys (a
controller without an observer has no ``*_hat`` keys, a run without truth has
no ``*_true`` keys) and must not keep a reference to ``row`` past the call
(the runner may reuse the mapping).  Events may also arrive outside
``begin``/``end`` (mission-level events); a sink files them under no
controller.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Final, Protocol, runtime_checkable

#: Event levels, mildest first.  ``"warning"`` is accepted as ``"warn"``.
EVENT_LEVELS: Final[tuple[str, ...]] = ("trace", "debug", "info", "warn", "error", "critical")


def check_level(level: str) -> str:
    """Return ``level`` in canonical lower-case form, or raise ``ValueError``."""
    canonical = level.strip().lower()
    if canonical == "warning":
        canonical = "warn"
    if canonical not in EVENT_LEVELS:
        raise ValueError(f"event level must be one of {', '.join(EVENT_LEVELS)}; got {level!r}")
    return canonical


@runtime_checkable
class Sink(Protocol):
    """Something that records a flight: see the module docstring for the call order."""

    def begin(self, controller: str, meta: Mapping[str, object]) -> None:
        """Start the flight of ``controller``; ``meta`` describes it (mission, configuration, …)."""
        ...

    def log_tick(self, row: Mapping[str, float]) -> None:
        """Record one control tick (signal names of :mod:`autopilot.core.signals`, e.g.
        :data:`autopilot.output.sinks.base.ROW_KEYS`; ``t_s`` is required)."""
        ...

    def log_event(self, t_s: float, text: str, level: str = "info") -> None:
        """Record an event at simulated time ``t_s`` (s); ``level`` from :data:`EVENT_LEVELS`."""
        ...

    def end(self) -> None:
        """Finish the current controller's flight (flush anything buffered)."""
        ...

    def close(self) -> None:
        """Finish the whole recording; no call is allowed afterwards."""
        ...
