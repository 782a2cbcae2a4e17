"""``flywing serve --count N`` / ``--fleet FILE``: many vehicles, one ``serve`` process each.

The plan (system ids, ports, homes, seeds, folders) is checked as data; a real fleet of four
is flown and watched from outside: a pymavlink listener on each vehicle's port (what system
ids arrive there, where each vehicle's home is), the files each vehicle wrote, the merged
Rerun recording, and how the whole fleet ends on one Ctrl-C.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from bridge_client import Listener, free_port_run
from pymavlink import mavutil

from autopilot.app.cli import build_parser
from autopilot.app.fleet import FleetError, child_argv, offset_home, plan_fleet, shift_port

REPO = Path(__file__).resolve().parent.parent
EARTH_R_M = 6_371_000.0


def _args(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(["serve", *argv])


def haversine_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Great-circle distance (m) between two (lat, lon) points in degrees."""
    la1, lo1, la2, lo2 = map(math.radians, (*a, *b))
    h = (math.sin((la2 - la1) / 2) ** 2
         + math.cos(la1) * math.cos(la2) * math.sin((lo2 - lo1) / 2) ** 2)
    return 2 * EARTH_R_M * math.asin(math.sqrt(h))


# ----------------------------------------------------------------------------- the plan


def test_ports_move_by_the_step_and_stay_in_range() -> None:
    assert shift_port("udpout:127.0.0.1:14550", 30) == "udpout:127.0.0.1:14580"
    assert shift_port("udpin:0.0.0.0:14540", 10) == "udpin:0.0.0.0:14550"
    assert shift_port("udpin:0.0.0.0:0", 10) == "udpin:0.0.0.0:0"  # any free port stays so
    with pytest.raises(FleetError, match="port range"):
        shift_port("udpout:127.0.0.1:65530", 10)
    with pytest.raises(FleetError, match="expected udpout"):
        shift_port("tcp:127.0.0.1:5760", 10)


@pytest.mark.parametrize("bearing_deg", [0.0, 90.0, 225.0])
def test_homes_are_the_distance_apart_along_the_bearing(bearing_deg: float) -> None:
    home = (47.0, 8.0)
    far = offset_home(home, bearing_deg, 500.0)
    assert haversine_m(home, far) == pytest.approx(500.0, rel=1e-4)
    # the initial great-circle bearing from home to the point
    la1, lo1, la2, lo2 = map(math.radians, (*home, *far))
    y = math.sin(lo2 - lo1) * math.cos(la2)
    x = math.cos(la1) * math.sin(la2) - math.sin(la1) * math.cos(la2) * math.cos(lo2 - lo1)
    got = math.degrees(math.atan2(y, x)) % 360.0
    assert abs((got - bearing_deg + 180.0) % 360.0 - 180.0) < 0.01


def test_count_gives_ids_ports_homes_seeds_and_folders(tmp_path: Path) -> None:
    args = _args("--count", "4", "--sysid", "10", "--mavlink", "udpout:127.0.0.1:15000",
                 "--mavlink", "udpin:0.0.0.0:16000", "--seed", "7",
                 "--tlog", str(tmp_path / "s.tlog"), "--offset-line", "0,100")
    plans = plan_fleet(args)
    assert [p.sysid for p in plans] == [10, 11, 12, 13]
    assert [p.endpoints for p in plans] == [
        (f"udpout:127.0.0.1:{15000 + 10 * i}", f"udpin:0.0.0.0:{16000 + 10 * i}")
        for i in range(4)]
    assert [p.seed for p in plans] == [7, 8, 9, 10]
    assert [p.folder for p in plans] == [tmp_path / f"vehicle{s}" for s in (10, 11, 12, 13)]
    for i, p in enumerate(plans):
        assert haversine_m(plans[0].home_deg, p.home_deg) == pytest.approx(100.0 * i, abs=0.01)
        assert p.home_deg[0] >= plans[0].home_deg[0]  # northward
    argv = child_argv(plans[2], args, plans[0], "rid", {})
    assert argv[argv.index("--sysid") + 1] == "12" and argv[argv.index("--seed") + 1] == "9"
    assert argv[argv.index("--tlog") + 1] == str(tmp_path / "vehicle12" / "s.tlog")
    assert "--rerun-fleet-view" not in argv


