"""The paper's law against TECS on every evaluation mission, as Monte-Carlo campaigns, with
confidence intervals (issue #27 item 7).

    python tools/compare_tecs.py [--runs N] [--workers N | --scheduler ADDR]
                                 [--out docs/results/compare] [--missions paper ...]

For each mission of :data:`MISSIONS`, ``missions/campaigns/compare.toml`` is flown with its
``mission`` set to that mission (``flywing campaign``, so on a local Dask cluster or a
running scheduler), into ``<out>/<mission>/`` (summary.json, report.md, figures).  Then
``<out>/table.md`` gathers, per mission and controller: the median and its 95 % confidence
interval of e_h and e_v RMS and max, the control activity (total variation of δe and δt),
and the completion rate with its Wilson interval.  ``--resume`` is passed on, so a larger
``--runs`` later flies only the new samples.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from autopilot.output.campaign import tomlw  # noqa: E402

TEMPLATE = REPO / "missions" / "campaigns" / "compare.toml"
#: The evaluation missions (missions/*.toml, missions/long/survey.toml).
MISSIONS = ("paper", "paper_sensors", "calm_steps", "gusty_wind", "noise", "sensor_faults",
            "throttle_fault_severe", "elevator_fault_severe", "square_wind", "long/survey")
METRICS = (("e_h_rms_m", "e_h RMS (m)"), ("e_h_max_m", "e_h max (m)"),
           ("e_v_rms_mps", "e_v RMS (m/s)"), ("e_v_max_mps", "e_v max (m/s)"),
           ("elevator_tv_rad", "TV δe (rad)"), ("throttle_tv", "TV δt"))


def campaign_file(mission: str, out: Path) -> Path:
    """The template with ``mission`` as its mission (a path relative to ``out``, so that the
    folder names no machine's paths), written into ``out``."""
    doc: dict[str, Any] = tomllib.loads(TEMPLATE.read_text(encoding="utf-8"))
    doc["campaign"]["mission"] = os.path.relpath(REPO / "missions" / f"{mission}.toml",
                                                 out.resolve())
    doc["campaign"]["name"] = f"compare_{mission.replace('/', '_')}"
    path = out / "campaign.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(tomlw.dumps(doc), encoding="utf-8")
    return path


def _cell(q: dict[str, Any] | None) -> str:
    if not q:
        return "–"
    lo, hi = q["median_ci95"]
    return f"{q['p50']:.3g} [{lo:.3g}, {hi:.3g}]"


def table(out: Path, missions: list[str]) -> str:
    """The comparison table of the campaigns flown into ``out``."""
    lines = ["| mission | controller | runs | completed (95 % CI) | "
             + " | ".join(label for _, label in METRICS) + " |",
             "|---|---|---|---|" + "---|" * len(METRICS)]
    for mission in missions:
        path = out / mission.replace("/", "_") / "summary.json"
        if not path.is_file():
            continue
        summary = json.loads(path.read_text(encoding="utf-8"))
        for ctl, s in summary["controllers"].items():
            lo, hi = s["success_ci95"]
            cells = [_cell(s["percentiles"][m]) for m, _ in METRICS]
            lines.append(f"| {mission} | {ctl} | {s['runs']} | {s['completed']} "
                         f"({100 * lo:.0f}–{100 * hi:.0f} %) | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _count(text: str) -> int:
    """An argparse type: an integer ≥ 1."""
    n = int(text)
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be ≥ 1, got {n}")
    return n


def main() -> int:
    """Fly the campaigns and write the table."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=_count, default=100)
    ap.add_argument("--workers", type=_count, default=None)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "results" / "compare")
    ap.add_argument("--missions", nargs="*", default=list(MISSIONS), choices=MISSIONS,
                    metavar="MISSION", help=f"of {', '.join(MISSIONS)} (default: all)")
    ap.add_argument("--table-only", action="store_true", help="only rewrite table.md")
    args = ap.parse_args()
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        ap.error(f"--out {args.out}: cannot be created: {exc.strerror or exc}")
    if not args.table_only:
        out = Path(os.path.relpath(args.out.resolve(), REPO))  # (paths in the reports)
        for mission in args.missions:
            d = out / mission.replace("/", "_")
            campaign_file(mission, REPO / d)
            cmd = [sys.executable, "-m", "autopilot.app.cli", "campaign",
                   str(d / "campaign.toml"), "--runs", str(args.runs), "--out", str(d)]
            if (REPO / d / "runs.parquet").is_file():
                cmd.append("--resume")
            if args.scheduler:
                cmd += ["--scheduler", args.scheduler]
            elif args.workers:
                cmd += ["--workers", str(args.workers)]
            print("+", " ".join(cmd), flush=True)
            rc = subprocess.run(cmd, check=False, cwd=REPO).returncode
            if rc != 0:  # (the campaign said why on stderr)
                print(f"compare_tecs: the campaign of {mission} failed (exit {rc})",
                      file=sys.stderr)
                return rc
    text = table(args.out, args.missions)
    (args.out / "table.md").write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
