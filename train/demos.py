r"""``hexdoor demos``: record a policy's episodes (by default the expert's) as a Minari dataset.

Examples::

    hexdoor demos --policy expert --env HexDoorLocateHandle-v0 --suite paper --episodes 20 \
        --seed 5000 --workers 2 --out datasets
    python -m train.demos --env HexDoorLocateDoor-v0 --episodes 2 --max-steps 200 --out /tmp/ds

Each episode runs exactly as :func:`eval.harness.run_episode` runs it: ``gym.make(env_id,
scenario_distribution=SUITES[suite], max_episode_steps=...)``, ``reset(seed=s)``, then on a
phase env the expert is warm-started by :func:`policies.expert_warm_start.warm_start`; a policy that
requests its safe stop has ``declare_blocked()`` called before the next step (unless the
env was made with ``stop_action``, where the expert's 7th action component stops it).
Episode ``i`` uses seed ``seed + i``.

The steps go through :class:`minari.DataCollector` (HDF5 storage, ``record_infos=True``).
The dataset's id is ``hexdoor/<task>/expert-v0`` with ``<task>`` one of :data:`TASKS`
(``--dataset-id`` overrides it) and it lives under ``--out`` (the Minari datasets root,
``MINARI_DATASETS_PATH``), at ``<out>/<dataset id>/data``; ``minari.load_dataset(id)``
reads it back with ``MINARI_DATASETS_PATH=<out>``.  Beside ``data/`` a ``report.json``
lists every episode (seed, outcome, steps, return, wall time) and every crash with its
traceback.

**Infos.**  Each step's info is reduced to a fixed set of keys (:mod:`train.demo_infos`:
``is_success``, ``correct_outcome``, ``termination``, ``expert_phase``, ``sim_time``,
``door_angle``, the tool forces and the env's ``reward_*`` terms), since Minari stores infos only
if every step has the same keys, types and shapes.

**Workers and crashes.**  Every episode records into its own :class:`minari.DataCollector`
and its own temporary dataset (in a hidden folder of the root); only an episode that ran to
its end is written there, so a crash (an exception in the env or the policy) leaves
nothing behind but its entry in ``report.json``.  The finished episodes are then combined
with :func:`minari.combine_datasets` in seed order, whatever the number of workers, and
the result is moved into place.  Each episode's seed is kept in its episode metadata
(``dataset.storage.get_episode_metadata([i])``, key ``seed``).

**Metadata.**  ``algorithm_name``, ``author``, ``code_permalink`` (``git rev-parse HEAD``,
when available; ``hexdoor.git_dirty`` says whether the tree had uncommitted changes),
``requirements`` (the pinned packages, pip style), ``description``, and both
``ref_min_score`` and ``ref_max_score``: the lowest and the highest return among the
recorded episodes (no random-policy rollouts; they only fix the scale of
:func:`minari.get_normalized_score`).  ``env_spec`` is the registered spec of the env with
this run's horizon and JSON-able env kwargs; it carries no scenario distribution, so
``dataset.recover_environment()`` builds the env on its default (``paper``) distribution:
for another suite pass ``scenario_distribution=SUITES[suite]`` (``hexdoor.suite`` names it).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import json
import multiprocessing
import os
import secrets
import shutil
import subprocess
import sys
import time
import traceback
import warnings
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from train.demo_infos import (
    PHASE_CODES,
    TERMINATION_CODES,
    UNKNOWN_CODE,
    DemoInfoProjection,
    info_keys,
)

__all__ = [
    "DEFAULT_DATASET_IDS",
    "PHASE_CODES",
    "TASKS",
    "TERMINATION_CODES",
    "DemoInfoProjection",
    "build_parser",
    "dataset_env_id",
    "default_dataset_id",
    "info_keys",
    "load_demo_dataset",
    "main",
    "record_demos",
]

#: Task names of the dataset ids, by env id.
TASKS: Mapping[str, str] = {
    "HexDoor-v0": "full",
    "HexDoorLocateHandle-v0": "locate-handle",
    "HexDoorLocateDoor-v0": "locate-door",
    "HexDoorLocateHandleMemory-v0": "locate-handle-memory",
    "HexDoorLocateDoorMemory-v0": "locate-door-memory",
}
DEFAULT_DATASET_IDS: Mapping[str, str] = {env: f"hexdoor/{task}/expert-v0" for env, task in TASKS.items()}
REPORT_FILE = "report.json"
#: The id of each episode's temporary dataset (each in its own temporary root).
_EPISODE_DATASET_ID = "episode-v0"
_AUTHOR = "hexdoor project"
_LEARN_HINT = "install the learning extra: pip install -c constraints.txt -e '.[learn]'"


def _minari() -> Any:
    try:
        import minari
    except ImportError as exc:  # an optional dependency
        raise ImportError(f"hexdoor demos needs minari ({_LEARN_HINT}): {exc}") from exc
    return minari


def default_dataset_id(env_id: str) -> str:
    """``hexdoor/<task>/expert-v0`` for a hexdoor env id.

    Raises:
        ValueError: an env id without a task name (use an explicit dataset id).
    """
    try:
        return DEFAULT_DATASET_IDS[env_id]
    except KeyError:
        raise ValueError(f"no default dataset id for {env_id!r}: pass a dataset id") from None


# ---------------------------------------------------------------------------
# Metadata helpers
# ---------------------------------------------------------------------------
_REPO_ROOT = Path(__file__).resolve().parents[1]


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", "-C", str(_REPO_ROOT), *args], capture_output=True, text=True, timeout=10, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def git_commit() -> tuple[str | None, bool | None]:
    """``(commit, dirty)`` of this checkout (``(None, None)`` outside git)."""
    commit = _git("rev-parse", "HEAD")
    if not commit:
        return None, None
    status = _git("status", "--porcelain", "--untracked-files=no")
    return commit, (None if status is None else bool(status))


def _requirements() -> list[str]:
    """The packages a recording depends on, pip style (``name==version``)."""
    import importlib.metadata

    from hexdoor_env.versions import package_versions

    found = dict(package_versions())
    for name in ("minari", "h5py"):
        try:
            found[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            found[name] = None
    return [f"{name}=={version}" for name, version in found.items() if version]


def _jsonable_kwargs(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in kwargs.items():
        try:
            json.dumps(value)
        except (TypeError, ValueError):
            continue
        out[key] = value
    return out


def _demo_spec(env_id: str, max_steps: int | None, env_kwargs: Mapping[str, Any]) -> Any:
    """The registered spec with this run's horizon and JSON-able env kwargs (no scenario distribution)."""
    spec = copy.deepcopy(gym.spec(env_id))
    if max_steps is not None:
        spec.max_episode_steps = int(max_steps)
    spec.kwargs = {**dict(spec.kwargs), **_jsonable_kwargs(env_kwargs)}
    return spec


