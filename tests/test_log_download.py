"""MAVLink log download (mavlink_bridge/logs.py) from a ground station's side: list, fetch,
stop and erase, and a download through a link that drops, duplicates and reorders 10 % of
the datagrams each way, byte-identical.  The station is written from the protocol's
description (LOG_REQUEST_LIST → LOG_ENTRY, LOG_REQUEST_DATA → LOG_DATA, a count-0
LOG_DATA at the end, the missing ranges asked again), not from the bridge."""

from __future__ import annotations

import os
import random
import socket
from pathlib import Path
from typing import Any

import pytest
from lossy_link import LinkProfile, LossyRig, Pipe, Station, lossy
from pymavlink.dialects.v20 import common as mavlink

from autopilot.app.serve import log_files
from mavlink_bridge import LogFiles, MavlinkBridge

M = mavlink
TO_END = 0xFFFFFFFF


class LogClient:
    """A ground station's log download: ``list()``, ``fetch(id)``; missing ranges asked
    again after ``timeout_s`` without a LOG_DATA."""

    def __init__(self, send: Any, timeout_s: float = 0.3) -> None:
        self._send = send
        self.timeout_s = timeout_s
        self.entries: dict[int, Any] = {}
        self.num_logs: int | None = None
        self.chunks: dict[int, bytes] = {}
        self.size: int | None = None
        self.fetching: int | None = None
        self.requests = 0
        self.counts: list[int] = []  # every LOG_DATA's count, as received
        self._heard_s = 0.0

    def list(self) -> None:
        self._send(M.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))

    def fetch(self, log_id: int, size: int, now_s: float) -> None:
        self.fetching, self.size, self.chunks = log_id, size, {}
        self._ask(0, TO_END, now_s)

    def _ask(self, ofs: int, count: int, now_s: float) -> None:
        assert self.fetching is not None
        self.requests += 1
        self._heard_s = now_s
        self._send(M.MAVLink_log_request_data_message(1, 1, self.fetching, ofs, count))

    def missing(self) -> tuple[int, int] | None:
        """The first range not received yet (ofs, count), or None when complete."""
        assert self.size is not None
        ofs = 0
        while ofs < self.size:
            if ofs not in self.chunks:
                end = ofs
                while end < self.size and end not in self.chunks:
                    end += 1
                return ofs, end - ofs
            ofs += len(self.chunks[ofs])
        return None

    @property
    def data(self) -> bytes:
        assert self.size is not None
        out, ofs = bytearray(), 0
        while ofs < self.size:
            out += self.chunks[ofs]
            ofs += len(self.chunks[ofs])
        return bytes(out)

    def on_message(self, msg: Any, now_s: float) -> None:
        kind = msg.get_type()
        if kind == "LOG_ENTRY":
            self.num_logs = msg.num_logs
            if msg.num_logs:
                self.entries[msg.id] = msg
        elif kind == "LOG_DATA" and msg.id == self.fetching:
            self._heard_s = now_s
            self.counts.append(msg.count)
            if msg.count:
                self.chunks[msg.ofs] = bytes(msg.data[:msg.count])

    def poll(self, now_s: float) -> None:
        if self.fetching is None or now_s - self._heard_s < self.timeout_s:
            return
        gap = self.missing()
        if gap is None:
            self.fetching = None
            self._send(M.MAVLink_log_request_end_message(1, 1))
            return
        self._ask(gap[0], gap[1], now_s)


class LogRig(LossyRig):
    """LossyRig's lockstep link, with a bridge that offers the .ulg files of ``folder``."""

    def __init__(self, folder: Path, current: Path | None = None) -> None:
        super().__init__()
        self.bridge.close()
        self.bridge = MavlinkBridge(self.vehicle, ["udpin:127.0.0.1:0"],
                                    clock=lambda: self.vehicle.t_s,
                                    logs=LogFiles(lambda: log_files(folder), lambda: current))
        self.port = self.bridge.local_addresses[0][1]
        self.bridge.tick(self.vehicle.telemetry())

    def log_station(self, up: LinkProfile, down: LinkProfile, seed: int) -> LogClient:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.setblocking(False)
        encoder = M.MAVLink(None, srcSystem=255, srcComponent=190)
        decoder = M.MAVLink(None)
        decoder.robust_parsing = True
        up_pipe, down_pipe = Pipe(up, seed * 2 + 1), Pipe(down, seed * 2 + 2)
        client = LogClient(lambda msg: up_pipe.put(self.now_s, msg))
        self.stations.append(Station("gcs", sock, up_pipe, down_pipe, client,  # type: ignore[arg-type]
                                     encoder, decoder))
        return client


