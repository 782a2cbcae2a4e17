"""Failures injected into a running flight (issue #29, item 1: one fault model, two ways in):
each is the mission fault it names, a flight with failures injected live is the flight whose
mission file schedules the same faults (row for row), what is not modelled is refused naming
what is, and a ground station's MAV_CMD_INJECT_FAILURE is acknowledged, told and flown."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil

from autopilot.flight.loop import Flight
from autopilot.mission.mission import load_mission, parse_mission
from autopilot.world.failures import (
    SUPPORTED,
    Failure,
    NotModelledError,
    faults_for,
    mission_faults,
)
from autopilot.world.scenario import Fault
from autopilot.world.sensors.suite import SensorFault

REPO = Path(__file__).resolve().parents[1]
SENSORS = REPO / "missions" / "paper_sensors.toml"
mavlink = mavutil.mavlink


def test_each_failure_is_the_mission_fault_it_names() -> None:
    assert faults_for(Failure("gps", "off")) == (SensorFault("gps_dropout", 0.0),)
    assert faults_for(Failure("airspeed", "stuck")) == (SensorFault("pitot_blocked", 0.0),)
    assert faults_for(Failure("baro", "wrong")) == (SensorFault("baro_step", 0.0, value=5.0),)
    assert faults_for(Failure("baro", "wrong", value=-2.5)) == \
        (SensorFault("baro_step", 0.0, value=-2.5),)
    assert faults_for(Failure("gyro", "stuck", 2)) == (SensorFault("gyro_stuck", 0.0, axis="q"),)
    assert [getattr(f, "axis", None) for f in faults_for(Failure("gyro", "stuck"))] == \
        ["p", "q", "r"]
    assert faults_for(Failure("motor", "off")) == (Fault("throttle", 0.0, 0.0),)
    assert faults_for(Failure("servo", "off")) == (Fault("elevator", 0.0, 0.0),)
    assert faults_for(Failure("gps", "wrong")) == (SensorFault("gps_glitch", 0.0, value=50.0),)
    assert faults_for(Failure("gps", "wrong", value=-120.0)) == \
        (SensorFault("gps_glitch", 0.0, value=-120.0),)
    assert faults_for(Failure("accel", "stuck", 3)) == (
        SensorFault("accel_stuck", 0.0, axis="z"),)
    assert [getattr(f, "axis", None) for f in faults_for(Failure("accel", "stuck"))] == \
        ["x", "y", "z"]
    assert faults_for(Failure("motor", "wrong", value=0.6)) == (Fault("throttle", 0.0, 0.6),)
    assert faults_for(Failure("servo", "wrong", value=0.0)) == (Fault("elevator", 0.0, 0.0),)
    assert len(SUPPORTED) == 10


@pytest.mark.parametrize(("failure", "why"), [
    (Failure("mag", "stuck"), "mag stuck is not modelled here; what is: gps off"),
    (Failure("gps", "slow"), "gps slow is not modelled here"),
    (Failure("warp_drive", "off"), "unknown failure 'warp_drive'"),
])
def test_what_is_not_modelled_is_refused_naming_what_is(failure: Failure, why: str) -> None:
    with pytest.raises(NotModelledError, match=why):
        faults_for(failure)


@pytest.mark.parametrize(("failure", "why"), [
    (Failure("gyro", "stuck", 4), "gyro instance 4: 1, 2, 3 are p, q, r; 0 all"),
    (Failure("baro", "wrong", value=math.inf), "baro step inf m: must be finite"),
    (Failure("baro", "wrong", value=2000.0), "within ±1000 m"),
    (Failure("gps", "wrong", value=math.nan), "GPS glitch nan m: must be finite"),
    (Failure("accel", "stuck", 5), "accel instance 5: 1, 2, 3 are x, y, z; 0 all"),
    (Failure("motor", "wrong", value=1.2), r"motor wrong: its effectiveness \(param4\) must be "
     r"in \[0, 1\), got 1.2"),
])
def test_bad_values_are_refused_saying_which(failure: Failure, why: str) -> None:
    with pytest.raises(ValueError, match=why) as err:
        faults_for(failure)
    assert not isinstance(err.value, NotModelledError)


def _fly(fl: Flight, until_s: float, at: dict[int, list[Failure]] | None = None) -> list[Any]:
    """Fly ``fl`` tick by tick to ``until_s``, injecting ``at[k]`` before tick k; the rows."""
    rows = [fl.row()]
    n = round(until_s / fl.dt_s)
    while fl.sim.k < n:
        for f in (at or {}).get(fl.sim.k, []):
            fl.inject_failure(f)
        assert fl.step()
        rows.append(fl.row())
    return rows


def _same_rows(a: list[Any], b: list[Any]) -> None:
    assert len(a) == len(b)
    for i, (x, y) in enumerate(zip(a, b, strict=True)):
        same = all(p == q or (isinstance(p, float) and math.isnan(p) and math.isnan(q))
                   for p, q in zip(x, y, strict=True))
        assert same, f"row {i} differs"


def test_a_flight_with_failures_injected_live_is_the_flight_its_mission_file_schedules() -> None:
    """paper_sensors, 6 s: GPS off at 1.5 s, the motor off at 2 s (this thrust law at δT = 0
    is a windmilling brake: the wing is at its stall speed within a second), the motor back
    at 2.4 s, the GPS back at 3 s and a gyro q stuck at 4 s, injected live; then the same
    mission with the faults ``mission_faults`` makes of them: every row equal, and the events
    say each."""
    ms = load_mission(SENSORS)
    k = round(1.0 / ms.dt_s)
    plan = {round(1.5 * k): [Failure("gps", "off")], 2 * k: [Failure("motor", "off")],
            round(2.4 * k): [Failure("motor", "ok")], 3 * k: [Failure("gps", "ok")],
            4 * k: [Failure("gyro", "stuck", 2)]}
    live = Flight(ms, "ccntsm-hsmo")
    rows_live = _fly(live, 6.0, plan)
    texts = [text for _, text, _ in live.events]
    assert "failure injected: gps off (GPS dropout)" in texts
    assert "failure injected: motor off (throttle effectiveness 0)" in texts
    assert "failure ended: gps (1 sensor fault ended)" in texts
    assert "throttle restored: full effectiveness" in texts
    assert "sensor fault: gyro q stuck" in texts
    assert [f.at_s for f in live.injected] == pytest.approx([1.5, 2.0, 2.4, 4.0])
    tables = mission_faults(live.injected)
    assert tables == {
        "fault": [{"surface": "throttle", "at_s": 2.0, "effectiveness": 0.0},
                  {"surface": "throttle", "at_s": 2.4, "effectiveness": 1.0}],
        "sensor_fault": [{"kind": "gps_dropout", "at_s": 1.5,
                          "duration_s": pytest.approx(1.5)},
                         {"kind": "gyro_stuck", "at_s": 4.0, "axis": "q"}]}
    doc = tomllib.loads(SENSORS.read_text(encoding="utf-8"))
    doc["fault"] = doc.get("fault", []) + tables["fault"]
    doc["sensor_fault"] = doc.get("sensor_fault", []) + tables["sensor_fault"]
    filed = Flight(parse_mission(doc, SENSORS), "ccntsm-hsmo")
    _same_rows(rows_live, _fly(filed, 6.0))
    # the GPS was out from 1.5 to 3 s, in both
    gps = live.schema.names.index("gps_valid")
    t = [r[0] for r in rows_live]
    out = [r[gps] for r, ti in zip(rows_live, t, strict=True) if 1.6 < ti < 2.9]
    assert out and not any(out)


def test_a_sensor_failure_on_ideal_sensors_is_refused_and_changes_nothing() -> None:
    fl = Flight(load_mission(REPO / "missions" / "paper.toml"), "ccntsm-hsmo")
    for _ in range(10):
        fl.step()
    with pytest.raises(ValueError, match="sensors are ideal"):
        fl.inject_failure(Failure("gps", "off"))
    assert fl.injected == [] and fl.sim.next_sensor_fault_s == math.inf
    with pytest.raises(NotModelledError, match="mag has no modelled failure to end"):
        fl.inject_failure(Failure("mag", "ok"))
    fl.inject_failure(Failure("servo", "off"))  # a surface fails on any sensors
    fl.step()
    assert fl.plant.effectiveness() == (0.0, 1.0)


def _statustexts(msgs: list[Any]) -> list[str]:
    """The STATUSTEXTs received, each whole (MAVLink 2 splits a long one into 50-character
    chunks of one id)."""
    whole: dict[int, list[Any]] = {}
    out: list[str] = []
    for m in msgs:
        if m.get_type() != "STATUSTEXT":
            continue
        if m.id == 0:
            out.append(m.text)
        else:
            whole.setdefault(m.id, []).append(m)
    out += ["".join(c.text for c in sorted(cs, key=lambda c: c.chunk_seq))
            for cs in whole.values()]
    return out


def test_inject_failure_over_mavlink_is_acked_told_and_flown() -> None:
    """MAVSDK's failure plugin's command against `flywing serve` on paper_sensors: GPS off is
    accepted, said in STATUSTEXT and flown (no fix); a magnetometer (not modelled) is
    MAV_RESULT_UNSUPPORTED naming what is; an unknown unit number is MAV_RESULT_DENIED."""
    from test_serve import Rig, _acks

    rig = Rig(SENSORS)
    try:
        rig.run(200)
        cmd = mavlink.MAV_CMD_INJECT_FAILURE
        rig.gcs.mav.command_long_send(1, 1, cmd, 0, mavlink.FAILURE_UNIT_SENSOR_GPS,
                                      mavlink.FAILURE_TYPE_OFF, 0, 0, 0, 0, 0)
        rig.run(300, lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd)
        rig.gcs.mav.command_long_send(1, 1, cmd, 0, mavlink.FAILURE_UNIT_SENSOR_MAG,
                                      mavlink.FAILURE_TYPE_STUCK, 0, 0, 0, 0, 0)
        rig.gcs.mav.command_long_send(1, 1, cmd, 0, 55, mavlink.FAILURE_TYPE_OFF,
                                      0, 0, 0, 0, 0)
        rig.run(600)
        acks = [a.result for a in _acks(rig, cmd)]
        assert acks == [mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_UNSUPPORTED,
                        mavlink.MAV_RESULT_DENIED], acks
        texts = _statustexts(rig.msgs)
        assert any("failure injected: gps off" in t for t in texts), texts
        assert any("mag stuck refused: mag stuck is not modelled here" in t for t in texts)
        assert any("param1 (FAILURE_UNIT) 55 unknown" in t for t in texts)
        fl = rig.srv.flight
        assert fl.frame is not None and not fl.frame.gps_valid
        assert any("sensor fault: GPS dropout" in text for _, text, _ in fl.events)
    finally:
        rig.close()


def test_serve_writes_the_injected_failures_as_mission_tables_that_a_mission_accepts() -> None:
    """What `flywing serve` writes beside its tlog when failures were injected: TOML whose
    tables are mission_faults', which a mission file takes as they are."""
    from autopilot.app.serve import injected_faults_toml

    injected: list[Fault | SensorFault] = [SensorFault("pitot_blocked", 12.5, 17.5),
                                           SensorFault("baro_step", 20.0, value=3.0),
                                           Fault("elevator", 31.0, 0.0)]
    text = injected_faults_toml(injected)
    assert text.startswith("# The faults injected into a `flywing serve` flight")
    tables = tomllib.loads(text)
    assert tables == mission_faults(injected)
    doc = tomllib.loads(SENSORS.read_text(encoding="utf-8"))
    doc.update(tables)
    ms = parse_mission(doc, SENSORS)
    assert [(f.kind, f.at_s, f.duration_s, f.value) for f in ms.sensors.faults] == [
        ("pitot_blocked", 12.5, 17.5, 0.0), ("baro_step", 20.0, math.inf, 3.0)]
    assert ms.faults[-1] == Fault("elevator", 31.0, 0.0)


