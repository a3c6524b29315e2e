"""The guarded-move controller (hexdoor_env/guarded_moves.py) on a fed observation stream.

The env-level behaviour (moves in the real simulation) is in tests/test_guarded_envs.py; these
tests hold the force reading fixed, so that only the controller's end rule decides.
"""

from __future__ import annotations

import numpy as np
import pytest

from hexdoor_env.door_env import OBSERVATION_SIZE, OBSERVATION_SLICES
from hexdoor_env.guarded_moves import PRESS_LIMIT, GuardedMove, GuardedMoveController, MoveResult
from hexdoor_env.geometry import DEFAULT_GEOMETRY

DOWN = np.array([0.0, 0.0, -1.0])
UP = -DOWN


def _observation(force_z: float) -> np.ndarray:
    obs = np.zeros(OBSERVATION_SIZE)
    obs[OBSERVATION_SLICES["body_orientation"]] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    obs[OBSERVATION_SLICES["gait_phase"].start] = 1.0  # all feet down
    obs[OBSERVATION_SLICES["ft_wrench"].start + 2] = force_z
    return obs


def _run(direction: np.ndarray, force_z: float, press_limit: float, steps: int = 40) -> MoveResult | None:
    """Drive a 0.1 m move against a constant reading; its result, or None if still moving."""
    moves = GuardedMoveController(
        geometry=DEFAULT_GEOMETRY,
        max_speed=0.1,
        max_turn_rate=0.2,
        step_dt=0.02,
        guard_force=30.0,
        press_limit=press_limit,
    )
    obs = _observation(force_z)
    moves.start(obs, bias=np.zeros(6), threshold=5.0)
    for _ in range(5):  # the feet have settled (the pulse rule waits for 4 steps)
        moves.observe(obs)
    script = moves.move(GuardedMove(direction, 0.1, 0.03))
    try:
        next(script)
        for _ in range(steps):
            moves.observe(obs)  # the body does not move and the force stays
            script.send(None)
    except StopIteration as done:
        return done.value  # type: ignore[no-any-return]
    return None


def test_a_move_pressing_into_a_force_above_the_press_limit_ends_at_once() -> None:
    """A drop that starts pressed at 150 N (the lever under it): the guard counts the rise from
    the start and lets it press on; the press limit ends it before any motion."""
    against = 150.0  # a down move is resisted by an upward reading
    assert against > PRESS_LIMIT
    result = _run(DOWN, against, PRESS_LIMIT)
    assert result is not None and result.outcome == "pulse" and result.steps == 0
    # Without the limit the same move goes on: nothing rises over its start value.
    assert _run(DOWN, against, press_limit=1000.0) is None


def test_the_press_limit_lets_a_move_back_away_and_a_light_press_go_on() -> None:
    assert _run(UP, 150.0, PRESS_LIMIT) is None  # away from the contact: the force falls
    assert _run(DOWN, 60.0, PRESS_LIMIT) is None  # pressed below the limit: the start-relative rule


def test_press_limit_out_of_range_names_the_value() -> None:
    import gymnasium as gym

    import hexdoor_env  # noqa: F401

    with pytest.raises(ValueError, match=r"press_limit=20\.0 N must be > guard_force"):
        gym.make("HexDoorLocateHandleGuarded-v0", press_limit=20.0)
    with pytest.raises(ValueError, match=r"press_limit=300\.0 N must be < the inner force_limit \(250 N\)"):
        gym.make("HexDoorLocateHandleGuarded-v0", press_limit=300.0)
