"""Online metrics (every tick, constant memory) equal the same figures computed from the rows."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from autopilot.flight.metrics import OnlineMetrics
from autopilot.mission.mission import load_mission
from autopilot.output.report import expectation_values, summarise
from autopilot.output.runner import fly

MISSION = """
[mission]
name = "metrics"
duration_s = 8.0
controllers = ["ccntsm-hsmo"]
score_from_s = 0.5
settle_band_h_m = 0.05
settle_band_v_mps = 0.02
[reference]
kind = "paper"
[[wind]]
kind = "sine"
amplitude_mps = 3.0
[[fault]]
surface = "throttle"
at_s = 3.0
effectiveness = 0.8
[[fault]]
surface = "elevator"
at_s = 6.0
effectiveness = 0.8
[expect]
after_s = 1.5
e_h_max_m = 5.0
e_v_max_mps = 10.0
e_h_rms_max_m = 2.0
e_v_rms_max_mps = 2.0
"""


def settling_offline(t: np.ndarray, e: np.ndarray, t0: float, band: float, t1: float
                     ) -> float | None:
    """Time after t0 until |e| stays within band up to t1 (None: it never does)."""
    sel = (t >= t0) & (t < t1)
    ts, es = t[sel], np.abs(e[sel])
    out = np.nonzero(es > band)[0]
    if out.size == 0:
        return 0.0
    if out[-1] == ts.size - 1:
        return None
    return float(ts[out[-1] + 1] - t0)


def test_online_equals_offline(tmp_path: Path) -> None:
    path = tmp_path / "m.toml"
    path.write_text(MISSION, encoding="utf-8")
    mission = load_mission(path)
    r = fly(mission, "ccntsm-hsmo")  # every tick logged
    t, eh, ev = r.column("t_s"), r.column("e_h_m"), r.column("e_v_mps")
    online = expectation_values(mission, r)
    offline = expectation_values(mission, r, t, eh, ev)
    for k, v in offline.items():
        assert online[k] == pytest.approx(v, rel=1e-12, abs=1e-15), k
    s = summarise(mission, r)
    win = t >= 0.5
    assert s["e_h_rms_m"] == pytest.approx(math.sqrt(np.mean(eh[win] ** 2)), rel=1e-12)
    assert s["e_v_max_mps"] == pytest.approx(np.max(np.abs(ev[win])), rel=1e-12)
    bounds = [3.0, 6.0, math.inf]
    for ev_s, t0, t1 in zip(s["events"], bounds, bounds[1:], strict=False):
        sel = (t >= t0) & (t < t1)
        assert ev_s["e_h_max_m"] == pytest.approx(np.max(np.abs(eh[sel])), rel=1e-12)
        assert ev_s["e_v_rms_mps"] == pytest.approx(math.sqrt(np.mean(ev[sel] ** 2)), rel=1e-12)
        assert ev_s["settling_h_s"] == settling_offline(t, eh, t0, 0.05, t1)
        assert ev_s["settling_v_s"] == settling_offline(t, ev, t0, 0.02, t1)
    de = np.diff(r.column("elevator_cmd_rad")[1:]) / np.diff(t[1:])
    assert s["max_elevator_rate_radps"] == pytest.approx(np.max(np.abs(de)), rel=1e-9)
    dth = np.diff(r.column("throttle_cmd")[1:]) / np.diff(t[1:])
    assert s["max_throttle_rate_ps"] == pytest.approx(np.max(np.abs(dth)), rel=1e-9)
    met = r.metrics
    assert met is not None
    assert met.tv_elevator_rad == pytest.approx(
        np.sum(np.abs(np.diff(r.column("elevator_cmd_rad")[1:]))), rel=1e-9)
    assert met.tv_throttle == pytest.approx(
        np.sum(np.abs(np.diff(r.column("throttle_cmd")[1:]))), rel=1e-9)


def test_settling_across_segments() -> None:
    """An error that leaves the band in one segment and is back only in the next."""
    m = OnlineMetrics([1.0, 2.0], band_h_m=0.1, band_v_mps=1.0)
    times = np.arange(0.0, 3.0, 0.25)
    eh = np.where(times < 2.0, 1.0, 0.0)  # out until 2 s (a boundary), in afterwards
    for ti, e in zip(times, eh, strict=True):
        m.add(float(ti), float(e), 0.0, 0.0, 0.0)
    assert m.window(1.0).settling_h_s == pytest.approx(1.0)  # back in at t = 2.0
    assert m.window(1.0, 2.0).settling_h_s is None  # never back within [1, 2)
    assert m.window(2.0).settling_h_s == 0.0
    assert m.window(0.0).settling_v_s == 0.0


def test_streamed_csv_equals_kept_rows(tmp_path: Path) -> None:
    path = tmp_path / "m.toml"
    path.write_text(MISSION.replace("duration_s = 8.0", "duration_s = 1.0"), encoding="utf-8")
    mission = load_mission(path)
    streamed = tmp_path / "s.csv"
    r1 = fly(mission, "ccntsm-hsmo", csv_path=streamed, keep_rows=False, log_rate_hz=100.0)
    r2 = fly(mission, "ccntsm-hsmo", log_rate_hz=100.0)
    assert r1.rows == []
    from autopilot.output.report import write_csv

    kept = tmp_path / "k.csv"
    write_csv(kept, r2)
    assert streamed.read_bytes() == kept.read_bytes()
    assert summarise(mission, r1)["e_h_rms_m"] == summarise(mission, r2)["e_h_rms_m"]


def _state(m: OnlineMetrics) -> tuple[object, ...]:
    return (repr(m.segments), m.seg.tobytes(), m.rates.tobytes())


def test_a_block_of_samples_adds_what_add_adds_sample_by_sample() -> None:
    """OnlineMetrics.add_block (a burst's samples, cut at the segment boundaries in one
    piece of code) leaves every segment, rate and total variation with add()'s bits (cut
    sample by sample in another): blocks that cross boundaries, start and end on them, hold a
    non-finite sample, go in and out of the settling bands."""
    rng = np.random.default_rng(7)
    n = 3000
    samples = np.column_stack((
        np.arange(1, n + 1) * 0.001,
        rng.normal(0.0, 0.06, n) * np.where(rng.random(n) < 0.02, 20.0, 1.0),
        rng.normal(0.0, 0.02, n),
        rng.normal(0.0, 0.1, n),
        rng.uniform(0.0, 1.0, n),
    ))
    samples[1234, 2] = math.nan  # a diverging tick's values are not averaged
    bounds = [0.5, 1.0, 1.0005, 2.5, 2.7]
    one, blocks = OnlineMetrics(bounds, 0.05, 0.02), OnlineMetrics(bounds, 0.05, 0.02)
    one.add(0.0, 0.1, 0.0, 0.0, 0.5, commanded=False)
    blocks.add(0.0, 0.1, 0.0, 0.0, 0.5, commanded=False)
    for row in samples.tolist():
        one.add(*row)
    cuts = [0, 1, 7, 499, 500, 1000, 1001, 1700, 2699, 2700, n]  # 500: t = 0.501
    for a, b in itertools.pairwise(cuts):
        blocks.add_block(samples[a:b])
    assert _state(blocks) == _state(one)
    assert one.segments[2].n == 1 and one.segments[3].n > 0  # t = 1.0 alone in [1, 1.0005)
    assert one.segments[1].in_after_out_h is not None  # the bands were left and re-entered



def test_a_second_sample_at_the_same_instant_is_no_command_step() -> None:
    """The command rates and total variations are over steps forward in time: a second sample
    at the same instant adds no step (and divides by no zero interval); it replaces the last
    sample, from which the next step is taken."""
    m = OnlineMetrics([10.0], band_h_m=0.1, band_v_mps=1.0)
    m.add(0.0, 0.0, 0.0, 0.00, 0.50)
    m.add(0.1, 0.0, 0.0, 0.01, 0.52)  # 0.1 rad/s, 0.2 /s
    m.add(0.1, 0.0, 0.0, 0.03, 0.56)  # the same instant: no step
    m.add(0.2, 0.0, 0.0, 0.04, 0.57)  # from (0.03, 0.56): 0.1 rad/s, 0.1 /s
    assert m.max_elevator_rate_radps == pytest.approx(0.1, rel=1e-9)
    assert m.max_throttle_rate_ps == pytest.approx(0.2, rel=1e-9)
    assert m.tv_elevator_rad == pytest.approx(0.02, rel=1e-9)
    assert m.tv_throttle == pytest.approx(0.03, rel=1e-9)


#: A flight that hits the ground at ~1 s, long before its scoring window opens at 5 s.
EARLY_CRASH = """
[mission]
name = "early-crash"
duration_s = 10.0
controllers = ["ccntsm-hsmo"]
score_from_s = 5.0
[initial]
h_m = 2.0
gamma_deg = -30.0
[reference]
kind = "paper"
[expect]
e_h_rms_max_m = 1.0
e_h_max_m = 5.0
"""


def test_a_flight_with_no_tick_to_score_has_no_figures_and_fails(tmp_path: Path) -> None:
    """Diverged before score_from_s: the summary's figures are null (not 0.0, which reads as
    perfect tracking), the table shows — and marks the flight diverged, and every criterion
    that needs a figure fails (issue #31)."""
    from autopilot.output.report import write_comparison

    p = tmp_path / "m.toml"
    p.write_text(EARLY_CRASH)
    ms = load_mission(p)
    r = fly(ms, "ccntsm-hsmo")
    assert r.diverged and r.divergence_time_s is not None and r.divergence_time_s < 5.0
    assert r.metrics is not None and r.metrics.window(5.0).n == 0
    s = summarise(ms, r)
    for key in ("e_h_rms_m", "e_h_max_m", "e_v_rms_mps", "e_v_max_mps"):
        assert s[key] is None, key
    for key in ("e_h_rms_max_m", "e_h_max_m"):
        assert s["expect"][key]["passed"] is False and s["expect"][key]["measured"] is None
    assert s["passed"] is False
    write_comparison(tmp_path / "comparison.md", ms, {"ccntsm-hsmo": s})
    row = next(ln for ln in (tmp_path / "comparison.md").read_text().splitlines()
               if ln.startswith("| ccntsm-hsmo"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[0] == "ccntsm-hsmo (diverged)"
    assert cells[1:5] == ["—"] * 4, row
    assert "0.0000" not in row and "diverged at" in row and cells[-1] == "FAIL"
