"""The composed schemes (observer + law + limits) flown in closed loop on the reference ODE.

Plant: :mod:`tests.odesim` — RK4 of ``model.rhs`` at 1 ms with the command held over the step,
the paper's 3 sin t headwind (through its rate; V is airspeed), 20 % throttle loss from 15 s,
20 % elevator loss from 35 s, the airframe's travel limits, full-state measurement, ρ = 1.2682.
Reference: the paper's printed profile (``PaperReference("paper-exact")``, as
``missions/paper.toml`` flies it) unless a test says otherwise.

The numeric bounds below were measured with this simulator (figures in the comments) and carry
a margin; the structural checks (continuity as dt → 0, no NaN, the held command) do not depend
on measured values.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import numpy as np
import pytest
from odesim import OdeRun, OdeScenario, simulate, step_reference

from autopilot.controllers.paper.registry import PAPER_PARAMS, gain_values, with_gains
from autopilot.controllers.paper.scheme import SCHEMES, default_config, make_scheme
from autopilot.core.messages import Measurement
from autopilot.guidance.shaping import PaperReference
from autopilot.model.dynamics import trim
from autopilot.model.params import AircraftParams, params_for

DT_S = 0.001
#: Covers both faults (15 s throttle, 35 s elevator) and keeps CI time reasonable.
WINDOW_S = 40.0


@cache
def _params() -> AircraftParams:
    return params_for("printed")


@cache
def _paper_run(name: str, config: str, duration_s: float = WINDOW_S, dt_s: float = DT_S,
               actuator_limits: bool = True) -> OdeRun:
    """One flight of the paper's scenario (cached: several tests read the same flight)."""
    scheme = make_scheme(name, _params(), config, dt_s)
    sc = OdeScenario(duration_s=duration_s, dt_s=dt_s, actuator_limits=actuator_limits)
    return simulate(scheme, PaperReference("paper-exact").update, sc)


def _settling_time_s(run: OdeRun, column: str, t_event_s: float, t_end_s: float,
                     tol: float) -> float:
    """Time after t_event_s from which |column| stays below tol until t_end_s."""
    m = run.window(t_event_s, t_end_s)
    t, c = run.t_s[m], np.abs(getattr(run, column)[m])
    above = np.nonzero(c >= tol)[0]
    return float(t[above[-1]] + run.dt_s - t_event_s) if above.size else 0.0


def _longest_true_s(mask: np.ndarray, dt_s: float) -> float:
    """Longest run of consecutive True ticks, in seconds."""
    best = cur = 0
    for b in mask:
        cur = cur + 1 if b else 0
        best = max(best, cur)
    return best * dt_s


# ---------------------------------------------------------------------------------------------
# flywing default: the paper's scenario


#: |e_h| (m), |e_v| (m/s) bounds over 0–40 s.  Measured maxima: ccntsm-hsmo 1.23 m / 7.08 m/s,
#: ccntsm-eso 13.6 / 15.5, cndi-hsmo 1.27 / 4.41, cndi-eso 9.18 / 11.4 (the e_v peaks are the
#: 15 s throttle fault; the ESO e_h peaks are its lag on the 2.5 m/s climb).
DEFAULT_BOUNDS = {
    "ccntsm-hsmo": (2.0, 10.0),
    "ccntsm-eso": (20.0, 22.0),
    "cndi-hsmo": (2.0, 7.0),
    "cndi-eso": (14.0, 16.0),
}


@pytest.mark.parametrize("name", SCHEMES)
def test_default_keeps_errors_bounded_through_both_faults(name: str) -> None:
    run = _paper_run(name, "default")
    assert not run.diverged, (
        f"{name}: diverged at {run.divergence_time_s} s: {run.divergence_cause}")
    assert run.t_s[-1] == pytest.approx(WINDOW_S - DT_S)
    bh, bv = DEFAULT_BOUNDS[name]
    eh, ev = run.max_abs("e_h_m", 0.0, WINDOW_S), run.max_abs("e_v_mps", 0.0, WINDOW_S)
    assert eh < bh, f"{name}: max |e_h| = {eh:.3f} m over 0–{WINDOW_S} s, bound {bh} m"
    assert ev < bv, f"{name}: max |e_v| = {ev:.3f} m/s over 0–{WINDOW_S} s, bound {bv} m/s"
    for col in ("elevator_rad", "throttle_cmd", "e_h_m", "e_v_mps"):
        assert np.all(np.isfinite(getattr(run, col))), f"{name}: non-finite {col}"


