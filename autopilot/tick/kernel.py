"""The per-tick arithmetic of the control code, compiled once with numba.

This module is the *only* implementation of the HSMO and ESO steps, the
guarded inversion of G, the CCNTSM and CNDI laws, the lateral hold and the
reference shaper's step (and it compiles the generated f/G unchanged): the
classes and functions in :mod:`~autopilot.controllers.paper.hsmo`,
:mod:`~autopilot.controllers.paper.eso`, :mod:`~autopilot.controllers.paper.gains`,
:mod:`~autopilot.controllers.paper.ccntsm`, :mod:`~autopilot.controllers.paper.cndi`,
:mod:`~autopilot.controllers.lateral` and :mod:`~autopilot.guidance.shaping`
validate their inputs and call these functions, and :func:`scheme_tick`
composes them into one call per control tick for
:class:`~autopilot.controllers.paper.scheme.Scheme`.

Why compiled: in CPython the arithmetic of one tick (the generated f/G, two
observers, the law) is about 18 µs of float operations, four JSBSim steps;
compiled it is well under a microsecond and the call itself dominates
(``benchmarks/bench_parts.py``).  The functions are plain Python on floats
and 1-D float64 arrays (no objects), so the same source runs interpreted
when numba is absent or disabled with ``NUMBA_DISABLE_JIT=1`` — the results
agree (``tests/test_kernel.py`` flies both and compares).  Compiled code is
cached on disk (``cache=True``): the first flight on a machine compiles for a
few seconds, later processes load the cache.  Loading that cache still costs a
process numba's import and CPU-target initialisation (1.3–2.5 s); so the same
functions are also compiled ahead of time into an extension module
(:mod:`autopilot.aot.native`), which, once built, this module uses instead of numba
— without importing it (:data:`COMPILED` says which path is in use).

Operations are written in the same order as the interpreted code they
replaced and numba's default (IEEE, no fast-math) is kept, so the compiled
and interpreted results are bit-for-bit the same on this machine, and the
same as the pure-Python code before the kernel on CPython 3.11 (from 3.12
that code's ``sum()`` of floats was compensated; the kernel adds term by term
on any version).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any, TypeVar, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from autopilot.model.lie_generated import lie_terms as _lie_terms_py
from autopilot.tick import native as _native

F = TypeVar("F", bound=Callable[..., Any])

#: The native module of this source (autopilot.aot.native), or None: then numba's JIT.
_NATIVE = _native.load()
#: How this process runs the kernel: 'native' (compiled ahead of time, no numba imported),
#: 'jit' (numba, cached on disk) or 'interpreted' (NUMBA_DISABLE_JIT=1, or no numba).
COMPILED: str
_compile_any, COMPILED = _native.compiler()


def _compile(fn: F) -> F:
    return cast(F, _compile_any(fn))


#: Whether the per-tick functions are compiled (natively or by numba's JIT).
JIT_AVAILABLE = COMPILED != "interpreted"

Vec = NDArray[np.float64]


# ---------------------------------------------------------------------------------------------
# Named layouts of the flat vectors the compiled functions read and write
#
# numba's compiled functions take plain arrays, not objects; each array's layout is declared
# below once, as named fields with their lengths.  The kernel indexes with the offsets
# (module-level integers: constants to numba, and in this file, so that numba's cache, keyed
# on this file, is rebuilt when a layout changes), and the Python side fills the arrays by
# name with Layout.pack, so the builders and the kernel cannot disagree on where a value sits.


class Layout:
    """Fields (name, length) laid end to end in a 1-D float64 vector."""

    def __init__(self, name: str, fields: Iterable[tuple[str, int]]) -> None:
        self.name = name
        self.offset: dict[str, int] = {}
        self.length: dict[str, int] = {}
        off = 0
        for field, n in fields:
            if field in self.offset:
                raise ValueError(f"{name}: field {field!r} declared twice")
            if n < 1:
                raise ValueError(f"{name}.{field}: length must be ≥ 1, got {n}")
            self.offset[field], self.length[field] = off, n
            off += n
        #: Length of the whole vector.
        self.size = off

    def __getitem__(self, field: str) -> int:
        """The offset of ``field``."""
        return self.offset[field]

    def span(self, field: str) -> slice:
        """The slice of ``field`` in the vector."""
        o = self.offset[field]
        return slice(o, o + self.length[field])

    def pack(self, **values: ArrayLike) -> NDArray[np.float64]:
        """A vector with every field given by name (each exactly once, of its length)."""
        missing = [f for f in self.offset if f not in values]
        extra = [f for f in values if f not in self.offset]
        if missing or extra:
            raise ValueError(f"{self.name}: missing fields {missing}, unknown fields {extra}")
        v = np.empty(self.size)
        for field, value in values.items():
            arr = np.atleast_1d(np.asarray(value, dtype=np.float64))
            if arr.shape != (self.length[field],):
                raise ValueError(f"{self.name}.{field}: need {self.length[field]} value(s), "
                                 f"got shape {arr.shape}")
            v[self.span(field)] = arr
        return v

#: The generated Lie terms (autopilot.model.lie_generated), compiled unchanged.
lie_terms = _compile(_lie_terms_py)

#: SHA-256 of lie_generated.py.  numba's on-disk cache of the functions here is keyed on
#: this file alone, so a compiled scheme_tick would keep an old f/G after lie_generated.py
#: changed; this line changes with it (tools/gen_lie.py rewrites it, tests/test_kernel.py
#: checks it), which invalidates the cache.
LIE_GENERATED_SHA256 = "c91d2b7759f509146504d150140b20ede09187cdc7df89e77b05298230e0e975"


# ---------------------------------------------------------------------------------------------
# Observers


@_compile
def _commit_if_finite(z: Vec, new: Vec) -> bool:
    """Copy ``new`` into ``z`` if every entry is finite; else leave z and return False."""
    n = z.shape[0]
    for i in range(n):
        if not math.isfinite(new[i]):
            return False
    for i in range(n):
        z[i] = new[i]
    return True


@_compile
def hsmo_step(z: Vec, new: Vec, c: Vec, y: float, u_known: float, lam: Vec, exps: Vec,
              coef: Vec, kind: int, substeps: int) -> bool:
    """One HSMO update (see :mod:`autopilot.controllers.paper.hsmo` for the equations).

    z: the n states, advanced in place only if the result is finite (returns
    False and leaves z unchanged otherwise).  new, c: scratch of length n.
    lam[k] = λ_k L^(1/(n−k)), exps[k] = (n−k−1)/(n−k), coef[s] = τˢ/s! (s = 0 … n),
    kind 0 euler / 1 taylor / 2 taylor_full, substeps ≥ 1.
    """
    n = z.shape[0]
    nm1 = n - 1
    for i in range(n):
        new[i] = z[i]
    for _ in range(substeps):
        # Injection terms c_k (v_k = z_(k+1) + c_k); v_(k-1) is the previous v.
        v = y
        for k in range(nm1):
            s = new[k] - v
            if s > 0.0:
                ck = -lam[k] * s ** exps[k]
            elif s < 0.0:
                ck = lam[k] * (-s) ** exps[k]
            else:
                ck = 0.0
            c[k] = ck
            v = new[k + 1] + ck
        s = new[nm1] - v
        c[nm1] = -lam[nm1] if s > 0.0 else (lam[nm1] if s < 0.0 else 0.0)
        tau = coef[1]
        if kind == 0:  # euler
            for k in range(nm1 - 1):
                new[k] += tau * (new[k + 1] + c[k])
            new[nm1 - 1] += tau * (new[nm1] + u_known + c[nm1 - 1])
            new[nm1] += tau * c[nm1]
        else:
            # Ascending k reads only not-yet-updated higher states.
            top = new[nm1] + u_known  # estimate of e^(n−1)
            full = kind == 2
            for k in range(nm1):
                acc = new[k] + tau * c[k]
                for s_ord in range(1, nm1 - k):
                    acc += coef[s_ord] * new[k + s_ord]
                    if full:
                        acc += coef[s_ord + 1] * c[k + s_ord]
                acc += coef[nm1 - k] * top
                if full:
                    acc += coef[n - k] * c[nm1]
                new[k] = acc
            new[nm1] += tau * c[nm1]
    return _commit_if_finite(z, new)


@_compile
def eso_step(z: Vec, new: Vec, y: float, u_known: float, dt_s: float, gains: Vec, phi: Vec,
             gam_y: Vec, gam_u: Vec, kind: int) -> bool:
    """One ESO update (see :mod:`autopilot.controllers.paper.eso`).

    kind 0: Euler with the gains l; kind 1: zero-order hold with the discrete
    matrices phi (n×n, row-major, flattened), gam_y, gam_u.  z is advanced in
    place only if the result is finite (else False, z unchanged); new: scratch.
    """
    n = z.shape[0]
    if kind == 0:
        err = z[0] - y
        for k in range(n - 1):
            new[k] = z[k] + dt_s * (z[k + 1] - gains[k] * err)
        new[n - 2] += dt_s * u_known
        new[n - 1] = z[n - 1] - dt_s * gains[n - 1] * err
    else:
        for k in range(n):
            acc = gam_y[k] * y + gam_u[k] * u_known
            for j in range(n):
                acc += phi[k * n + j] * z[j]
            new[k] = acc
    return _commit_if_finite(z, new)


# ---------------------------------------------------------------------------------------------
# Guarded inversion of G and the two laws

#: A guard's parameters (:meth:`autopilot.controllers.paper.gains.InversionGuard.vector`).
GUARD = Layout("guard", (("det_min", 1), ("damping", 1), ("elevator_scale_rad", 1),
                         ("throttle_scale", 1), ("h_scale_mps4", 1), ("v_scale_mps3", 1)))
_G_DET_MIN, _G_DAMPING, _G_WE = GUARD["det_min"], GUARD["damping"], GUARD["elevator_scale_rad"]
_G_WT, _G_NH, _G_NV = GUARD["throttle_scale"], GUARD["h_scale_mps4"], GUARD["v_scale_mps3"]


@_compile
def guard_gain(g11: float, g12: float, g21: float, g22: float, gp: Vec
               ) -> tuple[float, float, float, float, float, float, bool]:
    """(k11, k12, k21, k22, det G, det M, guard active): see
    :class:`~autopilot.controllers.paper.gains.InversionGuard`.

    gp: the :data:`GUARD` layout.
    """
    det_min, damping, we, wt = gp[_G_DET_MIN], gp[_G_DAMPING], gp[_G_WE], gp[_G_WT]
    det = g11 * g22 - g12 * g21
    nh, nv = 1.0 / gp[_G_NH], 1.0 / gp[_G_NV]
    m11, m12, m21, m22 = nh * g11 * we, nh * g12 * wt, nv * g21 * we, nv * g22 * wt
    det_m = m11 * m22 - m12 * m21
    ad = abs(det_m)
    if ad >= det_min and det != 0.0:
        inv = 1.0 / det
        k11, k12, k21, k22 = g22 * inv, -g12 * inv, -g21 * inv, g11 * inv
        if math.isfinite(abs(k11) + abs(k12) + abs(k21) + abs(k22)):
            return k11, k12, k21, k22, det, det_m, False
        lam2 = damping * damping
    else:
        ratio = ad / det_min if det_min > 0.0 else 0.0
        lam2 = damping * damping * (1.0 - ratio * ratio)  # > 0: ratio < 1
    # Damped least squares: ũ = Mᵀ A⁻¹ r̃, A = M Mᵀ + λ² I (symmetric 2×2).
    a11 = m11 * m11 + m12 * m12 + lam2
    a12 = m11 * m21 + m12 * m22
    a22 = m21 * m21 + m22 * m22 + lam2
    inv_a = 1.0 / (a11 * a22 - a12 * a12)  # ≥ λ⁴ > 0
    b11, b12, b22 = a22 * inv_a, -a12 * inv_a, a11 * inv_a
    # K = W Mᵀ A⁻¹ N
    k11 = we * (m11 * b11 + m21 * b12) * nh
    k12 = we * (m11 * b12 + m21 * b22) * nv
    k21 = wt * (m12 * b11 + m22 * b12) * nh
    k22 = wt * (m12 * b12 + m22 * b22) * nv
    return k11, k12, k21, k22, det, det_m, True


@_compile
def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@_compile
def _pushes(delta: float, side: float) -> bool:
    """True when a change ``delta`` of a command moves it further into the limit ``side``."""
    return side != 0.0 and delta * side > 0.0


#: CCNTSM's parameters (:func:`autopilot.controllers.paper.ccntsm.ccntsm_params`):
#: exponents and gains of
#: both channels, switching gains, sliding evaluated with the previous control (1/0),
#: conditional integration (1/0), the u_n bounds, then the guard.
CCNTSM = Layout("ccntsm", (
    ("a_h", 4), ("c_h", 4), ("a_v", 3), ("c_v", 3), ("eta_h", 1), ("eta_v", 1),
    ("sliding_previous", 1), ("conditional_integration", 1), ("u_hn_max_mps4", 1),
    ("u_vn_max_mps3", 1), ("guard", GUARD.size)))
CCNTSM_SIZE = CCNTSM.size
_C_AH, _C_CH, _C_AV, _C_CV = CCNTSM["a_h"], CCNTSM["c_h"], CCNTSM["a_v"], CCNTSM["c_v"]
_C_ETA_H, _C_ETA_V = CCNTSM["eta_h"], CCNTSM["eta_v"]
_C_PREV, _C_COND = CCNTSM["sliding_previous"], CCNTSM["conditional_integration"]
_C_UHN_MAX, _C_UVN_MAX = CCNTSM["u_hn_max_mps4"], CCNTSM["u_vn_max_mps3"]
_C_GUARD = CCNTSM["guard"]


@_compile
def ccntsm_compute(
    e_h: float, eh1: float, eh2: float, eh3: float, e_v: float, ev1: float, ev2: float,
    f1: float, f2: float, g11: float, g12: float, g21: float, g22: float, d_h: float,
    d_v: float, dt_s: float, has_prev: bool, prev_e: float, prev_t: float, sat_e: float,
    sat_t: float, u_hn: float, u_vn: float, lp: Vec,
) -> tuple[float, float, float, float, float, float, float, float, bool, bool, bool, float,
           float]:
    """CCNTSM, paper eq. 9-12 (see :mod:`autopilot.controllers.paper.ccntsm`).

    Returns (δe, δt, s_h, s_v, u_heq, u_veq, det G, det M, guard active, hold_h,
    hold_v, next u_hn, next u_vn).
    """
    cs = math.copysign
    a, c = _C_AH, _C_CH
    u_heq = (lp[c] * cs(abs(e_h) ** lp[a], e_h)
             + lp[c + 1] * cs(abs(eh1) ** lp[a + 1], eh1)
             + lp[c + 2] * cs(abs(eh2) ** lp[a + 2], eh2)
             + lp[c + 3] * cs(abs(eh3) ** lp[a + 3], eh3)
             + f1 + d_h)
    a, c = _C_AV, _C_CV
    u_veq = (lp[c] * cs(abs(e_v) ** lp[a], e_v)
             + lp[c + 1] * cs(abs(ev1) ** lp[a + 1], ev1)
             + lp[c + 2] * cs(abs(ev2) ** lp[a + 2], ev2)
             + f2 + d_v)
    k11, k12, k21, k22, det_g, det_m, guard = guard_gain(g11, g12, g21, g22, lp[_C_GUARD:])
    r_h = -u_heq + u_hn
    r_v = -u_veq + u_vn
    de = k11 * r_h + k12 * r_v
    dt_cmd = k21 * r_h + k22 * r_v

    if lp[_C_PREV] != 0.0 and has_prev:
        ue, ut = prev_e, prev_t
    else:
        ue, ut = de, dt_cmd
    s_h = u_heq + g11 * ue + g12 * ut
    s_v = u_veq + g21 * ue + g22 * ut

    du_h = -lp[_C_ETA_H] * _sign(s_h) * dt_s
    du_v = -lp[_C_ETA_V] * _sign(s_v) * dt_s
    hold_h = hold_v = False
    if lp[_C_COND] != 0.0:
        if _pushes(k11 * du_h, sat_e) or _pushes(k21 * du_h, sat_t):
            du_h, hold_h = 0.0, True
        if _pushes(k12 * du_v, sat_e) or _pushes(k22 * du_v, sat_t):
            du_v, hold_v = 0.0, True
    new_h = u_hn + du_h
    new_v = u_vn + du_v
    if abs(new_h) > lp[_C_UHN_MAX]:
        new_h, hold_h = math.copysign(lp[_C_UHN_MAX], new_h), True
    if abs(new_v) > lp[_C_UVN_MAX]:
        new_v, hold_v = math.copysign(lp[_C_UVN_MAX], new_v), True
    return de, dt_cmd, s_h, s_v, u_heq, u_veq, det_g, det_m, guard, hold_h, hold_v, new_h, new_v


#: CNDI's parameters (:func:`autopilot.controllers.paper.cndi.cndi_params`): gains, then the guard.
CNDI = Layout("cndi", (("k_h", 4), ("k_v", 3), ("guard", GUARD.size)))
CNDI_SIZE = CNDI.size
_K_H, _K_V, _K_GUARD = CNDI["k_h"], CNDI["k_v"], CNDI["guard"]


@_compile
def cndi_compute(
    e_h: float, eh1: float, eh2: float, eh3: float, e_v: float, ev1: float, ev2: float,
    f1: float, f2: float, g11: float, g12: float, g21: float, g22: float, d_h: float,
    d_v: float, kp: Vec,
) -> tuple[float, float, float, float, float, float, bool]:
    """CNDI, paper eq. 28-29 (see :mod:`autopilot.controllers.paper.cndi`).

    Returns (δe, δt, u_heq, u_veq, det G, det M, guard active).
    """
    h, v = _K_H, _K_V
    u_h1 = kp[h] * e_h + kp[h + 1] * eh1 + kp[h + 2] * eh2 + kp[h + 3] * eh3
    u_v1 = kp[v] * e_v + kp[v + 1] * ev1 + kp[v + 2] * ev2
    u_heq = f1 + d_h + u_h1
    u_veq = f2 + d_v + u_v1
    k11, k12, k21, k22, det_g, det_m, guard = guard_gain(g11, g12, g21, g22, kp[_K_GUARD:])
    de = -(k11 * u_heq + k12 * u_veq)
    dt_cmd = -(k21 * u_heq + k22 * u_veq)
    return de, dt_cmd, u_heq, u_veq, det_g, det_m, guard


# ---------------------------------------------------------------------------------------------
# Reference shaping (autopilot.guidance.shaping)


@_compile
def shaper_axis_step(r: float, y: Vec, target: float, dt_s: float, phi: NDArray[np.float64],
                     gamma: Vec, rate_limit: float, y_new: Vec) -> float:
    """One step of a reference axis: rate limiter, then the (s + p)ⁿ prefilter held over dt_s.

    z = [r, y, y′, …, y⁽ⁿ⁻¹⁾] advances as z⁺ = Φz + Γw with the limited rate w;
    writes the new outputs to ``y_new`` and returns the new r (see
    :func:`autopilot.guidance.shaping.axis_step`; inputs are not checked here).
    """
    w = (target - r) / dt_s
    limited = abs(w) > rate_limit
    if limited:
        w = math.copysign(rate_limit, w)
    n = y.shape[0]
    for i in range(n):
        row = phi[i + 1]
        acc = 0.0 + row[0] * r
        for j in range(n):
            acc += row[j + 1] * y[j]
        y_new[i] = acc + gamma[i + 1] * w
    return r + w * dt_s if limited else target  # land exactly on a reachable target


# ---------------------------------------------------------------------------------------------
# Lateral hold (not part of the paper; autopilot.controllers.lateral)

#: The lateral hold's gains (:meth:`autopilot.controllers.lateral.LateralGains.vector`).
LATERAL = Layout("lateral", tuple((name, 1) for name in (
    "k_phi", "k_p_s", "k_psi", "bank_limit_rad", "k_r_s", "k_beta", "aileron_limit_rad",
    "rudder_limit_rad", "v_min_mps", "g_mps2")))
_L_K_PHI, _L_K_P, _L_K_PSI, _L_BANK = (LATERAL["k_phi"], LATERAL["k_p_s"], LATERAL["k_psi"],
                                       LATERAL["bank_limit_rad"])
_L_K_R, _L_K_BETA, _L_AIL, _L_RUD = (LATERAL["k_r_s"], LATERAL["k_beta"],
                                     LATERAL["aileron_limit_rad"], LATERAL["rudder_limit_rad"])
_L_V_MIN, _L_G = LATERAL["v_min_mps"], LATERAL["g_mps2"]


@_compile
def wrap_pi(angle_rad: float) -> float:
    """The angle in [−π, π)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


