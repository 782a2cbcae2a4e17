"""The gain objects accept the paper's gains and refuse each broken condition on its own.

Independent references: the paper's printed fractions (§5) for the exponent
recursion, and numpy's polynomial roots for the Hurwitz test.
"""

from __future__ import annotations

import math
from dataclasses import replace
from fractions import Fraction

import numpy as np
import pytest

from autopilot.controllers.paper.gains import (
    PAPER_A_H,
    PAPER_A_V,
    PAPER_C_H,
    PAPER_C_V,
    CcntsmGains,
    CndiGains,
    InversionGuard,
    bhat_bernstein_exponents,
    check_hurwitz,
    saturation_side,
)


def _hurwitz_by_roots(coeffs_low_first: tuple[float, ...]) -> bool:
    poly = [1.0, *reversed(coeffs_low_first)]  # numpy wants the highest power first
    return bool(np.all(np.roots(poly).real < 0.0))


def test_paper_gains_are_accepted_and_are_the_printed_fractions() -> None:
    g = CcntsmGains()
    assert g.a_h == tuple(float(Fraction(n, d)) for n, d in ((9, 13), (3, 4), (9, 11), (9, 10)))
    assert g.a_v == tuple(float(Fraction(n, d)) for n, d in ((4, 7), (2, 3), (4, 5)))
    assert (g.eta_h, g.eta_v) == (1.0, 1.0)
    # (s+2)^4 and (s+4)^3: all roots at -2 and -4
    assert np.allclose(np.roots([1.0, *reversed(g.c_h)]), -2.0, atol=1e-3)
    assert np.allclose(np.roots([1.0, *reversed(g.c_v)]), -4.0, atol=1e-3)
    k = CndiGains()
    assert k.k_h == PAPER_C_H and k.k_v == PAPER_C_V


def test_from_top_exponents_reproduces_the_paper() -> None:
    g = CcntsmGains.from_top_exponents(0.9, 0.8)
    assert g.a_h == pytest.approx(PAPER_A_H, abs=1e-14)
    assert g.a_v == pytest.approx(PAPER_A_V, abs=1e-14)
    assert bhat_bernstein_exponents(2 / 3, 2) == pytest.approx((1 / 2, 2 / 3))


def test_exponents_given_as_rounded_floats_pass() -> None:
    g = CcntsmGains(a_h=(0.6923076923, 0.75, 0.8181818182, 0.9), a_v=(0.5714285714, 0.6666666667,
                                                                      0.8))
    assert g.a_h[0] == 0.6923076923


@pytest.mark.parametrize("bad", [0.0, 1.0, -0.2, 1.3])
def test_exponent_outside_open_unit_interval_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match=r"a_h3 = .*open interval \(0, 1\)"):
        CcntsmGains(a_h=(9 / 13, 3 / 4, 9 / 11, bad))
    with pytest.raises(ValueError, match=r"a_v0 = .*open interval \(0, 1\)"):
        CcntsmGains(a_v=(bad, 2 / 3, 4 / 5))
    with pytest.raises(ValueError, match=r"open interval"):
        bhat_bernstein_exponents(bad, 4)


def test_broken_recursion_is_refused_and_names_the_index() -> None:
    # all in (0, 1), Hurwitz fine, but a_h1 is not a_h2·a_h3/(2a_h3 − a_h2)
    with pytest.raises(ValueError, match=r"Bhat–Bernstein.*i = 2.*a_h1"):
        CcntsmGains(a_h=(9 / 13, 0.7, 9 / 11, 9 / 10))
    # the top one changed alone: the recursion fails at the top
    with pytest.raises(ValueError, match=r"Bhat–Bernstein.*i = 2.*a_v1"):
        CcntsmGains(a_v=(4 / 7, 2 / 3, 0.85))
    # off by more than the tolerance
    with pytest.raises(ValueError, match=r"Bhat–Bernstein"):
        CcntsmGains(a_v=(4 / 7 + 1e-4, 2 / 3, 4 / 5))


