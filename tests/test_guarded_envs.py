"""The decision-level envs (hexdoor_env/guarded_envs.py): real simulation, one guarded move per step."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import hexdoor_env  # noqa: F401  (registers the ids)
from hexdoor_env.guarded_envs import (
    DIRECTION_NAMES,
    DISTANCES,
    GUARDED_LOCATE_DOOR_ID,
    GUARDED_LOCATE_HANDLE_ID,
    SPEEDS,
)
from policies.guarded_search import GuardedSearchPolicy

FORWARD, BACK = DIRECTION_NAMES.index("forward"), DIRECTION_NAMES.index("back")
SLOW = SPEEDS.index(0.03)
# Seeds of the paper suite: 7001 puts the handle 0.21 m to the right, 6000 a -17 deg door 0.28 m away.
NEAR_HANDLE_SEED = 7001
DOOR_SEED = 6000


def _action(direction: str, distance: float, speed: float = 0.03) -> np.ndarray:
    return np.array([DIRECTION_NAMES.index(direction), DISTANCES.index(distance), SPEEDS.index(speed)])


@pytest.mark.parametrize("env_id", [GUARDED_LOCATE_HANDLE_ID, GUARDED_LOCATE_DOOR_ID])
@pytest.mark.parametrize("mode", ["discrete", "continuous"])
def test_check_env(env_id: str, mode: str) -> None:
    env = gym.make(env_id, action_mode=mode, horizon_steps=200)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped)
    structure = env.unwrapped.observation_structure
    assert sum(structure.values()) == env.observation_space.shape[0]
    env.close()


def test_same_seed_and_moves_give_the_same_episode() -> None:
    moves = [_action("forward", 0.2), _action("back", 0.02), _action("right", 0.1, 0.08)]

    def roll() -> list[tuple[np.ndarray, float, str, float]]:
        env = gym.make(GUARDED_LOCATE_HANDLE_ID)
        obs, _ = env.reset(seed=123)
        out = [(obs, 0.0, "reset", 0.0)]
        for a in moves:
            obs, reward, _, _, info = env.step(a)
            out.append((obs, reward, info["move_outcome"], info["episode_sim_time"]))
        env.close()
        return out

    first, second = roll(), roll()
    for (o1, r1, m1, t1), (o2, r2, m2, t2) in zip(first, second, strict=True):
        assert o1.tobytes() == o2.tobytes()
        assert (r1, m1, t1) == (r2, m2, t2)


def test_a_move_into_the_door_ends_on_the_pulse_and_one_into_free_space_at_its_distance() -> None:
    env = gym.make(GUARDED_LOCATE_HANDLE_ID)
    obs, info = env.reset(seed=NEAR_HANDLE_SEED)
    base = env.unwrapped
    tip0 = obs[base.observation_structure["base"] : base.observation_structure["base"] + 3].copy()
    # The tool starts 0.10-0.13 m from the door: a 0.2 m forward move meets it first.
    obs, _, terminated, _, info = env.step(_action("forward", 0.2))
    assert not terminated
    assert info["move_outcome"] == "pulse"
    assert 0.07 < info["move_travelled"] < 0.15
    assert info["contact_events"] == 1
    contacts = slice(sum(list(base.observation_structure.values())[:3]), None)
    newest = obs[contacts][:8]
    assert newest[7] == 1.0  # the slot is filled
    assert newest[5] > 0.9  # the door pushes the tool back (+Z, RCS)
    # Straight back 5 cm: nothing there, the move ends at its distance.
    obs, _, _, _, info = env.step(_action("back", 0.05))
    assert info["move_outcome"] == "arrived"
    assert abs(info["move_travelled"] - 0.05) < 0.005
    tip = obs[base.observation_structure["base"] : base.observation_structure["base"] + 3]
    assert tip[2] - tip0[2] < 0.0  # still nearer the door than at the start, 5 cm back from the touch
    assert info["decision_sim_time"] > 0.5
    env.close()


def test_the_scripted_search_takes_the_turning_pose_in_a_few_moves() -> None:
    env = gym.make(GUARDED_LOCATE_HANDLE_ID)
    policy = GuardedSearchPolicy("locate_handle")
    obs, info = env.reset(seed=NEAR_HANDLE_SEED)
    assert info["handle_offset"] < 0.0  # to the right
    seconds = info["episode_sim_time"]
    decisions = 0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(policy.act(obs))
        decisions += 1
        terms = [v for k, v in info.items() if k.startswith("reward_")]
        assert reward == pytest.approx(sum(terms), abs=1e-9)
        seconds += info["decision_sim_time"]
    assert info["termination"] == "success" and info["is_success"]
    assert decisions <= 8
    assert seconds == pytest.approx(info["episode_sim_time"], abs=1e-9)
    assert info["peak_tool_force"] < 100.0
    env.close()


def test_the_scripted_door_search_estimates_the_plane() -> None:
    env = gym.make(GUARDED_LOCATE_DOOR_ID)
    policy = GuardedSearchPolicy("locate_door")
    obs, info = env.reset(seed=DOOR_SEED)
    assert abs(info["scenario"]["door_yaw_deg"]) > 10.0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
    assert info["termination"] == "success"
    assert info["touch_count"] == 3
    assert info["door_normal_error_deg"] <= 2.0
    env.close()


def test_bad_moves_are_rejected_with_the_value_and_the_range() -> None:
    env = gym.make(GUARDED_LOCATE_HANDLE_ID, horizon_steps=100)
    env.reset(seed=0)
    base = env.unwrapped
    with pytest.raises(ValueError, match=r"distance=2\.0 m must be in \(0, 1\.6\] m"):
        base.guarded_move([1.0, 0.0, 0.0], 2.0)
    with pytest.raises(ValueError, match="distance=nan"):
        base.guarded_move([1.0, 0.0, 0.0], math.nan)
    with pytest.raises(ValueError, match="direction"):
        base.guarded_move([math.nan, 0.0, 0.0], 0.1)
    with pytest.raises(ValueError, match="direction"):
        base.guarded_move([0.0, 0.0, 0.0], 0.1)
    with pytest.raises(ValueError, match=r"speed=0\.5 m/s"):
        base.guarded_move([1.0, 0.0, 0.0], 0.1, 0.5)
    with pytest.raises(ValueError, match=r"0 <= a\[i\] < \[6, 8, 2\]"):
        env.step(np.array([6, 0, 0]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.array([0, 0]))
    env.close()
    cont = gym.make(GUARDED_LOCATE_HANDLE_ID, action_mode="continuous", horizon_steps=100)
    cont.reset(seed=0)
    with pytest.raises(ValueError, match="non-finite"):
        cont.step(np.array([0.0, 0.0, np.nan, 0.0, 0.0], dtype=np.float32))
    cont.close()


def test_bad_constructor_arguments_name_the_value() -> None:
    with pytest.raises(ValueError, match="task='walk'"):
        gym.make(GUARDED_LOCATE_HANDLE_ID, task="walk")
    with pytest.raises(ValueError, match="action_mode='grid'"):
        gym.make(GUARDED_LOCATE_HANDLE_ID, action_mode="grid")
    with pytest.raises(ValueError, match=r"max_distance=5\.0"):
        gym.make(GUARDED_LOCATE_HANDLE_ID, max_distance=5.0)
