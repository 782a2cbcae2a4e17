"""The longitudinal reference of one tick, written once: :func:`reference_tick` advances a
reference's state vector (:data:`REF`) to a time and leaves H_d, its four derivatives, V_d and
its three there.  :class:`~autopilot.guidance.reference.ReferenceSource` (a flight's reference)
and :class:`~autopilot.guidance.shaping.PaperReference` call it tick by tick, and a burst
(:mod:`autopilot.tick.step`) calls it on the flight's own vector in place.

Modes (the vector's ``mode``):

- :data:`PAPER_EXACT` — the paper's printed profile (:func:`autopilot.model.profile.paper_altitude`,
  V_d = 25 m/s), stateless;
- :data:`PAPER_SMOOTHED` — that profile, looked ahead by each axis's ramp delay n/p, through the
  shaper (docs/model.md: the corners rounded, the ramps without lag);
- :data:`SCHEDULE` — the mission's altitude and airspeed schedules as given (a ramp's slope
  by a forward difference, a step's derivatives 0);
- :data:`SCHEDULE_SHAPED` — those schedules through the shaper;
- :data:`TARGET` — a held target (a ground station's setpoint, navigation's altitude and
  speed) through the shaper.

The shaper is one :func:`autopilot.tick.kernel.shaper_axis_step` per axis (H: order 5, V:
order 4) with the discretisation ``phi``/``gamma`` of the step's dt, which the caller computes
(:func:`autopilot.guidance.shaping.discretisation`).  A schedule (:data:`SCHED_HEAD` +
2 × points) is [kind, number of points, t₀, v₀, t₁, v₁, …]: kind :data:`STEPS` holds each value
until the next point, :data:`LINEAR` interpolates; both hold the first value before the first
point and the last after the last.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from autopilot.model.profile import PAPER_V_MPS, paper_altitude
from autopilot.tick import native as _native
from autopilot.tick.kernel import Layout, shaper_axis_step

Vec = NDArray[np.float64]

_compile, COMPILED = _native.compiler()

#: The orders of the two shaped axes: H_d with four derivatives, V_d with three.
H_ORDER, V_ORDER = 5, 4
#: The reference's nine values, in the order of
#: :class:`~autopilot.core.messages.LongitudinalReference`: H_d, Ḣ_d, Ḧ_d, H_d⁽³⁾, H_d⁽⁴⁾ (m,
#: m/s, …), V_d, V̇_d, V̈_d, V_d⁽³⁾ (m/s, m/s², …).
REF_VALUES = 9
#: A reference's state: its mode, the time of its last value (s), the held target (m, m/s),
#: each axis's rate-limited input r and outputs y, y′, … (H: 5, V: 4), each axis's ramp delay
#: n/p (s) and rate limit (m/s, m/s²), the values now (``out``) and at the tick before
#: (``prev``), and scratch for a step.
REF = Layout("reference", (
    ("mode", 1), ("t_s", 1), ("h_target_m", 1), ("v_target_mps", 1),
    ("h_r", 1), ("h_y", H_ORDER), ("v_r", 1), ("v_y", V_ORDER),
    ("h_delay_s", 1), ("v_delay_s", 1), ("h_rate_limit", 1), ("v_rate_limit", 1),
    ("out", REF_VALUES), ("prev", REF_VALUES), ("scratch", H_ORDER),
))
R_MODE, R_T, R_HT, R_VT = REF["mode"], REF["t_s"], REF["h_target_m"], REF["v_target_mps"]
R_HR, R_HY, R_VR, R_VY = REF["h_r"], REF["h_y"], REF["v_r"], REF["v_y"]
R_HDELAY, R_VDELAY, R_HLIM, R_VLIM = (REF["h_delay_s"], REF["v_delay_s"],
                                      REF["h_rate_limit"], REF["v_rate_limit"])
R_OUT, R_PREV, R_SCRATCH = REF["out"], REF["prev"], REF["scratch"]

PAPER_EXACT, PAPER_SMOOTHED, SCHEDULE, SCHEDULE_SHAPED, TARGET = 0.0, 1.0, 2.0, 3.0, 4.0
#: A schedule's kinds, and its head: kind, number of points.
STEPS, LINEAR = 0.0, 1.0
SCHED_HEAD = 2
#: The forward difference of an unshaped ramp's slope (s).
SLOPE_EPS_S = 1e-6

_paper_altitude = _compile(paper_altitude)


@_compile
def schedule_value(sched: Vec, t_s: float) -> float:
    """A schedule's value at t_s (see the module docstring for the layout)."""
    n = int(sched[1])
    if t_s <= sched[SCHED_HEAD]:
        return sched[SCHED_HEAD + 1]
    for i in range(n - 1):
        j = SCHED_HEAD + 2 * i
        t1 = sched[j + 2]
        if t_s < t1:
            v0 = sched[j + 1]
            if sched[0] == STEPS:
                return v0
            t0 = sched[j]
            return v0 + (sched[j + 3] - v0) * (t_s - t0) / (t1 - t0)
    return sched[SCHED_HEAD + 2 * n - 1]