def _param_values(rig: Any, name: str) -> list[float]:
    return [m.param_value for m in rig.msgs if m.get_type() == "PARAM_VALUE"
            and m.param_id == name]


def test_sim_parameters_set_faults_live_and_refuse_bad_values() -> None:
    """ArduPilot-SITL-named parameters over PARAM_SET (MAVProxy's `param set`): the engine's
    and the elevator's effectiveness, the GPS disabled and back, the pitot failed; each is
    the mission fault it names, from that moment; a value that is no flag, out of range or
    impossible (a GPS on ideal sensors) is refused, and the value stays."""
    from test_serve import Rig

    rig = Rig(SENSORS)
    try:
        rig.run(200)
        send = rig.gcs.mav.param_set_send
        send(1, 1, b"SIM_ENGINE_MUL", 0.5, mavlink.MAV_PARAM_TYPE_REAL32)
        send(1, 1, b"SIM_GPS_DISABLE", 1.0, mavlink.MAV_PARAM_TYPE_REAL32)
        send(1, 1, b"SIM_ARSPD_FAIL", 0.5, mavlink.MAV_PARAM_TYPE_REAL32)  # not a flag
        send(1, 1, b"SIM_ELEV_EFF", 1.5, mavlink.MAV_PARAM_TYPE_REAL32)  # out of range
        rig.run(300)
        fl = rig.srv.flight
        assert fl.plant.effectiveness() == (1.0, 0.5)
        assert fl.frame is not None and not fl.frame.gps_valid
        assert [type(f).__name__ for f in fl.injected] == ["Fault", "SensorFault"]
        assert _param_values(rig, "SIM_ENGINE_MUL")[-1] == pytest.approx(0.5)
        assert _param_values(rig, "SIM_GPS_DISABLE")[-1] == 1.0
        assert _param_values(rig, "SIM_ARSPD_FAIL")[-1] == 0.0
        assert _param_values(rig, "SIM_ELEV_EFF")[-1] == 1.0
        texts = _statustexts(rig.msgs)
        assert any("SIM_ARSPD_FAIL must be 0 or 1, got 0.5" in t for t in texts), texts
        assert any("SIM_ELEV_EFF" in t and "1.5" in t for t in texts), texts
        send(1, 1, b"SIM_GPS_DISABLE", 0.0, mavlink.MAV_PARAM_TYPE_REAL32)
        send(1, 1, b"SIM_ENGINE_MUL", 1.0, mavlink.MAV_PARAM_TYPE_REAL32)
        rig.run(1500)
        assert fl.frame.gps_valid and fl.plant.effectiveness() == (1.0, 1.0)
        gps = fl.injected[1]
        assert isinstance(gps, SensorFault) and gps.duration_s == pytest.approx(0.3, abs=0.05)
    finally:
        rig.close()
    ideal = Rig()
    try:
        ideal.run(200)
        ideal.gcs.mav.param_set_send(1, 1, b"SIM_GPS_DISABLE", 1.0,
                                     mavlink.MAV_PARAM_TYPE_REAL32)
        ideal.run(300)
        assert _param_values(ideal, "SIM_GPS_DISABLE")[-1] == 0.0
        assert any("sensors are ideal" in t for t in _statustexts(ideal.msgs))
        assert ideal.srv.flight.injected == []
    finally:
        ideal.close()


