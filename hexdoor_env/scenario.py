"""One episode's setting (:class:`Scenario`) and how to draw it (:class:`ScenarioDistribution`).

A :class:`Scenario` is everything that varies between episodes: the door, the
closer, the robot's start pose relative to the door, the F/T sensor's noise and
bias, and the floor.  It validates itself on construction, round-trips through
JSON (:meth:`Scenario.to_dict` / :meth:`Scenario.from_dict`) and hands out the
keyword arguments of :func:`hexdoor_env.scene.build_scene`
(:meth:`Scenario.door_parameters`) and the sensor model
(:meth:`Scenario.sensor_model`).

Start-pose conventions (MuJoCo world frame of :mod:`hexdoor_env.scene`: the
door plane is ``x = 0``, the robot stands at ``x < 0`` facing ``+x``, ``y = 0``
is the doorway centre, ``+y`` is the robot's left when it faces the door):

* ``door_yaw_deg`` is the robot's heading relative to the door normal; positive
  turns the robot to its left (counter-clockwise seen from above).
* ``door_distance`` is the distance from the tool tip to the door plane.
* ``lateral_offset`` is the world ``y`` of the robot centre; positive means the
  robot stands to the left of the door centre as it faces the door.

:meth:`Scenario.start_pose` turns these three into the torso's world ``x``,
``y`` and yaw.

A :class:`ScenarioDistribution` gives each field a fixed value, a uniform range
or a finite choice (a field named in none of them keeps the :class:`Scenario`
default).  :meth:`ScenarioDistribution.sample` always draws the same random
numbers in the same order, whatever the rules and whatever is pinned, so that
pinning a field, or switching between :data:`SUITES` with the same seed,
leaves the other fields' draws unchanged (common random numbers).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from hexdoor_env.ft_sensor import FTSensorModel
from hexdoor_env.geometry import DEFAULT_GEOMETRY, RobotGeometry
from hexdoor_env.scene import (
    DOOR_GAP,
    DOOR_GEOMETRY_RANGES,
    HANDLE_BACKSET,
    HANDLE_LEVER_LENGTH,
    HANDLE_LEVER_RADIUS,
    HANDLE_NECK_RADIUS,
    HANDLE_ROSE_RADIUS,
    LEAF_THICKNESS,
    OPENINGS,
    DoorParameters,
)

__all__ = [
    "FT_BIAS_FORCE_LIMIT",
    "FT_BIAS_TORQUE_LIMIT",
    "FT_TORQUE_NOISE_RATIO",
    "ROBOT_PUSH_FORCE",
    "SUITES",
    "Scenario",
    "ScenarioDistribution",
    "blocked_distribution",
    "broad_distribution",
    "envelope_distribution",
    "mixed_distribution",
    "paper_distribution",
    "pinned_from_reset_options",
    "pull_distribution",
    "wide_distribution",
]

FT_BIAS_FORCE_LIMIT = 20.0  # N, largest allowed |bias| of each force axis
FT_BIAS_TORQUE_LIMIT = 1.0  # N m, largest allowed |bias| of each torque axis
FT_TORQUE_NOISE_RATIO = 1.0 / 30.0  # (N m) / N, torque noise std per unit of force noise std
#: N, the most push (a pull door: pull) a door may need (:meth:`Scenario.opening_force`) for this robot
#: to open it: beyond it the legs stall (docs/expert_parameters.md#env-constants, docs/pull_doors.md).
ROBOT_PUSH_FORCE = 100.0

#: The door's and the handle's geometry fields, numeric :class:`DoorParameters` fields all.
_GEOMETRY_FIELDS = (*DOOR_GEOMETRY_RANGES, "closer_preload")
#: Fields handed to :func:`hexdoor_env.scene.build_scene`, all of them :class:`DoorParameters` fields.
_DOOR_FIELDS = (
    "door_width",
    "door_height",
    "handle_height",
    "handle_side",
    "closer_stiffness",
    "closer_damping",
    "hinge_friction",
    "latch",
    "locked",
    "handle_jammed",
    "floor_friction",
    *_GEOMETRY_FIELDS,
)
#: Numeric door fields whose allowed range is exactly :meth:`DoorParameters.ranges`.
_DOOR_RANGE_FIELDS = (
    "door_width",
    "door_height",
    "handle_height",
    "closer_stiffness",
    "closer_damping",
    "hinge_friction",
    *_GEOMETRY_FIELDS,
)
#: Ranges of the fields that do not come from :class:`DoorParameters` (``floor_friction``
#: is further intersected with the scene's own range so the two cannot disagree).
_OWN_RANGES: dict[str, tuple[float, float]] = {
    "door_yaw_deg": (-45.0, 45.0),
    "door_distance": (0.10, 1.0),
    "lateral_offset": (-1.5, 1.5),
    "ft_noise_std": (0.0, 10.0),
    "floor_friction": (0.3, 2.0),
}
_BOOL_FIELDS = ("latch", "locked", "handle_jammed")
_HANDLE_SIDES = ("left", "right")
_OPENINGS = OPENINGS
_BIAS_LEN = 6

Bias = tuple[float, float, float, float, float, float]


def _out_of_range(name: str, value: object, lo: float, hi: float) -> ValueError:
    return ValueError(f"{name}={value!r} outside the allowed range [{lo}, {hi}]")


def _as_float(name: str, value: object) -> float:
    """``value`` as a python float; bools, strings and other non-numbers are rejected."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{name}={value!r} must be a real number")
    return float(value)


