"""The paper's printed reference profile (§5.1) as plain arithmetic: compiled in a burst
(:mod:`autopilot.tick.step`) and called by :func:`autopilot.guidance.shaping.paper_profile`."""


#: The paper's airspeed reference V_d (m/s): constant, so every derivative is 0.
PAPER_V_MPS = 25.0


def paper_altitude(t_s: float) -> tuple[float, float]:
    """(H_d m, Ḣ_d m/s) of the paper's printed profile at t_s ≥ 0 (unchecked: plain arithmetic
    that a burst compiles too; :func:`autopilot.guidance.shaping.paper_profile` checks t_s)."""
    if t_s <= 10.0:
        return 15.0 + 0.5 * t_s, 0.5
    if t_s <= 50.0:
        return 20.0 + 2.5 * (t_s - 10.0), 2.5
    return 120.0, 0.0
