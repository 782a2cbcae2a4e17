"""The longitudinal reference of a flight: the mission's schedule (the paper's profile or
shaped steps), or a held ground-station target reached through the shaper."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

from autopilot.core.messages import LongitudinalReference
from autopilot.guidance.shaping import LongitudinalShaper, PaperReference, ShaperParams


@dataclass(frozen=True, slots=True)
class Schedule:
    """A command schedule: ``kind`` 'piecewise-linear' or 'steps' over (t_s, value) points."""

    kind: str
    points: tuple[tuple[float, float], ...]

    def value(self, t_s: float) -> float:
        """The scheduled value at time t_s (held before the first and after the last point)."""
        pts = self.points
        if t_s <= pts[0][0]:
            return pts[0][1]
        for (t0, v0), (t1, v1) in itertools.pairwise(pts):
            if t_s < t1:
                if self.kind == "steps":
                    return v0
                return v0 + (v1 - v0) * (t_s - t0) / (t1 - t0)
        return pts[-1][1]


@dataclass(frozen=True, slots=True)
class ReferenceSpec:
    """A mission's reference: ``kind`` 'paper' (the printed profile) or 'schedule' (the
    ``altitude`` and ``airspeed`` schedules), ``shaped`` through the shaper or as given."""

    kind: str
    shaped: bool
    altitude: Schedule | None = None
    airspeed: Schedule | None = None


class ReferenceSource:
    """H_d, V_d and derivatives for a mission's reference, or for ground-station targets.

    ``set_target`` replaces the schedule by a held target (a ground station's
    setpoint); the shaper then takes the reference there within its limits.
    """

    def __init__(self, spec: ReferenceSpec, h0_m: float, v0_mps: float,
                 shaper: ShaperParams | None = None) -> None:
        self.spec = spec
        self._paper: PaperReference | None = None
        self._shaper: LongitudinalShaper | None = None
        self._target: tuple[float, float] | None = None
        self._params = shaper or ShaperParams()
        if spec.kind == "paper":
            self._paper = PaperReference("paper-smoothed" if spec.shaped else "paper-exact",
                                         self._params)
        else:
            self._shaper = LongitudinalShaper(self._params, h0_m, v0_mps)
        self._last: LongitudinalReference | None = None

    def set_target(self, h_m: float | None, v_mps: float | None) -> None:
        """Hold (h, v) from now on, reached through the shaper (None keeps the current one)."""
        base = self._last or self.sample(0.0, 0.0)
        held = self._target or (base.h_m, base.v_mps)
        if self._target is None and (self._shaper is None or not self.spec.shaped):
            # the first ground-station target: start the shaper where the reference is now
            self._shaper = LongitudinalShaper(self._params, base.h_m, base.v_mps,
                                              base.h_dot_mps, base.v_dot_mps2)
            self._paper = None
        self._target = (h_m if h_m is not None else held[0],
                        v_mps if v_mps is not None else held[1])

    @property
    def target(self) -> tuple[float, float] | None:
        """The held ground-station target, if any."""
        return self._target

    def sample(self, t_s: float, dt_s: float) -> LongitudinalReference:
        """The reference at t_s (called once per tick, t increasing)."""
        if self._paper is not None:
            ref = self._paper.update(t_s)
        elif self._target is None and not self.spec.shaped:
            ref = _unshaped(self.spec, t_s)
        else:
            assert self._shaper is not None
            if self._target is not None:
                h_t, v_t = self._target
            else:
                ms = self.spec
                assert ms.altitude is not None and ms.airspeed is not None
                h_t, v_t = ms.altitude.value(t_s), ms.airspeed.value(t_s)
            ref = self._shaper.update(h_t, v_t, dt_s) if dt_s > 0.0 else self._shaper.output()
        self._last = ref
        return ref


def _unshaped(ms: ReferenceSpec, t: float) -> LongitudinalReference:
    assert ms.altitude is not None and ms.airspeed is not None
    h, v = ms.altitude.value(t), ms.airspeed.value(t)
    eps = 1e-6
    hd = (ms.altitude.value(t + eps) - h) / eps if ms.altitude.kind != "steps" else 0.0
    vd = (ms.airspeed.value(t + eps) - v) / eps if ms.airspeed.kind != "steps" else 0.0
    return LongitudinalReference(h, hd, 0.0, 0.0, 0.0, v, vd, 0.0, 0.0)
