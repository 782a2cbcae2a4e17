"""TECS's pitch-rate loop tick (autopilot/tick/tecs.py) against ArduPlane's AP_PitchController
as its formulas read, written out here: the turn's rate feed-forward and the integrator's
hold at the elevator's limit (ArduPilot's limit_I) — what a mutation run found untested
(docs/mutation.md)."""

from __future__ import annotations

import math

import pytest

from autopilot.core.frames import G_MPS2
from autopilot.tick.tecs import SERVO_FULL_RAD, pitch_rate_step

GAINS = dict(tconst_s=0.5, roll_ff=1.0, scaling_speed_mps=25.0, rate_p=0.08, rate_i=0.15,
             rate_d=0.0, rate_ff=0.35, rate_imax=0.67, limit=math.radians(25.0), trim=0.0,
             dt_s=0.001)


def _step(pitch_dem: float, theta: float, q: float, v: float, phi: float, integ: float
          ) -> tuple[float, float, float, float, bool]:
    return pitch_rate_step(pitch_dem, theta, q, v, phi, integ, math.nan, **GAINS)


def test_in_a_banked_turn_the_rate_demand_adds_what_a_level_turn_needs() -> None:
    """q_dem = (θ_dem − θ)/τ + cos θ·|g/V·tan φ·sin φ|·ROLL_FF, the same for ±φ."""
    for phi in (math.radians(30.0), -math.radians(30.0)):
        theta, v = 0.05, 22.0
        _, _, _, q_dem, _ = _step(0.1, theta, 0.0, v, phi, 0.0)
        want = (0.1 - theta) / 0.5 + math.cos(theta) * abs(
            G_MPS2 / v * math.tan(phi) * math.sin(phi)) * 1.0
        assert q_dem == pytest.approx(want, rel=1e-12)


def test_at_the_elevator_limit_the_integrator_stops_growing_the_way_it_pushes() -> None:
    """A large pitch-up error saturates the elevator at −limit (nose up); the integrator
    then holds, though the error still asks for more; an error the other way integrates."""
    # far below the demand, the integrator already pushing nose up (u > 0: δe < 0)
    de, integ, err, _, at_limit = _step(1.0, 0.0, 0.0, 25.0, 0.0, 0.5)
    assert at_limit and de == -GAINS["limit"] and err > 0.0
    assert integ == 0.5  # held: growing would push further into the limit
    # off the limit (the integrator pushing the other way) the same error integrates
    _, integ2, err2, _, at2 = _step(1.0, 0.0, 0.0, 25.0, 0.0, -0.5)
    assert not at2 and integ2 == pytest.approx(-0.5 + GAINS["rate_i"] * err2 * GAINS["dt_s"])
    # well inside the range the same error integrates: I += rate_i·err·dt
    small = pitch_rate_step(0.002, 0.0, 0.0, 25.0, 0.0, 0.0, math.nan, **GAINS)
    s = 1.0
    err_small = (0.002 / 0.5) * s * s
    assert small[1] == pytest.approx(GAINS["rate_i"] * err_small * GAINS["dt_s"], rel=1e-12)
    assert not small[4]
    # and the elevator is trim − (P·err + FF·q_dem·s + I)/SERVO_FULL·limit
    q_dem = 0.002 / 0.5
    out = GAINS["rate_p"] * err_small + GAINS["rate_ff"] * q_dem * s + small[1]
    assert small[0] == pytest.approx(-out / SERVO_FULL_RAD * GAINS["limit"], rel=1e-12)


def test_at_the_nose_down_limit_the_integrator_holds_only_what_pushes_further_down() -> None:
    """The mirror case at +limit (nose down): an error asking for more nose-down holds the
    integrator; an error asking for nose-up (however small) integrates."""
    down = _step(-1.0, 0.0, 0.0, 25.0, 0.0, -0.5)  # far above the demand, I pushing down
    assert down[4] and down[0] == GAINS["limit"] and down[1] == -0.5
    # at the limit, an error the other way (a small nose-up ask) is integrated
    # (the integrator alone holds the elevator past +limit: −0.8 of ±1.0 allowed)
    g = GAINS | {"rate_p": 0.0, "rate_ff": 0.0, "rate_imax": 1.0}
    de, integ, err, _, at = pitch_rate_step(0.0, -0.004, 0.0, 25.0, 0.0, -0.8, math.nan, **g)
    assert at and de == GAINS["limit"] and err > 0.0
    assert integ == pytest.approx(-0.8 + GAINS["rate_i"] * err * GAINS["dt_s"], rel=1e-12)


@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_the_integrator_takes_a_step_only_if_it_keeps_the_elevator_within_the_limit(
        side: float) -> None:
    """The hold is decided on this tick's output with the step taken: δe_trial = trim −
    (P·err + D + FF + I + rate_i·err·dt)/SERVO_FULL·limit.  Half a step short of the limit
    (nose up, side −1; nose down, +1) the step that would cross it is not taken; a step and
    a half short, it is (and ends half a step inside)."""
    g = GAINS | {"rate_p": 0.0, "rate_ff": 0.0, "rate_imax": 10.0 * SERVO_FULL_RAD}
    q = side * 0.1  # err = (q_dem − q)·s² with q_dem = 0, s = 1: pushes δe towards ±limit
    grow = g["rate_i"] * (-q) * g["dt_s"]
    for short_steps, taken in ((0.5, False), (1.5, True)):
        integ0 = -side * (SERVO_FULL_RAD - short_steps * abs(grow))
        de, integ, err, _, _ = pitch_rate_step(0.0, 0.0, q, 25.0, 0.0, integ0, math.nan, **g)
        assert err == pytest.approx(-q, rel=1e-12)
        assert integ == (integ0 + grow if taken else integ0), short_steps
        assert abs(de) <= g["limit"]
        if taken:
            assert de == pytest.approx(side * g["limit"] * (1.0 - 0.5 * abs(grow)
                                                            / SERVO_FULL_RAD), rel=1e-12)
