"""What a logged row costs: the one-``%``-a-row CSV writer (before issue 16) against the
block writer (:mod:`autopilot.output.rowlog`), on rows of a real flight, in one run.

    python benchmarks/bench_rows.py [--rows 20000] [--repeats 5]

A flight of the paper mission (``ccntsm-hsmo``) is stepped 2 s in; then, per row:

* ``build``: ``Flight.row()`` (the tuple of 48 values; both writers need it);
* ``old_row``: ``clean_row`` + ``Schema.csv_line`` + ``write`` to a file — what a row cost
  before (``runner.CsvWriter``);
* ``block_inline``: ``CsvBlockWriter(background=False).write`` and its share of the block
  conversion, bulk cleaning, compiled formatting and file write — the whole CPU cost of a
  row when no core is free;
* ``block_flight_thread``: the same writer with its writer thread (the default): what the
  flight's thread pays per row when the formatting runs on another core (wall time of the
  writes, the close included);
* ``format_only``: 48 values as text: Python's ``%`` against the compiled formatter;
* ``convert``: the rows (tuples) into a float64 block, ``RowBlocks``' one ``np.fromiter``;
* ``tuple_floor``: the least a row assembled in Python can cost — a tuple of 48 reads of a
  slotted object's float attributes and nothing else (``Flight.row()`` also calls the
  plant, the controller's diagnostics and the position), and ``bare_step``: the bare
  JSBSim step (``plant.advance(1)``), in the same run, for scale.

``in_burst_parts``: the same row's parts each timed alone (the compiled row, its copy, the
writer's ``write_array``): the share of a tick too small for whole flights on this host to
resolve.  ``in_bursts``: a row every tick made inside the compiled bursts
(``autopilot/tick/step.py``) of a whole flight — what ``fly --every-tick`` pays with the native
module: no Python builds it.

"A row every tick" costs ``build`` + one of the others per control tick (tick by tick).
Both writers produce the same bytes (checked here too).  Nothing is asserted.
"""

from __future__ import annotations

import argparse
import itertools
import os
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from _common import CONTROLLER, PAPER_MISSION, bare_plant_rate, emit, load_average, say

from autopilot.core.signals import clean_row
from autopilot.flight.loop import Flight
from autopilot.mission.mission import load_mission
from autopilot.model.params import params_for
from autopilot.output.rowlog import CsvBlockWriter, ParquetBlockWriter
from autopilot.output.runner import CsvWriter
from autopilot.tick import kernel
from autopilot.tick.csvformat import BlockFormatter, python_csv
from autopilot.world.plant import FlywingPlant


def _rows(n: int) -> tuple[Flight, list[tuple[float, ...]]]:
    fl = Flight(load_mission(PAPER_MISSION), CONTROLLER)
    for _ in range(2000):
        fl.step()
    rows = []
    for _ in range(n):  # rows of a flight in motion (distinct values, as a file gets them)
        fl.step()
        rows.append(fl.row())
    return fl, rows


class _Slotted:
    """48 float attributes, read into one tuple: the floor of a row built in Python."""

    __slots__ = tuple(f"a{i}" for i in range(48))

    def __init__(self) -> None:
        for i, name in enumerate(self.__slots__):
            setattr(self, name, float(i) + 0.5)

    def row(self) -> tuple[float, ...]:
        """The 48 values."""
        return (self.a0, self.a1, self.a2, self.a3, self.a4, self.a5, self.a6, self.a7,
                self.a8, self.a9, self.a10, self.a11, self.a12, self.a13, self.a14, self.a15,
                self.a16, self.a17, self.a18, self.a19, self.a20, self.a21, self.a22, self.a23,
                self.a24, self.a25, self.a26, self.a27, self.a28, self.a29, self.a30, self.a31,
                self.a32, self.a33, self.a34, self.a35, self.a36, self.a37, self.a38, self.a39,
                self.a40, self.a41, self.a42, self.a43, self.a44, self.a45, self.a46, self.a47)


