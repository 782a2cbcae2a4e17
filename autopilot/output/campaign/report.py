"""A campaign's report: ``summary.json``, ``report.md`` and the figures, from runs.parquet's
rows alone (so the same rows give the same report, whoever flew them).

Success is a run that completed (did not leave the flight envelope); its rate per
controller comes with a Wilson score interval.  Metric percentiles are over the completed
runs (a diverged run's errors stop at its divergence).  The worst runs — every diverged
one first, earliest first, then the largest ``rank_by`` — get a generated mission file
and the one ``flywing fly`` command that re-flies each exactly.
"""

from __future__ import annotations

import io
import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from autopilot.output.campaign.files import (
    FIGURES,
    REPORT_FILES,
    Owned,
    atomic_write,
    atomic_write_text,
    is_report_file,
)
from autopilot.output.campaign.spec import Campaign

METRICS = ("e_h_rms_m", "e_h_max_m", "e_v_rms_mps", "e_v_max_mps", "saturated_s",
           "elevator_tv_rad", "throttle_tv")
PERCENTILES = (5, 50, 95, 99)
#: z of the two-sided 95 % interval.
Z95 = 1.959963984540054


def median_ci(values: ArrayLike, conf: float = 0.95) -> tuple[float, float] | None:
    """A distribution-free ``conf`` interval of the median of ``values`` (None when empty):
    the order statistics x_(j) and x_(n−j+1) with j the largest rank for which
    P(Binomial(n, ½) < j) ≤ (1 − conf)/2 (for n = 100: x_(40) and x_(61)).  Below 6 values
    no such rank exists and the interval is their whole range (of lower coverage)."""
    from scipy.stats import binom

    x = np.sort(np.asarray(values, dtype=float))
    n = x.size
    if n == 0:
        return None
    j = int(binom.ppf((1.0 - conf) / 2.0, n, 0.5))
    if j < 1:
        return float(x[0]), float(x[-1])
    return float(x[j - 1]), float(x[n - j])


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval (low, high) of a proportion k/n (n > 0)."""
    if n <= 0:
        return (0.0, 1.0)
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z / den * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


def _by_controller(camp: Campaign, rows: Sequence[Mapping[str, Any]]
                   ) -> dict[str, list[Mapping[str, Any]]]:
    return {c: [r for r in rows if r["controller"] == c] for c in camp.controllers}


def _badness_key(rank_by: str) -> Any:
    def key(r: Mapping[str, Any]) -> tuple[float, float]:
        if r["outcome"] == "diverged":
            return (0.0, float(r["divergence_time_s"]))
        return (1.0, -float(r[rank_by]))
    return key


def influence(camp: Campaign, rows: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Per numeric dispersed parameter: the largest |Spearman ρ| over the controllers between
    it and how bad a run was (diverged worst, then ``rank_by``)."""
    from scipy.stats import spearmanr

    out: dict[str, float] = {}
    for d in camp.dispersions:
        col = f"p_{d.name}"
        if d.dist == "choice" and any(isinstance(v, str) for v in d.values):
            continue
        best = 0.0
        for runs in _by_controller(camp, rows).values():
            if len(runs) < 3:
                continue
            x = np.array([float(r[col]) for r in runs])
            bad = np.array([math.inf if r["outcome"] == "diverged" else float(r[camp.rank_by])
                            for r in runs])
            bad = np.where(np.isinf(bad), np.nanmax(np.where(np.isinf(bad), np.nan, bad),
                                                   initial=0.0) + 1.0, bad)
            if np.ptp(x) == 0 or np.ptp(bad) == 0:
                continue
            rho = float(spearmanr(x, bad).statistic)
            if math.isfinite(rho):
                best = max(best, abs(rho))
        out[d.name] = best
    return out


