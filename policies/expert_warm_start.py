"""Starting the expert (and the policies built on it) on the phase environments.

The environments of :mod:`hexdoor_env` know nothing of :class:`~policies.expert.ExpertPolicy`.
A phase env says where in the door task it starts (``expert_start_phase``: ``"locate_door"``,
the task start, or ``"locate_handle"`` for ``HexDoorLocateHandle-v0`` and its guarded twin) and
offers the start state it built (``handover()``: the door plane in the episode's odometry
frame, what perfect phases 1-2 leave behind).  This module turns that into the expert's terms:

* :func:`expert_handover`: the hand-over :meth:`ExpertPolicy.warm_start
  <policies.expert.ExpertPolicy.warm_start>` takes (``door_normal``, ``door_point``);
* :func:`expert_overrides`: the :class:`~policies.expert.ExpertParams` fields the expert needs
  on the env (on ``HexDoorLocateHandle-v0``: a ``search_range`` that reaches the farthest handle
  the env places, ``handle_distance``, where the paper's door needs only 0.85 m, and a
  ``locate_handle`` timeout as long as the env's horizon);
* :func:`warm_start`: resumes a warm-startable policy (``warm_start(phase, obs, handover,
  **overrides)``: the expert, :class:`train.residual.ResidualPolicy`, :class:`train.hybrid.HybridPolicy`)
  in the phase the env starts in, as the evaluation harness, the demonstration recorder and the
  benchmarks do after ``reset``.

:class:`train.residual.ResidualExpertWrapper` uses the first two for the expert inside it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexdoor_env.phase_envs import LOCATE_HANDLE_STEPS, HexDoorLocateHandleEnv

__all__ = [
    "HANDLE_SEARCH_MARGIN",
    "TASK_START_PHASE",
    "expert_handover",
    "expert_overrides",
    "start_phase",
    "warm_start",
]

FloatArray = NDArray[np.float64]

#: The expert's own start: an env without ``expert_start_phase`` starts there (``HexDoor-v0``).
TASK_START_PHASE = "locate_door"
#: m, how far the expert's handle search reaches beyond the farthest handle the env places.
HANDLE_SEARCH_MARGIN = 0.05


def _base(env: Any) -> Any:
    """The env itself under any Gymnasium wrappers."""
    return getattr(env, "unwrapped", env)


def start_phase(env: Any) -> str:
    """The expert phase ``env`` starts in (``"locate_door"`` for an env that starts at the task start)."""
    return str(getattr(_base(env), "expert_start_phase", TASK_START_PHASE))


def expert_handover(env: Any) -> dict[str, FloatArray] | None:
    """What the expert's phases before ``env``'s start would know, from the env's ``handover()``.

    ``door_normal`` (unit, pointing at the robot) and ``door_point`` (a point of the robot-side
    door plane) in the odometry frame, from ground truth: a perfect phase 1.  None where the env
    starts at the task start (nothing to hand over).
    """
    if start_phase(env) == TASK_START_PHASE:
        return None
    start = _base(env).handover()
    return {"door_normal": start["door_normal_start"], "door_point": start["door_point_start"]}


def expert_overrides(env: Any) -> dict[str, Any]:
    """The :class:`~policies.expert.ExpertParams` fields the expert needs on ``env`` (empty: none).

    On ``HexDoorLocateHandle-v0`` (:class:`~hexdoor_env.phase_envs.HexDoorLocateHandleEnv`): a
    ``search_range`` :data:`HANDLE_SEARCH_MARGIN` beyond the env's farthest handle
    (``handle_distance``), and a ``locate_handle`` timeout of the env's horizon
    (``LOCATE_HANDLE_STEPS`` steps of ``frame_skip`` 1 ms ticks).
    """
    base = _base(env)
    if not isinstance(base, HexDoorLocateHandleEnv):
        return {}
    horizon_s = LOCATE_HANDLE_STEPS * base.frame_skip * 1e-3
    return {
        "search_range": base.handle_distance[1] + HANDLE_SEARCH_MARGIN,
        "phase_timeout": {"locate_handle": horizon_s},
    }


def warm_start(policy: Any, env: Any, obs: NDArray[Any]) -> None:
    """Resume a warm-startable policy in the phase ``env`` starts in, after ``reset``.

    A no-op where the env starts at the task start (``HexDoor-v0``, ``HexDoorLocateDoor-v0``) or
    the policy has no ``warm_start``; else ``policy.warm_start(phase, obs, expert_handover(env),
    **expert_overrides(env))``.
    """
    phase = start_phase(env)
    if phase == TASK_START_PHASE or not hasattr(policy, "warm_start"):
        return
    policy.warm_start(phase, obs, expert_handover(env), **expert_overrides(env))
