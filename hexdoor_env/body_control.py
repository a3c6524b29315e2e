"""The paper's discrete mass-damper trajectory generator (Eq. 7), in the paper's frames.

The policy's action is a virtual driving wrench ``F_k`` in RCS axes.  It is
rotated into the ground frame with the commanded body orientation and
integrated, every control period ``dt``, by semi-implicit Euler::

    M a_k = F_k - C v_{k-1};   v_k = v_{k-1} + a_k dt;   S_k = S_{k-1} + v_k dt

with diagonal ``M`` and ``C``.  The steady speed is ``C^-1 F``.  The paper
never defines its three angles (``docs/paper.md``, decision 4), so the
orientation part is integrated as an angular velocity in the ground frame and
the orientation is kept as a rotation matrix: ``R_k = Exp(w_k dt) R_{k-1}``.

All positions are in the robot's odometry frame: the paper's GCS, which
coincides with the RCS at the start of the task (point O).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hexdoor_env import fastpath

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class MassDamperParams:
    """Scales of the action and the diagonal ``M`` and ``C`` of Eq. (7).

    With the defaults a full-scale action moves the body at 0.10 m/s or turns
    it at 15 deg/s (a slow, careful speed for a 100 kg walking robot; the paper
    gives no number) with a 0.1 s time constant.
    """

    force_scale: float = 100.0  # N, virtual force of a unit action on Fx, Fy, Fz
    moment_scale: float = 20.0  # N m, virtual moment of a unit action on Mx, My, Mz
    mass: float = 100.0  # kg, M for the translations
    inertia: float = 7.64  # kg m^2, M for the rotations
    damping: float = 1000.0  # N s/m, C for the translations -> 0.10 m/s at full scale
    rot_damping: float = 76.4  # N m s/rad, C for the rotations -> 0.262 rad/s (15 deg/s)
    dt: float = 0.001  # s, control period (the paper's 1 ms)

    def __post_init__(self) -> None:
        for name in ("force_scale", "moment_scale", "mass", "inertia", "damping", "rot_damping", "dt"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f"MassDamperParams.{name}={value!r} must be > 0")
        for name, m, c in (
            ("mass/damping", self.mass, self.damping),
            ("inertia", self.inertia, self.rot_damping),
        ):
            if c * self.dt / m >= 1.0:
                raise ValueError(f"{name}: C*dt/M={c * self.dt / m:.3g} must be < 1 for a stable Eq. (7)")

    @property
    def scale(self) -> FloatArray:
        """Wrench of a unit action per axis (N, N m)."""
        return np.array([self.force_scale] * 3 + [self.moment_scale] * 3)

    @property
    def mass_diag(self) -> FloatArray:
        """Diagonal of M."""
        return np.array([self.mass] * 3 + [self.inertia] * 3)

    @property
    def damping_diag(self) -> FloatArray:
        """Diagonal of C."""
        return np.array([self.damping] * 3 + [self.rot_damping] * 3)

    @property
    def max_speed(self) -> float:
        """Steady translation speed of a full-scale action on one axis (m/s)."""
        return self.force_scale / self.damping

    @property
    def max_turn_rate(self) -> float:
        """Steady turn rate of a full-scale action on one axis (rad/s)."""
        return self.moment_scale / self.rot_damping


# Maps a 3-vector w to its cross-product matrix [w]x, flattened row-major: [w]x = (w @ _SKEW).reshape(3, 3).
_SKEW = np.zeros((3, 9))
_SKEW[2, 1] = _SKEW[1, 6] = _SKEW[0, 5] = -1.0
_SKEW[1, 2] = _SKEW[2, 3] = _SKEW[0, 7] = 1.0
_TINY = 1e-300  # only a zero vector reaches it, and then its factor multiplies zeros


def rotation_vectors_to_matrices(vectors: FloatArray) -> FloatArray:
    """Rodrigues' formula for rows of rotation vectors, shape (n, 3) -> (n, 3, 3).

    ``R = I + sin(t) [a]x + (1 - cos t) [a]x^2`` for the angle ``t = |v|`` about the axis
    ``a = v / t``, evaluated in its quaternion form
    ``R = cos(t) I + 2 cos(t/2) [q]x + 2 q q^T`` with ``q = sin(t/2) a`` (``q = v sin(t/2) / t``):
    no cancellation at small angles, no special case at zero, and a third of the array
    operations (the ticks of one step make tiny arrays, so the count of operations is the cost).
    """
    v = np.asarray(vectors, dtype=np.float64)
    if v.shape == (1, 3):
        return np.array(rotation_vector_rows(*v[0].tolist())).reshape(1, 3, 3)
    angle = np.sqrt(np.einsum("ij,ij->i", v, v))
    half = 0.5 * angle
    q = v * (np.sin(half) / np.maximum(angle, _TINY))[:, None]
    q2 = q + q
    rot = q2[:, :, None] @ q[:, None, :]  # 2 q q^T (matmul is the fastest outer product here)
    rot += ((np.cos(half)[:, None] * q2) @ _SKEW).reshape(-1, 3, 3)
    rot.reshape(-1, 9)[:, ::4] += np.cos(angle)[:, None]  # the diagonals, through a view
    return rot


def rotation_vector_rows(
    x: float, y: float, z: float
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """:func:`rotation_vectors_to_matrices` of one vector, as a row-major 9-tuple of Python floats.

    On a single 3x3 numpy's per-call overhead would be the whole cost, so this is the one-vector
    path of that function (and of the gait's prediction).  It is the same formula but not the same
    bits as a row of a batch: it adds ``|v|^2`` as ``(x^2 + y^2) + z^2`` where ``np.einsum`` adds
    ``(x^2 + z^2) + y^2``, which changes the last bit of about one angle in ten.  Episodes have
    always used both orders (the batch for Eq. 7's rollout, this for the gait's predictions), and
    ``_fastpath.c`` transcribes each where it is used, so unifying them would change episodes.
    """
    angle = math.sqrt(x * x + y * y + z * z)
    half = 0.5 * angle
    k = math.sin(half) / max(angle, _TINY)
    qx, qy, qz = k * x, k * y, k * z
    ax, ay, az = qx + qx, qy + qy, qz + qz  # 2 q
    c = math.cos(half)
    wx, wy, wz = c * ax, c * ay, c * az  # 2 cos(t/2) q
    d = math.cos(angle)
    return (
        ax * qx + d,
        ax * qy - wz,
        ax * qz + wy,
        ay * qx + wz,
        ay * qy + d,
        ay * qz - wx,
        az * qx - wy,
        az * qy + wx,
        az * qz + d,
    )


@dataclass(frozen=True)
class _RolloutTable:
    """The per-tick coefficients of :meth:`MassDamper.rollout`'s closed form, for one tick count."""

    decay: FloatArray  # (ticks, 6) a^k, k = 1..ticks
    rise: FloatArray  # (ticks, 6) 1 - a^k
    decay_sum_dt: FloatArray  # (ticks, 6) dt (a + ... + a^k)
    ticks_dt: FloatArray  # (ticks, 1) k dt
    inv_damping: FloatArray  # (6,) 1 / C
    poses: FloatArray  # (ticks, 4, 4) identities, to copy

    @classmethod
    def build(cls, params: MassDamperParams, ticks: int) -> _RolloutTable:
        a = 1.0 - params.damping_diag * params.dt / params.mass_diag
        decay = a ** np.arange(1, ticks + 1)[:, None]
        return cls(
            decay=decay,
            rise=1.0 - decay,
            decay_sum_dt=params.dt * np.cumsum(decay, axis=0),
            ticks_dt=params.dt * np.arange(1, ticks + 1, dtype=np.float64)[:, None],
            inv_damping=1.0 / params.damping_diag,
            poses=np.broadcast_to(np.eye(4), (ticks, 4, 4)).copy(),
        )


class MassDamper:
    """State of Eq. (7): commanded body pose and its velocity in the odometry GCS."""

    def __init__(self, params: MassDamperParams | None = None) -> None:
        self.params = params or MassDamperParams()
        self._inv_mass = 1.0 / self.params.mass_diag
        self._damping = self.params.damping_diag
        self._scale = self.params.scale
        self._tables: dict[int, _RolloutTable] = {}
        self.reset(np.eye(4))

    def reset(self, pose: FloatArray) -> None:
        """Start at rest at ``pose`` (4x4)."""
        self.pose = np.array(pose, dtype=np.float64)
        self.velocity = np.zeros(6)  # (v in GCS, w in GCS)

    def wrench_gcs(self, action: FloatArray) -> FloatArray:
        """Virtual wrench in the GCS from a normalised action in RCS axes."""
        wrench_rcs = np.asarray(action, dtype=np.float64) * self._scale
        # Both halves at once: the rows of w @ R^T are R f and R m.
        return (wrench_rcs.reshape(2, 3) @ self.pose[:3, :3].T).ravel()

    def literal_rollout(self, action: FloatArray, ticks: int) -> tuple[FloatArray, FloatArray]:
        """Eq. (7) stepped literally, tick by tick: the reference for :meth:`rollout`.

        Returns ``(displacements, velocities)``, both (ticks, 6): the body's
        displacement since the start of the call (translation, rotation vector) and
        its velocity at each tick.
        """
        dt = self.params.dt
        force = self.wrench_gcs(action)
        velocities = np.empty((ticks, 6))
        v = self.velocity
        for k in range(ticks):  # Eq. (7), literally
            v = v + (force - self._damping * v) * self._inv_mass * dt
            velocities[k] = v
        return np.cumsum(velocities * dt, axis=0), velocities

    def rollout(self, action: FloatArray, ticks: int) -> tuple[FloatArray, FloatArray]:
        """Integrate ``ticks`` control periods under a constant action.

        The wrench is rotated into the GCS once, with the orientation at the
        start of the call (a 20 ms step turns the body by at most 0.3 deg).
        With the wrench constant, Eq. (7) is a linear recurrence per axis,
        ``v_k = a v_{k-1} + (1 - a) F / C`` with ``a = 1 - C dt / M``, so its ticks
        have a closed form (:meth:`literal_rollout` steps it; they agree to rounding)::

            v_k = a^k v_0 + (1 - a^k) F / C
            S_k - S_0 = dt sum_{j=1..k} v_j = dt A_k (v_0 - F / C) + k dt F / C,
            A_k = a + a^2 + ... + a^k

        Returns:
            ``(poses, velocities)`` of every tick, shapes (ticks, 4, 4) and
            (ticks, 6).  The state is *not* advanced: call :meth:`commit`.
        """
        table = self._table(ticks)
        kernels = fastpath.kernels
        if kernels is not None and ticks >= 2:  # the same arithmetic in C (hexdoor_env/fastpath.py)
            poses = np.empty((ticks, 4, 4))
            velocities = np.empty((ticks, 6))
            action_rcs = np.ascontiguousarray(action, dtype=np.float64)
            kernels.rollout(
                np.ascontiguousarray(self.pose, dtype=np.float64),
                np.ascontiguousarray(self.velocity, dtype=np.float64),
                action_rcs,
                self._scale,
                table.inv_damping,
                table.decay,
                table.rise,
                table.decay_sum_dt,
                table.ticks_dt,
                poses,
                velocities,
            )
            return poses, velocities
        v0 = self.velocity
        v_inf = self.wrench_gcs(action) * table.inv_damping
        velocities = table.decay * v0 + table.rise * v_inf
        displacement = table.decay_sum_dt * (v0 - v_inf) + table.ticks_dt * v_inf
        poses = table.poses.copy()
        poses[:, :3, 3] = self.pose[:3, 3] + displacement[:, :3]
        turn = displacement[:, 3:]
        if np.count_nonzero(turn):
            poses[:, :3, :3] = rotation_vectors_to_matrices(turn) @ self.pose[:3, :3]
        else:  # a body that does not turn (a translation-only command): Exp(0) R = R
            poses[:, :3, :3] = self.pose[:3, :3]
        return poses, velocities

    def _table(self, ticks: int) -> _RolloutTable:
        table = self._tables.get(ticks)
        if table is None:
            table = _RolloutTable.build(self.params, ticks)
            self._tables[ticks] = table
        return table

    def commit(self, pose: FloatArray, velocity: FloatArray) -> None:
        """Adopt a pose and velocity (the last tick actually executed)."""
        self.pose = np.array(pose, dtype=np.float64)
        self.velocity = np.array(velocity, dtype=np.float64)
