"""``fly --format ulog``: the flight's ULog file read back by pyulog (PX4's own reader, an
independent implementation of the format) — every row's values, the PX4-named messages,
the parameters, the information and the events."""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil
from scipy.spatial.transform import Rotation

from autopilot import controllers
from autopilot.app.cli import main
from autopilot.app.serve import Server
from autopilot.core.frames import EARTH_R_M
from autopilot.flight.loop import Flight, run
from autopilot.guidance.navitems import latlon_to_ne
from autopilot.mission.mission import load_mission
from autopilot.output.runner import fly
from mavlink_bridge import FenceZoneData, MissionItem, RallyPointData

pyulog = pytest.importorskip("pyulog")
REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> tuple[object, object]:
    """The paper mission to 16 s (through the throttle fault at 15 s), every 10th tick."""
    path = tmp_path_factory.mktemp("ulog") / "flight.ulg"
    m = replace(load_mission(REPO / "missions" / "paper.toml"), duration_s=16.0)
    r = fly(m, "ccntsm-hsmo", log_rate_hz=100.0, ulog_path=path)
    return r, pyulog.ULog(str(path))


def _topic(log: object, name: str) -> dict[str, np.ndarray]:
    (d,) = [d for d in log.data_list if d.name == name]  # type: ignore[attr-defined]
    return d.data


def test_every_row_reads_back_exactly(flown: tuple[object, object]) -> None:
    r, log = flown
    rows = np.array(r.rows)  # type: ignore[attr-defined]
    names = r.schema.names  # type: ignore[attr-defined]
    data = _topic(log, "flywing_row")
    assert len(data["timestamp"]) == len(rows) > 1500
    assert np.array_equal(data["timestamp"], np.round(rows[:, 0] * 1e6).astype(np.uint64))
    for j, name in enumerate(names):
        assert np.array_equal(data[name], rows[:, j]), name


def test_the_px4_named_messages_hold_px4s_conventions(flown: tuple[object, object]) -> None:
    r, log = flown
    rows = np.array(r.rows)  # type: ignore[attr-defined]
    c = {n: i for i, n in enumerate(r.schema.names)}  # type: ignore[attr-defined]
    att = _topic(log, "vehicle_attitude")
    q = np.column_stack([att[f"q[{i}]"] for i in range(4)])  # w, x, y, z
    euler = np.column_stack((rows[:, c["psi_rad"]], rows[:, c["theta_rad"]],
                             rows[:, c["phi_rad"]]))
    want = Rotation.from_euler("ZYX", euler).as_quat()  # x, y, z, w: body to NED
    want = np.column_stack((want[:, 3], want[:, :3]))
    sign = np.sign(np.sum(q * want, axis=1))[:, None]  # q and −q are one rotation
    assert np.max(np.abs(q - sign * want)) < 1e-6  # float32
    pos = _topic(log, "vehicle_local_position")
    assert np.allclose(pos["z"], -rows[:, c["h_m"]], rtol=1e-6)
    assert np.allclose(pos["x"], rows[:, c["x_n_m"]], rtol=1e-6, atol=1e-4)
    aspd = _topic(log, "airspeed_validated")
    assert np.allclose(aspd["true_airspeed_m_s"], rows[:, c["v_mps"]], rtol=1e-6)


def test_parameters_information_and_events_are_in_the_file(flown: tuple[object, object]
                                                           ) -> None:
    r, log = flown
    info = log.msg_info_dict  # type: ignore[attr-defined]
    assert info["sys_name"] == "flywing" and info["mission"] == "paper"
    assert info["controller"] == "ccntsm-hsmo"
    assert info["unit.flywing_row.h_m"] == "m" and info["unit.flywing_row.v_mps"] == "m/s"
    params = log.initial_parameters  # type: ignore[attr-defined]
    assert params and all(np.isfinite(v) for v in params.values())
    texts = [(m.timestamp, m.log_level_str(), m.message)
             for m in log.logged_messages]  # type: ignore[attr-defined]
    events = list(r.events)  # type: ignore[attr-defined]
    assert len(texts) == len(events) >= 1
    fault = [t for t in texts if "throttle fault" in t[2]]
    assert fault and fault[0][:2] == (15_000_000, "WARNING")  # at 15 s


