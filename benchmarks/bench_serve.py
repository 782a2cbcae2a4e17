"""``flywing serve`` holding a ground station's altitude and airspeed setpoints (issue 26): CPU
per tick against the bare JSBSim step measured in the same run, and the real-time factor,
unpaced and paced at ``--speed``.

    python benchmarks/bench_serve.py [--duration 60] [--speed 100] [--inject-speed 10]

The server is the product's own (:class:`autopilot.app.serve.Server`, the default start, the
paper's default law) on a UDP port of loopback, run by the loop ``flywing serve`` runs
(:func:`autopilot.flight.loop.run` with the server as its hook: MAVLink in and out every
10 ms of simulated time).  A pymavlink ground station sends a heartbeat and
``MAV_CMD_DO_CHANGE_ALTITUDE`` (+30 m) and ``MAV_CMD_DO_CHANGE_SPEED`` (27 m/s), which the
test of the run checks were acknowledged; then ``--duration`` simulated seconds are flown
(a) as fast as the CPU allows and (b) paced at ``--speed``.  The link-loss failsafe is off
(``gcs_timeout_s=0``): unpaced, a 1-Hz heartbeat of wall time would be seconds of simulated
time apart.  Telemetry is produced and sent all along; nothing reads it but the socket.

(c) (issue 29) ``missions/paper_sensors.toml`` served while the ground station injects a
failure or sets a SIM_* parameter every 0.25 s of wall time (GPS off and back, the pitot
stuck and back, a wind step, turbulence), unpaced (what this machine can do) and paced at
``--inject-speed``: the speed factor it keeps, against the one asked for.  (Not the motor:
SIM_ENGINE_MUL 0.7 on top of the mission's 20 % elevator fault was seen to make the default
law diverge, γ beyond 60°, which ends the flight and the figure.)
"""

from __future__ import annotations

import argparse
import socket
import statistics
import threading
import time
from pathlib import Path

from _common import bare_plant_rate, emit, load_average, say
from pymavlink import mavutil

from autopilot.app.serve import Server
from autopilot.flight.loop import run
from autopilot.model.params import params_for

mavlink = mavutil.mavlink


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


REPO = Path(__file__).resolve().parents[1]

#: What the ground station sends in turn during (c): a COMMAND_LONG (command, params) or a
#: PARAM_SET (name, value).
_INJECTIONS: tuple[tuple[object, ...], ...] = (
    (mavlink.MAV_CMD_INJECT_FAILURE, mavlink.FAILURE_UNIT_SENSOR_GPS, mavlink.FAILURE_TYPE_OFF),
    (mavlink.MAV_CMD_INJECT_FAILURE, mavlink.FAILURE_UNIT_SENSOR_GPS, mavlink.FAILURE_TYPE_OK),
    (mavlink.MAV_CMD_INJECT_FAILURE, mavlink.FAILURE_UNIT_SENSOR_AIRSPEED,
     mavlink.FAILURE_TYPE_STUCK),
    (mavlink.MAV_CMD_INJECT_FAILURE, mavlink.FAILURE_UNIT_SENSOR_AIRSPEED,
     mavlink.FAILURE_TYPE_OK),
    ("SIM_WIND_DIR", 270.0), ("SIM_WIND_SPD", 3.0), ("SIM_WIND_TURB", 1.0),
    ("SIM_WIND_TURB", 0.0), ("SIM_WIND_SPD", 0.0),
)


def _injector(gcs: object, stop: threading.Event, period_s: float) -> threading.Thread:
    """A thread sending :data:`_INJECTIONS` in turn, one every ``period_s`` of wall time."""
    mav = gcs.mav  # type: ignore[attr-defined]

    def send() -> None:
        i = 0
        while not stop.wait(period_s):
            what = _INJECTIONS[i % len(_INJECTIONS)]
            if isinstance(what[0], str):
                mav.param_set_send(1, 1, what[0].encode(), float(what[1]),  # type: ignore[arg-type]
                                   mavlink.MAV_PARAM_TYPE_REAL32)
            else:
                mav.command_long_send(1, 1, what[0], 0, what[1], what[2], 0, 0, 0, 0, 0)
            i += 1

    th = threading.Thread(target=send, daemon=True)
    th.start()
    return th


