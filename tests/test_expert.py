"""The paper's expert on the real simulation (``HexDoor-v0``, closed-chain physics)."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

import hexdoor_env  # noqa: F401
from hexdoor_env import scene
from eval.episode import run_episode
from hexdoor_env.scenario import Scenario
from policies.expert import ExpertParams, ExpertPolicy

NOISELESS = {"ft_noise_std": 0.0, "lateral_offset": 0.0}


def run_expert(
    scenario: dict,
    *,
    max_steps: int = 12500,
    stop_after_phase: str | None = None,
    params: ExpertParams | None = None,
) -> dict:
    env = gym.make("HexDoor-v0").unwrapped
    obs, info = env.reset(seed=3, options={"scenario": scenario})
    truth = env.ground_truth()
    expert = ExpertPolicy(params)
    for _ in range(max_steps):
        action = expert.act(obs)
        if expert.stop_requested:
            env.declare_blocked()
        obs, _, terminated, truncated, info = env.step(action)
        if (
            terminated
            or truncated
            or (
                stop_after_phase
                and expert.phase != stop_after_phase
                and any(p == stop_after_phase for _, p in expert.phase_log)
            )
        ):
            break
    return {"info": info, "expert": expert, "truth": truth}


def _errors(result: dict) -> tuple[float, float]:
    est, truth = result["expert"].estimates, result["truth"]
    yaw = abs(est["door_yaw_deg"] - truth["door_yaw_deg"])
    handle = 1e3 * float(np.linalg.norm(est["handle_origin"] - truth["handle_origin_start"]))
    return yaw, handle


@pytest.mark.integration
def test_expert_locates_the_door_plane_within_a_degree() -> None:
    for yaw in (-30.0, 40.0):
        result = run_expert({**NOISELESS, "door_yaw_deg": yaw}, stop_after_phase="locate_door")
        est = result["expert"].estimates
        assert abs(est["door_yaw_deg"] - result["truth"]["door_yaw_deg"]) < 1.0
        normal = est["door_normal"]
        assert np.degrees(np.arccos(np.clip(normal @ result["truth"]["door_normal_start"], -1, 1))) < 1.0
        assert result["info"]["peak_tool_force"] < 250.0


def test_a_noisy_sensor_is_tared_longer_and_no_noise_spike_counts_as_the_door() -> None:
    """`wide` seed 3082 (F/T noise 1.77 N, bias up to 4.3 N): ten tare readings put the threshold at
    6.4 N and the bias 0.6 N off, and a noise spike 9 cm before the door became touch A (30 deg yaw
    error).  With the long tare the door plane is right."""
    from hexdoor_env.scenario import SUITES

    env = gym.make("HexDoor-v0", scenario_distribution=SUITES["wide"]).unwrapped
    obs, _ = env.reset(seed=3082)
    truth = env.ground_truth()
    noise = env.scenario.ft_noise_std
    expert = ExpertPolicy()
    while not any(phase == "align" for _, phase in expert.phase_log):
        obs, _, terminated, truncated, _ = env.step(expert.act(obs))
        assert not (terminated or truncated)
    est = expert.estimates
    assert est["tare_steps"] == expert.params.noisy_tare_steps
    assert 4.0 * noise < est["touch_threshold"] < 6.0 * noise
    assert abs(est["door_yaw_deg"] - truth["door_yaw_deg"]) < 1.0


def test_a_quiet_sensor_keeps_the_short_tare() -> None:
    env = gym.make("HexDoor-v0").unwrapped
    obs, _ = env.reset(seed=3, options={"scenario": {"ft_noise_std": 0.3}})
    expert = ExpertPolicy()
    for _ in range(expert.params.noisy_tare_steps):
        obs, *_ = env.step(expert.act(obs))
    assert expert.estimates["tare_steps"] == expert.params.tare_steps
    assert expert.estimates["touch_threshold"] == expert.params.touch_force


def test_expert_sees_only_sensor_data_until_it_touches() -> None:
    """Moving the door changes nothing the expert does until the tool touches it."""
    actions = []
    for distance, width in ((0.30, 1.13), (0.34, 1.3)):
        env = gym.make("HexDoor-v0").unwrapped
        obs, _ = env.reset(
            seed=0,
            options={
                "scenario": {
                    **NOISELESS,
                    "door_distance": distance,
                    "door_width": width,
                    "door_yaw_deg": 10.0,
                }
            },
        )
        expert = ExpertPolicy()
        run = []
        for _ in range(1200):
            a = expert.act(obs)
            obs, *_ = env.step(a)
            # Ground truth, for the test only: stop at the first real tool contact.
            if np.linalg.norm(env.physics.tool_contact_force_world()) > 0.1:
                break
            run.append(a.copy())
        actions.append(np.array(run))
    n = min(len(a) for a in actions)
    assert n > 100
    # Equal up to floating-point noise of two different compiled scenes (~1e-6): the expert's
    # actions do not depend on where the door is until the tool feels it.
    np.testing.assert_allclose(actions[0][:n], actions[1][:n], atol=1e-4)
    assert len(actions[0]) != len(actions[1])  # ...and then they do: the doors are elsewhere


@pytest.mark.integration
def test_expert_opens_the_paper_door_and_walks_through_from_a_straight_start() -> None:
    result = run_expert({**NOISELESS, "door_yaw_deg": 0.0, "handle_side": "right"})
    info = result["info"]
    assert info["termination"] == "success" and info["is_success"]
    yaw_err, handle_err = _errors(result)
    assert yaw_err < 1.0
    assert handle_err < 10.0
    assert info["peak_tool_force"] < 250.0
    phases = [p for _, p in result["expert"].phase_log]
    assert phases == ["locate_door", "align", "locate_handle", "open_door", "walk_through"]
    # The handle is two search cycles away: the first 0.25 m sideways move stops short of the neck.
    assert result["expert"].estimates["search_cycles"] == 2


@pytest.mark.integration
def test_handle_depth_ignores_a_door_touch_beside_the_neck() -> None:
    # Paper seed 1006's door: the last search cycle touches the door right beside the neck, on the
    # handle's rose (8 mm proud of the face); the face depth must come from the previous touch.
    # Without the rule (rose_clearance=0) the error along the normal is 12.5 mm here.
    scenario = {
        **NOISELESS,
        "handle_side": "left",
        "door_yaw_deg": 26.98,
        "door_distance": 0.2835,
        "lateral_offset": -0.0283,
        "handle_height": 1.0019,
    }
    result = run_expert(scenario, stop_after_phase="locate_handle")
    est, truth = result["expert"].estimates, result["truth"]
    assert est.get("face_touch_from_previous_cycle") is True
    error = 1e3 * (est["handle_origin"] - truth["handle_origin_start"])
    assert abs(error @ truth["door_normal_start"]) < 5.0  # the rose's 8 mm would exceed it


@pytest.mark.integration
def test_expert_stops_safely_at_a_locked_door() -> None:
    result = run_expert({**NOISELESS, "locked": True, "handle_side": "right"})
    info = result["info"]
    assert info["termination"] == "blocked" and info["correct_outcome"]
    assert result["expert"].stop_reason == "door_blocked"
    assert info["peak_tool_force"] < 250.0  # stopped below the task's force limit


@pytest.mark.slow
@pytest.mark.parametrize(
    ("scenario", "cycles"),
    [
        ({"door_yaw_deg": 45.0, "handle_side": "right"}, None),
        ({"door_yaw_deg": -45.0, "handle_side": "right"}, None),
        # Four cycles right to the end of the search range, then the handle on the second cycle left.
        ({"door_yaw_deg": 0.0, "handle_side": "left"}, 6),
        ({"door_yaw_deg": 0.0, "handle_side": "right", "lateral_offset": 0.3}, 4),
    ],
    ids=["yaw+45", "yaw-45", "handle-left", "handle-far"],
)
def test_expert_succeeds_across_the_paper_envelope(scenario: dict, cycles: int | None) -> None:
    result = run_expert({"ft_noise_std": 0.0, "lateral_offset": 0.0, **scenario})
    info = result["info"]
    assert info["termination"] == "success", (info["termination"], result["expert"].stop_reason)
    yaw_err, handle_err = _errors(result)
    assert yaw_err < 1.0 and handle_err < 10.0
    if cycles is not None:
        assert result["expert"].estimates["search_cycles"] == cycles


def test_expert_predict_is_batched_like_an_sb3_model() -> None:
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env("HexDoor-v0", n_envs=2, seed=0)
    expert = ExpertPolicy()
    obs = venv.reset()
    actions, state = expert.predict(obs, episode_start=np.ones(2, dtype=bool))
    assert actions.shape == (2, 6) and state is None
    for _ in range(5):
        obs, *_ = venv.step(actions)
        actions, _ = expert.predict(obs, episode_start=np.zeros(2, dtype=bool))
    assert np.all(np.abs(actions) <= 1.0)
    venv.close()


def _standing_observation() -> np.ndarray:
    """An observation of the robot at the odometry origin, upright, all feet down, no force."""
    from hexdoor_env.door_env import OBSERVATION_SIZE, OBSERVATION_SLICES

    obs = np.zeros(OBSERVATION_SIZE)
    obs[OBSERVATION_SLICES["body_orientation"]] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    obs[OBSERVATION_SLICES["gait_phase"]][0] = 1.0
    return obs


@pytest.mark.parametrize("swinging", [False, True])
def test_guarded_move_slows_to_swing_speed_while_a_tripod_is_in_the_air(swinging: bool) -> None:
    # The default swing_speed equals travel_speed (no slow-down); a slower setting must be obeyed.
    policy = ExpertPolicy(ExpertParams(swing_speed=0.01))
    policy._obs = _standing_observation()
    policy._steps_since_landing = 0 if swinging else 10
    forward = np.array([0.0, 0.0, -1.0])
    move = policy._guarded(forward, 0.5, lambda wrench: False)
    action = next(move)
    speed = -action[2] * policy.mass_damper.max_speed  # body speed along the move (m/s)
    expected = 0.01 if swinging else policy.params.touch_speed
    assert speed == pytest.approx(expected)
    assert np.allclose(action[[0, 1, 3, 4, 5]], 0.0)


def test_rotation_from_the_observation_matches_numpy_cross_bit_for_bit() -> None:
    from hexdoor_env.door_env import OBSERVATION_SLICES

    rng = np.random.default_rng(7)
    policy = ExpertPolicy()
    for _ in range(50):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        obs = _standing_observation()
        obs[OBSERVATION_SLICES["body_orientation"]] = np.concatenate([q[:, 0], q[:, 1]])
        policy._obs = obs
        expected = np.stack([q[:, 0], q[:, 1], np.cross(q[:, 0], q[:, 1])], axis=1)
        assert np.array_equal(policy.rotation, expected)


@pytest.mark.parametrize("pulse_stays", [False, True])
def test_weak_pulse_felt_mid_swing_is_confirmed_before_it_counts(pulse_stays: bool) -> None:
    # A swing's jolt (two steps of ~5 N) must not count as a touch; a contact that stays does.
    from hexdoor_env.door_env import OBSERVATION_SLICES

    policy = ExpertPolicy()
    policy._obs = _standing_observation()
    policy._steps_since_landing = 0  # a tripod in the air
    forward = np.array([0.0, 0.0, -1.0])
    move = policy._guarded(forward, 0.5, lambda wrench: wrench[2] > 3.5)
    next(move)
    wrench = policy._obs[OBSERVATION_SLICES["ft_wrench"]]
    wrench[2] = 5.0
    next(move)  # one step of the pulse: still moving
    held = next(move)  # the second step: the body holds to confirm
    assert abs(held[2]) < 1e-9
    policy._steps_since_landing = 10  # the feet have stood a while
    if not pulse_stays:
        wrench[2] = 0.0
        action = next(move)  # the pulse has gone: the move goes on at touch speed
        speed = -action[2] * policy.mass_damper.max_speed
        assert speed == pytest.approx(policy.params.touch_speed)
    else:
        with pytest.raises(StopIteration) as stop:
            next(move)
        assert np.allclose(stop.value.value, 0.0)  # the position where the pulse was felt


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("travel_speed", 0.12),
        ("first_touch_speed", 0.0),
        ("touch_speed", float("nan")),
        ("swing_speed", -0.01),
    ],
)
def test_a_speed_the_body_cannot_reach_is_refused_with_its_range(field: str, value: float) -> None:
    # A full-scale action moves the body at 0.10 m/s: a faster setting would be clipped silently.
    with pytest.raises(ValueError, match=rf"ExpertParams\.{field}=.*must be in .*0\.1\] m/s"):
        ExpertPolicy(ExpertParams(**{field: value}))


def test_a_warm_start_override_gets_the_same_speed_check() -> None:
    with pytest.raises(ValueError, match=r"ExpertParams\.search_speed=0\.2 m/s"):
        ExpertPolicy().warm_start("locate_door", np.zeros(1), search_speed=0.2)


@pytest.mark.parametrize("value", [-0.01, 0.2, float("inf")])
def test_a_walk_inset_past_a_typical_handle_backset_is_refused_with_its_range(value: float) -> None:
    with pytest.raises(ValueError, match=r"ExpertParams\.walk_inset=.* m must be in \[0, 0\.06\] m"):
        ExpertParams(walk_inset=value)


def test_a_stopping_swing_speed_is_allowed() -> None:
    assert ExpertPolicy(ExpertParams(swing_speed=0.0)).params.swing_speed == 0.0


@pytest.mark.slow
def test_the_expert_walks_through_a_door_barely_wider_than_itself() -> None:
    from eval.harness import run_episode

    # `wide` seed 3058: a 1.046 m door for a 0.97 m robot, closer 29.5 N m/rad.  With Eq. (20) as
    # printed (walk_inset 0) the middle hinge-side leg had to push the leaf open right at the hinge,
    # and the walk-through ended in force_limit at 291 N; 3 cm further from the hinge it meets 90 N.
    record = run_episode("expert", "wide", 3058)
    assert record["scenario"]["door_width"] < 1.05
    assert record["is_success"], record["termination"]
    assert record["peak_tool_force_by_phase_n"]["walk_through"] < 150.0


def test_the_pulse_rule_settings_are_checked() -> None:
    from policies.expert import ExpertParams

    for field, value, allowed in (
        ("settled_steps", -1, r"integer >= 0"),
        ("weak_pulse_steps", 0, r"integer >= 1"),
        ("swing_slow_steps", 1.5, r"integer >= 0"),
        ("strong_pulse_scale", 1.5, r"\(0, 1\]"),
        ("fast_slowdown_gain", 0.0, r"> 0"),
    ):
        with pytest.raises(ValueError, match=rf"ExpertParams\.{field}={value!r} .*{allowed}"):
            ExpertParams(**{field: value})


# A low handle (0.956 m, near the 0.942 m the scenario accepts) on a door yawed -36.5 deg: touch C
# of locate-door meets the lever and Eqs (9)-(13) give 19.5 deg of pitch.  The expert takes the
# door as plumb (max_door_pitch_deg); with that rule off the handle search "finds" a handle half a
# metre from the real one, and the next checks must stop it.
LOW_HANDLE_MISTAKEN = {
    **NOISELESS,
    "handle_height": 0.9564,
    "handle_side": "right",
    "door_yaw_deg": -36.53,
    "door_distance": 0.2933,
    "lateral_offset": -0.0063,
}


#: The expert with the plumb-door rule off: it believes touch C's 19.5 deg of pitch.
BELIEVES_TILTED_DOORS = ExpertParams(max_door_pitch_deg=90.0)


@pytest.mark.integration
def test_a_door_plane_tilted_by_a_touch_on_a_low_lever_is_taken_as_plumb_and_the_door_opens() -> None:
    result = run_expert(LOW_HANDLE_MISTAKEN)
    info, expert = result["info"], result["expert"]
    assert info["termination"] == "success", (info["termination"], expert.stop_reason)
    assert abs(expert.estimates["door_pitch_rejected_deg"]) > 15.0
    assert expert.estimates["door_touch_rejected"] == "C"
    assert expert.estimates["door_pitch_deg"] == 0.0
    yaw_err, handle_err = _errors(result)
    assert yaw_err < 1.0 and handle_err < 10.0


def test_a_touch_b_on_a_high_lever_is_rejected_and_the_yaw_taken_from_a_and_c() -> None:
    # A handle at 1.068 m: touch B (rod raised 0.1 m) meets the lever 7 cm proud of the face, which
    # turns Eq. (12)'s yaw 27 deg off; C, below it, is on the leaf.
    scenario = {
        **NOISELESS,
        "handle_height": 1.0683,
        "handle_side": "left",
        "door_yaw_deg": 9.66,
        "door_distance": 0.2876,
        "lateral_offset": 0.0906,
    }
    result = run_expert(scenario, stop_after_phase="locate_door")
    est = result["expert"].estimates
    assert est["door_touch_rejected"] == "B"
    assert abs(est["door_yaw_deg"] - result["truth"]["door_yaw_deg"]) < 1.0


def test_a_handle_estimate_below_the_handle_band_is_rejected_before_any_turn() -> None:
    result = run_expert(LOW_HANDLE_MISTAKEN, max_steps=6000, params=BELIEVES_TILTED_DOORS)
    info, expert = result["info"], result["expert"]
    assert info["termination"] == "blocked", info["termination"]
    assert expert.stop_reason == "handle_not_found"
    assert expert.estimates["handle_height"] < expert.params.handle_band[0]  # 0.73 m
    assert [p for _, p in expert.phase_log][-1] == "stopped"
    assert "open_door" not in [p for _, p in expert.phase_log]
    assert abs(info["door_angle"]) < 0.01


def test_a_turn_that_felt_no_lever_spring_stops_before_any_push() -> None:
    # The same door with the height check opened wide: the next check, the spring, stops it.
    params = ExpertParams(handle_band=(0.5, 1.5), max_door_pitch_deg=90.0)
    result = run_expert(LOW_HANDLE_MISTAKEN, max_steps=6000, params=params)
    info, expert = result["info"], result["expert"]
    assert info["termination"] == "blocked", info["termination"]
    assert expert.stop_reason == "handle_not_turned"
    assert expert.estimates["turn_spring_force"] < expert.params.turn_spring_force
    phases = [p for _, p in expert.phase_log]
    assert "walk_through" not in phases
    assert abs(info["door_angle"]) < 0.01  # the latched door was never pushed open
    assert info["peak_tool_force"] < 250.0


@pytest.mark.integration
def test_a_handle_near_the_lowest_accepted_height_is_found_and_opened() -> None:
    # From the home height the drop onto this lever is 8.6 cm (with the old 7 cm: handle_not_found).
    result = run_expert({**NOISELESS, "handle_height": 0.945, "door_yaw_deg": 0.0, "handle_side": "right"})
    info, expert = result["info"], result["expert"]
    assert info["termination"] == "success", (info["termination"], expert.stop_reason)
    _, handle_err = _errors(result)
    assert handle_err < 10.0
    # A real turn: the lever's spring pushed back all along the second half of the arc, and the
    # rod held the lever down through the push.
    assert expert.estimates["turn_spring_force"] > 3 * expert.params.turn_spring_force
    assert expert.estimates["push_hold_force"] > 3 * expert.params.push_hold_force


@pytest.mark.parametrize(
    ("turned", "forces", "reason"),
    [
        (0.2, [20.0] * 10, "door_blocked"),  # the end-stop force before 0.35 rad: the handle did not turn
        (0.9, [3.0] * 40, "handle_not_turned"),  # a long arc with nothing pushing back
        (0.9, [25.0] * 20 + [2.0] * 20, "handle_not_turned"),  # the spring lost halfway
        (0.9, None, None),  # a spring rising 6 -> 40 N: believed
    ],
    ids=["jammed", "through-air", "lost-halfway", "lever"],
)
def test_the_end_stop_is_believed_only_after_a_lever_like_arc(
    turned: float, forces: list[float] | None, reason: str | None
) -> None:
    from policies.expert_motion import SafeStop

    expert = ExpertPolicy()
    n = 40
    profile = forces if forces is not None else list(np.linspace(6.0, 40.0, n))
    arc = [(turned * k / len(profile), f) for k, f in enumerate(profile)]
    if reason is None:
        expert._confirm_turn(turned, arc)
        assert expert.estimates["turn_spring_force"] > 20.0
    else:
        with pytest.raises(SafeStop) as stop:
            expert._confirm_turn(turned, arc)
        assert stop.value.reason == reason


def test_the_turn_and_push_checks_are_range_checked() -> None:
    for field, value, allowed in (
        ("turn_min_angle", 1.3, r"\[0, turn_max_angle=1.2\) rad"),
        ("turn_min_angle", -0.1, r"\[0, turn_max_angle=1.2\) rad"),
        ("turn_spring_force", 50.0, r"\[0, end_stop_force=42.0\) N"),
        ("push_hold_force", float("nan"), r"\[0, end_stop_force=42.0\) N"),
        ("handle_band", (1.1, 0.9), r"0 < low < high"),
        ("guard_force", 2.0, r"> touch_force=3.5 N"),
        ("guard_steps", 0, r"integer >= 1"),
        ("max_door_pitch_deg", 0.0, r"\(0, 90\] deg"),
        ("search_lifts", (), r"one or more lifts in \[-0.06, 0.06\] m"),
        ("search_lifts", (0.0, 0.1), r"one or more lifts in \[-0.06, 0.06\] m"),
        ("max_walk_lift", 0.3, r"\[0, 0.2\] m"),
        ("search_range_far", 2.5, r"\[0, 2\] m"),
        ("search_range_outer", 3.5, r"\[0, 3\] m"),
        ("door_yield_time", 0.0, r"s must be > 0"),
        ("door_yield_distance", -0.01, r"m must be >= 0"),
        ("gap_exit_slide", 0.3, r"\[0, search_step=0.25\] m"),
    ):
        with pytest.raises(ValueError, match=rf"ExpertParams\.{field}={re.escape(repr(value))} .*{allowed}"):
            ExpertParams(**{field: value})


@pytest.mark.integration
@pytest.mark.parametrize(
    ("scenario", "passes"),
    [
        # At 1.06 m the horizontal rod meets the lever side-on from the home height and the first
        # pass finds no neck; the pass 4.5 cm up does.  The walk-through then rises no more than
        # max_walk_lift (this handle would need 0.15 m).
        ({"handle_height": 1.06}, 2),
        # A 1.8 m door with the robot 0.3 m left of its centre: the right-hand handle is about
        # 1.1 m to the right, past the 0.85 m either side of the first pass, which met nothing
        # with no lever below it; the far pass (0.85-1.35 m, at the first height) comes next,
        # before the raised pass, and finds it.
        ({"door_width": 1.8, "lateral_offset": 0.3}, 2),
    ],
    ids=["high-handle-raised-pass", "far-handle-far-pass"],
)
def test_a_handle_the_first_pass_misses_is_found_by_a_later_pass_and_opened(
    scenario: dict, passes: int
) -> None:
    result = run_expert(
        {**NOISELESS, "door_yaw_deg": 0.0, "handle_side": "right", **scenario}, max_steps=15000
    )
    info, expert = result["info"], result["expert"]
    assert info["termination"] == "success", (info["termination"], expert.stop_reason)
    assert expert.estimates["search_passes"] == passes
    # The high lever was met side-on in the first pass; the far handle was not met at all.
    assert expert.estimates["side_on_pulse"] == ("handle_height" in scenario)
    _, handle_err = _errors(result)
    assert handle_err < 10.0
    assert info["peak_tool_force"] < 250.0


@pytest.mark.slow
def test_a_search_past_the_walls_end_turns_to_the_other_side_and_an_outer_pass_finds_the_handle(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # A 1.0 m door with the robot 1.5 m to its left, in front of a wall that ends 2.5 m from the
    # door's centre (the scene's wall reaches 5 m; a shorter one stands for a wall's end or an
    # opening beside the door): the handle is 1.94 m to the right.  Searching left, the far pass
    # (the second: the first met nothing) touches nothing past the wall's end; the left is
    # searched out, and the outer pass (1.35-2.5 m, the third) goes on on the right alone and
    # finds the handle.
    monkeypatch.setattr(scene, "WALL_HALF_LENGTH", 2.5)
    scenario = {
        **NOISELESS,
        "door_yaw_deg": 0.0,
        "door_width": 1.0,
        "lateral_offset": 1.5,
        "handle_side": "right",
    }
    result = run_expert(scenario, max_steps=15000, stop_after_phase="locate_handle")
    expert = result["expert"]
    assert expert.stop_reason is None and expert.phase == "open_door"
    assert expert.estimates["search_passes"] == 3
    assert expert.estimates["door_lost_sides"] == 1
    _, handle_err = _errors(result)
    assert handle_err < 10.0


def test_a_rod_caught_behind_a_high_lever_stops_safely_below_the_force_limit() -> None:
    # The handle at 1.063 m: the back-off after touch A catches the rod behind the lever and pulls
    # it (150-190 N for half a second, then 252 N and force_limit without the guard).
    result = run_expert({**LOW_HANDLE_MISTAKEN, "handle_height": 1.0632}, max_steps=3000)
    info, expert = result["info"], result["expert"]
    assert info["termination"] == "blocked", info["termination"]
    assert expert.stop_reason == "unexpected_contact"
    assert expert.estimates["failed_phase"] == "locate_door"
    assert info["peak_tool_force"] < 250.0


@pytest.mark.integration
def test_a_door_too_heavy_to_push_through_stops_in_the_walk_through_below_the_force_limit() -> None:
    # The paper's door with a closer that needs 115 N at the free edge to let the robot pass
    # (Scenario.opening_force): more than the robot has (ROBOT_PUSH_FORCE).  The latch opens
    # (49 N hold the leaf at rest), the walk-through cannot push the leaf wide, and the expert
    # stops when the body has not advanced for door_yield_time.
    scenario = {
        **NOISELESS,
        "door_yaw_deg": 0.0,
        "handle_side": "right",
        "closer_stiffness": 60.0,
        "closer_preload": 0.8,
    }
    result = run_expert(scenario, max_steps=15000)
    info, expert = result["info"], result["expert"]
    assert info["termination"] == "blocked", (info["termination"], expert.stop_reason)
    assert expert.stop_reason == "door_too_heavy"
    assert expert.estimates["failed_phase"] == "walk_through"
    assert info["correct_outcome"]  # beyond the robot's push: the stop is right
    assert 0.05 < info["door_angle"] < 0.5  # unlatched and pushed a little, not through
    # 161 N: a tripod that lifted before the push passed the gait's hold waits in the air while
    # the tool is loaded, so the stance tripod alone pushes until the walk stalls (138.7 N when
    # it landed under the load instead; that landing is what reached 250.5 N on a stiff damper).
    assert info["peak_tool_force"] < 200.0


@pytest.mark.integration
def test_a_door_a_little_beyond_the_robots_push_may_open_and_its_success_is_correct() -> None:
    # The same door with a closer preloaded less: it needs 104.8 N at the free edge, more than
    # ROBOT_PUSH_FORCE (100 N), so it is not `openable`; the legs still step at up to 100 N of
    # tool force and the robot gets through.  A door gone through was within reach: the success
    # is a correct outcome (a safe stop would have been one too).
    scenario = {
        **NOISELESS,
        "door_yaw_deg": 0.0,
        "handle_side": "right",
        "closer_stiffness": 60.0,
        "closer_preload": 0.6,
    }
    assert not Scenario.from_dict({**Scenario().to_dict(), **scenario}).openable
    result = run_expert(scenario, max_steps=15000)
    info, expert = result["info"], result["expert"]
    assert info["termination"] == "success", (info["termination"], expert.stop_reason)
    assert info["correct_outcome"]
    assert info["peak_tool_force"] < 150.0


@pytest.mark.integration
def test_a_locked_doors_push_stops_before_the_rod_slips_off_the_lever() -> None:
    # Suite `envelope`, seed 87: a locked door whose handle turns.  The unlatching push climbs to
    # about 105 N against the leaf that does not give; with blocked_force at 120 N the stall rule
    # never fired, the rod slipped off the lever and the tool met 270 N (force_limit).
    from eval.harness import run_episode

    record = run_episode("expert", "envelope", 87)
    assert record["scenario"]["locked"]
    assert record["termination"] == "blocked" and record["correct_outcome"], record["termination"]
    assert record["stop_reason"] == "door_blocked"
    assert record["estimates"]["push_peak_force"] > ExpertParams().blocked_force
    assert record["peak_tool_force_n"] < 150.0


@pytest.mark.integration
@pytest.mark.parametrize(
    "seed",
    [
        # A 1.052 m handle, whose lever the walk-through would clear at a rise of 0.135 m.  At
        # that rise one chain of leg 1 stayed at the end of its stroke, the body could not
        # advance and a landing tripod jolted the tool to 256 N (force_limit).
        69,
        # A 1.067 m handle (0.154 m wanted).  At a cap of 0.125 m the rod, 6 mm above the lever,
        # pressed the swinging leaf's lever down onto its stop (250.6 N, force_limit).
        56,
    ],
)
def test_a_walk_over_a_high_handle_keeps_the_legs_in_reach_and_the_rod_clear(seed: int) -> None:
    # Suite `envelope`: the walk-through's rise is capped at max_walk_lift, between the two.
    from eval.harness import run_episode

    record = run_episode("expert", "envelope", seed)
    assert record["estimates"]["walk_lift_wanted"] > ExpertParams().max_walk_lift
    assert record["is_success"], record["termination"]
    assert record["peak_tool_force_n"] < 200.0


@pytest.mark.integration
def test_a_jammed_handle_ends_door_blocked_before_any_push() -> None:
    # The handle turns 0.03 rad of free play and meets its stop: the end-stop force comes after
    # ~0.18 rad of the estimated arc, short of turn_min_angle, and the expert stops there.
    result = run_expert({**NOISELESS, "handle_jammed": True, "door_yaw_deg": 0.0, "handle_side": "right"})
    info, expert = result["info"], result["expert"]
    assert info["termination"] == "blocked" and info["correct_outcome"]
    assert expert.stop_reason == "door_blocked"
    assert expert.estimates["handle_turn_deg"] < np.rad2deg(expert.params.turn_min_angle)
    assert "push_hold_force" not in expert.estimates  # stopped before the push
    assert abs(info["door_angle"]) < 0.01
    assert info["peak_tool_force"] < 250.0


# Envelope doors where the search met the handle in ways the first pass does not expect (suite
# `envelope`, seeds 15 and 12, noise-free here).  Before the expert recognised them, each ended
# in `unexpected_contact` (160-200 N): the rod crossed the neck while it moved along the door
# inside the door-lever gap.
LEVER_IN_FRONT = {
    **NOISELESS,
    "door_width": 1.6866,
    "handle_height": 0.9857,
    "handle_side": "left",
    "door_yaw_deg": 6.4438,
    "door_distance": 0.2316,
    "lateral_offset": 0.6563,
    "handle_lever_length": 0.1234,
    "handle_backset": 0.0682,
}
LEVER_IN_FRONT_YAWED = {
    **NOISELESS,
    "door_width": 1.2358,
    "handle_height": 0.966,
    "handle_side": "left",
    "door_yaw_deg": -13.51,
    "door_distance": 0.3075,
    "lateral_offset": 0.5113,
    "handle_lever_length": 0.1461,
    "handle_backset": 0.0689,
}


@pytest.mark.integration
@pytest.mark.parametrize(
    "scenario", [LEVER_IN_FRONT, LEVER_IN_FRONT_YAWED], ids=["aligned-start", "far-side"]
)
def test_a_search_touch_on_the_levers_front_slides_past_its_tip_and_finds_the_neck_behind_it(
    scenario: dict,
) -> None:
    # A touch stopping 5-7 cm short of the door plane met the lever's front: a sweep from there
    # would pass in front of the lever.  The tool backs off, slides past the lever's tip, touches
    # the door there and sweeps behind the lever onto its neck.
    result = run_expert(scenario, max_steps=15000)
    info, expert = result["info"], result["expert"]
    assert info["termination"] == "success", (info["termination"], expert.stop_reason)
    assert expert.estimates["lever_front_touches"] >= 1
    _, handle_err = _errors(result)
    assert handle_err < 10.0
    assert info["peak_tool_force"] < 250.0


@pytest.mark.integration
def test_a_high_lever_met_side_on_by_a_far_pass_is_searched_for_at_the_raised_height_out_there() -> None:
    # Suite `envelope`, seed 2 (noise-free): the handle 1.2 m to the left and high (1.045 m).  The
    # far pass meets its neck side-on (no lever below); the raised pass comes next and reaches
    # past that pulse, on its side first (the raised pass alone covers 0.85 m: handle_not_found).
    scenario = {
        **NOISELESS,
        "door_width": 1.2468,
        "door_height": 1.8074,
        "handle_height": 1.0454,
        "handle_side": "left",
        "door_yaw_deg": 9.009,
        "door_distance": 0.7557,
        "lateral_offset": -0.9363,
        "closer_stiffness": 11.0293,
        "closer_damping": 137.4847,
        "floor_friction": 0.9658,
        "hinge_friction": 3.7451,
        "door_thickness": 0.0416,
        "handle_backset": 0.0602,
        "handle_lever_length": 0.1446,
        "handle_neck_radius": 0.0115,
        "handle_lever_radius": 0.0094,
        "handle_rose_radius": 0.0315,
        "closer_preload": 0.7064,
    }
    result = run_expert(scenario, max_steps=15000)
    info, expert = result["info"], result["expert"]
    assert info["termination"] == "success", (info["termination"], expert.stop_reason)
    assert expert.estimates["search_passes"] == 3  # the first, the far one, then the raised one
    _, handle_err = _errors(result)
    assert handle_err < 10.0
    assert info["peak_tool_force"] < 250.0


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("lever_front_standoff", 0.01),
        ("lever_front_standoff", 0.08),
        ("lever_front_slide", 0.0),
        ("lever_front_retries", -1),
    ],
)
def test_the_lever_front_settings_are_range_checked(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"ExpertParams.{field}="):
        ExpertParams(**{field: value})


@pytest.mark.integration
def test_a_handle_2_1_m_along_a_wide_door_from_an_off_centre_start_is_found_by_the_outer_pass() -> None:
    # Suite `envelope`, seed 31 (noise-free): a 1.9 m door, the robot 1.35 m off its centre, the
    # handle about 2.1 m to the left along the door.  With the outer pass reaching 2.0 m the
    # search ended handle_not_found; the scenario's ranges put handles up to ~2.45 m away.
    scenario = {
        **NOISELESS,
        "door_width": 1.9012,
        "door_height": 1.4151,
        "handle_height": 1.0274,
        "handle_side": "left",
        "door_yaw_deg": 15.9685,
        "door_distance": 0.1357,
        "lateral_offset": -1.3464,
        "closer_stiffness": 35.306,
        "closer_damping": 489.3348,
        "floor_friction": 0.3328,
        "hinge_friction": 16.8494,
        "door_thickness": 0.052,
        "handle_backset": 0.0604,
        "handle_lever_length": 0.1318,
        "handle_neck_radius": 0.0107,
        "handle_rose_radius": 0.032,
        "closer_preload": 0.8665,
    }
    result = run_expert(scenario, max_steps=15000, stop_after_phase="locate_handle")
    expert = result["expert"]
    assert expert.stop_reason is None and expert.phase == "open_door", expert.stop_reason
    assert expert.estimates["search_passes"] == 3  # the first, the far one, the outer one
    _, handle_err = _errors(result)
    assert handle_err < 10.0


@pytest.mark.integration
def test_a_neck_met_from_the_side_its_lever_does_not_point_to_is_found_again_from_beyond_it() -> None:
    # Suite `envelope`, seed 88 (noise-free): the robot starts 0.98 m off the centre of a 1.19 m
    # door, beyond the handle, whose lever points away from it.  The sweep meets the neck from the
    # lever's far side and the drop there meets nothing (before: on to the raised pass and
    # handle_not_found).  The tool goes round in front of the lever, touches the door past its tip
    # and sweeps back onto the neck from the lever's side.
    scenario = {
        **NOISELESS,
        "door_width": 1.1904,
        "door_height": 2.4954,
        "handle_height": 1.0294,
        "handle_side": "right",
        "door_yaw_deg": 14.6195,
        "door_distance": 0.21,
        "lateral_offset": -0.9815,
        "handle_backset": 0.0678,
        "handle_lever_length": 0.1003,
        "handle_neck_radius": 0.0121,
        "handle_lever_radius": 0.0088,
        "handle_rose_radius": 0.0309,
    }
    result = run_expert(scenario, max_steps=15000, stop_after_phase="locate_handle")
    expert = result["expert"]
    assert expert.stop_reason is None and expert.phase == "open_door", expert.stop_reason
    assert expert.estimates["neck_from_beyond"] is True
    assert expert.estimates["search_passes"] == 1
    _, handle_err = _errors(result)
    assert handle_err < 10.0


@pytest.mark.integration
def test_a_walk_through_against_a_stiff_damper_lands_its_swings_below_the_force_limit() -> None:
    # envelope seed 54: a 69 N door on a 463 N m s/rad damper.  The walk-through pushes 124-127 N
    # while a tripod swings; landing under that load raised the tool force to 250.5 N in 6 ms
    # (force_limit).  The gait now keeps the tripod in the air until the force is below its hold.
    record = run_episode("expert", "envelope", 54)
    assert record["outcome"] == "success", record["outcome"]
    assert record["peak_tool_force_by_phase_n"]["walk_through"] < 200.0


@pytest.mark.integration
def test_a_start_beside_the_door_touches_the_wall_and_searches_along_it_to_the_handle() -> None:
    # envelope seed 92: 1.39 m off the centre of a 1.59 m door, yawed -41.6 deg away from it.  The
    # first touch meets the wall 2.67 m from the door's centre (the wall once ended at 2.5 m and
    # the episode stopped door_not_found), and the handle search along it finds the handle.
    record = run_episode("expert", "envelope", 92)
    assert record["outcome"] == "success", record["outcome"]
    assert record["handle_error_mm"] < 10.0
