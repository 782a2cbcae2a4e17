"""The realistic sensor suite's tick, written once: :func:`sensors_tick` turns the true state
and specific force of one tick into the readings of the IMU, barometer, pitot, GPS and AHRS
(a :data:`FRAME` vector), advancing the suite's state (:data:`SENS`) in place.
:class:`~autopilot.world.sensors.suite.SensorSuite` calls it tick by tick and a burst
(:mod:`autopilot.tick.step`) calls it on the suite's own vectors.  What each sensor models
and why: :mod:`autopilot.world.sensors.suite`.

The noise is drawn where it is used, from the suite's own streams (:data:`STREAMS`, one per
noise source, keyed by the flight's seed: :mod:`autopilot.tick.rng`): draw ``3k + i`` of a
three-axis stream is axis ``i`` at tick ``k``, draw ``k`` of a one-value stream is tick
``k``'s.  A sensor's noise is therefore the same whatever the other sensors are and however
often they sample, and a tick flown in a burst draws what the same tick flown alone does.

A GPS fix is delivered ``gps_latency_s`` after its time of validity: a ring of pending fixes
after the fixed fields of :data:`SENS` ((due tick, t, lat, lon, alt, vn, ve, vd) each).
Timed sensor faults are rows of a fault table (:data:`FAULT_COLS`: kind, start s, duration s,
value, axis), evaluated here at the reading's time.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from autopilot.core.frames import EARTH_R_M, G_MPS2
from autopilot.tick import native as _native
from autopilot.tick.kernel import Layout
from autopilot.tick.plant_terms import (
    M_H,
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
    M_VE,
    M_VN,
)
from autopilot.tick.rng import normal

Vec = NDArray[np.float64]

_compile, COMPILED = _native.compiler()

#: The baro's reference pressure (Pa): the altitude it reads is relative to it.
P0_PA = 101325.0
#: The suite's noise streams, in the order of their keys in :data:`SENS`: the per-tick ones
#: (gyro white, gyro-bias walk, accelerometer white, accelerometer-bias walk, AHRS white,
#: AHRS Gauss–Markov drive: three axes each; baro-bias walk), the sample ones (baro, pitot,
#: GPS position drive and velocity, three axes each) and the initial AHRS and GPS errors
#: (three draws each, counters 0–2).
STREAMS = ("gyro", "gyro_bias", "accel", "accel_bias", "ahrs", "ahrs_gm", "baro_bias",
           "baro", "pitot", "gps_pos", "gps_vel", "ahrs_init", "gps_init")
#: The stream number of STREAMS[0] (the others follow): the suite's range of
#: :func:`autopilot.tick.rng.stream_key`'s stream numbers.
STREAM0 = 0x5E4500
(K_GYRO, K_GYRO_B, K_ACC, K_ACC_B, K_AHRS, K_AHRS_GM, K_BARO_B, K_BARO, K_PITOT, K_GPS_POS,
 K_GPS_VEL, K_AHRS_INIT, K_GPS_INIT) = range(len(STREAMS))
#: The per-tick streams' σ (their first seven, scaled: the white noises' σ, the walks' σ·√dt,
#: the Gauss–Markov drive's σ·√(1 − a²); each times the flight's noise scale).
N_TICK_SIG = 7

#: The suite's constants and state.  Constants: dt (s), the samples' periods in ticks (baro,
#: pitot, GPS), the GPS latency in ticks, the AHRS and GPS Gauss-Markov factors, the GPS
#: drive σ (north, east, down m), the baro σ and quantum (Pa), the pitot lag (s), bias and σ
#: (Pa) — each σ times the flight's noise scale — the GPS velocity σ (m/s) and that scale,
#: the per-tick streams' σ (:data:`N_TICK_SIG`) and every stream's key (:data:`STREAMS`).
#: State: the tick count k, the gyro and
#: accelerometer biases, the AHRS error (rad), the baro bias (Pa), the last baro altitude (m),
#: the lagged dynamic pressure (Pa; NaN: none yet), the frozen pitot pressure (Pa; NaN: not
#: frozen), the last pitot airspeed (m/s), the frozen gyro rates (NaN: not frozen), the GPS
#: error (north, east, down m), the last delivered fix (has one, t, lat, lon, alt, vn, ve,
#: vd), the ring of pending fixes (head, count).
SENS = Layout("sensors", (
    ("dt_s", 1), ("baro_n", 1), ("pitot_n", 1), ("gps_n", 1), ("gps_lag", 1), ("ahrs_a", 1),
    ("gps_a", 1), ("gps_drive", 3), ("baro_sigma_pa", 1), ("baro_quantum_pa", 1),
    ("pitot_lag_s", 1), ("pitot_bias_pa", 1), ("pitot_sigma_pa", 1), ("gps_vel_sigma", 1),
    ("noise_scale", 1), ("tick_sigma", N_TICK_SIG), ("keys", len(STREAMS)), ("k", 1),
    ("gyro_b", 3), ("acc_b", 3),
    ("ahrs_e", 3),
    ("baro_b_pa", 1), ("baro_h", 1), ("pitot_lag_q", 1), ("pitot_frozen", 1), ("pitot_v", 1),
    ("gyro_frozen", 3), ("gps_e", 3), ("has_gps", 1), ("gps", 7), ("q_head", 1),
    ("q_count", 1), ("acc_frozen", 3), ("live_scale", 1),
))
_S = SENS.offset
S_DT, S_BARO_N, S_PITOT_N, S_GPS_N, S_GPS_LAG = (_S["dt_s"], _S["baro_n"], _S["pitot_n"],
                                                 _S["gps_n"], _S["gps_lag"])
S_AHRS_A, S_GPS_A, S_GPS_DRIVE = _S["ahrs_a"], _S["gps_a"], _S["gps_drive"]
S_BARO_SIG, S_BARO_Q, S_PITOT_LAG, S_PITOT_BIAS, S_PITOT_SIG, S_GPS_VSIG, S_SCALE = (
    _S["baro_sigma_pa"], _S["baro_quantum_pa"], _S["pitot_lag_s"], _S["pitot_bias_pa"],
    _S["pitot_sigma_pa"], _S["gps_vel_sigma"], _S["noise_scale"])
S_TSIG, S_KEYS = _S["tick_sigma"], _S["keys"]
S_K, S_GYRO_B, S_ACC_B, S_AHRS_E = _S["k"], _S["gyro_b"], _S["acc_b"], _S["ahrs_e"]
S_BARO_B, S_BARO_H, S_PITOT_LQ, S_PITOT_FROZEN, S_PITOT_V = (
    _S["baro_b_pa"], _S["baro_h"], _S["pitot_lag_q"], _S["pitot_frozen"], _S["pitot_v"])
S_GYRO_FROZEN, S_GPS_E, S_HAS_GPS, S_GPS, S_Q_HEAD, S_Q_COUNT = (
    _S["gyro_frozen"], _S["gps_e"], _S["has_gps"], _S["gps"], _S["q_head"], _S["q_count"])
S_ACC_FROZEN, S_LIVE = _S["acc_frozen"], _S["live_scale"]
#: Where the ring of pending fixes starts; an entry: due tick, then the fix's seven values.
S_RING = SENS.size
Q_ENTRY = 8

#: The readings of one tick, in the order of
#: :class:`~autopilot.world.sensors.suite.SensorFrame`'s fields (flags 1/0).
FRAME = Layout("sensor frame", tuple((name, 1) for name in (
    "t_s", "gyro_p_radps", "gyro_q_radps", "gyro_r_radps", "acc_x_mps2", "acc_y_mps2",
    "acc_z_mps2", "baro_h_m", "baro_fresh", "pitot_v_mps", "pitot_fresh", "gps_valid",
    "gps_fresh", "gps_time_s", "gps_lat_rad", "gps_lon_rad", "gps_alt_m", "gps_vn_mps",
    "gps_ve_mps", "gps_vd_mps", "ahrs_phi_rad", "ahrs_theta_rad", "ahrs_psi_rad",
    "throttle_pos", "throttle_rate_ps", "rho_kgm3")))
_F = FRAME.offset
F_T, F_GP, F_GQ, F_GR, F_AX, F_AY, F_AZ = (_F["t_s"], _F["gyro_p_radps"], _F["gyro_q_radps"],
                                          _F["gyro_r_radps"], _F["acc_x_mps2"],
                                          _F["acc_y_mps2"], _F["acc_z_mps2"])
F_BARO, F_BARO_FRESH, F_PITOT, F_PITOT_FRESH = (_F["baro_h_m"], _F["baro_fresh"],
                                                _F["pitot_v_mps"], _F["pitot_fresh"])
F_GPS_VALID, F_GPS_FRESH, F_GPS_T = _F["gps_valid"], _F["gps_fresh"], _F["gps_time_s"]
F_GPS_LAT, F_GPS_LON, F_GPS_ALT = _F["gps_lat_rad"], _F["gps_lon_rad"], _F["gps_alt_m"]
F_GPS_VN, F_GPS_VE, F_GPS_VD = _F["gps_vn_mps"], _F["gps_ve_mps"], _F["gps_vd_mps"]
F_PHI, F_THETA, F_PSI = _F["ahrs_phi_rad"], _F["ahrs_theta_rad"], _F["ahrs_psi_rad"]
F_THR, F_THRD, F_RHO = _F["throttle_pos"], _F["throttle_rate_ps"], _F["rho_kgm3"]

#: The fault table's columns and kinds (the order of suite.FAULT_KINDS).
FAULT_COLS = 5
FAULT_GPS_DROPOUT, FAULT_BARO_STEP, FAULT_PITOT_BLOCKED, FAULT_GYRO_STUCK = 0.0, 1.0, 2.0, 3.0
#: A GPS glitch: its row's value column is the fixes' north offset (m), the last column the
#: east offset (m).  A stuck accelerometer axis: the last column the axis (0 x, 1 y, 2 z).
FAULT_GPS_GLITCH, FAULT_ACCEL_STUCK = 4.0, 5.0
#: Every noise σ and random walk scaled by the row's value column (a live noise scale).
FAULT_NOISE_SCALE = 6.0

@_compile
def _active(faults: NDArray[np.float64], kind: float, t: float) -> int:
    """The row of the first fault of ``kind`` active at t (-1: none)."""
    for i in range(faults.shape[0]):
        if faults[i, 0] == kind and faults[i, 1] <= t < faults[i, 1] + faults[i, 2]:
            return i
    return -1


@_compile
def _hold_stuck(ss: Vec, frozen: int, faults: NDArray[np.float64], kind: float, t: float,
                x: float, y: float, z: float) -> tuple[float, float, float]:
    """Three axes' readings with those that a fault of ``kind`` holds stuck at t replaced by
    the value they had when it began (held in ``ss[frozen:frozen + 3]``; NaN: not stuck)."""
    stuck_x = stuck_y = stuck_z = False
    for i in range(faults.shape[0]):
        if faults[i, 0] == kind and faults[i, 1] <= t < faults[i, 1] + faults[i, 2]:
            axis = int(faults[i, 4])
            stuck_x, stuck_y, stuck_z = (stuck_x or axis == 0, stuck_y or axis == 1,
                                         stuck_z or axis == 2)
    out_x = _held(ss, frozen, stuck_x, x)
    out_y = _held(ss, frozen + 1, stuck_y, y)
    out_z = _held(ss, frozen + 2, stuck_z, z)
    return out_x, out_y, out_z


@_compile
def _held(ss: Vec, slot: int, stuck: bool, value: float) -> float:
    """``value``, or while ``stuck`` the one held since it stuck (``ss[slot]``; released when
    not stuck)."""
    if not stuck:
        ss[slot] = math.nan
        return value
    if math.isnan(ss[slot]):
        ss[slot] = value
    return ss[slot]


@_compile
def _z(ss: Vec, stream: int, counter: int) -> float:
    """Draw ``counter`` of the suite's stream ``stream`` (a K_* index): a standard normal."""
    return normal(ss[S_KEYS + stream], counter)


