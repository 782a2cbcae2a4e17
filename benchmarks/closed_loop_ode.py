"""The four schemes on the reference ODE through the paper's scenario: tracking figures and cost.

Plant: ``tests/odesim.py`` (RK4 of ``model.rhs`` at 1 ms, command held over the step, the
paper's 3 sin t headwind through its rate, 20 % throttle loss at 15 s, 20 % elevator loss at
35 s, the airframe's travel limits, full-state measurement, ρ = 1.2682 kg/m³).  Reference: the
paper's printed profile (``--reference paper-exact``, as ``missions/paper.toml``) or its smoothed
version.  For every scheme and configuration it prints, as JSON: whether and when the flight
diverged (and why), RMS and max |e_h| (m) and |e_v| (m/s) over the part flown and over the
windows 0–15, 15–35 and 35–65 s, and the mean wall time per ``Scheme.update`` call (µs).

Run: ``python benchmarks/closed_loop_ode.py`` (about a minute: 8 flights of 65 s).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

_REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(_REPO))
sys.path.insert(0, str(_REPO / "tests"))

from odesim import OdeRun, OdeScenario, simulate  # noqa: E402

from autopilot.controllers.paper.scheme import SCHEMES, make_scheme  # noqa: E402
from autopilot.core.messages import Command, Measurement  # noqa: E402
from autopilot.guidance.shaping import REFERENCE_MODES, PaperReference  # noqa: E402
from autopilot.model.params import params_for  # noqa: E402

WINDOWS_S = ((0.0, 15.0), (15.0, 35.0), (35.0, 65.0))


def _figures(run: OdeRun, t0: float, t1: float) -> dict[str, float | None]:
    def clean(v: float) -> float | None:
        return None if math.isnan(v) else round(v, 4)

    return {
        "e_h_rms_m": clean(run.rms("e_h_m", t0, t1)),
        "e_h_max_m": clean(run.max_abs("e_h_m", t0, t1)),
        "e_v_rms_mps": clean(run.rms("e_v_mps", t0, t1)),
        "e_v_max_mps": clean(run.max_abs("e_v_mps", t0, t1)),
    }


def fly(name: str, config: str, reference: str, duration_s: float,
        actuator_limits: bool) -> dict[str, Any]:
    """One flight; the figures as a dict."""
    scheme = make_scheme(name, params_for("printed"), config, 0.001)
    inner = scheme.update
    spent = [0.0, 0]

    def timed(m: Measurement, ref: Any) -> tuple[Command, Any]:
        t0 = time.perf_counter()
        out = inner(m, ref)
        spent[0] += time.perf_counter() - t0
        spent[1] += 1
        return out

    setattr(scheme, "update", timed)  # noqa: B010  (time only the controller's tick)
    sc = OdeScenario(duration_s=duration_s, actuator_limits=actuator_limits)
    t_wall = time.perf_counter()
    run = simulate(scheme, PaperReference(reference).update, sc)  # type: ignore[arg-type]
    wall = time.perf_counter() - t_wall
    t_end = float(run.t_s[-1]) + run.dt_s if run.t_s.size else 0.0
    out: dict[str, Any] = {
        "scheme": name,
        "config": config,
        "diverged": run.diverged,
        "divergence_time_s": run.divergence_time_s,
        "divergence_cause": run.divergence_cause,
        "flown_s": round(t_end, 3),
        "all": _figures(run, 0.0, t_end),
    }
    for t0, t1 in WINDOWS_S:
        out[f"{t0:g}-{t1:g}s"] = _figures(run, t0, min(t1, t_end))
    out["saturated_s"] = round(float(np.sum(run.saturated)) * run.dt_s, 3)
    out["min_throttle_pos"] = round(float(np.min(run.throttle_pos)), 4)
    out["us_per_update"] = round(1e6 * spent[0] / max(spent[1], 1), 1)
    out["us_per_tick_total"] = round(1e6 * wall / max(spent[1], 1), 1)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reference", choices=REFERENCE_MODES, default="paper-exact")
    ap.add_argument("--duration", type=float, default=65.0, help="simulated seconds")
    ap.add_argument("--no-actuator-limits", action="store_true",
                    help="no travel limits or δT hard stop (the reading of "
                         "docs/model.md#op-actuators)")
    ap.add_argument("--schemes", default=",".join(SCHEMES))
    ap.add_argument("--configs", default="default,paper-exact")
    a = ap.parse_args()
    rows = [fly(n, c, a.reference, a.duration, not a.no_actuator_limits)
            for c in a.configs.split(",") for n in a.schemes.split(",")]
    print(json.dumps({
        "plant": "reference ODE (tests/odesim.py), RK4 1 ms, ZOH, printed drag 0.43",
        "reference": a.reference,
        "actuator_limits": not a.no_actuator_limits,
        "duration_s": a.duration,
        "results": rows,
    }, indent=1))


if __name__ == "__main__":
    main()
