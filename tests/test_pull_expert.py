"""The expert at a pull door (real simulation): the direction found by force, the pull along the arc.

The same seed and scenario with only ``opening`` changed: the expert's decisions are the same
phases up to the opening push; at the pull door that push stalls on the door stop, and only
then does the expert do something else (``pull_door``): it pulls the handle, held turned, along
its arc about the estimated hinge axis, and the leaf opens toward the robot.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.test_expert import NOISELESS, run_expert

DOOR = {**NOISELESS, "door_yaw_deg": 0.0, "handle_side": "right"}


def _phases(expert: object) -> list[str]:
    return [phase for _, phase in expert.phase_log]  # type: ignore[attr-defined]


@pytest.mark.integration
def test_the_expert_tells_a_pull_door_by_the_stalled_push_and_pulls_it_open() -> None:
    push = run_expert({**DOOR, "opening": "push"}, stop_after_phase="open_door")
    pull = run_expert({**DOOR, "opening": "pull"})
    pushed, pulled = push["expert"], pull["expert"]
    # The same decisions up to the push: the pull door's handle is found and turned as the push door's.
    first = ["locate_door", "align", "locate_handle", "open_door"]
    assert _phases(pushed)[:4] == _phases(pulled)[:4] == first
    handle_gap = np.linalg.norm(pushed.estimates["handle_origin"] - pulled.estimates["handle_origin"])
    assert handle_gap < 0.005
    assert "opening" not in pushed.estimates and "walk_through" in _phases(pushed)
    # ... then the push stalls on the door stop, within a few cm, and the expert pulls instead.
    assert _phases(pulled)[4:] == ["pull_door", "stopped"]
    assert pulled.estimates["push_stall_travel"] < 0.03
    assert pulled.estimates["opening"] == "pull"
    info = pull["info"]
    assert np.rad2deg(info["door_angle"]) > 15.0  # the leaf followed the pull toward the robot
    assert pulled.stop_reason == "pull_door_cannot_pass" and info["termination"] == "blocked"
    assert not info["correct_outcome"]  # an openable door not gone through: not a correct outcome
    assert info["peak_tool_force"] < 250.0 and info["peak_leaf_body_force"] < 250.0


@pytest.mark.integration
def test_a_locked_door_gives_neither_way_and_ends_door_blocked_below_the_force_limit() -> None:
    result = run_expert({**DOOR, "opening": "pull", "locked": True})
    expert, info = result["expert"], result["info"]
    assert _phases(expert)[-2:] == ["pull_door", "stopped"]  # it tried the pull ...
    assert expert.stop_reason == "door_blocked"  # ... which met no give either
    assert 80.0 < expert.estimates["pull_blocked_force"] < 150.0
    assert info["termination"] == "blocked" and info["correct_outcome"]
    assert abs(np.rad2deg(info["door_angle"])) < 1.0
    assert info["peak_tool_force"] < 250.0
