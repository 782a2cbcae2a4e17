"""The commands a user types, with the CLI's defaults, against the bare JSBSim step measured
in the same run — and, with ``--baseline DIR``, the same commands on another checkout (A/B).

    python benchmarks/bench_cli.py [--repeats 2] [--baseline /path/to/old/checkout]

Per repeat, interleaved (A, B, A, B …), each command a fresh process:

* ``readme``: ``flywing fly missions/paper.toml --controller all --out TMP`` — the
  README's command (four schemes, 65 s each, figures);
* ``telemetry``: ``flywing fly missions/paper.toml --controller ccntsm-hsmo --no-plots
  --mavlink udpout:127.0.0.1:PORT --out TMP`` with a loopback receiver in another process.

Figures: the process's wall time; ``wall_over_bare``: that wall time over the bare
JSBSim time for the same simulated steps (``n_flights × 65 000`` steps × the bare step's
wall time, measured with ``bare_plant_rate`` before and after each repeat, the mean);
for the telemetry command also the flight's own real-time factor and tick over the bare
step (from its ``summary.json``: the loop alone, without process start or writing the
results); the size of what the command left on disk.  ``--baseline DIR`` runs the same
commands with ``python -m autopilot.app.cli`` from DIR (its own code on ``PYTHONPATH``, the
same interpreter and packages), e.g. ``git worktree add /tmp/old <commit>``.
Nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from _common import (
    PAPER_MISSION,
    REPO_ROOT,
    LoopbackReceiver,
    bare_plant_rate,
    emit,
    load_average,
    say,
)

from autopilot.model.params import params_for

STEPS = 65_000  # the paper mission at 1 kHz


def _size_mb(d: Path) -> float:
    return round(sum(p.stat().st_size for p in d.rglob("*") if p.is_file()) / 1e6, 2)


def _bare_us() -> float:
    """The bare step's wall time (µs), median of 5 simulated seconds: wall, like the
    commands' times, so that both wait alike for a core on a shared machine."""
    return float(bare_plant_rate(params_for("printed"), 0.001, chunks=5)["step_us"]["median_us"])


def _run(code_dir: Path | None, args: list[str], out: Path) -> dict[str, Any]:
    env = dict(os.environ)
    if code_dir is None:
        cmd = [str(Path(sys.executable).parent / "flywing"), "fly", *args, "--out", str(out)]
        cwd = REPO_ROOT
    else:
        env["PYTHONPATH"] = str(code_dir)
        cmd = [sys.executable, "-m", "autopilot.app.cli", "fly", *args, "--out", str(out)]
        cwd = code_dir
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{cmd} failed ({p.returncode}): {p.stderr[-2000:]}")
    run = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    flights = {c: (s["sim_time_s"], s["wall_time_s"]) for c, s in run["controllers"].items()}
    return {"wall_s": wall, "size_mb": _size_mb(out), "flights": flights}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--baseline", type=Path, help="another checkout to run the same commands")
    args = ap.parse_args()
    load = load_average()
    variants: dict[str, Path | None] = {"this": None}
    if args.baseline is not None:
        variants["baseline"] = args.baseline.resolve()
    mission = str(PAPER_MISSION)
    res: dict[str, dict[str, list[Any]]] = {v: {"readme": [], "telemetry": []}
                                            for v in variants}
    bares: list[float] = []
    with tempfile.TemporaryDirectory(prefix="bench_cli") as d:
        for rep in range(args.repeats):
            for name, code in variants.items():
                b0 = _bare_us()
                say(f"repeat {rep + 1}: {name}: README command")
                r = _run(code, [mission, "--controller", "all"], Path(d) / f"{name}{rep}r")
                rx = LoopbackReceiver()
                say(f"repeat {rep + 1}: {name}: telemetry command")
                try:
                    t = _run(code, [mission, "--controller", "ccntsm-hsmo", "--no-plots",
                                    "--mavlink", rx.url], Path(d) / f"{name}{rep}t")
                finally:
                    t["datagrams"] = rx.stop()["datagrams"]
                bare = (b0 + _bare_us()) / 2.0
                bares.append(bare)
                n = len(r["flights"])
                r["bare_us"] = t["bare_us"] = round(bare, 3)
                r["wall_over_bare"] = round(r["wall_s"] / (n * STEPS * bare * 1e-6), 2)
                t["wall_over_bare"] = round(t["wall_s"] / (STEPS * bare * 1e-6), 2)
                sim, wall = t["flights"]["ccntsm-hsmo"]
                t["flight_x_realtime"] = round(sim / wall, 1)
                t["flight_tick_over_bare"] = round(wall / STEPS * 1e6 / bare, 2)
                r["wall_s"], t["wall_s"] = round(r["wall_s"], 2), round(t["wall_s"], 2)
                res[name]["readme"].append(r)
                res[name]["telemetry"].append(t)
    fig: dict[str, Any] = {"bare_step_us": {"min": round(min(bares), 3),
                                            "median": round(statistics.median(bares), 3)}}
    for name, cases in res.items():
        best_r = min(cases["readme"], key=lambda x: x["wall_over_bare"])
        best_t = min(cases["telemetry"], key=lambda x: x["flight_tick_over_bare"])
        fig[name] = {"readme": best_r, "telemetry": best_t,
                     "all_repeats": {k: [{kk: x[kk] for kk in ("wall_s", "wall_over_bare")}
                                         for x in v] for k, v in cases.items()}}
    this = fig["this"]
    fig["goals"] = {
        "telemetry_flight_ge_40x": this["telemetry"]["flight_x_realtime"] >= 40.0,
        "telemetry_tick_le_3x_bare": this["telemetry"]["flight_tick_over_bare"] <= 3.0,
        "readme_wall_le_6x_bare": this["readme"]["wall_over_bare"] <= 6.0,
    }
    if "baseline" in fig:
        fig["readme_wall_baseline_over_this"] = round(
            fig["baseline"]["readme"]["wall_s"] / this["readme"]["wall_s"], 2)
    emit("bench_cli", "the README's command and fly --mavlink with the CLI's defaults",
         fig, load, "python benchmarks/bench_cli.py" + (
             f" --baseline {args.baseline}" if args.baseline else ""),
         [f"cores {len(os.sched_getaffinity(0))}; best of {args.repeats} repeats by ratio"])


if __name__ == "__main__":
    main()
