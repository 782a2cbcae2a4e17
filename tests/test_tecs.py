"""The registered ``tecs`` controller (ArduPilot's AP_TECS and AP_PitchController, ported in
autopilot/tick/ap_tecs.py and ap_pitch.py, checked against upstream's equations in
tests/test_ap_tecs.py) as a vehicle flies it: closed loop on the reference ODE
(``tests/odesim.py``'s RK4 of the paper's model, integrated separately from JSBSim), its
parameters as ArduPilot names them, its set-up values against the trim solver, its one
deviation (the height demand follows a trajectory) against upstream's lag, and the ground
station's and the CLI's view of it."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from odesim import OdeScenario, rk4_step

from autopilot import controllers
from autopilot.controllers.tecs import registry as tecs_ctl
from autopilot.core.messages import LongitudinalReference, Measurement
from autopilot.model.dynamics import trim
from autopilot.model.params import params_for
from autopilot.tick import tecs as tick

REPO = Path(__file__).resolve().parents[1]
DT_S = 0.002


def ref(h_m: float, v_mps: float, h_dot: float = 0.0, v_dot: float = 0.0
        ) -> LongitudinalReference:
    return LongitudinalReference(h_m, h_dot, 0.0, 0.0, 0.0, v_mps, v_dot, 0.0, 0.0)


def _fly_ode(config: tecs_ctl.TecsConfig, x0: list[float],
             reference: LongitudinalReference | None, duration_s: float,
             throttle_eff: float = 1.0, ramp: tuple[float, float] | None = None
             ) -> dict[str, list[float]]:
    """TECS flying the paper's model (book drag, no wind) from ``x0``; ``ramp`` = (h0, rate):
    the reference climbs from h0 at that rate (m/s) from t = 0, its rate given."""
    p = params_for("book")
    ctl = tecs_ctl.TecsController(p, config, DT_S)
    sc = OdeScenario(duration_s=duration_s, dt_s=DT_S, wind_amp_mps=0.0)
    x = list(x0)
    out: dict[str, list[float]] = {k: [] for k in ("t", "h", "v", "climb", "thr", "us", "hrd",
                                                   "hdem", "href", "de")}
    for k in range(round(duration_s / DT_S)):
        t = k * DT_S
        r = reference if ramp is None else ref(ramp[0] + ramp[1] * t, 25.0, ramp[1])
        assert r is not None
        m = Measurement(t, x[0], x[1], x[2], x[3], x[4], x[5], x[6], theta_rad=x[2] + x[3],
                        rho_kgm3=sc.rho_kgm3, vd_mps=-x[1] * math.sin(x[2]))
        cmd, d = ctl.update(m, r)
        for key, val in (("t", t), ("h", x[0]), ("v", x[1]), ("climb", -m.vd_mps),
                         ("thr", cmd.throttle), ("us", d["underspeed"]),
                         ("hrd", d["h_rate_dem_mps"]), ("hdem", d["h_dem_m"]),
                         ("href", r.h_m), ("de", cmd.elevator_rad)):
            out[key].append(val)
        u = (max(-p.elevator_limit_rad, min(p.elevator_limit_rad, cmd.elevator_rad)),
             cmd.throttle)
        x = rk4_step(x, u, t, DT_S, p, sc, 1.0, throttle_eff)
        assert all(math.isfinite(v) for v in x) and 8.0 < x[1] < 60.0
    return out


def _level(v_mps: float, h_m: float = 100.0) -> list[float]:
    tr = trim(params_for("book"), v_mps)
    return [h_m, v_mps, 0.0, tr.alpha_rad, 0.0, tr.throttle, 0.0]


# -- closed loop on the reference ODE ----------------------------------------------------------
@pytest.mark.parametrize("config", ["default", "paper-exact"])
def test_a_step_is_climbed_and_descended_within_the_rate_limits(config: str) -> None:
    """An unshaped 40 m step up, then down: the height demand moves at TECS_CLMB_MAX /
    TECS_SINK_MAX at most, and the wing arrives within 1 m and stays there."""
    cfg = tecs_ctl.with_params(tecs_ctl.config_named(config),
                               {"TECS_CLMB_MAX": 3.0, "TECS_SINK_MAX": 2.0})
    up = _fly_ode(cfg, _level(25.0), ref(140.0, 25.0), 40.0)
    assert max(up["hrd"]) == pytest.approx(3.0) and min(up["hrd"]) >= -2.0
    dh = np.diff(up["hdem"])
    assert dh.max() <= 3.0 * 0.02 * (1 + 1e-9) and dh.min() >= -2.0 * 0.02 * (1 + 1e-9)
    tail = round(30.0 / DT_S)
    assert max(abs(h - 140.0) for h in up["h"][tail:]) < 1.0
    down = _fly_ode(cfg, _level(25.0, 140.0), ref(100.0, 25.0), 45.0)
    assert min(down["hrd"]) == pytest.approx(-2.0) and max(down["hrd"]) <= 3.0
    assert max(abs(h - 100.0) for h in down["h"][round(35.0 / DT_S):]) < 1.0


def test_the_height_demand_follows_a_trajectory_where_upstream_lags_it() -> None:
    """On a 2 m/s ramp, the demand is the reference itself and its rate the ramp's (flywing's
    deviation); with it off, upstream's HDEM_TCONST first-order lag trails a ramp by
    HDEM_TCONST·Ḣ (3 s · 2 m/s = 6 m) once settled, with the ramp's rate as its rate."""
    cfg = tecs_ctl.config_named("paper-exact")
    on = _fly_ode(cfg, _level(25.0), None, 30.0, ramp=(100.0, 2.0))
    k = round(20.0 / DT_S)
    assert on["hdem"][k] == pytest.approx(on["href"][k], abs=0.05)  # within 1 tick of 50 Hz
    assert on["hrd"][k] == pytest.approx(2.0)
    off = _fly_ode(replace(cfg, follow_trajectory=False), _level(25.0), None, 30.0,
                   ramp=(100.0, 2.0))
    tc = cfg.tecs.HDEM_TCONST
    assert off["href"][k] - off["hdem"][k] == pytest.approx(tc * 2.0, rel=0.03)
    assert off["hrd"][k] == pytest.approx(2.0, rel=0.03)