def _flight(duration_s: float, speed: float | None, mission: Path | None = None,
            inject_every_s: float = 0.0) -> dict[str, float]:
    port = _free_port()
    srv = Server(mission, [f"udpin:127.0.0.1:{port}"], "ccntsm-hsmo", gcs_timeout_s=0.0)
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                     source_component=190)
    try:
        fl = srv.flight
        gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        for _ in range(100):
            srv.step()
        home = fl.plant.home[2]
        h_target = fl.measurement.h_m - home + 30.0
        gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_CHANGE_ALTITUDE, 0, h_target, 0,
                                  mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, 0, 0, 0, 0)
        gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 0, 27.0, -1, 0, 0,
                                  0, 0)
        acks = set()
        for _ in range(500):
            srv.step()
            while (m := gcs.recv_match(blocking=False)) is not None:
                if m.get_type() == "COMMAND_ACK" and m.result == mavlink.MAV_RESULT_ACCEPTED:
                    acks.add(m.command)
        if acks != {mavlink.MAV_CMD_DO_CHANGE_ALTITUDE, mavlink.MAV_CMD_DO_CHANGE_SPEED}:
            raise SystemExit(f"the setpoints were not accepted (acks: {sorted(acks)})")
        n0, b0 = fl.sim.k, fl.burst_ticks
        n = round(duration_s / fl.dt_s)
        stop = threading.Event()
        injector = _injector(gcs, stop, inject_every_s) if inject_every_s > 0.0 else None
        e0 = len(fl.events)
        c0, w0 = time.process_time(), time.perf_counter()
        run(fl, n0 + n, on_tick=srv, speed=speed, min_sleep_s=0.002)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        stop.set()
        if injector is not None:
            injector.join()
        if fl.diverged is not None:
            raise SystemExit(f"the served flight diverged ({fl.diverged}): no figure")
        ticks = fl.sim.k - n0
        target = fl.reference.target
        injected = sum(1 for _, text, _ in fl.events[e0:]
                       if text.startswith(("failure injected", "failure ended", "parameter SIM_")))
        return {"ticks": ticks, "tick_cpu_us": cpu / ticks * 1e6,
                "x_realtime": ticks * fl.dt_s / wall, "injections": injected,
                "share_in_bursts": (fl.burst_ticks - b0) / ticks,
                "h_error_m": fl.measurement.h_m - (target[0] if target else float("nan"))}
    finally:
        srv.close()
        gcs.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated s a flight")
    ap.add_argument("--speed", type=float, default=100.0, help="the paced flight's --speed")
    ap.add_argument("--inject-speed", type=float, default=10.0,
                    help="the --speed of the flight under injections (paper_sensors)")
    args = ap.parse_args()
    load0 = load_average()
    params = params_for("printed")
    figures = {}
    sensors = REPO / "missions" / "paper_sensors.toml"
    runs: list[tuple[str, float | None, Path | None, float]] = [
        ("unpaced", None, None, 0.0), (f"speed {args.speed:g}", args.speed, None, 0.0),
        ("sensors, injected, unpaced", None, sensors, 0.25),
        (f"sensors, injected, speed {args.inject_speed:g}", args.inject_speed, sensors, 0.25)]
    for label, speed, mission, every in runs:
        b0 = bare_plant_rate(params, 0.001, chunks=10)["step_us"]["cpu_median_us"]
        r = _flight(args.duration, speed, mission, every)
        b1 = bare_plant_rate(params, 0.001, chunks=10)["step_us"]["cpu_median_us"]
        bare = statistics.median([b0, b1])
        r["bare_step_us"] = bare
        r["x_bare"] = r["tick_cpu_us"] / bare
        figures[label] = {k: round(v, 3) for k, v in r.items()}
        if speed is not None:
            r["speed_kept"] = r["x_realtime"] / speed
        say(f"serve {label:34s} ×bare {r['x_bare']:5.2f}  ×RT {r['x_realtime']:7.1f}  "
            f"{r['share_in_bursts']:6.1%} of ticks in bursts  (h − target "
            f"{r['h_error_m']:+.2f} m at the end)"
            + (f"  speed kept {r['speed_kept']:.3f} of {speed:g}" if speed else "")
            + (f", {r['injections']:.0f} injections" if every else ""))
    emit("bench_serve", "flywing serve holding a ground station's altitude and airspeed "
         "setpoints: CPU per tick ÷ the bare JSBSim step around it, and × real time",
         figures, load0, "python benchmarks/bench_serve.py")


if __name__ == "__main__":
    main()