def test_hsmo_schemes_track_altitude_better_than_eso_schemes() -> None:
    """The paper's claim that HSMO estimates better than ESO shows in e_h (RMS over 0–40 s).

    Measured RMS e_h: ccntsm-hsmo 0.26 m, cndi-hsmo 0.29 m, ccntsm-eso 5.7 m, cndi-eso 3.2 m.
    (ccntsm-eso, not cndi-eso, is the worst here, unlike the paper's Fig. 2.)
    """
    rms = {n: _paper_run(n, "default").rms("e_h_m", 0.0, WINDOW_S) for n in SCHEMES}
    worst_hsmo = max(rms["ccntsm-hsmo"], rms["cndi-hsmo"])
    best_eso = min(rms["ccntsm-eso"], rms["cndi-eso"])
    assert 3.0 * worst_hsmo < best_eso, f"RMS e_h (m): {rms}"


#: (e_v band (m/s), its settling bound (s), e_h settling bound to 0.3 m (s), the windows'
#: (t0, t1, max |e_h| m, max |e_v| m/s)) per configuration; see the test's docstring.
RECOVERY = {
    "full-order": (0.05, 4.0, 4.5, ((20.0, 35.0, 0.3, 0.02), (35.0, WINDOW_S, 0.15, 0.02))),
    "default": (0.2, 2.0, 4.5, ((20.0, 35.0, 0.02, 0.15), (35.0, WINDOW_S, 0.01, 0.05))),
}


@pytest.mark.parametrize("config", sorted(RECOVERY))
def test_ccntsm_hsmo_recovers_within_seconds_after_each_fault(config: str) -> None:
    """Measured, full-order (the first default): after the 15 s throttle fault |e_v| peaks at
    7.08 m/s and is below 0.05 m/s for good 2.84 s later; |e_h| (peak 1.23 m) is below 0.3 m
    3.08 s after the fault.  From 20 s to 35 s |e_h| ≤ 0.213 m and |e_v| ≤ 0.0058 m/s; the
    35 s elevator fault leaves |e_h| ≤ 0.101 m, |e_v| ≤ 0.0060 m/s over 35–40 s (the residual
    e_h is the 3 sin t wind).  Default (Ḣ, Ḧ, V̇ measured): |e_v| peaks at 2.23 m/s and is
    below 0.2 m/s 1.26 s later — not below 0.05: its measured V̇ lags the wind, which leaves
    |e_v| ≤ 0.107 m/s from 20 to 35 s (0.034 over 35–40 s) — while |e_h| ≤ 0.0075 m (0.0023);
    |e_h| < 0.3 m 3.19 s after the fault.
    """
    band_v, bound_v, bound_h, windows = RECOVERY[config]
    run = _paper_run("ccntsm-hsmo", config)
    assert not run.diverged, run.divergence_cause
    # the fault does disturb the flight (so the recovery below is a recovery)
    assert run.max_abs("e_v_mps", 15.0, 17.0) > 1.0
    t_v = _settling_time_s(run, "e_v_mps", 15.0, 35.0, band_v)
    t_h = _settling_time_s(run, "e_h_m", 15.0, 35.0, 0.3)
    assert t_v < bound_v, (f"|e_v| < {band_v} m/s only {t_v:.2f} s after the throttle fault "
                           f"(bound {bound_v} s)")
    assert t_h < bound_h, (f"|e_h| < 0.3 m only {t_h:.2f} s after the throttle fault "
                           f"(bound {bound_h} s)")
    for t0, t1, bh, bv in windows:
        eh, ev = run.max_abs("e_h_m", t0, t1), run.max_abs("e_v_mps", t0, t1)
        assert eh < bh, f"max |e_h| = {eh:.4f} m over {t0}–{t1} s, bound {bh} m"
        assert ev < bv, f"max |e_v| = {ev:.4f} m/s over {t0}–{t1} s, bound {bv} m/s"


