"""``hexdoor train --init MODEL``: start PPO or SAC from a saved model's weights (e.g. a BC model).

:func:`resolve_init` turns ``--init`` (a model ``.zip`` or a run folder) into a zip;
:func:`load_init_weights` checks the saved model against the run and copies its policy
weights into the fresh algorithm the trainer built from the yml's hyperparameters.  The
VecNormalize statistics saved next to it (``vecnormalize.pkl``) are loaded by the trainer
as for ``--resume`` (:func:`train.trainer._companion`), so the policy sees observations
normalised as in its own training.  What is *not* carried over: the optimiser state, the
timestep counter, SAC's entropy coefficient and replay buffer, and the yml's
hyperparameters are this run's, not the saved model's.

**Keeping what BC learned: the critic warm-up** (``--critic-warmup STEPS``, default 0, the
plain fine-tune).  A BC model's actor imitates the expert but its value function (PPO) or
Q-function (SAC) is untrained, so the first policy-gradient updates follow the advantages of
a random critic and can undo the cloning.  With a warm-up the actor's parameters are frozen
(``requires_grad`` off: no gradient, so Adam leaves them as they are, the same as a learning
rate of 0 for them) during the updates made on the first ``STEPS`` env steps, while the
critic fits the returns of the BC policy itself; then every parameter trains.  For PPO
the frozen updates are those of the rollouts that start before ``STEPS`` (whole
rollouts: ``n_steps x n_envs`` steps each).  For PPO the actor is everything but
``value_net``, ``mlp_extractor.value_net``, ``vf_features_extractor`` and an LSTM critic
(``lstm_critic``); for SAC it is ``policy.actor``.  SAC learns nothing before its
``learning_starts``, so a warm-up shorter than that does nothing there.
"""

from __future__ import annotations

import math

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["CriticWarmupCallback", "actor_parameters", "load_init_weights", "resolve_init"]

#: Parameter-name prefixes of an actor-critic policy that belong to the critic.
CRITIC_PREFIXES = (
    "value_net.",
    "mlp_extractor.value_net.",
    "vf_features_extractor.",
    "lstm_critic.",
    "critic",
)


def resolve_init(config: Any) -> Path | None:
    """The model zip of ``config.init`` (a zip, or a run folder's ``best_model.zip`` / ``final/model.zip``).

    Raises:
        ValueError: ``init`` with ``resume``, or a critic warm-up without ``init``.
        FileNotFoundError: nothing loadable there.
    """
    init = getattr(config, "init", None)
    warmup = int(getattr(config, "critic_warmup", 0) or 0)
    std = getattr(config, "init_std", None)
    if warmup < 0:
        raise ValueError(f"critic_warmup={warmup} must be >= 0")
    if std is not None and not (math.isfinite(std) and 0.0 < std <= 1.0):
        raise ValueError(f"--init-std {std!r} must be in (0, 1] (action units)")
    if init is None:
        if warmup:
            raise ValueError(
                "--critic-warmup needs --init (it keeps an initial policy while the critic fits)"
            )
        if std is not None:
            raise ValueError("--init-std needs --init (it sets the loaded policy's action std)")
        return None
    if getattr(config, "resume", None) is not None:
        raise ValueError(
            "--init (new run from a model's weights) and --resume (continue a run) exclude each other"
        )
    path = Path(init)
    if path.is_file():
        return path
    if path.is_dir():
        for candidate in (path / "best_model.zip", path / "final" / "model.zip", path / "model.zip"):
            if candidate.is_file():
                return candidate
        raise FileNotFoundError(f"--init {path}: no best_model.zip, final/model.zip or model.zip in it")
    raise FileNotFoundError(f"--init {path}: no such file or folder")


def _describe(space: Any) -> str:
    shape = getattr(space, "shape", None)
    return f"{type(space).__name__}{tuple(shape) if shape is not None else ''}"


def _same_space(a: Any, b: Any) -> bool:
    try:
        return bool(a == b)
    except Exception:  # spaces of different kinds may not compare
        return False


