"""Every tunable parameter declared once, with its metadata — as ArduPilot keeps
``@Param/@Units/@Range`` beside each of its parameters.

A :class:`Param` carries the name a ground station sees (≤ 16 characters, the
MAVLink limit), its unit, its allowed range, the flywing default and the
paper-exact value, and a description.  From these declarations come:

* the MAVLink parameter list (PARAM_VALUE) and the checks of PARAM_SET,
* the checks of a mission's ``[controller]`` overrides,
* the validation messages ("L_OH must be in (0, 1e+06] m/s^5, got -1"),
* the parameter tables of ``docs/parameters.md`` (``python tools/gen_docs.py``;
  a test fails when the file drifts from the code).

The controllers declare their own parameters (:mod:`autopilot.controllers`);
this module holds the type, the checks and the vehicle-level parameters.
A parameter's range is a first check; the controller's own records still
apply their rules (a Hurwitz condition, an exponent bound) when built.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass

#: MAVLink's PARAM_VALUE carries names of at most 16 characters.
NAME_MAX = 16


@dataclass(frozen=True, slots=True)
class Param:
    """One tunable value.

    lo, hi: the allowed range; ``lo_open`` excludes ``lo`` itself ("> 0").
    default: flywing's default value; paper: the paper-exact configuration's
    value (None where the paper has no such parameter).  ``none_value``: a
    value that switches the feature off (e.g. 0 = no controller-side limit),
    accepted outside the range.
    """

    name: str
    unit: str
    lo: float
    hi: float
    default: float
    description: str
    paper: float | None = None
    lo_open: bool = False
    none_value: float | None = None
    group: str = ""

    def __post_init__(self) -> None:
        if not (0 < len(self.name) <= NAME_MAX and self.name.isascii()
                and self.name.replace("_", "").isalnum() and self.name.upper() == self.name):
            raise ValueError(f"parameter name {self.name!r}: upper-case ASCII, ≤ {NAME_MAX} "
                             "characters")
        if not self.lo < self.hi:
            raise ValueError(f"{self.name}: need lo < hi, got {self.lo}, {self.hi}")
        for label, v in (("default", self.default), ("paper", self.paper)):
            if v is not None and self.problem(v) is not None:
                raise ValueError(f"{self.name}: {label} value {v} outside its own range")

    @property
    def range_text(self) -> str:
        """The range in interval notation, e.g. ``(0, 1e+06]``."""
        text = f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]"
        if self.none_value is not None:
            text += f" or {self.none_value:g} (none)"
        return text

    def problem(self, value: float) -> str | None:
        """None if ``value`` is allowed, else what is wrong with it (one line)."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"must be a number, got {value!r}"
        if not math.isfinite(value):
            return f"must be a finite number, got {value!r}"
        if self.none_value is not None and value == self.none_value:
            return None
        below = value <= self.lo if self.lo_open else value < self.lo
        if below or value > self.hi:
            unit = f" {self.unit}" if self.unit not in ("", "1") else ""
            return f"must be in {self.range_text}{unit}, got {value:g}"
        return None

    def check(self, value: float) -> float:
        """``value`` as a float, or ValueError naming the parameter, its range and unit."""
        msg = self.problem(value)
        if msg is not None:
            raise ValueError(f"{self.name} {msg}")
        return float(value)


