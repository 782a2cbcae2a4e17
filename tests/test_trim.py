"""``flywing trim``: the paper's model trimmed and linearised (autopilot/model/linear.py),
checked against the nonlinear model integrated from a small offset, the throttle lag's
closed-form poles, JSBSim's own atmosphere, and the trim the missions document."""

from __future__ import annotations

import itertools
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from autopilot.app.cli import main
from autopilot.model.atmosphere import density_kgm3
from autopilot.model.dynamics import N_STATES, rhs, trim
from autopilot.model.linear import Linearisation, linearise
from autopilot.model.params import params_for
from autopilot.world.plant import FlywingPlant, InitialState

P = params_for("book")


def _lin(v: float = 22.0, gamma_deg: float = 0.0, h: float = 120.0) -> Linearisation:
    rho = density_kgm3(h, P.rho_kgm3)
    return linearise(P, trim(P, v, math.radians(gamma_deg), rho=rho), rho, h)


def _discrepancy(eps: float, v: float, gamma_deg: float) -> tuple[float, float]:
    """(|nonlinear − linear| / |linear| over 3 s, |linear|) from trim + eps·(a fixed offset
    of every state and input)."""
    lin = _lin(v, gamma_deg)
    dx0 = eps * np.array([1.0, 0.5, 0.01, 0.01, 0.02, 0.02, 0.1])
    du = eps * np.array([0.005, 0.02])
    sol = solve_ivp(lambda _t, x: rhs(x, lin.u0 + du, P, rho=lin.rho_kgm3), (0.0, 3.0),
                    lin.x0 + dx0, t_eval=np.linspace(0.0, 3.0, 31), rtol=1e-11, atol=1e-13,
                    method="DOP853")
    # the linear model's exact solution: the augmented matrix [[A, f0 + B du], [0, 0]]
    # (f0 = ẋ at the trim: Ḣ = V sin γ of a climb, 0 otherwise)
    f0 = rhs(lin.x0, lin.u0, P, rho=lin.rho_kgm3)
    aug = np.zeros((N_STATES + 1, N_STATES + 1))
    aug[:N_STATES, :N_STATES] = lin.a
    aug[:N_STATES, N_STATES] = f0 + lin.b @ du
    start = np.append(dx0, 1.0)
    linear = np.array([(expm(aug * t) @ start)[:N_STATES] for t in sol.t])
    nonlinear = sol.y.T - lin.x0
    scale = np.max(np.abs(linear), axis=0) + 1e-30
    return float(np.max(np.abs(nonlinear - linear) / scale)), float(np.max(scale))


@pytest.mark.parametrize(("v", "gamma_deg"), [(22.0, 0.0), (30.0, 5.0)])
def test_the_linear_model_is_the_nonlinear_one_to_second_order(v: float, gamma_deg: float
                                                               ) -> None:
    """From trim plus a small offset of every state and input, the linear model's response
    matches the nonlinear model's (integrated separately): the difference is of second
    order, so relative to the response it halves with the offset (a wrong entry of A or B
    would leave a relative error that does not shrink)."""
    errs = [_discrepancy(eps, v, gamma_deg)[0] for eps in (1.0, 0.5, 0.25)]
    assert errs[0] < 0.1, errs
    for big, small in itertools.pairwise(errs):
        assert 1.8 < big / small < 2.2, errs


def test_the_modes_are_every_eigenvalue_and_the_lag_is_its_closed_form() -> None:
    lin = _lin()
    modes = {m.name: m for m in lin.modes()}
    got = sorted((z for m in modes.values() for z in m.eigenvalues),
                 key=lambda z: (round(z.real, 9), round(z.imag, 9)))
    want = sorted((complex(z) for z in np.linalg.eigvals(lin.a)),
                  key=lambda z: (round(z.real, 9), round(z.imag, 9)))
    assert np.allclose(got, want, atol=1e-9)
    lag = modes["throttle lag"]  # δT'' = −2ζω δT' − ω² δT + ω² δt: poles −ζω ± jω√(1−ζ²)
    assert lag.wn_radps == pytest.approx(P.omega_n_radps, rel=1e-9)
    assert lag.zeta == pytest.approx(P.zeta, rel=1e-9)
    assert modes["height"].eigenvalues == (0j,)
    sp, ph = modes["short period"], modes["phugoid"]
    assert sp.wn_radps > 3.0 * ph.wn_radps  # the short period is the fast pair
    assert sp.zeta is not None and 0.0 < sp.zeta < 1.0
    assert ph.period_s is not None and 5.0 < ph.period_s < 30.0


def test_the_trim_is_the_one_the_missions_document_and_leaves_no_acceleration() -> None:
    """missions/README.md: book drag, 25 m/s, the paper's density: α 5.36°, δT 0.334."""
    t = trim(P, 25.0)
    assert math.degrees(t.alpha_rad) == pytest.approx(5.36, abs=0.005)
    assert t.throttle == pytest.approx(0.334, abs=0.0005)
    xd = rhs(t.state(100.0), (t.elevator_rad, t.throttle), P)
    assert np.max(np.abs(xd)) < 1e-8


@pytest.mark.parametrize("h_m", [1.0, 120.0, 1000.0, 3000.0])
def test_the_density_is_jsbsims_at_that_height(h_m: float) -> None:
    plant = FlywingPlant(P)
    m = plant.reset(InitialState(h_m=h_m, gamma_rad=0.0))
    assert density_kgm3(h_m, P.rho_kgm3) == pytest.approx(m.rho_kgm3, rel=2e-4)


