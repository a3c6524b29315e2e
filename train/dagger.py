r"""``hexdoor train --algo dagger``: DAgger on a behaviour clone, with the expert as the labeller.

Examples::

    hexdoor demos --env HexDoorLocateHandleMemory-v0 --episodes 48 --seed 0 --workers 2 --out datasets
    hexdoor train --algo bc --env HexDoorLocateHandleMemory-v0 \
        --dataset hexdoor/locate-handle-memory/expert-v0 --datasets-path datasets --epochs 30
    hexdoor train --algo dagger --env HexDoorLocateHandleMemory-v0 \
        --init logs/bc/HexDoorLocateHandleMemory-v0_1 --iterations 4 --episodes 8 --seed 9000 --epochs 10

A clone trained on the expert's own states drifts, at 50 Hz, into states the expert never
visited, where it has no data (Ross et al., 2011).  DAgger rolls the clone out, asks the expert
what it would have done in each state the clone reached, adds those (state, expert action)
pairs to the data and trains the clone again on all of it.

The expert is a state machine that sees only the sensor stream, so it labels as a *shadow*:
it is reset and warm-started with the episode, receives every observation the clone's episode
produces (:meth:`act`, whose result is the label) and so keeps its own phase, tare, touch
points and search state along the clone's trajectory; its action is never sent to the env
unless the iteration's mixing share ``beta`` (the first iteration's ``beta``, halved at each
iteration after) picks it for that step.

Per iteration ``i`` (1..``iterations``): ``episodes`` episodes on the suite's seeds
``seed + (i - 1) * episodes + j``, the clone deterministic, in ``workers`` processes; then
``epochs`` passes of the BC loss (:func:`train.bc.fit_actor`) over the dataset and every
iteration's labels so far, with the clone's VecNormalize statistics unchanged.

The run folder (``logs/dagger/<env>_<n>/``) is laid out as a BC run's, so ``hexdoor eval
--policy`` and ``hexdoor train --init`` read it: ``best_model.zip`` (after the last iteration),
``vecnormalize.pkl`` (the clone's), ``config.yml``, ``command.txt``, ``bc_loss.csv`` (all fits),
and ``dagger.csv`` (per iteration: the clone's successes in its roll-outs, steps labelled, the
data's size, wall time).  ``iter_<i>/best_model.zip`` keeps each iteration's model.
"""

from __future__ import annotations

import argparse
import csv
import multiprocessing
import pickle
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

__all__ = ["DaggerConfig", "DaggerResult", "add_dagger_arguments", "label_episode", "run_cli", "run_dagger"]

DAGGER_FILE = "dagger.csv"
_RECORDED = (
    "labeller",
    "iterations",
    "episodes",
    "beta",
    "suite",
    "seed",
    "epochs",
    "batch_size",
    "lr",
    "workers",
    "max_steps",
)
_COLUMNS = ("iteration", "beta", "episodes", "successes", "labelled_steps", "data_steps", "wall_s")


@dataclass
class DaggerConfig:
    """One DAgger run (the CLI's arguments)."""

    env_id: str
    init: Path  # the clone: a BC run folder (or any run with best_model.zip and vecnormalize.pkl)
    iterations: int = 4
    episodes: int = 8
    beta: float = 0.0  # first iteration's share of steps the labeller's action drives
    labeller: str = (
        "expert"  # a policy spec (eval.loading.load_policy) with warm_start where the env needs it
    )
    suite: str = "paper"
    seed: int = 9000
    epochs: int = 10
    batch_size: int = 256
    lr: float = 3e-4
    workers: int = 2
    max_steps: int | None = None  # roll-outs' max_episode_steps (None: the env's registered horizon)
    log_folder: Path = Path("logs")
    verbose: int = 1
    command: list[str] | None = None
    extra_env_kwargs: dict[str, Any] = field(default_factory=dict)


@dataclass
class DaggerResult:
    """What a DAgger run produced."""

    run_dir: Path
    model_path: Path
    successes: list[int]  # per iteration, the clone's successes in its own roll-outs
    samples: int
    wall_s: float


