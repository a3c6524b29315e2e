"""Door and handle geometry as scenario fields: ranges, the scene they build, the draws, the expert."""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pytest

from hexdoor_env import constants as C
from hexdoor_env import scene as S
from hexdoor_env.physics import HexdoorPhysics
from hexdoor_env.scenario import SUITES, Scenario, ScenarioDistribution, paper_distribution
from hexdoor_env.scene import DoorParameters, build_scene, scene_xml
from tests.helpers import door_driver, standing_physics, warnings_raised

#: The new fields: default (today's scene constant) and the documented range.
GEOMETRY_FIELDS: dict[str, tuple[float, tuple[float, float]]] = {
    "door_thickness": (S.LEAF_THICKNESS, (0.035, 0.054)),
    "handle_backset": (S.HANDLE_BACKSET, (0.05, 0.07)),
    "handle_lever_length": (S.HANDLE_LEVER_LENGTH, (0.10, 0.15)),
    "handle_neck_radius": (S.HANDLE_NECK_RADIUS, (0.008, 0.0125)),
    "handle_lever_radius": (S.HANDLE_LEVER_RADIUS, (0.008, 0.0125)),
    "handle_rose_radius": (S.HANDLE_ROSE_RADIUS, (0.025, 0.032)),
    "closer_preload": (0.35, (0.0, 1.5)),
}
HANDLE_FIELDS = tuple(n for n in GEOMETRY_FIELDS if n.startswith("handle_"))
#: Every handle field at its low end, and at its high end.
HANDLE_ENDS = {end: {n: GEOMETRY_FIELDS[n][1][end] for n in HANDLE_FIELDS} for end in (0, 1)}
ENDS = [(name, end) for name in GEOMETRY_FIELDS for end in (0, 1)]


# -- fields, defaults, ranges ----------------------------------------------------------
def test_the_fields_default_to_the_scene_constants_and_have_the_documented_ranges() -> None:
    s, ranges, door = Scenario(), Scenario.ranges(), DoorParameters()
    for name, (default, bounds) in GEOMETRY_FIELDS.items():
        assert getattr(s, name) == default == getattr(door, name), name
        assert ranges[name] == bounds == DoorParameters.ranges()[name], name
        assert s.door_parameters()[name] == default, name
    assert s.to_dict() == Scenario.from_dict(s.to_dict()).to_dict()


@pytest.mark.parametrize("name", GEOMETRY_FIELDS)
def test_a_value_outside_the_range_names_the_field_and_the_range(name: str) -> None:
    lo, hi = GEOMETRY_FIELDS[name][1]
    for bad in (lo - 1e-4, hi + 1e-4, float("nan")):
        with pytest.raises(ValueError, match=re.escape(f"{name}=")) as err:
            Scenario(**{name: bad})
        assert f"[{lo}, {hi}]" in str(err.value)
        with pytest.raises(ValueError, match=re.escape(f"{name}=")):
            ScenarioDistribution(uniform={name: (lo, bad)} if bad > lo else {name: (bad, hi)})
        with pytest.raises(ValueError, match=re.escape(f"{name}=")):
            build_scene(**{name: bad})


def test_the_defaults_give_the_same_scene_as_before() -> None:
    defaults = {name: default for name, (default, _) in GEOMETRY_FIELDS.items()}
    for door in ({}, {"handle_side": "left", "locked": True}, {"latch": False}):
        xml = scene_xml(**door)
        assert scene_xml(**door, **defaults) == xml
        assert scene_xml(**Scenario(**door).door_parameters()) == xml  # type: ignore[arg-type]
    # The geometry the constants gave (before they became fields), read back from the model.
    model = build_scene()
    t, w, h = 0.04, 1.13, 2.025
    np.testing.assert_array_equal(model.geom(C.DOOR_LEAF_GEOM).size, [w / 2, t / 2, h / 2])
    assert model.body(C.DOOR_BODY).pos[0] == t
    assert model.body(C.HANDLE_BODY).pos[1] == -t  # the door-local frame (handle on the right)
    assert model.body(C.HANDLE_BODY).pos[0] == pytest.approx(S.DOOR_GAP + w - 0.065, abs=1e-12)
    assert model.geom(C.HANDLE_NECK_GEOM).size[0] == 0.012
    np.testing.assert_array_equal(model.geom(C.HANDLE_LEVER_GEOM).size[:2], [0.011, 0.065])
    assert model.geom(C.HANDLE_ROSE_GEOM).size[0] == 0.028
    assert model.jnt_stiffness[model.joint(C.DOOR_HINGE).id] == 12.0
    assert model.qpos_spring[model.joint(C.DOOR_HINGE).qposadr[0]] == -0.35


