"""Results of a run: timeseries.csv, summary.json, comparison.md and the paper's figures."""

from __future__ import annotations

import concurrent.futures as cf
import csv
import hashlib
import json
import math
import multiprocessing as mp
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import autopilot
from autopilot.flight.metrics import OnlineMetrics
from autopilot.flight.navmetrics import waypoints_in_order
from autopilot.mission.geometry import nav_geometry
from autopilot.mission.mission import EXPECT_KEYS, Mission
from autopilot.output.runner import FlightResult


def code_version() -> str:
    """Package version plus the git commit when run from a checkout."""
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty"], capture_output=True, text=True,
            cwd=Path(__file__).resolve().parent, timeout=5, check=False,
        )
        if out.returncode == 0 and out.stdout.strip():
            return f"{autopilot.__version__}+{out.stdout.strip()}"
    except (OSError, subprocess.SubprocessError):
        pass
    return autopilot.__version__


def write_csv(path: Path, result: FlightResult) -> None:
    """One row per logged tick, SI units and radians, fixed 9-significant-digit format."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        fh.write(result.schema.csv_header)
        for r in result.rows:
            fh.write(result.schema.csv_line(r))


def _rms(x: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def _amax(x: np.ndarray) -> float | None:
    return float(np.max(np.abs(x))) if x.size else None


def _metrics(result: FlightResult) -> OnlineMetrics:
    if result.metrics is None:
        raise ValueError(f"{result.controller}: no online metrics (FlightResult from fly())")
    return result.metrics


def summarise(mission: Mission, result: FlightResult) -> dict[str, Any]:
    """The per-controller summary (metrics over the scoring window, events, expectations).

    Every figure comes from the online metrics, i.e. from every control tick,
    whatever the logging rate.
    """
    met = _metrics(result)
    score = met.window(mission.score_from_s)
    out: dict[str, Any] = {
        "controller": result.controller,
        "config": result.config,
        "drag": mission.drag,
        "prop_area": mission.prop_area,
        "e_h_rms_m": score.e_h_rms_m,
        "e_h_max_m": score.e_h_max_m,
        "e_v_rms_mps": score.e_v_rms_mps,
        "e_v_max_mps": score.e_v_max_mps,
        "score_from_s": mission.score_from_s,
        "saturated_s": result.saturated_s,
        "longest_saturation_s": result.longest_saturation_s,
        "guard_s": result.guard_s,
        "outcome": result.status.value,
        "diverged": result.diverged,
        "divergence_time_s": result.divergence_time_s,
        "divergence_cause": result.divergence_cause,
        "sim_time_s": result.sim_time_s,
        "wall_time_s": result.wall_time_s,
        "x_realtime": result.sim_time_s / result.wall_time_s if result.wall_time_s > 0 else None,
        "dt_s": result.dt_s,
        "max_elevator_rate_radps": met.max_elevator_rate_radps,
        "max_throttle_rate_ps": met.max_throttle_rate_ps,
    }
    events = mission.events()
    per_event: list[dict[str, Any]] = []
    for i, (te, label) in enumerate(events):
        t_end = events[i + 1][0] if i + 1 < len(events) else math.inf
        if te > result.sim_time_s:
            per_event.append({"t_s": te, "event": label, "reached": False})
            continue
        w = met.window(te, t_end)
        per_event.append({
            "reached": True, "t_s": te, "event": label,
            "e_h_rms_m": w.e_h_rms_m, "e_h_max_m": w.e_h_max_m,
            "e_v_rms_mps": w.e_v_rms_mps, "e_v_max_mps": w.e_v_max_mps,
            "settling_h_s": w.settling_h_s, "settling_v_s": w.settling_v_s,
        })
    out["events"] = per_event
    out["settle_band_h_m"] = mission.settle_band_h_m
    out["settle_band_v_mps"] = mission.settle_band_v_mps
    if result.nav_score is not None and result.navigator is not None:
        out["xtrack_rms_m"] = (result.nav_score.xtrack_rms_m if result.nav_score.xtrack_n
                               else None)
        out["xtrack_max_m"] = result.nav_score.xtrack_max_m
        out["waypoints_reached"] = [
            {"seq": s, "t_s": t, "distance_m": d, "by": how}
            for s, t, d, how in result.navigator.reached_log]
    out["expect"] = check_expectations(mission, result)
    out["passed"] = all(c["passed"] for c in out["expect"].values())
    out["mission"] = str(mission.path)
    out["mission_sha256"] = hashlib.sha256(mission.path.read_bytes()).hexdigest()
    out["code_version"] = code_version()
    return out


def expectation_values(
    mission: Mission, result: FlightResult, t: np.ndarray | None = None,
    eh: np.ndarray | None = None, ev: np.ndarray | None = None,
) -> dict[str, float | None]:
    """What each numeric [expect] criterion measures: from logged arrays when given
    (an independent path, used by the tests), else from the online metrics.  None: no tick
    in the criterion's window."""
    exp = mission.expect_for(result.controller)
    after = float(exp.get("after_s", mission.score_from_s))
    if t is not None and eh is not None and ev is not None:
        sel, win = t >= after, t >= mission.score_from_s
        return {
            "e_h_max_m": _amax(eh[sel]), "e_v_max_mps": _amax(ev[sel]),
            "e_h_rms_max_m": _rms(eh[win]), "e_v_rms_max_mps": _rms(ev[win]),
            "max_saturated_s": result.longest_saturation_s,
            **nav_values(mission, result),
        }
    met = _metrics(result)
    a, w = met.window(after), met.window(mission.score_from_s)
    return {
        "e_h_max_m": a.e_h_max_m, "e_v_max_mps": a.e_v_max_mps,
        "e_h_rms_max_m": w.e_h_rms_m, "e_v_rms_max_mps": w.e_v_rms_mps,
        "max_saturated_s": result.longest_saturation_s,
        **nav_values(mission, result),
    }


