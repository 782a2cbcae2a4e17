"""The committed paper results (docs/results/*/summary.json, the README's tables) are what the
code flies today.

`python tools/paper_results.py` wrote those files; any change to the plant, the
observers, the laws or the runner that moves a figure must regenerate them.
Compared to a relative 1e-6 (the figures are RMS and max values over 65 s; a
change of the numerics shows far above that, libm's last-bit differences
between machines far below).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from autopilot.mission.mission import load_mission
from autopilot.output.runner import fly

REPO = Path(__file__).resolve().parents[1]
RESULTS = {"paper-default": "default", "paper-full-order": "full-order",
           "paper-exact": "paper-exact"}
KEYS = ("e_h_rms_m", "e_h_max_m", "e_v_rms_mps", "e_v_max_mps", "saturated_s")


def _cases() -> list[tuple[str, str, dict[str, object]]]:
    out = []
    for folder, config in RESULTS.items():
        summary = json.loads((REPO / "docs" / "results" / folder / "summary.json")
                             .read_text(encoding="utf-8"))
        assert summary["mission"] == "paper"
        for controller, s in summary["controllers"].items():
            assert s["config"] == config
            out.append((config, controller, s))
    return out


@pytest.mark.parametrize(("config", "controller", "expected"), _cases(),
                         ids=lambda v: v if isinstance(v, str) else "")
def test_paper_results_are_current(config: str, controller: str,
                                   expected: dict[str, object]) -> None:
    r = fly(load_mission(REPO / "missions" / "paper.toml"), controller, config=config,
            log_rate_hz=1.0, keep_rows=False)
    assert r.diverged == expected["diverged"]
    assert r.divergence_time_s == pytest.approx(expected["divergence_time_s"], abs=1e-9)
    assert r.metrics is not None
    w = r.metrics.window(0.0)
    got = {"e_h_rms_m": w.e_h_rms_m, "e_h_max_m": w.e_h_max_m, "e_v_rms_mps": w.e_v_rms_mps,
           "e_v_max_mps": w.e_v_max_mps, "saturated_s": r.saturated_s}
    for k in KEYS:
        assert got[k] == pytest.approx(expected[k], rel=1e-6), (
            f"{controller} ({config}): {k} is {got[k]!r}, docs/results says {expected[k]!r}: "
            "run python tools/paper_results.py")
