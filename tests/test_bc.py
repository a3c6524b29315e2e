"""Behaviour cloning (train/bc.py) and fine-tuning from a saved model (``--init``, train/finetune.py)."""

from __future__ import annotations

import csv
import pickle

import numpy as np
import pytest
import yaml

pytest.importorskip("minari")

from tests.demo_data import DATASET_ID, ENV_ID, record_tiny


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    path = tmp_path_factory.mktemp("datasets")
    record_tiny(path)  # 2 expert episodes of 60 steps
    return path


def _bc(root, log_folder, **kwargs):
    from train.bc import BCConfig, train_bc

    settings = {"epochs": 6, "batch_size": 32, "lr": 1e-3, "verbose": 0, **kwargs}
    return train_bc(
        BCConfig(env_id=ENV_ID, dataset_id=DATASET_ID, datasets_path=root, log_folder=log_folder, **settings)
    )


@pytest.fixture(scope="module")
def bc_run(root, tmp_path_factory):
    return _bc(root, tmp_path_factory.mktemp("logs"))


def test_bc_lowers_the_loss_and_saves_a_ppo_model(bc_run, root):
    import minari
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    result = bc_run
    assert result.losses[-1] < result.losses[0]
    assert result.action_mse[-1] < result.action_mse[0]
    assert result.samples == 120
    run = result.run_dir
    assert run.parent.name == "bc" and run.name == f"{ENV_ID}_1"
    for name in ("best_model.zip", "vecnormalize.pkl", "config.yml", "command.txt", "bc_loss.csv"):
        assert (run / name).is_file(), name
    config = yaml.safe_load((run / "config.yml").read_text())
    assert (
        config["env_id"] == ENV_ID and config["dataset"]["id"] == DATASET_ID and config["bc_target"] == "ppo"
    )
    rows = list(csv.DictReader((run / "bc_loss.csv").open()))
    assert [int(r["epoch"]) for r in rows] == list(range(1, 7))
    model = PPO.load(str(result.model_path), device="cpu")
    with (run / "vecnormalize.pkl").open("rb") as f:
        stats: VecNormalize = pickle.load(f)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(root))
        dataset = minari.load_dataset(DATASET_ID)
    obs = np.concatenate([ep.observations[:-1] for ep in dataset.iterate_episodes()])
    np.testing.assert_allclose(stats.obs_rms.mean, obs.mean(axis=0), rtol=1e-6, atol=1e-9)
    action, _ = model.predict(stats.normalize_obs(obs[:1]), deterministic=True)
    assert action.shape == (1, 6)


def test_bc_into_sac_through_the_cli(root, tmp_path, capsys):
    from stable_baselines3 import SAC

    from train.cli import main

    argv = [
        "--algo", "bc", "--env", ENV_ID, "--dataset", DATASET_ID, "--datasets-path", str(root),
        "--bc-target", "sac", "--epochs", "6", "--batch-size", "32", "--log-folder", str(tmp_path),
    ]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "epoch    6/6" in out
    losses = [
        float(r["loss"]) for r in csv.DictReader((tmp_path / "bc" / f"{ENV_ID}_1" / "bc_loss.csv").open())
    ]
    assert losses[-1] < losses[0]
    model = SAC.load(str(tmp_path / "bc" / f"{ENV_ID}_1" / "best_model.zip"), device="cpu")
    assert model.buffer_size == 300000  # the yml's, not the cloning's 1
    action, _ = model.predict(np.zeros((1, 49)), deterministic=True)
    assert action.shape == (1, 6)


def test_a_dataset_of_another_env_is_refused(root, tmp_path):
    from train.bc import BCConfig, train_bc

    with pytest.raises(
        ValueError, match=rf"{DATASET_ID} was recorded on {ENV_ID} \(obs \(49,\).*not HexDoorLocateDoor-v0"
    ):
        train_bc(
            BCConfig(
                env_id="HexDoorLocateDoor-v0", dataset_id=DATASET_ID, datasets_path=root, log_folder=tmp_path
            )
        )
    with pytest.raises(FileNotFoundError, match="hexdoor/locate-door/expert-v0"):
        train_bc(
            BCConfig(
                env_id=ENV_ID,
                dataset_id="hexdoor/locate-door/expert-v0",
                datasets_path=root,
                log_folder=tmp_path,
            )
        )
    assert not (tmp_path / "bc").exists()  # refused before any run folder


