"""Touches and the door plane, from the observation alone (what the robot itself can know).

:class:`TouchDetector` turns the F/T reading into touch events with the expert's pulse rule;
:func:`observed_tool_tip` places the tool tip in the odometry frame from the observed body
pose; :func:`fit_plane_normal` is Eq. (9)'s door-plane normal through touch points.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from hexdoor_env.door_env import OBSERVATION_SLICES, observed_rotation
from hexdoor_env.geometry import DEFAULT_GEOMETRY, RobotGeometry

__all__ = ["TouchDetector", "angle_between_normals_deg", "fit_plane_normal", "observed_tool_tip"]

FloatArray = NDArray[np.float64]


class TouchDetector:
    """Force-pulse touch events from the observation stream (what the robot itself can compute).

    The expert's pulse rule (``policies/expert_motion.py``, ``_guarded``) applied to the observed
    contact force ``|F|`` (the first three components of ``ft_wrench``), all the time rather
    than only during guarded moves, and therefore also gated on the gait:

    * all six feet down for at least ``settle_steps`` steps: one step above ``force`` is a
      touch (a latched door gives ~1 mm and then stops hard: react at the first step);
    * feet down for fewer steps (a landing jolts the tool): ``|F|`` above ``force`` for
      ``confirm_steps`` consecutive steps, or one step above ``strong_factor * force``;
    * a tripod in the air: the swing shakes the tool sideways and up and down (``|F|`` up
      to 28 N measured in free air, 99 % below 12 N, against 2.5 N with all feet down; the
      backward component ``F_z`` only 3 steps in 3652 above 6 N), so the backward component
      of a forward touch, ``F_z``, must exceed ``force`` for ``confirm_steps`` steps (the
      expert's rule), or ``|F|`` exceed ``swing_force``.

    The event ends when ``|F|`` stays below ``release`` for ``confirm_steps`` steps with the
    feet down; only then, and not within ``refractory_steps`` of its start (a tool that just
    tapped a surface bounces and taps again: the same touch), can a new one start.

    Args:
        force: N, the pulse threshold.
        release: N, the level that ends an event (hysteresis).
        confirm_steps: steps the force must stay above (below) the threshold when not settled.
        settle_steps: steps with all feet down after which a single step above ``force`` counts.
        strong_factor: a single step above this multiple of ``force``, feet down, is a touch.
        swing_force: N, a pulse that counts while a tripod is in the air.
        refractory_steps: steps after a touch's start in which no new touch starts (as the
            env's own touch cooldown, 15 steps = 0.3 s).
    """

    def __init__(
        self,
        force: float = 6.0,
        release: float = 3.0,
        confirm_steps: int = 2,
        settle_steps: int = 4,
        strong_factor: float = 2.5,
        swing_force: float = 40.0,
        refractory_steps: int = 15,
    ) -> None:
        if not 0.0 < release < force:
            raise ValueError(f"need 0 < release ({release!r}) < force ({force!r}) (N)")
        if confirm_steps < 1 or settle_steps < 1 or strong_factor < 1.0:
            raise ValueError("need confirm_steps >= 1, settle_steps >= 1 and strong_factor >= 1")
        self.force, self.release = float(force), float(release)
        self.confirm_steps, self.settle_steps = int(confirm_steps), int(settle_steps)
        self.strong = float(strong_factor) * self.force
        self.swing_force = float(swing_force)
        self.refractory_steps = int(refractory_steps)
        self.reset()

    def reset(self) -> None:
        """Forget the past (a new episode)."""
        self.active = False
        self._above = 0
        self._below = 0
        self._feet_down = 0
        self._since_touch = 10**9

    def update(self, obs: FloatArray) -> bool:
        """Feed one observation; True when a new touch event is confirmed at this step."""
        feet_down = bool(obs[OBSERVATION_SLICES["gait_phase"]][0] > 0.5)
        self._feet_down = self._feet_down + 1 if feet_down else 0
        wrench = obs[OBSERVATION_SLICES["ft_wrench"]]
        force = float(np.linalg.norm(wrench[:3]))
        self._since_touch += 1
        if self.active:
            if feet_down:  # a swinging tripod's shake says nothing about the contact
                self._below = self._below + 1 if force < self.release else 0
                if self._below >= self.confirm_steps:
                    self.active, self._above = False, 0
            return False
        # While a tripod swings, only the backward push of a forward touch counts as a pulse.
        pulse = force > self.force if feet_down else float(wrench[2]) > self.force
        self._above = self._above + 1 if pulse else 0
        if not feet_down:
            touched = self._above >= self.confirm_steps or force > self.swing_force
        elif self._feet_down >= self.settle_steps:
            touched = self._above >= 1
        else:
            touched = self._above >= self.confirm_steps or force > self.strong
        touched = touched and self._since_touch >= self.refractory_steps
        if touched:
            self.active, self._below, self._since_touch = True, 0, 0
        return touched


def observed_tool_tip(obs: FloatArray, geometry: RobotGeometry = DEFAULT_GEOMETRY) -> FloatArray:
    """Tool tip Q in the odometry GCS from the observation's body pose (the robot knows its tool)."""
    rot = observed_rotation(obs)
    position = obs[OBSERVATION_SLICES["body_position"]]
    return np.asarray(position + rot @ geometry.tool_tip_rcs, dtype=np.float64)


def fit_plane_normal(points: FloatArray, min_spread: float = 0.01) -> FloatArray | None:
    """Unit normal of the plane through touch points (GCS), pointing at the robot (``+Z``).

    Three points give Eq. (9)'s cross product; more give the least-squares plane (the
    smallest principal axis of the centred points, which is the same plane for three).

    Args:
        points: shape (k, 3), k >= 3.
        min_spread: m; if the points lie within this of a line (second principal
            spread), the plane is undetermined.

    Returns:
        The normal, or None when fewer than three points or the points are (nearly) collinear.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] < 3 or pts.shape[1] != 3:
        return None
    centred = pts - pts.mean(axis=0)
    _, spread, vt = np.linalg.svd(centred, full_matrices=False)
    if spread[1] / math.sqrt(pts.shape[0]) < min_spread:
        return None
    normal = np.asarray(vt[2], dtype=np.float64)
    if normal[2] < 0.0:  # the normal pointing at the robot (RCS Z is back)
        normal = -normal
    return normal / np.linalg.norm(normal)


def angle_between_normals_deg(a: FloatArray, b: FloatArray) -> float:
    """Angle between two unsigned plane normals (deg)."""
    cos = abs(float(a @ b)) / (float(np.linalg.norm(a)) * float(np.linalg.norm(b)))
    return math.degrees(math.acos(min(1.0, cos)))
