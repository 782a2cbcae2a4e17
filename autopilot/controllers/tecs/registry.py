"""``tecs``: ArduPlane's Total Energy Control System and pitch controller as a registered
controller, the baseline a reader of flywing's results compares the paper's law with.

The law is the port of ``AP_TECS.cpp`` at ArduPilot commit 0009b9d8 and of
``AP_PitchController`` on ``AC_PID`` (docs/tecs_port.md), flown by
:mod:`autopilot.controllers.tecs.law`.  Its parameters keep ArduPilot's names, units,
documented ranges and defaults: ``TECS_*`` (AP_TECS), ``PTCH2SRV_*`` and ``PTCH_RATE_*``
(AP_PitchController) and ArduPlane's own (``ARSPD_FBW_*``, ``THR_*``, ``LIM_PITCH_*`` …, the
names of the ArduPlane version of that commit).

Configurations (TECS has no paper-exact form, the paper does not fly it):

* ``paper-exact`` — **ArduPilot's defaults**, as an ArduPlane user sets them up for this
  airframe: every gain as ArduPilot ships it, and the set-up values no user leaves at their
  defaults measured on the flywing (:data:`SETUP`, docs/tecs.md "Set-up"): the airspeed
  envelope and cruise speed, the throttle range and the climb and sink rates it gives, and
  the cruise throttle and elevator trim from the trim solver.
* ``default`` — **tuned for the flywing** (:data:`TUNED`, docs/tecs.md "Tuning").
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

from autopilot.controllers.base import ControllerSpec, register
from autopilot.controllers.tecs.law import DIAG_FIELDS, TecsDiagnostics, TecsLaw, law_vector
from autopilot.core.messages import Command, LongitudinalReference, Measurement
from autopilot.core.parameters import Param, ParamTable
from autopilot.core.signals import Signal, signal
from autopilot.model.dynamics import trim
from autopilot.model.params import AircraftParams
from autopilot.tick.ap_pitch import PITCH_RANGES, PitchParams
from autopilot.tick.ap_tecs import PLANE_RANGES, TECS_RANGES, PlaneParams, TecsParams

NAME = "tecs"
#: TRIM_THROTTLE's value meaning "the trim solver's cruise throttle at TRIM_ARSPD_CM" (an
#: ArduPlane user measures it in level flight; flywing solves for it on the mission's model).
TRIM_FROM_SOLVER = -1.0


@dataclass(frozen=True)
class TecsConfig:
    """One TECS configuration: AP_TECS's, ArduPlane's and the pitch controller's parameters
    (ArduPilot's units), and a label.  ``trim_throttle_pct`` is TRIM_THROTTLE (%), or
    :data:`TRIM_FROM_SOLVER`; ``plane.TRIM_THROTTLE`` is ignored for it.
    ``follow_trajectory``: the height demand is the reference's trajectory, not
    HDEM_TCONST-lagged (flywing's deviation, docs/tecs.md)."""

    label: str
    tecs: TecsParams
    plane: PlaneParams
    pitch: PitchParams
    trim_throttle_pct: float = TRIM_FROM_SOLVER
    follow_trajectory: bool = True


#: The set-up values of this airframe (docs/tecs.md "Set-up" measures each): the flywing's
#: 18–35 m/s envelope and 25 m/s cruise; the whole throttle, because after the paper's 20 %
#: throttle fault level flight at 25 m/s needs 68 % of it (the trim solver); and the climb
#: and sink rates that throttle range gives, capped at the ends of ArduPilot's ranges
#: (measured: 108 m/s of climb at full throttle and 46 m/s of sink at idle, in energy-rate
#: terms, at 25 m/s).
SETUP_TECS = {"CLMB_MAX": 20.0, "SINK_MIN": 10.0}
SETUP_PLANE = {"ARSPD_FBW_MIN": 18.0, "ARSPD_FBW_MAX": 35.0, "TRIM_ARSPD_CM": 2500.0,
               "THR_MIN": 0.0, "THR_MAX": 100.0}
ARDUPILOT = TecsConfig("paper-exact", TecsParams(**SETUP_TECS), PlaneParams(**SETUP_PLANE),
                       PitchParams())
#: flywing's tuned values (ArduPilot units) over :data:`ARDUPILOT`: ``python
#: tools/tune_tecs.py`` on its tuning set (docs/tecs.md "Tuning"; log in
#: docs/tecs_tuning.log).
TUNED: dict[str, float] = {
    "TECS_TIME_CONST": 3.0042, "TECS_THR_DAMP": 0.7312, "TECS_INTEG_GAIN": 0.4976,
    "TECS_PTCH_DAMP": 0.3065, "TECS_SPDWEIGHT": 0.2918, "TECS_VERT_ACC": 9.6546,
    "PTCH_RATE_P": 0.3477, "PTCH_RATE_I": 0.014, "PTCH_RATE_D": 0.0299, "PTCH_RATE_FF": 1.0808,
    "PTCH2SRV_TCONST": 0.4079,
}


def config_named(name: str) -> TecsConfig:
    """'default' (tuned for the flywing), 'paper-exact' (ArduPilot's defaults, set up);
    'full-order' — a configuration of the paper's observers, which TECS has not — is its
    default, labelled as asked."""
    if name in ("default", "full-order"):
        return replace(_apply(ARDUPILOT, TUNED), label=name)
    if name == "paper-exact":
        return ARDUPILOT
    raise ValueError(f"configuration must be 'default', 'paper-exact' or 'full-order', got "
                     f"{name!r}")


# --- parameters: (name, record, field, unit, description) ----------------------------------
_TECS_DOC: dict[str, tuple[str, str]] = {
    "CLMB_MAX": ("m/s", "climb rate at THR_MAX and cruise speed; the climb-rate demand limit"),
    "SINK_MIN": ("m/s", "sink rate at THR_MIN and cruise speed"),
    "TIME_CONST": ("s", "time constant of the energy loops"),
    "THR_DAMP": ("1", "throttle damping (total-energy rate gain)"),
    "INTEG_GAIN": ("1", "integrator gain of both energy loops"),
    "VERT_ACC": ("m/s^2", "vertical acceleration limit of the pitch demand"),
    "SPD_OMEGA": ("rad/s", "speed complementary-filter cross-over"),
    "RLL2THR": ("1", "bank-angle compensation of the energy-rate demand"),
    "SPDWEIGHT": ("1", "speed weighting of the pitch loop: 0 height only, 2 speed only"),
    "PTCH_DAMP": ("1", "pitch damping (energy-balance rate gain)"),
    "SINK_MAX": ("m/s", "largest sink rate demanded"),
    "PITCH_MAX": ("deg", "largest pitch demand (0: LIM_PITCH_MAX)"),
    "PITCH_MIN": ("deg", "lowest pitch demand (0: LIM_PITCH_MIN)"),
    "OPTIONS": ("1", "bit 0: glider only"),
    "PTCH_FF_V0": ("m/s", "gliding pitch feed-forward: the airspeed of no pitch offset"),
    "PTCH_FF_K": ("rad/(m/s)", "gliding pitch feed-forward gain"),
    "HDEM_TCONST": ("s", "time constant of the height-demand lag"),
}
#: AP_PitchController's parameters: PTCH2SRV_<field>, and PTCH_<field> for the RATE_ ones.
_PITCH_DOC: dict[str, tuple[str, str]] = {
    "TCONST": ("s", "pitch attitude error to rate demand time constant"),
    "RMAX_UP": ("deg/s", "largest nose-up rate demand (0: none)"),
    "RMAX_DN": ("deg/s", "largest nose-down rate demand (0: none)"),
    "RLL": ("1", "pitch-rate compensation in a banked turn"),
    "RATE_P": ("1", "pitch-rate P gain"),
    "RATE_I": ("1", "pitch-rate I gain"),
    "RATE_IMAX": ("1", "pitch-rate integrator limit"),
    "RATE_D": ("1", "pitch-rate D gain"),
    "RATE_FF": ("1", "pitch-rate feed-forward"),
    "RATE_FLTT": ("Hz", "target filter cut-off"),
    "RATE_FLTE": ("Hz", "error filter cut-off (0: none)"),
    "RATE_FLTD": ("Hz", "derivative filter cut-off"),
    "RATE_SMAX": ("1", "slew-rate limit of P + D (0: none)"),
}
_PLANE_DOC: dict[str, tuple[str, str]] = {
    "ARSPD_FBW_MIN": ("m/s", "lowest airspeed demand; underspeed below 0.9 of it"),
    "ARSPD_FBW_MAX": ("m/s", "highest airspeed demand"),
    "TRIM_ARSPD_CM": ("cm/s", "cruise airspeed"),
    "THR_MIN": ("%", "lowest throttle"),
    "THR_MAX": ("%", "highest throttle"),
    "TRIM_THROTTLE": ("%", f"cruise throttle, TECS's feed-forward ({TRIM_FROM_SOLVER:g}: the "
                      "trim solver's at TRIM_ARSPD_CM)"),
    "THR_SLEWRATE": ("%/s", "throttle slew-rate limit (0: none)"),
    "LIM_PITCH_MAX": ("cdeg", "largest pitch attitude"),
    "LIM_PITCH_MIN": ("cdeg", "lowest pitch attitude"),
    "LIM_ROLL_CD": ("cdeg", "bank limit (the pitch demand fades beyond it)"),
    "STALL_PREVENTION": ("1", "raise the lowest airspeed with the load factor (1/0)"),
    "SCALING_SPEED": ("m/s", "airspeed at which the pitch gains are unscaled"),
}
def _pitch_name(field: str) -> str:
    """The ground station's name of a PitchParams field."""
    return ("PTCH_" if field.startswith("RATE_") else "PTCH2SRV_") + field


#: name → (record, field)
_WHERE: dict[str, tuple[str, str]] = {
    **{f"TECS_{f}": ("tecs", f) for f in _TECS_DOC},
    **{_pitch_name(f): ("pitch", f) for f in _PITCH_DOC},
    **{f: ("plane", f) for f in _PLANE_DOC},
}
_DOC = "ardupilot.org/plane/docs/parameters.html"


def param_values(cfg: TecsConfig) -> dict[str, float]:
    """Every parameter's current value, in ArduPilot's units."""
    out: dict[str, float] = {}
    for name, (rec, f) in _WHERE.items():
        out[name] = (cfg.trim_throttle_pct if name == "TRIM_THROTTLE"
                     else float(getattr(getattr(cfg, rec), f)))
    return out


def _param(name: str, unit: str, lo: float, hi: float, upstream: float, description: str,
           group: str, default: Mapping[str, float], paper: Mapping[str, float]) -> Param:
    """The parameter ``name``: its value in the default and paper-exact configurations
    (``default``, ``paper``: all parameters' values), upstream's default in its text."""
    d, a = default[name], paper[name]
    setup = "set for the flywing, " if a != upstream else ""
    none = None
    if not lo <= upstream <= hi:  # some of ArduPilot's documented ranges exclude the default
        none = upstream
    if name == "TRIM_THROTTLE":
        none = TRIM_FROM_SOLVER
    return Param(name, unit, lo, hi, round(d, 6),
                 f"{description} ({setup}ArduPilot default {upstream:g}; {_DOC})",
                 paper=round(a, 6), none_value=none, group=group)


def _table() -> ParamTable:
    out = []
    tdef, pdef, adef = TecsParams(), PitchParams(), PlaneParams()
    vals = (param_values(config_named("default")), param_values(ARDUPILOT))
    for f, (unit, desc) in _TECS_DOC.items():
        lo, hi = TECS_RANGES[f]
        out.append(_param(f"TECS_{f}", unit, lo, hi, getattr(tdef, f), desc, "tecs", *vals))
    for f, (unit, desc) in _PITCH_DOC.items():
        lo, hi = PITCH_RANGES[f]
        out.append(_param(_pitch_name(f), unit, lo, hi, getattr(pdef, f), desc, "pitch",
                          *vals))
    for f, (unit, desc) in _PLANE_DOC.items():
        lo, hi = PLANE_RANGES[f]
        out.append(_param(f, unit, lo, hi, getattr(adef, f), desc, "plane", *vals))
    return ParamTable(out)


def with_params(cfg: TecsConfig, overrides: Mapping[str, float]) -> TecsConfig:
    """A new configuration with overrides in ArduPilot's units; ValueError names the
    parameter and the rule broken (``cfg`` unchanged)."""
    return _apply(cfg, TECS_PARAMS.check(overrides))


def _apply(cfg: TecsConfig, o: Mapping[str, float]) -> TecsConfig:
    """``cfg`` with checked values ``o`` (the records check their own ranges again)."""
    parts: dict[str, dict[str, float]] = {"tecs": {}, "pitch": {}, "plane": {}}
    trim_pct = cfg.trim_throttle_pct
    for name, value in o.items():
        rec, f = _WHERE[name]
        if name == "TRIM_THROTTLE":
            trim_pct = value
        else:
            parts[rec][f] = value
    keys = ", ".join(o) or "-"
    try:
        return TecsConfig(cfg.label, replace(cfg.tecs, **parts["tecs"]),
                          replace(cfg.plane, **parts["plane"]),
                          replace(cfg.pitch, **parts["pitch"]), trim_pct,
                          cfg.follow_trajectory)
    except ValueError as exc:
        raise ValueError(f"parameter {keys} refused: {exc}") from exc


class TecsController:
    """The registered controller: :class:`~autopilot.controllers.tecs.law.TecsLaw` with the
    elevator servo trimmed (SERVO2_TRIM) and, unless TRIM_THROTTLE is set, the cruise throttle
    taken from the trim solver, both for level flight at TRIM_ARSPD_CM on ``aircraft``."""

    def __init__(self, aircraft: AircraftParams, config: TecsConfig, dt_s: float) -> None:
        self.name = NAME
        self.aircraft = aircraft
        self.dt_s = dt_s
        self.config = config
        self.law = TecsLaw(self._vector(config))

    def _vector(self, config: TecsConfig) -> Any:
        cruise = trim(self.aircraft, config.plane.TRIM_ARSPD_CM * 0.01)
        pct = (round(100.0 * cruise.throttle, 1) if config.trim_throttle_pct == TRIM_FROM_SOLVER
               else config.trim_throttle_pct)
        #: The cruise throttle flown (%), and the elevator's servo trim (rad).
        self.trim_throttle_pct = pct
        self.elevator_trim_rad = cruise.elevator_rad
        plane = replace(config.plane, TRIM_THROTTLE=pct)
        return law_vector(config.tecs, plane, config.pitch, self.dt_s, cruise.elevator_rad,
                          self.aircraft.elevator_limit_rad, config.follow_trajectory)

    def update(self, m: Measurement, ref: LongitudinalReference
               ) -> tuple[Command, TecsDiagnostics]:
        """One control tick (see :class:`~autopilot.controllers.tecs.law.TecsLaw`)."""
        return self.law.update(m, ref)

    def reconfigure(self, config: TecsConfig) -> None:
        """New parameters from the next tick on (states kept)."""
        self.law.reconfigure(self._vector(config))
        self.config = config


_SIG: dict[str, tuple[str, str, str, str | None, str | None]] = {
    # field: (signal name, unit, description, plot group, MAVLink name)
    "h_dem_m": ("tecs_h_dem_m", "m", "TECS height demand (rate-limited, lagged)",
                "tecs_demand", "tecs_h_dem"),
    "h_rate_dem_mps": ("tecs_h_rate_dem_mps", "m/s", "TECS climb-rate demand", "tecs_demand",
                       None),
    "tas_dem_mps": ("tecs_v_dem_mps", "m/s", "TECS airspeed demand (rate-limited)",
                    "tecs_demand", None),
    "tas_est_mps": ("tecs_v_est_mps", "m/s", "TECS airspeed (complementary filter)",
                    "tecs_filter", None),
    "vel_dot_mps2": ("tecs_v_dot_mps2", "m/s^2", "TECS airspeed rate (accelerometer, 5-point "
                     "average)", "tecs_filter", None),
    "ste_err": ("tecs_ste_err_jpkg", "J/kg", "TECS total-energy error", "tecs_energy",
                "ste_err"),
    "ff_throttle": ("tecs_ff_throttle", "1", "TECS throttle feed-forward", "tecs_energy", None),
    "integ_thr": ("tecs_integ_thr", "1", "TECS throttle integrator", "tecs_integrators", None),
    "integ_seb": ("tecs_integ_seb_jpkg", "J/kg", "TECS pitch (energy-balance) integrator",
                  "tecs_integrators", None),
    "integ_ke": ("tecs_integ_ke_jpkg", "J/kg", "TECS speed-trim (kinetic-energy) integrator",
                 "tecs_integrators", None),
    "pitch_dem_rad": ("tecs_pitch_dem_rad", "rad", "TECS pitch-attitude demand", "tecs_pitch",
                      "ptch_dem"),
    "q_dem_radps": ("tecs_q_dem_radps", "rad/s", "pitch-rate demand of the pitch controller",
                    "tecs_pitch", None),
    "pitch_integ": ("tecs_pitch_integ", "1", "pitch controller's AC_PID integrator",
                    "tecs_pitch", None),
    "servo": ("tecs_pitch_servo", "1", "pitch controller's output, fraction of full travel "
              "(+ nose up)", "tecs_pitch", None),
    "underspeed": ("tecs_underspeed", "1", "TECS underspeed protection active (0/1)",
                   "tecs_demand", "underspeed"),
    "bad_descent": ("tecs_bad_descent", "1", "TECS bad descent detected (0/1)", "tecs_demand",
                    None),
}
if set(_SIG) != set(DIAG_FIELDS):
    raise RuntimeError(f"TECS signals {sorted(_SIG)} do not match its diagnostics "
                       f"{sorted(DIAG_FIELDS)}")
TECS_SIGNALS: tuple[Signal, ...] = tuple(
    signal(name, unit, desc, group, name.removeprefix("tecs_"), mavlink=mav)
    for name, unit, desc, group, mav in (_SIG[f] for f in DIAG_FIELDS))
_ZEROS = (0.0,) * len(DIAG_FIELDS)


def diag_values(d: TecsDiagnostics | None) -> tuple[float, ...]:
    """The logged values of :data:`TECS_SIGNALS` (zeros before the first tick)."""
    return _ZEROS if d is None else d.values


def _build(aircraft: AircraftParams, config: TecsConfig, dt_s: float) -> TecsController:
    return TecsController(aircraft, config, dt_s)


TECS_PARAMS = _table()
if {f.name for f in fields(PlaneParams)} != set(_PLANE_DOC) or \
        {f.name for f in fields(TecsParams)} != set(_TECS_DOC) or \
        {f.name for f in fields(PitchParams)} - {"RATE_SRTAU"} != set(_PITCH_DOC):
    raise RuntimeError("tecs registry: a ported parameter has no entry here")

SPEC = register(ControllerSpec(
    name=NAME,
    description="ArduPlane's TECS and pitch controller (AP_TECS 0009b9d8 port): the baseline",
    parameters=TECS_PARAMS, signals=TECS_SIGNALS, named_config=config_named,
    with_params=with_params, build=_build, param_values=param_values, diag_values=diag_values,
    config_type=TecsConfig, config_label=lambda c: c.label))

__all__: list[Any] = ["ARDUPILOT", "NAME", "SETUP_PLANE", "SETUP_TECS", "SPEC", "TECS_PARAMS",
                      "TRIM_FROM_SOLVER", "TUNED", "TecsConfig", "TecsController",
                      "config_named", "param_values", "with_params"]
