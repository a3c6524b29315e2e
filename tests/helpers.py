"""Shared helpers for the tests (simulation set-up, no assertions)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from hexdoor_env import constants as C
from hexdoor_env.geometry import DEFAULT_GEOMETRY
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


def stand_under_small_random_control(physics: HexdoorPhysics, segments: int) -> float:
    """Hold the home stance with +-0.2 mm of random length targets, ``segments`` x 0.1 s.

    Returns the largest closed-chain loop gap met (m).
    """
    rng = np.random.default_rng(0)
    home = DEFAULT_GEOMETRY.home_lengths  # standing_physics builds the default robot
    worst_gap = 0.0
    for _ in range(segments):
        physics.set_chain_length_targets(home + rng.uniform(-2e-4, 2e-4, size=home.shape))
        for _ in range(100):
            mujoco.mj_step(physics.model, physics.data)
        worst_gap = max(worst_gap, physics.loop_gap())
    return worst_gap


def push_door_at(physics: HexdoorPhysics, point_world: np.ndarray, force_world: np.ndarray) -> None:
    """Apply a force at a world point of the door leaf for the next step."""
    d = physics.data
    d.xfrc_applied[physics.door_id, :3] = force_world
    d.xfrc_applied[physics.door_id, 3:] = np.cross(point_world - d.xipos[physics.door_id], force_world)


def door_driver(physics: HexdoorPhysics) -> Callable[[float, float, float], float]:
    """``run(seconds, push, handle_torque)``: step ``seconds`` (1 ms steps), pushing the leaf along
    +x with ``push`` N (0: none) at the point of the face where the handle is now, with
    ``handle_torque`` N m on the handle joint; it returns the widest door angle (rad) met."""
    data = physics.data
    axis = data.site_xpos[physics.handle_axis_site_id].copy()
    push_point = np.array([0.0, axis[1], axis[2]])  # on the leaf face, at the handle
    handle_dof = physics.model.joint(C.HANDLE_HINGE).dofadr[0]

    def run(seconds: float, push: float, handle_torque: float) -> float:
        widest = 0.0
        for _ in range(round(seconds * 1000)):
            data.xfrc_applied[:] = 0.0
            if push:
                push_door_at(physics, push_point, np.array([push, 0.0, 0.0]))
            data.qfrc_applied[:] = 0.0
            data.qfrc_applied[handle_dof] = handle_torque
            mujoco.mj_step(physics.model, data)
            widest = max(widest, physics.door_angle())
        return widest

    return run


def tiny_guarded_training(
    log_folder: Path,
    *,
    hyperparams: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    seed: int = 0,
) -> Any:
    """A 16-move PPO run on the guarded handle search (1 env, 4-move episodes, 3 s horizon)."""
    from hexdoor_env.guarded_envs import GUARDED_LOCATE_HANDLE_ID
    from train.trainer import TrainConfig, train

    return train(
        TrainConfig(
            algo="ppo",
            env_id=GUARDED_LOCATE_HANDLE_ID,
            timesteps=16,
            n_envs=1,
            log_folder=log_folder,
            eval_freq=0,
            eval_episodes=1,
            save_freq=0,
            hyperparams={"n_steps": 16, "batch_size": 16, "n_epochs": 1, **(hyperparams or {})},
            env_kwargs={"horizon_steps": 150, **(env_kwargs or {})},
            max_episode_steps=4,
            progress=False,
            seed=seed,
        )
    )
