"""The port of ArduPilot's AP_TECS and AP_PitchController (autopilot/tick/ap_tecs.py,
ap_pitch.py) against things that do not come from its own code (docs/tecs_port.md):

- upstream's equations evaluated by hand, tick by tick, on fixed inputs (the numbers are
  written out below, in upstream's order and names, not through the port's functions);
- closed forms: the steady state at trim, the filters' step and ramp responses, the rate and
  slew limits, the integrator limits, the underspeed and bad-descent rules with their
  thresholds, checked every tick of a run from the logged values;
- the parameters' documented ranges and defaults;
- the compiled and the interpreted source give the same numbers bit for bit;
- a closed loop on a point-mass energy model settles on a height and speed step.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from autopilot.tick import ap_pitch, ap_tecs

A, T = ap_pitch, ap_tecs  # short names: the tests read like upstream's equations

REPO = Path(__file__).resolve().parent.parent
G = 9.80665  # ArduPilot's GRAVITY_MSS
DT = 0.02  # ArduPlane calls update_50hz and update_pitch_throttle at 50 Hz


class Tecs:
    """The port driven as ArduPlane drives AP_TECS: update_50hz, then update_pitch_throttle."""

    def __init__(self, tecs: T.TecsParams | None = None,
                 plane: T.PlaneParams | None = None) -> None:
        self.p = T.pack_params(tecs, plane)
        self.s = T.new_state()
        self.t = 0.0

    def tick(self, *, h: float, climb: float = 0.0, ax: float = 0.0, theta: float = 0.0,
             eas: float = 12.0, h_dem: float, v_dem: float = 12.0, phi: float = 0.0,
             load: float = 1.0) -> None:
        T.ap_tecs_update_50hz(self.p, self.s, DT, h, climb, ax, theta, eas, 1.0)
        T.ap_tecs_update_pitch_throttle(self.p, self.s, self.t, DT, h_dem, v_dem, theta, phi,
                                        load)
        self.t += DT

    def __getitem__(self, offset: int) -> float:
        return float(self.s[offset])


# ---------------------------------------------------------------------------------------------
# Parameters


def test_defaults_are_upstreams_and_pitch_limits_resolve_as_upstream() -> None:
    t, a = T.TecsParams(), T.PlaneParams()
    assert (t.CLMB_MAX, t.SINK_MIN, t.TIME_CONST, t.THR_DAMP, t.INTEG_GAIN) == (
        5.0, 2.0, 5.0, 0.5, 0.3)
    assert (t.PTCH_DAMP, t.SPDWEIGHT, t.SPD_OMEGA, t.VERT_ACC, t.HDEM_TCONST) == (
        0.3, 1.0, 2.0, 7.0, 3.0)
    # TECS_PITCH_MAX 15 within LIM_PITCH_MAX 20; TECS_PITCH_MIN 0 falls back to LIM_PITCH_MIN
    assert T.resolved_pitch_limits_deg(t, a) == (15.0, -25.0)
    assert T.resolved_pitch_limits_deg(T.TecsParams(PITCH_MAX=30.0, PITCH_MIN=-10.0), a) == (
        20.0, -10.0)
    assert T.resolved_pitch_limits_deg(T.TecsParams(PITCH_MAX=0.0), a) == (20.0, -25.0)
    p = T.pack_params()
    assert p[T.P_PMAX] == math.radians(15.0) and p[T.P_PMIN] == math.radians(-25.0)
    assert p[T.P_THR_CRUISE] == 0.45 and p[T.P_ACRUISE] == 12.0


@pytest.mark.parametrize(("cls", "name", "value", "words"), [
    (T.TecsParams, "TIME_CONST", 2.0, "TECS.TIME_CONST = 2.0 is outside"),
    (T.TecsParams, "PTCH_DAMP", 1.5, "[0.1, 1]"),
    (T.TecsParams, "HDEM_TCONST", 0.5, "HDEM_TCONST"),
    (T.TecsParams, "CLMB_MAX", math.nan, "finite"),
    (T.PlaneParams, "THR_SLEWRATE", 200.0, "THR_SLEWRATE"),
    (A.PitchParams, "TCONST", 0.3, "PTCH.TCONST = 0.3 is outside ArduPilot's documented "
                                   "range [0.4, 1]"),
    (A.PitchParams, "RATE_P", 0.05, "[0.08, 0.35]"),
    (A.PitchParams, "RATE_IMAX", 1.5, "RATE_IMAX"),
])
def test_out_of_range_parameters_are_refused_with_their_range(cls: type, name: str,
                                                              value: float,
                                                              words: str) -> None:
    with pytest.raises(ValueError) as e:
        cls(**{name: value})
    assert words in str(e.value)


def test_upstreams_own_defaults_pass_where_its_documented_range_excludes_them() -> None:
    c = A.PitchParams()  # RATE_P 0.04 < 0.08, RATE_D 0 < 0.001, RATE_FLTE 0 < 2
    assert (c.RATE_P, c.RATE_D, c.RATE_FLTE, c.RATE_FLTT, c.RATE_FLTD) == (0.04, 0.0, 0.0,
                                                                          3.0, 12.0)
    A.PitchParams(TCONST=1.0, RATE_P=0.35)  # the range's ends are in it
    with pytest.raises(ValueError, match="ARSPD_FBW_MAX"):
        T.PlaneParams(ARSPD_FBW_MIN=30.0, ARSPD_FBW_MAX=25.0)


# ---------------------------------------------------------------------------------------------
# AP_TECS by hand: upstream's equations on fixed inputs, first three ticks


def test_three_ticks_against_upstreams_equations_by_hand() -> None:
    """Defaults; the aircraft at 100 m, 12 m/s EAS (= TAS), level, no acceleration; demand
    100 m and 12 m/s at the first call, then a step to 110 m."""
    x = Tecs()
    x.tick(h=100.0, h_dem=100.0)
    # tick 0 — the first call resets (upstream: DT since boot > 0.2 s): TAS_state = EAS = 12,
    # TASmax = 22; TASmin = 9·√(_load_factor), and _load_factor is still 0 (it is set by
    # update_pitch_throttle, which runs after update_50hz): TASmin = 0 on this first tick.
    # _climb_rate_limit is still 0 when _update_STE_rate_lim runs, so STEdot_max = 0 and
    # STEdot_min = −2·g.  The speed demand (TAS_dem from the 50 Hz update: 0, the EAS demand
    # is not set yet) stays 0 within [0, 22], then the reset puts TAS_dem_adj at
    # TAS_state = 12.  Height demand = height: every error is 0.
    assert x[T.S_TAS] == 12.0 and x[T.S_TASMAX] == 22.0 and x[T.S_TASMIN] == 0.0
    assert x[T.S_STEDOT_MAX] == 0.0 and x[T.S_STEDOT_MIN] == -2.0 * G
    assert x[T.S_TASDEM] == 0.0 and x[T.S_TASADJ] == 12.0
    assert x[T.S_HDEM] == pytest.approx(100.0, abs=1e-12) and x[T.S_HRATE] == 0.0
    # pitch: SEBdot_dem = 0 → 0 rad; throttle = nomThr + 0 = TRIM_THROTTLE = 45 %
    assert abs(x[T.S_PITCH]) < 1e-15 and x[T.S_THR] == pytest.approx(0.45, abs=1e-14)
    assert x[T.S_CLIMB_LIM] == 5.0

    x.tick(h=100.0, h_dem=110.0)
    # tick 1 — 50 Hz: TAS_dem = EAS_dem·EAS2TAS = 12 (tick 0's demand); TASmax winds back up
    # at 0.5·STEdot_max/TAS = 0 (STEdot_max was 0): 22; TASmin = 9·√1.  The speed filter
    # sees no error.
    assert x[T.S_TASDEM] == 12.0 and x[T.S_TASMAX] == 22.0 and x[T.S_TAS] == 12.0
    assert x[T.S_TASMIN] == 9.0
    # _update_STE_rate_lim: 5·g and −2·g
    ste_max, ste_min = 5.0 * G, -2.0 * G
    assert x[T.S_STEDOT_MAX] == ste_max
    # height: 2-point average (110 + 100)/2 = 105, limited to 100 + CLMB_MAX·DT = 100.1;
    # HDEM_TCONST = 3 s: rate = (100.1 − 100)/3, lpf = 100 + 0.1·DT/(DT + 3)
    coef = DT / (DT + 3.0)
    h_dem = 100.1 * coef + (1.0 - coef) * 100.0
    h_rate = (100.1 - 100.0) / 3.0
    assert x[T.S_HRL] == pytest.approx(100.1, abs=1e-12)
    assert x[T.S_HDEM] == pytest.approx(h_dem, rel=1e-15)
    assert x[T.S_HDEM] == pytest.approx(100.000662251656, abs=1e-11)
    assert x[T.S_HRATE] == pytest.approx(0.0333333333333, rel=1e-11)
    # energies: SPE error = (h_dem − 100)·g, no kinetic error, no rates
    spe_err = (h_dem - 100.0) * G
    # pitch (weights 1, 1): SEBdot_dem = h_rate·g + SEB_err/5; damping 0.3 on the error
    sebdot_dem = h_rate * G + spe_err / 5.0
    total = sebdot_dem + sebdot_dem * 0.3
    gain_inv = 12.0 * G
    delta = sebdot_dem * 0.3 * DT  # INTEG_GAIN·DT, well inside 10 % of the range
    pitch1 = (total + delta) / gain_inv
    assert x[T.S_ISEB] == pytest.approx(delta, rel=1e-14)
    assert x[T.S_IKE] == 0.0
    assert x[T.S_PITCH] == pytest.approx(pitch1, rel=1e-13)
    assert x[T.S_PITCH] == pytest.approx(0.00364219, rel=1e-5)  # by calculator
    # throttle: STE error = SPE error (within [min(72 − 242, 0), max(72 − 40.5, 0)]);
    # STEdot_dem = SPE error/5; the 2·DT filter from 0; K = 1/(5·(ste_max − ste_min))
    ste_err = spe_err
    stedot_err = 2.0 * DT * (spe_err / 5.0)
    k = 1.0 / (5.0 * (ste_max - ste_min))
    ff = 0.45 + (spe_err / 5.0) / (ste_max - ste_min)
    integ = ste_err * 0.3 * DT * k
    thr1 = (ste_err + stedot_err * 0.5) * k + ff + integ
    assert x[T.S_STEDOT_ERR_LAST] == pytest.approx(stedot_err, rel=1e-13)
    assert x[T.S_ITHR] == pytest.approx(integ, rel=1e-13)
    assert x[T.S_THR] == pytest.approx(thr1, rel=1e-14)

    x.tick(h=100.0, h_dem=110.0)
    # tick 2: the average is now (110 + 110)/2, still limited: 100.2; the lpf moves on
    h_dem2 = 100.2 * coef + (1.0 - coef) * h_dem
    h_rate2 = (100.2 - h_dem) / 3.0
    assert x[T.S_HDEM] == pytest.approx(h_dem2, rel=1e-15)
    spe_err2 = (h_dem2 - 100.0) * G
    sebdot2 = h_rate2 * G + spe_err2 / 5.0
    delta2 = sebdot2 * 0.3 * DT
    pitch2 = (sebdot2 * 1.3 + delta + delta2) / gain_inv
    assert x[T.S_PITCH] == pytest.approx(pitch2, rel=1e-13)
    stedot_err2 = 2.0 * DT * (spe_err2 / 5.0) + (1.0 - 2.0 * DT) * stedot_err
    integ2 = integ + spe_err2 * 0.3 * DT * k
    ff2 = 0.45 + (spe_err2 / 5.0) / (ste_max - ste_min)
    thr2 = (spe_err2 + stedot_err2 * 0.5) * k + ff2 + integ2
    assert x[T.S_THR] == pytest.approx(thr2, rel=1e-14)


# ---------------------------------------------------------------------------------------------
# AP_TECS: closed forms


def test_steady_state_at_trim_is_exactly_trim_throttle_and_level_pitch() -> None:
    x = Tecs()
    for _ in range(500):
        x.tick(h=250.0, h_dem=250.0, eas=12.0, v_dem=12.0)
        assert x[T.S_THR] == 0.45 and x[T.S_PITCH] == 0.0
    assert x[T.S_ITHR] == 0.0 and x[T.S_ISEB] == 0.0 and x[T.S_IKE] == 0.0
    assert x[T.S_CLIMB_SC] == pytest.approx(1.0, abs=1e-15)


def test_speed_filter_with_the_accelerometer_and_masters_high_pass() -> None:
    """A ramp V = 12 + a·t measured exactly with its acceleration: the filter's integrator
    (the accelerometer's bias estimate) goes to 0 and TAS to the measurement one forward-Euler
    step ahead (TAS_n = V_n + a·DT: the error is taken before the step); _vel_dot_lpf
    follows the 1st-order lag a·(1 − (1 − α)ⁿ), α = DT/(DT + TIME_CONST), so SKEdot is the
    high-passed TAS·a·(1 − α)ⁿ.  Without the accelerometer the integrator carries a instead."""
    a = 0.5
    x, y = Tecs(), Tecs()
    alpha = DT / (DT + 5.0)
    n_ticks = 1000
    for n in range(n_ticks + 1):
        v = 12.0 + a * n * DT
        x.tick(h=100.0, h_dem=100.0, eas=v, v_dem=v, ax=a)
        y.tick(h=100.0, h_dem=100.0, eas=v, v_dem=v, ax=0.0)
        if n >= 1:  # tick 0 resets the filter; tick n has seen n samples
            assert x[T.S_VDOT] == pytest.approx(a, rel=1e-15)
            assert x[T.S_VDOT_LPF] == pytest.approx(a * (1.0 - (1.0 - alpha) ** n), rel=1e-12)
            assert x[T.S_SKEDOT] == pytest.approx(x[T.S_TAS] * a * (1.0 - alpha) ** n,
                                                  rel=1e-9, abs=1e-12)
    v_end = 12.0 + a * n_ticks * DT
    assert x[T.S_IDTAS] == pytest.approx(0.0, abs=1e-9)
    assert x[T.S_TAS] == pytest.approx(v_end + a * DT, abs=1e-9)
    assert y[T.S_IDTAS] == pytest.approx(a, abs=1e-6)
    assert y[T.S_TAS] == pytest.approx(v_end + a * DT, abs=1e-6)


def test_energy_rate_error_filter_has_coefficient_two_dt() -> None:
    """A steady 0.1 m/s sink measured at the height demand: the raw STEdot error is
    0.1·g every tick, and the filtered one is 0.1·g·(1 − (1 − 2·DT)ⁿ) (τ = 0.5 s at 50 Hz)."""
    x = Tecs()
    x.tick(h=100.0, h_dem=100.0, climb=-0.1)  # tick 0: SPEdot already −0.1·g
    for n in range(1, 60):
        x.tick(h=100.0, h_dem=100.0, climb=-0.1)
        want = 0.1 * G * (1.0 - (1.0 - 2.0 * DT) ** (n + 1))
        assert x[T.S_STEDOT_ERR_LAST] == pytest.approx(want, rel=1e-12)


def test_height_demand_rate_limit_and_freeze_on_throttle_saturation() -> None:
    x = Tecs()
    x.tick(h=100.0, h_dem=100.0)
    for n in range(1, 11):  # a 100 m step: CLMB_MAX·DT a tick, from the 2-point average on
        x.tick(h=100.0, h_dem=200.0)
        assert x[T.S_HRL] == pytest.approx(100.0 + 5.0 * DT * n, abs=1e-12)
    # throttle at its maximum: a rising raw demand is held at the last input
    x.s[T.S_THR_CLIP] = T.CLIP_MAX
    before = x[T.S_HIN_PREV]
    x.tick(h=100.0, h_dem=300.0)
    assert x[T.S_HIN] == before == 200.0
    # a falling one is not held (max climb condition only blocks rises)
    x.s[T.S_THR_CLIP] = T.CLIP_MAX
    x.tick(h=100.0, h_dem=150.0)
    assert x[T.S_HIN] == 150.0


def test_airspeed_limit_winds_down_while_throttle_is_saturated() -> None:
    plane = T.PlaneParams(TRIM_ARSPD_CM=1500.0)
    x = Tecs(plane=plane)
    for _ in range(5):
        x.tick(h=100.0, h_dem=100.0)
    assert x[T.S_TASMAX] == 22.0
    step = DT * 0.5 * (-2.0 * G) / max(12.0, 9.0)  # 0.5·STEdot_min/max(TAS, TASmin_eas)
    tasmax = 22.0
    for _ in range(500):
        x.s[T.S_THR_CLIP] = T.CLIP_MAX
        x.tick(h=100.0, h_dem=100.0)
        tasmax = max(tasmax + step, 15.0)  # floored at the cruise speed (TRIM_ARSPD_CM)
        assert x[T.S_TASMAX] == pytest.approx(tasmax, abs=1e-12)
    assert x[T.S_TASMAX] == 15.0
    x.tick(h=100.0, h_dem=100.0)  # free again: back up at 0.5·STEdot_max/TAS
    assert x[T.S_TASMAX] == pytest.approx(15.0 + DT * 0.5 * 5.0 * G / 12.0, abs=1e-12)


def _open_loop_run(x: Tecs, ticks: int, **inputs: float) -> list[dict[str, float]]:
    """Ticks with held inputs, logging what the rules read (the values before each tick and
    after it)."""
    log = []
    for _ in range(ticks):
        before = {"thr": x[T.S_THR], "under": x[T.S_UNDERSPEED], "bad": x[T.S_BAD_DESCENT],
                  "start": x[T.S_US_START]}
        x.tick(**inputs)
        log.append({**before, "t": x[T.S_NOW], "tas": x[T.S_TAS], "tasmin": x[T.S_TASMIN],
                    "h": x[T.S_HGT], "hdem": x[T.S_HDEM], "under_now": x[T.S_UNDERSPEED],
                    "bad_now": x[T.S_BAD_DESCENT], "ste": x[T.S_STE_ERR],
                    "stedot": x[T.S_SPEDOT] + x[T.S_SKEDOT], "thr_now": x[T.S_THR]})
    return log


def _underspeed_rule(r: dict[str, float], start: float) -> tuple[float, float]:
    """Upstream's _detect_underspeed on logged values: (flag, start time)."""
    under = r["under"]
    if under and r["tas"] >= 1.15 * r["tasmin"] and r["t"] - start > 3.0:
        under = 0.0
    if (r["tas"] < 0.9 * r["tasmin"] and r["thr"] >= 0.95) or (r["h"] < r["hdem"] and under):
        if r["tas"] < 0.9 * r["tasmin"]:
            start = r["t"]
        return 1.0, start
    return 0.0, start


def test_underspeed_protection_and_its_hysteresis() -> None:
    x = Tecs()
    x.tick(h=100.0, h_dem=100.0, eas=7.0)
    x.s[T.S_THR] = 1.0  # as if the last tick had demanded full throttle
    log = _open_loop_run(x, 50, h=100.0, h_dem=120.0, eas=7.0)  # below 0.9·9 = 8.1 m/s
    # the speed rises to 10 m/s (> 8.1, < 1.15·9 = 10.35) below the height demand: held
    log += _open_loop_run(x, 500, h=100.0, h_dem=120.0, eas=10.0)
    assert all(r["under_now"] == 1.0 for r in log)
    # at 11 m/s (> 10.35) it clears, 3 s after the speed last was below 8.1 m/s
    log2 = _open_loop_run(x, 300, h=100.0, h_dem=120.0, eas=11.0)
    cleared = [r["t"] for r in log2 if r["under_now"] == 0.0]
    assert cleared
    last_below = max(r["t"] for r in log + log2 if r["tas"] < 8.1)
    first_fast = min(r["t"] for r in log2 if r["tas"] >= 10.35)
    assert cleared[0] == pytest.approx(max(last_below + 3.0 + DT, first_fast), abs=1.5 * DT)
    # every tick of the run follows the rule with thresholds 0.9, 1.15 and 3 s
    start = 0.0
    for r in log + log2:
        flag, start = _underspeed_rule(r, start)
        assert flag == r["under_now"]
    # while underspeed: full throttle, pitch for speed only (SPE weight 0)
    assert all(r["thr_now"] == 1.0 for r in log)
    # above the height demand it clears as soon as the speed is above 0.9·TASmin
    y = Tecs()
    y.tick(h=100.0, h_dem=100.0, eas=7.0)
    y.s[T.S_THR] = 1.0
    _open_loop_run(y, 5, h=100.0, h_dem=100.0, eas=7.0)
    assert y[T.S_UNDERSPEED] == 1.0
    log3 = _open_loop_run(y, 200, h=130.0, h_dem=100.0, eas=8.5)
    first = next(r for r in log3 if r["under_now"] == 0.0)
    assert first["tas"] >= 8.1 and first["t"] < 3.0 + y[T.S_US_START]


def test_bad_descent_detection_follows_upstreams_rule() -> None:
    """An unachievable speed demand (28 m/s; the aircraft stays at 12 m/s, sinking): the
    STE error passes 200 J/kg at full throttle → TAS demand = TASmin until it is ≤ 0."""
    plane = T.PlaneParams(ARSPD_FBW_MAX=30.0, TRIM_ARSPD_CM=2500.0)
    x = Tecs(plane=plane)
    x.tick(h=100.0, h_dem=100.0)
    log = _open_loop_run(x, 1500, h=95.0, h_dem=100.0, eas=12.0, v_dem=28.0, climb=-0.5)
    assert any(r["bad_now"] for r in log), "the scenario never set bad descent"
    for r in log:
        want = ((not r["under_now"] and r["ste"] > 200.0 and r["stedot"] < 0.0
                 and r["thr_now"] >= 0.9) or (r["bad"] and not r["under_now"]
                                              and r["ste"] > 0.0))
        assert float(want) == r["bad_now"]
    # once set, the next tick's speed demand is TASmin
    i = next(i for i, r in enumerate(log) if r["bad_now"])
    x2 = Tecs(plane=plane)
    x2.tick(h=100.0, h_dem=100.0)
    _open_loop_run(x2, i + 2, h=95.0, h_dem=100.0, eas=12.0, v_dem=28.0, climb=-0.5)
    assert x2[T.S_TASDEM] == x2[T.S_TASMIN] == 9.0


def test_rate_limits_slew_and_integrator_limits_hold_every_tick() -> None:
    """A large open-loop demand (height and speed) with noisy inputs: THR_SLEWRATE on the
    FF + PD part, VERT_ACC on the pitch demand, the throttle integrator within its limits
    (within ±0.5·range), the SEB integrator within its 5° margins, I_KE within 25 % of the
    pitch range — each reached at least once."""
    rng = np.random.default_rng(27)
    x = Tecs()
    x.tick(h=100.0, h_dem=100.0)
    incr_thr = DT * 1.0 * 100.0 * 0.01
    hit = {"slew": 0, "vacc": 0, "ithr": 0, "ike": 0}
    for n in range(3000):
        last_thr, last_pitch = x[T.S_LAST_THR], x[T.S_PITCH]
        v = 12.0 + 4.0 * math.sin(0.05 * n) + rng.normal(0.0, 0.3)
        x.tick(h=100.0 + rng.normal(0.0, 1.0), climb=rng.normal(0.0, 0.5),
               ax=rng.normal(0.0, 1.0), eas=v, h_dem=100.0 + 40.0 * (n // 500 % 2),
               v_dem=12.0 + 6.0 * (n // 700 % 2), phi=0.3 * math.sin(0.01 * n))
        d_thr = x[T.S_LAST_THR] - last_thr
        assert abs(d_thr) <= incr_thr + 1e-12
        hit["slew"] += abs(d_thr) >= incr_thr - 1e-12
        incr_pitch = DT * 7.0 / x[T.S_TAS]
        assert abs(x[T.S_PITCH] - last_pitch) <= incr_pitch + 1e-12
        hit["vacc"] += abs(x[T.S_PITCH] - last_pitch) >= incr_pitch - 1e-12
        assert x[T.S_ITHR_MIN] - 1e-12 <= x[T.S_ITHR] <= x[T.S_ITHR_MAX] + 1e-12
        assert abs(x[T.S_ITHR]) <= 0.5 + 1e-12
        hit["ithr"] += x[T.S_ITHR] in (x[T.S_ITHR_MIN], x[T.S_ITHR_MAX])
        assert x[T.S_ISEB_MIN] - 1e-9 <= x[T.S_ISEB] <= x[T.S_ISEB_MAX] + 1e-9
        ke_lim = 0.25 * math.radians(15.0 + 25.0) * x[T.S_TAS] * G
        assert abs(x[T.S_IKE]) <= ke_lim * (1.0 + 1e-12)
        hit["ike"] += abs(x[T.S_IKE]) >= ke_lim * (1.0 - 1e-12)
        assert math.radians(-25.0) <= x[T.S_PITCH] <= math.radians(15.0)
        assert 0.0 <= x[T.S_THR] <= 1.0
    assert all(hit.values()), hit


@pytest.mark.parametrize(("weight", "which"), [(2.0, "speed only"), (0.0, "height only")])
def test_speed_weight_end_points_cap_both_weights_at_one(weight: float, which: str) -> None:
    """SPDWEIGHT 2: pitch ignores height (SPE weight 0, SKE weight min(2, 1) = 1);
    SPDWEIGHT 0: pitch ignores speed."""
    x = Tecs(T.TecsParams(SPDWEIGHT=weight))
    x.tick(h=100.0, h_dem=100.0)
    for _ in range(100):
        if which == "speed only":
            x.tick(h=100.0, h_dem=150.0)  # a height error, the speed on demand
        else:
            x.tick(h=100.0, h_dem=100.0, eas=14.0, v_dem=14.0)  # the speed moves, not height
    assert x[T.S_SKE_W] == (1.0 if weight == 2.0 else 0.0)
    assert abs(x[T.S_PITCH_UNC]) < 1e-12  # 0 but for the round-off of h_dem ≈ h


def test_speed_trim_integrator_step() -> None:
    """I_KE grows by (SKE_est − SKE_dem)·SKE_weight·DT/TIME_CONST while the pitch is not
    saturated."""
    x = Tecs()
    x.tick(h=100.0, h_dem=100.0, eas=12.0, v_dem=12.0)
    x.tick(h=100.0, h_dem=100.0, eas=12.0, v_dem=11.0)  # the speed demand drops 1 m/s
    ike0 = x[T.S_IKE]
    x.tick(h=100.0, h_dem=100.0, eas=12.0, v_dem=11.0)
    assert x[T.S_IKE] - ike0 == pytest.approx(
        (x[T.S_SKE_EST] - x[T.S_SKE_DEM]) * 1.0 * DT / 5.0, rel=1e-12)


# ---------------------------------------------------------------------------------------------
# AP_PitchController on AC_PID


def test_speed_scaler_and_its_clamps() -> None:
    assert A.ap_speed_scaler(12.0, 15.0, 9.0, 22.0) == 1.25
    assert A.ap_speed_scaler(100.0, 15.0, 9.0, 22.0) == pytest.approx(15.0 / 44.0)
    assert A.ap_speed_scaler(1.0, 15.0, 9.0, 22.0) == pytest.approx(15.0 / (0.7 * 9.0))
    assert A.ap_speed_scaler(0.0, 15.0, 9.0, 22.0) == pytest.approx(15.0 / 6.3)
    assert A.ap_speed_scaler(3.0, 15.0, 2.0, 22.0) == pytest.approx(15.0 / 3.5)  # min ≥ 5


def test_roll_compensation_and_the_roll_limit_fade() -> None:
    q = A.pack_pitch_params()
    off, inv = A.ap_pitch_coordination_offset(q, math.radians(30.0), 0.0, 20.0, 1.0)
    # (g/V)·tan φ·sin φ = 0.4903325 · 0.5773503 · 0.5 = 0.1415469 rad/s = 8.110034 deg/s
    assert not inv and off == pytest.approx(8.110034, rel=1e-6)
    assert off == pytest.approx(math.degrees(G / 20.0 * math.tan(math.pi / 6) * 0.5),
                                rel=1e-15)
    off2, _ = A.ap_pitch_coordination_offset(q, math.radians(30.0), math.radians(60.0),
                                             20.0, 1.0)
    assert off2 == pytest.approx(0.5 * off, rel=1e-12)  # × cos θ
    off3, _ = A.ap_pitch_coordination_offset(q, math.radians(30.0), math.radians(71.0),
                                             20.0, 1.0)
    assert off3 == 0.0
    # past LIM_ROLL_CD + 5° (50°) the rate demand fades linearly to 0 at 90°: at 70°, ½
    c = A.new_pitch_state()
    roll = math.radians(70.0)
    off70, _ = A.ap_pitch_coordination_offset(q, roll, 0.0, 20.0, 1.0)
    A.ap_pitch_servo_out(q, c, 500.0, 1.0, False, roll, 0.0, 0.0, 20.0, 1.0, DT, 0.0)
    assert c[A.C_DESIRED] == pytest.approx(0.5 * (5.0 / 0.5 + off70), rel=1e-12)


def test_first_pitch_ticks_by_hand() -> None:
    """Defaults (P 0.04, I 0.15, D 0, FF 0.345, IMAX 0.666, FLTT 3 Hz, FLTD 12 Hz, SMAX 150),
    a 2° error, TCONST 0.5 → 4 deg/s demanded; q = 0.01 rad/s; scaler 1.25 at 12 m/s."""
    q, c = A.pack_pitch_params(), A.new_pitch_state()
    s = 1.25
    out = A.ap_pitch_servo_out(q, c, 200.0, s, False, 0.0, 0.0, 0.01, 12.0, 1.0, DT, 0.0)
    # tick 0: AC_PID resets its filters to the input: target = rad(4)·s², error = target −
    # q·s², no derivative; I = error·0.15·DT; P = error·0.04; the slew limiter's first
    # input is 0 (no P + D yet): modifier 1; FF = deg(target·0.345/(s·1)).
    target = math.radians(4.0) * s * s
    error = target - 0.01 * s * s
    i0 = error * 0.15 * DT
    p0 = error * 0.04
    ff0 = math.degrees(target * 0.345 / s)
    assert c[A.C_INTEG] == pytest.approx(i0, rel=1e-15)
    want0 = ff0 + math.degrees(p0 + i0)
    assert out == pytest.approx(100.0 * want0, rel=1e-14)
    # by calculator: FF = 4 deg/s·1.25²·0.345/1.25 = 1.725°; error 0.093458 rad/s;
    # P + I = 0.093458·(0.04 + 0.15·0.02) rad = 0.230255° → 195.5255 cd
    assert out == pytest.approx(195.5255, rel=1e-6)
    # tick 1: the demand now 6 deg/s (3° error): the target filter at 3 Hz moves by α
    out1 = A.ap_pitch_servo_out(q, c, 300.0, s, False, 0.0, 0.0, 0.01, 12.0, 1.0, DT, 20.0)
    alpha_t = DT / (DT + 1.0 / (2.0 * math.pi * 3.0))
    target1 = target + alpha_t * (math.radians(6.0) * s * s - target)
    error1 = target1 - 0.01 * s * s
    i1 = i0 + error1 * 0.15 * DT
    want1 = math.degrees(target1 * 0.345 / s) + math.degrees(error1 * 0.04 + i1)
    assert c[A.C_DMOD] == 1.0
    assert out1 == pytest.approx(100.0 * want1, rel=1e-14)


def test_target_and_derivative_filters_at_3_and_12_hz() -> None:
    """Step responses of AC_PID's target filter (FLTT 3 Hz) and derivative filter (FLTD
    12 Hz), at 50 Hz and at 1 kHz: 1 − (1 − α)ⁿ with α = dt/(dt + 1/(2π f))."""
    for dt in (0.02, 0.001):
        q = A.pack_pitch_params(A.PitchParams(RATE_D=0.01, RATE_SMAX=0.0))
        c = A.new_pitch_state()
        A.ap_pid_update_all(q, c, 0.0, 0.0, dt, False, 0.0)
        at = dt / (dt + 1.0 / (2.0 * math.pi * 3.0))
        for n in range(1, 40):
            A.ap_pid_update_all(q, c, 1.0, 0.0, dt, False, n * dt * 1000.0)
            assert c[A.C_TARGET] == pytest.approx(1.0 - (1.0 - at) ** n, rel=1e-12)
        # the derivative of an error ramp (slope 2/s, measurement falling) is filtered at
        # 12 Hz: d_n = 2·(1 − (1 − α_D)ⁿ)
        c = A.new_pitch_state()
        A.ap_pid_update_all(q, c, 0.0, 0.0, dt, False, 0.0)
        ad = dt / (dt + 1.0 / (2.0 * math.pi * 12.0))
        for n in range(1, 40):
            A.ap_pid_update_all(q, c, 0.0, -2.0 * n * dt, dt, False, 0.0)
            assert c[A.C_DERIV] == pytest.approx(2.0 * (1.0 - (1.0 - ad) ** n), rel=1e-9)


def test_integrator_freeze_lock_and_limit() -> None:
    q = A.pack_pitch_params()
    c = A.new_pitch_state()
    # a big error: the output passes 45 notional degrees, the integrator then only shrinks
    for n in range(200):
        A.ap_pitch_servo_out(q, c, 5000.0, 1.0, False, 0.0, 0.0, 0.0, 12.0, 1.0, DT,
                             n * 20.0)
    assert abs(c[A.C_LAST_OUT]) >= 45.0
    i_before = c[A.C_INTEG]
    assert 0.0 < i_before < 0.666
    A.ap_pitch_servo_out(q, c, 5000.0, 1.0, False, 0.0, 0.0, 0.0, 12.0, 1.0, DT, 4000.0)
    assert c[A.C_INTEG] == i_before  # same-sign error: frozen
    A.ap_pitch_servo_out(q, c, -5000.0, 1.0, False, 0.0, 0.0, 2.0, 12.0, 1.0, DT, 4020.0)
    assert c[A.C_INTEG] < i_before  # opposite error: it may shrink
    # at or below half of ARSPD_FBW_MIN the integrator is locked
    c2 = A.new_pitch_state()
    A.ap_pitch_servo_out(q, c2, 100.0, 1.0, False, 0.0, 0.0, 0.0, 4.5, 1.0, DT, 0.0)
    A.ap_pitch_servo_out(q, c2, 100.0, 1.0, False, 0.0, 0.0, 0.0, 4.5, 1.0, DT, 20.0)
    assert c2[A.C_INTEG] == 0.0
    # IMAX bounds it (small error, the output never reaches 45°, 10 000 ticks)
    c3 = A.new_pitch_state()
    for n in range(10000):
        A.ap_pitch_servo_out(q, c3, 100.0, 1.0, False, 0.0, 0.0, 0.0, 12.0, 1.0, DT,
                             n * 20.0)
        assert abs(c3[A.C_INTEG]) <= 0.666
    assert c3[A.C_INTEG] == 0.666
    # disable_integrator resets it
    A.ap_pitch_servo_out(q, c3, 100.0, 1.0, True, 0.0, 0.0, 0.0, 12.0, 1.0, DT, 2e5)
    assert c3[A.C_INTEG] == 0.0


def test_slew_limiter_modifier_bounds() -> None:
    """SMAX 0: modifier 1.  A slow P + D: 1.  A fast oscillation of P + D: below 1, never
    below the floor SMAX/(SMAX + 1.5·(10·SMAX − SMAX)) of the 10·SMAX cap on the peaks."""
    c = A.new_pitch_state()
    assert A.ap_slew_modifier(c, 100.0, DT, 0.0, 0.0, 1.0) == 1.0
    c = A.new_pitch_state()
    for n in range(500):
        m = A.ap_slew_modifier(c, 0.5 * math.sin(0.01 * n), DT, n * 20.0, 150.0, 1.0)
        assert m == 1.0
    c = A.new_pitch_state()
    mods = []
    for n in range(500):
        sample = 20.0 * (1.0 if (n // 2) % 2 else -1.0)  # ±20 every 40 ms
        mods.append(A.ap_slew_modifier(c, sample, DT, n * 20.0, 150.0, 1.0))
    floor = 150.0 / (150.0 + 1.5 * 9.0 * 150.0)
    assert min(mods) >= floor - 1e-12
    assert mods[-1] < 0.5


# ---------------------------------------------------------------------------------------------
# Compiled and interpreted; closed loop


_SCENARIO = """
import json, math, sys
import numpy as np
from autopilot.tick import ap_pitch as A, ap_tecs as T
p, s = T.pack_params(), T.new_state()
q, c = A.pack_pitch_params(), A.new_pitch_state()
rng = np.random.default_rng(5)
outs = []
for n in range(400):
    t = n * 0.02
    T.ap_tecs_update_50hz(p, s, 0.02, 100.0 + rng.normal(), rng.normal(), rng.normal(),
                          0.05 * rng.normal(), 12.0 + rng.normal(), 1.0)
    T.ap_tecs_update_pitch_throttle(p, s, t, 0.02, 100.0 + 20.0 * (n > 100), 14.0, 0.0,
                                    0.2, 1.02)
    e = A.ap_pitch_servo_out(q, c, math.degrees(s[T.S_PITCH]) * 100.0, 1.2, False, 0.2,
                             0.01, rng.normal() * 0.1, 12.0, 1.0, 0.02, t * 1000.0)
    outs.append([float(s[T.S_PITCH]), float(s[T.S_THR]), float(e)])
print(json.dumps({"mode": T.COMPILED, "out": outs, "s": s.tolist(), "c": c.tolist()}))
"""


def _scenario(env_extra: dict[str, str]) -> dict[str, object]:
    env = {**os.environ, "FLYWING_NATIVE": "nobuild", **env_extra}
    r = subprocess.run([sys.executable, "-c", _SCENARIO], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=600, check=True)
    return dict(json.loads(r.stdout))


def test_compiled_and_interpreted_agree_bit_for_bit() -> None:
    jit = _scenario({"FLYWING_NATIVE": "0"})
    interp = _scenario({"NUMBA_DISABLE_JIT": "1"})
    assert jit["mode"] == "jit" and interp["mode"] == "interpreted"
    assert jit["out"] == interp["out"]
    assert jit["s"] == interp["s"] and jit["c"] == interp["c"]


def test_closed_loop_on_a_point_mass_energy_model() -> None:
    """TECS + the pitch loop on a point mass whose throttle fits TECS's assumptions (the
    energy rate spans CLMB_MAX·g … −SINK_MIN·g over 0–100 % at cruise, trim at
    TRIM_THROTTLE), the pitch following the elevator through a first-order attitude lag and
    the flight path following the pitch: a 10 m climb and a 12 → 14 m/s speed step settle,
    unsaturated."""
    x = Tecs()
    q, c = A.pack_pitch_params(), A.new_pitch_state()
    m_per_thr = (5.0 * G + 2.0 * G) / 12.0  # specific force per unit throttle at 12 m/s
    kd = 0.45 * m_per_thr / 144.0  # drag/m = kd·V², trim at 45 %
    h, v, theta, qr, gamma = 100.0, 12.0, 0.0, 0.0, 0.0
    thr = 0.45
    sub = 20  # 1 kHz plant
    hist = []
    for n in range(50 * 90):
        t = n * DT
        h_dem = 110.0 if t > 5.0 else 100.0
        v_dem = 14.0 if t > 40.0 else 12.0
        vdot = (thr - 0.45) * m_per_thr + kd * (144.0 - v * v) - G * math.sin(gamma)
        x.tick(h=h, climb=v * math.sin(gamma), ax=vdot + G * math.sin(theta), theta=theta,
               eas=v, h_dem=h_dem, v_dem=v_dem)
        thr = x[T.S_THR]
        err_cd = math.degrees(x[T.S_PITCH] - theta) * 100.0
        scaler = A.ap_speed_scaler(v, 15.0, 9.0, 22.0)
        elev_cd = A.ap_pitch_servo_out(q, c, err_cd, scaler, False, 0.0, theta, qr, v, 1.0,
                                       DT, t * 1000.0)
        for _ in range(sub):  # q follows the elevator (rate per notional degree ∝ V²)
            dt = DT / sub
            q_cmd = math.radians(elev_cd / 100.0) * (v / 15.0) ** 2 / 0.345 * 1.0
            qr += (q_cmd - qr) * dt / 0.05
            theta += qr * dt
            gamma += (theta - gamma) * dt / 0.3
            vdot = (thr - 0.45) * m_per_thr + kd * (144.0 - v * v) - G * math.sin(gamma)
            v += vdot * dt
            h += v * math.sin(gamma) * dt
        hist.append((t, h, v, thr, x[T.S_PITCH]))
    end = [r for r in hist if r[0] > 85.0]
    assert all(abs(r[1] - 110.0) < 0.5 for r in end), end[-1]
    assert all(abs(r[2] - 14.0) < 0.3 for r in end), end[-1]
    assert all(0.05 < r[3] < 0.95 for r in end)
    mid = [r for r in hist if 30.0 < r[0] < 40.0]
    assert all(abs(r[1] - 110.0) < 1.0 for r in mid)
