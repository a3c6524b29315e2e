"""Evaluation harness: run a policy on a scenario suite, score it, write results, figures and video.

:func:`evaluate` runs ``episodes`` episodes with seeds ``seed, seed + 1, ...``
(each reproducible on its own, whatever the number of workers) in ``spawn``
worker processes, records a per-step trace of the first one (and its video if
asked), and writes into ``out_dir`` -- each file atomically (temp file in the
same directory, then ``os.replace``):

* ``results.json``: the summary (success rate with a Wilson 95 % interval,
  failures by phase and by termination, estimation errors, forces, timings,
  the paper's setting) and one record per episode;
* ``results.md``: the same as Markdown tables (:mod:`eval.report`);
* ``episode_traces.png``, ``success_by_yaw.png``, ``success_by_handle_offset.png``
  (:mod:`eval.figures`);
* ``episode_<seed>_trace.json``: the recorded episode's per-step trace;
* ``episode_<seed>.mp4`` with ``video=True``;
* ``episodes.jsonl``: one line per finished episode, appended as they arrive
  (what survives an interrupted run, and what ``resume=True`` continues from);
* ``eval_settings.json``: the run's settings, written first, which a resumed run must match.

The episodes run on a backend: ``"local"`` (this process, or ``spawn`` worker processes:
:mod:`eval.local_backend`) or ``"ray"`` (one Ray task per episode, on a local Ray instance or
a cluster: :mod:`eval.ray_backend`).  Both give the same records, field by field, but the wall
times, and both record an episode whose worker process died twice as a crash.

The rest of the harness lives in modules with one job each, whose public names this module
re-exports (``from eval.harness import run_episode`` keeps working):

* :mod:`eval.loading`: policy specs (:func:`load_policy`: ``"expert"``, ``"scripted"``, a
  ``"module:attribute"`` factory or a saved Stable-Baselines3 model) and the env a policy is
  evaluated on (:func:`resolve_env`);
* :mod:`eval.sb3_adapter`: :class:`SB3PolicyAdapter`, a saved SB3 model (PPO, SAC, ...,
  sb3-contrib's RecurrentPPO) behind the expert's interface, and the run's ``config.yml``;
* :mod:`eval.episode`: one episode (:func:`run_episode`);
* :mod:`eval.records`: the per-episode record (:class:`EpisodeRecord`);
* :mod:`eval.stats`: Wilson intervals, :func:`summarise`, estimation errors;
* :mod:`eval.output`: JSON-safe values, atomic writes, the video and the results files.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from eval.episode import VIDEO_FPS, VIDEO_SIZE, VIDEO_STEP_STRIDE, run_episode
from eval.episode import _phase_name as _phase_name
from eval.loading import (
    DEFAULT_ENV_ID,
    Policy,
    check_env_id,
    hexdoor_env_ids,
    load_policy,
    policy_run_config,
    resolve_env,
    resolve_policy,
)
from eval.output import (
    EPISODES_JSONL,
    RESULTS_HTML,
    RESULTS_JSON,
    RESULTS_MD,
    append_json_line,
    atomic_path,
    atomic_write_json,
    atomic_write_text,
    to_jsonable,
    trace_file_name,
    write_results,
    write_trace,
)
from eval.local_backend import map_jobs_local
from eval.records import CRASH, TERMINAL_PHASES, TIMEOUT, EpisodeRecord, without_trace
from eval.sb3_adapter import SB3PolicyAdapter, model_run_config
from eval.sb3_adapter import _worker_init as _worker_init
from eval.stats import Z95, estimation_errors, handle_lateral_offset, summarise, wilson_interval
from hexdoor_env import fastpath
from hexdoor_env.scenario import SUITES
from hexdoor_env.versions import package_versions

__all__ = [
    "BACKENDS",
    "CRASH",
    "DEFAULT_ENV_ID",
    "PAPER_SETTING",
    "TERMINAL_PHASES",
    "TIMEOUT",
    "VIDEO_FPS",
    "VIDEO_SIZE",
    "VIDEO_STEP_STRIDE",
    "Z95",
    "EpisodeRecord",
    "Policy",
    "SB3PolicyAdapter",
    "atomic_path",
    "atomic_write_json",
    "atomic_write_text",
    "check_env_id",
    "estimation_errors",
    "evaluate",
    "handle_lateral_offset",
    "hexdoor_env_ids",
    "load_policy",
    "model_run_config",
    "policy_run_config",
    "resolve_env",
    "resolve_policy",
    "run_episode",
    "summarise",
    "to_jsonable",
    "wilson_interval",
]

#: Where the episodes run: local worker processes, or Ray tasks.
BACKENDS = ("local", "ray")

#: The run's settings, which ``resume=True`` checks against the folder's.
EVAL_SETTINGS_JSON = "eval_settings.json"

#: The setting of Chen, Gao & Pan (2017), Sec. 4-5, for the reports.
PAPER_SETTING: dict[str, Any] = {
    "reference": (
        "Chen, Gao & Pan (2017), Novel Door-opening Method for Six-legged Robots Based on Only "
        "Force Sensing, Chinese Journal of Mechanical Engineering 30, doi:10.1007/s10033-017-0172-7"
    ),
    "door_height_m": 2.025,
    "door_width_m": 1.130,
    "door": "push door, 2025 x 1130 mm, with a door closer and a latch, lever handle",
    "closer": True,
    "latch": True,
    "locked": False,
    "handle_jammed": False,
    "door_yaw_deg": [-45.0, 45.0],
    "handle_height_m": [0.99, 1.03],
    "handle_side": "either",
    "results": (
        "one qualitative demonstration on one door (Figs 11-17); no success rate, no number of "
        "trials, no timing and no accuracy figures are reported"
    ),
}


def _suite_setting(suite: str) -> dict[str, Any]:
    """How the suite draws the paper's fields: each as fixed value, range or choice."""
    from hexdoor_env.scenario import Scenario

    dist = SUITES[suite]
    default = Scenario()
    out: dict[str, Any] = {}
    for name in (
        "door_height",
        "door_width",
        "closer_stiffness",
        "latch",
        "locked",
        "handle_jammed",
        "door_yaw_deg",
        "handle_height",
        "handle_side",
        "door_distance",
        "lateral_offset",
        "ft_noise_std",
        "opening",
    ):
        if name in dist.uniform:
            out[name] = {"uniform": list(dist.uniform[name])}
        elif name in dist.choice:
            out[name] = {"choice": list(dist.choice[name])}
        elif name in dist.fixed:
            out[name] = {"fixed": dist.fixed[name]}
        else:
            out[name] = {"fixed": getattr(default, name)}
    return out


