"""Reference shaping: the printed profile, and the shaper's limits, smoothness and robustness.

Independent checks: finite differences of the shaper's output against its
reported derivatives; tick-to-tick changes against the Lipschitz bound of the
next derivative (continuity up to the required order); numerical quadrature of
the Erlang derivatives (Leibniz formula, not the module's recurrence).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.integrate import quad

from autopilot.guidance.reference import ReferenceSource, ReferenceSpec, Schedule
from autopilot.guidance.shaping import (
    AxisShaper,
    AxisShaperConfig,
    LongitudinalShaper,
    PaperReference,
    ShaperParams,
    erlang_derivative_l1,
    paper_profile,
    top_derivative,
)
from autopilot.tick.reference import R_OUT

PARAMS = ShaperParams()


# ---------------------------------------------------------------------------------------------
# (a) the printed profile


def test_paper_profile_is_the_printed_one() -> None:
    for t, h, hd in ((0.0, 15.0, 0.5), (4.0, 17.0, 0.5), (10.0, 20.0, 0.5), (10.5, 21.25, 2.5),
                     (30.0, 70.0, 2.5), (50.0, 120.0, 2.5), (50.1, 120.0, 0.0), (65.0, 120.0, 0.0),
                     (80.0, 120.0, 0.0)):
        r = paper_profile(t)
        assert (r.h_m, r.h_dot_mps) == pytest.approx((h, hd), abs=1e-12)
        assert (r.h_ddot_mps2, r.h_dddot_mps3, r.h_d4_mps4) == (0.0, 0.0, 0.0)
        assert (r.v_mps, r.v_dot_mps2, r.v_ddot_mps3, r.v_d3_mps4) == (25.0, 0.0, 0.0, 0.0)
    # continuous at the corners, the slope jumps
    for corner in (10.0, 50.0):
        assert paper_profile(corner + 1e-9).h_m == pytest.approx(paper_profile(corner).h_m,
                                                                 abs=1e-7)
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match="t_s"):
            paper_profile(bad)


# ---------------------------------------------------------------------------------------------
# Filter constants


def _erlang_derivative(n: int, j: int, x: float) -> float:
    # Leibniz: d^j [x^(n-1) e^(-x)] = Σ_i C(j,i) (x^(n-1))^(i) (-1)^(j-i) e^(-x)
    total = 0.0
    for i in range(min(j, n - 1) + 1):
        power = math.perm(n - 1, i) * x ** (n - 1 - i)
        total += math.comb(j, i) * power * (-1) ** (j - i)
    return total * math.exp(-x) / math.factorial(n - 1)


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_erlang_l1_norms_match_quadrature(n: int) -> None:
    for j in range(n):
        ref, _ = quad(lambda x, j=j: abs(_erlang_derivative(n, j, x)), 0.0, 80.0, limit=400)
        assert erlang_derivative_l1(n, j) == pytest.approx(ref, rel=1e-7)


def test_bandwidth_is_the_largest_meeting_every_limit() -> None:
    for cfg, lims in ((PARAMS.altitude_axis(), (PARAMS.vertical_accel_mps2,
                                                PARAMS.vertical_jerk_mps3,
                                                PARAMS.vertical_snap_mps4)),
                      (PARAMS.airspeed_axis(), (PARAMS.airspeed_accel_mps3,
                                                PARAMS.airspeed_jerk_mps4))):
        assert cfg.bounds[0] == cfg.rate_limit
        for b, lim in zip(cfg.bounds[1:], lims, strict=False):
            assert b <= lim * (1 + 1e-12)
        active = [abs(b - lim) < 1e-9 * lim for b, lim in zip(cfg.bounds[1:], lims, strict=False)]
        assert any(active) or cfg.bandwidth_radps == cfg.bandwidth_max_radps
    # raising every limit lets the cap decide
    wide = replace(PARAMS, vertical_accel_mps2=100.0, vertical_jerk_mps3=100.0,
                   vertical_snap_mps4=100.0).altitude_axis()
    assert wide.bandwidth_radps == PARAMS.altitude_bandwidth_max_radps


# ---------------------------------------------------------------------------------------------
# (b) the shaper


def _run(shaper: AxisShaper, targets: list[float], dts: list[float]
         ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Outputs (rows: y, y′, …) at each tick, including the initial one, and y⁽ⁿ⁾."""
    out = [shaper.output()]
    top = [top_derivative(shaper.config, shaper.state)]
    for target, dt in zip(targets, dts, strict=True):
        out.append(shaper.update(target, dt))
        top.append(top_derivative(shaper.config, shaper.state))
    return np.array(out), np.array(top)


