"""Tests of hexdoor_env.kinematics: the paper's Eqs 2-6 (leg IK/FK) and Eq 5 (body pose)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from numpy.typing import NDArray

from hexdoor_env import kinematics as kin
from hexdoor_env.frames import invert_transform
from hexdoor_env.geometry import DEFAULT_GEOMETRY, RobotGeometry

FloatArray = NDArray[np.float64]
GEO = DEFAULT_GEOMETRY
HOME_FEET = GEO.home_feet_rcs  # the GCS feet: at home the body frame coincides with the GCS
N_POSES = 1000
LEG_CHAIN = re.compile(r"leg [1-6] (chain c[123]|U-joint angle theta_[1-6][12])")


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------
def rotation(axis: FloatArray, angle: float) -> FloatArray:
    """Rodrigues' formula (the test does not lean on the module's own frame helpers)."""
    k = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * kx + (1.0 - np.cos(angle)) * (kx @ kx)


def pose(rot: FloatArray, trans: FloatArray) -> FloatArray:
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = trans
    return out


def random_pose(rng: np.random.Generator) -> FloatArray:
    """Body near home: +-0.08 m in X and Z, +-0.06 m in Y, up to 10 deg about a random axis."""
    axis = rng.normal(size=3)
    angle = rng.uniform(0.0, np.deg2rad(10.0))
    trans = rng.uniform([-0.08, -0.06, -0.08], [0.08, 0.06, 0.08])
    return pose(rotation(axis, angle), trans)


def feet_in_frame(body_pose: FloatArray, feet_gcs: FloatArray) -> FloatArray:
    """Ground feet expressed in the body frame: inv(T) applied to the points."""
    inv = invert_transform(body_pose)
    return feet_gcs @ inv[:3, :3].T + inv[:3, 3]


def literal_eq2(feet_lcs: FloatArray, geo: RobotGeometry) -> FloatArray:
    """Eq 2 exactly as printed, one leg at a time: l_ij = |R S_ij + O_A - U_ij|."""
    out = np.empty((len(feet_lcs), 3))
    for i, (x, y, z) in enumerate(feet_lcs):
        norm = np.sqrt(x * x + y * y + z * z)
        t1, t2 = np.arctan2(-z, x), np.arcsin(y / norm)
        c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
        r_la = np.array([[c1 * c2, -c1 * s2, s1], [s2, c2, 0.0], [-s1 * c2, s1 * s2, c1]])
        o_a = (norm - geo.s) * np.array([c1 * c2, s2, -s1 * c2])
        for j in range(3):
            out[i, j] = np.linalg.norm(r_la @ geo.s_points[:, j] + o_a - geo.u_points[:, j])
    return out


def fk_jacobian(lengths: FloatArray, h: float = 1e-6) -> FloatArray:
    """(6, 3, 3) d foot_i / d l_ij by central differences (legs are independent, perturb all at once)."""
    jac = np.empty((6, 3, 3))
    for j in range(3):
        step = np.zeros((6, 3))
        step[:, j] = h
        jac[:, :, j] = (kin.feet_in_body(lengths + step) - kin.feet_in_body(lengths - step)) / (2 * h)
    return jac


def ik_jacobian(feet_body: FloatArray, h: float = 1e-6) -> FloatArray:
    """(6, 3, 3) d l_ij / d foot_i (body frame) by central differences."""
    jac = np.empty((6, 3, 3))
    eye = np.eye(4)
    for k in range(3):
        step = np.zeros((6, 3))
        step[:, k] = h
        plus = kin.inverse_kinematics(eye, feet_body + step, check=False)
        minus = kin.inverse_kinematics(eye, feet_body - step, check=False)
        jac[:, :, k] = (plus - minus) / (2 * h)
    return jac


@pytest.fixture(scope="module")
def samples() -> list[tuple[FloatArray, FloatArray]]:
    """Reachable random poses near home with their chain lengths (fixed seed)."""
    rng = np.random.default_rng(20170623)
    out = []
    for _ in range(N_POSES):
        body = random_pose(rng)
        if kin.reachable(body, HOME_FEET):
            out.append((body, kin.inverse_kinematics(body, HOME_FEET)))
    return out


# ---------------------------------------------------------------------------
# inverse kinematics
# ---------------------------------------------------------------------------
def test_home_stance() -> None:
    lengths = kin.inverse_kinematics(np.eye(4), HOME_FEET)
    np.testing.assert_allclose(lengths, GEO.home_lengths, rtol=0, atol=1e-12)
    np.testing.assert_allclose(kin.u_joint_angles(np.eye(4), HOME_FEET), 0.0, atol=1e-12)
    assert kin.reachable(np.eye(4), HOME_FEET)
    np.testing.assert_allclose(kin.feet_in_body(GEO.home_lengths), HOME_FEET, rtol=0, atol=1e-12)
    np.testing.assert_allclose(kin.u_angles_from_lengths(GEO.home_lengths), 0.0, atol=1e-12)


def test_expanded_lengths_match_literal_eq2() -> None:
    rng = np.random.default_rng(2)
    l1 = rng.uniform(0.38, 0.66, 200)
    th = rng.uniform(-0.6, 0.6, (200, 2))
    feet_lcs = l1[:, None] * np.stack(
        [np.cos(th[:, 0]) * np.cos(th[:, 1]), np.sin(th[:, 1]), -np.sin(th[:, 0]) * np.cos(th[:, 1])], axis=1
    )
    lengths, angles = kin.leg_inverse_kinematics_lcs(feet_lcs)
    np.testing.assert_allclose(lengths, literal_eq2(feet_lcs, GEO), rtol=0, atol=1e-13)
    np.testing.assert_allclose(angles, th, rtol=0, atol=1e-13)


def test_eq3_frames() -> None:
    """Feet moved with the body (Eq 4 forward) give the same lengths as the body frame feet."""
    rng = np.random.default_rng(3)
    body = random_pose(rng)
    feet_body = feet_in_frame(body, HOME_FEET)
    np.testing.assert_allclose(
        kin.inverse_kinematics(body, HOME_FEET), kin.inverse_kinematics(np.eye(4), feet_body), atol=1e-14
    )
    # Hand-made Eq 3 for one leg: (^R_iL T)^-1 (^G_R T)^-1 ^G S.
    leg = 4
    s_lcs = invert_transform(GEO.leg_transforms[leg]) @ invert_transform(body) @ np.append(HOME_FEET[leg], 1)
    lengths, _ = kin.leg_inverse_kinematics_lcs(s_lcs[None, :3])
    np.testing.assert_allclose(kin.inverse_kinematics(body, HOME_FEET)[leg], lengths[0], atol=1e-14)


def test_out_of_range_raises_naming_leg_and_chain() -> None:
    for trans in ([0.0, -0.6, 0.0], [0.0, -0.3, 0.0], [0.4, 0.0, 0.0], [0.0, 0.0, 0.4], [-0.4, 0.1, 0.0]):
        body = pose(np.eye(3), np.array(trans))
        with pytest.raises(ValueError, match=LEG_CHAIN):
            kin.inverse_kinematics(body, HOME_FEET)
        assert not kin.reachable(body, HOME_FEET)
        unchecked = kin.inverse_kinematics(body, HOME_FEET, check=False)
        assert np.isfinite(unchecked).all()


def test_message_format() -> None:
    geo = RobotGeometry(stroke_ups=(0.30, 0.33))  # home UPS length 0.318 m, a narrow stroke
    body = pose(np.eye(3), np.array([0.0, 0.02, 0.0]))  # body up 2 cm: every chain lengthens
    with pytest.raises(kin.KinematicsError) as info:
        kin.inverse_kinematics(body, geo.home_feet_rcs, geometry=geo)
    msg = str(info.value)
    assert re.search(r"leg 1 chain c2: length 0\.33\d\d m outside stroke \[0\.3, 0\.33\] m", msg), msg
    assert isinstance(info.value, ValueError)
    assert "c1" not in msg  # the UP chain's default stroke is wide enough
    # The U-joint limit is reported with its own wording.
    yaw = pose(rotation(np.array([0.0, 1.0, 0.0]), 1.0), np.zeros(3))  # 57 deg of yaw
    angle_msg = r"leg \d U-joint angle theta_\d1: -?\d\.\d{4} rad outside \[-0\.6, 0\.6\] rad"
    with pytest.raises(ValueError, match=angle_msg):
        kin.inverse_kinematics(yaw, HOME_FEET)


def test_non_finite_input() -> None:
    feet = HOME_FEET.copy()
    feet[2, 1] = np.nan
    for check in (True, False):
        with pytest.raises(ValueError, match="leg 3"):
            kin.inverse_kinematics(np.eye(4), feet, check=check)
    bad_pose = np.eye(4)
    bad_pose[0, 3] = np.inf
    with pytest.raises(ValueError, match="non-finite"):
        kin.inverse_kinematics(bad_pose, HOME_FEET, check=False)
    with pytest.raises(ValueError, match="non-finite"):
        kin.u_joint_angles(bad_pose, HOME_FEET)
    assert not kin.reachable(bad_pose, HOME_FEET)
    assert not kin.reachable(np.eye(4), feet)
    with pytest.raises(ValueError, match="shape"):
        kin.inverse_kinematics(np.eye(3), HOME_FEET)
    with pytest.raises(ValueError, match="shape"):
        kin.inverse_kinematics(np.eye(4), HOME_FEET[:5])


def test_never_nan_and_reachable_agrees() -> None:
    rng = np.random.default_rng(4)
    n_reach = 0
    for _ in range(300):
        body = pose(rotation(rng.normal(size=3), rng.uniform(0, np.pi)), rng.uniform(-0.8, 0.8, 3))
        feet = HOME_FEET + rng.normal(scale=0.3, size=(6, 3))
        lengths = kin.inverse_kinematics(body, feet, check=False)
        assert np.isfinite(lengths).all()
        assert np.isfinite(kin.u_joint_angles(body, feet)).all()
        ok = kin.reachable(body, feet)
        n_reach += ok
        try:
            kin.inverse_kinematics(body, feet)
        except ValueError:
            assert not ok
        else:
            assert ok
    # Degenerate feet: at a U joint itself, and on its first axis.
    feet = HOME_FEET.copy()
    feet[0] = GEO.leg_transforms[0, :3, 3]
    feet[1] = GEO.leg_transforms[1, :3, 3] + 0.4 * GEO.leg_transforms[1, :3, 1]
    assert np.isfinite(kin.inverse_kinematics(np.eye(4), feet, check=False)).all()
    assert np.isfinite(kin.u_joint_angles(np.eye(4), feet)).all()
    with pytest.raises(ValueError, match=LEG_CHAIN):
        kin.inverse_kinematics(np.eye(4), feet)


# ---------------------------------------------------------------------------
# forward kinematics and body pose: round trips
# ---------------------------------------------------------------------------
def test_enough_samples_reachable(samples: list[tuple[FloatArray, FloatArray]]) -> None:
    assert len(samples) >= 0.95 * N_POSES, f"only {len(samples)}/{N_POSES} random poses reachable"


def test_round_trip_feet_in_body(samples: list[tuple[FloatArray, FloatArray]]) -> None:
    worst_foot = 0.0
    worst_angle = 0.0
    for body, lengths in samples:
        feet = kin.feet_in_body(lengths)
        worst_foot = max(worst_foot, float(np.abs(feet - feet_in_frame(body, HOME_FEET)).max()))
        angles = kin.u_angles_from_lengths(lengths)
        worst_angle = max(worst_angle, float(np.abs(angles - kin.u_joint_angles(body, HOME_FEET)).max()))
    print(f"feet_in_body round trip over {len(samples)} poses: worst foot error {worst_foot:.2e} m")
    assert worst_foot < 1e-9
    assert worst_angle < 1e-9


@pytest.mark.parametrize("legs", [(1, 3, 5), (2, 4, 6), (1, 2, 3, 4, 5, 6), (6, 1, 3), (1, 2, 4, 5)])
def test_round_trip_body_pose(samples: list[tuple[FloatArray, FloatArray]], legs: tuple[int, ...]) -> None:
    worst = 0.0
    for body, lengths in samples:
        est = kin.body_pose_from_stance(lengths, HOME_FEET, legs)
        worst = max(worst, float(np.abs(est - body).max()))
    print(f"body_pose_from_stance legs {legs}: worst pose-matrix error {worst:.2e}")
    assert worst < 1e-9


def test_body_pose_ignores_swing_legs(samples: list[tuple[FloatArray, FloatArray]]) -> None:
    body, lengths = samples[0]
    lengths = lengths.copy()
    feet = HOME_FEET.copy()
    lengths[[1, 3, 5]] = np.nan  # swing tripod: anything at all
    feet[[1, 3, 5]] = np.nan
    np.testing.assert_allclose(kin.body_pose_from_stance(lengths, feet, (1, 3, 5)), body, atol=1e-9)
    with pytest.raises(ValueError, match="leg 2"):
        kin.body_pose_from_stance(lengths, feet, (2, 4, 6))


def test_body_pose_picks_the_solution_above_the_feet() -> None:
    """The mirror image of the body in the feet plane also fits the spheres; it must not be chosen."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        body = random_pose(rng)
        lengths = kin.inverse_kinematics(body, HOME_FEET)
        est = kin.body_pose_from_stance(lengths, HOME_FEET, (1, 3, 5))
        assert est[1, 3] > HOME_FEET[:, 1].max() + 0.3
        assert np.linalg.det(est[:3, :3]) > 0.0


