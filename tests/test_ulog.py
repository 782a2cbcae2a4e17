"""``fly --format ulog``: the flight's ULog file read back by pyulog (PX4's own reader, an
independent implementation of the format) — every row's values, the PX4-named messages,
the parameters, the information and the events."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from autopilot.app.cli import main
from autopilot.mission.mission import load_mission
from autopilot.output.runner import fly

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