def evaluate(
    policy_spec: str,
    suite: str,
    episodes: int,
    seed: int,
    workers: int,
    out_dir: str | os.PathLike[str],
    video: bool = False,
    progress: bool = True,
    *,
    max_steps: int | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    figures: bool = True,
    env_id: str | None = None,
    policy_kwargs: Mapping[str, Any] | None = None,
    backend: str = "local",
    address: str | None = None,
    resume: bool = False,
) -> dict[str, Any]:
    """Evaluate a policy on ``episodes`` episodes of a suite and write the results into ``out_dir``.

    Episode ``i`` uses seed ``seed + i``.  With ``workers > 1`` the episodes run in
    ``spawn`` worker processes (at most ``workers`` at a time; results sorted by seed); with
    ``workers == 1`` in this process; with ``backend="ray"`` as Ray tasks.  The first episode
    is recorded (per-step trace for ``episode_traces.png``) and, with ``video``, filmed to
    ``episode_<seed>.mp4``.

    Args:
        policy_spec: see :func:`load_policy`; for ``workers > 1`` it must be
            importable in a fresh process.
        suite: a key of :data:`hexdoor_env.scenario.SUITES`.
        episodes: number of episodes (>= 1).
        seed: seed of the first episode.
        workers: processes (>= 1).
        out_dir: output directory (created).
        video: film the first episode.
        progress: show a tqdm progress bar.
        max_steps: ``max_episode_steps`` of each episode (``None``: as registered).
        env_kwargs: further ``HexDoorEnv`` keyword arguments (picklable for workers), over a
            saved model's recorded ones (:func:`resolve_env`).
        figures: write the PNG figures.
        env_id: the env to run (see :func:`run_episode`); ``None``: the env a saved model's
            ``config.yml`` records, else :data:`DEFAULT_ENV_ID` (:func:`resolve_env`).
        policy_kwargs: keyword arguments of a ``module:attribute`` policy (picklable for workers).
        backend: ``"local"`` or ``"ray"`` (:data:`BACKENDS`).
        address: with ``backend="ray"``, a running cluster's address (``"auto"``, ``HOST:PORT``,
            ``ray://HOST:PORT``); ``None`` starts a local Ray instance of ``workers`` CPUs.
        resume: continue the run in ``out_dir``: the episodes its ``episodes.jsonl`` holds are
            kept, not run again (the settings must be those of ``eval_settings.json``).

    Returns:
        The content of ``results.json`` (its fields: :func:`_results_document`).

    Raises:
        ValueError: bad counts, an unknown suite, policy spec, env or backend, an env other
            than the one the saved model was trained on, an unreachable Ray address, or a
            ``resume`` into a folder of other settings (before any episode runs).
        ImportError: the policy's module cannot be imported.
        FileNotFoundError: a saved model that does not exist.
    """
    run = _resolve_run(
        policy_spec, suite, episodes, seed, workers, max_steps, env_kwargs, env_id, policy_kwargs
    )
    _check_backend(backend, address)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    finished = _start_or_resume(out, run, resume)
    video_name = f"episode_{seed}.mp4" if video else None
    jobs = _episode_jobs(run, None if video_name is None else out / video_name)
    t0 = time.perf_counter()
    records = run_jobs(
        jobs,
        out,
        f"{policy_spec} on {suite}",
        progress=progress,
        workers=run.workers,
        backend=backend,
        address=address,
        finished=finished,
    )
    total_wall = time.perf_counter() - t0
    records.sort(key=lambda r: int(r["seed"]))
    recorded = next((r for r in records if "trace" in r), None)
    light_records = [without_trace(r) for r in records]
    results = _results_document(run, light_records, total_wall)
    results["files"] = _write_episode_files(out, recorded, light_records, video_name, figures)
    write_results(out, results)
    return to_jsonable(results)


