"""A tiny scripted policy with the expert's interface, used to test the evaluation harness.

:class:`ScriptedPolicy` walks straight ahead (``-Z_R``) until the F/T sensor reads a push
back along ``+Z_R`` above a threshold, then asks for a deliberate safe stop.  It exercises
every hook the harness relies on (``phase``, ``stop_requested``, ``stop_reason``,
``estimates``, ``reset``, ``act``, ``predict``) without depending on the expert's logic.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Default parameters: forward drive (fraction of the action range, 0.3 = 0.03 m/s) and the
#: force along obs[2] (N, the door pushing the tool back along +Z_R) that ends the approach.
DEFAULT_PARAMS: dict[str, float] = {"speed": 0.3, "touch_force": 30.0}

_FZ = 2  # obs index of the wrench's Z_R force (N)


class ScriptedPolicy:
    """Walk forward until the tool is pushed back, then request a stop.

    Phases: ``"approach"`` while walking, ``"stopped"`` once the touch is seen
    (``stop_requested`` is then true with ``stop_reason == "touched"``).  It
    estimates nothing (``estimates == {}``).

    Args:
        params: overrides of :data:`DEFAULT_PARAMS` (``speed``, ``touch_force``).
    """

    def __init__(self, params: Mapping[str, float] | None = None) -> None:
        merged = dict(DEFAULT_PARAMS)
        if params:
            unknown = set(params) - set(DEFAULT_PARAMS)
            if unknown:
                raise ValueError(f"unknown ScriptedPolicy parameter(s) {sorted(unknown)}")
            merged.update(params)
        self.params = merged
        self.phase = "approach"
        self.stop_requested = False
        self.stop_reason: str | None = None
        self.estimates: dict[str, Any] = {}
        self._batch: list[ScriptedPolicy] = []
        self.reset()

    def reset(self) -> None:
        """Start a new episode."""
        self.phase = "approach"
        self.stop_requested = False
        self.stop_reason = None
        self.estimates = {}

    def act(self, obs: NDArray[Any]) -> NDArray[np.float32]:
        """One action ``(6,)`` in [-1, 1] for one observation."""
        obs = np.asarray(obs, dtype=np.float64)
        if self.phase == "approach" and obs[_FZ] > self.params["touch_force"]:
            self.phase = "stopped"
            self.stop_requested = True
            self.stop_reason = "touched"
        action = np.zeros(6, dtype=np.float32)
        if self.phase == "approach":
            action[2] = -float(self.params["speed"])  # forward is -Z_R
        return action

    def predict(
        self,
        observation: NDArray[Any],
        state: Any = None,
        episode_start: NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        """SB3-style batched prediction: one independent copy of the policy per env.

        Args:
            observation: ``(n_envs, obs_dim)`` (or a single ``(obs_dim,)`` observation).
            state: unused (returned unchanged).
            episode_start: ``(n_envs,)`` booleans; true resets that env's copy.
            deterministic: unused (the policy is deterministic).

        Returns:
            ``(actions, state)``, actions of shape ``(n_envs, 6)`` (or ``(6,)``).
        """
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim == 1:
            if episode_start is not None and bool(np.asarray(episode_start).ravel()[0]):
                self.reset()
            return self.act(obs), state
        n = obs.shape[0]
        if len(self._batch) != n:
            self._batch = [ScriptedPolicy(self.params) for _ in range(n)]
        starts = np.zeros(n, dtype=bool) if episode_start is None else np.asarray(episode_start, dtype=bool)
        actions = np.empty((n, 6), dtype=np.float32)
        for i, policy in enumerate(self._batch):
            if starts[i]:
                policy.reset()
            actions[i] = policy.act(obs[i])
        return actions, state
