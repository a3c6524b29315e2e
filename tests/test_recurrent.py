"""Recurrent and frame-stacked policies: training (train/), the harness's adapter and env choice (eval/).

Every run here is tiny (32-step rollouts, 40-step episodes, 16-unit networks): the tests check
the plumbing (state, stacking, shapes, run folders), not learning.
"""

from __future__ import annotations

import itertools
import json
import shutil
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import yaml
from gymnasium import spaces

import hexdoor_env  # noqa: F401  (registers the HexDoor envs)
from eval import cli
from eval.harness import SB3PolicyAdapter, resolve_env, run_episode
from hexdoor_env.phase_envs import LOCATE_HANDLE_ID
from train.trainer import TrainConfig, train

TINY = ["--n-envs", "1", "--seed", "1", "--eval-freq", "0", "--eval-episodes", "1"]
TINY += ["--max-episode-steps", "40", "--no-progress", "--save-freq", "64"]
LSTM = "policy_kwargs=dict(lstm_hidden_size=16, net_arch=dict(pi=[16], vf=[16]))"
MLP = "policy_kwargs=dict(net_arch=[16])"


def _train(logs: Path, *args: str) -> None:
    from train.cli import main

    assert main([*args, "--log-folder", str(logs), *TINY]) == 0


@pytest.fixture(scope="module")
def recurrent_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 96-step RecurrentPPO run on HexDoorLocateHandle-v0 (three 32-step rollouts)."""
    pytest.importorskip("sb3_contrib")
    logs = tmp_path_factory.mktemp("logs")
    algo = ["--algo", "recurrent_ppo", "--env", LOCATE_HANDLE_ID, "--timesteps", "96"]
    _train(logs, *algo, "--hyperparams", "n_steps=32", "batch_size=32", "n_epochs=1", LSTM)
    return logs / "recurrent_ppo" / f"{LOCATE_HANDLE_ID}_1"


@pytest.fixture(scope="module")
def stacked_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 64-step PPO run with --frame-stack 3 (and the yml's VecNormalize)."""
    logs = tmp_path_factory.mktemp("logs")
    algo = ["--algo", "ppo", "--env", LOCATE_HANDLE_ID, "--timesteps", "64", "--frame-stack", "3"]
    _train(logs, *algo, "--hyperparams", "n_steps=32", "batch_size=32", "n_epochs=1", MLP)
    return logs / "ppo" / f"{LOCATE_HANDLE_ID}_1"


# ---------------------------------------------------------------------------
# RecurrentPPO
# ---------------------------------------------------------------------------
def test_recurrent_ppo_run_resumes_and_runs_an_episode_through_the_harness(recurrent_run: Path) -> None:
    from sb3_contrib import RecurrentPPO

    run = recurrent_run
    checkpoint = ("checkpoints/rl_model_64_steps.zip", "checkpoints/rl_model_vecnormalize_64_steps.pkl")
    for name in ("config.yml", "best_model.zip", "vecnormalize.pkl", "final/model.zip", *checkpoint):
        assert (run / name).is_file(), name
    config = yaml.safe_load((run / "config.yml").read_text())
    assert config["algo"] == "recurrent_ppo" and config["policy"] == "MlpLstmPolicy"
    assert config["frame_stack"] == 1 and "lstm_hidden_size=16" in config["hyperparams"]["policy_kwargs"]
    # --resume continues the run folder's newest checkpoint (64 steps) with its LSTM policy.
    resume = ["--algo", "recurrent_ppo", "--env", LOCATE_HANDLE_ID, "--timesteps", "32", "--resume", str(run)]
    _train(run.parents[1], *resume)
    resumed = run.with_name(f"{LOCATE_HANDLE_ID}_2")
    assert yaml.safe_load((resumed / "config.yml").read_text())["resumed_from"].endswith("64_steps.zip")
    assert RecurrentPPO.load(resumed / "final" / "model.zip").num_timesteps == 96

    policy = SB3PolicyAdapter(run / "best_model.zip")
    assert policy.algorithm == "RecurrentPPO" and policy.recurrent and policy.vecnormalize is not None
    states: list[np.ndarray] = []
    act = policy.act

    def recording_act(obs: np.ndarray) -> np.ndarray:
        action = act(obs)
        states.append(np.copy(policy.state[0]))  # the LSTM's hidden state after this step
        return action

    policy.act = recording_act  # type: ignore[method-assign]
    rec = run_episode(
        str(run), "paper", 0, max_steps=6, env_id=LOCATE_HANDLE_ID, policy_factory=lambda: policy
    )
    assert rec["error"] is None and rec["outcome"] == "timeout" and rec["steps"] == 6
    assert rec["final_phase"] == "learned"
    assert len(states) == 6 and states[0].shape == (1, 1, 16)
    assert all(not np.array_equal(a, b) for a, b in itertools.pairwise(states))


