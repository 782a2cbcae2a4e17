"""Issue #12's figures: the paper's scenario on realistic sensors over many noise draws, and
e_h / e_v against the sensor-noise scale (the paper's Remark 1).

    python tools/sensor_seeds.py seeds [--seeds 20] [--config default] [--jobs 2]
    python tools/sensor_seeds.py sweep [--scales 0,0.25,0.5,1,2,4] [--seeds 3] [--jobs 2]
        [--png docs/results/noise_sweep.png]
    python tools/sensor_seeds.py ablation [--seeds 5] [--jobs 2]

``seeds`` flies missions/paper_sensors.toml with ccntsm-hsmo for seeds 0 … N−1 and prints
each seed's outcome and e_h, e_v RMS/max from 5 s on (true state), then the median and the
worst.  ``ablation`` flies the default with one part taken away at a time (the estimator's
smoothing, its gust model, a measured derivative, the raised L_ov, the servos).  ``sweep``
flies it (with the noise scale set) for every configuration and scheme and prints a Markdown
table of the median e_h and e_v RMS over the seeds; a diverged flight is reported as such.
No row is logged (online metrics only).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from autopilot.core.paths import file_problem  # noqa: E402

MISSION = ROOT / "missions" / "paper_sensors.toml"


#: The ablation's variants: name → (controller parameters, mission changes, estimator options).
ABLATION: dict[str, tuple[dict[str, float], dict[str, object], dict[str, object]]] = {
    "default (all parts)": ({}, {}, {}),
    "ideal surfaces (no servo model)": ({}, {"servos": "ideal"}, {}),
    "Ḧ from the HSMO (OBS_MEAS_H = 1)": ({"OBS_MEAS_H": 1.0}, {}, {}),
    "Ḣ, Ḧ from the HSMO (OBS_MEAS_H = 0)": ({"OBS_MEAS_H": 0.0}, {}, {}),
    "V̇ from the HSMO (OBS_MEAS_V = 0)": ({"OBS_MEAS_V": 0.0}, {}, {}),
    "L_ov = 10000 (the full-order default's)": ({"L_OV": 10000.0}, {}, {}),
    "estimator corrections at once (no spreading)": ({}, {}, {"smooth": False}),
    "estimator gust model 10× (wind_jerk_psd = 10)": ({}, {}, {"wind_jerk_psd": 10.0}),
    "full-order configuration (no measured derivative, L_ov 10000)":
        ({}, {"config": "full-order"}, {}),
}


def fly_one(args: tuple[str, str, int, float],
            variant: str | None = None) -> dict[str, object]:
    """One flight: (controller, config, seed, noise scale) → its figures; ``variant``: one of
    :data:`ABLATION`."""
    from autopilot.flight.loop import Flight, run
    from autopilot.mission.mission import load_mission
    from autopilot.world.estimation import NavigationFilter
    from autopilot.world.sensors.base import Sensors

    controller, config, seed, scale = args
    ms = load_mission(MISSION)
    if scale != 1.0:
        over = dict(ms.sensors.overrides)
        over["noise_scale"] = scale
        ms = replace(ms, sensors=Sensors(ms.sensors.preset, over, ms.sensors.faults))
    est_opts: dict[str, object] = {}
    if variant is not None:
        gains, changes, est_opts = ABLATION[variant]
        ms = replace(ms, gains={**ms.gains, **gains}, **changes)  # type: ignore[arg-type]
        config = str(changes.get("config", config))
    fl = Flight(ms, controller, config, seed)
    if est_opts and fl.sim.sensor_spec is not None:
        fl.estimator = NavigationFilter(fl.sim.sensor_spec, fl.dt_s, event=fl.event,
                                        **est_opts)  # type: ignore[arg-type]
    run(fl, round(ms.duration_s / ms.dt_s))
    w = fl.metrics.window(5.0)
    return {"controller": controller, "config": config, "seed": seed, "scale": scale,
            "diverged": fl.diverged, "t_s": fl.t_s, "e_h_rms_m": w.e_h_rms_m,
            "e_h_max_m": w.e_h_max_m, "e_v_rms_mps": w.e_v_rms_mps,
            "e_v_max_mps": w.e_v_max_mps}


def _fly_variant(a: tuple[str, int]) -> dict[str, object]:
    variant, seed = a
    return {"variant": variant, **fly_one(("ccntsm-hsmo", "default", seed, 1.0), variant)}


def _map(fn: Callable[[Any], dict[str, object]], jobs: int,
         work: Sequence[Any]) -> list[dict[str, object]]:
    """``fn`` over ``work``, in order: here (jobs ≤ 1) or in ``jobs`` worker processes."""
    if jobs <= 1:
        return [fn(w) for w in work]
    with ProcessPoolExecutor(jobs) as ex:
        return list(ex.map(fn, work))


def ablation(n: int, jobs: int) -> int:
    """The ablation table: each variant's median and worst e_h / e_v RMS over the seeds."""
    res = _map(_fly_variant, jobs, [(v, s) for v in ABLATION for s in range(n)])
    print(f"missions/paper_sensors.toml, ccntsm-hsmo, seeds 0-{n - 1}: median (worst) of the "
          "RMS from 5 s on; 'div k': k flights diverged\n")
    print("| variant | e_h RMS (m) | e_v RMS (m/s) | diverged |")
    print("|---|---|---|---|")
    for v in ABLATION:
        rs = [r for r in res if r["variant"] == v]
        eh = [float(r["e_h_rms_m"]) for r in rs]  # type: ignore[arg-type]
        ev = [float(r["e_v_rms_mps"]) for r in rs]  # type: ignore[arg-type]
        div = [r for r in rs if r["diverged"] is not None]
        dtxt = ", ".join(f"seed {r['seed']} at {r['t_s']:.1f} s" for r in div) or "-"
        print(f"| {v} | {statistics.median(eh):.3f} ({max(eh):.3f}) | "
              f"{statistics.median(ev):.3f} ({max(ev):.3f}) | {dtxt} |")
    return 0


