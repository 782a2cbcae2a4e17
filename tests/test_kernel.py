"""The compiled kernel (autopilot/control/kernel.py) against the same source run interpreted.

numba compiles the per-tick functions; with NUMBA_DISABLE_JIT=1 the very same
Python source runs in CPython.  Flying a mission both ways must give the same
flight — bit for bit, since the kernel keeps IEEE arithmetic (no fast-math)
and the operations' order — and the compiled path must really be the one in use
(a silent fallback to Python would cost ~8× the tick, not correctness).
"""

from __future__ import annotations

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

import autopilot.control.reference as reference_mod
import autopilot.control.scheme as scheme_mod
import autopilot.core as core_mod
from autopilot.control import kernel
from autopilot.mission import load_mission
from autopilot.runner import Flight, fly

REPO = Path(__file__).resolve().parents[1]

_FLY = """
import json, sys
from dataclasses import replace
import autopilot.control.reference as reference_mod
import autopilot.control.scheme as scheme_mod
import autopilot.core as core_mod
from autopilot.control import kernel
from autopilot.mission import load_mission
from autopilot.runner import Flight, fly
ms = replace(load_mission(sys.argv[1]), duration_s=float(sys.argv[3]))
r = fly(ms, sys.argv[2], log_rate_hz=100.0)
print(json.dumps({"compiled": hasattr(kernel.scheme_tick, "py_func"),
                  "rows": [list(row) for row in r.rows]}))
"""


def _fly_interpreted(mission: str, controller: str, duration_s: float) -> tuple[bool, np.ndarray]:
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", _FLY, mission, controller, str(duration_s)],
                         cwd=REPO, env=env, capture_output=True, text=True, timeout=300,
                         check=True)
    data = json.loads(out.stdout)
    return bool(data["compiled"]), np.array(data["rows"])


def test_the_compiled_path_is_in_use() -> None:
    assert kernel.JIT_AVAILABLE, "numba is a dependency: pip install -e ."
    for fn in (kernel.scheme_tick, kernel.hsmo_step, kernel.eso_step, kernel.ccntsm_compute,
               kernel.cndi_compute, kernel.guard_gain, kernel.lie_terms, kernel.lateral_law,
               kernel.shaper_axis_step):
        assert hasattr(fn, "py_func"), f"{fn} is not a numba dispatcher"
    # the flight calls these very dispatchers, and a Flight has compiled them before it flies
    assert scheme_mod.scheme_tick is kernel.scheme_tick
    assert core_mod.lateral_law is kernel.lateral_law
    assert reference_mod.shaper_axis_step is kernel.shaper_axis_step
    Flight(load_mission(REPO / "missions" / "calm_steps.toml"), "ccntsm-hsmo")
    dispatchers: tuple[Any, ...] = (kernel.scheme_tick, kernel.lateral_law,
                                    kernel.shaper_axis_step)
    for fn in dispatchers:
        assert fn.signatures, f"{fn.py_func.__name__} was not compiled by the warm-up"


def test_the_cache_key_follows_the_generated_lie_terms() -> None:
    """numba's cache of kernel.py is keyed on kernel.py alone: the hash line ties it to
    _lie_generated.py, whose code scheme_tick compiles in."""
    src = (REPO / "autopilot" / "control" / "_lie_generated.py").read_bytes()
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
