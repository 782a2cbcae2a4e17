"""The realistic sensor suite against its own statistics, and the estimator against known
trajectories.  Each statistic is measured from the generated signal, so a parameter the
suite ignored (or applied twice) fails its test."""

from __future__ import annotations

import math
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest

from autopilot.core.frames import EARTH_R_M
from autopilot.core.messages import Measurement
from autopilot.world.estimation import NavigationFilter
from autopilot.world.sensors.presets import PRESETS, SensorSpec, spec_for
from autopilot.world.sensors.suite import P0_PA, SensorFault, SensorFrame, SensorSuite

DT = 0.001
G = 9.81
RHO = 1.2682

REPO = Path(__file__).resolve().parent.parent


def level(t: float, h: float = 100.0, v: float = 25.0, q: float = 0.0) -> Measurement:
    """A level-flight truth at time t."""
    return Measurement(t, h, v, 0.0, 0.05, q, 0.3, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0, RHO,
                       0.8, 0.14, v, 0.0, 0.0)


def fly(spec: SensorSpec, n: int, truth=level, seed: int = 1,
        faults: tuple[SensorFault, ...] = ()) -> list[SensorFrame]:
    suite = SensorSuite(spec, DT, seed, faults)
    return [suite.read(truth(k * DT), (0.0, 0.0, -G)) for k in range(n)]


QUIET = SensorSpec(noise_scale=0.0, baro_quantum_pa=0.0, pitot_lag_s=0.0)


def test_gyro_and_accel_white_noise_sigma() -> None:
    spec = replace(QUIET, noise_scale=1.0, gyro_bias_rw_radps2=0.0, accel_bias_rw_mps3=0.0,
                   ahrs_gm_sigma_rad=0.0)
    fr = fly(spec, 20000)
    q = np.array([f.gyro_q_radps for f in fr])
    ax = np.array([f.acc_x_mps2 for f in fr])
    assert np.std(q) == pytest.approx(spec.gyro_sigma_radps, rel=0.03)
    assert np.std(ax) == pytest.approx(spec.accel_sigma_mps2, rel=0.03)
    assert abs(np.mean(q)) < 4 * spec.gyro_sigma_radps / math.sqrt(len(q))


def test_gyro_bias_random_walk_grows_as_sqrt_time() -> None:
    rw = 0.01
    spec = replace(QUIET, noise_scale=1.0, gyro_sigma_radps=0.0, gyro_bias_rw_radps2=rw)
    finals = [fly(spec, 500, seed=s)[-1].gyro_q_radps for s in range(100)]
    # after T = 0.5 s, the bias has standard deviation rw·√T (100 draws: 3σ of the
    # estimate of a standard deviation is ~21 %)
    assert np.std(finals) == pytest.approx(rw * math.sqrt(0.5), rel=0.22)


def test_baro_rate_noise_and_quantisation() -> None:
    spec = replace(QUIET, noise_scale=1.0, baro_bias_rw_pa_sqrt_s=0.0, baro_quantum_pa=1.2)
    fr = fly(spec, 20000)
    fresh = [k for k, f in enumerate(fr) if f.baro_fresh]
    assert np.all(np.diff(fresh) == round(1 / (spec.baro_rate_hz * DT)))
    h = np.array([fr[k].baro_h_m for k in fresh])
    expect = math.hypot(spec.baro_sigma_pa, 1.2 / math.sqrt(12)) / (RHO * G)
    assert np.std(h) == pytest.approx(expect, rel=0.08)
    # every reading is a whole number of pressure quanta
    p = P0_PA - h * RHO * G
    assert np.allclose(p / 1.2, np.round(p / 1.2), atol=1e-6)
    # held between samples
    assert all(fr[k].baro_h_m == fr[k - 1].baro_h_m for k in range(1, 200) if k not in fresh)


def test_baro_bias_drift() -> None:
    spec = replace(QUIET, noise_scale=1.0, baro_sigma_pa=0.0, baro_bias_rw_pa_sqrt_s=2.0)
    finals = [fly(spec, 501, seed=s)[-1].baro_h_m - 100.0 for s in range(100)]
    assert np.std(finals) == pytest.approx(2.0 * math.sqrt(0.5) / (RHO * G), rel=0.22)


@pytest.mark.parametrize("v", [15.0, 30.0])
def test_pitot_noise_grows_as_speed_falls(v: float) -> None:
    spec = replace(QUIET, noise_scale=1.0)
    fr = fly(spec, 20000, truth=lambda t: level(t, v=v))
    vv = np.array([f.pitot_v_mps for f in fr if f.pitot_fresh])
    assert np.std(vv) == pytest.approx(spec.pitot_sigma_pa / (RHO * v), rel=0.08)


