"""Run every benchmark in one process and write their JSON to ``out/bench/``.

Run ``python -m bench.run_all [--out DIR] [--quick]`` (``make bench``).  It runs
:mod:`bench.bench_scene` (raw ``mj_step`` of the scene next to Ant-v5),
:mod:`bench.bench_env` (``HexDoor-v0`` against raw ``mj_step``, the per-part profile, SB3 vector
envs) and :mod:`bench.bench_parallel` (how much two worker processes slow each other, and the wall
time of a 100-episode paper run that follows), writing ``DIR/bench_scene.json``,
``DIR/bench_env.json``, ``DIR/bench_parallel.json`` and a short summary ``DIR/summary.json``.  The
first two run in this one process, so their absolute numbers are comparable with each other (the
machines vary ~1.7x between runs, never within one); ``bench_parallel`` times its own worker
processes, one after the other and two at once.
``--quick`` shortens every run (a smoke test, not a measurement).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from bench import bench_env, bench_parallel, bench_scene


def _restore_affinity(cores: set[int] | None) -> None:
    # bench_scene pins the process to one core; bench_env needs every core back for its vector envs.
    if cores and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, cores)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run both benchmarks, write their JSON files; return ``{"bench_scene": ..., "bench_env": ...}``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--out", type=Path, default=Path("out/bench"), help="output directory")
    parser.add_argument("--quick", action="store_true", help="short runs (smoke test, not a measurement)")
    args = parser.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    cores = set(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None

    scene_args = ["--json", str(out / "bench_scene.json")]
    env_args = ["--json", str(out / "bench_env.json")]
    parallel_args = ["--json", str(out / "bench_parallel.json")]
    if args.quick:
        scene_args += ["--seconds", "0.5", "--repeats", "1"]
        env_args += ["--seconds", "1", "--repeats", "1", "--vec-seconds", "1"]
        parallel_args += ["--record-steps", "200", "--episode-steps", "100", "--repeats", "1"]

    results: dict[str, Any] = {}
    wall: dict[str, float] = {}
    for name, module, bench_args in (
        ("bench_scene", bench_scene, scene_args),
        ("bench_env", bench_env, env_args),
        ("bench_parallel", bench_parallel, parallel_args),
    ):
        print(f"\n===== {name} {' '.join(bench_args)}", flush=True)
        _restore_affinity(cores)
        t0 = time.perf_counter()
        results[name] = module.main(bench_args)
        wall[name] = time.perf_counter() - t0
    _restore_affinity(cores)

    env = results["bench_env"]
    scene = results["bench_scene"]
    summary = {
        "note": "absolute steps/s vary ~1.7x between runs; ratios within this run are what to compare",
        "quick": args.quick,
        "wall_s": wall,
        "scene_steps_per_s": scene["steps_per_s"][bench_scene.HEXDOOR_CASE]["median"],
        "ratio_scene_over_ant_v5": scene["ratio_hexdoor_over_ant"],
        "ratio_scene_pyramidal_over_model": scene["ratio_pyramidal_over_model"],
        "env_raw_steps_per_s": env["raw"]["steps_per_s"],
        "env_steps_per_s": {name: case["env_steps_per_s"] for name, case in env["env"].items()},
        "ratio_env_over_raw": {name: case["ratio_env_over_raw"] for name, case in env["env"].items()},
        "ratio_env_over_replay_paired": {
            name: case["ratio_env_over_replay"] for name, case in env["paired"]["cases"].items()
        },
        "ratio_env_over_raw_paired": {
            name: case["ratio_env_over_raw"] for name, case in env["paired"]["cases"].items()
        },
        "ratio_goal": env["ratio_goal"],
        "mj_step_fraction_of_env_step": {
            name: prof["parts"]["mj_step"]["fraction_of_step"] for name, prof in env["profile"].items()
        },
        "subproc_2_over_dummy_1": env["vec"]["speedup"],
        "subproc_2_over_dummy_1_best": env["vec"]["speedup_best"],
        "load_average_1min": env["machine"]["load_average_1min"],
        "parallel_slowdown_pair_over_solo": results["bench_parallel"]["slowdown_pair_over_solo"],
        "paper_run_wall_s": results["bench_parallel"]["paper_run"]["wall_s"],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"\nwrote {out / 'bench_scene.json'}, {out / 'bench_env.json'}, {out / 'bench_parallel.json'}, "
        f"{out / 'summary.json'}"
    )
    return results


if __name__ == "__main__":
    main()
