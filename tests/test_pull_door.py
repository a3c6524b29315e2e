"""The pull door (``opening="pull"``): latch, handle, door stop and closer in real simulation.

The door is driven without the robot, as in ``tests/test_scene.py``: forces on the leaf at the
handle (world ``-x`` pulls toward the robot, ``+x`` pushes away) and a torque on the handle joint.
Where the leaf's swing would meet the robot, the robot is first moved 2 m back from the door.
The measured values quoted in the comments are from this code (mujoco 4.1.0, the default door).
"""

from __future__ import annotations

import hashlib
import json
import math
import re

import mujoco
import numpy as np
import pytest

from hexdoor_env import DEFAULT_GEOMETRY
from hexdoor_env import constants as C
from hexdoor_env import scene
from hexdoor_env.physics import HexdoorPhysics
from hexdoor_env.scenario import (
    ROBOT_PUSH_FORCE,
    SUITES,
    Scenario,
    ScenarioDistribution,
    mixed_distribution,
    paper_distribution,
    pull_distribution,
)
from hexdoor_env.scene import DOOR_GAP, OPENINGS, PULL_HINGE_BACKSTOP, build_scene, scene_xml
from tests.helpers import (
    door_driver,
    settle,
    stand_under_small_random_control,
    standing_physics,
    warnings_raised,
)

SIDES = ("right", "left")
PULL = -80.0  # N along world x at the handle: toward the robot
HANDLE_TORQUE = 4.0  # N m, turns a free handle to its 0.8 rad end stop


def _pull_physics(*, robot_back: float = 0.0, **door: object) -> HexdoorPhysics:
    """A pull-door scene at ``home``, the robot moved ``robot_back`` m away from the door."""
    physics = standing_physics(opening="pull", **door)
    physics.data.qpos[physics.root_qpos] -= robot_back
    mujoco.mj_forward(physics.model, physics.data)
    return physics


def _edge(physics: HexdoorPhysics) -> np.ndarray:
    """World position of the middle of the leaf's free edge (mid-thickness, mid-height)."""
    m, d = physics.model, physics.data
    leaf = m.geom(C.DOOR_LEAF_GEOM).id
    rot = d.geom_xmat[leaf].reshape(3, 3)
    return d.geom_xpos[leaf] + rot @ np.array([m.geom_size[leaf][0], 0.0, 0.0])


def _contact_force(physics: HexdoorPhysics, a: int, b: int) -> float:
    """Total normal force (N) of the contacts between geoms ``a`` and ``b``."""
    m, d = physics.model, physics.data
    total, f6 = 0.0, np.zeros(6)
    for i in range(d.ncon):
        if {int(d.contact[i].geom1), int(d.contact[i].geom2)} == {a, b}:
            mujoco.mj_contactForce(m, d, i, f6)
            total += float(f6[0])
    return total


def _leaf_contacts(physics: HexdoorPhysics) -> set[str]:
    """Names of the geoms touching the leaf now."""
    m, d = physics.model, physics.data
    leaf = m.geom(C.DOOR_LEAF_GEOM).id
    out = set()
    for i in range(d.ncon):
        g1, g2 = int(d.contact[i].geom1), int(d.contact[i].geom2)
        if leaf in (g1, g2):
            out.add(m.geom(g2 if g1 == leaf else g1).name)
    return out


