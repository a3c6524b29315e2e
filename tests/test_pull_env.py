"""``HexDoor-v0`` at a pull door: the leaf's force on the robot's body and legs, and its limit.

A pull leaf swings toward the robot and can press on its legs and body, forces the F/T sensor
does not carry.  The env reports the largest such contact force of each step
(``info["leaf_body_force"]``, N) and of the episode (``info["peak_leaf_body_force"]``) and ends
the episode as ``force_limit`` above ``leaf_force_limit`` (250 N).  The leaf is driven by a torque
on its hinge (``qfrc_applied``) into the standing robot (zero action).  The robot stands at a
start the ``paper`` suite can draw (yaw 30 deg, centred, the tool tip 0.3 m from the door), where
the opening leaf first meets the latch-side front leg's strut ``L2_c3_piston`` (at 38.5 deg),
not the tool.  The door has no latch, so no handle has to be turned.  The values quoted are
those this code measured (mujoco 4.1.0).
"""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import hexdoor_env  # noqa: F401  (registers HexDoor-v0)
from hexdoor_env import constants as C
from hexdoor_env.door_env import DEFAULT_LEAF_FORCE_LIMIT, HexDoorEnv
from hexdoor_env.scenario import Scenario, paper_distribution

#: A start where the opening pull leaf meets a leg strut first (38.5 deg), not the tool.
LEG_FIRST = {
    "opening": "pull",
    "latch": False,
    "handle_side": "right",
    "door_yaw_deg": 30.0,
    "lateral_offset": 0.0,
    "door_distance": 0.30,
    "handle_height": 1.01,
    "ft_noise_std": 0.0,
}
STILL = np.zeros(6)
STRUT = "L2_c3_piston"


def _env(**kwargs: object) -> HexDoorEnv:
    return gym.make("HexDoor-v0", **kwargs).unwrapped  # type: ignore[return-value]


def _place_leaf(env: HexDoorEnv, angle_deg: float) -> None:
    """Set the (unlatched) leaf at rest at ``angle_deg`` (open toward the robot)."""
    physics = env.physics
    assert physics is not None
    physics.data.qpos[physics.door_qpos] = math.radians(angle_deg)
    physics.data.qvel[physics.model.joint(C.DOOR_HINGE).dofadr[0]] = 0.0
    mujoco.mj_forward(physics.model, physics.data)


def _step_with_hinge_torque(env: HexDoorEnv, torque: float) -> dict[str, object]:
    physics = env.physics
    assert physics is not None
    physics.data.qfrc_applied[physics.model.joint(C.DOOR_HINGE).dofadr[0]] = torque
    _, _, terminated, truncated, info = env.step(STILL)
    assert terminated == (info["termination"] is not None) and not truncated
    return info


def _strut_force(env: HexDoorEnv) -> float:
    """The normal force (N) of the leaf's contacts with the strut now, counted independently."""
    physics = env.physics
    assert physics is not None
    m, d = physics.model, physics.data
    leaf, strut = m.geom(C.DOOR_LEAF_GEOM).id, m.geom(STRUT).id
    total, f6 = 0.0, np.zeros(6)
    for i in range(d.ncon):
        if {int(d.contact.geom1[i]), int(d.contact.geom2[i])} == {leaf, strut}:
            mujoco.mj_contactForce(m, d, i, f6)
            total += float(f6[0])
    return total


def test_a_pull_leaf_pressed_on_a_leg_is_measured_and_past_250_n_stops_the_episode() -> None:
    env = _env()
    _, info = env.reset(seed=0, options={"scenario": LEG_FIRST})
    assert info["leaf_body_force"] == 0.0 and info["peak_leaf_body_force"] == 0.0
    assert info["force_limit_by"] == ""
    assert env.leaf_force_limit == DEFAULT_LEAF_FORCE_LIMIT == 250.0
    _place_leaf(env, 38.3)  # 0.2 deg short of the strut
    # 20 N m against the closer's 12.3 N m and the hinge's 0.5 N m friction: the leaf comes to
    # rest on the strut about 1 m from the hinge.  Measured: 7.79 N after 1 s (the strut's own
    # contacts 7.79 N), the tool 1e-4 N; the touch itself 38 N (the leaf at 0.06 rad/s).
    for _ in range(50):
        info = _step_with_hinge_torque(env, 20.0)
        assert info["termination"] is None
    held = float(info["leaf_body_force"])  # type: ignore[arg-type]
    assert 5.0 < held < 12.0
    assert held == pytest.approx(_strut_force(env), rel=0.02)  # the strut carries it all
    assert float(info["step_peak_tool_force"]) < 2.0  # type: ignore[arg-type]  # the sensor misses it
    assert float(info["peak_leaf_body_force"]) >= held  # type: ignore[arg-type]
    assert math.degrees(float(info["door_angle"])) == pytest.approx(38.5, abs=0.3)  # type: ignore[arg-type]
    # Pressing harder, 10 N m more each step: about 0.9 N more on the strut per N m, until the
    # limit ends the episode (measured: at 290 N m, 250.2 N on the strut, the tool 0.07 N, the
    # robot pushed back 0.8 mm).
    torque, last = 20.0, held
    while True:
        torque += 10.0
        info = _step_with_hinge_torque(env, torque)
        force = float(info["leaf_body_force"])  # type: ignore[arg-type]
        if info["termination"] is not None:
            break
        assert last < force < DEFAULT_LEAF_FORCE_LIMIT
        last = force
        assert torque < 400.0
    assert info["termination"] == "force_limit" and not info["is_success"]
    assert info["force_limit_by"] == "leaf"
    assert force > DEFAULT_LEAF_FORCE_LIMIT
    assert float(info["peak_leaf_body_force"]) == pytest.approx(force)  # type: ignore[arg-type]
    assert float(info["step_peak_tool_force"]) < 10.0  # type: ignore[arg-type]  # not the tool's limit
    assert 240.0 < torque < 340.0