# -- the scene really changes, and stands without warnings ------------------------------
def _geometry_of(model: mujoco.MjModel, name: str) -> float:
    """The quantity ``name`` sets, read back from the compiled model."""
    if name == "door_thickness":
        return 2.0 * float(model.geom(C.DOOR_LEAF_GEOM).size[1])
    if name == "handle_backset":
        leaf_end = float(model.geom(C.DOOR_LEAF_GEOM).pos[0] + model.geom(C.DOOR_LEAF_GEOM).size[0])
        return leaf_end - float(model.body(C.HANDLE_BODY).pos[0])
    if name == "handle_lever_length":
        return 2.0 * float(model.geom(C.HANDLE_LEVER_GEOM).size[1])
    if name == "handle_neck_radius":
        return float(model.geom(C.HANDLE_NECK_GEOM).size[0])
    if name == "handle_lever_radius":
        return float(model.geom(C.HANDLE_LEVER_GEOM).size[0])
    if name == "handle_rose_radius":
        return float(model.geom(C.HANDLE_ROSE_GEOM).size[0])
    assert name == "closer_preload"
    return -float(model.qpos_spring[model.joint(C.DOOR_HINGE).qposadr[0]])


@pytest.mark.parametrize(("name", "end"), ENDS, ids=[f"{n}-{'lo' if e == 0 else 'hi'}" for n, e in ENDS])
def test_each_end_of_each_range_builds_a_scene_that_changes_and_stands_without_warnings(
    name: str, end: int
) -> None:
    value = GEOMETRY_FIELDS[name][1][end]
    physics = standing_physics(**{name: value})
    model, data = physics.model, physics.data
    assert _geometry_of(model, name) == pytest.approx(value, abs=1e-12)
    assert _geometry_of(build_scene(), name) == pytest.approx(GEOMETRY_FIELDS[name][0], abs=1e-12)
    if name == "door_thickness":
        # At home (door shut): the robot-side face stays the door plane; the hinge (far face),
        # the bolt and its strike (mid-thickness) move.
        leaf = model.geom(C.DOOR_LEAF_GEOM).id
        assert data.geom_xpos[leaf][0] == pytest.approx(value / 2, abs=1e-9)  # faces at x = 0 and value
        assert model.body(C.DOOR_BODY).pos[0] == value
        assert data.xpos[model.body(C.BOLT_BODY).id][0] == pytest.approx(value / 2, abs=1e-9)
        strike = data.geom_xpos[model.geom(C.STRIKE_GEOM).id]
        default_strike = standing_physics().data.geom_xpos[model.geom(C.STRIKE_GEOM).id]
        assert strike[0] - default_strike[0] == pytest.approx((value - S.LEAF_THICKNESS) / 2, abs=1e-9)
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert warnings_raised(data) == {}
    assert np.all(np.isfinite(data.qpos)) and physics.loop_gap() < 1e-4


def _latch_check(physics: HexdoorPhysics) -> tuple[float, float]:
    """(widest door angle pushed at the handle with the handle free, the same with it turned)."""
    run = door_driver(physics)
    return run(1.0, 100.0, 0.0), run(2.5, 60.0, 4.0)


LATCH_DOORS = [
    {"door_thickness": 0.035},
    {"door_thickness": 0.054},
    {"closer_preload": 1.5},
    HANDLE_ENDS[0],
    HANDLE_ENDS[1],
]


@pytest.mark.parametrize("door", LATCH_DOORS, ids=["thin", "thick", "preload-1.5", "handle-lo", "handle-hi"])
def test_the_latch_holds_and_the_handle_releases_it_at_the_ends(door: dict[str, float]) -> None:
    physics = standing_physics(**door)
    held, opened = _latch_check(physics)
    assert held < 2e-3  # bolt play only
    assert opened > np.deg2rad(60.0)  # the handle at its stop pulls the bolt: the door opens
    assert warnings_raised(physics.data) == {}


def test_the_closer_preload_is_the_holding_torque() -> None:
    for preload in (0.0, 1.5):
        model = build_scene(closer_preload=preload, latch=False)
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key(C.HOME_KEY).id)
        mujoco.mj_forward(model, data)
        dof = model.joint(C.DOOR_HINGE).dofadr[0]
        sign = model.jnt_axis[model.joint(C.DOOR_HINGE).id][2]
        # The passive spring torque at the closed stop: stiffness * preload, towards closing.
        assert -sign * data.qfrc_spring[dof] == pytest.approx(12.0 * preload, abs=1e-9)


