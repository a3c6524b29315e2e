"""Scenarios: validation, serialisation, sampling, presets, and agreement with the scene."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import mujoco
import numpy as np
import pytest

from hexdoor_env import DEFAULT_GEOMETRY
from hexdoor_env.ft_sensor import FTSensorModel
from hexdoor_env.scenario import (
    ROBOT_PUSH_FORCE,
    SUITES,
    Scenario,
    ScenarioDistribution,
    blocked_distribution,
    paper_distribution,
    wide_distribution,
)
from hexdoor_env.scene import ROBOT_START_DISTANCE, DoorParameters, build_scene

N_SAMPLES = 1000
PAPER_DOOR_FIELDS = (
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
    "door_thickness",
    "handle_backset",
    "handle_lever_length",
    "handle_neck_radius",
    "handle_lever_radius",
    "handle_rose_radius",
    "closer_preload",
)


def _samples(dist: ScenarioDistribution, seed: int, n: int = N_SAMPLES) -> list[Scenario]:
    rng = np.random.default_rng(seed)
    return [dist.sample(rng) for _ in range(n)]


# -- defaults ------------------------------------------------------------------
def test_defaults_are_valid_and_the_paper_setting() -> None:
    s = Scenario()
    s.validate()
    assert (s.door_width, s.door_height) == (1.13, 2.025)
    assert s.handle_height == 1.01 and s.handle_side == "right"
    assert (s.door_yaw_deg, s.door_distance, s.lateral_offset) == (0.0, 0.30, 0.0)
    assert (s.closer_stiffness, s.closer_damping, s.hinge_friction) == (12.0, 25.0, 0.5)
    assert s.latch is True and s.locked is False
    assert s.ft_noise_std == 0.3 and s.ft_bias == (0.0,) * 6 and s.floor_friction == 1.0
    paper = paper_distribution()
    for name, value in paper.fixed.items():
        assert getattr(s, name) == value, name
    for name, (lo, hi) in paper.uniform.items():
        assert getattr(s, name) == pytest.approx((lo + hi) / 2), name  # type: ignore[operator]
    for name, options in paper.choice.items():
        assert getattr(s, name) in options


def test_default_door_parameters_match_scene_defaults() -> None:
    door = DoorParameters()
    for name, value in Scenario().door_parameters().items():
        assert getattr(door, name) == value, name
    assert set(Scenario().door_parameters()) == set(PAPER_DOOR_FIELDS)


def test_default_start_pose_is_the_home_keyframe() -> None:
    x, y, yaw = Scenario().start_pose()
    assert Scenario().door_distance == ROBOT_START_DISTANCE
    model = build_scene()
    qpos = model.key("home").qpos
    np.testing.assert_allclose([x, y], qpos[:2], atol=1e-12)
    assert yaw == 0.0


def test_start_pose_puts_the_tool_tip_at_door_distance() -> None:
    s = Scenario(door_yaw_deg=30.0, lateral_offset=0.4, door_distance=0.2)
    x, y, yaw = s.start_pose()
    assert yaw == pytest.approx(math.radians(30.0))
    c, si = math.cos(yaw), math.sin(yaw)
    tip = DEFAULT_GEOMETRY.tool_tip_body
    tip_x = x + c * tip[0] - si * tip[1]
    assert tip_x == pytest.approx(-0.2)
    assert y == 0.4


# -- validation ----------------------------------------------------------------
def _bad_values(lo: float, hi: float) -> list[float]:
    span = hi - lo
    return [lo - 0.01 * span - 1e-6, hi + 0.01 * span + 1e-6, math.nan, math.inf]


@pytest.mark.parametrize("name", list(Scenario.ranges()))
def test_every_numeric_field_out_of_range_raises_naming_field_and_range(name: str) -> None:
    lo, hi = Scenario.ranges()[name]
    Scenario(**{name: lo})  # type: ignore[arg-type]
    Scenario(**{name: hi})  # type: ignore[arg-type]
    for bad in _bad_values(lo, hi):
        with pytest.raises(ValueError) as err:
            Scenario(**{name: bad})  # type: ignore[arg-type]
        msg = str(err.value)
        assert msg.startswith(f"{name}="), msg
        assert f"[{lo}, {hi}]" in msg, msg


@pytest.mark.parametrize("axis", range(6))
def test_ft_bias_component_out_of_range_raises(axis: int) -> None:
    lo, hi = Scenario.ft_bias_ranges()[axis]
    assert hi == (20.0 if axis < 3 else 1.0) and lo == -hi
    for bad in _bad_values(lo, hi):
        bias = [0.0] * 6
        bias[axis] = bad
        with pytest.raises(ValueError, match=re.escape(f"ft_bias[{axis}]=")) as err:
            Scenario(ft_bias=tuple(bias))  # type: ignore[arg-type]
        assert f"[{lo}, {hi}]" in str(err.value)


@pytest.mark.parametrize(
    ("overrides", "pattern"),
    [
        ({"handle_side": "middle"}, "handle_side"),
        ({"handle_side": "Right"}, "handle_side"),
        ({"latch": 1}, "latch"),
        ({"locked": "no"}, "locked"),
        ({"handle_jammed": 0}, "handle_jammed"),
        ({"ft_bias": (0.0,) * 5}, "ft_bias"),
        ({"ft_bias": (0.0,) * 7}, "ft_bias"),
        ({"ft_bias": "abcdef"}, "ft_bias"),
        ({"door_width": "1.1"}, "door_width"),
        ({"door_yaw_deg": True}, "door_yaw_deg"),
        ({"door_yaw_deg": None}, "door_yaw_deg"),
    ],
)
def test_bad_non_numeric_values_raise(overrides: dict[str, object], pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        Scenario(**overrides)  # type: ignore[arg-type]


def test_numpy_and_int_values_are_normalised() -> None:
    s = Scenario(
        door_width=np.float64(1.2),
        closer_stiffness=20,
        latch=np.bool_(True),  # type: ignore[arg-type]
        ft_bias=np.zeros(6),  # type: ignore[arg-type]
    )
    assert type(s.door_width) is float and type(s.closer_stiffness) is float and s.latch is True
    assert s.ft_bias == (0.0,) * 6 and isinstance(s.ft_bias, tuple)
    assert s == Scenario(door_width=1.2, closer_stiffness=20.0)
    hash(s)


def test_a_door_that_is_locked_or_has_a_jammed_handle_cannot_open() -> None:
    assert Scenario().openable
    assert not Scenario(locked=True).openable
    assert not Scenario(handle_jammed=True).openable
    assert Scenario(handle_jammed=True).door_parameters()["handle_jammed"] is True


def test_a_closer_that_needs_more_push_than_the_robot_has_makes_the_door_unopenable() -> None:
    width = DEFAULT_GEOMETRY.robot_width  # 0.9 m
    # A 1.8 m door: the robot passes beside a leaf open to acos(1 - 0.9 / 1.8) = 60 deg.
    door = Scenario(door_width=1.8, closer_stiffness=40.0, closer_preload=0.5, hinge_friction=2.0)
    expected = (40.0 * (math.acos(1.0 - width / 1.8) + 0.5) + 2.0) / 1.8
    assert door.opening_force() == pytest.approx(expected)
    assert door.opening_force() == pytest.approx(35.5, abs=0.1)
    assert door.openable
    # Narrower than the robot: the leaf must open 90 deg.
    narrow = Scenario(door_width=0.98, closer_stiffness=40.0, closer_preload=0.5, hinge_friction=2.0)
    assert narrow.opening_force() > door.opening_force()
    heavy = Scenario(door_width=1.8, closer_stiffness=180.0, closer_preload=1.0)
    assert heavy.opening_force() > ROBOT_PUSH_FORCE
    assert not heavy.openable and not heavy.openable_by(DEFAULT_GEOMETRY)
    # Every door of the paper's and the wide suite is within the robot's push.
    for name in ("paper", "wide"):
        for seed in range(200):
            assert SUITES[name].sample(np.random.default_rng(seed)).openable


def test_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        Scenario().door_width = 1.0  # type: ignore[misc]


# -- ranges agree with the scene -------------------------------------------------
def test_door_ranges_agree_with_scene() -> None:
    door = DoorParameters.ranges()
    ours = Scenario.ranges()
    for name in (
        "door_width",
        "door_height",
        "handle_height",
        "closer_stiffness",
        "closer_damping",
        "hinge_friction",
    ):
        assert ours[name] == door[name], name
    # every range we allow for a scene field lies inside the scene's range
    for name in set(ours) & set(door):
        assert door[name][0] <= ours[name][0] <= ours[name][1] <= door[name][1], name
    assert ours["floor_friction"] == (0.3, 2.0)
    assert ours["door_yaw_deg"] == (-45.0, 45.0)
    assert ours["door_distance"] == (0.10, 1.0)
    assert ours["lateral_offset"] == (-1.5, 1.5)
    assert ours["ft_noise_std"] == (0.0, 10.0)


def test_range_extremes_pass_scene_validation() -> None:
    ranges = Scenario.ranges()
    for pick in (0, 1):
        s = Scenario(**{n: ranges[n][pick] for n in ranges})  # type: ignore[arg-type]
        DoorParameters(**s.door_parameters()).validate()


def test_default_scene_compiles() -> None:
    model = build_scene(**Scenario().door_parameters())
    assert isinstance(model, mujoco.MjModel)


@pytest.mark.parametrize("suite", list(SUITES))
def test_a_sampled_scene_compiles(suite: str) -> None:
    s = SUITES[suite].sample(np.random.default_rng(3))
    build_scene(**s.door_parameters())


def test_sensor_model() -> None:
    bias = (1.0, -2.0, 3.0, 0.1, -0.2, 0.3)
    model = Scenario(ft_noise_std=1.5, ft_bias=bias).sensor_model()
    assert isinstance(model, FTSensorModel)
    assert model.force_noise_std == 1.5
    assert model.torque_noise_std == pytest.approx(0.05)
    assert model.bias == bias
    assert Scenario().sensor_model() == FTSensorModel()


# -- serialisation -------------------------------------------------------------
@pytest.mark.parametrize("suite", list(SUITES))
def test_dict_round_trip_and_json(suite: str) -> None:
    for s in [Scenario(), *_samples(SUITES[suite], seed=11, n=20)]:
        d = s.to_dict()
        assert isinstance(d["ft_bias"], list)
        text = json.dumps(d)
        assert Scenario.from_dict(d) == s
        assert Scenario.from_dict(json.loads(text)) == s
        assert set(d) == set(Scenario.field_names())


def test_from_dict_partial_and_unknown_keys() -> None:
    assert Scenario.from_dict({"door_width": 1.2}) == Scenario(door_width=1.2)
    with pytest.raises(ValueError, match="door_widht") as err:
        Scenario.from_dict({"door_widht": 1.2})
    assert "door_width" in str(err.value) and "hinge_friction" in str(err.value)


def test_replace() -> None:
    s = Scenario().replace(locked=True, door_yaw_deg=10.0)
    assert s.locked and s.door_yaw_deg == 10.0 and s.door_width == Scenario().door_width
    with pytest.raises(ValueError, match="door_yaw_deg"):
        Scenario().replace(door_yaw_deg=46.0)
    with pytest.raises(ValueError, match="colour"):
        Scenario().replace(colour="red")


# -- sampling -------------------------------------------------------------------
@pytest.mark.parametrize("suite", list(SUITES))
def test_sampling_is_deterministic_per_seed(suite: str) -> None:
    dist = SUITES[suite]
    assert _samples(dist, seed=5, n=50) == _samples(dist, seed=5, n=50)
    assert _samples(dist, seed=5, n=50) != _samples(dist, seed=6, n=50)


@pytest.mark.parametrize("suite", list(SUITES))
def test_samples_stay_within_their_rules(suite: str) -> None:
    dist = SUITES[suite]
    samples = _samples(dist, seed=1)
    ranges = Scenario.ranges()
    for s in samples:
        for name, (lo, hi) in ranges.items():
            assert lo <= getattr(s, name) <= hi, name
        for name, (lo_b, hi_b) in dist.uniform.items():
            value = np.asarray(getattr(s, name))
            assert np.all(np.asarray(lo_b) <= value) and np.all(value <= np.asarray(hi_b)), name
        for name, options in dist.choice.items():
            assert getattr(s, name) in options, name
        for name, value in dist.fixed.items():
            assert getattr(s, name) == value, name


def test_paper_distribution_covers_both_sides_and_full_yaw_range() -> None:
    samples = _samples(paper_distribution(), seed=2)
    sides = [s.handle_side for s in samples]
    assert set(sides) == {"left", "right"}
    assert 0.4 < sides.count("left") / len(sides) < 0.6
    yaw = np.array([s.door_yaw_deg for s in samples])
    assert yaw.min() >= -45.0 and yaw.max() <= 45.0
    assert yaw.min() < -44.0 and yaw.max() > 44.0
    assert np.histogram(yaw, bins=9, range=(-45, 45))[0].min() > 60  # roughly uniform
    handle = np.array([s.handle_height for s in samples])
    assert 0.99 <= handle.min() < 0.991 and 1.029 < handle.max() <= 1.03
    for s in samples:
        assert (s.door_width, s.door_height, s.latch, s.locked) == (1.13, 2.025, True, False)
        assert 0.25 <= s.door_distance <= 0.35 and -0.15 <= s.lateral_offset <= 0.15
        assert s.ft_noise_std == 0.3 and s.ft_bias == (0.0,) * 6
        assert s.closer_stiffness == 12.0


def test_wide_distribution_ranges() -> None:
    samples = _samples(wide_distribution(), seed=4)
    widths = np.array([s.door_width for s in samples])
    heights = np.array([s.door_height for s in samples])
    stiff = np.array([s.closer_stiffness for s in samples])
    noise = np.array([s.ft_noise_std for s in samples])
    bias = np.array([s.ft_bias for s in samples])
    assert 1.0 <= widths.min() < 1.01 and 1.39 < widths.max() <= 1.4
    assert 1.9 <= heights.min() < 1.91 and 2.19 < heights.max() <= 2.2
    assert 12.0 <= stiff.min() and stiff.max() <= 40.0
    assert 0.3 <= noise.min() and noise.max() <= 2.0
    assert np.all(np.abs(bias[:, :3]) <= 5.0) and np.abs(bias[:, :3]).max() > 4.9
    assert np.all(np.abs(bias[:, 3:]) <= 0.2) and np.abs(bias[:, 3:]).max() > 0.19
    assert not any(s.locked for s in samples)


def test_broad_covers_the_handle_band_and_locks_one_door_in_seven() -> None:
    from hexdoor_env.scenario import broad_distribution

    samples = _samples(broad_distribution(), seed=5, n=700)
    heights = np.array([s.handle_height for s in samples])
    assert heights.min() < 0.95 and heights.max() > 1.06
    assert 70 < sum(s.locked for s in samples) < 130  # 1/7 of 700 = 100
    assert max(s.door_width for s in samples) > 1.95


def test_blocked_is_paper_but_locked() -> None:
    paper = _samples(paper_distribution(), seed=9, n=100)
    blocked = _samples(blocked_distribution(), seed=9, n=100)
    assert all(s.locked for s in blocked)
    assert [s.replace(locked=True) for s in paper] == blocked


def test_envelope_draws_every_field_over_its_whole_range() -> None:
    samples = _samples(SUITES["envelope"], seed=3, n=400)
    for name, (lo, hi) in Scenario.ranges().items():
        values = np.array([getattr(s, name) for s in samples])
        top = 2.0 if name == "ft_noise_std" else hi  # the sensor held to the wide suite's limits
        assert values.min() >= lo and values.max() <= top, name
        # 400 uniform draws reach within 2 % of each end of the range
        assert values.min() < lo + 0.02 * (top - lo) and values.max() > top - 0.02 * (top - lo), name
    assert {s.handle_side for s in samples} == {"left", "right"}
    assert 30 < sum(s.locked for s in samples) < 90  # 1/7 of 400 = 57
    bias = np.array([s.ft_bias for s in samples])
    assert np.abs(bias[:, :3]).max() <= 5.0 and np.abs(bias[:, 3:]).max() <= 0.2


def test_suites() -> None:
    assert set(SUITES) == {"paper", "wide", "blocked", "broad", "envelope", "pull", "mixed"}
    assert SUITES["paper"] == paper_distribution()
    assert SUITES["wide"] == wide_distribution()
    assert SUITES["blocked"] == blocked_distribution()
    with pytest.raises(TypeError):
        SUITES["paper"].fixed["locked"] = True  # type: ignore[index]


@pytest.mark.parametrize(
    "pinned",
    [
        {"door_yaw_deg": 45.0},
        {"handle_side": "left"},
        {"locked": True},
        {"door_width": 1.5, "ft_bias": (1.0, 0.0, 0.0, 0.0, 0.0, 0.0)},
        {"handle_height": 1.0, "door_distance": 0.9, "lateral_offset": -1.0},
    ],
)
@pytest.mark.parametrize("suite", list(SUITES))
def test_pinning_keeps_the_other_fields(suite: str, pinned: dict[str, object]) -> None:
    dist = SUITES[suite]
    rng_a, rng_b = np.random.default_rng(123), np.random.default_rng(123)
    for _ in range(20):
        free = dist.sample(rng_a)
        fixed = dist.sample(rng_b, pinned=pinned)
        expected = dict(pinned)
        if "ft_bias" in expected:
            expected["ft_bias"] = tuple(expected["ft_bias"])  # type: ignore[arg-type]
        for name in Scenario.field_names():
            if name in expected:
                assert getattr(fixed, name) == expected[name], name
            else:
                assert getattr(fixed, name) == getattr(free, name), name
    # the generators are in the same state afterwards: same number of draws
    assert rng_a.random() == rng_b.random()


def test_unknown_pinned_key_raises_naming_it() -> None:
    with pytest.raises(ValueError, match="door_colour"):
        paper_distribution().sample(np.random.default_rng(0), pinned={"door_colour": "red"})


def test_out_of_range_pinned_value_raises_from_scenario() -> None:
    with pytest.raises(
        ValueError, match=re.escape("door_yaw_deg=90.0 outside the allowed range [-45.0, 45.0]")
    ):
        paper_distribution().sample(np.random.default_rng(0), pinned={"door_yaw_deg": 90.0})


def test_empty_distribution_gives_defaults() -> None:
    assert ScenarioDistribution().sample(np.random.default_rng(0)) == Scenario()


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"uniform": {"door_yaw_deg": (-60.0, 0.0)}}, "door_yaw_deg"),
        ({"uniform": {"door_yaw_deg": (10.0, 0.0)}}, "low > high"),
        ({"uniform": {"handle_side": ("left", "right")}}, "non-numeric"),
        ({"uniform": {"ft_bias": (-30.0, 30.0)}}, re.escape("ft_bias[0]")),
        ({"choice": {"handle_side": ()}}, "empty"),
        ({"choice": {"handle_side": ("left", "up")}}, "handle_side"),
        ({"fixed": {"locked": "yes"}}, "locked"),
        ({"fixed": {"nope": 1}}, "nope"),
        ({"fixed": {"locked": True}, "choice": {"locked": (True, False)}}, "both"),
    ],
)
def test_bad_distributions_raise(kwargs: dict[str, object], pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        ScenarioDistribution(**kwargs)  # type: ignore[arg-type]


def test_with_rules_moves_a_field_between_rules() -> None:
    dist = paper_distribution().with_rules(fixed={"door_yaw_deg": 10.0})
    assert "door_yaw_deg" not in dist.uniform and dist.fixed["door_yaw_deg"] == 10.0
    assert all(s.door_yaw_deg == 10.0 for s in _samples(dist, seed=0, n=10))
    json.dumps(wide_distribution().to_dict())


def test_a_field_added_later_leaves_the_suites_draws_as_they_were() -> None:
    # Values drawn by the code before `handle_jammed` existed (commit 4da2a0c), seed 12345: the
    # scenario and the next number of the stream, which seeds the sensor noise of an episode.
    for suite, noise in (("paper", 0.3), ("wide", 1.913097958116641)):
        rng = np.random.default_rng(12345)
        scenario = SUITES[suite].sample(rng)
        assert scenario.door_yaw_deg == -9.800140445828191
        assert scenario.handle_height == 1.0218946182933093
        assert scenario.ft_noise_std == noise
        assert not scenario.handle_jammed
        assert int(rng.integers(2**63)) == 752577071074804832


def test_a_rule_for_a_later_field_draws_it_without_moving_the_others() -> None:
    plain = paper_distribution()
    jammed = plain.with_rules(choice={"handle_jammed": (False, True)})
    a = _samples(plain, seed=4, n=200)
    b = _samples(jammed, seed=4, n=200)
    assert 70 < sum(s.handle_jammed for s in b) < 130
    # The earlier fields read the same first draw; the second draw shifts only later samples.
    assert a[0] == b[0].replace(handle_jammed=False)