def label_episode(job: dict[str, Any]) -> dict[str, Any]:
    """Roll the model out for one episode with the expert as a shadow labeller (a worker's job).

    ``job``: ``model`` (path of the zip), ``env_id``, ``env_kwargs``, ``suite``, ``seed``,
    ``beta``, ``max_steps`` (None: the registered horizon) and ``labeller`` (a policy spec;
    default the expert).  Returns ``obs`` (each step's
    observation, not the last), ``labels`` (the expert's action there), ``success``,
    ``termination`` and ``steps``.
    """
    import gymnasium as gym

    import hexdoor_env  # noqa: F401  (registers the ids)
    from eval.loading import load_policy
    from hexdoor_env.scenario import SUITES
    from policies.expert_warm_start import warm_start

    kwargs = dict(job["env_kwargs"])
    if job.get("max_steps") is not None:
        kwargs["max_episode_steps"] = int(job["max_steps"])
    env = gym.make(job["env_id"], scenario_distribution=SUITES[job["suite"]], **kwargs)
    try:
        learner = load_policy(str(job["model"]))
        expert = load_policy(str(job.get("labeller", "expert")))
        learner.reset()
        expert.reset()
        obs, info = env.reset(seed=int(job["seed"]))
        warm_start(expert, env.unwrapped, obs)
        rng = np.random.default_rng(int(job["seed"]))
        observations, labels = [], []
        terminated = truncated = False
        while not (terminated or truncated):
            label = np.asarray(expert.act(obs), dtype=np.float32)
            action = np.asarray(learner.act(obs), dtype=np.float32)
            observations.append(np.asarray(obs, dtype=np.float64))
            labels.append(label)
            if job["beta"] > 0.0 and rng.random() < job["beta"]:
                action = label
            obs, _, terminated, truncated, info = env.step(action)
        return {
            "obs": np.array(observations),
            "labels": np.array(labels),
            "success": bool(info.get("is_success", False)),
            "termination": info.get("termination"),
            "steps": len(labels),
        }
    finally:
        env.close()


def _roll_outs(jobs: list[dict[str, Any]], workers: int) -> list[dict[str, Any]]:
    """The jobs' results in job order: in this process, or in ``spawn`` workers as hexdoor eval's."""
    if workers <= 1:
        return [label_episode(job) for job in jobs]
    from eval.harness import _worker_init  # learned policies run single-threaded torch there

    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(processes=workers, initializer=_worker_init) as pool:
        return pool.map(label_episode, jobs, chunksize=1)


def _clone_data(run_dir: Path) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """The clone's training data (its dataset's observations and actions) and its config."""
    from train.bc import _arrays
    from train.demos import load_demo_dataset

    config = yaml.safe_load((run_dir / "config.yml").read_text(encoding="utf-8")) or {}
    dataset_info = config.get("dataset") or {}
    if "id" not in dataset_info:
        raise ValueError(f"{run_dir}/config.yml names no dataset: --init must be a BC run (--algo bc)")
    dataset = load_demo_dataset(str(dataset_info["id"]), dataset_info.get("root"))
    obs, actions, _ = _arrays(dataset)
    return obs, actions, config


def _check(config: DaggerConfig) -> Path:
    """The settings' ranges and the clone's folder; returns the folder."""
    if config.iterations < 1 or config.episodes < 1 or config.epochs < 1 or config.workers < 1:
        raise ValueError(
            f"need iterations, episodes, epochs and workers >= 1 (got {config.iterations}, "
            f"{config.episodes}, {config.epochs}, {config.workers})"
        )
    if not 0.0 <= config.beta <= 1.0:
        raise ValueError(f"beta={config.beta!r} must be in [0, 1]")
    init = Path(config.init)
    if not (init / "best_model.zip").is_file() or not (init / "vecnormalize.pkl").is_file():
        raise FileNotFoundError(f"--init {init}: needs best_model.zip and vecnormalize.pkl (a BC run folder)")
    return init


