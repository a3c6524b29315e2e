"""The fast paths of the per-step code agree with the reference implementations they replace.

Each fast path (issue 3: env throughput) is checked against the plain code it stands in for:
the warm-started Eq 5 estimator against ``body_pose_from_stance``, the closed-form Eq 7 rollout
against the literal loop, the Python-float helpers against their numpy originals, bit for bit
where the arithmetic is the same.
"""

from __future__ import annotations

import copy
import math
import re

import gymnasium as gym
import numpy as np
import pytest
from numpy.typing import NDArray

import hexdoor_env  # noqa: F401  (registers HexDoor-v0)
from hexdoor_env import door_env, ft_sensor
from hexdoor_env import kinematics as kin
from hexdoor_env.body_control import MassDamper, rotation_vector_rows, rotation_vectors_to_matrices
from hexdoor_env.controller import BodyController
from hexdoor_env.door_env import HexDoorEnv
from hexdoor_env.ft_sensor import FTSensorModel
from hexdoor_env.gait import TripodGait, predict_pose, swing_path
from hexdoor_env.geometry import DEFAULT_GEOMETRY, RobotGeometry

FloatArray = NDArray[np.float64]
GEO = DEFAULT_GEOMETRY
HOME_FEET = GEO.home_feet_rcs
TOL = 1e-12  # m and rad: the fast paths agree with their references to rounding


def rotation(axis: FloatArray, angle: float) -> FloatArray:
    k = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * kx + (1.0 - np.cos(angle)) * (kx @ kx)


def pose_at(t: float) -> FloatArray:
    """A smooth body path near home (t in [0, 1] is one loop)."""
    out = np.eye(4)
    out[:3, :3] = rotation(np.array([0.3, 1.0, -0.2]), np.deg2rad(9.0) * np.sin(2 * np.pi * t))
    out[:3, 3] = [0.07 * np.sin(2 * np.pi * t), 0.05 * np.sin(4 * np.pi * t), -0.07 * np.cos(2 * np.pi * t)]
    return out


def make_env() -> HexDoorEnv:
    return gym.make("HexDoor-v0").unwrapped  # type: ignore[return-value]


# ---------------------------------------------------------------------------
# Eq 5: StanceEstimator against body_pose_from_stance
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("legs", [(1, 2, 3, 4, 5, 6), (1, 3, 5), (2, 4, 6), (6, 1, 3), (1, 2, 4, 5)])
def test_estimator_matches_reference_along_a_path(legs: tuple[int, ...]) -> None:
    rng = np.random.default_rng(11)
    est = kin.StanceEstimator()
    worst = 0.0
    for k in range(300):
        lengths = kin.inverse_kinematics(pose_at(k / 300), HOME_FEET)
        lengths += rng.normal(scale=2e-5, size=lengths.shape)  # servo sag and sensor noise
        fast = est.estimate(lengths, HOME_FEET, legs)
        worst = max(worst, float(np.abs(fast - kin.body_pose_from_stance(lengths, HOME_FEET, legs)).max()))
    print(f"legs {legs}: worst difference {worst:.2e}, quartic solves {est.fallback_legs}")
    assert worst < TOL
    assert est.fallback_legs == len(legs)  # only the first call: every later one is warm


def test_estimator_falls_back_where_it_has_no_previous_solution() -> None:
    est = kin.StanceEstimator()
    lengths = kin.inverse_kinematics(pose_at(0.1), HOME_FEET)
    est.estimate(lengths, HOME_FEET, (1, 2, 3, 4, 5, 6))
    assert est.fallback_legs == 6
    est.estimate(lengths, HOME_FEET, (1, 3, 5))  # a subset of the last stance: all warm
    assert est.fallback_legs == 6
    # Legs 2, 4, 6 were not solved at the previous call ("just landed"): the quartic solves them.
    ref = kin.body_pose_from_stance(lengths, HOME_FEET, (2, 4, 6))
    np.testing.assert_allclose(est.estimate(lengths, HOME_FEET, (2, 4, 6)), ref, rtol=0, atol=TOL)
    assert est.fallback_legs == 9
    est.reset()
    est.estimate(lengths, HOME_FEET, (2, 4, 6))
    assert est.fallback_legs == 3  # the count restarts too


