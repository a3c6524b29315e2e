"""Figures of a sweep (:mod:`eval.sweep`): success maps and success-vs-field curves with Wilson bands.

* ``success_map_<a>__<b>.png``: for each pair of grid fields, the success rate over their values
  pooled over every other field, each square labelled successes/episodes;
* ``success_vs_<field>.png``: for each grid field of two or more values, the pooled success rate
  over it with its Wilson 95 % band (numeric fields on a numeric axis, others by name).
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import matplotlib

matplotlib.use("Agg")  # headless; no pyplot state

import numpy as np
from matplotlib.figure import Figure

from eval.figures import _save
from eval.stats import wilson_interval


class _Axis(Protocol):
    @property
    def field(self) -> str: ...

    @property
    def values(self) -> tuple[Any, ...]: ...


def _pooled(rows: Sequence[Mapping[str, Any]], fixed: Mapping[str, Any]) -> tuple[int, int]:
    """Successes and episodes over the cells whose fields take the ``fixed`` values."""
    chosen = [r for r in rows if all(r[k] == v for k, v in fixed.items())]
    return sum(int(r["successes"]) for r in chosen), sum(int(r["episodes"]) for r in chosen)


def _label(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def success_map(out: Path, a: _Axis, b: _Axis, rows: Sequence[Mapping[str, Any]]) -> str:
    """Write the success map of grid fields ``a`` (columns) and ``b`` (rows); return its file name."""
    rate = np.full((len(b.values), len(a.values)), np.nan)
    fig = Figure(figsize=(1.2 + 0.75 * len(a.values), 1.2 + 0.6 * len(b.values)), layout="constrained")
    ax = fig.add_subplot()
    for (i, vb), (j, va) in itertools.product(enumerate(b.values), enumerate(a.values)):
        k, n = _pooled(rows, {a.field: va, b.field: vb})
        if n:
            rate[i, j] = k / n
        ax.text(j, i, f"{k}/{n}", ha="center", va="center", fontsize=8)
    image = ax.imshow(rate, cmap="RdYlGn", vmin=0.0, vmax=1.0, origin="lower", aspect="auto")
    ax.set_xticks(range(len(a.values)), [_label(v) for v in a.values])
    ax.set_yticks(range(len(b.values)), [_label(v) for v in b.values])
    ax.set_xlabel(a.field)
    ax.set_ylabel(b.field)
    ax.set_title("success rate (successes/episodes)")
    fig.colorbar(image, ax=ax, label="success rate")
    name = f"success_map_{a.field}__{b.field}.png"
    _save(fig, out / name)
    return name


def success_curve(out: Path, axis: _Axis, rows: Sequence[Mapping[str, Any]]) -> str:
    """Write the success-vs-field curve of a grid field with its Wilson 95 % band; return its name."""
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in axis.values)
    x = np.asarray(axis.values, dtype=float) if numeric else np.arange(len(axis.values), dtype=float)
    pooled = [_pooled(rows, {axis.field: v}) for v in axis.values]
    rate = np.array([k / n if n else np.nan for k, n in pooled])
    band = np.array([wilson_interval(k, n) for k, n in pooled])
    fig = Figure(figsize=(5.5, 3.6), layout="constrained")
    ax = fig.add_subplot()
    ax.fill_between(x, band[:, 0], band[:, 1], alpha=0.25, label="Wilson 95 %")
    ax.plot(x, rate, "o-", label="success rate")
    for xi, (k, n) in zip(x, pooled, strict=True):
        ax.annotate(f"{k}/{n}", (xi, 0.02), ha="center", fontsize=7)
    if not numeric:
        ax.set_xticks(x, [_label(v) for v in axis.values])
    ax.set_ylim(0.0, 1.05)
    ax.set_xlabel(axis.field)
    ax.set_ylabel("success rate")
    ax.legend(loc="lower left", fontsize=8)
    name = f"success_vs_{axis.field}.png"
    _save(fig, out / name)
    return name


def write_sweep_figures(out: Path, grid: Sequence[_Axis], rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Every success map and success curve of a sweep's grid fields; the files' names."""
    names = [success_curve(out, axis, rows) for axis in grid if len(axis.values) >= 2]
    wide = [axis for axis in grid if len(axis.values) >= 2]
    names += [success_map(out, a, b, rows) for a, b in itertools.combinations(wide, 2)]
    return names