# ---------------------------------------------------------------------------------------------
# Continuity of the CCNTSM commands


#: max |Δδe|/dt (rad/s), max |Δδt|/dt (1/s) over 0–40 s.  Measured, full-order (flywing's
#: first default): ccntsm-hsmo 13.1 rad/s and 3.24 /s, ccntsm-eso 60.8 rad/s (the ESO's peak
#: at the 10 s corner of H_d) and 16.0 /s.  Default (Ḣ, Ḧ, V̇ measured): ccntsm-hsmo
#: ≤ 9.3 rad/s and 5.89 /s (L_ov = 60000) away from the corner of H_d; at the corner
#: (10 s) the printed profile's step in Ḣ_d (0.5 → 2.5 m/s) reaches the law through the
#: measured ė_h = Ḣ − Ḣ_d in one tick (36.1 rad/s, 4.5 /s; no observer state smooths it),
#: bounded separately below.
RATE_BOUNDS = {("ccntsm-hsmo", "full-order"): (20.0, 5.0),
               ("ccntsm-eso", "full-order"): (90.0, 25.0),
               ("ccntsm-hsmo", "default"): (20.0, 8.0),
               ("ccntsm-eso", "default"): (90.0, 25.0)}
#: At the ticks where a derivative of the reference steps (the default's measured path).
CORNER_BOUNDS = {"ccntsm-hsmo": (50.0, 7.0)}


def _corner_ticks(run: OdeRun) -> np.ndarray:
    """Ticks (of np.diff of the commands) within one tick of a step in the reference's
    Ḣ_d, Ḧ_d or V̇_d (the printed profile is piecewise linear: its slopes step)."""
    ref = PaperReference("paper-exact")
    rs = [ref.update(t) for t in run.t_s]
    d = np.array([(r.h_dot_mps, r.h_ddot_mps2, r.v_dot_mps2) for r in rs])
    jump = np.any(np.abs(np.diff(d, axis=0)) > 1e-3, axis=1)
    near = jump.copy()
    near[1:] |= jump[:-1]
    near[:-1] |= jump[1:]
    return near


@pytest.mark.parametrize(("name", "config"), sorted(RATE_BOUNDS))
def test_ccntsm_commands_have_bounded_rates(name: str, config: str) -> None:
    run = _paper_run(name, config)
    de = np.abs(np.diff(run.elevator_rad)) / DT_S
    dth = np.abs(np.diff(run.throttle_cmd)) / DT_S
    if config == "default" and name in CORNER_BOUNDS:
        corner = _corner_ticks(run)
        assert corner.any(), "the printed profile has corners: none found"
        ce, ct = CORNER_BOUNDS[name]
        assert de[corner].max() < ce and dth[corner].max() < ct, (
            f"{name}: at the corners of H_d max |Δδe|/dt = {de[corner].max():.2f} rad/s, "
            f"|Δδt|/dt = {dth[corner].max():.2f} 1/s, bounds {ce}, {ct}")
        de, dth = de[~corner], dth[~corner]
    rate_e, rate_t = float(de.max()), float(dth.max())
    be, bt = RATE_BOUNDS[(name, config)]
    assert rate_e < be, f"{name}: max |Δδe|/dt = {rate_e:.2f} rad/s, bound {be} rad/s"
    assert rate_t < bt, f"{name}: max |Δδt|/dt = {rate_t:.2f} 1/s, bound {bt} 1/s"


def test_ccntsm_hsmo_command_steps_shrink_with_the_tick() -> None:
    """A continuous command's largest per-tick change scales with dt; a jump would not.

    Over 0–16 s (the start, the 10 s corner of H_d and the throttle fault), halving dt from 1 ms
    to 0.5 ms halves max |Δδe| (measured 13.1e-3 → 6.47e-3 rad) and nearly halves max |Δδt|
    (3.24e-3 → 1.83e-3); a discontinuous law (e.g. −K·sign(s)) keeps a step of 2K at any dt.
    """
    t_end = 16.0
    for config in ("full-order", "default"):
        coarse = _paper_run("ccntsm-hsmo", config)
        fine = _paper_run("ccntsm-hsmo", config, duration_s=t_end, dt_s=DT_S / 2)
        assert not fine.diverged, fine.divergence_cause
        _check_steps_halve(coarse, fine, t_end, skip_corners=config == "default")


