"""The ``hexdoor`` command: ``hexdoor eval ...`` (this package) and ``hexdoor train ...`` (:mod:`train.cli`).

Examples::

    hexdoor eval --policy expert --suite paper --episodes 100 --seed 0 --workers 2 --out out/eval
    hexdoor eval --policy logs/ppo/HexDoor-v0_1/best_model.zip --suite wide --episodes 50 --out out/ppo
    hexdoor eval --policy logs/recurrent_ppo/HexDoorLocateHandle-v0_1 --episodes 10 --out out/lstm
    python -m eval.cli eval --policy scripted --episodes 4 --max-steps 300 --out /tmp/ev --video
    hexdoor demos --policy expert --env HexDoorLocateHandle-v0 --episodes 20 --seed 5000 --out datasets
    hexdoor eval --policy expert --episodes 100 --out out/eval --backend ray [--address HOST:PORT] [--resume]
    hexdoor sweep --policy expert --grid "door_yaw_deg=-45:45:15" --grid "ft_noise_std=0,1,2" \
        --episodes-per-cell 10 --out out/sweep [--backend ray]
    hexdoor tune --algo ppo --env HexDoorLocateHandleGuarded-v0 --samples 8 --budget 2048
"""

from __future__ import annotations

import os

import hexdoor_env  # noqa: F401  (first: it sets MUJOCO_GL, headless, before mujoco is imported)

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import Any


def _default_workers() -> int:
    return max(1, min(os.cpu_count() or 1, 8))


def _env_id(value: str) -> str:
    """``--env``: a registered Gymnasium id that starts with ``HexDoor``."""
    from eval.harness import check_env_id

    try:
        return check_env_id(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def _add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--backend",
        default="local",
        choices=["local", "ray"],
        help="local worker processes, or one Ray task per episode (default: local)",
    )
    parser.add_argument(
        "--address",
        default=None,
        help="with --backend ray: a running cluster ('auto', HOST:PORT, ray://HOST:PORT; default: "
        "RAY_ADDRESS if set, else a local Ray instance of --workers CPUs)",
    )