@_compile
def _clip(x: float, lo: float, hi: float) -> tuple[float, float]:
    """x within [lo, hi], and the side it was clipped at (+1.0, −1.0, 0.0)."""
    if x > hi:
        return hi, 1.0
    if x < lo:
        return lo, -1.0
    return x, 0.0


@_compile
def lateral_law(phi_rad: float, p_radps: float, r_radps: float, v_mps: float, psi_rad: float,
                has_heading: bool, heading_cmd_rad: float, beta_rad: float, theta_rad: float,
                lg: Vec) -> tuple[float, float, float, float, bool, bool]:
    """(aileron, rudder, φ_cmd, heading error, aileron saturated, rudder saturated).

    See :func:`autopilot.controllers.lateral.lateral_hold`; inputs are not checked here.
    """
    if not has_heading:
        err = 0.0
        phi_cmd = 0.0
    else:
        err = wrap_pi(heading_cmd_rad - psi_rad)
        phi_cmd, _side = _clip(lg[_L_K_PSI] * err, -lg[_L_BANK], lg[_L_BANK])
    aileron, rudder, a_sat, r_sat = bank_law(phi_rad, p_radps, r_radps, v_mps, phi_cmd,
                                             beta_rad, theta_rad, lg)
    return aileron, rudder, phi_cmd, err, a_sat, r_sat


