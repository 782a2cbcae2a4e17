"""Helpers shared by the ``bench_*.py`` scripts: import path, machine, timing, missions, output.

Every script prints exactly one JSON object on stdout (:func:`emit`); progress
and tables for people go to stderr.  Wall-clock figures vary with the load on
this shared machine: each object carries the load average before and after,
so a disturbed run can be recognised.
"""

from __future__ import annotations

import json
import os
import platform
import re
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:  # `python benchmarks/bench_x.py` from anywhere
    sys.path.insert(0, str(REPO_ROOT))

from autopilot.core.messages import Command  # noqa: E402
from autopilot.model.params import AircraftParams  # noqa: E402
from autopilot.world.plant import FlywingPlant, InitialState  # noqa: E402

PAPER_MISSION = REPO_ROOT / "missions" / "paper.toml"
CONTROLLER = "ccntsm-hsmo"


# --------------------------------------------------------------------------- machine and output


def cpu_model() -> str:
    """The CPU model named by /proc/cpuinfo ('unknown' where there is none)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> dict[str, Any]:
    """What the figures were measured on."""
    import jsbsim
    import numpy

    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        usable = os.cpu_count() or 0
    return {
        "nproc": usable,
        "cpu_model": cpu_model(),
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "jsbsim": getattr(jsbsim, "__version__", "unknown"),
        "numpy": numpy.__version__,
        "platform": platform.platform(),
    }


def code_version() -> dict[str, Any]:
    """The git commit the figures were measured at, and uncommitted changes to the code."""
    import subprocess

    def git(*args: str) -> str:
        try:
            return subprocess.run(["git", *args], cwd=REPO_ROOT, capture_output=True, text=True,
                                  check=False, timeout=10).stdout.rstrip("\n")
        except (OSError, subprocess.SubprocessError):
            return ""

    dirty = git("status", "--porcelain", "--", "autopilot", "mavlink_bridge", "aircraft",
                "missions")
    return {"commit": git("rev-parse", "--short", "HEAD") or "unknown",
            "uncommitted": [line[3:] for line in dirty.splitlines()]}


def load_average() -> list[float]:
    """1-, 5- and 15-minute load averages (empty where the OS has none)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def emit(benchmark: str, measured: str, figures: dict[str, Any], load_before: list[float],
         command: str, notes: list[str] | None = None) -> None:
    """Print the one JSON object of a script: what was measured, on what, and the figures."""
    out: dict[str, Any] = {
        "benchmark": benchmark,
        "measured": measured,
        "command": command,
        "machine": machine(),
        "code": code_version(),
        "load_average_before": load_before,
        "load_average_after": load_average(),
        "figures": figures,
    }
    if notes:
        out["notes"] = notes
    print(json.dumps(out, indent=2))


