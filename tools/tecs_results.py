"""The paper's law against TECS: every evaluation mission flown by every registered
controller, and by TECS with ArduPilot's untuned defaults too (README, "The paper's law
against TECS").

    python tools/tecs_results.py [--out docs/results/tecs] [--missions a.toml b.toml ...]

For each mission in ``missions/`` (except TECS's own tuning mission and ``paper_exact.toml``,
which flies only the paper-exact configuration of two schemes), each controller is flown with
the mission's configuration, seed and overrides.  Measured over the whole flight, from every
tick: e_h and e_v RMS and max, the settling times after each fault (to the mission's settling
bands), the control activity — RMS of the δe and δt command rates, each rate taken over
20 ms (TECS's update period, so that a command held between updates is not counted as a
jump and a continuous law is measured the same way) — and the time at a controller limit.
Writes ``<out>/comparison.md`` (one table per mission), ``<out>/summary.json``,
``<out>/readme_table.md`` (the README's summary) and one figure per mission (e_h, e_v, δe,
δt of every controller).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from autopilot import controllers  # noqa: E402
from autopilot.mission.mission import Mission, load_mission  # noqa: E402
from autopilot.output.report import summarise  # noqa: E402
from autopilot.output.runner import FlightResult, fly  # noqa: E402

SKIP = ("paper_exact.toml",)
RATE_WINDOW_S = 0.02
#: TECS flown with ArduPilot's defaults, beside the tuned set.
ARDUPLANE = ("tecs", "paper-exact", "tecs (ArduPilot defaults)")


@dataclass
class Row:
    """One flight's figures."""

    label: str
    summary: dict[str, Any]
    de_rate_rms: float
    dt_rate_rms: float
    result: FlightResult


def activity(r: FlightResult) -> tuple[float, float]:
    """RMS of the δe (rad/s) and δt (1/s) command rates over RATE_WINDOW_S windows."""
    lag = max(1, round(RATE_WINDOW_S / r.dt_s))
    out = []
    for col in ("elevator_cmd_rad", "throttle_cmd"):
        x = r.column(col)
        if x.size <= lag:
            out.append(0.0)
            continue
        rate = (x[lag:] - x[:-lag]) / (lag * r.dt_s)
        out.append(float(np.sqrt(np.mean(rate**2))))
    return out[0], out[1]


def fly_all(mission: Mission) -> list[Row]:
    """Every registered controller, then TECS with ArduPilot's defaults."""
    runs: list[tuple[str, str | None, str]] = [(c, None, c) for c in controllers.names()]
    runs.append(ARDUPLANE)
    rows = []
    for name, config, label in runs:
        r = fly(mission, name, config=config)
        s = summarise(mission, r)
        de, dt = activity(r)
        rows.append(Row(label, s, de, dt, r))
        print(f"{mission.name:24s} {label:26s} e_h RMS {s['e_h_rms_m']:.3f} m, e_v RMS "
              f"{s['e_v_rms_mps']:.3f} m/s, {s['outcome']}", flush=True)
    return rows


def _f(x: float | None, digits: int = 3) -> str:
    if x is None:
        return "never"
    return f"{x:.{digits}g}" if abs(x) < 1000 else f"{x:.0f}"


