"""Air density against height: the standard atmosphere's troposphere, warmed or cooled so
that its sea-level density is the paper's ρ (as the JSBSim plant sets it up,
:mod:`autopilot.world.plant`).

JSBSim's temperature bias ΔT shifts the whole temperature profile, T(h) = T₀ + ΔT − L·h, and
it integrates the pressure hydrostatically on that profile, so with T₀' = T₀ + ΔT

    ρ(h) = ρ_sl · (1 − L·h / T₀')^(g₀ / (R·L) − 1),

and T₀' = T₀ · ρ_std / ρ_sl (sea-level pressure unchanged).  Valid in the troposphere
(h < 11 km).
"""

from __future__ import annotations

import math

#: ISA sea level: temperature (K), density (kg/m³); the troposphere's lapse rate (K/m), the
#: gas constant of dry air (J/(kg·K)) and standard gravity (m/s²).
T0_K, RHO0_KGM3 = 288.15, 1.225
LAPSE_KPM, R_AIR, G0_MPS2 = 0.0065, 287.053, 9.80665
TROPOPAUSE_M = 11000.0


def density_kgm3(h_m: float, rho_sl_kgm3: float) -> float:
    """Air density (kg/m³) at ``h_m`` m above sea level, with ``rho_sl_kgm3`` at sea level."""
    if not (math.isfinite(h_m) and -500.0 <= h_m < TROPOPAUSE_M):
        raise ValueError(f"height {h_m} m is outside the troposphere model's [-500, 11000) m")
    if not (math.isfinite(rho_sl_kgm3) and rho_sl_kgm3 > 0.0):
        raise ValueError(f"sea-level density must be > 0 kg/m³, got {rho_sl_kgm3}")
    t0 = T0_K * RHO0_KGM3 / rho_sl_kgm3
    return rho_sl_kgm3 * (1.0 - LAPSE_KPM * h_m / t0) ** (G0_MPS2 / (R_AIR * LAPSE_KPM) - 1.0)
