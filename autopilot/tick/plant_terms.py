"""Per-tick arithmetic of the world that a burst compiles and the Python world calls: the
truth's backward-difference chain and the time constant of the measured dV/dt's wind filter."""

from __future__ import annotations

#: Time constant (s) of the filter on the wind's share of the measured dV/dt (FlywingPlant.measure).
V_DOT_WIND_TAU_S = 0.1


def difference_chain(prev: tuple[float, ...], hd: float, v: float,
                     inv_dt: float) -> tuple[float, float, float, float, float, float, float,
                                             float]:
    """(Ḣ, Ḧ, H⁽³⁾, H⁽⁴⁾, V, V̇, V̈, V⁽³⁾) from this tick's Ḣ ``hd`` and V ``v`` and the
    previous tick's chain ``prev``, by backward differences at 1/``inv_dt`` (plain float
    arithmetic: :class:`TruthDerivatives` calls it, and autopilot/tick/step.py compiles it)."""
    h2 = (hd - prev[0]) * inv_dt
    h3 = (h2 - prev[1]) * inv_dt
    h4 = (h3 - prev[2]) * inv_dt
    v1 = (v - prev[4]) * inv_dt
    v2 = (v1 - prev[5]) * inv_dt
    v3 = (v2 - prev[6]) * inv_dt
    return (hd, h2, h3, h4, v, v1, v2, v3)