@_compile
def _tick_noise(ss: Vec, stream: int, counter: int) -> float:
    """σ · draw ``counter`` of the per-tick stream ``stream`` (0 with no draw when σ is 0)."""
    sig = ss[S_TSIG + stream] * ss[S_LIVE]
    return sig * _z(ss, stream, counter) if sig != 0.0 else 0.0


@_compile
def sensors_tick(ss: Vec, faults: NDArray[np.float64], m: Vec, fx: float, fy: float,
                 fz: float, fr: Vec) -> None:
    """The readings (into ``fr``, :data:`FRAME`) at the true state ``m`` (M_FIELDS) with the
    true specific force (fx, fy, fz) (body axes, m/s²); advances ``ss`` (:data:`SENS`)."""
    k, t = int(ss[S_K]), m[M_T]
    j = _active(faults, FAULT_NOISE_SCALE, t)
    ss[S_LIVE] = faults[j, 3] if j >= 0 else 1.0  # (× the spec's own noise_scale)
    live = ss[S_LIVE]
    a = ss[S_AHRS_A]
    for i in range(3):
        c = 3 * k + i
        ss[S_GYRO_B + i] += _tick_noise(ss, K_GYRO_B, c)
        ss[S_ACC_B + i] += _tick_noise(ss, K_ACC_B, c)
        ss[S_AHRS_E + i] = a * ss[S_AHRS_E + i] + _tick_noise(ss, K_AHRS_GM, c)
    gb, ab, ae = S_GYRO_B, S_ACC_B, S_AHRS_E
    gp = m[M_P] + ss[gb] + _tick_noise(ss, K_GYRO, 3 * k)
    gq = m[M_Q] + ss[gb + 1] + _tick_noise(ss, K_GYRO, 3 * k + 1)
    gr = m[M_R] + ss[gb + 2] + _tick_noise(ss, K_GYRO, 3 * k + 2)
    gp, gq, gr = _hold_stuck(ss, S_GYRO_FROZEN, faults, FAULT_GYRO_STUCK, t, gp, gq, gr)
    rho, grav = m[M_RHO], G_MPS2
    # barometer: static pressure (linear in h), drifting, quantised
    baro_fresh = k % int(ss[S_BARO_N]) == 0
    ss[S_BARO_B] += _tick_noise(ss, K_BARO_B, k)
    if baro_fresh:
        j = _active(faults, FAULT_BARO_STEP, t)
        step_pa = -faults[j, 3] * rho * grav if j >= 0 else 0.0
        p = (P0_PA - rho * grav * m[M_H] + ss[S_BARO_B] + step_pa
             + ss[S_BARO_SIG] * live * _z(ss, K_BARO, k))
        q = ss[S_BARO_Q]
        if q > 0.0:
            p = round(p / q) * q
        ss[S_BARO_H] = (P0_PA - p) / (rho * grav)
    # pitot: differential pressure through a first-order tubing lag
    v = m[M_V]
    qbar = 0.5 * rho * v * v
    lag = ss[S_PITOT_LQ]
    if math.isnan(lag):
        lag = qbar
    elif ss[S_PITOT_LAG] > 0.0:
        lag += (qbar - lag) * min(1.0, ss[S_DT] / ss[S_PITOT_LAG])
    else:
        lag = qbar
    ss[S_PITOT_LQ] = lag
    pitot_fresh = k % int(ss[S_PITOT_N]) == 0
    if pitot_fresh:
        j = _active(faults, FAULT_PITOT_BLOCKED, t)
        if j >= 0:  # (its value > 0: the pressure it reads, Pa; else it freezes where it is)
            if math.isnan(ss[S_PITOT_FROZEN]):
                ss[S_PITOT_FROZEN] = faults[j, 3] if faults[j, 3] > 0.0 else lag
            dp = ss[S_PITOT_FROZEN]
        else:
            ss[S_PITOT_FROZEN] = math.nan
            dp = lag + ss[S_PITOT_BIAS] + ss[S_PITOT_SIG] * live * _z(ss, K_PITOT, k)
        ss[S_PITOT_V] = math.sqrt(2.0 * max(dp, 0.0) / rho)
    # GPS: sampled at its rate, delivered after its latency, Gauss-Markov position error
    q0 = S_RING
    cap = (ss.shape[0] - q0) // Q_ENTRY
    dropout = _active(faults, FAULT_GPS_DROPOUT, t) >= 0
    if dropout:  # the receiver has lost its fix: nothing pending, nothing held
        ss[S_HAS_GPS] = 0.0
        ss[S_Q_COUNT] = 0.0
    if k % int(ss[S_GPS_N]) == 0:
        ga = ss[S_GPS_A]
        for i in range(3):
            ss[S_GPS_E + i] = (ga * ss[S_GPS_E + i]
                               + ss[S_GPS_DRIVE + i] * live * _z(ss, K_GPS_POS, 3 * k + i))
        vs = ss[S_GPS_VSIG] * ss[S_SCALE] * live
        vel_n, vel_e, vel_d = (_z(ss, K_GPS_VEL, 3 * k) * vs, _z(ss, K_GPS_VEL, 3 * k + 1) * vs,
                               _z(ss, K_GPS_VEL, 3 * k + 2) * vs)
        en, ee, ed = ss[S_GPS_E], ss[S_GPS_E + 1], ss[S_GPS_E + 2]
        g = _active(faults, FAULT_GPS_GLITCH, t)
        if g >= 0:  # (a glitch: the fix off by a fixed offset, the error model untouched)
            en, ee = en + faults[g, 3], ee + faults[g, 4]
        lat = m[M_LAT] + en / EARTH_R_M
        lon = m[M_LON] + ee / (EARTH_R_M * math.cos(m[M_LAT]))
        if not dropout:
            cnt = int(ss[S_Q_COUNT])
            e = q0 + ((int(ss[S_Q_HEAD]) + cnt) % cap) * Q_ENTRY
            ss[e] = k + ss[S_GPS_LAG]
            ss[e + 1], ss[e + 2], ss[e + 3], ss[e + 4] = t, lat, lon, m[M_H] - ed
            ss[e + 5], ss[e + 6], ss[e + 7] = m[M_VN] + vel_n, m[M_VE] + vel_e, m[M_VD] + vel_d
            ss[S_Q_COUNT] = cnt + 1.0
    gps_fresh = False
    while ss[S_Q_COUNT] > 0.0:
        e = q0 + int(ss[S_Q_HEAD]) * Q_ENTRY
        # at k = 0 the receiver was tracking before the simulation began: it reports the
        # state then (every later fix arrives gps_latency_s after its time of validity)
        if not (k == 0 or ss[e] <= k):
            break
        for i in range(7):
            ss[S_GPS + i] = ss[e + 1 + i]
        ss[S_HAS_GPS] = 1.0
        ss[S_Q_HEAD] = (int(ss[S_Q_HEAD]) + 1) % cap
        ss[S_Q_COUNT] -= 1.0
        gps_fresh = True
        if k == 0:
            break
    ss[S_K] = k + 1.0
    has = ss[S_HAS_GPS] != 0.0
    fr[F_T], fr[F_GP], fr[F_GQ], fr[F_GR] = t, gp, gq, gr
    fr[F_AX], fr[F_AY], fr[F_AZ] = _hold_stuck(
        ss, S_ACC_FROZEN, faults, FAULT_ACCEL_STUCK, t,
        fx + ss[ab] + _tick_noise(ss, K_ACC, 3 * k),
        fy + ss[ab + 1] + _tick_noise(ss, K_ACC, 3 * k + 1),
        fz + ss[ab + 2] + _tick_noise(ss, K_ACC, 3 * k + 2))
    fr[F_BARO], fr[F_BARO_FRESH] = ss[S_BARO_H], 1.0 if baro_fresh else 0.0
    fr[F_PITOT], fr[F_PITOT_FRESH] = ss[S_PITOT_V], 1.0 if pitot_fresh else 0.0
    fr[F_GPS_VALID] = 1.0 if has and not dropout else 0.0
    fr[F_GPS_FRESH] = 1.0 if gps_fresh and not dropout else 0.0
    for i in range(7):
        fr[F_GPS_T + i] = ss[S_GPS + i] if has else math.nan
    fr[F_PHI] = m[M_PHI] + ss[ae] + _tick_noise(ss, K_AHRS, 3 * k)
    fr[F_THETA] = m[M_THETA] + ss[ae + 1] + _tick_noise(ss, K_AHRS, 3 * k + 1)
    fr[F_PSI] = m[M_PSI] + ss[ae + 2] + _tick_noise(ss, K_AHRS, 3 * k + 2)
    fr[F_THR], fr[F_THRD], fr[F_RHO] = m[M_THR], m[M_THRD], rho
