"""The lockstep runner and ``flywing fly``: reproducibility, divergence handling, outputs, CLI.

Short missions written to ``tmp_path`` keep this file quick; the one long-ish
flight is the paper scenario cut to 17 s, flown paper-exact, which diverges
after the 15 s throttle fault (docs/model.md#throttle-fault-hazard).
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from autopilot import controllers
from autopilot.app.cli import main
from autopilot.core.messages import Measurement
from autopilot.mission.mission import CONFIGS, load_mission, parse_mission
from autopilot.output.report import write_run
from autopilot.output.runner import fly
from autopilot.world.envelope import Envelope

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "missions"

#: The columns issue 4 asks timeseries.csv for (at least), written out independently.
ISSUE_COLUMNS = (
    "t_s", "h_m", "h_ref_m", "v_mps", "v_ref_mps", "gamma_rad", "alpha_rad", "q_radps",
    "theta_rad", "phi_rad", "throttle_pos", "throttle_rate_ps", "elevator_cmd_rad",
    "throttle_cmd", "elevator_eff", "throttle_eff", "wind_along_mps", "e_h_m", "e_v_mps",
    "e_h_dot_hat", "e_h_ddot_hat", "e_h_dddot_hat", "d_h_hat", "e_v_dot_hat", "e_v_ddot_hat",
    "d_v_hat", "s_h", "s_v",
)
#: Per-controller summary keys issue 4 asks for (at least).
ISSUE_SUMMARY_KEYS = (
    "e_h_rms_m", "e_h_max_m", "e_v_rms_mps", "e_v_max_mps", "events", "saturated_s",
    "sim_time_s", "wall_time_s", "x_realtime", "dt_s", "expect", "mission", "code_version",
)

SHORT = """\
[mission]
name = "short"
duration_s = {duration}
dt_s = 0.001
drag = "book"
{config}controllers = ["ccntsm-hsmo"]
seed = 5

[initial]
h_m = 100.0
v_mps = 25.0
gamma_deg = 0.0
alpha_deg = 5.36
throttle_pos = 0.334

[reference]
kind = "schedule"
altitude = {{ kind = "steps", points = [[0.0, 100.0], [0.2, 105.0]] }}
airspeed = {{ kind = "steps", points = [[0.0, 25.0]] }}

[[wind]]
kind = "turbulence"
severity = 3
wind_at_6m_mps = 5.0

[[fault]]
surface = "throttle"
at_s = 0.5
effectiveness = 0.7

[noise]
kind = "uniform"
h_m = 0.05
v_mps = 0.05