def test_pitch_damping_damps_the_height_response() -> None:
    """TECS_PTCH_DAMP is a damping term (the energy-balance rate error into the pitch demand):
    raising it from 0.1 to 1 lowers the overshoot of a 10 m step.  A wrong sign on the term
    makes it undamp instead."""
    overshoot = []
    for damp in (0.1, 1.0):
        cfg = tecs_ctl.with_params(tecs_ctl.config_named("paper-exact"),
                                   {"TECS_PTCH_DAMP": damp})
        r = _fly_ode(cfg, _level(25.0), ref(110.0, 25.0), 25.0)
        overshoot.append(max(r["h"]) - 110.0)
    assert overshoot[1] < overshoot[0]


def test_underspeed_gives_up_height_for_speed() -> None:
    """Below 0.9·ARSPD_FBW_MIN (here 24 m/s: below 21.6 m/s) with a weak engine (30 % of its
    thrust command, so that full throttle cannot hold level flight and speed): underspeed
    protection engages at full throttle, holds full throttle while set, and the pitch loop
    flies speed only — the wing gives up height and regains airspeed above the threshold,
    where a height-first law would stall."""
    cfg = tecs_ctl.with_params(tecs_ctl.config_named("default"), {"ARSPD_FBW_MIN": 24.0})
    x0 = _level(17.0)
    x0[5] = 1.0  # engine already at full throttle (its position), rising into the fault
    r = _fly_ode(cfg, x0, ref(100.0, 25.0), 20.0, throttle_eff=0.3)
    us = r["us"]
    assert 1.0 in us
    first = us.index(1.0)
    assert all(thr == 1.0 for thr, flag in zip(r["thr"], us, strict=True) if flag)
    assert min(r["h"]) < 100.0 - 20.0  # gave up height
    assert r["v"][-1] > 0.9 * 24.0 > max(r["v"][:first])  # and got speed back