def summarise(camp: Campaign, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """summary.json's content."""
    per: dict[str, Any] = {}
    for c, runs in _by_controller(camp, rows).items():
        n = len(runs)
        ok = [r for r in runs if r["outcome"] == "completed"]
        lo, hi = wilson(len(ok), n)
        div = [r for r in runs if r["outcome"] != "completed"]
        reasons: dict[str, int] = {}
        for r in div:  # by the quantity that left the envelope ("airspeed 7.99 m/s …")
            why = re.split(r"\s[-\d]", str(r["divergence_reason"]), maxsplit=1)[0]
            reasons[why] = reasons.get(why, 0) + 1
        pct = {}
        for m in METRICS:
            vals = np.array([float(r[m]) for r in ok])
            vals = vals[~np.isnan(vals)]  # a completed run with no tick to score: no figure
            ci = median_ci(vals)
            pct[m] = ({f"p{q}": float(np.percentile(vals, q)) for q in PERCENTILES}
                      | {"max": float(vals.max()), "median_ci95": list(ci)}
                      if vals.size and ci is not None else None)
        per[c] = {"runs": n, "completed": len(ok), "diverged": len(div),
                  "success_rate": len(ok) / n if n else None, "success_ci95": [lo, hi],
                  "divergence_reasons": reasons, "percentiles": pct}
    return {"campaign": camp.name, "file": str(camp.path), "mission": camp.mission_path.name,
            "seed": camp.seed, "sampling": camp.sampling,
            "samples": len({int(r["sample"]) for r in rows}),
            "dispersions": [{"name": d.name, "key": d.key, "dist": d.dist,
                             "relative": d.relative, "low": _finite(d.low),
                             "high": _finite(d.high), "values": list(d.values) or None}
                            for d in camp.dispersions],
            "controllers": per, "influence": influence(camp, rows)}


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def worst_runs(camp: Campaign, rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The ``camp.worst`` worst rows of each controller, worst first."""
    out: list[Mapping[str, Any]] = []
    for runs in _by_controller(camp, rows).values():
        out += sorted(runs, key=_badness_key(camp.rank_by))[:camp.worst]
    return out


def write_worst_missions(camp: Campaign, out: Path, worst: Sequence[Mapping[str, Any]]
                         ) -> dict[tuple[int, str], str]:
    """A mission file per worst sample under ``out/worst/``; the fly command of each row.

    The worst-run files of an earlier report that this one does not list are removed — those
    campaign.json's manifest lists, never another file (``files.py``)."""
    own = Owned(out)
    earlier = {f for f in own.files if f.startswith("worst/") and is_report_file(f)}
    names = {f"worst/{camp.name}-s{int(r['sample']):05d}.toml" for r in worst}
    own.claim(names)
    cmds = {}
    for r in worst:
        i, c = int(r["sample"]), str(r["controller"])
        path = out / "worst" / f"{camp.name}-s{i:05d}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, camp.mission_text(camp.sample(i)))
        cmds[(i, c)] = f"flywing fly {path} --controller {c}"
    own.release(earlier - names)
    return cmds


def _fmt(x: Any) -> str:
    if isinstance(x, float):
        if math.isnan(x):
            return "–"
        return f"{x:.3g}" if abs(x) < 1e4 else f"{x:.3e}"
    return str(x)


def write_report(camp: Campaign, out: Path, rows: Sequence[Mapping[str, Any]],
                 plots: bool = True) -> dict[str, Any]:
    """summary.json, report.md, worst/*.toml and the figures in ``out``; the summary."""
    summary = summarise(camp, rows)
    worst = worst_runs(camp, rows)
    earlier = {f for f in Owned(out).files if is_report_file(f) and not f.startswith("worst/")}
    claimed = {*REPORT_FILES, *(FIGURES if plots else ())}
    Owned(out).claim(claimed)  # listed before they are written (a kill mid-report)
    cmds = write_worst_missions(camp, out, worst)
    summary["worst"] = [{"sample": int(r["sample"]), "controller": r["controller"],
                         "outcome": r["outcome"], camp.rank_by: float(r[camp.rank_by]),
                         "command": cmds[(int(r["sample"]), str(r["controller"]))]}
                        for r in worst]
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2, allow_nan=True) + "\n")
    lines = [f"# Campaign {camp.name}", "", camp.description, "",
             f"{summary['samples']} samples ({camp.sampling}, seed {camp.seed}) of "
             f"`{camp.mission_path.name}`, dispersed: "
             + ", ".join(f"`{d.key}`" for d in camp.dispersions) + ".", "",
             "| controller | runs | completed | success rate | 95 % CI (Wilson) | "
             "e_h RMS p50 / p95 (m) | e_h max p95 (m) | e_v RMS p50 / p95 (m/s) | "
             "e_v max p95 (m/s) | diverged: why |", "|---|---|---|---|---|---|---|---|---|---|"]
    for c, s in summary["controllers"].items():
        p = s["percentiles"]
        def g(m: str, q: str, p: Any = p) -> str:
            return _fmt(p[m][q]) if p[m] else "–"
        why = "; ".join(f"{k} ({v})" for k, v in s["divergence_reasons"].items()) or "–"
        rate = _fmt(100 * s["success_rate"]) + " %" if s["runs"] else "–"
        lo, hi = s["success_ci95"]
        lines.append(f"| {c} | {s['runs']} | {s['completed']} | {rate} | "
                     f"{100 * lo:.1f} – {100 * hi:.1f} % | {g('e_h_rms_m', 'p50')} / "
                     f"{g('e_h_rms_m', 'p95')} | {g('e_h_max_m', 'p95')} | "
                     f"{g('e_v_rms_mps', 'p50')} / {g('e_v_rms_mps', 'p95')} | "
                     f"{g('e_v_max_mps', 'p95')} | {why} |")
    lines += ["", "Percentiles over the completed runs; the interval is the success rate's.", "",
              "Medians over the completed runs with their 95 % confidence intervals "
              "(distribution-free, from order statistics); the control activity is each "
              "command's total variation over the flight:", "",
              "| controller | e_h RMS (m) | e_h max (m) | e_v RMS (m/s) | e_v max (m/s) | "
              "TV δe (rad) | TV δt |", "|---|---|---|---|---|---|---|"]
    for c, s in summary["controllers"].items():
        p = s["percentiles"]
        cells = []
        for m in ("e_h_rms_m", "e_h_max_m", "e_v_rms_mps", "e_v_max_mps", "elevator_tv_rad",
                  "throttle_tv"):
            q = p[m]
            cells.append("–" if not q else f"{_fmt(q['p50'])} [{_fmt(q['median_ci95'][0])}, "
                         f"{_fmt(q['median_ci95'][1])}]")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    lines += ["", "## Where it fails", "",
              "Influence of each dispersed parameter (largest |Spearman ρ| over the "
              f"controllers with how bad a run was: diverged worst, then {camp.rank_by}):", ""]
    for k, v in sorted(summary["influence"].items(), key=lambda kv: -kv[1]):
        lines.append(f"- `{k}`: {v:.2f}")
    lines += ["", f"## Worst runs (by controller: diverged first, then {camp.rank_by})", "",
              "| controller | sample | outcome | " + camp.rank_by + " | parameters | "
              "re-fly exactly |", "|---|---|---|---|---|---|"]
    for r in worst:
        ps = ", ".join(f"{d.name}={_fmt(r[f'p_{d.name}'])}" for d in camp.dispersions)
        what = (f"diverged at {float(r['divergence_time_s']):.2f} s "
                f"({r['divergence_reason']})" if r["outcome"] == "diverged" else "completed")
        lines.append(f"| {r['controller']} | {int(r['sample'])} | {what} | "
                     f"{_fmt(float(r[camp.rank_by]))} | {ps} | "
                     f"`{cmds[(int(r['sample']), str(r['controller']))]}` |")
    figs = write_figures(camp, out, rows, summary["influence"]) if plots else []
    if figs:
        lines += ["", "## Figures", ""] + [f"![{f.stem}]({f.name})" for f in figs]
    atomic_write_text(out / "report.md", "\n".join(lines) + "\n")
    # an earlier report's figures that this one did not draw (--no-plots, no fig_top2.png)
    Owned(out).release((earlier | claimed) - {*REPORT_FILES, *(f.name for f in figs)})
    return summary


