"""Campaigns that survive their machines (issue 31, item 7): a Dask worker SIGKILLed
mid-campaign, the campaign process itself SIGKILLed and ``--resume``d, a re-run into an
existing ``--out`` (its own stale files go, nobody else's), and results files damaged by a
kill mid-write (repaired from what is whole, or refused naming the file and the fault).

Each test waits on the event it means (a row in ``runs.jsonl``), never on the clock, and
compares with the tiny campaign of ``tests/test_campaign.py`` flown once, undisturbed.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import psutil
import pytest
from test_campaign import BIN, WAIT_S, _assert_same_rows, _rows, _tiny

from autopilot.app.cli import main
from autopilot.output.campaign.files import FIGURES
from autopilot.output.campaign.run import CampaignRun, local_cluster, run_campaign, write_parquet
from autopilot.output.campaign.spec import load_campaign

#: runs.parquet has no wall-clock column: the timing is all in timing.json, whose keys that
#: depend on the machine or on how the campaign was interrupted are these (not compared).
WALL_CLOCK_KEYS = ("wall_s", "runs_per_min", "flown", "reused", "workers")
#: Runs of the tiny campaign: 3 samples × 2 controllers.
N_RUNS = 6


def _flywing(*args: str | Path) -> list[str]:
    return [str(BIN / "flywing"), "campaign", *(str(a) for a in args)]


def _whole_rows(journal: Path) -> list[tuple[int, str]]:
    """The (sample, controller) of every line of the journal that is a whole JSON row."""
    if not journal.is_file():
        return []
    keys = []
    for line in journal.read_bytes().split(b"\n"):
        try:
            r = json.loads(line)
        except ValueError:
            continue
        keys.append((int(r["sample"]), str(r["controller"])))
    return keys


def _wait_rows(journal: Path, n: int, running: Callable[[], bool]) -> int:
    """Wait until ``journal`` holds ``n`` whole rows (failing if the campaign stops first);
    how many it holds."""
    t0 = time.monotonic()
    while (k := len(_whole_rows(journal))) < n:
        assert running(), f"the campaign ended before {n} rows were in {journal}"
        assert time.monotonic() - t0 < WAIT_S, f"no {n} rows in {journal} after {WAIT_S} s"
        time.sleep(0.05)
    return k


def _files(out: Path) -> set[str]:
    return {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}


def _how_pictures_differ(a: Path, b: Path) -> str:
    """What differs between two PNGs whose bytes differ: their sizes, or how many pixels and
    where (so that a rare difference says whether it is the encoding, a line or the text)."""
    from PIL import Image

    ia, ib = (np.asarray(Image.open(p).convert("RGBA")) for p in (a, b))
    if ia.shape != ib.shape:
        return f"{a.name} is {ia.shape[1]}×{ia.shape[0]} px, {b} is {ib.shape[1]}×{ib.shape[0]}"
    rows, cols = np.nonzero((ia != ib).any(axis=2))
    if rows.size == 0:
        return "same pixels, other bytes (the PNG encoding or its metadata)"
    return (f"{rows.size} of {ia.shape[0] * ia.shape[1]} pixels, in x {cols.min()}–{cols.max()}"
            f", y {rows.min()}–{rows.max()} (both kept: {a}, {b})")


def _assert_same_results(out: Path, ref: Path) -> None:
    """``out``'s results and report equal ``ref``'s: runs.parquet on every column, sorted by
    run; summary.json and report.md byte for byte but for the folder's own name (in the
    worst runs' commands); the figures byte for byte; timing.json but for
    :data:`WALL_CLOCK_KEYS`."""
    def by_run(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
        return sorted(rows, key=lambda r: (r["sample"], r["controller"]))

    _assert_same_rows(by_run(_rows(out)), by_run(_rows(ref)))
    assert {f for f in _files(out) if f != "runs.jsonl"} == \
        {f for f in _files(ref) if f != "runs.jsonl"}
    for f in ("summary.json", "report.md"):
        a = (out / f).read_text(encoding="utf-8").replace(str(out), "OUT")
        b = (ref / f).read_text(encoding="utf-8").replace(str(ref), "OUT")
        assert a == b, f"{f} differs"
    for f in FIGURES:
        assert (out / f).read_bytes() == (ref / f).read_bytes(), \
            f"{f} differs: {_how_pictures_differ(out / f, ref / f)}"
    ta, tb = (json.loads((d / "timing.json").read_text()) for d in (out, ref))
    assert {k: v for k, v in ta.items() if k not in WALL_CLOCK_KEYS} == \
        {k: v for k, v in tb.items() if k not in WALL_CLOCK_KEYS}


def _assert_each_run_once(out: Path) -> None:
    """Every run of the campaign is exactly once in runs.parquet, and once in the journal,
    every line of which is a whole row."""
    want = sorted((i, c) for i in range(3) for c in ("ccntsm-hsmo", "tecs"))
    assert sorted((r["sample"], r["controller"]) for r in _rows(out)) == want
    lines = (out / "runs.jsonl").read_bytes().split(b"\n")
    assert lines[-1] == b"" and len(lines) - 1 == N_RUNS, lines
    assert sorted(_whole_rows(out / "runs.jsonl")) == want


def _taken_back(dask_scheduler: Any, keys: list[str]) -> list[str]:
    """(Run on the scheduler) those of ``keys`` whose task went from processing back to
    released — its worker was lost while it ran — and later finished."""
    out = []
    for k in keys:
        moves = [(s[1], s[2]) for s in dask_scheduler.story(k)]
        if ("processing", "released") in moves and ("processing", "memory") in moves:
            out.append(k)
    return out


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(the campaign file, the folder of its run) the tiny campaign flown undisturbed by
    ``flywing campaign`` on one worker, with its report and figures."""
    d = tmp_path_factory.mktemp("uninterrupted")
    camp_path = _tiny(d)
    out = d / "out"
    proc = subprocess.run(_flywing(camp_path, "--out", out, "--workers", "1"), cwd=d,
                          capture_output=True, text=True, timeout=WAIT_S)
    assert proc.returncode == 0, proc.stderr
    assert f"{N_RUNS} runs flown (0 already in" in proc.stdout
    return camp_path, out


