"""End to end: MAVSDK from PyPI flies ``flywing serve`` (JSBSim wing, real controller).

``pip install mavsdk`` (4.x) is the native binding: the MAVSDK C++ library runs
in this process (no ``mavsdk_server``), driven through its blocking Python API
as a script would.  One session (module fixture) does what a MAVSDK user does:
connect, read telemetry, ``set_current_speed``, ``goto_location`` (6 km ahead,
so that the wing flies straight on into the headwind while the test watches),
read and write a parameter.  The evidence is what MAVSDK returned and the served
vehicle's .tlog (what MAVSDK sent, what the bridge answered, the setpoints the
vehicle then held, the flight that followed).

The mission has a constant 5 m/s headwind with the wing flying north, so the
ground speed MAVSDK asks for must become an airspeed 5 m/s higher.
Skipped, with the reason, when MAVSDK ≥ 4 is not installed.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from bridge_client import free_udp_port
from pymavlink import mavutil

mavsdk = pytest.importorskip(
    "mavsdk", minversion="4",
    reason="MAVSDK ≥ 4 (the native binding) is not installed: pip install 'mavsdk>=4.1,<4.2'",
)
from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action, ActionError, ActionResult  # noqa: E402
from mavsdk.plugins.param import Param, ParamError, ParamResult  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

from autopilot.controllers.paper.registry import gain_values  # noqa: E402
from autopilot.controllers.paper.scheme import default_config  # noqa: E402
from autopilot.guidance.shaping import ShaperParams  # noqa: E402

M = mavutil.mavlink
REPO = Path(__file__).resolve().parent.parent
SPEED = 4.0  # serve's pace: simulated seconds per wall-clock second

H0_M = 100.0  # initial altitude (m MSL; home is at 0 m)
V0_MPS = 25.0  # initial airspeed (m/s)
HEADWIND_MPS = 5.0  # constant, along the path; the wing flies north
GROUNDSPEED_CMD_MPS = 28.0  # what MAVSDK asks for (set_current_speed sends ground speed)
ALT_CMD_M = 130.0  # goto_location altitude (m AMSL)
GOTO_AHEAD_M = 6000.0  # goto_location this far north of the wing (beyond the test's flight)
L_OH_NEW = 1500.0  # an accepted value
L_OH_BAD = -3.0  # refused: a Lipschitz gain must be > 0

MISSION = f"""
[mission]
name = "serve_headwind"
duration_s = 3600.0
dt_s = 0.001
drag = "printed"
controllers = ["ccntsm-hsmo"]

[initial]
h_m = {H0_M}
v_mps = {V0_MPS}
gamma_deg = 0.0
alpha_deg = 4.5
throttle_pos = 0.54
heading_deg = 0.0

[reference]
kind = "schedule"
shaped = true
altitude = {{ points = [[0.0, {H0_M}]] }}
airspeed = {{ points = [[0.0, {V0_MPS}]] }}

[[wind]]
kind = "constant"
headwind_mps = {HEADWIND_MPS}
"""


@dataclass
class Session:
    """What MAVSDK returned and what the served vehicle's .tlog recorded."""

    connected: bool = False
    position: Any = None  # first valid telemetry.position()
    home: Any = None
    flight_mode: Any = None
    health: Any = None
    armed: bool | None = None
    in_air: bool | None = None
    speed_result: Any = None  # ActionResult of set_current_speed (or its error's result)
    goto_target: tuple[float, float] = (math.nan, math.nan)  # lat, lon (deg) sent
    goto_start: tuple[float, float] = (math.nan, math.nan)  # where the wing was then
    goto_result: Any = None
    l_oh_initial: float = math.nan
    l_oh_set_result: Any = None
    l_oh_after_set: float = math.nan
    l_oh_bad_error: Any = None  # ParamResult MAVSDK raised for the refused value, None if none
    l_oh_after_bad: float = math.nan
    unknown_get_error: Any = None  # ParamResult for a name the vehicle does not have
    final_metrics: Any = None  # telemetry.fixedwing_metrics() once settled
    final_position: Any = None
    mavsdk_log: list[str] = field(default_factory=list)
    serve_rc: int | None = None
    serve_out: str = ""
    # from the .tlog: (sim time s, message) for everything MAVSDK sent, and for
    # what the bridge sent
    sent_by_mavsdk: list[tuple[float, Any]] = field(default_factory=list)
    sent_by_bridge: list[tuple[float, Any]] = field(default_factory=list)
    texts: list[tuple[float, str]] = field(default_factory=list)  # reassembled STATUSTEXT

    def from_mavsdk(self, mtype: str) -> list[tuple[float, Any]]:
        return [(t, m) for t, m in self.sent_by_mavsdk if m.get_type() == mtype]

    def from_bridge(self, mtype: str) -> list[tuple[float, Any]]:
        return [(t, m) for t, m in self.sent_by_bridge if m.get_type() == mtype]

    def commands(self, cmd: int) -> list[tuple[float, Any]]:
        return [(t, m) for t, m in self.sent_by_mavsdk
                if m.get_type() in ("COMMAND_LONG", "COMMAND_INT") and m.command == cmd]

    def acks(self, cmd: int) -> list[int]:
        return [m.result for _, m in self.from_bridge("COMMAND_ACK") if m.command == cmd]

    def held_setpoints(self) -> list[tuple[float, float, float]]:
        """(t, altitude setpoint m MSL, airspeed setpoint m/s) from NAV_CONTROLLER_OUTPUT.

        The bridge sends alt_error = setpoint − altitude and aspd_error =
        setpoint − airspeed, so the setpoint is the latest VFR_HUD value plus the error.
        """
        out, hud = [], None
        for t, m in self.sent_by_bridge:
            if m.get_type() == "VFR_HUD":
                hud = m
            elif m.get_type() == "NAV_CONTROLLER_OUTPUT" and hud is not None:
                out.append((t, hud.alt + m.alt_error, hud.airspeed + m.aspd_error))
        return out


