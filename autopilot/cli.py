"""``flywing`` command line: fly scripted missions headless, or serve a vehicle over MAVLink."""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import autopilot
from autopilot import controllers
from autopilot.mission import CONFIGS, MissionError, load_mission
from autopilot.paths import dir_problem, file_problem
from autopilot.sinks.factory import announce, check_linger, linger, viewer_sinks


def _speed(args: argparse.Namespace) -> float | None:
    if args.realtime:
        return 1.0
    if args.speed is not None:
        if not (math.isfinite(args.speed) and args.speed > 0):
            raise ValueError(f"--speed must be > 0, got {args.speed}")
        return float(args.speed)
    return None


def _progress_printer(label: str) -> Callable[[float], None] | None:
    if not sys.stderr.isatty():
        return None
    t0 = time.perf_counter()

    def show(frac: float) -> None:
        if time.perf_counter() - t0 > 0.5:
            print(f"\r{label}: {100 * frac:5.1f} %", end="", file=sys.stderr, flush=True)

    return show


def _add_viewer_args(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--rerun", action="store_true", help="spawn a Rerun viewer and stream live")
    g.add_argument("--rerun-connect", metavar="URL", help="stream to a running Rerun viewer")
    g.add_argument("--rrd", metavar="PATH", type=Path, help="save a Rerun recording (headless)")
    g.add_argument("--rerun-web", metavar="[ADDR:]PORT", nargs="?", const="",
                   help="serve the recording to browsers: Rerun's web viewer on PORT (default "
                        "9090) and its gRPC server on PORT+1, on 127.0.0.1 unless ADDR is given "
                        "(0.0.0.0: every interface); prints the page to open")
    p.add_argument("--rerun-web-linger", metavar="S", type=float,
                   help="after the flight, keep serving it for S seconds (default: until Ctrl-C)")
    p.add_argument("--rerun-rate", metavar="HZ", type=float, default=50.0,
                   help="Rerun logging rate in simulated Hz (default 50)")


def cmd_fly(args: argparse.Namespace) -> int:
    """Fly a mission with one or all controllers and write the results."""
    from autopilot.report import write_run
    from autopilot.runner import fly

    try:
        mission = load_mission(args.mission)
    except MissionError as exc:
        print(f"flywing: {exc}", file=sys.stderr)
        return 2
    for warning in mission.warnings:
        print(f"flywing: warning: {warning}", file=sys.stderr)
    if args.controller == "all":
        flown: Sequence[str] = controllers.names()
    elif args.controller:
        flown = [args.controller]
    else:
        flown = mission.controllers
    out = args.out or Path("runs") / f"{mission.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    # Every argument is checked before anything is flown or written.
    if args.seed is not None and args.seed < 0:
        return _usage(f"--seed must be an integer ≥ 0, got {args.seed}")
    if args.log_rate is not None and not (math.isfinite(args.log_rate) and args.log_rate > 0):
        return _usage(f"--log-rate must be > 0 Hz, got {args.log_rate}")
    try:
        speed = _speed(args)
    except ValueError as exc:
        return _usage(str(exc))
    if args.mavlink:
        from mavlink_bridge import EndpointSpec

        for url in args.mavlink:
            try:
                EndpointSpec.parse(url)
            except ValueError as exc:
                return _usage(str(exc))
    problem = dir_problem("--out", Path(out)) or (
        file_problem("--rrd", args.rrd) if args.rrd else None)
    if problem:
        return _usage(problem)
    try:
        check_linger(args.rerun_web_linger, args.rerun_web)
        sinks = viewer_sinks(args.rerun, args.rerun_connect, args.rrd, args.rerun_rate,
                             web=args.rerun_web)
    except ValueError as exc:  # --rerun-rate, --rerun-web, --rerun-web-linger
        return _usage(str(exc))
    announce(sinks)
    bridge_hook = None
    bridge = None
    if args.mavlink:
        from autopilot.serve import TelemetryStreamer

        bridge = TelemetryStreamer(args.mavlink)
        bridge_hook = bridge.on_tick
    results = []
    try:
        for c in flown:
            progress = _progress_printer(f"{mission.name} / {c}")
            (Path(out) / c).mkdir(parents=True, exist_ok=True)
            r = fly(mission, c, config=args.config, log_rate_hz=args.log_rate, seed=args.seed,
                    speed=speed, sinks=sinks, on_tick=bridge_hook, progress=progress,
                    csv_path=Path(out) / c / "timeseries.csv", keep_rows=False)
            if progress is not None:
                print("", file=sys.stderr)
            results.append(r)
            status = (f"DIVERGED at {r.divergence_time_s:.3f} s ({r.divergence_cause})"
                      if r.diverged else "completed")
            print(f"{c:12s} {r.config:11s} {status}; {r.sim_time_s:.1f} s simulated in "
                  f"{r.wall_time_s:.1f} s ({r.sim_time_s / max(r.wall_time_s, 1e-9):.0f}x)")
        run = write_run(Path(out), mission, results, plots=not args.no_plots)
        print()
        print((Path(out) / "comparison.md").read_text(encoding="utf-8"))
        print(f"results in {out}", flush=True)
        linger(sinks, args.rerun_web_linger)  # --rerun-web: the whole flight, to scrub
    finally:
        for s in sinks:
            s.close()
        if bridge is not None:
            bridge.close()
    failed = [c for c, s in run["controllers"].items() if not s["passed"]]
    if failed and args.check:
        print(f"expectations failed for: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


def _usage(message: str) -> int:
    """Report a user error in one line; the exit status of every usage error (2)."""
    print(f"flywing: {message}", file=sys.stderr)
    return 2


def cmd_serve(args: argparse.Namespace) -> int:
    """Fly until stopped, holding ground-station setpoints, serving MAVLink."""
    from autopilot.serve import serve

    return serve(args)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``flywing``."""
    ap = argparse.ArgumentParser(prog="flywing", description=__doc__)
    ap.add_argument("--version", action="version", version=f"flywing {autopilot.__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    f = sub.add_parser("fly", help="fly a scripted mission headless")
    f.add_argument("mission", type=Path)
    f.add_argument("--controller", choices=[*controllers.names(), "all"],
                   help="controller to fly, or 'all' registered (default: the mission's)")
    f.add_argument("--config", choices=CONFIGS,
                   help="'default' (flywing, safe) or 'paper-exact' (default: the mission's)")
    f.add_argument("--out", type=Path, help="output folder (default: a new one under runs/)")
    f.add_argument("--log-rate", type=float, metavar="HZ",
                   help="logged rows per simulated second (default: control rate)")
    f.add_argument("--seed", type=int, help="noise seed (default: the mission's)")
    pace = f.add_mutually_exclusive_group()
    pace.add_argument("--realtime", action="store_true", help="pace to the wall clock")
    pace.add_argument("--speed", type=float, metavar="X", help="pace to X times the wall clock")
    f.add_argument("--mavlink", action="append", metavar="URL",
                   help="also stream MAVLink telemetry to URL (repeatable)")
    f.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    f.add_argument("--check", action="store_true",
                   help="exit 1 if any [expect] criterion fails")
    _add_viewer_args(f)
    f.set_defaults(func=cmd_fly)

    s = sub.add_parser("serve", help="fly until stopped, commanded over MAVLink")
    s.add_argument("mission", type=Path, nargs="?", help="start state, wind and faults")
    s.add_argument("--mavlink", action="append", metavar="URL",
                   help="MAVLink endpoint (repeatable; default udpout:127.0.0.1:14550)")
    s.add_argument("--controller", choices=controllers.names(), default="ccntsm-hsmo")
    s.add_argument("--config", choices=CONFIGS)
    s.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="pace to X times the wall clock (default 1)")
    s.add_argument("--tlog", type=Path, help="MAVLink log file (default: runs/serve-*.tlog)")
    s.add_argument("--signing-key", metavar="FILE", type=Path,
                   help="MAVLink 2 signing key file (or the FLYWING_MAVLINK_KEY variable)")
    s.add_argument("--duration", type=float, metavar="S", help="stop after S simulated seconds")
    s.add_argument("--follow-mission", action="store_true",
                   help="fly the mission's own altitude/airspeed profile until a ground station "
                        "sends a setpoint (default: hold the start state)")
    _add_viewer_args(s)
    s.set_defaults(func=cmd_serve)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``flywing`` console command."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("flywing: interrupted (files written so far are closed)", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `flywing fly … | head`: not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception:
        import traceback

        traceback.print_exc()
        print(f"flywing {autopilot.__version__}: this is a bug in flywing, not in what you gave "
              "it; please report it with the lines above at the project's issue tracker",
              file=sys.stderr)
        return 70


if __name__ == "__main__":
    sys.exit(main())
