"""Wiring between a :class:`~autopilot.flight.loop.Flight` and the MAVLink bridge.

``flywing serve`` flies until stopped, paced to the wall clock, where ground
stations send it: altitude/airspeed setpoints, missions, go-to points, loiter
and RTL (the flight's :class:`~autopilot.guidance.navigator.Navigator` flies
them); ``flywing fly --mavlink`` streams the same telemetry during a scripted
run (where commands are refused: the mission is in charge).  The bridge only
sees plain data (:mod:`mavlink_bridge.types`); this module is the adapter: it
converts the bridge's items (lat/lon in radians, altitudes MSL) to the
navigator's (metres north/east of home) and its exceptions to refusals.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Literal, cast

import autopilot
from autopilot.core.messages import Command, Measurement
from autopilot.core.parameters import (
    BATTERY_PARAMS,
    ENVELOPE_PARAMS,
    FAILSAFE_PARAMS,
    NAV_PARAMS,
    SIM_PARAMS,
    Param,
)
from autopilot.core.paths import file_problem
from autopilot.core.signals import clean_row
from autopilot.flight.loop import EventLog, ExitStatus, Flight, run
from autopilot.guidance.fence import ACTION_REPORT, FenceZone
from autopilot.guidance.navigator import Navigator, with_params
from autopilot.guidance.navitems import NavItem, NavKind, latlon_to_ne
from autopilot.mission.mission import Mission, MissionError, load_mission, parse_mission
from autopilot.output.sinks.factory import announce, check_linger, linger, viewer_sinks
from autopilot.output.ulog import (
    FENCE,
    MISSION,
    RALLY,
    ListChange,
    ParamChange,
    ULogWriter,
    flight_lists,
    flight_ulog,
)
from autopilot.tick.battery import B_CAP, B_CELLS, B_ENERGY, B_I, B_LEVEL, B_USED, B_V
from autopilot.tick.fence import F_BREACHED, TYPE_ALT_MAX, TYPE_ALT_MIN
from autopilot.world.envelope import FlightEnvelope
from autopilot.world.failures import Failure, NotModelledError, mission_faults, mission_wind
from autopilot.world.scenario import Fault, WindTerm
from autopilot.world.sensors.suite import SensorFault
from mavlink_bridge import (
    DEFAULT_GCS_TIMEOUT_S,
    BatteryStatus,
    BridgeConfig,
    FailureRequest,
    FenceStatus,
    FenceZoneData,
    LogFiles,
    MavlinkBridge,
    MissionItem,
    ParamInfo,
    RallyPointData,
    Result,
    SetpointRequest,
    Severity,
    SimTruth,
    VehicleTelemetry,
    load_signing_key,
)

if TYPE_CHECKING:
    from autopilot.output.sinks.rerun_sink import FleetView

DEFAULT_ENDPOINT = "udpout:127.0.0.1:14550"
DEFAULT_CONTROLLER = "ccntsm-hsmo"
#: The bridge may tick every this many simulated seconds: twice the fastest stream
#: rate a ground station may ask for (50 Hz), so every message goes out on time, while a
#: 1 kHz flight does not pay for MAVLink 1000 times a second.  ``serve`` ticks it every
#: period (a command waits at most 10 ms); ``fly --mavlink`` only when something is due
#: and otherwise every STREAMER_POLL_S.
BRIDGE_PERIOD_S = 0.01
#: ``fly --mavlink`` (a scripted flight: setpoints are refused) ticks its bridge when something
#: is due and otherwise looks for ground-station requests this long (simulated) after its last
#: tick, or at the next BRIDGE_PERIOD_S when that tick read something (an exchange under way
#: goes at the bridge's pace).  So an idle link costs no tick besides the 10 Hz ATTITUDE's,
#: and a first request waits at most 0.1 s of simulated time.
STREAMER_POLL_S = 0.1
SIGNING_ENV = "FLYWING_MAVLINK_KEY"


#: MAVLink's FENCE_BREACH values (FENCE_STATUS.breach_type).
_FENCE_BREACH_MINALT, _FENCE_BREACH_MAXALT, _FENCE_BREACH_BOUNDARY = 1, 2, 3
#: SIM_* flags: the unit they fail, how (autopilot.world.failures), the sensor fault it is.
_SIM_FLAGS = {"SIM_GPS_DISABLE": ("gps", "off", "gps_dropout"),
              "SIM_ARSPD_FAIL": ("airspeed", "stuck", "pitot_blocked")}
#: SIM_GPS_GLITCH_N / _E: the GPS glitch's offset (m north, east).
_SIM_GLITCH = ("SIM_GPS_GLITCH_N", "SIM_GPS_GLITCH_E")
#: SIM_* effectiveness values: the surface of the [[fault]] they set.
_SIM_SURFACES = {"SIM_ENGINE_MUL": "throttle", "SIM_ELEV_EFF": "elevator"}
#: SIM_* wind values: the steady wind (a [[wind]] step to it) and the turbulence.
_SIM_WIND = ("SIM_WIND_SPD", "SIM_WIND_DIR", "SIM_WIND_TURB")


def _field(reason: str) -> str:
    """Which MAVLink item field a refusal's reason is about ("" if none in particular)."""
    r = reason.lower()
    if "jump" in r:
        return "param1"
    if "altitude" in r or "alt_msl" in r:
        return "alt"
    if "airspeed" in r or "speed" in r:
        return "param2"
    if "position" in r or "home" in r or "north" in r or "east" in r:
        return "lat"
    if "radius" in r:
        return "param3"
    return ""


