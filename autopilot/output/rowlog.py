"""Logged rows at almost no cost per tick: gathered into preallocated numpy blocks, written a
block at a time.

A row is appended to a list as the tuple the flight built (~0.1 µs); every ``block_rows``
rows the list is copied into a preallocated float64 block in one numpy call, non-finite
values are zeroed in bulk (the rule of :func:`autopilot.core.signals.clean_row`), and the block
goes to its file:

* :class:`CsvBlockWriter` — ``timeseries.csv``, byte for byte what one ``'%.9g'`` per value
  writes (:mod:`autopilot.tick.csvformat` formats a block in one compiled call), optionally on a
  writer thread that runs while the flight goes on;
* :class:`ParquetBlockWriter` — ``timeseries.parquet`` (pyarrow), the same columns as
  float64, one row group per block;
* :class:`PlotRows` — every ``stride``-th row kept in memory, for the figures (bounded by
  the stride, whatever the flight's length).

Writers here take raw rows (``takes_raw_rows``): :func:`autopilot.flight.loop.run` skips the
per-row :func:`~autopilot.core.signals.clean_row` for them.
"""

from __future__ import annotations

import contextlib
import itertools
import queue
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from autopilot.core.signals import Schema

#: Rows per block: 4096 rows of 48 columns is 1.5 MB of float64.
BLOCK_ROWS = 4096

Block = NDArray[np.float64]


def clean_block(block: Block, n: int) -> None:
    """Non-finite values of ``block[:n]`` set to 0, in place (as :func:`clean_row` does)."""
    view = block[:n]
    bad = ~np.isfinite(view)
    if bad.any():
        view[bad] = 0.0


class RowBlocks:
    """Rows collected into float64 blocks of ``block_rows``; each full block (and the last,
    partial one at :meth:`close`) is cleaned and passed to ``on_block(block, n_rows)``.

    ``blocks()`` gives a free block to fill: the consumer may keep a block until it hands
    it back with :meth:`give_back` (a writer thread does); otherwise a new one is made.
    """

    takes_raw_rows = True

    def __init__(self, n_cols: int, on_block: Callable[[Block, int], None],
                 block_rows: int = BLOCK_ROWS) -> None:
        if block_rows < 1:
            raise ValueError(f"block_rows must be ≥ 1, got {block_rows}")
        self.n_cols = n_cols
        self.block_rows = block_rows
        self.n_rows = 0
        self._on_block = on_block
        self._pending: list[tuple[float, ...]] = []
        self._append = self._pending.append
        self._free: list[Block] = []
        self._lock = threading.Lock()
        #: The block write_array is filling (rows before _filled), or None.
        self._block: Block | None = None
        self._filled = 0

    def write(self, row: tuple[float, ...]) -> None:
        """Take one row (not yet cleaned) of ``n_cols`` values."""
        self._append(row)
        if len(self._pending) + self._filled >= self.block_rows:
            self._flush()

    def write_array(self, rows: Block) -> None:
        """Take rows (not yet cleaned) that compiled code made, as an array (rows × n_cols),
        after the rows already taken: copied into blocks with no per-row Python."""
        if rows.ndim != 2 or rows.shape[1] != self.n_cols:
            raise ValueError(f"rows of shape {rows.shape}, the block's rows have {self.n_cols}")
        i, n = 0, rows.shape[0]
        if n == 0:
            return
        if self._block is None:
            self._block, self._filled = self._take_block(), 0
        # rows written one by one since come first (write() keeps them below a block)
        self._filled = self._tuples_into(self._block, self._filled)
        while i < n:
            if self._block is None:
                self._block, self._filled = self._take_block(), 0
            take = min(n - i, self.block_rows - self._filled)
            self._block[self._filled:self._filled + take] = rows[i:i + take]
            self._filled += take
            i += take
            if self._filled == self.block_rows:
                self._hand_over()

    def give_back(self, block: Block) -> None:
        """A block the consumer no longer needs (it is reused)."""
        with self._lock:
            self._free.append(block)

    def _take_block(self) -> Block:
        with self._lock:
            block = self._free.pop() if self._free else None
        return block if block is not None else np.empty((self.block_rows, self.n_cols))

    def _tuples_into(self, block: Block, at: int) -> int:
        """The pending tuples into ``block`` from row ``at``; the rows filled after them."""
        pending = self._pending
        n = len(pending)
        if n == 0:
            return at
        width = self.n_cols
        if sum(map(len, pending)) != n * width:
            bad = next(len(r) for r in pending if len(r) != width)
            raise ValueError(f"a row of {bad} values, the block's rows have {width}")
        # one pass over the n tuples' floats (~20 % faster than block[:n] = pending)
        block.reshape(-1)[at * width: (at + n) * width] = np.fromiter(
            itertools.chain.from_iterable(pending), np.float64, count=n * width)
        pending.clear()
        return at + n

    def _hand_over(self) -> None:
        """The block being filled (its pending tuples first), cleaned, to ``on_block``."""
        block = self._block if self._block is not None else self._take_block()
        n = self._tuples_into(block, self._filled)
        self._block, self._filled = None, 0
        if n == 0:
            self.give_back(block)
            return
        clean_block(block, n)
        self.n_rows += n
        self._on_block(block, n)

    def _flush(self) -> None:
        if self._pending or self._block is not None:
            self._hand_over()

    def flush(self) -> None:
        """Pass on the rows taken so far as a (partial) block now: a paced flight's rows reach
        its file while a person watches, not only when a block fills."""
        self._flush()

    def close(self) -> None:
        """Pass on the last, partial block."""
        self._flush()


