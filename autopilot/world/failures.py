"""Failures injected into a running flight (MAVLink's ``MAV_CMD_INJECT_FAILURE``: MAVSDK's
failure plugin, PX4's ``failure`` command), as the faults a mission file schedules: one fault
model, two ways in.  Each supported (unit, type) is one mission fault from now on; type
``ok`` ends that unit's faults.  What is not modelled is refused, naming what is.

| unit | type | the fault from now on (mission form) |
|---|---|---|
| gps | off | ``[[sensor_fault]] kind = "gps_dropout"`` |
| gps | wrong | ``[[sensor_fault]] kind = "gps_glitch"``, ``north_m`` the value (0: 50 m) |
| airspeed | stuck | ``[[sensor_fault]] kind = "pitot_blocked"`` |
| baro | wrong | ``[[sensor_fault]] kind = "baro_step"``, ``value_m`` the value (0: 5 m) |
| gyro | stuck | ``[[sensor_fault]] kind = "gyro_stuck"``, axis p, q, r (instance 1–3; 0: all) |
| accel | stuck | ``[[sensor_fault]] kind = "accel_stuck"``, axis x, y, z (instance 1–3; 0: all) |
| motor | off | ``[[fault]] surface = "throttle"``, ``effectiveness = 0`` |
| motor | wrong | ``[[fault]] surface = "throttle"``, ``effectiveness`` the value (in [0, 1)) |
| servo | off | ``[[fault]] surface = "elevator"``, ``effectiveness = 0`` |
| servo | wrong | ``[[fault]] surface = "elevator"``, ``effectiveness`` the value (in [0, 1)) |
| any of them | ok | the unit's faults end (a surface's effectiveness back to 1) |
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from autopilot.world.scenario import Fault, WindTerm
from autopilot.world.sensors.suite import SensorFault

#: The units and types of MAVLink's FAILURE_UNIT / FAILURE_TYPE, by their names here.
UNITS = ("gyro", "accel", "mag", "baro", "gps", "optical_flow", "vio", "distance_sensor",
         "airspeed", "battery", "motor", "servo", "avoidance", "rc_signal", "mavlink_signal")
TYPES = ("ok", "off", "stuck", "garbage", "wrong", "slow", "delayed", "intermittent")
#: The (unit, type) pairs that are modelled (besides each unit's 'ok').
SUPPORTED = (("gps", "off"), ("gps", "wrong"), ("airspeed", "stuck"), ("baro", "wrong"),
             ("gyro", "stuck"), ("accel", "stuck"), ("motor", "off"), ("motor", "wrong"),
             ("servo", "off"), ("servo", "wrong"))
#: The baro's step when the command gives none (m).
BARO_STEP_M = 5.0
#: A GPS glitch's north offset when the command gives none (m).
GPS_GLITCH_M = 50.0
#: The sensor fault kinds of each unit ('ok' ends them all).
_SENSOR_KINDS = {"gps": ("gps_dropout", "gps_glitch"), "airspeed": ("pitot_blocked",),
                 "baro": ("baro_step",), "gyro": ("gyro_stuck",),
                 "accel": ("accel_stuck",)}
_SENSOR_KIND = {"gps": "gps_dropout", "airspeed": "pitot_blocked", "baro": "baro_step",
                "gyro": "gyro_stuck", "accel": "accel_stuck"}
_SURFACE = {"motor": "throttle", "servo": "elevator"}


class NotModelledError(ValueError):
    """A failure this simulation has no model of (the vehicle does not do it at all)."""


@dataclass(frozen=True, slots=True)
class Failure:
    """One injected failure: ``unit`` of :data:`UNITS`, ``type`` of :data:`TYPES`,
    ``instance`` (0: all; a gyro's 1, 2, 3: p, q, r; an accelerometer's x, y, z), ``value``
    (MAVLink's param4: a baro's step or a GPS glitch, m, 0 the default; a motor's or servo's
    effectiveness when 'wrong')."""

    unit: str
    type: str
    instance: int = 0
    value: float = 0.0

    def label(self) -> str:
        """The failure in words."""
        inst = f" #{self.instance}" if self.instance else ""
        return f"{self.unit}{inst} {self.type}"


def faults_for(failure: Failure) -> tuple[Fault | SensorFault, ...]:
    """The mission faults that ``failure`` is (their ``at_s`` 0: the injection sets it);
    raises ValueError saying what is modelled when it is not, or when its values are bad.
    Not for type 'ok' (:func:`ends`)."""
    u, k = failure.unit, failure.type
    if u not in UNITS or k not in TYPES:
        raise NotModelledError(f"unknown failure {u!r}/{k!r}: units {', '.join(UNITS)}; "
                               f"types {', '.join(TYPES)}")
    if (u, k) not in SUPPORTED:
        what = ", ".join(f"{a} {b}" for a, b in SUPPORTED)
        raise NotModelledError(f"{u} {k} is not modelled here; what is: {what} (and 'ok' for "
                               "each)")
    if u in _SURFACE:
        if k == "off":
            return (Fault(_SURFACE[u], 0.0, 0.0),)
        v = failure.value
        if not (math.isfinite(v) and 0.0 <= v < 1.0):
            raise ValueError(f"{u} wrong: its effectiveness (param4) must be in [0, 1), got "
                             f"{v!r}")
        return (Fault(_SURFACE[u], 0.0, v),)
    if (u, k) == ("gps", "wrong"):
        v = failure.value or GPS_GLITCH_M
        if not math.isfinite(v) or abs(v) > 10_000.0:
            raise ValueError(f"GPS glitch {v!r} m: must be finite, within ±10 km")
        return (SensorFault("gps_glitch", 0.0, value=v),)
    if u == "baro":
        v = failure.value or BARO_STEP_M
        if not math.isfinite(v) or abs(v) > 1000.0:
            raise ValueError(f"baro step {v!r} m: must be finite, within ±1000 m")
        return (SensorFault("baro_step", 0.0, value=v),)
    if u in ("gyro", "accel"):
        names = "pqr" if u == "gyro" else "xyz"
        if failure.instance not in (0, 1, 2, 3):
            raise ValueError(f"{u} instance {failure.instance}: 1, 2, 3 are "
                             f"{', '.join(names)}; 0 all")
        axes = names if failure.instance == 0 else names[failure.instance - 1]
        return tuple(SensorFault(f"{u}_stuck", 0.0, axis=a) for a in axes)
    return (SensorFault(_SENSOR_KIND[u], 0.0),)


def ends(unit: str) -> tuple[tuple[str, ...], str | None]:
    """What 'ok' on ``unit`` ends: (the sensor fault kinds, the surface or None)."""
    if unit not in UNITS:
        raise NotModelledError(f"unknown failure unit {unit!r}: {', '.join(UNITS)}")
    return _SENSOR_KINDS.get(unit, ()), _SURFACE.get(unit)


def mission_wind(terms: Sequence[WindTerm]) -> list[dict[str, object]]:
    """The mission's [[wind]] tables of wind steps and turbulence terms (a flight's
    :attr:`~autopilot.world.sim.Simulation.injected_wind`)."""
    out: list[dict[str, object]] = []
    for w in terms:
        if w.kind == "step":
            out.append({"kind": "step", "at_s": w.at_s, "headwind_mps": w.headwind_mps,
                        "ned_mps": list(w.ned_mps)})
        elif w.kind == "turbulence":
            out.append({"kind": "turbulence", "at_s": w.at_s, "severity": w.severity,
                        "wind_at_6m_mps": w.wind_at_6m_mps})
        else:
            raise ValueError(f"a {w.kind} wind term is not one added live")
    return out


def mission_faults(faults: Sequence[Fault | SensorFault]) -> dict[str, list[dict[str, object]]]:
    """The mission tables (``fault``, ``sensor_fault``: lists of their keys) that schedule
    ``faults`` (a flight's :attr:`~autopilot.flight.loop.Flight.injected`)."""
    out: dict[str, list[dict[str, object]]] = {"fault": [], "sensor_fault": []}
    for f in faults:
        if isinstance(f, Fault):
            out["fault"].append({"surface": f.surface, "at_s": f.at_s,
                                 "effectiveness": f.effectiveness})
            continue
        row: dict[str, object] = {"kind": f.kind, "at_s": f.at_s}
        if math.isfinite(f.duration_s):
            row["duration_s"] = f.duration_s
        if f.kind == "baro_step":
            row["value_m"] = f.value
        if f.kind in ("gyro_stuck", "accel_stuck"):
            row["axis"] = f.axis
        if f.kind == "gps_glitch":
            row["north_m"], row["east_m"] = f.value, f.east_m
        if f.kind == "noise_scale":
            row["scale"] = f.value
        if f.kind == "pitot_blocked" and f.value > 0.0:
            row["pressure_pa"] = f.value
        out["sensor_fault"].append(row)
    return out


__all__ = ["BARO_STEP_M", "GPS_GLITCH_M", "SUPPORTED", "TYPES", "UNITS", "Failure",
           "NotModelledError", "ends", "faults_for", "mission_faults", "mission_wind"]
