"""A simple lateral-directional hold for the 6-DoF plant (not part of the paper).

The paper controls only the longitudinal motion; on JSBSim the wing must also
be kept level or on a heading.  Three small loops
(compiled: :func:`autopilot.tick.kernel.lateral_law`):

    heading → bank:  φ_cmd = clamp(k_psi·wrap(ψ_cmd − ψ), ±bank_limit)      (ψ_cmd None: φ_cmd = 0)
    roll PD:         δa = k_phi·(φ_cmd − φ) − k_p·p
    yaw damper / turn coordination:
                     δr = k_r·(r − r_turn) − k_beta·β,   r_turn = g·sin φ·cos θ / V

Sign conventions (messages.Command): positive aileron rolls right (Cl_δa > 0);
positive rudder is trailing edge left, i.e. yaws the nose left (Cn_δr < 0 in the
Aerosonde set), so a yaw rate above the coordinated-turn rate r_turn is damped
with positive rudder, and positive sideslip (wind from the right; Cn_β > 0
already weathervanes the nose right) is helped with negative rudder.

Default gains for the Aerosonde lateral data at 25 m/s (docs/model.md#parameters): the
roll mode is ṗ ≈ −11.5·p + 61·δa (L_p = q̄Sb·Cl_p·b/(2V)/Jx, L_δa = q̄Sb·Cl_δa/Jx),
so k_phi = 0.5 gives φ̈ + 12.7 φ̇ + 31 φ ≈ 0 (ω ≈ 5.5 rad/s, ζ ≈ 1.1: the roll damping
of the airframe already suffices, k_p is small).  The heading loop ψ̇ ≈ (g/V)·φ
with k_psi = 1 has a bandwidth of about 0.4 rad/s, well below the roll loop.
The yaw damper adds k_r·|N_δr| ≈ 0.3·11.5 s⁻¹ to the natural N_r ≈ −7.3 s⁻¹.
Gains are fixed (not scheduled with airspeed); outside roughly 18-35 m/s re-tune.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from autopilot.tick.kernel import LATERAL, lateral_law, wrap_pi

__all__ = ["LateralGains", "LateralOutput", "lateral_hold", "wrap_pi"]


@dataclass(frozen=True, slots=True)
class LateralGains:
    """Gains and limits of the lateral hold (SI units, radians).

    k_phi: aileron per roll-angle error (rad/rad), > 0.
    k_p_s: aileron per roll rate (rad per rad/s), ≥ 0.
    k_psi: bank command per heading error (rad/rad), > 0.
    bank_limit_rad: |φ_cmd| limit, in (0, 60°].
    k_r_s: rudder per yaw-rate error (rad per rad/s), ≥ 0.
    k_beta: rudder per sideslip (rad/rad), ≥ 0.
    aileron_limit_rad, rudder_limit_rad: surface travel, in (0, 60°].
    v_min_mps: airspeed floor of the turn-coordination term (m/s), > 0.
    g_mps2: gravity (m/s²), > 0.
    """

    k_phi: float = 0.5
    k_p_s: float = 0.02
    k_psi: float = 1.0
    bank_limit_rad: float = math.radians(25.0)
    k_r_s: float = 0.3
    k_beta: float = 0.0
    aileron_limit_rad: float = math.radians(25.0)
    rudder_limit_rad: float = math.radians(25.0)
    v_min_mps: float = 10.0
    g_mps2: float = 9.81

    def __post_init__(self) -> None:
        for name in self.__slots__:
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        for name in ("k_phi", "k_psi", "v_min_mps", "g_mps2"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("k_p_s", "k_r_s", "k_beta"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name} must be ≥ 0, got {getattr(self, name)!r}")
        for name in ("bank_limit_rad", "aileron_limit_rad", "rudder_limit_rad"):
            v = getattr(self, name)
            if not 0.0 < v <= math.radians(60.0):
                raise ValueError(f"{name} must lie in (0, 60°] (rad), got {v!r}")

    def vector(self) -> NDArray[np.float64]:
        """The gains in the layout :func:`autopilot.tick.kernel.lateral_law` reads."""
        return LATERAL.pack(**{name: getattr(self, name) for name in LATERAL.offset})


@dataclass(frozen=True, slots=True)
class LateralOutput:
    """Aileron and rudder (rad, within their limits) and what produced them.

    bank_cmd_rad: φ_cmd; heading_error_rad: wrap(ψ_cmd − ψ) (0 when holding wings level);
    aileron_saturated / rudder_saturated: the unclamped command exceeded the limit.
    """

    aileron_rad: float
    rudder_rad: float
    bank_cmd_rad: float
    heading_error_rad: float
    aileron_saturated: bool
    rudder_saturated: bool


def lateral_hold(
    gains: LateralGains,
    *,
    phi_rad: float,
    p_radps: float,
    r_radps: float,
    v_mps: float,
    psi_rad: float = 0.0,
    heading_cmd_rad: float | None = None,
    beta_rad: float = 0.0,
    theta_rad: float = 0.0,
) -> LateralOutput:
    """Aileron and rudder for roll φ, rates p, r (body, rad/s), airspeed, heading ψ and sideslip.

    ``heading_cmd_rad`` None holds the wings level.  Raises ValueError on non-finite input.
    """
    vals = (phi_rad, p_radps, r_radps, v_mps, psi_rad, beta_rad, theta_rad)
    if not math.isfinite(sum(vals)) or (
        heading_cmd_rad is not None and not math.isfinite(heading_cmd_rad)
    ):
        raise ValueError(f"lateral_hold inputs must be finite, got {vals!r}, "
                         f"heading_cmd_rad={heading_cmd_rad!r}")
    out = lateral_law(float(phi_rad), float(p_radps), float(r_radps), float(v_mps),
                      float(psi_rad), heading_cmd_rad is not None,
                      float(heading_cmd_rad) if heading_cmd_rad is not None else 0.0,
                      float(beta_rad), float(theta_rad), gains.vector())
    return LateralOutput(*out)