[expect]
completes = true
"""


def _short(tmp_path: Path, duration: float = 1.0, config: str | None = None,
           name: str = "short.toml") -> Path:
    cfg = f'config = "{config}"\n' if config else ""
    p = tmp_path / name
    p.write_text(SHORT.format(duration=duration, config=cfg), encoding="utf-8")
    return p


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _fly_cli(*args: str) -> int:
    return main(["fly", *args])


# --------------------------------------------------------------------------- reproducibility


def test_same_mission_and_seed_give_byte_identical_csv(tmp_path: Path) -> None:
    m = load_mission(_short(tmp_path))
    a, b = tmp_path / "a", tmp_path / "b"
    write_run(a, m, [fly(m, "ccntsm-hsmo")], plots=False)
    write_run(b, m, [fly(m, "ccntsm-hsmo")], plots=False)
    csv_a = (a / "ccntsm-hsmo" / "timeseries.csv").read_bytes()
    assert csv_a == (b / "ccntsm-hsmo" / "timeseries.csv").read_bytes()

    # the same again in a fresh process, through the command line
    c = tmp_path / "c"
    proc = subprocess.run(
        [sys.executable, "-m", "autopilot.app.cli", "fly", str(m.path), "--out", str(c),
         "--no-plots", "--every-tick"], cwd=REPO, capture_output=True, text=True, timeout=120,
        check=False)
    assert proc.returncode == 0, proc.stderr
    assert (c / "ccntsm-hsmo" / "timeseries.csv").read_bytes() == csv_a

    # and the seed is live: another seed draws other noise
    d = tmp_path / "d"
    write_run(d, m, [fly(m, "ccntsm-hsmo", seed=6)], plots=False)
    assert (d / "ccntsm-hsmo" / "timeseries.csv").read_bytes() != csv_a


# --------------------------------------------------------------------------- divergence


def _paper_exact_17s(tmp_path: Path) -> Path:
    text = (MISSIONS / "paper.toml").read_text(encoding="utf-8")
    subs = {"duration_s = 65.0": "duration_s = 17.0",
            'config = "default"': 'config = "paper-exact"',
            'controllers = "all"': 'controllers = ["ccntsm-hsmo"]'}
    for old, new in subs.items():
        assert text.count(old) == 1, f"paper.toml changed: {old!r} not found once"
        text = text.replace(old, new)
    p = tmp_path / "paper_exact_17s.toml"
    p.write_text(text, encoding="utf-8")
    return p


def _measurement(row: dict[str, str]) -> Measurement:
    f = {k: float(v) for k, v in row.items()}
    return Measurement(
        t_s=f["t_s"], h_m=f["h_m"], v_mps=f["v_mps"], gamma_rad=f["gamma_rad"],
        alpha_rad=f["alpha_rad"], q_radps=f["q_radps"], throttle_pos=f["throttle_pos"],
        throttle_rate_ps=f["throttle_rate_ps"], theta_rad=f["theta_rad"], phi_rad=f["phi_rad"],
    )


def test_diverging_run_stops_cleanly_and_is_reported(tmp_path: Path) -> None:
    path = _paper_exact_17s(tmp_path)
    out = tmp_path / "out"
    assert _fly_cli(str(path), "--out", str(out), "--every-tick") == 0

    run = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    s = run["controllers"]["ccntsm-hsmo"]
    assert s == json.loads((out / "ccntsm-hsmo" / "summary.json").read_text(encoding="utf-8"))
    assert s["config"] == "paper-exact"
    assert s["diverged"] is True
    t_div = s["divergence_time_s"]
    assert 15.0 < t_div < 17.0, "paper-exact should fail after the 15 s throttle fault"
    assert s["divergence_cause"]
    assert s["sim_time_s"] == pytest.approx(t_div)
    assert s["expect"]["completes"]["passed"] is False
    md = (out / "comparison.md").read_text(encoding="utf-8")
    assert f"diverged at {t_div:.3f} s" in md and s["divergence_cause"] in md

    # every file is written, the CSV holds no NaN/inf and ends at the divergence tick
    for f in ("fig2_tracking_errors.png", "fig3_4_controls.png",
              "fig5_altitude_estimates.png", "fig6_airspeed_estimates.png"):
        assert (out / f).stat().st_size > 1000
    text = (out / "ccntsm-hsmo" / "timeseries.csv").read_text(encoding="utf-8")
    assert "nan" not in text.lower() and "inf" not in text.lower()
    rows = _rows(out / "ccntsm-hsmo" / "timeseries.csv")
    assert all(math.isfinite(float(v)) for r in rows for v in r.values())
    assert float(rows[-1]["t_s"]) == pytest.approx(t_div)
    assert len(rows) == round(t_div / 0.001) + 1

    # the flight stopped at the first tick outside the envelope, not before, not after
    env = Envelope()
    assert env.violation(_measurement(rows[-1]), 0.0) is not None
    inside = [env.violation(_measurement(r), 0.0) is None for r in rows[:-1]]
    assert all(inside), f"left the envelope first at t = {rows[inside.index(False)]['t_s']} s"


# --------------------------------------------------------------------------- configurations


@pytest.mark.parametrize("path", sorted(MISSIONS.glob("*.toml")), ids=lambda p: p.stem)
def test_both_configurations_fly_on_any_mission(path: Path) -> None:
    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    raw["mission"]["duration_s"] = 0.3
    raw["mission"]["score_from_s"] = 0.0  # (a shortened flight scores from its start)
    m = parse_mission(raw, path)
    for cfg in CONFIGS:
        r = fly(m, m.controllers[0], config=cfg)
        assert r.config == cfg
        assert r.sim_time_s == pytest.approx(0.3)


def _config_of(out: Path) -> str:
    run = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    return str(run["controllers"]["ccntsm-hsmo"]["config"])


def test_mission_key_and_command_line_switch_select_the_configuration(tmp_path: Path) -> None:
    unspecified = _short(tmp_path, 0.5, None, "unspecified.toml")
    exact = _short(tmp_path, 0.5, "paper-exact", "exact.toml")
    cases = [(unspecified, [], "default"), (unspecified, ["--config", "paper-exact"],
                                                          "paper-exact"),
             (exact, [], "paper-exact"), (exact, ["--config", "default"], "default")]
    csvs = {}
    for i, (mission, extra, want) in enumerate(cases):
        out = tmp_path / f"out{i}"
        assert _fly_cli(str(mission), "--out", str(out), "--no-plots", *extra) == 0
        assert _config_of(out) == want, f"{mission.name} {extra}"
        csvs[i] = (out / "ccntsm-hsmo" / "timeseries.csv").read_bytes()
    # the switch changes the flight, and mission key and switch mean the same thing
    assert csvs[0] != csvs[1]
    assert csvs[1] == csvs[2] and csvs[0] == csvs[3]


# --------------------------------------------------------------------------- outputs


def test_controller_all_writes_every_file(tmp_path: Path) -> None:
    out = tmp_path / "all"
    assert _fly_cli(str(_short(tmp_path, 0.6)), "--controller", "all", "--out", str(out)) == 0
    run = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert set(run["controllers"]) == set(controllers.names())
    md = (out / "comparison.md").read_text(encoding="utf-8")
    for c in controllers.names():
        assert (out / c / "timeseries.csv").stat().st_size > 0
        s = json.loads((out / c / "summary.json").read_text(encoding="utf-8"))
        assert s == run["controllers"][c]
        missing = [k for k in ISSUE_SUMMARY_KEYS if k not in s]
        assert not missing, f"{c}: summary lacks {missing}"
        assert s["controller"] == c and s["dt_s"] == 0.001
        assert s["sim_time_s"] == pytest.approx(0.6)
        ev = s["events"]
        assert [e["t_s"] for e in ev] == [0.5]
        assert {"settling_h_s", "settling_v_s", "e_h_max_m", "e_v_max_mps"} <= set(ev[0])
        assert all("passed" in v for v in s["expect"].values())
        assert sum(line.startswith(f"| {c} |") for line in md.splitlines()) == 2
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == ["fig2_tracking_errors.png", "fig3_4_controls.png",
                    "fig5_altitude_estimates.png", "fig6_airspeed_estimates.png"]
    for p in out.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_csv_has_the_issue_columns_in_si(tmp_path: Path) -> None:
    out = tmp_path / "o"
    assert _fly_cli(str(_short(tmp_path, 0.6)), "--out", str(out), "--no-plots") == 0
    rows = _rows(out / "ccntsm-hsmo" / "timeseries.csv")
    missing = [c for c in ISSUE_COLUMNS if c not in rows[0]]
    assert not missing, f"timeseries.csv lacks {missing}"
    first, last = rows[0], rows[-1]
    assert float(first["t_s"]) == 0.0 and float(last["t_s"]) == pytest.approx(0.6)
    # SI units and radians: the initial state as the mission gives it
    assert float(first["h_m"]) == pytest.approx(100.0, abs=1e-6)
    assert float(first["v_mps"]) == pytest.approx(25.0, abs=1e-6)
    assert float(first["alpha_rad"]) == pytest.approx(math.radians(5.36), abs=1e-6)
    # the logged errors are the logged differences, and the fault shows from 0.5 s
    for r in rows[::5]:
        assert float(r["e_h_m"]) == pytest.approx(float(r["h_m"]) - float(r["h_ref_m"]),
                                                  abs=1e-6)
    at_04 = next(r for r in rows if float(r["t_s"]) == pytest.approx(0.4))
    assert float(at_04["throttle_eff"]) == 1.0 and float(last["throttle_eff"]) == 0.7


def test_log_rate_decimates_without_changing_the_flight(tmp_path: Path) -> None:
    m = _short(tmp_path, 1.0)
    full, dec = tmp_path / "full", tmp_path / "dec"
    default = tmp_path / "default"
    assert _fly_cli(str(m), "--out", str(full), "--no-plots", "--every-tick") == 0
    assert _fly_cli(str(m), "--out", str(dec), "--no-plots", "--log-rate", "50") == 0
    assert _fly_cli(str(m), "--out", str(default), "--no-plots") == 0
    rows_full = _rows(full / "ccntsm-hsmo" / "timeseries.csv")
    rows_dec = _rows(dec / "ccntsm-hsmo" / "timeseries.csv")
    rows_default = _rows(default / "ccntsm-hsmo" / "timeseries.csv")
    assert len(rows_full) == 1001 and len(rows_dec) == 51
    assert [float(r["t_s"]) for r in rows_dec] == pytest.approx([0.02 * i for i in range(51)])
    assert rows_dec == rows_full[::20]
    # the command line's default: 100 rows a simulated second, every 10th tick
    assert rows_default == rows_full[::10] and len(rows_default) == 101


@pytest.mark.parametrize("rate", ["0", "-5", "nan", "inf"])
def test_bad_log_rate_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                 rate: str) -> None:
    out = tmp_path / "o"
    assert _fly_cli(str(_short(tmp_path)), "--out", str(out), f"--log-rate={rate}") == 2
    assert "--log-rate" in capsys.readouterr().err
    assert not out.exists()


def test_non_numeric_log_rate_is_refused(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        _fly_cli(str(_short(tmp_path)), "--log-rate", "fast")
    assert exc.value.code == 2
    assert "--log-rate" in capsys.readouterr().err


def test_bad_mission_path_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "no_such_mission.toml"
    out = tmp_path / "o"
    assert _fly_cli(str(missing), "--out", str(out)) == 2
    err = capsys.readouterr().err
    assert str(missing) in err and "no such mission file" in err
    assert not out.exists()


def test_a_paced_flight_writes_its_rows_while_it_flies(tmp_path: Path) -> None:
    """``tail -f`` on a paced flight's CSV shows rows as it flies: at a tick 1.2 s of simulated
    time in, a flight paced at real time has been flying at least 1.2 s of wall time (pacing
    never runs ahead), more than the loop's flush interval, so its file holds rows by then."""
    from autopilot.flight.loop import FLUSH_WALL_S

    path = tmp_path / "short.toml"
    path.write_text(SHORT.format(duration=1.5, config=""))
    csv_path = tmp_path / "timeseries.csv"
    seen: list[int] = []

    class Peek:
        """Reads the CSV once, at the tick 1.2 s in."""

        def next_tick(self, fl: object) -> int:
            return 1200

        def __call__(self, fl: object) -> None:
            if not seen and fl.sim.k >= 1200:  # type: ignore[attr-defined]
                text = csv_path.read_text() if csv_path.exists() else ""
                seen.append(len(text.splitlines()) - 1)  # data rows, the header apart

    assert FLUSH_WALL_S < 1.2
    r = fly(load_mission(path), "ccntsm-hsmo", log_rate_hz=50, speed=1.0, csv_path=csv_path,
            keep_rows=False, on_tick=Peek())
    assert r.outcome.status.value == "completed"
    assert seen and seen[0] >= 10, seen  # rows of at least the first 0.2 s were on disk


