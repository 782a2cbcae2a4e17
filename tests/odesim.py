"""A small closed-loop simulator for tests: the reference ODE of :mod:`autopilot.model.dynamics`
flown by a :class:`~autopilot.controllers.paper.scheme.Scheme`, without JSBSim.

One tick at ``t_k = k·dt``: the full state is handed to the scheme as a
:class:`~autopilot.core.messages.Measurement`, the reference is sampled at ``t_k``, and the
command it returns is held over ``[t_k, t_k + dt]`` (zero-order hold, as in the JSBSim
plant) while the state is advanced by one classical RK4 step of ``model.rhs``.

Disturbances of the paper's scenario (docs/model.md#op-wind-faults, #scenario), each a
field of :class:`OdeScenario`:

* Along-path headwind ``w(t) = A sin(ω t)``.  The plant state V is airspeed (as V is in the
  paper), so the wind does not appear as an airspeed offset: it enters only through the
  air-mass acceleration, ``Disturbance.wind_rate_mps2 = ẇ = A ω cos(ω t)`` (``+ẇ cos γ`` in
  V̇, ``−ẇ sin γ / V`` in γ̇; see :mod:`autopilot.model.dynamics`).  It is evaluated at
  the RK4 stage times.
* Throttle fault: from ``throttle_fault_s`` the command into the engine lag is scaled by
  ``throttle_eff`` (``Disturbance.throttle_eff``, like ``fcs/throttle-effectiveness``).
* Elevator fault: from ``elevator_fault_s`` the deflection's moment is scaled by
  ``elevator_eff``.

Faults switch at tick boundaries (the tick whose start time is ≥ the fault time).

Actuator travel like the plant (``aircraft/flywing/systems/flywing-fcs.xml``): δe clipped to
±``params.elevator_limit_rad``, δt clipped to [0, 1] before the effectiveness, and the throttle
position δT held in [0, 1] after every step with its outward rate zeroed (a hard stop).
Air density is constant (``OdeScenario.rho_kgm3``, the paper's 1.2682 kg/m³) and is also what
the measurement reports.

A run ends early, with its time and cause, when the state leaves the envelope
(V outside [``v_min_mps``, ``v_max_mps``], |γ| > ``gamma_max_rad``) or is not finite.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from autopilot.controllers.paper.scheme import Scheme, TickDiagnostics
from autopilot.core.messages import Command, LongitudinalReference, Measurement
from autopilot.guidance.shaping import LongitudinalShaper, ShaperParams
from autopilot.model.dynamics import Disturbance, rhs
from autopilot.model.params import AircraftParams

#: The paper's initial state (docs/model.md#scenario): [H, V, γ, α, q, δT, δ̇T].
PAPER_X0: tuple[float, ...] = (15.0, 25.0, math.radians(5.0), 0.0, 0.0, 0.4, 0.0)

ReferenceFn = Callable[[float], LongitudinalReference]
"""Called once per tick with the tick's time t_k (s), non-decreasing from 0."""

MeasurementHook = Callable[[int, Measurement], Measurement]
"""Given the tick index and the true measurement, returns what the scheme is shown."""