def _check_steps_halve(coarse: OdeRun, fine: OdeRun, t_end: float, skip_corners: bool) -> None:
    """The largest per-tick command change over [0, t_end) halves with the tick (the
    default's step at the reference's corners is skipped: see RATE_BOUNDS)."""

    def max_step(run: OdeRun, col: str) -> float:
        m = run.window(0.0, t_end)[:-1]
        steps = np.abs(np.diff(getattr(run, col)))
        keep = m & ~_corner_ticks(run) if skip_corners else m
        return float(np.max(steps[keep]))

    for col in ("elevator_rad", "throttle_cmd"):
        ratio = max_step(coarse, col) / max_step(fine, col)
        assert 1.5 < ratio < 2.7, (f"max |Δ{col}| per tick: 1 ms / 0.5 ms = {ratio:.2f}, "
                                   "expected ≈ 2 for a continuous command")


# ---------------------------------------------------------------------------------------------
# paper-exact: what the paper's equations really do (docs/model.md#configurations)


@pytest.mark.parametrize("name", ["ccntsm-hsmo", "cndi-hsmo"])
def test_paper_exact_hsmo_schemes_diverge_after_the_throttle_fault(name: str) -> None:
    """With the airframe's travel limits (as in JSBSim) both HSMO schemes lose the aircraft:
    L_ov = 150 lets D̂_v move 165 m/s⁴ per second against a ~3e3 m/s⁴ step, the inversion
    pulls δt down with δT, and the airspeed falls below 8 m/s — measured at 15.82 s
    (ccntsm-hsmo) and 15.92 s (cndi-hsmo).  Before the fault the flight is fine.
    """
    run = _paper_run(name, "paper-exact", duration_s=17.0)
    assert run.diverged, f"{name}: expected divergence after the 15 s fault, flew to 17 s"
    t = run.divergence_time_s
    assert t is not None and 15.0 < t < 16.5, f"{name}: diverged at {t} s, expected 15–16.5 s"
    assert run.divergence_cause is not None and "airspeed" in run.divergence_cause, (
        f"{name}: cause {run.divergence_cause!r}")
    # measured before the fault: max |e_h| 0.78 m, |e_v| 0.52 m/s
    eh, ev = run.max_abs("e_h_m", 0.0, 15.0), run.max_abs("e_v_mps", 0.0, 15.0)
    assert eh < 1.2 and ev < 1.0, f"{name}: before the fault |e_h| {eh:.3f} m, |e_v| {ev:.3f} m/s"
    # the mechanism: the inversion commands the throttle the wrong way (below zero)
    assert float(np.min(run.throttle_cmd[run.window(15.0, t)])) < 0.0


def test_paper_exact_without_actuator_limits_diverges_within_a_fifth_of_a_second() -> None:
    """The reading of docs/model.md#throttle-fault-hazard (no actuator limits at all):
    ccntsm-hsmo diverges within about 0.2 s of the throttle fault — measured 15.18 s, V
    leaving [8, 60] m/s in one tick."""
    run = _paper_run("ccntsm-hsmo", "paper-exact", duration_s=16.0, actuator_limits=False)
    t = run.divergence_time_s
    assert run.diverged and t is not None and 15.0 < t < 15.4, (
        f"diverged={run.diverged} at {t} s ({run.divergence_cause}); expected 15–15.4 s")


# ---------------------------------------------------------------------------------------------
# A ground-station step through the shaper


