"""Shared helpers for the tests (simulation set-up, no assertions)."""

from __future__ import annotations

import mujoco
import numpy as np

from hexdoor_env import constants as C
from hexdoor_env.physics import HexdoorPhysics
from hexdoor_env.scene import build_scene


def standing_physics(**door: object) -> HexdoorPhysics:
    """A scene reset to ``home`` with ``mj_forward`` done."""
    model = build_scene(**door)  # type: ignore[arg-type]
    physics = HexdoorPhysics(model)
    mujoco.mj_resetDataKeyframe(model, physics.data, model.key(C.HOME_KEY).id)
    mujoco.mj_forward(model, physics.data)
    return physics


def warnings_raised(data: mujoco.MjData) -> dict[str, int]:
    """MuJoCo warnings with a non-zero count, by name."""
    return {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(data.warning) if w.number > 0}


def settle(physics: HexdoorPhysics, seconds: float) -> None:
    """Step the simulation for ``seconds`` with the current controls."""
    for _ in range(round(seconds / physics.model.opt.timestep)):
        mujoco.mj_step(physics.model, physics.data)


def push_door_at(physics: HexdoorPhysics, point_world: np.ndarray, force_world: np.ndarray) -> None:
    """Apply a force at a world point of the door leaf for the next step."""
    d = physics.data
    d.xfrc_applied[physics.door_id, :3] = force_world
    d.xfrc_applied[physics.door_id, 3:] = np.cross(point_world - d.xipos[physics.door_id], force_world)