def _in_bursts(repeats: int, seconds: float = 20.0) -> dict[str, Any]:
    """A row every tick made inside bursts (autopilot/tick/step.py), as ``fly --every-tick``
    flies the paper mission: whole flights through ``loop.run`` with no writer, with a
    ``RowBlocks`` that drops its blocks (the row made, copied into the block, cleaned), and
    with the CSV block writer inline and on its thread, and with the Parquet writer (when
    pyarrow is installed); per row = (flight − flight without
    rows) ÷ ticks, CPU of all threads (and the flight's wall for the writer thread)."""
    from autopilot.flight.loop import run
    from autopilot.output.rowlog import RowBlocks
    from autopilot.tick import step as burst

    m = replace(load_mission(PAPER_MISSION), duration_s=seconds)
    n = round(seconds / m.dt_s)
    out: dict[str, Any] = {"bursts_available": burst.AVAILABLE, "ticks": n}
    kinds = ["no_rows", "blocks_only", "csv_inline", "csv_thread"]
    try:
        import pyarrow  # noqa: F401 - the optional Parquet writer's dependency

        kinds.append("parquet")
    except ImportError:
        out["parquet"] = "pyarrow is not installed"
    runs: dict[str, list[tuple[float, float]]] = {k: [] for k in kinds}
    with tempfile.TemporaryDirectory(prefix="bench_rows_burst") as d:
        for rep in range(repeats):
            say(f"in bursts, repeat {rep + 1}/{repeats}")
            for kind in runs:
                fl = Flight(m, CONTROLLER)
                fl.step()
                writers: list[Any] = []
                if kind == "blocks_only":
                    writers = [RowBlocks(len(fl.schema), lambda b, k: None)]
                elif kind == "parquet":
                    writers = [ParquetBlockWriter(Path(d) / "rows.parquet", fl.schema)]
                elif kind.startswith("csv"):
                    writers = [CsvBlockWriter(Path(d) / f"{kind}.csv", fl.schema,
                                              background=kind == "csv_thread")]
                w0, c0 = time.perf_counter(), time.process_time()
                run(fl, n, 1, writers)
                for w in writers:
                    w.close()
                runs[kind].append((time.process_time() - c0, time.perf_counter() - w0))
    base_cpu = min(c for c, _ in runs["no_rows"])
    base_wall = min(w for _, w in runs["no_rows"])
    for kind, vals in runs.items():
        cpu, wall = min(c for c, _ in vals), min(w for _, w in vals)
        out[kind] = {"tick_cpu_us": round(cpu / n * 1e6, 3),
                     "tick_wall_us": round(wall / n * 1e6, 3)}
        if kind != "no_rows":
            out[kind]["row_cpu_us"] = round((cpu - base_cpu) / n * 1e6, 3)
            out[kind]["row_flight_wall_us"] = round((wall - base_wall) / n * 1e6, 3)
    return out


