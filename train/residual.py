"""Residual policies on top of the paper's expert: ``action = clip(expert(obs) + scale * correction)``.

:class:`ResidualExpertWrapper` is a Gymnasium wrapper around any hexdoor env
(``HexDoor-v0`` or a phase env of :mod:`hexdoor_env.phase_envs`).  Inside it an
:class:`~policies.expert.ExpertPolicy` sees every observation and proposes an
action; the agent's action is a correction in [-1, 1]^6, scaled by ``scale`` and
added to it, and the sum is clipped to the env's [-1, 1]^6.  With a zero
correction the wrapped env behaves exactly as the expert driving the env, so a
residual agent starts at the expert's performance (initialise the policy's
action noise small: ``log_std_init`` in the hyperparameters).

The agent observes the env's observation followed by the expert's proposed action
(6 more floats, ``observe_expert_action=True``): the expert's action summarises its
internal state (its phase, its estimates), all of it computed from past
observations, so the observation stays sensor-only.

Where an env starts mid-task (``expert_start_phase`` on the env, e.g. ``"locate_handle"``
for ``HexDoorLocateHandle-v0``), the expert is warm-started in that phase with the
hand-over and the parameter overrides of :mod:`policies.expert_warm_start` (the door
plane a perfect phase 1 would have measured, from the env's ``handover()``; a search
that reaches the env's farthest handle): :func:`start_expert_at`.  When the expert asks
for a safe stop, the wrapper calls ``declare_blocked()`` on the env, as the evaluation
harness does.

:class:`ResidualPolicy` runs a trained residual model with the expert behind the
harness's policy interface (``reset``/``act``/``phase``/``stop_requested``), for
``HexDoor-v0`` evaluation: ``hexdoor eval --policy train.residual:ResidualPolicy
--policy-kwargs path=logs/ppo/HexDoor-v0_1/best_model.zip``.
"""

from __future__ import annotations

import os
import pickle
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from gymnasium import spaces
from numpy.typing import NDArray

from hexdoor_env.geometry import DEFAULT_GEOMETRY
from policies.expert import ExpertParams, ExpertPolicy
from policies.expert_warm_start import expert_handover, expert_overrides, start_phase

__all__ = ["DEFAULT_SCALE", "ResidualExpertWrapper", "ResidualPolicy", "start_expert_at"]

FloatArray = NDArray[np.float64]
DEFAULT_SCALE = 0.3  # correction at +-1 moves the action by +-0.3 (0.03 m/s, 4.5 deg/s)


def start_expert_at(
    expert: ExpertPolicy,
    phase: str,
    obs: FloatArray,
    handover: Mapping[str, FloatArray] | None = None,
    **overrides: Any,
) -> None:
    """Reset ``expert`` so that its next ``act`` runs the state machine from ``phase``.

    ``"locate_door"`` is the expert's own start (a plain reset).  ``"locate_handle"``
    needs ``handover`` with ``door_normal`` and ``door_point`` (odometry GCS), what
    phases 1-2 leave behind; the robot is taken to stand aligned at the current pose
    (``aligned_start``), as after Eq. (15).

    A thin alias of :meth:`ExpertPolicy.warm_start`.
    """
    expert.warm_start(phase, obs, handover, **overrides)


class ResidualExpertWrapper(gym.Wrapper[FloatArray, NDArray[np.float32], FloatArray, NDArray[np.float32]]):
    """The agent's action corrects the expert's: ``clip(expert(obs) + scale * correction, -1, 1)``.

    Args:
        env: a hexdoor env (its ``unwrapped`` may name ``expert_start_phase`` and offer
            ``handover()``: :mod:`policies.expert_warm_start`).
        scale: weight of the correction (action units per unit of correction).
        expert_params: the expert's parameters (default :class:`ExpertParams`).
        observe_expert_action: append the expert's proposed action to the observation.

    ``info`` adds ``expert_action`` (the proposal for the next step), ``expert_phase``,
    ``residual_correction`` and ``applied_action`` (what the env received this step).
    """

    def __init__(
        self,
        env: gym.Env[FloatArray, NDArray[np.float32]],
        scale: float = DEFAULT_SCALE,
        expert_params: ExpertParams | None = None,
        observe_expert_action: bool = True,
    ) -> None:
        super().__init__(env)
        if not 0.0 < scale <= 2.0:
            raise ValueError(f"scale={scale!r} must be in (0, 2]")
        self.scale = float(scale)
        self.observe_expert_action = bool(observe_expert_action)
        base = env.unwrapped
        self.expert = ExpertPolicy(
            expert_params,
            geometry=getattr(base, "geometry", DEFAULT_GEOMETRY),
            step_dt=float(getattr(base, "frame_skip", 20)) * 1e-3,
        )
        self.start_phase = start_phase(base)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)
        inner = env.observation_space
        assert isinstance(inner, spaces.Box)
        if self.observe_expert_action:
            low = np.concatenate([inner.low, -np.ones(6)])
            high = np.concatenate([inner.high, np.ones(6)])
            self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self._expert_action: FloatArray = np.zeros(6)

    def _observation(self, obs: FloatArray) -> FloatArray:
        if not self.observe_expert_action:
            return obs
        return np.concatenate([obs, self._expert_action.astype(np.float64)])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """Reset the env and the expert (warm-started where the env starts mid-task)."""
        obs, info = self.env.reset(seed=seed, options=options)
        base = self.env.unwrapped
        start_expert_at(self.expert, self.start_phase, obs, expert_handover(base), **expert_overrides(base))
        self._expert_action = np.asarray(self.expert.act(obs), dtype=np.float64)
        info["expert_phase"] = self.expert.phase
        info["expert_action"] = self._expert_action.copy()
        return self._observation(obs), info

    def step(self, action: NDArray[Any]) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        """Apply the corrected expert action; the expert then reads the new observation."""
        correction = np.clip(np.asarray(action, dtype=np.float64).reshape(6), -1.0, 1.0)
        applied = np.clip(self._expert_action + self.scale * correction, -1.0, 1.0).astype(np.float32)
        if self.expert.stop_requested:
            self.env.unwrapped.declare_blocked()  # type: ignore[attr-defined]
        obs, reward, terminated, truncated, info = self.env.step(applied)
        info["residual_correction"] = correction
        info["applied_action"] = applied
        self._expert_action = np.asarray(self.expert.act(obs), dtype=np.float64)
        info["expert_phase"] = self.expert.phase
        info["expert_action"] = self._expert_action.copy()
        return self._observation(obs), float(reward), terminated, truncated, info


