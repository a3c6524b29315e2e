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
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle
from numpy.typing import NDArray

from hexdoor_env.door_env import OBSERVATION_SIZE, OBSERVATION_SLICES, observed_rotation
from hexdoor_env.frames import rotation_vector
from hexdoor_env.geometry import DEFAULT_GEOMETRY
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
    "SPEEDS",
    "TOUCH_DIRECTIONS",
    "GuardedMove",
    "GuardedMoveEnv",
    "MoveResult",
    "register_guarded_envs",
]

FloatArray = NDArray[np.float64]

GUARDED_LOCATE_HANDLE_ID = "HexDoorLocateHandleGuarded-v0"
GUARDED_LOCATE_DOOR_ID = "HexDoorLocateDoorGuarded-v0"
#: Decisions per episode before truncation (the simulated-time horizon is the inner env's).
MAX_DECISIONS = 60

#: The six move directions of the discrete action, in the odometry frame (the robot's frame
#: at the episode's start, the paper's GCS = RCS at O: X right, Y up, Z back).
DIRECTION_NAMES = ("right", "left", "up", "down", "forward", "back")
DIRECTIONS = np.array(
    [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]
)
#: m, the discrete action's distances: a ladder from the gap back-off (1-2 cm) to a sweep across
#: a wide door (1.6 m), each about twice the one before.
DISTANCES = (0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.8, 1.6)
#: m/s, the discrete action's speeds: the expert's ``touch_speed`` for the moves that press into
#: what they meet (forward onto the door, down onto the lever: 30-40 N at the pulse, against
#: 70-126 N at 0.08 m/s) and its ``search_speed`` for the others (sweeps along the door, moves
#: away from it).
SPEEDS = (0.03, 0.08)
#: Directions of the discrete action that move at the touch speed (the others at the search speed).
TOUCH_DIRECTIONS = ("down", "forward")
#: How a move ended: at its distance, on a force pulse, without progress (the workspace edge or
#: a push that does not move), or because the inner episode ended.
MOVE_OUTCOMES = ("arrived", "pulse", "stalled", "episode_end")

#: m, handle distance from the tool of an easy start (:meth:`GuardedMoveEnv.set_easy_start_prob`).
EASY_HANDLE_DISTANCE = (0.2, 0.6)

_MIN_DISTANCE = 0.005  # m, shortest move of the continuous action
_MIN_SPEED, _MAX_SPEED = 0.02, 0.10  # m/s, speeds of the continuous action (0.10: a full-scale action)
_POSITION_GAIN = 3.0  # 1/s, P gain towards the move's end point and onto its line (the expert's)
_ROTATION_GAIN = 2.0  # 1/s, P gain holding the start orientation (the expert's)
_ARRIVE_TOLERANCE = 0.004  # m, the expert's position_tolerance
_SETTLED_STEPS = 4  # steps all feet stand before a single pulse step counts (the expert's rule)
_CONFIRM_STEPS = 60  # most steps a weak pulse felt mid-swing is held for (the expert's confirm_steps)
_STRONG_FACTOR = 2.5  # a single step above this multiple of the threshold counts at once
_STALL_STEPS = 50  # steps (1 s) ...
_STALL_PROGRESS = 0.003  # m ... with less progress than this along the move: stalled
_RELEASE_SPEED = 0.01  # m/s, backing off after a pulse until the contact is light
_RELEASE_MAX = 0.01  # m, farthest back-off of the release
_RELEASE_STEPS = 75  # most steps (1.5 s) of the release
_MOVE_TIME_MARGIN = 5.0  # s, a move ends stalled after distance / speed + this


@dataclass(frozen=True)
class GuardedMove:
    """One guarded move: ``distance`` (m) along ``direction`` (odometry, unit) at ``speed`` (m/s)."""

    direction: FloatArray
    distance: float
    speed: float


@dataclass(frozen=True)
class MoveResult:
    """What one guarded move did (sensor-side quantities only)."""

    outcome: str  # one of MOVE_OUTCOMES
    travelled: float  # m along the direction
    steps: int  # 50 Hz steps it took
    contact_force: FloatArray  # N, bias-free wrench force at the pulse (RCS), zeros without one
    contact_tip: FloatArray  # m, tool tip (odometry) at the pulse, the end point without one