@_compile
def bank_law(phi_rad: float, p_radps: float, r_radps: float, v_mps: float, phi_cmd_rad: float,
             beta_rad: float, theta_rad: float, lg: Vec) -> tuple[float, float, bool, bool]:
    """(aileron, rudder, aileron saturated, rudder saturated) holding the bank φ_cmd (rad):
    the roll PD and the yaw damper / turn coordination of :func:`lateral_law`, which calls it
    after its heading loop; navigation (:mod:`autopilot.guidance.l1`) calls it with its own
    bank command.  Inputs are not checked here."""
    aileron, a_side = _clip(lg[_L_K_PHI] * (phi_cmd_rad - phi_rad) - lg[_L_K_P] * p_radps,
                            -lg[_L_AIL], lg[_L_AIL])
    v = max(v_mps, lg[_L_V_MIN])
    r_turn = lg[_L_G] * math.sin(phi_rad) * math.cos(theta_rad) / v
    rudder, r_side = _clip(lg[_L_K_R] * (r_radps - r_turn) - lg[_L_K_BETA] * beta_rad,
                           -lg[_L_RUD], lg[_L_RUD])
    return aileron, rudder, a_side != 0.0, r_side != 0.0


# ---------------------------------------------------------------------------------------------
# One tick of a scheme

