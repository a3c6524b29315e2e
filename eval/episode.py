"""One episode of an evaluation: build the env, run the policy to the end, fill in its record.

:func:`run_episode` builds the env (``HexDoor-v0`` or a phase env) on a suite of
:data:`hexdoor_env.scenario.SUITES`, resets it with the episode's seed, runs the policy to
termination or truncation and returns the JSON-serialisable dict of its
:class:`~eval.records.EpisodeRecord` (outcome, final phase, phase timeline, estimation errors
against ``env.unwrapped.ground_truth()``, peak force, timings).  When the policy sets
``stop_requested`` the harness calls ``env.unwrapped.declare_blocked()`` and steps once more, so
the env ends the episode with termination ``"blocked"``.  An exception inside an episode is
caught and recorded as outcome ``"crash"`` with its traceback.

The steps, in order: :func:`_make_env`, the policy, :func:`_start`, the video's first frame,
:func:`_run_steps` (each step: :func:`_policy_step`, ``env.step``, :func:`_record_step`),
:func:`_score`; :func:`_record_crash` on an exception; :func:`_finish` in any case.
"""

from __future__ import annotations

import contextlib
import math
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import hexdoor_env  # noqa: F401  (registers the HexDoor envs, selects headless rendering)
from eval.loading import DEFAULT_ENV_ID, load_policy
from eval.output import VideoWriter, to_jsonable
from eval.records import CRASH, TERMINAL_PHASES, TIMEOUT, EpisodeRecord
from eval.stats import estimation_errors
from hexdoor_env.scenario import SUITES
from policies.expert_warm_start import warm_start

#: Rendered frame period in env steps: every 10th 20 ms step, played at 25 fps (a 5x time-lapse:
#: software rendering costs ~0.1 s a frame, and an expert episode lasts 2-3 minutes).
VIDEO_STEP_STRIDE = 10
VIDEO_FPS = 25.0
VIDEO_SIZE = (480, 360)


@dataclass
class _Episode:
    """What a running episode holds: its env, policy and video, and the env's latest ``info``."""

    env: Any = None
    policy: Any = None
    video: VideoWriter | None = None
    info: dict[str, Any] = field(default_factory=dict)


