"""Leg and body kinematics of the six-parallel-legged robot (Chen, Gao & Pan 2017, Eqs 2-6).

Every leg is a 3-DOF parallel mechanism: one UP chain ``c1`` (``U_i1``-prismatic-foot ``S_i1``) and
two UPS chains ``c2``, ``c3``.  Its inputs are the three chain lengths ``l_ij``, its output the foot
centre ``S_i1``.  This module implements, vectorised over the six legs:

* :func:`inverse_kinematics` -- body pose + ground feet -> chain lengths (Eqs 2-3),
* :func:`feet_in_body` -- chain lengths -> feet in the robot frame (Eqs 4 and 6, a quartic per leg),
* :func:`body_pose_from_stance` -- chain lengths + planted feet -> body pose (Eq 5);
  :class:`StanceEstimator` gives the same pose for a stream of ticks, warm-started.

All maths is in the paper's frames (``hexdoor_env/frames.py``): RCS ``X`` right, ``Y`` up, ``Z``
back; the GCS uses the same axis convention.  Poses are 4x4 homogeneous transforms (``^G_R T``),
point sets are ``(n, 3)`` arrays with one point per row (row ``i - 1`` for leg ``i``), SI units.

Notation (the paper's Eq. 6, ``docs/paper.md``): ``p = l_i1 - s`` (distance ``O_iL -> O_iA``),
``rho = sqrt(p^2 + h_S^2)``, ``gamma = atan(h_S / p)``, ``psi = theta_i2 + gamma`` and
``omega = sin(psi)``.  The two UPS length equations are equivalent to::

    g1 = h_U rho sin(psi) + d_U d_S cos(theta_1) - u   = 0   (half their sum)
    g2 = d_U rho cos(psi) sin(theta_1)         - phi  = 0   (a quarter of their difference)

The functions that run every control tick (1 ms) avoid per-leg Python loops: each is a fixed
sequence of numpy operations on ``(6,)`` or ``(6, 4)`` arrays, so their cost is numpy's per-call
overhead (see the timings in ``tests/test_kinematics.py``).  The once-per-step Eq 5 path works on
3-vectors, 3x3 matrices and at most six legs, where even that overhead dominates, so it uses
Python floats (measured after ``mj_step``, which evicts numpy's code and data from the caches:
about a third of the cost of the same steps in numpy).  Where the C kernels are built
(:mod:`hexdoor_env.fastpath`), :func:`inverse_kinematics_batch` and :class:`StanceEstimator` hand
the same arithmetic to them, with bit-identical results; this code stays the reference.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from hexdoor_env import fastpath
from hexdoor_env.geometry import DEFAULT_GEOMETRY, NUM_LEGS, RobotGeometry

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IndexArray = NDArray[np.intp]

__all__ = [
    "KinematicsError",
    "StanceEstimator",
    "body_pose_from_stance",
    "feet_in_body",
    "inverse_kinematics",
    "inverse_kinematics_batch",
    "leg_inverse_kinematics_lcs",
    "reachable",
    "u_angle_candidates",
    "u_angles_from_lengths",
    "u_joint_angles",
]

# Root filter tolerances for the quartic of Eq 6.  The companion-matrix eigenvalues of a simple
# root are accurate to ~1e-14 here; the bounds only admit roots that sit a hair outside [-1, 1]
# or carry rounding noise in their imaginary part.  A spurious root (cos(theta_1) of the wrong
# sign) misses _COS_TOL by ~2|cos(theta_1)|, i.e. by ~1.6 inside the U-joint limit, so the
# bound is no fine balance.
_IMAG_TOL = 1e-7
_UNIT_TOL = 1e-9
_COS_TOL = 1e-6
# Newton steps on the length equations after the eigen-solve.  The start is ~1e-14 off and the
# convergence quadratic, so one step already lands on rounding; the residual check below proves it.
_NEWTON_STEPS = 1
# A polished configuration must reproduce its chain lengths to this (m).
_LENGTH_RESIDUAL_TOL = 1e-9
_TINY = 1e-300  # guards divisions by a zero norm; only degenerate inputs ever reach it
_CHAINS = ("c1", "c2", "c3")


class KinematicsError(ValueError):
    """An unreachable target or an inconsistent set of chain lengths (a :class:`ValueError`)."""


@dataclass(frozen=True)
class _LegData:
    """Per-geometry constants, precomputed once so the 1 kHz calls do no property look-ups."""

    rot: FloatArray  # (6, 3, 3) LCS axes (columns) in the RCS
    trans: FloatArray  # (6, 3) LCS origins (U_i1) in the RCS
    lo: FloatArray  # (6, 3) stroke minima
    hi: FloatArray  # (6, 3) stroke maxima
    fk_min: FloatArray  # (3,) strict lower bounds the quartic needs: l_i1 > s, l_i2, l_i3 > 0
    companion: FloatArray  # (6, 4, 4) companion-matrix template (sub-diagonal ones)
    s: float
    d_u: float
    d_s: float
    h_u: float
    h_s: float
    const: float  # d_U^2 + d_S^2 + h_U^2 + h_S^2
    u_limit: float
    cos_limit: float  # cos(u_joint_limit)
    sin_limit: float  # sin(u_joint_limit)
    k: _Scalars  # the scalars the 1 kHz code combines with arrays

    @functools.cached_property
    def packed(self) -> FloatArray:
        """``rot``, ``trans``, ``lo``, ``hi`` and the scalars in the layout of ``_fastpath.c`` (``LD_*``)."""
        k = self.k
        scalars = (k.s, k.h_u, k.h_s, k.dd, k.minus_2du, k.const, k.cos_limit, k.sin_limit, k.tiny)
        return np.concatenate(
            [
                self.rot.ravel(),
                self.trans.ravel(),
                np.broadcast_to(self.lo, (NUM_LEGS, 3)).ravel(),
                np.broadcast_to(self.hi, (NUM_LEGS, 3)).ravel(),
                np.array([float(v) for v in scalars]),
            ]
        )


class _Scalars(NamedTuple):
    """Scalars of :class:`_LegData` as 0-d arrays.

    numpy combines 0-d arrays with arrays faster than Python floats, which matters on the tiny
    arrays of the 1 kHz path.
    """

    zero: FloatArray
    one: FloatArray
    two: FloatArray
    tiny: FloatArray
    s: FloatArray
    h_u: FloatArray
    h_s: FloatArray
    dd: FloatArray  # d_U d_S
    minus_2du: FloatArray  # -2 d_U
    const: FloatArray
    cos_limit: FloatArray
    sin_limit: FloatArray


_CACHE: dict[int, tuple[RobotGeometry, _LegData]] = {}


def _leg_data(geometry: RobotGeometry) -> _LegData:
    """Constants of ``geometry``, cached by identity (hashing the dataclass costs more than the IK)."""
    entry = _CACHE.get(id(geometry))
    if entry is not None and entry[0] is geometry:
        return entry[1]
    transforms = np.asarray(geometry.leg_transforms, dtype=np.float64)
    companion = np.zeros((NUM_LEGS, 4, 4))
    companion[:, 1, 0] = companion[:, 2, 1] = companion[:, 3, 2] = 1.0
    limit = float(geometry.u_joint_limit)
    data = _LegData(
        rot=np.ascontiguousarray(transforms[:, :3, :3]),
        trans=np.ascontiguousarray(transforms[:, :3, 3]),
        lo=np.asarray(geometry.stroke_min, dtype=np.float64),
        hi=np.asarray(geometry.stroke_max, dtype=np.float64),
        fk_min=np.array([geometry.s, 0.0, 0.0]),
        companion=companion,
        s=float(geometry.s),
        d_u=float(geometry.d_u),
        d_s=float(geometry.d_s),
        h_u=float(geometry.h_u),
        h_s=float(geometry.h_s),
        const=float(geometry.d_u**2 + geometry.d_s**2 + geometry.h_u**2 + geometry.h_s**2),
        u_limit=limit,
        cos_limit=float(np.cos(limit)),
        sin_limit=float(np.sin(limit)),
        k=_Scalars(
            *(
                np.array(value)
                for value in (
                    0.0,
                    1.0,
                    2.0,
                    _TINY,
                    geometry.s,
                    geometry.h_u,
                    geometry.h_s,
                    geometry.d_u * geometry.d_s,
                    -2.0 * geometry.d_u,
                    geometry.d_u**2 + geometry.d_s**2 + geometry.h_u**2 + geometry.h_s**2,
                    np.cos(limit),
                    np.sin(limit),
                )
            )
        ),
    )
    if len(_CACHE) > 64:  # many throw-away geometries (tests, sweeps): do not grow without bound
        _CACHE.clear()
    # The entry keeps ``geometry`` alive, so its id cannot be recycled while it is cached.
    _CACHE[id(geometry)] = (geometry, data)
    return data


# ---------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------
# Inverse kinematics (Eqs 2-3)
# ---------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------
# Forward kinematics of one leg (Eq 6) and of the feet in the body (Eq 4)
# ---------------------------------------------------------------------------
class _Quartic(NamedTuple):
    """Per-leg scalars of Eq 6 and the quartic's roots with the filter's verdict, for ``n`` legs."""

    l1: FloatArray  # (n,)
    p: FloatArray  # (n,) l1 - s
    rho: FloatArray  # (n,)
    u: FloatArray  # (n,)
    phi: FloatArray  # (n,)
    omega: FloatArray  # (n, 4) real parts of the roots, clipped into [-1, 1]
    sin1: FloatArray  # (n, 4) sin(theta_1) of each root, clipped into [-1, 1]
    valid: BoolArray  # (n, 4) roots that pass the filter


def _quartic(lengths: FloatArray, data: _LegData) -> _Quartic:
    """Coefficients, companion-matrix roots and root filter of Eq 6 for ``(n, 3)`` lengths."""
    n = lengths.shape[0]
    l1 = lengths[:, 0]
    l2s = lengths[:, 1] * lengths[:, 1]
    l3s = lengths[:, 2] * lengths[:, 2]
    p = l1 - data.s
    rho2 = p * p + data.h_s * data.h_s
    rho = np.sqrt(rho2)
    dd = data.d_u * data.d_s
    u = 0.5 * (p * p + data.const) - 0.25 * (l2s + l3s)
    phi = 0.25 * (l2s - l3s)
    w = u * u - dd * dd
    hr = data.h_u * rho
    inv_hr2 = 1.0 / (hr * hr)
    # omega^4 + a omega^3 + b omega^2 - a omega + c with
    # a = -2u/(h_U rho), b = w/(h_U rho)^2 - 1, c = -(phi^2 d_S^2 + w rho^2)/(h_U^2 rho^4):
    # the companion matrix's first row is (-a, -b, a, -c); one batched eigen-solve for all legs.
    comp = data.companion[:n].copy() if n <= NUM_LEGS else np.tile(data.companion[:1], (n, 1, 1))
    a_neg = 2.0 * u / hr
    comp[:, 0, 0] = a_neg
    comp[:, 0, 1] = 1.0 - w * inv_hr2
    comp[:, 0, 2] = -a_neg
    comp[:, 0, 3] = (phi * phi * (data.d_s * data.d_s) / rho2 + w) * inv_hr2
    roots = np.linalg.eigvals(comp)  # (n, 4) complex

    re = np.asarray(roots.real, dtype=np.float64)
    abs_re = np.abs(re)
    omega = _unit_clip(re)
    # The arcsin form takes cos(psi) = +sqrt(1 - omega^2), i.e. |theta_2 + gamma| <= 90 deg.
    cos_psi = np.sqrt(1.0 - omega * omega)
    sin1 = phi[:, None] / np.maximum((data.d_u * rho)[:, None] * cos_psi, _TINY)
    sin1_ok = np.abs(sin1) <= 1.0 + _UNIT_TOL
    sin1 = _unit_clip(sin1)
    # Squaring lost the sign of cos(theta_1): the true root has (u - h_U rho omega)/(d_U d_S) equal to
    # +sqrt(1 - sin^2 theta_1); a root with the opposite sign is the |theta_1| > 90 deg mirror.
    cos1_u = (u[:, None] - hr[:, None] * omega) * (1.0 / dd)
    valid = (
        (np.abs(roots.imag) <= _IMAG_TOL * (1.0 + abs_re))
        & (abs_re <= 1.0 + _UNIT_TOL)
        & sin1_ok
        & (np.abs(cos1_u - np.sqrt(1.0 - sin1 * sin1)) <= _COS_TOL)
    )
    return _Quartic(l1, p, rho, u, phi, omega, sin1, valid)


def _candidate_angles(q: _Quartic, data: _LegData) -> FloatArray:
    """``(n, 4, 2)`` unpolished ``(theta_1, theta_2)`` of every root."""
    angles = np.empty((*q.omega.shape, 2))
    angles[..., 0] = np.arcsin(q.sin1)
    angles[..., 1] = np.arcsin(q.omega) - np.arctan2(data.h_s, q.p)[:, None]
    return angles


def _fk_rows(
    lengths: FloatArray,
    leg_idx: IndexArray,
    data: _LegData,
    previous: FloatArray | None,
) -> tuple[FloatArray, FloatArray]:
    """U angles ``(n, 2)`` and RCS feet ``(n, 3)`` of the legs ``leg_idx`` (0-based) from their lengths."""
    q = _quartic(lengths, data)
    n = lengths.shape[0]
    rows = np.arange(n)
    count = q.valid.sum(axis=1)
    if (count == 1).all():
        # The usual case (exactly one admissible root per leg): nothing to rank.
        best = np.argmax(q.valid, axis=1)
    else:
        if (count == 0).any():
            leg = int(np.argmin(count))
            raise KinematicsError(
                f"leg {leg_idx[leg] + 1}: chain lengths {np.round(lengths[leg], 6).tolist()} m are "
                "inconsistent (no real root of the Eq 6 quartic gives a valid U-joint configuration)"
            )
        ref = np.zeros((n, 1, 2)) if previous is None else previous[:, None, :]
        dist = np.sum((_candidate_angles(q, data) - ref) ** 2, axis=2)
        best = np.argmin(np.where(q.valid, dist, np.inf), axis=1)

    omega = q.omega[rows, best]
    th1 = np.arcsin(q.sin1[rows, best])
    psi = np.arcsin(omega)
    # Newton on (theta_1, psi) for g1 = h_U rho sin(psi) + d_U d_S cos(theta_1) - u and
    # g2 = d_U rho cos(psi) sin(theta_1) - phi, the original length equations.  Near the workspace
    # the Jacobian's determinant is about -h_U d_U rho^2 cos^2(psi), far from zero.
    hr = data.h_u * q.rho
    dr = data.d_u * q.rho
    dd = data.d_u * data.d_s
    s1, c1 = np.sin(th1), np.cos(th1)
    sp, cp = np.sin(psi), np.cos(psi)
    for _ in range(_NEWTON_STEPS):
        g1 = hr * sp + dd * c1 - q.u
        g2 = dr * cp * s1 - q.phi
        j00 = -dd * s1
        j01 = hr * cp
        j10 = dr * cp * c1
        j11 = -dr * sp * s1
        inv_det = 1.0 / (j00 * j11 - j01 * j10)
        th1 = th1 - (j11 * g1 - j01 * g2) * inv_det
        psi = psi - (j00 * g2 - j10 * g1) * inv_det
        s1, c1 = np.sin(th1), np.cos(th1)
        sp, cp = np.sin(psi), np.cos(psi)

    # Residual of the length equations at the final point: l_2^2 - l_2m^2 = 2(g2 - g1) and
    # l_3^2 - l_3m^2 = -2(g1 + g2), so the length errors are |g2 - g1| / l_2 and |g1 + g2| / l_3.
    # (l_i1 is exact by construction.)  Only lengths far outside the workspace can fail this.
    g1 = hr * sp + dd * c1 - q.u
    g2 = dr * cp * s1 - q.phi
    err = np.maximum(np.abs(g2 - g1) / lengths[:, 1], np.abs(g1 + g2) / lengths[:, 2])
    if not (err <= _LENGTH_RESIDUAL_TOL).all():
        leg = int(np.argmax(np.where(err <= _LENGTH_RESIDUAL_TOL, 0.0, np.inf)))
        raise KinematicsError(
            f"leg {leg_idx[leg] + 1}: chain lengths {np.round(lengths[leg], 6).tolist()} m are "
            f"inconsistent (the best configuration misses them by {err[leg]:.3g} m)"
        )

    # theta_2 = psi - gamma with cos(gamma) = p / rho, sin(gamma) = h_S / rho.
    inv_rho = 1.0 / q.rho
    c2 = (cp * q.p + sp * data.h_s) * inv_rho
    s2 = (sp * q.p - cp * data.h_s) * inv_rho
    angles = np.empty((n, 2))
    angles[:, 0] = th1
    angles[:, 1] = psi - np.arctan2(data.h_s, q.p)
    # Eq 4: ^iL S_i1 = ^iL_iA R ^iA S_i1 + ^iL O_iA = l_i1 * (c1 c2, s2, -s1 c2).
    feet_lcs = np.empty((n, 3))
    feet_lcs[:, 0] = q.l1 * c1 * c2
    feet_lcs[:, 1] = q.l1 * s2
    feet_lcs[:, 2] = -q.l1 * s1 * c2
    feet_rcs = np.matmul(data.rot[leg_idx], feet_lcs[:, :, None])[:, :, 0] + data.trans[leg_idx]
    return angles, feet_rcs


def u_angle_candidates(
    lengths: FloatArray, *, geometry: RobotGeometry = DEFAULT_GEOMETRY
) -> tuple[FloatArray, BoolArray]:
    """All four quartic roots of Eq 6 as U-angle candidates, with the root filter's verdict.

    For diagnostics and tests; :func:`u_angles_from_lengths` is the one to use.

    Args:
        lengths: ``(6, 3)`` chain lengths.
        geometry: robot dimensions.

    Returns:
        ``(angles, valid)``: ``(6, 4, 2)`` unpolished ``(theta_i1, theta_i2)`` of each root (clipped
        into range, meaningless where not valid) and the ``(6, 4)`` mask of the roots that pass
        the filter described in :func:`feet_in_body`.
    """
    data = _leg_data(geometry)
    q = _quartic(_as_lengths(lengths, data), data)
    return _candidate_angles(q, data), q.valid


def u_angles_from_lengths(
    lengths: FloatArray,
    *,
    geometry: RobotGeometry = DEFAULT_GEOMETRY,
    previous: FloatArray | None = None,
) -> FloatArray:
    """U-joint angles ``(theta_i1, theta_i2)`` of the six legs from their chain lengths (Eq 6).

    See :func:`feet_in_body` for the root choice.

    Args:
        lengths: ``(6, 3)`` chain lengths ``l_ij`` (m).
        geometry: robot dimensions.
        previous: optional ``(6, 2)`` U angles of the previous tick, used to pick among several roots.

    Returns:
        ``(6, 2)`` angles in rad.

    Raises:
        ValueError: non-finite or malformed input, or lengths no leg configuration can produce.
    """
    data = _leg_data(geometry)
    arr = _as_lengths(lengths, data)
    return _fk_rows(arr, np.arange(NUM_LEGS), data, _as_previous(previous))[0]


def feet_in_body(
    lengths: FloatArray,
    *,
    geometry: RobotGeometry = DEFAULT_GEOMETRY,
    previous: FloatArray | None = None,
) -> FloatArray:
    """Foot centres ``^R S_i1`` in the RCS from the chain lengths (Eqs 4 and 6).

    Per leg, Eq 6 gives ``omega = sin(theta_i2 + gamma)`` as a root of
    ``omega^4 + a omega^3 + b omega^2 - a omega + c = 0``, solved for all legs at once as the
    eigenvalues of six 4x4 companion matrices.  Then
    ``theta_i2 = arcsin(omega) - atan(h_S / (l_i1 - s))`` and
    ``theta_i1 = arcsin(phi / (d_U [(l_i1 - s) cos theta_i2 - h_S sin theta_i2]))``; the foot is
    ``l_i1 (c1 c2, s2, -s1 c2)`` in the LCS, mapped into the RCS with ``^R_iL T``.

    Root choice (the paper is silent): a root is kept when it is real (``|imag| <= 1e-7``), has
    ``|omega| <= 1`` and gives ``|sin theta_i1| <= 1``, and when
    ``cos theta_i1 = (u - h_U rho omega) / (d_U d_S)`` equals ``+sqrt(1 - sin^2 theta_i1)`` to 1e-6:
    the squaring that produced the quartic lost the sign of ``cos theta_i1``, and a root of the
    wrong sign is the ``|theta_i1| > 90 deg`` mirror.  The arcsin forms themselves assume
    ``|theta_i1| <= 90 deg`` and ``|theta_i2 + gamma| <= 90 deg``.  If several roots survive (with
    the default geometry this happens only near ``|theta_i1| = 90 deg``, far outside the U-joint
    range), the one nearest ``previous`` (Euclidean distance in ``(theta_i1, theta_i2)``) is taken,
    else the one nearest ``(0, 0)``, the home stance.  The chosen root is polished with one Newton
    step on the two UPS length equations; the polished configuration must reproduce the lengths
    to 1e-9 m (in practice ~1e-16 m) or the call raises.

    Args:
        lengths: ``(6, 3)`` chain lengths ``l_ij`` (m), columns c1, c2, c3.
        geometry: robot dimensions.
        previous: optional ``(6, 2)`` U angles ``(theta_i1, theta_i2)`` of the previous tick, to stay
            on one assembly branch when several roots are admissible.

    Returns:
        ``(6, 3)`` foot centres in the RCS (m).

    Raises:
        ValueError: non-finite or malformed input; a :class:`KinematicsError` naming the leg for
            ``l_i1 <= s`` or for lengths that no configuration of that leg can produce.
    """
    data = _leg_data(geometry)
    arr = _as_lengths(lengths, data)
    return _fk_rows(arr, np.arange(NUM_LEGS), data, _as_previous(previous))[1]


# ---------------------------------------------------------------------------
# Body pose from the stance legs (Eq 5)
# ---------------------------------------------------------------------------
# The fit below works on 3-vectors and 3x3 matrices, in Python floats: numpy's per-call overhead
# would be the whole cost.  Points are (x, y, z) tuples, matrices 9-tuples in row-major order.
Vec3 = tuple[float, float, float]
Mat3 = tuple[float, float, float, float, float, float, float, float, float]

_FLIP_LAST = np.array([1.0, 1.0, -1.0])
# Newton's iterations for a rotation (_polar_rotation, _rotation_near): at most this many steps,
# a last step this small (the error then is ~1e-17), and a determinant clearly positive (a
# rotation's is 1).
_ROTATION_MAX_STEPS = 6
_ROTATION_STEP_TOL = 1e-8
_POLAR_MIN_DET = 0.5


def _det3(m: FloatArray) -> float:
    """Determinant of a 3x3 matrix in Python floats (``np.linalg.det`` costs ~7 us on a 3x3)."""
    (a, b, c), (d, e, f), (g, h, i) = m.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def _nearest_rotation(m: FloatArray) -> FloatArray:
    """The rotation nearest to ``m`` in the Frobenius norm (SVD polar factor with det = +1)."""
    u_mat, _, vt = np.linalg.svd(m)
    rot = np.asarray(u_mat @ vt, dtype=np.float64)
    # The sign must come from U V^T itself (+-1), not from det(m): the Kabsch matrix of feet on
    # flat ground has rank 2, so det(m) is rounding noise.
    if _det3(rot) >= 0.0:
        return rot
    return np.asarray((u_mat * _FLIP_LAST) @ vt, dtype=np.float64)


def _nearest_rotation3(m: Mat3) -> Mat3:
    """:func:`_nearest_rotation` for a 9-tuple."""
    x0, x1, x2, x3, x4, x5, x6, x7, x8 = _nearest_rotation(np.array(m).reshape(3, 3)).ravel().tolist()
    return x0, x1, x2, x3, x4, x5, x6, x7, x8


def _polar_rotation(m: Mat3) -> Mat3:
    """:func:`_nearest_rotation` of a matrix that is nearly a rotation already.

    Newton's iteration for the polar factor, ``X <- (X + X^-T) / 2``, converges quadratically
    from such a matrix to the same rotation as the SVD (the orthogonal polar factor of a matrix
    with det > 0) in a few steps, where ``np.linalg.svd`` costs tens of microseconds of
    overhead.  Anything else (a reflection, a matrix far from orthogonal, no convergence) goes
    to the SVD.
    """
    x0, x1, x2, x3, x4, x5, x6, x7, x8 = m
    for _ in range(_ROTATION_MAX_STEPS):
        # Cofactors: X^-T = cof(X) / det(X).
        c0, c1, c2 = x4 * x8 - x5 * x7, x5 * x6 - x3 * x8, x3 * x7 - x4 * x6
        c3, c4, c5 = x2 * x7 - x1 * x8, x0 * x8 - x2 * x6, x1 * x6 - x0 * x7
        c6, c7, c8 = x1 * x5 - x2 * x4, x2 * x3 - x0 * x5, x0 * x4 - x1 * x3
        det = x0 * c0 + x1 * c1 + x2 * c2
        if not det > _POLAR_MIN_DET:  # also NaN
            break
        h = 0.5 / det
        d0, d1, d2 = h * c0 - 0.5 * x0, h * c1 - 0.5 * x1, h * c2 - 0.5 * x2  # the step
        d3, d4, d5 = h * c3 - 0.5 * x3, h * c4 - 0.5 * x4, h * c5 - 0.5 * x5
        d6, d7, d8 = h * c6 - 0.5 * x6, h * c7 - 0.5 * x7, h * c8 - 0.5 * x8
        x0, x1, x2 = x0 + d0, x1 + d1, x2 + d2
        x3, x4, x5 = x3 + d3, x4 + d4, x5 + d5
        x6, x7, x8 = x6 + d6, x7 + d7, x8 + d8
        # The error after a step is about half the square of the step.
        step = max(abs(d0), abs(d1), abs(d2), abs(d3), abs(d4), abs(d5), abs(d6), abs(d7), abs(d8))
        if step <= _ROTATION_STEP_TOL:
            return x0, x1, x2, x3, x4, x5, x6, x7, x8
    return _nearest_rotation3(m)


def _rotation_near(m: Mat3, guess: Mat3) -> Mat3 | None:
    """:func:`_nearest_rotation` of ``m`` by Newton steps on SO(3) from the rotation ``guess``.

    The nearest rotation maximises ``f(R) = tr(R^T m)``.  With ``A = R^T m``, ``f(R Exp(d))`` is
    ``tr(A) + w.d - d^T (tr(A) I - S) d / 2 + ...`` (``S`` the symmetric part of ``A``, ``w`` the
    axial vector of its skew part), so the Newton step is ``d = (tr(A) I - S)^-1 w``, applied as
    a Cayley rotation.  Where the Hessian ``tr(A) I - S`` is positive definite the point is the
    global maximum (no other critical point of ``f`` is a local maximum), so a converged result
    equals the SVD's.  Unlike the polar iteration this needs no inverse of ``m``: the Kabsch
    matrix of feet on flat ground has rank 2.  Returns None when it does not converge.
    """
    h00, h01, h02, h10, h11, h12, h20, h21, h22 = m
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = guess
    for _ in range(_ROTATION_MAX_STEPS):
        # A = R^T m
        a00 = r00 * h00 + r10 * h10 + r20 * h20
        a01 = r00 * h01 + r10 * h11 + r20 * h21
        a02 = r00 * h02 + r10 * h12 + r20 * h22
        a10 = r01 * h00 + r11 * h10 + r21 * h20
        a11 = r01 * h01 + r11 * h11 + r21 * h21
        a12 = r01 * h02 + r11 * h12 + r21 * h22
        a20 = r02 * h00 + r12 * h10 + r22 * h20
        a21 = r02 * h01 + r12 * h11 + r22 * h21
        a22 = r02 * h02 + r12 * h12 + r22 * h22
        w0, w1, w2 = a21 - a12, a02 - a20, a10 - a01
        # The Hessian K = tr(A) I - S, its cofactors and determinant.
        k00, k11, k22 = a11 + a22, a00 + a22, a00 + a11
        k01, k02, k12 = -0.5 * (a01 + a10), -0.5 * (a02 + a20), -0.5 * (a12 + a21)
        c00, c11, c22 = k11 * k22 - k12 * k12, k00 * k22 - k02 * k02, k00 * k11 - k01 * k01
        c01, c02, c12 = k02 * k12 - k01 * k22, k01 * k12 - k02 * k11, k01 * k02 - k00 * k12
        det = k00 * c00 + k01 * c01 + k02 * c02
        if not (k00 > 0.0 and c22 > 0.0 and det > 0.0):  # not positive definite (or NaN)
            return None
        inv = 0.5 / det  # the step d = K^-1 w, halved for the Cayley form: v = d / 2
        vx = (c00 * w0 + c01 * w1 + c02 * w2) * inv
        vy = (c01 * w0 + c11 * w1 + c12 * w2) * inv
        vz = (c02 * w0 + c12 * w1 + c22 * w2) * inv
        # Cayley: E = I + 2 ([v]x + [v]x^2) / (1 + |v|^2), a rotation by ~|d| about d.
        ss = vx * vx + vy * vy + vz * vz
        f = 2.0 / (1.0 + ss)
        xy, xz, yz = vx * vy, vx * vz, vy * vz
        e00, e11, e22 = 1.0 + f * (vx * vx - ss), 1.0 + f * (vy * vy - ss), 1.0 + f * (vz * vz - ss)
        e01, e10 = f * (xy - vz), f * (xy + vz)
        e02, e20 = f * (xz + vy), f * (xz - vy)
        e12, e21 = f * (yz - vx), f * (yz + vx)
        # R <- R E, row by row
        r00, r01, r02 = (
            r00 * e00 + r01 * e10 + r02 * e20,
            r00 * e01 + r01 * e11 + r02 * e21,
            r00 * e02 + r01 * e12 + r02 * e22,
        )
        r10, r11, r12 = (
            r10 * e00 + r11 * e10 + r12 * e20,
            r10 * e01 + r11 * e11 + r12 * e21,
            r10 * e02 + r11 * e12 + r12 * e22,
        )
        r20, r21, r22 = (
            r20 * e00 + r21 * e10 + r22 * e20,
            r20 * e01 + r21 * e11 + r22 * e21,
            r20 * e02 + r21 * e12 + r22 * e22,
        )
        # The error after a step is about the square of the step (|d| = 2 |v|).
        if max(abs(vx), abs(vy), abs(vz)) <= 0.5 * _ROTATION_STEP_TOL:
            return r00, r01, r02, r10, r11, r12, r20, r21, r22
    return None


def _pose_matrix(rot: Mat3, origin: Vec3) -> FloatArray:
    """The 4x4 ``^G_R T`` of a rotation and an origin."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    x, y, z = origin
    return np.array([[r00, r01, r02, x], [r10, r11, r12, y], [r20, r21, r22, z], [0.0, 0.0, 0.0, 1.0]])


