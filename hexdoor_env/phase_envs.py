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
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.utils import EzPickle
from numpy.typing import NDArray

from hexdoor_env import constants as C
from hexdoor_env.door_env import (
    OBSERVATION_SLICES,
    HexDoorEnv,
    observed_rotation,
)
from hexdoor_env.geometry import DEFAULT_GEOMETRY, RobotGeometry
from hexdoor_env.scenario import Scenario, ScenarioDistribution, paper_distribution, pinned_from_reset_options
from hexdoor_env.scene import (
    HANDLE_LEVER_LENGTH,
    HANDLE_LEVER_RADIUS,
    HANDLE_NECK_LENGTH,
    HANDLE_NECK_RADIUS,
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
_Z_WORLD = np.array([0.0, 0.0, 1.0])

#: Distances ``HexDoorLocateHandleEnv``'s ``reward_goal`` can shape with.
GOAL_METRICS = ("pose", "lateral", "below")


# ---------------------------------------------------------------------------
# Handle-turning pose (the paper's point G): pure geometry on ground-truth positions
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class HandleSizes:
    """The lever handle's sizes the success predicate needs (m), the scene's constants by default.

    Attributes:
        neck_length: door face to the lever's axis.
        neck_radius: the neck's radius.
        lever_length: handle axis to the lever's end.
        lever_radius: the lever's radius.
    """

    neck_length: float = HANDLE_NECK_LENGTH
    neck_radius: float = HANDLE_NECK_RADIUS
    lever_length: float = HANDLE_LEVER_LENGTH
    lever_radius: float = HANDLE_LEVER_RADIUS

    @classmethod
    def of(cls, model: mujoco.MjModel) -> HandleSizes:
        """The sizes of the handle compiled into ``model`` (``Scenario.handle_lever_length`` ...).

        ``neck_length`` from the ``handle_axis`` site, ``neck_radius`` and ``lever_radius`` from
        the capsules' radii, ``lever_length`` from the lever capsule's length (the handle axis to
        the centre of its rounded end).
        """
        lever = model.geom(C.HANDLE_LEVER_GEOM).id
        return cls(
            neck_length=abs(float(model.site_pos[model.site(C.HANDLE_AXIS_SITE).id, 1])),
            neck_radius=float(model.geom_size[model.geom(C.HANDLE_NECK_GEOM).id, 0]),
            lever_length=2.0 * float(model.geom_size[lever, 1]),
            lever_radius=float(model.geom_size[lever, 0]),
        )


@dataclass(frozen=True)
class HandleFrame:
    """The lever handle in the MuJoCo world (ground truth), as the success predicate needs it.

    Attributes:
        face_point: the handle's root on the door face (m).
        axis_point: the handle axis at the lever's mid-plane (the ``handle_axis`` site, m).
        out: unit vector from the door face towards the robot, along the neck.
        lever: unit vector along the lever, from the axis to its free end.
        up: unit vector normal to the lever in the door plane, upwards (tilts as the handle turns).
        sizes: the handle's sizes; :func:`handle_frame` gives the model's (:meth:`HandleSizes.of`).
    """

    face_point: FloatArray
    axis_point: FloatArray
    out: FloatArray
    lever: FloatArray
    up: FloatArray
    sizes: HandleSizes = HandleSizes()


@dataclass(frozen=True)
class HandleIds:
    """Ids of the handle's elements in one compiled model (looked up once by name), and its sizes."""

    body: int
    axis_site: int
    lever_geom: int
    sizes: HandleSizes = HandleSizes()

    @classmethod
    def of(cls, model: mujoco.MjModel) -> HandleIds:
        """Look the ids and the sizes up in ``model``."""
        return cls(
            body=model.body(C.HANDLE_BODY).id,
            axis_site=model.site(C.HANDLE_AXIS_SITE).id,
            lever_geom=model.geom(C.HANDLE_LEVER_GEOM).id,
            sizes=HandleSizes.of(model),
        )


def handle_frame(model: mujoco.MjModel, data: mujoco.MjData, ids: HandleIds | None = None) -> HandleFrame:
    """The :class:`HandleFrame` of the current (kinematics-updated) state."""
    ids = ids or HandleIds.of(model)
    face = data.xpos[ids.body].copy()
    axis = data.site_xpos[ids.axis_site].copy()
    lever_centre = data.geom_xpos[ids.lever_geom]
    out = axis - face
    out /= np.linalg.norm(out)
    lever = lever_centre - axis
    lever /= np.linalg.norm(lever)
    # out x lever, written out: np.cross costs more than the rest of this function.
    up = np.array(
        [
            out[1] * lever[2] - out[2] * lever[1],
            out[2] * lever[0] - out[0] * lever[2],
            out[0] * lever[1] - out[1] * lever[0],
        ]
    )
    up /= np.linalg.norm(up)
    if up @ _Z_WORLD < 0.0:
        up = -up
    return HandleFrame(
        face_point=face,
        axis_point=axis,
        out=out,
        lever=lever,
        up=up,
        sizes=ids.sizes,
    )


@dataclass(frozen=True)
class TurningPoseTolerance:
    """Tolerances of :func:`handle_turning_pose` (m, deg)."""

    depth: float = 0.003  # m, vertical rod beyond the gap's nominal limits
    height_below: float = 0.005  # m, horizontal rod pressed into / below the lever top
    height_above: float = 0.003  # m, horizontal rod hovering above the lever top
    lateral: float = 0.003  # m, rod against the neck
    tilt_deg: float = 20.0  # deg, tool's vertical axis away from the lever's normal


def handle_turning_pose(
    tip: FloatArray,
    tool_up: FloatArray,
    frame: HandleFrame,
    *,
    geometry: RobotGeometry = DEFAULT_GEOMETRY,
    tolerance: TurningPoseTolerance | None = None,
) -> bool:
    """Whether the tool sits in the handle-turning pose (point G of the paper).

    All three must hold (the lever of :mod:`hexdoor_env.scene`: neck 60 mm long, lever
    130 mm long, radii 12 and 11 mm; the tool rods' radius ``geometry.tool_rod_radius``):

    1. the vertical rod is in the gap between the door and the lever: its axis, where it
       crosses the lever's height, is ``r`` to ``neck - r_lever - r`` in front of the door
       face (10-39 mm);
    2. the horizontal rod lies on the lever: the rod's axis at the vertical rod crosses the
       lever between the neck (``r_neck + r`` from the handle axis) and ``r`` short of the
       lever's end, ``r_lever + r`` above the lever's axis (21 mm) within the tolerance;
    3. the tool is upright relative to the lever (``tilt_deg``).

    Args:
        tip: tool tip (bottom of the vertical rod) in the world (m).
        tool_up: the tool's vertical axis in the world (unit vector, pointing up the rod).
        frame: the handle, from :func:`handle_frame`.
        geometry: the robot (tool rod radius and drop).
        tolerance: the tolerances (default :class:`TurningPoseTolerance`).

    Returns:
        True in the turning pose.
    """
    tol = tolerance or TurningPoseTolerance()
    r = geometry.tool_rod_radius
    tip = np.asarray(tip, dtype=np.float64)
    tool_up = np.asarray(tool_up, dtype=np.float64)
    rod_top = tip + geometry.tool_drop * tool_up  # horizontal rod's axis above the vertical rod
    rel = rod_top - frame.axis_point
    along = float(rel @ frame.lever)
    height = float(rel @ frame.up)
    size = frame.sizes
    rest = size.lever_radius + r
    at_lever_height = rod_top - rest * tool_up
    depth = float((at_lever_height - frame.face_point) @ frame.out)
    upright = float(tool_up @ frame.up) >= math.cos(math.radians(tol.tilt_deg))
    in_gap = r - tol.depth <= depth <= size.neck_length - size.lever_radius - r + tol.depth
    on_lever = size.neck_radius + r - tol.lateral <= along <= size.lever_length - r
    resting = rest - tol.height_below <= height <= rest + tol.height_above
    return bool(upright and in_gap and on_lever and resting)


#: Where :func:`handle_turning_tip` puts the goal: the rod this far along the lever from the
#: handle axis (the expert ends at ~70 mm: neck contact + 50 mm back-off).
GOAL_ALONG_LEVER = 0.07  # m


def handle_turning_tip(frame: HandleFrame, geometry: RobotGeometry = DEFAULT_GEOMETRY) -> FloatArray:
    """The tool-tip position of the nominal turning pose (world, m): the shaping reward's goal.

    The vertical rod in the middle of the door-lever gap, the horizontal rod resting on the
    lever ``GOAL_ALONG_LEVER`` from the handle axis, the tool upright.
    """
    r = geometry.tool_rod_radius
    size = frame.sizes
    depth = 0.5 * (r + size.neck_length - size.lever_radius - r)
    rod_top = (
        frame.face_point
        + depth * frame.out
        + GOAL_ALONG_LEVER * frame.lever
        + (size.lever_radius + r) * frame.up
    )
    return rod_top - geometry.tool_drop * frame.up


def handle_axis_y(scenario: Scenario) -> float:
    """World ``y`` of the handle axis of a closed door (m): ``+-(door_width / 2 - handle_backset)``.

    ``handle_side`` is as the robot facing the door sees it: right = world ``-y``.
    """
    sign = -1.0 if scenario.handle_side == "right" else 1.0
    return sign * (scenario.door_width / 2.0 - scenario.handle_backset)


# ---------------------------------------------------------------------------
# Touches and the door plane (observation only)
# ---------------------------------------------------------------------------
class TouchDetector:
    """Force-pulse touch events from the observation stream (what the robot itself can compute).

    The expert's pulse rule (``policies/expert.py``, ``_guarded``) applied to the observed
    contact force ``|F|`` (the first three components of ``ft_wrench``), all the time rather
    than only during guarded moves, and therefore also gated on the gait:

    * all six feet down for at least ``settle_steps`` steps: one step above ``force`` is a
      touch (a latched door gives ~1 mm and then stops hard: react at the first step);
    * feet down for fewer steps (a landing jolts the tool): ``|F|`` above ``force`` for
      ``confirm_steps`` consecutive steps, or one step above ``strong_factor * force``;
    * a tripod in the air: the swing shakes the tool sideways and up and down (``|F|`` up
      to 28 N measured in free air, 99 % below 12 N, against 2.5 N with all feet down; the
      backward component ``F_z`` only 3 steps in 3652 above 6 N), so the backward component
      of a forward touch, ``F_z``, must exceed ``force`` for ``confirm_steps`` steps (the
      expert's rule), or ``|F|`` exceed ``swing_force``.

    The event ends when ``|F|`` stays below ``release`` for ``confirm_steps`` steps with the
    feet down; only then, and not within ``refractory_steps`` of its start (a tool that just
    tapped a surface bounces and taps again: the same touch), can a new one start.

    Args:
        force: N, the pulse threshold.
        release: N, the level that ends an event (hysteresis).
        confirm_steps: steps the force must stay above (below) the threshold when not settled.
        settle_steps: steps with all feet down after which a single step above ``force`` counts.
        strong_factor: a single step above this multiple of ``force``, feet down, is a touch.
        swing_force: N, a pulse that counts while a tripod is in the air.
        refractory_steps: steps after a touch's start in which no new touch starts (as the
            env's own touch cooldown, 15 steps = 0.3 s).
    """

    def __init__(
        self,
        force: float = 6.0,
        release: float = 3.0,
        confirm_steps: int = 2,
        settle_steps: int = 4,
        strong_factor: float = 2.5,
        swing_force: float = 40.0,
        refractory_steps: int = 15,
    ) -> None:
        if not 0.0 < release < force:
            raise ValueError(f"need 0 < release ({release!r}) < force ({force!r}) (N)")
        if confirm_steps < 1 or settle_steps < 1 or strong_factor < 1.0:
            raise ValueError("need confirm_steps >= 1, settle_steps >= 1 and strong_factor >= 1")
        self.force, self.release = float(force), float(release)
        self.confirm_steps, self.settle_steps = int(confirm_steps), int(settle_steps)
        self.strong = float(strong_factor) * self.force
        self.swing_force = float(swing_force)
        self.refractory_steps = int(refractory_steps)
        self.reset()

    def reset(self) -> None:
        """Forget the past (a new episode)."""
        self.active = False
        self._above = 0
        self._below = 0
        self._feet_down = 0
        self._since_touch = 10**9

    def update(self, obs: FloatArray) -> bool:
        """Feed one observation; True when a new touch event is confirmed at this step."""
        feet_down = bool(obs[OBSERVATION_SLICES["gait_phase"]][0] > 0.5)
        self._feet_down = self._feet_down + 1 if feet_down else 0
        wrench = obs[OBSERVATION_SLICES["ft_wrench"]]
        force = float(np.linalg.norm(wrench[:3]))
        self._since_touch += 1
        if self.active:
            if feet_down:  # a swinging tripod's shake says nothing about the contact
                self._below = self._below + 1 if force < self.release else 0
                if self._below >= self.confirm_steps:
                    self.active, self._above = False, 0
            return False
        # While a tripod swings, only the backward push of a forward touch counts as a pulse.
        pulse = force > self.force if feet_down else float(wrench[2]) > self.force
        self._above = self._above + 1 if pulse else 0
        if not feet_down:
            touched = self._above >= self.confirm_steps or force > self.swing_force
        elif self._feet_down >= self.settle_steps:
            touched = self._above >= 1
        else:
            touched = self._above >= self.confirm_steps or force > self.strong
        touched = touched and self._since_touch >= self.refractory_steps
        if touched:
            self.active, self._below, self._since_touch = True, 0, 0
        return touched


def observed_tool_tip(obs: FloatArray, geometry: RobotGeometry = DEFAULT_GEOMETRY) -> FloatArray:
    """Tool tip Q in the odometry GCS from the observation's body pose (the robot knows its tool)."""
    rot = observed_rotation(obs)
    position = obs[OBSERVATION_SLICES["body_position"]]
    return np.asarray(position + rot @ geometry.tool_tip_rcs, dtype=np.float64)


def fit_plane_normal(points: FloatArray, min_spread: float = 0.01) -> FloatArray | None:
    """Unit normal of the plane through touch points (GCS), pointing at the robot (``+Z``).

    Three points give Eq. (9)'s cross product; more give the least-squares plane (the
    smallest principal axis of the centred points, which is the same plane for three).

    Args:
        points: shape (k, 3), k >= 3.
        min_spread: m; if the points lie within this of a line (second principal
            spread), the plane is undetermined.

    Returns:
        The normal, or None when fewer than three points or the points are (nearly) collinear.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] < 3 or pts.shape[1] != 3:
        return None
    centred = pts - pts.mean(axis=0)
    _, spread, vt = np.linalg.svd(centred, full_matrices=False)
    if spread[1] / math.sqrt(pts.shape[0]) < min_spread:
        return None
    normal = np.asarray(vt[2], dtype=np.float64)
    if normal[2] < 0.0:  # the normal pointing at the robot (RCS Z is back)
        normal = -normal
    return normal / np.linalg.norm(normal)


def _angle_deg(a: FloatArray, b: FloatArray) -> float:
    """Angle between two unsigned plane normals (deg)."""
    cos = abs(float(a @ b)) / (float(np.linalg.norm(a)) * float(np.linalg.norm(b)))
    return math.degrees(math.acos(min(1.0, cos)))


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
        self._estimate_error = _angle_deg(self._estimate, truth)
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