def test_estimator_survives_jumps_and_bad_starts() -> None:
    """Far from its start the warm solve either still converges to the answer or hands over."""
    est = kin.StanceEstimator()
    legs = (1, 2, 3, 4, 5, 6)
    rng = np.random.default_rng(12)
    for _ in range(100):
        lengths = kin.inverse_kinematics(pose_at(rng.uniform()), HOME_FEET)  # unrelated poses
        ref = kin.body_pose_from_stance(lengths, HOME_FEET, legs)
        np.testing.assert_allclose(est.estimate(lengths, HOME_FEET, legs), ref, atol=TOL)
    assert est.fallback_legs == 6  # Newton copes with every jump inside the workspace
    for start in (0.999, -0.999):  # omega = sin(psi) near +-1: the solve bails out to the quartic
        est._omega = [start] * 6
        before = est.fallback_legs
        np.testing.assert_allclose(est.estimate(lengths, HOME_FEET, legs), ref, atol=TOL)
        assert est.fallback_legs > before


def test_estimator_ignores_swing_legs_and_raises_like_the_reference() -> None:
    lengths = kin.inverse_kinematics(pose_at(0.3), HOME_FEET)
    feet = HOME_FEET.copy()
    swing = lengths.copy()
    swing[[1, 3, 5]] = np.nan
    feet[[1, 3, 5]] = np.nan
    est = kin.StanceEstimator()
    for _ in range(2):  # cold, then warm
        np.testing.assert_allclose(
            est.estimate(swing, feet, (1, 3, 5)), kin.body_pose_from_stance(swing, feet, (1, 3, 5)), atol=TOL
        )
    collinear = HOME_FEET.copy()
    collinear[2] = 0.5 * (collinear[0] + collinear[4])
    inconsistent = lengths.copy()
    inconsistent[1, 1], inconsistent[1, 2] = 0.18, 0.48
    short = lengths.copy()
    short[5, 0] = GEO.s * 0.5
    infinite = lengths.copy()
    infinite[2, 1] = np.inf
    cases: list[tuple[FloatArray, FloatArray, tuple[int, ...]]] = [
        (swing, feet, (2, 4, 6)),
        (lengths, collinear, (1, 3, 5)),
        (inconsistent, HOME_FEET, (1, 2, 3, 4, 5, 6)),
        (short, HOME_FEET, (2, 4, 6)),
        (infinite, HOME_FEET, (1, 2, 3)),
        (lengths[:3], HOME_FEET, (1, 2, 3)),
        (lengths, HOME_FEET, (1, 1, 3)),
    ]
    for bad_lengths, bad_feet, legs in cases:
        with pytest.raises(ValueError) as expected:
            kin.body_pose_from_stance(bad_lengths, bad_feet, legs)
        for warm in (False, True):
            est = kin.StanceEstimator()
            if warm:
                est.estimate(lengths, HOME_FEET, (1, 2, 3, 4, 5, 6))
            with pytest.raises(type(expected.value), match=re.escape(str(expected.value))):
                est.estimate(bad_lengths, bad_feet, legs)
        # After an error the next call starts cold and is right.
        np.testing.assert_allclose(
            est.estimate(lengths, HOME_FEET), kin.body_pose_from_stance(lengths, HOME_FEET), atol=TOL
        )


def test_estimator_with_two_admissible_roots_and_another_geometry() -> None:
    """Near the U-joint corner the quartic has a second root; the warm solve must not drift to it."""
    th1, th2, l1 = -0.555, 0.596, 0.3808
    foot = l1 * np.array([np.cos(th1) * np.cos(th2), np.sin(th2), -np.sin(th1) * np.cos(th2)])
    leg = kin.leg_inverse_kinematics_lcs(foot[None])[0][0]
    lengths = kin.inverse_kinematics(np.eye(4), HOME_FEET)
    lengths[0] = leg
    legs = (1, 3, 5)
    feet = HOME_FEET.copy()
    feet[0] = kin.feet_in_body(lengths)[0]  # the foot where that configuration puts it
    est = kin.StanceEstimator()
    for _ in range(3):
        np.testing.assert_allclose(
            est.estimate(lengths, feet, legs), kin.body_pose_from_stance(lengths, feet, legs), atol=TOL
        )
    geo = RobotGeometry(s=0.22, d_u=0.09, h_s=0.06, mount_radius=0.22)
    est = kin.StanceEstimator(geo)
    for k in range(50):
        other = kin.inverse_kinematics(pose_at(k / 50), geo.home_feet_rcs, geometry=geo, check=False)
        np.testing.assert_allclose(
            est.estimate(other, geo.home_feet_rcs, (1, 2, 3, 4, 5, 6)),
            kin.body_pose_from_stance(other, geo.home_feet_rcs, (1, 2, 3, 4, 5, 6), geometry=geo),
            atol=TOL,
        )