def seeds(n: int, config: str, jobs: int) -> int:
    """Print every seed's figures and the median / worst; 1 if any misses the targets."""
    res = _map(fly_one, jobs, [("ccntsm-hsmo", config, s, 1.0) for s in range(n)])
    print(f"missions/paper_sensors.toml, ccntsm-hsmo, config {config}, seeds 0-{n - 1} "
          "(t >= 5 s, true state)\n")
    print("| seed | outcome | e_h RMS (m) | e_h max (m) | e_v RMS (m/s) | e_v max (m/s) |")
    print("|---|---|---|---|---|---|")
    bad = 0
    for r in res:
        out = "completed" if r["diverged"] is None else f"diverged at {r['t_s']:.2f} s"
        ok = (r["diverged"] is None and float(r["e_h_rms_m"]) <= 1.0  # type: ignore[arg-type]
              and float(r["e_v_rms_mps"]) <= 0.8)  # type: ignore[arg-type]
        bad += not ok
        print(f"| {r['seed']} | {out} | {r['e_h_rms_m']:.4f} | {r['e_h_max_m']:.3f} | "
              f"{r['e_v_rms_mps']:.4f} | {r['e_v_max_mps']:.3f} |")
    for key in ("e_h_rms_m", "e_v_rms_mps"):
        vals = [float(r[key]) for r in res]  # type: ignore[arg-type]
        worst = max(range(len(vals)), key=vals.__getitem__)
        print(f"\n{key}: median {statistics.median(vals):.4f}, worst {vals[worst]:.4f} "
              f"(seed {res[worst]['seed']})", end="")
    print(f"\n\n{n - bad} of {n} seeds meet e_h RMS <= 1.0 m and e_v RMS <= 0.8 m/s")
    return 1 if bad else 0


