"""Screenshot a flight served with ``flywing fly --rerun-web``, in headless Chromium.

    python tools/screenshot_rerun_web.py                        # paper mission, all four
    python tools/screenshot_rerun_web.py --rerun-rate 50 --out /tmp/web.png

Flies ``missions/paper.toml`` (``--controller all``) with ``--rerun-web 127.0.0.1:0``
in a child process, opens the page it prints in headless Chromium (Debian's
``chromium``; see ``tools/chromium.py`` for the flags and SwiftShader), waits
until the viewer holds every sample of the last controller's altitude (read back
from the viewer's own ``save_recording()``), and saves the page as a PNG
(``docs/img/rerun_web.png`` by default, the README's).  The flight is then ended
with Ctrl-C.  The viewer is loaded in a small window (it takes in data between
frames, and every frame is drawn on the CPU) and resized for the shot.

``--rerun-rate`` defaults to 10 Hz: on two loaded cores the software-drawn viewer
takes in a few rows a second, so the 50 Hz recording of four controllers would
take most of an hour to load; the figures look the same at this size.
"""

from __future__ import annotations

import argparse
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

from tools.chromium import (  # noqa: E402
    HeadlessChromium,
    find_chromium,
    viewer_ready,
    viewer_recording,
)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", type=Path, default=REPO / "missions" / "paper.toml")
    ap.add_argument("--rerun-rate", type=float, default=10.0, metavar="HZ")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "img" / "rerun_web.png")
    ap.add_argument("--width", type=int, default=1600)
    ap.add_argument("--height", type=int, default=1000)
    ap.add_argument("--timeout-s", type=float, default=3600.0)
    args = ap.parse_args()
    chromium = find_chromium()
    if chromium is None:
        print("screenshot_rerun_web: needs Chromium: apt-get install -y chromium",
              file=sys.stderr)
        return 2
    from test_rerun_sink import read_rrd

    from autopilot.mission import load_mission
    from autopilot.sinks.rerun_sink import path_segment, series_path

    mission = load_mission(args.mission)
    from autopilot import controllers

    last = controllers.names()[-1]
    h_path = series_path(path_segment(last), "h_m")
    expected = int(mission.duration_s * args.rerun_rate) + 1
    deadline = time.monotonic() + args.timeout_s
    with tempfile.TemporaryDirectory(prefix="flywing-shot-") as tmp:
        proc = subprocess.Popen(
            [sys.executable, "-m", "autopilot.cli", "fly", str(args.mission), "--controller",
             "all", "--out", str(Path(tmp) / "out"), "--no-plots", "--log-rate", "50",
             "--rerun-rate", str(args.rerun_rate), "--rerun-web", "127.0.0.1:0"],
            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        url: list[str] = []
        over = threading.Event()

        def read() -> None:
            assert proc.stderr is not None
            for line in proc.stderr:
                m = re.search(r"watch in a browser: (\S+)", line)
                if m:
                    url.append(m.group(1))
                if "the flight is over" in line:
                    over.set()

        threading.Thread(target=read, daemon=True).start()
        try:
            while not over.is_set():
                if proc.poll() is not None or time.monotonic() > deadline:
                    print("screenshot_rerun_web: the flight failed", file=sys.stderr)
                    return 1
                time.sleep(0.5)
            print(f"screenshot_rerun_web: flown; loading {url[0]}", file=sys.stderr)
            with HeadlessChromium(chromium, width=960, height=600) as browser:
                browser.navigate(url[0])
                while not viewer_ready(browser):
                    time.sleep(1.0)
                rrd = Path(tmp) / "in_browser.rrd"
                n = 0
                while n < expected:
                    if time.monotonic() > deadline:
                        print(f"screenshot_rerun_web: timed out at {n}/{expected} samples",
                              file=sys.stderr)
                        return 1
                    time.sleep(10.0)
                    data = viewer_recording(browser)
                    if not data:
                        continue
                    rrd.write_bytes(data)
                    try:
                        temporal, _ = read_rrd(rrd)
                    except (RuntimeError, ValueError):
                        continue
                    n = len(temporal.get(h_path, {}).get("t_ns", []))
                    print(f"screenshot_rerun_web: {n}/{expected} samples of {h_path}",
                          file=sys.stderr)
                browser.call("Emulation.setDeviceMetricsOverride", width=args.width,
                             height=args.height, deviceScaleFactor=1, mobile=False)
                time.sleep(15.0)  # redraw at the new size
                args.out.parent.mkdir(parents=True, exist_ok=True)
                args.out.write_bytes(browser.screenshot())
            print(f"screenshot_rerun_web: wrote {args.out}", file=sys.stderr)
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    proc.kill()
    return 0


if __name__ == "__main__":
    sys.exit(main())
