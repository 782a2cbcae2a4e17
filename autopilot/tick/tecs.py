"""The ``tecs`` law's tick: ArduPlane's AP_TECS and AP_PitchController (the port in
:mod:`autopilot.tick.ap_tecs` and :mod:`autopilot.tick.ap_pitch`) run as ArduPlane runs them,
with flywing's servo mapping.  One function, :func:`tecs_law_tick`, over two vectors: it is
the law the registered controller calls (:mod:`autopilot.controllers.tecs.law`) and the law a
burst flies (:mod:`autopilot.tick.step`); numba compiles it, and the same source runs
interpreted.

Rates.  flywing ticks at 1 kHz; ArduPlane runs TECS (``update_50hz`` and
``update_pitch_throttle``) at 50 Hz and its pitch controller in ``stabilize()`` at the main
loop's rate, 50 Hz by default (SCHED_LOOP_RATE).  So every ``every``-th tick (every =
round(1/(50 Hz·dt))) runs all three, in ArduPlane's order, and the elevator and throttle
commands are held between those ticks, as a 50 Hz autopilot's servo outputs are.

Mapping (docs/tecs.md):

* height and climb rate: the measured height (m) and −v_d (m/s) (upstream's EKF branch);
* the height demand: the reference and its rate, followed without HDEM_TCONST's lag (every
  flywing reference is a trajectory: the paper's profile or a shaped schedule; the one
  deviation of the port, :func:`~autopilot.tick.ap_tecs.pack_params`);
* the accelerometer: the port's ``_vel_dot`` sample is −sin θ·g + a_x, which is the airspeed
  rate along the body axis; flywing's measurement carries V̇ itself (``v_dot_mps2``), so a_x
  is given as V̇ + sin θ·g and the sample is V̇.  When V̇ is not measured (NaN) the sample is
  0: the speed filter then estimates the rate alone, as a TECS without an IMU would;
* airspeed: the measured true airspeed as EAS with EAS2TAS = 1 (flywing's flights are below
  300 m, where they differ by < 3 %);
* the pitch controller's output (centidegrees, ±4500, + nose up) is an elevator deflection
  δe = δe_trim − (out/4500)·δe_max (ArduPlane's servo: ±4500 is full travel either side of
  SERVO2_TRIM; flywing's δe > 0 is nose down), clipped at ±δe_max;
* the throttle demand (0…1) is the throttle command.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from autopilot.tick import native as _native
from autopilot.tick.ap_pitch import (
    C_DESIRED,
    C_INTEG,
    Q_AMAX,
    Q_AMIN,
    Q_SCALING,
    C,
    Q,
    ap_pitch_servo_out,
    ap_speed_scaler,
    new_pitch_state,
)
from autopilot.tick.ap_tecs import (
    CLIP_NONE,
    GRAVITY_MSS,
    S_BAD_DESCENT,
    S_FF_THR,
    S_HDEM,
    S_HIN_RATE,
    S_HRATE,
    S_IKE,
    S_ISEB,
    S_ITHR,
    S_PITCH,
    S_STE_ERR,
    S_TAS,
    S_TASADJ,
    S_THR,
    S_THR_CLIP,
    S_UNDERSPEED,
    S_VDOT,
    P,
    S,
    ap_tecs_update_50hz,
    ap_tecs_update_pitch_throttle,
    new_state,
)
from autopilot.tick.kernel import SCHEME_OUT, Layout

Vec = NDArray[np.float64]

_compile, COMPILED = _native.compiler()

#: SHA-256 of ap_tecs.py followed by ap_pitch.py.  numba's on-disk cache keys
#: :func:`tecs_law_tick` on this file alone, and a cached tecs_law_tick carries the port's
#: functions compiled into it, so an edit of the port alone would leave the JIT flying the old
#: port; this line changes with them (tests/test_tecs.py checks it), which invalidates it.
PORT_SHA256 = "26070c30712405f2a64b76d0c5de3b9fffafe3a40e04da325bc103abc8205ab2"

#: How often ArduPlane runs TECS and (at its default loop rate) the pitch controller, Hz.
TECS_RATE_HZ = 50.0
#: ArduPlane's servo output for full surface travel either side of trim (centidegrees).
SERVO_FULL_CD = 4500.0

#: The law's constants after AP_TECS's (:data:`~autopilot.tick.ap_tecs.P`) and
#: AP_PitchController's (:data:`~autopilot.tick.ap_pitch.Q`) parameters: ticks per 50 Hz
#: update, the tick (s), the elevator's servo trim and travel (rad).
LAW = Layout("tecs law constants", (("every", 1), ("tick_s", 1), ("elevator_trim_rad", 1),
                                    ("elevator_limit_rad", 1)))
#: The law's own state after AP_TECS's (:data:`~autopilot.tick.ap_tecs.S`) and the pitch
#: controller's (:data:`~autopilot.tick.ap_pitch.C`): the tick count, the held commands
#: (rad, 0…1), their saturation flags (1/0), the pitch-rate demand (rad/s) and the servo
#: output (fraction of full travel, + nose up).  (The first update needs no flag of its own:
#: the port's first-call flags reset it, whatever dt it is given.)
HELD = Layout("tecs law state", (("k", 1), ("elevator_rad", 1), ("throttle", 1),
                                 ("elevator_saturated", 1), ("throttle_saturated", 1),
                                 ("q_dem_radps", 1), ("servo", 1)))

ST_SIZE = S.size + C.size + HELD.size
#: Where each part starts in the law's parameter and state vectors.
PRM_Q, PRM_LAW = P.size, P.size + Q.size
ST_C, ST_HELD = S.size, S.size + C.size
_EVERY, _TICK, _TRIM, _LIMIT = (PRM_LAW + LAW[f] for f in ("every", "tick_s",
                                                            "elevator_trim_rad",
                                                            "elevator_limit_rad"))
_K, _DE, _THR, _SAT_E, _SAT_T, _QDEM, _SERVO = (
    ST_HELD + HELD[f] for f in ("k", "elevator_rad", "throttle", "elevator_saturated",
                                "throttle_saturated", "q_dem_radps", "servo"))

#: The logged diagnostics: (field, where in the state vector).  A row's values are read from
#: the state at these offsets, by Python and by a burst alike.
DIAGNOSTICS: tuple[tuple[str, int], ...] = (
    ("h_dem_m", S_HDEM), ("h_rate_dem_mps", S_HRATE), ("tas_dem_mps", S_TASADJ),
    ("tas_est_mps", S_TAS), ("vel_dot_mps2", S_VDOT), ("ste_err", S_STE_ERR),
    ("ff_throttle", S_FF_THR), ("integ_thr", S_ITHR), ("integ_seb", S_ISEB),
    ("integ_ke", S_IKE), ("pitch_dem_rad", S_PITCH), ("q_dem_radps", _QDEM),
    ("pitch_integ", ST_C + C_INTEG), ("servo", _SERVO), ("underspeed", S_UNDERSPEED),
    ("bad_descent", S_BAD_DESCENT),
)
DIAG_INDEX = np.array([i for _, i in DIAGNOSTICS], dtype=np.int64)

_O = SCHEME_OUT.offset
_O_DE, _O_DT = _O["elevator_rad"], _O["throttle"]
_O_SAT_E, _O_SAT_T, _O_GUARD = (_O["elevator_saturated"], _O["throttle_saturated"],
                                _O["guard_active"])
_O_BAD, _O_UH, _O_UV = _O["bad_measurement"], _O["u_h_known"], _O["u_v_known"]


def new_law_state() -> Vec:
    """The state of a law that has not flown: the port's as constructed, no update yet."""
    st = np.zeros(ST_SIZE)
    st[:ST_C] = new_state()
    st[ST_C:ST_HELD] = new_pitch_state()
    return st


