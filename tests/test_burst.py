"""Bursts (autopilot/tick/step.py): ticks flown in one compiled call must be the ticks Flight.step
flies — the same rows, events, metrics, counters and outcome — and the copies of Python code
they carry (the measurement's arithmetic, the envelope) must compute what the originals do.

These run on numba's JIT (the suite's processes do not build the native module; a burst is
compiled once a process, ~10 s); tests/test_native.py checks native bursts against the JIT's
tick-by-tick flight.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from autopilot.flight.loop import Flight, run
from autopilot.mission.mission import Mission, load_mission, parse_mission
from autopilot.output.rowlog import CsvBlockWriter, PlotRows
from autopilot.output.runner import ListWriter
from autopilot.tick import kernel
from autopilot.tick import step as burst
from autopilot.world import cxx
from autopilot.world.plant import MEASURED

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "missions" / "paper.toml"

pytestmark = pytest.mark.skipif(kernel.COMPILED != "jit" and not burst.AVAILABLE,
                                reason="bursts need a compiled kernel")


@pytest.fixture(autouse=True)
def _bursts_on(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Bursts on for this process (on the JIT they are opt-in: FLYWING_BURST=jit)."""
    monkeypatch.setattr(burst, "AVAILABLE", True)
    yield


class _Rows:
    def __init__(self) -> None:
        self.rows: list[tuple[float, ...]] = []

    def write(self, row: tuple[float, ...]) -> None:
        self.rows.append(row)


def _same(a: Any, b: Any) -> bool:
    """Equal, NaN equal to NaN, element by element."""
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return bool(a == b)


def _fly(mission: Mission, controller: str, bursts: bool, log_every: int = 10,
         hook: Any = None) -> dict[str, Any]:
    fl = Flight(mission, controller)
    if not bursts:
        fl._burst = "switched off by the test"
    python_ticks = 0
    step = fl.step

    def counted() -> bool:
        nonlocal python_ticks
        python_ticks += 1
        return step()

    fl.step = counted  # type: ignore[method-assign]
    rows = _Rows()
    rows.write(fl.row())
    n = round(mission.duration_s / mission.dt_s)
    outcome = run(fl, n, log_every, [rows], on_tick=hook)
    return {"rows": rows.rows, "events": list(fl.events), "outcome": outcome,
            "counters": (fl.saturated_ticks, fl.guard_ticks, fl.longest_sat_ticks),
            "k": fl.k, "python_ticks": python_ticks, "flight": fl}


def _compare(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert a["k"] == b["k"]
    assert a["outcome"] == b["outcome"]
    assert a["events"] == b["events"]
    assert a["counters"] == b["counters"]
    assert len(a["rows"]) == len(b["rows"])
    for i, (x, y) in enumerate(zip(a["rows"], b["rows"], strict=True)):
        assert _same(x, y), f"row {i} differs"
    ma, mb = a["flight"].metrics, b["flight"].metrics
    assert _same(_metrics(ma), _metrics(mb))


def _both(mission: Mission, controller: str, log_every: int = 10) -> tuple[dict[str, Any],
                                                                            dict[str, Any]]:
    """The flight in bursts and tick by tick, checked to be the same (_compare)."""
    a = _fly(mission, controller, bursts=True, log_every=log_every)
    b = _fly(mission, controller, bursts=False, log_every=log_every)
    _compare(a, b)
    return a, b


def _metrics(m: Any) -> Any:
    """Everything the online metrics hold, as plain values: every segment's sums and the
    command rates."""
    return [m.seg.tolist(), m.rates.tolist()]


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["ccntsm-hsmo", "cndi-eso"])
def test_a_flight_in_bursts_is_the_flight_tick_by_tick(controller: str) -> None:
    # through the throttle fault at 15 s (a burst ends before it; Python announces it)
    m = replace(load_mission(PAPER), duration_s=16.0)
    a, b = _both(m, controller)
    assert b["python_ticks"] == 16000
    # a burst every 10 ticks (the rows), Python for the first tick and the fault's
    assert a["python_ticks"] <= 3, a["python_ticks"]
    assert any("throttle fault" in text for _, text, _ in a["events"])


