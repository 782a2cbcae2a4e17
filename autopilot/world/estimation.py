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
the baro (there is no other height reference).  A frozen pitot (its dynamic pressure ½ρV²
unchanged for ``pitot_frozen_s`` while the ground speed changed by more than 1 m/s: a
blocked tube's airspeed still moves with the density as the wing climbs, its dynamic
pressure does not) is declared failed, and V̂ then follows the IMU, corrected by a synthetic
airspeed: the GPS velocity less the wind vector estimated while the pitot worked (held
since; ArduPlane's airspeed estimate with ``ARSPD_USE`` 0).  A gust is invisible to it: in
the paper's 3·sin(t) headwind its error is about that gust's RMS, 2.1 m/s.  A pitot sample
more than PITOT_GATE_MPS from that synthetic airspeed is not fused, and PITOT_OFF_S of them
declare the pitot failed too (a reading stuck far from the truth; ArduPlane's
``ARSPD_WIND_MAX`` check).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import astuple

import numpy as np

from autopilot.core.frames import G_MPS2
from autopilot.core.messages import Measurement
from autopilot.tick.estimator import (
    DR_SIGMA_RATE_MPS,
    E_ALPHA,
    E_BARO_T,
    E_DR_ON,
    E_DR_SIGMA,
    E_DT,
    E_EV_DR_S,
    E_EV_GS,
    E_EV_JUMP,
    E_EV_PITOT,
    E_EV_R,
    E_EV_REFUSED,
    E_EV_SYN,
    E_FROZEN,
    E_GAMMA,
    E_GATE,
    E_GS_FREEZE,
    E_HIST,
    E_PH,
    E_PITOT_FAILED,
    E_PITOT_LAST,
    E_PITOT_SAME,
    E_PITOT_SIG,
    E_PITOT_T,
    E_PV,
    E_QA,
    E_QB,
    E_R_BARO,
    E_R_GPS,
    E_RESET,
    E_SA2,
    E_SB2,
    E_SPREAD_H,
    E_SPREAD_V,
    E_WIND,
    E_WIND_NE,
    E_XH,
    E_XV,
    EV_BARO_RESET,
    EV_GPS_BACK,
    EV_GPS_LOST,
    EV_PITOT_BACK,
    EV_PITOT_FAILED,
    PITOT_GATE_MPS,
    PITOT_OFF_S,
    airspeed_model,
    estimator_tick,
    height_model,
)
from autopilot.tick.plant_terms import M_SIZE
from autopilot.world.sensors.presets import SensorSpec
from autopilot.world.sensors.suite import SensorFrame, period_ticks


class NavigationFilter:
    """Sensor frames in, the state estimate the laws read out (a :class:`Measurement`).

    spec: the sensor class the filter is designed for (its noise_scale is ignored: the
    filter knows the class, not the flight's draw); event: called with (text, level) when
    a sensor is refused or declared failed.  The arithmetic is
    :func:`autopilot.tick.estimator.estimator_tick` on this object's state vector
    (:attr:`vec`), which a burst advances in place.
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
        lag = max(0, round(nominal.gps_latency_s / dt_s))
        sa2 = nominal.accel_sigma_mps2 ** 2 * dt_s  # accelerometer white-noise PSD
        # the vertical-acceleration bias walks with the accelerometer's bias and with the
        # AHRS's slowly varying tilt error (tilt × specific force)
        sb2 = nominal.accel_bias_rw_mps3 ** 2 + tilt_bias_rw_mps3 ** 2
        # The IMU does not see a gust: the airspeed's rate differs from the inertial one by
        # the wind's acceleration, carried by the bias state b_x as a random walk with the
        # PSD of the wind's jerk (the paper's 3·sin(t) wind has |w⃛| up to 3 m/s³)
        qa, qb = sa2 + wind_accel_psd, wind_jerk_psd + sb2
        baro_ticks = period_ticks(nominal.baro_rate_hz, dt_s)
        pitot_ticks = period_ticks(nominal.pitot_rate_hz, dt_s)
        #: The filters' constants and state (autopilot.tick.estimator.EST), then the climb
        #: rate's history over the GPS latency.
        e = self.vec = np.zeros(E_HIST + lag + 1)
        e[E_DT], e[E_GATE] = dt_s, gate_sigma
        e[E_RESET] = max(1, round(reset_after_s / dt_s))
        e[E_FROZEN] = max(1, round(pitot_frozen_s / dt_s))
        e[E_BARO_T], e[E_PITOT_T] = baro_ticks, pitot_ticks
        e[E_R_BARO] = (max(nominal.baro_sigma_pa, 0.5) / (1.2682 * G_MPS2)) ** 2 \
            + nominal.baro_quantum_pa ** 2 / 12.0 / (1.2682 * G_MPS2) ** 2
        e[E_R_GPS] = max(nominal.gps_vel_sigma_mps, 0.01) ** 2
        e[E_SA2], e[E_SB2], e[E_QA], e[E_QB] = sa2, sb2, qa, qb
        e[E_PITOT_SIG] = nominal.pitot_sigma_pa
        e[E_SPREAD_H] = max(1, baro_ticks if smooth else 1)
        e[E_SPREAD_V] = max(1, pitot_ticks if smooth else 1)
        e[E_PH:E_PH + 9] = np.diag([4.0, 9.0, 0.05]).ravel()
        e[E_PV:E_PV + 4] = np.diag([4.0, 0.05]).ravel()
        e[E_PITOT_LAST] = e[E_GS_FREEZE] = math.nan
        #: The last estimate (M_FIELDS): what the laws fly on.
        self.out_vec = np.zeros(M_SIZE)
        #: The GPS position's stationary error, per axis (m): its Gauss–Markov drift's σ,
        #: the driving noise per 1-s sample over √(1 − e^(−2/τ)).
        self.gps_sigma_m = nominal.gps_sigma_ne_m / math.sqrt(
            -math.expm1(-2.0 / nominal.gps_gm_tau_s))

    # -- what the flight, its rows and the tests read ------------------------------------
    @property
    def h(self) -> float:
        """Estimated altitude (m)."""
        return float(self.vec[E_XH])

    @property
    def hdot(self) -> float:
        """Estimated climb rate (m/s)."""
        return float(self.vec[E_XH + 1])

    @property
    def v(self) -> float:
        """Estimated true airspeed (m/s)."""
        return float(self.vec[E_XV])

    @property
    def x_h(self) -> list[float]:
        """The height filter's state: h (m), ḣ (m/s), the vertical-acceleration bias (m/s²)."""
        return self.vec[E_XH:E_XH + 3].tolist()

    @property
    def x_v(self) -> list[float]:
        """The airspeed filter's state: V (m/s), the along-track acceleration bias (m/s²)."""
        return self.vec[E_XV:E_XV + 2].tolist()

    @property
    def gamma(self) -> float:
        """Estimated flight-path angle γ̂ (rad)."""
        return float(self.vec[E_GAMMA])

    @property
    def alpha(self) -> float:
        """Estimated angle of attack α̂ (rad)."""
        return float(self.vec[E_ALPHA])

    @property
    def dead_reckoning(self) -> bool:
        """The position is dead-reckoned (no GPS fix since the last one)."""
        return bool(self.vec[E_DR_ON] != 0.0)

    @property
    def position_sigma_m(self) -> float:
        """The position's uncertainty (m): 0 on the GPS, growing while dead-reckoned."""
        return float(self.vec[E_DR_SIGMA])

    @property
    def horizontal_accuracy_m(self) -> float:
        """The position's 1-σ uncertainty per horizontal axis (m): the GPS's and, while
        dead-reckoned, the reckoning's."""
        return math.hypot(self.gps_sigma_m, self.position_sigma_m)

    @property
    def wind_along_mps(self) -> float:
        """The headwind along the track it estimates (m/s, airspeed − ground speed)."""
        return float(self.vec[E_WIND])

    @property
    def pitot_failed(self) -> bool:
        """The pitot has been declared failed (airspeed from IMU + GPS + wind)."""
        return bool(self.vec[E_PITOT_FAILED] != 0.0)

    @property
    def r_baro(self) -> float:
        """The baro's noise variance the height filter assumes (m²)."""
        return float(self.vec[E_R_BARO])

    @property
    def h_sigma_m(self) -> float:
        """The filter's own 1σ of its altitude estimate (m), as of its last baro update."""
        return math.sqrt(float(self.vec[E_PH]))

    @property
    def hdot_sigma_mps(self) -> float:
        """The filter's own 1σ of its climb-rate estimate (m/s)."""
        return math.sqrt(float(self.vec[E_PH + 4]))

    @property
    def v_sigma_mps(self) -> float:
        """The filter's own 1σ of its airspeed estimate (m/s), as of its last pitot update."""
        return math.sqrt(float(self.vec[E_PV]))

    def height_model(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """F and Q of the height filter's model over t_s (s)."""
        f, q = np.zeros((3, 3)), np.zeros((3, 3))
        height_model(t_s, float(self.vec[E_SA2]), float(self.vec[E_SB2]), f, q)
        return f, q

    def airspeed_model(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """F and Q of the airspeed filter's model over t_s (s)."""
        f, q = np.zeros((2, 2)), np.zeros((2, 2))
        airspeed_model(t_s, float(self.vec[E_QA]), float(self.vec[E_QB]), f, q)
        return f, q

    # -- one tick ------------------------------------------------------------------------
    def tick(self, fr: np.ndarray) -> np.ndarray:
        """Advance the filters to the readings vector ``fr`` (autopilot.tick.sensors.FRAME);
        the estimate there as a measurement vector (M_FIELDS), its events announced."""
        events = estimator_tick(self.vec, fr, self.out_vec)
        if events:
            self.announce(events)
        return self.out_vec

    def update(self, fr: SensorFrame) -> Measurement:
        """Advance the filters to the frame's time and return the estimate there."""
        return Measurement(*self.tick(np.array(astuple(fr), dtype=float)).tolist())

    def announce(self, events: int) -> None:
        """What a tick found (autopilot.tick.estimator.EV_* flags), in words."""
        e = self.vec
        if events & EV_BARO_RESET:
            self._event(f"baro refused for {e[E_EV_REFUSED] * self.dt_s:.1f} s (innovation "
                        f"{e[E_EV_R]:+.1f} m): height reset to the baro", "warn")
        if events & EV_PITOT_BACK:
            self._event("pitot reading moving again: airspeed from the pitot", "info")
        if events & EV_GPS_BACK:
            self._event(f"GPS back after {e[E_EV_DR_S]:.1f} s of dead reckoning: the position "
                        f"moved {e[E_EV_JUMP]:.0f} m (its uncertainty "
                        f"{e[E_EV_DR_S] * DR_SIGMA_RATE_MPS:.0f} m)", "info")
        if events & EV_GPS_LOST:
            self._event(f"no GPS fix: dead reckoning on the airspeed, the heading and the "
                        f"wind estimate ({e[E_WIND_NE]:+.1f} m/s N, {e[E_WIND_NE + 1]:+.1f} m/s "
                        f"E), its uncertainty growing {DR_SIGMA_RATE_MPS:g} m/s", "warn")
        if events & EV_PITOT_FAILED and math.isnan(e[E_EV_GS]):
            self._event(f"pitot reading {e[E_EV_PITOT]:.1f} m/s disagrees with the GPS "
                        f"velocity less the wind ({e[E_EV_SYN]:.1f} m/s) by more than "
                        f"{PITOT_GATE_MPS:g} m/s for {PITOT_OFF_S:g} s: declared failed, "
                        "airspeed from IMU + GPS velocity less the wind", "warn")
        elif events & EV_PITOT_FAILED:
            self._event(f"pitot reading stuck at {e[E_EV_PITOT]:.1f} m/s for "
                        f"{e[E_PITOT_SAME] * self.dt_s:.1f} s while the ground speed moved "
                        f"{e[E_EV_GS]:+.1f} m/s: declared failed, airspeed from "
                        "IMU + GPS ground speed + the last wind estimate", "warn")