@dataclass(frozen=True)
class _Run:
    """The checked settings of an evaluation, as ``results.json`` records them."""

    policy_spec: str
    suite: str
    episodes: int
    seed: int
    #: worker processes, at most one per episode
    workers: int
    max_steps: int | None
    env_id: str
    env_kwargs: dict[str, Any]
    policy_kwargs: dict[str, Any]


def _resolve_run(
    policy_spec: str,
    suite: str,
    episodes: int,
    seed: int,
    workers: int,
    max_steps: int | None,
    env_kwargs: Mapping[str, Any] | None,
    env_id: str | None,
    policy_kwargs: Mapping[str, Any] | None = None,
) -> _Run:
    """Check :func:`evaluate`'s arguments and resolve the env, its keyword arguments and horizon.

    Raises:
        ValueError, ImportError, FileNotFoundError: as :func:`evaluate`, before any episode runs.
    """
    if episodes < 1:
        raise ValueError(f"episodes={episodes} must be >= 1")
    if workers < 1:
        raise ValueError(f"workers={workers} must be >= 1")
    if suite not in SUITES:
        raise ValueError(f"unknown suite {suite!r}; known: {sorted(SUITES)}")
    resolve_policy(policy_spec, policy_kwargs)  # a bad spec fails here, not once per episode
    env_id, kwargs = resolve_env(policy_spec, env_id, env_kwargs)
    if max_steps is None:
        import gymnasium as gym

        max_steps = gym.spec(env_id).max_episode_steps
    return _Run(
        policy_spec,
        suite,
        episodes,
        seed,
        min(workers, episodes),
        max_steps,
        env_id,
        kwargs,
        dict(policy_kwargs or {}),
    )


def _episode_jobs(run: _Run, video_path: Path | None) -> list[dict[str, Any]]:
    """The :func:`run_episode` keyword arguments of each episode: the first is recorded (and filmed)."""
    return [
        {
            "policy_spec": run.policy_spec,
            "suite": run.suite,
            "seed": run.seed + i,
            "record": i == 0,
            "video_path": str(video_path) if (video_path is not None and i == 0) else None,
            "max_steps": run.max_steps,
            "env_kwargs": dict(run.env_kwargs or {}),
            "env_id": run.env_id,
            "policy_kwargs": dict(run.policy_kwargs),
        }
        for i in range(run.episodes)
    ]


