"""How long a ``flywing`` process takes before it does anything: ``--help``, importing the
CLI, and the first tick of a warm flight after the process starts, with the control kernel
compiled ahead of time (``autopilot/aot/native.py``) and with numba's JIT.

    python benchmarks/bench_startup.py [--repeats 5]

Each figure is the wall time of fresh processes (the least disturbed of ``--repeats``,
all of them listed), measured from this process, and the child's CPU time (user + system,
from ``os.wait4``, or the child's own ``process_time`` at its first tick), which a loaded
host inflates less than wall time:

* ``help``: ``flywing --help`` (the console script) to its exit;
* ``python_bare``: ``python -c pass``, the interpreter's own start, for scale;
* ``import_cli``: ``python -c "import autopilot.app.cli"`` to its exit;
* ``first_tick_native`` / ``first_tick_jit``: a process that does what ``flywing fly
  missions/paper.toml`` does up to its first control tick (import, load the mission, build
  the flight: JSBSim, the compiled kernel), from its start until it reports that tick; the
  child also reports how long each stage took and which of numba, llvmlite, scipy and
  scipy.linalg it imported.  ``native``: with the native module (built first into the
  cache if it is not there: ``flywing kernel build``); ``jit``: ``FLYWING_NATIVE=0``,
  numba's JIT loading its on-disk cache.  The two are run alternately, so that both see the
  same load; ``jit_over_native`` gives their ratios (wall and CPU, least disturbed runs).
  Each is run once untimed first, so that the caches are warm ("warm flight").
* ``numba_floor``: a fresh process that only imports numba and initialises its CPU
  target (``cpu_target.target_context.refresh()``, which loading any cached compiled
  function does first, and which imports ``scipy.linalg`` for numba's BLAS check): the
  part of ``first_tick_jit`` that any process using the JIT pays and the native module
  does not; ``numpy_jsbsim`` (importing numpy and jsbsim), the floor of both, for scale.
* ``heavy_modules_after_help``: whether ``flywing --help`` imported numba, scipy,
  matplotlib, rerun, jsbsim or pymavlink (it should import none).

Nothing is asserted.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from _common import PAPER_MISSION, REPO_ROOT, emit, load_average, say

FIRST_TICK = r"""
import time
t0 = time.perf_counter()
from autopilot.mission.mission import load_mission
from autopilot.flight.loop import Flight
t1 = time.perf_counter()
m = load_mission(MISSION)
fl = Flight(m, "ccntsm-hsmo")
t2 = time.perf_counter()
fl.step()
t3 = time.perf_counter()
import sys
from autopilot.tick import kernel
mods = ",".join(m for m in ("numba", "llvmlite", "scipy", "scipy.linalg") if m in sys.modules)
print("TICK", t1 - t0, t2 - t1, t3 - t2, time.process_time(), kernel.COMPILED, mods or "-",
      flush=True)
