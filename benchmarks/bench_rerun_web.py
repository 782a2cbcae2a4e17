"""What serving a flight to browsers (``--rerun-web``) costs it, against saving it (``--rrd``).

    python benchmarks/bench_rerun_web.py [--repeats 3] [--duration S] [--sink-only]

The paper mission flown with ccntsm-hsmo by ``autopilot.output.runner.fly`` three ways,
interleaved, ``--repeats`` times each (bench_flight.py's ``fly_timed``: CSV rows at
100 Hz, per-tick time inside the loop, the bare step sampled in the same flight):

* ``plain``: no Rerun sink;
* ``rrd``: ``RerunSink("save", <temp>.rrd)`` at 50 Hz, as ``flywing fly --rrd``;
* ``web``: ``RerunSink("serve", "127.0.0.1:0")`` at 50 Hz, as ``flywing fly --rerun-web``:
  the gRPC server in this process (its threads' CPU counts in ``tick_cpu_us``), the web
  viewer's HTTP server in a child process, no browser connected (a browser on the same
  two cores would take CPU from the flight for drawing, not for serving).  The server
  start (both listeners up) is ``setup_wall_s``, outside the loop.

``sink_only`` takes the flight out: the rows of one flight (``--duration`` of the mission
at 1 kHz, recorded once) are fed to ``RerunSink("save")`` and to ``RerunSink("serve")``
directly (begin, every row, end, close; interleaved, ``--repeats`` times each), and each
is timed as this process's CPU over all its threads, split into the calling thread's and
the other threads' (Rerun's batcher, encoder, file writer or gRPC server: read from
``/proc/self/task``), per row handed in.  No JSBSim step in between, so the sinks' own
costs are compared without the plant's noise.

The figures asked for: ``web_vs_rrd`` = the web flight's whole-run wall time (and CPU
per tick) ÷ the rrd flight's, and each ÷ plain; the least disturbed repeat (lowest CPU
per tick) of each is used, with every repeat listed.  Nothing is asserted.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from _common import CONTROLLER, PAPER_MISSION, emit, load_average, now_ns, say, temp_dir
from bench_flight import best, fly_rrd, fly_timed

from autopilot.core.signals import clean_row
from autopilot.mission.mission import Mission, load_mission
from autopilot.model.params import params_for
from autopilot.output.sinks.rerun_sink import RerunSink
from autopilot.world.plant import FlywingPlant


def fly_web(mission: Mission, bare: FlywingPlant) -> dict[str, Any]:
    """One flight served to browsers at 50 Hz (``flywing fly --rerun-web 127.0.0.1:0``)."""
    w0, _ = now_ns()
    sink = RerunSink("serve", "127.0.0.1:0", decimate_hz=50.0)
    setup_s = (now_ns()[0] - w0) / 1e9
    _, fig = fly_timed(mission, bare, sinks=[sink])  # closes the sink (both servers)
    fig["setup_wall_s"] = round(setup_s, 4)
    fig["total_wall_s"] = round(fig["total_wall_s"] + setup_s, 3)
    return fig


def _thread_cpu_s() -> dict[int, float]:
    """CPU time (user + system, s) of each thread of this process (Linux)."""
    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    for task in Path("/proc/self/task").iterdir():
        with contextlib.suppress(OSError):
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
            out[int(task.name)] = (int(fields[11]) + int(fields[12])) / tick
    return out


def sink_only(mission: Mission, repeats: int) -> dict[str, Any]:
    """The save and serve sinks fed a flight's rows directly (see the module's docstring)."""
    from autopilot.flight.loop import Flight, run
    from autopilot.output.runner import ListWriter

    fl = Flight(mission, CONTROLLER)
    rows: list[tuple[float, ...]] = []
    run(fl, round(mission.duration_s / fl.dt_s), 1, [ListWriter(rows)])
    dicts = [fl.schema.as_dict(clean_row(r)) for r in rows]
    meta = {"mission": mission.name, "dt_s": fl.dt_s}
    me = threading.get_native_id()
    res: dict[str, dict[str, list[float]]] = {
        m: {"cpu_us": [], "caller_us": [], "others_us": []} for m in ("save", "serve")}
    with temp_dir("bench-web-sink") as d:
        for i in range(repeats):
            for mode in ("save", "serve"):
                say(f"bench_rerun_web: sink only, repeat {i + 1}/{repeats}: {mode}")
                target = str(Path(d) / f"s{i}.rrd") if mode == "save" else "127.0.0.1:0"
                sink = RerunSink(mode, target, decimate_hz=50.0)  # type: ignore[arg-type]
                t0, c0 = _thread_cpu_s(), time.process_time()
                sink.begin(CONTROLLER, meta)
                for row in dicts:
                    sink.log_tick(row)
                sink.end()
                sink.close()
                c1, t1 = time.process_time(), _thread_cpu_s()
                # threads that ended before t1 are in process_time only: "others" = rest
                caller = t1.get(me, 0.0) - t0.get(me, 0.0)
                n = len(dicts)
                res[mode]["cpu_us"].append((c1 - c0) / n * 1e6)
                res[mode]["caller_us"].append(caller / n * 1e6)
                res[mode]["others_us"].append(((c1 - c0) - caller) / n * 1e6)
    out: dict[str, Any] = {"rows": len(dicts)}
    for mode, r in res.items():
        best_i = min(range(repeats), key=lambda k: r["cpu_us"][k])
        out[mode] = {k: round(v[best_i], 3) for k, v in r.items()}
        out[mode]["cpu_us_all"] = [round(v, 3) for v in r["cpu_us"]]
    out["serve_vs_save_cpu"] = round(out["serve"]["cpu_us"] / out["save"]["cpu_us"], 3)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="flights per variant (default 3)")
    ap.add_argument("--duration", type=float, default=None,
                    help="fly only the first S seconds of the mission (default: all 65 s)")
    ap.add_argument("--sink-only", action="store_true",
                    help="only the sinks fed a flight's rows, no flights timed")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats must be ≥ 1")
    load0 = load_average()
    mission = load_mission(PAPER_MISSION)
    if args.duration is not None:
        if not 2.0 <= args.duration <= mission.duration_s:
            ap.error(f"--duration must be in [2, {mission.duration_s}] s")
        mission = replace(mission, duration_s=args.duration)
    params = params_for(mission.drag)  # type: ignore[arg-type]
    bare = FlywingPlant(params, dt_s=mission.dt_s)
    import rerun  # noqa: F401 - outside the flights' timing, as in bench_flight

    if args.sink_only:
        emit("bench_rerun_web", "RerunSink save vs serve fed one flight's rows directly "
             "(CPU per row handed in, all threads)", sink_only(mission, args.repeats), load0,
             "python benchmarks/bench_rerun_web.py" + "".join(f" {a}" for a in sys.argv[1:]))
        return

    runs: dict[str, list[dict[str, Any]]] = {"plain": [], "rrd": [], "web": []}
    with temp_dir("bench-web") as d:
        fly_timed(replace(mission, duration_s=min(mission.duration_s, 3.0)), bare)  # warm-up
        for i in range(args.repeats):  # interleaved, so that load changes hit every variant
            say(f"bench_rerun_web: repeat {i + 1}/{args.repeats}: plain")
            runs["plain"].append(fly_timed(mission, bare)[1])
            say(f"bench_rerun_web: repeat {i + 1}/{args.repeats}: rrd")
            runs["rrd"].append(fly_rrd(mission, bare, d, i))
            say(f"bench_rerun_web: repeat {i + 1}/{args.repeats}: web")
            runs["web"].append(fly_web(mission, bare))
    v = {k: best(r) for k, r in runs.items()}
    plain, rrd, web = v["plain"], v["rrd"], v["web"]

    def ratio(a: dict[str, Any], b: dict[str, Any]) -> dict[str, float]:
        return {"total_wall": round(a["total_wall_s"] / b["total_wall_s"], 3),
                "tick_cpu": round(a["tick_cpu_us"] / b["tick_cpu_us"], 3)}

    def paired(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for m, key in (("total_wall", "total_wall_s"), ("tick_cpu", "tick_cpu_us")):
            r = sorted(x[key] / y[key] for x, y in zip(a, b, strict=True))
            out[m] = {"median": round(statistics.median(r), 3), "all": [round(x, 3) for x in r]}
        return out

    figures: dict[str, Any] = {
        "mission": str(PAPER_MISSION.relative_to(PAPER_MISSION.parent.parent)),
        "controller": CONTROLLER,
        "duration_s": mission.duration_s,
        **v,
        "rrd_vs_plain": ratio(rrd, plain),
        "web_vs_plain": ratio(web, plain),
        "web_vs_rrd": ratio(web, rrd),
        # rrd and web fly back to back in each repeat: the ratio of each pair, so that a
        # load change between repeats does not decide which variant's best repeat wins.
        "web_vs_rrd_paired": paired(runs["web"], runs["rrd"]),
        "goal": "web_vs_plain no larger than rrd_vs_plain (issue #18), i.e. web_vs_rrd ≤ 1",
        # Per measure: CPU per tick is the one other work on the machine disturbs least.
        "goal_met": {m: ratio(web, rrd)[m] <= 1.0 for m in ("tick_cpu", "total_wall")},
        "sink_only": sink_only(mission, args.repeats),
    }
    emit(
        "bench_rerun_web",
        "missions/paper.toml flown with ccntsm-hsmo (rows at 100 Hz to a CSV) plain, with "
        "--rrd (RerunSink save, 50 Hz) and with --rerun-web (RerunSink serve on 127.0.0.1, "
        "50 Hz, no browser connected), interleaved; the least disturbed repeat of each. "
        "*_vs_* = whole-run wall time (fly + close) and CPU per tick, one ÷ the other; "
        "web_vs_rrd_paired: the same ratio for each repeat's back-to-back pair, sorted.",
        figures,
        load0,
        "python benchmarks/bench_rerun_web.py" + "".join(f" {a}" for a in sys.argv[1:]),
    )


if __name__ == "__main__":
    main()
