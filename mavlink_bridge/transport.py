"""UDP links, datagram framing, MAVLink 2 signing and the .tlog writer.

pymavlink is used for what it does well (message classes, packing, CRC and
payload decoding); the framing is our own because a datagram is a closed unit:
each one is split into packets on its own, junk and truncated packets are
counted and skipped, and nothing is carried over to the next datagram.  The
signature check is our own too, so that a stream's replay timestamp only
advances after its signature has been verified and the table of streams stays
bounded.
"""

from __future__ import annotations

import hashlib
import ipaddress
import operator
import re
import socket
import struct
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Literal

from pymavlink.dialects.v20 import common as mavlink

from mavlink_bridge.types import BridgeCounters

_mcrf4xx: Callable[[bytes, int], int] | None
try:  # pymavlink's own fast CRC (a dependency of pymavlink; its pure-Python one otherwise)
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except ImportError:  # pragma: no cover - only where fastcrc cannot be installed
    _mcrf4xx = None

Address = tuple[str, int]

#: Seconds from the UNIX epoch to the MAVLink signing epoch (2015-01-01 UTC).
SIGNING_EPOCH_UNIX_S = 1_420_070_400
#: A new signed stream may start at most one minute behind our clock (10 µs units).
_NEW_STREAM_WINDOW = 6_000_000
_MAGIC = re.compile(b"[\xfd\xfe]")
_IFLAG_SIGNED = 0x01
_SIGNATURE_LEN = 13
_RECV_SIZE = 4096  # larger than any MAVLink packet (280 bytes) times a few


def signing_timestamp_now(clock: Callable[[], float] = time.time) -> int:
    """Current MAVLink signing timestamp: 10 µs units since 2015-01-01."""
    return max(0, int((clock() - SIGNING_EPOCH_UNIX_S) * 100_000))


# --------------------------------------------------------------------------- endpoints


@dataclass(frozen=True, slots=True)
class EndpointSpec:
    """One endpoint in pymavlink's URL form.

    ``udpout:HOST:PORT`` sends telemetry to HOST:PORT (where QGroundControl,
    MAVProxy or MAVSDK listen) from a socket bound to an ephemeral port;
    ``udpin:HOST:PORT`` (or ``udp:HOST:PORT``, as in pymavlink) listens on
    HOST:PORT and sends telemetry to the ground stations that have spoken to
    it recently.  An empty host means 127.0.0.1: nothing is exposed beyond the
    loopback interface unless an address is given explicitly.
    """

    mode: Literal["udpout", "udpin"]
    host: str
    port: int

    @classmethod
    def parse(cls, url: str) -> EndpointSpec:
        """Parse ``udpout:HOST:PORT``, ``udpin:HOST:PORT`` or ``udp:HOST:PORT``."""
        forms = "udpout:HOST:PORT, udpin:HOST:PORT or udp:HOST:PORT"
        parts = url.strip().split(":")
        if len(parts) != 3 or parts[0] not in ("udpout", "udpin", "udp"):
            raise ValueError(f"MAVLink endpoint {url!r}: expected {forms}")
        kind, host, port_text = parts
        mode: Literal["udpout", "udpin"] = "udpout" if kind == "udpout" else "udpin"
        try:
            port = int(port_text)
        except ValueError:
            raise ValueError(
                f"MAVLink endpoint {url!r}: port {port_text!r} is not a number"
            ) from None
        low = 1 if mode == "udpout" else 0  # udpin port 0 = any free port (tests)
        if not low <= port <= 65535:
            raise ValueError(f"MAVLink endpoint {url!r}: port must be in [{low}, 65535]")
        host = host or "127.0.0.1"
        try:
            ip = socket.gethostbyname(host)
        except OSError as exc:
            raise ValueError(f"MAVLink endpoint {url!r}: cannot resolve {host!r}: {exc}") from None
        return cls(mode, ip, port)

    def __str__(self) -> str:
        return f"{self.mode}:{self.host}:{self.port}"


