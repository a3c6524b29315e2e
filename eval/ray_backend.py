"""Episodes as Ray tasks: the ``ray`` backend of ``hexdoor eval`` and ``hexdoor sweep``.

:func:`map_jobs_ray` runs each job of :func:`eval.harness.evaluate` (the keyword arguments of
:func:`eval.episode.run_episode`) as one Ray task of one CPU, and hands each record to
``collect`` as it arrives.  The episode is the same function of its seed as in the local
process pool, so the records are the same in every field but the wall times.

Crash isolation: an exception inside an episode is already recorded by :func:`run_episode` as
outcome ``"crash"``.  A worker process that dies (killed, out of memory, a segfault in native
code) is retried once by Ray (``max_retries=1``); if the retry dies too, the episode is recorded
as a crash with Ray's error, so no episode is ever lost.

:func:`connect` starts a local Ray instance (``address=None``: ``num_cpus`` CPUs, no dashboard)
or joins a running cluster (``"auto"``, ``"HOST:PORT"`` or ``"ray://HOST:PORT"``).  An address
where nothing listens is an error before any work starts, not a long hang.  ``hexdoor tune`` and
``hexdoor train --seeds`` (:mod:`train.tune`, :mod:`train.seeds`) connect through it too.
"""

from __future__ import annotations

import importlib.util
import os
import socket
import traceback
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any

from eval.episode import _run_job, crash_record

#: How long :func:`check_address` waits for a cluster's port to answer.
CONNECT_TIMEOUT_S = 2.0

#: Retries of a task whose worker died, before the episode is recorded as a crash.
MAX_RETRIES = 1

#: The GCS port of ``ray start --head`` and the Ray Client server's port, where an address has none.
_DEFAULT_GCS_PORT = 6379
_DEFAULT_CLIENT_PORT = 10001


