"""HexDoor-v0: Gymnasium conventions, determinism and the behaviours the issue names.

Gymnasium's and SB3's check_env run on every id in tests/test_conformance.py.
"""

from __future__ import annotations

import pickle
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

import hexdoor_env  # noqa: F401  (registers HexDoor-v0)
from hexdoor_env.door_env import OBSERVATION_SIZE, HexDoorEnv
from policies.expert_params import ExpertParams

STRAIGHT = {"door_yaw_deg": 0.0, "lateral_offset": 0.0, "ft_noise_std": 0.0, "handle_side": "right"}
FORWARD = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])  # -Z_R is forward


def make(**kwargs: object) -> HexDoorEnv:
    return gym.make("HexDoor-v0", **kwargs).unwrapped  # type: ignore[return-value]


def test_observation_structure_adds_up_to_the_space() -> None:
    env = make()
    assert sum(env.observation_structure.values()) == env.observation_space.shape[0] == OBSERVATION_SIZE
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float64 and obs.shape == (OBSERVATION_SIZE,)


def _rollout(seed: int, steps: int, env: HexDoorEnv | None = None) -> list[tuple[np.ndarray, float, dict]]:
    env = env or make()
    obs, info = env.reset(seed=seed, options={"scenario": {"ft_noise_std": 0.5}})
    rng = np.random.default_rng(123)
    out = [(obs, 0.0, info)]
    for _ in range(steps):
        action = rng.uniform(-1, 1, 6)
        action[2] = -0.6  # drift towards the door so contact happens
        obs, reward, terminated, truncated, info = env.step(action)
        out.append((obs, reward, info))
        if terminated or truncated:
            break
    return out


def _assert_same(a: list, b: list) -> None:
    assert len(a) == len(b)
    for (oa, ra, ia), (ob, rb, ib) in zip(a, b, strict=True):
        assert oa.tobytes() == ob.tobytes()
        assert ra == rb
        assert ia.keys() == ib.keys()
        for key in ia:
            va, vb = ia[key], ib[key]
            if isinstance(va, np.ndarray):
                assert va.tobytes() == vb.tobytes(), key
            else:
                assert va == vb, key


def test_same_seed_same_episode_bit_identical() -> None:
    _assert_same(_rollout(7, 500), _rollout(7, 500))


def test_reset_is_independent_of_earlier_episodes() -> None:
    env = make()
    _rollout(3, 150, env)  # an earlier, different episode on the same env
    _assert_same(_rollout(7, 100, env), _rollout(7, 100))


def test_observations_never_alias() -> None:
    env = make()
    obs0, _ = env.reset(seed=0)
    keep = obs0.copy()
    obs1, *_ = env.step(np.zeros(6))
    obs2, *_ = env.step(np.zeros(6))
    assert not np.shares_memory(obs1, obs2) and not np.shares_memory(obs0, obs1)
    obs1[:] = 1e9
    assert np.array_equal(obs0, keep) and not np.any(obs2 == 1e9)


def test_reward_terms_sum_to_the_reward() -> None:
    env = make()
    env.reset(seed=1, options={"scenario": STRAIGHT})
    for _ in range(120):
        _, reward, terminated, _, info = env.step(FORWARD * 0.5)
        terms = {k: v for k, v in info.items() if k.startswith("reward_")}
        assert len(terms) >= 4
        assert reward == pytest.approx(sum(terms.values()), abs=1e-12)
        if terminated:
            break


def test_scenario_in_info_and_pinning() -> None:
    env = make()
    _, info = env.reset(seed=5, options={"scenario": {"door_yaw_deg": 30.0, "handle_side": "left"}})
    assert info["scenario"]["door_yaw_deg"] == 30.0
    assert info["scenario"]["handle_side"] == "left"
    import json

    json.dumps(info["scenario"])
    with pytest.raises(ValueError, match="door_yaw_deg"):
        env.reset(options={"scenario": {"door_yaw_deg": 80.0}})
    with pytest.raises(ValueError, match="unknown"):
        env.reset(options={"scenaro": {}})


