"""The estimator's tick, written once: :func:`estimator_tick` advances the two Kalman filters
of :class:`~autopilot.world.estimation.NavigationFilter` (height [h, ḣ, b] and airspeed
[V, b_x]) by one sensor frame and writes the estimate the laws read (a measurement vector,
M_FIELDS).  The filter, its models and its failure handling are described in
:mod:`autopilot.world.estimation`; :func:`height_model` and :func:`airspeed_model` are the
models' transition and process noise over T seconds.

The state (:data:`EST`) holds the constants, both filters (estimate, covariance, the ticks
since the covariance was propagated, a correction being spread over ticks), the climb rate's
history of the GPS latency (a ring after the fixed fields) and the failure detectors.  What
is announced (a height reset to the baro, a pitot declared failed or working again) is
returned as flags (:data:`EV_BARO_RESET` …) with the values the message needs; the words are
Python's.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from autopilot.core.frames import (
    EARTH_R_M,
    G_MPS2,
    air_path_specific_force,
    down_specific_force,
)
from autopilot.tick import native as _native
from autopilot.tick.kernel import Layout
from autopilot.tick.plant_terms import (
    M_ALPHA,
    M_BETA,
    M_GAM,
    M_H,
    M_HDD,
    M_LAT,
    M_LON,
    M_P,
    M_PHI,
    M_PSI,
    M_Q,
    M_R,
    M_RHO,
    M_T,
    M_THETA,
    M_THR,
    M_THRD,
    M_V,
    M_VD,
    M_VDOT,
    M_VE,
    M_VN,
)
from autopilot.tick.sensors import (
    F_AX,
    F_AY,
    F_AZ,
    F_BARO,
    F_BARO_FRESH,
    F_GP,
    F_GPS_FRESH,
    F_GPS_LAT,
    F_GPS_LON,
    F_GPS_VALID,
    F_GPS_VD,
    F_GPS_VE,
    F_GPS_VN,
    F_GQ,
    F_GR,
    F_PHI,
    F_PITOT,
    F_PITOT_FRESH,
    F_PSI,
    F_RHO,
    F_T,
    F_THETA,
    F_THR,
    F_THRD,
)

Vec = NDArray[np.float64]

_compile, COMPILED = _native.compiler()
_down = _compile(down_specific_force)
_air_path = _compile(air_path_specific_force)

#: A pitot sample whose dynamic pressure (½ρV², with the air data's density: a blocked tube's
#: reading still moves with ρ as the wing climbs) is closer than this to the last one's has
#: not moved (Pa; its noise is ~2 Pa, 0.005 m/s at 25 m/s is 0.15 Pa).
STILL_PA = 0.15
#: Ground-speed change (m/s) that a stuck pitot reading must have missed to be declared failed.
FROZEN_GS_MPS = 1.0
#: The airspeed filter's gate: never refuse (the pitot is judged by its own detectors).
NO_GATE = 1e9
#: A pitot sample this far from the synthetic airspeed (m/s; the GPS velocity less the wind
#: vector) is not fused; this long of such samples (s) and the pitot is declared failed — the
#: check ArduPlane makes with ARSPD_WIND_MAX.  Far above a gust's share of the difference (the
#: paper's 3 m/s sine, moderate turbulence), well below a wrecked reading's.
PITOT_GATE_MPS = 8.0
PITOT_OFF_S = 0.3

#: Constants: dt (s), the innovation gate (σ), the ticks of refusals before a height reset, of a
#: still pitot before it is failed, between two baro and two pitot samples, the baro's and the GPS
#: climb rate's noise variances (m², m²/s²), the PSDs of the models (sa2, sb2, qa, qb), the pitot's
#: σ (Pa), the ticks a correction is spread over (height, airspeed).  State: started (1/0), the
#: estimates x_h (h, ḣ, b) and x_v (V, b_x), their covariances (row by row), each filter's ticks
#: since its covariance was propagated, spread rate and ticks left, γ̂ and α̂ (rad), the baro
#: refusals (ticks), the last pitot reading's dynamic pressure ½ρV² (Pa), the ticks it stood still,
#: the ground speed when it froze (m/s), pitot failed (1/0), the along-track wind (m/s), the
#: climb-rate history's head and count (the ring follows), and what the last tick announced: the
#: baro innovation (m) and refusal (ticks) of a reset, the pitot reading and the ground-speed change
#: of a failure; then the horizontal wind it estimates (north, east, m/s), the position it flies on
#: (lat, lon rad: the GPS's, else dead-reckoned), dead reckoning on (1/0) and its position
#: uncertainty (m), whether it has had a fix (1/0), how long the pitot has disagreed with the
#: synthetic airspeed (ticks), and the synthetic airspeed a disagreement was declared at (m/s).
EST = Layout("estimator", (
    ("dt_s", 1), ("gate", 1), ("reset_ticks", 1), ("frozen_ticks", 1), ("baro_ticks", 1),
    ("pitot_ticks", 1), ("r_baro", 1), ("r_gps_v", 1), ("sa2", 1), ("sb2", 1), ("qa", 1),
    ("qb", 1), ("pitot_sigma_pa", 1), ("spread_h", 1), ("spread_v", 1),
    ("started", 1), ("xh", 3), ("xv", 2), ("ph", 9), ("pv", 4), ("h_ticks", 1),
    ("h_rate", 3), ("h_left", 1), ("v_ticks", 1), ("v_rate", 2), ("v_left", 1), ("gamma", 1),
    ("alpha", 1), ("refused", 1), ("pitot_last", 1), ("pitot_same", 1), ("gs_at_freeze", 1),
    ("pitot_failed", 1), ("wind_along", 1), ("hist_head", 1), ("hist_count", 1),
    ("ev_r_m", 1), ("ev_refused", 1), ("ev_pitot_v", 1), ("ev_gs_delta", 1),
    ("wind_ne", 2), ("pos", 2), ("dr_on", 1), ("dr_sigma_m", 1), ("has_fix", 1),
    ("ev_jump_m", 1), ("ev_dr_s", 1), ("pitot_off", 1), ("ev_pitot_syn", 1),
))
_E = EST.offset
E_DT, E_GATE, E_RESET, E_FROZEN, E_BARO_T, E_PITOT_T = (_E["dt_s"], _E["gate"],
                                                        _E["reset_ticks"], _E["frozen_ticks"],
                                                        _E["baro_ticks"], _E["pitot_ticks"])
E_R_BARO, E_R_GPS, E_SA2, E_SB2, E_QA, E_QB = (_E["r_baro"], _E["r_gps_v"], _E["sa2"],
                                               _E["sb2"], _E["qa"], _E["qb"])
E_PITOT_SIG, E_SPREAD_H, E_SPREAD_V, E_STARTED = (_E["pitot_sigma_pa"], _E["spread_h"],
                                                  _E["spread_v"], _E["started"])
E_XH, E_XV, E_PH, E_PV = _E["xh"], _E["xv"], _E["ph"], _E["pv"]
E_H_TICKS, E_H_RATE, E_H_LEFT = _E["h_ticks"], _E["h_rate"], _E["h_left"]
E_V_TICKS, E_V_RATE, E_V_LEFT = _E["v_ticks"], _E["v_rate"], _E["v_left"]
E_GAMMA, E_ALPHA, E_REFUSED = _E["gamma"], _E["alpha"], _E["refused"]
E_PITOT_LAST, E_PITOT_SAME, E_GS_FREEZE, E_PITOT_FAILED, E_WIND = (
    _E["pitot_last"], _E["pitot_same"], _E["gs_at_freeze"], _E["pitot_failed"],
    _E["wind_along"])
E_HIST_HEAD, E_HIST_COUNT = _E["hist_head"], _E["hist_count"]
E_EV_R, E_EV_REFUSED, E_EV_PITOT, E_EV_GS = (_E["ev_r_m"], _E["ev_refused"], _E["ev_pitot_v"],
                                             _E["ev_gs_delta"])
E_WIND_NE, E_POS, E_DR_ON, E_DR_SIGMA, E_HAS_FIX = (_E["wind_ne"], _E["pos"], _E["dr_on"],
                                                   _E["dr_sigma_m"], _E["has_fix"])
E_EV_JUMP, E_EV_DR_S = _E["ev_jump_m"], _E["ev_dr_s"]
E_PITOT_OFF, E_EV_SYN = _E["pitot_off"], _E["ev_pitot_syn"]
#: Where the climb-rate history starts (its length: the GPS latency in ticks + 1).
E_HIST = EST.size
#: The horizontal wind estimate's time constant (s): GPS velocity − air velocity, low-passed.
WIND_TAU_S = 20.0
#: How fast dead reckoning's position uncertainty grows (m/s): the wind estimate's error, the
#: airspeed's and the heading's, taken together (a bound, not a covariance).
DR_SIGMA_RATE_MPS = 1.0

#: What a tick announced (flags, added).
EV_BARO_RESET, EV_PITOT_FAILED, EV_PITOT_BACK, EV_GPS_BACK, EV_GPS_LOST = 1, 2, 4, 8, 16


@_compile
def height_model(t_s: float, sa2: float, sb2: float, f: NDArray[np.float64],
                 q: NDArray[np.float64]) -> None:
    """F and Q (3 × 3, into ``f``, ``q``) of [h, ḣ, b] over t_s: ḣ' = a − b + w_a (PSD sa2),
    b' = w_b (PSD sb2).  Q = ∫₀ᵀ F(s) diag(0, sa2, sb2) F(s)ᵀ ds: the bias walk reaches h
    through ḣ too (its T⁵/20 and T⁴/8 terms)."""
    tt = t_s
    f[0, 0], f[0, 1], f[0, 2] = 1.0, tt, -0.5 * tt * tt
    f[1, 0], f[1, 1], f[1, 2] = 0.0, 1.0, -tt
    f[2, 0], f[2, 1], f[2, 2] = 0.0, 0.0, 1.0
    q_hh = sa2 * tt ** 3 / 3 + sb2 * tt ** 5 / 20
    q_hv = sa2 * tt ** 2 / 2 + sb2 * tt ** 4 / 8
    q[0, 0], q[0, 1], q[0, 2] = q_hh, q_hv, -sb2 * tt ** 3 / 6
    q[1, 0], q[1, 1], q[1, 2] = q_hv, sa2 * tt + sb2 * tt ** 3 / 3, -sb2 * tt ** 2 / 2
    q[2, 0], q[2, 1], q[2, 2] = -sb2 * tt ** 3 / 6, -sb2 * tt ** 2 / 2, sb2 * tt


@_compile
def airspeed_model(t_s: float, qa: float, qb: float, f: NDArray[np.float64],
                   q: NDArray[np.float64]) -> None:
    """F and Q (2 × 2) of [V, b_x] over t_s: V' = f_w − g sin γ − b_x + w (PSD qa), b_x' = w_b
    (PSD qb)."""
    tt = t_s
    f[0, 0], f[0, 1], f[1, 0], f[1, 1] = 1.0, -tt, 0.0, 1.0
    q[0, 0], q[0, 1] = qa * tt + qb * tt ** 3 / 3, -qb * tt ** 2 / 2
    q[1, 0], q[1, 1] = -qb * tt ** 2 / 2, qb * tt


@_compile
def _propagate(e: Vec, p0: int, n: int, f: NDArray[np.float64],
               q: NDArray[np.float64]) -> None:
    """P ← F P Fᵀ + Q for the covariance at e[p0:] (n × n, row by row)."""
    fp = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += f[i, k] * e[p0 + k * n + j]
            fp[i, j] = acc
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += fp[i, k] * f[j, k]
            e[p0 + i * n + j] = acc + q[i, j]


@_compile
def _kalman_tick(e: Vec, x0: int, n: int, ticks: int, rate: int, left: int) -> None:
    """One control tick has passed: this tick's share of a spread correction."""
    e[ticks] += 1.0
    if e[left] > 0.0:
        for i in range(n):
            e[x0 + i] += e[rate + i]
        e[left] -= 1.0


