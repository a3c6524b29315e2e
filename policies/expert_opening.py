"""Phases 4-5 of the expert: open the door (Eq. 18), or tell a pull door, and walk through (Eqs 19-21).

:class:`DoorOpening` adds them to :class:`~policies.expert_motion.ExpertMotion`: the turn along the
lever's arc to its end stop, the push (a stall on a stop is ``door_blocked``, or, after a short
travel, a pull door), the pull along the leaf's arc, and the walk-through with the tool kept on
the opening leaf.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import NDArray

from policies.expert_motion import ExpertMotion, SafeStop, Script

FloatArray = NDArray[np.float64]


def _spring_force(arc_forces: list[tuple[float, float]], turned: float) -> float:
    """Median in-plane force (N) over the second half of an arc turned so far (0 before any step)."""
    second_half = [force for angle, force in arc_forces if angle >= 0.5 * turned]
    return float(np.median(second_half)) if second_half else 0.0


class DoorOpening(ExpertMotion):
    """The opening and the walk-through of :class:`~policies.expert.ExpertPolicy` (phases 4-5)."""

    def _open_door(self) -> Script:
        """Phase 4 (Eq. 18): turn the handle down to its stop, then push the door."""
        self._set_phase("open_door")
        p = self.params
        right, up, forward = self._door_axes()
        side = self.handle_side
        # The horizontal rod's axis touches the lever top at radius r from the handle axis.
        axis_point = self.handle_origin + self.door_normal * float(
            (self.lever_contact - self.handle_origin) @ self.door_normal
        )
        rod_axis = self.lever_contact + up * self.geometry.tool_drop
        radial = rod_axis - axis_point
        radius = float(np.linalg.norm(radial))
        psi0 = float(np.arctan2(radial @ up, -side * (radial @ right)))
        psi = psi0
        tip_offset = rod_axis - self.position  # body -> rod axis at the contact (fixed while turning)
        arc_forces: list[tuple[float, float]] = []  # (turned angle, in-plane force) step by step
        while True:
            self._check_timeout()
            # The lever's reaction tilts with it: judge the end stop on the in-plane force.
            in_plane = float(np.hypot(self.wrench[0], self.wrench[1]))
            if in_plane > p.end_stop_force:
                break
            arc_forces.append((psi0 - psi, in_plane))
            if psi0 - psi >= p.turn_min_angle:  # from here on a lever's spring must push back
                spring = _spring_force(arc_forces, psi0 - psi)
                if spring < p.turn_spring_force:
                    self.estimates["turn_spring_force"] = spring
                    raise SafeStop("handle_not_turned")
            if psi0 - psi > p.turn_max_angle:  # psi decreases as the lever turns down
                raise SafeStop("handle_end_not_felt")
            # The arc of Eq. (18): the contact point circles the handle axis, going down.
            target_rod = axis_point + (radius - p.press_depth) * (
                -side * np.cos(psi) * right + np.sin(psi) * up
            )
            target_body = target_rod - tip_offset
            reached = np.linalg.norm(target_body - self.position) < 0.004
            if reached:
                psi -= p.turn_speed * self.step_dt / max(radius, 1e-3)
            yield self._servo(target_body, p.travel_speed)
        self.estimates["handle_turn_deg"] = float(np.rad2deg(psi0 - psi))
        self._confirm_turn(psi0 - psi, arc_forces)
        # Push the door with the handle held down (the rod keeps pressing the lever).
        start = self.position
        press = start - up * p.press_depth
        stalled_steps = 0
        push_peak = 0.0
        hold_forces: list[float] = []
        while float((self.position - start) @ forward) < p.push_distance:
            self._check_timeout()
            hold_forces.append(float(np.hypot(self.wrench[0], self.wrench[1])))
            push_peak = max(push_peak, float(self.wrench[2]))
            self.estimates["push_peak_force"] = push_peak
            if self.wrench[2] > p.blocked_force:
                stalled_steps += 1
                if stalled_steps >= 3:  # three steps in a row: not a transient
                    travel = float((self.position - start) @ forward)
                    self.estimates["push_stall_travel"] = travel
                    if not (p.pull_doors and travel < p.pull_detect_travel):
                        raise SafeStop("door_blocked")
                    # No give at all with the handle turned: a door stop, perhaps. Pull instead.
                    yield from self._pull_door(press)
            else:
                stalled_steps = 0
            offset = self.position - press
            perpendicular = offset - (offset @ forward) * forward
            yield self._action(p.touch_speed * forward - p.position_gain * perpendicular)
        hold = float(np.median(hold_forces)) if hold_forces else 0.0
        self.estimates["push_hold_force"] = hold
        if hold < p.push_hold_force:
            raise SafeStop("door_blocked")
        self.push_end = self.position

    def _pull_door(self, press: FloatArray) -> Script:
        """Pull door: with the lever held down, pull the handle along its arc about the hinge axis.

        The handle's point circles the estimated hinge axis, ``R = pull_hinge_radius`` from it on
        the side away from the handle: with ``u`` the door's in-plane direction from hinge to
        handle and ``n`` the door normal toward the robot, the point at opening angle ``theta`` is
        ``hinge + R (cos(theta) u + sin(theta) n)``, and the body keeps its offset from it (the
        rod in the door-lever gap, pressed down on the lever).  ``theta`` advances at
        ``pull_speed / R`` while the body keeps up; a pull force above ``pull_blocked_force`` for
        three steps in a row is a door that gives neither way (``door_blocked``).

        A leaf that follows to ``pull_gap_angle`` is a pull door (``estimates["opening"]``), and
        the expert stops there (``pull_door_cannot_pass``): the walk around the opening leaf is not
        part of it yet (``docs/pull_doors.md``).

        Raises:
            SafeStop: ``door_blocked`` (no give either way) or ``pull_door_cannot_pass``.
        """
        self._set_phase("pull_door")
        p = self.params
        right, _, forward = self._door_axes()
        toward_robot = -forward
        u = self.handle_side * right  # hinge -> handle, in the door plane
        radius = p.pull_hinge_radius
        hinge = self.handle_origin - radius * u
        offset = press - self.handle_origin  # body relative to the handle point, held
        theta = 0.0
        pulled_steps = 0
        while theta < p.pull_gap_angle:
            self._check_timeout()
            if -self.wrench[2] > p.pull_blocked_force:
                pulled_steps += 1
                if pulled_steps >= 3:
                    self.estimates["pull_blocked_force"] = float(-self.wrench[2])
                    raise SafeStop("door_blocked")
            else:
                pulled_steps = 0
            point = hinge + radius * (np.cos(theta) * u + np.sin(theta) * toward_robot)
            target = point + offset
            if np.linalg.norm(target - self.position) < 0.004:
                theta += p.pull_speed * self.step_dt / radius
            yield self._servo(target, p.travel_speed)
        self.estimates["opening"] = "pull"
        self.estimates["pull_angle_deg"] = float(np.rad2deg(theta))
        raise SafeStop("pull_door_cannot_pass")

    def _confirm_turn(self, turned: float, arc_forces: list[tuple[float, float]]) -> None:
        """Believe the end stop only after an arc that felt like a lever turning (see ExpertParams).

        Raises:
            SafeStop: ``door_blocked`` (the handle would not turn) or ``handle_not_turned`` (no
                spring pushed back: the tool was not on a lever).
        """
        p = self.params
        if turned < p.turn_min_angle:
            raise SafeStop("door_blocked")
        spring = _spring_force(arc_forces, turned)
        self.estimates["turn_spring_force"] = spring
        if spring < p.turn_spring_force:
            raise SafeStop("handle_not_turned")

    def _walk_through(self) -> Script:
        """Phase 5 (Eqs 19-21): release the handle, line up with the door, walk through."""
        self._set_phase("walk_through")
        p = self.params
        right, up, forward = self._door_axes()
        side = self.handle_side
        self._yield_log: deque[tuple[float, float]] = deque()  # (time, body along ``forward``)
        hold = forward * p.door_hold_speed
        # Walk with the vertical rod's tip above the lever, so the tool sliding along the opening
        # leaf cannot catch the handle near the free edge.
        tip_above_body = float(self.rotation @ self.geometry.tool_tip_rcs @ up)
        lever_top = float(self.handle_origin @ up) + p.handle_lever_radius
        home_height = lever_top + p.rod_radius + p.walk_tool_clearance - tip_above_body
        # Not higher than the legs walk well: over a high handle the clearance shrinks instead.
        self.estimates["walk_lift_wanted"] = float(home_height)
        home_height = min(home_height, p.max_walk_lift)
        # Eq. (19): up over the handle, keeping the tool pressed on the door; at least to the
        # walking height, so the walk needs no rise while the tool slides on the leaf (a rise
        # against the leaf makes friction pulses that fire the touch reflex step after step).
        rise = max(p.release_height, home_height - float(self.position @ up))
        target = self.position + up * rise
        yield from self._creep_to(target, hold)
        # Eq. (20): sideways until the robot's handle-side edge lines up with the handle, here
        # `walk_inset` beyond it for room on the hinge side.
        width = self.geometry.robot_width
        lateral_target = float(self.handle_origin @ right) - side * (width / 2.0 - p.walk_inset)
        target = self.position + right * (lateral_target - float(self.position @ right))
        yield from self._creep_to(target, hold)
        # Eq. (21): forward by foot-to-door + l_R (+ margin), back to the home height on the way.
        rear_foot = self.position + self.rotation @ self.geometry.home_feet_rcs[3]  # foot 4
        distance = self._plane_distance(rear_foot) + self.geometry.robot_length + p.walk_margin
        start = self.position
        while float((self.position - start) @ forward) < distance:
            self._check_timeout()
            self._check_door_yields(forward)
            offset = self.position - start
            lateral = offset - (offset @ forward) * forward
            lateral = lateral - (lateral @ up) * up  # keep the line sideways...
            height_error = home_height - float(self.position @ up)  # ...and rise over the handle
            velocity = (
                p.walk_speed * forward - p.position_gain * lateral + p.position_gain * height_error * up
            )
            yield self._action(velocity)
        yield from self._hold(10)

    def _check_door_yields(self, forward: FloatArray) -> None:
        """Stop (``door_too_heavy``) where the body advanced under ``door_yield_distance`` in a window."""
        p = self.params
        log = self._yield_log
        log.append((self.time, float(self.position @ forward)))
        window_start = self.time - p.door_yield_time
        # Keep the latest sample at or before the window's start first.
        while len(log) > 1 and log[1][0] <= window_start:
            log.popleft()
        if log[0][0] <= window_start and log[-1][1] - log[0][1] < p.door_yield_distance:
            raise SafeStop("door_too_heavy")

    def _creep_to(self, target: FloatArray, hold: FloatArray) -> Script:
        """Free move in the door plane while creeping forward to keep the tool on the door."""
        p = self.params
        forward = -self.door_normal
        while True:
            error = target - self.position
            error_in_plane = error - (error @ forward) * forward
            if np.linalg.norm(error_in_plane) < p.position_tolerance * 2:
                return
            self._check_timeout()
            self._check_door_yields(forward)
            velocity = p.position_gain * error_in_plane
            speed = np.linalg.norm(velocity)
            if speed > p.door_side_speed:
                velocity *= p.door_side_speed / speed
            yield self._action(velocity + hold)