def _check_backend(backend: str, address: str | None) -> None:
    """Reject an unknown backend, an address without Ray, and an unreachable address, up front.

    Raises:
        ValueError: naming the value and what is allowed.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r} must be one of {list(BACKENDS)}")
    if address is not None:
        if backend != "ray":
            raise ValueError(f"address={address!r} needs backend='ray' (got {backend!r})")
        from eval.ray_backend import check_address

        check_address(address)


def _settings(run: _Run) -> dict[str, Any]:
    """What makes two runs' episodes the same: all of :class:`_Run` but the counts."""
    return to_jsonable(
        {
            "policy": run.policy_spec,
            "suite": run.suite,
            "env_id": run.env_id,
            "max_steps": run.max_steps,
            "env_kwargs": dict(run.env_kwargs),
            "policy_kwargs": dict(run.policy_kwargs),
        }
    )


def read_finished(stream: Path) -> dict[int, dict[str, Any]]:
    """The records an ``episodes.jsonl`` holds, by seed (a line torn by an interrupt is skipped)."""
    finished: dict[int, dict[str, Any]] = {}
    if not stream.is_file():
        return finished
    for line in stream.read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict) and isinstance(rec.get("seed"), int):
            finished[int(rec["seed"])] = rec
    return finished


def start_or_check_settings(path: Path, settings: Mapping[str, Any], resume: bool) -> None:
    """Write a run's settings to ``path``, or (``resume``) check them against the file's.

    Raises:
        ValueError: ``resume`` where the file is missing, or where its settings differ (naming
            each differing key with both values).
    """
    if not resume:
        atomic_write_json(path, settings)
        return
    if not path.is_file():
        raise ValueError(f"resume: {path.parent} holds no {path.name} (not a folder of this kind of run)")
    before = json.loads(path.read_text(encoding="utf-8"))
    differ = sorted(k for k in settings if before.get(k) != settings[k])
    if differ:
        shown = ", ".join(f"{k}: {before.get(k)!r} there, {settings[k]!r} now" for k in differ)
        raise ValueError(f"resume: the run in {path.parent} has other settings ({shown})")


def _start_or_resume(out: Path, run: _Run, resume: bool) -> dict[int, dict[str, Any]]:
    """Write the run's settings, or check them against the folder's; the episodes already finished.

    Raises:
        ValueError: ``resume`` into a folder whose settings differ (naming them), or that has none.
    """
    start_or_check_settings(out / EVAL_SETTINGS_JSON, _settings(run), resume)
    if not resume:
        return {}
    seeds = {run.seed + i for i in range(run.episodes)}
    return {s: r for s, r in read_finished(out / EPISODES_JSONL).items() if s in seeds}


def run_jobs(
    jobs: list[dict[str, Any]],
    out: Path,
    desc: str,
    *,
    progress: bool,
    workers: int,
    backend: str = "local",
    address: str | None = None,
    finished: Mapping[Any, dict[str, Any]] | None = None,
    stream_name: str = EPISODES_JSONL,
    key: Callable[[Mapping[str, Any]], Any] | None = None,
) -> list[dict[str, Any]]:
    """Run the jobs on a backend, writing each record (less its trace) to a JSON-lines stream.

    A recorded episode's trace is written to its own file as soon as it arrives, so a resumed
    run still has it.  Jobs whose key (default: the seed) is in ``finished`` are not run again:
    their records are taken from there (and the stream is appended to, not rewritten).

    Args:
        jobs: keyword arguments of :func:`run_episode`, one dict per episode.
        out: the output folder (the stream and the trace go there).
        desc: the progress bar's label.
        progress: show a tqdm progress bar.
        workers: local processes, or the local Ray instance's CPUs.
        backend: ``"local"`` or ``"ray"``.
        address: a Ray cluster's address (``None``: a local instance).
        finished: records of a previous run, by key.
        stream_name: the JSON-lines file in ``out``.
        key: a job's (and its record's) key in ``finished``; default the seed.

    Returns:
        The records (finished ones first), in the order the episodes finished.
    """
    from tqdm import tqdm

    key = key or (lambda item: int(item["seed"]))
    finished = dict(finished or {})
    records = [_with_trace(out, finished[key(job)], job) for job in jobs if key(job) in finished]
    todo = [job for job in jobs if key(job) not in finished]
    bar = tqdm(total=len(jobs), initial=len(records), desc=desc, unit="ep", disable=not progress)
    with (out / stream_name).open("a" if finished else "w", encoding="utf-8") as log:

        def collect(rec: dict[str, Any]) -> None:
            if "trace" in rec:
                write_trace(out, rec)
            records.append(rec)
            append_json_line(log, without_trace(rec))
            ok = sum(bool(r.get("correct_outcome")) for r in records)
            bar.set_postfix_str(f"correct {ok}/{len(records)}")
            bar.update(1)

        try:
            if backend == "ray" and todo:
                from eval.ray_backend import map_jobs_ray

                map_jobs_ray(todo, collect, address=address, num_cpus=workers)
            elif todo:
                map_jobs_local(todo, workers, collect)
        finally:
            bar.close()
    return records


