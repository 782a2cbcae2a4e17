"""Independent jobs run in worker processes, their results collected in order.

:func:`run_batch` is the one batch runner: ``flywing fly --controller all`` flies its
schemes with it, and a campaign (many missions, seeds or gains) is the same call with
more items.  ``jobs=1`` runs every item in this process, one after another; ``jobs > 1``
starts that many worker processes (``forkserver``: a fresh interpreter forks the workers,
so nothing of this process — an initialised JSBSim, which is not fork-safe, a socket, a
viewer — is inherited; ``spawn`` where there is no forkserver).  Each item's work is
deterministic and independent of the others, so the results, and every file the work
writes, are the same whichever worker runs it and in whatever order they finish.

The work function is ``work(item, progress)``: a module-level function (it is sent to
the workers by name), ``progress(fraction)`` its way to report how far it is (relayed
from the workers through a queue, at most every :data:`PROGRESS_EVERY_S`).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from autopilot.mission.mission import Mission

T = TypeVar("T")
R = TypeVar("R")

#: Reports how far one item is (a fraction in [0, 1]).
Progress = Callable[[float], None]
#: Least wall time between two progress reports of a worker (s).
PROGRESS_EVERY_S = 0.2

_QUEUE: Any = None  # the worker's progress queue (set by _init_worker)


def _init_worker(q: Any, parent_pid: int) -> None:
    global _QUEUE
    _QUEUE = q
    # a worker outlives a parent that was killed (SIGTERM, SIGKILL: no chance to stop the
    # pool); it stops itself within a second of it instead of flying on
    threading.Thread(target=_exit_with, args=(parent_pid,), daemon=True).start()


def _exit_with(pid: int) -> None:
    while True:
        time.sleep(0.5)
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            os._exit(1)
        except PermissionError:  # pragma: no cover - the pid was reused by another user
            os._exit(1)


def _run_in_worker(work: Callable[[Any, Progress | None], Any], index: int, item: Any) -> Any:
    q = _QUEUE
    last = [0.0]

    def report(frac: float) -> None:
        now = time.monotonic()
        if now - last[0] >= PROGRESS_EVERY_S:
            last[0] = now
            q.put((index, frac))

    return work(item, report if q is not None else None)


def _reporter(progress: Callable[[int, float], None] | None, index: int) -> Progress | None:
    if progress is None:
        return None
    return lambda frac: progress(index, frac)


def usable_cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def default_jobs(n_items: int) -> int:
    """Worker processes for ``n_items``: one a core this process may use, at most one an item."""
    return max(1, min(usable_cores(), n_items))


def _context() -> Any:
    methods = mp.get_all_start_methods()
    ctx = mp.get_context("forkserver" if "forkserver" in methods else "spawn")
    if "forkserver" in methods:
        # the workers fork from a server that has imported the flight code once
        ctx.set_forkserver_preload(["autopilot.output.runner"])
    return ctx


def run_batch(
    work: Callable[[T, Progress | None], R],
    items: Sequence[T],
    jobs: int = 1,
    progress: Callable[[int, float], None] | None = None,
    done: Callable[[int, R], None] | None = None,
    order: Sequence[int] | None = None,
) -> list[R]:
    """``[work(item, …) for item in items]``, in ``jobs`` worker processes (1: here).

    progress(index, fraction): how far item ``index`` is; done(index, result): called in
    order of index as soon as an item and every one before it have finished.  An
    exception of any item is raised here (the other items are cancelled).  ``order``: the
    indices in the order the workers should start them (the longest first keeps every core
    busy to the end); the results and ``done`` stay in index order.
    """
    if jobs < 1:
        raise ValueError(f"jobs must be ≥ 1, got {jobs}")
    start = list(range(len(items))) if order is None else list(order)
    if sorted(start) != list(range(len(items))):
        raise ValueError(f"order must be a permutation of 0 … {len(items) - 1}, got {start}")
    results: list[Any] = [None] * len(items)
    if jobs == 1 or len(items) <= 1:
        for i, item in enumerate(items):
            results[i] = work(item, _reporter(progress, i))
            if done is not None:
                done(i, results[i])
        return results
    ctx = _context()
    q = ctx.Queue() if progress is not None else None
    finished = [False] * len(items)
    told = 0
    with cf.ProcessPoolExecutor(max_workers=min(jobs, len(items)), mp_context=ctx,
                                initializer=_init_worker, initargs=(q, os.getpid())) as pool:
        futures = {pool.submit(_run_in_worker, work, i, items[i]): i for i in start}
        pending = set(futures)
        try:
            while pending:
                ready, pending = cf.wait(pending, timeout=0.1,
                                         return_when=cf.FIRST_COMPLETED)
                if q is not None and progress is not None:
                    while True:
                        try:
                            i, frac = q.get_nowait()
                        except queue.Empty:
                            break
                        if not finished[i]:
                            progress(i, frac)
                for f in ready:
                    i = futures[f]
                    results[i] = f.result()
                    finished[i] = True
                    if progress is not None:
                        progress(i, 1.0)
                while told < len(items) and finished[told]:
                    if done is not None:
                        done(told, results[told])
                    told += 1
        except BaseException:
            for f in pending:
                f.cancel()
            raise
    return results


@dataclass(frozen=True)
class FlightJob:
    """One flight of a batch: what :func:`autopilot.output.runner.fly` is given, as plain data."""

    mission: Mission
    controller: str
    config: str | None = None
    log_rate_hz: float | None = None
    seed: int | None = None
    csv_path: Path | None = None
    parquet_path: Path | None = None
    plot_points: int | None = None
    write_behind: bool = False
    ulog_path: Path | None = None


def fly_job(job: FlightJob, progress: Progress | None = None) -> Any:
    """Fly one :class:`FlightJob` (a :func:`run_batch` work function): its FlightResult,
    rows not kept in memory (they go to the job's files; the figures' rows are kept)."""
    from autopilot.output.runner import fly

    return fly(job.mission, job.controller, config=job.config, log_rate_hz=job.log_rate_hz,
               seed=job.seed, progress=progress, csv_path=job.csv_path,
               parquet_path=job.parquet_path, plot_points=job.plot_points, keep_rows=False,
               write_behind=job.write_behind, ulog_path=job.ulog_path)


__all__ = ["FlightJob", "Progress", "default_jobs", "fly_job", "run_batch", "usable_cores"]
