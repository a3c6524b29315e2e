"""Demonstrations with disturbed actions (DART): the demonstrator's labels on states off its path.

A clone trained on a demonstrator's own trajectories has seen no state a little off them, and
its small errors compound (``docs/learning.md``: the 50 Hz clones drift out of a sweep).  DART
(Laskey et al. 2017, "DART: Noise Injection for Robust Imitation Learning") records the
demonstrator while its executed actions are disturbed: the states then spread around its path
and each carries the demonstrator's own correction as its label.  Unlike DAgger's shadow
labeller, the demonstrator drives, so its internal state (the move it is running, where that
move ends) always matches the trajectory it labels.

:class:`HeldActionNoise` sits between a recorder and the env: the recorder stores the action
it is given (the demonstrator's, the label) and the env executes that action plus Gaussian
noise, held for ``hold`` steps (a disturbance of 20 ms is filtered out by the body's
mass-damper dynamics; one held for tenths of a second moves the body).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["NOISE_COMPONENTS", "HeldActionNoise", "check_noise"]

#: The disturbed components of the body wrench F_k of Eq. (7): Fx (right) and Fy (up), the
#: plane the searches sweep in.  Fz presses the tool into the door, which the expert reads as the
#: door's resistance, and the moments turn the tool's frame, which the searches hold still
#: (``docs/learning.md`` has what each did to the demonstrator).  A stop component
#: (``stop_action``) is never disturbed.
NOISE_COMPONENTS = (0, 1)
#: Mixed into the episode's seed so that the noise stream is not the env's own.
_NOISE_STREAM = 0x4E015E


def check_noise(std: float, hold: int) -> None:
    """Raise ``ValueError`` unless ``std`` is finite and >= 0 and ``hold`` an integer >= 1."""
    if not (isinstance(std, (int, float)) and math.isfinite(std) and std >= 0.0):
        raise ValueError(f"action noise std={std!r} must be a finite number >= 0")
    if not isinstance(hold, (int, np.integer)) or hold < 1:
        raise ValueError(f"noise hold={hold!r} must be an integer >= 1 (steps)")


class HeldActionNoise(gym.Wrapper[Any, Any, Any, Any]):
    """Execute ``action + noise``, the noise N(0, ``std``^2) per component, redrawn every ``hold`` steps.

    Args:
        env: an env with a ``Box`` action of at least 6 components (the wrench first).
        std: the noise's standard deviation in action units (the action space is [-1, 1]).
        hold: steps each draw is held.

    The noise is a function of the ``reset`` seed (a fixed seed gives the same disturbances);
    ``reset()`` without a seed draws a fresh stream.  The executed action is clipped to the
    action space; ``info["action_noise"]`` is the noise added on that step (zeros past the clip
    are not reported: it is the drawn noise).

    Raises:
        ValueError: ``std`` not finite and >= 0, ``hold`` < 1, or an action space that is not a
            ``Box`` of at least 6 components.
    """

    def __init__(self, env: gym.Env[Any, Any], std: float, hold: int = 25) -> None:
        super().__init__(env)
        check_noise(std, hold)
        space = env.action_space
        if not isinstance(space, gym.spaces.Box) or space.shape is None or space.shape[0] < 6:
            raise ValueError(f"action noise needs a Box action of >= 6 components (the wrench), not {space}")
        self.std = float(std)
        self.hold = int(hold)
        self._rng = np.random.default_rng()
        self._noise = np.zeros(len(NOISE_COMPONENTS))
        self._steps = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env and the noise stream (from ``seed`` when given)."""
        self._rng = np.random.default_rng(None if seed is None else [_NOISE_STREAM, int(seed)])
        self._steps = 0
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step the env with the disturbed action."""
        if self._steps % self.hold == 0:
            if self.std > 0.0:
                self._noise = self._rng.normal(0.0, self.std, len(NOISE_COMPONENTS))
        self._steps += 1
        space = self.env.action_space
        assert isinstance(space, gym.spaces.Box)
        executed = np.array(action, dtype=space.dtype, copy=True)
        executed[list(NOISE_COMPONENTS)] += self._noise.astype(space.dtype)
        executed = np.clip(executed, space.low, space.high)
        obs, reward, terminated, truncated, info = self.env.step(executed)
        info = dict(info)
        info["action_noise"] = self._noise.copy()
        return obs, reward, terminated, truncated, info
