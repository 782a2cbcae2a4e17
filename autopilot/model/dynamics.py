"""The paper's longitudinal model (eq. 1-3, docs/model.md#plant), written plainly.

State ``x = [H, V, γ, α, q, δT, δ̇T]`` (m, m/s, rad, rad, rad/s, -, 1/s), inputs
``u = [δe, δt]`` (rad, -).  V is airspeed and γ the air-relative flight-path
angle.  This is the independent reference that the JSBSim plant is checked
against, and the nominal model that the error dynamics are derived from.

Disturbances enter as in the paper (``d_v, d_γ, d_α, d_q``) plus the physical
effect of a time-varying along-path horizontal wind: with a headwind ``w(t)``
(positive against the nose, so airspeed = ground speed + w), the air mass
accelerates at ``−ẇ`` along the track and the air-relative equations gain
``+ẇ cos γ`` in V̇ and ``−ẇ sin γ / V`` in γ̇ (and ``−γ̇`` in α̇).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from autopilot.model.params import AircraftParams

H, V, GAMMA, ALPHA, Q, DT, DT_DOT = range(7)
STATE_NAMES = (
    "h_m", "v_mps", "gamma_rad", "alpha_rad", "q_radps", "throttle_pos", "throttle_rate_ps",
)
N_STATES = 7


@dataclass(frozen=True, slots=True)
class Disturbance:
    """What acts on the plant beyond the nominal model (truth; the controller never sees it).

    wind_rate_mps2: ẇ, rate of the along-path headwind (m/s²).
    elevator_eff, throttle_eff: remaining effectiveness (1 = healthy, 0.8 = 20 % loss).
    d_v (m/s²), d_gamma (rad/s), d_alpha (rad/s), d_q (rad/s²): the paper's additive terms.
    """

    wind_rate_mps2: float = 0.0
    elevator_eff: float = 1.0
    throttle_eff: float = 1.0
    d_v: float = 0.0
    d_gamma: float = 0.0
    d_alpha: float = 0.0
    d_q: float = 0.0


NO_DISTURBANCE = Disturbance()


@dataclass(frozen=True, slots=True)
class Forces:
    """Aerodynamic and propulsive forces (N) and pitching moment (N·m)."""

    lift_n: float
    drag_n: float
    thrust_n: float
    moment_nm: float


def lift_coefficient(p: AircraftParams, alpha: float) -> float:
    """CL = 0.28 + 3.45 α."""
    return p.cl0 + p.cl_alpha * alpha


def drag_coefficient(p: AircraftParams, alpha: float) -> float:
    """CD = 0.0437 + CL²/k_ind."""
    cl = lift_coefficient(p, alpha)
    return p.cd0 + cl * cl / p.k_ind


def moment_coefficient(p: AircraftParams, alpha: float, de_eff_rad: float) -> float:
    """CM = −0.02338 − 0.38 α − 0.5 δe (δe already scaled by its effectiveness)."""
    return p.cm0 + p.cm_alpha * alpha + p.cm_de * de_eff_rad


def thrust_n(p: AircraftParams, v_mps: float, throttle_pos: float, rho: float) -> float:
    """T = ½ρ·Sp·Cp·[(KT·δT)² − V²] (N), along the body x axis."""
    kt = p.k_motor_mps * throttle_pos
    return 0.5 * rho * p.prop_area_m2 * p.c_prop * (kt * kt - v_mps * v_mps)


def forces(
    p: AircraftParams, x: NDArray[np.float64] | list[float], de_eff_rad: float, rho: float
) -> Forces:
    """L, D, T and M at state x with the effective elevator deflection (rad)."""
    v, alpha, dT = x[V], x[ALPHA], x[DT]
    qbar_s = 0.5 * rho * v * v * p.wing_area_m2
    return Forces(
        lift_n=qbar_s * lift_coefficient(p, alpha),
        drag_n=qbar_s * drag_coefficient(p, alpha),
        thrust_n=thrust_n(p, v, dT, rho),
        moment_nm=qbar_s * p.chord_m * moment_coefficient(p, alpha, de_eff_rad),
    )


def rhs(
    x: NDArray[np.float64] | list[float],
    u: NDArray[np.float64] | list[float] | tuple[float, float],
    p: AircraftParams,
    d: Disturbance = NO_DISTURBANCE,
    rho: float | None = None,
) -> NDArray[np.float64]:
    """ẋ of the paper's eq. 1-3 at state x and input u = (δe rad, δt).

    ``rho`` (kg/m³) defaults to the paper's constant ``p.rho_kgm3``.
    """
    r = p.rho_kgm3 if rho is None else rho
    v, gam, alpha, q, dT, dT_dot = x[V], x[GAMMA], x[ALPHA], x[Q], x[DT], x[DT_DOT]
    de, dt_cmd = u[0], u[1]
    f = forces(p, x, d.elevator_eff * de, r)
    m = p.mass_kg
    sg, cg = math.sin(gam), math.cos(gam)
    sa, ca = math.sin(alpha), math.cos(alpha)
    v_dot = (f.thrust_n * ca - f.drag_n) / m - p.g_mps2 * sg + d.wind_rate_mps2 * cg + d.d_v
    gam_dot = (
        (f.thrust_n * sa + f.lift_n) / (m * v)
        - p.g_mps2 * cg / v
        - d.wind_rate_mps2 * sg / v
        + d.d_gamma
    )
    wn = p.omega_n_radps
    out = np.empty(N_STATES)
    out[H] = v * sg
    out[V] = v_dot
    out[GAMMA] = gam_dot
    out[ALPHA] = q - gam_dot + d.d_alpha
    out[Q] = f.moment_nm / p.iyy_kgm2 + d.d_q
    out[DT] = dT_dot
    out[DT_DOT] = -2.0 * p.zeta * wn * dT_dot - wn * wn * dT + wn * wn * d.throttle_eff * dt_cmd
    return out


@dataclass(frozen=True, slots=True)
class Trim:
    """Steady straight flight: α (rad), δe (rad), δT = δt (-) at the given V (m/s), γ (rad)."""

    v_mps: float
    gamma_rad: float
    alpha_rad: float
    elevator_rad: float
    throttle: float

    def state(self, h_m: float = 0.0) -> NDArray[np.float64]:
        """The trimmed state vector at altitude h_m."""
        return np.array(
            [h_m, self.v_mps, self.gamma_rad, self.alpha_rad, 0.0, self.throttle, 0.0]
        )


def trim(
    p: AircraftParams, v_mps: float = 25.0, gamma_rad: float = 0.0, rho: float | None = None
) -> Trim:
    """Solve V̇ = γ̇ = q̇ = 0 for (α, δe, δT) with q = δ̇T = 0 and δt = δT."""
    from scipy.optimize import least_squares  # (here: ~1 s to import; only TECS trims)

    def residual(z: NDArray[np.float64]) -> NDArray[np.float64]:
        alpha, de, thr = z
        x = np.array([0.0, v_mps, gamma_rad, alpha, 0.0, thr, 0.0])
        xd = rhs(x, (de, thr), p, rho=rho)
        return np.array([xd[V], xd[GAMMA] * v_mps, xd[Q]])

    sol = least_squares(residual, x0=np.array([0.05, -0.1, 0.5]), xtol=1e-14, ftol=1e-14)
    at = f"V = {v_mps:g} m/s, gamma = {math.degrees(gamma_rad):g} deg"
    if not sol.success or float(np.max(np.abs(sol.fun))) > 1e-9:
        raise ValueError(f"no trim found at {at}: the equations have no solution there "
                         f"(residual {float(np.max(np.abs(sol.fun))):.2g})")
    alpha, de, thr = (float(s) for s in sol.x)
    if not 0.0 <= thr <= 1.0:
        raise ValueError(f"no trim at {at}: it needs throttle {thr:.3f}, outside the throttle's "
                         "[0, 1]")
    if abs(de) > p.elevator_limit_rad:
        raise ValueError(f"no trim at {at}: it needs elevator {math.degrees(de):.1f} deg, beyond "
                         f"the elevator limit of ±{math.degrees(p.elevator_limit_rad):g} deg")
    return Trim(v_mps, gamma_rad, alpha, de, thr)


InputFn = Callable[[float, NDArray[np.float64]], tuple[float, float]]
DisturbanceFn = Callable[[float], Disturbance]
