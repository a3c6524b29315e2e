"""Decision-level phase environments: one action is one guarded move.

The paper's searches (Fig. 4) are sequences of guarded moves that end on a force pulse:
touch the door, back off into the door-lever gap, slide sideways until the neck pushes
back, drop onto the lever.  At 50 Hz a search is thousands of decisions; here it is tens.
:class:`GuardedMoveEnv` wraps a 50 Hz phase env (``HexDoorLocateHandle-v0`` or
``HexDoorLocateDoor-v0``) and runs, for each action, the same Eq. (7) control underneath
(20 control ticks of 1 ms per inner step) until the move arrives, a force pulse ends it
(the expert's touch rule), or the inner episode ends.  Physics, sensors, the ground truth
of the rewards and success are the inner env's.

Registered ids (:func:`register_guarded_envs`):

* ``HexDoorLocateHandleGuarded-v0``: the handle search (``task="locate_handle"``);
* ``HexDoorLocateDoorGuarded-v0``: the door-plane search (``task="locate_door"``).
"""

from __future__ import annotations

import math
from collections.abc import Generator, Mapping
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle
from numpy.typing import NDArray

from hexdoor_env.door_env import OBSERVATION_SIZE, OBSERVATION_SLICES
from hexdoor_env.geometry import DEFAULT_GEOMETRY
from hexdoor_env.guarded_actions import (
    DIRECTION_NAMES,
    DIRECTIONS,
    DISTANCES,
    MAX_SPEED,
    MIN_DISTANCE,
    MIN_SPEED,
    SPEEDS,
    TOUCH_DIRECTIONS,
    decode_action,
)
from hexdoor_env.guarded_moves import (
    ARRIVE_TOLERANCE,
    MOVE_OUTCOMES,
    GuardedMove,
    PRESS_LIMIT,
    GuardedMoveController,
    MoveResult,
    SearchMemory,
    allowed_distance,
)
from hexdoor_env.guarded_starts import (
    EASY_HANDLE_DISTANCE,
    START_STAGES,
    StartStages,
    checked_distance_range,
    own_start_probs,
)
from hexdoor_env.phase_envs import (
    LOCATE_DOOR_STEPS,
    LOCATE_HANDLE_STEPS,
    HexDoorLocateDoorEnv,
    HexDoorLocateHandleEnv,
)

__all__ = [
    "DIRECTIONS",
    "DIRECTION_NAMES",
    "DISTANCES",
    "EASY_HANDLE_DISTANCE",
    "GUARDED_LOCATE_DOOR_ID",
    "GUARDED_LOCATE_HANDLE_ID",
    "MOVE_OUTCOMES",
    "SEARCH_BOXES",
    "SPEEDS",
    "START_STAGES",
    "TOUCH_DIRECTIONS",
    "GuardedMove",
    "GuardedMoveEnv",
    "MoveResult",
    "decode_action",
    "register_guarded_envs",
]

FloatArray = NDArray[np.float64]

GUARDED_LOCATE_HANDLE_ID = "HexDoorLocateHandleGuarded-v0"
GUARDED_LOCATE_DOOR_ID = "HexDoorLocateDoorGuarded-v0"
#: Decisions per episode before truncation (the simulated-time horizon is the inner env's).
MAX_DECISIONS = 60

#: m, the search box of each task: the body's position relative to its start, per odometry axis
#: (x_low, x_high, y_low, y_high, z_low, z_high).  A move is cut where it would leave the box.
#: ``locate_handle``: sideways past the farthest handle the env places (1.5 m) with a margin,
#: within 0.15 m of the start height (the tool works across the 0.99-1.03 m handle band), up to
#: 0.15 m back from the start (the door is 0.10-0.13 m in front).  ``locate_door``: 0.6 m to
#: either side and 0.3 m up or down (the three touches need 0.2 m between them), up to 0.4 m
#: back.  Neither box cuts a move of the scripted searches.
SEARCH_BOXES: dict[str, tuple[float, float, float, float, float, float]] = {
    "locate_handle": (-1.7, 1.7, -0.15, 0.15, -0.4, 0.15),
    "locate_door": (-0.6, 0.6, -0.3, 0.3, -1.6, 0.4),
}


