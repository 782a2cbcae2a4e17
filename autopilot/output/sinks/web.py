"""Serve a recording to browsers: Rerun's gRPC server and its web viewer (``--rerun-web``).

Two listeners, both on one address (127.0.0.1 unless another is given, as for
the MAVLink endpoints):

* the **gRPC server** that holds the recording, in this process: rerun-sdk's
  ``GrpcServerSink(bind_ip, port)`` set as the recording's sink.  It buffers
  everything logged (up to :data:`SERVER_MEMORY_LIMIT`), so a browser opened
  late, or reloaded, still gets the whole flight;
* the **web viewer** (HTML, JS and wasm, about 45 MB, shipped inside the
  rerun-sdk wheel), from the ``rerun`` executable of the same wheel as
  ``rerun --serve-web --bind ADDR --web-viewer-port PORT <gRPC URL>``.  Not
  ``rr.serve_web_viewer``: in 0.41 that takes no address and always listens on
  0.0.0.0, i.e. on every network the machine is on.

The web viewer listens on PORT (default :data:`DEFAULT_WEB_PORT`), the gRPC
server on PORT + 1; PORT 0 lets the system pick both.  The page's URL carries
the gRPC server's (``?url=rerun+http://HOST:PORT+1/proxy``); the browser
fetches the viewer from one port and the data from the other.

Both ports are tried here, before anything starts, so that a port in use or an
address that is not this machine's is a one-line error before the flight.
Browsers connecting and disconnecting are noticed (Linux: from
``/proc/net/tcp``) and reported on stderr; the flight goes on either way.
"""

from __future__ import annotations

import contextlib
import errno
import ipaddress
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Final

#: The web viewer's port when ``--rerun-web`` is given without one (Rerun's own default).
DEFAULT_WEB_PORT: Final = 9090
#: The most the gRPC server keeps for late browsers (then it drops the oldest data; static
#: data such as the aircraft's mesh and the layout are never dropped).  At 50 Hz a controller
#: takes about 4 MB a minute: about four hours of one controller.
SERVER_MEMORY_LIMIT: Final = "1GiB"
#: How long the listeners get to come up (s).
START_TIMEOUT_S: Final = 15.0
#: How often browser connections are looked at (s).
WATCH_PERIOD_S: Final = 0.5
_WILDCARDS: Final = ("0.0.0.0", "::")


@dataclass(frozen=True, slots=True)
class WebAddress:
    """Where the web viewer (``web_port``) and the gRPC server (``grpc_port``) listen."""

    host: str  #: bind address, an IP literal (127.0.0.1 unless given)
    web_port: int
    grpc_port: int

    @classmethod
    def parse(cls, text: str | None) -> WebAddress:
        """``[ADDR:]PORT``, ``ADDR:`` or nothing (None or ""): 127.0.0.1 and 9090 by default.

        ADDR is an IPv4 address, a host name that resolves to one, or ``[IPv6]``;
        ``0.0.0.0`` (or ``[::]``) listens on every interface.  Raises ValueError
        with a one-line message naming the option.
        """
        forms = "[ADDR:]PORT, e.g. 9090, 127.0.0.1:9090 or 0.0.0.0:9090"
        raw = (text or "").strip()
        host_text, port_text = "", raw
        if raw.startswith("["):  # [IPv6]:PORT
            end = raw.find("]")
            if end < 0 or (raw[end + 1:] and not raw[end + 1:].startswith(":")):
                raise ValueError(f"--rerun-web {text!r}: expected {forms}")
            host_text, port_text = raw[1:end], raw[end + 2:]
        elif ":" in raw:
            host_text, _, port_text = raw.rpartition(":")
        if port_text == "":
            port = DEFAULT_WEB_PORT
        else:
            try:
                port = int(port_text)
            except ValueError:
                raise ValueError(
                    f"--rerun-web {text!r}: port {port_text!r} is not a number ({forms})"
                ) from None
        if port != 0 and not 1 <= port <= 65534:
            raise ValueError(
                f"--rerun-web {text!r}: port must be in [1, 65534] (the gRPC server takes the "
                f"next one) or 0 (any free ports), got {port}"
            )
        host = _resolve(host_text or "127.0.0.1", text)
        if port == 0:
            return cls(host, 0, 0)
        return cls(host, port, port + 1)

    @property
    def wildcard(self) -> bool:
        """Listening on every interface (0.0.0.0 or ::)."""
        return self.host in _WILDCARDS

    @property
    def url_host(self) -> str:
        """The host a browser should use: the machine's name for a wildcard address."""
        if self.wildcard:
            return socket.gethostname()
        return f"[{self.host}]" if ":" in self.host else self.host

    @property
    def grpc_url(self) -> str:
        """The gRPC server's URL, as the viewer connects to it."""
        return f"rerun+http://{self.url_host}:{self.grpc_port}/proxy"

    @property
    def viewer_url(self) -> str:
        """The page to open in a browser: the web viewer, pointed at the gRPC server."""
        query = urllib.parse.quote(self.grpc_url, safe="")
        return f"http://{self.url_host}:{self.web_port}/?url={query}"