def test_pitot_lag_is_first_order() -> None:
    spec = replace(QUIET, pitot_lag_s=0.05, pitot_rate_hz=1000.0)
    fr = fly(spec, 200, truth=lambda t: level(t, v=25.0 if t < 0.0495 else 30.0))
    # dynamic pressure goes 63 % of the way one time constant after the step
    qd = [0.5 * RHO * f.pitot_v_mps ** 2 for f in fr]
    q0, q1 = 0.5 * RHO * 25.0 ** 2, 0.5 * RHO * 30.0 ** 2
    frac = (qd[100] - q0) / (q1 - q0)
    assert frac == pytest.approx(1 - math.exp(-1), abs=0.02)


def test_gps_rate_latency_and_gauss_markov() -> None:
    spec = replace(QUIET, gps_vel_sigma_mps=0.0)
    fr = fly(spec, 3000, truth=lambda t: level(t, h=100.0 + t))  # climbing 1 m/s
    fresh = [k for k, f in enumerate(fr) if f.gps_fresh]
    period = round(1 / (spec.gps_rate_hz * DT))
    lag = round(spec.gps_latency_s / DT)
    # the first fix is there at t = 0 (the receiver tracked before the flight), the next
    # one arrives a latency after the second sample, then one every period
    assert fresh[0] == 0 and fr[0].gps_valid and fr[0].gps_alt_m == pytest.approx(100.0)
    assert fresh[1] == period + lag
    assert np.all(np.diff(fresh[1:]) == period)
    for k in fresh[1:]:  # a fix arriving at tick k describes the truth at k − lag
        assert fr[k].gps_alt_m == pytest.approx(100.0 + (k - lag) * DT, abs=1e-9)
        assert fr[k].gps_time_s == pytest.approx((k - lag) * DT)
    # Gauss-Markov: lag-one autocorrelation exp(−T/τ) and stationary σ
    # (at 50 Hz with τ = 0.2 s: the same process, 10× the samples a second)
    tau, rate = 0.2, 50.0
    spec = replace(SensorSpec(), gps_gm_tau_s=tau, gps_rate_hz=rate, gps_vel_sigma_mps=0.0)
    fr = fly(spec, 100000)
    e = np.array([fr[k].gps_alt_m - 100.0 for k in range(len(fr)) if fr[k].gps_fresh])
    rho1 = np.corrcoef(e[:-1], e[1:])[0, 1]
    assert rho1 == pytest.approx(math.exp(-1 / (rate * tau)), abs=0.03)
    # [BM]'s driving σ is per 1-s sample; the suite keeps the process's stationary σ
    stat = spec.gps_sigma_d_m / math.sqrt(1 - math.exp(-2.0 / tau))
    assert np.std(e) == pytest.approx(stat, rel=0.15)



def test_gps_horizontal_error_in_metres_has_its_sigma_north_and_east() -> None:
    """At latitude 0.8 rad (cos = 0.70) the fix's latitude and longitude errors, turned back
    into metres (north R·Δlat, east R·cos(lat)·Δlon), both have the configured stationary σ:
    the longitude carries the east error over the parallel's radius, not the equator's."""
    tau, rate = 0.2, 50.0
    spec = replace(SensorSpec(), gps_gm_tau_s=tau, gps_rate_hz=rate, gps_vel_sigma_mps=0.0)
    truth = level(0.0)
    fr = fly(spec, 100000)
    fixes = [f for f in fr if f.gps_fresh]
    north = np.array([(f.gps_lat_rad - truth.lat_rad) * EARTH_R_M for f in fixes])
    east = np.array([(f.gps_lon_rad - truth.lon_rad) * EARTH_R_M * math.cos(truth.lat_rad)
                     for f in fixes])
    stat = spec.gps_sigma_ne_m / math.sqrt(1 - math.exp(-2.0 / tau))
    assert np.std(north) == pytest.approx(stat, rel=0.15)
    assert np.std(east) == pytest.approx(stat, rel=0.15)


def test_ahrs_error_is_gauss_markov_plus_white() -> None:
    spec = replace(SensorSpec(), ahrs_gm_tau_s=0.5)
    fr = fly(spec, 100000)
    e = np.array([(f.ahrs_phi_rad, f.ahrs_theta_rad - 0.05, f.ahrs_psi_rad) for f in fr])
    want = math.hypot(spec.ahrs_gm_sigma_rad, spec.ahrs_sigma_rad)
    for axis in range(3):
        assert np.std(e[:, axis]) == pytest.approx(want, rel=0.1), axis
    # each axis's white noise is its own: the tick-to-tick changes (white-dominated) of the
    # three errors are uncorrelated
    corr = np.corrcoef(np.diff(e, axis=0).T)
    assert np.max(np.abs(corr[np.triu_indices(3, 1)])) < 0.05


