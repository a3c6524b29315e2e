"""Eq 5 tick after tick: :class:`StanceEstimator`, with warm-started leg forward kinematics.

The same pose as :func:`~hexdoor_env.kinematics.stance.body_pose_from_stance` for a stream of
control ticks (to rounding: Newton steps stand in for the quartic and the SVD), at a fraction of the
cost.  Its Python-float code is the reference of the C kernel ``stance_estimate``
(:mod:`hexdoor_env.fastpath`), which transcribes it bit for bit and hands back every case that needs
the quartic or the SVD.

Why Eq 5 has three implementations (decided in issue 21, and kept on purpose)
------------------------------------------------------------------------------
* the cold solve, :func:`~hexdoor_env.kinematics.stance.body_pose_from_stance`: Eq 6's quartic per
  leg (:mod:`~hexdoor_env.kinematics.fk`) and the SVD fits.  The readable, mathematical reference,
  and what the warm solve falls back on, leg by leg (no previous solution, a Newton result that
  fails its checks);
* the warm solve here, :func:`_warm_leg` (Newton on ``omega = sin(psi)`` from the previous tick)
  with the rotation fits' Newton steps (``_polar_rotation``, ``_rotation_near`` in
  :mod:`~hexdoor_env.kinematics.stance`): an algorithm of its own, not a copy of the cold formula,
  whose results differ from the quartic's and the SVD's in the last bits (~1e-15);
* the C kernel ``stance_estimate`` (``hexdoor_env/_fastpath.c``: ``warm_leg``, ``solve_three``,
  ``solve_kabsch``): the warm solve transcribed operation for operation.

So the rule "one readable reference and at most one fast path beside it" holds per algorithm: the
cold solve has no fast path, and the warm solve's Python floats are the reference of its one fast
path, the kernel.  The Python warm solve cannot go.  It is what runs where the extension is absent
or switched off (``HEXDOOR_FASTPATH=0``), and it gives the kernel's bits, so that episodes are
bit-identical with and without C.  The cold solve in its place would change every episode's last
bits from the first warm tick on, and cost ~15x as much per call (measured on the loaded 2-core
machine, 2026-12-24, 400 ticks of a slow body motion, HEXDOOR_FASTPATH=0: three legs 0.41 ms warm,
6.9 ms cold; six legs 0.60 ms, 9.0 ms); the kernel running the cold solve would lose what it is for.

A change to Eqs 4-6 or to the fits is therefore a change in (up to) three places, the first two
in Python and the third their transcription:

1. the cold solve: ``fk.py`` (``_quartic``, ``_candidate_angles``, ``_fk_rows``) and/or the fits of
   ``stance.py`` (``_GroundFit``, ``_trilaterate``, ``_nearest_rotation``);
2. the warm solve: :func:`_warm_leg` and :func:`_warm_constants` here, and/or ``_polar_rotation``,
   ``_rotation_near`` in ``stance.py`` (shared by both paths);
3. the kernel: ``warm_leg``, ``polar_rotation``, ``rotation_near``, ``solve_three``,
   ``solve_kabsch`` in ``_fastpath.c``; a new constant goes into the table's
   :data:`~hexdoor_env.fastpath_layouts.WARM_CONSTANTS` (and :class:`StanceEstimator`'s pack), a
   new per-leg input into :data:`~hexdoor_env.fastpath_layouts.STANCE_FRAME`; then
   ``python scripts/generate_fastpath_layouts.py --write`` and a rebuild (``make setup``, or
   ``python setup.py build_ext --inplace``).

What catches a mismatch: 1 against 2, ``tests/test_speed_paths.py`` (the estimator against
:func:`~hexdoor_env.kinematics.stance.body_pose_from_stance` to 1e-12 along paths, jumps, landings
and env episodes, and the fallback counts); 2 against 3, ``tests/test_fastpath.py``
(``test_stance_estimate_*`` and ``test_episodes_are_bit_identical_on_both_backends`` compare
bytes); the cold solve against the IK of Eqs 2-3 (round trips), ``tests/test_kinematics.py``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from hexdoor_env import fastpath, fastpath_layouts
from hexdoor_env.geometry import DEFAULT_GEOMETRY, NUM_LEGS, RobotGeometry
from hexdoor_env.kinematics.fk import _fk_rows
from hexdoor_env.kinematics.input_checks import _as_lengths
from hexdoor_env.kinematics.leg_data import FloatArray, IndexArray, _leg_data, _LegData
from hexdoor_env.kinematics.stance import (
    _POLAR_MIN_DET,
    _ROTATION_MAX_STEPS,
    _ROTATION_STEP_TOL,
    Mat3,
    Vec3,
    _GroundFit,
    _pose_matrix,
    _stance_arrays,
    _stance_ground,
    _stance_index,
)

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
    #: ``frames`` for the C kernel: a row per leg in the layout
    #: :data:`~hexdoor_env.fastpath_layouts.STANCE_FRAME` (its ``SF_*``), (n, SF_SIZE).
    packed_frames: FloatArray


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
        #: The constants of the warm solve and the rotation fits for ``_fastpath.c``, in the layout
        #: :data:`~hexdoor_env.fastpath_layouts.WARM_CONSTANTS` (the table its ``WC_*`` come from).
        self._packed = fastpath_layouts.WARM_CONSTANTS.pack(
            {
                "WC_S": k.s,
                "WC_H_S": k.h_s,
                "WC_H_S2": k.h_s2,
                "WC_HALF_CONST": k.half_const,
                "WC_A_PER_RHO": k.a_per_rho,
                "WC_INV_DD": k.inv_dd,
                "WC_QUARTER_INV_DU": k.quarter_inv_du,
                "WC_C_MIN": k.c_min,
                "WC_RESIDUAL_TOL": k.residual_tol,
                "WC_MAX_STEPS": _WARM_MAX_STEPS,
                "WC_MIN_STEPS": _WARM_MIN_STEPS,
                "WC_STEP_TOL": _WARM_STEP_TOL,
                "WC_ROT_MAX_STEPS": _ROTATION_MAX_STEPS,
                "WC_ROT_STEP_TOL": _ROTATION_STEP_TOL,
                "WC_POLAR_MIN_DET": _POLAR_MIN_DET,
            }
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
            packed = [
                fastpath_layouts.STANCE_FRAME.pack({"SF_AXES": data.rot[i], "SF_ORIGIN": data.trans[i]})
                for i in idx
            ]
            rows = idx.tolist()
            stance = _Stance(leg_list, idx, rows, frames, tuple(rows), np.array(packed))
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