def test_a_fleet_file_sets_each_vehicle_and_the_command_line_wins_over_its_defaults(
        tmp_path: Path) -> None:
    (tmp_path / "m").mkdir()
    mission = REPO / "missions" / "calm_steps.toml"
    (tmp_path / "m" / "calm.toml").write_text(mission.read_text(encoding="utf-8"),
                                             encoding="utf-8")
    fleet = tmp_path / "fleet.toml"
    fleet.write_text("""
[fleet]
count = 3
sysid = 5
port_step = 1
controller = "tecs"

[[vehicle]]
home = [46.5, 7.5]
seed = 42

[[vehicle]]
mission = "m/calm.toml"
controller = "ccntsm-hsmo"
mavlink = ["udpout:127.0.0.1:17000"]
""", encoding="utf-8")
    plans = plan_fleet(_args("--fleet", str(fleet), "--tlog", str(tmp_path / "x.tlog")))
    assert [p.sysid for p in plans] == [5, 6, 7]
    assert [p.controller for p in plans] == ["tecs", "ccntsm-hsmo", "tecs"]
    assert plans[0].home_deg == (46.5, 7.5) and plans[0].seed == 42
    assert plans[1].mission == tmp_path / "m" / "calm.toml"
    assert plans[1].endpoints == ("udpout:127.0.0.1:17000",)
    assert plans[2].endpoints == ("udpout:127.0.0.1:14552",)  # 14550 + 2 × port_step 1
    # the command line's own values win over [fleet]
    plans = plan_fleet(_args("--fleet", str(fleet), "--count", "4", "--sysid", "20",
                             "--controller", "ccntsm-hsmo", "--tlog", str(tmp_path / "x.tlog")))
    assert [p.sysid for p in plans] == [20, 21, 22, 23]
    assert [p.controller for p in plans] == ["ccntsm-hsmo", "ccntsm-hsmo", "ccntsm-hsmo",
                                             "ccntsm-hsmo"]


@pytest.mark.parametrize(("text", "argv", "message"), [
    ("[fleet]\ncount = 2\n[[vehicle]]\nsysid = 2\n", (), "both have system id 2"),
    ("[fleet]\ncolour = 1\n", (), "unknown keys"),
    ("[[vehicle]]\n[[vehicle]]\n[[vehicle]]\n", ("--count", "2"), r"3 \[\[vehicle\]\] tables"),
    ("[[vehicle]]\ncontroller = 'pid'\n", (), "unknown controller 'pid'"),
    ("[[vehicle]]\nconfig = 'fast'\n", (), "unknown config 'fast'"),
    ("[[vehicle]]\nhome = [47.0]\n", (), "home must be two finite numbers"),
    ("[[vehicle]]\nhome = [89.0, 8.0]\n", (), r"latitude in \[-85, 85\]"),
    ("[fleet]\ncount = 2\nport_step = 0\n", ("--mavlink", "udpin:0.0.0.0:15100"),
     "both listen on port 15100"),
    ("[fleet\n", (), "not TOML"),
    ("", ("--count", "300"), r"--count must be in \[1, 64\]"),
    ("", ("--count", "2", "--seed", "-1"), r"--seed must be an integer in \[0, "),
    ("[fleet]\ncount = 3\nsysid = 254\n", (), "pass 255"),
])
def test_a_fleet_that_cannot_fly_is_refused_in_words(tmp_path: Path, text: str,
                                                     argv: tuple[str, ...],
                                                     message: str) -> None:
    fleet = tmp_path / "fleet.toml"
    fleet.write_text(text, encoding="utf-8")
    with pytest.raises(FleetError, match=message):
        plan_fleet(_args("--fleet", str(fleet), *argv, "--tlog", str(tmp_path / "x.tlog")))