def test_same_seed_same_readings_and_quiet_reads_truth() -> None:
    a = fly(SensorSpec(), 500, seed=3)
    b = fly(SensorSpec(), 500, seed=3)
    c = fly(SensorSpec(), 500, seed=4)
    assert a == b and a != c
    q = fly(QUIET, 500)[-1]
    assert (q.baro_h_m, q.pitot_v_mps, q.gyro_q_radps, q.ahrs_theta_rad) == pytest.approx(
        (100.0, 25.0, 0.0, 0.05))


def test_sensor_faults() -> None:
    faults = (SensorFault("gps_dropout", 0.5, 0.5), SensorFault("baro_step", 1.2, value=3.0),
              SensorFault("pitot_blocked", 1.5), SensorFault("gyro_stuck", 1.7, axis="q"))
    fr = fly(QUIET, 2500, truth=lambda t: level(t, v=25.0 + t, q=t), faults=faults)
    assert all(not f.gps_valid and not f.gps_fresh for f in fr[500:1000])
    # after the outage no fix is held over: the first is the one sampled at 1.0 s, delivered
    # a latency (0.15 s) later
    assert not any(f.gps_valid for f in fr[1000:1150]) and math.isnan(fr[1100].gps_lat_rad)
    assert fr[1150].gps_valid and fr[1150].gps_fresh and fr[1400].gps_valid
    assert fr[1300].baro_h_m == pytest.approx(103.0)
    assert {f.pitot_v_mps for f in fr[1500:2500]} == {fr[1500].pitot_v_mps}
    assert {f.gyro_q_radps for f in fr[1700:2500]} == {fr[1700].gyro_q_radps}
    assert fr[1699].gyro_q_radps != fr[1600].gyro_q_radps


def test_stuck_axes_hold_their_reading_every_one_and_let_go_when_it_ends() -> None:
    """The three gyro axes stuck at once (MAV_CMD_INJECT_FAILURE gyro instance 0) each hold
    the reading they had, not only the first; an accelerometer axis stuck holds its own and
    leaves the others moving; when a fault ends its axis reads live again, and a later fault
    holds the value of its own start."""
    faults = (*(SensorFault("gyro_stuck", 0.5, 0.5, axis=a) for a in "pqr"),
              SensorFault("gyro_stuck", 1.2, axis="q"),
              SensorFault("accel_stuck", 0.5, 0.5, axis="z"))
    spec = SensorSpec()  # (noisy: a live reading never repeats)
    fr = fly(spec, 1500, faults=faults)
    for name in ("gyro_p_radps", "gyro_q_radps", "gyro_r_radps", "acc_z_mps2"):
        held = {getattr(f, name) for f in fr[500:1000]}
        assert held == {getattr(fr[500], name)}, name
        assert getattr(fr[499], name) != getattr(fr[500], name)
        assert len({getattr(f, name) for f in fr[1000:1200]}) == 200, name
    assert len({f.acc_x_mps2 for f in fr[500:1000]}) == 500
    assert {f.gyro_q_radps for f in fr[1200:1500]} == {fr[1200].gyro_q_radps}
    assert fr[1200].gyro_q_radps != fr[500].gyro_q_radps
    assert SensorFault("accel_stuck", 2.0, axis="y").label() == "accelerometer y stuck"


def test_a_live_noise_scale_multiplies_the_noise_from_its_start() -> None:
    """A noise_scale fault (×2 from 0.5 s, then ×0 from 1.0 s) on a gyro with white noise
    only: the readings equal the plain suite's before it, are exactly twice its noise during
    it, the truth itself during ×0, and the plain suite's again after (the draws are the
    same: counter-based streams)."""
    spec = replace(SensorSpec(), gyro_bias_rw_radps2=0.0)
    faults = (SensorFault("noise_scale", 0.5, 0.5, value=2.0),
              SensorFault("noise_scale", 1.0, 0.5, value=0.0))
    plain, scaled = fly(spec, 2000), fly(spec, 2000, faults=faults)
    q = [(a.gyro_q_radps, b.gyro_q_radps) for a, b in zip(plain, scaled, strict=True)]
    assert all(x == y for x, y in q[:500]) and all(x == y for x, y in q[1500:])
    assert all(y == 2.0 * x for x, y in q[500:1000]) and any(x != 0.0 for x, _ in q[500:1000])
    assert all(y == 0.0 for _, y in q[1000:1500])
    assert faults[0].label() == "sensor noise x2 for 0.5 s"


def test_a_pitot_blocked_at_a_pressure_reads_that_pressure() -> None:
    """pitot_blocked with a value (SIM_ARSPD_FAILP's 150 Pa): from its start every sample is
    V = √(2·150/ρ) with the air data's density, and after it the live reading again."""
    fault = SensorFault("pitot_blocked", 0.5, 0.5, value=150.0)
    fr = fly(SensorSpec(), 1500, faults=(fault,))
    assert {f.pitot_v_mps for f in fr[500:1000]} == {math.sqrt(2.0 * 150.0 / RHO)}
    assert len({f.pitot_v_mps for f in fr[1000:1500]}) > 20
    assert fault.label() == "pitot blocked at 150 Pa for 0.5 s"


