"""Shared pieces of the kinematics: array types, :class:`KinematicsError` and the per-geometry constants.

:func:`_leg_data` turns a :class:`~hexdoor_env.geometry.RobotGeometry` into the :class:`_LegData`
that every solver of this package reads (cached by identity), including the packed array the C
kernels (``_fastpath.c``) take, in the layout of :mod:`hexdoor_env.fastpath_layouts`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from hexdoor_env import fastpath_layouts
from hexdoor_env.geometry import NUM_LEGS, RobotGeometry

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IndexArray = NDArray[np.intp]

_TINY = 1e-300  # guards divisions by a zero norm; only degenerate inputs ever reach it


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
        """``rot``, ``trans``, ``lo``, ``hi`` and the scalars for the C kernel ``ik_batch``.

        The layout is :data:`~hexdoor_env.fastpath_layouts.LEG_DATA`, the one table from which
        the C side's ``LD_*`` offsets are generated, so the two cannot drift apart.
        """
        k = self.k
        return fastpath_layouts.LEG_DATA.pack(
            {
                "LD_ROT": self.rot,
                "LD_TRANS": self.trans,
                "LD_LO": np.broadcast_to(self.lo, (NUM_LEGS, 3)),
                "LD_HI": np.broadcast_to(self.hi, (NUM_LEGS, 3)),
                "LD_S": k.s,
                "LD_H_U": k.h_u,
                "LD_H_S": k.h_s,
                "LD_DD": k.dd,
                "LD_MINUS_2DU": k.minus_2du,
                "LD_CONST": k.const,
                "LD_COS_LIMIT": k.cos_limit,
                "LD_SIN_LIMIT": k.sin_limit,
                "LD_TINY": k.tiny,
            }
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
