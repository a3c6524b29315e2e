"""How much two worker processes slow each other, and what that means for a 100-episode paper run.

Run ``python -m bench.bench_parallel [--json PATH] [--results DIR/results.json]``.

The evaluation harness runs its episodes on ``--workers`` processes.  On two truly independent cores
two workers deliver twice the episodes of one; on cores that share a physical core (hyper-threads)
or a host's memory bandwidth they slow each other down, and no change to hexdoor's code can win
that back.  This benchmark measures the slow-down on the machine it runs on, in two layers:

1. **physics**: raw ``mujoco.mj_step`` on states of a real expert episode (paper suite, seed 1000:
   the expert is run for ``--record-steps`` env steps and the full physics state and ``ctrl`` are kept
   every ``--every`` steps).  Each pass sets every kept state and steps it ``frame_skip`` times with
   its ``ctrl`` held; passes repeat until ``--physics-seconds`` have gone by, so that the physics
   layer keeps both cores busy about as long as the expert layer does.  Microseconds per ``mj_step``
   call, one process alone (pinned to one core) and two processes at once (pinned to two cores,
   started together by a barrier), over the whole run and for its first and last pass.  The two
   differ on this project's machine: two bare loops slowed each other by 1.01-1.09x over half a
   second but by 1.17-1.36x over four (CHANGELOG.md), so a short pass understates the slow-down;
2. **expert episode**: the wall time per env step of the first ``--episode-steps`` steps of the
   same expert episode (``HexDoor-v0`` with the expert in the loop, as the harness runs it), alone
   and two at once.

Solo and pair passes alternate, so a slow phase of the machine hits both alike; medians are
reported.  From the simulated time of a ``paper`` run (``--results``: its ``results.json``;
without it ``--sim-seconds``) it prints the wall time two workers need for that run, for the physics
alone and for the whole expert loop, with the pair timings (this machine) and with the solo timings
(what two independent cores would give).  The project's goal is a 100-episode ``paper`` run in
under 600 s on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from bench.output import write_result

SEED = 1000  # the paper suite's first seed: a full episode with every phase
SUITE = "paper"
RECORD_STEPS = 3000  # env steps of the expert episode to record states from (60 s simulated)
EVERY = 10  # keep every 10th step's state
EPISODE_STEPS = 1500  # env steps of the timed expert loop (30 s simulated)
PHYSICS_SECONDS = 4.0  # wall seconds of mj_step passes per measurement (the expert loop takes 3-5 s)
REPEATS = 3
GOAL_WALL_S = 600.0  # the 100-episode paper run's goal on 2 cores
WORKERS = 2
# Simulated seconds of a 100-episode paper run, used when no results.json is given (which run:
# docs/cluster.md#on-this-machine).
DEFAULT_SIM_SECONDS = 9465.0

State = tuple[NDArray[np.float64], NDArray[np.float64]]


def _make_env(max_steps: int) -> Any:
    import gymnasium as gym

    import hexdoor_env  # noqa: F401  (registers the envs)
    from hexdoor_env.scenario import SUITES

    return gym.make("HexDoor-v0", scenario_distribution=SUITES[SUITE], max_episode_steps=max_steps)


def record_states(steps: int, every: int) -> tuple[list[State], int]:
    """Full physics states and ``ctrl`` of every ``every``-th step of the expert's episode."""
    import mujoco

    from policies.expert import ExpertPolicy

    env = _make_env(steps + 1)
    obs, _ = env.reset(seed=SEED)
    expert = ExpertPolicy()
    physics = env.unwrapped.physics
    kind = mujoco.mjtState.mjSTATE_FULLPHYSICS
    size = mujoco.mj_stateSize(physics.model, kind)
    states: list[State] = []
    for k in range(steps):
        if k % every == 0:
            state = np.empty(size)
            mujoco.mj_getState(physics.model, physics.data, state, kind)
            states.append((state, physics.data.ctrl.copy()))
        obs, _, terminated, truncated, _ = env.step(expert.act(obs))
        if terminated or truncated:
            break
    frame_skip = int(env.unwrapped.frame_skip)
    env.close()
    return states, frame_skip


def _pin(core: int | None) -> None:
    if core is not None and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {core})