def _resolve(host: str, given: str | None) -> str:
    try:
        return str(ipaddress.ip_address(host))
    except ValueError:
        pass
    try:
        return socket.gethostbyname(host)
    except OSError as exc:
        raise ValueError(f"--rerun-web {given!r}: cannot resolve {host!r}: {exc}") from None


def _family(host: str) -> socket.AddressFamily:
    return socket.AF_INET6 if ":" in host else socket.AF_INET


def _try_bind(host: str, port: int, what: str) -> int:
    """Bind (and release) ``host:port`` as the server will; the port bound (0 → a free one).

    Raises ValueError with a one-line message for a port in use or an address that is
    not this machine's.
    """
    sock = socket.socket(_family(host), socket.SOCK_STREAM)
    try:
        # As the servers do (tokio and tiny-http set it): a port left in TIME_WAIT is free.
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
        return int(sock.getsockname()[1])
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise ValueError(
                f"--rerun-web: port {port} on {host} ({what}) is already in use, perhaps by "
                "another viewer or flight: give another port, e.g. --rerun-web "
                f"{host}:{port + 2 if port < 65533 else 9090}"
            ) from None
        if exc.errno == errno.EADDRNOTAVAIL:
            raise ValueError(
                f"--rerun-web: cannot listen on {host}: it is not an address of this machine "
                "(use 127.0.0.1, 0.0.0.0 for every interface, or one of this machine's)"
            ) from None
        if exc.errno == errno.EACCES:
            raise ValueError(
                f"--rerun-web: not allowed to listen on port {port} on {host} ({what}); "
                "ports below 1024 need privileges: use 1024 or above"
            ) from None
        raise ValueError(f"--rerun-web: cannot listen on {host}:{port} ({what}): "
                         f"{exc.strerror or exc}") from None
    finally:
        sock.close()


def reserve(address: WebAddress) -> WebAddress:
    """Check that both ports can be listened on; pick free ones for port 0.

    Raises ValueError (one line) for a port in use or an unbindable address.
    """
    if address.web_port == 0:
        web = _try_bind(address.host, 0, "web viewer")
        grpc = _try_bind(address.host, 0, "gRPC server")
        while grpc == web:  # two probes may get the same free port back
            grpc = _try_bind(address.host, 0, "gRPC server")
        return WebAddress(address.host, web, grpc)
    _try_bind(address.host, address.web_port, "web viewer")
    _try_bind(address.host, address.grpc_port, "gRPC server")
    return address


def _listening(host: str, port: int) -> bool:
    target = "127.0.0.1" if host == "0.0.0.0" else "::1" if host == "::" else host
    with socket.socket(_family(target), socket.SOCK_STREAM) as s:
        s.settimeout(0.5)
        return s.connect_ex((target, port)) == 0


def wait_listening(host: str, port: int, timeout_s: float,
                   alive: Callable[[], bool] = lambda: True) -> bool:
    """Whether ``host:port`` accepts connections within ``timeout_s`` (while ``alive()``)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and alive():
        if _listening(host, port):
            return True
        time.sleep(0.05)
    return _listening(host, port)


def rerun_executable() -> str | None:
    """The viewer binary of the installed rerun-sdk, else ``rerun`` on PATH; None: neither.

    The binary itself (in the ``rerun_cli`` package, or ``RERUN_CLI_PATH``, as its
    wrapper picks it), not the ``rerun`` wrapper script: stopping the wrapper would
    leave the binary serving.
    """
    import importlib.util
    import shutil

    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return override
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        base = Path(spec.origin).parent
        for candidate in (base / "Rerun.app" / "Contents" / "MacOS" / "Rerun", base / "rerun",
                          base / "rerun.exe"):
            if candidate.is_file():
                return str(candidate)
    return shutil.which("rerun")


def _die_with_parent() -> None:  # pragma: no cover - runs in the child, before exec
    """Linux: the web viewer's server is killed if flywing dies without closing it."""
    with contextlib.suppress(Exception):
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG


def _signal_group(proc: subprocess.Popen[bytes], name: str) -> None:
    """Send signal ``name`` to ``proc``'s process group (POSIX), else to ``proc``."""
    import signal

    with contextlib.suppress(ProcessLookupError):
        if os.name == "posix":
            os.killpg(proc.pid, getattr(signal, name))
        elif name == "SIGKILL":
            proc.kill()
        else:
            proc.terminate()


def viewer_peers(port: int, not_of: Iterable[int] = ()) -> set[str] | None:
    """Remote addresses with an established TCP connection to local ``port``; None: unknown.
    Connections made by the processes ``not_of`` (pids: a fleet's vehicles streaming to
    the gRPC server) are not counted.

    Read from /proc/net/tcp and tcp6 (Linux); elsewhere None (connections are not reported).
    """
    tables = [Path("/proc/net/tcp"), Path("/proc/net/tcp6")]
    if not tables[0].exists():
        return None
    rows: list[tuple[str, str, str]] = []  # local, remote, inode of every ESTABLISHED socket
    for table in tables:
        try:
            lines = table.read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) >= 10 and fields[3] == "01":  # 01: ESTABLISHED
                rows.append((fields[1], fields[2], fields[9]))
    theirs = _socket_inodes(not_of)
    own_ends = {local for local, _, inode in rows if inode in theirs}
    return {_proc_address(remote.rsplit(":", 1)[0]) for local, remote, _ in rows
            if int(local.rsplit(":", 1)[1], 16) == port and remote not in own_ends}