def test_sim_wind_parameters_set_the_wind_live_and_the_mission_tables_fly_it_again() -> None:
    """SIM_WIND_DIR 270 then SIM_WIND_SPD 6 over PARAM_SET: a steady wind from the west
    (6 m/s toward the east, the truth's) from that tick, read back as set; SIM_WIND_TURB 2:
    Milspec turbulence from then; bad values refused and nothing changed.  The terms serve
    writes as [[wind]] tables, added to the mission file, fly row for row the flight that
    has them injected live at their ticks."""
    from test_serve import Rig

    from autopilot.app.serve import injected_faults_toml

    rig = Rig(SENSORS)
    try:
        rig.run(500)
        send = rig.gcs.mav.param_set_send
        send(1, 1, b"SIM_WIND_DIR", 270.0, mavlink.MAV_PARAM_TYPE_REAL32)
        send(1, 1, b"SIM_WIND_SPD", 6.0, mavlink.MAV_PARAM_TYPE_REAL32)
        send(1, 1, b"SIM_WIND_SPD", 40.0, mavlink.MAV_PARAM_TYPE_REAL32)  # out of range
        send(1, 1, b"SIM_WIND_TURB", 2.5, mavlink.MAV_PARAM_TYPE_REAL32)  # no severity
        rig.run(1000)
        fl = rig.srv.flight
        # (the mission's own wind is its along-path headwind: north-south on this heading)
        assert fl.sim.scenario.steady_wind_ne(fl.t_s) == pytest.approx((0.0, 6.0), abs=1e-12)
        assert fl.plant.truth().wind_e_mps == pytest.approx(6.0, abs=1e-6)
        assert _param_values(rig, "SIM_WIND_DIR")[-1] == pytest.approx(270.0)
        assert _param_values(rig, "SIM_WIND_SPD")[-1] == pytest.approx(6.0)
        assert _param_values(rig, "SIM_WIND_TURB")[-1] == 0.0
        texts = _statustexts(rig.msgs)
        assert any("SIM_WIND_SPD must be in [0, 15] m/s, got 40" in t for t in texts), texts
        assert any("SIM_WIND_TURB must be a whole severity" in t for t in texts), texts
        send(1, 1, b"SIM_WIND_TURB", 2.0, mavlink.MAV_PARAM_TYPE_REAL32)
        rig.run(1000)
        assert fl.sim.scenario.turbulence_at(fl.t_s) == (2, 6.0)
        assert any(text == "turbulence from now: Milspec severity 2 (wind at 6 m 6 m/s)"
                   for _, text, _ in fl.events)
        wind = fl.sim.injected_wind
        until_s = fl.t_s
        toml_text = injected_faults_toml(fl.injected, wind)
    finally:
        rig.close()
    assert [w.kind for w in wind] == ["step", "step", "turbulence"]
    assert wind[0].ned_mps == (0.0, 0.0, 0.0)  # (the direction, with no wind yet)
    assert wind[1].ned_mps == pytest.approx((0.0, 6.0, 0.0), abs=1e-12)
    tables = tomllib.loads(toml_text)
    assert [t["kind"] for t in tables["wind"]] == ["step", "step", "turbulence"]
    doc = tomllib.loads(SENSORS.read_text(encoding="utf-8"))
    doc["wind"] = doc.get("wind", []) + tables["wind"]
    # the mission's terms, then the served flight's: one flight, flown live and from the file
    live_doc = tomllib.loads(SENSORS.read_text(encoding="utf-8"))
    k = {round(w.at_s / load_mission(SENSORS).dt_s): w for w in wind}

    def fly(fl: Flight, live_terms: dict[int, Any]) -> list[Any]:
        rows = [fl.row()]
        n = round(until_s / fl.dt_s)
        while fl.sim.k < n:
            if fl.sim.k in live_terms:
                fl.inject_wind(live_terms[fl.sim.k])
            assert fl.step()
            rows.append(fl.row())
        return rows

    live = fly(Flight(parse_mission(live_doc, SENSORS), "ccntsm-hsmo"), k)
    filed = fly(Flight(parse_mission(doc, SENSORS), "ccntsm-hsmo"), {})
    _same_rows(live, filed)


