"""MAVLink log download: a ground station lists the vehicle's flight logs and fetches them.

The messages are those of ArduPilot's and PX4's log download (MAVProxy ``log list`` /
``log download``, QGroundControl's Log Download page):

* LOG_REQUEST_LIST (start, end id) → one LOG_ENTRY per log in the range (id, num_logs,
  last_log_num, time_utc, size).  With no logs: one LOG_ENTRY with num_logs 0.
* LOG_REQUEST_DATA (id, ofs, count; count 0xFFFFFFFF: to the end, as the log was when its
  download began with a request from offset 0) → LOG_DATA packets of 90 bytes (id, ofs,
  count, data), a few each tick.
  At the log's end the last one is shorter, or, when the log ends on a chunk's edge, a
  LOG_DATA of count 0 follows (as ArduPilot does).  A new request
  replaces the one being served; a ground station asks again for what it missed, which
  makes a lossy link work.
* LOG_REQUEST_END stops the transfer.
* LOG_ERASE removes every listed log except the one being written (no reply in the
  protocol; a STATUSTEXT says what was removed).

Ids run 1 … N over the logs the vehicle lists, oldest first.  A log still being written
is listed with its size so far, and reads as far as it is on disk.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from mavlink_bridge.types import Severity

M = mavlink

#: LOG_DATA's payload (bytes).
CHUNK = 90
#: count of "to the end of the log".
TO_END = 0xFFFFFFFF
#: LOG_DATA packets a second of the bridge's clock (90 kB/s: what a Python ground station
#: such as MAVProxy reads without its socket overflowing at any --speed), at most
#: DATA_PER_TICK in one tick; LOG_ENTRY messages a tick; ranges waiting to be served.
DATA_RATE_PPS = 1000.0
DATA_PER_TICK = 32
ENTRIES_PER_TICK = 16
MAX_QUEUED = 64


@dataclass(frozen=True)
class LogFiles:
    """The vehicle's logs: ``list()`` their paths, oldest first; ``current()`` the one being
    written (never erased), or None."""

    list: Callable[[], Sequence[Path]]
    current: Callable[[], Path | None] = lambda: None


@dataclass
class _Transfer:
    origin: Any
    log_id: int
    path: Path
    ofs: int
    end: int  # exclusive (a request "to the end": the log's size when it came)
    to_eof: bool  # the request reaches the end of the log
    last_count: int = CHUNK  # the size of the last LOG_DATA sent


class LogServer:
    """Serves LOG_* requests from ``files``; ``send(origin, msg)`` replies, ``notify`` queues a
    STATUSTEXT; ``clock`` (s: the wall clock when served, simulated time in lockstep tests)
    paces the LOG_DATA to ``rate_pps`` packets a second."""

    def __init__(self, files: LogFiles | None, send: Callable[[Any, Any], None],
                 notify: Callable[[str, Severity], None], clock: Callable[[], float],
                 rate_pps: float = DATA_RATE_PPS) -> None:
        self._files = files
        self._send = send
        self._notify = notify
        self._clock = clock
        self._rate = rate_pps
        self._entries: list[tuple[Any, Any]] = []  # (origin, LOG_ENTRY) waiting
        #: The ranges asked for, served in order (a request "to the end" starts anew).
        self._transfers: list[_Transfer] = []
        self._snapshot: dict[int, int] = {}  # log id → its size when its download began
        self._credit = 0.0  # LOG_DATA packets that may go out now
        self._credit_at: float | None = None
        self.bytes_sent = 0

    @property
    def busy(self) -> bool:
        """Entries or data waiting to go out."""
        return bool(self._entries) or bool(self._transfers)

    def _logs(self) -> list[Path]:
        if self._files is None:
            return []
        return [p for p in self._files.list() if p.is_file()]

    def on_request_list(self, origin: Any, msg: Any) -> None:
        """LOG_REQUEST_LIST: the entries of ids start … end (end 0xFFFF: the last)."""
        logs = self._logs()
        n = len(logs)
        if n == 0:
            self._entries.append((origin, M.MAVLink_log_entry_message(0, 0, 0, 0, 0)))
            return
        lo = max(1, int(msg.start))
        hi = min(n, int(msg.end)) if int(msg.end) != 0xFFFF else n
        for i in range(lo, hi + 1):
            st = logs[i - 1].stat()
            self._entries.append((origin, M.MAVLink_log_entry_message(
                i, n, n, int(st.st_mtime), min(st.st_size, 0xFFFFFFFF))))

    def on_request_data(self, origin: Any, msg: Any) -> None:
        """LOG_REQUEST_DATA: stream the bytes [ofs, ofs + count) of log ``id``."""
        logs = self._logs()
        log_id, ofs, count = int(msg.id), int(msg.ofs), int(msg.count)
        if not 1 <= log_id <= len(logs):
            self._notify(f"log {log_id} requested: there are {len(logs)} logs (ids 1 to "
                         f"{len(logs)})", Severity.WARNING)
            return
        path = logs[log_id - 1]
        try:
            size = os.path.getsize(path)
        except OSError as exc:
            self._notify(f"log {log_id} ({path.name}) cannot be read: {exc.strerror or exc}",
                         Severity.WARNING)
            return
        # "to the end" is the end as the download's first request (from offset 0) found it:
        # a log still being written grows meanwhile, and a station that asks "to the end"
        # again further on (MAVProxy, once it has all it counted) must be told that end,
        # not be sent the bytes after it from a chunk boundary it computed
        if count == TO_END and ofs == 0:
            self._snapshot[log_id] = size
        end = self._snapshot.get(log_id, size) if count == TO_END else ofs + count
        tr = _Transfer(origin, log_id, path, ofs, end,
                       to_eof=end >= min(size, self._snapshot.get(log_id, size)))
        if count == TO_END or any(t.log_id != log_id for t in self._transfers):
            self._transfers = [tr]  # a download (re)started
        elif len(self._transfers) < MAX_QUEUED:
            self._transfers.append(tr)  # a range it missed (MAVProxy asks for up to 20)

    def on_request_end(self, origin: Any, msg: Any) -> None:
        """LOG_REQUEST_END: stop sending."""
        self._transfers = []

    def on_erase(self, origin: Any, msg: Any) -> None:
        """LOG_ERASE: remove every listed log but the one being written."""
        if self._files is None:
            self._notify("log erase refused: this vehicle keeps no logs", Severity.WARNING)
            return
        current = self._files.current()
        removed, kept = 0, 0
        for p in self._logs():
            if current is not None and p.resolve() == current.resolve():
                kept += 1
                continue
            try:
                p.unlink()
                removed += 1
            except OSError as exc:
                self._notify(f"log erase: {p.name}: {exc.strerror or exc}", Severity.WARNING)
        self._transfers = []
        self._notify(f"logs erased: {removed} removed"
                     + (", the current flight's kept" if kept else ""), Severity.INFO)

    def tick(self) -> None:
        """Send the entries and the data due this tick."""
        for origin, entry in self._entries[:ENTRIES_PER_TICK]:
            self._send(origin, entry)
        del self._entries[:ENTRIES_PER_TICK]
        now = self._clock()
        if not self._transfers:
            self._credit, self._credit_at = 0.0, now
            return
        if self._credit_at is not None:
            self._credit = min(self._credit + (now - self._credit_at) * self._rate,
                               float(DATA_PER_TICK))
        self._credit_at = now
        budget = max(1, int(self._credit))
        self._credit -= budget
        while budget > 0 and self._transfers:
            budget = self._serve(self._transfers[0], budget)

    def _serve(self, tr: _Transfer, budget: int) -> int:
        """Up to ``budget`` LOG_DATA of ``tr``; the budget left (the transfer done: dropped)."""
        try:
            size = os.path.getsize(tr.path)
            with tr.path.open("rb") as fh:
                end = min(tr.end, size)
                while budget > 0:
                    if tr.ofs >= end:
                        # the end of what was asked.  At the end of the log a short last
                        # chunk says so; a log that ends on a chunk's edge (or a request at
                        # its end) gets a count-0 LOG_DATA instead, as ArduPilot sends.
                        # Never both: MAVProxy ends a download on count 0 whatever it is
                        # missing, so a marker after a lost chunk would leave a hole.
                        if tr.to_eof and tr.last_count == CHUNK:
                            self._send(tr.origin, M.MAVLink_log_data_message(
                                tr.log_id, min(tr.ofs, 0xFFFFFFFF), 0, bytes(CHUNK)))
                            budget -= 1
                        self._transfers.pop(0)
                        return budget
                    fh.seek(tr.ofs)
                    data = fh.read(min(CHUNK, end - tr.ofs))
                    self._send(tr.origin, M.MAVLink_log_data_message(
                        tr.log_id, tr.ofs, len(data), data.ljust(CHUNK, b"\0")))
                    self.bytes_sent += len(data)
                    tr.ofs += len(data)
                    tr.last_count = len(data)
                    budget -= 1
        except OSError as exc:
            self._notify(f"log {tr.log_id} ({tr.path.name}) cannot be read: "
                         f"{exc.strerror or exc}", Severity.WARNING)
            self._transfers.pop(0)
        return budget


__all__ = ["CHUNK", "TO_END", "LogFiles", "LogServer"]
