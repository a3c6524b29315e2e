"""``results.md``: the evaluation results as Markdown tables, next to the paper's setting."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from hexdoor_env import fastpath

#: Episodes listed one per row in the Markdown report (all are in ``results.json``).
MAX_EPISODE_ROWS = 200

_PAPER_ROWS: tuple[tuple[str, str, str], ...] = (
    # (label with the suite's unit, scenario field, what the paper used)
    ("door height (m)", "door_height", "2025 mm"),
    ("door width (m)", "door_width", "1130 mm"),
    ("door closer stiffness (N m/rad)", "closer_stiffness", "a closer (rebound), not quantified"),
    ("latch", "latch", "yes"),
    ("locked", "locked", "no"),
    ("handle jammed", "handle_jammed", "no"),
    ("start yaw to the door normal (deg)", "door_yaw_deg", "up to +-45 deg"),
    ("handle height (m)", "handle_height", "99-103 cm (assumed range)"),
    ("handle side", "handle_side", "either (search right, then left)"),
    ("tool tip to door (m)", "door_distance", "not given"),
    ("robot offset from door centre (m)", "lateral_offset", "not given"),
    ("F/T force noise std (N)", "ft_noise_std", "not given (ATI Mini58)"),
    ("opening", "opening", "push (pull doors: 'with some revisions on the trajectory planning', not shown)"),
)


#: The estimation-and-force rows of a results table: (results.json key, label).
ESTIMATION_ROWS = (
    ("door_yaw_error_deg", "door yaw error (deg)"),
    ("door_normal_error_deg", "door normal error (deg)"),
    ("handle_error_mm", "handle origin error (mm)"),
    ("peak_tool_force_n", "peak tool force (N)"),
)


def fmt_short(value: Any) -> str:
    """A table cell: floats to 3 significant digits, ``-`` for ``None``, anything else as ``str``."""
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def fmt(value: Any, digits: int = 2) -> str:
    """A number with ``digits`` decimals, ``-`` for ``None``; anything else as ``str``."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _rule(rule: Mapping[str, Any]) -> str:
    if "uniform" in rule:
        lo, hi = rule["uniform"]
        return f"uniform {fmt(lo, 3)} .. {fmt(hi, 3)}"
    if "choice" in rule:
        return "one of " + ", ".join(str(v) for v in rule["choice"])
    return f"fixed {fmt(rule.get('fixed'), 3)}"


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return [*lines, ""]


def _side_time_rows(results: Mapping[str, Any]) -> list[list[str]]:
    """The successful episodes' median time per handle side and side-balanced, where both sides succeeded."""
    balanced = results.get("success_sim_time_side_balanced_median_s")
    if balanced is None:
        return []
    by_side = results.get("success_sim_time_by_side_s") or {}
    sides = ", ".join(f"{side} {fmt(s.get('median'))} s ({s.get('n', 0)})" for side, s in by_side.items())
    return [
        ["median simulated time of the successful episodes per handle side (episodes)", sides],
        ["the same with each handle side weighing one half (as the suites draw them)", f"{fmt(balanced)} s"],
    ]


def _rate(rate: float, k: int, n: int, ci: Sequence[float]) -> str:
    return f"{100 * rate:.1f} % ({k}/{n}), 95 % Wilson CI [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}] %"


def _counts(title: str, counts: Mapping[str, int], total: int) -> list[str]:
    lines = [f"### {title}", ""]
    if not counts:
        return [*lines, "none", ""]
    rows = [[k, v, f"{100 * v / total:.1f} %" if total else "-"] for k, v in counts.items()]
    return lines + _table(["", "episodes", "share"], rows)


