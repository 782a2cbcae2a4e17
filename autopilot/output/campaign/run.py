"""Fly a campaign on Dask: a ``LocalCluster`` of this machine's cores by default, or any
running scheduler by address — the same code path.

Each task is one (sample, controller): the sample's mission text, parsed by the worker as
``flywing fly`` parses a file, flown by :func:`autopilot.output.runner.fly` with no rows logged
(the online metrics give every number).  Its row is appended to ``DIR/runs.jsonl`` (one
line, flushed and fsynced) as soon as it arrives, and ``DIR/runs.parquet`` is replaced
atomically (at most every :data:`PARQUET_EVERY_S`, and at the end) sorted by sample and
controller, so a crash loses nothing that finished and the file does not depend on the
order in which runs complete.  A worker that dies takes only its running task with it: Dask
runs it again on another worker, and its row is written once.

``--resume`` flies only the rows missing from both files.  A kill mid-write can cut only
the journal's last line: ``--resume`` drops that part line (saying so) and flies its run
again; any other damage (a journal line that is not a row, a runs.parquet that does not
read, an unreadable campaign.json) is refused naming the file and the fault, before
anything is changed.  What the campaign writes in ``DIR`` is listed in campaign.json
(``files.py``).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import os
import time
import tomllib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from autopilot.output.campaign.files import RESULT_FILES, Owned, atomic_write
from autopilot.output.campaign.spec import Campaign, CampaignError

#: Least wall time between two rewrites of runs.parquet while the campaign runs (s).
PARQUET_EVERY_S = 1.0
#: The fixed columns of runs.parquet, in order (then settling per fault, then p_<name>).
BASE_COLUMNS = (
    ("sample", "int64"), ("controller", "string"), ("seed", "int64"), ("outcome", "string"),
    ("divergence_reason", "string"), ("divergence_time_s", "float64"),
    ("e_h_rms_m", "float64"), ("e_h_max_m", "float64"),
    ("e_v_rms_mps", "float64"), ("e_v_max_mps", "float64"),
    ("saturated_s", "float64"), ("longest_saturation_s", "float64"),
    ("elevator_tv_rad", "float64"), ("throttle_tv", "float64"),
    ("max_elevator_rate_radps", "float64"), ("max_throttle_rate_ps", "float64"),
    ("sim_time_s", "float64"),
)


@dataclass(frozen=True, slots=True)
class RunTask:
    """One (sample, controller) run, as plain data for a worker."""

    sample: int
    controller: str
    seed: int
    mission_text: str
    params: Mapping[str, Any] = field(default_factory=dict)
    #: Also log rows at this rate (Hz) to ``rows_dir`` (None: online metrics only).
    rows_hz: float | None = None
    rows_dir: str | None = None

    @property
    def key(self) -> str:
        """The task's name (the Dask key, unique in a campaign)."""
        return f"run-{self.sample:07d}-{self.controller}"


def n_faults(camp: Campaign) -> int:
    """The [[fault]] entries of the campaign's missions (each has its settling columns)."""
    return len(camp.base.get("fault", []))


def columns(camp: Campaign) -> list[tuple[str, str]]:
    """runs.parquet's columns and their Arrow types for this campaign."""
    cols = list(BASE_COLUMNS)
    for i in range(n_faults(camp)):
        cols += [(f"settle_h_fault{i}_s", "float64"), (f"settle_v_fault{i}_s", "float64")]
    for d in camp.dispersions:
        is_str = d.dist == "choice" and any(isinstance(v, str) for v in d.values)
        cols.append((f"p_{d.name}", "string" if is_str else "float64"))
    return cols


def _nan(x: float | None) -> float:
    """A figure for a float64 column: NaN for none."""
    return math.nan if x is None else x


