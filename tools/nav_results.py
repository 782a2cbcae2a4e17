"""The paper's comparison extended to turning flight (README, "Turning flight").

    python tools/nav_results.py [--out docs/results/nav] [--jobs N]

The four paper schemes (ccntsm-hsmo, cndi-hsmo, ccntsm-eso, cndi-eso), flywing's default
configuration, fly ``missions/loiter.toml`` (a 30 deg banked loiter with a 30 m climb on the
circle) and ``missions/square_wind.toml`` (the rectangle in a 6 m/s crosswind with
turbulence), each with the mission's seed.  Measured from every tick after each mission's
``[expect] after_s`` (the entry): e_h and e_v RMS and max, the cross-track RMS after capture
on the straight legs, and whether every waypoint was passed in order within its radius.
ccntsm-hsmo also flies the loiter with the bank in its model (``Flight.bank_model``, option
(b) of docs/navigation.md) beside the default, where the observers absorb it (option (a)).
Writes ``<out>/turning.md`` (the tables), ``<out>/bank_model.md`` and ``<out>/summary.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from autopilot.flight.navmetrics import waypoints_in_order  # noqa: E402
from autopilot.mission.mission import load_mission  # noqa: E402
from autopilot.output.runner import fly  # noqa: E402

SCHEMES = ("ccntsm-hsmo", "cndi-hsmo", "ccntsm-eso", "cndi-eso")
MISSIONS = ("loiter.toml", "square_wind.toml")


def one(job: tuple[str, str, bool]) -> dict[str, Any]:
    """Fly one (mission file, scheme, bank model) and measure it."""
    name, scheme, bank = job
    m = load_mission(REPO / "missions" / name)
    r = fly(m, scheme, log_rate_hz=1.0, keep_rows=False, bank_model=bank)
    assert r.metrics is not None and r.nav_score is not None and r.navigator is not None
    after = float(m.expect_for(scheme).get("after_s", m.score_from_s))
    w = r.metrics.window(after)
    legs = r.nav_score.xtrack_n > 0
    return {
        "mission": m.name, "scheme": scheme, "bank_model": bank, "config": r.config,
        "after_s": after, "diverged": r.diverged, "cause": r.divergence_cause,
        "e_h_rms_m": w.e_h_rms_m, "e_h_max_m": w.e_h_max_m,
        "e_v_rms_mps": w.e_v_rms_mps, "e_v_max_mps": w.e_v_max_mps,
        "xtrack_rms_m": r.nav_score.xtrack_rms_m if legs else None,
        "xtrack_max_m": r.nav_score.xtrack_max_m if legs else None,
        "waypoints_in_order": (waypoints_in_order(m.nav, r.navigator.reached_log)
                               if any(i.kind == "waypoint" for i in m.nav) else None),
        "saturated_s": r.saturated_s,
    }


def _f(x: float | None, nd: int = 3) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{nd}f}"


def main(argv: list[str] | None = None) -> int:
    """Fly everything, write the tables."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "results" / "nav")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    if a.jobs < 1:
        print(f"nav_results: --jobs must be ≥ 1, got {a.jobs}", file=sys.stderr)
        return 2
    jobs = [(mf, s, False) for mf in MISSIONS for s in SCHEMES]
    jobs.append(("loiter.toml", "ccntsm-hsmo", True))
    with ProcessPoolExecutor(a.jobs) as pool:
        rows = list(pool.map(one, jobs))
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "summary.json").write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    lines = ["# Turning flight: the four schemes in a banked loiter and around the square",
             "", "Written by `python tools/nav_results.py`; default configuration, each "
             "mission's seed; errors from every tick after the entry (`after_s`).", ""]
    for mission in ("loiter", "square_wind"):
        sel = [r for r in rows if r["mission"] == mission and not r["bank_model"]]
        lines += [f"## {mission} (after {sel[0]['after_s']:g} s)", "",
                  "| scheme | e_h RMS (m) | e_h max (m) | e_v RMS (m/s) | e_v max (m/s) "
                  "| cross-track RMS (m) | waypoints in order | outcome |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in sel:
            wp = {None: "—", True: "yes", False: "no"}[r["waypoints_in_order"]]
            lines.append(f"| {r['scheme']} | {_f(r['e_h_rms_m'])} | {_f(r['e_h_max_m'])} "
                         f"| {_f(r['e_v_rms_mps'])} | {_f(r['e_v_max_mps'])} "
                         f"| {_f(r['xtrack_rms_m'], 2)} | {wp} "
                         f"| {'diverged: ' + str(r['cause']) if r['diverged'] else 'completed'} |")
        lines.append("")
    (a.out / "turning.md").write_text("\n".join(lines), encoding="utf-8")
    a_row = next(r for r in rows if r["mission"] == "loiter" and r["scheme"] == "ccntsm-hsmo"
                 and not r["bank_model"])
    b_row = next(r for r in rows if r["bank_model"])
    bl = ["# The longitudinal loop in a bank: observers (a) or the model (b)", "",
          "`missions/loiter.toml`, ccntsm-hsmo, default configuration, after "
          f"{a_row['after_s']:g} s (`python tools/nav_results.py`).", "",
          "| option | e_h RMS (m) | e_h max (m) | e_v RMS (m/s) | e_v max (m/s) |",
          "|---|---|---|---|---|"]
    for label, r in (("(a) observers absorb L·(1 − cos φ)", a_row),
                     ("(b) cos φ in the model's f, G", b_row)):
        bl.append(f"| {label} | {_f(r['e_h_rms_m'], 4)} | {_f(r['e_h_max_m'], 4)} "
                  f"| {_f(r['e_v_rms_mps'], 4)} | {_f(r['e_v_max_mps'], 4)} |")
    (a.out / "bank_model.md").write_text("\n".join(bl) + "\n", encoding="utf-8")
    print("\n".join(lines))
    print("\n".join(bl))
    return 0


if __name__ == "__main__":
    sys.exit(main())
