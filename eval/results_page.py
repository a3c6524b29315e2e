"""``hexdoor report``: the project's results page, generated from the runs' ``results.json``.

Example::

    hexdoor report out/eval_paper100 out/eval_blocked20 out/eval_wide100 --out docs/results.md

The page holds the current numbers only, so that they cannot go stale: one summary table over
the runs, then each run's own summary, setting, outcomes and estimation sections (those of its
``results.md``, :func:`eval.report.results_markdown`, without the per-episode rows), each with
the command that produced it as its ``results.json`` records it, and at the end the hand-written
table of what was tried and not adopted (``--tried``, default ``docs/tried.md``).  Regenerate the
page rather than edit it; the history of measurements is in ``CHANGELOG.md``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from eval.output import atomic_write_text
from eval.records import scenario_openable
from eval.report import fmt, results_markdown

__all__ = ["KEPT_SECTIONS", "load_run", "main", "results_page", "summary_row"]

#: The sections of a run's results.md that the page keeps (the episode rows stay in the run's own).
KEPT_SECTIONS = (
    "Summary",
    "Setting: this suite next to the paper",
    "Outcomes",
    "Estimation accuracy and forces",
)
DEFAULT_TRIED = Path("docs/tried.md")


def load_run(path: str | Path) -> dict[str, Any]:
    """A run's ``results.json`` (``path``: the run folder or the file).

    Raises:
        FileNotFoundError: no results.json there.
        ValueError: a file that is not an evaluation's results.
    """
    file = Path(path)
    if file.is_dir():
        file = file / "results.json"
    if not file.is_file():
        raise FileNotFoundError(f"no results.json at {file}")
    results = json.loads(file.read_text(encoding="utf-8"))
    missing = [k for k in ("suite", "policy", "episodes", "records", "seeds") if k not in results]
    if missing:
        raise ValueError(f"{file} is not the results.json of hexdoor eval (no {missing})")
    results["_path"] = str(file.parent)
    return dict(results)


def _command(results: Mapping[str, Any]) -> str:
    """The run's command line as its results.json recorded it (``hexdoor eval ...``).

    An absolute path inside the current directory is shown relative to it, so that the page
    reads the same whichever checkout ran the command.
    """
    argv = [_relative(arg) for arg in (results.get("platform") or {}).get("argv") or []]
    if not argv:
        return "(not recorded)"
    if len(argv) > 1 and argv[1] == "eval":
        return "hexdoor " + shlex.join(argv[1:])
    return "python " + shlex.join(argv) + "  # evaluate() called from this program"


def _relative(arg: Any) -> str:
    text = str(arg)
    if not text.startswith("/"):
        return text
    try:
        return str(Path(text).relative_to(Path.cwd()))
    except ValueError:
        return text


def _mean_max(stats: Mapping[str, Any] | None, digits: int) -> str:
    if not stats or not stats.get("n"):
        return ""
    return f"{fmt(stats.get('mean'), digits)} / {fmt(stats.get('max'), digits)}"


def summary_row(results: Mapping[str, Any]) -> list[str]:
    """One row of the page's summary table."""
    n = int(results["episodes"])
    lo, hi = results["correct_outcome_ci95"]
    openable = [scenario_openable(r.get("scenario") or {}) for r in results["records"]]
    what = "safe stops" if not any(openable) else "successes" if all(openable) else "correct outcomes"
    force = results.get("peak_tool_force_n") or {}
    sim = results.get("success_sim_time_s") or results.get("sim_time_s") or {}
    versions = (results.get("platform") or {}).get("versions") or {}
    return [
        f"`{results['suite']}` ({results['seeds'][0]}-{results['seeds'][1]})",
        f"`{results.get('env_id', 'HexDoor-v0')}`",
        f"`{results['policy']}`",
        f"{results['correct_outcomes']}/{n} {what} ({100 * lo:.1f}-{100 * hi:.1f} %)",
        _mean_max(results.get("door_yaw_error_deg"), 2),
        _mean_max(results.get("door_normal_error_deg"), 2),
        _mean_max(results.get("handle_error_mm"), 1),
        f"{fmt(force.get('median'), 0)} / {fmt(force.get('max'), 0)}" if force.get("n") else "",
        f"{fmt(sim.get('median'), 1)} s" if sim.get("n") else "",
        f"mujoco {versions.get('mujoco', '?')}",
    ]


