"""Print what the Rerun sink costs per tick, batched (the sink) against one log call per entity.

    python benchmarks/rerun_cost.py [--seconds 60] [--tick-hz 1000] [--decimate-hz 50]

Synthetic ticks carry every key of the runner's rows (the schema of a ``ccntsm-hsmo``
flight, :mod:`autopilot.core.signals`);
two controllers are flown into ``.rrd`` files in a temporary directory.  As in a
mission, the second flies the same commands, wind and faults, which the sink logs
once (under ``/truth``); a last line gives the cost when they differ (each
controller then logs its own copy).  Figures are wall-clock µs on this machine,
the best of ``--repeat`` runs (they vary with load); nothing is asserted.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np

from autopilot import controllers
from autopilot.core.signals import flight_schema
from autopilot.output.sinks.rerun_sink import (
    SERIES,
    TIMELINE,
    RerunSink,
    quaternion_enu_from_frd,
    series_path,
)

COLUMNS = flight_schema(controllers.get("ccntsm-hsmo").signals).names
SHARED_KEYS = frozenset(s.key for s in SERIES if s.shared)


def synthetic_row(t_s: float) -> dict[str, float]:
    """Every row key, as smooth functions of time (values are irrelevant to the cost)."""
    row = {key: math.sin(0.1 * i + t_s) for i, key in enumerate(COLUMNS)}
    row.update(t_s=t_s, h_m=15.0 + 0.5 * t_s, x_n_m=25.0 * t_s, y_e_m=0.0, saturated=0.0, guard=0.0)
    return row


def with_other_shared(rows: list[dict[str, float]]) -> list[dict[str, float]]:
    """The same rows with every shared key (commands, wind, faults) changed."""
    return [{k: v + 1.0 if k in SHARED_KEYS else v for k, v in row.items()} for row in rows]


def run_sink(path: Path, rows: list[dict[str, float]], decimate_hz: float | None,
             chunk_rows: int, rows_b: list[dict[str, float]] | None = None) -> tuple[float, int]:
    """Wall time (s) to fly two controllers through a RerunSink, and rows logged.

    Controller a flies ``rows``, b flies ``rows_b`` (default: the same).
    """
    start = time.perf_counter()
    sink = RerunSink("save", path, decimate_hz=decimate_hz, chunk_rows=chunk_rows)
    for controller, flown in (("a", rows), ("b", rows if rows_b is None else rows_b)):
        sink.begin(controller, {})
        for row in flown:
            sink.log_tick(row)
        sink.end()
    logged = sink.logged_rows("a") + sink.logged_rows("b")
    sink.close()
    return time.perf_counter() - start, logged


def run_per_row(path: Path, rows: list[dict[str, float]]) -> float:
    """Wall time (s) to log the same entities with one ``log`` call per entity and row."""
    import rerun as rr

    start = time.perf_counter()
    rec = rr.RecordingStream("flywing-bench", recording_id=uuid.uuid4())
    rec.set_log_tick_enabled(False)
    rec.set_log_time_enabled(False)
    rec.save(path)
    for controller in ("a", "b"):
        last = None
        for row in rows:
            rec.set_time(TIMELINE, duration=row["t_s"])
            for key, value in row.items():
                if key != "t_s":
                    rec.log(series_path(controller, key, shared=False), rr.Scalars(value))
            pos = np.array([row["y_e_m"], row["x_n_m"], row["h_m"]])
            quat = quaternion_enu_from_frd(row["phi_rad"], row["theta_rad"], row["psi_rad"])[0]
            rec.log(f"/{controller}/world/aircraft",
                    rr.Transform3D(translation=pos, quaternion=quat))
            rec.log(f"/{controller}/world/trail",
                    rr.LineStrips3D([[pos if last is None else last, pos]]))
            ghost = np.array([pos[0], pos[1], row["h_ref_m"]])
            rec.log(f"/{controller}/world/h_ref",
                    rr.Ellipsoids3D(centers=[ghost], half_sizes=[[1.0, 1.0, 1.0]]))
            rec.log(f"/{controller}/world/h_error", rr.LineStrips3D([[pos, ghost]]))
            wind = [row["wind_e_mps"], row["wind_n_mps"], -row["wind_d_mps"]]
            rec.log(f"/{controller}/world/wind", rr.Arrows3D(origins=[pos], vectors=[wind]))
            last = pos
    rec.flush()
    rec.disconnect()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0,
                        help="simulated seconds per controller")
    parser.add_argument("--tick-hz", type=float, default=1000.0, help="rate of log_tick calls (Hz)")
    parser.add_argument("--decimate-hz", type=float, default=50.0, help="sink decimation (Hz)")
    parser.add_argument("--repeat", type=int, default=3,
                        help="runs of each sink measurement; the best is printed")
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")
    import rerun  # noqa: F401  (imported before timing: the sink imports it on first use)

    n_ticks = int(args.seconds * args.tick_hz) + 1
    ticks = [synthetic_row(i / args.tick_hz) for i in range(n_ticks)]
    n_dec = int(args.seconds * args.decimate_hz) + 1
    decimated = [synthetic_row(i / args.decimate_hz) for i in range(n_dec)]
    print(f"{len(COLUMNS)} keys per row, 2 controllers × {args.seconds:g} s simulated")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)

        def best(name: str, rows: list[dict[str, float]], decimate_hz: float | None,
                 chunk_rows: int, rows_b: list[dict[str, float]] | None = None
                 ) -> tuple[float, int]:
            runs = [run_sink(d / name, rows, decimate_hz, chunk_rows, rows_b)
                    for _ in range(args.repeat)]
            return min(runs)

        run_sink(d / "warm-up.rrd", ticks[: n_ticks // 10], args.decimate_hz, 500)
        wall, logged = best("sink.rrd", ticks, args.decimate_hz, 500)
        print(f"RerunSink, {args.tick_hz:g} Hz ticks decimated to {args.decimate_hz:g} Hz, "
              f"chunks of 500: {1e6 * wall / (2 * n_ticks):7.1f} µs per tick "
              f"({1e6 * wall / logged:.0f} µs per logged row, {logged} rows)")
        for chunk in (50, 500):
            wall, logged = best(f"c{chunk}.rrd", decimated, None, chunk)
            print(f"RerunSink, every row logged, chunks of {chunk:3d}:      "
                  f"{1e6 * wall / logged:7.1f} µs per logged row")
        wall, logged = best("differ.rrd", ticks, args.decimate_hz, 500, with_other_shared(ticks))
        print(f"RerunSink, as the first line, b's commands/truths differ:  "
              f"{1e6 * wall / (2 * n_ticks):7.1f} µs per tick "
              f"({1e6 * wall / logged:.0f} µs per logged row)")
        wall = run_per_row(d / "per_row.rrd", decimated)
        print(f"one rr.log per entity and row (baseline):        "
              f"{1e6 * wall / (2 * n_dec):7.1f} µs per logged row")
        sizes = {p.name: p.stat().st_size for p in d.glob("*.rrd")}
        print("file sizes (kB): "
              + ", ".join(f"{k} {v / 1e3:.0f}" for k, v in sorted(sizes.items())))


if __name__ == "__main__":
    main()
