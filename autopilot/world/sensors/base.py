"""The sensor-model interface, the ideal model, and the mission's choice of model."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from autopilot.core.messages import Measurement
from autopilot.world.sensors.suite import SensorFault


@dataclass(frozen=True, slots=True)
class Noise:
    """Bounded measurement noise per signal: uniform in [−a, a] or Gaussian with std a."""

    kind: str = "uniform"
    amplitude: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Sensors:
    """The sensor suite: ``preset`` 'ideal' (the truth) or a named realistic class
    (:mod:`autopilot.world.sensors.presets`), field overrides, and timed sensor faults."""

    preset: str = "ideal"
    overrides: Mapping[str, float] = field(default_factory=dict)
    faults: tuple[SensorFault, ...] = ()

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


def sensor_model_for(noise: Noise, seed: int) -> SensorModel:
    """The sensor model of a mission's ``[noise]`` table: additive noise where it sets any, else
    ideal sensors.  ``seed`` is the flight's (it keys the noise streams)."""
    from autopilot.world.sensors.noise import AdditiveNoise

    if any(a > 0.0 for a in noise.amplitude.values()):
        return AdditiveNoise(noise.kind, noise.amplitude, seed)
    return IdealSensors()
