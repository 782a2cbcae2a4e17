"""``flywing`` command line: fly scripted missions headless, or serve a vehicle over MAVLink."""

from __future__ import annotations

import argparse
import errno
import functools
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import autopilot
from autopilot.core.paths import dir_problem, file_problem

#: Rows per simulated second in timeseries.csv unless --log-rate / --every-tick say otherwise.
#: 100 Hz samples the loop's fastest designed dynamics (the ESO's 20 rad/s poles, the
#: throttle lag, the 15 rad/s elevator rates at the profile's corners) ≥ 30 times per time
#: constant, and is a tenth of the file: the paper mission is 3.3 MB a scheme instead of 33.
DEFAULT_LOG_RATE_HZ = 100.0


class _Lazy:
    """Choices read only when argparse asks (to check a value or print ``fly --help``):
    the controller registry loads the compiled control code and the mission module the
    envelope and parameter tables, which ``flywing --help`` does not need."""

    def __init__(self, names: Callable[[], Sequence[str]]) -> None:
        self._load = names

    def _names(self) -> Sequence[str]:
        return self._load()

    def __contains__(self, name: object) -> bool:
        return name in self._names()

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())


def _controller_names() -> tuple[str, ...]:
    from autopilot import controllers

    return controllers.names()


def _config_names() -> tuple[str, ...]:
    from autopilot.mission.mission import CONFIGS

    return tuple(CONFIGS)


def _registered_on_import(names: Sequence[str]) -> bool:
    """Whether a fresh process knows every one of ``names`` after importing the registry:
    the controllers built by code of the package itself (the paper's, any built-in)."""
    from autopilot import controllers

    return all(controllers.get(n).build.__module__.startswith("autopilot.") for n in names)


def _speed(args: argparse.Namespace) -> float | None:
    if args.realtime:
        return 1.0
    if args.speed is not None:
        if not (math.isfinite(args.speed) and args.speed > 0):
            raise ValueError(f"--speed must be > 0, got {args.speed}")
        return float(args.speed)
    return None


def _lat_lon(text: str) -> tuple[float, float]:
    """Two numbers "A,B" (argparse type: --home LAT,LON and --offset-line BEARING,DIST)."""
    parts = text.split(",")
    try:
        a, b = (float(x) for x in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"two numbers separated by a comma, got {text!r}"
                                         ) from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise argparse.ArgumentTypeError(f"two finite numbers, got {text!r}")
    return a, b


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


#: What a file system says when it cannot take what is written (full, quota, read-only, …).
WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO, errno.EROFS,
                          errno.EACCES, errno.EPERM})


def write_failure(exc: OSError, out: Path | None) -> str | None:
    """The lines that say a write failed and what was saved, or None when ``exc`` is not a
    failed write of a named file."""
    if exc.filename is None or exc.errno not in WRITE_ERRNOS:
        return None
    lines = [f"flywing: cannot write {exc.filename}: {exc.strerror or exc}"]
    if out is not None and Path(out).is_dir():
        kept = sorted(str(p.relative_to(out)) for p in Path(out).rglob("*") if p.is_file()
                      and str(p) != str(exc.filename))
        lines.append(f"flywing: saved in {out}: {', '.join(kept) if kept else 'nothing'}; "
                     f"{Path(exc.filename).name} ends at its last whole block of rows, and "
                     "no summary.json or report was written")
    return "\n".join(lines)


def cmd_fly(args: argparse.Namespace) -> int:
    """Fly a mission with one or all controllers and write the results; a file system that
    refuses a write mid-flight (full, read-only) ends it with what was saved (exit 74)."""
    try:
        return _fly(args)
    except OSError as exc:
        said = write_failure(exc, getattr(args, "resolved_out", None))
        if said is None:
            raise
        print(said, file=sys.stderr)
        return 74  # EX_IOERR