def _check_limits_and_continuity(cfg: AxisShaperConfig, ys: NDArray[np.float64],
                                 top: NDArray[np.float64], dts: NDArray[np.float64]) -> None:
    n = cfg.order
    all_derivs = np.column_stack([ys[:, 1:], top])  # y′ … y⁽ⁿ⁾
    for k in range(n):
        assert np.max(np.abs(all_derivs[:, k])) <= cfg.bounds[k] * (1 + 1e-9), k + 1
    # continuity: |Δy⁽ᵏ⁾| ≤ dt · sup|y⁽ᵏ⁺¹⁾| for y … y⁽ⁿ⁻¹⁾
    for k in range(n):
        jumps = np.abs(np.diff(ys[:, k]))
        assert np.all(jumps <= dts * cfg.bounds[k] * (1 + 1e-6) + 1e-12), k


def _check_finite_differences(ys: NDArray[np.float64], dt: float, tol: float) -> None:
    fd = (ys[2:, :-1] - ys[:-2, :-1]) / (2 * dt)
    err = np.abs(fd - ys[1:-1, 1:])
    assert np.all(err.max(axis=0) < tol), err.max(axis=0)


def _ground_station_targets(dt: float) -> list[float]:
    """100 → 150 m, changed mid-climb to 120 m, then to 180 m."""
    out = []
    for k in range(int(60.0 / dt)):
        t = k * dt
        out.append(150.0 if t < 8.0 else (120.0 if t < 14.0 else 180.0))
    return out


def test_altitude_shaper_respects_limits_is_smooth_and_reaches_target() -> None:
    cfg = PARAMS.altitude_axis()
    dt = 0.01
    targets = _ground_station_targets(dt)
    ys, top = _run(AxisShaper(cfg, 100.0), targets, [dt] * len(targets))
    _check_limits_and_continuity(cfg, ys, top, np.full(len(targets), dt))
    _check_finite_differences(ys, dt, tol=1e-3)
    assert ys[-1, 0] == pytest.approx(180.0, abs=1e-6)
    assert np.all(np.abs(ys[-1, 1:]) < 1e-6)
    # the climb rate limit is used (the ramp is the binding limit for 50 m steps)
    assert np.max(ys[:, 1]) > 0.95 * cfg.rate_limit


def test_single_step_does_not_overshoot() -> None:
    cfg = PARAMS.altitude_axis()
    ys, _ = _run(AxisShaper(cfg, 100.0), [150.0] * 4000, [0.01] * 4000)
    assert np.max(ys[:, 0]) <= 150.0 + 1e-9
    assert np.all(np.diff(ys[:, 0]) >= -1e-12)


def test_airspeed_shaper_25_to_30() -> None:
    cfg = PARAMS.airspeed_axis()
    dt = 0.01
    targets = [30.0] * 2000 + [26.0] * 300 + [30.0] * 2000
    ys, top = _run(AxisShaper(cfg, 25.0), targets, [dt] * len(targets))
    _check_limits_and_continuity(cfg, ys, top, np.full(len(targets), dt))
    _check_finite_differences(ys, dt, tol=1e-3)
    assert ys[-1, 0] == pytest.approx(30.0, abs=1e-6)


def test_limits_hold_for_arbitrary_target_sequences() -> None:
    rng = np.random.default_rng(42)
    for cfg in (PARAMS.altitude_axis(), PARAMS.airspeed_axis()):
        shaper = AxisShaper(cfg, 0.0)
        targets: list[float] = []
        dts: list[float] = []
        target = 0.0
        for _ in range(6000):
            if rng.random() < 0.05:  # a ground station that changes its mind, sometimes every tick
                target = float(rng.uniform(-40.0, 40.0))
            targets.append(target)
            dts.append(float(rng.choice([0.005, 0.01, 0.02])))
        ys, top = _run(shaper, targets, dts)
        _check_limits_and_continuity(cfg, ys, top, np.array(dts))
        assert np.all(np.isfinite(ys))