@_compile
def _kalman_update(e: Vec, x0: int, p0: int, n: int, ticks: int, rate: int, left: int,
                   spread: float, height: bool, idx: int, y: float, r_var: float,
                   gate: float) -> bool:
    """Correct the state at e[x0:] with the measurement y of its state ``idx`` (noise
    variance r_var), the covariance first propagated over the ticks since the last update;
    refused (False, the covariance propagated, the state unchanged) when the innovation
    exceeds ``gate`` standard deviations."""
    k_ticks = int(e[ticks])
    if k_ticks:
        t_s = k_ticks * e[E_DT]
        f = np.empty((n, n))
        q = np.empty((n, n))
        if height:
            height_model(t_s, e[E_SA2], e[E_SB2], f, q)
        else:
            airspeed_model(t_s, e[E_QA], e[E_QB], f, q)
        _propagate(e, p0, n, f, q)
        e[ticks] = 0.0
    r = y - e[x0 + idx] - e[rate + idx] * e[left]
    s = e[p0 + idx * n + idx] + r_var
    if r * r > gate * gate * s:
        return False
    k = np.empty(n)
    for i in range(n):
        k[i] = e[p0 + i * n + idx] / s
    prow = np.empty(n)
    for j in range(n):
        prow[j] = e[p0 + idx * n + j]
    for i in range(n):
        for j in range(n):
            e[p0 + i * n + j] = e[p0 + i * n + j] - k[i] * prow[j]
    if spread == 1.0:
        for i in range(n):
            e[x0 + i] += k[i] * r
        return True
    lft = e[left]
    for i in range(n):
        e[rate + i] = (e[rate + i] * lft + k[i] * r) / spread
    e[left] = spread
    return True


