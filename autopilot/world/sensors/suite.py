"""A realistic sensor suite: IMU, barometer, pitot-static airspeed, GPS and an AHRS output,
each with its rate, noise, bias, lag and latency
(:class:`~autopilot.world.sensors.presets.SensorSpec`).

Seeded: the same seed gives the same readings bit for bit.  Each noise source draws from its
own counter-based stream (:mod:`autopilot.tick.rng`), so one sensor's noise does not change
when another sensor, its rate or the flight's other randomness changes.  Each sensor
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
from dataclasses import astuple, dataclass, replace

import numpy as np
from numpy.typing import NDArray

from autopilot.core.messages import Measurement
from autopilot.tick.rng import normal, stream_key
from autopilot.tick.sensors import (
    F_BARO_FRESH,
    F_GPS_FRESH,
    F_GPS_VALID,
    F_PITOT_FRESH,
    FAULT_COLS,
    FRAME,
    K_AHRS_INIT,
    K_GPS_INIT,
    P0_PA,
    Q_ENTRY,
    S_ACC_FROZEN,
    S_AHRS_A,
    S_AHRS_E,
    S_BARO_H,
    S_BARO_N,
    S_BARO_Q,
    S_BARO_SIG,
    S_DT,
    S_GPS_A,
    S_GPS_DRIVE,
    S_GPS_E,
    S_GPS_LAG,
    S_GPS_N,
    S_GPS_VSIG,
    S_GYRO_FROZEN,
    S_KEYS,
    S_LIVE,
    S_PITOT_BIAS,
    S_PITOT_FROZEN,
    S_PITOT_LAG,
    S_PITOT_LQ,
    S_PITOT_N,
    S_PITOT_SIG,
    S_PITOT_V,
    S_SCALE,
    S_TSIG,
    SENS,
    STREAM0,
    STREAMS,
    sensors_tick,
)
from autopilot.world.sensors.presets import SensorSpec

__all__ = ["FAULT_KINDS", "P0_PA", "SensorFault", "SensorFrame", "SensorSuite", "frame_of",
           "period_ticks"]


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
    reading jumps by ``value`` m), 'pitot_blocked' (the reading freezes; with ``value`` > 0
    it reads that differential pressure, Pa), 'gyro_stuck'
    (``axis`` p|q|r freezes), 'accel_stuck' (``axis`` x|y|z freezes), 'gps_glitch' (the
    fixes are off by ``value`` m north and ``east_m`` m east), 'noise_scale' (every noise σ
    and random walk times ``value``, on top of the suite's own noise_scale)."""

    kind: str
    at_s: float
    duration_s: float = math.inf
    value: float = 0.0
    axis: str = "q"
    east_m: float = 0.0

    def active_at(self, t_s: float) -> bool:
        """The fault acts at ``t_s``."""
        return self.at_s <= t_s < self.at_s + self.duration_s

    def label(self) -> str:
        """The fault in words, for events and reports."""
        lasting = f" for {self.duration_s:g} s" if math.isfinite(self.duration_s) else ""
        if self.kind == "gps_dropout":
            return f"GPS dropout{lasting}"
        if self.kind == "baro_step":
            return f"baro bias step {self.value:+g} m{lasting}"
        if self.kind == "pitot_blocked":
            at = f" at {self.value:g} Pa" if self.value > 0.0 else ""
            return f"pitot blocked{at}{lasting}"
        if self.kind == "gps_glitch":
            return f"GPS glitch {self.value:+g} m N, {self.east_m:+g} m E{lasting}"
        if self.kind == "accel_stuck":
            return f"accelerometer {self.axis} stuck{lasting}"
        if self.kind == "noise_scale":
            return f"sensor noise x{self.value:g}{lasting}"
        return f"gyro {self.axis} stuck{lasting}"


FAULT_KINDS = ("gps_dropout", "baro_step", "pitot_blocked", "gyro_stuck", "gps_glitch",
               "accel_stuck", "noise_scale")


def period_ticks(rate_hz: float, dt_s: float) -> int:
    """Control ticks between two samples of a sensor at ``rate_hz`` (≥ 1)."""
    return max(1, round(1.0 / (rate_hz * dt_s)))


