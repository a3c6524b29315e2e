"""Inverse kinematics (Eqs 2-3): body pose + ground feet -> chain lengths and U-joint angles.

:func:`inverse_kinematics_batch` is the 1 kHz path; it hands the same arithmetic to the C
kernels where they are built (:mod:`hexdoor_env.fastpath`).
"""

from __future__ import annotations

import numpy as np

from hexdoor_env import fastpath
from hexdoor_env.geometry import DEFAULT_GEOMETRY, NUM_LEGS, RobotGeometry
from hexdoor_env.kinematics.input_checks import _as_feet, _as_pose, _first_nonfinite_leg
from hexdoor_env.kinematics.leg_data import _TINY, BoolArray, FloatArray, KinematicsError, _leg_data, _LegData

_CHAINS = ("c1", "c2", "c3")


def _ik_core(feet_lcs: FloatArray, data: _LegData) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Chain lengths of feet given in their legs' LCS, any number of rows.

    Returns ``(lengths, r_xz, l1)`` with ``r_xz = sqrt(x^2 + z^2)``; the U angles are not formed
    (``atan2``/``arcsin`` are the dearest operations here) because the trigonometric functions
    of ``theta_i1 = atan2(-z, x)`` and ``theta_i2 = arcsin(y / l1)`` are plain ratios:
    ``c1 = x / r_xz``, ``s1 = -z / r_xz``, ``c2 = r_xz / l1``, ``s2 = y / l1``.
    """
    # This runs on every tick's legs, where numpy's per-call overhead is the cost: the constants
    # are 0-d arrays (cheaper operands than Python floats) and results are written in place.
    k = data.k
    # Work on contiguous rows (x, y, z; l1, l2, l3): ufuncs on strided columns cost more.
    x, y, z = xyz = feet_lcs.T.copy()
    sq = xyz * xyz
    # One buffer for the rows r_xz, l1, l2, l3: r_xz and l1 (and their inverses) in one call each.
    rows = np.empty((4, feet_lcs.shape[0]))
    np.add(sq[0], sq[2], out=rows[0])
    np.add(rows[0], sq[1], out=rows[1])
    radii = rows[:2]
    np.sqrt(radii, out=radii)
    rxz, l1 = radii
    inv_rxz, inv_l1 = k.one / np.maximum(radii, k.tiny)
    lengths = rows[1:]
    p = l1 - k.s
    # Eq 2 expanded: with the orthonormal ^iL_iA R,
    # l_{2,3}^2 = K - 2[h_U (p s2 + h_S c2) + d_U d_S c1 -/+ d_U s1 (p c2 - h_S s2)].
    common = p * p + k.const - k.two * (k.h_u * (p * y + k.h_s * rxz) * inv_l1 + k.dd * x * inv_rxz)
    cross = k.minus_2du * (z * inv_rxz) * ((p * rxz - k.h_s * y) * inv_l1)
    np.add(common, cross, out=lengths[1])
    np.subtract(common, cross, out=lengths[2])
    ups = lengths[1:]
    # max(., 0) is only reachable through rounding for degenerate feet; it keeps sqrt real.
    np.sqrt(np.maximum(ups, k.zero, out=ups), out=ups)
    return lengths.T.copy(), rxz, l1


def _unit_clip(values: FloatArray) -> FloatArray:
    """Clip into [-1, 1] (half the cost of ``np.clip`` on these tiny arrays)."""
    return np.minimum(np.maximum(values, -1.0), 1.0)


def _angles_lcs(feet_lcs: FloatArray, l1: FloatArray) -> FloatArray:
    """Eq 3: ``theta_i1 = atan2(-z, x)``, ``theta_i2 = arcsin(y / |S|)``, shape ``(n, 2)``."""
    angles = np.empty((feet_lcs.shape[0], 2))
    angles[:, 0] = np.arctan2(-feet_lcs[:, 2], feet_lcs[:, 0])
    # Clipping only matters for a foot at the U joint itself (l1 = 0); it keeps NaN out.
    angles[:, 1] = np.arcsin(_unit_clip(feet_lcs[:, 1] / np.maximum(l1, _TINY)))
    return angles


def leg_inverse_kinematics_lcs(
    feet_lcs: FloatArray, *, geometry: RobotGeometry = DEFAULT_GEOMETRY
) -> tuple[FloatArray, FloatArray]:
    """Chain lengths and U angles of feet expressed in their own leg frames (Eqs 2-3).

    The shared core of :func:`inverse_kinematics`; it does no range checking.

    Args:
        feet_lcs: ``(n, 3)`` foot centres ``^iL S_i1``, each row in its own leg's LCS.
        geometry: robot dimensions.

    Returns:
        ``(lengths, angles)``: ``(n, 3)`` chain lengths ``l_i1, l_i2, l_i3`` (m) and ``(n, 2)`` U-joint
        angles ``theta_i1 = atan2(-z, x)``, ``theta_i2 = arcsin(y / |S|)`` (rad).

    Raises:
        ValueError: wrong shape or non-finite input.
    """
    arr = np.asarray(feet_lcs, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"feet_lcs must have shape (n, 3), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"leg {_first_nonfinite_leg(arr)}: non-finite foot position in feet_lcs")
    lengths, _, l1 = _ik_core(arr, _leg_data(geometry))
    return lengths, _angles_lcs(arr, l1)


def _feet_to_lcs(pose: FloatArray, feet: FloatArray, data: _LegData) -> FloatArray:
    """Eq 3: ``^iL S = (^R_iL T)^-1 (^G_R T)^-1 ^G S`` for the six legs, rigid transforms assumed."""
    # Row form: (f - o) @ R_b is R_b^T (f - o) for every row; w_i @ R_i is R_i^T w_i.
    w = (feet - pose[:3, 3]) @ pose[:3, :3] - data.trans
    return np.matmul(w[:, None, :], data.rot)[:, 0, :]


def _violations(lengths: FloatArray, angles: FloatArray, data: _LegData) -> list[str]:
    """Human-readable list of every stroke or U-joint violation, by leg; empty when reachable."""
    found: list[tuple[int, int, str]] = []
    bad = (lengths < data.lo) | (lengths > data.hi)
    for leg, chain in zip(*np.nonzero(bad), strict=True):
        found.append(
            (
                int(leg),
                int(chain),
                f"leg {leg + 1} chain {_CHAINS[chain]}: length {lengths[leg, chain]:.4f} m outside stroke "
                f"[{data.lo[leg, chain]:g}, {data.hi[leg, chain]:g}] m",
            )
        )
    lim = data.u_limit
    for leg, k in zip(*np.nonzero(np.abs(angles) > lim), strict=True):
        found.append(
            (
                int(leg),
                3 + int(k),
                f"leg {leg + 1} U-joint angle theta_{leg + 1}{k + 1}: {angles[leg, k]:.4f} rad outside "
                f"[{-lim:g}, {lim:g}] rad",
            )
        )
    return [msg for _, _, msg in sorted(found)]


def _ik_checked(pose: FloatArray, feet: FloatArray, data: _LegData) -> tuple[FloatArray, list[str]]:
    """Lengths and the list of range violations (empty when every leg is within its ranges)."""
    feet_lcs = _feet_to_lcs(pose, feet, data)
    lengths, rxz, l1 = _ik_core(feet_lcs, data)
    # Cheap gate without atan2/arcsin: |theta_1| <= lim  <=>  x >= cos(lim) r_xz, and
    # |theta_2| <= lim  <=>  |y| <= sin(lim) l1 (equal up to ~1e-16 rad of rounding at the limit).
    # Only a failing gate pays for the exact angles, which then decide and go into the message.
    # (One reduction per condition group: on six legs numpy's call overhead is the whole cost.)
    if ((lengths >= data.lo) & (lengths <= data.hi)).all() and (
        (feet_lcs[:, 0] >= data.cos_limit * rxz) & (np.abs(feet_lcs[:, 1]) <= data.sin_limit * l1)
    ).all():
        return lengths, []
    return lengths, _violations(lengths, _angles_lcs(feet_lcs, l1), data)


def inverse_kinematics(
    body_pose: FloatArray,
    feet: FloatArray,
    *,
    geometry: RobotGeometry = DEFAULT_GEOMETRY,
    check: bool = True,
) -> FloatArray:
    """Chain lengths that put the body at ``body_pose`` with the feet at ``feet`` (Eqs 2-3).

    Args:
        body_pose: 4x4 rigid transform ``^G_R T`` (body in the ground frame); its rotation block is
            assumed orthonormal (it is transposed, not inverted).
        feet: ``(6, 3)`` foot centres ``^G S_i1`` in the GCS, row ``i - 1`` for leg ``i``.
        geometry: robot dimensions.
        check: if true, raise when a leg is out of range.  Non-finite input raises either way, so
            the result never contains NaN.

    Returns:
        ``(6, 3)`` chain lengths ``l_ij`` (m): column 0 the UP chain c1, columns 1-2 the UPS chains
        c2, c3.

    Raises:
        ValueError: on a wrong shape or a non-finite input (naming the leg), or, with ``check``,
            a :class:`KinematicsError` when a length leaves ``[stroke_min, stroke_max]`` or a U
            angle exceeds ``geometry.u_joint_limit``; its message names every offending leg
            (1..6), the chain (``c1``/``c2``/``c3``) or U angle, the value and the allowed range,
            e.g. ``"leg 3 chain c2: length 0.5120 m outside stroke [0.18, 0.48] m"``.
    """
    data = _leg_data(geometry)
    pose = _as_pose(body_pose)
    arr = _as_feet(feet)
    if not check:
        return _ik_core(_feet_to_lcs(pose, arr, data), data)[0]
    lengths, msgs = _ik_checked(pose, arr, data)
    if msgs:
        raise KinematicsError("; ".join(msgs))
    return lengths


def inverse_kinematics_batch(
    body_poses: FloatArray, feet: FloatArray, *, geometry: RobotGeometry = DEFAULT_GEOMETRY
) -> tuple[FloatArray, BoolArray]:
    """Eqs (2)-(3) for a whole sequence of control ticks in one call (the 1 kHz path).

    Args:
        body_poses: ``(n, 4, 4)`` body poses ``^G_R T``, one per tick.
        feet: ``(n, 6, 3)`` foot centres in the GCS, one set per tick.
        geometry: robot dimensions.

    Returns:
        ``(lengths, ok)``: ``(n, 6, 3)`` chain lengths and ``(n,)`` flags, true where every
        leg of that tick is within its strokes and U-joint ranges (:func:`reachable`).
        Ticks with non-finite input get ``ok = False`` and the home lengths, never NaN.
    """
    data = _leg_data(geometry)
    poses = np.asarray(body_poses, dtype=np.float64)
    arr = np.asarray(feet, dtype=np.float64)
    n = poses.shape[0]
    if poses.shape != (n, 4, 4) or arr.shape != (n, NUM_LEGS, 3):
        raise ValueError(f"need body_poses (n, 4, 4) and feet (n, 6, 3), got {poses.shape} and {arr.shape}")
    kernels = fastpath.kernels
    if kernels is not None:  # the same arithmetic in C (hexdoor_env/fastpath.py)
        poses = np.ascontiguousarray(poses)
        arr = np.ascontiguousarray(arr)
        lengths = np.empty((n, NUM_LEGS, 3))
        ok = np.ones(n, dtype=bool)
        if kernels.ik_batch(poses, arr, data.packed, lengths, ok) >= 0:
            return lengths, ok
        # Non-finite input: the reference below handles it.
    # One count for the usual all-finite case; the per-tick flags only when it fails.
    all_finite = np.count_nonzero(np.isfinite(poses)) + np.count_nonzero(np.isfinite(arr)) == (
        poses.size + arr.size
    )
    # Row form of _feet_to_lcs for every tick: (f - o) @ R_body, minus the LCS origin, @ R_leg.
    w = np.matmul(arr - poses[:, None, :3, 3], poses[:, :3, :3]) - data.trans
    feet_lcs = np.matmul(w[:, :, None, :], data.rot)[:, :, 0, :].reshape(n * NUM_LEGS, 3)
    finite = None
    if not all_finite:
        finite = np.isfinite(poses).all(axis=(1, 2)) & np.isfinite(arr).all(axis=(1, 2))
        feet_lcs[~np.repeat(finite, NUM_LEGS)] = 1.0  # placeholder rows, replaced below
    lengths, rxz, l1 = _ik_core(feet_lcs, data)
    lengths = lengths.reshape(n, NUM_LEGS, 3)
    in_stroke = (lengths >= data.lo) & (lengths <= data.hi)
    # Same exact U-angle tests as the gate of _ik_checked, without atan2/arcsin.
    k = data.k
    angles_ok = (feet_lcs[:, 0] >= k.cos_limit * rxz) & (np.abs(feet_lcs[:, 1]) <= k.sin_limit * l1)
    if finite is None and np.count_nonzero(in_stroke) + np.count_nonzero(angles_ok) == (
        in_stroke.size + angles_ok.size
    ):
        return lengths, np.ones(n, dtype=bool)  # every tick reachable (the usual case)
    ok = in_stroke.all(axis=(1, 2)) & angles_ok.reshape(n, NUM_LEGS).all(axis=1)
    if finite is not None:
        ok &= finite
        lengths[~finite] = geometry.home_lengths
    return lengths, ok


def u_joint_angles(
    body_pose: FloatArray, feet: FloatArray, *, geometry: RobotGeometry = DEFAULT_GEOMETRY
) -> FloatArray:
    """U-joint angles ``(theta_i1, theta_i2)`` of the six UP chains (Eq 3), shape ``(6, 2)``, rad.

    Args:
        body_pose: 4x4 ``^G_R T``.
        feet: ``(6, 3)`` foot centres in the GCS.
        geometry: robot dimensions.

    Raises:
        ValueError: wrong shape or non-finite input (there is no range check).
    """
    data = _leg_data(geometry)
    feet_lcs = _feet_to_lcs(_as_pose(body_pose), _as_feet(feet), data)
    return _angles_lcs(feet_lcs, np.linalg.norm(feet_lcs, axis=1))


def reachable(body_pose: FloatArray, feet: FloatArray, *, geometry: RobotGeometry = DEFAULT_GEOMETRY) -> bool:
    """Whether :func:`inverse_kinematics` with ``check=True`` would succeed.

    Args:
        body_pose: 4x4 ``^G_R T``.
        feet: ``(6, 3)`` foot centres in the GCS.
        geometry: robot dimensions.

    Returns:
        True when every chain length is within its stroke and every U angle within
        ``geometry.u_joint_limit``; False otherwise, including for non-finite input.

    Raises:
        ValueError: only for a wrong shape (a programming error, not an unreachable pose).
    """
    pose = np.asarray(body_pose, dtype=np.float64)
    arr = np.asarray(feet, dtype=np.float64)
    if pose.shape != (4, 4) or arr.shape != (NUM_LEGS, 3):
        raise ValueError(f"need body_pose (4, 4) and feet (6, 3), got {pose.shape} and {arr.shape}")
    if not (np.isfinite(pose).all() and np.isfinite(arr).all()):
        return False
    return not _ik_checked(pose, arr, _leg_data(geometry))[1]
