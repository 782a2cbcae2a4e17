"""``flywing serve --count N`` (issue 30): memory and CPU per vehicle, and whether N vehicles
hold real time at ``--speed 1`` on this machine.

    python benchmarks/bench_fleet.py [--counts 1 4 8 16] [--window 20] [--speed 1]

For each N the product's own command is started (``flywing serve --count N``, the default
start and law, each vehicle sending to its own loopback port), and a pymavlink listener on
every vehicle's port reads what it sends.  Once every vehicle is flying (its telemetry
arrives), a window of ``--window`` wall seconds is measured:

* ``sim_per_wall``: each vehicle's simulated time advanced (``time_boot_ms`` of its
  messages) over the wall time of the window; 1.0 at ``--speed 1`` is real time held;
* CPU per vehicle (user + system of its process over the window ÷ the window), and the
  machine's CPU the fleet took (their sum ÷ the cores);
* RSS (resident set) per vehicle at the end of the window (psutil).

Then the fleet is stopped with one SIGINT, as Ctrl-C does.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import REPO_ROOT, emit, load_average, say

sys.path.insert(0, str(REPO_ROOT / "tests"))  # the tests' loopback helpers
from bridge_client import Listener, free_port_run


def measure(n: int, window_s: float, speed: float) -> dict[str, object]:
    import psutil

    base = free_port_run(n, 10)
    clocks = [Listener(base + 10 * i) for i in range(n)]
    with tempfile.TemporaryDirectory(prefix="bench_fleet") as tmp:
        env = dict(os.environ, PYTHONPATH=str(REPO_ROOT))
        t_start = time.monotonic()
        fleet = subprocess.Popen(
            [sys.executable, "-m", "autopilot.app.cli", "serve", "--count", str(n), "--speed",
             str(speed), "--mavlink", f"udpout:127.0.0.1:{base}", "--tlog",
             str(Path(tmp) / "serve.tlog"), "--fs-timeout", "0"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp, env=env)
        try:
            while min(c.boot_ms for c in clocks) < 1000:
                if fleet.poll() is not None:
                    raise RuntimeError(f"the fleet of {n} ended with status {fleet.returncode}")
                if time.monotonic() - t_start > 600:
                    raise RuntimeError(f"the fleet of {n} did not start within 600 s")
                time.sleep(0.1)
            startup_s = time.monotonic() - t_start
            # --count 1 is one plain serve: the process is the vehicle
            kids = psutil.Process(fleet.pid).children() or [psutil.Process(fleet.pid)]
            cpu0 = {k.pid: k.cpu_times() for k in kids}
            sim0 = [c.boot_ms / 1000.0 for c in clocks]
            w0 = time.monotonic()
            time.sleep(window_s)
            wall = time.monotonic() - w0
            sim1 = [c.boot_ms / 1000.0 for c in clocks]
            cpu = []
            rss = []
            for k in kids:
                t = k.cpu_times()
                c0 = cpu0[k.pid]
                cpu.append((t.user + t.system - c0.user - c0.system) / wall)
                rss.append(k.memory_info().rss / 2**20)
            parent = psutil.Process(fleet.pid)
            parent_rss = parent.memory_info().rss / 2**20
        finally:
            fleet.send_signal(signal.SIGINT)
            try:
                fleet.wait(timeout=120)
            except subprocess.TimeoutExpired:
                fleet.kill()
            for c in clocks:
                c.close()
    ratios = [(b - a) / wall for a, b in zip(sim0, sim1, strict=True)]
    cores = len(os.sched_getaffinity(0))
    return {
        "vehicles": n, "speed": speed, "window_wall_s": round(wall, 2),
        "startup_wall_s": round(startup_s, 1),
        "sim_per_wall": {"min": round(min(ratios), 3), "median": round(statistics.median(ratios),
                                                                        3),
                         "max": round(max(ratios), 3)},
        "holds_speed": min(ratios) >= 0.97 * speed,
        "cpu_per_vehicle": {"median": round(statistics.median(cpu), 3),
                            "max": round(max(cpu), 3)},
        "machine_cpu_share": round(sum(cpu) / cores, 3),
        "rss_mib_per_vehicle": {"median": round(statistics.median(rss), 1),
                                "max": round(max(rss), 1)},
        "rss_mib_fleet_process": round(parent_rss, 1),
        "exit_status": fleet.returncode,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--counts", type=int, nargs="+", default=[1, 4, 8, 16])
    ap.add_argument("--window", type=float, default=20.0, help="wall seconds measured")
    ap.add_argument("--speed", type=float, default=1.0)
    a = ap.parse_args()
    before = load_average()
    rows = []
    for n in a.counts:
        say(f"fleet of {n} at --speed {a.speed:g} ...")
        r = measure(n, a.window, a.speed)
        say(f"  {n:3d} vehicles: sim/wall min {r['sim_per_wall']['min']}, CPU/vehicle "  # type: ignore[index]
            f"{r['cpu_per_vehicle']['median']}, RSS/vehicle "  # type: ignore[index]
            f"{r['rss_mib_per_vehicle']['median']} MiB, started in {r['startup_wall_s']} s")  # type: ignore[index]
        rows.append(r)
    emit("bench_fleet", "flywing serve --count N at --speed: per-vehicle simulated time over "
         "wall time, CPU and RSS per vehicle process, over a window once all fly",
         {"fleets": rows}, before,
         "python benchmarks/bench_fleet.py " + " ".join(sys.argv[1:]))


if __name__ == "__main__":
    main()