@pytest.mark.parametrize("stream", ["walk", "random"])
def test_env_estimate_matches_reference_in_episodes(stream: str) -> None:
    """The env's Eq 5 is body_pose_from_stance, step after step, across landings and resets."""
    env = make_env()
    scenario = {"door_yaw_deg": 0.0, "lateral_offset": 0.0, "door_distance": 0.3}
    env.reset(seed=2, options={"scenario": scenario})
    rng = np.random.default_rng(2)
    checked = 0
    for step in range(160):
        action = np.array([-1.0, 0, 0, 0, 0, 0]) if stream == "walk" else rng.uniform(-1, 1, 6)
        _, _, terminated, truncated, _ = env.step(action)
        physics = env._physics()
        lengths, feet = physics.chain_lengths(), env.controller.gait.feet
        try:
            ref = kin.body_pose_from_stance(lengths, feet, env._stance_legs, geometry=env.geometry)
        except ValueError:
            ref = env.controller.body.pose
        np.testing.assert_allclose(env._estimated, ref, rtol=0, atol=TOL)
        checked += 1
        if terminated or truncated or step == 80:
            env.reset(options={"scenario": scenario})  # the estimator must start over
    assert checked == 160
    if stream == "walk":
        assert env.controller.gait.steps_taken > 0  # tripods landed: their legs re-entered cold


# ---------------------------------------------------------------------------
# Rotations: the SVD-free nearest rotations and Rodrigues
# ---------------------------------------------------------------------------
def test_nearest_rotation_iterations_equal_the_svd() -> None:
    rng = np.random.default_rng(13)
    for _ in range(500):
        rot = rotation(rng.normal(size=3), rng.uniform(0.0, 3.0))
        near = rot @ (np.eye(3) + rng.normal(scale=10 ** rng.uniform(-8, -1.5), size=(3, 3)))
        ref = kin._nearest_rotation(near)
        np.testing.assert_allclose(kin._polar_rotation(tuple(near.ravel())), ref.ravel(), atol=TOL)
        # A Kabsch matrix of coplanar points has rank 2: no inverse, but the Newton steps on SO(3) work.
        pts = rng.normal(size=(6, 3))
        pts[:, 1] = 0.0
        pts -= pts.mean(axis=0)
        moved = pts @ rot.T + rng.normal(scale=1e-5, size=pts.shape)
        cov = (moved - moved.mean(axis=0)).T @ pts
        guess = rot @ rotation(rng.normal(size=3), 0.02)
        got = kin._rotation_near(tuple(cov.ravel()), tuple(guess.ravel()))
        assert got is not None
        np.testing.assert_allclose(got, kin._nearest_rotation(cov).ravel(), atol=TOL)
    # A reflection is left to the SVD, which returns a proper rotation.
    flipped = np.diag([1.0, 1.0, -1.0])
    out = np.array(kin._polar_rotation(tuple(flipped.ravel()))).reshape(3, 3)
    assert np.linalg.det(out) > 0.0
    # From a guess on the wrong side the Newton steps give up (None) rather than converge elsewhere.
    assert (
        kin._rotation_near(tuple(np.eye(3).ravel()), tuple(rotation(np.array([0, 1.0, 0]), 3.0).ravel()))
        is None
    )


def test_rodrigues_quaternion_form() -> None:
    rng = np.random.default_rng(14)
    vectors = rng.normal(size=(200, 3)) * np.logspace(-15, 0.5, 200)[:, None]
    vectors[0] = 0.0
    out = rotation_vectors_to_matrices(vectors)
    for v, got in zip(vectors, out, strict=True):
        angle = float(np.linalg.norm(v))
        ref = np.eye(3) if angle == 0.0 else rotation(v, angle)
        np.testing.assert_allclose(got, ref, atol=1e-15)
        # One vector: the Python-float path, the same formula.
        np.testing.assert_allclose(np.array(rotation_vector_rows(*v)).reshape(3, 3), got, atol=1e-15)
        np.testing.assert_allclose(rotation_vectors_to_matrices(v[None])[0], got, atol=1e-15)


