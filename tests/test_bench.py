"""The benchmark's replay runs exactly the env's physics (bench/bench_env.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench import bench_env
from hexdoor_env import fastpath


def test_replay_is_the_envs_physics_bit_for_bit() -> None:
    cases = {case.name: case for case in bench_env.make_cases()}
    try:
        for name in ("walk", "push"):
            recording = bench_env.record_case(cases[name], 40)
            assert len(recording.steps) == 40
            assert recording.ticks == 40 * cases[name].env.unwrapped.frame_skip
            bench_env.check_replay(recording)
    finally:
        for case in cases.values():
            case.env.close()


def test_replay_check_catches_a_different_trajectory() -> None:
    case = next(c for c in bench_env.make_cases() if c.name == "walk")
    try:
        recording = bench_env.record_case(case, 10)
        model, start, rows = recording.steps[5]
        recording.steps[5] = (model, start, rows + 1e-6)  # one step's set-points moved by 1 um
        with pytest.raises(RuntimeError, match="not bit-identical"):
            bench_env.check_replay(recording)
        assert np.isfinite(recording.ends[5]).all()
    finally:
        case.env.close()


@pytest.mark.integration
def test_bench_env_reports_the_paired_ratios(tmp_path: Path) -> None:
    out = tmp_path / "bench_env.json"
    result = bench_env.main(
        ["--seconds", "0.5", "--repeats", "1", "--vec-seconds", "0.1", "--chunk", "5", "--json", str(out)]
    )
    assert out.is_file()
    cases = result["paired"]["cases"]
    assert set(cases) == {"random", "walk", "push"}
    for case in cases.values():
        assert case["chunks"] == 5
        assert 0 < case["ticks"] <= 25 * 20  # 25 steps of 20 ticks (a force_limit stop cuts one short)
        assert 0.0 < case["ratio_env_over_replay"] < 2.0
        assert 0.0 < case["ratio_env_over_raw"] < 2.0
        if fastpath.kernels is not None:
            # The twin on the numpy reference ran the same chunks (its physics checked against the
            # same recording, else paired_run raises).
            assert 0.0 < case["reference_ratio_env_over_replay"] < 2.0
            assert 0.0 < case["speedup_over_reference"] < 5.0
        else:  # the env itself runs the reference: no twin
            assert "speedup_over_reference" not in case
    assert result["control_backend"] == fastpath.backend()


def test_parallel_physics_pass_repeats_for_its_duration(monkeypatch: pytest.MonkeyPatch) -> None:
    from bench import bench_parallel

    states, frame_skip = bench_parallel.record_states(20, 5)
    model = bench_parallel._physics_model()
    overall, passes = bench_parallel.physics_pass(model, states, frame_skip)
    assert len(passes) == 1 and overall > 0.0
    # A clock that advances 10 ms a reading (two readings a pass, one before): 50 ms is three
    # passes, however loaded the machine is.
    ticks = iter(range(1000))
    monkeypatch.setattr(bench_parallel.time, "perf_counter", lambda: 0.01 * next(ticks))
    overall, passes = bench_parallel.physics_pass(model, states, frame_skip, min_seconds=0.05)
    assert len(passes) == 3
    # The overall figure is the mean of equal-sized passes: inside their range (to rounding).
    assert min(passes) * (1 - 1e-12) <= overall <= max(passes) * (1 + 1e-12)


def test_time_to_success_reads_the_monitor_files(tmp_path: Path) -> None:
    from bench.bench_learning import time_to_success

    monitor = tmp_path / "monitor"
    monitor.mkdir()
    lines = ['#{"t_start": 0, "env_id": "HexDoorLocateHandleGuarded-v0"}', "r,l,t,is_success,easy_start"]
    # 10 easy successes (not counted), then 5 failures and 20 successes from the task's own start.
    lines += [f"100,3,{t},True,True" for t in range(10)]
    lines += [f"-5,9,{10 + t},False,False" for t in range(5)]
    lines += [f"100,4,{15 + t},True,False" for t in range(20)]
    (monitor / "train_0.monitor.csv").write_text("\n".join(lines) + "\n")
    result = time_to_success(tmp_path, level=0.9, window=20)
    assert result["own_start_episodes"] == 25
    # The window of 20 first holds >= 18 successes at the 18th success (2 failures left in it).
    assert result["reached_0.9"] == {"wall_s": 32.0, "env_steps": 5 * 9 + 18 * 4}
    assert result["best_eval"] is None