class GuardedMoveEnv(StartStages, gym.Env[FloatArray, Any], EzPickle):
    r"""A 50 Hz hexdoor phase env driven by guarded moves: tens of decisions per search.

    ## Description
    Each action is one guarded move of the tool in the robot's odometry frame (its frame at
    the episode's start; in ``locate_handle`` that frame is aligned with the door).  The move
    runs the inner env's 50 Hz control (Eq. 7 at 1 kHz, the 3-3 gait) with a P loop that
    drives the body along the move's line at the move's speed and holds the start orientation,
    until one of:

    - ``arrived``: the body is within 4 mm of the end point;
    - ``pulse``: the force against the motion rises above its value at the move's start by
      more than the touch threshold (the expert's rule:
      one step with all feet settled, two steps otherwise and then held still until the feet
      have settled to confirm, or at once above 2.5 times the threshold), or the contact force
      grows by more than ``guard_force`` over its value at the move's start, in any direction,
      or is above ``press_limit`` and against the motion (moves that each begin pressed cannot
      ratchet the force up to ``force_limit``);
      the body then backs off at 1 cm/s until that force is below half the threshold (at most
      1 cm: the tool stays at the contact, lightly) and holds there;
    - ``stalled``: less than 3 mm of progress in 1 s, or ``distance / speed + 5 s`` elapsed;
    - ``episode_end``: the inner episode ended (success, ``force_limit``, ...) or its horizon
      of simulated time ran out.

    A move that would take the body out of the task's *search box* (``search_box``: a box about
    the body's start, ``SEARCH_BOXES``) is cut at the box's face; ``info["move_clipped"]`` says
    so, and a move that cannot go any farther holds still for ``settle_steps``.  The box keeps a
    search where the paper keeps it (the tool at the handle band, near the door), so a move
    away from the door costs seconds, not tens of seconds.

    After ``arrived``, ``pulse`` and ``stalled`` the body holds still for ``settle_steps`` steps,
    so a pose reached at the end of a move (the turning pose on the lever) can be scored.  At
    reset the sensor is tared as the expert does (10 steps held still, 50 if the noise sets the
    threshold): the bias is subtracted and the threshold is ``max(touch_force, 5 sigma)``.  In
    ``locate_door`` the threshold is at least the inner env's ``touch_force`` (6 N), so that
    every move that ends on a pulse is also a touch event of the inner detector.

    ## Action Space
    ``action_mode="discrete"`` (default): ``MultiDiscrete([6, 8])``: the direction
    (``DIRECTION_NAMES``: right, left, up, down, forward, back) and the distance (``DISTANCES``:
    0.01-1.6 m).  The speed follows the direction, as in the expert's searches: forward and down,
    the moves that press into what they meet, at its touch speed (0.03 m/s), the others at its
    search speed (0.08 m/s).

    ``action_mode="continuous"``: ``Box(-1, 1, (5,))``: a direction (components 0-2, normalised;
    a zero vector holds still for ``settle_steps``), the distance (component 3, log-scale from
    5 mm at -1 to ``max_distance`` at +1) and the speed (component 4, linear from 0.02 to 0.10 m/s).

    :meth:`guarded_move` runs one move given in SI units.

    ## Observation Space
    ``Box(-inf, inf, (49 + 3 + 8 + 8 K + 8,))`` (``6 + ...`` with ``base_observation=False``),
    float64, laid out in ``observation_structure``:

    | part | size | meaning |
    |---|---|---|
    | ``base`` | 49 or 0 | the inner env's observation (F/T wrench and proprioception) |
    | ``ft_wrench`` | 0 or 6 | with ``base_observation=False`` instead: the tared F/T wrench (N, N m) |
    | ``tool_tip`` | 3 | tool tip, odometry (m) |
    | ``last_move`` | 8 | direction (3), distance asked and travelled (m), outcome one-hot (3) |
    | ``contacts`` | 8 K | the last K pulses, newest first (below) |
    | ``explored`` | 6 | lowest, then highest tool tip reached per odometry axis, from the tip (m) |
    | ``progress`` | 2 | m since the last pulse, simulated s since reset / 100 |

    A contact slot holds the tip at the pulse relative to the current tip (3, m), the bias-free
    force's direction (3, RCS), ``|F|`` / threshold and 1 (0 in an empty slot).  The outcome
    one-hot is (arrived, pulse, stalled).  Everything is computed from the observation stream
    and the robot's own commands: no ground truth.

    ## Rewards
    The reward is the sum of the ``info["reward_*"]`` terms: the inner env's terms summed over
    the move's 50 Hz steps (their names as in the inner env) plus ``reward_time`` =
    ``-w_time`` x the move's simulated seconds and ``reward_failure``: when the episode
    ends in a failure (``force_limit``, ``fall``, ``sim_unstable``, ``blocked``), ``-w_time`` x
    the simulated seconds left before the horizon would have cut it, so that no failure pays
    better than searching on until the horizon (0 otherwise).

    ## Episode End
    As the inner env: success, ``force_limit``, ``fall``, ``sim_unstable`` end it
    (``info["termination"]``).  Truncation: the inner env's horizon of simulated time
    (``horizon_steps`` 50 Hz steps) or ``max_episode_steps`` decisions (60, registered).

    ``info`` is the inner env's info at the move's last step, plus ``decision_sim_time`` (s of
    this move), ``move_outcome``, ``move_travelled`` (m), ``move_steps`` and ``contact_events``.

    ## Arguments
    | argument | default | meaning |
    |---|---|---|
    | task | ``"locate_handle"`` | ``"locate_handle"`` or ``"locate_door"`` (the inner env) |
    | action_mode | ``"discrete"`` | ``"discrete"`` or ``"continuous"`` |
    | contact_history | 4 | K, pulses kept in the observation |
    | settle_steps | 8 | steps held still after a move |
    | touch_force | 3.5 | N, least pulse threshold (the expert's) |
    | guard_force | 30.0 | N, contact force that ends any move |
    | press_limit | 100.0 | N, contact force that ends a move pressing into it, from any start |
    | max_distance | 1.6 | m, longest move of the continuous action |
    | search_box | ``SEARCH_BOXES[task]`` | m, (x_lo, x_hi, y_lo, y_hi, z_lo, z_hi) about the start |
    | easy_reversal | 0.0 | share of easy starts that also sweep away from the handle (training) |
    | easy_spiral | 0.0 | share of easy starts that sweep d one way, 2d back, short of the handle (training) |
    | stage_handle_distance | (0.2, 0.6) | m, handle distance of the start stages but ``own`` (training) |
    | w_time | 0.1 | reward per simulated second (a cost) |
    | horizon_steps | inner's | 50 Hz steps of simulated time before truncation (12000 / 4000) |
    | base_observation | True | include the 49-float 50 Hz observation (False: only its tared wrench) |
    | others | | passed to the inner env (``scenario_distribution``, ``handle_distance``, ...) |

    ## Version History
    - v0: first release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}  # noqa: RUF012

    # Per-episode state (set by _clear_episode).
    _obs: FloatArray
    _start_position: FloatArray
    _inner_steps: int
    _sim_time: float
    _sim_time0: float
    _terminated: bool
    _truncated: bool
    _done: bool
    _last_info: dict[str, Any]
    _sums: dict[str, float]

    def __init__(
        self,
        *,
        task: str = "locate_handle",
        action_mode: str = "discrete",
        contact_history: int = 4,
        settle_steps: int = 8,
        touch_force: float = 3.5,
        guard_force: float = 30.0,
        press_limit: float = PRESS_LIMIT,
        max_distance: float = 1.6,
        w_time: float = 0.1,
        horizon_steps: int | None = None,
        base_observation: bool = True,
        search_box: tuple[float, float, float, float, float, float] | str | None = "default",
        easy_reversal: float = 0.0,
        easy_spiral: float = 0.0,
        stage_handle_distance: tuple[float, float] = EASY_HANDLE_DISTANCE,
        render_mode: str | None = None,
        **inner_kwargs: Any,
    ) -> None:
        EzPickle.__init__(
            self,
            task=task,
            action_mode=action_mode,
            contact_history=contact_history,
            settle_steps=settle_steps,
            touch_force=touch_force,
            guard_force=guard_force,
            press_limit=press_limit,
            max_distance=max_distance,
            w_time=w_time,
            horizon_steps=horizon_steps,
            base_observation=base_observation,
            search_box=search_box,
            easy_reversal=easy_reversal,
            easy_spiral=easy_spiral,
            stage_handle_distance=stage_handle_distance,
            render_mode=render_mode,
            **inner_kwargs,
        )
        inner_cls: type[HexDoorLocateHandleEnv] | type[HexDoorLocateDoorEnv]
        if task == "locate_handle":
            inner_cls, default_horizon = HexDoorLocateHandleEnv, LOCATE_HANDLE_STEPS
        elif task == "locate_door":
            inner_cls, default_horizon = HexDoorLocateDoorEnv, LOCATE_DOOR_STEPS
        else:
            raise ValueError(f"task={task!r} must be 'locate_handle' or 'locate_door'")
        if action_mode not in ("discrete", "continuous"):
            raise ValueError(f"action_mode={action_mode!r} must be 'discrete' or 'continuous'")
        if contact_history < 1:
            raise ValueError(f"contact_history={contact_history!r} must be >= 1")
        if settle_steps < 0:
            raise ValueError(f"settle_steps={settle_steps!r} must be >= 0")
        if not (math.isfinite(touch_force) and touch_force > 0.0):
            raise ValueError(f"touch_force={touch_force!r} N must be > 0")
        if not (math.isfinite(guard_force) and guard_force > touch_force):
            raise ValueError(f"guard_force={guard_force!r} N must be > touch_force ({touch_force!r} N)")
        if not (math.isfinite(press_limit) and press_limit > guard_force):
            raise ValueError(f"press_limit={press_limit!r} N must be > guard_force ({guard_force!r} N)")
        if not (math.isfinite(max_distance) and MIN_DISTANCE < max_distance <= 3.0):
            raise ValueError(f"max_distance={max_distance!r} m must be in ({MIN_DISTANCE}, 3.0] m")
        self.search_box = _checked_box(task, search_box)
        if not (math.isfinite(easy_reversal) and 0.0 <= easy_reversal <= 1.0):
            raise ValueError(f"easy_reversal={easy_reversal!r} must be in [0, 1]")
        self.easy_reversal = float(easy_reversal)
        if not (math.isfinite(easy_spiral) and 0.0 <= easy_spiral <= 1.0 - self.easy_reversal):
            top = 1.0 - self.easy_reversal
            raise ValueError(f"easy_spiral={easy_spiral!r} must be in [0, 1 - easy_reversal] = [0, {top:g}]")
        self.easy_spiral = float(easy_spiral)
        self.stage_handle_distance = checked_distance_range(stage_handle_distance)
        horizon = default_horizon if horizon_steps is None else int(horizon_steps)
        if horizon < 1:
            raise ValueError(f"horizon_steps={horizon_steps!r} must be >= 1")
        self.task = task
        self.action_mode = action_mode
        self.render_mode = render_mode
        self.inner = inner_cls(render_mode=render_mode, **inner_kwargs)
        self.geometry = getattr(self.inner, "geometry", DEFAULT_GEOMETRY)
        self.contact_history = int(contact_history)
        self.settle_steps = int(settle_steps)
        self.touch_force = float(touch_force)
        self.guard_force = float(guard_force)
        self.press_limit = float(press_limit)
        if self.press_limit >= self.inner.force_limit:
            limit = self.inner.force_limit
            raise ValueError(f"press_limit={press_limit!r} N must be < the inner force_limit ({limit:g} N)")
        self.max_distance = float(max_distance)
        self.w_time = float(w_time)
        self.horizon_steps = horizon
        self.expert_start_phase = self.inner.expert_start_phase
        self.start_stage_probs = own_start_probs()
        if action_mode == "discrete":
            self.action_space: spaces.Space[Any] = spaces.MultiDiscrete([len(DIRECTIONS), len(DISTANCES)])
        else:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(5,), dtype=np.float32)
        self.base_observation = bool(base_observation)
        self.observation_structure = {
            "base": OBSERVATION_SIZE if self.base_observation else 0,
            "ft_wrench": 0 if self.base_observation else 6,
            "tool_tip": 3,
            "last_move": 8,
            "contacts": 8 * self.contact_history,
            "explored": 6,
            "progress": 2,
        }
        size = sum(self.observation_structure.values())
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float64)
        self._inner_reward_names = tuple(self.inner._reward_names())
        self._reward_names = (*self._inner_reward_names, "reward_time", "reward_failure")
        md = self.inner.controller.body.params
        self.moves = GuardedMoveController(
            geometry=self.geometry,
            max_speed=md.max_speed,
            max_turn_rate=md.max_turn_rate,
            step_dt=float(self.inner.frame_skip * self.inner.controller.dt),
            guard_force=self.guard_force,
            press_limit=self.press_limit,
            touch_count=self._touch_count if task == "locate_door" else None,
        )
        self.memory = SearchMemory(self.contact_history)
        self._clear_episode()

    # ------------------------------------------------------------------
    # Gymnasium API
    # ------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """Reset the inner env (same seed, same scenario) and tare the sensor; see the class docstring."""
        super().reset(seed=seed)
        obs, info = self._inner_reset(seed, options)
        self._clear_episode()  # the start drawn by _inner_reset stays
        self._obs = obs
        self._sim_time0 = float(info["sim_time"])
        self.moves.start(obs, threshold=self.touch_force)
        self._start_position = self.moves.position()
        self.memory.track(self.moves.tip())
        self._last_info = info
        self._reset_info = info
        self._tare()
        if self._easy_start:
            self._easy_approach()
            info = self._last_info
            self._inner_steps = 0  # the horizon counts from the first decision
        info = self._decision_info(
            info, MoveResult("arrived", 0.0, 0, np.zeros(3), self.moves.tip(), self.moves.position()), 0.0
        )
        if self._done:  # an easy start's approach ended the episode (a fall, ...): the task's own start
            probs = self.start_stage_probs
            self.start_stage_probs = own_start_probs()
            try:
                return self.reset(seed=seed, options=options)
            finally:
                self.start_stage_probs = probs
        return self._observation(), info

    def step(self, action: Any) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        """Run one guarded move (see the class docstring)."""
        if self._done:
            raise RuntimeError("step() after the episode ended: call reset()")
        return self._run(self.decode_action(action))

    def guarded_move(
        self, direction: Any, distance: float, speed: float = SPEEDS[0]
    ) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        """Run one move of ``distance`` m along ``direction`` (odometry) at ``speed`` m/s: a step."""
        move = self._checked_move(direction, distance, speed)
        if self._done:
            raise RuntimeError("guarded_move() after the episode ended: call reset()")
        return self._run(move)

    def decode_action(self, action: Any) -> GuardedMove:
        """The :class:`GuardedMove` of an action of :attr:`action_space` (clear errors for bad input)."""
        return decode_action(action, self.action_mode, self.max_distance)

    def render(self) -> Any:
        """The inner env's frame."""
        return self.inner.render()

    def close(self) -> None:
        """Close the inner env."""
        self.inner.close()

    def ground_truth(self) -> dict[str, Any]:
        """The inner env's ground truth (for scoring only)."""
        return self.inner.ground_truth()

    def handover(self) -> dict[str, FloatArray]:
        """The inner env's hand-over of its start state (``locate_handle`` only; see its ``handover()``)."""
        return self.inner.handover()  # type: ignore[union-attr]

    def declare_blocked(self) -> None:
        """The policy's safe stop: the next move ends the episode ``blocked``."""
        self.inner.declare_blocked()

    def mirror_spec(self) -> dict[str, list[Any]]:
        """The left-right mirror of the observation and the action (``train/mirror.py``).

        Mirroring the world in the odometry frame's y-z plane (x -> -x) maps an observation
        ``o`` to ``sign * o[perm]`` (forces, tips and directions change the sign of x; the
        torque, a pseudo-vector, keeps Mx and changes My and Mz; the explored extent's lowest
        and highest x swap, negated) and the discrete action's direction logits right <-> left
        (``logit_perm``, over the concatenated logits of ``MultiDiscrete([6, 8])``).

        Raises:
            ValueError: ``base_observation=True`` (the leg-major proprioception mirrors the legs
                too, not written) or ``action_mode="continuous"``.
        """
        if self.base_observation or self.action_mode != "discrete":
            raise ValueError(
                "mirror_spec needs base_observation=False and action_mode='discrete' "
                f"(got {self.base_observation}, {self.action_mode!r})"
            )
        vector = [-1.0, 1.0, 1.0]  # x of a position, direction or force
        signs: dict[str, list[float]] = {
            "ft_wrench": [*vector, 1.0, -1.0, -1.0],
            "tool_tip": vector,
            "last_move": [*vector, 1.0, 1.0, 1.0, 1.0, 1.0],
            "contacts": [*vector, *vector, 1.0, 1.0] * self.contact_history,
            "explored": [-1.0, 1.0, 1.0, -1.0, 1.0, 1.0],
            "progress": [1.0, 1.0],
        }
        perm: list[int] = []
        sign: list[float] = []
        start = 0
        for name, size in self.observation_structure.items():
            if size == 0:
                continue
            index = list(range(start, start + size))
            if name == "explored":  # lowest x <-> highest x
                index[0], index[3] = index[3], index[0]
            perm += index
            sign += signs[name]
            start += size
        n_directions, n_distances = (int(n) for n in self.action_space.nvec)  # type: ignore[attr-defined]
        logit_perm = list(range(n_directions + n_distances))
        right, left = DIRECTION_NAMES.index("right"), DIRECTION_NAMES.index("left")
        logit_perm[right], logit_perm[left] = left, right
        return {"obs_perm": perm, "obs_sign": sign, "logit_perm": logit_perm}

    # ------------------------------------------------------------------
    # The move
    # ------------------------------------------------------------------
    def _checked_move(self, direction: Any, distance: float, speed: float) -> GuardedMove:
        d = np.asarray(direction, dtype=np.float64)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-9:
            raise ValueError(f"direction {np.asarray(direction).tolist()} must be a finite non-zero 3-vector")
        if not (math.isfinite(distance) and 0.0 < distance <= self.max_distance):
            raise ValueError(f"distance={distance!r} m must be in (0, {self.max_distance:g}] m")
        if not (math.isfinite(speed) and MIN_SPEED <= speed <= MAX_SPEED):
            raise ValueError(f"speed={speed!r} m/s must be in [{MIN_SPEED:g}, {MAX_SPEED:g}] m/s")
        return GuardedMove(d / np.linalg.norm(d), float(distance), float(speed))

    def _run(self, move: GuardedMove) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        t0 = self._sim_time
        sums = dict.fromkeys(self._reward_names, 0.0)
        self._sums = sums
        offset = self.moves.position() - self._start_position
        allowed = allowed_distance(self.search_box, offset, move.direction, move.distance)
        clipped = allowed < move.distance
        if np.linalg.norm(move.direction) < 1e-9 or allowed < ARRIVE_TOLERANCE:
            finished, value = self._drive(self.moves.hold_in_place(self.settle_steps))
            result = value if finished else self.moves.held_result(self.settle_steps)
        else:
            cut = replace(move, distance=allowed)
            finished, value = self._drive(self.moves.move(cut))
            result = value if finished else self.moves.ended_result(cut)
            if not self._ended():
                self._drive(self.moves.hold(self.moves.hold_target, self.settle_steps, move.speed))
        if self._ended() and result.outcome != "episode_end":
            result = replace(result, outcome="episode_end")
        self.memory.record(move, result)
        seconds = self._sim_time - t0
        sums["reward_time"] = -self.w_time * seconds
        if self._terminated and not bool(self._last_info.get("is_success", False)):
            # A failure (force_limit, a fall, ...) costs the time of the rest of the horizon, so
            # that ending an episode in one never costs less than searching on until it is cut.
            sums["reward_failure"] = -self.w_time * self._remaining_horizon_seconds()
        info = self._decision_info(self._last_info, result, seconds)
        info["move_clipped"] = bool(clipped)
        info.update(sums)
        reward = float(sum(sums.values()))
        terminated = self._terminated
        truncated = self._truncated and not terminated
        self._done = terminated or truncated
        return self._observation(), reward, terminated, truncated, info

    def _drive(self, script: Generator[FloatArray, None, Any]) -> tuple[bool, Any]:
        """Step the inner env with ``script``'s actions: (True, its value), or (False, None) if it ended."""
        try:
            action = next(script)
            while True:
                if self._ended():
                    script.close()
                    return False, None
                self._inner_step(action)
                action = script.send(None)
        except StopIteration as stop:
            return True, stop.value

    def _inner_step(self, action: FloatArray) -> None:
        obs, _, terminated, truncated, info = self.inner.step(action.astype(np.float32))
        self._obs = obs
        self._last_info = info
        self._inner_steps += 1
        self._sim_time = float(info["sim_time"]) - self._sim_time0
        for name in self._inner_reward_names:
            self._sums[name] += float(info.get(name, 0.0))
        self.moves.observe(obs)
        self._terminated = self._terminated or bool(terminated)
        self._truncated = self._truncated or bool(truncated) or self._inner_steps >= self.horizon_steps
        self.memory.track(self.moves.tip())

    def _remaining_horizon_seconds(self) -> float:
        """Simulated seconds left before ``horizon_steps`` would have truncated the episode."""
        return max(0, self.horizon_steps - self._inner_steps) * self.moves.step_dt

    def _touch_count(self) -> int:
        return len(getattr(self.inner, "touch_points", ()))

    def _ended(self) -> bool:
        return self._terminated or self._truncated

    def _tare(self) -> None:
        """The expert's tare (see ``ExpertPolicy._tare``); the inner env's touch level is its floor."""
        self._sums = dict.fromkeys(self._reward_names, 0.0)
        floor = float(getattr(getattr(self.inner, "detector", None), "force", 0.0))
        self._drive(self.moves.tare(self.touch_force, floor))

    # ------------------------------------------------------------------
    # Observation
    # ------------------------------------------------------------------
    def _clear_episode(self) -> None:
        self._obs = np.zeros(OBSERVATION_SIZE)
        self._start_position = np.zeros(3)
        self.memory.clear()
        self._inner_steps = 0
        self._sim_time = 0.0
        self._sim_time0 = 0.0
        self._terminated = False
        self._truncated = False
        self._done = False
        self._last_info = {}
        self._sums = {}

    def _observation(self) -> FloatArray:
        if self.base_observation:
            base = self._obs
        else:
            base = self._obs[OBSERVATION_SLICES["ft_wrench"]] - self.moves.bias
        return self.memory.observation(base, self.moves.tip(), self.moves.threshold, self._sim_time)

    def _decision_info(self, info: Mapping[str, Any], result: MoveResult, seconds: float) -> dict[str, Any]:
        out = dict(info)
        out.update(
            decision_sim_time=float(seconds),
            episode_sim_time=float(self._sim_time),
            move_outcome=result.outcome,
            move_travelled=float(result.travelled),
            move_steps=int(result.steps),
            contact_events=len(self.memory.contacts),
            decisions=self.memory.decisions,
            touch_threshold=float(self.moves.threshold),
            easy_start=bool(self._easy_start),
            start_stage=START_STAGES.index(self._start_stage),
            easy_reversal=bool(self._easy_reversal),
            easy_spiral=bool(self._easy_spiral),
        )
        for name in self._reward_names:
            out.setdefault(name, 0.0)
        return out


