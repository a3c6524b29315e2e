"""Phase 3 of the expert (Eqs 16-17): the handle search along the door, by touch.

:class:`HandleSearch` adds the search to :class:`~policies.expert_motion.ExpertMotion`: passes
right and left of the aligned start at the heights of ``search_lifts``, each a cycle of touching
the door, backing off into the door-lever gap and moving sideways until the lever's neck pulses
the tool; then down onto the lever and the handle position from Eq. (17).
"""

from __future__ import annotations

from collections.abc import Generator

import numpy as np
from numpy.typing import NDArray

from policies.expert_motion import ExpertMotion, SafeStop, Script

FloatArray = NDArray[np.float64]


class HandleSearch(ExpertMotion):
    """The handle search of :class:`~policies.expert.ExpertPolicy` (phase 3)."""

    def _locate_handle(self) -> Script:
        """Phase 3 (Eqs 16-17): cycles right, then left, until the handle is felt.

        A pass searches both directions from the aligned start raised by one of
        ``search_lifts``, out to ``search_range``; a far pass at the first lift searches on from
        ``search_range`` to ``search_range_far``, and an outer pass from there to
        ``search_range_outer``, each first on the side where the pass before ended.  After the
        first pass, the raised passes come next where a sweep met something with no lever
        below it (a high lever met side-on), and last otherwise.  Each pass runs only when the
        ones before found nothing, with the phase's timeout again.  A touch
        that meets nothing (the tool is past the wall's end) ends the search on that side, in
        this pass and the later ones; when both sides have ended so, ``door_lost``.
        """
        self._set_phase("locate_handle")
        right, up, forward = self._door_axes()
        self._search_cycles = 0  # search cycles (touch, back off, move sideways), for evaluation
        p = self.params
        lifts = p.search_lifts
        right_first, left_first = (1.0, -1.0), (-1.0, 1.0)
        lifted = [(lift, 0.0, p.search_range, right_first) for lift in lifts[1:]]
        wider = []
        reached, last_sides = p.search_range, right_first
        for reach in (p.search_range_far, p.search_range_outer):
            if reach > reached:
                # At the first lift, first on the side where the pass before ended.
                last_sides = left_first if last_sides == right_first else right_first
                wider.append((lifts[0], reached, reach, last_sides))
                reached = reach
        first = (lifts[0], 0.0, p.search_range, right_first)
        # (side, pass base) where the last sweep ended in the gap without a neck, or None
        self._gap_end: tuple[float, FloatArray] | None = None
        self._lost_sides: set[float] = set()  # sides where a touch met nothing (no door there)
        self._side_on_pulse = False  # a sweep met something with no lever below it
        # (side, distance along it from the pass's base) of the farthest such pulse
        self._side_on_at: tuple[float, float] | None = None
        if (yield from self._run_pass(0, first, right, up, forward)):
            return
        # A pulse with no lever below it is what a lever above the rod's reach gives (met
        # side-on): the raised passes next, out past that pulse and on its side first.  Without
        # one, the handle is farther away than the first pass reached, or high and farther: the
        # wider passes first, and the raised ones as soon as a wider pass meets such a pulse.
        self.estimates["side_on_pulse"] = self._side_on_pulse
        later = lifted + wider if self._side_on_pulse else wider + lifted
        k = 0
        while later:
            search = later.pop(0)
            k += 1
            self._phase_start = self.time
            if (yield from self._run_pass(k, self._toward_side_on(search), right, up, forward)):
                return
            if self._side_on_pulse:
                later = [s for s in later if s in lifted] + [s for s in later if s not in lifted]
        raise SafeStop("handle_not_found")

    def _toward_side_on(
        self, search: tuple[float, float, float, tuple[float, float]]
    ) -> tuple[float, float, float, tuple[float, float]]:
        """A raised pass from the start, reaching past the farthest side-on pulse, on its side first."""
        lift, start, reach, _ = search
        if self._side_on_at is None or lift == self.params.search_lifts[0] or start > 0.0:
            return search
        side, distance = self._side_on_at
        reach = min(max(reach, distance + self.params.search_step), self.params.search_range_outer)
        return lift, start, reach, (side, -side)

    def _run_pass(
        self,
        k: int,
        search: tuple[float, float, float, tuple[float, float]],
        right: FloatArray,
        up: FloatArray,
        forward: FloatArray,
    ) -> Generator[FloatArray, FloatArray, bool]:
        """Pass ``k`` (0-based): ``search`` is (lift, start, reach, sides); True once the handle is found."""
        lift, start, reach, sides = search
        self.estimates["search_passes"] = k + 1
        base = self.aligned_start + up * lift
        return (
            yield from self._search_pass(
                base, right, up, forward, start=start, reach=reach, sides=sides, far=start > 0.0
            )
        )

    def _search_pass(
        self,
        base: FloatArray,
        right: FloatArray,
        up: FloatArray,
        forward: FloatArray,
        *,
        start: float,
        reach: float,
        sides: tuple[float, float],
        far: bool,
    ) -> Generator[FloatArray, FloatArray, bool]:
        """One search from ``start`` to ``reach`` m either side of ``base``, ``sides`` (+1 right) in order.

        True once the handle is found (Eq. 17).  ``far``: the far pass, which goes on in the gap
        from where the pass before ended when that is its first side's start (at its own
        height).  Otherwise the tool leaves the gap (:meth:`_leave_gap`) before it moves along
        the door to this side's start: a move along the door inside the gap would meet the neck
        of a handle that the sweeps passed in front of.
        """
        p = self.params
        for k, side in enumerate(sides):
            if side in self._lost_sides:
                continue
            gap_end = self._gap_end
            if far and k == 0 and gap_end is not None and gap_end[0] == side:
                # The pass before ended in the gap at this side's start: go on from there, moved
                # straight to this pass's height (leaving the gap is what caught the rod).
                yield from self._move_to(self.position + (base - gap_end[1]))
            else:
                yield from self._leave_gap(base, right, forward)
                # To the pass's start on this side at the start of each direction.
                yield from self._move_to(base + side * right * start)
            self._gap_end = None
            travelled = start
            previous_touch: FloatArray | None = None  # the previous cycle's door-face touch
            front_slides = 0
            while travelled < reach:
                self._search_cycles += 1
                self.estimates["search_cycles"] = self._search_cycles
                # 4a: touch the door, back off into the gap between door and lever.
                hit = yield from self._touch_door(forward)
                if (
                    hit is not None
                    and front_slides < p.lever_front_retries
                    and self._touch_stands_off(hit, previous_touch)
                ):
                    # The touch met a lever's front, not the door: a sweep from here would pass in
                    # front of the lever and miss its neck.  Back off, slide back past the lever's
                    # tip and take the cycle again there, so that the sweep passes behind the lever.
                    front_slides += 1
                    self.estimates["lever_front_touches"] = self.estimates.get("lever_front_touches", 0) + 1
                    yield from self._move_to(hit - forward * p.gap_backoff)
                    yield from self._move_to(self.position - side * right * p.lever_front_slide)
                    travelled -= p.lever_front_slide
                    previous_touch = None
                    continue
                if hit is None:
                    # Past the end of what the tool can touch on this side (the wall's end, or an
                    # opening): this side is searched out, for the later passes too.
                    self._lost_sides.add(side)
                    self.estimates["door_lost_sides"] = len(self._lost_sides)
                    if len(self._lost_sides) == 2:
                        raise SafeStop("door_lost")
                    yield from self._move_to(
                        self.position + forward * float((base - self.position) @ forward)
                    )
                    break
                e_prime = hit
                gap_pos = hit - forward * p.gap_backoff
                yield from self._move_to(gap_pos)
                # 4b: sideways up to one search step; a pulse on X_R is the lever's neck.
                step = min(p.search_step, reach - travelled)
                neck = yield from self._guarded(
                    side * right, step, self._pulse(0, -side), speed=p.search_speed
                )
                if neck is None:
                    travelled += step
                    previous_touch = e_prime
                    continue
                beside_neck = float((neck - e_prime) @ (side * right)) < p.rose_clearance
                if beside_neck and previous_touch is not None:
                    # The neck was felt right beside this cycle's door touch, which may then have
                    # met the handle's rose: Eq. (17) takes the face depth from the previous cycle's
                    # touch instead (measurements: docs/expert_parameters.md, `rose_clearance`).
                    e_prime = previous_touch
                    self.estimates["face_touch_from_previous_cycle"] = True
                # 4c/4d: back by less than a lever length, then down onto the lever.
                f_pos = neck
                yield from self._move_to(f_pos - side * right * p.lever_backoff)
                yield from self._legs_follow()  # the feet re-centre before the handle work
                g_prime = self.position
                lever = yield from self._guarded(-up, p.drop_max, self._pulse(1, 1.0))
                if lever is None:
                    yield from self._move_to(g_prime)
                    # The lever may point the way the sweep went (a start beyond the handle).
                    if (yield from self._neck_from_beyond(base, side, f_pos, right, up, forward)):
                        return True
                    self._side_on_pulse = True
                    distance = float((f_pos - base) @ (side * right))
                    if self._side_on_at is None or distance > self._side_on_at[1]:
                        self._side_on_at = (side, distance)
                    yield from self._leave_gap(base, right, forward)
                    break  # "the handle is not in this direction"
                self._handle_found(side, e_prime, f_pos, lever, right, up)
                self._check_handle_height()
                return True
            else:  # the sweep reached ``reach`` without a neck: the tool is in the gap there
                self._gap_end = (side, base)
        return False

    def _neck_from_beyond(
        self,
        base: FloatArray,
        side: float,
        f_pos: FloatArray,
        right: FloatArray,
        up: FloatArray,
        forward: FloatArray,
    ) -> Generator[FloatArray, FloatArray, bool]:
        """After a neck with no lever below the back-off: look for the lever past the neck.

        A sweep that meets the neck from the side its lever does not point to (the robot started
        beyond the handle) drops beside the neck onto nothing.  The tool leaves the gap, moves in
        front of the lever past its tip (``lever_front_slide`` beyond the neck), touches the door
        there and sweeps back; a neck met so has its lever on the near side, and the drop onto it
        gives Eq. (17) its three contacts as usual.  True once the handle is found; False (the
        tool out of the gap) where that finds no neck and lever, as a lever above the rod's reach
        gives.
        """
        p = self.params
        self.estimates["neck_from_beyond_tries"] = self.estimates.get("neck_from_beyond_tries", 0) + 1
        yield from self._leave_gap(base, right, forward)
        past = f_pos + side * right * p.lever_front_slide
        yield from self._move_to(past + forward * float((self.position - past) @ forward))
        hit = yield from self._touch_door(forward)
        if hit is None or self._touch_stands_off(hit, None):
            yield from self._leave_gap(base, right, forward)
            return False
        yield from self._move_to(hit - forward * p.gap_backoff)
        neck = yield from self._guarded(
            -side * right, p.lever_front_slide + 0.05, self._pulse(0, side), speed=p.search_speed
        )
        if neck is None:
            yield from self._leave_gap(base, right, forward)
            return False
        yield from self._move_to(neck + side * right * p.lever_backoff)
        yield from self._legs_follow()
        g_prime = self.position
        lever = yield from self._guarded(-up, p.drop_max, self._pulse(1, 1.0))
        if lever is None:
            yield from self._move_to(g_prime)
            yield from self._leave_gap(base, right, forward)
            return False
        self.estimates["neck_from_beyond"] = True
        self._handle_found(-side, hit, neck, lever, right, up)
        self._check_handle_height()
        return True

    def _touch_door(self, forward: FloatArray) -> Generator[FloatArray, FloatArray, FloatArray | None]:
        """A guarded move to the door (fast up to 2 cm short of the plane estimate): the touch, or None."""
        gap = self._plane_distance(self.tool_tip()) - self.params.rod_radius
        return (
            yield from self._guarded(forward, gap + 0.05, self._pulse(2, 1.0), fast_for=max(0.0, gap - 0.02))
        )

    def _leave_gap(self, base: FloatArray, right: FloatArray, forward: FloatArray) -> Script:
        """Back out of the door-lever gap, straight away from the door, to ``base``'s standoff.

        Where a sweep ended in the gap without a neck (``_gap_end``), the tool first slides back
        along the door by ``gap_exit_slide``, clear of a lever whose tip may lie over it.
        """
        p = self.params
        if self._gap_end is not None:
            yield from self._move_to(self.position - self._gap_end[0] * right * p.gap_exit_slide)
        back = float((base - self.position) @ forward)  # < 0: base stands farther off the door
        if back < -p.position_tolerance:
            yield from self._move_to(self.position + forward * back)

    def _touch_stands_off(self, hit: FloatArray, previous_touch: FloatArray | None) -> bool:
        """The touch at ``hit`` stopped ``lever_front_standoff`` or more short of the door.

        Short of the previous cycle's door touch where there is one (the plane estimate's yaw
        error grows with the distance along the door, the door between two touches is flat),
        else of the estimated door plane.
        """
        p = self.params
        if previous_touch is not None:
            short = self._plane_distance(hit) - self._plane_distance(previous_touch)
        else:
            short = self._plane_distance(self.tool_tip()) - p.rod_radius
        return short >= p.lever_front_standoff

    def _handle_found(
        self,
        side: float,
        e_prime: FloatArray,
        f_pos: FloatArray,
        g_pos: FloatArray,
        right: FloatArray,
        up: FloatArray,
    ) -> None:
        """Eq. (17) with the rod, neck and lever radii (docs/paper.md, decision 6)."""
        p = self.params
        rot = self.door_rot
        tip_f = f_pos + rot @ self.geometry.tool_tip_rcs
        tip_g = g_pos + rot @ self.geometry.tool_tip_rcs
        tip_e = e_prime + rot @ self.geometry.tool_tip_rcs
        lateral = float(tip_f @ right) + side * (p.rod_radius + p.handle_neck_radius)
        rod_axis_height = float(tip_g @ up) + self.geometry.tool_drop
        height = rod_axis_height - p.rod_radius - p.handle_lever_radius
        plane = tip_e - self.door_normal * p.rod_radius
        origin = plane + right * (lateral - float(plane @ right)) + up * (height - float(plane @ up))
        self.handle_side = side
        self.handle_origin = origin
        self.lever_contact = tip_g
        self.estimates.update(handle_origin=origin.copy(), handle_side="right" if side > 0 else "left")

    def _check_handle_height(self) -> None:
        """Reject a handle estimate outside ``handle_band`` (height above the floor, gravity's up).

        The odometry frame is the start pose, standing level at the home height, so the floor
        is ``home_body_height`` below its origin.

        Raises:
            SafeStop: ``handle_not_found``.
        """
        height = float(self.handle_origin[1]) + self.geometry.home_body_height
        self.estimates["handle_height"] = height
        low, high = self.params.handle_band
        if not low <= height <= high:
            raise SafeStop("handle_not_found")
