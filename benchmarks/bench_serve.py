"""``flywing serve`` holding a ground station's altitude and airspeed setpoints (issue 26): CPU
per tick against the bare JSBSim step measured in the same run, and the real-time factor,
unpaced and paced at ``--speed``.

    python benchmarks/bench_serve.py [--duration 60] [--speed 100]

The server is the product's own (:class:`autopilot.app.serve.Server`, the default start, the
paper's default law) on a UDP port of loopback, run by the loop ``flywing serve`` runs
(:func:`autopilot.flight.loop.run` with the server as its hook: MAVLink in and out every
10 ms of simulated time).  A pymavlink ground station sends a heartbeat and
``MAV_CMD_DO_CHANGE_ALTITUDE`` (+30 m) and ``MAV_CMD_DO_CHANGE_SPEED`` (27 m/s), which the
test of the run checks were acknowledged; then ``--duration`` simulated seconds are flown
(a) as fast as the CPU allows and (b) paced at ``--speed``.  The link-loss failsafe is off
(``gcs_timeout_s=0``): unpaced, a 1-Hz heartbeat of wall time would be seconds of simulated
time apart.  Telemetry is produced and sent all along; nothing reads it but the socket.
"""

from __future__ import annotations

import argparse
import socket
import statistics
import time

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


def _flight(duration_s: float, speed: float | None) -> dict[str, float]:
    port = _free_port()
    srv = Server(None, [f"udpin:127.0.0.1:{port}"], "ccntsm-hsmo", gcs_timeout_s=0.0)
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
        c0, w0 = time.process_time(), time.perf_counter()
        run(fl, n0 + n, on_tick=srv, speed=speed, min_sleep_s=0.002)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        ticks = fl.sim.k - n0
        target = fl.reference.target
        return {"ticks": ticks, "tick_cpu_us": cpu / ticks * 1e6,
                "x_realtime": ticks * fl.dt_s / wall,
                "share_in_bursts": (fl.burst_ticks - b0) / ticks,
                "h_error_m": fl.measurement.h_m - (target[0] if target else float("nan"))}
    finally:
        srv.close()
        gcs.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated s a flight")
    ap.add_argument("--speed", type=float, default=100.0, help="the paced flight's --speed")
    args = ap.parse_args()
    load0 = load_average()
    params = params_for("printed")
    figures = {}
    for label, speed in (("unpaced", None), (f"speed {args.speed:g}", args.speed)):
        b0 = bare_plant_rate(params, 0.001, chunks=10)["step_us"]["cpu_median_us"]
        r = _flight(args.duration, speed)
        b1 = bare_plant_rate(params, 0.001, chunks=10)["step_us"]["cpu_median_us"]
        bare = statistics.median([b0, b1])
        r["bare_step_us"] = bare
        r["x_bare"] = r["tick_cpu_us"] / bare
        figures[label] = {k: round(v, 3) for k, v in r.items()}
        say(f"serve {label:12s} ×bare {r['x_bare']:5.2f}  ×RT {r['x_realtime']:7.1f}  "
            f"{r['share_in_bursts']:6.1%} of ticks in bursts  (h − target "
            f"{r['h_error_m']:+.2f} m at the end)")
    emit("bench_serve", "flywing serve holding a ground station's altitude and airspeed "
         "setpoints: CPU per tick ÷ the bare JSBSim step around it, and × real time",
         figures, load0, "python benchmarks/bench_serve.py")


if __name__ == "__main__":
    main()
