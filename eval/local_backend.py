"""Episodes in local worker processes: the ``local`` backend of ``hexdoor eval`` and ``hexdoor sweep``.

:func:`map_jobs_local` runs each job of :func:`eval.harness.evaluate` (the keyword arguments of
:func:`eval.episode.run_episode`) in this process (``workers == 1``) or in ``spawn`` worker
processes, at most ``workers`` episodes at a time, and hands each record to ``collect`` as it
arrives.

Crash isolation as in the Ray backend: an exception inside an episode is recorded by
:func:`run_episode` as outcome ``"crash"``; a worker process that dies takes the pool down with
it (``BrokenProcessPool``), and every episode that was running then is retried once, alone in a
fresh process, so that a sibling is not blamed for another's death. An episode whose retry dies
too is recorded as a crash, never lost.
"""

from __future__ import annotations

import multiprocessing
import traceback
from collections.abc import Callable, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from eval.episode import _run_job, crash_record
from eval.sb3_adapter import _worker_init


def _dead_worker_record(job: Mapping[str, Any], error: BaseException) -> dict[str, Any]:
    """The record of an episode whose worker process died on its try and on its retry."""
    return crash_record(
        job,
        "the worker process running this episode died on its try and on its retry alone "
        f"({type(error).__name__}):\n" + "".join(traceback.format_exception(error)),
    )


def _pool(workers: int) -> ProcessPoolExecutor:
    ctx = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init)


def _retry_alone(job: dict[str, Any]) -> dict[str, Any]:
    """Run one job in a fresh single-worker pool; a death there is the episode's own."""
    with _pool(1) as pool:
        try:
            return pool.submit(_run_job, job).result()
        except BrokenProcessPool as exc:
            return _dead_worker_record(job, exc)


def _collect_done(
    done: set[Future[dict[str, Any]]],
    running: dict[Future[dict[str, Any]], dict[str, Any]],
    collect: Callable[[dict[str, Any]], None],
) -> bool:
    """Collect the finished futures' records (an episode lost with the pool is retried alone).

    Returns:
        False if the pool broke (a worker died), else True.
    """
    intact = True
    for future in done:
        job = running.pop(future)
        try:
            record = future.result()
        except BrokenProcessPool:
            intact = False
            record = _retry_alone(job)
        collect(record)
    return intact


def map_jobs_local(
    jobs: list[dict[str, Any]], workers: int, collect: Callable[[dict[str, Any]], None]
) -> None:
    """Run each job and pass its record to ``collect``: in this process, or in ``spawn`` workers.

    Args:
        jobs: keyword arguments of :func:`eval.episode.run_episode`, one dict per episode.
        workers: processes (1: this process, no isolation from a dying interpreter).
        collect: called with each record, in the order the episodes finish.
    """
    if workers == 1:
        for job in jobs:
            collect(_run_job(job))
        return
    queue = list(reversed(jobs))  # popped from the end: the jobs' own order
    pool = _pool(workers)
    running: dict[Future[dict[str, Any]], dict[str, Any]] = {}
    try:
        while queue or running:
            while queue and len(running) < workers:  # never more in flight than workers
                job = queue.pop()
                running[pool.submit(_run_job, job)] = job
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            if not _collect_done(done, running, collect):
                # A worker died and took the pool down: whatever still ran in it ends at once.
                _collect_done(wait(running).done, running, collect)
                pool.shutdown(wait=False, cancel_futures=True)
                pool = _pool(workers)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