def nav_values(mission: Mission, result: FlightResult) -> dict[str, float | None]:
    """The navigation criteria's measured values (none for a flight without [[nav]])."""
    if result.nav_score is None:
        return {}
    return {"xtrack_rms_max_m": result.nav_score.xtrack_rms_m}


def check_expectations(
    mission: Mission, result: FlightResult, t: np.ndarray | None = None,
    eh: np.ndarray | None = None, ev: np.ndarray | None = None,
) -> dict[str, dict[str, Any]]:
    """Pass/fail of each [expect] criterion with the measured value (see expectation_values)."""
    exp = mission.expect_for(result.controller)
    checks: dict[str, dict[str, Any]] = {}
    completes = exp.get("completes", True)
    checks["completes"] = {
        "limit": completes, "measured": not result.diverged,
        "passed": (not result.diverged) == completes,
        "doc": EXPECT_KEYS["completes"],
    }
    after = float(exp.get("after_s", mission.score_from_s))
    empty = {"e_h_max_m": after >= result.sim_time_s, "e_v_max_mps": after >= result.sim_time_s,
             "e_h_rms_max_m": mission.score_from_s >= result.sim_time_s,
             "e_v_rms_max_mps": mission.score_from_s >= result.sim_time_s}
    if "waypoints_in_order" in exp:
        nav = result.navigator
        got = nav is not None and waypoints_in_order(mission.nav, nav.reached_log)
        checks["waypoints_in_order"] = {
            "limit": exp["waypoints_in_order"], "measured": got,
            "passed": (not result.diverged) and got == exp["waypoints_in_order"],
            "doc": EXPECT_KEYS["waypoints_in_order"]}
    for key, value in expectation_values(mission, result, t, eh, ev).items():
        if key in exp:
            limit = float(exp[key])
            if value is None or empty.get(key, False):  # no tick: nothing to judge, no pass
                checks[key] = {"limit": limit, "measured": None, "passed": False,
                               "doc": EXPECT_KEYS[key], "note": "no tick in the window"}
                continue
            ok = (not result.diverged) and value <= limit
            checks[key] = {"limit": limit, "measured": value, "passed": ok,
                           "doc": EXPECT_KEYS[key]}
    return checks


def figure(x: float | None, digits: int = 4) -> str:
    """A table's figure: ``—`` where there is none (no tick in its window, or NaN)."""
    return "—" if x is None or math.isnan(x) else f"{x:.{digits}f}"