@_compile
def _shaped_step(st: Vec, h_target: float, v_target: float, dt: float, phi_h: NDArray[np.float64],
                 gamma_h: Vec, phi_v: NDArray[np.float64], gamma_v: Vec) -> None:
    """Both axes one step of dt towards (h_target, v_target); the outputs into ``out``."""
    y_new = st[R_SCRATCH:R_SCRATCH + H_ORDER]
    st[R_HR] = shaper_axis_step(st[R_HR], st[R_HY:R_HY + H_ORDER], h_target, dt, phi_h,
                                gamma_h, st[R_HLIM], y_new)
    st[R_HY:R_HY + H_ORDER] = y_new
    y_new = st[R_SCRATCH:R_SCRATCH + V_ORDER]
    st[R_VR] = shaper_axis_step(st[R_VR], st[R_VY:R_VY + V_ORDER], v_target, dt, phi_v,
                                gamma_v, st[R_VLIM], y_new)
    st[R_VY:R_VY + V_ORDER] = y_new


@_compile
def _shaper_out(st: Vec) -> None:
    st[R_OUT:R_OUT + H_ORDER] = st[R_HY:R_HY + H_ORDER]
    st[R_OUT + H_ORDER:R_OUT + REF_VALUES] = st[R_VY:R_VY + V_ORDER]


@_compile
def reference_tick(st: Vec, sched_h: Vec, sched_v: Vec, phi_h: NDArray[np.float64],
                   gamma_h: Vec, phi_v: NDArray[np.float64], gamma_v: Vec, t_s: float,
                   dt_s: float) -> None:
    """The reference at t_s into ``st[out]`` (the values before it into ``st[prev]``).

    ``dt_s`` > 0 advances a shaped mode by one step of dt_s (``phi``/``gamma`` are its
    discretisation); ``dt_s`` = 0 leaves the shaper where it is and reports its output.
    PAPER_SMOOTHED steps only when t_s is past its last time.  Inputs are not checked here
    (:class:`~autopilot.guidance.reference.ReferenceSource` checks what it is given).
    """
    st[R_PREV:R_PREV + REF_VALUES] = st[R_OUT:R_OUT + REF_VALUES]
    mode = st[R_MODE]
    o = R_OUT
    if mode == PAPER_EXACT:
        h, hd = _paper_altitude(t_s)
        st[o], st[o + 1], st[o + 2], st[o + 3], st[o + 4] = h, hd, 0.0, 0.0, 0.0
        st[o + 5], st[o + 6], st[o + 7], st[o + 8] = PAPER_V_MPS, 0.0, 0.0, 0.0
        st[R_T] = t_s
        return
    if mode == SCHEDULE:
        h = schedule_value(sched_h, t_s)
        v = schedule_value(sched_v, t_s)
        hd = vd = 0.0
        if sched_h[0] != STEPS:
            hd = (schedule_value(sched_h, t_s + SLOPE_EPS_S) - h) / SLOPE_EPS_S
        if sched_v[0] != STEPS:
            vd = (schedule_value(sched_v, t_s + SLOPE_EPS_S) - v) / SLOPE_EPS_S
        st[o], st[o + 1], st[o + 2], st[o + 3], st[o + 4] = h, hd, 0.0, 0.0, 0.0
        st[o + 5], st[o + 6], st[o + 7], st[o + 8] = v, vd, 0.0, 0.0
        st[R_T] = t_s
        return
    if dt_s > 0.0 and not (mode == PAPER_SMOOTHED and t_s <= st[R_T]):
        if mode == PAPER_SMOOTHED:
            h_target = _paper_altitude(t_s + st[R_HDELAY])[0]
            v_target = PAPER_V_MPS
        elif mode == SCHEDULE_SHAPED:
            h_target = schedule_value(sched_h, t_s)
            v_target = schedule_value(sched_v, t_s)
        else:
            h_target, v_target = st[R_HT], st[R_VT]
        _shaped_step(st, h_target, v_target, dt_s, phi_h, gamma_h, phi_v, gamma_v)
        st[R_T] = t_s
    _shaper_out(st)