class UdpLink:
    """A non-blocking UDP socket plus the addresses telemetry goes to."""

    def __init__(
        self,
        spec: EndpointSpec,
        *,
        max_peers: int,
        peer_timeout_s: float,
        clock: Callable[[], float],
    ) -> None:
        self.spec = spec
        self._max_peers = max_peers
        self._peer_timeout_s = peer_timeout_s
        self._clock = clock
        self._peers: OrderedDict[Address, float] = OrderedDict()  # address -> last heard (clock)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            # A small receive buffer bounds how stale queued input can get under a flood.
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 16)
            self._sock.setblocking(False)
            if spec.mode == "udpin":
                self._sock.bind((spec.host, spec.port))
                self._dest: Address | None = None
            else:
                loopback = ipaddress.ip_address(spec.host).is_loopback
                self._sock.bind(("127.0.0.1" if loopback else "0.0.0.0", 0))
                self._dest = (spec.host, spec.port)
        except OSError:
            self._sock.close()
            raise

    @property
    def local_address(self) -> Address:
        """The (host, port) this link's socket is bound to."""
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

    def recv(self) -> tuple[bytes, Address] | None:
        """One waiting datagram, or None when there is none (never blocks)."""
        try:
            data, addr = self._sock.recvfrom(_RECV_SIZE)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:
            return None  # e.g. ICMP port unreachable reported on some systems
        return data, (str(addr[0]), int(addr[1]))

    def heard_from(self, addr: Address) -> None:
        """Remember a sender as a telemetry destination (udpin links only)."""
        if self.spec.mode != "udpin":
            return
        self._peers[addr] = self._clock()
        self._peers.move_to_end(addr)
        while len(self._peers) > self._max_peers:
            self._peers.popitem(last=False)

    def destinations(self) -> list[Address]:
        """Where telemetry goes now: the fixed destination, or the recent peers."""
        if self._dest is not None:
            return [self._dest]
        now = self._clock()
        stale = [a for a, t in self._peers.items() if now - t > self._peer_timeout_s]
        for addr in stale:
            del self._peers[addr]
        return list(self._peers)

    def send(self, data: bytes, addr: Address) -> bool:
        """Send one datagram; False if the OS refused it (full buffer, no route)."""
        try:
            self._sock.sendto(data, addr)
        except OSError:
            return False
        return True

    def close(self) -> None:
        self._sock.close()


# --------------------------------------------------------------------------- signing


#: The environment variable the bridge's key is read from by default.
SIGNING_KEY_ENV = "FLYWING_MAVLINK_KEY"


def load_signing_key(
    path: str | Path | None = None, env_var: str | None = SIGNING_KEY_ENV
) -> bytes | None:
    """Read a MAVLink 2 signing key from a file, else from an environment variable.

    The text (surrounding whitespace ignored) is either 64 hexadecimal digits,
    taken as the 32-byte key, or a passphrase whose SHA-256 is the key (the
    same rule as MAVProxy's ``signing key PASSPHRASE``).  Returns None when no
    file is given and the variable is unset (signing off).
    """
    import os

    if path is not None:
        try:
            text = Path(path).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"signing key file {str(path)!r}: {exc}") from None
        origin = f"signing key file {str(path)!r}"
    elif env_var is not None:
        value = os.environ.get(env_var)
        if value is None:
            return None
        text, origin = value, f"environment variable {env_var}"
    else:
        return None
    text = text.strip()
    if not text:
        raise ValueError(f"{origin} is empty")
    if re.fullmatch(r"[0-9a-fA-F]{64}", text):
        return bytes.fromhex(text)
    return hashlib.sha256(text.encode("utf-8")).digest()


class SignatureChecker:
    """Verifies MAVLink 2 signatures and rejects replayed timestamps.

    A stream is (link id, system id, component id).  Its last timestamp is
    only stored after the signature checks out, so a forged packet cannot
    poison a genuine stream; the table keeps at most ``max_streams`` entries
    (the oldest is forgotten first).
    """

    def __init__(self, key: bytes, max_streams: int = 64) -> None:
        if len(key) != 32:
            raise ValueError(f"signing key must be 32 bytes, got {len(key)}")
        self._key = key
        self._max_streams = max_streams
        self._streams: OrderedDict[tuple[int, int, int], int] = OrderedDict()
        self.timestamp = signing_timestamp_now()  # our clock, 10 µs units

    def verify(self, frame: bytes | bytearray) -> bool:
        """True if the signed MAVLink 2 ``frame`` carries a valid, fresh signature."""
        if len(frame) < 12 + _SIGNATURE_LEN or frame[0] != 0xFD or not frame[2] & _IFLAG_SIGNED:
            return False
        digest = hashlib.sha256(self._key + bytes(frame[:-6])).digest()[:6]
        if digest != bytes(frame[-6:]):
            return False
        link_id = frame[-13]
        timestamp = int.from_bytes(frame[-12:-6], "little")
        stream = (link_id, frame[5], frame[6])
        last = self._streams.get(stream)
        if last is not None:
            if timestamp <= last:
                return False
        elif timestamp + _NEW_STREAM_WINDOW < self.timestamp:
            return False
        self._streams[stream] = timestamp
        self._streams.move_to_end(stream)
        while len(self._streams) > self._max_streams:
            self._streams.popitem(last=False)
        self.timestamp = max(self.timestamp, timestamp)
        return True