def _sections(markdown: str) -> list[str]:
    """The kept ``##`` sections of a run's results.md, each heading one level deeper."""
    out: list[str] = []
    keep = False
    for line in markdown.splitlines():
        if line.startswith("## "):
            keep = line[3:].strip() in KEPT_SECTIONS
        elif line.startswith("# "):
            keep = False
            continue
        if keep:
            out.append("#" + line if line.startswith("#") else line)
    return out


def results_page(runs: Sequence[Mapping[str, Any]], tried: str | None, command: str) -> str:
    """The page's Markdown for ``runs`` (loaded by :func:`load_run`) and the tried-and-not-adopted text."""
    header = [
        "suite (seeds)",
        "env",
        "policy",
        "correct outcome (Wilson 95 % CI)",
        "door yaw error mean / max (deg)",
        "door plane error mean / max (deg)",
        "handle error mean / max (mm)",
        "peak tool force median / max (N)",
        "simulated time of the successes, median",
        "software",
    ]
    lines = [
        "# Results",
        "",
        f"Generated by `{command}` from the runs' `results.json`; regenerate it rather than edit it.",
        "Simulated times, estimates and forces are deterministic (the same seeds give the same",
        "episodes); wall times belong to the machine and the run. The history of measurements is in",
        "`CHANGELOG.md`.",
        "",
        "## The current numbers",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "|".join("---" for _ in header) + "|",
    ]
    lines += ["| " + " | ".join(summary_row(r)) + " |" for r in runs]
    lines.append("")
    for results in runs:
        title = f"`{results['policy']}` on `{results['suite']}`"
        if results.get("env_id", "HexDoor-v0") != "HexDoor-v0":
            title += f" of `{results['env_id']}`"
        n = int(results["episodes"])
        lines += [
            f"## {title}",
            "",
            f"{n} episodes, seeds {results['seeds'][0]}..{results['seeds'][1]}, "
            f"{results['workers']} worker(s); the run's files and its per-episode table are in "
            f"`{results.get('_path', '?')}`.",
            "",
            "```sh",
            _command(results),
            "```",
            "",
            *_sections(results_markdown(results)),
        ]
    if tried:
        lines += [tried.rstrip(), ""]
    return "\n".join(lines).rstrip() + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """``hexdoor report RUN ... --out FILE [--tried FILE]``; returns the exit status."""
    parser = argparse.ArgumentParser(prog="hexdoor report", description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="run folders of hexdoor eval (or their results.json)")
    parser.add_argument("--out", required=True, type=Path, help="the page to write (e.g. docs/results.md)")
    parser.add_argument(
        "--tried",
        type=Path,
        default=DEFAULT_TRIED,
        help=f"Markdown appended at the end: what was tried and not adopted (default: {DEFAULT_TRIED}; "
        "a missing file is skipped)",
    )
    args = parser.parse_args(argv)
    try:
        runs = [load_run(p) for p in args.runs]
    except (FileNotFoundError, ValueError) as exc:
        print(f"hexdoor report: {exc}", file=sys.stderr)
        return 2
    tried = args.tried.read_text(encoding="utf-8") if args.tried.is_file() else None
    command = "hexdoor report " + shlex.join([*map(str, args.runs), "--out", str(args.out)])
    atomic_write_text(args.out, results_page(runs, tried, command))
    print(f"wrote {args.out} ({len(runs)} runs)")
    return 0