# ---------------------------------------------------------------------------
# Eq 7: the closed-form rollout against the literal loop
# ---------------------------------------------------------------------------
def test_closed_form_rollout_equals_literal_eq7() -> None:
    rng = np.random.default_rng(15)
    body = MassDamper()
    for k in range(300):
        action = rng.uniform(-1, 1, 6) if k % 5 else np.array([0.4, 0.0, -1.0, 0.0, 0.0, 0.0])
        ticks = 20 if k % 7 else int(rng.integers(1, 60))
        poses, velocities = body.rollout(action, ticks)
        displacement, literal_v = body.literal_rollout(action, ticks)
        np.testing.assert_allclose(velocities, literal_v, rtol=0, atol=TOL)
        np.testing.assert_allclose(poses[:, :3, 3], body.pose[:3, 3] + displacement[:, :3], rtol=0, atol=TOL)
        rot = rotation_vectors_to_matrices(displacement[:, 3:]) @ body.pose[:3, :3]
        np.testing.assert_allclose(poses[:, :3, :3], rot, rtol=0, atol=TOL)
        np.testing.assert_array_equal(poses[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (ticks, 4)))
        body.commit(poses[-1], velocities[-1])


# ---------------------------------------------------------------------------
# The control layer: IK batch, gait, touch reflex
# ---------------------------------------------------------------------------
def test_ik_batch_equals_single_ik_tick_by_tick() -> None:
    rng = np.random.default_rng(16)
    n = 25
    poses = np.stack([pose_at(t) for t in rng.uniform(size=n)])
    feet = HOME_FEET + rng.normal(scale=0.02, size=(n, 6, 3))
    poses[3, 0, 3] = 0.6  # out of reach
    feet[7, 2] = np.nan  # non-finite
    lengths, ok = kin.inverse_kinematics_batch(poses, feet)
    for k in range(n):
        if k == 7:
            assert not ok[k]
            np.testing.assert_array_equal(lengths[k], GEO.home_lengths)
            continue
        assert lengths[k].tobytes() == kin.inverse_kinematics(poses[k], feet[k], check=False).tobytes()
        assert ok[k] == kin.reachable(poses[k], feet[k])
    assert not ok[3]


def test_gait_fast_paths_equal_their_formulas() -> None:
    rng = np.random.default_rng(17)
    gait = TripodGait()
    for _ in range(100):
        gait.feet = HOME_FEET + rng.normal(scale=0.03, size=(6, 3))
        pose = np.eye(4)
        pose[:3, :3] = rotation(rng.normal(size=3), rng.uniform(0, 0.3))
        pose[:3, 3] = rng.normal(scale=0.05, size=3)
        velocity = rng.normal(scale=0.1, size=6)
        off = (gait.feet - pose[:3, 3]) @ pose[:3, :3] - HOME_FEET
        np.testing.assert_allclose(gait.offsets(pose), np.linalg.norm(off[:, [0, 2]], axis=1), atol=1e-15)
        np.testing.assert_allclose(
            gait._predicted_offsets(pose, velocity, 0.4),
            gait.offsets(predict_pose(pose, velocity, 0.4)),
            atol=1e-15,
        )
    # The cached swing profile gives swing_path's feet.
    controller = BodyController()
    controller.gait._start_swing(np.eye(4), np.array([-0.1, 0, 0, 0, 0, 0]), 0)
    g = controller.gait
    for _ in range(3):
        feet, stance = g.plan(np.eye(4), np.zeros(6), 20, 0.001, hold=True)
        t = g.swing_elapsed + 0.001 * np.arange(1, 21)
        s = np.clip(t / g.params.swing_duration, 0.0, 1.0)
        legs = [0, 2, 4]
        expected = swing_path(g.swing_from[legs], g.swing_to[legs], s, g.params.swing_height)
        assert feet[:, legs].tobytes() == expected.tobytes()
        np.testing.assert_array_equal(stance[:, legs], np.repeat((s >= 1.0)[:, None], 3, axis=1))
        g.advance(20, 0.001)


