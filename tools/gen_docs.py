"""Regenerate the documentation generated from the code: docs/parameters.md, docs/signals.md
and the parameter tables in README.md (``python tools/gen_docs.py``)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot.app.docs import generated_files


def main() -> int:
    for path, text in generated_files().items():
        old = path.read_text(encoding="utf-8") if path.exists() else None
        if old != text:
            path.write_text(text, encoding="utf-8")
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
