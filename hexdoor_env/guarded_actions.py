"""The guarded envs' action vocabulary: six directions, a ladder of distances, two speeds.

:func:`decode_action` turns an action of either action space (``MultiDiscrete([6, 8])`` or the
continuous ``Box(5)``) into the :class:`~hexdoor_env.guarded_moves.GuardedMove` that
:class:`~hexdoor_env.guarded_envs.GuardedMoveEnv` runs.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hexdoor_env.guarded_moves import GuardedMove

#: The six move directions of the discrete action, in the odometry frame (the robot's frame
#: at the episode's start, the paper's GCS = RCS at O: X right, Y up, Z back).
DIRECTION_NAMES = ("right", "left", "up", "down", "forward", "back")
DIRECTIONS = np.array(
    [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]
)
#: m, the discrete action's distances: a ladder from the gap back-off (1-2 cm) to a sweep across
#: a wide door (1.6 m), each about twice the one before.
DISTANCES = (0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.8, 1.6)
#: m/s, the discrete action's speeds: the expert's ``touch_speed`` for the moves that press into what they
#: meet (forward, down: docs/learning.md#the-envs), its ``search_speed`` for the others (sweeps, moves away).
SPEEDS = (0.03, 0.08)
#: Directions of the discrete action that move at the touch speed (the others at the search speed).
TOUCH_DIRECTIONS = ("down", "forward")
MIN_DISTANCE = 0.005  # m, shortest move of the continuous action
MIN_SPEED, MAX_SPEED = 0.02, 0.10  # m/s, speeds of the continuous action (0.10: a full-scale action)


def decode_action(action: Any, action_mode: str, max_distance: float) -> GuardedMove:
    """The :class:`GuardedMove` of an action of the guarded envs' ``action_mode`` space.

    Raises:
        ValueError: a wrong shape, a non-finite component or an index out of range (named).
    """
    arr = np.asarray(action)
    if action_mode == "discrete":
        shape = (2,)
        if arr.shape != shape:
            raise ValueError(f"action shape {arr.shape} does not match the action space's {shape}")
        if not np.all(np.isfinite(arr.astype(np.float64))):
            raise ValueError(f"action {arr.tolist()} has a non-finite component")
        idx = arr.astype(np.int64)
        nvec = np.array([len(DIRECTIONS), len(DISTANCES)])
        if not np.array_equal(idx, arr) or np.any(idx < 0) or np.any(idx >= nvec):
            raise ValueError(
                f"action {arr.tolist()} must be integers with 0 <= a[i] < {nvec.tolist()} "
                "(direction, distance)"
            )
        speed = SPEEDS[0] if DIRECTION_NAMES[idx[0]] in TOUCH_DIRECTIONS else SPEEDS[1]
        return GuardedMove(DIRECTIONS[idx[0]].copy(), DISTANCES[idx[1]], speed)
    arr = arr.astype(np.float64)
    if arr.shape != (5,):
        raise ValueError(f"action shape {arr.shape} does not match the action space's (5,)")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"action {arr.tolist()} has a non-finite component")
    a = np.clip(arr, -1.0, 1.0)
    log_lo, log_hi = math.log(MIN_DISTANCE), math.log(max_distance)
    distance = math.exp(log_lo + 0.5 * (a[3] + 1.0) * (log_hi - log_lo))
    speed = MIN_SPEED + 0.5 * (a[4] + 1.0) * (MAX_SPEED - MIN_SPEED)
    norm = float(np.linalg.norm(a[:3]))
    direction = a[:3] / norm if norm > 1e-6 else np.zeros(3)
    return GuardedMove(direction, distance, speed)
