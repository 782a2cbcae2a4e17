"""Composite nonlinear dynamic inversion, the paper's comparison law (eq. 28-29).

    u_h1 = k_h0 e_h + k_h1 ê̇_h + k_h2 ê̈_h + k_h3 ê⃛_h
    u_v1 = k_v0 e_v + k_v1 ê̇_v + k_v2 ê̈_v
    [δe, δt]ᵀ = G⁻¹·[−(f1 + D̂_h + u_h1), −(f2 + D̂_v + u_v1)]

With exact estimates the closed loop is linear: (s⁴ + k_h3 s³ + … + k_h0) e_h = 0
and (s³ + k_v2 s² + k_v1 s + k_v0) e_v = 0, i.e. poles at −2 and −4 for the
paper's gains.  The law is static; its state is empty.  G is inverted by the
same :class:`autopilot.controllers.paper.gains.InversionGuard` as CCNTSM.  In the
diagnostics u_heq / u_veq are f + D̂ + u_1, and s and u_n are 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from autopilot.controllers.paper.gains import (
    FLYWING_GUARD,
    PAPER_CNDI_GAINS,
    CndiGains,
    InversionGuard,
    LawDiagnostics,
    LawInputs,
    LawOutput,
)
from autopilot.tick.kernel import CNDI, cndi_compute

__all__ = ["Cndi", "CndiState", "cndi_params"]


@dataclass(frozen=True, slots=True)
class CndiState:
    """CNDI has no state; this empty value keeps the interface uniform."""


_NO_STATE = CndiState()


def cndi_params(gains: CndiGains, guard: InversionGuard) -> NDArray[np.float64]:
    """The law's parameters in the layout :func:`autopilot.tick.kernel.cndi_compute` reads."""
    return CNDI.pack(k_h=gains.k_h, k_v=gains.k_v, guard=guard.vector())


@dataclass(frozen=True, slots=True)
class Cndi:
    """The CNDI law: :meth:`compute` maps (inputs, state) to (commands, the same empty state)."""

    gains: CndiGains = PAPER_CNDI_GAINS
    guard: InversionGuard = FLYWING_GUARD
    _vector: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_vector", cndi_params(self.gains, self.guard))

    @property
    def name(self) -> str:
        """"cndi"."""
        return "cndi"

    def initial_state(self) -> CndiState:
        """The empty state."""
        return _NO_STATE

    def compute(self, inputs: LawInputs, state: CndiState) -> tuple[LawOutput, CndiState]:
        """This tick's δe (rad) and δt (-), before actuator limits."""
        inputs.check()
        x = inputs
        de, dt_cmd, u_heq, u_veq, det_g, det_m, guard = cndi_compute(
            x.e_h_m, x.e_h_dot_mps, x.e_h_ddot_mps2, x.e_h_dddot_mps3, x.e_v_mps,
            x.e_v_dot_mps2, x.e_v_ddot_mps3, x.f1_mps4, x.f2_mps3, x.g11, x.g12, x.g21, x.g22,
            x.d_h_hat_mps4, x.d_v_hat_mps3, self._vector,
        )
        diag = LawDiagnostics(
            s_h=0.0, s_v=0.0, u_heq=u_heq, u_veq=u_veq, u_hn=0.0, u_vn=0.0,
            det_g=det_g, det_scaled=det_m, guard_active=guard,
        )
        return LawOutput(de, dt_cmd, diag), state
