"""A sensor-only search memory for the 50 Hz envs: what a searcher has felt and where it has been.

A 50 Hz policy sees one observation (49 floats: the F/T wrench and proprioception) and nothing
of its past, while the paper's searches are decided by their past: whether the door has been
touched, how far the tool has backed off from it, which way and how far a sweep has gone, where
the neck pushed back.  :class:`ContactMemory` keeps that from the observation stream alone and
lays it out as extra observation parts, which :class:`HexDoorLocateHandleMemoryEnv` and
:class:`HexDoorLocateDoorMemoryEnv` (ids ``HexDoorLocateHandleMemory-v0`` and
``HexDoorLocateDoorMemory-v0``) append to the phase envs' observation.

The memory, per step:

* **Tare.** The wrench's mean over the episode's first ``tare_steps`` observations is its bias
  (the expert holds still for its tare over the same steps); the threshold is
  ``max(touch_force, 5 sigma)`` of the force there (``touch_force``: ``EVENT_FORCE``, 10 N).
  No contact is detected before.
* **Contact events.** An event begins where the bias-free force rises above the threshold
  and ends where it falls below half of it.  It is kept with the tool tip where it began and
  the force of largest magnitude during it (its direction and size).
* **Explored extent.** The lowest and highest tool tip per odometry axis.

Everything is in the odometry frame (the robot's frame at the episode's start), from the
observation's own parts: no contact, door or handle state of the simulation.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle
from numpy.typing import NDArray

from hexdoor_env.door_env import OBSERVATION_SIZE, OBSERVATION_SLICES
from hexdoor_env.ft_sensor import tare_statistics
from hexdoor_env.geometry import DEFAULT_GEOMETRY, RobotGeometry
from hexdoor_env.phase_envs import (
    LOCATE_DOOR_STEPS,
    LOCATE_HANDLE_STEPS,
    HexDoorLocateDoorEnv,
    HexDoorLocateHandleEnv,
)
from hexdoor_env.touches import observed_tool_tip

__all__ = [
    "CONTACT_SLOT",
    "EVENT_FORCE",
    "MEMORY_ENV_IDS",
    "ContactMemory",
    "HexDoorLocateDoorMemoryEnv",
    "HexDoorLocateHandleMemoryEnv",
    "memory_structure",
    "register_memory_envs",
]

FloatArray = NDArray[np.float64]

#: Floats per contact slot: tip at the event relative to the current tip (3, m), the peak
#: force's direction (3, RCS), its size / threshold, and 1 (0 in an empty slot).
CONTACT_SLOT = 8
#: N, the least event threshold: between the gait's single-step spikes and the peaks of real contacts, so
#: the memory needs no settling rules (measurements: docs/learning.md#tools, *A search memory at 50 Hz*).
EVENT_FORCE = 10.0


def memory_structure(contact_history: int) -> dict[str, int]:
    """The memory's observation parts and their sizes, in order (after the env's own)."""
    return {
        "ft_tared": 6,
        "tool_tip": 3,
        "in_contact": 1,
        "contacts": CONTACT_SLOT * contact_history,
        "explored": 6,
        "progress": 3,
    }


class ContactMemory:
    """The search memory of one episode, updated from each 50 Hz observation (module docstring).

    Args:
        contact_history: K, the contact events kept (newest first in the observation).
        touch_force: N, the least event threshold (``EVENT_FORCE``).
        tare_steps: observations averaged into the wrench's bias.
        geometry: the robot's dimensions (the tool tip in the RCS).
        step_dt: s per observation (the env's ``frame_skip`` control periods).

    Observation parts (:func:`memory_structure`): ``ft_tared`` (6: the wrench less its bias),
    ``tool_tip`` (3, odometry, m), ``in_contact`` (1: 1 during an event), ``contacts`` (8 K,
    ``CONTACT_SLOT``), ``explored`` (6: lowest, then highest tip per axis, relative to the tip,
    m) and ``progress`` (3: m the tip has travelled since the last event ended, s since the
    last event began / 10, s since reset / 100; with no event yet both count from reset).
    """

    def __init__(
        self,
        contact_history: int = 4,
        *,
        touch_force: float = EVENT_FORCE,
        tare_steps: int = 10,
        geometry: RobotGeometry = DEFAULT_GEOMETRY,
        step_dt: float = 0.02,
    ) -> None:
        if int(contact_history) < 1:
            raise ValueError(f"contact_history={contact_history!r} must be >= 1")
        if not (math.isfinite(touch_force) and touch_force > 0.0):
            raise ValueError(f"touch_force={touch_force!r} N must be > 0")
        if int(tare_steps) < 2:
            raise ValueError(f"tare_steps={tare_steps!r} must be >= 2 (the noise needs two readings)")
        self.contact_history = int(contact_history)
        self.touch_force = float(touch_force)
        self.tare_steps = int(tare_steps)
        self.geometry = geometry
        self.step_dt = float(step_dt)
        self.structure = memory_structure(self.contact_history)
        self.size = sum(self.structure.values())
        self.reset()

    def reset(self) -> None:
        """Forget the episode."""
        self._readings: list[FloatArray] = []
        self.bias = np.zeros(6)
        self.threshold = math.inf  # no events before the tare
        self.events: list[tuple[FloatArray, FloatArray]] = []  # (tip at the start, peak force), newest last
        self.in_contact = False
        self.tip = np.zeros(3)
        self.tip_min = np.full(3, np.inf)
        self.tip_max = np.full(3, -np.inf)
        self.steps = 0
        self.since_event_m = 0.0
        self.event_step = 0

    def update(self, obs: FloatArray) -> None:
        """Take in the next observation (the reset's, then every step's)."""
        wrench = np.asarray(obs[OBSERVATION_SLICES["ft_wrench"]], dtype=np.float64)
        tip = observed_tool_tip(obs, self.geometry)
        if self.steps > 0:
            self.since_event_m += float(np.linalg.norm(tip - self.tip))
        self.tip = tip
        self.tip_min = np.minimum(self.tip_min, tip)
        self.tip_max = np.maximum(self.tip_max, tip)
        self.steps += 1
        if len(self._readings) < self.tare_steps:
            self._tare(wrench)
            return
        force = wrench[:3] - self.bias[:3]
        magnitude = float(np.linalg.norm(force))
        if not self.in_contact and magnitude > self.threshold:
            self.in_contact = True
            self.events.append((tip.copy(), force.copy()))
            self.event_step = self.steps
        elif self.in_contact:
            if magnitude > float(np.linalg.norm(self.events[-1][1])):
                self.events[-1] = (self.events[-1][0], force.copy())
            if magnitude < 0.5 * self.threshold:
                self.in_contact = False
                self.since_event_m = 0.0
        if len(self.events) > self.contact_history:
            del self.events[0]

    def _tare(self, wrench: FloatArray) -> None:
        self._readings.append(wrench.copy())
        if len(self._readings) == self.tare_steps:
            self.bias, noise = tare_statistics(self._readings)
            self.threshold = max(self.touch_force, 5.0 * noise)

    def features(self, obs: FloatArray) -> FloatArray:
        """The memory's observation parts for the current step (``obs``: its observation)."""
        wrench = np.asarray(obs[OBSERVATION_SLICES["ft_wrench"]], dtype=np.float64)
        threshold = self.threshold if math.isfinite(self.threshold) else self.touch_force
        slots = np.zeros((self.contact_history, CONTACT_SLOT))
        for k, (tip, force) in enumerate(reversed(self.events)):
            magnitude = float(np.linalg.norm(force))
            unit = force / magnitude if magnitude > 0.0 else np.zeros(3)
            slots[k] = [*(tip - self.tip), *unit, magnitude / threshold, 1.0]
        seconds = self.steps * self.step_dt
        since_event_s = (self.steps - self.event_step) * self.step_dt
        out = np.concatenate(
            [
                wrench - self.bias,
                self.tip,
                [1.0 if self.in_contact else 0.0],
                slots.ravel(),
                self.tip_min - self.tip,
                self.tip_max - self.tip,
                [self.since_event_m, since_event_s / 10.0, seconds / 100.0],
            ]
        )
        return np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)