def results_markdown(results: Mapping[str, Any]) -> str:
    """The Markdown report of an :func:`eval.harness.evaluate` result dict."""
    n = int(results["episodes"])
    lines = [
        f"# hexdoor evaluation: `{results['policy']}` on the `{results['suite']}` suite"
        + (f" of `{results['env_id']}`" if results.get("env_id", "HexDoor-v0") != "HexDoor-v0" else ""),
        "",
        f"{n} episodes, seeds {results['seeds'][0]}..{results['seeds'][1]}, at most "
        f"{results['max_steps']} steps each, {results['workers']} worker(s).",
        "",
    ]
    lines += _summary_section(results, n)
    lines += _setting_section(results, n)
    lines += _outcomes_section(results, n)
    lines += _accuracy_section(results)
    lines += _episodes_section(list(results["records"]))
    files = results.get("files") or {}
    if files:
        lines += ["## Files", ""] + [f"- {k}: `{v}`" for k, v in files.items()] + [""]
    lines += [f"Paper: {results['paper_setting']['reference']}.", ""]
    return "\n".join(lines)


def _summary_section(results: Mapping[str, Any], n: int) -> list[str]:
    """Success and correct-outcome rates, times, throughput, and the software that ran."""
    sim, wall = results["sim_time_s"], results["wall_time_s"]
    lines = ["## Summary", ""]
    lines += _table(
        ["metric", "value"],
        [
            [
                "success rate",
                _rate(results["success_rate"], results["successes"], n, results["success_ci95"]),
            ],
            [
                "correct outcome rate (success, or a safe stop on a door the robot cannot open)",
                _rate(
                    results["correct_outcome_rate"],
                    results["correct_outcomes"],
                    n,
                    results["correct_outcome_ci95"],
                ),
            ],
            ["crashes", results["crashes"]],
            ["median simulated time per episode", f"{fmt(sim['median'])} s"],
            [
                "median simulated time of the successful episodes (time to locate on a phase env)",
                f"{fmt((results.get('success_sim_time_s') or {}).get('median'))} s",
            ],
            *_side_time_rows(results),
            ["median wall time per episode", f"{fmt(wall['median'])} s"],
            ["real-time factor (total sim / total episode wall time)", fmt(results["realtime_factor"])],
            ["total wall time (all workers)", f"{fmt(results['total_wall_time_s'], 1)} s"],
            ["throughput (sim s per wall s, all workers)", fmt(results["throughput_sim_s_per_wall_s"])],
        ],
    )
    platform = results.get("platform") or {}
    versions = platform.get("versions") or {}
    if versions:
        label = fastpath.BACKEND_LABELS.get(str(platform.get("control_backend")))  # older runs: none
        layer = f"; control layer: {label}" if label else ""
        lines += [
            "Software: " + ", ".join(f"{name} {version}" for name, version in versions.items()) + layer + ".",
            "",
        ]
    return lines


def _setting_section(results: Mapping[str, Any], n: int) -> list[str]:
    """The suite's scenario ranges next to the paper's setting."""
    lines = ["## Setting: this suite next to the paper", ""]
    suite = results["suite_setting"]
    rows = [[label, paper, _rule(suite[field])] for label, field, paper in _PAPER_ROWS if field in suite]
    rows.append(["results reported", str(results["paper_setting"]["results"]), f"{n} episodes (this run)"])
    return lines + _table(["", "paper (Chen, Gao & Pan 2017)", f"suite `{results['suite']}`"], rows)


