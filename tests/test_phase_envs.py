"""Phase envs (HexDoorLocateHandle-v0, HexDoorLocateDoor-v0): API, start states, success, estimates."""

from __future__ import annotations

import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

import hexdoor_env  # noqa: F401  (registers HexDoor-v0)
from hexdoor_env import frames
from hexdoor_env.door_env import OBSERVATION_SIZE
from hexdoor_env.handle_pose import HandleFrame, handle_axis_y, handle_turning_pose, handle_turning_tip
from hexdoor_env.phase_envs import (
    LOCATE_DOOR_ID,
    LOCATE_DOOR_STEPS,
    LOCATE_HANDLE_ID,
    LOCATE_HANDLE_STEPS,
    HexDoorLocateDoorEnv,
    HexDoorLocateHandleEnv,
    register_phase_envs,
)
from hexdoor_env.touches import TouchDetector, fit_plane_normal, observed_tool_tip
from hexdoor_env.scenario import Scenario
from hexdoor_env.scene import HANDLE_NECK_LENGTH

register_phase_envs()
PHASE_IDS = (LOCATE_HANDLE_ID, LOCATE_DOOR_ID)
FORWARD = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])


def make(env_id: str, **kwargs: object) -> gym.Env:
    return gym.make(env_id, **kwargs).unwrapped


# ---------------------------------------------------------------------------
# Gymnasium / SB3 conventions (check_env on every id: tests/test_conformance.py)
# ---------------------------------------------------------------------------
def test_registration_is_idempotent_and_sets_the_horizons() -> None:
    register_phase_envs()
    assert gym.spec(LOCATE_HANDLE_ID).max_episode_steps == LOCATE_HANDLE_STEPS == 12000
    assert gym.spec(LOCATE_DOOR_ID).max_episode_steps == LOCATE_DOOR_STEPS == 4000
    assert isinstance(make(LOCATE_HANDLE_ID), HexDoorLocateHandleEnv)
    assert isinstance(make(LOCATE_DOOR_ID), HexDoorLocateDoorEnv)


@pytest.mark.parametrize("env_id", PHASE_IDS)
def test_reward_is_the_sum_of_its_terms_and_info_keys_are_stable(env_id: str) -> None:
    env = make(env_id)
    obs, info0 = env.reset(seed=0, options={"scenario": {"ft_noise_std": 0.5}})
    assert obs.shape == (OBSERVATION_SIZE,) and sum(env.observation_structure.values()) == OBSERVATION_SIZE
    names = {k for k in info0 if k.startswith("reward_")}
    assert len(names) >= 3
    rng = np.random.default_rng(0)
    for _ in range(120):
        action = rng.uniform(-0.5, 0.5, 6)
        action[2] = -0.8  # towards the door, so contact terms are exercised
        action[3:] = 0.0
        obs, reward, terminated, truncated, info = env.step(action)
        assert set(info) == set(info0)
        assert reward == pytest.approx(sum(v for k, v in info.items() if k.startswith("reward_")), abs=1e-9)
        assert {k for k in info if k.startswith("reward_")} == names
        if terminated or truncated:
            break


def test_same_seed_same_start_and_pickling_keeps_the_arguments() -> None:
    env = make(LOCATE_HANDLE_ID, handle_distance=(0.2, 0.9), success_hold_steps=3)
    a, info_a = env.reset(seed=7)
    b, info_b = env.reset(seed=7)
    np.testing.assert_array_equal(a, b)
    assert info_a["scenario"] == info_b["scenario"]
    clone = pickle.loads(pickle.dumps(env))
    assert isinstance(clone, HexDoorLocateHandleEnv)
    assert clone.handle_distance == (0.2, 0.9) and clone.success_hold_steps == 3
    door = pickle.loads(pickle.dumps(make(LOCATE_DOOR_ID, n_touches=4)))
    assert isinstance(door, HexDoorLocateDoorEnv) and door.n_touches == 4