class _WithContactMemory:
    """A phase env whose observation is its own 49 floats followed by a :class:`ContactMemory`'s parts.

    Mixed in before a phase env class (:class:`HexDoorLocateHandleMemoryEnv`,
    :class:`HexDoorLocateDoorMemoryEnv`): the physics, the actions, the rewards, ``info`` and
    the episode's end are the phase env's; the memory reads only its observation stream.
    """

    observation_space: Any
    observation_structure: dict[str, int]
    geometry: RobotGeometry
    frame_skip: int
    controller: Any

    def __init__(
        self, *, contact_history: int = 4, memory_touch_force: float = EVENT_FORCE, **kwargs: Any
    ) -> None:
        super().__init__(**kwargs)  # the phase env's keywords
        EzPickle.__init__(
            self,  # type: ignore[arg-type]  # an EzPickle through the phase env
            contact_history=contact_history,
            memory_touch_force=memory_touch_force,
            **kwargs,
        )
        self.memory = ContactMemory(
            contact_history,
            touch_force=memory_touch_force,
            geometry=self.geometry,
            step_dt=self.frame_skip * self.controller.dt,
        )
        self.observation_structure = {**self.observation_structure, **self.memory.structure}
        size = OBSERVATION_SIZE + self.memory.size
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float64)

    def reset(self, **kwargs: Any) -> tuple[FloatArray, dict[str, Any]]:
        obs, info = super().reset(**kwargs)  # type: ignore[misc]
        self.memory.reset()
        self.memory.update(obs)
        return self._with_memory(obs), info

    def step(self, action: Any) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = super().step(action)  # type: ignore[misc]
        self.memory.update(obs)
        return self._with_memory(obs), reward, terminated, truncated, info

    def _with_memory(self, obs: FloatArray) -> FloatArray:
        return np.concatenate([obs, self.memory.features(obs)])