def _host_port(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of a ``HOST[:PORT]`` or ``ray://HOST[:PORT]`` address; ``None``: auto/local.

    Raises:
        ValueError: an empty address or a port that is not a number in 1-65535.
    """
    text = address.strip()
    if not text:
        raise ValueError("the Ray address is empty: give HOST:PORT of a Ray cluster, or leave it out")
    if text in ("auto", "local"):
        return None
    client = text.startswith("ray://")
    rest = text.removeprefix("ray://").rstrip("/")
    host, sep, port = rest.rpartition(":")
    if not sep:
        host, port = rest, ""
    if not port:
        return host, _DEFAULT_CLIENT_PORT if client else _DEFAULT_GCS_PORT
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(
            f"Ray address {address!r}: the port {port!r} is not a number in 1-65535 "
            "(use 'auto', 'local', HOST:PORT or ray://HOST:PORT)"
        )
    return host or "127.0.0.1", int(port)


def check_address(address: str) -> None:
    """Fail fast where nothing answers at ``address`` (a TCP connect of :data:`CONNECT_TIMEOUT_S`).

    Raises:
        ValueError: a malformed address, or one where no Ray cluster answers.
    """
    target = _host_port(address)
    if target is None:
        return
    try:
        with socket.create_connection(target, timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as exc:
        raise ValueError(
            f"cannot reach a Ray cluster at {address} ({exc}); start one there with `ray start --head`, "
            "or leave the address out for a local Ray instance"
        ) from None


def require(*modules: str) -> None:
    """Fail with the install command where one of ``modules`` (``"ray"``, ``"optuna"``) is missing.

    Raises:
        ImportError: a module is not installed (the ``ray`` extra installs both).
    """
    missing = [name for name in modules if importlib.util.find_spec(name) is None]
    if missing:
        raise ImportError(
            f"{' and '.join(missing)} not installed: pip install -c constraints.txt -e '.[ray]' (make setup)"
        )


@contextmanager
def connect(address: str | None, num_cpus: int | None = None) -> Iterator[Any]:
    """Ray, initialised for the duration of the block (and shut down after it if this started it).

    Args:
        address: a running cluster's address (``"auto"``, ``HOST:PORT``, ``ray://HOST:PORT``;
            ``num_cpus`` is then the cluster's business); ``None``: the ``RAY_ADDRESS``
            environment variable's, else a new local instance of ``num_cpus`` CPUs (default: all
            of this machine's), as is ``"local"``.  An instance this process already runs (a
            test's, a notebook's) is used as it is and left running.
        num_cpus: CPUs of a local instance.

    Raises:
        ValueError: an unreachable or malformed address.
        ImportError: Ray is not installed.
    """
    require("ray")
    import ray

    address = address or os.environ.get("RAY_ADDRESS") or "local"
    already = ray.is_initialized()
    if not already:
        check_address(address)
        local = address == "local"  # "local", not None: None would join a `ray start` cluster
        # A cluster's workers get the driver's rendering backend (it must precede their first
        # mujoco import); a local instance's inherit the driver's environment, and a runtime_env
        # would only make Ray start fresh workers for it (seconds per run).
        runtime_env = None if local else {"env_vars": {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}}
        try:
            ray.init(
                address=address,
                num_cpus=(num_cpus or os.cpu_count() or 1) if local else None,
                include_dashboard=False if local else None,
                log_to_driver=False,
                runtime_env=runtime_env,
            )
        except (ConnectionError, TimeoutError) as exc:
            raise ValueError(f"cannot reach a Ray cluster at {address} ({exc})") from exc
    try:
        yield ray
    finally:
        if not already:
            ray.shutdown()


def _episode_task(job: dict[str, Any]) -> dict[str, Any]:
    """One episode inside a Ray worker (single-threaded torch, as in the local pool's workers)."""
    from eval.sb3_adapter import _worker_init

    _worker_init()
    return _run_job(job)


def _lost_record(job: Mapping[str, Any], error: BaseException) -> dict[str, Any]:
    """The record of an episode whose worker died on every try: a crash with Ray's error."""
    return crash_record(
        job,
        f"the Ray worker running this episode died on each of {MAX_RETRIES + 1} tries "
        f"({type(error).__name__}):\n" + "".join(traceback.format_exception(error)),
    )


def map_jobs_ray(
    jobs: list[dict[str, Any]],
    collect: Callable[[dict[str, Any]], None],
    *,
    address: str | None = None,
    num_cpus: int | None = None,
) -> None:
    """Run each job as a Ray task of one CPU and pass its record to ``collect`` as it finishes.

    As many tasks are in flight as the cluster has CPUs, submitted in the jobs' order as others
    finish (as the local pool does), so that the episodes run in seed order and the last ones
    to start are the last in the list, not whichever Ray's queue held back.

    Args:
        jobs: keyword arguments of :func:`eval.episode.run_episode`, one dict per episode.
        collect: called with each record, in the order the episodes finish.
        address: see :func:`connect`.
        num_cpus: CPUs of a local instance (see :func:`connect`).
    """
    with connect(address, num_cpus) as ray:
        task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(_episode_task)
        window = max(1, int(ray.cluster_resources().get("CPU", 1)))

        def finished(ref: Any) -> dict[str, Any] | BaseException:
            try:
                return ray.get(ref)
            except ray.exceptions.RayError as exc:  # the worker died twice (or its node did)
                return exc

        def wait(refs: list[Any]) -> list[Any]:
            return ray.wait(refs, num_returns=1)[0]

        run_windowed(jobs, task.remote, wait, finished, window, collect)


def run_windowed(
    jobs: list[dict[str, Any]],
    submit: Callable[[dict[str, Any]], Any],
    wait: Callable[[list[Any]], list[Any]],
    finished: Callable[[Any], dict[str, Any] | BaseException],
    window: int,
    collect: Callable[[dict[str, Any]], None],
) -> None:
    """Keep ``window`` jobs in flight, submitted in order, and collect each record as it comes.

    ``submit(job)`` gives a handle, ``wait(handles)`` the finished ones, ``finished(handle)`` the
    record or the error that lost the episode (collected as a crash record).
    """
    queue = iter(jobs)
    pending: dict[Any, dict[str, Any]] = {}

    def top_up() -> None:
        while len(pending) < window:
            job = next(queue, None)
            if job is None:
                return
            pending[submit(job)] = job

    top_up()
    while pending:
        for ref in wait(list(pending)):
            job = pending.pop(ref)
            result = finished(ref)
            collect(_lost_record(job, result) if isinstance(result, BaseException) else result)
        top_up()