@pytest.mark.parametrize("env_id", ["HexDoor-v0", "HexDoorLocateHandle-v0"])
@pytest.mark.parametrize(
    ("options", "given"),
    [
        ("scenario", "str"),
        (3, "int"),
        ([("scenario", {"door_yaw_deg": 10.0})], "list"),  # pairs: once silently taken as a mapping
        ({"scenario": "paper"}, "str"),
        ({"scenario": [("door_yaw_deg", 10.0)]}, "list"),
    ],
)
def test_reset_options_of_the_wrong_type_are_a_clear_type_error(
    env_id: str, options: object, given: str
) -> None:
    env = gym.make(env_id).unwrapped
    inner = isinstance(options, dict)
    expected = "a mapping of Scenario fields, a Scenario or None" if inner else "a mapping"
    with pytest.raises(TypeError, match=rf"{expected}.*got {given} "):
        env.reset(seed=0, options=options)  # type: ignore[arg-type]


def test_a_scenario_object_pins_every_field() -> None:
    from hexdoor_env.scenario import Scenario

    scenario = Scenario(door_yaw_deg=12.0, handle_side="left", door_distance=0.4)
    _, info = make().reset(seed=0, options={"scenario": scenario})
    assert info["scenario"] == scenario.to_dict()


def test_human_rendering_without_a_display_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(
        RuntimeError, match=r"render_mode='human' .* needs a display.*use render_mode='rgb_array'"
    ):
        gym.make("HexDoor-v0", render_mode="human")
    monkeypatch.setenv("DISPLAY", ":0")  # with a display the env is made (the viewer opens at render())
    gym.make("HexDoor-v0", render_mode="human").close()


def test_model_data_and_dt_as_in_gymnasium_mujoco_envs() -> None:
    import mujoco

    env = make()
    with pytest.raises(RuntimeError, match="reset"):
        _ = env.model
    env.reset(seed=0, options={"scenario": {"door_width": 1.0}})
    assert isinstance(env.model, mujoco.MjModel) and isinstance(env.data, mujoco.MjData)
    assert env.dt == pytest.approx(0.02)  # 20 control periods of 1 ms
    t0 = env.data.time
    env.step(np.zeros(6, dtype=np.float32))
    assert env.data.time == pytest.approx(t0 + env.dt)
    narrow = env.model
    env.reset(seed=0, options={"scenario": {"door_width": 1.6}})  # another door compiles another model
    assert env.model is not narrow and env.model.nbody == narrow.nbody
    with pytest.raises(AttributeError):
        env.model = narrow  # type: ignore[misc]


@pytest.mark.parametrize(
    "bad", [np.full(6, np.nan), np.array([0, 0, np.inf, 0, 0, 0]), np.zeros(5), np.zeros((2, 6))]
)
def test_bad_actions_raise(bad: np.ndarray) -> None:
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


def test_out_of_range_action_is_clipped() -> None:
    a, b = make(), make()
    a.reset(seed=0, options={"scenario": STRAIGHT})
    b.reset(seed=0, options={"scenario": STRAIGHT})
    for _ in range(10):
        oa, *_ = a.step(np.array([5.0, 0, -3.0, 0, 0, 0]))
        ob, *_ = b.step(np.array([1.0, 0, -1.0, 0, 0, 0]))
    assert oa.tobytes() == ob.tobytes()


def test_forward_action_touches_the_door_and_the_sensor_feels_it_along_z() -> None:
    env = make()
    env.reset(seed=0, options={"scenario": {**STRAIGHT, "door_distance": 0.15}})
    s = env.observation_structure
    start = sum(list(s.values())[:0])
    peak = np.zeros(6)
    for _ in range(400):
        obs, _, terminated, _, info = env.step(FORWARD * 0.3)
        wrench = obs[start : start + 6]
        if wrench[2] > peak[2]:
            peak = wrench
        if wrench[2] > 40.0 or terminated:
            break
    assert peak[2] > 40.0  # the door pushes the tool back: +Z_R
    # Sideways and vertical components are at most friction (mu = 0.3) plus a margin.
    assert abs(peak[0]) < 0.4 * peak[2] and abs(peak[1]) < 0.4 * peak[2]
    assert info["tool_tip_world"][0] > -0.02  # the tip is at the door plane (x = 0)


