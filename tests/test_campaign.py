"""Monte-Carlo campaigns (``flywing campaign``): the file format, sampling, the same rows
whatever runs them (1 or 2 local workers, a Dask scheduler with workers started from the
command line), a killed worker, --resume, the report, and bad campaign files."""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from autopilot.app.cli import main
from autopilot.output.campaign import tomlw
from autopilot.output.campaign.report import median_ci, wilson, write_report, write_worst_missions
from autopilot.output.campaign.run import read_rows, run_campaign
from autopilot.output.campaign.spec import Campaign, CampaignError, load_campaign

REPO = Path(__file__).resolve().parent.parent
PAPER = REPO / "missions" / "paper.toml"
BIN = Path(sys.executable).parent
#: Bound on anything a test waits for (a cluster to start, a campaign to finish) (s).
WAIT_S = 240.0

TINY = f"""
[campaign]
name = "tiny"
mission = "{PAPER}"
controllers = ["ccntsm-hsmo", "tecs"]
runs = 3
sampling = "sobol"
seed = 4
worst = 1

[overrides]
mission = {{ duration_s = 2.5 }}
fault = [{{ surface = "elevator", at_s = 1.0, effectiveness = 0.8 }}]

[[dispersion]]
key = "aircraft.mass_kg"
relative = true
low = 0.9
high = 1.1

[[dispersion]]
key = "wind[0].amplitude_mps"
dist = "normal"
mean = 2.0
std = 0.5
low = 1.0
high = 3.0

[[dispersion]]
key = "fault[0].effectiveness"
name = "eff"
dist = "choice"
values = [0.7, 0.9]
"""


