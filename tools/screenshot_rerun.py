"""Screenshot a flywing recording in the real Rerun viewer, with no display and no GPU.

    python tools/screenshot_rerun.py                       # fly missions/paper.toml, then shoot
    python tools/screenshot_rerun.py --rrd /tmp/paper.rrd  # shoot an existing recording
    python tools/screenshot_rerun.py --rrd r.rrd --tab "Fig. 5 · altitude observer" --out x.png

It starts the viewer that ships in the rerun-sdk wheel as ``rerun --headless``
(an offscreen window, so no X server or Xvfb), bound to 127.0.0.1 on a free
port, and drives it through ``rerun.experimental.ViewerClient``: open the
recording, wait until it has loaded, park the time cursor at the end of the
flight (paused), fold away whichever of the blueprint, selection and time
panels the recording's blueprint leaves open, let the chunks that the plots
ask for arrive, and save the whole window as a PNG.  At the end, because the
3-D view then shows the whole trail; the plots show the whole flight at any
cursor (the sink's blueprint gives them an unbounded x range).  The
viewer is killed when the script ends, whatever happens; a hard deadline
(``--timeout-s``) bounds the whole run.

Needs, besides the project's own dependencies (rerun-sdk 0.41, which brings
the viewer binary; Pillow, which matplotlib brings):

* a Vulkan driver that renders on the CPU: Mesa's lavapipe, Debian packages
  ``mesa-vulkan-drivers`` and ``libvulkan1``
  (``apt-get install -y mesa-vulkan-drivers libvulkan1``).  The script points
  ``VK_ICD_FILENAMES`` at lavapipe when it finds it and that variable is unset.

The README's ``docs/img/rerun_paper.png`` is this script's output with its
defaults (1600x1000 logical points, the blueprint's first tab, Fig. 2 ·
tracking, cursor at the end, 65 s).  Expect
about a minute for the flight and about half a minute for the viewer on two
loaded cores.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from types import FrameType
from typing import Any

REPO = Path(__file__).resolve().parent.parent
TIMELINE = "sim_time"
LAVAPIPE_ICDS = sorted(Path("/usr/share/vulkan/icd.d").glob("lvp_icd*.json"))
#: A blank or failed frame has a handful of colours; a rendered viewer has thousands.
MIN_COLOURS = 200


class ScreenshotError(RuntimeError):
    """The viewer could not be started, could not load the recording, or drew nothing."""


def parse_size(text: str) -> tuple[int, int]:
    """``"1600x1000"`` → (1600, 1000), in the viewer's logical points."""
    try:
        w_str, h_str = text.lower().split("x")
        w, h = int(w_str), int(h_str)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--size must look like 1600x1000; got {text!r}"
        ) from None
    if not (320 <= w <= 7680 and 240 <= h <= 4320):
        raise argparse.ArgumentTypeError(
            f"--size must be within 320x240 and 7680x4320; got {text!r}"
        )
    return w, h


def free_loopback_port() -> int:
    """A TCP port that is free on 127.0.0.1 right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for_port(port: int, proc: subprocess.Popen[bytes], deadline: float, log: Path) -> None:
    """Block until the viewer accepts connections on 127.0.0.1:``port``."""
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise ScreenshotError(
                f"the viewer exited with code {proc.returncode} before listening; "
                f"its log ({log}) ends with:\n{tail(log)}"
            )
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.5):
            return
        time.sleep(0.25)
    raise ScreenshotError(f"the viewer did not listen on 127.0.0.1:{port} in time:\n{tail(log)}")


def tail(path: Path, lines: int = 15) -> str:
    """The last ``lines`` lines of a log file (empty if there is none)."""
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


def fly_paper(workdir: Path) -> Path:
    """Fly missions/paper.toml with all four controllers into ``workdir``; the .rrd's path."""
    rrd = workdir / "paper.rrd"
    cmd = [sys.executable, "-m", "autopilot.app.cli", "fly", "missions/paper.toml",
           "--controller", "all", "--out", str(workdir / "run"), "--no-plots", "--rrd", str(rrd)]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    print("flying:", " ".join(cmd), flush=True)
    subprocess.run(cmd, cwd=REPO, env=env, check=True, stdout=subprocess.DEVNULL)
    return rrd


