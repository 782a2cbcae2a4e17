"""``flywing serve --count N`` / ``--fleet FILE``: many vehicles, one ``serve`` process each.

Each vehicle is an ordinary ``flywing serve`` child process, so that a vehicle costs what
one served flight costs, a vehicle that fails leaves the others flying, and the machine's
cores share the fleet.  Vehicle i (0, 1, … N-1) gets, as ArduPilot's SITL instances do:

* system id ``SYSID + i`` (``--sysid``, default 1);
* every ``--mavlink`` endpoint with its port moved by ``i × PORT_STEP`` (``--port-step``,
  default 10: ArduPilot's instance offset; 0 puts every vehicle on the ground station's
  one port, which QGroundControl handles);
* a home ``i × DIST`` metres from the first along ``BEARING`` (``--offset-line``, default
  90,50: 50 m apart, eastward);
* the seed ``seed + i`` (the mission's, or ``--seed``);
* its own log folder, ``<folder>/vehicle<sysid>/`` (its tlog, its ``--log`` ULog, its
  ``.rrd`` part), so that its MAVLink log download offers its own logs.

A fleet file (TOML) sets anything beyond those defaults: a ``[fleet]`` table (``count``,
``sysid``, ``port_step``, ``offset_line``, and the defaults of every vehicle: ``mission``,
``controller``, ``config``, ``follow_mission``) and one ``[[vehicle]]`` table per
vehicle, in order (``mission``, ``controller``, ``config``, ``sysid``, ``home``
= [lat, lon] deg, ``seed``, ``mavlink`` = [urls], ``follow_mission``).  Paths are from
the file's folder.  What the command line gives explicitly wins over ``[fleet]``;
``[[vehicle]]`` wins over both.

One Rerun view shows every vehicle: the vehicles' processes write into one recording (one
recording id), each under ``/vehicle<sysid>/`` with its world placed at its home's offset
from the first vehicle's; this process serves the web viewer (``--rerun-web``), spawns the
viewer (``--rerun``) or connects to one (``--rerun-connect``) and sends the blueprint of the
whole fleet.  ``--rrd FILE``: each vehicle saves its part and the parts are merged into FILE
(``rerun rrd merge``) when the fleet stops.

Ctrl-C (SIGINT, or SIGTERM to this process) stops every vehicle the way Ctrl-C stops one
``serve``: each closes its tlog, ULog and recording.  docs/fleet.md has the port table.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from autopilot.app.serve import DEFAULT_CONTROLLER, DEFAULT_ENDPOINT
from autopilot.guidance.navitems import latlon_to_ne, ne_to_latlon

#: Most vehicles one command flies (each is a process of ~0.2 GB).
MAX_VEHICLES = 64
DEFAULT_PORT_STEP = 10
DEFAULT_OFFSET_LINE = (90.0, 50.0)  # bearing (deg), distance (m)
DEFAULT_HOME_DEG = (47.0, 8.0)  # the plant's default home (autopilot.world.plant)
#: How long a vehicle may take to close its files after Ctrl-C before it is killed (s).
STOP_GRACE_S = 20.0
#: The Rerun viewer's default gRPC address, where ``--rerun`` spawns it.
SPAWNED_VIEWER_URL = "rerun+http://127.0.0.1:9876/proxy"

_FLEET_KEYS = {"count", "sysid", "port_step", "offset_line", "mission", "controller", "config",
               "follow_mission"}
_VEHICLE_KEYS = {"mission", "controller", "config", "sysid", "home", "seed", "mavlink",
                 "follow_mission"}


class FleetError(ValueError):
    """A fleet that cannot be flown as asked (the message says what and why)."""


@dataclass(frozen=True, slots=True)
class VehiclePlan:
    """One vehicle of a fleet: what its ``serve`` process is given."""

    index: int
    sysid: int
    mission: Path | None
    controller: str
    config: str | None
    endpoints: tuple[str, ...]
    home_deg: tuple[float, float]  # lat, lon
    seed: int
    folder: Path  # its tlog, ULog and .rrd part
    follow_mission: bool

    @property
    def segment(self) -> str:
        """Its subtree in the fleet's Rerun recording."""
        return f"vehicle{self.sysid}"


