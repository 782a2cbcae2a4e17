"""ArduPlane's pitch loop, ported as pure per-tick functions: ``AP_PitchController`` on
``AC_PID`` with its ``SlewLimiter``, and ``Plane::calc_speed_scaler``.

Sources read (ArduPilot/ardupilot; docs/tecs_port.md has the versions and every deviation):
``libraries/APM_Control/AP_PitchController.cpp`` (the AC_PID-based controller),
``libraries/AC_PID/AC_PID.cpp`` (``update_all``, ``update_i``), ``libraries/Filter/
SlewLimiter.cpp`` (the version with MODIFIER_GAIN and the 25 Hz slew-rate filter) and
``ArduPlane/Attitude.cpp`` (``calc_speed_scaler``).

The chain of one tick (:func:`ap_pitch_servo_out`): the pitch error over PTCH2SRV_TCONST is a
rate demand (deg/s), plus the turn-coordination offset (PTCH2SRV_RLL), within RMAX_UP/DN,
reduced past the roll limit; AC_PID runs on that demand and the gyro's q, both in rad/s and
scaled by the speed scaler squared, with the target filtered at FLTT (3 Hz), the error at
FLTE (0: none), its derivative at FLTD (12 Hz), the P + D slew limiter (SMAX), and the
integrator frozen at |output| ≥ 45° or at low airspeed; FF is added outside AC_PID, scaled by
1/(scaler·EAS2TAS).  The output is upstream's: centidegrees of elevator, ±4500, positive =
nose up (flywing's δe sign is the caller's to apply).

Rate: the functions take dt; ArduPlane runs the controller in ``stabilize()`` at the main
loop rate, and the intended wiring runs it at 50 Hz with TECS (docs/tecs_port.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from autopilot.tick import native as _native
from autopilot.tick.ap_tecs import GRAVITY_MSS, PlaneParams, ap_constrain
from autopilot.tick.kernel import Layout

Vec = NDArray[np.float64]

_compile, COMPILED = _native.compiler()

#: SlewLimiter.h: exceedance events kept per sign, the window (ms), the modifier's gain on
#: the excess, the cut-off of the slew-rate filter (Hz).
SLEW_N_EVENTS = 2
SLEW_WINDOW_MS = 300.0
SLEW_MODIFIER_GAIN = 1.5
SLEW_FILTER_HZ = 25.0
#: AP_PitchController's constructor: AC_PID's slew limit sees P + D in notional degrees.
SLEW_LIMIT_SCALE = 45.0
#: ArduPlane's MIN_AIRSPEED_MIN (m/s), the floor of airspeed_min in the speed scaler.
MIN_AIRSPEED_MIN = 5.0

#: PTCH2SRV_* and PTCH_RATE_* ranges as ``@Range`` says upstream: name → (lo, hi).  Some
#: exclude upstream's own default (RATE_P 0.04, RATE_D 0, RATE_FLTE 0): the default passes.
PITCH_RANGES: dict[str, tuple[float, float]] = {
    "TCONST": (0.4, 1.0), "RMAX_UP": (0.0, 100.0), "RMAX_DN": (0.0, 100.0),
    "RLL": (0.7, 1.5), "RATE_P": (0.08, 0.35), "RATE_I": (0.01, 0.6), "RATE_IMAX": (0.0, 1.0),
    "RATE_D": (0.001, 0.03), "RATE_FF": (0.0, 3.0), "RATE_FLTT": (2.0, 50.0),
    "RATE_FLTE": (2.0, 50.0), "RATE_FLTD": (0.0, 50.0), "RATE_SMAX": (0.0, 200.0),
}


@dataclass(frozen=True)
class PitchParams:
    """AP_PitchController's parameters (``PTCH2SRV_TCONST`` → ``TCONST``, ``PTCH_RATE_P`` →
    ``RATE_P``, …) with upstream's defaults (AP_PitchController.h: AC_PID rate_pid{0.04,
    0.15, 0, 0.345, 0.666, 3, 0, 12, 150, 1}); units: s, deg/s, elevator per rad/s."""

    TCONST: float = 0.5  # s, demanded-to-achieved pitch time constant
    RMAX_UP: float = 0.0  # deg/s (0: no limit)
    RMAX_DN: float = 0.0  # deg/s (0: no limit)
    RLL: float = 1.0  # roll compensation gain
    RATE_P: float = 0.04
    RATE_I: float = 0.15
    RATE_IMAX: float = 0.666
    RATE_D: float = 0.0
    RATE_FF: float = 0.345
    RATE_FLTT: float = 3.0  # Hz
    RATE_FLTE: float = 0.0  # Hz (0: unfiltered)
    RATE_FLTD: float = 12.0  # Hz
    RATE_SMAX: float = 150.0  # notional deg/s of P + D (0: off)
    RATE_SRTAU: float = 1.0  # s, the slew limiter's decay (not a user parameter upstream)

    def __post_init__(self) -> None:
        defaults = PitchParams.__dataclass_fields__
        for f in fields(self):
            value = float(getattr(self, f.name))
            default = float(defaults[f.name].default)  # type: ignore[arg-type]
            if f.name == "RATE_SRTAU":
                if not (math.isfinite(value) and value > 0.0):
                    raise ValueError(f"PTCH.RATE_SRTAU = {value!r}: must be > 0 s")
                continue
            lo, hi = PITCH_RANGES[f.name]
            if not math.isfinite(value):
                raise ValueError(f"PTCH.{f.name} = {value!r}: must be a finite number")
            if value != default and not lo <= value <= hi:
                raise ValueError(f"PTCH.{f.name} = {value!r} is outside ArduPilot's "
                                 f"documented range [{lo:g}, {hi:g}] (default {default:g})")


#: Parameters (SI where upstream has SI; rates in deg/s as upstream's), ArduPlane's airspeed
#: limits and roll limit, the scaling speed.
Q = Layout("ap_pitch params", (
    ("tconst", 1), ("rmax_up", 1), ("rmax_dn", 1), ("roll_ff", 1), ("kp", 1), ("ki", 1),
    ("kimax", 1), ("kd", 1), ("kff", 1), ("fltt_hz", 1), ("flte_hz", 1), ("fltd_hz", 1),
    ("smax", 1), ("srtau", 1), ("airspeed_min", 1), ("airspeed_max", 1),
    ("roll_limit_cd", 1), ("scaling_speed", 1),
))
Q_TCONST, Q_RMAX_UP, Q_RMAX_DN, Q_RLL = Q["tconst"], Q["rmax_up"], Q["rmax_dn"], Q["roll_ff"]
Q_KP, Q_KI, Q_KIMAX, Q_KD, Q_KFF = Q["kp"], Q["ki"], Q["kimax"], Q["kd"], Q["kff"]
Q_FLTT, Q_FLTE, Q_FLTD, Q_SMAX, Q_SRTAU = (Q["fltt_hz"], Q["flte_hz"], Q["fltd_hz"],
                                           Q["smax"], Q["srtau"])
Q_AMIN, Q_AMAX, Q_ROLL_LIM, Q_SCALING = (Q["airspeed_min"], Q["airspeed_max"],
                                         Q["roll_limit_cd"], Q["scaling_speed"])


def pack_pitch_params(pitch: PitchParams | None = None,
                      plane: PlaneParams | None = None) -> Vec:
    """The :data:`Q` vector of ``pitch`` and ``plane`` (defaults: upstream's)."""
    c = pitch or PitchParams()
    a = plane or PlaneParams()
    return Q.pack(
        tconst=c.TCONST, rmax_up=c.RMAX_UP, rmax_dn=c.RMAX_DN, roll_ff=c.RLL, kp=c.RATE_P,
        ki=c.RATE_I, kimax=abs(c.RATE_IMAX), kd=c.RATE_D, kff=c.RATE_FF,
        fltt_hz=abs(c.RATE_FLTT), flte_hz=abs(c.RATE_FLTE), fltd_hz=abs(c.RATE_FLTD),
        smax=abs(c.RATE_SMAX), srtau=c.RATE_SRTAU, airspeed_min=a.ARSPD_FBW_MIN,
        airspeed_max=a.ARSPD_FBW_MAX, roll_limit_cd=a.LIM_ROLL_CD,
        scaling_speed=a.SCALING_SPEED)


#: The controller's state: AC_PID's filters and integrator, its reset flag and the P and D of
#: the last tick (the slew limiter's input), the SlewLimiter's state (events in ms), the
#: controller's last output (notional degrees) and the parts of the last tick for logging
#: (deg: FF, P, I, D; the slew modifier; the rate demand deg/s).
C = Layout("ap_pitch state", (
    ("reset_filter", 1), ("target", 1), ("error", 1), ("derivative", 1), ("integrator", 1),
    ("info_p", 1), ("info_d", 1), ("slew_filt", 1), ("slew_last_sample", 1),
    ("max_pos_slew", 1), ("max_neg_slew", 1), ("max_pos_event_ms", 1),
    ("max_neg_event_ms", 1), ("pos_index", 1), ("neg_index", 1),
    ("pos_event_ms", SLEW_N_EVENTS), ("neg_event_ms", SLEW_N_EVENTS), ("pos_stored", 1),
    ("neg_stored", 1), ("modifier_slew", 1), ("output_slew", 1), ("last_out", 1),
    ("out_ff", 1), ("out_p", 1), ("out_i", 1), ("out_d", 1), ("dmod", 1),
    ("desired_rate", 1),
))
C_RESET, C_TARGET, C_ERROR, C_DERIV, C_INTEG = (C["reset_filter"], C["target"], C["error"],
                                                C["derivative"], C["integrator"])
C_INFO_P, C_INFO_D, C_SLEW_FILT, C_SLEW_LAST = (C["info_p"], C["info_d"], C["slew_filt"],
                                                C["slew_last_sample"])
C_MAX_POS, C_MAX_NEG, C_MAX_POS_MS, C_MAX_NEG_MS = (C["max_pos_slew"], C["max_neg_slew"],
                                                    C["max_pos_event_ms"],
                                                    C["max_neg_event_ms"])
C_POS_IDX, C_NEG_IDX, C_POS_EV, C_NEG_EV = (C["pos_index"], C["neg_index"],
                                            C["pos_event_ms"], C["neg_event_ms"])
C_POS_STORED, C_NEG_STORED, C_MOD_SLEW, C_OUT_SLEW = (C["pos_stored"], C["neg_stored"],
                                                      C["modifier_slew"], C["output_slew"])
C_LAST_OUT, C_FF, C_P, C_I, C_D, C_DMOD, C_DESIRED = (C["last_out"], C["out_ff"], C["out_p"],
                                                      C["out_i"], C["out_d"], C["dmod"],
                                                      C["desired_rate"])


def new_pitch_state() -> Vec:
    """A state as constructed: everything 0, AC_PID's input filter to be reset."""
    c = np.zeros(C.size)
    c[C_RESET] = 1.0
    c[C_DMOD] = 1.0
    return c


@_compile
def ap_lowpass_alpha(dt_s: float, cutoff_hz: float) -> float:
    """``calc_lowpass_alpha_dt``: dt/(dt + 1/(2π f)), 1 when dt ≤ 0 or f ≤ 0."""
    if dt_s <= 0.0 or cutoff_hz <= 0.0:
        return 1.0
    rc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return ap_constrain(dt_s / (dt_s + rc), 0.0, 1.0)


@_compile
def ap_speed_scaler(aspeed_mps: float, scaling_speed_mps: float, airspeed_min_mps: float,
                    airspeed_max_mps: float) -> float:
    """``Plane::calc_speed_scaler`` with an airspeed estimate: SCALING_SPEED / airspeed within
    [min(0.5, S/(2·max)), max(2, S/(0.7·max(min, 5)))]."""
    amin = max(airspeed_min_mps, MIN_AIRSPEED_MIN)
    scale_min = min(0.5, scaling_speed_mps / (2.0 * airspeed_max_mps))
    scale_max = max(2.0, scaling_speed_mps / (0.7 * amin))
    scaler = scaling_speed_mps / aspeed_mps if aspeed_mps > 0.0001 else scale_max
    return ap_constrain(scaler, scale_min, scale_max)


@_compile
def _slew_event(c: Vec, idx: int, events: int, stored: int, other: int, now_ms: float) -> None:
    """A slew-limit crossing in one direction: its time into that direction's ring of
    SLEW_N_EVENTS (offsets ``idx``, ``events``), marked stored, the other direction cleared."""
    if c[idx] >= SLEW_N_EVENTS:
        c[idx] = 0.0
    c[events + int(c[idx])] = now_ms
    c[idx] += 1.0
    c[stored] = 1.0
    c[other] = 0.0


@_compile
def ap_slew_modifier(c: Vec, sample: float, dt_s: float, now_ms: float, smax: float,
                     tau_s: float) -> float:
    """``SlewLimiter::modifier``: the factor (0, 1] on P and D that keeps the filtered slew
    rate of ``sample`` (P + D, notional degrees) within ``smax`` once it oscillates."""
    if smax <= 0.0:
        c[C_OUT_SLEW] = 0.0
        return 1.0
    raw = (sample - c[C_SLEW_LAST]) / dt_s
    c[C_SLEW_FILT] += (raw - c[C_SLEW_FILT]) * ap_lowpass_alpha(dt_s, SLEW_FILTER_HZ)
    slew = c[C_SLEW_FILT]
    c[C_SLEW_LAST] = sample
    decay = min(dt_s, tau_s) / tau_s
    if c[C_POS_STORED] == 0.0 and slew > smax:
        _slew_event(c, C_POS_IDX, C_POS_EV, C_POS_STORED, C_NEG_STORED, now_ms)
    if c[C_NEG_STORED] == 0.0 and slew < -smax:
        _slew_event(c, C_NEG_IDX, C_NEG_EV, C_NEG_STORED, C_POS_STORED, now_ms)
    oldest = now_ms
    for i in range(SLEW_N_EVENTS):
        oldest = min(oldest, c[C_POS_EV + i], c[C_NEG_EV + i])
    if slew > c[C_MAX_POS]:
        c[C_MAX_POS] = min(slew, 10.0 * smax)
        c[C_MAX_POS_MS] = now_ms
    elif now_ms - c[C_MAX_POS_MS] > SLEW_WINDOW_MS:
        c[C_MAX_POS] *= 1.0 - decay
    if slew < -c[C_MAX_NEG]:
        c[C_MAX_NEG] = min(-slew, 10.0 * smax)
        c[C_MAX_NEG_MS] = now_ms
    elif now_ms - c[C_MAX_NEG_MS] > SLEW_WINDOW_MS:
        c[C_MAX_NEG] *= 1.0 - decay
    raw_slew = 0.5 * (c[C_MAX_POS] + c[C_MAX_NEG])
    mod_in = raw_slew
    window = (SLEW_N_EVENTS + 1) * SLEW_WINDOW_MS
    if now_ms - oldest > window:
        mod_in *= math.exp(-0.001 * (now_ms - oldest - window) / tau_s)
    attack = min(2.0 * decay, 1.0)
    c[C_MOD_SLEW] = min((1.0 - attack) * c[C_MOD_SLEW] + attack * mod_in, mod_in)
    c[C_OUT_SLEW] = min((1.0 - attack) * c[C_OUT_SLEW] + attack * raw_slew, raw_slew)
    if c[C_MOD_SLEW] > smax:
        return smax / (smax + SLEW_MODIFIER_GAIN * (c[C_MOD_SLEW] - smax))
    return 1.0


@_compile
def ap_pid_update_all(q: Vec, c: Vec, target: float, measurement: float, dt_s: float,
                      limit: bool, now_ms: float) -> float:
    """``AC_PID::update_all`` (with ``update_i``): P + I + D of the filtered target minus the
    measurement; the integrator only shrinks while ``limit``.  0 for a non-finite input."""
    if not (math.isfinite(target) and math.isfinite(measurement)):
        return 0.0
    if c[C_RESET] != 0.0:
        c[C_RESET] = 0.0
        c[C_TARGET] = target
        c[C_ERROR] = target - measurement
        c[C_DERIV] = 0.0
    else:
        error_last = c[C_ERROR]
        c[C_TARGET] += ap_lowpass_alpha(dt_s, q[Q_FLTT]) * (target - c[C_TARGET])
        c[C_ERROR] += ap_lowpass_alpha(dt_s, q[Q_FLTE]) * ((c[C_TARGET] - measurement)
                                                          - c[C_ERROR])
        if dt_s > 0.0:
            d = (c[C_ERROR] - error_last) / dt_s
            c[C_DERIV] += ap_lowpass_alpha(dt_s, q[Q_FLTD]) * (d - c[C_DERIV])
    # update_i
    err = c[C_ERROR]
    integ = c[C_INTEG]
    if q[Q_KI] != 0.0 and dt_s > 0.0:
        if not limit or (integ > 0.0 and err < 0.0) or (integ < 0.0 and err > 0.0):
            integ = ap_constrain(integ + err * q[Q_KI] * dt_s, -q[Q_KIMAX], q[Q_KIMAX])
    else:
        integ = 0.0
    c[C_INTEG] = integ
    p_out = err * q[Q_KP]
    d_out = c[C_DERIV] * q[Q_KD]
    dmod = ap_slew_modifier(c, (c[C_INFO_P] + c[C_INFO_D]) * SLEW_LIMIT_SCALE, dt_s, now_ms,
                            q[Q_SMAX], q[Q_SRTAU])
    c[C_DMOD] = dmod
    p_out *= dmod
    d_out *= dmod
    c[C_INFO_P] = p_out
    c[C_INFO_D] = d_out
    return p_out + integ + d_out


@_compile
def ap_pitch_coordination_offset(q: Vec, roll_rad: float, pitch_rad: float,
                                 aspeed_mps: float, eas2tas: float) -> tuple[float, bool]:
    """``_get_coordination_rate_offset``: (the pitch rate of a level coordinated turn at this
    bank, deg/s, times PTCH2SRV_RLL; inverted)."""
    bank = roll_rad
    if abs(bank) < 0.5 * math.pi:
        bank = ap_constrain(bank, -math.radians(80.0), math.radians(80.0))
        inverted = False
    else:
        inverted = True
        if bank > 0.0:
            bank = ap_constrain(bank, math.radians(100.0), math.pi)
        else:
            bank = ap_constrain(bank, -math.pi, -math.radians(100.0))
    if abs(math.degrees(pitch_rad)) > 70.0:
        offset = 0.0
    else:
        v = max(aspeed_mps * eas2tas, max(q[Q_AMIN], 1.0))
        offset = math.cos(pitch_rad) * abs(math.degrees(
            GRAVITY_MSS / v * math.tan(bank) * math.sin(bank))) * q[Q_RLL]
    if inverted:
        offset = -offset
    return offset, inverted


@_compile
def ap_pitch_rate_out(q: Vec, c: Vec, desired_rate_dps: float, scaler: float,
                      disable_integrator: bool, aspeed_mps: float, q_radps: float,
                      eas2tas: float, dt_s: float, now_ms: float) -> float:
    """``_get_rate_out``: elevator (centidegrees, ±4500, + nose up) for a pitch-rate demand
    (deg/s) and the gyro's q (rad/s), at the speed scaler ``scaler``."""
    limit_i = abs(c[C_LAST_OUT]) >= 45.0
    old_i = c[C_INTEG]
    underspeed = aspeed_mps <= 0.5 * q[Q_AMIN]
    if underspeed:
        limit_i = True
    s2 = scaler * scaler
    ap_pid_update_all(q, c, math.radians(desired_rate_dps) * s2, q_radps * s2, dt_s,
                      limit_i, now_ms)
    if underspeed:  # the integrator is locked at low airspeed
        c[C_INTEG] = ap_constrain(old_i, -q[Q_KIMAX], q[Q_KIMAX])
    ff = math.degrees(c[C_TARGET] * q[Q_KFF] / (scaler * eas2tas))
    if disable_integrator:
        c[C_INTEG] = 0.0
    deg = math.degrees(1.0)
    p_deg = c[C_INFO_P] * deg
    i_deg = c[C_INTEG] * deg
    d_deg = c[C_INFO_D] * deg
    out = ff + p_deg + i_deg + d_deg
    c[C_FF], c[C_P], c[C_I], c[C_D] = ff, p_deg, i_deg, d_deg
    c[C_LAST_OUT] = out
    return ap_constrain(out * 100.0, -4500.0, 4500.0)


@_compile
def ap_pitch_servo_out(q: Vec, c: Vec, angle_err_cd: float, scaler: float,
                       disable_integrator: bool, roll_rad: float, pitch_rad: float,
                       q_radps: float, aspeed_mps: float, eas2tas: float, dt_s: float,
                       now_ms: float) -> float:
    """``get_servo_out``: elevator (centidegrees, ±4500, + nose up) for a pitch error
    (centidegrees: demand − pitch), the speed scaler, the attitude (rad), q (rad/s), the
    airspeed (EAS m/s; NaN: none, then the mean of the FBW limits), ``dt_s`` since the last
    tick and the time (ms) for the slew limiter's events."""
    tau = max(q[Q_TCONST], 0.05)
    if not math.isfinite(aspeed_mps):
        aspeed_mps = 0.5 * (q[Q_AMIN] + q[Q_AMAX])
    offset, inverted = ap_pitch_coordination_offset(q, roll_rad, pitch_rad, aspeed_mps,
                                                    eas2tas)
    desired = angle_err_cd * 0.01 / tau
    if not inverted:
        desired += offset
        if q[Q_RMAX_DN] != 0.0 and desired < -q[Q_RMAX_DN]:
            desired = -q[Q_RMAX_DN]
        elif q[Q_RMAX_UP] != 0.0 and desired > q[Q_RMAX_UP]:
            desired = q[Q_RMAX_UP]
    else:
        desired = -desired + offset
    # past the roll limit, fade the pitch demand out towards 90° of bank
    roll_cd = abs(math.degrees(roll_rad) * 100.0)
    roll_cd = roll_cd % 36000.0
    if roll_cd > 18000.0:
        roll_cd = 36000.0 - roll_cd
    if roll_cd > 9000.0:
        roll_cd = 18000.0 - roll_cd
    margin = min(q[Q_ROLL_LIM] + 500.0, 8500.0)
    if roll_cd > margin and abs(math.degrees(pitch_rad) * 100.0) < 7000.0:
        desired *= 1.0 - (roll_cd - margin) / (9000.0 - margin)
    c[C_DESIRED] = desired
    return ap_pitch_rate_out(q, c, desired, scaler, disable_integrator, aspeed_mps, q_radps,
                             eas2tas, dt_s, now_ms)