@_compile
def synthetic_airspeed(e: Vec, fr: Vec) -> float:
    """The airspeed the GPS gives (m/s): its velocity less the wind vector the estimator holds,
    the vertical air velocity the inertial one; NaN without a fix ever or now."""
    if e[E_HAS_FIX] == 0.0 or fr[F_GPS_VALID] == 0.0:
        return math.nan
    an, ae = fr[F_GPS_VN] - e[E_WIND_NE], fr[F_GPS_VE] - e[E_WIND_NE + 1]
    return math.sqrt(an * an + ae * ae + fr[F_GPS_VD] * fr[F_GPS_VD])


@_compile
def _check_pitot(e: Vec, fr: Vec) -> int:
    """The frozen-pitot detector at a pitot sample; the flags it announces.  A failed pitot
    is back when its reading moves again and agrees with the synthetic airspeed."""
    pv = fr[F_PITOT]
    q = 0.5 * fr[F_RHO] * pv * pv
    moved = abs(q - e[E_PITOT_LAST]) > STILL_PA
    gps_ok = fr[F_GPS_VALID] != 0.0
    gs = math.sqrt(fr[F_GPS_VN] * fr[F_GPS_VN] + fr[F_GPS_VE] * fr[F_GPS_VE]) if gps_ok \
        else math.nan
    if moved or not math.isfinite(e[E_PITOT_LAST]):
        e[E_PITOT_SAME] = 0.0
        e[E_GS_FREEZE] = gs
        e[E_PITOT_LAST] = q
        syn = synthetic_airspeed(e, fr)
        if e[E_PITOT_FAILED] != 0.0 and not abs(pv - syn) > PITOT_GATE_MPS:
            e[E_PITOT_FAILED] = 0.0
            e[E_PITOT_OFF] = 0.0
            return EV_PITOT_BACK
        return 0
    e[E_PITOT_SAME] += e[E_PITOT_T]
    if (e[E_PITOT_FAILED] == 0.0 and e[E_PITOT_SAME] >= e[E_FROZEN]
            and abs(gs - e[E_GS_FREEZE]) > FROZEN_GS_MPS):
        e[E_PITOT_FAILED] = 1.0
        e[E_EV_PITOT], e[E_EV_GS], e[E_EV_SYN] = pv, gs - e[E_GS_FREEZE], math.nan
        return EV_PITOT_FAILED
    return 0


