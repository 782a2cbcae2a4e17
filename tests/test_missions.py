"""Every file in ``missions/`` is flown against its own ``[expect]``: a new mission is a new test.

Each (mission, controller) pair from the mission's own ``controllers`` list is
one test, flown with the mission's own configuration, seed and drag reading.
The measured values are computed here from the logged rows (h − h_ref,
v − v_ref, runs of saturated ticks), independently of the report code, and
then compared with the report's own verdicts so that the two cannot drift
apart.  See missions/README.md for the criteria.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from autopilot.flight.navmetrics import CAPTURE_S
from autopilot.guidance.navigator import NavParams
from autopilot.mission.mission import EXPECT_KEYS, Mission, MissionError, load_mission
from autopilot.output.report import check_expectations
from autopilot.output.runner import FlightResult, fly

MISSIONS = Path(__file__).resolve().parents[1] / "missions"


def _cases() -> list[Any]:
    """One pytest parameter per (mission file, controller of that file)."""
    cases: list[Any] = []
    for f in sorted(MISSIONS.glob("*.toml")):
        try:
            controllers: tuple[str | None, ...] = load_mission(f).controllers
        except MissionError:
            controllers = (None,)  # the test then fails with the loader's message
        cases += [pytest.param(f, c, id=f"{f.stem}/{c}") for c in controllers]
    return cases


def _longest_run_s(flags: np.ndarray, dt_s: float) -> float:
    """Longest run of consecutive non-zero flags, in seconds."""
    longest = run = 0
    for f in flags:
        run = run + 1 if f else 0
        longest = max(longest, run)
    return longest * dt_s


def _measured(mission: Mission, r: FlightResult) -> dict[str, float]:
    t = r.column("t_s")
    e_h = r.column("h_m") - r.column("h_ref_m")
    e_v = r.column("v_mps") - r.column("v_ref_mps")
    after = t >= float(mission.expect_for(r.controller).get("after_s", mission.score_from_s))
    win = t >= mission.score_from_s
    dt_log = float(np.median(np.diff(t)))
    assert dt_log == pytest.approx(r.dt_s), "mission tests need every tick logged"
    return {
        "e_h_max_m": float(np.max(np.abs(e_h[after]))),
        "e_v_max_mps": float(np.max(np.abs(e_v[after]))),
        "e_h_rms_max_m": float(np.sqrt(np.mean(e_h[win] ** 2))),
        "e_v_rms_max_mps": float(np.sqrt(np.mean(e_v[win] ** 2))),
        "max_saturated_s": _longest_run_s(r.column("saturated"), r.dt_s),
    }


def _nav_measured(mission: Mission, r: FlightResult) -> dict[str, float | bool]:
    """The navigation criteria from the logged rows: cross-track RMS on each leg from
    xtrack_capture_s after it began, and the waypoint runs of nav_seq in AUTO, in order, each
    ending within its acceptance radius of its point."""
    exp = mission.expect_for(r.controller)
    out: dict[str, float | bool] = {}
    t, seq, leg = r.column("t_s"), r.column("nav_seq"), r.column("nav_leg")
    xt, mode = r.column("xtrack_m"), r.column("nav_mode")
    if "xtrack_rms_max_m" in exp:
        capture = float(exp.get("xtrack_capture_s", CAPTURE_S))
        start = np.full(len(t), np.nan)
        for k in range(len(t)):
            if leg[k]:
                new_leg = k == 0 or not leg[k - 1] or seq[k] != seq[k - 1]
                start[k] = t[k] if new_leg else start[k - 1]
        counted = (leg == 1) & (t - start >= capture)
        out["xtrack_rms_max_m"] = (float(np.sqrt(np.mean(xt[counted] ** 2))) if counted.any()
                                   else math.inf)
    if "waypoints_in_order" in exp:
        radius = NavParams.from_values(mission.nav_params).wp_radius_m
        n, e = r.column("x_n_m"), r.column("y_e_m")
        auto = (mode == 1) & (seq >= 0)  # (the first row: no update yet)
        runs: list[tuple[int, int]] = []  # (seq, last row index)
        for k in np.flatnonzero(auto).tolist():
            if runs and runs[-1][0] == seq[k] and runs[-1][1] == k - 1:
                runs[-1] = (runs[-1][0], int(k))
            else:
                runs.append((int(seq[k]), int(k)))
        wps = [(s_, k) for s_, k in runs if mission.nav[s_].kind == "waypoint"]
        plan = [i for i, it in enumerate(mission.nav) if it.kind == "waypoint"]
        assert not any(it.kind == "jump" for it in mission.nav), "unroll jumps here first"
        ok = [s_ for s_, _ in wps] == plan
        for s_, k in wps:
            it = mission.nav[s_]
            assert it.north_m is not None and it.east_m is not None
            ok = ok and math.hypot(n[k] - it.north_m, e[k] - it.east_m) <= (
                it.acceptance_m or radius)
        out["waypoints_in_order"] = ok
    return out


def test_missions_are_collected() -> None:
    """The glob finds the paper mission and at least five others, each with criteria."""
    files = sorted(MISSIONS.glob("*.toml"))
    assert "paper.toml" in [f.name for f in files]
    assert len(files) >= 6
    for f in files:
        assert load_mission(f).expect, f"{f.name} has no [expect] criteria"


@pytest.mark.parametrize(("path", "controller"), _cases())
def test_mission(path: Path, controller: str | None) -> None:
    mission = load_mission(path)  # raises (fails) for a malformed file
    assert controller is not None
    r = fly(mission, controller)
    exp = mission.expect_for(controller)
    label = f"{path.name} / {controller} ({r.config})"
    fails: list[str] = []

    completes = bool(exp.get("completes", True))
    if completes and r.diverged:
        fails.append(f"diverged at {r.divergence_time_s:.3f} s: {r.divergence_cause}")
    if not completes:
        if not r.diverged:
            fails.append("expected to diverge (completes = false) but completed")
        else:
            # a detected divergence stops the flight cleanly at that tick
            assert r.divergence_cause, f"{label}: divergence without a cause"
            assert r.divergence_time_s is not None
            assert r.divergence_time_s < mission.duration_s
            assert r.sim_time_s == pytest.approx(r.divergence_time_s)
            assert r.rows[-1][0] == pytest.approx(r.divergence_time_s)
            assert np.all(np.isfinite(np.array(r.rows))), f"{label}: non-finite values logged"

    measured = _measured(mission, r)
    for key, value in measured.items():
        if key in exp:
            limit = float(exp[key])
            if r.diverged or not value <= limit:
                fails.append(f"{key} ({EXPECT_KEYS[key]}): measured {value:.4g}, "
                             f"limit {limit:.4g}")

    nav = _nav_measured(mission, r) if mission.nav else {}
    for key, got in nav.items():
        if key == "waypoints_in_order":
            if got != exp[key]:
                fails.append(f"{key} ({EXPECT_KEYS[key]}): measured {got}, expected {exp[key]}")
        elif r.diverged or not got <= float(exp[key]):
            fails.append(f"{key} ({EXPECT_KEYS[key]}): measured {got:.4g}, "
                         f"limit {float(exp[key]):.4g}")
    measured.update({k: float(v) for k, v in nav.items() if k != "waypoints_in_order"})

    report = check_expectations(mission, r, r.column("t_s"), r.column("e_h_m"),
                                r.column("e_v_mps"))
    if "waypoints_in_order" in nav:
        assert report["waypoints_in_order"]["measured"] == nav["waypoints_in_order"], (
            f"{label}: report and rows disagree on waypoints_in_order")
    for key, verdict in report.items():
        if key in measured:
            assert verdict["measured"] == pytest.approx(measured[key], rel=1e-6, abs=1e-9), (
                f"{label}: report measures {key} = {verdict['measured']}, test {measured[key]}")
    mine = {k for k in exp if k not in ("after_s", "xtrack_capture_s")}  # settings
    assert mine <= set(report), f"{label}: report skips criteria {sorted(mine - set(report))}"
    assert all(v["passed"] for v in report.values()) == (not fails), (
        f"{label}: report verdict {report} disagrees with the test's {fails}")
    assert not fails, f"{label}: " + "; ".join(fails)
