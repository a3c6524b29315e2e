"""The robot's onboard control layer: action -> Eq. (7) -> 3-3 gait -> leg IK -> 18 set-points.

This is the 1 kHz data path of one environment step, in one place:

``action`` (6-D virtual wrench, RCS) -> :class:`~hexdoor_env.body_control.MassDamper`
(body trajectory S_k) -> :class:`~hexdoor_env.gait.TripodGait` (foot targets) ->
:func:`~hexdoor_env.kinematics.inverse_kinematics_batch` (chain lengths) -> the
caller writes them to ``data.ctrl`` tick by tick.

Everything here is in the robot's odometry frame (the paper's GCS, equal to the
RCS at the task start) and uses only commanded or measured quantities.  The
whole step is computed as arrays over its ticks, so no Python loop over legs
or ticks touches the IK.  Where they are built, C kernels do the arithmetic of
the rollout, the gait and the IK with bit-identical results
(:mod:`hexdoor_env.fastpath`).

What happens to the action at the edge of the workspace: if the commanded body
would take a standing leg out of its stroke or U-joint range, the body stops at
the last reachable tick of the step (its velocity in Eq. 7 is zeroed) and
``workspace_limited`` is reported; the legs keep stepping.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hexdoor_env import kinematics
from hexdoor_env.body_control import MassDamper, MassDamperParams
from hexdoor_env.gait import GaitParams, TripodGait
from hexdoor_env.geometry import DEFAULT_GEOMETRY, RobotGeometry

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass
class StepPlan:
    """Set-points and bookkeeping for the ticks of one environment step."""

    lengths: FloatArray  # (ticks, 6, 3) chain-length set-points (m)
    poses: FloatArray  # (ticks, 4, 4) commanded body poses (odometry GCS)
    feet: FloatArray  # (ticks, 6, 3) commanded foot positions
    stance: BoolArray  # (ticks, 6) feet on the ground
    workspace_limited: bool


class BodyController:
    """Turns the 6-D action into chain-length set-points for every control tick."""

    def __init__(
        self,
        *,
        geometry: RobotGeometry = DEFAULT_GEOMETRY,
        mass_damper: MassDamperParams | None = None,
        gait: GaitParams | None = None,
    ) -> None:
        self.geometry = geometry
        self.body = MassDamper(mass_damper)
        self.gait = TripodGait(geometry, gait)
        self.dt = self.body.params.dt
        self.reset()

    def reset(self) -> None:
        """Body at the odometry origin, all feet at home."""
        self.body.reset(np.eye(4))
        self.gait.reset(self.geometry.home_feet_rcs)

    def plan(
        self, action: FloatArray, ticks: int, *, in_contact: bool = False, loaded: bool = False
    ) -> StepPlan:
        """Plan ``ticks`` control periods under ``action`` and commit the controller state.

        ``in_contact`` (the tool is pressed against something) keeps the feet planted; ``loaded``
        (the tool force above the gait's hold) keeps a swinging tripod in the air.
        """
        poses, velocities = self.body.rollout(action, ticks)
        feet, stance = self.gait.plan(
            self.body.pose, self.body.velocity, ticks, self.dt, hold=in_contact, loaded=loaded
        )
        lengths, ok = kinematics.inverse_kinematics_batch(poses, feet, geometry=self.geometry)
        limited = np.count_nonzero(ok) != len(ok)
        if limited:
            # Hold the body at the last reachable tick; if even the first tick is out of reach,
            # hold the pose of the previous step (reachable by construction).
            first_bad = int(np.argmin(ok))
            hold = poses[first_bad - 1] if first_bad > 0 else self.body.pose
            poses[first_bad:] = hold
            velocities[first_bad:] = 0.0
            lengths, ok = kinematics.inverse_kinematics_batch(poses, feet, geometry=self.geometry)
            if not ok.all():
                # A swing target itself is out of reach (should not happen with sane gait
                # parameters): clamp the set-points to the strokes rather than send garbage.
                lengths = self._clip_to_strokes(lengths)
        self.body.commit(poses[-1], velocities[-1])
        self.gait.advance(ticks, self.dt)
        return StepPlan(lengths=lengths, poses=poses, feet=feet, stance=stance, workspace_limited=limited)

    def _clip_to_strokes(self, lengths: FloatArray) -> FloatArray:
        """``np.clip`` to the strokes (as np.clip computes it, at a fraction of its overhead)."""
        return np.minimum(np.maximum(lengths, self.geometry.stroke_min), self.geometry.stroke_max)

    def stop_body(self, plan: StepPlan, tick: int) -> None:
        """Hold the body at the pose of ``tick`` for the rest of the step (a touch reflex).

        The set-points of the later ticks are recomputed for the held body with the
        gait's foot plan unchanged (a swinging tripod finishes its arc), and Eq. (7)
        restarts from rest at the held pose.
        """
        hold = plan.poses[tick].copy()
        plan.poses[tick + 1 :] = hold
        if tick + 1 < len(plan.poses):
            if np.count_nonzero(plan.stance[tick]) == len(plan.stance[tick]):
                # No foot in the air: the feet stay where they are at this tick, so the IK of
                # every later tick is this tick's (same pose, same feet; clipping it again is
                # a no-op if it was clipped already).
                lengths = plan.lengths[tick]
            else:
                lengths, _ = kinematics.inverse_kinematics_batch(
                    plan.poses[tick + 1 :], plan.feet[tick + 1 :], geometry=self.geometry
                )
            plan.lengths[tick + 1 :] = self._clip_to_strokes(lengths)
        self.body.commit(hold, np.zeros(6))
