"""The hybrid full task (train/hybrid.py): expert everywhere, a residual correction in one phase."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import hexdoor_env  # noqa: F401  (registers the envs)
from hexdoor_env.door_env import OBSERVATION_STRUCTURE
from hexdoor_env.frames import rot_x, rot_y, rot_z
from policies.expert import ExpertPolicy
from policies.expert_warm_start import expert_handover
from train.hybrid import HybridPolicy, observation_in_frame
from train.residual import ResidualExpertWrapper

_POS = slice(6, 9)
_ORI = slice(9, 15)
_VEL = slice(15, 21)


def test_observation_slices_are_where_the_hybrid_reads_them() -> None:
    names = list(OBSERVATION_STRUCTURE)
    assert names[:4] == ["ft_wrench", "body_position", "body_orientation", "body_velocity"]


def test_observation_in_frame_recovers_the_pose_relative_to_the_frame() -> None:
    rng = np.random.default_rng(3)
    frame_rot = rot_z(0.4) @ rot_y(-0.7) @ rot_x(0.2)
    frame_origin = rng.normal(size=3)
    local_rot = rot_y(0.3) @ rot_x(-0.1)
    local_pos = rng.normal(size=3)
    local_v, local_w = rng.normal(size=3), rng.normal(size=3)
    obs = rng.normal(size=sum(OBSERVATION_STRUCTURE.values()))
    body_rot = frame_rot @ local_rot
    obs[_POS] = frame_rot @ local_pos + frame_origin
    obs[_ORI] = np.concatenate([body_rot[:, 0], body_rot[:, 1]])
    obs[_VEL] = np.concatenate([frame_rot @ local_v, frame_rot @ local_w])
    out = observation_in_frame(obs, frame_rot, frame_origin)
    np.testing.assert_allclose(out[_POS], local_pos, atol=1e-12)
    np.testing.assert_allclose(out[_ORI], np.concatenate([local_rot[:, 0], local_rot[:, 1]]), atol=1e-12)
    np.testing.assert_allclose(out[_VEL], np.concatenate([local_v, local_w]), atol=1e-12)
    untouched = np.ones(len(obs), dtype=bool)
    untouched[6:21] = False
    assert np.array_equal(out[untouched], obs[untouched])  # wrench, lengths, offsets, gait phase
    assert not np.shares_memory(out, obs)


def _save_untrained_residual(tmp_path: Path, residual: bool = True) -> Path:
    from stable_baselines3 import PPO

    env = ResidualExpertWrapper(gym.make("HexDoorLocateHandle-v0"))
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=0, device="cpu")
    path = tmp_path / "best_model.zip"
    model.save(path)
    env.close()
    section = {"enabled": True, "scale": 0.3, "observe_expert_action": True} if residual else None
    (tmp_path / "config.yml").write_text(yaml.safe_dump({"algo": "ppo", "residual": section}))
    return path


def test_a_from_scratch_run_is_refused(tmp_path: Path) -> None:
    path = _save_untrained_residual(tmp_path, residual=False)
    with pytest.raises(ValueError, match="not a residual run"):
        HybridPolicy(path)


def test_pure_expert_outside_the_phase_and_corrected_inside(tmp_path: Path) -> None:
    hybrid = HybridPolicy(_save_untrained_residual(tmp_path))
    # HexDoor-v0 from the task start: the expert is in locate_door, the model is never asked.
    env = gym.make("HexDoor-v0")
    obs, _ = env.reset(seed=5)
    hybrid.reset()
    reference = ExpertPolicy()
    for _ in range(30):
        action = hybrid.act(obs)
        assert np.array_equal(action, reference.act(obs).astype(np.float64))
        obs, *_ = env.step(action)
    assert hybrid.learned_steps == 0 and hybrid.phase == "locate_door"
    env.close()
    # In the learned phase the untrained model's correction changes the action.
    env = gym.make("HexDoorLocateHandle-v0")
    obs, _ = env.reset(seed=5)
    handover = expert_handover(env)
    hybrid.warm_start("locate_handle", obs, handover)
    reference.warm_start("locate_handle", obs, handover)
    differ = 0
    for _ in range(10):
        action = hybrid.act(obs)
        expert_action = reference.act(obs).astype(np.float64)
        differ += int(not np.allclose(action, expert_action))
        obs, *_ = env.step(action)
    assert hybrid.learned_steps == 10 and differ == 10
    env.close()


def test_the_shipped_residual_model_drives_the_handle_phase() -> None:
    """models/locate_handle_residual_ppo (docs/learning.md) loads and acts through the hybrid policy."""
    path = Path(__file__).resolve().parents[1] / "models" / "locate_handle_residual_ppo" / "best_model.zip"
    hybrid = HybridPolicy(path)
    assert hybrid.vecnormalize is not None and hybrid.scale == pytest.approx(0.3)
    env = gym.make("HexDoorLocateHandle-v0")
    obs, _ = env.reset(seed=0)
    hybrid.warm_start("locate_handle", obs, expert_handover(env))
    for _ in range(3):
        action = hybrid.act(obs)
        assert action.shape == (6,) and np.all(np.abs(action) <= 1.0)
        obs, *_ = env.step(action)
    assert hybrid.learned_steps == 3
    env.close()
