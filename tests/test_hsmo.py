"""HSMO (autopilot/controllers/paper/hsmo.py) against Levant's theory and the paper's eq. 6-7.

References used here are independent of the implementation: closed-form
derivatives of known signals, an RK4 simulation of the chain
e⁽ⁿ⁻¹⁾ = u_known + D(t), the paper's formulas re-written by hand, and the
accuracy exponents of Levant's theory (error of derivative i ∝ τ^(n−i) without
noise, ∝ ε^((n−i)/n) with bounded noise).
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest

from autopilot.controllers.paper.hsmo import (
    DEFAULT_HSMO_METHOD,
    HSMO_ALT_PAPER,
    HSMO_METHODS,
    HSMO_VEL_PAPER,
    Hsmo,
    HsmoParams,
    ObserverDivergedError,
    levant_gains,
)

CHANNELS = {"altitude": HSMO_ALT_PAPER, "velocity": HSMO_VEL_PAPER}

# --------------------------------------------------------------------------- signals


def sines(n: int, lip: float) -> Callable[[float], list[float]]:
    """Σ a sin(ωt + φ) with |e⁽ⁿ⁾| ≤ L/2; returns (e, ė, …, e⁽ⁿ⁻¹⁾) at t."""
    omegas, phases, weights = (1.0, 2.0, 3.0), (0.3, 1.1, 2.0), (1.0, 0.5, 0.25)
    scale = 0.5 * lip / sum(w * om**n for w, om in zip(weights, omegas, strict=True))
    amps = [w * scale for w in weights]

    def f(t: float) -> list[float]:
        return [
            sum(a * om**k * math.sin(om * t + p + k * math.pi / 2)
                for a, om, p in zip(amps, omegas, phases, strict=True))
            for k in range(n)
        ]

    return f


def poly(n: int, lip: float) -> Callable[[float], list[float]]:
    """(L/10)(t−3)ⁿ/n! + (t−3)²/2 + 1 (so Ḋ = e⁽ⁿ⁾ = L/10); returns (e, …, e⁽ⁿ⁻¹⁾)."""
    a = 0.1 * lip

    def f(t: float) -> list[float]:
        s = t - 3.0
        out = [a * s ** (n - k) / math.factorial(n - k) for k in range(n)]
        out[0] += s * s / 2.0 + 1.0
        out[1] += s
        out[2] += 1.0
        return out

    return f


def tail_errors(params: HsmoParams, signal: Callable[[float], list[float]], dt_s: float,
                run_s: float, eps: float = 0.0, seed: int = 0) -> list[float]:
    """Max |z_k − truth_k| over the second half of a run from (e(0), 0, …, 0)."""
    rng = random.Random(seed)
    n = params.order
    obs = Hsmo(params, signal(0.0)[0])
    steps = round(run_s / dt_s)
    worst = [0.0] * n
    for j in range(steps):
        y = signal(j * dt_s)[0] + (rng.uniform(-eps, eps) if eps else 0.0)
        obs.update(y, 0.0, dt_s)
        if j >= steps // 2:
            truth = signal((j + 1) * dt_s)
            z = obs.z
            for k in range(n):
                worst[k] = max(worst[k], abs(z[k] - truth[k]))
    return worst


def slope(xs: list[float], ys: list[float]) -> float:
    return float(np.polyfit(np.log(xs), np.log(ys), 1)[0])


# --------------------------------------------------------------------------- parameters


def test_paper_gains_are_levants_recommended_sequence() -> None:
    assert HSMO_ALT_PAPER.gains == (8.0, 5.0, 3.0, 1.5, 1.1)
    assert HSMO_VEL_PAPER.gains == (5.0, 3.0, 1.5, 1.1)
    assert levant_gains(5) == HSMO_ALT_PAPER.gains
    assert levant_gains(4) == HSMO_VEL_PAPER.gains
    assert (HSMO_ALT_PAPER.lipschitz, HSMO_VEL_PAPER.lipschitz) == (50.0, 150.0)
    assert HsmoParams.levant(5, 50.0) == HSMO_ALT_PAPER
    assert HSMO_ALT_PAPER.method == DEFAULT_HSMO_METHOD == "taylor"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"lipschitz": 0.0}, "lipschitz"),
        ({"lipschitz": -5.0}, "lipschitz"),
        ({"lipschitz": math.nan}, "lipschitz"),
        ({"lipschitz": math.inf}, "lipschitz"),
        ({"gains": (8.0, 5.0, 3.0, 1.5)}, "exactly order = 5"),
        ({"gains": (8.0, 5.0, 3.0, 1.5, 1.1, 1.0)}, "exactly order = 5"),
        ({"gains": (8.0, 5.0, -3.0, 1.5, 1.1)}, "λ3"),
        ({"gains": (8.0, 5.0, 3.0, 1.5, 0.0)}, "λ5"),
        ({"gains": (8.0, 5.0, 3.0, math.nan, 1.1)}, "λ4"),
        ({"order": 1, "gains": (1.1,)}, "order"),
        ({"order": 5.0}, "order"),
        ({"order": True}, "order"),
        ({"substeps": 0}, "substeps"),
        ({"substeps": 2.5}, "substeps"),
        ({"method": "rk4"}, "method"),
    ],
)
def test_bad_parameters_are_refused(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        replace(HSMO_ALT_PAPER, **kwargs)  # type: ignore[arg-type]


def test_levant_gains_range() -> None:
    with pytest.raises(ValueError, match="order"):
        levant_gains(7)
    assert levant_gains(2) == (1.5, 1.1)  # the super-twisting differentiator's gains


def test_bad_inputs_are_refused_and_state_kept() -> None:
    obs = Hsmo(HSMO_VEL_PAPER, 1.0, (0.5, 0.25, 0.125))
    before = obs.z
    with pytest.raises(ValueError, match="dt_s"):
        obs.update(1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="dt_s"):
        obs.update(1.0, 0.0, -1e-3)
    with pytest.raises(ValueError, match="finite"):
        obs.update(math.nan, 0.0, 1e-3)
    with pytest.raises(ValueError, match="finite"):
        obs.update(1.0, math.inf, 1e-3)
    with pytest.raises(ValueError, match="at most order − 1 = 3"):
        obs.reset(0.0, (1.0, 2.0, 3.0, 4.0))
    with pytest.raises(IndexError):
        obs.derivative(3)
    assert obs.z == before
    assert obs.derivative(2) == 0.25 and obs.d_hat == 0.125 and obs.e_hat == 1.0


def test_overflow_raises_diverged_and_keeps_state() -> None:
    obs = Hsmo(HSMO_ALT_PAPER, 1.7e308)
    before = obs.z
    with pytest.raises(ObserverDivergedError, match="non-finite"):
        obs.update(-1.7e308, 0.0, 1e-3)
    assert obs.z == before



@pytest.mark.parametrize("method", HSMO_METHODS)
@pytest.mark.parametrize("channel", CHANNELS)
def test_at_rest_on_a_constant_it_stays_at_rest_exactly(channel: str, method: str) -> None:
    """z = (y, 0, …, 0) on a constant y with no known input is an equilibrium of eq. 6 (every
    injection term is λ·|0|^a·sign(0) = 0): each state stays exactly where it is."""
    obs = Hsmo(replace(CHANNELS[channel], method=method), 3.25)  # type: ignore[arg-type]
    rest = obs.z
    assert rest == (3.25, *([0.0] * (len(rest) - 1)))
    for _ in range(200):
        obs.update(3.25, 0.0, 1e-3)
    assert obs.z == rest


# --------------------------------------------------------------------------- the equations


def paper_rhs_order5(z: list[float], y: float, u: float, lip: float) -> list[float]:
    """Paper eq. 6 written out by hand (altitude channel), returns (ż1 … ż5)."""
    def sig(x: float, a: float) -> float:
        return math.copysign(abs(x) ** a, x)

    v1 = -8.0 * lip ** (1 / 5) * sig(z[0] - y, 4 / 5) + z[1]
    v2 = -5.0 * lip ** (1 / 4) * sig(z[1] - v1, 3 / 4) + z[2]
    v3 = -3.0 * lip ** (1 / 3) * sig(z[2] - v2, 2 / 3) + z[3]
    v4 = -1.5 * lip ** (1 / 2) * sig(z[3] - v3, 1 / 2) + z[4]
    z5dot = -1.1 * lip * math.copysign(1.0, z[4] - v4)
    return [v1, v2, v3, u + v4, z5dot]


@pytest.mark.parametrize("seed", range(5))
def test_one_euler_step_is_paper_eq6(seed: int) -> None:
    rng = random.Random(seed)
    z0 = [rng.uniform(-2, 2) for _ in range(5)]
    y, u, dt = rng.uniform(-2, 2), rng.uniform(-30, 30), 1e-3
    obs = Hsmo(replace(HSMO_ALT_PAPER, method="euler"), z0[0], z0[1:])
    obs.update(y, u, dt)
    rhs = paper_rhs_order5(z0, y, u, 50.0)
    expected = [zi + dt * r for zi, r in zip(z0, rhs, strict=True)]
    assert obs.z == pytest.approx(expected, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_one_taylor_step_is_livne_levant_form(seed: int) -> None:
    rng = random.Random(seed)
    z0 = [rng.uniform(-2, 2) for _ in range(5)]
    y, u, dt = rng.uniform(-2, 2), rng.uniform(-30, 30), 2e-3
    obs = Hsmo(replace(HSMO_ALT_PAPER, method="taylor"), z0[0], z0[1:])
    obs.update(y, u, dt)
    rhs = paper_rhs_order5(z0, y, u, 50.0)
    chain = [*z0[:4], z0[4] + u]  # z5 + u stands for e⁽⁴⁾ in the Taylor terms
    expected = []
    for k in range(5):
        val = z0[k] + dt * rhs[k]
        for s in range(2, 5 - k):
            val += dt**s / math.factorial(s) * chain[k + s]
        expected.append(val)
    assert obs.z == pytest.approx(expected, rel=1e-12, abs=1e-12)


# --------------------------------------------------------------------------- accuracy


STEPS = [5e-4, 1e-3, 2e-3]


@pytest.mark.parametrize("channel", list(CHANNELS))
def test_error_vs_step_has_levants_exponents_on_sines(channel: str) -> None:
    p = CHANNELS[channel]
    n = p.order
    sig = sines(n, p.lipschitz)
    errs = [tail_errors(p, sig, dt, run_s=4.0) for dt in STEPS]
    for i in range(n):
        measured = slope(STEPS, [e[i] for e in errs])
        assert measured == pytest.approx(n - i, abs=0.15), (channel, i, measured)


def test_error_vs_step_has_levants_exponents_on_a_polynomial() -> None:
    p = HSMO_VEL_PAPER
    n = p.order
    sig = poly(n, p.lipschitz)
    errs = [tail_errors(p, sig, dt, run_s=6.0) for dt in STEPS]
    for i in range(n):
        measured = slope(STEPS, [e[i] for e in errs])
        assert measured == pytest.approx(n - i, abs=0.2), (i, measured)
    # and absolute accuracy of the Levant form |σ_i| ≤ K L τ^(n−i) at 1 ms
    for i in range(n):
        assert errs[1][i] < 100.0 * p.lipschitz * 1e-3 ** (n - i), (i, errs[1][i])


def test_plain_euler_loses_the_asymptotics() -> None:
    """Why the default is not Euler: its derivative error is O(τ) whatever the order."""
    p = replace(HSMO_VEL_PAPER, method="euler")
    sig = sines(p.order, p.lipschitz)
    errs = [tail_errors(p, sig, dt, run_s=4.0) for dt in STEPS]
    first_derivative_exponent = slope(STEPS, [e[1] for e in errs])
    assert first_derivative_exponent == pytest.approx(1.0, abs=0.2)
    taylor = tail_errors(HSMO_VEL_PAPER, sig, 1e-3, run_s=4.0)
    assert taylor[1] < 1e-2 * errs[1][1]


def test_noise_error_has_levants_exponents() -> None:
    """Remark 1: the noise part of the error of derivative i grows like ε^((n−i)/n).

    The noise part is the error minus the noise-free error at the same step.
    Levant's exponent bounds the worst case; i.i.d. uniform noise is partly
    averaged over the samples, and measures at 0.85-1.0 of it.
    """
    p = HSMO_VEL_PAPER
    n = p.order
    sig = sines(n, p.lipschitz)
    dt = 5e-4
    base = tail_errors(p, sig, dt, run_s=4.0)
    levels = [1e-8, 1e-7, 1e-6, 1e-5]
    errs = [tail_errors(p, sig, dt, run_s=4.0, eps=eps, seed=3) for eps in levels]
    for i in range(n):
        theory = (n - i) / n
        measured = slope(levels, [e[i] - base[i] for e in errs])
        assert 0.8 * theory <= measured <= 1.1 * theory, (i, measured, theory)


def test_held_measurement_substeps_make_it_worse() -> None:
    """Sub-steps with the measurement held differentiate a staircase
    (docs/model.md#op-discretisation)."""
    sig = sines(HSMO_VEL_PAPER.order, HSMO_VEL_PAPER.lipschitz)
    one = tail_errors(HSMO_VEL_PAPER, sig, 1e-3, run_s=3.0)
    five = tail_errors(replace(HSMO_VEL_PAPER, substeps=5), sig, 1e-3, run_s=3.0)
    assert five[-1] > 5.0 * one[-1]
    assert five[1] > 100.0 * one[1]


# --------------------------------------------------------------------------- disturbance chain


def simulate_chain(params: HsmoParams, dt_s: float, run_s: float, feed_u: bool = True
                   ) -> tuple[np.ndarray, np.ndarray]:
    """RK4 chain e⁽ⁿ⁻¹⁾ = u + D(t), u known and held over each tick, D unknown.

    D = 2 + a sin 3t with |Ḋ| = L/2; u = 20 sin 5t + 5·square(2t) (|u̇| > L, jumps).
    Returns (times, |z − truth|) per tick, truth = (e, …, e⁽ⁿ⁻²⁾, D).
    """
    n = params.order
    a = 0.5 * params.lipschitz / 3.0

    def dist(t: float) -> float:
        return 2.0 + a * math.sin(3.0 * t)

    x = [0.5, -0.3, 0.2, 0.1][: n - 1]
    obs = Hsmo(params, x[0])
    sub = 10
    h = dt_s / sub
    t = 0.0
    steps = round(run_s / dt_s)
    errs = np.empty((steps, n))
    times = np.empty(steps)
    for j in range(steps):
        u = 20.0 * math.sin(5.0 * t) + (5.0 if math.sin(2.0 * t) > 0.0 else -5.0)
        obs.update(x[0], u if feed_u else 0.0, dt_s)

        def f(tt: float, xx: list[float], u: float = u) -> list[float]:
            return [*xx[1:], u + dist(tt)]

        for _ in range(sub):
            k1 = f(t, x)
            k2 = f(t + h / 2, [xi + h / 2 * ki for xi, ki in zip(x, k1, strict=True)])
            k3 = f(t + h / 2, [xi + h / 2 * ki for xi, ki in zip(x, k2, strict=True)])
            k4 = f(t + h, [xi + h * ki for xi, ki in zip(x, k3, strict=True)])
            x = [xi + h / 6 * (q1 + 2 * q2 + 2 * q3 + q4)
                 for xi, q1, q2, q3, q4 in zip(x, k1, k2, k3, k4, strict=True)]
            t += h
        z = obs.z
        errs[j] = [abs(z[k] - x[k]) for k in range(n - 1)] + [abs(z[-1] - dist(t))]
        times[j] = t
    return times, errs


def convergence_time(times: np.ndarray, errs: np.ndarray, bounds: np.ndarray) -> float:
    """First time after which every error stays within its bound (inf if never)."""
    outside = np.nonzero(np.any(errs > bounds, axis=1))[0]
    if outside.size == 0:
        return 0.0
    if outside[-1] == len(times) - 1:
        return math.inf
    return float(times[outside[-1] + 1])


def levant_bounds(p: HsmoParams, dt_s: float) -> np.ndarray:
    """K·L·τ^(n−i): K = 2000 for the derivatives, 20 for D̂ (loose constants)."""
    n = p.order
    k = np.array([2000.0] * (n - 1) + [20.0])
    return k * p.lipschitz * dt_s ** (n - np.arange(n))


@pytest.mark.parametrize("channel", list(CHANNELS))
def test_disturbance_and_derivatives_converge_in_finite_time(channel: str) -> None:
    p = CHANNELS[channel]
    t_conv = {}
    for dt in (1e-3, 5e-4):
        times, errs = simulate_chain(p, dt, run_s=3.0)
        t_conv[dt] = convergence_time(times, errs, levant_bounds(p, dt))
        assert t_conv[dt] < 1.5, (channel, dt, t_conv[dt])
    # Finite time: the bounds shrink by 2^(n−i) with the step, yet the time to
    # reach them barely moves (an asymptotic observer would need log(2^(n−i))/rate more).
    assert abs(t_conv[5e-4] - t_conv[1e-3]) < 0.15, t_conv


def test_known_input_is_what_makes_d_hat_right() -> None:
    p = HSMO_VEL_PAPER
    _, with_u = simulate_chain(p, 1e-3, run_s=3.0, feed_u=True)
    _, without_u = simulate_chain(p, 1e-3, run_s=3.0, feed_u=False)
    half = len(with_u) // 2
    # Without u, D̂ estimates u + D: off by about the amplitude of u (≈ 25).
    assert without_u[half:, -1].max() > 10.0
    assert with_u[half:, -1].max() < 1.0


def test_all_methods_track_at_the_paper_rates() -> None:
    """Stability at the paper's gains: every method converges at 500 Hz … 2 kHz."""
    p0 = HSMO_ALT_PAPER
    sig = sines(p0.order, p0.lipschitz)
    for method in HSMO_METHODS:
        for dt in (2e-3, 1e-3):
            errs = tail_errors(replace(p0, method=method), sig, dt, run_s=3.0)
            assert errs[-1] < 40.0 * p0.lipschitz * dt, (method, dt, errs)
            assert errs[1] < 0.01, (method, dt, errs)
