"""Composite continuous high-order nonsingular terminal sliding-mode control (paper eq. 9-12).

With sig(x)^a = |x|^a·sign(x) and the observer's estimates ê̇, ê̈, ê⃛, D̂:

    u_heq = c_h0 sig(e_h)^a_h0 + c_h1 sig(ê̇_h)^a_h1 + c_h2 sig(ê̈_h)^a_h2
            + c_h3 sig(ê⃛_h)^a_h3 + f1 + D̂_h
    u_veq = c_v0 sig(e_v)^a_v0 + c_v1 sig(ê̇_v)^a_v1 + c_v2 sig(ê̈_v)^a_v2 + f2 + D̂_v
    [δe, δt]ᵀ = G⁻¹·[−u_heq + u_hn, −u_veq + u_vn]
    s_h = u_heq + g11 δe + g12 δt,   s_v = u_veq + g21 δe + g22 δt            (eq. 9)
    u̇_hn = −η_h sign(s_h),   u̇_vn = −η_v sign(s_v)                          (eq. 12)

The switching acts only on the derivative of u_n, so δe and δt are continuous.

Which control goes into s (``CcntsmConfig.sliding_eval``)
    Evaluated with the control being applied (``"current_control"``), eq. 9
    gives s ≡ u_n identically (the paper's eq. 14): the sliding variable
    carries no information about the plant and u_n just decays to 0 and
    chatters there with amplitude η·dt.  flywing's default
    ``"previous_control"`` evaluates s with the control applied over the
    previous tick (after actuator limits, supplied by the caller), so s
    measures how far that control is from what eq. 10 now asks for — model
    change over a tick, saturation, guard regularisation — and u_n integrates
    that, small but non-zero.  On the first tick (no previous control) both
    modes use the current control.

Explicit Euler for u_n: this tick's command uses the state passed in; the
returned state is u_n + dt·u̇_n.

Anti-windup (``CcntsmConfig``): with ``conditional_integration`` a u_n
integrator does not integrate in a tick where its increment, mapped through
the inverse K actually used, would push an actuator that the caller reports
saturated further into its limit; and |u_n| is clamped to ``u_hn_max_mps4`` /
``u_vn_max_mps3``.

Singular G: see :class:`autopilot.controllers.paper.gains.InversionGuard`.  When the
guard is active the applied inverse is not G⁻¹, so s ≠ u_n even with
``"current_control"``; ``diagnostics.guard_active`` says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from autopilot.controllers.paper.gains import (
    FLYWING_GUARD,
    PAPER_CCNTSM_GAINS,
    PAPER_EXACT_GUARD,
    CcntsmGains,
    InversionGuard,
    LawDiagnostics,
    LawInputs,
    LawOutput,
)
from autopilot.tick.kernel import CCNTSM, ccntsm_compute

__all__ = [
    "FLYWING_CCNTSM",
    "PAPER_EXACT_CCNTSM",
    "SLIDING_EVALS",
    "Ccntsm",
    "CcntsmConfig",
    "CcntsmState",
    "SlidingEval",
    "ccntsm_params",
]

SlidingEval = Literal["previous_control", "current_control"]
SLIDING_EVALS: tuple[str, ...] = ("previous_control", "current_control")


@dataclass(frozen=True, slots=True)
class CcntsmConfig:
    """Engineering choices around the paper's CCNTSM law.

    sliding_eval: which control enters s (module docstring).
    guard: how G is inverted near det G = 0.
    conditional_integration: stop a u_n integrator while it pushes a saturated actuator.
    u_hn_max_mps4, u_vn_max_mps3: clamp on |u_hn| (m/s⁴) and |u_vn| (m/s³), > 0 (inf = none).
    """

    sliding_eval: SlidingEval = "previous_control"
    guard: InversionGuard = FLYWING_GUARD
    conditional_integration: bool = True
    u_hn_max_mps4: float = 10.0
    u_vn_max_mps3: float = 10.0

    def __post_init__(self) -> None:
        if self.sliding_eval not in SLIDING_EVALS:
            raise ValueError(f"sliding_eval must be one of {SLIDING_EVALS}, got "
                             f"{self.sliding_eval!r}")
        if not isinstance(self.guard, InversionGuard):
            raise ValueError(f"guard must be an InversionGuard, got {type(self.guard).__name__}")
        for name in ("u_hn_max_mps4", "u_vn_max_mps3"):
            v = getattr(self, name)
            if math.isnan(v) or not v > 0.0:
                raise ValueError(f"{name} must be > 0 (inf for no clamp), got {v!r}")


#: The paper's law as printed: plain G⁻¹, no anti-windup, no clamp on u_n
#: (s with the previous control; use sliding_eval="current_control" for eq. 14's s ≡ u_n).
PAPER_EXACT_CCNTSM = CcntsmConfig(
    sliding_eval="previous_control",
    guard=PAPER_EXACT_GUARD,
    conditional_integration=False,
    u_hn_max_mps4=math.inf,
    u_vn_max_mps3=math.inf,
)
#: flywing default: damped inverse near det G = 0, conditional integration, |u_n| ≤ 10.
FLYWING_CCNTSM = CcntsmConfig()


@dataclass(frozen=True, slots=True)
class CcntsmState:
    """The switching integrators: u_hn (m/s⁴) and u_vn (m/s³)."""

    u_hn_mps4: float = 0.0
    u_vn_mps3: float = 0.0


def ccntsm_params(gains: CcntsmGains, config: CcntsmConfig) -> NDArray[np.float64]:
    """The law's parameters in the layout :func:`autopilot.tick.kernel.ccntsm_compute` reads."""
    return CCNTSM.pack(
        a_h=gains.a_h, c_h=gains.c_h, a_v=gains.a_v, c_v=gains.c_v, eta_h=gains.eta_h,
        eta_v=gains.eta_v,
        sliding_previous=1.0 if config.sliding_eval == "previous_control" else 0.0,
        conditional_integration=1.0 if config.conditional_integration else 0.0,
        u_hn_max_mps4=config.u_hn_max_mps4, u_vn_max_mps3=config.u_vn_max_mps3,
        guard=config.guard.vector())