@dataclass(frozen=True)
class Scenario:
    """The setting of one episode (SI units; angles in degrees where the name says ``deg``).

    Every field is validated on construction (:meth:`validate`); numbers are
    stored as python ``float`` and ``ft_bias`` as a tuple, so a scenario built
    from numpy values compares equal to the one built from the same python
    values and serialises to JSON.

    Attributes:
        door_width: leaf width (m).  Default: the paper's 1130 mm door.
        door_height: leaf height (m).  Default: the paper's 2025 mm door.
        handle_height: height of the handle axis above the floor (m).
            Default: the middle of the 99-103 cm the paper cites.
        handle_side: ``"left"`` or ``"right"``, the side of the leaf that carries
            the handle as the robot facing the door sees it; the hinge is on the
            other side.
        door_yaw_deg: angle between the robot's sagittal axis and the door
            normal at the start (deg, -45..45); positive = the robot is turned to
            its left (counter-clockwise seen from above).
        door_distance: distance from the tool tip to the door plane at the
            start (m, 0.10..1.0).
        lateral_offset: robot centre to door centre along the door plane (m,
            -1.5..1.5); positive = the robot stands to the left of the door
            centre as it faces the door (world ``+y``).
        closer_stiffness: door-closer spring (N m / rad).
        closer_damping: door-closer damping (N m s / rad).
        latch: whether the door has a spring latch bolt released by the handle.
        locked: whether a deadbolt keeps the door shut whatever the handle does.
        handle_jammed: whether the handle is jammed: it turns a few degrees of free play and
            no further, so the latch keeps the door shut.
        ft_noise_std: Gaussian noise std of each force axis (N, 0..10); each
            torque axis gets ``ft_noise_std / 30`` (N m).
        ft_bias: constant bias of the six axes ``(Fx, Fy, Fz, Mx, My, Mz)`` in
            the sensor's (RCS) axes, N and N m; each ``|force| <= 20`` N and each
            ``|torque| <= 1`` N m.
        floor_friction: sliding friction coefficient between feet and floor
            (0.3..2.0).
        hinge_friction: dry friction torque of the door hinge (N m).
        door_thickness: leaf thickness (m, 0.035..0.054; default 0.040).  Real leaves are 35-40
            mm (interior) to 54 mm (solid and fire doors).  The robot-side face stays the door
            plane ``x = 0``: the leaf grows away from the robot, the hinge axis (at the far face),
            the latch bolt and its strike (at mid-thickness) move with it.  The narrowest door
            (``door_width`` 0.98 m) is computed for the 40 mm leaf: a 54 mm leaf leaves the robot
            26 mm of the 40 mm clearance there.
        handle_backset: handle axis to the leaf's free edge (m, 0.050..0.070; default 0.065),
            the common lock backsets 50, 55, 60 and 70 mm.  It moves the handle along the door.
        handle_lever_length: handle axis to the lever's end (m, 0.10..0.15; default 0.13), the
            lever handles of 100-150 mm.  The expert rests its rod 50 mm back from the neck
            (``ExpertParams.lever_backoff``), well inside the shortest lever.
        handle_neck_radius: radius of the neck between the rose and the lever (m,
            0.008..0.0125; default 0.012), necks of 16-25 mm.
        handle_lever_radius: radius of the lever (m, 0.008..0.0125; default 0.011), levers of
            16-25 mm.  The door-lever gap the 20 mm tool rod enters is the 60 mm neck length
            less this radius (47.5-52 mm).  The expert keeps its priors (12 mm neck, 11 mm
            lever) whatever the handle is.
        handle_rose_radius: radius of the round rose on the door face (m, 0.025..0.032;
            default 0.028), roses of 50-64 mm; it stays 18 mm or more inside the leaf's edge at
            the smallest backset.
        closer_preload: the closer spring's reference beyond closed (rad, 0..1.5; default 0.35):
            the leaf is held shut with ``closer_stiffness * closer_preload`` (4.2 N m by
            default, 0-18 N m at the default stiffness) and the spring torque at an opening
            angle ``q`` is ``closer_stiffness * (q + closer_preload)``.  The range is the
            scene's (:meth:`hexdoor_env.scene.DoorParameters.ranges`); the expert opens the
            paper door at both ends of it (``hexdoor_env/assets/README.md``).
        opening: ``"push"`` (default) or ``"pull"``, the way the leaf opens.  A push door opens
            away from the robot (``+x``), hinged at the leaf's far face.  A pull door opens toward
            the robot (``-x``), hinged at its robot-side face: the leaf, closer, latch bolt and
            strike are mirrored through the leaf's mid-plane, the handle stays where it is on the
            robot's side, the closed leaf rests on a door stop on the latch jamb's far side
            (``door_stop``), and the robot's legs and body collide with the leaf.  Either way the
            door angle is positive open.  A push door's :meth:`door_parameters` and scene are
            exactly those of before the field existed.  The layout and its measurements are in
            ``hexdoor_env/assets/README.md``.  (The expert tells a pull door by force and pulls it
            open, but does not yet go through it.)

    The handle-height band (``handle_height``) is computed for the default radii; the largest
    radii allowed take 0.5 mm (neck) and 1.5 mm (lever) of its 10 mm margins.  The neck length
    (60 mm stand-off of the lever from the door face), the rose's 8 mm thickness and the latch
    bolt stay the scene's constants.
    """

    door_width: float = 1.130
    door_height: float = 2.025
    handle_height: float = 1.010
    handle_side: str = "right"
    door_yaw_deg: float = 0.0
    door_distance: float = 0.30
    lateral_offset: float = 0.0
    closer_stiffness: float = 12.0
    closer_damping: float = 25.0
    latch: bool = True
    locked: bool = False
    handle_jammed: bool = False
    ft_noise_std: float = 0.3
    ft_bias: Bias = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    floor_friction: float = 1.0
    hinge_friction: float = 0.5
    door_thickness: float = LEAF_THICKNESS
    handle_backset: float = HANDLE_BACKSET
    handle_lever_length: float = HANDLE_LEVER_LENGTH
    handle_neck_radius: float = HANDLE_NECK_RADIUS
    handle_lever_radius: float = HANDLE_LEVER_RADIUS
    handle_rose_radius: float = HANDLE_ROSE_RADIUS
    closer_preload: float = 0.35
    opening: str = "push"

    HANDLE_SIDES: ClassVar[tuple[str, str]] = _HANDLE_SIDES
    OPENINGS: ClassVar[tuple[str, str]] = _OPENINGS

    def __post_init__(self) -> None:
        # Normalise numpy scalars, ints and lists so equality and JSON behave.
        for name in self.ranges():
            object.__setattr__(self, name, _as_float(name, getattr(self, name)))
        for name in _BOOL_FIELDS:
            value = getattr(self, name)
            if not isinstance(value, bool | np.bool_):
                raise ValueError(f"{name}={value!r} must be a bool")
            object.__setattr__(self, name, bool(value))
        bias = self.ft_bias
        if (
            isinstance(bias, str | bytes)
            or not isinstance(bias, Sequence | np.ndarray)
            or len(bias) != _BIAS_LEN
        ):
            raise ValueError(
                f"ft_bias={bias!r} must be {_BIAS_LEN} numbers (Fx, Fy, Fz in N; Mx, My, Mz in N m)"
            )
        object.__setattr__(self, "ft_bias", tuple(_as_float(f"ft_bias[{i}]", v) for i, v in enumerate(bias)))
        self.validate()

    # -- validation --------------------------------------------------------
    @staticmethod
    def ranges(geometry: RobotGeometry = DEFAULT_GEOMETRY) -> dict[str, tuple[float, float]]:
        """Allowed closed range of every numeric scalar field, in field order.

        The door fields (``door_width``, ``door_height``, ``handle_height``,
        ``closer_stiffness``, ``closer_damping``, ``hinge_friction`` and the geometry fields
        ``door_thickness`` ... ``handle_rose_radius``, ``closer_preload``) are taken
        from :meth:`hexdoor_env.scene.DoorParameters.ranges`; ``floor_friction``
        is 0.3..2.0 intersected with the scene's range.

        Args:
            geometry: the robot, which bounds the door width and handle height.

        Returns:
            ``{field name: (low, high)}``.
        """
        door = DoorParameters.ranges(geometry)
        own = dict(_OWN_RANGES)
        f_lo, f_hi = door["floor_friction"]
        own["floor_friction"] = (max(own["floor_friction"][0], f_lo), min(own["floor_friction"][1], f_hi))
        out: dict[str, tuple[float, float]] = {}
        for f in dataclasses.fields(Scenario):
            if f.name in _DOOR_RANGE_FIELDS:
                out[f.name] = door[f.name]
            elif f.name in own:
                out[f.name] = own[f.name]
        return out

    @staticmethod
    def ft_bias_ranges() -> tuple[tuple[float, float], ...]:
        """Allowed range of each of the six ``ft_bias`` components (N, N, N, N m, N m, N m)."""
        force = (-FT_BIAS_FORCE_LIMIT, FT_BIAS_FORCE_LIMIT)
        torque = (-FT_BIAS_TORQUE_LIMIT, FT_BIAS_TORQUE_LIMIT)
        return (force, force, force, torque, torque, torque)

    def validate(self, geometry: RobotGeometry = DEFAULT_GEOMETRY) -> None:
        """Check every field (called on construction with the default geometry).

        Args:
            geometry: the robot the ranges are computed for.

        Raises:
            ValueError: naming the first offending field, its value and, for
                numbers, the allowed range ``[lo, hi]``.
        """
        for name, (lo, hi) in self.ranges(geometry).items():
            value = getattr(self, name)
            if not math.isfinite(value) or not lo <= value <= hi:
                raise _out_of_range(name, value, lo, hi)
        if self.handle_side not in _HANDLE_SIDES:
            raise ValueError(f"handle_side={self.handle_side!r} must be one of {_HANDLE_SIDES}")
        if not isinstance(self.opening, str) or self.opening not in _OPENINGS:
            raise ValueError(f"opening={self.opening!r} must be one of {_OPENINGS}")
        for i, (value, (lo, hi)) in enumerate(zip(self.ft_bias, self.ft_bias_ranges(), strict=True)):
            if not math.isfinite(value) or not lo <= value <= hi:
                raise _out_of_range(f"ft_bias[{i}]", value, lo, hi)

    @property
    def openable(self) -> bool:
        """Whether this robot can open the door (the default robot): :meth:`openable_by`."""
        return self.openable_by(DEFAULT_GEOMETRY)

    def openable_by(self, geometry: RobotGeometry = DEFAULT_GEOMETRY) -> bool:
        """Whether a robot of ``geometry`` can open the door.

        Not locked, no jammed handle, and a closer the robot can push (or, at a pull door, pull)
        against: :meth:`opening_force` at most :data:`ROBOT_PUSH_FORCE`.  A safe stop is the
        correct outcome where it cannot.
        """
        return not (self.locked or self.handle_jammed) and self.opening_force(geometry) <= ROBOT_PUSH_FORCE

    def opening_force(self, geometry: RobotGeometry = DEFAULT_GEOMETRY) -> float:
        """The least force (N) that holds the leaf open wide enough for the robot to pass.

        The best case for the robot: the leaf open to the smallest angle ``q`` at which a robot
        as wide as ``geometry.robot_width`` (``W``) passes beside it on the latch side, ``cos q
        = 1 - W / door_width`` (90 deg for a door narrower than the robot), held there against
        the closer and the hinge friction, ``closer_stiffness * (q + closer_preload) +
        hinge_friction``, by a force square to the leaf at a lever arm ``r``:

        * a push door is pushed at its free edge, ``r = door_width``;
        * a pull door is pulled at its handle, ``r = DOOR_GAP + door_width - handle_backset``
          (the handle axis's distance from the hinge axis, 1.068 m for the paper's door): a
          closed pull leaf offers the tool nothing else to pull by (its robot-side face is
          flat; the free edge is out of reach until the leaf is open).  The same door needs
          ``door_width / r`` times the force pulled as pushed: 2-7 % more over the widths and
          backsets allowed, 6 % for the paper's door.

        The passing angle is the same either way: the leaf, on the robot's side or the far one,
        leaves the doorway ``door_width * (1 - cos q)`` clear beside its free edge.
        """
        width = self.door_width
        angle = math.acos(min(1.0, max(0.0, 1.0 - geometry.robot_width / width)))
        torque = self.closer_stiffness * (angle + self.closer_preload) + self.hinge_friction
        if self.opening == "pull":
            return torque / (DOOR_GAP + width - self.handle_backset)
        return torque / width

    # -- what the simulation consumes ----------------------------------------
    def door_parameters(self) -> dict[str, Any]:
        """Keyword arguments for :func:`hexdoor_env.scene.build_scene`.

        Use as ``build_scene(**scenario.door_parameters())``.  ``opening`` is among them only for
        a pull door: a push door's parameters (and so its scene) are those of before the field.
        """
        out = {name: getattr(self, name) for name in _DOOR_FIELDS}
        if self.opening != "push":
            out["opening"] = self.opening
        return out

    def sensor_model(self) -> FTSensorModel:
        """The F/T sensor model: ``ft_noise_std`` on forces, ``ft_noise_std / 30`` on torques, ``ft_bias``."""
        return FTSensorModel(
            force_noise_std=self.ft_noise_std,
            torque_noise_std=self.ft_noise_std * FT_TORQUE_NOISE_RATIO,
            bias=self.ft_bias,
        )

    def start_pose(self, geometry: RobotGeometry = DEFAULT_GEOMETRY) -> tuple[float, float, float]:
        """The torso's start pose in the world frame of :mod:`hexdoor_env.scene`.

        The robot is yawed by ``door_yaw_deg`` (counter-clockwise seen from
        above), its centre is at ``y = lateral_offset``, and ``x`` is chosen so
        that the tool tip is ``door_distance`` in front of the door plane.  With
        the defaults this is the scene's ``home`` keyframe position.

        Args:
            geometry: the robot (for the tool tip's position on the body).

        Returns:
            ``(x, y, yaw)``: torso centre (m) and heading about world ``z`` (rad).
        """
        yaw = math.radians(self.door_yaw_deg)
        tip = geometry.tool_tip_body
        tip_forward = math.cos(yaw) * float(tip[0]) - math.sin(yaw) * float(tip[1])
        return (-self.door_distance - tip_forward, self.lateral_offset, yaw)

    # -- (de)serialisation ---------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A plain JSON-serialisable dict (python floats, bools and strings; ``ft_bias`` as a list)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of every field, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Scenario:
        """Build a scenario from :meth:`to_dict` output; missing keys take their defaults.

        Args:
            d: field values by name.

        Raises:
            ValueError: a key that is not a field (the message lists the allowed
                ones), or an invalid value.
        """
        _check_names(d, "scenario field")
        return cls(**d)

    def replace(self, **overrides: Any) -> Scenario:
        """A copy with some fields changed (validated like the constructor).

        Raises:
            ValueError: an unknown field name, or an invalid value.
        """
        _check_names(overrides, "scenario field")
        return dataclasses.replace(self, **overrides)


