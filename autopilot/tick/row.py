"""The part of a logged row that is arithmetic, written once: the position north and east of
home (:func:`position_ne`) and the row's first :data:`ROW_HEAD` columns — state, reference,
position, commands, faults, wind, errors — from the measurement and raw-read arrays
(:func:`row_head`).  :meth:`autopilot.flight.loop.Flight.row` and
:meth:`autopilot.world.sim.Simulation.position_ne` call these, and a burst calls the same for
the rows it makes.  (The columns after them — the controller's diagnostics, the true
derivatives, the flags, the optional groups — are gathered, not computed.)
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from autopilot.core.frames import EARTH_R_M
from autopilot.core.units import FT_TO_M
from autopilot.tick import native as _native
from autopilot.tick.plant_terms import (
    M_ALPHA,
    M_GAM,
    M_H,
    M_LAT,
    M_LON,
    M_PHI,
    M_PSI,
    M_Q,
    M_THETA,
    M_THR,
    M_THRD,
    M_V,
)

Vec = NDArray[np.float64]

#: The row's columns :func:`row_head` fills: t, h, h_ref, v, v_ref, γ, α, q, θ, φ, ψ, x_n,
#: y_e, δT, δ̇T, δe, δt, δa, δr commanded, elevator and throttle effectiveness, headwind,
#: wind n, e, d, e_h, e_v (the first columns of :func:`autopilot.core.signals.flight_schema`).
ROW_HEAD = 27

_compile, COMPILED = _native.compiler()


@_compile
def position_ne(lat: float, lon: float, home_lat: float, home_lon: float,
                cos_home_lat: float) -> tuple[float, float]:
    """Position north and east of home (m) from latitude and longitude (rad): flat-earth
    about home on the planet's sphere (radius EARTH_R_M)."""
    return (lat - home_lat) * EARTH_R_M, (lon - home_lon) * EARTH_R_M * cos_home_lat


@_compile
def row_head(row: Vec, m: Vec, raw: Vec, t: float, h_ref: float, v_ref: float, de: float,
             dthr: float, da: float, dr: float, eff_e: float, eff_t: float, home_lat: float,
             home_lon: float, cos_home_lat: float) -> None:
    """The row's first :data:`ROW_HEAD` columns into ``row``: the state ``m`` (M_FIELDS) at t,
    the reference there (h_ref m, v_ref m/s), the command (δe, δt, δa, δr) of the tick that
    produced the state, the actuators' effectiveness, the wind from the raw reads ``raw``
    (JSBSim's, with the heading), the tracking errors."""
    f = FT_TO_M
    row[0], row[1], row[2], row[3], row[4] = t, m[M_H], h_ref, m[M_V], v_ref
    row[5], row[6], row[7], row[8], row[9], row[10] = (m[M_GAM], m[M_ALPHA], m[M_Q], m[M_THETA],
                                                       m[M_PHI], m[M_PSI])
    row[11], row[12] = position_ne(m[M_LAT], m[M_LON], home_lat, home_lon, cos_home_lat)
    row[13], row[14], row[15], row[16], row[17], row[18] = m[M_THR], m[M_THRD], de, dthr, da, dr
    wn, we, wd, psi = raw[6] * f, raw[7] * f, raw[8] * f, raw[15]
    row[19], row[20] = eff_e, eff_t
    row[21], row[22], row[23], row[24] = -(wn * math.cos(psi) + we * math.sin(psi)), wn, we, wd
    row[25], row[26] = m[M_H] - h_ref, m[M_V] - v_ref