def _checked_clone_config(config: DaggerConfig, clone_config: dict[str, Any], init: Path) -> None:
    """The clone must be a PPO-target clone of ``config.env_id``."""
    if clone_config.get("env_id") != config.env_id:
        trained_on = clone_config.get("env_id")
        raise ValueError(f"the clone {init} was trained on {trained_on!r}, not {config.env_id!r}")
    if clone_config.get("bc_target", "ppo") != "ppo":
        raise ValueError("DAgger continues a PPO-target clone (--bc-target ppo)")


def _start_run_folder(
    config: DaggerConfig, init: Path, clone_config: dict[str, Any], env_kwargs: dict[str, Any]
) -> Path:
    """A new run folder with the clone's VecNormalize statistics, the command and the config."""
    from train.trainer import _plain, _versions, next_run_dir

    run_dir = next_run_dir(config.log_folder, "dagger", config.env_id)
    (run_dir / "vecnormalize.pkl").write_bytes((init / "vecnormalize.pkl").read_bytes())
    (run_dir / "command.txt").write_text(shlex.join(config.command or sys.argv) + "\n", encoding="utf-8")
    resolved = {
        "algo": "dagger",
        "bc_target": "ppo",
        "env_id": config.env_id,
        "env_kwargs": env_kwargs,
        "init": str(init),
        "dataset": clone_config.get("dataset"),
        "dagger": {k: getattr(config, k) for k in _RECORDED},
        "hyperparams": clone_config.get("hyperparams"),
        "policy": clone_config.get("policy", "MlpPolicy"),
        "frame_stack": 1,
        "versions": _versions(),
    }
    (run_dir / "config.yml").write_text(yaml.safe_dump(_plain(resolved), sort_keys=False), encoding="utf-8")
    return run_dir


def _iteration_jobs(
    config: DaggerConfig, it: int, model_path: Path, env_kwargs: dict[str, Any], beta: float
) -> list[dict[str, Any]]:
    """The roll-outs of iteration ``it`` (1-based): one job per episode, seeds in a block per iteration."""
    return [
        {
            "model": str(model_path),
            "env_id": config.env_id,
            "env_kwargs": env_kwargs,
            "suite": config.suite,
            "seed": config.seed + (it - 1) * config.episodes + j,
            "beta": beta,
            "max_steps": config.max_steps,
            "labeller": config.labeller,
        }
        for j in range(config.episodes)
    ]