def shift_port(url: str, by: int) -> str:
    """A MAVLink endpoint URL (``udpout|udpin|udp:HOST:PORT``) with its port moved by ``by``;
    FleetError if that leaves 1 … 65535."""
    kind, sep, rest = url.partition(":")
    host, sep2, port = rest.rpartition(":")
    if not (sep and sep2) or kind not in ("udpout", "udpin", "udp"):
        raise FleetError(f"MAVLink endpoint {url!r}: expected udpout:HOST:PORT, "
                         "udpin:HOST:PORT or udp:HOST:PORT")
    try:
        p = int(port)
    except ValueError:
        raise FleetError(f"MAVLink endpoint {url!r}: the port is not a number") from None
    if p == 0 or by == 0:
        return url
    if not 1 <= p + by <= 65535:
        raise FleetError(f"MAVLink endpoint {url!r} moved by {by} leaves the port range")
    return f"{kind}:{host}:{p + by}"


def offset_home(home_deg: tuple[float, float], bearing_deg: float, dist_m: float
                ) -> tuple[float, float]:
    """The point ``dist_m`` from ``home_deg`` (lat, lon in deg) along ``bearing_deg`` (true),
    on the tangent plane the plant's positions use."""
    lat, lon = math.radians(home_deg[0]), math.radians(home_deg[1])
    b = math.radians(bearing_deg)
    la, lo = ne_to_latlon(dist_m * math.cos(b), dist_m * math.sin(b), lat, lon)
    return math.degrees(la), math.degrees(lo)


def _given(args: argparse.Namespace, name: str) -> Any:
    return getattr(args, name, None)