@contextlib.contextmanager
def headless_viewer(size: tuple[int, int], workdir: Path, deadline: float) -> Iterator[str]:
    """Run ``rerun --headless`` on a free loopback port; yield its proxy URL; kill it after."""
    rerun_bin = Path(sys.executable).with_name("rerun")
    if not rerun_bin.exists():
        raise ScreenshotError(f"no rerun viewer next to {sys.executable}: pip install rerun-sdk")
    env = dict(os.environ)
    if "VK_ICD_FILENAMES" not in env:
        if not LAVAPIPE_ICDS:
            raise ScreenshotError(
                "no software Vulkan driver (lavapipe) found under /usr/share/vulkan/icd.d: "
                "apt-get install -y mesa-vulkan-drivers libvulkan1"
            )
        env["VK_ICD_FILENAMES"] = str(LAVAPIPE_ICDS[0])
    runtime_dir = workdir / "xdg"
    runtime_dir.mkdir(mode=0o700, exist_ok=True)
    env.setdefault("XDG_RUNTIME_DIR", str(runtime_dir))
    port = free_loopback_port()
    log = workdir / "viewer.log"
    cmd = [str(rerun_bin), "--headless", "--bind", "127.0.0.1", "--port", str(port),
           "--window-size", f"{size[0]}x{size[1]}", "--hide-welcome-screen"]
    with log.open("wb") as log_file:
        proc = subprocess.Popen(cmd, env=env, stdout=log_file, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        wait_for_port(port, proc, deadline, log)
        yield f"rerun+http://127.0.0.1:{port}/proxy"
    finally:
        # `rerun` is a Python launcher for the real binary: signal the whole session.
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=10)
        with contextlib.suppress(ProcessLookupError):  # whatever is left of the session
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)


def panel_expanded(blueprint: dict[str, Any], panel: str) -> bool:
    """Whether ``/<panel>`` is open in a blueprint as ``get_blueprint`` reads it (default: open)."""
    archetypes = blueprint.get(f"/{panel}", {})  # PanelBlueprint, or TimePanelBlueprint
    states = [str(a.get("state", "")).lower() for a in archetypes.values() if isinstance(a, dict)]
    return not any(state in ("collapsed", "hidden") for state in states)


def select_tab(blueprint: dict[str, Any], tab: str) -> dict[str, Any]:
    """A copy of ``blueprint`` whose Tabs container shows the tab named ``tab``."""
    names = {  # a tab is a container or a single view
        key.lstrip("/"): archetype.get("display_name")
        for key, part in blueprint.items()
        for kind, archetype in part.items()
        if kind in ("ContainerBlueprint", "ViewBlueprint")
    }
    for key, part in blueprint.items():
        container = part.get("ContainerBlueprint", {})
        if container.get("container_kind") != "Tabs":
            continue
        for child in container.get("contents", []):
            if names.get(child) == tab:
                new = dict(blueprint)
                new[key] = {**part, "ContainerBlueprint": {**container, "active_tab": child}}
                return new
        known = [names.get(c) or c for c in container.get("contents", [])]
        raise ScreenshotError(f"no tab named {tab!r}; the tabs are {known}")
    raise ScreenshotError("the recording's blueprint has no Tabs container")


def shoot(url: str, rrd: Path, out: Path, *, time_s: float | None, tab: str | None,
          keep_panels: bool, settle_s: float, deadline: float) -> None:
    """Open ``rrd`` in the viewer at ``url``, arrange it, and save a screenshot to ``out``."""
    from rerun.experimental import ViewerClient

    client = ViewerClient.connect(url)
    client.open(str(rrd))
    while True:
        state = client.get_state()
        if not state.loading and state.recordings and state.recordings[0].timelines:
            break
        if time.monotonic() > deadline:
            raise ScreenshotError(f"the recording had not loaded in time: {state.loading}")
        time.sleep(0.5)
    recording = next(r for r in state.recordings if r.store_id == state.active_recording)
    timeline = next((t for t in recording.timelines if t.name == TIMELINE), None)
    if timeline is None or timeline.end is None:
        raise ScreenshotError(f"the recording has no data on the {TIMELINE!r} timeline")
    end_s = timeline.end * 1e-9
    start_s = (timeline.start or 0) * 1e-9
    cursor_s = end_s if time_s is None else time_s
    if not start_s <= cursor_s <= end_s:
        raise ScreenshotError(f"--time-s {cursor_s} is outside the recording, "
                              f"{start_s:g} to {end_s:g} s")
    client.set_time(TIMELINE, duration=cursor_s, play_state="paused")

    blueprint = client.get_blueprint(store_id=recording.store_id).blueprint
    if tab is not None:
        client.set_blueprint(select_tab(blueprint, tab), store_id=recording.store_id)
    if not keep_panels:
        for panel, command in (("blueprint_panel", "ui.toggle_blueprint_panel"),
                               ("selection_panel", "ui.toggle_selection_panel"),
                               ("time_panel", "recording.toggle_time_panel")):
            if panel_expanded(blueprint, panel):
                client.run_command(command)
    # Chunks are fetched when a view asks for them: give the plots time to fill.
    time.sleep(max(0.0, min(settle_s, deadline - time.monotonic())))
    for view in client.get_state().views:
        for report in view.reports:
            print(f"view {view.name!r}: {report.severity}: {report.summary}", file=sys.stderr)
    out.parent.mkdir(parents=True, exist_ok=True)
    client.save_screenshot(str(out.resolve()))
    print(f"cursor at {cursor_s:.3f} s of {end_s:.3f} s", flush=True)


