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

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexdoor_env.body_control import MassDamperParams, rotation_vectors_to_matrices
from hexdoor_env.door_env import OBSERVATION_SIZE
from hexdoor_env.frames import rot_x, rot_y
from hexdoor_env.geometry import DEFAULT_GEOMETRY, RobotGeometry
from policies.expert_params import ExpertParams, check_speeds
from policies.expert_handle_search import HandleSearch
from policies.expert_motion import SafeStop, Script
from policies.expert_opening import DoorOpening

FloatArray = NDArray[np.float64]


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


class ExpertPolicy(HandleSearch, DoorOpening):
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

    # -- the state machine -----------------------------------------------------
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
        except SafeStop as stop:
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
                raise SafeStop("door_not_found")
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


__all__ = ["PHASES", "ExpertParams", "ExpertPolicy", "rotation_vectors_to_matrices"]
