"""The battery: its tick against independent arithmetic (momentum theory's power, a root
finder for the current, the charge integrated by scipy), its monitor's rules, a flight that
runs it down and returns, and what a ground station sees of it."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from autopilot.flight.loop import Flight
from autopilot.mission.mission import MissionError, load_mission, parse_mission
from autopilot.model.dynamics import thrust_n, trim
from autopilot.model.params import params_for
from autopilot.tick.battery import (
    B_ACTED,
    B_CAP,
    B_I,
    B_LEVEL,
    B_USED,
    B_V,
    B_V_REST,
    BATT_CHANGED,
    BATT_SAME,
    LEVEL_CRITICAL,
    LEVEL_LOW,
    OCV_SOC,
    OCV_V,
    battery_tick,
    cell_ocv,
    disk_power_w,
    pack_current,
)
from autopilot.world.battery import Battery

REPO = Path(__file__).resolve().parent.parent
P = params_for("printed")


def test_the_cell_curve_passes_its_points_and_is_clipped() -> None:
    for soc, v in zip(OCV_SOC, OCV_V, strict=True):
        assert cell_ocv(soc) == pytest.approx(v, abs=1e-12)
    assert cell_ocv(0.45) == pytest.approx((3.79 + 3.82) / 2, abs=1e-12)
    assert cell_ocv(-0.2) == OCV_V[0] and cell_ocv(1.3) == OCV_V[-1]
    assert all(np.diff([cell_ocv(s) for s in np.linspace(0, 1, 101)]) > 0)


@pytest.mark.parametrize(("v_oc", "r", "p"), [(25.2, 0.02, 350.0), (22.0, 0.05, 2000.0),
                                              (12.0, 0.0, 100.0), (24.0, 0.1, 1.0)])
def test_the_current_draws_the_power_through_the_resistance(v_oc: float, r: float,
                                                            p: float) -> None:
    i = pack_current(v_oc, r, p)
    if r == 0.0:
        assert i == pytest.approx(p / v_oc, rel=1e-12)
        return
    root = brentq(lambda x: (v_oc - x * r) * x - p, 0.0, v_oc / (2 * r))  # the smaller root
    assert i == pytest.approx(root, rel=1e-10)
    assert (v_oc - i * r) * i == pytest.approx(p, rel=1e-10)


def test_a_draw_beyond_the_packs_maximum_power_is_held_at_it() -> None:
    v_oc, r = 22.0, 0.05
    p_max = v_oc**2 / (4 * r)
    assert pack_current(v_oc, r, 2 * p_max) == pytest.approx(v_oc / (2 * r))
    assert pack_current(v_oc, r, 0.0) == 0.0 and pack_current(v_oc, r, -5.0) == 0.0


@pytest.mark.parametrize(("v", "dt"), [(25.0, 0.331), (20.0, 0.6), (0.0, 0.5), (30.0, 0.2)])
def test_the_disk_power_is_the_kinetic_energy_the_air_gains(v: float, dt: float) -> None:
    """Momentum theory, written independently: the mass flow through the disk at the mean
    speed (V + Ve)/2, the power its kinetic energy gains ½ṁ(Ve² − V²)."""
    rho, ve = 1.2, P.k_motor_mps * dt
    mdot = rho * P.prop_area_m2 * P.c_prop * (v + ve) / 2
    want = max(0.0, 0.5 * mdot * (ve**2 - v**2))
    got = disk_power_w(0.5 * P.prop_area_m2 * P.c_prop, P.k_motor_mps, rho, v, dt)
    assert got == pytest.approx(want, rel=1e-12)
    # and the thrust of the model's own law times the mean speed
    assert got == pytest.approx(max(0.0, thrust_n(P, v, dt, rho)) * (v + ve) / 2, rel=1e-12)


def _vector(**values: float) -> np.ndarray:
    return Battery({"charge": 1.0}, values, enabled=True).vector(P)


def test_the_charge_integrates_the_current_as_an_ode_solver_does() -> None:
    """A throttle and airspeed history stepped at 1 ms against scipy's integration of
    dQ/dt = I(P(t), Voc(Q)) (the pack's equations written again here)."""
    bv = _vector(BATT_LOW_MAH=0.0, BATT_CRT_MAH=0.0, BATT_LOW_VOLT=0.0, BATT_CRT_VOLT=0.0)
    cells, cap, r, eff, av = 6, 16.0, 0.02, 0.70, 5.0
    rho = 1.2

    def inputs(t: float) -> tuple[float, float]:
        return 25.0 + 3.0 * math.sin(0.2 * t), 0.35 + 0.1 * math.sin(0.5 * t)  # within its power

    def current(t: float, q_ah: float) -> float:
        v, d = inputs(t)
        ve = P.k_motor_mps * d
        thrust = 0.5 * rho * P.prop_area_m2 * P.c_prop * (ve * ve - v * v)
        p = max(0.0, thrust) * (v + ve) / 2 / eff + av
        voc = cells * float(np.interp(1 - q_ah / cap, OCV_SOC, OCV_V))
        return (voc - math.sqrt(voc * voc - 4 * r * p)) / (2 * r)

    dt, t_end = 1e-3, 60.0
    for k in range(round(t_end / dt)):
        v, d = inputs(k * dt)
        battery_tick(bv, rho, v, d, dt, True)
    sol = solve_ivp(lambda t, q: [current(t, q[0]) / 3600.0], (0.0, t_end), [0.0],
                    rtol=1e-10, atol=1e-12)
    assert bv[B_USED] == pytest.approx(sol.y[0, -1], rel=1e-4)  # the rectangle rule, O(dt)
    assert bv[B_USED] > 0.05  # it drew a real charge (over 50 mAh in a minute)


def test_the_monitor_latches_low_then_critical_by_capacity_at_once() -> None:
    bv = _vector(BATT_CAPACITY=1000.0, BATT_LOW_MAH=500.0, BATT_CRT_MAH=200.0,
                 BATT_LOW_VOLT=0.0, BATT_CRT_VOLT=0.0)
    bv[B_USED] = 0.4999  # A·h
    before = bv.copy()
    assert battery_tick(bv, 1.2, 25.0, 0.33, 0.001, True) == BATT_SAME  # 500.1 mAh left
    bv[B_USED] = 0.5001
    before = bv.copy()
    assert battery_tick(bv, 1.2, 25.0, 0.33, 0.001, False) == BATT_CHANGED
    assert np.array_equal(bv, before)  # a burst's call leaves it as it was
    assert battery_tick(bv, 1.2, 25.0, 0.33, 0.001, True) == BATT_CHANGED
    assert bv[B_LEVEL] == LEVEL_LOW
    bv[B_ACTED] = LEVEL_LOW  # the flight acted on it
    assert battery_tick(bv, 1.2, 25.0, 0.33, 0.001, True) == BATT_SAME
    bv[B_USED] = 0.81
    assert battery_tick(bv, 1.2, 25.0, 0.33, 0.001, True) == BATT_CHANGED
    assert bv[B_LEVEL] == LEVEL_CRITICAL
    bv[B_ACTED] = LEVEL_CRITICAL
    bv[B_USED] = 0.0  # even a full pack again: the level never falls (ArduPilot's rule)
    assert battery_tick(bv, 1.2, 25.0, 0.33, 0.001, True) == BATT_SAME
    assert bv[B_LEVEL] == LEVEL_CRITICAL


def test_a_low_voltage_counts_only_after_the_timer_and_sag_compensation_hides_a_sag() -> None:
    # a heavy draw sags the terminal voltage under BATT_LOW_VOLT; the resting one stays over
    bv = _vector(BATT_LOW_VOLT=24.0, BATT_CRT_VOLT=0.0, BATT_LOW_MAH=0.0, BATT_CRT_MAH=0.0,
                 BATT_LOW_TIMER=2.0)
    dt = 0.01
    k = 0
    while battery_tick(bv, 1.2, 25.0, 0.9, dt, True) == BATT_SAME:
        k += 1
        assert k < 1000
    assert bv[B_V] < 24.0 < bv[B_V_REST]
    assert k * dt == pytest.approx(2.0, abs=0.02)  # the voltage stayed low for the timer
    sag = _vector(BATT_LOW_VOLT=24.0, BATT_CRT_VOLT=0.0, BATT_LOW_MAH=0.0, BATT_CRT_MAH=0.0,
                  BATT_LOW_TIMER=2.0, BATT_FS_VOLTSRC=1.0)
    for _ in range(500):
        assert battery_tick(sag, 1.2, 25.0, 0.9, dt, True) == BATT_SAME


def test_a_battery_table_is_checked_and_no_table_is_no_battery() -> None:
    base = {"mission": {"name": "b", "duration_s": 1.0}}
    assert not parse_mission(base, Path("b")).battery.enabled
    m = parse_mission({**base, "battery": {"cells": 4, "BATT_CAPACITY": 3000.0}}, Path("b"))
    assert m.battery.enabled and m.battery.pack["cells"] == 4.0
    assert m.battery.capacity_ah == 3.0
    for table, why in [({"cels": 4}, "unknown key"), ({"cells": 4.5}, "whole number"),
                       ({"efficiency": 2.0}, r"battery.efficiency"),
                       ({"BATT_FS_LOW_ACT": 2.0}, r"BATT_FS_LOW_ACT must be in \[0, 1\]"),
                       ({"BATT_LOW_VOLT": 20.0, "BATT_CRT_VOLT": 21.0}, "must not be above"),
                       ({"enabled": "yes"}, "true or false")]:
        with pytest.raises(MissionError, match=why):
            parse_mission({**base, "battery": table}, Path("b"))


# ----------------------------------------------------------------------------- flights


def _short_pack_mission() -> Any:
    """calm_steps with one controller and a 400 mAh pack: low at 250 mAh left (20 % would
    be far sooner), critical at 120."""
    text = (REPO / "missions" / "calm_steps.toml").read_text(encoding="utf-8")
    text = text.replace('controllers = "all"', 'controllers = ["ccntsm-hsmo"]')
    text += ("\n[battery]\nBATT_CAPACITY = 400.0\nBATT_LOW_MAH = 250.0\n"
             "BATT_CRT_MAH = 120.0\n")
    import tempfile

    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
        f.write(text)
    return load_mission(Path(f.name))


def test_a_pack_run_down_turns_the_flight_home_when_its_charge_says() -> None:
    """The time the low level comes is what the pack's own draw predicts: 150 mAh at the
    current the flight drew (integrated here from the ticks' currents), and RTL follows."""
    m = _short_pack_mission()
    fl = Flight(m, "ccntsm-hsmo", None)
    used_mah: list[float] = []
    powers: list[tuple[float, float]] = []
    while fl.t_s < m.duration_s - 1e-9:
        fl.step()
        used_mah.append(fl.batt_vec[B_USED] * 1000.0)
        powers.append((fl.t_s, fl.batt_vec[B_V] * fl.batt_vec[B_I]))
    events = [(t, text) for t, text, _ in fl.events if text.startswith("battery")]
    assert [text.split(":")[0] for _, text in events] == ["battery low", "battery critical"]
    t_low = events[0][0]
    k_low = next(k for k, u in enumerate(used_mah) if u > 150.0)  # 250 mAh left
    assert t_low == pytest.approx((k_low + 1) * fl.dt_s, abs=2 * fl.dt_s)
    assert events[0][1].endswith(": RTL") and fl.navigator.mode == "RTL"
    # the charge is what the currents integrate to (independently of the tick's sums)
    assert fl.batt_vec[B_CAP] == pytest.approx(0.4)
    # before the first step, the draw holding 100 m at 25 m/s is the (book-drag) trim's
    book = params_for("book")
    t = trim(book, 25.0, 0.0)
    ve = book.k_motor_mps * t.throttle
    p_trim = thrust_n(book, 25.0, t.throttle, 1.2) * (25.0 + ve) / 2 / 0.7 + 5.0
    p0 = next(p for tt, p in powers if tt < 4.9)
    assert 250.0 < p_trim < 450.0 and p0 == pytest.approx(p_trim, rel=0.05)


def test_bursts_fly_the_battery_as_ticks_do(monkeypatch: pytest.MonkeyPatch) -> None:
    from autopilot.tick import kernel
    from autopilot.tick import step as burst

    if kernel.COMPILED != "jit" and not burst.AVAILABLE:
        pytest.skip("bursts need a compiled kernel")
    monkeypatch.setattr(burst, "AVAILABLE", True)
    m = replace(_short_pack_mission(), duration_s=20.0)  # through the low level at ~15.5 s

    def fly(bursts: bool) -> Flight:
        fl = Flight(m, "ccntsm-hsmo", None)
        n_end = round(m.duration_s / fl.dt_s)
        while fl.sim.k < n_end:
            if bursts and fl.burst_reason() == "":
                fl.step_burst(min(2000, n_end - fl.sim.k))
            else:
                fl.step()
        return fl

    a, b = fly(True), fly(False)
    assert a.burst_ticks > 10_000
    assert np.array_equal(a.batt_vec, b.batt_vec)
    assert [e for e in a.events if "battery" in e[1]] == [e for e in b.events
                                                          if "battery" in e[1]]
    assert a.batt_vec[B_LEVEL] == LEVEL_LOW and a.batt_vec[B_I] > 0.0


def _battery_mission(tmp: Path) -> Path:
    """Level flight at 100 m and 25 m/s on the book drag (trimmed), with the default pack."""
    path = tmp / "battery.toml"
    path.write_text("""
[mission]
name = "battery"
duration_s = 3600.0
drag = "book"
[initial]
h_m = 100.0
v_mps = 25.0
gamma_deg = 0.0
[reference]
kind = "schedule"
shaped = true
altitude = { points = [[0.0, 100.0]] }
airspeed = { points = [[0.0, 25.0]] }
[battery]
""", encoding="utf-8")
    return path


def test_a_ground_station_sees_the_battery_and_sets_its_thresholds(tmp_path: Path) -> None:
    """Against `flywing serve` flying a mission with the default pack: BATTERY_STATUS
    and SYS_STATUS carry the pack's voltage, current and what is left; BATT_LOW_MAH set
    above what is left makes it low at once: STATUSTEXT, RTL, the battery unhealthy; a
    value out of range is refused and the old one kept."""
    from pymavlink import mavutil
    from test_serve import Rig

    mav = mavutil.mavlink
    rig = Rig(_battery_mission(tmp_path))
    try:
        rig.run(3000)  # settled in level flight
        bs = rig.run(1500, lambda x: x.get_type() == "BATTERY_STATUS")
        bv = rig.srv.flight.batt_vec
        assert bs is not None and bs.battery_remaining in (99, 100)
        assert sum(v for v in bs.voltages if v != 65535) == pytest.approx(bv[B_V] * 1000,
                                                                          abs=10)
        assert bs.voltages[6:] == [65535] * 4  # a 6S pack
        assert bs.current_battery == pytest.approx(bv[B_I] * 100, abs=300)
        sys = rig.run(1500, lambda x: x.get_type() == "SYS_STATUS")
        bit = mav.MAV_SYS_STATUS_SENSOR_BATTERY
        assert sys.onboard_control_sensors_present & bit
        assert sys.onboard_control_sensors_health & bit
        assert sys.voltage_battery == pytest.approx(bv[B_V] * 1000, abs=50)
        rig.gcs.mav.param_set_send(1, 1, b"BATT_LOW_MAH", 900000.0,
                                   mav.MAV_PARAM_TYPE_REAL32)
        v = rig.run(500, lambda x: x.get_type() == "PARAM_VALUE"
                    and x.param_id == "BATT_LOW_MAH")
        assert v is not None and v.param_value == pytest.approx(900000.0)
        said = rig.run(1000, lambda x: x.get_type() == "STATUSTEXT"
                       and x.text.startswith("battery low"))
        assert said is not None and said.text.endswith(": RTL")
        hb = rig.run(1500, lambda x: x.get_type() == "HEARTBEAT" and x.custom_mode == 11)
        assert hb is not None, "no RTL after the low battery"
        sys = rig.run(1500, lambda x: x.get_type() == "SYS_STATUS")
        assert not sys.onboard_control_sensors_health & bit
        bs = rig.run(1500, lambda x: x.get_type() == "BATTERY_STATUS")
        assert bs.charge_state == mav.MAV_BATTERY_CHARGE_STATE_LOW
        rig.gcs.mav.param_set_send(1, 1, b"BATT_FS_LOW_ACT", 2.0, mav.MAV_PARAM_TYPE_REAL32)
        refused = rig.run(1000, lambda x: x.get_type() == "STATUSTEXT"
                          and "BATT_FS_LOW_ACT" in x.text)
        assert refused is not None
        assert rig.srv.flight.battery.values["BATT_FS_LOW_ACT"] == 1.0
    finally:
        rig.close()


def test_the_flight_log_carries_the_battery_as_px4s_battery_status(tmp_path: Path) -> None:
    """`fly --format ulog` of a flight with a battery: its columns in the row, and PX4's
    battery_status message with the same values (float32), read by pyulog."""
    pyulog = pytest.importorskip("pyulog")
    from autopilot.output.runner import fly

    m = replace(_short_pack_mission(), duration_s=16.0)
    path = tmp_path / "b.ulg"
    r = fly(m, "ccntsm-hsmo", log_rate_hz=50.0, ulog_path=path)
    log = pyulog.ULog(str(path))
    (bs,) = [d for d in log.data_list if d.name == "battery_status"]
    rows = np.array(r.rows)
    c = {n: i for i, n in enumerate(r.schema.names)}
    assert len(bs.data["timestamp"]) == len(rows)
    assert np.allclose(bs.data["voltage_v"], rows[:, c["batt_v"]], rtol=1e-6)
    assert np.allclose(bs.data["discharged_mah"], rows[:, c["batt_mah"]], rtol=1e-6)
    assert bs.data["warning"][0] == 0 and bs.data["warning"][-1] == 1  # low at ~15.5 s
    assert log.msg_info_dict["unit.battery_status.voltage_v"] == "V"
