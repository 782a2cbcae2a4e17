"""The compiled kernel (autopilot/tick/kernel.py) against the same source run interpreted.

numba compiles the per-tick functions (its JIT, or ahead of time: autopilot/aot/native.py, whose
own flights tests/test_native.py compares with the JIT's); with NUMBA_DISABLE_JIT=1 the very
same Python source runs in CPython.  Flying a mission both ways must give the same
flight — bit for bit, since the kernel keeps IEEE arithmetic (no fast-math)
and the operations' order — and the compiled path must really be the one in use
(a silent fallback to Python would cost ~8× the tick, not correctness).
"""

from __future__ import annotations

import ast
import hashlib
import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import autopilot.controllers.paper.scheme as scheme_mod
import autopilot.flight.autopilot as core_mod
import autopilot.guidance.shaping as reference_mod
from autopilot.mission.mission import load_mission
from autopilot.output.runner import Flight, fly
from autopilot.tick import kernel

REPO = Path(__file__).resolve().parents[1]

_FLY = """
import json, sys
from dataclasses import replace
import autopilot.guidance.shaping as reference_mod
import autopilot.controllers.paper.scheme as scheme_mod
import autopilot.flight.autopilot as core_mod
from autopilot.tick import kernel
from autopilot.mission.mission import load_mission
from autopilot.output.runner import Flight, fly
ms = replace(load_mission(sys.argv[1]), duration_s=float(sys.argv[3]))
r = fly(ms, sys.argv[2], log_rate_hz=100.0)
print(json.dumps({"compiled": kernel.COMPILED != "interpreted",
                  "rows": [list(row) for row in r.rows]}))
"""


def _fly_interpreted(mission: str, controller: str, duration_s: float) -> tuple[bool, np.ndarray]:
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", _FLY, mission, controller, str(duration_s)],
                         cwd=REPO, env=env, capture_output=True, text=True, timeout=300,
                         check=True)
    data = json.loads(out.stdout)
    return bool(data["compiled"]), np.array(data["rows"])


_FUNCTIONS = ("scheme_tick", "measurement_ok", "hsmo_step", "eso_step", "observer_step",
              "ccntsm_compute", "cndi_compute", "guard_gain", "lie_terms", "lie_constants",
              "lateral_law", "bank_law", "wrap_pi", "shaper_axis_step")


def test_the_compiled_path_is_in_use() -> None:
    """numba's JIT, or the native module (autopilot/aot/native.py) when the cache holds it."""
    assert kernel.COMPILED in ("jit", "native"), "numba is a dependency: pip install -e ."
    assert kernel.JIT_AVAILABLE
    for name in _FUNCTIONS:
        fn = getattr(kernel, name)
        if kernel.COMPILED == "jit":
            assert hasattr(fn, "py_func"), f"{name} is not a numba dispatcher"
        else:
            assert fn is getattr(kernel._NATIVE, name), f"{name} is not the native function"
    # the flight calls these very functions, and a Flight has compiled them before it flies
    assert scheme_mod.scheme_tick is kernel.scheme_tick
    assert core_mod.lateral_law is kernel.lateral_law
    assert reference_mod.shaper_axis_step is kernel.shaper_axis_step
    Flight(load_mission(REPO / "missions" / "calm_steps.toml"), "ccntsm-hsmo")
    if kernel.COMPILED == "jit":
        dispatchers: tuple[Any, ...] = (kernel.scheme_tick, kernel.lateral_law,
                                        kernel.shaper_axis_step)
        for fn in dispatchers:
            assert fn.signatures, f"{fn.py_func.__name__} was not compiled by the warm-up"


def test_every_function_python_calls_is_exported_by_the_native_module() -> None:
    """The native module holds every compiled function that code outside the kernel imports
    from it or calls as ``kernel.<name>`` (the kernel's own helpers are compiled into them)."""
    from autopilot.tick import native

    exported = {name for mod, name, _ in native.EXPORTS if mod == "kernel"}
    assert exported == set(_FUNCTIONS)
    compiled = set(_all_compiled())
    used = set()
    for path in [*(REPO / "autopilot").rglob("*.py"), *(REPO / "benchmarks").glob("*.py"),
                 *(REPO / "tools").glob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module == "autopilot.tick.kernel":
                used |= {a.name for a in node.names}
            elif (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                  and node.value.id == "kernel"):
                used.add(node.attr)
    assert {"scheme_tick", "lateral_law", "shaper_axis_step"} <= used  # the scan sees them
    assert used & compiled <= exported, f"not exported: {(used & compiled) - exported}"


def _all_compiled() -> list[str]:
    """The names of kernel.py's functions under @_compile."""
    tree = ast.parse((REPO / "autopilot" / "tick" / "kernel.py").read_text())
    return [f.name for f in tree.body if isinstance(f, ast.FunctionDef)
            and any(isinstance(d, ast.Name) and d.id == "_compile" for d in f.decorator_list)]


def test_the_cache_key_follows_the_generated_lie_terms() -> None:
    """numba's cache of kernel.py is keyed on kernel.py alone: the hash line ties it to
    lie_generated.py, whose code scheme_tick compiles in."""
    src = (REPO / "autopilot" / "model" / "lie_generated.py").read_bytes()
    assert hashlib.sha256(src).hexdigest() == kernel.LIE_GENERATED_SHA256, (
        "run python tools/gen_lie.py (it rewrites the hash in kernel.py)")


@pytest.mark.parametrize(("mission", "controller", "duration_s"), [
    ("missions/paper.toml", "ccntsm-hsmo", 16.0),  # through the throttle fault at 15 s
    ("missions/paper.toml", "cndi-eso", 3.0),
    ("missions/calm_steps.toml", "ccntsm-hsmo", 8.0),  # the shaped altitude step at 5 s
])
def test_compiled_flight_equals_interpreted_flight(mission: str, controller: str,
                                                   duration_s: float) -> None:
    compiled_flag, interpreted = _fly_interpreted(mission, controller, duration_s)
    assert not compiled_flag, "NUMBA_DISABLE_JIT=1 should have left plain Python functions"
    ms = replace(load_mission(REPO / mission), duration_s=duration_s)
    compiled = np.array(fly(ms, controller, log_rate_hz=100.0).rows)
    assert compiled.shape == interpreted.shape
    assert compiled.shape[0] == round(duration_s * 100) + 1
    # JSON carries floats exactly (repr round-trips), so equality here is bit equality.
    np.testing.assert_array_equal(compiled, interpreted)


def test_lie_constants_are_the_aircraft_params_named_in_param_fields() -> None:
    """scheme_tick unpacks the airframe's constants from its parameter vector with
    lie_constants: each must be the AircraftParams value of that name (a swapped slot, e.g.
    the chord read from the propeller area's, flew every mission within its bounds)."""
    from autopilot.controllers.paper.scheme import default_config, scheme_params
    from autopilot.model.lie_generated import PARAM_FIELDS
    from autopilot.model.params import params_for

    p = params_for("printed")
    for name in ("ccntsm-hsmo", "cndi-eso"):
        got = kernel.lie_constants(scheme_params(name, p, default_config(), 0.001))
        want = tuple(float(getattr(p, f)) for f in PARAM_FIELDS)
        assert len(set(want)) == len(want)  # distinct values: a swap cannot go unseen
        assert dict(zip(PARAM_FIELDS, got, strict=True)) == dict(zip(PARAM_FIELDS, want,
                                                                     strict=True))