# ---------------------------------------------------------------------------
# LocateHandle: start state and the turning-pose predicate
# ---------------------------------------------------------------------------
def test_locate_handle_starts_aligned_near_the_door_with_the_handle_to_one_side() -> None:
    env = make(LOCATE_HANDLE_ID)
    for seed in range(4):
        obs, info = env.reset(seed=seed)
        s = info["scenario"]
        assert s["door_yaw_deg"] == 0.0
        assert 0.10 <= s["door_distance"] <= 0.13
        offset = info["handle_offset"]
        assert 0.1 - 1e-9 <= abs(offset) <= 1.5 + 1e-9
        assert offset == pytest.approx(handle_axis_y(Scenario.from_dict(s)) - s["lateral_offset"])
        tip = info["tool_tip_world"]
        assert tip[0] == pytest.approx(-s["door_distance"], abs=3e-3)  # the door plane is x = 0
        assert tip[1] == pytest.approx(s["lateral_offset"], abs=3e-3)
        assert not info["turning_pose"] and not info["is_success"]
        np.testing.assert_allclose(obs[9:15], [1, 0, 0, 0, 1, 0], atol=1e-3)  # odometry = start frame
    _, info = env.reset(seed=0, options={"scenario": {"lateral_offset": 0.3, "handle_side": "left"}})
    assert info["scenario"]["lateral_offset"] == 0.3
    assert info["handle_offset"] == pytest.approx(1.13 / 2 - 0.065 - 0.3)


@pytest.mark.parametrize("approach", ["lever", "neck"])
def test_lateral_offset_sampler_stays_in_range_on_the_chosen_side(approach: str) -> None:
    env = make(LOCATE_HANDLE_ID, approach=(approach,))
    offsets = []
    for side in ("left", "right"):
        scenario = Scenario(handle_side=side)
        y_handle = handle_axis_y(scenario)
        for pick in (0.1, 0.9):
            for u in np.linspace(0.0, 1.0, 11):
                y = env._lateral_offset(scenario, pick, float(u))
                assert -1.5 <= y <= 1.5
                offset = y_handle - y  # + = handle on the robot's left
                assert 0.1 - 1e-9 <= abs(offset) <= 1.5 + 1e-9
                # The lever points from the axis to the door centre: approached from the lever side,
                # a right-hand handle is on the robot's right.
                on_right = offset < 0.0
                assert on_right == ((side == "right") == (approach == "lever"))
                offsets.append(offset)
    assert min(offsets) < 0.0 < max(offsets)  # the handle appears on the robot's left and right


def _right_handle() -> HandleFrame:
    """A closed door's right-hand lever at 1.01 m (world axes: out = -x, lever towards +y)."""
    face = np.array([0.0, -0.5, 1.01])
    out = np.array([-1.0, 0.0, 0.0])
    return HandleFrame(
        face_point=face,
        axis_point=face + HANDLE_NECK_LENGTH * out,
        out=out,
        lever=np.array([0.0, 1.0, 0.0]),
        up=np.array([0.0, 0.0, 1.0]),
    )


def _turned(frame: HandleFrame, angle: float) -> HandleFrame:
    """The lever turned down by ``angle`` about the handle axis."""
    c, s = math.cos(angle), math.sin(angle)
    lever = c * frame.lever - s * frame.up
    up = s * frame.lever + c * frame.up
    return HandleFrame(frame.face_point, frame.axis_point, frame.out, lever, up)


