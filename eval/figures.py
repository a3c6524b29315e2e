"""Figures of an evaluation (matplotlib, Agg, no pyplot state).

* ``episode_traces.png``: the recorded episode as in the paper's Figs 12-17 -- the tool tip and
  the representative feet 2 and 5 over time (world x, y, z panels) and the measured forces
  Fx, Fy, Fz (obs[0:3], RCS) -- with the policy's phases shaded and labelled;
* ``success_by_yaw.png``: success rate in 15 deg bins of the start yaw, with counts;
* ``success_by_handle_offset.png``: success rate against |handle - robot| along the door at
  the start, in 0.15 m bins, with counts.

When the suite has locked doors the bar charts show the correct-outcome rate (a safe stop is
the right answer there) instead of the success rate.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # headless; the figures below never touch pyplot's global state

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from eval.output import atomic_path
from eval.records import scenario_openable
from eval.stats import handle_lateral_offset, wilson_interval

#: Representative feet of the paper's plots (legs 2 and 5, 1-based).
TRACE_FEET = (2, 5)
#: Yaw and handle-offset bin widths of the summary figures.
YAW_BIN_DEG = 15.0
HANDLE_OFFSET_BIN_M = 0.15

TRACES_PNG = "episode_traces.png"
YAW_PNG = "success_by_yaw.png"
OFFSET_PNG = "success_by_handle_offset.png"
_DPI = 110


def _save(fig: Figure, path: str | os.PathLike[str]) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=_DPI)


def _phase_spans(timeline: Sequence[Sequence[Any]], t_end: float) -> list[tuple[float, float, str]]:
    spans = []
    for i, (t, phase) in enumerate(timeline):
        stop = float(timeline[i + 1][0]) if i + 1 < len(timeline) else t_end
        spans.append((float(t), max(stop, float(t)), str(phase)))
    return spans


def _shade_phases(
    axes: Sequence[Axes], spans: Sequence[tuple[float, float, str]], colours: Mapping[str, Any]
) -> None:
    for ax in axes:
        for i, (a, b, phase) in enumerate(spans):
            ax.axvspan(a, b, color=colours[phase], alpha=0.18, lw=0)
            if i:
                ax.axvline(a, color="0.35", lw=0.7, ls="--")
    top = axes[0]
    t_total = max((b for _, b, _ in spans), default=1.0) or 1.0
    for a, b, phase in spans:
        narrow = (b - a) / t_total < 0.08
        top.text(
            (a + b) / 2,
            1.02,
            phase,
            transform=top.get_xaxis_transform(),
            ha="center",
            va="bottom",
            fontsize=7,
            rotation=60 if narrow else 0,
            clip_on=False,
        )


def plot_episode_traces(record: Mapping[str, Any] | None, path: str | os.PathLike[str]) -> None:
    """Positions and forces of the recorded episode over time, phases marked (Figs 12-17 style)."""
    fig = Figure(figsize=(10, 10), layout="constrained")
    trace = list((record or {}).get("trace") or [])
    if not trace:
        ax = fig.add_subplot()
        reason = "no trace recorded" if record is None else f"episode {record.get('seed')}: no trace"
        ax.text(0.5, 0.5, reason, ha="center", va="center")
        ax.set_axis_off()
        _save(fig, path)
        return
    assert record is not None
    t = np.array([row["sim_time"] for row in trace])
    tip = np.array([row["tool_tip"] for row in trace])
    feet = np.array([row["feet"] for row in trace])
    wrench = np.array([row["wrench"] for row in trace])
    axes = fig.subplots(4, 1, sharex=True)
    for k, (ax, name) in enumerate(zip(axes[:3], "xyz", strict=True)):
        ax.plot(t, tip[:, k], color="tab:red", lw=1.4, label="tool tip")
        for leg, colour in zip(TRACE_FEET, ("tab:blue", "tab:green"), strict=True):
            ax.plot(t, feet[:, leg - 1, k], color=colour, lw=1.0, label=f"foot {leg}")
        ax.set_ylabel(f"world {name} (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper left", fontsize=8, ncols=3)
    for k, (name, colour) in enumerate(
        zip(("Fx", "Fy", "Fz"), ("tab:purple", "tab:orange", "tab:brown"), strict=True)
    ):
        axes[3].plot(t, wrench[:, k], color=colour, lw=0.9, label=name)
    axes[3].set_ylabel("measured force (N, RCS)")
    axes[3].set_xlabel("simulated time (s)")
    axes[3].legend(loc="upper left", fontsize=8, ncols=3)
    axes[3].grid(alpha=0.3)
    timeline = record.get("phase_timeline") or []
    spans = _phase_spans(timeline, float(t[-1]))
    names = list(dict.fromkeys(p for _, _, p in spans))
    cmap = matplotlib.colormaps["tab10"]
    colours = {p: cmap(i % 10) for i, p in enumerate(names)}
    _shade_phases(list(axes), spans, colours)
    if names:
        fig.legend(
            handles=[Patch(color=colours[p], alpha=0.35, label=p) for p in names],
            loc="outside lower center",
            ncols=min(len(names), 6),
            fontsize=8,
            title="phase",
        )
    sc = record.get("scenario") or {}
    fig.suptitle(
        f"episode seed {record.get('seed')} ({record.get('policy')}, {record.get('suite')}): "
        f"outcome {record.get('outcome')}, yaw {sc.get('door_yaw_deg', float('nan')):.1f} deg, "
        f"handle {sc.get('handle_side', '?')}",
        fontsize=10,
    )
    _save(fig, path)


def _binned_rates(
    values: Sequence[float], hits: Sequence[bool], edges: Sequence[float]
) -> list[tuple[float, float, int, int]]:
    """Per bin ``(lo, hi, hits, n)``; values on the last edge fall in the last bin."""
    out = []
    for i in range(len(edges) - 1):
        lo, hi = edges[i], edges[i + 1]
        last = i == len(edges) - 2
        inside = [h for v, h in zip(values, hits, strict=True) if lo <= v < hi or (last and v == hi)]
        out.append((lo, hi, sum(inside), len(inside)))
    return out


def _edges(
    values: Sequence[float], width: float, lo: float | None = None, hi: float | None = None
) -> list[float]:
    vmin = min(values) if values else 0.0
    vmax = max(values) if values else width
    start = math.floor(vmin / width) * width if lo is None else min(lo, math.floor(vmin / width) * width)
    stop = math.ceil(vmax / width) * width if hi is None else max(hi, math.ceil(vmax / width) * width)
    n = max(1, round((stop - start) / width))
    return [start + i * width for i in range(n + 1)]


def plot_rate_by_bins(
    values: Sequence[float],
    hits: Sequence[bool],
    edges: Sequence[float],
    path: str | os.PathLike[str],
    *,
    xlabel: str,
    title: str,
    rate_name: str = "success rate",
) -> None:
    """Bar chart of the hit rate per bin, with Wilson 95 % intervals and ``k/n`` counts."""
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.add_subplot()
    bins = _binned_rates(values, hits, edges)
    width = (edges[1] - edges[0]) if len(edges) > 1 else 1.0
    for lo, hi, k, n in bins:
        centre = (lo + hi) / 2
        if n == 0:
            ax.text(centre, 0.02, "n=0", ha="center", va="bottom", fontsize=8, color="0.5")
            continue
        rate = k / n
        ci_lo, ci_hi = wilson_interval(k, n)
        ax.bar(centre, rate, width=0.85 * width, color="tab:blue", alpha=0.75)
        ax.errorbar(
            centre,
            rate,
            yerr=[[max(0.0, rate - ci_lo)], [max(0.0, ci_hi - rate)]],
            color="k",
            capsize=3,
            lw=1,
            marker="o",
            ms=3,
        )
        ax.text(centre, min(ci_hi + 0.02, 1.06), f"{k}/{n}", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(list(edges))
    ax.set_xlim(edges[0], edges[-1])
    ax.set_ylim(0, 1.12)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(f"{rate_name} (95 % Wilson CI)")
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    _save(fig, path)


def write_figures(
    records: Sequence[Mapping[str, Any]],
    recorded: Mapping[str, Any] | None,
    out_dir: str | os.PathLike[str],
) -> dict[str, str]:
    """Write the three figures into ``out_dir``; returns ``{figure key: file name}``."""
    out = Path(out_dir)
    plot_episode_traces(recorded, out / TRACES_PNG)
    with_scenario = [r for r in records if r.get("scenario")]
    shut = any(not scenario_openable(r["scenario"]) for r in with_scenario)
    key, rate_name = ("correct_outcome", "correct-outcome rate") if shut else ("is_success", "success rate")
    hits = [bool(r.get(key)) for r in with_scenario]
    n = len(with_scenario)
    policy = records[0].get("policy") if records else "?"
    suite = records[0].get("suite") if records else "?"
    yaws = [float(r["scenario"]["door_yaw_deg"]) for r in with_scenario]
    plot_rate_by_bins(
        yaws,
        hits,
        _edges(yaws, YAW_BIN_DEG, -45.0, 45.0),
        out / YAW_PNG,
        xlabel="start yaw to the door normal (deg)",
        title=f"{rate_name} by start yaw: {policy} on {suite} ({n} episodes)",
        rate_name=rate_name,
    )
    offsets = [handle_lateral_offset(r["scenario"]) for r in with_scenario]
    plot_rate_by_bins(
        offsets,
        hits,
        _edges(offsets, HANDLE_OFFSET_BIN_M, 0.0, None),
        out / OFFSET_PNG,
        xlabel="|handle - robot centre| along the door at the start (m)",
        title=f"{rate_name} by handle offset: {policy} on {suite} ({n} episodes)",
        rate_name=rate_name,
    )
    return {"episode_traces": TRACES_PNG, "success_by_yaw": YAW_PNG, "success_by_handle_offset": OFFSET_PNG}