class _TriFrame(NamedTuple):
    """The frame of three sphere centres: the part of trilateration that needs no radii."""

    p1: Vec3
    ex: Vec3
    ey: Vec3
    ez: Vec3
    d: float  # |p2 - p1|
    i: float  # (p3 - p1) along ex
    j: float  # (p3 - p1) along ey
    sign: float  # +1 or -1: the side of the plane the body is on (+Y_G)


def _trilateration_frame(points: list[Vec3]) -> _TriFrame:
    """Frame of :func:`_trilaterate`, from the three sphere centres."""
    (x1, y1, z1), (x2, y2, z2), (x3, y3, z3) = points
    ex = (x2 - x1, y2 - y1, z2 - z1)
    d = math.sqrt(ex[0] ** 2 + ex[1] ** 2 + ex[2] ** 2)
    ex = (ex[0] / d, ex[1] / d, ex[2] / d)
    v = (x3 - x1, y3 - y1, z3 - z1)
    i = ex[0] * v[0] + ex[1] * v[1] + ex[2] * v[2]
    ey = (v[0] - i * ex[0], v[1] - i * ex[1], v[2] - i * ex[2])
    j = math.sqrt(ey[0] ** 2 + ey[1] ** 2 + ey[2] ** 2)
    ey = (ey[0] / j, ey[1] / j, ey[2] / j)
    ez = (ex[1] * ey[2] - ex[2] * ey[1], ex[2] * ey[0] - ex[0] * ey[2], ex[0] * ey[1] - ex[1] * ey[0])
    # Eq 5 has two mirror solutions; the body stands above its feet (docs/paper.md, decision 9).
    sign = -1.0 if ez[1] < 0.0 else 1.0
    return _TriFrame((x1, y1, z1), ex, ey, ez, d, i, j, sign)


