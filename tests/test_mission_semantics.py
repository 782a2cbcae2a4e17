"""What a valid mission means: event order, coincident events, wind limits, targets, seeds."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest

from autopilot.controllers.paper.registry import with_gains
from autopilot.controllers.paper.scheme import Scheme, default_config
from autopilot.mission.mission import MissionError, load_mission
from autopilot.model.params import AircraftParams
from autopilot.output.runner import Flight
from autopilot.world.plant import FlywingPlant, InitialState

BASE = """
[mission]
name = "m"
duration_s = 1.0
[reference]
kind = "schedule"
shaped = false
altitude = { points = [[0.0, 100.0], [8.0, 116.0]] }
airspeed = { points = [[0.0, 25.0]] }
[initial]
h_m = 100.0
gamma_deg = 0.0
"""


def _mission(tmp_path: Path, extra: str) -> Path:
    p = tmp_path / "m.toml"
    p.write_text(BASE + extra, encoding="utf-8")
    return p


def test_faults_apply_in_time_order_not_file_order(tmp_path: Path) -> None:
    m = load_mission(_mission(tmp_path, """
[[fault]]
surface = "throttle"
at_s = 0.3
effectiveness = 0.5
[[fault]]
surface = "throttle"
at_s = 0.1
effectiveness = 0.8
"""))
    fl = Flight(m, "ccntsm-hsmo")
    while fl.t_s < 0.5:
        fl.step()
    assert fl.plant.truth().throttle_eff == 0.5


def test_coincident_events_share_one_window(tmp_path: Path) -> None:
    m = load_mission(_mission(tmp_path, """
[[fault]]
surface = "throttle"
at_s = 0.2
effectiveness = 0.8
[[fault]]
surface = "elevator"
at_s = 0.2
effectiveness = 0.8
"""))
    assert len(m.events()) == 1 and "+" in m.events()[0][1]


def test_wind_terms_that_add_up_past_the_plant_limit_are_refused(tmp_path: Path) -> None:
    extra = "".join("""
[[wind]]
kind = "constant"
headwind_mps = 25.0
""" for _ in range(3))
    with pytest.raises(MissionError, match="wind"):
        load_mission(_mission(tmp_path, extra))


def test_a_ground_station_target_on_an_unshaped_schedule_starts_where_the_reference_is(
    tmp_path: Path,
) -> None:
    fl = Flight(load_mission(_mission(tmp_path, "")), "ccntsm-hsmo")
    for _ in range(500):
        fl.step()
    before = fl.ref.h_m
    fl.reference.set_target(None, 28.0)
    fl.step()
    assert fl.ref.h_m == pytest.approx(before, abs=0.01)  # no jump back to the start


def test_controller_cannot_plan_more_elevator_than_the_airframe_has() -> None:
    with pytest.raises(ValueError, match=r"ELEV_LIM_DEG must be in \[1, 25\]"):
        with_gains(default_config(), {"ELEV_LIM_DEG": 40.0})
    cfg = replace(default_config(), elevator_limit_rad=math.radians(40.0))  # built by hand
    with pytest.raises(ValueError, match="airframe"):
        Scheme("ccntsm-hsmo", AircraftParams(), cfg, 0.001)


def test_turbulence_seeds_zero_and_one_differ() -> None:
    gusts = []
    for seed in (0, 1):
        p = FlywingPlant()
        p.reset(InitialState(h_m=100.0, gamma_rad=0.0))
        p.set_turbulence(4, 8.0, seed)
        for _ in range(300):
            p.step()
        gusts.append(p.truth().wind_n_mps)
    assert gusts[0] != gusts[1]
