"""A mission's scenario — wind, gusts, turbulence and actuator faults — written to the plant
at the times the mission gives, with an event for each change a person should see."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from autopilot.tick.wind import (
    W_AZ_COS,
    W_LAST,
    W_N_TERMS,
    WIND_CONSTANT,
    WIND_HEAD,
    WIND_OTHER,
    WIND_SINE,
    WIND_STEP,
    WIND_TERM,
    wind_sum,
)
from autopilot.world.plant import FlywingPlant


@dataclass(frozen=True, slots=True)
class WindTerm:
    """One wind contribution.  kind: constant | sine | step | turbulence.

    Along-path headwind (m/s, > 0 against the nose) and/or an extra NED vector;
    sine: ``amplitude_mps · sin(omega_radps · t + phase_rad)`` from ``start_s``;
    step: ``headwind_mps`` / ``ned_mps`` from ``at_s``; turbulence: JSBSim's
    Milspec model with ``severity`` 0 (none) … 7 and ``wind_at_6m_mps``, from ``at_s`` (0:
    the whole flight; later: it replaces the turbulence flown until then).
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


@dataclass(frozen=True, slots=True)
class Fault:
    """From ``at_s`` on, ``surface`` ('elevator' | 'throttle') keeps ``effectiveness``."""

    surface: str
    at_s: float
    effectiveness: float