def pinned_from_reset_options(options: object) -> dict[str, Any]:
    """The scenario fields a ``reset(options=...)`` pins: ``{}``, or the ``"scenario"`` entry's.

    ``options`` is ``None`` or a mapping whose only key is ``"scenario"``; that entry is ``None``,
    a mapping of :class:`Scenario` fields or a :class:`Scenario` (all of its fields pinned).

    Raises:
        TypeError: ``options`` or its ``"scenario"`` entry of another type (a string, a number,
            a list of pairs), naming the type given and the types expected.
        ValueError: an option other than ``"scenario"``.
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(
            f"reset options must be a mapping such as {{'scenario': {{...}}}} or None, "
            f"got {type(options).__name__} {options!r}"
        )
    unknown = set(options) - {"scenario"}
    if unknown:
        raise ValueError(f"unknown reset option(s) {sorted(map(str, unknown))}; allowed: ['scenario']")
    scenario = options.get("scenario")
    if scenario is None:
        return {}
    if isinstance(scenario, Scenario):
        return scenario.to_dict()
    if not isinstance(scenario, Mapping):
        raise TypeError(
            "reset option 'scenario' must be a mapping of Scenario fields, a Scenario or None, "
            f"got {type(scenario).__name__} {scenario!r}"
        )
    return dict(scenario)


def _check_names(names: Mapping[str, object], what: str) -> None:
    allowed = Scenario.field_names()
    unknown = [k for k in names if k not in allowed]
    if unknown:
        raise ValueError(f"unknown {what}(s) {unknown}; allowed: {list(allowed)}")


# ---------------------------------------------------------------------------
# Distributions
# ---------------------------------------------------------------------------
Bound = float | tuple[float, ...]

#: Fields added after the first release, in groups by when they were added.  Each group draws its
#: random numbers after the others, in a call of its own made only in a distribution with a
#: uniform or choice rule for one of the group's fields, so that adding a group leaves every
#: earlier distribution's draws, and so its episodes, as they were.
_LATER_GROUPS: tuple[tuple[str, ...], ...] = (
    ("handle_jammed",),
    (
        "door_thickness",
        "handle_backset",
        "handle_lever_length",
        "handle_neck_radius",
        "handle_lever_radius",
        "handle_rose_radius",
        "closer_preload",
    ),
    ("opening",),
)
_LATER_FIELDS: tuple[str, ...] = tuple(name for group in _LATER_GROUPS for name in group)


def _slots(names: Sequence[str]) -> tuple[dict[str, slice], int]:
    """Each field's slice of one draw (``ft_bias`` one number per axis), and the draw's size."""
    slots: dict[str, slice] = {}
    offset = 0
    for name in names:
        n = _BIAS_LEN if name == "ft_bias" else 1
        slots[name] = slice(offset, offset + n)
        offset += n
    return slots, offset


_SLOTS, _TOTAL_DRAWS = _slots([n for n in Scenario.field_names() if n not in _LATER_FIELDS])
_GROUP_SLOTS: tuple[tuple[dict[str, slice], int], ...] = tuple(_slots(group) for group in _LATER_GROUPS)


def _check_value(name: str, value: Any) -> None:
    """Raise the :class:`Scenario` ``ValueError`` if ``value`` is not allowed for field ``name``."""
    values: dict[str, Any] = {name: value}
    Scenario(**values)


def _bound(name: str, value: object) -> Bound:
    """A uniform bound as a float (scalar fields) or a 6-tuple of floats (``ft_bias``)."""
    if name == "ft_bias":
        arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (_BIAS_LEN,))
        return tuple(float(v) for v in arr)
    return _as_float(name, value)


@dataclass(frozen=True)
class ScenarioDistribution:
    """A distribution over :class:`Scenario`: per field a fixed value, a uniform range or a choice.

    A field named in none of the three keeps its :class:`Scenario` default; a
    field may be named in at most one.  The mappings are copied and frozen on
    construction, and every rule is checked against the scenario's ranges.

    Attributes:
        uniform: ``{field: (low, high)}`` for numeric fields, drawn uniformly in
            ``[low, high]``.  For ``ft_bias`` each bound is a number or six
            numbers (one per axis), drawn independently per axis.
        choice: ``{field: (option, ...)}``, one option drawn with equal
            probability.
        fixed: ``{field: value}``.
    """

    uniform: Mapping[str, tuple[Bound, Bound]] = field(default_factory=dict)
    choice: Mapping[str, tuple[Any, ...]] = field(default_factory=dict)
    fixed: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for rule in ("uniform", "choice", "fixed"):
            _check_names(getattr(self, rule), f"{rule} field")
        seen: dict[str, str] = {}
        for rule in ("uniform", "choice", "fixed"):
            for name in getattr(self, rule):
                if name in seen:
                    raise ValueError(f"field {name!r} has both a {seen[name]!r} and a {rule!r} rule")
                seen[name] = rule
        ranges = Scenario.ranges()
        uniform: dict[str, tuple[Bound, Bound]] = {}
        for name, bounds in self.uniform.items():
            if name not in ranges and name != "ft_bias":
                raise ValueError(f"uniform rule for non-numeric field {name!r}; use 'choice' or 'fixed'")
            if len(bounds) != 2:
                raise ValueError(f"uniform[{name!r}]={bounds!r} must be (low, high)")
            lo, hi = _bound(name, bounds[0]), _bound(name, bounds[1])
            if np.any(np.asarray(lo) > np.asarray(hi)):
                raise ValueError(f"uniform[{name!r}]={bounds!r} has low > high")
            _check_value(name, lo)  # both ends inside the allowed range (the message names it)
            _check_value(name, hi)
            uniform[name] = (lo, hi)
        choice: dict[str, tuple[Any, ...]] = {}
        for name, options in self.choice.items():
            options = tuple(options)
            if not options:
                raise ValueError(f"choice[{name!r}] is empty")
            for option in options:
                _check_value(name, option)
            choice[name] = options
        for name, value in self.fixed.items():
            _check_value(name, value)
        object.__setattr__(self, "uniform", MappingProxyType(uniform))
        object.__setattr__(self, "choice", MappingProxyType(choice))
        object.__setattr__(self, "fixed", MappingProxyType(dict(self.fixed)))

    def __reduce__(self) -> tuple[Any, ...]:
        # The frozen mappings do not pickle; their plain copies rebuild an equal distribution
        # (copy.deepcopy, which Gymnasium's wrappers apply to an env's spec, goes this way too).
        return (type(self), (dict(self.uniform), dict(self.choice), dict(self.fixed)))

    def sample(self, rng: np.random.Generator, pinned: Mapping[str, object] | None = None) -> Scenario:
        """Draw one scenario.

        Exactly the same random numbers are drawn (one ``rng.random`` call of a
        fixed size) whatever the rules and whatever is pinned; each field reads
        its own slots.  Pinned fields are drawn too and then overridden, so
        pinning one field leaves every other field as the unpinned draw.  Fields
        added after the first release read further calls, one per group (first
        ``handle_jammed``; then the door and handle geometry and ``closer_preload``; then
        ``opening``),
        each made only when a uniform or choice rule names one of the group's fields,
        so that a distribution without such a rule draws what it drew before they existed.

        Args:
            rng: the random source; the result is a function of its state.
            pinned: values that override the rules for any subset of fields.

        Returns:
            The scenario.

        Raises:
            ValueError: an unknown pinned field (the message names it), or a
                pinned value outside its range (from :class:`Scenario`).
        """
        pinned = dict(pinned or {})
        _check_names(pinned, "pinned field")
        draws: list[tuple[dict[str, slice], NDArray[np.float64]]] = [(_SLOTS, rng.random(_TOTAL_DRAWS))]
        for group_slots, size in _GROUP_SLOTS:
            drawn = any(name in self.uniform or name in self.choice for name in group_slots)
            draws.append((group_slots, rng.random(size) if drawn else np.zeros(size)))
        values: dict[str, Any] = {}
        for group_slots, u in draws:
            for name, slots in group_slots.items():
                draw = u[slots]
                if name in self.uniform:
                    lo, hi = (np.asarray(b, dtype=np.float64) for b in self.uniform[name])
                    x = lo + (hi - lo) * draw
                    values[name] = tuple(float(v) for v in x) if name == "ft_bias" else float(x[0])
                elif name in self.choice:
                    options = self.choice[name]
                    values[name] = options[min(int(draw[0] * len(options)), len(options) - 1)]
                elif name in self.fixed:
                    values[name] = self.fixed[name]
        values.update(pinned)
        return Scenario(**values)

    def with_rules(
        self,
        *,
        uniform: Mapping[str, tuple[Bound, Bound]] | None = None,
        choice: Mapping[str, tuple[Any, ...]] | None = None,
        fixed: Mapping[str, Any] | None = None,
    ) -> ScenarioDistribution:
        """A copy in which the named fields get the given rules (replacing their old ones).

        Args:
            uniform: new uniform ranges.
            choice: new choices.
            fixed: new fixed values.
        """
        new = {"uniform": dict(uniform or {}), "choice": dict(choice or {}), "fixed": dict(fixed or {})}
        renamed = set().union(*new.values())
        rules = {
            rule: {k: v for k, v in getattr(self, rule).items() if k not in renamed} | new[rule]
            for rule in ("uniform", "choice", "fixed")
        }
        return ScenarioDistribution(**rules)

    def to_dict(self) -> dict[str, Any]:
        """The rules as a plain JSON-serialisable dict (tuples as lists), e.g. for run logs."""

        def plain(value: Any) -> Any:
            return [plain(v) for v in value] if isinstance(value, tuple | list) else value

        return {
            rule: {k: plain(v) for k, v in getattr(self, rule).items()}
            for rule in ("uniform", "choice", "fixed")
        }


# ---------------------------------------------------------------------------
# Presets
# ---------------------------------------------------------------------------
def paper_distribution() -> ScenarioDistribution:
    """The paper's setting: the 2025 x 1130 mm door with closer and latch.

    Random: start yaw uniform in [-45, 45] deg, handle height uniform in
    [0.99, 1.03] m, handle on either side (p = 0.5), tool tip 0.25-0.35 m from
    the door plane, robot centre within +-0.15 m of the door centre.  Fixed:
    F/T noise 0.3 N (0.01 N m), no bias, not locked; everything else at the
    :class:`Scenario` defaults.
    """
    return ScenarioDistribution(
        uniform={
            "door_yaw_deg": (-45.0, 45.0),
            "handle_height": (0.99, 1.03),
            "door_distance": (0.25, 0.35),
            "lateral_offset": (-0.15, 0.15),
        },
        choice={"handle_side": ("left", "right")},
        fixed={
            "door_width": 1.130,
            "door_height": 2.025,
            "closer_stiffness": 12.0,
            "closer_damping": 25.0,
            "latch": True,
            "locked": False,
            "ft_noise_std": 0.3,
            "ft_bias": (0.0,) * _BIAS_LEN,
        },
    )


def wide_distribution() -> ScenarioDistribution:
    """The paper's setting widened.

    Door 1.0-1.4 m wide and 1.9-2.2 m high, closer 12-40 N m/rad, F/T noise 0.3-2.0 N and a
    bias uniform in +-5 N (forces) and +-0.2 N m (torques).
    """
    return paper_distribution().with_rules(
        uniform={
            "door_width": (1.0, 1.4),
            "door_height": (1.9, 2.2),
            "closer_stiffness": (12.0, 40.0),
            "ft_noise_std": (0.3, 2.0),
            "ft_bias": ((-5.0, -5.0, -5.0, -0.2, -0.2, -0.2), (5.0, 5.0, 5.0, 0.2, 0.2, 0.2)),
        }
    )


def blocked_distribution() -> ScenarioDistribution:
    """The paper's setting with the deadbolt locked: the door must not open."""
    return paper_distribution().with_rules(fixed={"locked": True})