@dataclass(frozen=True, slots=True)
class OdeScenario:
    """Duration, step, disturbances, faults and envelope of one closed-loop ODE run (SI).

    duration_s: simulated time (s), > 0.  dt_s: control tick = RK4 step (s), in (0, 0.05].
    wind_amp_mps, wind_omega_radps: headwind w(t) = A sin(ω t) (m/s, rad/s).
    throttle_fault_s, throttle_eff: time (s) from which δt into the lag is scaled by eff.
    elevator_fault_s, elevator_eff: time (s) from which δe's moment is scaled by eff.
    rho_kgm3: constant air density (kg/m³).
    x0: initial state [H m, V m/s, γ rad, α rad, q rad/s, δT, δ̇T 1/s].
    v_min_mps, v_max_mps, gamma_max_rad: envelope; leaving it ends the run.
    actuator_limits: travel limits and the δT hard stop as in the plant (False: none, as in
    the docs/model.md#op-actuators reading).
    """

    duration_s: float = 65.0
    dt_s: float = 0.001
    wind_amp_mps: float = 3.0
    wind_omega_radps: float = 1.0
    throttle_fault_s: float = 15.0
    throttle_eff: float = 0.8
    elevator_fault_s: float = 35.0
    elevator_eff: float = 0.8
    rho_kgm3: float = 1.2682
    x0: tuple[float, ...] = PAPER_X0
    v_min_mps: float = 8.0
    v_max_mps: float = 60.0
    gamma_max_rad: float = math.radians(60.0)
    actuator_limits: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration_s) and self.duration_s > 0.0):
            raise ValueError(f"duration_s must be finite and > 0 s, got {self.duration_s!r}")
        if not (math.isfinite(self.dt_s) and 0.0 < self.dt_s <= 0.05):
            raise ValueError(f"dt_s must be in (0, 0.05] s, got {self.dt_s!r}")
        for name in ("throttle_eff", "elevator_eff"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v!r}")
        if not (math.isfinite(self.rho_kgm3) and self.rho_kgm3 > 0.0):
            raise ValueError(f"rho_kgm3 must be finite and > 0, got {self.rho_kgm3!r}")
        if len(self.x0) != 7 or not all(math.isfinite(v) for v in self.x0):
            raise ValueError(f"x0 must hold 7 finite values, got {self.x0!r}")
        if not 0.0 <= self.x0[5] <= 1.0:
            raise ValueError(f"x0 throttle position must be in [0, 1], got {self.x0[5]!r}")


PAPER_SCENARIO = OdeScenario()


@dataclass
class OdeRun:
    """What one run produced; arrays have one entry per tick flown (at t_k, before the step).

    t_s, e_h_m (H − H_d), e_v_mps (V − V_d), h_m, v_mps, throttle_pos (δT),
    elevator_rad / throttle_cmd (the scheme's command δe, δt), saturated / guard /
    bad_measurement (diagnostic flags).  diverged, divergence_time_s and
    divergence_cause describe an early end (time of the first state outside the envelope).
    diagnostics holds every tick's TickDiagnostics when asked for (``keep_diagnostics``).
    """

    t_s: NDArray[np.float64]
    e_h_m: NDArray[np.float64]
    e_v_mps: NDArray[np.float64]
    h_m: NDArray[np.float64]
    v_mps: NDArray[np.float64]
    throttle_pos: NDArray[np.float64]
    elevator_rad: NDArray[np.float64]
    throttle_cmd: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    guard: NDArray[np.bool_]
    bad_measurement: NDArray[np.bool_]
    diverged: bool
    divergence_time_s: float | None
    divergence_cause: str | None
    dt_s: float
    diagnostics: list[TickDiagnostics] = field(default_factory=list)

    def window(self, t0_s: float, t1_s: float) -> NDArray[np.bool_]:
        """Mask of the ticks with t0_s ≤ t < t1_s."""
        return (self.t_s >= t0_s - 1e-9) & (self.t_s < t1_s - 1e-9)

    def max_abs(self, name: str, t0_s: float, t1_s: float) -> float:
        """max |column| over [t0_s, t1_s) (NaN if the window is empty)."""
        col = getattr(self, name)[self.window(t0_s, t1_s)]
        return float(np.max(np.abs(col))) if col.size else math.nan

    def rms(self, name: str, t0_s: float, t1_s: float) -> float:
        """RMS of a column over [t0_s, t1_s) (NaN if the window is empty)."""
        col = getattr(self, name)[self.window(t0_s, t1_s)]
        return float(np.sqrt(np.mean(col * col))) if col.size else math.nan


def envelope_violation(x: list[float], sc: OdeScenario) -> str | None:
    """None inside the envelope, else the cause in words."""
    if not all(math.isfinite(v) for v in x):
        return "non-finite state"
    v, gam = x[1], x[2]
    if not sc.v_min_mps <= v <= sc.v_max_mps:
        return f"airspeed {v:.2f} m/s outside [{sc.v_min_mps:g}, {sc.v_max_mps:g}]"
    if abs(gam) > sc.gamma_max_rad:
        return (
            f"flight-path angle {math.degrees(gam):.1f} deg beyond "
            f"±{math.degrees(sc.gamma_max_rad):.0f}"
        )
    return None