def mission_table(mission: Mission, rows: list[Row]) -> str:
    """The markdown table of one mission."""
    faults = [(te, label) for te, label in mission.events() if "fault" in label]
    head = ("| controller | e_h RMS (m) | e_h max (m) | e_v RMS (m/s) | e_v max (m/s) | "
            + "".join(f"settle h / v after {label.split(' (')[0]} at {te:g} s (s) | "
                      for te, label in faults)
            + "RMS δė (rad/s) | RMS δṫ (1/s) | at a limit (s) | outcome |")
    lines = [head, "|---" * (head.count("|") - 1) + "|"]
    for row in rows:
        s = row.summary
        cells = [row.label, _f(s["e_h_rms_m"]), _f(s["e_h_max_m"]), _f(s["e_v_rms_mps"]),
                 _f(s["e_v_max_mps"])]
        for te, _ in faults:
            ev = next((e for e in s["events"] if e["t_s"] == te), None)
            if ev is None or not ev["reached"]:
                cells.append("not reached")
            else:
                cells.append(f"{_f(ev['settling_h_s'])} / {_f(ev['settling_v_s'])}")
        outcome = (f"diverged at {s['divergence_time_s']:.2f} s ({s['divergence_cause']})"
                   if s["diverged"] else "completed")
        cells += [_f(row.de_rate_rms), _f(row.dt_rate_rms), f"{s['saturated_s']:.2f}",
                  outcome]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def figure(path: Path, mission: Mission, rows: list[Row]) -> None:
    """e_h, e_v, δe, δt of every controller over the mission."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (("e_h_m", "e_h (m)"), ("e_v_mps", "e_v (m/s)"),
              ("elevator_cmd_rad", "δe (rad)"), ("throttle_cmd", "δt (0-1)"))
    fig, axes = plt.subplots(len(panels), 1, figsize=(11, 10), sharex=True)
    for i, row in enumerate(rows):
        r = row.result
        stride = max(1, len(r.rows) // 20000)
        t = r.column("t_s")[::stride]
        tecs_like = row.label.startswith("tecs")
        for ax, (col, _) in zip(axes, panels, strict=True):
            ax.plot(t, r.column(col)[::stride], lw=1.3 if tecs_like else 0.8,
                    ls="--" if "ArduPilot" in row.label else "-", color=f"C{i % 10}",
                    label=row.label)
    for ax, (_, label) in zip(axes, panels, strict=True):
        for te, _text in mission.events():
            ax.axvline(te, color="grey", lw=0.6)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[0].set_title(f"{mission.name}: the paper's schemes and TECS ({mission.drag} drag)",
                      fontsize=10)
    axes[-1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


#: The README's summary: the paper's law, the best of its comparison schemes is in the full
#: table; here the paper's law against TECS tuned and untuned.
README_ROWS = ("ccntsm-hsmo", "tecs", "tecs (ArduPilot defaults)")


def readme_table(summary: dict[str, Any]) -> str:
    """The README's table of the paper's law against TECS, from ``summary.json``."""
    lines = ["| mission | controller | e_h RMS / max (m) | e_v RMS / max (m/s) | settle h / v "
             "after the faults (s) | RMS δė (rad/s) | RMS δṫ (1/s) | outcome |",
             "|---|---|---|---|---|---|---|---|"]
    for mission, rows in summary.items():
        for label in README_ROWS:
            if label not in rows:
                continue
            s = rows[label]
            settle = "; ".join(f"{_f(e['settling_h_s'])} / {_f(e['settling_v_s'])}"
                               for e in s["events"] if "fault" in e["event"] and e["reached"])
            outcome = ("completed" if s["outcome"] == "completed"
                       else f"diverged at {s['divergence_time_s']:.2f} s")
            lines.append(f"| {mission} | {label} | {_f(s['e_h_rms_m'])} / {_f(s['e_h_max_m'])} "
                         f"| {_f(s['e_v_rms_mps'])} / {_f(s['e_v_max_mps'])} | {settle or '—'} "
                         f"| {_f(s['de_rate_rms_radps'])} | {_f(s['dt_rate_rms_ps'])} "
                         f"| {outcome} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    """Fly, write the tables, figures and JSON."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "results" / "tecs")
    ap.add_argument("--missions", nargs="*", type=Path)
    ap.add_argument("--table-only", action="store_true",
                    help="only rewrite <out>/readme_table.md from <out>/summary.json")
    args = ap.parse_args()
    if args.table_only:
        summary = json.loads((args.out / "summary.json").read_text(encoding="utf-8"))
        (args.out / "readme_table.md").write_text(readme_table(summary), encoding="utf-8")
        print(readme_table(summary))
        return 0
    files = args.missions or [f for f in sorted((REPO / "missions").glob("*.toml"))
                              if f.name not in SKIP]
    args.out.mkdir(parents=True, exist_ok=True)
    parts = ["# The paper's law against TECS\n",
             "Generated by `python tools/tecs_results.py`. Whole flight, every tick; command "
             "rates over 20 ms; settling to each mission's bands (default 0.5 m / 0.2 m/s). "
             "Each mission's own configuration, seed and `[controller]` overrides (the "
             "paper schemes' observer-gain overrides of `noise.toml` do not apply to TECS).\n"]
    out: dict[str, Any] = {}
    for f in files:
        mission = load_mission(f)
        rows = fly_all(mission)
        parts.append(f"## {mission.name} (`{f.name}`)\n\n{mission.description}\n\n"
                     + mission_table(mission, rows)
                     + f"\n![{mission.name}]({mission.name}.png)\n")
        figure(args.out / f"{mission.name}.png", mission, rows)
        out[mission.name] = {
            row.label: {k: row.summary[k] for k in (
                "e_h_rms_m", "e_h_max_m", "e_v_rms_mps", "e_v_max_mps", "saturated_s",
                "outcome", "divergence_time_s", "divergence_cause", "events", "config")}
            | {"de_rate_rms_radps": row.de_rate_rms, "dt_rate_rms_ps": row.dt_rate_rms}
            for row in rows}
        for row in rows:
            row.result.rows.clear()  # free the flight's rows before the next mission
    (args.out / "comparison.md").write_text("\n".join(parts), encoding="utf-8")
    (args.out / "readme_table.md").write_text(readme_table(out), encoding="utf-8")
    (args.out / "summary.json").write_text(
        json.dumps(out, indent=2, allow_nan=False,
                   default=lambda x: None if isinstance(x, float) and not math.isfinite(x)
                   else str(x)) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