def test_commands_are_held_between_the_50_hz_updates() -> None:
    """ArduPlane runs TECS and its pitch controller at 50 Hz: at flywing's 1 kHz tick the
    elevator and throttle change only every 20th tick."""
    cfg = tecs_ctl.config_named("default")
    ctl = tecs_ctl.TecsController(params_for("book"), cfg, 0.001)
    x = _level(25.0)
    cmds = []
    for k in range(200):
        m = Measurement(k * 0.001, x[0] + 0.01 * k, x[1], x[2], x[3], x[4], x[5], x[6],
                        theta_rad=x[3] + 0.0005 * k)
        cmds.append(ctl.update(m, ref(105.0, 25.0))[0])
    changes = [k for k in range(1, 200) if cmds[k] != cmds[k - 1]]
    assert changes and all(k % 20 == 0 for k in changes)


def test_the_jit_cache_of_the_law_follows_the_port() -> None:
    """tick/tecs.py names the hash of the port's two files, so that numba's cache of
    tecs_law_tick (keyed on tecs.py alone) is invalidated by an edit of the port."""
    import hashlib

    src = b"".join((REPO / "autopilot" / "tick" / f).read_bytes()
                   for f in ("ap_tecs.py", "ap_pitch.py"))
    got = hashlib.sha256(src).hexdigest()
    assert got == tick.PORT_SHA256, f"set PORT_SHA256 in autopilot/tick/tecs.py to {got}"


# -- the registered controller ----------------------------------------------------------------
def test_registered_with_arduplanes_names_ranges_and_defaults() -> None:
    """The paper-exact configuration is ArduPilot's defaults but for the set-up values
    (SETUP_*), and each parameter's range is ArduPilot's documented one."""
    spec = controllers.get("tecs")
    ap = spec.param_values(spec.make_config("paper-exact"))
    for name, value in (("TECS_TIME_CONST", 5.0), ("TECS_THR_DAMP", 0.5),
                        ("TECS_INTEG_GAIN", 0.3), ("TECS_SPDWEIGHT", 1.0),
                        ("TECS_PTCH_DAMP", 0.3), ("TECS_SINK_MAX", 5.0),
                        ("TECS_VERT_ACC", 7.0), ("TECS_SPD_OMEGA", 2.0),
                        ("TECS_HDEM_TCONST", 3.0), ("TECS_PITCH_MAX", 15.0),
                        ("PTCH_RATE_P", 0.04), ("PTCH_RATE_I", 0.15), ("PTCH_RATE_FF", 0.345),
                        ("PTCH_RATE_IMAX", 0.666), ("PTCH_RATE_FLTT", 3.0),
                        ("PTCH_RATE_FLTD", 12.0), ("PTCH_RATE_SMAX", 150.0),
                        ("PTCH2SRV_TCONST", 0.5), ("LIM_PITCH_MAX", 2000.0),
                        ("LIM_PITCH_MIN", -2500.0), ("SCALING_SPEED", 15.0),
                        ("THR_SLEWRATE", 100.0),
                        # the set-up values of this airframe
                        ("TECS_CLMB_MAX", 20.0), ("TECS_SINK_MIN", 10.0),
                        ("ARSPD_FBW_MIN", 18.0), ("ARSPD_FBW_MAX", 35.0),
                        ("TRIM_ARSPD_CM", 2500.0), ("THR_MIN", 0.0), ("THR_MAX", 100.0),
                        ("TRIM_THROTTLE", tecs_ctl.TRIM_FROM_SOLVER)):
        assert ap[name] == pytest.approx(value), name
        assert spec.parameters.get(name).paper == pytest.approx(value), name
    assert spec.parameters.get("TECS_TIME_CONST").range_text == "[3, 10]"
    assert spec.parameters.get("PTCH2SRV_TCONST").range_text == "[0.4, 1]"
    for p in spec.parameters:  # the table's default column is the default configuration
        assert spec.param_values(spec.make_config("default"))[p.name] == pytest.approx(
            p.default, rel=1e-6), p.name


