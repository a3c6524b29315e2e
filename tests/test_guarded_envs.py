"""The decision-level envs (hexdoor_env/guarded_envs.py): real simulation, one guarded move per step."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import hexdoor_env  # noqa: F401  (registers the ids)
from hexdoor_env.guarded_envs import (
    DIRECTION_NAMES,
    DISTANCES,
    GUARDED_LOCATE_DOOR_ID,
    GUARDED_LOCATE_HANDLE_ID,
    SEARCH_BOXES,
    START_STAGES,
)
from policies.guarded_search import GuardedSearchPolicy

# Seeds of the paper suite: 7001 puts the handle 0.21 m to the right, 6000 a -17 deg door 0.28 m away.
NEAR_HANDLE_SEED = 7001
DOOR_SEED = 6000


def _action(direction: str, distance: float) -> np.ndarray:
    return np.array([DIRECTION_NAMES.index(direction), DISTANCES.index(distance)])


# The default (discrete) action mode is checked on every id in tests/test_conformance.py.
@pytest.mark.parametrize("env_id", [GUARDED_LOCATE_HANDLE_ID, GUARDED_LOCATE_DOOR_ID])
def test_check_env_with_continuous_moves(env_id: str) -> None:
    env = gym.make(env_id, action_mode="continuous", horizon_steps=200)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped)
    structure = env.unwrapped.observation_structure
    assert sum(structure.values()) == env.observation_space.shape[0]
    env.close()


def test_same_seed_and_moves_give_the_same_episode() -> None:
    moves = [_action("forward", 0.2), _action("back", 0.02), _action("right", 0.1)]

    def roll() -> list[tuple[np.ndarray, float, str, float]]:
        env = gym.make(GUARDED_LOCATE_HANDLE_ID)
        obs, _ = env.reset(seed=123)
        out = [(obs, 0.0, "reset", 0.0)]
        for a in moves:
            obs, reward, _, _, info = env.step(a)
            out.append((obs, reward, info["move_outcome"], info["episode_sim_time"]))
        env.close()
        return out

    first, second = roll(), roll()
    for (o1, r1, m1, t1), (o2, r2, m2, t2) in zip(first, second, strict=True):
        assert o1.tobytes() == o2.tobytes()
        assert (r1, m1, t1) == (r2, m2, t2)


def test_a_move_into_the_door_ends_on_the_pulse_and_one_into_free_space_at_its_distance() -> None:
    env = gym.make(GUARDED_LOCATE_HANDLE_ID)
    obs, info = env.reset(seed=NEAR_HANDLE_SEED)
    base = env.unwrapped
    tip0 = obs[base.observation_structure["base"] : base.observation_structure["base"] + 3].copy()
    # The tool starts 0.10-0.13 m from the door: a 0.2 m forward move meets it first.
    obs, _, terminated, _, info = env.step(_action("forward", 0.2))
    assert not terminated
    assert info["move_outcome"] == "pulse"
    assert 0.07 < info["move_travelled"] < 0.15
    assert info["contact_events"] == 1
    parts = list(base.observation_structure)
    contacts = slice(sum(base.observation_structure[k] for k in parts[: parts.index("contacts")]), None)
    newest = obs[contacts][:8]
    assert newest[7] == 1.0  # the slot is filled
    assert newest[5] > 0.9  # the door pushes the tool back (+Z, RCS)
    # Straight back 5 cm: nothing there, the move ends at its distance.
    obs, _, _, _, info = env.step(_action("back", 0.05))
    assert info["move_outcome"] == "arrived"
    assert abs(info["move_travelled"] - 0.05) < 0.005
    tip = obs[base.observation_structure["base"] : base.observation_structure["base"] + 3]
    assert tip[2] - tip0[2] < 0.0  # still nearer the door than at the start, 5 cm back from the touch
    assert info["decision_sim_time"] > 0.5
    env.close()


def test_the_scripted_search_takes_the_turning_pose_in_a_few_moves() -> None:
    env = gym.make(GUARDED_LOCATE_HANDLE_ID)
    policy = GuardedSearchPolicy("locate_handle")
    obs, info = env.reset(seed=NEAR_HANDLE_SEED)
    assert info["handle_offset"] < 0.0  # to the right
    seconds = info["episode_sim_time"]
    decisions = 0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(policy.act(obs))
        decisions += 1
        terms = [v for k, v in info.items() if k.startswith("reward_")]
        assert reward == pytest.approx(sum(terms), abs=1e-9)
        seconds += info["decision_sim_time"]
    assert info["termination"] == "success" and info["is_success"]
    assert decisions <= 8
    assert seconds == pytest.approx(info["episode_sim_time"], abs=1e-9)
    assert info["peak_tool_force"] < 100.0
    env.close()


def test_the_scripted_door_search_estimates_the_plane() -> None:
    env = gym.make(GUARDED_LOCATE_DOOR_ID)
    policy = GuardedSearchPolicy("locate_door")
    obs, info = env.reset(seed=DOOR_SEED)
    assert abs(info["scenario"]["door_yaw_deg"]) > 10.0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
    assert info["termination"] == "success"
    assert info["touch_count"] == 3
    assert info["door_normal_error_deg"] <= 2.0
    env.close()


def test_bad_moves_are_rejected_with_the_value_and_the_range() -> None:
    env = gym.make(GUARDED_LOCATE_HANDLE_ID, horizon_steps=100)
    env.reset(seed=0)
    base = env.unwrapped
    with pytest.raises(ValueError, match=r"distance=2\.0 m must be in \(0, 1\.6\] m"):
        base.guarded_move([1.0, 0.0, 0.0], 2.0)
    with pytest.raises(ValueError, match="distance=nan"):
        base.guarded_move([1.0, 0.0, 0.0], math.nan)
    with pytest.raises(ValueError, match="direction"):
        base.guarded_move([math.nan, 0.0, 0.0], 0.1)
    with pytest.raises(ValueError, match="direction"):
        base.guarded_move([0.0, 0.0, 0.0], 0.1)
    with pytest.raises(ValueError, match=r"speed=0\.5 m/s"):
        base.guarded_move([1.0, 0.0, 0.0], 0.1, 0.5)
    with pytest.raises(ValueError, match=r"0 <= a\[i\] < \[6, 8\]"):
        env.step(np.array([6, 0]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.array([0, 0, 0]))
    env.close()
    cont = gym.make(GUARDED_LOCATE_HANDLE_ID, action_mode="continuous", horizon_steps=100)
    cont.reset(seed=0)
    with pytest.raises(ValueError, match="non-finite"):
        cont.step(np.array([0.0, 0.0, np.nan, 0.0, 0.0], dtype=np.float32))
    cont.close()


def test_bad_constructor_arguments_name_the_value() -> None:
    with pytest.raises(ValueError, match="task='walk'"):
        gym.make(GUARDED_LOCATE_HANDLE_ID, task="walk")
    with pytest.raises(ValueError, match="action_mode='grid'"):
        gym.make(GUARDED_LOCATE_HANDLE_ID, action_mode="grid")
    with pytest.raises(ValueError, match=r"max_distance=5\.0"):
        gym.make(GUARDED_LOCATE_HANDLE_ID, max_distance=5.0)


def test_the_lateral_goal_metric_shapes_sweeps_along_the_door_and_not_moves_toward_it() -> None:
    """``goal_metric="lateral"``: a press forward earns no shaping; sweeps earn it as the pose metric does."""
    rewards = {}
    for metric in ("pose", "lateral"):
        env = gym.make(GUARDED_LOCATE_HANDLE_ID, w_goal=10.0, goal_metric=metric)
        _, info = env.reset(seed=NEAR_HANDLE_SEED)
        assert -0.3 < info["handle_offset"] < 0.0  # the handle 0.21 m to the right
        terms = []
        for move in (("forward", 0.1), ("left", 0.2), ("right", 0.1)):
            _, _, terminated, truncated, info = env.step(_action(*move))
            assert not (terminated or truncated)
            terms.append(info["reward_goal"])
        rewards[metric] = terms
        env.close()
    # The touch forward brings the tool 2-3 cm nearer the turning pose (measured 0.23 x 1/10 m)
    # and leaves its distance along the door within a few mm.
    assert rewards["pose"][0] > 0.15
    assert abs(rewards["lateral"][0]) < 0.01
    # Away from the handle, then toward it: -10 x 0.2 m and +10 x 0.1 m, both metrics alike.
    for metric in ("pose", "lateral"):
        assert rewards[metric][1] == pytest.approx(-2.0, abs=0.05)
        assert rewards[metric][2] == pytest.approx(1.0, abs=0.05)
    with pytest.raises(ValueError, match="goal_metric='radial'"):
        gym.make(GUARDED_LOCATE_HANDLE_ID, goal_metric="radial")


def test_the_below_goal_metric_makes_a_drop_cost_and_the_search_height_free() -> None:
    """``goal_metric="below"``: a move up from the start costs nothing, a drop below the turning
    pose costs its depth (about 10 x 0.12 m measured), and the way back up returns it."""
    terms = {}
    for metric in ("pose", "below"):
        env = gym.make(GUARDED_LOCATE_HANDLE_ID, w_goal=10.0, goal_metric=metric)
        env.reset(seed=NEAR_HANDLE_SEED)
        rewards = []
        for move in (("up", 0.1), ("down", 0.4), ("up", 0.4)):
            _, _, terminated, truncated, info = env.step(_action(*move))
            assert not (terminated or truncated)
            rewards.append(info["reward_goal"])
        terms[metric] = rewards
        env.close()
    up, down, back = terms["below"]
    assert abs(up) < 0.02 and terms["pose"][0] < -0.2
    # The pose metric counts the drop in quadrature with the handle's 0.2 m along the door.
    assert down < -0.8 and abs(terms["pose"][1]) < 0.2
    assert back == pytest.approx(-down, abs=0.05)


def test_a_move_is_cut_where_it_would_leave_the_search_box() -> None:
    env = gym.make(GUARDED_LOCATE_HANDLE_ID)
    env.reset(seed=NEAR_HANDLE_SEED)
    _, _, _, _, info = env.step(_action("up", 1.6))
    y_high = SEARCH_BOXES["locate_handle"][3]
    assert info["move_clipped"] and y_high - 0.01 < info["move_travelled"] <= y_high + 0.005
    assert info["decision_sim_time"] < 4.0  # 0.15 m at 0.08 m/s and the settle, not 1.6 m
    _, _, _, _, info = env.step(_action("up", 0.2))  # at the face: holds still
    assert info["move_clipped"] and abs(info["move_travelled"]) < 0.005 and info["move_outcome"] == "arrived"
    _, _, _, _, info = env.step(_action("down", 0.1))  # back inside: a plain move
    assert not info["move_clipped"] and info["move_outcome"] == "arrived"
    env.close()
    for box, clipped, travelled in (((-1.0, 1.0, -0.1, 0.05, -0.4, 0.1), True, 0.05), (None, False, 0.1)):
        other = gym.make(GUARDED_LOCATE_HANDLE_ID, search_box=box)
        other.reset(seed=NEAR_HANDLE_SEED)
        _, _, _, _, info = other.step(_action("up", 0.1))
        assert info["move_clipped"] == clipped and abs(info["move_travelled"] - travelled) < 0.006
        other.close()
    with pytest.raises(ValueError, match="6 finite numbers"):
        gym.make(GUARDED_LOCATE_HANDLE_ID, search_box=(0.0, 1.0))
    with pytest.raises(ValueError, match=r"y range \(0\.1, 0\.2\) m must contain the start"):
        gym.make(GUARDED_LOCATE_HANDLE_ID, search_box=(-1.0, 1.0, 0.1, 0.2, -1.0, 1.0))
    with pytest.raises(ValueError, match="search_box='big'"):
        gym.make(GUARDED_LOCATE_HANDLE_ID, search_box="big")


def test_an_easy_start_is_in_the_gap_and_a_sweep_and_a_drop_take_the_pose() -> None:
    env = gym.make(GUARDED_LOCATE_HANDLE_ID)
    base = env.unwrapped
    assert base.easy_start_prob == 0.0
    base.set_easy_start_prob(1.0)
    _, info = env.reset(seed=1)
    assert info["easy_start"]
    assert 0.2 <= abs(info["handle_offset"]) <= 0.6 + 0.05  # EASY_HANDLE_DISTANCE, tool to axis
    assert info["contact_events"] == 1  # the door, touched before the first decision
    # The sweep ends on the neck; the release leaves the tool lightly at it, so a drop straight
    # down (no back-off) slides past the neck onto the lever.
    side = "right" if info["handle_offset"] < 0.0 else "left"
    _, _, terminated, _, info = env.step(_action(side, 0.8))
    assert info["move_outcome"] == "pulse" and not terminated
    _, _, terminated, _, info = env.step(_action("down", 0.1))
    assert terminated and info["termination"] == "success"
    base.set_easy_start_prob(0.0)
    _, info = env.reset(seed=1)
    assert not info["easy_start"] and info["contact_events"] == 0
    with pytest.raises(ValueError, match=r"probability 1\.5 must be in \[0, 1\]"):
        base.set_easy_start_prob(1.5)
    env.close()
    door = gym.make(GUARDED_LOCATE_DOOR_ID, horizon_steps=100)
    with pytest.raises(ValueError, match="locate_handle"):
        door.unwrapped.set_easy_start_prob(0.5)


def test_start_stages_put_the_tool_one_decision_farther_from_the_pose_each() -> None:
    env = gym.make(GUARDED_LOCATE_HANDLE_ID)
    base = env.unwrapped
    contacts = {}
    for stage, name in enumerate(START_STAGES):
        probs = np.zeros(len(START_STAGES))
        probs[stage] = 1.0
        base.set_start_stage_probs(probs)
        _, info = env.reset(seed=3)
        assert info["start_stage"] == stage and info["easy_start"] == (name != "own")
        if name != "own":
            assert 0.2 <= abs(info["handle_offset"]) <= 0.6 + 0.05  # EASY_HANDLE_DISTANCE
        contacts[name] = info["contact_events"]
        if name == "at_neck":
            # Door and neck felt before the first decision: one drop takes the pose.
            _, _, terminated, _, info = env.step(_action("down", 0.1))
            assert terminated and info["termination"] == "success"
    assert contacts == {"at_neck": 2, "in_gap": 1, "touched": 1, "own_near": 0, "own": 0}
    assert base.easy_start_prob == 0.0
    base.set_easy_start_prob(0.25)
    assert base.start_stage_probs.tolist() == [0.0, 0.25, 0.0, 0.0, 0.75]
    with pytest.raises(ValueError, match="must be 5 finite numbers >= 0"):
        base.set_start_stage_probs([0.5, 0.5])
    with pytest.raises(ValueError, match="must be 5 finite numbers >= 0"):
        base.set_start_stage_probs([1.5, -0.5, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"sum to 0\.9, not 1"):
        base.set_start_stage_probs([0.5, 0.4, 0.0, 0.0, 0.0])
    env.close()


@pytest.mark.integration
def test_the_stages_can_place_the_handle_as_far_as_the_task_does() -> None:
    # A far handle on the other side from the in-gap tool: a wrong-way sweep, two sweeps back
    # past the start and a drop take the pose inside the training horizon (90 s).
    env = gym.make(GUARDED_LOCATE_HANDLE_ID, stage_handle_distance=[1.3, 1.5], horizon_steps=4500)
    base = env.unwrapped
    base.set_start_stage_probs([0.0, 1.0, 0.0, 0.0, 0.0])
    _, info = env.reset(seed=1)
    assert info["start_stage"] == START_STAGES.index("in_gap")
    assert 1.3 <= abs(info["handle_offset"]) <= 1.5 + 0.05  # tool to axis, as above
    toward = "right" if info["handle_offset"] < 0.0 else "left"
    away = "left" if toward == "right" else "right"
    outcomes = []
    for direction, distance in ((away, 1.6), (toward, 1.6), (toward, 1.6), ("down", 0.2)):
        _, _, terminated, truncated, info = env.step(_action(direction, distance))
        outcomes.append(info["move_outcome"])
        if terminated or truncated:
            break
    assert outcomes[:3] == ["arrived", "arrived", "pulse"]  # the neck stops the third sweep
    assert terminated and info["termination"] == "success"
    env.close()
    for bad in ([0.5, 0.2], [-0.1, 0.5], [0.2, float("nan")], "far"):
        with pytest.raises(ValueError, match="stage_handle_distance="):
            gym.make(GUARDED_LOCATE_HANDLE_ID, stage_handle_distance=bad)


@pytest.mark.integration
def test_spiral_starts_sweep_both_ways_short_of_the_handle() -> None:
    # Two sweeps (d one way, 2d back) that stop short of a far handle: the handle lies beyond d
    # on its side, the first way drawn toward or away from it; then sweeps find it.
    env = gym.make(
        GUARDED_LOCATE_HANDLE_ID, stage_handle_distance=[1.0, 1.2], easy_spiral=1.0, horizon_steps=4500
    )
    base = env.unwrapped
    base.set_start_stage_probs([0.0, 1.0, 0.0, 0.0, 0.0])
    ends = set()
    for seed in range(4):
        _, info = env.reset(seed=seed)
        assert info["easy_spiral"] and not info["easy_reversal"]
        assert info["contact_events"] == 1  # the door touch only: no sweep met the neck
        offset = float(info["handle_offset"])
        x = float((base.moves.position() - base._start_position)[0])
        assert min(abs(abs(x) - d) for d in (0.4, 0.8)) < 0.02, x
        # The tool's x and the handle's offset have opposite signs on the handle's side.
        ends.add(bool(x * offset < 0.0))
        toward = "right" if offset < 0.0 else "left"
        outcomes = []
        for direction, distance in ((toward, 1.6), (toward, 1.6), ("down", 0.2)):
            _, _, terminated, truncated, info = env.step(_action(direction, distance))
            outcomes.append(info["move_outcome"])
            if terminated or truncated or (outcomes[-1] == "pulse" and direction != "down"):
                break
        assert "pulse" in outcomes, outcomes
    assert ends == {True, False}  # both ends of the spiral occur
    # A handle nearer than the shortest first sweep plus the margin gives a plain in-gap start.
    near = gym.make(GUARDED_LOCATE_HANDLE_ID, stage_handle_distance=[0.2, 0.45], easy_spiral=1.0)
    near.unwrapped.set_start_stage_probs([0.0, 1.0, 0.0, 0.0, 0.0])
    _, info = near.reset(seed=0)
    assert not info["easy_spiral"] and info["contact_events"] == 1
    near.close()
    env.close()
    message = r"easy_spiral=0\.6 must be in \[0, 1 - easy_reversal\] = \[0, 0\.5\]"
    with pytest.raises(ValueError, match=message):
        gym.make(GUARDED_LOCATE_HANDLE_ID, easy_reversal=0.5, easy_spiral=0.6)


def test_stage_probabilities_focus_on_the_level_and_keep_the_ones_before() -> None:
    from train.curriculum import stage_probs

    assert stage_probs(0, 5, 0.6) == [1.0, 0.0, 0.0, 0.0, 0.0]
    assert stage_probs(2, 5, 0.6) == pytest.approx([0.2, 0.2, 0.6, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"level 5 must be in \[0, 5\)"):
        stage_probs(5, 5, 0.6)


def test_curriculum_settings_are_checked() -> None:
    from train.curriculum import CURRICULUM_KEYS, parse_curriculum

    assert parse_curriculum(None) is None and parse_curriculum(False) is None
    assert parse_curriculum(True) == CURRICULUM_KEYS
    assert parse_curriculum({"step": 0.5})["step"] == 0.5
    with pytest.raises(ValueError, match="unknown curriculum key"):
        parse_curriculum({"steps": 0.5})
    with pytest.raises(ValueError, match=r"advance_at=1\.5"):
        parse_curriculum({"advance_at": 1.5})
    with pytest.raises(ValueError, match=r"window=0\.5"):
        parse_curriculum({"window": 0.5})
    with pytest.raises(ValueError, match=r"focus=1\.5"):
        parse_curriculum({"focus": 1.5})
    with pytest.raises(ValueError, match=r"level=1\.5 must be a whole number"):
        parse_curriculum({"level": 1.5})
    with pytest.raises(ValueError, match="staged=2 must be true or false"):
        parse_curriculum({"staged": 2})
    with pytest.raises(ValueError, match=r"entropy=-0\.1 must be >= 0"):
        parse_curriculum({"entropy": -0.1})
    with pytest.raises(ValueError, match=r"entropy_from=2\.5 must be a whole number"):
        parse_curriculum({"entropy_from": 2.5})


def test_the_curriculum_entropy_bonus_starts_at_its_level() -> None:
    from train.curriculum import entropy_at, parse_curriculum

    settings = parse_curriculum({"staged": True, "entropy": 0.02, "entropy_from": 3})
    assert [entropy_at(level, settings, 0.0) for level in range(5)] == [0.0, 0.0, 0.0, 0.02, 0.02]
    off = parse_curriculum({"staged": True, "entropy_from": 3})  # entropy 0: the run's own always
    assert [entropy_at(level, off, 0.005) for level in range(5)] == [0.005] * 5


@pytest.mark.integration
def test_training_with_the_staged_curriculum_sets_the_start_stages(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import csv

    import yaml

    from tests.helpers import tiny_guarded_training

    result = tiny_guarded_training(tmp_path)
    config = yaml.safe_load((result.run_dir / "config.yml").read_text())
    assert config["curriculum"]["staged"] == 1.0 and config["curriculum"]["advance_at"] == 0.8
    assert config["curriculum"]["level"] == 1.0  # the yml's recipe starts in the gap
    with (result.run_dir / "progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    levels = [float(r["curriculum/level"]) for r in rows if r.get("curriculum/level")]
    # Fewer than a window (20) of episodes: the curriculum stays at its first level, in the gap.
    assert levels and levels[-1] == 1.0
    with next((result.run_dir / "monitor").glob("train_*.monitor.csv")).open() as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    stages = [int(r["start_stage"]) for r in rows]
    # SB3 resets the envs before the callback runs: the first episode is the task's own start.
    assert stages[0] == START_STAGES.index("own") and len(stages) > 1
    assert set(stages[1:]) <= {0, 1}  # level 1: in the gap, or the stage before it (at the neck)


@pytest.mark.integration
def test_the_curriculum_sets_ppo_entropy_from_its_level(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import csv

    from stable_baselines3 import PPO

    from tests.helpers import tiny_guarded_training

    # From the first level on (the gap): every update of the run uses the bonus, and the model keeps it.
    plan = {
        "staged": True,
        "focus": 0.6,
        "advance_at": 0.8,
        "window": 20,
        "level": 1,
        "entropy": 0.03,
        "entropy_from": 1,
    }
    result = tiny_guarded_training(tmp_path, hyperparams={"curriculum": plan})
    with (result.run_dir / "progress.csv").open() as f:
        rows = list(csv.DictReader(f))
    used = [float(r["curriculum/ent_coef"]) for r in rows if r.get("curriculum/ent_coef")]
    assert used and set(used) == {0.03}, used
    assert PPO.load(result.model_path).ent_coef == 0.03


def test_a_body_too_low_to_lift_a_foot_stalls_instead_of_shaking_the_tool() -> None:
    # 0.2 m below home the legs stand but cannot lift a foot 5 cm: a swing sent there would drive
    # the chains into their end stops (measured before the gait refused it: 118-295 N at the
    # tool with nothing touched, ending in force_limit).  The gait refuses the swing instead, and
    # the sideways move stops at the stance's reach.
    env = gym.make(GUARDED_LOCATE_HANDLE_ID, search_box=None)
    env.reset(seed=NEAR_HANDLE_SEED)
    gait = env.unwrapped.inner.controller.gait
    _, _, _, _, info = env.step(_action("down", 0.2))
    assert info["move_outcome"] == "arrived"
    assert gait.swings_refused == 0
    _, _, terminated, _, info = env.step(_action("left", 0.4))
    assert not terminated
    assert info["move_outcome"] == "stalled"
    assert info["move_travelled"] < 0.05
    assert gait.swings_refused > 0
    assert info["peak_tool_force"] < 30.0
    # Back up 0.1 m, the feet lift again and the same move goes its whole way.
    env.step(_action("up", 0.1))
    _, _, _, _, info = env.step(_action("left", 0.4))
    assert info["move_outcome"] == "arrived"
    env.close()


def test_a_failure_costs_the_time_left_in_the_horizon() -> None:
    env = gym.make(GUARDED_LOCATE_HANDLE_ID, horizon_steps=3000, w_time=0.1)
    env.reset(seed=NEAR_HANDLE_SEED)
    _, reward, terminated, _, info = env.step(_action("forward", 0.2))
    assert not terminated and info["reward_failure"] == 0.0
    env.unwrapped.declare_blocked()  # the policy's stop on a door that opens: a failure
    _, reward, terminated, _, info = env.step(_action("back", 0.02))
    assert terminated and info["termination"] == "blocked"
    left = 60.0 - info["episode_sim_time"]  # 3000 steps of 20 ms
    assert info["reward_failure"] == pytest.approx(-0.1 * left, abs=0.1 * 0.05)  # to a step or two
    assert reward == pytest.approx(sum(v for k, v in info.items() if k.startswith("reward_")))
    env.close()
