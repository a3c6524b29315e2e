"""The same episodes through the local process pool and through Ray, side by side.

Run ``python -m bench.bench_ray [--episodes 40] [--seed 1000] [--workers 2] [--policy expert]
[--suite paper] [--max-steps N] [--json PATH]``.  It prints and writes (JSON):

1. **Ray's start-up**: the wall time of ``ray.init`` of a local instance with ``--workers`` CPUs
   and of its shutdown (nothing else running);
2. **the episodes**: ``--episodes`` episodes of ``--policy`` on ``--suite`` (seeds ``--seed``,
   ...) through :func:`eval.harness.evaluate` with ``backend="local"`` (``spawn`` processes) and
   then with ``backend="ray"`` (a local Ray instance started inside the run, its start-up
   included), each into its own temporary folder: the wall time of each, Ray's against the
   pool's as a ratio (the project's goal: within 5 %), the time the workers spent inside the
   episodes (the rest is start-up, scheduling and the tail), episodes per hour per core, and
   whether the two gave the same records (every field but the wall times).  ``--repeats N``
   runs N pairs in alternating order (local, ray, ray, local, ...) and reports medians.

The runs go one after the other, so a slow phase of the machine falls on one of them (this
project's machine swings by a third between minutes); compare only the figures of one run of
this script, and prefer ``--repeats 2`` or more.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import hexdoor_env  # noqa: F401  (first: it sets MUJOCO_GL, headless, before mujoco is imported)

from bench.output import write_result


def _strip(record: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in record.items() if not k.startswith("wall")}


def ray_start_up(workers: int) -> dict[str, float]:
    """Seconds to start a local Ray instance of ``workers`` CPUs, and to shut it down."""
    import ray

    t0 = time.perf_counter()
    ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    started = time.perf_counter() - t0
    t0 = time.perf_counter()
    ray.shutdown()
    return {"init_s": started, "shutdown_s": time.perf_counter() - t0}


def _one_run(
    backend: str, policy: str, suite: str, episodes: int, seed: int, workers: int, max_steps: int | None
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """One evaluation on ``backend`` in a temporary folder: its figures and its records."""
    from eval.harness import evaluate

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        results = evaluate(
            policy,
            suite,
            episodes,
            seed,
            workers,
            Path(tmp),
            progress=False,
            figures=False,
            max_steps=max_steps,
            backend=backend,
        )
        wall = time.perf_counter() - t0
    records = list(results["records"])
    figures = {
        "wall_s": wall,
        # the episodes' own wall times, summed: what the workers spent inside episodes
        "episode_wall_sum_s": sum(float(r.get("wall_time_s") or 0.0) for r in records),
        "episodes_per_hour_per_core": episodes / wall * 3600.0 / workers,
        "success_rate": results["success_rate"],
    }
    return figures, [_strip(r) for r in records]


def compare_backends(
    policy: str,
    suite: str,
    episodes: int,
    seed: int,
    workers: int,
    max_steps: int | None,
    repeats: int = 1,
) -> dict[str, Any]:
    """The same episodes on both backends, ``repeats`` times each, and the figures' medians.

    The order alternates (local, ray, then ray, local, ...), so that a slow phase of the machine
    does not always fall on the same backend.
    """
    runs: dict[str, list[dict[str, Any]]] = {"local": [], "ray": []}
    records: dict[str, list[dict[str, Any]]] = {}
    order = [("local", "ray") if i % 2 == 0 else ("ray", "local") for i in range(repeats)]
    for pair in order:
        for backend in pair:
            figures, recs = _one_run(backend, policy, suite, episodes, seed, workers, max_steps)
            runs[backend].append(figures)
            if records.setdefault(backend, recs) != recs:
                raise RuntimeError(f"{backend} gave other records on a repeat")
            print(
                f"  {backend:5s}  {figures['wall_s']:7.1f} s wall ({figures['episode_wall_sum_s']:7.1f} s "
                f"inside episodes)  {figures['episodes_per_hour_per_core']:6.1f} episodes/h/core  "
                f"success {figures['success_rate']:.2f}",
                flush=True,
            )
    out: dict[str, Any] = {"runs": runs}
    for backend, figs in runs.items():
        out[backend] = {key: statistics.median(f[key] for f in figs) for key in figs[0]}
    out["ray_over_local"] = out["ray"]["wall_s"] / out["local"]["wall_s"]
    out["same_records"] = records["local"] == records["ray"]
    return out


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the benchmark, print it, write its JSON; return the result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--policy", default="expert")
    parser.add_argument("--suite", default="paper")
    parser.add_argument("--max-steps", type=int, default=None)
    parser.add_argument("--repeats", type=int, default=1, help="pairs of runs, alternating the order")
    parser.add_argument("--json", type=Path, default=Path("out/bench/bench_ray.json"))
    args = parser.parse_args(argv)
    print(f"Ray start-up ({args.workers} CPUs):", flush=True)
    start = ray_start_up(args.workers)
    print(f"  ray.init {start['init_s']:.1f} s, ray.shutdown {start['shutdown_s']:.1f} s", flush=True)
    print(f"{args.episodes} episodes of {args.policy} on {args.suite}, {args.workers} workers:", flush=True)
    episodes = compare_backends(
        args.policy, args.suite, args.episodes, args.seed, args.workers, args.max_steps, args.repeats
    )
    print(
        f"  Ray / pool wall time {episodes['ray_over_local']:.3f}; same records: {episodes['same_records']}"
    )
    result = {
        "settings": vars(args) | {"json": str(args.json)},
        "cpu_count": os.cpu_count(),
        "ray_start_up": start,
        "episodes": episodes,
    }
    write_result(args.json, result)
    return result


if __name__ == "__main__":
    main()
