"""``hexdoor train ... --seeds 1,2,3 [--backend local|ray] [--address ADDR]``: one config, several seeds.

Each seed is an ordinary run folder, as ``--seed`` makes it (its ``command.txt`` is the
``--seed`` command that reruns it alone).  ``--backend local`` (the default) trains the seeds one
after another in this process; ``--backend ray`` runs one Ray task per seed, each with as many
CPUs as the run has envs, on a local Ray or the cluster at ``--address`` (eval/ray_backend.py).

At the end the curves are aggregated into the log folder: ``seeds_<env>.png`` (training success
rate and return against env steps: each seed thin, their mean and min-max band;
:func:`train.curves.plot_seed_curves`) and ``seeds_summary.json`` (per seed: its folder, the
success rate and return of its last 20 training episodes, wall time).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from train.trainer import TrainConfig, TrainResult

__all__ = ["SEED_OPTIONS", "parse_seeds", "run_seeds", "run_seeds_cli", "seed_command"]

#: The options of several seeds, left out of each seed's own command.
SEED_OPTIONS = ("--seeds", "--backend", "--address")


def parse_seeds(text: str) -> list[int]:
    """``"1,2,3"`` -> ``[1, 2, 3]``.

    Raises:
        ValueError: an empty list or item, a non-integer, a seed given twice (named in the message).
    """
    items = [item.strip() for item in str(text).split(",")]
    if not any(items):
        raise ValueError(f"--seeds {text!r}: give a comma-separated list of integers, e.g. 1,2,3")
    seeds: list[int] = []
    for item in items:
        try:
            seed = int(item)
        except ValueError:
            raise ValueError(f"--seeds {text!r}: {item!r} is not an integer (e.g. --seeds 1,2,3)") from None
        if seed in seeds:
            raise ValueError(f"--seeds {text!r}: seed {seed} is given twice")
        seeds.append(seed)
    return seeds


def seed_command(argv: Sequence[str], seed: int) -> list[str]:
    """The ``hexdoor train`` command of one seed: ``argv`` less :data:`SEED_OPTIONS`, plus ``--seed``."""
    out: list[str] = []
    skip = False
    for token in argv:
        if skip:
            skip = False
        elif token in SEED_OPTIONS:
            skip = True
        elif not token.startswith(tuple(f"{option}=" for option in SEED_OPTIONS)):
            out.append(token)
    return ["hexdoor", "train", *out, "--seed", str(seed)]


def _train_seed(config: TrainConfig) -> tuple[TrainResult, float]:
    """One seed's run (in this process or a Ray task) and its wall time, set-up included."""
    from train.trainer import train

    start = time.perf_counter()
    result = train(config)
    return result, time.perf_counter() - start


def _absolute(config: TrainConfig) -> TrainConfig:
    """Paths made absolute: a Ray task need not run in this working directory."""

    def absolute(path: Path | None) -> Path | None:
        return Path(path).resolve() if path is not None else None

    return dataclasses.replace(
        config,
        log_folder=Path(config.log_folder).resolve(),
        resume=absolute(config.resume),
        init=absolute(config.init),
    )


def run_seeds(
    configs: Sequence[TrainConfig], backend: str = "local", address: str | None = None
) -> list[tuple[TrainResult | None, float, str | None]]:
    """Train each config (one per seed); per config ``(result or None, wall s, error or None)``.

    ``backend="ray"`` runs one Ray task per config, each with its run's n_envs CPUs.  A seed
    that fails is reported and the others go on; ``"local"`` runs them in turn and lets a
    failure stop the rest (as a single ``hexdoor train`` would).

    Raises:
        ValueError: an unknown backend or a bad setting (checked before any training).
        ValueError: no Ray cluster at ``address``.
    """
    from train.trainer import _plan

    if backend not in ("local", "ray"):
        raise ValueError(f"--backend {backend!r}: must be local or ray")
    plans = [_plan(config) for config in configs]  # every check before the first run starts
    if backend == "local":
        return [(*_train_seed(config), None) for config in configs]
    from eval.ray_backend import check_address, connect, require

    require("ray")
    if address is not None:
        check_address(address)
    import ray

    out: list[tuple[TrainResult | None, float, str | None]] = []
    with connect(address):
        task = ray.remote(_train_seed)
        refs = [
            task.options(num_cpus=plan.n_envs).remote(_absolute(config))
            for config, plan in zip(configs, plans, strict=True)
        ]
        for ref in refs:
            try:
                result, wall = ray.get(ref)
                out.append((result, wall, None))
            except Exception as exc:  # a RayTaskError wraps the run's own error
                out.append((None, math.nan, str(exc).strip().splitlines()[-1]))
    return out