def _description(
    env_id: str,
    suite: str,
    policy: str,
    seeds: Sequence[int],
    max_steps: int | None,
    keys: Sequence[str],
    noise: tuple[float, int] = (0.0, 25),
) -> str:
    codes = ", ".join(
        f"{code} = {name or 'none (running or truncated)'}" for name, code in TERMINATION_CODES.items()
    )
    phases = ", ".join(f"{code} = {name}" for name, code in PHASE_CODES.items())
    span = f"{seeds[0]}-{seeds[-1]}" if seeds else "-"
    return (
        f"hexdoor: the {policy} policy on {env_id}, scenario suite '{suite}', reset seeds {span} "
        f"(one episode per seed, in seed order), horizon {max_steps} steps of 20 ms. The expert is "
        "warm-started in the phase a phase env starts in, as hexdoor eval does. Observations: the "
        "F/T wrench and proprioception (no door state); actions: the virtual body wrench in [-1, 1]. "
        f"Infos (one row more than actions; row 0 is the reset's): {', '.join(keys)}. "
        f"termination: {codes}, -1 = other. expert_phase (row k + 1: the phase in which action k was "
        f"chosen; row 0: the start phase): {phases}, -1 = other. ref_min_score / ref_max_score: the "
        "lowest and highest return among these episodes (not a random policy's score)."
        + (
            f" DART: the env executed each recorded action plus Gaussian noise of std {noise[0]:g} "
            f"on each wrench component, redrawn every {noise[1]} steps; the actions are the policy's own."
            if noise[0] > 0.0
            else ""
        )
    )


