"""``hexdoor tune`` (train/tune.py) and ``hexdoor train --seeds`` (train/seeds.py) on a local Ray.

The trainings are the tiniest that end episodes: 64 env steps of the 50 Hz handle search with
16-step episodes, one PPO update of 32 steps at a time, one evaluation episode at the end.
"""

from __future__ import annotations

import json
import shlex
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
import yaml

from hexdoor_env.phase_envs import LOCATE_HANDLE_ID
from train.seeds import parse_seeds, seed_command
from train.trainer import parse_assignments
from train.tune import load_search_space

ENV = LOCATE_HANDLE_ID
TINY = ["--max-episode-steps", "16", "--eval-episodes", "1"]
TINY_PPO = ["--hyperparams", "n_steps=32", "batch_size=32"]


@pytest.fixture(scope="module")
def local_ray() -> Any:
    import ray

    # address="local": a fresh instance even where RAY_ADDRESS or /tmp/ray names a running cluster.
    ray.init(address="local", num_cpus=2, include_dashboard=False)
    yield ray
    ray.shutdown()


def _tune(tmp_path: Path, *extra: str) -> int:
    from train.tune import main

    argv = ["--algo", "ppo", "--env", ENV, "--samples", "2", "--budget", "64", "--log-folder", str(tmp_path)]
    return main([*argv, *TINY, *TINY_PPO, *extra])


# ---------------------------------------------------------------------------
# Search spaces and bad input (no Ray)
# ---------------------------------------------------------------------------
def test_the_ppo_search_space_has_the_guarded_entry_and_a_default() -> None:
    from hexdoor_env.guarded_envs import GUARDED_LOCATE_HANDLE_ID

    guarded, path, key = load_search_space("ppo", GUARDED_LOCATE_HANDLE_ID)
    assert key == GUARDED_LOCATE_HANDLE_ID and path.name == "ppo_search.yml"
    assert {"learning_rate", "n_epochs", "gamma", "gae_lambda", "ent_coef", "clip_range"} <= set(guarded)
    default, _, key = load_search_space("ppo", "HexDoor-v0")
    assert key == "default" and default["learning_rate"] == {"loguniform": [1e-5, 1e-3]}


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("default:\n  foo: {uniform: [0, 1]}\n", ["'foo'", "allowed:", "learning_rate"]),
        ("default:\n  gamma: {normal: [0.9, 1]}\n", ["'normal'", "loguniform, uniform, choice, randint"]),
        ("HexDoor-v0:\n  gamma: {uniform: [0.9, 0.99]}\n", [f"no entry for '{ENV}' and no 'default'"]),
        ("default:\n  learning_rate: {loguniform: [0, 1]}\n", ["learning_rate", "0 < lo"]),
        ("default:\n  n_epochs: {randint: [10, 5]}\n", ["n_epochs", "lo < hi"]),
        ("default:\n  n_epochs: {choice: []}\n", ["non-empty list"]),
        ("default: [1, 2\n", ["not valid YAML"]),
    ],
)
def test_a_malformed_search_space_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, expected: list[str]
) -> None:
    space = tmp_path / "space.yml"
    space.write_text(text)
    assert _tune(tmp_path, "--search-space", str(space)) == 2
    err = capsys.readouterr().err
    assert err.startswith("hexdoor tune: ")
    for part in expected:
        assert part in err
    assert not (tmp_path / "tune").exists()


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (["--samples", "0"], "--samples 0: must be >= 1"),
        (["--budget", "0"], "--budget 0: must be >= 1"),
        (["--algo", "dqn"], "unknown algorithm 'dqn'; known: ppo, sac, recurrent_ppo"),
        (["--algo", "sac"], "sac_search.yml"),
        (["--hyperparams", "gamma=0.9"], "['gamma'] are both searched"),
    ],
)
def test_bad_counts_and_names_fail_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], expected: str
) -> None:
    assert _tune(tmp_path, *extra) == 2
    assert expected in capsys.readouterr().err
    assert not (tmp_path / "tune").exists()