# -- the draws of existing suites stay as they were ---------------------------------
def test_the_suites_draw_what_they_drew_before_the_geometry_fields() -> None:
    # Drawn by the code before these fields existed (commit 71cda56), seed 12345: the `broad`
    # suite with a rule for `handle_jammed` (the first later field), three samples and the next
    # number of the stream.  No suite older than the fields names one, so none of them draws the
    # new call (``envelope``, added with them, does).
    dist = SUITES["broad"].with_rules(choice={"handle_jammed": (False, True)})
    rng = np.random.default_rng(12345)
    got = [dist.sample(rng) for _ in range(3)]
    assert [s.handle_jammed for s in got] == [False, True, False]
    assert [s.door_width for s in got] == [1.211882742916513, 1.1430935130965485, 1.3175087490763957]
    assert [s.lateral_offset for s in got] == [0.09830875358718982, -0.37053092382279973, -0.4949776662828682]
    assert int(rng.integers(2**63)) == 2403419021877873444
    for name in ("paper", "wide", "blocked", "broad"):
        suite = SUITES[name]
        names = set(suite.uniform) | set(suite.choice) | set(suite.fixed)
        assert not names & set(GEOMETRY_FIELDS), name
    envelope = SUITES["envelope"]
    assert set(GEOMETRY_FIELDS) <= set(envelope.uniform)


def test_a_geometry_rule_draws_its_own_call_without_moving_the_other_fields() -> None:
    plain = paper_distribution().with_rules(choice={"handle_jammed": (False, True)})
    varied = plain.with_rules(
        uniform={"handle_lever_length": (0.10, 0.15), "door_thickness": (0.035, 0.054)},
        choice={"handle_backset": (0.05, 0.06, 0.07)},
    )
    a = [plain.sample(np.random.default_rng(seed)) for seed in range(50)]
    b = [varied.sample(np.random.default_rng(seed)) for seed in range(50)]
    geometry = ("handle_lever_length", "door_thickness", "handle_backset")
    for x, y in zip(a, b, strict=True):
        assert x == y.replace(**{n: getattr(Scenario(), n) for n in geometry})
    lengths = [s.handle_lever_length for s in b]
    assert min(lengths) >= 0.10 and max(lengths) <= 0.15 and max(lengths) - min(lengths) > 0.03
    assert {s.handle_backset for s in b} == {0.05, 0.06, 0.07}


# -- the phase env and the expert follow the handle -----------------------------------
def test_the_phase_env_reads_the_handle_from_the_model() -> None:
    from eval.stats import handle_lateral_offset
    from hexdoor_env.handle_pose import HandleIds, handle_axis_y

    ids = HandleIds.of(build_scene(**HANDLE_ENDS[1])).sizes
    assert (ids.neck_length, ids.neck_radius, ids.lever_length, ids.lever_radius) == pytest.approx(
        (S.HANDLE_NECK_LENGTH, 0.0125, 0.15, 0.0125), abs=1e-12
    )
    default = HandleIds.of(build_scene()).sizes
    assert (default.neck_length, default.neck_radius, default.lever_length, default.lever_radius) == (
        S.HANDLE_NECK_LENGTH,
        S.HANDLE_NECK_RADIUS,
        S.HANDLE_LEVER_LENGTH,
        S.HANDLE_LEVER_RADIUS,
    )
    s = Scenario(handle_backset=0.05)
    assert handle_axis_y(s) == pytest.approx(-(1.13 / 2 - 0.05))
    assert handle_lateral_offset(s.to_dict()) == pytest.approx(1.13 / 2 - 0.05)
    old_record = {k: v for k, v in Scenario().to_dict().items() if k not in GEOMETRY_FIELDS}
    assert handle_lateral_offset(old_record) == pytest.approx(1.13 / 2 - S.HANDLE_BACKSET)


@pytest.mark.parametrize("end", (0, 1), ids=("handle-lo", "handle-hi"))
def test_the_expert_locates_the_handle_at_each_end_of_the_ranges(end: int) -> None:
    import gymnasium as gym

    from hexdoor_env.phase_envs import LOCATE_HANDLE_ID, register_phase_envs
    from policies.expert import ExpertPolicy
    from policies.expert_warm_start import warm_start

    register_phase_envs()
    env = gym.make(LOCATE_HANDLE_ID)
    obs, info = env.reset(seed=1, options={"scenario": HANDLE_ENDS[end]})
    assert env.unwrapped.scenario.handle_lever_length == HANDLE_ENDS[end]["handle_lever_length"]
    expert = ExpertPolicy()
    warm_start(expert, env, obs)
    for _ in range(6000):
        obs, _, terminated, truncated, info = env.step(expert.act(obs))
        if terminated or truncated:
            break
    assert info["termination"] == "success" and info["is_success"]
    assert info["peak_tool_force"] < 250.0
    env.close()
