"""The documentation generated from the code says what the code declares (parameters and
logged signals); run ``python tools/gen_docs.py`` after changing a declaration."""

from __future__ import annotations

from pathlib import Path

import pytest

from autopilot import controllers
from autopilot.app.docs import generated_files
from autopilot.core.parameters import ENVELOPE_PARAMS


@pytest.mark.parametrize("path", list(generated_files()), ids=lambda p: p.name)
def test_generated_docs_are_current(path: Path) -> None:
    want = generated_files()[path]
    have = path.read_text(encoding="utf-8")
    assert have == want, f"{path.name} has drifted from the code: run python tools/gen_docs.py"


def test_every_parameter_and_its_range_is_in_the_docs() -> None:
    doc = next(t for p, t in generated_files().items() if p.name == "parameters.md")
    for name in controllers.names():
        for p in controllers.get(name).parameters:
            assert f"| `{p.name}` | " in doc and p.range_text in doc
    for p in ENVELOPE_PARAMS:
        assert f"| `{p.name}` | " in doc
