"""The generated error dynamics against finite differences of the reference ODE ``model.rhs``.

The check is inductive and uses no sympy: level 1 (L_f H = Ḣ, L_f V = V̇) is compared
with ``rhs`` directly, and every higher level with the directional derivative of the
level below along ``rhs``:

    L_f^{k+1} φ (x, u) = ∇(L_f^k φ)(x) · rhs(x, u)

where ∇ is taken by central differences with Richardson extrapolation, one state
coordinate at a time.  For the split of the top level, the drift f1 (f2) is the
derivative along ``rhs(x, (0, 0))`` and g_j along the input columns
``rhs(x, e_j) − rhs(x, 0)`` (``rhs`` is affine in u).  So a wrong sign or term at any
level, or a model change not regenerated, fails here.

Error metric: |generated − reference| / max(|reference|, floor), with floor = 1e-3 × the
RMS of that quantity over the sampled states (per drag reading).  Away from zero this is
the plain relative error; quantities that cross zero inside the envelope (g12 ∝
sin(α+γ), for instance) are judged against their typical size instead of against 0.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from autopilot.model import lie_generated
from autopilot.model.dynamics import rhs, trim
from autopilot.model.lie import (
    ErrorDynamics,
    error_dynamics,
    param_constants,
    with_reference,
)
from autopilot.model.params import AircraftParams, DragReading, params_for

ROOT = Path(__file__).resolve().parent.parent
N_STATES_PER_READING = 200
REL_TOL = 1e-6
FLOOR_FRACTION = 1e-3

# Richardson base steps per state coordinate [H, V, γ, α, q, δT, δ̇T]: small against the
# scale on which each function bends (V ≥ 18 m/s, trigonometric in angles, polynomial in
# q, δT, δ̇T), large enough that round-off after 3 halvings stays ≪ 1e-6.
STEPS = np.array([1.0, 0.5, 0.02, 0.02, 0.05, 0.02, 0.1])
RICHARDSON_LEVELS = 4

QUANTITIES = ("h_dot", "h_ddot", "h_dddot", "f1", "g11", "g12",
              "v_dot", "v_ddot", "f2", "g21", "g22")


def ed_vector(x: NDArray[np.float64], p: AircraftParams, rho: float) -> NDArray[np.float64]:
    ed = error_dynamics(x, p, rho)
    return np.array([getattr(ed, name) for name in QUANTITIES])


def richardson_gradient(
    fun: Callable[[NDArray[np.float64]], NDArray[np.float64]], x: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Jacobian (outputs × 7) of fun at x by Richardson-extrapolated central differences."""
    cols = []
    for i in range(x.size):
        table: list[list[NDArray[np.float64]]] = []
        for k in range(RICHARDSON_LEVELS):
            h = STEPS[i] / 2**k
            e = np.zeros_like(x)
            e[i] = h
            row = [(fun(x + e) - fun(x - e)) / (2.0 * h)]
            for j in range(1, k + 1):
                row.append(row[j - 1] + (row[j - 1] - table[k - 1][j - 1]) / (4**j - 1))
            table.append(row)
        cols.append(table[-1][-1])
    return np.stack(cols, axis=1)


Sample = tuple[NDArray[np.float64], tuple[float, float], float]
Pairs = dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]


def random_state(rng: np.random.Generator) -> Sample:
    """A state across the envelope, an input in range and an air density."""
    x = np.array([
        rng.uniform(0.0, 300.0),
        rng.uniform(18.0, 35.0),
        math.radians(rng.uniform(-15.0, 15.0)),
        math.radians(rng.uniform(-5.0, 12.0)),
        rng.uniform(-0.5, 0.5),
        rng.uniform(0.1, 1.0),
        rng.uniform(-1.0, 1.0),
    ])
    u = (math.radians(rng.uniform(-25.0, 25.0)), rng.uniform(0.0, 1.0))
    return x, u, rng.uniform(1.0, 1.3)