class FlightVehicle:
    """The :class:`mavlink_bridge.Vehicle` protocol on top of a flight (and its navigator)."""

    def __init__(self, flight: Flight, scripted: bool = False,
                 envelope: FlightEnvelope | None = None, follow_mission: bool = False,
                 record_changes: bool = False) -> None:
        self.flight = flight
        self.scripted = scripted
        self.envelope = envelope or FlightEnvelope()
        self.armed = True
        h0 = flight.measurement.h_m
        self.setpoint = (h0, flight.measurement.v_mps)
        #: Flying the mission's own reference until a ground station sends a setpoint.
        self.following = scripted or follow_mission
        #: The navigator flew the mission to its end (reported as MISSION_STATE_COMPLETE).
        self.mission_complete = False
        #: SIM_WIND_DIR as last set (deg): the direction while there is no steady wind.
        self._wind_from_deg = 0.0
        #: With ``record_changes``: what ground stations changed, oldest first, for the flight
        #: log — a parameter set (ParamChange), a mission, fence or rally list loaded or
        #: cleared (ListChange, the list as the vehicle then holds it); whoever logs them
        #: empties the list (:meth:`Server.record_changes`).
        self.changes: list[ParamChange | ListChange] = []
        self._record = record_changes
        if not self.following:
            flight.reference.set_target(*self.setpoint)

    def request_setpoint(self, request: SetpointRequest) -> Result:
        if self.scripted:
            return Result(False, "a scripted mission is flying (AUTO): setpoints refused")
        home = self.flight.plant.home[2]
        reason = self.envelope.check(request.altitude_msl_m, request.airspeed_mps, home)
        if reason is not None:
            # the bridge tells the ground station in its ACK and STATUSTEXT: log it only
            self.flight.event(f"setpoint refused ({request.source}): {reason}", "warn",
                              notify=False)
            return Result(False, reason)
        if self.following:  # the first ground-station setpoint: the rest starts from the reference
            self.setpoint = (self.flight.ref.h_m, self.flight.ref.v_mps)
        h = request.altitude_msl_m if request.altitude_msl_m is not None else self.setpoint[0]
        v = request.airspeed_mps if request.airspeed_mps is not None else self.setpoint[1]
        self.setpoint = (h, v)
        self.following = False
        self.flight.reference.set_target(h, v)
        self.flight.event(f"setpoint accepted ({request.source}): {h:.1f} m, {v:.1f} m/s",
                          notify=False)
        return Result(True)

    def served_params(self) -> list[tuple[Param, float]]:
        """Every parameter served over MAVLink, with its value now (in its declared unit):
        the controller's, the envelope's, the navigator's (not while a scripted mission
        flies), the failsafes' and the SIM_* ones."""
        spec = self.flight.spec
        vals = spec.param_values(self.flight.config)
        env = self.envelope
        out = [(p, vals[p.name]) for p in spec.parameters]
        out += [(p, env.value(p.name)) for p in ENVELOPE_PARAMS]
        if not self.scripted and self.navigator is not None:
            nav_values = self.navigator.params.values()
            out += [(p, nav_values[p.name]) for p in NAV_PARAMS]
        fs = self.flight.fence.values
        out += [(p, fs[p.name]) for p in FAILSAFE_PARAMS]
        if self.flight.battery.enabled:
            bat = self.flight.battery.values
            out += [(p, bat[p.name]) for p in BATTERY_PARAMS]
        out += [(p, self._sim_value(p.name)) for p in SIM_PARAMS]
        return out

    def params(self) -> Sequence[ParamInfo]:
        return [ParamInfo(p.name, v, False, _doc(p)) for p, v in self.served_params()]

    def _list_changed(self, answer: Result, mission_type: int) -> Result:
        """``answer``; when it accepts (an upload or a clear), the list ``mission_type`` as
        the vehicle holds it now recorded in :attr:`changes`."""
        if answer.accepted and self._record:
            rows = flight_lists(self.flight)[mission_type]
            self.changes.append(ListChange(self.flight.t_s, mission_type, rows))
        return answer

    def _sim_value(self, name: str) -> float:
        """A SIM_* parameter's value: what the flight's faults and wind are now (set by the
        parameter, by MAV_CMD_INJECT_FAILURE or by the mission)."""
        sim = self.flight.sim
        if name in _SIM_WIND:
            n, e = sim.scenario.steady_wind_ne(sim.t_s)
            if name == "SIM_WIND_SPD":
                return math.hypot(n, e)
            if name == "SIM_WIND_DIR":  # (where it blows from: 0 north, 90 east)
                if math.hypot(n, e) < 1e-9:  # (no wind: the direction last set)
                    return self._wind_from_deg
                return math.degrees(math.atan2(-e, -n)) % 360.0
            return float(sim.scenario.turbulence_at(sim.t_s)[0])
        if name in _SIM_FLAGS:
            return 1.0 if sim.sensor_fault_active(_SIM_FLAGS[name][2]) else 0.0
        if name == "SIM_NOISE_SCALE":
            scale = sim.active_sensor_fault("noise_scale")
            return 1.0 if scale is None else scale.value
        if name == "SIM_ARSPD_FAILP":
            blocked = sim.active_sensor_fault("pitot_blocked")
            return 0.0 if blocked is None else blocked.value
        if name in _SIM_GLITCH:
            glitch = sim.active_sensor_fault("gps_glitch")
            if glitch is None:
                return 0.0
            return glitch.value if name == "SIM_GPS_GLITCH_N" else glitch.east_m
        return sim.scenario.effectiveness_at(_SIM_SURFACES[name], sim.t_s)

    def _set_sim(self, name: str, value: float) -> Result:
        """A SIM_* parameter: the fault it is, from now on."""
        problem = SIM_PARAMS.get(name).problem(value)
        if problem is None and name in _SIM_FLAGS and value not in (0.0, 1.0):
            problem = f"must be 0 or 1, got {value:g}"
        if problem is None and name == "SIM_WIND_TURB" and value != int(value):
            problem = f"must be a whole severity 0 … 7, got {value:g}"
        if problem is not None:
            return Result(False, f"{name} {problem}")
        try:
            if name in _SIM_WIND:
                self._set_wind(name, float(value))
            elif name in _SIM_FLAGS:
                unit, fail, kind = _SIM_FLAGS[name]
                if value == 1.0:
                    self.flight.inject_failure(Failure(unit, fail))
                else:
                    self.flight.end_sensor_faults(kind)
            elif name == "SIM_ARSPD_FAILP":
                self.flight.sim.check_injectable(SensorFault("pitot_blocked", 0.0))
                self.flight.end_sensor_faults("pitot_blocked")
                if value > 0.0:
                    self.flight.inject(SensorFault("pitot_blocked", 0.0, value=float(value)))
            elif name == "SIM_NOISE_SCALE":
                self.flight.sim.check_injectable(SensorFault("noise_scale", 0.0))
                self.flight.end_sensor_faults("noise_scale")
                if value != 1.0:
                    self.flight.inject(SensorFault("noise_scale", 0.0, value=float(value)))
            elif name in _SIM_GLITCH:
                n, e = (self._sim_value(g) for g in _SIM_GLITCH)
                n, e = (value, e) if name == "SIM_GPS_GLITCH_N" else (n, value)
                self.flight.end_sensor_faults("gps_glitch")
                if (n, e) != (0.0, 0.0):
                    self.flight.inject(SensorFault("gps_glitch", 0.0, value=n, east_m=e))
            else:
                self.flight.inject(Fault(_SIM_SURFACES[name], 0.0, float(value)))
        except ValueError as exc:
            return Result(False, f"{name}: {exc}")
        self.flight.event(f"parameter {name} = {value:g}", notify=False)  # (the bridge says it)
        return Result(True)

    def _set_wind(self, name: str, value: float) -> None:
        """SIM_WIND_SPD / SIM_WIND_DIR: a wind step to the steady wind they then give;
        SIM_WIND_TURB: turbulence of that severity from now on."""
        sim = self.flight.sim
        n0, e0 = sim.scenario.steady_wind_ne(sim.t_s)
        speed = self._sim_value("SIM_WIND_SPD")
        if name == "SIM_WIND_TURB":
            self.flight.inject_wind(WindTerm("turbulence", severity=int(value),
                                             wind_at_6m_mps=speed))
            return
        from_deg = self._sim_value("SIM_WIND_DIR")
        if name == "SIM_WIND_SPD":
            speed = value
        else:
            from_deg = self._wind_from_deg = value
        to = math.radians(from_deg) + math.pi  # (blows toward the opposite direction)
        n, e = speed * math.cos(to), speed * math.sin(to)
        self.flight.inject_wind(WindTerm("step", ned_mps=(n - n0, e - e0, 0.0)))

    def set_param(self, name: str, value: float) -> Result:
        answer = self._set_param(name, value)
        if answer.accepted and self._record:
            self.changes.append(ParamChange(self.flight.t_s, name, float(value)))
        return answer

    def _set_record(self, name: str, value: float) -> Result:
        """A BATT_* or failsafe parameter: the flight's battery or fence with it changed, from
        the next tick, or why not."""
        fl = self.flight
        battery = name in BATTERY_PARAMS
        if self.scripted:
            return Result(False, "a scripted mission is flying: its "
                                 f"{'battery is' if battery else 'failsafes are'} the mission "
                                 "file's")
        if battery and not fl.battery.enabled:
            return Result(False, "this flight has no battery (a mission's [battery] table "
                                 "gives it one)")
        try:
            if battery:
                fl.set_battery(fl.battery.with_values({name: value}))
            else:
                fl.set_fence(fl.fence.with_values({name: value}))
        except ValueError as exc:
            return Result(False, str(exc))
        fl.event(f"parameter {name} = {value:g}", notify=False)  # the bridge says it
        return Result(True)

    def _set_param(self, name: str, value: float) -> Result:
        """Set parameter ``name`` (any of :meth:`served_params`) to ``value``, or why not."""
        spec = self.flight.spec
        if name in SIM_PARAMS:
            return self._set_sim(name, value)
        if name in BATTERY_PARAMS or name in FAILSAFE_PARAMS:
            return self._set_record(name, float(value))
        if name in ENVELOPE_PARAMS:
            try:
                env = self.envelope.with_value(name, float(value))
            except ValueError as exc:
                return Result(False, f"{name}: {exc}" if not str(exc).startswith(name)
                              else str(exc))
            self.envelope = env
            self.flight.event(f"parameter {name} = {value:g}", notify=False)  # the bridge says it
            return Result(True)
        if name in NAV_PARAMS and not self.scripted and self.navigator is not None:
            try:
                with_params(self.navigator, {name: float(value)})
            except ValueError as exc:
                return Result(False, str(exc))
            self.flight.event(f"parameter {name} = {value:g}", notify=False)  # the bridge says it
            return Result(True)
        if name not in spec.parameters:
            return Result(False, f"unknown parameter {name!r}")
        try:
            cfg = spec.with_params(self.flight.config, {name: float(value)})
            self.flight.reconfigure(cfg)
        except ValueError as exc:
            return Result(False, str(exc))
        self.flight.event(f"parameter {name} = {value:g}", notify=False)  # the bridge says it
        return Result(True)

    def inject_failure(self, request: FailureRequest) -> Result:
        try:
            text = self.flight.inject_failure(
                Failure(request.unit, request.type, request.instance, request.value))
        except ValueError as exc:  # (NotModelledError: not at all; else not now, or bad values)
            self.flight.event(f"failure refused ({request.source}): {exc}", "warn",
                              notify=False)
            return Result(False, str(exc), unsupported=isinstance(exc, NotModelledError))
        return Result(True, text)

    # -- the geofence and rally points (mavlink_bridge.FenceVehicle) -------------------------

    def load_fence(self, zones: Sequence[FenceZoneData],
                   return_point_rad: tuple[float, float] | None) -> Result:
        return self._list_changed(self._load_fence(zones, return_point_rad), FENCE)

    def _load_fence(self, zones: Sequence[FenceZoneData],
                    return_point_rad: tuple[float, float] | None) -> Result:
        """Replace the fence's zones and return point (none: a clear), or why not."""
        if self.scripted:
            return Result(False, "a scripted mission is flying: its fence is the mission file's")
        made: list[FenceZone] = []
        for i, z in enumerate(zones):
            try:
                if z.kind == "circle":
                    made.append(FenceZone("circle", z.inclusion,
                                          centre_ne_m=self._ne(*z.vertices_rad[0]),
                                          radius_m=z.radius_m))
                else:
                    made.append(FenceZone("polygon", z.inclusion,
                                          tuple(self._ne(*v) for v in z.vertices_rad)))
            except ValueError as exc:
                return Result(False, f"zone {i}: {exc}")
        ret = self._ne(*return_point_rad) if return_point_rad is not None else None
        try:
            self.flight.set_fence(self.flight.fence.with_zones(made, ret))
        except ValueError as exc:
            return Result(False, str(exc))
        self.flight.event(f"fence of {len(made)} zones loaded (ground station)", notify=False)
        return Result(True)

    def load_rally(self, points: Sequence[RallyPointData]) -> Result:
        return self._list_changed(self._load_rally(points), RALLY)

    def _load_rally(self, points: Sequence[RallyPointData]) -> Result:
        """Replace the rally points (none: a clear), or why not."""
        if self.scripted:
            return Result(False, "a scripted mission is flying: its rally points are the "
                                 "mission file's")
        nav = self.navigator
        if nav is None:
            return Result(False, "this flight has no navigator")
        try:
            nav.set_rally([(*self._ne(p.lat_rad, p.lon_rad), p.alt_msl_m) for p in points])
        except ValueError as exc:
            return Result(False, str(exc))
        self.flight.event(f"{len(points)} rally points loaded (ground station)", notify=False)
        return Result(True)

    def enable_fence(self, on: bool) -> Result:
        return self.set_param("FENCE_ENABLE", 1.0 if on else 0.0)

    def fence_status(self) -> FenceStatus:
        """The fence as FENCE_STATUS reports it."""
        fl = self.flight
        bits = fl.fence_breach_bits
        kind = (_FENCE_BREACH_MINALT if bits & TYPE_ALT_MIN else _FENCE_BREACH_MAXALT
                if bits & TYPE_ALT_MAX else _FENCE_BREACH_BOUNDARY if bits else 0)
        return FenceStatus(
            enabled=fl.fence.enabled, breached=fl.fence_vec[F_BREACHED] != 0.0,
            breach_count=fl.fence_breach_count, breach_type=kind,
            breach_time_s=0.0 if fl.fence_breach_count == 0 else fl.fence_breach_t_s,
            mitigation=1 if fl.fence.action == ACTION_REPORT else 0)

    def set_armed(self, armed: bool) -> Result:
        if not armed:
            return Result(False, "cannot disarm in flight: the simulated wing is airborne")
        self.armed = True
        return Result(True)

    # -- navigation -------------------------------------------------------------------

    @property
    def navigator(self) -> Navigator | None:
        """The flight's mission executor (None: a flight without one)."""
        nav: Navigator | None = getattr(self.flight, "navigator", None)
        return nav

    def _ne(self, lat_rad: float, lon_rad: float) -> tuple[float, float]:
        lat0, lon0, _ = self.flight.plant.home
        return latlon_to_ne(lat_rad, lon_rad, lat0, lon0)

    def _nav(self, what: str, call: Callable[[], object]) -> Result:
        """Run a navigator command; a ValueError is the refusal's reason (nothing changed)."""
        if self.scripted:
            return Result(False, "a scripted mission is flying: navigation commands refused")
        if self.navigator is None:
            return Result(False, "this flight has no navigator")
        try:
            call()
        except ValueError as exc:
            return Result(False, str(exc))
        self.following = False  # navigation targets replace the mission's own profile
        self.flight.event(f"{what} (ground station)", notify=False)  # the bridge says it
        return Result(True)

    def _need(self) -> Navigator:
        nav = self.navigator
        assert nav is not None  # _nav checked
        return nav

    def nav_item(self, it: MissionItem) -> NavItem:
        """The navigator's item for the bridge's ``it`` (ValueError: why it cannot be)."""
        n: float | None = None
        e: float | None = None
        if it.lat_rad is not None and it.lon_rad is not None:
            n, e = self._ne(it.lat_rad, it.lon_rad)
        return NavItem(cast(NavKind, it.kind), n, e, it.alt_msl_m, acceptance_m=it.acceptance_m,
                       pass_by_m=it.pass_by_m, radius_m=it.radius_m, turns=it.turns,
                       time_s=it.time_s, speed_mps=it.speed_mps,
                       ground_speed_mps=it.ground_speed_mps, jump_to=it.jump_to,
                       repeat=it.repeat,
                       reset=cast(Literal["", "airspeed", "ground_speed"], it.reset),
                       unflown=it.unflown)

    def load_mission(self, items: Sequence[MissionItem]) -> Result:
        return self._list_changed(self._load_mission(items), MISSION)

    def _load_mission(self, items: Sequence[MissionItem]) -> Result:
        """Replace the navigator's mission with ``items``, or why not (the item, the field)."""
        if self.scripted:
            return Result(False, "a scripted mission is flying: uploads refused")
        nav = self.navigator
        if nav is None:
            return Result(False, "this flight has no navigator")
        converted: list[NavItem] = []
        for i, it in enumerate(items):
            try:
                item = self.nav_item(it)
            except ValueError as exc:
                return Result(False, f"item {i} ({it.kind}): {exc}", i, _field(str(exc)))
            reason = nav.check_item(i, item, len(items))
            if reason is not None:
                return Result(False, reason, i, _field(reason))
            converted.append(item)
        try:
            nav.load_mission(converted)
        except ValueError as exc:
            return Result(False, str(exc), -1, _field(str(exc)))
        self.flight.event(f"mission of {len(converted)} items loaded (ground station)",
                          notify=False)
        return Result(True)

    def clear_mission(self) -> Result:
        return self._list_changed(
            self._nav("mission cleared", lambda: self._need().clear_mission()), MISSION)

    def set_current(self, index: int) -> Result:
        return self._nav(f"current item {index}", lambda: self._need().set_current(index))

    def start_mission(self, first: int = 0) -> Result:
        return self._nav(f"mission started at item {first}",
                         lambda: self._need().start_mission(first))

    def pause(self) -> Result:
        return self._nav("paused", lambda: self._need().pause())

    def resume(self) -> Result:
        return self._nav("resumed", lambda: self._need().resume())

    def goto(self, lat_rad: float, lon_rad: float, alt_msl_m: float | None,
             radius_m: float = 0.0) -> Result:
        n, e = self._ne(lat_rad, lon_rad)
        return self._nav(f"go to {n:.0f} m N, {e:.0f} m E",
                         lambda: self._need().goto(n, e, alt_msl_m, radius_m))

    def loiter_here(self, radius_m: float = 0.0) -> Result:
        return self._nav("loiter here", lambda: self._need().loiter_here(radius_m))

    def return_to_launch(self) -> Result:
        return self._nav("return to launch", lambda: self._need().return_to_launch())

    def set_mode(self, mode: str) -> Result:
        if self.scripted:
            return (Result(True) if mode == "AUTO"
                    else Result(False, "a scripted mission is flying: only AUTO"))
        return self._nav(f"mode {mode}", lambda: self._need().set_mode(mode))

    def nav_state(self) -> tuple[str, int, tuple[int, ...], float]:
        """(mode, active item or -1, items reached since the last call, bank command rad)."""
        nav = self.navigator
        if self.scripted or nav is None:
            return ("AUTO" if self.scripted else "GUIDED"), -1, (), 0.0
        reached: list[int] = []
        for ev in nav.pop_events():
            if ev.kind == "reached":
                reached.append(ev.seq)
            elif ev.kind == "mission_end":
                self.mission_complete = True
            elif ev.kind == "current" or (ev.kind == "mode" and ev.text == "AUTO"):
                self.mission_complete = False
        phi = nav.last.phi_cmd_rad
        return nav.mode, nav.current if nav.mission else -1, tuple(reached), phi or 0.0