def test_turning_pose_predicate_on_ground_truth_positions() -> None:
    frame = _right_handle()
    up = np.array([0.0, 0.0, 1.0])
    goal = handle_turning_tip(frame)
    # Point G: rod in the gap, 25 mm from the door, horizontal rod on the lever 70 mm from the axis.
    np.testing.assert_allclose(goal, [-0.0245, -0.43, 1.01 + 0.021 - 0.10], atol=1e-9)
    assert handle_turning_pose(goal, up, frame)
    assert handle_turning_pose(np.add(goal, [0.01, 0.0, 0.0]), up, frame)  # nearer the door, in the gap
    assert handle_turning_pose(np.add(goal, [0.0, 0.0, -0.003]), up, frame)  # pressing the lever
    assert handle_turning_pose(np.add(goal, [0.0, 0.04, 0.0]), up, frame)  # further along the lever
    assert not handle_turning_pose(np.add(goal, [-0.045, 0.0, 0.0]), up, frame)  # in front of the lever
    assert not handle_turning_pose(np.add(goal, [0.03, 0.0, 0.0]), up, frame)  # inside the door
    assert not handle_turning_pose(np.add(goal, [0.0, 0.0, 0.01]), up, frame)  # hovering 1 cm above it
    assert not handle_turning_pose(np.add(goal, [0.0, 0.0, -0.03]), up, frame)  # below the lever top
    assert not handle_turning_pose(np.add(goal, [0.0, 0.07, 0.0]), up, frame)  # past the lever's end
    assert not handle_turning_pose(np.add(goal, [0.0, -0.09, 0.0]), up, frame)  # beyond the neck
    tilted = np.array([0.0, math.sin(0.5), math.cos(0.5)])
    assert not handle_turning_pose(goal, tilted, frame)
    # The pose follows the lever as it turns: the same relative pose on a lever turned 0.5 rad.
    turned = _turned(frame, 0.5)
    assert handle_turning_pose(handle_turning_tip(turned), turned.up, turned)
    assert not handle_turning_pose(goal, up, turned)


def test_locate_handle_success_fires_at_the_lever_and_not_before() -> None:
    """The expert, warm-started where its alignment ends, finds the lever; success fires there."""
    from train.residual import start_expert_at
    from policies.expert import ExpertPolicy
    from policies.expert_warm_start import expert_handover

    env = make(LOCATE_HANDLE_ID)
    obs, info = env.reset(seed=0, options={"scenario": {"handle_side": "right", "lateral_offset": 0.0}})
    assert info["handle_offset"] == pytest.approx(-0.5)  # 0.5 m to the right: the expert looks there first
    expert = ExpertPolicy()
    start_expert_at(expert, env.expert_start_phase, obs, expert_handover(env))
    poses = []
    for _ in range(2500):
        obs, _, terminated, truncated, info = env.step(expert.act(obs))
        poses.append(info["turning_pose"])
        if terminated or truncated:
            break
    assert info["termination"] == "success" and info["is_success"]
    assert info["reward_success"] == 100.0
    assert all(poses[-env.success_hold_steps :])
    assert not any(poses[:-20])  # nowhere else on the way
    frame, tip, _ = env._handle_state()
    assert np.linalg.norm(tip - handle_turning_tip(frame)) < 0.02
    assert info["peak_tool_force"] < 250.0


# ---------------------------------------------------------------------------
# LocateDoor: touches, plane, success
# ---------------------------------------------------------------------------
def _obs(force: float, feet_down: bool = True, axis: int = 2) -> np.ndarray:
    """An observation with only a contact force along ``axis`` (2: backwards, Z_R) and the gait."""
    obs = np.zeros(OBSERVATION_SIZE)
    obs[axis] = force
    obs[45:48] = [1.0, 0.0, 0.0] if feet_down else [0.0, 1.0, 0.0]
    return obs


def test_touch_detector_uses_the_experts_pulse_rule() -> None:
    det = TouchDetector(force=6.0, release=3.0, confirm_steps=2, settle_steps=4, refractory_steps=15)
    for _ in range(5):
        assert not det.update(_obs(0.5))
    assert det.update(_obs(8.0))  # feet settled: one step above 6 N is a touch
    assert not det.update(_obs(40.0))  # the same contact
    assert not det.update(_obs(2.0)) and not det.update(_obs(2.0))  # released
    assert not det.update(_obs(8.0))  # a bounce right after the touch: the same touch
    for _ in range(12):
        det.update(_obs(0.5))
    assert det.update(_obs(8.0))  # a second touch
    det.reset()
    assert not det.update(_obs(8.0)) and det.update(_obs(8.0))  # just landed: two steps
    det.reset()
    assert det.update(_obs(20.0))  # ... or one strong step
    det.reset()
    for _ in range(3):  # a swinging tripod shakes the tool sideways: not a touch
        assert not det.update(_obs(20.0, feet_down=False, axis=0))
    assert not det.update(_obs(8.0, feet_down=False)) and det.update(_obs(8.0, feet_down=False))
    det.reset()
    assert det.update(_obs(45.0, feet_down=False, axis=0))  # above swing_force


