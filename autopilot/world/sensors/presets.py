"""Sensor presets by name: every number a realistic sensor suite uses, with its source.

``ideal`` is the truth itself (:class:`~autopilot.world.sensors.base.IdealSensors`);
every other preset is a :class:`SensorSpec` flown by
:class:`~autopilot.world.sensors.suite.SensorSuite`.  A mission picks a preset in its
``[sensors]`` table and may override any field there (same names).

Sources (the values of ``beard-mclain``):

* [BM] R. W. Beard, T. W. McLain, *Small Unmanned Aircraft: Theory and Practice*,
  Princeton University Press, 2012, ch. 7 "Sensors for MAVs": rate gyros
  σ = 0.13 °/s (§7.1.2), accelerometers σ = 0.0025 g (§7.1.1), absolute pressure
  σ = 0.01 kPa and bias 0.125 kPa (§7.2.1), differential pressure σ = 0.002 kPa and
  bias 0.020 kPa (§7.2.2), GPS Gauss–Markov position error with 1/k_GPS = 1100 s,
  driving noise σ_n = σ_e = 0.21 m, σ_h = 0.40 m per 1-s sample, ground-speed σ =
  0.05 m/s (§7.5.1).  Their pressure-sensor *biases* are the offsets a pre-flight
  calibration removes (ArduPilot zeroes the baro and the airspeed sensor at boot); what
  stays in flight is modelled as a slow random walk from zero (below).
* [MS5611] TE Connectivity MS5611-01BA03 data sheet: resolution 0.012 mbar (1.2 Pa) at
  OSR 4096 — the baro quantisation step.
* [UBX] u-blox NEO-M8 data sheet: navigation update rate up to 10 Hz (5 Hz in the
  multi-GNSS mode used here); the output latency of ~0.1–0.2 s is the figure the PX4
  EKF2 documentation gives for ``EKF2_GPS_DELAY`` (default 110 ms); 0.15 s is taken.
* [VN100] VectorNav VN-100 data sheet: pitch/roll accuracy 0.5° RMS (dynamic) —
  the AHRS output model's slowly varying error.
* [PX4] PX4 EKF2's process-noise defaults for the IMU biases, ``EKF2_GYR_B_NOISE``
  1e-3 rad/s² and ``EKF2_ACC_B_NOISE`` 3e-3 m/s³: a filter's process noise is set above
  the sensors it serves, so these bound the true walks from above; the suite takes a
  tenth of each (*chosen*: 1e-4 rad/s/√s is 0.04 °/s of gyro drift a minute, the order of
  a consumer MEMS gyro's in-run bias instability).

Values marked *chosen* have no single source; the docstring of each field says why the
value is plausible, and missions can override them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

G0 = 9.80665  # standard gravity, for the g → m/s² conversion of [BM]'s accelerometer σ


@dataclass(frozen=True, slots=True)
class SensorSpec:
    """A sensor suite (SI units).  ``*_rate_hz`` 0 means every control tick."""

    # --- IMU (every control tick) ---------------------------------------------------------
    gyro_sigma_radps: float = math.radians(0.13)  # [BM] white noise per sample
    gyro_bias_rw_radps2: float = 1e-4  # chosen, ≤ [PX4]: bias random walk (rad/s per √s)
    accel_sigma_mps2: float = 0.0025 * G0  # [BM] white noise per sample
    accel_bias_rw_mps3: float = 3e-4  # chosen, ≤ [PX4]: bias random walk (m/s² per √s)
    # --- barometric altitude ---------------------------------------------------------------
    baro_rate_hz: float = 50.0  # chosen: a common flight-controller baro rate
    baro_sigma_pa: float = 10.0  # [BM] 0.01 kPa
    baro_bias_rw_pa_sqrt_s: float = 0.5  # chosen: ≈ 0.3 m of drift a minute after calibration
    baro_quantum_pa: float = 1.2  # [MS5611]
    # --- pitot-static airspeed -------------------------------------------------------------
    pitot_rate_hz: float = 50.0  # chosen: MS4525DO-class sensors are read at 50–100 Hz
    pitot_sigma_pa: float = 2.0  # [BM] 0.002 kPa
    pitot_bias_pa: float = 0.0  # [BM]'s 0.020 kPa is removed by the zero-airspeed calibration
    pitot_lag_s: float = 0.02  # chosen: first-order lag of ~0.5 m of 2-mm tubing
    # --- GPS ---------------------------------------------------------------------------
    gps_rate_hz: float = 5.0  # [UBX]
    gps_latency_s: float = 0.15  # [UBX]/[PX4]
    gps_gm_tau_s: float = 1100.0  # [BM] 1/k_GPS
    gps_sigma_ne_m: float = 0.21  # [BM] driving noise per 1-s sample (rescaled to the rate)
    gps_sigma_d_m: float = 0.40  # [BM]
    gps_vel_sigma_mps: float = 0.05  # [BM] per axis
    # --- AHRS output (attitude) -----------------------------------------------------------
    ahrs_sigma_rad: float = math.radians(0.05)  # chosen: white part (the VN-100's static 0.05°)
    ahrs_gm_sigma_rad: float = math.radians(0.5)  # [VN100] slowly varying part, stationary σ
    ahrs_gm_tau_s: float = 30.0  # chosen: the time scale of an AHRS's accelerometer correction
    # --- all noise at once -------------------------------------------------------------
    noise_scale: float = 1.0  # multiplies every σ and random walk (the sweep's ×0 … ×4)

    def scaled(self, scale: float) -> SensorSpec:
        """This suite with ``noise_scale`` set (for the noise sweep)."""
        return replace(self, noise_scale=float(scale))

    def validate(self) -> SensorSpec:
        """Self if every field is finite and in range, else ValueError naming the field."""
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"sensor {f.name} must be a finite number ≥ 0, got {v!r}")
        for name in ("baro_rate_hz", "pitot_rate_hz", "gps_rate_hz"):
            if not 0.5 <= getattr(self, name) <= 1000.0:
                raise ValueError(f"sensor {name} must be in [0.5, 1000] Hz, got "
                                 f"{getattr(self, name)!r}")
        if self.gps_latency_s > 1.0:
            raise ValueError(f"sensor gps_latency_s must be ≤ 1 s, got {self.gps_latency_s!r}")
        if self.gps_gm_tau_s < 0.1 or self.ahrs_gm_tau_s < 0.1:
            raise ValueError("sensor gps_gm_tau_s and ahrs_gm_tau_s must be ≥ 0.1 s")
        if self.noise_scale > 100.0:
            raise ValueError(f"sensor noise_scale must be ≤ 100, got {self.noise_scale!r}")
        return self


#: The presets a mission can name ("ideal" is the truth itself and has no spec).
PRESETS: dict[str, SensorSpec] = {
    "beard-mclain": SensorSpec(),
}
PRESET_NAMES: tuple[str, ...] = ("ideal", *PRESETS)
SPEC_FIELDS: frozenset[str] = frozenset(f.name for f in fields(SensorSpec))


def spec_for(preset: str, overrides: dict[str, Any] | None = None) -> SensorSpec:
    """The named preset with a mission's overrides (ValueError on an unknown name/field)."""
    if preset not in PRESETS:
        raise ValueError(f"sensor preset must be one of {list(PRESET_NAMES)}, got {preset!r}")
    overrides = overrides or {}
    unknown = sorted(set(overrides) - SPEC_FIELDS)
    if unknown:
        raise ValueError(f"unknown sensor field(s) {unknown}; known: {sorted(SPEC_FIELDS)}")
    return replace(PRESETS[preset], **{k: float(v) for k, v in overrides.items()}).validate()
