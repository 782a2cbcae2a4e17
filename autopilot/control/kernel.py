"""The per-tick arithmetic of the control code, compiled once with numba.

This module is the *only* implementation of the HSMO and ESO steps, the
guarded inversion of G, the CCNTSM and CNDI laws, the lateral hold and the
reference shaper's step (and it compiles the generated f/G unchanged): the
classes and functions in :mod:`~autopilot.control.hsmo`,
:mod:`~autopilot.control.eso`, :mod:`~autopilot.control.gains`,
:mod:`~autopilot.control.ccntsm`, :mod:`~autopilot.control.cndi`,
:mod:`~autopilot.control.lateral` and :mod:`~autopilot.control.reference`
validate their inputs and call these functions, and :func:`scheme_tick`
composes them into one call per control tick for
:class:`~autopilot.control.scheme.Scheme`.

Why compiled: in CPython the arithmetic of one tick (the generated f/G, two
observers, the law) is about 18 µs of float operations, four JSBSim steps;
compiled it is well under a microsecond and the call itself dominates
(``benchmarks/bench_parts.py``).  The functions are plain Python on floats
and 1-D float64 arrays (no objects), so the same source runs interpreted
when numba is absent or disabled with ``NUMBA_DISABLE_JIT=1`` — the results
agree (``tests/test_kernel.py`` flies both and compares).  Compiled code is
cached on disk (``cache=True``): the first flight on a machine compiles for a
few seconds, later processes load the cache.

Operations are written in the same order as the interpreted code they
replaced and numba's default (IEEE, no fast-math) is kept, so the compiled
and interpreted results are bit-for-bit the same on this machine, and the
same as the pure-Python code before the kernel on CPython 3.11 (from 3.12
that code's ``sum()`` of floats was compensated; the kernel adds term by term
on any version).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np
from numpy.typing import NDArray

from autopilot.control._lie_generated import lie_terms as _lie_terms_py

F = TypeVar("F", bound=Callable[..., Any])

try:  # numba is a dependency; the fallback keeps the package importable without it
    from numba import njit as _njit

    def _compile(fn: F) -> F:
        return cast(F, _njit(cache=True)(fn))

    JIT_AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without numba installed

    def _compile(fn: F) -> F:
        return fn

    JIT_AVAILABLE = False

Vec = NDArray[np.float64]

#: The generated Lie terms (autopilot.control._lie_generated), compiled unchanged.
lie_terms = _compile(_lie_terms_py)

#: SHA-256 of _lie_generated.py.  numba's on-disk cache of the functions here is keyed on
#: this file alone, so a compiled scheme_tick would keep an old f/G after _lie_generated.py
#: changed; this line changes with it (tools/gen_lie.py rewrites it, tests/test_kernel.py
#: checks it), which invalidates the cache.
LIE_GENERATED_SHA256 = "f44407243b93a30381797d3aeab8ee4e0d87eac79ff455040f41457ee2a72f17"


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
    """One HSMO update (see :mod:`autopilot.control.hsmo` for the equations).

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
    """One ESO update (see :mod:`autopilot.control.eso`).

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

#: Layout of a guard's parameters (:func:`guard_params`).
GUARD_SIZE = 6


@_compile
def guard_gain(g11: float, g12: float, g21: float, g22: float, gp: Vec
               ) -> tuple[float, float, float, float, float, float, bool]:
    """(k11, k12, k21, k22, det G, det M, guard active): see
    :class:`~autopilot.control.gains.InversionGuard`.

    gp = (det_min, damping, elevator_scale_rad, throttle_scale, h_scale_mps4, v_scale_mps3).
    """
    det_min, damping, we, wt = gp[0], gp[1], gp[2], gp[3]
    det = g11 * g22 - g12 * g21
    nh, nv = 1.0 / gp[4], 1.0 / gp[5]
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


#: Layout of CCNTSM's parameters (:func:`ccntsm_params`): a_h[4], c_h[4], a_v[3], c_v[3],
#: eta_h, eta_v, sliding with the previous control (1/0), conditional integration (1/0),
#: u_hn_max, u_vn_max, then the guard.
CCNTSM_SIZE = 20 + GUARD_SIZE


@_compile
def ccntsm_compute(
    e_h: float, eh1: float, eh2: float, eh3: float, e_v: float, ev1: float, ev2: float,
    f1: float, f2: float, g11: float, g12: float, g21: float, g22: float, d_h: float,
    d_v: float, dt_s: float, has_prev: bool, prev_e: float, prev_t: float, sat_e: float,
    sat_t: float, u_hn: float, u_vn: float, lp: Vec,
) -> tuple[float, float, float, float, float, float, float, float, bool, bool, bool, float,
           float]:
    """CCNTSM, paper eq. 9-12 (see :mod:`autopilot.control.ccntsm`).

    Returns (δe, δt, s_h, s_v, u_heq, u_veq, det G, det M, guard active, hold_h,
    hold_v, next u_hn, next u_vn).
    """
    cs = math.copysign
    u_heq = (lp[4] * cs(abs(e_h) ** lp[0], e_h)
             + lp[5] * cs(abs(eh1) ** lp[1], eh1)
             + lp[6] * cs(abs(eh2) ** lp[2], eh2)
             + lp[7] * cs(abs(eh3) ** lp[3], eh3)
             + f1 + d_h)
    u_veq = (lp[11] * cs(abs(e_v) ** lp[8], e_v)
             + lp[12] * cs(abs(ev1) ** lp[9], ev1)
             + lp[13] * cs(abs(ev2) ** lp[10], ev2)
             + f2 + d_v)
    k11, k12, k21, k22, det_g, det_m, guard = guard_gain(g11, g12, g21, g22, lp[20:])
    r_h = -u_heq + u_hn
    r_v = -u_veq + u_vn
    de = k11 * r_h + k12 * r_v
    dt_cmd = k21 * r_h + k22 * r_v

    if lp[16] != 0.0 and has_prev:
        ue, ut = prev_e, prev_t
    else:
        ue, ut = de, dt_cmd
    s_h = u_heq + g11 * ue + g12 * ut
    s_v = u_veq + g21 * ue + g22 * ut

    du_h = -lp[14] * _sign(s_h) * dt_s
    du_v = -lp[15] * _sign(s_v) * dt_s
    hold_h = hold_v = False
    if lp[17] != 0.0:
        if _pushes(k11 * du_h, sat_e) or _pushes(k21 * du_h, sat_t):
            du_h, hold_h = 0.0, True
        if _pushes(k12 * du_v, sat_e) or _pushes(k22 * du_v, sat_t):
            du_v, hold_v = 0.0, True
    new_h = u_hn + du_h
    new_v = u_vn + du_v
    if abs(new_h) > lp[18]:
        new_h, hold_h = math.copysign(lp[18], new_h), True
    if abs(new_v) > lp[19]:
        new_v, hold_v = math.copysign(lp[19], new_v), True
    return de, dt_cmd, s_h, s_v, u_heq, u_veq, det_g, det_m, guard, hold_h, hold_v, new_h, new_v


#: Layout of CNDI's parameters (:func:`cndi_params`): k_h[4], k_v[3], then the guard.
CNDI_SIZE = 7 + GUARD_SIZE


@_compile
def cndi_compute(
    e_h: float, eh1: float, eh2: float, eh3: float, e_v: float, ev1: float, ev2: float,
    f1: float, f2: float, g11: float, g12: float, g21: float, g22: float, d_h: float,
    d_v: float, kp: Vec,
) -> tuple[float, float, float, float, float, float, bool]:
    """CNDI, paper eq. 28-29 (see :mod:`autopilot.control.cndi`).

    Returns (δe, δt, u_heq, u_veq, det G, det M, guard active).
    """
    u_h1 = kp[0] * e_h + kp[1] * eh1 + kp[2] * eh2 + kp[3] * eh3
    u_v1 = kp[4] * e_v + kp[5] * ev1 + kp[6] * ev2
    u_heq = f1 + d_h + u_h1
    u_veq = f2 + d_v + u_v1
    k11, k12, k21, k22, det_g, det_m, guard = guard_gain(g11, g12, g21, g22, kp[7:])
    de = -(k11 * u_heq + k12 * u_veq)
    dt_cmd = -(k21 * u_heq + k22 * u_veq)
    return de, dt_cmd, u_heq, u_veq, det_g, det_m, guard


# ---------------------------------------------------------------------------------------------
# Reference shaping (autopilot.control.reference)


@_compile
def shaper_axis_step(r: float, y: Vec, target: float, dt_s: float, phi: NDArray[np.float64],
                     gamma: Vec, rate_limit: float, y_new: Vec) -> float:
    """One step of a reference axis: rate limiter, then the (s + p)ⁿ prefilter held over dt_s.

    z = [r, y, y′, …, y⁽ⁿ⁻¹⁾] advances as z⁺ = Φz + Γw with the limited rate w;
    writes the new outputs to ``y_new`` and returns the new r (see
    :func:`autopilot.control.reference.axis_step`; inputs are not checked here).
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
# Lateral hold (not part of the paper; autopilot.control.lateral)

