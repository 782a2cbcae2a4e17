"""The paper's §5 claims, as the physics of this plant gives them (README, "The paper's claims").

Flies ``missions/paper.toml`` with all four schemes (flywing default) and
asserts what was measured — including where the paper's claim does NOT hold,
so a change that alters the picture shows up here and the README must follow.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from autopilot.controllers.paper.scheme import SCHEMES
from autopilot.mission.mission import load_mission
from autopilot.output.runner import FlightResult, fly

PAPER = Path(__file__).resolve().parent.parent / "missions" / "paper.toml"
QUIET = ((5.0, 10.0), (20.0, 35.0), (40.0, 50.0), (56.0, 65.0))


#: The claims are judged in the paper's observer structure (README, "The paper's claims"):
#: the default measures Ḣ, Ḧ, V̇ and so passes the printed profile's step in Ḣ_d straight
#: into δe at 10 s (tests/test_scheme.py bounds that separately).
CLAIMS_CONFIG = "full-order"


@pytest.fixture(scope="module")
def runs() -> dict[str, FlightResult]:
    mission = load_mission(PAPER)
    return {c: fly(mission, c, config=CLAIMS_CONFIG) for c in SCHEMES}


def _rms(r: FlightResult, col: str, lo: float, hi: float = np.inf) -> float:
    t, x = r.column("t_s"), r.column(col)
    sel = (t >= lo) & (t < hi)
    return float(np.sqrt(np.mean(x[sel] ** 2)))


def _peak(r: FlightResult, col: str, lo: float, hi: float) -> float:
    t, x = r.column("t_s"), r.column(col)
    return float(np.max(np.abs(x[(t >= lo) & (t < hi)])))


def test_all_four_complete_with_the_default(runs: dict[str, FlightResult]) -> None:
    for c, r in runs.items():
        assert not r.diverged, f"{c} diverged at {r.divergence_time_s}: {r.divergence_cause}"


def test_hsmo_schemes_track_better_than_eso_schemes(runs: dict[str, FlightResult]) -> None:
    for hsmo in ("ccntsm-hsmo", "cndi-hsmo"):
        for eso in ("ccntsm-eso", "cndi-eso"):
            for col in ("e_h_m", "e_v_mps"):
                assert _rms(runs[hsmo], col, 0.0) < 0.5 * _rms(runs[eso], col, 0.0), (hsmo, eso)


def test_worst_is_ccntsm_eso_not_cndi_eso(runs: dict[str, FlightResult]) -> None:
    """Paper: CNDI+ESO tracks worst.  Here CCNTSM+ESO does (README explains why)."""
    assert _rms(runs["ccntsm-eso"], "e_h_m", 0.0) > _rms(runs["cndi-eso"], "e_h_m", 0.0)
    assert _rms(runs["ccntsm-eso"], "e_v_mps", 0.0) > _rms(runs["cndi-eso"], "e_v_mps", 0.0)


def test_ccntsm_hsmo_has_the_smaller_convergence_bound(runs: dict[str, FlightResult]) -> None:
    """Paper: the proposed method's convergence bound is smaller than CNDI+HSMO's.  Holds."""
    a, b = runs["ccntsm-hsmo"], runs["cndi-hsmo"]
    for lo, hi in QUIET:
        assert _rms(a, "e_h_m", lo, hi) < _rms(b, "e_h_m", lo, hi), (lo, hi)
        assert _rms(a, "e_v_mps", lo, hi) < _rms(b, "e_v_mps", lo, hi), (lo, hi)


def test_throttle_fault_transient_is_larger_for_ccntsm_hsmo(runs: dict[str, FlightResult]) -> None:
    """Paper: CNTSM+HSMO recovers faster after the 15 s fault.  Not here: its e_v dip is larger."""
    a, b = runs["ccntsm-hsmo"], runs["cndi-hsmo"]
    assert _peak(a, "e_v_mps", 15.0, 20.0) > 1.3 * _peak(b, "e_v_mps", 15.0, 20.0)


@pytest.mark.parametrize("controller", ["ccntsm-hsmo", "ccntsm-eso"])
def test_commands_are_continuous(controller: str) -> None:
    """δe and δt have no jumps: their largest change per tick halves when the tick halves.

    (A command with a jump keeps its largest per-tick change whatever the tick.)
    Measured over 0-12 s, which holds the printed profile's 10 s corner: ratio 2.0.
    """
    mission = load_mission(PAPER)
    steps = {}
    for dt in (0.001, 0.0005):
        r = fly(replace(mission, duration_s=12.0, dt_s=dt), controller, config=CLAIMS_CONFIG)
        steps[dt] = (float(np.max(np.abs(np.diff(r.column("elevator_cmd_rad")[1:])))),
                     float(np.max(np.abs(np.diff(r.column("throttle_cmd")[1:])))))
    for i, name in enumerate(("elevator", "throttle")):
        ratio = steps[0.001][i] / steps[0.0005][i]
        assert ratio > 1.7, f"{controller} {name}: per-tick change ratio {ratio:.2f} (jump?)"
