"""Higher-order sliding-mode observer (HSMO), paper eq. 6-7, docs/model.md#observers.

Levant's arbitrary-order robust exact differentiator in recursive form, with a
known input. For a tracking error ``e`` whose dynamics are

    e⁽ⁿ⁻¹⁾ = u_known + D(t),   |Ḋ| ≤ L,

an observer of *order n* has the n states ``z1 … zn`` (this module indexes them
0 … n−1) with ``z_k → e⁽ᵏ⁻¹⁾`` for k < n and ``zn → D``. With v0 = y (the
measured e) and, for k = 1 … n−1,

    v_k  = −λ_k L^(1/(n−k+1)) |z_k − v_(k−1)|^((n−k)/(n−k+1)) sign(z_k − v_(k−1)) + z_(k+1)
    ż_k  = v_k                      (k < n−1)
    ż_(n−1) = u_known + v_(n−1)     (the known input enters the last derivative-state)
    ż_n  = −λ_n L sign(z_n − v_(n−1))

The paper's altitude channel is n = 5, λ = (8, 5, 3, 1.5, 1.1), L = 50; the
velocity channel is n = 4, λ = (5, 3, 1.5, 1.1), L = 150. With the input
``u_known = f + g·u`` in the units of e⁽ⁿ⁻¹⁾ and ``L`` in units of e per sⁿ.

Discretisation (``HsmoParams.method``), each applied ``substeps`` times per
call with the measurement and the known input held over the call:

``"euler"``
    z ← z + τ·ż. The plain explicit Euler step.
``"taylor"``
    Livne & Levant (2014): the Euler step plus the Taylor terms of the chain,
    z_k ← z_k + τ v_k + Σ_{s≥2} τˢ/s!·z_(k+s) (with z_n read as z_n + u_known,
    the estimate of e⁽ⁿ⁻¹⁾). It restores Levant's accuracy asymptotics
    |z_k − e⁽ᵏ⁻¹⁾| = O(L τ^(n−k+1)), which plain Euler loses on signals with
    large intermediate derivatives.
``"taylor_full"``
    The exact discretisation of the integrator chain with every injection term
    held over the step: the Taylor terms plus τ^(s+1)/(s+1)!·(injection of
    z_(k+s)) for s ≥ 1.

The measured comparison and the reason for the default are in
``docs/observers.md`` (``python benchmarks/observer_accuracy.py`` prints them).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from numbers import Real
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from autopilot.controllers.paper.observer import ChainObserver, check_positive_gains
from autopilot.controllers.paper.observer import ObserverDivergedError as ObserverDivergedError
from autopilot.tick.kernel import OBS_HSMO

HsmoMethod = Literal["euler", "taylor", "taylor_full"]
HSMO_METHODS: tuple[HsmoMethod, ...] = ("euler", "taylor", "taylor_full")
#: Chosen by measurement (docs/observers.md): Levant's accuracy asymptotics, for a
#: compiled step of about 0.2 µs a tick (benchmarks/bench_parts.py).
DEFAULT_HSMO_METHOD: HsmoMethod = "taylor"

#: Levant's recommended recursive-form gains λ for the last state first
#: (Levant 2003): read backwards, an order-n observer uses the first n.
_LEVANT_GAINS_LAST_FIRST = (1.1, 1.5, 3.0, 5.0, 8.0, 12.0)
_MAX_ORDER = 12
_MAX_SUBSTEPS = 1000


def levant_gains(order: int) -> tuple[float, ...]:
    """Levant's recommended gains (λ1 … λn) for an order-``order`` observer, 2 ≤ order ≤ 6."""
    if isinstance(order, bool) or not isinstance(order, int) or not 2 <= order <= 6:
        raise ValueError(f"levant_gains: order must be an int in [2, 6], got {order!r}")
    return tuple(reversed(_LEVANT_GAINS_LAST_FIRST[:order]))


