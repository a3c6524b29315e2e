"""A saved Stable-Baselines3 (or sb3-contrib) model behind the expert's policy interface.

:class:`SB3PolicyAdapter` loads the model, guesses its algorithm, and feeds it each observation
as training did (VecNormalize statistics, frame stacking from the run's ``config.yml``, found by
:func:`model_run_config`).
"""

from __future__ import annotations

import importlib
import json
import os
import pickle
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from gymnasium import spaces
from numpy.typing import NDArray

#: SB3 algorithms tried on a saved model: the class, the policy module that identifies it, its package.
_SB3_ALGOS: tuple[tuple[str, str, str], ...] = (
    ("PPO", "stable_baselines3.common.policies", "stable_baselines3"),
    ("SAC", "stable_baselines3.sac.policies", "stable_baselines3"),
    ("TD3", "stable_baselines3.td3.policies", "stable_baselines3"),
    ("A2C", "stable_baselines3.common.policies", "stable_baselines3"),
    ("DDPG", "stable_baselines3.td3.policies", "stable_baselines3"),
    ("DQN", "stable_baselines3.dqn.policies", "stable_baselines3"),
    ("RecurrentPPO", "sb3_contrib.common.recurrent.policies", "sb3_contrib"),
)
_VECNORMALIZE_FILE = "vecnormalize.pkl"
#: A training run's settings (train/trainer.py), next to its best model or one folder up from these.
_RUN_CONFIG_FILE = "config.yml"
_RUN_SUBFOLDERS = ("final", "checkpoints")
#: A checkpoint and its VecNormalize statistics, as CheckpointCallback names them.
_CHECKPOINT = re.compile(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps\.zip$")
_IN_WORKER = False  # set in worker processes, which run single-threaded torch


def _worker_init() -> None:
    """Initialise a worker of :func:`eval.harness.evaluate`: learned policies run single-threaded torch."""
    global _IN_WORKER
    _IN_WORKER = True


def model_run_config(model_zip: str | os.PathLike[str]) -> tuple[Path | None, dict[str, Any]]:
    """The ``config.yml`` of the training run a saved model comes from, and its content.

    It is looked for next to the zip and, for the trainer's ``final/`` and ``checkpoints/``
    sub-folders, one folder up.  ``(None, {})`` when there is none.
    """
    folder = Path(model_zip).parent
    for candidate in (folder, folder.parent) if folder.name in _RUN_SUBFOLDERS else (folder,):
        path = candidate / _RUN_CONFIG_FILE
        if path.is_file():
            loaded = yaml.safe_load(path.read_text(encoding="utf-8"))
            return path, loaded if isinstance(loaded, dict) else {}
    return None, {}


def _vecnormalize_file(model_zip: Path) -> Path | None:
    """The VecNormalize statistics saved with a model: a checkpoint's own, else ``vecnormalize.pkl``."""
    m = _CHECKPOINT.match(model_zip.name)
    candidates = [model_zip.with_name(f"{m['prefix']}_vecnormalize_{m['steps']}_steps.pkl")] if m else []
    candidates.append(model_zip.with_name(_VECNORMALIZE_FILE))
    return next((c for c in candidates if c.is_file()), None)


def _sb3_policy_module(path: Path) -> str | None:
    """The ``__module__`` of the saved model's policy class, read from the zip's ``data`` JSON."""
    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data"))
        module = data.get("policy_class", {}).get("__module__")
        return module if isinstance(module, str) else None
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


class SB3PolicyAdapter:
    """A saved Stable-Baselines3 (or sb3-contrib) model behind the expert's interface.

    The algorithm is guessed from the policy class recorded in the zip
    (``stable_baselines3.sac.policies`` -> SAC, ``sb3_contrib.common.recurrent.policies``
    -> RecurrentPPO, ...) and, failing that, found by trying those of ``_SB3_ALGOS`` in
    turn.  The phase is always ``"learned"``; a learned policy never requests a stop.
    Each observation goes through what training put between the env and the model:

    * the VecNormalize statistics saved with the model (``vecnormalize.pkl`` in its
      folder, or a checkpoint's ``rl_model_vecnormalize_<N>_steps.pkl``);
    * then, when the run's ``config.yml`` (:func:`model_run_config`) says ``frame_stack: K``,
      the stack of the last K normalised observations, zeros before the episode's first,
      built by SB3's own ``StackedObservations`` as ``VecFrameStack`` did in training
      (train/trainer.py puts it outside VecNormalize).

    A recurrent model (RecurrentPPO) keeps its LSTM state from step to step of an episode;
    :meth:`reset` clears it, and the first :meth:`act` of an episode passes
    ``episode_start=True``, as SB3's ``evaluate_policy`` does.

    Args:
        path: the ``.zip`` written by ``model.save``.
        device: torch device for inference.

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: no algorithm loads it, or ``frame_stack`` does not fit its observation space.
    """

    def __init__(self, path: str | os.PathLike[str], device: str = "cpu") -> None:
        if _IN_WORKER:
            import torch  # heavy: imported only for learned policies

            torch.set_num_threads(1)
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"no saved model at {self.path}")
        module = _sb3_policy_module(self.path)
        order = sorted(_SB3_ALGOS, key=lambda algo: algo[1] != module)  # the guess first (stable sort)
        errors: list[str] = []
        self.model: Any = None
        for name, _, package in order:
            try:
                algo_cls = getattr(importlib.import_module(package), name)
                self.model = algo_cls.load(str(self.path), device=device)
            except Exception as exc:  # any load error: try the next algorithm
                errors.append(f"{name}: {type(exc).__name__}: {exc}")
                continue
            self.algorithm = name
            break
        if self.model is None:
            raise ValueError(f"{self.path} is not a loadable SB3 model:\n  " + "\n  ".join(errors))
        self.vecnormalize: Any = None
        norm_path = _vecnormalize_file(self.path)
        if norm_path is not None:
            with norm_path.open("rb") as f:
                self.vecnormalize = pickle.load(f)  # a file the user points us at
            self.vecnormalize.training = False
            self.vecnormalize.norm_reward = False
        self.config_path, self.config = model_run_config(self.path)
        self.frame_stack = int(self.config.get("frame_stack") or 1)
        self._stacker = self._frame_stacker()
        #: Whether the model carries a state between steps (an LSTM policy).
        self.recurrent = hasattr(self.model.policy, "lstm_hidden_state_shape")
        self.phase = "learned"
        self.stop_requested = False
        self.stop_reason: str | None = None
        self.estimates: dict[str, Any] = {}
        self.state: Any = None
        self.last_model_obs: NDArray[Any] | None = None
        self._episode_start = True

    def _frame_stacker(self) -> Any:
        """SB3's ``StackedObservations`` for one env, or None without frame stacking."""
        if self.frame_stack <= 1:
            return None
        from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

        space = self.model.observation_space
        k = self.frame_stack
        if not isinstance(space, spaces.Box) or not space.shape or space.shape[-1] % k:
            raise ValueError(
                f"{self.config_path} says frame_stack: {k}, which does not divide the last axis of "
                f"the model's observation space {space}"
            )
        # The stacked bounds are each frame's repeated k times element-wise (np.repeat); only the
        # frame's shape and dtype matter to the stacking.
        frame = spaces.Box(low=space.low[..., ::k], high=space.high[..., ::k], dtype=space.dtype)
        return StackedObservations(1, k, frame, channels_order="last")

    def reset(self) -> None:
        """Start a new episode: no LSTM state, no stacked frames."""
        self.state = None
        self.last_model_obs = None
        self._episode_start = True

    def _normalize(self, obs: NDArray[Any]) -> NDArray[Any]:
        if self.vecnormalize is None:
            return obs
        return np.asarray(self.vecnormalize.normalize_obs(obs))

    def _as_batch(self, obs: Any) -> NDArray[Any]:
        """A batch of observations, float64 where the model observes a Box (as the env gives them)."""
        if isinstance(self.model.observation_space, spaces.Box):
            return np.asarray(obs, dtype=np.float64)
        return np.asarray(obs)

    def model_observation(self, obs: NDArray[Any]) -> NDArray[Any]:
        """What the model sees for the next observation of the episode (batch of one).

        Normalised, then stacked with the episode's earlier ones: it advances the stack, so
        call it once per step (:meth:`act` does).
        """
        frame = self._normalize(self._as_batch(obs)[None, ...])
        if self._stacker is None:
            return frame
        if self._episode_start:
            stacked = self._stacker.reset(frame)
        else:
            stacked, _ = self._stacker.update(frame, np.zeros(1, dtype=bool), [{}])
        return np.array(stacked)  # a copy: the stacker keeps writing into its buffer

    def act(self, obs: NDArray[Any]) -> NDArray[Any]:
        """Deterministic action for one observation, in the shape of the model's action space.

        A Box action has the space's dtype and is clipped to the space's bounds; a Discrete,
        MultiDiscrete or MultiBinary one is an int64 array (0-d for Discrete), as the model's
        VecEnv passed it to the env in training.
        """
        model_obs = self.model_observation(obs)
        self.last_model_obs = model_obs
        episode_start = np.array([self._episode_start])
        action, self.state = self.model.predict(
            model_obs, state=self.state, episode_start=episode_start, deterministic=True
        )
        self._episode_start = False
        return self._env_action(action)

    def _env_action(self, action: Any) -> NDArray[Any]:
        space = self.model.action_space
        if isinstance(space, spaces.Box):
            return np.clip(np.asarray(action).reshape(space.shape), space.low, space.high).astype(space.dtype)
        if isinstance(space, spaces.Discrete | spaces.MultiDiscrete | spaces.MultiBinary):
            return np.asarray(action).astype(np.int64).reshape(space.shape)
        return np.asarray(action).reshape(space.shape)

    def predict(
        self,
        observation: NDArray[Any],
        state: Any = None,
        episode_start: NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[Any], Any]:
        """SB3-style batched prediction (observations normalised like in training).

        The caller keeps a recurrent model's ``state`` and ``episode_start``.  Not for
        frame-stacked models, whose stack needs the episode's history: use :meth:`act`.
        """
        if self._stacker is not None:
            raise ValueError(f"{self.path} stacks {self.frame_stack} frames: use act(), which keeps them")
        obs = self._normalize(self._as_batch(observation))
        return self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