# --------------------------------------------------------------------------- framing


@dataclass(frozen=True, slots=True)
class Packet:
    """One decoded packet and how it arrived."""

    msg: Any  # a pymavlink MAVLink_message
    raw: bytes  # the packet as received (for the .tlog)
    signed: bool  # carried a signature block
    signature_ok: bool  # signing on and the signature verified


class DatagramDecoder:
    """Splits a datagram into MAVLink 1/2 packets and decodes them with pymavlink."""

    def __init__(self, counters: BridgeCounters, checker: SignatureChecker | None) -> None:
        self._mav = mavlink.MAVLink(None, 0, 0)  # no key: signatures are checked by us
        self._counters = counters
        self._checker = checker

    def decode(self, data: bytes, limit: int) -> tuple[list[Packet], bool, bool, int]:
        """Decode one datagram.

        Returns the packets, whether the datagram held anything else, whether
        ``limit`` cut it short, and the decoding attempts used.

        ``limit`` bounds the candidate packet starts examined (good or bad), so
        the work per datagram is bounded whatever it contains.
        """
        c = self._counters
        packets: list[Packet] = []
        bad = False
        truncated_seen = False
        attempts = 0
        pos, end = 0, len(data)
        while pos < end:
            if attempts >= limit:
                return packets, bad, True, attempts
            found = _MAGIC.search(data, pos)
            if found is None:
                c.junk_bytes += end - pos
                bad = True
                break
            start = found.start()
            if start > pos:
                c.junk_bytes += start - pos
                bad = True
            attempts += 1  # every candidate start counts: a datagram of magics is bounded too
            total, msgid, signed = _frame_shape(data, start)
            if total is None or start + total > end:
                # Not a packet start after all, or a packet cut short: resynchronise.
                if total is not None and not truncated_seen:
                    c.truncated_frames += 1
                    truncated_seen = True
                c.junk_bytes += 1
                bad = True
                pos = start + 1
                continue
            frame = data[start : start + total]
            if msgid not in mavlink.mavlink_map:
                c.unknown_messages += 1
                bad = True
                pos = start + total
                continue
            try:
                msg = self._mav.decode(bytearray(frame))
            except Exception:  # pymavlink raises MAVError, struct.error, UnicodeError...
                c.crc_errors += 1
                c.junk_bytes += 1
                bad = True
                pos = start + 1
                continue
            ok = signed and self._checker is not None and self._checker.verify(frame)
            packets.append(Packet(msg, bytes(frame), signed, ok))
            pos = start + total
        return packets, bad, False, attempts


def _frame_shape(data: bytes, start: int) -> tuple[int | None, int, bool]:
    """(total length, message id, signed) of the packet whose magic is at ``start``.

    Total is None when the header cannot be read or declares unknown
    incompatibility flags (which MAVLink 2 requires us to drop).
    """
    avail = len(data) - start
    if data[start] == 0xFD:
        if avail < 10:
            return (12 if avail >= 2 else None), -1, False
        flags = data[start + 2]
        if flags & ~_IFLAG_SIGNED:
            return None, -1, False
        signed = bool(flags & _IFLAG_SIGNED)
        total = 10 + data[start + 1] + 2 + (_SIGNATURE_LEN if signed else 0)
        msgid = data[start + 7] | (data[start + 8] << 8) | (data[start + 9] << 16)
        return total, msgid, signed
    if avail < 6:
        return (8 if avail >= 2 else None), -1, False
    return 6 + data[start + 1] + 2, data[start + 5], False


# --------------------------------------------------------------------------- encoding


#: Payload layouts by message class, made at a class's first packet.
_LAYOUTS: dict[type, _Layout] = {}


class _Capture:
    """File-like sink that keeps the last packet pymavlink writes."""

    def __init__(self) -> None:
        self.last = b""

    def write(self, data: bytes) -> None:
        self.last = bytes(data)


_V2_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, id
_CRC = struct.Struct("<H")
_FORMAT_ITEM = re.compile(r"(\d*)([a-zA-Z?])")


