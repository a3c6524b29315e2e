"""The compiled scene: stands, stays closed, names everything, rejects bad parameters."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hexdoor_env import DEFAULT_GEOMETRY
from hexdoor_env import constants as C
from hexdoor_env.physics import HexdoorPhysics
from hexdoor_env.ft_sensor import contact_wrench
from hexdoor_env.scene import DoorParameters, build_scene
from tests.helpers import (
    door_driver,
    push_door_at,
    settle,
    stand_under_small_random_control,
    standing_physics,
    warnings_raised,
)

SCENES = [
    {},
    {"handle_side": "left"},
    {"latch": False},
    {"locked": True},
    {"door_width": 1.0, "door_height": 1.9, "handle_height": 0.99},
    {"door_width": 1.4, "door_height": 2.2, "handle_height": 1.03, "closer_stiffness": 30.0},
]


@pytest.mark.parametrize("door", SCENES, ids=[str(s) or "default" for s in SCENES])
def test_scene_stands_5s_under_small_random_control_without_warnings(door: dict[str, object]) -> None:
    physics = standing_physics(**door)
    data = physics.data
    z0 = physics.body_height()
    worst_gap = stand_under_small_random_control(physics, segments=50)
    assert warnings_raised(data) == {}
    assert abs(physics.body_height() - z0) < 5e-3
    assert worst_gap < 1e-4
    assert np.all(np.isfinite(data.qpos))


def test_home_keyframe_closes_every_loop() -> None:
    physics = standing_physics()
    assert physics.loop_gap() < 1e-9
    np.testing.assert_allclose(physics.chain_lengths(), DEFAULT_GEOMETRY.home_lengths, atol=1e-12)
    feet = physics.feet_world()
    np.testing.assert_allclose(feet[:, 2], DEFAULT_GEOMETRY.foot_radius, atol=1e-9)


def test_every_element_is_named() -> None:
    model = build_scene(locked=True)
    kinds = {
        "body": (model.nbody, mujoco.mjtObj.mjOBJ_BODY),
        "joint": (model.njnt, mujoco.mjtObj.mjOBJ_JOINT),
        "geom": (model.ngeom, mujoco.mjtObj.mjOBJ_GEOM),
        "site": (model.nsite, mujoco.mjtObj.mjOBJ_SITE),
        "actuator": (model.nu, mujoco.mjtObj.mjOBJ_ACTUATOR),
        "sensor": (model.nsensor, mujoco.mjtObj.mjOBJ_SENSOR),
        "equality": (model.neq, mujoco.mjtObj.mjOBJ_EQUALITY),
        "tendon": (model.ntendon, mujoco.mjtObj.mjOBJ_TENDON),
        "camera": (model.ncam, mujoco.mjtObj.mjOBJ_CAMERA),
        "light": (model.nlight, mujoco.mjtObj.mjOBJ_LIGHT),
    }
    unnamed = []
    for kind, (count, obj) in kinds.items():
        for i in range(1 if kind == "body" else 0, count):  # body 0 is the world
            if not mujoco.mj_id2name(model, obj, i):
                unnamed.append(f"{kind} {i}")
    assert unnamed == []
    for name in (*C.ACTUATORS, *C.SLIDE_JOINTS, *C.LENGTH_SENSORS, *C.FOOT_SITES):
        assert (
            mujoco.mj_name2id(
                model,
                mujoco.mjtObj.mjOBJ_ACTUATOR
                if name.endswith("_act")
                else mujoco.mjtObj.mjOBJ_JOINT
                if name.endswith("_slide")
                else mujoco.mjtObj.mjOBJ_SENSOR
                if name.endswith("_length")
                else mujoco.mjtObj.mjOBJ_SITE,
                name,
            )
            >= 0
        ), name


def test_model_has_18_length_actuators_and_12_loop_closures() -> None:
    model = build_scene()
    assert model.nu == 18
    assert model.neq == 12
    for name in C.ACTUATORS:
        act = model.actuator(name)
        assert model.jnt_type[act.trnid[0]] == mujoco.mjtJoint.mjJNT_SLIDE


@pytest.mark.parametrize("side", ["right", "left"])
def test_latched_door_holds_push_then_opens_with_handle_and_relatches(side: str) -> None:
    physics = standing_physics(handle_side=side)
    run = door_driver(physics)

    assert run(2.0, 100.0, 0.0) < 2e-3  # bolt play only
    assert run(2.5, 60.0, 4.0) > np.deg2rad(60.0)  # handle at its stop: the door opens
    assert physics.handle_angle() == pytest.approx(0.8, abs=0.02)
    run(1.0, 0.0, 0.0)
    assert abs(physics.handle_angle()) < 0.02  # spring return to rest
    run(5.0, 0.0, 0.0)  # the closer shuts it
    assert abs(physics.door_angle()) < 2e-3
    assert abs(physics.bolt_retraction()) < 1e-3  # bolt back out
    assert run(2.0, 100.0, 0.0) < 2e-3  # re-latched
    assert warnings_raised(physics.data) == {}


def _push_at_the_handle_with_it_turned(physics: HexdoorPhysics, push: float, steps: int = 2000) -> float:
    """Push the leaf at the handle (N) with 4 N m on the handle for ``steps`` ticks; the widest door angle."""
    data = physics.data
    axis = data.site_xpos[physics.handle_axis_site_id].copy()
    handle_dof = physics.model.joint(C.HANDLE_HINGE).dofadr[0]
    widest = 0.0
    for _ in range(steps):
        data.xfrc_applied[:] = 0.0
        push_door_at(physics, np.array([0.0, axis[1], axis[2]]), np.array([push, 0.0, 0.0]))
        data.qfrc_applied[handle_dof] = 4.0  # enough to turn a free handle to its 0.8 rad stop
        mujoco.mj_step(physics.model, data)
        widest = max(widest, physics.door_angle())
    return widest


def test_locked_door_stays_shut_with_the_handle_turned() -> None:
    physics = standing_physics(locked=True)
    widest = _push_at_the_handle_with_it_turned(physics, 150.0)
    assert physics.handle_angle() > 0.7
    assert widest < 3e-3


def test_a_jammed_handle_turns_only_its_free_play_and_the_latch_holds() -> None:
    from hexdoor_env.scene import HANDLE_JAM_PLAY, LATCH_CAM_GAIN, LATCH_CAM_SLACK

    physics = standing_physics(handle_jammed=True)
    widest = _push_at_the_handle_with_it_turned(physics, 100.0)
    # At its stop (the soft limit gives ~0.02 rad under 4 N m), short of where the cam meets the bolt.
    assert HANDLE_JAM_PLAY - 0.01 < physics.handle_angle() < LATCH_CAM_SLACK / LATCH_CAM_GAIN
    assert abs(physics.bolt_retraction()) < 1e-3
    assert widest < 3e-3
    assert warnings_raised(physics.data) == {}


def test_unlatched_door_swings_open_under_a_push() -> None:
    physics = standing_physics(latch=False)
    axis = physics.data.site_xpos[physics.handle_axis_site_id].copy()
    for _ in range(1500):
        physics.data.xfrc_applied[:] = 0.0
        push_door_at(physics, np.array([0.0, axis[1], axis[2]]), np.array([40.0, 0.0, 0.0]))
        mujoco.mj_step(physics.model, physics.data)
    assert physics.door_angle() > 0.3


def test_ft_sensor_reads_a_known_force_at_the_tool_tip() -> None:
    physics = standing_physics()
    data = physics.data
    settle(physics, 0.5)
    applied_world = np.array([-50.0, 20.0, -30.0])  # N, e.g. a door pushing back on the tool
    tip = data.site_xpos[physics.tool_tip_site_id].copy()
    readings = []
    for _ in range(1000):
        data.xfrc_applied[:] = 0.0
        data.xfrc_applied[physics.tool_id, :3] = applied_world
        data.xfrc_applied[physics.tool_id, 3:] = np.cross(tip - data.xipos[physics.tool_id], applied_world)
        mujoco.mj_step(physics.model, data)
        mujoco.mj_forward(physics.model, data)
        raw_f, raw_t = physics.ft_raw()
        pose = physics.body_pose()
        readings.append(contact_wrench(raw_f, raw_t, pose[:3, :3], physics.tool_mass, physics.tool_com_rcs))
    wrench = np.mean(readings[-200:], axis=0)
    # Expected: the applied force in RCS axes (X right = -y_w, Y up = z_w, Z back = -x_w).
    site_rot = data.site_xmat[physics.ft_site_id].reshape(3, 3)
    expected_force = site_rot.T @ applied_world
    np.testing.assert_allclose(expected_force, [-20.0, -30.0, 50.0], atol=1.0)  # frame sanity
    assert np.linalg.norm(wrench[:3] - expected_force) < 0.02 * np.linalg.norm(applied_world)
    lever = site_rot.T @ (tip - data.site_xpos[physics.ft_site_id])
    expected_torque = np.cross(lever, expected_force)
    assert np.linalg.norm(wrench[3:] - expected_torque) < 0.02 * np.linalg.norm(expected_torque)


def test_ft_sensor_reads_zero_contact_when_standing_free() -> None:
    physics = standing_physics()
    settle(physics, 0.5)
    raw_f, raw_t = physics.ft_raw()
    wrench = contact_wrench(
        raw_f, raw_t, physics.body_pose()[:3, :3], physics.tool_mass, physics.tool_com_rcs
    )
    assert np.linalg.norm(wrench[:3]) < 0.05
    assert np.linalg.norm(raw_f) == pytest.approx(physics.tool_mass * 9.81, rel=1e-3)


@pytest.mark.parametrize(
    ("params", "fragment"),
    [
        ({"door_width": 0.9}, "door_width=0.9 outside the allowed range"),
        ({"door_width": -1.0}, "door_width=-1.0"),
        ({"handle_height": 1.5}, "handle_height=1.5 outside the allowed range"),
        ({"door_height": -2.0}, "door_height=-2.0"),
        ({"closer_stiffness": -1.0}, "closer_stiffness=-1.0"),
        ({"handle_side": "up"}, "handle_side='up'"),
        ({"door_colour": "red"}, "unknown door parameter"),
        ({"door_width": float("nan")}, "door_width=nan"),
    ],
)
def test_bad_parameters_raise_a_clear_error(params: dict[str, object], fragment: str) -> None:
    with pytest.raises(ValueError, match=fragment.replace("(", r"\(").replace(".", r"\.")):
        build_scene(**params)  # type: ignore[arg-type]


def test_parameter_ranges_cover_the_paper_setting() -> None:
    ranges = DoorParameters.ranges()
    lo, hi = ranges["handle_height"]
    assert lo <= 0.99 and hi >= 1.03
    lo, hi = ranges["door_width"]
    assert lo <= 1.0 <= 1.13 <= hi
    assert DEFAULT_GEOMETRY.robot_width < 1.0


def test_standing_robot_does_not_creep_under_a_steady_sideways_push_at_the_tool() -> None:
    # MuJoCo's soft friction slips slowly under a steady tangential load.  Measured in this test:
    # pyramidal cones 14.4 mm and 2.0 deg in 5 s, elliptic with impratio 1 7.0 mm and 0.98 deg,
    # the model (elliptic, impratio 5) 1.4 mm and 0.21 deg (hexdoor_env/assets/README.md).
    physics = standing_physics()
    m, d = physics.model, physics.data
    settle(physics, 0.5)
    start = d.xpos[physics.torso_id].copy()
    rot = d.xmat[physics.torso_id].reshape(3, 3)
    heading0 = float(np.arctan2(rot[1, 0], rot[0, 0]))
    d.xfrc_applied[physics.tool_id, :3] = [0.0, 40.0, 0.0]  # world y: sideways, 40 N
    settle(physics, 0.5)  # the contacts take up the load elastically
    loaded = d.xpos[physics.torso_id].copy()
    settle(physics, 5.0)
    creep_mm = 1000.0 * float(np.linalg.norm((d.xpos[physics.torso_id] - loaded)[:2]))
    rot = d.xmat[physics.torso_id].reshape(3, 3)
    turn_deg = abs(float(np.degrees(np.arctan2(rot[1, 0], rot[0, 0]) - heading0)))
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert creep_mm < 3.0, f"body crept {creep_mm:.2f} mm in 5 s under 40 N"
    assert turn_deg < 0.4, f"body turned {turn_deg:.3f} deg in 5 s under 40 N"
    assert float(np.linalg.norm((loaded - start)[:2])) < 0.005  # the elastic take-up is small too
    assert not warnings_raised(d)