def test_non_positive_coefficient_is_refused() -> None:
    c = (16.0, 32.0, 0.0, 8.0)
    assert not _hurwitz_by_roots(c)
    with pytest.raises(ValueError, match=r"c_h.*every coefficient must be > 0.*c_h2"):
        CcntsmGains(c_h=c)
    with pytest.raises(ValueError, match=r"c_v.*every coefficient must be > 0.*c_v0"):
        CcntsmGains(c_v=(-64.0, 48.0, 12.0))


def test_each_degree_four_routh_condition_is_checked_on_its_own() -> None:
    first = (1.0, 10.0, 1.0, 1.0)  # positive, but c3·c2 = 1 ≤ c1 = 10
    second = (10.0, 1.0, 2.0, 1.0)  # c3·c2 = 2 > c1 = 1, but c3·c2·c1 = 2 ≤ c1² + c3²·c0 = 11
    assert not _hurwitz_by_roots(first) and not _hurwitz_by_roots(second)
    with pytest.raises(ValueError, match=r"need c3·c2 > c1"):
        CcntsmGains(c_h=first)
    with pytest.raises(ValueError, match=r"need c3·c2·c1 > c1² \+ c3²·c0"):
        CcntsmGains(c_h=second)
    with pytest.raises(ValueError, match=r"k_h.*need c3·c2·c1"):
        CndiGains(k_h=second)


def test_degree_three_routh_condition() -> None:
    bad = (100.0, 1.0, 1.0)  # c2·c1 = 1 ≤ c0 = 100
    assert not _hurwitz_by_roots(bad)
    with pytest.raises(ValueError, match=r"c_v.*need c2·c1 > c0"):
        CcntsmGains(c_v=bad)
    with pytest.raises(ValueError, match=r"k_v.*need c2·c1 > c0"):
        CndiGains(k_v=bad)


def test_hurwitz_check_agrees_with_polynomial_roots() -> None:
    rng = np.random.default_rng(20250713)
    accepted = refused = 0
    for _ in range(400):
        for degree in (3, 4):
            c = tuple(float(v) for v in rng.uniform(-2.0, 60.0, size=degree))
            expected = _hurwitz_by_roots(c)
            try:
                check_hurwitz("c", c)
                got = True
            except ValueError:
                got = False
            assert got == expected, c
            accepted += got
            refused += not got
    assert accepted > 50 and refused > 50  # both branches exercised


@pytest.mark.parametrize("eta", [0.0, -1.0, math.nan, math.inf])
def test_eta_must_be_positive(eta: float) -> None:
    with pytest.raises(ValueError, match="eta_h"):
        CcntsmGains(eta_h=eta)
    with pytest.raises(ValueError, match="eta_v"):
        CcntsmGains(eta_v=eta)


def test_wrong_length_or_non_finite_entries_are_refused() -> None:
    with pytest.raises(ValueError, match=r"a_h must have 4 entries"):
        CcntsmGains(a_h=(0.75, 9 / 11, 0.9))
    with pytest.raises(ValueError, match=r"c_v\[1\] must be finite"):
        CcntsmGains(c_v=(64.0, math.nan, 12.0))
    with pytest.raises(ValueError, match=r"k_v must have 3 entries"):
        CndiGains(k_v=(64.0, 48.0))


def test_gains_are_frozen_and_replace_revalidates() -> None:
    g = CcntsmGains()
    with pytest.raises(AttributeError):
        g.eta_h = 2.0  # type: ignore[misc]
    assert replace(g, eta_h=2.0).eta_h == 2.0
    with pytest.raises(ValueError):
        replace(g, eta_h=-2.0)


def test_inversion_guard_validation() -> None:
    InversionGuard(det_min=0.0)
    for kwargs in ({"det_min": -0.1}, {"det_min": 1.0}, {"damping": 0.0},
                   {"elevator_scale_rad": math.nan}, {"v_scale_mps3": -1.0}):
        with pytest.raises(ValueError, match=next(iter(kwargs))):
            InversionGuard(**kwargs)


def test_saturation_side() -> None:
    assert saturation_side(1.0, 0.0, 1.0) == 1
    assert saturation_side(-0.1, 0.0, 1.0) == -1
    assert saturation_side(0.5, 0.0, 1.0) == 0