def test_sideways_action_walks_a_metre_in_the_3_3_gait() -> None:
    env = make()
    env.reset(seed=0, options={"scenario": {**STRAIGHT, "door_distance": 0.6}})
    y0 = env.physics.data.qpos[1]
    heights, swings, lifted_sets, gaps = [], set(), set(), []
    for _ in range(900):
        obs, _, terminated, _, info = env.step(np.array([-1.0, 0, 0, 0, 0, 0]))  # -X_R: leftward
        assert not terminated, info["termination"]
        heights.append(env.physics.body_height())
        swings.add(int(np.argmax(obs[45:48])))
        lifted = tuple(int(i) + 1 for i in np.nonzero(info["feet_world"][:, 2] > 0.036)[0])
        lifted_sets.add(lifted)
        gaps.append(info["loop_gap"])
        if env.physics.data.qpos[1] - y0 > 1.05:
            break
    assert env.physics.data.qpos[1] - y0 > 1.0  # left is +y in the world
    assert swings == {0, 1, 2}  # both tripods stepped, and all six feet stood between steps
    assert info["gait_steps"] >= 8
    assert np.ptp(heights) < 0.02
    assert max(gaps) < 1e-4  # closed chains stay closed while walking (< 0.1 mm)
    # Never fewer than three feet on the ground: only whole or partial tripods are ever lifted.
    assert {(1, 3, 5), (2, 4, 6)} <= lifted_sets
    assert all(set(f) <= {1, 3, 5} or set(f) <= {2, 4, 6} for f in lifted_sets)


@pytest.mark.parametrize("hold_force", [30.0, 40.0])
def test_no_tripod_lifts_while_the_measured_tool_force_exceeds_the_gait_hold(hold_force: float) -> None:
    # The gait sees only the F/T reading: a bias of 20 N on each force axis (34.6 N in all) reads as
    # a tool pressed against something, so a 30 N hold keeps every foot down and a 40 N hold does not.
    env = make(gait_contact_force=hold_force)
    env.reset(
        seed=0,
        options={"scenario": {**STRAIGHT, "door_distance": 0.6, "ft_bias": [20.0, 20.0, 20.0, 0, 0, 0]}},
    )
    for _ in range(150):  # 3 s of full speed to the left: the legs must follow after ~1 s
        _, _, terminated, _, info = env.step(np.array([-1.0, 0, 0, 0, 0, 0]))
        assert not terminated, info["termination"]
    if hold_force < 20.0 * np.sqrt(3.0):
        assert info["gait_steps"] == 0 and info["workspace_limited"]
    else:
        assert info["gait_steps"] >= 1


def test_yaw_moment_turns_the_robot_45_degrees() -> None:
    env = make()
    env.reset(seed=0, options={"scenario": {**STRAIGHT, "door_distance": 0.8}})
    for _ in range(800):
        _, _, terminated, _, info = env.step(np.array([0, 0, 0, 0, 1.0, 0]))
        assert not terminated, info["termination"]
        q = env.physics.data.qpos[3:7]
        yaw = 2 * np.arctan2(q[3], q[0])
        if yaw > np.deg2rad(46):
            break
    assert np.rad2deg(yaw) > 45.0
    assert info["gait_steps"] >= 4


def test_pushing_the_latched_door_ends_in_force_limit_without_explosion() -> None:
    env = make()
    env.reset(seed=0, options={"scenario": {**STRAIGHT, "door_distance": 0.1}})
    for _ in range(600):
        obs, _, terminated, _, info = env.step(FORWARD)
        assert np.all(np.isfinite(obs))
        if terminated:
            break
    assert info["termination"] == "force_limit" and info["force_limit_by"] == "tool"
    assert info["peak_tool_force"] > env.force_limit
    assert np.isfinite(info["peak_tool_force"]) and not info["sim_unstable"]
    assert info["door_angle"] < 0.01  # the latch held
    assert np.all(np.isfinite(env.physics.data.qpos))