# -- layout ----------------------------------------------------------------------------
@pytest.mark.parametrize("side", SIDES)
def test_the_pull_door_is_the_push_door_mirrored_through_the_leaf_mid_plane(side: str) -> None:
    push, pull = standing_physics(handle_side=side), standing_physics(handle_side=side, opening="pull")
    t = 0.04
    for name in (C.DOOR_LEAF_GEOM, C.HANDLE_LEVER_GEOM, C.HANDLE_NECK_GEOM, C.HANDLE_ROSE_GEOM):
        gid = push.model.geom(name).id
        np.testing.assert_allclose(pull.data.geom_xpos[gid], push.data.geom_xpos[gid], atol=1e-12)
    np.testing.assert_allclose(pull.handle_axis(), push.handle_axis(), atol=1e-12)  # the handle stays
    # The hinge axis moves from the far face (x = t) to the robot-side face (x = 0) and flips.
    hinge = push.model.joint(C.DOOR_HINGE).id
    assert push.data.xanchor[hinge][0] == pytest.approx(t)
    assert pull.data.xanchor[hinge][0] == pytest.approx(0.0)
    np.testing.assert_allclose(pull.data.xaxis[hinge], -push.data.xaxis[hinge], atol=1e-12)
    # The strike: on the far side of the bolt's mid-plane (x = t/2) in a push door, on the robot's.
    for physics, sign in ((push, 1.0), (pull, -1.0)):
        strike = physics.data.geom_xpos[physics.model.geom(C.STRIKE_GEOM).id]
        assert sign * (strike[0] - t / 2) == pytest.approx(0.02, abs=1e-9)
    # The door stop: on the latch jamb's far side, overlapping the leaf's edge by 19 mm.
    stop = pull.model.geom(C.DOOR_STOP_GEOM)
    latch_y = -1.0 if side == "right" else 1.0
    assert stop.pos[0] - stop.size[0] == pytest.approx(t)
    assert latch_y * stop.pos[1] - stop.size[1] < 1.13 / 2 - 0.018
    assert mujoco.mj_name2id(push.model, mujoco.mjtObj.mjOBJ_GEOM, C.DOOR_STOP_GEOM) == -1
    assert pull.model.jnt_range[hinge][0] == -PULL_HINGE_BACKSTOP and push.model.jnt_range[hinge][0] == 0.0


# -- (a) the latch holds a pull -----------------------------------------------------------
@pytest.mark.parametrize("side", SIDES)
def test_the_latch_holds_a_pull_with_the_handle_at_rest(side: str) -> None:
    physics = _pull_physics(handle_side=side)
    edge0 = _edge(physics)
    run = door_driver(physics)
    widest = run(2.0, PULL, 0.0)
    # Measured: 1.20e-3 rad (1.4 mm at the edge: the 1 mm bolt-strike play and the contact).
    assert widest < 2e-3
    assert edge0[0] - _edge(physics)[0] < 2.5e-3
    assert run(1.0, 2 * PULL, 0.0) < 2e-3  # 160 N, the same
    strike = physics.model.geom(C.STRIKE_GEOM).id
    bolt = [physics.model.geom(n).id for n in ("latch_bolt_hold", "latch_bolt_body", "latch_bolt_bevel")]
    assert sum(_contact_force(physics, strike, g) for g in bolt) > 100.0  # the strike holds it
    assert warnings_raised(physics.data) == {}


def test_a_locked_pull_door_stays_shut_with_the_handle_turned() -> None:
    physics = _pull_physics(locked=True)
    run = door_driver(physics)
    assert run(2.0, 2 * PULL, HANDLE_TORQUE) < 3e-3
    assert physics.handle_angle() > 0.7 and physics.bolt_retraction() > 0.015  # the latch is open
    assert warnings_raised(physics.data) == {}


# -- (b) the handle turned, the pull opens it toward the robot -------------------------------
@pytest.mark.parametrize("side", SIDES)
def test_with_the_handle_turned_a_pull_opens_the_leaf_toward_the_robot(side: str) -> None:
    physics = _pull_physics(robot_back=2.0, handle_side=side)
    settle(physics, 0.2)
    edge0 = _edge(physics)
    run = door_driver(physics)
    widest = run(2.5, -60.0, HANDLE_TORQUE)
    edge = _edge(physics)
    # Measured: the hinge range's 1.9 rad end (109.5 deg), the edge 1.10 m toward the robot.
    assert widest > np.deg2rad(100.0)
    assert edge0[0] - edge[0] > 1.0  # toward the robot: world -x
    assert edge[0] < -1.0
    assert physics.handle_angle() == pytest.approx(0.8, abs=0.02)
    assert physics.bolt_retraction() > 0.015  # 16.6 mm
    assert warnings_raised(physics.data) == {}


def test_the_same_pull_does_not_open_a_push_door_toward_the_robot() -> None:
    # The handle turned and pulled, a push door stays on its closed hinge limit.
    push = standing_physics()
    push.data.qpos[push.root_qpos] -= 2.0
    mujoco.mj_forward(push.model, push.data)
    run = door_driver(push)
    assert run(1.5, -60.0, HANDLE_TORQUE) < 2e-3
    assert push.door_angle() > -0.01