def test_an_unreachable_address_fails_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from train.cli import main as train_main

    assert _tune(tmp_path, "--address", "127.0.0.1:1") == 2
    assert "cannot reach a Ray cluster at 127.0.0.1:1" in capsys.readouterr().err
    argv = ["--algo", "ppo", "--env", ENV, "--seeds", "1,2", "--backend", "ray", "--address", "127.0.0.1:1"]
    assert train_main([*argv, "--log-folder", str(tmp_path), *TINY, *TINY_PPO]) == 2
    assert "cannot reach a Ray cluster at 127.0.0.1:1" in capsys.readouterr().err
    assert not (tmp_path / "ppo").exists() and not (tmp_path / "tune").exists()


def test_bad_seeds_are_clear_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from train.cli import main as train_main

    assert parse_seeds(" 3, 1,2 ") == [3, 1, 2]
    errors = {"1,1": "seed 1 is given twice", "1,a": "'a' is not an integer", "": "give a"}
    for text, expected in errors.items():
        with pytest.raises(ValueError, match=expected):
            parse_seeds(text)
    base = ["--algo", "ppo", "--env", ENV, "--log-folder", str(tmp_path)]
    assert train_main([*base, "--seeds", "1,1"]) == 2
    assert "--seeds '1,1': seed 1 is given twice" in capsys.readouterr().err
    assert train_main([*base, "--backend", "ray"]) == 2
    assert "give --seeds" in capsys.readouterr().err
    assert train_main([*base, "--seeds", "1,2", "--address", "127.0.0.1:1"]) == 2
    assert "add --backend ray" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse: --seed and --seeds exclude each other
        train_main([*base, "--seed", "1", "--seeds", "1,2"])
    assert "not allowed with argument" in capsys.readouterr().err
    assert not (tmp_path / "ppo").exists()


def test_a_seeds_command_is_the_single_seed_command() -> None:
    argv = ["--algo", "ppo", "--seeds", "1,2", "--backend=ray", "--address", "h:1", "--hyperparams", "a=1"]
    expected = ["hexdoor", "train", "--algo", "ppo", "--hyperparams", "a=1", "--seed", "2"]
    assert seed_command(argv, 2) == expected


def test_trial_records_say_how_each_trial_ended(tmp_path: Path) -> None:
    import pandas as pd

    from train.tune import TRIAL_KEY, _rank_key, build_parser, prepare, _trial_record

    argv = ["--algo", "ppo", "--env", ENV, "--samples", "3", "--budget", "64"]
    job = prepare(build_parser().parse_args(argv))

    def result(index: int, metrics: dict[str, Any], error: Exception | None = None) -> SimpleNamespace:
        frame = pd.DataFrame([metrics]) if metrics else None
        config = {TRIAL_KEY: index, "learning_rate": 1e-4, "n_epochs": 5}
        return SimpleNamespace(config=config, metrics=metrics, metrics_dataframe=frame, error=error)

    done = {"success_rate": 0.25, "env_steps": 64, "ep_rew_mean": 1.0, "wall_s": 3.0, "finished": True}
    records = [
        _trial_record(result(0, {"success_rate": 0.5, "env_steps": 18}), job, tmp_path),
        _trial_record(result(1, done), job, tmp_path),
        _trial_record(result(2, {}, RuntimeError("boom")), job, tmp_path),
    ]
    assert [r["status"] for r in records] == ["stopped early", "completed", "error"]
    assert [r["seed"] for r in records] == [0, 1, 2] and records[2]["error"] == "boom"
    assert records[1]["run_dir"] == str(tmp_path / "trial_1")
    # The best is the best completed trial, whatever a stopped one reported.
    assert sorted(records, key=_rank_key)[0]["trial"] == 1