def test_declared_blocked_is_the_correct_outcome_on_a_locked_door() -> None:
    env = make()
    env.reset(seed=0, options={"scenario": {**STRAIGHT, "locked": True}})
    env.step(np.zeros(6))
    env.declare_blocked()
    _, reward, terminated, _, info = env.step(np.zeros(6))
    assert terminated and info["termination"] == "blocked" and info["correct_outcome"]
    assert reward > 0
    env.reset(seed=0, options={"scenario": STRAIGHT})
    env.declare_blocked()
    _, _, terminated, _, info = env.step(np.zeros(6))
    assert terminated and not info["correct_outcome"]


def test_env_pickles_and_renders_rgb() -> None:
    env = make(render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env))
    clone.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.shape == (120, 160, 3) and frame.std() > 1.0
    env.close()
    clone.close()


@pytest.mark.integration
def test_ppo_trains_across_episodes_in_a_subprocess(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # Two rollouts of 256 steps and two updates, across two episode truncations (200 steps each):
    # the whole SB3 loop on HexDoor-v0 in a fresh process (was 2000 steps, four rollouts of 512;
    # the length asserted nothing and cost ~1500 env steps).
    script = textwrap.dedent(
        f"""
        import gymnasium as gym, hexdoor_env
        from stable_baselines3 import PPO
        env = gym.make("HexDoor-v0", max_episode_steps=200)
        model = PPO("MlpPolicy", env, n_steps=256, batch_size=64, n_epochs=1, seed=0, verbose=0)
        model.learn(512)
        assert model.num_timesteps == 512 and model._n_updates == 2, (model.num_timesteps, model._n_updates)
        assert len(model.ep_info_buffer) >= 2  # episodes ended (truncated at 200 steps) inside the rollouts
        model.save(r"{tmp_path / "ppo"}")
        PPO.load(r"{tmp_path / "ppo"}")
        print("ok")
        """
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "ok" in result.stdout


def test_record_video_wrapper_records_frames(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Gymnasium's RecordVideo films the env headless and writes an MP4."""
    from gymnasium.wrappers import RecordVideo

    env = gym.make("HexDoor-v0", render_mode="rgb_array", width=96, height=72, shadows=False)
    wrapped = RecordVideo(
        env, video_folder=str(tmp_path), episode_trigger=lambda e: True, disable_logger=True
    )
    wrapped.reset(seed=0)
    for _ in range(4):
        wrapped.step(np.zeros(6))
    assert len(wrapped.recorded_frames) == 5 and wrapped.recorded_frames[0].shape == (72, 96, 3)
    wrapped.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 0


@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_every_accepted_start_faces_the_wall_within_the_experts_first_touch(side: float) -> None:
    # The farthest start the scenario accepts: 1.5 m off the centre of a 2 m door, 1 m from it,
    # yawed 45 deg away from the door.  Its heading meets the door plane on the wall (not past
    # its end), and within the expert's first touch (touch A goes forward up to first_touch_max).
    env = make()
    env.reset(
        seed=0,
        options={
            "scenario": {
                **STRAIGHT,
                "door_width": 2.0,
                "door_distance": 1.0,
                "lateral_offset": 1.5 * side,
                "door_yaw_deg": 45.0 * side,  # counter-clockwise: to the left (+y) for side +1
            }
        },
    )
    model = env.physics.model
    tip = env.physics.data.site_xpos[env.physics.tool_tip_site_id]  # world: x toward the door, y left
    q = env.physics.data.qpos[3:7]
    yaw = 2.0 * np.arctan2(q[3], q[0])
    heading = np.array([np.cos(yaw), np.sin(yaw)])
    travel = -tip[0] / heading[0]  # along the heading to the plane x = 0
    meets = tip[1] + travel * heading[1]
    wall = model.geom("wall_left" if side > 0 else "wall_right")
    wall_end = abs(wall.pos[1]) + wall.size[1]
    assert abs(meets) > 1.0 + 0.5  # beside the door: the wall, not the leaf
    assert abs(meets) < wall_end - 0.5
    assert travel < ExpertParams().first_touch_max