def test_body_pose_with_noisy_lengths_is_a_rotation() -> None:
    rng = np.random.default_rng(6)
    for legs in ((1, 3, 5), (1, 2, 3, 4, 5, 6)):
        for _ in range(50):
            body = random_pose(rng)
            lengths = kin.inverse_kinematics(body, HOME_FEET) + rng.normal(scale=1e-4, size=(6, 3))
            est = kin.body_pose_from_stance(lengths, HOME_FEET, legs)
            rot = est[:3, :3]
            np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
            assert abs(np.linalg.det(rot) - 1.0) < 1e-12
            np.testing.assert_array_equal(est[3], [0.0, 0.0, 0.0, 1.0])
            # 0.1 mm of length noise stays a sub-centimetre, sub-degree pose error.
            assert np.abs(est[:3, 3] - body[:3, 3]).max() < 5e-3
            cos_err = (np.trace(rot.T @ body[:3, :3]) - 1.0) / 2.0
            assert np.arccos(min(cos_err, 1.0)) < np.deg2rad(1.0)


def test_body_pose_validates_legs() -> None:
    lengths = GEO.home_lengths
    cases: list[tuple[tuple[object, ...], str]] = [
        ((1, 3), "at least 3"),
        ((1, 1, 3), "distinct"),
        ((0, 1, 2), "1..6"),
        ((1, 3, 7), "1..6"),
        (("a", 1, 2), "leg numbers"),
    ]
    for legs, pattern in cases:
        with pytest.raises(ValueError, match=pattern):
            kin.body_pose_from_stance(lengths, HOME_FEET, legs)  # type: ignore[arg-type]
    feet = HOME_FEET.copy()
    feet[2] = 0.5 * (feet[0] + feet[4])  # foot 3 on the line through feet 1 and 5
    with pytest.raises(ValueError, match="collinear"):
        kin.body_pose_from_stance(lengths, feet, (1, 3, 5))
    with pytest.raises(ValueError, match="shape"):
        kin.body_pose_from_stance(lengths[:3], HOME_FEET, (1, 2, 3))