def _trilaterate(frame: _TriFrame, body_pts: list[Vec3]) -> Vec3:
    """The point at distances ``|body_pts[k]|`` from the centres of ``frame``, on the body's side."""
    r1s, r2s, r3s = (x * x + y * y + z * z for x, y, z in body_pts)
    d, i, j = frame.d, frame.i, frame.j
    x = (r1s - r2s + d * d) / (2.0 * d)
    y = (r1s - r3s + i * i + j * j) / (2.0 * j) - i * x / j
    # Noisy lengths can make the spheres miss each other slightly: then take the closest point (z = 0).
    z = frame.sign * math.sqrt(max(r1s - x * x - y * y, 0.0))
    (x1, y1, z1), ex, ey, ez = frame.p1, frame.ex, frame.ey, frame.ez
    return (
        x1 + x * ex[0] + y * ey[0] + z * ez[0],
        y1 + x * ex[1] + y * ey[1] + z * ez[1],
        z1 + x * ex[2] + y * ey[2] + z * ez[2],
    )


def _collinear(points: FloatArray) -> bool:
    """Whether the points lie on one line (to 1e-6 of their spread), so Eq 5 has no unique answer."""
    rel = points - points[0]
    far = rel[np.argmax(np.einsum("ij,ij->i", rel, rel))]
    span2 = float(far @ far)
    if span2 == 0.0:
        return True
    off = rel - np.outer(rel @ far / span2, far)
    return float(np.einsum("ij,ij->i", off, off).max()) <= 1e-12 * span2