def fly_run(task: RunTask, sinks: Sequence[Any] = ()) -> dict[str, Any]:
    """Fly one task in this process and return its row (a Dask task function); ``sinks``
    (a Rerun recording of a replay) see the flight as ``flywing fly``'s do."""
    from autopilot.mission.mission import parse_mission
    from autopilot.output.runner import fly

    raw = tomllib.loads(task.mission_text)
    mission = parse_mission(raw, Path(f"{raw['mission']['name']}.toml"))
    rows = None
    if task.rows_hz is not None and task.rows_dir is not None:
        rows = Path(task.rows_dir) / rows_name(task.sample, task.controller)
        rows.parent.mkdir(parents=True, exist_ok=True)
    r = fly(mission, task.controller, keep_rows=False, parquet_path=rows,
            log_rate_hz=task.rows_hz if rows is not None else None, sinks=sinks)
    met = r.metrics
    assert met is not None
    score = met.window(mission.score_from_s)
    row: dict[str, Any] = {
        "sample": task.sample, "controller": task.controller, "seed": task.seed,
        "outcome": r.status.value, "divergence_reason": r.divergence_cause or "",
        "divergence_time_s": r.divergence_time_s if r.diverged else math.nan,
        # (NaN where the scoring window holds no tick: the flight diverged before it)
        "e_h_rms_m": _nan(score.e_h_rms_m), "e_h_max_m": _nan(score.e_h_max_m),
        "e_v_rms_mps": _nan(score.e_v_rms_mps), "e_v_max_mps": _nan(score.e_v_max_mps),
        "saturated_s": r.saturated_s, "longest_saturation_s": r.longest_saturation_s,
        "elevator_tv_rad": met.tv_elevator_rad, "throttle_tv": met.tv_throttle,
        "max_elevator_rate_radps": met.max_elevator_rate_radps,
        "max_throttle_rate_ps": met.max_throttle_rate_ps, "sim_time_s": r.sim_time_s,
    }
    event_times = sorted({te for te, _ in mission.events()})
    for i, f in enumerate(raw.get("fault", [])):
        te = float(f["at_s"])
        later = [t for t in event_times if t > te]
        if te > r.sim_time_s or te > mission.duration_s:
            sh = sv = math.nan  # not reached
        else:
            w = met.window(te, later[0] if later else math.inf)
            sh = w.settling_h_s if w.settling_h_s is not None else math.inf
            sv = w.settling_v_s if w.settling_v_s is not None else math.inf
        row[f"settle_h_fault{i}_s"] = sh
        row[f"settle_v_fault{i}_s"] = sv
    for name, v in task.params.items():
        row[f"p_{name}"] = v if isinstance(v, str) else float(v)
    return row


def rows_name(sample: int, controller: str) -> str:
    """The name of one run's ``--rows`` file (in ``DIR/rows/``)."""
    return f"s{sample:05d}-{controller}.parquet"


def tasks_for(camp: Campaign, runs: int, rows_hz: float | None = None,
              rows_dir: Path | None = None) -> list[RunTask]:
    """Every (sample, controller) task of the first ``runs`` samples."""
    out = []
    where = str(rows_dir.absolute()) if rows_dir is not None else None
    for i in range(runs):
        s = camp.sample(i)
        text = camp.mission_text(s)
        out += [RunTask(i, c, s.seed, text, dict(s.params), rows_hz, where)
                for c in camp.controllers]
    return out


def _warm(dask_worker: Any = None) -> None:
    from autopilot.flight.loop import warm_up_kernel

    warm_up_kernel()


def _warm_plugin() -> Any:
    from distributed.diagnostics.plugin import WorkerPlugin

    class WarmKernel(WorkerPlugin):
        """Compiles (or loads) the control kernel once when a worker starts."""

        name = "flywing-warm-kernel"

        def setup(self, worker: Any) -> None:
            _warm()

    return WarmKernel()


@contextlib.contextmanager
def local_cluster(workers: int) -> Iterator[Any]:
    """A ``LocalCluster`` of ``workers`` single-threaded worker processes, each under a nanny
    (which starts a new worker if one dies), as a campaign without ``--scheduler`` flies on."""
    import dask
    from distributed import LocalCluster

    # Dask's statistical profiler samples every worker thread every 10 ms: a flight does
    # not need it (a cluster of your own keeps your configuration).  Each nanny hands its
    # worker the configuration it was started with.
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", scheduler_kwargs={"dashboard": False},
                               silence_logs=logging.CRITICAL)  # (shutdown heartbeat races)
    try:
        yield cluster
    finally:
        cluster.close()


