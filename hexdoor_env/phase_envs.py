"""Phase environments of the door task: ``HexDoorLocateHandle-v0`` and ``HexDoorLocateDoor-v0``.

Both are :class:`~hexdoor_env.door_env.HexDoorEnv` with the same action (the 6-D body
wrench of Eq. 7), the same sensor-only observation and the same scenario API
(``reset(options={"scenario": {...}})``); they change the start state, the
reward, success and the horizon:

* :class:`HexDoorLocateHandleEnv` starts where the expert's alignment (phase 2)
  ends and succeeds in the handle-turning pose of the paper's point G;
* :class:`HexDoorLocateDoorEnv` starts at the task start; the plane through the tool
  positions at the last three (``n_touches``) touches is the door estimate (Eq. 9), and
  the episode succeeds when its normal is within 2 deg of the door's.

:func:`register_phase_envs` registers the two ids with Gymnasium (idempotent).
Ground truth (the handle pose, the door plane, contacts) is used for rewards,
success and scoring only, never in the observation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.utils import EzPickle
from numpy.typing import NDArray

from hexdoor_env import constants as C
from hexdoor_env.door_env import (
    HexDoorEnv,
)
from hexdoor_env.handle_pose import (
    HandleFrame,
    HandleIds,
    TurningPoseTolerance,
    handle_axis_y,
    handle_frame,
    handle_turning_pose,
    handle_turning_tip,
)
from hexdoor_env.scenario import Scenario, ScenarioDistribution, paper_distribution, pinned_from_reset_options
from hexdoor_env.touches import (
    TouchDetector,
    angle_between_normals_deg,
    fit_plane_normal,
    observed_tool_tip,
)

__all__ = [
    "LOCATE_DOOR_ID",
    "LOCATE_DOOR_STEPS",
    "LOCATE_HANDLE_ID",
    "LOCATE_HANDLE_STEPS",
    "HandleFrame",
    "HandleIds",
    "HexDoorLocateDoorEnv",
    "HexDoorLocateHandleEnv",
    "TouchDetector",
    "TurningPoseTolerance",
    "fit_plane_normal",
    "handle_axis_y",
    "handle_frame",
    "handle_turning_pose",
    "handle_turning_tip",
    "observed_tool_tip",
    "register_phase_envs",
]

FloatArray = NDArray[np.float64]

LOCATE_HANDLE_ID = "HexDoorLocateHandle-v0"
LOCATE_DOOR_ID = "HexDoorLocateDoor-v0"
#: Horizons (20 ms steps).  LocateHandle: 240 s, room for the expert's search of the far side after the
#: near one (measurements: docs/learning.md#the-envs).
LOCATE_HANDLE_STEPS = 12000
#: LocateDoor: 80 s, room for the expert's three slow touches (measurements: docs/learning.md#the-envs).
LOCATE_DOOR_STEPS = 4000


# Geoms of the wall around the opening (named in hexdoor_env/scene.py, world_static()); the
# wall's robot-side face is the door plane x = 0, so a touch on it is as good as one on the leaf.
_WALL_GEOMS = ("wall_left", "wall_right", "wall_header")
_HANDLE_GEOMS = (C.HANDLE_LEVER_GEOM, C.HANDLE_NECK_GEOM, C.HANDLE_ROSE_GEOM)

#: Distances ``HexDoorLocateHandleEnv``'s ``reward_goal`` can shape with.
GOAL_METRICS = ("pose", "lateral", "below")


def _contacts_between(data: mujoco.MjData, mask_a: NDArray[np.bool_], mask_b: NDArray[np.bool_]) -> bool:
    """Whether an active contact joins a geom in ``mask_a`` and one in ``mask_b`` (per-geom masks)."""
    n = data.ncon
    if n == 0:
        return False
    pairs = data.contact.geom[:n]
    g1, g2 = pairs[:, 0], pairs[:, 1]
    return bool(np.any((mask_a[g1] & mask_b[g2]) | (mask_b[g1] & mask_a[g2])))


class _PhaseEnv(HexDoorEnv):
    """Shared plumbing: positions consistent with ``qpos`` once per step, cached element ids."""

    _synced_step: int = -1  # env step at which mj_kinematics last ran
    _ids_model: mujoco.MjModel | None = None
    _ids: dict[str, Any]

    def _sync_kinematics(self) -> None:
        # After mj_step, xpos/site_xpos describe the state before the last integration; the
        # success predicate and the rewards use positions from qpos (Gymnasium v5 convention).
        # mj_kinematics only rewrites derived positions: the next mj_step recomputes them anyway.
        if self._synced_step != self._steps:
            physics = self._physics()
            mujoco.mj_kinematics(physics.model, physics.data)
            self._synced_step = self._steps

    def _element_ids(self) -> dict[str, Any]:
        model = self._physics().model
        if self._ids_model is not model:

            def mask(names: tuple[str, ...]) -> NDArray[np.bool_]:
                out = np.zeros(model.ngeom, dtype=bool)
                out[[model.geom(n).id for n in names]] = True
                return out

            # A pull door's frame carries a solid door stop (hexdoor_env/scene.py): part of the door.
            stop = (
                (C.DOOR_STOP_GEOM,)
                if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, C.DOOR_STOP_GEOM) >= 0
                else ()
            )
            self._ids = {
                "handle": HandleIds.of(model),
                "tool_geoms": mask(C.TOOL_GEOMS),
                "handle_geoms": mask(_HANDLE_GEOMS),
                "door_geoms": mask((C.DOOR_LEAF_GEOM, *_WALL_GEOMS, *stop)),
            }
            self._ids_model = model
        return self._ids

    def _tool_touches(self, which: str) -> bool:
        """Ground truth: the tool is in contact with ``"handle_geoms"`` or ``"door_geoms"``."""
        ids = self._element_ids()
        return _contacts_between(self._physics().data, ids["tool_geoms"], ids[which])


# ---------------------------------------------------------------------------
# HexDoorLocateHandle-v0
# ---------------------------------------------------------------------------
class HexDoorLocateHandleEnv(_PhaseEnv):
    r"""Phase 3 of the door task: find the lever handle by touch and take the turning pose.

    ## Description
    The robot of ``HexDoor-v0`` stands aligned with the door (the state the expert's
    alignment, Eq. 15, leaves it in), the tool in front of the door at the handle's
    height band, the handle somewhere to its left or right.  It must find the lever by
    force sensing and bring the tool into the handle-turning pose of the paper's point G:
    the vertical rod in the gap between the door and the lever, the horizontal rod resting
    on the lever (:func:`handle_turning_pose`, computed from ground truth for scoring only).

    ## Action Space
    As ``HexDoor-v0``: ``Box(-1, 1, (6,), float32)``, the virtual body wrench of Eq. (7) in
    the RCS (Fx right, Fy up, Fz back, Mx, My, Mz), scaled by 100 N and 20 N m.
    With ``stop_action=True``, ``Box(-1, 1, (7,), float32)``: a 7th component above 0.5 is
    the safe stop (``termination == "blocked"``), as in ``HexDoor-v0``.

    ## Observation Space
    As ``HexDoor-v0`` (49 floats, ``observation_structure``): the F/T wrench through the
    sensor model and proprioception; no door, handle or contact state.  The odometry frame
    is the robot's frame at this episode's start (already aligned with the door).

    ## Rewards
    The reward is the sum of the ``info["reward_*"]`` terms (costs negative), using ground
    truth:
    - ``reward_goal``: ``w_goal`` x decrease of the distance (m) from the tool tip to the
      nominal turning pose (:func:`handle_turning_tip`) this step (potential-based shaping).
      With ``goal_metric="lateral"`` the distance is measured along the door only (the
      horizontal direction in the door plane), so that the term rewards sweeping toward the
      handle and nothing else: the full distance also rewards moving forward and down, out of
      the door-lever gap the search sweeps in. With ``goal_metric="below"`` it is the distance
      in the plane of the lever plus the depth of the tip below the pose (height above it is
      free): the search height over the lever costs nothing, a drop beside the lever costs
      the depth it went below, and a sweep toward the handle pays as with the other metrics;
    - ``reward_contact``: ``w_contact`` for each step the tool touches the handle (lever,
      neck or rose), the right part to find;
    - ``reward_force``: ``-w_force`` x (peak tool force this step above ``force_soft``) / ``force_limit``;
    - ``reward_success``: ``success_bonus`` on success.

    ## Starting State
    An equivalent of the expert's alignment end, built from the scenario API: a scenario is
    drawn from ``scenario_distribution`` (default: the paper's setting), then
    ``door_yaw_deg`` is drawn from ``start_yaw_deg`` (default 0: aligned, Eq. 15 makes the
    body normal to the door), ``door_distance`` (tool tip to door plane) from
    ``tool_clearance`` (default 0.10-0.13 m: the expert aligns to ``align_tool_clearance``
    = 0.10 m, which is also the scenario's smallest allowed ``door_distance``; 4-8 cm would
    put the vertical rod inside the lever's depth band, 39-81 mm), the body at the ``home``
    height (the rod spans 0.96-1.06 m, across the 0.99-1.03 m handle band), and
    ``lateral_offset`` so that the handle axis (at ``+-(door_width/2 - 0.065)`` m from the door
    centre on ``handle_side``) is ``handle_distance`` (default 0.2-1.5 m: from 0.13 m, the
    lever's length, down the rod would start in front of the lever) from the tool,
    uniformly on the part of that range that keeps ``lateral_offset`` inside the scenario's
    [-1.5, 1.5] m.  With ``approach=("lever",)`` (default) the robot stands on the door-centre
    side of the handle, where the lever points at it, as at the expert's alignment end (the
    paper's setting: the robot in front of the door, the handle near its free edge); the
    handle is then on the robot's right for a right-hand handle and on its left for a
    left-hand one, 50/50 in the paper's distribution.  ``"neck"`` puts the robot beyond
    the handle (in front of the free edge or the wall), where the tool meets the neck
    before the lever; ``("lever", "neck")`` draws either with probability 1/2.  Fields pinned
    through ``reset(options={"scenario": ...})``
    override all of these.  ``info["handle_offset"]`` is the handle's signed lateral offset
    (m, + = to the robot's left).

    ## Episode End
    Success (``termination == "success"``, ``info["is_success"]``): the turning pose holds
    for ``success_hold_steps`` consecutive steps.  ``force_limit``, ``fall``, ``sim_unstable``
    and ``blocked`` end the episode as in ``HexDoor-v0``.  Truncation: ``max_episode_steps``
    = 12000 (240 s: the expert, searching right first, needs ~210 s for a handle 1.5 m to its
    left; see ``LOCATE_HANDLE_STEPS``).

    ## Hand-over
    ``expert_start_phase`` (``"locate_handle"``) names where in the door task this phase
    starts, and :meth:`handover` gives the state the earlier phases would leave behind (the
    door plane in the odometry frame, from ground truth), for a policy that carries such state
    on.  The env has no settings for any particular policy: how the paper's expert resumes
    here, and the parameters it needs for the farther handles, are in
    ``policies/expert_warm_start.py``.

    ## Arguments
    | argument | default | meaning |
    |---|---|---|
    | handle_distance | (0.2, 1.5) | m, range of the handle's lateral distance from the tool |
    | approach | ("lever",) | side(s) of the handle the robot starts on: "lever" and/or "neck" |
    | tool_clearance | (0.10, 0.13) | m, range of the tool tip's start distance to the door plane |
    | start_yaw_deg | (0.0, 0.0) | deg, range of the start yaw relative to the door normal |
    | success_hold_steps | 5 | steps the turning pose must hold |
    | w_goal, w_contact, w_force, success_bonus | 10, 0.01, 1, 100 | reward weights |
    | goal_metric | "pose" | distance of ``reward_goal``: "pose", "lateral" or "below" (above) |
    | stop_action | False | a 7th action component, the safe stop (as ``HexDoor-v0``) |
    | others | as ``HexDoor-v0`` | scenario_distribution, frame_skip, mass_damper, gait, force_limit, ... |

    ## Version History
    - v0: first release.
    """

    #: The phase of the door task this env starts in: after the door's measurement and the
    #: alignment (the expert's state machine resumes there: ``policies/expert_warm_start.py``).
    expert_start_phase = "locate_handle"

    def __init__(
        self,
        *,
        handle_distance: tuple[float, float] = (0.2, 1.5),
        approach: tuple[str, ...] = ("lever",),
        tool_clearance: tuple[float, float] = (0.10, 0.13),
        start_yaw_deg: tuple[float, float] = (0.0, 0.0),
        success_hold_steps: int = 5,
        w_goal: float = 10.0,
        w_contact: float = 0.01,
        goal_metric: str = "pose",
        scenario_distribution: ScenarioDistribution | None = None,
        frame_skip: int = 20,
        **kwargs: Any,
    ) -> None:
        if goal_metric not in GOAL_METRICS:
            raise ValueError(f"goal_metric={goal_metric!r} must be one of {GOAL_METRICS}")
        self.goal_metric = goal_metric
        base = scenario_distribution or paper_distribution()
        super().__init__(
            scenario_distribution=base,
            frame_skip=frame_skip,
            **kwargs,
        )
        EzPickle.__init__(
            self,
            handle_distance=handle_distance,
            approach=approach,
            tool_clearance=tool_clearance,
            start_yaw_deg=start_yaw_deg,
            success_hold_steps=success_hold_steps,
            w_goal=w_goal,
            w_contact=w_contact,
            goal_metric=goal_metric,
            scenario_distribution=scenario_distribution,
            frame_skip=frame_skip,
            **kwargs,
        )
        lo, hi = (float(v) for v in handle_distance)
        if not 0.0 <= lo <= hi:
            raise ValueError(f"handle_distance={handle_distance!r} must be (low, high) with 0 <= low <= high")
        self.handle_distance = (lo, hi)
        self.approach = tuple(approach)
        if not self.approach or not set(self.approach) <= {"lever", "neck"}:
            raise ValueError(f"approach={approach!r} must name 'lever' and/or 'neck'")
        # The phase's start rules on top of the base distribution (validated there).
        self.distribution = base.with_rules(
            uniform={
                "door_yaw_deg": (float(start_yaw_deg[0]), float(start_yaw_deg[1])),
                "door_distance": (float(tool_clearance[0]), float(tool_clearance[1])),
            }
        )
        if success_hold_steps < 1:
            raise ValueError(f"success_hold_steps={success_hold_steps!r} must be >= 1")
        self.success_hold_steps = int(success_hold_steps)
        self.weights.update(goal=float(w_goal), contact=float(w_contact))
        self._synced_step = -1
        self._pose_steps = 0
        self._handle_offset = 0.0
        self._state: tuple[HandleFrame, FloatArray, FloatArray] | None = None
        self._state_step = -1

    # -- start state -----------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """Start aligned in front of the door with the handle to one side; see the class docstring."""
        gym.Env.reset(self, seed=seed)  # seeds np_random; the base reset below does not reseed
        pinned = pinned_from_reset_options(options)
        scenario = self.distribution.sample(self.np_random, pinned)
        side, u = self.np_random.random(2)  # always drawn: common random numbers
        if "lateral_offset" not in pinned:
            scenario = scenario.replace(lateral_offset=self._lateral_offset(scenario, float(side), float(u)))
        self._synced_step = -1
        self._state = None
        self._pose_steps = 0
        obs, info = super().reset(options={"scenario": scenario.to_dict()})
        self._handle_offset = handle_axis_y(self.scenario) - self.scenario.lateral_offset
        info["handle_offset"] = self._handle_offset
        info["turning_pose"] = False
        return obs, info

    def _lateral_offset(self, scenario: Scenario, side: float, u: float) -> float:
        """Robot centre ``y`` with the handle ``handle_distance`` away, approached from ``approach``."""
        y_handle = handle_axis_y(scenario)
        lim_lo, lim_hi = Scenario.ranges(self.geometry)["lateral_offset"]
        lo, hi = self.handle_distance
        # delta = y_robot - y_handle, |delta| in [lo, hi], y_robot in [lim_lo, lim_hi].  The lever
        # points from the handle axis towards the door centre: the lever side has sign(-y_handle).
        room = {1.0: lim_hi - y_handle, -1.0: y_handle - lim_lo}
        lever_sign = -1.0 if y_handle > 0.0 else 1.0
        signs = [lever_sign if a == "lever" else -lever_sign for a in self.approach]
        sides = [(sign, lo, min(hi, room[sign])) for sign in signs if min(hi, room[sign]) >= lo]
        if not sides:
            raise ValueError(f"no lateral_offset in [{lim_lo}, {lim_hi}] puts the handle {lo}-{hi} m away")
        sign, a, b = sides[min(int(side * len(sides)), len(sides) - 1)]
        y = y_handle + sign * (a + (b - a) * u)
        return float(np.clip(y, lim_lo, lim_hi))

    def handover(self) -> dict[str, FloatArray]:
        """The state this phase starts from, as the earlier phases (measure, align) would leave it.

        ``door_normal_start`` (unit normal of the door plane, pointing at the robot) and
        ``door_point_start`` (a point of the robot-side door plane), in this episode's odometry
        frame (the robot's start frame), as :meth:`ground_truth` gives them: a perfect
        measurement of the door.  For a policy that carries such state on from the earlier
        phases (``policies/expert_warm_start.py`` resumes the expert with it); never part of
        the observation.
        """
        truth = self.ground_truth()
        return {
            "door_normal_start": truth["door_normal_start"],
            "door_point_start": truth["door_point_start"],
        }

    # -- task ----------------------------------------------------------------------
    def _handle_state(self) -> tuple[HandleFrame, FloatArray, FloatArray]:
        """Handle frame, tool tip and tool axis (world), computed once per step."""
        if self._state_step != self._steps or self._state is None:
            self._sync_kinematics()
            physics = self._physics()
            data = physics.data
            tip = data.site_xpos[physics.tool_tip_site_id].copy()
            tool_up = data.xmat[physics.tool_id].reshape(3, 3)[:, 2].copy()
            self._state = (handle_frame(physics.model, data, self._element_ids()["handle"]), tip, tool_up)
            self._state_step = self._steps
        return self._state

    def turning_pose(self) -> bool:
        """Ground truth: the tool is in the handle-turning pose now (:func:`handle_turning_pose`)."""
        frame, tip, tool_up = self._handle_state()
        return handle_turning_pose(tip, tool_up, frame, geometry=self.geometry)

    def _is_success(self) -> bool:
        self._pose_steps = self._pose_steps + 1 if self.turning_pose() else 0
        return self._pose_steps >= self.success_hold_steps

    def _goal_distance(self) -> float:
        frame, tip, _ = self._handle_state()
        offset = tip - handle_turning_tip(frame, self.geometry)
        if self.goal_metric == "lateral":
            # Along the door: the horizontal normal of the neck (z x out, written out).
            out_x, out_y = float(frame.out[0]), float(frame.out[1])
            return abs(out_x * float(offset[1]) - out_y * float(offset[0])) / math.hypot(out_x, out_y)
        if self.goal_metric == "below":
            # Summed, not in quadrature: a drop costs its depth below the pose however far away
            # the handle is along the door.
            up = float(offset @ frame.up)
            return float(np.linalg.norm(offset - up * frame.up)) + max(0.0, -up)
        return float(np.linalg.norm(offset))

    @staticmethod
    def _reward_names() -> tuple[str, ...]:
        return ("reward_goal", "reward_contact", "reward_force", "reward_success")

    def _reward_terms(self, step_peak: float, *, success: bool) -> dict[str, float]:
        w = self.weights
        dist = self._goal_distance()
        touching = self._tool_touches("handle_geoms")
        terms = {
            "reward_goal": w["goal"] * (self._prev_goal_distance - dist),
            "reward_contact": w["contact"] if touching else 0.0,
            "reward_force": -w["force"] * max(0.0, step_peak - self.force_soft) / self.force_limit,
            "reward_success": w["success"] if success else 0.0,
        }
        self._prev_goal_distance = dist
        return terms

    def step(self, action: NDArray[Any]) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        """As ``HexDoor-v0``; ``info`` adds ``handle_offset`` and ``turning_pose`` (ground truth)."""
        obs, reward, terminated, truncated, info = super().step(action)
        info["handle_offset"] = self._handle_offset
        info["turning_pose"] = self._pose_steps > 0
        return obs, reward, terminated, truncated, info


# ---------------------------------------------------------------------------
# HexDoorLocateDoor-v0
# ---------------------------------------------------------------------------
class HexDoorLocateDoorEnv(_PhaseEnv):
    r"""Phase 1 of the door task: estimate the door plane from touches (Eqs 8-9).

    ## Description
    The robot of ``HexDoor-v0`` starts at the task start (door yaw -45..45 deg) and must
    measure the door plane by touching it, as the paper's A, B, C.  The episode's output is
    the plane through the tool positions at the last ``n_touches`` (default 3) touch events,
    updated at every touch from the ``n_touches``-th on; the episode succeeds when that
    plane's normal is within ``success_angle_deg`` (2 deg) of the door's.  Every touch the
    robot feels counts, also an accidental bump, so a bump is repaired by touching again.

    The estimate uses the observation only, so the real robot could compute it: a touch is a
    force pulse (:class:`TouchDetector`: the expert's rule, ``|F| > touch_force`` with the
    feet settled, else for two steps or above 2.5 times that), recorded at the tool tip
    computed from the observed body pose (``body_position + R Q_R``).  Eq. (9) takes the
    body positions; with the body's orientation fixed between touches, as in the paper, the
    two give the same normal, and the tool tip stays correct when the policy also turns.
    With three touches the plane is Eq. (9)'s cross product, with more the least-squares
    plane (:func:`fit_plane_normal`).

    ## Action Space
    As ``HexDoor-v0``: ``Box(-1, 1, (6,), float32)``, the virtual body wrench of Eq. (7).
    With ``stop_action=True``, ``Box(-1, 1, (7,), float32)``: a 7th component above 0.5 is
    the safe stop (``termination == "blocked"``), as in ``HexDoor-v0``.

    ## Observation Space
    As ``HexDoor-v0`` (49 floats, ``observation_structure``).  The touch count is not
    observed: a policy that needs it must count pulses itself (memory, frame stacking).

    ## Rewards
    The reward is the sum of the ``info["reward_*"]`` terms (costs negative), using ground
    truth:
    - ``reward_approach``: ``w_approach`` x decrease of the gap (m, >= 0) between the
      vertical rod and the door plane this step (potential-based shaping);
    - ``reward_touch``: ``w_touch`` for a touch event whose tool is on the door leaf or the
      wall around it (the plane to measure), 0 for one on the handle;
    - ``reward_estimate``: at each touch that updates the estimate, ``-w_estimate`` x
      min(angle error, 90 deg) / 90 deg (collinear touches count as 90 deg);
    - ``reward_force``: ``-w_force`` x (peak tool force this step above ``force_soft``) / ``force_limit``;
    - ``reward_success``: ``success_bonus`` on success.

    ## Starting State
    As ``HexDoor-v0``: a scenario from ``scenario_distribution`` (default: the paper's
    setting), the robot in the ``home`` stance at the scenario's distance, offset and yaw.

    ## Episode End
    Success (``termination == "success"``, ``is_success``): a touch makes the estimate's
    normal error at most ``success_angle_deg``.  A worse estimate does not end the episode
    unless ``end_on_estimate`` (then the ``n_touches``-th touch ends it, ``"estimate_off"``
    when it is off or the touches are collinear: one try, no ground-truth stop).
    ``force_limit``, ``fall``, ``sim_unstable`` and ``blocked`` as in ``HexDoor-v0``.
    Truncation: ``max_episode_steps`` = 4000 (80 s; the expert's three touches take 40-65
    s).  ``info`` holds ``touch_count``, ``touch_on_door`` (this step's event hit the door
    or wall), ``door_normal_estimate`` (odometry GCS; zeros while there is none) and
    ``door_normal_error_deg`` (inf while there is none; not NaN, so equal runs compare equal).

    ## Arguments
    | argument | default | meaning |
    |---|---|---|
    | n_touches | 3 | latest touch events that define the plane (3: Eq. 9; more: least squares) |
    | end_on_estimate | False | end the episode at the first estimate, right or wrong |
    | success_angle_deg | 2.0 | deg, largest normal error that counts as success |
    | touch_force, touch_release | 6.0, 3.0 | N, pulse threshold and release level (20, 10 x the noise) |
    | touch_confirm_steps, touch_settle_steps | 2, 4 | steps, see :class:`TouchDetector` |
    | w_approach, w_touch, w_estimate, w_force, success_bonus | 10, 1, 10, 1, 100 | reward weights |
    | stop_action | False | a 7th action component, the safe stop (as ``HexDoor-v0``) |
    | others | as ``HexDoor-v0`` | scenario_distribution, frame_skip, mass_damper, gait, force_limit, ... |

    The default ``touch_force`` (6 N; the expert's own pulse threshold is 3.5 N) suits the paper's
    0.3 N sensor noise; raise it for noisier sensors (``ft_noise_std`` of a few N).

    ## Version History
    - v0: first release.
    """

    expert_start_phase = "locate_door"

    def __init__(
        self,
        *,
        n_touches: int = 3,
        end_on_estimate: bool = False,
        success_angle_deg: float = 2.0,
        touch_force: float = 6.0,
        touch_release: float = 3.0,
        touch_confirm_steps: int = 2,
        touch_settle_steps: int = 4,
        w_approach: float = 10.0,
        w_touch: float = 1.0,
        w_estimate: float = 10.0,
        scenario_distribution: ScenarioDistribution | None = None,
        frame_skip: int = 20,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            scenario_distribution=scenario_distribution,
            frame_skip=frame_skip,
            **kwargs,
        )
        EzPickle.__init__(
            self,
            n_touches=n_touches,
            end_on_estimate=end_on_estimate,
            success_angle_deg=success_angle_deg,
            touch_force=touch_force,
            touch_release=touch_release,
            touch_confirm_steps=touch_confirm_steps,
            touch_settle_steps=touch_settle_steps,
            w_approach=w_approach,
            w_touch=w_touch,
            w_estimate=w_estimate,
            scenario_distribution=scenario_distribution,
            frame_skip=frame_skip,
            **kwargs,
        )
        if n_touches < 3:
            raise ValueError(f"n_touches={n_touches!r} must be >= 3 (a plane needs three points)")
        if not 0.0 < success_angle_deg < 90.0:
            raise ValueError(f"success_angle_deg={success_angle_deg!r} must be in (0, 90)")
        self.n_touches = int(n_touches)
        self.end_on_estimate = bool(end_on_estimate)
        self.success_angle_deg = float(success_angle_deg)
        self.detector = TouchDetector(touch_force, touch_release, touch_confirm_steps, touch_settle_steps)
        self.weights.update(approach=float(w_approach), touch=float(w_touch), estimate=float(w_estimate))
        self._synced_step = -1
        self.touch_points: list[FloatArray] = []
        self._estimate: FloatArray | None = None
        self._estimate_error = math.inf
        self._prev_gap = 0.0

    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """As ``HexDoor-v0``; see the class docstring."""
        self._synced_step = -1
        self.detector.reset()
        self.touch_points = []
        self._estimate = None
        self._estimate_error = math.inf
        obs, info = super().reset(seed=seed, options=options)
        self._prev_gap = self._door_gap()
        self.detector.update(obs)
        info.update(self._touch_info(event_on_door=False))
        return obs, info

    def _door_gap(self) -> float:
        """Ground truth: vertical rod surface to the (closed) door plane x = 0 (m, >= 0)."""
        self._sync_kinematics()
        physics = self._physics()
        tip_x = float(physics.data.site_xpos[physics.tool_tip_site_id][0])
        return max(0.0, -tip_x - self.geometry.tool_rod_radius)

    def _is_success(self) -> bool:
        return False  # success is decided on the last touch, in step()

    @staticmethod
    def _reward_names() -> tuple[str, ...]:
        return ("reward_approach", "reward_touch", "reward_estimate", "reward_force", "reward_success")

    def _reward_terms(self, step_peak: float, *, success: bool) -> dict[str, float]:
        w = self.weights
        gap = self._door_gap()
        terms = {
            "reward_approach": w["approach"] * (self._prev_gap - gap),
            "reward_touch": 0.0,
            "reward_estimate": 0.0,
            "reward_force": -w["force"] * max(0.0, step_peak - self.force_soft) / self.force_limit,
            "reward_success": 0.0,
        }
        self._prev_gap = gap
        return terms

    def step(self, action: NDArray[Any]) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        """As ``HexDoor-v0``, plus touch events and, at the last one, the plane estimate."""
        obs, _, terminated, truncated, info = super().step(action)
        event = self.detector.update(obs)
        on_door = False
        if event and not terminated:
            self.touch_points.append(observed_tool_tip(obs, self.geometry))
            on_door = self._tool_touches("door_geoms")
            if on_door:
                info["reward_touch"] = self.weights["touch"]
            if len(self.touch_points) >= self.n_touches:
                success = self._update_estimate()
                err = self._estimate_error if math.isfinite(self._estimate_error) else 90.0
                info["reward_estimate"] = -self.weights["estimate"] * min(err, 90.0) / 90.0
                if success or self.end_on_estimate:
                    terminated = True
                    info["reward_success"] = self.weights["success"] if success else 0.0
                    self._terminated_reason = "success" if success else "estimate_off"
                    info.update(
                        termination=self._terminated_reason, is_success=success, correct_outcome=success
                    )
        info.update(self._touch_info(event_on_door=on_door))
        reward = float(sum(info[name] for name in self._reward_names()))
        return obs, reward, terminated, truncated, info

    def _update_estimate(self) -> bool:
        points = np.array(self.touch_points[-self.n_touches :])
        self._estimate = fit_plane_normal(points)
        if self._estimate is None:
            self._estimate_error = math.inf
            return False
        truth = self.ground_truth()["door_normal_start"]
        self._estimate_error = angle_between_normals_deg(self._estimate, truth)
        return self._estimate_error <= self.success_angle_deg

    def _touch_info(self, *, event_on_door: bool) -> dict[str, Any]:
        estimate = self._estimate if self._estimate is not None else np.zeros(3)
        return {
            "touch_count": len(self.touch_points),
            "touch_on_door": bool(event_on_door),
            "door_normal_estimate": estimate.copy(),
            "door_normal_error_deg": float(self._estimate_error),
        }


# ---------------------------------------------------------------------------
# Registration
# ---------------------------------------------------------------------------
def register_phase_envs() -> None:
    """Register ``HexDoorLocateHandle-v0`` and ``HexDoorLocateDoor-v0`` with Gymnasium (idempotent)."""
    for env_id, cls, steps in (
        (LOCATE_HANDLE_ID, "HexDoorLocateHandleEnv", LOCATE_HANDLE_STEPS),
        (LOCATE_DOOR_ID, "HexDoorLocateDoorEnv", LOCATE_DOOR_STEPS),
    ):
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"hexdoor_env.phase_envs:{cls}", max_episode_steps=steps)