def test_a_gps_glitch_moves_every_fix_by_its_offset_and_nothing_else() -> None:
    """A gps_glitch (80 m north, −60 m east, 1 s from 0.5 s) on the noisy beard-mclain GPS:
    the fixes sampled in its window are those of the same suite without it moved by exactly
    the offset (in metres), every other reading and every fix outside
    it equal to the bit (the glitch draws nothing from the noise streams)."""
    spec = SensorSpec()
    glitch = SensorFault("gps_glitch", 0.5, 1.0, value=80.0, east_m=-60.0)
    plain, glitched = fly(spec, 2500), fly(spec, 2500, faults=(glitch,))
    moved = 0
    for a, b in zip(plain, glitched, strict=True):
        if b.gps_valid and glitch.active_at(b.gps_time_s):
            moved += 1
            assert (b.gps_lat_rad - a.gps_lat_rad) * EARTH_R_M == pytest.approx(80.0, abs=1e-6)
            # (east metres on the true latitude, as the receiver's error is laid on)
            east = (b.gps_lon_rad - a.gps_lon_rad) * EARTH_R_M * math.cos(level(0.0).lat_rad)
            assert east == pytest.approx(-60.0, abs=1e-6)
            a, b = replace(a, gps_lat_rad=0.0, gps_lon_rad=0.0), replace(
                b, gps_lat_rad=0.0, gps_lon_rad=0.0)
        assert a == b or (math.isnan(a.gps_lat_rad) and math.isnan(b.gps_lat_rad))
    assert moved > 900  # (1 s of a 1 kHz frame: each holds the last fix)
    assert glitch.label() == "GPS glitch +80 m N, -60 m E for 1 s"


def test_preset_validation() -> None:
    assert "beard-mclain" in PRESETS
    with pytest.raises(ValueError, match="preset"):
        spec_for("nope")
    with pytest.raises(ValueError, match="unknown sensor field"):
        spec_for("beard-mclain", {"gyro_sigma": 1.0})
    with pytest.raises(ValueError, match="baro_rate_hz"):
        spec_for("beard-mclain", {"baro_rate_hz": 0.0})


# --- the estimator ------------------------------------------------------------------------

def climbing(t: float) -> tuple[Measurement, tuple[float, float, float]]:
    """A wings-level climb with h = 100 + 10 sin(0.3 t), V = 25 + 2 sin(0.5 t), θ = γ + α:
    the truth and its specific force (body axes) in still air."""
    h, hd, hdd = 100 + 10 * math.sin(0.3 * t), 3 * math.cos(0.3 * t), -0.9 * math.sin(0.3 * t)
    v, vd = 25 + 2 * math.sin(0.5 * t), math.cos(0.5 * t)
    gam = math.asin(hd / v)
    alpha = 0.05
    th = gam + alpha
    # inertial acceleration in NED (north, down) with the horizontal speed V cos γ changing
    vn = v * math.cos(gam)
    an = vd * math.cos(gam) - hdd * math.tan(gam)  # d/dt(V cos γ), to first order
    ad = -hdd
    fn, fd = an, ad - G  # specific force = a − g
    fx = math.cos(th) * fn - math.sin(th) * fd
    fz = math.sin(th) * fn + math.cos(th) * fd
    m = Measurement(t, h, v, gam, alpha, 0.0, 0.3, 0.0, th, 0.0, 0.0, 0.0, 0.0, 0.0, RHO,
                    0.8, 0.14, vn, 0.0, -hd)
    return m, (fx, 0.0, fz)


def run_estimator(spec: SensorSpec, seconds: float) -> np.ndarray:
    suite = SensorSuite(spec, DT, 5)
    nav = NavigationFilter(spec, DT)
    err = []
    for k in range(round(seconds / DT)):
        m, f = climbing(k * DT)
        e = nav.update(suite.read(m, f))
        err.append((e.h_m - m.h_m, -e.vd_mps - (-m.vd_mps), e.v_mps - m.v_mps,
                    e.gamma_rad - m.gamma_rad))
    return np.array(err)


def test_estimator_converges_to_the_truth_without_noise() -> None:
    err = run_estimator(replace(QUIET, baro_quantum_pa=0.0), 30.0)[10000:]
    # h to 5 cm, Ḣ to 2 cm/s, V to 5 cm/s, γ to 0.1° (V's first-order model of the
    # along-path acceleration is the largest residual)
    assert np.abs(err[:, 0]).max() < 0.05
    assert np.abs(err[:, 1]).max() < 0.02
    assert np.abs(err[:, 2]).max() < 0.05
    assert np.abs(err[:, 3]).max() < math.radians(0.1)


