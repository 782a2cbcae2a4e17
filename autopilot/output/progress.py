"""The progress line of a flight or a batch on the terminal: simulated time, the real-time
factor and the time left, on stderr, rewritten in place.

Shown only when stderr is a terminal, and only once the run has taken
:data:`SHOW_AFTER_S` of wall time (a short flight prints nothing); at most
:data:`REDRAW_EVERY_S` between redraws.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import TextIO

#: Wall time before the line first appears (s).
SHOW_AFTER_S = 2.0
#: Least wall time between two redraws (s).
REDRAW_EVERY_S = 0.25


def _duration(s: float) -> str:
    if s >= 3600:
        return f"{s // 3600:.0f} h {s % 3600 / 60:02.0f} min"
    if s >= 60:
        return f"{s // 60:.0f} min {s % 60:02.0f} s"
    return f"{s:.0f} s" if s >= 10 else f"{s:.1f} s"


class ProgressLine:
    """How far a batch of flights is: ``update(i, fraction)`` for flight ``i`` of
    ``durations_s`` (simulated seconds each); ``close()`` ends the line.

    stream: where to draw (default stderr); drawn only if it is a terminal, unless
    ``force``.
    """

    def __init__(self, label: str, durations_s: Sequence[float], stream: TextIO | None = None,
                 force: bool = False) -> None:
        self.label = label
        self.durations_s = list(durations_s)
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = force or self.stream.isatty()
        self.done = [0.0] * len(self.durations_s)
        self.t0 = time.perf_counter()
        self._last_draw = 0.0
        self._drawn = False
        self._width = 0

    def update(self, index: int, fraction: float) -> None:
        """Flight ``index`` is ``fraction`` of its way."""
        self.done[index] = min(1.0, max(0.0, fraction))
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.t0 < SHOW_AFTER_S or now - self._last_draw < REDRAW_EVERY_S:
            return
        self._last_draw = now
        self._draw(self.text(now - self.t0))

    def text(self, wall_s: float) -> str:
        """The line for ``wall_s`` of wall time so far."""
        total = sum(self.durations_s)
        sim = sum(f * d for f, d in zip(self.done, self.durations_s, strict=True))
        n = len(self.durations_s)
        flights = (f" {sum(1 for f in self.done if f >= 1.0)}/{n} flights," if n > 1 else "")
        rtf = sim / wall_s if wall_s > 0 else 0.0
        eta = (total - sim) / rtf if rtf > 0 else float("inf")
        eta_s = _duration(eta) if eta != float("inf") else "?"
        rtf_s = f"{rtf:.0f}" if rtf >= 10 else f"{rtf:.1f}"
        return (f"{self.label}:{flights} {sim:.1f} of {total:.1f} s simulated, "
                f"{rtf_s}× real time, {eta_s} left")

    def _draw(self, text: str) -> None:
        pad = " " * max(0, self._width - len(text))
        self.stream.write(f"\r{text}{pad}")
        self.stream.flush()
        self._width = len(text)
        self._drawn = True

    def close(self) -> None:
        """Clear the line (if one was drawn)."""
        if self._drawn:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()
            self._drawn = False