def _read_fleet_file(path: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise FleetError(f"--fleet {path}: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise FleetError(f"--fleet {path}: not TOML: {exc}") from None
    unknown = set(raw) - {"fleet", "vehicle"}
    if unknown:
        raise FleetError(f"--fleet {path}: unknown tables {sorted(unknown)} (fleet, vehicle)")
    fleet = raw.get("fleet", {})
    vehicles = raw.get("vehicle", [])
    if not isinstance(fleet, dict):
        raise FleetError(f"--fleet {path}: [fleet] must be a table")
    if not isinstance(vehicles, list) or not all(isinstance(v, dict) for v in vehicles):
        raise FleetError(f"--fleet {path}: [[vehicle]] must be an array of tables")
    bad = set(fleet) - _FLEET_KEYS
    if bad:
        raise FleetError(f"--fleet {path}: [fleet] has unknown keys {sorted(bad)}; known: "
                         f"{sorted(_FLEET_KEYS)}")
    for i, v in enumerate(vehicles):
        bad = set(v) - _VEHICLE_KEYS
        if bad:
            raise FleetError(f"--fleet {path}: vehicle {i + 1} has unknown keys {sorted(bad)}; "
                             f"known: {sorted(_VEHICLE_KEYS)}")
    return fleet, vehicles


def _int(where: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise FleetError(f"{where} must be an integer in [{lo}, {hi}], got {value!r}")
    return value


def _pair(where: str, value: Any) -> tuple[float, float]:
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                       and math.isfinite(x) for x in value)):
        raise FleetError(f"{where} must be two finite numbers, got {value!r}")
    return float(value[0]), float(value[1])


def _home(where: str, value: Any) -> tuple[float, float]:
    lat, lon = _pair(where, value)
    if not (-85.0 <= lat <= 85.0 and -180.0 <= lon <= 180.0):
        raise FleetError(f"{where} must be a latitude in [-85, 85] and a longitude in "
                         f"[-180, 180] degrees, got {lat:g}, {lon:g}")
    return lat, lon


def _mission_home_seed(path: Path | None) -> tuple[tuple[float, float], int]:
    """The home (deg) and seed of a mission file (MissionError names what is wrong)."""
    if path is None:
        return DEFAULT_HOME_DEG, 0
    from autopilot.mission.mission import load_mission

    m = load_mission(path)
    ic = m.world().initial
    return (math.degrees(ic.lat_rad), math.degrees(ic.lon_rad)), m.seed


def plan_fleet(args: argparse.Namespace, stamp: str | None = None) -> list[VehiclePlan]:
    """The vehicles ``serve --count`` / ``--fleet`` flies, checked before any starts:
    FleetError (or MissionError) names what is wrong."""
    fleet: dict[str, Any] = {}
    tables: list[dict[str, Any]] = []
    base_dir = Path.cwd()
    if args.fleet is not None:
        fleet, tables = _read_fleet_file(args.fleet)
        base_dir = args.fleet.resolve().parent

    def fpath(v: Any, where: str) -> Path:
        if not isinstance(v, str) or not v:
            raise FleetError(f"{where} must be a path, got {v!r}")
        p = Path(v)
        return p if p.is_absolute() else base_dir / p

    count = _given(args, "count")
    if count is None:
        count = (_int("[fleet] count", fleet["count"], 1, MAX_VEHICLES) if "count" in fleet
                 else max(1, len(tables)))
    if not (isinstance(count, int) and 1 <= count <= MAX_VEHICLES):
        raise FleetError(f"--count must be in [1, {MAX_VEHICLES}], got {count!r}")
    if len(tables) > count:
        raise FleetError(f"the fleet file has {len(tables)} [[vehicle]] tables but the fleet "
                         f"is {count} vehicles")
    sysid0 = _given(args, "sysid")
    sysid0 = _int("--sysid", sysid0, 1, 255) if sysid0 is not None else _int(
        "[fleet] sysid", fleet.get("sysid", 1), 1, 255)
    step = _given(args, "port_step")
    step = _int("--port-step", step, 0, 1000) if step is not None else _int(
        "[fleet] port_step", fleet.get("port_step", DEFAULT_PORT_STEP), 0, 1000)
    line = _given(args, "offset_line")
    line = _pair("--offset-line", line) if line is not None else _pair(
        "[fleet] offset_line", fleet.get("offset_line", list(DEFAULT_OFFSET_LINE)))
    if not 0.0 <= line[1] <= 10_000.0:
        raise FleetError(f"the offset line's distance must be in [0, 10000] m, got {line[1]:g}")
    mission0 = args.mission if args.mission is not None else (
        fpath(fleet["mission"], "[fleet] mission") if "mission" in fleet else None)
    controller0 = args.controller or fleet.get("controller", DEFAULT_CONTROLLER)
    config0 = args.config or fleet.get("config")
    follow0 = bool(args.follow_mission or fleet.get("follow_mission", False))
    urls0 = list(args.mavlink or [DEFAULT_ENDPOINT])
    folder = _fleet_folder(args, stamp)

    from autopilot import controllers as registry
    from autopilot.mission.mission import CONFIGS

    known = registry.names()
    (home0, seed_file0) = _mission_home_seed(mission0)
    if args.home is not None:
        home0 = args.home
    seed0 = (_int("--seed", args.seed, 0, 2**63 - 1 - count) if args.seed is not None
             else seed_file0)
    plans: list[VehiclePlan] = []
    for i in range(count):
        t = tables[i] if i < len(tables) else {}
        where = f"vehicle {i + 1}"
        sysid = _int(f"{where} sysid", t["sysid"], 1, 255) if "sysid" in t else sysid0 + i
        if sysid > 255:
            raise FleetError(f"{count} vehicles from system id {sysid0} pass 255")
        mission = fpath(t["mission"], f"{where} mission") if "mission" in t else mission0
        controller = t.get("controller", controller0)
        if controller not in known:
            raise FleetError(f"{where}: unknown controller {controller!r}; known: {known}")
        config = t.get("config", config0)
        if config is not None and config not in CONFIGS:
            raise FleetError(f"{where}: unknown config {config!r}; known: {', '.join(CONFIGS)}")
        if mission != mission0:
            own_home, own_seed = _mission_home_seed(mission)
        else:
            own_home, own_seed = home0, seed0
        home = (_home(f"{where} home", t["home"]) if "home" in t
                else offset_home(own_home, line[0], i * line[1]))
        seed = _int(f"{where} seed", t["seed"], 0, 2**63 - 1) if "seed" in t else own_seed + i
        if "mavlink" in t:
            urls = t["mavlink"]
            if not isinstance(urls, list) or not urls or not all(isinstance(u, str)
                                                                 for u in urls):
                raise FleetError(f"{where} mavlink must be a list of endpoint URLs")
            endpoints = tuple(shift_port(u, 0) for u in urls)
        else:
            endpoints = tuple(shift_port(u, i * step) for u in urls0)
        plans.append(VehiclePlan(i, sysid, mission, controller, config, endpoints, home, seed,
                                 folder / f"vehicle{sysid}",
                                 bool(t.get("follow_mission", follow0))))
    _check_distinct(plans)
    return plans


def _check_distinct(plans: Sequence[VehiclePlan]) -> None:
    """Refuse two vehicles with one system id, or one listening port (udpin) twice."""
    seen: dict[int, int] = {}
    listening: dict[str, int] = {}
    for p in plans:
        if p.sysid in seen:
            raise FleetError(f"vehicles {seen[p.sysid] + 1} and {p.index + 1} both have system "
                             f"id {p.sysid}")
        seen[p.sysid] = p.index
        for url in p.endpoints:
            if not url.startswith("udpout:"):
                port = url.rpartition(":")[2]
                if port != "0" and port in listening and listening[port] != p.index:
                    raise FleetError(f"vehicles {listening[port] + 1} and {p.index + 1} would "
                                     f"both listen on port {port} (--port-step 0 with udpin?)")
                listening[port] = p.index


def _fleet_folder(args: argparse.Namespace, stamp: str | None) -> Path:
    """Where the vehicles' folders go: the folder of --log or --tlog, else a new one."""
    if args.log is not None:
        return Path(args.log).parent
    if args.tlog is not None:
        return Path(args.tlog).parent
    return Path("runs") / f"fleet-{stamp or time.strftime('%Y%m%d-%H%M%S')}"


def origin_enu(plan: VehiclePlan, first: VehiclePlan) -> tuple[float, float, float]:
    """The vehicle's home from the first vehicle's (ENU, m; same terrain height)."""
    n, e = latlon_to_ne(math.radians(plan.home_deg[0]), math.radians(plan.home_deg[1]),
                        math.radians(first.home_deg[0]), math.radians(first.home_deg[1]))
    return e, n, 0.0


def child_argv(plan: VehiclePlan, args: argparse.Namespace, first: VehiclePlan,
               recording_id: str, rerun: Mapping[str, str]) -> list[str]:
    """The ``flywing serve`` command line of one vehicle."""
    argv = [sys.executable, "-m", "autopilot.app.cli", "serve"]
    if plan.mission is not None:
        argv.append(str(plan.mission))
    argv += ["--sysid", str(plan.sysid), "--seed", str(plan.seed),
             "--home", f"{plan.home_deg[0]:.9f},{plan.home_deg[1]:.9f}",
             "--controller", plan.controller, "--speed", repr(float(args.speed)),
             "--tlog", str(plan.folder / (Path(args.tlog).name if args.tlog else "serve.tlog"))]
    if plan.config:
        argv += ["--config", plan.config]
    for url in plan.endpoints:
        argv += ["--mavlink", url]
    if args.log is not None:
        argv += ["--log", str(plan.folder / Path(args.log).name)]
    if args.duration is not None:
        argv += ["--duration", repr(float(args.duration))]
    if args.signing_key is not None:
        argv += ["--signing-key", str(args.signing_key)]
    if plan.follow_mission:
        argv.append("--follow-mission")
    if args.fs_timeout is not None:
        argv += ["--fs-timeout", repr(float(args.fs_timeout))]
    if rerun:
        argv += ["--rerun-rate", repr(float(args.rerun_rate))]
        if "connect" in rerun:
            argv += ["--rerun-connect", rerun["connect"]]
        else:
            argv += ["--rrd", str(plan.folder / "vehicle.rrd")]
        from autopilot.output.sinks.rerun_sink import FleetView

        view = FleetView(plan.segment, recording_id, origin_enu(plan, first), plan.index)
        argv += ["--rerun-fleet-view", json.dumps(
            {"segment": view.segment, "recording_id": view.recording_id,
             "origin_enu_m": list(view.origin_enu_m), "index": view.index})]
    return argv


class _Viewer:
    """This process's part of the fleet's Rerun view: the viewer it serves, spawns or
    connects to, the blueprint of every vehicle, and the merge of saved parts."""

    def __init__(self, args: argparse.Namespace, plans: Sequence[VehiclePlan],
                 recording_id: str) -> None:
        self.args = args
        self.plans = plans
        self.recording_id = recording_id
        self.children: dict[str, str] = {}  # what the vehicles are given
        self._rec: Any = None
        self.web: Any = None
        if not (args.rerun or args.rerun_connect or args.rrd or args.rerun_web is not None):
            return
        import rerun as rr

        from autopilot.output.sinks.rerun_sink import APPLICATION_ID

        if args.rrd is not None:
            self.children = {"save": "1"}
            return
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        rec.set_log_tick_enabled(False)
        rec.set_log_time_enabled(False)
        if args.rerun_web is not None:
            from autopilot.output.sinks.rerun_sink import serve_recording
            from autopilot.output.sinks.web import WebAddress, reserve

            address = reserve(WebAddress.parse(args.rerun_web or None))
            self.web = serve_recording(rec, address)
            self.children = {"connect": f"rerun+http://{address.host}:{address.grpc_port}/proxy"}
        elif args.rerun_connect:
            rec.connect_grpc(args.rerun_connect)
            self.children = {"connect": args.rerun_connect}
        else:
            from autopilot.output.sinks.rerun_sink import viewer_executable

            rr.spawn(recording=rec, executable_path=viewer_executable())
            self.children = {"connect": SPAWNED_VIEWER_URL}
        self._rec = rec
        self._send(rec)

    def _send(self, rec: Any) -> None:
        import rerun as rr

        from autopilot.output.sinks.rerun_sink import blueprint

        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True, strict=True)
        rec.send_blueprint(blueprint([p.segment for p in self.plans]), make_active=True,
                           make_default=True)

    @property
    def url(self) -> str | None:
        """The page that shows the fleet (``--rerun-web``)."""
        return None if self.web is None else self.web.address.viewer_url

    def close(self, linger: bool) -> None:
        """Merge the saved parts (``--rrd``), or keep serving (``--rerun-web``, after a fleet
        that ended by itself), then let go."""
        args = self.args
        if args.rrd is not None:
            self._merge(Path(args.rrd))
        if self.web is not None and linger:
            secs = args.rerun_web_linger
            print(f"flywing serve: the fleet has stopped; still serving it at {self.url} "
                  f"{'until Ctrl-C' if secs is None else f'for {secs:g} s'}", file=sys.stderr)
            deadline = math.inf if secs is None else time.monotonic() + secs
            try:
                while time.monotonic() < deadline:
                    time.sleep(0.2)
            except KeyboardInterrupt:
                pass
        if self._rec is not None:
            self._rec.flush()
            self._rec.disconnect()
        if self.web is not None:
            self.web.stop()

    def _merge(self, out: Path) -> None:
        import rerun as rr

        from autopilot.output.sinks.rerun_sink import APPLICATION_ID, viewer_executable

        parts = [p.folder / "vehicle.rrd" for p in self.plans if (p.folder / "vehicle.rrd")
                 .is_file()]
        layout = out.with_name(out.name + ".layout.rrd")
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=self.recording_id)
        rec.save(layout)
        self._send(rec)
        rec.flush()
        rec.disconnect()
        exe = viewer_executable() or "rerun"
        try:
            done = subprocess.run([exe, "rrd", "merge", str(layout), *map(str, parts), "-o",
                                   str(out)], capture_output=True, text=True, timeout=600)
        except (OSError, subprocess.TimeoutExpired) as exc:
            print(f"flywing serve: --rrd {out}: cannot merge the vehicles' parts ({exc}); "
                  f"they are {', '.join(map(str, parts))}", file=sys.stderr)
            return
        if done.returncode != 0:
            print(f"flywing serve: --rrd {out}: `rerun rrd merge` failed: "
                  f"{done.stderr.strip()[-400:]}; the vehicles' parts are kept", file=sys.stderr)
            return
        layout.unlink(missing_ok=True)
        print(f"flywing serve: the fleet's recording: {out} ({len(parts)} vehicles)",
              file=sys.stderr)


