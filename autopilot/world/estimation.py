"""The state estimator between the sensors and the law: what an autopilot knows of H, Ḣ, V,
γ and α when it has a baro, a pitot, an IMU, a GPS and an AHRS instead of the truth.

Two steady-state Kalman filters, each predicting with the accelerometers every tick and
correcting at its sensors' rates (gains from the discrete algebraic Riccati equation of the
*nominal* sensor suite, so they are designed once for a sensor class, not per flight):

* height: state [h, ḣ, b] with the vertical specific force as input,
  ḣ' = a_up − b (b: its bias), corrected by the baro (h) at its rate and by the GPS
  climb rate (−v_down) when a fix arrives — compared with the estimate of
  ``gps_latency_s`` ago, the correction applied now;
* airspeed: state [V, b_x] with the specific force along the air-relative velocity as
  input, V' = f_w − g sin γ − b_x, corrected by the pitot.  A gust changes V without any
  acceleration the IMU sees: the filter's process noise carries a wind-acceleration term
  (``wind_accel_psd``) so the pitot is followed through gusts.

Then γ̂ = asin(ḣ̂ / V̂) (inertial climb rate over airspeed: exact in horizontal wind) and
α̂ = θ̂ − γ̂ (wings level; in a bank α = θ − γ holds only to first order in φ).  q, p, r are
the gyros', the attitude the AHRS's, δT and δ̇T the ESC's.  β has no sensor: β̂ = 0.

Failure handling: a baro sample whose innovation exceeds ``gate_sigma`` standard deviations
is refused (a step or a spike); after ``reset_after_s`` of refusals the height is reset to
the baro (there is no other height reference).  A frozen pitot (no change in
``pitot_frozen_s`` while the IMU says the airspeed changed) is declared failed and V̂ then
follows the IMU alone, corrected by GPS ground speed plus the wind last estimated.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

import numpy as np

from autopilot.core.frames import G_MPS2, air_path_specific_force, down_specific_force
from autopilot.core.messages import Measurement
from autopilot.world.sensors.presets import SensorSpec
from autopilot.world.sensors.suite import SensorFrame, period_ticks


class _Kalman:
    """A small linear Kalman filter whose state is predicted elsewhere (every tick, with the
    IMU) and whose covariance is propagated only when a measurement arrives: P over n
    ticks is F(n·dt) P F(n·dt)ᵀ + Q(n·dt), F and Q of the continuous model below.

    spread_ticks > 1 applies each correction K·r in equal parts over that many ticks
    instead of at once: the estimate stays continuous between the sensors' samples (an
    observer that differentiates it then sees no 50-Hz steps), at the price of delaying
    the correction by half a sample period on average.
    """

    def __init__(self, p0: list[float], F: Callable[[float], np.ndarray],
                 Q: Callable[[float], np.ndarray], dt_s: float, spread_ticks: int = 1) -> None:
        self.P = np.diag(p0)
        self._F, self._Q, self._dt = F, Q, dt_s
        self._cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._ticks = 0  # ticks since P was last propagated
        self._spread = max(1, spread_ticks)
        self._rate = [0.0] * len(p0)  # correction applied per tick while _left > 0
        self._left = 0

    def tick(self, x: list[float]) -> None:
        """One control tick has passed: apply this tick's share of a spread correction."""
        self._ticks += 1
        if self._left:
            for i, r in enumerate(self._rate):
                x[i] += r
            self._left -= 1

    def pending(self, i: int) -> float:
        """What is still to be applied to state i of a spread correction."""
        return self._rate[i] * self._left

    def update(self, x: list[float], idx: int, y: float, R: float, gate: float) -> bool:
        """Correct x with the measurement y of state ``idx`` (noise variance R); refuse it
        (return False, nothing changed) when its innovation exceeds ``gate`` standard
        deviations."""
        n = self._ticks
        if n:
            if n not in self._cache:
                T = n * self._dt
                self._cache[n] = (self._F(T), self._Q(T))
            F, Q = self._cache[n]
            self.P = F @ self.P @ F.T + Q
            self._ticks = 0
        P = self.P
        r = y - x[idx] - self.pending(idx)
        S = P[idx, idx] + R
        if r * r > gate * gate * S:
            return False
        K = P[:, idx] / S
        self.P = P - np.outer(K, P[idx, :])
        if self._spread == 1:
            for i in range(len(x)):
                x[i] += K[i] * r
            return True
        left = self._left
        self._rate = [(self._rate[i] * left + K[i] * r) / self._spread for i in range(len(x))]
        self._left = self._spread
        return True


