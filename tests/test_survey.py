"""The ten-minute survey (missions/long/survey.toml): a lawnmower of six 1.5 km legs on
realistic sensors and servos in wind and turbulence, then RTL.  Flown once, with its rows at
10 Hz (the scores come from every tick: autopilot.flight.metrics.OnlineMetrics and the
navigator's own cross-track score), judged by its [expect] table, and by where it ends: in
RTL, circling home at RTL_ALTITUDE."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from autopilot.guidance.navigator import NAV_MODES, NavParams
from autopilot.mission.mission import load_mission
from autopilot.output.report import check_expectations
from autopilot.output.runner import fly

SURVEY = Path(__file__).resolve().parents[1] / "missions" / "long" / "survey.toml"


@pytest.mark.slow
def test_the_survey_flies_its_legs_in_order_then_comes_home() -> None:
    mission = load_mission(SURVEY)
    r = fly(mission, "ccntsm-hsmo", log_rate_hz=10.0)
    assert not r.diverged, r.divergence_cause
    assert r.sim_time_s == pytest.approx(600.0)
    report = check_expectations(mission, r)
    failed = {k: v for k, v in report.items() if not v["passed"]}
    assert not failed, failed
    assert {"waypoints_in_order", "xtrack_rms_max_m", "e_h_rms_max_m"} <= set(report)
    nav = r.navigator
    assert nav is not None
    assert [seq for seq, *_ in nav.reached_log] == list(range(11))  # every leg's end
    # the last minute: RTL, circling home at RTL_ALTITUDE above it
    params = NavParams()
    t = r.column("t_s")
    last = t >= 540.0
    dist = np.hypot(r.column("x_n_m")[last], r.column("y_e_m")[last])
    mode = r.column("nav_mode")[last]
    assert np.all(mode == NAV_MODES.index("RTL"))
    assert np.all(np.abs(dist - params.loiter_radius_m) < 60.0), (dist.min(), dist.max())
    home_h = r.navigator.home_alt_msl_m if r.navigator else math.nan
    assert params.rtl_alt_agl_m is not None
    h = r.column("h_m")[last]
    assert np.all(np.abs(h - (home_h + params.rtl_alt_agl_m)) < 3.0), (h.min(), h.max())
    # the estimator flew it: the sensor columns are there and the GPS stayed valid (the
    # first row is the start, before the first sensor frame)
    assert np.all(r.column("gps_valid")[1:] == 1.0)
