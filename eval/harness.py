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
  (what survives an interrupted run).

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

import multiprocessing
import os
import platform
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from eval.episode import VIDEO_FPS, VIDEO_SIZE, VIDEO_STEP_STRIDE, _run_job, run_episode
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
    RESULTS_JSON,
    RESULTS_MD,
    append_json_line,
    atomic_path,
    atomic_write_json,
    atomic_write_text,
    to_jsonable,
    write_results,
    write_trace,
)
from eval.records import CRASH, TERMINAL_PHASES, TIMEOUT, EpisodeRecord, without_trace
from eval.sb3_adapter import SB3PolicyAdapter, model_run_config
from eval.sb3_adapter import _worker_init as _worker_init
from eval.stats import Z95, estimation_errors, handle_lateral_offset, summarise, wilson_interval
from hexdoor_env import fastpath
from hexdoor_env.scenario import SUITES
from hexdoor_env.versions import package_versions

__all__ = [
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
) -> dict[str, Any]:
    """Evaluate a policy on ``episodes`` episodes of a suite and write the results into ``out_dir``.

    Episode ``i`` uses seed ``seed + i``.  With ``workers > 1`` the episodes run in
    ``spawn`` worker processes (``imap_unordered``; results sorted by seed); with
    ``workers == 1`` in this process.  The first episode is recorded (per-step
    trace for ``episode_traces.png``) and, with ``video``, filmed to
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

    Returns:
        The content of ``results.json`` (its fields: :func:`_results_document`).

    Raises:
        ValueError: bad counts, an unknown suite, policy spec or env, or an env other than
            the one the saved model was trained on (before any episode runs).
        ImportError: the policy's module cannot be imported.
        FileNotFoundError: a saved model that does not exist.
    """
    run = _resolve_run(
        policy_spec, suite, episodes, seed, workers, max_steps, env_kwargs, env_id, policy_kwargs
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    video_name = f"episode_{seed}.mp4" if video else None
    jobs = _episode_jobs(run, None if video_name is None else out / video_name)
    t0 = time.perf_counter()
    records = _run_episodes(jobs, run.workers, out / EPISODES_JSONL, f"{policy_spec} on {suite}", progress)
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


def _run_episodes(
    jobs: list[dict[str, Any]], workers: int, stream: Path, desc: str, progress: bool
) -> list[dict[str, Any]]:
    """Run the jobs, writing each record (less its trace) to the JSON-lines ``stream`` as it arrives.

    Returns:
        The records, in the order the episodes finished.
    """
    from tqdm import tqdm

    records: list[dict[str, Any]] = []
    bar = tqdm(total=len(jobs), desc=desc, unit="ep", disable=not progress)
    with stream.open("w", encoding="utf-8") as log:

        def collect(rec: dict[str, Any]) -> None:
            records.append(rec)
            append_json_line(log, without_trace(rec))
            ok = sum(bool(r.get("correct_outcome")) for r in records)
            bar.set_postfix_str(f"correct {ok}/{len(records)}")
            bar.update(1)

        try:
            _map_jobs(jobs, workers, collect)
        finally:
            bar.close()
    return records


def _map_jobs(jobs: list[dict[str, Any]], workers: int, collect: Callable[[dict[str, Any]], None]) -> None:
    """Run each job and pass its record to ``collect``: in this process, or in ``spawn`` workers."""
    if workers == 1:
        for job in jobs:
            collect(_run_job(job))
        return
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(processes=workers, initializer=_worker_init) as pool:
        for rec in pool.imap_unordered(_run_job, jobs, chunksize=1):
            collect(rec)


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
    files["episodes_jsonl"] = EPISODES_JSONL
    return files