@pytest.mark.slow
def test_a_tecs_flight_in_bursts_is_the_flight_tick_by_tick() -> None:
    """TECS (AP_TECS and the pitch controller at 50 Hz, their commands held between) flown in
    bursts gives the rows, events, metrics, counters and the law's own vectors of the
    tick-by-tick flight, through the throttle fault (TECS saturates the throttle after
    it)."""
    m = replace(load_mission(PAPER), duration_s=20.0)
    a, b = _both(m, "tecs")
    la, lb = a["flight"].autopilot.controller.law, b["flight"].autopilot.controller.law
    assert np.array_equal(la.st, lb.st, equal_nan=True) and np.array_equal(la.prm, lb.prm)
    assert la.last == lb.last and a["flight"].diag == b["flight"].diag
    assert b["python_ticks"] == 20000
    assert a["python_ticks"] <= 3, a["python_ticks"]  # the law flies in bursts, every tick


@pytest.mark.slow
def test_a_divergence_in_a_burst_ends_the_flight_where_python_ends_it() -> None:
    m = replace(load_mission(REPO / "missions" / "paper_exact.toml"), duration_s=30.0)
    a = _fly(m, "ccntsm-hsmo", bursts=True)
    b = _fly(m, "ccntsm-hsmo", bursts=False)
    assert b["outcome"].status.value == "diverged", "the paper-exact design diverges (§7)"
    _compare(a, b)


_STEPS = """
[mission]
name = "burst_wind"
duration_s = 6.0
dt_s = 0.001
drag = "printed"
config = "default"
controllers = ["ccntsm-hsmo"]
[initial]
h_m = 15.0
v_mps = 25.0
gamma_deg = 5.0
throttle_pos = 0.4
heading_deg = 30.0
[reference]
kind = "paper"
shaped = false
[[wind]]
kind = "constant"
headwind_mps = 1.5
ned_mps = [0.5, -0.4, 0.1]
[[wind]]
kind = "sine"
amplitude_mps = 2.0
omega_radps = 3.0
phase_rad = 0.3
start_s = 1.0
[[wind]]
kind = "step"
at_s = 2.5015
headwind_mps = -2.0
ned_mps = [0.0, 1.0, 0.0]
[[fault]]
surface = "elevator"
at_s = 4.0
effectiveness = 0.7
"""


@pytest.mark.slow
def test_every_wind_term_and_a_step_between_rows_are_flown_as_python_flies_them() -> None:
    m = parse_mission(tomllib.loads(_STEPS), Path("burst_wind.toml"))
    a, _ = _both(m, "ccntsm-hsmo", log_every=7)
    assert a["python_ticks"] <= 4, a["python_ticks"]
    assert any("wind step" in text for _, text, _ in a["events"])


@pytest.mark.slow
def test_tecs_in_a_crosswind_banks_and_flies_its_turn_compensation_as_python_does() -> None:
    """The same winds for TECS: its pitch loop's turn compensation (φ ≠ 0) in bursts."""
    m = parse_mission(tomllib.loads(_STEPS), Path("burst_wind.toml"))
    a, _ = _both(m, "tecs", log_every=7)
    phi = [r[a["flight"].schema.index("phi_rad")] for r in a["rows"]]
    assert sum(1 for x in phi if x != 0.0) > len(phi) // 2  # it banked: φ ≠ 0 was flown
    assert a["python_ticks"] <= 4, a["python_ticks"]