def write_comparison(path: Path, mission: Mission, summaries: Mapping[str, Mapping[str, Any]]
                     ) -> None:
    """The summaries as a markdown table (one row per controller)."""
    lines = [
        f"# {mission.name}: comparison",
        "",
        f"Mission `{mission.path.name}`, configuration "
        f"**{next(iter(summaries.values()))['config']}**, drag reading **{mission.drag}**, "
        f"scoring from {mission.score_from_s:g} s.",
        "",
        "| controller | e_h RMS (m) | e_h max (m) | e_v RMS (m/s) | e_v max (m/s) "
        "| saturated (s) | outcome | expect |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, s in summaries.items():
        outcome = (f"diverged at {s['divergence_time_s']:.3f} s: {s['divergence_cause']}"
                   if s["diverged"] else "completed")
        lines.append(
            f"| {name}{' (diverged)' if s['diverged'] else ''} | {figure(s['e_h_rms_m'])} "
            f"| {figure(s['e_h_max_m'])} | {figure(s['e_v_rms_mps'])} "
            f"| {figure(s['e_v_max_mps'])} | {s['saturated_s']:.3f} | {outcome} "
            f"| {'pass' if s['passed'] else 'FAIL'} |"
        )
    events = mission.events()
    if events:
        lines += ["", "After each event (until the next):", "",
                  "| controller | event | e_h RMS (m) | e_h max (m) | e_v RMS (m/s) "
                  "| e_v max (m/s) | settle h (s) | settle v (s) |",
                  "|---|---|---|---|---|---|---|---|"]
        for name, s in summaries.items():
            for ev in s["events"]:
                if not ev["reached"]:
                    why = "diverged before" if s["diverged"] else "after the end of the flight"
                    lines.append(f"| {name} | {ev['event']} at {ev['t_s']:g} s | not reached "
                                 f"({why}) | | | | | |")
                    continue

                def fmt(x: float | None) -> str:
                    return "never" if x is None else f"{x:.2f}"
                lines.append(
                    f"| {name}{' (diverged)' if s['diverged'] else ''} | {ev['event']} at "
                    f"{ev['t_s']:g} s | {figure(ev['e_h_rms_m'])} | {figure(ev['e_h_max_m'])} "
                    f"| {figure(ev['e_v_rms_mps'])} | {figure(ev['e_v_max_mps'])} "
                    f"| {fmt(ev['settling_h_s'])} | {fmt(ev['settling_v_s'])} |"
                )
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


FIGURES: Sequence[tuple[str, str, Sequence[tuple[str, str]]]] = (
    ("fig2_tracking_errors.png", "Fig. 2: tracking errors",
     (("e_h_m", "e_h (m)"), ("e_v_mps", "e_v (m/s)"))),
    ("fig3_4_controls.png", "Fig. 3-4: elevator, throttle command and engine throttle",
     (("elevator_cmd_rad", "δe (rad)"), ("throttle_cmd", "δt (0-1)"),
      ("throttle_pos", "δT (0-1)"))),
    ("fig5_altitude_estimates.png", "Fig. 5: altitude-channel estimates (thin) and truth "
     "(wide, pale)",
     (("e_h_dot_hat", "ė_h (m/s)"), ("e_h_ddot_hat", "ë_h (m/s²)"))),
    ("fig6_airspeed_estimates.png", "Fig. 6: airspeed-channel estimates (thin) and truth "
     "(wide, pale)",
     (("e_v_dot_hat", "ė_v (m/s²)"), ("e_v_ddot_hat", "ë_v (m/s³)"))),
)
TRUTH_OF = {"e_h_dot_hat": "e_h_dot_true", "e_h_ddot_hat": "e_h_ddot_true",
            "e_v_dot_hat": "e_v_dot_true", "e_v_ddot_hat": "e_v_ddot_true"}


#: Most points per plotted line (a figure needs no more; bounds memory for long flights).
MAX_PLOT_POINTS = 20000


def _plot_columns(r: FlightResult, wanted: Sequence[str]) -> dict[str, np.ndarray]:
    """The named columns the flight logged (a controller without observers has no
    ``*_hat``), at most MAX_PLOT_POINTS rows: from the rows the flight kept for the
    figures, else from all its rows in memory, else from the streamed CSV."""
    names = [n for n in wanted if n in r.schema]
    if r.plot_rows is not None:  # kept in memory by the flight (fly(plot_points=…))
        block = r.plot_rows
        stride = max(1, -(-len(block) // MAX_PLOT_POINTS))
        return {n: block[::stride, r.schema.index(n)] for n in names}
    if r.rows:
        stride = max(1, -(-len(r.rows) // MAX_PLOT_POINTS))
        return {n: r.column(n)[::stride] for n in names}
    if r.csv_path is None:
        raise ValueError(f"{r.controller}: neither rows nor a CSV to plot")
    with Path(r.csv_path).open(encoding="utf-8") as fh:
        n_rows = sum(1 for _ in fh) - 1
    stride = max(1, -(-n_rows // MAX_PLOT_POINTS))
    idx = [r.schema.index(n) for n in names]
    out: list[list[float]] = [[] for _ in names]
    with Path(r.csv_path).open(encoding="utf-8") as fh:
        rd = csv.reader(fh)
        next(rd)
        for k, row in enumerate(rd):
            if k % stride == 0:
                for j, i in enumerate(idx):
                    out[j].append(float(row[i]))
    return {n: np.array(v) for n, v in zip(names, out, strict=True)}


def preload_plotting() -> None:
    """Import matplotlib (Agg) and pyplot, ~1 s: a batch does it in a thread of its idle main
    process while the workers fly, so the figures do not wait for it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot


def write_plots(out_dir: Path, mission: Mission, results: Sequence[FlightResult],
                jobs: int = 1) -> list[Path]:
    """PNG plots of the paper's figures, one line per scheme.  With ``jobs`` > 1 (on Linux,
    by ``fork``: the child inherits matplotlib already imported) half of the figures are
    drawn in a child process: rendering is most of their time, and it parallelises."""
    preload_plotting()
    wanted = ["t_s", *{c for _, _, panels in FIGURES for c, _ in panels}, *TRUTH_OF.values()]
    data = {r.controller: _plot_columns(r, wanted) for r in results}
    lines = [(r.controller, r.diverged, r.divergence_time_s) for r in results]
    title = f"{mission.name}, {results[0].config}, drag {mission.drag}"
    figures = list(range(len(FIGURES)))
    events = mission.events()
    paths: list[Path]
    # (fork only on Linux: elsewhere a forked child of a process with GUI frameworks loaded
    # may not survive them)
    if jobs > 1 and len(figures) > 1 and sys.platform.startswith("linux"):
        with cf.ProcessPoolExecutor(1, mp_context=mp.get_context("fork")) as pool:
            theirs = pool.submit(_draw_figures, out_dir, events, lines, data, title,
                                 figures[1::2])
            ours = _draw_figures(out_dir, events, lines, data, title, figures[::2])
            drawn = dict(zip(figures[::2], ours, strict=True))
            drawn.update(zip(figures[1::2], theirs.result(), strict=True))
        paths = [drawn[i] for i in figures]
    else:
        paths = _draw_figures(out_dir, events, lines, data, title, figures)
    if mission.nav:
        paths.append(write_map(out_dir / "map.png", mission, results))
    return paths


def _draw_figures(out_dir: Path, events: Sequence[tuple[float, str]],
                  lines: Sequence[tuple[str, bool, float | None]],
                  data: Mapping[str, Mapping[str, np.ndarray]], title: str,
                  which: Sequence[int]) -> list[Path]:
    """FIGURES[i] for i in ``which`` as PNGs: a line per (controller, diverged, divergence
    time) of ``lines``, from its columns in ``data``; the paths written."""
    import matplotlib.pyplot as plt

    paths = []
    for fname, fig_title, panels in (FIGURES[i] for i in which):
        # legends go to the right of the axes, where they cover no data
        fig, axes = plt.subplots(len(panels), 1, figsize=(11, 2.6 * len(panels)), sharex=True)
        axes = np.atleast_1d(axes)
        for row, (ax, (col, label)) in enumerate(zip(axes, panels, strict=True)):
            for i, (controller, diverged, t_div) in enumerate(lines):
                cols = data[controller]
                if col not in cols:
                    continue
                t = cols["t_s"]
                color = f"C{i % 10}"  # one colour per controller in every panel and figure
                if col in TRUTH_OF and TRUTH_OF[col] in cols:
                    ax.plot(t, cols[TRUTH_OF[col]], lw=3.0, alpha=0.35, zorder=1, color=color,
                            label=f"{controller}: truth")
                (line,) = ax.plot(t, cols[col], lw=0.9, zorder=2, color=color,
                                  label=(f"{controller}: estimate" if col in TRUTH_OF
                                         else controller))
                if diverged and t_div is not None:
                    ax.axvline(t_div, color=line.get_color(), ls=":", lw=0.8)
                    if row == 0:
                        ax.annotate(f"{controller} diverged", (t_div, 0.02),
                                    xycoords=("data", "axes fraction"), rotation=90,
                                    fontsize=7, color=line.get_color(), ha="right",
                                    va="bottom")
            for te, text in events:
                ax.axvline(te, color="grey", lw=0.6)
                if row == 0:  # each event named once, at the top of the figure
                    ax.annotate(text, (te, 1.0), xycoords=("data", "axes fraction"),
                                xytext=(2, -2), textcoords="offset points", fontsize=7,
                                color="dimgrey", ha="left", va="top")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                      borderaxespad=0.0)
        axes[0].set_title(f"{fig_title} — {title}", fontsize=10)
        axes[-1].set_xlabel("t (s)")
        fig.align_ylabels(axes)
        fig.tight_layout()
        p = out_dir / fname
        fig.savefig(p, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(p)
    return paths


def write_map(path: Path, mission: Mission, results: Sequence[FlightResult]) -> Path:
    """A PNG map (east to the right, north up, metres from home): each controller's ground
    track, the waypoints with their acceptance circles, the loiter circles, home."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 8))
    points, circles = nav_geometry(mission)
    for n, e, rad in circles:
        ax.add_patch(plt.Circle((e, n), abs(rad), fill=False, ls="--", lw=1.0, color="tab:purple"))
    for seq, n, e, rad, kind in points:
        if kind == "waypoint":
            ax.add_patch(plt.Circle((e, n), rad, fill=False, lw=0.8, color="tab:green",
                                    alpha=0.7))
        ax.plot(e, n, "o" if kind == "waypoint" else "x", color="tab:green", ms=5)
        ax.annotate(str(seq), (e, n), xytext=(4, 4), textcoords="offset points", fontsize=8)
    for i, res in enumerate(results):
        cols = _plot_columns(res, ["x_n_m", "y_e_m"])
        ax.plot(cols["y_e_m"], cols["x_n_m"], lw=1.0, color=f"C{i % 10}",
                label=res.controller + (" (diverged)" if res.diverged else ""))
    ax.plot(0.0, 0.0, "^", color="black", ms=8, label="home")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east of home (m)")
    ax.set_ylabel("north of home (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"ground track — {mission.name} (circles: acceptance green, loiter purple)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _write_json(path: Path, obj: Any) -> None:
    """Strict JSON (a NaN would be refused, not written)."""
    path.write_text(json.dumps(obj, indent=2, allow_nan=False) + "\n", encoding="utf-8")


def write_run(out_dir: Path, mission: Mission, results: Sequence[FlightResult],
              plots: bool = True, jobs: int = 1) -> dict[str, Any]:
    """Write every file of a run (the figures on ``jobs`` processes); return the summary."""
    out_dir.mkdir(parents=True, exist_ok=True)
    summaries: dict[str, dict[str, Any]] = {}
    for r in results:
        d = out_dir / r.controller
        d.mkdir(parents=True, exist_ok=True)
        csv_path = d / "timeseries.csv"
        if r.parquet_path is None and r.ulog_path is None and (r.csv_path is None
                                       or Path(r.csv_path).resolve() != csv_path.resolve()):
            write_csv(csv_path, r)
        s = summarise(mission, r)
        _write_json(d / "summary.json", s)
        summaries[r.controller] = s
    run = {"mission": mission.name, "controllers": summaries}
    _write_json(out_dir / "summary.json", run)
    write_comparison(out_dir / "comparison.md", mission, summaries)
    if plots:
        write_plots(out_dir, mission, results, jobs=jobs)
    return run