class ParamTable:
    """An ordered set of parameters, looked up by name."""

    def __init__(self, params: Iterable[Param]) -> None:
        self.params: tuple[Param, ...] = tuple(params)
        self._by_name: dict[str, Param] = {}
        for p in self.params:
            if p.name in self._by_name:
                raise ValueError(f"parameter {p.name} declared twice")
            self._by_name[p.name] = p

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __iter__(self) -> Iterator[Param]:
        return iter(self.params)

    def __len__(self) -> int:
        return len(self.params)

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names in declaration order."""
        return tuple(p.name for p in self.params)

    def get(self, name: str) -> Param:
        """The parameter called ``name`` (KeyError saying which names exist)."""
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"unknown parameter {name!r}; known: {', '.join(self.names)}") from None

    def check(self, values: Mapping[str, float]) -> dict[str, float]:
        """Every value checked against its range; ValueError names the first bad one."""
        unknown = sorted(set(values) - set(self._by_name))
        if unknown:
            raise ValueError(f"unknown parameter(s) {unknown}; known: {sorted(self._by_name)}")
        return {k: self._by_name[k].check(v) for k, v in values.items()}

    def markdown(self) -> str:
        """The table as Markdown: name, unit, range, default, paper-exact, description."""
        lines = ["| name | unit | range | default | paper-exact | description |",
                 "|---|---|---|---|---|---|"]
        for p in self.params:
            paper = "—" if p.paper is None else f"{p.paper:g}"
            lines.append(f"| `{p.name}` | {p.unit or '—'} | {p.range_text} | {p.default:g} | "
                         f"{paper} | {p.description} |")
        return "\n".join(lines) + "\n"


#: What a ground station may ask for: the setpoint envelope (the vehicle's, not a controller's).
ENVELOPE_PARAMS = ParamTable((
    Param("ENV_ALT_MIN_M", "m", 5.0, 4000.0, 20.0,
          "lowest altitude setpoint above home a ground station may send", paper=20.0,
          group="envelope"),
    Param("ENV_ALT_MAX_M", "m", 5.0, 4000.0, 1000.0,
          "highest altitude setpoint above home a ground station may send", paper=1000.0,
          group="envelope"),
    Param("ENV_SPD_MIN", "m/s", 15.0, 45.0, 18.0,
          "lowest airspeed setpoint (stall margin)", paper=18.0, group="envelope"),
    Param("ENV_SPD_MAX", "m/s", 15.0, 45.0, 35.0,
          "highest airspeed setpoint (structural limit)", paper=35.0, group="envelope"),
))


#: Navigation (L1 guidance, waypoints, loiter, RTL): ArduPlane's names where it has one.
NAV_PARAMS = ParamTable((
    Param("NAVL1_PERIOD", "s", 1.0, 60.0, 15.0,
          "L1 period: the undamped period of the path-capture motion (shorter: tighter)",
          group="navigation"),
    Param("NAVL1_DAMPING", "1", 0.6, 1.0, 0.75,
          "L1 damping ratio of the path-capture motion", group="navigation"),
    Param("ROLL_LIMIT_DEG", "deg", 5.0, 60.0, 35.0,
          "largest bank angle navigation commands", group="navigation"),
    Param("WP_RADIUS", "m", 1.0, 1000.0, 90.0,
          "waypoint acceptance radius when an item gives none; the turn onto the next leg "
          "starts there (less before a turn under 90 deg)", group="navigation"),
    Param("WP_LOITER_RAD", "m", 10.0, 5000.0, 110.0,
          "loiter radius when an item gives none (clockwise; 110 m is a 30 deg bank at "
          "25 m/s)", group="navigation"),
    Param("RTL_ALTITUDE", "m", 20.0, 4000.0, 100.0,
          "altitude above home RTL returns at (-1: keep the altitude target)",
          none_value=-1.0, group="navigation"),
    Param("NAV_ALT_TOL", "m", 0.5, 100.0, 5.0,
          "loiter_to_alt is done within this distance of its altitude, a takeoff this far "
          "below it", group="navigation"),
    Param("RALLY_LIMIT_KM", "km", 0.0, 1000.0, 5.0,
          "RTL goes to the nearest rally point only when it is closer than this; else home "
          "(0: any distance)", group="navigation"),
    Param("RALLY_INCL_HOME", "1", 0.0, 1.0, 0.0,
          "1: home counts as a rally point when RTL looks for the nearest", group="navigation"),
))


#: The simulation's own, set live in ``flywing serve`` (ArduPilot SITL's names where it has
#: one): each change is a fault from that moment, as a mission file's [[fault]] or
#: [[sensor_fault]] would schedule it (autopilot/world/failures.py).
SIM_PARAMS = ParamTable((
    Param("SIM_GPS_DISABLE", "1", 0.0, 1.0, 0.0,
          "1: the GPS gives no fix from now on (a GPS dropout); 0: it is back (needs the "
          "realistic sensors)", group="simulation"),
    Param("SIM_ARSPD_FAIL", "1", 0.0, 1.0, 0.0,
          "1: the pitot reading freezes from now on (blocked; ArduPilot's value is the speed "
          "its failed sensor reads, here a flag); 0: it reads again", group="simulation"),
    Param("SIM_GPS_GLITCH_N", "m", -10000.0, 10000.0, 0.0,
          "the GPS fixes off by this much north from now on (with SIM_GPS_GLITCH_E; both 0: "
          "no glitch; ArduPilot's _X/_Y are degrees, these metres)", group="simulation"),
    Param("SIM_GPS_GLITCH_E", "m", -10000.0, 10000.0, 0.0,
          "the GPS fixes off by this much east from now on (see SIM_GPS_GLITCH_N)",
          group="simulation"),
    Param("SIM_ARSPD_FAILP", "Pa", 0.0, 10000.0, 0.0,
          "> 0: the pitot reads this differential pressure from now on (a [[sensor_fault]] "
          "pitot_blocked with pressure_pa); 0: it reads again", group="simulation"),
    Param("SIM_ENGINE_MUL", "1", 0.0, 1.0, 1.0,
          "the motor's effectiveness from now on (ArduPilot SITL's engine-failure thrust "
          "scaler; here the throttle's effectiveness, as a [[fault]] surface 'throttle')",
          group="simulation"),
    Param("SIM_ELEV_EFF", "1", 0.0, 1.0, 1.0,
          "the elevator's effectiveness from now on (flywing's; a [[fault]] surface "
          "'elevator')", group="simulation"),
    Param("SIM_NOISE_SCALE", "1", 0.0, 10.0, 1.0,
          "every sensor's noise σ and random walk times this from now on (on top of the "
          "mission's noise_scale; a [[sensor_fault]] noise_scale; flywing's)",
          group="simulation"),
    Param("SIM_WIND_SPD", "m/s", 0.0, 15.0, 0.0,
          "the steady wind's speed from now on (a [[wind]] step to it; the along-path "
          "headwind, sines and turbulence are not counted)", group="simulation"),
    Param("SIM_WIND_DIR", "deg", 0.0, 360.0, 0.0,
          "the direction the steady wind blows from, from now on (0 north, 90 east)",
          group="simulation"),
    Param("SIM_WIND_TURB", "1", 0.0, 7.0, 0.0,
          "turbulence from now on: JSBSim's Milspec severity 0 (none) … 7, with SIM_WIND_SPD "
          "as its wind at 6 m (a [[wind]] turbulence; ArduPilot's is an amplitude in m/s)",
          group="simulation"),
))


#: The geofence and the GPS-loss failsafe (ArduPlane's names where it has one; docs/failsafes.md).
FAILSAFE_PARAMS = ParamTable((
    Param("FENCE_ENABLE", "1", 0.0, 1.0, 0.0,
          "1: the geofence is checked every tick (also MAV_CMD_DO_FENCE_ENABLE)",
          group="failsafe"),
    Param("FENCE_TYPE", "1", 0.0, 15.0, 4.0,
          "the fence's checks, bits: 1 highest altitude, 2 circle about home, 4 the "
          "uploaded polygons and circles, 8 lowest altitude (ArduPlane's default: 4)",
          group="failsafe"),
    Param("FENCE_ACTION", "1", 0.0, 7.0, 1.0,
          "on a breach: 0 report only, 1 RTL (to the nearest rally point, else home), 6 "
          "GUIDED to the fence's return point, 7 the same (the throttle is the autopilot's "
          "here)", group="failsafe"),
    Param("FENCE_ALT_MAX", "m", 10.0, 4000.0, 100.0,
          "the fence's highest altitude above home", group="failsafe"),
    Param("FENCE_ALT_MIN", "m", -100.0, 4000.0, -10.0,
          "the fence's lowest altitude above home", group="failsafe"),
    Param("FENCE_RADIUS", "m", 30.0, 100000.0, 300.0,
          "the radius of the fence's circle about home", group="failsafe"),
    Param("FENCE_RET_ALT", "m", 0.0, 4000.0, 0.0,
          "the altitude above home a GUIDED fence return flies at (0: halfway between "
          "FENCE_ALT_MIN and FENCE_ALT_MAX)", group="failsafe"),
    Param("FENCE_RET_RALLY", "1", 0.0, 1.0, 0.0,
          "1: a GUIDED fence return goes to the nearest rally point instead of the return "
          "point", group="failsafe"),
    Param("FS_GPS_TIMEOUT", "s", 5.0, 3600.0, 90.0,
          "seconds without a GPS fix (dead reckoning) before RTL; 0: never (flywing's: "
          "ArduPlane dead-reckons without a time limit)", none_value=0.0, group="failsafe"),
))


#: The battery and its monitor's failsafes (ArduPilot's AP_BattMonitor names and units;
#: docs/battery.md).  BATT_CAPACITY is the simulated pack's capacity and the monitor's.
BATTERY_PARAMS = ParamTable((
    Param("BATT_CAPACITY", "mAh", 100.0, 1_000_000.0, 16000.0,
          "the pack's capacity (the simulated pack's and the monitor's)", group="battery"),
    Param("BATT_LOW_VOLT", "V", 0.0, 100.0, 21.6,
          "below this (for BATT_LOW_TIMER) the battery is low; 0: no voltage check (default "
          "3.6 V a cell of the 6S pack)", group="battery"),
    Param("BATT_LOW_MAH", "mAh", 0.0, 1_000_000.0, 3200.0,
          "less than this left and the battery is low; 0: no capacity check (default 20 % "
          "of the pack; ArduPilot's: 0)", group="battery"),
    Param("BATT_CRT_VOLT", "V", 0.0, 100.0, 20.4,
          "below this (for BATT_LOW_TIMER) the battery is critical; 0: no voltage check "
          "(default 3.4 V a cell)", group="battery"),
    Param("BATT_CRT_MAH", "mAh", 0.0, 1_000_000.0, 1600.0,
          "less than this left and the battery is critical; 0: no capacity check (default "
          "10 %; ArduPilot's: 0)", group="battery"),
    Param("BATT_LOW_TIMER", "s", 0.0, 120.0, 10.0,
          "how long the voltage must stay below a threshold before it counts",
          group="battery"),
    Param("BATT_FS_VOLTSRC", "1", 0.0, 1.0, 0.0,
          "the voltage the thresholds are checked on: 0 the terminal voltage, 1 the "
          "resting voltage (sag compensated)", group="battery"),
    Param("BATT_FS_LOW_ACT", "1", 0.0, 1.0, 1.0,
          "on a low battery: 0 report only, 1 RTL (ArduPlane's 2 Land needs a landing, not "
          "built yet; its default is 0)", group="battery"),
    Param("BATT_FS_CRT_ACT", "1", 0.0, 1.0, 1.0,
          "on a critical battery: 0 report only, 1 RTL (as BATT_FS_LOW_ACT)",
          group="battery"),
))
