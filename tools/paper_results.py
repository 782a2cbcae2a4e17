"""Regenerate the README's paper results: the three configurations, all four schemes and the
TECS baseline (its paper-exact run is ArduPlane's defaults, docs/tecs.md), and ablations.

    python tools/paper_results.py [--out docs/results] [--no-ablation]

Writes ``<out>/paper-default/``, ``<out>/paper-full-order/`` and ``<out>/paper-exact/``
(comparison.md, summary.json, figures; CSVs are not committed), ``<out>/windows.md`` (RMS
errors in the quiet windows between events, the paper's "convergence
bound"), and ``<out>/ablation.md``: ``ccntsm-hsmo`` flown with the paper-exact
configuration plus one flywing choice at a time, and the full-order configuration minus one,
so that each deviation from the paper is measured on its own.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from autopilot import controllers  # noqa: E402
from autopilot.app.cli import main as cli_main  # noqa: E402
from autopilot.controllers.paper.ccntsm import PAPER_EXACT_CCNTSM  # noqa: E402
from autopilot.controllers.paper.gains import FLYWING_GUARD, PAPER_EXACT_GUARD  # noqa: E402
from autopilot.controllers.paper.scheme import (  # noqa: E402
    SchemeConfig,
    full_order_config,
    paper_exact_config,
)
from autopilot.mission.mission import load_mission  # noqa: E402
from autopilot.output.runner import FlightResult, fly  # noqa: E402

WINDOWS = ((5.0, 10.0), (20.0, 35.0), (40.0, 50.0), (56.0, 65.0))


#: configuration → its results folder under docs/results.
FOLDERS = {"default": "paper-default", "full-order": "paper-full-order",
           "paper-exact": "paper-exact"}


def windows_table(out: Path) -> str:
    """Quiet-window RMS of e_h and e_v from each run's CSVs."""
    lines = ["| config | controller | " + " | ".join(
        f"e_h {a:g}–{b:g} s (m)" for a, b in WINDOWS) + " | " + " | ".join(
        f"e_v {a:g}–{b:g} s (m/s)" for a, b in WINDOWS) + " |",
        "|---|---|" + "---|" * (2 * len(WINDOWS))]
    for cfg in FOLDERS.values():
        for c in controllers.names():  # the paper's four schemes and TECS
            path = out / cfg / c / "timeseries.csv"
            a = np.genfromtxt(path, delimiter=",", names=True)
            cells_h, cells_v = [], []
            for lo, hi in WINDOWS:
                sel = (a["t_s"] >= lo) & (a["t_s"] < hi)
                if not sel.any():
                    cells_h.append("—")
                    cells_v.append("—")
                    continue
                cells_h.append(f"{math.sqrt(float(np.mean(a['e_h_m'][sel] ** 2))):.4f}")
                cells_v.append(f"{math.sqrt(float(np.mean(a['e_v_mps'][sel] ** 2))):.4f}")
            lines.append(f"| {cfg} | {c} | " + " | ".join(cells_h) + " | "
                         + " | ".join(cells_v) + " |")
    return "\n".join(lines) + "\n"


def _fly_cfg(cfg: SchemeConfig) -> FlightResult:
    return fly(load_mission(REPO / "missions" / "paper.toml"), "ccntsm-hsmo", config=cfg)


def ablation() -> str:
    """ccntsm-hsmo on the paper mission: each flywing choice added to / removed from the paper."""
    # the choices of the paper's observer structure: measured from the full-order
    # configuration (flywing's first default); the new default's parts are measured by
    # tools/sensor_seeds.py ablation
    pe, de = paper_exact_config(), full_order_config()
    variants: list[tuple[str, SchemeConfig]] = [
        ("paper-exact", pe),
        ("paper-exact + observer gains (L_oh 2000, L_ov 10000)",
         replace(pe, hsmo_h=de.hsmo_h, hsmo_v=de.hsmo_v)),
        ("paper-exact + damped inverse near det G = 0",
         replace(pe, ccntsm=replace(pe.ccntsm, guard=FLYWING_GUARD))),
        ("paper-exact + controller limits & anti-windup",
         replace(pe, ccntsm=replace(de.ccntsm, guard=PAPER_EXACT_GUARD),
                 elevator_limit_rad=de.elevator_limit_rad, throttle_min=de.throttle_min,
                 throttle_max=de.throttle_max)),
        ("full-order", de),
        ("full-order − observer gains (paper's L)",
         replace(de, hsmo_h=pe.hsmo_h, hsmo_v=pe.hsmo_v)),
        ("full-order − damped inverse", replace(de, ccntsm=replace(de.ccntsm,
                                                                 guard=PAPER_EXACT_GUARD))),
        ("full-order − limits & anti-windup",
         replace(de, ccntsm=replace(PAPER_EXACT_CCNTSM, guard=FLYWING_GUARD),
                 elevator_limit_rad=None, throttle_min=None, throttle_max=None)),
    ]
    lines = ["| ccntsm-hsmo, paper mission | outcome | e_h RMS (m) | e_v RMS (m/s) "
             "| e_v max after 15 s (m/s) |", "|---|---|---|---|---|"]
    for label, cfg in variants:
        r = _fly_cfg(cfg)
        t, eh, ev = r.column("t_s"), r.column("e_h_m"), r.column("e_v_mps")
        after = ev[t >= 15.0]
        outcome = (f"diverged at {r.divergence_time_s:.2f} s ({r.divergence_cause})"
                   if r.diverged else "completed")
        lines.append(
            f"| {label} | {outcome} | {math.sqrt(float(np.mean(eh ** 2))):.3f} "
            f"| {math.sqrt(float(np.mean(ev ** 2))):.3f} "
            f"| {float(np.max(np.abs(after))) if after.size else float('nan'):.2f} |")
        print(lines[-1], flush=True)
    return "\n".join(lines) + "\n"


def main() -> int:
    """Run everything and write the tables."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "results")
    ap.add_argument("--no-ablation", action="store_true")
    args = ap.parse_args()
    mission = str(REPO / "missions" / "paper.toml")
    for cfg, sub in FOLDERS.items():
        # every tick: the quiet-window RMS below are taken over the 1 kHz rows
        rc = cli_main(["fly", mission, "--controller", "all", "--config", cfg,
                       "--out", str(args.out / sub), "--every-tick"])
        if rc != 0:
            return rc
    (args.out / "windows.md").write_text(windows_table(args.out), encoding="utf-8")
    print(windows_table(args.out))
    if not args.no_ablation:
        (args.out / "ablation.md").write_text(ablation(), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