def test_fly_format_ulog_writes_timeseries_ulg(tmp_path: Path) -> None:
    m = REPO / "missions" / "calm_steps.toml"
    assert main(["fly", str(m), "--controller", "ccntsm-hsmo", "--format", "ulog",
                 "--out", str(tmp_path), "--no-plots"]) == 0
    path = tmp_path / "ccntsm-hsmo" / "timeseries.ulg"
    log = pyulog.ULog(str(path))
    assert len(_topic(log, "flywing_row")["timestamp"]) > 100
    assert not (tmp_path / "ccntsm-hsmo" / "timeseries.csv").exists()


def test_serve_writes_its_flight_as_ulog(tmp_path: Path) -> None:
    """``flywing serve --log``: the served flight's rows at 50 Hz from t = 0 to its end,
    the parameters and the information, read back by pyulog."""
    path = tmp_path / "serve.ulg"
    assert main(["serve", "--mavlink", "udpout:127.0.0.1:9", "--speed", "20", "--duration",
                 "3", "--tlog", str(tmp_path / "s.tlog"), "--log", str(path)]) == 0
    log = pyulog.ULog(str(path))
    t = _topic(log, "flywing_row")["timestamp"]
    assert t[0] == 0 and t[-1] == 3_000_000 and len(t) == 151  # 0, 20 ms, … 3 s
    assert log.msg_info_dict["controller"] == "ccntsm-hsmo"
    assert log.initial_parameters


def test_serve_refuses_a_log_it_cannot_write(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "f").write_text("")
    assert main(["serve", "--duration", "1", "--tlog", str(tmp_path / "s.tlog"),
                 "--log", str(tmp_path / "f" / "x.ulg")]) == 2
    assert "--log" in capsys.readouterr().err


# -- what the log records besides the rows: parameters with units, changes, the mission ------

def _rows_by(log: object, name: str, key: str, value: int) -> dict[str, np.ndarray]:
    """The messages ``name`` whose field ``key`` is ``value`` (every field, in order)."""
    d = _topic(log, name)
    sel = d[key] == value
    return {k: v[sel] for k, v in d.items()}