def _with_trace(out: Path, record: dict[str, Any], job: Mapping[str, Any]) -> dict[str, Any]:
    """A finished record, with its trace read back from its file where the job records one."""
    path = out / trace_file_name(record["seed"])
    if job.get("record") and path.is_file():
        return {**record, "trace": json.loads(path.read_text(encoding="utf-8"))["trace"]}
    return record


def _results_document(run: _Run, light_records: list[dict[str, Any]], total_wall: float) -> dict[str, Any]:
    """The content of ``results.json`` (``files`` still empty).

    ``episodes``, ``env_id``, ``suite``, ``policy``, ``seed``, ``seeds``, ``max_steps``,
    ``workers``, ``env_kwargs``, ``failure_definition``, the :func:`summarise` fields
    (``success_rate``, ``success_ci95``, ``correct_outcome_rate``, ``correct_outcome_ci95``,
    ``failures_by_phase`` and ``failures_by_termination`` over episodes whose
    ``correct_outcome`` is false, ``door_yaw_error_deg`` / ``handle_error_mm``
    ``{mean, median, max, n}``, ``peak_tool_force_n {median, max}``,
    ``peak_tool_force_by_phase_n`` (phase -> ``{median, max, n}`` over the episodes that reached it),
    ``sim_time_s`` / ``wall_time_s {median, ...}``, ``realtime_factor``),
    ``total_wall_time_s``, ``throughput_sim_s_per_wall_s``, ``paper_setting``,
    ``suite_setting``, ``platform``, ``files`` and ``records`` (one per episode, no trace).
    """
    summary = summarise(light_records)
    sim_total = sum(float(r.get("sim_time_s") or 0.0) for r in light_records)
    return {
        "episodes": run.episodes,
        "env_id": run.env_id,
        "suite": run.suite,
        "policy": run.policy_spec,
        "seed": run.seed,
        "seeds": [run.seed, run.seed + run.episodes - 1],
        "max_steps": run.max_steps,
        "workers": run.workers,
        "env_kwargs": to_jsonable(dict(run.env_kwargs or {})),
        "policy_kwargs": to_jsonable(run.policy_kwargs),
        "failure_definition": "an episode whose correct_outcome is false (crashes included)",
        **summary,
        "total_wall_time_s": total_wall,
        "throughput_sim_s_per_wall_s": sim_total / total_wall if total_wall > 0 else None,
        "paper_setting": PAPER_SETTING,
        "suite_setting": _suite_setting(run.suite),
        "platform": _platform(),
        "files": {},
        "records": light_records,
    }


def _platform() -> dict[str, Any]:
    """Where the evaluation ran: Python, machine, CPUs, rendering, package versions, control backend."""
    return {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
        "argv": list(sys.argv),
        "versions": package_versions(),
        # The C kernels or the numpy reference: the same episodes, at different speeds.
        "control_backend": fastpath.backend(),
    }


def _write_episode_files(
    out: Path,
    recorded: Mapping[str, Any] | None,
    light_records: list[dict[str, Any]],
    video_name: str | None,
    figures: bool,
) -> dict[str, str]:
    """Write the recorded episode's trace and the figures into ``out``.

    Returns:
        ``results.json``'s ``files``: what each of the run's files is called.
    """
    files: dict[str, str] = {}
    if recorded is not None:
        files["trace"] = write_trace(out, recorded)
    if video_name is not None and (out / video_name).is_file():
        files["video"] = video_name
    if figures:
        from eval import figures as figs

        files.update(figs.write_figures(light_records, recorded, out))
    files["results_json"] = RESULTS_JSON
    files["results_md"] = RESULTS_MD
    files["results_html"] = RESULTS_HTML
    files["episodes_jsonl"] = EPISODES_JSONL
    return files
