"""Figures of an evaluation survive edge cases."""

from __future__ import annotations

from pathlib import Path

from eval.figures import write_figures


def _record(seed: int, yaw: float, success: bool) -> dict:
    return {
        "seed": seed,
        "policy": "expert",
        "suite": "paper",
        "is_success": success,
        "correct_outcome": success,
        "scenario": {
            "door_yaw_deg": yaw,
            "door_width": 1.13,
            "handle_side": "right",
            "lateral_offset": 0.0,
            "locked": False,
        },
    }


def test_all_successes_in_a_bin_plot_without_negative_error_bars(tmp_path: Path) -> None:
    # 59/59 successes made the Wilson upper bound round to just below 1.0 and crashed errorbar().
    records = [_record(i, -44.0 + 1.5 * i, True) for i in range(59)]
    files = write_figures(records, None, tmp_path)
    assert (tmp_path / "success_by_yaw.png").stat().st_size > 0
    assert files
