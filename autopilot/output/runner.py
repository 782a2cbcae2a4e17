"""Fly a mission headless: build the :class:`~autopilot.flight.loop.Flight`, run the one loop with
the row writers (:mod:`autopilot.output.rowlog`: CSV, Parquet, the figures' rows) and the sinks,
and return the :class:`FlightResult`."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

import autopilot
from autopilot.core.signals import Schema, clean_row
from autopilot.core.sink import Sink
from autopilot.flight.loop import ExitStatus, Flight, Outcome, TickHook, run
from autopilot.flight.metrics import OnlineMetrics
from autopilot.flight.navmetrics import NavScore
from autopilot.guidance.navigator import Navigator
from autopilot.mission.mission import Mission
from autopilot.output.rowlog import CsvBlockWriter, ParquetBlockWriter, PlotRows
from autopilot.output.ulog import ULogWriter, flight_ulog
from autopilot.world.sensors.base import SensorModel


@dataclass
class FlightResult:
    """What one controller's flight produced."""

    controller: str
    config: str
    schema: Schema
    rows: list[tuple[float, ...]]
    events: list[tuple[float, str, str]]
    outcome: Outcome
    sim_time_s: float
    wall_time_s: float
    dt_s: float
    saturated_s: float
    longest_saturation_s: float
    guard_s: float
    metrics: OnlineMetrics | None = None
    csv_path: Path | None = None
    #: Every n-th logged row (rows × schema columns, cleaned), kept for the figures when
    #: ``fly(plot_points=…)`` asked for them.
    plot_rows: np.ndarray | None = None
    parquet_path: Path | None = None
    ulog_path: Path | None = None
    #: The flight's navigator (its mission, reached_log) and leg score, when it navigated.
    navigator: Navigator | None = None
    nav_score: NavScore | None = None

    @property
    def status(self) -> ExitStatus:
        """completed / diverged / stopped."""
        return self.outcome.status

    @property
    def diverged(self) -> bool:
        """The flight left the envelope."""
        return self.outcome.status is ExitStatus.DIVERGED

    @property
    def divergence_time_s(self) -> float | None:
        """When it did (None if it did not)."""
        return self.outcome.t_s

    @property
    def divergence_cause(self) -> str | None:
        """Why, in words (None if it did not)."""
        return self.outcome.reason

    def column(self, name: str) -> np.ndarray:
        """One logged column as an array."""
        i = self.schema.index(name)
        return np.array([r[i] for r in self.rows])


class ListWriter:
    """Rows kept in memory."""

    def __init__(self, rows: list[tuple[float, ...]]) -> None:
        self.rows = rows

    def write(self, row: tuple[float, ...]) -> None:
        """Keep ``row``."""
        self.rows.append(row)

    def write_array(self, rows: Any) -> None:
        """Keep rows made by compiled code (an array), cleaned as :func:`clean_row` does."""
        self.rows.extend(map(tuple, np.where(np.isfinite(rows), rows, 0.0).tolist()))


class CsvWriter:
    """Rows streamed to a CSV file in the schema's one format (header first), one ``%`` a
    row: the reference :class:`~autopilot.output.rowlog.CsvBlockWriter` (what ``fly`` uses) is
    byte-identical to."""

    def __init__(self, fh: IO[str], schema: Schema) -> None:
        self._fh = fh
        self._line = schema.csv_line
        fh.write(schema.csv_header)

    def write(self, row: tuple[float, ...]) -> None:
        """Append ``row`` as one line."""
        self._fh.write(self._line(row))


def log_every_for(log_rate_hz: float | None, dt_s: float) -> int:
    """Ticks between logged rows for a log rate (None: every tick)."""
    if log_rate_hz is not None and not (math.isfinite(log_rate_hz) and log_rate_hz > 0):
        raise ValueError(f"log rate must be > 0 Hz, got {log_rate_hz}")
    rate = 1.0 / dt_s
    return max(1, round(rate / min(log_rate_hz or rate, rate)))


