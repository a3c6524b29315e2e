"""Throughput of ``HexDoor-v0`` next to raw ``mj_step`` of the same scene, and where the overhead goes.

Run ``python -m bench.bench_env [--json PATH] [--seconds S]``.  In one process, pinned to one core:

1. **raw**: bare ``mujoco.mj_step`` calls on the env's own model and a copy of its data right after
   ``reset(seed=0)`` (the robot standing in front of the door, ``ctrl`` held at the settled set-points);
2. **env**: ``env.step`` of ``gym.make("HexDoor-v0")`` (with Gymnasium's default wrappers) for three
   action streams, resetting whenever an episode ends (resets are inside the timed loop, as in
   training):

   * ``random``: uniform random actions (seeded), random scenarios from ``reset(seed=0)``;
   * ``walk``: the constant action ``[-1, 0, 0, 0, 0, 0]`` (full speed to the robot's left, parallel
     to the door): the 3-3 gait steps all the time;
   * ``push``: ``[0, 0, -0.3, 0, 0, 0]`` (forward at 0.3 of full speed) from 0.1 m in front of the door,
     facing it square on: most of the run the tool presses on the latched door.

   For each the env steps/s, simulated seconds per wall second and the ratio
   ``env steps/s * frame_skip / raw steps/s`` (the share of raw physics throughput the env delivers;
   the project's goal is 0.8) are reported;
3. **paired**: the same physics without the env.  Each case is run once more, untimed, and MuJoCo's
   side of it recorded: the full physics state (with the solver's warm start) at the start of every
   env step and the ``ctrl`` of every tick (read by MuJoCo's control callback; checked to replay
   bit-identical to the env's run).  Then
   the case's env run is timed again from its start in chunks of ``--chunk`` env steps (25: 0.1-0.2 s
   of wall time), and each chunk is paired with bare ``mj_step`` replaying exactly its ticks and with
   as many raw ticks of the standing robot, the three in an order that rotates from chunk to chunk.
   The medians of the per-chunk ratios are reported: ``env/replay``, the share of its own physics'
   speed the env keeps (the cost of its Python, and any slow-down of ``mj_step`` it causes), and
   ``env/raw``, which also counts that the cases' physics is dearer than the standing robot's (tool
   contact, a swinging tripod, random scenarios).  Pairs a fraction of a second apart are what makes
   these ratios hold on a machine whose speed swings from second to second.  When the C kernels of
   the control layer are built (``hexdoor_env/fastpath.py``), a fourth member joins each chunk: a
   twin env stepping the same stream on the numpy reference (its physics checked against the same
   recording), for its ``env/replay`` and the kernels' speed-up, measured in the same pairs;
4. **profile**: one more pass of each stream under ``cProfile`` (around ``env.step`` only), with
   ``mj_step`` timed by MuJoCo's own clock (``data.timer[mjTIMER_STEP]`` of the env's ``MjData``):
   the control layer (``controller.plan`` and inside it the Eq. 7 rollout, the gait and the batched
   IK; the touch reflex ``controller.stop_body``), the observation ``_get_obs`` (and inside it Eq. 5,
   ``StanceEstimator.estimate``) and the info ``_get_info``: microseconds per env step and share of
   ``env.step``; "rest" is the per-tick loop of ``step`` itself (shown on its own, without the time
   inside ``mj_step`` but with the binding's call overhead), the failure checks, the reward and the
   Gymnasium wrappers.  Nothing in the env is replaced.  The profiler's own cost (about 80 Python
   calls per env step) is in these figures, so a bare pass of the same stream just before gives
   ``env.step`` and everything but ``mj_step`` without it;
5. **vector envs**: Stable-Baselines3 ``DummyVecEnv`` with one env against ``SubprocVecEnv`` with two
   worker processes (on every core the process may use, not pinned), random actions, env steps/s each
   and the speed-up, repeats interleaved.  Two workers can only run in parallel on two idle cores: on a
   machine shared with other work the speed-up measures the load as much as the env.

The repeats of the single-core cases are interleaved, so that a slow phase of the machine hits every case
alike, and the order of the cases rotates from repeat to repeat, so that no case always runs right after
the raw loop; medians are reported.  Machines vary: the CPU speed of these shared machines changes by up to
about 1.7x between runs, so only the ratios measured in one run mean anything, never the absolute
steps/s.  Absolute numbers of one run can be compared with ``bench.bench_scene`` only when both ran in
the same process (``python -m bench.run_all``).
"""

