"""The per-episode record: what one episode of an evaluation found, as results.json stores it.

:class:`EpisodeRecord` is the typed record :func:`eval.episode.run_episode` fills in while the
episode runs; :meth:`EpisodeRecord.to_dict` is the JSON-safe dict written to ``results.json``
(``records``) and ``episodes.jsonl``.  Code that reads records back from JSON works on those dicts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from eval.output import to_jsonable

#: Phases a policy may report once it has finished or given up; the phase that preceded
#: them is the one the episode "ended in" (for a failure: the failing phase).
TERMINAL_PHASES = frozenset({"done", "stopped"})
#: Outcome of an episode that ran into ``max_episode_steps``.
TIMEOUT = "timeout"
#: Outcome of an episode whose code raised.
CRASH = "crash"

#: The keys every episode record has, in the order they are written.
RECORD_KEYS: tuple[str, ...] = (
    "seed",
    "suite",
    "policy",
    "scenario",
    "outcome",
    "termination",
    "force_limit_by",
    "is_success",
    "correct_outcome",
    "final_phase",
    "policy_phase_at_end",
    "phase_timeline",
    "stop_requested",
    "stop_reason",
    "estimates",
    "ground_truth",
    "door_yaw_error_deg",
    "door_normal_error_deg",
    "handle_error_mm",
    "peak_tool_force_n",
    "peak_tool_force_by_phase_n",
    "door_angle_max_rad",
    "peak_leaf_body_force_n",
    "sim_time_s",
    "wall_time_s",
    "steps",
    "error",
)


@dataclass
class EpisodeRecord:
    """One episode's record.

    Not frozen: the episode loop sets each field as it learns it, so a crashed episode keeps
    what it had reached.  The defaults are those of an episode that has not started.

    Attributes:
        seed: the ``reset`` seed.
        suite: the scenario suite.
        policy: the policy spec, as given.
        scenario: the scenario the env drew (``info["scenario"]``).
        outcome: the termination reason, ``"timeout"`` or ``"crash"``.
        termination: the env's termination reason (``"crash"`` for a crash).
        force_limit_by: for a ``force_limit`` termination, the limit that ended it: ``"tool"``
            (the F/T sensor's) or ``"leaf"`` (a pull door's leaf on the body or a leg;
            ``info["force_limit_by"]``); else None.
        is_success: the env's ``is_success``.
        correct_outcome: the env's ``correct_outcome`` (a safe stop is correct at a locked door).
        final_phase: the phase the policy ended in; a terminal ``"stopped"``/``"done"``
            resolves to the phase before it.
        policy_phase_at_end: the policy's phase at the end, raw.
        phase_timeline: ``[sim_time, phase]`` at each change of phase.
        stop_requested: whether the policy requested a stop.
        stop_reason: the policy's reason for it.
        estimates: the policy's estimates (JSON-safe).
        ground_truth: ``door_yaw_deg``, ``door_normal_start``, ``handle_origin_start``.
        door_yaw_error_deg: see :func:`eval.stats.estimation_errors` (``None`` without an estimate).
        door_normal_error_deg: likewise.
        handle_error_mm: likewise.
        peak_tool_force_n: the largest tool force of the episode.
        peak_tool_force_by_phase_n: phase -> the largest tool force of its steps.
        door_angle_max_rad: the largest door angle.
        peak_leaf_body_force_n: the largest contact force of a pull door's leaf on the robot's
            body and legs (0 at a push door; ``info["peak_leaf_body_force"]``; None where the
            env does not report it).
        sim_time_s: simulated time.
        wall_time_s: wall-clock time of the episode.
        steps: env steps.
        error: the traceback of a crash, else ``None``.
        trace: the per-step trace of a recorded episode; ``None``: not recorded (no ``trace`` key).
        video_error: the traceback of a failed video; ``None``: no ``video_error`` key.
        video_requested: whether a video was asked for (then the dict has a ``video`` key).
        video: the video file written, or ``None``.
    """

    seed: int
    suite: str
    policy: str
    scenario: dict[str, Any] | None = None
    outcome: str = CRASH
    termination: str | None = None
    force_limit_by: str | None = None
    is_success: bool = False
    correct_outcome: bool = False
    final_phase: str | None = None
    policy_phase_at_end: str | None = None
    phase_timeline: list[list[Any]] = field(default_factory=list)
    stop_requested: bool = False
    stop_reason: str | None = None
    estimates: dict[str, Any] = field(default_factory=dict)
    ground_truth: dict[str, Any] | None = None
    door_yaw_error_deg: float | None = None
    door_normal_error_deg: float | None = None
    handle_error_mm: float | None = None
    peak_tool_force_n: float | None = None
    peak_tool_force_by_phase_n: dict[str, float] = field(default_factory=dict)
    door_angle_max_rad: float | None = None
    peak_leaf_body_force_n: float | None = None
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    steps: int = 0
    error: str | None = None
    trace: list[dict[str, Any]] | None = None
    video_error: str | None = None
    video_requested: bool = False
    video: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """The JSON-safe dict of the record: :data:`RECORD_KEYS`, then ``trace``, ``video_error``, ``video``.

        The last three only where the record has them (see the attributes).
        """
        out: dict[str, Any] = {key: getattr(self, key) for key in RECORD_KEYS}
        if self.trace is not None:
            out["trace"] = self.trace
        if self.video_error is not None:
            out["video_error"] = self.video_error
        if self.video_requested:
            out["video"] = self.video
        return to_jsonable(out)


def without_trace(record: Mapping[str, Any]) -> dict[str, Any]:
    """A record dict without its ``trace`` (as results.json and episodes.jsonl store it)."""
    return {k: v for k, v in record.items() if k != "trace"}


def scenario_openable(scenario: Mapping[str, Any]) -> bool:
    """Whether a record's scenario dict is a door that can open (:attr:`Scenario.openable`).

    Fields a record lacks (``handle_jammed`` in records from before it existed) take their defaults.
    """
    from hexdoor_env.scenario import Scenario

    return Scenario.from_dict(scenario).openable