def run_dagger(config: DaggerConfig) -> DaggerResult:
    """DAgger from the clone in ``config.init``; see the module docstring for what it writes.

    Raises:
        ValueError: a bad setting, a clone that is not a BC run, or one trained on another env.
        FileNotFoundError: no clone there.
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from train.bc import LOSS_FILE, fit_actor
    from train.trainer import _register_envs

    init = _check(config)
    _register_envs()
    obs, actions, clone_config = _clone_data(init)
    _checked_clone_config(config, clone_config, init)
    env_kwargs = {**(clone_config.get("env_kwargs") or {}), **config.extra_env_kwargs}
    import torch

    # One thread: on a machine whose cores also run roll-outs or training, torch's thread pool
    # waits on descheduled threads (measured beside a PPO run on 2 cores: 116 s an epoch of 107k
    # samples with the default, 2.5-3 s with one thread).
    torch.set_num_threads(1)
    model = PPO.load(init / "best_model.zip", device="cpu")
    with (init / "vecnormalize.pkl").open("rb") as f:
        norm: VecNormalize = pickle.load(f)
    run_dir = _start_run_folder(config, init, clone_config, env_kwargs)
    current = run_dir / "best_model.zip"
    model.save(current)
    all_obs, all_act = [obs], [np.asarray(actions, dtype=np.float32)]
    successes: list[int] = []
    start = time.perf_counter()
    with (run_dir / DAGGER_FILE).open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(_COLUMNS)
        for it in range(1, config.iterations + 1):
            beta = config.beta * 0.5 ** (it - 1)
            results = _roll_outs(_iteration_jobs(config, it, current, env_kwargs, beta), config.workers)
            wins = sum(r["success"] for r in results)
            successes.append(wins)
            all_obs += [r["obs"] for r in results if r["steps"]]
            all_act += [r["labels"] for r in results if r["steps"]]
            data_obs, data_act = np.concatenate(all_obs), np.concatenate(all_act)
            fit_actor(
                model,
                "ppo",
                np.asarray(norm.normalize_obs(data_obs)),
                data_act,
                epochs=config.epochs,
                batch_size=config.batch_size,
                lr=config.lr,
                seed=config.seed + it,
                loss_path=run_dir / LOSS_FILE,
                verbose=0,
            )
            (run_dir / f"iter_{it}").mkdir(exist_ok=True)
            model.save(run_dir / f"iter_{it}" / "best_model.zip")
            model.save(current)
            labelled = sum(r["steps"] for r in results)
            wall = time.perf_counter() - start
            row = [it, f"{beta:.4g}", config.episodes, wins, labelled, len(data_obs), f"{wall:.1f}"]
            writer.writerow(row)
            f.flush()
            if config.verbose:
                ends = sorted({str(r["termination"]) for r in results})
                print(
                    f"dagger {it}/{config.iterations}: the clone succeeded in {wins}/{config.episodes} "
                    f"roll-outs ({', '.join(ends)}); {labelled} steps labelled, {len(data_obs)} in the data, "
                    f"{wall:.0f} s",
                    flush=True,
                )
    return DaggerResult(
        run_dir=run_dir,
        model_path=current,
        successes=successes,
        samples=int(sum(len(o) for o in all_obs)),
        wall_s=time.perf_counter() - start,
    )


def add_dagger_arguments(p: argparse.ArgumentParser) -> None:
    """The ``--algo dagger`` options of ``hexdoor train`` (with ``--init``, ``--seed``, ``--epochs``, ...)."""
    g = p.add_argument_group("DAgger (--algo dagger, train/dagger.py; --init is the BC run)")
    g.add_argument("--iterations", type=int, default=4, help="roll-out and refit rounds (default: 4)")
    g.add_argument("--episodes", type=int, default=8, help="roll-outs per round (default: 8)")
    g.add_argument(
        "--beta",
        type=float,
        default=0.0,
        help="first round's share of steps the expert drives, halved each round (default: 0)",
    )
    g.add_argument(
        "--labeller",
        default="expert",
        help="the policy that labels the roll-outs, a spec as for hexdoor eval (default: expert)",
    )
    g.add_argument("--suite", default="paper", help="scenario suite of the roll-outs (default: paper)")
    g.add_argument("--workers", type=int, default=2, help="roll-out processes (default: 2)")
    g.add_argument(
        "--rollout-steps", type=int, default=None, help="roll-outs' horizon (default: as registered)"
    )


def run_cli(args: argparse.Namespace, argv: Sequence[str]) -> int:
    """``hexdoor train --algo dagger ...`` from parsed arguments; returns the exit status."""
    if args.init is None:
        print("hexdoor train: --algo dagger needs --init BC_RUN (a run of --algo bc)", file=sys.stderr)
        return 2
    try:
        result = run_dagger(
            DaggerConfig(
                env_id=args.env,
                init=args.init,
                iterations=args.iterations,
                episodes=args.episodes,
                beta=args.beta,
                labeller=args.labeller,
                suite=args.suite,
                seed=args.seed,
                epochs=args.epochs,
                batch_size=args.batch_size,
                lr=args.lr,
                workers=args.workers,
                max_steps=args.rollout_steps,
                log_folder=args.log_folder,
                verbose=max(1, args.verbose),
                command=["hexdoor", "train", *argv],
            )
        )
    except (ValueError, FileNotFoundError) as exc:
        print(f"hexdoor train: {exc}", file=sys.stderr)
        return 2
    print(f"run folder      {result.run_dir}")
    print(f"model           {result.model_path} (PPO.load reads it)")
    print(f"successes per round {result.successes}; {result.samples} steps of data; {result.wall_s:.0f} s")
    return 0