N_H = 5  # altitude observer order: e_h⁽⁴⁾ = f1 + G₁·u + D_h
N_V = 4  # airspeed observer order: e_v⁽³⁾ = f2 + G₂·u + D_v
OBS_BLOCK = N_H * N_H + 3 * N_H + 3  # room for an hsmo_block or an eso_block of order ≤ N_H
#: Values of a scheme's "law" and "observer" fields.
LAW_CCNTSM, LAW_CNDI = 0.0, 1.0
OBS_HSMO, OBS_ESO = 0.0, 1.0

#: A scheme's parameters (:func:`autopilot.controllers.paper.scheme.scheme_params` packs it
#: by name).
SCHEME_PARAMS = Layout("scheme parameters", (
    ("consts", 17),  # the AircraftParams values of lie_generated.PARAM_FIELDS
    ("law", 1),  # LAW_CCNTSM or LAW_CNDI
    ("observer", 1),  # OBS_HSMO or OBS_ESO
    ("dt_s", 1),
    ("elevator_limit_rad", 1),  # controller elevator limit (inf = none)
    ("throttle_min", 1),  # (−inf = none)
    ("throttle_max", 1),  # (inf = none)
    ("ccntsm", CCNTSM.size),
    ("cndi", CNDI.size),
    ("observer_h", OBS_BLOCK),  # an hsmo_block or eso_block of order N_H − measured_h
    ("observer_v", OBS_BLOCK),  # of order N_V − measured_v
    # how many of the error's derivatives come from the measurement instead of the
    # observer: 0 (the paper), or 1 (ė) / 2 (ė, ë); the observer then runs on the chain
    # from the highest measured derivative up (a reduced-order observer of D)
    ("measured_h", 1),
    ("measured_v", 1),
))
P_CONSTS, P_LAW, P_OBS, P_DT = (SCHEME_PARAMS["consts"], SCHEME_PARAMS["law"],
                                SCHEME_PARAMS["observer"], SCHEME_PARAMS["dt_s"])