def test_estimator_beats_the_raw_sensors() -> None:
    spec = SensorSpec()
    err = run_estimator(spec, 40.0)[5000:]
    raw_h = spec.baro_sigma_pa / (RHO * G)  # the baro alone: 0.80 m
    raw_v = spec.pitot_sigma_pa / (RHO * 25.0)  # the pitot alone: 0.063 m/s
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    assert rms[0] < 0.5 * raw_h
    assert rms[1] < 0.1  # climb rate (no sensor measures it directly but the GPS, 0.05 m/s)
    assert rms[2] < raw_v * 1.2  # gusts need the pitot: it is filtered little
    assert rms[3] < math.radians(0.3)


# -- the presets pinned to their sources (issue #31: a wrong preset value passed every test) --

#: Every field of the ``beard-mclain`` preset, written here from its source in that source's
#: own units (the preset's docstring cites each), or marked chosen.  A new field needs a row.
_DEG, _G0, _KPA, _MBAR = math.pi / 180.0, 9.80665, 1000.0, 100.0
BEARD_MCLAIN_SOURCES: dict[str, tuple[float, str]] = {
    "gyro_sigma_radps": (0.13 * _DEG, "[BM] §7.1.2: 0.13 deg/s"),
    "gyro_bias_rw_radps2": (1e-3 / 10, "chosen: a tenth of [PX4] EKF2_GYR_B_NOISE 1e-3"),
    "accel_sigma_mps2": (0.0025 * _G0, "[BM] §7.1.1: 0.0025 g"),
    "accel_bias_rw_mps3": (3e-3 / 10, "chosen: a tenth of [PX4] EKF2_ACC_B_NOISE 3e-3"),
    "baro_rate_hz": (50.0, "chosen"),
    "baro_sigma_pa": (0.01 * _KPA, "[BM] §7.2.1: 0.01 kPa"),
    "baro_bias_rw_pa_sqrt_s": (0.5, "chosen"),
    "baro_quantum_pa": (0.012 * _MBAR, "[MS5611]: 0.012 mbar at OSR 4096"),
    "pitot_rate_hz": (50.0, "chosen"),
    "pitot_sigma_pa": (0.002 * _KPA, "[BM] §7.2.2: 0.002 kPa"),
    "pitot_bias_pa": (0.0, "[BM]'s 0.020 kPa removed by the zero-airspeed calibration"),
    "pitot_lag_s": (0.02, "chosen"),
    "gps_rate_hz": (5.0, "[UBX]: 5 Hz multi-GNSS"),
    "gps_latency_s": (0.15, "[UBX]/[PX4] EKF2_GPS_DELAY order"),
    "gps_gm_tau_s": (1100.0, "[BM] §7.5.1: 1/k_GPS = 1100 s"),
    "gps_sigma_ne_m": (0.21, "[BM] §7.5.1: 0.21 m"),
    "gps_sigma_d_m": (0.40, "[BM] §7.5.1: 0.40 m"),
    "gps_vel_sigma_mps": (0.05, "[BM] §7.5.1: 0.05 m/s"),
    "ahrs_sigma_rad": (0.05 * _DEG, "chosen: the VN-100's static 0.05 deg"),
    "ahrs_gm_sigma_rad": (0.5 * _DEG, "[VN100]: 0.5 deg RMS dynamic"),
    "ahrs_gm_tau_s": (30.0, "chosen"),
    "noise_scale": (1.0, "not a sensor value: the sweep's factor"),
}


def test_every_preset_value_is_its_sources() -> None:
    spec = PRESETS["beard-mclain"]
    assert set(BEARD_MCLAIN_SOURCES) == {f.name for f in fields(spec)}, "pin every field"
    for name, (want, source) in BEARD_MCLAIN_SOURCES.items():
        assert getattr(spec, name) == pytest.approx(want, rel=1e-12), f"{name}: {source}"


def test_every_cited_value_is_in_the_presets_docstring() -> None:
    """The docstring states each sourced number as the code uses it (a changed value with
    an unchanged citation would lie)."""
    from autopilot.world.sensors import presets

    doc = presets.__doc__ or ""
    for phrase in ("0.13 °/s", "0.0025 g", "σ = 0.01 kPa", "σ = 0.002 kPa", "1100 s",
                   "0.21 m", "0.40 m", "0.05 m/s", "0.012 mbar", "5 Hz", "0.15 s", "0.5°"):
        assert phrase in doc, phrase


# -- the estimator against the truth, in flight (issue #31) ------------------------------------