# -- (c) the door stop holds a push away from the robot --------------------------------------
@pytest.mark.parametrize("handle_torque", (0.0, HANDLE_TORQUE), ids=("latched", "unlatched"))
def test_the_door_stop_holds_a_push_away_from_the_robot(handle_torque: float) -> None:
    physics = _pull_physics()
    m = physics.model
    edge0 = _edge(physics)
    run = door_driver(physics)
    lowest = 0.0
    for _ in range(20):
        run(0.1, 150.0, handle_torque)
        lowest = min(lowest, physics.door_angle())
    # Measured: -5.4e-7 rad (under 1 um at the edge), the stop carrying 146 N; the hinge backstop
    # (-0.03 rad) is not reached, so the stop alone holds it, with or without the latch.
    assert lowest > -1e-4
    assert abs(_edge(physics)[0] - edge0[0]) < 1e-3
    stop_force = _contact_force(physics, m.geom(C.DOOR_STOP_GEOM).id, m.geom(C.DOOR_LEAF_GEOM).id)
    assert 130.0 < stop_force < 170.0
    if handle_torque:
        assert physics.bolt_retraction() > 0.015
    assert warnings_raised(physics.data) == {}


def test_the_closer_rests_the_leaf_on_the_stop() -> None:
    physics = _pull_physics()
    settle(physics, 0.5)
    m = physics.model
    # The closer's 4.2 N m preload, over the 1.12 m from the hinge to the stop: 3.7 N.
    force = _contact_force(physics, m.geom(C.DOOR_STOP_GEOM).id, m.geom(C.DOOR_LEAF_GEOM).id)
    assert force == pytest.approx(12.0 * 0.35 / 1.12, rel=0.1)
    assert abs(physics.door_angle()) < 1e-5


@pytest.mark.parametrize("thickness", (0.035, 0.054))
def test_latch_stop_and_handle_work_at_the_ends_of_the_thickness_range(thickness: float) -> None:
    # The strike and the stop move with the leaf's faces: the strike stays 13-27 mm on the robot's
    # side of the bolt's mid-plane, the stop on the far face.
    physics = _pull_physics(robot_back=2.0, door_thickness=thickness)
    m = physics.model
    stop = m.geom(C.DOOR_STOP_GEOM)
    assert stop.pos[0] - stop.size[0] == pytest.approx(thickness)
    run = door_driver(physics)
    assert run(1.0, PULL, 0.0) < 2e-3  # latched
    lowest = 0.0
    for _ in range(5):
        run(0.1, 150.0, 0.0)
        lowest = min(lowest, physics.door_angle())
    assert lowest > -1e-4  # on the stop
    assert run(2.5, -60.0, HANDLE_TORQUE) > np.deg2rad(100.0)  # the handle turned: it opens
    assert warnings_raised(physics.data) == {}


# -- (d) the closer shuts a released pull leaf, and it re-latches -----------------------------
def test_the_closer_returns_a_released_pull_leaf_and_it_relatches() -> None:
    physics = _pull_physics(robot_back=2.0)
    run = door_driver(physics)
    assert run(2.5, -60.0, HANDLE_TORQUE) > np.deg2rad(100.0)
    angles = []
    for _ in range(10):  # released: 10 x 0.5 s
        run(0.5, 0.0, 0.0)
        angles.append(physics.door_angle())
    # Measured (deg): 97.1 75.1 53.3 34.9 20.6 9.8 2.0 0.0 ... : shut within 4 s.
    assert np.all(np.diff(angles[:6]) < 0.0)
    assert angles[1] < np.deg2rad(85.0)
    assert abs(angles[7]) < 2e-3 and abs(angles[-1]) < 2e-3
    assert abs(physics.bolt_retraction()) < 1e-3 and abs(physics.handle_angle()) < 0.02
    assert run(1.0, PULL, 0.0) < 2e-3  # re-latched: the pull is held again
    assert warnings_raised(physics.data) == {}


def test_without_a_latch_the_closer_shuts_the_leaf_from_90_deg() -> None:
    physics = _pull_physics(robot_back=2.0, latch=False)
    physics.data.qpos[physics.door_qpos] = np.pi / 2
    mujoco.mj_forward(physics.model, physics.data)
    run = door_driver(physics)
    run(3.5, 0.0, 0.0)
    # Measured: 79.9 deg after 0.5 s, 0.04 deg after 3.0 s, shut at 3.5 s.
    assert abs(physics.door_angle()) < 0.01
    assert warnings_raised(physics.data) == {}


