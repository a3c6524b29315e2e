"""Leg and body kinematics of the six-parallel-legged robot (Chen, Gao & Pan 2017, Eqs 2-6).

Every leg is a 3-DOF parallel mechanism: one UP chain ``c1`` (``U_i1``-prismatic-foot ``S_i1``) and
two UPS chains ``c2``, ``c3``.  Its inputs are the three chain lengths ``l_ij``, its output the foot
centre ``S_i1``.  This module implements, vectorised over the six legs:

* :func:`inverse_kinematics` -- body pose + ground feet -> chain lengths (Eqs 2-3),
* :func:`feet_in_body` -- chain lengths -> feet in the robot frame (Eqs 4 and 6, a quartic per leg),
* :func:`body_pose_from_stance` -- chain lengths + planted feet -> body pose (Eq 5).

All maths is in the paper's frames (``hexdoor_env/frames.py``): RCS ``X`` right, ``Y`` up, ``Z``
back; the GCS uses the same axis convention.  Poses are 4x4 homogeneous transforms (``^G_R T``),
point sets are ``(n, 3)`` arrays with one point per row (row ``i - 1`` for leg ``i``), SI units.

Notation (``equations.md``, Eq 6): ``p = l_i1 - s`` (distance ``O_iL -> O_iA``),
``rho = sqrt(p^2 + h_S^2)``, ``gamma = atan(h_S / p)``, ``psi = theta_i2 + gamma`` and
``omega = sin(psi)``.  The two UPS length equations are equivalent to::

    g1 = h_U rho sin(psi) + d_U d_S cos(theta_1) - u   = 0   (half their sum)
    g2 = d_U rho cos(psi) sin(theta_1)         - phi  = 0   (a quarter of their difference)

The functions that run every control tick (1 ms) avoid per-leg Python loops: each is a fixed
sequence of numpy operations on ``(6,)`` or ``(6, 4)`` arrays, so their cost is numpy's per-call
overhead (see the timings in ``tests/test_kinematics.py``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from hexdoor_env.frames import homogeneous
from hexdoor_env.geometry import DEFAULT_GEOMETRY, NUM_LEGS, RobotGeometry

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IndexArray = NDArray[np.intp]

__all__ = [
    "KinematicsError",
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
    x = feet_lcs[:, 0]
    y = feet_lcs[:, 1]
    z = feet_lcs[:, 2]
    rxz2 = x * x + z * z
    rxz = np.sqrt(rxz2)
    l1 = np.sqrt(rxz2 + y * y)
    inv_rxz = 1.0 / np.maximum(rxz, _TINY)
    inv_l1 = 1.0 / np.maximum(l1, _TINY)
    p = l1 - data.s
    # Eq 2 expanded (equations.md, derivation step 1): with the orthonormal ^iL_iA R,
    # l_{2,3}^2 = K - 2[h_U (p s2 + h_S c2) + d_U d_S c1 -/+ d_U s1 (p c2 - h_S s2)].
    common = (
        p * p
        + data.const
        - 2.0 * (data.h_u * (p * y + data.h_s * rxz) * inv_l1 + data.d_u * data.d_s * x * inv_rxz)
    )
    cross = (-2.0 * data.d_u) * (z * inv_rxz) * ((p * rxz - data.h_s * y) * inv_l1)
    lengths = np.empty((feet_lcs.shape[0], 3))
    lengths[:, 0] = l1
    # max(., 0) is only reachable through rounding for degenerate feet; it keeps sqrt real.
    lengths[:, 1] = np.sqrt(np.maximum(common + cross, 0.0))
    lengths[:, 2] = np.sqrt(np.maximum(common - cross, 0.0))
    return lengths, rxz, l1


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
    finite = np.isfinite(poses).all(axis=(1, 2)) & np.isfinite(arr).all(axis=(1, 2))
    # Row form of _feet_to_lcs for every tick: (f - o) @ R_body, minus the LCS origin, @ R_leg.
    w = np.matmul(arr - poses[:, None, :3, 3], poses[:, :3, :3]) - data.trans
    feet_lcs = np.matmul(w[:, :, None, :], data.rot)[:, :, 0, :].reshape(n * NUM_LEGS, 3)
    feet_lcs[~np.repeat(finite, NUM_LEGS)] = 1.0  # placeholder rows, replaced below
    lengths, rxz, l1 = _ik_core(feet_lcs, data)
    lengths = lengths.reshape(n, NUM_LEGS, 3)
    in_stroke = ((lengths >= data.lo) & (lengths <= data.hi)).all(axis=(1, 2))
    # Same exact U-angle tests as the gate of _ik_checked, without atan2/arcsin.
    theta1_ok = feet_lcs[:, 0] >= data.cos_limit * rxz
    theta2_ok = np.abs(feet_lcs[:, 1]) <= data.sin_limit * l1
    angles_ok = (theta1_ok & theta2_ok).reshape(n, NUM_LEGS).all(axis=1)
    ok = finite & in_stroke & angles_ok
    if not finite.all():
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
def _nearest_rotation(m: FloatArray) -> FloatArray:
    """The rotation nearest to ``m`` in the Frobenius norm (SVD polar factor with det = +1)."""
    u_mat, _, vt = np.linalg.svd(m)
    fix = np.ones(3)
    fix[2] = 1.0 if np.linalg.det(u_mat @ vt) >= 0.0 else -1.0
    return np.asarray((u_mat * fix) @ vt, dtype=np.float64)


def _kabsch(body_pts: FloatArray, ground_pts: FloatArray) -> FloatArray:
    """Least-squares rigid transform with ``ground ~= R body + O`` (Kabsch), as a 4x4."""
    cb = body_pts.mean(axis=0)
    cg = ground_pts.mean(axis=0)
    rot = _nearest_rotation((ground_pts - cg).T @ (body_pts - cb))
    return homogeneous(rot, cg - rot @ cb)


def _trilaterate_above(points: FloatArray, radii: FloatArray) -> FloatArray:
    """The intersection of three spheres on the +Y_G side of the plane through their centres.

    Written with Python floats: on 3-vectors numpy's per-call overhead would be the whole cost.
    """
    (x1, y1, z1), (x2, y2, z2), (x3, y3, z3) = points.tolist()
    r1, r2, r3 = radii.tolist()
    ex = (x2 - x1, y2 - y1, z2 - z1)
    d = math.sqrt(ex[0] ** 2 + ex[1] ** 2 + ex[2] ** 2)
    ex = (ex[0] / d, ex[1] / d, ex[2] / d)
    v = (x3 - x1, y3 - y1, z3 - z1)
    i = ex[0] * v[0] + ex[1] * v[1] + ex[2] * v[2]
    ey = (v[0] - i * ex[0], v[1] - i * ex[1], v[2] - i * ex[2])
    j = math.sqrt(ey[0] ** 2 + ey[1] ** 2 + ey[2] ** 2)
    ey = (ey[0] / j, ey[1] / j, ey[2] / j)
    ez = (ex[1] * ey[2] - ex[2] * ey[1], ex[2] * ey[0] - ex[0] * ey[2], ex[0] * ey[1] - ex[1] * ey[0])
    # Eq 5 has two mirror solutions; the body stands above its feet (equations.md section 4 item 9).
    sign = -1.0 if ez[1] < 0.0 else 1.0
    x = (r1 * r1 - r2 * r2 + d * d) / (2.0 * d)
    y = (r1 * r1 - r3 * r3 + i * i + j * j) / (2.0 * j) - i * x / j
    # Noisy lengths can make the spheres miss each other slightly: then take the closest point (z = 0).
    z = sign * math.sqrt(max(r1 * r1 - x * x - y * y, 0.0))
    return np.array(
        [
            x1 + x * ex[0] + y * ey[0] + z * ez[0],
            y1 + x * ex[1] + y * ey[1] + z * ez[1],
            z1 + x * ex[2] + y * ey[2] + z * ez[2],
        ]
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
    idx = np.asarray(leg_list, dtype=np.intp) - 1

    data = _leg_data(geometry)
    len_all = np.asarray(lengths, dtype=np.float64)
    feet_all = np.asarray(feet, dtype=np.float64)
    for name, arr in (("lengths", len_all), ("feet", feet_all)):
        if arr.shape != (NUM_LEGS, 3):
            raise ValueError(f"{name} must have shape (6, 3), got {arr.shape}")
    len_rows = _as_lengths(len_all[idx], data, idx)
    ground = feet_all[idx]
    if not np.isfinite(ground).all():
        raise ValueError(f"feet of stance legs {leg_list} contain non-finite values: {ground.tolist()}")
    if _collinear(ground):
        raise ValueError(f"the feet of legs {leg_list} are collinear; the body pose is not determined")

    prev = _as_previous(previous)
    _, body = _fk_rows(len_rows, idx, data, None if prev is None else prev[idx])
    if len(idx) > 3:
        return _kabsch(body, ground)
    origin = _trilaterate_above(ground, np.linalg.norm(body, axis=1))
    rot = _nearest_rotation((ground - origin).T @ np.linalg.inv(body.T))
    return homogeneous(rot, origin)
