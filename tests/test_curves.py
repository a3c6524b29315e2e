"""Learning curves from a run folder's monitor files (train/curves.py), on synthetic runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from train.curves import load_curve, main, plot_curves, rolling_mean, summary_row


def _write_monitor(path: Path, rows: list[tuple[float, int, float, bool]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = ['#{"t_start": 0.0, "env_id": "HexDoorLocateHandle-v0"}', "r,l,t,is_success"]
    lines += [f"{r},{length},{t},{success}" for r, length, t, success in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _run(tmp_path: Path) -> Path:
    run = tmp_path / "ppo" / "HexDoorLocateHandle-v0_1"
    # Two workers; the merged order is by end time t: 1.0 (w0), 2.0 (w1), 3.0 (w0).
    _write_monitor(run / "monitor" / "train_0.monitor.csv", [(1.0, 100, 1.0, False), (5.0, 50, 3.0, True)])
    _write_monitor(run / "monitor" / "train_1.monitor.csv", [(2.0, 200, 2.0, False)])
    _write_monitor(run / "monitor" / "eval_10000.monitor.csv", [(9.0, 10, 1.0, True)])  # not training
    (run / "eval").mkdir()
    np.savez(
        run / "eval" / "evaluations.npz",
        timesteps=np.array([200, 350]),
        results=np.array([[1.0, 3.0], [5.0, 7.0]]),
        ep_lengths=np.array([[10, 10], [10, 10]]),
        successes=np.array([[0.0, 1.0], [1.0, 1.0]]),
    )
    return run


def test_workers_merge_in_end_order_and_steps_accumulate(tmp_path: Path) -> None:
    curve = load_curve(_run(tmp_path), "ppo")
    assert curve.steps.tolist() == [100.0, 300.0, 350.0]
    assert curve.returns.tolist() == [1.0, 2.0, 5.0]
    assert curve.successes.tolist() == [0.0, 0.0, 1.0]
    assert curve.eval_steps.tolist() == [200.0, 350.0]
    assert curve.eval_success.tolist() == [0.5, 1.0]
    assert curve.eval_return.tolist() == [2.0, 6.0]
    row = summary_row(curve, window=2)
    assert row["episodes"] == 3 and row["steps"] == 350 and row["successes_total"] == 1
    assert row["success_last_window"] == 0.5 and row["return_last_window"] == 3.5


def test_rolling_mean_uses_the_available_history() -> None:
    assert rolling_mean(np.array([1.0, 3.0, 5.0, 7.0]), 2).tolist() == [1.0, 2.0, 4.0, 6.0]
    with pytest.raises(ValueError, match="window=0"):
        rolling_mean(np.ones(3), 0)


def test_figure_and_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = _run(tmp_path)
    out = plot_curves([load_curve(run)], tmp_path / "a.png", "title")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main([f"{run}=mine", "--out", str(tmp_path / "b.png")]) == 0
    assert '"run": "mine"' in capsys.readouterr().out
    assert (tmp_path / "b.png").stat().st_size > 1000


def test_a_folder_without_monitor_files_fails_clearly(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no monitor"):
        load_curve(tmp_path)