def test_a_worker_killed_mid_campaign_loses_and_repeats_nothing(
        uninterrupted: tuple[Path, Path], tmp_path: Path) -> None:
    """A worker of a local cluster (processes, under nannies) is SIGKILLed while it flies,
    after the first row is written: the campaign completes, every run once, and its
    results are the undisturbed run's."""
    from distributed import Client

    camp_path, ref = uninterrupted
    camp = load_campaign(camp_path)
    out = tmp_path / "w"
    done: list[CampaignRun | BaseException] = []

    def fly() -> None:
        try:
            done.append(run_campaign(camp, out, scheduler=cluster.scheduler_address))
        except BaseException as exc:  # (reported by the assertion below)
            done.append(exc)

    with local_cluster(2) as cluster, Client(cluster) as client:
        t = threading.Thread(target=fly, daemon=True)
        t.start()
        _wait_rows(out / "runs.jsonl", 1, t.is_alive)
        pids = client.run(os.getpid)
        busy = [(w, keys) for w, keys in client.processing().items() if keys]
        assert busy, "no worker holds a run after the first row: nothing left to kill"
        victim, held = busy[0]
        on_disk = len(_whole_rows(out / "runs.jsonl"))
        os.kill(pids[victim], signal.SIGKILL)
        t.join(WAIT_S)
        assert not t.is_alive(), f"the campaign did not finish in {WAIT_S} s after the kill"
        assert pids[victim] not in client.run(os.getpid).values()  # it was killed
        # a run it held was taken from it (processing -> released) and flown again
        retaken = client.run_on_scheduler(_taken_back, keys=list(held))
        assert retaken, f"none of {held} was running on the killed worker"
    assert on_disk < N_RUNS  # mid-campaign
    res = done[0]
    assert isinstance(res, CampaignRun), res
    assert (res.flown, res.reused, res.failed) == (N_RUNS, 0, [])
    _assert_each_run_once(out)
    _assert_same_rows(_rows(out), _rows(ref))


def test_a_killed_campaign_resumes_to_the_uninterrupted_results(
        uninterrupted: tuple[Path, Path], tmp_path: Path) -> None:
    """``flywing campaign`` SIGKILLed after 2 of its 6 runs are on disk: its cluster goes
    with it, ``--resume`` flies exactly the runs the journal lacks, and the results, report
    and figures equal the undisturbed run's."""
    camp_path, ref = uninterrupted
    out = tmp_path / "k"
    proc = subprocess.Popen(_flywing(camp_path, "--out", out, "--workers", "1"),
                            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    kids: list[psutil.Process] = []
    try:
        _wait_rows(out / "runs.jsonl", 2, lambda: proc.poll() is None)
        kids = psutil.Process(proc.pid).children(recursive=True)
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=WAIT_S) == -signal.SIGKILL
        # its workers die with it: none flies on into the folder
        _, alive = psutil.wait_procs(kids, timeout=WAIT_S)
        assert not alive, alive
    finally:
        for p in [proc, *kids]:
            with contextlib.suppress(ProcessLookupError, psutil.NoSuchProcess):
                p.kill()
        proc.wait(timeout=WAIT_S)
    k = len(_whole_rows(out / "runs.jsonl"))
    assert 2 <= k < N_RUNS, k
    res = subprocess.run(_flywing(camp_path, "--out", out, "--workers", "1", "--resume"),
                         cwd=tmp_path, capture_output=True, text=True, timeout=WAIT_S)
    assert res.returncode == 0, res.stderr
    assert f"{N_RUNS - k} runs flown ({k} already in {out})" in res.stdout, res.stdout
    timing = json.loads((out / "timing.json").read_text())
    assert (timing["flown"], timing["reused"]) == (N_RUNS - k, k)
    _assert_each_run_once(out)
    _assert_same_results(out, ref)