@contextlib.contextmanager
def dask_client(workers: int | None, scheduler: str | None,
                timeout_s: float = 10.0) -> Iterator[Any]:
    """A Dask client: on ``scheduler`` (an address) if given, else on a new
    :func:`local_cluster` of ``workers`` worker processes (default: one a core)."""
    from distributed import Client

    from autopilot.output.batch import default_jobs

    for name in ("distributed", "tornado", "bokeh"):
        logging.getLogger(name).setLevel(logging.ERROR)
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=timeout_s)
        except Exception as exc:  # refused, timed out, or not an address at all
            why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise CampaignError(f"--scheduler {scheduler}: cannot connect ({why})") from exc
        try:
            yield client
        finally:
            client.close()
        return
    with local_cluster(workers or default_jobs(10**9)) as cluster:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()


def campaign_digest(camp: Campaign) -> str:
    """What must match for --resume: the campaign file, its base mission and the seed."""
    h = hashlib.sha256(camp.text.encode())
    h.update(camp.mission_path.read_bytes())
    h.update(str(camp.seed).encode())
    return h.hexdigest()


JOURNAL = "runs.jsonl"
RESULTS = "runs.parquet"


def _parse_row(line: bytes, cols: Sequence[tuple[str, str]] | None) -> dict[str, Any]:
    """One journal line as a row; raises ValueError saying what is wrong with it."""
    try:
        r = json.loads(line)
    except ValueError as exc:  # (UnicodeDecodeError is one)
        raise ValueError(f"not a JSON row ({exc})") from None
    if not isinstance(r, dict):
        raise ValueError(f"not a JSON object but {type(r).__name__}")
    names = [n for n, _ in cols] if cols is not None else ["sample", "controller"]
    missing = [n for n in names if n not in r]
    if missing:
        raise ValueError(f"a row without {', '.join(missing)}")
    if type(r["sample"]) is not int or not isinstance(r["controller"], str):
        raise ValueError(f"sample {r['sample']!r} / controller {r['controller']!r} are not "
                         "an integer and a name")
    return r


@dataclass
class Journal:
    """What ``runs.jsonl`` holds: its rows by key, and its end after the last whole line."""

    path: Path
    rows: dict[tuple[int, str], dict[str, Any]]
    #: Bytes up to and including the last newline (the whole lines).
    whole_bytes: int
    #: What follows the last newline: "" nothing, "row" a whole row without its newline
    #: (kept), "cut" a line cut short by a kill mid-write (dropped).
    tail: str
    tail_bytes: int

    def repair(self) -> str | None:
        """Make the file end with a whole line (before more are appended); what was done."""
        if self.tail == "row":
            with self.path.open("ab") as f:
                f.write(b"\n")
                f.flush()
                os.fsync(f.fileno())
            return f"{self.path}: its last row had no newline: added"
        if self.tail == "cut":
            os.truncate(self.path, self.whole_bytes)
            return (f"{self.path}: its last line ({self.tail_bytes} bytes) was cut short by a "
                    "kill mid-write: dropped, and that run is flown again")
        return None


def read_journal(path: Path, cols: Sequence[tuple[str, str]] | None = None) -> Journal:
    """Parse the journal (nothing is changed; see :meth:`Journal.repair`).

    A kill mid-write can cut only the last line, which is reported in ``tail``; any other
    line that is not a row (``cols``: every column, if given) raises :class:`CampaignError`
    naming the file, the line and what is wrong.
    """
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    rows: dict[tuple[int, str], dict[str, Any]] = {}
    for i, line in enumerate(data[:end].split(b"\n")[:-1], 1):
        if not line.strip():
            continue
        try:
            r = _parse_row(line, cols)
        except ValueError as exc:
            raise CampaignError(
                f"{path}, line {i}: {exc}. A kill cuts only a journal's last line, so "
                "something else changed this one; nothing was changed: move the file away "
                "and --resume keeps the rows of runs.parquet and flies the others again"
            ) from None
        rows[(int(r["sample"]), str(r["controller"]))] = r
    tail, n_tail = "", len(data) - end
    if n_tail:
        try:
            r = _parse_row(data[end:], cols)
        except ValueError:
            tail = "cut"
        else:
            tail = "row"
            rows[(int(r["sample"]), str(r["controller"]))] = r
    return Journal(path, rows, end, tail, n_tail)


