"""The start stages of the guarded handle search: where a training curriculum starts an episode.

:class:`StartStages` is the part of :class:`~hexdoor_env.guarded_envs.GuardedMoveEnv` that draws
an episode's start stage (``START_STAGES``) and runs that stage's moves before the first decision.
It changes the start state only, never the physics, the rewards or success.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexdoor_env.guarded_actions import DIRECTIONS, DISTANCES, SPEEDS
from hexdoor_env.guarded_moves import GuardedMove
from hexdoor_env.phase_envs import HexDoorLocateDoorEnv, HexDoorLocateHandleEnv

FloatArray = NDArray[np.float64]

#: m, the sweep away from the handle of a reversal start (``easy_reversal``), one drawn per episode.
_REVERSAL_DISTANCES = (0.4, 0.8, 1.6)
#: m, the first sweep of a spiral start (``easy_spiral``), drawn among those that stop short of
#: the handle by ``_SPIRAL_MARGIN``; the second sweep goes twice as far the other way.
_SPIRAL_DISTANCES = (0.4, 0.8)
_SPIRAL_MARGIN = 0.1
#: m, handle distance from the tool of an easy start (:meth:`GuardedMoveEnv.set_easy_start_prob`).
EASY_HANDLE_DISTANCE = (0.2, 0.6)
#: The start stages of a training curriculum (:meth:`GuardedMoveEnv.set_start_stage_probs`),
#: nearest the goal first: the moves the env runs before the first decision, with the handle
#: ``stage_handle_distance`` away (default ``EASY_HANDLE_DISTANCE``), except in ``own`` (the
#: task's own start and handle distance).
#: ``at_neck``: touch the door, back 2 cm into the gap, sweep toward the handle until the neck
#: pushes back; ``in_gap``: touch, back 2 cm (the easy start); ``touched``: touch only;
#: ``own_near``: no move, the handle near; ``own``: the task's own start.
START_STAGES = ("at_neck", "in_gap", "touched", "own_near", "own")


class StartStages:
    """Start-stage draws and approaches of :class:`~hexdoor_env.guarded_envs.GuardedMoveEnv`."""

    # Set by GuardedMoveEnv (its constructor and its episode).
    task: str
    inner: HexDoorLocateHandleEnv | HexDoorLocateDoorEnv
    np_random: np.random.Generator
    easy_reversal: float
    easy_spiral: float
    stage_handle_distance: tuple[float, float]
    horizon_steps: int
    start_stage_probs: FloatArray
    _done: bool
    _start_stage: str = "own"
    _easy_reversal: bool = False
    _reversal_distance: float = 0.4
    _easy_spiral: bool = False
    _spiral_draw: float = 0.0
    _reset_info: Mapping[str, Any] = {}

    def _run(self, move: GuardedMove) -> Any:
        """Run one move to its end (GuardedMoveEnv's)."""
        raise NotImplementedError

    def set_easy_start_prob(self, prob: float) -> None:
        """Start a share ``prob`` of the next episodes in an easy state (a training curriculum).

        ``locate_handle`` only.  An easy start puts the handle ``EASY_HANDLE_DISTANCE`` away
        (0.2-0.6 m) and, before the first decision, runs two moves for the policy: forward until
        the door is touched, then 2 cm back into the door-lever gap (they are in the
        observation's move and contact history and in the episode's time).  One sweep the
        right way and one drop then take the turning pose.  A share ``easy_reversal`` (the
        constructor's) of them then sweeps 0.4, 0.8 or 1.6 m *away* from the handle, so that the
        policy also starts where a search that chose the wrong side must turn back
        (``info["easy_reversal"]``).  It changes the start state only,
        never the physics, the rewards or success; ``info["easy_start"]`` says which start an
        episode had.  Evaluation uses 0 (the default): the task's own start.
        """
        if not (math.isfinite(prob) and 0.0 <= prob <= 1.0):
            raise ValueError(f"easy start probability {prob!r} must be in [0, 1]")
        probs = [0.0] * len(START_STAGES)
        probs[START_STAGES.index("in_gap")] = float(prob)
        probs[START_STAGES.index("own")] = 1.0 - float(prob)
        self.set_start_stage_probs(probs)

    @property
    def _easy_start(self) -> bool:
        """Whether this episode started at a stage other than the task's own."""
        return self._start_stage != "own"

    @property
    def easy_start_prob(self) -> float:
        """The share of starts that are not the task's own (:meth:`set_start_stage_probs`)."""
        return 1.0 - float(self.start_stage_probs[-1])

    def set_start_stage_probs(self, probs: Any) -> None:
        """Draw the next episodes' starts from ``START_STAGES`` with these probabilities (training).

        ``locate_handle`` only.  A stage other than ``own`` puts the handle
        ``stage_handle_distance`` away (the constructor's, default ``EASY_HANDLE_DISTANCE``:
        0.2-0.6 m; run 17 of ``docs/learning.md`` used the task's own range, 0.2-1.5 m) and
        runs that stage's moves before the first decision
        (``START_STAGES``); each stage is one decision farther from the goal than the one before,
        so that a reverse curriculum (``train/curriculum.py``, ``staged``) can add one decision at a
        time.  The moves are in the observation's move and contact history and in the episode's
        time; the physics, the rewards and success never change.  ``info["start_stage"]`` is the
        stage's index.  Evaluation uses the default, all ``own``.

        Raises:
            ValueError: another task, or not ``len(START_STAGES)`` finite non-negative numbers
                summing to 1.
        """
        if self.task != "locate_handle":
            raise ValueError(f"easy starts exist for task 'locate_handle' only, not {self.task!r}")
        p = np.asarray(probs, dtype=np.float64)
        if p.shape != (len(START_STAGES),) or not np.all(np.isfinite(p)) or np.any(p < 0.0):
            raise ValueError(
                f"start stage probabilities {np.asarray(probs).tolist()} must be {len(START_STAGES)} "
                f"finite numbers >= 0, one per stage {START_STAGES}"
            )
        if abs(float(p.sum()) - 1.0) > 1e-6:
            raise ValueError(f"start stage probabilities {p.tolist()} sum to {p.sum():g}, not 1")
        self.start_stage_probs = p / p.sum()

    def _inner_reset(
        self, seed: int | None, options: Mapping[str, Any] | None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """The inner reset; the handle ``stage_handle_distance`` away for a start stage but ``own``."""
        # Drawn every episode, used or not: common random numbers.
        draw, reversal, ladder = (float(v) for v in self.np_random.random(3))
        cumulative = np.cumsum(self.start_stage_probs)
        stage = min(int(np.searchsorted(cumulative, draw, side="right")), len(START_STAGES) - 1)
        self._start_stage = START_STAGES[stage] if self.task == "locate_handle" else "own"
        in_gap = self._start_stage == "in_gap"
        self._easy_reversal = in_gap and reversal < self.easy_reversal
        self._reversal_distance = _REVERSAL_DISTANCES[min(int(ladder * 3), 2)]
        self._easy_spiral = in_gap and self.easy_reversal <= reversal < self.easy_reversal + self.easy_spiral
        self._spiral_draw = ladder
        if not self._easy_start:
            return self.inner.reset(seed=seed, options=options)
        inner = self.inner
        assert isinstance(inner, HexDoorLocateHandleEnv)
        saved = inner.handle_distance
        inner.handle_distance = self.stage_handle_distance
        try:
            return inner.reset(seed=seed, options=options)
        finally:
            inner.handle_distance = saved

    def _easy_approach(self) -> None:
        """A start stage's moves before the first decision (``START_STAGES``).

        An ``in_gap`` start needs both the touch and the 2 cm back-off: a sweep that starts at the
        touch (the tool lightly against the door) ends at once on the door's friction or its drop
        misses the lever (8 of 8 such seeds measured), so that stage leaves the back-off to the
        policy (``touched``) rather than skipping it.
        """
        stage = START_STAGES.index(self._start_stage)
        forward = GuardedMove(DIRECTIONS[4].copy(), 0.2, SPEEDS[0])
        back = GuardedMove(DIRECTIONS[5].copy(), 0.02, SPEEDS[1])
        moves = [forward, back][: max(0, 3 - stage)]
        # The handle is on the robot's left for a positive offset (phase env's info).
        toward = 1 if float(self._reset_info.get("handle_offset", 0.0)) > 0.0 else 0  # left / right
        if self._start_stage == "at_neck":
            moves.append(GuardedMove(DIRECTIONS[toward].copy(), DISTANCES[-1], SPEEDS[1]))
        if self._easy_reversal:
            moves.append(GuardedMove(DIRECTIONS[1 - toward].copy(), self._reversal_distance, SPEEDS[1]))
        moves += self._spiral_moves(toward)
        # The horizon counts from the first decision: the approach never uses it up.
        horizon, self.horizon_steps = self.horizon_steps, 2**62
        try:
            for move in moves:
                if self._done:
                    return
                self._run(move)
        finally:
            self.horizon_steps = horizon

    def _spiral_moves(self, toward: int) -> list[GuardedMove]:
        """A spiral start's two sweeps: d one way, 2d the other, both short of the handle.

        The first way is toward or away from the handle alike (``_spiral_draw`` below or above
        one half), so that, as after the policy's own two sweeps, the handle lies beyond d on
        either side of the start.  None where no d of ``_SPIRAL_DISTANCES`` stops short of
        the handle; the episode is then not marked a spiral start (``info["easy_spiral"]``).
        """
        if not self._easy_spiral:
            return []
        distance = abs(float(self._reset_info.get("handle_offset", 0.0)))
        fits = [d for d in _SPIRAL_DISTANCES if d <= distance - _SPIRAL_MARGIN]
        if not fits:
            self._easy_spiral = False
            return []
        draw = self._spiral_draw
        first = toward if draw < 0.5 else 1 - toward
        d = fits[min(int((2.0 * draw) % 1.0 * len(fits)), len(fits) - 1)]
        return [
            GuardedMove(DIRECTIONS[first].copy(), d, SPEEDS[1]),
            GuardedMove(DIRECTIONS[1 - first].copy(), 2.0 * d, SPEEDS[1]),
        ]


def checked_distance_range(value: Any) -> tuple[float, float]:
    """``stage_handle_distance`` as (low, high) m.

    Raises:
        ValueError: not two finite numbers with 0 <= low <= high.
    """
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"stage_handle_distance={value!r} must be (low, high) in m") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
        raise ValueError(f"stage_handle_distance={value!r} must be (low, high) m with 0 <= low <= high")
    return lo, hi


def own_start_probs() -> FloatArray:
    """Start stage probabilities with every start the task's own."""
    probs = np.zeros(len(START_STAGES))
    probs[-1] = 1.0
    return probs