# ---------------------------------------------------------------------------
# One episode (in a worker)
# ---------------------------------------------------------------------------
@contextlib.contextmanager
def _datasets_root(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Set ``MINARI_DATASETS_PATH`` for the block (restored after)."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(path)
    try:
        yield Path(path)
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _configure_stop(policy: Any, base: Any) -> bool:
    """Give the expert its stop component on a ``stop_action`` env; True where the env has one."""
    stop_action = bool(getattr(base, "stop_action", False))
    if stop_action and hasattr(policy, "stop_action"):
        policy.stop_action = True
    return stop_action


def record_episode(job: Mapping[str, Any], policy_factory: Callable[[], Any] | None = None) -> dict[str, Any]:
    """Record one episode into its own temporary dataset ``episode-v0`` under ``job["tmp_root"]``.

    ``job`` holds ``policy_spec``, ``env_id``, ``suite``, ``seed``, ``max_steps``,
    ``env_kwargs`` and ``tmp_root``.  Returns the episode's report entry: ``status``
    (``"ok"`` or ``"crash"``), ``seed``, ``steps``, ``return``, ``termination``,
    ``is_success``, ``correct_outcome``, ``sim_time_s``, ``wall_time_s``, ``error`` (a
    traceback) and, for ``"ok"``, ``data_path``.  Never raises; a crashed episode leaves no
    dataset behind.
    """
    from eval.harness import _phase_name, load_policy
    from hexdoor_env.scenario import SUITES
    from policies.expert_warm_start import warm_start

    t0 = time.perf_counter()
    seed = int(job["seed"])
    tmp_root = Path(job["tmp_root"])
    rec: dict[str, Any] = {
        "seed": seed,
        "status": "crash",
        "steps": 0,
        "return": None,
        "termination": None,
        "is_success": False,
        "correct_outcome": False,
        "sim_time_s": 0.0,
        "wall_time_s": 0.0,
        "error": None,
    }
    env: Any = None
    collector: Any = None
    try:
        minari = _minari()
        tmp_root.mkdir(parents=True, exist_ok=True)
        with _datasets_root(tmp_root):
            kwargs = dict(job.get("env_kwargs") or {})
            if job.get("max_steps") is not None:
                kwargs["max_episode_steps"] = int(job["max_steps"])
            env = gym.make(job["env_id"], scenario_distribution=SUITES[job["suite"]], **kwargs)
            if float(job.get("action_noise") or 0.0) > 0.0:
                from train.action_noise import HeldActionNoise

                # Inside the collector: it records the policy's action, the env runs it disturbed.
                env = HeldActionNoise(env, float(job["action_noise"]), int(job.get("noise_hold", 25)))
            base = env.unwrapped
            policy = policy_factory() if policy_factory is not None else load_policy(job["policy_spec"])
            stop_action = _configure_stop(policy, base)

            def after_reset(obs: Any) -> None:
                policy.reset()
                warm_start(policy, base, obs)

            wrapped = DemoInfoProjection(
                env,
                phase_fn=lambda: _phase_name(policy),
                after_reset=after_reset,
                spec=_demo_spec(job["env_id"], job.get("max_steps"), job.get("env_kwargs") or {}),
            )
            collector = minari.DataCollector(wrapped, record_infos=True, data_format="hdf5")
            obs, info = collector.reset(seed=seed)
            declared = False
            total = 0.0
            steps = 0
            terminated = truncated = False
            reason_code = 0
            while not (terminated or truncated):
                action = policy.act(obs)
                if not stop_action and getattr(policy, "stop_requested", False) and not declared:
                    base.declare_blocked()
                    declared = True
                obs, reward, terminated, truncated, info = collector.step(action)
                total += float(reward)
                steps += 1
                reason_code = int(info["termination"])
            rec["steps"] = steps
            rec["return"] = total
            rec["termination"] = next(
                (str(name) for name, code in TERMINATION_CODES.items() if code == reason_code and name),
                None if reason_code == 0 else "other",
            )
            rec["outcome"] = rec["termination"] if terminated else "timeout"
            rec["is_success"] = bool(info["is_success"])
            rec["correct_outcome"] = bool(info["correct_outcome"])
            rec["sim_time_s"] = float(info["sim_time"])
            rec["policy_phase_at_end"] = _phase_name(policy)
            rec["stop_reason"] = getattr(policy, "stop_reason", None)
            with warnings.catch_warnings():  # author_email, eval_env ...: set on the combined dataset
                warnings.simplefilter("ignore")
                collector.create_dataset(_EPISODE_DATASET_ID, algorithm_name=str(job["policy_spec"]))
            rec["data_path"] = str(tmp_root / _EPISODE_DATASET_ID / "data")
            rec["status"] = "ok"
    except Exception:
        rec["outcome"] = "crash"
        rec["error"] = traceback.format_exc()
    finally:
        with contextlib.suppress(Exception):
            if collector is not None:
                collector.close()  # closes the env too, and drops the collector's temporary storage
            elif env is not None:
                env.close()
        if rec["status"] != "ok":
            shutil.rmtree(tmp_root, ignore_errors=True)
        rec["wall_time_s"] = time.perf_counter() - t0
    return rec


def _record_job(job: dict[str, Any]) -> dict[str, Any]:
    """Pool entry point (module level, so that ``spawn`` can pickle it)."""
    try:
        return record_episode(job)
    except Exception:  # record_episode catches everything; the last line of defence
        return {
            "seed": job.get("seed"),
            "status": "crash",
            "outcome": "crash",
            "error": traceback.format_exc(),
        }


def _worker_init() -> None:
    from eval.harness import _worker_init as harness_worker_init

    harness_worker_init()  # as hexdoor eval's workers: a learned policy runs single-threaded torch


# ---------------------------------------------------------------------------
# Many episodes
# ---------------------------------------------------------------------------
def _dir_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _combine(
    records: Sequence[Mapping[str, Any]], dataset_id: str, work_root: Path, metadata: dict[str, Any]
) -> Path:
    """Combine the episodes' datasets, in the given order, into ``work_root/<dataset_id>``: its data."""
    minari = _minari()
    from minari.data_collector.callbacks import EpisodeMetadataCallback

    with _datasets_root(work_root):
        target = work_root / dataset_id
        target.parent.mkdir(parents=True, exist_ok=True)  # combine_datasets makes only the last level
        parts = [minari.MinariDataset(r["data_path"]) for r in records]
        combined = minari.combine_datasets(parts, dataset_id)
        storage = combined.storage
        storage.update_metadata({**metadata, "combined_datasets": []})  # the parts are temporary
        callback = EpisodeMetadataCallback()
        episode_meta = [
            {**callback(ep), "seed": int(r["seed"])}
            for ep, r in zip(storage.get_episodes(range(storage.total_episodes)), records, strict=True)
        ]
        storage.update_episode_metadata(episode_meta)
    return target / "data"


def _install(data_dir: Path, root: Path, dataset_id: str, overwrite: bool) -> Path:
    """Move a finished ``data`` folder to ``root/<dataset_id>/data`` (namespaces created as Minari does)."""
    _minari()
    from minari.dataset.minari_dataset import parse_dataset_id
    from minari.namespace import create_namespace, list_local_namespaces

    namespace = parse_dataset_id(dataset_id)[0]
    with _datasets_root(root):
        if namespace is not None and namespace not in list_local_namespaces():
            create_namespace(namespace)
        final = root / dataset_id
        final.mkdir(parents=True, exist_ok=True)
        if (final / "data").exists():
            if not overwrite:
                raise FileExistsError(f"dataset {dataset_id} appeared at {final} during the recording")
            shutil.rmtree(final / "data")
        os.replace(data_dir, final / "data")
    return final


def _checked_request(
    env_id: str,
    suite: str,
    episodes: int,
    workers: int,
    dataset_id: str | None,
    policy: str,
    policy_factory: Callable[[], Any] | None,
    max_steps: int | None,
    out: str | os.PathLike[str] | None,
    overwrite: bool,
) -> tuple[str, int | None, Path]:
    """:func:`record_demos`'s arguments checked: the dataset id, the horizon and the datasets root (made).

    Raises:
        ValueError, FileExistsError: as :func:`record_demos`.
    """
    from eval.harness import resolve_policy
    from hexdoor_env.scenario import SUITES

    _minari()
    from minari.dataset.minari_dataset import parse_dataset_id
    from minari.storage import get_dataset_path

    if episodes < 1 or workers < 1:
        raise ValueError(f"need episodes >= 1 and workers >= 1 (got {episodes}, {workers})")
    if suite not in SUITES:
        raise ValueError(f"unknown suite {suite!r}; known: {sorted(SUITES)}")
    if env_id not in gym.registry:
        raise ValueError(f"unknown env id {env_id!r}")
    dataset_id = dataset_id or default_dataset_id(env_id)
    parse_dataset_id(dataset_id)  # a malformed id fails here
    if policy_factory is None:
        resolve_policy(policy)
    elif workers > 1:
        raise ValueError("policy_factory needs workers=1 (a factory does not travel to worker processes)")
    if max_steps is None:
        max_steps = gym.spec(env_id).max_episode_steps
    root = (get_dataset_path() if out is None else Path(out)).resolve()
    root.mkdir(parents=True, exist_ok=True)
    if (root / dataset_id / "data").exists() and not overwrite:
        raise FileExistsError(
            f"dataset {dataset_id} already exists at {root / dataset_id} (overwrite it with --overwrite)"
        )
    return dataset_id, max_steps, root


def record_demos(
    env_id: str,
    suite: str = "paper",
    episodes: int = 10,
    seed: int = 0,
    workers: int = 1,
    out: str | os.PathLike[str] | None = None,
    *,
    policy: str = "expert",
    dataset_id: str | None = None,
    max_steps: int | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    progress: bool = True,
    overwrite: bool = False,
    author: str = _AUTHOR,
    policy_factory: Callable[[], Any] | None = None,
    action_noise: float = 0.0,
    noise_hold: int = 25,
) -> dict[str, Any]:
    """Record ``episodes`` episodes (seeds ``seed, seed + 1, ...``) as one Minari dataset.

    Args:
        env_id: ``HexDoor-v0``, ``HexDoorLocateHandle-v0`` or ``HexDoorLocateDoor-v0`` (any
            registered hexdoor env with ``dataset_id`` given).
        suite: a key of :data:`hexdoor_env.scenario.SUITES`.
        episodes: number of episodes (>= 1).
        seed: the first episode's seed.
        workers: processes (``spawn``; 1: in this process).
        out: the datasets root (``MINARI_DATASETS_PATH`` for the run); ``None``: the
            current ``MINARI_DATASETS_PATH`` or Minari's default ``~/.minari/datasets``.
        policy: a policy spec of :func:`eval.harness.load_policy` (default: the expert).
        dataset_id: default :func:`default_dataset_id`.
        max_steps: the horizon (``None``: as the env is registered).
        env_kwargs: further ``gym.make`` keyword arguments (picklable for workers).
        progress: show a tqdm bar.
        overwrite: replace an existing dataset of the same id (else ``FileExistsError``).
        author: the dataset's ``author``.
        policy_factory: build the policy with this (in-process runs only; tests).
        action_noise: DART's disturbance (:mod:`train.action_noise`): the env executes the
            policy's action plus N(0, ``action_noise``^2) on each wrench component, redrawn
            every ``noise_hold`` steps, and the dataset records the policy's own action (0:
            none).  In the metadata (``hexdoor.action_noise``) and the description.
        noise_hold: steps each noise draw is held (>= 1).

    Returns:
        The content of ``report.json``: ``dataset_id``, ``datasets_root``, ``path``,
        ``env_id``, ``suite``, ``policy``, ``seeds``, ``episodes``, ``recorded``, ``crashed``
        (seeds), ``outcomes``, ``total_steps``, ``size_bytes``, ``ref_min_score``,
        ``ref_max_score``, ``wall_time_s`` and ``records`` (one per seed, in seed order).

    Raises:
        ValueError: bad counts, an unknown env, suite, policy or a malformed dataset id, or
            a bad ``action_noise`` / ``noise_hold``.
        FileExistsError: the dataset exists and ``overwrite`` is false.
        RuntimeError: every episode crashed (no dataset; ``report.json`` is written all the same).
    """
    from eval.harness import atomic_write_json, to_jsonable
    from train.action_noise import check_noise

    minari = _minari()
    check_noise(action_noise, noise_hold)
    dataset_id, max_steps, root = _checked_request(
        env_id, suite, episodes, workers, dataset_id, policy, policy_factory, max_steps, out, overwrite
    )
    final = root / dataset_id
    seeds = [seed + i for i in range(episodes)]
    work_root = root / f".hexdoor-demos-{os.getpid()}-{secrets.token_hex(4)}"  # hidden: Minari skips it
    jobs = [
        {
            "policy_spec": policy,
            "env_id": env_id,
            "suite": suite,
            "seed": s,
            "max_steps": max_steps,
            "env_kwargs": dict(env_kwargs or {}),
            "tmp_root": str(work_root / f"seed-{s}"),
            "action_noise": float(action_noise),
            "noise_hold": int(noise_hold),
        }
        for s in seeds
    ]
    t0 = time.perf_counter()
    workers = min(workers, episodes)
    request = {
        "env_id": env_id,
        "suite": suite,
        "policy": policy,
        "seeds": seeds,
        "workers": workers,
        "max_steps": max_steps,
        "env_kwargs": env_kwargs or {},
        "action_noise": (float(action_noise), int(noise_hold)),
    }
    try:
        with _datasets_root(root):
            records = _run_jobs(jobs, workers, policy_factory, f"{policy} demos on {env_id}", progress)
            ok = [r for r in records if r.get("status") == "ok"]
            commit, dirty = git_commit()
            hexdoor_meta = _hexdoor_metadata(request, records, dirty)
            report = _report(request, dataset_id, root, records, commit)
            if ok:
                first = minari.MinariDataset(ok[0]["data_path"])
                keys = sorted(next(iter(first.storage.get_episodes([0])))["infos"])
                hexdoor_meta["info_keys"] = list(info_keys([k for k in keys if k.startswith("reward_")]))
                metadata = _dataset_metadata(request, hexdoor_meta, ok, author, commit)
                data_dir = _combine(ok, dataset_id, work_root / "combined", metadata)
                final = _install(data_dir, root, dataset_id, overwrite)
                report["path"] = str(final)
                report["size_bytes"] = _dir_bytes(final / "data")
            report["wall_time_s"] = time.perf_counter() - t0
            final.mkdir(parents=True, exist_ok=True)
            atomic_write_json(final / REPORT_FILE, report)
    finally:
        shutil.rmtree(work_root, ignore_errors=True)
    if not ok:
        raise RuntimeError(f"every episode crashed; no dataset written (see {final / REPORT_FILE})")
    return to_jsonable(report)


def _run_jobs(
    jobs: list[dict[str, Any]],
    workers: int,
    policy_factory: Callable[[], Any] | None,
    desc: str,
    progress: bool,
) -> list[dict[str, Any]]:
    """Record every job's episode (in this process or a ``spawn`` pool), in seed order, with a bar."""
    from tqdm import tqdm

    records: list[dict[str, Any]] = []
    bar = tqdm(total=len(jobs), desc=desc, unit="ep", disable=not progress)

    def collect(rec: dict[str, Any]) -> None:
        records.append(rec)
        ok = sum(r.get("status") == "ok" for r in records)
        bar.set_postfix_str(f"recorded {ok}/{len(records)}")
        bar.update(1)

    try:
        if workers == 1:
            for job in jobs:
                collect(record_episode(job, policy_factory) if policy_factory else _record_job(job))
        else:
            ctx = multiprocessing.get_context("spawn")
            with ctx.Pool(processes=workers, initializer=_worker_init) as pool:
                for rec in pool.imap_unordered(_record_job, jobs, chunksize=1):
                    collect(rec)
    finally:
        bar.close()
    return sorted(records, key=lambda r: int(r["seed"]))


def _returns(records: Sequence[Mapping[str, Any]]) -> list[float]:
    return [float(r["return"]) for r in records if r.get("status") == "ok"]


def _hexdoor_metadata(
    request: Mapping[str, Any], records: Sequence[Mapping[str, Any]], dirty: bool | None
) -> dict[str, Any]:
    """The dataset metadata's ``hexdoor`` entry (``info_keys`` filled in once an episode is read)."""
    from hexdoor_env import fastpath
    from hexdoor_env.versions import package_versions

    returns = _returns(records)
    std, hold = request["action_noise"]
    return {
        "env_id": request["env_id"],
        "suite": request["suite"],
        "policy": request["policy"],
        "seeds": [r["seed"] for r in records if r.get("status") == "ok"],
        "crashed_seeds": [r["seed"] for r in records if r.get("status") != "ok"],
        "max_episode_steps": request["max_steps"],
        "env_kwargs": _jsonable_kwargs(request["env_kwargs"]),
        "action_noise": {"std": std, "hold_steps": hold},
        "info_keys": None,
        "termination_codes": {str(k or "none"): v for k, v in TERMINATION_CODES.items()},
        "phase_codes": dict(PHASE_CODES),
        "unknown_code": UNKNOWN_CODE,
        "git_dirty": dirty,
        "versions": package_versions(),
        "control_backend": fastpath.backend(),
        "return_mean": float(np.mean(returns)) if returns else None,
    }


def _report(
    request: Mapping[str, Any],
    dataset_id: str,
    root: Path,
    records: Sequence[Mapping[str, Any]],
    commit: str | None,
) -> dict[str, Any]:
    """``report.json``'s content (``path``, ``size_bytes`` and ``wall_time_s`` filled in later)."""
    ok = [r for r in records if r.get("status") == "ok"]
    returns = _returns(records)
    seeds = request["seeds"]
    return {
        "dataset_id": dataset_id,
        "datasets_root": str(root),
        "path": None,
        "env_id": request["env_id"],
        "suite": request["suite"],
        "policy": request["policy"],
        "seeds": [seeds[0], seeds[-1]],
        "episodes": len(seeds),
        "workers": request["workers"],
        "max_steps": request["max_steps"],
        "recorded": len(ok),
        "crashed": [r["seed"] for r in records if r.get("status") != "ok"],
        "outcomes": dict(Counter(str(r.get("outcome")) for r in records).most_common()),
        "total_steps": int(sum(int(r["steps"]) for r in ok)),
        "size_bytes": None,
        "ref_min_score": min(returns) if returns else None,
        "ref_max_score": max(returns) if returns else None,
        "code_permalink": commit,
        "wall_time_s": None,
        # data_path: the episode's temporary dataset, gone once combined
        "records": [{k: v for k, v in r.items() if k != "data_path"} for r in records],
    }


def _dataset_metadata(
    request: Mapping[str, Any],
    hexdoor_meta: dict[str, Any],
    ok: Sequence[Mapping[str, Any]],
    author: str,
    commit: str | None,
) -> dict[str, Any]:
    """Minari's metadata of the combined dataset: both reference scores, the code, the description."""
    policy = request["policy"]
    returns = _returns(ok)
    metadata: dict[str, Any] = {
        "algorithm_name": "hexdoor expert (policies/expert.py: the force-sensing state machine "
        "of Chen, Gao & Pan 2017)"
        if policy == "expert"
        else f"hexdoor policy {policy}",
        "author": {author},
        "requirements": _requirements(),
        "description": _description(
            request["env_id"],
            request["suite"],
            policy,
            hexdoor_meta["seeds"],
            request["max_steps"],
            hexdoor_meta["info_keys"],
            request["action_noise"],
        ),
        "ref_min_score": float(min(returns)),
        "ref_max_score": float(max(returns)),
        "num_episodes_average_score": len(ok),
        "hexdoor": hexdoor_meta,
    }
    if commit:
        metadata["code_permalink"] = commit
    return metadata


# ---------------------------------------------------------------------------
# Reading datasets back
# ---------------------------------------------------------------------------
def load_demo_dataset(dataset_id: str, root: str | os.PathLike[str] | None = None) -> Any:
    """``minari.load_dataset(dataset_id)`` under ``root`` (default: ``MINARI_DATASETS_PATH``).

    Raises:
        FileNotFoundError: no such dataset (the message names it, the root and the ids there).
    """
    minari = _minari()
    from minari.storage import get_dataset_path

    with contextlib.ExitStack() as stack:
        if root is not None:
            stack.enter_context(_datasets_root(Path(root).resolve()))
        where = get_dataset_path()
        if not (get_dataset_path(dataset_id) / "data").is_dir():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                known = sorted(minari.list_local_datasets())
            raise FileNotFoundError(
                f"no Minari dataset {dataset_id!r} under {where} (MINARI_DATASETS_PATH); "
                f"datasets there: {known or 'none'}"
            )
        return minari.load_dataset(dataset_id)


def dataset_env_id(dataset: Any) -> str | None:
    """The env id a dataset was recorded on (its ``env_spec``, else ``metadata["hexdoor"]``)."""
    spec = getattr(dataset.spec, "env_spec", None)
    if spec is not None:
        return str(spec.id)
    meta = dataset.storage.metadata.get("hexdoor") or {}
    env_id = meta.get("env_id")
    return None if env_id is None else str(env_id)


# ---------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``hexdoor demos``."""
    from hexdoor_env.scenario import SUITES

    p = argparse.ArgumentParser(
        prog="hexdoor demos",
        description="Record a policy's episodes (default: the expert's) as a Minari dataset (HDF5).",
    )
    p.add_argument("--policy", default="expert", help="a policy spec as for hexdoor eval (default: expert)")
    p.add_argument(
        "--env",
        default="HexDoor-v0",
        help="a registered hexdoor env id: HexDoor-v0 (default), HexDoorLocateHandle-v0, "
        "HexDoorLocateDoor-v0 or another (then with --dataset-id)",
    )
    p.add_argument("--suite", default="paper", choices=sorted(SUITES), help="scenario suite (default: paper)")
    p.add_argument("--episodes", type=int, default=10, help="number of episodes (default: 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode; episode i uses seed+i")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default: 1)")
    p.add_argument(
        "--out",
        default=None,
        help="datasets root, MINARI_DATASETS_PATH for the run (default: $MINARI_DATASETS_PATH or "
        "~/.minari/datasets)",
    )
    p.add_argument("--dataset-id", default=None, help="dataset id (default: hexdoor/<task>/expert-v0)")
    p.add_argument(
        "--max-steps", type=int, default=None, help="horizon in 20 ms steps (default: as registered)"
    )
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE", help="gym.make keyword args")
    p.add_argument(
        "--action-noise",
        type=float,
        default=0.0,
        metavar="STD",
        help="DART: the env runs each action plus N(0, STD^2) per wrench component; the dataset "
        "keeps the policy's own action (default: 0, none)",
    )
    p.add_argument(
        "--noise-hold", type=int, default=25, metavar="STEPS", help="steps a noise draw is held (default: 25)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset of the same id")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``hexdoor demos`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit status."""
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    from train.trainer import parse_assignments

    for name in ("episodes", "workers", "max_steps"):
        value = getattr(args, name)
        if value is not None and value < 1:
            print(f"hexdoor demos: --{name.replace('_', '-')} must be >= 1", file=sys.stderr)
            return 2
    try:
        report = record_demos(
            args.env,
            args.suite,
            args.episodes,
            args.seed,
            args.workers,
            args.out,
            policy=args.policy,
            dataset_id=args.dataset_id,
            max_steps=args.max_steps,
            env_kwargs=parse_assignments(args.env_kwargs),
            progress=not args.no_progress,
            overwrite=args.overwrite,
            action_noise=args.action_noise,
            noise_hold=args.noise_hold,
        )
    except (ValueError, ImportError, FileNotFoundError, FileExistsError) as exc:
        print(f"hexdoor demos: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"hexdoor demos: {exc}", file=sys.stderr)
        return 1
    size = report["size_bytes"] or 0
    print(f"dataset        {report['dataset_id']} ({report['recorded']}/{report['episodes']} episodes)")
    print(f"path           {report['path']}")
    print(f"steps          {report['total_steps']}")
    print(f"outcomes       {report['outcomes']}")
    if report["crashed"]:
        print(f"crashed seeds  {report['crashed']} (tracebacks in {REPORT_FILE})")
    print(f"returns        min {report['ref_min_score']:.3f}, max {report['ref_max_score']:.3f}")
    print(f"size on disk   {size / 1e6:.2f} MB")
    print(f"wall time      {report['wall_time_s']:.1f} s ({report['workers']} workers)")
    print(
        f"read it with   MINARI_DATASETS_PATH={report['datasets_root']} "
        f"minari.load_dataset({report['dataset_id']!r})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
