"""Forward kinematics of one leg (Eq 6) and of the feet in the body frame (Eq 4).

Chain lengths -> U-joint angles and foot centres in the RCS, via one quartic per leg solved as
companion-matrix eigenvalues, a root filter and a Newton polish.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from hexdoor_env.geometry import DEFAULT_GEOMETRY, NUM_LEGS, RobotGeometry
from hexdoor_env.kinematics.ik import _unit_clip
from hexdoor_env.kinematics.input_checks import _as_lengths, _as_previous
from hexdoor_env.kinematics.leg_data import (
    _TINY,
    BoolArray,
    FloatArray,
    IndexArray,
    KinematicsError,
    _leg_data,
    _LegData,
)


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