def _wait(what: str, pred: Any, timeout_s: float, period_s: float = 0.1) -> Any:
    deadline = time.monotonic() + timeout_s
    while True:
        value = pred()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what}: not within {timeout_s} s")
        time.sleep(period_s)


def _latest(get: Any, good: Any, timeout_s: float) -> Any:
    """``get()`` once ``good(value)`` holds, or its last value after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not good(value := get()) and time.monotonic() < deadline:
        time.sleep(0.05)
    return value


def _read_tlog(path: Path, s: Session) -> None:
    log = mavutil.mavlink_connection(str(path), dialect="common")
    chunks: dict[int, list[str]] = {}
    t0 = None
    while (m := log.recv_match()) is not None:
        if m.get_type() == "BAD_DATA":
            continue
        t0 = m._timestamp if t0 is None else t0
        t = m._timestamp - t0
        if m.get_srcSystem() == 1:
            s.sent_by_bridge.append((t, m))
            if m.get_type() == "STATUSTEXT":
                if m.id == 0:
                    s.texts.append((t, m.text))
                else:
                    chunks.setdefault(m.id, []).append(m.text)
                    if len(m.text) < 50:  # the last chunk of a text
                        s.texts.append((t, "".join(chunks.pop(m.id))))
        else:
            s.sent_by_mavsdk.append((t, m))


def _fly(tmp: Path) -> Session:
    s = Session()
    mission = tmp / "headwind.toml"
    mission.write_text(MISSION)
    tlog = tmp / "serve.tlog"
    port = free_udp_port()
    lock = threading.Lock()

    def on_log(level: Any, message: str, _file: Any, _line: int) -> bool:
        with lock:
            s.mavsdk_log.append(f"{level.name}: {message}")
        return True  # keep MAVSDK's coloured lines off the test output

    mavsdk.log_subscribe(on_log)
    drone = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    server = None
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out_path = tmp / "serve.out"
    try:
        # MAVSDK listens on loopback; the bridge sends to it.
        assert drone.add_any_connection(f"udpin://127.0.0.1:{port}") == ConnectionResult.SUCCESS
        with out_path.open("w") as out:
            server = subprocess.Popen(
                [sys.executable, "-m", "autopilot.app.cli", "serve", str(mission), "--mavlink",
                 f"udpout:127.0.0.1:{port}", "--speed", str(SPEED), "--duration", "400",
                 "--tlog", str(tlog)],
                stdout=out, stderr=subprocess.STDOUT, cwd=tmp, env=env,
            )
        system = drone.first_autopilot(20.0)
        assert system is not None, "MAVSDK found no autopilot within 20 s"
        s.connected = bool(_wait("connected", system.is_connected, 10.0))
        tel, action, param = Telemetry(system), Action(system), Param(system)
        s.position = _wait("a valid position", lambda: (
            p if math.isfinite((p := tel.position()).absolute_altitude_m) else None), 10.0)
        s.home = _wait("home position", lambda: (
            h if math.isfinite((h := tel.home()).latitude_deg) else None), 10.0)
        # armed, in air, health and mode come from 1-Hz messages (HEARTBEAT,
        # EXTENDED_SYS_STATE, SYS_STATUS): give them a few of their periods
        s.armed = _latest(tel.armed, bool, 3.0 / SPEED + 2.0)
        s.in_air = _latest(tel.in_air, bool, 3.0 / SPEED + 2.0)
        s.health = _latest(tel.health, lambda h: h.is_global_position_ok, 3.0 / SPEED + 2.0)
        s.flight_mode = tel.flight_mode()

        try:
            s.speed_result = action.set_current_speed(GROUNDSPEED_CMD_MPS)
        except ActionError as exc:
            s.speed_result = exc.result
        p = tel.position()
        s.goto_target = (p.latitude_deg + math.degrees(GOTO_AHEAD_M / 6_371_000.0),
                         p.longitude_deg)
        s.goto_start = (p.latitude_deg, p.longitude_deg)
        try:
            s.goto_result = action.goto_location(*s.goto_target, ALT_CMD_M, math.nan)
        except ActionError as exc:
            s.goto_result = exc.result

        s.l_oh_initial = param.get_param_float("L_OH")
        try:
            s.l_oh_set_result = param.set_param_float("L_OH", L_OH_NEW)
        except ParamError as exc:
            s.l_oh_set_result = exc.result
        s.l_oh_after_set = param.get_param_float("L_OH")
        try:
            param.set_param_float("L_OH", L_OH_BAD)
        except ParamError as exc:
            s.l_oh_bad_error = exc.result
        s.l_oh_after_bad = param.get_param_float("L_OH")
        try:
            param.get_param_float("NO_SUCH_PARAM")
        except ParamError as exc:
            s.unknown_get_error = exc.result

        def settled() -> bool:
            fw, pos = tel.fixedwing_metrics(), tel.position()
            s.final_metrics, s.final_position = fw, pos
            return (abs(pos.absolute_altitude_m - ALT_CMD_M) < 0.3
                    and abs(fw.groundspeed_m_s - GROUNDSPEED_CMD_MPS) < 0.2
                    and abs(fw.climb_rate_m_s) < 0.1)

        _latest(settled, bool, 40.0)  # if not settled, the tests below say what was reached
        time.sleep(2.0 / SPEED)  # a little more level flight in the log
    finally:
        if server is not None:
            server.send_signal(signal.SIGINT)
            try:
                s.serve_rc = server.wait(timeout=20)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait(timeout=5)
        drone.destroy()
        mavsdk.log_unsubscribe()
    s.serve_out = out_path.read_text()
    _read_tlog(tlog, s)
    return s


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Session]:
    yield _fly(tmp_path_factory.mktemp("mavsdk"))


def _expected_airspeed() -> float:
    """Airspeed for the commanded ground speed: flying into a headwind w, Va = Vg + w."""
    return GROUNDSPEED_CMD_MPS + HEADWIND_MPS


def test_serve_stops_cleanly(session: Session) -> None:
    assert session.serve_rc == 0, session.serve_out
    assert "stopped at t =" in session.serve_out


def test_mavsdk_discovers_the_vehicle_and_reads_telemetry(session: Session) -> None:
    s = session
    assert s.connected
    assert s.position.absolute_altitude_m == pytest.approx(H0_M, abs=2.0)
    assert s.position.relative_altitude_m == pytest.approx(
        s.position.absolute_altitude_m - s.home.absolute_altitude_m, abs=0.01)
    assert s.home.absolute_altitude_m == pytest.approx(0.0, abs=0.01)
    # a few seconds at 25 m/s from home: within 1 km of it
    assert abs(s.position.latitude_deg - s.home.latitude_deg) < 0.01
    assert abs(s.position.longitude_deg - s.home.longitude_deg) < 0.01
    assert s.armed is True and s.in_air is True
    h = s.health
    assert h.is_gyrometer_calibration_ok and h.is_accelerometer_calibration_ok
    assert h.is_global_position_ok and h.is_local_position_ok and h.is_home_position_ok
    # ArduPlane's GUIDED (custom mode 15): MAVSDK 4.1's ArduPlane table has no name for it,
    # so it says UNKNOWN (it names AUTO, RTL and LOITER: see test_serve_mavsdk_mission.py).
    assert s.flight_mode == FlightMode.UNKNOWN


def test_every_command_mavsdk_sent_got_one_ack(session: Session) -> None:
    cmds = [m for _, m in session.sent_by_mavsdk if m.get_type() in ("COMMAND_LONG",
                                                                        "COMMAND_INT")]
    acks = [m for _, m in session.from_bridge("COMMAND_ACK")]
    assert sorted(m.command for m in cmds) == sorted(a.command for a in acks)
    assert all(a.target_system == cmds[0].get_srcSystem() for a in acks)
    # for an ArduPilot vehicle MAVSDK asks for GUIDED (ArduPlane custom mode 15) before
    # goto_location, and nothing else
    modes = session.commands(M.MAV_CMD_DO_SET_MODE)
    assert [(int(m.param1) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, m.param2) for _, m in modes] == [
        (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15.0)]
    assert session.acks(M.MAV_CMD_DO_SET_MODE) == [M.MAV_RESULT_ACCEPTED]
    assert modes[0][0] <= session.commands(M.MAV_CMD_DO_REPOSITION)[0][0]
    assert not session.from_mavsdk("SET_MODE")


def test_set_current_speed_is_ground_speed_converted_with_the_wind(session: Session) -> None:
    s = session
    sent = s.commands(M.MAV_CMD_DO_CHANGE_SPEED)
    assert len(sent) == 1, sent
    t_cmd, cmd = sent[0]
    assert cmd.get_type() == "COMMAND_LONG"
    assert (cmd.param1, cmd.param2, cmd.param3, cmd.param4) == (
        1.0, GROUNDSPEED_CMD_MPS, -1.0, 0.0)  # speed type 1 = ground speed, throttle unchanged
    assert s.acks(M.MAV_CMD_DO_CHANGE_SPEED) == [M.MAV_RESULT_ACCEPTED]
    assert s.speed_result == ActionResult.SUCCESS
    va = _expected_airspeed()
    assert any(f"ground speed {GROUNDSPEED_CMD_MPS:.1f} m/s = airspeed {va:.1f} m/s" in text
               for _, text in s.texts), s.texts
    held = [v for t, _, v in s.held_setpoints() if t > t_cmd + 0.05]
    assert held and all(v == pytest.approx(va, abs=0.05) for v in held)
    before = [v for t, _, v in s.held_setpoints() if t < t_cmd]
    assert before and all(v == pytest.approx(V0_MPS, abs=0.05) for v in before)
    # and the wing then flies at the ground speed MAVSDK asked for
    fw = s.final_metrics
    assert fw.groundspeed_m_s == pytest.approx(GROUNDSPEED_CMD_MPS, abs=0.2), fw
    assert fw.airspeed_m_s == pytest.approx(va, abs=0.2), fw


def test_goto_location_flies_there_at_its_altitude(session: Session) -> None:
    s = session
    sent = s.commands(M.MAV_CMD_DO_REPOSITION)
    assert len(sent) == 1, sent
    t_cmd, cmd = sent[0]
    # COMMAND_INT, frame GLOBAL (altitude AMSL), lat/lon in degE7, z the altitude; for an
    # ArduPilot vehicle param1 (ground speed) 0 = unchanged, param4 (yaw) NaN
    assert cmd.get_type() == "COMMAND_INT"
    assert cmd.frame == M.MAV_FRAME_GLOBAL
    assert cmd.x == round(s.goto_target[0] * 1e7) and cmd.y == round(s.goto_target[1] * 1e7)
    assert cmd.z == ALT_CMD_M
    assert cmd.param1 == 0.0 and math.isnan(cmd.param4)
    assert s.acks(M.MAV_CMD_DO_REPOSITION) == [M.MAV_RESULT_ACCEPTED]
    assert s.goto_result == ActionResult.SUCCESS
    texts = " | ".join(text for _, text in s.texts)
    assert "DO_REPOSITION: to " in texts and "then loiter" in texts, texts
    # it flies towards the point: straight north (the point is 6 km ahead)
    p0, p1 = s.goto_start, s.final_position
    flown_m = (p1.latitude_deg - p0[0]) * math.radians(1.0) * 6_371_000.0
    assert flown_m > 200.0, flown_m  # (the test watches for some 15 s of simulated time)
    assert abs(p1.longitude_deg - p0[1]) * 111_000.0 * math.cos(math.radians(p0[0])) < 20.0
    held = [(t, h) for t, h, _ in s.held_setpoints() if t > t_cmd + 0.05]
    assert held and all(h == pytest.approx(ALT_CMD_M, abs=0.1) for _, h in held)

    # the climb, from the vehicle's own position reports (sim time)
    track = [(t, m.alt / 1e3, -m.vz / 100.0) for t, m in s.from_bridge("GLOBAL_POSITION_INT")]
    after = [(t, h, c) for t, h, c in track if t > t_cmd]
    assert after[0][1] == pytest.approx(H0_M, abs=2.0)
    assert after[-1][1] == pytest.approx(ALT_CMD_M, abs=0.3)
    climb_limit = ShaperParams().climb_rate_mps
    assert max(c for _, _, c in after) <= climb_limit + 0.5
    assert max(h for _, h, _ in after) <= ALT_CMD_M + 1.0  # no real overshoot
    assert s.final_position.absolute_altitude_m == pytest.approx(ALT_CMD_M, abs=0.3)


def test_param_read_write_and_refusal(session: Session) -> None:
    s = session
    assert s.l_oh_initial == pytest.approx(gain_values(default_config())["L_OH"])
    assert s.l_oh_set_result == ParamResult.SUCCESS
    assert s.l_oh_after_set == L_OH_NEW
    assert s.l_oh_bad_error is not None, "a refused value must raise ParamError\n" + "\n".join(
        s.mavsdk_log[-20:])
    assert s.l_oh_after_bad == L_OH_NEW  # the value in force is kept
    bad = [m for _, m in s.from_mavsdk("PARAM_SET") if m.param_value == L_OH_BAD]
    assert bad and all(m.param_id == "L_OH" for m in bad)
    answers = [m for _, m in s.from_bridge("PARAM_VALUE") if m.param_id == "L_OH"]
    assert all(m.param_value in (s.l_oh_initial, L_OH_NEW) for m in answers)
    assert any(f"L_OH {L_OH_BAD:g} refused" in text for _, text in s.texts)
    assert s.unknown_get_error is not None, "an unknown name must raise ParamError"


def test_refused_param_is_reported_as_out_of_range(session: Session) -> None:
    """The bridge answers a refused PARAM_SET with PARAM_ERROR (VALUE_OUT_OF_RANGE) as well as
    the old PARAM_VALUE, so MAVSDK reports the real reason at once instead of retrying."""
    assert session.l_oh_bad_error == ParamResult.VALUE_OUT_OF_RANGE
    bad = [m for _, m in session.from_mavsdk("PARAM_SET") if m.param_value == L_OH_BAD]
    assert len(bad) == 1


def test_unknown_param_is_reported_as_missing(session: Session) -> None:
    """PARAM_REQUEST_READ of an unknown name gets PARAM_ERROR (DOES_NOT_EXIST)."""
    assert session.unknown_get_error == ParamResult.DOES_NOT_EXIST


def _summary(s: Session) -> str:
    """The figures of one session, for people (``python tests/test_serve_mavsdk.py``)."""
    lines = [f"MAVSDK {mavsdk.__version__}; flywing serve at --speed {SPEED:g}"]
    acks = {m.command: m.result for _, m in s.from_bridge("COMMAND_ACK")}
    for t, m in s.sent_by_mavsdk:
        if m.get_type() in ("COMMAND_LONG", "COMMAND_INT", "PARAM_SET"):
            ack = f" -> ACK {acks.get(m.command)}" if hasattr(m, "command") else ""
            lines.append(f"  t={t:6.2f} s  MAVSDK sent {m}{ack}")
    held = s.held_setpoints()
    if held:
        lines.append(f"  setpoint held at the end: {held[-1][1]:.2f} m MSL, {held[-1][2]:.2f} m/s")
    fw = s.final_metrics
    if fw is not None:
        lines.append(f"  MAVSDK fixedwing_metrics at the end: airspeed {fw.airspeed_m_s:.2f} m/s, "
                     f"ground speed {fw.groundspeed_m_s:.2f} m/s, alt "
                     f"{fw.absolute_altitude_m:.2f} m, climb {fw.climb_rate_m_s:.3f} m/s")
    climbs = [-m.vz / 100.0 for _, m in s.from_bridge("GLOBAL_POSITION_INT")]
    lines.append(f"  max climb rate {max(climbs):.2f} m/s (shaper limit "
                 f"{ShaperParams().climb_rate_mps:g})")
    lines.append(f"  flight_mode {s.flight_mode!r}, armed {s.armed}, in_air {s.in_air}")
    lines.append(f"  L_OH: {s.l_oh_initial:g} -> set {L_OH_NEW:g}: {s.l_oh_set_result!r} -> "
                 f"{s.l_oh_after_set:g}; set {L_OH_BAD:g}: ParamError {s.l_oh_bad_error!r} "
                 f"-> {s.l_oh_after_bad:g}; unknown name: ParamError {s.unknown_get_error!r}")
    return "\n".join(lines)


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        print(_summary(_fly(Path(d))))