P_ELEV_LIM, P_THR_MIN, P_THR_MAX = (SCHEME_PARAMS["elevator_limit_rad"],
                                    SCHEME_PARAMS["throttle_min"], SCHEME_PARAMS["throttle_max"])
P_CCNTSM, P_CNDI = SCHEME_PARAMS["ccntsm"], SCHEME_PARAMS["cndi"]
P_OBS_H, P_OBS_V = SCHEME_PARAMS["observer_h"], SCHEME_PARAMS["observer_v"]
P_MEAS_H, P_MEAS_V = SCHEME_PARAMS["measured_h"], SCHEME_PARAMS["measured_v"]
PARAMS_SIZE = SCHEME_PARAMS.size

#: A scheme's state.
SCHEME_STATE = Layout("scheme state", (
    ("z_h", N_H), ("z_h_scratch", 2 * N_H),  # the altitude observer's states, scratch
    ("z_v", N_V), ("z_v_scratch", 2 * N_V),  # the airspeed observer's
    ("u_hn", 1), ("u_vn", 1),  # CCNTSM's switching integrators
    ("has_prev", 1),  # 1 once a command has been applied
    ("prev_elevator", 1), ("prev_throttle", 1),  # the command applied over the last tick
    ("sat_elevator", 1), ("sat_throttle", 1),  # its saturation sides (+1, −1, 0)
))
S_ZH, S_ZV = SCHEME_STATE["z_h"], SCHEME_STATE["z_v"]
S_UHN, S_UVN, S_HAS_PREV = SCHEME_STATE["u_hn"], SCHEME_STATE["u_vn"], SCHEME_STATE["has_prev"]
S_PREV_E, S_PREV_T = SCHEME_STATE["prev_elevator"], SCHEME_STATE["prev_throttle"]
S_SAT_E, S_SAT_T = SCHEME_STATE["sat_elevator"], SCHEME_STATE["sat_throttle"]
STATE_SIZE = SCHEME_STATE.size