def test_other_geometry() -> None:
    """The geometry keyword is honoured everywhere (and the per-geometry cache keys correctly)."""
    geo = RobotGeometry(s=0.22, d_u=0.09, h_s=0.06, mount_radius=0.22)
    feet = geo.home_feet_rcs
    home = kin.inverse_kinematics(np.eye(4), feet, geometry=geo)
    np.testing.assert_allclose(home, geo.home_lengths, atol=1e-12)
    rng = np.random.default_rng(7)
    for _ in range(20):
        body = random_pose(rng)
        lengths = kin.inverse_kinematics(body, feet, geometry=geo, check=False)
        assert not np.allclose(lengths, kin.inverse_kinematics(body, feet, check=False))
        got = kin.feet_in_body(lengths, geometry=geo)
        np.testing.assert_allclose(got, feet_in_frame(body, feet), atol=1e-9)
        np.testing.assert_allclose(kin.body_pose_from_stance(lengths, feet, geometry=geo), body, atol=1e-9)


# ---------------------------------------------------------------------------
# forward kinematics: quartic roots, inconsistent lengths, continuity
# ---------------------------------------------------------------------------
def test_quartic_roots(samples: list[tuple[FloatArray, FloatArray]]) -> None:
    single = 0
    total = 0
    for body, lengths in samples:
        candidates, valid = kin.u_angle_candidates(lengths)
        true = kin.u_joint_angles(body, HOME_FEET)
        single += int((valid.sum(axis=1) == 1).sum())
        total += 6
        assert valid.any(axis=1).all()
        # The true configuration is among the surviving (unpolished) roots ...
        err = np.abs(candidates - true[:, None, :]).max(axis=2)
        assert (np.where(valid, err, np.inf).min(axis=1) < 1e-10).all()
        # ... and is the one chosen.
        np.testing.assert_allclose(kin.u_angles_from_lengths(lengths), true, atol=1e-12)
    print(f"quartic: exactly one admissible root for {single}/{total} legs")
    assert single >= 0.99 * total