def read_results_table(path: Path, camp: Campaign | None = None) -> list[dict[str, Any]]:
    """runs.parquet's rows; raises :class:`CampaignError` naming the file if it is not a
    readable Parquet file or (``camp`` given) has not the campaign's columns."""
    import pyarrow as pa
    import pyarrow.parquet as papq

    try:
        table = papq.read_table(path)
    except (OSError, ValueError, pa.ArrowException) as exc:
        raise CampaignError(
            f"{path} is not a readable Parquet file ({exc}); the campaign replaces it whole, "
            "so it was damaged after it was written. Nothing was changed: move it away and "
            "--resume rebuilds it from runs.jsonl, flying again any run the journal lacks"
        ) from None
    if camp is not None and table.schema.names != [n for n, _ in columns(camp)]:
        raise CampaignError(f"{path}'s columns are not this campaign's (it has "
                            f"{', '.join(table.schema.names)}); nothing was changed")
    return table.to_pylist()


def read_rows(out: Path, camp: Campaign | None = None
              ) -> dict[tuple[int, str], dict[str, Any]]:
    """The finished rows in ``out`` (runs.parquet and the runs.jsonl journal, whose line
    wins), by key; a journal line cut short by a kill is left out (its run is missing).

    Raises :class:`CampaignError` (naming the file and what is wrong) for a damaged file.
    """
    cols = columns(camp) if camp is not None else None
    rows: dict[tuple[int, str], dict[str, Any]] = {}
    pq = out / RESULTS
    if pq.is_file():
        for r in read_results_table(pq, camp):
            rows[(int(r["sample"]), str(r["controller"]))] = r
    journal = out / JOURNAL
    if journal.is_file():
        rows.update(read_journal(journal, cols).rows)
    return rows


def write_parquet(path: Path, camp: Campaign, rows: Sequence[Mapping[str, Any]]) -> None:
    """All ``rows``, sorted by (sample, controller order), atomically replacing ``path``."""
    import pyarrow as pa
    import pyarrow.parquet as papq

    order = {c: i for i, c in enumerate(camp.controllers)}
    rows = sorted(rows, key=lambda r: (int(r["sample"]), order.get(r["controller"], 99)))
    cols = columns(camp)
    schema = pa.schema([(n, getattr(pa, t)()) for n, t in cols])
    data = {n: [_cell(r.get(n), t) for r in rows] for n, t in cols}
    table = pa.Table.from_pydict(data, schema=schema)
    buf = pa.BufferOutputStream()
    papq.write_table(table, buf)
    atomic_write(path, buf.getvalue().to_pybytes())


def _cell(v: Any, t: str) -> Any:
    if t == "float64":
        return math.nan if v is None else float(v)
    if t == "int64":
        return int(v)
    return "" if v is None else str(v)


@dataclass
class CampaignRun:
    """What :func:`run_campaign` did."""

    rows: list[dict[str, Any]]
    flown: int
    reused: int
    failed: list[tuple[str, str]]
    wall_s: float
    workers: int
    #: What was found and repaired in ``out`` before flying (a journal line cut by a kill).
    notes: list[str] = field(default_factory=list)