def test_the_command_refuses_a_bad_fleet_before_any_vehicle_starts(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from autopilot.app.cli import main

    assert main(["serve", "--count", "2", "--sysid", "255",
                 "--tlog", str(tmp_path / "x.tlog")]) == 2
    assert "pass 255" in capsys.readouterr().err
    assert not (tmp_path / "vehicle255").exists()
    assert main(["serve", "--port-step", "5", "--tlog", str(tmp_path / "x.tlog")]) == 2
    assert "are for many vehicles" in capsys.readouterr().err


# ----------------------------------------------------------------------------- a real fleet


def _wait(what: str, cond: object, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():  # type: ignore[operator]
        if time.monotonic() > deadline:
            raise AssertionError(f"{what}: not within {timeout_s} s")
        time.sleep(0.1)


@dataclass
class FleetRun:
    """What a flown fleet left: its folder, exit status, output and the listeners."""

    tmp: Path
    rc: int
    out: str
    listeners: list[Listener]


@pytest.fixture(scope="module")
def fleet_of_four(tmp_path_factory: pytest.TempPathFactory) -> FleetRun:
    """Four vehicles (system ids 1-4) sending to four listeners, each logging a ULog, the
    fleet recorded to one .rrd; stopped by one SIGINT to the fleet's process once every
    vehicle has flown 3 s."""
    tmp = tmp_path_factory.mktemp("fleet")
    base = free_port_run(4, 10)
    listeners = [Listener(base + 10 * i) for i in range(4)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "autopilot.app.cli", "serve", "--count", "4", "--speed", "2",
         "--mavlink", f"udpout:127.0.0.1:{base}", "--tlog", str(tmp / "serve.tlog"),
         "--log", str(tmp / "flight.ulg"), "--rrd", str(tmp / "fleet.rrd")],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp)
    try:
        _wait("every vehicle 3 s into its flight",
              lambda: all(li.boot_ms >= 3000 for li in listeners) or proc.poll() is not None,
              240.0)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        for li in listeners:
            li.close()
    return FleetRun(tmp, proc.returncode, out, listeners)


def test_each_port_hears_only_its_own_vehicle(fleet_of_four: FleetRun) -> None:
    assert fleet_of_four.rc == 0, fleet_of_four.out
    for i, li in enumerate(fleet_of_four.listeners):
        assert li.count > 50 and li.sysids == {1 + i}, (i, li.sysids)


def test_the_homes_lie_fifty_metres_apart_eastward(fleet_of_four: FleetRun) -> None:
    homes = [li.home for li in fleet_of_four.listeners]
    assert all(h is not None for h in homes)
    for i, h in enumerate(homes):
        assert h is not None and homes[0] is not None
        assert haversine_m(homes[0], h) == pytest.approx(50.0 * i, abs=0.5)
        assert h[0] == pytest.approx(homes[0][0], abs=1e-6) and h[1] >= homes[0][1]


def test_one_ctrl_c_ends_every_vehicle_with_its_files_closed(
        fleet_of_four: FleetRun) -> None:
    pyulog = pytest.importorskip("pyulog")
    tmp, out = fleet_of_four.tmp, fleet_of_four.out
    assert out.count("stopped at t =") == 4, out
    assert "4 of 4 vehicles ended cleanly" in out
    for sysid in (1, 2, 3, 4):
        folder = tmp / f"vehicle{sysid}"
        log = mavutil.mavlink_connection(str(folder / "serve.tlog"))
        ids = set()
        while (m := log.recv_match()) is not None:
            if m.get_type() != "BAD_DATA":
                ids.add(m.get_srcSystem())
        assert 1 <= len(ids) <= 2 and sysid in ids  # its own, and the listener's 255
        assert ids <= {sysid, 255}
        ulog = pyulog.ULog(str(folder / "flight.ulg"))
        (rows,) = [d for d in ulog.data_list if d.name == "flywing_row"]
        assert rows.data["timestamp"][-1] >= 3_000_000  # flew 3 s, written to its end
        assert ulog.msg_info_dict["sys_id"] == str(sysid)  # a downloaded log says whose
    plan = json.loads((tmp / "fleet.json").read_text(encoding="utf-8"))
    assert [v["sysid"] for v in plan["vehicles"]] == [1, 2, 3, 4]
    assert [v["folder"] for v in plan["vehicles"]] == [str(tmp / f"vehicle{s}") for s in
                                                       (1, 2, 3, 4)]


def test_the_fleet_is_one_recording_with_each_vehicle_at_its_home(
        fleet_of_four: FleetRun) -> None:
    from rerun.chunk import RrdReader
    from test_rerun_sink import read_rrd

    path = fleet_of_four.tmp / "fleet.rrd"
    reader = RrdReader(path)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    temporal, static = read_rrd(path)
    assert {p.split("/")[1] for p in temporal} == {f"vehicle{i}" for i in (1, 2, 3, 4)}
    homes = [li.home for li in fleet_of_four.listeners]
    assert homes[0] is not None
    for i in range(4):
        assert homes[i] is not None
        tx = static[f"/vehicle{1 + i}/world"]["Transform3D:translation"][0]
        east = haversine_m(homes[0], (homes[0][0], homes[i][1]))  # type: ignore[index]
        assert tx[0] == pytest.approx(east, abs=0.5) and abs(tx[1]) < 0.5
        assert f"/vehicle{1 + i}/state/h_m" in temporal or any(
            p.startswith(f"/vehicle{1 + i}/") and p.endswith("/h_m") for p in temporal)


def test_a_viewer_receives_every_vehicle_in_one_recording(tmp_path: Path) -> None:
    """``--rerun-connect``: the vehicles' processes and the fleet's blueprint all stream to
    one viewer (here Rerun's own receiver, ``rerun --save``: the mechanism a live viewer,
    ``--rerun`` and ``--rerun-web`` use too)."""
    import warnings

    from rerun.chunk import RrdReader
    from test_rerun_sink import read_rrd

    from autopilot.output.sinks.rerun_sink import viewer_executable

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        grpc_port = int(s.getsockname()[1])
    saved = tmp_path / "received.rrd"
    receiver = subprocess.Popen([viewer_executable() or "rerun", "--save", str(saved),
                                 "--port", str(grpc_port)],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60.0
        while True:  # the receiver listening
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", grpc_port)) == 0:
                    break
            assert time.monotonic() < deadline and receiver.poll() is None, "no receiver"
            time.sleep(0.1)
        base = free_port_run(2, 10)
        done = subprocess.run(
            [sys.executable, "-m", "autopilot.app.cli", "serve", "--count", "2", "--speed", "4",
             "--duration", "2", "--mavlink", f"udpout:127.0.0.1:{base}",
             "--tlog", str(tmp_path / "serve.tlog"),
             "--rerun-connect", f"rerun+http://127.0.0.1:{grpc_port}/proxy"],
            capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
    finally:
        receiver.send_signal(signal.SIGINT)
        try:
            receiver.wait(timeout=30)
        except subprocess.TimeoutExpired:
            receiver.kill()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a streamed file has no footer: read by a scan
        reader = RrdReader(saved)
        assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
        temporal, _ = read_rrd(saved)
    assert {p.split("/")[1] for p in temporal} == {"vehicle1", "vehicle2"}
    for v in ("vehicle1", "vehicle2"):  # each flew its 2 s at 50 Hz
        (h,) = [p for p in temporal if p.startswith(f"/{v}/") and p.endswith("/h_m")]
        assert temporal[h]["t_ns"][-1] == 2_000_000_000
