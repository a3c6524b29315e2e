"""The safe stop as an action (``stop_action=True``): a 7th component that declares the door blocked."""

from __future__ import annotations

import pickle
import time
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import hexdoor_env  # noqa: F401  (registers HexDoor-v0 and the phase envs)
from hexdoor_env.door_env import HexDoorEnv
from hexdoor_env.phase_envs import LOCATE_DOOR_ID, LOCATE_HANDLE_ID
from hexdoor_env.scenario import SUITES
from policies.expert import ExpertParams, ExpertPolicy

ENV_IDS = ["HexDoor-v0", LOCATE_HANDLE_ID, LOCATE_DOOR_ID]
STRAIGHT = {"door_yaw_deg": 0.0, "lateral_offset": 0.0, "ft_noise_std": 0.0}
FORWARD = [0.0, 0.0, -1.0, 0.0, 0.0, 0.0]
# The expert's stop after ~16 steps: locate_door times out right after the tare (10 steps).
QUICK_STOP = ExpertParams(phase_timeout={"locate_door": 0.3})


def make(env_id: str = "HexDoor-v0", **kwargs: Any) -> HexDoorEnv:
    return gym.make(env_id, **kwargs).unwrapped  # type: ignore[return-value]


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.tobytes() == b.tobytes()
    return bool(a == b) and type(a) is type(b)


# ---------------------------------------------------------------------------
# Spaces and Gymnasium / SB3 conventions
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, stop_action=True)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env(env_id: str) -> None:
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(env_id, stop_action=True)
    check_env(env, warn=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_the_action_space_is_7d_only_when_asked_for(env_id: str) -> None:
    default, stop = make(env_id), make(env_id, stop_action=True)
    assert default.action_space == gym.spaces.Box(-1.0, 1.0, (6,), np.float32)
    assert stop.action_space == gym.spaces.Box(-1.0, 1.0, (7,), np.float32)
    assert not default.stop_action and stop.stop_action
    # EzPickle keeps the argument
    assert pickle.loads(pickle.dumps(stop)).action_space.shape == (7,)
    assert pickle.loads(pickle.dumps(default)).action_space.shape == (6,)


# ---------------------------------------------------------------------------
# The stop component
# ---------------------------------------------------------------------------
def test_stop_component_ends_the_episode_at_that_step_as_declare_blocked_does() -> None:
    declared, stop = make(), make(stop_action=True)
    scenario = {**STRAIGHT, "locked": True}
    declared.reset(seed=0, options={"scenario": scenario})
    stop.reset(seed=0, options={"scenario": scenario})
    for _ in range(5):  # 0.0 (and anything up to 0.5) walks on like the 6-D action, bit for bit
        a = declared.step(np.array(FORWARD))
        b = stop.step(np.array([*FORWARD, 0.0]))
        assert not b[2] and _same(a[4], b[4]) and a[0].tobytes() == b[0].tobytes() and a[1] == b[1]
    b = stop.step(np.array([*FORWARD, 0.5]))
    assert not b[2] and b[4]["termination"] is None
    declared.step(np.array(FORWARD))
    declared.declare_blocked()
    obs_a, rew_a, term_a, trunc_a, info_a = declared.step(np.array(FORWARD))
    obs_b, rew_b, term_b, trunc_b, info_b = stop.step(np.array([*FORWARD, 1.0]))
    assert term_b and not trunc_b and info_b["termination"] == "blocked" and info_b["correct_outcome"]
    assert info_b["declared_blocked"] and rew_b > 0.0
    assert (term_a, trunc_a, rew_a) == (term_b, trunc_b, rew_b)
    assert _same(info_a, info_b) and obs_a.tobytes() == obs_b.tobytes()


def test_stop_component_on_an_openable_door_is_blocked_but_not_correct() -> None:
    env = make(stop_action=True)
    env.reset(seed=0, options={"scenario": STRAIGHT})
    _, reward, terminated, _, info = env.step(np.array([0.0] * 6 + [0.9], dtype=np.float32))
    assert terminated and info["termination"] == "blocked" and not info["correct_outcome"]
    assert reward == 0.0 and info["sim_time"] == 0.0  # the stop step simulates nothing


@pytest.mark.parametrize("env_id", [LOCATE_HANDLE_ID, LOCATE_DOOR_ID])
def test_stop_component_ends_a_phase_episode_blocked(env_id: str) -> None:
    env = make(env_id, stop_action=True)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(np.zeros(7))
    assert not terminated and info["termination"] is None
    _, _, terminated, _, info = env.step(np.array([0.0] * 6 + [1.0]))
    assert terminated and info["termination"] == "blocked"


# ---------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("bad", "given"),
    [
        (np.zeros(6), r"\(6,\)"),
        (np.zeros(5), r"\(5,\)"),
        (np.zeros(8), r"\(8,\)"),
        (np.zeros((2, 7)), r"\(2, 7\)"),
    ],
)
def test_a_wrong_shape_names_the_shape_given_and_expected(bad: np.ndarray, given: str) -> None:
    env = make(stop_action=True)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=rf"action must have shape \(7,\), got {given}"):
        env.step(bad)