def pack_law(p: Vec, q: Vec, dt_s: float, elevator_trim_rad: float,
             elevator_limit_rad: float) -> Vec:
    """The law's parameter vector: AP_TECS's ``p`` and the pitch controller's ``q`` (as
    :func:`~autopilot.tick.ap_tecs.pack_params` and :func:`~autopilot.tick.ap_pitch.
    pack_pitch_params` make them), flown at flywing's tick ``dt_s`` (s) with the elevator's
    servo trim and travel (rad)."""
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be a finite number > 0, got {dt_s!r}")
    if not (math.isfinite(elevator_limit_rad) and elevator_limit_rad > 0.0):
        raise ValueError(f"elevator_limit_rad must be > 0, got {elevator_limit_rad!r}")
    if not (math.isfinite(elevator_trim_rad) and abs(elevator_trim_rad) < elevator_limit_rad):
        raise ValueError(f"elevator_trim_rad must be within ±elevator_limit_rad, got "
                         f"{elevator_trim_rad!r}")
    every = max(1, round(1.0 / (TECS_RATE_HZ * dt_s)))
    law = LAW.pack(every=float(every), tick_s=dt_s, elevator_trim_rad=elevator_trim_rad,
                   elevator_limit_rad=elevator_limit_rad)
    return np.concatenate([p, q, law])


