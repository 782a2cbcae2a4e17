"""Tune TECS for the flywing on its tuning set, reproducibly: missions/tuning/tecs_tuning.toml
(book drag with realistic sensors, turbulence, wind and a throttle loss) and
missions/tuning/tecs_tuning_printed.toml (the printed-drag airframe of the paper's missions
with a sine wind, turbulence and an elevator loss).

    python tools/tune_tecs.py [--starts N] [--maxfev N] [--jobs N] [--mission PATH ...]

A multi-start search within ArduPilot's documented ranges: from ArduPilot's defaults (the
``paper-exact`` configuration of ``tecs``, set up for the flywing) and from ``N − 1`` more
starts drawn uniformly in the ranges (seeded, so the same command draws the same starts),
scipy's bounded Powell method minimises, over the parameters in :data:`TUNED` (each mapped
to [0, 1] within its range),

    J = RMS(e_h)/1 m + RMS(e_v)/0.5 m/s + 0.1·TV(δe)/T/(1 rad/s) + 0.1·TV(δt)/T/(1 /s)
        (+ 100 if the flight diverges)

summed over the tuning set's flights, each over the whole flight: the tracking the
evaluation reports, and control activity as it reports it (the total variation of each
command, here per second of flight).  Each start
runs until Powell's own tolerances stop it (xtol 0.01 of the range, ftol 1e-4) or
``--maxfev`` flights.  The set-up values (throttle range, TECS_CLMB_MAX, TECS_SINK_MIN,
airspeeds, trims) are measured, not tuned (docs/tecs.md "Set-up").

Every flight is deterministic (JSBSim, and the mission's seeded turbulence and sensor
noise): the same command prints the same result.  The evaluation missions are never flown
here.  Prints each start's result and at the end the best values (to paste into
``autopilot/controllers/tecs/registry.py``, TUNED) with the parameters that ended at a bound.
"""

from __future__ import annotations

import argparse
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from autopilot import controllers  # noqa: E402
from autopilot.controllers.tecs import registry as tecs  # noqa: E402
from autopilot.mission.mission import Mission, MissionError, load_mission  # noqa: E402
from autopilot.output.runner import fly  # noqa: E402

MISSIONS = (REPO / "missions" / "tuning" / "tecs_tuning.toml",
            REPO / "missions" / "tuning" / "tecs_tuning_printed.toml")
#: The parameters tuned: the gains of the energy loops and the pitch controller, each within
#: ArduPilot's documented range (autopilot.tick.ap_tecs.TECS_RANGES, ap_pitch.PITCH_RANGES).
TUNED: tuple[str, ...] = (
    "TECS_TIME_CONST", "TECS_THR_DAMP", "TECS_INTEG_GAIN", "TECS_PTCH_DAMP", "TECS_SPDWEIGHT",
    "TECS_VERT_ACC", "PTCH_RATE_P", "PTCH_RATE_I", "PTCH_RATE_D", "PTCH_RATE_FF",
    "PTCH2SRV_TCONST",
)
W_ACTIVITY = 0.1


def bounds(name: str) -> tuple[float, float]:
    """ArduPilot's documented range of ``name``."""
    p = tecs.TECS_PARAMS.get(name)
    return p.lo, p.hi


def cost(mission: Mission, values: dict[str, float], controller: str = "tecs"
         ) -> tuple[float, dict[str, float]]:
    """J of one flight of ``mission``: TECS's paper-exact configuration with ``values``, or
    (``controller`` another) that controller's default configuration."""
    cfg = (tecs.with_params(tecs.config_named("paper-exact"), values) if controller == "tecs"
           else None)
    r = fly(mission, controller, config=cfg, log_rate_hz=1.0, keep_rows=False)
    met = r.metrics
    assert met is not None
    w = met.window(mission.score_from_s)
    t = max(r.sim_time_s, 1e-9)
    ae, at = met.tv_elevator_rad / t, met.tv_throttle / t
    # (no sample in the window — a flight that diverged at once — has no figure: NaN)
    e_h = math.nan if w.e_h_rms_m is None else w.e_h_rms_m
    e_v = math.nan if w.e_v_rms_mps is None else w.e_v_rms_mps
    j = e_h / 1.0 + e_v / 0.5 + W_ACTIVITY * (ae + at)
    if r.diverged or not math.isfinite(j):
        j = 100.0 + (0.0 if not math.isfinite(j) else j)
    return j, {"e_h_rms_m": e_h, "e_v_rms_mps": e_v, "de_tv_ps": ae,
               "dt_tv_ps": at, "diverged": float(bool(r.diverged)),
               "saturated_s": r.saturated_s}


def _values(x: np.ndarray) -> dict[str, float]:
    out = {}
    for name, xi in zip(TUNED, np.clip(x, 0.0, 1.0), strict=True):
        lo, hi = bounds(name)
        out[name] = round(float(lo + xi * (hi - lo)), 4)
    return out