def test_the_adapter_keeps_the_lstm_state_within_an_episode_and_reset_clears_it(recurrent_run: Path) -> None:
    policy = SB3PolicyAdapter(recurrent_run / "best_model.zip")
    env = gym.make(LOCATE_HANDLE_ID, max_episode_steps=40)
    obs0, _ = env.reset(seed=3)
    a0 = policy.act(obs0)
    s0 = [np.copy(x) for x in policy.state]
    obs1, *_ = env.step(a0)
    a1 = policy.act(obs1)
    s1 = [np.copy(x) for x in policy.state]
    assert a0.shape == (6,) and a0.dtype == np.float32  # the env's action space
    assert not np.array_equal(s0[0], s1[0]) and not np.array_equal(s0[1], s1[1])
    # What SB3's evaluate_policy does: state None and episode_start True first, then carried.
    vn, model = policy.vecnormalize, policy.model
    e0, st = model.predict(vn.normalize_obs(obs0[None]), None, np.array([True]), deterministic=True)
    e1, st = model.predict(vn.normalize_obs(obs1[None]), st, np.array([False]), deterministic=True)
    np.testing.assert_array_equal(a0, e0[0])
    np.testing.assert_array_equal(a1, e1[0])
    np.testing.assert_array_equal(s1[0], st[0])
    # reset(): the same first step again; without the carried state the second one differs.
    policy.reset()
    assert policy.state is None
    np.testing.assert_array_equal(policy.act(obs0), a0)
    np.testing.assert_array_equal(policy.state[0], s0[0])
    policy.reset()
    policy.act(obs1)
    assert not np.array_equal(policy.state[0], s1[0])


# ---------------------------------------------------------------------------
# Frame stacking
# ---------------------------------------------------------------------------
def test_frame_stack_is_recorded_and_the_adapter_stacks_as_vec_frame_stack(stacked_run: Path) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecNormalize

    run = stacked_run
    assert yaml.safe_load((run / "config.yml").read_text())["frame_stack"] == 3
    policy = SB3PolicyAdapter(run / "best_model.zip")
    assert policy.frame_stack == 3 and policy.model.observation_space.shape == (147,)
    assert policy.vecnormalize.obs_rms.mean.shape == (49,)  # VecNormalize sits inside the stack
    # Training's wrappers, in training's order, with the run's statistics frozen.
    inner = VecNormalize.load(
        str(run / "vecnormalize.pkl"), DummyVecEnv([lambda: gym.make(LOCATE_HANDLE_ID)])
    )
    inner.training, inner.norm_reward = False, False
    venv = VecFrameStack(inner, 3)
    venv.seed(7)
    stacked = venv.reset()
    env = gym.make(LOCATE_HANDLE_ID)
    obs, _ = env.reset(seed=7)
    policy.reset()
    for step in range(5):
        action = policy.act(obs)
        seen = policy.last_model_obs
        assert seen is not None and seen.dtype == stacked.dtype and seen.shape == stacked.shape == (1, 147)
        assert seen.tobytes() == stacked.tobytes(), step  # bit-identical
        if step < 2:  # zeros before the episode's first frame
            assert not np.any(seen[0, : 49 * (2 - step)])
        vec_action, _ = policy.model.predict(stacked, deterministic=True)
        np.testing.assert_array_equal(action, vec_action[0])
        obs, *_ = env.step(action)
        stacked, *_ = venv.step(action[None])
    with pytest.raises(ValueError, match="act"):
        policy.predict(obs[None])
    policy.reset()
    policy.act(obs)
    assert np.count_nonzero(policy.last_model_obs[0, :98]) == 0  # a new episode starts a new stack


def test_a_resumed_run_keeps_its_frame_stack(stacked_run: Path) -> None:
    from stable_baselines3 import PPO

    resume = ["--algo", "ppo", "--env", LOCATE_HANDLE_ID, "--timesteps", "32", "--resume", str(stacked_run)]
    _train(stacked_run.parents[1], *resume)
    resumed = stacked_run.with_name(f"{LOCATE_HANDLE_ID}_2")
    assert yaml.safe_load((resumed / "config.yml").read_text())["frame_stack"] == 3
    assert PPO.load(resumed / "final" / "model.zip").observation_space.shape == (147,)