def test_touch_reflex_reuse_of_the_held_ik() -> None:
    """With every foot planted, stop_body reuses the held tick's IK; it equals a recomputation."""
    rng = np.random.default_rng(18)
    for k in range(20):
        controller = BodyController()
        plan = controller.plan(rng.uniform(-1, 1, 6), 20, in_contact=True)
        tick = int(rng.integers(0, 19))
        reference = copy.deepcopy(plan)
        controller.stop_body(plan, tick)
        reference.poses[tick + 1 :] = reference.poses[tick]
        lengths, _ = kin.inverse_kinematics_batch(reference.poses[tick + 1 :], reference.feet[tick + 1 :])
        expected = np.clip(lengths, GEO.stroke_min, GEO.stroke_max)
        assert plan.lengths[tick + 1 :].tobytes() == expected.tobytes(), k


# ---------------------------------------------------------------------------
# The env's per-step helpers against the code they inline
# ---------------------------------------------------------------------------
def test_sensor_readout_and_wrench_are_bit_identical() -> None:
    rng = np.random.default_rng(19)
    poses = np.random.default_rng(20)  # the tool's orientation, mass and centre for contact_wrench
    for k in range(200):
        model = FTSensorModel(
            force_noise_std=rng.uniform(0, 2),
            torque_noise_std=rng.uniform(0, 0.1),
            bias=tuple(rng.normal(size=6).tolist()),
            force_range=rng.uniform(50, 700),
            torque_range=rng.uniform(5, 30),
        )
        wrench = rng.normal(scale=300, size=6)
        if k % 7 == 0:
            wrench[k % 6] = np.nan
        expected, saturated = model.measure(wrench, np.random.default_rng(k))
        got, got_saturated = ft_sensor.SensorReadout(model).measure(wrench.tolist(), np.random.default_rng(k))
        assert np.array(got).tobytes() == expected.tobytes() and got_saturated == saturated
        # Any orientation, mass and centre of mass, not only those an episode reaches.
        rot = rotation(poses.normal(size=3), poses.uniform(0.0, np.pi))
        raw_f, raw_t, com = (
            poses.normal(scale=100, size=3),
            poses.normal(scale=5, size=3),
            poses.normal(size=3),
        )
        mass = poses.uniform(0.1, 5.0)
        expected = ft_sensor.contact_wrench(raw_f, raw_t, rot, mass, com)
        floats = raw_f.tolist(), raw_t.tolist(), rot[1].tolist(), mass, com.tolist()
        got = ft_sensor.contact_wrench_floats(*floats)
        assert np.array(got).tobytes() == expected.tobytes()
    env = make_env()
    env.reset(seed=4)
    for _ in range(40):
        env.step(rng.uniform(-1, 1, 6))
        physics = env._physics()
        raw_f, raw_t = physics.ft_raw()
        expected = ft_sensor.contact_wrench(
            raw_f, raw_t, env._estimated[:3, :3], physics.tool_mass, physics.tool_com_rcs
        )
        assert np.array(door_env._contact_wrench(physics, env._estimated)).tobytes() == expected.tobytes()


def test_physics_read_outs() -> None:
    env = make_env()
    env.reset(seed=5)
    physics = env._physics()
    data = physics.data
    for _ in range(20):
        env.step(np.zeros(6))
        gaps = data.site_xpos[physics.tip_site_ids] - data.site_xpos[physics.anchor_site_ids]
        assert physics.loop_gap() == float(np.max(np.linalg.norm(gaps, axis=1)))
        q = data.qpos[physics.root_qpos + 3 : physics.root_qpos + 7]
        tilt = float(np.arccos(np.clip(1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2), -1.0, 1.0)))
        assert math.isclose(physics.body_tilt(), tilt, rel_tol=0, abs_tol=1e-15)
    np.testing.assert_array_equal(
        physics.chain_lengths(), data.sensordata[physics.length_sensor_adr].reshape(6, 3)
    )
    assert physics.state_is_finite()
    saved = data.qvel[4]
    data.qvel[4] = np.inf
    assert not physics.state_is_finite()
    data.qvel[4] = saved
    # Another MjData: the cached views follow it.
    other = copy.copy(data)
    other.site_xpos[physics.tip_site_ids[3]] += 0.01
    physics.data = other
    assert physics.loop_gap() >= 0.01 - 1e-6
    assert physics.views.qpos is not data.qpos and np.shares_memory(physics.views.qpos, other.qpos)
