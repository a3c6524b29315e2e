"""Learning throughput: the decision-level envs against the 50 Hz envs, and PPO on both interfaces.

Run ``python -m bench.bench_learning [--episodes N] [--ppo-steps N] [--runs RUN_DIR ...] [--out FILE]``.
It prints and writes (JSON):

1. **Decision-level envs**: ``HexDoorLocateHandleGuarded-v0`` and ``HexDoorLocateDoorGuarded-v0``
   driven by the scripted guarded search (:mod:`policies.guarded_search`) on ``--episodes`` seeds:
   decisions per wall second, simulated seconds per wall second, and decisions and simulated
   seconds per episode; next to it, in the same process, the 50 Hz phase env driven by the
   expert on the same seeds (steps per wall second, simulated seconds per wall second).
2. **PPO training throughput** with 1 and 2 workers on both interfaces (``--ppo-steps`` env steps
   each, no evaluation): env steps (moves or 50 Hz steps) per wall second and, at 50 Hz,
   simulated seconds per wall second (0.02 s a step; a move's length varies).
3. **Time to 90 % success** of finished training runs (``--runs``): from their monitor files, the
   wall time and env steps at which the training success rate over 20 consecutive episodes
   first reached 90 % (episodes from the task's own start only, where a curriculum ran), and
   the best evaluation.

Speeds are measured, never asserted; the machine's speed swings between runs, so compare only
figures from one run of this script.
"""

from __future__ import annotations

import argparse
import csv
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import hexdoor_env  # noqa: F401  (first: it sets MUJOCO_GL, headless, before mujoco is imported)

import gymnasium as gym
import numpy as np

from bench.output import write_result

_GUARDED = {
    "HexDoorLocateHandleGuarded-v0": "HexDoorLocateHandle-v0",
    "HexDoorLocateDoorGuarded-v0": "HexDoorLocateDoor-v0",
}
_TASK = {"HexDoorLocateHandleGuarded-v0": "locate_handle", "HexDoorLocateDoorGuarded-v0": "locate_door"}


def bench_decision_envs(episodes: int, first_seed: int = 7000) -> dict[str, Any]:
    """Section 1: the scripted search on each decision-level env, the expert on its 50 Hz env."""
    from policies.expert import ExpertPolicy
    from policies.expert_warm_start import warm_start
    from policies.guarded_search import GuardedSearchPolicy

    out: dict[str, Any] = {}
    for guarded_id, phase_id in _GUARDED.items():
        env = gym.make(guarded_id)
        policy = GuardedSearchPolicy(_TASK[guarded_id])
        decisions = 0
        sim = 0.0
        successes = 0
        start = time.perf_counter()
        for seed in range(first_seed, first_seed + episodes):
            policy.reset()
            obs, info = env.reset(seed=seed)
            done = False
            while not done:
                obs, _, terminated, truncated, info = env.step(policy.act(obs))
                decisions += 1
                done = terminated or truncated
            sim += float(info["episode_sim_time"])
            successes += bool(info["is_success"])
        wall = time.perf_counter() - start
        env.close()
        base_env = gym.make(phase_id)
        steps = 0
        base_sim = 0.0
        start = time.perf_counter()
        for seed in range(first_seed, first_seed + episodes):
            expert = ExpertPolicy()
            obs, info = base_env.reset(seed=seed)
            warm_start(expert, base_env.unwrapped, obs)
            t0 = float(info["sim_time"])
            done = False
            while not done:
                obs, _, terminated, truncated, info = base_env.step(expert.act(obs))
                steps += 1
                done = terminated or truncated
            base_sim += float(info["sim_time"]) - t0
        base_wall = time.perf_counter() - start
        base_env.close()
        out[guarded_id] = {
            "episodes": episodes,
            "scripted_successes": successes,
            "decisions_per_s": decisions / wall,
            "sim_s_per_wall_s": sim / wall,
            "decisions_per_episode": decisions / episodes,
            "sim_s_per_episode": sim / episodes,
            "reference_50hz": {
                "env": phase_id,
                "policy": "expert",
                "steps_per_s": steps / base_wall,
                "sim_s_per_wall_s": base_sim / base_wall,
                "steps_per_episode": steps / episodes,
            },
        }
    return out


