"""The longitudinal reference of a flight: the mission's schedule (the paper's profile or
shaped steps), or a held ground-station target reached through the shaper."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from autopilot.core.messages import LongitudinalReference
from autopilot.guidance.shaping import ShaperParams, discretisation, load_shaper, paper_profile
from autopilot.tick.reference import (
    LINEAR,
    PAPER_EXACT,
    PAPER_SMOOTHED,
    R_HT,
    R_MODE,
    R_OUT,
    R_PREV,
    R_VT,
    REF,
    REF_VALUES,
    SCHED_HEAD,
    SCHEDULE,
    SCHEDULE_SHAPED,
    STEPS,
    TARGET,
    reference_tick,
    schedule_value,
)


@dataclass(frozen=True, slots=True)
class Schedule:
    """A command schedule: ``kind`` 'piecewise-linear' or 'steps' over (t_s, value) points
    (times increasing; validated where it is read, :mod:`autopilot.mission.mission`)."""

    kind: str
    points: tuple[tuple[float, float], ...]
    #: The schedule as :func:`autopilot.tick.reference.schedule_value` reads it.
    vector: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        v = np.array([STEPS if self.kind == "steps" else LINEAR, float(len(self.points)),
                      *(x for pt in self.points for x in pt)], dtype=float)
        v.flags.writeable = False
        object.__setattr__(self, "vector", v)

    def value(self, t_s: float) -> float:
        """The scheduled value at time t_s (held before the first and after the last point)."""
        return float(schedule_value(self.vector, t_s))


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

    The reference is a state vector (:data:`autopilot.tick.reference.REF`, :attr:`state`)
    that :func:`~autopilot.tick.reference.reference_tick` advances, here tick by tick and in a
    burst in place.  ``set_target`` replaces the schedule by a held target (a ground station's
    setpoint); the shaper then takes the reference there within its limits.
    """

    def __init__(self, spec: ReferenceSpec, h0_m: float, v0_mps: float,
                 shaper: ShaperParams | None = None) -> None:
        self.spec = spec
        self._params = shaper or ShaperParams()
        self._axes = (self._params.altitude_axis(), self._params.airspeed_axis())
        #: The reference's state: ``reference_tick`` advances it (a burst, in place).
        self.state = np.zeros(REF.size)
        none = np.zeros(SCHED_HEAD + 2)
        none[1] = 1.0
        #: The schedules as vectors (a one-point dummy for a paper reference).
        self.sched_h = spec.altitude.vector if spec.altitude is not None else none
        self.sched_v = spec.airspeed.vector if spec.airspeed is not None else none
        self._target: tuple[float, float] | None = None
        st = self.state
        if spec.kind == "paper":
            st[R_MODE] = PAPER_SMOOTHED if spec.shaped else PAPER_EXACT
            if spec.shaped:
                p0 = paper_profile(0.0)
                load_shaper(st, self._params, p0.h_m, p0.v_mps, p0.h_dot_mps, 0.0)
        elif spec.shaped:
            st[R_MODE] = SCHEDULE_SHAPED
            load_shaper(st, self._params, h0_m, v0_mps)
        else:
            st[R_MODE] = SCHEDULE
        self._dt = math.nan
        self._disc = self.discretisation(1.0)
        self._last: LongitudinalReference | None = None

    def discretisation(self, dt_s: float) -> tuple[NDArray[np.float64], ...]:
        """(Φ_H, Γ_H, Φ_V, Γ_V) of a step of dt_s > 0 (:func:`~autopilot.guidance.shaping.
        discretisation`)."""
        h_cfg, v_cfg = self._axes
        return (*discretisation(h_cfg, dt_s), *discretisation(v_cfg, dt_s))

    def set_target(self, h_m: float | None, v_mps: float | None) -> None:
        """Hold (h, v) from now on, reached through the shaper (None keeps the current one)."""
        base = self._last or self.sample(0.0, 0.0)
        held = self._target or (base.h_m, base.v_mps)
        st = self.state
        if self._target is None and st[R_MODE] != SCHEDULE_SHAPED:
            # the first ground-station target: start the shaper where the reference is now
            load_shaper(st, self._params, base.h_m, base.v_mps, base.h_dot_mps,
                        base.v_dot_mps2)
        self._target = (h_m if h_m is not None else held[0],
                        v_mps if v_mps is not None else held[1])
        st[R_MODE] = TARGET
        st[R_HT], st[R_VT] = self._target

    @property
    def target(self) -> tuple[float, float] | None:
        """The held ground-station target, if any."""
        return self._target

    @property
    def is_paper_exact(self) -> bool:
        """Whether this is the paper's printed profile (no target, no shaping)."""
        return bool(self.state[R_MODE] == PAPER_EXACT)

    def sample(self, t_s: float, dt_s: float) -> LongitudinalReference:
        """The reference at t_s (called once per tick, t increasing; dt_s > 0 steps the
        shaper by dt_s, 0 reads it)."""
        if dt_s > 0.0 and dt_s != self._dt:
            self._disc = self.discretisation(dt_s)
            self._dt = dt_s
        phi_h, g_h, phi_v, g_v = self._disc
        reference_tick(self.state, self.sched_h, self.sched_v, phi_h, g_h, phi_v, g_v, t_s,
                       dt_s)
        ref = self._last = self.current()
        return ref

    def advanced(self) -> LongitudinalReference:
        """The state was advanced in place (by a burst): its reference, now the last sample."""
        ref = self._last = self.current()
        return ref

    def current(self) -> LongitudinalReference:
        """The reference the state holds now (of the last sample, or of a burst's last tick)."""
        return LongitudinalReference(*self.state[R_OUT:R_OUT + REF_VALUES].tolist())

    def previous(self) -> LongitudinalReference:
        """The reference of the sample before the last one."""
        return LongitudinalReference(*self.state[R_PREV:R_PREV + REF_VALUES].tolist())