def compare_with_rhs(reading: DragReading, seed: int) -> Pairs:
    """For each quantity: (generated, finite-difference reference) over the sampled states."""
    p = params_for(reading)
    rng = np.random.default_rng(seed)
    names = ["h_dot", "v_dot", "h_ddot", "h_dddot", "f1", "g11", "g12", "h4_total",
             "v_ddot", "f2", "g21", "g22", "v3_total",
             "LgeLfH", "LgtLfH", "LgeLf2H", "LgtLf2H", "LgeLfV", "LgtLfV"]
    gen: dict[str, list[float]] = {n: [] for n in names}
    ref: dict[str, list[float]] = {n: [] for n in names}
    idx = {n: i for i, n in enumerate(QUANTITIES)}
    for _ in range(N_STATES_PER_READING):
        x, u, rho = random_state(rng)
        val = ed_vector(x, p, rho)
        jac = richardson_gradient(partial(ed_vector, p=p, rho=rho), x)
        f_u = rhs(x, u, p, rho=rho)
        f_0 = rhs(x, (0.0, 0.0), p, rho=rho)
        g_e = rhs(x, (1.0, 0.0), p, rho=rho) - f_0
        g_t = rhs(x, (0.0, 1.0), p, rho=rho) - f_0

        def add(name: str, generated: float, reference: float) -> None:
            gen[name].append(generated)
            ref[name].append(reference)

        ed = ErrorDynamics(*(val[idx[n]] for n in ("f1", "f2", "g11", "g12", "g21", "g22",
                                                     "h_dot", "h_ddot", "h_dddot",
                                                     "v_dot", "v_ddot")))
        add("h_dot", ed.h_dot, f_u[0])
        add("v_dot", ed.v_dot, f_u[1])
        add("h_ddot", ed.h_ddot, jac[idx["h_dot"]] @ f_u)
        add("h_dddot", ed.h_dddot, jac[idx["h_ddot"]] @ f_u)
        add("f1", ed.f1, jac[idx["h_dddot"]] @ f_0)
        add("g11", ed.g11, jac[idx["h_dddot"]] @ g_e)
        add("g12", ed.g12, jac[idx["h_dddot"]] @ g_t)
        add("h4_total", ed.lf4_h(*u), jac[idx["h_dddot"]] @ f_u)
        add("v_ddot", ed.v_ddot, jac[idx["v_dot"]] @ f_u)
        add("f2", ed.f2, jac[idx["v_ddot"]] @ f_0)
        add("g21", ed.g21, jac[idx["v_ddot"]] @ g_e)
        add("g22", ed.g22, jac[idx["v_ddot"]] @ g_t)
        add("v3_total", ed.lf3_v(*u), jac[idx["v_ddot"]] @ f_u)
        # Relative degree: the input columns do not reach the lower derivatives (exact 0).
        add("LgeLfH", 0.0, jac[idx["h_dot"]] @ g_e)
        add("LgtLfH", 0.0, jac[idx["h_dot"]] @ g_t)
        add("LgeLf2H", 0.0, jac[idx["h_ddot"]] @ g_e)
        add("LgtLf2H", 0.0, jac[idx["h_ddot"]] @ g_t)
        add("LgeLfV", 0.0, jac[idx["v_dot"]] @ g_e)
        add("LgtLfV", 0.0, jac[idx["v_dot"]] @ g_t)
    return {n: (np.array(gen[n]), np.array(ref[n])) for n in names}


def relative_errors(gen: NDArray[np.float64], ref: NDArray[np.float64]) -> NDArray[np.float64]:
    floor = FLOOR_FRACTION * float(np.sqrt(np.mean(ref**2)))
    return np.abs(gen - ref) / np.maximum(np.abs(ref), floor)


_CACHE: dict[str, Pairs] = {}


def comparison(reading: DragReading) -> Pairs:
    if reading not in _CACHE:
        _CACHE[reading] = compare_with_rhs(reading, seed=20250 + len(reading))
    return _CACHE[reading]


@pytest.mark.parametrize("reading", ["printed", "book"])
@pytest.mark.parametrize(
    "name",
    ["h_dot", "v_dot", "h_ddot", "h_dddot", "f1", "g11", "g12", "h4_total",
     "v_ddot", "f2", "g21", "g22", "v3_total"],
)
def test_lie_derivatives_match_finite_differences_of_rhs(reading: DragReading, name: str) -> None:
    gen, ref = comparison(reading)[name]
    err = relative_errors(gen, ref)
    worst = int(np.argmax(err))
    assert err[worst] < REL_TOL, (
        f"{name} ({reading}): relative error {err[worst]:.2e} at sample {worst}: "
        f"generated {gen[worst]!r}, finite differences {ref[worst]!r}"
    )


@pytest.mark.parametrize("reading", ["printed", "book"])
@pytest.mark.parametrize(
    ("name", "drift"),
    [("LgeLfH", "h_ddot"), ("LgtLfH", "h_ddot"), ("LgeLf2H", "h_dddot"),
     ("LgtLf2H", "h_dddot"), ("LgeLfV", "v_ddot"), ("LgtLfV", "v_ddot")],
)
def test_inputs_do_not_reach_below_the_relative_degree(
    reading: DragReading, name: str, drift: str
) -> None:
    """L_g L_f^k H = 0 for k < 3 and L_g L_f^k V = 0 for k < 2, measured on rhs alone."""
    _, ref = comparison(reading)[name]
    _, drift_ref = comparison(reading)[drift]
    scale = float(np.sqrt(np.mean(drift_ref**2)))
    assert float(np.max(np.abs(ref))) < REL_TOL * scale


