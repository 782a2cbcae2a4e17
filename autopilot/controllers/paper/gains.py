"""Gains of the two longitudinal laws and the interface they share (docs/model.md#laws).

This module is the laws' plain data: the validated gain objects of CCNTSM
(:class:`CcntsmGains`, paper eq. 9-12) and CNDI (:class:`CndiGains`, paper
eq. 28-29), the guarded inversion of the input matrix G that both laws use
(:class:`InversionGuard`), and the inputs, outputs and protocol every
longitudinal law implements (:class:`LawInputs`, :class:`LawOutput`,
:class:`LongitudinalLaw`).  The algorithms are in :mod:`autopilot.controllers.paper.ccntsm`
and :mod:`autopilot.controllers.paper.cndi`.

Gain conditions (Theorem 1 of the paper and the result of Bhat & Bernstein it
cites) that the constructors enforce, each refused with a message naming it:

* every exponent in the open interval (0, 1);
* the homogeneity recursion a_{i−1} = a_i·a_{i+1} / (2a_{i+1} − a_i) with the
  top exponent a_n = 1 (n = 4 for altitude, 3 for airspeed), to within
  :data:`RECURSION_TOL` so that fractions written as floats pass;
* the polynomials s⁴ + c3 s³ + c2 s² + c1 s + c0 (altitude) and
  s³ + c2 s² + c1 s + c0 (airspeed) Hurwitz (the paper's "degree 5 / 4" are
  typos for 4 / 3), checked by the Routh-Hurwitz inequalities;
* η > 0.

Bhat & Bernstein also need the top fractional exponent close enough to 1
(a ∈ (1 − ε, 1) for some ε that depends on c); that ε is not computable in
closed form and is not checked.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from autopilot.tick.kernel import GUARD, guard_gain

__all__ = [
    "FLYWING_GUARD",
    "PAPER_A_H",
    "PAPER_A_V",
    "PAPER_CCNTSM_GAINS",
    "PAPER_CNDI_GAINS",
    "PAPER_C_H",
    "PAPER_C_V",
    "PAPER_ETA_H",
    "PAPER_ETA_V",
    "PAPER_EXACT_GUARD",
    "PAPER_K_H",
    "PAPER_K_V",
    "RECURSION_TOL",
    "CcntsmGains",
    "CndiGains",
    "InverseGain",
    "InversionGuard",
    "LawDiagnostics",
    "LawInputs",
    "LawOutput",
    "LongitudinalLaw",
    "bhat_bernstein_exponents",
    "check_bhat_bernstein",
    "check_hurwitz",
    "saturation_side",
]

# ---------------------------------------------------------------------------------------------
# Paper values (§5), lowest derivative first: index i multiplies sig(e⁽ⁱ⁾)^a_i.

#: Altitude exponents a_h0 … a_h3.
PAPER_A_H: tuple[float, float, float, float] = (9 / 13, 3 / 4, 9 / 11, 9 / 10)
#: Airspeed exponents a_v0 … a_v2.
PAPER_A_V: tuple[float, float, float] = (4 / 7, 2 / 3, 4 / 5)
#: Altitude sliding coefficients c_h0 … c_h3: s⁴ + 8s³ + 24s² + 32s + 16 = (s + 2)⁴.
PAPER_C_H: tuple[float, float, float, float] = (16.0, 32.0, 24.0, 8.0)
#: Airspeed sliding coefficients c_v0 … c_v2: s³ + 12s² + 48s + 64 = (s + 4)³.
PAPER_C_V: tuple[float, float, float] = (64.0, 48.0, 12.0)
#: Switching gains of u̇_n = −η sign(s), in m/s⁵ (altitude) and m/s⁴ (airspeed).
PAPER_ETA_H = 1.0
PAPER_ETA_V = 1.0
#: CNDI gains k_h0 … k_h3 and k_v0 … k_v2 (paper eq. 29): the same (s + 2)⁴ and (s + 4)³.
PAPER_K_H: tuple[float, float, float, float] = (16.0, 32.0, 24.0, 8.0)
PAPER_K_V: tuple[float, float, float] = (64.0, 48.0, 12.0)

#: Absolute tolerance of the exponent recursion check (9/13 typed as 0.692307692 passes).
RECURSION_TOL = 1e-6


# ---------------------------------------------------------------------------------------------
# Gain conditions


def _finite_tuple(name: str, values: Sequence[float], length: int) -> tuple[float, ...]:
    if len(values) != length:
        raise ValueError(f"{name} must have {length} entries (lowest derivative first), "
                         f"got {len(values)}")
    out = tuple(float(v) for v in values)
    for i, v in enumerate(out):
        if not math.isfinite(v):
            raise ValueError(f"{name}[{i}] must be finite, got {v!r}")
    return out


def check_bhat_bernstein(name: str, exponents: Sequence[float], tol: float = RECURSION_TOL) -> None:
    """Raise ValueError unless the exponents (lowest derivative first) satisfy the theorem.

    Conditions, checked in this order: each exponent in (0, 1); then, with the
    top exponent a_n = 1 appended, a_{i−1} = a_i·a_{i+1}/(2a_{i+1} − a_i) for
    i = n−1 … 1 to within ``tol`` (absolute).
    """
    a = [float(v) for v in exponents]
    for i, ai in enumerate(a):
        if not (0.0 < ai < 1.0):
            raise ValueError(f"{name}{i} = {ai!r}: every exponent must lie in the open interval "
                             "(0, 1)")
    full = [*a, 1.0]
    n = len(a)
    for i in range(n - 1, 0, -1):
        expected = full[i] * full[i + 1] / (2.0 * full[i + 1] - full[i])
        if abs(full[i - 1] - expected) > tol:
            raise ValueError(
                f"{name}: Bhat–Bernstein recursion a_(i−1) = a_i·a_(i+1)/(2a_(i+1) − a_i) "
                f"(top exponent a_{n} = 1) fails at i = {i}: {name}{i - 1} = {full[i - 1]!r} "
                f"but it must be {expected!r} (tolerance {tol:g})"
            )


def bhat_bernstein_exponents(a_top: float, n: int) -> tuple[float, ...]:
    """The n exponents a_0 … a_{n−1} (lowest first) generated from a_{n−1} = a_top by the recursion.

    ``n`` is 4 for altitude, 3 for airspeed; a_n = 1 is implied.  Raises
    ValueError when a_top is not in (0, 1).  The result always lies in (0, 1):
    if 0 < a_i < a_{i+1} then 2a_{i+1} − a_i > a_{i+1}, so 0 < a_{i−1} < a_i.
    """
    if n < 1:
        raise ValueError(f"n must be ≥ 1, got {n}")
    if not (math.isfinite(a_top) and 0.0 < a_top < 1.0):
        raise ValueError(f"a_top must lie in the open interval (0, 1), got {a_top!r}")
    full = [0.0] * (n + 1)
    full[n] = 1.0
    full[n - 1] = a_top
    for i in range(n - 1, 0, -1):
        full[i - 1] = full[i] * full[i + 1] / (2.0 * full[i + 1] - full[i])
    return tuple(full[:n])


def _poly_text(c: Sequence[float]) -> str:
    n = len(c)
    terms = [f"s^{n}"] + [f"{c[i]:g} s^{i}" if i > 0 else f"{c[0]:g}" for i in range(n - 1, -1, -1)]
    return " + ".join(terms).replace("s^1", "s")


def check_hurwitz(name: str, coeffs: Sequence[float]) -> None:
    """Raise ValueError unless sⁿ + c_{n−1}sⁿ⁻¹ + … + c_0 is Hurwitz (coeffs lowest first).

    Routh-Hurwitz for monic polynomials of degree 1-4, each inequality its own message:
    degree 3: all c_i > 0 and c2·c1 > c0; degree 4: all c_i > 0, c3·c2 > c1 and
    c3·c2·c1 > c1² + c3²·c0.
    """
    c = [float(v) for v in coeffs]
    n = len(c)
    if not 1 <= n <= 4:
        raise ValueError(f"{name}: only degrees 1-4 are supported, got {n}")
    poly = _poly_text(c)
    for i, ci in enumerate(c):
        if not ci > 0.0:
            raise ValueError(f"{name}: {poly} is not Hurwitz: every coefficient must be > 0, "
                             f"but {name}{i} = {ci!r}")
    if n == 3 and not c[2] * c[1] > c[0]:
        raise ValueError(f"{name}: {poly} is not Hurwitz: need c2·c1 > c0 "
                         f"({c[2] * c[1]:g} ≤ {c[0]:g})")
    if n == 4:
        c0, c1, c2, c3 = c
        if not c3 * c2 > c1:
            raise ValueError(f"{name}: {poly} is not Hurwitz: need c3·c2 > c1 "
                             f"({c3 * c2:g} ≤ {c1:g})")
        if not c3 * c2 * c1 > c1 * c1 + c3 * c3 * c0:
            raise ValueError(f"{name}: {poly} is not Hurwitz: need c3·c2·c1 > c1² + c3²·c0 "
                             f"({c3 * c2 * c1:g} ≤ {c1 * c1 + c3 * c3 * c0:g})")
    # n == 2: both positive suffices; n == 1: c0 > 0.


# ---------------------------------------------------------------------------------------------
# Gain objects


@dataclass(frozen=True, slots=True)
class CcntsmGains:
    """CCNTSM gains (paper eq. 9-12), lowest derivative first; defaults are the paper's §5.

    a_h: altitude exponents a_h0 … a_h3 (on e_h, ė_h, ë_h, e⃛_h), each in (0, 1).
    a_v: airspeed exponents a_v0 … a_v2 (on e_v, ė_v, ë_v), each in (0, 1).
    c_h: coefficients c_h0 … c_h3 (1/s⁴ … 1/s, times the powers of the errors); the
        polynomial s⁴ + c_h3 s³ + c_h2 s² + c_h1 s + c_h0 must be Hurwitz.
    c_v: coefficients c_v0 … c_v2; s³ + c_v2 s² + c_v1 s + c_v0 must be Hurwitz.
    eta_h: switching gain of u̇_hn = −η_h sign(s_h) (m/s⁵), > 0.
    eta_v: switching gain of u̇_vn = −η_v sign(s_v) (m/s⁴), > 0.
    """

    a_h: tuple[float, ...] = PAPER_A_H
    a_v: tuple[float, ...] = PAPER_A_V
    c_h: tuple[float, ...] = PAPER_C_H
    c_v: tuple[float, ...] = PAPER_C_V
    eta_h: float = PAPER_ETA_H
    eta_v: float = PAPER_ETA_V

    def __post_init__(self) -> None:
        for name, length in (("a_h", 4), ("a_v", 3), ("c_h", 4), ("c_v", 3)):
            object.__setattr__(self, name, _finite_tuple(name, getattr(self, name), length))
        check_bhat_bernstein("a_h", self.a_h)
        check_bhat_bernstein("a_v", self.a_v)
        check_hurwitz("c_h", self.c_h)
        check_hurwitz("c_v", self.c_v)
        for name in ("eta_h", "eta_v"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")

    @classmethod
    def from_top_exponents(
        cls,
        a_h_top: float = PAPER_A_H[-1],
        a_v_top: float = PAPER_A_V[-1],
        *,
        c_h: Sequence[float] = PAPER_C_H,
        c_v: Sequence[float] = PAPER_C_V,
        eta_h: float = PAPER_ETA_H,
        eta_v: float = PAPER_ETA_V,
    ) -> CcntsmGains:
        """Gains whose exponents are generated by the recursion from the top ones (a_h3, a_v2)."""
        return cls(
            a_h=bhat_bernstein_exponents(a_h_top, 4),
            a_v=bhat_bernstein_exponents(a_v_top, 3),
            c_h=tuple(c_h),
            c_v=tuple(c_v),
            eta_h=eta_h,
            eta_v=eta_v,
        )


@dataclass(frozen=True, slots=True)
class CndiGains:
    """CNDI gains (paper eq. 28-29), lowest derivative first; defaults are the paper's.

    k_h: k_h0 … k_h3 on e_h, ê̇_h, ê̈_h, ê⃛_h; s⁴ + k_h3 s³ + … + k_h0 must be Hurwitz
        (it is the closed-loop polynomial of e_h when the estimates are exact).
    k_v: k_v0 … k_v2 on e_v, ê̇_v, ê̈_v; s³ + k_v2 s² + k_v1 s + k_v0 must be Hurwitz.
    """

    k_h: tuple[float, ...] = PAPER_K_H
    k_v: tuple[float, ...] = PAPER_K_V

    def __post_init__(self) -> None:
        for name, length in (("k_h", 4), ("k_v", 3)):
            object.__setattr__(self, name, _finite_tuple(name, getattr(self, name), length))
        check_hurwitz("k_h", self.k_h)
        check_hurwitz("k_v", self.k_v)


# ---------------------------------------------------------------------------------------------
# Guarded inversion of G


@dataclass(frozen=True, slots=True)
class InverseGain:
    """The 2×2 map K with [δe, δt]ᵀ = K·[r_h, r_v]ᵀ used this tick, and why.

    k11 (rad per m/s⁴), k12 (rad per m/s³), k21 (1 per m/s⁴), k22 (1 per m/s³).
    det_g: det G (m/s⁴·m/s³ per rad).  det_scaled: det of the scaled matrix
    M = N·G·W (dimensionless, see :class:`InversionGuard`).  guard_active: the
    regularised (damped least-squares) inverse was used instead of G⁻¹.
    """

    k11: float
    k12: float
    k21: float
    k22: float
    det_g: float
    det_scaled: float
    guard_active: bool


@dataclass(frozen=True, slots=True)
class InversionGuard:
    """How both laws invert G = [[g11, g12], [g21, g22]] (m/s⁴ per rad, m/s⁴; m/s³ per rad, m/s³).

    G is singular where δT → 0 (g12, g22 ∝ δT, docs/model.md#error-dynamics), where the exact
    inverse asks for unbounded δt.  The guard works on the scaled matrix

        M = N·G·W,  N = diag(1/h_scale, 1/v_scale),  W = diag(elevator_scale, throttle_scale),

    which is dimensionless and O(1) for this aircraft in normal flight.  When
    |det M| ≥ det_min the plain inverse G⁻¹ is used (paper-exact).  Below it the
    laws use the damped least-squares inverse

        [δe, δt]ᵀ = W·Mᵀ(M·Mᵀ + λ²I)⁻¹·N·r,   λ² = damping²·(1 − (|det M|/det_min)²),

    which equals G⁻¹ at the threshold (commands stay continuous when the guard
    engages), and whose scaled output is bounded by |N·r| / (2λ) as det M → 0.
    With det_min = 0 (:data:`PAPER_EXACT_GUARD`) the guard engages only where
    G⁻¹ does not exist (det G = 0 exactly, or a non-finite inverse), then with
    λ = damping, so that even the paper-exact law never returns inf or NaN; it
    is flagged in the diagnostics.

    det_min: threshold on |det M| (dimensionless), in [0, 1).
    damping: λ at det M = 0 (dimensionless), > 0.
    elevator_scale_rad, throttle_scale: input scales W (rad, -), > 0: the
        actuator travel one unit of scaled input stands for.
    h_scale_mps4, v_scale_mps3: output scales N (m/s⁴, m/s³), > 0: orders of
        |g11|·elevator_scale and |g22|·throttle_scale at trim.
    """

    det_min: float = 0.0
    damping: float = 0.2
    elevator_scale_rad: float = math.radians(25.0)
    throttle_scale: float = 1.0
    h_scale_mps4: float = 1.0e3
    v_scale_mps3: float = 1.0e4

    def __post_init__(self) -> None:
        if not (math.isfinite(self.det_min) and 0.0 <= self.det_min < 1.0):
            raise ValueError(f"det_min must lie in [0, 1), got {self.det_min!r}")
        for name in ("damping", "elevator_scale_rad", "throttle_scale", "h_scale_mps4",
                     "v_scale_mps3"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")

    def vector(self) -> NDArray[np.float64]:
        """The parameters in the layout :func:`autopilot.tick.kernel.guard_gain` reads."""
        return GUARD.pack(**{name: getattr(self, name) for name in GUARD.offset})

    def gain(self, g11: float, g12: float, g21: float, g22: float) -> InverseGain:
        """The inverse map K for this G (:func:`autopilot.tick.kernel.guard_gain`)."""
        return InverseGain(*guard_gain(float(g11), float(g12), float(g21), float(g22),
                                       self.vector()))


#: The paper's gains (§5) as ready-made objects.
PAPER_CCNTSM_GAINS = CcntsmGains()
PAPER_CNDI_GAINS = CndiGains()

#: The paper's inversion: plain G⁻¹; the damped inverse only where G⁻¹ does not exist.
PAPER_EXACT_GUARD = InversionGuard(det_min=0.0)
#: flywing default: damped inverse below |det M| = 0.05 (at 25 m/s level: δT below ≈ 0.021
#: with the printed drag, ≈ 0.026 with the book drag; trim δT is 0.54 / 0.33).
FLYWING_GUARD = InversionGuard(det_min=0.05)


# ---------------------------------------------------------------------------------------------
# The interface shared by the longitudinal laws


def saturation_side(commanded: float, lower: float, upper: float) -> int:
    """+1 if ``commanded`` is at or above ``upper``, −1 if at or below ``lower``, else 0.

    Use it on the previous tick's command to fill :attr:`LawInputs.elevator_sat`
    and :attr:`LawInputs.throttle_sat`.
    """
    if commanded >= upper:
        return 1
    if commanded <= lower:
        return -1
    return 0


@dataclass(frozen=True, slots=True)
class LawInputs:
    """Everything a longitudinal law needs at one tick, as plain floats (SI units).

    The errors are e_h = H − H_d and e_v = V − V_d with their estimated
    derivatives (from the HSMO or the ESO).  f1 and f2 already include −H_d⁽⁴⁾ and
    −V_d⁽³⁾ (the caller subtracts them); G = [[g11, g12], [g21, g22]] from the Lie
    derivatives.  prev_elevator_rad / prev_throttle are the controls applied over
    the previous tick (after limits); None on the first tick.  elevator_sat /
    throttle_sat say whether that applied control sat at a limit (+1 upper, −1
    lower, 0 free; see :func:`saturation_side`), for CCNTSM's anti-windup.
    """

    e_h_m: float
    e_h_dot_mps: float
    e_h_ddot_mps2: float
    e_h_dddot_mps3: float
    e_v_mps: float
    e_v_dot_mps2: float
    e_v_ddot_mps3: float
    f1_mps4: float
    f2_mps3: float
    g11: float
    g12: float
    g21: float
    g22: float
    d_h_hat_mps4: float
    d_v_hat_mps3: float
    dt_s: float
    prev_elevator_rad: float | None = None
    prev_throttle: float | None = None
    elevator_sat: int = 0
    throttle_sat: int = 0

    def check(self) -> None:
        """Raise ValueError naming the first non-finite value, a bad dt_s or saturation flag.

        Cheap enough for every tick: one sum decides in the common case.
        """
        total = (self.e_h_m + self.e_h_dot_mps + self.e_h_ddot_mps2 + self.e_h_dddot_mps3
                 + self.e_v_mps + self.e_v_dot_mps2 + self.e_v_ddot_mps3 + self.f1_mps4
                 + self.f2_mps3 + self.g11 + self.g12 + self.g21 + self.g22
                 + self.d_h_hat_mps4 + self.d_v_hat_mps3)
        if not math.isfinite(total):
            for name in self.__slots__:
                v = getattr(self, name)
                if isinstance(v, float) and not math.isfinite(v):
                    raise ValueError(f"law input {name} must be finite, got {v!r}")
            raise ValueError("law inputs too large: their sum overflows")
        if not (math.isfinite(self.dt_s) and self.dt_s > 0.0):
            raise ValueError(f"dt_s must be a finite number > 0, got {self.dt_s!r}")
        if self.elevator_sat not in (-1, 0, 1) or self.throttle_sat not in (-1, 0, 1):
            raise ValueError("elevator_sat and throttle_sat must be −1, 0 or +1, got "
                             f"{self.elevator_sat!r}, {self.throttle_sat!r}")
        for name in ("prev_elevator_rad", "prev_throttle"):
            v = getattr(self, name)
            if v is not None and not math.isfinite(v):
                raise ValueError(f"{name} must be finite or None, got {v!r}")


@dataclass(frozen=True, slots=True)
class LawDiagnostics:
    """What a law computed on the way (SI units).

    s_h (m/s⁴), s_v (m/s³): the sliding variables of eq. 9 (0 for CNDI).
    u_heq (m/s⁴), u_veq (m/s³): the equivalent-control terms (CNDI: f + D̂ + u_1).
    u_hn, u_vn: the switching integrators' values used in this tick's command (0 for CNDI).
    det_g: det G; det_scaled: det of the scaled G (see :class:`InversionGuard`).
    guard_active: the regularised inverse was used.
    hold_h, hold_v: anti-windup stopped the u_n integrator this tick (conditional
        integration or the |u_n| bound).
    """

    s_h: float
    s_v: float
    u_heq: float
    u_veq: float
    u_hn: float
    u_vn: float
    det_g: float
    det_scaled: float
    guard_active: bool
    hold_h: bool = False
    hold_v: bool = False


@dataclass(frozen=True, slots=True)
class LawOutput:
    """The law's commands before any actuator limit: δe (rad), δt (-), and its diagnostics."""

    elevator_rad: float
    throttle: float
    diagnostics: LawDiagnostics


StateT = TypeVar("StateT")


class LongitudinalLaw(Protocol[StateT]):
    """The object form of CCNTSM's and CNDI's law step, for tests and analysis.

    Not the controller interface: a controller that flies is registered in
    :mod:`autopilot.controllers` (see :mod:`autopilot.controllers.base`); the paper's
    schemes fly through the compiled :func:`autopilot.tick.kernel.scheme_tick`,
    which these objects call step for step.  ``compute`` is pure: the same inputs
    and state give the same output and new state.
    """

    @property
    def name(self) -> str:
        """Short name used in results ("ccntsm", "cndi")."""
        ...

    def initial_state(self) -> StateT:
        """The law's state before the first tick."""
        ...

    def compute(self, inputs: LawInputs, state: StateT) -> tuple[LawOutput, StateT]:
        """Commands for this tick and the state for the next one."""
        ...