class _Layout:
    """How a message class's fields become its payload: what its generated ``pack`` does."""

    __slots__ = ("expand", "extra", "fields", "msg_id", "struct")

    def __init__(self, msg: Any) -> None:
        cls = type(msg)
        names = list(cls.ordered_fieldnames)
        items = _FORMAT_ITEM.findall(cls.unpacker.format.lstrip("<"))
        if len(items) != len(names):
            raise ValueError(f"{cls.__name__}: {len(items)} format items for {len(names)} fields")
        # an array field goes in element by element, a char array (``Ns``) as one bytes value:
        # the raw bytes pymavlink keeps beside the decoded text, where it keeps them
        self.expand = tuple(n > 0 and code != "s"
                            for n, (_, code) in zip(cls.array_lengths, items, strict=True))
        names = [f"_{n}_raw" if code == "s" and hasattr(msg, f"_{n}_raw") else n
                 for n, (_, code) in zip(names, items, strict=True)]
        self.fields = operator.attrgetter(*names) if len(names) > 1 else (
            lambda m, _n=names[0]: (getattr(m, _n),))
        self.struct = cls.unpacker
        self.msg_id = cls.id
        self.extra = bytes([cls.crc_extra])

    def payload(self, msg: Any) -> bytes:
        values = self.fields(msg)
        if not any(self.expand):
            return bytes(self.struct.pack(*values))
        flat: list[Any] = []
        for v, expand in zip(values, self.expand, strict=True):
            if expand:
                flat.extend(v)
            else:
                flat.append(v)
        return bytes(self.struct.pack(*flat))


class Encoder:
    """Packs messages as MAVLink 2 with our system/component id, signed when keyed.

    One per link, so that each link has its own sequence numbers.  Unsigned packets are
    framed here, byte for byte as pymavlink frames them (its payload layout, the trailing
    zeros of MAVLink 2 dropped, CRC-16/MCRF4XX with the message's CRC extra) at a quarter
    of the cost of ``MAVLink.send``, which is general (MAVLink 1, signing, callbacks);
    signed ones, and every packet when fastcrc (pymavlink's CRC) is missing, go through
    pymavlink.  ``tests/test_bridge_units.py`` holds the two to the same bytes for every
    message of the dialect.
    """

    def __init__(self, sysid: int, compid: int, key: bytes | None, link_id: int = 0) -> None:
        self._sink = _Capture()
        self.mav = mavlink.MAVLink(self._sink, sysid, compid)
        self._fast = key is None and _mcrf4xx is not None
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = link_id & 0xFF
            self.mav.signing.timestamp = signing_timestamp_now()

    def pack(self, msg: Any) -> bytes:
        """``msg`` as the next packet of this link (its sequence number taken)."""
        if not self._fast:
            self.mav.send(msg)
            return self._sink.last
        layout = _LAYOUTS.get(type(msg))
        if layout is None:
            layout = _LAYOUTS[type(msg)] = _Layout(msg)
        payload = layout.payload(msg).rstrip(b"\0")
        if not payload:
            payload = b"\0"  # (pymavlink keeps one byte of an all-zero payload)
        mav = self.mav
        seq, msg_id = mav.seq, layout.msg_id
        frame = _V2_HEADER.pack(0xFD, len(payload), 0, 0, seq, mav.srcSystem,
                                mav.srcComponent, msg_id & 0xFFFF, msg_id >> 16) + payload
        assert _mcrf4xx is not None
        crc = _mcrf4xx(layout.extra, _mcrf4xx(frame[1:], 0xFFFF))
        mav.seq = (seq + 1) % 256
        mav.total_packets_sent += 1
        return frame + _CRC.pack(crc)

    def advance_signing_clock(self, timestamp: int) -> None:
        """Keep outgoing signatures at or after ``timestamp`` (10 µs units)."""
        if self.mav.signing.sign_outgoing:
            self.mav.signing.timestamp = max(self.mav.signing.timestamp, timestamp)


# --------------------------------------------------------------------------- tlog


class TlogWriter:
    """Writes packets in the .tlog format (8-byte big-endian µs stamp + raw packet).

    pymavlink's ``mavlogdump.py`` and MAVExplorer read these files.
    """

    _STAMP = struct.Struct(">Q")

    def __init__(self, path: str | Path, flush_interval_s: float = 1.0) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO | None = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._flush_interval_s = flush_interval_s
        self._last_flush = time.monotonic()

    def write(self, time_unix_s: float, raw: bytes) -> None:
        if self._file is None:
            return
        usec = max(0, int(time_unix_s * 1e6))
        self._file.write(self._STAMP.pack(usec) + raw)

    def maybe_flush(self) -> None:
        now = time.monotonic()
        if self._file is not None and now - self._last_flush >= self._flush_interval_s:
            self._file.flush()
            self._last_flush = now

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
