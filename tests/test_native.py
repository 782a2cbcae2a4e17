"""The native kernel (autopilot/aot/native.py builds it, autopilot/tick/native.py loads it): the
control kernel and the CSV formatter compiled
ahead of time, loaded without numba.

Built once per test session into a temporary cache shared by the xdist workers (the build
lock makes the first worker build and the others wait for it; ~1 min of one core).  A fresh
process flying with it must import neither numba nor llvmlite and write the CSV the JIT
writes, byte for byte; a stale key falls back to the JIT; a failed build is recorded, falls
back, says so in one line and is not retried by later runs.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from autopilot.aot import native as builder
from autopilot.tick import native

REPO = Path(__file__).resolve().parents[1]

_FLY = """
import json, sys
from dataclasses import replace
from pathlib import Path
from autopilot.tick import csvformat
from autopilot.tick import kernel
from autopilot.mission.mission import load_mission
from autopilot.output.runner import fly
m = replace(load_mission(sys.argv[1]), duration_s=float(sys.argv[2]))
for ctl in sys.argv[4].split(","):
    fly(m, ctl, csv_path=Path(sys.argv[3]) / f"{ctl}.csv", keep_rows=False)
print(json.dumps({"kernel": kernel.COMPILED, "csv": csvformat.COMPILED,
                  "numba": "numba" in sys.modules, "llvmlite": "llvmlite" in sys.modules}))
"""

#: The formatter checks of tests/test_csvformat.py, run in a process on the native module.
_CSV = """
import json, sys
sys.path.insert(0, "tests")
import test_csvformat as t
from autopilot.tick import csvformat
t.test_random_values_over_every_exponent()
t.test_short_decimals_and_integers()
t.test_values_next_to_rounding_ties()
t.test_edges()
print(json.dumps({"native": csvformat._NATIVE is not None, "numba": "numba" in sys.modules}))
"""

#: A flight logged at 100 Hz (as the CLI logs): with the native module its ticks are bursts
#: (autopilot/tick/step.py), rows made in them; the counts say how many ticks Python flew and how
#: many bursts the rest were.
_FLY_BURSTS = """
import json, sys
from dataclasses import replace
from pathlib import Path
from autopilot.tick import step as burst
from autopilot.flight import loop
from autopilot.mission.mission import load_mission
from autopilot.output.runner import fly
n = {"python_ticks": 0, "bursts": 0}
step, step_burst = loop.Flight.step, loop.Flight.step_burst
def counted_step(self):
    n["python_ticks"] += 1
    return step(self)
def counted_burst(self, *args):
    n["bursts"] += 1
    return step_burst(self, *args)
loop.Flight.step, loop.Flight.step_burst = counted_step, counted_burst
m = replace(load_mission(sys.argv[1]), duration_s=float(sys.argv[2]))
for ctl in sys.argv[4].split(","):
    fly(m, ctl, log_rate_hz=100.0, csv_path=Path(sys.argv[3]) / f"{ctl}.csv", keep_rows=False)
print(json.dumps(dict(n, compiled=burst.COMPILED, available=burst.AVAILABLE)))
"""


def _env(cache: Path, switch: str = "nobuild", **extra: str) -> dict[str, str]:
    env = dict(os.environ, FLYWING_CACHE_DIR=str(cache), FLYWING_NATIVE=switch, **extra)
    env.pop("NUMBA_DISABLE_JIT", None)
    return env


def _run(args: list[str], env: dict[str, str], timeout: float = 600
         ) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, *args], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=timeout, check=False)


@pytest.fixture(scope="session")
def native_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A cache holding the native module of this source, built once for all workers."""
    base = tmp_path_factory.getbasetemp()
    # under xdist each worker has its own basetemp in the session's: share the session's
    cache = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "native-cache"
    r = _run(["-m", "autopilot.aot.native", "build"], _env(cache, "1"), timeout=1200)
    assert r.returncode == 0, f"the native build failed: {r.stdout}{r.stderr}"
    yield cache


def _fly(env: dict[str, str], out: Path, mission: str, duration_s: float,
         controllers: str) -> dict[str, Any]:
    out.mkdir()
    r = _run(["-c", _FLY, mission, str(duration_s), str(out), controllers], env)
    assert r.returncode == 0, r.stderr
    return dict(json.loads(r.stdout.splitlines()[-1]))


