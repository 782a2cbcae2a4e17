"""The simulation's seams: one sensor model feeds every loop of the autopilot (lateral
included), and ``fly`` and ``serve`` step the same flight through the same loop."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from autopilot.app.serve import Server
from autopilot.core.messages import Measurement
from autopilot.flight.loop import BURST_PACED_S, ExitStatus, Flight, run
from autopilot.mission.mission import parse_mission
from autopilot.output.runner import ListWriter, fly

HOLD = {  # level flight held at the start state, with a wind step and a throttle fault
    "mission": {"name": "hold", "duration_s": 3.0, "dt_s": 0.001, "drag": "printed",
                "controllers": ["ccntsm-hsmo"]},
    "initial": {"h_m": 100.0, "v_mps": 25.0, "gamma_deg": 0.0, "alpha_deg": 4.5,
                "throttle_pos": 0.54, "heading_deg": 10.0},
    "reference": {"kind": "schedule", "shaped": True, "altitude": {"points": [[0.0, 100.0]]},
                  "airspeed": {"points": [[0.0, 25.0]]}, "heading_deg": 0.0},
    "wind": [{"kind": "step", "at_s": 1.0, "headwind_mps": 2.0}],
    "fault": [{"surface": "throttle", "at_s": 2.0, "effectiveness": 0.9}],
}


class RollBias:
    """A sensor model that reads 5° more roll than there is, and nothing else."""

    def __init__(self) -> None:
        self.calls = 0

    def measure(self, truth: Measurement) -> Measurement:
        self.calls += 1
        return replace(truth, phi_rad=truth.phi_rad + 0.0873)


def _mission(tmp_path: Path) -> object:
    return parse_mission(HOLD, tmp_path / "hold.toml")


def test_a_sensor_model_swapped_in_one_place_reaches_the_lateral_loop(tmp_path: Path) -> None:
    mission = _mission(tmp_path)
    ideal = fly(mission, "ccntsm-hsmo")  # type: ignore[arg-type]
    model = RollBias()
    biased = fly(mission, "ccntsm-hsmo", sensors=model)  # type: ignore[arg-type]
    assert model.calls == round(3.0 / 0.001)  # once per tick
    phi_i, phi_b = ideal.column("phi_rad"), biased.column("phi_rad")
    ail_i, ail_b = ideal.column("aileron_cmd_rad"), biased.column("aileron_cmd_rad")
    # the lateral loop acted on the biased roll: its fast roll loop brings the *measured*
    # roll to the bank it commands, so the true roll sits 5° below the ideal flight's until
    # the slower heading loop takes the bias out
    assert ail_b[1] != ail_i[1]
    for t_s in (0.5, 1.0):
        i = round(t_s / 0.001)
        assert phi_b[i] - phi_i[i] == pytest.approx(-0.0873, abs=0.01)


def test_fly_and_serve_run_the_same_loop_and_give_the_same_rows(tmp_path: Path) -> None:
    mission = _mission(tmp_path)
    flown = fly(mission, "ccntsm-hsmo")  # type: ignore[arg-type]
    path = tmp_path / "hold.toml"
    path.write_text(_toml(HOLD), encoding="utf-8")
    srv = Server(path, ["udpout:127.0.0.1:9"], "ccntsm-hsmo", tlog_path=tmp_path / "s.tlog",
                 follow_mission=True)
    try:
        rows: list[tuple[float, ...]] = []
        fl = srv.flight
        from autopilot.core.signals import clean_row

        rows.append(clean_row(fl.row()))
        outcome = run(fl, round(3.0 / 0.001), 1, [ListWriter(rows)], on_tick=srv)
    finally:
        srv.close()
    assert outcome.status is ExitStatus.COMPLETED
    assert fl.schema.names == flown.schema.names
    assert len(rows) == len(flown.rows)
    assert rows == flown.rows  # bit for bit, with the bridge ticking every 10 ms


def test_a_stop_request_ends_the_loop_as_stopped(tmp_path: Path) -> None:
    fl = Flight(_mission(tmp_path), "ccntsm-hsmo")  # type: ignore[arg-type]
    out = run(fl, None, stop=lambda: fl.k >= 250)
    # asked after every tick or burst: a burst of a stoppable flight is at most BURST_PACED_S
    cap = round(BURST_PACED_S / fl.dt_s)
    assert out.status is ExitStatus.STOPPED and 250 <= fl.k < 250 + cap
    fl2 = Flight(_mission(tmp_path), "ccntsm-hsmo")  # type: ignore[arg-type]
    fl2._burst = "tick by tick (the test)"
    out = run(fl2, None, stop=lambda: fl2.k >= 250)
    assert out.status is ExitStatus.STOPPED and fl2.k == 250  # tick by tick: that very tick


def _toml(doc: dict[str, Any]) -> str:
    """A small TOML writer for the test's mission (tables, arrays of tables, scalars)."""
    lines: list[str] = []

    def val(v: object) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + " }"
        return repr(v)

    for table, body in doc.items():
        if isinstance(body, list):
            for item in body:
                lines.append(f"[[{table}]]")
                lines += [f"{k} = {val(v)}" for k, v in item.items()]
        else:
            lines.append(f"[{table}]")
            lines += [f"{k} = {val(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"


def test_a_tick_count_already_reached_flies_nothing(tmp_path: Path) -> None:
    fl = Flight(_mission(tmp_path), "ccntsm-hsmo")  # type: ignore[arg-type]
    assert run(fl, -5).status is ExitStatus.COMPLETED and fl.k == 0
    run(fl, 20)
    assert run(fl, 10).status is ExitStatus.COMPLETED and fl.k == 20


@pytest.mark.parametrize("duration", ["-1", "0", "nan", "inf"])
def test_serve_refuses_a_duration_that_is_not_a_positive_time(
        duration: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from autopilot.app.cli import main

    tlog = tmp_path / "runs" / "s.tlog"
    rc = main(["serve", "--duration", duration, "--mavlink", "udpout:127.0.0.1:9",
               "--tlog", str(tlog)])
    assert rc == 2
    assert "--duration must be a number of simulated seconds > 0" in capsys.readouterr().err
    assert not tlog.parent.exists()  # nothing written


def test_a_partial_setpoint_while_following_the_mission_keeps_the_reference(
        tmp_path: Path) -> None:
    from mavlink_bridge import SetpointRequest

    doc = {**HOLD, "reference": {**HOLD["reference"],  # type: ignore[dict-item]
                                 "airspeed": {"points": [[0.0, 25.0], [0.5, 27.0]]}}}
    path = tmp_path / "m.toml"
    path.write_text(_toml(doc), encoding="utf-8")
    srv = Server(path, ["udpout:127.0.0.1:9"], "ccntsm-hsmo", tlog_path=tmp_path / "s.tlog",
                 follow_mission=True)
    try:
        for _ in range(2000):
            srv.step()
        v_ref = srv.flight.ref.v_mps
        assert v_ref > 25.1  # the mission's profile (shaped towards 27 m/s) was flown
        res = srv.vehicle.request_setpoint(SetpointRequest(altitude_msl_m=110.0,
                                                           source="test"))
        assert res.accepted
        assert srv.vehicle.setpoint == (110.0, pytest.approx(v_ref))  # not the start's 25
    finally:
        srv.close()


def test_the_setpoint_envelope_is_the_env_parameters() -> None:
    """FlightEnvelope takes its defaults and ranges from the ENV_* parameters, and keeps
    floor below ceiling and minimum below maximum."""
    from autopilot.core.parameters import ENVELOPE_PARAMS
    from autopilot.world.envelope import FlightEnvelope

    env = FlightEnvelope()
    for p in ENVELOPE_PARAMS:
        assert env.value(p.name) == p.default
    with pytest.raises(ValueError, match=r"ENV_ALT_MIN_M must be in \[5, 4000\] m, got 3"):
        env.with_value("ENV_ALT_MIN_M", 3.0)
    with pytest.raises(ValueError, match=r"ENV_SPD_MIN \(40 m/s\) must be below ENV_SPD_MAX"):
        env.with_value("ENV_SPD_MIN", 40.0)
    assert env.with_value("ENV_SPD_MAX", 40.0).airspeed_max_mps == 40.0
    assert env.airspeed_max_mps == 35.0  # unchanged


def test_rows_read_sparsely_equal_rows_read_every_tick() -> None:
    """A row's values that are formed only when read (the true derivatives) or kept from an
    earlier call (the position, the plant's truth) are the same whether rows are read
    every tick or every 7th: two identical flights, compared at the common ticks."""
    mission = parse_mission(HOLD, Path("hold.toml"))
    every, sparse = Flight(mission, "ccntsm-hsmo"), Flight(mission, "ccntsm-hsmo")
    rows_every, rows_sparse = {}, {}
    for k in range(1, 400):
        assert every.step() and sparse.step()
        rows_every[k] = every.row()
        if k % 7 == 0:
            rows_sparse[k] = sparse.row()
    assert rows_sparse and all(rows_sparse[k] == rows_every[k] for k in rows_sparse)
    # the true derivatives moved (the comparison covers their formed values, not zeros)
    i = every.schema.index("e_h_ddot_true")
    assert len({rows_every[k][i] for k in rows_sparse}) > 10