def _two_root_leg() -> tuple[FloatArray, FloatArray]:
    """A leg configuration whose quartic has two admissible roots (one near |theta_1| = 90 deg)."""
    th1, th2, l1 = -0.555, 0.596, 0.3808
    for d1 in np.linspace(-0.02, 0.02, 9):
        for d2 in np.linspace(-0.02, 0.0, 5):
            t1, t2 = th1 + d1, th2 + d2
            foot = l1 * np.array([np.cos(t1) * np.cos(t2), np.sin(t2), -np.sin(t1) * np.cos(t2)])
            lengths = np.tile(kin.leg_inverse_kinematics_lcs(foot[None])[0], (6, 1))
            _, valid = kin.u_angle_candidates(lengths)
            if valid[0].sum() == 2:
                return lengths, np.array([t1, t2])
    raise AssertionError("no two-root configuration found near the U-joint corner")


def test_previous_selects_branch() -> None:
    lengths, true = _two_root_leg()
    candidates, valid = kin.u_angle_candidates(lengths)
    other = candidates[0][valid[0]]
    other = other[np.argmax(np.abs(other - true).max(axis=1))]
    assert abs(other[0]) > 1.4  # the second branch sits near |theta_1| = 90 deg
    # Default: the root nearest the home stance, i.e. the true one.
    np.testing.assert_allclose(kin.u_angles_from_lengths(lengths), np.tile(true, (6, 1)), atol=1e-12)
    # With ``previous`` near the other branch, that branch is tracked; it reproduces the lengths too.
    picked = kin.u_angles_from_lengths(lengths, previous=np.tile(other + 0.01, (6, 1)))
    np.testing.assert_allclose(picked, np.tile(other, (6, 1)), atol=1e-6)
    feet_other = kin.feet_in_body(lengths, previous=np.tile(other, (6, 1)))
    back = kin.inverse_kinematics(np.eye(4), feet_other, check=False)
    np.testing.assert_allclose(back, lengths, atol=1e-12)
    with pytest.raises(ValueError, match="previous"):
        kin.feet_in_body(lengths, previous=np.zeros((6, 3)))