def test_residual_runs_refuse_recurrent_and_stacked_models(tmp_path: Path) -> None:
    for algo, k in (("recurrent_ppo", None), ("ppo", 2)):
        config = TrainConfig(algo, LOCATE_HANDLE_ID, residual=True, frame_stack=k, log_folder=tmp_path)
        with pytest.raises(ValueError, match="feed-forward"):
            train(config)
    assert not any(tmp_path.iterdir())  # refused before any run folder


# ---------------------------------------------------------------------------
# Other action spaces
# ---------------------------------------------------------------------------
class ToyEnv(gym.Env[np.ndarray, Any]):
    """Three observed floats, any action space, 8 steps an episode."""

    def __init__(self, action_space: spaces.Space[Any]) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.action_space = action_space
        self.t = 0

    def _obs(self) -> np.ndarray:
        return np.full(3, 0.1 * self.t, dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        assert self.action_space.contains(action), action
        self.t += 1
        return self._obs(), float(np.sum(action)), self.t >= 8, False, {}


@pytest.mark.parametrize(
    ("space", "shape"),
    [
        (spaces.MultiDiscrete([3, 4]), (2,)),
        (spaces.Discrete(5), ()),
        (spaces.Box(-2.0, 3.0, (2, 2), np.float32), (2, 2)),
    ],
)
def test_the_adapter_returns_actions_of_the_models_space(
    tmp_path: Path, space: spaces.Space[Any], shape: tuple[int, ...]
) -> None:
    from stable_baselines3 import PPO

    env = ToyEnv(space)
    PPO(
        "MlpPolicy", env, n_steps=16, batch_size=16, n_epochs=1, policy_kwargs={"net_arch": [8]}, seed=0
    ).learn(16).save(tmp_path / "model.zip")
    policy = SB3PolicyAdapter(tmp_path / "model.zip")
    assert policy.algorithm == "PPO" and not policy.recurrent and policy.frame_stack == 1
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        action = policy.act(obs)
        assert action.shape == shape and space.contains(action), action
        assert action.dtype == (np.float32 if isinstance(space, spaces.Box) else np.int64)
        obs, *_ = env.step(action)
    if isinstance(space, spaces.Box):  # clipped to the space's own bounds, not to [-1, 1]
        clipped = policy._env_action(np.array([[9.0, -9.0, 2.5, -1.5]]))
        np.testing.assert_array_equal(clipped, [[3.0, -2.0], [2.5, -1.5]])


# ---------------------------------------------------------------------------
# The env recorded in config.yml
# ---------------------------------------------------------------------------
def test_eval_takes_the_env_of_the_run_and_refuses_another(
    stacked_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ev"
    argv = ["eval", "--policy", str(stacked_run), "--episodes", "1", "--workers", "1", "--no-progress"]
    assert cli.main([*argv, "--max-steps", "3", "--no-figures", "--out", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["env_id"] == LOCATE_HANDLE_ID and results["records"][0]["error"] is None
    capsys.readouterr()
    assert cli.main([*argv, "--env", "HexDoor-v0", "--out", str(tmp_path / "no")]) == 2
    err = capsys.readouterr().err
    assert "'HexDoor-v0'" in err and f"'{LOCATE_HANDLE_ID}'" in err and "config.yml" in err
    assert not (tmp_path / "no").exists()
    with pytest.raises(SystemExit) as exit_info:
        cli.main([*argv, "--env", "HexDoorNoSuch-v0", "--out", str(tmp_path / "no")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "HexDoorNoSuch-v0" in err and "HexDoor-v0" in err and "HexDoorLocateDoor-v0" in err


def test_resolve_env_uses_the_recorded_env_kwargs(stacked_run: Path, tmp_path: Path) -> None:
    shutil.copy(stacked_run / "best_model.zip", tmp_path / "best_model.zip")
    saved = {"a": 1, "b": 2, "max_episode_steps": 9, "horizon_steps": 4500}  # the last two: training cuts
    config = {"env_id": "HexDoorLocateDoor-v0", "env_kwargs": saved}
    (tmp_path / "config.yml").write_text(yaml.safe_dump(config))
    spec = str(tmp_path)
    assert resolve_env(spec) == ("HexDoorLocateDoor-v0", {"a": 1, "b": 2})  # the harness sets the horizon
    assert resolve_env(spec, "HexDoorLocateDoor-v0", {"b": 3}) == ("HexDoorLocateDoor-v0", {"a": 1, "b": 3})
    with pytest.raises(ValueError, match="differs"):
        resolve_env(spec, "HexDoor-v0")
    assert resolve_env("scripted") == ("HexDoor-v0", {})
    assert resolve_env("scripted", LOCATE_HANDLE_ID) == (LOCATE_HANDLE_ID, {})
    with pytest.raises(ValueError, match="registered HexDoor envs"):
        resolve_env("scripted", "CartPole-v1")
