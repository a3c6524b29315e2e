"""The expert's shared state, what it reads from its sensors and the moves it is made of.

:class:`ExpertMotion` is the base of :class:`~policies.expert.ExpertPolicy`: the observation
helpers (the tared wrench, the odometry pose, the gait's feet), the motion primitives that yield
actions (free and guarded moves, holds, the legs following) and the sensor tare.  The phases
are written on top of it: the door search and alignment in ``policies/expert.py``, the handle
search in ``policies/expert_handle_search.py``, the opening and the walk-through in
``policies/expert_opening.py``.  All positions are in the robot's odometry frame (the paper's GCS).
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexdoor_env.body_control import MassDamperParams
from hexdoor_env.door_env import OBSERVATION_SLICES, observed_rotation
from hexdoor_env.frames import rotation_vector
from hexdoor_env.ft_sensor import tare_statistics
from hexdoor_env.geometry import RobotGeometry
from policies.expert_params import ExpertParams

FloatArray = NDArray[np.float64]
Script = Generator[FloatArray, FloatArray, Any]


class SafeStop(Exception):
    """Raised inside the script to end the task with a safe stop (``reason`` is the outcome)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class ExpertMotion:
    """Shared state, sensing and motion primitives of :class:`~policies.expert.ExpertPolicy`."""

    params: ExpertParams
    geometry: RobotGeometry
    mass_damper: MassDamperParams
    step_dt: float
    phase: str
    phase_log: list[tuple[float, str]]
    estimates: dict[str, Any]
    time: float
    touch_threshold: float
    _phase_start: float
    _ft_bias: FloatArray
    _obs: FloatArray
    _steps_since_landing: int
    _guard_count: int
    # What the phases learn and hand on (odometry GCS).
    origin: FloatArray
    rot_o: FloatArray
    door_normal: FloatArray
    door_point: FloatArray
    door_rot: FloatArray
    aligned_start: FloatArray
    handle_origin: FloatArray
    handle_side: float
    lever_contact: FloatArray

    # -- observation helpers --------------------------------------------------
    @property
    def wrench(self) -> FloatArray:
        """Observed wrench of the environment on the tool (RCS), less the bias measured at the tare."""
        return self._obs[OBSERVATION_SLICES["ft_wrench"]] - self._ft_bias

    @property
    def position(self) -> FloatArray:
        """Estimated body position (odometry GCS)."""
        return self._obs[OBSERVATION_SLICES["body_position"]].copy()

    @property
    def rotation(self) -> FloatArray:
        """Estimated body orientation ``^G_R R``."""
        return observed_rotation(self._obs)

    @property
    def _feet_settled(self) -> bool:
        """All feet have stood ``settled_steps`` steps: a swing's jolt has died away, a pulse is a touch."""
        return self._steps_since_landing >= self.params.settled_steps

    @property
    def all_feet_down(self) -> bool:
        """True while no tripod is in the air."""
        return bool(self._obs[OBSERVATION_SLICES["gait_phase"]][0] > 0.5)

    def tool_tip(self) -> FloatArray:
        """Tool end point Q in the odometry GCS (the robot knows its own tool)."""
        return self.position + self.rotation @ self.geometry.tool_tip_rcs

    # -- motion primitives (each yields actions) ---------------------------------
    def _action(self, velocity: FloatArray, omega: FloatArray | None = None) -> FloatArray:
        """Virtual wrench (normalised, RCS) that drives the body at ``velocity`` (GCS)."""
        rot = self.rotation
        md = self.mass_damper
        action = np.zeros(6)
        action[:3] = rot.T @ velocity / md.max_speed
        if omega is not None:
            action[3:] = rot.T @ omega / md.max_turn_rate
        return action

    def _check_timeout(self) -> None:
        limit = self.params.phase_timeout.get(self.phase)
        if limit is not None and self.time - self._phase_start > limit:
            raise SafeStop(f"{self.phase}_timeout")

    def _check_guard(self) -> None:
        """A free or guarded move that meets ``guard_force`` for ``guard_steps`` steps stops safely."""
        over = float(np.linalg.norm(self.wrench[:3])) > self.params.guard_force
        self._guard_count = self._guard_count + 1 if over else 0
        if self._guard_count >= self.params.guard_steps:
            raise SafeStop("unexpected_contact")

    def _servo(self, target: FloatArray, speed: float, target_rot: FloatArray | None = None) -> FloatArray:
        p = self.params
        error = target - self.position
        velocity = p.position_gain * error
        norm = np.linalg.norm(velocity)
        if norm > speed:
            velocity *= speed / norm
        omega = None
        if target_rot is not None:
            rel = target_rot @ self.rotation.T
            omega = p.rotation_gain * rotation_vector(rel)
            w = np.linalg.norm(omega)
            if w > p.turn_rate:
                omega *= p.turn_rate / w
        return self._action(velocity, omega)

    def _move_to(
        self, target: FloatArray, *, speed: float | None = None, target_rot: FloatArray | None = None
    ) -> Script:
        """Free move to a body position (and orientation) in the GCS."""
        p = self.params
        speed = speed or p.travel_speed
        while True:
            pos_ok = np.linalg.norm(target - self.position) < p.position_tolerance
            rot_ok = target_rot is None or np.linalg.norm(rotation_vector(target_rot @ self.rotation.T)) < (
                p.rotation_tolerance
            )
            if pos_ok and rot_ok:
                return
            self._check_timeout()
            self._check_guard()
            yield self._servo(target, speed, target_rot)

    def _hold(self, steps: int, target: FloatArray | None = None) -> Script:
        target = self.position if target is None else target
        for _ in range(steps):
            yield self._servo(target, self.params.travel_speed)

    def _guarded(
        self,
        direction: FloatArray,
        max_distance: float,
        touched: Callable[[FloatArray], bool],
        *,
        speed: float | None = None,
        bias: FloatArray | None = None,
        fast_for: float = 0.0,
    ) -> Generator[FloatArray, FloatArray, FloatArray | None]:
        """Move along ``direction`` (GCS unit vector) until ``touched(wrench)`` or ``max_distance``.

        The body is held on the line through the start point (a P loop on the
        perpendicular error).  The first ``fast_for`` metres, where no contact is
        expected, go at ``travel_speed``.  Returns the body position at the touch, or None.
        A pulse is believed at once when all six feet have stood for ``settled_steps``
        steps or when it crosses the threshold scaled by ``strong_pulse_scale``.  A weaker
        pulse that lasts ``weak_pulse_steps`` steps while a tripod swings (or has just
        landed) is confirmed first: the body holds until the feet have stood (at most
        ``confirm_steps``), and the move goes on if the pulse has gone.
        """
        p = self.params
        speed = speed or p.touch_speed
        start = self.position
        direction = direction / np.linalg.norm(direction)
        pulses = 0
        while True:
            # A pulse counts at once when all feet have stood for a while; otherwise it must last
            # weak_pulse_steps or be strong: a tripod landing jolts the tool for a step or two.
            # Reacting at the first step matters: a latched door gives ~1 mm (the bolt's play) and
            # then stops hard, so a late reaction meets the latch at full approach speed.
            self._check_guard()
            stable = self._feet_settled
            pulses = pulses + 1 if touched(self.wrench) else 0
            if (stable and pulses >= 1) or touched(self.wrench * p.strong_pulse_scale):
                return self.position
            if pulses >= p.weak_pulse_steps:
                # A lasting weak pulse with a tripod in the air or just down: a real contact,
                # or the jolt of a swing (seen: 4-5 N on X_R for two steps, a false lever neck).
                # Hold the body until the feet have stood for a while, and believe only a pulse
                # that is still there; a real contact stays pressed while the body holds.
                hit = self.position
                for _ in range(p.confirm_steps):
                    if self._feet_settled:
                        break
                    yield self._servo(hit, speed)
                if touched(self.wrench):
                    return hit
                pulses = 0
            travelled = float((self.position - start) @ direction)
            if travelled >= max_distance:
                return None
            self._check_timeout()
            offset = self.position - start
            perpendicular = offset - (offset @ direction) * direction
            along = (
                speed
                if travelled >= fast_for
                else min(p.travel_speed, max(speed, p.fast_slowdown_gain * (fast_for - travelled)))
            )
            if self._steps_since_landing < p.swing_slow_steps:
                # With a tripod in the air (or just down) the approach slows to swing_speed.
                along = min(along, p.swing_speed)
            velocity = along * direction - p.position_gain * perpendicular
            if bias is not None:
                velocity = velocity + bias
            yield self._action(velocity)

    def _legs_follow(self, max_steps: int = 150) -> Script:
        """Stand still until the gait has re-centred the feet under the body (Fig. 4's "legs follow")."""
        target = self.position
        settled = 0
        for _ in range(max_steps):
            offsets = self._obs[OBSERVATION_SLICES["foot_offsets"]]
            settled = settled + 1 if self.all_feet_down and np.max(offsets) < 0.025 else 0
            if settled >= 5:
                return
            yield self._servo(target, self.params.travel_speed)

    def _pulse(self, axis: int, sign: float) -> Callable[[FloatArray], bool]:
        """Predicate: the wrench component ``axis`` times ``sign`` exceeds the touch force."""
        threshold = self.touch_threshold
        return lambda wrench: bool(sign * wrench[axis] > threshold)

    # -- phases' bookkeeping ---------------------------------------------------
    def _set_phase(self, phase: str) -> None:
        self.phase = phase
        self._phase_start = self.time
        self.phase_log.append((round(self.time, 6), phase))

    def _tare(self) -> Script:
        """Hold still and measure the F/T sensor in free air: its bias and its noise.

        The real robot tares its sensor before a task; here the mean reading of
        ``tare_steps`` steps (``noisy_tare_steps`` when the noise sets the threshold) is the
        bias (subtracted from every later reading) and the
        largest per-axis force std sets the pulse threshold to
        ``max(touch_force, noise_sigmas * std)``, so a noisy sensor does not fire false touches.
        """
        p = self.params
        readings: list[FloatArray] = []

        def measure() -> bool:
            """Bias and threshold from the readings so far; True if the noise sets the threshold."""
            if len(readings) < 2:
                return False
            self._ft_bias, noise = tare_statistics(readings)
            self.touch_threshold = max(p.touch_force, p.noise_sigmas * noise)
            return p.noise_sigmas * noise > p.touch_force

        def read_until(count: int) -> Script:
            """Hold still until ``count`` readings are in."""
            while len(readings) < count:
                readings.append(self._obs[OBSERVATION_SLICES["ft_wrench"]].copy())
                yield np.zeros(6)

        yield from read_until(p.tare_steps)
        if measure():
            # A noisy sensor: its threshold is only as good as the std estimate, so tare longer.
            yield from read_until(p.noisy_tare_steps)
            measure()
        self.estimates.update(
            ft_bias=self._ft_bias.copy(), touch_threshold=self.touch_threshold, tare_steps=len(readings)
        )

    def _door_axes(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Right, up and forward (into the door) of the aligned robot, in the GCS."""
        return self.door_rot[:, 0].copy(), self.door_rot[:, 1].copy(), -self.door_normal

    def _plane_distance(self, point: FloatArray) -> float:
        return float((point - self.door_point) @ self.door_normal)