@pytest.mark.parametrize("name", SCHEMES)
def test_ground_station_step_stays_inside_the_actuator_limits(name: str) -> None:
    """100 → 150 m and 25 → 30 m/s at 1 s, through LongitudinalShaper, from trim at 100 m and
    25 m/s, with the paper's wind and no faults.  Measured (all four schemes): no tick with the
    law's raw output beyond the controller limits (±25°, δt ∈ [0.05, 1]); raw δe within
    −8.3°…−3.5°, raw δt within 0.47…0.61; max |e_h| ≤ 0.20 m, |e_v| ≤ 0.29 m/s.
    """
    p = _params()
    tr = trim(p, 25.0)
    sc = OdeScenario(duration_s=22.0, x0=tuple(float(v) for v in tr.state(100.0)),
                     throttle_eff=1.0, elevator_eff=1.0)
    scheme = make_scheme(name, p, "default", DT_S)
    run = simulate(scheme, step_reference(100.0, 25.0, 150.0, 30.0, 1.0, DT_S), sc,
                   keep_diagnostics=True)
    assert not run.diverged, f"{name}: {run.divergence_cause} at {run.divergence_time_s} s"
    raw_e = np.array([d.elevator_raw_rad for d in run.diagnostics])
    raw_t = np.array([d.throttle_raw for d in run.diagnostics])
    assert np.all(np.isfinite(raw_e)) and np.all(np.isfinite(raw_t)), f"{name}: NaN in the law"
    for col in ("elevator_rad", "throttle_cmd", "e_h_m", "e_v_mps"):
        assert np.all(np.isfinite(getattr(run, col))), f"{name}: non-finite {col}"
    cfg = scheme.config
    assert cfg.elevator_limit_rad is not None and cfg.throttle_min is not None
    beyond = (np.abs(raw_e) > cfg.elevator_limit_rad) | (raw_t < cfg.throttle_min) | (raw_t > 1.0)
    total_s = float(np.sum(beyond)) * DT_S
    longest_s = _longest_true_s(beyond, DT_S)
    assert longest_s <= 0.05 and total_s <= 0.1, (
        f"{name}: law output beyond the limits for {total_s:.3f} s in all, longest "
        f"{longest_s:.3f} s (bounds 0.05 s, 0.1 s); raw δe {np.degrees(raw_e.min()):.1f}…"
        f"{np.degrees(raw_e.max()):.1f} deg, raw δt {raw_t.min():.3f}…{raw_t.max():.3f}")
    assert total_s == pytest.approx(float(np.sum(run.saturated)) * DT_S)
    # the step was really flown: at the new setpoint at the end (22 s)
    assert abs(run.h_m[-1] - 150.0) < 0.5 and abs(run.v_mps[-1] - 30.0) < 0.2, (
        f"{name}: at 22 s h = {run.h_m[-1]:.2f} m, V = {run.v_mps[-1]:.3f} m/s")
    eh, ev = run.max_abs("e_h_m", 0.0, 22.0), run.max_abs("e_v_mps", 0.0, 22.0)
    assert eh < 0.5 and ev < 0.5, f"{name}: max |e_h| {eh:.3f} m, |e_v| {ev:.3f} m/s (bound 0.5)"


# ---------------------------------------------------------------------------------------------
# Bad measurements