@_compile
def _horizontal(e: Vec, fr: Vec, gps_ok: bool, dt: float) -> tuple[float, float, int]:
    """The horizontal position and ground velocity (north, east m/s) the vehicle flies on:
    the GPS's while it has a fix — the wind estimated from it, GPS velocity minus the air
    velocity (V̂ cos γ̂ along the AHRS heading; β̂ = 0), low-passed over WIND_TAU_S — and
    while it has none, dead reckoning from the last fix on the air velocity plus that wind,
    its uncertainty growing at DR_SIGMA_RATE_MPS.  The flags: EV_GPS_BACK when a fix ends
    dead reckoning (how far the position moved, and how long it was reckoned, in the
    announcement's fields); EV_GPS_LOST when dead reckoning begins."""
    v = e[E_XV] * math.cos(e[E_GAMMA])
    psi = fr[F_PSI]
    air_n, air_e = v * math.cos(psi), v * math.sin(psi)
    if gps_ok:
        vn, ve = fr[F_GPS_VN], fr[F_GPS_VE]
        if e[E_PITOT_FAILED] != 0.0:
            pass  # (the airspeed is made from this wind: the wind is held while it is)
        elif e[E_HAS_FIX] != 0.0:
            a = min(1.0, dt / WIND_TAU_S)
            e[E_WIND_NE] += a * ((vn - air_n) - e[E_WIND_NE])
            e[E_WIND_NE + 1] += a * ((ve - air_e) - e[E_WIND_NE + 1])
        else:
            e[E_WIND_NE], e[E_WIND_NE + 1] = vn - air_n, ve - air_e
        ev = 0
        if e[E_DR_ON] != 0.0:
            dn = (fr[F_GPS_LAT] - e[E_POS]) * EARTH_R_M
            de = (fr[F_GPS_LON] - e[E_POS + 1]) * EARTH_R_M * math.cos(e[E_POS])
            e[E_EV_JUMP], e[E_EV_DR_S] = math.sqrt(dn * dn + de * de), e[E_DR_SIGMA] / \
                DR_SIGMA_RATE_MPS
            ev = EV_GPS_BACK
        e[E_POS], e[E_POS + 1] = fr[F_GPS_LAT], fr[F_GPS_LON]
        e[E_HAS_FIX], e[E_DR_ON], e[E_DR_SIGMA] = 1.0, 0.0, 0.0
        return vn, ve, ev
    vn, ve = air_n + e[E_WIND_NE], air_e + e[E_WIND_NE + 1]
    ev = 0
    if e[E_HAS_FIX] != 0.0:
        e[E_POS] += vn * dt / EARTH_R_M
        e[E_POS + 1] += ve * dt / (EARTH_R_M * math.cos(e[E_POS]))
        if e[E_DR_ON] == 0.0:
            ev = EV_GPS_LOST
        e[E_DR_ON] = 1.0
        e[E_DR_SIGMA] += DR_SIGMA_RATE_MPS * dt
    return vn, ve, ev