def _train_config(tmp_path, init, **kwargs):
    from train.trainer import TrainConfig

    settings = {
        "timesteps": 256,
        "n_envs": 1,
        "max_episode_steps": 100,
        "eval_freq": 0,
        "eval_episodes": 1,
        "save_freq": 0,
        "hyperparams": {"n_steps": 128, "batch_size": 64, "n_epochs": 2},
        "log_folder": tmp_path,
        "progress": False,
        "init": init,
        **kwargs,
    }
    return TrainConfig(algo="ppo", env_id=ENV_ID, **settings)


def test_init_with_other_spaces_is_refused(tmp_path):
    import gymnasium as gym
    from stable_baselines3 import PPO

    from train.trainer import train

    other = PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=64, batch_size=32, device="cpu")
    other.save(tmp_path / "pendulum.zip")
    with pytest.raises(
        ValueError, match=r"observes Box\(3,\) and acts Box\(1,\).*observes Box\(49,\) and acts Box\(6,\)"
    ):
        train(_train_config(tmp_path, tmp_path / "pendulum.zip"))
    with pytest.raises(ValueError, match="exclude each other"):
        train(_train_config(tmp_path, tmp_path / "pendulum.zip", resume=tmp_path / "pendulum.zip"))


def test_init_from_bc_runs_ppo_with_the_critic_warmup(bc_run, tmp_path):
    import torch
    from stable_baselines3 import PPO

    from train.finetune import actor_parameters
    from train.trainer import train

    # the warm-up spans both rollouts of 128 steps: the actor ends as BC left it, the critic moved
    result = train(_train_config(tmp_path, bc_run.run_dir, critic_warmup=256))
    assert result.total_timesteps == 256
    run = result.run_dir
    for name in ("config.yml", "command.txt", "best_model.zip", "final/model.zip", "final/vecnormalize.pkl"):
        assert (run / name).is_file(), name
    config = yaml.safe_load((run / "config.yml").read_text())
    assert config["init"] == {"model": str(bc_run.model_path), "critic_warmup": 256, "std": None}
    bc = PPO.load(str(bc_run.model_path), device="cpu")
    tuned = PPO.load(str(run / "final" / "model.zip"), device="cpu")
    bc_actor = dict(actor_parameters(bc))
    tuned_params = dict(tuned.policy.named_parameters())
    assert set(bc_actor) and all(torch.equal(p, tuned_params[name]) for name, p in bc_actor.items())
    bc_params = dict(bc.policy.named_parameters())
    critic = [name for name in tuned_params if name not in bc_actor]
    assert critic and any(not torch.equal(bc_params[n], tuned_params[n]) for n in critic)


def test_init_std_widens_the_clone_s_action_std(bc_run, tmp_path):
    import math

    import torch
    from stable_baselines3 import PPO

    from train.trainer import train

    # The actor frozen over both rollouts: the std ends where --init-std put it, the mean as BC left it.
    result = train(_train_config(tmp_path, bc_run.run_dir, critic_warmup=256, init_std=0.05))
    bc = PPO.load(str(bc_run.model_path), device="cpu")
    tuned = PPO.load(str(result.run_dir / "final" / "model.zip"), device="cpu")
    assert torch.allclose(tuned.policy.log_std, torch.full((6,), math.log(0.05)), rtol=0, atol=1e-7)
    assert not torch.allclose(bc.policy.log_std, tuned.policy.log_std)
    bc_mean = dict(bc.policy.action_net.named_parameters())
    assert all(torch.equal(p, bc_mean[n]) for n, p in tuned.policy.action_net.named_parameters())
    config = yaml.safe_load((result.run_dir / "config.yml").read_text())
    assert config["init"]["std"] == 0.05
    with pytest.raises(ValueError, match=r"--init-std 0\.0 must be in \(0, 1\]"):
        train(_train_config(tmp_path, bc_run.run_dir, init_std=0.0))
    with pytest.raises(ValueError, match="--init-std needs --init"):
        train(_train_config(tmp_path, None, init_std=0.05))