def test_the_limit_is_an_argument() -> None:
    env = _env(leaf_force_limit=120.0)
    env.reset(seed=0, options={"scenario": LEG_FIRST})
    _place_leaf(env, 38.3)
    torque, info = 20.0, {}
    for _ in range(30):  # the touch itself (the leaf at about 0.1 rad/s) stays below 120 N
        info = _step_with_hinge_torque(env, torque)
        if info["termination"] is not None:
            break
        torque += 10.0
    assert info["termination"] == "force_limit"
    assert 120.0 < float(info["leaf_body_force"]) < 140.0  # type: ignore[arg-type]
    assert 120.0 < torque < 180.0
    with pytest.raises(ValueError, match="leaf_force_limit"):
        HexDoorEnv(leaf_force_limit=0.0)


@pytest.mark.parametrize(
    ("start", "angle_deg", "touched"),
    [
        # The robot straight in front of the door: the leaf meets the tool's rods first.
        ({"door_yaw_deg": 0.0}, 28.5, {"tool_horizontal_rod", "tool_vertical_rod"}),
        # Turned 45 deg and 0.3 m toward the hinge: the leaf meets a foot first.
        ({"door_yaw_deg": 45.0, "lateral_offset": 0.3}, 42.6, {"L2_foot"}),
    ],
    ids=["tool", "foot"],
)
def test_the_tool_and_the_feet_do_not_count(
    start: dict[str, float], angle_deg: float, touched: set[str]
) -> None:
    env = _env()
    env.reset(seed=0, options={"scenario": {**LEG_FIRST, **start}})
    _place_leaf(env, angle_deg)
    physics = env.physics
    assert physics is not None
    m, d = physics.model, physics.data
    leaf = m.geom(C.DOOR_LEAF_GEOM).id
    names, pressed, f6 = set(), 0.0, np.zeros(6)
    for i, (g1, g2) in enumerate(d.contact.geom[: d.ncon].tolist()):
        if leaf in (g1, g2):
            other = m.geom(g2 if g1 == leaf else g1).name
            names.add(other)
            if other in touched:
                mujoco.mj_contactForce(m, d, i, f6)
                pressed += float(f6[0])
    assert names - {C.DOOR_STOP_GEOM} == touched
    assert pressed > 1.0  # the leaf presses on them ...
    assert physics.leaf_body_force() == 0.0  # ... and none of it counts
    # The same leaf pressed into the strut (yaw 30 deg): counted.
    env.reset(seed=0, options={"scenario": LEG_FIRST})
    _place_leaf(env, 38.7)
    assert env.physics is not None and env.physics.leaf_body_force() > 10.0


def test_a_push_door_is_not_watched_its_info_is_exactly_zero() -> None:
    env = _env()
    _, info = env.reset(seed=0, options={"scenario": {**LEG_FIRST, "opening": "push"}})
    for _ in range(3):
        _, _, _, _, info = env.step(STILL)
        assert info["leaf_body_force"] == 0.0 and info["peak_leaf_body_force"] == 0.0
    assert not env._watch_leaf
    # Drawing push or pull doors (the mixed suite's rule): watched exactly at the pull doors.
    env = _env(scenario_distribution=paper_distribution().with_rules(choice={"opening": ("push", "pull")}))
    seen = set()
    for seed in range(4):
        env.reset(seed=seed)
        assert env._watch_leaf == (env.scenario.opening == "pull")
        seen.add(env.scenario.opening)
    assert seen == {"push", "pull"}
    assert Scenario(**env.scenario.to_dict()) == env.scenario


@pytest.mark.parametrize("opening", ["push", "pull"])
def test_the_door_search_counts_a_pull_doors_stop_as_door(opening: str) -> None:
    """``HexDoorLocateDoor-v0``'s touch reward counts the door's geoms: a pull door's solid stop
    is one of them; a push door has none."""
    env = gym.make(
        "HexDoorLocateDoor-v0",
        scenario_distribution=paper_distribution().with_rules(fixed={"opening": opening}),
    )
    env.reset(seed=0)
    inner = env.unwrapped
    model = inner.physics.model
    door = inner._element_ids()["door_geoms"]
    names = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) for i in np.flatnonzero(door)}
    assert names == {C.DOOR_LEAF_GEOM, "wall_left", "wall_right", "wall_header"} | (
        {C.DOOR_STOP_GEOM} if opening == "pull" else set()
    )
    env.close()