def test_a_7d_action_on_the_default_env_says_what_is_missing() -> None:
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(6,\), got \(7,\).*stop_action=True"):
        env.step(np.zeros(7))


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_a_non_finite_stop_component_is_rejected_like_any_other(value: float) -> None:
    env = make(stop_action=True)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array([0.0] * 6 + [value]))
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array([value] + [0.0] * 6))


# ---------------------------------------------------------------------------
# The expert
# ---------------------------------------------------------------------------
def test_expert_with_stop_action_is_the_6d_expert_plus_its_stop_flag() -> None:
    env = make(stop_action=True)
    obs, _ = env.reset(seed=0, options={"scenario": STRAIGHT})
    plain, stopping = ExpertPolicy(QUICK_STOP), ExpertPolicy(QUICK_STOP, stop_action=True)
    steps = 0
    for _ in range(100):
        a = plain.act(obs)
        b = stopping.act(obs)
        steps += 1
        assert a.shape == (6,) and b.shape == (7,) and a.dtype == b.dtype == np.float32
        assert a.tobytes() == b[:6].tobytes()
        assert b[6] == (1.0 if stopping.stop_requested else 0.0)
        assert plain.stop_requested == stopping.stop_requested
        obs, _, terminated, _, info = env.step(b)
        if terminated:
            break
    assert stopping.stop_reason == "locate_door_timeout" and 10 < steps < 30
    assert info["termination"] == "blocked" and not info["correct_outcome"]


def test_expert_predict_gives_7d_actions_from_controllers_that_inherit_the_flag() -> None:
    env = make(stop_action=True)
    obs, _ = env.reset(seed=0, options={"scenario": STRAIGHT})
    expert = ExpertPolicy(QUICK_STOP, stop_action=True)
    single, state = expert.predict(obs)
    assert single.shape == (7,) and state is None and single[6] == 0.0
    batch, _ = expert.predict(np.stack([obs, obs]), episode_start=np.ones(2, dtype=bool))
    assert batch.shape == (2, 7) and np.all(batch[:, 6] == 0.0)
    assert all(c.stop_action for c in expert._batch)
    assert ExpertPolicy().predict(obs)[0].shape == (6,)
    for _ in range(40):  # the batch controllers reach their quick stop
        obs, _, terminated, _, _ = env.step(batch[0])
        if terminated:
            break
        batch, _ = expert.predict(np.stack([obs, obs]), episode_start=np.zeros(2, dtype=bool))
    assert terminated and np.all(batch[:, 6] == 1.0)


def test_the_harness_runs_a_7d_expert_with_one_stop_step() -> None:
    """The harness's declare_blocked() and the action's stop mark the same step: one stop, not two."""
    from eval.harness import run_episode

    def episode(flag: bool) -> dict[str, Any]:
        return run_episode(
            "expert",
            "paper",
            0,
            max_steps=200,
            policy_factory=lambda: ExpertPolicy(QUICK_STOP, stop_action=flag),
            env_kwargs={"stop_action": flag},
        )

    recs = [episode(False), episode(True)]
    for rec in recs:
        assert rec["error"] is None and rec["outcome"] == "blocked" and rec["stop_requested"]
    keep = ("outcome", "steps", "sim_time_s", "stop_reason", "peak_tool_force_n", "phase_timeline")
    assert {k: recs[0][k] for k in keep} == {k: recs[1][k] for k in keep}


@pytest.mark.integration
def test_evaluate_policy_stops_the_expert_at_a_locked_door() -> None:
    """A plain SB3 evaluation loop, no declare_blocked(): 2623 steps (52.4 s simulated), ~7 s wall."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    def make_env() -> gym.Env:
        return Monitor(gym.make("HexDoor-v0", stop_action=True, scenario_distribution=SUITES["blocked"]))

    venv = DummyVecEnv([make_env])
    venv.seed(3)
    venv.set_options({"scenario": {"ft_noise_std": 0.0, "lateral_offset": 0.0, "handle_side": "right"}})
    finals: list[dict[str, Any]] = []
    stops: list[float] = []

    def record(local: dict[str, Any], _: dict[str, Any]) -> None:
        stops.append(float(local["actions"][0][6]))
        if local["done"]:
            finals.append(dict(local["info"]))

    t0 = time.perf_counter()
    rewards, lengths = evaluate_policy(
        ExpertPolicy(stop_action=True),  # type: ignore[arg-type]
        venv,
        n_eval_episodes=1,
        callback=record,
        return_episode_rewards=True,
    )
    wall = time.perf_counter() - t0
    venv.close()
    info = finals[0]
    assert info["scenario"]["locked"]
    assert info["termination"] == "blocked" and info["correct_outcome"] and info["declared_blocked"]
    assert info["peak_tool_force"] < 250.0
    assert stops[-1] == 1.0 and not any(stops[:-1])  # the stop is the episode's last action only
    assert lengths == [len(stops)] and rewards[0] > 0.0  # type: ignore[index]
    assert info["sim_time"] < 120.0, info["sim_time"]
    print(f"locked door: {lengths[0]} steps, {info['sim_time']:.1f} s simulated, {wall:.1f} s wall")
