"""The wing on the ground (aircraft/flywing/flywing.xml's belly skids): it slides to a stop
in the distance that an independent integration of Coulomb friction, lift, drag and the
paper's (windmilling) thrust gives, and then rests, level and still."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from scipy.integrate import solve_ivp

from autopilot.core.messages import Command
from autopilot.model.params import params_for
from autopilot.world.plant import FlywingPlant, InitialState

REPO = Path(__file__).resolve().parent.parent
XML = REPO / "aircraft" / "flywing" / "flywing.xml"


def _skids() -> list[dict[str, float]]:
    root = ET.parse(XML).getroot()
    out = []
    for c in root.iter("contact"):
        loc = c.find("location")
        assert loc is not None
        out.append({"x": float(loc.findtext("x", "nan")), "y": float(loc.findtext("y", "nan")),
                    "z": float(loc.findtext("z", "nan")),
                    "mu": float(c.findtext("dynamic_friction", "nan"))})
    return out


def _slide(v0_mps: float, seconds: float) -> tuple[list[tuple[float, float, float, float]],
                                                    float]:
    """The wing set on its skids at ``v0_mps`` along the ground, throttle 0, elevator 0:
    (t, ground speed, pitch, roll) every 10 ms, and the distance slid (m)."""
    p = params_for("book")
    plant = FlywingPlant(p, dt_s=0.001)
    plant.reset(InitialState(h_m=0.10, v_mps=v0_mps, gamma_rad=0.0, alpha_rad=0.0,
                             throttle_pos=0.0), cmd=Command(0.0, 0.0))
    out, dist = [], 0.0
    for k in range(round(seconds / 0.001)):
        m = plant.step(Command(0.0, 0.0))
        dist += m.vn_mps * 0.001
        if k % 10 == 0:
            out.append((m.t_s, math.hypot(m.vn_mps, m.ve_mps), m.theta_rad, m.phi_rad))
    return out, dist


def test_the_skids_are_a_tripod_about_the_cg() -> None:
    skids = _skids()
    assert len(skids) == 3
    assert min(s["x"] for s in skids) < 0.0 < max(s["x"] for s in skids)  # CG between
    assert min(s["y"] for s in skids) < 0.0 < max(s["y"] for s in skids)
    assert all(s["z"] < 0.0 for s in skids)  # below it


def test_a_slide_stops_where_friction_lift_drag_and_thrust_say() -> None:
    """Integrated independently: m·dV/dt = −μ(m·g − L) − D + T, with the paper's lift and
    drag at the wing's attitude on its skids and its thrust law at δT = 0 (the propeller
    windmills: T = −½ρ·Sp·Cp·V²), the same μ as the skids' dynamic friction."""
    p = params_for("book")
    mu = _skids()[0]["mu"]
    track, dist = _slide(15.0, 8.0)
    theta = track[-1][2]  # the attitude it slides and rests at
    rho = p.rho_kgm3
    cl = p.cl0 + p.cl_alpha * theta
    cd = p.cd0 + cl * cl / p.k_ind

    def f(_t: float, y: list[float]) -> list[float]:
        v = max(y[0], 0.0)
        q = 0.5 * rho * v * v * p.wing_area_m2
        thrust = -0.5 * rho * p.prop_area_m2 * p.c_prop * v * v
        normal = max(p.mass_kg * p.g_mps2 - q * cl, 0.0)
        return [(-mu * normal - q * cd + thrust) / p.mass_kg, v]

    def stopped(_t: float, y: list[float]) -> float:
        return y[0] - 1e-4

    stopped.terminal = True  # type: ignore[attr-defined]
    sol = solve_ivp(f, (0.0, 20.0), [15.0, 0.0], events=stopped, rtol=1e-9, max_step=0.01)
    t_stop = next(t for t, v, _, _ in track if v < 0.01)
    assert dist == pytest.approx(sol.y[1, -1], rel=0.05)
    assert t_stop == pytest.approx(sol.t[-1], abs=0.15)


def test_the_wing_rests_level_and_still_once_stopped() -> None:
    track, _ = _slide(8.0, 12.0)
    rest = [r for r in track if r[0] > 6.0]
    assert max(v for _, v, _, _ in rest) < 1e-3
    assert max(abs(th) for _, _, th, _ in rest) < math.radians(2.0)
    assert max(abs(ph) for _, _, _, ph in rest) < math.radians(0.5)
    thetas = [th for _, _, th, _ in rest]
    assert max(thetas) - min(thetas) < math.radians(0.05)  # not rocking
