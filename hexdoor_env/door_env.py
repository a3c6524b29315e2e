"""``HexDoor-v0``: a six-parallel-legged robot finds and opens a door by force sensing alone."""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle
from mujoco import mj_step as _mj_step
from numpy.typing import NDArray

from hexdoor_env import constants as C
from hexdoor_env import frames, kinematics
from hexdoor_env.body_control import MassDamperParams
from hexdoor_env.controller import BodyController, StepPlan
from hexdoor_env.ft_sensor import FTSensorModel, SensorReadout, contact_wrench_floats
from hexdoor_env.gait import GaitParams
from hexdoor_env.geometry import DEFAULT_GEOMETRY, RobotGeometry
from hexdoor_env.physics import HexdoorPhysics
from hexdoor_env.memory import release_freed_memory
from hexdoor_env.scenario import (
    ROBOT_PUSH_FORCE,
    Scenario,
    ScenarioDistribution,
    paper_distribution,
    pinned_from_reset_options,
)
from hexdoor_env.scene import WALL_THICKNESS, build_scene

FloatArray = NDArray[np.float64]

#: Layout of the flat observation: name -> (start, stop).  See the class docstring.
OBSERVATION_STRUCTURE: dict[str, int] = {
    "ft_wrench": 6,
    "body_position": 3,
    "body_orientation": 6,
    "body_velocity": 6,
    "chain_lengths": 18,
    "foot_offsets": 6,
    "gait_phase": 4,
}
OBSERVATION_SIZE = sum(OBSERVATION_STRUCTURE.values())


def _observation_slices() -> dict[str, slice]:
    slices: dict[str, slice] = {}
    start = 0
    for name, size in OBSERVATION_STRUCTURE.items():
        slices[name] = slice(start, start + size)
        start += size
    return slices


#: Where each part of :data:`OBSERVATION_STRUCTURE` sits in the flat observation.
OBSERVATION_SLICES: dict[str, slice] = _observation_slices()


def observed_rotation(obs: FloatArray) -> FloatArray:
    """The body orientation ``^G_R R`` an observation carries (its first two columns, and their cross).

    The third column is ``x cross y`` written out (np.cross costs more than the rest), the same
    products and differences ``np.cross`` computes, so the result is bit-identical to it.
    """
    x0, x1, x2, y0, y1, y2 = obs[OBSERVATION_SLICES["body_orientation"]].tolist()
    z0, z1, z2 = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
    return np.array([[x0, y0, z0], [x1, y1, z1], [x2, y2, z2]])


_GRAVITY_WORLD_Z = -9.81  # m/s^2, the world's gravity is (0, 0, -9.81)
_Force = tuple[float, float, float]  # a force 3-vector as Python floats
_SETTLE_TICKS = 300  # 0.3 s of standing before the episode starts
_FALL_TILT = math.radians(30.0)  # rad, a body tilted further has fallen
#: N, tool force above which no tripod lifts or lands (``gait_contact_force``): the robot's push,
#: ``ROBOT_PUSH_FORCE``, so the legs still step while the tool holds open the stiffest leaf the robot
#: can open, and a door that needs more stalls the walk (docs/expert_parameters.md#env-constants).
DEFAULT_GAIT_CONTACT_FORCE = ROBOT_PUSH_FORCE
#: N, the default ``leaf_force_limit``: a pull door's leaf pressing on one of the robot's geoms that
#: the F/T sensor does not carry (deck, cabinet, skirt, a leg's struts or U joints) with more than
#: this ends the episode as ``force_limit``.  The tool's limit (the paper's 250 N task stop) applied to
#: the rest of the robot.  Measurements: ``docs/pull_doors.md``.
DEFAULT_LEAF_FORCE_LIMIT = 250.0
# The legs do not lift for this many steps after a touch reflex: a tool that just tapped a
# surface is likely to tap again, and unloading a tripod shifts the body by a millimetre.
_GAIT_TOUCH_COOLDOWN_STEPS = 15

TERMINATIONS = ("success", "force_limit", "fall", "sim_unstable", "blocked")