def test_a_gps_glitch_injected_live_moves_the_estimate_and_ends_and_replays() -> None:
    """MAV_CMD_INJECT_FAILURE GPS WRONG (p4 80 m) on paper_sensors: every fix 80 m north, so
    the estimate's position is 80 m north of the truth (within the GPS's error); then
    SIM_GPS_GLITCH_E 60 makes it 80 m north and 60 m east, both read back; SIM_GPS_GLITCH_N
    and _E at 0 end it.  The glitches are written as [[sensor_fault]] tables a mission
    takes."""
    from test_serve import Rig

    from autopilot.app.serve import injected_faults_toml
    from autopilot.core.frames import EARTH_R_M

    def offset(fl: Flight) -> tuple[float, float]:
        es, tr = fl.estimate, fl.measurement
        return ((es.lat_rad - tr.lat_rad) * EARTH_R_M,
                (es.lon_rad - tr.lon_rad) * EARTH_R_M * math.cos(tr.lat_rad))

    rig = Rig(SENSORS)
    try:
        rig.run(500)
        fl = rig.srv.flight
        before = offset(fl)
        assert math.hypot(*before) < 20.0
        cmd = mavlink.MAV_CMD_INJECT_FAILURE
        rig.gcs.mav.command_long_send(1, 1, cmd, 0, mavlink.FAILURE_UNIT_SENSOR_GPS,
                                      mavlink.FAILURE_TYPE_WRONG, 0, 80.0, 0, 0, 0)
        rig.run(1000)
        n, e = offset(fl)
        assert abs(n - before[0] - 80.0) < 3.0 and abs(e - before[1]) < 3.0, (n, e)
        rig.gcs.mav.param_set_send(1, 1, b"SIM_GPS_GLITCH_E", 60.0,
                                   mavlink.MAV_PARAM_TYPE_REAL32)
        rig.run(1000)
        n, e = offset(fl)
        assert abs(n - before[0] - 80.0) < 3.0 and abs(e - before[1] - 60.0) < 3.0, (n, e)
        assert _param_values(rig, "SIM_GPS_GLITCH_E")[-1] == pytest.approx(60.0)
        rig.gcs.mav.param_request_read_send(1, 1, b"SIM_GPS_GLITCH_N", -1)
        rig.run(300)
        assert _param_values(rig, "SIM_GPS_GLITCH_N")[-1] == pytest.approx(80.0)
        for name in (b"SIM_GPS_GLITCH_N", b"SIM_GPS_GLITCH_E"):
            rig.gcs.mav.param_set_send(1, 1, name, 0.0, mavlink.MAV_PARAM_TYPE_REAL32)
        rig.run(1000)
        assert math.hypot(*offset(fl)) < 20.0
        assert fl.sim.active_sensor_fault("gps_glitch") is None
        injected = list(fl.injected)
    finally:
        rig.close()
    glitches = [(f.value, f.east_m) for f in injected if isinstance(f, SensorFault)]
    assert glitches == [(80.0, 0.0), (80.0, 60.0), (0.0, 60.0)]
    tables = tomllib.loads(injected_faults_toml(injected))
    doc = tomllib.loads(SENSORS.read_text(encoding="utf-8"))
    doc["sensor_fault"] = doc.get("sensor_fault", []) + tables["sensor_fault"]
    ms = parse_mission(doc, SENSORS)
    assert [(f.value, f.east_m) for f in ms.sensors.faults if f.kind == "gps_glitch"] == \
        glitches