def _estimator_errors(seed: int, duration_s: float = 40.0) -> dict[str, np.ndarray]:
    """paper_sensors (realistic sensors, servos, the paper's wind and faults) flown for
    ``duration_s``: at each tick from 5 s on, the estimate minus the truth (height, climb
    rate, airspeed, V̇) and the height and airspeed errors over the filter's own σ."""
    from autopilot.flight.loop import Flight
    from autopilot.mission.mission import load_mission

    ms = replace(load_mission(REPO / "missions" / "paper_sensors.toml"), duration_s=duration_s,
                 seed=seed)
    fl = Flight(ms, "ccntsm-hsmo")
    est = fl.estimator
    assert est is not None
    seen: list[Measurement] = []
    tick = est.tick

    def kept(fr: np.ndarray) -> np.ndarray:  # (Flight.step's call: the frame as a vector)
        out = tick(fr)
        seen.append(Measurement(*out.tolist()))
        return out

    est.tick = kept  # type: ignore[method-assign]
    rows = []
    while fl.sim.k * fl.dt_s < duration_s:
        truth = fl.sim.state
        assert fl.step(), fl.diverged
        m = seen[-1]
        if truth.t_s >= 5.0:
            rows.append((m.h_m - truth.h_m, truth.vd_mps - m.vd_mps, m.v_mps - truth.v_mps,
                         m.v_dot_mps2 - truth.v_dot_mps2, (m.h_m - truth.h_m) / est.h_sigma_m,
                         (m.v_mps - truth.v_mps) / est.v_sigma_mps))
    e = np.array(rows)
    return {k: e[:, i] for i, k in enumerate(("h", "climb", "v", "v_dot", "h_z", "v_z"))}


@pytest.mark.parametrize("seed", [0, 2])
def test_the_estimate_is_within_its_bounds_of_the_truth_in_flight(seed: int) -> None:
    """Bounds about twice the RMS measured on seeds 0, 1, 2 (h 0.07–0.17 m, climb rate
    0.022–0.028 m/s, airspeed 0.043–0.048 m/s, V̇ 0.22–0.23 m/s²).  And the filter's own σ
    tells the truth within a factor of five: its height error over its σ has an RMS of
    1.3–3.4 (over-confident: the baro's bias walk is not in its model), its airspeed's
    1.2–1.3 — an estimator that trusted the baro 100× less states a height σ ~10× too wide
    (RMS 0.2–0.34) and fails here though its error is no larger."""
    e = _estimator_errors(seed)
    rms = {k: float(np.sqrt(np.mean(v * v))) for k, v in e.items()}
    assert rms["h"] <= 0.35, rms
    assert rms["climb"] <= 0.06, rms
    assert rms["v"] <= 0.1, rms
    assert rms["v_dot"] <= 0.45, rms
    assert 0.7 <= rms["h_z"] <= 5.0, rms
    assert 0.7 <= rms["v_z"] <= 5.0, rms


# -- the estimator's model and failure handling against their definitions (issue #31, a
# mutation run: each test below failed a mutant the others let pass) --------------------------

def _van_loan(a: np.ndarray, w: np.ndarray, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """F = exp(A T) and Q = ∫₀ᵀ exp(A s) W exp(A s)ᵀ ds of x' = A x + white noise of PSD W, by
    Van Loan's block exponential (C. F. Van Loan, IEEE TAC 23(3), 1978)."""
    from scipy.linalg import expm

    n = a.shape[0]
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n], m[:n, n:], m[n:, n:] = -a, w, a.T
    e = expm(m * t_s)
    f = e[n:, n:].T
    return f, f @ e[:n, n:]


@pytest.mark.parametrize("t_s", [0.02, 0.2, 1.0])
def test_the_filters_transition_and_process_noise_are_their_models_discretised(
        t_s: float) -> None:
    """Height [h, ḣ, b]: ḣ' = a − b + w_a, b' = w_b (PSDs σ_a²·dt and the bias walks');
    airspeed [V, b_x]: V' = f − b_x + w, b_x' = w_b.  F and Q over T against Van Loan's
    discretisation (T = 1 s: the baro refused or a slow sensor, where a truncated Q is off
    by percents)."""
    spec, dt = PRESETS["beard-mclain"], 0.02
    nav = NavigationFilter(spec, dt, wind_accel_psd=0.01, wind_jerk_psd=1.0,
                           tilt_bias_rw_mps3=0.01)
    sa2 = spec.accel_sigma_mps2 ** 2 * dt
    sb2 = spec.accel_bias_rw_mps3 ** 2 + 0.01 ** 2
    a3 = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]])
    f3, q3 = _van_loan(a3, np.diag([0.0, sa2, sb2]), t_s)
    a2 = np.array([[0.0, -1.0], [0.0, 0.0]])
    f2, q2 = _van_loan(a2, np.diag([sa2 + 0.01, 1.0 + sb2]), t_s)
    (hf, hq), (af, aq) = nav.height_model(t_s), nav.airspeed_model(t_s)
    for got, want in ((hf, f3), (hq, q3), (af, f2), (aq, q2)):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-18)