def _label_log_axis(ax: Any, formatter: Any) -> None:
    """Numbers on a log x axis a reader can read: every tick within a decade or less (where
    matplotlib would label none, or only 10ⁿ), else the decades and their 2s and 5s (more
    would overlap)."""
    lo, hi = ax.get_xlim()
    narrow = lo > 0.0 and hi / lo < 10.0

    def minor(x: float, _pos: int) -> str:
        if x <= 0.0:
            return ""
        mant = round(x / 10.0 ** math.floor(math.log10(x)), 6)
        return f"{x:g}" if narrow or mant in (2.0, 5.0) else ""

    ax.xaxis.set_major_formatter(formatter(lambda x, _pos: f"{x:g}"))
    ax.xaxis.set_minor_formatter(formatter(minor))


def write_figures(camp: Campaign, out: Path, rows: Sequence[Mapping[str, Any]],
                  infl: Mapping[str, float]) -> list[Path]:
    """fig_cdf.png, fig_outcome_vs_params.png, fig_top2.png (when two numeric parameters
    are dispersed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    meta = {"Software": None}
    by = _by_controller(camp, rows)
    paths = []

    def save(fig: Any, name: str) -> None:
        """Write ``fig`` as out/name (reproducible bytes, atomically) and close it."""
        paths.append(out / name)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=90, metadata=meta)
        plt.close(fig)
        atomic_write(paths[-1], buf.getvalue())

    fig, axs = plt.subplots(2, 2, figsize=(10, 7), layout="constrained")
    for ax, m in zip(axs.flat, ("e_h_rms_m", "e_h_max_m", "e_v_rms_mps", "e_v_max_mps"),
                     strict=True):
        for c, runs in by.items():
            x = np.sort([float(r[m]) for r in runs if r["outcome"] == "completed"])
            if x.size:
                ax.step(x, np.arange(1, x.size + 1) / len(runs), where="post", label=c)
        ax.set_xscale("log")
        _label_log_axis(ax, FuncFormatter)
        ax.set_xlabel(m)
        ax.set_ylabel("fraction of runs")
        ax.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=8)
    fig.suptitle(f"{camp.name}: metric CDFs (completed runs; the curve ends at the success "
                 "rate)")
    save(fig, "fig_cdf.png")

    disp = list(camp.dispersions)
    if disp:
        ncol = min(3, len(disp))
        nrow = -(-len(disp) // ncol)
        fig, axs = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 0.5 + 0.45 * len(by) * nrow
                                                     + 1.2 * nrow), squeeze=False,
                                layout="constrained")
        names = list(by)
        for ax, d in zip(axs.flat, disp, strict=False):
            for j, c in enumerate(names):
                for outcome, style in (("completed", dict(marker="o", color="tab:green",
                                                          alpha=0.5, s=10)),
                                       ("diverged", dict(marker="x", color="tab:red", s=30))):
                    sel = [r for r in by[c] if (r["outcome"] == "completed") ==
                           (outcome == "completed")]
                    xs = [r[f"p_{d.name}"] for r in sel]
                    ax.scatter(xs, [j] * len(xs), **style)
            ax.set_yticks(range(len(names)), names, fontsize=7)
            ax.set_xlabel(d.name, fontsize=8)
            ax.grid(alpha=0.3)
        for ax in list(axs.flat)[len(disp):]:
            ax.axis("off")
        fig.suptitle(f"{camp.name}: outcome against each dispersed parameter "
                     "(o completed, x diverged)")
        save(fig, "fig_outcome_vs_params.png")

    top = [k for k, _ in sorted(infl.items(), key=lambda kv: (-kv[1], kv[0]))][:2]
    if len(top) == 2:
        fig, axs = plt.subplots(1, len(by), figsize=(3.6 * len(by), 3.4), squeeze=False,
                                layout="constrained")
        for ax, (c, runs) in zip(axs.flat, by.items(), strict=True):
            ok = [r for r in runs if r["outcome"] == "completed"]
            bad = [r for r in runs if r["outcome"] != "completed"]
            if ok:
                sc = ax.scatter([r[f"p_{top[0]}"] for r in ok], [r[f"p_{top[1]}"] for r in ok],
                                c=[float(r[camp.rank_by]) for r in ok], s=12, cmap="viridis")
                fig.colorbar(sc, ax=ax, label=camp.rank_by)
            ax.scatter([r[f"p_{top[0]}"] for r in bad], [r[f"p_{top[1]}"] for r in bad],
                       marker="x", color="tab:red", s=30, label="diverged")
            ax.set_title(c, fontsize=9)
            ax.set_xlabel(top[0], fontsize=8)
            ax.set_ylabel(top[1], fontsize=8)
        fig.suptitle(f"{camp.name}: the two most influential parameters")
        save(fig, "fig_top2.png")
    return paths


__all__ = ["median_ci", "summarise", "wilson", "worst_runs", "write_figures", "write_report"]
