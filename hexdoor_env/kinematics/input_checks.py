"""Input checks shared by the kinematics: shapes, finiteness and the lengths the quartic needs."""

from __future__ import annotations

import numpy as np

from hexdoor_env.geometry import NUM_LEGS
from hexdoor_env.kinematics.leg_data import FloatArray, IndexArray, KinematicsError, _LegData


def _as_pose(body_pose: FloatArray) -> FloatArray:
    pose = np.asarray(body_pose, dtype=np.float64)
    if pose.shape != (4, 4):
        raise ValueError(f"body_pose must be a 4x4 homogeneous transform, got shape {pose.shape}")
    if not np.isfinite(pose).all():
        raise ValueError(f"body_pose contains non-finite values: {pose.tolist()}")
    return pose


def _first_nonfinite_leg(arr: FloatArray) -> int:
    """1-based number of the first row of ``arr`` holding a NaN or an infinity."""
    return int(np.argmin(np.isfinite(arr).all(axis=1))) + 1


def _as_feet(feet: FloatArray) -> FloatArray:
    arr = np.asarray(feet, dtype=np.float64)
    if arr.shape != (NUM_LEGS, 3):
        raise ValueError(f"feet must have shape (6, 3), got {arr.shape}")
    if not np.isfinite(arr).all():
        leg = _first_nonfinite_leg(arr)
        raise ValueError(f"leg {leg}: non-finite foot position {arr[leg - 1].tolist()}")
    return arr


def _as_lengths(lengths: FloatArray, data: _LegData, leg_idx: IndexArray | None = None) -> FloatArray:
    """Validated ``(n, 3)`` lengths of the legs ``leg_idx`` (0-based; default all six)."""
    arr = np.asarray(lengths, dtype=np.float64)
    rows = NUM_LEGS if leg_idx is None else len(leg_idx)
    if arr.shape != (rows, 3):
        raise ValueError(f"lengths must have shape ({rows}, 3), got {arr.shape}")
    # One test for finiteness and for what the quartic needs (p = l_i1 - s > 0, UPS lengths > 0):
    # NaN fails every comparison, +inf fails the second.
    if not ((arr > data.fk_min) & (arr < np.inf)).all():
        finite = np.isfinite(arr).all(axis=1)
        row = int(np.argmin(finite)) if not finite.all() else int(np.argmin((arr > data.fk_min).all(axis=1)))
        leg = row + 1 if leg_idx is None else int(leg_idx[row]) + 1
        if not finite.all():
            raise ValueError(f"leg {leg}: non-finite chain lengths {arr[row].tolist()}")
        raise KinematicsError(
            f"leg {leg}: lengths {arr[row].tolist()} m are not a leg configuration "
            f"(need l_i1 > s = {data.s:g} m and l_i2, l_i3 > 0)"
        )
    return arr


def _as_previous(previous: FloatArray | None, rows: int = NUM_LEGS) -> FloatArray | None:
    if previous is None:
        return None
    prev = np.asarray(previous, dtype=np.float64)
    if prev.shape != (rows, 2) or not np.isfinite(prev).all():
        raise ValueError(f"previous must be a finite ({rows}, 2) array of U angles, got shape {prev.shape}")
    return prev
