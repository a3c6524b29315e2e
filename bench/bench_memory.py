"""Resident memory over many resets of ``HexDoor-v0``, each on a new door (a reset soak).

Run ``python -m bench.bench_memory [--resets N] [--every K] [--suite S] [--json PATH]``.  Every
reset of the ``wide`` suite draws a new door (width, height, handle height, closer), so it
compiles a new model and allocates a new ``MjData``; one step after each reset touches the data.
It prints the process's resident set size (RSS, from ``/proc/self/status``) every ``K`` resets,
and the growth after the warm-up (the first tenth of the resets), which a long training or
evaluation run would see.  A figure to read, not a bound: it depends on the allocator and the
machine.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import hexdoor_env  # noqa: F401  (registers HexDoor-v0)
from bench.output import write_result
from hexdoor_env.scenario import SUITES


def rss_mb() -> float:
    """Resident set size of this process (MB), from ``/proc/self/status`` (Linux)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status (this benchmark needs Linux)")


def run(resets: int, every: int, suite: str) -> dict[str, Any]:
    """Reset ``resets`` times (seeds 0, 1, ...), one step each; RSS every ``every`` resets."""
    env = gym.make("HexDoor-v0", scenario_distribution=SUITES[suite]).unwrapped
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    samples: list[tuple[int, float]] = [(0, rss_mb())]
    start = time.perf_counter()
    for k in range(1, resets + 1):
        env.reset(seed=k)
        env.step(action)
        if k % every == 0 or k == resets:
            samples.append((k, rss_mb()))
            print(f"  {k:>6} resets  RSS {samples[-1][1]:8.1f} MB", flush=True)
    wall = time.perf_counter() - start
    env.close()
    warm = next((mb for k, mb in samples if k >= resets // 10), samples[-1][1])
    return {
        "suite": suite,
        "resets": resets,
        "rss_mb": samples,
        "rss_start_mb": samples[0][1],
        "rss_after_warmup_mb": warm,
        "rss_end_mb": samples[-1][1],
        "growth_after_warmup_mb": samples[-1][1] - warm,
        "arena_mb": env.model.narena / 2**20,
        "wall_s": wall,
        "resets_per_s": resets / wall,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: print RSS as the soak goes, then the summary; optionally write JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resets", type=int, default=2000, help="resets, each a new door (default: 2000)")
    parser.add_argument("--every", type=int, default=200, help="print RSS every this many resets")
    parser.add_argument("--suite", default="wide", choices=sorted(SUITES), help="suite the doors come from")
    parser.add_argument("--json", type=Path, default=None, help="write the result here")
    args = parser.parse_args(argv)
    if args.resets < 1 or args.every < 1:
        parser.error(f"--resets {args.resets} and --every {args.every} must be >= 1")
    result = run(args.resets, args.every, args.suite)
    print(
        f"RSS {result['rss_start_mb']:.1f} MB at the start, {result['rss_after_warmup_mb']:.1f} MB after "
        f"the warm-up, {result['rss_end_mb']:.1f} MB after {result['resets']} resets: "
        f"{result['growth_after_warmup_mb']:+.1f} MB after the warm-up "
        f"(MjData arena {result['arena_mb']:.0f} MB, {result['resets_per_s']:.1f} resets/s)"
    )
    write_result(args.json, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
