"""Small message types that the blocks of one control tick exchange (SI units, radians).

The plant adapter produces :class:`Measurement` (what sensors and air data
give the autopilot) and, kept apart, :class:`Truth` (what only logging and
tests may see).  The autopilot consumes a measurement and a :class:`Setpoint`
and returns a :class:`Command`.

The per-tick messages are slotted dataclasses but not frozen: a frozen
dataclass costs about four times as much to build (``object.__setattr__`` per
field), and one is built every millisecond.  Treat them as immutable: nobody
mutates a message after building it; make a new one (``dataclasses.replace``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(slots=True)
class LongitudinalReference:
    """H_d (m) with four derivatives and V_d (m/s) with three, at one instant.

    A per-tick message: slotted, not frozen (see :mod:`autopilot.core.messages`); treat it as
    immutable.
    """

    h_m: float
    h_dot_mps: float
    h_ddot_mps2: float
    h_dddot_mps3: float
    h_d4_mps4: float
    v_mps: float
    v_dot_mps2: float
    v_ddot_mps3: float
    v_d3_mps4: float


@dataclass(slots=True)
class Measurement:
    """What the autopilot measures at one tick."""

    t_s: float  # simulated time
    h_m: float  # altitude above mean sea level
    v_mps: float  # true airspeed
    gamma_rad: float  # air-relative flight-path angle
    alpha_rad: float  # angle of attack
    q_radps: float  # body pitch rate
    throttle_pos: float  # δT, engine throttle position [0, 1]
    throttle_rate_ps: float  # δ̇T (1/s)
    theta_rad: float = 0.0  # pitch attitude
    phi_rad: float = 0.0  # roll attitude
    psi_rad: float = 0.0  # heading (true), 0 = north
    p_radps: float = 0.0  # body roll rate
    r_radps: float = 0.0  # body yaw rate
    beta_rad: float = 0.0  # sideslip
    rho_kgm3: float = 1.2682  # air density from air data
    lat_rad: float = 0.0  # geodetic latitude
    lon_rad: float = 0.0  # longitude
    vn_mps: float = 0.0  # ground velocity north
    ve_mps: float = 0.0  # ground velocity east
    vd_mps: float = 0.0  # ground velocity down
    h_ddot_mps2: float = math.nan  # vertical acceleration d²H/dt² (accelerometers)
    v_dot_mps2: float = math.nan  # airspeed rate dV/dt


@dataclass(slots=True)
class Truth:
    """Disturbance and fault truth (never given to the controller)."""

    wind_n_mps: float = 0.0  # wind towards north
    wind_e_mps: float = 0.0  # wind towards east
    wind_d_mps: float = 0.0  # wind towards down
    wind_along_mps: float = 0.0  # headwind along the track (airspeed − ground speed)
    elevator_eff: float = 1.0  # remaining elevator effectiveness
    throttle_eff: float = 1.0  # remaining throttle effectiveness
    gravity_mps2: float = 9.81  # local gravity used by the plant


@dataclass(slots=True)
class Command:
    """Actuator commands for one tick."""

    elevator_rad: float  # δe, positive trailing edge down
    throttle: float  # δt in [0, 1]
    aileron_rad: float = 0.0  # positive: right wing trailing edge up (roll right)
    rudder_rad: float = 0.0  # positive: trailing edge left (yaw left)


@dataclass(slots=True)
class Setpoint:
    """What the autopilot is asked to do at one tick.

    reference: the longitudinal reference H_d, V_d and their derivatives (SI), already
    shaped by the flight's :class:`~autopilot.guidance.ReferenceSource`;
    heading_rad: the heading to hold (rad, true, 0 = north), None = hold the wings level;
    bank_rad: a bank command (rad, > 0 right wing down) from navigation, flown in place of
    the heading (None: the heading or wings level).
    """

    reference: LongitudinalReference
    heading_rad: float | None = None
    bank_rad: float | None = None