def run_campaign(
    camp: Campaign,
    out: Path,
    runs: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    on_row: Callable[[int, int], None] | None = None,
    rows_hz: float | None = None,
) -> CampaignRun:
    """Fly ``camp`` (its first ``runs`` samples) into ``out``; see the module docstring.

    rows_hz: also write each run's rows at this rate to ``out/rows/sNNNNN-CONTROLLER.parquet``
    (written by the worker: on a cluster, ``out`` must be on a disk the workers share).

    on_row(done, total): called after each finished row (the progress bar).
    Raises :class:`CampaignError` for what the user must fix (before anything runs): another
    campaign's folder, results without ``resume``, a damaged results file.
    """
    n = runs if runs is not None else camp.runs
    digest = campaign_digest(camp)
    own = Owned(out)  # (raises for an unreadable campaign.json: nothing is changed)
    if resume:
        if not (out / "campaign.json").is_file():
            raise CampaignError(f"--resume: {out} holds no campaign (no campaign.json)")
        if own.manifest.get("digest") != digest:
            raise CampaignError(f"--resume: {out} holds another campaign (or another seed, "
                                "or its campaign or mission file changed)")
    elif (out / RESULTS).exists() or (out / JOURNAL).exists():
        raise CampaignError(f"{out} already holds campaign results: --resume to finish "
                            "them, or another --out")
    camp.check_samples(n)
    cols = columns(camp)
    done: dict[tuple[int, str], dict[str, Any]] = {}
    journal_state = None
    if resume:  # every file checked before anything is changed
        if (out / RESULTS).is_file():
            for r in read_results_table(out / RESULTS, camp):
                done[(int(r["sample"]), str(r["controller"]))] = r
        if (out / JOURNAL).is_file():
            journal_state = read_journal(out / JOURNAL, cols)
            done.update(journal_state.rows)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:  # nothing flown yet: nothing lost
        raise CampaignError(f"--out {out}: cannot create it: {err.strerror or err}") from err
    wanted = tasks_for(camp, n, rows_hz, out / "rows" if rows_hz is not None else None)
    todo = [t for t in wanted if (t.sample, t.controller) not in done]
    own.files |= {f for f in RESULT_FILES if f != "timing.json"}
    if rows_hz is not None:
        own.files |= {f"rows/{rows_name(t.sample, t.controller)}" for t in todo}
    own.save({"campaign": str(camp.path), "name": camp.name, "seed": camp.seed, "runs": n,
              "digest": digest})
    notes = []
    if journal_state is not None:
        note = journal_state.repair()
        if note:
            notes.append(note)
    keep = {(t.sample, t.controller) for t in wanted}
    rows = [r for k, r in done.items() if k in keep]
    failed: list[tuple[str, str]] = []
    t0 = time.perf_counter()
    n_workers = 0
    pq = out / RESULTS
    if todo:
        with dask_client(workers, scheduler) as client, \
                (out / JOURNAL).open("a", encoding="utf-8") as journal:
            with contextlib.suppress(Exception):  # an older distributed: warm per run
                client.register_plugin(_warm_plugin())
            n_workers = len(client.scheduler_info().get("workers", {}))
            from distributed import as_completed

            futures = [client.submit(fly_run, t, key=t.key, pure=False) for t in todo]
            last_write = 0.0
            try:
                for fut in as_completed(futures):
                    if fut.status == "error":
                        exc = fut.exception()
                        failed.append((fut.key, f"{type(exc).__name__}: {exc}"))
                    else:
                        row = fut.result()
                        rows.append(row)
                        journal.write(json.dumps(row, allow_nan=True) + "\n")
                        journal.flush()
                        os.fsync(journal.fileno())
                    fut.release()
                    now = time.perf_counter()
                    if now - last_write >= PARQUET_EVERY_S:
                        write_parquet(pq, camp, rows)
                        last_write = now
                    if on_row is not None:
                        on_row(len(rows) + len(failed), len(wanted))
            finally:
                write_parquet(pq, camp, rows)
    else:
        write_parquet(pq, camp, rows)
    wall = time.perf_counter() - t0
    return CampaignRun(rows, len(todo) - len(failed), len(wanted) - len(todo), failed, wall,
                       n_workers, notes)


__all__ = ["BASE_COLUMNS", "CampaignRun", "Journal", "RunTask", "columns", "dask_client",
           "fly_run", "local_cluster", "read_journal", "read_results_table", "read_rows",
           "run_campaign", "tasks_for", "write_parquet"]
