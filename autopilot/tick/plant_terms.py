"""The world's per-tick arithmetic, written once: the measurement from JSBSim's raw reads
(:func:`measure_raw`), the flight envelope's test (:func:`envelope_code`) and the truth's
backward-difference chain (:func:`truth_update`, :func:`truth_values`).
:class:`~autopilot.world.plant.FlywingPlant`, :class:`~autopilot.world.envelope.Envelope` and
:class:`~autopilot.world.sim.TruthDerivatives` call these, and a burst
(:mod:`autopilot.tick.step`) compiles the same functions in.

Arrays, SI units and radians; the raw reads are JSBSim's (feet, slugs), in
:data:`RAW_ORDER`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from autopilot.core.frames import air_path_specific_force, down_specific_force
from autopilot.core.units import FT_TO_M, SLUGFT3_TO_KGM3
from autopilot.tick import native as _native

Vec = NDArray[np.float64]

#: Time constant (s) of the filter on the wind's share of the measured dV/dt.
V_DOT_WIND_TAU_S = 0.1

#: The raw reads (names of :mod:`autopilot.world.properties`), in the order :func:`measure_raw`
#: takes them.
RAW_ORDER = ("SIM_TIME", "H_SL", "VT", "VN", "VE", "VD", "TOTAL_WIND_N", "TOTAL_WIND_E",
             "TOTAL_WIND_D", "ALPHA", "Q", "THROTTLE_POS", "THROTTLE_RATE", "THETA", "PHI", "PSI",
             "P", "R", "BETA", "RHO", "LAT", "LON", "ACC_PILOT_X", "ACC_PILOT_Y", "ACC_PILOT_Z",
             "GRAVITY")
RAW_SIZE = len(RAW_ORDER)
#: The measurement vector: :class:`~autopilot.core.messages.Measurement`'s fields in its order
#: (``Measurement(*m.tolist())`` builds one).
M_FIELDS = ("t_s", "h_m", "v_mps", "gamma_rad", "alpha_rad", "q_radps", "throttle_pos",
            "throttle_rate_ps", "theta_rad", "phi_rad", "psi_rad", "p_radps", "r_radps",
            "beta_rad", "rho_kgm3", "lat_rad", "lon_rad", "vn_mps", "ve_mps", "vd_mps",
            "h_ddot_mps2", "v_dot_mps2")
M_SIZE = len(M_FIELDS)
M_T, M_H, M_V, M_GAM, M_ALPHA, M_Q, M_THR, M_THRD, M_THETA, M_PHI, M_PSI = range(11)
M_P, M_R, M_BETA, M_RHO, M_LAT, M_LON, M_VN, M_VE, M_VD, M_HDD, M_VDOT = range(11, 22)
#: The V̇ filter's state: time (s) and airspeed (m/s) of the last measurement, and the
#: wind's share of dV/dt (m/s²).  ``vfilt_reset()`` gives a fresh one.
VFILT_SIZE = 3
#: The envelope vector: v min, v max (m/s), |γ| max, α min, α max (rad), terrain (m), the
#: least height above it (m), the ceiling (m).
ENV_SIZE = 8
#: :func:`envelope_code`'s answers.
ENV_INSIDE, ENV_NONFINITE, ENV_AIRSPEED, ENV_GAMMA, ENV_ALPHA, ENV_GROUND, ENV_CEILING = range(7)

_compile, COMPILED = _native.compiler()
#: The frames' functions, compiled where this module's functions are (they call them).
_down_sf, _air_sf = down_specific_force, air_path_specific_force
if COMPILED == "jit":
    from numba import njit

    _down_sf, _air_sf = njit(down_specific_force), njit(air_path_specific_force)


def vfilt_reset() -> Vec:
    """The V̇ filter before its first measurement (no airspeed yet, no wind share)."""
    return np.array([-math.inf, math.nan, 0.0])


@_compile
def measure_raw(raw: Vec, m: Vec, vfilt: Vec) -> None:
    """The measurement (into ``m``, :data:`M_FIELDS`) from JSBSim's raw reads ``raw``
    (:data:`RAW_ORDER`), advancing the V̇ filter ``vfilt`` when time has moved on.

    Ḧ is the inertial vertical acceleration from the specific force and gravity.  V̇ is what
    perfect sensors give: its inertial share (the specific force along the air-relative
    velocity, less gravity's) exactly, plus the wind's share — seen only in the airspeed
    itself — through a first-order filter of V_DOT_WIND_TAU_S (an air-data computer does not
    differentiate turbulence raw; the flight's estimator with real sensors does the same with
    its gust state).  γ is the air-relative flight-path angle.
    """
    f = FT_TO_M
    t = raw[0]
    vn, ve, vd = raw[3] * f, raw[4] * f, raw[5] * f
    an, ae, ad = vn - raw[6] * f, ve - raw[7] * f, vd - raw[8] * f
    v = raw[2] * f
    alpha, theta, phi, beta = raw[9], raw[13], raw[14], raw[18]
    fx, fy, fz, grav = raw[22], raw[23], raw[24], raw[25]
    h_ddot = -(_down_sf(phi, theta, fx, fy, fz) + grav) * f
    # sqrt of the squares, not hypot: the same correctly rounded operations interpreted and
    # compiled (C's hypot and CPython's differ in the last bit now and then)
    gam_air = math.atan2(-ad, math.sqrt(an * an + ae * ae))
    a_w = _air_sf(alpha, beta, fx, fy, fz) * f - grav * f * math.sin(gam_air)
    last_t, last_v, wind_part = vfilt[0], vfilt[1], vfilt[2]
    if t > last_t:
        if math.isfinite(last_v):
            dt = t - last_t
            wind_part += ((v - last_v) / dt - a_w - wind_part) * min(1.0, dt / V_DOT_WIND_TAU_S)
        vfilt[0], vfilt[1], vfilt[2] = t, v, wind_part
    m[0], m[1], m[2], m[3], m[4], m[5] = t, raw[1] * f, v, gam_air, alpha, raw[10]
    m[6], m[7], m[8], m[9], m[10] = raw[11], raw[12], theta, phi, raw[15]
    m[11], m[12], m[13], m[14] = raw[16], raw[17], beta, raw[19] * SLUGFT3_TO_KGM3
    m[15], m[16], m[17], m[18], m[19] = raw[20], raw[21], vn, ve, vd
    m[20], m[21] = h_ddot, a_w + wind_part


@_compile
def envelope_code(m: Vec, env: Vec) -> int:
    """Whether the state ``m`` (:data:`M_FIELDS`) is inside the envelope ``env``
    (:data:`ENV_SIZE`): :data:`ENV_INSIDE`, or the first bound it is past, in the order
    non-finite, airspeed, flight-path angle, angle of attack, ground, ceiling."""
    if not math.isfinite(m[M_H] + m[M_V] + m[M_GAM] + m[M_ALPHA] + m[M_Q] + m[M_THR]
                         + m[M_THRD] + m[M_THETA] + m[M_PHI]):
        return ENV_NONFINITE
    if not env[0] <= m[M_V] <= env[1]:
        return ENV_AIRSPEED
    if abs(m[M_GAM]) > env[2]:
        return ENV_GAMMA
    if not env[3] <= m[M_ALPHA] <= env[4]:
        return ENV_ALPHA
    if m[M_H] < env[5] + env[6]:
        return ENV_GROUND
    if m[M_H] > env[7]:
        return ENV_CEILING
    return ENV_INSIDE


#: The true derivatives' state (:class:`~autopilot.world.sim.TruthDerivatives` holds one, a
#: burst advances it in place): the difference chain (Ḣ, Ḧ, H⁽³⁾, H⁽⁴⁾, V, V̇, V̈, V⁽³⁾),
#: the known input given this tick and the one before (u_h, u_v each), the number of
#: updates, whether the chain has a first value (1/0), and 1/dt.
TD_PREV, TD_KNOWN_PREV, TD_KNOWN_USED, TD_N, TD_HAS, TD_INV = 0, 8, 10, 12, 13, 14
TD_SIZE = 15
#: What :func:`truth_values` gives: ė_h, ë_h, e_h⁽³⁾, ė_v, ë_v, D_h, D_v.
TV_SIZE = 7


def truth_reset(dt_s: float) -> Vec:
    """The true derivatives' state before the first update, at control period ``dt_s``."""
    td = np.zeros(TD_SIZE)
    td[TD_INV] = 1.0 / dt_s
    return td


@_compile
def truth_update(td: Vec, hd: float, v: float, u_h: float, u_v: float) -> None:
    """Add one tick's true Ḣ ``hd`` (m/s) and V ``v`` (m/s) to the backward-difference chain
    ``td`` (:data:`TD_SIZE`) and the known input (u_h, u_v) the controller computed this
    tick (the values use the one of the tick before, where the differences are centred)."""
    if td[TD_HAS] == 0.0:
        td[0], td[1], td[2], td[3], td[4], td[5], td[6], td[7] = (hd, 0.0, 0.0, 0.0, v, 0.0,
                                                                  0.0, 0.0)
    else:
        inv = td[TD_INV]
        h2 = (hd - td[0]) * inv
        h3 = (h2 - td[1]) * inv
        h4 = (h3 - td[2]) * inv
        v1 = (v - td[4]) * inv
        v2 = (v1 - td[5]) * inv
        v3 = (v2 - td[6]) * inv
        td[0], td[1], td[2], td[3], td[4], td[5], td[6], td[7] = hd, h2, h3, h4, v, v1, v2, v3
    td[TD_KNOWN_USED], td[TD_KNOWN_USED + 1] = td[TD_KNOWN_PREV], td[TD_KNOWN_PREV + 1]
    td[TD_KNOWN_PREV], td[TD_KNOWN_PREV + 1] = u_h, u_v
    td[TD_N] += 1.0
    td[TD_HAS] = 1.0


@_compile
def truth_values(td: Vec, h_dot: float, h_ddot: float, h_dddot: float, h_d4: float,
                 v_dot: float, v_ddot: float, v_d3: float, out: Vec) -> None:
    """The true ė_h, ë_h, e_h⁽³⁾, ė_v, ë_v and the lumped disturbances D_h, D_v into ``out``
    (:data:`TV_SIZE`), from the chain ``td`` and the reference's derivatives at the last
    update: e⁽ⁿ⁾ = chain − ref⁽ⁿ⁾, D = e⁽ⁿ⁾ − u (the known input of the tick before).  Until
    the chain is filled (four updates) only ė_h is known; the rest are 0."""
    out[0] = td[0] - h_dot
    if td[TD_N] <= 4.0:
        out[1] = out[2] = out[3] = out[4] = out[5] = out[6] = 0.0
        return
    out[1], out[2], out[3], out[4] = td[1] - h_ddot, td[2] - h_dddot, td[5] - v_dot, \
        td[6] - v_ddot
    out[5] = (td[3] - h_d4) - td[TD_KNOWN_USED]
    out[6] = (td[7] - v_d3) - td[TD_KNOWN_USED + 1]