@pytest.mark.parametrize("drag", ["book", "printed"])
def test_cruise_throttle_and_elevator_trim_come_from_the_trim_solver(drag: str) -> None:
    """TRIM_THROTTLE (unset) and the elevator's servo trim are level flight at TRIM_ARSPD_CM
    on the mission's model; an explicit TRIM_THROTTLE wins."""
    p = params_for(drag)  # type: ignore[arg-type]
    tr = trim(p, 25.0)
    ctl = tecs_ctl.TecsController(p, tecs_ctl.config_named("default"), 0.001)
    assert ctl.trim_throttle_pct == pytest.approx(100.0 * tr.throttle, abs=0.05)
    assert ctl.elevator_trim_rad == pytest.approx(tr.elevator_rad, abs=1e-9)
    set_ = tecs_ctl.TecsController(p, tecs_ctl.with_params(tecs_ctl.config_named("default"),
                                                           {"TRIM_THROTTLE": 40.0}), 0.001)
    assert set_.trim_throttle_pct == 40.0


def test_the_set_up_throttle_range_leaves_room_for_the_paper_throttle_fault() -> None:
    """THR_MAX is what level flight at 25 m/s needs after the paper's 20 % throttle fault,
    with margin; the climb and sink rates of that range exceed ArduPilot's largest
    TECS_CLMB_MAX and TECS_SINK_MIN, which are therefore set at those bounds
    (docs/tecs.md "Set-up")."""
    p = params_for("printed")
    level = trim(p, 25.0)
    assert level.throttle / 0.8 < 0.01 * tecs_ctl.SETUP_PLANE["THR_MAX"] - 0.25
    # energy rate at level-flight drag, in climb-rate terms, at THR_MAX and at THR_MIN
    from autopilot.model.dynamics import thrust_n

    drag_n = thrust_n(p, 25.0, level.throttle, p.rho_kgm3) * math.cos(level.alpha_rad)
    w = p.mass_kg * p.g_mps2
    climb = 25.0 * (thrust_n(p, 25.0, 1.0, p.rho_kgm3) - drag_n) / w
    sink = 25.0 * (drag_n - thrust_n(p, 25.0, 0.0, p.rho_kgm3)) / w
    assert climb > tecs_ctl.TECS_PARAMS.get("TECS_CLMB_MAX").hi == tecs_ctl.SETUP_TECS["CLMB_MAX"]
    assert sink > tecs_ctl.TECS_PARAMS.get("TECS_SINK_MIN").hi == tecs_ctl.SETUP_TECS["SINK_MIN"]


def test_parameters_are_refused_out_of_range_with_their_range() -> None:
    spec = controllers.get("tecs")
    cfg = spec.make_config("default", {"TRIM_THROTTLE": 40.0, "TECS_PITCH_MAX": 12.0})
    assert cfg.trim_throttle_pct == 40.0 and cfg.tecs.PITCH_MAX == 12.0
    with pytest.raises(ValueError, match=r"TECS_TIME_CONST must be in \[3, 10\] s, got 1"):
        spec.make_config("default", {"TECS_TIME_CONST": 1.0})
    with pytest.raises(ValueError, match="TECS_SPDWEIGHT must be in"):
        spec.make_config("default", {"TECS_SPDWEIGHT": 3.0})
    with pytest.raises(ValueError, match=r"ARSPD_FBW_MAX = 35\.0 is below ARSPD_FBW_MIN"):
        spec.make_config("default", {"ARSPD_FBW_MIN": 40.0})
    # upstream's own default passes where its documented range excludes it
    assert spec.make_config("default", {"PTCH_RATE_D": 0.0}).pitch.RATE_D == 0.0


@pytest.mark.parametrize(("field", "value"), [("h_m", math.nan), ("q_radps", math.inf),
                                              ("v_mps", 0.0), ("v_mps", -1.0)])
