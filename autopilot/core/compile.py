"""The switch between compiled and interpreted per-tick code, and the per-user cache that
compiled artefacts live in.

The policy (why a native module, when it is built, what the key covers) is written down in
``docs/design/compiled.md``.  This module reads the environment only; it imports nothing of
flywing and does not import numba.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
from pathlib import Path

#: The extension module's name (its ``PyInit_``); the file name carries the key.
MODULE_NAME = "flywing_native"
ENV_SWITCH = "FLYWING_NATIVE"
ENV_CACHE_DIR = "FLYWING_CACHE_DIR"


def switch() -> str:
    """'off', 'nobuild' or 'auto', from ``FLYWING_NATIVE`` and ``NUMBA_DISABLE_JIT``:
    'off' never loads or builds the native module (numba's JIT, or the interpreted path
    under ``NUMBA_DISABLE_JIT=1``); 'nobuild' loads it if present and never starts a build
    (the test suite: its processes must not start compilers); 'auto' loads it, and builds it
    once in the background after a run that flew without it."""
    if os.environ.get("NUMBA_DISABLE_JIT", "0").strip() not in ("", "0"):
        return "off"  # the interpreted path stays exactly as it was
    v = os.environ.get(ENV_SWITCH, "").strip().lower()
    if v in ("0", "off", "no", "false"):
        return "off"
    if v == "nobuild":
        return "nobuild"
    return "auto"


def cache_dir() -> Path:
    """Where compiled artefacts live (not created here): ``$FLYWING_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/flywing``, else ``~/.cache/flywing``."""
    d = os.environ.get(ENV_CACHE_DIR)
    if d:
        return Path(d)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "flywing"


def key_of(sources: dict[str, bytes], versions: tuple[str, ...]) -> str:
    """SHA-256 (hex) of the sources (name → contents) and the version strings."""
    h = hashlib.sha256()
    for name, text in sources.items():
        h.update(name.encode() + b"\0" + hashlib.sha256(text).digest())
    for part in versions:
        h.update(b"\0" + part.encode())
    return h.hexdigest()


def package_version(name: str, version_file: str = "_version.py") -> str:
    """A digest of the package's version file (numba's and llvmlite's ``_version.py`` hold the
    release and its git revision), found without importing the package — importing numba is
    what a start on the native module avoids, and ``importlib.metadata`` costs ~0.05–0.2 s of
    imports."""
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.origin:
        return f"{name} absent"
    try:
        text = (Path(spec.origin).parent / version_file).read_bytes()
    except OSError:
        return f"{name} at {spec.origin}"  # no version file: its location at least
    return f"{name} {hashlib.sha256(text).hexdigest()}"
