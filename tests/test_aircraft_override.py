"""A mission's [aircraft] table changes the plant (and only the plant): JSBSim flying the
changed parameters is the paper's ODE with those parameters, not with the nominal ones."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from test_plant_fidelity import excite, residuals

from autopilot.flight.loop import Flight
from autopilot.mission.mission import MissionError, parse_mission
from autopilot.model.params import AircraftParams, params_for
from autopilot.world.plant import FlywingPlant, InitialState

#: Every parameter the [aircraft] table takes, changed by 6 … 15 % (signs mixed).
CHANGED = {"mass_kg": 13.5 * 1.12, "iyy_kgm2": 1.135 * 0.88, "cl_alpha": 3.45 * 1.1,
           "cd0": 0.0437 * 1.15, "k_ind": 0.43 * 0.9, "cm0": -0.02338 * 1.15,
           "cm_alpha": -0.38 * 0.9, "cm_de": -0.5 * 1.1, "k_motor_mps": 80.0 * 0.94,
           "zeta": 0.7 * 1.15, "omega_n_radps": 20.0 * 0.85}


def test_changed_plant_is_the_ode_of_the_changed_parameters() -> None:
    p0 = params_for("printed")
    p1 = replace(p0, **CHANGED)
    rec = excite(p1, seconds=2.0)
    own = residuals(rec, p1)
    nominal = residuals(rec, p0)
    for name, r in own.items():  # the same 1 % bound as test_plant_fidelity's nominal plant
        assert r < 0.01, f"{name}: residual {100 * r:.3f} % against its own parameters"
    # against the nominal ODE the changed plant is plainly another aircraft
    assert max(nominal.values()) > 0.05, nominal


@pytest.mark.parametrize("name", sorted(CHANGED))
def test_each_override_reaches_jsbsim(name: str) -> None:
    """Each parameter alone moves the residual against the nominal ODE (none is ignored)."""
    p0 = params_for("printed")
    p1 = replace(p0, **{name: CHANGED[name]})
    rec = excite(p1, seconds=1.0)
    own, nominal = residuals(rec, p1), residuals(rec, p0)
    assert max(own.values()) < 0.01
    # the state it moves most: outside the fidelity bound of 1 %, and ≥ 10× its own residual
    # (measured: cd0 moves V̇ by 1.4 % of its RMS, 25× its own; the others 57 … 5500×)
    worst = max(nominal, key=lambda k: nominal[k] / own[k])
    assert nominal[worst] > 0.01 and nominal[worst] > 10 * own[worst], (name, worst)


def test_mass_and_inertia_copy_is_the_file_but_two_numbers() -> None:
    plant = FlywingPlant(replace(AircraftParams(), mass_kg=15.0, iyy_kgm2=1.3))
    plant.reset(InitialState(h_m=100.0))
    nominal = FlywingPlant()
    nominal.reset(InitialState(h_m=100.0))
    # (ratios: JSBSim's own unit factors differ from the exact ones in the 5th digit)
    assert plant.property("inertia/mass-slugs") / nominal.property("inertia/mass-slugs") \
        == pytest.approx(15.0 / 13.5, rel=1e-9)
    assert plant.property("inertia/iyy-slugs_ft2") / nominal.property("inertia/iyy-slugs_ft2") \
        == pytest.approx(1.3 / 1.135, rel=1e-9)
    assert nominal.property("inertia/ixx-slugs_ft2") == plant.property("inertia/ixx-slugs_ft2")


def _mission(aircraft: dict[str, object]) -> dict[str, object]:
    return {"mission": {"duration_s": 1.0, "controllers": ["ccntsm-hsmo"]},
            "aircraft": aircraft}


def test_flight_gives_the_table_to_the_plant_not_the_controller() -> None:
    m = parse_mission(_mission({"mass_kg": 14.0, "cm_alpha": -0.4}), Path("m.toml"))
    fl = Flight(m, "ccntsm-hsmo")
    assert fl.plant.params.mass_kg == 14.0 and fl.plant.params.cm_alpha == -0.4
    assert fl.params.mass_kg == 13.5 and fl.params.cm_alpha == -0.38  # the nominal model
    plain = Flight(parse_mission(_mission({}), Path("m.toml")), "ccntsm-hsmo")
    assert plain.plant.params == plain.params


@pytest.mark.parametrize(("table", "needle"), [
    ({"mass": 14.0}, "unknown key"),
    ({"mass_kg": 0.5}, "aircraft.mass_kg"),
    ({"cm_alpha": 0.1}, "aircraft.cm_alpha"),
    ({"zeta": "high"}, "must be a number"),
    ({"k_motor_mps": float("nan")}, "aircraft.k_motor_mps"),
])
def test_bad_aircraft_tables_refused(table: dict[str, object], needle: str) -> None:
    with pytest.raises(MissionError, match=needle):
        parse_mission(_mission(table), Path("m.toml"))
