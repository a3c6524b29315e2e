"""The 3-3 (tripod) gait: the legs follow the body when it nears the edge of the workspace.

How the gait decides (once per call of :meth:`TripodGait.plan`, i.e. once per
environment step):

1. While no tripod is in the air, the body pose is predicted ``lookahead``
   seconds ahead from the commanded velocity.  If any foot would then be more
   than ``step_trigger`` (horizontally, in the body frame) from its nominal
   home position under the body, the tripod holding the worst foot lifts.
   When the commanded body is at rest (below ``rest_speed``) the threshold is
   ``recentre_threshold`` instead: the legs follow the body and re-centre (the
   paper's "legs follow" box in Fig. 4).
2. Right after a tripod lands, the other tripod steps if any of its feet is
   more than ``follow_threshold`` off nominal, completing the 3-3 cycle.
3. A lifted foot moves along a smooth arc (``swing_height`` high; a half or a quarter of it
   where the legs, with the body low over its feet, cannot reach that high, and no step at
   all where they cannot reach even that: the body then stops at the stance's reach) to the spot
   under the body where it will be nominal ``placement_lead`` seconds after
   landing (so a walking robot steps ahead of itself), on the floor height the
   robot started on (the floor is assumed flat).  Offsets beyond
   ``max_placement`` from nominal are clipped.

No tripod lifts while the tool is pressed against something (the environment
passes ``hold=True`` when the measured tool force exceeds its
``gait_contact_force``, 100 N by default): unloading three legs shifts the body
by a millimetre or two, which a stiff contact turns into hundreds of newtons.
(A robot holding a door with a stiff closer open must still step: at 30 N the
``wide`` suite's walk-throughs timed out, at 50 N that of its stiffest closer, and at 65 N
those of two ``envelope`` doors that need 94-98 N.)  For the same reason a tripod already
in the air does not land while the tool force is above ``gait_contact_force`` (``loaded``):
it eases into a wait high on its arc (``HOVER_PROGRESS``) and lands once the force is below
it again.  Only one tripod
is ever in the air, so at least three feet always stand.  The
gait knows only commanded quantities (odometry); it reads nothing from the
simulator.  While a tripod swings the body keeps following the action; the
environment stops the body if the stance tripod would leave its workspace.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hexdoor_env import fastpath
from hexdoor_env.body_control import rotation_vectors_to_matrices
from hexdoor_env.geometry import DEFAULT_GEOMETRY, TRIPODS, RobotGeometry
from hexdoor_env.kinematics.ik import inverse_kinematics_batch

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Leg indices (0-based) of the two tripods.
TRIPOD_INDICES: tuple[NDArray[np.int64], NDArray[np.int64]] = (
    np.array(TRIPODS[0]) - 1,
    np.array(TRIPODS[1]) - 1,
)
_TRIPOD_LISTS = tuple(idx.tolist() for idx in TRIPOD_INDICES)  # the same, as Python ints
_TRIPOD_TUPLES = tuple(tuple(legs) for legs in _TRIPOD_LISTS)  # the same, for the C kernels
#: Swing progress at which a swing's reach is checked before the tripod lifts: the arc's
#: quarter, top and three quarters (the highest lift is at 0.5), where a body low over its
#: feet needs chains shorter than their strokes.
_SWING_CHECKS = np.array([0.35, 0.5, 0.65])
#: A swing waits in the air while the tool is loaded (``loaded``: the tool force above the env's
#: ``gait_contact_force``), so that its tripod lands only under a tool force the stance takes
#: without a jolt: under a 110-130 N push the stance tripod sags and pitches, the landing feet
#: meet the floor early and the tool's force rose by 120 N in 6 ms (``docs/expert_parameters.md``).
#: The wait is at this share of the swing (the arc's descent, the foot a third of its lift up).
HOVER_PROGRESS = 0.68
#: s, time constant of the swing clock's slow-down into the wait and of its speed-up out of it:
#: the foot stops and starts smoothly (an abrupt stop at mid-arc shook the stance by 70 N).
HOVER_EASE = 0.03

#: Lifts a swing tries, as shares of ``swing_height``, highest first: a body low over its feet
#: steps lower (on the flat floor a centimetre clears it) rather than not at all.
_SWING_LIFTS = (1.0, 0.5, 0.25)


@dataclass(frozen=True)
class GaitParams:
    """Thresholds and timing of the 3-3 gait (SI units)."""

    step_trigger: float = 0.08  # m, predicted foot offset from nominal that starts a step
    follow_threshold: float = 0.015  # m, the other tripod follows if off by more than this
    lookahead: float = 0.4  # s, prediction horizon for the trigger
    swing_duration: float = 0.6  # s, of which 0.12 s unloading and 0.12 s loading
    swing_height: float = 0.05  # m, foot clearance at mid-swing
    placement_lead: float = 0.4  # s, feet land where they are nominal this long after landing
    max_placement: float = 0.09  # m, largest landing offset from the nominal foot position
    recentre_threshold: float = 0.02  # m, a body at rest re-centres feet further off than this
    rest_speed: float = 0.002  # m/s, commanded speed below which the body counts as at rest
    rest_turn_rate: float = 0.005  # rad/s

    def __post_init__(self) -> None:
        for name in ("step_trigger", "lookahead", "swing_duration", "swing_height", "max_placement"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f"GaitParams.{name}={value!r} must be > 0")
        if not 0.0 <= self.follow_threshold < self.step_trigger:
            raise ValueError(
                f"GaitParams.follow_threshold={self.follow_threshold!r} must be in [0, step_trigger)"
            )


def predict_pose(pose: FloatArray, velocity: FloatArray, horizon: float) -> FloatArray:
    """Body pose ``horizon`` seconds ahead at constant velocity (v, w in the GCS)."""
    out = np.array(pose, dtype=np.float64)
    out[:3, 3] += velocity[:3] * horizon
    out[:3, :3] = rotation_vectors_to_matrices(velocity[None, 3:] * horizon)[0] @ pose[:3, :3]
    return out


def _plain_product(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a @ b`` for rows ``a`` of three columns and a 3x3 ``b``, each entry summed left to right.

    ``a[:, 0] b[0] + a[:, 1] b[1] + a[:, 2] b[2]`` in elementwise operations, which round exactly
    as the C kernel's sums; ``@`` hands the product to BLAS, whose fused multiply-adds do not.
    """
    return a[:, 0:1] * b[0] + a[:, 1:2] * b[1] + a[:, 2:3] * b[2]