class _Hook:
    """A hook acting every ``every`` ticks, saying so (next_tick) or not."""

    def __init__(self, every: int, says: bool) -> None:
        self.every = every
        self.called: list[int] = []
        if says:
            self.next_tick = lambda fl: (fl.sim.k // every + 1) * every

    def __call__(self, fl: Flight) -> None:
        self.called.append(fl.sim.k)
        if fl.sim.k % self.every == 0 and fl.sim.k == 2 * self.every:
            fl.heading_ref_rad = 0.2  # a ground station's new heading, between two bursts


@pytest.mark.slow
def test_a_hook_is_called_at_every_tick_it_names_and_one_that_names_none_gets_every_tick(
        ) -> None:
    m = replace(load_mission(PAPER), duration_s=2.0)
    says, silent = _Hook(25, True), _Hook(25, False)
    a = _fly(m, "ccntsm-hsmo", bursts=True, log_every=100, hook=says)
    b = _fly(m, "ccntsm-hsmo", bursts=True, log_every=100, hook=silent)
    _compare(a, b)
    assert set(range(25, 2001, 25)) <= set(says.called)
    assert silent.called == list(range(1, 2001))
    assert b["python_ticks"] == 2000 and a["python_ticks"] <= 2


def test_what_a_burst_does_not_fly_is_named() -> None:
    tecs = Flight(replace(load_mission(PAPER), duration_s=1.0), "tecs")
    assert tecs.burst_reason() == ""  # TECS flies in bursts from its first tick
    tecs.step_burst(100)
    assert tecs.sim.k == 100 and tecs.burst_reason() == ""
    noisy = Flight(replace(load_mission(REPO / "missions" / "noise.toml"), duration_s=1.0),
                   "ccntsm-hsmo")
    noisy.step()
    assert noisy.burst_reason() == ""  # a [noise] table is a tick part: it flies in bursts
    own = Flight(replace(load_mission(PAPER), duration_s=1.0), "ccntsm-hsmo")
    own.sim.sensors, own._ideal_sensors = _Biased(), False  # a sensor model of one's own
    own.step()
    assert "sensor model of its own" in own.burst_reason()  # flown tick by tick, in Python
    shaped = Flight(replace(load_mission(REPO / "missions" / "calm_steps.toml"), duration_s=1.0),
                    "ccntsm-hsmo")
    shaped.step()
    assert shaped.burst_reason() == ""  # a shaped schedule is a tick part: it flies in bursts
    fresh = Flight(replace(load_mission(PAPER), duration_s=1.0), "ccntsm-hsmo")
    assert "observers" in fresh.burst_reason()  # the first tick starts them, in Python
    fresh.step()
    assert fresh.burst_reason() == ""


def test_the_switch_and_a_foreign_layout_give_python_ticks_and_a_reason(
        monkeypatch: pytest.MonkeyPatch) -> None:
    fl = Flight(replace(load_mission(PAPER), duration_s=1.0), "ccntsm-hsmo")
    monkeypatch.setenv("FLYWING_BURST", "0")
    h, why = cxx.handles(fl.plant)
    assert h is None and "switched off" in why
    monkeypatch.delenv("FLYWING_BURST")
    monkeypatch.setattr(cxx, "_EXEC_SIZE", cxx._EXEC_SIZE + 8)
    h, why = cxx.handles(fl.plant)
    assert h is None and "layout" in why
    monkeypatch.undo()
    h, why = cxx.handles(fl.plant)
    assert h is not None and why == ""
    assert len(set(h.measured.tolist())) == len(MEASURED)


@pytest.mark.slow
def test_rows_every_tick_are_made_in_bursts_and_written_as_python_writes_them(
        tmp_path: Path) -> None:
    m = replace(load_mission(PAPER), duration_s=16.0)
    out = {}
    for bursts in (True, False):
        fl = Flight(m, "cndi-hsmo")
        if not bursts:
            fl._burst = "switched off by the test"
        rows: list[tuple[float, ...]] = []
        keep, plot = ListWriter(rows), PlotRows(13)
        csv = CsvBlockWriter(tmp_path / f"{bursts}.csv", fl.schema, block_rows=1000)
        first = fl.row()
        for w in (keep, plot, csv):
            w.write(first)
        calls = [0]

        def counted(step: Any = fl.step, calls: list[int] = calls) -> bool:
            calls[0] += 1
            return bool(step())

        fl.step = counted  # type: ignore[method-assign]
        run(fl, 16000, 1, [keep, plot, csv])
        n_python = calls[0]
        csv.close()
        out[bursts] = (rows, plot.array(len(fl.schema)), (tmp_path / f"{bursts}.csv")
                       .read_bytes(), n_python)
    (ra, pa, ca, na), (rb, pb, cb, nb) = out[True], out[False]
    assert ca == cb and ca.count(b"\n") == 16000 + 2
    assert np.array_equal(pa, pb)
    assert _same(ra, rb)
    assert nb == 16000 and na <= 3, na  # every row made in bursts, not tick by tick


class _Target:
    """A ground station's altitude and airspeed setpoints, sent between two bursts at the
    ticks ``at`` (a hook that names its ticks, as serve's do)."""

    def __init__(self, at: Mapping[int, tuple[float | None, float | None]]) -> None:
        self.at = at

    def next_tick(self, fl: Flight) -> int:
        later = [k for k in self.at if k > fl.sim.k]
        return min(later) if later else 1 << 62

    def __call__(self, fl: Flight) -> None:
        if fl.sim.k in self.at:
            fl.reference.set_target(*self.at[fl.sim.k])


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["ccntsm-hsmo", "tecs"])
def test_a_shaped_schedule_in_bursts_is_the_flight_tick_by_tick(controller: str) -> None:
    """calm_steps' shaper through both steps (100 → 150 m at 5 s, 25 → 30 m/s at 25 s): the
    reference is sampled in the burst on the flight's own state, as Python samples it."""
    m = replace(load_mission(REPO / "missions" / "calm_steps.toml"), duration_s=28.0)
    a, b = _both(m, controller)
    assert b["python_ticks"] == 28000
    assert a["python_ticks"] <= 3, a["python_ticks"]
    fa, fb = a["flight"], b["flight"]
    assert fa.ref == fb.ref and fa.ref.v_mps > 25.5 and fa.ref.h_m > 149.0  # both steps on
    assert _same(fa.truth_derivs, fb.truth_derivs)
    assert np.array_equal(fa.reference.state, fb.reference.state)


