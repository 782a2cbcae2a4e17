"""The propeller disc area S_p: the paper's printed 0.20 m² by default, the Aerosonde 0.2027 m²
selectable (docs/model.md#op-prop-area), and the plant flies the one it is given."""

from __future__ import annotations

from pathlib import Path

import pytest

from autopilot.flight.loop import Flight
from autopilot.mission.mission import MissionError, parse_mission
from autopilot.model.dynamics import thrust_n
from autopilot.model.params import (
    PROP_AREA_AEROSONDE_M2,
    PROP_AREA_PRINTED_M2,
    AircraftParams,
    params_for,
)
from autopilot.world.plant import FlywingPlant, InitialState

DOC = {"mission": {"name": "sp", "duration_s": 0.01}}


def test_the_printed_value_is_the_default_and_the_aerosonde_one_selectable() -> None:
    assert AircraftParams().prop_area_m2 == PROP_AREA_PRINTED_M2 == 0.20
    assert params_for("printed").prop_area_m2 == 0.20
    assert params_for("book", "aerosonde").prop_area_m2 == PROP_AREA_AEROSONDE_M2 == 0.2027
    with pytest.raises(ValueError, match="prop_area must be 'printed' or 'aerosonde'"):
        params_for("printed", "big")  # type: ignore[arg-type]


@pytest.mark.parametrize("choice", ["printed", "aerosonde"])
def test_the_plant_flies_the_disc_area_it_is_given(choice: str) -> None:
    p = params_for("printed", choice)  # type: ignore[arg-type]
    plant = FlywingPlant(p)
    m = plant.reset(InitialState(h_m=100.0, v_mps=25.0, throttle_pos=0.6))
    assert plant.property("propulsion/flywing/prop-area-m2") == pytest.approx(p.prop_area_m2)
    t_jsbsim = plant.property("propulsion/flywing/thrust-n")
    assert t_jsbsim == pytest.approx(thrust_n(p, m.v_mps, m.throttle_pos, m.rho_kgm3), rel=1e-6)


def test_a_mission_chooses_it_and_a_bad_choice_is_refused(tmp_path: Path) -> None:
    doc = {"mission": {**DOC["mission"], "prop_area": "aerosonde"}}
    fl = Flight(parse_mission(doc, tmp_path / "a.toml"), "ccntsm-hsmo")
    assert fl.params.prop_area_m2 == 0.2027
    assert fl.plant.property("propulsion/flywing/prop-area-m2") == pytest.approx(0.2027)
    assert Flight(parse_mission(DOC, tmp_path / "b.toml"), "ccntsm-hsmo").params.prop_area_m2 \
        == 0.20
    with pytest.raises(MissionError, match=r"mission.prop_area.*'printed', 'aerosonde'"):
        parse_mission({"mission": {**DOC["mission"], "prop_area": 0.2}}, tmp_path / "c.toml")
