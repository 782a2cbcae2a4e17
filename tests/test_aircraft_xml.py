"""The numbers in aircraft/flywing/*.xml equal AircraftParams, and the model loads anywhere."""

from __future__ import annotations

import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from autopilot.core.messages import Command
from autopilot.model.params import AircraftParams, params_for
from autopilot.world.plant import (
    FlywingPlant,
    InitialState,
    PlantInputError,
    find_root_dir,
)

REPO = Path(__file__).resolve().parent.parent
AC = REPO / "aircraft" / "flywing"
TO_SI = {"M2": 1.0, "M": 1.0, "KG*M2": 1.0, "KG": 1.0}


def _si(el: ET.Element | None) -> float:
    assert el is not None and el.text is not None
    unit = el.get("unit")
    assert unit in TO_SI, f"{el.tag}: unit {unit!r} must be given and SI"
    return float(el.text) * TO_SI[unit]


def _coefficients() -> dict[str, float]:
    """The coefficients the aerodynamics declare as properties (<property value=…>), which a
    mission's [aircraft] table overrides: their declared values are the paper's."""
    aero = ET.parse(AC / "flywing.xml").getroot().find("aerodynamics")
    assert aero is not None
    return {(e.text or "").strip(): float(e.get("value", "nan"))
            for e in aero.findall("property") if (e.text or "").startswith("aero/flywing/")}


def _terms(axis: ET.Element) -> dict[str, float]:
    """{property multiplied: coefficient} and {'const': value} from a sum-of-products axis
    (a coefficient is a literal <value> or a declared coefficient property)."""
    coef = _coefficients()
    out: dict[str, float] = {}
    for s in axis.iter("sum"):
        for child in s:
            if child.tag == "value":
                out["const"] = float(child.text or "nan")
            elif child.tag == "property" and (child.text or "").strip() in coef:
                out["const"] = coef[(child.text or "").strip()]
            elif child.tag == "product":
                vals = [float(v.text or "nan") for v in child.findall("value")]
                props = [p.text.strip() for p in child.findall("property") if p.text]
                vals += [coef[p] for p in props if p in coef]
                props = [p for p in props if p not in coef]
                if len(vals) == 1:
                    out[" ".join(props)] = vals[0]
        break
    return out


@pytest.fixture(scope="module")
def root() -> ET.Element:
    return ET.parse(AC / "flywing.xml").getroot()


def test_mass_geometry_match(root: ET.Element) -> None:
    p = AircraftParams()
    mb, met = root.find("mass_balance"), root.find("metrics")
    assert mb is not None and met is not None
    assert _si(mb.find("emptywt")) == p.mass_kg
    assert _si(mb.find("iyy")) == p.iyy_kgm2
    assert _si(mb.find("ixx")) == p.ixx_kgm2
    assert _si(mb.find("izz")) == p.izz_kgm2
    assert _si(mb.find("ixz")) == p.ixz_kgm2
    assert _si(met.find("wingarea")) == p.wing_area_m2
    assert _si(met.find("chord")) == p.chord_m
    assert _si(met.find("wingspan")) == p.span_m


def test_aero_coefficients_match(root: ET.Element) -> None:
    p = AircraftParams()
    aero = root.find("aerodynamics")
    assert aero is not None
    axes = {a.get("name"): a for a in aero.findall("axis")}
    cl_fn = next(f for f in aero.findall("function") if f.get("name") == "aero/flywing/CL")
    cl = _terms(cl_fn)
    assert cl["const"] == p.cl0 and cl["aero/alpha-rad"] == p.cl_alpha
    drag = axes["DRAG"]
    assert _terms(drag)["const"] == p.cd0
    k_default = next(
        float(e.get("value", "nan")) for e in aero.findall("property")
        if e.text and e.text.strip() == "aero/flywing/induced-drag-k"
    )
    assert k_default == params_for("printed").k_ind
    pitch = _terms(axes["PITCH"])
    assert pitch["const"] == p.cm0
    assert pitch["aero/alpha-rad"] == p.cm_alpha
    assert pitch["fcs/elevator-effective-rad"] == p.cm_de
    roll, yaw, side = _terms(axes["ROLL"]), _terms(axes["YAW"]), _terms(axes["SIDE"])
    assert roll["aero/beta-rad"] == p.cl_beta
    assert roll["aero/bi2vel velocities/p-aero-rad_sec"] == p.cl_p
    assert roll["aero/bi2vel velocities/r-aero-rad_sec"] == p.cl_r
    assert roll["fcs/aileron-pos-rad"] == p.cl_da
    assert roll["fcs/rudder-pos-rad"] == p.cl_dr
    assert yaw["aero/beta-rad"] == p.cn_beta
    assert yaw["aero/bi2vel velocities/p-aero-rad_sec"] == p.cn_p
    assert yaw["aero/bi2vel velocities/r-aero-rad_sec"] == p.cn_r
    assert yaw["fcs/aileron-pos-rad"] == p.cn_da
    assert yaw["fcs/rudder-pos-rad"] == p.cn_dr
    assert side["aero/beta-rad"] == p.cy_beta
    assert side["fcs/rudder-pos-rad"] == p.cy_dr


