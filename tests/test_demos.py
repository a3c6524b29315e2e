"""``hexdoor demos``: expert episodes recorded as Minari datasets (train/demos.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("minari")

from tests.demo_data import DATASET_ID, ENV_ID, SEEDS, direct_rollout, record_tiny

FIELDS = ("observations", "actions", "rewards", "terminations", "truncations")


@pytest.fixture(scope="module")
def rollouts() -> dict[int, dict[str, np.ndarray]]:
    return {seed: direct_rollout(seed) for seed in SEEDS}


def _check_prefix(episode, rollout, steps: int) -> None:
    assert len(episode) == steps
    np.testing.assert_array_equal(episode.observations, rollout["observations"][: steps + 1])
    np.testing.assert_array_equal(episode.actions, rollout["actions"][:steps])
    np.testing.assert_array_equal(episode.rewards, rollout["rewards"][:steps])
    np.testing.assert_array_equal(episode.terminations, rollout["terminations"][:steps])


def test_dataset_is_the_direct_rollout_bit_for_bit(tmp_path, monkeypatch, rollouts):
    import minari

    from train.demo_infos import PHASE_CODES, info_keys

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    report = record_tiny(None)
    assert report["recorded"] == 2 and report["crashed"] == []
    dataset = minari.load_dataset(DATASET_ID)
    episodes = list(dataset.iterate_episodes())
    assert len(episodes) == 2 and dataset.total_steps == sum(len(e) for e in episodes)
    for episode, seed in zip(episodes, SEEDS, strict=True):
        direct = rollouts[seed]
        for name in FIELDS:
            assert np.array_equal(getattr(episode, name), direct[name]), (seed, name)
        assert episode.observations.dtype == direct["observations"].dtype
        assert episode.actions.dtype == direct["actions"].dtype
        # the boundary: one more observation than actions; the horizon truncates the last step only
        assert episode.observations.shape[0] == len(episode) + 1
        assert episode.truncations[-1] and not episode.truncations[:-1].any()
        infos = episode.infos
        assert set(infos) == set(dataset.storage.metadata["hexdoor"]["info_keys"])
        assert tuple(dataset.storage.metadata["hexdoor"]["info_keys"]) == info_keys(
            ["reward_contact", "reward_force", "reward_goal", "reward_success"]
        )
        assert all(len(v) == len(episode) + 1 for v in infos.values())
        assert (infos["expert_phase"] == PHASE_CODES["locate_handle"]).all()  # warm-started
        assert (infos["termination"] == 0).all()
        rewards = sum(infos[k][1:] for k in infos if k.startswith("reward_"))
        np.testing.assert_allclose(rewards, episode.rewards, rtol=0, atol=1e-12)
    seeds = [m["seed"] for m in dataset.storage.get_episode_metadata(range(2))]
    assert seeds == list(SEEDS)
    meta = dataset.storage.metadata
    returns = [float(direct["rewards"].sum()) for direct in rollouts.values()]
    assert meta["ref_min_score"] == pytest.approx(min(returns))
    assert meta["ref_max_score"] == pytest.approx(max(returns))
    for key in ("algorithm_name", "author", "description", "requirements"):
        assert meta[key]
    assert any(r.startswith("mujoco==") for r in meta["requirements"])
    assert dataset.spec.env_spec.id == ENV_ID and dataset.spec.env_spec.max_episode_steps == 60
    assert "termination" in meta["description"] and "estimate_off" in meta["description"]
    report_file = json.loads((tmp_path / DATASET_ID / "report.json").read_text())
    assert [r["seed"] for r in report_file["records"]] == list(SEEDS)
    assert not any(p.name.startswith(".hexdoor-demos") for p in tmp_path.iterdir())  # temp cleaned
    with pytest.raises(FileExistsError, match="already exists"):
        record_tiny(None)


@pytest.mark.integration
def test_workers_keep_seed_order_through_the_cli(tmp_path, rollouts):
    import minari

    from eval.cli import main

    steps = 15
    rc = main(
        [
            "demos", "--env", ENV_ID, "--episodes", "2", "--seed", str(SEEDS[0]), "--workers", "2",
            "--max-steps", str(steps), "--out", str(tmp_path), "--no-progress",
        ]
    )  # fmt: skip
    assert rc == 0
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(tmp_path))
        dataset = minari.load_dataset(DATASET_ID)
        episodes = list(dataset.iterate_episodes())
        seeds = [m["seed"] for m in dataset.storage.get_episode_metadata(range(2))]
    assert seeds == list(SEEDS)
    for episode, seed in zip(episodes, SEEDS, strict=True):
        _check_prefix(episode, rollouts[seed], steps)  # the horizon only truncates


class _CrashingExpert:
    """The expert, raising at its 5th action."""

    def __init__(self) -> None:
        from policies.expert import ExpertPolicy

        self._inner = ExpertPolicy()
        self.calls = 0

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def act(self, obs):
        self.calls += 1
        if self.calls == 5:
            raise RuntimeError("policy blew up")
        return self._inner.act(obs)


def test_a_crashed_episode_is_reported_and_not_written(tmp_path, rollouts):
    import minari

    from policies.expert import ExpertPolicy

    made = []

    def factory():
        made.append(ExpertPolicy() if not made else _CrashingExpert())
        return made[-1]

    report = record_tiny(tmp_path, horizon=20, policy_factory=factory)
    assert report["recorded"] == 1 and report["crashed"] == [SEEDS[1]]
    on_disk = json.loads((tmp_path / DATASET_ID / "report.json").read_text())
    crashed = [r for r in on_disk["records"] if r["status"] == "crash"]
    assert [r["seed"] for r in crashed] == [SEEDS[1]] and "policy blew up" in crashed[0]["error"]
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(tmp_path))
        dataset = minari.load_dataset(DATASET_ID)
        assert dataset.total_episodes == 1 and dataset.total_steps == 20
        _check_prefix(next(dataset.iterate_episodes()), rollouts[SEEDS[0]], 20)
        assert dataset.storage.metadata["hexdoor"]["crashed_seeds"] == [SEEDS[1]]


def test_a_missing_dataset_is_named(tmp_path):
    from train.demos import load_demo_dataset

    with pytest.raises(FileNotFoundError, match=r"hexdoor/locate-door/nothing-v0.*" + str(tmp_path)):
        load_demo_dataset("hexdoor/locate-door/nothing-v0", tmp_path)


def test_code_tables_cover_the_env_and_the_expert():
    from hexdoor_env.door_env import TERMINATIONS
    from policies.expert import PHASES
    from train.demos import PHASE_CODES, TERMINATION_CODES, default_dataset_id

    assert set(TERMINATIONS) | {"estimate_off"} <= set(TERMINATION_CODES)
    assert set(PHASES) <= set(PHASE_CODES)
    assert len(set(TERMINATION_CODES.values())) == len(TERMINATION_CODES)
    assert len(set(PHASE_CODES.values())) == len(PHASE_CODES)
    assert default_dataset_id("HexDoor-v0") == "hexdoor/full/expert-v0"
    assert default_dataset_id("HexDoorLocateDoor-v0") == "hexdoor/locate-door/expert-v0"
    with pytest.raises(ValueError, match="dataset id"):
        default_dataset_id("CartPole-v1")


def test_demos_refuses_bad_arguments(tmp_path):
    from train.demos import record_demos

    with pytest.raises(ValueError, match="suite"):
        record_demos(ENV_ID, "nope", 1, 0, 1, tmp_path)
    with pytest.raises(ValueError, match="Malformed"):
        record_demos(ENV_ID, "paper", 1, 0, 1, tmp_path, dataset_id="no version here/")
    assert not list(Path(tmp_path).glob(".hexdoor-demos*"))