def test_sim_noise_scale_scales_the_noise_live_and_replays_as_a_mission_table() -> None:
    """SIM_NOISE_SCALE 3 over PARAM_SET on paper_sensors: the suite flies ×3 noise from that
    tick and the parameter reads 3; back to 1 ends it; a bad value is refused; on ideal
    sensors it is refused saying so.  The injection is a [[sensor_fault]] noise_scale table
    that a mission takes."""
    from test_serve import Rig

    from autopilot.app.serve import injected_faults_toml
    from autopilot.tick.sensors import S_LIVE

    rig = Rig(SENSORS)
    try:
        rig.run(300)
        send = rig.gcs.mav.param_set_send
        send(1, 1, b"SIM_NOISE_SCALE", 3.0, mavlink.MAV_PARAM_TYPE_REAL32)
        send(1, 1, b"SIM_NOISE_SCALE", 12.0, mavlink.MAV_PARAM_TYPE_REAL32)  # out of range
        rig.run(300)
        fl = rig.srv.flight
        assert fl.sim.suite is not None and fl.sim.suite.vec[S_LIVE] == 3.0
        assert _param_values(rig, "SIM_NOISE_SCALE")[-1] == pytest.approx(3.0)
        assert any("SIM_NOISE_SCALE must be in [0, 10]" in t for t in _statustexts(rig.msgs))
        send(1, 1, b"SIM_NOISE_SCALE", 1.0, mavlink.MAV_PARAM_TYPE_REAL32)
        rig.run(300)
        assert fl.sim.suite.vec[S_LIVE] == 1.0
        injected = list(fl.injected)
    finally:
        rig.close()
    assert [(f.kind, f.value) for f in injected if isinstance(f, SensorFault)] == [
        ("noise_scale", 3.0)]
    tables = tomllib.loads(injected_faults_toml(injected))
    assert tables["sensor_fault"][0]["scale"] == 3.0
    doc = tomllib.loads(SENSORS.read_text(encoding="utf-8"))
    doc["sensor_fault"] = doc.get("sensor_fault", []) + tables["sensor_fault"]
    assert parse_mission(doc, SENSORS).sensors.faults[-1].kind == "noise_scale"
    ideal = Rig()
    try:
        ideal.run(200)
        ideal.gcs.mav.param_set_send(1, 1, b"SIM_NOISE_SCALE", 2.0,
                                     mavlink.MAV_PARAM_TYPE_REAL32)
        ideal.run(300)
        assert _param_values(ideal, "SIM_NOISE_SCALE")[-1] == 1.0
        assert any("sensors are ideal" in t for t in _statustexts(ideal.msgs))
    finally:
        ideal.close()


