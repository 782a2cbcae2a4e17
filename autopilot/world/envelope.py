"""Limits of flight: where a flight counts as diverged, and what a ground station may ask for."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from autopilot.core.messages import Measurement
from autopilot.core.parameters import ENVELOPE_PARAMS
from autopilot.tick.plant_terms import (
    ENV_AIRSPEED,
    ENV_ALPHA,
    ENV_GAMMA,
    ENV_GROUND,
    ENV_INSIDE,
    ENV_NONFINITE,
    M_ALPHA,
    M_FIELDS,
    M_GAM,
    M_H,
    M_V,
    envelope_code,
)

Vec = NDArray[np.float64]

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

    def vector(self, terrain_m: float) -> Vec:
        """These limits as :func:`autopilot.tick.plant_terms.envelope_code` reads them, over
        terrain at ``terrain_m``."""
        return np.array([self.v_min_mps, self.v_max_mps, self.gamma_max_rad, self.alpha_min_rad,
                         self.alpha_max_rad, terrain_m, self.h_min_above_terrain_m,
                         self.h_max_m])

    def violation(self, m: Measurement, terrain_m: float) -> str | None:
        """None inside the envelope, else the cause in words."""
        return self.violation_of(np.array([getattr(m, f) for f in M_FIELDS]),
                                 self.vector(terrain_m))

    def violation_of(self, m: Vec, env: Vec) -> str | None:
        """:meth:`violation` of a measurement vector (:data:`~autopilot.tick.plant_terms.M_FIELDS`)
        against :meth:`vector`'s limits: the one test a burst runs too."""
        code = envelope_code(m, env)
        if code == ENV_INSIDE:
            return None
        return self.cause(code, m)

    def cause(self, code: int, m: Vec) -> str:
        """The words for :func:`~autopilot.tick.plant_terms.envelope_code`'s ``code`` on ``m``."""
        if code == ENV_NONFINITE:
            return "non-finite state"
        if code == ENV_AIRSPEED:
            return f"airspeed {m[M_V]:.2f} m/s outside [{self.v_min_mps}, {self.v_max_mps}]"
        if code == ENV_GAMMA:
            return f"flight-path angle {math.degrees(m[M_GAM]):.1f} deg beyond ±60"
        if code == ENV_ALPHA:
            return f"angle of attack {math.degrees(m[M_ALPHA]):.1f} deg outside [-20, 35]"
        if code == ENV_GROUND:
            return f"altitude {m[M_H]:.2f} m: ground contact"
        return f"altitude {m[M_H]:.1f} m above {self.h_max_m} m"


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
