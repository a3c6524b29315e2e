"""Leg and body kinematics of the six-parallel-legged robot (Chen, Gao & Pan 2017, Eqs 2-6).

Every leg is a 3-DOF parallel mechanism: one UP chain ``c1`` (``U_i1``-prismatic-foot ``S_i1``) and
two UPS chains ``c2``, ``c3``.  Its inputs are the three chain lengths ``l_ij``, its output the foot
centre ``S_i1``.  This package implements, vectorised over the six legs:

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

The package, one module per job (this ``__init__`` re-exports the public names, so
``from hexdoor_env.kinematics import ...`` is the way in):

* :mod:`~hexdoor_env.kinematics.leg_data` -- array types, :class:`KinematicsError`, the cached
  per-geometry constants,
* :mod:`~hexdoor_env.kinematics.input_checks` -- shape and finiteness checks of the inputs,
* :mod:`~hexdoor_env.kinematics.ik` -- inverse kinematics (Eqs 2-3),
* :mod:`~hexdoor_env.kinematics.fk` -- forward kinematics of the legs (Eqs 4 and 6),
* :mod:`~hexdoor_env.kinematics.stance` -- body pose from the stance legs (Eq 5),
* :mod:`~hexdoor_env.kinematics.stance_estimator` -- Eq 5 tick after tick, warm-started.
"""

from __future__ import annotations

from hexdoor_env.kinematics.fk import feet_in_body, u_angle_candidates, u_angles_from_lengths
from hexdoor_env.kinematics.ik import (
    inverse_kinematics,
    inverse_kinematics_batch,
    leg_inverse_kinematics_lcs,
    reachable,
    u_joint_angles,
)
from hexdoor_env.kinematics.leg_data import KinematicsError
from hexdoor_env.kinematics.stance import body_pose_from_stance

# Private helpers that tests/test_speed_paths.py reaches as ``kinematics._name``.
from hexdoor_env.kinematics.stance import _nearest_rotation as _nearest_rotation
from hexdoor_env.kinematics.stance import _polar_rotation as _polar_rotation
from hexdoor_env.kinematics.stance import _rotation_near as _rotation_near
from hexdoor_env.kinematics.stance_estimator import StanceEstimator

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
