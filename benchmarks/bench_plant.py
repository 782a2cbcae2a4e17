"""Steps per second of the bare flywing JSBSim model at 1 ms, 2 ms and 0.5 ms steps.

    python benchmarks/bench_plant.py [--chunks 25]

Two loops per step size, both from the paper's §5.1 initial state with δe = 0
and δt = 0.4 held, in chunks of one simulated second (reset between chunks,
untimed; the aircraft stays airborne):

* ``advance``: ``FlywingPlant.advance(n)``, JSBSim's ``run()`` and nothing else
  (the bare figure that ``overhead_vs_bare`` divides by);
* ``step``: ``FlywingPlant.step(cmd)`` per step, which also writes the four
  commands and builds the SI :class:`~autopilot.core.messages.Measurement`.

The difference is what the adapter costs per tick.  Nothing is asserted.
"""

from __future__ import annotations

import argparse
import statistics

from _common import bare_plant_rate, emit, load_average, now_ns, say, spread

from autopilot.core.messages import Command
from autopilot.model.params import params_for
from autopilot.world.plant import DEFAULT_DT_S, FlywingPlant, InitialState


def step_rate(plant: FlywingPlant, ic: InitialState, chunks: int) -> dict[str, object]:
    """µs per ``plant.step(cmd)`` (command written, one run(), measurement built)."""
    n = max(1, round(1.0 / plant.dt_s))
    cmd = Command(elevator_rad=0.0, throttle=ic.throttle_pos)
    wall, cpu = [], []
    for i in range(chunks + 1):  # the first chunk is a warm-up
        plant.reset(ic)
        step = plant.step
        w0, c0 = now_ns()
        for _ in range(n):
            step(cmd)
        w1, c1 = now_ns()
        if i:
            wall.append((w1 - w0) / 1e3 / n)
            cpu.append((c1 - c0) / 1e3 / n)
    med = statistics.median(cpu)
    return {"step_us": spread(wall, cpu), "steps_per_s": round(1e6 / med),
            "x_realtime": round(1e6 / med * plant.dt_s, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chunks", type=int, default=25,
                    help="timed one-second chunks per loop and step size (default 25)")
    args = ap.parse_args()
    if args.chunks < 1:
        ap.error("--chunks must be ≥ 1")
    load0 = load_average()
    params = params_for("printed")
    ic = InitialState()
    figures: dict[str, object] = {}
    for label, factor in (("dt_1x", 1.0), ("dt_2x", 2.0), ("dt_0.5x", 0.5)):
        dt = DEFAULT_DT_S * factor
        say(f"bench_plant: dt = {dt * 1e3:g} ms")
        plant = FlywingPlant(params, dt_s=dt)
        bare = bare_plant_rate(params, dt, ic, chunks=args.chunks, plant=plant)
        with_meas = step_rate(plant, ic, args.chunks)
        adapter_us = (with_meas["step_us"]["cpu_median_us"]  # type: ignore[index]
                      - bare["step_us"]["cpu_median_us"])
        figures[label] = {
            "dt_s": dt,
            "advance": bare,
            "step_with_measurement": with_meas,
            "adapter_cost_us": round(adapter_us, 3),
        }
    emit(
        "bench_plant",
        "JSBSim flywing model alone: µs per step and steps/s with plant.advance(n) (run() only) "
        "and with plant.step(cmd) (commands written + Measurement built), at dt = 1, 2 and "
        "0.5 ms; wall and process-CPU medians over one-simulated-second chunks from the "
        "paper's §5.1 state, δe = 0, δt = 0.4 held, reset (untimed) between chunks. "
        "steps_per_s and x_realtime (= steps/s · dt) from the CPU median; adapter_cost_us = "
        "step − advance (CPU).",
        figures,
        load0,
        "python benchmarks/bench_plant.py",
    )


if __name__ == "__main__":
    main()
