"""Peak resident memory of a paper-mission flight, by log rate and mission length.

    python benchmarks/bench_memory.py [--all] [--tracemalloc]

Each case runs in its own Python process (so that peaks do not mix): it
imports the flight stack, builds one Flight and flies it 10 ticks (JSBSim's
model and libraries and the compiled kernel loaded), drops it, reads its
resident set size as the baseline, flies
missions/paper.toml (or a copy with a longer ``duration_s``) with ccntsm-hsmo
through ``autopilot.output.runner.fly`` and reads the peak RSS
(``resource.getrusage(RUSAGE_SELF).ru_maxrss``).  ``growth_mb`` = peak −
baseline; ``rows_mb`` is the memory of the rows that ``fly`` keeps in
``FlightResult.rows`` (tuples and float objects, counted with
``sys.getsizeof``).  Cases: 65 s at the full control rate (1 kHz, the
default) and at 100 Hz, 130 s at 100 Hz; ``--all`` adds 130 s at 1 kHz
(another ~20 s).  ``--tracemalloc`` adds tracemalloc's
peak of Python allocations (slower: tracing costs about as much as the flight).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
from pathlib import Path
from typing import Any

from _common import CONTROLLER, PAPER_MISSION, emit, load_average, paper_variant, say, temp_dir

_PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_mb() -> float:
    """Current resident set size (MB) from /proc/self/statm."""
    with open("/proc/self/statm", encoding="ascii") as f:
        return int(f.read().split()[1]) * _PAGE / 2**20


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (MB; ru_maxrss is in KiB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def rows_bytes(rows: list[tuple[float, ...]]) -> int:
    """Bytes held by the list, its tuples and their (distinct) float objects."""
    seen: set[int] = set()
    total = sys.getsizeof(rows)
    for r in rows:
        total += sys.getsizeof(r)
        for v in r:
            if id(v) not in seen:
                seen.add(id(v))
                total += sys.getsizeof(v)
    return total


def child(mission_path: str, log_rate_hz: float | None, trace: bool, streamed: bool
          ) -> dict[str, Any]:
    """One case, in this (fresh) process: rows kept in memory, or streamed as ``flywing fly``
    does (CSV written during the flight, summary from the online metrics)."""
    import tempfile
    import tracemalloc

    from autopilot.mission.mission import load_mission
    from autopilot.output.report import summarise
    from autopilot.output.runner import Flight, fly

    mission = load_mission(mission_path)
    warm = Flight(mission, CONTROLLER)  # loads JSBSim's model and libraries …
    for _ in range(10):
        warm.step()  # … and the compiled kernel (numba loads it at the first tick, ~40 MB)
    del warm
    base = rss_mb()
    if trace:
        tracemalloc.start()
    if streamed:
        with tempfile.TemporaryDirectory() as tmp:
            r = fly(mission, CONTROLLER, log_rate_hz=log_rate_hz,
                    csv_path=Path(tmp) / "timeseries.csv", keep_rows=False)
            summarise(mission, r)
    else:
        r = fly(mission, CONTROLLER, log_rate_hz=log_rate_hz)
    out: dict[str, Any] = {"streamed": streamed}
    if trace:
        out["tracemalloc_peak_mb"] = round(tracemalloc.get_traced_memory()[1] / 2**20, 2)
        tracemalloc.stop()
    peak = peak_rss_mb()
    out.update({
        "duration_s": mission.duration_s,
        "log_rate_hz": log_rate_hz if log_rate_hz is not None else round(1.0 / mission.dt_s),
        "rows": len(r.rows),
        "diverged": r.diverged,
        "baseline_rss_mb": round(base, 1),
        "peak_rss_mb": round(peak, 1),
        "growth_mb": round(peak - base, 1),
        "rows_mb": round(rows_bytes(r.rows) / 2**20, 1),
        "bytes_per_row": round(rows_bytes(r.rows) / max(1, len(r.rows))),
    })
    return out


def run_case(mission: Path, log_rate_hz: float | None, trace: bool, streamed: bool
             ) -> dict[str, Any]:
    """Run one case in a fresh interpreter and return its figures."""
    cmd = [sys.executable, __file__, "--child", str(mission)]
    if streamed:
        cmd.append("--streamed")
    if log_rate_hz is not None:
        cmd += ["--log-rate", str(log_rate_hz)]
    if trace:
        cmd.append("--tracemalloc")
    done = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=600)
    if done.returncode != 0:
        raise RuntimeError(f"case {cmd[2:]} failed:\n{done.stderr}")
    result: dict[str, Any] = json.loads(done.stdout)
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracemalloc", action="store_true", help="also trace Python allocations")
    ap.add_argument("--all", action="store_true", help="add the 130 s case at 1 kHz")
    ap.add_argument("--child", metavar="MISSION", help=argparse.SUPPRESS)
    ap.add_argument("--log-rate", type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--streamed", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.log_rate, args.tracemalloc, args.streamed)))
        return
    load0 = load_average()
    cases: dict[str, Any] = {}
    with temp_dir("bench-memory") as d:
        long = paper_variant(130.0, d)
        todo: list[tuple[str, Path, float | None, bool]] = [
            ("65s_log_1kHz", PAPER_MISSION, None, False),
            ("65s_log_100Hz", PAPER_MISSION, 100.0, False),
            ("130s_log_100Hz", long, 100.0, False),
            ("65s_log_1kHz_streamed", PAPER_MISSION, None, True),
            ("130s_log_1kHz_streamed", long, None, True),
            ("65s_log_100Hz_streamed", PAPER_MISSION, 100.0, True),
            ("130s_log_100Hz_streamed", long, 100.0, True),
        ]
        if args.all:
            todo.append(("130s_log_1kHz", long, None, False))
        for label, path, rate, streamed in todo:
            say(f"bench_memory: {label}")
            cases[label] = run_case(path, rate, args.tracemalloc, streamed)
    g = {k: v["growth_mb"] for k, v in cases.items()}
    per_100s = {
        "log_100Hz": round((g["130s_log_100Hz"] - g["65s_log_100Hz"]) / 0.65, 1),
        "log_1kHz_streamed": round(
            (g["130s_log_1kHz_streamed"] - g["65s_log_1kHz_streamed"]) / 0.65, 1),
        "log_100Hz_streamed": round(
            (g["130s_log_100Hz_streamed"] - g["65s_log_100Hz_streamed"]) / 0.65, 1),
    }
    if "130s_log_1kHz" in g:
        per_100s["log_1kHz"] = round((g["130s_log_1kHz"] - g["65s_log_1kHz"]) / 0.65, 1)
    figures: dict[str, Any] = {
        **cases,
        "growth_mb_per_100_simulated_s": per_100s,
        # more than 1 MB per 100 simulated seconds (the measurement's resolution is ~0.1 MB)
        "grows_with_mission_length": {k: v > 1.0 for k, v in per_100s.items()},
    }
    emit(
        "bench_memory",
        "peak RSS (ru_maxrss) of one fly() of missions/paper.toml with ccntsm-hsmo, each case "
        "in a fresh process; growth_mb = peak − RSS after imports and one Flight built and "
        "flown 10 ticks; "
        "rows_mb = memory of FlightResult.rows (sys.getsizeof of list, tuples, floats); "
        "65 s and 130 s (a copy with duration_s = 130), rows at 1 kHz (the default, every "
        "tick) and at 100 Hz (log_rate_hz=100). growth_mb_per_100_simulated_s from the "
        "65 s and 130 s cases at the same rate.",
        figures,
        load0,
        "python benchmarks/bench_memory.py",
    )


if __name__ == "__main__":
    main()