def _fly(args: argparse.Namespace) -> int:
    from autopilot.mission.mission import MissionError, load_mission, with_nav_file

    try:
        mission = load_mission(args.mission)
        if args.nav is not None:
            mission = with_nav_file(mission, args.nav)
    except MissionError as exc:
        print(f"flywing: {exc}", file=sys.stderr)
        return 2
    for warning in mission.warnings:
        print(f"flywing: warning: {warning}", file=sys.stderr)
    if args.controller == "all":
        from autopilot import controllers

        flown: Sequence[str] = controllers.names()
    elif args.controller:
        flown = [args.controller]
    else:
        flown = mission.controllers
    out = args.out or Path("runs") / f"{mission.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    args.resolved_out = Path(out)
    # Every argument is checked before anything is flown or written.
    if args.seed is not None and args.seed < 0:
        return _usage(f"--seed must be an integer ≥ 0, got {args.seed}")
    if args.log_rate is not None and not (math.isfinite(args.log_rate) and args.log_rate > 0):
        return _usage(f"--log-rate must be > 0 Hz, got {args.log_rate}")
    if args.jobs is not None and args.jobs < 1:
        return _usage(f"--jobs must be an integer ≥ 1, got {args.jobs}")
    log_rate = None if args.every_tick else (args.log_rate or DEFAULT_LOG_RATE_HZ)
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
    if args.format == "parquet":
        import importlib.util

        if importlib.util.find_spec("pyarrow") is None:
            return _usage("--format parquet needs pyarrow: pip install 'flywing[parquet]'")
    problem = dir_problem("--out", Path(out)) or (
        file_problem("--rrd", args.rrd) if args.rrd else None)
    if problem:
        return _usage(problem)
    from autopilot.output.sinks.factory import (  # (imports the registry)
        announce,
        check_linger,
        linger,
        viewer_sinks,
    )

    try:
        check_linger(args.rerun_web_linger, args.rerun_web)
        sinks = viewer_sinks(args.rerun, args.rerun_connect, args.rrd, args.rerun_rate,
                             web=args.rerun_web)
    except ValueError as exc:  # --rerun-rate, --rerun-web, --rerun-web-linger
        return _usage(str(exc))
    announce(sinks)
    # Sinks and the MAVLink bridge live in this process (one recording, one socket): with
    # them, or paced, the schemes fly here one after another.
    in_process = bool(sinks or args.mavlink or speed is not None)
    from autopilot.output.batch import FlightJob, default_jobs, fly_job, run_batch, usable_cores
    from autopilot.output.progress import ProgressLine
    from autopilot.output.report import MAX_PLOT_POINTS, write_run

    # A controller registered at run time (not by importing autopilot.controllers) is not
    # in a worker's registry: such flights stay in this process too.
    in_process = in_process or not _registered_on_import(flown)
    jobs = 1 if in_process else (args.jobs or default_jobs(len(flown)))
    if in_process and args.jobs not in (None, 1):
        print("flywing: note: --rerun/--rrd/--mavlink/--realtime/--speed fly the schemes "
              "one after another in this process (--jobs ignored)", file=sys.stderr)
    plot_points = None if args.no_plots else MAX_PLOT_POINTS
    # with a core to spare, the CSV is formatted on a thread while the flight goes on
    behind = jobs < usable_cores()
    items = []
    for c in flown:
        try:
            (Path(out) / c).mkdir(parents=True, exist_ok=True)
        except OSError as exc:  # nothing flown yet: nothing lost
            return _usage(f"--out {out}: cannot create {Path(out) / c}: "
                          f"{exc.strerror or exc}")
        data = Path(out) / c / f"timeseries.{'ulg' if args.format == 'ulog' else args.format}"
        items.append(FlightJob(mission, c, args.config, log_rate, args.seed,
                               csv_path=data if args.format == "csv" else None,
                               parquet_path=data if args.format == "parquet" else None,
                               plot_points=plot_points, write_behind=behind,
                               ulog_path=data if args.format == "ulog" else None))
    line = ProgressLine(mission.name if len(flown) > 1 else f"{mission.name} / {flown[0]}",
                        [mission.duration_s] * len(flown))

    def report(i: int, r: Any) -> None:
        line.close()
        status = (f"DIVERGED at {r.divergence_time_s:.3f} s ({r.divergence_cause})"
                  if r.diverged else "completed")
        print(f"{r.controller:12s} {r.config:11s} {status}; {r.sim_time_s:.1f} s simulated "
              f"in {r.wall_time_s:.1f} s ({r.sim_time_s / max(r.wall_time_s, 1e-9):.0f}x)",
              flush=True)

    bridge = None
    try:
        if in_process:
            from autopilot.output.runner import fly

            if args.mavlink:
                from autopilot.app.serve import TelemetryStreamer

                bridge = TelemetryStreamer(args.mavlink)
            results = []
            for i, job in enumerate(items):
                r = fly(mission, job.controller, config=job.config,
                        log_rate_hz=job.log_rate_hz, seed=job.seed, speed=speed,
                        sinks=sinks, on_tick=bridge,
                        progress=functools.partial(line.update, i),
                        csv_path=job.csv_path, parquet_path=job.parquet_path,
                        plot_points=job.plot_points, keep_rows=False,
                        write_behind=job.write_behind, ulog_path=job.ulog_path)
                line.update(i, 1.0)
                report(i, r)
                results.append(r)
        else:
            if not args.no_plots and jobs > 1:  # this process waits meanwhile: import now
                from autopilot.output.report import preload_plotting

                threading.Thread(target=preload_plotting, name="flywing-preload-plots",
                                 daemon=True).start()
            results = run_batch(fly_job, items, jobs=jobs, progress=line.update, done=report,
                                order=_longest_first(flown))
        line.close()
        run = write_run(Path(out), mission, results, plots=not args.no_plots, jobs=jobs)
        print()
        print((Path(out) / "comparison.md").read_text(encoding="utf-8"))
        print(f"results in {out}", flush=True)
        linger(sinks, args.rerun_web_linger)  # --rerun-web: the whole flight, to scrub
    finally:
        line.close()
        for s in sinks:
            s.close()
        if bridge is not None:
            bridge.close()
    failed = [c for c, s in run["controllers"].items() if not s["passed"]]
    if failed and args.check:
        print(f"expectations failed for: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


def _longest_first(controllers: Sequence[str]) -> list[int]:
    """The flights' indices, those whose tick is not compiled whole first."""
    from autopilot import controllers as registry

    return sorted(range(len(controllers)),
                  key=lambda i: registry.get(controllers[i]).compiled_tick)


def _usage(message: str) -> int:
    """Report a user error in one line; the exit status of every usage error (2)."""
    print(f"flywing: {message}", file=sys.stderr)
    return 2


def cmd_campaign(args: argparse.Namespace) -> int:
    """Fly a Monte-Carlo campaign on Dask and write runs.parquet, summary.json, report.md."""
    from autopilot.output.campaign.cli import campaign

    return campaign(args)


def cmd_serve(args: argparse.Namespace) -> int:
    """Fly until stopped, holding ground-station setpoints, serving MAVLink."""
    if args.count not in (None, 1) or args.fleet is not None:
        from autopilot.app.fleet import serve_fleet

        return serve_fleet(args)
    if args.port_step is not None or args.offset_line is not None:
        return _usage("--port-step and --offset-line are for many vehicles: give --count N "
                      "or --fleet FILE")
    from autopilot.app.serve import serve

    return serve(args)


def cmd_kernel(args: argparse.Namespace) -> int:
    """Build the control kernel ahead of time now, or say which kernel a flight would use.

    The builder (:mod:`autopilot.aot.native`) is the layer above the applications: run as its
    own process, which is also what a build needs (numba's JIT, nothing of this process)."""
    import subprocess

    return subprocess.run([sys.executable, "-m", "autopilot.aot.native", args.action],
                          check=False).returncode


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``flywing``."""
    ap = argparse.ArgumentParser(prog="flywing", description=__doc__)
    ap.add_argument("--version", action="version", version=f"flywing {autopilot.__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    f = sub.add_parser("fly", help="fly a scripted mission headless")
    f.add_argument("mission", type=Path)
    f.add_argument("--controller", choices=_Lazy(lambda: (*_controller_names(), "all")),
                   metavar="NAME",
                   help="a registered controller, or 'all' of them: %(choices)s "
                        "(default: the mission's)")
    # (a metavar: argparse would otherwise read lazy choices when the argument is added)
    f.add_argument("--config", choices=_Lazy(_config_names), metavar="NAME",
                   help="%(choices)s: 'default' (flywing, safe) or 'paper-exact' "
                        "(default: the mission's)")
    f.add_argument("--nav", type=Path, metavar="FILE",
                   help="fly the waypoints of a QGroundControl .plan or 'QGC WPL 110' file "
                        "(MAVProxy's wp save) instead of the mission's [[nav]] items")
    f.add_argument("--out", type=Path, help="output folder (default: a new one under runs/)")
    rate = f.add_mutually_exclusive_group()
    rate.add_argument("--log-rate", type=float, metavar="HZ",
                      help=f"logged rows per simulated second (default {DEFAULT_LOG_RATE_HZ:g}; "
                           "at most the control rate)")
    rate.add_argument("--every-tick", action="store_true",
                      help="log a row every control tick (1 kHz: ~10× the file)")
    f.add_argument("--format", choices=("csv", "parquet", "ulog"), default="csv",
                   help="timeseries file: csv (default), parquet (needs pyarrow) or ulog (PX4's "
                        "log format, with the parameters and events: timeseries.ulg)")
    f.add_argument("--jobs", type=int, metavar="N",
                   help="worker processes for several controllers (default: one a core; "
                        "1: one after another in this process)")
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

    c = sub.add_parser("campaign", help="fly a Monte-Carlo campaign of dispersed missions on "
                                        "Dask (every core, or a cluster)")
    c.add_argument("campaign", type=Path, help="a campaign file (missions/campaigns/*.toml)")
    c.add_argument("--runs", type=int, metavar="N", help="samples (default: the file's)")
    where = c.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N",
                       help="worker processes of a local Dask cluster (default: one a core)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786")
    c.add_argument("--out", type=Path, help="output folder (default: a new one under runs/)")
    c.add_argument("--resume", action="store_true",
                   help="fly only the runs missing from --out (the same campaign and seed)")
    c.add_argument("--seed", type=int, help="campaign seed (default: the file's)")
    c.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    c.add_argument("--rows", type=float, metavar="HZ",
                   help="also log each run's rows at HZ to DIR/rows/*.parquet (default: none, "
                        "online metrics only; on a cluster DIR must be shared)")
    c.add_argument("--replay-worst", action="store_true",
                   help="fly the worst runs of the finished campaign in --out again, in this "
                        "process, into one recording (--rerun-web, --rrd, …); each is checked "
                        "against its recorded result")
    _add_viewer_args(c)
    c.set_defaults(func=cmd_campaign)

    s = sub.add_parser("serve", help="fly until stopped, commanded over MAVLink")
    s.add_argument("mission", type=Path, nargs="?", help="start state, wind and faults")
    s.add_argument("--mavlink", action="append", metavar="URL",
                   help="MAVLink endpoint (repeatable; default udpout:127.0.0.1:14550)")
    s.add_argument("--controller", choices=_Lazy(_controller_names), metavar="NAME",
                   help="a registered controller: %(choices)s (default ccntsm-hsmo)")
    s.add_argument("--config", choices=_Lazy(_config_names), metavar="NAME",
                   help="%(choices)s (default: the mission's)")
    s.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="pace to X times the wall clock (default 1)")
    s.add_argument("--tlog", type=Path, help="MAVLink log file (default: runs/serve-*.tlog)")
    s.add_argument("--log", type=Path, metavar="FILE",
                   help="also write the flight as a PX4 ULog file (.ulg: rows at 50 Hz, the "
                        "parameters, the events), flushed every 0.5 s of wall clock")
    s.add_argument("--signing-key", metavar="FILE", type=Path,
                   help="MAVLink 2 signing key file (or the FLYWING_MAVLINK_KEY variable)")
    s.add_argument("--duration", type=float, metavar="S", help="stop after S simulated seconds")
    s.add_argument("--follow-mission", action="store_true",
                   help="fly the mission's own altitude/airspeed profile until a ground station "
                        "sends a setpoint (default: hold the start state)")
    s.add_argument("--sysid", type=int, metavar="N",
                   help="MAVLink system id, 1-255 (default 1; ArduPilot's SYSID_THISMAV)")
    s.add_argument("--seed", type=int, metavar="N",
                   help="seed of sensor noise and turbulence (default: the mission's)")
    s.add_argument("--home", type=_lat_lon, metavar="LAT,LON",
                   help="home, the start point, in degrees (default: the mission's, else "
                        "47,8)")
    fleet = s.add_argument_group(
        "many vehicles", "N vehicles, one process each: system ids SYSID … SYSID+N-1, every "
        "--mavlink port shifted by PORT_STEP per vehicle, homes on a line, seeds seed+i, "
        "logs in a folder per vehicle (docs/fleet.md)")
    fleet.add_argument("--count", type=int, metavar="N",
                       help="fly N vehicles (default 1, or the fleet file's)")
    fleet.add_argument("--fleet", type=Path, metavar="FILE",
                       help="a fleet file: per-vehicle missions, controllers, homes, seeds, "
                            "endpoints (docs/fleet.md)")
    fleet.add_argument("--port-step", type=int, metavar="P",
                       help="port offset between vehicles (default 10, as ArduPilot's "
                            "instances; 0: all share the ground station's port)")
    fleet.add_argument("--offset-line", type=_lat_lon, metavar="BEARING,DIST",
                       help="vehicle i's home is i*DIST m from the first's along BEARING deg "
                            "(default 90,50: 50 m apart, eastward)")
    s.add_argument("--rerun-fleet-view", metavar="JSON", help=argparse.SUPPRESS)  # by --count
    s.add_argument("--fs-timeout", type=float, metavar="S",
                   help="link-loss failsafe: RTL after S seconds of wall clock without a "
                        "ground-station heartbeat, at any --speed (default 5, as ArduPlane's "
                        "FS_LONG_TIMEOUT; 0 off); also the FS_LONG_TIMEOUT parameter")
    _add_viewer_args(s)
    s.set_defaults(func=cmd_serve)
    k = sub.add_parser("kernel", help="the control kernel compiled ahead of time (a cache: "
                                      "built once in the background after a flight)")
    k.add_argument("action", choices=("build", "status", "clean"),
                   help="build: compile it now (≈1 min); status: which kernel a flight would "
                        "use, and why (JSON); clean: remove the modules of other sources or "
                        "versions")
    k.set_defaults(func=cmd_kernel)
    from autopilot.app.trim import add_parser as add_trim

    add_trim(sub)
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
