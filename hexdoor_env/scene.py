"""The MJCF model of the hexapod, its tool and the door, generated from the geometry.

:func:`build_scene` is the only entry point most users need.  The model is
written as MJCF text from :class:`~hexdoor_env.geometry.RobotGeometry` and a
:class:`DoorParameters`, then compiled, so the same numbers feed the physics
and :mod:`hexdoor_env.kinematics`.

World layout (MuJoCo frame, z up): the robot side of the wall is ``x < 0``; the
robot-side face of the closed door leaf and of the wall is the plane ``x = 0``
(the door plane); the door opens away from the robot, towards ``+x`` (a push
door).  ``y = 0`` is the centre of the doorway.

A pull door (``opening="pull"``) is the push door mirrored through the leaf's mid-plane: the
same leaf and handle, the hinge axis at the robot-side face (``x = 0``, axis flipped) so that it
opens towards ``-x``, the latch bolt's holding face and its strike on the robot side, and the
closed leaf resting on ``door_stop`` (the frame's latch-side stop strip on the far side, made
solid; the hinge limit is a backstop ``PULL_HINGE_BACKSTOP`` beyond it).  The door angle is
positive open either way.  Layout and measurements: ``hexdoor_env/assets/README.md``.

Closed chains: each UPS chain is a tree of U joint (two hinges) and slide; its
spherical joint S is a ``connect`` equality between the strut tip and the
anchor site on the UP rod.  Loop-closure stiffness follows the measured
settings in ``hexdoor_env/assets/README.md``.

Collision groups (contype / conaffinity bits): floor 1, feet 2, door and wall 4
(they touch the feet, the deck and the tool, not each other), robot deck and
tool 8, latch bolts and strikes 16.  Leg struts are visual only, except against a pull door's
leaf: it carries bit 32 (``PULL_LEAF_BIT``) in its contype, and the legs, skirt and sensor
housing and the door stop in their conaffinity, since the leaf swings into the robot's space.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from hexdoor_env import constants as C
from hexdoor_env import frames
from hexdoor_env.geometry import DEFAULT_GEOMETRY, NUM_LEGS, RobotGeometry

FloatArray = NDArray[np.float64]

TIMESTEP = 0.001  # s, the paper's 1 ms control period
# Elliptic cones with friction "harder" than the normal (IMPRATIO), MuJoCo's remedy for the slow slip of a
# contact under a steady load (measurements: assets/README.md#known-limitations-and-measured-choices).
FRICTION_CONE = "elliptic"
IMPRATIO = 5.0  # friction-to-normal impedance ratio of every contact
WALL_THICKNESS = 0.16  # m
#: m, the wall's extent either side of the doorway's centre: past every start the scenario accepts
#: (the robot 1.5 m off the centre of a 2 m door, yawed 45 deg, 1 m from it: its tool meets the
#: wall within 2.8 m of the centre), so that a robot facing the wall beside the door touches it.
WALL_HALF_LENGTH = 5.0
LEAF_THICKNESS = 0.04  # m
DOOR_GAP = 0.003  # m, clearance between leaf and jamb (each side, and the top)
FLOOR_GAP = 0.010  # m, clearance under the leaf
HANDLE_BACKSET = 0.065  # m, handle axis to the leaf's free edge
HANDLE_NECK_LENGTH = 0.06  # m, door face to lever axis
HANDLE_NECK_RADIUS = 0.012  # m
HANDLE_LEVER_LENGTH = 0.13  # m
HANDLE_LEVER_RADIUS = 0.011  # m
HANDLE_ROSE_RADIUS = 0.028  # m, the round rose (escutcheon) on the door face
HANDLE_ROSE_THICKNESS = 0.008  # m
HANDLE_RANGE = 0.8  # rad, rest stop to end stop
# rad, what a jammed handle still turns: free play, short of the latch cam's slack
# (LATCH_CAM_SLACK / LATCH_CAM_GAIN = 0.14 rad), so the bolt never moves.
HANDLE_JAM_PLAY = 0.03
BOLT_PROTRUSION = 0.012  # m, bolt tip beyond the leaf edge when extended
BOLT_HALF_THICKNESS = 0.012  # m, also the bevel depth
BOLT_HALF_HEIGHT = 0.015  # m
BOLT_STROKE = 0.02  # m
LATCH_CAM_GAIN = 0.025  # m of bolt retraction per rad of handle turn
LATCH_CAM_SLACK = 0.0035  # m, handle free play before the cam engages the bolt
ROBOT_START_DISTANCE = 0.30  # m, tool tip to door plane in the home keyframe
# MjData's arena (contacts and constraint rows): many times what an expert episode uses, small enough
# that each new door's MjData stays cheap (measurements: assets/README.md, *Module constants*).
ARENA_MEMORY = "4M"
DOOR_CLEARANCE = 0.04  # m, total lateral clearance the robot needs beyond its width and the leaf
#: The ways a leaf can open (``DoorParameters.opening``): away from the robot, or toward it.
OPENINGS: tuple[str, str] = ("push", "pull")
# Pull doors only.  The leaf rests on the door stop (a strip on the latch jamb's far side), not on a joint
# limit: the hinge range reaches this far below closed as a backstop (assets/README.md#pull-door).
PULL_HINGE_BACKSTOP = 0.03  # rad
# Contact bit of the pull leaf's extra collisions: the leaf carries it in contype, the robot's legs,
# skirt and sensor housing (visual in a push door) and the door stop in conaffinity.
PULL_LEAF_BIT = 32


@dataclass(frozen=True)
class DoorParameters:
    """Door, closer, handle and latch (SI units, radians).

    Defaults are the paper's test door (2025 x 1130 mm, with closer) and the
    handle-height statistics it cites (99-103 cm); the closer, handle spring and
    latch values are this model's assumptions, with their reasons in
    ``hexdoor_env/assets/README.md``.
    """

    door_width: float = 1.130  # m, leaf width
    door_height: float = 2.025  # m, leaf height
    handle_height: float = 1.010  # m, handle axis above the floor
    handle_side: str = "right"  # as the robot facing the door sees it; the hinge is opposite
    door_mass: float = 25.0  # kg
    closer_stiffness: float = 12.0  # N m / rad
    closer_preload: float = 0.35  # rad, spring reference beyond closed (holding torque when shut)
    closer_damping: float = 25.0  # N m s / rad
    hinge_friction: float = 0.5  # N m, dry friction of the hinge
    handle_stiffness: float = 2.0  # N m / rad
    handle_preload: float = 0.5  # rad
    latch: bool = True  # spring bolt in a strike, released by the handle
    locked: bool = False  # a deadbolt: the handle turns but the door stays shut
    handle_jammed: bool = False  # the handle turns no more than HANDLE_JAM_PLAY: the latch holds
    floor_friction: float = 1.0  # sliding friction coefficient feet-floor
    # "push": the leaf opens away from the robot (+x); "pull": toward it (-x), hinged at the robot-side
    # face, resting on a door stop on the far side; the robot's legs and body then collide with it.
    opening: str = "push"
    # Door and handle geometry (the defaults are the module constants of the same name).
    door_thickness: float = LEAF_THICKNESS  # m, leaf thickness
    handle_backset: float = HANDLE_BACKSET  # m, handle axis to the leaf's free edge
    handle_lever_length: float = HANDLE_LEVER_LENGTH  # m, handle axis to the lever's end
    handle_neck_radius: float = HANDLE_NECK_RADIUS  # m
    handle_lever_radius: float = HANDLE_LEVER_RADIUS  # m
    handle_rose_radius: float = HANDLE_ROSE_RADIUS  # m

    def validate(self, geometry: RobotGeometry = DEFAULT_GEOMETRY) -> None:
        """Raise ``ValueError`` naming the first parameter outside its allowed range."""
        for name, (lo, hi) in self.ranges(geometry).items():
            value = getattr(self, name)
            if not np.isfinite(value) or not lo <= value <= hi:
                raise ValueError(f"{name}={value!r} outside the allowed range [{lo:.4g}, {hi:.4g}]")
        if self.handle_side not in ("left", "right"):
            raise ValueError(f"handle_side={self.handle_side!r} must be 'left' or 'right'")
        if not isinstance(self.opening, str) or self.opening not in OPENINGS:
            raise ValueError(f"opening={self.opening!r} must be one of {OPENINGS}")

    @staticmethod
    def ranges(geometry: RobotGeometry = DEFAULT_GEOMETRY) -> dict[str, tuple[float, float]]:
        """Allowed range of every numeric parameter for this robot."""
        min_width = geometry.robot_width + LEAF_THICKNESS + DOOR_CLEARANCE
        return {
            "door_width": (round(min_width, 3), 2.0),
            "door_height": (1.3, 3.0),
            "handle_height": handle_height_range(geometry),
            "door_mass": (1.0, 200.0),
            "closer_stiffness": (0.0, 200.0),
            "closer_preload": (0.0, 1.5),
            "closer_damping": (0.0, 500.0),
            "hinge_friction": (0.0, 20.0),
            "handle_stiffness": (0.1, 50.0),
            "handle_preload": (0.0, 2.0),
            "floor_friction": (0.1, 3.0),
            **DOOR_GEOMETRY_RANGES,
        }


#: Allowed ranges of the door and handle geometry (m): real doors, narrowed where the tool or
#: the expert cannot work (the reasons are in :class:`hexdoor_env.scenario.Scenario`'s docstring).
DOOR_GEOMETRY_RANGES: dict[str, tuple[float, float]] = {
    "door_thickness": (0.035, 0.054),  # interior 35-40 mm to solid / fire doors 54 mm
    "handle_backset": (0.05, 0.07),  # the common 50, 55, 60 and 70 mm lock backsets
    "handle_lever_length": (0.10, 0.15),  # lever handles 100-150 mm
    "handle_neck_radius": (0.008, 0.0125),  # 16-25 mm necks
    "handle_lever_radius": (0.008, 0.0125),  # 16-25 mm levers
    "handle_rose_radius": (0.025, 0.032),  # 50-64 mm round roses
}


def handle_height_range(geometry: RobotGeometry = DEFAULT_GEOMETRY) -> tuple[float, float]:
    """Handle-axis heights (m) the tool can work at while standing.

    The vertical rod must span the lever (axis +- neck radius) and the horizontal
    rod must pass above the lever top; the body may shift its height by
    +-4 cm from home inside the legs' workspace.  The radii are the defaults
    (``HANDLE_NECK_RADIUS``, ``HANDLE_LEVER_RADIUS``), so that the band does not move with the
    handle: the largest radii :data:`DOOR_GEOMETRY_RANGES` allows (12.5 mm) take 0.5 / 1.5 mm
    of the 10 mm margins.
    """
    low, high = geometry.tool_rod_height_range
    shift = 0.04
    lo = low - shift + HANDLE_NECK_RADIUS + 0.01
    hi = high + shift - HANDLE_LEVER_RADIUS - geometry.tool_rod_radius - 0.01
    return (round(lo, 3), round(hi, 3))


def build_scene(*, geometry: RobotGeometry = DEFAULT_GEOMETRY, **door_parameters: object) -> mujoco.MjModel:
    """Compile the robot-and-door scene.

    Args:
        geometry: robot dimensions.
        **door_parameters: any field of :class:`DoorParameters`.

    Returns:
        The compiled model, with a ``home`` keyframe in which the robot stands
        facing the door with its tool tip 0.3 m from the door plane.

    Raises:
        ValueError: an unknown parameter, or a value outside its allowed range
            (the message names the value and the range).
    """
    return mujoco.MjModel.from_xml_string(scene_xml(geometry=geometry, **door_parameters))


def scene_xml(*, geometry: RobotGeometry = DEFAULT_GEOMETRY, **door_parameters: object) -> str:
    """The MJCF text of :func:`build_scene` (same arguments)."""
    known = set(asdict(DoorParameters()))
    unknown = set(door_parameters) - known
    if unknown:
        raise ValueError(f"unknown door parameter(s) {sorted(unknown)}; allowed: {sorted(known)}")
    door = DoorParameters(**door_parameters)  # type: ignore[arg-type]
    door.validate(geometry)
    return _SceneWriter(geometry, door).xml()


# ---------------------------------------------------------------------------
# MJCF writing helpers
# ---------------------------------------------------------------------------
def _f(values: object) -> str:
    arr = np.atleast_1d(np.asarray(values, dtype=np.float64))
    return " ".join(f"{v:.9g}" for v in arr)


def _quat(rot: FloatArray) -> str:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot, dtype=np.float64).ravel())
    return _f(quat)


def _rot_x_to(direction: FloatArray) -> FloatArray:
    """A rotation whose x axis is ``direction`` (the other two axes arbitrary but fixed)."""
    x = direction / np.linalg.norm(direction)
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    y = np.cross(helper, x)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    return np.stack([x, y, z], axis=1)


def _xyaxes(pos: FloatArray | list[float], target: FloatArray | list[float]) -> str:
    forward = np.asarray(target, dtype=np.float64) - np.asarray(pos, dtype=np.float64)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return _f(np.concatenate([right, up]))


class _SceneWriter:
    """Writes the MJCF text; one method per part of the scene."""

    def __init__(self, geometry: RobotGeometry, door: DoorParameters) -> None:
        self.g = geometry
        self.d = door
        # Door-local frame: x from hinge to free edge, z up, y = z x x.  sigma is the
        # sign of the opening direction (+x world) along the local y axis.
        if door.handle_side == "right":  # handle on the robot's right (-y world), hinge at +y
            self.hinge_y = door.door_width / 2 + DOOR_GAP
            self.door_rot = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
            self.sigma = 1.0
        else:
            self.hinge_y = -(door.door_width / 2 + DOOR_GAP)
            self.door_rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
            self.sigma = -1.0
        # A push door hinges at the leaf's far face (x = thickness) and opens along +sigma (local y); a
        # pull door is its mirror through the door's mid-plane: hinged at the robot-side face (x = 0),
        # opening along -sigma.  open_sign is that sign; the leaf lies on the -open_sign side of the
        # axis, its robot-side face (the door plane x = 0, where the handle sits) at local y face_y.
        # Positive hinge angles open the leaf either way.
        self.pull = door.opening == "pull"
        self.open_sign = -self.sigma if self.pull else self.sigma
        if self.pull:
            self.hinge_pos = np.array([0.0, self.hinge_y, 0.0])
            self.face_y = 0.0
        else:
            self.hinge_pos = np.array([door.door_thickness, self.hinge_y, 0.0])
            self.face_y = -self.sigma * door.door_thickness

    # -- top level ---------------------------------------------------------
    def xml(self) -> str:
        parts = [
            '<mujoco model="hexdoor">',
            '  <compiler angle="radian" autolimits="true"/>',
            f'  <option timestep="{TIMESTEP}" integrator="implicitfast" solver="Newton" iterations="50"'
            f' ls_iterations="20" tolerance="1e-10" cone="{FRICTION_CONE}" impratio="{IMPRATIO:g}"/>',
            f'  <size memory="{ARENA_MEMORY}"/>',
            '  <visual><global offwidth="1280" offheight="720"/><quality shadowsize="2048"/>'
            '<headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/></visual>',
            self.defaults(),
            self.assets(),
            "  <worldbody>",
            self.world_static(),
            self.robot(),
            self.door_body(),
            "  </worldbody>",
            self.tendons(),
            self.equalities(),
            self.actuators(),
            self.sensors(),
            self.keyframe(),
            "</mujoco>",
        ]
        return "\n".join(p for p in parts if p)

    def defaults(self) -> str:
        # In a pull door the robot's otherwise visual geoms (legs, skirt, sensor housing) meet the leaf.
        robot_affinity = PULL_LEAF_BIT if self.pull else 0
        return f"""  <default>
    <default class="robot">
      <joint damping="0.5" armature="0.002"/>
      <geom contype="0" conaffinity="{robot_affinity}" group="2" rgba="0.55 0.57 0.6 1" density="0"/>
      <site group="3" size="0.006"/>
      <default class="strut_cylinder"><geom type="capsule" rgba="0.25 0.3 0.4 1"/></default>
      <default class="strut_rod"><geom type="capsule" rgba="0.8 0.8 0.82 1"/></default>
      <default class="slide"><joint type="slide" axis="1 0 0" damping="20" armature="0.5"/></default>
      <default class="foot">
        <!-- condim 6: the foot hangs on a ball joint, so without rolling friction it would roll
             away freely; 0.03 m of rolling friction (the sphere radius) makes it sit like a pad. -->
        <geom type="sphere" contype="2" conaffinity="1" condim="6" group="2"
              friction="{self.d.floor_friction} 0.02 0.03" solref="0.004 1" solimp="0.95 0.99 0.001"
              rgba="0.1 0.1 0.1 1"/>
      </default>
      <default class="bumper"><geom contype="8" conaffinity="4" condim="3" friction="0.3 0.01 0.001"
              solref="0.004 1" rgba="0.85 0.45 0.1 1"/>
        <!-- The tool's rods carry a thin compliant sleeve (about 1e5 N/m): a bare steel rod on a
             100 kg position-controlled body would hit the door with kN impulses at 3 cm/s. -->
        <default class="tool"><geom type="capsule" priority="1" solref="0.02 1" solimp="0.3 0.9 0.02"
              rgba="0.8 0.8 0.85 1"/></default>
      </default>
    </default>
    <default class="env">
      <geom contype="4" conaffinity="10" condim="3" friction="0.3 0.01 0.001" solref="0.004 1"
            material="wall"/>
      <default class="latch"><geom contype="16" conaffinity="16" condim="3" friction="0.1 0.01 0.001"
              solref="0.004 1" rgba="0.75 0.7 0.3 1"/></default>
    </default>
  </default>"""

    def assets(self) -> str:
        return """  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.65 0.75" rgb2="0.15 0.18 0.22"
             width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.36" rgb2="0.26 0.28 0.3"
             width="512" height="512"/>
    <material name="floor" texture="grid" texrepeat="8 8" reflectance="0.05"/>
    <material name="wall" rgba="0.85 0.84 0.8 1"/>
    <material name="wood" rgba="0.55 0.36 0.2 1"/>
    <material name="metal" rgba="0.75 0.75 0.78 1" specular="0.8" shininess="0.8"/>
  </asset>"""

    # -- static world ------------------------------------------------------
    def world_static(self) -> str:
        d = self.d
        half_open = d.door_width / 2 + DOOR_GAP
        open_h = d.door_height + FLOOR_GAP + DOOR_GAP
        wall_half_len = WALL_HALF_LENGTH
        side_len = wall_half_len - half_open
        wx = WALL_THICKNESS / 2
        wall_h = open_h + 0.6
        cam_front = np.array([-3.3, -1.9, 1.7])
        cam_over = np.array([-1.8, -3.2, 3.2])
        cam_side = np.array([-0.9, -3.0, 1.0])
        lines = [
            '    <light name="sun" pos="-2 -2 4" dir="0.4 0.4 -1" directional="true" castshadow="true"/>',
            f'    <geom name="{C.FLOOR_GEOM}" type="plane" size="6 6 0.1" material="floor" contype="1"'
            f' conaffinity="2" friction="{d.floor_friction} 0.01 0.001" solref="0.004 1"'
            ' solimp="0.95 0.99 0.001"/>',
            f'    <camera name="{C.FRONT_CAMERA}" pos="{_f(cam_front)}"'
            f' xyaxes="{_xyaxes(cam_front, [-0.55, 0.0, 0.75])}"/>',
            f'    <camera name="{C.OVERVIEW_CAMERA}" pos="{_f(cam_over)}"'
            f' xyaxes="{_xyaxes(cam_over, [-0.3, 0.0, 0.6])}"/>',
            f'    <camera name="{C.SIDE_CAMERA}" pos="{_f(cam_side)}"'
            f' xyaxes="{_xyaxes(cam_side, [-0.5, 0.0, 0.7])}"/>',
            f'    <site name="{C.DOOR_PLANE_SITE}" pos="0 0 {d.handle_height}" size="0.01" group="3"/>',
            # wall pieces left and right of the opening, and the header above it
            f'    <geom name="wall_left" class="env" type="box" material="wall"'
            f' pos="{_f([wx, half_open + side_len / 2, wall_h / 2])}" size="{_f([wx, side_len / 2, wall_h / 2])}"/>',
            f'    <geom name="wall_right" class="env" type="box" material="wall"'
            f' pos="{_f([wx, -half_open - side_len / 2, wall_h / 2])}"'
            f' size="{_f([wx, side_len / 2, wall_h / 2])}"/>',
            f'    <geom name="wall_header" class="env" type="box" material="wall"'
            f' pos="{_f([wx, 0.0, open_h + 0.3])}" size="{_f([wx, half_open, 0.3])}"/>',
        ]
        # Door stop strips on the far side of the frame.  In a push door both are visual (the hinge
        # limit is the stop); in a pull door the latch-side one is the door stop the leaf rests on.
        for name, y_sign in (("frame_stop_left", 1.0), ("frame_stop_right", -1.0)):
            pos = f'pos="{_f([d.door_thickness + 0.01, y_sign * (half_open - 0.01), open_h / 2])}"'
            size = f'size="{_f([0.01, 0.012, open_h / 2])}"'
            if self.pull and y_sign == -self.sigma:  # the latch side
                lines.append(
                    f'    <geom name="{C.DOOR_STOP_GEOM}" class="env" type="box" conaffinity="{10 | PULL_LEAF_BIT}"'
                    f' material="wood" {pos} {size}/>'
                )
            else:
                lines.append(
                    f'    <geom name="{name}" class="env" type="box" contype="0" conaffinity="0" material="wood"'
                    f" {pos} {size}/>"
                )
        lines += self.strikes()
        return "\n".join(lines)

    def _door_local_to_world(self, p_local: FloatArray | list[float]) -> FloatArray:
        return self.hinge_pos + self.door_rot @ np.asarray(p_local, dtype=np.float64)

    def strikes(self) -> list[str]:
        """Keeper of the spring bolt (and of the deadbolt), fixed in the latch-side jamb, on the opening side."""
        d, s = self.d, self.open_sign
        edge = DOOR_GAP + d.door_width
        bolt_y = -s * d.door_thickness / 2
        out = []
        if d.latch:
            lo, hi = BOLT_HALF_THICKNESS + 0.001, BOLT_HALF_THICKNESS + 0.015
            centre = [edge + 0.0165, bolt_y + s * (lo + hi) / 2, d.handle_height]
            out.append(
                f'    <geom name="{C.STRIKE_GEOM}" class="latch" type="box"'
                f' pos="{_f(self._door_local_to_world(centre))}" quat="{_quat(self.door_rot)}"'
                f' size="{_f([0.0135, (hi - lo) / 2, BOLT_HALF_HEIGHT + 0.01])}"/>'
            )
        if d.locked:
            lo, hi = 0.009, 0.02
            centre = [edge + 0.0165, bolt_y + s * (lo + hi) / 2, d.handle_height - 0.15]
            out.append(
                f'    <geom name="{C.DEADBOLT_STRIKE_GEOM}" class="latch" type="box"'
                f' pos="{_f(self._door_local_to_world(centre))}" quat="{_quat(self.door_rot)}"'
                f' size="{_f([0.0135, (hi - lo) / 2, 0.02])}"/>'
            )
        return out

    # -- robot -------------------------------------------------------------
    def robot(self) -> str:
        g = self.g
        start = self.home_torso_pos()
        deck_z = -g.body_thickness / 2
        cab = np.asarray(g.cabinet_size)
        lines = [
            f'    <body name="{C.TORSO}" childclass="robot" pos="{_f(start)}">',
            f'      <freejoint name="{C.ROOT_JOINT}"/>',
            f'      <site name="{C.TORSO_SITE}" pos="0 0 0"/>',
            f'      <geom name="{C.TORSO_DECK_GEOM}" class="bumper" type="cylinder"'
            f' size="{_f([g.body_radius, g.body_thickness / 2])}" mass="{g.body_mass}" rgba="0.3 0.35 0.45 1"/>',
            f'      <geom name="{C.CABINET_GEOM}" class="bumper" type="box"'
            f' pos="{_f([-0.02, 0.0, g.body_thickness / 2 + cab[2] / 2])}" size="{_f(cab / 2)}"'
            f' mass="{g.cabinet_mass}" rgba="0.2 0.22 0.25 1"/>',
            f'      <geom name="torso_skirt" type="cylinder" pos="0 0 {deck_z}"'
            f' size="{_f([g.mount_radius + 0.02, 0.01])}" rgba="0.2 0.22 0.26 1"/>',
        ]
        for i in range(NUM_LEGS):
            lines += self.leg(i + 1)
        lines += self.tool()
        lines.append("    </body>")
        return "\n".join(lines)

    def home_torso_pos(self) -> FloatArray:
        x = -ROBOT_START_DISTANCE - self.g.tool_tip_body[0]
        return np.array([x, 0.0, self.g.home_body_height])

    def leg(self, leg: int) -> list[str]:
        g = self.g
        i = leg - 1
        rot = g.leg_rotations_body[i]
        l1 = float(g.home_lengths[i, 0])
        p_home = l1 - g.s
        lim, ups_lim = g.u_joint_limit, g.ups_u_joint_limit
        c1 = C.chain_prefix(leg, 1)
        lines = [
            f'      <frame pos="{_f(g.mounts_body[i])}" quat="{_quat(rot)}">',
            # UP chain: U joint (theta_1 about Y_L, then theta_2 about the rotated Z_L), slide along X.
            f'        <body name="{c1}_yoke">',
            '          <inertial pos="0 0 0" mass="0.2" diaginertia="2e-4 2e-4 2e-4"/>',
            f'          <joint name="{C.u_joint(leg, 1, 1)}" type="hinge" axis="0 1 0" range="{-lim} {lim}"/>',
            f'          <geom name="{c1}_ujoint" type="sphere" size="0.035" rgba="0.2 0.2 0.22 1"/>',
            f'          <body name="{c1}_cylinder">',
            f'            <joint name="{C.u_joint(leg, 1, 2)}" type="hinge" axis="0 0 1" range="{-lim} {lim}"/>',
            f'            <geom name="{c1}_tube" class="strut_cylinder" fromto="0.03 0 0 0.30 0 0" size="0.03"'
            f' mass="{g.up_cylinder_mass}"/>',
            f'            <body name="{c1}_rod" pos="{l1:.9g} 0 0">',
            f'              <joint name="{C.slide_joint(leg, 1)}" class="slide" ref="{l1:.9g}"'
            f' range="{_f(g.stroke_up)}"/>',
            f'              <geom name="{c1}_piston" class="strut_rod" fromto="{-g.s - 0.12:.6g} 0 0 -0.02 0 0"'
            f' size="0.018" mass="{g.up_rod_mass}"/>',
            # The paper's S_i1 is a spherical joint: the foot pivots about the sphere centre, so the
            # leg can tilt without rolling (and so sliding) the foot on the floor.
            f'              <body name="{C.foot_body(leg)}">',
            f'                <joint name="{C.ankle_joint(leg)}" type="ball" damping="0.02" armature="0.0005"/>',
            f'                <geom name="{C.foot_geom(leg)}" class="foot" size="{g.foot_radius}" mass="0.1"/>',
            f'                <site name="{C.foot_site(leg)}" pos="0 0 0"/>',
            "              </body>",
        ]
        for j, sign in ((2, 1.0), (3, -1.0)):
            anchor = [-g.s, g.h_s, sign * g.d_s]
            lines.append(f'              <site name="{C.anchor_site(leg, j)}" pos="{_f(anchor)}"/>')
        lines += ["            </body>", "          </body>", "        </body>"]
        # UPS chains: base U joint on the body, strut slide, S joint closed by a connect equality.
        for j, sign in ((2, 1.0), (3, -1.0)):
            cj = C.chain_prefix(leg, j)
            base = np.array([0.0, g.h_u, sign * g.d_u])
            tip = np.array([p_home, g.h_s, sign * g.d_s])
            strut_rot = _rot_x_to(tip - base)
            l_home = float(g.home_lengths[i, j - 1])
            lines += [
                f'        <body name="{cj}_yoke" pos="{_f(base)}" quat="{_quat(strut_rot)}">',
                '          <inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/>',
                f'          <joint name="{C.u_joint(leg, j, 1)}" type="hinge" axis="0 1 0"'
                f' range="{-ups_lim} {ups_lim}"/>',
                f'          <geom name="{cj}_ujoint" type="sphere" size="0.022" rgba="0.2 0.2 0.22 1"/>',
                f'          <body name="{cj}_cylinder">',
                f'            <joint name="{C.u_joint(leg, j, 2)}" type="hinge" axis="0 0 1"'
                f' range="{-ups_lim} {ups_lim}"/>',
                f'            <geom name="{cj}_tube" class="strut_cylinder" fromto="0.02 0 0 0.17 0 0" size="0.02"'
                f' mass="{g.ups_cylinder_mass}"/>',
                f'            <body name="{cj}_rod" pos="{l_home:.9g} 0 0">',
                f'              <joint name="{C.slide_joint(leg, j)}" class="slide" ref="{l_home:.9g}"'
                f' range="{_f(g.stroke_ups)}"/>',
                f'              <geom name="{cj}_piston" class="strut_rod" fromto="-0.16 0 0 -0.01 0 0" size="0.012"'
                f' mass="{g.ups_rod_mass}"/>',
                f'              <site name="{C.strut_tip_site(leg, j)}" pos="0 0 0"/>',
                "            </body>",
                "          </body>",
                "        </body>",
            ]
        lines.append("      </frame>")
        return lines

    def tool(self) -> list[str]:
        g = self.g
        r = g.tool_rod_radius
        top = g.tool_post_height
        reach = g.tool_reach
        tip = np.array([reach, 0.0, top - g.tool_drop])
        # The sensor frame is aligned with the paper's RCS, so its readings are RCS components.
        sensor_rot = frames.RCS_IN_BODY
        rod_mass = g.tool_mass / (top + reach + g.tool_drop)
        return [
            f'      <body name="{C.TOOL_BODY}" pos="{_f(g.sensor_mount)}">',
            f'        <site name="{C.FT_SITE}" pos="0 0 0" quat="{_quat(sensor_rot)}" size="0.02" group="3"/>',
            f'        <geom name="ft_sensor_housing" type="cylinder" pos="0 0 0.015" size="0.029 0.015"'
            f' mass="{g.sensor_mass}" rgba="0.7 0.7 0.72 1"/>',
            f'        <geom name="{C.TOOL_GEOMS[0]}" class="tool" fromto="0 0 0.03 0 0 {top:.6g}"'
            f' size="{r * 1.5:.6g}" mass="{rod_mass * top:.6g}" rgba="0.8 0.8 0.85 1"/>',
            f'        <geom name="{C.TOOL_GEOMS[1]}" class="tool"'
            f' fromto="0 0 {top:.6g} {reach:.6g} 0 {top:.6g}" size="{r}" mass="{rod_mass * reach:.6g}"'
            ' rgba="0.8 0.8 0.85 1"/>',
            f'        <geom name="{C.TOOL_GEOMS[2]}" class="tool"'
            f' fromto="{reach:.6g} 0 {top:.6g} {_f(tip)}" size="{r}" mass="{rod_mass * g.tool_drop:.6g}"'
            ' rgba="0.9 0.3 0.2 1"/>',
            f'        <site name="{C.TOOL_TIP_SITE}" pos="{_f(tip)}" size="0.012" group="3"/>',
            "      </body>",
        ]

    # -- door --------------------------------------------------------------
    def door_body(self) -> str:
        d, o = self.d, self.open_sign
        t = d.door_thickness
        w, h = d.door_width, d.door_height
        leaf_centre = [DOOR_GAP + w / 2, -o * t / 2, FLOOR_GAP + h / 2]
        handle_pos = [DOOR_GAP + w - d.handle_backset, self.face_y, d.handle_height]
        # A push leaf rests on its lower hinge limit; a pull leaf on the door stop (the limit a backstop).
        closed_limit = f"{-PULL_HINGE_BACKSTOP:g}" if self.pull else "0"
        leaf_contype = f' contype="{4 | PULL_LEAF_BIT}"' if self.pull else ""
        lines = [
            f'    <body name="{C.DOOR_BODY}" childclass="env" pos="{_f(self.hinge_pos)}" quat="{_quat(self.door_rot)}">',
            f'      <joint name="{C.DOOR_HINGE}" type="hinge" axis="0 0 {o:g}" range="{closed_limit} 1.9"'
            f' stiffness="{d.closer_stiffness}" springref="{-d.closer_preload}" damping="{d.closer_damping}"'
            f' frictionloss="{d.hinge_friction}" armature="0.1"/>',
            f'      <geom name="{C.DOOR_LEAF_GEOM}" type="box" material="wood" pos="{_f(leaf_centre)}"'
            f' size="{_f([w / 2, t / 2, h / 2])}" mass="{d.door_mass}"{leaf_contype}/>',
            f'      <geom name="hinge_barrel" type="cylinder" contype="0" conaffinity="0" material="metal"'
            f' pos="0 0 {FLOOR_GAP + h / 2}" size="0.008 {h / 2 - 0.1:.6g}"/>',
        ]
        lines += self.handle(handle_pos)
        if d.latch:
            lines += self.bolt()
        if d.locked:
            edge = DOOR_GAP + w
            lines.append(
                f'      <geom name="{C.DEADBOLT_GEOM}" class="latch" type="box"'
                f' pos="{_f([edge + 0.002, -o * t / 2, d.handle_height - 0.15])}" size="0.02 0.008 0.012"/>'
            )
        lines.append("    </body>")
        return "\n".join(lines)

    def handle(self, pos: list[float]) -> list[str]:
        d, s = self.d, self.sigma
        neck_end = -s * HANDLE_NECK_LENGTH
        turn_range = HANDLE_JAM_PLAY if d.handle_jammed else HANDLE_RANGE
        return [
            f'      <body name="{C.HANDLE_BODY}" pos="{_f(pos)}">',
            f'        <joint name="{C.HANDLE_HINGE}" type="hinge" axis="0 -1 0" range="0 {turn_range}"'
            f' stiffness="{d.handle_stiffness}" springref="{-d.handle_preload}" damping="0.05" armature="0.002"/>',
            f'        <site name="{C.HANDLE_AXIS_SITE}" pos="0 {neck_end:.6g} 0" size="0.008" group="3"/>',
            f'        <geom name="{C.HANDLE_ROSE_GEOM}" type="cylinder" material="metal"'
            f' fromto="0 0 0 0 {-s * HANDLE_ROSE_THICKNESS:.6g} 0" size="{d.handle_rose_radius}" mass="0.05"/>',
            f'        <geom name="{C.HANDLE_NECK_GEOM}" type="capsule" material="metal"'
            f' fromto="0 {-s * HANDLE_ROSE_THICKNESS:.6g} 0 0 {neck_end:.6g} 0" size="{d.handle_neck_radius}"'
            ' mass="0.1"/>',
            f'        <geom name="{C.HANDLE_LEVER_GEOM}" type="capsule" material="metal"'
            f' fromto="0 {neck_end:.6g} 0 {-d.handle_lever_length} {neck_end:.6g} 0"'
            f' size="{d.handle_lever_radius}" mass="0.15"/>',
            "      </body>",
        ]

    def bolt(self) -> list[str]:
        """Spring bolt: flat face on the opening side, 45 deg bevel on the closing side."""
        d, s = self.d, self.open_sign
        e, b, hz = BOLT_PROTRUSION, BOLT_HALF_THICKNESS, BOLT_HALF_HEIGHT
        edge = DOOR_GAP + d.door_width
        back = 0.03
        diamond = frames.rot_z(np.pi / 4)
        return [
            f'      <body name="{C.BOLT_BODY}" pos="{_f([edge, -s * d.door_thickness / 2, d.handle_height])}">',
            f'        <joint name="{C.BOLT_SLIDE}" type="slide" axis="-1 0 0" range="0 {BOLT_STROKE}"'
            ' stiffness="150" springref="-0.01" damping="2" armature="0.01"/>',
            f'        <geom name="latch_bolt_hold" class="latch" type="box"'
            f' pos="{_f([(e - back) / 2, s * b / 2, 0.0])}" size="{_f([(e + back) / 2, b / 2, hz])}" mass="0.03"/>',
            f'        <geom name="latch_bolt_body" class="latch" type="box"'
            f' pos="{_f([(e - b - back) / 2, -s * b / 2, 0.0])}" size="{_f([(e - b + back) / 2, b / 2, hz])}"'
            ' mass="0.02"/>',
            f'        <geom name="latch_bolt_bevel" class="latch" type="box" pos="{_f([e - b, 0.0, 0.0])}"'
            f' quat="{_quat(diamond)}" size="{_f([b / np.sqrt(2), b / np.sqrt(2), hz])}" mass="0.01"/>',
            "      </body>",
        ]

    # -- non-body elements ---------------------------------------------------
    def tendons(self) -> str:
        if not self.d.latch:
            return ""
        # One-way cam: bolt retraction >= gain * handle angle - slack.  The bolt can still
        # retract on its own (bevel) while the handle rests.
        return (
            "  <tendon>\n"
            f'    <fixed name="{C.BOLT_CAM_TENDON}" limited="true" range="{-LATCH_CAM_SLACK} 1"'
            ' solreflimit="0.004 1">\n'
            f'      <joint joint="{C.BOLT_SLIDE}" coef="1"/>\n'
            f'      <joint joint="{C.HANDLE_HINGE}" coef="{-LATCH_CAM_GAIN}"/>\n'
            "    </fixed>\n"
            "  </tendon>"
        )

    def equalities(self) -> str:
        lines = ["  <equality>"]
        for leg in C.LEGS:
            for j in (2, 3):
                lines.append(
                    f'    <connect name="{C.loop_equality(leg, j)}" site1="{C.strut_tip_site(leg, j)}"'
                    f' site2="{C.anchor_site(leg, j)}"'
                    ' solref="0.002 1" solimp="0.9999 0.9999 0.001"/>'
                )
        lines.append("  </equality>")
        return "\n".join(lines)

    def actuators(self) -> str:
        g = self.g
        lines = ["  <actuator>"]
        for leg in C.LEGS:
            for j in C.CHAINS:
                lo, hi = g.stroke_up if j == 1 else g.stroke_ups
                lines.append(
                    f'    <position name="{C.actuator(leg, j)}" joint="{C.slide_joint(leg, j)}" kp="{SERVO_KP:g}"'
                    f' kv="{SERVO_KV:g}" ctrlrange="{lo} {hi}" forcerange="{-SERVO_FORCE:g} {SERVO_FORCE:g}"/>'
                )
        lines.append("  </actuator>")
        return "\n".join(lines)

    def sensors(self) -> str:
        lines = [
            "  <sensor>",
            f'    <force name="{C.FT_FORCE_SENSOR}" site="{C.FT_SITE}"/>',
            f'    <torque name="{C.FT_TORQUE_SENSOR}" site="{C.FT_SITE}"/>',
        ]
        for leg in C.LEGS:
            for j in C.CHAINS:
                lines.append(
                    f'    <jointpos name="{C.length_sensor(leg, j)}" joint="{C.slide_joint(leg, j)}"/>'
                )
        lines.append("  </sensor>")
        return "\n".join(lines)

    def keyframe(self) -> str:
        """``home``: standing, every loop closed (all hinges 0, slides at home lengths)."""
        model = self._tree_only_qpos()
        ctrl = self.g.home_lengths.ravel()
        return f'  <keyframe>\n    <key name="{C.HOME_KEY}" qpos="{_f(model)}" ctrl="{_f(ctrl)}"/>\n  </keyframe>'

    def _tree_only_qpos(self) -> FloatArray:
        # Joint order in the tree: root (7), then per leg: UP u1 u2 slide, ankle ball (4),
        # c2 u1 u2 slide, c3 u1 u2 slide; then door hinge, handle hinge, bolt slide.
        qpos = [*self.home_torso_pos(), 1.0, 0.0, 0.0, 0.0]
        for i in range(NUM_LEGS):
            for j in range(3):
                qpos += [0.0, 0.0, float(self.g.home_lengths[i, j])]
                if j == 0:
                    qpos += [1.0, 0.0, 0.0, 0.0]
        qpos += [0.0, 0.0]
        if self.d.latch:
            qpos.append(0.0)
        return np.asarray(qpos)


SERVO_KP = 1.0e6  # N/m, position gain of each prismatic servo (ball-screw drives are stiff; softer ones
# let the splayed stance's feet creep: assets/README.md#known-limitations-and-measured-choices)
SERVO_KV = 3.0e3  # N s/m, about 0.7 x critical for the ~5 kg (rod + reflected inertia) a servo moves
SERVO_FORCE = 5000.0  # N, actuator force limit