def _tiny(tmp_path: Path, text: str = TINY, name: str = "tiny.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


def _rows(out: Path) -> list[dict[str, Any]]:
    import pyarrow.parquet as pq

    return pq.read_table(out / "runs.parquet").to_pylist()


def _assert_same_rows(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> None:
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        assert ra.keys() == rb.keys()
        bad = [k for k in ra if not _same(ra[k], rb[k])]
        assert not bad, (ra["sample"], ra["controller"], {k: (ra[k], rb[k]) for k in bad})


# -- the file format and sampling -------------------------------------------------------------

def test_toml_writer_round_trips_every_mission() -> None:
    for path in sorted((REPO / "missions").glob("*.toml")):
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
        assert tomllib.loads(tomlw.dumps(raw, "a header\nof two lines")) == raw, path.name
    odd = {"t": {"a b": 1, "x": [1.5, -0.0, 1e-300, float("inf")], "s": 'q"\\\n',
                 "n": {"k": True}}, "arr": [{"v": 1}, {"v": 2, "w": {"z": "é"}}]}
    assert tomllib.loads(tomlw.dumps(odd)) == odd


@given(st.recursive(
    st.one_of(st.text(st.characters(codec="utf-8")), st.booleans(),
              st.integers(min_value=-(2**63), max_value=2**63 - 1), st.floats(),
              st.datetimes(timezones=st.just(dt.UTC)), st.datetimes(), st.dates(),
              st.times()),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(
        st.text(st.characters(codec="utf-8"), min_size=1), inner, max_size=3),
    max_leaves=10).flatmap(lambda v: st.just({"t": {"v": v}})))
@example({"t": {"v": {"0\n": ""}}})  # (a key ending in a newline: once taken as bare)
@settings(max_examples=500, deadline=None)
def test_toml_writer_round_trips_any_toml_value(doc: dict[str, object]) -> None:
    """Any value TOML holds comes back equal: characters beyond U+FFFF in keys and strings,
    control characters, date-times (a fuzzed campaign found the first and the last)."""
    back = tomllib.loads(tomlw.dumps(doc))
    assert _same_tree(back, doc), (doc, back)


def _same_tree(a: object, b: object) -> bool:
    """Equality of nested tables and arrays, with NaN equal to NaN."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_tree(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_tree(x, y) for x, y in zip(a, b, strict=True))
    return _same(a, b)


def test_samples_depend_on_the_seed_and_index_alone(tmp_path: Path) -> None:
    c1 = load_campaign(_tiny(tmp_path))
    c2 = load_campaign(_tiny(tmp_path))
    later = [c2.sample(i) for i in (7, 2, 0)]  # any order, another object
    for s in later:
        s1 = c1.sample(s.index)
        assert s1.params == s.params and s1.seed == s.seed and s1.mission == s.mission
    assert c1.sample(0).params != c1.sample(1).params
    other = load_campaign(_tiny(tmp_path, TINY.replace("seed = 4", "seed = 5"), "o.toml"))
    assert other.sample(0).params != c1.sample(0).params
    for sampling in ("sobol", "random"):
        c = load_campaign(_tiny(tmp_path, TINY.replace('"sobol"', f'"{sampling}"'), "s.toml"))
        pts = [c.unit_sample(i) for i in range(32)]
        assert all(((p >= 0) & (p < 1)).all() for p in pts)
        for s in (c.sample(i) for i in range(32)):
            assert 0.9 * 13.5 <= s.mission["aircraft"]["mass_kg"] <= 1.1 * 13.5
            assert 1.0 <= s.params["wind_0_amplitude_mps"] <= 3.0
            assert s.params["eff"] in (0.7, 0.9)
            assert s.mission["mission"]["seed"] == s.seed


def test_sobol_points_are_the_scrambled_sobol_sequence(tmp_path: Path) -> None:
    """Point i computed alone equals row i of the sequence drawn in one go (the design's
    balance: 16 points put exactly 8 in each half of every coordinate)."""
    import numpy as np

    c = load_campaign(_tiny(tmp_path))
    alone = np.array([c.unit_sample(i) for i in range(16)])
    from scipy.stats import qmc

    whole = qmc.Sobol(3, scramble=True, seed=np.random.default_rng([4, 0])).random(16)
    assert np.array_equal(alone, whole)
    assert ((alone < 0.5).sum(axis=0) == 8).all()


def test_distributions(tmp_path: Path) -> None:
    c = load_campaign(_tiny(tmp_path))
    mass, wind, eff = c.dispersions
    assert mass.draw(0.0) == 0.9 and mass.draw(1.0) == pytest.approx(1.1)
    assert wind.draw(0.5) == pytest.approx(2.0)  # the median of a symmetric truncation
    assert wind.draw(1e-15) == pytest.approx(1.0, abs=1e-6)
    assert wind.draw(1.0 - 1e-15) == pytest.approx(3.0, abs=1e-6)
    from scipy.stats import truncnorm

    for u in (0.1, 0.3, 0.77):  # against scipy's truncated normal
        assert wind.draw(u) == pytest.approx(truncnorm.ppf(u, -2, 2, loc=2.0, scale=0.5))
    counts = [sum(eff.draw((k + 0.5) / 100) == v for k in range(100)) for v in (0.7, 0.9)]
    assert counts == [50, 50]


def test_wilson_interval() -> None:
    # the interval is where |p̂ − p| = z·sqrt(p(1 − p)/n): solved here by bisection
    def root(k: int, n: int, lo: float, hi: float) -> float:
        f = lambda p: abs(k / n - p) - 1.959963984540054 * math.sqrt(p * (1 - p) / n)  # noqa: E731
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if (f(lo) > 0) == (f(mid) > 0):
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    for k, n in ((6, 8), (1, 10), (199, 200), (50, 100)):
        lo, hi = wilson(k, n)
        assert lo == pytest.approx(root(k, n, 1e-12, k / n), abs=1e-9)
        assert hi == pytest.approx(root(k, n, k / n, 1 - 1e-12), abs=1e-9)
    assert wilson(0, 10)[1] == pytest.approx(0.2775, abs=1e-4)  # the textbook 0/10
    assert wilson(200, 200)[0] == pytest.approx(0.98116, abs=1e-4)


def test_median_interval_is_the_order_statistics_and_covers_95_percent() -> None:
    """The textbook ranks (n = 100: the 40th and 61st values), and a coverage check by
    simulation on a skewed distribution whose median is known (exponential: ln 2)."""
    x = np.arange(1.0, 101.0)
    assert median_ci(x[::-1]) == (40.0, 61.0)
    assert median_ci([3.0, 1.0, 2.0]) == (1.0, 3.0)  # too few for a rank: the whole range
    assert median_ci([]) is None
    rng = np.random.default_rng(5)
    hits = 0
    for _ in range(2000):
        ci = median_ci(rng.exponential(1.0, 60))
        assert ci is not None
        lo, hi = ci
        hits += lo <= math.log(2.0) <= hi
    assert 0.95 <= hits / 2000 <= 0.985  # exact binomial intervals are conservative


# -- running ---------------------------------------------------------------------------------

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_workers(address: str, n: int) -> None:
    from distributed import Client

    t0 = time.monotonic()
    with Client(address, timeout=WAIT_S) as client:
        while len(client.scheduler_info()["workers"]) < n:
            if time.monotonic() - t0 > WAIT_S:
                raise TimeoutError(f"{n} Dask workers did not join {address}")
            time.sleep(0.2)


def _worker(address: str, log: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [str(BIN / "dask"), "worker", address, "--nthreads", "1", "--no-nanny",
         "--no-dashboard", "--host", "127.0.0.1"],
        stdout=log.open("ab"), stderr=subprocess.STDOUT, cwd=REPO)


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=20)


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A Dask scheduler and two worker processes started from the command line on
    127.0.0.1 (stopped in teardown)."""
    log = tmp_path_factory.mktemp("dask") / "dask.log"
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen(
        [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
         "--no-dashboard"], stdout=log.open("ab"), stderr=subprocess.STDOUT, cwd=REPO)]
    try:
        procs += [_worker(address, log), _worker(address, log)]
        _wait_workers(address, 2)
        yield address
    finally:
        _stop(procs)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Campaign, Path]:
    """The tiny campaign flown on one local worker: the rows every other way must give."""
    d = tmp_path_factory.mktemp("ref")
    camp = load_campaign(_tiny(d))
    out = d / "out"
    res = run_campaign(camp, out, workers=1)
    assert res.flown == 6 and not res.failed
    write_report(camp, out, res.rows)
    return camp, out


