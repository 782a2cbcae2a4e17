"""The longitudinal reference of a flight: the mission's schedule (the paper's profile or
shaped steps), or a held ground-station target reached through the shaper."""

from __future__ import annotations

from autopilot.control.reference import (
    LongitudinalReference,
    LongitudinalShaper,
    PaperReference,
    ShaperParams,
)
from autopilot.mission import Mission


class ReferenceSource:
    """H_d, V_d and derivatives for a mission, or for ground-station targets.

    ``set_target`` replaces the schedule by a held target (a ground station's
    setpoint); the shaper then takes the reference there within its limits.
    """

    def __init__(self, mission: Mission, h0_m: float, v0_mps: float,
                 shaper: ShaperParams | None = None) -> None:
        self.mission = mission
        self._paper: PaperReference | None = None
        self._shaper: LongitudinalShaper | None = None
        self._target: tuple[float, float] | None = None
        self._params = shaper or ShaperParams()
        if mission.reference_kind == "paper":
            self._paper = PaperReference("paper-smoothed" if mission.shaped else "paper-exact",
                                         self._params)
        else:
            self._shaper = LongitudinalShaper(self._params, h0_m, v0_mps)
        self._last: LongitudinalReference | None = None

    def set_target(self, h_m: float | None, v_mps: float | None) -> None:
        """Hold (h, v) from now on, reached through the shaper (None keeps the current one)."""
        base = self._last or self.sample(0.0, 0.0)
        held = self._target or (base.h_m, base.v_mps)
        if self._target is None and (self._shaper is None or not self.mission.shaped):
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
        elif self._target is None and not self.mission.shaped:
            ref = _unshaped(self.mission, t_s)
        else:
            assert self._shaper is not None
            if self._target is not None:
                h_t, v_t = self._target
            else:
                ms = self.mission
                assert ms.altitude is not None and ms.airspeed is not None
                h_t, v_t = ms.altitude.value(t_s), ms.airspeed.value(t_s)
            ref = self._shaper.update(h_t, v_t, dt_s) if dt_s > 0.0 else self._shaper.output()
        self._last = ref
        return ref


def _unshaped(ms: Mission, t: float) -> LongitudinalReference:
    assert ms.altitude is not None and ms.airspeed is not None
    h, v = ms.altitude.value(t), ms.airspeed.value(t)
    eps = 1e-6
    hd = (ms.altitude.value(t + eps) - h) / eps if ms.altitude.kind != "steps" else 0.0
    vd = (ms.airspeed.value(t + eps) - v) / eps if ms.airspeed.kind != "steps" else 0.0
    return LongitudinalReference(h, hd, 0.0, 0.0, 0.0, v, vd, 0.0, 0.0)