def measurement_of(t_s: float, x: list[float], rho_kgm3: float,
                   xdot: list[float] | None = None) -> Measurement:
    """The full state as a Measurement (θ = γ + α, wings level); with the state's derivative
    ``xdot``, also the climb rate, Ḧ and V̇ that sensors give (the derivatives at t)."""
    h_ddot = v_dot = math.nan
    if xdot is not None:
        v, gam = x[1], x[2]
        v_dot = xdot[1]
        h_ddot = v_dot * math.sin(gam) + v * math.cos(gam) * xdot[2]
    return Measurement(
        vd_mps=-x[1] * math.sin(x[2]),
        h_ddot_mps2=h_ddot,
        v_dot_mps2=v_dot,
        t_s=t_s,
        h_m=x[0],
        v_mps=x[1],
        gamma_rad=x[2],
        alpha_rad=x[3],
        q_radps=x[4],
        throttle_pos=x[5],
        throttle_rate_ps=x[6],
        theta_rad=x[2] + x[3],
        rho_kgm3=rho_kgm3,
    )


def rk4_step(
    x: list[float],
    u: tuple[float, float],
    t_s: float,
    dt_s: float,
    p: AircraftParams,
    sc: OdeScenario,
    elevator_eff: float,
    throttle_eff: float,
) -> list[float]:
    """One RK4 step of ``model.rhs`` over [t_s, t_s + dt_s] with u held, then the δT hard stop
    (if ``sc.actuator_limits``)."""
    aw = sc.wind_amp_mps * sc.wind_omega_radps
    w = sc.wind_omega_radps
    rho = sc.rho_kgm3

    def f(tt: float, xx: list[float]) -> list[float]:
        d = Disturbance(
            wind_rate_mps2=aw * math.cos(w * tt),
            elevator_eff=elevator_eff,
            throttle_eff=throttle_eff,
        )
        out: list[float] = rhs(xx, u, p, d, rho).tolist()
        return out

    h2 = 0.5 * dt_s
    k1 = f(t_s, x)
    k2 = f(t_s + h2, [a + h2 * b for a, b in zip(x, k1, strict=True)])
    k3 = f(t_s + h2, [a + h2 * b for a, b in zip(x, k2, strict=True)])
    k4 = f(t_s + dt_s, [a + dt_s * b for a, b in zip(x, k3, strict=True)])
    s = dt_s / 6.0
    xn = [
        a + s * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)
    ]
    if not sc.actuator_limits:
        return xn
    if xn[5] <= 0.0:
        xn[5] = 0.0
        xn[6] = max(xn[6], 0.0)
    elif xn[5] >= 1.0:
        xn[5] = 1.0
        xn[6] = min(xn[6], 0.0)
    return xn


