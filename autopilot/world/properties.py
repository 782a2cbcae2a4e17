"""Catalogue of the JSBSim properties flywing reads and writes, with their units.

Everything that crosses into JSBSim is named here once; the plant adapter
converts to SI at this edge (JSBSim works in feet, slugs, pounds and Rankine).
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.core.units import FT_TO_M, M_TO_FT, RANKINE_PER_KELVIN, SLUGFT3_TO_KGM3

__all__ = ["FT_TO_M", "M_TO_FT", "RANKINE_PER_KELVIN", "SLUGFT3_TO_KGM3"]



@dataclass(frozen=True, slots=True)
class Prop:
    """A JSBSim property: its name, unit, and whether flywing writes it."""

    name: str
    unit: str
    writable: bool = False
    doc: str = ""


# --- inputs written by the plant adapter ------------------------------------
ELEVATOR_CMD = Prop("fcs/elevator-cmd-rad", "rad", True, "elevator command, + trailing edge down")
THROTTLE_CMD = Prop("fcs/throttle-cmd-norm", "-", True, "throttle command dt, [0, 1]")
AILERON_CMD = Prop("fcs/aileron-cmd-rad", "rad", True, "aileron command, + rolls right")
RUDDER_CMD = Prop("fcs/rudder-cmd-rad", "rad", True, "rudder command, + yaws left")
ELEVATOR_EFF = Prop("fcs/elevator-effectiveness", "-", True, "1 healthy, 0.8 = 20 % loss")
THROTTLE_EFF = Prop("fcs/throttle-effectiveness", "-", True, "1 healthy, 0.8 = 20 % loss")
INDUCED_DRAG_K = Prop("aero/flywing/induced-drag-k", "-", True, "CD = cd0 + CL^2/k")
PROP_AREA = Prop("propulsion/flywing/prop-area-m2", "m2", True, "propeller disc area Sp")
CL_ALPHA = Prop("aero/flywing/cl-alpha", "1/rad", True, "lift slope CL_alpha")
CD0 = Prop("aero/flywing/cd0", "-", True, "zero-lift drag coefficient")
CM0 = Prop("aero/flywing/cm0", "-", True, "pitch moment at zero alpha and elevator")
CM_ALPHA = Prop("aero/flywing/cm-alpha", "1/rad", True, "pitch stiffness Cm_alpha")
CM_DE = Prop("aero/flywing/cm-de", "1/rad", True, "elevator power Cm_de")
K_MOTOR = Prop("propulsion/flywing/k-motor-mps", "m/s", True, "motor constant KT")
LAG_ZETA = Prop("fcs/flywing/throttle-lag-zeta", "-", True, "throttle lag damping ratio")
LAG_WN = Prop("fcs/flywing/throttle-lag-wn-rad_sec", "rad/s", True, "throttle lag natural freq.")
WIND_N = Prop("atmosphere/wind-north-fps", "ft/s", True, "steady wind towards north")
WIND_E = Prop("atmosphere/wind-east-fps", "ft/s", True, "steady wind towards east")
WIND_D = Prop("atmosphere/wind-down-fps", "ft/s", True, "steady wind towards down")
DELTA_T = Prop("atmosphere/delta-T", "degR", True, "temperature offset of the standard atmosphere")
TURB_TYPE = Prop("atmosphere/turb-type", "-", True, "0 none, 3 Milspec Dryden, 4 Tustin")
TURB_W20 = Prop("atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps", "ft/s", True)
TURB_SEVERITY = Prop("atmosphere/turbulence/milspec/severity", "-", True, "0..7")

# --- states read back (throttle states are also written at reset) -----------
THROTTLE_POS = Prop("fcs/throttle-pos-norm", "-", True, "engine throttle position dT")
THROTTLE_RATE = Prop("fcs/throttle-rate-norm_sec", "1/s", True, "dT rate")
THROTTLE_ACCEL = Prop("fcs/throttle-accel-norm_sec2", "1/s^2", False, "dT'' at frame start")
ELEVATOR_POS = Prop("fcs/elevator-pos-rad", "rad")
AILERON_POS = Prop("fcs/aileron-pos-rad", "rad")
RUDDER_POS = Prop("fcs/rudder-pos-rad", "rad")
THRUST_N = Prop("propulsion/flywing/thrust-n", "N")
H_SL = Prop("position/h-sl-ft", "ft")
LAT = Prop("position/lat-geod-rad", "rad")
LON = Prop("position/long-gc-rad", "rad")
VT = Prop("velocities/vt-fps", "ft/s", doc="true airspeed")
VN = Prop("velocities/v-north-fps", "ft/s")
VE = Prop("velocities/v-east-fps", "ft/s")
VD = Prop("velocities/v-down-fps", "ft/s")
ALPHA = Prop("aero/alpha-rad", "rad")
BETA = Prop("aero/beta-rad", "rad")
P = Prop("velocities/p-rad_sec", "rad/s")
Q = Prop("velocities/q-rad_sec", "rad/s")
R = Prop("velocities/r-rad_sec", "rad/s")
PHI = Prop("attitude/phi-rad", "rad")
THETA = Prop("attitude/theta-rad", "rad")
PSI = Prop("attitude/psi-rad", "rad")
RHO = Prop("atmosphere/rho-slugs_ft3", "slug/ft^3")
TOTAL_WIND_N = Prop("atmosphere/total-wind-north-fps", "ft/s", doc="steady + turbulence")
TOTAL_WIND_E = Prop("atmosphere/total-wind-east-fps", "ft/s")
TOTAL_WIND_D = Prop("atmosphere/total-wind-down-fps", "ft/s")
GRAVITY = Prop("accelerations/gravity-ft_sec2", "ft/s^2")
ACC_PILOT_X = Prop("accelerations/a-pilot-x-ft_sec2", "ft/s^2", doc="specific force, body x")
ACC_PILOT_Y = Prop("accelerations/a-pilot-y-ft_sec2", "ft/s^2", doc="specific force, body y")
ACC_PILOT_Z = Prop("accelerations/a-pilot-z-ft_sec2", "ft/s^2", doc="specific force, body z")
SIM_TIME = Prop("simulation/sim-time-sec", "s")

# --- initial conditions ------------------------------------------------------
IC_H_SL = Prop("ic/h-sl-ft", "ft", True)
IC_VT = Prop("ic/vt-fps", "ft/s", True)
IC_GAMMA = Prop("ic/gamma-rad", "rad", True)
IC_ALPHA = Prop("ic/alpha-rad", "rad", True)
IC_BETA = Prop("ic/beta-rad", "rad", True)
IC_PHI = Prop("ic/phi-rad", "rad", True)
IC_PSI = Prop("ic/psi-true-rad", "rad", True)
IC_THETA = Prop("ic/theta-rad", "rad", True)
IC_U = Prop("ic/u-fps", "ft/s", True, "body-x ground velocity")
IC_V = Prop("ic/v-fps", "ft/s", True, "body-y ground velocity")
IC_W = Prop("ic/w-fps", "ft/s", True, "body-z ground velocity")
IC_Q = Prop("ic/q-rad_sec", "rad/s", True)
IC_P = Prop("ic/p-rad_sec", "rad/s", True)
IC_R = Prop("ic/r-rad_sec", "rad/s", True)
IC_LAT = Prop("ic/lat-geod-rad", "rad", True)
IC_LON = Prop("ic/long-gc-rad", "rad", True)
IC_TERRAIN = Prop("ic/terrain-elevation-ft", "ft", True)
