"""Missions per minute when N missions fly at once in a process pool, N = 1, 2, 4.

    python benchmarks/bench_scale.py [--missions 8] [--duration 10]

The mission is missions/paper.toml shortened to ``--duration`` simulated
seconds (a temporary copy, so that this stays quick), flown with ccntsm-hsmo
by ``autopilot.output.runner.fly`` exactly as ``flywing fly`` would (rows at the
control rate).  For each N a pool of N worker processes is started, every
worker flies one untimed warm-up mission (imports, JSBSim's model load), then
``--missions`` missions are handed out one at a time and the wall time until
the last one lands is taken.  missions_per_min = missions ÷ that wall time ×
60; speedup = missions_per_min ÷ missions_per_min at N = 1;
efficiency = speedup ÷ min(N, cores).  ``cpu_s_per_mission_mean`` is the CPU
time one mission takes inside its worker: if it stays flat as N grows, the
work itself scales and any shortfall in speed-up is cores that were not free.
On this machine other people share the cores; the load average is reported
before and after.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import time
from typing import Any

from _common import CONTROLLER, emit, load_average, machine, paper_variant, say, temp_dir


def _warm() -> None:
    """Pool initializer: import the flight stack once per worker."""
    import autopilot.output.runner  # noqa: F401


def fly_one(path: str) -> dict[str, Any]:
    """Fly the mission at ``path`` once; return its times and the worker's pid."""
    from autopilot.mission.mission import load_mission
    from autopilot.output.runner import fly

    c0 = time.process_time()
    r = fly(load_mission(path), CONTROLLER)
    return {"sim_time_s": r.sim_time_s, "loop_wall_s": r.wall_time_s, "diverged": r.diverged,
            "cpu_s": time.process_time() - c0, "pid": os.getpid()}


def run_pool(n_workers: int, path: str, missions: int) -> dict[str, Any]:
    """Fly ``missions`` missions on ``n_workers`` processes; figures of the timed batch."""
    ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    with ctx.Pool(n_workers, initializer=_warm) as pool:
        pool.map(fly_one, [path] * n_workers, chunksize=1)  # warm-up, untimed
        t0 = time.perf_counter()
        results = pool.map(fly_one, [path] * missions, chunksize=1)
        wall = time.perf_counter() - t0
    sim = sum(r["sim_time_s"] for r in results)
    loop = [r["loop_wall_s"] for r in results]
    return {
        "workers": n_workers,
        "missions": missions,
        "wall_s": round(wall, 3),
        "missions_per_min": round(missions / wall * 60.0, 2),
        "simulated_s_per_wall_s": round(sim / wall, 2),
        "per_mission_x_realtime_mean": round(sum(r["sim_time_s"] / w for r, w in
                                                 zip(results, loop, strict=True)) / missions, 2),
        "cpu_s_per_mission_mean": round(sum(r["cpu_s"] for r in results) / missions, 3),
        "workers_used": len({r["pid"] for r in results}),
        "diverged": sum(1 for r in results if r["diverged"]),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--missions", type=int, default=8,
                    help="missions flown per pool size (default 8)")
    ap.add_argument("--duration", type=float, default=10.0,
                    help="simulated seconds per mission (default 10)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2, 4],
                    help="pool sizes (default 1 2 4)")
    args = ap.parse_args()
    if args.missions < 1 or not 2.0 <= args.duration <= 65.0 or min(args.workers) < 1:
        ap.error("need --missions ≥ 1, --duration in [2, 65] s and --workers ≥ 1")
    load0 = load_average()
    cores = machine()["nproc"]
    rows: dict[str, Any] = {}
    with temp_dir("bench-scale") as d:
        path = str(paper_variant(args.duration, d))
        for n in args.workers:
            say(f"bench_scale: {args.missions} missions on {n} worker(s)")
            rows[f"N={n}"] = run_pool(n, path, args.missions)
    base = rows[f"N={args.workers[0]}"]["missions_per_min"]
    for n in args.workers:
        row = rows[f"N={n}"]
        row["speedup_vs_first"] = round(row["missions_per_min"] / base, 2)
        row["efficiency"] = round(row["speedup_vs_first"] / min(n, cores), 2)
    emit(
        "bench_scale",
        f"missions per minute flying {args.missions} copies of missions/paper.toml shortened "
        f"to {args.duration:g} s (ccntsm-hsmo, autopilot.output.runner.fly, rows at the "
        "control rate) "
        "on a process pool of N workers after one untimed warm-up mission per worker; "
        f"speedup_vs_first = missions_per_min ÷ that of N={args.workers[0]}, efficiency = "
        "speedup ÷ min(N, cores); cpu_s_per_mission_mean = CPU time of one fly() in its "
        "worker.",
        {"duration_s": args.duration, "cores": cores, **rows},
        load0,
        "python benchmarks/bench_scale.py",
    )


if __name__ == "__main__":
    main()
