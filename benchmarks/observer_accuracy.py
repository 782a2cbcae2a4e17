"""Accuracy of the HSMO and ESO discretisations versus step size, method and noise.

Prints one JSON object (``--json``) or readable tables (default). For known
signals it feeds each observer the samples y_k = e(t_k) (+ bounded uniform
noise of amplitude ε), and reports the largest error of each estimate over the
second half of the run (after convergence), for the steps 1e-4 … 2e-3 s. It
then fits the exponent p of error ∝ τᵖ (noise-free) and error ∝ εᵖ (noisy) and
prints it beside Levant's theory: p = n − i for derivative i of an order-n
observer without noise, p = (n − i)/n with noise (the paper's Remark 1); the
noise exponent is fitted to the noise part of the error (error minus the
noise-free error at the same step), on the levels where that part dominates.

Signals, for an order-n channel with Lipschitz constant L (|Ḋ| = |e⁽ⁿ⁾ − u̇| ≤ L/2):

- ``poly``: e = (L/10)(t − 3)ⁿ/n! + (t − 3)²/2 + 1, u_known = 0.
- ``sines``: e = Σ a_j sin(ω_j t + φ_j), ω = 1, 2, 3 rad/s, Σ a_j ω_jⁿ = L/2, u_known = 0.
- ``chain``: e⁽ⁿ⁻¹⁾ = u_known + D with a large known u_known = 20 sin(3t) (its
  rate 60 exceeds L) and D a sum of sines with |Ḋ| ≤ L/2: the known-input path.

Run: ``python benchmarks/observer_accuracy.py`` (about a minute on one core);
``--quick`` runs fewer cases.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import timeit
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot.controllers.paper.eso import (
    ESO_ALT_PAPER,
    ESO_METHODS,
    ESO_VEL_PAPER,
    Eso,
    EsoParams,
)
from autopilot.controllers.paper.hsmo import (
    HSMO_ALT_PAPER,
    HSMO_METHODS,
    HSMO_VEL_PAPER,
    Hsmo,
    HsmoMethod,
    HsmoParams,
)

STEPS_S = (1e-4, 2e-4, 5e-4, 1e-3, 2e-3)
NOISE_EPS = (1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3)
#: Exponents are fitted over the three largest steps (the candidate rates 500 Hz,
#: 1 kHz, 2 kHz): below them the top derivatives reach the floor set by double
#: rounding, which the observer amplifies like noise of amplitude ~1e-16·|e|.
FIT_STEPS_S = STEPS_S[-3:]
#: Noise exponents are fitted for ε ≤ 1e-5: above it D̂'s error saturates (its
#: rate limit λn·L caps how far i.i.d. noise can push it within a correlation time).
NOISE_FIT_MAX = 1e-5
RUN_S = 10.0
POLY_T0_S = 3.0

# A signal returns (truth, u_known): truth[k] = e⁽ᵏ⁾ for k < n−1 and truth[n−1] = D,
# each an array over the sample times.
Signal = Callable[[np.ndarray, int, float], tuple[np.ndarray, np.ndarray]]


def _sine_derivs(t: np.ndarray, amps: np.ndarray, omegas: np.ndarray, phases: np.ndarray,
                 k: int) -> np.ndarray:
    """k-th time derivative of Σ a sin(ω t + φ)."""
    out = np.zeros_like(t)
    for a, w, p in zip(amps, omegas, phases, strict=True):
        out += a * w**k * np.sin(w * t + p + k * math.pi / 2.0)
    return out


def signal_poly(t: np.ndarray, n: int, lip: float) -> tuple[np.ndarray, np.ndarray]:
    s = t - POLY_T0_S
    a = 0.1 * lip / math.factorial(n)  # e⁽ⁿ⁾ = Ḋ = L/10
    truth = np.empty((n, t.size))
    for k in range(n):
        # d^k/dt^k of a sⁿ + s²/2 + 1
        val = a * math.factorial(n) / math.factorial(n - k) * s ** (n - k)
        if k == 0:
            val = val + s**2 / 2.0 + 1.0
        elif k == 1:
            val = val + s
        elif k == 2:
            val = val + 1.0
        truth[k] = val
    return truth, np.zeros_like(t)


_OMEGAS = np.array([1.0, 2.0, 3.0])
_PHASES = np.array([0.3, 1.1, 2.0])
_WEIGHTS = np.array([1.0, 0.5, 0.25])


def _amps_for(n: int, lip: float) -> np.ndarray:
    """Amplitudes with Σ a ωⁿ = L/2, so |e⁽ⁿ⁾| ≤ L/2."""
    return _WEIGHTS * (0.5 * lip / float(np.sum(_WEIGHTS * _OMEGAS**n)))


def signal_sines(t: np.ndarray, n: int, lip: float) -> tuple[np.ndarray, np.ndarray]:
    amps = _amps_for(n, lip)
    truth = np.array([_sine_derivs(t, amps, _OMEGAS, _PHASES, k) for k in range(n)])
    return truth, np.zeros_like(t)


def signal_chain(t: np.ndarray, n: int, lip: float) -> tuple[np.ndarray, np.ndarray]:
    # e⁽ⁿ⁻¹⁾ = u + D; u = 20 sin 3t is known, D = sines with |Ḋ| ≤ L/2.
    # e is the (n−1)-fold integral: e = ∫ⁿ⁻¹(u + D) written in closed form.
    amps_d = _WEIGHTS * (0.5 * lip / float(np.sum(_WEIGHTS * _OMEGAS)))
    amp_u, w_u = 20.0, 3.0
    truth = np.empty((n, t.size))
    for k in range(n - 1):
        m = n - 1 - k  # number of integrations from e^(n-1) down to e^(k)
        d_part = _sine_derivs(t, amps_d, _OMEGAS, _PHASES, -m)
        u_part = _sine_derivs(t, np.array([amp_u]), np.array([w_u]), np.array([0.0]), -m)
        truth[k] = d_part + u_part
    truth[n - 1] = _sine_derivs(t, amps_d, _OMEGAS, _PHASES, 0)
    u = amp_u * np.sin(w_u * t)
    return truth, u


SIGNALS: dict[str, Signal] = {"poly": signal_poly, "sines": signal_sines, "chain": signal_chain}


@dataclass(frozen=True)
class RunResult:
    max_err: tuple[float, ...]  # per state, over t ≥ RUN_S/2
    t_conv_s: float  # after this every error stays below 10× its final max


def run_observer(make: Callable[[float, tuple[float, ...]], Hsmo | Eso], n: int, lip: float,
                 signal: str, dt_s: float, eps: float = 0.0, seed: int = 1) -> RunResult:
    """Feed the sampled signal to a fresh observer (ê(0) = y(0), derivatives 0)."""
    steps = round(RUN_S / dt_s)
    t = np.arange(steps + 1) * dt_s
    truth, u = SIGNALS[signal](t, n, lip)
    y = truth[0].copy()
    if eps > 0.0:
        y += np.random.default_rng(seed).uniform(-eps, eps, size=y.size)
    obs = make(float(y[0]), ())
    hist = np.empty((steps, n))
    ys = y.tolist()
    us = u.tolist()
    upd = obs.update
    for j in range(steps):
        upd(ys[j], us[j], dt_s)
        hist[j] = obs.z
    err = np.abs(hist - truth[:, 1:].T)
    half = steps // 2
    max_err = err[half:].max(axis=0)
    bad = np.any(err > 10.0 * max_err, axis=1)
    idx = np.nonzero(bad)[0]
    t_conv = float(t[idx[-1] + 1]) if idx.size else 0.0
    return RunResult(tuple(float(e) for e in max_err), t_conv)


def hsmo_maker(p: HsmoParams) -> Callable[[float, tuple[float, ...]], Hsmo]:
    return lambda y0, d: Hsmo(p, y0, d)


def eso_maker(p: EsoParams) -> Callable[[float, tuple[float, ...]], Eso]:
    return lambda y0, d: Eso(p, y0, d)


def fit_exponent(xs: list[float], es: list[float], floors: list[float] | None = None
                 ) -> float | None:
    """Least-squares slope of log e vs log x; None if any point is within 5× its floor."""
    if floors is not None and any(e < 5.0 * f for e, f in zip(es, floors, strict=True)):
        return None
    a = np.log(np.array([xs, es], dtype=float))
    return float(np.polyfit(a[0], a[1], 1)[0])


def rounding_floor(n: int, lip: float, i: int, scale: float) -> float:
    """Error of derivative i that double rounding alone causes (ε ≈ 2.2e-16·|e|, ν ≈ 4)."""
    return 4.0 * lip ** (i / n) * (2.2e-16 * max(scale, 1e-3)) ** ((n - i) / n)


def time_update(obs: Hsmo | Eso) -> float:
    """µs per update on a noisy input."""
    ys = [1e-3 * (((i * 7919) % 1000) - 500) for i in range(1000)]

    def run() -> None:
        upd = obs.update
        for yv in ys:
            upd(yv, 0.1, 1e-3)

    return min(timeit.repeat(run, number=10, repeat=5)) / 10 / len(ys) * 1e6


CHANNELS = {
    "altitude": (HSMO_ALT_PAPER, ESO_ALT_PAPER),
    "velocity": (HSMO_VEL_PAPER, ESO_VEL_PAPER),
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--quick", action="store_true", help="sines only, fewer noise levels")
    args = ap.parse_args(argv)

    signals = ("sines",) if args.quick else tuple(SIGNALS)
    noise_levels = NOISE_EPS[::2] if args.quick else NOISE_EPS
    out: dict[str, object] = {"run_s": RUN_S, "error_window": "t >= run_s/2", "steps_s": STEPS_S}

    timing: dict[str, float] = {}
    for ch, (hp, ep) in CHANNELS.items():
        for m in HSMO_METHODS:
            timing[f"hsmo/{ch}/{m}"] = time_update(Hsmo(replace(hp, method=m)))
        for em in ESO_METHODS:
            timing[f"eso/{ch}/{em}"] = time_update(Eso(replace(ep, method=em)))
    out["us_per_update"] = timing

    step_table: list[dict[str, object]] = []
    fits: list[dict[str, object]] = []
    for ch, (hp, ep) in CHANNELS.items():
        n, lip = hp.order, hp.lipschitz
        for sig in signals:
            variants: list[tuple[str, Callable[[float, tuple[float, ...]], Hsmo | Eso]]] = [
                (f"hsmo-{m}", hsmo_maker(replace(hp, method=m))) for m in HSMO_METHODS
            ]
            variants.append(("eso-euler", eso_maker(ep)))
            variants.append(("eso-zoh", eso_maker(replace(ep, method="zoh"))))
            scale = float(np.max(np.abs(SIGNALS[sig](np.linspace(0, RUN_S, 201), n, lip)[0][0])))
            for name, make in variants:
                errs = []
                for dt in STEPS_S:
                    r = run_observer(make, n, lip, sig, dt)
                    errs.append(r.max_err)
                    step_table.append({"channel": ch, "signal": sig, "observer": name,
                                       "dt_s": dt, "max_err": r.max_err, "t_conv_s": r.t_conv_s})
                if name.startswith("hsmo"):
                    for i in range(n):
                        p = fit_exponent(list(FIT_STEPS_S), [e[i] for e in errs[-3:]],
                                         [rounding_floor(n, lip, i, scale)] * 3)
                        fits.append({"channel": ch, "signal": sig, "observer": name,
                                     "derivative": i, "vs": "step", "measured": p,
                                     "theory": float(n - i)})
    out["accuracy_vs_step"] = step_table

    # Sub-steps with the measurement held over a 1 ms tick.
    sub_table: list[dict[str, object]] = []
    for ch, (hp, _) in CHANNELS.items():
        sub_methods: tuple[HsmoMethod, ...] = ("euler", "taylor")
        for m in sub_methods:
            for k in (1, 2, 5, 10):
                r = run_observer(hsmo_maker(replace(hp, method=m, substeps=k)), hp.order,
                                 hp.lipschitz, "sines", 1e-3)
                sub_table.append({"channel": ch, "method": m, "substeps": k, "dt_s": 1e-3,
                                  "max_err": r.max_err})
    out["substeps_at_1ms"] = sub_table

    noise_table: list[dict[str, object]] = []
    for ch, (hp, ep) in CHANNELS.items():
        n, lip = hp.order, hp.lipschitz
        for name, make in (("hsmo-taylor", hsmo_maker(replace(hp, method="taylor"))),
                           ("hsmo-euler", hsmo_maker(replace(hp, method="euler"))),
                           ("eso-euler", eso_maker(ep))):
            base = run_observer(make, n, lip, "sines", 1e-3).max_err
            errs = []
            for eps in noise_levels:
                r = run_observer(make, n, lip, "sines", 1e-3, eps=eps, seed=7)
                errs.append(r.max_err)
                noise_table.append({"channel": ch, "observer": name, "dt_s": 1e-3, "eps": eps,
                                    "max_err": r.max_err})
            if name.startswith("hsmo"):
                for i in range(n):
                    # The noise part: error minus the noise-free error at the same step.
                    pts = [(eps, e[i] - base[i]) for eps, e in zip(noise_levels, errs, strict=True)
                           if eps <= NOISE_FIT_MAX and e[i] > 1.5 * base[i]]
                    p = (fit_exponent([q[0] for q in pts], [q[1] for q in pts])
                         if len(pts) >= 2 else None)
                    fits.append({"channel": ch, "signal": "sines+noise", "observer": name,
                                 "derivative": i, "vs": "noise", "measured": p,
                                 "theory": (n - i) / n})
    out["accuracy_vs_noise"] = noise_table
    out["exponent_fits"] = fits

    if args.json:
        print(json.dumps(out, indent=1))
    else:
        _print_tables(out)
    return 0


def _fmt(errs: tuple[float, ...]) -> str:
    return "  ".join(f"{e:9.2e}" for e in errs)


def _print_tables(out: dict[str, object]) -> None:
    print("# µs per update (1 ms tick, this machine)")
    for k, v in out["us_per_update"].items():  # type: ignore[attr-defined]
        print(f"  {k:28s} {v:6.2f}")
    print("\n# max |error| over t ≥ 5 s, per state (ê, ê̇, …, D̂); t_conv: errors < 10× final after")
    last: tuple[object, ...] | None = None
    for row in out["accuracy_vs_step"]:  # type: ignore[attr-defined]
        key = (row["channel"], row["signal"], row["observer"])
        if key != last:
            print(f"\n  {row['channel']} / {row['signal']} / {row['observer']}")
            last = key
        print(f"    dt={row['dt_s']:.0e}  {_fmt(row['max_err'])}   t_conv={row['t_conv_s']:.2f}s")
    print("\n# sub-steps with the measurement held over the 1 ms tick (sines)")
    for row in out["substeps_at_1ms"]:  # type: ignore[attr-defined]
        print(f"  {row['channel']:8s} {row['method']:7s} k={row['substeps']:2d}  "
              f"{_fmt(row['max_err'])}")
    print("\n# bounded uniform noise ε at dt = 1 ms (sines)")
    last = None
    for row in out["accuracy_vs_noise"]:  # type: ignore[attr-defined]
        key = (row["channel"], row["observer"], None)
        if key != last:
            print(f"\n  {row['channel']} / {row['observer']}")
            last = key
        print(f"    eps={row['eps']:.0e}  {_fmt(row['max_err'])}")
    print("\n# fitted exponents p (error ∝ τᵖ or εᵖ) vs Levant's theory")
    for row in out["exponent_fits"]:  # type: ignore[attr-defined]
        m = row["measured"]
        ms = "  n/a" if m is None else f"{m:5.2f}"
        print(f"  {row['channel']:8s} {row['signal']:11s} {row['observer']:17s} "
              f"deriv {row['derivative']}  vs {row['vs']:5s}  measured {ms}  "
              f"theory {row['theory']:.2f}")


if __name__ == "__main__":
    raise SystemExit(main())