def sweep(scales: list[float], n: int, jobs: int, png: Path | None,
          schemes: list[str] | None = None) -> int:
    """The noise-scale table (and figure) for every configuration and scheme (or those of
    ``schemes``)."""
    from autopilot.controllers.paper.scheme import SCHEMES as ALL_SCHEMES

    SCHEMES = schemes or list(ALL_SCHEMES)
    configs = ("default", "full-order", "paper-exact")
    work = [(c, cfg, s, k) for cfg in configs for c in SCHEMES for k in scales
            for s in range(n)]
    res = _map(fly_one, jobs, work)
    table: dict[tuple[str, str, float], tuple[float, float, int]] = {}
    for cfg in configs:
        for c in SCHEMES:
            for k in scales:
                rs = [r for r in res if (r["config"], r["controller"], r["scale"]) == (cfg, c, k)]
                div = sum(r["diverged"] is not None for r in rs)
                # (a flight that diverged before 5 s has no RMS: None)
                eh, ev = (statistics.median([float(r[m]) for r in rs if r[m] is not None]  # type: ignore[arg-type]
                                            or [math.nan]) for m in ("e_h_rms_m", "e_v_rms_mps"))
                table[(cfg, c, k)] = (eh, ev, div)
    print(f"paper_sensors.toml, median over seeds 0-{n - 1} of e_h RMS (m) / e_v RMS (m/s), "
          "t >= 5 s; 'div k/n': k of the n flights diverged (their RMS is up to divergence)\n")
    print("| configuration | scheme | " + " | ".join(f"×{k:g}" for k in scales) + " |")
    print("|---|---|" + "---|" * len(scales))
    for cfg in configs:
        for c in SCHEMES:
            cells = []
            for k in scales:
                eh, ev, div = table[(cfg, c, k)]
                early = [r for r in res if (r["config"], r["controller"], r["scale"])
                         == (cfg, c, k) and float(r["t_s"]) < 5.0]  # type: ignore[arg-type]
                if len(early) == n:  # nothing to score from 5 s on
                    cells.append("— (diverged before 5 s)")
                    continue
                cell = f"{eh:.2f} / {ev:.2f}"
                cells.append(cell + (f" (div {div}/{n})" if div else ""))
            print(f"| {cfg} | {c} | " + " | ".join(cells) + " |")
    if png is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(configs), figsize=(4.2 * len(configs), 3.6),
                                 sharex=True, sharey=True)
        for ax, cfg in zip(axes, configs, strict=True):
            for j, c in enumerate(SCHEMES):
                xs = [k for k in scales]
                # a flight that diverged before 5 s has nothing to score: a triangle near the
                # panel's top edge, in the scheme's colour (one row a scheme), says it flew
                ys = [table[(cfg, c, k)][0] if table[(cfg, c, k)][0] > 0.0 else math.nan
                      for k in scales]
                marks = [table[(cfg, c, k)][2] > 0 for k in scales]
                line, = ax.plot(xs, ys, marker="o", label=c)
                for x, y, m in zip(xs, ys, marks, strict=True):
                    if m and math.isfinite(y):
                        ax.plot([x], [y], marker="x", color="k", markersize=9)
                    elif not math.isfinite(y):
                        ax.plot([x], [0.95 - 0.07 * j], marker="^", color=line.get_color(),
                                markersize=8, transform=ax.get_xaxis_transform(),
                                clip_on=False)
            ax.set_title(cfg)
            ax.set_xlabel("sensor noise scale (× beard-mclain)")
            ax.set_yscale("log")
            ax.grid(True, which="both", alpha=0.3)
        axes[0].set_ylabel("median e_h RMS (m), t ≥ 5 s")
        axes[0].legend(fontsize=8)
        fig.suptitle("paper scenario on realistic sensors + servos (x: a flight diverged; "
                     "▲ at the top: diverged before 5 s, no RMS)")
        fig.tight_layout()
        png.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(png, dpi=110)
        print(f"\nwrote {png}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("seeds")
    a.add_argument("--seeds", type=int, default=20)
    a.add_argument("--config", default="default")
    a.add_argument("--jobs", type=int, default=2)
    c = sub.add_parser("ablation")
    c.add_argument("--seeds", type=int, default=5)
    c.add_argument("--jobs", type=int, default=2)
    b = sub.add_parser("sweep")
    b.add_argument("--scales", default="0,0.25,0.5,1,2,4")
    b.add_argument("--seeds", type=int, default=3)
    b.add_argument("--jobs", type=int, default=2)
    b.add_argument("--png", type=Path, default=None)
    b.add_argument("--schemes", default="", help="comma-separated (default: all four)")
    ns = ap.parse_args(argv)
    if ns.seeds < 1:
        ap.error(f"--seeds must be ≥ 1, got {ns.seeds}")
    if ns.cmd == "seeds":
        return seeds(ns.seeds, ns.config, ns.jobs)
    if ns.cmd == "ablation":
        return ablation(ns.seeds, ns.jobs)
    try:
        scales = [float(x) for x in ns.scales.split(",")]
    except ValueError:
        ap.error(f"--scales: comma-separated numbers, got {ns.scales!r}")
    if any(not (math.isfinite(k) and k >= 0) for k in scales):
        ap.error("--scales: finite numbers ≥ 0")
    from autopilot.controllers.paper.scheme import SCHEMES

    schemes = [x for x in ns.schemes.split(",") if x]
    unknown = sorted(set(schemes) - set(SCHEMES))
    if unknown:
        ap.error(f"--schemes: {unknown} not among {list(SCHEMES)}")
    if ns.png is not None and (problem := file_problem("--png", ns.png)) is not None:
        ap.error(problem)
    return sweep(scales, ns.seeds, ns.jobs, ns.png, schemes or None)


if __name__ == "__main__":
    sys.exit(main())