def _socket_inodes(pids: Iterable[int]) -> set[str]:
    """The inodes of the sockets the processes ``pids`` hold open (Linux /proc)."""
    out: set[str] = set()
    for pid in pids:
        try:
            fds = list(Path(f"/proc/{pid}/fd").iterdir())
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("socket:["):
                out.add(target[8:-1])
    return out


def _proc_address(hex_ip: str) -> str:
    """An address as /proc/net/tcp writes it (little-endian 32-bit words) in the usual form."""
    raw = bytes.fromhex(hex_ip)
    words = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
    ip = ipaddress.ip_address(words)
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        return str(ip.ipv4_mapped)
    return str(ip)


class WebViewer:
    """The web viewer's HTTP server (a ``rerun`` child process) and the browser watcher.

    Start it after the gRPC server listens: ``WebViewer(address).start()``; ``stop()``
    ends both.  Reports go to ``report`` (default: stderr, one line each).
    """

    def __init__(self, address: WebAddress,
                 report: Callable[[str], None] | None = None) -> None:
        self.address = address
        self._report = report or (lambda line: print(line, file=sys.stderr, flush=True))
        self._proc: subprocess.Popen[bytes] | None = None
        self._log: IO[bytes] | None = None
        self._stop = threading.Event()
        self._watcher: threading.Thread | None = None
        #: The pids whose connections to the gRPC server are not browsers (a fleet's
        #: vehicles, which stream their flights to it).
        self.not_browsers: Callable[[], Iterable[int]] = lambda: ()
        self.peers: set[str] = set()  #: browsers connected to the gRPC server now
        self.peers_seen = 0  #: browsers connected at some time, counted by address

    def start(self) -> None:
        """Start the HTTP server and wait until it listens; ValueError (one line) if it fails."""
        exe = rerun_executable()
        if exe is None:
            raise ValueError("--rerun-web needs the 'rerun' executable of rerun-sdk, found "
                             "neither beside Python nor on PATH "
                             "(pip install 'rerun-sdk>=0.41,<0.42')")
        a = self.address
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 - kept until stop()
        self._proc = subprocess.Popen(
            [exe, "--serve-web", "--bind", a.host, "--web-viewer-port", str(a.web_port),
             a.grpc_url],
            stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT,
            # Its own process group: Ctrl-C reaches flywing, which stops it (and anything it
            # started) in stop(); on Linux it is also stopped if flywing dies.
            start_new_session=os.name == "posix",
            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
        proc = self._proc
        if not wait_listening(a.host, a.web_port, START_TIMEOUT_S, lambda: proc.poll() is None):
            detail = self._log_tail()
            self.stop()
            raise ValueError(f"--rerun-web: the web viewer did not start on {a.host}:"
                             f"{a.web_port}: {detail or 'no message'}")
        self._watcher = threading.Thread(target=self._watch, name="flywing-web-watch",
                                         daemon=True)
        self._watcher.start()

    def _log_tail(self) -> str:
        if self._log is None:
            return ""
        self._log.seek(0)
        lines = [ln.strip() for ln in self._log.read().decode(errors="replace").splitlines()
                 if "ERROR" in ln or "error" in ln]
        return lines[-1][-200:] if lines else ""

    def _watch(self) -> None:
        """Report browsers coming and going, and an HTTP server that died; never raises."""
        said_http_gone = False
        while not self._stop.wait(WATCH_PERIOD_S):
            try:
                now = viewer_peers(self.address.grpc_port, self.not_browsers())
                if now is None:
                    return
                for peer in sorted(now - self.peers):
                    self.peers_seen += 1
                    self._report(f"flywing: web viewer: a browser at {peer} connected")
                for peer in sorted(self.peers - now):
                    self._report(f"flywing: web viewer: the browser at {peer} disconnected; "
                                 "the flight goes on (reopen the page to watch again)")
                self.peers = now
                proc = self._proc
                if proc is not None and proc.poll() is not None and not said_http_gone:
                    said_http_gone = True
                    self._report(
                        f"flywing: web viewer: its HTTP server stopped (exit {proc.returncode}); "
                        f"the flight goes on, and a native viewer can still connect: "
                        f"rerun {self.address.grpc_url}")
            except Exception as exc:  # a report must never stop the flight
                self._report(f"flywing: web viewer: connection watch stopped: {exc}")
                return

    def stop(self) -> None:
        """Stop watching and end the HTTP server. Idempotent."""
        self._stop.set()
        if self._watcher is not None:
            self._watcher.join(timeout=2.0)
            self._watcher = None
        proc, self._proc = self._proc, None
        if proc is not None and proc.poll() is None:
            _signal_group(proc, "SIGTERM")
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                _signal_group(proc, "SIGKILL")
                proc.wait()
        if self._log is not None:
            self._log.close()
            self._log = None