def check_and_shrink(png: Path, max_bytes: int) -> None:
    """Refuse a blank frame; re-encode (then halve) the PNG until it is under ``max_bytes``."""
    from PIL import Image

    with Image.open(png) as img:
        colours = img.convert("RGB").getcolors(maxcolors=1 << 24)
        n_colours = len(colours) if colours is not None else 1 << 24
        if n_colours < MIN_COLOURS:
            raise ScreenshotError(
                f"{png} has only {n_colours} colours: the viewer drew nothing (blank frame)"
            )
        image = img.convert("RGB")
    while png.stat().st_size > max_bytes:
        if image.width < 800:
            raise ScreenshotError(f"{png} stays over {max_bytes} bytes even at {image.size}")
        smaller = (image.width * 3 // 4, image.height * 3 // 4)
        image = image.resize(smaller, Image.Resampling.LANCZOS)
        image.save(png, optimize=True)
    with Image.open(png) as img:
        print(f"{png}: {img.width}x{img.height}, {png.stat().st_size} bytes, "
              f"{n_colours} colours", flush=True)


def _on_alarm(signum: int, frame: FrameType | None) -> None:
    raise ScreenshotError("hard deadline (--timeout-s) reached")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rrd", type=Path, help="recording to show (default: fly missions/paper.toml)")
    ap.add_argument("--out", type=Path, default=REPO / "docs/img/rerun_paper.png",
                    help="PNG to write (default: docs/img/rerun_paper.png)")
    ap.add_argument("--size", type=parse_size, default=(1600, 1000),
                    help="viewer window in logical points, WxH (default 1600x1000)")
    ap.add_argument("--time-s", type=float, help="time cursor, s of sim_time (default: the end)")
    ap.add_argument("--tab", help="show this tab of the blueprint (default: the blueprint's own)")
    ap.add_argument("--keep-panels", action="store_true",
                    help="keep the blueprint, selection and time panels open")
    ap.add_argument("--settle-s", type=float, default=15.0,
                    help="wait this long for the plots' data before shooting (s, default 15)")
    ap.add_argument("--max-bytes", type=int, default=1_000_000,
                    help="downscale the PNG until it is smaller than this (default 1 MB)")
    ap.add_argument("--timeout-s", type=float, default=240.0,
                    help="hard limit on the viewer part of the run (s, default 240)")
    args = ap.parse_args(argv)
    if args.settle_s < 0 or args.timeout_s <= 0 or args.max_bytes <= 0:
        ap.error("--settle-s must be >= 0, --timeout-s and --max-bytes > 0")

    with tempfile.TemporaryDirectory(prefix="flywing-shot-") as tmp:
        workdir = Path(tmp)
        rrd = args.rrd if args.rrd is not None else fly_paper(workdir)
        if not rrd.is_file():
            raise SystemExit(f"--rrd {rrd}: no such file")
        signal.signal(signal.SIGALRM, _on_alarm)
        signal.alarm(int(args.timeout_s) + 30)  # the last resort, past the polite deadline
        deadline = time.monotonic() + args.timeout_s
        try:
            with headless_viewer(args.size, workdir, deadline) as url:
                shoot(url, rrd.resolve(), args.out, time_s=args.time_s, tab=args.tab,
                      keep_panels=args.keep_panels, settle_s=args.settle_s,
                      deadline=deadline)
        except ScreenshotError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        finally:
            signal.alarm(0)
    try:
        check_and_shrink(args.out, args.max_bytes)
    except ScreenshotError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