def test_inconsistent_lengths_raise() -> None:
    base = GEO.home_lengths.copy()
    cases = []
    diff = base.copy()
    diff[1, 1], diff[1, 2] = 0.18, 0.48  # |l2^2 - l3^2| far beyond what any theta_1 gives
    cases.append((diff, "leg 2"))
    short = base.copy()
    short[3, 1:] = 0.10  # UPS chains much shorter than |U_ij S_ij| can ever be for this l1
    cases.append((short, "leg 4"))
    long = base.copy()
    long[4, 1:] = 0.75  # ... or much longer
    cases.append((long, "leg 5"))
    below_s = base.copy()
    below_s[5, 0] = GEO.s * 0.5  # the ankle would sit behind the U joint
    cases.append((below_s, "leg 6"))
    negative = base.copy()
    negative[0, 2] = -0.3
    cases.append((negative, "leg 1"))
    for lengths, leg in cases:
        with pytest.raises(ValueError, match=leg):
            kin.feet_in_body(lengths)
        with pytest.raises(ValueError, match=leg):
            kin.u_angles_from_lengths(lengths)
    nan = base.copy()
    nan[2, 0] = np.nan
    with pytest.raises(ValueError, match="leg 3: non-finite"):
        kin.feet_in_body(nan)
    with pytest.raises(ValueError, match="shape"):
        kin.feet_in_body(base[:, :2])


