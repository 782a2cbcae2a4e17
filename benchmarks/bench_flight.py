"""The paper mission flown end to end with ccntsm-hsmo: real-time factor and overhead on JSBSim.

    python benchmarks/bench_flight.py [--repeats 2] [--duration S] [--log-rate 100] [--profile 25]

Variants, each a full ``autopilot.output.runner.fly`` of missions/paper.toml
(plant + observers + law + reference + lateral hold), rows streamed to a
temporary CSV at ``--log-rate`` (default 100 Hz, the CLI's default since issue 16;
logging's own cost per row is in bench_rows.py):

* ``plain``: nothing else;
* ``telemetry``: ``autopilot.app.serve.TelemetryStreamer`` hooked in as ``on_tick``,
  streaming MAVLink to a loopback endpoint where another process counts the
  datagrams (reported ``"unavailable"`` with the reason while that module
  cannot be imported: no figure is made up);
* ``rrd``: a ``RerunSink("save", <temp>.rrd)`` at the CLI's default 50 Hz, as
  ``flywing fly --rrd`` (rerun itself is imported before any timing);
* ``telemetry_rows_at_control_rate``: telemetry, with a CSV row every tick
  (``flywing fly --mavlink URL --every-tick``).

The variants are flown interleaved, ``--repeats`` times each, and the least
disturbed repeat (lowest CPU time per tick) is reported with all repeats' figures.

Per-tick time is taken inside the loop (from the 1000th tick to the last
whole thousand, through ``fly``'s progress callback), so Flight construction
and the sinks' final flush are not in it; ``total_wall_s`` around the whole
call (for rrd including ``close()``) is reported too.  The bare JSBSim step
(``plant.advance``, see bench_plant.py) is sampled inside the same flight: at
every progress call a second plant flies 200 bare steps (that time is taken
out of the flight's figures).  This host's speed changes by up to 1.6×
within minutes (other virtual machines), so a bare figure from another
moment would not do; ``overhead_vs_bare`` = tick time ÷ the median
interleaved bare step, from CPU time and from wall time.  Bare figures before
and after all flights are reported too.

``--profile N`` also flies one plain flight under cProfile and prints the top
N functions by own time to stderr (and into the JSON object).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from _common import (
    CONTROLLER,
    PAPER_MISSION,
    LoopbackReceiver,
    bare_plant_rate,
    emit,
    load_average,
    now_ns,
    say,
    telemetry_streamer,
    temp_dir,
)

from autopilot.core.messages import Command
from autopilot.mission.mission import Mission, load_mission
from autopilot.model.params import params_for
from autopilot.output.runner import FlightResult, fly
from autopilot.output.sinks.rerun_sink import RerunSink
from autopilot.world.plant import FlywingPlant, InitialState
from autopilot.world.sim import initial_state


class _LoopClock:
    """fly()'s progress callback (every 1000 ticks): clocks there, and a bare step sample.

    At each call a separate bare plant flies ``BARE_STEPS`` steps with
    ``advance`` (reset to the initial state every ``BARE_RESET_EVERY`` calls, so
    it stays airborne): a bare-step sample taken at the same time as the
    flight's ticks, so that a change of the host's speed during the run moves
    both alike.  The time spent inside the callback is left out of the tick
    figures and of the flight's totals.
    """

    BARE_STEPS = 200
    BARE_RESET_EVERY = 4

    def __init__(self, bare: FlywingPlant, ic: InitialState) -> None:
        self.bare, self.ic = bare, ic
        self.hold = Command(elevator_rad=0.0, throttle=ic.throttle_pos)
        self.marks: list[tuple[float, int, int]] = []  # (fraction, wall, CPU) on entry
        self.inside = [0, 0]  # wall, CPU ns spent in this callback, all calls
        self.bare_wall_us: list[float] = []
        self.bare_cpu_us: list[float] = []

    def __call__(self, frac: float) -> None:
        w_in, c_in = now_ns()
        self.marks.append((frac, w_in - self.inside[0], c_in - self.inside[1]))
        if len(self.marks) % self.BARE_RESET_EVERY == 1:
            self.bare.reset(self.ic)
            self.bare.set_command(self.hold)
        w0, c0 = now_ns()
        self.bare.advance(self.BARE_STEPS)
        w1, c1 = now_ns()
        self.bare_wall_us.append((w1 - w0) / 1e3 / self.BARE_STEPS)
        self.bare_cpu_us.append((c1 - c0) / 1e3 / self.BARE_STEPS)
        w_out, c_out = now_ns()
        self.inside[0] += w_out - w_in
        self.inside[1] += c_out - c_in

    def per_tick_us(self, mission: Mission) -> tuple[float, float, int]:
        """(wall µs, CPU µs) per tick between the first and last mark, and the ticks timed."""
        if len(self.marks) < 2:
            raise RuntimeError("flight too short to time: needs ≥ 2000 ticks")
        (f0, w0, c0), (f1, w1, c1) = self.marks[0], self.marks[-1]
        ticks = round((f1 - f0) * mission.duration_s / mission.dt_s)
        return (w1 - w0) / 1e3 / ticks, (c1 - c0) / 1e3 / ticks, ticks


#: Rows per simulated second written to the CSV (set from --log-rate in main).
LOG_RATE_HZ: list[float | None] = [100.0]


def fly_timed(mission: Mission, bare: FlywingPlant, sinks: list[Any] | None = None,
              on_tick: Any = None, log_rate_hz: float | None = -1.0
              ) -> tuple[FlightResult, dict[str, Any]]:
    """Fly once and return the result and its timing figures (with the interleaved bare step).

    Rows are streamed to a temporary CSV, as ``flywing fly --log-rate R`` does
    (R = ``log_rate_hz``; None = every tick, -1 = the --log-rate option).
    """
    rate = LOG_RATE_HZ[0] if log_rate_hz == -1.0 else log_rate_hz
    clock = _LoopClock(bare, initial_state(mission.initial))
    tmp = temp_dir("bench-csv")
    w0, c0 = now_ns()
    with tmp as d:
        result = fly(mission, CONTROLLER, sinks=sinks or (), on_tick=on_tick, progress=clock,
                     log_rate_hz=rate, csv_path=Path(d) / "timeseries.csv", keep_rows=False)
    for s in sinks or ():
        s.close()
    w1, c1 = now_ns()
    w1 -= clock.inside[0]
    c1 -= clock.inside[1]
    wall_us, cpu_us, ticks = clock.per_tick_us(mission)
    bare_wall = statistics.median(clock.bare_wall_us)
    bare_cpu = statistics.median(clock.bare_cpu_us)
    fig = {
        "tick_us": round(wall_us, 3),
        "tick_cpu_us": round(cpu_us, 3),
        "ticks_timed": ticks,
        "x_realtime": round(mission.dt_s * 1e6 / wall_us, 2),
        "x_realtime_cpu": round(mission.dt_s * 1e6 / cpu_us, 2),
        "bare_step_interleaved_us": round(bare_wall, 3),
        "bare_step_interleaved_cpu_us": round(bare_cpu, 3),
        "bare_samples": len(clock.bare_cpu_us),
        "overhead_vs_bare": round(cpu_us / bare_cpu, 2),
        "overhead_vs_bare_wall": round(wall_us / bare_wall, 2),
        "loop_wall_s": round(result.wall_time_s - clock.inside[0] / 1e9, 3),
        "total_wall_s": round((w1 - w0) / 1e9, 3),
        "total_cpu_s": round((c1 - c0) / 1e9, 3),
        "sim_time_s": result.sim_time_s,
        "diverged": result.diverged,
        "log_rate_hz": rate if rate is not None else round(1.0 / mission.dt_s),
    }
    return result, fig


def best(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The least disturbed repeat (lowest CPU time per tick), with every repeat's figure."""
    out = dict(min(runs, key=lambda r: r["tick_cpu_us"]))
    if len(runs) > 1:
        out["tick_cpu_us_all"] = [r["tick_cpu_us"] for r in runs]
        out["x_realtime_all"] = [r["x_realtime"] for r in runs]
        out["overhead_vs_bare_all"] = [r["overhead_vs_bare"] for r in runs]
    return out


