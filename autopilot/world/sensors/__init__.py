"""Sensor models: what the autopilot measures, made from the true state the simulation holds.

Every signal the autopilot reads — the longitudinal law's and the lateral
loop's — passes through one :class:`SensorModel` (``Simulation.sense``).  To
model a sensor, write a class with ``measure(truth) -> Measurement`` (here,
one module per sensor) and choose it in :func:`sensor_model_for`; nothing
else changes.
"""

from autopilot.world.sensors.base import IdealSensors, SensorModel, sensor_model_for
from autopilot.world.sensors.noise import AdditiveNoise

__all__ = ["AdditiveNoise", "IdealSensors", "SensorModel", "sensor_model_for"]
