"""TECS's per-tick arithmetic on floats: the pitch-rate loop's tick and the check of the
law's inputs.  :class:`autopilot.controllers.tecs.law.PitchRateLoop` and
:class:`~autopilot.controllers.tecs.law.TecsLaw` call these, and a burst compiles them
(:mod:`autopilot.tick.step`)."""

from __future__ import annotations

import math

from autopilot.core.frames import G_MPS2

#: ArduPlane's servo output for full surface travel: ±45° (±4500 centidegrees).
SERVO_FULL_RAD = math.radians(45.0)


def pitch_rate_step(pitch_dem_rad: float, theta_rad: float, q_radps: float, v_mps: float,
                    phi_rad: float, integ: float, err_last: float, tconst_s: float,
                    roll_ff: float, scaling_speed_mps: float, rate_p: float, rate_i: float,
                    rate_d: float, rate_ff: float, rate_imax: float, limit: float,
                    trim: float, dt_s: float) -> tuple[float, float, float, float, bool]:
    """One tick of :class:`PitchRateLoop` on floats (its state in, ``err_last`` NaN: none):
    (δe within ±``limit``, integrator, rate error, q_dem, δe at a limit).  Pure, so that
    numba compiles the same arithmetic for a burst (autopilot.tick.step)."""
    q_dem = (pitch_dem_rad - theta_rad) / tconst_s
    if phi_rad != 0.0:  # the rate a level turn needs about the body y axis
        q_dem += math.cos(theta_rad) * abs(
            G_MPS2 / max(v_mps, 1.0) * math.tan(phi_rad) * math.sin(phi_rad)) * roll_ff
    s = scaling_speed_mps / max(v_mps, 1.0)
    s2 = s * s
    err = (q_dem - q_radps) * s2
    d = 0.0 if math.isnan(err_last) else (err - err_last) / dt_s
    out_wo_i = rate_p * err + rate_d * d + rate_ff * q_dem * s
    full = SERVO_FULL_RAD
    # integrate unless the elevator is already at a limit in the direction the error
    # pushes (ArduPlane's limit_I): output u ↑ means δe ↓
    grow = rate_i * err * dt_s
    de_trial = trim - (out_wo_i + integ + grow) / full * limit
    if not ((de_trial <= -limit and grow > 0.0) or (de_trial >= limit and grow < 0.0)):
        i = integ + grow  # (clipped as _clip does: numba compiles this function alone)
        integ = -rate_imax if i < -rate_imax else rate_imax if i > rate_imax else i
    out = out_wo_i + integ
    de = trim - out / full * limit
    clipped = -limit if de < -limit else limit if de > limit else de
    return clipped, integ, err, q_dem, abs(de) >= limit


def tecs_inputs_ok(h_m: float, climb_mps: float, v_mps: float, theta_rad: float,
                   q_radps: float, phi_rad: float, h_ref_m: float, h_dot_ref_mps: float,
                   v_ref_mps: float, v_dot_ref_mps2: float) -> bool:
    """Whether TECS can fly a tick on these values (all finite, airspeed > 0); else it holds
    its last command.  Pure, as :func:`pitch_rate_step`."""
    return math.isfinite(h_m + climb_mps + v_mps + theta_rad + q_radps + phi_rad + h_ref_m
                         + h_dot_ref_mps + v_ref_mps + v_dot_ref_mps2) and v_mps > 0.0