def _in_burst_parts(repeats: int, n_rows: int = 200_000) -> dict[str, Any]:
    """What a row made in a burst costs, part by part, each timed alone: the compiled row
    (``burst._row`` in a compiled loop, as the burst calls it), the burst's copy of the held row
    into its rows (the same loop, a store of 48 values), and ``RowBlocks.write_array`` — the
    copy into the writer's blocks and the bulk cleaning — per row, in 4096-row calls."""
    import numba

    from autopilot.output.rowlog import RowBlocks
    from autopilot.tick import step as burst

    fl = Flight(load_mission(PAPER_MISSION), CONTROLLER)
    for _ in range(2000):
        fl.step()
    ncols = len(fl.schema)
    row_fn = numba.njit(burst._row)
    m = np.array([getattr(fl.sim.state, f) for f in burst.M_FIELDS])
    raw = np.array(fl.plant._raw)
    out = fl.scheme._out.copy()
    diag_idx = np.array([kernel.SCHEME_OUT[s.name] for s in fl.spec.signals], dtype=np.int64)
    td = np.zeros(burst.TD_SIZE)
    td[burst.TD_N] = 10.0
    rc = np.zeros(burst.RC_SIZE)
    rc[burst.RC_R], rc[burst.RC_COS] = 6.371e6, 0.8

    @numba.njit
    def loop(k: int, rows: Any, pend: Any, with_copy: bool) -> float:
        s = 0.0
        for i in range(k):
            row_fn(pend, m, raw, i * 0.001, 15.0, -0.05, 0.4, 0.0, 0.0, out, diag_idx, td,
                   0.5, rc)
            if with_copy:
                rows[i % rows.shape[0]] = pend
            s += pend[1]
        return s

    rows = np.zeros((4096, ncols))
    pend = np.zeros(ncols)
    loop(10, rows, pend, True)
    loop(10, rows, pend, False)
    res: dict[str, list[float]] = {"row_compiled": [], "row_and_copy": [], "write_array": []}
    block_rows = np.random.default_rng(1).standard_normal((4096, ncols))
    for _ in range(repeats):
        c0 = time.process_time()
        loop(n_rows, rows, pend, False)
        res["row_compiled"].append((time.process_time() - c0) / n_rows * 1e6)
        c0 = time.process_time()
        loop(n_rows, rows, pend, True)
        res["row_and_copy"].append((time.process_time() - c0) / n_rows * 1e6)
        freed: list[Any] = []
        rb = RowBlocks(ncols, lambda b, k, freed=freed: freed.append(b))
        c0 = time.process_time()
        for _ in range(n_rows // 4096):
            rb.write_array(block_rows)
        rb.close()
        res["write_array"].append((time.process_time() - c0) / (n_rows // 4096 * 4096) * 1e6)
    out_fig: dict[str, Any] = {k: _best(v) for k, v in res.items()}
    out_fig["row_in_burst_total_us"] = round(min(res["row_and_copy"]) + min(res["write_array"]),
                                             4)
    return out_fig


def _best(samples: list[float]) -> dict[str, float]:
    return {"min_us": round(min(samples), 3), "median_us": round(statistics.median(samples), 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    load = load_average()
    fl, rows = _rows(args.rows)
    n = len(rows)
    schema = fl.schema
    res: dict[str, list[float]] = {k: [] for k in ("build_cpu", "old_row_cpu", "old_row_wall",
                                                  "block_inline_cpu", "block_inline_wall",
                                                  "block_flight_thread_wall",
                                                  "block_thread_cpu_all_threads",
                                                  "format_python_cpu", "format_compiled_cpu",
                                                  "convert_cpu", "tuple_floor_cpu",
                                                  "bare_step_cpu")}
    slots = _Slotted()
    bare = FlywingPlant(params_for("printed"))
    same = True
    block = np.array(rows)
    fmt = BlockFormatter(len(schema), schema.row_format)
    fmt.to_csv(block, 10)  # load the compiled formatter
    with tempfile.TemporaryDirectory(prefix="bench_rows") as d:
        for rep in range(args.repeats):
            say(f"repeat {rep + 1}/{args.repeats}")
            c0 = time.process_time()
            for _ in range(n // 4):
                fl.row()
            res["build_cpu"].append((time.process_time() - c0) / (n // 4) * 1e6)

            p_old = Path(d) / "old.csv"
            with p_old.open("w", newline="", encoding="utf-8") as fh:
                w = CsvWriter(fh, schema)
                w0, c0 = time.perf_counter(), time.process_time()
                for r in rows:
                    w.write(clean_row(r))
                res["old_row_cpu"].append((time.process_time() - c0) / n * 1e6)
                res["old_row_wall"].append((time.perf_counter() - w0) / n * 1e6)

            for background in (False, True):
                p_new = Path(d) / f"new{background}.csv"
                w0, c0 = time.perf_counter(), time.process_time()
                bw = CsvBlockWriter(p_new, schema, background=background)
                write = bw.write
                for r in rows:
                    write(r)
                bw.close()
                wall = (time.perf_counter() - w0) / n * 1e6
                cpu = (time.process_time() - c0) / n * 1e6
                if background:
                    res["block_flight_thread_wall"].append(wall)
                    res["block_thread_cpu_all_threads"].append(cpu)
                else:
                    res["block_inline_cpu"].append(cpu)
                    res["block_inline_wall"].append(wall)
                same = same and p_new.read_bytes() == p_old.read_bytes()

            c0 = time.process_time()
            np.fromiter(itertools.chain.from_iterable(rows), np.float64, count=n * len(schema))
            res["convert_cpu"].append((time.process_time() - c0) / n * 1e6)
            c0 = time.process_time()
            for _ in range(n // 4):
                slots.row()
            res["tuple_floor_cpu"].append((time.process_time() - c0) / (n // 4) * 1e6)
            rate = bare_plant_rate(params_for("printed"), 0.001, chunks=5, plant=bare)
            res["bare_step_cpu"].append(rate["step_us"]["cpu_min_us"])

            c0 = time.process_time()
            python_csv(block, n, schema.row_format)
            res["format_python_cpu"].append((time.process_time() - c0) / n * 1e6)
            c0 = time.process_time()
            fmt.to_csv(block, n)
            res["format_compiled_cpu"].append((time.process_time() - c0) / n * 1e6)
    fig: dict[str, Any] = {k: _best(v) for k, v in res.items()}
    b = min(res["build_cpu"])
    fig["per_row_us"] = {
        "old (build + clean_row + csv_line)": round(b + min(res["old_row_cpu"]), 3),
        "block writer, all CPU": round(b + min(res["block_inline_cpu"]), 3),
        "block writer, flight thread": round(b + min(res["block_flight_thread_wall"]), 3),
    }
    fig["speedup_old_over_block_cpu"] = round(
        (b + min(res["old_row_cpu"])) / (b + min(res["block_inline_cpu"])), 2)
    fig["format_speedup"] = round(min(res["format_python_cpu"])
                                  / min(res["format_compiled_cpu"]), 1)
    fig["files_byte_identical"] = same
    fig["row_over_bare_step"] = round((b + min(res["block_inline_cpu"]))
                                      / min(res["bare_step_cpu"]), 2)
    fig["in_bursts"] = _in_bursts(args.repeats)
    fig["in_burst_parts"] = _in_burst_parts(args.repeats)
    fig["rows"] = n
    fig["columns"] = len(schema)
    fig["cores"] = len(os.sched_getaffinity(0))
    emit("bench_rows", "µs per logged row: the one-% writer against the block writer",
         fig, load, "python benchmarks/bench_rows.py",
         ["CPU time of this process (all threads) unless *_wall; min of repeats is the least "
          "disturbed", "block_flight_thread_wall is what a flight's thread waits for; the "
          "writer thread's own CPU is in block_thread_cpu_all_threads"])


if __name__ == "__main__":
    main()
