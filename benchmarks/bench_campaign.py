"""Campaign throughput: runs per minute on a local Dask cluster of 1 and 2 workers, the
campaign machinery's per-run overhead against flying the same missions bare, and what
``missions/campaigns/paper_robustness.toml`` takes here and on a 64-core cluster.

    python benchmarks/bench_campaign.py [--samples 8] [--duration 10] [--robustness DIR]
                                        [--mission paper_sensors]

The campaign is missions/paper.toml (``--mission paper_sensors``: the same scenario on the
realistic sensors, servos and estimator) shortened to ``--duration`` simulated seconds with
its mass, wind amplitude and throttle-fault time dispersed, flown by ``ccntsm-hsmo``:
N = ``--samples`` runs.  For each worker count a local cluster is started (``startup_s``),
every worker flies one untimed run (its imports and JSBSim's first load are not a
per-run cost), then the campaign is run on that cluster's address by
:func:`autopilot.output.campaign.run.run_campaign`, as ``flywing campaign --scheduler`` runs it.
runs_per_min = N ÷ its wall time; ``cpu_s_per_run`` = the CPU time of the workers (read
in each worker) and of this process (the driver, the scheduler, the journal and
runs.parquet) ÷ N.  The bare figure is the same N missions (each sample's generated
mission) flown one after another in this process by :func:`autopilot.output.runner.fly` with no
rows logged, after one untimed flight — the work of a campaign run without Dask, the
journal or runs.parquet.  per_run_overhead_vs_bare_cpu compares CPU times (on this shared
machine the wall times of the same work vary by ±40 %; CPU time far less), _wall the
wall times.

``--robustness DIR``: the folder of a ``flywing campaign paper_robustness.toml`` run (any
``--runs``); its timing.json gives the measured wall time per run, from which the full
N = 200 × 5 controllers here and on 64 cores are extrapolated (per-run cost × runs ÷
workers, plus the start-up; it assumes the cluster's cores are as fast as these).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from _common import REPO_ROOT, emit, load_average, say, temp_dir

CAMPAIGN = """
[campaign]
name = "bench"
mission = "{mission}"
controllers = ["ccntsm-hsmo"]
runs = {runs}
sampling = "sobol"
seed = 3

[overrides]
mission = {{ duration_s = {duration!r} }}

[[dispersion]]
key = "aircraft.mass_kg"
relative = true
low = 0.9
high = 1.1

[[dispersion]]
key = "wind[0].amplitude_mps"
low = 2.0
high = 4.0

[[dispersion]]
key = "fault[0].at_s"
low = {f_lo!r}
high = {f_hi!r}
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--robustness", type=Path, metavar="DIR")
    ap.add_argument("--mission", default="paper", metavar="NAME",
                    help="the campaign's base mission under missions/ (default paper; "
                         "paper_sensors: the same scenario on realistic sensors and servos)")
    args = ap.parse_args()
    if args.samples < 1 or not args.duration > 0:
        print("bench_campaign: --samples ≥ 1 and --duration > 0", file=sys.stderr)
        return 2
    from autopilot.flight.loop import warm_up_kernel
    from autopilot.output.campaign.run import dask_client, run_campaign
    from autopilot.output.campaign.spec import load_campaign
    from autopilot.output.runner import fly

    load0 = load_average()
    tmp = temp_dir("bench-campaign")
    path = Path(tmp.name) / "bench.toml"
    path.write_text(CAMPAIGN.format(mission=REPO_ROOT / "missions" / f"{args.mission}.toml",
                                    runs=args.samples, duration=args.duration,
                                    f_lo=0.3 * args.duration, f_hi=0.6 * args.duration),
                    encoding="utf-8")
    camp = load_campaign(path)
    figures: dict[str, Any] = {"samples": args.samples, "duration_s": args.duration,
                               "mission": args.mission}

    warm_up_kernel()
    n = args.samples
    missions = [camp.mission_of(camp.sample(i)) for i in range(n)]
    fly(missions[-1], "ccntsm-hsmo", keep_rows=False)  # untimed: JSBSim's first load
    say(f"bare: {n} flights of {args.duration:g} s in this process")
    t0, c0 = time.perf_counter(), time.process_time()
    for m in missions:
        fly(m, "ccntsm-hsmo", keep_rows=False)
    bare, bare_cpu = time.perf_counter() - t0, time.process_time() - c0
    figures["bare_s_per_run"] = bare / n
    figures["bare_cpu_s_per_run"] = bare_cpu / n

    for workers in (1, 2):
        say(f"cluster of {workers} worker(s): start-up")
        t0 = time.perf_counter()
        with dask_client(workers, None) as client:
            startup = time.perf_counter() - t0
            address = client.scheduler.address
            # each worker's first flight (imports, JSBSim's load) is not a per-run cost
            run_campaign(camp, Path(tmp.name) / f"warm{workers}", runs=workers,
                         scheduler=address)
            say(f"campaign of {n} runs on it")
            cpu0 = sum(client.run(time.process_time).values())
            t0, c0 = time.perf_counter(), time.process_time()
            res = run_campaign(camp, Path(tmp.name) / f"w{workers}", runs=n,
                               scheduler=address)
            wall, driver_cpu = time.perf_counter() - t0, time.process_time() - c0
            worker_cpu = sum(client.run(time.process_time).values()) - cpu0
        assert res.flown == n and not res.failed
        figures[f"workers_{workers}"] = {
            "startup_s": startup, "wall_s": wall, "runs_per_min": 60.0 * n / wall,
            "cpu_s_per_run": (worker_cpu + driver_cpu) / n,
            "worker_cpu_s_per_run": worker_cpu / n, "driver_cpu_s_per_run": driver_cpu / n,
        }
    w1, w2 = figures["workers_1"], figures["workers_2"]
    figures["per_run_overhead_vs_bare_wall"] = w1["wall_s"] / bare - 1.0
    figures["per_run_overhead_vs_bare_cpu"] = w1["cpu_s_per_run"] / (bare_cpu / n) - 1.0
    figures["speedup_2_workers"] = w2["runs_per_min"] / w1["runs_per_min"]
    figures["overhead_goal_met_cpu"] = figures["per_run_overhead_vs_bare_cpu"] <= 0.10

    notes = ["wall figures on a shared 2-core machine: see load_average_before/after"]
    if args.robustness is not None:
        t = json.loads((args.robustness / "timing.json").read_text(encoding="utf-8"))
        rob = load_campaign(REPO_ROOT / "missions" / "campaigns" / "paper_robustness.toml")
        full = rob.runs * len(rob.controllers)
        per_run_worker_s = t["wall_s"] * t["workers"] / t["flown"]
        startup = w2["startup_s"]
        figures["paper_robustness"] = {
            "measured_runs": t["flown"], "measured_workers": t["workers"],
            "measured_wall_s": t["wall_s"], "worker_s_per_run": per_run_worker_s,
            "full_runs": full,
            "full_here_2_workers_s": full * per_run_worker_s / 2 + startup,
            "full_on_64_cores_s": full * per_run_worker_s / 64 + startup,
        }
        if t["flown"] < full:
            notes.append(f"paper_robustness: {t['flown']} of its {full} runs measured; the "
                         "full figures are extrapolated from their wall time per run")
    emit("bench_campaign", "runs/min of a campaign at 1 and 2 local Dask workers, the "
         "per-run overhead against bare runner.fly of the same missions, paper_robustness "
         "here and on 64 cores", figures, load0,
         "python benchmarks/bench_campaign.py " + " ".join(sys.argv[1:]), notes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