def physics_pass(
    model: Any, states: Sequence[State], frame_skip: int, min_seconds: float = 0.0
) -> tuple[float, list[float]]:
    """Microseconds per ``mj_step`` over passes of the recorded states, repeated for ``min_seconds``.

    Returns the figure over all passes (at least one) and that of each pass, in order.
    """
    import mujoco

    data = mujoco.MjData(model)
    kind = mujoco.mjtState.mjSTATE_FULLPHYSICS
    step = mujoco.mj_step
    calls_per_pass = len(states) * frame_skip
    durations: list[float] = []
    start = time.perf_counter()
    while True:
        pass_start = time.perf_counter()
        for state, ctrl in states:
            mujoco.mj_setState(model, data, state, kind)
            data.ctrl[:] = ctrl
            for _ in range(frame_skip):
                step(model, data)
        now = time.perf_counter()
        durations.append(now - pass_start)
        if now - start >= min_seconds:
            per_pass = [d / calls_per_pass * 1e6 for d in durations]
            return sum(durations) / (calls_per_pass * len(durations)) * 1e6, per_pass


def episode_pass(steps: int) -> float:
    """Microseconds of wall time per env step of the expert loop (env + expert), first ``steps`` steps."""
    from policies.expert import ExpertPolicy

    env = _make_env(steps + 1)
    obs, _ = env.reset(seed=SEED)
    expert = ExpertPolicy()
    done = 0
    start = time.perf_counter()
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(expert.act(obs))
        done += 1
        if terminated or truncated:
            break
    elapsed = time.perf_counter() - start
    env.close()
    return elapsed / done * 1e6


def _physics_model() -> Any:
    env = _make_env(10)
    env.reset(seed=SEED)
    return env.unwrapped.physics.model


def _worker(
    core: int | None,
    barrier: Any,
    queue: Any,
    states: list[State],
    frame_skip: int,
    episode_steps: int,
    physics_seconds: float,
) -> None:
    _pin(core)
    model = _physics_model()
    physics_pass(model, states[:10], frame_skip)  # warm the caches and the code paths
    barrier.wait()
    physics_us, passes = physics_pass(model, states, frame_skip, physics_seconds)
    barrier.wait()
    episode_us = episode_pass(episode_steps)
    queue.put((core, physics_us, passes, episode_us))


class Measurement(NamedTuple):
    """One worker's figures: ``mj_step`` us per call (all passes, first, last) and expert us per step."""

    physics: float
    first_pass: float
    last_pass: float
    episode: float


def measure(
    states: list[State],
    frame_skip: int,
    episode_steps: int,
    processes: int,
    cores: list[int | None],
    physics_seconds: float = PHYSICS_SECONDS,
) -> list[Measurement]:
    """Run ``processes`` workers at once; the :class:`Measurement` of each, in core order."""
    ctx = mp.get_context("spawn")
    barrier = ctx.Barrier(processes)
    queue = ctx.Queue()
    procs = [
        ctx.Process(
            target=_worker,
            args=(cores[i], barrier, queue, states, frame_skip, episode_steps, physics_seconds),
        )
        for i in range(processes)
    ]
    for proc in procs:
        proc.start()
    results = [queue.get() for _ in procs]
    for proc in procs:
        proc.join()
    return [
        Measurement(physics, passes[0], passes[-1], episode)
        for _, physics, passes, episode in sorted(results, key=lambda r: str(r[0]))
    ]