@pytest.mark.slow
def test_ground_station_setpoints_between_bursts_are_flown_as_python_flies_them() -> None:
    """Targets sent at 1 s and 2.5 s (then one axis only) on the paper mission: the shaper
    starts where the printed profile is, and the bursts fly the rest as Python does."""
    m = replace(load_mission(PAPER), duration_s=6.0)
    at = {1000: (40.0, 27.0), 2500: (None, 24.0)}
    a = _fly(m, "ccntsm-hsmo", bursts=True, hook=_Target(at))
    b = _fly(m, "ccntsm-hsmo", bursts=False, hook=_Target(at))
    _compare(a, b)
    assert a["python_ticks"] <= 4, a["python_ticks"]
    assert a["flight"].reference.target == (40.0, 24.0)
    assert a["flight"].ref.h_m > 21.0  # climbing towards 40 m, off the printed profile


@pytest.mark.slow
def test_an_unshaped_ramp_schedule_in_bursts_is_the_flight_tick_by_tick(tmp_path: Path) -> None:
    """A piecewise-linear schedule as given (its slope by a forward difference, no shaper)."""
    raw = tomllib.loads((REPO / "missions" / "calm_steps.toml").read_text())
    raw["mission"]["duration_s"] = 6.0
    raw["reference"] = {"kind": "schedule", "shaped": False,
                        "altitude": {"kind": "piecewise-linear",
                                     "points": [[0.0, 100.0], [2.0, 100.0], [7.0, 105.0]]},
                        "airspeed": {"kind": "piecewise-linear",
                                     "points": [[0.0, 25.0], [3.0, 25.0], [6.0, 25.6]]}}
    m = parse_mission(raw, tmp_path / "ramp.toml")
    a, _ = _both(m, "ccntsm-hsmo")
    assert a["python_ticks"] <= 3, a["python_ticks"]
    assert a["flight"].ref.h_dot_mps == pytest.approx(1.0, rel=1e-6)


@pytest.mark.slow
def test_a_navigated_flight_in_bursts_is_the_flight_tick_by_tick() -> None:
    """square_wind's legs (L1 on a line, each waypoint's test, the turn anticipation) in a
    crosswind: the items are reached at the same ticks, by the same test, and the rows, the
    events and the cross-track score are those of the flight tick by tick.  A tick that
    reaches an item is Python's (it moves the mission on); its row is not lost."""
    m = replace(load_mission(REPO / "missions" / "square_wind.toml"), duration_s=45.0)
    a, b = _both(m, "ccntsm-hsmo")
    na, nb = a["flight"].navigator, b["flight"].navigator
    assert len(na.reached_log) >= 2 and na.reached_log == nb.reached_log
    assert a["python_ticks"] <= 3 + 2 * len(na.reached_log), a["python_ticks"]
    sa, sb = a["flight"].nav_score, b["flight"].nav_score
    assert sa.xtrack_n > 0 and np.array_equal(sa.vec, sb.vec, equal_nan=True)
    assert np.array_equal(na.vec, nb.vec, equal_nan=True) and na.last == nb.last


