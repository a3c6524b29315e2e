"""The trainer (train/): hyperparameter files, run folders, the residual wrapper, smoke runs."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import hexdoor_env  # noqa: F401  (registers HexDoor-v0)
from hexdoor_env.phase_envs import LOCATE_DOOR_ID, LOCATE_HANDLE_ID, register_phase_envs
from train.residual import ResidualExpertWrapper
from train.trainer import (
    ALGOS,
    HYPERPARAMS_DIR,
    _algo_kwargs,
    _parse_normalize,
    load_hyperparams,
    next_run_dir,
    parse_assignments,
)

register_phase_envs()
REPO = Path(__file__).resolve().parents[1]
ENV_IDS = ("HexDoor-v0", LOCATE_HANDLE_ID, LOCATE_DOOR_ID)


@pytest.mark.parametrize("algo", ALGOS)
def test_every_hyperparameter_entry_resolves(algo: str) -> None:
    table = yaml.safe_load((HYPERPARAMS_DIR / f"{algo}.yml").read_text())
    assert set(ENV_IDS) <= set(table)
    for env_id in ENV_IDS:
        assert env_id in gym.registry
        # recurrent_ppo has no residual section: --residual needs a feed-forward model.
        for residual in (False, True) if algo != "recurrent_ppo" else (False,):
            entry = load_hyperparams(algo, env_id, residual=residual)
            policy = "MlpLstmPolicy" if algo == "recurrent_ppo" else "MlpPolicy"
            assert entry["n_timesteps"] > 0 and entry["policy"] == policy
            kwargs = _algo_kwargs(entry)
            assert isinstance(kwargs["policy_kwargs"], dict)
            assert _parse_normalize(entry["normalize"]) is not None
            assert ("residual" in entry) == residual
            if residual:
                assert 0.0 < entry["residual"]["scale"] <= 1.0


def test_overrides_schedules_and_errors() -> None:
    overrides = {"n_steps": 64, "learning_rate": "lin_1e-3"}
    entry = load_hyperparams("ppo", LOCATE_HANDLE_ID, overrides, residual=True)
    assert entry["n_steps"] == 64
    assert "log_std_init=-2.0" in entry["policy_kwargs"]  # the residual section's
    schedule = _algo_kwargs(entry)["learning_rate"]
    assert schedule(1.0) == pytest.approx(1e-3) and schedule(0.5) == pytest.approx(5e-4)
    assert parse_assignments(["a=1", "b=lin_3e-4", "c=[1, 2]", "d=true"]) == {
        "a": 1,
        "b": "lin_3e-4",
        "c": [1, 2],
        "d": True,
    }
    # YAML 1.1 reads "5e-5" (no dot) as a string; SB3 would then reject the learning rate.
    assert parse_assignments(["learning_rate=5e-5", "ent_coef=auto"]) == {
        "learning_rate": 5e-5,
        "ent_coef": "auto",
    }
    with pytest.raises(ValueError, match="key=value"):
        parse_assignments(["oops"])
    with pytest.raises(ValueError, match="no entry"):
        load_hyperparams("ppo", "CartPole-v1")
    with pytest.raises(ValueError, match="unknown algorithm"):
        load_hyperparams("dqn", LOCATE_HANDLE_ID)


def test_run_folders_are_numbered(tmp_path: Path) -> None:
    first = next_run_dir(tmp_path, "ppo", LOCATE_HANDLE_ID)
    second = next_run_dir(tmp_path, "ppo", LOCATE_HANDLE_ID)
    assert first.name == f"{LOCATE_HANDLE_ID}_1" and second.name == f"{LOCATE_HANDLE_ID}_2"
    assert first.parent == tmp_path / "ppo"


def test_residual_with_zero_correction_is_the_expert() -> None:
    from policies.expert import ExpertPolicy

    wrapped = ResidualExpertWrapper(gym.make("HexDoor-v0"), scale=0.3)
    plain = gym.make("HexDoor-v0")
    obs_w, info = wrapped.reset(seed=5)
    obs_p, _ = plain.reset(seed=5)
    assert obs_w.shape == (55,) and wrapped.observation_space.shape == (55,)
    expert = ExpertPolicy()
    for _ in range(150):
        action = expert.act(obs_p)
        np.testing.assert_array_equal(obs_w[:49], obs_p)
        np.testing.assert_allclose(obs_w[49:], action, atol=1e-7)  # the expert's proposal is observed
        obs_w, r_w, *_ = wrapped.step(np.zeros(6))
        obs_p, r_p, *_ = plain.step(action)
        assert r_w == r_p
    # A full correction moves the applied action by the scale, clipped to [-1, 1].
    proposal = obs_w[49:].copy()
    _, _, _, _, info = wrapped.step(np.ones(6))
    np.testing.assert_allclose(info["applied_action"], np.clip(proposal + 0.3, -1.0, 1.0), atol=1e-6)


def test_residual_wrapper_passes_sb3_check_env_and_warm_starts_in_locate_handle() -> None:
    from stable_baselines3.common.env_checker import check_env

    env = ResidualExpertWrapper(gym.make(LOCATE_HANDLE_ID))
    check_env(env, warn=True)
    obs, info = env.reset(seed=0)
    assert info["expert_phase"] == "locate_handle" and env.expert.phase == "locate_handle"
    assert obs.shape == (55,)


def _run(script: str, timeout: int = 300) -> str:
    result = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(script)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result.stdout


TINY_PPO = "'--hyperparams', 'n_steps=64', 'batch_size=32', 'n_epochs=1'"
SHORT = "'--eval-freq', '128', '--eval-episodes', '1', '--max-episode-steps', '40', '--no-progress'"


@pytest.mark.integration
def test_ppo_trains_saves_resumes_and_loads_through_the_harness(tmp_path: Path) -> None:
    out = _run(
        f"""
        import sys, yaml
        from pathlib import Path
        from train.cli import main
        logs = Path(r"{tmp_path}")
        rc = main(['--algo', 'ppo', '--env', '{LOCATE_HANDLE_ID}', '--timesteps', '256', '--n-envs', '1',
                   '--seed', '1', '--log-folder', str(logs), '--save-freq', '128', {TINY_PPO}, {SHORT}])
        assert rc == 0, rc
        run = logs / 'ppo' / '{LOCATE_HANDLE_ID}_1'
        for name in ('config.yml', 'command.txt', 'best_model.zip', 'vecnormalize.pkl',
                     'final/model.zip', 'final/vecnormalize.pkl', 'checkpoints/rl_model_256_steps.zip',
                     'checkpoints/rl_model_vecnormalize_256_steps.pkl', 'progress.csv',
                     'eval/evaluations.npz'):
            assert (run / name).is_file(), name
        config = yaml.safe_load((run / 'config.yml').read_text())
        assert config['hyperparams']['n_steps'] == 64 and config['n_envs'] == 1 and config['seed'] == 1
        assert (run / 'command.txt').read_text().startswith('hexdoor train --algo ppo')
        rc = main(['--algo', 'ppo', '--env', '{LOCATE_HANDLE_ID}', '--timesteps', '128', '--n-envs', '1',
                   '--resume', str(run / 'checkpoints' / 'rl_model_256_steps.zip'), '--log-folder', str(logs),
                   '--save-freq', '0', {SHORT}])
        assert rc == 0, rc
        resumed = logs / 'ppo' / '{LOCATE_HANDLE_ID}_2'
        assert yaml.safe_load((resumed / 'config.yml').read_text())['resumed_from'].endswith('256_steps.zip')
        from stable_baselines3 import PPO
        assert PPO.load(resumed / 'final' / 'model.zip').num_timesteps == 384
        import gymnasium as gym, numpy as np
        from eval.harness import load_policy
        from hexdoor_env.phase_envs import register_phase_envs
        register_phase_envs()
        obs, _ = gym.make('{LOCATE_HANDLE_ID}').reset(seed=0)
        for path in (run, run / 'final' / 'model.zip'):
            policy = load_policy(str(path))
            assert policy.vecnormalize is not None
            action = policy.act(obs)
            assert action.shape == (6,) and np.all(np.abs(action) <= 1.0)
        print('ok')
        """
    )
    assert "ok" in out
    assert "env steps/s" in out


@pytest.mark.integration
def test_sac_trains_and_loads_through_the_harness(tmp_path: Path) -> None:
    out = _run(
        f"""
        from pathlib import Path
        from train.cli import main
        logs = Path(r"{tmp_path}")
        rc = main(['--algo', 'sac', '--env', '{LOCATE_DOOR_ID}', '--timesteps', '200',
                   '--log-folder', str(logs),
                   '--hyperparams', 'learning_starts=64', 'batch_size=32', 'buffer_size=1000',
                   'policy_kwargs=dict(net_arch=[32, 32])', '--save-freq', '100', '--save-replay-buffer',
                   {SHORT}])
        assert rc == 0, rc
        run = logs / 'sac' / '{LOCATE_DOOR_ID}_1'
        assert (run / 'checkpoints' / 'rl_model_replay_buffer_200_steps.pkl').is_file()
        import gymnasium as gym, numpy as np
        from eval.harness import load_policy
        policy = load_policy(str(run / 'best_model.zip'))
        assert policy.algorithm == 'SAC'
        from hexdoor_env.phase_envs import register_phase_envs
        register_phase_envs()
        obs, _ = gym.make('{LOCATE_DOOR_ID}').reset(seed=0)
        assert policy.act(obs).shape == (6,)
        print('ok')
        """
    )
    assert "ok" in out


@pytest.mark.integration
def test_residual_ppo_trains_with_two_workers_and_runs_as_a_policy(tmp_path: Path) -> None:
    out = _run(
        f"""
        from pathlib import Path
        from train.cli import main
        logs = Path(r"{tmp_path}")
        rc = main(['--algo', 'ppo', '--env', '{LOCATE_HANDLE_ID}', '--residual', '--timesteps', '128',
                   '--n-envs', '2', '--log-folder', str(logs), '--save-freq', '0', {TINY_PPO}, {SHORT}])
        assert rc == 0, rc
        run = logs / 'ppo' / '{LOCATE_HANDLE_ID}_1'
        import gymnasium as gym, hexdoor_env, numpy as np, yaml
        config = yaml.safe_load((run / 'config.yml').read_text())
        assert config['residual']['scale'] == 0.3
        assert 'log_std_init=-2.0' in config['hyperparams']['policy_kwargs']
        from train.residual import ResidualPolicy
        policy = ResidualPolicy(run / 'best_model.zip')
        obs, _ = gym.make('HexDoor-v0').reset(seed=0)
        action = policy.act(obs)
        assert action.shape == (6,) and policy.phase == 'locate_door' and np.all(np.abs(action) <= 1.0)
        print('ok')
        """
    )
    assert "ok" in out


@pytest.mark.integration
def test_the_same_seed_trains_the_same_weights(tmp_path: Path) -> None:
    """A training run is a function of its seed: the same weights bit for bit, another seed others."""
    import torch
    from stable_baselines3 import PPO

    from tests.helpers import tiny_guarded_training

    seeds = {"a": 3, "b": 3, "c": 4}
    runs = [tiny_guarded_training(tmp_path / name, seed=seed) for name, seed in seeds.items()]
    weights = [PPO.load(run.model_path, device="cpu").policy.state_dict() for run in runs]
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    assert not all(torch.equal(weights[0][k], weights[2][k]) for k in weights[0])
    monitors = [next((run.run_dir / "monitor").glob("train_*.monitor.csv")).read_text() for run in runs]
    strip = [[line.split(",")[:2] for line in text.splitlines()[2:]] for text in monitors]  # reward, length
    assert strip[0] == strip[1]