def _seed_record(seed: int, result: TrainResult | None, wall: float, error: str | None) -> dict[str, Any]:
    """One seed of seeds_summary.json (the last 20 training episodes' success rate and return)."""
    from train.curves import load_curve, summary_row

    record: dict[str, Any] = {"seed": seed, "status": "error" if result is None else "completed"}
    record["run_dir"] = str(result.run_dir) if result is not None else None
    record["wall_s"] = wall if math.isfinite(wall) else None
    record["train_wall_s"] = result.wall_s if result is not None else None
    record["error"] = error
    if result is not None:
        row = summary_row(load_curve(result.run_dir, label=f"seed {seed}"))
        record["episodes"] = int(row["episodes"])
        record["env_steps"] = result.total_timesteps
        for key, name in (
            ("success_last_window", "final_success_rate"),
            ("return_last_window", "final_return"),
        ):
            value = float(row[key])
            record[name] = value if math.isfinite(value) else None
    return record


def aggregate(
    configs: Sequence[TrainConfig],
    outcomes: Sequence[tuple[TrainResult | None, float, str | None]],
    backend: str,
) -> tuple[Path, Path, list[dict[str, Any]]]:
    """Write ``seeds_<env>.png`` and ``seeds_summary.json`` into the log folder; their paths, the records."""
    from train.curves import WINDOW, load_curve, plot_seed_curves

    first = configs[0]
    folder = Path(first.log_folder)
    records = [_seed_record(c.seed, *outcome) for c, outcome in zip(configs, outcomes, strict=True)]
    curves = [
        load_curve(result.run_dir, label=f"seed {config.seed}")
        for config, (result, _, _) in zip(configs, outcomes, strict=True)
        if result is not None
    ]
    seeds = ", ".join(str(c.seed) for c in configs)
    figure = plot_seed_curves(
        curves, folder / f"seeds_{first.env_id}.png", f"{first.algo} on {first.env_id}, seeds {seeds}"
    )
    rates = [r["final_success_rate"] for r in records if r.get("final_success_rate") is not None]
    summary = {
        "algo": first.algo,
        "env_id": first.env_id,
        "backend": backend,
        "window": WINDOW,
        "figure": str(figure),
        "mean_final_success_rate": sum(rates) / len(rates) if rates else None,
        "seeds": records,
    }
    path = folder / "seeds_summary.json"
    path.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return figure, path, records


def run_seeds_cli(args: argparse.Namespace, argv: Sequence[str], config: TrainConfig) -> int:
    """``hexdoor train --seeds``: train, aggregate, print one line per seed; the exit status."""
    try:
        seeds = parse_seeds(args.seeds)
        configs = [dataclasses.replace(config, seed=s, command=seed_command(argv, s)) for s in seeds]
        outcomes = run_seeds(configs, args.backend or "local", args.address)
    except (ValueError, FileNotFoundError, RuntimeError, ImportError) as exc:
        print(f"hexdoor train: {exc}", file=sys.stderr)
        return 2
    figure, summary, records = aggregate(configs, outcomes, args.backend or "local")
    for record in records:
        if record["status"] == "error":
            print(f"seed {record['seed']:<8} failed: {record['error']}")
            continue
        rate = record.get("final_success_rate")
        shown = f"{rate:.2f}" if rate is not None else "-"
        print(
            f"seed {record['seed']:<8} {record['run_dir']}  success {shown} (last 20 training episodes), "
            f"{record['wall_s']:.1f} s"
        )
    print(f"figure          {figure}")
    print(f"summary         {summary}")
    return 0 if all(r["status"] == "completed" for r in records) else 1
