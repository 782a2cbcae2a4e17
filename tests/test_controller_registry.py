"""Adding a controller is one module and one registration: a plain PD law, registered here
and nowhere else, flies ``calm_steps.toml`` through the command line with its own columns."""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

from autopilot import controllers
from autopilot.app.cli import main
from autopilot.controllers import ControllerSpec
from autopilot.core.messages import Command, LongitudinalReference, Measurement
from autopilot.core.parameters import Param, ParamTable
from autopilot.core.signals import Signal, signal
from autopilot.mission.mission import load_mission
from autopilot.model.dynamics import trim
from autopilot.model.params import AircraftParams

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
NAME = "pd-test"


@dataclass(frozen=True)
class PdConfig:
    """Gains of the test PD law (SI): elevator per metre and per m/s of altitude error,
    per rad/s of pitch rate; throttle per m/s of airspeed error; trim commands."""

    label: str
    k_h: float = 0.004  # rad/m
    k_hdot: float = 0.02  # rad/(m/s)
    k_q: float = 0.05  # rad/(rad/s)
    k_v: float = 0.08  # 1/(m/s)

    def __post_init__(self) -> None:
        for k in ("k_h", "k_hdot", "k_q", "k_v"):
            if not getattr(self, k) >= 0.0:
                raise ValueError(f"{k} must be ≥ 0")


@dataclass(slots=True)
class PdDiag:
    """The common flags, and the PD law's own signals."""

    h_dot_err_mps: float = 0.0
    elevator_raw_rad: float = 0.0
    elevator_saturated: bool = False
    throttle_saturated: bool = False
    guard_active: bool = False
    bad_measurement: bool = False
    u_h_known: float = 0.0
    u_v_known: float = 0.0

    @property
    def saturated(self) -> bool:
        return self.elevator_saturated or self.throttle_saturated


class PdLaw:
    """δe = δe0 + k_h e_h + k_ḣ ė_h + k_q q,  δt = δt0 − k_v e_v, within the surfaces' travel."""

    def __init__(self, aircraft: AircraftParams, config: PdConfig, dt_s: float) -> None:
        self.name = NAME
        self.config = config
        self._lim = aircraft.elevator_limit_rad
        tr = trim(aircraft, 25.0)  # level flight at 25 m/s: the law's operating point
        self._de0, self._dt0 = tr.elevator_rad, tr.throttle

    def update(self, m: Measurement, ref: LongitudinalReference) -> tuple[Command, PdDiag]:
        c = self.config
        e_h = m.h_m - ref.h_m
        e_hdot = m.v_mps * math.sin(m.gamma_rad) - ref.h_dot_mps
        raw = self._de0 + c.k_h * e_h + c.k_hdot * e_hdot + c.k_q * m.q_radps
        de = min(max(raw, -self._lim), self._lim)
        thr_raw = self._dt0 - c.k_v * (m.v_mps - ref.v_mps)
        dt = min(max(thr_raw, 0.0), 1.0)
        return Command(de, dt), PdDiag(e_hdot, raw, de != raw, dt != thr_raw)

    def reconfigure(self, config: PdConfig) -> None:
        self.config = config


PD_PARAMS = ParamTable((
    Param("PD_K_H", "rad/m", 0.0, 1.0, 0.004, "elevator per metre of altitude error"),
    Param("PD_K_V", "1/(m/s)", 0.0, 1.0, 0.08, "throttle per m/s of airspeed error"),
))
PD_SIGNALS: tuple[Signal, ...] = (
    signal("pd_h_dot_err_mps", "m/s", "PD law: climb-rate error V sin γ − Ḣ_d", "pd", "ė_h"),
    signal("pd_elevator_raw_rad", "rad", "PD law: elevator before the travel limit", "pd",
           "δe raw"),
)


def _with_params(cfg: PdConfig, overrides: Mapping[str, float]) -> PdConfig:
    o = PD_PARAMS.check(overrides)
    return replace(cfg, k_h=o.get("PD_K_H", cfg.k_h), k_v=o.get("PD_K_V", cfg.k_v))


SPEC = ControllerSpec(
    name=NAME, description="a plain PD law (test only)", parameters=PD_PARAMS,
    signals=PD_SIGNALS, named_config=lambda name: PdConfig(label=name),
    with_params=_with_params, build=PdLaw,
    param_values=lambda c: {"PD_K_H": c.k_h, "PD_K_V": c.k_v},
    diag_values=lambda d: (0.0, 0.0) if d is None else (d.h_dot_err_mps, d.elevator_raw_rad),
    config_type=PdConfig, config_label=lambda c: c.label,
)


@pytest.fixture
def pd_registered() -> Iterator[None]:
    controllers.register(SPEC)
    try:
        yield
    finally:
        controllers.unregister(NAME)


def _read(path: Path) -> tuple[list[str], list[list[float]]]:
    with path.open(encoding="utf-8") as fh:
        rd = csv.reader(fh)
        header = next(rd)
        return header, [[float(x) for x in row] for row in rd]


