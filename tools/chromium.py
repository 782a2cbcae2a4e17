"""Drive headless Chromium over the DevTools protocol: open a page, evaluate JS, screenshot.

Used by ``tests/test_rerun_web.py`` (the web viewer, checked in a real browser, whose
screenshot is the README's).  Needs Debian's
``chromium`` (``apt-get install -y chromium``) and the ``websocket-client`` package (a dev
extra).  Only the handful of protocol calls the test needs are here.

Chromium is started with the flags this closed network needs (no background
networking, component updates, sync or QUIC: without them it stalls), in a fresh
profile, with ``--remote-debugging-port=0``; the port it picks is read from the
profile's ``DevToolsActivePort`` file.  The Rerun web viewer draws with WebGL or
WebGPU from wasm; with no GPU, Chromium's software rasteriser SwiftShader draws it
(``--use-angle=swiftshader --enable-unsafe-swiftshader``).
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

#: Flags without which Chromium hangs or fails on a machine with no network and no GPU.
CHROMIUM_FLAGS: tuple[str, ...] = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    # A headless page counts as hidden: without these its timers and frames are throttled.
    "--disable-background-timer-throttling",
    "--disable-renderer-backgrounding",
    "--disable-backgrounding-occluded-windows",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
)


class ChromiumError(RuntimeError):
    """Chromium could not be started, or a DevTools call failed."""


def find_chromium() -> str | None:
    """The Chromium executable on PATH (Debian's ``chromium``), or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def _group_gone(pgid: int, within_s: float) -> bool:
    """Wait up to ``within_s`` for every process of group ``pgid`` to end; whether they did."""
    deadline = time.monotonic() + within_s
    while True:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:
            pass
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)


class HeadlessChromium:
    """One headless Chromium with one page, driven over the DevTools websocket."""

    def __init__(self, executable: str, width: int = 1600, height: int = 1000,
                 timeout_s: float = 30.0, call_timeout_s: float = 180.0) -> None:
        """Start Chromium (within ``timeout_s``); a protocol call may take ``call_timeout_s``.

        The viewer draws on the CPU: on two loaded cores one call can wait tens of
        seconds for the page's main thread.
        """
        import websocket  # websocket-client

        self._profile = tempfile.TemporaryDirectory(prefix="flywing-chromium-")
        self._log = open(Path(self._profile.name) / "chromium.log", "wb")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [executable, *CHROMIUM_FLAGS, f"--user-data-dir={self._profile.name}",
             f"--window-size={width},{height}", "--remote-debugging-port=0", "about:blank"],
            stdout=self._log, stderr=subprocess.STDOUT,
            start_new_session=True)  # its own process group: close() stops every helper
        port_file = Path(self._profile.name) / "DevToolsActivePort"
        deadline = time.monotonic() + timeout_s
        while not port_file.exists() or not port_file.read_text().strip():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise ChromiumError(f"Chromium did not start: {self.log_tail()}")
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
            pages = [t for t in json.load(r) if t.get("type") == "page"]
        if not pages:
            self.close()
            raise ChromiumError("Chromium has no page to drive")
        self._ws = websocket.create_connection(pages[0]["webSocketDebuggerUrl"],
                                               timeout=call_timeout_s,
                                               suppress_origin=True)
        self._next_id = 0
        # No Runtime.enable: the viewer logs thousands of debug lines, which would all come
        # over the websocket as events.
        self.call("Page.enable")
        self.call("Emulation.setDeviceMetricsOverride", width=width, height=height,
                  deviceScaleFactor=1, mobile=False)

    def log_tail(self, lines: int = 5) -> str:
        """The last lines Chromium wrote (for error messages)."""
        with contextlib.suppress(OSError, ValueError):
            self._log.flush()
            text = (Path(self._profile.name) / "chromium.log").read_text(errors="replace")
            return " | ".join(text.strip().splitlines()[-lines:])
        return ""

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        """Send one DevTools command and return its result (events on the way are dropped)."""
        self._next_id += 1
        msg_id = self._next_id
        self._ws.send(json.dumps({"id": msg_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self._ws.recv())
            if msg.get("id") == msg_id:
                if "error" in msg:
                    raise ChromiumError(f"{method}: {msg['error']}")
                result: dict[str, Any] = msg.get("result", {})
                return result

    def navigate(self, url: str) -> None:
        """Open ``url`` in the page."""
        self.call("Page.navigate", url=url)

    def evaluate(self, expression: str, await_promise: bool = False) -> Any:
        """The value of a JavaScript expression in the page (JSON-serialisable values)."""
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True,
                           awaitPromise=await_promise)
        if "exceptionDetails" in result:
            raise ChromiumError(f"{expression!r} threw: {result['exceptionDetails']}")
        return result.get("result", {}).get("value")

    def screenshot(self) -> bytes:
        """A PNG of the page as it is drawn now."""
        data = self.call("Page.captureScreenshot", format="png")["data"]
        return base64.b64decode(data)

    def close(self) -> None:
        """Stop Chromium and every process it started, then remove its profile.

        Chromium's renderer, GPU and network processes outlive the main one by a moment
        and may still write to the profile's cache: the profile is removed only once the
        whole process group is gone.
        """
        with contextlib.suppress(Exception):
            self._ws.close()
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGTERM)
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        if not _group_gone(self.proc.pid, within_s=10.0):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.proc.pid, signal.SIGKILL)
            # Whatever is left after this is a zombie (nothing reaps it in some containers),
            # and a zombie writes nothing.
            _group_gone(self.proc.pid, within_s=10.0)
        self._log.close()
        self._profile.cleanup()

    def __enter__(self) -> HeadlessChromium:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- the Rerun web viewer in that page ---------------------------------------------------------

#: The page's own readiness signal: ``index.html`` of the Rerun web viewer sets
#: ``window._handle`` (its ``WebHandle``) once the wasm app has started.
_READY_JS = ("typeof window._handle === 'object' && window._handle !== null "
             "&& !window._handle.has_panicked()")
_PANIC_JS = ("typeof window._handle === 'object' && window._handle !== null "
             "&& window._handle.has_panicked() ? window._handle.panic_message() : null")
#: The active recording as the viewer holds it (``WebHandle.save_recording()``, RRD bytes),
#: base64-encoded in the page; "" while it has none.
_RECORDING_JS = """(() => {
  let bytes;
  try { bytes = window._handle.save_recording(); } catch (e) { return ""; }
  let out = "";
  for (let i = 0; i < bytes.length; i += 0x8000) {
    out += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
  }
  return btoa(out);
})()"""


def viewer_ready(browser: HeadlessChromium) -> bool:
    """Whether the Rerun web viewer in the page has started (raises if it has crashed)."""
    panic = browser.evaluate(_PANIC_JS)
    if panic:
        raise ChromiumError(f"the Rerun web viewer crashed: {panic}")
    return bool(browser.evaluate(_READY_JS))


def viewer_recording(browser: HeadlessChromium) -> bytes:
    """The recording the viewer has received so far, as RRD bytes (b"" if none yet)."""
    return base64.b64decode(browser.evaluate(_RECORDING_JS) or "")


def colour_pixels(png: bytes, rgb: tuple[int, int, int], tolerance: int = 12) -> int:
    """How many pixels of a PNG are within ``tolerance`` (per channel) of ``rgb``."""
    import io

    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)
    close = np.all(np.abs(img - np.array(rgb, dtype=np.int16)) <= tolerance, axis=-1)
    return int(close.sum())