from __future__ import annotations

import argparse
import copy
import cProfile
import importlib
import inspect
import os
import platform
import pstats
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from numpy.typing import NDArray

import hexdoor_env  # noqa: F401  (registers HexDoor-v0)
from hexdoor_env import fastpath
from bench.bench_scene import pin_to_one_core
from bench.env_report import print_report
from bench.output import write_result

ENV_ID = "HexDoor-v0"
SIM_SECONDS = 20.0  # s of simulated time per timed run of each case
REPEATS = 3
# env steps per chunk of the paired env / replay / raw comparison: short enough (0.1-0.2 s of wall time)
# that a slow phase of the machine hits the three members of a pair alike
CHUNK_STEPS = 25
VEC_SECONDS = 20.0  # s of simulated time per env for the vector-env comparison
VEC_WARMUP_STEPS = 10  # untimed vector-env steps before the timed ones
CONTACT_FORCE = 10.0  # N, an observed tool force above this counts as a step in contact
RATIO_GOAL = 0.8  # env physics throughput / raw mj_step throughput the project aims at
WALK_ACTION = (-1.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # -X_R: full speed to the robot's left
PUSH_ACTION = (0.0, 0.0, -0.3, 0.0, 0.0, 0.0)  # -Z_R: forward, 0.03 m/s
# Square on to the door (so the walk stays parallel to the wall and the push hits the leaf).
SQUARE = {"door_yaw_deg": 0.0, "lateral_offset": 0.0}
PUSH_SCENARIO = {**SQUARE, "door_distance": 0.10}  # tool tip 0.1 m from the door: contact after ~3 s
WALK_SCENARIO = {**SQUARE, "door_distance": 0.30}

FloatArray = NDArray[np.float64]


# ---------------------------------------------------------------------------
# Cases
# ---------------------------------------------------------------------------
@dataclass
class EnvCase:
    """One action stream on its own env; the env is reset to the same start before every run."""

    name: str
    action: Callable[[np.random.Generator], FloatArray]
    options: dict[str, Any] | None
    env: Any = None
    runs: list[dict[str, float]] = field(default_factory=list)

    def start(self) -> np.random.Generator:
        """Reset to the case's start (seed 0) and return the action generator (seed 0)."""
        self.env.reset(seed=0, options=self.reset_options())
        return np.random.default_rng(0)

    def reset_options(self) -> dict[str, Any] | None:
        """The ``options`` of every ``reset`` of this case (the pinned scenario fields)."""
        return None if self.options is None else {"scenario": dict(self.options)}


def _random_action(rng: np.random.Generator) -> FloatArray:
    return rng.uniform(-1.0, 1.0, size=6)


def _constant(action: Sequence[float]) -> Callable[[np.random.Generator], FloatArray]:
    value = np.asarray(action, dtype=np.float64)

    def act(_rng: np.random.Generator) -> FloatArray:
        return value

    return act


def make_cases() -> list[EnvCase]:
    """The three action streams, each on its own ``gym.make(ENV_ID)``."""
    cases = [
        EnvCase("random", _random_action, None),
        EnvCase("walk", _constant(WALK_ACTION), WALK_SCENARIO),
        EnvCase("push", _constant(PUSH_ACTION), PUSH_SCENARIO),
    ]
    for case in cases:
        case.env = gym.make(ENV_ID)
    return cases


# ---------------------------------------------------------------------------
# Measurements
# ---------------------------------------------------------------------------
def raw_run(env: Any, steps: int) -> float:
    """Steps/s of bare ``mj_step`` on the env's model from its ``reset(seed=0)`` state, ctrl held."""
    env.reset(seed=0)
    physics = env.unwrapped.physics
    model = physics.model
    data = copy.copy(physics.data)  # leave the env's own data alone
    step = mujoco.mj_step
    start = time.perf_counter()
    for _ in range(steps):
        step(model, data)
    return steps / (time.perf_counter() - start)


# The replay restores the warm start too: without it the solver starts from a stale guess and the
# replayed physics is not the env's.
REPLAY_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS | mujoco.mjtState.mjSTATE_WARMSTART
_STEP_TIMER = mujoco.mjtTimer.mjTIMER_STEP


@dataclass
class Recording:
    """One case's run as MuJoCo saw it: per env step, the physics state at its start and every tick's ctrl."""

    steps: list[tuple[Any, FloatArray, FloatArray]]  # (model, state at the step's start, (ticks, nu) ctrl)
    ends: list[FloatArray]  # the state after each env step, to check the replay against

    @property
    def ticks(self) -> int:
        """Physics ticks in the recording."""
        return sum(len(rows) for _, _, rows in self.steps)


def _physics_clock(data: Any) -> tuple[float, int]:
    """MuJoCo's own account of ``mj_step`` on ``data`` so far: seconds inside it and calls.

    ``data.timer[mjTIMER_STEP]``, which mujoco >= 4 fills with its built-in clock (older versions
    only with a clock callback: the seconds then stay 0, the calls still count).
    """
    timer = data.timer[_STEP_TIMER]
    return float(timer.duration), int(timer.number)


def record_case(case: EnvCase, steps: int) -> Recording:
    """Run ``steps`` env steps of a case from its start (as :func:`env_run` does) and record its physics.

    Each tick's ``ctrl`` is read by MuJoCo's control callback (``mujoco.set_mjcb_control``, installed
    around each ``env.step`` only), which MuJoCo calls once in every ``mj_step``; the env itself is not
    touched.  The callback also runs in an ``mj_forward``, so each step's rows are checked against its
    ``mj_step`` count (:func:`_physics_clock`); RuntimeError if they differ.
    """
    env = case.env
    rng = case.start()
    rows: list[FloatArray] = []

    def record_ctrl(model: Any, data: Any) -> None:
        rows.append(np.array(data.ctrl))

    previous = mujoco.get_mjcb_control()
    recording = Recording(steps=[], ends=[])
    for _ in range(steps):
        physics = env.unwrapped.physics
        model, data = physics.model, physics.data
        start = np.empty(mujoco.mj_stateSize(model, REPLAY_STATE))
        mujoco.mj_getState(model, data, start, REPLAY_STATE)
        rows.clear()
        _, calls_before = _physics_clock(data)
        mujoco.set_mjcb_control(record_ctrl)
        try:
            _, _, terminated, truncated, _ = env.step(case.action(rng))
        finally:
            mujoco.set_mjcb_control(previous)
        ticks = _physics_clock(data)[1] - calls_before
        if len(rows) != ticks:
            raise RuntimeError(f"recorded {len(rows)} ctrl rows for {ticks} mj_step calls in one env step")
        end = np.empty_like(start)
        mujoco.mj_getState(model, data, end, REPLAY_STATE)
        recording.steps.append((model, start, np.array(rows).reshape(len(rows), model.nu)))
        recording.ends.append(end)
        if terminated or truncated:
            env.reset(options=case.reset_options())
    return recording


_Prepared = list[tuple[Any, Any, memoryview, FloatArray, list[memoryview]]]


def _prepare(recording: Recording) -> _Prepared:
    """Per env step: model, a data of its own, memoryviews of its ``ctrl`` and of every tick's ctrl."""
    datas: dict[int, Any] = {}
    prepared: _Prepared = []
    for model, start, ctrl_rows in recording.steps:
        data = datas.get(id(model))
        if data is None:
            data = datas[id(model)] = mujoco.MjData(model)
        # memoryviews: their copy costs a fraction of numpy's indexing (as in the env's tick loop)
        prepared.append((model, data, data.ctrl.data, start, [row.data for row in ctrl_rows]))
    return prepared


def _replay(steps: _Prepared) -> float:
    """Wall seconds of bare ``mj_step`` replaying ``steps``: each step's start state, then its ticks."""
    step = mujoco.mj_step
    set_state = mujoco.mj_setState
    t0 = time.perf_counter()
    for model, data, ctrl, start, views in steps:
        set_state(model, data, start, REPLAY_STATE)
        for view in views:
            ctrl[:] = view
            step(model, data)
    return time.perf_counter() - t0


def _same_state(model: Any, data: Any, expected: FloatArray) -> bool:
    """Whether ``data``'s physics state (with the warm start) equals ``expected`` bit for bit."""
    got = np.empty_like(expected)
    mujoco.mj_getState(model, data, got, REPLAY_STATE)
    return bool(np.array_equal(got, expected))


def check_replay(recording: Recording) -> None:
    """Replay every step and compare its end state with the env's, bit for bit (RuntimeError if not)."""
    prepared = _prepare(recording)
    for entry, end in zip(prepared, recording.ends, strict=True):
        _replay([entry])
        if not _same_state(entry[0], entry[1], end):
            raise RuntimeError("the replay is not bit-identical to the env's physics")


def _check_env_state(env: Any, expected: FloatArray) -> None:
    """The env's physics state equals the recording's at the same step, bit for bit."""
    physics = env.unwrapped.physics
    if not _same_state(physics.model, physics.data, expected):
        raise RuntimeError("the timed env run left the recorded trajectory")


def _raw_ticks(model: Any, data: Any, ticks: int) -> float:
    """Wall seconds of ``ticks`` bare ``mj_step`` calls, continuing ``data``'s run."""
    step = mujoco.mj_step
    t0 = time.perf_counter()
    for _ in range(ticks):
        step(model, data)
    return time.perf_counter() - t0


def paired_run(case: EnvCase, recording: Recording, raw: tuple[Any, Any], chunk: int) -> dict[str, Any]:
    """The case's env run in chunks of ``chunk`` env steps, each paired with its replay and raw ticks.

    Within a chunk the three are timed one after another, in an order that rotates from chunk to
    chunk.  The env is deterministic, so chunk k of this run is chunk k of the (earlier, untimed)
    recording; each env chunk's end state is checked against it (RuntimeError if they differ).  A
    reset inside a chunk is timed apart and left out: its settle ticks are not in the replay.
    Returns the throughputs summed over the chunks and the medians (and quartiles) of the
    per-chunk ratios.
    """
    kernels = fastpath.kernels
    # With the C kernels built, a twin env runs the same stream on the numpy reference (the kernels
    # switched off around its steps): the same physics, bit for bit, at the reference's speed.
    members: dict[str, tuple[EnvCase, np.random.Generator, Any]] = {"env": (case, case.start(), kernels)}
    twin: EnvCase | None = None
    if kernels is not None:
        twin = EnvCase(case.name, case.action, case.options, env=gym.make(ENV_ID))
        members["reference"] = (twin, twin.start(), None)
    prepared = _prepare(recording)
    walls_of: dict[str, list[float]] = {name: [] for name in (*members, "replay", "raw")}
    ticks: list[int] = []
    ended = dict.fromkeys(members, False)  # whether a member's last step ended an episode (and reset)

    def run_env(name: str, count: int) -> float:
        member, rng, backend = members[name]
        env = member.env
        step = env.step
        reset_wall = 0.0
        fastpath.kernels = backend
        try:
            t0 = time.perf_counter()
            for _ in range(count):
                _, _, terminated, truncated, _ = step(member.action(rng))
                ended[name] = terminated or truncated
                if ended[name]:
                    t1 = time.perf_counter()
                    env.reset(options=member.reset_options())
                    reset_wall += time.perf_counter() - t1
            return time.perf_counter() - t0 - reset_wall
        finally:
            fastpath.kernels = kernels

    def timed(name: str, part: _Prepared, n_ticks: int) -> float:
        if name in members:
            return run_env(name, len(part))
        if name == "replay":
            return _replay(part)
        return _raw_ticks(raw[0], raw[1], n_ticks)

    names = tuple(walls_of)
    for index, first in enumerate(range(0, len(prepared), chunk)):
        part = prepared[first : first + chunk]
        n_ticks = sum(len(entry[4]) for entry in part)
        shift = index % len(names)
        order = names[shift:] + names[:shift]
        walls = {name: timed(name, part, n_ticks) for name in order}
        for name, (member, _, _) in members.items():
            if not ended[name]:  # after a reset the env is no longer at the recorded end state
                _check_env_state(member.env, recording.ends[first + len(part) - 1])
        for name, wall in walls.items():
            walls_of[name].append(wall)
        ticks.append(n_ticks)
    if twin is not None:
        twin.env.close()
    env_walls, replay_walls, raw_walls = walls_of["env"], walls_of["replay"], walls_of["raw"]
    # Same ticks in each pair: the throughput ratio is the inverse ratio of the wall times.
    over_replay = [r / e for r, e in zip(replay_walls, env_walls, strict=True)]
    over_raw = [r / e for r, e in zip(raw_walls, env_walls, strict=True)]
    reference: dict[str, Any] = {}
    if twin is not None:
        ref_walls = walls_of["reference"]
        ref_over_replay = [r / e for r, e in zip(replay_walls, ref_walls, strict=True)]
        speedup = [r / e for r, e in zip(ref_walls, env_walls, strict=True)]
        reference = {
            "reference_ticks_per_s": sum(ticks) / sum(ref_walls),
            "reference_ratio_env_over_replay": float(statistics.median(ref_over_replay)),
            "reference_ratio_env_over_replay_quartiles": [
                float(q) for q in np.percentile(ref_over_replay, [25, 75])
            ],
            "speedup_over_reference": float(statistics.median(speedup)),
            "speedup_over_reference_quartiles": [float(q) for q in np.percentile(speedup, [25, 75])],
        }
    return {
        **reference,
        "chunk_env_steps": chunk,
        "chunks": len(ticks),
        "ticks": int(sum(ticks)),
        "env_ticks_per_s": sum(ticks) / sum(env_walls),
        "replay_ticks_per_s": sum(ticks) / sum(replay_walls),
        "raw_ticks_per_s": sum(ticks) / sum(raw_walls),
        "ratio_env_over_replay": float(statistics.median(over_replay)),
        "ratio_env_over_replay_quartiles": [float(q) for q in np.percentile(over_replay, [25, 75])],
        "ratio_env_over_raw": float(statistics.median(over_raw)),
        "ratio_env_over_raw_quartiles": [float(q) for q in np.percentile(over_raw, [25, 75])],
    }


def env_run(case: EnvCase, steps: int) -> dict[str, float]:
    """``steps`` env steps of one case from its start, resetting when an episode ends (timed)."""
    env = case.env
    rng = case.start()
    dt = float(env.unwrapped.physics.model.opt.timestep)
    sim_time = 0.0
    prev_time = 0.0
    episodes_ended = 0
    reset_wall = 0.0
    touching = 0
    step = env.step
    start = time.perf_counter()
    for _ in range(steps):
        obs, _, terminated, truncated, info = step(case.action(rng))
        touching += bool(obs[0] ** 2 + obs[1] ** 2 + obs[2] ** 2 > CONTACT_FORCE**2)
        sim_time += info["sim_time"] - prev_time
        prev_time = info["sim_time"]
        if terminated or truncated:
            episodes_ended += 1
            t0 = time.perf_counter()
            env.reset(options=case.reset_options())
            reset_wall += time.perf_counter() - t0
            prev_time = 0.0
    wall = time.perf_counter() - start
    frame_skip = env.unwrapped.frame_skip
    return {
        "env_steps_per_s": steps / wall,
        "sim_s_per_wall_s": sim_time / wall,
        "physics_steps_per_s": sim_time / dt / wall,  # ticks actually simulated (a stop may cut a step)
        "env_steps_per_s_without_resets": steps / max(wall - reset_wall, 1e-12),
        "episodes_ended": episodes_ended,
        "reset_wall_s": reset_wall,
        "wall_s": wall,
        "ticks_per_step": sim_time / dt / steps,
        "contact_fraction": touching / steps,
        "frame_skip": frame_skip,
    }


_TICK_LOOP = "rest/tick loop without mj_step"


def _profile_targets(unwrapped: Any) -> list[tuple[str, Any]]:
    """``(label, function)`` of the parts of an env step the profile reports; ``"a/b"`` is part of ``"a"``.

    The functions are only looked up (by the class, for the env's methods), never replaced; one
    that is absent (renamed) is None and its row is left out.
    """
    from hexdoor_env import kinematics

    controller = unwrapped.controller
    env_class = type(unwrapped)
    # Eq. 5: the env's warm-started StanceEstimator, or body_pose_from_stance in older envs
    estimator = getattr(kinematics, "StanceEstimator", None)
    eq5 = getattr(estimator, "estimate", None) or getattr(kinematics, "body_pose_from_stance", None)
    return [
        ("controller.plan", controller.plan),
        ("controller.plan/mass_damper.rollout", controller.body.rollout),
        ("controller.plan/gait.plan", controller.gait.plan),
        # inside plan and stop_body (the touch reflex re-plans the rest of the step)
        ("controller.plan/inverse_kinematics_batch (+ stop_body)", kinematics.inverse_kinematics_batch),
        ("controller.stop_body", controller.stop_body),
        ("_get_obs", getattr(env_class, "_get_obs", None)),
        ("_get_obs/body_pose (Eq. 5)", eq5),
        ("_get_info", getattr(env_class, "_get_info", None)),
        # the per-tick loop around mj_step (reported without mj_step, inside "rest")
        (_TICK_LOOP, getattr(env_class, "_run_ticks", None)),
    ]


def _profile_key(function: Any) -> tuple[str, int, str] | None:
    """The key of a Python function (or bound method) in cProfile's rows, None for anything else."""
    function = inspect.unwrap(getattr(function, "__func__", function))
    code = getattr(function, "__code__", None)
    return None if code is None else cProfile.label(code)


@dataclass
class _Pass:
    """One pass of a case's stream: wall seconds inside ``env.step``, and MuJoCo's ``mj_step`` account."""

    step_wall: float = 0.0
    physics_seconds: float = 0.0
    physics_calls: int = 0
    resets: int = 0


def _profile_pass(case: EnvCase, steps: int, profiler: cProfile.Profile | None) -> _Pass:
    """``steps`` env steps of a case from its start; ``profiler`` (if any) on around each ``env.step``."""
    env = case.env
    unwrapped = env.unwrapped
    rng = case.start()
    out = _Pass()
    for _ in range(steps):
        action = case.action(rng)
        data = unwrapped.data  # a reset may compile another door: the data of this step
        seconds_before, calls_before = _physics_clock(data)
        if profiler is not None:
            profiler.enable()
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        out.step_wall += time.perf_counter() - t0
        if profiler is not None:
            profiler.disable()
        seconds_after, calls_after = _physics_clock(data)
        out.physics_seconds += seconds_after - seconds_before
        out.physics_calls += calls_after - calls_before
        if terminated or truncated:
            env.reset(options=case.reset_options())  # its settle ticks are outside both clocks
            out.resets += 1
    return out


def profile_run(case: EnvCase, steps: int) -> dict[str, Any]:
    """Where one env step's time goes (us per env step and share of ``env.step``), for one case.

    Two more passes of the case's stream, nothing in the env replaced.  In both, ``mj_step`` is timed
    by MuJoCo itself, ``data.timer[mjTIMER_STEP]`` of the env's ``MjData`` over each step
    (:func:`_physics_clock`: the time inside the physics, without the binding's call overhead, which
    stays in the tick loop).  The first pass runs bare: ``unprofiled`` holds its ``env.step`` and
    everything but ``mj_step``.  In the second ``cProfile`` runs around each ``env.step`` (not
    around the resets; ``builtins=False``, so a C call counts in its Python caller) and gives the
    cumulative time and calls of each function of :func:`_profile_targets`: ``parts``, as shares of
    that pass's ``env.step`` (the profiler's own cost included).
    """
    bare = _profile_pass(case, steps, None)
    profiler = cProfile.Profile(builtins=False)
    run = _profile_pass(case, steps, profiler)
    rows = pstats.Stats(profiler).stats  # key -> (primitive calls, calls, own s, cumulative s, callers)
    seconds = {"mj_step": run.physics_seconds}
    calls = {"mj_step": run.physics_calls}
    for label, function in _profile_targets(case.env.unwrapped):
        key = _profile_key(function)
        if key is None:
            continue
        _, n_calls, _, cumulative, _ = rows.get(key, (0, 0, 0.0, 0.0, {}))  # no row: never called
        seconds[label], calls[label] = float(cumulative), int(n_calls)

    def part(seconds: float, calls: int) -> dict[str, float]:
        return {
            "us_per_env_step": 1e6 * seconds / steps,
            "fraction_of_step": seconds / run.step_wall,
            "calls_per_env_step": calls / steps,
            "us_per_call": 1e6 * seconds / max(calls, 1),
        }

    # The tick loop contains the mj_step calls and the touch reflex: only its own time counts,
    # shown under "rest".
    if _TICK_LOOP in seconds:
        seconds[_TICK_LOOP] -= seconds["mj_step"] + seconds.get("controller.stop_body", 0.0)
    labels = [label for label in seconds if label != _TICK_LOOP]
    top = [label for label in labels if "/" not in label]
    parts = {label: part(seconds[label], calls[label]) for label in labels}
    parts["rest"] = part(run.step_wall - sum(seconds[label] for label in top), steps)
    if _TICK_LOOP in seconds:
        parts[_TICK_LOOP] = part(seconds[_TICK_LOOP], calls[_TICK_LOOP])
    overhead = run.step_wall - run.physics_seconds
    bare_overhead = bare.step_wall - bare.physics_seconds
    return {
        "steps": steps,
        "episodes_ended": run.resets,
        "us_per_env_step": 1e6 * run.step_wall / steps,
        "overhead_us_per_env_step": 1e6 * overhead / steps,
        "overhead_fraction": overhead / run.step_wall,
        "parts": parts,
        "unprofiled": {
            "us_per_env_step": 1e6 * bare.step_wall / steps,
            "mj_step_us_per_call": 1e6 * bare.physics_seconds / max(bare.physics_calls, 1),
            "overhead_us_per_env_step": 1e6 * bare_overhead / steps,
            "overhead_fraction": bare_overhead / bare.step_wall,
        },
    }


def _summarise_vec(runs: Sequence[dict[str, float]]) -> dict[str, Any]:
    sps = [r["env_steps_per_s"] for r in runs]
    return {
        "n_envs": int(runs[0]["n_envs"]),
        "vec_steps": int(runs[0]["vec_steps"]),
        "env_steps_per_s": float(statistics.median(sps)),
        "env_steps_per_s_best": max(sps),
        "env_steps_per_s_runs": sps,
        "episodes_ended": int(sum(r["episodes_ended"] for r in runs)),
    }


def _load_average() -> float | None:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else None


def _make_env() -> gym.Env[Any, Any]:
    # A worker process must register HexDoor-v0 itself (cloudpickle sends this function by value
    # when this file runs as __main__, without the module's imports).
    importlib.import_module("hexdoor_env")
    return gym.make(ENV_ID)


def vec_run(n_envs: int, subprocess: bool, vec_steps: int) -> dict[str, float]:
    """Env steps/s of an SB3 vector env of ``n_envs`` ``HexDoor-v0`` under random actions.

    Vector envs reset a finished env by themselves.  Creation, the first reset and a few warm-up steps
    are not timed.
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = [_make_env] * n_envs
    vec = SubprocVecEnv(fns) if subprocess else DummyVecEnv(fns)
    try:
        vec.seed(0)
        vec.reset()
        rng = np.random.default_rng(0)
        for _ in range(VEC_WARMUP_STEPS):  # first calls in a fresh process are slower
            vec.step(rng.uniform(-1.0, 1.0, size=(n_envs, 6)).astype(np.float32))
        actions = rng.uniform(-1.0, 1.0, size=(vec_steps, n_envs, 6)).astype(np.float32)
        start = time.perf_counter()
        dones = 0
        for k in range(vec_steps):
            _, _, done, _ = vec.step(actions[k])
            dones += int(done.sum())
        wall = time.perf_counter() - start
    finally:
        vec.close()
    return {
        "n_envs": n_envs,
        "vec_steps": vec_steps,
        "env_steps_per_s": n_envs * vec_steps / wall,
        "episodes_ended": dones,
        "wall_s": wall,
    }


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the benchmark, print the tables, optionally write JSON; return the result dict."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--json", type=Path, default=None, help="write the results to this JSON file")
    parser.add_argument(
        "--seconds", type=float, default=SIM_SECONDS, help="simulated seconds per timed run of each case"
    )
    parser.add_argument("--repeats", type=int, default=REPEATS)
    parser.add_argument(
        "--chunk", type=int, default=CHUNK_STEPS, help="env steps per chunk of the paired comparison"
    )
    parser.add_argument(
        "--vec-seconds", type=float, default=VEC_SECONDS, help="simulated seconds per env, vector envs"
    )
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.vec_seconds <= 0 or args.repeats < 1 or args.chunk < 1:
        parser.error("--seconds and --vec-seconds must be > 0, --repeats and --chunk >= 1")

    load_start = _load_average()
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    core = pin_to_one_core()
    cases = make_cases()
    unwrapped = cases[0].env.unwrapped
    frame_skip = int(unwrapped.frame_skip)
    cases[0].env.reset(seed=0)
    dt = float(unwrapped.physics.model.opt.timestep)
    env_steps = max(1, round(args.seconds / (frame_skip * dt)))
    raw_steps = env_steps * frame_skip

    raw_runs: list[float] = []
    for rep in range(args.repeats):
        raw_runs.append(raw_run(cases[0].env, raw_steps))
        # Rotate the order each repeat: the case right after the raw loop was measured ~5-10 %
        # slower (caches), and a fixed order handed that penalty to the same case every time.
        shift = rep % len(cases)
        for case in cases[shift:] + cases[:shift]:
            case.runs.append(env_run(case, env_steps))
    raw = float(statistics.median(raw_runs))
    env_result: dict[str, dict[str, Any]] = {}
    for case in cases:
        med = {key: float(statistics.median(r[key] for r in case.runs)) for key in case.runs[0]}
        sps = [r["env_steps_per_s"] for r in case.runs]
        env_result[case.name] = {
            **med,
            "episodes_ended": int(case.runs[0]["episodes_ended"]),
            "contact_fraction": float(case.runs[0]["contact_fraction"]),
            "frame_skip": frame_skip,
            "env_steps_per_s_min": min(sps),
            "env_steps_per_s_max": max(sps),
            "env_steps_per_s_runs": sps,
            "ratio_env_over_raw": med["env_steps_per_s"] * frame_skip / raw,
            "ratio_physics_steps_over_raw": med["physics_steps_per_s"] / raw,
            "meets_goal": bool(med["env_steps_per_s"] * frame_skip / raw >= RATIO_GOAL),
        }
    # Each case's physics, recorded once (untimed) and checked to replay bit for bit, then timed in
    # pairs with the env's run, chunk by chunk.
    raw_env: Any = gym.make(ENV_ID)
    raw_env.reset(seed=0)
    raw_physics = raw_env.unwrapped.physics
    raw_pair = (raw_physics.model, copy.copy(raw_physics.data))
    paired_cases: dict[str, Any] = {}
    for case in cases:
        recording = record_case(case, env_steps)
        check_replay(recording)
        paired_cases[case.name] = paired_run(case, recording, raw_pair, args.chunk)
        paired_cases[case.name]["meets_goal"] = bool(
            paired_cases[case.name]["ratio_env_over_replay"] >= RATIO_GOAL
        )
    raw_env.close()
    profile = {case.name: profile_run(case, env_steps) for case in cases}
    for case in cases:
        case.env.close()

    # Vector envs: give the process back every core it had, or both workers share one.
    if cores and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, set(cores))
    vec_steps = max(1, round(args.vec_seconds / (frame_skip * dt)))
    vec_runs: dict[str, list[dict[str, float]]] = {"dummy_1": [], "subproc_2": []}
    for _ in range(args.repeats):  # interleaved, like the single-core cases
        vec_runs["dummy_1"].append(vec_run(1, False, vec_steps))
        vec_runs["subproc_2"].append(vec_run(2, True, vec_steps))
    vec = {name: _summarise_vec(runs) for name, runs in vec_runs.items()}

    result: dict[str, Any] = {
        "note": "absolute steps/s vary ~1.7x between runs on these machines; compare ratios within one run",
        "machine": {
            "platform": platform.platform(),
            "python": sys.version.split()[0],
            "cpu_count": os.cpu_count(),
            # Other processes on the machine slow everything down; this shows whether there were any.
            "load_average_1min": {"start": load_start, "end": _load_average()},
        },
        "mujoco": mujoco.__version__,
        "control_backend": fastpath.backend(),
        "cpu": core,
        "dt": dt,
        "frame_skip": frame_skip,
        "sim_seconds": args.seconds,
        "env_steps": env_steps,
        "repeats": args.repeats,
        "ratio_goal": RATIO_GOAL,
        "contact_force_n": CONTACT_FORCE,
        "actions": {"walk": list(WALK_ACTION), "push": list(PUSH_ACTION)},
        "scenarios": {"random": "reset(seed=0) draws", "walk": WALK_SCENARIO, "push": PUSH_SCENARIO},
        "raw": {"steps_per_s": raw, "runs": raw_runs, "steps": raw_steps},
        "env": env_result,
        "paired": {"chunk_env_steps": args.chunk, "cases": paired_cases},
        "profile": profile,
        "vec": {
            "cores": len(cores) or os.cpu_count(),
            "vec_seconds": args.vec_seconds,
            **vec,
            "speedup": vec["subproc_2"]["env_steps_per_s"] / vec["dummy_1"]["env_steps_per_s"],
            # best-of: less sensitive to other processes taking a core during one repeat
            "speedup_best": vec["subproc_2"]["env_steps_per_s_best"] / vec["dummy_1"]["env_steps_per_s_best"],
        },
    }
    print_report(result)
    write_result(args.json, result)
    return result


if __name__ == "__main__":
    main()
