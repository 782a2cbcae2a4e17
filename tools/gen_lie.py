"""Derive the paper's tracking-error dynamics symbolically and write them as plain Python.

Run from the repository root::

    python tools/gen_lie.py            # rewrites autopilot/model/lie_generated.py
    python tools/gen_lie.py --check    # exits 1 if the committed file is out of date

The nominal vector field (docs/model.md#plant with d = 0 and healthy actuators) is built
with every longitudinal :class:`~autopilot.model.params.AircraftParams` field
and the air density ρ as symbols.  With ẋ = f(x) + g_e(x)·δe + g_t(x)·δt,

    L_f H, L_f² H, L_f³ H         (do not depend on u: relative degree of H is 4)
    L_f⁴ H = f1 + g11·δe + g12·δt
    L_f V, L_f² V                 (do not depend on u: relative degree of V is 3)
    L_f³ V = f2 + g21·δe + g22·δt

are computed by repeated differentiation along the full field (u as symbols),
checked to be u-free / affine in u, split into their coefficients, and printed
through ``sympy.cse`` as one function using only the ``math`` module.
"""

from __future__ import annotations

import argparse
import hashlib
import re
import sys
from collections.abc import Sequence
from pathlib import Path

import sympy as sp
from sympy.printing.precedence import PRECEDENCE
from sympy.printing.pycode import PythonCodePrinter

ROOT = Path(__file__).resolve().parent.parent
TARGET = ROOT / "autopilot" / "model" / "lie_generated.py"
#: Holds the generated file's SHA-256, so that numba's cache of the compiled kernel (keyed on
#: kernel.py alone) is invalidated when the generated code changes.
KERNEL = ROOT / "autopilot" / "tick" / "kernel.py"
_HASH_LINE = re.compile(r'^LIE_GENERATED_SHA256 = "[0-9a-f]*"$', re.MULTILINE)

#: AircraftParams fields used by the longitudinal model, in the order of the constants tuple.
PARAM_FIELDS: tuple[str, ...] = (
    "mass_kg",
    "iyy_kgm2",
    "wing_area_m2",
    "chord_m",
    "prop_area_m2",
    "c_prop",
    "k_motor_mps",
    "g_mps2",
    "cl0",
    "cl_alpha",
    "cd0",
    "k_ind",
    "cm0",
    "cm_alpha",
    "cm_de",
    "zeta",
    "omega_n_radps",
)
#: State arguments of the generated function (H itself enters nothing).
STATE_ARGS: tuple[str, ...] = ("v", "gamma", "alpha", "q", "dT", "dT_dot")
#: Names of the returned values, in order.
OUTPUTS: tuple[str, ...] = (
    "h_dot", "h_ddot", "h_dddot", "f1", "g11", "g12",
    "v_dot", "v_ddot", "f2", "g21", "g22",
)


def derive() -> tuple[tuple[sp.Symbol, ...], sp.Symbol, tuple[sp.Symbol, ...], list[sp.Expr]]:
    """Symbolic state args, ρ, parameter symbols and the expressions named in OUTPUTS."""
    h, v, gam, alpha, q, dT, dT_dot = sp.symbols("h v gamma alpha q dT dT_dot", real=True)
    de, dt = sp.symbols("de dt", real=True)
    rho = sp.Symbol("rho", positive=True)
    par = sp.symbols(" ".join(PARAM_FIELDS), real=True)
    (m, iyy, S, c, Sp, Cp, KT, g, cl0, cla, cd0, k_ind, cm0, cma, cmde, zeta, wn) = par

    qbar_s = rho * v**2 * S / 2
    cl = cl0 + cla * alpha
    lift = qbar_s * cl
    drag = qbar_s * (cd0 + cl**2 / k_ind)
    moment = qbar_s * c * (cm0 + cma * alpha + cmde * de)
    thrust = rho * Sp * Cp * ((KT * dT) ** 2 - v**2) / 2

    gam_dot = (thrust * sp.sin(alpha) + lift) / (m * v) - g * sp.cos(gam) / v
    field = sp.Matrix([
        v * sp.sin(gam),
        (thrust * sp.cos(alpha) - drag) / m - g * sp.sin(gam),
        gam_dot,
        q - gam_dot,
        moment / iyy,
        dT_dot,
        -2 * zeta * wn * dT_dot - wn**2 * dT + wn**2 * dt,
    ])
    state = sp.Matrix([h, v, gam, alpha, q, dT, dT_dot])

    def lie(phi: sp.Expr) -> sp.Expr:
        return sum((sp.diff(phi, xi) * fi for xi, fi in zip(state, field, strict=True)), sp.S.Zero)

    def u_free(expr: sp.Expr, what: str) -> sp.Expr:
        if expr.has(de) or expr.has(dt):
            raise AssertionError(f"{what} depends on the input: relative degree is wrong")
        return expr

    def split(expr: sp.Expr, what: str) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
        ge, gt = sp.diff(expr, de), sp.diff(expr, dt)
        if ge.has(de) or ge.has(dt) or gt.has(de) or gt.has(dt):
            raise AssertionError(f"{what} is not affine in (de, dt)")
        return expr.subs({de: 0, dt: 0}), ge, gt

    h1 = u_free(lie(h), "L_f H")
    h2 = u_free(lie(h1), "L_f^2 H")
    h3 = u_free(lie(h2), "L_f^3 H")
    f1, g11, g12 = split(lie(h3), "L_f^4 H")
    v1 = u_free(lie(v), "L_f V")
    v2 = u_free(lie(v1), "L_f^2 V")
    f2, g21, g22 = split(lie(v2), "L_f^3 V")
    if g11 == 0 or g22 == 0:
        raise AssertionError("decoupling matrix has a structural zero on its diagonal")
    args = (v, gam, alpha, q, dT, dT_dot)
    return args, rho, par, [h1, h2, h3, f1, g11, g12, v1, v2, f2, g21, g22]