def test_bang_bang_target_every_tick_still_respects_limits() -> None:
    cfg = PARAMS.altitude_axis()
    targets = [50.0 if (k // 7) % 2 else -50.0 for k in range(5000)]
    ys, top = _run(AxisShaper(cfg, 0.0), targets, [0.01] * len(targets))
    _check_limits_and_continuity(cfg, ys, top, np.full(len(targets), 0.01))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_target_is_refused_and_state_unchanged(bad: float) -> None:
    shaper = AxisShaper(PARAMS.altitude_axis(), 100.0)
    for _ in range(300):
        shaper.update(150.0, 0.01)
    before = shaper.state
    with pytest.raises(ValueError, match="target"):
        shaper.update(bad, 0.01)
    assert shaper.state == before
    with pytest.raises(ValueError, match="dt_s"):
        shaper.update(150.0, 0.0)
    with pytest.raises(ValueError, match="dt_s"):
        shaper.update(150.0, math.nan)
    assert shaper.state == before
    # and it carries on as if nothing happened
    ref = AxisShaper(PARAMS.altitude_axis(), 100.0)
    for _ in range(301):
        ref.update(150.0, 0.01)
    assert shaper.update(150.0, 0.01) == ref.output()


def test_longitudinal_shaper_refuses_atomically() -> None:
    s = LongitudinalShaper(PARAMS, 100.0, 25.0)
    s.update(150.0, 30.0, 0.01)
    before = (s.altitude.state, s.airspeed.state)
    with pytest.raises(ValueError, match="v_target_mps"):
        s.update(150.0, math.nan, 0.01)
    assert (s.altitude.state, s.airspeed.state) == before
    ref = s.update(150.0, 30.0, 0.01)
    assert ref.h_m > 100.0 and ref.v_mps > 25.0


def test_deterministic() -> None:
    a = AxisShaper(PARAMS.airspeed_axis(), 25.0)
    b = AxisShaper(PARAMS.airspeed_axis(), 25.0)
    for k in range(500):
        tgt = 30.0 if k < 250 else 22.0
        assert a.update(tgt, 0.01) == b.update(tgt, 0.01)


def test_parameter_validation() -> None:
    with pytest.raises(ValueError, match="climb_rate_mps"):
        ShaperParams(climb_rate_mps=0.0)
    with pytest.raises(ValueError, match="airspeed_jerk_mps4"):
        ShaperParams(airspeed_jerk_mps4=math.nan)
    with pytest.raises(ValueError, match="derivative_limits needs 3"):
        AxisShaperConfig(order=5, rate_limit=1.0, derivative_limits=(1.0,), bandwidth_max_radps=1)
    with pytest.raises(ValueError, match="rate_limit"):
        AxisShaper(PARAMS.altitude_axis(), 0.0, initial_rate=6.0)


# ---------------------------------------------------------------------------------------------
# (c) the paper's profile through the shaper


def test_paper_exact_mode_is_the_printed_profile() -> None:
    ref = PaperReference("paper-exact")
    for t in np.arange(0.0, 70.0, 0.37):
        assert ref.update(float(t)) == paper_profile(float(t))


def test_paper_smoothed_mode() -> None:
    ref = PaperReference("paper-smoothed")
    cfg = PARAMS.altitude_axis()
    dt = 0.01
    n = int(70.0 / dt)
    rows = []
    top = []
    for k in range(n + 1):
        r = ref.update(k * dt)
        rows.append((r.h_m, r.h_dot_mps, r.h_ddot_mps2, r.h_dddot_mps3, r.h_d4_mps4))
        state = ref.altitude_state
        assert state is not None
        top.append(top_derivative(cfg, state))
        assert (r.v_mps, r.v_dot_mps2) == pytest.approx((25.0, 0.0), abs=1e-9)
    ys = np.array(rows)
    t = np.arange(n + 1) * dt
    printed = np.array([paper_profile(float(x)).h_m for x in t])
    # exactly the printed ramp until the advanced target reaches the 10 s corner
    early = t <= 10.0 - cfg.delay_s
    assert np.max(np.abs(ys[early, 0] - printed[early])) < 1e-9
    assert np.allclose(ys[early, 1], 0.5, atol=1e-9)
    # back on the printed ramp well after the corner, and on 120 m by the end of the run
    mid = (t > 32.0) & (t < 50.0 - cfg.delay_s)
    assert np.max(np.abs(ys[mid, 0] - printed[mid])) < 1e-3
    assert abs(ys[int(65.0 / dt), 0] - 120.0) < 1e-3
    # the rounding of the corners stays within a few metres
    assert np.max(np.abs(ys[:, 0] - printed)) < 3.0
    # smooth and inside the altitude limits
    _check_limits_and_continuity(cfg, ys, np.array(top), np.full(n, dt))
    _check_finite_differences(ys, dt, tol=1e-3)
    with pytest.raises(ValueError, match="t_s"):
        ref.update(1.0)
    with pytest.raises(ValueError, match="mode"):
        PaperReference("smoothish")  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# (d) a flight's reference: autopilot.tick.reference.reference_tick on ReferenceSource's state


def _schedule_by_definition(kind: str, pts: list[tuple[float, float]], t: float) -> float:
    """A schedule's value written out: hold the first value before the first point and the
    last after the last; between two points, the earlier value ('steps') or the straight line
    through both ('piecewise-linear')."""
    if t <= pts[0][0]:
        return pts[0][1]
    if t >= pts[-1][0]:
        return pts[-1][1]
    i = max(j for j in range(len(pts)) if pts[j][0] <= t)
    (t0, v0), (t1, v1) = pts[i], pts[i + 1]
    return v0 if kind == "steps" else v0 + (v1 - v0) * (t - t0) / (t1 - t0)


@pytest.mark.parametrize("kind", ["steps", "piecewise-linear"])
def test_a_schedule_is_its_definition(kind: str) -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        n = int(rng.integers(1, 7))
        times = np.cumsum(rng.uniform(0.1, 20.0, n)) - 5.0
        pts = [(float(t), float(v)) for t, v in zip(times, rng.uniform(-50, 300, n),
                                                    strict=True)]
        sched = Schedule(kind, tuple(pts))
        for t in np.concatenate([rng.uniform(times[0] - 10, times[-1] + 10, 40), times]):
            assert sched.value(float(t)) == pytest.approx(
                _schedule_by_definition(kind, pts, float(t)), rel=1e-12, abs=1e-9)


def test_a_shaped_schedule_is_the_shaper_driven_by_the_schedule() -> None:
    """ReferenceSource (the tick part) against LongitudinalShaper stepped by hand on the
    schedule's values at each tick's time: the same numbers, bit for bit."""
    alt = Schedule("steps", ((0.0, 100.0), (2.0, 140.0), (9.0, 90.0)))
    spd = Schedule("piecewise-linear", ((0.0, 25.0), (3.0, 25.0), (6.0, 29.0)))
    src = ReferenceSource(ReferenceSpec("schedule", True, alt, spd), 100.0, 25.0)
    by_hand = LongitudinalShaper(PARAMS, 100.0, 25.0)
    dt = 0.01
    assert src.sample(0.0, 0.0) == by_hand.output()
    for k in range(1, 1500):
        t = k * dt
        assert src.sample(t, dt) == by_hand.update(alt.value(t), spd.value(t), dt), k


def test_an_unshaped_schedule_reports_its_slope_and_a_target_starts_where_it_is() -> None:
    alt = Schedule("piecewise-linear", ((0.0, 100.0), (10.0, 130.0)))
    spd = Schedule("steps", ((0.0, 25.0), (4.0, 28.0)))
    src = ReferenceSource(ReferenceSpec("schedule", False, alt, spd), 100.0, 25.0)
    r = src.sample(5.0, 0.01)
    assert (r.h_m, r.v_mps, r.v_dot_mps2) == pytest.approx((115.0, 28.0, 0.0))
    assert r.h_dot_mps == pytest.approx(3.0, rel=1e-6)  # the ramp's slope
    assert r.h_ddot_mps2 == r.h_d4_mps4 == r.v_ddot_mps3 == 0.0
    src.set_target(None, 22.0)  # the shaper starts on the ramp the reference is on now
    after = src.sample(5.01, 0.01)
    assert after.h_m == pytest.approx(115.03, abs=1e-3) and after.h_dot_mps == pytest.approx(
        3.0, abs=1e-3)
    assert src.target == (115.0, 22.0) and after.v_mps < 28.0
    for k in range(2, 4000):
        last = src.sample(5.0 + k * 0.01, 0.01)
    assert (last.h_m, last.v_mps) == pytest.approx((115.0, 22.0), abs=1e-3)


# (e) from a mutation run (issue #31): each test below failed a mutant of tick/reference.py
# the others passed


@pytest.mark.parametrize("spec", [
    ReferenceSpec("paper", False),
    ReferenceSpec("schedule", False, Schedule("piecewise-linear", ((0.0, 100.0), (10.0, 130.0))),
                  Schedule("steps", ((0.0, 25.0), (4.0, 28.0)))),
    ReferenceSpec("schedule", True, Schedule("steps", ((0.0, 100.0), (2.0, 140.0))),
                  Schedule("piecewise-linear", ((0.0, 25.0), (6.0, 29.0))))],
    ids=["paper-exact", "schedule", "schedule-shaped"])
def test_previous_is_the_sample_before_and_every_value_is_set(spec: ReferenceSpec) -> None:
    """previous() (what a flight's true derivatives read a tick late) is the sample before
    the last one, all nine values; an unshaped reference's derivatives above the slope are 0
    and the printed profile's V_d 25 m/s."""
    src = ReferenceSource(spec, 100.0, 25.0)
    before = src.sample(0.0, 0.0)
    for k in range(1, 600):
        now = src.sample(k * 0.01, 0.01)
        assert src.previous() == before, k
        if not spec.shaped:
            assert (now.h_ddot_mps2, now.h_dddot_mps3, now.h_d4_mps4, now.v_ddot_mps3,
                    now.v_d3_mps4) == (0.0, 0.0, 0.0, 0.0, 0.0), k
        if spec.kind == "paper":
            assert now == paper_profile(k * 0.01)
        before = now


def test_an_unshaped_step_has_no_slope_even_just_before_it() -> None:
    """A step's derivatives are 0 at every time — also within the slope's forward difference
    (1 µs) before the step, where a difference quotient would read ~3e6 m/s²."""
    step_at = 4.0
    alt = Schedule("steps", ((0.0, 100.0), (step_at, 130.0)))
    spd = Schedule("steps", ((0.0, 25.0), (step_at, 28.0)))
    src = ReferenceSource(ReferenceSpec("schedule", False, alt, spd), 100.0, 25.0)
    for t in (1.0, step_at - 5e-7, step_at - 1e-9, step_at, step_at + 1.0):
        r = src.sample(t, 0.0)
        assert (r.h_dot_mps, r.v_dot_mps2) == (0.0, 0.0), t
        assert (r.h_m, r.v_mps) == ((100.0, 25.0) if t < step_at else (130.0, 28.0)), t


def test_the_paper_reference_sampled_again_at_the_same_time_is_read_not_stepped() -> None:
    """The smoothed paper reference follows the advanced profile by time: a second sample at
    the time of the last (the first tick's t = 0, or a tick taken again) returns the same
    reference and leaves the shaper's state bit for bit; the next time steps it on."""
    src = ReferenceSource(ReferenceSpec("paper", True), 100.0, 25.0)
    start = src.state[:R_OUT].copy()
    assert src.sample(0.0, 0.01) == src.sample(0.0, 0.0)
    assert np.array_equal(src.state[:R_OUT], start)
    for k in range(1, 1200):  # past the 10 s corner: the shaper is working
        src.sample(k * 0.01, 0.01)
    t = 1199 * 0.01
    before, state = src.current(), src.state[:R_OUT].copy()
    assert src.sample(t, 0.01) == before
    assert np.array_equal(src.state[:R_OUT], state)
    assert src.sample(t + 0.01, 0.01) != before
