"""What the HSMO and the ESO share: an order-n chain state (ê, ê̇, …, ê⁽ⁿ⁻²⁾, D̂) and its accessors.

Both observers of the paper estimate the same things for a tracking error e
whose (n−1)-th derivative is ``u_known + D``; they differ only in how they
advance the state (:meth:`ChainObserver.update`, in the subclasses).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from numbers import Real
from typing import Any

import numpy as np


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
    """State and accessors of an order-n observer; subclasses implement ``update``."""

    __slots__ = ("_n", "_new", "_params", "_z")

    def __init__(self, params: Any, order: int) -> None:
        self._params = params
        self._n = order
        self._z = np.zeros(order)  # float64 arrays: the compiled steps work on them in place
        self._new = np.zeros(order)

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
        """Advance by dt_s with measurement y and known input u_known (subclasses)."""
        raise NotImplementedError