def fly_telemetry(mission: Mission, bare: FlywingPlant, cls: Any,
                  log_rate_hz: float | None = -1.0) -> dict[str, Any]:
    """One flight with a TelemetryStreamer streaming to a loopback receiver process."""
    rx = LoopbackReceiver()
    w0, _ = now_ns()
    try:
        streamer = cls([rx.url])
    except Exception as exc:  # an API other than TelemetryStreamer([urls])
        rx.stop()
        return {"telemetry": "unavailable",
                "reason": f"TelemetryStreamer([{rx.url!r}]) failed: {exc!r}"}
    try:
        setup_s = (now_ns()[0] - w0) / 1e9
        _, fig = fly_timed(mission, bare, on_tick=streamer, log_rate_hz=log_rate_hz)
        fig["setup_wall_s"] = round(setup_s, 4)
        fig["total_wall_s"] = round(fig["total_wall_s"] + setup_s, 3)
    finally:
        streamer.close()
        counts = rx.stop()
    fig["endpoint"] = rx.url
    fig["datagrams_received"] = counts["datagrams"]
    fig["bytes_received"] = counts["bytes"]
    return fig


def fly_rrd(mission: Mission, bare: FlywingPlant, directory: str, i: int) -> dict[str, Any]:
    """One flight with a RerunSink saving to a temporary .rrd at 50 Hz (``flywing fly --rrd``)."""
    path = Path(directory) / f"paper_{i}.rrd"
    w0, _ = now_ns()
    sink = RerunSink("save", path, decimate_hz=50.0)
    setup_s = (now_ns()[0] - w0) / 1e9
    _, fig = fly_timed(mission, bare, sinks=[sink])
    fig["setup_wall_s"] = round(setup_s, 4)
    fig["total_wall_s"] = round(fig["total_wall_s"] + setup_s, 3)
    fig["rrd_bytes"] = path.stat().st_size
    return fig