class _Printer(PythonCodePrinter):
    """Python printer that writes x**2 and x**3 as parenthesised products (faster than ``**``)."""

    def _print_Pow(self, expr: sp.Pow, rational: bool = False) -> str:
        base, exp = expr.base, expr.exp
        if exp.is_Integer and 2 <= int(exp) <= 3:
            b = self.parenthesize(base, PRECEDENCE["Mul"] + 1)
            return "(" + "*".join([b] * int(exp)) + ")"
        return str(super()._print_Pow(expr, rational=rational))


def generate_source() -> str:
    """The full text of ``lie_generated.py`` (deterministic for a given sympy version)."""
    args, rho, par, exprs = derive()
    subs, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"), optimizations="basic")
    pr = _Printer({"fully_qualified_modules": True, "standard": "python3"})
    lines = [
        '"""GENERATED by tools/gen_lie.py with sympy ' + sp.__version__ + " -- do not edit.",
        "",
        "Regenerate with ``python tools/gen_lie.py``; tests/test_lie.py fails when this file",
        "and the generator disagree.  Use it through :mod:`autopilot.model.lie`.",
        '"""',
        "",
        "import math",
        "",
        "PARAM_FIELDS = (",
        *[f"    {name!r}," for name in PARAM_FIELDS],
        ")",
        "OUTPUTS = (",
        *[f"    {name!r}," for name in OUTPUTS],
        ")",
        "",
        "",
        f"def lie_terms({', '.join(map(str, args))}, {rho}, c):",
        '    """' + ", ".join(OUTPUTS) + " of the nominal model.",
        "",
        "    State in SI units and radians, rho in kg/m^3, c the AircraftParams values named",
        "    in PARAM_FIELDS, in that order.",
        '    """',
        f"    {', '.join(map(str, par))} = c",
    ]
    lines += [f"    {sym} = {pr.doprint(expr)}" for sym, expr in subs]
    out_names = []
    for name, expr in zip(OUTPUTS, reduced, strict=True):
        lines.append(f"    {name} = {pr.doprint(expr)}")
        out_names.append(name)
    lines.append(f"    return ({', '.join(out_names)})")
    return "\n".join(lines) + "\n"


def kernel_with_hash(kernel_src: str, generated_src: str) -> str:
    """kernel.py's text with LIE_GENERATED_SHA256 set to the hash of ``generated_src``."""
    digest = hashlib.sha256(generated_src.encode("utf-8")).hexdigest()
    out, n = _HASH_LINE.subn(f'LIE_GENERATED_SHA256 = "{digest}"', kernel_src)
    if n != 1:
        raise RuntimeError(f"{KERNEL.relative_to(ROOT)} has no single LIE_GENERATED_SHA256 line")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only compare, do not write")
    ns = ap.parse_args(argv)
    src = generate_source()
    kernel_src = KERNEL.read_text(encoding="utf-8")
    kernel_new = kernel_with_hash(kernel_src, src)
    if ns.check:
        current = TARGET.read_text(encoding="utf-8") if TARGET.exists() else ""
        if current != src or kernel_src != kernel_new:
            print(f"{TARGET.relative_to(ROOT)} or the hash in {KERNEL.relative_to(ROOT)} is out "
                  "of date: run python tools/gen_lie.py")
            return 1
        print(f"{TARGET.relative_to(ROOT)} is up to date")
        return 0
    TARGET.write_text(src, encoding="utf-8")
    if kernel_new != kernel_src:
        KERNEL.write_text(kernel_new, encoding="utf-8")
    print(f"wrote {TARGET.relative_to(ROOT)} ({len(src.splitlines())} lines)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