def test_sim_arspd_failp_makes_the_pitot_read_a_pressure_and_replays() -> None:
    """SIM_ARSPD_FAILP 150 over PARAM_SET on paper_sensors: the pitot reads √(2·150/ρ)
    (≈ 15.4 m/s while 25 m/s are flown).  It disagrees with the synthetic airspeed (GPS
    velocity less the wind) by more than 8 m/s: not fused, and declared failed 0.3 s later —
    before that gate the estimate followed it and the law dived out of the envelope in 0.7 s.
    The flight goes on on the synthetic airspeed; the parameter reads 150; 0 lets the pitot
    read again and it is taken back; the injection is a pitot_blocked table with its
    pressure."""
    from test_serve import Rig

    from autopilot.app.serve import injected_faults_toml

    rig = Rig(SENSORS)
    try:
        rig.run(300)
        rig.gcs.mav.param_set_send(1, 1, b"SIM_ARSPD_FAILP", 150.0,
                                   mavlink.MAV_PARAM_TYPE_REAL32)
        rig.run(200)
        fl = rig.srv.flight
        assert fl.frame is not None
        assert fl.frame.pitot_v_mps == pytest.approx(math.sqrt(300.0 / fl.measurement.rho_kgm3),
                                                     rel=1e-3)
        assert _param_values(rig, "SIM_ARSPD_FAILP")[-1] == pytest.approx(150.0)
        rig.run(300)
        assert fl.estimator is not None and fl.estimator.pitot_failed
        said = [text for t, text, _ in fl.events if "disagrees with the GPS velocity" in text]
        assert len(said) == 1 and said[0].startswith("pitot reading 15.4 m/s"), said
        rig.run(10_000)
        assert fl.diverged is None and abs(fl.estimate.v_mps - fl.measurement.v_mps) < 4.0
        rig.gcs.mav.param_set_send(1, 1, b"SIM_ARSPD_FAILP", 0.0,
                                   mavlink.MAV_PARAM_TYPE_REAL32)
        rig.run(1000)
        assert abs(fl.frame.pitot_v_mps - fl.measurement.v_mps) < 3.0
        assert not fl.estimator.pitot_failed
        injected = list(fl.injected)
    finally:
        rig.close()
    tables = tomllib.loads(injected_faults_toml(injected))
    assert tables["sensor_fault"][0]["pressure_pa"] == 150.0
    doc = tomllib.loads(SENSORS.read_text(encoding="utf-8"))
    doc["sensor_fault"] = doc.get("sensor_fault", []) + tables["sensor_fault"]
    blocked = parse_mission(doc, SENSORS).sensors.faults[-1]
    assert (blocked.kind, blocked.value) == ("pitot_blocked", 150.0)


def test_sim_state_streams_the_truth_beside_the_estimate() -> None:
    """On realistic sensors serve reports what the vehicle estimates (GLOBAL_POSITION_INT,
    ATTITUDE) and streams the simulator's truth as SIM_STATE (issue #29, item 3): its
    quaternion is its Euler angles, and a ground-side test can score the estimate by it."""
    from test_serve import Rig

    rig = Rig(SENSORS)
    try:
        rig.run(3000)
        fl = rig.srv.flight
        sims = [m for m in rig.msgs if m.get_type() == "SIM_STATE"]
        gpis = [m for m in rig.msgs if m.get_type() == "GLOBAL_POSITION_INT"]
        assert len(sims) >= 20 and gpis
        s, g = sims[-1], gpis[-1]
        w, x, y, z = s.q1, s.q2, s.q3, s.q4
        assert w * w + x * x + y * y + z * z == pytest.approx(1.0, abs=1e-6)
        assert math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)) == \
            pytest.approx(s.roll, abs=1e-5)
        assert math.asin(2 * (w * y - z * x)) == pytest.approx(s.pitch, abs=1e-5)
        assert math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)) == \
            pytest.approx(s.yaw, abs=1e-5)
        truth, est = fl.measurement, fl.estimate
        assert s.alt == pytest.approx(truth.h_m, abs=0.3)  # (a few ticks apart)
        # (sent up to one SIM_STATE period, 0.1 s, before: 2.5 m at 25 m/s north, 1e-7° ≈ 1 cm)
        assert s.lat_int == pytest.approx(math.degrees(truth.lat_rad) * 1e7, abs=300)
        assert g.alt / 1000.0 == pytest.approx(est.h_m, abs=0.3)
        assert est.h_m != truth.h_m and abs(est.h_m - truth.h_m) < 3.0
        assert s.zacc == pytest.approx(-9.8, abs=1.0)  # level flight: the specific force
    finally:
        rig.close()