def closed_forms(x: NDArray[np.float64], p: AircraftParams, rho: float) -> dict[str, float]:
    """G derived by hand (docs/model.md#plant): independent of the generator.

    L_f²H = [T sin(α+γ) + L cos γ − D sin γ]/m − g, so g12 = ωn²·∂(L_f²H)/∂δT and
    g11 = (q̄Sc·Cm_δe/Iyy)·∂(L_f²H)/∂α; likewise with L_f V = V̇ for g22 and g21.
    """
    _, v, gam, alpha, _, dT, _ = x
    qbar_s = 0.5 * rho * v * v * p.wing_area_m2
    cl = p.cl0 + p.cl_alpha * alpha
    thrust = 0.5 * rho * p.prop_area_m2 * p.c_prop * ((p.k_motor_mps * dT) ** 2 - v * v)
    dthrust_ddT = rho * p.prop_area_m2 * p.c_prop * p.k_motor_mps**2 * dT
    q_de = qbar_s * p.chord_m * p.cm_de / p.iyy_kgm2  # ∂q̇/∂δe
    wn2 = p.omega_n_radps**2
    dcl, dcd = p.cl_alpha, 2.0 * cl * p.cl_alpha / p.k_ind
    dh2_dalpha = (thrust * math.cos(alpha + gam)
                  + qbar_s * (dcl * math.cos(gam) - dcd * math.sin(gam))) / p.mass_kg
    dv1_dalpha = (-thrust * math.sin(alpha) - qbar_s * dcd) / p.mass_kg
    return {
        "g11": q_de * dh2_dalpha,
        "g12": wn2 * dthrust_ddT * math.sin(alpha + gam) / p.mass_kg,
        "g21": q_de * dv1_dalpha,
        "g22": wn2 * dthrust_ddT * math.cos(alpha) / p.mass_kg,
    }


@pytest.mark.parametrize("reading", ["printed", "book"])
def test_decoupling_matrix_matches_hand_derivation(reading: DragReading) -> None:
    p = params_for(reading)
    rng = np.random.default_rng(7)
    for _ in range(50):
        x, _, rho = random_state(rng)
        ed = error_dynamics(x, p, rho)
        for name, expected in closed_forms(x, p, rho).items():
            assert getattr(ed, name) == pytest.approx(expected, rel=1e-12, abs=1e-12), name


@pytest.mark.parametrize("reading", ["printed", "book"])
def test_throttle_column_and_det_g_vanish_with_throttle_position(reading: DragReading) -> None:
    p = params_for(reading)
    rng = np.random.default_rng(11)
    for _ in range(20):
        x, _, rho = random_state(rng)
        at = {}
        for s in (0.0, 1e-6, 1e-3, 0.3):
            xs = x.copy()
            xs[5] = s
            at[s] = error_dynamics(xs, p, rho)
        assert at[0.0].g12 == 0.0 and at[0.0].g22 == 0.0 and at[0.0].det_g == 0.0
        # exactly proportional to δT: g/δT is the same at every δT
        for s in (1e-6, 1e-3):
            assert at[s].g12 / s == pytest.approx(at[0.3].g12 / 0.3, rel=1e-9)
            assert at[s].g22 / s == pytest.approx(at[0.3].g22 / 0.3, rel=1e-9)
        # det G = O(δT): det/δT tends to a finite limit, and det itself to 0
        assert at[1e-6].det_g / 1e-6 == pytest.approx(at[1e-3].det_g / 1e-3, rel=1e-3)
        assert abs(at[1e-6].det_g) < 1e-4 * abs(at[0.3].det_g)
        # the elevator column stays finite and non-zero as δT → 0
        assert at[0.0].g11 != 0.0 and math.isfinite(at[0.0].g11)


def test_trim_is_an_equilibrium_of_the_error_dynamics() -> None:
    """At trim every derivative vanishes once the trim input is applied."""
    p = params_for("printed")
    tr = trim(p, 25.0, 0.0)
    ed = error_dynamics(tr.state(h_m=50.0), p, p.rho_kgm3)
    for value in (ed.h_dot, ed.h_ddot, ed.h_dddot, ed.v_dot, ed.v_ddot):
        assert abs(value) < 1e-8
    assert abs(ed.lf4_h(tr.elevator_rad, tr.throttle)) < 1e-6
    assert abs(ed.lf3_v(tr.elevator_rad, tr.throttle)) < 1e-6
    assert abs(ed.f1) > 1.0  # the drift alone is not zero: the input holds the trim