@pytest.mark.slow
@pytest.mark.parametrize(("mission", "duration_s", "controllers"), [
    # through the throttle fault at 15 s, every tick: both laws, both observers (the other
    # two schemes combine the same kernel functions), TECS (the shaper and lateral hold only)
    ("missions/paper.toml", 16.0, "ccntsm-hsmo,cndi-eso,tecs"),
    ("missions/square_wind.toml", 20.0, "ccntsm-hsmo"),  # navigation: L1, bank law
])
def test_a_native_flight_imports_no_numba_and_writes_the_jits_csv(
        native_cache: Path, tmp_path: Path, mission: str, duration_s: float,
        controllers: str) -> None:
    nat = _fly(_env(native_cache), tmp_path / "native", mission, duration_s, controllers)
    assert nat == {"kernel": "native", "csv": True, "numba": False, "llvmlite": False}
    jit = _fly(_env(native_cache, "0"), tmp_path / "jit", mission, duration_s, controllers)
    assert jit == {"kernel": "jit", "csv": True, "numba": True, "llvmlite": True}
    for ctl in controllers.split(","):
        a = (tmp_path / "native" / f"{ctl}.csv").read_bytes()
        b = (tmp_path / "jit" / f"{ctl}.csv").read_bytes()
        assert a.count(b"\n") == round(duration_s * 1000) + 2  # header and every tick
        assert a == b, f"{ctl}: the native flight's CSV differs from the JIT's"


@pytest.mark.slow
def test_the_native_formatter_writes_what_python_writes(native_cache: Path) -> None:
    r = _run(["-c", _CSV], _env(native_cache))
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.splitlines()[-1]) == {"native": True, "numba": False}


def test_a_stale_module_is_not_loaded(native_cache: Path, tmp_path: Path) -> None:
    """A module built from other sources (another key) sits in the cache: the JIT flies."""
    stale = tmp_path / "cache"
    stale.mkdir()
    built = next(native_cache.glob(f"{native.MODULE_NAME}-*.so"))
    (stale / built.name.replace(built.name.split("-")[1][:32], "0" * 32)).write_bytes(
        built.read_bytes())
    r = _run(["-c", "from autopilot.tick import kernel, native; "
              "print(kernel.COMPILED, '|', native.load_problem)"], _env(stale))
    assert r.returncode == 0, r.stderr
    path, why = r.stdout.strip().split(" | ")
    assert path == "jit" and why.startswith("not built yet for this source")


def test_a_module_that_does_not_load_falls_back(tmp_path: Path) -> None:
    """Garbage where this key's module should be (a damaged disk, a copied cache): the JIT
    flies, the status says why, and an automatic build does not overwrite it."""
    r = _run(["-c", "from autopilot.tick import native; print(native.module_path())"],
             _env(tmp_path))
    path = Path(r.stdout.strip())
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"not an ELF file")
    r = _run(["-c", "from autopilot.tick import kernel, native; "
              "print(kernel.COMPILED, '|', native.load_problem); "
              "from autopilot.aot import native as b; print(b.build(force=False))"], _env(tmp_path))
    assert r.returncode == 0, r.stderr
    first, second = r.stdout.strip().splitlines()
    compiled, why = first.split(" | ")
    assert compiled == "jit" and why.startswith("cannot load the native module: "), first
    assert second.startswith("(False, 'native kernel unusable: cannot load "), second
    assert path.read_bytes() == b"not an ELF file"


def test_the_key_follows_every_source_and_version() -> None:
    sources = native.sources()
    versions = ("numba x", "llvmlite y", "2.4.6", "3.11.7")
    base = native.key_of(sources, versions)
    for rel in sources:
        changed = dict(sources, **{rel: sources[rel] + b"\n"})
        assert native.key_of(changed, versions) != base, rel
    for i in range(len(versions)):
        other = tuple(v + "!" if j == i else v for j, v in enumerate(versions))
        assert native.key_of(sources, other) != base
    assert native.key_of(dict(sources), tuple(versions)) == base
    assert native.build_key() == native.key_of(sources, native.build_key_versions())


def test_the_key_covers_every_tick_source_found_by_package() -> None:
    """Every file of the packages the native module is compiled from is in the key, and the
    builder; a file of a layer above is not (it cannot change the module)."""
    pkg = REPO / "autopilot"
    want = {p.relative_to(pkg).as_posix() for d in ("core", "model", "tick")
            for p in (pkg / d).rglob("*.py")} | {"aot/native.py"}
    got = set(native.sources())
    assert got == want
    assert {"tick/kernel.py", "tick/step.py", "tick/csvformat.py", "model/lie_generated.py",
            "tick/tecs.py", "tick/plant_terms.py"} <= got
    assert not any(rel.startswith(("world/", "flight/", "app/")) for rel in got)