def test_smooth_trajectory_no_branch_flips() -> None:
    """Along a smooth 200-pose path, FK follows the truth and its Jacobian inverts the IK's."""
    t = np.linspace(0.0, 1.0, 200)
    axis = np.array([0.3, 1.0, -0.2])
    trans = np.stack(
        [0.07 * np.sin(2 * np.pi * t), 0.05 * np.sin(4 * np.pi * t), -0.07 * np.cos(2 * np.pi * t)], axis=1
    )
    angle = np.deg2rad(9.0) * np.sin(2 * np.pi * t)
    prev_feet = None
    prev_lengths = None
    prev_angles = None
    worst_ratio = 0.0
    for k in range(len(t)):
        body = pose(rotation(axis, angle[k]), trans[k])
        lengths = kin.inverse_kinematics(body, HOME_FEET)
        angles = kin.u_angles_from_lengths(lengths, previous=prev_angles)
        feet = kin.feet_in_body(lengths, previous=prev_angles)
        np.testing.assert_allclose(feet, feet_in_frame(body, HOME_FEET), atol=1e-9)
        # With one admissible root per leg, ``previous`` changes nothing.
        np.testing.assert_allclose(feet, kin.feet_in_body(lengths), atol=1e-15)
        jac = fk_jacobian(lengths)
        if k % 20 == 0:
            # d feet / d lengths is the inverse of d lengths / d feet, leg by leg.
            prod = jac @ ik_jacobian(feet)
            np.testing.assert_allclose(prod, np.broadcast_to(np.eye(3), prod.shape), atol=1e-6)
        if prev_feet is not None and prev_lengths is not None:
            d_feet = np.linalg.norm(feet - prev_feet, axis=1)
            d_len = np.linalg.norm(lengths - prev_lengths, axis=1)
            gain = np.linalg.norm(jac, ord=2, axis=(1, 2))
            # A branch flip would jump by centimetres for a micro-step in lengths.
            ratio = d_feet / (gain * d_len + 1e-15)
            worst_ratio = max(worst_ratio, float(ratio.max()))
        prev_feet, prev_lengths, prev_angles = feet, lengths, angles
    print(f"trajectory: worst |d foot| / (|J| |d l|) = {worst_ratio:.3f}")
    assert worst_ratio < 1.5