def _has_display() -> bool:
    """Whether an interactive viewer can open: on Linux, an X or Wayland display is set."""
    if not sys.platform.startswith("linux"):
        return True  # macOS and Windows open their own windows (macOS needs mjpython)
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class HexDoorEnv(gym.Env[FloatArray, NDArray[np.float32]], EzPickle):
    r"""A six-parallel-legged robot finds a door, opens it and walks through, sensing only force.

    ## Description
    The robot of Chen, Gao & Pan (2017) stands in front of a wall with a hinged push
    door (closer, spring-return lever handle, spring-bolt latch).  Its only
    exteroceptive sensor is a 6-axis force/torque sensor behind a rigid inverted-L
    tool.  Each leg is a closed-chain 3-DOF parallel mechanism (one UP and two UPS
    chains) simulated as such in MuJoCo; the 18 prismatic servos follow chain
    lengths computed by the paper's inverse kinematics (Eqs 2-3) from a body
    trajectory produced by the paper's mass-damper model (Eq. 7).  The legs
    follow the body in the 3-3 gait automatically (``hexdoor_env/gait.py``).

    ## Action Space
    ``Box(-1, 1, (6,), float32)``: the virtual driving wrench ``F_k`` of Eq. (7) in the
    robot's RCS axes (X right, Y up, Z back; forward is ``-Z``), scaled by
    ``mass_damper.force_scale`` (100 N) and ``moment_scale`` (20 N m).

    | index | name | unit at 1.0 | steady speed at 1.0 |
    |---|---|---|---|
    | 0 | Fx (right) | 100 N | 0.10 m/s |
    | 1 | Fy (up) | 100 N | 0.10 m/s |
    | 2 | Fz (back) | 100 N | 0.10 m/s |
    | 3 | Mx (pitch) | 20 N m | 15 deg/s |
    | 4 | My (yaw, + turns left) | 20 N m | 15 deg/s |
    | 5 | Mz (roll) | 20 N m | 15 deg/s |

    With ``stop_action=True`` the space is ``Box(-1, 1, (7,), float32)``: the six above,
    then the safe stop.  A 7th component above 0.5 acts as :meth:`declare_blocked` called
    just before this step: the step simulates nothing and ends the episode with
    ``termination == "blocked"`` (the same info and reward).  So a policy in a plain
    Gymnasium or Stable-Baselines3 loop (``evaluate_policy``) can stop at a locked door.

    | index | name | meaning |
    |---|---|---|
    | 6 | stop (``stop_action=True`` only) | > 0.5: declare the door blocked (safe stop) |

    A finite action outside [-1, 1] is clipped; a NaN, infinite or wrongly shaped
    action raises ``ValueError``.  One step spans ``frame_skip`` control periods of
    1 ms (default 20 ms); the action is held over them.  If the commanded body
    would take a standing leg out of its workspace, the body stops at the edge
    (``info["workspace_limited"]``) while the legs step.

    ## Observation Space
    Flat ``float64`` vector of what the real robot has (no door, handle or contact
    state); layout in ``observation_structure``:

    | slice | name | unit | meaning |
    |---|---|---|---|
    | 0:6 | ft_wrench | N, N m | environment's wrench on the tool (RCS, about the sensor), see below |
    | 6:9 | body_position | m | body origin in the odometry frame (GCS = RCS at the start), Eq. (5) |
    | 9:15 | body_orientation | - | first two columns of the estimated ``^G_R R`` |
    | 15:21 | body_velocity | m/s, rad/s | commanded body velocity of Eq. (7), GCS |
    | 21:39 | chain_lengths | m | measured l_ij, leg-major (L1 c1, L1 c2, L1 c3, L2 c1, ...) |
    | 39:45 | foot_offsets | m | horizontal offset of each planted foot from its nominal spot |
    | 45:49 | gait_phase | - | one-hot [all standing, 1-3-5 up, 2-4-6 up], swing progress 0..1 |

    ``ft_wrench`` is gravity-compensated with the robot's own pose estimate and
    passes through the sensor model (noise, bias, saturation at the Mini58's range).
    ``body_position`` and ``body_orientation`` come from Eq. (5) applied to the
    measured chain lengths and the footholds the gait commanded.

    ## Rewards
    The reward is the sum of the ``info["reward_*"]`` terms (costs negative):
    - ``reward_door``: ``w_door`` x increase of the door angle (rad) this step;
    - ``reward_progress``: ``w_progress`` x advance of the body centre towards a point
      1 m past the door, m, this step;
    - ``reward_force``: ``-w_force`` x (peak tool force this step above ``force_soft``) / ``force_limit``;
      the peak itself is ``info["step_peak_tool_force"]`` (N, ground truth at the control ticks),
      the episode's so far ``info["peak_tool_force"]``;
    - ``reward_success``: ``success_bonus`` on success, and the same for a declared
      safe stop on a door that cannot open (locked, or its handle jammed: the correct
      outcome there).

    ## Starting State
    ``reset(seed=s)`` samples a :class:`~hexdoor_env.scenario.Scenario` from the
    env's distribution (default: the paper's 2025 x 1130 mm door with closer and
    latch, yaw -45..45 deg, handle height 0.99-1.03 m, handle on either side);
    ``reset(options={"scenario": {...}})`` pins any subset of its fields.  The
    robot stands in the ``home`` stance at the scenario's distance, offset and yaw
    from the door; the door is shut and latched.  ``info["scenario"]`` holds the
    scenario as a plain dict.

    ## Episode End
    Success: the body centre and all six feet are past the far face of the wall
    (x > 0.16 m in the world) with no safety stop; ``info["is_success"]``.
    Terminations, with ``info["termination"]``:
    ``success``; ``force_limit`` (tool force above ``force_limit`` = 250 N at any
    control tick: the paper's "task stops"; or, at a pull door, the door pressing on the robot's
    body or legs with more than ``leaf_force_limit`` = 250 N at a control tick, see below);
    ``fall`` (body below 0.30 m or tilted
    over 30 deg); ``sim_unstable`` (a MuJoCo warning, a non-finite state or a loop
    gap over 5 mm); ``blocked`` (the policy declared the door blocked with
    :meth:`declare_blocked`, or under ``stop_action`` with the action's stop component).
    A pull door's leaf swings toward the robot and can press on its legs and body, forces the
    F/T sensor does not carry: ``info["leaf_body_force"]`` is this step's largest contact normal
    force (N) between the door (leaf, handle, bolts) and one robot geom other than the tool and
    the feet (deck, cabinet, skirt, a leg's struts or U joints; :meth:`HexdoorPhysics.leaf_body_force`),
    over the control ticks, and ``info["peak_leaf_body_force"]`` the episode's.  Both are exactly 0
    at a push door, which is not watched (its leaf meets only the deck, cabinet, tool and feet,
    when the robot pushes it).  ``info["force_limit_by"]`` says which limit ended a
    ``force_limit`` episode: ``"tool"`` (the F/T sensor's) or ``"leaf"`` (the leaf on the body
    or a leg); ``""`` before that.
    ``info["correct_outcome"]`` is true for success (a door gone through was within reach) and for
    ``blocked`` on a door this robot cannot open: locked, with a jammed handle, or with a closer
    that needs more push than the robot has (``Scenario.openable_by``).
    Truncation comes from
    ``max_episode_steps`` in ``register()`` (15000 steps = 300 s; the expert's times are in
    ``docs/results.md``).

    ## Arguments
    | argument | default | meaning |
    |---|---|---|
    | scenario_distribution | paper setting | where ``reset`` draws scenarios from |
    | frame_skip | 20 | control periods (1 ms) per step |
    | mass_damper | MassDamperParams() | M, C and the action scales of Eq. (7) |
    | gait | GaitParams() | thresholds and timing of the 3-3 gait |
    | force_limit | 250.0 | N, tool force that stops the task |
    | leaf_force_limit | 250.0 | N, a pull door's force on the body or a leg that stops the task |
    | force_soft | 100.0 | N, tool force above which the force cost starts |
    | w_door, w_progress, w_force, success_bonus | 10, 10, 1, 100 | reward weights |
    | render_mode | None | "rgb_array" or "human" (MuJoCo's passive viewer; needs a display) |
    | width, height, camera, shadows | 640, 480, "front", True | rendering |
    | touch_force_rise | 25.0 | N, tool-force rise within a step that stops the body (None: off) |
    | gait_contact_force | 100.0 | N, tool force above which no tripod lifts or lands (``ROBOT_PUSH_FORCE``) |
    | geometry | DEFAULT_GEOMETRY | robot dimensions |
    | stop_action | False | a 7th action component, the safe stop (see Action Space) |

    ## MuJoCo objects
    ``env.unwrapped.model`` (``mujoco.MjModel``), ``env.unwrapped.data`` (``mujoco.MjData``) and
    ``env.unwrapped.dt`` (s per step) as in Gymnasium's MuJoCo envs, read-only.  A reset that
    draws a door of other dimensions compiles another model, so ``model`` and ``data`` may be
    new objects after each ``reset``: read them again rather than keeping them.

    ## Version History
    - v0: first release.
    - v0, addition: ``model``, ``data`` and ``dt`` properties.
    - v0, addition: ``stop_action`` (default off, so the 6-D action and every episode are unchanged).
    - v0, addition: pull doors (``Scenario.opening``), ``info["leaf_body_force"]``,
      ``info["peak_leaf_body_force"]`` and ``leaf_force_limit`` (0 and unwatched at a push door,
      so every push-door episode is unchanged).
    - v0, addition: ``info["force_limit_by"]`` (episodes unchanged).
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 50}  # noqa: RUF012

    def __init__(
        self,
        *,
        scenario_distribution: ScenarioDistribution | None = None,
        frame_skip: int = 20,
        mass_damper: MassDamperParams | None = None,
        gait: GaitParams | None = None,
        force_limit: float = 250.0,
        force_soft: float = 100.0,
        leaf_force_limit: float = DEFAULT_LEAF_FORCE_LIMIT,
        touch_force_rise: float | None = 25.0,
        gait_contact_force: float = DEFAULT_GAIT_CONTACT_FORCE,
        w_door: float = 10.0,
        w_progress: float = 10.0,
        w_force: float = 1.0,
        success_bonus: float = 100.0,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        camera: str = C.FRONT_CAMERA,
        shadows: bool = True,
        geometry: RobotGeometry = DEFAULT_GEOMETRY,
        stop_action: bool = False,
    ) -> None:
        EzPickle.__init__(
            self,
            scenario_distribution=scenario_distribution,
            frame_skip=frame_skip,
            mass_damper=mass_damper,
            gait=gait,
            force_limit=force_limit,
            force_soft=force_soft,
            leaf_force_limit=leaf_force_limit,
            touch_force_rise=touch_force_rise,
            gait_contact_force=gait_contact_force,
            w_door=w_door,
            w_progress=w_progress,
            w_force=w_force,
            success_bonus=success_bonus,
            render_mode=render_mode,
            width=width,
            height=height,
            camera=camera,
            shadows=shadows,
            geometry=geometry,
            stop_action=stop_action,
        )
        if not isinstance(frame_skip, int) or not 1 <= frame_skip <= 1000:
            raise ValueError(f"frame_skip={frame_skip!r} must be an integer in [1, 1000]")
        if not 0.0 < force_soft < force_limit:
            raise ValueError(f"need 0 < force_soft ({force_soft!r}) < force_limit ({force_limit!r})")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode={render_mode!r} must be None or one of {self.metadata['render_modes']}"
            )
        if render_mode == "human" and not _has_display():
            raise RuntimeError(
                "render_mode='human' opens MuJoCo's viewer, which needs a display, and this machine has "
                "none (DISPLAY and WAYLAND_DISPLAY are unset); use render_mode='rgb_array' (frames, "
                "gymnasium's RecordVideo, hexdoor eval --video) on a headless machine"
            )
        self.distribution = scenario_distribution or paper_distribution()
        self.frame_skip = frame_skip
        self.force_limit = float(force_limit)
        self.force_soft = float(force_soft)
        if not 0.0 < leaf_force_limit:
            raise ValueError(f"leaf_force_limit={leaf_force_limit!r} must be > 0 (N)")
        self.leaf_force_limit = float(leaf_force_limit)
        if touch_force_rise is not None and not 0.0 < touch_force_rise < force_limit:
            raise ValueError(f"touch_force_rise={touch_force_rise!r} must be None or in (0, force_limit)")
        self.touch_force_rise = touch_force_rise
        if not 0.0 < gait_contact_force:
            raise ValueError(f"gait_contact_force={gait_contact_force!r} must be > 0 (N)")
        self.gait_contact_force = float(gait_contact_force)
        self.weights = {"door": w_door, "progress": w_progress, "force": w_force, "success": success_bonus}
        self.render_mode = render_mode
        self.width, self.height, self.camera = width, height, camera
        self.shadows = bool(shadows)
        self.geometry = geometry
        self.controller = BodyController(geometry=geometry, mass_damper=mass_damper, gait=gait)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / (frame_skip * self.controller.dt))}
        self.stop_action = bool(stop_action)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(7 if self.stop_action else 6,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(OBSERVATION_SIZE,), dtype=np.float64)
        self.observation_structure = dict(OBSERVATION_STRUCTURE)
        self._models: dict[tuple[tuple[str, object], ...], mujoco.MjModel] = {}
        self._renderer: mujoco.Renderer | None = None
        self._renderer_model: mujoco.MjModel | None = None
        self._viewer: Any = None
        self.physics: HexdoorPhysics | None = None
        self.scenario = Scenario()
        self._sensor_model = FTSensorModel()
        self._readout = SensorReadout(self._sensor_model)
        self._sensor_rng = np.random.default_rng(0)
        self._last_wrench = np.zeros(6)
        self._saturated = False
        self._estimator = kinematics.StanceEstimator(geometry)  # Eq. 5, warm-started tick to tick
        self._scenario_cache: tuple[Scenario | None, dict[str, Any]] = (None, {})
        self._watch_leaf = False  # a pull door: its leaf's force on the body and legs is watched
        self._step_leaf_force = 0.0
        self._peak_leaf_force = 0.0
        self._force_limit_by = ""  # "tool" or "leaf": which limit ended the episode

    # ------------------------------------------------------------------
    # Gymnasium API
    # ------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """Start an episode in a sampled (or pinned) scenario; see the class docstring."""
        super().reset(seed=seed)
        pinned = pinned_from_reset_options(options)
        self.scenario = self.distribution.sample(self.np_random, pinned)
        self._sensor_model = self.scenario.sensor_model()
        self._sensor_rng = np.random.default_rng(self.np_random.integers(2**63))
        self._load_scene(self.scenario)
        self.controller.reset()
        self._declared_blocked = False
        self._steps = 0
        self._last_touch_step = -(10**9)
        self._peak_force = 0.0
        self._watch_leaf = self.scenario.opening == "pull"
        self._step_leaf_force = 0.0
        self._peak_leaf_force = 0.0
        self._force_limit_by = ""
        self._terminated_reason: str | None = None
        physics = self._physics()
        self._prev_door_angle = physics.door_angle()
        self._prev_goal_distance = self._goal_distance()
        self._stance_legs: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
        self._warnings_at_start = self._warning_count()
        self._estimator.reset()
        obs = self._get_obs(step_peak_force=0.0)
        info = self._get_info(reward_terms=dict.fromkeys(self._reward_names(), 0.0), limited=False)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: NDArray[Any]) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        """Advance ``frame_skip`` control periods under the virtual wrench ``action``."""
        physics = self._physics()
        act = self._check_action(action)
        if self.stop_action:
            if act[6] > 0.5:  # the action's safe stop: as declare_blocked() before this step
                self._declared_blocked = True
            act = act[:6]
        if self._declared_blocked:
            return self._finish_blocked()
        fx, fy, fz = self._last_wrench[:3].tolist()
        loaded = math.sqrt(fx * fx + fy * fy + fz * fz) > self.gait_contact_force
        in_contact = loaded or self._steps - self._last_touch_step <= _GAIT_TOUCH_COOLDOWN_STEPS
        plan = self.controller.plan(act, self.frame_skip, in_contact=in_contact, loaded=loaded)
        reason, raw_peak, touched = self._run_ticks(physics, plan)
        step_peak = self._true_tool_force(raw_peak)
        self._steps += 1
        self._stance_legs = self.controller.gait.stance_legs()
        self._peak_force = max(self._peak_force, step_peak)
        self._peak_leaf_force = max(self._peak_leaf_force, self._step_leaf_force)
        loop_gap = physics.loop_gap()
        reason = reason or self._check_failure(loop_gap)
        unstable = reason == "sim_unstable"
        if unstable:
            self._make_state_finite()
            loop_gap = physics.loop_gap()
        if reason is None and self._is_success():
            reason = "success"
        self._terminated_reason = reason
        terms = self._reward_terms(step_peak, success=reason == "success")
        obs = self._get_obs(step_peak_force=step_peak)
        info = self._get_info(
            reward_terms=terms,
            limited=plan.workspace_limited,
            touched=touched,
            loop_gap=loop_gap,
            step_peak=step_peak,
        )
        if self.render_mode == "human":
            self.render()
        return obs, float(sum(terms.values())), reason is not None, False, info

    def _run_ticks(self, physics: HexdoorPhysics, plan: StepPlan) -> tuple[str | None, _Force, bool]:
        """Send the plan's set-points tick by tick and watch the tool force.

        Returns the termination reason (``"force_limit"`` or None), the raw force reading of
        largest norm and whether the touch reflex fired.  At a pull door it also keeps the largest
        :meth:`HexdoorPhysics.leaf_body_force` of the ticks in ``_step_leaf_force`` and ends the
        step with ``"force_limit"`` at a tick where it exceeds ``leaf_force_limit``.  This loop
        runs at 1 kHz next to ``mj_step``: it works on Python floats and hoists every look-up
        out of the loop.
        """
        model, data, views = physics.model, physics.data, physics.views
        mj_step = _mj_step  # a local name: the loop below runs at 1 kHz
        # Per tick, CPython's memoryview copy and item reads cost half of numpy's indexing
        # machinery, which every mj_step evicts from the caches.  (A non-contiguous actuator
        # set keeps numpy: the loop's `ctrl[actuators] = rows[a:b]` suits both.)
        actuators = physics.actuators
        direct = isinstance(actuators, slice)
        ctrl: Any = views.ctrl.data if direct else views.ctrl  # .data: the array's memoryview
        sensors = views.sensordata.data
        f0 = physics.ft_force_adr
        # Cheap per-tick screen: |F_env| <= |raw| + tool weight, so only readings near the
        # limit pay for the exact gravity-compensated norm.
        screen = self.force_limit - physics.tool_mass * 9.81
        rise_limit = self.touch_force_rise if self.touch_force_rise is not None else math.inf
        ticks = len(plan.lengths)
        width = plan.lengths[0].size  # set-points per tick, in actuator order
        rows: Any = _flat_setpoints(plan, direct)
        raw_peak: _Force = (0.0, 0.0, 0.0)
        raw_peak_norm = -1.0
        fx0, fy0, fz0 = sensors[f0], sensors[f0 + 1], sensors[f0 + 2]
        touched = False
        watch_leaf = self._watch_leaf  # a pull door (never a push door: its numbers stay as they were)
        leaf_limit = self.leaf_force_limit
        self._step_leaf_force = leaf_peak = 0.0
        for k in range(ticks):
            ctrl[actuators] = rows[k * width : (k + 1) * width]
            mj_step(model, data)
            fx, fy, fz = sensors[f0], sensors[f0 + 1], sensors[f0 + 2]
            norm = math.sqrt(fx * fx + fy * fy + fz * fz)
            if norm > raw_peak_norm:
                raw_peak_norm = norm
                raw_peak = (fx, fy, fz)
            if norm > screen and self._true_tool_force() > self.force_limit:
                self._force_limit_by = "tool"
                return "force_limit", raw_peak, touched
            if watch_leaf:
                leaf = physics.leaf_body_force()
                if leaf > leaf_peak:
                    self._step_leaf_force = leaf_peak = leaf
                if leaf > leaf_limit:
                    self._force_limit_by = "leaf"
                    return "force_limit", raw_peak, touched
            dx, dy, dz = fx - fx0, fy - fy0, fz - fz0
            if not touched and math.sqrt(dx * dx + dy * dy + dz * dz) > rise_limit:
                # Touch reflex: the onboard controller ends the motion segment on a force pulse.
                touched = True
                self._last_touch_step = self._steps
                self.controller.stop_body(plan, k)
                rows = _flat_setpoints(plan, direct)  # re-planned from tick k + 1 on
        return None, raw_peak, touched

    def declare_blocked(self) -> None:
        """The policy's deliberate safe stop ("the door is blocked"); ends the episode at the next step."""
        self._declared_blocked = True

    def render(self) -> NDArray[np.uint8] | None:
        """An RGB frame (``rgb_array``) or an update of the interactive viewer (``human``)."""
        physics = self._physics()
        if self.render_mode == "rgb_array":
            if self._renderer is None or self._renderer_model is not physics.model:
                self._close_renderer()
                self._renderer = mujoco.Renderer(physics.model, self.height, self.width)
                self._renderer_model = physics.model
            self._renderer.update_scene(physics.data, camera=self.camera)
            # Software GL renders ~3x faster without shadows (about 9 against 33 fps at 480x480, measured).
            self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
            return self._renderer.render()
        if self.render_mode == "human":
            from mujoco import viewer  # needs a display: imported only when asked for

            if self._viewer is None:
                self._viewer = viewer.launch_passive(physics.model, physics.data)
            self._viewer.sync()
        return None

    def close(self) -> None:
        """Release the renderer and viewer."""
        self._close_renderer()
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    @property
    def model(self) -> mujoco.MjModel:
        """The current scene's ``MjModel`` (a new object when a reset compiles another door)."""
        return self._physics().model

    @property
    def data(self) -> mujoco.MjData:
        """The current scene's ``MjData`` (a new object when a reset compiles another door)."""
        return self._physics().data

    @property
    def dt(self) -> float:
        """Simulated seconds per ``step`` (``frame_skip`` control periods)."""
        return float(self.frame_skip * self.controller.dt)

    # ------------------------------------------------------------------
    # Internals
    # ------------------------------------------------------------------
    def _physics(self) -> HexdoorPhysics:
        if self.physics is None:
            raise RuntimeError("call reset() before step() or render()")
        return self.physics

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def _load_scene(self, scenario: Scenario) -> None:
        door = scenario.door_parameters()
        key = tuple(sorted(door.items()))
        model = self._models.get(key)
        dropped = model is None and len(self._models) > 16
        if dropped:
            self._models.clear()
        if model is None:
            model = build_scene(geometry=self.geometry, **door)
            self._models[key] = model
        if self.physics is None or self.physics.model is not model:
            self.physics = HexdoorPhysics(model)
        if dropped:  # the dropped models and the MjData just replaced are freed now
            release_freed_memory()
        physics = self.physics
        data = physics.data
        mujoco.mj_resetDataKeyframe(model, data, model.key(C.HOME_KEY).id)
        x, y, yaw = scenario.start_pose(self.geometry)
        q = physics.root_qpos
        data.qpos[q : q + 3] = [x, y, self.geometry.home_body_height]
        data.qpos[q + 3 : q + 7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        mujoco.mj_forward(model, data)
        # Let the robot take its weight (servo sag, foot contacts) so the episode starts at rest.
        for _ in range(_SETTLE_TICKS):
            mujoco.mj_step(model, data)
        data.time = 0.0
        mujoco.mj_forward(model, data)
        self._start_pose_world = physics.body_pose()

    def _check_action(self, action: NDArray[Any]) -> FloatArray:
        arr = np.asarray(action, dtype=np.float64)
        size = 7 if self.stop_action else 6
        if arr.shape != (size,):
            hint = ""
            if arr.shape == (7,):
                hint = " (a 7th component, the safe stop, needs stop_action=True)"
            elif arr.shape == (6,):
                hint = " (stop_action=True: the 6-D wrench and the safe stop as a 7th component)"
            raise ValueError(f"action must have shape ({size},), got {arr.shape}{hint}")
        values = arr.tolist()
        if not all(map(math.isfinite, values)):
            raise ValueError(f"action must be finite, got {values}")
        return np.array([min(max(v, -1.0), 1.0) for v in values])  # np.clip, in Python floats

    def _true_tool_force(self, raw: _Force | None = None) -> float:
        """Ground-truth magnitude of the environment's force on the tool (N).

        ``raw`` is a raw force-sensor reading (default: the current one); the tool's
        weight is removed with the true sensor orientation.  Python floats: it runs on
        3-vectors, some ticks at 1 kHz.
        """
        physics = self._physics()
        views = physics.views
        if raw is None:
            a = physics.ft_force_adr
            raw = views.sensordata[a : a + 3].tolist()
        fx, fy, fz = raw
        # weight = m R^T g with g = (0, 0, -g) in the world: m (-g) times R's last row.
        r = views.site_xmat[physics.ft_site_id].tolist()
        m, g = physics.tool_mass, _GRAVITY_WORLD_Z
        ex = -fx - m * (r[6] * g)
        ey = -fy - m * (r[7] * g)
        ez = -fz - m * (r[8] * g)
        return math.sqrt(ex * ex + ey * ey + ez * ez)

    def _warning_count(self) -> int:
        return sum(self._physics().views.warning_number.tolist())

    def _check_failure(self, loop_gap: float | None = None) -> str | None:
        """The failure terminations; ``loop_gap`` is :meth:`HexdoorPhysics.loop_gap` if known."""
        physics = self._physics()
        if (
            self._warning_count() > self._warnings_at_start
            or not physics.state_is_finite()
            or (physics.loop_gap() if loop_gap is None else loop_gap) > 5e-3
        ):
            return "sim_unstable"
        if physics.body_height() < 0.30 or physics.body_tilt() > _FALL_TILT:
            return "fall"
        return None

    def _make_state_finite(self) -> None:
        data = self._physics().data
        for arr in (data.qpos, data.qvel, data.sensordata):
            np.nan_to_num(arr, copy=False, nan=0.0, posinf=0.0, neginf=0.0)

    def _is_success(self) -> bool:
        physics = self._physics()
        x_body = physics.views.qpos[physics.root_qpos]
        return bool(x_body > WALL_THICKNESS and np.all(physics.feet_world()[:, 0] > WALL_THICKNESS))

    def _goal_distance(self) -> float:
        physics = self._physics()
        x, y = physics.views.qpos[physics.root_qpos : physics.root_qpos + 2].tolist()
        return math.hypot(x - (WALL_THICKNESS + 1.0), y)

    @staticmethod
    def _reward_names() -> tuple[str, ...]:
        return ("reward_door", "reward_progress", "reward_force", "reward_success")

    def _reward_terms(self, step_peak: float, *, success: bool) -> dict[str, float]:
        physics = self._physics()
        door = physics.door_angle()
        dist = self._goal_distance()
        w = self.weights
        terms = {
            "reward_door": w["door"] * (door - self._prev_door_angle),
            "reward_progress": w["progress"] * (self._prev_goal_distance - dist),
            "reward_force": -w["force"] * max(0.0, step_peak - self.force_soft) / self.force_limit,
            "reward_success": w["success"] if success else 0.0,
        }
        self._prev_door_angle = door
        self._prev_goal_distance = dist
        return terms

    def _finish_blocked(self) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        self._terminated_reason = "blocked"
        self._step_leaf_force = 0.0  # the step simulates nothing
        terms = dict.fromkeys(self._reward_names(), 0.0)
        if not self.scenario.openable_by(self.geometry):
            terms["reward_success"] = self.weights["success"]
        obs = self._get_obs(step_peak_force=0.0)
        info = self._get_info(reward_terms=terms, limited=False)
        return obs, float(sum(terms.values())), True, False, info

    def _estimated_pose(self, lengths: FloatArray | None = None) -> FloatArray:
        """Eq. (5): body pose from the measured chain lengths and the commanded stance feet.

        ``lengths`` are the measured chain lengths if the caller has read them already.
        """
        if lengths is None:
            lengths = self._physics().chain_lengths()
        try:
            # kinematics.body_pose_from_stance, warm-started from the previous step.
            return self._estimator.estimate(lengths, self.controller.gait.feet, self._stance_legs)
        except ValueError:
            # Lengths momentarily inconsistent (e.g. a servo at its force limit): fall back on
            # the commanded pose, which the robot also knows.
            return self.controller.body.pose.copy()

    def _get_obs(self, *, step_peak_force: float) -> FloatArray:
        physics = self._physics()
        lengths = physics.chain_lengths()
        pose = self._estimated_pose(lengths)
        wrench = _contact_wrench(physics, pose)
        if self._readout.model is not self._sensor_model:  # a new episode's sensor
            self._readout = SensorReadout(self._sensor_model)
        reading, self._saturated = self._readout.measure(wrench, self._sensor_rng)
        self._last_wrench = np.array(reading)
        self._estimated = pose
        body, gait = self.controller.body, self.controller.gait
        (r00, r01, _, x), (r10, r11, _, y), (r20, r21, _, z) = pose[:3].tolist()
        # One array from Python floats: cheaper than concatenating eight small arrays.
        obs = np.array(
            [
                *reading,
                *(x, y, z),
                *(r00, r10, r20),  # the first two columns of the rotation
                *(r01, r11, r21),
                *body.velocity.tolist(),
                *lengths.ravel().tolist(),
                *gait.offset_list(body.pose),
                *gait.phase_feature_list(),
            ]
        )
        if np.count_nonzero(np.isfinite(obs)) != OBSERVATION_SIZE:
            obs = np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0)
        return obs

    def _get_info(
        self,
        *,
        reward_terms: dict[str, float],
        limited: bool,
        touched: bool = False,
        loop_gap: float | None = None,
        step_peak: float = 0.0,
    ) -> dict[str, Any]:
        """The info dict; ``loop_gap`` is :meth:`HexdoorPhysics.loop_gap` if known."""
        physics = self._physics()
        views = physics.views
        reason = self._terminated_reason
        success = reason == "success"
        # A door gone through is always right; a safe stop only where the door is out of reach.
        correct = success or (reason == "blocked" and not self.scenario.openable_by(self.geometry))
        q = physics.root_qpos
        info: dict[str, Any] = {
            "is_success": success,
            "termination": reason,
            "correct_outcome": bool(correct),
            "scenario": self._scenario_dict(),
            "sim_time": float(physics.data.time),
            "door_angle": physics.door_angle(),
            "handle_angle": physics.handle_angle(),
            "bolt_retraction": physics.bolt_retraction(),
            "body_position_world": views.qpos[q : q + 3].copy(),
            "tool_tip_world": views.site_xpos[physics.tool_tip_site_id].copy(),
            "feet_world": physics.feet_world(),
            "peak_tool_force": self._peak_force,
            "step_peak_tool_force": step_peak,
            "leaf_body_force": self._step_leaf_force,
            "peak_leaf_body_force": self._peak_leaf_force,
            "force_limit_by": self._force_limit_by,
            "ft_saturated": bool(self._saturated),
            "loop_gap": physics.loop_gap() if loop_gap is None else loop_gap,
            "gait_steps": self.controller.gait.steps_taken,
            "workspace_limited": limited,
            "touch_reflex": touched,
            "declared_blocked": self._declared_blocked,
            "sim_unstable": reason == "sim_unstable",
        }
        info.update(reward_terms)
        return info

    def _scenario_dict(self) -> dict[str, Any]:
        """``self.scenario.to_dict()``, built once per scenario; each call returns a fresh copy."""
        if self._scenario_cache[0] is not self.scenario:
            self._scenario_cache = (self.scenario, self.scenario.to_dict())
        cached = self._scenario_cache[1]
        return {key: list(value) if type(value) is list else value for key, value in cached.items()}

    # -- ground truth for evaluation (never part of the observation) -------------
    def ground_truth(self) -> dict[str, Any]:
        """Door and handle in the robot's start frame (the odometry GCS), for scoring estimates only.

        Returns ``door_normal_start`` (unit normal of the door plane pointing at the robot),
        ``door_yaw_deg`` (Eq. 12's yaw, atan2(x_n, z_n)), ``door_point_start`` (a point of the
        robot-side door plane), ``handle_origin_start`` (the paper's DCS origin: the handle axis
        where it meets the door plane) and ``handle_axis_start`` (the same axis at the lever).
        """
        physics = self._physics()
        start_inv = frames.invert_transform(self._start_pose_world)

        def to_start(p_world: FloatArray) -> FloatArray:
            p = frames.point_world_to_gcs(p_world)
            return start_inv[:3, :3] @ p + start_inv[:3, 3]

        normal_start = start_inv[:3, :3] @ frames.point_world_to_gcs(np.array([-1.0, 0.0, 0.0]))
        axis_world = physics.data.site_xpos[physics.handle_axis_site_id]
        return {
            "door_normal_start": normal_start,
            "door_yaw_deg": float(np.rad2deg(np.arctan2(normal_start[0], normal_start[2]))),
            "door_point_start": to_start(np.array([0.0, 0.0, 1.0])),
            "handle_origin_start": to_start(np.array([0.0, axis_world[1], axis_world[2]])),
            "handle_axis_start": to_start(axis_world),
        }


def _flat_setpoints(plan: StepPlan, as_memoryview: bool) -> FloatArray | memoryview:
    """The plan's chain-length set-points as one flat, C-ordered buffer (ticks x 18)."""
    flat = np.ascontiguousarray(plan.lengths).reshape(-1)
    return flat.data if as_memoryview else flat


def _contact_wrench(physics: HexdoorPhysics, pose: FloatArray) -> list[float]:
    """:func:`hexdoor_env.ft_sensor.contact_wrench_floats` of the current reading, believing ``pose``."""
    s = physics.views.sensordata
    a, b = physics.ft_force_adr, physics.ft_torque_adr
    return contact_wrench_floats(
        s[a : a + 3].tolist(),
        s[b : b + 3].tolist(),
        pose[1, :3].tolist(),
        physics.tool_mass,
        physics.tool_com_rcs.tolist(),
    )