def set_cost(missions: list[Mission], values: dict[str, float], controller: str = "tecs"
             ) -> tuple[float, dict[str, float]]:
    """J summed over ``missions``, and each mission's parts (keys prefixed by its name)."""
    total, parts = 0.0, dict[str, float]()
    for m in missions:
        j, p = cost(m, values, controller)
        total += j
        parts |= {f"{m.name}.{k}": v for k, v in p.items()} | {f"{m.name}.J": j}
    return total, parts


def run_start(args: tuple[int, list[float], list[str], int]) -> dict[str, Any]:
    """One Powell search from ``x0`` (in [0, 1]ⁿ): its best flight."""
    index, x0, mission_paths, maxfev = args
    missions = [load_mission(Path(p)) for p in mission_paths]
    best: dict[str, Any] = {"j": math.inf}
    n = 0

    def objective(x: np.ndarray) -> float:
        nonlocal n
        n += 1
        vals = _values(x)
        j, parts = set_cost(missions, vals)
        if j < best["j"]:
            best.update(j=j, values=vals, parts=parts)
        print(f"[start {index}] {n:4d} J={j:8.4f} " + " ".join(
            f"{k}={v:.3f}" for k, v in parts.items() if k.endswith(("e_h_rms_m", "e_v_rms_mps"))),
            flush=True)
        return j

    j0 = objective(np.array(x0))
    res = minimize(objective, np.array(x0), method="Powell", bounds=[(0.0, 1.0)] * len(TUNED),
                   options={"maxfev": maxfev, "xtol": 0.01, "ftol": 1e-4})
    best.update(start=index, j_start=j0, flights=n, converged=bool(res.success),
                message=str(res.message))
    return best


def _count(text: str) -> int:
    """An argparse type: an integer ≥ 1."""
    n = int(text)
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be ≥ 1, got {n}")
    return n


def main() -> int:
    """Run the search and print the tuned set."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--starts", type=_count, default=4, help="starts (default 4: ArduPilot's "
                    "defaults and 3 random)")
    ap.add_argument("--maxfev", type=_count, default=400, help="flights per start at most")
    ap.add_argument("--jobs", type=_count, default=2, help="starts searched at once")
    ap.add_argument("--mission", type=Path, nargs="+", default=list(MISSIONS))
    ap.add_argument("--from-tuned", action="store_true", help="the first start is the "
                    "registry's tuned set (a refinement pass), not ArduPilot's defaults")
    ap.add_argument("--score", metavar="CONTROLLER", help="only print J of CONTROLLER's "
                    "default configuration (tecs: the tuned set) on the tuning set")
    args = ap.parse_args()
    if args.score and args.score not in controllers.names():
        ap.error(f"--score: unknown controller {args.score!r} (registered: "
                 f"{', '.join(controllers.names())})")
    try:
        missions = [load_mission(p) for p in args.mission]  # (refused here, before a search)
    except MissionError as exc:
        ap.error(str(exc))
    if args.score:
        vals = ({k: v for k, v in tecs.param_values(tecs.config_named("default")).items()
                 if k in TUNED} if args.score == "tecs" else {})
        j, parts = set_cost(missions, vals, args.score)
        print(f"{args.score}: J = {j:.4f}  {parts}")
        return 0
    start_vals = tecs.param_values(tecs.config_named("default" if args.from_tuned
                                                     else "paper-exact"))
    x_default = [(start_vals[n] - bounds(n)[0]) / (bounds(n)[1] - bounds(n)[0]) for n in TUNED]
    x_default = [min(1.0, max(0.0, x)) for x in x_default]  # (upstream defaults off-range)
    rng = np.random.default_rng(27)
    starts = [x_default] + [list(rng.uniform(0.0, 1.0, len(TUNED)))
                            for _ in range(args.starts - 1)]
    tasks = [(i, x, [str(p) for p in args.mission], args.maxfev) for i, x in enumerate(starts)]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(run_start, tasks))
    for r in results:
        print(f"start {r['start']}: J {r['j_start']:.4f} -> {r['j']:.4f} in {r['flights']} "
              f"flights ({r['message']}); {r['parts']}")
    best = min(results, key=lambda r: r["j"])
    print(f"\nbest: start {best['start']}, J = {best['j']:.4f}  ({best['parts']})")
    print("tuned values (TUNED):")
    for name, v in best["values"].items():
        lo, hi = bounds(name)
        at = " (within 1 % of its lower bound)" if v <= lo + 0.01 * (hi - lo) else (
            " (within 1 % of its upper bound)" if v >= hi - 0.01 * (hi - lo) else "")
        print(f"  {name} = {v:g}{at}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