def telemetry(fl: Flight, vehicle: FlightVehicle) -> VehicleTelemetry:
    """The bridge's view of the flight at its current tick: what the vehicle estimates, and
    the simulator's truth for SIM_STATE."""
    m: Measurement = fl.estimate
    t: Measurement = fl.measurement
    fx, fy, fz = fl.plant.specific_force()
    c: Command = fl.command
    tr = fl.plant.truth()
    lat0, lon0, h_home = fl.plant.home
    d = fl.diag
    h_sp, v_sp = vehicle.setpoint if not vehicle.following else (fl.ref.h_m, fl.ref.v_mps)
    target = fl.reference.target
    if target is not None and not vehicle.following:
        h_sp, v_sp = target  # navigation may have moved it (mission items, RTL altitude)
    mode, current, reached, phi_sp = vehicle.nav_state()
    named: dict[str, float] = {}
    if d is not None:
        values = fl.spec.diag_values(d)
        named = {s.mavlink: (v if math.isfinite(v) else 0.0)
                 for s, v in zip(fl.spec.signals, values, strict=True) if s.mavlink}
    healthy = d is None or not (d.guard_active or d.bad_measurement)
    est = fl.estimator
    return VehicleTelemetry(
        time_s=fl.t_s, lat_rad=m.lat_rad, lon_rad=m.lon_rad, alt_msl_m=m.h_m,
        home_lat_rad=lat0, home_lon_rad=lon0, home_alt_msl_m=h_home,
        roll_rad=m.phi_rad, pitch_rad=m.theta_rad, yaw_rad=m.psi_rad,
        p_radps=m.p_radps, q_radps=m.q_radps, r_radps=m.r_radps,
        airspeed_mps=m.v_mps, vn_mps=m.vn_mps, ve_mps=m.ve_mps, vd_mps=m.vd_mps,
        throttle=m.throttle_pos, alt_setpoint_msl_m=h_sp, airspeed_setpoint_mps=v_sp,
        elevator_rad=c.elevator_rad, aileron_rad=c.aileron_rad, rudder_rad=c.rudder_rad,
        throttle_cmd=c.throttle, wind_n_mps=tr.wind_n_mps, wind_e_mps=tr.wind_e_mps,
        roll_setpoint_rad=phi_sp, heading_setpoint_rad=fl.heading_ref_rad, named_values=named,
        armed=vehicle.armed, mode=mode, healthy=healthy, mission_current=current,
        mission_reached=reached, mission_complete=vehicle.mission_complete,
        truth=SimTruth(t.phi_rad, t.theta_rad, t.psi_rad, t.p_radps, t.q_radps, t.r_radps,
                       fx, fy, fz, t.lat_rad, t.lon_rad, t.h_m, t.vn_mps, t.ve_mps, t.vd_mps),
        failed_sensors=failed_sensors(fl), fence=vehicle.fence_status(),
        position_accuracy_m=None if est is None else est.horizontal_accuracy_m,
        gps_accuracy_m=None if est is None else est.gps_sigma_m,
        dead_reckoning=est is not None and est.dead_reckoning,
        battery=battery_status(fl),
    )