#: The diagnostics a tick writes after its command, in this order: the fields of
#: :class:`autopilot.controllers.paper.scheme.TickDiagnostics` (it checks that it has these).
DIAG_FIELDS = (
    "e_h_m", "e_v_mps", "e_h_dot_hat", "e_h_ddot_hat", "e_h_dddot_hat", "d_h_hat",
    "e_v_dot_hat", "e_v_ddot_hat", "d_v_hat", "s_h", "s_v", "u_heq", "u_veq", "u_hn", "u_vn",
    "det_g", "elevator_raw_rad", "throttle_raw", "elevator_saturated", "throttle_saturated",
    "guard_active", "bad_measurement", "u_h_known", "u_v_known",
)
#: A tick's output: the command, then the diagnostics.
SCHEME_OUT = Layout("scheme output", (("elevator_rad", 1), ("throttle", 1),
                                      *((name, 1) for name in DIAG_FIELDS)))
OUT_SIZE = SCHEME_OUT.size
_O = SCHEME_OUT.offset
_O_DE, _O_DT, _O_EH, _O_EV = _O["elevator_rad"], _O["throttle"], _O["e_h_m"], _O["e_v_mps"]
_O_EH1, _O_EH2, _O_EH3, _O_DH = (_O["e_h_dot_hat"], _O["e_h_ddot_hat"], _O["e_h_dddot_hat"],
                                 _O["d_h_hat"])
_O_EV1, _O_EV2, _O_DV = _O["e_v_dot_hat"], _O["e_v_ddot_hat"], _O["d_v_hat"]
_O_SH, _O_SV, _O_UHEQ, _O_UVEQ = _O["s_h"], _O["s_v"], _O["u_heq"], _O["u_veq"]
_O_UHN, _O_UVN, _O_DETG = _O["u_hn"], _O["u_vn"], _O["det_g"]
_O_DE_RAW, _O_DT_RAW = _O["elevator_raw_rad"], _O["throttle_raw"]
_O_SAT_E, _O_SAT_T = _O["elevator_saturated"], _O["throttle_saturated"]
_O_GUARD, _O_BAD = _O["guard_active"], _O["bad_measurement"]
_O_UH, _O_UV = _O["u_h_known"], _O["u_v_known"]

