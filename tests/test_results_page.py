"""``hexdoor report`` (eval/results_page.py): the results page from runs' results.json."""

from __future__ import annotations

from pathlib import Path

import pytest

from eval.cli import main as hexdoor_main
from eval.harness import evaluate


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    root = tmp_path_factory.mktemp("runs")
    out = []
    for suite, seed in (("paper", 3), ("blocked", 4)):
        path = root / suite
        evaluate("scripted", suite, 2, seed, 1, path, progress=False, max_steps=30, figures=False)
        out.append(path)
    return out


def test_the_page_has_one_row_per_run_and_no_episode_rows(runs: list[Path], tmp_path: Path) -> None:
    tried = tmp_path / "tried.md"
    tried.write_text(
        "## Tried and not adopted\n\n| attempt | result | commit |\n|---|---|---|\n| x | y | abc1234 |\n"
    )
    page = tmp_path / "results.md"
    assert hexdoor_main(["report", *map(str, runs), "--out", str(page), "--tried", str(tried)]) == 0
    text = page.read_text()
    assert text.startswith("# Results\n") and "regenerate it rather than edit it" in text
    table = [line for line in text.splitlines() if line.startswith("| `")]
    assert len(table) == 2
    assert table[0].startswith("| `paper` (3-4) | `HexDoor-v0` | `scripted` |")
    assert table[1].startswith("| `blocked` (4-5) |") and "safe stops" in table[1]
    # Each run: its command as recorded, its sections one level down, no per-episode table.
    assert text.count("hexdoor eval --policy scripted --suite") == 0  # evaluate() was called from Python
    assert "### Summary" in text and "### Outcomes" in text and "### Estimation accuracy and forces" in text
    assert "## Episodes" not in text and "### Episodes" not in text
    assert text.rstrip().endswith("| x | y | abc1234 |")


def test_a_folder_without_results_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = hexdoor_main(["report", str(tmp_path), "--out", str(tmp_path / "page.md")])
    assert rc == 2 and f"no results.json at {tmp_path / 'results.json'}" in capsys.readouterr().err
    assert not (tmp_path / "page.md").exists()


def test_a_command_run_with_absolute_paths_in_the_checkout_reads_relative(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from eval.results_page import _command

    monkeypatch.chdir(tmp_path)
    argv = ["/venv/bin/hexdoor", "eval", "--suite", "paper", "--out", str(tmp_path / "out" / "run")]
    assert _command({"platform": {"argv": argv}}) == "hexdoor eval --suite paper --out out/run"
    outside = ["/venv/bin/hexdoor", "eval", "--out", "/elsewhere/run"]
    assert _command({"platform": {"argv": outside}}).endswith("--out /elsewhere/run")