@pytest.mark.slow
def test_a_minimum_ground_speed_in_bursts_is_flown_as_python_flies_it() -> None:
    """square_wind with a minimum ground speed of 26 m/s first (a [[nav]] change_speed):
    its airspeed is brought up to date once a second in Python, in the turbulent crosswind
    and on each leg's head- and tailwind; bursts fly between, and the flight is the flight
    tick by tick."""
    doc = tomllib.loads((REPO / "missions" / "square_wind.toml").read_text(encoding="utf-8"))
    doc["nav"].insert(0, {"kind": "change_speed", "ground_speed_mps": 26.0})
    doc["mission"]["duration_s"] = 40.0
    m = parse_mission(doc, REPO / "missions" / "square_wind.toml")
    a, b = _both(m, "ccntsm-hsmo")
    assert a["flight"].navigator.min_ground_speed_mps == 26.0
    target = a["flight"].reference.target
    assert target is not None and target[1] > 26.0  # raised above the mission's 25 m/s
    assert 40 <= a["python_ticks"] <= 40 + 3 + 2 * len(a["flight"].navigator.reached_log) + 2
    assert a["python_ticks"] < b["python_ticks"] // 500


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["ccntsm-hsmo", "tecs"])
def test_loiters_in_bursts_are_flown_as_python_flies_them(controller: str) -> None:
    """loiter.toml: a circle's capture and the angle swept about it, a loiter for a time and
    one to an altitude, each ended at the tick Python ends it."""
    m = load_mission(REPO / "missions" / "loiter.toml")
    a, b = _both(m, controller)
    ha = [ev for _, ev in a["flight"].navigator.history]
    assert ha == [ev for _, ev in b["flight"].navigator.history]
    assert sum(ev.kind == "reached" for ev in ha) >= 2


class _Modes:
    """A ground station's mode changes between two bursts: RTL at 5 s, LOITER at 20 s."""

    def __init__(self) -> None:
        self.at = {5000: "RTL", 20000: "LOITER"}

    def next_tick(self, fl: Flight) -> int:
        later = [k for k in self.at if k > fl.sim.k]
        return min(later) if later else 1 << 62

    def __call__(self, fl: Flight) -> None:
        if fl.sim.k in self.at:
            fl.navigator.set_mode(self.at[fl.sim.k])


@pytest.mark.slow
def test_mode_changes_between_bursts_are_flown_as_python_flies_them() -> None:
    m = replace(load_mission(REPO / "missions" / "square_wind.toml"), duration_s=30.0)
    a = _fly(m, "ccntsm-hsmo", bursts=True, log_every=10, hook=_Modes())
    b = _fly(m, "ccntsm-hsmo", bursts=False, log_every=10, hook=_Modes())
    _compare(a, b)
    assert a["flight"].navigator.mode == "LOITER" and a["python_ticks"] <= 12


@pytest.mark.slow
def test_realistic_sensors_and_the_estimator_in_bursts_are_flown_as_python_flies_them() -> None:
    """paper_sensors through the throttle fault: the sensor suite (its noise drawn in the
    tick) and the estimator between it and the law, the servos, the rows' sensor columns:
    bursts and ticks are the same flight, and Python flies only the first tick and the
    fault's."""
    m = replace(load_mission(REPO / "missions" / "paper_sensors.toml"), duration_s=17.0)
    a, b = _both(m, "ccntsm-hsmo")
    assert a["python_ticks"] <= 3, a["python_ticks"]
    fa, fb = a["flight"], b["flight"]
    assert np.array_equal(fa.sim.suite.vec, fb.sim.suite.vec, equal_nan=True)
    assert np.array_equal(fa.estimator.vec, fb.estimator.vec, equal_nan=True)
    assert fa.frame == fb.frame and fa.frame is not None


class _Biased:
    """A sensor model of a user's own: the truth, 1 m high."""

    def measure(self, truth: Any) -> Any:
        return replace(truth, h_m=truth.h_m + 1.0)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["uniform", "gaussian"])
