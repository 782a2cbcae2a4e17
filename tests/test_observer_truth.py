"""On the JSBSim plant, the default HSMO's estimates follow the truth the runner logs.

The truth comes from the plant alone (backward differences of V sin γ and V,
and D = e⁽ⁿ⁾ − known input), so this checks the observers, the known input
the scheme feeds them, and the truth columns, against each other.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from autopilot.mission.mission import load_mission
from autopilot.output.runner import FlightResult, fly

PAPER = Path(__file__).resolve().parent.parent / "missions" / "paper.toml"


@pytest.fixture(scope="module", params=["full-order", "default"])
def run(request: pytest.FixtureRequest) -> FlightResult:
    """The paper mission's first 30 s in the paper's observer structure (full-order) and
    in the default (Ḣ, Ḧ, V̇ measured: their "estimates" are the measurement)."""
    return fly(replace(load_mission(PAPER), duration_s=30.0), "ccntsm-hsmo",
               config=request.param)


def _window(r: FlightResult, col: str, lo: float, hi: float) -> np.ndarray:
    t = r.column("t_s")
    return r.column(col)[(t >= lo) & (t < hi)]


@pytest.mark.parametrize("ch", ["h", "v"])
def test_disturbance_estimate_follows_the_throttle_fault_step(run: FlightResult, ch: str) -> None:
    """After the 15 s fault D jumps by ~10³; D̂ catches it and then tracks within 2 % RMS."""
    true = _window(run, f"d_{ch}_true", 20.0, 30.0)
    est = _window(run, f"d_{ch}_hat", 20.0, 30.0)
    before = _window(run, f"d_{ch}_true", 5.0, 14.0)
    assert np.sqrt(np.mean(true**2)) > 20 * np.sqrt(np.mean(before**2))  # the step is real
    err = np.sqrt(np.mean((est - true) ** 2)) / np.sqrt(np.mean(true**2))
    assert err < 0.02, f"D_{ch}: estimate off by {100 * err:.2f} % RMS"


@pytest.mark.parametrize(("col", "bound"), [("e_h_dot", 0.01), ("e_h_ddot", 0.1),
                                            ("e_v_dot", 0.1)])
def test_derivative_estimates_follow_the_truth(run: FlightResult, col: str, bound: float
                                               ) -> None:
    """Quiet window 20-30 s: max |estimate − truth| against the truth's own RMS there.

    Measured, full-order: 1.1e-4, 0.042 and 0.054 of the RMS.  (The third derivatives chatter
    by more than their quiet-window RMS with these L and are not bounded here.)  The default
    measures them: Ḣ and Ḧ to within the same bounds, V̇ to 2.06× its RMS — its wind share is
    seen through a 0.1-s filter that lags the 3·sin t wind (README, the default's quiet
    windows) — bounded at 3× for the default.
    """
    if col == "e_v_dot" and run.config == "default":
        bound = 3.0
    true, est = _window(run, f"{col}_true", 20.0, 30.0), _window(run, f"{col}_hat", 20.0, 30.0)
    rms = float(np.sqrt(np.mean(true**2)))
    assert rms > 1e-3, f"{col}: the window must carry a signal"
    err = float(np.max(np.abs(est - true)))
    assert err < bound * rms, f"{col}: max |est − true| {err:.4g} vs RMS {rms:.4g}"
