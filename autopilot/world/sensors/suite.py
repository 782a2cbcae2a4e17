"""A realistic sensor suite: IMU, barometer, pitot-static airspeed, GPS and an AHRS output,
each with its rate, noise, bias, lag and latency
(:class:`~autopilot.world.sensors.presets.SensorSpec`).

Pure numpy, seeded: the same seed gives the same readings bit for bit.  Each sensor
samples the true state at its own rate and holds its reading between samples; a
``*_fresh`` flag marks the tick a new sample arrives, so an estimator knows when to
correct.  Timed sensor faults (a mission's ``[[sensor_fault]]``) act here: a GPS
dropout, a baro bias step, a pitot blockage, a stuck gyro.

Why not JSBSim's FCS ``<sensor>`` component: it models noise, lag, drift, bias,
quantisation and delay per property well, but (i) its seeds are JSBSim's one global
``simulation/randomseed``, shared with the turbulence model, so the sensor draws would
change whenever turbulence is switched on or off; (ii) a GPS with a Gauss–Markov error,
sample-and-hold at 5 Hz and a latency, a pitot built from differential pressure, and
timed faults would each need several chained components and properties written every
tick; (iii) the control code's tests could not exercise the sensors without JSBSim.
JSBSim's specific-force outputs (``accelerations/a-pilot-*``) *are* used: they are what
an accelerometer at the pilot point measures (checked against total force / mass in
``tests/test_sensors.py``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from autopilot.core.frames import EARTH_R_M, G_MPS2
from autopilot.core.messages import Measurement
from autopilot.world.sensors.presets import SensorSpec

P0_PA = 101325.0  # the baro's reference pressure (the altitude it reads is relative to it)
_BLOCK = 4096  # ticks of per-tick noise drawn at once


@dataclass(slots=True)
class SensorFrame:
    """What the sensors give the autopilot at one tick (SI, body axes x fwd, y right, z down).

    Readings hold their last sample between samples; ``*_fresh`` is True on the tick
    a new sample arrives.  GPS readings are valid ``gps_latency_s`` before they arrive
    (``gps_time_s``); ``gps_valid`` is False during a dropout and before the first fix.
    ``throttle_pos``/``throttle_rate_ps`` are the ESC's feedback (taken as exact) and
    ``rho_kgm3`` the air data computer's density (static pressure and temperature).
    """

    t_s: float
    gyro_p_radps: float
    gyro_q_radps: float
    gyro_r_radps: float
    acc_x_mps2: float  # specific force (what an accelerometer reads; level flight: z ≈ −g)
    acc_y_mps2: float
    acc_z_mps2: float
    baro_h_m: float
    baro_fresh: bool
    pitot_v_mps: float
    pitot_fresh: bool
    gps_valid: bool
    gps_fresh: bool
    gps_time_s: float
    gps_lat_rad: float
    gps_lon_rad: float
    gps_alt_m: float
    gps_vn_mps: float
    gps_ve_mps: float
    gps_vd_mps: float
    ahrs_phi_rad: float
    ahrs_theta_rad: float
    ahrs_psi_rad: float
    throttle_pos: float
    throttle_rate_ps: float
    rho_kgm3: float


@dataclass(frozen=True, slots=True)
class SensorFault:
    """A timed sensor fault: kind 'gps_dropout' (for ``duration_s``), 'baro_step' (the
    reading jumps by ``value`` m), 'pitot_blocked' (the reading freezes), 'gyro_stuck'
    (``axis`` p|q|r freezes)."""

    kind: str
    at_s: float
    duration_s: float = math.inf
    value: float = 0.0
    axis: str = "q"

    def label(self) -> str:
        """The fault in words, for events and reports."""
        lasting = f" for {self.duration_s:g} s" if math.isfinite(self.duration_s) else ""
        if self.kind == "gps_dropout":
            return f"GPS dropout{lasting}"
        if self.kind == "baro_step":
            return f"baro bias step {self.value:+g} m{lasting}"
        if self.kind == "pitot_blocked":
            return f"pitot blocked{lasting}"
        return f"gyro {self.axis} stuck{lasting}"


FAULT_KINDS = ("gps_dropout", "baro_step", "pitot_blocked", "gyro_stuck")


def period_ticks(rate_hz: float, dt_s: float) -> int:
    """Control ticks between two samples of a sensor at ``rate_hz`` (≥ 1)."""
    return max(1, round(1.0 / (rate_hz * dt_s)))


class SensorSuite:
    """The sensors of :class:`SensorSpec` reading the truth, tick by tick.

    ``read(state, specific_force)`` is called once per control tick with the true state
    and the true specific force (body axes, m/s²) at that tick, t increasing by dt_s.
    """

    def __init__(self, spec: SensorSpec, dt_s: float, seed: int,
                 faults: tuple[SensorFault, ...] = ()) -> None:
        self.spec = spec.validate()
        self.dt_s = dt_s
        self.faults = faults
        self._rng = np.random.default_rng([seed, 0x5E45])
        s = spec.noise_scale
        self._s = s
        self._k = 0
        self._baro_n = period_ticks(spec.baro_rate_hz, dt_s)
        self._pitot_n = period_ticks(spec.pitot_rate_hz, dt_s)
        self._gps_n = period_ticks(spec.gps_rate_hz, dt_s)
        self._gps_lag_ticks = round(spec.gps_latency_s / dt_s)
        a = math.exp(-dt_s / spec.ahrs_gm_tau_s)
        self._ahrs_a = a
        sq = math.sqrt(dt_s)
        # per-tick draws, scaled: gyro white 3, gyro-bias walk 3, accel white 3, accel-bias
        # walk 3, AHRS white 3, AHRS Gauss-Markov drive 3, baro-bias walk 1
        self._sig = np.array(
            [spec.gyro_sigma_radps] * 3 + [spec.gyro_bias_rw_radps2 * sq] * 3
            + [spec.accel_sigma_mps2] * 3 + [spec.accel_bias_rw_mps3 * sq] * 3
            + [spec.ahrs_sigma_rad] * 3
            + [spec.ahrs_gm_sigma_rad * math.sqrt(1.0 - a * a)] * 3
            + [spec.baro_bias_rw_pa_sqrt_s * sq], dtype=float) * s
        self._noise = np.empty((0, self._sig.size))
        self._row = 0
        # state of the slow errors
        self._gyro_b = [0.0, 0.0, 0.0]
        self._acc_b = [0.0, 0.0, 0.0]
        # the AHRS error starts from its stationary distribution
        self._ahrs_e = list(self._rng.standard_normal(3) * spec.ahrs_gm_sigma_rad * s)
        self._baro_b_pa = 0.0
        self._baro_step_pa = 0.0
        self._pitot_lag_q = math.nan  # lagged dynamic pressure
        self._pitot_frozen: float | None = None
        self._gyro_frozen: dict[str, float] = {}
        tg = 1.0 / spec.gps_rate_hz
        ag = math.exp(-tg / spec.gps_gm_tau_s)
        a1 = math.exp(-1.0 / spec.gps_gm_tau_s)
        # [BM]'s driving noise is per 1-s sample; keep the process (its stationary σ) at the
        # GPS rate: σ_drive(T) = σ_drive(1 s) · √((1 − a_T²)/(1 − a_1²))
        r = math.sqrt((1.0 - ag * ag) / (1.0 - a1 * a1))
        self._gps_a = ag
        self._gps_drive = np.array([spec.gps_sigma_ne_m, spec.gps_sigma_ne_m,
                                    spec.gps_sigma_d_m]) * r * s
        stat = np.array([spec.gps_sigma_ne_m, spec.gps_sigma_ne_m, spec.gps_sigma_d_m]) \
            / math.sqrt(1.0 - a1 * a1) * s
        self._gps_e = self._rng.standard_normal(3) * stat
        self._gps_queue: deque[tuple[int, tuple[float, ...]]] = deque()
        self._last: SensorFrame | None = None
        self._baro_h = math.nan
        self._pitot_v = math.nan
        self._gps: tuple[float, ...] | None = None

    # -- faults --------------------------------------------------------------------------
    def _fault_active(self, kind: str, t: float) -> SensorFault | None:
        for f in self.faults:
            if f.kind == kind and f.at_s <= t < f.at_s + f.duration_s:
                return f
        return None

    # -- one tick ------------------------------------------------------------------------
    def read(self, m: Measurement, f_body: tuple[float, float, float]) -> SensorFrame:
        """The readings at ``m.t_s`` from the true state and specific force there."""
        spec, k, t = self.spec, self._k, m.t_s
        if self._row >= self._noise.shape[0]:
            self._noise = self._rng.standard_normal((_BLOCK, self._sig.size)) * self._sig
            self._row = 0
        n = self._noise[self._row].tolist()
        self._row += 1
        gb, ab, ae, a = self._gyro_b, self._acc_b, self._ahrs_e, self._ahrs_a
        for i in range(3):
            gb[i] += n[3 + i]
            ab[i] += n[9 + i]
            ae[i] = a * ae[i] + n[15 + i]
        gyro = [m.p_radps + gb[0] + n[0], m.q_radps + gb[1] + n[1], m.r_radps + gb[2] + n[2]]
        stuck = self._fault_active("gyro_stuck", t)
        if stuck is not None:
            i = "pqr".index(stuck.axis)
            gyro[i] = self._gyro_frozen.setdefault(stuck.axis, gyro[i])
        acc = (f_body[0] + ab[0] + n[6], f_body[1] + ab[1] + n[7], f_body[2] + ab[2] + n[8])
        rho, grav = m.rho_kgm3, G_MPS2
        # barometer: static pressure (linear in h, as [BM] 7.2.1), drifting, quantised
        baro_fresh = k % self._baro_n == 0
        self._baro_b_pa += n[18]
        if baro_fresh:
            f = self._fault_active("baro_step", t)
            step_pa = -f.value * rho * grav if f is not None else 0.0
            p = (P0_PA - rho * grav * m.h_m + self._baro_b_pa + step_pa
                 + spec.baro_sigma_pa * self._s * self._rng.standard_normal())
            q = spec.baro_quantum_pa
            if q > 0.0:
                p = round(p / q) * q
            self._baro_h = (P0_PA - p) / (rho * grav)
        # pitot: differential pressure through a first-order tubing lag
        qbar = 0.5 * rho * m.v_mps * m.v_mps
        lag = self._pitot_lag_q
        if math.isnan(lag):
            lag = qbar
        elif spec.pitot_lag_s > 0.0:
            lag += (qbar - lag) * min(1.0, self.dt_s / spec.pitot_lag_s)
        else:
            lag = qbar
        self._pitot_lag_q = lag
        pitot_fresh = k % self._pitot_n == 0
        if pitot_fresh:
            if self._fault_active("pitot_blocked", t) is not None:
                if self._pitot_frozen is None:
                    self._pitot_frozen = lag
                dp = self._pitot_frozen
            else:
                self._pitot_frozen = None
                dp = lag + spec.pitot_bias_pa + spec.pitot_sigma_pa * self._s \
                    * self._rng.standard_normal()
            self._pitot_v = math.sqrt(2.0 * max(dp, 0.0) / rho)
        # GPS: sampled at its rate, delivered after its latency, Gauss-Markov position error
        if k % self._gps_n == 0:
            self._gps_e = self._gps_a * self._gps_e + self._gps_drive \
                * self._rng.standard_normal(3)
            vel = self._rng.standard_normal(3) * spec.gps_vel_sigma_mps * self._s
            en, ee, ed = self._gps_e
            lat = m.lat_rad + en / EARTH_R_M
            lon = m.lon_rad + ee / (EARTH_R_M * math.cos(m.lat_rad))
            if self._fault_active("gps_dropout", t) is None:
                self._gps_queue.append((k + self._gps_lag_ticks, (
                    t, lat, lon, m.h_m - ed, m.vn_mps + vel[0], m.ve_mps + vel[1],
                    m.vd_mps + vel[2])))
        gps_fresh = False
        if k == 0 and self._gps_queue:
            # the receiver was tracking before the simulation began: at t = 0 it reports the
            # state then (every later fix arrives gps_latency_s after its time of validity)
            self._gps = self._gps_queue.popleft()[1]
            gps_fresh = True
        while self._gps_queue and self._gps_queue[0][0] <= k:
            self._gps = self._gps_queue.popleft()[1]
            gps_fresh = True
        dropout = self._fault_active("gps_dropout", t) is not None
        g_ = self._gps
        self._k = k + 1
        gt, glat, glon, galt, gvn, gve, gvd = g_ if g_ is not None else (math.nan,) * 7
        return SensorFrame(
            t, gyro[0], gyro[1], gyro[2], acc[0], acc[1], acc[2],
            self._baro_h, baro_fresh, self._pitot_v, pitot_fresh,
            g_ is not None and not dropout, gps_fresh and not dropout,
            gt, glat, glon, galt, gvn, gve, gvd,
            m.phi_rad + ae[0] + n[12], m.theta_rad + ae[1] + n[13],
            m.psi_rad + ae[2] + n[14],
            m.throttle_pos, m.throttle_rate_ps, rho,
        )
