"""The servo model in the JSBSim FCS (aircraft/flywing/systems/flywing-fcs.xml) against
its stated lag, rate limit, deadband and travel; the ideal path is the command itself."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.core.messages import Command
from autopilot.model.params import AircraftParams
from autopilot.world.plant import FlywingPlant, InitialState

TAU_S, RATE_RADPS = 0.030, math.radians(60.0) / 0.1
DEADBAND_RAD, TRAVEL_RAD = math.radians(0.1), math.radians(25.0)


def response(cmd_rad: float, n: int, servo: bool = True) -> np.ndarray:
    plant = FlywingPlant(AircraftParams(), dt_s=0.001)
    plant.reset(InitialState())
    plant.set_servo_model(servo)
    out = []
    for _ in range(n):
        plant.step(Command(cmd_rad, 0.3))
        out.append(plant.property("fcs/elevator-pos-rad"))
    return np.array(out)


def test_small_step_is_a_first_order_lag() -> None:
    step = 0.05  # small: never rate-limited (its initial slope 0.05/τ < the rate limit)
    y = response(step, 500)  # 16 time constants: settled to 1e-7 of the step
    settled = step - DEADBAND_RAD / 2  # the deadband stops the servo half a width short
    # 63 % of the way one time constant (30 ms) after the step
    assert y[29] / settled == pytest.approx(1 - math.exp(-1), abs=0.03)
    assert y[-1] == pytest.approx(settled, abs=1e-5)


def test_large_step_is_rate_limited() -> None:
    y = response(TRAVEL_RAD, 200)
    slope = np.diff(y) / 0.001
    assert slope.max() <= RATE_RADPS * 1.001
    assert slope.max() >= RATE_RADPS * 0.95  # the limit is reached, not just respected


def test_travel_and_ideal_path() -> None:
    assert response(1.0, 300)[-1] == pytest.approx(TRAVEL_RAD, abs=1e-9)
    ideal = response(0.05, 5, servo=False)
    assert np.all(ideal == 0.05)  # position = command, from the first frame
