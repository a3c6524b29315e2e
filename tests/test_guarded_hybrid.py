"""The guarded hybrid (policies/guarded_hybrid.py): the expert with a decision-level handle search."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from eval.cli import main as hexdoor_main
from eval.harness import run_episode
from eval.loading import load_policy
from hexdoor_env.guarded_moves import MoveResult
from policies.guarded_hybrid import LEVER_OFFSET_MIN, GuardedHybridPolicy, _lever_contacts

SHIPPED = Path(__file__).resolve().parents[1] / "models" / "locate_handle_guarded_ppo"


def _pulse(x: float) -> MoveResult:
    p = np.array([x, 0.0, 0.0])
    return MoveResult("pulse", 0.1, 10, np.ones(3), p, p)


def test_the_hand_over_needs_a_drop_after_a_neck_after_a_door_touch() -> None:
    face, neck, lever = _pulse(1.0), _pulse(2.0), _pulse(3.0)
    found = _lever_contacts([("forward", face), ("left", neck), ("down", lever)])
    assert found is not None
    side, e, f, g = found
    assert side == -1.0 and e[0] == 1.0 and f[0] == 2.0 and g[0] == 3.0
    # A drop without a sideways pulse before it, or a neck without a door touch, hands nothing over.
    assert _lever_contacts([("forward", face), ("down", lever)]) is None
    assert _lever_contacts([("right", neck), ("down", lever)]) is None
    assert _lever_contacts([("forward", face), ("right", neck)]) is None
    # The latest neck and the latest door touch before it count.
    found = _lever_contacts(
        [
            ("forward", face),
            ("right", neck),
            ("forward", _pulse(4.0)),
            ("right", _pulse(5.0)),
            ("down", lever),
        ]
    )
    assert found is not None and found[0] == 1.0 and found[1][0] == 4.0 and found[2][0] == 5.0


@pytest.mark.integration
def test_the_scripted_searcher_in_the_full_task_opens_the_door() -> None:
    rec = run_episode(
        "policies.guarded_hybrid:GuardedHybridPolicy", "paper", 7001, policy_kwargs={"model": "scripted"}
    )
    assert rec["outcome"] == "success", rec["error"] or rec["stop_reason"]
    assert rec["handle_error_mm"] is not None and rec["handle_error_mm"] <= 10.0
    assert (
        3 <= rec["estimates"]["learned_search_moves"] <= 10
    )  # touch, back, sweep, drop (+ the search's own)
    phases = [phase for _, phase in rec["phase_timeline"]]
    assert phases.index("locate_handle") < phases.index("open_door") < phases.index("walk_through")


@pytest.mark.integration
def test_a_drop_beside_the_neck_is_taken_again_where_the_expert_turns_from() -> None:
    """The PPO searcher drops right beside the neck (0-1 mm from F along the lever); without the
    re-drop the expert's turn met its end stop at 15 deg with the handle at rest (door_blocked)."""
    model = Path(__file__).resolve().parent.parent / "models" / "locate_handle_guarded_ppo_time"
    rec = run_episode(
        "policies.guarded_hybrid:GuardedHybridPolicy", "paper", 8006, policy_kwargs={"model": str(model)}
    )
    assert rec["outcome"] == "success", rec["error"] or rec["stop_reason"]
    estimates = rec["estimates"]
    assert estimates["lever_offset_from_neck"] < LEVER_OFFSET_MIN  # the searcher's drop, by the neck
    assert estimates["lever_redrop_slide"] == pytest.approx(0.05 - estimates["lever_offset_from_neck"])
    assert rec["handle_error_mm"] is not None and rec["handle_error_mm"] <= 10.0
    assert rec["peak_tool_force_n"] < 250.0


def test_a_model_of_another_env_or_observation_is_refused(tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(SHIPPED, run)
    config = yaml.safe_load((run / "config.yml").read_text())
    GuardedHybridPolicy(model=str(run))  # the shipped model: base_observation=False, the guarded env
    config["env_id"] = "HexDoorLocateHandle-v0"
    (run / "config.yml").write_text(yaml.safe_dump(config))
    with pytest.raises(ValueError, match="trained on 'HexDoorLocateHandle-v0'"):
        GuardedHybridPolicy(model=str(run))
    config["env_id"] = "HexDoorLocateHandleGuarded-v0"
    config["env_kwargs"]["base_observation"] = True
    (run / "config.yml").write_text(yaml.safe_dump(config))
    with pytest.raises(ValueError, match="base_observation=True"):
        GuardedHybridPolicy(model=str(run))


def test_policy_kwargs_reach_a_module_policy_and_no_other(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    policy = load_policy("policies.guarded_hybrid:GuardedHybridPolicy", {"model": "scripted"})
    assert isinstance(policy, GuardedHybridPolicy) and policy.model_spec == "scripted"
    with pytest.raises(
        ValueError, match=r"policy keyword arguments \['model'\] apply to a 'module:attribute'"
    ):
        load_policy("expert", {"model": "scripted"})
    out = tmp_path / "never"
    rc = hexdoor_main(
        ["eval", "--policy", "expert", "--policy-kwargs", "model=x", "--out", str(out), "--episodes", "1"]
    )
    assert rc == 2 and "apply to a 'module:attribute' policy" in capsys.readouterr().err
    assert not out.exists()  # refused before any episode


@pytest.mark.integration
def test_a_door_search_without_its_own_estimate_is_scored_by_the_envs_plane() -> None:
    """The harness records the plane through the policy's touches (HexDoorLocateDoor's estimate)."""
    rec = run_episode(
        "policies.guarded_search:door_search",
        "paper",
        6000,
        env_id="HexDoorLocateDoorGuarded-v0",
        max_steps=None,
    )
    assert rec["outcome"] == "success" and rec["estimates"] == {}
    assert rec["door_normal_error_deg"] is not None and 0.0 <= rec["door_normal_error_deg"] <= 2.0
