"""Where the tool turns the handle (the paper's point G): geometry on ground-truth positions.

:func:`handle_frame` reads the handle's axis, lever direction and sizes from the compiled model;
:func:`handle_turning_pose` says whether the tool is in the pose that turns the lever, and
:func:`handle_turning_tip` where the tool tip should be for it.  Rewards, success and scoring
use these; no policy sees them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from hexdoor_env import constants as C
from hexdoor_env.geometry import DEFAULT_GEOMETRY, RobotGeometry
from hexdoor_env.scenario import Scenario
from hexdoor_env.scene import (
    HANDLE_LEVER_LENGTH,
    HANDLE_LEVER_RADIUS,
    HANDLE_NECK_LENGTH,
    HANDLE_NECK_RADIUS,
)

__all__ = [
    "GOAL_ALONG_LEVER",
    "HandleFrame",
    "HandleIds",
    "HandleSizes",
    "TurningPoseTolerance",
    "handle_axis_y",
    "handle_frame",
    "handle_turning_pose",
    "handle_turning_tip",
]

FloatArray = NDArray[np.float64]

_Z_WORLD = np.array([0.0, 0.0, 1.0])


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
