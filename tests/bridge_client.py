"""Test helpers for the MAVLink bridge: a fake vehicle, a paced runner, a pymavlink GCS.

* :class:`FakeVehicle` implements :class:`mavlink_bridge.Vehicle` with
  first-order, rate-limited approaches of altitude and airspeed to the accepted
  setpoints, an envelope, and a few validated parameters.  The real runner
  plugs in the same way.
* :class:`FakeRunner` ticks the bridge from a thread, paced to the wall clock
  × ``speed``, and re-raises in :meth:`FakeRunner.stop` anything the tick raised.
* :class:`GroundStation` is a pymavlink client (``mavutil``) that listens like
  QGroundControl does (``udpin``) and keeps count of every COMMAND_ACK.

Every wait is bounded by a timeout; nothing here asserts wall-clock durations.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from mavlink_bridge import (
    MavlinkBridge,
    MissionItem,
    ParamInfo,
    Result,
    SetpointRequest,
    VehicleTelemetry,
)

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # (after MAVLINK20 is set: mavutil reads it)

EARTH_RADIUS_M = 6_371_000.0
HOME_LAT_RAD = math.radians(47.397742)
HOME_LON_RAD = math.radians(8.545594)
HOME_ALT_M = 488.0


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing is bound to right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_port_run(n: int, step: int) -> int:
    """A port P with P, P+step, … P+(n-1)·step all free on 127.0.0.1 now (UDP)."""
    for _ in range(200):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            base = int(s.getsockname()[1])
        if base + (n - 1) * step > 65535:
            continue
        socks = []
        try:
            for i in range(n):
                t = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(t)
                t.bind(("127.0.0.1", base + i * step))
            return base
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
    raise RuntimeError("no run of free UDP ports")


class Listener:
    """A ground station's socket on one vehicle's port: every message's source system id,
    the vehicle's home and its latest boot time."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
        self.sysids: set[int] = set()
        self.home: tuple[float, float] | None = None
        self.boot_ms = 0
        self.count = 0
        self._stop = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self._stop:
            m = self.conn.recv_match(blocking=True, timeout=0.2)
            if m is None or m.get_type() == "BAD_DATA":
                continue
            self.count += 1
            self.sysids.add(m.get_srcSystem())
            if m.get_type() == "HOME_POSITION":
                self.home = (m.latitude * 1e-7, m.longitude * 1e-7)
            if hasattr(m, "time_boot_ms"):
                self.boot_ms = max(self.boot_ms, int(m.time_boot_ms))

    def close(self) -> None:
        self._stop = True
        self.thread.join(timeout=2.0)
        self.conn.close()