@dataclass(frozen=True, slots=True)
class Ccntsm:
    """The CCNTSM law: :meth:`compute` maps (inputs, state) to (commands, new state)."""

    gains: CcntsmGains = PAPER_CCNTSM_GAINS
    config: CcntsmConfig = FLYWING_CCNTSM
    _vector: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_vector", ccntsm_params(self.gains, self.config))

    @property
    def name(self) -> str:
        """"ccntsm"."""
        return "ccntsm"

    def initial_state(self) -> CcntsmState:
        """u_hn = u_vn = 0."""
        return CcntsmState()

    def compute(self, inputs: LawInputs, state: CcntsmState) -> tuple[LawOutput, CcntsmState]:
        """This tick's δe (rad) and δt (-), before actuator limits, and the next state."""
        inputs.check()
        x = inputs
        pe, pt = x.prev_elevator_rad, x.prev_throttle
        has_prev = pe is not None and pt is not None
        (de, dt_cmd, s_h, s_v, u_heq, u_veq, det_g, det_m, guard, hold_h, hold_v, new_h,
         new_v) = ccntsm_compute(
            x.e_h_m, x.e_h_dot_mps, x.e_h_ddot_mps2, x.e_h_dddot_mps3, x.e_v_mps,
            x.e_v_dot_mps2, x.e_v_ddot_mps3, x.f1_mps4, x.f2_mps3, x.g11, x.g12, x.g21, x.g22,
            x.d_h_hat_mps4, x.d_v_hat_mps3, x.dt_s, has_prev,
            pe if pe is not None else 0.0, pt if pt is not None else 0.0,
            float(x.elevator_sat), float(x.throttle_sat), state.u_hn_mps4, state.u_vn_mps3,
            self._vector,
        )
        diag = LawDiagnostics(
            s_h=s_h, s_v=s_v, u_heq=u_heq, u_veq=u_veq, u_hn=state.u_hn_mps4,
            u_vn=state.u_vn_mps3, det_g=det_g, det_scaled=det_m, guard_active=guard,
            hold_h=hold_h, hold_v=hold_v,
        )
        return LawOutput(de, dt_cmd, diag), CcntsmState(new_h, new_v)
