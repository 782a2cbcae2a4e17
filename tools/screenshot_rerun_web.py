"""Screenshot a served flywing flight in Rerun's web viewer, in headless Chromium.

    flywing fly missions/paper.toml --controller all --no-plots \\
        --rerun-web 127.0.0.1:9290 --rerun-web-linger 3000 &
    python tools/screenshot_rerun_web.py --url 'http://127.0.0.1:9290/?url=...' \\
        --out docs/img/rerun_web.png

It opens the page ``flywing`` printed (``watch in a browser: …``), waits for the viewer
to start (its own readiness signal, ``window._handle``), then polls the recording the
viewer holds (``WebHandle.save_recording()``, read back with the Rerun SDK) until every
controller's altitude series reaches ``--until-s`` (default: 65 s, the paper mission's
end), lets it draw, and saves the page as a PNG.  It checks the picture before saving:
each controller's colour must cover ``--min-pixels`` pixels (plot lines, legend and
wing), or it fails without writing the file.

Start it once the flight has ended (the server then holds the whole recording and the
viewer takes it in at once): streamed live, the CPU-drawn viewer takes in data between
frames and falls behind the flight on loaded cores.  Needs Debian's ``chromium`` and
``websocket-client`` (see :mod:`tools.chromium`).  Errors are one line, exit status 1;
usage errors exit 2.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from tools.chromium import (  # noqa: E402
    ChromiumError,
    HeadlessChromium,
    colour_pixels,
    find_chromium,
    viewer_ready,
    viewer_recording,
)


def _last_altitude_s(rrd: Path, paths: dict[str, str]) -> dict[str, float]:
    """The last sample time (s) of each controller's altitude series in an RRD file."""
    from rerun.chunk import RrdReader

    last = dict.fromkeys(paths, -1.0)
    by_path = {p: c for c, p in paths.items()}
    for chunk in RrdReader(rrd).stream():
        c = by_path.get(chunk.entity_path)
        if c is None or chunk.is_static or "sim_time" not in chunk.timeline_names:
            continue
        t = chunk.to_record_batch().column("sim_time").cast("int64").to_pylist()
        if t:
            last[c] = max(last[c], max(t) / 1e9)
    return last


def shoot(url: str, out: Path, controllers: list[str], until_s: float, size: tuple[int, int],
          timeout_s: float, min_pixels: int, poll_s: float = 180.0) -> dict[str, int]:
    """Open ``url``, wait for the whole flight, check and save the screenshot; each
    controller's pixel count."""
    from autopilot.output.sinks.rerun_sink import _PALETTE, path_segment, series_path

    exe = find_chromium()
    if exe is None:
        raise ChromiumError("no chromium on PATH (apt-get install -y chromium)")
    paths = {c: series_path(path_segment(c), "h_m") for c in controllers}
    deadline = time.monotonic() + timeout_s

    def wait(what: str, ok: object, poll_s: float) -> None:
        while not ok():  # type: ignore[operator]
            if time.monotonic() > deadline:
                raise ChromiumError(f"timed out after {timeout_s:.0f} s waiting for {what}")
            time.sleep(poll_s)

    from websocket import WebSocketTimeoutException

    with HeadlessChromium(exe, width=size[0], height=size[1], call_timeout_s=1500.0) as browser, \
            tempfile.TemporaryDirectory(prefix="flywing-shot-") as tmp:
        browser.navigate(url)
        wait("the web viewer to start", lambda: viewer_ready(browser), 2.0)
        rrd = Path(tmp) / "in_browser.rrd"
        last: dict[str, float] = {}

        def loaded() -> bool:
            nonlocal last
            try:  # one request at a time: each copies the whole recording in the page
                data = viewer_recording(browser)
            except WebSocketTimeoutException:
                raise ChromiumError("the viewer did not answer within 1500 s") from None
            if not data:
                return False
            rrd.write_bytes(data)
            try:
                last = _last_altitude_s(rrd, paths)
            except (RuntimeError, ValueError):
                return False
            print("viewer holds: " + ", ".join(f"{c} {t:.1f} s" for c, t in last.items()),
                  file=sys.stderr, flush=True)
            return all(t >= until_s - 0.05 for t in last.values())

        wait(f"every controller's altitude up to {until_s:g} s", loaded, poll_s)
        time.sleep(10.0)  # let it draw what arrived
        shot = browser.screenshot()
    # the sink colours the flights in the order they begin
    counts = {c: colour_pixels(shot, _PALETTE[i % len(_PALETTE)])
              for i, c in enumerate(controllers)}
    thin = {c: n for c, n in counts.items() if n < min_pixels}
    if thin:
        raise ChromiumError(f"too few pixels drawn in a controller's colour: {thin}")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(shot)
    return counts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", required=True, help="the page flywing printed")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "img" / "rerun_web.png")
    ap.add_argument("--controllers", default="ccntsm-hsmo,ccntsm-eso,cndi-hsmo,cndi-eso,tecs",
                    help="comma-separated, in the order flown (default: the paper mission's)")
    ap.add_argument("--until-s", type=float, default=65.0)
    ap.add_argument("--size", default="1600x1000", help="WIDTHxHEIGHT in CSS pixels")
    ap.add_argument("--timeout-s", type=float, default=1800.0)
    ap.add_argument("--min-pixels", type=int, default=300)
    ap.add_argument("--poll-s", type=float, default=180.0,
                    help="seconds between looks at what the viewer holds (each look copies "
                         "the whole recording in the page and slows its loading)")
    args = ap.parse_args(argv)
    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        ap.error(f"--size must look like 1600x1000; got {args.size!r}")
    names = [c for c in args.controllers.split(",") if c]
    if not names:
        ap.error("--controllers is empty")
    if not args.poll_s > 0 or not args.timeout_s > 0:
        ap.error("--poll-s and --timeout-s must be > 0")
    try:
        counts = shoot(args.url, args.out, names, args.until_s, (w, h), args.timeout_s,
                       args.min_pixels, args.poll_s)
    except ChromiumError as exc:
        print(f"screenshot_rerun_web: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {args.out} (pixels per controller's colour: {counts})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
