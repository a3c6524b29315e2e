"""Statistics of an evaluation: Wilson intervals, summaries of episode records, estimation errors."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from eval.records import CRASH

#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (default 95 %); ``(0, 1)`` when ``n == 0``."""
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes ({successes}) <= n ({n})")
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


def _stats(values: Sequence[float | None], keys: Sequence[str]) -> dict[str, float | int | None]:
    xs = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    funcs: dict[str, Callable[[NDArray[np.float64]], float]] = {
        "mean": lambda a: float(np.mean(a)),
        "median": lambda a: float(np.median(a)),
        "max": lambda a: float(np.max(a)),
        "min": lambda a: float(np.min(a)),
        "total": lambda a: float(np.sum(a)),
    }
    out: dict[str, float | int | None] = {k: (funcs[k](xs) if xs.size else None) for k in keys}
    out["n"] = int(xs.size)
    return out


def handle_lateral_offset(scenario: Mapping[str, Any]) -> float:
    """|handle - robot| along the door plane at the start (m), from a scenario dict.

    The handle axis is ``door_width / 2 - handle_backset`` from the door centre (a record from
    before ``handle_backset`` existed: the scene's ``HANDLE_BACKSET``), on the
    scenario's ``handle_side`` as the robot facing the door sees it (right = world ``-y``);
    the robot centre is at world ``y = lateral_offset``.
    """
    from hexdoor_env.scene import HANDLE_BACKSET

    sign = -1.0 if scenario["handle_side"] == "right" else 1.0
    backset = float(scenario.get("handle_backset", HANDLE_BACKSET))
    handle_y = sign * (float(scenario["door_width"]) / 2.0 - backset)
    return abs(handle_y - float(scenario["lateral_offset"]))


def _wrap_deg(angle: float) -> float:
    return (angle + 180.0) % 360.0 - 180.0


def estimation_errors(estimates: Mapping[str, Any], truth: Mapping[str, Any]) -> dict[str, float | None]:
    """Errors of a policy's estimates against ``env.unwrapped.ground_truth()`` (same start frame).

    ``door_yaw_error_deg = |est yaw - true yaw|`` (wrapped to 180 deg),
    ``door_normal_error_deg`` the angle between the normals, ``handle_error_mm =
    1000 |est handle_origin - true handle_origin_start|``; ``None`` where the estimate is missing.
    """
    out: dict[str, float | None] = {
        "door_yaw_error_deg": None,
        "door_normal_error_deg": None,
        "handle_error_mm": None,
    }

    def vec(key: str) -> NDArray[np.float64] | None:
        value = estimates.get(key)
        if value is None:
            return None
        arr = np.asarray(value, dtype=np.float64).ravel()
        return arr if arr.shape == (3,) and np.all(np.isfinite(arr)) else None

    yaw = estimates.get("door_yaw_deg")
    if yaw is not None and math.isfinite(float(yaw)):
        out["door_yaw_error_deg"] = abs(_wrap_deg(float(yaw) - float(truth["door_yaw_deg"])))
    normal = vec("door_normal")
    if normal is not None and np.linalg.norm(normal) > 0:
        true_n = np.asarray(truth["door_normal_start"], dtype=np.float64)
        cos = float(np.dot(normal, true_n) / (np.linalg.norm(normal) * np.linalg.norm(true_n)))
        out["door_normal_error_deg"] = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
    handle = vec("handle_origin")
    if handle is not None:
        true_h = np.asarray(truth["handle_origin_start"], dtype=np.float64)
        out["handle_error_mm"] = 1000.0 * float(np.linalg.norm(handle - true_h))
    return out


