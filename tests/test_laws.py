"""CCNTSM and CNDI on plants whose answer is known.

* Random inputs: with sliding_eval="current_control", eq. 9 evaluated with the
  returned control gives s ≡ u_n (the paper's eq. 14) to rounding.
* A two-channel chain of integrators e_h⁽⁴⁾ = f1 + g11 δe + g12 δt + D_h,
  e_v⁽³⁾ = f2 + g21 δe + g22 δt + D_v with state-dependent f, G and a known
  disturbance (held over each tick, so D̂ = D exactly) and exact derivatives:
  CNDI must give the linear loops (s + 2)⁴ e_h = 0 and (s + 4)³ e_v = 0, compared
  with their analytic solutions; CCNTSM must drive both errors to ~0 with the
  finite-time signature (each further two decades take less time, which no
  exponentially stable linear loop does) and continuous commands (the largest
  tick-to-tick change halves when dt halves).
* The singular-G guard, anti-windup and input checks.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from autopilot.controllers.paper.ccntsm import PAPER_EXACT_CCNTSM, Ccntsm, CcntsmConfig, CcntsmState
from autopilot.controllers.paper.cndi import Cndi
from autopilot.controllers.paper.gains import (
    FLYWING_GUARD,
    PAPER_EXACT_GUARD,
    InversionGuard,
    LawInputs,
    LongitudinalLaw,
)

EPS = np.finfo(float).eps


def _inputs(**kw: Any) -> LawInputs:
    base: dict[str, Any] = dict(
        e_h_m=0.3, e_h_dot_mps=-0.2, e_h_ddot_mps2=0.1, e_h_dddot_mps3=-0.05,
        e_v_mps=0.4, e_v_dot_mps2=0.1, e_v_ddot_mps3=-0.3,
        f1_mps4=-1255.0, f2_mps3=-14096.0,
        g11=-1235.0, g12=2067.0, g21=2612.0, g22=26430.0,
        d_h_hat_mps4=3.0, d_v_hat_mps3=-2.0, dt_s=1e-3,
    )
    base.update(kw)
    return LawInputs(**base)


# ---------------------------------------------------------------------------------------------
# eq. 14: s ≡ u_n


def test_current_control_gives_s_equal_u_n_to_rounding() -> None:
    rng = np.random.default_rng(7)
    law = Ccntsm(config=CcntsmConfig(sliding_eval="current_control", guard=PAPER_EXACT_GUARD))
    for _ in range(500):
        x = rng.normal(size=20)
        inp = _inputs(
            e_h_m=x[0] * 10, e_h_dot_mps=x[1] * 3, e_h_ddot_mps2=x[2], e_h_dddot_mps3=x[3],
            e_v_mps=x[4] * 3, e_v_dot_mps2=x[5], e_v_ddot_mps3=x[6],
            f1_mps4=x[7] * 1e3, f2_mps3=x[8] * 1e4, g11=-1000 + 300 * x[9],
            g12=2000 + 500 * x[10], g21=2000 * x[11], g22=2e4 + 5e3 * x[12],
            d_h_hat_mps4=x[13] * 10, d_v_hat_mps3=x[14] * 10,
            prev_elevator_rad=x[15], prev_throttle=x[16],
        )
        state = CcntsmState(x[17] * 5, x[18] * 5)
        out, _ = law.compute(inp, state)
        d = out.diagnostics
        assert not d.guard_active
        scale_h = abs(d.u_heq) + abs(inp.g11 * out.elevator_rad) + abs(inp.g12 * out.throttle)
        scale_v = abs(d.u_veq) + abs(inp.g21 * out.elevator_rad) + abs(inp.g22 * out.throttle)
        assert abs(d.s_h - state.u_hn_mps4) <= 16 * EPS * scale_h
        assert abs(d.s_v - state.u_vn_mps3) <= 16 * EPS * scale_v
        # and the independent residual of eq. 9 with the returned control
        s_h = d.u_heq + inp.g11 * out.elevator_rad + inp.g12 * out.throttle
        assert abs(s_h - state.u_hn_mps4) <= 16 * EPS * scale_h


def test_previous_control_evaluates_s_with_the_applied_control() -> None:
    law = Ccntsm(config=CcntsmConfig(sliding_eval="previous_control"))
    inp = _inputs(prev_elevator_rad=-0.1, prev_throttle=0.5)
    out, new = law.compute(inp, CcntsmState(0.2, -0.3))
    d = out.diagnostics
    assert d.s_h == pytest.approx(d.u_heq + inp.g11 * -0.1 + inp.g12 * 0.5, rel=1e-12)
    assert abs(d.s_h - 0.2) > 1.0  # not the eq. 14 identity
    # explicit Euler of u̇_n = −η sign(s)
    assert new.u_hn_mps4 == pytest.approx(0.2 - 1.0 * math.copysign(1.0, d.s_h) * 1e-3)
    assert new.u_vn_mps3 == pytest.approx(-0.3 - 1.0 * math.copysign(1.0, d.s_v) * 1e-3)
    # without a previous control it falls back to the current one: s = u_n
    out0, _ = law.compute(_inputs(), CcntsmState(0.2, -0.3))
    assert out0.diagnostics.s_h == pytest.approx(0.2, abs=1e-9)


# ---------------------------------------------------------------------------------------------
# The chain-of-integrators plant


def _g(x: NDArray[np.float64]) -> tuple[float, float, float, float]:
    return (-900.0 * (1.0 + 0.1 * math.sin(x[0])), 1500.0, 300.0,
            16000.0 * (1.0 + 0.05 * math.cos(x[4])))


def _f(x: NDArray[np.float64]) -> tuple[float, float]:
    return -3.0 * x[1] + 2.0 * math.sin(x[4]), 0.5 * x[0] - x[6]


def _dist(t: float) -> tuple[float, float]:
    return 5.0 * math.sin(t), 3.0 * math.cos(2.0 * t)


def _deriv(x: NDArray[np.float64], u: tuple[float, float],
           d: tuple[float, float]) -> NDArray[np.float64]:
    g11, g12, g21, g22 = _g(x)
    f1, f2 = _f(x)
    return np.array([x[1], x[2], x[3], f1 + g11 * u[0] + g12 * u[1] + d[0],
                     x[5], x[6], f2 + g21 * u[0] + g22 * u[1] + d[1]])


def _simulate(law: LongitudinalLaw[Any], t_end_s: float, dt_s: float,
              x0: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0)
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], list[Any]]:
    """RK4 plant, control and disturbance held over each tick; exact derivatives to the law."""
    x = np.array(x0, dtype=float)
    state = law.initial_state()
    n = round(t_end_s / dt_s)
    xs = np.empty((n + 1, 7))
    us = np.empty((n, 2))
    diags = []
    xs[0] = x
    prev: tuple[float, float] | None = None
    for k in range(n):
        d = _dist(k * dt_s)
        g11, g12, g21, g22 = _g(x)
        f1, f2 = _f(x)
        inp = LawInputs(x[0], x[1], x[2], x[3], x[4], x[5], x[6], f1, f2, g11, g12, g21, g22,
                        d[0], d[1], dt_s,
                        prev_elevator_rad=None if prev is None else prev[0],
                        prev_throttle=None if prev is None else prev[1])
        out, state = law.compute(inp, state)
        u = (out.elevator_rad, out.throttle)
        prev = u
        us[k] = u
        diags.append(out.diagnostics)
        k1 = _deriv(x, u, d)
        k2 = _deriv(x + 0.5 * dt_s * k1, u, d)
        k3 = _deriv(x + 0.5 * dt_s * k2, u, d)
        k4 = _deriv(x + dt_s * k3, u, d)
        x = x + dt_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        xs[k + 1] = x
    return xs, us, diags


def test_cndi_gives_the_linear_loops_with_poles_at_minus_2_and_minus_4() -> None:
    dt = 1e-3
    xs, _, diags = _simulate(Cndi(), 8.0, dt)
    t = np.arange(len(xs)) * dt
    # (s + p)^n e = 0 from e(0) = e0, derivatives 0:  e = e0·e^{−pt}·Σ_{k<n} (pt)^k / k!
    eh = 1.0 * np.exp(-2 * t) * (1 + 2 * t + (2 * t) ** 2 / 2 + (2 * t) ** 3 / 6)
    ev = 0.5 * np.exp(-4 * t) * (1 + 4 * t + (4 * t) ** 2 / 2)
    assert np.max(np.abs(xs[:, 0] - eh)) < 2e-3
    assert np.max(np.abs(xs[:, 4] - ev)) < 2e-3
    # the derivatives too: ė_h = −e0·2·(2t)^3/6·e^{−2t}
    assert np.max(np.abs(xs[:, 1] - (-2.0 * (2 * t) ** 3 / 6 * np.exp(-2 * t)))) < 2e-3
    assert not any(d.guard_active for d in diags)


def _last_time_above(e: NDArray[np.float64], level: float, dt: float) -> float:
    idx = np.nonzero(np.abs(e) > level)[0]
    return float((idx[-1] + 1) * dt) if len(idx) else 0.0


def _decade_ratio(e: NDArray[np.float64], dt: float) -> float:
    """Time e needs from 1e-2 to 1e-4 over the time from 1e-4 to 1e-6 (levels above the floor)."""
    t2, t4, t6 = (_last_time_above(e, lv, dt) for lv in (1e-2, 1e-4, 1e-6))
    return (t4 - t2) / (t6 - t4)


@pytest.mark.parametrize("sliding_eval", ["previous_control", "current_control"])
def test_ccntsm_converges_in_finite_time_on_the_chain(sliding_eval: str) -> None:
    dt = 1e-3
    law = Ccntsm(config=CcntsmConfig(sliding_eval=sliding_eval))  # type: ignore[arg-type]
    xs, _, diags = _simulate(law, 12.0, dt)
    t = np.arange(len(xs)) * dt
    # ~0 and staying there: below 1e-5 of the initial error (e_h) and 2e-7 of it (e_v)
    assert np.max(np.abs(xs[int(9.0 / dt):, 0])) < 1e-5
    assert np.max(np.abs(xs[int(3.0 / dt):, 4])) < 1e-7
    # far below the linear loop with the same coefficients, (s + 4)³ e_v = 0, at 3 s
    i3 = int(3.0 / dt)
    linear_v = 0.5 * np.exp(-4 * t[i3]) * (1 + 4 * t[i3] + (4 * t[i3]) ** 2 / 2)
    assert linear_v > 1e-4
    # finite-time signature: the decay accelerates (a linear loop's slows towards e^{−4t})
    assert _decade_ratio(xs[:, 4], dt) > 1.5
    # u_n stays small
    assert max(abs(d.u_hn) for d in diags) < 1.0
    assert max(abs(d.u_vn) for d in diags) < 1.0


def test_the_finite_time_signature_is_absent_from_the_linear_loop() -> None:
    xs, _, _ = _simulate(Cndi(), 6.0, 1e-3)
    assert _decade_ratio(xs[:, 4], 1e-3) < 1.3


def test_ccntsm_commands_are_continuous() -> None:
    jumps = []
    tail_jumps = []
    for dt in (1e-3, 5e-4):
        _, us, _ = _simulate(Ccntsm(), 12.0, dt)
        du = np.abs(np.diff(us, axis=0))
        jumps.append(du.max(axis=0))
        tail_jumps.append(du[int(8.0 / dt):].max(axis=0))
    # a continuous command changes by O(dt) per tick; a switching term would not shrink
    ratio = jumps[0] / jumps[1]
    tail_ratio = tail_jumps[0] / tail_jumps[1]
    assert np.all(ratio > 1.7), ratio
    assert np.all(tail_ratio > 1.7), tail_ratio
    # bounded rate: |Δδe|/dt and |Δδt|/dt stay modest
    assert np.all(jumps[1] / 5e-4 < 0.2), jumps[1] / 5e-4


# ---------------------------------------------------------------------------------------------
# Singular G


def _g_of_throttle(dT: float) -> tuple[float, float, float, float]:
    # the shape of this aircraft's G (autopilot.model.lie at trim): g12, g22 ∝ δT
    return -910.0, 3800.0 * dT, 2590.0, 48600.0 * dT


def _singular_values(guard: InversionGuard, g: tuple[float, ...]) -> NDArray[np.float64]:
    n = np.diag([1 / guard.h_scale_mps4, 1 / guard.v_scale_mps3])
    w = np.diag([guard.elevator_scale_rad, guard.throttle_scale])
    m = n @ np.array(g).reshape(2, 2) @ w
    return np.linalg.svd(m, compute_uv=False)


def test_guard_keeps_commands_bounded_as_det_g_goes_to_zero() -> None:
    guard = FLYWING_GUARD
    r = (-300.0, 5000.0)
    nr = math.hypot(r[0] / guard.h_scale_mps4, r[1] / guard.v_scale_mps3)
    largest = 0.0
    flagged_at = []
    for dT in [*np.geomspace(0.5, 1e-9, 60), 0.0]:
        g = _g_of_throttle(float(dT))
        k = guard.gain(*g)
        de = k.k11 * r[0] + k.k12 * r[1]
        dt_cmd = k.k21 * r[0] + k.k22 * r[1]
        assert math.isfinite(de) and math.isfinite(dt_cmd)
        scaled = math.hypot(de / guard.elevator_scale_rad, dt_cmd / guard.throttle_scale)
        largest = max(largest, scaled)
        if k.guard_active:
            flagged_at.append(dT)
            # DLS bound: each singular value σ maps to σ/(σ² + λ²) ≤ 1/(2λ) and ≤ 1/σ_min
            sv = _singular_values(guard, g)
            lam = guard.damping * math.sqrt(1 - (abs(k.det_scaled) / guard.det_min) ** 2)
            bound = min(1 / (2 * lam), 1 / sv[-1]) if sv[-1] > 0 else 1 / (2 * lam)
            assert scaled <= bound * nr * (1 + 1e-9)
        else:
            assert abs(k.det_scaled) >= guard.det_min
        assert k.guard_active == (abs(k.det_scaled) < guard.det_min)
    assert flagged_at and min(flagged_at) == 0.0
    assert largest < nr / (2 * guard.damping) * 10  # bounded over the whole sweep
    # the plain inverse is not: δt ∝ 1/δT
    k = PAPER_EXACT_GUARD.gain(*_g_of_throttle(1e-9))
    assert not k.guard_active
    assert abs(k.k21 * r[0] + k.k22 * r[1]) > 1e6


def test_guard_is_continuous_where_it_engages() -> None:
    guard = FLYWING_GUARD
    # find δT where |det M| crosses det_min, by bisection on the scaled determinant
    lo, hi = 1e-6, 0.5
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if abs(guard.gain(*_g_of_throttle(mid)).det_scaled) < guard.det_min:
            lo = mid
        else:
            hi = mid
    below, above = guard.gain(*_g_of_throttle(lo)), guard.gain(*_g_of_throttle(hi))
    assert below.guard_active and not above.guard_active
    for a, b in ((below.k11, above.k11), (below.k12, above.k12), (below.k21, above.k21),
                 (below.k22, above.k22)):
        assert a == pytest.approx(b, rel=1e-6, abs=1e-12)


def test_paper_exact_guard_only_engages_at_exact_singularity() -> None:
    k = PAPER_EXACT_GUARD.gain(*_g_of_throttle(0.0))
    assert k.guard_active and k.det_g == 0.0
    assert all(math.isfinite(v) for v in (k.k11, k.k12, k.k21, k.k22))
    k = PAPER_EXACT_GUARD.gain(*_g_of_throttle(0.3))
    inv = np.linalg.inv(np.array(_g_of_throttle(0.3)).reshape(2, 2))
    assert np.allclose([[k.k11, k.k12], [k.k21, k.k22]], inv, rtol=1e-12)


@pytest.mark.parametrize("law", [Ccntsm(config=PAPER_EXACT_CCNTSM), Ccntsm(), Cndi()],
                         ids=["ccntsm-paper", "ccntsm-flywing", "cndi"])
def test_laws_flag_the_guard_and_stay_finite_at_singular_g(law: LongitudinalLaw[Any]) -> None:
    g11, g12, g21, g22 = _g_of_throttle(0.0)
    out, _ = law.compute(_inputs(g11=g11, g12=g12, g21=g21, g22=g22), law.initial_state())
    assert out.diagnostics.guard_active
    assert out.diagnostics.det_g == 0.0
    assert math.isfinite(out.elevator_rad) and math.isfinite(out.throttle)
    out, _ = law.compute(_inputs(), law.initial_state())
    assert not out.diagnostics.guard_active


# ---------------------------------------------------------------------------------------------
# Anti-windup


def _windup_case(config: CcntsmConfig, elevator_sat: int, throttle_sat: int,
                 state: CcntsmState | None = None) -> tuple[Any, CcntsmState, Any]:
    law = Ccntsm(config=config)
    inp = _inputs(prev_elevator_rad=0.3, prev_throttle=0.9, elevator_sat=elevator_sat,
                  throttle_sat=throttle_sat)
    k = config.guard.gain(inp.g11, inp.g12, inp.g21, inp.g22)
    out, new = law.compute(inp, state or CcntsmState())
    return out.diagnostics, new, k


def test_conditional_integration_stops_only_when_pushing_into_the_limit() -> None:
    cfg = CcntsmConfig()
    free, new_free, k = _windup_case(cfg, 0, 0)
    assert not free.hold_h and not free.hold_v
    du_h, du_v = new_free.u_hn_mps4, new_free.u_vn_mps3  # increments from u_n = 0
    assert du_h != 0.0 and du_v != 0.0
    # the side of each actuator limit that each increment pushes towards
    e_side_h, t_side_h = int(np.sign(k.k11 * du_h)), int(np.sign(k.k21 * du_h))
    e_side_v, t_side_v = int(np.sign(k.k12 * du_v)), int(np.sign(k.k22 * du_v))

    d, new, _ = _windup_case(cfg, e_side_h, 0)  # elevator saturated where h pushes it
    assert d.hold_h and new.u_hn_mps4 == 0.0
    assert d.hold_v == (e_side_v == e_side_h)
    d, new, _ = _windup_case(cfg, 0, t_side_v)  # throttle saturated where v pushes it
    assert d.hold_v and new.u_vn_mps3 == 0.0
    assert d.hold_h == (t_side_h == t_side_v)
    d, new, _ = _windup_case(cfg, -e_side_h, -t_side_h)  # both saturated the other way
    assert not d.hold_h and new.u_hn_mps4 == du_h  # moving away from a limit is allowed
    # the paper-exact law integrates regardless
    _, new_paper, _ = _windup_case(PAPER_EXACT_CCNTSM, e_side_h, t_side_v)
    assert (new_paper.u_hn_mps4, new_paper.u_vn_mps3) == (du_h, du_v)


def test_u_n_is_clamped_to_its_bound() -> None:
    cfg = CcntsmConfig(u_hn_max_mps4=0.5, u_vn_max_mps3=0.5)
    d, new, _ = _windup_case(cfg, 0, 0, CcntsmState(0.5, -0.5))
    assert abs(new.u_hn_mps4) <= 0.5 and abs(new.u_vn_mps3) <= 0.5
    # one of them was pushed outward and held at the bound, or both moved inward
    moved_out_h = math.copysign(1.0, -d.s_h) == math.copysign(1.0, 0.5)
    assert d.hold_h == moved_out_h
    assert new.u_hn_mps4 == (0.5 if moved_out_h else 0.5 - 1e-3)
    with pytest.raises(ValueError, match="u_hn_max_mps4"):
        CcntsmConfig(u_hn_max_mps4=0.0)


# ---------------------------------------------------------------------------------------------
# Interface and input checks


@pytest.mark.parametrize("make", [Ccntsm, Cndi])
def test_bad_inputs_are_refused_with_the_field_name(make: Callable[[], Any]) -> None:
    law = make()
    with pytest.raises(ValueError, match="e_v_dot_mps2"):
        law.compute(_inputs(e_v_dot_mps2=math.nan), law.initial_state())
    with pytest.raises(ValueError, match="g22"):
        law.compute(_inputs(g22=math.inf), law.initial_state())
    with pytest.raises(ValueError, match="dt_s"):
        law.compute(_inputs(dt_s=0.0), law.initial_state())
    with pytest.raises(ValueError, match="elevator_sat"):
        law.compute(_inputs(elevator_sat=2), law.initial_state())
    with pytest.raises(ValueError, match="prev_throttle"):
        law.compute(_inputs(prev_throttle=math.nan), law.initial_state())


def test_both_laws_share_the_interface() -> None:
    laws: list[LongitudinalLaw[Any]] = [Ccntsm(), Cndi()]
    assert [law.name for law in laws] == ["ccntsm", "cndi"]
    for law in laws:
        out, state = law.compute(_inputs(), law.initial_state())
        assert math.isfinite(out.elevator_rad) and math.isfinite(out.throttle)
        out2, _ = law.compute(_inputs(), law.initial_state())
        assert out2 == out  # pure
        assert type(state) is type(law.initial_state())
    with pytest.raises(ValueError, match="sliding_eval"):
        CcntsmConfig(sliding_eval="sometimes")  # type: ignore[arg-type]
    assert replace(CcntsmConfig(), sliding_eval="current_control").sliding_eval == \
        "current_control"