def test_plane_fit_is_eq9_for_three_points_and_flags_collinear_touches() -> None:
    yaw = math.radians(30.0)
    normal = np.array([math.sin(yaw), 0.0, math.cos(yaw)])  # pointing back at the robot (+Z)
    along = np.array([math.cos(yaw), 0.0, -math.sin(yaw)])
    up = np.array([0.0, 1.0, 0.0])
    base = np.array([0.1, 0.2, -0.8])
    a, b, c = base, base - 0.15 * along, base - 0.15 * along - 0.2 * up
    est = fit_plane_normal(np.array([a, b, c]))
    assert est is not None
    eq9 = np.cross(a - b, c - b)
    eq9 = eq9 / np.linalg.norm(eq9) * np.sign(eq9[2])
    np.testing.assert_allclose(est, eq9, atol=1e-12)
    np.testing.assert_allclose(est, normal, atol=1e-12)
    rng = np.random.default_rng(0)
    pts = base + rng.uniform(-0.2, 0.2, (6, 1)) * along + rng.uniform(-0.2, 0.2, (6, 1)) * up
    noisy = fit_plane_normal(pts + rng.normal(0, 5e-4, pts.shape))
    assert noisy is not None and math.degrees(math.acos(noisy @ normal)) < 1.0
    assert fit_plane_normal(np.array([a, b, base - 0.3 * along])) is None  # on one line
    assert fit_plane_normal(np.array([a, b])) is None


def test_observed_tool_tip_is_the_true_tip_in_the_start_frame() -> None:
    env = make(LOCATE_DOOR_ID)
    obs, info = env.reset(seed=1, options={"scenario": {"door_yaw_deg": 25.0}})
    start_inv = frames.invert_transform(env._start_pose_world)
    truth = start_inv[:3, :3] @ frames.point_world_to_gcs(info["tool_tip_world"]) + start_inv[:3, 3]
    np.testing.assert_allclose(observed_tool_tip(obs), truth, atol=2e-3)


def test_locate_door_success_needs_the_estimate_within_two_degrees() -> None:
    env = make(LOCATE_DOOR_ID)
    env.reset(seed=0, options={"scenario": {"door_yaw_deg": 20.0}})
    n = env.ground_truth()["door_normal_start"]
    along = np.cross([0.0, 1.0, 0.0], n)
    up = np.array([0.0, 1.0, 0.0])
    p = env.ground_truth()["door_point_start"]
    env.touch_points = [p, p + 0.15 * along, p + 0.15 * along - 0.2 * up]
    assert env._update_estimate() and env._estimate_error < 1e-3
    tilt = 0.15 * math.tan(math.radians(3.0))  # one touch 3 deg off the plane
    env.touch_points = [p, p + 0.15 * along + tilt * n, p + 0.15 * along - 0.2 * up + tilt * n]
    assert not env._update_estimate() and 2.0 < env._estimate_error < 4.0


def test_locate_door_the_experts_three_touches_give_the_plane() -> None:
    from policies.expert import ExpertPolicy

    env = make(LOCATE_DOOR_ID)
    obs, info = env.reset(seed=3, options={"scenario": {"door_yaw_deg": -30.0}})
    assert info["touch_count"] == 0 and math.isinf(info["door_normal_error_deg"])
    expert = ExpertPolicy()
    touches_on_door = 0
    for _ in range(LOCATE_DOOR_STEPS):
        obs, _, terminated, truncated, info = env.step(expert.act(obs))
        touches_on_door += info["touch_on_door"]
        if terminated or truncated:
            break
    assert info["termination"] == "success" and info["is_success"]
    assert info["touch_count"] == 3 and touches_on_door == 3
    assert info["door_normal_error_deg"] < 2.0
    truth = env.ground_truth()["door_normal_start"]
    assert math.degrees(math.acos(abs(info["door_normal_estimate"] @ truth))) == pytest.approx(
        info["door_normal_error_deg"]
    )
    assert expert.phase == "locate_door"  # the episode ended at the third touch, before the expert's own fit