class GuardedMoveEnv(gym.Env[FloatArray, Any], EzPickle):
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
      grows by more than ``guard_force`` over its value at the move's start, in any direction;
      the body then backs off at 1 cm/s until that force is below half the threshold (at most
      1 cm: the tool stays at the contact, lightly) and holds there;
    - ``stalled``: less than 3 mm of progress in 1 s, or ``distance / speed + 5 s`` elapsed;
    - ``episode_end``: the inner episode ended (success, ``force_limit``, ...) or its horizon
      of simulated time ran out.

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
    ``-w_time`` x the move's simulated seconds.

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
    | max_distance | 1.6 | m, longest move of the continuous action |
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
    _rot0: FloatArray
    _bias: FloatArray
    _threshold: float
    _contacts: list[tuple[FloatArray, FloatArray]]  # (tip, force), newest last
    _last_move: FloatArray
    _since_contact: float
    _tip_min: FloatArray
    _tip_max: FloatArray
    _inner_steps: int
    _sim_time: float
    _sim_time0: float
    _steps_since_landing: int
    _inner_touch_event: bool
    _terminated: bool
    _truncated: bool
    _done: bool
    _hold_target: FloatArray
    _last_info: dict[str, Any]
    _sums: dict[str, float]
    _decisions: int
    _easy_start: bool = False
    _touches_at_move_start: int = 0

    def __init__(
        self,
        *,
        task: str = "locate_handle",
        action_mode: str = "discrete",
        contact_history: int = 4,
        settle_steps: int = 8,
        touch_force: float = 3.5,
        guard_force: float = 30.0,
        max_distance: float = 1.6,
        w_time: float = 0.1,
        horizon_steps: int | None = None,
        base_observation: bool = True,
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
            max_distance=max_distance,
            w_time=w_time,
            horizon_steps=horizon_steps,
            base_observation=base_observation,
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
        if not (math.isfinite(max_distance) and _MIN_DISTANCE < max_distance <= 3.0):
            raise ValueError(f"max_distance={max_distance!r} m must be in ({_MIN_DISTANCE}, 3.0] m")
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
        self.max_distance = float(max_distance)
        self.w_time = float(w_time)
        self.horizon_steps = horizon
        self.expert_start_phase = self.inner.expert_start_phase
        self.easy_start_prob = 0.0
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
        self._reward_names = (*self.inner._reward_names(), "reward_time")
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
        easy = self._easy_start
        self._clear_episode()
        self._easy_start = easy
        self._obs = obs
        self._sim_time0 = float(info["sim_time"])
        self._rot0 = observed_rotation(obs)
        self._track_tip()
        obs, info = self._tare(obs, info)
        self._last_info = info
        if self._easy_start:
            self._easy_approach()
            info = self._last_info
            self._inner_steps = 0  # the horizon counts from the first decision
        info = self._decision_info(info, MoveResult("arrived", 0.0, 0, np.zeros(3), self._tip()), 0.0)
        if self._done:  # an easy start's approach ended the episode (a fall, ...): the task's own start
            prob, self.easy_start_prob = self.easy_start_prob, 0.0
            try:
                return self.reset(seed=seed, options=options)
            finally:
                self.easy_start_prob = prob
        return self._observation(), info

    def set_easy_start_prob(self, prob: float) -> None:
        """Start a share ``prob`` of the next episodes in an easy state (a training curriculum).

        ``locate_handle`` only.  An easy start puts the handle ``EASY_HANDLE_DISTANCE`` away
        (0.2-0.6 m) and, before the first decision, runs two moves for the policy: forward until
        the door is touched, then 2 cm back into the door-lever gap (they are in the observation's
        move and contact history and in the episode's time).  One sweep the right way and one drop
        then take the turning pose.  It changes the start state only, never the physics, the
        rewards or success; ``info["easy_start"]`` says which start an episode had.  Evaluation
        uses 0 (the default): the task's own start.
        """
        if self.task != "locate_handle":
            raise ValueError(f"easy starts exist for task 'locate_handle' only, not {self.task!r}")
        if not (math.isfinite(prob) and 0.0 <= prob <= 1.0):
            raise ValueError(f"easy start probability {prob!r} must be in [0, 1]")
        self.easy_start_prob = float(prob)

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
        arr = np.asarray(action)
        if self.action_mode == "discrete":
            shape = self.action_space.shape
            if arr.shape != shape:
                raise ValueError(f"action shape {arr.shape} does not match the action space's {shape}")
            if not np.all(np.isfinite(arr.astype(np.float64))):
                raise ValueError(f"action {arr.tolist()} has a non-finite component")
            idx = arr.astype(np.int64)
            nvec = np.asarray(self.action_space.nvec)  # type: ignore[attr-defined]
            if not np.array_equal(idx, arr) or np.any(idx < 0) or np.any(idx >= nvec):
                raise ValueError(
                    f"action {arr.tolist()} must be integers with 0 <= a[i] < {nvec.tolist()} "
                    "(direction, distance)"
                )
            speed = SPEEDS[0] if DIRECTION_NAMES[idx[0]] in TOUCH_DIRECTIONS else SPEEDS[1]
            return GuardedMove(DIRECTIONS[idx[0]].copy(), DISTANCES[idx[1]], speed)
        arr = arr.astype(np.float64)
        if arr.shape != (5,):
            raise ValueError(f"action shape {arr.shape} does not match the action space's (5,)")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"action {arr.tolist()} has a non-finite component")
        a = np.clip(arr, -1.0, 1.0)
        log_lo, log_hi = math.log(_MIN_DISTANCE), math.log(self.max_distance)
        distance = math.exp(log_lo + 0.5 * (a[3] + 1.0) * (log_hi - log_lo))
        speed = _MIN_SPEED + 0.5 * (a[4] + 1.0) * (_MAX_SPEED - _MIN_SPEED)
        norm = float(np.linalg.norm(a[:3]))
        direction = a[:3] / norm if norm > 1e-6 else np.zeros(3)
        return GuardedMove(direction, distance, speed)

    def render(self) -> Any:
        """The inner env's frame."""
        return self.inner.render()

    def close(self) -> None:
        """Close the inner env."""
        self.inner.close()

    def ground_truth(self) -> dict[str, Any]:
        """The inner env's ground truth (for scoring only)."""
        return self.inner.ground_truth()

    def expert_handover(self) -> dict[str, FloatArray]:
        """The inner env's hand-over for a warm-started expert (``locate_handle`` only)."""
        return self.inner.expert_handover()  # type: ignore[union-attr]

    def declare_blocked(self) -> None:
        """The policy's safe stop: the next move ends the episode ``blocked``."""
        self.inner.declare_blocked()

    def _inner_reset(
        self, seed: int | None, options: Mapping[str, Any] | None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """The inner reset; the handle nearer (``EASY_HANDLE_DISTANCE``) for an easy start."""
        draw = float(self.np_random.random())  # drawn every episode: common random numbers
        self._easy_start = self.task == "locate_handle" and draw < self.easy_start_prob
        if not self._easy_start:
            return self.inner.reset(seed=seed, options=options)
        inner = self.inner
        assert isinstance(inner, HexDoorLocateHandleEnv)
        saved = inner.handle_distance
        inner.handle_distance = EASY_HANDLE_DISTANCE
        try:
            return inner.reset(seed=seed, options=options)
        finally:
            inner.handle_distance = saved

    def _easy_approach(self) -> None:
        """An easy start's two moves before the first decision: touch the door, back 2 cm into the gap."""
        forward = GuardedMove(DIRECTIONS[4].copy(), 0.2, SPEEDS[0])
        back = GuardedMove(DIRECTIONS[5].copy(), 0.02, SPEEDS[1])
        for move in (forward, back):
            if self._done:
                return
            self._run(move)

    # ------------------------------------------------------------------
    # The move
    # ------------------------------------------------------------------
    def _checked_move(self, direction: Any, distance: float, speed: float) -> GuardedMove:
        d = np.asarray(direction, dtype=np.float64)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-9:
            raise ValueError(f"direction {np.asarray(direction).tolist()} must be a finite non-zero 3-vector")
        if not (math.isfinite(distance) and 0.0 < distance <= self.max_distance):
            raise ValueError(f"distance={distance!r} m must be in (0, {self.max_distance:g}] m")
        if not (math.isfinite(speed) and _MIN_SPEED <= speed <= _MAX_SPEED):
            raise ValueError(f"speed={speed!r} m/s must be in [{_MIN_SPEED:g}, {_MAX_SPEED:g}] m/s")
        return GuardedMove(d / np.linalg.norm(d), float(distance), float(speed))

    def _run(self, move: GuardedMove) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        t0 = self._sim_time
        sums = dict.fromkeys(self._reward_names, 0.0)
        self._sums = sums
        if np.linalg.norm(move.direction) < 1e-9:
            result = self._hold_result(self.settle_steps)
        else:
            result = self._execute(move)
            if not self._ended():
                self._hold(self._hold_target, self.settle_steps, move.speed)
        if self._ended() and result.outcome != "episode_end":
            result = MoveResult(
                "episode_end", result.travelled, result.steps, result.contact_force, result.contact_tip
            )
        self._record(move, result)
        seconds = self._sim_time - t0
        sums["reward_time"] = -self.w_time * seconds
        info = self._decision_info(self._last_info, result, seconds)
        info.update(sums)
        reward = float(sum(sums.values()))
        terminated = self._terminated
        truncated = self._truncated and not terminated
        self._done = terminated or truncated
        return self._observation(), reward, terminated, truncated, info

    def _execute(self, move: GuardedMove) -> MoveResult:
        start = self._position()
        end = start + move.distance * move.direction
        self._hold_target = end
        threshold = self._threshold
        d_rcs = self._rot0.T @ move.direction  # the body keeps the start orientation
        budget = round((move.distance / move.speed + _MOVE_TIME_MARGIN) / self._step_dt)
        pulses = 0
        self._inner_touch_event = False
        self._touches_at_move_start = self._touch_count()
        history: list[float] = []
        steps = 0
        start_force = self._force()
        start_magnitude = float(np.linalg.norm(start_force))
        # A pulse is a rise of the force against the motion: a move that starts pressed against
        # a contact (a drop beside the neck the sweep met) does not end on that contact's friction.
        against_at_start = max(0.0, -float(start_force @ d_rcs))
        while not self._ended():
            force = self._force()
            against = -float(force @ d_rcs) - against_at_start
            # A contact force this much stronger than at the start ends the move, whatever its
            # direction (the force of a contact the move backs away from does not).
            strong = float(np.linalg.norm(force)) - start_magnitude > self.guard_force
            pulses = pulses + 1 if against > threshold else 0
            event = self._inner_touch_event
            if (
                strong
                or event
                or (pulses >= 1 and self._steps_since_landing >= _SETTLED_STEPS)
                or against > _STRONG_FACTOR * threshold
            ):
                return self._pulse_result(start, move, steps, force, d_rcs, against_at_start)
            if pulses >= 2:
                # A weak pulse with a tripod in the air or just down: hold still until the feet have
                # settled, and believe it only if it is still there (a swing's jolt is gone by then).
                hit = self._position()
                for _ in range(_CONFIRM_STEPS):
                    if self._steps_since_landing >= _SETTLED_STEPS or self._ended():
                        break
                    self._inner_step(self._servo(hit, move.speed))
                    steps += 1
                force = self._force()
                if -float(force @ d_rcs) - against_at_start > threshold or self._ended():
                    return self._pulse_result(start, move, steps, force, d_rcs, against_at_start)
                pulses = 0
            position = self._position()
            if float(np.linalg.norm(end - position)) < _ARRIVE_TOLERANCE:
                return self._plain_result("arrived", start, move, steps)
            travelled = float((position - start) @ move.direction)
            history.append(travelled)
            if steps >= budget or (
                len(history) > _STALL_STEPS and travelled - history[-_STALL_STEPS - 1] < _STALL_PROGRESS
            ):
                self._hold_target = position
                return self._plain_result("stalled", start, move, steps)
            self._inner_step(self._line_servo(start, end, move))
            steps += 1
        return self._plain_result("episode_end", start, move, steps)

    def _pulse_result(
        self,
        start: FloatArray,
        move: GuardedMove,
        steps: int,
        force: FloatArray,
        d_rcs: FloatArray,
        against_at_start: float,
    ) -> MoveResult:
        tip = self._tip()
        travelled = float((self._position() - start) @ move.direction)
        # Release: a rigid contact held where the pulse was felt presses with 20-35 N (a sweep at
        # 0.08 m/s against the neck), and its friction would end the next move along it at once.
        # Back off slowly until the force against the move is below half the threshold (the
        # tool still at the contact), at most _RELEASE_MAX.
        hit = self._position()
        if self.task == "locate_door":
            # The touch must also be an event of the inner env's detector (its plane estimate):
            # hold the contact until it has counted it (it waits for the feet to settle).
            for _ in range(_CONFIRM_STEPS):
                if self._ended() or self._touch_count() > self._touches_at_move_start:
                    break
                self._inner_step(self._servo(hit, move.speed))
        below = 0
        for _ in range(_RELEASE_STEPS):
            if self._ended():
                break
            against = -float(self._force() @ d_rcs) - against_at_start
            below = below + 1 if against < 0.5 * self._threshold else 0
            backed = float((hit - self._position()) @ move.direction)
            if below >= 2 or backed >= _RELEASE_MAX:
                break
            self._inner_step(self._action(-_RELEASE_SPEED * move.direction))
        self._hold_target = self._position()
        return MoveResult("pulse", travelled, steps, force.copy(), tip)

    def _plain_result(self, outcome: str, start: FloatArray, move: GuardedMove, steps: int) -> MoveResult:
        travelled = float((self._position() - start) @ move.direction)
        return MoveResult(outcome, travelled, steps, np.zeros(3), self._tip())

    def _hold_result(self, steps: int) -> MoveResult:
        self._hold_target = self._position()
        self._hold(self._hold_target, steps, _MIN_SPEED)
        return MoveResult("arrived", 0.0, steps, np.zeros(3), self._tip())

    def _hold(self, target: FloatArray, steps: int, speed: float) -> None:
        for _ in range(steps):
            if self._ended():
                return
            self._inner_step(self._servo(target, speed))

    # ------------------------------------------------------------------
    # Control (the expert's P loops) and the inner env
    # ------------------------------------------------------------------
    def _line_servo(self, start: FloatArray, end: FloatArray, move: GuardedMove) -> FloatArray:
        """Along the line at ``speed``, slowing into the end point; off-line error pulled back."""
        position = self._position()
        offset = position - start
        perpendicular = offset - float(offset @ move.direction) * move.direction
        remaining = float((end - position) @ move.direction)
        along = min(move.speed, _POSITION_GAIN * max(remaining, 0.0))
        velocity = along * move.direction - _POSITION_GAIN * perpendicular
        if remaining < 0.0:  # overshot: come back
            velocity = velocity + _POSITION_GAIN * remaining * move.direction
        return self._action(velocity)

    def _servo(self, target: FloatArray, speed: float) -> FloatArray:
        velocity = _POSITION_GAIN * (target - self._position())
        norm = float(np.linalg.norm(velocity))
        if norm > speed:
            velocity *= speed / norm
        return self._action(velocity)

    def _action(self, velocity: FloatArray) -> FloatArray:
        """The normalised virtual wrench that drives the body at ``velocity`` (odometry), upright."""
        rot = observed_rotation(self._obs)
        md = self.inner.controller.body.params
        action = np.zeros(6)
        action[:3] = rot.T @ velocity / md.max_speed
        rel = self._rot0 @ rot.T
        omega = _ROTATION_GAIN * rotation_vector(rel)
        action[3:] = rot.T @ omega / md.max_turn_rate
        return np.clip(action, -1.0, 1.0)

    def _inner_step(self, action: FloatArray) -> None:
        touches_before = self._touch_count()
        obs, _, terminated, truncated, info = self.inner.step(action.astype(np.float32))
        self._obs = obs
        self._last_info = info
        self._inner_steps += 1
        self._sim_time = float(info["sim_time"]) - self._sim_time0
        for name in self._reward_names[:-1]:
            self._sums[name] += float(info.get(name, 0.0))
        feet_down = bool(obs[OBSERVATION_SLICES["gait_phase"]][0] > 0.5)
        self._steps_since_landing = self._steps_since_landing + 1 if feet_down else 0
        self._inner_touch_event = self._touch_count() > touches_before
        self._terminated = self._terminated or bool(terminated)
        self._truncated = self._truncated or bool(truncated) or self._inner_steps >= self.horizon_steps
        self._track_tip()

    def _touch_count(self) -> int:
        return len(getattr(self.inner, "touch_points", ()))

    def _ended(self) -> bool:
        return self._terminated or self._truncated

    def _tare(self, obs: FloatArray, info: dict[str, Any]) -> tuple[FloatArray, dict[str, Any]]:
        """The expert's tare: hold still, measure the bias and the noise (see ``ExpertPolicy._tare``)."""
        self._sums = dict.fromkeys(self._reward_names, 0.0)
        readings: list[FloatArray] = []
        noise = 0.0
        for count in (10, 50):
            while len(readings) < count and not self._ended():
                readings.append(self._obs[OBSERVATION_SLICES["ft_wrench"]].copy())
                self._inner_step(np.zeros(6))  # still, as the expert's tare
            arr = np.array(readings)
            self._bias = arr.mean(axis=0)
            noise = float(arr[:, :3].std(axis=0, ddof=1).max())
            if 5.0 * noise <= self.touch_force:
                break
        floor = float(getattr(getattr(self.inner, "detector", None), "force", 0.0))
        self._threshold = max(self.touch_force, 5.0 * noise, floor)
        return self._obs, self._last_info

    # ------------------------------------------------------------------
    # Observation
    # ------------------------------------------------------------------
    @property
    def _step_dt(self) -> float:
        return float(self.inner.frame_skip * self.inner.controller.dt)

    def _position(self) -> FloatArray:
        return np.asarray(self._obs[OBSERVATION_SLICES["body_position"]], dtype=np.float64).copy()

    def _tip(self) -> FloatArray:
        return self._position() + observed_rotation(self._obs) @ self.geometry.tool_tip_rcs

    def _force(self) -> FloatArray:
        return np.asarray(self._obs[OBSERVATION_SLICES["ft_wrench"]][:3] - self._bias[:3], dtype=np.float64)

    def _track_tip(self) -> None:
        tip = self._tip()
        self._tip_min = np.minimum(self._tip_min, tip)
        self._tip_max = np.maximum(self._tip_max, tip)

    def _clear_episode(self) -> None:
        self._obs = np.zeros(OBSERVATION_SIZE)
        self._rot0 = np.eye(3)
        self._bias = np.zeros(6)
        self._threshold = self.touch_force
        self._contacts = []
        self._last_move = np.zeros(8)
        self._since_contact = 0.0
        self._tip_min = np.full(3, np.inf)
        self._tip_max = np.full(3, -np.inf)
        self._inner_steps = 0
        self._sim_time = 0.0
        self._sim_time0 = 0.0
        self._steps_since_landing = 0
        self._inner_touch_event = False
        self._terminated = False
        self._truncated = False
        self._done = False
        self._hold_target = np.zeros(3)
        self._last_info = {}
        self._sums = {}
        self._decisions = 0

    def _record(self, move: GuardedMove, result: MoveResult) -> None:
        self._decisions += 1
        outcome = np.zeros(3)
        if result.outcome in ("arrived", "pulse", "stalled"):
            outcome[MOVE_OUTCOMES.index(result.outcome)] = 1.0
        self._last_move = np.concatenate([move.direction, [move.distance, result.travelled], outcome])
        if result.outcome == "pulse":
            self._contacts.append((result.contact_tip.copy(), result.contact_force.copy()))
            self._since_contact = 0.0
        else:
            self._since_contact += abs(result.travelled)

    def _observation(self) -> FloatArray:
        tip = self._tip()
        contacts = np.zeros((self.contact_history, 8))
        for k, (c_tip, c_force) in enumerate(reversed(self._contacts[-self.contact_history :])):
            magnitude = float(np.linalg.norm(c_force))
            unit = c_force / magnitude if magnitude > 0.0 else np.zeros(3)
            contacts[k] = [*(c_tip - tip), *unit, magnitude / self._threshold, 1.0]
        explored = np.concatenate([self._tip_min - tip, self._tip_max - tip])
        base = self._obs if self.base_observation else self._obs[OBSERVATION_SLICES["ft_wrench"]] - self._bias
        obs = np.concatenate(
            [
                np.asarray(base, dtype=np.float64),
                tip,
                self._last_move,
                contacts.ravel(),
                explored,
                [self._since_contact, self._sim_time / 100.0],
            ]
        )
        return np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0)

    def _decision_info(self, info: Mapping[str, Any], result: MoveResult, seconds: float) -> dict[str, Any]:
        out = dict(info)
        out.update(
            decision_sim_time=float(seconds),
            episode_sim_time=float(self._sim_time),
            move_outcome=result.outcome,
            move_travelled=float(result.travelled),
            move_steps=int(result.steps),
            contact_events=len(self._contacts),
            decisions=self._decisions,
            touch_threshold=float(self._threshold),
            easy_start=bool(self._easy_start),
        )
        for name in self._reward_names:
            out.setdefault(name, 0.0)
        return out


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