def test_a_failed_sensor_is_unhealthy_in_sys_status_and_the_gps_loses_its_fix() -> None:
    """The pitot stuck, then the GPS off, injected over MAVLink on paper_sensors: SYS_STATUS
    clears the differential pressure's health bit once the estimator declares the pitot
    failed (here after the throttle fault at 15 s moves the ground speed) and the GPS's at
    once; GPS_RAW_INT has no fix; both come back with type OK."""
    from test_serve import Rig

    gps_bit = mavlink.MAV_SYS_STATUS_SENSOR_GPS
    pitot_bit = mavlink.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
    cmd = mavlink.MAV_CMD_INJECT_FAILURE

    def health(rig: Any) -> int:
        return int(rig.last["SYS_STATUS"].onboard_control_sensors_health)

    rig = Rig(SENSORS)
    try:
        rig.run(1500)
        assert health(rig) & gps_bit and health(rig) & pitot_bit
        assert rig.last["GPS_RAW_INT"].fix_type == mavlink.GPS_FIX_TYPE_3D_FIX
        rig.gcs.mav.command_long_send(1, 1, cmd, 0, mavlink.FAILURE_UNIT_SENSOR_AIRSPEED,
                                      mavlink.FAILURE_TYPE_STUCK, 0, 0, 0, 0, 0)
        fl = rig.srv.flight
        declared = rig.run(25000, lambda m: m.get_type() == "SYS_STATUS"
                           and not m.onboard_control_sensors_health & pitot_bit)
        assert declared is not None, [e for e in fl.events if "pitot" in e[1]]
        assert fl.estimator is not None and fl.estimator.pitot_failed
        rig.gcs.mav.command_long_send(1, 1, cmd, 0, mavlink.FAILURE_UNIT_SENSOR_GPS,
                                      mavlink.FAILURE_TYPE_OFF, 0, 0, 0, 0, 0)
        rig.run(1500)
        assert fl.frame is not None and not fl.frame.gps_valid
        assert not health(rig) & gps_bit
        raw = rig.last["GPS_RAW_INT"]
        assert raw.fix_type == mavlink.GPS_FIX_TYPE_NO_FIX and raw.satellites_visible == 0
        for unit in (mavlink.FAILURE_UNIT_SENSOR_GPS, mavlink.FAILURE_UNIT_SENSOR_AIRSPEED):
            rig.gcs.mav.command_long_send(1, 1, cmd, 0, unit, mavlink.FAILURE_TYPE_OK,
                                          0, 0, 0, 0, 0)
        rig.run(3000)
        assert health(rig) & gps_bit and health(rig) & pitot_bit
        assert rig.last["GPS_RAW_INT"].fix_type == mavlink.GPS_FIX_TYPE_3D_FIX
    finally:
        rig.close()


def test_the_position_uncertainty_grows_on_the_link_while_dead_reckoning() -> None:
    """ESTIMATOR_STATUS streams the estimate's horizontal accuracy: the GPS's stationary error
    (its Gauss–Markov drift's σ, per axis) with a fix, the GPS's and the reckoning's (1 m/s)
    together once SIM_GPS_DISABLE is 1 — POS_HORIZ_ABS cleared meanwhile — and the GPS's
    again when it is back; GPS_RAW_INT's h_acc is the receiver's while it has a fix."""
    from test_serve import Rig

    from autopilot.world.sensors.presets import SensorSpec

    spec = SensorSpec()
    gps_sigma = spec.gps_sigma_ne_m / math.sqrt(1.0 - math.exp(-2.0 / spec.gps_gm_tau_s))
    absolute = mavlink.ESTIMATOR_POS_HORIZ_ABS

    def status(rig: Any) -> Any:
        m = rig.run(2000, lambda m: m.get_type() == "ESTIMATOR_STATUS")
        assert m is not None, "no ESTIMATOR_STATUS within 2 s"
        return m

    rig = Rig(SENSORS)
    try:
        rig.run(1500)
        first = status(rig)
        assert first.pos_horiz_accuracy == pytest.approx(gps_sigma, rel=1e-6)
        assert first.flags & absolute
        assert rig.last["GPS_RAW_INT"].h_acc == round(gps_sigma * 1000.0)
        rig.gcs.mav.param_set_send(1, 1, b"SIM_GPS_DISABLE", 1.0,
                                   mavlink.MAV_PARAM_TYPE_REAL32)
        rig.run(10_000)
        fl = rig.srv.flight
        assert fl.estimator is not None and fl.estimator.dead_reckoning
        reckoned_s = fl.estimator.position_sigma_m  # (1 m/s: the seconds reckoned)
        later = status(rig)
        assert not later.flags & absolute
        assert 9.0 < reckoned_s < 10.5
        assert later.pos_horiz_accuracy > math.hypot(gps_sigma, reckoned_s)
        assert later.pos_horiz_accuracy < math.hypot(gps_sigma, reckoned_s + 2.1)
        assert rig.last["GPS_RAW_INT"].h_acc == 0  # (no fix: nothing the receiver knows)
        rig.gcs.mav.param_set_send(1, 1, b"SIM_GPS_DISABLE", 0.0,
                                   mavlink.MAV_PARAM_TYPE_REAL32)
        rig.run(2000)
        back = status(rig)
        assert back.flags & absolute
        assert back.pos_horiz_accuracy == pytest.approx(gps_sigma, rel=1e-6)
    finally:
        rig.close()