@_compile
def estimator_tick(e: Vec, fr: Vec, out: Vec) -> int:
    """Advance the filters to the frame ``fr`` (:data:`autopilot.tick.sensors.FRAME`) and
    write the estimate there into ``out`` (M_FIELDS); returns the flags it announces."""
    events = 0
    gps_ok = fr[F_GPS_VALID] != 0.0
    if e[E_STARTED] == 0.0:  # height and airspeed from the first samples, ḣ from the GPS
        e[E_XH], e[E_XH + 1], e[E_XH + 2] = fr[F_BARO], -fr[F_GPS_VD] if gps_ok else 0.0, 0.0
        e[E_XV], e[E_XV + 1] = fr[F_PITOT], 0.0
        if gps_ok:
            e[E_PH + 4] = e[E_R_GPS]
        e[E_STARTED] = 1.0
    dt = e[E_DT]
    xh, xv = E_XH, E_XV
    phi, th = fr[F_PHI], fr[F_THETA]
    fx, fy, fz = fr[F_AX], fr[F_AY], fr[F_AZ]
    acc = -(_down(phi, th, fx, fy, fz) + G_MPS2) - e[xh + 2]
    # -- height: predict, then correct
    e[xh] += dt * e[xh + 1] + 0.5 * dt * dt * acc
    e[xh + 1] += dt * acc
    cap = e.shape[0] - E_HIST
    head, cnt = int(e[E_HIST_HEAD]), int(e[E_HIST_COUNT])
    if cnt < cap:
        e[E_HIST + (head + cnt) % cap] = e[xh + 1]
        e[E_HIST_COUNT] = cnt + 1.0
    else:
        e[E_HIST + head] = e[xh + 1]
        e[E_HIST_HEAD] = (head + 1) % cap
    oldest = e[E_HIST + int(e[E_HIST_HEAD])]
    _kalman_tick(e, xh, 3, E_H_TICKS, E_H_RATE, E_H_LEFT)
    _kalman_tick(e, xv, 2, E_V_TICKS, E_V_RATE, E_V_LEFT)
    gate = e[E_GATE]
    baro = fr[F_BARO]
    if fr[F_BARO_FRESH] != 0.0 and math.isfinite(baro):
        r = baro - e[xh]
        if _kalman_update(e, xh, E_PH, 3, E_H_TICKS, E_H_RATE, E_H_LEFT, e[E_SPREAD_H], True,
                          0, baro, e[E_R_BARO], gate):
            e[E_REFUSED] = 0.0
        else:
            e[E_REFUSED] += e[E_BARO_T]
            if e[E_REFUSED] >= e[E_RESET]:
                e[E_EV_R], e[E_EV_REFUSED] = r, e[E_REFUSED]
                events += EV_BARO_RESET
                e[xh] = baro
                e[E_PH] += r * r
                e[E_REFUSED] = 0.0
    gps_fresh = fr[F_GPS_FRESH] != 0.0 and gps_ok
    if gps_fresh:
        # the fix is gps_latency_s old: compared with the climb rate estimated then
        _kalman_update(e, xh, E_PH, 3, E_H_TICKS, E_H_RATE, E_H_LEFT, e[E_SPREAD_H], True, 1,
                       -fr[F_GPS_VD] - oldest + e[xh + 1], e[E_R_GPS], gate)
    # -- airspeed: predict with the specific force along the air-relative velocity
    v = max(e[xv], 1.0)
    gam = math.asin(max(-1.0, min(1.0, e[xh + 1] / v)))
    alpha = th - gam if abs(phi) < 1.2 else e[E_ALPHA]
    f_w = _air_path(alpha, 0.0, fx, fy, fz)  # (β̂ = 0)
    e[xv] += dt * (f_w - G_MPS2 * math.sin(gam) - e[xv + 1])
    pitot = fr[F_PITOT]
    if fr[F_PITOT_FRESH] != 0.0:
        events += _check_pitot(e, fr)
        if e[E_PITOT_FAILED] == 0.0 and math.isfinite(pitot):
            syn = synthetic_airspeed(e, fr)
            if abs(pitot - syn) > PITOT_GATE_MPS:  # (not fused; failed if it goes on)
                e[E_PITOT_OFF] += e[E_PITOT_T]
                if e[E_PITOT_OFF] * e[E_DT] >= PITOT_OFF_S:
                    e[E_PITOT_FAILED] = 1.0
                    e[E_EV_PITOT], e[E_EV_GS], e[E_EV_SYN] = pitot, math.nan, syn
                    events |= EV_PITOT_FAILED
            else:
                e[E_PITOT_OFF] = 0.0
                # the pitot's noise in V grows as the speed falls: σ_V = σ_p / (ρ V)
                sv = max(e[E_PITOT_SIG], 0.05) / (fr[F_RHO] * v)
                _kalman_update(e, xv, E_PV, 2, E_V_TICKS, E_V_RATE, E_V_LEFT,
                               e[E_SPREAD_V], False, 0, pitot, sv * sv, NO_GATE)
    if gps_fresh:
        gs = math.sqrt(fr[F_GPS_VN] * fr[F_GPS_VN] + fr[F_GPS_VE] * fr[F_GPS_VE])
        v_syn = synthetic_airspeed(e, fr)  # (the wind estimated while the pitot worked)
        if e[E_PITOT_FAILED] != 0.0 and math.isfinite(v_syn):
            _kalman_update(e, xv, E_PV, 2, E_V_TICKS, E_V_RATE, E_V_LEFT, e[E_SPREAD_V],
                           False, 0, v_syn, e[E_R_GPS] + 1.0, NO_GATE)
        else:
            e[E_WIND] += 0.02 * ((e[xv] - gs) - e[E_WIND])
    v = max(e[xv], 1.0)
    e[E_GAMMA] = math.asin(max(-1.0, min(1.0, e[xh + 1] / v)))
    if abs(phi) < 1.2:
        e[E_ALPHA] = th - e[E_GAMMA]
    vn, ve, ev = _horizontal(e, fr, gps_ok, dt)
    events += ev
    nan = math.nan
    out[M_T], out[M_H], out[M_V], out[M_GAM], out[M_ALPHA] = (fr[F_T], e[xh], e[xv],
                                                              e[E_GAMMA], e[E_ALPHA])
    out[M_Q], out[M_THR], out[M_THRD] = fr[F_GQ], fr[F_THR], fr[F_THRD]
    out[M_THETA], out[M_PHI], out[M_PSI] = th, phi, fr[F_PSI]
    out[M_P], out[M_R], out[M_BETA], out[M_RHO] = fr[F_GP], fr[F_GR], 0.0, fr[F_RHO]
    fixed = e[E_HAS_FIX] != 0.0
    out[M_LAT] = e[E_POS] if fixed else nan
    out[M_LON] = e[E_POS + 1] if fixed else nan
    out[M_VN] = vn if fixed else nan
    out[M_VE] = ve if fixed else nan
    out[M_VD], out[M_HDD] = -e[xh + 1], acc
    out[M_VDOT] = f_w - G_MPS2 * math.sin(e[E_GAMMA]) - e[xv + 1]
    return events


#: The row's sensor and estimate columns (autopilot.core.signals.SENSOR_SIGNALS), in order.
SENSOR_COLUMNS = 11


@_compile
def sensor_row(fr: Vec, e: Vec, out: Vec) -> None:
    """The row's sensor and estimate columns into ``out`` (:data:`SENSOR_COLUMNS`): the baro
    altitude, ĥ, ḣ̂, the pitot airspeed, V̂, γ̂, α̂, the AHRS pitch, the gyro's q, GPS valid
    and pitot failed (1/0)."""
    out[0], out[1], out[2] = fr[F_BARO], e[E_XH], e[E_XH + 1]
    out[3], out[4], out[5], out[6] = fr[F_PITOT], e[E_XV], e[E_GAMMA], e[E_ALPHA]
    out[7], out[8] = fr[F_THETA], fr[F_GQ]
    out[9] = 1.0 if fr[F_GPS_VALID] != 0.0 else 0.0
    out[10] = 1.0 if e[E_PITOT_FAILED] != 0.0 else 0.0
