"""The flights users fly, each against the bare JSBSim step measured in the same run (issue 26's
table): the paper mission with the paper's law and with TECS, calm_steps (a shaped
schedule), square_wind (navigation), paper_sensors (realistic sensors, servos, the
estimator), noise (a [noise] table) and the ten-minute survey (long/survey.toml: all of
those but the table), one controller each, in this process, one after another.

    python benchmarks/bench_missions.py [--repeats 2] [--duration S]

For each flight: a warm-up flight of 2 s (compiles what the JIT compiles, opens JSBSim),
then ``--repeats`` timed flights of the mission (``--duration`` caps its length; default
the whole mission), each between two bare-step samples (``bare_plant_rate``: 10 chunks of
1 s of ``plant.advance``, the paper's initial state).  ``x_bare`` = the flight's CPU time per
tick ÷ the median of the bare samples taken around it; ``x_realtime`` = simulated ÷ wall
time.  Rows are not written (``keep_rows=False``, no files): the figure is the tick.  The share of
its first 10 s flown in bursts is reported (``Flight.burst_ticks``), with the reason
``Flight.burst_reason()`` gives for the first tick after 1 s that Python flies.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace

from _common import REPO_ROOT, bare_plant_rate, emit, load_average, say

from autopilot.flight.loop import Flight, run
from autopilot.mission.mission import Mission, load_mission
from autopilot.model.params import params_for
from autopilot.output.runner import fly

FLIGHTS = (
    ("paper.toml", "ccntsm-hsmo"),
    ("paper.toml", "tecs"),
    ("calm_steps.toml", "ccntsm-hsmo"),
    ("square_wind.toml", "ccntsm-hsmo"),
    ("paper_sensors.toml", "ccntsm-hsmo"),
    ("noise.toml", "ccntsm-hsmo"),
    ("long/survey.toml", "ccntsm-hsmo"),
)


def _bursts(ms: Mission, controller: str, duration_s: float = 10.0) -> tuple[float, str]:
    """(share of the ticks of the mission's first ``duration_s`` flown in bursts, the reason
    for the first tick left to Python after its first second)."""
    fl = Flight(ms, controller)
    n = round(min(duration_s, ms.duration_s) / ms.dt_s)
    run(fl, round(1.0 / ms.dt_s))
    why = ""
    while fl.k < n and not why:
        why = fl.burst_reason()
        if why:
            break
        fl.step_burst(1)
    run(fl, n)
    return fl.burst_ticks / n, why


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--duration", type=float, default=None, help="cap each mission (s)")
    args = ap.parse_args()
    load0 = load_average()
    params = params_for("printed")
    figures = {}
    for fname, controller in FLIGHTS:
        ms = load_mission(REPO_ROOT / "missions" / fname)
        if args.duration is not None:
            ms = replace(ms, duration_s=min(ms.duration_s, args.duration))
        fly(replace(ms, duration_s=2.0), controller, keep_rows=False)  # warm-up
        share, why = _bursts(ms, controller)
        runs = []
        for _ in range(args.repeats):
            b0 = bare_plant_rate(params, ms.dt_s, chunks=10)["step_us"]["cpu_median_us"]
            c0, w0 = time.process_time(), time.perf_counter()
            r = fly(ms, controller, keep_rows=False)
            cpu, wall = time.process_time() - c0, time.perf_counter() - w0
            b1 = bare_plant_rate(params, ms.dt_s, chunks=10)["step_us"]["cpu_median_us"]
            ticks = round(r.sim_time_s / ms.dt_s)
            bare = statistics.median([b0, b1])
            runs.append({"tick_cpu_us": round(cpu / ticks * 1e6, 2), "bare_step_us": bare,
                         "x_bare": round(cpu / ticks * 1e6 / bare, 2),
                         "x_realtime": round(r.sim_time_s / wall, 1)})
        best = min(runs, key=lambda x: x["x_bare"])
        key = f"{fname.removesuffix('.toml')} / {controller}"
        figures[key] = {"share_in_bursts": round(share, 4), "why_not": why, "best": best,
                        "runs": runs}
        say(f"{key:34s} ×bare {best['x_bare']:5.2f}  ×RT {best['x_realtime']:6.1f}  "
            f"{share:6.1%} of ticks in bursts{'' if not why else '; else: ' + why}")
    emit("bench_missions", "the flights of issue 26's table: CPU per tick ÷ the bare JSBSim "
         "step measured around each flight", figures, load0,
         "python benchmarks/bench_missions.py")


if __name__ == "__main__":
    main()
