"""Checks of the paths a command will write, made before anything is written."""

from __future__ import annotations

import os
from pathlib import Path


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _folder_reason(path: Path) -> str | None:
    """Why no folder can be at ``path`` and written in (None: it can; nothing is created)."""
    if path.exists() and not path.is_dir():
        return f"{path} exists and is not a directory"
    base = _nearest_existing(path)
    if not base.is_dir():
        return f"{base} is not a directory"
    if not os.access(base, os.W_OK | os.X_OK):
        return f"{base} is not writable"
    return None


def dir_problem(label: str, path: Path) -> str | None:
    """None if ``path`` is a directory that exists or can be made and written, else why not,
    as ``"<label> <path>: <reason>"`` (nothing is created)."""
    reason = _folder_reason(path)
    if reason is None:
        return None
    return f"{label} {path}: {reason.removeprefix(f'{path} ')}"


def file_problem(label: str, path: Path) -> str | None:
    """None if a file can be written at ``path`` (its folder exists or can be made), else why,
    as ``"<label> <path>: <reason>"``."""
    if path.is_dir():
        return f"{label} {path}: is a directory, not a file"
    if path.exists() and not os.access(path, os.W_OK):
        return f"{label} {path}: exists and is not writable"
    reason = _folder_reason(path.parent)
    return None if reason is None else f"{label} {path}: {reason}"
