"""The lateral hold on a small lateral-directional model built from the Aerosonde derivatives.

The model (level flight, θ = α = q = 0, constant airspeed):

    β̇ = q̄S/(mV)·(CYβ β + CYδr δr) + (g/V) sin φ − r
    [Jx −Jxz; −Jxz Jz]·[ṗ; ṙ] = q̄Sb·[Cl; Cn],
        Cl = Clβ β + Clp p̂ + Clr r̂ + Clδa δa + Clδr δr   (p̂ = p·b/2V, r̂ = r·b/2V)
        Cn = Cnβ β + Cnp p̂ + Cnr r̂ + Cnδa δa + Cnδr δr
    φ̇ = p,   ψ̇ = r cos φ

with positive δa rolling right (Clδa > 0) and positive δr yawing left (Cnδr < 0).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from autopilot.controllers.lateral import LateralGains, lateral_hold, wrap_pi
from autopilot.model.params import AircraftParams

P = AircraftParams()
V = 25.0


def _deriv(x: NDArray[np.float64], da: float, dr: float) -> NDArray[np.float64]:
    beta, p, r, phi, _psi = x
    qbar = 0.5 * P.rho_kgm3 * V * V
    s, b = P.wing_area_m2, P.span_m
    ph, rh = p * b / (2 * V), r * b / (2 * V)
    cy = P.cy_beta * beta + P.cy_dr * dr
    cl = P.cl_beta * beta + P.cl_p * ph + P.cl_r * rh + P.cl_da * da + P.cl_dr * dr
    cn = P.cn_beta * beta + P.cn_p * ph + P.cn_r * rh + P.cn_da * da + P.cn_dr * dr
    j = np.array([[P.ixx_kgm2, -P.ixz_kgm2], [-P.ixz_kgm2, P.izz_kgm2]])
    pdot, rdot = np.linalg.solve(j, qbar * s * b * np.array([cl, cn]))
    beta_dot = qbar * s * cy / (P.mass_kg * V) + P.g_mps2 / V * math.sin(phi) - r
    return np.array([beta_dot, pdot, rdot, p, r * math.cos(phi)])


def _fly(gains: LateralGains, x0: tuple[float, ...], heading_cmd: float | None,
         t_end_s: float, dt: float = 0.01) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                     bool]:
    x = np.array(x0, dtype=float)
    xs = [x.copy()]
    us = []
    saturated = False
    for _ in range(int(t_end_s / dt)):
        out = lateral_hold(gains, phi_rad=x[3], p_radps=x[1], r_radps=x[2], v_mps=V,
                           psi_rad=x[4], heading_cmd_rad=heading_cmd, beta_rad=x[0])
        saturated |= out.aileron_saturated or out.rudder_saturated
        u = (out.aileron_rad, out.rudder_rad)
        us.append(u)
        k1 = _deriv(x, *u)
        k2 = _deriv(x + 0.5 * dt * k1, *u)
        k3 = _deriv(x + 0.5 * dt * k2, *u)
        k4 = _deriv(x + dt * k3, *u)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        xs.append(x.copy())
    return np.array(xs), np.array(us), saturated


def test_wings_level_from_20_degrees_of_bank() -> None:
    g = LateralGains()
    xs, us, saturated = _fly(g, (0.0, 0.0, 0.0, math.radians(20.0), 0.0), None, 15.0)
    assert not saturated
    assert np.max(np.abs(us[:, 0])) <= g.aileron_limit_rad
    assert np.max(np.abs(us[:, 1])) <= g.rudder_limit_rad
    assert np.max(np.abs(xs[int(3.0 / 0.01):, 3])) < math.radians(1.0)
    assert abs(xs[-1, 3]) < math.radians(0.1)
    assert np.max(np.abs(xs[:, 0])) < math.radians(5.0)  # sideslip stays small


@pytest.mark.parametrize(("psi0_deg", "cmd_deg"), [(0.0, 30.0), (0.0, -30.0), (350.0, 20.0)])
def test_heading_error_of_30_degrees_is_removed(psi0_deg: float, cmd_deg: float) -> None:
    g = LateralGains()
    cmd = math.radians(cmd_deg)
    xs, us, saturated = _fly(g, (0.0, 0.0, 0.0, 0.0, math.radians(psi0_deg)), cmd, 40.0)
    err = np.array([wrap_pi(cmd - psi) for psi in xs[:, 4]])
    assert not saturated
    assert np.max(np.abs(us[:, 0])) <= g.aileron_limit_rad
    assert np.max(np.abs(us[:, 1])) <= g.rudder_limit_rad
    assert np.max(np.abs(err[int(25.0 / 0.01):])) < math.radians(2.0)
    # it banks the short way round and within the bank limit
    turn_sign = math.copysign(1.0, wrap_pi(cmd - math.radians(psi0_deg)))
    assert turn_sign * xs[int(2.0 / 0.01), 3] > math.radians(5.0)
    assert np.max(np.abs(xs[:, 3])) < g.bank_limit_rad + math.radians(3.0)
    assert np.max(np.abs(xs[:, 0])) < math.radians(5.0)


def test_signs_of_the_loops() -> None:
    g = LateralGains()
    out = lateral_hold(g, phi_rad=0.1, p_radps=0.0, r_radps=0.0, v_mps=V)
    assert out.aileron_rad < 0.0  # banked right: roll left
    out = lateral_hold(g, phi_rad=0.0, p_radps=0.0, r_radps=0.2, v_mps=V)
    assert out.rudder_rad > 0.0  # yawing right: rudder trailing edge left, nose left
    out = lateral_hold(g, phi_rad=0.0, p_radps=0.0, r_radps=0.0, v_mps=V, psi_rad=0.0,
                       heading_cmd_rad=math.radians(90.0))
    assert out.bank_cmd_rad == g.bank_limit_rad and out.aileron_rad > 0.0
    assert out.heading_error_rad == pytest.approx(math.pi / 2)


def test_validation() -> None:
    with pytest.raises(ValueError, match="k_phi"):
        LateralGains(k_phi=0.0)
    with pytest.raises(ValueError, match="bank_limit_rad"):
        LateralGains(bank_limit_rad=math.radians(70.0))
    with pytest.raises(ValueError, match="k_r_s"):
        LateralGains(k_r_s=-0.1)
    with pytest.raises(ValueError, match="finite"):
        lateral_hold(LateralGains(), phi_rad=math.nan, p_radps=0.0, r_radps=0.0, v_mps=V)
    assert wrap_pi(math.radians(350.0)) == pytest.approx(math.radians(-10.0))