@pytest.mark.parametrize(("config", "late_deg"), [("full-order", 0.5), ("default", 1.0)])
def test_nan_altitude_holds_the_last_command_and_the_next_tick_continues(
        config: str, late_deg: float) -> None:
    """One NaN altitude at 2.000 s.  Measured against the same flight without it (full-order):
    δe deviates by at most 1.7° (the observers, not fed that tick, restart one tick behind)
    and by 0.15° after 0.2 s; e_h differs by 3 cm at 3 s.  The default: 0.51° after 0.2 s
    (its order-3 observers restart from the model's derivatives)."""
    k_bad = 2000
    sc = OdeScenario(duration_s=3.0)

    def hook(k: int, m: Measurement) -> Measurement:
        return dataclasses.replace(m, h_m=math.nan) if k == k_bad else m

    p = _params()
    clean = simulate(make_scheme("ccntsm-hsmo", p, config, DT_S),
                     PaperReference("paper-exact").update, sc)
    hit = simulate(make_scheme("ccntsm-hsmo", p, config, DT_S),
                   PaperReference("paper-exact").update, sc, measurement_hook=hook)
    assert not hit.diverged, hit.divergence_cause
    assert list(np.nonzero(hit.bad_measurement)[0]) == [k_bad]
    assert not clean.bad_measurement.any()
    # the held command is exactly the last good one
    assert hit.elevator_rad[k_bad] == hit.elevator_rad[k_bad - 1]
    assert hit.throttle_cmd[k_bad] == hit.throttle_cmd[k_bad - 1]
    # identical up to the bad tick
    np.testing.assert_array_equal(hit.elevator_rad[:k_bad], clean.elevator_rad[:k_bad])
    # the next tick computes a new, finite command without a jump (normal per-tick change here
    # is ≤ 2.6e-3 rad)
    assert math.isfinite(hit.elevator_rad[k_bad + 1])
    jump = abs(hit.elevator_rad[k_bad + 1] - hit.elevator_rad[k_bad])
    assert jump < 0.01, f"δe jumps by {jump:.4f} rad after the bad tick"
    dev = np.abs(hit.elevator_rad - clean.elevator_rad)
    late = dev[k_bad + 200:].max()
    assert dev.max() < math.radians(3.0), f"δe deviates by {math.degrees(dev.max()):.2f} deg"
    assert late < math.radians(late_deg), (f"δe still {math.degrees(late):.2f} deg off after "
                                           f"0.2 s (bound {late_deg} deg)")
    d_eh = float(np.max(np.abs(hit.e_h_m - clean.e_h_m)))
    assert d_eh < 0.1, f"e_h differs from the clean flight by up to {d_eh:.3f} m"


def test_non_finite_measurement_before_any_good_one_gives_a_finite_safe_command() -> None:
    scheme = make_scheme("ccntsm-hsmo", _params(), "default", DT_S)
    ref = PaperReference("paper-exact").update(0.0)
    m = Measurement(t_s=0.0, h_m=15.0, v_mps=math.inf, gamma_rad=0.0, alpha_rad=0.0,
                    q_radps=0.0, throttle_pos=0.4, throttle_rate_ps=0.0)
    cmd, diag = scheme.update(m, ref)
    assert diag.bad_measurement
    assert math.isfinite(cmd.elevator_rad) and 0.0 <= cmd.throttle <= 1.0


@pytest.mark.parametrize("config", ["full-order", "default"])
def test_observer_states_are_the_estimates_the_next_tick_uses(config: str) -> None:
    """observer_states / switching_integrators read the kernel's state vector: what they say
    between two ticks is what the second tick reports having used (its diagnostics); with
    measured derivatives (the default: Ḣ, Ḧ, V̇) the diagnostics report the measurement
    for those and the observer's states for the rest."""
    p = _params()
    x0 = trim(p, 25.0)
    scheme = make_scheme("ccntsm-hsmo", p, config, DT_S)
    ref = PaperReference("paper-exact")
    m = Measurement(t_s=0.0, h_m=15.2, v_mps=25.1, gamma_rad=0.0, alpha_rad=x0.alpha_rad,
                    q_radps=0.0, throttle_pos=x0.throttle, throttle_rate_ps=0.0,
                    vd_mps=-0.3, h_ddot_mps2=0.02, v_dot_mps2=-0.01)
    for k in range(50):
        scheme.update(dataclasses.replace(m, t_s=k * DT_S), ref.update(k * DT_S))
    zh, zv = scheme.observer_states
    u_hn, u_vn = scheme.switching_integrators
    r50 = ref.update(50 * DT_S)
    _, d = scheme.update(dataclasses.replace(m, t_s=50 * DT_S), r50)
    if config == "full-order":
        assert (d.e_h_dot_hat, d.e_h_ddot_hat, d.e_h_dddot_hat, d.d_h_hat) == zh[1:]
        assert (d.e_v_dot_hat, d.e_v_ddot_hat, d.d_v_hat) == zv[1:]
    else:
        assert (d.e_h_dot_hat, d.e_h_ddot_hat) == (0.3 - r50.h_dot_mps,
                                                   0.02 - r50.h_ddot_mps2)
        assert d.e_v_dot_hat == -0.01 - r50.v_dot_mps2
        assert (d.e_h_dddot_hat, d.d_h_hat) == zh[3:]
        assert (d.e_v_ddot_hat, d.d_v_hat) == zv[2:]
    assert (d.u_hn, d.u_vn) == (u_hn, u_vn)
    assert len(zh) == 5 and len(zv) == 4
    assert any(v != 0.0 for v in (*zh[1:], *zv[1:], u_hn, u_vn))  # they did move


