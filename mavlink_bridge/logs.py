"""MAVLink log download: a ground station lists the vehicle's flight logs and fetches them.

The messages are those of ArduPilot's and PX4's log download (MAVProxy ``log list`` /
``log download``, QGroundControl's Log Download page):

* LOG_REQUEST_LIST (start, end id) → one LOG_ENTRY per log in the range (id, num_logs,
  last_log_num, time_utc, size).  With no logs: one LOG_ENTRY with num_logs 0.
* LOG_REQUEST_DATA (id, ofs, count; count 0xFFFFFFFF: to the end, as the log is when the
  request comes) → LOG_DATA packets of 90 bytes (id, ofs, count, data; the last one may be
  shorter), a few each tick, then a LOG_DATA of count 0 at the end.  A new request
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
#: LOG_DATA packets and LOG_ENTRY messages sent per bridge tick (90 bytes each: at the
#: bridge's 100 Hz, 288 kB/s per simulated second).
DATA_PER_TICK = 32
ENTRIES_PER_TICK = 16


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


class LogServer:
    """Serves LOG_* requests from ``files``; ``send(origin, msg)`` replies, ``notify`` queues a
    STATUSTEXT."""

    def __init__(self, files: LogFiles | None, send: Callable[[Any, Any], None],
                 notify: Callable[[str, Severity], None]) -> None:
        self._files = files
        self._send = send
        self._notify = notify
        self._entries: list[tuple[Any, Any]] = []  # (origin, LOG_ENTRY) waiting
        self._transfer: _Transfer | None = None
        self.bytes_sent = 0

    @property
    def busy(self) -> bool:
        """Entries or data waiting to go out."""
        return bool(self._entries) or self._transfer is not None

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
        # "to the end" is the end as the request finds it: a log still being written grows
        # meanwhile, and a station's bookkeeping (MAVProxy's) wants every chunk but the last
        # of a transfer whole
        end = size if count == TO_END else ofs + count
        self._transfer = _Transfer(origin, log_id, path, ofs, end)

    def on_request_end(self, origin: Any, msg: Any) -> None:
        """LOG_REQUEST_END: stop sending."""
        self._transfer = None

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
        self._transfer = None
        self._notify(f"logs erased: {removed} removed"
                     + (", the current flight's kept" if kept else ""), Severity.INFO)

    def tick(self) -> None:
        """Send the entries and data due this tick."""
        for origin, entry in self._entries[:ENTRIES_PER_TICK]:
            self._send(origin, entry)
        del self._entries[:ENTRIES_PER_TICK]
        tr = self._transfer
        if tr is None:
            return
        try:
            size = os.path.getsize(tr.path)
            with tr.path.open("rb") as fh:
                end = min(tr.end, size)
                for _ in range(DATA_PER_TICK):
                    if tr.ofs >= end:
                        # the end of what was asked; at the end of the log as the request
                        # found it, a count-0 marker tells the station there is no more
                        if tr.ofs >= tr.end or tr.ofs >= size:
                            self._send(tr.origin, M.MAVLink_log_data_message(
                                tr.log_id, min(tr.ofs, 0xFFFFFFFF), 0, bytes(CHUNK)))
                        self._transfer = None
                        return
                    fh.seek(tr.ofs)
                    data = fh.read(min(CHUNK, end - tr.ofs))
                    self._send(tr.origin, M.MAVLink_log_data_message(
                        tr.log_id, tr.ofs, len(data), data.ljust(CHUNK, b"\0")))
                    self.bytes_sent += len(data)
                    tr.ofs += len(data)
        except OSError as exc:
            self._notify(f"log {tr.log_id} ({tr.path.name}) cannot be read: "
                         f"{exc.strerror or exc}", Severity.WARNING)
            self._transfer = None


__all__ = ["CHUNK", "TO_END", "LogFiles", "LogServer"]