def test_a_failed_build_is_recorded_falls_back_and_is_not_retried(tmp_path: Path) -> None:
    """A numba without pycc (a future release may drop it): the build fails fast."""
    fake = tmp_path / "fake"
    (fake / "numba").mkdir(parents=True)
    (fake / "numba" / "__init__.py").write_text("raise ImportError('no numba here')\n")
    cache = tmp_path / "cache"
    env = _env(cache, "1", PYTHONPATH=f"{fake}{os.pathsep}{REPO}")
    r = _run(["-m", "autopilot.aot.native", "build"], env)
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith("native kernel not built, flying on numba's JIT: ")
    assert "numba.pycc is not available" in lines[0]
    record = next(cache.glob("*.failed")).read_text()
    assert record.startswith("build failed (") and "numba.pycc is not available" in record
    # a run in the default mode falls back (here: no numba at all, so interpreted), and at its
    # exit starts no build: the record stops it
    r = _run(["-c", "from autopilot.tick import kernel; print(kernel.COMPILED)"], env)
    assert r.returncode == 0 and r.stdout.strip() == "interpreted", r.stderr
    assert r.stderr == "", "a failure shown by `kernel build` is not shown again"
    assert not list(cache.glob("*.so"))
    # had nobody seen it (a background build), the next run says it once, in one line
    next(cache.glob("*.reported")).unlink()
    said = [_run(["-c", "from autopilot.tick import kernel"], env).stderr
            for _ in range(2)]
    assert said[0].startswith("flywing: the native kernel is not built, flights use numba's "
                              "JIT: build failed (") and said[0].count("\n") == 1, said
    assert said[1] == ""
    assert not list(cache.glob("*.so"))


def test_the_background_build_starts_once_and_a_failure_is_told_once(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("FLYWING_CACHE_DIR", str(tmp_path))
    started: list[list[str]] = []
    monkeypatch.setattr(native.subprocess, "Popen", lambda args, **kw: started.append(args))
    for _ in range(3):  # three processes of a pool ending together
        native.build_in_background()
    assert started == [[sys.executable, "-m", "autopilot.aot.native", "build", "--background"]]
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("flywing: compiling the control kernel")
    # the build fails: the next run says why, once; no run starts another
    native.record_path(native.build_key()).write_text("build failed (no gcc); log x\n")
    for _ in range(3):
        native.build_in_background()
    assert len(started) == 1
    err = capsys.readouterr().err.splitlines()
    assert err == ["flywing: the native kernel is not built, flights use numba's JIT: "
                   "build failed (no gcc); log x"]


def test_switches() -> None:
    env = dict(os.environ)
    try:
        for value, want in (("0", "off"), ("off", "off"), ("nobuild", "nobuild"),
                            ("1", "auto"), ("", "auto")):
            os.environ["FLYWING_NATIVE"] = value
            os.environ.pop("NUMBA_DISABLE_JIT", None)
            assert native.switch() == want, value
        os.environ["NUMBA_DISABLE_JIT"] = "1"
        os.environ["FLYWING_NATIVE"] = "1"
        assert native.switch() == "off"
    finally:
        os.environ.clear()
        os.environ.update(env)


def test_clean_removes_only_other_keys(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLYWING_CACHE_DIR", str(tmp_path))
    mine = native.module_path()
    other = tmp_path / mine.name.replace(native.build_key()[:32], "f" * 32)
    for p in (mine, other, other.with_suffix(".lock"), tmp_path / "expm.keep"):
        p.write_bytes(b"x")
    assert sorted(builder.prune()) == sorted([other, other.with_suffix(".lock")])
    assert mine.exists() and (tmp_path / "expm.keep").exists() and not other.exists()


@pytest.mark.slow
def test_native_bursts_write_the_csv_of_the_jits_tick_by_tick_flight(
        native_cache: Path, tmp_path: Path) -> None:
    # the paper mission through the throttle fault, both laws and both observers, and TECS
    # (all of it in bursts)
    args = ["missions/paper.toml", "16.0"]
    ctls = "ccntsm-hsmo,cndi-eso,tecs"
    outs = {}
    for name, env in (("native", _env(native_cache)), ("jit", _env(native_cache, "0"))):
        (tmp_path / name).mkdir()
        r = _run(["-c", _FLY_BURSTS, *args, str(tmp_path / name), ctls], env)
        assert r.returncode == 0, r.stderr
        outs[name] = json.loads(r.stdout.splitlines()[-1])
    nat, jit = outs["native"], outs["jit"]
    assert nat["compiled"] == "native" and nat["available"], nat
    assert jit["compiled"] == "jit" and not jit["available"] and jit["bursts"] == 0, jit
    assert jit["python_ticks"] == 3 * 16000
    # per scheme at most the first tick (its observers start in Python) and the fault's; TECS
    # none but those
    assert nat["python_ticks"] <= 2 * 2 + 2, nat
    assert nat["bursts"] >= 2, nat  # (rows are made in bursts: up to 4096 ticks each)
    for ctl in ctls.split(","):
        a = (tmp_path / "native" / f"{ctl}.csv").read_bytes()
        b = (tmp_path / "jit" / f"{ctl}.csv").read_bytes()
        assert a.count(b"\n") == 1600 + 2  # the header and a row every 10 ticks
        assert a == b, f"{ctl}: the native flight in bursts differs from the JIT's"