def set_action_std(model: Any, std: float) -> None:
    """Set the Gaussian action std of a PPO policy to ``std`` in every component.

    A behaviour clone's std is the spread of its residuals (0.009 for the 50 Hz clone of
    ``docs/learning.md``); PPO's clipped ratio does not bound the step of a policy that narrow
    (its first actor updates reached an approximate KL of 93-220), so a fine-tune may start from
    a wider one.

    Raises:
        ValueError: a policy without a state-independent ``log_std`` (a discrete action, SAC).
    """
    import torch

    log_std = getattr(model.policy, "log_std", None)
    if not isinstance(log_std, torch.nn.Parameter):
        raise ValueError(
            f"--init-std needs a PPO policy of a Box action (a log_std parameter); "
            f"{type(model).__name__}'s {type(model.policy).__name__} acting in {model.action_space} has none"
        )
    with torch.no_grad():
        log_std.fill_(math.log(std))


def load_init_weights(model: Any, init_zip: Path, env_id: str) -> None:
    """Copy the policy weights of the model saved at ``init_zip`` into ``model`` (built fresh).

    Raises:
        ValueError: the saved model observes or acts in other spaces than ``model`` (the
            message names both), holds another policy class, has other layer shapes, or was
            trained on normalised observations while ``model`` runs without VecNormalize.
    """
    from stable_baselines3.common.save_util import load_from_zip_file

    from train.trainer import _companion

    try:
        data, params, _ = load_from_zip_file(init_zip, device=model.device)
    except Exception as exc:  # not a zip, no policy ...
        raise ValueError(f"--init {init_zip} is not a loadable SB3 model: {exc}") from exc
    data = data or {}
    saved_obs, saved_act = data.get("observation_space"), data.get("action_space")
    if not (_same_space(saved_obs, model.observation_space) and _same_space(saved_act, model.action_space)):
        raise ValueError(
            f"--init {init_zip}: its model observes {_describe(saved_obs)} and acts {_describe(saved_act)}, "
            f"but {env_id} as this run builds it observes {_describe(model.observation_space)} and acts "
            f"{_describe(model.action_space)}"
        )
    saved_cls = data.get("policy_class")
    if isinstance(saved_cls, type) and saved_cls is not type(model.policy):
        raise ValueError(
            f"--init {init_zip} holds a {saved_cls.__name__}, but {type(model).__name__} here builds a "
            f"{type(model.policy).__name__} (train the model with the same algorithm, e.g. --bc-target)"
        )
    if "policy" not in params:
        raise ValueError(f"--init {init_zip} has no policy weights")
    try:
        model.policy.load_state_dict(params["policy"])
    except RuntimeError as exc:  # other net_arch
        raise ValueError(f"--init {init_zip}: its policy's layers differ from this run's: {exc}") from exc
    if _companion(Path(init_zip), "vecnormalize") is not None and model.get_vec_normalize_env() is None:
        raise ValueError(
            f"--init {init_zip} was trained on normalised observations (vecnormalize.pkl beside it), "
            f"but this run's yml entry for {env_id} has no VecNormalize (normalize: false)"
        )


def actor_parameters(model: Any) -> Iterator[tuple[str, Any]]:
    """``(name, parameter)`` of the actor of an SB3 model (see the module docstring)."""
    actor = getattr(model, "actor", None)
    if actor is not None:  # SAC, TD3
        yield from actor.named_parameters()
        return
    for name, param in model.policy.named_parameters():
        if not name.startswith(CRITIC_PREFIXES):
            yield name, param


class CriticWarmupCallback(BaseCallback):
    """Freeze the actor for the updates on the first ``steps`` env steps (see the module docstring)."""

    def __init__(self, steps: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.steps = int(steps)
        self._frozen: list[Any] = []
        self.unfrozen_at: int | None = None

    def _on_training_start(self) -> None:
        if self.steps > 0 and self.num_timesteps < self.steps:
            self._frozen = [p for _, p in actor_parameters(self.model) if p.requires_grad]
            for p in self._frozen:
                p.requires_grad_(False)
            print(
                f"critic warm-up: the actor ({len(self._frozen)} tensors) frozen for {self.steps} env steps"
            )

    def _release(self) -> None:
        for p in self._frozen:
            p.requires_grad_(True)
        self._frozen = []

    def _on_rollout_start(self) -> None:
        if self._frozen and self.num_timesteps >= self.steps:
            self._release()
            self.unfrozen_at = int(self.num_timesteps)
            print(f"critic warm-up over at {self.num_timesteps} env steps: the actor trains from here")

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self._release()