@dataclass(frozen=True, slots=True)
class HsmoParams:
    """Parameters of one HSMO channel.

    order: n, the number of states (z1 … zn); e⁽ⁿ⁻¹⁾ = u_known + D.
    lipschitz: L > 0, the assumed bound on |Ḋ| (units of e per sⁿ).
    gains: (λ1, …, λn), all > 0; λ1 multiplies the output-error term.
    substeps: integration sub-steps per ``update`` call (≥ 1). The measurement is
        held over the call, so sub-steps differentiate a staircase
        (docs/model.md#op-discretisation).
    method: ``"euler"``, ``"taylor"`` or ``"taylor_full"`` (module docstring).
    """

    order: int
    lipschitz: float
    gains: tuple[float, ...]
    substeps: int = 1
    method: HsmoMethod = DEFAULT_HSMO_METHOD

    def __post_init__(self) -> None:
        if isinstance(self.order, bool) or not isinstance(self.order, int):
            raise ValueError(f"HsmoParams.order must be an int, got {self.order!r}")
        if not 2 <= self.order <= _MAX_ORDER:
            raise ValueError(
                f"HsmoParams.order must be in [2, {_MAX_ORDER}] (number of states), "
                f"got {self.order}"
            )
        if isinstance(self.lipschitz, bool) or not isinstance(self.lipschitz, Real):
            raise ValueError(f"HsmoParams.lipschitz must be a number, got {self.lipschitz!r}")
        object.__setattr__(self, "lipschitz", float(self.lipschitz))
        if not (math.isfinite(self.lipschitz) and self.lipschitz > 0.0):
            raise ValueError(
                f"HsmoParams.lipschitz must be a finite number > 0, got {self.lipschitz!r}"
            )
        gains = tuple(self.gains)
        if len(gains) != self.order:
            raise ValueError(
                f"HsmoParams.gains must have exactly order = {self.order} entries "
                f"(λ1 … λ{self.order}), got {len(gains)}: {gains!r}"
            )
        object.__setattr__(self, "gains", check_positive_gains("HsmoParams", "λ", gains))
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int):
            raise ValueError(f"HsmoParams.substeps must be an int, got {self.substeps!r}")
        if not 1 <= self.substeps <= _MAX_SUBSTEPS:
            raise ValueError(
                f"HsmoParams.substeps must be in [1, {_MAX_SUBSTEPS}], got {self.substeps}"
            )
        if self.method not in HSMO_METHODS:
            raise ValueError(
                f"HsmoParams.method must be one of {HSMO_METHODS}, got {self.method!r}"
            )

    @classmethod
    def levant(
        cls,
        order: int,
        lipschitz: float,
        *,
        substeps: int = 1,
        method: HsmoMethod = DEFAULT_HSMO_METHOD,
    ) -> HsmoParams:
        """Parameters with Levant's recommended gains for ``order`` (2 … 6)."""
        return cls(order, lipschitz, levant_gains(order), substeps, method)


#: Paper §5: altitude channel, n = 5, L_oh = 50.
HSMO_ALT_PAPER = HsmoParams(order=5, lipschitz=50.0, gains=(8.0, 5.0, 3.0, 1.5, 1.1))
#: Paper §5: velocity channel, n = 4, L_ov = 150.
HSMO_VEL_PAPER = HsmoParams(order=4, lipschitz=150.0, gains=(5.0, 3.0, 1.5, 1.1))


def hsmo_block(params: HsmoParams, dt_s: float) -> NDArray[np.float64]:
    """The parameter block :func:`autopilot.tick.kernel.hsmo_step` reads, for a call of ``dt_s``.

    Layout (n = order): λ_k L^(1/(n−k)) [n], exponents (n−k−1)/(n−k) [n],
    τˢ/s! for s = 0 … n with τ = dt_s / substeps [n + 1], method index, substeps.
    """
    n = params.order
    tau = dt_s / params.substeps
    return np.array(
        [params.gains[k] * params.lipschitz ** (1.0 / (n - k)) for k in range(n)]
        + [(n - k - 1) / (n - k) for k in range(n)]
        + [tau**s / math.factorial(s) for s in range(n + 1)]
        + [float(HSMO_METHODS.index(params.method)), float(params.substeps)]
    )


class Hsmo(ChainObserver):
    """One HSMO channel with explicit state; ``update`` once per control tick.

    ``z`` is (ê, ê̇, …, ê⁽ⁿ⁻²⁾, D̂).  The step is :func:`autopilot.tick.kernel.hsmo_step`
    (compiled), the one implementation the schemes use too.
    """

    __slots__ = ()
    _KIND = OBS_HSMO

    def __init__(self, params: HsmoParams, y0: float = 0.0, derivs: Sequence[float] = ()) -> None:
        if not isinstance(params, HsmoParams):
            raise TypeError(f"params must be HsmoParams, got {type(params).__name__}")
        super().__init__(params, params.order)
        self.reset(y0, derivs)

    @property
    def params(self) -> HsmoParams:
        """The parameters this observer was built with."""
        return self._params

    def _build_block(self, dt_s: float) -> NDArray[np.float64]:
        return hsmo_block(self._params, dt_s)

    def _describe(self) -> str:
        return f"HSMO (order {self._n}, L={self._params.lipschitz})"