def _sim_seconds(results_path: Path | None, default: float) -> tuple[float, int | None, str]:
    if results_path is None:
        return default, None, "the 100-episode paper run of docs/results.md"
    data = json.loads(results_path.read_text())
    records = data["records"]
    return float(sum(r["sim_time_s"] for r in records)), len(records), str(results_path)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Measure, print the report and return it as a dict (also written to ``--json``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--json", type=Path, default=None, help="write the results to this JSON file")
    parser.add_argument("--results", type=Path, default=None, help="results.json of a paper run")
    parser.add_argument("--sim-seconds", type=float, default=DEFAULT_SIM_SECONDS)
    parser.add_argument("--record-steps", type=int, default=RECORD_STEPS)
    parser.add_argument("--every", type=int, default=EVERY)
    parser.add_argument("--episode-steps", type=int, default=EPISODE_STEPS)
    parser.add_argument("--repeats", type=int, default=REPEATS)
    parser.add_argument(
        "--physics-seconds",
        type=float,
        default=PHYSICS_SECONDS,
        help="wall seconds of mj_step passes per measurement (at least one pass)",
    )
    args = parser.parse_args(argv)
    for name in ("record_steps", "every", "episode_steps", "repeats"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')}={getattr(args, name)} must be >= 1")
    if not args.sim_seconds > 0.0:
        raise ValueError(f"--sim-seconds={args.sim_seconds} must be > 0")
    if not args.physics_seconds >= 0.0:
        raise ValueError(f"--physics-seconds={args.physics_seconds} must be >= 0")

    available = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    cores: list[int | None] = list(available[:WORKERS]) if len(available) >= WORKERS else [None, None]
    print(f"recording {args.record_steps} expert steps ({SUITE} seed {SEED}), every {args.every}th state")
    states, frame_skip = record_states(args.record_steps, args.every)
    print(f"{len(states)} states x {frame_skip} mj_step per pass; cores {cores}", flush=True)

    fields = Measurement._fields
    solo: dict[str, list[float]] = {k: [] for k in fields}
    pair: dict[str, list[float]] = {k: [] for k in fields}
    for rep in range(args.repeats):
        (alone,) = measure(states, frame_skip, args.episode_steps, 1, cores[:1], args.physics_seconds)
        both = measure(states, frame_skip, args.episode_steps, 2, cores, args.physics_seconds)
        for k in fields:
            solo[k].append(getattr(alone, k))
            pair[k] += [getattr(m, k) for m in both]
        print(
            f"repeat {rep + 1}/{args.repeats}: mj_step solo {alone.physics:.1f} us "
            f"(first pass {alone.first_pass:.1f}, last {alone.last_pass:.1f}), pair "
            + ", ".join(f"{m.physics:.1f} ({m.first_pass:.1f}, {m.last_pass:.1f})" for m in both)
            + f" us | expert step solo {alone.episode:.0f} us, pair "
            + ", ".join(f"{m.episode:.0f}" for m in both)
            + " us",
            flush=True,
        )

    med = {
        "solo": {k: statistics.median(v) for k, v in solo.items()},
        "pair": {k: statistics.median(v) for k, v in pair.items()},
    }
    sim_s, episodes, source = _sim_seconds(args.results, args.sim_seconds)
    ticks = sim_s / 0.001
    env_steps = ticks / frame_skip
    wall = {
        mode: {
            "physics_only_s": ticks * med[mode]["physics"] * 1e-6 / WORKERS,
            "expert_loop_s": env_steps * med[mode]["episode"] * 1e-6 / WORKERS,
        }
        for mode in ("solo", "pair")
    }
    slowdown = {k: med["pair"][k] / med["solo"][k] for k in fields}
    print()
    print(f"{'':34s}{'alone':>10s}{'two at once':>14s}{'slow-down':>11s}")
    for key, label, fmt in (
        ("physics", "mj_step (us per call)", ".1f"),
        ("first_pass", "  its first pass", ".1f"),
        ("last_pass", "  its last pass", ".1f"),
        ("episode", "expert loop (us per step)", ".0f"),
    ):
        print(f"{label:34s}{med['solo'][key]:10{fmt}}{med['pair'][key]:14{fmt}}{slowdown[key]:10.2f}x")
    print(
        f"  two workers deliver {2.0 / slowdown['episode']:.2f}x the episodes of one "
        f"(2.00x on independent cores)"
    )
    print(f"\npaper run: {sim_s:.0f} s simulated ({source}) on {WORKERS} workers, goal {GOAL_WALL_S:.0f} s:")
    print(
        f"  physics alone:   {wall['pair']['physics_only_s']:6.0f} s at this machine's pair speed, "
        f"{wall['solo']['physics_only_s']:6.0f} s on two independent cores"
    )
    print(
        f"  the expert loop: {wall['pair']['expert_loop_s']:6.0f} s at this machine's pair speed, "
        f"{wall['solo']['expert_loop_s']:6.0f} s on two independent cores"
    )
    result: dict[str, Any] = {
        "suite": SUITE,
        "seed": SEED,
        "states": len(states),
        "frame_skip": frame_skip,
        "episode_steps": args.episode_steps,
        "physics_seconds": args.physics_seconds,
        "cores": cores,
        "runs": {"solo": solo, "pair": pair},
        "median": med,
        "slowdown_pair_over_solo": slowdown,
        "paper_run": {
            "sim_seconds": sim_s,
            "episodes": episodes,
            "source": source,
            "workers": WORKERS,
            "goal_wall_s": GOAL_WALL_S,
            "wall_s": wall,
        },
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }
    write_result(args.json, result)
    return result


if __name__ == "__main__":
    main()