def fly(
    mission: Mission,
    controller: str,
    config: Any = None,
    log_rate_hz: float | None = None,
    seed: int | None = None,
    speed: float | None = None,
    sinks: Sequence[Sink] = (),
    on_tick: TickHook | None = None,
    progress: Callable[[float], None] | None = None,
    csv_path: Path | None = None,
    keep_rows: bool = True,
    sensors: SensorModel | None = None,
    parquet_path: Path | None = None,
    plot_points: int | None = None,
    bank_model: bool = False,
    write_behind: bool = False,
    ulog_path: Path | None = None,
) -> FlightResult:
    """Fly ``mission`` with ``controller`` to its end (or divergence) and return the result.

    config: 'default' / 'paper-exact' (default: the mission's) or the controller's own
        configuration record.
    log_rate_hz: rows per simulated second (default and maximum: the control rate).
    speed: None = as fast as possible, else paced to ``speed`` × the wall clock.
    sinks: receive begin / log_tick / log_event / end (see :mod:`autopilot.output.sinks.base`).
    on_tick: called with the flight after every tick (the MAVLink bridge hooks in here).
    csv_path: stream the logged rows to this CSV file, a block at a time
        (:class:`~autopilot.output.rowlog.CsvBlockWriter`).
    keep_rows: also keep them in ``FlightResult.rows``; with False (and a CSV) a
        flight of any length runs in constant memory — the summary comes from
        :class:`~autopilot.flight.metrics.OnlineMetrics`, fed at every tick.
    sensors: a sensor model in place of the mission's.
    parquet_path: also (or instead) write them to this Parquet file (needs pyarrow).
    ulog_path: also (or instead) write them, the controller's parameters with their units,
        the mission's navigation items, fence and rally points and the events to this ULog
        file (:class:`~autopilot.output.ulog.ULogWriter`).
    plot_points: keep about this many of the logged rows (evenly strided) in
        ``FlightResult.plot_rows`` for the figures, whatever the flight's length.
    bank_model: the paper's schemes model the bank in f and G (``Flight.bank_model``).
    write_behind: the CSV is formatted and written on a thread while the flight goes on
        (the compiled formatter and a burst both release the GIL): for a process with a
        core to spare; on a busy machine it only adds the thread's cost.
    """
    fl = Flight(mission, controller, config, seed, sensors=sensors)
    if bank_model:
        fl.bank_model = True
    every = log_every_for(log_rate_hz, fl.dt_s)
    n_ticks = round(mission.duration_s / fl.dt_s)
    meta = {"mission": mission.name, "config": fl.spec.config_label(fl.config),
            "drag": mission.drag, "prop_area": mission.prop_area, "dt_s": fl.dt_s}
    for s in sinks:
        s.begin(controller, meta)
        if mission.nav and hasattr(s, "log_navigation"):  # the Rerun sink's 3-D view
            s.log_navigation(*_nav_geometry(mission, fl.sim.state.h_m))
    first = clean_row(fl.row())
    rows: list[tuple[float, ...]] = []
    writers: list[Any] = [ListWriter(rows)] if keep_rows else []
    plot = None
    if plot_points is not None:
        n_rows = n_ticks // every + 2  # the first row, and a last one off the stride
        plot = PlotRows(max(1, -(-n_rows // max(1, plot_points))))
        writers.append(plot)
    files: list[CsvBlockWriter | ParquetBlockWriter | ULogWriter] = []
    ulog = None
    t_wall0 = time.perf_counter()
    try:
        if csv_path is not None:
            files.append(CsvBlockWriter(Path(csv_path), fl.schema, background=write_behind))
        if parquet_path is not None:
            files.append(ParquetBlockWriter(Path(parquet_path), fl.schema))
        if ulog_path is not None:
            values = fl.spec.param_values(fl.config)
            ulog = flight_ulog(Path(ulog_path), fl,
                               {"mission": mission.name, "controller": controller,
                                "config": str(meta["config"]), "drag": mission.drag},
                               [(p, values[p.name]) for p in fl.spec.parameters],
                               autopilot.__version__)
            files.append(ulog)
        writers.extend(files)
        for w in writers:
            w.write(first)
        for s in sinks:
            s.log_tick(fl.schema.as_dict(first))
        outcome = run(fl, n_ticks, every, writers, sinks, on_tick, speed, progress)
        if ulog is not None:
            ulog.log_events(fl.events)
    finally:
        try:
            for f in files:
                f.close()
        finally:
            for s in sinks:
                s.end()
    wall = time.perf_counter() - t_wall0
    return FlightResult(
        controller=controller,
        config=fl.spec.config_label(fl.config),
        schema=fl.schema,
        rows=rows,
        events=fl.events,
        outcome=outcome,
        sim_time_s=fl.t_s,
        wall_time_s=wall,
        dt_s=fl.dt_s,
        saturated_s=fl.saturated_ticks * fl.dt_s,
        longest_saturation_s=fl.longest_sat_ticks * fl.dt_s,
        guard_s=fl.guard_ticks * fl.dt_s,
        metrics=fl.metrics,
        csv_path=csv_path,
        plot_rows=plot.array(len(fl.schema)) if plot is not None else None,
        parquet_path=parquet_path,
        ulog_path=ulog_path,
        navigator=fl.navigator if mission.nav else None,
        nav_score=fl.nav_score if mission.nav else None,
    )


def _nav_geometry(mission: Mission, h0_m: float) -> tuple[
        list[tuple[int, float, float, float, float, str]],
        list[tuple[float, float, float, float]]]:
    """The mission's points and loiter circles with altitudes (an item without one: the
    altitude held before it, from the start altitude ``h0_m``)."""
    from autopilot.mission.geometry import nav_geometry

    pts, circles = nav_geometry(mission)
    alt, h = {}, h0_m
    for i, it in enumerate(mission.nav):
        h = it.alt_msl_m if it.alt_msl_m is not None else h
        alt[i] = h
    return ([(s, n, e, alt[s], r, k) for s, n, e, r, k in pts],
            [(n, e, alt[s], r) for (n, e, r), s in zip(
                circles, [s for s, *_x, k in pts if k != "waypoint"], strict=True)])


__all__ = ["CsvWriter", "ExitStatus", "Flight", "FlightResult", "ListWriter", "fly",
           "log_every_for"]