class _BackgroundWriter:
    """Runs ``work(block, n)`` on a thread, in order; at most ``depth`` blocks wait."""

    def __init__(self, work: Callable[[Block, int], None], done: Callable[[Block], None],
                 depth: int = 2) -> None:
        self._work = work
        self._done = done
        self._q: queue.Queue[tuple[Block, int] | None] = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._loop, name="flywing-rows", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while True:
            item = self._q.get()
            if item is None:
                return
            block, n = item
            try:
                if self._error is None:
                    self._work(block, n)
            except BaseException as exc:  # re-raised in the flight's thread at close()
                self._error = exc
            finally:
                self._done(block)

    def submit(self, block: Block, n: int) -> None:
        """Queue a block (waits while ``depth`` blocks are queued)."""
        if self._error is not None:
            raise self._error
        self._q.put((block, n))

    def close(self) -> None:
        """Wait for every queued block; raise what the thread raised, if anything."""
        self._q.put(None)
        self._thread.join()
        if self._error is not None:
            raise self._error


def _compiled_formatter() -> bool:
    """Whether the CSV formatter is compiled (not with NUMBA_DISABLE_JIT=1 or without numba:
    then Python's own ``%`` is faster than the interpreted formatter)."""
    from autopilot.tick import csvformat

    return csvformat.COMPILED


@contextlib.contextmanager
def _writing(path: Path) -> Iterator[None]:
    """Name ``path`` in an OSError that does not name its file (a full disk's ENOSPC on a
    write or a close names none): the user is told which file could not be written."""
    try:
        yield
    except OSError as exc:
        if exc.filename is None:
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        raise