class SensorSuite:
    """The sensors of :class:`SensorSpec` reading the truth, tick by tick.

    ``read(state, specific_force)`` is called once per control tick with the true state
    and the true specific force (body axes, m/s²) at that tick, t increasing by dt_s.  The
    arithmetic is :func:`autopilot.tick.sensors.sensors_tick` on this object's vectors
    (:attr:`vec`: its constants, its noise streams' keys and its state), which a burst
    advances in place.  ``seed`` keys the noise streams (:data:`autopilot.tick.sensors.
    STREAMS`): a seed gives the same readings bit for bit, in a burst or tick by tick.
    """

    def __init__(self, spec: SensorSpec, dt_s: float, seed: int,
                 faults: tuple[SensorFault, ...] = ()) -> None:
        self.spec = spec.validate()
        self.dt_s = dt_s
        self.faults = faults
        s = spec.noise_scale
        baro_n = period_ticks(spec.baro_rate_hz, dt_s)
        pitot_n = period_ticks(spec.pitot_rate_hz, dt_s)
        gps_n = period_ticks(spec.gps_rate_hz, dt_s)
        lag_ticks = round(spec.gps_latency_s / dt_s)
        a = math.exp(-dt_s / spec.ahrs_gm_tau_s)
        sq = math.sqrt(dt_s)
        # the per-tick streams' σ (autopilot.tick.sensors.N_TICK_SIG, in STREAMS' order): gyro
        # white, gyro-bias walk, accel white, accel-bias walk, AHRS white, AHRS Gauss-Markov
        # drive, baro-bias walk
        tick_sig = np.array(
            [spec.gyro_sigma_radps, spec.gyro_bias_rw_radps2 * sq, spec.accel_sigma_mps2,
             spec.accel_bias_rw_mps3 * sq, spec.ahrs_sigma_rad,
             spec.ahrs_gm_sigma_rad * math.sqrt(1.0 - a * a),
             spec.baro_bias_rw_pa_sqrt_s * sq], dtype=float) * s
        tg = 1.0 / spec.gps_rate_hz
        ag = math.exp(-tg / spec.gps_gm_tau_s)
        a1 = math.exp(-1.0 / spec.gps_gm_tau_s)
        # [BM]'s driving noise is per 1-s sample; keep the process (its stationary σ) at the
        # GPS rate: σ_drive(T) = σ_drive(1 s) · √((1 − a_T²)/(1 − a_1²))
        r = math.sqrt((1.0 - ag * ag) / (1.0 - a1 * a1))
        drive = np.array([spec.gps_sigma_ne_m, spec.gps_sigma_ne_m, spec.gps_sigma_d_m]) * r * s
        # the fixes in flight: one per GPS sample within the latency, and one being delivered
        cap = lag_ticks // gps_n + 2
        #: The suite's constants and state (autopilot.tick.sensors.SENS, then the ring of
        #: pending fixes).
        v = self.vec = np.zeros(SENS.size + cap * Q_ENTRY)
        v[S_DT], v[S_BARO_N], v[S_PITOT_N], v[S_GPS_N], v[S_GPS_LAG] = (
            dt_s, baro_n, pitot_n, gps_n, lag_ticks)
        v[S_AHRS_A], v[S_GPS_A], v[S_GPS_DRIVE:S_GPS_DRIVE + 3] = a, ag, drive
        v[S_BARO_SIG], v[S_BARO_Q] = spec.baro_sigma_pa * s, spec.baro_quantum_pa
        v[S_PITOT_LAG], v[S_PITOT_BIAS] = spec.pitot_lag_s, spec.pitot_bias_pa
        v[S_PITOT_SIG], v[S_GPS_VSIG], v[S_SCALE] = (spec.pitot_sigma_pa * s,
                                                     spec.gps_vel_sigma_mps, s)
        v[S_TSIG:S_TSIG + len(tick_sig)] = tick_sig
        v[S_KEYS:S_KEYS + len(STREAMS)] = [stream_key(seed, STREAM0 + i)
                                           for i in range(len(STREAMS))]
        ahrs0 = np.array([normal(v[S_KEYS + K_AHRS_INIT], i) for i in range(3)])
        gps0 = np.array([normal(v[S_KEYS + K_GPS_INIT], i) for i in range(3)])
        # the AHRS error and the GPS error start from their stationary distributions
        v[S_AHRS_E:S_AHRS_E + 3] = ahrs0 * spec.ahrs_gm_sigma_rad * s
        stat = np.array([spec.gps_sigma_ne_m, spec.gps_sigma_ne_m, spec.gps_sigma_d_m]) \
            / math.sqrt(1.0 - a1 * a1) * s
        v[S_GPS_E:S_GPS_E + 3] = gps0 * stat
        v[S_BARO_H] = v[S_PITOT_LQ] = v[S_PITOT_FROZEN] = v[S_PITOT_V] = math.nan
        v[S_GYRO_FROZEN:S_GYRO_FROZEN + 3] = v[S_ACC_FROZEN:S_ACC_FROZEN + 3] = math.nan
        v[S_LIVE] = 1.0
        #: The timed faults as a table (autopilot.tick.sensors.FAULT_COLS).
        self.fault_table = np.array([_fault_row(f) for f in faults],
                                    dtype=float).reshape(-1, FAULT_COLS)
        #: The last readings (autopilot.tick.sensors.FRAME).
        self.frame_vec = np.zeros(FRAME.size)

    def add_fault(self, fault: SensorFault) -> None:
        """Add ``fault`` to the suite's table (live: from its ``at_s`` on)."""
        self.faults = (*self.faults, fault)
        self.fault_table = np.vstack([self.fault_table, np.array([_fault_row(fault)])])

    def end_faults(self, kind: str, t_s: float) -> int:
        """End every fault of ``kind`` active at ``t_s`` there (in :attr:`faults` and in the
        table, row for row); how many were."""
        faults, n = list(self.faults), 0
        for i, f in enumerate(faults):
            if f.kind == kind and f.active_at(t_s):
                faults[i] = replace(f, duration_s=t_s - f.at_s)
                self.fault_table[i, 2] = faults[i].duration_s
                n += 1
        self.faults = tuple(faults)
        return n

    def acting(self, kind: str, t_s: float) -> SensorFault | None:
        """The latest fault of ``kind`` acting at ``t_s`` (None: none)."""
        acting = [f for f in self.faults if f.kind == kind and f.active_at(t_s)]
        return acting[-1] if acting else None

    def active(self, kind: str, t_s: float) -> bool:
        """A fault of ``kind`` acts at ``t_s``."""
        return self.acting(kind, t_s) is not None

    def tick(self, m_vec: NDArray[np.float64], fx: float, fy: float, fz: float) -> None:
        """The readings at the true state ``m_vec`` (M_FIELDS) and specific force into
        :attr:`frame_vec`."""
        sensors_tick(self.vec, self.fault_table, m_vec, fx, fy, fz, self.frame_vec)

    def frame(self) -> SensorFrame:
        """The last readings as a :class:`SensorFrame`."""
        return frame_of(self.frame_vec)

    def read(self, m: Measurement, f_body: tuple[float, float, float]) -> SensorFrame:
        """The readings at ``m.t_s`` from the true state and specific force there."""
        self.tick(np.array(astuple(m), dtype=float), *f_body)
        return self.frame()


def _fault_row(f: SensorFault) -> list[float]:
    """``f`` as a row of the fault table (autopilot.tick.sensors.FAULT_COLS)."""
    return [float(FAULT_KINDS.index(f.kind)), f.at_s, f.duration_s, f.value,
            f.east_m if f.kind == "gps_glitch" else float(
                ("xyz" if f.kind == "accel_stuck" else "pqr").index(f.axis))]


def frame_of(fr: NDArray[np.float64]) -> SensorFrame:
    """A :class:`SensorFrame` of the readings vector ``fr`` (:data:`autopilot.tick.sensors.
    FRAME`)."""
    v = fr.tolist()
    for i in _FLAGS:
        v[i] = v[i] != 0.0
    return SensorFrame(*v)


_FLAGS = (F_BARO_FRESH, F_PITOT_FRESH, F_GPS_VALID, F_GPS_FRESH)
