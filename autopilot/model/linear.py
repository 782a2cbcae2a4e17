"""The paper's longitudinal model trimmed and linearised: ẋ = A δx + B δu about a trim.

States and inputs are those of :mod:`autopilot.model.dynamics` — x = [H, V, γ, α, q, δT,
δ̇T] (m, m/s, rad, rad, rad/s, -, 1/s), u = [δe, δt] (rad, -) — and the outputs are the
states (C = I, D = 0), so ``control.ss(A, B, C, D)`` of python-control takes the arrays as
they are.  A and B are central differences of :func:`~autopilot.model.dynamics.rhs` with a
step per variable of 1e-6 of its scale (the error is O(step²), ~1e-10 here; the tests check
the linear model against the nonlinear one integrated from a small offset).

The modes are the eigenvalues of A, sorted into the airframe's classical modes
(:meth:`Linearisation.modes`): the *short period* and the *phugoid* of the [V, γ, α, q]
block, the throttle lag's two poles (δT, δ̇T), and the height's pure integrator (H does not
enter any other state's equation: an eigenvalue 0).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from autopilot.model.dynamics import (
    DT,
    DT_DOT,
    N_STATES,
    STATE_NAMES,
    H,
    Q,
    Trim,
    V,
    rhs,
)
from autopilot.model.params import AircraftParams

INPUT_NAMES = ("elevator_rad", "throttle_cmd")
#: The finite-difference step of each state and input, relative to these scales.
_X_SCALE = np.array([1.0, 25.0, 0.1, 0.1, 0.1, 0.5, 1.0])
_U_SCALE = np.array([0.1, 0.5])
_REL_STEP = 1e-6


@dataclass(frozen=True)
class Mode:
    """One mode: its name, eigenvalue(s) (1/s), natural frequency ω_n (rad/s), damping ζ
    (None for a real pole), period (s; None unless oscillatory) and time constant 1/|σ| (s;
    None for a pole at 0)."""

    name: str
    eigenvalues: tuple[complex, ...]
    wn_radps: float
    zeta: float | None
    period_s: float | None
    time_constant_s: float | None


@dataclass(frozen=True)
class Linearisation:
    """ẋ = A (x − x₀) + B (u − u₀), y = C x + D u about ``trim`` at density ``rho_kgm3``
    (kg/m³) and height ``h_m`` (m)."""

    trim: Trim
    h_m: float
    rho_kgm3: float
    a: NDArray[np.float64]
    b: NDArray[np.float64]
    c: NDArray[np.float64]
    d: NDArray[np.float64]
    x0: NDArray[np.float64]
    u0: NDArray[np.float64]

    def modes(self) -> list[Mode]:
        """The classical modes (module docstring).

        A is block-triangular — H feeds no other state, and the throttle lag (δT, δ̇T) is fed
        by nothing but δt — so its eigenvalues are those of three blocks: 0 (the height), the
        lag's 2×2 block, and the airframe's [V, γ, α, q] block, whose faster pair is the short
        period and slower pair the phugoid (either pair may be two real poles)."""
        air = np.linalg.eigvals(self.a[V:Q + 1, V:Q + 1])
        air = air[np.argsort(-np.abs(air), kind="stable")]
        lag = np.linalg.eigvals(self.a[DT:DT_DOT + 1, DT:DT_DOT + 1])
        return [_mode("short period", _pair(air[:2])), _mode("phugoid", _pair(air[2:])),
                _mode("throttle lag", _pair(lag)), _mode("height", (complex(self.a[H, H]),))]

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready record: the matrices (row lists), names, trim and modes."""
        t = self.trim
        return {
            "about": "paper's longitudinal model (docs/model.md), linearised about a trim: "
                     "xdot = A (x - x0) + B (u - u0), y = C x + D u",
            "trim": {"v_mps": t.v_mps, "gamma_rad": t.gamma_rad, "alpha_rad": t.alpha_rad,
                     "theta_rad": t.alpha_rad + t.gamma_rad, "elevator_rad": t.elevator_rad,
                     "throttle": t.throttle, "h_m": self.h_m, "rho_kgm3": self.rho_kgm3},
            "states": list(STATE_NAMES), "inputs": list(INPUT_NAMES),
            "outputs": list(STATE_NAMES),
            "A": self.a.tolist(), "B": self.b.tolist(), "C": self.c.tolist(),
            "D": self.d.tolist(), "x0": self.x0.tolist(), "u0": self.u0.tolist(),
            "modes": [{"name": m.name,
                       "eigenvalues": [[z.real, z.imag] for z in m.eigenvalues],
                       "wn_radps": m.wn_radps, "zeta": m.zeta, "period_s": m.period_s,
                       "time_constant_s": m.time_constant_s} for m in self.modes()],
        }

    def save(self, stem: Path) -> tuple[Path, Path]:
        """``stem``.json and ``stem``.npz (arrays A, B, C, D, x0, u0 and the names)."""
        stem.parent.mkdir(parents=True, exist_ok=True)
        js, npz = stem.with_suffix(".json"), stem.with_suffix(".npz")
        js.write_text(json.dumps(self.to_dict(), indent=1) + "\n")
        np.savez(npz, A=self.a, B=self.b, C=self.c, D=self.d, x0=self.x0, u0=self.u0,
                 states=np.array(STATE_NAMES), inputs=np.array(INPUT_NAMES),
                 outputs=np.array(STATE_NAMES))
        return js, npz


def _pair(vals: NDArray[np.generic]) -> tuple[complex, ...]:
    """Two eigenvalues, the negative imaginary part first (a real pair: the slower first)."""
    return tuple(sorted((complex(z) for z in vals), key=lambda z: (z.imag, -z.real)))


def _mode(name: str, lam: tuple[complex, ...]) -> Mode:
    """A mode of its eigenvalues: an oscillatory pair by its upper member, a real pair (or
    pole) by its slowest."""
    z = lam[-1] if abs(lam[-1].imag) > 1e-9 else max(lam, key=lambda w: w.real)
    wn = abs(z)
    oscillatory = abs(z.imag) > 1e-9
    zeta = -z.real / wn if oscillatory and wn > 0.0 else None
    period = 2.0 * math.pi / abs(z.imag) if oscillatory else None
    tc = 1.0 / abs(z.real) if abs(z.real) > 1e-12 else None
    return Mode(name, lam, wn, zeta, period, tc)


def linearise(p: AircraftParams, t: Trim, rho_kgm3: float, h_m: float = 0.0) -> Linearisation:
    """A, B (central differences of the model's ẋ) about the trim ``t`` (C = I, D = 0)."""
    x0 = t.state(h_m)
    u0 = np.array([t.elevator_rad, t.throttle])
    a = np.empty((N_STATES, N_STATES))
    b = np.empty((N_STATES, 2))
    for j in range(N_STATES):
        h = _REL_STEP * _X_SCALE[j]
        e = np.zeros(N_STATES)
        e[j] = h
        a[:, j] = (rhs(x0 + e, u0, p, rho=rho_kgm3) - rhs(x0 - e, u0, p, rho=rho_kgm3)) / (2 * h)
    for j in range(2):
        h = _REL_STEP * _U_SCALE[j]
        e = np.zeros(2)
        e[j] = h
        b[:, j] = (rhs(x0, u0 + e, p, rho=rho_kgm3) - rhs(x0, u0 - e, p, rho=rho_kgm3)) / (2 * h)
    return Linearisation(t, h_m, rho_kgm3, a, b, np.eye(N_STATES), np.zeros((N_STATES, 2)),
                         x0, u0)