def _points_to_matrix(body_pts: list[Vec3], ground_pts: list[Vec3], origin: Vec3) -> Mat3:
    """``[^G S_i - ^G O_R][^R S_i]^-1`` with the three points as the columns (by the adjugate)."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = body_pts  # B, a row per point
    # The adjugate of B (its cofactors, transposed): B^-1 = c / det(B).
    c00, c01, c02 = a11 * a22 - a12 * a21, a02 * a21 - a01 * a22, a01 * a12 - a02 * a11
    c10, c11, c12 = a12 * a20 - a10 * a22, a00 * a22 - a02 * a20, a02 * a10 - a00 * a12
    c20, c21, c22 = a10 * a21 - a11 * a20, a01 * a20 - a00 * a21, a00 * a11 - a01 * a10
    inv_det = 1.0 / (a00 * c00 + a01 * c10 + a02 * c20)
    ox, oy, oz = origin
    (g00, g01, g02), (g10, g11, g12), (g20, g21, g22) = (
        (x - ox, y - oy, z - oz) for x, y, z in ground_pts
    )  # G, a row per point
    # M = G^T B^-T = (B^-1 G)^T
    return (
        (c00 * g00 + c01 * g10 + c02 * g20) * inv_det,
        (c10 * g00 + c11 * g10 + c12 * g20) * inv_det,
        (c20 * g00 + c21 * g10 + c22 * g20) * inv_det,
        (c00 * g01 + c01 * g11 + c02 * g21) * inv_det,
        (c10 * g01 + c11 * g11 + c12 * g21) * inv_det,
        (c20 * g01 + c21 * g11 + c22 * g21) * inv_det,
        (c00 * g02 + c01 * g12 + c02 * g22) * inv_det,
        (c10 * g02 + c11 * g12 + c12 * g22) * inv_det,
        (c20 * g02 + c21 * g12 + c22 * g22) * inv_det,
    )


def _mean_point(points: list[Vec3]) -> Vec3:
    """The mean of the points, summed left to right.

    Not ``sum()``: from Python 3.12 on it compensates its rounding, and the C kernel
    (``_fastpath.c``) and every Python version must add the same way.
    """
    sx = sy = sz = 0.0
    for x, y, z in points:
        sx, sy, sz = sx + x, sy + y, sz + z
    n = len(points)
    return sx / n, sy / n, sz / n


class _GroundFit:
    """Eq 5's fit of the body to ``n >= 3`` planted feet, in Python floats.

    Everything that needs only the feet is computed once (a foothold set stays put for many
    ticks).  With three feet: trilaterate the body origin (on the +Y_G side of the feet plane), then the
    nearest rotation to ``[^G S_i - ^G O_R][^R S_i]^-1``; with more: least-squares rigid fit
    (Kabsch) of ``^R S_i -> ^G S_i``.
    """

    def __init__(self, ground: FloatArray) -> None:
        self.n = len(ground)
        self.ground: list[Vec3] = [(x, y, z) for x, y, z in ground.tolist()]
        if self.n > 3:
            cx, cy, cz = _mean_point(self.ground)
            self.centroid = (cx, cy, cz)
            self.centred = [(x - cx, y - cy, z - cz) for x, y, z in self.ground]
            packed = [float(self.n), *self.centroid, *(v for p in self.centred for v in p)]
        else:
            self.frame = f = _trilateration_frame(self.ground)
            packed = [3.0, *f.p1, *f.ex, *f.ey, *f.ez, f.d, f.i, f.j, f.sign]
            packed += [v for p in self.ground for v in p]
        #: The fit in the layout of ``_fastpath.c`` (its ``GF_*`` offsets).
        self.packed = np.array(packed)

    def solve(self, body_pts: list[Vec3], guess: Mat3 | None = None) -> tuple[Mat3, Vec3]:
        """``^G_R R`` and ``^G O_R`` from the feet in the body frame (in the order of ``ground``).

        ``guess``, a rotation near the answer (the previous tick's), lets the fit skip the SVD;
        the result is the same to rounding.
        """
        if self.n > 3:
            return self._kabsch(body_pts, guess)
        origin = _trilaterate(self.frame, body_pts)
        # A rotation but for the length noise, so the polar iteration converges in a few steps.
        return _polar_rotation(_points_to_matrix(body_pts, self.ground, origin)), origin

    def _kabsch(self, body_pts: list[Vec3], guess: Mat3 | None) -> tuple[Mat3, Vec3]:
        bx, by, bz = _mean_point(body_pts)
        # The cross-covariance sum_i (g_i - g)(b_i - b)^T.
        h00 = h01 = h02 = h10 = h11 = h12 = h20 = h21 = h22 = 0.0
        for (gx, gy, gz), (x, y, z) in zip(self.centred, body_pts, strict=True):
            x, y, z = x - bx, y - by, z - bz
            h00, h01, h02 = h00 + gx * x, h01 + gx * y, h02 + gx * z
            h10, h11, h12 = h10 + gy * x, h11 + gy * y, h12 + gy * z
            h20, h21, h22 = h20 + gz * x, h21 + gz * y, h22 + gz * z
        cov = (h00, h01, h02, h10, h11, h12, h20, h21, h22)
        rot = _rotation_near(cov, guess) if guess is not None else None
        if rot is None:
            rot = _nearest_rotation3(cov)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
        cx, cy, cz = self.centroid
        origin = (
            cx - (r00 * bx + r01 * by + r02 * bz),
            cy - (r10 * bx + r11 * by + r12 * bz),
            cz - (r20 * bx + r21 * by + r22 * bz),
        )
        return rot, origin


def _stance_index(legs: Sequence[int]) -> tuple[list[int], IndexArray]:
    """Validated 1-based stance leg numbers and their 0-based row indices."""
    try:
        leg_list = [int(leg) for leg in legs]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"legs must be a sequence of leg numbers 1..6, got {legs!r}") from exc
    if any(not 1 <= leg <= NUM_LEGS for leg in leg_list):
        raise ValueError(f"legs must be numbers 1..6, got {leg_list}")
    if len(set(leg_list)) != len(leg_list):
        raise ValueError(f"legs must be distinct, got {leg_list}")
    if len(leg_list) < 3:
        raise ValueError(f"need at least 3 stance legs to fix the body pose, got {leg_list}")
    return leg_list, np.asarray(leg_list, dtype=np.intp) - 1


def _stance_arrays(lengths: FloatArray, feet: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``lengths`` and ``feet`` as float arrays, both of shape ``(6, 3)``."""
    len_all = np.asarray(lengths, dtype=np.float64)
    feet_all = np.asarray(feet, dtype=np.float64)
    if len_all.shape != (NUM_LEGS, 3):
        raise ValueError(f"lengths must have shape (6, 3), got {len_all.shape}")
    if feet_all.shape != (NUM_LEGS, 3):
        raise ValueError(f"feet must have shape (6, 3), got {feet_all.shape}")
    return len_all, feet_all


def _stance_ground(feet_all: FloatArray, idx: IndexArray, leg_list: list[int]) -> FloatArray:
    """The planted feet of the stance legs, checked finite and not collinear."""
    ground = feet_all[idx]
    if not np.isfinite(ground).all():
        raise ValueError(f"feet of stance legs {leg_list} contain non-finite values: {ground.tolist()}")
    if _collinear(ground):
        raise ValueError(f"the feet of legs {leg_list} are collinear; the body pose is not determined")
    return ground


def body_pose_from_stance(
    lengths: FloatArray,
    feet: FloatArray,
    legs: Sequence[int] = (1, 3, 5),
    *,
    geometry: RobotGeometry = DEFAULT_GEOMETRY,
    previous: FloatArray | None = None,
) -> FloatArray:
    """Body pose ``^G_R T`` from the chain lengths of the stance legs and their planted feet (Eq 5).

    With exactly three legs this is the paper's method: the feet in the body frame ``^R S_i`` come
    from :func:`feet_in_body`; the body origin is trilaterated from the spheres
    ``|^G S_i - ^G O_R| = |^R S_i|`` and taken on the +Y_G side of the plane through the three feet
    (the body above its feet; the other intersection is its mirror image); then
    ``^G_R R = [^G S_i - ^G O_R][^R S_i]^-1`` is replaced by its nearest rotation (SVD), so noisy
    lengths still give a proper rotation.  With four or more legs a least-squares rigid fit
    (Kabsch/SVD) of ``^R S_i -> ^G S_i`` is used instead, which averages the noise of all legs.

    This is the reference implementation; :class:`StanceEstimator` gives the same pose (to
    ~1e-15) for a stream of ticks at a fraction of the cost.

    Args:
        lengths: ``(6, 3)`` chain lengths; only the rows of ``legs`` are used (the others may hold
            anything, NaN included).
        feet: ``(6, 3)`` foot centres in the GCS; only the rows of ``legs`` are used.
        legs: 1-based numbers of the stance legs: at least three, distinct, feet not collinear.
        geometry: robot dimensions.
        previous: optional ``(6, 2)`` previous U angles for the root choice (see :func:`feet_in_body`).

    Returns:
        4x4 ``^G_R T``.

    Raises:
        ValueError: invalid ``legs``, collinear feet, non-finite input or inconsistent lengths.
    """
    leg_list, idx = _stance_index(legs)
    data = _leg_data(geometry)
    len_all, feet_all = _stance_arrays(lengths, feet)
    len_rows = _as_lengths(len_all[idx], data, idx)
    ground = _stance_ground(feet_all, idx, leg_list)
    prev = _as_previous(previous)
    _, body = _fk_rows(len_rows, idx, data, None if prev is None else prev[idx])
    return _pose_matrix(*_GroundFit(ground).solve([(x, y, z) for x, y, z in body.tolist()]))


# ---------------------------------------------------------------------------
# Eq 5 tick after tick: warm-started leg forward kinematics
# ---------------------------------------------------------------------------
# Newton on omega = sin(psi) for the stance legs, started from the previous call's omega.  The
# body moves a few millimetres per call, so a leg's angles move ~1e-3 rad and two or three steps
# land on rounding (quadratic convergence: 1e-3 -> 1e-6 -> 1e-12 -> rounding).
_WARM_MAX_STEPS = 6
# Between two env steps the first Newton step is never below _WARM_STEP_TOL (the legs move
# ~1e-3 rad), so its convergence test is skipped.
_WARM_MIN_STEPS = 2
# A step this small leaves an error of about its square: ~1e-16.
_WARM_STEP_TOL = 1e-8
# |g1| at the accepted point (m^2; g2 vanishes by construction); the length error is ~7 |g1|.
_WARM_RESIDUAL_TOL = 1e-14
# Warm results are trusted only this far (rad) beyond the U-joint limit, well inside the region
# where Eq 6 has a single admissible root (the second one sits near |theta_1| = 90 deg).
_WARM_ANGLE_MARGIN = 0.2


class _Stance(NamedTuple):
    """A validated set of stance legs and what the warm solve needs of them."""

    legs: list[int]
    idx: IndexArray  # 0-based rows
    rows: list[int]  # the same, as Python ints
    frames: list[tuple[float, ...]]  # per leg: its LCS axes (row-major 3x3) and origin in the RCS
    row_tuple: tuple[int, ...]  # ``rows`` for the C kernel
    packed_frames: FloatArray  # ``frames`` for the C kernel, (n, 12)


class _WarmConstants(NamedTuple):
    """The geometry scalars of the warm solve, as Python floats."""

    s: float
    h_s: float
    h_s2: float
    half_const: float  # (d_U^2 + d_S^2 + h_U^2 + h_S^2) / 2
    a_per_rho: float  # h_U / (d_U d_S)
    inv_dd: float  # 1 / (d_U d_S)
    quarter_inv_du: float  # 1 / (4 d_U)
    c_min: float  # cos(theta_1) and cos(theta_2) bound of the trusted region
    residual_tol: float  # on g1 / (d_U d_S)


def _warm_constants(data: _LegData) -> _WarmConstants:
    dd = data.d_u * data.d_s
    return _WarmConstants(
        s=data.s,
        h_s=data.h_s,
        h_s2=data.h_s * data.h_s,
        half_const=0.5 * data.const,
        a_per_rho=data.h_u / dd,
        inv_dd=1.0 / dd,
        quarter_inv_du=0.25 / data.d_u,
        c_min=math.cos(min(data.u_limit + _WARM_ANGLE_MARGIN, 0.5 * math.pi)),
        residual_tol=_WARM_RESIDUAL_TOL / dd,
    )


def _warm_leg(
    l1: float, l2: float, l3: float, omega: float, k: _WarmConstants
) -> tuple[float, float, float, float] | None:
    """One leg's Eqs 4 and 6 by Newton from ``omega = sin(psi)`` near the solution.

    With ``cos(psi) = +sqrt(1 - omega^2)`` and ``|theta_1| < 90 deg`` (the branch the quartic's
    root filter keeps), g2 = 0 gives ``sin(theta_1) = e / cos(psi)`` with ``e = phi / (d_U rho)``,
    and g1 / (d_U d_S) becomes one equation in ``omega``: ``G = a omega + cos(theta_1) - b`` with
    ``a = h_U rho / (d_U d_S)``, ``b = u / (d_U d_S)``, ``cos^2(theta_1) = 1 - e^2 / (1 - omega^2)``
    and ``G' = a - sin^2(theta_1) omega / (cos(theta_1) (1 - omega^2))``.

    Python floats: the solve runs once per env step on at most six legs, where numpy's per-call
    overhead, paid some seventy times, cost three times as much (measured after ``mj_step``).

    Returns the foot ``(x, y, z)`` in the leg's LCS and the solved ``omega``, or None where the
    result is not trusted (no convergence, lengths not reproduced, outside the single-root
    region, or arithmetic out of its domain).
    """
    p = l1 - k.s
    p2 = p * p
    rho = math.sqrt(p2 + k.h_s2)
    l2s, l3s = l2 * l2, l3 * l3
    a = k.a_per_rho * rho
    b = (0.5 * p2 + k.half_const - 0.25 * (l2s + l3s)) * k.inv_dd
    e = (l2s - l3s) * k.quarter_inv_du / rho
    e2 = e * e
    step = math.inf
    for step_no in range(_WARM_MAX_STEPS):
        cp2 = 1.0 - omega * omega
        s1s = e2 / cp2 if cp2 > 0.0 else 2.0
        if not s1s < 1.0:  # |sin(theta_1)| >= 1 or |omega| >= 1 (or NaN): leave it to the quartic
            return None
        c1 = math.sqrt(1.0 - s1s)
        slope = a - s1s * omega / (c1 * cp2)
        if slope == 0.0:
            return None
        step = (a * omega + c1 - b) / slope
        omega -= step
        if step_no + 1 >= _WARM_MIN_STEPS and abs(step) <= _WARM_STEP_TOL:
            break
    cp2 = 1.0 - omega * omega
    s1s = e2 / cp2 if cp2 > 0.0 else 2.0
    if not (s1s < 1.0 and abs(step) <= _WARM_STEP_TOL):
        return None
    c1 = math.sqrt(1.0 - s1s)
    cp = math.sqrt(cp2)
    # theta_2 = psi - gamma with cos(gamma) = p / rho, sin(gamma) = h_S / rho, so
    # rho cos(theta_2) = cp p + omega h_S and rho sin(theta_2) = omega p - cp h_S.
    rho_c2 = cp * p + omega * k.h_s
    # The residual of g1 (g2 = 0 by construction), and the single-root region.
    if not (abs(a * omega + c1 - b) <= k.residual_tol and c1 >= k.c_min and rho_c2 >= k.c_min * rho):
        return None
    # Eq 4: ^iL S_i1 = l_i1 * (c1 c2, s2, -s1 c2), with s1 = e / cp.
    l1_rho = l1 / rho
    l1c2 = l1_rho * rho_c2
    return l1c2 * c1, l1_rho * (omega * p - cp * k.h_s), -l1c2 * e / cp, omega


class StanceEstimator:
    """Eq 5 for a stream of control ticks: :func:`body_pose_from_stance` with memory.

    Between two calls the legs move little, so each stance leg's forward kinematics (Eq 6) is
    solved by a few Newton steps from its previous solution instead of the quartic's eigen-solve;
    what depends only on the planted feet (their checks and half of the fit) is reused while the
    footholds stay, and the fit's rotation starts from the previous one.  A leg falls back on the
    quartic (the reference code, with its root choice and its errors) when it has no previous
    solution (the first call after :meth:`reset`, a leg that was not in the stance at the
    previous call) or when its Newton result fails the checks.  The pose agrees with
    :func:`body_pose_from_stance` to rounding (~1e-15).

    Call :meth:`reset` whenever the stream restarts (a new episode).
    """

    def __init__(self, geometry: RobotGeometry = DEFAULT_GEOMETRY) -> None:
        self.geometry = geometry
        self._data = _leg_data(geometry)
        self._k = _warm_constants(self._data)
        k = self._k
        #: The constants of the warm solve and the rotation fits for ``_fastpath.c`` (``WC_*``).
        self._packed = np.array(
            [
                k.s,
                k.h_s,
                k.h_s2,
                k.half_const,
                k.a_per_rho,
                k.inv_dd,
                k.quarter_inv_du,
                k.c_min,
                k.residual_tol,
                _WARM_MAX_STEPS,
                _WARM_MIN_STEPS,
                _WARM_STEP_TOL,
                _ROTATION_MAX_STEPS,
                _ROTATION_STEP_TOL,
                _POLAR_MIN_DET,
            ],
            dtype=np.float64,
        )
        self._stances: dict[tuple[int, ...], _Stance] = {}
        self._fit_key: tuple[tuple[int, ...], bytes] | None = None
        self._fit: _GroundFit | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the previous solutions (the next call solves every leg by the quartic)."""
        # sin(psi) of each leg at the previous call, or None where that call did not solve it.
        self._omega: list[float | None] = [None] * NUM_LEGS
        self._rotation: Mat3 | None = None  # the previous call's body orientation
        #: Legs solved by the quartic so far (diagnostics: warm starts that did not take).
        self.fallback_legs = 0

    def estimate(self, lengths: FloatArray, feet: FloatArray, legs: Sequence[int] = (1, 3, 5)) -> FloatArray:
        """Body pose ``^G_R T``: arguments, result and errors as :func:`body_pose_from_stance`."""
        stance = self._stance(legs)
        len_all, feet_all = _stance_arrays(lengths, feet)
        kernels = fastpath.kernels
        if kernels is not None:  # the warm path in C (hexdoor_env/fastpath.py)
            pose = self._estimate_in_c(kernels, len_all, feet_all, stance)
            if pose is not None:
                return pose
        body = self._feet_in_body(len_all, stance, feet_all)
        rot, origin = self._ground_fit(feet_all, stance).solve(body, self._rotation)
        self._rotation = rot  # only a start for the next fit: its result is checked
        return _pose_matrix(rot, origin)

    def _estimate_in_c(
        self, kernels: Any, len_all: FloatArray, feet_all: FloatArray, stance: _Stance
    ) -> FloatArray | None:
        """The pose by ``_fastpath.stance_estimate``, or None where the Python must solve it.

        The kernel hands back every case that needs the quartic or the SVD, and a foothold set
        the fit rejects raises in the Python path, with the state changes it makes there.
        """
        try:
            fit = self._ground_fit(feet_all, stance)
        except ValueError:
            return None
        pose = np.empty((4, 4))
        solved = kernels.stance_estimate(
            np.ascontiguousarray(len_all),
            stance.row_tuple,
            stance.packed_frames,
            self._packed,
            self._omega,
            fit.packed,
            self._rotation,
            pose,
        )
        if solved is None:
            return None
        self._rotation, self._omega = solved
        return pose

    def _stance(self, legs: Sequence[int]) -> _Stance:
        key = legs if isinstance(legs, tuple) else tuple(legs)
        stance = self._stances.get(key)
        if stance is None:
            leg_list, idx = _stance_index(key)
            data = self._data
            frames = [tuple(data.rot[i].ravel().tolist() + data.trans[i].tolist()) for i in idx]
            rows = idx.tolist()
            stance = _Stance(leg_list, idx, rows, frames, tuple(rows), np.array(frames))
            self._stances[key] = stance
        return stance

    def _ground_fit(self, feet_all: FloatArray, stance: _Stance) -> _GroundFit:
        key = (tuple(stance.legs), feet_all.tobytes())
        if key != self._fit_key or self._fit is None:
            self._fit = _GroundFit(_stance_ground(feet_all, stance.idx, stance.legs))
            self._fit_key = key
        return self._fit

    def _feet_in_body(self, len_all: FloatArray, stance: _Stance, feet_all: FloatArray) -> list[Vec3]:
        """The RCS feet of the stance legs; updates the per-leg memory."""
        lengths = len_all.tolist()
        previous, self._omega = self._omega, [None] * NUM_LEGS  # stays so if a fallback raises
        k, s = self._k, self._data.s
        feet: list[Vec3] = []
        omegas: list[float] = []
        bad: list[int] = []
        for j, (leg, frame) in enumerate(zip(stance.rows, stance.frames, strict=True)):
            l1, l2, l3 = lengths[leg]
            omega = previous[leg]
            solved = None
            # The quartic's requirements first (l_i1 > s, l_i2, l_i3 > 0; NaN fails them too).
            if omega is not None and l1 > s and l2 > 0.0 and l3 > 0.0:
                solved = _warm_leg(l1, l2, l3, omega, k)
            if solved is None:
                bad.append(j)
                feet.append((0.0, 0.0, 0.0))
                omegas.append(0.0)
                continue
            x, y, z, omega = solved
            r00, r01, r02, r10, r11, r12, r20, r21, r22, t0, t1, t2 = frame
            # ^R S_i1 = ^R_iL T ^iL S_i1
            feet.append(
                (
                    r00 * x + r01 * y + r02 * z + t0,
                    r10 * x + r11 * y + r12 * z + t1,
                    r20 * x + r21 * y + r22 * z + t2,
                )
            )
            omegas.append(omega)
        if bad:
            self._solve_by_quartic(len_all, stance, feet_all, bad, feet, omegas)
        for leg, omega in zip(stance.rows, omegas, strict=True):
            self._omega[leg] = omega
        return feet

    def _solve_by_quartic(
        self,
        len_all: FloatArray,
        stance: _Stance,
        feet_all: FloatArray,
        bad: list[int],
        feet: list[Vec3],
        omegas: list[float],
    ) -> None:
        """The reference solve for the stance rows ``bad``, written into ``feet`` and ``omegas``."""
        data = self._data
        rows = len_all[stance.idx]
        # The reference's checks, in its order, before its solve: the same error for bad input.
        _as_lengths(rows, data, stance.idx)
        self._ground_fit(feet_all, stance)
        angles, solved = _fk_rows(rows[bad], stance.idx[bad], data, None)
        # psi = theta_2 + gamma: only a start for the next call, so its rounding is irrelevant.
        psi = angles[:, 1] + np.arctan2(data.h_s, rows[bad, 0] - data.s)
        for j, (x, y, z), omega in zip(bad, solved.tolist(), np.sin(psi).tolist(), strict=True):
            feet[j] = (x, y, z)
            omegas[j] = omega
        self.fallback_legs += len(bad)
