"""Reference shaping: H_d with four and V_d with three continuous derivatives
(docs/model.md#error-dynamics, #scenario).

The laws need H_d⁽⁴⁾ and V_d⁽³⁾ (they enter f1 and f2), so a setpoint must be
turned into a reference smooth to that order.  Three sources:

(a) :func:`paper_profile` — the paper's printed profile, exactly:
    H_d = 15 + 0.5t (t ≤ 10 s), 20 + 2.5(t − 10) (10 < t ≤ 50 s), 120 (t > 50 s),
    V_d = 25 m/s.  Its derivatives are piecewise constant and jump at the
    corners (the paper's own choice; no smoothing).  At a corner the left-hand
    derivative is reported.

(b) :class:`AxisShaper` / :class:`LongitudinalShaper` — for setpoints that
    jump or follow piecewise-linear schedules (a ground station's 100 → 150 m,
    25 → 30 m/s).  Each axis is a rate limiter followed by a critically damped
    linear prefilter of order n (n = 5 for H, 4 for V):

        ṙ = clamp((target − r)/dt, −rate_limit, +rate_limit)     (held over a tick)
        (s + p)ⁿ y = pⁿ r

    The filter is integrated exactly (matrix exponential with ṙ held over the
    tick), so the reported derivatives y′ … y⁽ⁿ⁻¹⁾ are the exact derivatives of
    the continuous output; all of them, and y⁽ⁿ⁾, are continuous.

    Why the limits hold for *any* target sequence, including a target that
    changes at every tick: y⁽ᵏ⁾ = h⁽ᵏ⁻¹⁾ ∗ ṙ with h the filter's impulse
    response (an Erlang density), so |y⁽ᵏ⁾| ≤ ‖h⁽ᵏ⁻¹⁾‖₁·sup|ṙ| =
    C_{n,k−1}·p^(k−1)·rate_limit, with C_{n,j} = ‖h⁽ʲ⁾‖₁ at p = 1
    (:func:`erlang_derivative_l1`, exact).  The bandwidth p is the largest
    value for which these bounds stay within the configured limits (capped by
    ``bandwidth_max``).  This holds when the filter state is consistent with a
    past |ṙ| ≤ rate_limit, which the constructor and :meth:`AxisShaper.reset`
    guarantee (they start in the steady state of a ramp).  A single step uses
    about half of each derivative limit (the bound covers the worst case).

(c) :class:`PaperReference` with ``mode="paper-smoothed"`` — the paper's
    profile passed through the same shaper, time-advanced by the filter's
    ramp delay n/p so that its ramps are reproduced without lag; only the
    corners at 10 s and 50 s are rounded.  It starts exactly on the printed
    profile (H_d(0) = 15 m, Ḣ_d(0) = 0.5 m/s).

Default limits (:class:`ShaperParams`), chosen for this 13.5 kg wing at
25 m/s: climb rate 5 m/s (γ ≈ 11.5°; thrust is not the limit), vertical
acceleration 2 m/s² (a load-factor change of about 0.2 g), jerk 2 m/s³,
snap 3 m/s⁴, bandwidth ≤ 1 rad/s (half the (s + 2)⁴ closed-loop poles);
airspeed rate 1.5 m/s², acceleration 1 m/s³, jerk 2 m/s⁴, bandwidth ≤ 2 rad/s
(half the (s + 4)³ poles).  With these, p_H = 1.0 rad/s and p_V ≈ 1.49 rad/s.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal

import numpy as np
from numpy.polynomial import Polynomial
from numpy.typing import NDArray

from autopilot.core.messages import LongitudinalReference
from autopilot.model.expm import expm
from autopilot.model.profile import PAPER_V_MPS, paper_altitude
from autopilot.tick.kernel import shaper_axis_step
from autopilot.tick.reference import (
    PAPER_EXACT,
    PAPER_SMOOTHED,
    R_HDELAY,
    R_HLIM,
    R_HR,
    R_HY,
    R_MODE,
    R_OUT,
    R_T,
    R_VDELAY,
    R_VLIM,
    R_VR,
    R_VY,
    REF,
    REF_VALUES,
    SCHED_HEAD,
    reference_tick,
)

__all__ = [
    "PAPER_PROFILE_END_S",
    "REFERENCE_MODES",
    "AxisShaper",
    "AxisShaperConfig",
    "AxisShaperState",
    "LongitudinalReference",
    "LongitudinalShaper",
    "PaperReference",
    "ReferenceMode",
    "ShaperParams",
    "axis_step",
    "discretisation",
    "erlang_derivative_l1",
    "load_shaper",
    "paper_profile",
    "steady_state",
    "top_derivative",
]

#: The paper's run length (s); the profile holds 120 m beyond it.
PAPER_PROFILE_END_S = 65.0

ReferenceMode = Literal["paper-exact", "paper-smoothed"]
REFERENCE_MODES: tuple[str, ...] = ("paper-exact", "paper-smoothed")


# ---------------------------------------------------------------------------------------------
# (a) The paper's printed profile


def paper_profile(t_s: float) -> LongitudinalReference:
    """The paper's H_d, V_d (§5.1) and their derivatives at time t_s ≥ 0, exactly as printed."""
    if not (math.isfinite(t_s) and t_s >= 0.0):
        raise ValueError(f"t_s must be a finite time ≥ 0 s, got {t_s!r}")
    h, hd = paper_altitude(t_s)
    return LongitudinalReference(h, hd, 0.0, 0.0, 0.0, PAPER_V_MPS, 0.0, 0.0, 0.0)