#: scheme_tick's return values.
TICK_OK, TICK_BAD_INPUT, TICK_OBSERVER_FAILED, TICK_BAD_REFERENCE = 0, 1, 2, 3


@_compile
def lie_constants(prm: Vec) -> tuple[float, ...]:
    """The AircraftParams values lie_terms takes, as the tuple it unpacks, from a scheme's
    parameter vector."""
    c = prm[P_CONSTS:P_CONSTS + 17]
    return (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11], c[12],
            c[13], c[14], c[15], c[16])


@_compile
def observer_step(z: Vec, scratch1: Vec, scratch2: Vec, y: float, u_known: float, dt_s: float,
                  kind: float, blk: Vec) -> bool:
    """Advance one observer, kind 0.0 an HSMO, 1.0 an ESO, with its parameter block.

    blk: :func:`autopilot.controllers.paper.hsmo.hsmo_block` or
    :func:`autopilot.controllers.paper.eso.eso_block` (at least as long as they are); scratch1,
    scratch2: length n (the ESO uses only the first).  Returns False, z unchanged, if
    the new state would not be finite.
    """
    n = z.shape[0]
    if kind == OBS_HSMO:
        return hsmo_step(z, scratch1, scratch2, y, u_known, blk[0:n], blk[n:2 * n],
                         blk[2 * n:3 * n + 1], int(blk[3 * n + 1]), int(blk[3 * n + 2]))
    nn = n * n
    return eso_step(z, scratch1, y, u_known, dt_s, blk[0:n], blk[n:n + nn],
                    blk[n + nn:2 * n + nn], blk[2 * n + nn:3 * n + nn], int(blk[3 * n + nn]))


@_compile
def measurement_ok(h_m: float, v_mps: float, gamma_rad: float, alpha_rad: float, q_radps: float,
                   throttle_pos: float, throttle_rate_ps: float, rho_kgm3: float) -> bool:
    """A measurement a scheme can use: all finite, airspeed above 1 m/s, density above 0."""
    return (math.isfinite(h_m + v_mps + gamma_rad + alpha_rad + q_radps + throttle_pos
                          + throttle_rate_ps + rho_kgm3) and v_mps > 1.0 and rho_kgm3 > 0.0)