def _logs(folder: Path, sizes: list[int]) -> list[Path]:
    rng = random.Random(7)
    out = []
    for i, n in enumerate(sizes):
        p = folder / f"flight-{i}.ulg"
        p.write_bytes(bytes(rng.randrange(256) for _ in range(n)))
        os.utime(p, (1_700_000_000 + i, 1_700_000_000 + i))  # oldest first
        out.append(p)
    return out


CLEAN = LinkProfile(jitter_s=0.0)  # in order, nothing lost


def test_list_gives_every_log_oldest_first_with_its_size(tmp_path: Path) -> None:
    paths = _logs(tmp_path, [1000, 90, 0, 12345])
    (tmp_path / "notes.txt").write_text("not a log")
    rig = LogRig(tmp_path)
    try:
        c = rig.log_station(CLEAN, CLEAN, seed=1)
        c.list()
        rig.run_until(lambda: len(c.entries) == 4, "four LOG_ENTRY")
        assert c.num_logs == 4
        assert [c.entries[i].size for i in (1, 2, 3, 4)] == [p.stat().st_size for p in paths]
        assert [c.entries[i].time_utc for i in (1, 2, 3, 4)] == [1_700_000_000 + i
                                                                for i in range(4)]
        assert all(e.last_log_num == 4 for e in c.entries.values())
    finally:
        rig.close()


def test_no_logs_is_one_entry_of_none(tmp_path: Path) -> None:
    rig = LogRig(tmp_path)
    try:
        c = rig.log_station(CLEAN, CLEAN, seed=1)
        c.list()
        rig.run_until(lambda: c.num_logs is not None, "a LOG_ENTRY")
        assert c.num_logs == 0 and c.entries == {}
    finally:
        rig.close()


@pytest.mark.parametrize("size", [0, 89, 90, 91, 40_000])
def test_a_clean_download_is_the_file_in_one_request(tmp_path: Path, size: int) -> None:
    (path,) = _logs(tmp_path, [size])
    rig = LogRig(tmp_path)
    try:
        c = rig.log_station(CLEAN, CLEAN, seed=1)
        c.fetch(1, size, rig.now_s)
        rig.run_until(lambda: c.fetching is None, "the download")
        assert c.data == path.read_bytes() and c.requests == 1
        # the end is told once: by a short last chunk, or by a count-0 LOG_DATA when the log
        # ends on a chunk's edge (MAVProxy ends on either; a marker after a hole would cut
        # its download short)
        if size % 90:
            assert c.counts[-1] == size % 90 and 0 not in c.counts
        else:
            assert c.counts[-1] == 0 and c.counts.count(0) == 1
    finally:
        rig.close()


@pytest.mark.parametrize("seed", range(3))
def test_a_download_through_ten_percent_loss_is_byte_identical(tmp_path: Path, seed: int
                                                                ) -> None:
    """10 % of the datagrams dropped each way, some duplicated and reordered: the station
    asks again for what is missing until it has the whole file."""
    (path,) = _logs(tmp_path, [60_000])
    rig = LogRig(tmp_path)
    try:
        c = rig.log_station(lossy(0.10), lossy(0.10), seed=seed)
        c.fetch(1, 60_000, rig.now_s)
        rig.run_until(lambda: c.fetching is None, "the lossy download", limit_s=300.0)
        assert c.data == path.read_bytes()
        assert c.requests > 1  # the loss was there, and made up for
    finally:
        rig.close()


def test_erase_removes_all_but_the_log_being_written_and_says_so(tmp_path: Path) -> None:
    paths = _logs(tmp_path, [100, 200, 300])
    rig = LogRig(tmp_path, current=paths[2])
    try:
        c = rig.log_station(CLEAN, CLEAN, seed=1)
        st = rig.stations[-1]
        c._send(M.MAVLink_log_erase_message(1, 1))
        rig.run_until(lambda: st.said("logs erased"), "the erase's STATUSTEXT")
        assert [p.exists() for p in paths] == [False, False, True]
        assert st.said("logs erased: 2 removed, the current flight's kept")
        c.list()
        rig.run_until(lambda: len(c.entries) == 1, "one LOG_ENTRY")
        assert c.entries[1].size == 300
    finally:
        rig.close()