class NavigationFilter:
    """Sensor frames in, the state estimate the laws read out (a :class:`Measurement`).

    spec: the sensor class the filter is designed for (its noise_scale is ignored: the
    filter knows the class, not the flight's draw); event: called with (text, level) when
    a sensor is refused or declared failed.
    """

    def __init__(self, spec: SensorSpec, dt_s: float,
                 event: Callable[[str, str], None] | None = None,
                 gate_sigma: float = 5.0, reset_after_s: float = 1.0,
                 pitot_frozen_s: float = 1.0, wind_accel_psd: float = 0.01,
                 wind_jerk_psd: float = 1.0,
                 tilt_bias_rw_mps3: float = 0.01, smooth: bool = True) -> None:
        nominal = spec.scaled(1.0)
        self.spec = nominal
        self.dt_s = dt_s
        self._event = event or (lambda _t, _l: None)
        self._gate = gate_sigma
        self._reset_ticks = max(1, round(reset_after_s / dt_s))
        self._frozen_ticks = max(1, round(pitot_frozen_s / dt_s))
        self._lag = max(0, round(nominal.gps_latency_s / dt_s))
        self._hist: deque[float] = deque(maxlen=self._lag + 1)
        sa2 = nominal.accel_sigma_mps2 ** 2 * dt_s  # accelerometer white-noise PSD
        # the vertical-acceleration bias walks with the accelerometer's bias and with the
        # AHRS's slowly varying tilt error (tilt × specific force)
        sb2 = nominal.accel_bias_rw_mps3 ** 2 + tilt_bias_rw_mps3 ** 2

        def f3(T: float) -> np.ndarray:
            return np.array([[1.0, T, -0.5 * T * T], [0.0, 1.0, -T], [0.0, 0.0, 1.0]])

        def q3(T: float) -> np.ndarray:
            # ∫₀ᵀ F(s) diag(0, sa2, sb2) F(s)ᵀ ds: the bias walk reaches h through ḣ too
            # (its T⁵/20 and T⁴/8 terms: 0.05 % of Q_hh at 50 Hz, 55 % over a second)
            q_hh = sa2 * T ** 3 / 3 + sb2 * T ** 5 / 20
            q_hv = sa2 * T ** 2 / 2 + sb2 * T ** 4 / 8
            return np.array([[q_hh, q_hv, -sb2 * T ** 3 / 6],
                             [q_hv, sa2 * T + sb2 * T ** 3 / 3, -sb2 * T ** 2 / 2],
                             [-sb2 * T ** 3 / 6, -sb2 * T ** 2 / 2, sb2 * T]])

        # The IMU does not see a gust: the airspeed's rate differs from the inertial one by
        # the wind's acceleration, carried by the bias state b_x as a random walk with the
        # PSD of the wind's jerk (the paper's 3·sin(t) wind has |w⃛| up to 3 m/s³)
        qa, qb = sa2 + wind_accel_psd, wind_jerk_psd + sb2

        def f2(T: float) -> np.ndarray:
            return np.array([[1.0, -T], [0.0, 1.0]])

        def q2(T: float) -> np.ndarray:
            return np.array([[qa * T + qb * T ** 3 / 3, -qb * T ** 2 / 2],
                             [-qb * T ** 2 / 2, qb * T]])

        #: control ticks between two baro / pitot samples
        self._baro_ticks = period_ticks(nominal.baro_rate_hz, dt_s)
        self._pitot_ticks = period_ticks(nominal.pitot_rate_hz, dt_s)
        self._kh = _Kalman([4.0, 9.0, 0.05], f3, q3, dt_s, self._baro_ticks if smooth else 1)
        self._kv = _Kalman([4.0, 0.05], f2, q2, dt_s, self._pitot_ticks if smooth else 1)
        self._qv_nopitot = sa2 + 0.05  # V walks more slowly once only GPS corrects it
        self._r_baro = (max(nominal.baro_sigma_pa, 0.5) / (1.2682 * G_MPS2)) ** 2 \
            + nominal.baro_quantum_pa ** 2 / 12.0 / (1.2682 * G_MPS2) ** 2
        self._r_gps_v = max(nominal.gps_vel_sigma_mps, 0.01) ** 2
        self._started = False
        self.x_h = [0.0, 0.0, 0.0]  # h, ḣ, vertical-acceleration bias
        self.x_v = [0.0, 0.0]  # V, along-track acceleration bias
        self.gamma = self.alpha = 0.0
        self._refused = 0
        self._pitot_last = math.nan
        self._pitot_same = 0
        self._gs_at_freeze = math.nan
        self.pitot_failed = False
        self._wind_along = 0.0  # airspeed − ground speed along the track (m/s), slow average

    @property
    def h(self) -> float:
        """Estimated altitude (m)."""
        return self.x_h[0]

    @property
    def hdot(self) -> float:
        """Estimated climb rate (m/s)."""
        return self.x_h[1]

    @property
    def v(self) -> float:
        """Estimated true airspeed (m/s)."""
        return self.x_v[0]

    @property
    def h_sigma_m(self) -> float:
        """The filter's own 1σ of its altitude estimate (m), as of its last baro update."""
        return math.sqrt(float(self._kh.P[0, 0]))

    @property
    def hdot_sigma_mps(self) -> float:
        """The filter's own 1σ of its climb-rate estimate (m/s)."""
        return math.sqrt(float(self._kh.P[1, 1]))

    @property
    def v_sigma_mps(self) -> float:
        """The filter's own 1σ of its airspeed estimate (m/s), as of its last pitot update."""
        return math.sqrt(float(self._kv.P[0, 0]))

    def _start(self, fr: SensorFrame) -> None:
        """Height and airspeed from the first samples, the climb rate from the GPS (its
        uncertainty then the GPS's, not the 3 m/s of not knowing it)."""
        self.x_h = [fr.baro_h_m, -fr.gps_vd_mps if fr.gps_valid else 0.0, 0.0]
        self.x_v = [fr.pitot_v_mps, 0.0]
        if fr.gps_valid:
            self._kh.P[1, 1] = self._r_gps_v
        self._started = True

    def update(self, fr: SensorFrame) -> Measurement:
        """Advance the filters to the frame's time and return the estimate there."""
        if not self._started:
            self._start(fr)
        dt = self.dt_s
        xh, xv = self.x_h, self.x_v
        phi, th = fr.ahrs_phi_rad, fr.ahrs_theta_rad
        fx, fy, fz = fr.acc_x_mps2, fr.acc_y_mps2, fr.acc_z_mps2
        acc = -(down_specific_force(phi, th, fx, fy, fz) + G_MPS2) - xh[2]
        # -- height: predict, then correct
        xh[0] += dt * xh[1] + 0.5 * dt * dt * acc
        xh[1] += dt * acc
        self._hist.append(xh[1])
        self._kh.tick(xh)
        self._kv.tick(xv)
        if fr.baro_fresh and math.isfinite(fr.baro_h_m):
            r = fr.baro_h_m - xh[0]
            if self._kh.update(xh, 0, fr.baro_h_m, self._r_baro, self._gate):
                self._refused = 0
            else:
                self._refused += self._baro_ticks
                if self._refused >= self._reset_ticks:
                    self._event(f"baro refused for {self._refused * dt:.1f} s (innovation "
                                f"{r:+.1f} m): height reset to the baro", "warn")
                    xh[0] = fr.baro_h_m
                    self._kh.P[0, 0] += r * r
                    self._refused = 0
        if fr.gps_fresh and fr.gps_valid:
            # the fix is gps_latency_s old: compared with the climb rate estimated then
            self._kh.update(xh, 1, -fr.gps_vd_mps - self._hist[0] + xh[1], self._r_gps_v,
                            self._gate)
        # -- airspeed: predict with the specific force along the air-relative velocity
        v = max(xv[0], 1.0)
        gam = math.asin(max(-1.0, min(1.0, xh[1] / v)))
        alpha = th - gam if abs(phi) < 1.2 else self.alpha
        f_w = air_path_specific_force(alpha, 0.0, fx, fy, fz)  # (β̂ = 0)
        xv[0] += dt * (f_w - G_MPS2 * math.sin(gam) - xv[1])
        if fr.pitot_fresh:
            self._check_pitot(fr)
            if not self.pitot_failed and math.isfinite(fr.pitot_v_mps):
                # the pitot's noise in V grows as the speed falls: σ_V = σ_p / (ρ V)
                sv = max(self.spec.pitot_sigma_pa, 0.05) / (fr.rho_kgm3 * v)
                self._kv.update(xv, 0, fr.pitot_v_mps, sv * sv, 1e9)
        if fr.gps_fresh and fr.gps_valid:
            gs = math.hypot(fr.gps_vn_mps, fr.gps_ve_mps)
            if self.pitot_failed:
                self._kv.update(xv, 0, gs + self._wind_along, self._r_gps_v + 1.0, 1e9)
            else:
                self._wind_along += 0.02 * ((xv[0] - gs) - self._wind_along)
        v = max(xv[0], 1.0)
        self.gamma = math.asin(max(-1.0, min(1.0, xh[1] / v)))
        self.alpha = th - self.gamma if abs(phi) < 1.2 else self.alpha
        ok = fr.gps_valid
        nan = math.nan
        return Measurement(
            fr.t_s, xh[0], xv[0], self.gamma, self.alpha, fr.gyro_q_radps, fr.throttle_pos,
            fr.throttle_rate_ps, th, phi, fr.ahrs_psi_rad, fr.gyro_p_radps, fr.gyro_r_radps,
            0.0, fr.rho_kgm3,
            fr.gps_lat_rad if ok else nan, fr.gps_lon_rad if ok else nan,
            fr.gps_vn_mps if ok else nan, fr.gps_ve_mps if ok else nan,
            -xh[1], acc, f_w - G_MPS2 * math.sin(self.gamma) - xv[1],
        )

    def _check_pitot(self, fr: SensorFrame) -> None:
        """Declare the pitot failed when its reading has stood still (within a fraction of
        its noise) for pitot_frozen_s while the GPS ground speed moved by more than
        ``_FROZEN_GS_MPS``: a blocked pitot reads a constant, a live one follows the speed."""
        moved = abs(fr.pitot_v_mps - self._pitot_last) > _STILL_MPS
        gs = math.hypot(fr.gps_vn_mps, fr.gps_ve_mps) if fr.gps_valid else math.nan
        if moved or not math.isfinite(self._pitot_last):
            self._pitot_same = 0
            self._gs_at_freeze = gs
            self._pitot_last = fr.pitot_v_mps
            if self.pitot_failed:
                self.pitot_failed = False
                self._event("pitot reading moving again: airspeed from the pitot", "info")
            return
        self._pitot_same += self._pitot_ticks
        if (not self.pitot_failed and self._pitot_same >= self._frozen_ticks
                and abs(gs - self._gs_at_freeze) > _FROZEN_GS_MPS):
            self.pitot_failed = True
            self._event(f"pitot reading stuck at {fr.pitot_v_mps:.1f} m/s for "
                        f"{self._pitot_same * self.dt_s:.1f} s while the ground speed moved "
                        f"{gs - self._gs_at_freeze:+.1f} m/s: declared failed, airspeed from "
                        "IMU + GPS ground speed + the last wind estimate", "warn")


#: A pitot sample closer than this to the last one has not moved (its noise is ~0.07 m/s).
_STILL_MPS = 0.005
#: Ground-speed change (m/s) that a stuck pitot reading must have missed to be declared failed.
_FROZEN_GS_MPS = 1.0
