r"""The hybrid full task: the expert drives ``HexDoor-v0``, a learned residual takes one phase.

A residual model trained on a phase env (``hexdoor train --residual --env
HexDoorLocateHandle-v0``) learned to correct the expert *inside that phase*, from
observations whose odometry frame is the robot's pose where the phase env starts
(aligned with the door).  :class:`HybridPolicy` scores it on the whole door task:

* the expert (:class:`~policies.expert.ExpertPolicy`, default parameters) runs every phase;
* while the expert is in the learned phase (default ``"locate_handle"``), the action is
  ``clip(expert + scale * correction, -1, 1)`` with the model's correction, as in training;
* the model sees the observation re-expressed in the frame of the estimated body pose at
  the moment the phase began (the phase env's odometry frame): body position,
  orientation and velocity are rotated and shifted, everything else (F/T wrench in the
  RCS, chain lengths, foot offsets, gait phase) is frame-free.  The expert's proposed
  action is appended when the run observed it (``observe_expert_action``).

Everything the policy uses is sensor data (the observation) and the expert's state, which
is itself computed from past observations.  Use it through the harness::

    hexdoor eval --policy train.hybrid:HybridPolicy \
        --policy-kwargs path=logs/ppo/HexDoorLocateHandle-v0_2/best_model.zip \
        --suite paper --episodes 20 --out out/hybrid

Only residual runs are accepted: a from-scratch model would need a sensor-only rule for
handing the phase back to the expert (where exactly is the handle?), which the expert's
Eq. (17) gets from its own neck and lever touches.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexdoor_env.door_env import OBSERVATION_SLICES
from train.residual import ResidualPolicy, _run_config

__all__ = ["HybridPolicy", "observation_in_frame"]

FloatArray = NDArray[np.float64]


def observation_in_frame(obs: FloatArray, rotation: FloatArray, origin: FloatArray) -> FloatArray:
    """``obs`` with its pose and velocity expressed in the frame ``(rotation, origin)`` of the odometry.

    ``rotation`` (3x3) and ``origin`` (3,) are that frame's pose in the odometry GCS; the
    result is what an odometry started at that pose would have read.
    """
    out = np.array(obs, dtype=np.float64)
    rt = np.asarray(rotation, dtype=np.float64).T
    pos = OBSERVATION_SLICES["body_position"]
    out[pos] = rt @ (out[pos] - origin)
    ori = OBSERVATION_SLICES["body_orientation"]
    cols = out[ori].reshape(2, 3)  # the body's X and Y axes, each a column of ^G_R R
    out[ori] = (cols @ rt.T).ravel()
    vel = OBSERVATION_SLICES["body_velocity"]
    v = out[vel].reshape(2, 3)  # (v, w) in the GCS
    out[vel] = (v @ rt.T).ravel()
    return out


class HybridPolicy(ResidualPolicy):
    """The expert on the whole task with a trained residual correction in one phase.

    Args:
        path: the residual model's ``.zip`` (its run folder holds ``config.yml``).
        phase: the expert phase the correction applies in (the phase env it was trained on).
        scale: the correction scale; default: the run's.
        device: torch device.

    Raises:
        ValueError: the run is not a residual run.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        phase: str = "locate_handle",
        scale: float | None = None,
        device: str = "cpu",
    ) -> None:
        config = _run_config(Path(path))
        if not config.get("residual"):
            raise ValueError(
                f"{path}: not a residual run (config.yml has no 'residual' section); the hybrid "
                "task needs a model trained with `hexdoor train --residual`"
            )
        self.learned_phase = phase
        super().__init__(path, scale=scale, device=device)

    def reset(self) -> None:
        """Start a new episode."""
        super().reset()
        self._frame: tuple[FloatArray, FloatArray] | None = None
        self.learned_steps = 0  # steps on which the correction was applied

    def act(self, obs: NDArray[Any]) -> NDArray[np.float64]:
        """The expert's action, corrected by the model while the expert is in the learned phase."""
        obs = np.asarray(obs, dtype=np.float64)
        proposal = self.expert.act(obs).astype(np.float64)
        if self.expert.phase != self.learned_phase:
            return proposal
        if self._frame is None:
            # The phase env's odometry frame: the estimated pose where the phase begins.
            self._frame = (self.expert.rotation, self.expert.position)  # decoded from this obs
        self.learned_steps += 1
        return self._corrected(observation_in_frame(obs, *self._frame), proposal)