# ---------------------------------------------------------------------------
# On a local Ray
# ---------------------------------------------------------------------------
@pytest.mark.integration
def test_a_two_trial_tune_saves_the_best_run_and_the_results(local_ray: Any, tmp_path: Path) -> None:
    import gymnasium as gym

    from eval.loading import load_policy, resolve_env
    from train.cli import build_parser as train_parser

    assert _tune(tmp_path, "--seed", "5") == 0
    tune_dir = tmp_path / "tune" / f"{ENV}_1"
    summary = json.loads((tune_dir / "tune_results.json").read_text())
    trials = summary["trials"]
    assert [t["trial"] for t in trials] == [0, 1] and [t["seed"] for t in trials] == [5, 6]
    space = load_search_space("ppo", ENV)[0]
    for trial in trials:
        assert trial["status"] == "completed" and trial["env_steps"] == 64
        assert set(trial["hyperparams"]) == set(space)
        # The rerun command holds the trial's seed and values, and its run used them.
        args = train_parser().parse_args(shlex.split(trial["command"])[2:])
        assert args.seed == trial["seed"] and args.timesteps == 64 and args.n_envs == 1
        fixed = {"n_steps": 32, "batch_size": 32}
        assert parse_assignments(args.hyperparams) == {**fixed, **trial["hyperparams"]}
        run = Path(trial["run_dir"])
        config = yaml.safe_load((run / "config.yml").read_text())
        assert config["seed"] == trial["seed"]
        assert all(config["hyperparams"][k] == v for k, v in trial["hyperparams"].items())
        assert (run / "command.txt").read_text().strip() == trial["command"]
    best = tune_dir / "best"
    assert summary["best"]["copy"] == str(best)
    assert yaml.safe_load((best / "config.yml").read_text())["env_id"] == ENV
    env_id, kwargs = resolve_env(str(best))
    assert env_id == ENV
    obs, _ = gym.make(env_id, **kwargs).reset(seed=0)
    assert load_policy(str(best)).act(obs).shape == (6,)
    table = (tune_dir / "tune_results.md").read_text()
    assert "| rank | trial | status |" in table and "Rerun it alone" in table


@pytest.mark.integration
def test_two_seeds_on_ray_write_two_run_folders_and_the_aggregate(local_ray: Any, tmp_path: Path) -> None:
    from train.cli import main as train_main

    argv = ["--algo", "ppo", "--env", ENV, "--timesteps", "64", "--n-envs", "1", "--seeds", "1,2"]
    argv += ["--backend", "ray", "--log-folder", str(tmp_path), "--eval-freq", "0", "--save-freq", "0"]
    assert train_main([*argv, "--no-progress", *TINY, *TINY_PPO, "n_epochs=1"]) == 0
    runs = sorted((tmp_path / "ppo").glob(f"{ENV}_*"))
    assert len(runs) == 2
    seeds = {yaml.safe_load((run / "config.yml").read_text())["seed"] for run in runs}
    assert seeds == {1, 2}
    for run in runs:
        assert (run / "final" / "model.zip").is_file()
        command = (run / "command.txt").read_text()
        assert "--seeds" not in command and "--backend" not in command and "--seed " in command
    assert (tmp_path / f"seeds_{ENV}.png").stat().st_size > 10_000
    summary = json.loads((tmp_path / "seeds_summary.json").read_text())
    assert summary["backend"] == "ray" and [s["seed"] for s in summary["seeds"]] == [1, 2]
    assert {s["run_dir"] for s in summary["seeds"]} == {str(run) for run in runs}
    assert all(s["status"] == "completed" and s["episodes"] == 4 for s in summary["seeds"])


@pytest.mark.integration
def test_a_trials_rerun_command_reproduces_its_weights(local_ray: Any, tmp_path: Path) -> None:
    """A one-trial tune, then its recorded command rerun alone: the same weights bit for bit."""
    import torch
    from stable_baselines3 import PPO

    from train.cli import main as train_main

    assert _tune(tmp_path / "tune_logs", "--samples", "1", "--seed", "9") == 0
    trial = json.loads((tmp_path / "tune_logs" / "tune" / f"{ENV}_1" / "tune_results.json").read_text())
    (record,) = trial["trials"]
    argv = shlex.split(record["command"])[2:]
    argv[argv.index("--log-folder") + 1] = str(tmp_path / "rerun")
    assert train_main([*argv, "--no-progress"]) == 0
    rerun = tmp_path / "rerun" / "ppo" / f"{ENV}_1"
    a = PPO.load(Path(record["run_dir"]) / "final" / "model.zip", device="cpu").policy.state_dict()
    b = PPO.load(rerun / "final" / "model.zip", device="cpu").policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