def broad_distribution() -> ScenarioDistribution:
    """A broad sample of the doors :class:`Scenario` accepts, beyond the paper's setting.

    Door 0.98-2.0 m wide, handle 0.942-1.069 m high (the whole accepted band), the robot up to
    0.5 m off the door's centre and 0.1-1.0 m from it, start yaw -45..45 deg, closer 0-40 N
    m/rad, F/T noise 0-1.5 N, either handle side, and one door in seven locked (``locked`` is
    a choice among six ``False`` and one ``True``).  The door height, bias and frictions keep
    their defaults.
    """
    return ScenarioDistribution(
        uniform={
            "door_width": (0.98, 2.0),
            "handle_height": (0.942, 1.069),
            "lateral_offset": (-0.5, 0.5),
            "door_distance": (0.1, 1.0),
            "closer_stiffness": (0.0, 40.0),
            "ft_noise_std": (0.0, 1.5),
            "door_yaw_deg": (-45.0, 45.0),
        },
        choice={"handle_side": ("left", "right"), "locked": (False,) * 6 + (True,)},
    )


def envelope_distribution() -> ScenarioDistribution:
    """Every door :class:`Scenario` accepts: each field drawn over its whole range.

    Every numeric door and robot field uniform over :meth:`Scenario.ranges` (door 0.98-2.0 m
    wide and 1.3-3.0 m high, handle 0.942-1.069 m high, the robot up to 1.5 m off the door's
    centre and 0.1-1.0 m from it, start yaw -45..45 deg, closer up to 200 N m/rad with its
    preload and damping, hinge and floor friction, the door's thickness and the handle's
    geometry), either handle side, and one door in seven locked.  The sensor is held to the
    ``wide`` suite's limits (noise 0-2 N, bias up to 5 N and 0.2 N m): the accepted noise of
    10 N is three times the expert's 3.5 N touch threshold, a sensor no search can use.  Many of
    these doors cannot be opened by this robot; ``correct_outcome`` says where a stop is right.
    """
    wide = wide_distribution()
    uniform: dict[str, tuple[Bound, Bound]] = {
        name: bounds for name, bounds in Scenario.ranges().items() if name != "ft_noise_std"
    }
    uniform["ft_noise_std"] = (0.0, 2.0)
    uniform["ft_bias"] = wide.uniform["ft_bias"]
    return ScenarioDistribution(
        uniform=uniform,
        choice={"handle_side": ("left", "right"), "locked": (False,) * 6 + (True,)},
    )