def test_campaign_rows_and_report(reference: tuple[Campaign, Path]) -> None:
    camp, out = reference
    rows = _rows(out)
    assert [(r["sample"], r["controller"]) for r in rows] == [
        (i, c) for i in range(3) for c in ("ccntsm-hsmo", "tecs")]
    for r in rows:
        assert r["outcome"] in ("completed", "diverged")
        assert r["seed"] == camp.sample(r["sample"]).seed
        assert r["p_eff"] == camp.sample(r["sample"]).params["eff"]
        if r["outcome"] == "completed":
            assert r["sim_time_s"] == pytest.approx(2.5) and math.isnan(r["divergence_time_s"])
            assert r["e_h_max_m"] >= r["e_h_rms_m"] > 0 and r["elevator_tv_rad"] > 0
            assert math.isfinite(r["settle_h_fault0_s"]) or r["settle_h_fault0_s"] == math.inf
    summary = json.loads((out / "summary.json").read_text())
    for c in camp.controllers:
        s = summary["controllers"][c]
        assert s["runs"] == 3 and s["completed"] + s["diverged"] == 3
        assert s["success_ci95"] == pytest.approx(list(wilson(s["completed"], 3)))
    assert {w["controller"] for w in summary["worst"]} == set(camp.controllers)
    report = (out / "report.md").read_text()
    assert "Wilson" in report and "flywing fly" in report
    for f in ("fig_cdf.png", "fig_outcome_vs_params.png", "fig_top2.png"):
        assert (out / f).stat().st_size > 1000


