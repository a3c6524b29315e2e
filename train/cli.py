"""``hexdoor train``: train PPO, SAC or RecurrentPPO on a hexdoor env (a layer over :mod:`train.trainer`).

Examples::

    hexdoor train --algo ppo --env HexDoorLocateHandle-v0 --timesteps 200000 --seed 0
    hexdoor train --algo ppo --env HexDoorLocateHandle-v0 --residual --n-envs 2
    hexdoor train --algo sac --env HexDoorLocateDoor-v0 --hyperparams learning_starts=5000 batch_size=128
    hexdoor train --algo ppo --env HexDoorLocateHandle-v0 --resume logs/ppo/HexDoorLocateHandle-v0_1
    hexdoor train --algo recurrent_ppo --env HexDoorLocateHandle-v0 --max-episode-steps 3000
    hexdoor train --algo ppo --env HexDoorLocateHandle-v0 --frame-stack 4
    hexdoor train --algo ppo --env HexDoorLocateHandleGuarded-v0 --seeds 1,2,3 --backend ray
    hexdoor train --algo bc --env HexDoorLocateHandle-v0 --dataset hexdoor/locate-handle/expert-v0
    hexdoor train --algo ppo --env HexDoorLocateHandle-v0 --init logs/bc/HexDoorLocateHandle-v0_1
    hexdoor train --algo dagger --env HexDoorLocateHandleMemory-v0 --seed 9000 \
        --init logs/bc/HexDoorLocateHandleMemory-v0_1
    python -m train.cli --algo ppo --env HexDoor-v0 --timesteps 2048 --eval-freq 1024 --max-episode-steps 200

Hyperparameters come from ``train/hyperparams/<algo>.yml`` (keyed by env id, as in
rl-baselines3-zoo); ``--hyperparams key=value`` overrides them.  Each run writes
``logs/<algo>/<env>_<n>/`` (see :mod:`train.trainer`).  At the end it prints the
training throughput in env steps per second.  ``--seeds S1,S2,...`` trains one run per seed,
here or as Ray tasks (``--backend ray``), and aggregates their curves (:mod:`train.seeds`);
``hexdoor tune`` (:mod:`train.tune`) searches the hyperparameters.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``hexdoor train``."""
    p = argparse.ArgumentParser(
        prog="hexdoor train",
        description="Train a Stable-Baselines3 agent on a hexdoor env (rl-baselines3-zoo conventions).",
    )
    p.add_argument(
        "--algo",
        required=True,
        choices=["ppo", "sac", "recurrent_ppo", "bc", "dagger"],
        help="algorithm (recurrent_ppo: sb3-contrib's RecurrentPPO with an LSTM policy; bc: behaviour "
        "cloning of a Minari dataset into a PPO or SAC model, train/bc.py; dagger: DAgger on a BC run "
        "given by --init, the expert labelling the clone's roll-outs, train/dagger.py)",
    )
    p.add_argument("--env", required=True, help="env id, e.g. HexDoorLocateHandle-v0, HexDoorLocateDoor-v0")
    p.add_argument("--timesteps", type=int, default=None, help="env steps to train (default: the yml's)")
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    seeds.add_argument(
        "--seeds",
        default=None,
        metavar="S1,S2,...",
        help="train the configuration once per seed, each a run folder as --seed makes it, then write "
        "seeds_<env>.png and seeds_summary.json into the log folder (train/seeds.py)",
    )
    p.add_argument(
        "--backend",
        choices=["local", "ray"],
        default=None,
        help="with --seeds: local runs the seeds one after another here (default); ray runs one Ray "
        "task per seed with the run's n_envs CPUs",
    )
    p.add_argument("--address", default=None, help="with --backend ray: a Ray cluster's HOST:PORT")
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: the yml's)")
    p.add_argument(
        "--residual",
        action="store_true",
        help="learn a correction to the expert's action (train/residual.py)",
    )
    p.add_argument("--residual-scale", type=float, default=None, help="correction scale (default: yml, 0.3)")
    p.add_argument("--resume", type=Path, default=None, help="checkpoint .zip, or a run folder to continue")
    p.add_argument(
        "--init",
        type=Path,
        default=None,
        help="start a new run from this model's policy weights (a .zip or run folder, e.g. a BC run) and "
        "its VecNormalize statistics; the yml's hyperparameters (train/finetune.py)",
    )
    p.add_argument(
        "--critic-warmup",
        type=int,
        default=0,
        metavar="STEPS",
        help="with --init: freeze the actor for the updates on the first STEPS env steps while the "
        "critic fits the initial policy's returns (default: 0, a plain fine-tune)",
    )
    p.add_argument(
        "--init-std",
        type=float,
        default=None,
        metavar="STD",
        help="with --init, a PPO model of a Box action: set its action std to STD (a cloned std can be "
        "too narrow for PPO's updates: docs/learning.md; default: keep the model's)",
    )
    p.add_argument("--log-folder", type=Path, default=Path("logs"), help="root of the run folders")
    p.add_argument("--eval-freq", type=int, default=25_000, help="env steps between evals (0: end only)")
    p.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation")
    p.add_argument("--save-freq", type=int, default=50_000, help="env steps between checkpoints (0: none)")
    p.add_argument("--save-replay-buffer", action="store_true", help="SAC: checkpoint the replay buffer too")
    p.add_argument("--hyperparams", nargs="*", default=[], metavar="KEY=VALUE", help="override yml values")
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE", help="gym.make keyword args")
    p.add_argument("--max-episode-steps", type=int, default=None, help="horizon (default: as registered)")
    p.add_argument(
        "--frame-stack",
        type=int,
        default=None,
        metavar="K",
        help="feed the policy the last K observations (VecFrameStack, outside VecNormalize; recorded "
        "in config.yml, which hexdoor eval reads); default: a resumed run's, else the yml's, else 1",
    )
    p.add_argument("--vec-env", default="auto", choices=["auto", "dummy", "subproc"], help="VecEnv class")
    p.add_argument("--device", default="cpu", help="torch device (default: cpu)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default: 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("-v", "--verbose", type=int, default=0, help="SB3 verbosity (0, 1, 2)")
    from train.bc import add_bc_arguments
    from train.dagger import add_dagger_arguments

    add_bc_arguments(p)
    add_dagger_arguments(p)
    return p


def _seeds_error(args: argparse.Namespace) -> str | None:
    """What is wrong with ``--seeds``, ``--backend`` and ``--address`` together; None: nothing."""
    if args.seeds is None:
        if args.backend is not None or args.address is not None:
            return "--backend and --address run several seeds: give --seeds S1,S2,..."
        return None
    if args.algo in ("bc", "dagger"):
        return f"--seeds trains ppo, sac or recurrent_ppo runs, not --algo {args.algo}"
    if args.address is not None and args.backend != "ray":
        return "--address is a Ray cluster's: add --backend ray"
    from train.seeds import parse_seeds

    try:
        parse_seeds(args.seeds)
    except ValueError as exc:
        return str(exc)
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``hexdoor train`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit status."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(args_list)
    error = _seeds_error(args)
    if error is not None:
        print(f"hexdoor train: {error}", file=sys.stderr)
        return 2
    if args.algo == "bc":
        from train.bc import run_cli

        return run_cli(args, args_list)
    if args.algo == "dagger":
        from train.dagger import run_cli as run_dagger_cli

        return run_dagger_cli(args, args_list)
    from train.trainer import TrainConfig, parse_assignments, train

    try:
        config = TrainConfig(
            algo=args.algo,
            env_id=args.env,
            timesteps=args.timesteps,
            seed=args.seed,
            n_envs=args.n_envs,
            residual=args.residual,
            residual_scale=args.residual_scale,
            log_folder=args.log_folder,
            eval_freq=args.eval_freq,
            eval_episodes=args.eval_episodes,
            save_freq=args.save_freq,
            save_replay_buffer=args.save_replay_buffer,
            resume=args.resume,
            init=args.init,
            critic_warmup=args.critic_warmup,
            init_std=args.init_std,
            hyperparams=parse_assignments(args.hyperparams),
            env_kwargs=parse_assignments(args.env_kwargs),
            max_episode_steps=args.max_episode_steps,
            frame_stack=args.frame_stack,
            vec_env=args.vec_env,
            device=args.device,
            threads=args.threads,
            progress=not args.no_progress,
            verbose=args.verbose,
            command=["hexdoor", "train", *args_list],
        )
        if args.seeds is not None:
            from train.seeds import run_seeds_cli

            return run_seeds_cli(args, args_list, config)
        result = train(config)
    except (ValueError, FileNotFoundError) as exc:
        print(f"hexdoor train: {exc}", file=sys.stderr)
        return 2
    print(f"run folder      {result.run_dir}")
    print(f"final model     {result.model_path}")
    print(f"best model      {result.best_model_path or '-'}")
    print(
        f"trained {result.timesteps} env steps ({result.total_timesteps} in total) with "
        f"{result.n_envs} env(s) in {result.wall_s:.1f} s"
    )
    print(
        f"throughput      {result.train_steps_per_s:.1f} env steps/s without evaluation "
        f"({result.eval_wall_s:.1f} s of it), {result.steps_per_s:.1f} env steps/s overall"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