def test_gps_off_for_a_minute_on_a_survey_leg_is_dead_reckoned() -> None:
    """The survey (5 m/s crosswind, turbulence, realistic sensors) with the GPS off for 60 s
    from 75 s, on its third leg (south along east = 200 m): the estimator dead-reckons on
    the air velocity and the wind it estimated — its position error stays ≤ 100 m, the wing
    within 300 m of its track (the issue's marks); the GPS is back within 5 s of its return,
    and the position then moves by less than the uncertainty the estimator gave it."""
    from autopilot.core.frames import EARTH_R_M

    path = REPO / "missions" / "long" / "survey.toml"
    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    doc["mission"]["duration_s"] = 145.0
    doc["sensor_fault"] = [{"kind": "gps_dropout", "at_s": 75.0, "duration_s": 60.0}]
    fl = Flight(parse_mission(doc, path), "ccntsm-hsmo")
    lat0, lon0, _ = fl.plant.home
    err, off_track, reckoned = 0.0, 0.0, 0
    n = round(145.0 / fl.dt_s)
    while fl.sim.k < n:
        if fl.burst_reason():
            assert fl.step()
        else:
            assert fl.step_burst(min(50, n - fl.sim.k))
        if 75.2 < fl.sim.t_s < 135.0:
            assert fl.estimator is not None and fl.estimator.dead_reckoning
            reckoned += 1
            tr, es = fl.measurement, fl.estimate
            err = max(err, math.hypot((es.lat_rad - tr.lat_rad) * EARTH_R_M,
                                      (es.lon_rad - tr.lon_rad) * EARTH_R_M
                                      * math.cos(tr.lat_rad)))
            north = (tr.lat_rad - lat0) * EARTH_R_M
            if 100.0 < north < 1400.0:  # (on the leg, not in its turns)
                east = (tr.lon_rad - lon0) * EARTH_R_M * math.cos(lat0)
                off_track = max(off_track, abs(east - 200.0))
    assert reckoned > 100
    assert err <= 100.0 and off_track <= 300.0, (err, off_track)
    back = [(t, text) for t, text, _ in fl.events if text.startswith("GPS back after")]
    assert len(back) == 1 and 135.0 <= back[0][0] <= 140.0, back
    moved, sigma = (float(x) for x in re.findall(r"moved (\d+) m \(its uncertainty (\d+) m",
                                                 back[0][1])[0])
    assert moved <= sigma, back
    assert fl.estimator is not None and not fl.estimator.dead_reckoning


@pytest.mark.parametrize("controller", ["ccntsm-hsmo", "tecs"])
@pytest.mark.parametrize(("mission", "seconds", "bound"), [
    # the survey: turbulence and a steady 5 m/s crosswind, level flight and turns
    ("long/survey.toml", 150.0, 2.0),
    # paper_sensors: the paper's 3 sin(t) headwind, a gust no sensor but the pitot sees (its
    # RMS, 2.12 m/s, is the synthetic airspeed's floor), and climbs (a blocked tube's reading
    # moves with the density: the detector judges its dynamic pressure)
    ("paper_sensors.toml", 65.0, 2.5),
])
def test_a_blocked_pitot_is_detected_and_flown_on_a_synthetic_airspeed(
        controller: str, mission: str, seconds: float, bound: float) -> None:
    """The pitot blocked at 20 s: declared failed within 5 s, and never cleared while it is
    blocked; the synthetic airspeed (GPS velocity less the wind vector estimated before)
    within ``bound`` m/s RMS of the truth after that, the flight completed, and the true
    airspeed error to the reference within ``bound`` m/s RMS, for the paper's law and TECS."""
    path = REPO / "missions" / mission
    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    doc["mission"]["duration_s"] = seconds
    doc["sensor_fault"] = [{"kind": "pitot_blocked", "at_s": 20.0}]
    fl = Flight(parse_mission(doc, path), controller)
    n = round(seconds / fl.dt_s)
    detected, cleared, syn, e_v = None, False, [], []
    while fl.sim.k < n:
        assert fl.step() if fl.burst_reason() else fl.step_burst(min(20, n - fl.sim.k))
        est = fl.estimator
        assert est is not None
        if detected is None and est.pitot_failed:
            detected = fl.t_s
        elif detected is not None:
            cleared |= not est.pitot_failed
            syn.append(fl.estimate.v_mps - fl.measurement.v_mps)
            e_v.append(fl.measurement.v_mps - fl.ref.v_mps)
    assert detected is not None and 20.0 < detected <= 25.0, detected
    assert not cleared
    rms = float(np.sqrt(np.mean(np.square(syn))))
    rms_e_v = float(np.sqrt(np.mean(np.square(e_v))))
    assert rms <= bound and rms_e_v <= bound, (rms, rms_e_v)