@pytest.mark.parametrize(("v", "gamma_deg", "says"), [
    (80.0, 30.0, "it needs throttle 1.097, outside the throttle's [0, 1]"),
    (8.0, 0.0, "it needs elevator -56.3 deg, beyond the elevator limit of ±25 deg"),
])
def test_no_trim_says_which_limit(v: float, gamma_deg: float, says: str,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["trim", "--v", str(v), "--gamma-deg", str(gamma_deg)]) == 2
    assert says in capsys.readouterr().err


@pytest.mark.parametrize("args", [["--v", "nan"], ["--v", "200"], ["--gamma-deg", "45"],
                                  ["--h", "20000"]])
def test_bad_arguments_are_refused(args: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["trim", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flywing trim: ") and "Traceback" not in err


def test_the_command_prints_the_trim_and_writes_its_linearisation(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["trim", "--v", "22", "--h", "120", "--out", str(tmp_path / "lin")]) == 0
    out = capsys.readouterr().out
    t = trim(P, 22.0, rho=density_kgm3(120.0, P.rho_kgm3))
    assert f"alpha     {math.degrees(t.alpha_rad):9.4f} deg" in out
    assert f"throttle  {t.throttle:9.4f}" in out
    for name in ("short period", "phugoid", "throttle lag", "height"):
        assert f"  {name}" in out
    npz = np.load(tmp_path / "lin.npz")
    a, b, c, d = npz["A"], npz["B"], npz["C"], npz["D"]
    assert (a.shape, b.shape, c.shape, d.shape) == ((7, 7), (7, 2), (7, 7), (7, 2))
    assert list(npz["states"])[:2] == ["h_m", "v_mps"]
    assert list(npz["inputs"]) == ["elevator_rad", "throttle_cmd"]
    doc = json.loads((tmp_path / "lin.json").read_text())
    assert np.allclose(doc["A"], a) and np.allclose(doc["B"], b)
    assert doc["trim"]["alpha_rad"] == pytest.approx(t.alpha_rad)
    assert [m["name"] for m in doc["modes"]] == ["short period", "phugoid", "throttle lag",
                                                 "height"]


TRIMMED = """
[mission]
name = "trimmed-start"
duration_s = 5.0
drag = "book"
[initial]
h_m = 120.0
v_mps = 22.0
gamma_deg = 0.0
"""


def test_a_mission_without_alpha_and_throttle_starts_trimmed_and_jsbsim_holds_it(
        tmp_path: Path) -> None:
    """[initial] without alpha_deg and throttle_pos: they come from the trim of the paper's
    model at its airspeed, flight-path angle and height.  JSBSim's 6-DoF model (the plant,
    an implementation of its own) flown open-loop at the trim's commands from that start
    keeps its airspeed and flight path for 2 s: the two models agree on the trim."""
    from autopilot.core.messages import Command
    from autopilot.mission.mission import parse_mission

    m = parse_mission(tomllib.loads(TRIMMED), tmp_path / "t.toml")
    t = trim(P, 22.0, rho=density_kgm3(120.0, P.rho_kgm3))
    assert m.initial["alpha_deg"] == pytest.approx(math.degrees(t.alpha_rad))
    assert m.initial["throttle_pos"] == pytest.approx(t.throttle)
    plant = FlywingPlant(P)
    x = plant.reset(m.world().initial, cmd=Command(t.elevator_rad, t.throttle))
    v0, g0 = x.v_mps, x.gamma_rad
    for _ in range(2000):
        x = plant.step(Command(t.elevator_rad, t.throttle))
    assert abs(x.v_mps - v0) < 0.05 and abs(math.degrees(x.gamma_rad - g0)) < 0.1
    assert abs(x.q_radps) < 0.01


def test_an_explicit_alpha_or_throttle_wins_and_no_trim_is_refused(tmp_path: Path) -> None:
    from autopilot.mission.mission import MissionError, parse_mission

    doc = tomllib.loads(TRIMMED)
    doc["initial"]["throttle_pos"] = 0.5
    m = parse_mission(doc, tmp_path / "t.toml")
    assert m.initial["throttle_pos"] == 0.5  # given: kept; alpha_deg: the trim's
    assert m.initial["alpha_deg"] == pytest.approx(math.degrees(
        trim(P, 22.0, rho=density_kgm3(120.0, P.rho_kgm3)).alpha_rad))
    doc = tomllib.loads(TRIMMED)
    doc["initial"]["v_mps"] = 12.0  # too slow: the trim needs more elevator than there is
    with pytest.raises(MissionError, match=r"initial.*no trim at V = 12 m/s, gamma = 0 deg: "
                                           r"it needs elevator -31.0 deg, beyond the elevator "
                                           r"limit of ±25 deg; give alpha_deg and "
                                           r"throttle_pos to start untrimmed"):
        parse_mission(doc, tmp_path / "t.toml")
    doc["initial"]["v_mps"] = 15.0  # trimmable, but beyond the start's alpha range
    with pytest.raises(MissionError, match=r"the trim at V = 15 m/s needs alpha 2\d\.\d deg, "
                                           r"outside alpha_deg's \[-10, 20\]"):
        parse_mission(doc, tmp_path / "t.toml")
    doc["initial"]["alpha_deg"], doc["initial"]["throttle_pos"] = 2.0, 0.9
    assert parse_mission(doc, tmp_path / "t.toml").initial["alpha_deg"] == 2.0  # untrimmed