def test_replay_worst_records_every_worst_run_as_recorded(
        reference: tuple[Campaign, Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    camp, out = reference
    summary = json.loads((out / "summary.json").read_text())
    rrd = tmp_path / "worst.rrd"
    assert main(["campaign", str(camp.path), "--out", str(out), "--replay-worst",
                 "--rrd", str(rrd)]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = [f"{w['controller']} s{w['sample']:05d}" for w in summary["worst"]]
    assert len(lines) == len(names) >= 2
    for name, line in zip(names, lines, strict=True):
        assert line.startswith(name) and line.endswith("as recorded"), line
    from rerun.chunk import RrdReader

    roots = {c.entity_path.split("/")[1] for c in RrdReader(rrd).stream()
             if c.entity_path.count("/") >= 2}
    assert {n.replace(" ", "_") for n in names} <= roots


def test_replay_worst_serves_browsers(reference: tuple[Campaign, Path],
                                     capsys: pytest.CaptureFixture[str]) -> None:
    camp, out = reference
    assert main(["campaign", str(camp.path), "--out", str(out), "--replay-worst",
                 "--rerun-web", "127.0.0.1:0", "--rerun-web-linger", "0"]) == 0
    cap = capsys.readouterr()
    assert "watch in a browser: http://127.0.0.1:" in cap.err
    assert cap.out.count("as recorded") == len(camp.controllers)


def test_replay_worst_reports_a_run_that_does_not_reproduce(
        reference: tuple[Campaign, Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    camp, out = reference
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    w = json.loads((copy / "summary.json").read_text())["worst"][0]
    row = next(r for r in _rows(copy)
               if (r["sample"], r["controller"]) == (w["sample"], w["controller"]))
    row["e_h_max_m"] += 1e-9  # the journal's line wins over runs.parquet
    with (copy / "runs.jsonl").open("a", encoding="utf-8") as f:
        f.write(json.dumps(row) + "\n")
    assert main(["campaign", str(camp.path), "--out", str(copy), "--replay-worst"]) == 1
    cap = capsys.readouterr()
    assert "DIFFERS from the record in ['e_h_max_m']" in cap.out
    assert "1 replays differ" in cap.err


@pytest.mark.parametrize("extra, message", [
    (["--rrd", "x.rrd"], "need --replay-worst"),
    (["--replay-worst", "--workers", "2"], "takes --out"),
    (["--replay-worst", "--out", "NOPE"], "holds no finished campaign"),
])
def test_replay_worst_usage_errors(reference: tuple[Campaign, Path], tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str], extra: list[str],
                                   message: str) -> None:
    camp, out = reference
    args = [str(tmp_path / "nope") if a == "NOPE" else a for a in extra]
    if "--out" not in args and "--rrd" not in args:
        args += ["--out", str(out)]
    assert main(["campaign", str(camp.path), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_replay_worst_refuses_another_campaigns_folder(
        reference: tuple[Campaign, Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    _, out = reference
    other = _tiny(tmp_path, TINY.replace("seed = 4", "seed = 9"), "other.toml")
    assert main(["campaign", str(other), "--out", str(out), "--replay-worst"]) == 2
    assert "holds another campaign" in capsys.readouterr().err


def test_a_new_report_removes_the_worst_run_files_of_an_earlier_one(
        reference: tuple[Campaign, Path], tmp_path: Path) -> None:
    camp, out = reference
    rows = _rows(out)
    first, second = rows[0], next(r for r in rows if r["sample"] != rows[0]["sample"])
    mine = tmp_path / "worst" / "notes.toml"  # not a worst-run file: left alone
    mine.parent.mkdir()
    mine.write_text("# the user's\n")
    write_worst_missions(camp, tmp_path, [first])
    write_worst_missions(camp, tmp_path, [second])
    names = sorted(p.name for p in (tmp_path / "worst").iterdir())
    assert names == sorted([f"{camp.name}-s{int(second['sample']):05d}.toml", "notes.toml"])


def test_worst_run_command_reflies_it_exactly(reference: tuple[Campaign, Path],
                                              tmp_path: Path) -> None:
    _, out = reference
    summary = json.loads((out / "summary.json").read_text())
    rows = {(r["sample"], r["controller"]): r for r in _rows(out)}
    for w in summary["worst"]:
        args = [*w["command"].split()[1:], "--out", str(tmp_path / w["controller"]),
                "--no-plots"]
        assert main(args) == 0
        flown = json.loads((tmp_path / w["controller"] / "summary.json").read_text())
        s = flown["controllers"][w["controller"]]
        r = rows[(w["sample"], w["controller"])]
        for k in ("e_h_rms_m", "e_h_max_m", "e_v_rms_mps", "e_v_max_mps", "saturated_s"):
            assert s[k] == r[k], k  # exactly: the same mission, the same flight
        assert s["outcome"] == r["outcome"]


def test_two_workers_and_a_scheduler_give_the_same_rows_and_figures(
        reference: tuple[Campaign, Path], scheduler: str, tmp_path: Path) -> None:
    camp, out1 = reference
    for label, kw in (("w2", {"workers": 2}), ("sched", {"scheduler": scheduler})):
        out = tmp_path / label
        res = run_campaign(camp, out, **kw)
        assert res.flown == 6 and not res.failed
        _assert_same_rows(_rows(out), _rows(out1))
        write_report(camp, out, res.rows)
        for f in ("fig_cdf.png", "fig_outcome_vs_params.png", "fig_top2.png", "summary.json",
                  "report.md"):
            a = (out / f).read_bytes()
            b = (out1 / f).read_bytes()
            if f == "report.md":  # the commands name their own folder
                a, b = a.replace(str(out).encode(), b""), b.replace(str(out1).encode(), b"")
            if f == "summary.json":
                a = json.dumps({k: v for k, v in json.loads(a).items() if k != "worst"}).encode()
                b = json.dumps({k: v for k, v in json.loads(b).items() if k != "worst"}).encode()
            assert a == b, f"{label}: {f} differs"


def test_resume_flies_only_what_is_missing(reference: tuple[Campaign, Path],
                                           tmp_path: Path) -> None:
    camp, out1 = reference
    out = tmp_path / "r"
    first = run_campaign(camp, out, runs=2, workers=1)
    assert first.flown == 4
    # a crash: runs.parquet gone, the journal's last line cut short, one line lost
    (out / "runs.parquet").unlink()
    lines = (out / "runs.jsonl").read_text().splitlines()
    (out / "runs.jsonl").write_text("\n".join(lines[:2]) + "\n" + lines[2][:40])
    assert len(read_rows(out)) == 2
    with pytest.raises(CampaignError, match="--resume"):
        run_campaign(camp, out, runs=3, workers=1)
    again = run_campaign(camp, out, runs=3, workers=1, resume=True)
    assert (again.reused, again.flown) == (2, 4)
    _assert_same_rows(_rows(out), _rows(out1))
    done = run_campaign(camp, out, runs=3, workers=1, resume=True)
    assert (done.reused, done.flown) == (6, 0)
    other = load_campaign(_tiny(tmp_path, TINY.replace("seed = 4", "seed = 6"), "o.toml"))
    with pytest.raises(CampaignError, match="another campaign"):
        run_campaign(other, out, resume=True, workers=1)


def test_rows_only_when_asked(reference: tuple[Campaign, Path], tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    camp, out1 = reference
    assert not (out1 / "rows").exists()  # by default: online metrics only
    out = tmp_path / "rows"
    res = run_campaign(camp, out, runs=1, workers=1, rows_hz=50.0)
    assert res.flown == 2
    _assert_same_rows(_rows(out), _rows(out1)[:2])  # logging does not change the flight
    for c in camp.controllers:
        t = pq.read_table(out / "rows" / f"s00000-{c}.parquet")
        if _rows(out)[camp.controllers.index(c)]["outcome"] == "completed":
            assert t.num_rows == 2.5 * 50 + 1
            assert t.column("t_s").to_pylist()[-1] == pytest.approx(2.5)


def test_a_killed_worker_loses_no_finished_result(reference: tuple[Campaign, Path],
                                                  scheduler: str, tmp_path: Path) -> None:
    camp, out1 = reference
    victim = _worker(scheduler, tmp_path / "victim.log")
    try:
        _wait_workers(scheduler, 3)
        out = tmp_path / "k"
        cmd = [str(BIN / "flywing"), "campaign", str(camp.path), "--scheduler", scheduler,
               "--out", str(out), "--no-plots"]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                cwd=tmp_path)
        try:
            t0 = time.monotonic()
            journal = out / "runs.jsonl"
            while not (journal.is_file() and journal.read_text().count("\n") >= 1):
                assert proc.poll() is None, proc.stdout.read() if proc.stdout else ""
                assert time.monotonic() - t0 < WAIT_S
                time.sleep(0.05)
            os.kill(victim.pid, signal.SIGKILL)  # mid-campaign: 5 runs to go
            output, _ = proc.communicate(timeout=WAIT_S)
        finally:
            with contextlib.suppress(ProcessLookupError):
                proc.kill()
        assert proc.returncode == 0, output.decode()
        assert victim.wait(timeout=20) == -signal.SIGKILL
        _assert_same_rows(_rows(out), _rows(out1))
    finally:
        _stop([victim])


# -- bad input -------------------------------------------------------------------------------

BAD = [
    ("[campaign]\nname='x'\n", "campaign.mission"),
    (TINY + "\n[extra]\n", "unknown key"),
    (TINY.replace("worst = 1", "worst = 1\nspeed = 3"), "unknown key"),
    (TINY.replace(str(PAPER), "/nonexistent.toml"), "no such mission"),
    (TINY.replace('sampling = "sobol"', 'sampling = "grid"'), "campaign.sampling"),
    (TINY.replace('"tecs"]', '"nope"]'), "campaign.controllers"),
    (TINY.replace("runs = 3", "runs = 0"), "campaign.runs"),
    (TINY.replace("low = 0.9\nhigh = 1.1", "low = 1.1\nhigh = 0.9"), "low < high"),
    (TINY.replace('key = "aircraft.mass_kg"', 'key = "aircraft.massa"'), "massa"),
    (TINY.replace('key = "fault[0].effectiveness"', 'key = "fault[3].effectiveness"'),
     "no [3]"),
    (TINY.replace("values = [0.7, 0.9]", "values = [0.7, 1.9]"), "effectiveness"),
    (TINY.replace("high = 3.0", "high = 29.0"), "wind"),
    (TINY.replace('key = "aircraft.mass_kg"', 'key = "wind[0].phase_rad"'), "relative"),
    (TINY.replace('dist = "normal"', 'dist = "beta"'), "dist"),
    (TINY.replace("std = 0.5", "std = -1.0"), "std"),
    (TINY.replace('dist = "choice"', 'dist = "uniform"'), "values"),
    (TINY.replace('key = "aircraft.mass_kg"', 'key = "mission.seed"'), "set by the campaign"),
    ("not toml [", "not valid TOML"),
]


@pytest.mark.parametrize(("text", "needle"), BAD)
def test_bad_campaign_files_are_one_line_usage_errors(
        text: str, needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _tiny(tmp_path, text, "bad.toml")
    assert main(["campaign", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("flywing: ") and "\n" not in err and "Traceback" not in err, err
    assert needle in err, err
    assert not (tmp_path / "o").exists()  # refused before anything ran


@pytest.mark.parametrize(("args", "needle"), [
    (["--workers", "0"], "--workers"),
    (["--runs", "0"], "--runs"),
    (["--seed", "-1"], "--seed"),
    (["--resume"], "--resume needs --out"),
    (["--rows", "0"], "--rows"),
    (["--scheduler", "tcp://127.0.0.1:9", "--out", "OUT"], "cannot connect"),
    (["--scheduler", "no such address", "--out", "OUT"], "cannot connect"),
])
def test_bad_arguments_are_usage_errors(args: list[str], needle: str, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    path = _tiny(tmp_path)
    args = [str(tmp_path / "out") if a == "OUT" else a for a in args]
    assert main(["campaign", str(path), *args]) == 2
    err = capsys.readouterr().err.strip()
    errors = [line for line in err.splitlines() if line.startswith("flywing: ")]
    assert len(errors) == 1 and needle in errors[0] and "Traceback" not in err, err


def test_existing_results_need_resume(reference: tuple[Campaign, Path], tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    camp, out1 = reference
    out = tmp_path / "copy"
    shutil.copytree(out1, out)
    assert main(["campaign", str(camp.path), "--out", str(out)]) == 2
    assert "--resume" in capsys.readouterr().err


def test_smoke_campaign_file_is_valid_and_its_samples_fly() -> None:
    for name in ("smoke", "paper_robustness", "gains"):
        camp = load_campaign(REPO / "missions" / "campaigns" / f"{name}.toml")
        camp.check_samples(min(camp.runs, 16))
    smoke = load_campaign(REPO / "missions" / "campaigns" / "smoke.toml")
    assert smoke.runs == 8


def test_smoke_campaign_runs(tmp_path: Path) -> None:
    out = tmp_path / "smoke"
    assert main(["campaign", str(REPO / "missions" / "campaigns" / "smoke.toml"), "--out",
                 str(out), "--workers", "2"]) == 0
    rows = _rows(out)
    assert len(rows) == 16 and {r["controller"] for r in rows} == {"ccntsm-hsmo", "tecs"}
    assert json.loads((out / "timing.json").read_text())["flown"] == 16
