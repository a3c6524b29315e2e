"""Every model kept in models/ loads and runs an episode through the evaluation harness."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from eval.harness import resolve_env, run_episode

MODELS = sorted(p for p in (Path(__file__).resolve().parent.parent / "models").iterdir() if p.is_dir())


@pytest.mark.parametrize("model", MODELS, ids=[p.name for p in MODELS])
def test_a_kept_model_has_its_files(model: Path) -> None:
    for name in ("best_model.zip", "config.yml", "command.txt"):
        assert (model / name).is_file(), f"{model.name} lacks {name}"
    config = yaml.safe_load((model / "config.yml").read_text())
    assert str(config["env_id"]).startswith("HexDoor")


@pytest.mark.integration
@pytest.mark.parametrize("model", MODELS, ids=[p.name for p in MODELS])
def test_a_kept_model_runs_an_episode(model: Path) -> None:
    env_id, env_kwargs = resolve_env(str(model))
    guarded = "Guarded" in env_id
    # A decision-level episode is a few moves; a 50 Hz one is cut at 200 steps (4 s) here, enough
    # to show the model loads, normalises and acts (the full episodes are in docs/learning.md).
    rec = run_episode(
        str(model), "paper", 7001, env_id=env_id, env_kwargs=env_kwargs, max_steps=None if guarded else 200
    )
    assert rec["error"] is None, rec["error"]
    assert rec["outcome"] != "crash"
    assert rec["steps"] >= 1
    if guarded:
        assert rec["outcome"] in ("success", "timeout", "force_limit")