def summarise(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The summary statistics of a list of episode records (see :func:`eval.harness.evaluate`)."""
    failed = [r for r in records if not r.get("correct_outcome")]
    by_side = _success_times_by_side(records)
    sim = [float(r.get("sim_time_s") or 0.0) for r in records]
    wall = [float(r.get("wall_time_s") or 0.0) for r in records]
    return {
        **_outcome_rates(records),
        "outcomes": dict(Counter(str(r.get("outcome")) for r in records).most_common()),
        "failures": len(failed),
        "failures_by_phase": dict(Counter(str(r.get("final_phase")) for r in failed).most_common()),
        "failures_by_termination": dict(Counter(str(r.get("outcome")) for r in failed).most_common()),
        # Which limit ended the force_limit episodes: the tool's ("tool") or a pull leaf's ("leaf").
        "force_limits_by": dict(Counter(filter(None, map(_force_limit_by, records))).most_common()),
        "crashes": sum(r.get("outcome") == CRASH for r in records),
        "door_yaw_error_deg": _stats(
            [r.get("door_yaw_error_deg") for r in records], ("mean", "median", "max")
        ),
        "door_normal_error_deg": _stats(
            [r.get("door_normal_error_deg") for r in records], ("mean", "median", "max")
        ),
        "handle_error_mm": _stats([r.get("handle_error_mm") for r in records], ("mean", "median", "max")),
        "peak_tool_force_n": _stats([r.get("peak_tool_force_n") for r in records], ("median", "max")),
        "peak_tool_force_by_phase_n": _phase_peak_stats(records),
        "sim_time_by_phase_s": phase_time_stats(records),
        "sim_time_s": _stats(sim, ("median", "mean", "total")),
        # Simulated time of the successful episodes: the time to locate on the phase envs.
        "success_sim_time_s": _stats(
            [float(r.get("sim_time_s") or 0.0) for r in records if r.get("is_success")],
            ("median", "mean", "max"),
        ),
        # The same per handle side, and their median with each side weighing one half, as the
        # suites draw the sides: the times are bimodal (the side searched first is found in a
        # fraction of the time of the other), so the plain median of a set follows its mix of
        # sides as much as the policy.
        "success_sim_time_by_side_s": {
            side: _stats(times, ("median", "mean", "max")) for side, times in sorted(by_side.items())
        },
        "success_sim_time_side_balanced_median_s": _side_balanced_median(by_side),
        "wall_time_s": _stats(wall, ("median", "mean", "total")),
        "steps": _stats([float(r.get("steps") or 0) for r in records], ("median", "total")),
        "realtime_factor": (sum(sim) / sum(wall)) if sum(wall) > 0 else None,
        "by_opening": _by_opening(records),
    }


def _by_opening(records: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Episodes, successes and correct outcomes per opening direction, with Wilson intervals.

    The direction is the scenario's ``opening``: ``"push"`` in records older than pull doors.
    """
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in records:
        groups.setdefault(str((r.get("scenario") or {}).get("opening", "push")), []).append(r)
    out: dict[str, dict[str, Any]] = {}
    for opening in sorted(groups):
        group = groups[opening]
        out[opening] = {"episodes": len(group), **_outcome_rates(group)}
    return out


def _handle_side(record: Mapping[str, Any]) -> str | None:
    side = (record.get("scenario") or {}).get("handle_side")
    return str(side) if side is not None else None


def _success_times_by_side(records: Sequence[Mapping[str, Any]]) -> dict[str, list[float]]:
    """The simulated times of the successful episodes, per handle side."""
    out: dict[str, list[float]] = {}
    for r in records:
        side = _handle_side(r)
        if side is not None and r.get("is_success"):
            out.setdefault(side, []).append(float(r.get("sim_time_s") or 0.0))
    return out


def _side_balanced_median(by_side: Mapping[str, Sequence[float]]) -> float | None:
    """Median of the successful episodes' times ``by_side`` with each handle side weighing the same.

    Every episode weighs ``1 / (sides x its side's successes)``; the median is where the
    cumulative weight of the sorted times reaches one half (the mean of the two times around it
    where it reaches one half exactly, so that equal weights give :func:`numpy.median`).  None
    unless both sides have a success.
    """
    if len(by_side) < 2:
        return None
    pairs = sorted((t, 1.0 / (len(by_side) * len(ts))) for ts in by_side.values() for t in ts)
    cumulative = 0.0
    for i, (t, w) in enumerate(pairs):
        cumulative += w
        if math.isclose(cumulative, 0.5, rel_tol=0.0, abs_tol=1e-12) and i + 1 < len(pairs):
            return 0.5 * (t + pairs[i + 1][0])
        if cumulative > 0.5:
            return t
    return pairs[-1][0]


def _force_limit_by(record: Mapping[str, Any]) -> str | None:
    """The limit that ended a ``force_limit`` episode (``"tool"`` in records older than the field)."""
    if record.get("termination") != "force_limit":
        return None
    return str(record.get("force_limit_by") or "tool")


def _outcome_rates(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Successes and correct outcomes of ``records``: counts, rates (0.0 of none) and Wilson intervals."""
    n = len(records)
    successes = sum(bool(r.get("is_success")) for r in records)
    correct = sum(bool(r.get("correct_outcome")) for r in records)
    return {
        "success_rate": successes / n if n else 0.0,
        "successes": successes,
        "success_ci95": list(wilson_interval(successes, n)),
        "correct_outcome_rate": correct / n if n else 0.0,
        "correct_outcomes": correct,
        "correct_outcome_ci95": list(wilson_interval(correct, n)),
    }


def phase_time_stats(records: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float | int | None]]:
    """Per phase, over the episodes that entered it: median, mean and max of its simulated seconds.

    A phase lasts from its entry in ``phase_timeline`` to the next entry, or to the episode's end;
    the end states (``done``, ``stopped``) are not phases.
    """
    by_phase: dict[str, list[float]] = {}
    for r in records:
        timeline = [(float(t), str(phase)) for t, phase in (r.get("phase_timeline") or [])]
        if not timeline:
            continue
        end = float(r.get("sim_time_s") or 0.0)
        for (t, phase), (t_next, _) in zip(timeline, [*timeline[1:], (end, "")], strict=True):
            if phase not in ("done", "stopped"):
                by_phase.setdefault(phase, []).append(max(0.0, t_next - t))
    return {phase: _stats(times, ("median", "mean", "max")) for phase, times in by_phase.items()}


def _phase_peak_stats(records: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float | int | None]]:
    """Per phase, over the episodes that reached it: median and max of the phase's peak tool force."""
    by_phase: dict[str, list[float]] = {}
    for r in records:
        for phase, peak in (r.get("peak_tool_force_by_phase_n") or {}).items():
            by_phase.setdefault(str(phase), []).append(float(peak))
    return {phase: _stats(peaks, ("median", "max")) for phase, peaks in by_phase.items()}