# -- (e) the pull leaf meets the robot's legs and body ---------------------------------------
def _robot_geoms_touching_the_leaf_swung_in(opening: str, side: str, deg: float) -> set[str]:
    physics = standing_physics(opening=opening, handle_side=side)
    # The leaf swung toward the robot, into the home stance (a push door's hinge forced past its limit).
    physics.data.qpos[physics.door_qpos] = np.deg2rad(deg) * (1.0 if opening == "pull" else -1.0)
    mujoco.mj_forward(physics.model, physics.data)
    return _leaf_contacts(physics)


LEG_OR_SKIRT = re.compile(r"^L\d_c\d_(tube|piston|ujoint)$|^torso_skirt$")


@pytest.mark.parametrize("side", SIDES)
def test_the_pull_leaf_collides_with_the_legs_and_body_and_a_push_leaf_does_not(side: str) -> None:
    front_leg = "L1" if side == "right" else "L6"  # the front leg on the latch side
    pull_45 = _robot_geoms_touching_the_leaf_swung_in("pull", side, 45.0)
    push_45 = _robot_geoms_touching_the_leaf_swung_in("push", side, 45.0)
    pull_60 = _robot_geoms_touching_the_leaf_swung_in("pull", side, 60.0)
    push_60 = _robot_geoms_touching_the_leaf_swung_in("push", side, 60.0)
    # Measured at 45 deg: the front leg's three struts (tubes, pistons) and its U joint; at 60 deg
    # the deck, the skirt and the other front leg's struts.
    assert {f"{front_leg}_c1_tube", f"{front_leg}_c1_piston"} <= pull_45
    assert "torso_skirt" in pull_60 and "torso_deck" in pull_60
    assert not {n for n in push_45 | push_60 if LEG_OR_SKIRT.match(n)}
    assert len({n for n in pull_45 | pull_60 if LEG_OR_SKIRT.match(n)}) >= 6
    # Feet, deck, cabinet and tool meet either leaf, as before.
    assert f"{front_leg}_foot" in pull_45 & push_45 and "torso_deck" in push_60


def test_pulled_open_toward_the_standing_robot_the_leaf_meets_it() -> None:
    physics = _pull_physics()
    settle(physics, 0.2)
    run = door_driver(physics)
    met: set[str] = set()
    widest = 0.0
    for _ in range(25):
        widest = max(widest, run(0.1, -60.0, HANDLE_TORQUE))
        met |= _leaf_contacts(physics)
    # Measured: stopped at 30.4 deg by the tool's rods (tip 0.3 m from the door plane), the robot
    # pushed back 12 mm: the leaf swings into the space the robot stands in.
    assert np.deg2rad(20.0) < widest < np.deg2rad(40.0)
    assert {"tool_vertical_rod", "tool_horizontal_rod"} & met
    assert warnings_raised(physics.data) == {}


# -- (f) validation ---------------------------------------------------------------------------
def test_an_unknown_opening_is_a_clear_error() -> None:
    assert OPENINGS == Scenario.OPENINGS == ("push", "pull")
    for make in (
        lambda: Scenario(opening="sideways"),
        lambda: build_scene(opening="sideways"),
        lambda: Scenario.from_dict({"opening": "sideways"}),
        lambda: ScenarioDistribution(choice={"opening": ("push", "sideways")}),
        lambda: paper_distribution().sample(np.random.default_rng(0), pinned={"opening": "sideways"}),
    ):
        with pytest.raises(ValueError, match="opening='sideways'") as err:
            make()
        assert "push" in str(err.value) and "pull" in str(err.value)
    with pytest.raises(ValueError, match="opening=1"):
        Scenario(opening=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="non-numeric field 'opening'"):
        ScenarioDistribution(uniform={"opening": (0.0, 1.0)})


def test_the_field_defaults_to_push_round_trips_and_reaches_the_scene() -> None:
    assert Scenario().opening == "push"
    s = Scenario(opening="pull", handle_side="left")
    assert Scenario.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    assert s.door_parameters()["opening"] == "pull"
    assert "opening" not in Scenario().door_parameters()  # a push door's parameters as before
    assert scene_xml(**s.door_parameters()) == scene_xml(handle_side="left", opening="pull")
    assert scene_xml(**s.door_parameters()) != scene_xml(handle_side="left")


