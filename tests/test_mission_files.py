"""Malformed mission files are refused before flight, naming the file, the key and what is allowed.

Each case starts from one valid mission text (checked to load) and breaks one
thing.  Nothing is flown here except through the command line, which must
refuse the file with exit code 2 and write no output folder.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from autopilot.app.cli import main
from autopilot.mission.mission import MissionError, load_mission

VALID = """\
[mission]
name = "valid"
duration_s = 2.0
dt_s = 0.001
drag = "book"
config = "default"
controllers = ["ccntsm-hsmo"]
seed = 3
score_from_s = 0.0

[initial]
h_m = 100.0
v_mps = 25.0
gamma_deg = 0.0
alpha_deg = 5.36
throttle_pos = 0.334

[reference]
kind = "schedule"
shaped = true
altitude = { kind = "steps", points = [[0.0, 100.0], [1.0, 110.0]] }
airspeed = { kind = "piecewise-linear", points = [[0.0, 25.0], [1.0, 26.0]] }

[[wind]]
kind = "sine"
amplitude_mps = 1.0
omega_radps = 1.0

[[wind]]
kind = "turbulence"
severity = 2
wind_at_6m_mps = 3.0

[[fault]]
surface = "throttle"
at_s = 1.0
effectiveness = 0.8

[noise]
kind = "uniform"
h_m = 0.01

[controller]
L_OH = 2000.0