def battery_status(fl: Flight) -> BatteryStatus | None:
    """The flight's battery as BATTERY_STATUS reports it (None: it has none)."""
    if not fl.battery.enabled:
        return None
    bv = fl.batt_vec
    cap = bv[B_CAP]
    return BatteryStatus(voltage_v=bv[B_V], cells=int(bv[B_CELLS]), current_a=bv[B_I],
                         consumed_mah=bv[B_USED] * 1000.0, energy_j=bv[B_ENERGY] * 3600.0,
                         remaining=max(0.0, 1.0 - bv[B_USED] / cap), level=int(bv[B_LEVEL]))


def failed_sensors(fl: Flight) -> tuple[str, ...]:
    """The sensors the vehicle knows to have failed: the GPS without a fix, the pitot its
    estimator declared failed (none on ideal sensors)."""
    frame, est = fl.frame, fl.estimator
    out = []
    if frame is not None and not frame.gps_valid:
        out.append("gps")
    if est is not None and est.pitot_failed:
        out.append("airspeed")
    return tuple(out)


_LEVEL = {"info": Severity.INFO, "warn": Severity.WARNING, "error": Severity.ERROR}


class EventForwarder:
    """Sends a flight's events as STATUSTEXT, each once, in order."""

    def __init__(self) -> None:
        self._log: EventLog | None = None
        self._cursor = 0

    def pending(self, fl: Flight) -> bool:
        """Whether ``fl`` recorded events that :meth:`forward` has not looked at yet."""
        return self._log is not fl.log or self._cursor < len(fl.log)

    def forward(self, bridge: MavlinkBridge, fl: Flight) -> None:
        """Send the events ``fl`` recorded since the last call (a new flight starts over)."""
        if self._log is not fl.log:
            self._log, self._cursor = fl.log, 0
        new, self._cursor = fl.log.to_relay(self._cursor)
        for _, text, level in new:
            bridge.statustext(text[:200], _LEVEL.get(level, Severity.INFO))


