"""A mission's scenario — wind, gusts, turbulence and actuator faults — written to the plant
at the times the mission gives, with an event for each change a person should see."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from autopilot.world.plant import FlywingPlant


@dataclass(frozen=True, slots=True)
class WindTerm:
    """One wind contribution.  kind: constant | sine | step | turbulence.

    Along-path headwind (m/s, > 0 against the nose) and/or an extra NED vector;
    sine: ``amplitude_mps · sin(omega_radps · t + phase_rad)`` from ``start_s``;
    step: ``headwind_mps`` / ``ned_mps`` from ``at_s``; turbulence: JSBSim's
    Milspec model with ``severity`` 1..7 and ``wind_at_6m_mps``.
    """

    kind: str
    headwind_mps: float = 0.0
    ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    amplitude_mps: float = 0.0
    omega_radps: float = 1.0
    phase_rad: float = 0.0
    start_s: float = 0.0
    at_s: float = 0.0
    severity: int = 0
    wind_at_6m_mps: float = 0.0

    def headwind(self, t_s: float) -> float:
        """Along-path headwind contribution at t_s (m/s)."""
        if self.kind == "constant":
            return self.headwind_mps
        if self.kind == "sine":
            if t_s < self.start_s:
                return 0.0
            return self.amplitude_mps * math.sin(self.omega_radps * t_s + self.phase_rad)
        if self.kind == "step":
            return self.headwind_mps if t_s >= self.at_s else 0.0
        return 0.0

    def ned(self, t_s: float) -> tuple[float, float, float]:
        """Extra NED wind contribution at t_s (m/s)."""
        if self.kind == "constant" or (self.kind == "step" and t_s >= self.at_s):
            return self.ned_mps
        return (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class Fault:
    """From ``at_s`` on, ``surface`` ('elevator' | 'throttle') keeps ``effectiveness``."""

    surface: str
    at_s: float
    effectiveness: float


#: Records an event: (text, level).
EventFn = Callable[[str, str], None]


class Scenario:
    """The wind and faults of a mission, applied tick by tick.

    A sine wind changes every tick; steps and faults only at their times, so
    those are looked at only when t reaches the next of them.
    """

    def __init__(self, wind: tuple[WindTerm, ...], faults: tuple[Fault, ...]) -> None:
        self.wind = wind
        self.faults = faults
        self._announced: set[object] = set()
        self._wind_now: tuple[float, tuple[float, float, float]] | None = None
        self._wind_varies = any(w.kind == "sine" for w in wind)
        self._next_wind_s = 0.0  # the next wind step to announce (0: look at the first tick)
        self._faults_now = (1.0, 1.0)
        self._next_fault_s = min((f.at_s for f in faults), default=math.inf)

    def headwind(self, t: float) -> float:
        """The along-path headwind at t (m/s), all wind terms summed."""
        h = 0.0
        for w in self.wind:
            h += w.headwind(t)
        return h

    def wind_ned(self, t: float) -> tuple[float, float, float]:
        """The extra NED wind at t (m/s), all wind terms summed."""
        n = e = d = 0.0
        for w in self.wind:
            a, b, c = w.ned(t)
            n, e, d = n + a, e + b, d + c
        return (n, e, d)

    def start(self, plant: FlywingPlant, seed: int) -> None:
        """Set up what lasts the whole flight (JSBSim turbulence), after the plant's reset."""
        for w in self.wind:
            if w.kind == "turbulence":
                plant.set_turbulence(w.severity, w.wind_at_6m_mps, seed)

    def apply(self, t: float, plant: FlywingPlant, event: EventFn) -> None:
        """Write the wind and faults at t to the plant (only what changed)."""
        if self.wind and (self._wind_varies or t >= self._next_wind_s):
            if t >= self._next_wind_s:
                for i, w in enumerate(self.wind):
                    if w.kind == "step" and t >= w.at_s and ("wind", i) not in self._announced:
                        self._announced.add(("wind", i))
                        event(f"wind step: headwind {w.headwind_mps:g} m/s, "
                              f"NED {w.ned_mps} m/s", "info")
                self._next_wind_s = min((w.at_s for w in self.wind if w.kind == "step"
                                         and w.at_s > t), default=math.inf)
            wind = (self.headwind(t), self.wind_ned(t))
            if wind != self._wind_now:
                plant.set_wind(wind[0], None, wind[1])
                self._wind_now = wind
        if t < self._next_fault_s:
            return
        eff = {"elevator": 1.0, "throttle": 1.0}
        for i, f in enumerate(self.faults):
            if t >= f.at_s:
                eff[f.surface] = f.effectiveness
                if i not in self._announced:
                    self._announced.add(i)
                    event(f"{f.surface} fault: {100 * (1 - f.effectiveness):.0f} % "
                          "effectiveness lost", "warn")
        self._next_fault_s = min((f.at_s for f in self.faults if f.at_s > t), default=math.inf)
        faults = (eff["elevator"], eff["throttle"])
        if faults != self._faults_now:
            plant.set_faults(elevator_eff=faults[0], throttle_eff=faults[1])
            self._faults_now = faults
