"""Tune TECS for the flywing on its tuning mission (missions/tecs_tuning.toml), reproducibly.

    python tools/tune_tecs.py [--maxfev N] [--mission PATH]

Starts from ArduPlane's defaults (``paper-exact`` of ``tecs``) with TRIM_THROTTLE set to the
flywing's measured cruise throttle, and minimises, with scipy's bounded Powell method over
the parameters in :data:`TUNED` (each mapped to [0, 1] within its bounds),

    J = RMS(e_h)/1 m + RMS(e_v)/0.5 m/s + 0.05·RMS(δė)/(1 rad/s) + 0.05·RMS(δṫ)/(1 /s)
        (+ 100 if the flight diverges)

over the whole flight, the command rates taken over 20 ms (TECS's update period) so that a
held command is not counted as a jump.  Every flight is deterministic (JSBSim, no noise):
the same command prints the same result.  The evaluation missions are never flown here.
Prints each evaluation and, at the end, the best flight's values (to paste into
``autopilot/controllers/tecs/registry.py``, TUNED_TECS / TUNED_PITCH) and the cost of the start and
of the best.  ``--maxfev`` bounds the optimiser's flights (one more is flown at the start);
the sequence of flights does not depend on it, so a shorter run's result is the best of the
first flights of a longer one.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from autopilot.controllers.tecs import registry as tecs  # noqa: E402
from autopilot.flight.loop import Flight  # noqa: E402
from autopilot.mission.mission import Mission, load_mission  # noqa: E402
from autopilot.output.runner import fly  # noqa: E402

MISSION = REPO / "missions" / "tecs_tuning.toml"
#: The flywing's cruise throttle (book drag, level at 25 m/s: autopilot.model.dynamics.trim),
#: as an ArduPlane user measures and sets TRIM_THROTTLE before tuning.
TRIM_THROTTLE_PCT = 33.4
#: (parameter, lower bound, upper bound): the values tuned (ArduPlane units).
TUNED: tuple[tuple[str, float, float], ...] = (
    ("TECS_TIME_CONST", 3.0, 10.0),
    ("TECS_THR_DAMP", 0.1, 1.0),
    ("TECS_INTEG_GAIN", 0.0, 0.5),
    ("TECS_PTCH_DAMP", 0.0, 1.0),
    ("TECS_SINK_MIN", 0.5, 20.0),
    ("PTCH_RATE_P", 0.0, 2.0),
    ("PTCH_RATE_I", 0.0, 2.0),
    ("PTCH_RATE_FF", 0.0, 2.0),
    ("PTCH2SRV_TCONST", 0.2, 1.5),
)
RATE_WINDOW_S = 0.02


class _Activity:
    """RMS of the elevator and throttle command rates over RATE_WINDOW_S, fed every tick."""

    def __init__(self, dt_s: float) -> None:
        self.lag = max(1, round(RATE_WINDOW_S / dt_s))
        self.window_s = self.lag * dt_s
        self.de: list[float] = []
        self.dt: list[float] = []

    def __call__(self, fl: Flight) -> None:
        self.de.append(fl.command.elevator_rad)
        self.dt.append(fl.command.throttle)

    def rms(self) -> tuple[float, float]:
        de, dt = np.array(self.de), np.array(self.dt)
        if de.size <= self.lag:
            return 0.0, 0.0
        rde = (de[self.lag:] - de[:-self.lag]) / self.window_s
        rdt = (dt[self.lag:] - dt[:-self.lag]) / self.window_s
        return float(np.sqrt(np.mean(rde**2))), float(np.sqrt(np.mean(rdt**2)))


def cost(mission: Mission, values: dict[str, float]) -> tuple[float, dict[str, float]]:
    """J of one flight of ``mission``: ArduPlane's defaults with ``values`` applied."""
    cfg = tecs.with_params(tecs.config_named("paper-exact"), values)
    act = _Activity(mission.dt_s)
    r = fly(mission, "tecs", config=cfg, log_rate_hz=1.0, keep_rows=False, on_tick=act)
    assert r.metrics is not None
    w = r.metrics.window(mission.score_from_s)
    rde, rdt = act.rms()
    j = w.e_h_rms_m / 1.0 + w.e_v_rms_mps / 0.5 + 0.05 * rde + 0.05 * rdt
    if r.diverged or not math.isfinite(j):
        j = 100.0 + (0.0 if not math.isfinite(j) else j)
    return j, {"e_h_rms_m": w.e_h_rms_m, "e_v_rms_mps": w.e_v_rms_mps, "de_rate_rms": rde,
               "dt_rate_rms": rdt, "diverged": float(r.diverged)}


def main() -> int:
    """Run the optimisation and print the tuned set."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--maxfev", type=int, default=120, help="flights at most (default 120)")
    ap.add_argument("--mission", type=Path, default=MISSION)
    args = ap.parse_args()
    mission = load_mission(args.mission)
    start = tecs.param_values(tecs.config_named("paper-exact"))
    start["TRIM_THROTTLE"] = TRIM_THROTTLE_PCT
    lo = np.array([b[1] for b in TUNED])
    hi = np.array([b[2] for b in TUNED])
    x0 = np.array([(start[n] - a) / (b - a) for (n, a, b) in TUNED])
    n_eval = 0
    best: list[Any] = [math.inf, {}, {}]  # J, values, parts of the best flight so far

    def values_of(x: np.ndarray) -> dict[str, float]:
        v = lo + np.clip(x, 0.0, 1.0) * (hi - lo)
        return {"TRIM_THROTTLE": TRIM_THROTTLE_PCT,
                **{n: round(float(val), 4) for (n, _, _), val in zip(TUNED, v, strict=True)}}

    def objective(x: np.ndarray) -> float:
        nonlocal n_eval
        n_eval += 1
        vals = values_of(x)
        j, parts = cost(mission, vals)
        if j < best[0]:
            best[:] = [j, vals, parts]
        print(f"{n_eval:4d} J={j:9.4f} e_h={parts['e_h_rms_m']:.3f} m "
              f"e_v={parts['e_v_rms_mps']:.3f} m/s δė={parts['de_rate_rms']:.3f} "
              f"δṫ={parts['dt_rate_rms']:.3f} "
              + " ".join(f"{n}={vals[n]:g}" for n, _, _ in TUNED), flush=True)
        return j

    j0 = objective(x0)
    minimize(objective, x0, method="Powell", bounds=[(0.0, 1.0)] * len(TUNED),
             options={"maxfev": args.maxfev, "xtol": 0.02, "ftol": 1e-3})
    j1, vals, parts = best
    print(f"\nstart (ArduPlane defaults, TRIM_THROTTLE {TRIM_THROTTLE_PCT} %): J = {j0:.4f}")
    print(f"best of {n_eval} flights: J = {j1:.4f}  ({parts})")
    print("tuned values:")
    for n, v in vals.items():
        print(f"  {n} = {v:g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