def wind_terms_vector(terms: tuple[WindTerm, ...]) -> NDArray[np.float64]:
    """The wind terms in :mod:`autopilot.tick.wind`'s layout (azimuth cos 1, sin 0 until the
    plant's is known; nothing written yet)."""
    kinds = {"constant": WIND_CONSTANT, "sine": WIND_SINE, "step": WIND_STEP}
    v = np.zeros(WIND_HEAD + WIND_TERM * len(terms))
    v[W_AZ_COS], v[W_N_TERMS] = 1.0, len(terms)
    v[W_LAST:W_LAST + 4] = math.nan
    for i, w in enumerate(terms):
        v[WIND_HEAD + i * WIND_TERM:WIND_HEAD + (i + 1) * WIND_TERM] = (
            kinds.get(w.kind, WIND_OTHER), w.headwind_mps, w.amplitude_mps, w.omega_radps,
            w.phase_rad, w.start_s, w.at_s, *w.ned_mps)
    return v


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
        #: The wind terms as :mod:`autopilot.tick.wind` sums them (a burst flies on this
        #: array in place); its slots W_LAST… hold the wind last written (NaN: none).
        self.vec = wind_terms_vector(wind)
        self._wind_varies = any(w.kind == "sine" for w in wind)
        self._next_wind_s = 0.0  # the next wind step to announce (0: look at the first tick)
        self._live_wind: set[int] = set()  # the terms added live (by index)
        self._faults_now = (1.0, 1.0)
        self._next_fault_s = min((f.at_s for f in faults), default=math.inf)

    def add_wind(self, term: WindTerm) -> None:
        """Add a wind ``step`` or ``turbulence`` term (live: applied and announced at the first
        tick at or after its ``at_s``); ValueError for another kind."""
        if term.kind not in ("step", "turbulence"):
            raise ValueError(f"a wind term added live is a step or a turbulence, not a "
                             f"{term.kind!r}")
        self.wind = (*self.wind, term)
        self._live_wind.add(len(self.wind) - 1)
        self.vec = wind_terms_vector(self.wind)
        self._next_wind_s = min(self._next_wind_s, term.at_s)

    def steady_wind_ne(self, t: float) -> tuple[float, float]:
        """The steady horizontal wind at t (m/s toward north, east): the constant and step
        terms' NED parts (not the along-path headwind, sines or turbulence)."""
        n = e = 0.0
        for w in self.wind:
            if w.kind == "constant" or (w.kind == "step" and t >= w.at_s):
                n, e = n + w.ned_mps[0], e + w.ned_mps[1]
        return n, e

    def turbulence_at(self, t: float) -> tuple[int, float]:
        """The turbulence flown at t: (Milspec severity 0 … 7, wind at 6 m, m/s), the latest
        term's that has started."""
        now = (0, 0.0)
        for w in sorted((w for w in self.wind if w.kind == "turbulence"), key=lambda w: w.at_s):
            if w.at_s <= t:
                now = (w.severity, w.wind_at_6m_mps)
        return now

    def add_fault(self, fault: Fault) -> None:
        """Add ``fault`` (live: applied and announced at the first tick at or after its
        ``at_s``)."""
        self.faults = (*self.faults, fault)
        self._next_fault_s = min(self._next_fault_s, fault.at_s)

    def effectiveness_at(self, surface: str, t: float) -> float:
        """The effectiveness ``surface`` has at t: that of its latest started fault (a live
        one is appended; at equal times the later one), else 1."""
        eff = 1.0
        for f in sorted(self.faults, key=lambda f: f.at_s):  # (stable: equal times in order)
            if f.surface == surface and f.at_s <= t:
                eff = f.effectiveness
        return eff

    def headwind(self, t: float) -> float:
        """The along-path headwind at t (m/s), all wind terms summed."""
        return float(wind_sum(self.vec, t)[0])

    def wind_ned(self, t: float) -> tuple[float, float, float]:
        """The extra NED wind at t (m/s), all wind terms summed."""
        _, n, e, d = wind_sum(self.vec, t)
        return (n, e, d)

    def start(self, plant: FlywingPlant, seed: int) -> None:
        """Set up what lasts the whole flight (JSBSim turbulence), after the plant's reset."""
        for w in self.wind:
            if w.kind == "turbulence" and w.at_s == 0.0:
                plant.set_turbulence(w.severity, w.wind_at_6m_mps, seed)

    def apply(self, t: float, plant: FlywingPlant, event: EventFn) -> None:
        """Write the wind and faults at t to the plant (only what changed)."""
        if self.wind and (self._wind_varies or t >= self._next_wind_s):
            if t >= self._next_wind_s:
                for i, w in enumerate(self.wind):
                    later = w.at_s > 0.0 or i in self._live_wind  # (else set by start())
                    if (w.kind == "step" or (w.kind == "turbulence" and later)) \
                            and t >= w.at_s and ("wind", i) not in self._announced:
                        self._announced.add(("wind", i))
                        if w.kind == "step":
                            event(f"wind step: headwind {w.headwind_mps:g} m/s, "
                                  f"NED {w.ned_mps} m/s", "info")
                        else:
                            plant.set_turbulence(w.severity, w.wind_at_6m_mps)
                            event(f"turbulence from now: Milspec severity {w.severity} "
                                  f"(wind at 6 m {w.wind_at_6m_mps:g} m/s)", "info")
                self._next_wind_s = min((w.at_s for w in self.wind
                                         if w.kind in ("step", "turbulence") and w.at_s > t),
                                        default=math.inf)
            h, n, e, d = wind_sum(self.vec, t)
            last = self.vec[W_LAST:W_LAST + 4].tolist()
            if [h, n, e, d] != last:  # (JSBSim's wind setters are not idempotent in the last
                plant.set_wind(h, None, (n, e, d))  # bit: write only a change)
                self.vec[W_LAST:W_LAST + 4] = (h, n, e, d)
        if t < self._next_fault_s:
            return
        for i, f in enumerate(self.faults):
            if t >= f.at_s and i not in self._announced:
                self._announced.add(i)
                if f.effectiveness == 1.0:
                    event(f"{f.surface} restored: full effectiveness", "info")
                else:
                    event(f"{f.surface} fault: {100 * (1 - f.effectiveness):.0f} % "
                          "effectiveness lost", "warn")
        self._next_fault_s = min((f.at_s for f in self.faults if f.at_s > t), default=math.inf)
        faults = (self.effectiveness_at("elevator", t), self.effectiveness_at("throttle", t))
        if faults != self._faults_now:
            plant.set_faults(elevator_eff=faults[0], throttle_eff=faults[1])
            self._faults_now = faults
