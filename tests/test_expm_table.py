"""The stored matrix exponentials (autopilot/control/_expm_table.py) are scipy's, bit for
bit, and current: every shipped mission's flights find theirs in the table."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy.linalg import expm as scipy_expm

from autopilot.control import expm as expm_mod
from autopilot.control._expm_table import ENTRIES

REPO = Path(__file__).resolve().parents[1]


def _floats(values: tuple[str, ...], shape: tuple[int, ...]) -> np.ndarray:
    return np.array([float.fromhex(v) for v in values]).reshape(shape)


def test_every_entry_is_scipys_result_bit_for_bit() -> None:
    assert ENTRIES, "the table is empty: run python tools/gen_expm_table.py"
    for shape, given, result in ENTRIES:
        a = _floats(given, shape)
        want = scipy_expm(a)
        got = expm_mod.expm(a)
        assert got.tobytes() == want.tobytes()
        assert _floats(result, shape).tobytes() == want.tobytes()


def test_an_input_not_in_the_table_is_computed_by_scipy() -> None:
    a = np.array([[0.0, 1.0], [-2.0, -0.3]]) * 0.01
    n = len(expm_mod.misses)
    got = expm_mod.expm(a)
    assert got.tobytes() == scipy_expm(a).tobytes()
    assert len(expm_mod.misses) == n + 1 and expm_mod.misses[-1].tobytes() == a.tobytes()
    # a held input one ulp off is not a hit either
    shape, given, _ = ENTRIES[0]
    b = _floats(given, shape)
    b[0, 0] = np.nextafter(b[0, 0], 1.0)
    assert expm_mod.expm(b).tobytes() == scipy_expm(b).tobytes()
    assert len(expm_mod.misses) == n + 2


def test_the_table_is_current_for_every_mission_and_controller() -> None:
    out = subprocess.run([sys.executable, "tools/gen_expm_table.py", "--check"], cwd=REPO,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
