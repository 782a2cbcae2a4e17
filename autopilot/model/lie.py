"""The paper's tracking-error dynamics (eq. 4, docs/model.md#error-dynamics), derived from the
nominal model.

With e_h = H − H_d and e_v = V − V_d,

    e_h⁽⁴⁾ = f1 + g11·δe + g12·δt − H_d⁽⁴⁾ + D_h
    e_v⁽³⁾ = f2 + g21·δe + g22·δt − V_d⁽³⁾ + D_v

where f1, f2 and G = [[g11, g12], [g21, g22]] are the Lie derivatives of the
nominal model of :mod:`autopilot.model.dynamics` (d = 0, healthy actuators):
H has relative degree 4 and V relative degree 3.  They are not transcribed from
the paper's appendix (whose signs were lost in extraction) but derived with
sympy by ``tools/gen_lie.py``, which writes :mod:`autopilot.model.lie_generated`
(plain floats, ``math`` only).  After changing the model, regenerate it with

    python tools/gen_lie.py

``tests/test_lie.py`` checks the generated file against the generator and every
term against finite differences of :func:`autopilot.model.dynamics.rhs`.

G is singular as δT → 0: g12 and g22 are proportional to δT (g12 ∝ δT·sin(α+γ),
g22 ∝ δT·cos α), and so is det G.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from autopilot.model.lie_generated import PARAM_FIELDS, lie_terms
from autopilot.model.params import AircraftParams

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    State = Sequence[float] | NDArray[np.float64]

__all__ = ["ErrorDynamics", "error_dynamics", "param_constants", "with_reference"]


@dataclass(frozen=True, slots=True)
class ErrorDynamics:
    """Nominal Lie derivatives of H and V at one state (SI units; reference terms NOT included).

    f1 (m/s⁴), g11 (m/s⁴ per rad of δe), g12 (m/s⁴ per unit δt): L_f⁴H = f1 + g11·δe + g12·δt.
    f2 (m/s³), g21 (m/s³ per rad), g22 (m/s³ per unit δt): L_f³V = f2 + g21·δe + g22·δt.
    h_dot (m/s), h_ddot (m/s²), h_dddot (m/s³): L_f H, L_f²H, L_f³H (independent of u).
    v_dot (m/s²), v_ddot (m/s³): L_f V, L_f²V (independent of u).
    """

    f1: float
    f2: float
    g11: float
    g12: float
    g21: float
    g22: float
    h_dot: float
    h_ddot: float
    h_dddot: float
    v_dot: float
    v_ddot: float

    @property
    def det_g(self) -> float:
        """det G = g11·g22 − g12·g21 (m/s⁴·m/s³ per rad); → 0 as δT → 0."""
        return self.g11 * self.g22 - self.g12 * self.g21

    def lf4_h(self, de_rad: float, dt: float) -> float:
        """L_f⁴H = f1 + g11·δe + g12·δt (m/s⁴) for elevator δe (rad) and throttle command δt."""
        return self.f1 + self.g11 * de_rad + self.g12 * dt

    def lf3_v(self, de_rad: float, dt: float) -> float:
        """L_f³V = f2 + g21·δe + g22·δt (m/s³) for elevator δe (rad) and throttle command δt."""
        return self.f2 + self.g21 * de_rad + self.g22 * dt


# id(params) -> (params, constants).  Keeping the params object alive in the entry means its
# id cannot be reused by another object while the entry exists, so `entry[0] is p` is exact.
# This avoids hashing a 40-field dataclass on every control tick.
_CACHE: dict[int, tuple[AircraftParams, tuple[float, ...]]] = {}
_CACHE_MAX = 32


def param_constants(p: AircraftParams) -> tuple[float, ...]:
    """The AircraftParams values the generated code needs, in its order (cached per object)."""
    entry = _CACHE.get(id(p))
    if entry is not None and entry[0] is p:
        return entry[1]
    if not isinstance(p, AircraftParams):
        raise TypeError(f"p must be an AircraftParams, got {type(p).__name__}")
    consts = tuple(float(getattr(p, name)) for name in PARAM_FIELDS)
    if len(_CACHE) >= _CACHE_MAX:
        _CACHE.clear()
    _CACHE[id(p)] = (p, consts)
    return consts


def error_dynamics(x: State, p: AircraftParams, rho: float) -> ErrorDynamics:
    """f1, f2, G and the lower Lie derivatives at state x for air density rho (kg/m³).

    ``x = [H, V, γ, α, q, δT, δ̇T]`` as in :mod:`autopilot.model.dynamics` (m, m/s, rad,
    rad, rad/s, -, 1/s); H enters nothing.  Raises ValueError for a state of the wrong
    length, a non-positive or non-finite airspeed, or a non-positive or non-finite density.
    """
    if len(x) != 7:
        raise ValueError(
            f"state must have 7 entries [H, V, gamma, alpha, q, dT, dT_dot], got {len(x)}"
        )
    v = float(x[1])
    if not (v > 0.0 and math.isfinite(v)):
        raise ValueError(f"airspeed x[1] must be finite and > 0 m/s, got {v!r}")
    if not (rho > 0.0 and math.isfinite(rho)):
        raise ValueError(f"rho must be finite and > 0 kg/m^3, got {rho!r}")
    h1, h2, h3, f1, g11, g12, v1, v2, f2, g21, g22 = lie_terms(
        v, float(x[2]), float(x[3]), float(x[4]), float(x[5]), float(x[6]), float(rho),
        param_constants(p),
    )
    return ErrorDynamics(f1, f2, g11, g12, g21, g22, h1, h2, h3, v1, v2)


def with_reference(ed: ErrorDynamics, h_ref_d4: float, v_ref_d3: float) -> tuple[float, float]:
    """(f1 − H_d⁽⁴⁾, f2 − V_d⁽³⁾): the drift of the tracking errors (m/s⁴, m/s³), paper eq. 4."""
    return ed.f1 - h_ref_d4, ed.f2 - v_ref_d3
