"""ESO (autopilot/controllers/paper/eso.py) against linear theory.

Checks: the paper's gains are (s + 20)ⁿ; the discrete update, probed as a black
box, is the Euler (or exact) discretisation of a system with all poles at −20;
the steady-state lag for a ramp disturbance equals the final-value theorem's;
superposition holds; bad parameters are refused.
"""

from __future__ import annotations

import math
import random
from dataclasses import replace

import numpy as np
import pytest

from autopilot.controllers.paper.eso import (
    ESO_ALT_PAPER,
    ESO_METHODS,
    ESO_VEL_PAPER,
    Eso,
    EsoMethod,
    EsoParams,
)
from autopilot.controllers.paper.hsmo import ObserverDivergedError

CHANNELS = {"altitude": ESO_ALT_PAPER, "velocity": ESO_VEL_PAPER}


def test_paper_gains_are_binomial_20() -> None:
    assert ESO_ALT_PAPER.gains == (100.0, 4000.0, 80000.0, 800000.0, 3200000.0)
    assert ESO_VEL_PAPER.gains == (80.0, 2400.0, 32000.0, 160000.0)
    assert EsoParams.from_bandwidth(5, 20.0) == ESO_ALT_PAPER
    assert EsoParams.from_bandwidth(4, 20.0) == ESO_VEL_PAPER
    # the characteristic polynomial is (s + 20)^n
    for p in CHANNELS.values():
        assert np.allclose(np.poly([-20.0] * p.order)[1:], p.gains, rtol=1e-12)


@pytest.mark.parametrize(
    ("gains", "match"),
    [
        ((100.0,), "between 2 and"),
        ((100.0, -4000.0, 8e4), "l2"),
        ((100.0, 0.0, 8e4), "l2"),
        ((100.0, math.nan, 8e4), "l2"),
        ((1.0, 1.0, 1.0, 100.0), "not Hurwitz"),  # s⁴+s³+s²+s+100: Routh sign change
        ((1.0, 1.0, 10.0), "not Hurwitz"),  # s³+s²+s+10: needs l1·l2 > l3
    ],
)
def test_bad_gains_are_refused(gains: tuple[float, ...], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        EsoParams(gains)


def test_bad_method_and_bandwidth_are_refused() -> None:
    with pytest.raises(ValueError, match="method"):
        EsoParams((2.0, 1.0), method="rk4")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="omega0"):
        EsoParams.from_bandwidth(4, -1.0)
    with pytest.raises(ValueError, match="order"):
        EsoParams.from_bandwidth(1, 20.0)


