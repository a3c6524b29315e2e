"""The mirror-symmetric policy (train/mirror.py) and the guarded env's mirror (``mirror_spec``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th

import hexdoor_env  # noqa: F401  (registers the ids)
from hexdoor_env.guarded_envs import DIRECTION_NAMES, DISTANCES, GUARDED_LOCATE_HANDLE_ID
from train.mirror import MirroredRunningMeanStd, MirrorSymmetricPolicy, check_spec, mirror_obs

ENV_KWARGS = {"base_observation": False, "contact_history": 2, "search_box": None}


def _env() -> gym.Env:  # type: ignore[type-arg]
    return gym.make(GUARDED_LOCATE_HANDLE_ID, **ENV_KWARGS)


def _move(direction: str, distance: float) -> np.ndarray:
    return np.array([DIRECTION_NAMES.index(direction), DISTANCES.index(distance)])


def _episode(scenario: dict, sweep: str) -> tuple[np.ndarray, list[str], dict]:  # type: ignore[type-arg]
    """Touch, back into the gap, sweep into the neck, drop: the observations and the outcomes."""
    env = _env()
    obs, info = env.reset(seed=4, options={"scenario": scenario})
    observations, outcomes = [obs], []
    for direction, distance in (("forward", 0.2), ("back", 0.02), (sweep, 1.6), ("down", 0.1)):
        obs, _, terminated, _, info = env.step(_move(direction, distance))
        observations.append(obs)
        outcomes.append(info["move_outcome"])
        if terminated:
            break
    env.close()
    return np.array(observations), outcomes, info


def test_the_mirrored_world_gives_the_mirrored_observations() -> None:
    # Two doors that are mirror images (the handle to the robot's right; the same door with
    # the handle on the left and the robot as far to the other side), mirrored moves.
    spec = _env().unwrapped.mirror_spec()
    pinned = {"door_yaw_deg": 0.0, "ft_noise_std": 0.0, "handle_height": 1.01}
    right_obs, right_outcomes, info = _episode(
        {**pinned, "handle_side": "right", "lateral_offset": 0.2}, "right"
    )
    left_obs, left_outcomes, left_info = _episode(
        {**pinned, "handle_side": "left", "lateral_offset": -0.2}, "left"
    )
    assert right_outcomes == left_outcomes == ["pulse", "arrived", "pulse", "episode_end"]
    assert info["termination"] == left_info["termination"] == "success"
    assert info["handle_offset"] == pytest.approx(-left_info["handle_offset"])
    # The simulation is mirror symmetric to rounding: every float of the mirrored observation
    # (forces and torques with their signs, tips, contacts, the explored extent) matches.
    np.testing.assert_allclose(mirror_obs(right_obs, spec), left_obs, rtol=0.0, atol=1e-6)
    assert np.abs(right_obs[:, 6]).max() > 0.3  # the tip went 0.3 m and more to the side: x matters


def test_the_policy_is_equivariant_for_any_weights() -> None:
    env = _env()
    spec = env.unwrapped.mirror_spec()
    policy = MirrorSymmetricPolicy(
        env.observation_space, env.action_space, lambda _: 1e-3, net_arch=[32, 32], mirror=spec
    )
    obs = th.as_tensor(
        np.random.default_rng(0).normal(size=(16, env.observation_space.shape[0])), dtype=th.float32
    )
    mirrored = th.as_tensor(mirror_obs(obs.numpy(), spec), dtype=th.float32)

    def probs(x: th.Tensor) -> th.Tensor:
        # SB3's distribution object is reused by each call: read it before the next.
        with th.no_grad():
            return th.cat([d.probs for d in policy.get_distribution(x).distribution], dim=1)

    with th.no_grad():
        values, values_m = policy.predict_values(obs), policy.predict_values(mirrored)
    plain, flipped = probs(obs), probs(mirrored)
    assert th.allclose(flipped, plain[:, spec["logit_perm"]], atol=1e-6)
    assert th.allclose(values, values_m, atol=1e-6)
    right, left = DIRECTION_NAMES.index("right"), DIRECTION_NAMES.index("left")
    assert not th.allclose(plain[:, right], plain[:, left])  # equivariant, not blind to the side
    env.close()


def test_mirrored_statistics_commute_with_the_mirror() -> None:
    spec = _env().unwrapped.mirror_spec()
    size = len(spec["obs_perm"])
    rms = MirroredRunningMeanStd(spec, shape=(size,))
    batch = np.random.default_rng(1).normal(loc=0.3, size=(50, size))
    rms.update(batch)

    def normalise(x: np.ndarray) -> np.ndarray:
        return (x - rms.mean) / np.sqrt(rms.var + 1e-8)

    np.testing.assert_allclose(
        normalise(mirror_obs(batch, spec)), mirror_obs(normalise(batch), spec), atol=1e-9
    )


def test_bad_specs_and_envs_without_a_mirror_are_refused() -> None:
    with pytest.raises(ValueError, match="permute the 3 observation floats"):
        check_spec({"obs_perm": [0, 1], "obs_sign": [1, 1], "logit_perm": [0]}, 3, 1)
    with pytest.raises(ValueError, match="not an involution at float 0"):
        check_spec({"obs_perm": [1, 2, 0], "obs_sign": [1, 1, 1], "logit_perm": [0]}, 3, 1)
    with pytest.raises(ValueError, match=r"\+1 or -1"):
        check_spec({"obs_perm": [0], "obs_sign": [2.0], "logit_perm": [0]}, 1, 1)
    with pytest.raises(ValueError, match="base_observation=False"):
        gym.make(GUARDED_LOCATE_HANDLE_ID).unwrapped.mirror_spec()


@pytest.mark.integration
def test_training_with_the_mirror_policy_saves_a_model_that_loads(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import pickle

    from stable_baselines3 import PPO

    from tests.helpers import tiny_guarded_training

    result = tiny_guarded_training(tmp_path, hyperparams={"policy": "mirror"}, env_kwargs=ENV_KWARGS)
    model = PPO.load(str(result.model_path), device="cpu")
    assert isinstance(model.policy, MirrorSymmetricPolicy)
    with (result.model_path.parent / "vecnormalize.pkl").open("rb") as f:
        stats = pickle.load(f)
    assert isinstance(stats.obs_rms, MirroredRunningMeanStd)
    spec = model.policy.mirror
    mean = stats.obs_rms.mean
    np.testing.assert_allclose(mirror_obs(mean, spec), mean, atol=1e-9)  # symmetric statistics
    with pytest.raises(ValueError, match="base_observation=False"):
        tiny_guarded_training(
            tmp_path, hyperparams={"policy": "mirror"}, env_kwargs={"base_observation": True}
        )
