"""Mission files (``missions/*.toml``): parsed with :mod:`tomllib`, validated before flight.

No expression strings are evaluated: every schedule is data (piecewise-linear
points, steps, sines).  A bad file raises :class:`MissionError` naming the
file, the key and what is allowed; unknown keys are errors.  See
``missions/README.md`` for the format.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from autopilot.guidance.fence import Fence
from autopilot.guidance.navigator import RallyPoint
from autopilot.guidance.reference import ReferenceSpec, Schedule
from autopilot.world.battery import Battery
from autopilot.world.envelope import Envelope
from autopilot.world.scenario import Fault, WindTerm
from autopilot.world.sensors.base import Noise, Sensors
from autopilot.world.sensors.suite import FAULT_KINDS, SensorFault
from autopilot.world.sim import WorldSpec, initial_state

if TYPE_CHECKING:  # (guidance imports this module)
    from autopilot.guidance.navitems import NavItem

# autopilot.controllers.paper.scheme.CONFIG_NAMES
CONFIGS = ("default", "paper-exact", "full-order")
DRAGS = ("printed", "book")
PROP_AREAS = ("printed", "aerosonde")
SERVOS = ("ideal", "servo")
NOISE_SIGNALS = (
    "h_m", "v_mps", "gamma_rad", "alpha_rad", "q_radps", "throttle_pos", "throttle_rate_ps",
)
#: The [aircraft] table: the plant's parameters a mission may change (model error: the
#: controllers keep the nominal model), absolute SI values, with the range each is refused
#: outside and what it is (AircraftParams' field of the same name).
AIRCRAFT_KEYS: dict[str, tuple[float, float, str]] = {
    "mass_kg": (3.0, 40.0, "mass m (kg)"),
    "iyy_kgm2": (0.2, 6.0, "pitch inertia Iyy (kg·m²)"),
    "cl_alpha": (1.0, 8.0, "lift slope CL_α (1/rad)"),
    "cd0": (0.0, 0.2, "zero-lift drag CD0"),
    "k_ind": (0.1, 200.0, "induced-drag reading k: CD = CD0 + CL²/k"),
    "cm0": (-0.2, 0.2, "pitch moment Cm0"),
    "cm_alpha": (-3.0, -0.01, "pitch stiffness Cm_α (1/rad)"),
    "cm_de": (-3.0, -0.01, "elevator power Cm_δe (1/rad)"),
    "k_motor_mps": (20.0, 200.0, "motor constant KT (m/s)"),
    "zeta": (0.1, 3.0, "throttle-lag damping ξ"),
    "omega_n_radps": (1.0, 200.0, "throttle-lag natural frequency ωn (rad/s)"),
}
EXPECT_KEYS = {
    "after_s": "time from which the bounds apply (s)",
    "e_h_max_m": "max |e_h| after after_s (m)",
    "e_v_max_mps": "max |e_v| after after_s (m/s)",
    "e_h_rms_max_m": "RMS e_h over the scoring window (m)",
    "e_v_rms_max_mps": "RMS e_v over the scoring window (m/s)",
    "max_saturated_s": "longest continuous actuator saturation (s)",
    "completes": "true: the flight must not diverge; false: it must (paper-exact hazards)",
    "xtrack_rms_max_m": "RMS cross-track error on straight legs after capture (m; [[nav]] only)",
    "xtrack_capture_s": "time a leg is flown before its cross-track error counts (s; default 15)",
    "waypoints_in_order": "true: every waypoint passed within its acceptance radius, in order",
}
#: [expect] keys that need navigation items.
NAV_EXPECT_KEYS = ("xtrack_rms_max_m", "xtrack_capture_s", "waypoints_in_order")


class MissionError(ValueError):
    """A mission file that cannot be flown, with the file, key and reason."""


@dataclass(frozen=True, slots=True)
class Mission:
    """A validated mission."""

    path: Path
    name: str
    description: str
    duration_s: float
    dt_s: float
    drag: str
    config: str
    controllers: tuple[str, ...]
    seed: int
    score_from_s: float
    initial: Mapping[str, float]
    reference_kind: str  # 'paper' (printed profile) | 'schedule'
    shaped: bool
    altitude: Schedule | None
    airspeed: Schedule | None
    heading_deg: float | None
    wind: tuple[WindTerm, ...]
    faults: tuple[Fault, ...]
    noise: Noise
    gains: Mapping[str, float]
    expect: Mapping[str, float | bool]
    settle_band_h_m: float
    settle_band_v_mps: float
    expect_per_controller: Mapping[str, Mapping[str, float | bool]] = field(default_factory=dict)
    #: Propeller disc area: the paper's printed 0.20 m² or the Aerosonde 0.2027 m².
    prop_area: str = "printed"
    #: What is legal but probably not meant (an event after the end, an empty window).
    warnings: tuple[str, ...] = ()
    #: The sensor suite (default: ideal sensors, the paper's).
    sensors: Sensors = field(default_factory=Sensors)
    #: Control surfaces: 'ideal' (the paper's) or 'servo' (lag, rate limit, deadband).
    servos: str = "ideal"
    #: Navigation items ([[nav]] or [navigation].file), flown in AUTO from the start.
    nav: tuple[NavItem, ...] = ()
    #: NAV_PARAMS overrides from [navigation].
    nav_params: Mapping[str, float] = field(default_factory=dict)
    #: The plant's parameters changed from the nominal (the [aircraft] table; SI).
    aircraft: Mapping[str, float] = field(default_factory=dict)
    #: The geofence ([[fence]] zones) and the FAILSAFE_PARAMS values ([failsafe]).
    fence: Fence = field(default_factory=Fence)
    #: Rally points ([[rally]]): north, east (m of home), altitude (m MSL; None: RTL_ALTITUDE).
    rally: tuple[RallyPoint, ...] = ()
    #: The battery: its pack and its monitor's BATTERY_PARAMS ([battery]).
    battery: Battery = field(default_factory=Battery)

    def world(self) -> WorldSpec:
        """The world's part of the mission: what :class:`~autopilot.world.sim.Simulation`
        is built from."""
        return WorldSpec(dt_s=self.dt_s, seed=self.seed, initial=initial_state(self.initial),
                         wind=self.wind, faults=self.faults, noise=self.noise,
                         sensors=self.sensors)

    def reference_spec(self) -> ReferenceSpec:
        """The reference's part of the mission: what
        :class:`~autopilot.guidance.reference.ReferenceSource` is built from."""
        return ReferenceSpec(kind=self.reference_kind, shaped=self.shaped,
                             altitude=self.altitude, airspeed=self.airspeed)

    def expect_for(self, controller: str) -> dict[str, float | bool]:
        """The [expect] criteria of one controller: the common ones, overridden by its own."""
        out = dict(self.expect)
        out.update(self.expect_per_controller.get(controller, {}))
        return out

    def events(self) -> list[tuple[float, str]]:
        """Mission events (time, label) in time order: faults, wind steps, sensor faults."""
        ev = [(f.at_s, f"{f.surface} fault ({100 * (1 - f.effectiveness):.0f} % loss)")
              for f in self.faults]
        ev += [(w.at_s, "wind step") for w in self.wind if w.kind == "step"]
        ev += [(f.at_s, f.label()) for f in self.sensors.faults]
        merged: list[tuple[float, str]] = []
        for t, label in sorted(ev):  # events at the same time share one window
            if merged and merged[-1][0] == t:
                merged[-1] = (t, f"{merged[-1][1]} + {label}")
            else:
                merged.append((t, label))
        return merged


def _err(path: Path, key: str, msg: str) -> MissionError:
    return MissionError(f"{path}: [{key}] {msg}")


def _check_keys(path: Path, where: str, table: Mapping[str, Any], allowed: set[str]) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise _err(path, where, f"unknown key(s) {unknown}; allowed: {sorted(allowed)}")


def _num(path: Path, key: str, v: Any, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise _err(path, key, f"must be a number, got {v!r}")
    x = float(v)
    if not math.isfinite(x) or not lo <= x <= hi:
        raise _err(path, key, f"must be a finite number in [{lo}, {hi}], got {v!r}")
    return x


def _schedule(path: Path, key: str, tab: Any, lo: float, hi: float) -> Schedule:
    if not isinstance(tab, dict):
        raise _err(path, key, "must be a table {kind = ..., points = [[t_s, value], ...]}")
    _check_keys(path, key, tab, {"kind", "points"})
    kind = tab.get("kind", "piecewise-linear")
    if kind not in ("piecewise-linear", "steps"):
        raise _err(path, f"{key}.kind", f"must be 'piecewise-linear' or 'steps', got {kind!r}")
    pts_raw = tab.get("points")
    if not isinstance(pts_raw, list) or not pts_raw:
        raise _err(path, f"{key}.points", "must be a non-empty list of [t_s, value] pairs")
    pts: list[tuple[float, float]] = []
    for i, pr in enumerate(pts_raw):
        if not isinstance(pr, list) or len(pr) != 2:
            raise _err(path, f"{key}.points[{i}]", f"must be [t_s, value], got {pr!r}")
        t = _num(path, f"{key}.points[{i}][0]", pr[0], 0.0)
        v = _num(path, f"{key}.points[{i}][1]", pr[1], lo, hi)
        if pts and t <= pts[-1][0]:
            raise _err(path, f"{key}.points[{i}]", "times must strictly increase")
        pts.append((t, v))
    return Schedule(kind, tuple(pts))


def _table_array(p: Path, raw: Mapping[str, Any], name: str) -> list[tuple[str, dict[str, Any]]]:
    """The [[name]] array of tables as (key for messages, table) pairs, checked for shape."""
    items = raw.get(name, [])
    if not isinstance(items, list):
        raise _err(p, name, f"must be an array of tables [[{name}]]")
    out = []
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise _err(p, f"{name}[{i}]", "must be a table")
        out.append((f"{name}[{i}]", item))
    return out


def _expect_table(p: Path, where: str, tab: Any) -> dict[str, float | bool]:
    if not isinstance(tab, dict):
        raise _err(p, where, "must be a table of criteria")
    _check_keys(p, where, tab, set(EXPECT_KEYS))
    out: dict[str, float | bool] = {}
    for k, v in tab.items():
        if k in ("completes", "waypoints_in_order"):
            if not isinstance(v, bool):
                raise _err(p, f"{where}.{k}", f"must be true or false, got {v!r}")
            out[k] = v
        else:
            out[k] = _num(p, f"{where}.{k}", v, 0.0)
    return out


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission file; raise :class:`MissionError` on any problem."""
    p = Path(path)
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise MissionError(f"{p}: no such mission file") from exc
    except IsADirectoryError as exc:
        raise MissionError(f"{p}: is a directory; a mission is a TOML file") from exc
    except UnicodeDecodeError as exc:
        raise MissionError(f"{p}: not UTF-8 text (byte {exc.start}); a mission is a TOML "
                           "text file") from exc
    except OSError as exc:
        raise MissionError(f"{p}: cannot be read: {exc.strerror or exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise MissionError(f"{p}: not valid TOML: {exc}") from exc
    except RecursionError as exc:  # absurdly nested arrays or tables
        raise MissionError(f"{p}: nested too deeply to be a mission") from exc
    return parse_mission(raw, p)


def _sensors_table(p: Path, raw: Mapping[str, Any], duration: float,
                   warnings: list[str]) -> Sensors:
    """The [sensors] table and the [[sensor_fault]] array."""
    from autopilot.world.sensors.presets import PRESET_NAMES, SPEC_FIELDS, spec_for

    sn = raw.get("sensors", {})
    if not isinstance(sn, dict):
        raise _err(p, "sensors", "must be a table")
    _check_keys(p, "sensors", sn, {"preset", *SPEC_FIELDS})
    preset = sn.get("preset", "ideal")
    if preset not in PRESET_NAMES:
        raise _err(p, "sensors.preset", f"must be one of {list(PRESET_NAMES)}, got {preset!r}")
    over = {k: _num(p, f"sensors.{k}", v, 0.0) for k, v in sn.items() if k != "preset"}
    if preset == "ideal" and over:
        raise _err(p, "sensors", f"{sorted(over)} set, but preset 'ideal' has no sensor "
                                 "fields: name a realistic preset")
    if preset != "ideal":
        try:
            spec_for(preset, over)
        except ValueError as exc:
            raise _err(p, "sensors", str(exc)) from exc
    faults = []
    for key, f in _table_array(p, raw, "sensor_fault"):
        _check_keys(p, key, f, {"kind", "at_s", "duration_s", "value_m", "axis", "north_m",
                                "east_m", "scale", "pressure_pa"})
        kind = f.get("kind")
        if kind not in FAULT_KINDS:
            raise _err(p, f"{key}.kind", f"must be one of {FAULT_KINDS}, got {kind!r}")
        if preset == "ideal":
            raise _err(p, key, "a sensor fault needs a realistic [sensors] preset")
        at_s = _num(p, f"{key}.at_s", f.get("at_s"), 0.0)
        if at_s > duration:
            warnings.append(f"{p}: [{key}.at_s] {at_s:g} s is after the end of the mission "
                            f"({duration:g} s): it will not happen")
        dur = (_num(p, f"{key}.duration_s", f["duration_s"], 0.0, 3600.0)
               if "duration_s" in f else math.inf)  # absent: to the end of the flight
        value = _num(p, f"{key}.value_m", f.get("value_m", 0.0), -1000.0, 1000.0)
        if kind == "baro_step" and "value_m" not in f:
            raise _err(p, f"{key}.value_m", "is required for a baro_step (the jump, m)")
        axes = "xyz" if kind == "accel_stuck" else "pqr"
        axis = f.get("axis", axes[0] if kind == "accel_stuck" else "q")
        if not (isinstance(axis, str) and len(axis) == 1 and axis in axes):
            raise _err(p, f"{key}.axis", f"must be one of {', '.join(axes)}, got {axis!r}")
        north = _num(p, f"{key}.north_m", f.get("north_m", 0.0), -10_000.0, 10_000.0)
        east = _num(p, f"{key}.east_m", f.get("east_m", 0.0), -10_000.0, 10_000.0)
        if ("north_m" in f or "east_m" in f) != (kind == "gps_glitch"):
            raise _err(p, key, "north_m/east_m (the offset, m) go with a gps_glitch, and a "
                               "gps_glitch needs one of them")
        if kind == "gps_glitch":
            value = north
        if ("scale" in f) != (kind == "noise_scale"):
            raise _err(p, key, "scale (the noise's factor) goes with a noise_scale, and a "
                               "noise_scale needs it")
        if kind == "noise_scale":
            value = _num(p, f"{key}.scale", f["scale"], 0.0, 10.0)
        if "pressure_pa" in f and kind != "pitot_blocked":
            raise _err(p, f"{key}.pressure_pa", "goes with a pitot_blocked (what it reads)")
        if kind == "pitot_blocked":
            value = _num(p, f"{key}.pressure_pa", f.get("pressure_pa", 0.0), 0.0, 10_000.0)
        faults.append(SensorFault(kind, at_s, dur, value, axis, east))
    return Sensors(preset, over, tuple(sorted(faults, key=lambda f: f.at_s)))


#: [initial] alpha_deg's range (deg): given, or the trim's.
ALPHA_INITIAL_DEG = (-10.0, 20.0)


def _trimmed(p: Path, initial: dict[str, float], drag: str, prop_area: str,
             aircraft: Mapping[str, float]) -> dict[str, float]:
    """[initial] with the α and δT it leaves out filled from the trim of the mission's
    aircraft for steady flight at its airspeed, flight-path angle and height (the plant's
    density there); what it gives is kept.  MissionError when there is no trim."""
    from dataclasses import replace

    from autopilot.model.atmosphere import density_kgm3
    from autopilot.model.dynamics import trim
    from autopilot.model.params import params_for
    from autopilot.world.plant import InitialState

    base = InitialState()
    h = initial.get("h_m", base.h_m)
    v = initial.get("v_mps", base.v_mps)
    gamma = math.radians(initial["gamma_deg"]) if "gamma_deg" in initial else base.gamma_rad
    params = replace(params_for(drag, prop_area), **aircraft)  # type: ignore[arg-type]
    try:
        t = trim(params, v, gamma, rho=density_kgm3(h, params.rho_kgm3))
    except ValueError as exc:
        raise _err(p, "initial", f"{exc}; give alpha_deg and throttle_pos to start untrimmed"
                   ) from None
    lo, hi = ALPHA_INITIAL_DEG
    if "alpha_deg" not in initial and not lo <= math.degrees(t.alpha_rad) <= hi:
        raise _err(p, "initial", f"the trim at V = {v:g} m/s needs alpha "
                   f"{math.degrees(t.alpha_rad):.1f} deg, outside alpha_deg's [{lo:g}, {hi:g}]; "
                   "give alpha_deg and throttle_pos to start untrimmed")
    out = dict(initial)
    out.setdefault("alpha_deg", math.degrees(t.alpha_rad))
    out.setdefault("throttle_pos", t.throttle)
    return out


def _aircraft_table(p: Path, raw: Mapping[str, Any], drag: str, prop_area: str
                    ) -> dict[str, float]:
    """The [aircraft] table: plant parameters in their ranges, and a consistent aircraft."""
    from dataclasses import replace

    from autopilot.model.params import params_for

    ac = raw.get("aircraft", {})
    if not isinstance(ac, dict):
        raise _err(p, "aircraft", "must be a table of plant parameters")
    _check_keys(p, "aircraft", ac, set(AIRCRAFT_KEYS))
    vals = {k: _num(p, f"aircraft.{k}", v, *AIRCRAFT_KEYS[k][:2]) for k, v in ac.items()}
    try:
        replace(params_for(drag, prop_area), **vals)  # type: ignore[arg-type]
    except ValueError as exc:
        raise _err(p, "aircraft", str(exc)) from exc
    return vals


def parse_mission(raw: Mapping[str, Any], p: Path) -> Mission:
    """Validate a parsed mission table (see :func:`load_mission`)."""
    _check_keys(p, "top level", raw, {
        "mission", "initial", "reference", "wind", "fault", "noise", "controller", "expect",
        "sensors", "sensor_fault", "nav", "navigation", "aircraft", "failsafe", "fence",
        "rally", "battery",
    })
    m = raw.get("mission")
    if not isinstance(m, dict):
        raise _err(p, "mission", "a [mission] table is required")
    _check_keys(p, "mission", m, {
        "name", "description", "duration_s", "dt_s", "drag", "prop_area", "config", "controllers",
        "seed", "servos",
        "score_from_s", "settle_band_h_m", "settle_band_v_mps",
    })
    name = m.get("name", p.stem)
    if not isinstance(name, str) or not name:
        raise _err(p, "mission.name", "must be a non-empty string")
    if "duration_s" not in m:
        raise _err(p, "mission.duration_s", "is required: the simulated flight time in s, "
                                            "0.01 … 3600")
    duration = _num(p, "mission.duration_s", m["duration_s"], 0.01, 3600.0)
    dt = _num(p, "mission.dt_s", m.get("dt_s", 0.001), 1e-4, 0.01)
    drag = m.get("drag", "printed")
    if drag not in DRAGS:
        raise _err(p, "mission.drag", f"must be one of {DRAGS}, got {drag!r}")
    prop_area = m.get("prop_area", "printed")
    if prop_area not in PROP_AREAS:
        raise _err(p, "mission.prop_area", f"must be one of {PROP_AREAS}, got {prop_area!r}")
    servos = m.get("servos", "ideal")
    if servos not in SERVOS:
        raise _err(p, "mission.servos", f"must be one of {SERVOS}, got {servos!r}")
    config = m.get("config", "default")
    if config not in CONFIGS:
        raise _err(p, "mission.config", f"must be one of {CONFIGS}, got {config!r}")
    from autopilot import controllers as registry  # late import: the registry loads the laws

    known = registry.names()
    ctrls = m.get("controllers", ["ccntsm-hsmo"])
    if isinstance(ctrls, str):
        ctrls = list(known) if ctrls == "all" else [ctrls]
    if (not isinstance(ctrls, list) or not ctrls
            or any(not isinstance(c, str) or c not in known for c in ctrls)):
        raise _err(p, "mission.controllers", f"must be 'all' or a list from {known}")
    seed = m.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err(p, "mission.seed", f"must be an integer ≥ 0, got {seed!r}")
    score_from = _num(p, "mission.score_from_s", m.get("score_from_s", 0.0), 0.0, duration)

    ini = raw.get("initial", {})
    allowed_ini = {"h_m", "v_mps", "gamma_deg", "alpha_deg", "q_radps", "throttle_pos",
                   "throttle_rate_ps", "heading_deg", "lat_deg", "lon_deg"}
    if not isinstance(ini, dict):
        raise _err(p, "initial", "must be a table")
    _check_keys(p, "initial", ini, allowed_ini)
    bounds = {"h_m": (1.0, 5000.0), "v_mps": (10.0, 60.0), "gamma_deg": (-30.0, 30.0),
              "alpha_deg": ALPHA_INITIAL_DEG, "q_radps": (-2.0, 2.0), "throttle_pos": (0.0, 1.0),
              "throttle_rate_ps": (-10.0, 10.0), "heading_deg": (-360.0, 360.0),
              "lat_deg": (-85.0, 85.0), "lon_deg": (-180.0, 180.0)}
    initial = {k: _num(p, f"initial.{k}", v, *bounds[k]) for k, v in ini.items()}

    ref = raw.get("reference", {"kind": "paper"})
    if not isinstance(ref, dict):
        raise _err(p, "reference", "must be a table")
    _check_keys(p, "reference", ref, {"kind", "shaped", "altitude", "airspeed", "heading_deg"})
    rkind = ref.get("kind", "schedule")
    if rkind not in ("paper", "schedule"):
        raise _err(p, "reference.kind", f"must be 'paper' or 'schedule', got {rkind!r}")
    shaped = ref.get("shaped", rkind != "paper")
    if not isinstance(shaped, bool):
        raise _err(p, "reference.shaped", f"must be true or false, got {shaped!r}")
    alt = spd = None
    if rkind == "schedule":
        if "altitude" not in ref or "airspeed" not in ref:
            raise _err(p, "reference", "kind 'schedule' needs both altitude and airspeed tables")
        alt = _schedule(p, "reference.altitude", ref["altitude"], 1.0, 5000.0)
        spd = _schedule(p, "reference.airspeed", ref["airspeed"], 15.0, 45.0)
    elif "altitude" in ref or "airspeed" in ref:
        raise _err(p, "reference", "kind 'paper' takes no altitude/airspeed schedules")
    heading = ref.get("heading_deg")
    if heading is not None:
        heading = _num(p, "reference.heading_deg", heading, -360.0, 360.0)

    winds = []
    for key, w in _table_array(p, raw, "wind"):
        kind = w.get("kind")
        allowed = {
            "constant": {"kind", "headwind_mps", "ned_mps"},
            "sine": {"kind", "amplitude_mps", "omega_radps", "phase_rad", "start_s"},
            "step": {"kind", "at_s", "headwind_mps", "ned_mps"},
            "turbulence": {"kind", "severity", "wind_at_6m_mps", "at_s"},
        }
        if not isinstance(kind, str) or kind not in allowed:
            raise _err(p, f"{key}.kind", f"must be one of {sorted(allowed)}, got {kind!r}")
        _check_keys(p, key, w, allowed[kind])
        ned = w.get("ned_mps", [0.0, 0.0, 0.0])
        if not isinstance(ned, list) or len(ned) != 3:
            raise _err(p, f"{key}.ned_mps", "must be [north, east, down] in m/s")
        sev = w.get("severity", 0)
        low = 0 if w.get("at_s", 0.0) else 1  # (a later term may end the turbulence: 0)
        if kind == "turbulence" and (isinstance(sev, bool) or sev not in range(low, 8)):
            raise _err(p, f"{key}.severity", f"must be an integer {low}..7, got {sev!r}")
        winds.append(WindTerm(
            kind=kind,
            headwind_mps=_num(p, f"{key}.headwind_mps", w.get("headwind_mps", 0.0), -30.0, 30.0),
            ned_mps=tuple(_num(p, f"{key}.ned_mps", v, -30.0, 30.0) for v in ned),  # type: ignore[arg-type]
            amplitude_mps=_num(p, f"{key}.amplitude_mps", w.get("amplitude_mps", 0.0), 0.0, 20.0),
            omega_radps=_num(p, f"{key}.omega_radps", w.get("omega_radps", 1.0), 0.0, 100.0),
            phase_rad=_num(p, f"{key}.phase_rad", w.get("phase_rad", 0.0)),
            start_s=_num(p, f"{key}.start_s", w.get("start_s", 0.0), 0.0),
            at_s=_num(p, f"{key}.at_s", w.get("at_s", 0.0), 0.0),
            severity=int(sev),
            wind_at_6m_mps=_num(p, f"{key}.wind_at_6m_mps", w.get("wind_at_6m_mps", 0.0), 0.0,
                                30.0),
        ))

    worst = (sum(abs(w.headwind_mps) + w.amplitude_mps for w in winds)
             + max((sum(abs(w.ned_mps[i]) for w in winds) for i in range(3)), default=0.0))
    # A wind change of W moves the airspeed by up to W at once: the summed terms must leave
    # the start airspeed inside the divergence envelope's floor.
    v0 = initial.get("v_mps", 25.0)  # (InitialState's default airspeed)
    v_floor = Envelope().v_min_mps
    margin = v0 - v_floor
    if worst > margin:
        raise _err(p, "wind", f"the wind terms can add up to {worst:.1f} m/s; at most "
                              f"{margin:.1f} m/s in all (the start airspeed {v0:g} m/s less "
                              f"the {v_floor:g} m/s floor of the flight envelope)")
    warnings: list[str] = []
    for i, term in enumerate(winds):
        if term.kind == "step" and term.at_s > duration:
            warnings.append(f"{p}: [wind[{i}].at_s] {term.at_s:g} s is after the end of the "
                            f"mission ({duration:g} s): it will not happen")

    faults = []
    for key, f in _table_array(p, raw, "fault"):
        _check_keys(p, key, f, {"surface", "at_s", "effectiveness"})
        if f.get("surface") not in ("elevator", "throttle"):
            raise _err(p, f"{key}.surface", f"must be 'elevator' or 'throttle', got "
                                           f"{f.get('surface')!r}")
        at_s = _num(p, f"{key}.at_s", f.get("at_s"), 0.0)
        if at_s > duration:
            warnings.append(f"{p}: [{key}.at_s] {at_s:g} s is after the end of the mission "
                            f"({duration:g} s): it will not happen")
        faults.append(Fault(
            f["surface"], at_s, _num(p, f"{key}.effectiveness", f.get("effectiveness"), 0.0, 1.0),
        ))

    nz = raw.get("noise", {})
    if not isinstance(nz, dict):
        raise _err(p, "noise", "must be a table")
    _check_keys(p, "noise", nz, {"kind", *NOISE_SIGNALS})
    nkind = nz.get("kind", "uniform")
    if nkind not in ("uniform", "gaussian"):
        raise _err(p, "noise.kind", f"must be 'uniform' or 'gaussian', got {nkind!r}")
    amps = {k: _num(p, f"noise.{k}", v, 0.0, 10.0) for k, v in nz.items() if k != "kind"}

    sensors = _sensors_table(p, raw, duration, warnings)
    if sensors.preset != "ideal" and any(a > 0.0 for a in amps.values()):
        raise _err(p, "noise", "additive [noise] and a realistic [sensors] preset do not mix: "
                               "use the preset's fields (e.g. noise_scale) instead")

    aircraft = _aircraft_table(p, raw, drag, prop_area)
    if "alpha_deg" not in initial or "throttle_pos" not in initial:
        initial = _trimmed(p, initial, drag, prop_area, aircraft)

    gains = raw.get("controller", {})
    if not isinstance(gains, dict):
        raise _err(p, "controller", "must be a table of gain overrides")
    specs = [registry.get(c) for c in ctrls]
    tunable = {name for s in specs for name in s.parameters.names}
    _check_keys(p, "controller", gains, tunable)
    gains_v = {k: _num(p, f"controller.{k}", v) for k, v in gains.items()}

    exp = raw.get("expect", {})
    if not isinstance(exp, dict):
        raise _err(p, "expect", "must be a table")
    _check_keys(p, "expect", exp, set(EXPECT_KEYS) | set(known))
    expect = _expect_table(p, "expect", {k: v for k, v in exp.items() if k in EXPECT_KEYS})
    expect_per = {
        c: _expect_table(p, f"expect.{c}", exp[c]) for c in known if c in exp
    }
    for where, tab in (("expect", expect), *((f"expect.{c}", t) for c, t in expect_per.items())):
        after = tab.get("after_s")
        if after is not None and not float(after) < duration:
            warnings.append(f"{p}: [{where}.after_s] {float(after):g} s is not before the end "
                            f"of the mission ({duration:g} s): its maxima cannot be judged and "
                            "will fail")
    for spec in specs:  # refused now, by each controller's parameter rules, not mid-flight
        own = spec.own_params(gains_v)
        if not own:
            continue
        try:
            spec.make_config(config, own)
        except ValueError as exc:
            bad = next((k for k in own if k in str(exc)), "")
            raise _err(p, f"controller.{bad}" if bad else "controller", str(exc)) from exc

    nav, nav_params = _navigation(p, raw, initial)
    if not nav:
        for where, tab in (("expect", expect),
                           *((f"expect.{c}", t) for c, t in expect_per.items())):
            needs_nav = sorted(set(tab) & set(NAV_EXPECT_KEYS))
            if needs_nav:
                raise _err(p, where, f"{needs_nav} need navigation items ([[nav]] or "
                                     "[navigation].file)")

    fence, rally = _fence_and_rally(p, raw)
    return Mission(
        nav=nav, nav_params=nav_params, fence=fence, rally=rally, battery=_battery(p, raw),
        path=p, name=name, description=str(m.get("description", "")), duration_s=duration,
        warnings=tuple(warnings),
        dt_s=dt, drag=drag, prop_area=prop_area, config=config, controllers=tuple(ctrls), seed=seed,
        score_from_s=score_from, initial=initial, reference_kind=rkind, shaped=shaped,
        altitude=alt, airspeed=spd, heading_deg=heading, wind=tuple(winds),
        faults=tuple(sorted(faults, key=lambda f: f.at_s)), noise=Noise(nkind, amps),
        gains=gains_v, expect=expect, sensors=sensors, servos=servos, aircraft=aircraft,
        expect_per_controller=expect_per,
        settle_band_h_m=_num(p, "mission.settle_band_h_m", m.get("settle_band_h_m", 0.5), 0.0),
        settle_band_v_mps=_num(p, "mission.settle_band_v_mps", m.get("settle_band_v_mps", 0.2),
                               0.0),
    )


def _navigation(p: Path, raw: Mapping[str, Any], initial: Mapping[str, float]
                ) -> tuple[tuple[NavItem, ...], dict[str, float]]:
    """The [navigation] table (NAV_PARAMS overrides, ``file``) and the [[nav]] items, checked
    against the navigator's rules and the flight envelope (home: the start point, from the
    [initial] table ``initial``)."""
    from autopilot.core.parameters import NAV_PARAMS
    from autopilot.guidance.navigator import Navigator, NavParams
    from autopilot.mission.navfiles import NavFileError, items_from_tables, load_nav_file

    nv = raw.get("navigation", {})
    if not isinstance(nv, dict):
        raise _err(p, "navigation", "must be a table")
    _check_keys(p, "navigation", nv, {"file", *NAV_PARAMS.names})
    params = {k: v for k, v in nv.items() if k != "file"}
    try:
        NavParams.from_values(params)
    except ValueError as exc:
        raise _err(p, "navigation", str(exc)) from None
    ic = initial_state(initial)
    home = (ic.lat_rad, ic.lon_rad, ic.terrain_m)
    tables = _table_array(p, raw, "nav")
    try:
        items = items_from_tables(str(p), tables, home)
        if "file" in nv:
            if tables:
                raise _err(p, "navigation.file", "give [[nav]] items or a file, not both")
            f = nv["file"]
            if not isinstance(f, str) or not f:
                raise _err(p, "navigation.file", f"must be a file name, got {f!r}")
            items = load_nav_file(p.parent / f, home)
    except NavFileError as exc:
        raise MissionError(str(exc)) from None
    try:
        Navigator(home[2], params=NavParams.from_values(params)).load_mission(items)
    except ValueError as exc:
        raise _err(p, "nav", str(exc)) from None
    return tuple(items), {k: float(v) for k, v in params.items()}


def _battery(p: Path, raw: Mapping[str, Any]) -> Battery:
    """The [battery] table: ``enabled`` (true by default: a table is a battery), the pack's
    keys (PACK_KEYS) and BATTERY_PARAMS; no table, no battery."""
    from autopilot.core.parameters import BATTERY_PARAMS
    from autopilot.world.battery import PACK_KEYS

    if "battery" not in raw:
        return Battery()
    t = raw["battery"]
    if not isinstance(t, dict):
        raise _err(p, "battery", "must be a table")
    _check_keys(p, "battery", t, {"enabled", *PACK_KEYS, *BATTERY_PARAMS.names})
    enabled = t.get("enabled", True)
    if not isinstance(enabled, bool):
        raise _err(p, "battery.enabled", f"must be true or false, got {enabled!r}")
    pack = {k: _num(p, f"battery.{k}", v, *PACK_KEYS[k][:2]) for k, v in t.items()
            if k in PACK_KEYS}
    values = {k: _num(p, f"battery.{k}", v) for k, v in t.items() if k in BATTERY_PARAMS}
    try:
        return Battery(pack, values, enabled)
    except ValueError as exc:
        raise _err(p, "battery", str(exc)) from None


#: [[fence]] keys by zone kind (besides ``kind``).
FENCE_KINDS = {
    "inclusion_polygon": ("points_m",), "exclusion_polygon": ("points_m",),
    "inclusion_circle": ("north_m", "east_m", "radius_m"),
    "exclusion_circle": ("north_m", "east_m", "radius_m"),
    "return_point": ("north_m", "east_m"),
}


def _fence_and_rally(p: Path, raw: Mapping[str, Any]) -> tuple[Fence, tuple[RallyPoint, ...]]:
    """The [failsafe] table (FAILSAFE_PARAMS), the [[fence]] zones and return point, and the
    [[rally]] points (north_m, east_m of home; alt_m MSL, optional)."""
    from autopilot.core.parameters import FAILSAFE_PARAMS
    from autopilot.guidance.fence import FenceZone, failsafe_values
    from autopilot.world.envelope import FlightEnvelope
    from autopilot.world.plant import InitialState

    fs = raw.get("failsafe", {})
    if not isinstance(fs, dict):
        raise _err(p, "failsafe", "must be a table")
    _check_keys(p, "failsafe", fs, set(FAILSAFE_PARAMS.names))
    zones: list[FenceZone] = []
    ret: tuple[float, float] | None = None
    for key, t in _table_array(p, raw, "fence"):
        kind = t.get("kind")
        if kind not in FENCE_KINDS:
            raise _err(p, f"{key}.kind", f"must be one of {sorted(FENCE_KINDS)}, got {kind!r}")
        _check_keys(p, key, t, {"kind", *FENCE_KINDS[kind]})
        missing = [k for k in FENCE_KINDS[kind] if k not in t]
        if missing:
            raise _err(p, key, f"a {kind} needs {missing}")
        try:
            if kind == "return_point":
                if ret is not None:
                    raise ValueError("a fence has one return point; this is a second")
                ret = (_num(p, f"{key}.north_m", t["north_m"]),
                       _num(p, f"{key}.east_m", t["east_m"]))
            elif kind.endswith("polygon"):
                pts = t["points_m"]
                if not isinstance(pts, list) or not all(
                        isinstance(q, list) and len(q) == 2 for q in pts):
                    raise ValueError("points_m must be a list of [north_m, east_m] pairs")
                zones.append(FenceZone("polygon", kind.startswith("inclusion"), tuple(
                    (_num(p, f"{key}.points_m", a), _num(p, f"{key}.points_m", b))
                    for a, b in pts)))
            else:
                zones.append(FenceZone(
                    "circle", kind.startswith("inclusion"),
                    centre_ne_m=(_num(p, f"{key}.north_m", t["north_m"]),
                                 _num(p, f"{key}.east_m", t["east_m"])),
                    radius_m=_num(p, f"{key}.radius_m", t["radius_m"])))
        except ValueError as exc:
            if isinstance(exc, MissionError):
                raise
            raise _err(p, key, str(exc)) from None
    try:
        values = failsafe_values(fs)
    except ValueError as exc:
        raise _err(p, "failsafe", str(exc)) from None
    try:
        fence = Fence(tuple(zones), ret, values)
    except ValueError as exc:  # (the number of zones, the return point)
        raise _err(p, "fence", str(exc)) from None
    rally: list[RallyPoint] = []
    home_alt = InitialState().terrain_m
    env = FlightEnvelope()
    for key, t in _table_array(p, raw, "rally"):
        _check_keys(p, key, t, {"north_m", "east_m", "alt_m"})
        if "north_m" not in t or "east_m" not in t:
            raise _err(p, key, "a rally point needs north_m and east_m")
        alt = _num(p, f"{key}.alt_m", t["alt_m"]) if "alt_m" in t else None
        reason = env.check(alt, None, home_alt)
        if reason is not None:
            raise _err(p, f"{key}.alt_m", reason)
        rally.append((_num(p, f"{key}.north_m", t["north_m"], -1e6, 1e6),
                      _num(p, f"{key}.east_m", t["east_m"], -1e6, 1e6), alt))
    return fence, tuple(rally)


def with_nav_file(mission: Mission, path: Path) -> Mission:
    """``mission`` flying the items of a ``.plan`` or ``QGC WPL 110`` file instead of its own
    (``flywing fly --nav``); MissionError names the file, item and reason."""
    from dataclasses import replace

    from autopilot.guidance.navigator import Navigator, NavParams
    from autopilot.mission.navfiles import NavFileError, load_nav_file

    ic = mission.world().initial
    try:
        items = load_nav_file(Path(path), (ic.lat_rad, ic.lon_rad, ic.terrain_m))
        Navigator(ic.terrain_m, params=NavParams.from_values(mission.nav_params)
                  ).load_mission(items)
    except NavFileError as exc:
        raise MissionError(str(exc)) from None
    except ValueError as exc:
        raise MissionError(f"{path}: {exc}") from None
    if not items:
        raise MissionError(f"{path}: no navigation items")
    return replace(mission, nav=tuple(items))