def test_with_reference_subtracts_the_reference_derivatives() -> None:
    p = params_for("printed")
    ed = error_dynamics([10.0, 25.0, 0.05, 0.03, 0.1, 0.4, 0.2], p, 1.2)
    assert with_reference(ed, 0.0, 0.0) == (ed.f1, ed.f2)
    fh, fv = with_reference(ed, 2.5, -1.5)
    assert fh == ed.f1 - 2.5 and fv == ed.f2 + 1.5


def test_list_tuple_and_array_states_agree() -> None:
    p = params_for("book")
    xl = [10.0, 22.0, -0.1, 0.08, -0.2, 0.7, -0.5]
    assert error_dynamics(xl, p, 1.1) == error_dynamics(tuple(xl), p, 1.1)
    assert error_dynamics(xl, p, 1.1) == error_dynamics(np.array(xl), p, 1.1)


def test_constants_follow_the_params_object() -> None:
    from dataclasses import replace

    p = params_for("printed")
    q = replace(p, omega_n_radps=5.0)
    assert param_constants(p) != param_constants(q)
    x = [0.0, 25.0, 0.0, 0.05, 0.0, 0.5, 0.0]
    assert error_dynamics(x, q, 1.2).g22 == pytest.approx(error_dynamics(x, p, 1.2).g22 / 16.0)
    assert param_constants(p) == tuple(float(getattr(p, n)) for n in lie_generated.PARAM_FIELDS)


@pytest.mark.parametrize(
    ("x", "rho", "match"),
    [
        ([0.0, 25.0, 0.0, 0.0, 0.0, 0.5], 1.2, "7 entries"),
        ([0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0], 1.2, "airspeed"),
        ([0.0, -3.0, 0.0, 0.0, 0.0, 0.5, 0.0], 1.2, "airspeed"),
        ([0.0, math.nan, 0.0, 0.0, 0.0, 0.5, 0.0], 1.2, "airspeed"),
        ([0.0, 25.0, 0.0, 0.0, 0.0, 0.5, 0.0], 0.0, "rho"),
        ([0.0, 25.0, 0.0, 0.0, 0.0, 0.5, 0.0], math.inf, "rho"),
    ],
)
def test_bad_input_is_refused(x: list[float], rho: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        error_dynamics(x, params_for("printed"), rho)


def test_generated_file_is_up_to_date() -> None:
    pytest.importorskip("sympy")
    spec = importlib.util.spec_from_file_location("gen_lie", ROOT / "tools" / "gen_lie.py")
    assert spec is not None and spec.loader is not None
    gen_lie = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen_lie)
    committed = (ROOT / "autopilot" / "model" / "lie_generated.py").read_text(encoding="utf-8")
    import sympy

    made_with = committed.splitlines()[0]
    assert gen_lie.generate_source() == committed, (
        f"lie_generated.py is out of date: run python tools/gen_lie.py "
        f"(committed header: {made_with!r}; installed sympy {sympy.__version__})"
    )
    assert tuple(gen_lie.PARAM_FIELDS) == lie_generated.PARAM_FIELDS


def _report() -> None:
    """Print the worst relative errors and the cost of one call (python tests/test_lie.py)."""
    import timeit

    readings: tuple[DragReading, ...] = ("printed", "book")
    for reading in readings:
        comp = comparison(reading)
        worst_plain = max(
            float(np.max(np.abs(g - r)[np.abs(r) > 0] / np.abs(r[np.abs(r) > 0])))
            for n, (g, r) in comp.items() if not n.startswith("Lg")
        )
        print(f"{reading}: worst plain relative error (no floor) over all quantities "
              f"{worst_plain:.1e}")
        for name, (g, r) in comp.items():
            if name.startswith("Lg"):
                continue
            err = relative_errors(g, r)
            floored = int(np.sum(np.abs(r) < FLOOR_FRACTION * np.sqrt(np.mean(r**2))))
            print(f"  {name:9s} max rel err {np.max(err):.1e}  (floor used at {floored} states)")
    p = params_for("printed")
    x = [15.0, 25.0, 0.087, 0.02, 0.1, 0.4, 0.2]
    xa = np.array(x)
    n = 20000
    for label, arg in (("list", x), ("ndarray", xa)):
        def call(a: list[float] | NDArray[np.float64] = arg) -> ErrorDynamics:
            return error_dynamics(a, p, 1.2682)

        t = min(timeit.repeat(call, number=n, repeat=5))
        print(f"error_dynamics({label} state): {t / n * 1e6:.2f} us per call")


if __name__ == "__main__":
    _report()
