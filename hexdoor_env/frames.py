"""The one boundary between the paper's frames and MuJoCo's.

The paper (Chen, Gao & Pan 2017, Sec. 3.1) uses a robot frame RCS with
``X_R`` to the robot's right, ``Y_R`` up and ``Z_R`` backward (forward motion is
along ``-Z_R``).  MuJoCo's body frame of the hexapod has ``x`` forward, ``y``
left and ``z`` up, and the world is z-up.

``RCS_IN_BODY`` holds the RCS axes as columns expressed in the MuJoCo body frame,
so ``v_body = RCS_IN_BODY @ v_rcs``.  The ground frame GCS used by the
simulator is the world frame re-axed the same way (``GCS_IN_WORLD``); its origin
is the world origin.  (The expert re-anchors its own task frame at the start
point O, as the paper does; that is a pure translation/rotation inside paper
frames and needs nothing from here.)

Everything in :mod:`hexdoor_env.kinematics` and the expert works in RCS/GCS;
the scene builder and the environment convert with the helpers below and
nowhere else.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Columns are X_R (right), Y_R (up), Z_R (back) in the MuJoCo body frame
#: (x forward, y left, z up).  det = +1.
RCS_IN_BODY: FloatArray = np.array(
    [
        [0.0, 0.0, -1.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
    ]
)
RCS_IN_BODY.setflags(write=False)

#: The simulator's ground frame GCS expressed in the MuJoCo world, same axes map.
GCS_IN_WORLD: FloatArray = RCS_IN_BODY


def vec_body_to_rcs(v_body: FloatArray) -> FloatArray:
    """A vector (or rows of vectors) from the MuJoCo body frame to the RCS."""
    return np.asarray(v_body, dtype=np.float64) @ RCS_IN_BODY


def vec_rcs_to_body(v_rcs: FloatArray) -> FloatArray:
    """A vector (or rows of vectors) from the RCS to the MuJoCo body frame."""
    return np.asarray(v_rcs, dtype=np.float64) @ RCS_IN_BODY.T


def point_world_to_gcs(p_world: FloatArray) -> FloatArray:
    """A point (or rows of points) from the MuJoCo world to the GCS."""
    return np.asarray(p_world, dtype=np.float64) @ GCS_IN_WORLD


def point_gcs_to_world(p_gcs: FloatArray) -> FloatArray:
    """A point (or rows of points) from the GCS to the MuJoCo world."""
    return np.asarray(p_gcs, dtype=np.float64) @ GCS_IN_WORLD.T


def rot_body_to_rcs(rot_world_body: FloatArray) -> FloatArray:
    """World orientation of the MuJoCo body -> the paper's ``^G_R R``."""
    return GCS_IN_WORLD.T @ np.asarray(rot_world_body, dtype=np.float64) @ RCS_IN_BODY


def rot_rcs_to_body(rot_gcs_rcs: FloatArray) -> FloatArray:
    """The paper's ``^G_R R`` -> world orientation of the MuJoCo body."""
    return GCS_IN_WORLD @ np.asarray(rot_gcs_rcs, dtype=np.float64) @ RCS_IN_BODY.T


def body_pose_to_paper(pos_world: FloatArray, rot_world_body: FloatArray) -> FloatArray:
    """MuJoCo body position and rotation matrix -> the paper's 4x4 ``^G_R T``."""
    pose = np.eye(4)
    pose[:3, :3] = rot_body_to_rcs(rot_world_body)
    pose[:3, 3] = point_world_to_gcs(pos_world)
    return pose


def paper_pose_to_body(pose: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The paper's 4x4 ``^G_R T`` -> MuJoCo body position and rotation matrix."""
    pose = np.asarray(pose, dtype=np.float64)
    return point_gcs_to_world(pose[:3, 3]), rot_rcs_to_body(pose[:3, :3])


def rot_x(angle: float) -> FloatArray:
    """Rotation about x by ``angle`` (rad)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> FloatArray:
    """Rotation about y by ``angle`` (rad)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> FloatArray:
    """Rotation about z by ``angle`` (rad)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def homogeneous(rot: FloatArray, trans: FloatArray) -> FloatArray:
    """A 4x4 transform from a 3x3 rotation and a translation."""
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = trans
    return out


def invert_transform(pose: FloatArray) -> FloatArray:
    """Inverse of a rigid 4x4 transform."""
    out = np.eye(4)
    rot = pose[:3, :3]
    out[:3, :3] = rot.T
    out[:3, 3] = -rot.T @ pose[:3, 3]
    return out


def rotation_vector(rot: FloatArray) -> FloatArray:
    """Axis times angle of a rotation matrix (zero below 1e-9 rad)."""
    cos = np.clip((np.trace(rot) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(cos))
    if angle < 1e-9:
        return np.zeros(3)
    axis = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    return axis / (2.0 * np.sin(angle)) * angle
