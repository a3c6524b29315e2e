"""The paper's kinematics against the closed-chain physics."""

from __future__ import annotations

import mujoco
import numpy as np

from hexdoor_env import kinematics
from hexdoor_env.body_control import rotation_vectors_to_matrices
from hexdoor_env.frames import homogeneous, rot_x, rot_y
from tests.helpers import settle, standing_physics


def _angle_between(a: np.ndarray, b: np.ndarray) -> float:
    cos = (np.trace(a.T @ b) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def rotation_vector(rot: np.ndarray) -> np.ndarray:
    """Axis times angle of a rotation matrix (angles below pi)."""
    angle = np.arccos(np.clip((np.trace(rot) - 1.0) / 2.0, -1.0, 1.0))
    if angle < 1e-12:
        return np.zeros((1, 3))
    axis = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]]) / (
        2 * np.sin(angle)
    )
    return (axis * angle)[None, :]


def _targets(count: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Body offsets of several cm, yaw (about Y_R) and pitch (about X_R) of several degrees."""
    out = []
    for _ in range(count):
        offset = rng.uniform([-0.05, -0.04, -0.05], [0.05, 0.04, 0.05])
        yaw, pitch = np.deg2rad(rng.uniform(-5.0, 5.0, 2))
        out.append(homogeneous(rot_y(yaw) @ rot_x(pitch), offset))
    return out


def test_ik_commands_put_the_simulated_body_on_target() -> None:
    physics = standing_physics()
    model, data = physics.model, physics.data
    settle(physics, 0.3)
    home = physics.body_pose()
    feet = physics.feet()
    # Command in the GCS; the target is a displacement of the body from its settled pose.
    errors_mm, errors_deg, fk_mm = [], [], []
    rng = np.random.default_rng(42)
    current = home.copy()
    for delta in _targets(20, rng):
        target = home @ delta
        start = current
        for k in range(1000):  # 1 s smooth ramp, then 0.5 s hold
            s = min(1.0, k / 1000.0)
            s = s * s * (3.0 - 2.0 * s)
            pose = start.copy()
            pose[:3, 3] = start[:3, 3] + s * (target[:3, 3] - start[:3, 3])
            rel = start[:3, :3].T @ target[:3, :3]
            pose[:3, :3] = start[:3, :3] @ rotation_vectors_to_matrices(s * rotation_vector(rel))[0]
            physics.set_chain_length_targets(kinematics.inverse_kinematics(pose, feet))
            mujoco.mj_step(model, data)
        settle(physics, 0.5)
        current = target
        actual = physics.body_pose()
        errors_mm.append(1e3 * np.linalg.norm(actual[:3, 3] - target[:3, 3]))
        errors_deg.append(_angle_between(actual[:3, :3], target[:3, :3]))
        # Forward kinematics of the measured lengths against the simulated feet, body frame.
        feet_body = (physics.feet() - actual[:3, 3]) @ actual[:3, :3]
        fk = kinematics.feet_in_body(physics.chain_lengths())
        fk_mm.append(1e3 * np.max(np.linalg.norm(fk - feet_body, axis=1)))
    print(f"pose error max {max(errors_mm):.2f} mm {max(errors_deg):.3f} deg; FK max {max(fk_mm):.4f} mm")
    assert max(errors_mm) < 3.0
    assert max(errors_deg) < 0.3
    assert max(fk_mm) < 2.0