def test_a_bad_measurement_holds_the_last_command(field: str, value: float) -> None:
    """A non-finite value, or an airspeed that is not > 0 (the energies divide by it), holds
    the last command and leaves the law's state as it was."""
    ctl = tecs_ctl.TecsController(params_for("book"), tecs_ctl.config_named("default"), 0.001)
    x = _level(25.0)
    m = Measurement(0.0, x[0], x[1], x[2], x[3], x[4], x[5], x[6], theta_rad=x[3])
    good, d = ctl.update(m, ref(100.0, 25.0))
    assert not d.bad_measurement
    before = ctl.law.st.copy()
    bad, d = ctl.update(replace(m, t_s=0.001, **{field: value}), ref(100.0, 25.0))
    assert d.bad_measurement and bad == good
    assert np.array_equal(before, ctl.law.st, equal_nan=True)


def test_ground_station_parameters_reach_the_flying_law() -> None:
    """PARAM_VALUE lists ArduPilot's names; a PARAM_SET in range is flown from the next tick
    (the law's own vector, which a burst flies, changes in place), one out of range is refused
    with its range and the old value kept."""
    from autopilot.app.serve import FlightVehicle
    from autopilot.flight.loop import Flight
    from autopilot.mission.mission import load_mission

    mission = load_mission(REPO / "missions" / "calm_steps.toml")
    fl = Flight(replace(mission, duration_s=0.1), "tecs")
    veh = FlightVehicle(fl)
    names = [p.name for p in veh.params()]
    assert "TECS_TIME_CONST" in names and "PTCH_RATE_P" in names and "ENV_SPD_MIN" in names
    law = fl.autopilot.controller.law  # type: ignore[attr-defined]
    vec = law.prm
    assert veh.set_param("TECS_TIME_CONST", 7.0).accepted
    from autopilot.tick.ap_tecs import P_TC

    assert law.prm is vec and vec[P_TC] == 7.0
    res = veh.set_param("TECS_TIME_CONST", 50.0)
    assert not res.accepted and "TECS_TIME_CONST must be in [3, 10] s, got 50" in res.reason
    assert fl.config.tecs.TIME_CONST == 7.0 and vec[P_TC] == 7.0
    for _ in range(20):
        fl.step()
    assert fl.diverged is None


def test_flies_through_the_cli_with_its_own_columns(tmp_path: Path) -> None:
    from autopilot.app.cli import main

    out = tmp_path / "run"
    mission = REPO / "missions" / "tuning" / "tecs_tuning.toml"
    assert main(["fly", str(mission), "--controller", "tecs", "--out", str(out),
                 "--no-plots", "--log-rate", "10"]) == 0
    lines = (out / "tecs" / "timeseries.csv").read_text(encoding="utf-8").splitlines()
    header = lines[0].split(",")
    assert "tecs_pitch_dem_rad" in header and "tecs_underspeed" in header
    assert "s_h" not in header and "d_h_hat" not in header
    assert len(tick.DIAGNOSTICS) == sum(h.startswith("tecs_") for h in header)


@pytest.mark.slow
def test_the_tuned_set_beats_arduplanes_defaults_on_its_tuning_set() -> None:
    """tools/tune_tecs.py's cost J (tracking and control activity, summed over the tuning
    set) of the default (tuned) configuration is well below that of ArduPilot's defaults,
    the search's first start (measured 4.07 against 13.16)."""
    import sys

    sys.path.insert(0, str(REPO / "tools"))
    import tune_tecs

    from autopilot.mission.mission import load_mission

    missions = [load_mission(p) for p in tune_tecs.MISSIONS]
    tuned = {k: v for k, v in tecs_ctl.param_values(tecs_ctl.config_named("default")).items()
             if k in tune_tecs.TUNED}
    assert tuned == tecs_ctl.TUNED  # the registry's tuned set is the search's parameters
    j_tuned, parts = tune_tecs.set_cost(missions, tuned)
    j_start, _ = tune_tecs.set_cost(missions, {})
    assert j_tuned < 0.5 * j_start
    assert not any(v for k, v in parts.items() if k.endswith(".diverged"))
