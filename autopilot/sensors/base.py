"""The sensor-model interface, the ideal model, and the mission's choice of model."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from autopilot.messages import Measurement

if TYPE_CHECKING:
    from autopilot.mission import Mission


@runtime_checkable
class SensorModel(Protocol):
    """Turns the true state at one tick into what the autopilot measures (SI units)."""

    def measure(self, truth: Measurement) -> Measurement:
        """The measurement at ``truth.t_s``; called once per control tick, t increasing."""
        ...


class IdealSensors:
    """Perfect sensors: the autopilot reads the true state."""

    def measure(self, truth: Measurement) -> Measurement:
        """``truth`` itself (messages are never mutated, so nothing is copied)."""
        return truth


def sensor_model_for(mission: Mission, rng: np.random.Generator) -> SensorModel:
    """The mission's sensor model: additive noise where its ``[noise]`` table sets any, else
    ideal sensors.  ``rng`` is the flight's seeded generator (the model's only randomness)."""
    from autopilot.sensors.noise import AdditiveNoise

    if any(a > 0.0 for a in mission.noise.amplitude.values()):
        return AdditiveNoise(mission.noise.kind, mission.noise.amplitude, rng)
    return IdealSensors()
