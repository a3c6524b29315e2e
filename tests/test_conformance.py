"""Conformance checks run on every registered hexdoor env id (as dm_control's ``suite_test.py`` does).

The ids are read from ``gymnasium.registry`` (every id starting with ``HexDoor`` once ``hexdoor_env``
is imported), so a newly registered env is checked without editing this file. Per id:

1. Gymnasium's and Stable-Baselines3's ``check_env`` on the unwrapped env;
2. determinism: two envs made alike, reset with one seed and given one action sequence, give
   bit-identical observations, rewards, terminated/truncated flags and infos;
3. pickling (EzPickle): the unpickled env, reset with the same seed, starts where the original does;
4. the reward is the sum of the ``info["reward_*"]`` terms at every step;
5. ``observation_structure`` adds up to the observation space.

Behaviours of particular envs (contact, gait, success, bad inputs) stay in their own test files.
"""

from __future__ import annotations

import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import load_env_creator

import hexdoor_env  # noqa: F401  (registers the ids)
from hexdoor_env.guarded_envs import GuardedMoveEnv

ENV_IDS = sorted(env_id for env_id in gym.registry if env_id.startswith("HexDoor"))
SEED = 11
STEPS_50HZ = 30  # 0.6 s of simulated time
STEPS_GUARDED = 3  # moves, each up to GUARDED_KWARGS["horizon_steps"] 50 Hz steps
GUARDED_KWARGS = {"horizon_steps": 200}  # bounds a move's simulated time (4 s)


def _is_guarded(env_id: str) -> bool:
    """Whether the id is a decision-level env (one guarded move per step)."""
    entry = load_env_creator(gym.spec(env_id).entry_point)  # type: ignore[arg-type]
    return isinstance(entry, type) and issubclass(entry, GuardedMoveEnv)


def _kwargs(env_id: str) -> dict[str, Any]:
    return dict(GUARDED_KWARGS) if _is_guarded(env_id) else {}


def _make(env_id: str) -> gym.Env[Any, Any]:
    return gym.make(env_id, **_kwargs(env_id)).unwrapped


def _actions(env_id: str) -> list[Any]:
    """A fixed action sequence sampled from the env's action space, seeded."""
    env = _make(env_id)
    env.action_space.seed(SEED)
    actions = [env.action_space.sample() for _ in range(STEPS_GUARDED if _is_guarded(env_id) else STEPS_50HZ)]
    env.close()
    return actions


Step = tuple[np.ndarray, float, bool, bool, dict[str, Any]]


def _rollout(env_id: str, actions: list[Any]) -> list[Step]:
    """Reset a fresh env with SEED and play ``actions``; the first entry is the reset."""
    env = _make(env_id)
    obs, info = env.reset(seed=SEED)
    out: list[Step] = [(obs, 0.0, False, False, info)]
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        out.append((obs, float(reward), bool(terminated), bool(truncated), info))
        if terminated or truncated:
            break
    env.close()
    return out


@pytest.fixture(scope="module")
def recorded() -> dict[str, tuple[list[Any], list[Step]]]:
    """Per env id, its ``_actions`` and one ``_rollout`` of them, made once for the module.

    The tests below that only read a roll-out share it; the determinism test plays the same actions
    on a second, fresh env and compares the two.
    """
    return {}


def _recorded_rollout(
    recorded: dict[str, tuple[list[Any], list[Step]]], env_id: str
) -> tuple[list[Any], list[Step]]:
    if env_id not in recorded:
        actions = _actions(env_id)
        recorded[env_id] = (actions, _rollout(env_id, actions))
    return recorded[env_id]


def _same(a: Any, b: Any) -> bool:
    """Bit-identical values: arrays by dtype, shape and bytes, floats by their bits (NaN included)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return (
            isinstance(b, np.ndarray)
            and a.dtype == b.dtype
            and a.shape == b.shape
            and a.tobytes() == b.tobytes()
        )
    if isinstance(a, float | np.floating):
        return type(a) is type(b) and np.float64(a).tobytes() == np.float64(b).tobytes()
    return type(a) is type(b) and bool(a == b)


def test_the_known_ids_are_found() -> None:
    known = {
        "HexDoor-v0",
        "HexDoorLocateHandle-v0",
        "HexDoorLocateDoor-v0",
        "HexDoorLocateHandleGuarded-v0",
        "HexDoorLocateDoorGuarded-v0",
    }
    assert known <= set(ENV_IDS)
    assert {env_id for env_id in ENV_IDS if _is_guarded(env_id)} == {
        "HexDoorLocateHandleGuarded-v0",
        "HexDoorLocateDoorGuarded-v0",
    }


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = _make(env_id)
    check_env(env, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env(env_id: str) -> None:
    from stable_baselines3.common.env_checker import check_env

    env = _make(env_id)
    check_env(env)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_and_actions_give_a_bit_identical_episode(
    env_id: str, recorded: dict[str, tuple[list[Any], list[Step]]]
) -> None:
    actions, first = _recorded_rollout(recorded, env_id)
    second = _rollout(env_id, actions)
    assert len(first) == len(second) > 1
    for i, ((o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2)) in enumerate(zip(first, second, strict=True)):
        assert o1.dtype == o2.dtype and np.array_equal(o1, o2), f"observation {i}"
        assert r1 == r2, f"reward {i}"
        assert (te1, tr1) == (te2, tr2), f"terminated/truncated {i}"
        assert i1.keys() == i2.keys(), f"info keys {i}"
        for key in i1:
            assert _same(i1[key], i2[key]), f"info[{key!r}] at {i}"


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_the_unpickled_env_starts_where_the_original_does(env_id: str) -> None:
    env = _make(env_id)
    obs, info = env.reset(seed=SEED)
    clone = pickle.loads(pickle.dumps(env))
    assert type(clone) is type(env)
    assert clone.observation_space == env.observation_space and clone.action_space == env.action_space
    obs_clone, info_clone = clone.reset(seed=SEED)
    assert np.array_equal(obs, obs_clone)
    assert _same(info, info_clone)
    env.close()
    clone.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_the_reward_is_the_sum_of_its_terms_at_every_step(
    env_id: str, recorded: dict[str, tuple[list[Any], list[Step]]]
) -> None:
    _, steps = _recorded_rollout(recorded, env_id)
    for i, (_, reward, _, _, info) in enumerate(steps[1:], start=1):
        terms = [value for key, value in info.items() if key.startswith("reward_")]
        assert terms, f"no reward_* terms in info at step {i}"
        assert reward == pytest.approx(sum(terms), abs=1e-9), f"step {i}"


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_the_observation_structure_adds_up_to_the_space(env_id: str) -> None:
    env = _make(env_id)
    structure = getattr(env, "observation_structure", None)
    if structure is None:
        pytest.skip(f"{env_id} has no observation_structure")
    assert env.observation_space.shape is not None
    assert sum(structure.values()) == env.observation_space.shape[0]
    env.close()