@_compile
def scheme_tick(
    h_m: float, v_mps: float, gamma_rad: float, alpha_rad: float, q_radps: float,
    throttle_pos: float, throttle_rate_ps: float, rho_kgm3: float,
    ref_h: float, ref_h1: float, ref_h2: float, ref_h3: float, ref_h4: float,
    ref_v: float, ref_v1: float, ref_v2: float, ref_v3: float,
    st: Vec, prm: Vec, out: Vec,
    h_dot_mps: float = math.nan, h_ddot_mps2: float = math.nan, v_dot_mps2: float = math.nan,
) -> int:
    """One control tick of a scheme (:meth:`autopilot.controllers.paper.scheme.Scheme.update`).

    Reads the measurement and the reference (SI), the state ``st`` and the
    parameters ``prm`` (layouts above); writes the command and the diagnostics
    to ``out`` and advances ``st``.  Returns TICK_OK, or without changing
    anything: TICK_BAD_INPUT (a non-finite or implausible measurement, or
    non-finite f/G from it: the caller holds its last command),
    h_dot_mps, h_ddot_mps2, v_dot_mps2: the measured Ḣ, Ḧ and V̇, read only where the
    parameters' measured_h / measured_v ask for them (a non-finite one is a bad input);
    TICK_BAD_REFERENCE (a non-finite reference: a caller's error); or
    TICK_OBSERVER_FAILED: an observer state is or would become non-finite —
    ``out`` may already hold this tick's command and the altitude observer may
    have advanced, and the caller restarts the observers.
    """
    if not measurement_ok(h_m, v_mps, gamma_rad, alpha_rad, q_radps, throttle_pos,
                          throttle_rate_ps, rho_kgm3):
        return TICK_BAD_INPUT
    if not math.isfinite(ref_h + ref_h1 + ref_h2 + ref_h3 + ref_h4 + ref_v + ref_v1 + ref_v2
                         + ref_v3):
        return TICK_BAD_REFERENCE
    _, _, _, f1, g11, g12, _, _, f2, g21, g22 = lie_terms(
        v_mps, gamma_rad, alpha_rad, q_radps, throttle_pos, throttle_rate_ps, rho_kgm3,
        lie_constants(prm))
    e_h, e_v = h_m - ref_h, v_mps - ref_v
    f1 -= ref_h4
    f2 -= ref_v3
    dt = prm[P_DT]
    # The observers' state is their estimate for this tick (predicted over the last tick);
    # they are advanced below with this tick's measurement and the applied command.
    zh = st[S_ZH:S_ZH + N_H]
    zv = st[S_ZV:S_ZV + N_V]
    if not math.isfinite(zh[0] + zh[1] + zh[2] + zh[3] + zh[4] + zv[0] + zv[1] + zv[2] + zv[3]):
        return TICK_OBSERVER_FAILED  # started from non-finite values: start them again
    if not math.isfinite(e_h + e_v + f1 + f2 + g11 + g12 + g21 + g22):
        return TICK_BAD_INPUT
    mh, mv = int(prm[P_MEAS_H]), int(prm[P_MEAS_V])
    e_h1 = h_dot_mps - ref_h1
    e_h2 = h_ddot_mps2 - ref_h2
    e_v1 = v_dot_mps2 - ref_v1
    if (mh > 0 and not math.isfinite(e_h1)) or (mh > 1 and not math.isfinite(e_h2)) or (
            mv > 0 and not math.isfinite(e_v1)):
        return TICK_BAD_INPUT
    # measured derivatives stand in for the observer's in the law (the observer, which runs
    # on the chain from the highest measured one up, keeps its own states)
    h1 = e_h1 if mh > 0 else zh[1]
    h2 = e_h2 if mh > 1 else zh[2]
    v1 = e_v1 if mv > 0 else zv[1]
    u_hn, u_vn = st[S_UHN], st[S_UVN]
    if prm[P_LAW] == LAW_CCNTSM:
        (de_raw, dth_raw, s_h, s_v, u_heq, u_veq, det_g, _det_m, guard, _hold_h, _hold_v,
         new_h, new_v) = ccntsm_compute(
            e_h, h1, h2, zh[3], e_v, v1, zv[2], f1, f2, g11, g12, g21, g22, zh[4],
            zv[3], dt, st[S_HAS_PREV] != 0.0, st[S_PREV_E], st[S_PREV_T], st[S_SAT_E],
            st[S_SAT_T], u_hn, u_vn, prm[P_CCNTSM:P_CCNTSM + CCNTSM_SIZE])
    else:
        de_raw, dth_raw, u_heq, u_veq, det_g, _det_m, guard = cndi_compute(
            e_h, h1, h2, zh[3], e_v, v1, zv[2], f1, f2, g11, g12, g21, g22, zh[4],
            zv[3], prm[P_CNDI:P_CNDI + CNDI_SIZE])
        s_h = s_v = u_hn = u_vn = new_h = new_v = 0.0
    lim = prm[P_ELEV_LIM]
    de, sat_e = _clip(de_raw, -lim, lim)
    dth, sat_t = _clip(dth_raw, prm[P_THR_MIN], prm[P_THR_MAX])
    if not (math.isfinite(de) and math.isfinite(dth)):
        return TICK_BAD_INPUT
    u_h = f1 + g11 * de + g12 * dth
    u_v = f2 + g21 * de + g22 * dth
    out[_O_DE], out[_O_DT] = de, dth
    out[_O_EH], out[_O_EV] = e_h, e_v
    out[_O_EH1], out[_O_EH2], out[_O_EH3], out[_O_DH] = h1, h2, zh[3], zh[4]
    out[_O_EV1], out[_O_EV2], out[_O_DV] = v1, zv[2], zv[3]
    out[_O_SH], out[_O_SV], out[_O_UHEQ], out[_O_UVEQ] = s_h, s_v, u_heq, u_veq
    out[_O_UHN], out[_O_UVN] = u_hn, u_vn
    out[_O_DETG], out[_O_DE_RAW], out[_O_DT_RAW] = det_g, de_raw, dth_raw
    out[_O_SAT_E], out[_O_SAT_T] = sat_e != 0.0, sat_t != 0.0
    out[_O_GUARD], out[_O_BAD] = guard, 0.0
    out[_O_UH], out[_O_UV] = u_h, u_v
    if not (math.isfinite(u_h + u_v)):
        return TICK_OBSERVER_FAILED
    obs = prm[P_OBS]
    # the observed chain starts at the highest measured derivative: its measurement is that
    yh = e_h if mh == 0 else (e_h1 if mh == 1 else e_h2)
    yv = e_v if mv == 0 else e_v1
    nh, nv = N_H - mh, N_V - mv
    if not observer_step(zh[mh:], st[S_ZH + N_H:S_ZH + N_H + nh],
                          st[S_ZH + 2 * N_H:S_ZH + 2 * N_H + nh],
                          yh, u_h, dt, obs, prm[P_OBS_H:P_OBS_H + OBS_BLOCK]):
        return TICK_OBSERVER_FAILED
    if not observer_step(zv[mv:], st[S_ZV + N_V:S_ZV + N_V + nv],
                          st[S_ZV + 2 * N_V:S_ZV + 2 * N_V + nv],
                          yv, u_v, dt, obs, prm[P_OBS_V:P_OBS_V + OBS_BLOCK]):
        return TICK_OBSERVER_FAILED
    st[S_UHN], st[S_UVN] = new_h, new_v
    st[S_HAS_PREV] = 1.0
    st[S_PREV_E], st[S_PREV_T] = de, dth
    st[S_SAT_E], st[S_SAT_T] = sat_e, sat_t
    return TICK_OK
