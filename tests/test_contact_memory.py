"""The 50 Hz search memory (hexdoor_env/contact_memory.py): synthetic streams and the real simulation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hexdoor_env  # noqa: F401  (registers the ids)
from eval.episode import run_episode
from hexdoor_env.contact_memory import CONTACT_SLOT, MEMORY_ENV_IDS, ContactMemory, memory_structure
from hexdoor_env.door_env import OBSERVATION_SIZE, OBSERVATION_SLICES
from hexdoor_env.geometry import DEFAULT_GEOMETRY


def _obs(force: tuple[float, float, float] = (0.0, 0.0, 0.0), x: float = 0.0) -> np.ndarray:
    """A 49-float observation: the body at (x, 0, 0), upright, with this force on the tool."""
    obs = np.zeros(OBSERVATION_SIZE)
    obs[OBSERVATION_SLICES["ft_wrench"]][:3] = force
    obs[OBSERVATION_SLICES["body_position"]][0] = x
    obs[OBSERVATION_SLICES["body_orientation"]] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    obs[OBSERVATION_SLICES["gait_phase"]][0] = 1.0
    return obs


def _part(memory: ContactMemory, features: np.ndarray, name: str) -> np.ndarray:
    start = 0
    for part, size in memory.structure.items():
        if part == name:
            return features[start : start + size]
        start += size
    raise KeyError(name)


def test_events_begin_above_the_threshold_end_below_half_and_keep_their_peak() -> None:
    memory = ContactMemory(2, touch_force=3.5, tare_steps=10)  # a low threshold, as for a quiet sensor
    bias = (1.0, -2.0, 0.5)
    for _ in range(10):  # the tare: a constant bias, no noise
        memory.update(_obs(bias))
    assert memory.threshold == 3.5 and np.allclose(memory.bias[:3], bias)
    stream = [(0.0, 3.0), (0.01, 4.0), (0.02, 9.0), (0.03, 2.0), (0.04, 1.0), (0.05, 6.0), (0.06, 0.0)]
    stream.append((0.07, 5.0))
    for x, fz in stream:
        memory.update(_obs((bias[0], bias[1], bias[2] + fz), x=x))
    # Three events: from 4 N (peak 9 N, held through 2 N > 1.75 N), from 6 N, from 5 N; K = 2 kept.
    assert len(memory.events) == 2 and memory.in_contact
    features = memory.features(_obs(bias, x=0.07))
    slots = _part(memory, features, "contacts").reshape(2, CONTACT_SLOT)
    newest, older = slots
    tip_x = 0.07 + DEFAULT_GEOMETRY.tool_tip_rcs[0]
    assert np.allclose(newest[:3], 0.0) and np.allclose(older[:3], [0.05 - 0.07, 0.0, 0.0])
    assert np.allclose(newest[3:6], [0.0, 0.0, 1.0]) and newest[6] == pytest.approx(5.0 / 3.5)
    assert older[6] == pytest.approx(6.0 / 3.5) and newest[7] == older[7] == 1.0
    assert _part(memory, features, "in_contact")[0] == 1.0
    assert _part(memory, features, "tool_tip")[0] == pytest.approx(tip_x)
    explored = _part(memory, features, "explored")
    assert explored[0] == pytest.approx(-0.07) and explored[3] == pytest.approx(0.0)


def test_no_event_before_the_tare_and_a_noisy_sensor_raises_the_threshold() -> None:
    memory = ContactMemory(1, touch_force=3.5, tare_steps=10)
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 1.5, size=(10, 3))
    memory.update(_obs((50.0, 0.0, 0.0)))  # a large force during the tare is no event
    for row in noise[1:]:
        memory.update(_obs(tuple(row)))
    assert not memory.events
    sigma = float(np.vstack([[50.0, 0.0, 0.0], noise[1:]]).std(axis=0, ddof=1).max())
    assert memory.threshold == pytest.approx(max(3.5, 5.0 * sigma))
    with pytest.raises(ValueError, match="contact_history=0"):
        ContactMemory(0)
    with pytest.raises(ValueError, match=r"touch_force=-1\.0 N"):
        ContactMemory(2, touch_force=-1.0)
    with pytest.raises(ValueError, match="tare_steps=1"):
        ContactMemory(2, tare_steps=1)
    with pytest.raises(ValueError, match="contact_history=0"):
        gym.make("HexDoorLocateHandleMemory-v0", contact_history=0)


@pytest.mark.parametrize("env_id", sorted(MEMORY_ENV_IDS))
def test_the_memory_envs_lay_out_the_memory_after_the_phase_env_s_observation(env_id: str) -> None:
    # check_env, determinism and pickling run on every id in tests/test_conformance.py.
    env = gym.make(env_id, contact_history=2)
    assert env.observation_space.shape == (OBSERVATION_SIZE + sum(memory_structure(2).values()),)
    structure = env.unwrapped.observation_structure
    assert list(structure)[:7] == list(OBSERVATION_SLICES) and structure["contacts"] == 2 * CONTACT_SLOT
    obs, _ = env.reset(seed=3)
    assert obs.shape == env.observation_space.shape and np.all(np.isfinite(obs))
    env.close()


def test_the_memory_adds_to_the_observation_and_changes_no_episode() -> None:
    plain = run_episode("expert", "paper", 7001, env_id="HexDoorLocateHandle-v0", record=True)
    memory = run_episode("expert", "paper", 7001, env_id="HexDoorLocateHandleMemory-v0", record=True)
    assert plain["outcome"] == memory["outcome"] == "success"
    assert plain["sim_time_s"] == memory["sim_time_s"] and plain["steps"] == memory["steps"]
    assert plain["trace"] == memory["trace"]  # the same wrench, tip and feet at every step


def test_the_expert_s_door_touch_is_an_event_with_the_door_s_push_and_the_memory_is_deterministic() -> None:
    from policies.expert_warm_start import warm_start

    def roll(seed: int) -> tuple[list[np.ndarray], list[tuple[np.ndarray, np.ndarray]]]:
        from eval.loading import load_policy

        env = gym.make("HexDoorLocateHandleMemory-v0")
        policy = load_policy("expert")
        policy.reset()
        obs, _ = env.reset(seed=seed)
        warm_start(policy, env.unwrapped, obs)
        memory = env.unwrapped.memory
        observations = [obs]
        for _ in range(150):  # the tare, then forward until the door is touched
            obs, _, terminated, truncated, _ = env.step(policy.act(obs))
            observations.append(obs)
            if memory.events or terminated or truncated:
                break
        events = list(memory.events)
        env.close()
        return observations, events

    first, events = roll(7001)
    again, _ = roll(7001)
    assert len(first) == len(again) and all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    assert len(events) == 1
    tip, force = events[0]
    assert force[2] > 0.8 * np.linalg.norm(force)  # the door pushes the tool back (+z, RCS)
    assert tip[2] < -0.05  # the tool moved forward (-z) from its start to meet the door
