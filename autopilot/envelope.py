"""Limits of flight: where a flight counts as diverged, and what a ground station may ask for."""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.messages import Measurement


@dataclass(frozen=True, slots=True)
class Envelope:
    """Limits past which a flight counts as diverged (SI)."""

    v_min_mps: float = 8.0
    v_max_mps: float = 60.0
    gamma_max_rad: float = math.radians(60.0)
    alpha_min_rad: float = math.radians(-20.0)
    alpha_max_rad: float = math.radians(35.0)
    h_min_above_terrain_m: float = 0.5
    h_max_m: float = 5000.0

    def violation(self, m: Measurement, terrain_m: float) -> str | None:
        """None inside the envelope, else the cause in words."""
        if not math.isfinite(m.h_m + m.v_mps + m.gamma_rad + m.alpha_rad + m.q_radps
                             + m.throttle_pos + m.throttle_rate_ps + m.theta_rad + m.phi_rad):
            return "non-finite state"
        if not self.v_min_mps <= m.v_mps <= self.v_max_mps:
            return f"airspeed {m.v_mps:.2f} m/s outside [{self.v_min_mps}, {self.v_max_mps}]"
        if abs(m.gamma_rad) > self.gamma_max_rad:
            return f"flight-path angle {math.degrees(m.gamma_rad):.1f} deg beyond ±60"
        if not self.alpha_min_rad <= m.alpha_rad <= self.alpha_max_rad:
            return f"angle of attack {math.degrees(m.alpha_rad):.1f} deg outside [-20, 35]"
        if m.h_m < terrain_m + self.h_min_above_terrain_m:
            return f"altitude {m.h_m:.2f} m: ground contact"
        if m.h_m > self.h_max_m:
            return f"altitude {m.h_m:.1f} m above {self.h_max_m} m"
        return None


@dataclass(frozen=True, slots=True)
class FlightEnvelope:
    """What a ground station may ask for (SI): altitude band above home and airspeed band."""

    alt_floor_agl_m: float = 20.0
    alt_ceiling_agl_m: float = 1000.0
    airspeed_min_mps: float = 18.0  # stall margin for this wing
    airspeed_max_mps: float = 35.0

    def __post_init__(self) -> None:
        vals = (self.alt_floor_agl_m, self.alt_ceiling_agl_m, self.airspeed_min_mps,
                self.airspeed_max_mps)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"envelope values must be finite, got {vals}")
        if not 5.0 <= self.alt_floor_agl_m < self.alt_ceiling_agl_m <= 4000.0:
            raise ValueError("need 5 m ≤ altitude floor < ceiling ≤ 4000 m above home, got "
                             f"{self.alt_floor_agl_m}, {self.alt_ceiling_agl_m}")
        if not 15.0 <= self.airspeed_min_mps < self.airspeed_max_mps <= 45.0:
            raise ValueError("need 15 ≤ airspeed min < max ≤ 45 m/s (stall margin and "
                             f"structural limit), got {self.airspeed_min_mps}, "
                             f"{self.airspeed_max_mps}")

    def check(self, h_msl_m: float | None, v_mps: float | None, home_m: float) -> str | None:
        """None if acceptable, else the reason."""
        if h_msl_m is not None:
            if not math.isfinite(h_msl_m):
                return "altitude is not a finite number"
            lo, hi = home_m + self.alt_floor_agl_m, home_m + self.alt_ceiling_agl_m
            if not lo <= h_msl_m <= hi:
                return (f"altitude {h_msl_m:.1f} m MSL outside the envelope "
                        f"[{lo:.0f}, {hi:.0f}] m")
        if v_mps is not None:
            if not math.isfinite(v_mps):
                return "airspeed is not a finite number"
            if not self.airspeed_min_mps <= v_mps <= self.airspeed_max_mps:
                return (f"airspeed {v_mps:.1f} m/s outside the envelope "
                        f"[{self.airspeed_min_mps:g}, {self.airspeed_max_mps:g}] m/s")
        return None
