"""The paper's handle and door searches written as guarded moves, for the decision-level envs.

:class:`GuardedSearchPolicy` drives ``HexDoorLocateHandleGuarded-v0`` and
``HexDoorLocateDoorGuarded-v0`` (:mod:`hexdoor_env.guarded_envs`) with their discrete action
(direction, distance).  It reads only the decision-level observation (the last move's
outcome, the contact history, the tool tip), as a learned policy would, and shows what the
interface allows a hand-written search to do:

* handle search (Eqs 16-17 as long sweeps): touch the door, back off 2 cm into the door-lever
  gap, sweep right up to ``search_range``; a pulse against the sweep is the lever's neck: back
  5 cm along the lever and drop onto it.  Nothing to the right: sweep back through the start
  and on to the left.
* door search (Eqs 8-9): three forward touches with the body raised 0.1 m, A, then 0.2 m left
  of it, then 0.2 m below that, backing off 0.2 m before each side step (the expert's route).

It is a reference for the interface, not the paper's expert (``policies/expert.py`` at 50 Hz).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexdoor_env.door_env import OBSERVATION_SIZE
from hexdoor_env.guarded_envs import DIRECTION_NAMES, DISTANCES, MOVE_OUTCOMES

__all__ = ["GuardedSearchPolicy", "door_search", "door_search_compact", "handle_search_compact"]


def _move(direction: str, distance: float) -> NDArray[np.int64]:
    return np.array([DIRECTION_NAMES.index(direction), DISTANCES.index(distance)], dtype=np.int64)


class GuardedSearchPolicy:
    """A scripted search on the decision-level envs (see the module docstring).

    Args:
        task: ``"locate_handle"`` or ``"locate_door"``.
        search_range: m, sideways reach of the handle search on each side of the start.
        base_observation: as the env's argument (the observation holds the 50 Hz one).
    """

    def __init__(
        self, task: str = "locate_handle", search_range: float = 1.6, *, base_observation: bool = True
    ) -> None:
        if task not in ("locate_handle", "locate_door"):
            raise ValueError(f"task={task!r} must be 'locate_handle' or 'locate_door'")
        self.task = task
        self.search_range = float(search_range)
        # Offsets into the decision-level observation (GuardedMoveEnv.observation_structure).
        self._tip = OBSERVATION_SIZE if base_observation else 6
        self._outcome = self._tip + 3 + 5
        self.stop_requested = False
        self.stop_reason: str | None = None
        self.estimates: dict[str, Any] = {}
        self.reset()

    def reset(self) -> None:
        """A new episode."""
        self.phase = "touch_door" if self.task == "locate_handle" else "touch"
        self._start_x: float | None = None
        self._side = 1.0  # +1: sweeping right
        self._touches = 0
        self._last_action: NDArray[np.int64] | None = None

    def act(self, obs: NDArray[Any]) -> NDArray[np.int64]:
        """The next move for a decision-level observation."""
        obs = np.asarray(obs, dtype=np.float64)
        outcome = (
            MOVE_OUTCOMES[int(np.argmax(obs[self._outcome : self._outcome + 3]))]
            if self._last_action is not None
            else None
        )
        tip_x = float(obs[self._tip])
        if self._start_x is None:
            self._start_x = tip_x
        action = self._handle(outcome, tip_x) if self.task == "locate_handle" else self._door(outcome)
        self._last_action = action
        return action

    def predict(
        self,
        observation: NDArray[Any],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.int64], Any]:
        """Stable-Baselines3 ``predict`` for a single environment."""
        if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
            self.reset()
        obs = np.asarray(observation)
        single = obs.ndim == 1
        action = self.act(obs if single else obs[0])
        return (action if single else action[None]), state

    # -- the handle search ---------------------------------------------------------
    def _handle(self, outcome: str | None, tip_x: float) -> NDArray[np.int64]:
        assert self._start_x is not None
        if self.phase == "touch_door":
            if outcome == "pulse":
                self.phase = "into_gap"
                return _move("back", 0.02)
            return _move("forward", 0.2)
        if self.phase == "into_gap":
            self.phase = "sweep"
            return self._sweep(tip_x)
        if self.phase == "sweep":
            if outcome == "pulse":
                self.phase = "drop"
                return _move("left" if self._side > 0 else "right", 0.05)
            return self._sweep(tip_x)
        if self.phase == "drop":
            self.phase = "on_lever"
            return _move("down", 0.1)
        # on_lever: the drop found nothing: not a handle; back up and search the other way.
        self.phase = "into_gap"
        self._side = -self._side
        return _move("up", 0.1)

    def _sweep(self, tip_x: float) -> NDArray[np.int64]:
        assert self._start_x is not None
        reach = (tip_x - self._start_x) * self._side
        if self._side > 0 and reach >= self.search_range - 0.05:
            self._side = -1.0  # nothing to the right: back through the start and on to the left
            reach = (tip_x - self._start_x) * self._side
        remaining = self.search_range - reach
        distance = next((d for d in DISTANCES if d >= remaining), DISTANCES[-1])
        return _move("right" if self._side > 0 else "left", distance)

    # -- the door search --------------------------------------------------------------
    def _door(self, outcome: str | None) -> NDArray[np.int64]:
        # As the expert's Eq. (8) route: A and B with the body raised 0.1 m (the rod above the
        # handle band), C 0.2 m lower (below it); 0.2 m back before each side step.
        if self.phase == "touch":
            if self._last_action is None:
                self.phase = "raise"
                return _move("up", 0.1)
            if outcome == "pulse" and self._last_action[0] == DIRECTION_NAMES.index("forward"):
                self._touches += 1
                self.phase = "back"
                return _move("back", 0.2)
            return _move("forward", 1.6 if self._touches == 0 else 0.4)
        if self.phase == "raise":
            self.phase = "touch"
            return _move("forward", 1.6)
        if self.phase == "back":
            self.phase = "touch"
            return _move("left", 0.2) if self._touches == 1 else _move("down", 0.2)
        self.phase = "touch"
        return _move("forward", 0.4)


# Zero-argument factories for ``hexdoor eval --policy`` and ``hexdoor demos --policy``
# (``policies.guarded_search:door_search``); "compact" reads the observation of an env made with
# ``base_observation=False``.
def door_search() -> GuardedSearchPolicy:
    """The scripted door-plane search on ``HexDoorLocateDoorGuarded-v0``."""
    return GuardedSearchPolicy("locate_door")


def door_search_compact() -> GuardedSearchPolicy:
    """The scripted door-plane search on ``HexDoorLocateDoorGuarded-v0`` with ``base_observation=False``."""
    return GuardedSearchPolicy("locate_door", base_observation=False)


def handle_search_compact() -> GuardedSearchPolicy:
    """The scripted handle search on ``HexDoorLocateHandleGuarded-v0`` with ``base_observation=False``."""
    return GuardedSearchPolicy("locate_handle", base_observation=False)