# ---------------------------------------------------------------------------------------------
# Filter constants


def erlang_derivative_l1(n: int, j: int) -> float:
    """‖h⁽ʲ⁾‖₁ = ∫₀^∞ |h⁽ʲ⁾(x)| dx for the unit-bandwidth Erlang density h(x) = xⁿ⁻¹e⁻ˣ/(n−1)!.

    0 ≤ j < n.  Exact: h⁽ʲ⁾ = P_j(x)e⁻ˣ with P_0 = xⁿ⁻¹/(n−1)!, P_{j+1} = P_j′ − P_j; its
    antiderivative is −Q_j e⁻ˣ with Q_j = Σ_k P_j⁽ᵏ⁾, evaluated between the positive
    roots of P_j.  For bandwidth p, ‖h⁽ʲ⁾‖₁ scales as pʲ.
    """
    if not (n >= 1 and 0 <= j < n):
        raise ValueError(f"need n ≥ 1 and 0 ≤ j < n, got n = {n}, j = {j}")
    poly = Polynomial([0.0] * (n - 1) + [1.0 / math.factorial(n - 1)])
    for _ in range(j):
        poly = poly.deriv() - poly
    q = Polynomial([0.0])
    term = poly
    for _ in range(poly.degree() + 1):
        q = q + term
        term = term.deriv()
    raw: object = poly.roots() if poly.degree() > 0 else []
    all_roots: NDArray[np.complex128] = np.asarray(raw, dtype=complex)
    roots = sorted(float(z.real) for z in all_roots if abs(z.imag) < 1e-9 and z.real > 1e-12)
    points = [0.0, *roots]
    antideriv = [-q(x) * math.exp(-x) for x in points] + [0.0]  # −Q e⁻ˣ → 0 at ∞
    return float(sum(abs(b - a) for a, b in itertools.pairwise(antideriv)))


@lru_cache(maxsize=64)
def _discretisation(n: int, p: float, dt: float) -> tuple[tuple[tuple[float, ...], ...],
                                                          tuple[float, ...]]:
    """(Φ, Γ) of z = [r, y, y′, …, y⁽ⁿ⁻¹⁾] with ṙ = w held over dt: z⁺ = Φz + Γw.

    Returned as tuples of floats: a 6×6 product in plain Python is faster than numpy's
    per-call overhead at this size.
    """
    a = np.zeros((n + 2, n + 2))
    # rows/cols 0..n are z; column n+1 is the held input w (augmented for Γ).
    a[0, n + 1] = 1.0  # ṙ = w
    for i in range(1, n):
        a[i, i + 1] = 1.0  # (y⁽ⁱ⁻¹⁾)′ = y⁽ⁱ⁾
    a[n, 0] = p**n
    for j in range(n):
        a[n, 1 + j] = -math.comb(n, j) * p ** (n - j)
    e = expm(a * dt)  # scipy's, remembered on disk (autopilot.model.expm)
    phi = tuple(tuple(float(v) for v in e[i, : n + 1]) for i in range(n + 1))
    gamma = tuple(float(v) for v in e[: n + 1, n + 1])
    return phi, gamma