def test_a_registered_pd_law_flies_calm_steps_through_the_cli(
        pd_registered: None, tmp_path: Path) -> None:
    out = tmp_path / "run"
    rc = main(["fly", str(MISSIONS / "calm_steps.toml"), "--controller", NAME, "--out",
               str(out), "--no-plots", "--every-tick"])
    assert rc == 0
    header, rows = _read(out / NAME / "timeseries.csv")
    assert "pd_h_dot_err_mps" in header and "pd_elevator_raw_rad" in header
    for ccntsm_only in ("s_h", "u_hn", "d_h_hat", "det_g"):
        assert ccntsm_only not in header
    col = {n: i for i, n in enumerate(header)}
    duration = load_mission(MISSIONS / "calm_steps.toml").duration_s
    assert rows[-1][col["t_s"]] == pytest.approx(duration)  # flew the whole mission
    # Its own column carries what it computed from the state of the tick before: late in the
    # flight, where the shaped reference is at rest (Ḣ_d ≈ 0), that is V sin γ.
    for t in (45.0, 48.0):
        i = round(t / 0.001)
        prev, now = rows[i - 1], rows[i]
        h_dot = prev[col["v_mps"]] * math.sin(prev[col["gamma_rad"]])
        assert now[col["pd_h_dot_err_mps"]] == pytest.approx(h_dot, abs=1e-4)
    # A PD law without integral action holds a steady offset where its trim (25 m/s) is off:
    # it climbed the 50 m step and holds altitude within metres, not centimetres.
    e_h = [abs(row[col["e_h_m"]]) for row in rows if row[col["t_s"]] >= 20.0]
    assert max(e_h) < 10.0
    assert rows[-1][col["h_m"]] > 140.0
    summary = (out / NAME / "summary.json").read_text(encoding="utf-8")
    assert '"diverged": false' in summary


def test_controller_all_flies_a_law_registered_at_run_time(pd_registered: None,
                                                           tmp_path: Path) -> None:
    # a worker process would not know it: the flights stay in this process
    text = (MISSIONS / "calm_steps.toml").read_text(encoding="utf-8")
    short = tmp_path / "short.toml"
    short.write_text(text.replace("duration_s = 50.0", "duration_s = 0.3"), encoding="utf-8")
    out = tmp_path / "all"
    assert main(["fly", str(short), "--controller", "all", "--out", str(out),
                 "--no-plots"]) == 0
    for c in controllers.names():
        assert (out / c / "timeseries.csv").stat().st_size > 0, c
    assert NAME in controllers.names()


def test_the_registry_is_what_every_list_of_controllers_reads(pd_registered: None) -> None:
    from autopilot.app.cli import build_parser
    from autopilot.mission.mission import parse_mission

    assert NAME in controllers.names()
    args = build_parser().parse_args(["fly", "x.toml", "--controller", NAME])
    assert args.controller == NAME
    doc = {"mission": {"name": "t", "duration_s": 1.0, "controllers": "all"},
           "controller": {"PD_K_H": 0.01}}
    m = parse_mission(doc, Path("<test>"))
    assert NAME in m.controllers
    bad = {"mission": {"name": "t", "duration_s": 1.0, "controllers": [NAME]},
           "controller": {"PD_K_H": 5.0}}
    with pytest.raises(Exception, match=r"PD_K_H must be in \[0, 1\]"):
        parse_mission(bad, Path("<test>"))


def test_a_name_taken_or_unknown_is_refused() -> None:
    with pytest.raises(ValueError, match="already registered"):
        controllers.register(replace(SPEC, name="ccntsm-hsmo"))
    with pytest.raises(ValueError, match="unknown controller 'nope'; registered: ccntsm-hsmo"):
        controllers.get("nope")


def test_each_scheme_logs_its_own_columns(tmp_path: Path) -> None:
    """CCNTSM's sliding variables and switching terms are columns only where CCNTSM flies."""
    from autopilot.output.runner import fly

    ms = replace(load_mission(MISSIONS / "calm_steps.toml"), duration_s=0.05)
    for name, has_sliding in (("ccntsm-hsmo", True), ("cndi-eso", False)):
        r = fly(ms, name)
        names = r.schema.names
        assert ("s_h" in names and "u_vn" in names) is has_sliding
        assert "d_h_hat" in names and "det_g" in names  # both laws have observers and G
        assert len(r.rows[-1]) == len(names)


def test_register_refuses_what_would_break_the_lists_it_feeds() -> None:
    with pytest.raises(ValueError, match="'all' means every controller"):
        controllers.register(replace(SPEC, name="all"))
    env = ParamTable((Param("ENV_SPD_MIN", "m/s", 15.0, 45.0, 18.0, "clash"),))
    with pytest.raises(ValueError, match=r"\['ENV_SPD_MIN'\] are vehicle parameters"):
        controllers.register(replace(SPEC, name="pd-clash", parameters=env))
    own_h = (signal("h_m", "m", "clash"),)
    with pytest.raises(ValueError, match=r"\['h_m'\] are columns of every flight"):
        controllers.register(replace(SPEC, name="pd-clash", signals=own_h))
    assert "pd-clash" not in controllers.names() and "all" not in controllers.names()