def test_a_request_for_a_missing_log_is_answered_in_words(tmp_path: Path) -> None:
    _logs(tmp_path, [100])
    rig = LogRig(tmp_path)
    try:
        c = rig.log_station(CLEAN, CLEAN, seed=1)
        st = rig.stations[-1]
        c.fetch(5, 100, rig.now_s)
        rig.run_until(lambda: st.said("log 5 requested: there are 1 logs"), "the refusal")
        assert c.chunks == {}
    finally:
        rig.close()


def test_a_log_that_grows_is_fetched_as_it_was_when_asked_in_whole_chunks(tmp_path: Path
                                                                        ) -> None:
    """A log still being written: "to the end" is its end when the request came; every chunk
    but the last is a whole 90 bytes (MAVProxy counts chunks by ofs // 90)."""
    (path,) = _logs(tmp_path, [10_000])  # 112 chunks: four ticks
    first = path.read_bytes()
    rig = LogRig(tmp_path)
    try:
        c = rig.log_station(CLEAN, CLEAN, seed=1)
        c.fetch(1, 10_000, rig.now_s)
        rig.run_until(lambda: bool(c.chunks), "the first LOG_DATA")  # the request was served
        assert len(c.chunks) < 112  # and is being served
        with path.open("ab") as fh:
            fh.write(b"\x55" * 555)
        rig.run_until(lambda: c.fetching is None, "the download")
        assert c.data == first and c.requests == 1
        sizes = [len(c.chunks[o]) for o in sorted(c.chunks)]
        assert set(sizes[:-1]) == {90} and sizes[-1] == 10_000 - 90 * 111
    finally:
        rig.close()


class ChunkCountingClient(LogClient):
    """MAVProxy's bookkeeping (its log module, as it reads): the chunks it holds by ofs // 90;
    done on a count-0 LOG_DATA, or on a short one when it holds every chunk below it; after
    an idle spell it asks again for the ranges it misses (up to 20), or, missing none, for
    everything after its highest chunk "to the end"."""

    def on_message(self, msg: Any, now_s: float) -> None:
        if msg.get_type() != "LOG_DATA" or msg.id != self.fetching:
            super().on_message(msg, now_s)
            return
        self._heard_s = now_s
        self.counts.append(msg.count)
        if msg.count:
            self.chunks[msg.ofs] = bytes(msg.data[:msg.count])
        held = {o // 90 for o in self.chunks}
        if msg.count == 0 or (msg.count < 90 and len(held) == 1 + msg.ofs // 90):
            self.fetching = None
            self.size = max((o + len(d) for o, d in self.chunks.items()), default=0)

    def poll(self, now_s: float) -> None:
        if self.fetching is None or now_s - self._heard_s < self.timeout_s:
            return
        held = {o // 90 for o in self.chunks}
        highest = max(held, default=-1)
        missing = sorted(set(range(highest)) - held)
        if not missing:
            self._ask((highest + 1) * 90, TO_END, now_s)
            return
        for start in missing[:20]:
            self._ask(start * 90, 90, now_s)


@pytest.mark.parametrize("seed", range(4))
def test_a_growing_log_through_loss_reaches_a_chunk_counting_station_whole(
        tmp_path: Path, seed: int) -> None:
    """The current flight's log grows while a MAVProxy-like station fetches it through 10 %
    loss: it ends with the log as it was when the download began, with no hole (a marker
    after a lost chunk, or the bytes after the first end sent from the next chunk boundary,
    each left one in MAVProxy's file)."""
    (path,) = _logs(tmp_path, [30_031])  # not on a chunk's edge
    first = path.read_bytes()
    rig = LogRig(tmp_path, current=path)
    try:
        c = ChunkCountingClient(lambda msg: None)
        base = rig.log_station(lossy(0.10), lossy(0.10), seed=seed)
        c._send = base._send
        rig.stations[-1].client = c  # type: ignore[assignment]
        c.fetch(1, 30_031, rig.now_s)
        grown = 0
        while c.fetching is not None:
            assert rig.now_s < 300.0, "the download did not end"
            rig.step()
            if c.chunks and grown < 20:  # the download began: the flight goes on writing
                with path.open("ab") as fh:
                    fh.write(bytes([0xAB]) * 333)
                grown += 1
        got = b"".join(c.chunks[o] for o in sorted(c.chunks))
        assert got == first, (len(got), len(first))
    finally:
        rig.close()