#: The served flight's log (read by pyulog), its events, and what the test did to it.
Served = tuple[Any, list[Any], dict[str, Any]]


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Served:
    """A served flight of 3 s logged to ULog, changed by hand at known times: ENV_ALT_MAX_M
    set to 800 at t = 1 s (and FENCE_ENABLE = 2, refused), ENV_ALT_MIN_M = 30 by a real
    PARAM_SET over UDP sent at 1.5 s, a mission of three items uploaded at 2 s, a fence circle
    at 2.2 s, a rally point at 2.4 s, the mission cleared at 2.6 s and an upload refused at
    2.8 s."""
    path = tmp_path_factory.mktemp("serve_ulog") / "serve.ulg"
    srv = Server(None, ["udpin:127.0.0.1:0"], "ccntsm-hsmo")
    port = srv.bridge.local_addresses[0][1]
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                     source_component=190, dialect="common")
    fl, veh = srv.flight, srv.vehicle
    lat0, lon0, h0 = fl.plant.home
    d_lat = 1.0 / EARTH_R_M  # rad per metre north (and east / cos lat)
    d_lon = 1.0 / (EARTH_R_M * math.cos(lat0))
    items = [MissionItem("waypoint", lat0 + 400 * d_lat, lon0 + 150 * d_lon, h0 + 110.0,
                         acceptance_m=12.0),
             MissionItem("change_speed", speed_mps=22.0),
             MissionItem("loiter_turns", lat0 + 700 * d_lat, lon0 - 300 * d_lon, h0 + 90.0,
                         radius_m=-80.0, turns=2.0)]
    circle = FenceZoneData("circle", True, ((lat0 + 50 * d_lat, lon0 + 20 * d_lon),), 1500.0)
    rally = RallyPointData(lat0 - 250 * d_lat, lon0 + 80 * d_lon, h0 + 70.0)
    answers: dict[str, Any] = {}
    try:
        log = srv.open_log(path)
        every = round(0.02 / fl.dt_s)  # serve's 50 Hz rows

        def to(t_s: float) -> None:
            run(fl, round(t_s / fl.dt_s), every, [log], on_tick=srv)

        to(1.0)
        answers["set"] = veh.set_param("ENV_ALT_MAX_M", 800.0)
        answers["refused"] = veh.set_param("FENCE_ENABLE", 2.0)
        to(1.5)
        gcs.mav.param_set_send(1, 1, b"ENV_ALT_MIN_M", 30.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        to(2.0)
        answers["mission"] = veh.load_mission(items)
        to(2.2)
        answers["fence"] = veh.load_fence([circle], None)
        to(2.4)
        answers["rally"] = veh.load_rally([rally])
        to(2.6)
        answers["clear"] = veh.clear_mission()
        to(2.8)
        far = MissionItem("waypoint", lat0 + 90_000 * d_lat, lon0, h0 + 100.0)
        answers["far"] = veh.load_mission([far])
        to(3.0)
    finally:
        srv.end_log()
        srv.close()
        gcs.close()
    events = list(fl.events)
    return pyulog.ULog(str(path)), events, {"answers": answers, "items": items,
                                            "circle": circle, "rally": rally,
                                            "served": veh.params()}


def test_serve_logs_every_served_parameter_with_its_unit(served: Served) -> None:
    log, _events, ctx = served
    params = log.initial_parameters
    info = log.msg_info_dict
    # every parameter the vehicle serves over MAVLink, at its value at start
    assert set(params) == {p.name for p in ctx["served"]} and len(params) > 50
    assert params["FENCE_ENABLE"] == 0.0 and info["unit.param.FENCE_ENABLE"] == "1"
    assert params["ENV_ALT_MIN_M"] == 20.0 and info["unit.param.ENV_ALT_MIN_M"] == "m"
    assert params["ENV_SPD_MAX"] == 35.0 and info["unit.param.ENV_SPD_MAX"] == "m/s"
    assert info["unit.param.SIM_ARSPD_FAILP"] == "Pa" and info["unit.param.L_OH"] == "m/s^5"
    assert info["unit.param.WP_RADIUS"] == "m" and info["unit.param.FS_GPS_TIMEOUT"] == "s"
    assert info["unit.mission_item.lat_deg"] == "deg" and info["unit.mission_item.alt_m"] == "m"


def test_serve_logs_a_parameter_set_in_flight_at_its_time(served: Served) -> None:
    log, events, ctx = served
    answers = ctx["answers"]
    assert answers["set"].accepted and not answers["refused"].accepted
    changed = log.changed_parameters
    names = [n for _, n, _ in changed]
    assert "FENCE_ENABLE" not in names  # refused: not a change
    assert names == ["ENV_ALT_MAX_M", "ENV_ALT_MIN_M"], changed
    # set between ticks at t = 1 s, after its row: dated by that row
    assert changed[0] == (1_000_000, "ENV_ALT_MAX_M", 800.0)
    # set by PARAM_SET at the bridge tick that read it (its time from the flight's event),
    # written before that tick's row: dated by the last 50-Hz row at or before it
    (t_set,) = [t for t, text, _ in events if text == "parameter ENV_ALT_MIN_M = 30"]
    assert 1.5 < t_set < 1.6
    rows_t = _topic(log, "flywing_row")["timestamp"]
    want = rows_t[rows_t <= round(t_set * 1e6)].max()
    assert changed[1] == (want, "ENV_ALT_MIN_M", 30.0)
    assert t_set * 1e6 - 20_000 < want <= t_set * 1e6


def test_serve_logs_the_lists_at_start_and_each_upload(served: Served) -> None:
    log, _events, ctx = served
    answers, items = ctx["answers"], ctx["items"]
    assert answers["mission"].accepted and answers["fence"].accepted
    assert answers["rally"].accepted
    assert answers["clear"].accepted and not answers["far"].accepted
    mission = _rows_by(log, "mission_item", "mission_type", 0)
    # at start: no mission (one count-0 row); at 2 s the three items; at 2.6 s cleared; the
    # refused upload at 2.8 s logs nothing
    assert list(mission["timestamp"]) == [0, 2_000_000, 2_000_000, 2_000_000, 2_600_000]
    assert list(mission["count"]) == [0, 3, 3, 3, 0]
    assert list(mission["seq"]) == [0, 0, 1, 2, 0]
    assert list(mission["command"]) == [0, 16, 178, 18, 0]  # MAV_CMD: WAYPOINT, DO_CHANGE_SPEED …
    up = slice(1, 4)
    want_lat = [math.degrees(items[0].lat_rad), math.nan, math.degrees(items[2].lat_rad)]
    want_lon = [math.degrees(items[0].lon_rad), math.nan, math.degrees(items[2].lon_rad)]
    assert np.allclose(mission["lat_deg"][up], want_lat, rtol=0, atol=1e-9, equal_nan=True)
    assert np.allclose(mission["lon_deg"][up], want_lon, rtol=0, atol=1e-9, equal_nan=True)
    assert np.allclose(mission["alt_m"][up], [items[0].alt_msl_m, math.nan, items[2].alt_msl_m],
                       rtol=1e-6, equal_nan=True)
    assert mission["acceptance_m"][1] == 12.0 and mission["speed_mps"][2] == 22.0
    assert mission["radius_m"][3] == -80.0 and mission["turns"][3] == 2.0
    fence = _rows_by(log, "mission_item", "mission_type", 1)
    assert list(fence["timestamp"]) == [0, 2_200_000] and list(fence["count"]) == [0, 1]
    assert fence["command"][1] == 5003  # MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
    (c_lat, c_lon), = ctx["circle"].vertices_rad
    assert abs(fence["lat_deg"][1] - math.degrees(c_lat)) < 1e-9
    assert abs(fence["lon_deg"][1] - math.degrees(c_lon)) < 1e-9
    assert fence["radius_m"][1] == 1500.0
    rally = _rows_by(log, "mission_item", "mission_type", 2)
    assert list(rally["timestamp"]) == [0, 2_400_000] and list(rally["count"]) == [0, 1]
    point = ctx["rally"]
    assert rally["command"][1] == 5100  # MAV_CMD_NAV_RALLY_POINT
    assert abs(rally["lat_deg"][1] - math.degrees(point.lat_rad)) < 1e-9
    assert abs(rally["lon_deg"][1] - math.degrees(point.lon_rad)) < 1e-9
    assert rally["alt_m"][1] == pytest.approx(point.alt_msl_m, rel=1e-6)


def test_a_change_dated_before_a_row_already_written_is_refused(tmp_path: Path) -> None:
    """The writer places a change after the rows written so far: one older than the last of
    them would be misdated, and is refused (the file stays readable)."""
    from autopilot.output.ulog import ULogWriter

    fl = Flight(load_mission(REPO / "missions" / "calm_steps.toml"), "ccntsm-hsmo")
    w = ULogWriter(tmp_path / "x.ulg", fl.schema, {}, {"L_OH": 1.0}, "0")
    rows = np.zeros((3, len(fl.schema)))
    rows[:, 0] = [0.0, 0.5, 1.0]
    w.write_array(rows)
    w.log_parameter(1.0, "L_OH", 2.0)  # at the last row: fine
    with pytest.raises(ValueError, match="after the row"):
        w.log_parameter(0.7, "L_OH", 3.0)
    w.close()
    assert pyulog.ULog(str(tmp_path / "x.ulg")).changed_parameters == [(1_000_000, "L_OH", 2.0)]


def test_fly_logs_the_mission_files_items_at_start(tmp_path: Path) -> None:
    """``fly`` of square_wind.toml: its five waypoints at t = 0, where the file puts them
    (north/east of home, read from the file itself), no fence, no rally points."""
    path = REPO / "missions" / "square_wind.toml"
    want = [(t["north_m"], t["east_m"]) for t in tomllib.loads(path.read_text())["nav"]]
    m = replace(load_mission(path), duration_s=0.2)
    out = tmp_path / "sq.ulg"
    fly(m, "ccntsm-hsmo", log_rate_hz=50.0, ulog_path=out)
    log = pyulog.ULog(str(out))
    mission = _rows_by(log, "mission_item", "mission_type", 0)
    assert len(want) == 5 and list(mission["count"]) == [5] * 5
    assert list(mission["seq"]) == list(range(5)) and set(mission["timestamp"]) == {0}
    assert list(mission["command"]) == [16] * 5  # MAV_CMD_NAV_WAYPOINT
    lat0, lon0, _ = Flight(m, "ccntsm-hsmo").plant.home  # the flight's start point
    got = [latlon_to_ne(math.radians(a), math.radians(b), lat0, lon0)
           for a, b in zip(mission["lat_deg"], mission["lon_deg"], strict=True)]
    assert np.allclose(got, want, rtol=0, atol=1e-6)  # m
    assert np.all(np.isnan(mission["alt_m"]))  # the items keep the altitude held
    for kind in (1, 2):
        assert list(_rows_by(log, "mission_item", "mission_type", kind)["count"]) == [0]
    info = log.msg_info_dict
    assert info["unit.param.L_OH"] == "m/s^5"
    assert set(log.initial_parameters) == {p.name for p in
                                           controllers.get("ccntsm-hsmo").parameters}
