"""``tecs``: ArduPlane's Total Energy Control System and pitch controller as a registered
controller, the baseline a reader of flywing's results compares the paper's law with.

The law is in :mod:`autopilot.controllers.tecs.law`; this module gives it ArduPlane's parameter
names, units and defaults, its two named configurations and its logged signals.

Configurations (TECS has no paper-exact form, the paper does not fly it):

* ``paper-exact`` — **ArduPlane's defaults**, nothing tuned: every ``TECS_*`` and
  ``PTCH_*`` value as ArduPlane ships it (ardupilot.org/plane/docs/parameters.html).  The
  airframe set-up values that no ArduPlane user leaves at their defaults are set for the
  flywing as a user would: AIRSPEED_MIN / AIRSPEED_MAX to its 18 … 35 m/s envelope (the
  defaults, 9 … 22 m/s, would forbid its 25 m/s cruise) and the elevator servo trimmed to
  level flight at 25 m/s (ArduPlane's SERVO2_TRIM).
* ``default`` — **tuned for the flywing** by ``tools/tune_tecs.py`` on
  ``missions/tecs_tuning.toml`` (calm altitude and speed steps, no faults, not an evaluation
  mission); the procedure and its result are in docs/tecs.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from operator import attrgetter
from typing import Any

from autopilot.controllers.base import ControllerSpec, register
from autopilot.controllers.tecs.law import (
    DIAG_FIELDS,
    PitchGains,
    TecsDiagnostics,
    TecsGains,
    TecsLaw,
)
from autopilot.core.messages import Command, LongitudinalReference, Measurement
from autopilot.core.parameters import Param, ParamTable
from autopilot.core.signals import Signal, signal
from autopilot.model.dynamics import trim
from autopilot.model.params import AircraftParams

NAME = "tecs"
#: The airspeed at which the elevator servo is trimmed for level flight (m/s).
SERVO_TRIM_SPEED_MPS = 25.0


@dataclass(frozen=True)
class TecsConfig:
    """One TECS configuration: the energy loops' and the pitch loop's gains, and a label.

    pitch_max_deg / pitch_min_deg: TECS_PITCH_MAX / TECS_PITCH_MIN (deg, 0 = use
    ptch_lim_max_deg / ptch_lim_min_deg, PTCH_LIM_MAX_DEG / PTCH_LIM_MIN_DEG) — kept apart
    from ``tecs`` so that a ground station's PARAM_SET of either is read as ArduPlane reads it.
    """

    label: str
    tecs: TecsGains
    pitch: PitchGains
    pitch_max_deg: float = 0.0
    pitch_min_deg: float = 0.0
    ptch_lim_max_deg: float = 20.0
    ptch_lim_min_deg: float = -25.0

    def __post_init__(self) -> None:
        hi = self.pitch_max_deg or self.ptch_lim_max_deg
        lo = self.pitch_min_deg or self.ptch_lim_min_deg
        if not (math.isclose(math.radians(hi), self.tecs.pitch_max_rad)
                and math.isclose(math.radians(lo), self.tecs.pitch_min_rad)):
            raise ValueError("TecsConfig: tecs.pitch_max/min_rad must follow the pitch limits "
                             "(build it with tecs_config)")


def tecs_config(label: str, tecs: TecsGains, pitch: PitchGains, pitch_max_deg: float = 0.0,
                pitch_min_deg: float = 0.0, ptch_lim_max_deg: float = 20.0,
                ptch_lim_min_deg: float = -25.0) -> TecsConfig:
    """A configuration whose TECS pitch limits are the ones ArduPlane would use."""
    hi = pitch_max_deg or ptch_lim_max_deg
    lo = pitch_min_deg or ptch_lim_min_deg
    return TecsConfig(label, replace(tecs, pitch_max_rad=math.radians(hi),
                                     pitch_min_rad=math.radians(lo)),
                      pitch, pitch_max_deg, pitch_min_deg, ptch_lim_max_deg, ptch_lim_min_deg)


#: ArduPlane's defaults (the flywing's airspeed limits; see the module docstring).
ARDUPLANE_TECS = TecsGains(time_const_s=5.0, thr_damp=0.5, integ_gain=0.3, spd_weight=1.0,
                           ptch_damp=0.3, clmb_max_mps=5.0, sink_min_mps=2.0,
                           sink_max_mps=5.0, vert_acc_mps2=7.0, hgt_omega_radps=3.0,
                           spd_omega_radps=2.0, rll2thr=10.0, tas_min_mps=18.0,
                           tas_max_mps=35.0, trim_throttle=0.45)
ARDUPLANE_PITCH = PitchGains(rate_p=0.04, rate_i=0.15, rate_d=0.0, rate_ff=0.345,
                             rate_imax=0.666, tconst_s=0.5, roll_ff=1.0, scaling_speed_mps=15.0)

#: flywing's tuned set: ``python tools/tune_tecs.py --maxfev 150`` on
#: missions/tecs_tuning.toml (its log: docs/tecs_tuning.log; docs/tecs.md), ArduPlane's
#: defaults elsewhere.
TUNED_TECS = replace(ARDUPLANE_TECS, trim_throttle=0.334, time_const_s=3.0921,
                     thr_damp=0.1118, integ_gain=0.4934, ptch_damp=0.9868,
                     sink_min_mps=19.7435)
TUNED_PITCH = replace(ARDUPLANE_PITCH, rate_p=0.4413, rate_i=0.9086, rate_ff=1.9737,
                      tconst_s=0.2171)


def config_named(name: str) -> TecsConfig:
    """'default' (tuned for the flywing) or 'paper-exact' (ArduPlane's defaults);
    'full-order' — a configuration of the paper's observers, which TECS has not — is its
    default, labelled as asked."""
    if name in ("default", "full-order"):
        return tecs_config(name, TUNED_TECS, TUNED_PITCH)
    if name == "paper-exact":
        return tecs_config("paper-exact", ARDUPLANE_TECS, ARDUPLANE_PITCH)
    raise ValueError(f"configuration must be 'default', 'paper-exact' or 'full-order', got "
                     f"{name!r}")


_D, _A = config_named("default"), config_named("paper-exact")
_DOC = "ardupilot.org/plane/docs/parameters.html"

#: (parameter, config attribute path, to-internal scale): the values a ground station sees
#: are ArduPlane's (deg, %); the records hold SI (rad, fractions).
_FIELDS: tuple[tuple[str, str, float], ...] = (
    ("TECS_TIME_CONST", "tecs.time_const_s", 1.0),
    ("TECS_THR_DAMP", "tecs.thr_damp", 1.0),
    ("TECS_INTEG_GAIN", "tecs.integ_gain", 1.0),
    ("TECS_SPDWEIGHT", "tecs.spd_weight", 1.0),
    ("TECS_PTCH_DAMP", "tecs.ptch_damp", 1.0),
    ("TECS_CLMB_MAX", "tecs.clmb_max_mps", 1.0),
    ("TECS_SINK_MIN", "tecs.sink_min_mps", 1.0),
    ("TECS_SINK_MAX", "tecs.sink_max_mps", 1.0),
    ("TECS_VERT_ACC", "tecs.vert_acc_mps2", 1.0),
    ("TECS_HGT_OMEGA", "tecs.hgt_omega_radps", 1.0),
    ("TECS_SPD_OMEGA", "tecs.spd_omega_radps", 1.0),
    ("TECS_RLL2THR", "tecs.rll2thr", 1.0),
    ("TECS_PITCH_MAX", "pitch_max_deg", 1.0),
    ("TECS_PITCH_MIN", "pitch_min_deg", 1.0),
    ("PTCH_LIM_MAX_DEG", "ptch_lim_max_deg", 1.0),
    ("PTCH_LIM_MIN_DEG", "ptch_lim_min_deg", 1.0),
    ("AIRSPEED_MIN", "tecs.tas_min_mps", 1.0),
    ("AIRSPEED_MAX", "tecs.tas_max_mps", 1.0),
    ("TRIM_THROTTLE", "tecs.trim_throttle", 0.01),
    ("PTCH_RATE_P", "pitch.rate_p", 1.0),
    ("PTCH_RATE_I", "pitch.rate_i", 1.0),
    ("PTCH_RATE_D", "pitch.rate_d", 1.0),
    ("PTCH_RATE_FF", "pitch.rate_ff", 1.0),
    ("PTCH_RATE_IMAX", "pitch.rate_imax", 1.0),
    ("PTCH2SRV_TCONST", "pitch.tconst_s", 1.0),
    ("PTCH2SRV_RLL", "pitch.roll_ff", 1.0),
    ("SCALING_SPEED", "pitch.scaling_speed_mps", 1.0),
)
_SCALE = {name: scale for name, _, scale in _FIELDS}
_GET = {name: attrgetter(path) for name, path, _ in _FIELDS}


def param_values(cfg: TecsConfig) -> dict[str, float]:
    """Every parameter's current value, in ArduPlane's units."""
    return {name: float(_GET[name](cfg)) / _SCALE[name] for name, _, _ in _FIELDS}


def _p(name: str, unit: str, lo: float, hi: float, description: str, lo_open: bool = False,
       none_value: float | None = None, group: str = "tecs",
       arduplane_default: float | None = None) -> Param:
    """A parameter whose paper-exact column is ArduPlane's default, or — where
    ``arduplane_default`` is given — the flywing's set-up value in both configurations."""
    d, a = param_values(_D)[name], param_values(_A)[name]
    note = (f"ArduPlane default {a:g}" if arduplane_default is None else
            f"ArduPlane default {arduplane_default:g}, set for the flywing in both")
    return Param(name, unit, lo, hi, round(d, 6), f"{description} ({note}; {_DOC})",
                 paper=round(a, 6), lo_open=lo_open, none_value=none_value, group=group)


TECS_PARAMS = ParamTable((
    _p("TECS_TIME_CONST", "s", 3.0, 10.0, "time constant of the energy loops"),
    _p("TECS_THR_DAMP", "s", 0.1, 1.0, "throttle damping (total-energy rate gain)"),
    _p("TECS_INTEG_GAIN", "1/s", 0.0, 0.5, "integrator gain of both energy loops"),
    _p("TECS_SPDWEIGHT", "1", 0.0, 2.0, "speed weighting of the pitch loop: 0 height only, "
       "2 speed only"),
    _p("TECS_PTCH_DAMP", "s", 0.0, 1.0, "pitch damping (energy-balance rate gain)"),
    _p("TECS_CLMB_MAX", "m/s", 0.1, 20.0, "climb rate at full throttle (demand limit)"),
    _p("TECS_SINK_MIN", "m/s", 0.1, 20.0, "sink rate at idle throttle"),
    _p("TECS_SINK_MAX", "m/s", 0.1, 20.0, "largest sink rate demanded"),
    _p("TECS_VERT_ACC", "m/s^2", 1.0, 10.0, "vertical acceleration limit of the pitch demand"),
    _p("TECS_HGT_OMEGA", "rad/s", 1.0, 5.0, "height complementary-filter crossover"),
    _p("TECS_SPD_OMEGA", "rad/s", 0.5, 2.0, "speed complementary-filter crossover"),
    _p("TECS_RLL2THR", "W/kg", 0.0, 30.0, "bank-angle throttle compensation"),
    _p("TECS_PITCH_MAX", "deg", 1.0, 45.0, "largest pitch demand (0: PTCH_LIM_MAX_DEG)",
       none_value=0.0),
    _p("TECS_PITCH_MIN", "deg", -45.0, -1.0, "lowest pitch demand (0: PTCH_LIM_MIN_DEG)",
       none_value=0.0),
    _p("PTCH_LIM_MAX_DEG", "deg", 1.0, 90.0, "largest pitch attitude"),
    _p("PTCH_LIM_MIN_DEG", "deg", -90.0, -1.0, "lowest pitch attitude"),
    _p("AIRSPEED_MIN", "m/s", 8.0, 60.0, "lowest airspeed demand; underspeed below 0.9 of it",
       arduplane_default=9.0),
    _p("AIRSPEED_MAX", "m/s", 8.0, 60.0, "highest airspeed demand", arduplane_default=22.0),
    _p("TRIM_THROTTLE", "%", 0.0, 100.0, "cruise throttle (feed-forward)"),
    _p("PTCH_RATE_P", "1", 0.0, 5.0, "pitch-rate loop P gain", group="pitch"),
    _p("PTCH_RATE_I", "1/s", 0.0, 5.0, "pitch-rate loop I gain", group="pitch"),
    _p("PTCH_RATE_D", "s", 0.0, 1.0, "pitch-rate loop D gain", group="pitch"),
    _p("PTCH_RATE_FF", "1", 0.0, 3.0, "pitch-rate loop feed-forward", group="pitch"),
    _p("PTCH_RATE_IMAX", "1", 0.0, 1.0, "pitch-rate integrator limit", group="pitch"),
    _p("PTCH2SRV_TCONST", "s", 0.1, 2.0, "pitch attitude time constant", group="pitch"),
    _p("PTCH2SRV_RLL", "1", 0.0, 3.0, "pitch-rate turn compensation", group="pitch"),
    _p("SCALING_SPEED", "m/s", 1.0, 50.0, "airspeed at which the pitch gains are unscaled",
       lo_open=True, group="pitch"),
))


def with_params(cfg: TecsConfig, overrides: Mapping[str, float]) -> TecsConfig:
    """A new configuration with ArduPlane-unit overrides; ValueError names the parameter and
    the rule broken (``cfg`` unchanged)."""
    o = TECS_PARAMS.check(overrides)
    tecs = {path.split(".", 1)[1]: o[name] * scale for name, path, scale in _FIELDS
            if name in o and path.startswith("tecs.")}
    pitch = {path.split(".", 1)[1]: o[name] * scale for name, path, scale in _FIELDS
             if name in o and path.startswith("pitch.")}
    top = {path: o[name] for name, path, _ in _FIELDS if name in o and "." not in path}
    keys = ", ".join(o) or "-"
    try:
        return tecs_config(cfg.label, replace(cfg.tecs, **tecs), replace(cfg.pitch, **pitch),
                           top.get("pitch_max_deg", cfg.pitch_max_deg),
                           top.get("pitch_min_deg", cfg.pitch_min_deg),
                           top.get("ptch_lim_max_deg", cfg.ptch_lim_max_deg),
                           top.get("ptch_lim_min_deg", cfg.ptch_lim_min_deg))
    except ValueError as exc:
        raise ValueError(f"parameter {keys} refused: {exc}") from exc


class TecsController:
    """The registered controller: :class:`~autopilot.controllers.tecs.law.TecsLaw` with the elevator
    servo trimmed for level flight at :data:`SERVO_TRIM_SPEED_MPS`."""

    def __init__(self, aircraft: AircraftParams, config: TecsConfig, dt_s: float) -> None:
        self.name = NAME
        self.config = config
        self.elevator_trim_rad = trim(aircraft, SERVO_TRIM_SPEED_MPS).elevator_rad
        self.law = TecsLaw(config.tecs, config.pitch, aircraft.elevator_limit_rad, dt_s,
                           elevator_trim_rad=self.elevator_trim_rad)

    def update(self, m: Measurement, ref: LongitudinalReference
               ) -> tuple[Command, TecsDiagnostics]:
        """One control tick (see :class:`~autopilot.controllers.tecs.law.TecsLaw`)."""
        return self.law.update(m, ref)

    def reconfigure(self, config: TecsConfig) -> None:
        """New gains from the next tick on (states kept)."""
        self.law.reconfigure(config.tecs, config.pitch)
        self.config = config


_SIG: dict[str, tuple[str, str, str, str | None, str | None]] = {
    # field: (signal name, unit, description, plot group, MAVLink name)
    "h_dem_m": ("tecs_h_dem_m", "m", "TECS height demand (climb/sink-rate limited)",
                "tecs_demand", "tecs_h_dem"),
    "h_rate_dem_mps": ("tecs_h_rate_dem_mps", "m/s", "TECS climb-rate demand", "tecs_demand",
                       None),
    "tas_dem_mps": ("tecs_v_dem_mps", "m/s", "TECS airspeed demand", "tecs_demand", None),
    "h_est_m": ("tecs_h_est_m", "m", "TECS height (complementary filter)", "tecs_filter",
                None),
    "tas_est_mps": ("tecs_v_est_mps", "m/s", "TECS airspeed (complementary filter)",
                    "tecs_filter", None),
    "tas_rate_est_mps2": ("tecs_v_dot_est_mps2", "m/s^2", "TECS airspeed-rate estimate",
                          "tecs_filter", None),
    "ste_err": ("tecs_ste_err_jpkg", "J/kg", "TECS total-energy error", "tecs_energy",
                "ste_err"),
    "ste_dot_err": ("tecs_ste_dot_err_wpkg", "W/kg", "TECS total-energy rate error (filtered)",
                    "tecs_energy", None),
    "seb_err": ("tecs_seb_err_jpkg", "J/kg", "TECS energy-balance error", "tecs_energy",
                "seb_err"),
    "seb_dot_err": ("tecs_seb_dot_err_wpkg", "W/kg", "TECS energy-balance rate error",
                    "tecs_energy", None),
    "integ_thr": ("tecs_integ_thr", "1", "TECS throttle integrator", "tecs_integrators",
                  None),
    "integ_seb": ("tecs_integ_seb_jpkg", "J/kg", "TECS pitch (energy-balance) integrator",
                  "tecs_integrators", None),
    "pitch_dem_rad": ("tecs_pitch_dem_rad", "rad", "TECS pitch-attitude demand", "tecs_pitch",
                      "ptch_dem"),
    "q_dem_radps": ("tecs_q_dem_radps", "rad/s", "pitch-rate demand of the attitude loop",
                    "tecs_pitch", None),
    "pitch_integ": ("tecs_pitch_integ", "1", "pitch-rate loop integrator (servo output, rad)",
                    "tecs_pitch", None),
    "underspeed": ("tecs_underspeed", "1", "TECS underspeed protection active (0/1)",
                   "tecs_demand", "underspeed"),
}
if set(_SIG) != set(DIAG_FIELDS):
    raise RuntimeError(f"TECS signals {sorted(_SIG)} do not match its diagnostics "
                       f"{sorted(DIAG_FIELDS)}")
TECS_SIGNALS: tuple[Signal, ...] = tuple(
    signal(name, unit, desc, group, name.removeprefix("tecs_"), mavlink=mav)
    for name, unit, desc, group, mav in (_SIG[f] for f in DIAG_FIELDS))
_ZEROS = (0.0,) * len(DIAG_FIELDS)
_get_diag = attrgetter(*DIAG_FIELDS)


def diag_values(d: TecsDiagnostics | None) -> tuple[float, ...]:
    """The logged values of :data:`TECS_SIGNALS` (zeros before the first tick)."""
    if d is None:
        return _ZEROS
    return tuple(float(v) for v in _get_diag(d))


def _build(aircraft: AircraftParams, config: TecsConfig, dt_s: float) -> TecsController:
    return TecsController(aircraft, config, dt_s)


SPEC = register(ControllerSpec(
    name=NAME,
    description="ArduPlane's TECS (total-energy control) with its pitch-rate loop: the baseline",
    parameters=TECS_PARAMS, signals=TECS_SIGNALS, named_config=config_named,
    with_params=with_params, build=_build, param_values=param_values, diag_values=diag_values,
    config_type=TecsConfig, config_label=lambda c: c.label))

__all__: list[Any] = ["ARDUPLANE_PITCH", "ARDUPLANE_TECS", "NAME", "SPEC", "TECS_PARAMS",
                      "TUNED_PITCH", "TUNED_TECS", "TecsConfig", "TecsController",
                      "config_named", "param_values", "tecs_config", "with_params"]
