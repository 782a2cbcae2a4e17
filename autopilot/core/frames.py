"""The flywing planet's constants and the two specific-force projections the sensors' users
need (pure math; SI units, radians, body axes x forward, y right, z down).

Shared by the plant's ideal measurement and the estimator, so that both read the
accelerometers the same way.
"""

from __future__ import annotations

import math

#: The flywing planet (aircraft/flywing/flywing-planet.xml): a non-rotating sphere.
EARTH_R_M = 6371000.0
G_MPS2 = 9.81


def down_specific_force(phi_rad: float, theta_rad: float, fx: float, fy: float,
                        fz: float) -> float:
    """The specific force's NED down component: the third row of the body → NED rotation
    applied to (fx, fy, fz).  The inertial vertical acceleration is Ḧ = −(this + g)."""
    ct = math.cos(theta_rad)
    return -math.sin(theta_rad) * fx + math.sin(phi_rad) * ct * fy + math.cos(phi_rad) * ct * fz


def air_path_specific_force(alpha_rad: float, beta_rad: float, fx: float, fy: float,
                            fz: float) -> float:
    """The specific force along the air-relative velocity (wind axis x).  The airspeed's
    inertial rate is this − g·sin γ_air."""
    cb = math.cos(beta_rad)
    return (fx * math.cos(alpha_rad) * cb + fy * math.sin(beta_rad)
            + fz * math.sin(alpha_rad) * cb)