def bench_ppo(steps: int) -> dict[str, Any]:
    """Section 2: PPO's training throughput with 1 and 2 workers on both interfaces."""
    from train.trainer import TrainConfig, train

    cases = {
        "HexDoorLocateHandle-v0": {"n_steps": 64, "batch_size": 64, "n_epochs": 10},
        "HexDoorLocateHandleGuarded-v0": {"n_steps": 32, "batch_size": 32, "n_epochs": 10},
    }
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for env_id, hyper in cases.items():
            for n_envs in (1, 2):
                n = max(steps, hyper["n_steps"] * n_envs)
                result = train(
                    TrainConfig(
                        algo="ppo",
                        env_id=env_id,
                        timesteps=n,
                        n_envs=n_envs,
                        log_folder=Path(tmp),
                        eval_freq=0,
                        eval_episodes=1,
                        save_freq=0,
                        hyperparams=dict(hyper),
                        progress=False,
                    )
                )
                per_step = _monitor_sim_seconds(result.run_dir, env_id)
                rate = result.train_steps_per_s
                out[f"{env_id} x{n_envs}"] = {
                    "env_steps": result.timesteps,
                    "env_steps_per_s": rate,
                    "sim_s_per_wall_s": per_step * rate if per_step is not None else None,
                }
    return out


def _monitor_sim_seconds(run_dir: Path, env_id: str) -> float | None:
    """Simulated seconds per training step: 0.02 s at 50 Hz; None for a move (its length varies)."""
    del run_dir
    return None if "Guarded" in env_id else 0.02


def time_to_success(run_dir: Path, level: float = 0.9, window: int = 20) -> dict[str, Any]:
    """Section 3: when a run's training success over ``window`` episodes first reached ``level``."""
    rows: list[tuple[float, bool, int]] = []
    for path in sorted((run_dir / "monitor").glob("train_*.monitor.csv")):
        with path.open() as f:
            f.readline()
            for row in csv.DictReader(f):
                easy = row.get("easy_start", "False").strip() == "True"
                if not easy:
                    rows.append((float(row["t"]), row["is_success"].strip() == "True", int(row["l"])))
    rows.sort()
    steps = 0
    reached: dict[str, Any] = {"wall_s": None, "env_steps": None}
    for i, (t, _, length) in enumerate(rows):
        steps += length
        recent = [ok for _, ok, _ in rows[max(0, i - window + 1) : i + 1]]
        if len(recent) == window and sum(recent) / window >= level:
            reached = {"wall_s": t, "env_steps": steps}
            break
    evals = run_dir / "eval" / "evaluations.npz"
    best = None
    if evals.is_file():
        data = np.load(evals)
        if "successes" in data and len(data["successes"]):
            rates = data["successes"].mean(axis=1)
            k = int(np.argmax(rates))
            best = {"success_rate": float(rates[k]), "env_steps": int(data["timesteps"][k])}
    return {
        "run": str(run_dir),
        "own_start_episodes": len(rows),
        f"reached_{level:g}": reached,
        "best_eval": best,
    }


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the sections asked for, print a table of each, write the JSON."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--episodes", type=int, default=4, help="episodes per env in section 1 (0: skip)")
    p.add_argument("--ppo-steps", type=int, default=256, help="env steps per PPO case in section 2 (0: skip)")
    p.add_argument("--runs", type=Path, nargs="*", default=[], help="training run folders for section 3")
    p.add_argument("--out", type=Path, default=Path("out/bench/bench_learning.json"), help="JSON output")
    args = p.parse_args(argv)
    result: dict[str, Any] = {}
    if args.episodes > 0:
        result["decision_envs"] = bench_decision_envs(args.episodes)
        print(
            "\n| env | decisions/s | sim s / wall s | decisions / episode "
            "| 50 Hz reference: steps/s, sim s / wall s |"
        )
        print("|---|---|---|---|---|")
        for env_id, r in result["decision_envs"].items():
            ref = r["reference_50hz"]
            print(
                f"| {env_id} | {r['decisions_per_s']:.2f} | {r['sim_s_per_wall_s']:.2f} | "
                f"{r['decisions_per_episode']:.1f} | "
                f"{ref['env']}: {ref['steps_per_s']:.0f}, {ref['sim_s_per_wall_s']:.2f} |"
            )
    if args.ppo_steps > 0:
        result["ppo"] = bench_ppo(args.ppo_steps)
        print("\n| PPO case | env steps/s | sim s / wall s |")
        print("|---|---|---|")
        for case, r in result["ppo"].items():
            sim = "-" if r["sim_s_per_wall_s"] is None else f"{r['sim_s_per_wall_s']:.2f}"
            print(f"| {case} | {r['env_steps_per_s']:.2f} | {sim} |")
    if args.runs:
        result["time_to_success"] = [time_to_success(run) for run in args.runs]
        print("\n| run | own-start episodes | 90 % reached at (wall s, env steps) | best evaluation |")
        print("|---|---|---|---|")
        for r in result["time_to_success"]:
            hit = r["reached_0.9"]
            when = "not reached" if hit["wall_s"] is None else f"{hit['wall_s']:.0f} s, {hit['env_steps']}"
            best = r["best_eval"]
            best_text = "-" if best is None else f"{best['success_rate']:.2f} at {best['env_steps']}"
            print(f"| {r['run']} | {r['own_start_episodes']} | {when} | {best_text} |")
    write_result(args.out, result)
    return result


if __name__ == "__main__":
    main()