def _add_sweep_parser(sub: Any, suites: Any) -> None:
    sw = sub.add_parser(
        "sweep",
        help="success over a grid of scenario fields: a table, success maps and curves",
        description="Fix scenario fields cell by cell (the rest drawn from --suite), run "
        "--episodes-per-cell seeded episodes per cell, write sweep.csv/.json/.md and the figures.",
    )
    sw.add_argument("--policy", default="expert", help="as for hexdoor eval (default: expert)")
    sw.add_argument("--suite", default="paper", choices=sorted(suites), help="base suite (default: paper)")
    sw.add_argument("--env", default=None, type=_env_id, help="as for hexdoor eval")
    sw.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="FIELD=SPEC",
        help="a swept Scenario field: LOW:HIGH:STEP (ends included), V1,V2,... or V; repeatable",
    )
    sw.add_argument(
        "--random",
        action="append",
        default=[],
        metavar="FIELD=LOW:HIGH",
        help="a numeric field drawn uniformly per random cell (with --random-cells); repeatable",
    )
    sw.add_argument("--random-cells", type=int, default=0, help="random points (default: 0)")
    sw.add_argument("--episodes-per-cell", type=int, required=True, help="seeded episodes per cell")
    sw.add_argument("--seed", type=int, default=0, help="seed of each cell's first episode (default: 0)")
    sw.add_argument("--workers", type=int, default=_default_workers(), help="processes or local Ray CPUs")
    sw.add_argument("--out", required=True, help="output directory")
    sw.add_argument("--max-steps", type=int, default=None, help="max steps per episode (default: registered)")
    sw.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE", help="gym.make keyword args")
    sw.add_argument("--policy-kwargs", nargs="*", default=[], metavar="KEY=VALUE", help="policy keyword args")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")
    sw.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    sw.add_argument("--resume", action="store_true", help="continue the sweep in --out (finished cells kept)")
    _add_backend_arguments(sw)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (``eval`` and ``train`` subcommands)."""
    from hexdoor_env.scenario import SUITES

    parser = argparse.ArgumentParser(
        prog="hexdoor", description="hexdoor: evaluate (eval) or train (train) door-opening policies."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    ev = sub.add_parser(
        "eval",
        help="evaluate a policy on a scenario suite",
        description="Run a policy on a suite, write results.json/.md, figures and (optionally) a video.",
    )
    ev.add_argument(
        "--policy",
        default="expert",
        help="'expert', 'scripted', a saved SB3 model (.zip or its directory) or 'module:Class' "
        "(default: expert)",
    )
    ev.add_argument(
        "--suite", default="paper", choices=sorted(SUITES), help="scenario suite (default: paper)"
    )
    ev.add_argument(
        "--env",
        default=None,
        type=_env_id,
        help="any registered env whose id starts with HexDoor: the full task HexDoor-v0, a phase env "
        "(HexDoorLocateHandle-v0, HexDoorLocateDoor-v0; the expert is warm-started in the phase it "
        "starts in), ... Default: for a saved model whose run folder has a config.yml, the env it "
        "records (with its env_kwargs; a different --env is an error), else HexDoor-v0",
    )
    ev.add_argument("--episodes", type=int, default=20, help="number of episodes (default: 20)")
    ev.add_argument("--seed", type=int, default=0, help="seed of the first episode; episode i uses seed+i")
    ev.add_argument(
        "--workers", type=int, default=_default_workers(), help="worker processes (default: CPU count, <= 8)"
    )
    ev.add_argument("--out", required=True, help="output directory")
    ev.add_argument(
        "--video",
        action="store_true",
        help="write DIR/episode_<seed>.mp4 of the first episode (a 5x time-lapse at 25 fps, "
        "480x360 without shadows: about 1-2 minutes of rendering for a full expert episode)",
    )
    ev.add_argument(
        "--max-steps",
        type=int,
        default=None,
        help="max steps per episode, 20 ms each (default: as the env is registered; HexDoor-v0: "
        "15000 = 300 s)",
    )
    ev.add_argument(
        "--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE", help="gym.make keyword args of the env"
    )
    ev.add_argument(
        "--policy-kwargs",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="keyword args of a 'module:Class' policy (e.g. model=models/NAME)",
    )
    ev.add_argument("--no-progress", action="store_true", help="no progress bar")
    ev.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    _add_backend_arguments(ev)
    ev.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out: episodes its episodes.jsonl holds are not run again",
    )
    _add_sweep_parser(sub, SUITES)
    sub.add_parser(
        "train",
        help="train a policy (forwards its arguments to train.cli)",
        add_help=False,  # main() hands everything after `train` to train.cli unparsed
    )
    sub.add_parser(
        "report",
        help="write the results page (docs/results.md) from runs' results.json (eval.results_page)",
        add_help=False,  # main() hands everything after `report` to eval.results_page unparsed
    )
    sub.add_parser(
        "tune",
        help="search hyperparameters with Ray Tune (forwards its arguments to train.tune)",
        add_help=False,  # main() hands everything after `tune` to train.tune unparsed
    )
    sub.add_parser(
        "demos",
        help="record a policy's episodes as a Minari dataset (forwards its arguments to train.demos)",
        add_help=False,  # main() hands everything after `demos` to train.demos unparsed
    )
    return parser


def _train(argv: Sequence[str]) -> int:
    try:
        train_cli = importlib.import_module("train.cli")
    except ImportError as exc:
        print(f"hexdoor train: the training CLI (train.cli) is not available: {exc}", file=sys.stderr)
        return 2
    main = getattr(train_cli, "main", None)
    if main is None:
        print("hexdoor train: train.cli has no main(argv)", file=sys.stderr)
        return 2
    rc = main(list(argv))
    return rc if isinstance(rc, int) else 0


def _eval(args: argparse.Namespace) -> int:
    from eval.harness import evaluate

    for name in ("episodes", "workers", "max_steps"):
        value = getattr(args, name)
        if value is not None and value < 1:
            print(f"hexdoor eval: --{name.replace('_', '-')} must be >= 1", file=sys.stderr)
            return 2
    try:
        from train.trainer import parse_assignments  # YAML scalars, as hexdoor train reads them

        env_kwargs = parse_assignments(args.env_kwargs)
        policy_kwargs = parse_assignments(args.policy_kwargs)
        results = evaluate(
            args.policy,
            args.suite,
            args.episodes,
            args.seed,
            args.workers,
            args.out,
            video=args.video,
            progress=not args.no_progress,
            max_steps=args.max_steps,
            figures=not args.no_figures,
            env_id=args.env,
            env_kwargs=env_kwargs or None,
            policy_kwargs=policy_kwargs or None,
            backend=args.backend,
            address=args.address,
            resume=args.resume,
        )
    except (ValueError, ImportError, FileNotFoundError) as exc:  # a bad spec: no episode was run
        print(f"hexdoor eval: {exc}", file=sys.stderr)
        return 2
    n = results["episodes"]
    lo, hi = results["success_ci95"]
    clo, chi = results["correct_outcome_ci95"]
    wall_median = results["wall_time_s"]["median"]
    rtf = results["realtime_factor"]
    first, last = results["seeds"]
    print(f"{results['policy']} on {results['suite']}: {n} episodes, seeds {first}..{last}")
    print(
        f"  success rate          {100 * results['success_rate']:.1f} %  "
        f"(95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)"
    )
    print(
        f"  correct outcome rate  {100 * results['correct_outcome_rate']:.1f} %  "
        f"(95 % CI {100 * clo:.1f}-{100 * chi:.1f} %)"
    )
    print(f"  outcomes              {results['outcomes']}")
    if results["failures_by_phase"]:
        print(f"  failures by phase     {results['failures_by_phase']}")
    if results["crashes"]:
        print(f"  crashes               {results['crashes']} (tracebacks in results.json)")
    print(f"  median wall time per episode  {wall_median:.2f} s")
    print(f"  sim/wall ratio                {rtf:.2f}" if rtf is not None else "  sim/wall ratio  -")
    print(
        f"  total wall time               {results['total_wall_time_s']:.1f} s ({results['workers']} workers)"
    )
    print(f"  results in {args.out}/results.json, results.md and results.html")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from eval.sweep import parse_grid, parse_random, run_sweep
    from train.trainer import parse_assignments

    try:
        axes = [parse_grid(spec) for spec in args.grid] + [parse_random(spec) for spec in args.random]
        document = run_sweep(
            args.policy,
            axes,
            args.episodes_per_cell,
            args.seed,
            args.out,
            suite=args.suite,
            random_cells=args.random_cells,
            workers=args.workers,
            backend=args.backend,
            address=args.address,
            resume=args.resume,
            progress=not args.no_progress,
            env_id=args.env,
            env_kwargs=parse_assignments(args.env_kwargs) or None,
            policy_kwargs=parse_assignments(args.policy_kwargs) or None,
            max_steps=args.max_steps,
            figures=not args.no_figures,
        )
    except (ValueError, ImportError, FileNotFoundError) as exc:  # before any episode runs
        print(f"hexdoor sweep: {exc}", file=sys.stderr)
        return 2
    cells = document["cells"]
    episodes = sum(c["episodes"] for c in cells)
    successes = sum(c["successes"] for c in cells)
    print(f"{args.policy}: {len(cells)} cells, {episodes} episodes, {successes} successes")
    print(f"  table in {args.out}/sweep.csv and sweep.md; figures: {document['files'].get('figures', [])}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hexdoor`` console script; returns the exit status."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list and args_list[0] == "train":
        return _train(args_list[1:])
    if args_list and args_list[0] == "report":
        from eval.results_page import main as report_main

        return report_main(args_list[1:])
    if args_list and args_list[0] == "demos":
        from train.demos import main as demos_main

        return demos_main(args_list[1:])
    if args_list and args_list[0] == "tune":
        from train.tune import main as tune_main

        return tune_main(args_list[1:])
    args = build_parser().parse_args(args_list)
    if args.command == "eval":
        return _eval(args)
    if args.command == "sweep":
        return _sweep(args)
    return 2  # pragma: no cover - argparse rejects unknown commands


if __name__ == "__main__":
    sys.exit(main())
