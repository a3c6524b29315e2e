"""The expert's parameters: every threshold, distance and speed the paper leaves open.

:class:`ExpertParams` is what :class:`policies.expert.ExpertPolicy` reads; ``docs/expert_parameters.md``
holds the experiments behind each value.  Its checks run on construction (a value outside its range
is a ``ValueError`` naming the field and the range); :func:`check_speeds` checks the speeds against
the body's top speed, which only the policy's mass-damper knows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hexdoor_env.geometry import DEFAULT_GEOMETRY

WALK_INSET_MAX = 0.06  # m, largest ExpertParams.walk_inset


@dataclass(frozen=True)
class ExpertParams:
    """Every threshold, distance and speed the paper leaves open (SI units).

    Forces are components of the observed wrench (the environment on the tool, RCS).  Why each
    value, with the measurements that chose it: ``docs/expert_parameters.md``.
    """

    # Each value's reason and the measurements behind it: docs/expert_parameters.md.
    travel_speed: float = 0.08  # m/s, free moves (a full-scale action moves the body at 0.10 m/s)
    # m/s, guarded moves towards a contact (touches B and C, the door touches of the handle search,
    # the drop onto the lever, the opening push): slow enough that a latched or locked leaf stops it
    # below the force limit.
    touch_speed: float = 0.03
    first_touch_speed: float = 0.04  # m/s, touch A of locate-door, where the door distance is unknown
    turn_rate: float = 0.20  # rad/s, body rotation while aligning
    position_gain: float = 3.0  # 1/s, P gain of the position loop
    rotation_gain: float = 2.0  # 1/s, P gain of the orientation loop
    position_tolerance: float = 0.004  # m, a free move has arrived
    rotation_tolerance: float = 0.004  # rad
    # N, a force pulse against the motion (paper: "force pulse"), below the latch's bolt play.
    touch_force: float = 3.5
    tare_steps: int = 10  # steps held still at the start: the F/T bias and noise are measured
    noisy_tare_steps: int = 50  # steps the tare goes on to when the measured noise sets the threshold
    noise_sigmas: float = 5.0  # the pulse threshold is at least this many measured noise stds
    # m/s, most speed of a guarded move while a tripod is in the air or has just landed (0: stop
    # and wait); the default (= travel_speed) does not slow down.
    swing_speed: float = 0.08
    confirm_steps: int = 60  # most steps a weak pulse felt mid-swing is held for, to confirm it
    # The pulse rule of every guarded move: a pulse counts at once only with all feet stood
    # ``settled_steps`` steps, or when the wrench scaled by ``strong_pulse_scale`` already crosses
    # the threshold; a weaker one must last ``weak_pulse_steps`` steps and be confirmed standing.
    settled_steps: int = 4
    strong_pulse_scale: float = 0.4
    weak_pulse_steps: int = 2
    # Steps after a landing during which a guarded approach slows to ``swing_speed``.
    swing_slow_steps: int = 3
    # 1/s, how fast the ``fast_for`` stretch of a guarded move slows to its speed before it ends.
    fast_slowdown_gain: float = 2.0
    first_touch_max: float = 1.5  # m, give up finding the door after this forward travel
    # |F| above ``guard_force`` for ``guard_steps`` steps in a row ends a free or guarded move with
    # a safe stop (unexpected_contact): a contact the move does not expect or its pulse axis does
    # not see.
    guard_force: float = 120.0  # N
    guard_steps: int = 5
    backoff_lateral: float = 0.15  # m, O' is this far left of A (and as far back: Eq. 8)
    touch_raise: float = 0.10  # m, body raised for touches A, B: the rod clears the lever band
    backoff_down: float = 0.20  # m, O'' is this far below B (and as far back): rod under the band
    # deg, the most door pitch Eqs (9)-(13) may give; more is taken for a touch on a lever and the
    # door is taken as plumb.
    max_door_pitch_deg: float = 5.0
    align_tool_clearance: float = 0.10  # m, tool tip to door plane after aligning
    gap_backoff: float = 0.02  # m, back-off after touching the door: rod centre ~3 cm off the face
    search_step: float = 0.25  # m, longest sideways move of one search cycle (tool workspace)
    search_speed: float = 0.08  # m/s, sideways guarded move in the door-lever gap
    search_range: float = 0.85  # m, sideways search limit from the aligned start in each direction
    # m, the body's lift above the aligned start for each search pass; a pass runs only when the
    # ones before found nothing (4.5 cm up, the rod spans 1.005-1.105 m).
    search_lifts: tuple[float, ...] = (0.0, 0.045)
    # m, the reach of a far pass at the first lift, run last, when every pass to ``search_range``
    # found nothing: from ``search_range`` out to this, on each side (none at or below it).
    search_range_far: float = 1.35
    # m, the reach of an outer pass after the far pass: from ``search_range_far`` out to this, on
    # each side; with the robot up to 1.5 m off the centre of a door up to 2.0 m wide (the
    # scenario's ranges), the handle lies within about 2.45 m along the door.
    search_range_outer: float = 2.5
    # m, before the far pass leaves the door-lever gap where a sweep ended without a neck, the tool
    # slides back along the door this far, clear of a lever whose tip may lie over it.
    gap_exit_slide: float = 0.16
    lever_backoff: float = 0.05  # m, FG': back from the neck contact, shorter than a lever
    # m, a search touch that stops this far or more short of the estimated door plane met
    # something standing off the door (a lever's front: 5-7 cm; the rose stands 8 mm proud).
    lever_front_standoff: float = 0.035
    # m, the tool then backs off and slides back along the door this far, past the tip of the
    # longest lever the scenario accepts (0.15 m), and takes the cycle again from there.
    lever_front_slide: float = 0.18
    lever_front_retries: int = 2  # the most such slides on one side of one pass
    # m, downward search depth before "no handle here": onto the lever top of the lowest handle
    # the scenario accepts.
    drop_max: float = 0.11
    rod_radius: float = DEFAULT_GEOMETRY.tool_rod_radius  # m, the robot knows its tool
    # m above the floor, the heights a handle estimate may have: the lever handles this tool can
    # work (0.942-1.069 m) with 2 cm to spare; outside, handle_not_found rather than a turn.
    handle_band: tuple[float, float] = (0.92, 1.09)
    handle_neck_radius: float = 0.012  # m, assumed typical lever handle (Eq. 17 offsets)
    handle_lever_radius: float = 0.011  # m, assumed typical lever handle
    # m, a door touch this close (sideways) to the neck may land on the handle's rose
    # (escutcheon) instead of the door face: assumed rose radius 0.03 m + rod radius + margin.
    rose_clearance: float = 0.045
    turn_speed: float = 0.03  # m/s along the arc of Eq. (18)
    turn_max_angle: float = 1.2  # rad of the estimated arc, give up turning beyond this
    end_stop_force: float = 42.0  # N, |(F_x, F_y)| that means the handle reached its end stop
    # The turn is believed only if it looks like a lever turning: the end-stop force before
    # ``turn_min_angle`` of arc means the handle did not turn (door_blocked); a median in-plane
    # force under ``turn_spring_force`` over the arc's second half means no return spring pushed
    # back, the tool beside a handle it mistook (handle_not_turned).
    turn_min_angle: float = 0.35  # rad of the estimated arc (a real turn: 0.8 rad stop, ~0.95 estimated)
    turn_spring_force: float = 8.0  # N, least median in-plane force over the arc's second half
    # N, least median in-plane force while pushing: less means the lever is no longer held and the
    # latch may still hold the door shut (door_blocked before any walk-through).
    push_hold_force: float = 10.0
    press_depth: float = 0.006  # m, the arc target sits this far inside the lever (keeps contact)
    push_distance: float = (
        0.045  # m, forward push with the handle held (the bolt clears the strike after ~4 cm)
    )
    # N, F_z while pushing that means the door is blocked.  The unlatching push of a door that
    # opens stays far below it (24-56 N on the envelope's heaviest doors), a latched door's push
    # climbs to a plateau of about 105 N, where the rod can slip off the lever into a 260-270 N
    # jolt (docs/expert_parameters.md).
    blocked_force: float = 85.0
    # Pull doors (the paper: "with some revisions on the trajectory planning"). A push that stalls
    # against ``blocked_force`` before ``pull_detect_travel`` of travel, with the handle turned,
    # may be a pull door on its stop: the expert then pulls, the lever held, along the arc of the
    # handle about the estimated hinge axis (``pull_hinge_radius`` from the handle, on the side
    # away from it: the paper's door, 1.068 m). A pull that meets ``pull_blocked_force`` for three
    # steps without the leaf following is a door that opens neither way: door_blocked.
    pull_doors: bool = True
    # m of push travel under which a stall may be a door stop (20 mm measured at a pull door)
    pull_detect_travel: float = 0.03
    pull_hinge_radius: float = 1.068  # m, prior handle-to-hinge distance
    pull_speed: float = 0.04  # m/s of the handle along its arc
    pull_blocked_force: float = 80.0  # N, -F_z (the tool pulled toward the door) that means no give
    pull_gap_angle: float = 0.35  # rad, the leaf's opening at which the pull hands over
    release_height: float = 0.08  # m, h of Eq. (19): over the handle top
    door_hold_speed: float = 0.012  # m/s, forward creep that keeps the tool on the door (Eq. 20)
    door_side_speed: float = 0.06  # m/s, moves along the door with the tool on it (Eqs 19-20)
    walk_speed: float = 0.08  # m/s through the doorway, pushing the leaf
    walk_tool_clearance: float = 0.03  # m, tool tip above the lever top while walking through
    # m, the most the body rises above its start height for the walk-through; over it the tool's
    # clearance above the lever shrinks instead (a trade between the legs' reach and the rod
    # riding on the lever: docs/expert_parameters.md).
    max_walk_lift: float = 0.13
    # m, Eq. (20) with an inset: the robot's handle-side edge ends this far beyond the handle,
    # towards the leaf's free edge, and the hinge side gets as much more room.
    walk_inset: float = 0.03
    walk_margin: float = 0.45  # m, extra forward walk past Eq. (21)'s distance (unknown wall thickness)
    # The door must yield to the walk-through's push: a body that advances less than
    # ``door_yield_distance`` towards the door in any ``door_yield_time`` of the walk-through
    # pushes a leaf it cannot move, and stops (door_too_heavy).
    door_yield_time: float = 4.0  # s
    door_yield_distance: float = 0.01  # m
    phase_timeout: dict[str, float] = field(
        default_factory=lambda: {
            "locate_door": 90.0,
            "align": 40.0,
            "locate_handle": 160.0,
            "open_door": 40.0,
            "walk_through": 90.0,
            "pull_door": 60.0,
        }
    )  # s of simulated time per phase

    def __post_init__(self) -> None:
        def require(ok: bool, name: str, rule: str) -> None:
            if not ok:
                raise ValueError(f"ExpertParams.{name}={getattr(self, name)!r} {rule}")

        finite = np.isfinite
        # Past ~6 cm the handle-side edge would leave a typical leaf (handle backset 6-7 cm).
        inset = self.walk_inset
        require(
            finite(inset) and 0.0 <= inset <= WALK_INSET_MAX,
            "walk_inset",
            f"m must be in [0, {WALK_INSET_MAX:g}] m",
        )
        for name, low in (
            ("settled_steps", 0),
            ("weak_pulse_steps", 1),
            ("swing_slow_steps", 0),
            ("guard_steps", 1),
            ("lever_front_retries", 0),
        ):
            value = getattr(self, name)
            require(isinstance(value, int) and value >= low, name, f"must be an integer >= {low}")
        scale = self.strong_pulse_scale
        require(finite(scale) and 0.0 < scale <= 1.0, "strong_pulse_scale", "must be in (0, 1]")
        gain = self.fast_slowdown_gain
        require(finite(gain) and gain > 0.0, "fast_slowdown_gain", "1/s must be > 0")
        turn_min, turn_max = self.turn_min_angle, self.turn_max_angle
        require(
            finite(turn_min) and 0.0 <= turn_min < turn_max,
            "turn_min_angle",
            f"rad must be in [0, turn_max_angle={turn_max!r}) rad",
        )
        guard, touch = self.guard_force, self.touch_force
        require(finite(guard) and guard > touch, "guard_force", f"N must be > touch_force={touch!r} N")
        pitch = self.max_door_pitch_deg
        require(finite(pitch) and 0.0 < pitch <= 90.0, "max_door_pitch_deg", "deg must be in (0, 90] deg")
        lifts = self.search_lifts
        require(
            bool(lifts) and all(finite(h) and abs(h) <= 0.06 for h in lifts),
            "search_lifts",
            "m must be one or more lifts in [-0.06, 0.06] m",
        )
        slide, step = self.gap_exit_slide, self.search_step
        require(
            finite(slide) and 0.0 <= slide <= step,
            "gap_exit_slide",
            f"m must be in [0, search_step={step!r}] m",
        )
        standoff = self.lever_front_standoff
        require(
            finite(standoff) and 0.02 <= standoff <= 0.06,
            "lever_front_standoff",
            "m must be in [0.02, 0.06] m (between the rose's 8 mm and a lever's front)",
        )
        front_slide = self.lever_front_slide
        require(
            finite(front_slide) and 0.0 < front_slide <= 0.5, "lever_front_slide", "m must be in (0, 0.5] m"
        )
        far = self.search_range_far
        require(finite(far) and 0.0 <= far <= 2.0, "search_range_far", "m must be in [0, 2] m")
        outer = self.search_range_outer
        require(finite(outer) and 0.0 <= outer <= 3.0, "search_range_outer", "m must be in [0, 3] m")
        lift = self.max_walk_lift
        require(finite(lift) and 0.0 <= lift <= 0.2, "max_walk_lift", "m must be in [0, 0.2] m")
        require(
            finite(self.door_yield_time) and self.door_yield_time > 0.0, "door_yield_time", "s must be > 0"
        )
        require(
            finite(self.door_yield_distance) and self.door_yield_distance >= 0.0,
            "door_yield_distance",
            "m must be >= 0",
        )
        band_low, band_high = self.handle_band
        require(
            finite(band_low) and finite(band_high) and 0.0 < band_low < band_high,
            "handle_band",
            "m must be (low, high) with 0 < low < high",
        )
        stop = self.end_stop_force
        for name in ("turn_spring_force", "push_hold_force"):
            value = getattr(self, name)
            require(
                finite(value) and 0.0 <= value < stop, name, f"N must be in [0, end_stop_force={stop!r}) N"
            )


def check_speeds(params: ExpertParams, max_speed: float) -> None:
    """Every ``*_speed`` field must lie in (0, max_speed] (``swing_speed`` may be 0: stop and wait).

    A full-scale action moves the body at ``max_speed``; a faster setting would be clipped by the
    action space and the expert would silently move slower than its parameters say.
    """
    for name, value in vars(params).items():
        if not name.endswith("_speed"):
            continue
        low_ok = value >= 0.0 if name == "swing_speed" else value > 0.0
        if not (np.isfinite(value) and low_ok and value <= max_speed):
            low = "[0" if name == "swing_speed" else "(0"
            raise ValueError(
                f"ExpertParams.{name}={value!r} m/s must be in {low}, {max_speed:g}] m/s "
                "(the body's speed at a full-scale action, MassDamperParams)"
            )