def test_bc_of_a_decision_level_search_clones_its_discrete_moves(tmp_path):
    """A guarded-env dataset (MultiDiscrete moves, recorded with base_observation=False) clones into PPO."""
    from stable_baselines3 import PPO

    from train.bc import BCConfig, train_bc
    from train.demos import record_demos

    env_id, dataset_id = "HexDoorLocateHandleGuarded-v0", "hexdoor/test-guarded/scripted-v0"
    record_demos(
        env_id, "paper", 1, 7001, 1, tmp_path / "ds", policy="policies.guarded_search:handle_search_compact",
        dataset_id=dataset_id, env_kwargs={"base_observation": False, "contact_history": 2}, progress=False,
    )  # fmt: skip
    result = train_bc(
        BCConfig(
            env_id=env_id, dataset_id=dataset_id, datasets_path=tmp_path / "ds", log_folder=tmp_path / "logs",
            epochs=30, batch_size=4, lr=3e-3, verbose=0,
        )
    )  # fmt: skip
    assert result.losses[-1] < result.losses[0]
    assert 0.0 <= result.action_mse[-1] <= result.action_mse[0] <= 1.0  # share of moves cloned wrong
    config = yaml.safe_load((result.run_dir / "config.yml").read_text())
    assert config["env_kwargs"] == {"base_observation": False, "contact_history": 2}
    model = PPO.load(str(result.model_path), device="cpu")
    assert model.observation_space.shape == (6 + 3 + 8 + 16 + 6 + 2,)
    action, _ = model.predict(np.zeros((1, 41)), deterministic=True)
    assert action.shape == (1, 2)


def test_dagger_labels_the_clone_s_roll_outs_with_the_shadow_expert_and_refits(bc_run, tmp_path):
    from stable_baselines3 import PPO

    from tests.demo_data import SUITE, direct_rollout
    from train.dagger import DaggerConfig, label_episode, run_dagger

    # With the expert driving every step (beta 1) the episode is the expert's own, so the
    # shadow's labels are its actions there, bit for bit.
    job = {
        "model": str(bc_run.model_path),
        "env_id": ENV_ID,
        "env_kwargs": {},
        "suite": SUITE,
        "seed": 5000,
        "beta": 1.0,
        "max_steps": 30,
    }
    labelled = label_episode(job)
    direct = direct_rollout(5000, horizon=30)
    assert labelled["steps"] == 30
    np.testing.assert_array_equal(labelled["labels"], direct["actions"].astype(np.float32))
    np.testing.assert_array_equal(labelled["obs"], direct["observations"][:-1])
    result = run_dagger(
        DaggerConfig(
            env_id=ENV_ID,
            init=bc_run.run_dir,
            iterations=1,
            episodes=2,
            seed=5000,
            epochs=2,
            batch_size=32,
            workers=1,
            max_steps=30,
            log_folder=tmp_path,
            verbose=0,
        )
    )
    run = result.run_dir
    rows = list(csv.DictReader((run / "dagger.csv").open()))
    assert len(rows) == 1 and int(rows[0]["labelled_steps"]) == 60 and int(rows[0]["data_steps"]) == 120 + 60
    assert result.samples == 180 and len(list(csv.DictReader((run / "bc_loss.csv").open()))) == 2
    for name in ("best_model.zip", "iter_1/best_model.zip", "vecnormalize.pkl", "config.yml", "command.txt"):
        assert (run / name).is_file(), name
    recorded = yaml.safe_load((run / "config.yml").read_text())
    assert recorded["env_id"] == ENV_ID and recorded["dagger"]["labeller"] == "expert"
    PPO.load(str(run / "best_model.zip"), device="cpu")
    with pytest.raises(ValueError, match="trained on 'HexDoorLocateHandle-v0', not 'HexDoorLocateDoor-v0'"):
        run_dagger(DaggerConfig(env_id="HexDoorLocateDoor-v0", init=bc_run.run_dir, log_folder=tmp_path))
    with pytest.raises(FileNotFoundError, match=r"best_model\.zip and vecnormalize\.pkl"):
        run_dagger(DaggerConfig(env_id=ENV_ID, init=tmp_path / "nothing", log_folder=tmp_path))
    with pytest.raises(ValueError, match=r"beta=1\.5 must be in \[0, 1\]"):
        run_dagger(DaggerConfig(env_id=ENV_ID, init=bc_run.run_dir, beta=1.5, log_folder=tmp_path))