@_compile
def tecs_law_tick(prm: Vec, st: Vec, out: Vec, t_s: float, h_m: float, climb_mps: float,
                  v_mps: float, v_dot_mps2: float, theta_rad: float, phi_rad: float,
                  q_radps: float, h_dem_m: float, h_dot_dem_mps: float,
                  v_dem_mps: float) -> bool:
    """One flywing tick of the law at time ``t_s`` (s): on every ``every``-th tick AP_TECS's
    ``update_50hz`` and ``update_pitch_throttle`` and the pitch controller's
    ``get_servo_out`` run on the measurement (height m, climb rate m/s, true airspeed m/s,
    its rate m/s² or NaN, pitch and bank rad, pitch rate rad/s) and the demands (height m,
    its rate m/s, airspeed m/s); between them the commands are held.  The demand's rate is
    read only when the parameters follow a trajectory
    (:func:`~autopilot.tick.ap_tecs.pack_params`).  The command and its flags go into
    ``out`` at :data:`~autopilot.tick.kernel.SCHEME_OUT`'s offsets.  False, with nothing
    changed: a value the law reads is not finite, or the airspeed is not > 0 (the caller
    holds the last command)."""
    if not (math.isfinite(t_s + h_m + climb_mps + v_mps + theta_rad + phi_rad + q_radps
                          + h_dem_m + h_dot_dem_mps + v_dem_mps) and v_mps > 0.0):
        return False
    p = prm[:PRM_Q]
    q = prm[PRM_Q:PRM_LAW]
    s = st[:ST_C]
    c = st[ST_C:ST_HELD]
    every = int(prm[_EVERY])
    k = int(st[_K])
    if k % every == 0:
        dt = every * prm[_TICK]
        vdot = v_dot_mps2 if math.isfinite(v_dot_mps2) else 0.0
        ax = vdot + math.sin(theta_rad) * GRAVITY_MSS
        ap_tecs_update_50hz(p, s, dt, h_m, climb_mps, ax, theta_rad, v_mps, 1.0)
        cphi = math.cos(phi_rad)
        load = 1.0 / max(abs(cphi), 0.1)
        s[S_HIN_RATE] = h_dot_dem_mps
        ap_tecs_update_pitch_throttle(p, s, t_s, dt, h_dem_m, v_dem_mps, theta_rad, phi_rad,
                                      load)
        scaler = ap_speed_scaler(v_mps, q[Q_SCALING], q[Q_AMIN], q[Q_AMAX])
        err_cd = math.degrees(s[S_PITCH] - theta_rad) * 100.0
        servo_cd = ap_pitch_servo_out(q, c, err_cd, scaler, False, phi_rad, theta_rad,
                                      q_radps, v_mps, 1.0, dt, t_s * 1000.0)
        limit = prm[_LIMIT]
        de = prm[_TRIM] - servo_cd / SERVO_FULL_CD * limit
        sat_e = abs(servo_cd) >= SERVO_FULL_CD or abs(de) >= limit
        de = -limit if de < -limit else limit if de > limit else de
        st[_DE] = de
        st[_THR] = s[S_THR]
        st[_SAT_E] = 1.0 if sat_e else 0.0
        st[_SAT_T] = 0.0 if s[S_THR_CLIP] == CLIP_NONE else 1.0
        st[_QDEM] = math.radians(c[C_DESIRED])
        st[_SERVO] = servo_cd / SERVO_FULL_CD
    st[_K] = k + 1.0
    out[_O_DE] = st[_DE]
    out[_O_DT] = st[_THR]
    out[_O_SAT_E] = st[_SAT_E]
    out[_O_SAT_T] = st[_SAT_T]
    out[_O_GUARD] = 0.0
    out[_O_BAD] = 0.0
    out[_O_UH] = 0.0  # TECS has no model: nothing known is given to the true derivatives
    out[_O_UV] = 0.0
    return True