class TelemetryStreamer:
    """``fly --mavlink``: stream the scripted flight's telemetry (setpoints refused)."""

    def __init__(self, urls: Sequence[str], tlog_path: str | Path | None = None,
                 period_s: float = BRIDGE_PERIOD_S) -> None:
        self.urls = list(urls)
        self.period_s = period_s
        self.tlog_path = tlog_path
        self._bridge: MavlinkBridge | None = None
        self._vehicle: FlightVehicle | None = None
        self._flight: Flight | None = None
        self._events = EventForwarder()
        self._every = 1  # the bridge may tick every this many control ticks …
        self._poll_every = 1  # … and does at least every this many (to read requests)
        self._poll_at = 0  # the tick at which it looks for requests next, if nothing is due

    @property
    def bridge(self) -> MavlinkBridge | None:
        """The bridge (None before the first tick)."""
        return self._bridge

    def next_tick(self, fl: Flight) -> int:
        """The next tick at which :meth:`on_tick` acts (the loop may fly the ticks before it
        without calling it): the first stream period at which an event is waiting, the
        bridge is busy or it polls; the next tick for a new flight.

        Exact, not a bound: the bridge's state changes only in :meth:`on_tick` and events
        are recorded only by ticks the loop flies in Python (after each of which it calls
        :meth:`on_tick`), so the periods skipped are ones at which :meth:`on_tick` would
        have returned at once.
        """
        if self._flight is not fl or fl.diverged is not None or self._bridge is None:
            return fl.sim.k + 1
        every, k = self._every, fl.sim.k
        nxt = (k // every + 1) * every
        if self._events.pending(fl):
            return nxt
        poll = self._poll_at
        busy, dt = self._bridge.busy, fl.dt_s
        while nxt < poll and not busy(nxt * dt):  # the same test as on_tick's
            nxt += every
        return nxt

    def on_tick(self, fl: Flight) -> None:
        """Loop hook, called after every tick (or at least at every :meth:`next_tick`)."""
        new_flight = self._flight is not fl
        if new_flight:
            self._flight = fl
            self._every = max(1, round(self.period_s / fl.dt_s))
            self._poll_every = self._every * max(1, round(STREAMER_POLL_S / self.period_s))
            self._vehicle = FlightVehicle(fl, scripted=True)
            if self._bridge is None:
                self._bridge = MavlinkBridge(self._vehicle, self.urls, tlog_path=self.tlog_path)
            else:
                self._bridge.vehicle = self._vehicle
        assert self._bridge is not None and self._vehicle is not None
        k = fl.sim.k
        if k % self._every and fl.diverged is None and not new_flight:
            return
        self._events.forward(self._bridge, fl)
        if (not new_flight and fl.diverged is None and k < self._poll_at
                and not self._bridge.busy(k * fl.dt_s)):
            return  # nothing to send: build the telemetry only when it goes out, or to poll
        heard = self._bridge.tick(telemetry(fl, self._vehicle))
        # (from the period grid: a new flight's first tick is not on it)
        self._poll_at = k - k % self._every + (self._every if heard else self._poll_every)

    __call__ = on_tick  # the object is the loop's hook (TickHook), with its next_tick

    def close(self) -> None:
        """Close the sockets and the tlog."""
        if self._bridge is not None:
            self._bridge.close()


SERVE_DEFAULT = {
    "mission": {"name": "serve", "duration_s": 3600.0, "dt_s": 0.001, "drag": "printed",
                "controllers": ["ccntsm-hsmo"]},
    "initial": {"h_m": 100.0, "v_mps": 25.0, "gamma_deg": 0.0, "alpha_deg": 4.5,
                "throttle_pos": 0.54},
    "reference": {"kind": "schedule", "shaped": True,
                  "altitude": {"points": [[0.0, 100.0]]},
                  "airspeed": {"points": [[0.0, 25.0]]}},
}


def _or(value: int | None, default: int) -> int:
    return default if value is None else value


def placed(mission: Mission, seed: int | None, home_deg: tuple[float, float] | None
           ) -> Mission:
    """``mission`` with another seed (sensor noise, turbulence) and home (lat, lon in deg:
    the start point, which its north/east metres are from); None keeps the mission's.
    ValueError names a value out of range."""
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"the seed must be an integer >= 0, got {seed!r}")
        mission = replace(mission, seed=seed)
    if home_deg is not None:
        lat, lon = (float(v) for v in home_deg)
        if not (math.isfinite(lat) and -85.0 <= lat <= 85.0
                and math.isfinite(lon) and -180.0 <= lon <= 180.0):
            raise ValueError(f"home must be a latitude in [-85, 85] and a longitude in "
                             f"[-180, 180] degrees, got {lat:g}, {lon:g}")
        mission = replace(mission, initial={**mission.initial, "lat_deg": lat, "lon_deg": lon})
    return mission


