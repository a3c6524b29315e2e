"""Every model-element name the code uses, in one place.

Legs are numbered 1..6 (see :mod:`hexdoor_env.geometry`); chain ``c1`` is the UP
chain, ``c2`` and ``c3`` the two UPS chains.  Use the helper functions instead of
building names by hand.
"""

from __future__ import annotations

LEGS: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
CHAINS: tuple[int, ...] = (1, 2, 3)

# --- robot -----------------------------------------------------------------
TORSO = "torso"
ROOT_JOINT = "root"
TORSO_SITE = "torso_centre"
TORSO_DECK_GEOM = "torso_deck"
CABINET_GEOM = "cabinet"
TOOL_BODY = "tool"
FT_SITE = "ft_sensor"
TOOL_TIP_SITE = "tool_tip"
FT_FORCE_SENSOR = "ft_force"
FT_TORQUE_SENSOR = "ft_torque"
TOOL_GEOMS: tuple[str, ...] = ("tool_post", "tool_horizontal_rod", "tool_vertical_rod")

# --- door ------------------------------------------------------------------
FLOOR_GEOM = "floor"
DOOR_BODY = "door"
DOOR_HINGE = "door_hinge"
DOOR_LEAF_GEOM = "door_leaf"
HANDLE_BODY = "handle"
HANDLE_HINGE = "handle_hinge"
HANDLE_LEVER_GEOM = "handle_lever"
HANDLE_NECK_GEOM = "handle_neck"
HANDLE_ROSE_GEOM = "handle_rose"
HANDLE_AXIS_SITE = "handle_axis"
BOLT_BODY = "latch_bolt"
BOLT_SLIDE = "latch_bolt_slide"
BOLT_CAM_TENDON = "latch_cam"
STRIKE_GEOM = "latch_strike"
DEADBOLT_GEOM = "deadbolt"
DEADBOLT_STRIKE_GEOM = "deadbolt_strike"
DOOR_PLANE_SITE = "door_plane"
#: Pull doors only: the strip on the latch jamb's far side that the closed leaf rests on.
DOOR_STOP_GEOM = "door_stop"

# --- keyframes and cameras ---------------------------------------------------
HOME_KEY = "home"
FRONT_CAMERA = "front"
OVERVIEW_CAMERA = "overview"
SIDE_CAMERA = "side"


def leg_prefix(leg: int) -> str:
    """``L{leg}`` for leg 1..6."""
    if leg not in LEGS:
        raise ValueError(f"leg={leg!r} must be one of {LEGS}")
    return f"L{leg}"


def chain_prefix(leg: int, chain: int) -> str:
    """``L{leg}_c{chain}`` for leg 1..6 and chain 1..3 (c1 = UP chain)."""
    if chain not in CHAINS:
        raise ValueError(f"chain={chain!r} must be one of {CHAINS}")
    return f"{leg_prefix(leg)}_c{chain}"


def slide_joint(leg: int, chain: int) -> str:
    """The prismatic joint whose position is the chain length l_ij (m)."""
    return f"{chain_prefix(leg, chain)}_slide"


def u_joint(leg: int, chain: int, axis: int) -> str:
    """Hinge ``axis`` (1 or 2) of the U joint at the base of a chain."""
    return f"{chain_prefix(leg, chain)}_u{axis}"


def actuator(leg: int, chain: int) -> str:
    """Position actuator of a chain; its ``ctrl`` is the chain length in m."""
    return f"{chain_prefix(leg, chain)}_act"


def length_sensor(leg: int, chain: int) -> str:
    """Joint-position sensor (resolver) of a chain's length."""
    return f"{chain_prefix(leg, chain)}_length"


def loop_equality(leg: int, chain: int) -> str:
    """The ``connect`` equality closing UPS chain 2 or 3 (the S joint)."""
    return f"{chain_prefix(leg, chain)}_sjoint"


def strut_tip_site(leg: int, chain: int) -> str:
    """Site at the tip of UPS strut 2 or 3 (one half of the S joint)."""
    return f"{chain_prefix(leg, chain)}_tip"


def anchor_site(leg: int, chain: int) -> str:
    """Site S_ij on the UP rod where UPS chain 2 or 3 attaches (other half of the S joint)."""
    return f"{chain_prefix(leg, chain)}_anchor"


def foot_body(leg: int) -> str:
    """Foot body, hung from the UP rod by the spherical ankle joint S_i1."""
    return f"{leg_prefix(leg)}_foot"


def ankle_joint(leg: int) -> str:
    """The spherical joint S_i1 between the UP rod and the foot."""
    return f"{leg_prefix(leg)}_ankle"


def foot_geom(leg: int) -> str:
    """Spherical foot geom of a leg."""
    return f"{leg_prefix(leg)}_foot"


def foot_site(leg: int) -> str:
    """Site at the foot centre S_i1."""
    return f"{leg_prefix(leg)}_foot_site"


ACTUATORS: tuple[str, ...] = tuple(actuator(leg, c) for leg in LEGS for c in CHAINS)
SLIDE_JOINTS: tuple[str, ...] = tuple(slide_joint(leg, c) for leg in LEGS for c in CHAINS)
LENGTH_SENSORS: tuple[str, ...] = tuple(length_sensor(leg, c) for leg in LEGS for c in CHAINS)
LOOP_EQUALITIES: tuple[str, ...] = tuple(loop_equality(leg, c) for leg in LEGS for c in (2, 3))
STRUT_TIP_SITES: tuple[str, ...] = tuple(strut_tip_site(leg, c) for leg in LEGS for c in (2, 3))
ANCHOR_SITES: tuple[str, ...] = tuple(anchor_site(leg, c) for leg in LEGS for c in (2, 3))
FOOT_SITES: tuple[str, ...] = tuple(foot_site(leg) for leg in LEGS)
FOOT_GEOMS: tuple[str, ...] = tuple(foot_geom(leg) for leg in LEGS)