def simulate(
    scheme: Scheme,
    reference: ReferenceFn,
    scenario: OdeScenario = PAPER_SCENARIO,
    *,
    measurement_hook: MeasurementHook | None = None,
    keep_diagnostics: bool = False,
) -> OdeRun:
    """Fly ``scheme`` on the reference ODE for ``scenario.duration_s``; see the module docstring.

    The scheme's ``dt_s`` must equal ``scenario.dt_s`` (the tick is the RK4 step).
    """
    sc = scenario
    if abs(scheme.dt_s - sc.dt_s) > 1e-15:
        raise ValueError(f"scheme dt_s {scheme.dt_s} differs from the scenario's {sc.dt_s}")
    p = scheme.params
    dt = sc.dt_s
    n_ticks = round(sc.duration_s / dt)
    e_lim = p.elevator_limit_rad
    x = [float(v) for v in sc.x0]
    cols: dict[str, list[float]] = {
        k: [] for k in ("t", "eh", "ev", "h", "v", "dT", "de", "dt", "sat", "guard", "bad")
    }
    diags: list[TickDiagnostics] = []
    cause: str | None = None
    t_div: float | None = None
    half = 0.5 * dt
    for k in range(n_ticks):
        t = k * dt
        cause = envelope_violation(x, sc)
        if cause is not None:
            t_div = t
            break
        eff_e = sc.elevator_eff if t >= sc.elevator_fault_s - half else 1.0
        eff_t = sc.throttle_eff if t >= sc.throttle_fault_s - half else 1.0
        d_now = Disturbance(
            wind_rate_mps2=sc.wind_amp_mps * sc.wind_omega_radps
            * math.cos(sc.wind_omega_radps * t),
            elevator_eff=eff_e, throttle_eff=eff_t)
        # V̇ and γ̇ do not depend on the command (δt acts on δ̈T, δe on q̇): any u will do
        xdot = rhs(x, (0.0, 0.0), p, d_now, sc.rho_kgm3).tolist()
        m = measurement_of(t, x, sc.rho_kgm3, xdot)
        if measurement_hook is not None:
            m = measurement_hook(k, m)
        ref = reference(t)
        cmd, diag = scheme.update(m, ref)
        _record(cols, t, x, ref, cmd, diag)
        if keep_diagnostics:
            diags.append(diag)
        de, dth = cmd.elevator_rad, cmd.throttle
        if sc.actuator_limits:
            de = min(max(de, -e_lim), e_lim)
            dth = min(max(dth, 0.0), 1.0)
        x = rk4_step(x, (de, dth), t, dt, p, sc, eff_e, eff_t)
    else:
        cause = envelope_violation(x, sc)
        if cause is not None:
            t_div = n_ticks * dt
    arr = {k: np.asarray(v, dtype=float) for k, v in cols.items()}
    return OdeRun(
        t_s=arr["t"],
        e_h_m=arr["eh"],
        e_v_mps=arr["ev"],
        h_m=arr["h"],
        v_mps=arr["v"],
        throttle_pos=arr["dT"],
        elevator_rad=arr["de"],
        throttle_cmd=arr["dt"],
        saturated=arr["sat"] > 0.5,
        guard=arr["guard"] > 0.5,
        bad_measurement=arr["bad"] > 0.5,
        diverged=cause is not None,
        divergence_time_s=t_div,
        divergence_cause=cause,
        dt_s=dt,
        diagnostics=diags,
    )


def _record(
    cols: dict[str, list[float]],
    t: float,
    x: list[float],
    ref: LongitudinalReference,
    cmd: Command,
    diag: TickDiagnostics,
) -> None:
    cols["t"].append(t)
    cols["eh"].append(x[0] - ref.h_m)
    cols["ev"].append(x[1] - ref.v_mps)
    cols["h"].append(x[0])
    cols["v"].append(x[1])
    cols["dT"].append(x[5])
    cols["de"].append(cmd.elevator_rad)
    cols["dt"].append(cmd.throttle)
    cols["sat"].append(1.0 if diag.saturated else 0.0)
    cols["guard"].append(1.0 if diag.guard_active else 0.0)
    cols["bad"].append(1.0 if diag.bad_measurement else 0.0)


def step_reference(
    h0_m: float,
    v0_mps: float,
    h1_m: float,
    v1_mps: float,
    t_step_s: float,
    dt_s: float,
    params: ShaperParams | None = None,
) -> ReferenceFn:
    """A ground-station step: targets (h0, v0) until t_step_s, then (h1, v1), through the shaper.

    The returned function must be called once per tick at t = k·dt_s.
    """
    shaper = LongitudinalShaper(params or ShaperParams(), h0_m, v0_mps)

    def ref(t_s: float) -> LongitudinalReference:
        if t_s <= 0.0:
            return shaper.output()
        if t_s >= t_step_s - 0.5 * dt_s:
            return shaper.update(h1_m, v1_mps, dt_s)
        return shaper.update(h0_m, v0_mps, dt_s)

    return ref