def profile(mission: Mission, top: int) -> list[dict[str, Any]]:
    """cProfile one plain flight; print the top ``top`` by own time to stderr and return them."""
    prof = cProfile.Profile()
    prof.enable()
    fly(mission, CONTROLLER, log_rate_hz=LOG_RATE_HZ[0], keep_rows=False)
    prof.disable()
    buf = io.StringIO()
    stats = pstats.Stats(prof, stream=buf).sort_stats("tottime")
    stats.print_stats(top)
    print(buf.getvalue(), file=sys.stderr)
    raw: dict[Any, Any] = stats.stats  # type: ignore[attr-defined]
    rows = []
    for (file, line, func), (_cc, nc, tt, ct, _callers) in raw.items():
        rows.append({"function": f"{Path(file).name}:{line}({func})", "calls": nc,
                     "tottime_s": round(tt, 3), "cumtime_s": round(ct, 3)})
    rows.sort(key=lambda r: r["tottime_s"], reverse=True)
    return rows[:top]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2, help="flights per variant (default 2)")
    ap.add_argument("--duration", type=float, default=None,
                    help="fly only the first S seconds of the mission (default: all 65 s)")
    ap.add_argument("--profile", type=int, default=0, metavar="N",
                    help="also profile one plain flight and list the top N by own time")
    ap.add_argument("--log-rate", type=float, default=100.0, metavar="HZ",
                    help="CSV rows per simulated second in the flights (default 100, as "
                         "`flywing fly --log-rate 100`; the telemetry flight is also flown "
                         "with rows at the control rate, the CLI's default)")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats must be ≥ 1")
    if not args.log_rate > 0.0:
        ap.error("--log-rate must be > 0")
    LOG_RATE_HZ[0] = args.log_rate
    load0 = load_average()
    mission = load_mission(PAPER_MISSION)
    if args.duration is not None:
        if not 2.0 <= args.duration <= mission.duration_s:
            ap.error(f"--duration must be in [2, {mission.duration_s}] s")
        mission = replace(mission, duration_s=args.duration)
    params = params_for(mission.drag)  # type: ignore[arg-type]
    ic = initial_state(mission.initial)

    say("bench_flight: bare JSBSim step")
    bare = FlywingPlant(params, dt_s=mission.dt_s)
    bare0 = bare_plant_rate(params, mission.dt_s, ic, plant=bare)
    w0, _ = now_ns()
    import rerun  # noqa: F401 - outside the flights' timing; `flywing fly --rrd` pays it once

    rerun_import_s = (now_ns()[0] - w0) / 1e9
    streamer_cls, why = telemetry_streamer()
    runs: dict[str, list[dict[str, Any]]] = {"plain": [], "telemetry": [], "rrd": [],
                                             "telemetry_rows_at_control_rate": []}
    unavailable: dict[str, Any] = {"telemetry": "unavailable", "reason": why}
    with temp_dir("bench-rrd") as d:
        for i in range(args.repeats):  # interleaved, so that load changes hit every variant
            say(f"bench_flight: repeat {i + 1}/{args.repeats}: plain")
            runs["plain"].append(fly_timed(mission, bare)[1])
            if streamer_cls is not None:
                say(f"bench_flight: repeat {i + 1}/{args.repeats}: telemetry")
                fig = fly_telemetry(mission, bare, streamer_cls)
                if "tick_us" not in fig:
                    unavailable, streamer_cls = fig, None
                else:
                    runs["telemetry"].append(fig)
                    say(f"bench_flight: repeat {i + 1}/{args.repeats}: telemetry, rows at the "
                        "control rate")
                    runs["telemetry_rows_at_control_rate"].append(
                        fly_telemetry(mission, bare, streamer_cls, log_rate_hz=None))
            say(f"bench_flight: repeat {i + 1}/{args.repeats}: rrd")
            runs["rrd"].append(fly_rrd(mission, bare, d, i))
    variants: dict[str, Any] = {k: best(v) for k, v in runs.items() if v}
    if streamer_cls is None:
        variants["telemetry"] = unavailable
    bare1 = bare_plant_rate(params, mission.dt_s, ic, plant=bare)
    plain = variants["plain"]
    rrd = variants["rrd"]
    figures: dict[str, Any] = {
        "mission": str(PAPER_MISSION.relative_to(PAPER_MISSION.parent.parent)),
        "controller": CONTROLLER,
        "duration_s": mission.duration_s,
        "dt_s": mission.dt_s,
        "bare_step_before_flights": bare0,
        "bare_step_after_flights": bare1,
        **variants,
        "rerun_import_s": round(rerun_import_s, 3),
        "rrd_cost_ratio": {
            "total_wall": round(rrd["total_wall_s"] / plain["total_wall_s"], 3),
            "tick_cpu": round(rrd["tick_cpu_us"] / plain["tick_cpu_us"], 3),
        },
        "goal": {"x_realtime_with_telemetry_min": 40.0, "overhead_vs_bare_max": 3.0},
    }
    tel = variants["telemetry"]
    if "tick_us" in tel:
        figures["telemetry_cost_ratio"] = round(tel["tick_cpu_us"] / plain["tick_cpu_us"], 3)
        figures["goal_met"] = {
            "x_realtime_with_telemetry": tel["x_realtime"] >= 40.0,
            "overhead_vs_bare_with_telemetry": tel["overhead_vs_bare"] <= 3.0,
        }
    if args.profile:
        say("bench_flight: profiling one plain flight")
        figures["profile_top_by_tottime"] = profile(mission, args.profile)
    emit(
        "bench_flight",
        "missions/paper.toml flown by autopilot.output.runner.fly with ccntsm-hsmo: µs per tick "
        "(wall and process CPU, inside the loop), x_realtime = simulated s per wall s "
        "(x_realtime_cpu per CPU s), overhead_vs_bare = CPU tick time ÷ CPU bare "
        "plant.advance step time sampled during the same flight (200 steps on a second plant "
        "every 1000 ticks, taken out of the flight's time), for: "
        "plain, MAVLink telemetry to a loopback endpoint, --rrd (RerunSink save, 50 Hz), "
        "each with CSV rows at log_rate_hz, and telemetry with rows at the control rate. "
        "rrd_cost_ratio.total_wall = whole fly()+close() wall with rrd ÷ without.",
        figures,
        load0,
        "python benchmarks/bench_flight.py" + (f" --profile {args.profile}" if args.profile
                                               else ""),
    )


if __name__ == "__main__":
    main()
