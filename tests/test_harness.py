"""The evaluation harness (eval/harness.py, eval/cli.py, eval/report.py, eval/figures.py).

Everything here runs the scripted policy (policies/scripted.py) or small test policies defined
below, so it does not depend on the expert.  The policies are importable as
``tests.test_harness:<Class>``, which is how the harness loads them, also in spawned workers.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import types
from pathlib import Path
from typing import Any, ClassVar

import mujoco
import numpy as np
import pytest

from eval import cli
from eval.harness import (
    CRASH,
    SB3PolicyAdapter,
    atomic_path,
    atomic_write_json,
    atomic_write_text,
    estimation_errors,
    evaluate,
    handle_lateral_offset,
    load_policy,
    run_episode,
    summarise,
    wilson_interval,
)
from eval.report import results_markdown
from hexdoor_env import fastpath
from policies.scripted import ScriptedPolicy

ROOT = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------------------
# Test policies (module level, so `module:Class` specs and spawn workers can import them)
# ---------------------------------------------------------------------------
class CrashEveryOtherPolicy(ScriptedPolicy):
    """Raises on its 3rd step in the 1st, 3rd, ... instance of this process."""

    instances: ClassVar[int] = 0

    def __init__(self) -> None:
        super().__init__()
        self.crashes = CrashEveryOtherPolicy.instances % 2 == 0
        CrashEveryOtherPolicy.instances += 1
        self.calls = 0

    def act(self, obs: np.ndarray) -> np.ndarray:
        self.calls += 1
        if self.crashes and self.calls == 3:
            raise RuntimeError("boom on step 3")
        return super().act(obs)


class AlwaysCrashPolicy(ScriptedPolicy):
    """Raises on its 3rd step, every episode."""

    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def act(self, obs: np.ndarray) -> np.ndarray:
        self.calls += 1
        if self.calls == 3:
            raise RuntimeError("boom on step 3")
        return super().act(obs)


class StopAtStepFivePolicy(ScriptedPolicy):
    """Walks like the scripted policy, then asks for a safe stop on its 6th action (deterministic)."""

    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def act(self, obs: np.ndarray) -> np.ndarray:
        self.calls += 1
        if self.calls == 6:
            self.phase, self.stop_requested, self.stop_reason = "stopped", True, "test stop"
        return super().act(obs)


class FastScriptedPolicy(ScriptedPolicy):
    """The scripted policy at 0.06 m/s (a parametrised policy behind a `module:Class` spec)."""

    def __init__(self) -> None:
        super().__init__({"speed": 0.6})


# ---------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------
def _is_png(path: Path) -> bool:
    data = path.read_bytes()
    return len(data) > 1000 and data[:8] == PNG_MAGIC


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def _temp_files(directory: Path) -> list[str]:
    return [p.name for p in directory.iterdir() if p.name.startswith(".") or ".tmp" in p.name]


def _assert_stats(stats: dict[str, Any], keys: tuple[str, ...]) -> None:
    assert isinstance(stats["n"], int)
    for k in keys:
        assert stats[k] is None or isinstance(stats[k], float), (k, stats)


# ---------------------------------------------------------------------------
# Statistics and small pieces
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("k", "n", "expected"),
    [(0, 10, (0.0, 0.278)), (10, 10, (0.722, 1.0)), (5, 10, (0.237, 0.763)), (0, 0, (0.0, 1.0))],
)
def test_wilson_interval_known_values(k: int, n: int, expected: tuple[float, float]) -> None:
    lo, hi = wilson_interval(k, n)
    assert round(lo, 3) == pytest.approx(expected[0]) and round(hi, 3) == pytest.approx(expected[1])
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_handle_lateral_offset_from_the_scenario() -> None:
    half = 1.13 / 2 - 0.065
    right = {"handle_side": "right", "door_width": 1.13, "lateral_offset": 0.1}
    left = {"handle_side": "left", "door_width": 1.13, "lateral_offset": 0.1}
    assert handle_lateral_offset(right) == pytest.approx(half + 0.1)  # right = world -y
    assert handle_lateral_offset(left) == pytest.approx(half - 0.1)


def test_estimation_errors_against_ground_truth() -> None:
    truth = {
        "door_yaw_deg": 10.0,
        "door_normal_start": np.array([0.0, 0.0, 1.0]),
        "handle_origin_start": np.array([0.5, 0.4, -1.0]),
    }
    est = {
        "door_yaw_deg": 13.0,
        "door_normal": [np.sin(np.deg2rad(3.0)), 0.0, np.cos(np.deg2rad(3.0))],
        "handle_origin": np.array([0.503, 0.4, -0.996]),
    }
    err = estimation_errors(est, truth)
    assert err["door_yaw_error_deg"] == pytest.approx(3.0)
    assert err["door_normal_error_deg"] == pytest.approx(3.0)
    assert err["handle_error_mm"] == pytest.approx(5.0)
    assert estimation_errors({}, truth) == dict.fromkeys(err)
    assert estimation_errors({"door_yaw_deg": -175.0}, {**truth, "door_yaw_deg": 175.0})[
        "door_yaw_error_deg"
    ] == pytest.approx(10.0)


def test_atomic_write_replaces_or_leaves_untouched(tmp_path: Path) -> None:
    target = tmp_path / "results.json"
    atomic_write_json(target, {"a": np.float64(1.5), "b": np.arange(3), "c": float("nan")})
    assert json.loads(target.read_text()) == {"a": 1.5, "b": [0, 1, 2], "c": None}
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half-written")
        raise RuntimeError("interrupted")
    assert json.loads(target.read_text())["a"] == 1.5  # the old file survives a failed write
    atomic_write_text(tmp_path / "x.md", "hello\n")
    assert (tmp_path / "x.md").read_text() == "hello\n"
    assert _temp_files(tmp_path) == []


def test_scripted_policy_interface_and_batched_predict() -> None:
    policy = load_policy("scripted")
    assert isinstance(policy, ScriptedPolicy)
    assert (policy.phase, policy.stop_requested, policy.stop_reason, policy.estimates) == (
        "approach",
        False,
        None,
        {},
    )
    obs = np.zeros((2, 49))
    actions, _ = policy.predict(obs, episode_start=np.array([True, True]))
    assert actions.shape == (2, 6) and np.allclose(actions[:, 2], -0.3)
    obs[1, 2] = 50.0  # the door pushes env 1's tool back
    actions, _ = policy.predict(obs)
    assert actions[0, 2] == pytest.approx(-0.3) and np.all(actions[1] == 0.0)
    single = policy.act(obs[1])
    assert single.shape == (6,) and policy.stop_requested and policy.stop_reason == "touched"
    assert policy.phase == "stopped"
    policy.reset()
    assert policy.phase == "approach" and not policy.stop_requested


def test_a_bad_policy_spec_fails_before_any_episode(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [
        "eval",
        "--policy",
        str(tmp_path / "missing.zip"),
        "--episodes",
        "3",
        "--out",
        str(tmp_path / "o"),
    ]
    assert cli.main([*argv, "--no-progress"]) == 2
    assert "missing.zip" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_load_policy_specs() -> None:
    assert isinstance(load_policy("tests.test_harness:FastScriptedPolicy"), FastScriptedPolicy)
    with pytest.raises(ValueError, match="unknown policy"):
        load_policy("no-such-policy")
    with pytest.raises(ValueError, match="no callable"):
        load_policy("tests.test_harness:NoSuchClass")


# ---------------------------------------------------------------------------
# Episodes
# ---------------------------------------------------------------------------
def test_stop_request_declares_blocked() -> None:
    rec = run_episode("tests.test_harness:StopAtStepFivePolicy", "paper", 3, max_steps=50, record=True)
    assert rec["outcome"] == "blocked" and rec["termination"] == "blocked"
    assert rec["steps"] == 6  # 5 steps walking, then the stop: declare_blocked + one more step
    assert rec["stop_requested"] and rec["stop_reason"] == "test stop"
    assert rec["policy_phase_at_end"] == "stopped"
    assert rec["final_phase"] == "approach"  # the phase it stopped in
    assert [p for _, p in rec["phase_timeline"]] == ["approach", "stopped"]
    assert rec["correct_outcome"] is False  # the paper suite's doors are not locked
    assert len(rec["trace"]) == rec["steps"] + 1
    # the step that ends the declared stop simulates nothing and reports no force of its own
    assert set(rec["peak_tool_force_by_phase_n"]) == {"approach"}
    row = rec["trace"][0]
    assert len(row["tool_tip"]) == 3 and np.shape(row["feet"]) == (6, 3) and len(row["wrench"]) == 6
    json.dumps(rec, allow_nan=False)
    blocked = run_episode("tests.test_harness:StopAtStepFivePolicy", "blocked", 3, max_steps=50)
    assert blocked["outcome"] == "blocked" and blocked["correct_outcome"] is True


def test_eval_cli_four_episodes_two_workers(tmp_path: Path) -> None:
    out = tmp_path / "ev"
    argv = ["eval", "--policy", "scripted", "--suite", "paper", "--episodes", "4", "--seed", "7"]
    rc = cli.main([*argv, "--workers", "2", "--out", str(out), "--max-steps", "300", "--no-progress"])
    assert rc == 0
    results = json.loads((out / "results.json").read_text())
    assert results["episodes"] == 4 and results["suite"] == "paper" and results["policy"] == "scripted"
    assert results["seed"] == 7 and results["workers"] == 2
    for key in ("success_rate", "correct_outcome_rate"):
        rate = results[key]
        lo, hi = results[key.replace("_rate", "_ci95")]
        assert isinstance(rate, float) and 0.0 <= lo <= rate <= hi <= 1.0
    assert isinstance(results["failures_by_phase"], dict)
    assert isinstance(results["failures_by_termination"], dict)
    assert sum(results["failures_by_phase"].values()) == results["failures"]
    assert sum(results["failures_by_termination"].values()) == results["failures"]
    _assert_stats(results["door_yaw_error_deg"], ("mean", "median", "max"))
    _assert_stats(results["handle_error_mm"], ("mean", "median", "max"))
    _assert_stats(results["peak_tool_force_n"], ("median", "max"))
    assert isinstance(results["sim_time_s"]["median"], float)
    assert isinstance(results["wall_time_s"]["median"], float) and results["wall_time_s"]["median"] > 0
    assert isinstance(results["realtime_factor"], float) and results["realtime_factor"] > 0
    assert isinstance(results["total_wall_time_s"], float)
    versions = results["platform"]["versions"]
    assert versions["mujoco"] == mujoco.__version__ and versions["numpy"] == np.__version__
    assert results["platform"]["control_backend"] == fastpath.backend()
    paper = results["paper_setting"]
    assert paper["door_height_m"] == 2.025 and paper["door_width_m"] == 1.13
    assert paper["door_yaw_deg"] == [-45.0, 45.0] and paper["handle_height_m"] == [0.99, 1.03]
    records = results["records"]
    assert [r["seed"] for r in records] == [7, 8, 9, 10]  # sorted by seed
    for r in records:
        assert "trace" not in r
        assert r["outcome"] in ("timeout", "blocked", "force_limit", "fall", "sim_unstable", "success")
        assert isinstance(r["scenario"], dict) and isinstance(r["phase_timeline"], list)
        assert r["final_phase"] == "approach" and r["steps"] <= 301
        assert isinstance(r["peak_tool_force_n"], float) and isinstance(r["sim_time_s"], float)
        # every step's peak belongs to one phase, so the phases' largest is the episode's peak
        assert set(r["peak_tool_force_by_phase_n"]) == {"approach"}
        assert max(r["peak_tool_force_by_phase_n"].values()) == r["peak_tool_force_n"]
        assert r["door_yaw_error_deg"] is None and r["handle_error_mm"] is None  # no estimates
    by_phase = results["peak_tool_force_by_phase_n"]
    assert set(by_phase) == {"approach"} and by_phase["approach"]["n"] == 4
    assert by_phase["approach"]["max"] == results["peak_tool_force_n"]["max"]
    # The one phase lasts the whole episode: its time statistics are the episodes' own.
    times = results["sim_time_by_phase_s"]
    assert set(times) == {"approach"} and times["approach"]["n"] == 4
    assert times["approach"]["max"] == max(r["sim_time_s"] for r in records)
    md = (out / "results.md").read_text()
    assert "success rate" in md and "2025 mm" in md and "| 10 |" in md
    assert "By phase: simulated time (s) and peak tool force (N)" in md
    assert f"mujoco {mujoco.__version__}" in md
    layer = {"c": "C kernels", "numpy": "numpy reference"}[fastpath.backend()]
    assert f"control layer: {layer}." in md
    for name in ("episode_traces.png", "success_by_yaw.png", "success_by_handle_offset.png"):
        assert _is_png(out / name), name
        width, height = _png_size(out / name)
        assert width > 300 and height > 200
    trace = json.loads((out / "episode_7_trace.json").read_text())["trace"]
    assert trace[0]["phase"] == "approach" and len(trace) == records[0]["steps"] + 1
    lines = (out / "episodes.jsonl").read_text().splitlines()
    assert sorted(json.loads(line)["seed"] for line in lines) == [7, 8, 9, 10]
    assert _temp_files(out) == []  # every file was written atomically


def test_results_by_opening_direction_on_the_mixed_suite(tmp_path: Path) -> None:
    """``by_opening`` counts each direction's episodes from the records' scenarios; the report
    shows the table only where a pull door is among them (a push-only report is unchanged)."""
    out = tmp_path / "mixed"
    argv = ["eval", "--policy", "scripted", "--suite", "mixed", "--episodes", "4", "--seed", "0"]
    assert cli.main([*argv, "--workers", "1", "--out", str(out), "--max-steps", "20", "--no-progress"]) == 0
    results = json.loads((out / "results.json").read_text())
    openings = [r["scenario"]["opening"] for r in results["records"]]
    assert set(openings) == {"push", "pull"}  # seeds 0-3 of `mixed` draw both
    by_opening = results["by_opening"]
    assert {k: v["episodes"] for k, v in by_opening.items()} == {o: openings.count(o) for o in set(openings)}
    for opening, group in by_opening.items():
        wins = sum(r["is_success"] for r in results["records"] if r["scenario"]["opening"] == opening)
        assert group["successes"] == wins and group["success_ci95"][0] <= group["success_rate"]
    assert results["suite_setting"]["opening"] == {"choice": ["push", "pull"]}
    # The scripted policy never opens a door: no leaf met the robot, and HexDoor-v0 says so.
    assert all(r["peak_leaf_body_force_n"] == 0.0 for r in results["records"])
    md = (out / "results.md").read_text()
    assert "### By opening direction" in md and "| pull |" in md
    paper = summarise([{**r, "scenario": {**r["scenario"], "opening": "push"}} for r in results["records"]])
    assert set(paper["by_opening"]) == {"push"}
    # Which limit ended each force_limit: counted in the summary, a table in the report only
    # where a leaf's limit is among them.
    assert all(r["force_limit_by"] is None for r in results["records"] if r["termination"] != "force_limit")
    assert "by the limit that ended it" not in md
    limited = [
        {**r, "termination": "force_limit", "outcome": "force_limit", "force_limit_by": by}
        for r, by in zip(results["records"], ("tool", "leaf", "leaf", None), strict=True)
    ]
    split = summarise(limited)
    assert split["force_limits_by"] == {"tool": 2, "leaf": 2}  # a record without the field: the tool's
    md_split = results_markdown({**results, **split})
    assert "`force_limit` by the limit that ended it" in md_split and "| leaf | 2 | 50.0 % |" in md_split


def test_same_seed_same_episodes_whatever_the_workers(tmp_path: Path) -> None:
    kw: dict[str, Any] = {"max_steps": 150, "progress": False, "figures": False}
    a = evaluate("scripted", "paper", 2, 11, 1, tmp_path / "a", **kw)["records"]
    b = evaluate("scripted", "paper", 2, 11, 2, tmp_path / "b", **kw)["records"]
    keys = ("seed", "scenario", "outcome", "final_phase", "phase_timeline", "steps", "sim_time_s")
    assert [{k: r[k] for k in keys} for r in a] == [{k: r[k] for k in keys} for r in b]
    assert [r["peak_tool_force_n"] for r in a] == [r["peak_tool_force_n"] for r in b]
    assert [r["seed"] for r in a] == [11, 12] and a[0]["scenario"] != a[1]["scenario"]
    alone = run_episode("scripted", "paper", 12, max_steps=150)  # an episode is a function of its seed
    assert alone["scenario"] == a[1]["scenario"] and alone["peak_tool_force_n"] == a[1]["peak_tool_force_n"]


def test_a_crashing_episode_is_recorded_and_the_others_survive(tmp_path: Path) -> None:
    CrashEveryOtherPolicy.instances = 0
    results = evaluate(
        "tests.test_harness:CrashEveryOtherPolicy",
        "paper",
        3,
        0,
        1,
        tmp_path,
        progress=False,
        max_steps=20,
    )
    outcomes = [r["outcome"] for r in results["records"]]
    assert outcomes == [CRASH, "timeout", CRASH]
    crashed = results["records"][0]
    assert "RuntimeError: boom on step 3" in crashed["error"] and crashed["steps"] == 2
    assert crashed["final_phase"] == "approach"
    assert results["records"][1]["error"] is None and results["records"][1]["steps"] == 20
    assert results["crashes"] == 2 and results["failures_by_termination"][CRASH] == 2
    assert (tmp_path / "results.md").is_file() and _is_png(tmp_path / "episode_traces.png")
    # In spawned workers too: the pool survives and every episode comes back.
    results = evaluate(
        "tests.test_harness:AlwaysCrashPolicy", "paper", 2, 0, 2, tmp_path / "w", progress=False, max_steps=20
    )
    assert [r["outcome"] for r in results["records"]] == [CRASH, CRASH]
    assert all("boom on step 3" in r["error"] for r in results["records"])
    assert summarise(results["records"])["success_rate"] == 0.0


def test_video_through_python_m_eval_cli(tmp_path: Path) -> None:
    out = tmp_path / "vid"
    cmd = [sys.executable, "-m", "eval.cli", "eval", "--policy", "scripted", "--episodes", "1", "--seed", "4"]
    cmd += ["--workers", "1", "--max-steps", "50", "--video", "--out", str(out), "--no-progress"]
    cmd += ["--no-figures"]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "median wall time per episode" in proc.stdout and "sim/wall ratio" in proc.stdout
    video = out / "episode_4.mp4"
    data = video.read_bytes()
    assert len(data) > 1000 and data[4:8] == b"ftyp"  # an MP4 container
    results = json.loads((out / "results.json").read_text())
    assert results["files"]["video"] == "episode_4.mp4" and results["records"][0]["video"]
    assert _temp_files(out) == []


# ---------------------------------------------------------------------------
# Learned policies and the train subcommand
# ---------------------------------------------------------------------------
def test_load_policy_wraps_saved_sb3_models(tmp_path: Path) -> None:
    import gymnasium as gym
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import hexdoor_env  # noqa: F401

    env = gym.make("HexDoor-v0", max_episode_steps=10)
    (tmp_path / "ppo").mkdir()
    (tmp_path / "sac").mkdir()
    PPO("MlpPolicy", env, n_steps=8, batch_size=8, device="cpu").save(tmp_path / "ppo" / "best_model.zip")
    SAC("MlpPolicy", env, buffer_size=10, device="cpu").save(tmp_path / "sac" / "model.zip")
    venv = VecNormalize(DummyVecEnv([lambda: gym.make("HexDoor-v0", max_episode_steps=10)]))
    rms: Any = venv.obs_rms
    rms.mean[:] = 1.0
    venv.save(str(tmp_path / "ppo" / "vecnormalize.pkl"))
    obs = np.zeros(49)
    for spec, algo, normalised in (
        (str(tmp_path / "ppo" / "best_model.zip"), "PPO", True),
        (str(tmp_path / "ppo"), "PPO", True),  # a run directory
        (str(tmp_path / "sac" / "model.zip"), "SAC", False),
    ):
        policy = load_policy(spec)
        assert isinstance(policy, SB3PolicyAdapter) and policy.algorithm == algo
        assert (policy.vecnormalize is not None) == normalised
        assert policy.phase == "learned" and not policy.stop_requested and policy.estimates == {}
        action = policy.act(obs)
        assert action.shape == (6,) and np.all(np.abs(action) <= 1.0)
        batch, _ = policy.predict(np.zeros((3, 49)))
        assert np.shape(batch) == (3, 6)
    rec = run_episode(str(tmp_path / "sac" / "model.zip"), "paper", 0, max_steps=5)
    assert rec["outcome"] in ("timeout", "force_limit", "fall", "sim_unstable"), rec.get("error")
    assert rec["final_phase"] == "learned" and rec["steps"] <= 5


def test_train_subcommand_forwards_or_fails_clearly(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "train.cli", None)  # import fails
    assert cli.main(["train", "--algo", "ppo"]) == 2
    assert "train.cli" in capsys.readouterr().err
    seen: list[list[str]] = []

    def fake_main(argv: list[str]) -> int:
        seen.append(argv)
        return 0

    fake = types.ModuleType("train.cli")
    fake.main = fake_main  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "train.cli", fake)
    assert cli.main(["train", "--algo", "ppo", "--steps", "10"]) == 0
    assert seen == [["--algo", "ppo", "--steps", "10"]]


# ---------------------------------------------------------------------------
# The expert through the harness (long: run with `pytest -m slow`)
# ---------------------------------------------------------------------------
@pytest.mark.slow
def test_expert_episode_through_the_harness(tmp_path: Path) -> None:
    results = evaluate("expert", "paper", 1, 0, 1, tmp_path, progress=False)
    rec = results["records"][0]
    assert rec["outcome"] != CRASH, rec["error"]
    assert rec["phase_timeline"][0][1] == "locate_door"
    assert _is_png(tmp_path / "episode_traces.png")


def test_expert_warm_started_on_the_handle_phase_env() -> None:
    """`--env HexDoorLocateHandle-v0`: the expert resumes in locate_handle and finds the handle.

    Seed 1 of the paper suite puts the handle 0.56 m to the robot's right (where it searches
    first): about 41 s of simulated time, ~10 s of wall time.
    """
    rec = run_episode("expert", "paper", 1, max_steps=None, env_id="HexDoorLocateHandle-v0")
    assert rec["outcome"] == "success", rec["error"] or rec["outcome"]
    assert rec["phase_timeline"][0][1] == "locate_handle"  # never ran locate_door or align
    assert rec["sim_time_s"] < 60.0
    assert rec["peak_tool_force_n"] < 100.0
    assert "locate_handle" in rec["peak_tool_force_by_phase_n"]
    assert max(rec["peak_tool_force_by_phase_n"].values()) == rec["peak_tool_force_n"]
    summary = summarise([rec])
    assert summary["success_sim_time_s"]["median"] == rec["sim_time_s"]


def test_the_side_balanced_median_weighs_each_handle_side_one_half() -> None:
    def rec(side: str, t: float, ok: bool = True) -> dict[str, Any]:
        return {"scenario": {"handle_side": side}, "is_success": ok, "correct_outcome": ok, "sim_time_s": t}

    # Three fast right-hand handles and one slow left-hand one: the plain median is a right-hand
    # time, the side-balanced one lies between the sides (the left weighs as much as the right).
    records = [rec("right", 20.0), rec("right", 21.0), rec("right", 22.0), rec("left", 70.0)]
    summary = summarise(records)
    assert summary["success_sim_time_s"]["median"] == 21.5
    assert summary["success_sim_time_by_side_s"]["left"]["median"] == 70.0
    assert summary["success_sim_time_by_side_s"]["right"]["n"] == 3
    assert summary["success_sim_time_side_balanced_median_s"] == 46.0  # (22 + 70) / 2, at one half exactly
    # Equal counts per side: the plain median.
    balanced = [rec("right", 20.0), rec("left", 70.0), rec("right", 30.0), rec("left", 60.0)]
    assert summarise(balanced)["success_sim_time_side_balanced_median_s"] == 45.0
    # Failures do not count, and one side alone gives none.
    assert (
        summarise([*records[:3], rec("left", 5.0, ok=False)])["success_sim_time_side_balanced_median_s"]
        is None
    )


def test_phase_times_run_from_each_phase_change_to_the_next_or_the_end() -> None:
    from eval.stats import phase_time_stats

    records = [
        {"phase_timeline": [[0.0, "a"], [10.0, "b"], [25.0, "stopped"]], "sim_time_s": 25.0},
        {"phase_timeline": [[0.0, "a"], [4.0, "b"]], "sim_time_s": 9.0},
        {"phase_timeline": [[0.0, "a"]], "sim_time_s": 30.0},
    ]
    times = phase_time_stats(records)
    assert set(times) == {"a", "b"}  # the end states are not phases
    assert times["a"]["n"] == 3 and times["a"]["median"] == 10.0 and times["a"]["max"] == 30.0
    assert times["b"]["n"] == 2 and times["b"]["mean"] == (15.0 + 5.0) / 2
