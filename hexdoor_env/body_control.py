"""The paper's discrete mass-damper trajectory generator (Eq. 7), in the paper's frames.

The policy's action is a virtual driving wrench ``F_k`` in RCS axes.  It is
rotated into the ground frame with the commanded body orientation and
integrated, every control period ``dt``, by semi-implicit Euler::

    M a_k = F_k - C v_{k-1};   v_k = v_{k-1} + a_k dt;   S_k = S_{k-1} + v_k dt

with diagonal ``M`` and ``C``.  The steady speed is ``C^-1 F``.  The paper
never defines its three angles (``equations.md`` section 4, item 4), so the
orientation part is integrated as an angular velocity in the ground frame and
the orientation is kept as a rotation matrix: ``R_k = Exp(w_k dt) R_{k-1}``.

All positions are in the robot's odometry frame: the paper's GCS, which
coincides with the RCS at the start of the task (point O).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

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


def rotation_vectors_to_matrices(vectors: FloatArray) -> FloatArray:
    """Rodrigues' formula for rows of rotation vectors, shape (n, 3) -> (n, 3, 3)."""
    vectors = np.asarray(vectors, dtype=np.float64)
    angle = np.linalg.norm(vectors, axis=1)
    safe = np.where(angle > 1e-12, angle, 1.0)
    axis = vectors / safe[:, None]
    # Second-order series below 1e-12 rad keeps the result exact to rounding.
    sin_term = np.where(angle > 1e-12, np.sin(angle), angle)
    cos_term = np.where(angle > 1e-12, 1.0 - np.cos(angle), 0.5 * angle**2)
    k = np.zeros((len(vectors), 3, 3))
    k[:, 0, 1], k[:, 0, 2] = -axis[:, 2], axis[:, 1]
    k[:, 1, 0], k[:, 1, 2] = axis[:, 2], -axis[:, 0]
    k[:, 2, 0], k[:, 2, 1] = -axis[:, 1], axis[:, 0]
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + sin_term[:, None, None] * k + cos_term[:, None, None] * (k @ k)


class MassDamper:
    """State of Eq. (7): commanded body pose and its velocity in the odometry GCS."""

    def __init__(self, params: MassDamperParams | None = None) -> None:
        self.params = params or MassDamperParams()
        self._inv_mass = 1.0 / self.params.mass_diag
        self._damping = self.params.damping_diag
        self.reset(np.eye(4))

    def reset(self, pose: FloatArray) -> None:
        """Start at rest at ``pose`` (4x4)."""
        self.pose = np.array(pose, dtype=np.float64)
        self.velocity = np.zeros(6)  # (v in GCS, w in GCS)

    def wrench_gcs(self, action: FloatArray) -> FloatArray:
        """Virtual wrench in the GCS from a normalised action in RCS axes."""
        wrench_rcs = np.asarray(action, dtype=np.float64) * self.params.scale
        rot = self.pose[:3, :3]
        return np.concatenate([rot @ wrench_rcs[:3], rot @ wrench_rcs[3:]])

    def rollout(self, action: FloatArray, ticks: int) -> tuple[FloatArray, FloatArray]:
        """Integrate ``ticks`` control periods under a constant action.

        The wrench is rotated into the GCS once, with the orientation at the
        start of the call (a 20 ms step turns the body by at most 0.3 deg).

        Returns:
            ``(poses, velocities)`` of every tick, shapes (ticks, 4, 4) and
            (ticks, 6).  The state is *not* advanced: call :meth:`commit`.
        """
        dt = self.params.dt
        force = self.wrench_gcs(action)
        velocities = np.empty((ticks, 6))
        v = self.velocity
        for k in range(ticks):  # Eq. (7), literally; 6-vectors, so cheap
            v = v + (force - self._damping * v) * self._inv_mass * dt
            velocities[k] = v
        displacement = np.cumsum(velocities * dt, axis=0)
        poses = np.broadcast_to(np.eye(4), (ticks, 4, 4)).copy()
        poses[:, :3, 3] = self.pose[:3, 3] + displacement[:, :3]
        poses[:, :3, :3] = rotation_vectors_to_matrices(displacement[:, 3:]) @ self.pose[:3, :3]
        return poses, velocities

    def commit(self, pose: FloatArray, velocity: FloatArray) -> None:
        """Adopt a pose and velocity (the last tick actually executed)."""
        self.pose = np.array(pose, dtype=np.float64)
        self.velocity = np.array(velocity, dtype=np.float64)