class Server:
    """A flight held on ground-station setpoints, with its bridge (used by ``serve`` and tests).

    :meth:`on_tick` is the loop hook (MAVLink every BRIDGE_PERIOD_S); :meth:`step` is one
    tick of flight and hook, for tests that drive it by hand.
    """

    def __init__(self, mission_path: Path | None, endpoints: Sequence[str], controller: str,
                 config: str | None = None, tlog_path: str | Path | None = None,
                 signing_key: bytes | None = None, follow_mission: bool = False,
                 gcs_timeout_s: float = DEFAULT_GCS_TIMEOUT_S, link_clock: str = "wall",
                 logs: LogFiles | None = None, sysid: int = 1, seed: int | None = None,
                 home_deg: tuple[float, float] | None = None) -> None:
        mission = (load_mission(mission_path) if mission_path is not None
                   else parse_mission(SERVE_DEFAULT, Path("<serve default>")))
        mission = placed(mission, seed, home_deg)
        # ValueError names a bad timeout, clock or system id
        cfg = BridgeConfig(gcs_timeout_s=gcs_timeout_s, link_clock=link_clock, sysid=sysid)
        self.flight = Flight(mission, controller, config)
        self.vehicle = FlightVehicle(self.flight, follow_mission=follow_mission,
                                     record_changes=True)
        self.bridge = MavlinkBridge(self.vehicle, list(endpoints), config=cfg,
                                    tlog_path=tlog_path, signing_key=signing_key, logs=logs)
        self._events = EventForwarder()
        self._every = max(1, round(BRIDGE_PERIOD_S / self.flight.dt_s))
        #: The flight's ULog (:meth:`open_log`; None: none), which gets the vehicle's changes.
        self.log: ULogWriter | None = None

    def open_log(self, path: Path) -> ULogWriter:
        """Log the flight to ULog ``path`` from now: its information, every parameter served
        with its unit, the mission, fence and rally lists, the first row; then the changes
        (:meth:`record_changes`).  The loop writes the rows; :meth:`end_log` ends it."""
        fl = self.flight
        self.log = flight_ulog(
            path, fl, {"mission": fl.mission.name, "controller": fl.controller,
                       "config": fl.spec.config_label(fl.config),
                       "sys_id": str(self.bridge.config.sysid)},
            self.vehicle.served_params(), autopilot.__version__)
        self.log.write(clean_row(fl.row()))
        return self.log

    def record_changes(self) -> None:
        """The vehicle's changes since the last call to the log, at their times (dropped
        without one)."""
        changes = self.vehicle.changes
        if self.log is not None:
            for c in changes:
                self.log.log_change(c)
        changes.clear()

    def end_log(self) -> None:
        """The changes still waiting and the flight's events into the log, and close it."""
        log = self.log
        if log is None:
            return
        try:
            self.record_changes()
            log.log_events(self.flight.events)
        finally:
            self.log = None
            log.close()

    def next_tick(self, fl: Flight) -> int:
        """The next tick at which :meth:`on_tick` acts (every BRIDGE_PERIOD_S)."""
        return (fl.sim.k // self._every + 1) * self._every

    def on_tick(self, fl: Flight) -> None:
        """After each tick of the flight (or at least at every :meth:`next_tick`): MAVLink in
        and out every BRIDGE_PERIOD_S."""
        if fl.sim.k % self._every == 0 or fl.diverged is not None:
            self._events.forward(self.bridge, fl)
            self.bridge.tick(telemetry(fl, self.vehicle))
        if self.vehicle.changes:  # (before the loop writes this tick's row)
            self.record_changes()

    __call__ = on_tick  # the object is the loop's hook (TickHook), with its next_tick

    def step(self) -> bool:
        """One tick of flight (and of MAVLink every BRIDGE_PERIOD_S); False once diverged."""
        alive = self.flight.step()
        self.on_tick(self.flight)
        return alive

    def close(self) -> None:
        """Close sockets and files."""
        self.bridge.close()


#: Rows per simulated second that ``serve`` hands its viewer sinks.
SERVE_SINK_RATE_HZ = 50.0


def serve(args: argparse.Namespace) -> int:
    """``flywing serve``: fly until Ctrl-C (or ``--duration``), paced to ``--speed``."""
    speed = float(args.speed)
    if not (math.isfinite(speed) and speed > 0):
        print(f"flywing: --speed must be > 0, got {args.speed}", file=sys.stderr)
        return 2
    fs_timeout = getattr(args, "fs_timeout", None)
    if fs_timeout is None:
        fs_timeout = DEFAULT_GCS_TIMEOUT_S
    if not (math.isfinite(fs_timeout) and (fs_timeout == 0.0 or 1.0 <= fs_timeout <= 3600.0)):
        print(f"flywing: --fs-timeout must be 0 (off) or in [1, 3600] seconds of wall clock, "
              f"got {fs_timeout}", file=sys.stderr)
        return 2
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        print(f"flywing: --duration must be a number of simulated seconds > 0, got "
              f"{args.duration}", file=sys.stderr)
        return 2
    try:
        check_linger(args.rerun_web_linger, args.rerun_web)
    except ValueError as exc:
        print(f"flywing: {exc}", file=sys.stderr)
        return 2
    try:
        key = load_signing_key(args.signing_key, SIGNING_ENV)
    except (OSError, ValueError) as exc:
        print(f"flywing: signing key: {exc}", file=sys.stderr)
        return 2
    tlog = args.tlog or Path("runs") / f"serve-{time.strftime('%Y%m%d-%H%M%S')}.tlog"
    problem = file_problem("--tlog", Path(tlog)) or (
        file_problem("--rrd", args.rrd) if args.rrd else None)
    ulog_path = getattr(args, "log", None)
    if problem is None and ulog_path is not None:
        problem = file_problem("--log", Path(ulog_path))
    if problem:
        print(f"flywing: {problem}", file=sys.stderr)
        return 2
    try:
        Path(tlog).parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # what the checks above cannot see (a file system that refuses)
        print(f"flywing: --tlog {tlog}: cannot create its folder: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
    # MAVLink log download offers the .ulg files of the log folder, this flight's among them
    log_dir = Path(ulog_path).parent if ulog_path is not None else Path(tlog).parent
    logs = LogFiles(list=lambda: log_files(log_dir),
                    current=lambda: Path(ulog_path) if ulog_path is not None else None)
    try:
        srv = Server(args.mission, args.mavlink or [DEFAULT_ENDPOINT],
                     args.controller or DEFAULT_CONTROLLER,
                     args.config, tlog, key,
                     follow_mission=bool(getattr(args, "follow_mission", False)),
                     gcs_timeout_s=fs_timeout, logs=logs,
                     sysid=_or(getattr(args, "sysid", None), 1),
                     seed=getattr(args, "seed", None), home_deg=getattr(args, "home", None))
    except (MissionError, ValueError, OSError) as exc:
        print(f"flywing: {exc}", file=sys.stderr)
        return 2
    fl = srv.flight
    floor = srv.vehicle.envelope.alt_floor_agl_m
    agl = fl.measurement.h_m - fl.plant.home[2]
    if agl < floor:
        print(f"flywing serve: note: the flight starts {agl:.1f} m above home, below the "
              f"{floor:g} m floor that ground-station altitude setpoints must respect "
              "(ENV_ALT_MIN_M); it holds its start until a setpoint arrives", file=sys.stderr)
    try:
        sinks = viewer_sinks(args.rerun, args.rerun_connect, args.rrd, args.rerun_rate,
                             web=args.rerun_web, fleet=fleet_view(args))
        for s in sinks:
            s.begin(fl.controller, {"mission": "serve"})
    except ValueError as exc:
        srv.close()
        print(f"flywing: {exc}", file=sys.stderr)
        return 2
    except BaseException:
        srv.close()
        raise
    announce(sinks)
    stop = {"now": False}

    def on_signal(_sig: int, _frm: object) -> None:
        stop["now"] = True

    old_int = signal.signal(signal.SIGINT, on_signal)
    old_term = signal.signal(signal.SIGTERM, on_signal)
    print(f"flywing serve: {fl.controller} ({fl.spec.config_label(fl.config)}), MAVLink "
          f"{', '.join(args.mavlink or [DEFAULT_ENDPOINT])}, tlog {tlog}; Ctrl-C stops",
          file=sys.stderr)
    n_ticks = (math.ceil(args.duration / fl.dt_s - 1e-9) if args.duration is not None
               else None)
    every = max(1, round(1.0 / (fl.dt_s * SERVE_SINK_RATE_HZ)))
    ended_by_itself = False  # --duration or a divergence, not Ctrl-C
    writers: list[ULogWriter] = []
    try:
        if ulog_path is not None:
            writers.append(srv.open_log(Path(ulog_path)))
        outcome = run(fl, n_ticks, every, writers, sinks=sinks, on_tick=srv, speed=speed,
                      stop=lambda: stop["now"], min_sleep_s=0.002)
        if outcome.status is ExitStatus.DIVERGED:
            print(f"flywing serve: flight ended: {outcome.reason}", file=sys.stderr)
        ended_by_itself = not stop["now"]
    finally:
        signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGTERM, old_term)
        try:
            srv.end_log()
        finally:
            srv.close()
        if fl.injected or fl.sim.injected_wind:
            faults_path = Path(tlog).with_suffix(".faults.toml")
            try:
                faults_path.write_text(injected_faults_toml(fl.injected, fl.sim.injected_wind),
                                       encoding="utf-8")
                print(f"flywing serve: the failures injected, as mission tables: {faults_path}",
                      file=sys.stderr)
            except OSError as exc:
                print(f"flywing serve: {faults_path}: cannot write the injected failures: "
                      f"{exc.strerror or exc}", file=sys.stderr)
        try:
            if ended_by_itself:  # --rerun-web: the whole flight, to scrub
                linger(sinks, args.rerun_web_linger)
        finally:
            for s in sinks:
                s.end()
                s.close()
    c = srv.bridge.counters
    print(f"flywing serve: stopped at t = {fl.t_s:.1f} s; {c.packets_received} packets "
          f"in, {c.bad_datagrams} bad datagrams dropped, {c.acks_sent} acks", file=sys.stderr)
    return 1 if fl.diverged is not None else 0


def fleet_view(args: argparse.Namespace) -> FleetView | None:
    """The vehicle's part of a fleet's Rerun recording (``--rerun-fleet-view``, given by
    ``serve --count``), or None; ValueError if malformed."""
    text = getattr(args, "rerun_fleet_view", None)
    if text is None:
        return None
    from autopilot.output.sinks.rerun_sink import FleetView

    try:
        d = json.loads(text)
        return FleetView(str(d["segment"]), str(d["recording_id"]),
                         tuple(float(v) for v in d["origin_enu_m"]),  # type: ignore[arg-type]
                         int(d["index"]))
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"--rerun-fleet-view: {exc}") from None