def run_episode(
    policy_spec: str,
    suite: str,
    seed: int,
    *,
    record: bool = False,
    video_path: str | None = None,
    max_steps: int | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    policy_factory: Callable[[], Any] | None = None,
    env_id: str = DEFAULT_ENV_ID,
    policy_kwargs: Mapping[str, Any] | None = None,
    fixed: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Run one episode and return its JSON-serialisable record.

    Args:
        policy_spec: see :func:`eval.loading.load_policy` (recorded as given).
        suite: a key of :data:`hexdoor_env.scenario.SUITES`.
        seed: the ``reset`` seed; the episode is a function of it.
        record: also return ``trace``, a per-step list of ``sim_time``, ``phase``,
            ``tool_tip`` and ``feet`` (world, m) and ``wrench`` (obs[0:6], RCS, N and N m).
        video_path: write an MP4 of the episode here (every ``VIDEO_STEP_STRIDE``-th step rendered).
        max_steps: ``max_episode_steps`` of the env (truncation = outcome ``"timeout"``);
            ``None``: the horizon ``env_id`` is registered with.
        env_kwargs: further ``HexDoorEnv`` keyword arguments.
        policy_factory: build the policy with this instead of ``load_policy(policy_spec)``.
        policy_kwargs: keyword arguments of a ``module:attribute`` policy (:func:`load_policy`).
        fixed: scenario fields fixed over the suite's rules (a sweep's cell); the other fields
            are the same draws as without them.
        env_id: ``HexDoor-v0`` or a phase env (``HexDoorLocateHandle-v0``,
            ``HexDoorLocateDoor-v0``).  Where the env starts mid-task (its
            ``expert_start_phase``), a policy with ``warm_start`` (the expert) is resumed in
            that phase by :func:`policies.expert_warm_start.warm_start`.

    Returns:
        :meth:`EpisodeRecord.to_dict <eval.records.EpisodeRecord.to_dict>` of the episode's
        record: ``seed``, ``suite``, ``policy``, ``scenario``, ``outcome``, ``termination``,
        ``is_success``, ``correct_outcome``, ``final_phase``, ``policy_phase_at_end``,
        ``phase_timeline``, ``stop_requested``, ``stop_reason``, ``estimates``,
        ``ground_truth``, ``door_yaw_error_deg``, ``door_normal_error_deg``,
        ``handle_error_mm``, ``peak_tool_force_n``, ``peak_tool_force_by_phase_n``,
        ``door_angle_max_rad``, ``peak_leaf_body_force_n``, ``sim_time_s``, ``wall_time_s``,
        ``steps``, ``error`` and,
        with ``record``, ``trace`` (see :class:`~eval.records.EpisodeRecord`).
    """
    t0 = time.perf_counter()
    rec = EpisodeRecord(seed=int(seed), suite=suite, policy=policy_spec, trace=[] if record else None)
    ep = _Episode()
    try:
        ep.env = _make_env(env_id, suite, max_steps, env_kwargs, video_path, fixed)
        ep.policy = (
            policy_factory() if policy_factory is not None else load_policy(policy_spec, policy_kwargs)
        )
        obs, truth = _start(ep, rec, int(seed))
        if video_path is not None:
            ep.video = VideoWriter(video_path, fps=VIDEO_FPS)
            ep.video.add(ep.env.render())
        terminated, door_max = _run_steps(ep, rec, obs)
        _score(rec, ep.policy, ep.info, terminated, door_max, truth)
    except Exception:
        _record_crash(rec)
    finally:
        _finish(rec, ep, t0)
    if video_path is not None:
        rec.video_requested = True
        rec.video = str(video_path) if Path(video_path).is_file() else None
    return rec.to_dict()


def _make_env(
    env_id: str,
    suite: str,
    max_steps: int | None,
    env_kwargs: Mapping[str, Any] | None,
    video_path: str | None,
    fixed: Mapping[str, Any] | None = None,
) -> Any:
    """The episode's env on the suite's scenarios (``fixed`` fields fixed), rendering for the video.

    Raises:
        ValueError: an unknown suite, or a fixed value outside its field's range.
    """
    if suite not in SUITES:
        raise ValueError(f"unknown suite {suite!r}; known: {sorted(SUITES)}")
    kwargs = dict(env_kwargs or {})
    if video_path is not None:
        kwargs["render_mode"] = "rgb_array"
        kwargs.setdefault("width", VIDEO_SIZE[0])
        kwargs.setdefault("height", VIDEO_SIZE[1])
        kwargs.setdefault("shadows", False)
    if max_steps is not None:
        kwargs["max_episode_steps"] = max_steps
    scenarios = SUITES[suite] if not fixed else SUITES[suite].with_rules(fixed=fixed)
    return gym.make(env_id, scenario_distribution=scenarios, **kwargs)


def _start(ep: _Episode, rec: EpisodeRecord, seed: int) -> tuple[NDArray[Any], Mapping[str, Any]]:
    """Reset the policy and the env, warm-start the policy, record the scenario and the ground truth.

    Returns:
        The first observation and the env's ground truth.
    """
    base = ep.env.unwrapped
    ep.policy.reset()
    obs, ep.info = ep.env.reset(seed=seed)
    warm_start(ep.policy, base, obs)
    rec.scenario = ep.info["scenario"]
    truth = base.ground_truth()  # before anything moves: the door shut, the handle at rest
    rec.ground_truth = {
        "door_yaw_deg": truth["door_yaw_deg"],
        "door_normal_start": truth["door_normal_start"],
        "handle_origin_start": truth["handle_origin_start"],
    }
    return obs, truth


def _run_steps(ep: _Episode, rec: EpisodeRecord, obs: NDArray[Any]) -> tuple[bool, float]:
    """Step the policy in the env until the episode terminates or is truncated.

    A stop the policy requests is declared to the env once (``declare_blocked()``), before the
    step that follows it.

    Returns:
        Whether the episode terminated (else it was truncated), and the door's largest angle.
    """
    door_max = float(ep.info["door_angle"])
    declared = False
    while True:
        phase, action = _policy_step(ep.policy, rec, obs, ep.info)
        if getattr(ep.policy, "stop_requested", False) and not declared:
            ep.env.unwrapped.declare_blocked()
            declared = True
        obs, _, terminated, truncated, ep.info = ep.env.step(action)
        door_max = max(door_max, _record_step(rec, phase, obs, ep.info))
        if ep.video is not None and rec.steps % VIDEO_STEP_STRIDE == 0:
            ep.video.add(ep.env.render())
        if terminated or truncated:
            return terminated, door_max


def _policy_step(
    policy: Any, rec: EpisodeRecord, obs: NDArray[Any], info: Mapping[str, Any]
) -> tuple[str, Any]:
    """The policy's phase and action for ``obs``; a new phase goes into the timeline.

    A recorded episode's trace starts with the first observation.
    """
    t_obs = float(info["sim_time"])
    action = policy.act(obs)
    phase = _phase_name(policy)
    timeline = rec.phase_timeline
    if not timeline or timeline[-1][1] != phase:
        timeline.append([t_obs, phase])
    if rec.trace is not None and not rec.trace:
        rec.trace.append(_trace_row(t_obs, phase, obs, info))
    return phase, action


def _record_step(rec: EpisodeRecord, phase: str, obs: NDArray[Any], info: Mapping[str, Any]) -> float:
    """Record one env step: the phase's peak tool force, steps, time and the trace's row.

    Returns:
        The door's angle after the step.
    """
    step_peak = float(info.get("step_peak_tool_force", 0.0))
    # the largest tool force of each phase's steps (the phase the policy acted in).
    # The step that ends a declared stop simulates nothing: no force to report for it.
    phase_peaks = rec.peak_tool_force_by_phase_n
    if info.get("termination") != "blocked" and step_peak > phase_peaks.get(phase, -1.0):
        phase_peaks[phase] = step_peak
    rec.steps += 1
    rec.sim_time_s = float(info["sim_time"])
    door_angle = float(info["door_angle"])
    if rec.trace is not None:
        rec.trace.append(_trace_row(float(info["sim_time"]), phase, obs, info))
    return door_angle


def _score(
    rec: EpisodeRecord,
    policy: Any,
    info: Mapping[str, Any],
    terminated: bool,
    door_max: float,
    truth: Mapping[str, Any],
) -> None:
    """Record how the finished episode ended and the errors of the policy's estimates."""
    reason = info.get("termination")
    rec.termination = reason
    if reason == "force_limit":
        rec.force_limit_by = str(info.get("force_limit_by") or "tool")  # envs without the key: the tool's
    rec.outcome = reason if terminated and reason is not None else TIMEOUT
    rec.is_success = bool(info["is_success"])
    rec.correct_outcome = bool(info["correct_outcome"])
    rec.door_angle_max_rad = door_max
    estimates = dict(getattr(policy, "estimates", None) or {})
    rec.estimates = to_jsonable(estimates)
    errors = estimation_errors(estimates, truth)
    rec.door_yaw_error_deg = errors["door_yaw_error_deg"]
    rec.door_normal_error_deg = errors["door_normal_error_deg"]
    env_error = info.get("door_normal_error_deg")
    if rec.door_normal_error_deg is None and env_error is not None and math.isfinite(float(env_error)):
        # A policy without its own estimate on HexDoorLocateDoor: the env's plane through the
        # policy's touches (computed from the observation) is the estimate that is scored.
        rec.door_normal_error_deg = float(env_error)
    rec.handle_error_mm = errors["handle_error_mm"]


