r"""``hexdoor train --algo bc``: behaviour cloning of a Minari dataset into an SB3 policy.

Examples::

    hexdoor demos --env HexDoorLocateHandle-v0 --episodes 20 --seed 5000 --workers 2 --out datasets
    MINARI_DATASETS_PATH=datasets hexdoor train --algo bc --env HexDoorLocateHandle-v0 \
        --dataset hexdoor/locate-handle/expert-v0 --epochs 30
    hexdoor train --algo ppo --env HexDoorLocateHandle-v0 --init logs/bc/HexDoorLocateHandle-v0_1 \
        --critic-warmup 20000

The actor of a fresh SB3 model, built with the hyperparameters of
``train/hyperparams/<target>.yml`` for the env (so that ``--init`` can load it into the same
architecture), is trained by supervised learning on the dataset's (observation, action)
pairs, in torch (the ``imitation`` package pins gymnasium 0.29):

* ``--bc-target ppo``: an ``ActorCriticPolicy``; the loss is the negative log-likelihood of the
  expert's actions under the policy's diagonal Gaussian (mean and the state-independent
  ``log_std`` train together, so the std ends near the actor's own error and PPO explores
  about as much as the clone is unsure).  The actor is every parameter but the value
  function's (:func:`train.finetune.actor_parameters`); the critic stays as initialised.
* ``--bc-target sac``: SAC's actor, a tanh-squashed Gaussian; the loss is the negative
  log-likelihood of the actions with the squashing correction, the targets clipped to
  +-(1 - 1e-6) before ``atanh``.  The critics stay as initialised.

Observations are normalised with VecNormalize statistics computed from the dataset's
observations (and, for reward normalisation, from its discounted returns with the yml's
gamma, as VecNormalize accumulates them), with the yml's ``normalize`` settings.  The
model trains on the normalised observations; both are saved.

Before training the dataset is checked against ``gym.make(env)``: its recorded env id,
observation space and action space must match (else ``ValueError`` naming both).

Each run writes ``logs/bc/<env>_<n>/``: ``best_model.zip`` (the model after the last epoch:
``PPO.load`` / ``SAC.load`` read it, ``hexdoor eval --policy`` runs it), ``vecnormalize.pkl``,
``config.yml`` (env id, dataset id, the BC settings and the target's hyperparameters),
``command.txt`` and ``bc_loss.csv`` (epoch, mean loss, mean squared error of the
deterministic action, wall time; for a discrete action space, such as the decision-level
envs' ``MultiDiscrete``, the error column is the share of samples whose most likely action
differs from the dataset's, and the NLL is that of the categorical heads).
"""

from __future__ import annotations

import argparse
import csv
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

__all__ = [
    "BC_TARGETS",
    "BCConfig",
    "BCResult",
    "add_bc_arguments",
    "check_dataset_env",
    "fit_actor",
    "run_cli",
    "train_bc",
]

BC_TARGETS = ("ppo", "sac")
#: Targets of SAC's squashed Gaussian are clipped to +-(1 - this) before atanh.
ATANH_CLIP = 1e-6
LOSS_FILE = "bc_loss.csv"


@dataclass
class BCConfig:
    """One behaviour-cloning run (the CLI's arguments)."""

    env_id: str
    dataset_id: str
    target: str = "ppo"  # the SB3 model trained: "ppo" or "sac"
    epochs: int = 20
    batch_size: int = 256
    lr: float = 1e-3
    seed: int = 0
    log_folder: Path = Path("logs")
    datasets_path: Path | None = None  # None: MINARI_DATASETS_PATH (or Minari's default)
    hyperparams: dict[str, Any] = field(default_factory=dict)  # overrides of the target's yml entry
    device: str = "cpu"
    threads: int = 1
    verbose: int = 1  # 1: one line per epoch
    command: list[str] | None = None