def swing_path(start: FloatArray, end: FloatArray, s: FloatArray, height: float) -> FloatArray:
    """Foot positions along a swing, shape (len(s), n_feet, 3), for swing progress ``s`` in [0, 1].

    The feet move from ``start`` to ``end`` (``(n_feet, 3)`` each) along :func:`swing_profile`.
    """
    return _swing_feet(start, end - start, *swing_profile(s, height))


def _swing_feet(start: FloatArray, travel: FloatArray, blend: FloatArray, lift: FloatArray) -> FloatArray:
    """:func:`swing_path` for a profile already computed: ``(ticks,)`` ``blend`` and ``lift``.

    ``start + blend * travel``, raised by ``lift``; ``_fastpath.c`` (``gait_ticks``) transcribes it.
    """
    path = start + blend[:, None, None] * travel
    path[:, :, 1] += lift[:, None]
    return path


def swing_profile(s: FloatArray, height: float) -> tuple[FloatArray, FloatArray]:
    """The horizontal blend (0 to 1) and the lift (m) of a swinging foot at swing progress ``s``.

    Three parts.  Unload (first 20 %): the foot rises only 0.1 mm, so the body's weight
    moves onto the stance tripod over tens of milliseconds (the legs are stiff: a leg
    unloads within ~0.05 mm, and doing that in a few ms jolts the body by ~15 N at the
    tool).  Arc (middle 60 %): up to ``height`` and across, smoothstep in both
    directions.  Load (last 20 %): the last 0.6 mm down, slowly, because the stance legs
    have sagged by about 0.5 mm and the foot meets the floor that much early.
    """
    a = 0.2
    unload_height, load_height = 1e-4, 6e-4
    # np.minimum(np.maximum(.)) is np.clip at a third of its cost on these short arrays.
    u = np.minimum(np.maximum((s - a) / (1.0 - 2.0 * a), 0.0), 1.0)
    blend = u * u * (3.0 - 2.0 * u)
    rise = np.minimum(np.maximum(s / a, 0.0), 1.0)
    fall = np.minimum(np.maximum((1.0 - s) / a, 0.0), 1.0)
    lift = np.where(
        s < a,
        unload_height * rise * rise * (3.0 - 2.0 * rise),
        np.where(
            s > 1.0 - a,
            load_height * fall * fall * (3.0 - 2.0 * fall),
            unload_height + (load_height - unload_height) * u + height * np.sin(np.pi * u) ** 2,
        ),
    )
    return blend, lift