def pull_distribution() -> ScenarioDistribution:
    """The paper's setting with a pull door (``opening="pull"``): the leaf opens toward the robot.

    Everything else as :func:`paper_distribution` (start yaw -45..45 deg, either handle side,
    ...).  ``opening`` is a fixed rule, so its group draws nothing: seed ``s`` draws the scenario
    of the ``paper`` suite's seed ``s`` with the door turned into a pull door, and the env's
    random stream (the sensor noise) is the same too.
    """
    return paper_distribution().with_rules(fixed={"opening": "pull"})


def mixed_distribution() -> ScenarioDistribution:
    """The paper's setting with a push or a pull door, one or the other with p = 0.5 per episode.

    The observation does not say which: the policy finds out by force alone.  ``opening`` is a
    choice rule, drawn by its own group's call after the others (:meth:`ScenarioDistribution.sample`),
    so every other field is the ``paper`` suite's draw for the same seed; the sensor noise, drawn
    from the env's stream after the scenario, is not.
    """
    return paper_distribution().with_rules(choice={"opening": ("push", "pull")})


#: Named suites; the distributions are immutable, so sharing them is safe.
SUITES: Mapping[str, ScenarioDistribution] = MappingProxyType(
    {
        "paper": paper_distribution(),
        "wide": wide_distribution(),
        "blocked": blocked_distribution(),
        "broad": broad_distribution(),
        "envelope": envelope_distribution(),
        "pull": pull_distribution(),
        "mixed": mixed_distribution(),
    }
)
