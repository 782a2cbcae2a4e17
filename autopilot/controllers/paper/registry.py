"""The paper's four schemes as registered controllers: ``ccntsm-hsmo`` (the paper's),
``ccntsm-eso``, ``cndi-hsmo`` and ``cndi-eso``.

The laws and observers are in this package, their compiled tick in :mod:`autopilot.tick.kernel`
(:class:`~autopilot.controllers.paper.scheme.Scheme`); this module gives them their
parameter table (names as a ground station sees them), their logged signals
and their registration.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import replace
from operator import attrgetter
from typing import Any

from autopilot.controllers.base import ControllerSpec, register
from autopilot.controllers.paper.hsmo import HsmoParams
from autopilot.controllers.paper.scheme import (
    SCHEMES,
    Scheme,
    SchemeConfig,
    TickDiagnostics,
    config_named,
    default_config,
    paper_exact_config,
)
from autopilot.core.parameters import Param, ParamTable
from autopilot.core.signals import Signal, signal
from autopilot.model.params import AircraftParams

_D = default_config()
_P = paper_exact_config()


def _gain(name: str, unit: str, default: float, paper: float, description: str,
          group: str, hi: float = 1e6) -> Param:
    return Param(name, unit, 0.0, hi, default, description, paper=paper, lo_open=True,
                 group=group)


def _table() -> ParamTable:
    g, k = _D.ccntsm_gains, _D.cndi_gains
    gp, kp = _P.ccntsm_gains, _P.cndi_gains
    rows = [
        _gain("L_OH", "m/s^5", _D.hsmo_h.lipschitz, _P.hsmo_h.lipschitz,
              "HSMO altitude Lipschitz gain L_oh (bound on the rate of D_h)", "observer"),
        _gain("L_OV", "m/s^5", _D.hsmo_v.lipschitz, _P.hsmo_v.lipschitz,
              "HSMO airspeed Lipschitz gain L_ov (bound on the rate of D_v)", "observer"),
        Param("OBS_MEAS_H", "1", 0.0, 2.0, float(_D.measured_h),
              "derivatives of e_h from the sensors, not the HSMO: 0 = the paper's full-order "
              "HSMO on H; 1 = Ḣ; 2 = Ḣ and Ḧ (the HSMO, of order 5 − this, estimates the rest)",
              paper=0.0, group="observer"),
        Param("OBS_MEAS_V", "1", 0.0, 1.0, float(_D.measured_v),
              "derivatives of e_v from the sensors, not the HSMO: 0 = the paper's; 1 = V̇ "
              "(HSMO of order 3)", paper=0.0, group="observer"),
        _gain("ETA_H", "m/s^5", g.eta_h, gp.eta_h, "CCNTSM switching gain eta_h", "ccntsm"),
        _gain("ETA_V", "m/s^5", g.eta_v, gp.eta_v, "CCNTSM switching gain eta_v", "ccntsm"),
        *(_gain(f"C_H{i}", "", v, gp.c_h[i], f"CCNTSM altitude gain c_h{i}", "ccntsm")
          for i, v in enumerate(g.c_h)),
        *(_gain(f"C_V{i}", "", v, gp.c_v[i], f"CCNTSM airspeed gain c_v{i}", "ccntsm")
          for i, v in enumerate(g.c_v)),
        *(_gain(f"K_H{i}", "", v, kp.k_h[i], f"CNDI altitude gain k_h{i}", "cndi")
          for i, v in enumerate(k.k_h)),
        *(_gain(f"K_V{i}", "", v, kp.k_v[i], f"CNDI airspeed gain k_v{i}", "cndi")
          for i, v in enumerate(k.k_v)),
        Param("THR_MIN", "1", 0.0, 0.5, _D.throttle_min or 0.0,
              "controller throttle floor (keeps δT and det G off zero)",
              paper=_P.throttle_min or 0.0, lo_open=True, none_value=0.0, group="limits"),
        Param("ELEV_LIM_DEG", "deg", 1.0, 25.0,
              math.degrees(_D.elevator_limit_rad or 0.0),
              "controller elevator travel (within the airframe's 25 deg)",
              paper=0.0, none_value=0.0, group="limits"),
    ]
    return ParamTable(rows)


#: The parameters the four schemes share (one configuration record, SchemeConfig).
PAPER_PARAMS = _table()


def gain_values(cfg: SchemeConfig) -> dict[str, float]:
    """The current value of every parameter of :data:`PAPER_PARAMS`."""
    g, k = cfg.ccntsm_gains, cfg.cndi_gains
    out = {
        "L_OH": cfg.hsmo_h.lipschitz, "L_OV": cfg.hsmo_v.lipschitz,
        "OBS_MEAS_H": float(cfg.measured_h), "OBS_MEAS_V": float(cfg.measured_v),
        "ETA_H": g.eta_h, "ETA_V": g.eta_v,
        "THR_MIN": cfg.throttle_min if cfg.throttle_min is not None else 0.0,
        "ELEV_LIM_DEG": math.degrees(cfg.elevator_limit_rad)
        if cfg.elevator_limit_rad is not None else 0.0,
    }
    out.update({f"C_H{i}": v for i, v in enumerate(g.c_h)})
    out.update({f"C_V{i}": v for i, v in enumerate(g.c_v)})
    out.update({f"K_H{i}": v for i, v in enumerate(k.k_h)})
    out.update({f"K_V{i}": v for i, v in enumerate(k.k_v)})
    return {name: out[name] for name in PAPER_PARAMS.names}


def with_gains(cfg: SchemeConfig, overrides: Mapping[str, float]) -> SchemeConfig:
    """A new config with parameter overrides: each checked against its range in
    :data:`PAPER_PARAMS`, then by the parameter records' own rules (Hurwitz, exponents).

    Raises ValueError naming the parameter and the broken condition; ``cfg`` is unchanged.
    """
    o = PAPER_PARAMS.check(overrides)

    def build(keys: str, make: Callable[[], Any]) -> Any:
        try:
            return make()
        except (ValueError, TypeError) as exc:
            raise ValueError(f"parameter {keys} refused: {exc}") from exc

    for key in ("OBS_MEAS_H", "OBS_MEAS_V"):
        if key in o and o[key] != int(o[key]):
            raise ValueError(f"{key} must be a whole number, got {o[key]:g}")
    mh = int(o.get("OBS_MEAS_H", cfg.measured_h))
    mv = int(o.get("OBS_MEAS_V", cfg.measured_v))
    hsmo_h = (build("L_OH", lambda: replace(cfg.hsmo_h, lipschitz=o["L_OH"]))
              if "L_OH" in o else cfg.hsmo_h)
    hsmo_v = (build("L_OV", lambda: replace(cfg.hsmo_v, lipschitz=o["L_OV"]))
              if "L_OV" in o else cfg.hsmo_v)
    # a new observer order: Levant's gains for it, the Lipschitz gain kept
    if hsmo_h.order != 5 - mh:
        hsmo_h = HsmoParams.levant(5 - mh, hsmo_h.lipschitz, substeps=hsmo_h.substeps,
                                   method=hsmo_h.method)
    if hsmo_v.order != 4 - mv:
        hsmo_v = HsmoParams.levant(4 - mv, hsmo_v.lipschitz, substeps=hsmo_v.substeps,
                                   method=hsmo_v.method)
    g = cfg.ccntsm_gains
    ccntsm_keys = ", ".join(k for k in o if k[:2] in ("C_", "ET")) or "-"
    g2 = build(ccntsm_keys, lambda: replace(
        g, c_h=tuple(o.get(f"C_H{i}", v) for i, v in enumerate(g.c_h)),
        c_v=tuple(o.get(f"C_V{i}", v) for i, v in enumerate(g.c_v)),
        eta_h=o.get("ETA_H", g.eta_h), eta_v=o.get("ETA_V", g.eta_v)))
    k = cfg.cndi_gains
    cndi_keys = ", ".join(key for key in o if key.startswith("K_")) or "-"
    k2 = build(cndi_keys, lambda: replace(
        k, k_h=tuple(o.get(f"K_H{i}", v) for i, v in enumerate(k.k_h)),
        k_v=tuple(o.get(f"K_V{i}", v) for i, v in enumerate(k.k_v))))
    thr_min = o.get("THR_MIN", cfg.throttle_min)
    elev = cfg.elevator_limit_rad
    if "ELEV_LIM_DEG" in o:
        elev = math.radians(o["ELEV_LIM_DEG"]) if o["ELEV_LIM_DEG"] != 0.0 else None
    if thr_min == 0.0:
        thr_min = None
    limit_keys = ", ".join(key for key in o if key in ("THR_MIN", "ELEV_LIM_DEG")) or "-"
    return build(limit_keys, lambda: replace(
        cfg, hsmo_h=hsmo_h, hsmo_v=hsmo_v, measured_h=mh, measured_v=mv, ccntsm_gains=g2,
        cndi_gains=k2,
        throttle_min=thr_min, elevator_limit_rad=elev))


#: The observers' estimates every scheme logs.
OBSERVER_SIGNALS: tuple[Signal, ...] = (
    signal("e_h_dot_hat", "m/s", "observer estimate of ė_h", "observer_h", "ė_h est.",
           "estimate",
           mavlink="e_h_dot"),
    signal("e_h_ddot_hat", "m/s^2", "observer estimate of ë_h", "observer_h", "ë_h est.",
           "estimate",
           mavlink="e_h_ddot"),
    signal("e_h_dddot_hat", "m/s^3", "observer estimate of e_h⁽³⁾", "observer_h",
           "d³e_h/dt³ est.", "estimate"),
    signal("d_h_hat", "m/s^4", "observer estimate of the lumped disturbance D_h",
           "disturbance", "D_h est.", "estimate",
           mavlink="d_h_hat"),
    signal("e_v_dot_hat", "m/s^2", "observer estimate of ė_v", "observer_v", "ė_v est.",
           "estimate",
           mavlink="e_v_dot"),
    signal("e_v_ddot_hat", "m/s^3", "observer estimate of ë_v", "observer_v", "ë_v est.",
           "estimate"),
    signal("d_v_hat", "m/s^4", "observer estimate of the lumped disturbance D_v",
           "disturbance", "D_v est.", "estimate",
           mavlink="d_v_hat"),
)
#: CCNTSM's sliding variables and switching integrators.
SLIDING_SIGNALS: tuple[Signal, ...] = (
    signal("s_h", "m/s^4", "CCNTSM altitude sliding variable s_h", "sliding", "s_h",
           mavlink="s_h"),
    signal("s_v", "m/s^4", "CCNTSM airspeed sliding variable s_v", "sliding", "s_v",
           mavlink="s_v"),
    signal("u_hn", "m/s^4", "CCNTSM altitude switching integrator u_hn", "switching", "u_hn"),
    signal("u_vn", "m/s^4", "CCNTSM airspeed switching integrator u_vn", "switching", "u_vn"),
)
DET_G_SIGNAL = signal("det_g", "1", "det G of the input matrix at the measured state",
                      "inversion", "det G")

CCNTSM_SIGNALS = (*OBSERVER_SIGNALS, *SLIDING_SIGNALS, DET_G_SIGNAL)
CNDI_SIGNALS = (*OBSERVER_SIGNALS, DET_G_SIGNAL)  # CNDI has no sliding variables


def _values_for(signals: tuple[Signal, ...]) -> Callable[[Any], tuple[float, ...]]:
    """The logged values of ``signals``: the diagnostics' fields of the same names."""
    names = tuple(s.name for s in signals)
    zeros = (0.0,) * len(names)
    get = attrgetter(*names)  # one C call for all of them (a tuple for ≥ 2 names)

    def values(d: TickDiagnostics | None) -> tuple[float, ...]:
        if d is None:
            return zeros
        v = get(d)
        return v if len(names) > 1 else (v,)

    return values


def _builder(name: str) -> Callable[[AircraftParams, SchemeConfig, float], Scheme]:
    def build(aircraft: AircraftParams, config: SchemeConfig, dt_s: float) -> Scheme:
        return Scheme(name, aircraft, config, dt_s)

    return build


_DESCRIPTIONS = {
    "ccntsm-hsmo": "the paper's CCNTSM law with HSMO (Levant) observers",
    "ccntsm-eso": "CCNTSM with linear extended-state observers (paper's comparison)",
    "cndi-hsmo": "continuous nonlinear dynamic inversion with HSMO observers (comparison)",
    "cndi-eso": "continuous nonlinear dynamic inversion with ESO observers (comparison)",
}

for _name, (_law, _obs) in SCHEMES.items():
    _sigs = CCNTSM_SIGNALS if _law == "ccntsm" else CNDI_SIGNALS
    register(ControllerSpec(
        name=_name, description=_DESCRIPTIONS[_name], parameters=PAPER_PARAMS, signals=_sigs,
        named_config=config_named, with_params=with_gains, build=_builder(_name),
        param_values=gain_values, diag_values=_values_for(_sigs), config_type=SchemeConfig,
        config_label=lambda c: c.label, compiled_tick=True))
