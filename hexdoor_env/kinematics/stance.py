"""Body pose from the stance legs (Eq 5): chain lengths + planted feet -> ``^G_R T``.

:func:`body_pose_from_stance` is the reference; the rotation fits, the trilateration and
:class:`_GroundFit` here are shared with the warm-started
:class:`~hexdoor_env.kinematics.stance_estimator.StanceEstimator`.

They work on Python floats, and they are also what ``_fastpath.c`` transcribes bit for bit: the
Newton iterations for the rotation (:func:`_polar_rotation`, :func:`_rotation_near`) agree with the
SVD of :func:`_nearest_rotation` only to rounding, so the SVD (the mathematical reference, and the
fallback where they do not converge) could not stand in for them without changing episodes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from hexdoor_env.fastpath_layouts import GROUND_FIT_MANY, GROUND_FIT_THREE
from hexdoor_env.geometry import DEFAULT_GEOMETRY, NUM_LEGS, RobotGeometry
from hexdoor_env.kinematics.fk import _fk_rows
from hexdoor_env.kinematics.input_checks import _as_lengths, _as_previous
from hexdoor_env.kinematics.leg_data import FloatArray, IndexArray, _leg_data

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


def _nearest_rotation(m: FloatArray) -> FloatArray:
    """The rotation nearest to ``m`` in the Frobenius norm (SVD polar factor with det = +1)."""
    u_mat, _, vt = np.linalg.svd(m)
    rot = np.asarray(u_mat @ vt, dtype=np.float64)
    # The sign must come from U V^T itself (+-1), not from det(m): the Kabsch matrix of feet on
    # flat ground has rank 2, so det(m) is rounding noise.
    if np.linalg.det(rot) >= 0.0:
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
            #: The fit for ``_fastpath.c``, in the layout its ``GF_*`` offsets are generated from
            #: (:mod:`hexdoor_env.fastpath_layouts`).
            self.packed = GROUND_FIT_MANY.pack(
                {
                    "GF_N": float(self.n),
                    "GF_CENTROID": self.centroid,
                    "GF_CENTRED": [v for p in self.centred for v in p],
                },
                feet=self.n,
            )
        else:
            self.frame = f = _trilateration_frame(self.ground)
            self.packed = GROUND_FIT_THREE.pack(
                {
                    "GF_N": 3.0,
                    "GF_P1": f.p1,
                    "GF_EX": f.ex,
                    "GF_EY": f.ey,
                    "GF_EZ": f.ez,
                    "GF_D": f.d,
                    "GF_I": f.i,
                    "GF_J": f.j,
                    "GF_SIGN": f.sign,
                    "GF_GROUND": [v for p in self.ground for v in p],
                }
            )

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