#: Layout of the lateral gains (LateralGains.vector): k_phi, k_p_s, k_psi, bank_limit_rad,
#: k_r_s, k_beta, aileron_limit_rad, rudder_limit_rad, v_min_mps, g_mps2.
LATERAL_SIZE = 10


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

    See :func:`autopilot.control.lateral.lateral_hold`; inputs are not checked here.
    """
    if not has_heading:
        err = 0.0
        phi_cmd = 0.0
    else:
        err = wrap_pi(heading_cmd_rad - psi_rad)
        phi_cmd, _side = _clip(lg[2] * err, -lg[3], lg[3])
    aileron, a_side = _clip(lg[0] * (phi_cmd - phi_rad) - lg[1] * p_radps, -lg[6], lg[6])
    v = max(v_mps, lg[8])
    r_turn = lg[9] * math.sin(phi_rad) * math.cos(theta_rad) / v
    rudder, r_side = _clip(lg[4] * (r_radps - r_turn) - lg[5] * beta_rad, -lg[7], lg[7])
    return aileron, rudder, phi_cmd, err, a_side != 0.0, r_side != 0.0


# ---------------------------------------------------------------------------------------------
# One tick of a scheme

# Offsets into a scheme's parameter vector (Scheme builds it; see scheme_params there).
P_CONSTS = 0  # the 17 AircraftParams values of _lie_generated.PARAM_FIELDS
P_LAW = 17  # 0 ccntsm, 1 cndi
P_OBS = 18  # 0 hsmo, 1 eso
P_DT = 19
P_ELEV_LIM = 20  # controller elevator limit (rad, inf = none)
P_THR_MIN = 21  # (−inf = none)
P_THR_MAX = 22  # (inf = none)
P_CCNTSM = 23
P_CNDI = P_CCNTSM + CCNTSM_SIZE
P_OBS_H = P_CNDI + CNDI_SIZE
N_H = 5  # altitude observer order: e_h⁽⁴⁾ = f1 + G₁·u + D_h
N_V = 4  # airspeed observer order: e_v⁽³⁾ = f2 + G₂·u + D_v
OBS_BLOCK = N_H * N_H + 3 * N_H + 3  # room for an hsmo_block or an eso_block of order ≤ N_H
P_OBS_V = P_OBS_H + OBS_BLOCK
PARAMS_SIZE = P_OBS_V + OBS_BLOCK

# Offsets into a scheme's state vector.
S_ZH = 0  # the altitude observer's states (N_H), then two scratch blocks
S_ZV = 3 * N_H  # the airspeed observer's states (N_V), then two scratch blocks
S_UHN = S_ZV + 3 * N_V  # CCNTSM's u_hn, u_vn
S_UVN = S_UHN + 1
S_HAS_PREV = S_UHN + 2  # 1 once a command has been applied
S_PREV_E = S_UHN + 3  # the command applied over the last tick (after limits)
S_PREV_T = S_UHN + 4
S_SAT_E = S_UHN + 5  # its saturation sides (+1, −1, 0)
S_SAT_T = S_UHN + 6
STATE_SIZE = S_UHN + 7

# The output vector: the command, then TickDiagnostics' fields in their order.
OUT_SIZE = 2 + 24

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

    blk: :func:`autopilot.control.hsmo.hsmo_block` or
    :func:`autopilot.control.eso.eso_block` (at least as long as they are); scratch1,
    scratch2: length n (the ESO uses only the first).  Returns False, z unchanged, if
    the new state would not be finite.
    """
    n = z.shape[0]
    if kind == 0.0:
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
) -> int:
    """One control tick of a scheme (:meth:`autopilot.control.scheme.Scheme.update`).

    Reads the measurement and the reference (SI), the state ``st`` and the
    parameters ``prm`` (layouts above); writes the command and the diagnostics
    to ``out`` and advances ``st``.  Returns TICK_OK, or without changing
    anything: TICK_BAD_INPUT (a non-finite or implausible measurement, or
    non-finite f/G from it: the caller holds its last command),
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
    u_hn, u_vn = st[S_UHN], st[S_UVN]
    if prm[P_LAW] == 0.0:
        (de_raw, dth_raw, s_h, s_v, u_heq, u_veq, det_g, _det_m, guard, _hold_h, _hold_v,
         new_h, new_v) = ccntsm_compute(
            e_h, zh[1], zh[2], zh[3], e_v, zv[1], zv[2], f1, f2, g11, g12, g21, g22, zh[4],
            zv[3], dt, st[S_HAS_PREV] != 0.0, st[S_PREV_E], st[S_PREV_T], st[S_SAT_E],
            st[S_SAT_T], u_hn, u_vn, prm[P_CCNTSM:P_CCNTSM + CCNTSM_SIZE])
    else:
        de_raw, dth_raw, u_heq, u_veq, det_g, _det_m, guard = cndi_compute(
            e_h, zh[1], zh[2], zh[3], e_v, zv[1], zv[2], f1, f2, g11, g12, g21, g22, zh[4],
            zv[3], prm[P_CNDI:P_CNDI + CNDI_SIZE])
        s_h = s_v = u_hn = u_vn = new_h = new_v = 0.0
    lim = prm[P_ELEV_LIM]
    de, sat_e = _clip(de_raw, -lim, lim)
    dth, sat_t = _clip(dth_raw, prm[P_THR_MIN], prm[P_THR_MAX])
    if not (math.isfinite(de) and math.isfinite(dth)):
        return TICK_BAD_INPUT
    u_h = f1 + g11 * de + g12 * dth
    u_v = f2 + g21 * de + g22 * dth
    out[0], out[1] = de, dth
    out[2], out[3] = e_h, e_v
    out[4], out[5], out[6], out[7] = zh[1], zh[2], zh[3], zh[4]
    out[8], out[9], out[10] = zv[1], zv[2], zv[3]
    out[11], out[12], out[13], out[14], out[15], out[16] = s_h, s_v, u_heq, u_veq, u_hn, u_vn
    out[17], out[18], out[19] = det_g, de_raw, dth_raw
    out[20], out[21] = sat_e != 0.0, sat_t != 0.0
    out[22], out[23] = guard, 0.0
    out[24], out[25] = u_h, u_v
    if not (math.isfinite(u_h + u_v)):
        return TICK_OBSERVER_FAILED
    obs = prm[P_OBS]
    if not observer_step(zh, st[S_ZH + N_H:S_ZH + 2 * N_H], st[S_ZH + 2 * N_H:S_ZH + 3 * N_H],
                          e_h, u_h, dt, obs, prm[P_OBS_H:P_OBS_H + OBS_BLOCK]):
        return TICK_OBSERVER_FAILED
    if not observer_step(zv, st[S_ZV + N_V:S_ZV + 2 * N_V], st[S_ZV + 2 * N_V:S_ZV + 3 * N_V],
                          e_v, u_v, dt, obs, prm[P_OBS_V:P_OBS_V + OBS_BLOCK]):
        return TICK_OBSERVER_FAILED
    st[S_UHN], st[S_UVN] = new_h, new_v
    st[S_HAS_PREV] = 1.0
    st[S_PREV_E], st[S_PREV_T] = de, dth
    st[S_SAT_E], st[S_SAT_T] = sat_e, sat_t
    return TICK_OK
