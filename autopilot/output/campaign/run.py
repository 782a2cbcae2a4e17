"""Fly a campaign on Dask: a ``LocalCluster`` of this machine's cores by default, or any
running scheduler by address — the same code path.

Each task is one (sample, controller): the sample's mission text, parsed by the worker as
``flywing fly`` parses a file, flown by :func:`autopilot.output.runner.fly` with no rows logged
(the online metrics give every number).  Its row is appended to ``DIR/runs.jsonl`` (one
line, flushed) as soon as it arrives, and ``DIR/runs.parquet`` is rewritten atomically
(at most every :data:`PARQUET_EVERY_S`, and at the end) sorted by sample and controller,
so a crash loses nothing that finished and the file does not depend on the order in
which runs complete.  A worker that dies takes only its running task with it: Dask runs
it again on another worker.  ``--resume`` flies only the rows missing from both files.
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
        rows = Path(task.rows_dir) / f"s{task.sample:05d}-{task.controller}.parquet"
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
def dask_client(workers: int | None, scheduler: str | None,
                timeout_s: float = 10.0) -> Iterator[Any]:
    """A Dask client: on ``scheduler`` (an address) if given, else on a new LocalCluster of
    ``workers`` single-threaded worker processes (default: one a core)."""
    from distributed import Client, LocalCluster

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
    n = workers or default_jobs(10**9)
    import dask

    # Dask's statistical profiler samples every worker thread every 10 ms: a flight does
    # not need it (a cluster of your own keeps your configuration).  Each nanny hands its
    # worker the configuration it was started with.
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0", scheduler_kwargs={"dashboard": False},
                               silence_logs=logging.CRITICAL)  # (shutdown heartbeat races)
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def campaign_digest(camp: Campaign) -> str:
    """What must match for --resume: the campaign file, its base mission and the seed."""
    h = hashlib.sha256(camp.text.encode())
    h.update(camp.mission_path.read_bytes())
    h.update(str(camp.seed).encode())
    return h.hexdigest()


def read_rows(out: Path) -> dict[tuple[int, str], dict[str, Any]]:
    """The finished rows in ``out`` (runs.parquet and the runs.jsonl journal), by key."""
    rows: dict[tuple[int, str], dict[str, Any]] = {}
    pq = out / "runs.parquet"
    if pq.is_file():
        import pyarrow.parquet as papq

        for r in papq.read_table(pq).to_pylist():
            rows[(int(r["sample"]), str(r["controller"]))] = r
    journal = out / "runs.jsonl"
    if journal.is_file():
        for line in journal.read_text(encoding="utf-8").splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut short by a crash: that run is flown again
            rows[(int(r["sample"]), str(r["controller"]))] = r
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
    tmp = path.with_suffix(".parquet.tmp")
    papq.write_table(table, tmp)
    os.replace(tmp, path)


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
    Raises :class:`CampaignError` for what the user must fix (before anything runs).
    """
    n = runs if runs is not None else camp.runs
    manifest = out / "campaign.json"
    digest = campaign_digest(camp)
    if resume:
        if not manifest.is_file():
            raise CampaignError(f"--resume: {out} holds no campaign (no campaign.json)")
        old = json.loads(manifest.read_text(encoding="utf-8"))
        if old.get("digest") != digest:
            raise CampaignError(f"--resume: {out} holds another campaign (or another seed, "
                                "or its campaign or mission file changed)")
    elif (out / "runs.parquet").exists() or (out / "runs.jsonl").exists():
        raise CampaignError(f"{out} already holds campaign results: --resume to finish "
                            "them, or another --out")
    camp.check_samples(n)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:  # nothing flown yet: nothing lost
        raise CampaignError(f"--out {out}: cannot create it: {err.strerror or err}") from err
    manifest.write_text(json.dumps({"campaign": str(camp.path), "name": camp.name,
                                    "seed": camp.seed, "runs": n, "digest": digest},
                                   indent=2) + "\n", encoding="utf-8")
    done = read_rows(out) if resume else {}
    wanted = tasks_for(camp, n, rows_hz, out / "rows" if rows_hz is not None else None)
    todo = [t for t in wanted if (t.sample, t.controller) not in done]
    keep = {(t.sample, t.controller) for t in wanted}
    rows = [r for k, r in done.items() if k in keep]
    failed: list[tuple[str, str]] = []
    t0 = time.perf_counter()
    n_workers = 0
    pq = out / "runs.parquet"
    if todo:
        with dask_client(workers, scheduler) as client, \
                (out / "runs.jsonl").open("a", encoding="utf-8") as journal:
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
                       n_workers)


__all__ = ["BASE_COLUMNS", "CampaignRun", "RunTask", "columns", "dask_client", "fly_run",
           "read_rows", "run_campaign", "tasks_for", "write_parquet"]
