"""The paper's force-sensing state machine (Chen, Gao & Pan 2017, Fig. 4) as a policy for ``HexDoor-v0``.

It sees only the observation (the F/T wrench and proprioception) and acts only
through the 6-D virtual body wrench.  Phases, as in ``docs/paper.md``
(the state machine):

1. ``locate_door``: three forward touches O->A, O'->B, O''->C (back+left and
   back+down between them: Eq. 8 has back+up, see ``touch_raise``); door normal,
   yaw and pitch from Eqs (9)-(14) (without the inverse printed in Eq. 14).
2. ``align``: Eq. (15): turn by the yaw (and pitch) so the tool's horizontal rod
   is normal to the door; the legs follow in the 3-3 gait.
3. ``locate_handle``: cycles of touch door / back off into the door-lever gap /
   move right by a bounded distance (Eq. 16); a force pulse on ``X_R`` is the
   lever's neck; then left by less than a lever length and down until the lever
   is felt (pulse on ``Y_R``); the handle position from Eq. (17).  If the down
   move finds nothing, or the rightward search runs out, search leftward; if
   that fails too, stop with a reason.
4. ``open_door``: turn the handle along the arc of Eq. (18) until its end stop
   is felt, then push forward; a push force above ``blocked_force`` that makes no
   progress means the door is blocked: request a safe stop.  Not told which way the door
   opens, the expert first tries the other way (``pull_door``): with the lever held, it pulls
   the handle along its arc about the estimated hinge axis; a leaf that follows is a pull door
   (it stops there, ``pull_door_cannot_pass``: the walk round the leaf is not written yet), one
   that gives neither way is ``door_blocked``.
5. ``walk_through``: release the handle over its top keeping the tool on the door
   (Eq. 19), walk sideways until the robot's side lines up with the handle
   (Eq. 20; ``walk_inset`` beyond it) and walk forward through the doorway (Eq. 21).

Decisions the paper leaves open are documented on :class:`ExpertParams`.  All
positions are in the robot's odometry frame (the paper's GCS, equal to the RCS at
the start O).  The implementation is a Python generator: each ``yield`` hands
one action to the environment and receives the next observation, so the state
machine reads top to bottom like the paper's flow chart.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Generator, Mapping
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexdoor_env.body_control import MassDamperParams, rotation_vectors_to_matrices
from hexdoor_env.door_env import OBSERVATION_SIZE, OBSERVATION_SLICES, observed_rotation
from hexdoor_env.frames import rot_x, rot_y, rotation_vector
from hexdoor_env.ft_sensor import tare_statistics
from hexdoor_env.geometry import DEFAULT_GEOMETRY, RobotGeometry
from policies.expert_params import ExpertParams, check_speeds

FloatArray = NDArray[np.float64]
Script = Generator[FloatArray, FloatArray, Any]


PHASES = (
    "locate_door",
    "align",
    "locate_handle",
    "open_door",
    "walk_through",
    "done",
    "stopped",
    "pull_door",
)


def _spring_force(arc_forces: list[tuple[float, float]], turned: float) -> float:
    """Median in-plane force (N) over the second half of an arc turned so far (0 before any step)."""
    second_half = [force for angle, force in arc_forces if angle >= 0.5 * turned]
    return float(np.median(second_half)) if second_half else 0.0


class _Stop(Exception):
    """Raised inside the script to end the task with a safe stop."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class ExpertPolicy:
    """The paper's state machine; one instance drives one environment.

    ``act(obs)`` returns the next action.  ``phase``, ``estimates``, ``stop_requested``
    and ``stop_reason`` expose its state.  ``estimates`` fills in as the phases run: the tare
    (``ft_bias``, ``touch_threshold``, ``tare_steps``), the door (``door_normal``,
    ``door_yaw_deg``, ``door_pitch_deg``, ``touches``), the handle search (``search_cycles``,
    ``handle_origin``, ``handle_side``, ``face_touch_from_previous_cycle`` where that rule
    applied), the opening (``handle_turn_deg``) and, on a stop, ``failed_phase``.
    ``predict`` follows Stable-Baselines3's signature and is batched over vectorised
    environments (one internal controller per environment index), so
    ``stable_baselines3.common.evaluation.evaluate_policy(expert, env)`` works.

    With ``stop_action=True`` (for an env made with ``stop_action=True``) ``act`` and
    ``predict`` return 7-D actions: the six wrench components, then 1.0 once the expert has
    requested its safe stop (``stop_requested``), else 0.0, so the env ends the episode
    ``blocked`` without a ``declare_blocked()`` call.  The default is the 6-D action.
    """

    def __init__(
        self,
        params: ExpertParams | None = None,
        *,
        geometry: RobotGeometry = DEFAULT_GEOMETRY,
        mass_damper: MassDamperParams | None = None,
        step_dt: float = 0.02,
        stop_action: bool = False,
    ) -> None:
        self.params = params or ExpertParams()
        self.stop_action = bool(stop_action)
        self.geometry = geometry
        self.mass_damper = mass_damper or MassDamperParams()
        check_speeds(self.params, self.mass_damper.max_speed)
        self.step_dt = step_dt
        self._batch: list[ExpertPolicy] = []
        self.reset()

    # -- public API -------------------------------------------------------
    def reset(self) -> None:
        """Forget everything: a new episode starts with the next observation."""
        self.phase = "locate_door"
        self.phase_log: list[tuple[float, str]] = []
        self.estimates: dict[str, Any] = {}
        self.stop_requested = False
        self.stop_reason: str | None = None
        self.time = 0.0
        self._phase_start = 0.0
        self._script: Script | None = None
        self._script_started = False
        self._ft_bias = np.zeros(6)
        self.touch_threshold = self.params.touch_force
        self._obs = np.zeros(OBSERVATION_SIZE)
        self._steps_since_landing = 0
        self._guard_count = 0

    def act(self, obs: FloatArray) -> FloatArray:
        """The action for this observation (shape (6,), in [-1, 1]; (7,) with ``stop_action``)."""
        self._obs = np.asarray(obs, dtype=np.float64)
        self._steps_since_landing = self._steps_since_landing + 1 if self.all_feet_down else 0
        if self._script is None:
            self._script = self._run()
            self._set_phase("locate_door")
        if not self._script_started:
            # The first action of a fresh script: it reads the observation through self._obs.
            self._script_started = True
            action = next(self._script)
        elif self.phase in ("done", "stopped"):
            action = np.zeros(6)
        else:
            try:
                action = self._script.send(self._obs)
            except StopIteration:
                action = np.zeros(6)
        self.time += self.step_dt
        if self.stop_action:  # the wrench, then the safe stop
            stop = 1.0 if self.stop_requested else 0.0
            return np.append(np.clip(action, -1.0, 1.0), stop).astype(np.float32)
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    def warm_start(
        self,
        phase: str,
        obs: FloatArray,
        handover: Mapping[str, FloatArray] | None = None,
        **param_overrides: Any,
    ) -> None:
        """Reset and resume the state machine at ``phase`` (for the phase environments).

        ``"locate_door"`` is the expert's own start (a plain reset).  ``"locate_handle"``
        needs ``handover`` with ``door_normal`` and ``door_point`` (odometry GCS), what
        phases 1-2 leave behind; the robot is taken to stand aligned at the pose of ``obs``
        (the ``aligned_start`` of Eq. 15).  ``param_overrides`` replace fields of
        :class:`ExpertParams` for this and later episodes (e.g. ``search_range`` for a
        handle farther away than the paper's door allows); a ``phase_timeout`` override
        changes only the phases it names.
        """
        if param_overrides:
            timeouts = param_overrides.pop("phase_timeout", None)
            if timeouts is not None:  # a partial dict: the phases it names, the others unchanged
                param_overrides["phase_timeout"] = {**self.params.phase_timeout, **timeouts}
            self.params = replace(self.params, **param_overrides)
            check_speeds(self.params, self.mass_damper.max_speed)
        self.reset()
        if phase == "locate_door":
            return
        if phase != "locate_handle":
            raise ValueError(
                f"cannot warm-start the expert at {phase!r}; use 'locate_door' or 'locate_handle'"
            )
        if handover is None:
            raise ValueError("warm-starting at 'locate_handle' needs the door plane (handover)")
        self._obs = np.asarray(obs, dtype=np.float64)
        self.origin = self.position
        self.rot_o = self.rotation
        normal = np.asarray(handover["door_normal"], dtype=np.float64)
        normal = normal / np.linalg.norm(normal)
        n_rcs = self.rot_o.T @ normal
        yaw = float(np.arctan2(n_rcs[0], n_rcs[2]))  # Eqs (12)-(14), as _locate_door computes them
        pitch = float(-np.arcsin(np.clip(n_rcs[1], -1.0, 1.0)))
        self.door_normal = normal
        self.door_point = np.asarray(handover["door_point"], dtype=np.float64)
        self.door_rot = self.rot_o @ rot_y(yaw) @ rot_x(pitch)
        self.aligned_start = self.position
        self.estimates.update(door_normal=normal.copy(), door_yaw_deg=float(np.rad2deg(yaw)))
        self._script = self._run(start=phase)
        self._set_phase(phase)

    def predict(
        self,
        observation: FloatArray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        """Stable-Baselines3 ``predict``: batched actions, one controller per env index."""
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        while len(self._batch) < len(batch):
            self._batch.append(
                ExpertPolicy(
                    self.params,
                    geometry=self.geometry,
                    mass_damper=self.mass_damper,
                    stop_action=self.stop_action,
                )
            )
        starts = np.ones(len(batch), dtype=bool) if episode_start is None else np.asarray(episode_start)
        actions = np.empty((len(batch), 7 if self.stop_action else 6), dtype=np.float32)
        for i, ob in enumerate(batch):
            if starts[i] and episode_start is not None:
                self._batch[i].reset()
            actions[i] = self._batch[i].act(ob)
        return (actions[0] if single else actions), state

    # -- observation helpers --------------------------------------------------
    @property
    def wrench(self) -> FloatArray:
        """Observed wrench of the environment on the tool (RCS), less the bias measured at the tare."""
        return self._obs[OBSERVATION_SLICES["ft_wrench"]] - self._ft_bias

    @property
    def position(self) -> FloatArray:
        """Estimated body position (odometry GCS)."""
        return self._obs[OBSERVATION_SLICES["body_position"]].copy()

    @property
    def rotation(self) -> FloatArray:
        """Estimated body orientation ``^G_R R``."""
        return observed_rotation(self._obs)

    @property
    def _feet_settled(self) -> bool:
        """All feet have stood ``settled_steps`` steps: a swing's jolt has died away, a pulse is a touch."""
        return self._steps_since_landing >= self.params.settled_steps

    @property
    def all_feet_down(self) -> bool:
        """True while no tripod is in the air."""
        return bool(self._obs[OBSERVATION_SLICES["gait_phase"]][0] > 0.5)

    def tool_tip(self) -> FloatArray:
        """Tool end point Q in the odometry GCS (the robot knows its own tool)."""
        return self.position + self.rotation @ self.geometry.tool_tip_rcs

    # -- motion primitives (each yields actions) ---------------------------------
    def _action(self, velocity: FloatArray, omega: FloatArray | None = None) -> FloatArray:
        """Virtual wrench (normalised, RCS) that drives the body at ``velocity`` (GCS)."""
        rot = self.rotation
        md = self.mass_damper
        action = np.zeros(6)
        action[:3] = rot.T @ velocity / md.max_speed
        if omega is not None:
            action[3:] = rot.T @ omega / md.max_turn_rate
        return action

    def _check_timeout(self) -> None:
        limit = self.params.phase_timeout.get(self.phase)
        if limit is not None and self.time - self._phase_start > limit:
            raise _Stop(f"{self.phase}_timeout")

    def _check_guard(self) -> None:
        """A free or guarded move that meets ``guard_force`` for ``guard_steps`` steps stops safely."""
        over = float(np.linalg.norm(self.wrench[:3])) > self.params.guard_force
        self._guard_count = self._guard_count + 1 if over else 0
        if self._guard_count >= self.params.guard_steps:
            raise _Stop("unexpected_contact")

    def _servo(self, target: FloatArray, speed: float, target_rot: FloatArray | None = None) -> FloatArray:
        p = self.params
        error = target - self.position
        velocity = p.position_gain * error
        norm = np.linalg.norm(velocity)
        if norm > speed:
            velocity *= speed / norm
        omega = None
        if target_rot is not None:
            rel = target_rot @ self.rotation.T
            omega = p.rotation_gain * rotation_vector(rel)
            w = np.linalg.norm(omega)
            if w > p.turn_rate:
                omega *= p.turn_rate / w
        return self._action(velocity, omega)

    def _move_to(
        self, target: FloatArray, *, speed: float | None = None, target_rot: FloatArray | None = None
    ) -> Script:
        """Free move to a body position (and orientation) in the GCS."""
        p = self.params
        speed = speed or p.travel_speed
        while True:
            pos_ok = np.linalg.norm(target - self.position) < p.position_tolerance
            rot_ok = target_rot is None or np.linalg.norm(rotation_vector(target_rot @ self.rotation.T)) < (
                p.rotation_tolerance
            )
            if pos_ok and rot_ok:
                return
            self._check_timeout()
            self._check_guard()
            yield self._servo(target, speed, target_rot)

    def _hold(self, steps: int, target: FloatArray | None = None) -> Script:
        target = self.position if target is None else target
        for _ in range(steps):
            yield self._servo(target, self.params.travel_speed)

    def _guarded(
        self,
        direction: FloatArray,
        max_distance: float,
        touched: Callable[[FloatArray], bool],
        *,
        speed: float | None = None,
        bias: FloatArray | None = None,
        fast_for: float = 0.0,
    ) -> Generator[FloatArray, FloatArray, FloatArray | None]:
        """Move along ``direction`` (GCS unit vector) until ``touched(wrench)`` or ``max_distance``.

        The body is held on the line through the start point (a P loop on the
        perpendicular error).  The first ``fast_for`` metres, where no contact is
        expected, go at ``travel_speed``.  Returns the body position at the touch, or None.
        A pulse is believed at once when all six feet have stood for ``settled_steps``
        steps or when it crosses the threshold scaled by ``strong_pulse_scale``.  A weaker
        pulse that lasts ``weak_pulse_steps`` steps while a tripod swings (or has just
        landed) is confirmed first: the body holds until the feet have stood (at most
        ``confirm_steps``), and the move goes on if the pulse has gone.
        """
        p = self.params
        speed = speed or p.touch_speed
        start = self.position
        direction = direction / np.linalg.norm(direction)
        pulses = 0
        while True:
            # A pulse counts at once when all feet have stood for a while; otherwise it must last
            # weak_pulse_steps or be strong: a tripod landing jolts the tool for a step or two.
            # Reacting at the first step matters: a latched door gives ~1 mm (the bolt's play) and
            # then stops hard, so a late reaction meets the latch at full approach speed.
            self._check_guard()
            stable = self._feet_settled
            pulses = pulses + 1 if touched(self.wrench) else 0
            if (stable and pulses >= 1) or touched(self.wrench * p.strong_pulse_scale):
                return self.position
            if pulses >= p.weak_pulse_steps:
                # A lasting weak pulse with a tripod in the air or just down: a real contact,
                # or the jolt of a swing (seen: 4-5 N on X_R for two steps, a false lever neck).
                # Hold the body until the feet have stood for a while, and believe only a pulse
                # that is still there; a real contact stays pressed while the body holds.
                hit = self.position
                for _ in range(p.confirm_steps):
                    if self._feet_settled:
                        break
                    yield self._servo(hit, speed)
                if touched(self.wrench):
                    return hit
                pulses = 0
            travelled = float((self.position - start) @ direction)
            if travelled >= max_distance:
                return None
            self._check_timeout()
            offset = self.position - start
            perpendicular = offset - (offset @ direction) * direction
            along = (
                speed
                if travelled >= fast_for
                else min(p.travel_speed, max(speed, p.fast_slowdown_gain * (fast_for - travelled)))
            )
            if self._steps_since_landing < p.swing_slow_steps:
                # With a tripod in the air (or just down) the approach slows to swing_speed.
                along = min(along, p.swing_speed)
            velocity = along * direction - p.position_gain * perpendicular
            if bias is not None:
                velocity = velocity + bias
            yield self._action(velocity)

    def _legs_follow(self, max_steps: int = 150) -> Script:
        """Stand still until the gait has re-centred the feet under the body (Fig. 4's "legs follow")."""
        target = self.position
        settled = 0
        for _ in range(max_steps):
            offsets = self._obs[OBSERVATION_SLICES["foot_offsets"]]
            settled = settled + 1 if self.all_feet_down and np.max(offsets) < 0.025 else 0
            if settled >= 5:
                return
            yield self._servo(target, self.params.travel_speed)

    def _pulse(self, axis: int, sign: float) -> Callable[[FloatArray], bool]:
        """Predicate: the wrench component ``axis`` times ``sign`` exceeds the touch force."""
        threshold = self.touch_threshold
        return lambda wrench: bool(sign * wrench[axis] > threshold)

    # -- the state machine -----------------------------------------------------
    def _set_phase(self, phase: str) -> None:
        self.phase = phase
        self._phase_start = self.time
        self.phase_log.append((round(self.time, 6), phase))

    def _tare(self) -> Script:
        """Hold still and measure the F/T sensor in free air: its bias and its noise.

        The real robot tares its sensor before a task; here the mean reading of
        ``tare_steps`` steps (``noisy_tare_steps`` when the noise sets the threshold) is the
        bias (subtracted from every later reading) and the
        largest per-axis force std sets the pulse threshold to
        ``max(touch_force, noise_sigmas * std)``, so a noisy sensor does not fire false touches.
        """
        p = self.params
        readings: list[FloatArray] = []

        def measure() -> bool:
            """Bias and threshold from the readings so far; True if the noise sets the threshold."""
            if len(readings) < 2:
                return False
            self._ft_bias, noise = tare_statistics(readings)
            self.touch_threshold = max(p.touch_force, p.noise_sigmas * noise)
            return p.noise_sigmas * noise > p.touch_force

        def read_until(count: int) -> Script:
            """Hold still until ``count`` readings are in."""
            while len(readings) < count:
                readings.append(self._obs[OBSERVATION_SLICES["ft_wrench"]].copy())
                yield np.zeros(6)

        yield from read_until(p.tare_steps)
        if measure():
            # A noisy sensor: its threshold is only as good as the std estimate, so tare longer.
            yield from read_until(p.noisy_tare_steps)
            measure()
        self.estimates.update(
            ft_bias=self._ft_bias.copy(), touch_threshold=self.touch_threshold, tare_steps=len(readings)
        )

    def _run(self, start: str = "locate_door") -> Script:
        try:
            yield from self._tare()
            if start == "locate_door":
                yield from self._locate_door()
                yield from self._align()
            yield from self._locate_handle()
            yield from self._open_door()
            yield from self._walk_through()
            self._set_phase("done")
        except _Stop as stop:
            self.stop_requested = True
            self.stop_reason = stop.reason
            self.estimates["failed_phase"] = self.phase
            self._set_phase("stopped")
        while True:
            yield np.zeros(6)

    def _locate_door(self) -> Script:
        """Phase 1: three touches and the door frame (Eqs 8-14)."""
        p = self.params
        self.origin = self.position
        self.rot_o = self.rotation
        forward = self.rot_o @ np.array([0.0, 0.0, -1.0])
        pulse_z = self._pulse(2, 1.0)
        # The tool's vertical rod spans the handle band at the home height, so a touch could land
        # on the lever instead of the door.  A and B are touched with the rod above the band
        # (body raised), C below it (back + down instead of Eq. 8's back + up; same geometry).
        yield from self._move_to(self.origin + self.rot_o @ np.array([0.0, p.touch_raise, 0.0]))
        touches = []
        for k in range(3):
            # Touch A at a moderate speed (the door distance is unknown); from O'' the door is
            # as far as the back-off whatever its yaw, so most of that move goes fast.
            fast = max(0.0, p.backoff_down - 0.03) if k == 2 else 0.0
            speed = p.first_touch_speed if k == 0 else p.touch_speed
            hit = yield from self._guarded(
                forward, p.first_touch_max if k == 0 else 0.6, pulse_z, speed=speed, fast_for=fast
            )
            if hit is None:
                raise _Stop("door_not_found")
            touches.append(hit)
            if k == 0:  # A -> O': back and left, equal parts
                target = hit + self.rot_o @ np.array([-p.backoff_lateral, 0.0, p.backoff_lateral])
            elif k == 1:  # B -> O'': back and down, equal parts: first back, clear of the lever
                yield from self._move_to(hit + self.rot_o @ np.array([0.0, 0.0, p.backoff_down]))
                target = hit + self.rot_o @ np.array([0.0, -p.backoff_down, p.backoff_down])
            else:  # straight back before anything else, so no later move sweeps the handle band
                target = hit + self.rot_o @ np.array([0.0, 0.0, 0.15])
            yield from self._move_to(target)
        a, b, c = touches
        normal = np.cross(a - b, c - b)  # Eq. (9)
        n_rcs = self.rot_o.T @ normal  # Eq. (10)
        if n_rcs[2] < 0.0:  # choose the normal pointing at the robot (docs/paper.md, decision 2)
            n_rcs = -n_rcs
        n_rcs /= np.linalg.norm(n_rcs)
        yaw = float(np.arctan2(n_rcs[0], n_rcs[2]))  # Eq. (12)
        pitch = float(-np.arcsin(n_rcs[1]))  # Eq. (13)
        if abs(pitch) > np.deg2rad(p.max_door_pitch_deg):
            # Doors hang plumb, so B and C (straight below it) should lie at one depth: one of them
            # met a lever, which stands proud of the face towards the robot.  C on a low lever
            # moves only the pitch (keep Eq. 12's yaw); B on a high lever moves the yaw too (take
            # it from A and C).  Either way the door is taken as plumb.
            self.estimates["door_pitch_rejected_deg"] = float(np.rad2deg(pitch))
            a_r, b_r, c_r = (self.rot_o.T @ t for t in (a, b, c))
            if b_r[2] > c_r[2]:  # B nearer the robot (RCS z points back): B is on the lever
                along = c_r - a_r  # the door's horizontal line, A to C; its normal faces the robot
                sign = 1.0 if -along[0] >= 0.0 else -1.0
                yaw = float(np.arctan2(sign * along[2], -sign * along[0]))
                self.estimates["door_touch_rejected"] = "B"
            else:
                self.estimates["door_touch_rejected"] = "C"
            pitch = 0.0
            n_rcs = np.array([np.sin(yaw), 0.0, np.cos(yaw)])
        door_rot = self.rot_o @ rot_y(yaw) @ rot_x(pitch)  # Eq. (14) without the printed inverse
        self.door_normal = self.rot_o @ n_rcs
        # A point of the door plane: tool tip at touch A, moved onto the rod's surface.
        tip_a = a + self.rot_o @ self.geometry.tool_tip_rcs
        self.door_point = tip_a - self.door_normal * p.rod_radius
        self.door_rot = door_rot
        self.estimates.update(
            door_normal=self.door_normal.copy(),
            door_yaw_deg=float(np.rad2deg(yaw)),
            door_pitch_deg=float(np.rad2deg(pitch)),
            touches=[t.copy() for t in touches],
        )

    def _door_axes(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Right, up and forward (into the door) of the aligned robot, in the GCS."""
        return self.door_rot[:, 0].copy(), self.door_rot[:, 1].copy(), -self.door_normal

    def _plane_distance(self, point: FloatArray) -> float:
        return float((point - self.door_point) @ self.door_normal)

    def _align(self) -> Script:
        """Phase 2 (Eq. 15): face the door, the legs following.

        The paper returns to O and turns there; with a 45 deg door the tool would
        then sweep through the door, so the body first backs off along the normal
        to where the aligned tool tip will stand ``align_tool_clearance`` off the door.
        """
        self._set_phase("align")
        p = self.params
        tip_reach = float(-self.geometry.tool_tip_rcs[2])  # tool tip ahead of the body centre
        along = self._plane_distance(self.origin)
        base = self.origin + self.door_normal * (tip_reach + p.align_tool_clearance - along)
        keep_height = base.copy()
        keep_height[1] = self.origin[1]
        if self._plane_distance(keep_height) > self._plane_distance(self.position):
            yield from self._move_to(keep_height)
        yield from self._move_to(keep_height, target_rot=self.door_rot)
        self.aligned_start = self.position

    def _locate_handle(self) -> Script:
        """Phase 3 (Eqs 16-17): cycles right, then left, until the handle is felt.

        A pass searches both directions from the aligned start raised by one of
        ``search_lifts``, out to ``search_range``; a far pass at the first lift searches on from
        ``search_range`` to ``search_range_far``, and an outer pass from there to
        ``search_range_outer``, each first on the side where the pass before ended.  After the
        first pass, the raised passes come next where a sweep met something with no lever
        below it (a high lever met side-on), and last otherwise.  Each pass runs only when the
        ones before found nothing, with the phase's timeout again.  A touch
        that meets nothing (the tool is past the wall's end) ends the search on that side, in
        this pass and the later ones; when both sides have ended so, ``door_lost``.
        """
        self._set_phase("locate_handle")
        right, up, forward = self._door_axes()
        self._search_cycles = 0  # search cycles (touch, back off, move sideways), for evaluation
        p = self.params
        lifts = p.search_lifts
        right_first, left_first = (1.0, -1.0), (-1.0, 1.0)
        lifted = [(lift, 0.0, p.search_range, right_first) for lift in lifts[1:]]
        wider = []
        reached, last_sides = p.search_range, right_first
        for reach in (p.search_range_far, p.search_range_outer):
            if reach > reached:
                # At the first lift, first on the side where the pass before ended.
                last_sides = left_first if last_sides == right_first else right_first
                wider.append((lifts[0], reached, reach, last_sides))
                reached = reach
        first = (lifts[0], 0.0, p.search_range, right_first)
        # (side, pass base) where the last sweep ended in the gap without a neck, or None
        self._gap_end: tuple[float, FloatArray] | None = None
        self._lost_sides: set[float] = set()  # sides where a touch met nothing (no door there)
        self._side_on_pulse = False  # a sweep met something with no lever below it
        # (side, distance along it from the pass's base) of the farthest such pulse
        self._side_on_at: tuple[float, float] | None = None
        if (yield from self._run_pass(0, first, right, up, forward)):
            return
        # A pulse with no lever below it is what a lever above the rod's reach gives (met
        # side-on): the raised passes next, out past that pulse and on its side first.  Without
        # one, the handle is farther away than the first pass reached, or high and farther: the
        # wider passes first, and the raised ones as soon as a wider pass meets such a pulse.
        self.estimates["side_on_pulse"] = self._side_on_pulse
        later = lifted + wider if self._side_on_pulse else wider + lifted
        k = 0
        while later:
            search = later.pop(0)
            k += 1
            self._phase_start = self.time
            if (yield from self._run_pass(k, self._toward_side_on(search), right, up, forward)):
                return
            if self._side_on_pulse:
                later = [s for s in later if s in lifted] + [s for s in later if s not in lifted]
        raise _Stop("handle_not_found")

    def _toward_side_on(
        self, search: tuple[float, float, float, tuple[float, float]]
    ) -> tuple[float, float, float, tuple[float, float]]:
        """A raised pass from the start, reaching past the farthest side-on pulse, on its side first."""
        lift, start, reach, _ = search
        if self._side_on_at is None or lift == self.params.search_lifts[0] or start > 0.0:
            return search
        side, distance = self._side_on_at
        reach = min(max(reach, distance + self.params.search_step), self.params.search_range_outer)
        return lift, start, reach, (side, -side)

    def _run_pass(
        self,
        k: int,
        search: tuple[float, float, float, tuple[float, float]],
        right: FloatArray,
        up: FloatArray,
        forward: FloatArray,
    ) -> Generator[FloatArray, FloatArray, bool]:
        """Pass ``k`` (0-based): ``search`` is (lift, start, reach, sides); True once the handle is found."""
        lift, start, reach, sides = search
        self.estimates["search_passes"] = k + 1
        base = self.aligned_start + up * lift
        return (
            yield from self._search_pass(
                base, right, up, forward, start=start, reach=reach, sides=sides, far=start > 0.0
            )
        )

    def _search_pass(
        self,
        base: FloatArray,
        right: FloatArray,
        up: FloatArray,
        forward: FloatArray,
        *,
        start: float,
        reach: float,
        sides: tuple[float, float],
        far: bool,
    ) -> Generator[FloatArray, FloatArray, bool]:
        """One search from ``start`` to ``reach`` m either side of ``base``, ``sides`` (+1 right) in order.

        True once the handle is found (Eq. 17).  ``far``: the far pass, which goes on in the gap
        from where the pass before ended when that is its first side's start (at its own
        height).  Otherwise the tool leaves the gap (:meth:`_leave_gap`) before it moves along
        the door to this side's start: a move along the door inside the gap would meet the neck
        of a handle that the sweeps passed in front of.
        """
        p = self.params
        for k, side in enumerate(sides):
            if side in self._lost_sides:
                continue
            gap_end = self._gap_end
            if far and k == 0 and gap_end is not None and gap_end[0] == side:
                # The pass before ended in the gap at this side's start: go on from there, moved
                # straight to this pass's height (leaving the gap is what caught the rod).
                yield from self._move_to(self.position + (base - gap_end[1]))
            else:
                yield from self._leave_gap(base, right, forward)
                # To the pass's start on this side at the start of each direction.
                yield from self._move_to(base + side * right * start)
            self._gap_end = None
            travelled = start
            previous_touch: FloatArray | None = None  # the previous cycle's door-face touch
            front_slides = 0
            while travelled < reach:
                self._search_cycles += 1
                self.estimates["search_cycles"] = self._search_cycles
                # 4a: touch the door, back off into the gap between door and lever.
                hit = yield from self._touch_door(forward)
                if (
                    hit is not None
                    and front_slides < p.lever_front_retries
                    and self._touch_stands_off(hit, previous_touch)
                ):
                    # The touch met a lever's front, not the door: a sweep from here would pass in
                    # front of the lever and miss its neck.  Back off, slide back past the lever's
                    # tip and take the cycle again there, so that the sweep passes behind the lever.
                    front_slides += 1
                    self.estimates["lever_front_touches"] = self.estimates.get("lever_front_touches", 0) + 1
                    yield from self._move_to(hit - forward * p.gap_backoff)
                    yield from self._move_to(self.position - side * right * p.lever_front_slide)
                    travelled -= p.lever_front_slide
                    previous_touch = None
                    continue
                if hit is None:
                    # Past the end of what the tool can touch on this side (the wall's end, or an
                    # opening): this side is searched out, for the later passes too.
                    self._lost_sides.add(side)
                    self.estimates["door_lost_sides"] = len(self._lost_sides)
                    if len(self._lost_sides) == 2:
                        raise _Stop("door_lost")
                    yield from self._move_to(
                        self.position + forward * float((base - self.position) @ forward)
                    )
                    break
                e_prime = hit
                gap_pos = hit - forward * p.gap_backoff
                yield from self._move_to(gap_pos)
                # 4b: sideways up to one search step; a pulse on X_R is the lever's neck.
                step = min(p.search_step, reach - travelled)
                neck = yield from self._guarded(
                    side * right, step, self._pulse(0, -side), speed=p.search_speed
                )
                if neck is None:
                    travelled += step
                    previous_touch = e_prime
                    continue
                beside_neck = float((neck - e_prime) @ (side * right)) < p.rose_clearance
                if beside_neck and previous_touch is not None:
                    # The neck was felt right beside this cycle's door touch, which may then have
                    # met the handle's rose: Eq. (17) takes the face depth from the previous cycle's
                    # touch instead (measurements: docs/expert_parameters.md, `rose_clearance`).
                    e_prime = previous_touch
                    self.estimates["face_touch_from_previous_cycle"] = True
                # 4c/4d: back by less than a lever length, then down onto the lever.
                f_pos = neck
                yield from self._move_to(f_pos - side * right * p.lever_backoff)
                yield from self._legs_follow()  # the feet re-centre before the handle work
                g_prime = self.position
                lever = yield from self._guarded(-up, p.drop_max, self._pulse(1, 1.0))
                if lever is None:
                    yield from self._move_to(g_prime)
                    # The lever may point the way the sweep went (a start beyond the handle).
                    if (yield from self._neck_from_beyond(base, side, f_pos, right, up, forward)):
                        return True
                    self._side_on_pulse = True
                    distance = float((f_pos - base) @ (side * right))
                    if self._side_on_at is None or distance > self._side_on_at[1]:
                        self._side_on_at = (side, distance)
                    yield from self._leave_gap(base, right, forward)
                    break  # "the handle is not in this direction"
                self._handle_found(side, e_prime, f_pos, lever, right, up)
                self._check_handle_height()
                return True
            else:  # the sweep reached ``reach`` without a neck: the tool is in the gap there
                self._gap_end = (side, base)
        return False

    def _neck_from_beyond(
        self,
        base: FloatArray,
        side: float,
        f_pos: FloatArray,
        right: FloatArray,
        up: FloatArray,
        forward: FloatArray,
    ) -> Generator[FloatArray, FloatArray, bool]:
        """After a neck with no lever below the back-off: look for the lever past the neck.

        A sweep that meets the neck from the side its lever does not point to (the robot started
        beyond the handle) drops beside the neck onto nothing.  The tool leaves the gap, moves in
        front of the lever past its tip (``lever_front_slide`` beyond the neck), touches the door
        there and sweeps back; a neck met so has its lever on the near side, and the drop onto it
        gives Eq. (17) its three contacts as usual.  True once the handle is found; False (the
        tool out of the gap) where that finds no neck and lever, as a lever above the rod's reach
        gives.
        """
        p = self.params
        self.estimates["neck_from_beyond_tries"] = self.estimates.get("neck_from_beyond_tries", 0) + 1
        yield from self._leave_gap(base, right, forward)
        past = f_pos + side * right * p.lever_front_slide
        yield from self._move_to(past + forward * float((self.position - past) @ forward))
        hit = yield from self._touch_door(forward)
        if hit is None or self._touch_stands_off(hit, None):
            yield from self._leave_gap(base, right, forward)
            return False
        yield from self._move_to(hit - forward * p.gap_backoff)
        neck = yield from self._guarded(
            -side * right, p.lever_front_slide + 0.05, self._pulse(0, side), speed=p.search_speed
        )
        if neck is None:
            yield from self._leave_gap(base, right, forward)
            return False
        yield from self._move_to(neck + side * right * p.lever_backoff)
        yield from self._legs_follow()
        g_prime = self.position
        lever = yield from self._guarded(-up, p.drop_max, self._pulse(1, 1.0))
        if lever is None:
            yield from self._move_to(g_prime)
            yield from self._leave_gap(base, right, forward)
            return False
        self.estimates["neck_from_beyond"] = True
        self._handle_found(-side, hit, neck, lever, right, up)
        self._check_handle_height()
        return True

    def _touch_door(self, forward: FloatArray) -> Generator[FloatArray, FloatArray, FloatArray | None]:
        """A guarded move to the door (fast up to 2 cm short of the plane estimate): the touch, or None."""
        gap = self._plane_distance(self.tool_tip()) - self.params.rod_radius
        return (
            yield from self._guarded(forward, gap + 0.05, self._pulse(2, 1.0), fast_for=max(0.0, gap - 0.02))
        )

    def _leave_gap(self, base: FloatArray, right: FloatArray, forward: FloatArray) -> Script:
        """Back out of the door-lever gap, straight away from the door, to ``base``'s standoff.

        Where a sweep ended in the gap without a neck (``_gap_end``), the tool first slides back
        along the door by ``gap_exit_slide``, clear of a lever whose tip may lie over it.
        """
        p = self.params
        if self._gap_end is not None:
            yield from self._move_to(self.position - self._gap_end[0] * right * p.gap_exit_slide)
        back = float((base - self.position) @ forward)  # < 0: base stands farther off the door
        if back < -p.position_tolerance:
            yield from self._move_to(self.position + forward * back)

    def _touch_stands_off(self, hit: FloatArray, previous_touch: FloatArray | None) -> bool:
        """The touch at ``hit`` stopped ``lever_front_standoff`` or more short of the door.

        Short of the previous cycle's door touch where there is one (the plane estimate's yaw
        error grows with the distance along the door, the door between two touches is flat),
        else of the estimated door plane.
        """
        p = self.params
        if previous_touch is not None:
            short = self._plane_distance(hit) - self._plane_distance(previous_touch)
        else:
            short = self._plane_distance(self.tool_tip()) - p.rod_radius
        return short >= p.lever_front_standoff

    def _handle_found(
        self,
        side: float,
        e_prime: FloatArray,
        f_pos: FloatArray,
        g_pos: FloatArray,
        right: FloatArray,
        up: FloatArray,
    ) -> None:
        """Eq. (17) with the rod, neck and lever radii (docs/paper.md, decision 6)."""
        p = self.params
        rot = self.door_rot
        tip_f = f_pos + rot @ self.geometry.tool_tip_rcs
        tip_g = g_pos + rot @ self.geometry.tool_tip_rcs
        tip_e = e_prime + rot @ self.geometry.tool_tip_rcs
        lateral = float(tip_f @ right) + side * (p.rod_radius + p.handle_neck_radius)
        rod_axis_height = float(tip_g @ up) + self.geometry.tool_drop
        height = rod_axis_height - p.rod_radius - p.handle_lever_radius
        plane = tip_e - self.door_normal * p.rod_radius
        origin = plane + right * (lateral - float(plane @ right)) + up * (height - float(plane @ up))
        self.handle_side = side
        self.handle_origin = origin
        self.lever_contact = tip_g
        self.estimates.update(handle_origin=origin.copy(), handle_side="right" if side > 0 else "left")

    def _check_handle_height(self) -> None:
        """Reject a handle estimate outside ``handle_band`` (height above the floor, gravity's up).

        The odometry frame is the start pose, standing level at the home height, so the floor
        is ``home_body_height`` below its origin.

        Raises:
            _Stop: ``handle_not_found``.
        """
        height = float(self.handle_origin[1]) + self.geometry.home_body_height
        self.estimates["handle_height"] = height
        low, high = self.params.handle_band
        if not low <= height <= high:
            raise _Stop("handle_not_found")

    def _open_door(self) -> Script:
        """Phase 4 (Eq. 18): turn the handle down to its stop, then push the door."""
        self._set_phase("open_door")
        p = self.params
        right, up, forward = self._door_axes()
        side = self.handle_side
        # The horizontal rod's axis touches the lever top at radius r from the handle axis.
        axis_point = self.handle_origin + self.door_normal * float(
            (self.lever_contact - self.handle_origin) @ self.door_normal
        )
        rod_axis = self.lever_contact + up * self.geometry.tool_drop
        radial = rod_axis - axis_point
        radius = float(np.linalg.norm(radial))
        psi0 = float(np.arctan2(radial @ up, -side * (radial @ right)))
        psi = psi0
        tip_offset = rod_axis - self.position  # body -> rod axis at the contact (fixed while turning)
        arc_forces: list[tuple[float, float]] = []  # (turned angle, in-plane force) step by step
        while True:
            self._check_timeout()
            # The lever's reaction tilts with it: judge the end stop on the in-plane force.
            in_plane = float(np.hypot(self.wrench[0], self.wrench[1]))
            if in_plane > p.end_stop_force:
                break
            arc_forces.append((psi0 - psi, in_plane))
            if psi0 - psi >= p.turn_min_angle:  # from here on a lever's spring must push back
                spring = _spring_force(arc_forces, psi0 - psi)
                if spring < p.turn_spring_force:
                    self.estimates["turn_spring_force"] = spring
                    raise _Stop("handle_not_turned")
            if psi0 - psi > p.turn_max_angle:  # psi decreases as the lever turns down
                raise _Stop("handle_end_not_felt")
            # The arc of Eq. (18): the contact point circles the handle axis, going down.
            target_rod = axis_point + (radius - p.press_depth) * (
                -side * np.cos(psi) * right + np.sin(psi) * up
            )
            target_body = target_rod - tip_offset
            reached = np.linalg.norm(target_body - self.position) < 0.004
            if reached:
                psi -= p.turn_speed * self.step_dt / max(radius, 1e-3)
            yield self._servo(target_body, p.travel_speed)
        self.estimates["handle_turn_deg"] = float(np.rad2deg(psi0 - psi))
        self._confirm_turn(psi0 - psi, arc_forces)
        # Push the door with the handle held down (the rod keeps pressing the lever).
        start = self.position
        press = start - up * p.press_depth
        stalled_steps = 0
        push_peak = 0.0
        hold_forces: list[float] = []
        while float((self.position - start) @ forward) < p.push_distance:
            self._check_timeout()
            hold_forces.append(float(np.hypot(self.wrench[0], self.wrench[1])))
            push_peak = max(push_peak, float(self.wrench[2]))
            self.estimates["push_peak_force"] = push_peak
            if self.wrench[2] > p.blocked_force:
                stalled_steps += 1
                if stalled_steps >= 3:  # three steps in a row: not a transient
                    travel = float((self.position - start) @ forward)
                    self.estimates["push_stall_travel"] = travel
                    if not (p.pull_doors and travel < p.pull_detect_travel):
                        raise _Stop("door_blocked")
                    # No give at all with the handle turned: a door stop, perhaps. Pull instead.
                    yield from self._pull_door(press)
            else:
                stalled_steps = 0
            offset = self.position - press
            perpendicular = offset - (offset @ forward) * forward
            yield self._action(p.touch_speed * forward - p.position_gain * perpendicular)
        hold = float(np.median(hold_forces)) if hold_forces else 0.0
        self.estimates["push_hold_force"] = hold
        if hold < p.push_hold_force:
            raise _Stop("door_blocked")
        self.push_end = self.position

    def _pull_door(self, press: FloatArray) -> Script:
        """Pull door: with the lever held down, pull the handle along its arc about the hinge axis.

        The handle's point circles the estimated hinge axis, ``R = pull_hinge_radius`` from it on
        the side away from the handle: with ``u`` the door's in-plane direction from hinge to
        handle and ``n`` the door normal toward the robot, the point at opening angle ``theta`` is
        ``hinge + R (cos(theta) u + sin(theta) n)``, and the body keeps its offset from it (the
        rod in the door-lever gap, pressed down on the lever).  ``theta`` advances at
        ``pull_speed / R`` while the body keeps up; a pull force above ``pull_blocked_force`` for
        three steps in a row is a door that gives neither way (``door_blocked``).

        A leaf that follows to ``pull_gap_angle`` is a pull door (``estimates["opening"]``), and
        the expert stops there (``pull_door_cannot_pass``): the walk around the opening leaf is not
        part of it yet (``docs/pull_doors.md``).

        Raises:
            _Stop: ``door_blocked`` (no give either way) or ``pull_door_cannot_pass``.
        """
        self._set_phase("pull_door")
        p = self.params
        right, _, forward = self._door_axes()
        toward_robot = -forward
        u = self.handle_side * right  # hinge -> handle, in the door plane
        radius = p.pull_hinge_radius
        hinge = self.handle_origin - radius * u
        offset = press - self.handle_origin  # body relative to the handle point, held
        theta = 0.0
        pulled_steps = 0
        while theta < p.pull_gap_angle:
            self._check_timeout()
            if -self.wrench[2] > p.pull_blocked_force:
                pulled_steps += 1
                if pulled_steps >= 3:
                    self.estimates["pull_blocked_force"] = float(-self.wrench[2])
                    raise _Stop("door_blocked")
            else:
                pulled_steps = 0
            point = hinge + radius * (np.cos(theta) * u + np.sin(theta) * toward_robot)
            target = point + offset
            if np.linalg.norm(target - self.position) < 0.004:
                theta += p.pull_speed * self.step_dt / radius
            yield self._servo(target, p.travel_speed)
        self.estimates["opening"] = "pull"
        self.estimates["pull_angle_deg"] = float(np.rad2deg(theta))
        raise _Stop("pull_door_cannot_pass")

    def _confirm_turn(self, turned: float, arc_forces: list[tuple[float, float]]) -> None:
        """Believe the end stop only after an arc that felt like a lever turning (see ExpertParams).

        Raises:
            _Stop: ``door_blocked`` (the handle would not turn) or ``handle_not_turned`` (no
                spring pushed back: the tool was not on a lever).
        """
        p = self.params
        if turned < p.turn_min_angle:
            raise _Stop("door_blocked")
        spring = _spring_force(arc_forces, turned)
        self.estimates["turn_spring_force"] = spring
        if spring < p.turn_spring_force:
            raise _Stop("handle_not_turned")

    def _walk_through(self) -> Script:
        """Phase 5 (Eqs 19-21): release the handle, line up with the door, walk through."""
        self._set_phase("walk_through")
        p = self.params
        right, up, forward = self._door_axes()
        side = self.handle_side
        self._yield_log: deque[tuple[float, float]] = deque()  # (time, body along ``forward``)
        hold = forward * p.door_hold_speed
        # Walk with the vertical rod's tip above the lever, so the tool sliding along the opening
        # leaf cannot catch the handle near the free edge.
        tip_above_body = float(self.rotation @ self.geometry.tool_tip_rcs @ up)
        lever_top = float(self.handle_origin @ up) + p.handle_lever_radius
        home_height = lever_top + p.rod_radius + p.walk_tool_clearance - tip_above_body
        # Not higher than the legs walk well: over a high handle the clearance shrinks instead.
        self.estimates["walk_lift_wanted"] = float(home_height)
        home_height = min(home_height, p.max_walk_lift)
        # Eq. (19): up over the handle, keeping the tool pressed on the door; at least to the
        # walking height, so the walk needs no rise while the tool slides on the leaf (a rise
        # against the leaf makes friction pulses that fire the touch reflex step after step).
        rise = max(p.release_height, home_height - float(self.position @ up))
        target = self.position + up * rise
        yield from self._creep_to(target, hold)
        # Eq. (20): sideways until the robot's handle-side edge lines up with the handle, here
        # `walk_inset` beyond it for room on the hinge side.
        width = self.geometry.robot_width
        lateral_target = float(self.handle_origin @ right) - side * (width / 2.0 - p.walk_inset)
        target = self.position + right * (lateral_target - float(self.position @ right))
        yield from self._creep_to(target, hold)
        # Eq. (21): forward by foot-to-door + l_R (+ margin), back to the home height on the way.
        rear_foot = self.position + self.rotation @ self.geometry.home_feet_rcs[3]  # foot 4
        distance = self._plane_distance(rear_foot) + self.geometry.robot_length + p.walk_margin
        start = self.position
        while float((self.position - start) @ forward) < distance:
            self._check_timeout()
            self._check_door_yields(forward)
            offset = self.position - start
            lateral = offset - (offset @ forward) * forward
            lateral = lateral - (lateral @ up) * up  # keep the line sideways...
            height_error = home_height - float(self.position @ up)  # ...and rise over the handle
            velocity = (
                p.walk_speed * forward - p.position_gain * lateral + p.position_gain * height_error * up
            )
            yield self._action(velocity)
        yield from self._hold(10)

    def _check_door_yields(self, forward: FloatArray) -> None:
        """Stop (``door_too_heavy``) where the body advanced under ``door_yield_distance`` in a window."""
        p = self.params
        log = self._yield_log
        log.append((self.time, float(self.position @ forward)))
        window_start = self.time - p.door_yield_time
        # Keep the latest sample at or before the window's start first.
        while len(log) > 1 and log[1][0] <= window_start:
            log.popleft()
        if log[0][0] <= window_start and log[-1][1] - log[0][1] < p.door_yield_distance:
            raise _Stop("door_too_heavy")

    def _creep_to(self, target: FloatArray, hold: FloatArray) -> Script:
        """Free move in the door plane while creeping forward to keep the tool on the door."""
        p = self.params
        forward = -self.door_normal
        while True:
            error = target - self.position
            error_in_plane = error - (error @ forward) * forward
            if np.linalg.norm(error_in_plane) < p.position_tolerance * 2:
                return
            self._check_timeout()
            self._check_door_yields(forward)
            velocity = p.position_gain * error_in_plane
            speed = np.linalg.norm(velocity)
            if speed > p.door_side_speed:
                velocity *= p.door_side_speed / speed
            yield self._action(velocity + hold)


__all__ = ["PHASES", "ExpertParams", "ExpertPolicy", "rotation_vectors_to_matrices"]