# -- (g) push doors exactly as before -------------------------------------------------------
#: sha256 of ``scene_xml(**door)`` before ``opening`` existed (commit 75f4e6a).
PUSH_XML_SHA256 = {
    "default": ({}, "863728d20fe7b1d6fb5470c0dfa0e342d5f7e0312657756291294e58a68bdad0"),
    "left": ({"handle_side": "left"}, "55f68efe727747cfef270c8830c42893fd2db52bd2571f5a6745cfcc9398d712"),
    "locked": ({"locked": True}, "e69143e7b2b6af6897a9b55b4430b39439261c74dc5306ab4c61e41df0a3fd57"),
    "no-latch": ({"latch": False}, "e441567c302a996615b2cf7d796314443b240c6341bdc0f7939e9d8a599321c4"),
    "jammed": ({"handle_jammed": True}, "6be7bfefa8a8b0f812ee5dde6efcbcbb88e27e0432f2f8084164eb3e9e644ef2"),
    "left-locked-thick": (
        {"handle_side": "left", "locked": True, "door_thickness": 0.05, "door_width": 1.0},
        "d09b107b11d366bef04ef2d04538fca45d50fedac1e08193fa1e386836fc7a10",
    ),
}


@pytest.mark.parametrize("case", PUSH_XML_SHA256)
def test_a_push_door_writes_the_same_xml_as_before(case: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # The wall was 2.5 m either side then (it is 5 m since, WALL_HALF_LENGTH): with that wall the
    # XML must be byte for byte the old one.
    monkeypatch.setattr(scene, "WALL_HALF_LENGTH", 2.5)
    door, digest = PUSH_XML_SHA256[case]
    for xml in (
        scene_xml(**door),  # type: ignore[arg-type]
        scene_xml(**door, opening="push"),  # type: ignore[arg-type]
        scene_xml(**Scenario(**door).door_parameters()),  # type: ignore[arg-type]
    ):
        assert hashlib.sha256(xml.encode()).hexdigest() == digest


#: Per suite, drawn by the code before ``opening`` existed (commit 75f4e6a) from
#: ``default_rng(20261224)``: sha256 (16 hex digits) of the 25 scenarios' ``to_dict()`` as sorted
#: JSON, and the stream's next ``integers(2**63)``.
SUITE_DRAWS = {
    "paper": ("96162604b2c67364", 3072987078515577705),
    "wide": ("d550877c41755830", 3072987078515577705),
    "blocked": ("7f4dfa52a3dee74d", 3072987078515577705),
    "broad": ("137ace062d49ea71", 3072987078515577705),
    "envelope": ("6eb8c3edf8786932", 2786797118031916930),
}


@pytest.mark.parametrize("suite", SUITE_DRAWS)
def test_the_suites_draw_what_they_drew_before_the_field(suite: str) -> None:
    rng = np.random.default_rng(20261224)
    records = []
    for _ in range(25):
        record = SUITES[suite].sample(rng).to_dict()
        assert record.pop("opening") == "push"
        records.append(record)
    digest = hashlib.sha256(json.dumps(records, sort_keys=True).encode()).hexdigest()[:16]
    assert (digest, int(rng.integers(2**63))) == SUITE_DRAWS[suite]


def test_an_opening_rule_draws_its_own_call_without_moving_the_other_fields() -> None:
    plain = SUITES["envelope"]
    mixed = plain.with_rules(choice={"opening": ("push", "pull")})
    a = [plain.sample(np.random.default_rng(seed)) for seed in range(40)]
    b = [mixed.sample(np.random.default_rng(seed)) for seed in range(40)]
    for x, y in zip(a, b, strict=True):
        assert x == y.replace(opening="push")
    assert {s.opening for s in b} == {"push", "pull"}
    pinned = plain.sample(np.random.default_rng(3), pinned={"opening": "pull"})
    assert pinned == plain.sample(np.random.default_rng(3)).replace(opening="pull")


# -- (h) the pull scene stands and works without warnings -----------------------------------
PULL_SCENES = [{}, {"handle_side": "left", "locked": True}]


@pytest.mark.parametrize("door", PULL_SCENES, ids=["default", "left-locked"])
def test_the_pull_scene_stands_under_small_random_control_without_warnings(door: dict[str, object]) -> None:
    physics = standing_physics(opening="pull", **door)
    data = physics.data
    z0 = physics.body_height()
    worst_gap = stand_under_small_random_control(physics, segments=30)
    assert warnings_raised(data) == {}
    assert abs(physics.body_height() - z0) < 5e-3 and worst_gap < 1e-4
    assert abs(physics.door_angle()) < 1e-5
    assert np.all(np.isfinite(data.qpos))


def test_every_pull_door_element_is_named() -> None:
    model = build_scene(opening="pull", locked=True)
    for i in range(model.ngeom):
        assert mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i), i
    stop = model.geom(C.DOOR_STOP_GEOM).id
    leaf = model.geom(C.DOOR_LEAF_GEOM).id
    # The collision bits: the leaf meets the stop; the stop and the wall do not meet each other.
    assert model.geom_contype[leaf] & model.geom_conaffinity[stop]
    wall = model.geom("wall_right").id
    assert not (model.geom_contype[leaf] & model.geom_conaffinity[wall])
    assert not (model.geom_contype[wall] & model.geom_conaffinity[leaf])