def write_plan(plans: Sequence[VehiclePlan], path: Path) -> None:
    """The fleet as flown, for people and scripts: each vehicle's system id, endpoints,
    home (deg), seed, controller, mission and folder (JSON; a failure to write is said)."""
    doc = {"vehicles": [{"sysid": p.sysid, "endpoints": list(p.endpoints),
                         "home_deg": list(p.home_deg), "seed": p.seed,
                         "controller": p.controller, "config": p.config,
                         "mission": None if p.mission is None else str(p.mission),
                         "folder": str(p.folder)} for p in plans]}
    try:
        path.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    except OSError as exc:
        print(f"flywing serve: {path}: cannot write the fleet's plan: {exc.strerror or exc}",
              file=sys.stderr)


def _pump(name: str, stream: Any) -> None:
    """Copy a vehicle's output lines to stderr, each prefixed with the vehicle's name."""
    for line in stream:
        sys.stderr.write(f"[{name}] {line}")
    stream.close()


def serve_fleet(args: argparse.Namespace) -> int:
    """``flywing serve --count N`` / ``--fleet FILE``: fly every vehicle until Ctrl-C (or
    ``--duration``); the exit status is 0 when every vehicle's is."""
    from autopilot.mission.mission import MissionError

    speed = float(args.speed)
    if not (math.isfinite(speed) and speed > 0):
        print(f"flywing: --speed must be > 0, got {args.speed}", file=sys.stderr)
        return 2
    try:
        plans = plan_fleet(args)
    except (FleetError, MissionError) as exc:
        print(f"flywing: {exc}", file=sys.stderr)
        return 2
    for p in plans:
        try:
            p.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            print(f"flywing: {p.folder}: cannot create the vehicle's folder: "
                  f"{exc.strerror or exc}", file=sys.stderr)
            return 2
    recording_id = str(uuid.uuid4())
    try:
        viewer = _Viewer(args, plans, recording_id)
    except ValueError as exc:
        print(f"flywing: {exc}", file=sys.stderr)
        return 2
    write_plan(plans, plans[0].folder.parent / "fleet.json")
    print(f"flywing serve: {len(plans)} vehicles, logs in {plans[0].folder.parent} (the plan: "
          "fleet.json); Ctrl-C stops them all", file=sys.stderr)
    for p in plans:
        print(f"  vehicle {p.sysid}: {p.controller}, MAVLink {', '.join(p.endpoints)}, home "
              f"{p.home_deg[0]:.6f}, {p.home_deg[1]:.6f}, seed {p.seed}", file=sys.stderr)
    if viewer.url:
        print(f"flywing serve: the fleet in a browser: {viewer.url}", file=sys.stderr)
    stop = threading.Event()

    def on_signal(_sig: int, _frm: object) -> None:
        stop.set()

    old_int = signal.signal(signal.SIGINT, on_signal)
    old_term = signal.signal(signal.SIGTERM, on_signal)
    env = dict(os.environ)
    here = str(Path(__file__).resolve().parents[2])  # the vehicles import this flywing
    env["PYTHONPATH"] = here + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    procs: list[tuple[VehiclePlan, subprocess.Popen[str]]] = []
    pumps: list[threading.Thread] = []
    rcs: dict[int, int] = {}
    try:
        for p in plans:
            if stop.is_set():
                break
            proc = subprocess.Popen(child_argv(p, args, plans[0], recording_id,
                                               viewer.children),
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                    env=env, bufsize=1)
            procs.append((p, proc))
            if viewer.web is not None:  # the vehicles' streams are not browsers
                viewer.web.not_browsers = lambda: [q.pid for _, q in procs]
            t = threading.Thread(target=_pump, args=(f"vehicle {p.sysid}", proc.stdout),
                                 daemon=True)
            t.start()
            pumps.append(t)
        while len(rcs) < len(procs) and not stop.is_set():
            for p, proc in procs:
                if p.index not in rcs and (rc := proc.poll()) is not None:
                    rcs[p.index] = rc
                    if rc != 0:
                        print(f"flywing serve: vehicle {p.sysid} ended with status {rc}; the "
                              "others fly on", file=sys.stderr)
            stop.wait(0.2)
    finally:
        _stop_all(procs)
        for p, proc in procs:
            rcs[p.index] = proc.returncode if proc.returncode is not None else -9
        for t in pumps:
            t.join(timeout=5.0)
        signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGTERM, old_term)
        viewer.close(linger=not stop.is_set())
    bad = {plans[i].sysid: rc for i, rc in sorted(rcs.items()) if rc not in (0, 130)}
    print(f"flywing serve: the fleet stopped; {len(procs) - len(bad)} of {len(plans)} vehicles "
          "ended cleanly" + (f"; not: {bad}" if bad else ""), file=sys.stderr)
    return 0 if not bad else 1


def _stop_all(procs: Sequence[tuple[VehiclePlan, subprocess.Popen[str]]]) -> None:
    """SIGINT to every vehicle still flying (as Ctrl-C), then wait; kill what does not end."""
    for _, proc in procs:
        if proc.poll() is None:
            with contextlib.suppress(OSError):  # it has just ended
                proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + STOP_GRACE_S
    for p, proc in procs:
        try:
            proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            print(f"flywing serve: vehicle {p.sysid} did not stop within {STOP_GRACE_S:g} s: "
                  "killed", file=sys.stderr)
            proc.kill()
            proc.wait()


__all__ = ["FleetError", "VehiclePlan", "child_argv", "offset_home", "plan_fleet",
           "serve_fleet", "shift_port"]