def injected_faults_toml(injected: Sequence[Fault | SensorFault],
                         wind: Sequence[WindTerm] = ()) -> str:
    """The faults and wind injected into a flight (:attr:`Flight.injected`,
    :attr:`Simulation.injected_wind`) as a mission's [[fault]], [[sensor_fault]] and [[wind]]
    tables (TOML): added to the mission file, they fly the same faults and wind at the same
    times."""
    from autopilot.output.campaign import tomlw

    tables = {k: v for k, v in mission_faults(injected).items() if v}
    if wind:
        tables["wind"] = mission_wind(wind)
    return tomlw.dumps(tables, "The faults injected into a `flywing serve` flight (MAV_CMD_"
                       "INJECT_FAILURE, SIM_* parameters),\nas mission tables: add them to "
                       "its mission file to fly the same faults at the same times.")


def log_files(folder: Path) -> list[Path]:
    """The flight logs (.ulg) of ``folder``, oldest first (MAVLink log ids 1 … N)."""
    try:
        found = [p for p in folder.glob("*.ulg") if p.is_file()]
    except OSError:
        return []
    return sorted(found, key=lambda p: (p.stat().st_mtime, p.name))


def _doc(p: Param) -> str:
    """A parameter's description with its unit, for the ground station."""
    unit = f" ({p.unit})" if p.unit not in ("", "1") else ""
    return f"{p.description}{unit}"


__all__ = ["FlightEnvelope", "FlightVehicle", "Server", "TelemetryStreamer", "serve",
           "telemetry"]