class ResidualPolicy:
    """A trained residual model plus the expert, behind the harness's policy interface.

    For ``HexDoor-v0`` (the expert starts at ``locate_door``).  Normalisation statistics
    (``vecnormalize.pkl`` next to the model) and the scale (``config.yml`` of the run,
    found next to the model or one folder up) are picked up when present.

    Args:
        path: the model's ``.zip``.
        scale: the correction scale; default: the run's, else :data:`DEFAULT_SCALE`.
        device: torch device.
    """

    def __init__(self, path: str | os.PathLike[str], scale: float | None = None, device: str = "cpu") -> None:
        import stable_baselines3 as sb3

        self.path = Path(path)
        config = _run_config(self.path)
        algo = str(config.get("algo", "ppo")).upper()
        self.model: Any = getattr(sb3, algo).load(str(self.path), device=device)
        residual = config.get("residual") or {}
        self.scale = float(scale if scale is not None else residual.get("scale", DEFAULT_SCALE))
        self.observe_expert_action = bool(residual.get("observe_expert_action", True))
        self.vecnormalize: Any = None
        norm = self.path.parent / "vecnormalize.pkl"
        if norm.is_file():
            with norm.open("rb") as f:
                self.vecnormalize = pickle.load(f)  # a file the user points us at
            self.vecnormalize.training = False
        self.expert = ExpertPolicy()
        self.reset()

    @property
    def phase(self) -> str:
        """The expert's phase."""
        return self.expert.phase

    @property
    def stop_requested(self) -> bool:
        """The expert's safe-stop request."""
        return self.expert.stop_requested

    @property
    def stop_reason(self) -> str | None:
        """Why the expert stopped."""
        return self.expert.stop_reason

    @property
    def estimates(self) -> dict[str, Any]:
        """The expert's estimates."""
        return self.expert.estimates

    def reset(self) -> None:
        """Start a new episode."""
        self.expert.reset()

    def warm_start(
        self, phase: str, obs: NDArray[Any], handover: Mapping[str, FloatArray] | None, **overrides: Any
    ) -> None:
        """Resume the expert in ``phase`` (a phase env's start): :meth:`ExpertPolicy.warm_start`."""
        self.expert.warm_start(phase, np.asarray(obs, dtype=np.float64), handover, **overrides)

    def act(self, obs: NDArray[Any]) -> NDArray[np.float64]:
        """The corrected expert action for one observation."""
        obs = np.asarray(obs, dtype=np.float64)
        proposal = self.expert.act(obs).astype(np.float64)
        return self._corrected(obs, proposal)

    def _corrected(self, obs: FloatArray, proposal: FloatArray) -> NDArray[np.float64]:
        """``clip(proposal + scale * correction(obs, proposal))``, as in training."""
        agent_obs = np.concatenate([obs, proposal]) if self.observe_expert_action else obs
        batch = agent_obs[None, :]
        if self.vecnormalize is not None:
            batch = np.asarray(self.vecnormalize.normalize_obs(batch))
        correction, _ = self.model.predict(batch, deterministic=True)
        correction = np.clip(np.asarray(correction, dtype=np.float64).reshape(-1, 6)[0], -1.0, 1.0)
        return np.clip(proposal + self.scale * correction, -1.0, 1.0)


def _run_config(model_path: Path) -> dict[str, Any]:
    for folder in (model_path.parent, model_path.parent.parent):
        path = folder / "config.yml"
        if path.is_file():
            loaded = yaml.safe_load(path.read_text(encoding="utf-8"))
            return loaded if isinstance(loaded, dict) else {}
    return {}