def test_bad_inputs_are_refused_and_state_kept() -> None:
    obs = Eso(ESO_VEL_PAPER, 1.0, (0.5, 0.25, 0.125))
    before = obs.z
    with pytest.raises(ValueError, match="dt_s"):
        obs.update(1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        obs.update(math.inf, 0.0, 1e-3)
    with pytest.raises(ValueError, match="at most order − 1 = 3"):
        obs.reset(0.0, (1.0, 2.0, 3.0, 4.0))
    assert obs.z == before
    big = Eso(ESO_ALT_PAPER, 1e307)
    with pytest.raises(ObserverDivergedError, match="non-finite"):
        big.update(-1e307, 0.0, 1e-3)  # l5·τ·(2e307) overflows
    assert big.z == (1e307, 0.0, 0.0, 0.0, 0.0)


def probed_update_matrix(params: EsoParams, dt_s: float) -> np.ndarray:
    """Columns = update applied to unit states with y = u = 0 (a black-box probe)."""
    n = params.order
    cols = []
    for j in range(n):
        unit = [0.0] * n
        unit[j] = 1.0
        obs = Eso(params, unit[0], unit[1:])
        obs.update(0.0, 0.0, dt_s)
        cols.append(obs.z)
    return np.array(cols).T


@pytest.mark.parametrize("channel", list(CHANNELS))
@pytest.mark.parametrize("dt_s", [1e-4, 1e-3, 2e-3])
def test_discrete_poles(channel: str, dt_s: float) -> None:
    """Euler: every eigenvalue at 1 − 20τ; exact: at e^(−20τ). Compared via the
    characteristic polynomial (eigenvalues of an n-fold Jordan block are ill-conditioned)."""
    p = CHANNELS[channel]
    n = p.order
    cases: tuple[tuple[EsoMethod, float], ...] = (
        ("euler", 1.0 - 20.0 * dt_s),
        ("zoh", math.exp(-20.0 * dt_s)),
    )
    for method, pole in cases:
        m = probed_update_matrix(replace(p, method=method), dt_s)
        char = np.poly(m)
        expected = np.poly([pole] * n)
        assert np.allclose(char, expected, rtol=0.0, atol=1e-9), (method, char, expected)


@pytest.mark.parametrize("channel", list(CHANNELS))
@pytest.mark.parametrize("method", ESO_METHODS)
def test_ramp_disturbance_steady_state_error(channel: str, method: EsoMethod) -> None:
    """e ≡ 0 because u_known = −D cancels D = r·t in the plant; the ESO sees y = 0.

    Error dynamics ε̇ = (A − l c₁ᵀ) ε − b_n·Ḋ give in steady state
    ε₁ = −r/l_n and ε_(k+1) = l_k ε₁, i.e. D̂ − D = −r·l_(n−1)/l_n (= −r·n/20 here).
    """
    p = replace(CHANNELS[channel], method=method)
    n, gains = p.order, p.gains
    r, dt = 3.0, 1e-4
    obs = Eso(p, 0.0)
    steps = round(2.0 / dt)
    for k in range(steps):
        t = k * dt
        obs.update(0.0, -r * t, dt)
    d_true = r * steps * dt
    err = np.array(obs.z) - np.array([0.0] * (n - 1) + [d_true])
    eps1 = -r / gains[-1]
    expected = np.array([eps1] + [gains[k] * eps1 for k in range(n - 1)])
    assert expected[-1] == pytest.approx(-r * n / 20.0)
    # Euler reaches the continuous fixed point exactly; the exact-ZOH form holds
    # u over the step while D ramps, an O(τ) offset.
    tol = 1e-6 if method == "euler" else 5.0 * dt / 1.0
    assert err == pytest.approx(expected, rel=tol, abs=1e-12)


def test_superposition() -> None:
    """Linear: response to (y1 + y2, u1 + u2) = sum of the responses."""
    rng = random.Random(4)
    ys1 = [rng.uniform(-1, 1) for _ in range(300)]
    ys2 = [math.sin(0.01 * k) for k in range(300)]
    us1 = [rng.uniform(-10, 10) for _ in range(300)]
    us2 = [5.0] * 300
    for method in ESO_METHODS:
        p = replace(ESO_ALT_PAPER, method=method)
        a, b, c = Eso(p), Eso(p), Eso(p)
        for y1, y2, u1, u2 in zip(ys1, ys2, us1, us2, strict=True):
            a.update(y1, u1, 1e-3)
            b.update(y2, u2, 1e-3)
            c.update(y1 + y2, u1 + u2, 1e-3)
        assert np.allclose(np.add(a.z, b.z), c.z, rtol=1e-9, atol=1e-9)


def test_eso_is_the_euler_discretisation_of_eq30() -> None:
    """One step against the paper's eq. 30 written by hand (altitude)."""
    z = [0.3, -1.0, 2.0, -0.5, 4.0]
    y, u, dt = 0.1, 7.0, 1e-3
    l1, l2, l3, l4, l5 = ESO_ALT_PAPER.gains
    e = z[0] - y
    rhs = [z[1] - l1 * e, z[2] - l2 * e, z[3] - l3 * e, u + z[4] - l4 * e, -l5 * e]
    obs = Eso(ESO_ALT_PAPER, z[0], z[1:])
    obs.update(y, u, dt)
    assert obs.z == pytest.approx([zi + dt * r for zi, r in zip(z, rhs, strict=True)], rel=1e-12)