def test_the_baro_noise_the_filter_assumes_is_the_sensors_noise() -> None:
    """R of the baro (m²) against the variance measured from the suite's readings: noise σ
    plus a quantiser of step q adds q²/12 (uniform rounding error).  A coarse quantiser
    (q = 12 Pa against σ = 0.5 Pa) makes the rounding term dominant."""
    spec = replace(SensorSpec(), baro_sigma_pa=0.5, baro_quantum_pa=12.0,
                   baro_bias_rw_pa_sqrt_s=0.0)
    nav = NavigationFilter(spec, DT)
    suite = SensorSuite(spec, DT, 7)
    err = []
    for k in range(200_000):  # 200 s, climbing 0.37 m/s: the truth crosses ~80 steps
        t = k * DT
        fr = suite.read(level(t, h=100.0 + 0.37 * t), (0.0, 0.0, -G))
        if fr.baro_fresh:
            err.append(fr.baro_h_m - (100.0 + 0.37 * t))
    measured = float(np.var(err))
    assert measured == pytest.approx((0.5 ** 2 + 12.0 ** 2 / 12.0) / (RHO * G) ** 2, rel=0.05)
    assert nav.r_baro == pytest.approx(measured, rel=0.05)


def test_a_baro_step_is_refused_then_the_height_reset_to_the_baro() -> None:
    """A +20 m baro step at 5 s: refused (innovation > 5σ), the height held by the IMU for
    reset_after_s = 1 s, then reset to the baro with one warning."""
    events: list[tuple[str, str]] = []
    suite = SensorSuite(QUIET, DT, 1, (SensorFault("baro_step", 5.0, value=20.0),))
    nav = NavigationFilter(SensorSpec(), DT, event=lambda t, lvl: events.append((t, lvl)))
    h = {}
    for k in range(8000):
        e = nav.update(suite.read(level(k * DT), (0.0, 0.0, -G)))
        h[k] = e.h_m
    assert h[4999] == pytest.approx(100.0, abs=0.01)
    assert all(abs(h[k] - 100.0) < 0.01 for k in range(5000, 5980))  # refused, not followed
    assert [lvl for _t, lvl in events] == ["warn"] and "baro refused" in events[0][0]
    assert h[7999] == pytest.approx(120.0, abs=0.05)  # the baro is the only height reference


def test_alpha_in_a_steep_bank_is_held_from_wings_level() -> None:
    """α̂ = θ − γ̂ holds wings level only; past 1.2 rad of bank α̂ keeps its last wings-level
    value, and a filter started in such a bank has none yet: 0, not a made-up angle."""
    def banked(t: float, phi: float) -> Measurement:
        return replace(level(t), phi_rad=phi)

    nav = NavigationFilter(SensorSpec(), DT)
    suite = SensorSuite(QUIET, DT, 1)
    e = nav.update(suite.read(banked(0.0, 1.3), (0.0, 0.0, -G)))
    assert e.alpha_rad == 0.0
    nav = NavigationFilter(SensorSpec(), DT)
    suite = SensorSuite(QUIET, DT, 1)
    for k in range(2000):
        e = nav.update(suite.read(banked(k * DT, 0.0 if k < 1000 else 1.3), (0.0, 0.0, -G)))
        if k == 999:
            wings_level = e.alpha_rad
    assert wings_level == pytest.approx(0.05, abs=1e-3)
    assert e.alpha_rad == wings_level


def test_a_frozen_pitot_is_replaced_by_gps_ground_speed_plus_the_wind() -> None:
    """25 m/s into a 5 m/s headwind (ground speed 20 m/s) for 60 s, the pitot blocked at
    60 s, then the airspeed ramps to 28 m/s over 3 s: the frozen reading is declared
    failed, and V̂ follows the IMU corrected by ground speed + the 5 m/s wind estimated
    while the pitot worked."""
    def truth(t: float) -> tuple[Measurement, tuple[float, float, float]]:
        v_dot = 1.0 if 61.0 <= t < 64.0 else 0.0
        v = 25.0 + min(max(t - 61.0, 0.0), 3.0)
        m = replace(level(t, v=v), vn_mps=v - 5.0)
        th = m.theta_rad  # γ = 0: the path is horizontal, θ = α
        return m, (math.cos(th) * v_dot + math.sin(th) * G, 0.0,
                   math.sin(th) * v_dot - math.cos(th) * G)

    events: list[tuple[str, str]] = []
    suite = SensorSuite(QUIET, DT, 1, (SensorFault("pitot_blocked", 60.0),))
    nav = NavigationFilter(SensorSpec(), DT, event=lambda t, lvl: events.append((t, lvl)))
    for k in range(round(80.0 / DT)):
        m, f = truth(k * DT)
        e = nav.update(suite.read(m, f))
        if k == round(59.0 / DT):
            assert e.v_mps == pytest.approx(25.0, abs=0.05) and not nav.pitot_failed
    assert nav.pitot_failed and any("declared failed" in t for t, _l in events)
    assert e.v_mps == pytest.approx(28.0, abs=0.3)