def _record_crash(rec: EpisodeRecord) -> None:
    """Record the exception being handled: outcome ``"crash"`` and its traceback."""
    rec.outcome = CRASH
    rec.termination = CRASH
    rec.is_success = False
    rec.correct_outcome = False
    rec.error = traceback.format_exc()


def _finish(rec: EpisodeRecord, ep: _Episode, t0: float) -> None:
    """Record what the episode ended with (policy state, final phase, peak force, time); close it."""
    if ep.policy is not None:
        rec.policy_phase_at_end = _phase_name(ep.policy)
        rec.stop_requested = bool(getattr(ep.policy, "stop_requested", False))
        reason = getattr(ep.policy, "stop_reason", None)
        rec.stop_reason = None if reason is None else str(reason)
    rec.final_phase = _ending_phase(rec.phase_timeline)
    if ep.info:
        rec.peak_tool_force_n = float(ep.info.get("peak_tool_force", 0.0))
        leaf = ep.info.get("peak_leaf_body_force")  # None where the env does not report it
        rec.peak_leaf_body_force_n = None if leaf is None else float(leaf)
        rec.sim_time_s = float(ep.info.get("sim_time", rec.sim_time_s))
    if ep.video is not None:
        try:
            ep.video.close()
        except Exception:  # a video problem must not lose the episode
            rec.video_error = traceback.format_exc()
    if ep.env is not None:
        with contextlib.suppress(Exception):
            ep.env.close()
    rec.wall_time_s = time.perf_counter() - t0