def _declared(path: Path) -> dict[str, float]:
    sysroot = ET.parse(path).getroot()
    return {
        (e.text or "").strip(): float(e.get("value", "nan")) for e in sysroot.findall("property")
    }


def test_systems_match() -> None:
    p = AircraftParams()
    prop = _declared(AC / "systems" / "flywing-propulsion.xml")
    assert prop["propulsion/flywing/prop-area-m2"] == p.prop_area_m2
    assert prop["propulsion/flywing/c-prop"] == p.c_prop
    assert prop["propulsion/flywing/k-motor-mps"] == p.k_motor_mps
    fcs = _declared(AC / "systems" / "flywing-fcs.xml")
    assert fcs["fcs/flywing/throttle-lag-zeta"] == p.zeta
    assert fcs["fcs/flywing/throttle-lag-wn-rad_sec"] == p.omega_n_radps
    sysroot = ET.parse(AC / "systems" / "flywing-fcs.xml").getroot()
    # each surface's travel, on both of its paths: ideal (a clipped gain) and the servo
    limits = {
        g.get("name"): (float(g.findtext("clipto/min") or "nan"),
                        float(g.findtext("clipto/max") or "nan"))
        for tag in ("pure_gain", "actuator") for g in sysroot.iter(tag)
    }
    for surface, lim in (("elevator", p.elevator_limit_rad), ("aileron", p.aileron_limit_rad),
                         ("rudder", p.rudder_limit_rad)):
        for path in (f"fcs/flywing/{surface}-ideal-rad", f"fcs/flywing/{surface}-servo-rad"):
            assert limits[path] == pytest.approx((-lim, lim), abs=1e-15), path


def test_planet_gravity_is_the_papers() -> None:
    planet = ET.parse(AC / "flywing-planet.xml").getroot()
    gm = float(planet.findtext("GM") or "nan")
    r = float(planet.findtext("equatorial_radius") or "nan") * 1000.0
    assert gm / r**2 == pytest.approx(AircraftParams().g_mps2, rel=1e-9)
    assert float(planet.findtext("rotation_rate") or "nan") == 0.0
    plant = FlywingPlant()
    plant.reset(InitialState(h_m=0.5))
    assert plant.truth().gravity_mps2 == pytest.approx(9.81, rel=1e-6)


def test_density_matches_paper_at_sea_level() -> None:
    plant = FlywingPlant()
    m = plant.reset(InitialState(h_m=0.01))
    assert m.rho_kgm3 == pytest.approx(AircraftParams().rho_kgm3, rel=1e-5)
    m = plant.reset(InitialState(h_m=120.0))
    assert 0.98 * 1.2682 < m.rho_kgm3 < 1.2682


def test_drag_reading_reaches_jsbsim() -> None:
    for reading in ("printed", "book"):
        p = params_for(reading)
        plant = FlywingPlant(p)
        plant.reset(InitialState(h_m=100.0, gamma_rad=0.0))
        assert plant.property("aero/flywing/induced-drag-k") == pytest.approx(p.k_ind)


def test_loads_from_repo_root_and_any_cwd(tmp_path: Path) -> None:
    import jsbsim

    fdm = jsbsim.FGFDMExec(str(REPO), None)
    fdm.set_debug_level(0)
    assert fdm.load_model("flywing")
    assert find_root_dir().joinpath("aircraft", "flywing", "flywing.xml").is_file()
    code = (
        "from autopilot.world.plant import FlywingPlant, InitialState;"
        "p = FlywingPlant(); m = p.reset(InitialState()); print(round(m.h_m, 6))"
    )
    env_path = str(REPO)
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
        env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"}, check=True,
    )
    assert out.stdout.strip().splitlines()[-1] == "15.0"
    assert "JSBSim" not in out.stdout, "JSBSim must be quiet unless asked"


@pytest.mark.parametrize(
    "bad",
    [
        Command(float("nan"), 0.5),
        Command(0.0, float("inf")),
        Command(0.0, 0.5, aileron_rad=float("nan")),
    ],
)
def test_non_finite_commands_refused(bad: Command) -> None:
    plant = FlywingPlant()
    m0 = plant.reset()
    with pytest.raises(PlantInputError):
        plant.step(bad)
    assert plant.measure().t_s == m0.t_s  # nothing advanced


@pytest.mark.parametrize(
    "field,value",
    [("h_m", float("nan")), ("v_mps", 200.0), ("throttle_pos", 1.5), ("gamma_rad", 2.0)],
)
def test_bad_initial_state_refused(field: str, value: float) -> None:
    from dataclasses import replace

    with pytest.raises(PlantInputError, match=field):
        FlywingPlant().reset(replace(InitialState(), **{field: value}))


def test_bad_faults_and_wind_refused() -> None:
    plant = FlywingPlant()
    plant.reset()
    with pytest.raises(PlantInputError, match="elevator_eff"):
        plant.set_faults(elevator_eff=1.2)
    with pytest.raises(PlantInputError, match="headwind"):
        plant.set_wind(math.nan)
    with pytest.raises(PlantInputError, match="severity"):
        plant.set_turbulence(9)