@pytest.mark.parametrize("field", ["h_m", "h_d4_mps4", "v_dot_mps2"])
@pytest.mark.parametrize("first_tick", [True, False])
def test_non_finite_reference_is_refused_and_leaves_the_scheme_as_it_was(
        field: str, first_tick: bool) -> None:
    """A NaN reference is the caller's error: ValueError naming it, on the first tick (before
    the observers start from it) or any later one; the next good tick flies as if the bad
    call had not been made."""
    p = _params()
    x0 = trim(p, 25.0)
    ref = PaperReference("paper-exact")
    m = Measurement(t_s=0.0, h_m=15.2, v_mps=25.1, gamma_rad=0.0, alpha_rad=x0.alpha_rad,
                    q_radps=0.0, throttle_pos=x0.throttle, throttle_rate_ps=0.0,
                    h_ddot_mps2=0.0, v_dot_mps2=0.0)
    a = make_scheme("ccntsm-hsmo", p, "default", DT_S)
    b = make_scheme("ccntsm-hsmo", p, "default", DT_S)
    k0 = 0 if first_tick else 20
    for k in range(k0):
        a.update(m, ref.update(k * DT_S))
    ref2 = PaperReference("paper-exact")
    for k in range(k0):
        b.update(m, ref2.update(k * DT_S))
    good = ref.update(k0 * DT_S)
    ref2.update(k0 * DT_S)
    with pytest.raises(ValueError, match=f"reference {field} must be finite"):
        a.update(m, dataclasses.replace(good, **{field: math.nan}))
    ca, da = a.update(m, good)
    cb, db = b.update(m, good)
    assert (ca.elevator_rad, ca.throttle) == (cb.elevator_rad, cb.throttle)
    assert da == db and not da.bad_measurement


@pytest.mark.parametrize(("meas_h", "meas_v", "bad"), [
    (1, 0, "vd_mps"), (2, 0, "vd_mps"), (2, 0, "h_ddot_mps2"), (0, 1, "v_dot_mps2"),
    (2, 1, "v_dot_mps2")])
@pytest.mark.parametrize("name", ["ccntsm-hsmo", "cndi-hsmo"])
def test_a_non_finite_measured_derivative_is_a_bad_input_that_changes_nothing(
        name: str, meas_h: int, meas_v: int, bad: str) -> None:
    """With OBS_MEAS_H / OBS_MEAS_V the law reads the measured Ḣ (−v_down), Ḧ, V̇: one of
    them NaN is a bad measurement — the last command held, the observers and integrators
    as they were, and the next good tick flies as if the bad one had not been (scheme_tick's
    TICK_BAD_INPUT "without changing anything")."""
    p = _params()
    x0 = trim(p, 25.0)
    cfg = with_gains(default_config(), {"OBS_MEAS_H": float(meas_h),
                                        "OBS_MEAS_V": float(meas_v)})
    ref, ref2 = PaperReference("paper-exact"), PaperReference("paper-exact")
    m = Measurement(t_s=0.0, h_m=15.2, v_mps=25.1, gamma_rad=0.0, alpha_rad=x0.alpha_rad,
                    q_radps=0.0, throttle_pos=x0.throttle, throttle_rate_ps=0.0,
                    vd_mps=-0.3, h_ddot_mps2=0.02, v_dot_mps2=-0.01)
    a, b = make_scheme(name, p, cfg, DT_S), make_scheme(name, p, cfg, DT_S)
    for k in range(20):
        a.update(m, ref.update(k * DT_S))
        b.update(m, ref2.update(k * DT_S))
    held, _ = a.last_output()
    states = (a.observer_states, a.switching_integrators)
    good = ref.update(20 * DT_S)
    ref2.update(20 * DT_S)
    c, d = a.update(dataclasses.replace(m, **{bad: math.nan}), good)
    assert d.bad_measurement and (c.elevator_rad, c.throttle) == (held.elevator_rad,
                                                                   held.throttle)
    assert (a.observer_states, a.switching_integrators) == states
    ca, da = a.update(m, good)
    cb, db = b.update(m, good)
    assert (ca.elevator_rad, ca.throttle) == (cb.elevator_rad, cb.throttle)
    assert da == db and not da.bad_measurement