class CsvBlockWriter:
    """Rows to a CSV file in the schema's one format (header first), a block at a time.

    background: format and write on a thread while the flight goes on (the compiled
    formatter releases the GIL: it helps when a core is idle, and costs a little when none
    is — ``benchmarks/bench_rows.py`` measures both); False (the default): in the caller's
    thread when a block fills.
    """

    takes_raw_rows = True

    def __init__(self, path: Path, schema: Schema, background: bool = False,
                 block_rows: int = BLOCK_ROWS) -> None:
        from autopilot.tick.csvformat import BlockFormatter

        self.path = Path(path)
        self._fh = self.path.open("wb")  # closed in close()
        with _writing(self.path):
            self._fh.write(schema.csv_header.encode())
        self._row_format = schema.row_format
        self._fmt = BlockFormatter(len(schema), schema.row_format) if _compiled_formatter() \
            else None
        self._bg = _BackgroundWriter(self._write_block, self._give_back) if background \
            else None
        self.block_rows = block_rows
        self._blocks = RowBlocks(len(schema), self._on_block, block_rows)
        self.write = self._blocks.write
        self.write_array = self._blocks.write_array
        self.flush = self._blocks.flush
        self._closed = False

    def _give_back(self, block: Block) -> None:
        self._blocks.give_back(block)

    def _write_block(self, block: Block, n: int) -> None:
        with _writing(self.path):
            if self._fmt is not None:
                self._fh.write(self._fmt.to_csv(block, n))
            else:
                fmt = self._row_format
                self._fh.write("".join(fmt % tuple(r) for r in block[:n].tolist()).encode())
            if n < self.block_rows:  # a flushed, partial block: to the file system now
                self._fh.flush()

    def _on_block(self, block: Block, n: int) -> None:
        if self._bg is not None:
            self._bg.submit(block, n)
        else:
            self._write_block(block, n)
            self._blocks.give_back(block)

    def close(self) -> None:
        """Write what is left and close the file (errors of the writer thread raise here)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._blocks.close()
        finally:
            try:
                if self._bg is not None:
                    self._bg.close()
            finally:
                with _writing(self.path):
                    self._fh.close()


class ParquetBlockWriter:
    """Rows to a Parquet file (pyarrow): the schema's columns as float64, a row group a block,
    zstd-compressed without dictionary pages (a flight's floats seldom repeat: with them an
    every-tick paper flight took 1.47 s, not 1.21 s, and wrote 20.4 MB, not 16.2).

    ImportError naming the package when pyarrow is not installed.
    """

    takes_raw_rows = True

    def __init__(self, path: Path, schema: Schema, block_rows: int = 16 * BLOCK_ROWS) -> None:
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError as exc:
            raise ImportError("Parquet output needs pyarrow: pip install 'flywing[parquet]'"
                              ) from exc
        self.path = Path(path)
        self._pa = pa
        self._names = list(schema.names)
        self._schema = pa.schema([(n, pa.float64()) for n in self._names])
        with _writing(self.path):
            self._writer: Any = pq.ParquetWriter(str(self.path), self._schema,
                                                 compression="zstd", use_dictionary=False)
        self._blocks = RowBlocks(len(schema), self._on_block, block_rows)
        self.write = self._blocks.write
        self.write_array = self._blocks.write_array
        self.flush = self._blocks.flush
        self._closed = False

    def _on_block(self, block: Block, n: int) -> None:
        pa = self._pa
        cols = [pa.array(np.ascontiguousarray(block[:n, j])) for j in range(block.shape[1])]
        with _writing(self.path):
            self._writer.write_table(pa.Table.from_arrays(cols, schema=self._schema))
        self._blocks.give_back(block)

    def close(self) -> None:
        """Write what is left and close the file."""
        if self._closed:
            return
        self._closed = True
        try:
            self._blocks.close()
        finally:
            with _writing(self.path):
                self._writer.close()


class PlotRows:
    """Every ``stride``-th row written (the first included), kept for the figures."""

    takes_raw_rows = True

    def __init__(self, stride: int) -> None:
        if stride < 1:
            raise ValueError(f"stride must be ≥ 1, got {stride}")
        self.stride = stride
        self._rows: list[tuple[float, ...]] = []
        self._k = 0

    def write(self, row: tuple[float, ...]) -> None:
        """Keep ``row`` if it falls on the stride."""
        if self._k % self.stride == 0:
            self._rows.append(row)
        self._k += 1

    def write_array(self, rows: Block) -> None:
        """Rows made by compiled code (rows × columns), in order after those written."""
        n = rows.shape[0]
        first = (-self._k) % self.stride  # the first of these rows on the stride
        self._rows.extend(map(tuple, rows[first::self.stride].tolist()))
        self._k += n

    def array(self, n_cols: int) -> Block:
        """The kept rows as a cleaned (rows × n_cols) array."""
        a = np.array(self._rows, dtype=np.float64).reshape(len(self._rows), n_cols)
        clean_block(a, len(a))
        return a


__all__ = ["BLOCK_ROWS", "CsvBlockWriter", "ParquetBlockWriter", "PlotRows", "RowBlocks",
           "clean_block"]