def _other_tools_files(out: Path) -> dict[str, bytes]:
    """Files another tool (or the user) put in a campaign's folder, written there."""
    others = {"notes.txt": b"my notes\n", "mine/data.csv": b"a,b\n1,2\n",
              "worst/notes.toml": b"# mine\n", "fig_mine.png": b"not a figure",
              # named as the campaign names a worst run, but not the campaign's
              "worst/tiny-s00007.toml": b"# a mission of my own\n"}
    for rel, data in others.items():
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_bytes(data)
    return others


def _manifest(out: Path) -> set[str]:
    return set(json.loads((out / "campaign.json").read_text())["files"])


@pytest.mark.parametrize("how", ["resume", "afresh"])
def test_a_rerun_removes_its_own_stale_files_and_no_one_elses(
        uninterrupted: tuple[Path, Path], tmp_path: Path, how: str,
        capsys: pytest.CaptureFixture[str]) -> None:
    """A finished 3-sample campaign's folder, with other tools' files in it, flown again
    with 1 sample and no plots (``--resume``, or afresh once its results are removed): the
    worst-run files and figures of the first run are gone, every file the manifest lists
    is there, and nothing else in the folder changed."""
    camp_path, ref = uninterrupted
    out = tmp_path / "c"
    shutil.copytree(ref, out)
    others = _other_tools_files(out)
    first = _manifest(out)
    assert first == _files(ref)  # the manifest lists what the first run wrote
    old_worst = {f for f in first if f.startswith("worst/")}
    if how == "afresh":  # the user's way to fly it again into the same folder
        (out / "runs.parquet").unlink()
        (out / "runs.jsonl").unlink()
    args = ["campaign", str(camp_path), "--out", str(out), "--runs", "1", "--no-plots",
            "--workers", "1"]
    assert main([*args, "--resume"] if how == "resume" else args) == 0
    capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    new_worst = {f"worst/tiny-s{w['sample']:05d}.toml" for w in summary["worst"]}
    assert new_worst != old_worst  # (the case this test is about)
    owned = _manifest(out)
    assert {f for f in owned if f.startswith("worst/")} == new_worst
    assert not owned & set(FIGURES)
    assert _files(out) == owned | set(others)
    for rel, data in others.items():
        assert (out / rel).read_bytes() == data, rel
    assert "fig_" not in (out / "report.md").read_text()
    assert len(_rows(out)) == 2