def say(text: str) -> None:
    """Progress for people, on stderr (stdout carries only the JSON object)."""
    print(text, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------- timing
#
# Every figure is taken twice: wall time (perf_counter_ns) and the CPU time of
# this process, all its threads (process_time_ns).  Other engineers share the
# two cores, so wall time includes waiting for a core; CPU time is what one
# undisturbed core would take, and is the steadier figure to compare.


def now_ns() -> tuple[int, int]:
    """(wall, process CPU) clocks in ns."""
    return time.perf_counter_ns(), time.process_time_ns()


def spread(wall_us: list[float], cpu_us: list[float] | None = None,
           digits: int = 3) -> dict[str, Any]:
    """Median, min and max of repeated wall-time figures (µs), the CPU-time median, repeats."""
    out: dict[str, Any] = {
        "median_us": round(statistics.median(wall_us), digits),
        "min_us": round(min(wall_us), digits),
        "max_us": round(max(wall_us), digits),
    }
    if cpu_us is not None:
        out["cpu_median_us"] = round(statistics.median(cpu_us), digits)
        out["cpu_min_us"] = round(min(cpu_us), digits)
    out["repeats"] = len(wall_us)
    return out


def per_call_us(batch: Callable[[], int], repeats: int = 7, warmup: int = 1) -> dict[str, Any]:
    """Time ``batch`` (a loop that returns how many calls it made) and give µs per call.

    ``warmup`` untimed batches first; then ``repeats`` timed ones; the figures
    are the median, min and max over repeats (wall) and the CPU median and min.  The loop's own
    cost is included (see :func:`loop_overhead_us`).
    """
    return per_call_us_fresh(lambda: batch, repeats, warmup)


def per_call_us_fresh(make_batch: Callable[[], Callable[[], int]], repeats: int = 5,
                      warmup: int = 1) -> dict[str, Any]:
    """As :func:`per_call_us`, with untimed set-up: ``make_batch()`` builds each batch afresh.

    For loops that change the state they run on (a flight, an observer), so
    that every repeat starts from the same place.
    """
    for _ in range(warmup):
        make_batch()()
    wall, cpu = [], []
    for _ in range(repeats):
        batch = make_batch()
        w0, c0 = now_ns()
        n = batch()
        w1, c1 = now_ns()
        wall.append((w1 - w0) / 1e3 / n)
        cpu.append((c1 - c0) / 1e3 / n)
    return spread(wall, cpu)


def loop_overhead_us(n: int = 200_000) -> float:
    """CPU µs per iteration of a ``for`` loop over a list calling a one-argument no-op."""
    items = [None] * n

    def noop(_x: object) -> None:
        return None

    def batch() -> int:
        for x in items:
            noop(x)
        return n

    return float(per_call_us(batch, repeats=5)["cpu_median_us"])


def timer_overhead_ns(n: int = 100_000) -> float:
    """ns that one pair of ``perf_counter_ns`` calls adds to an accumulated measurement."""
    pc = time.perf_counter_ns
    acc = 0
    for _ in range(n):
        t0 = pc()
        acc += pc() - t0
    return acc / n


# --------------------------------------------------------------------------- the bare plant


def bare_plant_rate(
    params: AircraftParams,
    dt_s: float,
    ic: InitialState | None = None,
    chunk_sim_s: float = 1.0,
    chunks: int = 25,
    plant: FlywingPlant | None = None,
) -> dict[str, Any]:
    """Steps per second of the JSBSim model alone (``plant.advance``), airborne.

    Each chunk resets the aircraft to ``ic`` (default: the paper's §5.1 state),
    holds δe = 0 and δt = the initial throttle, and times ``chunk_sim_s`` of
    simulated flight with ``advance`` (no measurement built); the reset is not
    timed.  One simulated second from the paper's state stays airborne (the
    lowest end-of-chunk altitude is reported), so no ground reactions are timed.
    ``steps_per_s`` and ``x_realtime`` come from the median CPU time per step.
    """
    ic = ic or InitialState()
    p = plant or FlywingPlant(params, dt_s=dt_s)
    n = max(1, round(chunk_sim_s / dt_s))
    hold = Command(elevator_rad=0.0, throttle=ic.throttle_pos)
    wall: list[float] = []
    cpu: list[float] = []
    h_min = float("inf")
    for i in range(chunks + 1):  # the first chunk is a warm-up
        p.reset(ic)
        p.set_command(hold)
        w0, c0 = now_ns()
        p.advance(n)
        w1, c1 = now_ns()
        if i:
            wall.append((w1 - w0) / 1e3 / n)
            cpu.append((c1 - c0) / 1e3 / n)
        h_min = min(h_min, p.measure().h_m)
    med = statistics.median(cpu)
    return {
        "dt_s": dt_s,
        "steps_per_chunk": n,
        "step_us": spread(wall, cpu),
        "steps_per_s": round(1e6 / med),
        "x_realtime": round(1e6 / med * dt_s, 1),
        "lowest_chunk_end_altitude_m": round(h_min, 2),
    }


# --------------------------------------------------------------------------- missions


def paper_variant(duration_s: float, directory: str | os.PathLike[str]) -> Path:
    """A copy of missions/paper.toml with another ``duration_s``, written into ``directory``.

    The mission is otherwise unchanged (the paper's reference holds its last
    value after 65 s); the copy is validated by :func:`autopilot.mission.mission.load_mission`.
    """
    from autopilot.mission.mission import load_mission

    text = PAPER_MISSION.read_text(encoding="utf-8")
    new, count = re.subn(r"(?m)^duration_s\s*=.*$", f"duration_s = {float(duration_s)!r}", text)
    if count != 1:
        raise RuntimeError(f"{PAPER_MISSION}: expected one duration_s line, found {count}")
    path = Path(directory) / f"paper_{duration_s:g}s.toml"
    path.write_text(new, encoding="utf-8")
    got = load_mission(path).duration_s
    if abs(got - duration_s) > 1e-9:
        raise RuntimeError(f"{path}: duration_s reads back as {got}, wanted {duration_s}")
    return path


def temp_dir(prefix: str) -> tempfile.TemporaryDirectory[str]:
    """A temporary directory removed when the script ends."""
    return tempfile.TemporaryDirectory(prefix=f"flywing-{prefix}-")


# --------------------------------------------------------------------------- the MAVLink bridge


def telemetry_streamer() -> tuple[Any | None, str]:
    """``autopilot.app.serve.TelemetryStreamer`` if it can be imported, else (None, why not)."""
    try:
        from autopilot.app.serve import TelemetryStreamer  # type: ignore[import-not-found,unused-ignore]
    except Exception as exc:  # ImportError, or a half-written module failing at import
        return None, f"autopilot.app.serve.TelemetryStreamer is not importable: {exc!r}"
    return TelemetryStreamer, "autopilot.app.serve.TelemetryStreamer"


_RECEIVER = r"""
import json, selectors, socket, sys
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
sock.bind(("127.0.0.1", 0))
sock.setblocking(False)
print(sock.getsockname()[1], flush=True)
sel = selectors.DefaultSelector()
sel.register(sock, selectors.EVENT_READ, "udp")
sel.register(sys.stdin, selectors.EVENT_READ, "stop")
n = nbytes = 0
done = False
while not done:
    for key, _ in sel.select():
        if key.data == "stop":
            done = True
        while True:
            try:
                data = sock.recv(65536)
            except BlockingIOError:
                break
            n += 1
            nbytes += len(data)
print(json.dumps({"datagrams": n, "bytes": nbytes}), flush=True)
"""


class LoopbackReceiver:
    """A stand-in ground station: a separate process counting the UDP datagrams sent to it.

    ``url`` is the ``udpout:127.0.0.1:PORT`` endpoint to give the bridge; ``stop()``
    returns ``{"datagrams": n, "bytes": b}``.  Being another process, its
    receiving costs nothing in the process that is being timed.
    """

    def __init__(self) -> None:
        import subprocess

        self._proc = subprocess.Popen(
            [sys.executable, "-c", _RECEIVER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            text=True,
        )
        assert self._proc.stdout is not None
        self.port = int(self._proc.stdout.readline())
        self.url = f"udpout:127.0.0.1:{self.port}"

    def stop(self) -> dict[str, int]:
        """Stop the receiver and return what it counted."""
        out, _ = self._proc.communicate("stop\n", timeout=10)
        counts: dict[str, int] = json.loads(out.strip().splitlines()[-1])
        return counts
