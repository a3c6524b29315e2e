"""The 6-axis force/torque sensor: gravity compensation and the sensor model.

Sign convention (what every consumer of hexdoor sees)
-----------------------------------------------------
The sensor site ``ft_sensor`` is mounted with its axes along the paper's RCS
(X right, Y up, Z back).  :func:`contact_wrench` turns MuJoCo's raw reading
(the wrench the robot body exerts on the tool, see MuJoCo's ``force`` and
``torque`` sensors) into the **wrench the environment exerts on the tool**,
in RCS axes, torque about the sensor origin, with the tool's own weight
removed.  Pushing the door forward (along ``-Z_R``) therefore reads a positive
``F_z``: the door pushes the tool back.  Pressing the lever down reads a
positive ``F_y``.  Tool inertia while the body accelerates is not compensated
(a real robot cannot do it exactly either); it shows up as a small
pseudo-noise.

The sensor model adds Gaussian noise and a constant bias and saturates at the
rated range.  The default range is that of an ATI Mini58 in its SI-700-30
calibration (+-700 N, +-30 N m; from the datasheet as remembered, unchecked).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

GRAVITY = 9.81  # m/s^2

#: Gravity in the paper's ground frame (Y_G is up).
GRAVITY_GCS: FloatArray = np.array([0.0, -GRAVITY, 0.0])


def tare_statistics(readings: list[FloatArray]) -> tuple[FloatArray, float]:
    """Bias and noise of wrench readings taken in free air (a tare).

    The bias is the readings' mean (6); the noise is the largest per-axis sample standard
    deviation of the force (N), from which a touch threshold is set (a few sigma).
    """
    arr = np.array(readings)
    return arr.mean(axis=0), float(arr[:, :3].std(axis=0, ddof=1).max())


def contact_wrench(
    raw_force: FloatArray,
    raw_torque: FloatArray,
    rot_gcs_rcs: FloatArray,
    tool_mass: float,
    tool_com_rcs: FloatArray,
) -> FloatArray:
    """Gravity-compensated wrench of the environment on the tool (RCS, 6-vector).

    Args:
        raw_force: MuJoCo ``force`` sensor at the RCS-aligned site (N).
        raw_torque: MuJoCo ``torque`` sensor at the same site (N m).
        rot_gcs_rcs: the body orientation ``^G_R R`` the robot believes (from its
            own kinematics), used to know where gravity points.
        tool_mass: mass of everything behind the sensor (kg).
        tool_com_rcs: its centre of mass relative to the sensor origin, RCS axes (m).
    """
    weight = tool_mass * (np.asarray(rot_gcs_rcs).T @ GRAVITY_GCS)
    force = -np.asarray(raw_force) - weight
    torque = -np.asarray(raw_torque) - np.cross(tool_com_rcs, weight)
    return np.concatenate([force, torque])


@dataclass(frozen=True)
class FTSensorModel:
    """Noise, bias and saturation of the F/T reading (all in RCS axes)."""

    force_noise_std: float = 0.3  # N, per axis
    torque_noise_std: float = 0.01  # N m, per axis
    bias: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # N, N m
    force_range: float = 700.0  # N, saturation of each force axis
    torque_range: float = 30.0  # N m, saturation of each torque axis

    def __post_init__(self) -> None:
        for name in ("force_noise_std", "torque_noise_std"):
            value = getattr(self, name)
            if not np.isfinite(value) or not 0.0 <= value <= 50.0:
                raise ValueError(f"{name}={value!r} outside the allowed range [0, 50]")
        for name in ("force_range", "torque_range"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name}={value!r} must be > 0")
        if len(self.bias) != 6 or not np.all(np.isfinite(self.bias)):
            raise ValueError(f"bias={self.bias!r} must be 6 finite numbers (N, N m)")

    @property
    def limits(self) -> FloatArray:
        """Saturation limit of each of the 6 axes."""
        return np.array([self.force_range] * 3 + [self.torque_range] * 3)

    def measure(self, wrench: FloatArray, rng: np.random.Generator) -> tuple[FloatArray, bool]:
        """The sensor's reading of ``wrench`` and whether any axis saturated."""
        std = np.array([self.force_noise_std] * 3 + [self.torque_noise_std] * 3)
        noisy = np.asarray(wrench) + np.asarray(self.bias) + std * rng.standard_normal(6)
        limits = self.limits
        saturated = bool(np.any(np.abs(noisy) >= limits))
        return np.clip(noisy, -limits, limits), saturated


# ---------------------------------------------------------------------------
# The per-step fast paths of the two numpy references above, on Python floats
# ---------------------------------------------------------------------------
# They have no C kernel: on six values numpy's per-call overhead is the whole cost, and Python
# floats remove most of it.  tests/test_speed_paths.py checks that they give the references' bits.
Floats = list[float]


def contact_wrench_floats(
    raw_force: Floats, raw_torque: Floats, rot_row_y: Floats, tool_mass: float, tool_com_rcs: Floats
) -> Floats:
    """:func:`contact_wrench` on Python floats, operation for operation (so the same bits).

    ``rot_row_y`` is the second row of ``^G_R R`` (the weight ``m R^T g`` with
    ``g = (0, -g, 0)`` is ``m (-g)`` times it).  It runs every env step, where ``np.cross``
    on two 3-vectors alone costs ~30 us.
    """
    fx, fy, fz = raw_force
    tx, ty, tz = raw_torque
    r10, r11, r12 = rot_row_y
    m = tool_mass
    wx, wy, wz = m * (r10 * -GRAVITY), m * (r11 * -GRAVITY), m * (r12 * -GRAVITY)
    cx, cy, cz = tool_com_rcs
    return [
        -fx - wx,
        -fy - wy,
        -fz - wz,
        -tx - (cy * wz - cz * wy),
        -ty - (cz * wx - cx * wz),
        -tz - (cx * wy - cy * wx),
    ]


class SensorReadout:
    """:meth:`FTSensorModel.measure` on six Python floats, the model's constants taken once.

    The same arithmetic in the same order (so the same bits and the same random draws); it runs
    every env step, where building four small arrays and ``np.clip`` cost more than the maths.
    """

    def __init__(self, model: FTSensorModel) -> None:
        self.model = model
        self.bias = np.asarray(model.bias, dtype=np.float64).tolist()
        self.std = [float(model.force_noise_std)] * 3 + [float(model.torque_noise_std)] * 3
        self.limits = model.limits.tolist()

    def measure(self, wrench: Floats, rng: np.random.Generator) -> tuple[Floats, bool]:
        """The sensor's reading of ``wrench`` and whether any axis saturated."""
        reading = []
        saturated = False
        for w, b, s, z, limit in zip(
            wrench, self.bias, self.std, rng.standard_normal(6).tolist(), self.limits, strict=True
        ):
            noisy = w + b + s * z
            saturated = saturated or abs(noisy) >= limit
            reading.append(min(max(noisy, -limit), limit))  # np.clip, NaN included
        return reading, saturated
