"""The campaign's own files in its ``--out`` folder: written whole or not at all, and listed.

Every file the campaign writes is replaced atomically (:func:`atomic_write`: a temporary
file beside it, flushed and fsynced, then ``os.replace``), so a kill — of the campaign, a
worker or the machine — leaves the old file or the new one, never half of one.  The only
file written piecewise is the journal ``runs.jsonl``, one line a run (see ``run.py``).

``campaign.json``'s ``files`` is the manifest: every path (relative to the folder) the
campaign has written there.  A path is listed *before* its file is written, so a kill
mid-report leaves nothing unlisted.  A later run or report removes those of its listed
*report* files (:data:`REPORT_FILES`, ``worst/…``, ``fig_…``) that it does not write again
(the worst runs of an earlier, larger run; figures after ``--no-plots``) and never touches
a file the manifest does not list: another tool's notes, folders and files stay.  Results
(``runs.*``, ``rows/…``, ``timing.json``, ``campaign.json``) are never removed.

A ``campaign.json`` written before the manifest existed has no ``files``: its folder's
files are then recognised by the names this campaign has always given them
(:func:`legacy_files`).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from autopilot.output.campaign.spec import CampaignError

MANIFEST = "campaign.json"
#: The report's fixed files (besides worst/NAME-sNNNNN.toml and the fig_*.png figures).
REPORT_FILES = ("summary.json", "report.md")
#: Every figure a report may draw.
FIGURES = ("fig_cdf.png", "fig_outcome_vs_params.png", "fig_top2.png")
#: The results' fixed files.
RESULT_FILES = (MANIFEST, "runs.jsonl", "runs.parquet", "timing.json")


def atomic_write(path: Path, data: bytes) -> None:
    """Replace ``path`` by ``data`` whole: a reader (or a kill at any instant) sees the old
    content or the new, never a part.  The temporary file is ``.NAME.tmp`` beside it."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with tmp.open("wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    fsync_dir(path.parent)


def atomic_write_text(path: Path, text: str) -> None:
    """:func:`atomic_write` of UTF-8 text."""
    atomic_write(path, text.encode("utf-8"))


def fsync_dir(folder: Path) -> None:
    """Make a rename or a new file in ``folder`` durable (a no-op where folders cannot be
    opened, as on Windows)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        with contextlib.suppress(OSError):
            os.fsync(fd)
    finally:
        os.close(fd)


def read_manifest(out: Path) -> dict[str, Any] | None:
    """``out/campaign.json`` as a dict (None if there is none).

    Raises :class:`CampaignError` naming the file if it is not a JSON object.
    """
    path = out / MANIFEST
    if not path.is_file():
        return None
    try:
        m = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise CampaignError(f"{path} is not readable JSON ({exc}); nothing was changed: "
                            "move it away to start the folder afresh") from None
    if not isinstance(m, dict) or not isinstance(m.get("files", []), list):
        raise CampaignError(f"{path} is not a campaign manifest (a JSON object whose "
                            "'files' is a list); nothing was changed")
    return m


_WORST = re.compile(r"worst/(?P<name>[^/]+)-s\d{5,}\.toml")
_ROWS = re.compile(r"rows/s\d{5,}-[^/]+\.parquet")


def legacy_files(out: Path, name: str) -> set[str]:
    """The files a campaign named ``name`` wrote in ``out`` before campaign.json listed them:
    those of its fixed names, ``worst/NAME-sNNNNN.toml`` and ``rows/sNNNNN-C.parquet``."""
    found = {f for f in (*RESULT_FILES, *REPORT_FILES, *FIGURES) if (out / f).is_file()}
    for sub, pat in (("worst", _WORST), ("rows", _ROWS)):
        if (out / sub).is_dir():
            for p in (out / sub).iterdir():
                rel = f"{sub}/{p.name}"
                m = pat.fullmatch(rel)
                if p.is_file() and m and (sub != "worst" or m["name"] == name):
                    found.add(rel)
    return found


def owned_files(out: Path, manifest: dict[str, Any] | None) -> set[str]:
    """The paths (relative to ``out``) the campaign's manifest says are its own."""
    if manifest is None:
        return set()
    if "files" not in manifest:
        return legacy_files(out, str(manifest.get("name", "")))
    return {str(f) for f in manifest["files"]}


def is_report_file(rel: str) -> bool:
    """Whether ``rel`` is one of a report's files (which a later report may remove)."""
    return rel in REPORT_FILES or rel in FIGURES or bool(_WORST.fullmatch(rel))


class Owned:
    """The manifest of ``out``, kept on disk as it changes (see the module docstring)."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.manifest = read_manifest(out) or {}
        self.files = owned_files(out, self.manifest or None)

    def save(self, manifest: dict[str, Any] | None = None) -> None:
        """Write campaign.json (``manifest``'s keys replacing its own, if given), ``files``
        sorted."""
        if manifest is not None:
            self.manifest = {k: v for k, v in manifest.items() if k != "files"}
        self.files.add(MANIFEST)
        self.manifest["files"] = sorted(self.files)
        self.out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.out / MANIFEST, json.dumps(self.manifest, indent=2) + "\n")

    def claim(self, rels: Iterable[str]) -> None:
        """List ``rels`` (before they are written)."""
        new = set(rels) - self.files
        if new or "files" not in self.manifest:
            self.files |= new
            self.save()

    def release(self, rels: Iterable[str]) -> list[str]:
        """Remove the listed files of ``rels`` from the folder and the list; those removed."""
        gone = []
        for rel in sorted(set(rels) & self.files):
            path = self.out / rel
            if path.is_file() or path.is_symlink():
                path.unlink()
                gone.append(rel)
            self.files.discard(rel)
        self.save()
        return gone


__all__ = ["FIGURES", "MANIFEST", "REPORT_FILES", "RESULT_FILES", "Owned", "atomic_write",
           "atomic_write_text", "is_report_file", "legacy_files", "owned_files",
           "read_manifest"]