[expect]
completes = true
after_s = 1.0
e_h_max_m = 1.0
"""


def _write(tmp_path: Path, text: str, name: str = "m.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _replace(old: str, new: str) -> str:
    assert VALID.count(old) == 1, f"test bug: {old!r} must occur once in VALID"
    return VALID.replace(old, new)


def _without(*headers: str) -> str:
    """VALID without the blocks that start at ``headers`` (each up to the next blank line)."""
    text = VALID
    for h in headers:
        i = text.index(h + "\n")
        j = text.find("\n\n", i)
        text = text[:i] + (text[j + 2:] if j >= 0 else "")
    return text


def test_the_base_mission_is_valid(tmp_path: Path) -> None:
    m = load_mission(_write(tmp_path, VALID))
    assert m.name == "valid" and m.drag == "book" and m.seed == 3
    assert m.altitude is not None and m.altitude.value(0.5) == 100.0
    assert m.airspeed is not None and m.airspeed.value(0.5) == pytest.approx(25.5)
    assert [w.kind for w in m.wind] == ["sine", "turbulence"]
    assert m.gains == {"L_OH": 2000.0}


# (case id, mutated text, substrings the message must contain besides the file name)
CASES: list[tuple[str, str, tuple[str, ...]]] = [
    # unknown keys, top level and nested; the message lists what is allowed
    ("unknown-top-level", VALID + "\n[extra]\nx = 1\n", ("top level", "'extra'", "allowed")),
    ("unknown-mission-key", _replace("seed = 3", "seed = 3\ndurration_s = 5.0"),
     ("[mission]", "'durration_s'", "allowed", "'duration_s'")),
    ("unknown-initial-key", _replace("h_m = 100.0\nv_mps", "altitude_m = 100.0\nv_mps"),
     ("[initial]", "'altitude_m'", "allowed")),
    ("unknown-schedule-key",
     _replace('altitude = { kind = "steps",', 'altitude = { kind = "steps", shape = 1,'),
     ("reference.altitude", "'shape'")),
    ("unknown-key-for-wind-kind",
     _replace('kind = "sine"\namplitude_mps = 1.0', 'kind = "sine"\nheadwind_mps = 1.0'),
     ("wind[0]", "'headwind_mps'", "allowed")),
    ("unknown-fault-key", _replace("effectiveness = 0.8", "effectivness = 0.8"),
     ("fault[0]", "'effectivness'")),
    ("unknown-noise-signal", _replace("h_m = 0.01", "altitude = 0.01"),
     ("[noise]", "'altitude'", "allowed")),
    ("unknown-gain", _replace("L_OH = 2000.0", "L_OX = 2000.0"), ("[controller]", "'L_OX'")),
    ("unknown-expect-key", _replace("e_h_max_m = 1.0", "e_h_maximum = 1.0"),
     ("[expect]", "'e_h_maximum'", "allowed")),
    # wrong types
    ("string-for-number", _replace("duration_s = 2.0", 'duration_s = "2.0"'),
     ("mission.duration_s", "must be a number", "'2.0'")),
    ("bool-for-number", _replace("dt_s = 0.001", "dt_s = true"), ("mission.dt_s", "number")),
    ("float-seed", _replace("seed = 3", "seed = 1.5"), ("mission.seed", "integer")),
    ("negative-seed", _replace("seed = 3", "seed = -1"), ("mission.seed", "≥ 0")),
    ("controllers-not-list", _replace('controllers = ["ccntsm-hsmo"]', "controllers = 3"),
     ("mission.controllers",)),
    ("shaped-not-bool", _replace("shaped = true", 'shaped = "yes"'), ("reference.shaped",)),
    ("completes-not-bool", _replace("completes = true", "completes = 1"),
     ("expect.completes", "true or false")),
    ("ned-not-vector", _replace("kind = \"sine\"", 'kind = "constant"\nned_mps = 3.0').replace(
        "amplitude_mps = 1.0\nomega_radps = 1.0\n", ""), ("wind[0].ned_mps", "north, east, down")),
    ("fault-time-string", _replace("at_s = 1.0", 'at_s = "15"'), ("fault[0].at_s", "number")),
    ("gain-string", _replace("L_OH = 2000.0", 'L_OH = "big"'), ("controller.L_OH", "number")),
    ("mission-missing", _without("[mission]"), ("[mission]", "required")),
    ("mission-not-table", "mission = 1\n" + _without("[mission]"), ("[mission]", "table")),
    ("wind-not-array", "wind = 3\n" + _without("[[wind]]", "[[wind]]"),
     ("[wind]", "[[wind]]")),
    ("fault-not-array", "fault = 3\n" + _without("[[fault]]"), ("[fault]", "[[fault]]")),
    # out-of-range values
    ("dt-too-large", _replace("dt_s = 0.001", "dt_s = 0.5"), ("mission.dt_s", "0.01")),
    ("duration-zero", _replace("duration_s = 2.0", "duration_s = 0.0"), ("mission.duration_s",)),
    ("duration-nan", _replace("duration_s = 2.0", "duration_s = nan"),
     ("mission.duration_s", "finite")),
    ("duration-inf", _replace("duration_s = 2.0", "duration_s = inf"),
     ("mission.duration_s", "finite")),
    ("score-after-end", _replace("score_from_s = 0.0", "score_from_s = 5.0"),
     ("mission.score_from_s",)),
    ("initial-airspeed", _replace("v_mps = 25.0", "v_mps = 100.0"), ("initial.v_mps", "60")),
    ("initial-throttle", _replace("throttle_pos = 0.334", "throttle_pos = 1.5"),
     ("initial.throttle_pos",)),
    ("schedule-airspeed", _replace("[1.0, 26.0]", "[1.0, 80.0]"),
     ("reference.airspeed.points[1][1]", "45")),
    ("fault-effectiveness", _replace("effectiveness = 0.8", "effectiveness = 1.5"),
     ("fault[0].effectiveness", "1.0")),
    ("turbulence-severity", _replace("severity = 2", "severity = 9"),
     ("wind[1].severity", "1..7")),
    ("negative-noise", _replace("h_m = 0.01", "h_m = -0.01"), ("noise.h_m",)),
    ("negative-expect", _replace("e_h_max_m = 1.0", "e_h_max_m = -1.0"), ("expect.e_h_max_m",)),
    ("gain-out-of-range", _replace("L_OH = 2000.0", "L_OH = -5.0"), ("controller.L_OH",)),
    # schedules
    ("equal-times", _replace("[[0.0, 100.0], [1.0, 110.0]]", "[[0.0, 100.0], [0.0, 110.0]]"),
     ("reference.altitude.points[1]", "strictly increase")),
    ("decreasing-times", _replace("[[0.0, 25.0], [1.0, 26.0]]", "[[2.0, 25.0], [1.0, 26.0]]"),
     ("reference.airspeed.points[1]", "strictly increase")),
    ("empty-points", _replace("[[0.0, 100.0], [1.0, 110.0]]", "[]"),
     ("reference.altitude.points", "non-empty")),
    ("point-not-pair", _replace("[1.0, 110.0]", "[1.0, 110.0, 3.0]"),
     ("reference.altitude.points[1]", "[t_s, value]")),
    ("schedule-kind", _replace('kind = "steps"', 'kind = "spline"'),
     ("reference.altitude.kind", "piecewise-linear")),
    ("schedule-missing-airspeed", _replace(
        'airspeed = { kind = "piecewise-linear", points = [[0.0, 25.0], [1.0, 26.0]] }', ""),
     ("[reference]", "airspeed")),
    ("paper-with-schedule", _replace('kind = "schedule"', 'kind = "paper"'),
     ("[reference]", "paper")),
    # names
    ("bad-controller", _replace('controllers = ["ccntsm-hsmo"]', 'controllers = ["pid"]'),
     ("mission.controllers", "ccntsm-hsmo", "cndi-eso")),
    ("bad-config", _replace('config = "default"', 'config = "fast"'),
     ("mission.config", "'paper-exact'", "'fast'")),
    ("bad-drag", _replace('drag = "book"', 'drag = "huge"'),
     ("mission.drag", "'printed'", "'huge'")),
    ("bad-wind-kind", _replace('kind = "sine"', 'kind = "tornado"'),
     ("wind[0].kind", "'turbulence'", "'tornado'")),
    ("bad-fault-surface", _replace('surface = "throttle"', 'surface = "rudder"'),
     ("fault[0].surface", "'elevator'", "'rudder'")),
    ("bad-noise-kind", _replace('kind = "uniform"', 'kind = "pink"'),
     ("noise.kind", "'gaussian'", "'pink'")),
    ("bad-reference-kind", _replace('kind = "schedule"', 'kind = "circle"'),
     ("reference.kind", "'schedule'")),
    # sensors, sensor faults, servos
    ("bad-sensor-preset", VALID.replace("[noise]", "[sensors]\npreset = \"pixhawk9\"\n\n[noise]"),
     ("sensors.preset", "'beard-mclain'", "'pixhawk9'")),
    ("unknown-sensor-field", _replace("[noise]\nkind", "[sensors]\npreset = \"beard-mclain\"\n"
                                                      "gyro_sigma = 0.1\n\n[noise]\nkind"),
     ("[sensors]", "'gyro_sigma'", "allowed")),
    ("sensor-field-with-ideal", _replace("[noise]\nkind", "[sensors]\nnoise_scale = 2.0\n\n"
                                                         "[noise]\nkind"),
     ("sensors", "noise_scale", "ideal")),
    ("sensor-rate-out-of-range",
     _replace("[noise]\nkind", "[sensors]\npreset = \"beard-mclain\"\nbaro_rate_hz = 0.0\n\n"
                               "[noise]\nkind"), ("sensors", "baro_rate_hz")),
    ("noise-and-preset", _replace("[noise]\nkind", "[sensors]\npreset = \"beard-mclain\"\n\n"
                                                  "[noise]\nkind"), ("noise", "do not mix")),
    ("sensor-fault-without-preset", VALID + "\n[[sensor_fault]]\nkind = \"gps_dropout\"\n"
                                            "at_s = 1.0\n", ("sensor_fault[0]", "preset")),
    ("bad-sensor-fault-kind", VALID.replace("[noise]\nkind = \"uniform\"\nh_m = 0.01", "")
     + "\n[sensors]\npreset = \"beard-mclain\"\n[[sensor_fault]]\nkind = \"emp\"\nat_s = 1.0\n",
     ("sensor_fault[0].kind", "'gps_dropout'", "'emp'")),
    ("baro-step-without-value", VALID.replace("[noise]\nkind = \"uniform\"\nh_m = 0.01", "")
     + "\n[sensors]\npreset = \"beard-mclain\"\n[[sensor_fault]]\nkind = \"baro_step\"\n"
       "at_s = 1.0\n", ("sensor_fault[0].value_m", "required")),
    ("bad-servos", _replace("seed = 3", "seed = 3\nservos = \"hydraulic\""),
     ("mission.servos", "'servo'", "'hydraulic'")),
    # TOML itself
    ("bad-toml", VALID.replace("[initial]", "[initial", 1), ("not valid TOML",)),
    ("duplicate-key", _replace("seed = 3", "seed = 3\nseed = 4"), ("not valid TOML",)),
]


@pytest.mark.parametrize(("text", "needles"), [(t, n) for _, t, n in CASES],
                         ids=[c for c, _, _ in CASES])
def test_malformed_mission_is_refused(tmp_path: Path, text: str, needles: tuple[str, ...]) -> None:
    p = _write(tmp_path, text)
    with pytest.raises(MissionError) as exc:
        load_mission(p)
    msg = str(exc.value)
    assert str(p) in msg, f"message does not name the file: {msg}"
    for n in needles:
        assert n in msg, f"message lacks {n!r}: {msg}"


def test_missing_file_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "nowhere.toml"
    with pytest.raises(MissionError, match="no such mission file") as exc:
        load_mission(p)
    assert str(p) in str(exc.value)


def test_no_expression_is_evaluated(tmp_path: Path) -> None:
    """A string where a number belongs is refused as it stands, never run."""
    marker = tmp_path / "evaluated"
    expr = f"__import__('pathlib').Path({str(marker)!r}).touch() or 15"
    p = _write(tmp_path, _replace("h_m = 100.0\nv_mps", f'h_m = "{expr}"\nv_mps'))
    with pytest.raises(MissionError, match=r"initial\.h_m.*must be a number"):
        load_mission(p)
    p2 = _write(tmp_path, _replace("[1.0, 110.0]", '[1.0, "100 + 0.5*t"]'), "m2.toml")
    with pytest.raises(MissionError, match=r"reference\.altitude\.points\[1\]\[1\]"):
        load_mission(p2)
    assert not marker.exists()


@pytest.mark.parametrize("case", ["unknown-mission-key", "string-for-number", "bad-controller",
                                  "bad-toml", "gain-out-of-range"])
def test_cli_refuses_before_flight(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                   case: str) -> None:
    text = next(t for c, t, _ in CASES if c == case)
    p = _write(tmp_path, text)
    out = tmp_path / "out"
    rc = main(["fly", str(p), "--out", str(out), "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 2, f"exit code {rc}, stderr: {err}"
    assert str(p) in err
    assert not out.exists(), "a refused mission must not produce output"


def test_every_shipped_mission_loads() -> None:
    files = sorted((Path(__file__).resolve().parents[1] / "missions").glob("*.toml"))
    assert files, "no missions found"
    for f in files:
        m = load_mission(f)
        assert m.duration_s <= 65.0, f"{f.name}: {m.duration_s} s exceeds the 65 s CI budget"
        assert math.isfinite(m.dt_s)
