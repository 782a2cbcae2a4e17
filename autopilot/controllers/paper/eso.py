"""Linear extended-state observer (ESO), the paper's comparison observer (eq. 30,
docs/model.md#observers).

For a tracking error with e⁽ⁿ⁻¹⁾ = u_known + D, an ESO of order n has the
states z1 … zn (ê, ê̇, …, ê⁽ⁿ⁻²⁾, D̂) and

    ż_k = z_(k+1) − l_k (z1 − y)              (k < n−1)
    ż_(n−1) = u_known + z_n − l_(n−1) (z1 − y)
    ż_n = −l_n (z1 − y)

Its error dynamics have the characteristic polynomial sⁿ + l1 sⁿ⁻¹ + … + ln,
which must be Hurwitz. The paper's altitude gains are the coefficients of
(s + 20)⁵; the velocity channel uses (s + 20)⁴ (docs/model.md#observers).

Discretisation (``EsoParams.method``), measurement and input held over a call:
``"euler"`` is z ← z + τ ż; ``"zoh"`` is the exact solution of the linear ODE
over the step (matrices from the matrix exponential, computed once per dt).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from autopilot.controllers.paper.observer import ChainObserver, check_positive_gains
from autopilot.model.expm import expm
from autopilot.tick.kernel import OBS_ESO

EsoMethod = Literal["euler", "zoh"]
ESO_METHODS: tuple[EsoMethod, ...] = ("euler", "zoh")
_MAX_ORDER = 12


@dataclass(frozen=True, slots=True)
class EsoParams:
    """Parameters of one ESO channel.

    gains: (l1, …, ln), n ≥ 2, in 1/s, 1/s², …, 1/sⁿ; sⁿ + l1 sⁿ⁻¹ + … + ln must be Hurwitz.
    method: ``"euler"`` or ``"zoh"`` (module docstring).
    """

    gains: tuple[float, ...]
    method: EsoMethod = "euler"

    def __post_init__(self) -> None:
        gains = tuple(self.gains)
        if not 2 <= len(gains) <= _MAX_ORDER:
            raise ValueError(
                f"EsoParams.gains must have between 2 and {_MAX_ORDER} entries (one per state), "
                f"got {len(gains)}"
            )
        gains = check_positive_gains("EsoParams", "l", gains)
        roots = np.roots([1.0, *gains])
        worst = float(np.max(roots.real))
        if worst >= 0.0:
            raise ValueError(
                f"EsoParams.gains {gains} are not Hurwitz: s^{len(gains)} + l1 s^{len(gains) - 1}"
                f" + … has a root with real part {worst:.4g} ≥ 0"
            )
        object.__setattr__(self, "gains", gains)
        if self.method not in ESO_METHODS:
            raise ValueError(f"EsoParams.method must be one of {ESO_METHODS}, got {self.method!r}")

    @property
    def order(self) -> int:
        """n, the number of states."""
        return len(self.gains)

    @classmethod
    def from_bandwidth(
        cls, order: int, omega0_radps: float, method: EsoMethod = "euler"
    ) -> EsoParams:
        """All n poles at −omega0: l_k = C(n, k)·omega0ᵏ (coefficients of (s + omega0)ⁿ)."""
        if isinstance(order, bool) or not isinstance(order, int) or not 2 <= order <= _MAX_ORDER:
            raise ValueError(f"order must be an int in [2, {_MAX_ORDER}], got {order!r}")
        if not (math.isfinite(omega0_radps) and omega0_radps > 0.0):
            raise ValueError(f"omega0_radps must be finite and > 0, got {omega0_radps!r}")
        gains = tuple(math.comb(order, k) * omega0_radps**k for k in range(1, order + 1))
        return cls(gains, method)


#: Paper eq. 30 (altitude channel): coefficients of (s + 20)⁵.
ESO_ALT_PAPER = EsoParams((100.0, 4000.0, 8.0e4, 8.0e5, 3.2e6))
#: Velocity channel (the paper gives none): the same bandwidth, (s + 20)⁴.
ESO_VEL_PAPER = EsoParams((80.0, 2400.0, 32000.0, 160000.0))


def eso_block(params: EsoParams, dt_s: float) -> NDArray[np.float64]:
    """The parameter block :func:`autopilot.tick.kernel.eso_step` reads, for a call of ``dt_s``.

    Layout (n = order): gains l [n], the zero-order-hold matrices Φ [n·n, row-major],
    Γ_y [n], Γ_u [n] (zeros for Euler), method index.
    """
    n = params.order
    gains = np.asarray(params.gains, dtype=float)
    phi, gam_y, gam_u = np.zeros((n, n)), np.zeros(n), np.zeros(n)
    kind = ESO_METHODS.index(params.method)
    if kind == 1:
        a, l_vec, b = continuous_matrices(params)
        aug = np.zeros((n + 2, n + 2))
        aug[:n, :n] = a
        aug[:n, n] = l_vec
        aug[:n, n + 1] = b
        e = expm(aug * dt_s)  # scipy's, remembered on disk (autopilot.model.expm)
        phi, gam_y, gam_u = e[:n, :n], e[:n, n], e[:n, n + 1]
    return np.concatenate([gains, phi.ravel(), gam_y, gam_u, [float(kind)]])


def continuous_matrices(params: EsoParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A − l·c₁ᵀ, l, b) of ż = (A − l c₁ᵀ) z + l·y + b·u_known."""
    n = params.order
    a = np.zeros((n, n))
    a[np.arange(n - 1), np.arange(1, n)] = 1.0
    gains = np.asarray(params.gains, dtype=float)
    a[:, 0] -= gains
    b = np.zeros(n)
    b[n - 2] = 1.0
    return a, gains.copy(), b


class Eso(ChainObserver):
    """One ESO channel with explicit state; same interface as
    :class:`~autopilot.controllers.paper.hsmo.Hsmo`.

    ``z`` is (ê, ê̇, …, ê⁽ⁿ⁻²⁾, D̂).  The step is :func:`autopilot.tick.kernel.eso_step`.
    """

    __slots__ = ()
    _KIND = OBS_ESO

    def __init__(self, params: EsoParams, y0: float = 0.0, derivs: Sequence[float] = ()) -> None:
        if not isinstance(params, EsoParams):
            raise TypeError(f"params must be EsoParams, got {type(params).__name__}")
        super().__init__(params, params.order)
        self.reset(y0, derivs)

    @property
    def params(self) -> EsoParams:
        """The parameters this observer was built with."""
        return self._params

    def continuous_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A − l·c₁ᵀ, l, b) of ż = (A − l c₁ᵀ) z + l·y + b·u_known."""
        return continuous_matrices(self._params)

    def _build_block(self, dt_s: float) -> NDArray[np.float64]:
        return eso_block(self._params, dt_s)

    def _describe(self) -> str:
        return f"ESO (order {self._n})"
