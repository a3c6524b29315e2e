"""hexdoor: a six-parallel-legged robot opens a door by force sensing alone.

Importing the package registers ``HexDoor-v0`` with Gymnasium and, if
``MUJOCO_GL`` is unset, selects headless EGL rendering (set ``MUJOCO_GL=osmesa``
for a pure-software fallback) before MuJoCo is imported.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium

from hexdoor_env.geometry import DEFAULT_GEOMETRY, RobotGeometry
from hexdoor_env.scene import DoorParameters, build_scene

__all__ = ["DEFAULT_GEOMETRY", "DoorParameters", "RobotGeometry", "build_scene"]

if "HexDoor-v0" not in gymnasium.registry:
    gymnasium.register(
        id="HexDoor-v0",
        entry_point="hexdoor_env.door_env:HexDoorEnv",
        max_episode_steps=15000,
    )

from hexdoor_env.phase_envs import register_phase_envs

register_phase_envs()

from hexdoor_env.guarded_envs import register_guarded_envs  # noqa: E402  (after the base id)

register_guarded_envs()

from hexdoor_env.contact_memory import register_memory_envs  # noqa: E402

register_memory_envs()
