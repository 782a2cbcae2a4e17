"""A Total Energy Control System (TECS) and the pitch-attitude / pitch-rate loop under it:
the altitude/airspeed controller ArduPlane and PX4 fly (Lambregts 1983; ArduPilot
``libraries/AP_TECS/AP_TECS.cpp``, ``libraries/APM_Control/AP_PitchController.cpp``).

Pure control code (no JSBSim, MAVLink or Rerun).  SI units and radians throughout; the
parameters keep ArduPilot's names and meanings (docs/tecs.md has the mapping).

Energy, per unit mass (J/kg = m²/s²):

    SPE = g·H            (potential)        SKE = ½·V²            (kinetic)
    STE = SPE + SKE      (total)            SEB = w_P·SPE − w_K·SKE  (balance),
    w_K = TECS_SPDWEIGHT ∈ [0, 2], w_P = 2 − w_K.

* **Throttle** controls the total energy: with the rate limits Ė_max = g·TECS_CLMB_MAX and
  Ė_min = −g·TECS_SINK_MIN (the climb rate at full throttle and the sink rate at idle, at the
  cruise speed) the throttle gain is K = (δt_max − δt_min) / (τ·(Ė_max − Ė_min)), τ =
  TECS_TIME_CONST, and

      δt = δt_ff + K·(e_STE + TECS_THR_DAMP·ė_STE) + I_thr,
      δt_ff = TRIM_THROTTLE + Ė_dem·(δt_max − δt_min)/(Ė_max − Ė_min)
              (+ TECS_RLL2THR·(1/cos²φ − 1), the induced drag of a bank),
      İ_thr = TECS_INTEG_GAIN·K·e_STE, clipped so that it can drive δt at most 0.1 past a
      throttle limit (ArduPilot's anti-windup) and to ±½ of the throttle range.

* **Pitch** controls the balance: with G = V·τ·g,

      θ_dem = (e_SEB + Ṡ_dem·τ + TECS_PTCH_DAMP·ė_SEB + I_SEB) / G,
      İ_SEB = TECS_INTEG_GAIN·e_SEB (not in the direction that would drive θ_dem further
      past a pitch limit; I_SEB bounded so that θ_dem exceeds a limit by at most 0.0783 rad),

  θ_dem clipped to [θ_min, θ_max] and rate-limited to TECS_VERT_ACC / V.
* **Demands.**  The height demand moves towards H_d at no more than TECS_CLMB_MAX up and
  TECS_SINK_MAX down; its rate demand is Ḣ_d clipped to the same limits.  The speed demand is
  V_d within [AIRSPEED_MIN, AIRSPEED_MAX], its rate V̇_d clipped to ½·Ė_max/V … ½·Ė_min/V.
* **Filters** (ArduPilot's complementary filters).  Speed: a second-order filter of the
  measured airspeed whose integrator is the estimate of V̇ (ArduPilot feeds the
  accelerometer's along-body acceleration in as well; flywing's sensors have no
  accelerometer, so that input is zero and the filter alone estimates V̇, with its
  poles at TECS_SPD_OMEGA).  Height: the measured vertical velocity (ArduPilot uses the
  EKF's, flywing's air data give −v_d) is the climb rate, and the height is the measured
  height complementary-filtered with it at TECS_HGT_OMEGA.
* **Underspeed protection.**  When the filtered speed is below 0.9·AIRSPEED_MIN with the
  throttle demand at ≥ 95 % of its maximum (or the wing is below the height demand while
  underspeed is already set), the throttle goes to its maximum, the speed demand to
  AIRSPEED_MIN and the pitch loop controls speed only (w_K = 2): the wing gives up height
  for speed.

The energy loops run at :data:`TECS_RATE_HZ` (ArduPlane's 50 Hz), their outputs held between
updates; the pitch loop runs at every control tick:

    q_dem = (θ_dem − θ)/PTCH2SRV_TCONST + (turn compensation, PTCH2SRV_RLL),
    s = SCALING_SPEED / V   (ArduPlane's airspeed scaler),
    u = PTCH_RATE_P·s²·(q_dem − q) + I + PTCH_RATE_D·s²·d(q_dem − q)/dt
        + PTCH_RATE_FF·s·q_dem,
    İ = PTCH_RATE_I·s²·(q_dem − q), |I| ≤ PTCH_RATE_IMAX, held while the output is at a
    limit in the direction it would grow,

u in radians of ArduPlane's servo output, whose full travel is ±45°: the elevator is
δe = δe_trim − (u/45°)·δe_max, δe_trim the servo trim (SERVO2_TRIM); the minus sign because
flywing's δe > 0 is trailing edge down (nose down) and ArduPlane's positive pitch output is
nose up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from autopilot.core.frames import G_MPS2
from autopilot.core.messages import Command, LongitudinalReference, Measurement
from autopilot.tick.tecs import SERVO_FULL_RAD, pitch_rate_step, tecs_inputs_ok

__all__ = [
    "SERVO_FULL_RAD",
    "TECS_RATE_HZ",
    "PitchGains",
    "PitchRateLoop",
    "TecsCore",
    "TecsDiagnostics",
    "TecsGains",
    "TecsLaw",
    "pitch_rate_step",
    "tecs_inputs_ok",
]

#: How often the energy loops run (ArduPlane runs TECS at 50 Hz), Hz.
TECS_RATE_HZ = 50.0
#: How far past a pitch limit the SEB integrator may push the demand (ArduPilot: 0.0783 rad).
PITCH_INTEG_MARGIN_RAD = 0.0783


def _finite_positive(name: str, v: float) -> None:
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {v!r}")


def _finite_nonneg(name: str, v: float) -> None:
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"{name} must be a finite number ≥ 0, got {v!r}")


@dataclass(frozen=True, slots=True)
class TecsGains:
    """The energy loops' parameters (SI), each an ArduPilot parameter (name in the comment).

    time_const_s: TECS_TIME_CONST (s); thr_damp: TECS_THR_DAMP (s); integ_gain:
    TECS_INTEG_GAIN (1/s); spd_weight: TECS_SPDWEIGHT (0 … 2); ptch_damp: TECS_PTCH_DAMP (s);
    clmb_max_mps / sink_min_mps / sink_max_mps: TECS_CLMB_MAX / TECS_SINK_MIN /
    TECS_SINK_MAX (m/s); vert_acc_mps2: TECS_VERT_ACC (m/s²); hgt_omega_radps /
    spd_omega_radps: TECS_HGT_OMEGA / TECS_SPD_OMEGA (rad/s); rll2thr: TECS_RLL2THR (J/kg/s
    of extra energy rate per unit of 1/cos²φ − 1); pitch_max_rad / pitch_min_rad: the pitch
    demand limits (TECS_PITCH_MAX/MIN, or PTCH_LIM_MAX_DEG/MIN_DEG when those are 0);
    tas_min_mps / tas_max_mps: AIRSPEED_MIN / AIRSPEED_MAX (m/s); trim_throttle: TRIM_THROTTLE
    as a fraction; thr_min / thr_max: THR_MIN / THR_MAX as fractions.
    """

    time_const_s: float = 5.0
    thr_damp: float = 0.5
    integ_gain: float = 0.3
    spd_weight: float = 1.0
    ptch_damp: float = 0.0
    clmb_max_mps: float = 5.0
    sink_min_mps: float = 2.0
    sink_max_mps: float = 5.0
    vert_acc_mps2: float = 7.0
    hgt_omega_radps: float = 3.0
    spd_omega_radps: float = 2.0
    rll2thr: float = 10.0
    pitch_max_rad: float = math.radians(20.0)
    pitch_min_rad: float = math.radians(-25.0)
    tas_min_mps: float = 18.0
    tas_max_mps: float = 35.0
    trim_throttle: float = 0.45
    thr_min: float = 0.0
    thr_max: float = 1.0

    def __post_init__(self) -> None:
        for name in ("time_const_s", "clmb_max_mps", "sink_min_mps", "sink_max_mps",
                     "vert_acc_mps2", "hgt_omega_radps", "spd_omega_radps", "tas_min_mps"):
            _finite_positive(name, getattr(self, name))
        for name in ("thr_damp", "integ_gain", "ptch_damp", "rll2thr"):
            _finite_nonneg(name, getattr(self, name))
        if not 0.0 <= self.spd_weight <= 2.0:
            raise ValueError(f"spd_weight must be in [0, 2], got {self.spd_weight!r}")
        if not self.pitch_min_rad < 0.0 < self.pitch_max_rad:
            raise ValueError(f"need pitch_min < 0 < pitch_max, got {self.pitch_min_rad!r}, "
                             f"{self.pitch_max_rad!r} rad")
        if not self.tas_min_mps < self.tas_max_mps:
            raise ValueError(f"need tas_min < tas_max, got {self.tas_min_mps!r}, "
                             f"{self.tas_max_mps!r} m/s")
        if not 0.0 <= self.thr_min < self.thr_max <= 1.0:
            raise ValueError(f"need 0 ≤ thr_min < thr_max ≤ 1, got {self.thr_min!r}, "
                             f"{self.thr_max!r}")
        if not self.thr_min <= self.trim_throttle <= self.thr_max:
            raise ValueError(f"trim_throttle must be within [thr_min, thr_max], got "
                             f"{self.trim_throttle!r}")


@dataclass(frozen=True, slots=True)
class PitchGains:
    """ArduPlane's pitch controller (AP_PitchController) parameters.

    rate_p, rate_i, rate_d, rate_ff: PTCH_RATE_P / _I / _D / _FF (servo-output radians per
    rad/s of pitch rate, scaled as in ArduPlane); rate_imax: PTCH_RATE_IMAX (bound on the
    integrator, in servo-output radians as ArduPlane's AC_PID runs it);
    tconst_s: PTCH2SRV_TCONST (s, attitude error → rate demand); roll_ff: PTCH2SRV_RLL
    (turn compensation); scaling_speed_mps: SCALING_SPEED (m/s).
    """

    rate_p: float = 0.04
    rate_i: float = 0.15
    rate_d: float = 0.0
    rate_ff: float = 0.345
    rate_imax: float = 0.666
    tconst_s: float = 0.5
    roll_ff: float = 1.0
    scaling_speed_mps: float = 15.0

    def __post_init__(self) -> None:
        for name in ("rate_p", "rate_i", "rate_d", "rate_ff", "rate_imax", "roll_ff"):
            _finite_nonneg(name, getattr(self, name))
        for name in ("tconst_s", "scaling_speed_mps"):
            _finite_positive(name, getattr(self, name))


@dataclass(slots=True)
class TecsDiagnostics:
    """Per-tick diagnostics of the TECS law (SI; energies per unit mass, J/kg = m²/s²)."""

    h_dem_m: float = 0.0  # rate-limited height demand
    h_rate_dem_mps: float = 0.0  # climb-rate demand
    tas_dem_mps: float = 0.0  # speed demand (within the airspeed limits)
    h_est_m: float = 0.0  # complementary-filtered height
    tas_est_mps: float = 0.0  # complementary-filtered airspeed
    tas_rate_est_mps2: float = 0.0  # its rate estimate
    ste_err: float = 0.0  # total-energy error (J/kg)
    ste_dot_err: float = 0.0  # total-energy rate error, filtered (W/kg)
    seb_err: float = 0.0  # energy-balance error (J/kg)
    seb_dot_err: float = 0.0  # energy-balance rate error (W/kg)
    integ_thr: float = 0.0  # throttle integrator state (fraction)
    integ_seb: float = 0.0  # pitch integrator state (J/kg)
    pitch_dem_rad: float = 0.0  # pitch-attitude demand
    q_dem_radps: float = 0.0  # pitch-rate demand of the attitude loop
    pitch_integ: float = 0.0  # pitch-rate loop integrator (servo-output rad)
    underspeed: bool = False
    elevator_saturated: bool = False
    throttle_saturated: bool = False
    guard_active: bool = False
    bad_measurement: bool = False
    u_h_known: float = 0.0  # TECS has no model: nothing known is given to observers
    u_v_known: float = 0.0

    @property
    def saturated(self) -> bool:
        """Either longitudinal actuator at a controller limit this tick."""
        return self.elevator_saturated or self.throttle_saturated


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class TecsCore:
    """The energy loops: (height, climb rate, airspeed, roll, demands) → (θ_dem, δt_dem).

    Call :meth:`update` every ``dt_s`` seconds (the TECS rate).  The state starts from the
    first measurement (filters on it, demands on it, integrators at zero, the previous
    throttle at ``throttle0`` and the previous pitch demand at ``pitch0_rad``).
    """

    def __init__(self, gains: TecsGains, dt_s: float) -> None:
        _finite_positive("dt_s", dt_s)
        self.gains = gains
        self.dt_s = dt_s
        self.started = False
        self.h_f = self.h_rate = self.tas_f = self.tas_rate = 0.0
        self.h_dem = self.h_rate_dem = self.tas_dem = self.tas_rate_dem = 0.0
        self.ste_dot_err_last = 0.0
        self.integ_thr = self.integ_seb = 0.0
        self.pitch_dem = self.pitch_dem_unc = 0.0
        self.throttle_dem = 0.0
        self.underspeed = False
        self.ste_err = self.ste_dot_err = self.seb_err = self.seb_dot_err = 0.0

    def start(self, h_m: float, v_mps: float, pitch0_rad: float, throttle0: float) -> None:
        """Initialise the filters and demands on the current state."""
        self.h_f, self.h_rate, self.tas_f, self.tas_rate = h_m, 0.0, v_mps, 0.0
        self.h_dem, self.tas_dem = h_m, v_mps
        self.pitch_dem = self.pitch_dem_unc = pitch0_rad
        self.throttle_dem = throttle0
        self.integ_thr = self.integ_seb = 0.0
        self.ste_dot_err_last = 0.0
        self.underspeed = False
        self.started = True

    # -- filters -------------------------------------------------------------------------
    def _filters(self, h_m: float, climb_mps: float, v_mps: float) -> None:
        g, dt = self.gains, self.dt_s
        # height: the measured climb rate integrated, pulled to the measured height at ω_h
        self.h_rate = climb_mps
        self.h_f += (climb_mps + g.hgt_omega_radps * (h_m - self.h_f)) * dt
        # airspeed: ArduPilot's second-order complementary filter, no accelerometer input
        w = g.spd_omega_radps
        err = v_mps - self.tas_f
        self.tas_rate += err * w * w * dt
        self.tas_f = max(self.tas_f + (self.tas_rate + err * w * math.sqrt(2.0)) * dt, 3.0)

    # -- demands -------------------------------------------------------------------------
    def _demands(self, ref: LongitudinalReference) -> None:
        g, dt = self.gains, self.dt_s
        step = ref.h_m - self.h_dem
        up, down = g.clmb_max_mps * dt, g.sink_max_mps * dt
        if step > up:
            self.h_dem += up
            self.h_rate_dem = g.clmb_max_mps
        elif step < -down:
            self.h_dem -= down
            self.h_rate_dem = -g.sink_max_mps
        else:
            self.h_dem = ref.h_m
            self.h_rate_dem = _clip(ref.h_dot_mps, -g.sink_max_mps, g.clmb_max_mps)
        target = g.tas_min_mps if self.underspeed else ref.v_mps
        target = _clip(target, g.tas_min_mps, g.tas_max_mps)
        ste_max, ste_min = g.clmb_max_mps * G_MPS2, -g.sink_min_mps * G_MPS2
        rate_max, rate_min = 0.5 * ste_max / self.tas_f, 0.5 * ste_min / self.tas_f
        dv = target - self.tas_dem
        if dv > rate_max * dt:
            self.tas_dem += rate_max * dt
            self.tas_rate_dem = rate_max
        elif dv < rate_min * dt:
            self.tas_dem += rate_min * dt
            self.tas_rate_dem = rate_min
        else:
            self.tas_dem = target
            self.tas_rate_dem = _clip(ref.v_dot_mps2 if target == ref.v_mps else 0.0,
                                      rate_min, rate_max)

    def _detect_underspeed(self) -> None:
        g = self.gains
        self.underspeed = bool(
            (self.tas_f < 0.9 * g.tas_min_mps and self.throttle_dem >= 0.95 * g.thr_max)
            or (self.underspeed and self.h_f < self.h_dem))

    # -- the two loops -------------------------------------------------------------------
    def update(self, h_m: float, climb_mps: float, v_mps: float, phi_rad: float,
               ref: LongitudinalReference) -> tuple[float, float]:
        """One TECS step: (pitch demand rad, throttle demand 0…1)."""
        g, dt = self.gains, self.dt_s
        self._filters(h_m, climb_mps, v_mps)
        self._detect_underspeed()
        self._demands(ref)
        tas = self.tas_f
        spe_dem, ske_dem = self.h_dem * G_MPS2, 0.5 * self.tas_dem**2
        spe_dot_dem, ske_dot_dem = self.h_rate_dem * G_MPS2, tas * self.tas_rate_dem
        spe, ske = self.h_f * G_MPS2, 0.5 * tas * tas
        spe_dot, ske_dot = self.h_rate * G_MPS2, tas * self.tas_rate

        # throttle: total energy
        ste_max, ste_min = g.clmb_max_mps * G_MPS2, -g.sink_min_mps * G_MPS2
        thr_range = g.thr_max - g.thr_min
        spe_err_max = 0.5 * g.tas_max_mps**2 - ske_dem
        spe_err_min = 0.5 * g.tas_min_mps**2 - ske_dem
        self.ste_err = _clip(spe_dem - spe, spe_err_min, spe_err_max) + ske_dem - ske
        ste_dot_dem = _clip(spe_dot_dem + ske_dot_dem, ste_min, ste_max)
        err_dot = ste_dot_dem - spe_dot - ske_dot
        self.ste_dot_err = 0.2 * err_dot + 0.8 * self.ste_dot_err_last
        self.ste_dot_err_last = self.ste_dot_err
        if self.underspeed:
            thr = g.thr_max
        else:
            k_thr = 1.0 / (g.time_const_s * (ste_max - ste_min) / thr_range)
            cos2 = _clip(math.cos(phi_rad) ** 2, 0.1, 1.0)
            ff_dem = ste_dot_dem + g.rll2thr * (1.0 / cos2 - 1.0)
            ff = g.trim_throttle + ff_dem / (ste_max - ste_min) * thr_range
            thr = (self.ste_err + self.ste_dot_err * g.thr_damp) * k_thr + ff
            thr = _clip(thr, g.thr_min, g.thr_max)
            max_amp = 0.5 * thr_range
            i_max = _clip(g.thr_max - thr + 0.1, -max_amp, max_amp)
            i_min = _clip(g.thr_min - thr - 0.1, -max_amp, max_amp)
            self.integ_thr = _clip(self.integ_thr + self.ste_err * g.integ_gain * dt * k_thr,
                                   i_min, i_max)
            thr += self.integ_thr
        self.throttle_dem = _clip(thr, g.thr_min, g.thr_max)

        # pitch: energy balance
        w_k = 2.0 if self.underspeed else g.spd_weight
        w_p = 2.0 - w_k
        seb_dem = spe_dem * w_p - ske_dem * w_k
        seb_dot_dem = spe_dot_dem * w_p - ske_dot_dem * w_k
        self.seb_err = seb_dem - (spe * w_p - ske * w_k)
        self.seb_dot_err = seb_dot_dem - (spe_dot * w_p - ske_dot * w_k)
        integ_in = self.seb_err * g.integ_gain
        if self.pitch_dem_unc > g.pitch_max_rad:
            integ_in = min(integ_in, g.pitch_max_rad - self.pitch_dem_unc)
        elif self.pitch_dem_unc < g.pitch_min_rad:
            integ_in = max(integ_in, g.pitch_min_rad - self.pitch_dem_unc)
        gain_inv = tas * g.time_const_s * G_MPS2
        temp = self.seb_err + seb_dot_dem * g.time_const_s + self.seb_dot_err * g.ptch_damp
        i_min = gain_inv * (g.pitch_min_rad - PITCH_INTEG_MARGIN_RAD) - temp
        i_max = gain_inv * (g.pitch_max_rad + PITCH_INTEG_MARGIN_RAD) - temp
        rng = i_max - i_min
        delta = _clip(integ_in * dt, -0.1 * rng, 0.1 * rng)
        i_min, i_max = min(i_min, self.integ_seb), max(i_max, self.integ_seb)
        self.integ_seb = _clip(self.integ_seb + delta, i_min, i_max)
        self.pitch_dem_unc = (temp + self.integ_seb) / gain_inv
        pitch = _clip(self.pitch_dem_unc, g.pitch_min_rad, g.pitch_max_rad)
        incr = dt * g.vert_acc_mps2 / tas
        self.pitch_dem = _clip(pitch, self.pitch_dem - incr, self.pitch_dem + incr)
        return self.pitch_dem, self.throttle_dem


class PitchRateLoop:
    """ArduPlane's pitch controller: pitch-attitude error → pitch-rate demand → elevator.

    ``update`` runs at every control tick (``dt_s``) and returns δe (rad, flywing's sign:
    trailing edge down positive) within ±``elevator_limit_rad``.
    """

    def __init__(self, gains: PitchGains, elevator_limit_rad: float, dt_s: float,
                 elevator_trim_rad: float = 0.0) -> None:
        _finite_positive("elevator_limit_rad", elevator_limit_rad)
        _finite_positive("dt_s", dt_s)
        if not (math.isfinite(elevator_trim_rad) and abs(elevator_trim_rad) < elevator_limit_rad):
            raise ValueError(f"elevator_trim_rad must be within ±elevator_limit_rad, got "
                             f"{elevator_trim_rad!r}")
        self.gains = gains
        self.limit = elevator_limit_rad
        self.trim = elevator_trim_rad
        self.dt_s = dt_s
        self.integ = 0.0
        self.err_last: float | None = None
        self.q_dem = 0.0
        self.saturated = False

    def update(self, pitch_dem_rad: float, theta_rad: float, q_radps: float, v_mps: float,
               phi_rad: float) -> float:
        """δe for this tick."""
        g = self.gains
        de, self.integ, err, self.q_dem, self.saturated = pitch_rate_step(
            pitch_dem_rad, theta_rad, q_radps, v_mps, phi_rad, self.integ,
            math.nan if self.err_last is None else self.err_last, g.tconst_s, g.roll_ff,
            g.scaling_speed_mps, g.rate_p, g.rate_i, g.rate_d, g.rate_ff, g.rate_imax,
            self.limit, self.trim, self.dt_s)
        self.err_last = err
        return de


class TecsLaw:
    """TECS and the pitch loop together: one control tick from a Measurement to δe, δt.

    The energy loops run every ``round(1 / (TECS_RATE_HZ·dt_s))`` ticks (at every tick when
    dt_s is longer than their period), their outputs held in between.  A measurement with a
    non-finite value the law reads holds the last command (``bad_measurement``).
    """

    def __init__(self, tecs: TecsGains, pitch: PitchGains, elevator_limit_rad: float,
                 dt_s: float, elevator_trim_rad: float = 0.0) -> None:
        self.every = max(1, round(1.0 / (TECS_RATE_HZ * dt_s)))
        self.core = TecsCore(tecs, self.every * dt_s)
        self.pitch = PitchRateLoop(pitch, elevator_limit_rad, dt_s, elevator_trim_rad)
        self.k = 0
        self.last = Command(0.0, tecs.trim_throttle)

    def reconfigure(self, tecs: TecsGains, pitch: PitchGains) -> None:
        """New gains from the next tick on (states kept)."""
        self.core.gains = tecs
        self.pitch.gains = pitch

    def update(self, m: Measurement, ref: LongitudinalReference
               ) -> tuple[Command, TecsDiagnostics]:
        """One control tick."""
        climb = -m.vd_mps
        core = self.core
        if not tecs_inputs_ok(m.h_m, climb, m.v_mps, m.theta_rad, m.q_radps, m.phi_rad,
                              ref.h_m, ref.h_dot_mps, ref.v_mps, ref.v_dot_mps2):
            d = self._diag()
            d.bad_measurement = True
            return self.last, d
        if not core.started:
            core.start(m.h_m, m.v_mps, m.theta_rad, m.throttle_pos)
        if self.k % self.every == 0:
            core.update(m.h_m, climb, m.v_mps, m.phi_rad, ref)
        self.k += 1
        de = self.pitch.update(core.pitch_dem, m.theta_rad, m.q_radps, m.v_mps, m.phi_rad)
        cmd = Command(de, core.throttle_dem)
        self.last = cmd
        return cmd, self.diagnostics()

    def throttle_at_limit(self) -> bool:
        """The throttle demand is at THR_MIN or THR_MAX."""
        c, g = self.core, self.core.gains
        return c.throttle_dem <= g.thr_min or c.throttle_dem >= g.thr_max

    def diagnostics(self) -> TecsDiagnostics:
        """The diagnostics of the tick just flown (its saturation flags included)."""
        d = self._diag()
        d.elevator_saturated = self.pitch.saturated
        d.throttle_saturated = self.throttle_at_limit()
        return d

    def _diag(self) -> TecsDiagnostics:
        c, p = self.core, self.pitch
        return TecsDiagnostics(
            h_dem_m=c.h_dem, h_rate_dem_mps=c.h_rate_dem, tas_dem_mps=c.tas_dem,
            h_est_m=c.h_f, tas_est_mps=c.tas_f, tas_rate_est_mps2=c.tas_rate,
            ste_err=c.ste_err, ste_dot_err=c.ste_dot_err, seb_err=c.seb_err,
            seb_dot_err=c.seb_dot_err, integ_thr=c.integ_thr, integ_seb=c.integ_seb,
            pitch_dem_rad=c.pitch_dem, q_dem_radps=p.q_dem, pitch_integ=p.integ,
            underspeed=c.underspeed)


#: Diagnostics fields logged as signals (the flags are logged as every flight's).
DIAG_FIELDS = tuple(f.name for f in fields(TecsDiagnostics)
                    if f.name not in ("elevator_saturated", "throttle_saturated",
                                      "guard_active", "bad_measurement", "u_h_known",
                                      "u_v_known"))
