"""Bad input gets one clear line and exit status 2, before anything is flown or written.

One test per kind of bad input found by trying the command line as a new user would, and
a property-based test of the mission parser: random TOML documents and random bytes give a
MissionError (a message naming the file), never another exception.
"""

from __future__ import annotations

import contextlib
import json
import os
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.app.cli import main
from autopilot.mission.mission import MissionError, load_mission, parse_mission

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
SHORT = '''[mission]
name = "short"
duration_s = 2.0
'''


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    rc = main(list(argv))
    err = capsys.readouterr().err
    return rc, err


def _one_line_no_traceback(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("flywing: ")
    return lines[0]


@pytest.mark.parametrize(("content", "expect"), [
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "not UTF-8 text"),
    ("[mission]\nname = 'x'\nduration_s = 1.0\n".encode("utf-16"), "not UTF-8 text"),
    (bytes(range(256)), "not UTF-8 text"),
])
def test_a_binary_or_utf16_mission_is_refused(content: bytes, expect: str, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "m.toml"
    f.write_bytes(content)
    out = tmp_path / "out"
    rc, err = _run(capsys, "fly", str(f), "--out", str(out))
    assert rc == 2 and expect in _one_line_no_traceback(err)
    assert not out.exists()


def test_a_directory_as_the_mission_is_refused(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    rc, err = _run(capsys, "fly", str(tmp_path), "--out", str(tmp_path / "o"))
    assert rc == 2 and "is a directory" in _one_line_no_traceback(err)


def _mission(tmp_path: Path, text: str = SHORT) -> Path:
    f = tmp_path / "short.toml"
    f.write_text(text, encoding="utf-8")
    return f


def test_out_pointing_at_a_file_is_refused_and_nothing_written(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "afile"
    target.write_text("keep me", encoding="utf-8")
    rc, err = _run(capsys, "fly", str(_mission(tmp_path)), "--out", str(target))
    assert rc == 2 and "exists and is not a directory" in _one_line_no_traceback(err)
    assert target.read_text(encoding="utf-8") == "keep me"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes through a read-only mode bit")
def test_out_in_a_read_only_folder_is_refused(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o500)
    rc, err = _run(capsys, "fly", str(_mission(tmp_path)), "--out", str(ro / "o"))
    assert rc == 2 and "is not writable" in _one_line_no_traceback(err)


def test_out_under_a_read_only_filesystem_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    if not Path("/proc/self").is_dir() or os.access("/proc/self", os.W_OK):
        pytest.skip("no read-only filesystem to point at")
    rc, err = _run(capsys, "fly", str(_mission(tmp_path)), "--out", "/proc/self/flywing-out")
    assert rc == 2 and "--out /proc/self/flywing-out" in _one_line_no_traceback(err)


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_a_full_disk_mid_flight_says_which_file_and_what_was_saved(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], fmt: str) -> None:
    """The flight's data file is on a full file system (here: a link to /dev/full, which
    refuses every write with ENOSPC): a two-line error that names the file and lists what
    was saved, exit status 74, no traceback and no "this is a bug"."""
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full on this system")
    out = tmp_path / "o"
    (out / "ccntsm-hsmo").mkdir(parents=True)
    (out / "ccntsm-hsmo" / f"timeseries.{fmt}").symlink_to("/dev/full")
    rc, err = _run(capsys, "fly", str(_mission(tmp_path)), "--out", str(out),
                   "--controller", "ccntsm-hsmo", "--format", fmt)
    assert rc == 74, err
    assert "Traceback" not in err and "bug" not in err, err
    lines = err.strip().splitlines()
    assert lines[0].startswith(
        f"flywing: cannot write {out / 'ccntsm-hsmo' / f'timeseries.{fmt}'}: "), err
    assert "No space left on device" in lines[0], err
    assert lines[1].startswith(f"flywing: saved in {out}: "), err
    assert not (out / "summary.json").exists()


def test_rrd_on_a_directory_or_below_a_file_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    m, out = _mission(tmp_path), tmp_path / "o"
    rc, err = _run(capsys, "fly", str(m), "--out", str(out), "--rrd", str(tmp_path))
    assert rc == 2 and "is a directory, not a file" in _one_line_no_traceback(err)
    blocker = tmp_path / "blocker"
    blocker.write_text("", encoding="utf-8")
    rc, err = _run(capsys, "fly", str(m), "--out", str(out), "--rrd",
                   str(blocker / "x" / "f.rrd"))
    assert rc == 2 and "is not a directory" in _one_line_no_traceback(err)
    assert not out.exists()


@pytest.mark.parametrize(("url", "expect"), [
    ("tcp:127.0.0.1:5760", "expected udpout:HOST:PORT"),
    ("udpout:127.0.0.1:99999", "port must be in [1, 65535]"),
    ("udpout:notahost.invalid:14550", "cannot resolve"),
])
def test_a_bad_mavlink_endpoint_is_refused_before_the_flight(
        url: str, expect: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o"
    rc, err = _run(capsys, "fly", str(_mission(tmp_path)), "--out", str(out), "--mavlink", url)
    assert rc == 2 and expect in _one_line_no_traceback(err)
    assert not out.exists()  # no partial CSV


@pytest.mark.parametrize("speed", ["0", "-1", "nan"])
def test_a_bad_speed_is_a_usage_error_and_leaves_nothing(
        speed: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o"
    rc, err = _run(capsys, "fly", str(_mission(tmp_path)), "--out", str(out), "--speed", speed)
    assert rc == 2 and "--speed must be > 0" in _one_line_no_traceback(err)
    assert not out.exists()


def test_version() -> None:
    with pytest.raises(SystemExit) as ex:
        main(["--version"])
    assert ex.value.code == 0


@pytest.mark.parametrize(("text", "key", "words"), [
    ('[mission]\nname = "x"\n', "mission.duration_s", "is required"),
    (SHORT + '[[wind]]\nkind = "constant"\nheadwind_mps = 20.0\n'
     '[[wind]]\nkind = "sine"\namplitude_mps = 19.0\n'
     '[[wind]]\nkind = "constant"\nned_mps = [20.0, 0.0, 0.0]\n',
     "wind", "at most 17.0 m/s in all"),
])
def test_mission_semantics_refused_before_flight(text: str, key: str, words: str,
                                                 tmp_path: Path) -> None:
    with pytest.raises(MissionError) as err:
        load_mission(_mission(tmp_path, text))
    msg = str(err.value)
    assert key in msg and words in msg, msg


@pytest.mark.parametrize(("text", "key", "words"), [
    (SHORT + '[[fault]]\nsurface = "throttle"\nat_s = 500.0\neffectiveness = 0.8\n',
     "fault[0].at_s", "after the end of the mission (2 s): it will not happen"),
    (SHORT + '[[wind]]\nkind = "step"\nat_s = 3.0\nheadwind_mps = 1.0\n',
     "wind[0].at_s", "after the end of the mission"),
    (SHORT + "[expect]\nafter_s = 5.0\ne_h_max_m = 1.0\n", "expect.after_s",
     "cannot be judged and will fail"),
])
def test_what_is_legal_but_not_meant_is_warned_before_flight(
        text: str, key: str, words: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    m = load_mission(_mission(tmp_path, text))
    assert len(m.warnings) == 1 and key in m.warnings[0] and words in m.warnings[0]
    out = tmp_path / "o"
    rc = main(["fly", str(m.path), "--out", str(out), "--no-plots"])
    err = capsys.readouterr().err
    assert f"flywing: warning: {m.warnings[0]}" in err
    summary = json.loads((out / "ccntsm-hsmo" / "summary.json").read_text(encoding="utf-8"))
    if key.startswith("expect"):  # an empty window fails, it does not pass vacuously
        assert rc == 0 and summary["passed"] is False
        assert summary["expect"]["e_h_max_m"]["measured"] is None
    else:  # the report does not call a completed flight diverged
        md = (out / "comparison.md").read_text(encoding="utf-8")
        assert "after the end of the flight" in md or "wind" in key
        assert "diverged before" not in md


def test_every_shipped_mission_still_loads() -> None:
    for f in sorted(MISSIONS.glob("*.toml")):
        load_mission(f)


# -- property-based: no traceback from any document or any bytes ------------------------------

_scalars = (st.none() | st.booleans() | st.integers(-10**6, 10**6)
            | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12))
_keys = st.sampled_from([
    "mission", "name", "duration_s", "dt_s", "drag", "prop_area", "config", "controllers",
    "seed", "score_from_s", "initial", "h_m", "v_mps", "gamma_deg", "reference", "kind",
    "shaped", "altitude", "airspeed", "points", "wind", "fault", "surface", "at_s",
    "effectiveness", "noise", "controller", "L_OH", "expect", "after_s", "completes",
    "headwind_mps", "ned_mps", "amplitude_mps", "severity", "ccntsm-hsmo", "e_h_max_m",
]) | st.text(max_size=8)
_values = st.recursive(_scalars, lambda inner: st.lists(inner, max_size=4)
                       | st.dictionaries(_keys, inner, max_size=5), max_leaves=20)
_documents = st.dictionaries(_keys, _values, max_size=6)
_missions = st.fixed_dictionaries(
    {"mission": st.dictionaries(_keys, _values, max_size=6)},
    optional={k: _values for k in ("initial", "reference", "wind", "fault", "noise",
                                   "controller", "expect")})


@settings(max_examples=4000, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.one_of(_documents, _missions))
def test_no_document_raises_anything_but_a_mission_error(doc: dict[str, object]) -> None:
    try:
        parse_mission(doc, Path("<hypothesis>"))
    except MissionError as exc:
        assert str(exc).startswith("<hypothesis>")


@settings(max_examples=3000, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.binary(max_size=300))
def test_no_bytes_raise_anything_but_a_mission_error(data: bytes) -> None:
    path = Path(os.environ.get("TMPDIR", "/tmp")) / f"flywing-hyp-{os.getpid()}.toml"
    path.write_bytes(data)
    try:
        with contextlib.suppress(MissionError):
            load_mission(path)
    finally:
        path.unlink()


@settings(max_examples=3000, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.text(alphabet=st.sampled_from(list('[]=."\'\n ,{}#abcmissiondurat_s0123456789-+e')),
               max_size=200))
def test_no_toml_like_text_raises_anything_but_a_mission_error(text: str) -> None:
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return
    with contextlib.suppress(MissionError):
        parse_mission(raw, Path("<hypothesis>"))


def test_serve_says_when_its_start_is_below_the_setpoint_floor(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    m = _mission(tmp_path, SHORT + "[initial]\nh_m = 15.0\n")
    rc, err = _run(capsys, "serve", str(m), "--duration", "0.01", "--speed", "100",
                   "--mavlink", "udpout:127.0.0.1:9", "--tlog", str(tmp_path / "s.tlog"))
    assert rc == 0
    assert "starts 15.0 m above home, below the 20 m floor" in err
    assert "Traceback" not in err


def test_a_bad_rerun_rate_is_a_usage_error_and_leaves_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, rrd = tmp_path / "o", tmp_path / "f.rrd"
    rc, err = _run(capsys, "fly", str(_mission(tmp_path)), "--out", str(out), "--rrd", str(rrd),
                   "--rerun-rate", "0")
    assert rc == 2 and "--rerun-rate must be > 0 Hz" in _one_line_no_traceback(err)
    assert not out.exists() and not rrd.exists()


@pytest.mark.parametrize("option", ["--tlog", "--rrd"])
def test_serve_refuses_an_unwritable_log_path_before_it_starts(
        option: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "afile"
    blocker.write_text("", encoding="utf-8")
    bad = blocker / "x.log"
    args = ["serve", "--duration", "0.01", "--mavlink", "udpout:127.0.0.1:9", option, str(bad)]
    if option != "--tlog":
        args += ["--tlog", str(tmp_path / "ok.tlog")]
    rc, err = _run(capsys, *args)
    assert rc == 2
    assert f"{option} {bad}: {blocker} exists and is not a directory" in \
        _one_line_no_traceback(err)
    assert not (tmp_path / "ok.tlog").exists()


@pytest.mark.parametrize("command", ["fly", "campaign", "serve"])
def test_a_folder_the_file_system_refuses_to_make_is_a_one_line_error(
        command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """/proc passes the writability checks made beforehand (as root) but refuses a new folder:
    the mkdir's own error is the message, exit 2, not a traceback."""
    bad = Path("/proc/flywing-no-such-folder")
    if not Path("/proc/self").is_dir() or bad.exists():
        pytest.skip("no /proc to point at")
    if command == "fly":
        args = ["fly", str(_mission(tmp_path)), "--no-plots", "--out", str(bad / "o")]
        expect = f"--out {bad / 'o'}: cannot create"
    elif command == "campaign":
        args = ["campaign", str(MISSIONS / "campaigns" / "smoke.toml"), "--runs", "1",
                "--out", str(bad / "c")]
        expect = f"--out {bad / 'c'}: cannot create it"
    else:
        args = ["serve", "--duration", "0.01", "--mavlink", "udpout:127.0.0.1:9", "--tlog",
                str(bad / "t.tlog")]
        expect = f"--tlog {bad / 't.tlog'}: cannot create its folder"
    rc, err = _run(capsys, *args)
    assert rc == 2
    assert "Traceback" not in err and "a bug in flywing" not in err
    assert [ln for ln in err.splitlines() if ln.startswith("flywing: ")] == [
        ln for ln in err.splitlines() if expect in ln], err
    assert any(expect in ln for ln in err.splitlines()), err
