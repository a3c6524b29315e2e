"""DART demonstrations (train/action_noise.py): the env runs the action disturbed, the dataset keeps it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from hexdoor_env.scenario import SUITES
from tests.demo_data import DATASET_ID, ENV_ID, SEEDS, SUITE, direct_rollout, record_tiny
from train.action_noise import NOISE_COMPONENTS, HeldActionNoise

HORIZON = 40


def _disturbed_rollout(seed: int, std: float, hold: int) -> dict[str, np.ndarray]:
    """The expert on ``ENV_ID`` through the noise wrapper, as ``hexdoor demos`` runs it."""
    from policies.expert import ExpertPolicy
    from policies.expert_warm_start import warm_start

    env = HeldActionNoise(
        gym.make(ENV_ID, scenario_distribution=SUITES[SUITE], max_episode_steps=HORIZON), std, hold
    )
    policy = ExpertPolicy()
    policy.reset()
    obs, _ = env.reset(seed=seed)
    warm_start(policy, env.unwrapped, obs)
    observations, actions, noises = [obs], [], []
    done = False
    while not done:
        action = policy.act(obs)
        obs, _, terminated, truncated, info = env.step(action)
        observations.append(obs)
        actions.append(action)
        noises.append(info["action_noise"])
        done = terminated or truncated
    env.close()
    return {
        "observations": np.asarray(observations),
        "actions": np.asarray(actions),
        "noise": np.asarray(noises),
    }


def test_the_dataset_keeps_the_policys_actions_while_the_env_runs_them_disturbed(tmp_path) -> None:
    pytest.importorskip("minari")
    from train.demos import load_demo_dataset

    report = record_tiny(tmp_path, horizon=HORIZON, action_noise=0.3, noise_hold=5)
    assert report["recorded"] == 2
    dataset = load_demo_dataset(DATASET_ID, tmp_path)
    meta = dataset.storage.metadata
    assert meta["hexdoor"]["action_noise"] == {"std": 0.3, "hold_steps": 5}
    assert "DART" in meta["description"]
    for episode, seed in zip(dataset.iterate_episodes(), SEEDS, strict=True):
        disturbed = _disturbed_rollout(seed, 0.3, 5)
        np.testing.assert_array_equal(episode.observations, disturbed["observations"])
        np.testing.assert_array_equal(episode.actions, disturbed["actions"])  # the labels: undisturbed
        clean = direct_rollout(seed, HORIZON)
        assert not np.array_equal(episode.observations, clean["observations"])  # the noise moved the body


def test_the_noise_is_held_seeded_and_only_on_the_sweep_plane() -> None:
    env = HeldActionNoise(gym.make(ENV_ID, max_episode_steps=12), 0.2, hold=4)
    env.reset(seed=3)
    noises = [env.step(np.zeros(6, dtype=np.float32))[4]["action_noise"] for _ in range(12)]
    draws = np.asarray(noises)
    assert draws.shape == (12, len(NOISE_COMPONENTS))
    for start in (0, 4, 8):  # each draw held 4 steps, a new one after
        assert (draws[start : start + 4] == draws[start]).all()
    assert not np.array_equal(draws[0], draws[4]) and not np.array_equal(draws[4], draws[8])
    env.reset(seed=3)
    again = [env.step(np.zeros(6, dtype=np.float32))[4]["action_noise"] for _ in range(12)]
    np.testing.assert_array_equal(np.asarray(again), draws)
    env.close()
    # Only Fx and Fy are disturbed: the executed action differs from the given one there alone.
    seen: list[np.ndarray] = []

    class Spy(gym.Wrapper):
        def step(self, action):
            seen.append(np.asarray(action).copy())
            return self.env.step(action)

    spied = HeldActionNoise(Spy(gym.make(ENV_ID, max_episode_steps=3)), 0.2, hold=1)
    spied.reset(seed=0)
    given = np.full(6, 0.1, dtype=np.float32)
    spied.step(given)
    changed = np.flatnonzero(seen[0] != given).tolist()
    assert changed == list(NOISE_COMPONENTS)
    spied.close()


@pytest.mark.parametrize(
    ("std", "hold", "message"),
    [
        (-0.1, 25, r"std=-0\.1 must be a finite number >= 0"),
        (float("nan"), 25, "std=nan must be a finite number >= 0"),
        (0.1, 0, "hold=0 must be an integer >= 1"),
        (0.1, 2.5, r"hold=2\.5 must be an integer >= 1"),
    ],
)
def test_bad_noise_settings_are_refused(std: float, hold: int, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        HeldActionNoise(gym.make(ENV_ID, max_episode_steps=3), std, hold)


def test_a_discrete_action_is_refused() -> None:
    with pytest.raises(ValueError, match="Box action of >= 6 components"):
        HeldActionNoise(gym.make("CartPole-v1"), 0.1)
