"""The JSBSim flying wing is the paper's model: JSBSim against the independent ODE.

Figures: ``python tests/test_plant_fidelity.py`` prints the residual table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from autopilot.core.messages import Command
from autopilot.model.dynamics import STATE_NAMES, rhs, trim
from autopilot.model.params import AircraftParams, params_for
from autopilot.world.plant import FlywingPlant, InitialState

DT = 0.001
SKIP = 5  # JSBSim's multistep integrators start from zero history: skip the first frames


@dataclass
class Record:
    x: NDArray[np.float64]  # states at t_k, k = 0..N
    de_pos: NDArray[np.float64]  # elevator position JSBSim applied at t_k
    q_dot: NDArray[np.float64]  # JSBSim's own pitch acceleration at t_k (rad/s²)
    dt_cmd: NDArray[np.float64]  # throttle command over [t_k, t_k+1]
    rho: NDArray[np.float64]


def excite(
    p: AircraftParams, headwind_mps: float = 0.0, seconds: float = 4.0, h_m: float = 100.0
) -> Record:
    """Doublets and sweeps on both inputs, with a weak α/q feedback to stay in the envelope."""
    plant = FlywingPlant(p, dt_s=DT)
    m = plant.reset(InitialState(h_m=h_m, gamma_rad=0.0))
    tr = trim(p, 25.0, rho=m.rho_kgm3)
    ic = InitialState(h_m=h_m, gamma_rad=0.0, alpha_rad=tr.alpha_rad, throttle_pos=tr.throttle)
    m = plant.reset(ic, headwind_mps=headwind_mps, cmd=Command(tr.elevator_rad, tr.throttle))
    n = int(seconds / DT)
    xs, des, dts, rhos = [plant.state_vector(m)], [plant.property("fcs/elevator-pos-rad")], [], []
    qds = [plant.property("accelerations/qdot-rad_sec2")]
    rhos.append(m.rho_kgm3)
    for k in range(n):
        t = k * DT
        doublet = 0.03 if (t % 2.0) < 0.5 else (-0.03 if (t % 2.0) < 1.0 else 0.0)
        de = (
            tr.elevator_rad + doublet + 0.02 * math.sin(1.5 * t + 0.3 * t * t)
            + 0.5 * (m.alpha_rad - tr.alpha_rad) + 0.3 * m.q_radps
        )
        dtc = min(1.0, max(0.0, tr.throttle + 0.2 * math.sin(2.0 * t) + 0.1 * math.sin(5.0 * t)))
        dts.append(dtc)
        m = plant.step(Command(de, dtc))
        xs.append(plant.state_vector(m))
        des.append(plant.property("fcs/elevator-pos-rad"))
        qds.append(plant.property("accelerations/qdot-rad_sec2"))
        rhos.append(m.rho_kgm3)
    return Record(np.array(xs), np.array(des), np.array(qds), np.array(dts), np.array(rhos))


def residuals(rec: Record, p: AircraftParams) -> dict[str, float]:
    """RMS(JSBSim derivative − ODE right-hand side) / RMS(ODE right-hand side), per state.

    JSBSim's derivative is the central difference of its states, except q̇,
    which is JSBSim's own pitch acceleration (the elevator doublets step q̇, and
    a central difference across a step is not a derivative).  The ODE is
    evaluated at the same state with the elevator position JSBSim applied and
    the throttle command averaged over the two intervals the difference spans.
    """
    x = rec.x
    fd = (x[2:] - x[:-2]) / (2 * DT)
    fd[:, 4] = rec.q_dot[1:-1]
    ode = np.array(
        [
            rhs(x[k], (rec.de_pos[k], 0.5 * (rec.dt_cmd[k - 1] + rec.dt_cmd[k])), p, rho=rec.rho[k])
            for k in range(1, len(x) - 1)
        ]
    )
    fd, ode = fd[SKIP:], ode[SKIP:]
    return {
        name: float(np.sqrt(np.mean((fd[:, i] - ode[:, i]) ** 2) / np.mean(ode[:, i] ** 2)))
        for i, name in enumerate(STATE_NAMES)
    }


@pytest.mark.parametrize("reading", ["printed", "book"])
@pytest.mark.parametrize("headwind", [0.0, 3.0])
def test_equation_error_below_one_percent(reading: str, headwind: float) -> None:
    p = params_for(reading)  # type: ignore[arg-type]
    rec = excite(p, headwind_mps=headwind)
    # the excitation must actually move every state
    assert np.ptp(rec.x[:, 1]) > 1.0
    assert np.ptp(rec.x[:, 3]) > 0.01
    assert np.ptp(rec.x[:, 5]) > 0.1
    res = residuals(rec, p)
    for name, r in res.items():
        assert r < 0.01, f"{reading}, headwind {headwind}: {name} residual {100 * r:.3f} % ≥ 1 %"


def test_residual_check_detects_a_wrong_model() -> None:
    """The same check fails when the ODE is wrong by 10 % in one coefficient."""
    p = params_for("printed")
    rec = excite(p, seconds=2.0)
    from dataclasses import replace

    res = residuals(rec, replace(p, cm_alpha=p.cm_alpha * 1.1))
    assert res["q_radps"] > 0.01


OPEN_LOOP_CASES = [
    # (h, V, gamma, alpha, q, dT, dT_dot, de, dt)
    (15.0, 25.0, math.radians(5.0), 0.0, 0.0, 0.4, 0.0, -0.10, 0.4),
    (100.0, 22.0, 0.0, 0.10, 0.05, 0.6, 0.2, -0.12, 0.7),
    (60.0, 30.0, math.radians(-4.0), 0.04, -0.05, 0.5, -0.3, -0.09, 0.3),
    (200.0, 34.0, math.radians(8.0), 0.02, 0.0, 0.9, 0.0, -0.07, 0.8),
]
#: floors for the state-wise scale: an angle of 0 is not a reason to divide by 0
SCALE_FLOOR = (1.0, 1.0, 0.05, 0.05, 0.1, 0.1, 0.5)


@pytest.mark.parametrize("reading", ["printed", "book"])
@pytest.mark.parametrize("case", OPEN_LOOP_CASES)
def test_open_loop_one_second_matches_solve_ivp(reading: str, case: tuple[float, ...]) -> None:
    p = params_for(reading)  # type: ignore[arg-type]
    h, v, gam, alpha, q, dT, dTd, de, dtc = case
    plant = FlywingPlant(p, dt_s=DT)
    m = plant.reset(
        InitialState(h_m=h, v_mps=v, gamma_rad=gam, alpha_rad=alpha, q_radps=q,
                     throttle_pos=dT, throttle_rate_ps=dTd),
        cmd=Command(de, dtc),
    )
    x0 = plant.state_vector(m)
    rho0 = m.rho_kgm3
    xs = [x0]
    for _ in range(1000):
        xs.append(plant.state_vector(plant.step()))
    jsb = np.array(xs)
    t = np.arange(len(xs)) * DT
    # the plant's density falls with altitude (standard atmosphere); fit it linearly around h0
    drho_dh = (plant.measure().rho_kgm3 - rho0) / (jsb[-1, 0] - jsb[0, 0] + 1e-12)
    if abs(jsb[-1, 0] - jsb[0, 0]) < 0.5:
        drho_dh = -1.2e-4
    sol = solve_ivp(
        lambda _t, x: rhs(x, (de, dtc), p, rho=rho0 + drho_dh * (x[0] - x0[0])),
        (0.0, t[-1]), x0, t_eval=t, rtol=1e-10, atol=1e-12, method="DOP853",
    )
    ode = sol.y.T
    for i, name in enumerate(STATE_NAMES):
        ref = ode[:, i] - (ode[0, i] if i == 0 else 0.0)  # altitude: its excursion
        scale = max(float(np.max(np.abs(ref))), SCALE_FLOOR[i])
        err = float(np.max(np.abs(jsb[:, i] - ode[:, i]))) / scale
        assert err < 0.005, f"{reading} {case}: {name} differs by {100 * err:.3f} % of its scale"


@pytest.mark.parametrize("reading", ["printed", "book"])
def test_trim_holds_level_flight(reading: str) -> None:
    p = params_for(reading)  # type: ignore[arg-type]
    plant = FlywingPlant(p, dt_s=DT)
    m = plant.reset(InitialState(h_m=100.0, gamma_rad=0.0))
    tr = trim(p, 25.0, rho=m.rho_kgm3)
    m = plant.reset(
        InitialState(h_m=100.0, v_mps=25.0, gamma_rad=0.0, alpha_rad=tr.alpha_rad,
                     throttle_pos=tr.throttle),
        cmd=Command(tr.elevator_rad, tr.throttle),
    )
    hs, vs = [], []
    for _ in range(3000):
        m = plant.step()
        hs.append(m.h_m)
        vs.append(m.v_mps)
    assert max(abs(h - 100.0) for h in hs) < 0.5
    assert max(abs(v - 25.0) for v in vs) < 0.2


def test_trim_values_of_both_readings() -> None:
    """The printed drag needs far more throttle than the book form (docs/model.md#op-drag)."""
    printed = trim(params_for("printed"), 25.0)
    book = trim(params_for("book"), 25.0)
    assert 0.5 < printed.throttle < 0.6
    assert 0.3 < book.throttle < 0.37
    for tr, reading in ((printed, "printed"), (book, "book")):
        xd = rhs(tr.state(), (tr.elevator_rad, tr.throttle), params_for(reading))  # type: ignore[arg-type]
        assert np.max(np.abs(xd)) < 1e-9


def test_elevator_fault_scales_pitching_moment() -> None:
    p = params_for("printed")
    plant = FlywingPlant(p, dt_s=DT)
    moments = {}
    for eff in (1.0, 0.8):
        for de in (0.0, 0.1):
            plant.reset(InitialState(h_m=100.0, gamma_rad=0.0, alpha_rad=0.05),
                        cmd=Command(de, 0.5))
            plant.set_faults(elevator_eff=eff)
            plant.step()  # the FCS applies effectiveness inside the frame
            moments[(eff, de)] = plant.property("aero/moment/pitch-lbsft")
    healthy = moments[(1.0, 0.1)] - moments[(1.0, 0.0)]
    faulty = moments[(0.8, 0.1)] - moments[(0.8, 0.0)]
    assert faulty / healthy == pytest.approx(0.8, rel=1e-3)


def test_throttle_fault_scales_lag_input() -> None:
    p = params_for("printed")
    plant = FlywingPlant(p, dt_s=DT)
    finals = {}
    for eff in (1.0, 0.8):
        plant.reset(InitialState(h_m=100.0, gamma_rad=0.0, throttle_pos=0.0),
                    cmd=Command(-0.1, 0.5))
        plant.set_faults(throttle_eff=eff)
        for _ in range(1500):
            m = plant.step()
        finals[eff] = m.throttle_pos
    assert finals[1.0] == pytest.approx(0.5, abs=1e-3)
    assert finals[0.8] == pytest.approx(0.4, abs=1e-3)


def test_headwind_raises_airspeed_over_ground_speed() -> None:
    p = params_for("printed")
    plant = FlywingPlant(p, dt_s=DT)
    m = plant.reset(InitialState(h_m=100.0, gamma_rad=0.0, heading_rad=math.radians(30.0)),
                    headwind_mps=3.0)
    ground = math.hypot(m.vn_mps, m.ve_mps)
    air_horizontal = m.v_mps * math.cos(m.gamma_rad)
    assert air_horizontal - ground == pytest.approx(3.0, abs=1e-6)
    assert plant.truth().wind_along_mps == pytest.approx(3.0, abs=1e-6)


def _run_twice() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    out = []
    for _ in range(2):
        out.append(excite(params_for("printed"), headwind_mps=1.0, seconds=1.0).x)
    return out[0], out[1]


def test_determinism_bit_identical() -> None:
    a, b = _run_twice()
    assert a.tobytes() == b.tobytes()


def main() -> None:
    """Print the residual table (closing-note figures)."""
    for reading in ("printed", "book"):
        for wind in (0.0, 3.0):
            p = params_for(reading)
            res = residuals(excite(p, headwind_mps=wind), p)
            cells = ", ".join(f"{k} {100 * v:.3f}%" for k, v in res.items())
            print(f"{reading:7s} headwind {wind:3.1f} m/s: {cells}")
        tr = trim(params_for(reading), 25.0)
        print(
            f"trim {reading}: alpha {math.degrees(tr.alpha_rad):.3f} deg, "
            f"de {math.degrees(tr.elevator_rad):.3f} deg, dT {tr.throttle:.4f}"
        )


if __name__ == "__main__":
    main()


@pytest.mark.parametrize(
    ("headwind", "ned", "heading_deg"),
    [(3.0, (0.0, 0.0, 0.0), 0.0), (0.0, (2.0, 1.0, 0.0), 0.0), (3.0, (0.0, 0.0, 0.0), 90.0),
     (0.0, (0.0, 0.0, 1.0), 0.0), (2.0, (1.0, -3.0, 0.5), 200.0)],
)
def test_reset_in_wind_starts_at_the_air_relative_state(
    headwind: float, ned: tuple[float, float, float], heading_deg: float
) -> None:
    """Airspeed, γ, α and β are the initial state's in any steady wind, on a reused plant too."""
    plant = FlywingPlant(params_for("printed"), dt_s=DT)
    ic = InitialState(heading_rad=math.radians(heading_deg), alpha_rad=0.05)
    calm_plant = FlywingPlant(params_for("printed"), dt_s=DT)
    calm_plant.reset(ic)
    calm = calm_plant.step(n_steps=50)
    for _ in range(2):  # the second reset reuses the plant after a short flight
        m = plant.reset(ic, headwind_mps=headwind, wind_ned_mps=ned)
        assert m.t_s == 0.0
        assert m.v_mps == pytest.approx(ic.v_mps, abs=1e-9)
        assert m.gamma_rad == pytest.approx(ic.gamma_rad, abs=1e-9)
        assert m.alpha_rad == pytest.approx(ic.alpha_rad, abs=1e-9)
        assert m.beta_rad == pytest.approx(0.0, abs=1e-9)
        tr = plant.truth()
        assert (tr.wind_n_mps, tr.wind_e_mps, tr.wind_d_mps) == pytest.approx(
            (ned[0] - headwind * math.cos(ic.heading_rad),
             ned[1] - headwind * math.sin(ic.heading_rad), ned[2]), abs=1e-9)
        for _ in range(50):
            m = plant.step()
        # In a steady horizontal wind the air-relative motion is the calm-air one
        # (docs/model.md#op-wind-faults).  A vertical wind is not handed to JSBSim's IC,
        # which primes its integrators without it: a ~2 mm/s offset per 1 m/s of downdraft remains.
        tol = 1e-6 if ned[2] == 0.0 else 3e-3 * abs(ned[2])
        assert (m.v_mps, m.gamma_rad, m.alpha_rad) == pytest.approx(
            (calm.v_mps, calm.gamma_rad, calm.alpha_rad), abs=tol)


def _fresh_truth(plant: FlywingPlant) -> tuple[float, ...]:
    """Wind, faults and gravity read from JSBSim's properties now, by name (SI)."""
    f = 0.3048
    wn, we, wd = (plant.property(f"atmosphere/total-wind-{a}-fps") * f
                  for a in ("north", "east", "down"))
    psi = plant.property("attitude/psi-rad")
    return (wn, we, wd, -(wn * math.cos(psi) + we * math.sin(psi)),
            plant.property("fcs/elevator-effectiveness"),
            plant.property("fcs/throttle-effectiveness"),
            plant.property("accelerations/gravity-ft_sec2") * f)


def test_truth_and_specific_force_equal_fresh_property_reads() -> None:
    """truth() and specific_force() reuse what measure() read while no frame has run since:
    in gusty wind, with faults written between frames, they give exactly the floats a
    fresh read of every property gives — after step(), after set_faults() without a
    frame, and after advance() (no measure())."""
    plant = FlywingPlant(params_for("printed"), dt_s=DT)
    plant.reset(InitialState(h_m=100.0, gamma_rad=0.0, alpha_rad=0.08, throttle_pos=0.54))
    plant.set_turbulence(4, 8.0, seed=3)
    seen_gust = False
    for k in range(400):
        plant.set_wind(3.0 * math.sin(0.01 * k), None, (0.5, -1.0, 0.2 * math.cos(0.02 * k)))
        if k == 150:
            plant.set_faults(elevator_eff=0.8, throttle_eff=0.6)
        if k % 3 == 0:
            plant.advance(1)
        else:
            plant.step(Command(-0.1, 0.55))
        tr = plant.truth()
        got = (tr.wind_n_mps, tr.wind_e_mps, tr.wind_d_mps, tr.wind_along_mps, tr.elevator_eff,
               tr.throttle_eff, tr.gravity_mps2)
        assert got == _fresh_truth(plant), k
        fresh_sf = tuple(plant.property(f"accelerations/a-pilot-{a}-ft_sec2") * 0.3048
                         for a in "xyz")
        assert plant.specific_force() == fresh_sf, k
        seen_gust = seen_gust or tr.wind_d_mps != 0.2 * math.cos(0.02 * k)
        if k == 200:  # a fault written after the frame is seen at once
            plant.set_faults(elevator_eff=0.5, throttle_eff=0.9)
            assert (plant.truth().elevator_eff, plant.truth().throttle_eff) == (0.5, 0.9)
    assert seen_gust  # the turbulence moved the total wind: the comparison was not trivial