def test_a_rerun_into_a_folder_of_an_older_flywing_knows_its_files(
        uninterrupted: tuple[Path, Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """A campaign.json without a manifest (written before it had one): the campaign's files
    are known by the names it gives them; the stale worst run and figures go, another
    tool's files stay, and the folder has a manifest afterwards."""
    camp_path, ref = uninterrupted
    out = tmp_path / "legacy"
    shutil.copytree(ref, out)
    m = json.loads((out / "campaign.json").read_text())
    del m["files"]
    (out / "campaign.json").write_text(json.dumps(m))
    others = {"notes.txt": b"my notes\n", "worst/notes.toml": b"# mine\n"}
    for rel, data in others.items():
        (out / rel).write_bytes(data)
    assert main(["campaign", str(camp_path), "--out", str(out), "--runs", "1", "--no-plots",
                 "--resume"]) == 0
    capsys.readouterr()
    owned = _manifest(out)
    assert _files(out) == owned | set(others)
    assert not owned & set(FIGURES) and "worst/tiny-s00001.toml" not in owned
    for rel, data in others.items():
        assert (out / rel).read_bytes() == data, rel


def test_a_journal_line_cut_by_a_kill_is_dropped_and_flown_again(
        uninterrupted: tuple[Path, Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """The state a kill mid-line leaves: runs.parquet with the first 2 rows, the journal with
    them and a third line cut short.  --resume says so, cuts the partial line off (before,
    the next row was appended to it, and one garbled line held both), flies the 4 missing
    runs, and the results equal the undisturbed run's."""
    camp_path, ref = uninterrupted
    camp = load_campaign(camp_path)
    out = tmp_path / "cut"
    shutil.copytree(ref, out)
    lines = (out / "runs.jsonl").read_bytes().split(b"\n")
    (out / "runs.jsonl").write_bytes(b"\n".join(lines[:2]) + b"\n" + lines[2][:40])
    write_parquet(out / "runs.parquet", camp, [json.loads(x) for x in lines[:2]])
    assert main(["campaign", str(camp_path), "--out", str(out), "--workers", "1",
                 "--resume"]) == 0
    cap = capsys.readouterr()
    assert f"{out / 'runs.jsonl'}: its last line (40 bytes) was cut short" in cap.err
    assert f"4 runs flown (2 already in {out})" in cap.out
    _assert_each_run_once(out)
    _assert_same_results(out, ref)


def test_a_journal_whose_last_row_lost_only_its_newline_keeps_the_row(
        uninterrupted: tuple[Path, Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """A kill between a row and its newline: the row is whole, so it is kept, the newline is
    added before anything more is appended, and nothing is flown again."""
    camp_path, ref = uninterrupted
    out = tmp_path / "nl"
    shutil.copytree(ref, out)
    (out / "runs.jsonl").write_bytes((out / "runs.jsonl").read_bytes().rstrip(b"\n"))
    assert main(["campaign", str(camp_path), "--out", str(out), "--resume"]) == 0
    cap = capsys.readouterr()
    assert f"{out / 'runs.jsonl'}: its last row had no newline: added" in cap.err
    assert f"0 runs flown ({N_RUNS} already in {out})" in cap.out
    _assert_each_run_once(out)


def _cut_parquet(out: Path) -> None:
    data = (out / "runs.parquet").read_bytes()
    (out / "runs.parquet").write_bytes(data[: len(data) // 2])


def _garble_journal_line_2(out: Path) -> None:
    lines = (out / "runs.jsonl").read_bytes().split(b"\n")
    lines[1] = lines[1][:30] + b"\x00\x00" + lines[1][30:]
    (out / "runs.jsonl").write_bytes(b"\n".join(lines))


def _drop_a_column_of_line_1(out: Path) -> None:
    lines = (out / "runs.jsonl").read_bytes().split(b"\n")
    row = json.loads(lines[0])
    del row["e_h_max_m"]
    lines[0] = json.dumps(row).encode()
    (out / "runs.jsonl").write_bytes(b"\n".join(lines))


def _cut_manifest(out: Path) -> None:
    data = (out / "campaign.json").read_bytes()
    (out / "campaign.json").write_bytes(data[: len(data) // 2])


@pytest.mark.parametrize(("damage", "file", "needles"), [
    (_cut_parquet, "runs.parquet", ["is not a readable Parquet file", "move it away"]),
    (_garble_journal_line_2, "runs.jsonl", [", line 2: not a JSON row", "move the file away"]),
    (_drop_a_column_of_line_1, "runs.jsonl", [", line 1: a row without e_h_max_m"]),
    (_cut_manifest, "campaign.json", ["is not readable JSON", "move it away"]),
])
@pytest.mark.parametrize("command", [["--resume", "--workers", "1"], ["--replay-worst"]])
def test_a_damaged_results_file_is_refused_naming_it(
        uninterrupted: tuple[Path, Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str], damage: Callable[[Path], None], file: str,
        needles: list[str], command: list[str]) -> None:
    """A file damaged other than by a kill mid-line (which only cuts the journal's last
    line, and the campaign writes every other file whole): --resume and --replay-worst
    refuse it with one line naming the file and what is wrong, and change nothing."""
    camp_path, ref = uninterrupted
    out = tmp_path / "bad"
    shutil.copytree(ref, out)
    damage(out)
    before = {f: (out / f).read_bytes() for f in _files(out)}
    assert main(["campaign", str(camp_path), "--out", str(out), *command]) == 2
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("flywing: ")]
    assert len(errors) == 1 and "Traceback" not in err, err
    if "--replay-worst" in command and file == "campaign.json":  # (replay.py's own words)
        needles = [f"--replay-worst: {out}'s campaign.json or summary.json is unreadable"]
    else:
        assert errors[0].startswith(f"flywing: {out / file}"), errors[0]
    for n in needles:
        assert n in errors[0], errors[0]
    assert {f: (out / f).read_bytes() for f in _files(out)} == before


def test_a_write_killed_before_its_rename_leaves_the_old_file_whole(
        uninterrupted: tuple[Path, Path], tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """runs.parquet is replaced whole: a writer stopped after writing its temporary file and
    before the rename (as a kill there would) leaves the previous runs.parquet intact."""
    import autopilot.output.campaign.files as files

    camp_path, ref = uninterrupted
    camp = load_campaign(camp_path)
    out = tmp_path / "atomic"
    shutil.copytree(ref, out)
    before = (out / "runs.parquet").read_bytes()

    def killed(src: Any, dst: Any) -> None:
        raise KeyboardInterrupt  # (stands in for the kill)

    monkeypatch.setattr(files.os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        write_parquet(out / "runs.parquet", camp, _rows(ref)[:1])
    monkeypatch.undo()
    assert (out / "runs.parquet").read_bytes() == before
    assert _files(out) == _files(ref)  # and its temporary file is gone

