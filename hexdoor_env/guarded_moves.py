"""Guarded moves from the observation alone: the controller under the decision-level envs.

A guarded move drives the body along a line at a set speed, holding its start orientation,
until it arrives, a force pulse against the motion ends it (the expert's touch rule, after
the expert's tare), or it makes no progress.  :class:`GuardedMoveController` runs such moves
from the 50 Hz observation stream (the F/T wrench and the odometry, nothing else), as
generators of normalised body wrenches (the ``HexDoor-v0`` action): the driver sends each
action to an env, hands the next observation to :meth:`GuardedMoveController.observe` and
resumes the generator.  Two drivers use it:

* :class:`hexdoor_env.guarded_envs.GuardedMoveEnv`, where one action is one move;
* :class:`policies.guarded_hybrid.GuardedHandleSearch`, where a model trained on that env
  runs the handle search inside ``HexDoor-v0``.

:class:`SearchMemory` keeps what a searcher needs and the 50 Hz observation lacks (the last
pulses, the last move, the explored extent) and lays it out as the decision-level
observation, in a *search frame* (the odometry at the search's start, or the robot's pose
there), so that both drivers give a model the same numbers.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexdoor_env.door_env import OBSERVATION_SLICES, observed_rotation
from hexdoor_env.frames import rotation_vector
from hexdoor_env.ft_sensor import tare_statistics
from hexdoor_env.geometry import RobotGeometry

__all__ = [
    "ARRIVE_TOLERANCE",
    "HOLD_SPEED",
    "MOVE_OUTCOMES",
    "PRESS_LIMIT",
    "GuardedMove",
    "GuardedMoveController",
    "MoveResult",
    "SearchMemory",
    "allowed_distance",
]

FloatArray = NDArray[np.float64]
#: A generator of 50 Hz actions that returns a value when it is done.
Actions = Generator[FloatArray, None, Any]

#: How a move ended: at its distance, on a force pulse, without progress (the workspace edge or
#: a push that does not move), or because the inner episode ended.
MOVE_OUTCOMES = ("arrived", "pulse", "stalled", "episode_end")

POSITION_GAIN = 3.0  # 1/s, P gain towards the move's end point and onto its line (the expert's)
ROTATION_GAIN = 2.0  # 1/s, P gain holding the start orientation (the expert's)
ARRIVE_TOLERANCE = 0.004  # m, the expert's position_tolerance
HOLD_SPEED = 0.02  # m/s, the most a hold in place moves the body
SETTLED_STEPS = 4  # steps all feet stand before a single pulse step counts (the expert's rule)
CONFIRM_STEPS = 60  # most steps a weak pulse felt mid-swing is held for (the expert's confirm_steps)
STRONG_FACTOR = 2.5  # a single step above this multiple of the threshold counts at once
STALL_STEPS = 50  # steps (1 s) ...
STALL_PROGRESS = 0.003  # m ... with less progress than this along the move: stalled
RELEASE_SPEED = 0.01  # m/s, backing off after a pulse until the contact is light
RELEASE_MAX = 0.01  # m, farthest back-off of the release
RELEASE_STEPS = 75  # most steps (1.5 s) of the release
MOVE_TIME_MARGIN = 5.0  # s, a move ends stalled after distance / speed + this
#: N, a contact force above which any move into it ends: the guard above counts from a move's
#: start, so pressed starts could ratchet the force up (measurements: docs/learning.md#the-envs).
PRESS_LIMIT = 100.0


@dataclass(frozen=True)
class GuardedMove:
    """One guarded move: ``distance`` (m) along ``direction`` (unit) at ``speed`` (m/s)."""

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
    contact_position: FloatArray  # m, body (odometry) at the pulse, the end point without one


def allowed_distance(
    box: tuple[float, ...] | None, offset: FloatArray, direction: FloatArray, distance: float
) -> float:
    """``distance``, cut where a body at ``offset`` from the box's origin would leave ``box``.

    ``box`` is (x_lo, x_hi, y_lo, y_hi, z_lo, z_hi) in the frame of ``offset`` and ``direction``;
    the result is 0 at a face the move points out of, ``distance`` without a box.
    """
    if box is None:
        return distance
    allowed = distance
    for axis in range(3):
        d = float(direction[axis])
        lo, hi = box[2 * axis], box[2 * axis + 1]
        if d > 1e-9:
            allowed = min(allowed, (hi - offset[axis]) / d)
        elif d < -1e-9:
            allowed = min(allowed, (lo - offset[axis]) / d)
    return max(0.0, allowed)


class GuardedMoveController:
    """Runs guarded moves from observations (see the module docstring).

    Args:
        geometry: the robot's dimensions (the tool tip in the RCS).
        max_speed, max_turn_rate: m/s and rad/s of a full-scale action (the mass-damper's scales).
        step_dt: s per 50 Hz step.
        guard_force: N, a contact force this much stronger than at a move's start ends it.
        press_limit: N, a contact force above this ends a move that presses into it, however
            strong the force was at the move's start.
        touch_count: the env's count of touch events, for a driver whose pulses must also be
            events of the env's own detector (``locate_door``); None: no such detector.

    Call :meth:`observe` with every observation the env returns (also those of steps the
    controller did not command), then drive :meth:`tare`, :meth:`move` and :meth:`hold`.
    """

    def __init__(
        self,
        *,
        geometry: RobotGeometry,
        max_speed: float,
        max_turn_rate: float,
        step_dt: float,
        guard_force: float,
        press_limit: float = PRESS_LIMIT,
        touch_count: Callable[[], int] | None = None,
    ) -> None:
        self.geometry = geometry
        self.max_speed = float(max_speed)
        self.max_turn_rate = float(max_turn_rate)
        self.step_dt = float(step_dt)
        self.guard_force = float(guard_force)
        self.press_limit = float(press_limit)
        self.touch_count = touch_count
        self.obs: FloatArray = np.zeros(0)
        self.bias = np.zeros(6)
        self.threshold = 0.0
        self.rot0 = np.eye(3)
        self.steps_since_landing = 0
        self.touch_event = False
        self.hold_target = np.zeros(3)
        self.move_steps = 0  # 50 Hz steps of the current move (not counting its release)
        self._move_start = np.zeros(3)
        self._touches_at_move_start = 0
        self._last_touches = 0

    # -- the observation stream ------------------------------------------------------
    def start(
        self, obs: FloatArray, *, bias: FloatArray | None = None, threshold: float | None = None
    ) -> None:
        """Begin a search at ``obs`` (its orientation is held); ``bias``, ``threshold``: a tare's."""
        self.obs = np.asarray(obs, dtype=np.float64)
        self.rot0 = observed_rotation(self.obs)
        self.steps_since_landing = 0
        self.touch_event = False
        self._last_touches = self.touch_count() if self.touch_count is not None else 0
        if bias is not None:
            self.bias = np.asarray(bias, dtype=np.float64).copy()
        if threshold is not None:
            self.threshold = float(threshold)

    def observe(self, obs: FloatArray) -> None:
        """The observation after the last action (every 50 Hz step)."""
        self.obs = obs
        feet_down = bool(obs[OBSERVATION_SLICES["gait_phase"]][0] > 0.5)
        self.steps_since_landing = self.steps_since_landing + 1 if feet_down else 0
        touches = self.touch_count() if self.touch_count is not None else 0
        self.touch_event = touches > self._last_touches
        self._last_touches = touches

    def position(self) -> FloatArray:
        """Body position (odometry, m)."""
        return np.asarray(self.obs[OBSERVATION_SLICES["body_position"]], dtype=np.float64).copy()

    def tip(self) -> FloatArray:
        """Tool tip (odometry, m)."""
        return self.position() + observed_rotation(self.obs) @ self.geometry.tool_tip_rcs

    def force(self) -> FloatArray:
        """Bias-free F/T force (RCS, N)."""
        return np.asarray(self.obs[OBSERVATION_SLICES["ft_wrench"]][:3] - self.bias[:3], dtype=np.float64)

    # -- scripts (generators of actions) ----------------------------------------------
    def tare(self, touch_force: float, floor: float = 0.0) -> Actions:
        """The expert's tare: hold still, measure the bias and the noise (``ExpertPolicy._tare``).

        10 steps, 50 if the noise sets the threshold; then ``threshold = max(touch_force,
        5 sigma, floor)``.
        """
        readings: list[FloatArray] = []
        noise = 0.0
        for count in (10, 50):
            while len(readings) < count:
                readings.append(self.obs[OBSERVATION_SLICES["ft_wrench"]].copy())
                yield np.zeros(6)  # still, as the expert's tare
            self.bias, noise = tare_statistics(readings)
            if 5.0 * noise <= touch_force:
                break
        self.threshold = max(touch_force, 5.0 * noise, floor)

    def move(self, move: GuardedMove) -> Actions:
        """One guarded move (direction in odometry); returns its :class:`MoveResult`.

        If the driver stops it because the episode ended, it builds the result with
        :meth:`ended_result`.
        """
        start = self.position()
        self._move_start = start
        end = start + move.distance * move.direction
        self.hold_target = end
        threshold = self.threshold
        d_rcs = self.rot0.T @ move.direction  # the body keeps the start orientation
        budget = round((move.distance / move.speed + MOVE_TIME_MARGIN) / self.step_dt)
        pulses = 0
        self.touch_event = False
        self._touches_at_move_start = self._last_touches
        history: list[float] = []
        self.move_steps = 0
        start_force = self.force()
        start_magnitude = float(np.linalg.norm(start_force))
        # A pulse is a rise of the force against the motion: a move that starts pressed against
        # a contact (a drop beside the neck the sweep met) does not end on that contact's friction.
        against_at_start = max(0.0, -float(start_force @ d_rcs))
        while True:
            force = self.force()
            against = -float(force @ d_rcs) - against_at_start
            # A contact force this much stronger than at the start ends the move, whatever its
            # direction (the force of a contact the move backs away from does not); so does one
            # above the press limit that the move pushes into.
            magnitude = float(np.linalg.norm(force))
            strong = magnitude - start_magnitude > self.guard_force or (
                magnitude > self.press_limit and float(force @ d_rcs) < 0.0
            )
            pulses = pulses + 1 if against > threshold else 0
            if (
                strong
                or self.touch_event
                or (pulses >= 1 and self.steps_since_landing >= SETTLED_STEPS)
                or against > STRONG_FACTOR * threshold
            ):
                return (yield from self._pulse(start, move, force, d_rcs, against_at_start))
            if pulses >= 2:
                # A weak pulse with a tripod in the air or just down: hold still until the feet have
                # settled, and believe it only if it is still there (a swing's jolt is gone by then).
                hit = self.position()
                for _ in range(CONFIRM_STEPS):
                    if self.steps_since_landing >= SETTLED_STEPS:
                        break
                    yield self.servo(hit, move.speed)
                    self.move_steps += 1
                force = self.force()
                if -float(force @ d_rcs) - against_at_start > threshold:
                    return (yield from self._pulse(start, move, force, d_rcs, against_at_start))
                pulses = 0
            position = self.position()
            if float(np.linalg.norm(end - position)) < ARRIVE_TOLERANCE:
                return self._plain("arrived", start, move)
            travelled = float((position - start) @ move.direction)
            history.append(travelled)
            if self.move_steps >= budget or (
                len(history) > STALL_STEPS and travelled - history[-STALL_STEPS - 1] < STALL_PROGRESS
            ):
                self.hold_target = position
                return self._plain("stalled", start, move)
            yield self._line_servo(start, end, move)
            self.move_steps += 1

    def ended_result(self, move: GuardedMove) -> MoveResult:
        """The result of a move the driver stopped because the episode ended."""
        return self._plain("episode_end", self._move_start, move)

    def hold(self, target: FloatArray, steps: int, speed: float) -> Actions:
        """Hold the body at ``target`` for ``steps`` steps."""
        for _ in range(steps):
            yield self.servo(target, speed)

    def hold_in_place(self, steps: int) -> Actions:
        """A move that cannot go (no direction, or at the search box's face): hold still ``steps`` steps.

        Returns :meth:`held_result`; a driver stopped by the episode's end calls it itself.
        """
        self.hold_target = self.position()
        yield from self.hold(self.hold_target, steps, HOLD_SPEED)
        return self.held_result(steps)

    def held_result(self, steps: int) -> MoveResult:
        """The ``arrived`` result of :meth:`hold_in_place`: nothing travelled, the tip where it is now."""
        return MoveResult("arrived", 0.0, steps, np.zeros(3), self.tip(), self.hold_target.copy())

    def _pulse(
        self,
        start: FloatArray,
        move: GuardedMove,
        force: FloatArray,
        d_rcs: FloatArray,
        against_at_start: float,
    ) -> Actions:
        tip = self.tip()
        hit = self.position()
        travelled = float((hit - start) @ move.direction)
        if self.touch_count is not None:
            # The touch must also be an event of the env's detector (its plane estimate): hold
            # the contact until it has counted it (it waits for the feet to settle).
            for _ in range(CONFIRM_STEPS):
                if self._last_touches > self._touches_at_move_start:
                    break
                yield self.servo(hit, move.speed)
        # Release: a rigid contact held where the pulse was felt presses with 20-35 N (a sweep at
        # 0.08 m/s against the neck), and its friction would end the next move along it at once.
        # Back off slowly until the force against the move is below half the threshold (the
        # tool still at the contact), at most RELEASE_MAX.
        below = 0
        for _ in range(RELEASE_STEPS):
            against = -float(self.force() @ d_rcs) - against_at_start
            below = below + 1 if against < 0.5 * self.threshold else 0
            backed = float((hit - self.position()) @ move.direction)
            if below >= 2 or backed >= RELEASE_MAX:
                break
            yield self.action(-RELEASE_SPEED * move.direction)
        self.hold_target = self.position()
        return MoveResult("pulse", travelled, self.move_steps, force.copy(), tip, hit)

    def _plain(self, outcome: str, start: FloatArray, move: GuardedMove) -> MoveResult:
        position = self.position()
        travelled = float((position - start) @ move.direction)
        return MoveResult(outcome, travelled, self.move_steps, np.zeros(3), self.tip(), position)

    # -- control (the expert's P loops) ------------------------------------------------
    def _line_servo(self, start: FloatArray, end: FloatArray, move: GuardedMove) -> FloatArray:
        """Along the line at ``speed``, slowing into the end point; off-line error pulled back."""
        position = self.position()
        offset = position - start
        perpendicular = offset - float(offset @ move.direction) * move.direction
        remaining = float((end - position) @ move.direction)
        along = min(move.speed, POSITION_GAIN * max(remaining, 0.0))
        velocity = along * move.direction - POSITION_GAIN * perpendicular
        if remaining < 0.0:  # overshot: come back
            velocity = velocity + POSITION_GAIN * remaining * move.direction
        return self.action(velocity)

    def servo(self, target: FloatArray, speed: float) -> FloatArray:
        """Towards ``target`` (odometry) at most at ``speed``."""
        velocity = POSITION_GAIN * (target - self.position())
        norm = float(np.linalg.norm(velocity))
        if norm > speed:
            velocity *= speed / norm
        return self.action(velocity)

    def action(self, velocity: FloatArray) -> FloatArray:
        """The normalised virtual wrench that drives the body at ``velocity`` (odometry), upright."""
        rot = observed_rotation(self.obs)
        action = np.zeros(6)
        action[:3] = rot.T @ velocity / self.max_speed
        rel = self.rot0 @ rot.T
        omega = ROTATION_GAIN * rotation_vector(rel)
        action[3:] = rot.T @ omega / self.max_turn_rate
        return np.clip(action, -1.0, 1.0)


class SearchMemory:
    """The searcher's memory and the decision-level observation, in a search frame.

    Args:
        contact_history: K, pulses kept.
        rotation, origin: the search frame's pose in the odometry (identity and zero: the
            odometry itself).  Tips and directions in the observation are in this frame.

    The observation (after the 6 or 49 floats of the 50 Hz part the driver supplies) is
    ``tool_tip`` (3), ``last_move`` (8: direction, distance asked and travelled, outcome
    one-hot over arrived/pulse/stalled), ``contacts`` (8 K: tip at the pulse relative to the
    current tip, the force's direction in the RCS, ``|F|`` / threshold, 1), ``explored`` (6:
    lowest, then highest tip per axis, relative to the tip) and ``progress`` (2: m since the
    last pulse, simulated s / 100).
    """

    def __init__(
        self, contact_history: int, rotation: FloatArray | None = None, origin: FloatArray | None = None
    ) -> None:
        self.contact_history = int(contact_history)
        self.rotation = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
        self.origin = np.zeros(3) if origin is None else np.asarray(origin, dtype=np.float64)
        self._identity = rotation is None and origin is None
        self.clear()

    def clear(self) -> None:
        """Forget the search."""
        self.contacts: list[tuple[FloatArray, FloatArray]] = []  # (tip in the frame, force RCS), newest last
        self.last_move = np.zeros(8)
        self.since_contact = 0.0
        self.tip_min = np.full(3, np.inf)
        self.tip_max = np.full(3, -np.inf)
        self.decisions = 0

    def to_frame(self, point: FloatArray) -> FloatArray:
        """An odometry point in the search frame."""
        if self._identity:
            return point
        return self.rotation.T @ (point - self.origin)

    def track(self, tip_odometry: FloatArray) -> None:
        """Widen the explored extent to the tip (every 50 Hz step)."""
        tip = self.to_frame(tip_odometry)
        self.tip_min = np.minimum(self.tip_min, tip)
        self.tip_max = np.maximum(self.tip_max, tip)

    def record(self, move: GuardedMove, result: MoveResult) -> None:
        """One finished move (``move.direction`` in the search frame)."""
        self.decisions += 1
        outcome = np.zeros(3)
        if result.outcome in ("arrived", "pulse", "stalled"):
            outcome[MOVE_OUTCOMES.index(result.outcome)] = 1.0
        self.last_move = np.concatenate([move.direction, [move.distance, result.travelled], outcome])
        if result.outcome == "pulse":
            self.contacts.append((self.to_frame(result.contact_tip).copy(), result.contact_force.copy()))
            self.since_contact = 0.0
        else:
            self.since_contact += abs(result.travelled)

    def observation(
        self, base: FloatArray, tip_odometry: FloatArray, threshold: float, sim_time: float
    ) -> FloatArray:
        """The decision-level observation: ``base`` (the 50 Hz part), then the memory's parts."""
        tip = self.to_frame(tip_odometry)
        contacts = np.zeros((self.contact_history, 8))
        for k, (c_tip, c_force) in enumerate(reversed(self.contacts[-self.contact_history :])):
            magnitude = float(np.linalg.norm(c_force))
            unit = c_force / magnitude if magnitude > 0.0 else np.zeros(3)
            contacts[k] = [*(c_tip - tip), *unit, magnitude / threshold, 1.0]
        explored = np.concatenate([self.tip_min - tip, self.tip_max - tip])
        obs = np.concatenate(
            [
                np.asarray(base, dtype=np.float64),
                tip,
                self.last_move,
                contacts.ravel(),
                explored,
                [self.since_contact, sim_time / 100.0],
            ]
        )
        return np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0)