def _outcomes_section(results: Mapping[str, Any], n: int) -> list[str]:
    """Outcome counts, failures by phase, termination and force limit, and by opening direction."""
    lines = ["## Outcomes", ""]
    lines += _counts("All episodes by outcome", results["outcomes"], n)
    lines += _counts(
        "Failures by phase (the phase the policy ended in)", results["failures_by_phase"], results["failures"]
    )
    lines += _counts("Failures by termination", results["failures_by_termination"], results["failures"])
    limits_by = results.get("force_limits_by") or {}
    if set(limits_by) - {"tool"}:
        lines += _counts(
            "`force_limit` by the limit that ended it (tool: the F/T sensor; leaf: the door on the body"
            " or a leg)",
            limits_by,
            sum(limits_by.values()),
        )
    by_opening = results.get("by_opening") or {}
    if set(by_opening) - {"push"}:
        rows = [
            [
                opening,
                g["episodes"],
                _rate(g["success_rate"], g["successes"], g["episodes"], g["success_ci95"]),
                _rate(
                    g["correct_outcome_rate"], g["correct_outcomes"], g["episodes"], g["correct_outcome_ci95"]
                ),
            ]
            for opening, g in by_opening.items()
        ]
        lines += ["### By opening direction (the robot is not told it)", ""]
        lines += _table(["opening", "episodes", "success", "correct outcome"], rows)
    return [*lines, f"A failure is {results['failure_definition']}.", ""]


def _accuracy_section(results: Mapping[str, Any]) -> list[str]:
    """Estimation errors, and simulated time and peak tool force by phase."""
    lines = ["## Estimation accuracy and forces", ""]
    est_rows = []
    for key, label in ESTIMATION_ROWS:
        s = results.get(key) or {}
        est_rows.append([label, fmt(s.get("mean")), fmt(s.get("median")), fmt(s.get("max")), s.get("n", 0)])
    lines += _table(["quantity", "mean", "median", "max", "n"], est_rows)
    by_phase = results.get("peak_tool_force_by_phase_n") or {}
    if by_phase:
        lines += ["### By phase: simulated time (s) and peak tool force (N)", ""]
        from eval.stats import phase_time_stats  # here: eval.stats imports eval.output, which imports this

        times = phase_time_stats(results.get("records") or [])
        rows = []
        for phase, s in by_phase.items():
            t = times.get(phase) or {}
            row = [phase, fmt(t.get("median")), fmt(t.get("max")), fmt(s.get("median")), fmt(s.get("max"))]
            rows.append([*row, s.get("n", 0)])
        lines += _table(["phase", "time median", "time max", "peak median", "peak max", "episodes"], rows)
    return lines


_EPISODE_COLUMNS = [
    "seed",
    "outcome",
    "correct",
    "final phase",
    "stop reason",
    "yaw (deg)",
    "handle side",
    "yaw err (deg)",
    "handle err (mm)",
    "peak F (N)",
    "sim (s)",
    "wall (s)",
    "steps",
]


def _episode_row(r: Mapping[str, Any]) -> list[Any]:
    sc = r.get("scenario") or {}
    return [
        r.get("seed"),
        r.get("outcome"),
        fmt(r.get("correct_outcome")),
        r.get("final_phase") or "-",
        r.get("stop_reason") or "-",
        fmt(sc.get("door_yaw_deg"), 1),
        sc.get("handle_side", "-"),
        fmt(r.get("door_yaw_error_deg")),
        fmt(r.get("handle_error_mm"), 1),
        fmt(r.get("peak_tool_force_n"), 1),
        fmt(r.get("sim_time_s"), 1),
        fmt(r.get("wall_time_s"), 1),
        r.get("steps", "-"),
    ]


def _episodes_section(records: list[Mapping[str, Any]]) -> list[str]:
    """The first ``MAX_EPISODE_ROWS`` episodes as a table, and the crashes' last error lines."""
    lines = ["## Episodes", ""]
    lines += _table(_EPISODE_COLUMNS, [_episode_row(r) for r in records[:MAX_EPISODE_ROWS]])
    if len(records) > MAX_EPISODE_ROWS:
        lines += [f"({len(records) - MAX_EPISODE_ROWS} more episodes in results.json)", ""]
    crashed = [r for r in records if r.get("error")]
    if crashed:
        lines += ["## Crashes", ""]
        for r in crashed[:5]:
            last = str(r["error"]).strip().splitlines()[-1]
            lines.append(f"- seed {r.get('seed')}: `{last}`")
        lines.append("")
    return lines