def test_a_killed_paced_flight_leaves_readable_rows_and_no_summary(tmp_path: Path) -> None:
    """SIGKILL mid-flight (nothing of the process runs after it): the CSV holds a header and
    whole rows up to at least the last row seen on disk before the kill (a paced flight
    flushes every FLUSH_WALL_S of wall time), and no summary.json claims a finished flight.
    Waits on the rows themselves, never on how fast this machine flies."""
    import os
    import signal
    import time

    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "autopilot.app.cli", "fly", str(REPO / "missions/paper.toml"),
         "--controller", "ccntsm-hsmo", "--realtime", "--out", str(out)],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"))
    csv_path = out / "ccntsm-hsmo" / "timeseries.csv"
    t_seen = -1.0
    try:
        deadline = time.monotonic() + 300.0  # generous: a slow machine starts slowly
        while time.monotonic() < deadline and proc.poll() is None:
            lines = csv_path.read_text().splitlines() if csv_path.exists() else []
            whole = lines[1:-1]  # the last line may still be being written
            if whole:
                t_seen = float(whole[-1].split(",")[0])
                if t_seen >= 1.5:
                    break
            time.sleep(0.2)
        assert t_seen >= 1.5, f"no rows past 1.5 s appeared; stderr: {proc.stderr}"
        time.sleep(1.0)  # fly on a little: the kill comes mid-block
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    text = csv_path.read_text()
    lines = text.splitlines()
    if not text.endswith("\n"):
        lines = lines[:-1]  # a line cut by the kill is not a row
    header = lines[0].split(",")
    assert header[0] == "t_s"
    rows = [[float(x) for x in ln.split(",")] for ln in lines[1:]]
    assert all(len(r) == len(header) for r in rows)
    ts = [r[0] for r in rows]
    assert ts == sorted(ts) and ts[-1] >= t_seen
    assert not (out / "ccntsm-hsmo" / "summary.json").exists()
    assert not (out / "summary.json").exists()