def test_a_filter_started_in_a_climb_knows_its_climb_rate_from_the_first_fix() -> None:
    """Started at 3 m/s of climb (the GPS fix at t = 0 gives it), the climb-rate estimate
    holds the truth from the first tick on: the first fix is compared with the estimate of
    gps_latency_s before it, which at the start is the estimate itself (a history holding
    anything else turns the first fix into a kick of ~K·3 m/s)."""
    err = run_estimator(replace(QUIET, baro_quantum_pa=0.0), 2.0)
    assert np.abs(err[:, 1]).max() < 0.02


@pytest.mark.parametrize("seed", [1, 2])
def test_the_climb_rate_estimate_is_as_good_as_its_own_sigma_says(seed: int) -> None:
    """With the realistic suite on the climbing truth, the climb-rate error over the filter's
    own σ has an RMS about 1 (measured 0.75–0.93 on seeds 1, 2: the model's GPS velocity
    noise is the sensor's), and the estimate (0.016–0.020 m/s RMS) beats the GPS's 0.05 m/s.
    A filter that trusted the GPS velocity 20× too much follows its noise (0.050–0.059 m/s)
    and states a σ 3× too small (RMS 5.0)."""
    spec = SensorSpec()
    suite, nav = SensorSuite(spec, DT, seed), NavigationFilter(spec, DT)
    err, z = [], []
    for k in range(round(40.0 / DT)):
        m, f = climbing(k * DT)
        e = nav.update(suite.read(m, f))
        if k * DT > 10.0:
            err.append(m.vd_mps - e.vd_mps)
            z.append(err[-1] / nav.hdot_sigma_mps)
    assert float(np.sqrt(np.mean(np.square(err)))) < 0.03
    assert 0.6 < float(np.sqrt(np.mean(np.square(z)))) < 1.6


def test_the_filters_states_are_what_their_estimates_read() -> None:
    """x_h = [ĥ, ḣ̂, vertical bias], x_v = [V̂, along-track bias]: the estimates the laws fly
    on, and biases near 0 on quiet sensors in still air."""
    nav = NavigationFilter(SensorSpec(), DT)
    suite = SensorSuite(QUIET, DT, 1)
    for k in range(3000):
        m, f = climbing(k * DT)
        e = nav.update(suite.read(m, f))
    assert len(nav.x_h) == 3 and len(nav.x_v) == 2
    assert nav.x_h[:2] == [nav.h, nav.hdot] == [e.h_m, -e.vd_mps]
    assert nav.x_v[0] == nav.v == e.v_mps
    assert abs(nav.x_h[2]) < 0.05 and abs(nav.x_v[1]) < 0.05


def test_the_rows_flags_say_when_there_was_no_gps_fix_and_when_the_pitot_was_failed() -> None:
    """sensor_faults.toml, flown: the row's gps_valid is 0 through the dropout (15-25 s) and 1
    outside it; pitot_failed is 0 until the estimator declares the blocked pitot (from 40 s)
    failed, and 1 from that event on.  It declares it once the reading has been still for
    pitot_frozen_s (1 s) *and* the GPS ground speed has moved by more than 1 m/s since the
    freeze: in calm air that waits on the flight.  Over the mission's seeds 0–9 the
    declaration came 1.0–2.2 s after the blockage but for seed 0's 5.2 s (1.0–2.0 s on the
    single-stream noise before the per-sensor streams, seed 0 then 1.0 s)."""
    from autopilot.flight.loop import Flight, run
    from autopilot.mission.mission import load_mission
    from autopilot.output.runner import ListWriter

    m = load_mission(REPO / "missions" / "sensor_faults.toml")
    fl = Flight(m, "ccntsm-hsmo")
    rows: list[tuple[float, ...]] = []
    run(fl, round(m.duration_s / m.dt_s), 10, [ListWriter(rows)])
    names = fl.schema.names
    t, gps, pitot = (np.array([r[names.index(c)] for r in rows])
                     for c in ("t_s", "gps_valid", "pitot_failed"))
    declared = [te for te, text, _ in fl.events if "declared failed" in text]
    assert len(declared) == 1 and 41.0 <= declared[0] < 46.0, list(fl.events)
    assert np.all(gps[(t > 15.01) & (t < 24.99)] == 0.0)
    assert np.all(gps[(t < 14.99) | (t > 25.5)] == 1.0)
    assert np.all(pitot[t < declared[0] - 0.011] == 0.0)
    assert np.all(pitot[t > declared[0] + 0.011] == 1.0)