class TripodGait:
    """Foot targets (odometry GCS) for every control tick."""

    def __init__(self, geometry: RobotGeometry = DEFAULT_GEOMETRY, params: GaitParams | None = None) -> None:
        self.geometry = geometry
        self.params = params or GaitParams()
        self._nominal = geometry.home_feet_rcs  # (6, 3) feet in the RCS at home
        self._nominal_xz = np.ascontiguousarray(self._nominal[:, [0, 2]])  # their X and Z, for the C kernel
        self._profiles: dict[tuple[float, int, float, float], tuple[FloatArray, FloatArray, BoolArray]] = {}
        self.reset(geometry.home_feet_rcs)

    def reset(self, feet: FloatArray) -> None:
        """All six feet planted at ``feet`` (6, 3), odometry GCS."""
        self.feet = np.array(feet, dtype=np.float64)
        self.ground_height = float(np.mean(self.feet[:, 1]))
        self.swing_tripod = -1  # -1: all feet stand; 0 or 1: that tripod is in the air
        self.swing_elapsed = 0.0
        self.swing_from = self.feet.copy()
        self.swing_to = self.feet.copy()
        self.steps_taken = 0
        self.swings_lowered = 0  # swings lifted lower than swing_height to stay within reach
        self.swings_refused = 0  # swings not started because even the lowest was out of reach
        self.swing_lift = self.params.swing_height  # m, the lift of the current (or last) swing
        self._just_landed = -1
        self._clock_rate = 1.0  # the swing clock's speed (1: real time; below 1: easing into a wait)
        # The planned step's swing times (one per tick) and the clock's rate at its end, while the
        # clock waits or comes out of a wait; None: the clock runs in real time.
        self._eased: tuple[FloatArray, float] | None = None

    def _feet_array(self) -> FloatArray:
        """``feet`` as float64 and C-contiguous, as the kernels and the reference take it.

        A no-op for the gait's own array.
        """
        return np.ascontiguousarray(self.feet, dtype=np.float64)

    # -- decisions ------------------------------------------------------------
    def offsets(self, pose: FloatArray) -> FloatArray:
        """Horizontal offset of each planted foot from nominal in the body frame (6,)."""
        return np.array(self.offset_list(pose))

    def offset_list(self, pose: FloatArray) -> list[float]:
        """:meth:`offsets` as a list of Python floats."""
        kernels = fastpath.kernels
        if kernels is not None:  # the same arithmetic in C (hexdoor_env/fastpath.py)
            return kernels.foot_offsets(
                self._feet_array(),
                self._nominal_xz,
                np.ascontiguousarray(pose, dtype=np.float64),
                None,
                0.0,
            )
        pose = np.asarray(pose, dtype=np.float64)
        return self._offsets_at(pose[:3, :3], pose[:3, 3]).tolist()

    def _offsets_at(self, rot: FloatArray, origin: FloatArray) -> FloatArray:
        """:meth:`offsets` for the body at ``origin`` with the orientation ``rot``: the reference.

        The feet in the body frame are ``R^T (f - o)``, in the row form ``(f - o) R``; only their
        X and Z components count.  ``_fastpath.c`` (``foot_offsets``) transcribes this.
        """
        local = _plain_product(self._feet_array() - origin, rot) - self._nominal
        return np.sqrt(local[:, 0] * local[:, 0] + local[:, 2] * local[:, 2])

    def _predicted_offsets(self, pose: FloatArray, velocity: FloatArray, horizon: float) -> list[float]:
        """The trigger's prediction: :meth:`offset_list` at ``predict_pose(pose, velocity, horizon)``.

        The turn ``Exp(w h) R`` is applied by :func:`_plain_product`, not by ``@`` as in
        :func:`predict_pose`, whose BLAS product rounds differently: the step decisions were always
        taken on these bits (the C kernel reproduces them), and rounding them as the landing targets
        would change episodes.
        """
        kernels = fastpath.kernels
        if kernels is not None:  # the same arithmetic in C
            return kernels.foot_offsets(
                self._feet_array(),
                self._nominal_xz,
                np.ascontiguousarray(pose, dtype=np.float64),
                np.ascontiguousarray(velocity, dtype=np.float64),
                float(horizon),
            )
        pose = np.asarray(pose, dtype=np.float64)
        velocity = np.asarray(velocity, dtype=np.float64)
        turn = rotation_vectors_to_matrices(velocity[None, 3:] * horizon)[0]
        origin = pose[:3, 3] + velocity[:3] * horizon
        return self._offsets_at(_plain_product(turn, pose[:3, :3]), origin).tolist()

    def _landing_targets(self, pose: FloatArray, velocity: FloatArray, tripod: int) -> FloatArray:
        p = self.params
        legs = TRIPOD_INDICES[tripod]
        land = predict_pose(pose, velocity, p.swing_duration)
        ahead = predict_pose(pose, velocity, p.swing_duration + p.placement_lead)
        nominal_land = self._nominal[legs] @ land[:3, :3].T + land[:3, 3]
        target = self._nominal[legs] @ ahead[:3, :3].T + ahead[:3, 3]
        shift = target - nominal_land
        shift[:, 1] = 0.0
        norm = np.linalg.norm(shift, axis=1, keepdims=True)
        shift *= np.minimum(1.0, p.max_placement / np.maximum(norm, 1e-12))
        target = nominal_land + shift
        target[:, 1] = self.ground_height
        return target

    def _maybe_start_swing(self, pose: FloatArray, velocity: FloatArray) -> None:
        p = self.params
        if self._just_landed >= 0:
            other = 1 - self._just_landed
            self._just_landed = -1
            offsets = self.offset_list(pose)
            if max(offsets[i] for i in _TRIPOD_LISTS[other]) > p.follow_threshold:
                self._start_swing(pose, velocity, other)
                return
        predicted = self._predicted_offsets(pose, velocity, p.lookahead)
        vx, vy, vz, wx, wy, wz = velocity.tolist()
        at_rest = (
            math.sqrt(vx * vx + vy * vy + vz * vz) < p.rest_speed
            and math.sqrt(wx * wx + wy * wy + wz * wz) < p.rest_turn_rate
        )
        if at_rest and max(predicted) > p.recentre_threshold:
            # "Legs follow" (paper Fig. 4): a body at rest brings its feet back under it.
            worst = [max(predicted[i] for i in legs) for legs in _TRIPOD_LISTS]
            self._start_swing(pose, velocity, 0 if worst[0] >= worst[1] else 1)
            return
        if max(predicted) <= p.step_trigger:
            return
        worst = [max(predicted[i] for i in legs) for legs in _TRIPOD_LISTS]
        self._start_swing(pose, velocity, 0 if worst[0] >= worst[1] else 1)

    def _start_swing(self, pose: FloatArray, velocity: FloatArray, tripod: int) -> None:
        """Lift ``tripod`` as high as its legs reach, up to ``swing_height`` (see ``_SWING_LIFTS``)."""
        landing = self._landing_targets(pose, velocity, tripod)
        for share in _SWING_LIFTS:
            height = share * self.params.swing_height
            if self._swing_reachable(pose, velocity, tripod, landing, height):
                break
        else:
            self.swings_refused += 1  # every foot stays; the body stops at the stance's reach
            return
        if share < 1.0:
            self.swings_lowered += 1
        self.swing_lift = height
        self.swing_tripod = tripod
        self.swing_elapsed = 0.0
        self.swing_from = self.feet.copy()
        self.swing_to = self.feet.copy()
        legs = TRIPOD_INDICES[tripod]
        self.swing_to[legs] = landing
        # The swinging feet's start and travel, for every step of this swing.
        self._swing_start = self.swing_from[legs]
        self._swing_travel = self.swing_to[legs] - self._swing_start

    def _swing_reachable(
        self, pose: FloatArray, velocity: FloatArray, tripod: int, landing: FloatArray, height: float
    ) -> bool:
        """Whether the lifted legs' chains stay within their shortest strokes along a swing ``height`` high.

        Checked with Eqs 2-3 at ``_SWING_CHECKS``, the body following its commanded velocity
        meanwhile.  A body far below its home height can stand but not lift a foot (0.156 m
        down with ``swing_height`` 0.05 m, 0.206 m with the feet on the floor): the chains of a
        lifted leg would have to be shorter than their strokes.  A swing sent there anyway
        clamps the set-points and drives the chains into their end stops, which shakes the body
        and the tool by 100-300 N with nothing touched.  Only the lifted legs and only the short
        end count: the stance legs are what they are whether a tripod lifts or not.
        """
        legs = TRIPOD_INDICES[tripod]
        s = _SWING_CHECKS
        poses = np.stack([predict_pose(pose, velocity, float(t) * self.params.swing_duration) for t in s])
        feet = np.broadcast_to(self.feet, (len(s), 6, 3)).copy()
        feet[:, legs] = swing_path(self.feet[legs], landing, s, height)
        lengths, _ = inverse_kinematics_batch(poses, feet, geometry=self.geometry)
        return bool(np.all(lengths[:, legs] >= self.geometry.stroke_min[legs]))

    # -- per-tick targets -----------------------------------------------------
    def plan(
        self,
        pose: FloatArray,
        velocity: FloatArray,
        ticks: int,
        dt: float,
        *,
        hold: bool = False,
        loaded: bool = False,
    ) -> tuple[FloatArray, BoolArray]:
        """Foot targets and stance flags for the next ``ticks`` control periods.

        Decides first whether a tripod lifts (see the module docstring; never while
        ``hold`` is true), then returns ``(feet, stance)`` of shapes (ticks, 6, 3) and
        (ticks, 6).  A swing under ``loaded`` (the tool force above the env's
        ``gait_contact_force``) that has not reached ``HOVER_PROGRESS`` eases into a wait there
        (see :meth:`_eased_clock`).  The gait's state is advanced by :meth:`advance`.
        """
        if self.swing_tripod < 0 and not hold:
            self._maybe_start_swing(pose, velocity)
        self._eased = None
        if self.swing_tripod >= 0 and (loaded or self._clock_rate < 1.0):
            self._eased = self._eased_clock(ticks, dt, wait=loaded)
        kernels = fastpath.kernels
        if kernels is not None:  # the same arrays, filled in C
            feet = np.empty((ticks, 6, 3))
            stance = np.empty((ticks, 6), dtype=bool)
            if self.swing_tripod >= 0:
                blend, lift, landed = self._swing_ticks(ticks, dt)
                start = np.ascontiguousarray(self._swing_start, dtype=np.float64)
                travel = np.ascontiguousarray(self._swing_travel, dtype=np.float64)
                swing = (_TRIPOD_TUPLES[self.swing_tripod], start, travel)
                kernels.gait_ticks(self._feet_array(), *swing, blend, lift, landed, feet, stance)
            else:
                kernels.gait_ticks(self._feet_array(), (), None, None, None, None, None, feet, stance)
            return feet, stance
        feet = np.empty((ticks, 6, 3))
        feet[:] = self.feet
        stance = np.ones((ticks, 6), dtype=bool)
        if self.swing_tripod >= 0:
            legs = TRIPOD_INDICES[self.swing_tripod]
            blend, lift, landed = self._swing_ticks(ticks, dt)
            feet[:, legs] = _swing_feet(self._swing_start, self._swing_travel, blend, lift)
            stance[:, legs] = landed[:, None]
        return feet, stance

    def _swing_ticks(self, ticks: int, dt: float) -> tuple[FloatArray, FloatArray, BoolArray]:
        """:func:`swing_profile` of the next ``ticks`` ticks and their landed flags, ``(ticks,)`` each.

        Every swing passes through the same elapsed times, so the profiles are cached by them:
        after the first swing no step computes one.
        """
        if self._eased is not None:
            return self._profile(self._eased[0], self.swing_lift)
        key = (self.swing_elapsed, ticks, dt, self.swing_lift)
        entry = self._profiles.get(key)
        if entry is None:
            entry = self._profile(self.swing_elapsed + dt * np.arange(1, ticks + 1), self.swing_lift)
            if len(self._profiles) > 4096:  # odd tick counts or clocks: do not grow without bound
                self._profiles.clear()
            self._profiles[key] = entry
        return entry

    def _profile(self, t: FloatArray, lift: float) -> tuple[FloatArray, FloatArray, BoolArray]:
        """:func:`swing_profile` and the landed flags at the swing times ``t`` (s)."""
        s = np.minimum(np.maximum(t / self.params.swing_duration, 0.0), 1.0)
        blend, lifted = swing_profile(s, lift)
        return blend, lifted, s >= 1.0

    def _eased_clock(self, ticks: int, dt: float, *, wait: bool) -> tuple[FloatArray, float]:
        """The swing clock over the next ``ticks`` ticks when it waits or comes out of a wait.

        Per tick the clock's rate moves toward 1 by at most ``dt / HOVER_EASE``, and while
        ``wait`` is true and the clock is short of the wait's time ``h`` it is at most
        ``(h - t) / HOVER_EASE``, so that the clock nears ``h`` without passing it.  A swing past
        ``h`` when the wait begins lands as planned.  Returns the clock at each tick and its rate
        after the last one.
        """
        h = HOVER_PROGRESS * self.params.swing_duration
        t, rate = self.swing_elapsed, self._clock_rate
        wait = wait and t < h
        times = np.empty(ticks)
        for k in range(ticks):
            rate = min(1.0, rate + dt / HOVER_EASE)
            if wait:
                rate = min(rate, max(0.0, (h - t) / HOVER_EASE))
            t += rate * dt
            times[k] = t
        return times, rate

    def advance(self, ticks: int, dt: float) -> None:
        """Advance the gait's clock by ``ticks`` control periods."""
        if self.swing_tripod < 0:
            return
        if self._eased is not None:
            times, self._clock_rate = self._eased
            self.swing_elapsed = float(times[-1])
        else:
            self.swing_elapsed += ticks * dt
        if self.swing_elapsed >= self.params.swing_duration - 1e-12:
            self.feet = self.swing_to.copy()
            self._just_landed = self.swing_tripod
            self.swing_tripod = -1
            self.swing_elapsed = 0.0
            self._clock_rate = 1.0
            self.steps_taken += 1

    def phase_features(self) -> FloatArray:
        """``[all standing, tripod 1-3-5 in the air, tripod 2-4-6 in the air, swing progress]``."""
        return np.array(self.phase_feature_list())

    def phase_feature_list(self) -> list[float]:
        """:meth:`phase_features` as a list of Python floats."""
        out = [0.0, 0.0, 0.0, 0.0]
        out[self.swing_tripod + 1] = 1.0
        if self.swing_tripod >= 0:
            out[3] = self.swing_elapsed / self.params.swing_duration
        return out

    def stance_legs(self) -> tuple[int, ...]:
        """1-based numbers of the legs on the ground now."""
        if self.swing_tripod < 0:
            return (1, 2, 3, 4, 5, 6)
        return TRIPODS[1 - self.swing_tripod]