def _phase_name(policy: Any) -> str:
    phase = getattr(policy, "phase", None)
    phase = getattr(phase, "value", phase)  # an Enum phase reads as its value
    return "unknown" if phase is None else str(phase)


def _ending_phase(timeline: Sequence[Sequence[Any]]) -> str | None:
    """The phase the episode ended in: the last one, or the one before a terminal pseudo-phase."""
    phases = [str(p) for _, p in timeline]
    for phase in reversed(phases):
        if phase not in TERMINAL_PHASES:
            return phase
    return phases[-1] if phases else None


def _trace_row(t: float, phase: str, obs: NDArray[Any], info: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "sim_time": t,
        "phase": phase,
        "tool_tip": np.asarray(info["tool_tip_world"], dtype=np.float64).tolist(),
        "feet": np.asarray(info["feet_world"], dtype=np.float64).tolist(),
        "wrench": np.asarray(obs[0:6], dtype=np.float64).tolist(),
    }


def crash_record(job: Mapping[str, Any], error: str) -> dict[str, Any]:
    """The record of a job's episode that ended without one of its own: a crash with ``error``.

    Used where :func:`run_episode` itself failed, and by the backends where the worker process
    running it died (:mod:`eval.local_backend`, :mod:`eval.ray_backend`).
    """
    return {
        "seed": job.get("seed"),
        "suite": job.get("suite"),
        "policy": job.get("policy_spec"),
        "outcome": CRASH,
        "termination": CRASH,
        "is_success": False,
        "correct_outcome": False,
        "error": error,
        **({"tag": job["tag"]} if "tag" in job else {}),
    }


def _run_job(job: dict[str, Any]) -> dict[str, Any]:
    """Run one job of :func:`eval.harness.evaluate` (module level so that ``spawn`` workers can pickle it).

    A job is the keyword arguments of :func:`run_episode`, and optionally a ``tag`` (any JSON
    value, e.g. a sweep's cell) that is copied into the record.
    """
    kwargs = {k: v for k, v in job.items() if k != "tag"}
    try:
        record = run_episode(**kwargs)
    except Exception:  # run_episode catches everything; this is the last line of defence
        return crash_record(job, traceback.format_exc())
    return {**record, **({"tag": job["tag"]} if "tag" in job else {})}
