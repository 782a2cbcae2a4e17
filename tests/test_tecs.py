"""TECS against its own design (Lambregts; ArduPilot's AP_TECS): the signs of the two energy
loops, the complementary filters on signals whose derivatives are known, anti-windup at the
throttle and pitch limits, the climb/sink limits, underspeed protection, the pitch loop's
sign — on the pure law, and closed-loop on the reference ODE (``tests/odesim.py``'s RK4 of
the paper's model, integrated separately from JSBSim)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from odesim import OdeScenario, rk4_step

from autopilot import controllers
from autopilot.controllers.tecs import registry as tecs_ctl
from autopilot.controllers.tecs.law import G_MPS2, PitchGains, PitchRateLoop, TecsCore, TecsGains
from autopilot.core.messages import LongitudinalReference, Measurement
from autopilot.mission.mission import load_mission
from autopilot.model.dynamics import trim
from autopilot.model.params import params_for

DT_TECS = 0.02  # the energy loops' period (50 Hz)


def ref(h_m: float, v_mps: float, h_dot: float = 0.0, v_dot: float = 0.0
        ) -> LongitudinalReference:
    return LongitudinalReference(h_m, h_dot, 0.0, 0.0, 0.0, v_mps, v_dot, 0.0, 0.0)


def core(gains: TecsGains | None = None, h_m: float = 100.0, v_mps: float = 25.0,
         throttle: float = 0.45) -> TecsCore:
    c = TecsCore(gains or TecsGains(), DT_TECS)
    c.start(h_m, v_mps, 0.0, throttle)
    return c


def first_step(r: LongitudinalReference, gains: TecsGains | None = None) -> tuple[float, float]:
    """(pitch demand, throttle demand) after one step from level flight at 100 m, 25 m/s."""
    return core(gains).update(100.0, 0.0, 25.0, 0.0, r)


# -- signs of the energy loops ------------------------------------------------------------
def test_a_climb_demand_raises_throttle_and_pitch() -> None:
    th0, thr0 = first_step(ref(100.0, 25.0))
    th_up, thr_up = first_step(ref(110.0, 25.0, h_dot=2.0))
    th_dn, thr_dn = first_step(ref(90.0, 25.0, h_dot=-2.0))
    assert thr_up > thr0 > thr_dn
    assert th_up > th0 > th_dn
    # on the demand, nothing is commanded beyond the trim throttle
    assert thr0 == pytest.approx(TecsGains().trim_throttle, abs=1e-12)
    assert th0 == pytest.approx(0.0, abs=1e-12)


def test_a_speed_demand_at_constant_height_trades_pitch() -> None:
    """More speed at the same height: more total energy (throttle up) and a lower energy
    balance (nose down: height is traded for speed); less speed: the reverse."""
    th0, thr0 = first_step(ref(100.0, 25.0))
    th_fast, thr_fast = first_step(ref(100.0, 28.0))
    th_slow, thr_slow = first_step(ref(100.0, 22.0))
    assert thr_fast > thr0 > thr_slow
    assert th_fast < th0 < th_slow
    # speed weighting 0 (height only): the pitch loop ignores the speed demand
    g0 = TecsGains(spd_weight=0.0)
    assert first_step(ref(100.0, 28.0), g0)[0] == pytest.approx(first_step(ref(100.0, 25.0),
                                                                            g0)[0], abs=1e-12)


def test_energy_errors_are_the_specific_energies() -> None:
    c = core()
    c.update(100.0, 0.0, 25.0, 0.0, ref(103.0, 26.0))
    spe_err = 5.0 * DT_TECS * G_MPS2  # the height demand moves at TECS_CLMB_MAX at most
    # the speed demand is rate-limited to ½·Ė_max/V per step
    dv = min(1.0, 0.5 * 5.0 * G_MPS2 / 25.0 * DT_TECS)
    ske_err = 0.5 * ((25.0 + dv) ** 2 - 25.0**2)
    assert c.ste_err == pytest.approx(spe_err + ske_err, rel=1e-9)
    assert c.seb_err == pytest.approx(spe_err - ske_err, rel=1e-9)  # SPDWEIGHT 1: w_P = w_K = 1


# -- complementary filters (known solutions) ------------------------------------------------
def test_speed_filter_tracks_a_ramp_and_estimates_its_slope() -> None:
    """A second-order filter with an integrator is of type 2: it follows a ramp without a
    steady error, and its integrator is the slope."""
    c = core(v_mps=20.0)
    for k in range(1, 1500):  # 30 s
        v = 20.0 + 0.5 * k * DT_TECS
        c.update(100.0, 0.0, v, 0.0, ref(100.0, 25.0))
    assert c.tas_rate == pytest.approx(0.5, abs=1e-3)
    # the forward-integrated filter leads by one step: its state is the next step's speed
    assert c.tas_f == pytest.approx(v + 0.5 * DT_TECS, abs=1e-3)


def test_height_filter_follows_a_consistent_climb() -> None:
    c = core(h_m=100.0)
    c.h_f = 95.0  # a 5 m initial error, pulled out at TECS_HGT_OMEGA
    for k in range(1, 501):  # 10 s at 2 m/s
        c.update(100.0 + 2.0 * k * DT_TECS, 2.0, 25.0, 0.0, ref(200.0, 25.0))
    # forward-Euler decay at ω = 3 rad/s of the 5.04 m error of the first step; the state
    # leads by one step (it is the next step's height)
    expected_err = 5.04 * (1.0 - 3.0 * DT_TECS) ** 500 - 2.0 * DT_TECS
    assert 100.0 + 2.0 * 500 * DT_TECS - c.h_f == pytest.approx(expected_err, abs=1e-9)


# -- anti-windup ------------------------------------------------------------------------------
def test_throttle_integrator_does_not_wind_up_at_the_throttle_limit() -> None:
    """A climb demand the aircraft does not follow (frozen state) drives δt to its maximum:
    the integrator stays within ArduPilot's bound, and the throttle comes off the limit as
    soon as the demand reverses.  A plain integrator would have wound up past 10."""
    g = TecsGains()
    c = core(g)
    n = 1500  # 30 s
    for _ in range(n):
        _, thr = c.update(100.0, 0.0, 25.0, 0.0, ref(300.0, 25.0))
    assert thr == g.thr_max
    assert c.integ_thr <= 0.5 * (g.thr_max - g.thr_min) + 1e-12
    k_thr = 1.0 / (g.time_const_s * (g.clmb_max_mps + g.sink_min_mps) * G_MPS2)
    plain = g.integ_gain * k_thr * c.ste_err * n * DT_TECS
    assert plain > 10 * 0.5  # what no anti-windup would have stored: 15× the bound
    # the error reverses (the wing finds itself above its demand): off the limit within 0.2 s
    below = None
    for k in range(50):
        _, thr = c.update(400.0, 0.0, 25.0, 0.0, ref(60.0, 25.0))
        if thr < g.thr_max:
            below = k
            break
    assert below is not None and below * DT_TECS <= 0.2


def test_pitch_integrator_does_not_wind_up_at_the_pitch_limit() -> None:
    """While the demand is past the pitch limit the energy-balance integrator never grows
    (it only unwinds), so the demand returns as soon as the error reverses."""
    g = TecsGains()
    c = core(g)
    last, past, steps_past = c.integ_seb, False, 0
    for _ in range(1500):
        pitch, _ = c.update(100.0, 0.0, 25.0, 0.0, ref(300.0, 25.0))
        if past:  # the demand was past the limit when this step integrated
            assert c.integ_seb <= last + 1e-12
            steps_past += 1
        last, past = c.integ_seb, c.pitch_dem_unc > g.pitch_max_rad
    assert pitch == pytest.approx(g.pitch_max_rad)
    assert steps_past > 1000  # the test did drive it past the limit
    for _ in range(100):  # reversed: back inside the limits within 2 s (slew-limited)
        pitch, _ = c.update(400.0, 0.0, 25.0, 0.0, ref(60.0, 25.0))
    assert pitch < 0.0


# -- climb/sink limits ------------------------------------------------------------------------
@pytest.mark.parametrize("target", [400.0, -200.0])
def test_height_demand_moves_within_the_climb_and_sink_limits(target: float) -> None:
    g = TecsGains(clmb_max_mps=4.0, sink_max_mps=3.0)
    c = core(g)
    last = c.h_dem
    for _ in range(500):
        c.update(100.0, 0.0, 25.0, 0.0, ref(100.0 + target, 25.0, h_dot=50.0 * math.copysign(
            1.0, target)))
        rate = (c.h_dem - last) / DT_TECS
        assert -g.sink_max_mps - 1e-9 <= rate <= g.clmb_max_mps + 1e-9
        assert -g.sink_max_mps <= c.h_rate_dem <= g.clmb_max_mps
        last = c.h_dem
    assert c.h_rate_dem == (g.clmb_max_mps if target > 0 else -g.sink_max_mps)


# -- the pitch loop -----------------------------------------------------------------------------
def test_pitch_loop_signs_and_elevator_limit() -> None:
    """Nose-up demand: trailing edge up (δe < 0 in flywing's sign); a pitch rate up damps it;
    the output never leaves the travel."""
    lim = math.radians(25.0)
    up = PitchRateLoop(PitchGains(), lim, 0.001).update(0.1, 0.0, 0.0, 25.0, 0.0)
    down = PitchRateLoop(PitchGains(), lim, 0.001).update(-0.1, 0.0, 0.0, 25.0, 0.0)
    damped = PitchRateLoop(PitchGains(), lim, 0.001).update(0.1, 0.0, 0.5, 25.0, 0.0)
    assert up < 0.0 < down
    assert up < damped
    big = PitchRateLoop(PitchGains(rate_p=5.0, rate_ff=3.0), lim, 0.001)
    for _ in range(2000):
        de = big.update(1.0, 0.0, 0.0, 25.0, 0.0)
        assert -lim <= de <= lim
    assert big.saturated and de == -lim
    # anti-windup of the rate integrator: no growth while the elevator is at its limit
    assert abs(big.integ) < 1e-3


# -- closed loop on the reference ODE ----------------------------------------------------------
def _fly_ode(config: tecs_ctl.TecsConfig, x0: list[float], reference: LongitudinalReference,
             duration_s: float, throttle_eff: float = 1.0, dt_s: float = 0.002
             ) -> dict[str, list[float]]:
    p = params_for("book")
    ctl = tecs_ctl.TecsController(p, config, dt_s)
    sc = OdeScenario(duration_s=duration_s, dt_s=dt_s, wind_amp_mps=0.0)
    x = list(x0)
    out: dict[str, list[float]] = {k: [] for k in ("t", "h", "v", "climb", "thr", "us", "hrd")}
    for k in range(round(duration_s / dt_s)):
        t = k * dt_s
        m = Measurement(t, x[0], x[1], x[2], x[3], x[4], x[5], x[6], theta_rad=x[2] + x[3],
                        rho_kgm3=sc.rho_kgm3, vd_mps=-x[1] * math.sin(x[2]))
        cmd, d = ctl.update(m, reference)
        for key, val in (("t", t), ("h", x[0]), ("v", x[1]), ("climb", -m.vd_mps),
                         ("thr", cmd.throttle), ("us", float(d.underspeed)),
                         ("hrd", d.h_rate_dem_mps)):
            out[key].append(val)
        u = (max(-p.elevator_limit_rad, min(p.elevator_limit_rad, cmd.elevator_rad)),
             cmd.throttle)
        x = rk4_step(x, u, t, dt_s, p, sc, 1.0, throttle_eff)
        assert all(math.isfinite(v) for v in x) and 8.0 < x[1] < 60.0
    return out


def _level(v_mps: float, h_m: float = 100.0) -> list[float]:
    tr = trim(params_for("book"), v_mps)
    return [h_m, v_mps, 0.0, tr.alpha_rad, 0.0, tr.throttle, 0.0]


@pytest.mark.parametrize("config", ["default", "paper-exact"])
def test_climbs_and_descends_within_the_rate_limits(config: str) -> None:
    """An unshaped 60 m step up, then down: the climb-rate demand stays within TECS_CLMB_MAX /
    TECS_SINK_MAX and the wing arrives.  With the flywing's tuned set the achieved climb and
    sink rates stay within 15 % of the limits once the first 4 s are past (the demand's rate
    jumps from 0 to the limit at the step, and the first second overshoots it: up to 5.0 and
    −5.3 m/s, measured); ArduPlane's defaults overshoot them throughout the climb (the
    feed-forward assumes that full throttle climbs at TECS_CLMB_MAX, and the flywing's
    engine gives it several times that: docs/tecs.md), which is measured, not asserted."""
    cfg = tecs_ctl.with_params(tecs_ctl.config_named(config),
                               {"TECS_CLMB_MAX": 3.0, "TECS_SINK_MAX": 2.0})
    up = _fly_ode(cfg, _level(25.0), ref(160.0, 25.0), 40.0)
    assert max(up["hrd"]) == pytest.approx(3.0) and min(up["hrd"]) >= -2.0
    assert up["h"][-1] == pytest.approx(160.0, abs=3.0)
    down = _fly_ode(cfg, _level(25.0, 160.0), ref(100.0, 25.0), 45.0)
    assert min(down["hrd"]) == pytest.approx(-2.0) and max(down["hrd"]) <= 3.0
    assert down["h"][-1] == pytest.approx(100.0, abs=3.0)
    if config == "default":
        k0 = round(4.0 / 0.002)
        assert max(up["climb"][k0:]) <= 3.0 * 1.15
        assert min(down["climb"][k0:]) >= -2.0 * 1.15
        assert up["climb"][round(10.0 / 0.002)] == pytest.approx(3.0, rel=0.02)  # at the limit
        assert down["climb"][round(24.0 / 0.002)] == pytest.approx(-2.0, rel=0.02)


def test_underspeed_gives_up_height_for_speed() -> None:
    """Below 0.9·AIRSPEED_MIN with a weak engine (30 % of its thrust command, so that full
    throttle cannot hold level flight and speed): underspeed protection sets full throttle
    and flies the nose down — the wing loses height and regains airspeed above the
    threshold, where a height-first law would stall."""
    cfg = tecs_ctl.config_named("default")
    x0 = _level(15.0)
    x0[5] = 1.0  # engine already at full throttle (its position), rising into the fault
    r = _fly_ode(cfg, x0, ref(100.0, 25.0), 20.0, throttle_eff=0.3)
    us = r["us"]
    first = us.index(1.0)
    assert first * 0.002 < 1.0  # detected within a second
    assert all(thr == 1.0 for thr, flag in zip(r["thr"], us, strict=True) if flag)
    assert min(r["h"]) < 100.0 - 5.0  # gave up height
    assert max(r["v"][first:]) > 0.9 * cfg.tecs.tas_min_mps  # and got speed back


# -- the registered controller ----------------------------------------------------------------
def test_registered_with_arduplane_names_and_defaults() -> None:
    spec = controllers.get("tecs")
    assert "tecs" in controllers.names()
    ap = spec.param_values(spec.make_config("paper-exact"))
    for name, value in (("TECS_TIME_CONST", 5.0), ("TECS_THR_DAMP", 0.5),
                        ("TECS_INTEG_GAIN", 0.3), ("TECS_SPDWEIGHT", 1.0),
                        ("TECS_CLMB_MAX", 5.0), ("TECS_SINK_MIN", 2.0),
                        ("TECS_SINK_MAX", 5.0), ("TECS_VERT_ACC", 7.0),
                        ("TECS_HGT_OMEGA", 3.0), ("TECS_SPD_OMEGA", 2.0),
                        ("TECS_RLL2THR", 10.0), ("PTCH_RATE_P", 0.04), ("PTCH_RATE_I", 0.15),
                        ("PTCH2SRV_TCONST", 0.5), ("TRIM_THROTTLE", 45.0),
                        ("PTCH_LIM_MAX_DEG", 20.0), ("PTCH_LIM_MIN_DEG", -25.0)):
        assert ap[name] == pytest.approx(value), name
        assert spec.parameters.get(name).paper == pytest.approx(value), name
    for p in spec.parameters:  # the table's default column is the default configuration
        assert spec.param_values(spec.make_config("default"))[p.name] == pytest.approx(
            p.default, rel=1e-6), p.name


def test_parameters_in_arduplane_units_and_refused_out_of_range() -> None:
    spec = controllers.get("tecs")
    cfg = spec.make_config("default", {"TRIM_THROTTLE": 40.0, "TECS_PITCH_MAX": 12.0})
    assert cfg.tecs.trim_throttle == pytest.approx(0.40)
    assert cfg.tecs.pitch_max_rad == pytest.approx(math.radians(12.0))
    back = spec.with_params(cfg, {"TECS_PITCH_MAX": 0.0})  # 0: PTCH_LIM_MAX_DEG applies
    assert back.tecs.pitch_max_rad == pytest.approx(math.radians(back.ptch_lim_max_deg))
    with pytest.raises(ValueError, match=r"TECS_TIME_CONST must be in \[3, 10\] s, got 1"):
        spec.make_config("default", {"TECS_TIME_CONST": 1.0})
    with pytest.raises(ValueError, match="TECS_SPDWEIGHT must be in"):
        spec.make_config("default", {"TECS_SPDWEIGHT": 3.0})
    with pytest.raises(ValueError, match="tas_min < tas_max"):
        spec.make_config("default", {"AIRSPEED_MIN": 40.0})


@pytest.mark.parametrize(("field", "value"), [("h_m", math.nan), ("q_radps", math.inf),
                                              ("v_mps", 0.0), ("v_mps", -1.0)])
def test_a_bad_measurement_holds_the_last_command(field: str, value: float) -> None:
    """A non-finite value, or an airspeed that is not > 0 (the energies divide by it), holds
    the last command."""
    ctl = tecs_ctl.TecsController(params_for("book"), tecs_ctl.config_named("default"), 0.001)
    x = _level(25.0)
    m = Measurement(0.0, x[0], x[1], x[2], x[3], x[4], x[5], x[6], theta_rad=x[3])
    good, d = ctl.update(m, ref(100.0, 25.0))
    assert not d.bad_measurement
    bad, d = ctl.update(replace(m, t_s=0.001, **{field: value}), ref(100.0, 25.0))
    assert d.bad_measurement and bad == good


def test_ground_station_parameters_reach_the_flying_law() -> None:
    """PARAM_VALUE lists ArduPlane's names; a PARAM_SET in range is flown from the next tick,
    one out of range is refused with its range and the old value kept."""
    from pathlib import Path

    from autopilot.app.serve import FlightVehicle
    from autopilot.flight.loop import Flight
    from autopilot.mission.mission import load_mission

    mission = load_mission(Path(__file__).resolve().parents[1] / "missions" / "calm_steps.toml")
    fl = Flight(replace(mission, duration_s=0.1), "tecs")
    veh = FlightVehicle(fl)
    names = [p.name for p in veh.params()]
    assert "TECS_TIME_CONST" in names and "PTCH_RATE_P" in names and "ENV_SPD_MIN" in names
    assert veh.set_param("TECS_TIME_CONST", 7.0).accepted
    assert fl.autopilot.controller.law.core.gains.time_const_s == 7.0  # type: ignore[attr-defined]
    res = veh.set_param("TECS_TIME_CONST", 50.0)
    assert not res.accepted and "TECS_TIME_CONST must be in [3, 10] s, got 50" in res.reason
    assert fl.config.tecs.time_const_s == 7.0
    for _ in range(20):
        fl.step()
    assert fl.diverged is None


def test_flies_through_the_cli_with_its_own_columns(tmp_path: object) -> None:
    from pathlib import Path

    from autopilot.app.cli import main

    out = Path(str(tmp_path)) / "run"
    mission = Path(__file__).resolve().parents[1] / "missions" / "tecs_tuning.toml"
    assert main(["fly", str(mission), "--controller", "tecs", "--out", str(out),
                 "--no-plots", "--log-rate", "10"]) == 0
    lines = (out / "tecs" / "timeseries.csv").read_text(encoding="utf-8").splitlines()
    header = lines[0].split(",")
    assert "tecs_pitch_dem_rad" in header and "tecs_underspeed" in header
    assert "s_h" not in header and "d_h_hat" not in header


def test_the_tuned_set_beats_arduplanes_defaults_on_the_tuning_mission() -> None:
    """tools/tune_tecs.py's cost J (tracking and control activity) of the default (tuned)
    configuration is lower than that of ArduPlane's defaults with the flywing's cruise
    throttle, the optimiser's start, on the mission it was tuned on."""
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(repo / "tools"))
    import tune_tecs

    mission = load_mission(repo / "missions" / "tecs_tuning.toml")
    spec = controllers.get("tecs")
    tuned = spec.param_values(spec.make_config("default"))
    j_tuned, _ = tune_tecs.cost(mission, {n: tuned[n] for n, _, _ in tune_tecs.TUNED}
                                | {"TRIM_THROTTLE": tuned["TRIM_THROTTLE"]})
    j_start, _ = tune_tecs.cost(mission, {"TRIM_THROTTLE": tune_tecs.TRIM_THROTTLE_PCT})
    assert j_tuned < 0.8 * j_start
