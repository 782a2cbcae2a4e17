"""ArduPilot's AP_TECS, ported as pure per-tick functions over named float64 vectors.

The source ported is ``libraries/AP_TECS/AP_TECS.cpp`` of ArduPilot/ardupilot at commit
``0009b9d883f10045d3b8510efbe5e0dcf99336df`` (``docs/tecs_port.md``: what was read, every
function ported, every deviation).  Upstream splits TECS in two calls, both at 50 Hz in
ArduPlane's scheduler:

- :func:`ap_tecs_update_50hz` — ``update_50hz`` and ``_update_speed``: the 5-point average of
  the longitudinal acceleration (``_vel_dot``), its low-pass for master's high-pass on SKEdot,
  the airspeed limits (with the wind-down of TASmax while the throttle is at its maximum) and
  the 2nd-order speed complementary filter.  The climb rate and height are the shared
  estimate's (upstream's EKF branch: ``get_velocity_NED`` succeeds), so the baro-inertial
  3rd-order height filter is not ported.
- :func:`ap_tecs_update_pitch_throttle` — ``update_pitch_throttle``: the height-demand freeze,
  ``_initialise_states``, ``_update_STE_rate_lim``, ``_update_speed_demand``,
  ``_update_height_demand`` (2-point average, climb/sink rate limit, HDEM_TCONST lag, the
  climb/sink scalers), ``_detect_underspeed``, ``_update_energies``, ``_update_pitch`` (SEBdot
  law, I_KE, weights capped at 1, VERT_ACC), ``_update_throttle_with_airspeed`` (the 2·DT
  energy-rate error filter, the integrator and its limits, THR_SLEWRATE) and
  ``_detect_bad_descent``.

Only the normal flight stage is ported (no takeoff, landing, flare, VTOL, no airspeed-less
throttle); gliding (THR_MAX = 0) is.  Units are SI inside (m, m/s, rad, s, throttle 0–1);
:class:`TecsParams` and :class:`PlaneParams` keep ArduPilot's names and units and
:func:`pack_params` converts them.

Every function takes floats and 1-D float64 arrays only, so numba compiles it and the same
source runs interpreted.  None is in :data:`autopilot.tick.native.EXPORTS` yet (the port is
not wired into a controller), so under the native module they run as plain Python.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from autopilot.tick import native as _native
from autopilot.tick.kernel import Layout

Vec = NDArray[np.float64]

_compile, COMPILED = _native.compiler()

#: ArduPilot's GRAVITY_MSS (m/s²).  flywing's own G_MPS2 is 9.81; the port keeps upstream's.
GRAVITY_MSS = 9.80665
#: AP_TECS floors the speed estimate at 3 m/s, and stops the filter's integrator winding
#: down below 3.1 m/s.
MIN_AIRSPEED_MPS = 3.0
#: Clip status (upstream's ``clipStatus``).
CLIP_MIN, CLIP_NONE, CLIP_MAX = -1.0, 0.0, 1.0
#: TECS_OPTIONS bit 0.
OPTION_GLIDER_ONLY = 1


# ---------------------------------------------------------------------------------------------
# Parameters: ArduPilot's names, units, documented ranges and defaults


def _check_range(owner: str, name: str, value: float, lo: float, hi: float,
                 default: float) -> None:
    """Refuse a non-finite value or one outside [lo, hi] (upstream's own default is always
    accepted: some of ArduPilot's documented ranges exclude their own default)."""
    if not math.isfinite(value):
        raise ValueError(f"{owner}.{name} = {value!r}: must be a finite number")
    if value == default:
        return
    if not lo <= value <= hi:
        raise ValueError(f"{owner}.{name} = {value!r} is outside ArduPilot's documented range "
                         f"[{lo:g}, {hi:g}] (default {default:g})")


#: TECS_* ranges as ``@Range`` says in AP_TECS.cpp at the commit ported: name → (lo, hi).
TECS_RANGES: dict[str, tuple[float, float]] = {
    "CLMB_MAX": (0.1, 20.0), "SINK_MIN": (0.1, 10.0), "TIME_CONST": (3.0, 10.0),
    "THR_DAMP": (0.1, 1.0), "INTEG_GAIN": (0.0, 0.5), "VERT_ACC": (1.0, 10.0),
    "SPD_OMEGA": (0.5, 2.0), "RLL2THR": (5.0, 30.0), "SPDWEIGHT": (0.0, 2.0),
    "PTCH_DAMP": (0.1, 1.0), "SINK_MAX": (0.0, 20.0), "PITCH_MAX": (0.0, 45.0),
    "PITCH_MIN": (-45.0, 0.0), "OPTIONS": (0.0, 1.0), "PTCH_FF_V0": (5.0, 50.0),
    "PTCH_FF_K": (-5.0, 0.0), "HDEM_TCONST": (1.0, 5.0),
}


@dataclass(frozen=True)
class TecsParams:
    """AP_TECS's parameters used in normal flight (``TECS_`` prefix dropped), in ArduPilot's
    units; defaults and ranges are upstream's (:data:`TECS_RANGES`)."""

    CLMB_MAX: float = 5.0  # m/s, maximum demanded climb rate
    SINK_MIN: float = 2.0  # m/s, sink rate at THR_MIN and cruise airspeed
    TIME_CONST: float = 5.0  # s
    THR_DAMP: float = 0.5
    INTEG_GAIN: float = 0.3
    VERT_ACC: float = 7.0  # m/s²
    SPD_OMEGA: float = 2.0  # rad/s, speed complementary filter cross-over
    RLL2THR: float = 10.0  # (m/s)² /s per (1/cos²φ − 1): bank compensation on STEdot
    SPDWEIGHT: float = 1.0
    PTCH_DAMP: float = 0.3
    SINK_MAX: float = 5.0  # m/s
    PITCH_MAX: float = 15.0  # deg (0: use LIM_PITCH_MAX)
    PITCH_MIN: float = 0.0  # deg (≥ 0: use LIM_PITCH_MIN)
    OPTIONS: float = 0.0  # bitmask; bit 0: GliderOnly
    PTCH_FF_V0: float = 12.0  # m/s (gliding only)
    PTCH_FF_K: float = 0.0  # rad per m/s (gliding only)
    HDEM_TCONST: float = 3.0  # s

    def __post_init__(self) -> None:
        defaults = TecsParams.__dataclass_fields__
        for f in fields(self):
            lo, hi = TECS_RANGES[f.name]
            _check_range("TECS", f.name, float(getattr(self, f.name)), lo, hi,
                         float(defaults[f.name].default))  # type: ignore[arg-type]
        if self.OPTIONS not in (0.0, 1.0):
            raise ValueError(f"TECS.OPTIONS = {self.OPTIONS!r}: only bit 0 (GliderOnly) exists")


#: ArduPlane's own parameters that AP_TECS and AP_PitchController read (the names of the
#: ArduPlane version of the commit ported; see docs/tecs_port.md for today's names).
PLANE_RANGES: dict[str, tuple[float, float]] = {
    "ARSPD_FBW_MIN": (5.0, 100.0), "ARSPD_FBW_MAX": (5.0, 100.0),
    "TRIM_ARSPD_CM": (0.0, 5000.0), "THR_MIN": (-100.0, 100.0), "THR_MAX": (0.0, 100.0),
    "TRIM_THROTTLE": (0.0, 100.0), "THR_SLEWRATE": (0.0, 127.0),
    "LIM_PITCH_MAX": (0.0, 9000.0), "LIM_PITCH_MIN": (-9000.0, 0.0),
    "LIM_ROLL_CD": (0.0, 9000.0), "STALL_PREVENTION": (0.0, 1.0),
    "SCALING_SPEED": (0.0, 50.0),
}


@dataclass(frozen=True)
class PlaneParams:
    """ArduPlane parameters (``aparm``) read by the TECS and pitch loops, ArduPlane's units:
    m/s, cm/s, percent, %/s, centidegrees."""

    ARSPD_FBW_MIN: float = 9.0  # m/s
    ARSPD_FBW_MAX: float = 22.0  # m/s
    TRIM_ARSPD_CM: float = 1200.0  # cm/s, cruise airspeed
    THR_MIN: float = 0.0  # %
    THR_MAX: float = 100.0  # %
    TRIM_THROTTLE: float = 45.0  # %, cruise throttle (TECS's feed-forward)
    THR_SLEWRATE: float = 100.0  # %/s (0: off)
    LIM_PITCH_MAX: float = 2000.0  # centidegrees
    LIM_PITCH_MIN: float = -2500.0  # centidegrees
    LIM_ROLL_CD: float = 4500.0  # centidegrees
    STALL_PREVENTION: float = 1.0  # 1: TASmin raised by √(load factor)
    SCALING_SPEED: float = 15.0  # m/s, the speed the surface gains are tuned at

    def __post_init__(self) -> None:
        defaults = PlaneParams.__dataclass_fields__
        for f in fields(self):
            lo, hi = PLANE_RANGES[f.name]
            _check_range("Plane", f.name, float(getattr(self, f.name)), lo, hi,
                         float(defaults[f.name].default))  # type: ignore[arg-type]
        if self.ARSPD_FBW_MAX < self.ARSPD_FBW_MIN:
            raise ValueError(f"Plane.ARSPD_FBW_MAX = {self.ARSPD_FBW_MAX} is below "
                             f"ARSPD_FBW_MIN = {self.ARSPD_FBW_MIN}")
        if self.STALL_PREVENTION not in (0.0, 1.0):
            raise ValueError(f"Plane.STALL_PREVENTION = {self.STALL_PREVENTION!r}: 0 or 1")
        if self.SCALING_SPEED <= 0.0:
            raise ValueError("Plane.SCALING_SPEED must be > 0 m/s")


#: The parameter vector (SI): the TECS gains, the resolved pitch limits (rad), throttle
#: limits and cruise throttle (0–1), THR_SLEWRATE (%/s), airspeeds (EAS, m/s), the flags.
P = Layout("ap_tecs params", (
    ("clmb_max", 1), ("sink_min", 1), ("time_const", 1), ("thr_damp", 1), ("integ_gain", 1),
    ("vert_acc", 1), ("spd_omega", 1), ("rll2thr", 1), ("spdweight", 1), ("ptch_damp", 1),
    ("sink_max", 1), ("ptch_ff_v0", 1), ("ptch_ff_k", 1), ("hdem_tconst", 1),
    ("glider_only", 1), ("pitch_max_rad", 1), ("pitch_min_rad", 1), ("thr_max", 1),
    ("thr_min", 1), ("thr_cruise", 1), ("thr_slewrate", 1), ("airspeed_min", 1),
    ("airspeed_max", 1), ("airspeed_cruise", 1), ("stall_prevention", 1), ("gliding", 1),
    ("follow_trajectory", 1),
))
P_CLMB, P_SINK_MIN, P_TC, P_THR_DAMP, P_IGAIN = (P["clmb_max"], P["sink_min"],
                                                 P["time_const"], P["thr_damp"],
                                                 P["integ_gain"])
P_VACC, P_SPD_OMEGA, P_RLL2THR, P_SPDW, P_PDAMP = (P["vert_acc"], P["spd_omega"],
                                                   P["rll2thr"], P["spdweight"],
                                                   P["ptch_damp"])
P_SINK_MAX, P_FF_V0, P_FF_K, P_HDEM_TC, P_GLIDER_ONLY = (P["sink_max"], P["ptch_ff_v0"],
                                                          P["ptch_ff_k"], P["hdem_tconst"],
                                                          P["glider_only"])
P_PMAX, P_PMIN, P_THR_MAX, P_THR_MIN, P_THR_CRUISE, P_SLEW = (
    P["pitch_max_rad"], P["pitch_min_rad"], P["thr_max"], P["thr_min"], P["thr_cruise"],
    P["thr_slewrate"])
P_AMIN, P_AMAX, P_ACRUISE, P_STALL, P_GLIDING = (P["airspeed_min"], P["airspeed_max"],
                                                 P["airspeed_cruise"], P["stall_prevention"],
                                                 P["gliding"])
P_FOLLOW = P["follow_trajectory"]


def resolved_pitch_limits_deg(tecs: TecsParams, plane: PlaneParams) -> tuple[float, float]:
    """(_PITCHmaxf, _PITCHminf) in degrees as ``update_pitch_throttle`` resolves them: TECS's
    limit when set, never beyond LIM_PITCH_*, and max ≥ min."""
    pmax = (plane.LIM_PITCH_MAX * 0.01 if tecs.PITCH_MAX == 0.0
            else min(tecs.PITCH_MAX, plane.LIM_PITCH_MAX * 0.01))
    pmin = (plane.LIM_PITCH_MIN * 0.01 if tecs.PITCH_MIN >= 0.0
            else max(tecs.PITCH_MIN, plane.LIM_PITCH_MIN * 0.01))
    return max(pmax, pmin), pmin


def pack_params(tecs: TecsParams | None = None, plane: PlaneParams | None = None,
                follow_trajectory: bool = False) -> Vec:
    """The :data:`P` vector of ``tecs`` and ``plane`` (defaults: upstream's), in SI.

    ``follow_trajectory`` is flywing's one deviation in the height demand (docs/tecs.md):
    when the caller gives the demand's own rate (``hgt_dem_in_rate``, a trajectory's), the
    height demand is the rate-limited input itself and its rate that rate, within the same
    limits, instead of upstream's HDEM_TCONST lag of the input (which trails a ramp by
    HDEM_TCONST·Ḣ)."""
    t = tecs or TecsParams()
    a = plane or PlaneParams()
    pmax_deg, pmin_deg = resolved_pitch_limits_deg(t, a)
    thr_min = a.THR_MIN * 0.01
    thr_max = max(a.THR_MAX * 0.01, thr_min + 0.01)  # "min of 1% throttle range"
    return P.pack(
        clmb_max=t.CLMB_MAX, sink_min=t.SINK_MIN, time_const=max(t.TIME_CONST, 0.1),
        thr_damp=t.THR_DAMP, integ_gain=t.INTEG_GAIN, vert_acc=t.VERT_ACC,
        spd_omega=t.SPD_OMEGA, rll2thr=t.RLL2THR, spdweight=t.SPDWEIGHT,
        ptch_damp=t.PTCH_DAMP, sink_max=t.SINK_MAX, ptch_ff_v0=t.PTCH_FF_V0,
        ptch_ff_k=t.PTCH_FF_K, hdem_tconst=t.HDEM_TCONST,
        glider_only=float(int(t.OPTIONS) & OPTION_GLIDER_ONLY != 0),
        pitch_max_rad=math.radians(pmax_deg), pitch_min_rad=math.radians(pmin_deg),
        thr_max=thr_max, thr_min=thr_min, thr_cruise=a.TRIM_THROTTLE * 0.01,
        thr_slewrate=a.THR_SLEWRATE, airspeed_min=a.ARSPD_FBW_MIN,
        airspeed_max=a.ARSPD_FBW_MAX, airspeed_cruise=a.TRIM_ARSPD_CM * 0.01,
        stall_prevention=a.STALL_PREVENTION, gliding=float(a.THR_MAX == 0.0),
        follow_trajectory=1.0 if follow_trajectory else 0.0)


# ---------------------------------------------------------------------------------------------
# The state vector: upstream's members, SI

#: AP_TECS's members (upstream's names without the underscore, lower case), the time of the
#: tick (s) for the underspeed timer, and the first-call flags (1: not run yet).
S = Layout("ap_tecs state", (
    ("first_50hz", 1), ("need_reset", 1), ("reset", 1), ("now_s", 1), ("dt", 1),
    ("height", 1), ("climb_rate", 1), ("vdot_buf", 5), ("vdot_n", 1), ("vdot_idx", 1),
    ("vel_dot", 1), ("vel_dot_lpf", 1), ("eas", 1), ("tas_state", 1), ("integ_dtas", 1),
    ("tas_max", 1), ("tas_min", 1), ("tas_dem", 1), ("eas_dem", 1), ("tas_dem_adj", 1),
    ("tas_rate_dem", 1), ("tas_rate_dem_lpf", 1), ("load_factor", 1),
    ("hgt_dem_in_raw", 1), ("hgt_dem_in", 1), ("hgt_dem_in_prev", 1), ("hgt_dem_rate_ltd", 1),
    ("hgt_dem_in_rate", 1),
    ("hgt_dem_lpf", 1), ("hgt_dem", 1), ("hgt_dem_prev", 1), ("hgt_rate_dem", 1),
    ("max_climb_scaler", 1), ("max_sink_scaler", 1), ("climb_rate_limit", 1),
    ("sink_rate_limit", 1), ("stedot_max", 1), ("stedot_min", 1),
    ("spe_dem", 1), ("ske_dem", 1), ("spedot_dem", 1), ("skedot_dem", 1), ("spe_est", 1),
    ("ske_est", 1), ("spedot", 1), ("skedot", 1), ("ste_error", 1), ("stedot_err_last", 1),
    ("throttle_dem", 1), ("last_throttle_dem", 1), ("integ_thr", 1), ("thr_clip", 1),
    ("ff_throttle", 1), ("integ_thr_min", 1), ("integ_thr_max", 1),
    ("pitch_dem", 1), ("pitch_dem_unc", 1), ("last_pitch_dem", 1), ("integ_seb", 1),
    ("integ_ke", 1), ("seb_dot_dem_clip", 1), ("ske_weighting", 1),
    ("integ_seb_min", 1), ("integ_seb_max", 1),
    ("underspeed", 1), ("underspeed_start_s", 1), ("bad_descent", 1),
    ("using_airspeed_for_throttle", 1),
))
S_FIRST50, S_NEED_RESET, S_RESET, S_NOW, S_DT = (S["first_50hz"], S["need_reset"],
                                                 S["reset"], S["now_s"], S["dt"])
S_HGT, S_CLIMB, S_VBUF, S_VN, S_VIDX = (S["height"], S["climb_rate"], S["vdot_buf"],
                                        S["vdot_n"], S["vdot_idx"])
S_VDOT, S_VDOT_LPF, S_EAS, S_TAS, S_IDTAS = (S["vel_dot"], S["vel_dot_lpf"], S["eas"],
                                             S["tas_state"], S["integ_dtas"])
S_TASMAX, S_TASMIN, S_TASDEM, S_EASDEM, S_TASADJ = (S["tas_max"], S["tas_min"],
                                                    S["tas_dem"], S["eas_dem"],
                                                    S["tas_dem_adj"])
S_TASRATE, S_TASRATE_LPF, S_LOAD = S["tas_rate_dem"], S["tas_rate_dem_lpf"], S["load_factor"]
S_HIN_RAW, S_HIN, S_HIN_PREV, S_HRL, S_HLPF = (S["hgt_dem_in_raw"], S["hgt_dem_in"],
                                               S["hgt_dem_in_prev"], S["hgt_dem_rate_ltd"],
                                               S["hgt_dem_lpf"])
S_HDEM, S_HDEM_PREV, S_HRATE = S["hgt_dem"], S["hgt_dem_prev"], S["hgt_rate_dem"]
S_HIN_RATE = S["hgt_dem_in_rate"]
S_CLIMB_SC, S_SINK_SC, S_CLIMB_LIM, S_SINK_LIM = (S["max_climb_scaler"], S["max_sink_scaler"],
                                                  S["climb_rate_limit"], S["sink_rate_limit"])
S_STEDOT_MAX, S_STEDOT_MIN = S["stedot_max"], S["stedot_min"]
S_SPE_DEM, S_SKE_DEM, S_SPEDOT_DEM, S_SKEDOT_DEM = (S["spe_dem"], S["ske_dem"],
                                                    S["spedot_dem"], S["skedot_dem"])
S_SPE_EST, S_SKE_EST, S_SPEDOT, S_SKEDOT = (S["spe_est"], S["ske_est"], S["spedot"],
                                            S["skedot"])
S_STE_ERR, S_STEDOT_ERR_LAST = S["ste_error"], S["stedot_err_last"]
S_THR, S_LAST_THR, S_ITHR, S_THR_CLIP = (S["throttle_dem"], S["last_throttle_dem"],
                                         S["integ_thr"], S["thr_clip"])
S_FF_THR, S_ITHR_MIN, S_ITHR_MAX = S["ff_throttle"], S["integ_thr_min"], S["integ_thr_max"]
S_PITCH, S_PITCH_UNC, S_LAST_PITCH, S_ISEB, S_IKE = (S["pitch_dem"], S["pitch_dem_unc"],
                                                     S["last_pitch_dem"], S["integ_seb"],
                                                     S["integ_ke"])
S_SEB_CLIP, S_SKE_W, S_ISEB_MIN, S_ISEB_MAX = (S["seb_dot_dem_clip"], S["ske_weighting"],
                                               S["integ_seb_min"], S["integ_seb_max"])
S_UNDERSPEED, S_US_START, S_BAD_DESCENT, S_USING_ASPD = (S["underspeed"],
                                                         S["underspeed_start_s"],
                                                         S["bad_descent"],
                                                         S["using_airspeed_for_throttle"])


def new_state() -> Vec:
    """A state vector as the C++ object is constructed: every member 0, scalers 1, the
    first-call flags set."""
    s = np.zeros(S.size)
    s[S_FIRST50] = 1.0
    s[S_NEED_RESET] = 1.0
    s[S_CLIMB_SC] = 1.0
    s[S_SINK_SC] = 1.0
    s[S_HIN_RATE] = math.nan
    return s


@_compile
def ap_constrain(x: float, lo: float, hi: float) -> float:
    """ArduPilot's ``constrain_float`` (NaN gives the midpoint, as upstream)."""
    if math.isnan(x):
        return 0.5 * (lo + hi)
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


@_compile
def ap_tecs_update_50hz(p: Vec, s: Vec, dt_s: float, height_m: float, climb_mps: float,
                        accel_x_mps2: float, theta_rad: float, eas_mps: float,
                        eas2tas: float) -> None:
    """One ``update_50hz`` (EKF branch) with ``_update_speed``: height (m, above home) and
    climb rate (m/s) from the shared estimate, the body-x specific force (m/s², the
    accelerometer's x), the pitch angle (rad; ``rotMat.c.x = −sin θ``), the airspeed (EAS,
    m/s) and EAS2TAS.  ``dt_s`` is the time since the last call (ignored on the first, which
    resets as upstream's DT > 1 s does)."""
    dt = dt_s
    if s[S_FIRST50] != 0.0 or dt > 1.0:
        s[S_RESET] = 1.0
        s[S_CLIMB] = 0.0
        dt = 0.02
        s[S_FIRST50] = 0.0
        s[S_VN] = 0.0  # _vdot_filter.reset()
        s[S_VIDX] = 0.0
        for i in range(5):
            s[S_VBUF + i] = 0.0
    else:
        s[S_RESET] = 0.0
    s[S_HGT] = height_m
    s[S_CLIMB] = climb_mps
    tc = p[P_TC]  # timeConstant(): never landing here, and floored at 0.1 by pack_params
    # --- _update_speed(DT)
    if s[S_RESET] != 0.0:
        s[S_VN] = 0.0
        s[S_VIDX] = 0.0
        for i in range(5):
            s[S_VBUF + i] = 0.0
        s[S_VDOT_LPF] = s[S_VDOT]
    else:
        sample = -math.sin(theta_rad) * GRAVITY_MSS + accel_x_mps2
        idx = int(s[S_VIDX])
        s[S_VBUF + idx] = sample
        s[S_VIDX] = float((idx + 1) % 5)
        n = s[S_VN] + 1.0
        if n > 5.0:
            n = 5.0
        s[S_VN] = n
        total = 0.0
        for i in range(5):
            total += s[S_VBUF + i]
        s[S_VDOT] = total / n
        alpha = dt / (dt + tc)
        s[S_VDOT_LPF] = s[S_VDOT_LPF] * (1.0 - alpha) + s[S_VDOT] * alpha
    s[S_TASDEM] = s[S_EASDEM] * eas2tas
    amin, amax = p[P_AMIN], p[P_AMAX]
    if s[S_RESET] != 0.0:
        s[S_TASMAX] = amax * eas2tas
    elif s[S_THR_CLIP] == CLIP_MAX:
        # wind the upper airspeed limit down while the throttle is saturated high
        rate = 0.5 * s[S_STEDOT_MIN] / max(s[S_TAS], amin * eas2tas)
        s[S_TASMAX] = max(s[S_TASMAX] + s[S_DT] * rate, p[P_ACRUISE] * eas2tas)
    else:
        rate = 0.5 * s[S_STEDOT_MAX] / max(s[S_TAS], amin * eas2tas)
        s[S_TASMAX] = s[S_TASMAX] + s[S_DT] * rate
    s[S_TASMAX] = min(s[S_TASMAX], amax * eas2tas)
    s[S_TASMIN] = amin * eas2tas
    if p[P_STALL] != 0.0:
        s[S_TASMIN] *= math.sqrt(max(s[S_LOAD], 0.0))  # safe_sqrt
    if s[S_TASMAX] < s[S_TASMIN]:
        s[S_TASMAX] = s[S_TASMIN]
    if math.isfinite(eas_mps):
        s[S_EAS] = eas_mps
    else:  # no airspeed: the cruise speed within the limits
        s[S_EAS] = ap_constrain(p[P_ACRUISE], amin, amax)
    if s[S_RESET] != 0.0:
        s[S_TAS] = max(s[S_EAS] * eas2tas, MIN_AIRSPEED_MPS)
        s[S_IDTAS] = 0.0
        return
    w = p[P_SPD_OMEGA]
    err = s[S_EAS] * eas2tas - s[S_TAS]
    integ_in = err * w * w
    if s[S_TAS] < 3.1:
        integ_in = max(integ_in, 0.0)
    s[S_IDTAS] = s[S_IDTAS] + integ_in * dt
    tas_in = s[S_IDTAS] + s[S_VDOT] + err * w * 1.4142
    s[S_TAS] = max(s[S_TAS] + tas_in * dt, MIN_AIRSPEED_MPS)


@_compile
def _ap_initialise_states(p: Vec, s: Vec, hgt_afe_m: float, theta_rad: float) -> None:
    """``_initialise_states`` outside takeoff: a full reset on the first call or DT > 0.2 s."""
    s[S_RESET] = 0.0
    if s[S_DT] > 0.2 or s[S_NEED_RESET] != 0.0:
        s[S_SKE_W] = 1.0
        s[S_ITHR] = 0.0
        s[S_ISEB] = 0.0
        s[S_IKE] = 0.0
        s[S_LAST_THR] = p[P_THR_CRUISE]
        s[S_LAST_PITCH] = theta_rad
        s[S_HIN_PREV] = hgt_afe_m
        s[S_HLPF] = hgt_afe_m
        s[S_HRL] = hgt_afe_m
        s[S_HDEM_PREV] = hgt_afe_m
        s[S_TASADJ] = s[S_TASDEM]
        s[S_RESET] = 1.0
        s[S_DT] = 0.02
        s[S_UNDERSPEED] = 0.0
        s[S_BAD_DESCENT] = 0.0
        s[S_NEED_RESET] = 0.0
        s[S_CLIMB_SC] = 1.0
        s[S_SINK_SC] = 1.0


@_compile
def _ap_update_speed_demand(p: Vec, s: Vec) -> None:
    """``_update_speed_demand``: the TAS demand within limits, rate limited at half the
    energy-rate limits, and the low-pass of its rate for the high-pass on SKEdot_dem."""
    if s[S_BAD_DESCENT] != 0.0 or s[S_UNDERSPEED] != 0.0:
        s[S_TASDEM] = s[S_TASMIN]
    s[S_TASDEM] = ap_constrain(s[S_TASDEM], s[S_TASMIN], s[S_TASMAX])
    dt = s[S_DT]
    rate_max = 0.5 * s[S_STEDOT_MAX] / s[S_TAS]
    rate_min = 0.5 * s[S_STEDOT_MIN] / s[S_TAS]
    prev = s[S_TASADJ]
    step = s[S_TASDEM] - prev
    if step > rate_max * dt:
        s[S_TASADJ] = prev + rate_max * dt
        s[S_TASRATE] = rate_max
    elif step < rate_min * dt:
        s[S_TASADJ] = prev + rate_min * dt
        s[S_TASRATE] = rate_min
    else:
        s[S_TASRATE] = step / dt
        s[S_TASADJ] = s[S_TASDEM]
    if s[S_RESET] != 0.0:
        s[S_TASADJ] = s[S_TAS]
        s[S_TASRATE_LPF] = s[S_TASRATE]
    else:
        alpha = dt / (dt + p[P_TC])
        s[S_TASRATE_LPF] = s[S_TASRATE_LPF] * (1.0 - alpha) + s[S_TASRATE] * alpha
    s[S_TASADJ] = ap_constrain(s[S_TASADJ], s[S_TASMIN], s[S_TASMAX])


@_compile
def _ap_update_height_demand(p: Vec, s: Vec) -> None:
    """``_update_height_demand`` (not flaring, not landing): 2-point average, climb/sink rate
    limit scaled down while the vehicle cannot follow, HDEM_TCONST lag."""
    dt = s[S_DT]
    s[S_CLIMB_LIM] = p[P_CLMB] * s[S_CLIMB_SC]
    s[S_SINK_LIM] = p[P_SINK_MAX] * s[S_SINK_SC]
    rate_in = s[S_HIN_RATE]
    follow = p[P_FOLLOW] != 0.0 and math.isfinite(rate_in)
    # (following a trajectory, the input itself: the 2-point average would lag it by ½ DT)
    hgt_dem = s[S_HIN] if follow else 0.5 * (s[S_HIN] + s[S_HIN_PREV])
    if follow and s[S_HIN] != s[S_HIN_RAW]:
        rate_in = 0.0  # the demand is frozen (the vehicle cannot follow it)
    s[S_HIN_PREV] = s[S_HIN]
    if hgt_dem - s[S_HRL] > s[S_CLIMB_LIM] * dt:
        s[S_HRL] = s[S_HRL] + s[S_CLIMB_LIM] * dt
        rate_in = s[S_CLIMB_LIM]
    elif hgt_dem - s[S_HRL] < -s[S_SINK_LIM] * dt:
        s[S_HRL] = s[S_HRL] - s[S_SINK_LIM] * dt
        rate_in = -s[S_SINK_LIM]
    else:
        s[S_HRL] = hgt_dem
    tconst = p[P_HDEM_TC]
    if follow:  # flywing's deviation (pack_params): no HDEM_TCONST lag
        s[S_HRATE] = ap_constrain(rate_in, -s[S_SINK_LIM], s[S_CLIMB_LIM])
        s[S_HLPF] = s[S_HRL]
    else:
        coef = min(dt / (dt + max(tconst, dt)), 1.0)
        s[S_HRATE] = (s[S_HRL] - s[S_HLPF]) / tconst
        s[S_HLPF] = s[S_HRL] * coef + (1.0 - coef) * s[S_HLPF]
    s[S_HDEM] = s[S_HLPF]  # + _post_TO_hgt_offset, always 0 outside takeoff
    climb_cond = s[S_PITCH_UNC] > p[P_PMAX] or s[S_SEB_CLIP] == CLIP_MAX
    sink_cond = s[S_PITCH_UNC] < p[P_PMIN] or s[S_SEB_CLIP] == CLIP_MIN
    if s[S_USING_ASPD] != 0.0:
        climb_cond = climb_cond or s[S_THR_CLIP] == CLIP_MAX
        sink_cond = sink_cond or s[S_THR_CLIP] == CLIP_MIN
    alpha = dt / max(dt + tconst, dt)
    if climb_cond and s[S_HDEM] > s[S_HDEM_PREV]:
        s[S_CLIMB_SC] = s[S_CLIMB_SC] * (1.0 - alpha)
    elif sink_cond and s[S_HDEM] < s[S_HDEM_PREV]:
        s[S_SINK_SC] = s[S_SINK_SC] * (1.0 - alpha)
    else:
        s[S_CLIMB_SC] = s[S_CLIMB_SC] * (1.0 - alpha) + alpha
        s[S_SINK_SC] = s[S_SINK_SC] * (1.0 - alpha) + alpha
    s[S_HDEM_PREV] = s[S_HDEM]


@_compile
def _ap_detect_underspeed(p: Vec, s: Vec) -> None:
    """``_detect_underspeed``: set below 0.9·TASmin at ≥ 95 % of THR_MAX; held while below the
    height demand; cleared at 1.15·TASmin after 3 s without being below 0.9·TASmin."""
    tas, tmin = s[S_TAS], s[S_TASMIN]
    if (s[S_UNDERSPEED] != 0.0 and tas >= tmin * 1.15
            and s[S_NOW] - s[S_US_START] > 3.0):
        s[S_UNDERSPEED] = 0.0
    if ((tas < tmin * 0.9 and s[S_THR] >= p[P_THR_MAX] * 0.95)
            or (s[S_HGT] < s[S_HDEM] and s[S_UNDERSPEED] != 0.0)):
        s[S_UNDERSPEED] = 1.0
        if tas < tmin * 0.9:
            s[S_US_START] = s[S_NOW]
    else:
        s[S_UNDERSPEED] = 0.0


@_compile
def _ap_update_energies(s: Vec) -> None:
    """``_update_energies``: specific energies and rates, master's high-pass on SKEdot and
    SKEdot_dem (the rate minus its TIME_CONST low-pass)."""
    s[S_SPE_DEM] = s[S_HDEM] * GRAVITY_MSS
    s[S_SKE_DEM] = 0.5 * s[S_TASADJ] * s[S_TASADJ]
    s[S_SKEDOT_DEM] = s[S_TAS] * (s[S_TASRATE] - s[S_TASRATE_LPF])
    s[S_SPE_EST] = s[S_HGT] * GRAVITY_MSS
    s[S_SKE_EST] = 0.5 * s[S_TAS] * s[S_TAS]
    s[S_SPEDOT] = s[S_CLIMB] * GRAVITY_MSS
    s[S_SKEDOT] = s[S_TAS] * (s[S_VDOT] - s[S_VDOT_LPF])


@_compile
def _ap_update_pitch(p: Vec, s: Vec) -> None:
    """``_update_pitch``: the SEBdot law with PTCH_DAMP, the SEB and speed-trim (I_KE)
    integrators with upstream's limits and fade, the pitch limits and VERT_ACC."""
    dt, tc = s[S_DT], p[P_TC]
    pmax, pmin = p[P_PMAX], p[P_PMIN]
    ske_w = ap_constrain(p[P_SPDW], 0.0, 2.0)
    if s[S_UNDERSPEED] != 0.0 or p[P_GLIDING] != 0.0:
        ske_w = 2.0
    spe_w = min(2.0 - ske_w, 1.0)
    ske_w = min(ske_w, 1.0)
    s[S_SKE_W] = ske_w
    seb_dem = s[S_SPE_DEM] * spe_w - s[S_SKE_DEM] * ske_w
    seb_est = s[S_SPE_EST] * spe_w - s[S_SKE_EST] * ske_w
    sebdot_dem = s[S_HRATE] * GRAVITY_MSS * spe_w + (seb_dem - seb_est) / tc
    lo, hi = -p[P_SINK_MAX] * GRAVITY_MSS, p[P_CLMB] * GRAVITY_MSS
    if sebdot_dem < lo:
        sebdot_dem = lo
        s[S_SEB_CLIP] = CLIP_MIN
    elif sebdot_dem > hi:
        sebdot_dem = hi
        s[S_SEB_CLIP] = CLIP_MAX
    else:
        s[S_SEB_CLIP] = CLIP_NONE
    sebdot_est = s[S_SPEDOT] * spe_w - s[S_SKEDOT] * ske_w
    sebdot_err = sebdot_dem - sebdot_est
    total = sebdot_dem + sebdot_err * p[P_PDAMP]
    gain_inv = s[S_TAS] * GRAVITY_MSS
    i_min = gain_inv * (pmin - math.radians(5.0)) - total
    i_max = gain_inv * (pmax + math.radians(5.0)) - total
    span = i_max - i_min
    delta = ap_constrain(sebdot_err * p[P_IGAIN] * dt, -span * 0.1, span * 0.1)
    unc = (total + s[S_ISEB] + delta + s[S_IKE]) / gain_inv
    if (unc > pmax and delta > 0.0) or (unc < pmin and delta < 0.0):
        coef = 1.0 - dt / (dt + tc)  # fade both integrators while saturating
        s[S_ISEB] = s[S_ISEB] * coef
        s[S_IKE] = s[S_IKE] * coef
    else:
        s[S_ISEB] = s[S_ISEB] + delta
        s[S_IKE] = s[S_IKE] + (s[S_SKE_EST] - s[S_SKE_DEM]) * ske_w * dt / tc
    s[S_ISEB] = ap_constrain(s[S_ISEB], i_min, i_max)
    ke_lim = 0.25 * (pmax - pmin) * gain_inv
    s[S_IKE] = ap_constrain(s[S_IKE], -ke_lim, ke_lim)
    s[S_ISEB_MIN], s[S_ISEB_MAX] = i_min, i_max
    unc = (total + s[S_ISEB] + s[S_IKE]) / gain_inv
    if p[P_GLIDING] != 0.0:
        unc += (s[S_TASADJ] - p[P_FF_V0]) * p[P_FF_K]
    s[S_PITCH_UNC] = unc
    pitch = ap_constrain(unc, pmin, pmax)
    incr = dt * p[P_VACC] / s[S_TAS]
    if pitch - s[S_LAST_PITCH] > incr:
        pitch = s[S_LAST_PITCH] + incr
    elif pitch - s[S_LAST_PITCH] < -incr:
        pitch = s[S_LAST_PITCH] - incr
    s[S_PITCH] = pitch
    s[S_LAST_PITCH] = pitch


@_compile
def _ap_update_throttle(p: Vec, s: Vec, theta_rad: float, phi_rad: float) -> None:
    """``_update_throttle_with_airspeed``: total-energy error (its height part limited so as not
    to over/underspeed), the 2·DT filter on its rate, FF + PD with the bank compensation, the
    integrator and its limits, THR_SLEWRATE on FF + PD, the clip status."""
    dt, tc = s[S_DT], p[P_TC]
    thr_max, thr_min = p[P_THR_MAX], p[P_THR_MIN]
    spe_err_max = max(s[S_SKE_EST] - 0.5 * s[S_TASMIN] * s[S_TASMIN], 0.0)
    spe_err_min = min(s[S_SKE_EST] - 0.5 * s[S_TASMAX] * s[S_TASMAX], 0.0)
    s[S_SPEDOT_DEM] = (s[S_SPE_DEM] - s[S_SPE_EST]) / tc
    s[S_STE_ERR] = (ap_constrain(s[S_SPE_DEM] - s[S_SPE_EST], spe_err_min, spe_err_max)
                    + s[S_SKE_DEM] - s[S_SKE_EST])
    stedot_dem = ap_constrain(s[S_SPEDOT_DEM] + s[S_SKEDOT_DEM], s[S_STEDOT_MIN],
                              s[S_STEDOT_MAX])
    stedot_err = stedot_dem - s[S_SPEDOT] - s[S_SKEDOT]
    k = 2.0 * dt
    stedot_err = k * stedot_err + (1.0 - k) * s[S_STEDOT_ERR_LAST]
    s[S_STEDOT_ERR_LAST] = stedot_err
    if s[S_UNDERSPEED] != 0.0:
        thr = 1.0
    elif p[P_GLIDING] != 0.0:
        thr = 0.0
    else:
        span = s[S_STEDOT_MAX] - s[S_STEDOT_MIN]
        k_ste2thr = 1.0 / (tc * span / (thr_max - thr_min))
        # cos φ as upstream's sqrt(a.y² + b.y²): the body y axis's horizontal part
        cy = math.cos(theta_rad) * math.sin(phi_rad)
        cos_phi = math.sqrt(max(1.0 - cy * cy, 0.0))
        stedot_dem = stedot_dem + p[P_RLL2THR] * (
            1.0 / ap_constrain(cos_phi * cos_phi, 0.1, 1.0) - 1.0)
        ff = p[P_THR_CRUISE] + stedot_dem / span * (thr_max - thr_min)
        thr = (s[S_STE_ERR] + stedot_err * p[P_THR_DAMP]) * k_ste2thr + ff
        thr_min0 = ap_constrain(thr_min, 0.0, thr_max)
        amp = 0.5 * (thr_max - thr_min0)
        i_max = ap_constrain(thr_max - thr + 0.1, -amp, amp)
        i_min = ap_constrain(thr_min - thr - 0.1, -amp, amp)
        s[S_ITHR] = s[S_ITHR] + (s[S_STE_ERR] * p[P_IGAIN]) * dt * k_ste2thr
        s[S_ITHR] = ap_constrain(s[S_ITHR], i_min, i_max)
        if p[P_SLEW] != 0.0:
            incr = dt * (thr_max - thr_min0) * p[P_SLEW] * 0.01
            thr = ap_constrain(thr, s[S_LAST_THR] - incr, s[S_LAST_THR] + incr)
            s[S_LAST_THR] = thr
        thr = thr + s[S_ITHR]
        s[S_FF_THR], s[S_ITHR_MIN], s[S_ITHR_MAX] = ff, i_min, i_max
    if thr > thr_max:
        s[S_THR_CLIP] = CLIP_MAX
        thr = thr_max
    elif thr < thr_min:
        s[S_THR_CLIP] = CLIP_MIN
        thr = thr_min
    else:
        s[S_THR_CLIP] = CLIP_NONE
    s[S_THR] = thr


@_compile
def _ap_detect_bad_descent(p: Vec, s: Vec) -> None:
    """``_detect_bad_descent``: an unachievable speed demand (STE error > 200 J/kg, energy
    falling, throttle ≥ 90 %) demands TASmin until the STE error is ≤ 0."""
    stedot = s[S_SPEDOT] + s[S_SKEDOT]
    under = s[S_UNDERSPEED] != 0.0
    bad = s[S_BAD_DESCENT] != 0.0
    if (((not under and s[S_STE_ERR] > 200.0 and stedot < 0.0
          and s[S_THR] >= p[P_THR_MAX] * 0.9)
         or (bad and not under and s[S_STE_ERR] > 0.0)) and p[P_GLIDING] == 0.0):
        s[S_BAD_DESCENT] = 1.0
    else:
        s[S_BAD_DESCENT] = 0.0
    if p[P_GLIDER_ONLY] != 0.0:
        s[S_BAD_DESCENT] = 0.0


@_compile
def ap_tecs_update_pitch_throttle(p: Vec, s: Vec, t_s: float, dt_s: float, hgt_dem_m: float,
                                  eas_dem_mps: float, theta_rad: float, phi_rad: float,
                                  load_factor: float) -> None:
    """One ``update_pitch_throttle`` in normal flight with an airspeed sensor: the height
    demand (m, above home, as the height given to :func:`ap_tecs_update_50hz`), the EAS demand
    (m/s), pitch and bank (rad), the load factor (1/cos φ in ArduPlane).  ``dt_s``: time since
    the last call (the first call resets, as upstream's).  Outputs: ``pitch_dem`` (rad) and
    ``throttle_dem`` (0–1) in ``s``."""
    s[S_NOW] = t_s
    s[S_DT] = max(dt_s, 0.001)
    if s[S_NEED_RESET] != 0.0:
        s[S_DT] = 1e9  # the first call: upstream's DT is the time since boot
    s[S_HIN_RAW] = hgt_dem_m
    s[S_EASDEM] = eas_dem_mps
    s[S_LOAD] = load_factor
    # the height demand holds while the vehicle cannot follow it
    climb_cond = s[S_PITCH_UNC] > p[P_PMAX] or s[S_THR_CLIP] == CLIP_MAX
    sink_cond = s[S_PITCH_UNC] < p[P_PMIN] or s[S_THR_CLIP] == CLIP_MIN
    if ((climb_cond and hgt_dem_m > s[S_HIN_PREV])
            or (sink_cond and hgt_dem_m < s[S_HIN_PREV])):
        s[S_HIN] = s[S_HIN_PREV]
    else:
        s[S_HIN] = hgt_dem_m
    _ap_initialise_states(p, s, s[S_HGT], theta_rad)
    # _update_STE_rate_lim (the climb limit of the previous height-demand update)
    s[S_STEDOT_MAX] = s[S_CLIMB_LIM] * GRAVITY_MSS
    s[S_STEDOT_MIN] = -p[P_SINK_MIN] * GRAVITY_MSS
    _ap_update_speed_demand(p, s)
    _ap_update_height_demand(p, s)
    _ap_detect_underspeed(p, s)
    _ap_update_energies(s)
    _ap_update_pitch(p, s)
    _ap_update_throttle(p, s, theta_rad, phi_rad)
    s[S_USING_ASPD] = 1.0
    _ap_detect_bad_descent(p, s)