"""
NUMBA_FLOOR = ("import numba\n"
               "from numba.core.registry import cpu_target\n"
               "cpu_target.target_context.refresh()\n")

HEAVY = ("numba", "scipy", "matplotlib", "rerun", "jsbsim", "pymavlink", "numpy")
PROBE = (r"import sys, runpy; sys.argv = ['flywing', '--help']" "\n"
         r"try:" "\n"
         r"    runpy.run_module('autopilot.app.cli', run_name='__main__')" "\n"
         r"except SystemExit:" "\n"
         r"    pass" "\n"
         r"print('MODULES', ' '.join(m for m in %r if m in sys.modules), file=sys.stderr)")


def _run_cpu(cmd: list[str]) -> tuple[float, float]:
    """(wall s, the child's user + system CPU s) of one run of ``cmd``."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         cwd=REPO_ROOT)
    _, status, usage = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        raise subprocess.CalledProcessError(p.returncode, cmd)
    return wall, usage.ru_utime + usage.ru_stime


def _wall(cmd: list[str], repeats: int) -> dict[str, Any]:
    runs = [_run_cpu(cmd) for _ in range(repeats)]
    times = [w for w, _ in runs]
    cpus = [c for _, c in runs]
    return {"min_s": round(min(times), 3), "median_s": round(statistics.median(times), 3),
            "all_s": [round(t, 3) for t in times], "cpu_min_s": round(min(cpus), 3),
            "cpu_all_s": [round(c, 3) for c in cpus]}


def _first_tick(repeats: int, envs: dict[str, dict[str, str]]) -> dict[str, dict[str, Any]]:
    """The first-tick figures of each environment, their runs alternated."""
    code = FIRST_TICK.replace("MISSION", repr(str(PAPER_MISSION)))
    for env in envs.values():  # the caches warm
        subprocess.run([sys.executable, "-c", code], capture_output=True, check=True,
                       cwd=REPO_ROOT, env=env)
    runs: dict[str, list[tuple[float, list[str]]]] = {name: [] for name in envs}
    for _ in range(repeats):
        for name, env in envs.items():
            t0 = time.perf_counter()
            p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                                 text=True, cwd=REPO_ROOT, env=env)
            assert p.stdout is not None
            line = p.stdout.readline()
            total = time.perf_counter() - t0
            p.wait()
            runs[name].append((total, line.split()[1:]))
    out: dict[str, dict[str, Any]] = {}
    for name, rs in runs.items():
        totals = [t for t, _ in rs]
        cpus = [float(f[3]) for _, f in rs]
        best = min(range(repeats), key=lambda i: totals[i])
        imp, build, tick = (float(v) for v in rs[best][1][:3])
        out[name] = {"min_s": round(totals[best], 3),
                     "median_s": round(statistics.median(totals), 3),
                     "all_s": [round(t, 3) for t in totals],
                     "cpu_at_first_tick_min_s": round(min(cpus), 3),
                     "cpu_at_first_tick_all_s": [round(c, 3) for c in cpus],
                     "kernel": rs[best][1][4],
                     "imported": rs[best][1][5].split(",") if rs[best][1][5] != "-" else [],
                     "stages_of_best_s": {"imports": round(imp, 3),
                                          "mission_and_flight": round(build, 3),
                                          "first_tick": round(tick, 5)}}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    load = load_average()
    flywing = shutil.which("flywing") or str(Path(sys.executable).parent / "flywing")
    say("flywing --help")
    fig: dict[str, Any] = {"help": _wall([flywing, "--help"], args.repeats)}
    say("python -c pass / import autopilot.app.cli")
    fig["python_bare"] = _wall([sys.executable, "-c", "pass"], args.repeats)
    fig["import_cli"] = _wall([sys.executable, "-c", "import autopilot.app.cli"], args.repeats)
    say("the native kernel in the cache (flywing kernel build)")
    built = subprocess.run([sys.executable, "-m", "autopilot.aot.native", "build"], cwd=REPO_ROOT,
                           capture_output=True, text=True, check=False)
    if built.returncode != 0:
        raise SystemExit(f"bench_startup: {built.stderr.strip()}")
    say("first tick of a warm flight: native kernel and numba's JIT, alternately")
    envs = {"first_tick_native": dict(os.environ, FLYWING_NATIVE="nobuild"),
            "first_tick_jit": dict(os.environ, FLYWING_NATIVE="0")}
    fig.update(_first_tick(args.repeats, envs))
    nat, jit = fig["first_tick_native"], fig["first_tick_jit"]
    fig["jit_over_native"] = {
        "wall": round(jit["min_s"] / nat["min_s"], 2),
        "cpu": round(jit["cpu_at_first_tick_min_s"] / nat["cpu_at_first_tick_min_s"], 2)}
    say("numba's import and target initialisation; numpy + jsbsim")
    fig["numba_floor"] = _wall([sys.executable, "-c", NUMBA_FLOOR], args.repeats)
    fig["numpy_jsbsim"] = _wall([sys.executable, "-c", "import numpy, jsbsim"], args.repeats)
    fig["numba_floor_share_of_first_tick_jit_cpu"] = round(
        fig["numba_floor"]["cpu_min_s"] / jit["cpu_at_first_tick_min_s"], 2)
    probe = subprocess.run([sys.executable, "-c", PROBE % (HEAVY,)], capture_output=True,
                           text=True, check=True, cwd=REPO_ROOT)
    mods = next(ln for ln in probe.stderr.splitlines() if ln.startswith("MODULES"))
    fig["heavy_modules_after_help"] = mods.split()[1:]
    fig["goals"] = {"help_le_0.3_s": fig["help"]["min_s"] <= 0.3,
                    "first_tick_native_le_1_s": nat["min_s"] <= 1.0}
    emit("bench_startup", "wall time of fresh flywing processes", fig, load,
         "python benchmarks/bench_startup.py",
         [f"cores {len(os.sched_getaffinity(0))}; each figure the least disturbed of "
          f"{args.repeats} runs"])


if __name__ == "__main__":
    main()
