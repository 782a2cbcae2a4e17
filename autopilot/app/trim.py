"""``flywing trim``: the paper's model trimmed for steady flight, and linearised there.

    flywing trim --v 22 --h 120 [--gamma-deg G] [--drag book|printed] [--out STEM]

prints α, θ, δe and δT of the trim, the accelerations left at it (the residual of the
trim's equations), and the modes of the linear model (short period, phugoid, throttle lag,
height).  ``--out STEM`` writes STEM.json and STEM.npz: A, B, C, D, the operating point and
the names of the states, inputs and outputs (:mod:`autopilot.model.linear`).  The density
at ``--h`` is that of the plant's atmosphere (:mod:`autopilot.model.atmosphere`).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from autopilot.model.atmosphere import density_kgm3
from autopilot.model.dynamics import GAMMA, Q, V, rhs, trim
from autopilot.model.linear import linearise
from autopilot.model.params import params_for


def report(v_mps: float, h_m: float, gamma_deg: float, drag: str,
           out: Path | None = None) -> str:
    """The text ``flywing trim`` prints (ValueError: why there is no trim)."""
    if not (math.isfinite(v_mps) and 5.0 <= v_mps <= 80.0):
        raise ValueError(f"--v must be an airspeed in [5, 80] m/s, got {v_mps}")
    if not (math.isfinite(gamma_deg) and abs(gamma_deg) <= 30.0):
        raise ValueError(f"--gamma-deg must be in [-30, 30] deg, got {gamma_deg}")
    p = params_for(drag)  # type: ignore[arg-type]
    rho = density_kgm3(h_m, p.rho_kgm3)
    t = trim(p, v_mps, math.radians(gamma_deg), rho=rho)
    lin = linearise(p, t, rho, h_m)
    res = rhs(lin.x0, lin.u0, p, rho=rho)
    lines = [
        f"trim of the paper's model ({drag} drag) at V = {v_mps:g} m/s, H = {h_m:g} m "
        f"(rho = {rho:.4f} kg/m3), gamma = {gamma_deg:g} deg:",
        f"  alpha     {math.degrees(t.alpha_rad):9.4f} deg",
        f"  theta     {math.degrees(t.alpha_rad + t.gamma_rad):9.4f} deg",
        f"  elevator  {math.degrees(t.elevator_rad):9.4f} deg",
        f"  throttle  {t.throttle:9.4f}",
        f"  residual  dV/dt {res[V]:.1e} m/s2, V*dgamma/dt {res[GAMMA] * v_mps:.1e} m/s2, "
        f"dq/dt {res[Q]:.1e} rad/s2",
        "modes of the linearisation:",
    ]
    for m in lin.modes():
        if m.zeta is not None and m.period_s is not None:
            lam = m.eigenvalues[-1]
            poles = f"{lam.real:+.4f} ±{abs(lam.imag):.4f}j"
            shape = f"wn {m.wn_radps:.3f} rad/s, zeta {m.zeta:.3f}, period {m.period_s:.2f} s"
        else:
            poles = ", ".join(f"{z.real:+.4f}" for z in m.eigenvalues)
            shape = (f"real, the slowest's time constant {m.time_constant_s:.3g} s"
                     if m.time_constant_s else "an integrator (pole at 0)")
        lines.append(f"  {m.name:13s} {poles} 1/s: {shape}")
    if out is not None:
        js, npz = lin.save(out)
        lines.append(f"wrote {js} and {npz} (A, B, C, D: control.ss(A, B, C, D))")
    return "\n".join(lines)


def cmd_trim(args: argparse.Namespace) -> int:
    """``flywing trim``: print the trim and its modes (2 with the reason when there is none)."""
    try:
        print(report(args.v, args.h, args.gamma_deg, args.drag, args.out))
    except ValueError as exc:
        print(f"flywing trim: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"flywing trim: --out {args.out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``flywing trim`` on the command's subparsers."""
    t = sub.add_parser("trim", help="trim the paper's model for steady flight and linearise "
                                    "it there")
    t.add_argument("--v", type=float, default=25.0, metavar="MPS", help="airspeed (m/s)")
    t.add_argument("--h", type=float, default=100.0, metavar="M",
                   help="height above sea level (m): the air's density (default 100)")
    t.add_argument("--gamma-deg", type=float, default=0.0, metavar="DEG",
                   help="air-relative flight-path angle (deg, > 0 climbing; default 0)")
    t.add_argument("--drag", choices=("book", "printed"), default="book",
                   help="induced-drag reading (default book, as the missions)")
    t.add_argument("--out", type=Path, metavar="STEM",
                   help="write the linearisation to STEM.json and STEM.npz")
    t.set_defaults(func=cmd_trim)