@dataclass
class BCResult:
    """What a BC run produced."""

    run_dir: Path
    model_path: Path
    vecnormalize_path: Path
    losses: list[float]
    action_mse: list[float]
    samples: int
    wall_s: float


def _describe(space: Any) -> str:
    shape = getattr(space, "shape", None)
    return f"{tuple(shape)}" if shape is not None else type(space).__name__


def check_dataset_env(dataset: Any, dataset_id: str, env_id: str, env: Any) -> None:
    """Raise ``ValueError`` unless ``dataset`` was recorded on ``env_id`` with ``env``'s spaces."""
    from train.demos import dataset_env_id

    recorded = dataset_env_id(dataset)
    obs_ok = dataset.observation_space == env.observation_space
    act_ok = dataset.action_space == env.action_space
    if recorded == env_id and obs_ok and act_ok:
        return
    raise ValueError(
        f"dataset {dataset_id} was recorded on {recorded or 'an unknown env'} "
        f"(obs {_describe(dataset.observation_space)}, actions {_describe(dataset.action_space)}), "
        f"not {env_id} (obs {_describe(env.observation_space)}, actions {_describe(env.action_space)})"
    )


def _arrays(dataset: Any) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Observations (each step's, not the last), actions, and each episode's rewards."""
    obs, actions, rewards = [], [], []
    for episode in dataset.iterate_episodes():
        obs.append(np.asarray(episode.observations)[:-1])
        actions.append(np.asarray(episode.actions))
        rewards.append(np.asarray(episode.rewards, dtype=np.float64))
    if not obs:
        raise ValueError("the dataset has no episodes")
    return np.concatenate(obs), np.concatenate(actions), rewards


def _vecnormalize(
    env: gym.Env[Any, Any], obs: np.ndarray, rewards: Sequence[np.ndarray], kwargs: dict[str, Any]
) -> Any:
    """A VecNormalize (in eval mode) whose statistics are the dataset's, as VecNormalize would gather them."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: env]), **kwargs)
    venv.obs_rms.update(obs)
    gamma = float(venv.gamma)
    for episode in rewards:  # VecNormalize: returns = returns * gamma + reward, reset at the episode's end
        returns = np.empty_like(episode)
        acc = 0.0
        for i, r in enumerate(episode):
            acc = acc * gamma + float(r)
            returns[i] = acc
        venv.ret_rms.update(returns)
    venv.training = False
    return venv


def _normalize_kwargs(entry: dict[str, Any], algo_kwargs: dict[str, Any]) -> dict[str, Any]:
    from train.trainer import _parse_normalize

    kwargs = _parse_normalize(entry.get("normalize", True)) or {}
    kwargs = {"norm_obs": True, "norm_reward": False, **kwargs}
    if not kwargs["norm_obs"]:
        raise ValueError("BC normalises observations: the yml entry's normalize has norm_obs false")
    if "gamma" in algo_kwargs:
        kwargs.setdefault("gamma", algo_kwargs["gamma"])
    return kwargs


def _policy_name(entry: dict[str, Any]) -> str:
    """The policy a clone is built as: the yml entry's, but ``MlpPolicy`` for ``policy: mirror``.

    The mirror-symmetric policy is a choice for PPO's own search (train/mirror.py); a
    demonstrator need not be symmetric (the scripted guarded search sweeps right first), and a
    symmetric clone could not copy it.
    """
    from train.mirror import MIRROR_POLICY

    policy = str(entry.get("policy", "MlpPolicy"))
    return "MlpPolicy" if policy == MIRROR_POLICY else policy


def _build_model(config: BCConfig, entry: dict[str, Any], algo_kwargs: dict[str, Any], venv: Any) -> Any:
    from stable_baselines3 import PPO, SAC

    if config.target == "ppo":
        return PPO(_policy_name(entry), venv, seed=config.seed, device=config.device, **algo_kwargs)
    # No replay buffer while cloning (buffer_size 1); the saved model keeps the yml's size.
    kwargs = {**algo_kwargs, "buffer_size": 1}
    model = SAC(_policy_name(entry), venv, seed=config.seed, device=config.device, **kwargs)
    model.buffer_size = int(algo_kwargs.get("buffer_size", 1_000_000))
    return model


def _loss_fn(model: Any, target: str) -> Any:
    """``(obs, actions) -> (loss, action mse)`` on torch tensors (see the module docstring)."""
    import torch

    if target == "ppo":
        policy = model.policy

        discrete = not isinstance(model.action_space, gym.spaces.Box)

        def ppo_loss(obs: torch.Tensor, act: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            dist = policy.get_distribution(obs)
            nll = -dist.log_prob(act).mean()
            if discrete:  # the share of samples whose most likely action is not the dataset's
                mode = dist.mode().reshape(act.shape).to(act.dtype)
                return nll, (mode != act).any(dim=-1).to(act.dtype).mean() if act.dim() > 1 else (
                    mode != act
                ).to(act.dtype).mean()
            mean = dist.distribution.mean
            return nll, ((mean.clamp(-1.0, 1.0) - act) ** 2).mean()

        return ppo_loss
    actor = model.actor

    def sac_loss(obs: torch.Tensor, act: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std, kwargs = actor.get_action_dist_params(obs)
        dist = actor.action_dist.proba_distribution(mean, log_std, **kwargs)
        target_act = act.clamp(-1.0 + ATANH_CLIP, 1.0 - ATANH_CLIP)
        log_prob = dist.log_prob(target_act, torch.atanh(target_act))
        return -log_prob.mean(), ((torch.tanh(mean) - act) ** 2).mean()

    return sac_loss


def _write_config(run_dir: Path, config: BCConfig, entry: dict[str, Any], extra: dict[str, Any]) -> None:
    from train.trainer import _RUN_KEYS, _plain, _versions

    resolved = {
        "algo": "bc",
        "bc_target": config.target,
        "env_id": config.env_id,
        **{k: v for k, v in extra.items() if k != "loss"},
        "seed": config.seed,
        "bc": {
            "epochs": config.epochs,
            "batch_size": config.batch_size,
            "lr": config.lr,
            "loss": extra.pop("loss"),
        },
        "policy": _policy_name(entry),
        "hyperparams": {k: v for k, v in entry.items() if k not in _RUN_KEYS},
        "frame_stack": 1,
        "device": config.device,
        "threads": config.threads,
        "versions": _versions(),
    }
    (run_dir / "config.yml").write_text(yaml.safe_dump(_plain(resolved), sort_keys=False), encoding="utf-8")
    command = config.command if config.command is not None else sys.argv
    (run_dir / "command.txt").write_text(shlex.join(command) + "\n", encoding="utf-8")


def fit_actor(
    model: Any,
    target: str,
    obs: np.ndarray,
    actions: np.ndarray,
    *,
    epochs: int,
    batch_size: int,
    lr: float,
    seed: int,
    loss_path: Path,
    verbose: int = 1,
) -> tuple[list[float], list[float], float]:
    """Train ``model``'s actor on (normalised ``obs``, ``actions``) by the target's likelihood loss.

    Writes ``loss_path`` (epoch, loss, action error, wall s; appended to if it exists, so that
    successive fits of one run, as DAgger's, share one file).  Returns the per-epoch losses,
    action errors and the wall time.
    """
    import torch

    from train.finetune import actor_parameters

    policy = model.policy
    policy.set_training_mode(True)
    device = policy.device
    obs_t = torch.as_tensor(obs, dtype=torch.float32, device=device)
    scaled = policy.scale_action(actions) if target == "sac" else actions
    act_t = torch.as_tensor(np.asarray(scaled), dtype=torch.float32, device=device)
    params = [p for _, p in actor_parameters(model)]
    optimizer = torch.optim.Adam(params, lr=lr)
    loss_fn = _loss_fn(model, target)
    generator = torch.Generator().manual_seed(seed)
    n = obs_t.shape[0]
    losses: list[float] = []
    mses: list[float] = []
    start = time.perf_counter()
    new_file = not loss_path.is_file()
    first_epoch = 1
    if not new_file:
        with loss_path.open(encoding="utf-8") as f:
            first_epoch = sum(1 for _ in f)  # the header and one row per earlier epoch
    with loss_path.open("a", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        if new_file:
            writer.writerow(["epoch", "loss", "action_mse", "wall_s"])
        for epoch in range(first_epoch, first_epoch + epochs):
            order = torch.randperm(n, generator=generator).to(device)
            total = total_mse = 0.0
            for i in range(0, n, batch_size):
                idx = order[i : i + batch_size]
                loss, mse = loss_fn(obs_t[idx], act_t[idx])
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                total += float(loss.detach()) * len(idx)
                total_mse += float(mse.detach()) * len(idx)
            losses.append(total / n)
            mses.append(total_mse / n)
            wall = time.perf_counter() - start
            writer.writerow([epoch, f"{losses[-1]:.9g}", f"{mses[-1]:.9g}", f"{wall:.3f}"])
            f.flush()
            if verbose:
                last = first_epoch + epochs - 1
                print(f"epoch {epoch:>4}/{last}  loss {losses[-1]:+.5f}  action error {mses[-1]:.6f}")
    policy.set_training_mode(False)
    return losses, mses, time.perf_counter() - start


def train_bc(config: BCConfig) -> BCResult:
    """Clone the dataset into an SB3 model; see the module docstring for what it writes.

    Raises:
        ValueError: a bad setting, or a dataset recorded on another env (or other spaces).
        FileNotFoundError: no such dataset.
    """
    import torch
    from stable_baselines3.common.utils import set_random_seed

    from train.demos import load_demo_dataset
    from train.trainer import _algo_kwargs, _register_envs, load_hyperparams, next_run_dir

    if config.target not in BC_TARGETS:
        raise ValueError(f"--bc-target {config.target!r}: one of {list(BC_TARGETS)}")
    if config.epochs < 1 or config.batch_size < 1 or not config.lr > 0:
        raise ValueError(
            f"need epochs >= 1, batch_size >= 1, lr > 0 "
            f"(got {config.epochs}, {config.batch_size}, {config.lr})"
        )
    _register_envs()
    if config.env_id not in gym.registry:
        raise ValueError(f"unknown env id {config.env_id!r}")
    dataset = load_demo_dataset(config.dataset_id, config.datasets_path)
    # The env as the dataset was recorded on it (a decision-level env's base_observation, ...).
    recorded_kwargs = dict((dataset.storage.metadata.get("hexdoor") or {}).get("env_kwargs") or {})
    env = gym.make(config.env_id, **recorded_kwargs)
    try:
        check_dataset_env(dataset, config.dataset_id, config.env_id, env)
        entry = load_hyperparams(config.target, config.env_id, config.hyperparams)
        algo_kwargs = _algo_kwargs(entry)
        obs, actions, rewards = _arrays(dataset)
        venv = _vecnormalize(env, obs, rewards, _normalize_kwargs(entry, algo_kwargs))
        torch.set_num_threads(max(1, config.threads))
        set_random_seed(config.seed)
        model = _build_model(config, entry, algo_kwargs, venv)
    except Exception:
        env.close()
        raise
    meta = dataset.storage.metadata
    hexdoor_meta = meta.get("hexdoor") or {}
    run_dir = next_run_dir(config.log_folder, "bc", config.env_id)
    _write_config(
        run_dir,
        config,
        entry,
        {
            "env_kwargs": hexdoor_meta.get("env_kwargs") or {},
            "dataset": {
                "id": config.dataset_id,
                "max_episode_steps": hexdoor_meta.get("max_episode_steps"),
                "root": str(Path(dataset.storage.data_path).parents[len(Path(config.dataset_id).parts)]),
                "episodes": int(dataset.total_episodes),
                "steps": int(dataset.total_steps),
                "suite": hexdoor_meta.get("suite"),
                "policy": hexdoor_meta.get("policy"),
                "code_permalink": meta.get("code_permalink"),
            },
            "loss": (
                "squashed gaussian nll"
                if config.target == "sac"
                else "gaussian nll"
                if isinstance(model.action_space, gym.spaces.Box)
                else "categorical nll"
            ),
            "normalize": {
                k: v
                for k, v in venv.__dict__.items()
                if k in ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon")
            },
        },
    )
    losses, mses, wall = fit_actor(
        model,
        config.target,
        venv.normalize_obs(obs),
        actions,
        epochs=config.epochs,
        batch_size=config.batch_size,
        lr=config.lr,
        seed=config.seed,
        loss_path=run_dir / LOSS_FILE,
        verbose=config.verbose,
    )
    model_path = run_dir / "best_model.zip"
    model.save(model_path)
    norm_path = run_dir / "vecnormalize.pkl"
    venv.save(str(norm_path))
    venv.close()
    return BCResult(
        run_dir=run_dir,
        model_path=model_path,
        vecnormalize_path=norm_path,
        losses=losses,
        action_mse=mses,
        samples=len(obs),
        wall_s=wall,
    )


# ---------------------------------------------------------------------------
# Command line (hexdoor train --algo bc)
# ---------------------------------------------------------------------------
def add_bc_arguments(p: argparse.ArgumentParser) -> None:
    """The ``--algo bc`` options of ``hexdoor train``."""
    g = p.add_argument_group("behaviour cloning (--algo bc, train/bc.py)")
    g.add_argument("--dataset", default=None, help="Minari dataset id, e.g. hexdoor/locate-handle/expert-v0")
    g.add_argument(
        "--datasets-path",
        type=Path,
        default=None,
        help="Minari datasets root (default: $MINARI_DATASETS_PATH)",
    )
    g.add_argument(
        "--bc-target", default="ppo", choices=BC_TARGETS, help="the SB3 model to train (default: ppo)"
    )
    g.add_argument("--epochs", type=int, default=20, help="passes over the dataset (default: 20)")
    g.add_argument("--batch-size", type=int, default=256, help="minibatch size (default: 256)")
    g.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (default: 1e-3)")


def run_cli(args: argparse.Namespace, argv: Sequence[str]) -> int:
    """``hexdoor train --algo bc ...`` from parsed arguments; returns the exit status."""
    from train.trainer import parse_assignments

    if not args.dataset:
        print("hexdoor train: --algo bc needs --dataset DATASET_ID", file=sys.stderr)
        return 2
    try:
        config = BCConfig(
            env_id=args.env,
            dataset_id=args.dataset,
            target=args.bc_target,
            epochs=args.epochs,
            batch_size=args.batch_size,
            lr=args.lr,
            seed=args.seed,
            log_folder=args.log_folder,
            datasets_path=args.datasets_path,
            hyperparams=parse_assignments(args.hyperparams),
            device=args.device,
            threads=args.threads,
            command=["hexdoor", "train", *argv],
        )
        result = train_bc(config)
    except (ValueError, FileNotFoundError, ImportError) as exc:
        print(f"hexdoor train: {exc}", file=sys.stderr)
        return 2
    print(f"run folder      {result.run_dir}")
    print(f"model           {result.model_path} ({config.target.upper()}.load reads it)")
    print(
        f"cloned {result.samples} steps in {result.wall_s:.1f} s: loss {result.losses[0]:+.4f} -> "
        f"{result.losses[-1]:+.4f}, action error {result.action_mse[0]:.5f} -> {result.action_mse[-1]:.5f}"
    )
    return 0
