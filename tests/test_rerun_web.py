"""``--rerun-web``: Rerun's gRPC server and web viewer, checked in a real (headless) browser.

The browser test flies a short mission live (``--realtime``) with ``--rerun-web``,
opens the printed page in headless Chromium, and checks on the page that the viewer
has flywing's entities: the recording the viewer itself holds
(``WebHandle.save_recording()``), read back with the Rerun SDK, and the screenshot's
pixels in the controller's colour against those of an empty viewer.  The screenshot
is kept under ``runs/test-artifacts/`` (path printed).  Then the browser is closed
mid-flight and the flight must go on to its end.

Chromium is Debian's ``chromium``, installed here with apt-get where it is missing;
the test is skipped, with the reason, only where it cannot be installed.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import queue
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

from autopilot.app.cli import main
from autopilot.output.sinks.rerun_sink import _PALETTE, RerunSink, path_segment, series_path
from autopilot.output.sinks.web import DEFAULT_WEB_PORT, WebAddress, _proc_address, viewer_peers

REPO = Path(__file__).resolve().parent.parent
ARTIFACTS = REPO / "runs" / "test-artifacts"
#: Simulated seconds of the browser test's flight (flown --realtime; ended by the test).
FLIGHT_S = 600.0

SHORT = """
[mission]
name = "web"
duration_s = {duration}
controllers = ["ccntsm-hsmo"]
[reference]
kind = "paper"
[[wind]]
kind = "sine"
amplitude_mps = 3.0
"""


def _mission(tmp_path: Path, duration_s: float) -> Path:
    path = tmp_path / "web.toml"
    path.write_text(SHORT.format(duration=duration_s), encoding="utf-8")
    return path


def _listening_on(port: int) -> set[str]:
    """Local addresses listening on TCP ``port`` (from /proc/net/tcp: state 0A)."""
    found: set[str] = set()
    for table in (Path("/proc/net/tcp"), Path("/proc/net/tcp6")):
        if not table.exists():
            continue
        for line in table.read_text().splitlines()[1:]:
            fields = line.split()
            ip_hex, port_hex = fields[1].rsplit(":", 1)
            if fields[3] == "0A" and int(port_hex, 16) == port:
                found.add(_proc_address(ip_hex))
    return found


# -- the address ------------------------------------------------------------------------------


@pytest.mark.parametrize(("text", "host", "web", "grpc"), [
    (None, "127.0.0.1", DEFAULT_WEB_PORT, DEFAULT_WEB_PORT + 1),
    ("", "127.0.0.1", 9090, 9091),
    ("8000", "127.0.0.1", 8000, 8001),
    (":8000", "127.0.0.1", 8000, 8001),
    ("0.0.0.0:8000", "0.0.0.0", 8000, 8001),
    ("localhost:8000", "127.0.0.1", 8000, 8001),
    ("[::1]:8000", "::1", 8000, 8001),
    ("127.0.0.1:0", "127.0.0.1", 0, 0),
])
def test_address_forms(text: str | None, host: str, web: int, grpc: int) -> None:
    a = WebAddress.parse(text)
    assert (a.host, a.web_port, a.grpc_port) == (host, web, grpc)


@pytest.mark.parametrize(("text", "message"), [
    ("abc", "is not a number"),
    ("65535", "[1, 65534]"),
    ("-3", "[1, 65534]"),
    ("127.0.0.1:x", "is not a number"),
    ("no-such-host.invalid:9090", "cannot resolve"),
    ("[::1", "expected"),
])
def test_bad_addresses_are_one_line_errors(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)) as err:
        WebAddress.parse(text)
    assert "\n" not in str(err.value) and "--rerun-web" in str(err.value)


def test_the_page_url_points_the_viewer_at_the_grpc_server() -> None:
    a = WebAddress("127.0.0.1", 9090, 9091)
    assert a.grpc_url == "rerun+http://127.0.0.1:9091/proxy"
    assert a.viewer_url == "http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9091%2Fproxy"
    wild = WebAddress("0.0.0.0", 9090, 9091)  # a browser elsewhere needs the machine's name
    assert wild.url_host == socket.gethostname()
    assert WebAddress("::1", 9090, 9091).grpc_url == "rerun+http://[::1]:9091/proxy"


def test_proc_net_tcp_addresses() -> None:
    assert _proc_address("0100007F") == "127.0.0.1"
    assert _proc_address("00000000000000000000000001000000") == "::1"
    assert _proc_address("0000000000000000FFFF00000100007F") == "127.0.0.1"


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads /proc/net/tcp (Linux)")
def test_connections_of_given_processes_are_not_counted_as_browsers() -> None:
    """A fleet's vehicles stream to the gRPC server: their connections are not browsers."""
    from autopilot.output.sinks.web import viewer_peers

    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        port = server.getsockname()[1]
        child = subprocess.Popen(
            [sys.executable, "-c", "import socket, sys, time; s = socket.create_connection("
             f"('127.0.0.1', {port})); print('up', flush=True); sys.stdin.read()"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        try:
            assert child.stdout is not None and child.stdout.readline() == "up\n"
            accepted = [server.accept()[0]]
            assert viewer_peers(port) == {"127.0.0.1"}
            assert viewer_peers(port, [child.pid]) == set()
            with socket.create_connection(("127.0.0.1", port)):  # a browser, say
                accepted.append(server.accept()[0])
                assert viewer_peers(port, [child.pid]) == {"127.0.0.1"}
        finally:
            assert child.stdin is not None
            child.stdin.close()
            child.wait(timeout=10)
            for a in accepted:
                a.close()


# -- serving, without a browser -------------------------------------------------------------


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads /proc/net/tcp (Linux)")
def test_serves_the_viewer_and_grpc_on_loopback_only_and_stops_cleanly() -> None:
    sink = RerunSink("serve", "127.0.0.1:0")
    assert sink.web is not None and sink.url is not None
    a = sink.web.address
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{a.web_port}/", timeout=10) as r:
            page = r.read().decode()
        assert "<title>Rerun Viewer</title>" in page
        assert "re_viewer.js" in page
        # Bound to the loopback address only, as the MAVLink endpoints are by default.
        assert _listening_on(a.web_port) == {"127.0.0.1"}
        assert _listening_on(a.grpc_port) == {"127.0.0.1"}
        assert sink.url == a.viewer_url
        sink.begin("ccntsm-hsmo", {"mission": "t"})
        for i in range(200):
            sink.log_tick({"t_s": i * 0.01, "h_m": 20.0 + i * 0.01})
        sink.end()
        t0 = time.monotonic()
        sink.linger(0.3)  # serves for that long, then returns
        assert 0.25 <= time.monotonic() - t0 < 5.0
        assert viewer_peers(a.grpc_port) == set()  # nobody watching
    finally:
        sink.close()
    time.sleep(0.2)
    assert _listening_on(a.web_port) == set()
    assert _listening_on(a.grpc_port) == set()


def test_wall_time_chunks_of_a_served_flight_wait_for_what_the_last_one_cost(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A chunk costs the same whatever its rows: after one that took 0.1 s the next
    wall-time chunk waits 50 × 0.1 s = 5 s, not SERVE_FLUSH_S (a clock of the test's)."""
    from autopilot.output.sinks import rerun_sink as rs

    now = [1000.0]
    monkeypatch.setattr(rs.time, "monotonic", lambda: now[0])
    sink = RerunSink("serve", "127.0.0.1:0", decimate_hz=None, chunk_rows=10**6)
    try:
        send_world = sink._send_world

        def slow_world(*args: object) -> None:  # the chunk "takes" 0.1 s
            send_world(*args)  # type: ignore[arg-type]
            now[0] += 0.1

        monkeypatch.setattr(sink, "_send_world", slow_world)
        sink.begin("ccntsm-hsmo", {"mission": "t"})
        flight = sink._current
        assert flight is not None

        def tick(at_s: float, t_s: float) -> int:
            now[0] = at_s
            sink.log_tick({"t_s": t_s, "h_m": 20.0})
            return len(flight.rows)

        assert tick(1000.4, 0.0) == 1  # 0.4 s after begin: kept
        assert tick(1000.6, 0.1) == 0  # 0.6 s: out, as before (taking until 1000.7)
        assert sink._flush_after_s == pytest.approx(rs.SERVE_FLUSH_COST_FACTOR * 0.1)
        assert tick(1001.3, 0.2) == 1  # 0.6 s after that chunk: kept now
        assert tick(1005.6, 0.3) == 2  # 4.9 s after it: still kept
        assert tick(1005.8, 0.4) == 0  # 5.1 s: out
        sink.end()
    finally:
        sink.close()


def test_a_port_in_use_is_a_usage_error_before_the_flight(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mission = _mission(tmp_path, 1.0)
    for taken in (0, 1):  # the web viewer's port, then the gRPC server's (PORT + 1)
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            s.listen()
            port = s.getsockname()[1] - taken
            out = tmp_path / f"out{taken}"
            rc = main(["fly", str(mission), "--out", str(out), "--no-plots",
                       "--rerun-web", str(port), "--rerun-web-linger", "0"])
        err = capsys.readouterr().err.strip()
        assert rc == 2
        assert len(err.splitlines()) == 1, err
        assert "already in use" in err and str(port + taken) in err
        assert not out.exists()  # nothing flown, nothing written


def test_an_address_not_of_this_machine_is_a_usage_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mission = _mission(tmp_path, 1.0)
    # 192.0.2.1 is TEST-NET-1 (RFC 5737): never an address of this machine.
    rc = main(["fly", str(mission), "--out", str(tmp_path / "o"), "--no-plots",
               "--rerun-web", "192.0.2.1:9090"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err.splitlines() == [err] and "not an address of this machine" in err


@pytest.mark.parametrize(("args", "message"), [
    (["--rerun-web-linger", "5"], "--rerun-web-linger needs --rerun-web"),
    (["--rerun-web", "127.0.0.1:0", "--rerun-web-linger", "-1"], "must be ≥ 0 s"),
    (["--rerun-web", "127.0.0.1:0", "--rerun-web-linger", "nan"], "must be ≥ 0 s"),
])
def test_bad_linger_is_a_usage_error(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     args: list[str], message: str) -> None:
    mission = _mission(tmp_path, 1.0)
    for command in (["fly", str(mission), "--out", str(tmp_path / "o"), "--no-plots"],
                    ["serve", str(mission), "--duration", "1", "--tlog",
                     str(tmp_path / "s.tlog")]):
        rc = main([*command, *args])
        err = capsys.readouterr().err.strip()
        assert rc == 2, err
        assert message in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "o").exists() and not (tmp_path / "s.tlog").exists()


def test_serve_with_rerun_web_prints_the_page_and_ends(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        gcs.bind(("127.0.0.1", 0))
        rc = main(["serve", str(_mission(tmp_path, 5.0)), "--duration", "0.5", "--speed", "5",
                   "--mavlink", f"udpout:127.0.0.1:{gcs.getsockname()[1]}",
                   "--tlog", str(tmp_path / "s.tlog"), "--rerun-web", "127.0.0.1:0",
                   "--rerun-web-linger", "0.2"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert re.search(r"watch in a browser: http://127\.0\.0\.1:\d+/\?url=rerun%2Bhttp", err), err
    assert "still serving it at http://127.0.0.1:" in err  # --duration ended it: it lingers


# -- in a real browser --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def chromium() -> str:
    """Debian's Chromium: found, or installed with apt-get; else the test is skipped."""
    from tools.chromium import find_chromium

    found = find_chromium()
    if found:
        return found
    if not shutil.which("apt-get"):
        pytest.skip("Chromium is not installed and there is no apt-get to install it with")
    sudo: list[str] = []
    if os.geteuid() != 0:
        if not shutil.which("sudo"):
            pytest.skip("Chromium is not installed, and installing it needs root (no sudo)")
        sudo = ["sudo", "-n"]
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    why = ""
    for attempt in ([], ["update"]):
        if attempt:
            subprocess.run([*sudo, "apt-get", "update"], env=env, capture_output=True,
                           timeout=600, check=False)
        done = subprocess.run([*sudo, "apt-get", "install", "-y", "--no-install-recommends",
                               "chromium"], env=env, capture_output=True, text=True,
                              timeout=1200, check=False)
        found = find_chromium()
        if found:
            return found
        why = ((done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"])[0]
    pytest.skip(f"Chromium is not installed and apt-get could not install it: {why}")


class _Lines:
    """A child's stderr, line by line, read in a thread (kept, and queued for waiting)."""

    def __init__(self, stream: object) -> None:
        self.lines: list[str] = []
        self._q: queue.Queue[str] = queue.Queue()
        self._t = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._t.start()

    def _read(self, stream: object) -> None:
        for line in stream:  # type: ignore[attr-defined]
            self.lines.append(line.rstrip("\n"))
            self._q.put(line)

    def wait_for(self, pattern: str, timeout_s: float) -> re.Match[str]:
        for line in self.lines:
            if (m := re.search(pattern, line)) is not None:
                return m
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self._q.get(timeout=0.2)
            except queue.Empty:
                continue
            if (m := re.search(pattern, line)) is not None:
                return m
        raise AssertionError(f"no line matching {pattern!r} in {timeout_s} s:\n"
                             + "\n".join(self.lines[-20:]))


@pytest.fixture
def live_flight(tmp_path: Path) -> Iterator[tuple[subprocess.Popen[str], _Lines, Path]]:
    """``flywing fly --realtime --rerun-web 127.0.0.1:0`` of a long mission, in a child.

    Long (:data:`FLIGHT_S`), so that the browser, on two shared cores and drawing on the
    CPU, can start, load and be closed while the wing is still flying, however slow it
    is; the test ends the flight with Ctrl-C when it has seen what it needs.
    """
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "autopilot.app.cli", "fly", str(_mission(tmp_path, FLIGHT_S)),
         "--out", str(out), "--no-plots", "--realtime", "--log-rate", "50",
         "--rerun-web", "127.0.0.1:0"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_CHILD_ENV,
        preexec_fn=_ctrl_c_default)
    err = _Lines(proc.stderr)
    try:
        yield proc, err, out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _last_t_s(csv_path: Path) -> float:
    """The simulated time of the last whole row of a flight's CSV so far (s)."""
    lines = csv_path.read_text().splitlines()
    for line in reversed(lines[1:]):
        with contextlib.suppress(ValueError):
            if line.count(",") == lines[0].count(","):
                return float(line.split(",")[0])
    return -1.0


@pytest.mark.slow
def test_the_web_viewer_shows_the_flight_in_a_browser_and_the_flight_survives_it_closing(
        chromium: str, live_flight: tuple[subprocess.Popen[str], _Lines, Path],
        tmp_path: Path) -> None:
    from test_rerun_sink import read_rrd

    from tools.chromium import HeadlessChromium, colour_pixels, viewer_ready, viewer_recording

    proc, err, out = live_flight
    url = err.wait_for(r"watch in a browser: (http://\S+)", 120).group(1)
    base = url.split("?", 1)[0]
    seg = path_segment("ccntsm-hsmo")
    h_path = series_path(seg, "h_m")
    colour = _PALETTE[0]  # the first controller's
    rrd = tmp_path / "in_browser.rrd"
    # Small, because the viewer takes in data between frames and each frame is drawn on the CPU.
    with HeadlessChromium(chromium, width=960, height=600) as browser:
        # An empty viewer: the same page, no recording.
        browser.navigate(base)
        _wait(lambda: viewer_ready(browser), 180, "the empty web viewer to start")
        time.sleep(2.0)
        empty = browser.screenshot()

        browser.navigate(url)
        _wait(lambda: viewer_ready(browser), 180, "the web viewer to start")
        err.wait_for(r"web viewer: a browser at 127\.0\.0\.1 connected", 60)

        def loaded() -> bool:
            data = viewer_recording(browser)
            if not data:
                return False
            rrd.write_bytes(data)
            try:
                temporal, static = read_rrd(rrd)
            except (RuntimeError, ValueError):  # nothing of the recording yet
                return False
            return (len(temporal.get(h_path, {}).get("t_ns", [])) >= 100
                    and f"/{seg}/world/aircraft" in static)

        _wait(loaded, 240, f"the viewer to hold 100 samples of {h_path}")
        temporal, static = read_rrd(rrd)
        # flywing's entities, in the viewer: the series, the 3-D world, the flight's meta.
        for key in ("h_ref_m", "e_h_m", "v_mps", "elevator_cmd_rad"):
            assert series_path(seg, key) in temporal, key
        assert f"/{seg}/world/aircraft" in temporal and f"/{seg}/meta" in static
        samples = temporal[h_path]["t_ns"]
        assert all(b > a for a, b in itertools.pairwise(samples))
        assert samples[0] == 0 and samples[1] == 20_000_000  # 50 Hz from t = 0

        time.sleep(3.0)  # let it draw what arrived
        shot = browser.screenshot()
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        (ARTIFACTS / "rerun_web.png").write_bytes(shot)
        (ARTIFACTS / "rerun_web_empty.png").write_bytes(empty)
        print(f"screenshots: {ARTIFACTS / 'rerun_web.png'} (empty viewer: "
              f"{ARTIFACTS / 'rerun_web_empty.png'})")
        drawn, blank = colour_pixels(shot, colour), colour_pixels(empty, colour)
        # Plot lines, legend dots and the wing in the controller's colour: thousands of
        # pixels; the empty viewer has (almost) none of that colour.
        assert drawn >= 1000, (drawn, blank)
        assert drawn >= 20 * max(blank, 1), (drawn, blank)
    # The browser is gone, mid-flight: the flight goes on.
    err.wait_for(r"the browser at 127\.0\.0\.1 disconnected; the flight goes on", 60)
    csv_path = out / "ccntsm-hsmo" / "timeseries.csv"
    t_gone = _last_t_s(csv_path)
    _wait(lambda: _last_t_s(csv_path) >= t_gone + 2.0, 60, "the flight to fly on")
    assert proc.poll() is None
    assert not any("the flight is over" in line for line in err.lines)
    _interrupt(proc, err)
    assert proc.returncode == 130, "\n".join(err.lines[-20:])  # Ctrl-C mid-flight


@pytest.mark.skipif(os.name != "posix", reason="sends SIGINT")
def test_fly_keeps_serving_after_the_flight_until_ctrl_c(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "autopilot.app.cli", "fly", str(_mission(tmp_path, 1.0)),
         "--out", str(out), "--no-plots", "--rerun-web", "127.0.0.1:0"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_CHILD_ENV,
        preexec_fn=_ctrl_c_default)
    err = _Lines(proc.stderr)
    try:
        page = err.wait_for(r"still serving it at (http://[^/]+/)\S* Ctrl-C stops$", 180)
        assert (out / "comparison.md").exists()  # results are written before it lingers
        time.sleep(1.0)
        with urllib.request.urlopen(page.group(1), timeout=10) as r:  # still served
            assert "<title>Rerun Viewer</title>" in r.read().decode()
        assert proc.poll() is None
        stdout = _interrupt(proc, err)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, "\n".join(err.lines)
    assert "results in" in stdout and not any("Traceback" in ln for ln in err.lines)


#: A child flywing's environment: this package on the path; Python's fault handler on, so
#: that a child that does not end is made to print every thread's stack (``_interrupt``).
_CHILD_ENV = {**os.environ, "PYTHONPATH": str(REPO), "PYTHONFAULTHANDLER": "1"}


def _ctrl_c_default() -> None:
    """In the child, before flywing starts: SIGINT's default disposition, so that Python
    turns Ctrl-C into KeyboardInterrupt.  A command a non-interactive shell starts in the
    background (``cmd &``: a CI runner's job, ``nohup … &``) ignores SIGINT, and so do its
    children — a flywing inheriting that would never see the test's Ctrl-C (as a user's
    background job rightly does not see the terminal's)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _interrupt(proc: subprocess.Popen[str], err: _Lines, timeout_s: float = 60.0) -> str:
    """Ctrl-C to a child flywing; its stdout once it has ended.  A child that has not ended
    within ``timeout_s`` fails the test with its stderr, where SIGABRT had it print every
    thread's stack (or, if it did end, says that its pipes are still held open)."""
    proc.send_signal(signal.SIGINT)
    try:
        stdout, _ = proc.communicate(timeout=timeout_s)
        return stdout or ""
    except subprocess.TimeoutExpired:
        alive = proc.poll() is None
        if alive:
            proc.send_signal(signal.SIGABRT)
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=10.0)
            time.sleep(1.0)  # the stacks reach err's reader
        state = ("was still running (its stacks at SIGABRT below)" if alive else
                 f"had exited ({proc.returncode}) but something held its pipes open")
        pytest.fail(f"flywing had not ended {timeout_s:g} s after Ctrl-C: it {state}; its "
                    "stderr ends:\n" + "\n".join(err.lines[-120:]))


def _wait(check: object, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if check():  # type: ignore[operator]
            return
        time.sleep(0.5)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