def interrupt(proc: subprocess.Popen[str], timeout_s: float) -> tuple[str, bool]:
    """SIGINT to ``proc`` (as Ctrl-C, unless it has ended), then its output: (output, whether
    it ended within ``timeout_s``; if not, it is killed)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
        return str(out), True
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        return str(out), False


# ----------------------------------------------------------------------------- vehicle


@dataclass(frozen=True)
class _Spec:
    low: float
    high: float
    is_int: bool
    doc: str


FAKE_PARAMS: dict[str, _Spec] = {
    "SHP_TAU_H_S": _Spec(0.2, 20.0, False, "altitude approach time constant, s"),
    "SHP_TAU_V_S": _Spec(0.2, 20.0, False, "airspeed approach time constant, s"),
    "SHP_VZ_MAX_MPS": _Spec(0.5, 15.0, False, "climb/descent rate limit, m/s"),
    "SHP_ACC_MAX": _Spec(0.1, 5.0, False, "airspeed rate limit, m/s^2"),
    "ENV_H_MIN_M": _Spec(0.0, 500.0, False, "lowest altitude setpoint above home, m"),
    "ENV_H_MAX_M": _Spec(50.0, 5000.0, False, "highest altitude setpoint above home, m"),
    "ENV_V_MIN_MPS": _Spec(10.0, 30.0, False, "lowest airspeed setpoint, m/s"),
    "ENV_V_MAX_MPS": _Spec(20.0, 60.0, False, "highest airspeed setpoint, m/s"),
    "LAT_MODE": _Spec(0, 2, True, "lateral hold: 0 wings level, 1 heading, 2 track"),
}


class FakeVehicle:
    """A vehicle whose altitude and airspeed approach their setpoints (SI units)."""

    def __init__(
        self, h_m: float = HOME_ALT_M + 100.0, v_mps: float = 20.0, wind_known: bool = True
    ) -> None:
        self.values: dict[str, float] = {
            "SHP_TAU_H_S": 2.0,
            "SHP_TAU_V_S": 2.0,
            "SHP_VZ_MAX_MPS": 5.0,
            "SHP_ACC_MAX": 1.5,
            "ENV_H_MIN_M": 30.0,
            "ENV_H_MAX_M": 1500.0,
            "ENV_V_MIN_MPS": 18.0,
            "ENV_V_MAX_MPS": 35.0,
            "LAT_MODE": 0.0,
        }
        self.t_s = 0.0
        self.h_m = h_m
        self.v_mps = v_mps
        self.h_sp_m = h_m
        self.v_sp_mps = v_mps
        self.lat_rad = HOME_LAT_RAD
        self.wind_known = wind_known
        self.armed = True
        self.mode = "GUIDED"
        self.accepted: list[tuple[float, float, SetpointRequest]] = []  # (sim t, h_m, request)
        self.refused: list[SetpointRequest] = []
        # navigation: what the bridge asked for (the fake does not fly it)
        self.mission: list[MissionItem] = []
        self.current = -1
        self.paused = False
        self.nav_calls: list[tuple[Any, ...]] = []  # ("goto", lat, lon, alt, radius), …
        self._reached: list[int] = []
        self._lock = threading.Lock()

    # -- the Vehicle protocol --------------------------------------------------

    def request_setpoint(self, request: SetpointRequest) -> Result:
        h, v = request.altitude_msl_m, request.airspeed_mps
        lo_h = HOME_ALT_M + self.values["ENV_H_MIN_M"]
        hi_h = HOME_ALT_M + self.values["ENV_H_MAX_M"]
        lo_v, hi_v = self.values["ENV_V_MIN_MPS"], self.values["ENV_V_MAX_MPS"]
        reason = ""
        if h is not None and not lo_h <= h <= hi_h:
            reason = f"altitude {h:.1f} m outside [{lo_h:.0f}, {hi_h:.0f}] m MSL"
        elif v is not None and not lo_v <= v <= hi_v:
            reason = f"airspeed {v:.1f} m/s outside [{lo_v:.0f}, {hi_v:.0f}] m/s"
        if reason:
            self.refused.append(request)
            return Result(False, reason)
        with self._lock:
            if h is not None:
                self.h_sp_m = h
            if v is not None:
                self.v_sp_mps = v
            self.accepted.append((self.t_s, self.h_m, request))
        return Result(True)

    def params(self) -> Sequence[ParamInfo]:
        return [
            ParamInfo(name, self.values[name], spec.is_int, spec.doc)
            for name, spec in FAKE_PARAMS.items()
        ]

    def set_param(self, name: str, value: float) -> Result:
        spec = FAKE_PARAMS.get(name)
        if spec is None:
            return Result(False, "no such parameter")
        if not (math.isfinite(value) and spec.low <= value <= spec.high):
            return Result(False, f"must be in [{spec.low:g}, {spec.high:g}]")
        trial = dict(self.values, **{name: value})
        if trial["ENV_V_MIN_MPS"] >= trial["ENV_V_MAX_MPS"]:
            return Result(False, "ENV_V_MIN_MPS must stay below ENV_V_MAX_MPS")
        self.values = trial
        return Result(True)

    def set_armed(self, armed: bool) -> Result:
        if not armed:
            return Result(False, "disarming in flight is refused")
        self.armed = True
        return Result(True)

    def set_mode(self, mode: str) -> Result:
        if mode == "AUTO" and not self.mission:
            return Result(False, "no mission loaded")
        if mode == "AUTO" and self.current < 0:
            self.current = 0
        self.mode = mode
        self.nav_calls.append(("mode", mode))
        return Result(True)

    def load_mission(self, items: Sequence[MissionItem]) -> Result:
        lo_h = HOME_ALT_M + self.values["ENV_H_MIN_M"]
        hi_h = HOME_ALT_M + self.values["ENV_H_MAX_M"]
        for i, it in enumerate(items):
            if it.alt_msl_m is not None and not lo_h <= it.alt_msl_m <= hi_h:
                return Result(False, f"altitude {it.alt_msl_m:.1f} m outside [{lo_h:.0f}, "
                              f"{hi_h:.0f}] m MSL", item=i, field="alt")
        with self._lock:
            self.mission = list(items)
            self.current = 0
        self.nav_calls.append(("load", len(items)))
        return Result(True)

    def clear_mission(self) -> Result:
        with self._lock:
            self.mission, self.current = [], -1
        self.nav_calls.append(("clear",))
        return Result(True)

    def set_current(self, index: int) -> Result:
        if not 0 <= index < len(self.mission):
            return Result(False, f"no item {index}")
        self.current = index
        self.nav_calls.append(("current", index))
        return Result(True)

    def start_mission(self, first: int = 0) -> Result:
        if not 0 <= first < len(self.mission):
            return Result(False, f"no item {first}")
        self.current, self.mode = first, "AUTO"
        self.nav_calls.append(("start", first))
        return Result(True)

    def pause(self) -> Result:
        self.paused = True
        self.nav_calls.append(("pause",))
        return Result(True)

    def resume(self) -> Result:
        self.paused = False
        self.nav_calls.append(("resume",))
        return Result(True)

    def goto(self, lat_rad: float, lon_rad: float, alt_msl_m: float | None,
             radius_m: float = 0.0) -> Result:
        if alt_msl_m is not None:
            answer = self.request_setpoint(SetpointRequest(alt_msl_m, None, "goto"))
            if not answer.accepted:
                return answer
        self.mode = "GUIDED"
        self.nav_calls.append(("goto", lat_rad, lon_rad, alt_msl_m, radius_m))
        return Result(True)

    def loiter_here(self, radius_m: float = 0.0) -> Result:
        self.mode = "LOITER"
        self.nav_calls.append(("loiter", radius_m))
        return Result(True)

    def return_to_launch(self) -> Result:
        self.mode = "RTL"
        self.nav_calls.append(("rtl",))
        return Result(True)

    def reach(self, index: int) -> None:
        """Test hook: item ``index`` reached; the next one becomes current."""
        with self._lock:
            self._reached.append(index)
            self.current = index + 1 if index + 1 < len(self.mission) else -1

    # -- simulation ------------------------------------------------------------

    def step(self, dt_s: float) -> None:
        with self._lock:
            p = self.values
            dh = (self.h_sp_m - self.h_m) / p["SHP_TAU_H_S"]
            dh = max(-p["SHP_VZ_MAX_MPS"], min(p["SHP_VZ_MAX_MPS"], dh))
            dv = (self.v_sp_mps - self.v_mps) / p["SHP_TAU_V_S"]
            dv = max(-p["SHP_ACC_MAX"], min(p["SHP_ACC_MAX"], dv))
            self.h_m += dh * dt_s
            self.v_mps += dv * dt_s
            self.climb_mps = dh
            self.lat_rad += self.v_mps * dt_s / EARTH_RADIUS_M
            self.t_s += dt_s

    def telemetry(self) -> VehicleTelemetry:
        with self._lock:
            return VehicleTelemetry(
                time_s=self.t_s,
                lat_rad=self.lat_rad,
                lon_rad=HOME_LON_RAD,
                alt_msl_m=self.h_m,
                home_lat_rad=HOME_LAT_RAD,
                home_lon_rad=HOME_LON_RAD,
                home_alt_msl_m=HOME_ALT_M,
                roll_rad=0.0,
                pitch_rad=0.02,
                yaw_rad=0.0,
                p_radps=0.0,
                q_radps=0.0,
                r_radps=0.0,
                airspeed_mps=self.v_mps,
                vn_mps=self.v_mps,
                ve_mps=0.0,
                vd_mps=-getattr(self, "climb_mps", 0.0),
                throttle=0.4,
                alt_setpoint_msl_m=self.h_sp_m,
                airspeed_setpoint_mps=self.v_sp_mps,
                elevator_rad=-0.02,
                aileron_rad=0.0,
                rudder_rad=0.0,
                throttle_cmd=0.4,
                wind_n_mps=0.0 if self.wind_known else None,
                wind_e_mps=0.0 if self.wind_known else None,
                named_values={"h_err": self.h_sp_m - self.h_m, "v_err": self.v_sp_mps - self.v_mps},
                armed=self.armed,
                mode=self.mode,
                mission_current=self.current,
                mission_reached=tuple(self._drain_reached()),
            )

    def _drain_reached(self) -> list[int]:
        out, self._reached = self._reached, []
        return out

    def settle_time_bound_s(
        self, delta: float, rate_limit: float, tau_s: float, tol: float
    ) -> float:
        """Time a rate-limited first-order approach needs to close ``delta`` to within ``tol``.

        Rate-limited while |error|/τ > limit, i.e. until |error| = limit·τ,
        then exponential: t = (|Δ| − limit·τ)/limit + τ·ln(limit·τ/tol).
        """
        knee = rate_limit * tau_s
        if abs(delta) <= knee:
            return tau_s * math.log(max(abs(delta), tol) / tol)
        return (abs(delta) - knee) / rate_limit + tau_s * math.log(knee / tol)


# ----------------------------------------------------------------------------- runner


class FakeRunner:
    """Ticks ``bridge`` with ``vehicle``'s telemetry every ``dt_s`` of simulated time."""

    def __init__(
        self, bridge: MavlinkBridge, vehicle: FakeVehicle, dt_s: float = 0.02, speed: float = 5.0
    ) -> None:
        self.bridge = bridge
        self.vehicle = vehicle
        self.dt_s = dt_s
        self.speed = speed
        self.ticks = 0
        self.error: BaseException | None = None
        self._calls: deque[Callable[[], None]] = deque()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fake-runner", daemon=True)

    def start(self) -> FakeRunner:
        self._thread.start()
        return self

    def _run(self) -> None:
        next_wall = time.monotonic()
        try:
            while not self._stop.is_set():
                while self._calls:
                    self._calls.popleft()()
                self.vehicle.step(self.dt_s)
                self.bridge.tick(self.vehicle.telemetry())
                self.ticks += 1
                next_wall += self.dt_s / self.speed
                delay = next_wall - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -0.5:
                    next_wall = time.monotonic()  # fell behind (busy machine): do not race
        except BaseException as exc:  # re-raised in stop()
            self.error = exc

    def call_soon(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` in the runner's thread before its next tick (bridge: one thread)."""
        self._calls.append(fn)

    def wait_ticks(self, n: int, timeout_s: float = 10.0) -> None:
        """Block until ``n`` more ticks have run."""
        target = self.ticks + n
        deadline = time.monotonic() + timeout_s
        while self.ticks < target:
            if self.error is not None or time.monotonic() > deadline:
                raise AssertionError(f"runner did not tick (error: {self.error!r})")
            time.sleep(0.005)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.bridge.close()
        if self.error is not None:
            raise self.error


# ----------------------------------------------------------------------------- ground station


@dataclass
class GroundStation:
    """A pymavlink ground station listening on 127.0.0.1 (like QGroundControl)."""

    port: int = 0  # 0: any free port
    sysid: int = 255
    compid: int = 190
    signing_key: bytes | None = None
    conn: Any = field(init=False)
    received: deque[Any] = field(init=False)
    acks: Counter[int] = field(init=False)
    sent_commands: Counter[int] = field(init=False)

    def __post_init__(self) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{self.port}",
            source_system=self.sysid,
            source_component=self.compid,
            dialect="common",
        )
        self.port = int(self.conn.port.getsockname()[1])
        self.received = deque(maxlen=20000)
        self.acks = Counter()
        self.sent_commands = Counter()
        if self.signing_key is not None:
            self.conn.setup_signing(self.signing_key, sign_outgoing=True)

    @property
    def url(self) -> str:
        """The bridge endpoint that reaches this ground station."""
        return f"udpout:127.0.0.1:{self.port}"

    def close(self) -> None:
        self.conn.close()

    # -- receiving ---------------------------------------------------------------

    def recv(self, timeout_s: float) -> Any | None:
        msg = self.conn.recv_match(blocking=True, timeout=timeout_s)
        if msg is None:
            return None
        if msg.get_type() == "BAD_DATA":
            return msg
        self.received.append(msg)
        if msg.get_type() == "COMMAND_ACK":
            self.acks[msg.command] += 1
        return msg

    def wait(
        self, mtype: str, cond: Callable[[Any], bool] = lambda m: True, timeout_s: float = 5.0
    ) -> Any:
        """The next message of ``mtype`` satisfying ``cond``; AssertionError on timeout."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"no {mtype} within {timeout_s} s")
            msg = self.recv(min(left, 0.5))
            if msg is not None and msg.get_type() == mtype and cond(msg):
                return msg

    def wait_text(self, cond: Callable[[str], bool], timeout_s: float = 5.0) -> tuple[int, str]:
        """(severity, text) of the next whole STATUSTEXT (chunks joined) satisfying ``cond``."""
        parts: dict[int, list[str]] = {}
        deadline = time.monotonic() + timeout_s
        while True:
            msg = self.wait("STATUSTEXT", timeout_s=max(deadline - time.monotonic(), 0.01))
            if msg.id == 0:
                text = msg.text
            else:
                parts.setdefault(msg.id, []).append(msg.text)
                if len(msg.text.encode()) == 50:
                    continue  # more chunks follow
                text = "".join(parts.pop(msg.id))
            if cond(text):
                return msg.severity, text

    def seen(self, mtype: str) -> list[Any]:
        """Messages of ``mtype`` received so far (by any wait)."""
        return [m for m in self.received if m.get_type() == mtype]

    def drain_until_heartbeat(self, timeout_s: float = 5.0) -> None:
        """Read until a HEARTBEAT: anything the bridge sent in earlier ticks has arrived."""
        self.wait("HEARTBEAT", timeout_s=timeout_s)

    # -- sending -----------------------------------------------------------------

    def command_long(self, command: int, *params: float, target_component: int = 1) -> None:
        p = [*params, *([0.0] * (7 - len(params)))]
        self.sent_commands[command] += 1
        self.conn.mav.command_long_send(1, target_component, command, 0, *p)

    def command_int(
        self,
        command: int,
        frame: int,
        p1: float,
        p2: float,
        p3: float,
        p4: float,
        x: int,
        y: int,
        z: float,
    ) -> None:
        self.sent_commands[command] += 1
        self.conn.mav.command_int_send(1, 1, frame, command, 0, 0, p1, p2, p3, p4, x, y, z)

    def command(
        self, command: int, *params: float, timeout_s: float = 5.0, retries: int = 0
    ) -> Any:
        """COMMAND_LONG and its COMMAND_ACK; resent up to ``retries`` times, as GCSs do."""
        for attempt in range(retries + 1):
            self.command_long(command, *params)
            try:
                return self.wait("COMMAND_ACK", lambda m: m.command == command, timeout_s)
            except AssertionError:
                if attempt == retries:
                    raise
        raise AssertionError("unreachable")

    def fetch_params(self, timeout_s: float = 10.0) -> dict[str, Any]:
        """All parameters as a GCS fetches them: list, then re-read missing indices."""
        self.conn.mav.param_request_list_send(1, 1)
        got: dict[int, Any] = {}
        count = None
        deadline = time.monotonic() + timeout_s
        last_progress = time.monotonic()
        while count is None or len(got) < count:
            if time.monotonic() > deadline:
                raise AssertionError(f"parameter fetch incomplete: {len(got)} of {count}")
            msg = self.recv(0.2)
            if msg is not None and msg.get_type() == "PARAM_VALUE":
                count = msg.param_count
                got[msg.param_index] = msg
                last_progress = time.monotonic()
            elif count is not None and time.monotonic() - last_progress > 1.0:
                for i in range(count):
                    if i not in got:
                        self.conn.mav.param_request_read_send(1, 1, b"", i)
                last_progress = time.monotonic()
        return {m.param_id: m for m in got.values()}

    def set_param(self, name: str, value: float, timeout_s: float = 5.0) -> Any:
        """PARAM_SET and the echoed PARAM_VALUE."""
        self.conn.mav.param_set_send(
            1, 1, name.encode(), value, mavutil.mavlink.MAV_PARAM_TYPE_REAL32
        )
        return self.wait("PARAM_VALUE", lambda m: m.param_id == name, timeout_s)

    def read_param(self, name: str, timeout_s: float = 5.0) -> Any:
        self.conn.mav.param_request_read_send(1, 1, name.encode(), -1)
        return self.wait("PARAM_VALUE", lambda m: m.param_id == name, timeout_s)

    def assert_one_ack_each(self) -> None:
        """Every command sent so far got exactly one COMMAND_ACK."""
        self.drain_until_heartbeat()
        self.drain_until_heartbeat()
        assert self.acks == self.sent_commands, (dict(self.acks), dict(self.sent_commands))
