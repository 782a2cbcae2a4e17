"""What the HSMO and the ESO share: an order-n chain state (ê, ê̇, …, ê⁽ⁿ⁻²⁾, D̂) and its accessors.

Both observers of the paper estimate the same things for a tracking error e
whose (n−1)-th derivative is ``u_known + D``; they differ only in how they
advance the state (:meth:`ChainObserver.update`, in the subclasses).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from numbers import Real
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from autopilot.tick.kernel import observer_step


class ObserverDivergedError(ArithmeticError):
    """An observer's state would have become non-finite; the state is left as it was."""


def check_finite(name: str, value: float) -> None:
    """Raise ValueError naming ``name`` unless ``value`` is finite."""
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")


def check_positive_gains(owner: str, symbol: str, gains: tuple[object, ...]) -> tuple[float, ...]:
    """The gains as floats; ValueError naming ``owner.gains[<symbol><i>]`` unless each is a
    finite number > 0 (positive gains: Levant's λ, and necessary for a Hurwitz ESO)."""
    out = []
    for i, g in enumerate(gains, start=1):
        if isinstance(g, bool) or not isinstance(g, Real):
            raise ValueError(f"{owner}.gains[{symbol}{i}] must be a number, got {g!r}")
        x = float(g)
        if not (math.isfinite(x) and x > 0.0):
            raise ValueError(f"{owner}.gains[{symbol}{i}] must be finite and > 0, got {g!r}")
        out.append(x)
    return tuple(out)


class ChainObserver:
    """State, accessors and the update of an order-n observer.

    Subclasses say which step they are (``_KIND``, as :func:`autopilot.tick.kernel.observer_step`
    reads it), build its parameter block for a step (``_build_block``) and describe
    themselves in errors (``_describe``).
    """

    __slots__ = ("_block", "_block_dt", "_c", "_n", "_new", "_params", "_z")
    _KIND: ClassVar[float]

    def __init__(self, params: Any, order: int) -> None:
        self._params = params
        self._n = order
        self._z = np.zeros(order)  # float64 arrays: the compiled steps work on them in place
        self._new = np.zeros(order)
        self._c = np.zeros(order)
        self._block: NDArray[np.float64] | None = None  # built for the dt of the first update
        self._block_dt = -1.0

    def _build_block(self, dt_s: float) -> NDArray[np.float64]:
        """The parameter block for a step of dt_s (subclasses)."""
        raise NotImplementedError

    def _describe(self) -> str:
        """The observer in an error message (subclasses)."""
        raise NotImplementedError

    @property
    def params(self) -> Any:
        """The parameters this observer was built with."""
        return self._params

    @property
    def order(self) -> int:
        """n, the number of states."""
        return self._n

    @property
    def z(self) -> tuple[float, ...]:
        """The state (ê, ê̇, …, ê⁽ⁿ⁻²⁾, D̂)."""
        return tuple(self._z.tolist())

    @property
    def e_hat(self) -> float:
        """ê, the filtered measurement (units of e)."""
        return float(self._z[0])

    @property
    def d_hat(self) -> float:
        """D̂, the lumped-disturbance estimate (units of e per sⁿ⁻¹)."""
        return float(self._z[-1])

    def derivative(self, i: int) -> float:
        """ê⁽ⁱ⁾ for 0 ≤ i ≤ n−2 (units of e per sⁱ)."""
        if not 0 <= i <= self._n - 2:
            raise IndexError(f"derivative index must be in [0, {self._n - 2}], got {i}")
        return float(self._z[i])

    def reset(self, y0: float, derivs: Sequence[float] = ()) -> None:
        """Set ê = y0 and (ê̇, …, D̂) to ``derivs`` (missing entries 0)."""
        if len(derivs) > self._n - 1:
            raise ValueError(
                f"derivs may hold at most order − 1 = {self._n - 1} values "
                f"(ê̇ … D̂), got {len(derivs)}"
            )
        check_finite("y0", y0)
        for i, d in enumerate(derivs):
            check_finite(f"derivs[{i}]", d)
        z = self._z
        z[0] = float(y0)
        for k in range(1, self._n):
            z[k] = float(derivs[k - 1]) if k - 1 < len(derivs) else 0.0

    def update(self, y: float, u_known: float, dt_s: float) -> None:
        """Advance by ``dt_s`` seconds with measurement ``y`` and known input ``u_known``.

        ``u_known`` = f + g·u, in units of e per sⁿ⁻¹. Raises ValueError on a
        non-finite input or dt_s ≤ 0, ObserverDivergedError (state unchanged)
        if the new state would not be finite.
        """
        if not (dt_s > 0.0 and math.isfinite(dt_s)):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
        if not (math.isfinite(y) and math.isfinite(u_known)):
            raise ValueError(f"y and u_known must be finite, got y={y!r}, u_known={u_known!r}")
        if self._block is None or dt_s != self._block_dt:
            self._block = self._build_block(dt_s)
            self._block_dt = dt_s
        if not observer_step(self._z, self._new, self._c, float(y), float(u_known), float(dt_s),
                             self._KIND, self._block):
            raise ObserverDivergedError(
                f"{self._describe()} state would become non-finite from z={self.z} "
                f"with y={y}, u_known={u_known}, dt_s={dt_s}"
            )
