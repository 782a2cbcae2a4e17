"""Limits of flight: where a flight counts as diverged, and what a ground station may ask for."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from autopilot.core.messages import Measurement
from autopilot.core.parameters import ENVELOPE_PARAMS

#: The ENV_* parameters ground stations see, and the FlightEnvelope field each sets.
ENVELOPE_FIELDS: dict[str, str] = {
    "ENV_ALT_MIN_M": "alt_floor_agl_m",
    "ENV_ALT_MAX_M": "alt_ceiling_agl_m",
    "ENV_SPD_MIN": "airspeed_min_mps",
    "ENV_SPD_MAX": "airspeed_max_mps",
}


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

    # defaults, ranges and units: the ENV_* parameters (autopilot.core.parameters.ENVELOPE_PARAMS)
    alt_floor_agl_m: float = ENVELOPE_PARAMS.get("ENV_ALT_MIN_M").default
    alt_ceiling_agl_m: float = ENVELOPE_PARAMS.get("ENV_ALT_MAX_M").default
    airspeed_min_mps: float = ENVELOPE_PARAMS.get("ENV_SPD_MIN").default  # stall margin
    airspeed_max_mps: float = ENVELOPE_PARAMS.get("ENV_SPD_MAX").default

    def __post_init__(self) -> None:
        for name, field in ENVELOPE_FIELDS.items():
            ENVELOPE_PARAMS.get(name).check(getattr(self, field))
        if not self.alt_floor_agl_m < self.alt_ceiling_agl_m:
            raise ValueError(f"ENV_ALT_MIN_M ({self.alt_floor_agl_m:g} m) must be below "
                             f"ENV_ALT_MAX_M ({self.alt_ceiling_agl_m:g} m)")
        if not self.airspeed_min_mps < self.airspeed_max_mps:
            raise ValueError(f"ENV_SPD_MIN ({self.airspeed_min_mps:g} m/s) must be below "
                             f"ENV_SPD_MAX ({self.airspeed_max_mps:g} m/s)")

    def value(self, name: str) -> float:
        """The value of the ENV_* parameter ``name``."""
        return float(getattr(self, ENVELOPE_FIELDS[name]))

    def with_value(self, name: str, value: float) -> FlightEnvelope:
        """A new envelope with the ENV_* parameter ``name`` set (ValueError naming it and its
        range if refused; this one is unchanged)."""
        return replace(self, **{ENVELOPE_FIELDS[name]: value})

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