class HexDoorLocateHandleMemoryEnv(_WithContactMemory, HexDoorLocateHandleEnv):
    """``HexDoorLocateHandle-v0`` whose observation adds the search memory (module docstring).

    Observation: ``Box(-inf, inf, (49 + 19 + 8 K,))``, laid out in ``observation_structure``:
    the phase env's 49 floats, then ``ft_tared``, ``tool_tip``, ``in_contact``, ``contacts``,
    ``explored`` and ``progress`` (:class:`ContactMemory`).  Arguments: the phase env's, and
    ``contact_history`` (K, default 4) and ``memory_touch_force`` (N, default ``EVENT_FORCE``:
    the least event threshold).  Everything else is ``HexDoorLocateHandle-v0``'s.
    """


class HexDoorLocateDoorMemoryEnv(_WithContactMemory, HexDoorLocateDoorEnv):
    """``HexDoorLocateDoor-v0`` whose observation adds the search memory.

    As :class:`HexDoorLocateHandleMemoryEnv`, on the door-plane search.
    """


#: The 50 Hz phase envs with the contact memory: id -> (class name, 50 Hz steps per episode).
MEMORY_ENV_IDS = {
    "HexDoorLocateHandleMemory-v0": ("HexDoorLocateHandleMemoryEnv", LOCATE_HANDLE_STEPS),
    "HexDoorLocateDoorMemory-v0": ("HexDoorLocateDoorMemoryEnv", LOCATE_DOOR_STEPS),
}


def register_memory_envs() -> None:
    """Register the ids of :data:`MEMORY_ENV_IDS` with Gymnasium (idempotent)."""
    for env_id, (cls, steps) in MEMORY_ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"hexdoor_env.contact_memory:{cls}", max_episode_steps=steps)