# -- (i) which pull doors the robot can open ---------------------------------------------------
def test_a_pull_door_is_pulled_at_its_handle() -> None:
    width = DEFAULT_GEOMETRY.robot_width  # 0.9 m: the leaf open to acos(1 - 0.9 / 1.13) = 78.3 deg
    door = Scenario(opening="pull")
    angle = math.acos(1.0 - width / 1.13)
    lever = DOOR_GAP + 1.13 - 0.065  # the handle axis's distance from the hinge axis, 1.068 m
    assert door.opening_force() == pytest.approx((12.0 * (angle + 0.35) + 0.5) / lever)
    assert door.opening_force() == pytest.approx(19.75, abs=0.01)  # pushed: 18.66 N
    assert door.opening_force() / Scenario().opening_force() == pytest.approx(1.13 / lever)
    assert door.openable and door.openable_by(DEFAULT_GEOMETRY)
    # The backset moves the handle, and so the pull, toward the hinge: more force.
    assert door.replace(handle_backset=0.07).opening_force() > door.opening_force()
    assert Scenario(handle_backset=0.07).opening_force() == Scenario().opening_force()  # a push: no


def test_a_locked_jammed_or_too_heavy_pull_door_is_not_openable() -> None:
    assert not Scenario(opening="pull", locked=True).openable
    assert not Scenario(opening="pull", handle_jammed=True).openable
    # A closer of 63 N m/rad: 96.1 N pushed at the free edge, 101.7 N pulled at the handle.
    push, pull = Scenario(closer_stiffness=63.0), Scenario(closer_stiffness=63.0, opening="pull")
    assert push.opening_force() < ROBOT_PUSH_FORCE < pull.opening_force()
    assert push.openable and not pull.openable
    heavy = Scenario(opening="pull", door_width=1.8, closer_stiffness=180.0, closer_preload=1.0)
    assert heavy.opening_force() > 2 * ROBOT_PUSH_FORCE and not heavy.openable  # 212 N


# -- (j) the pull and mixed suites ---------------------------------------------------------
def test_the_pull_suite_is_the_paper_suite_with_pull_doors() -> None:
    assert SUITES["pull"] == pull_distribution() and SUITES["mixed"] == mixed_distribution()
    assert pull_distribution().fixed["opening"] == "pull"
    for seed in range(100):
        paper = SUITES["paper"].sample(np.random.default_rng(seed))
        pull = SUITES["pull"].sample(np.random.default_rng(seed))
        assert pull == paper.replace(opening="pull") and pull.openable
    rng_a, rng_b = np.random.default_rng(7), np.random.default_rng(7)
    for _ in range(10):
        SUITES["paper"].sample(rng_a), SUITES["pull"].sample(rng_b)
    assert rng_a.random() == rng_b.random()  # the same stream: the env's sensor noise too


def test_the_mixed_suite_draws_push_or_pull_and_the_paper_suite_s_other_fields() -> None:
    openings = []
    for seed in range(400):
        paper = SUITES["paper"].sample(np.random.default_rng(seed))
        mixed = SUITES["mixed"].sample(np.random.default_rng(seed))
        assert mixed.replace(opening="push") == paper and mixed.openable
        openings.append(mixed.opening)
    assert 160 < openings.count("pull") < 240  # p = 0.5: measured 193 of 400
    sides = {
        (s.opening, s.handle_side)
        for s in (SUITES["mixed"].sample(np.random.default_rng(i)) for i in range(40))
    }
    assert sides == {(o, h) for o in OPENINGS for h in SIDES}