def _checked_box(
    task: str, box: tuple[float, float, float, float, float, float] | str | None
) -> tuple[float, ...] | None:
    """The validated search box (``"default"``: the task's ``SEARCH_BOXES`` entry)."""
    if box is None:
        return None
    if isinstance(box, str):
        if box != "default":
            raise ValueError(f"search_box={box!r} must be 'default', None or 6 numbers (m)")
        return SEARCH_BOXES[task]
    values = tuple(float(v) for v in box)
    if len(values) != 6 or not all(math.isfinite(v) for v in values):
        raise ValueError(
            f"search_box={box!r} must be 6 finite numbers (x_lo, x_hi, y_lo, y_hi, z_lo, z_hi), m"
        )
    for axis, name in enumerate("xyz"):
        lo, hi = values[2 * axis], values[2 * axis + 1]
        if not lo <= 0.0 <= hi:
            raise ValueError(f"search_box {name} range ({lo}, {hi}) m must contain the start (0)")
    return values


def register_guarded_envs() -> None:
    """Register ``HexDoorLocateHandleGuarded-v0`` and ``HexDoorLocateDoorGuarded-v0`` (idempotent)."""
    for env_id, task in (
        (GUARDED_LOCATE_HANDLE_ID, "locate_handle"),
        (GUARDED_LOCATE_DOOR_ID, "locate_door"),
    ):
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="hexdoor_env.guarded_envs:GuardedMoveEnv",
                max_episode_steps=MAX_DECISIONS,
                kwargs={"task": task},
            )