# ---------------------------------------------------------------------------------------------
# Gain overrides


@pytest.mark.parametrize(("key", "value", "expect"), [
    # refused by the parameter table's range (named in the message) ...
    ("L_OH", -1.0, "(0, 1e+06]"),
    ("L_OV", math.nan, "finite"),
    # ... or in range, by the gain records' own rules
    ("C_H1", 1.0, "c_h"),  # s⁴ + 8s³ + 24s² + s + 16 is not Hurwitz
    ("C_V0", 1000.0, "c_v"),  # s³ + 12s² + 48s + 1000: 12·48 < 1000
    ("K_H3", -8.0, "(0, 1e+06]"),
    ("ETA_V", 0.0, "(0, 1e+06]"),
    ("THR_MIN", 1.5, "(0, 0.5] or 0 (none)"),
    ("ELEV_LIM_DEG", -3.0, "[1, 25] or 0 (none) deg"),
])
def test_with_gains_refuses_a_broken_gain_and_the_old_config_still_flies(
        key: str, value: float, expect: str) -> None:
    cfg = default_config()
    before = gain_values(cfg)
    with pytest.raises(ValueError) as err:
        with_gains(cfg, {key: value})
    msg = str(err.value)
    assert key in msg and expect in msg.lower(), (
        f"{key}={value}: message {msg!r} should name {key} and {expect!r}")
    assert gain_values(cfg) == before
    # the old config still builds a scheme that flies a second of the scenario
    run = simulate(make_scheme("ccntsm-hsmo", _params(), cfg, DT_S),
                   PaperReference("paper-exact").update, OdeScenario(duration_s=1.0))
    assert not run.diverged and run.max_abs("e_h_m", 0.0, 1.0) < 1.0
    # and a valid override of the same key on it works
    ok = before[key] * 0.99  # (×1.01 would take ELEV_LIM_DEG past the airframe's 25°)
    assert gain_values(with_gains(cfg, {key: ok}))[key] == pytest.approx(ok)


def test_with_gains_refuses_unknown_keys() -> None:
    with pytest.raises(ValueError, match="NOT_A_GAIN"):
        with_gains(default_config(), {"NOT_A_GAIN": 1.0})
    assert "L_OH" in PAPER_PARAMS


def test_a_missing_measured_derivative_is_a_bad_input_only_where_it_is_used() -> None:
    """The default reads Ḣ, Ḧ and V̇ from the measurement: without Ḧ it holds its last command
    (bad_measurement); the full-order configuration never reads them and flies on."""
    p = _params()
    x0 = trim(p, 25.0)
    ref = PaperReference("paper-exact")
    good = Measurement(t_s=0.0, h_m=15.2, v_mps=25.1, gamma_rad=0.0, alpha_rad=x0.alpha_rad,
                       q_radps=0.0, throttle_pos=x0.throttle, throttle_rate_ps=0.0,
                       h_ddot_mps2=0.0, v_dot_mps2=0.0)
    no_hdd = dataclasses.replace(good, h_ddot_mps2=math.nan)
    default = make_scheme("ccntsm-hsmo", p, "default", DT_S)
    first, d0 = default.update(good, ref.update(0.0))
    assert not d0.bad_measurement
    held, d1 = default.update(dataclasses.replace(no_hdd, t_s=DT_S), ref.update(DT_S))
    assert d1.bad_measurement and held == first
    full = make_scheme("ccntsm-hsmo", p, "full-order", DT_S)
    ref2 = PaperReference("paper-exact")
    full.update(dataclasses.replace(no_hdd, v_dot_mps2=math.nan), ref2.update(0.0))
    _, d2 = full.update(dataclasses.replace(no_hdd, t_s=DT_S, v_dot_mps2=math.nan),
                        ref2.update(DT_S))
    assert not d2.bad_measurement
