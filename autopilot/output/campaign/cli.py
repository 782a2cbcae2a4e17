"""``flywing campaign``: argument checks, the progress bar, the run and the report."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from autopilot.core.paths import dir_problem

if TYPE_CHECKING:
    from autopilot.output.campaign.spec import Campaign


def _usage(message: str) -> int:
    print(f"flywing: {message}", file=sys.stderr)
    return 2


def campaign(args: argparse.Namespace) -> int:
    """Run ``flywing campaign`` (see ``flywing campaign --help``); the exit status."""
    from autopilot.output.campaign.spec import MAX_RUNS, CampaignError, load_campaign

    if args.runs is not None and not 1 <= args.runs <= MAX_RUNS:
        return _usage(f"--runs must be an integer in [1, {MAX_RUNS}], got {args.runs}")
    if args.workers is not None and args.workers < 1:
        return _usage(f"--workers must be an integer ≥ 1, got {args.workers}")
    if args.rows is not None and not (math.isfinite(args.rows) and args.rows > 0):
        return _usage(f"--rows must be > 0 Hz, got {args.rows}")
    if args.seed is not None and args.seed < 0:
        return _usage(f"--seed must be an integer ≥ 0, got {args.seed}")
    viewer = bool(args.rerun or args.rerun_connect or args.rrd or args.rerun_web is not None)
    if viewer and not args.replay_worst:
        return _usage("--rerun/--rerun-connect/--rrd/--rerun-web need --replay-worst (a "
                      "campaign's runs fly on Dask workers, without a recording)")
    if args.replay_worst and (args.out is None or args.resume or args.runs is not None
                              or args.rows is not None or args.scheduler or args.workers):
        return _usage("--replay-worst takes --out (the finished campaign) and the viewer "
                      "options only")
    try:
        camp = load_campaign(args.campaign)
    except CampaignError as exc:
        return _usage(str(exc))
    if args.seed is not None:
        camp = dataclasses.replace(camp, seed=args.seed)
    if args.replay_worst:
        return _replay(camp, Path(args.out), args)
    runs = args.runs if args.runs is not None else camp.runs
    out = args.out or Path("runs") / f"campaign-{camp.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    if args.resume and args.out is None:
        return _usage("--resume needs --out: the folder of the campaign to finish")
    problem = dir_problem("--out", Path(out))
    if problem:
        return _usage(problem)
    from autopilot.mission.mission import parse_mission
    from autopilot.output.campaign.files import Owned, atomic_write_text
    from autopilot.output.campaign.report import write_report
    from autopilot.output.campaign.run import run_campaign
    from autopilot.output.progress import ProgressLine

    duration = parse_mission(camp.base, camp.mission_path).duration_s
    n_tasks = runs * len(camp.controllers)
    line = ProgressLine(f"campaign {camp.name}", [duration] * n_tasks)

    def on_row(done: int, total: int) -> None:
        for i in range(done):
            line.done[i] = 1.0
        line.update(done - 1, 1.0)

    where = args.scheduler or f"a local Dask cluster of {args.workers or 'one worker a core'}"
    print(f"campaign {camp.name}: {runs} samples × {len(camp.controllers)} controllers on "
          f"{where}", file=sys.stderr, flush=True)
    try:
        res = run_campaign(camp, Path(out), runs, args.workers, args.scheduler, args.resume,
                           on_row=on_row, rows_hz=args.rows)
    except CampaignError as exc:
        line.close()
        return _usage(str(exc))
    finally:
        line.close()
    timing = {"runs": len(res.rows), "flown": res.flown, "reused": res.reused,
              "workers": res.workers, "wall_s": res.wall_s,
              "runs_per_min": 60.0 * res.flown / res.wall_s if res.wall_s > 0 else None}
    for note in res.notes:
        print(f"flywing: {note}", file=sys.stderr)
    Owned(Path(out)).claim(["timing.json"])
    atomic_write_text(Path(out) / "timing.json", json.dumps(timing, indent=2) + "\n")
    write_report(camp, Path(out), res.rows, plots=not args.no_plots)
    print((Path(out) / "report.md").read_text(encoding="utf-8"))
    print(f"{res.flown} runs flown ({res.reused} already in {out}) on {res.workers} workers in "
          f"{res.wall_s:.1f} s; results in {out}", flush=True)
    if res.failed:
        for key, why in res.failed:
            print(f"flywing: run {key} failed: {why}", file=sys.stderr)
        print(f"flywing: {len(res.failed)} runs failed (not in runs.parquet; --resume flies "
              "them again)", file=sys.stderr)
        return 1
    return 0


def _replay(camp: Campaign, out: Path, args: argparse.Namespace) -> int:
    """``--replay-worst``: the worst runs of ``out`` flown again into the viewer sinks."""
    from autopilot.core.paths import file_problem
    from autopilot.output.campaign.replay import replay_worst, worst_of
    from autopilot.output.campaign.spec import CampaignError
    from autopilot.output.sinks.factory import announce, check_linger, linger, viewer_sinks

    try:
        worst = worst_of(camp, out)
    except CampaignError as exc:
        return _usage(str(exc))
    problem = file_problem("--rrd", args.rrd) if args.rrd else None
    if problem:
        return _usage(problem)
    try:
        check_linger(args.rerun_web_linger, args.rerun_web)
        sinks = viewer_sinks(args.rerun, args.rerun_connect, args.rrd, args.rerun_rate,
                             web=args.rerun_web)
    except ValueError as exc:
        return _usage(str(exc))
    announce(sinks)
    print(f"campaign {camp.name}: replaying the {len(worst)} worst runs of {out}", file=sys.stderr,
          flush=True)
    bad = 0
    try:
        try:
            replays = replay_worst(camp, out, worst, sinks)
        except CampaignError as exc:
            return _usage(str(exc))
        for r in replays:
            row = r.row
            what = (f"diverged at {row['divergence_time_s']:.3f} s ({row['divergence_reason']})"
                    if row["outcome"] != "completed" else
                    f"completed, e_h RMS {row['e_h_rms_m']:.4f} m")
            diff = r.differences
            bad += bool(diff)
            check = "as recorded" if not diff else f"DIFFERS from the record in {diff}"
            print(f"{r.name:24s} {what}; {check}", flush=True)
        linger(sinks, args.rerun_web_linger)
    finally:
        for s in sinks:
            s.close()
    if bad:
        print(f"flywing: {bad} replays differ from the campaign's results", file=sys.stderr)
        return 1
    return 0