def test_additive_noise_in_bursts_is_flown_as_python_flies_it(kind: str) -> None:
    """noise.toml's [noise] table (and the same amplitudes Gaussian) through its climb at
    20 s: the laws fly on the noisy measurement in both, the same noise bit for bit, and
    Python flies only the first tick."""
    m = load_mission(REPO / "missions" / "noise.toml")
    m = replace(m, duration_s=22.0, noise=replace(m.noise, kind=kind))
    a, b = _both(m, "ccntsm-hsmo")
    assert a["python_ticks"] <= 2, a["python_ticks"]
    na, nb = a["flight"].sim.sensors, b["flight"].sim.sensors
    assert np.array_equal(na.vec, nb.vec) and na.vec[1] == 22000  # a draw a tick


@pytest.mark.slow
def test_the_survey_on_sensors_with_navigation_in_bursts_is_the_flight_tick_by_tick() -> None:
    """The survey's first leg and turn (the first waypoint at ~59 s): navigation flown on the
    estimate (GPS position, estimated height), in wind and turbulence, on the servos."""
    m = replace(load_mission(REPO / "missions" / "long" / "survey.toml"), duration_s=66.0)
    a, b = _both(m, "ccntsm-hsmo")
    na, nb = a["flight"].navigator, b["flight"].navigator
    assert len(na.reached_log) >= 1 and na.reached_log == nb.reached_log
    assert a["python_ticks"] <= 3 + 2 * len(na.reached_log) + 2


@pytest.mark.slow
def test_sensor_faults_in_bursts_are_flown_as_python_flies_them() -> None:
    """sensor_faults.toml: a GPS dropout, a baro step and a pitot blockage.  A burst ends
    before each fault's start (Python announces it); the suite applies them in its tick;
    the estimator's warnings (here: the pitot declared failed) are
    ticks it leaves to Python, which words them: the same events at the same times (the
    +3 m baro step is within the gate: followed, not refused)."""
    m = load_mission(REPO / "missions" / "sensor_faults.toml")
    a, b = _both(m, "ccntsm-hsmo")
    texts = [text for _, text, _ in a["events"]]
    assert sum("sensor fault" in t for t in texts) == 3
    assert any("declared failed" in t for t in texts)
    assert a["python_ticks"] < b["python_ticks"] // 100, a["python_ticks"]


@pytest.mark.slow
def test_a_fence_breach_and_the_gps_failsafe_in_bursts_are_flown_as_python_flies_them(
) -> None:
    """The survey's first leg with an inclusion box it leaves at 1000 m north and, later, a
    GPS dropout with FS_GPS_TIMEOUT 10 s: a burst leaves the tick at which the fence's
    breaches change to Python (which takes RTL) and ends before the tick at which the GPS
    failsafe is due; the rows, events and the navigator are those of the flight tick by
    tick, and only those ticks (and the estimator's and the faults' own) were Python's."""
    doc = tomllib.loads((REPO / "missions" / "long" / "survey.toml").read_text())
    doc["mission"]["duration_s"] = 75.0
    doc["failsafe"] = {"FENCE_ENABLE": 1, "FS_GPS_TIMEOUT": 10}
    doc["fence"] = [{"kind": "inclusion_polygon",
                     "points_m": [[-500, -500], [1000, -500], [1000, 700], [-500, 700]]}]
    doc["sensor_fault"] = [{"kind": "gps_dropout", "at_s": 55.0, "duration_s": 15.0}]
    m = parse_mission(doc, REPO / "missions" / "long" / "survey.toml")
    a, b = _both(m, "ccntsm-hsmo")
    texts = [text for _, text, _ in a["events"]]
    assert any(t.startswith("fence breached") for t in texts), texts
    assert any(t.startswith("fence: inside again") for t in texts), texts
    assert any(t.startswith("GPS failsafe: no fix for 10 s") for t in texts), texts
    assert a["flight"].fence_breach_count == b["flight"].fence_breach_count == 1
    na, nb = a["flight"].navigator, b["flight"].navigator
    assert na.mode == nb.mode == "RTL"
    assert np.array_equal(na.vec, nb.vec, equal_nan=True)
    assert a["python_ticks"] <= 20, a["python_ticks"]