@lru_cache(maxsize=64)
def _discretisation_arrays(n: int, p: float, dt: float
                           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`_discretisation` as read-only float64 arrays, for the compiled step."""
    phi, gamma = _discretisation(n, p, dt)
    a, g = np.array(phi), np.array(gamma)
    a.flags.writeable = False
    g.flags.writeable = False
    return a, g


# ---------------------------------------------------------------------------------------------
# (b) The shaper


def _positive(name: str, v: float) -> None:
    if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {v!r}")


@dataclass(frozen=True, slots=True)
class AxisShaperConfig:
    """One axis: rate limiter then (s + p)ⁿ prefilter; p is derived from the limits.

    order: n ≥ 2; the axis reports y and its n − 1 derivatives.
    rate_limit: bound on |y′| (units/s), > 0.
    derivative_limits: bounds on |y″| … |y⁽ⁿ⁻¹⁾| (n − 2 values), each > 0.
    bandwidth_max_radps: cap on p (rad/s), > 0.
    name: used in error messages.
    bandwidth_radps (derived): p.  bounds (derived): guaranteed bounds on
    |y′| … |y⁽ⁿ⁾| (the last one is the Lipschitz constant of y⁽ⁿ⁻¹⁾).
    """

    order: int
    rate_limit: float
    derivative_limits: tuple[float, ...]
    bandwidth_max_radps: float
    name: str = "axis"
    bandwidth_radps: float = field(init=False)
    bounds: tuple[float, ...] = field(init=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.order, int) and 2 <= self.order <= 8):
            raise ValueError(f"{self.name}: order must be an integer in [2, 8], got {self.order!r}")
        _positive(f"{self.name}.rate_limit", self.rate_limit)
        _positive(f"{self.name}.bandwidth_max_radps", self.bandwidth_max_radps)
        lims = tuple(float(v) for v in self.derivative_limits)
        if len(lims) != self.order - 2:
            raise ValueError(f"{self.name}: derivative_limits needs {self.order - 2} values "
                             f"(derivatives 2 … {self.order - 1}), got {len(lims)}")
        for k, v in enumerate(lims, start=2):
            _positive(f"{self.name}.derivative_limits[derivative {k}]", v)
        object.__setattr__(self, "derivative_limits", lims)
        n, vr = self.order, self.rate_limit
        c = [erlang_derivative_l1(n, j) for j in range(n)]
        p = self.bandwidth_max_radps
        for k, lim in enumerate(lims, start=2):
            p = min(p, (lim / (vr * c[k - 1])) ** (1.0 / (k - 1)))
        object.__setattr__(self, "bandwidth_radps", p)
        object.__setattr__(self, "bounds", tuple(vr * c[k - 1] * p ** (k - 1)
                                                 for k in range(1, n + 1)))

    @property
    def delay_s(self) -> float:
        """Lag of the output behind a ramp input, n/p (s)."""
        return self.order / self.bandwidth_radps


@dataclass(frozen=True, slots=True)
class AxisShaperState:
    """r: the rate-limited target; y: the output and its derivatives y, y′, …, y⁽ⁿ⁻¹⁾."""

    r: float
    y: tuple[float, ...]


def steady_state(config: AxisShaperConfig, value: float, rate: float = 0.0) -> AxisShaperState:
    """The state in which the axis outputs ``value`` moving at ``rate`` on a steady ramp."""
    if not (math.isfinite(value) and math.isfinite(rate)):
        raise ValueError(f"{config.name}: value and rate must be finite, got {value!r}, {rate!r}")
    if abs(rate) > config.rate_limit:
        raise ValueError(f"{config.name}: |rate| must be ≤ rate_limit = {config.rate_limit:g}, "
                         f"got {rate!r}")
    y = (value, rate) + (0.0,) * (config.order - 2)
    return AxisShaperState(r=value + rate * config.delay_s, y=y)


def _check_step(config: AxisShaperConfig, target: float, dt_s: float) -> None:
    if not math.isfinite(target):
        raise ValueError(f"{config.name}: target must be finite, got {target!r}")
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"{config.name}: dt_s must be a finite number > 0, got {dt_s!r}")


def _check_state(config: AxisShaperConfig, state: AxisShaperState) -> None:
    if len(state.y) != config.order or not all(
        math.isfinite(v) for v in (state.r, *state.y)
    ):
        raise ValueError(f"{config.name}: state must hold {config.order} finite outputs and a "
                         f"finite r, got {state!r}")


def axis_step(config: AxisShaperConfig, state: AxisShaperState, target: float,
              dt_s: float) -> AxisShaperState:
    """Advance one axis by dt_s towards ``target``; pure.

    ValueError on a NaN/inf target, dt ≤ 0, or a state that is not ``config.order``
    finite outputs and a finite r.
    """
    _check_step(config, target, dt_s)
    _check_state(config, state)
    phi, gamma = _discretisation_arrays(config.order, config.bandwidth_radps, dt_s)
    y = np.empty(config.order)
    r = shaper_axis_step(float(state.r), np.array(state.y, dtype=float), float(target),
                         float(dt_s), phi, gamma, config.rate_limit, y)
    return AxisShaperState(r=r, y=tuple(y.tolist()))


def top_derivative(config: AxisShaperConfig, state: AxisShaperState) -> float:
    """y⁽ⁿ⁾ = pⁿ(r − y) − Σ_{j=1}^{n−1} C(n, j) pⁿ⁻ʲ y⁽ʲ⁾, the rate of the highest reported one."""
    n, p = config.order, config.bandwidth_radps
    out = p**n * (state.r - state.y[0])
    for j in range(1, n):
        out -= math.comb(n, j) * p ** (n - j) * state.y[j]
    return out


class AxisShaper:
    """Stateful wrapper of :func:`axis_step`: ``update(target, dt) -> (y, y′, …, y⁽ⁿ⁻¹⁾)``.

    The state is explicit (:attr:`state`) and can be read or replaced; a new
    target may be given at any tick.  A non-finite target or dt raises
    ValueError and leaves the state unchanged.
    """

    __slots__ = ("_dt", "_gamma", "_phi", "_r", "_y", "_y_new", "config")

    def __init__(self, config: AxisShaperConfig, initial_value: float,
                 initial_rate: float = 0.0) -> None:
        self.config = config
        self._dt = -1.0
        self._phi = self._gamma = np.zeros(0)
        self._set(steady_state(config, initial_value, initial_rate))

    def _set(self, state: AxisShaperState) -> None:
        # Held as a float and arrays the compiled step works on in place.
        self._r = float(state.r)
        self._y = np.array(state.y, dtype=float)
        self._y_new = np.empty_like(self._y)

    @property
    def state(self) -> AxisShaperState:
        """The current state (an immutable copy)."""
        return AxisShaperState(r=self._r, y=tuple(self._y.tolist()))

    @state.setter
    def state(self, value: AxisShaperState) -> None:
        _check_state(self.config, value)
        self._set(value)

    def output(self) -> tuple[float, ...]:
        """(y, y′, …, y⁽ⁿ⁻¹⁾) now."""
        return tuple(self._y.tolist())

    def reset(self, value: float, rate: float = 0.0) -> None:
        """Jump to the steady ramp through ``value`` at ``rate`` (|rate| ≤ rate_limit)."""
        self._set(steady_state(self.config, value, rate))

    def update(self, target: float, dt_s: float) -> tuple[float, ...]:
        """Advance by dt_s towards target; return (y, y′, …, y⁽ⁿ⁻¹⁾) at the end of the step.

        The same step as :func:`axis_step` (:func:`autopilot.tick.kernel.shaper_axis_step`).
        """
        _check_step(self.config, target, dt_s)
        if dt_s != self._dt:
            cfg = self.config
            self._phi, self._gamma = _discretisation_arrays(cfg.order, cfg.bandwidth_radps,
                                                            dt_s)
            self._dt = dt_s
        self._r = shaper_axis_step(self._r, self._y, float(target), float(dt_s), self._phi,
                                   self._gamma, self.config.rate_limit, self._y_new)
        self._y, self._y_new = self._y_new, self._y
        return tuple(self._y.tolist())


@dataclass(frozen=True, slots=True)
class ShaperParams:
    """Limits of the longitudinal reference (module docstring gives the reasons for the defaults).

    climb_rate_mps (|Ḣ_d|), vertical_accel_mps2 (|Ḧ_d|), vertical_jerk_mps3 (|H_d⁽³⁾|),
    vertical_snap_mps4 (|H_d⁽⁴⁾|), altitude_bandwidth_max_radps;
    airspeed_rate_mps2 (|V̇_d|), airspeed_accel_mps3 (|V̈_d|), airspeed_jerk_mps4 (|V_d⁽³⁾|),
    airspeed_bandwidth_max_radps.  All finite and > 0.
    """

    climb_rate_mps: float = 5.0
    vertical_accel_mps2: float = 2.0
    vertical_jerk_mps3: float = 2.0
    vertical_snap_mps4: float = 3.0
    altitude_bandwidth_max_radps: float = 1.0
    airspeed_rate_mps2: float = 1.5
    airspeed_accel_mps3: float = 1.0
    airspeed_jerk_mps4: float = 2.0
    airspeed_bandwidth_max_radps: float = 2.0

    def __post_init__(self) -> None:
        for name in self.__slots__:
            _positive(name, getattr(self, name))

    def altitude_axis(self) -> AxisShaperConfig:
        """The H_d axis: order 5 (four continuous, bounded derivatives)."""
        return AxisShaperConfig(
            order=5,
            rate_limit=self.climb_rate_mps,
            derivative_limits=(self.vertical_accel_mps2, self.vertical_jerk_mps3,
                               self.vertical_snap_mps4),
            bandwidth_max_radps=self.altitude_bandwidth_max_radps,
            name="altitude",
        )

    def airspeed_axis(self) -> AxisShaperConfig:
        """The V_d axis: order 4 (three continuous, bounded derivatives)."""
        return AxisShaperConfig(
            order=4,
            rate_limit=self.airspeed_rate_mps2,
            derivative_limits=(self.airspeed_accel_mps3, self.airspeed_jerk_mps4),
            bandwidth_max_radps=self.airspeed_bandwidth_max_radps,
            name="airspeed",
        )


def _pack(h: Sequence[float], v: Sequence[float]) -> LongitudinalReference:
    return LongitudinalReference(h[0], h[1], h[2], h[3], h[4], v[0], v[1], v[2], v[3])


class LongitudinalShaper:
    """H_d and V_d shapers together: ``update(h_target_m, v_target_mps, dt_s)``.

    Both targets are checked before either axis moves, so a bad value leaves
    the whole state unchanged.
    """

    __slots__ = ("airspeed", "altitude")

    def __init__(self, params: ShaperParams, h0_m: float, v0_mps: float,
                 h0_rate_mps: float = 0.0, v0_rate_mps2: float = 0.0) -> None:
        self.altitude = AxisShaper(params.altitude_axis(), h0_m, h0_rate_mps)
        self.airspeed = AxisShaper(params.airspeed_axis(), v0_mps, v0_rate_mps2)

    def output(self) -> LongitudinalReference:
        """The reference now."""
        return _pack(self.altitude.output(), self.airspeed.output())

    def update(self, h_target_m: float, v_target_mps: float, dt_s: float) -> LongitudinalReference:
        """Advance both axes by dt_s; return the reference at the end of the step."""
        for name, value in (("h_target_m", h_target_m), ("v_target_mps", v_target_mps)):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        h = self.altitude.update(h_target_m, dt_s)
        v = self.airspeed.update(v_target_mps, dt_s)
        return _pack(h, v)


# ---------------------------------------------------------------------------------------------
# (c) The paper's profile, exact or smoothed


class PaperReference:
    """The paper's scenario reference, ``mode`` "paper-exact" (as printed) or "paper-smoothed".

    ``update(t_s)`` is called once per tick with non-decreasing times from 0.
    "paper-smoothed" feeds paper_profile(t + n/p) to the shaper built from ``params``
    (whose limits the profile respects: slopes 0.5 and 2.5 m/s ≤ climb_rate_mps), so ramps
    come out without lag and the corners with four continuous derivatives.  Both are
    :func:`autopilot.tick.reference.reference_tick` on this object's state vector.
    """

    __slots__ = ("_axes", "_none", "_st", "mode")

    def __init__(self, mode: ReferenceMode = "paper-smoothed",
                 params: ShaperParams | None = None) -> None:
        if mode not in REFERENCE_MODES:
            raise ValueError(f"mode must be one of {REFERENCE_MODES}, got {mode!r}")
        self.mode = mode
        params = params or ShaperParams()
        self._axes = (params.altitude_axis(), params.airspeed_axis())
        self._st = np.zeros(REF.size)
        self._none = np.zeros(SCHED_HEAD + 2)
        if mode == "paper-smoothed":
            self._st[R_MODE] = PAPER_SMOOTHED
            p0 = paper_profile(0.0)
            load_shaper(self._st, params, p0.h_m, p0.v_mps, p0.h_dot_mps, 0.0)
        else:
            self._st[R_MODE] = PAPER_EXACT
        self._tick(0.0, 0.0)

    def _tick(self, t_s: float, dt_s: float) -> None:
        h_cfg, v_cfg = self._axes
        if self.mode == "paper-smoothed" and dt_s > 0.0:
            (phi_h, g_h), (phi_v, g_v) = discretisation(h_cfg, dt_s), discretisation(v_cfg, dt_s)
        else:  # (not stepped: any arrays of the right shapes)
            (phi_h, g_h), (phi_v, g_v) = _UNUSED_H, _UNUSED_V
        reference_tick(self._st, self._none, self._none, phi_h, g_h, phi_v, g_v, t_s, dt_s)

    @property
    def t_s(self) -> float:
        """Time of the last update (s)."""
        return float(self._st[R_T])

    @property
    def altitude_state(self) -> AxisShaperState | None:
        """The state of the shaper's altitude axis behind "paper-smoothed" (None for
        "paper-exact"), for inspection."""
        if self.mode != "paper-smoothed":
            return None
        st = self._st
        return AxisShaperState(r=float(st[R_HR]), y=tuple(st[R_HY:R_HY + 5].tolist()))

    def update(self, t_s: float) -> LongitudinalReference:
        """The reference at time t_s (≥ the previous call's; equal returns the same value)."""
        if not (math.isfinite(t_s) and t_s >= self._st[R_T]):
            raise ValueError(f"t_s must be finite and ≥ the previous time {self.t_s!r} s, "
                             f"got {t_s!r}")
        self._tick(t_s, t_s - float(self._st[R_T]))
        return LongitudinalReference(*self._st[R_OUT:R_OUT + REF_VALUES].tolist())


#: Discretisations for a reference tick that does not step its shaper.
_UNUSED_H = (np.zeros((6, 6)), np.zeros(6))
_UNUSED_V = (np.zeros((5, 5)), np.zeros(5))


def load_shaper(st: NDArray[np.float64], params: ShaperParams, h_m: float, v_mps: float,
                h_rate_mps: float = 0.0, v_rate_mps2: float = 0.0) -> None:
    """Start the shaper of the reference state ``st`` (:data:`autopilot.tick.reference.REF`)
    on the steady ramps through (h_m, h_rate_mps) and (v_mps, v_rate_mps2), with the axes'
    delays and rate limits of ``params``; its output into ``st[out]``."""
    h_cfg, v_cfg = params.altitude_axis(), params.airspeed_axis()
    hs, vs = steady_state(h_cfg, h_m, h_rate_mps), steady_state(v_cfg, v_mps, v_rate_mps2)
    st[R_HR], st[R_HY:R_HY + 5] = hs.r, hs.y
    st[R_VR], st[R_VY:R_VY + 4] = vs.r, vs.y
    st[R_HDELAY], st[R_VDELAY] = h_cfg.delay_s, v_cfg.delay_s
    st[R_HLIM], st[R_VLIM] = h_cfg.rate_limit, v_cfg.rate_limit
    st[R_OUT:R_OUT + 5] = hs.y
    st[R_OUT + 5:R_OUT + REF_VALUES] = vs.y


def discretisation(config: AxisShaperConfig, dt_s: float
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(Φ, Γ) of an axis's step of dt_s (read-only arrays, remembered):
    z = [r, y, y′, …, y⁽ⁿ⁻¹⁾] advances as z⁺ = Φz + Γw with ṙ = w held over dt_s."""
    return _discretisation_arrays(config.order, config.bandwidth_radps, dt_s)
