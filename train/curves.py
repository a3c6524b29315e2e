"""Learning curves of training runs: success rate and return against env steps and wall time.

Reads what :mod:`train.trainer` writes into a run folder (``logs/<algo>/<env>_<n>/``):

* ``monitor/train_*.monitor.csv``: every training episode of every worker (return ``r``,
  length ``l``, wall time ``t`` since the worker started, ``is_success``).  The episodes of
  all workers are merged in the order they ended, and the env steps at each episode's end
  are the running sum of the lengths (all workers together, as SB3 counts ``num_timesteps``);
* ``eval/evaluations.npz``: ``EvalCallback``'s periodic evaluations (deterministic policy),
  drawn as points.

:func:`plot_seed_curves` draws the runs of one configuration under several seeds as their mean
and min-max band (``hexdoor train --seeds``, train/seeds.py).

Run ``python -m train.curves --out FIG.png RUN_DIR[=LABEL] ...`` for one figure with a
curve per run; it also prints a short table (episodes, steps, last-window success and
return) for the note.
"""

from __future__ import annotations

import argparse
import csv
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless; no pyplot state

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Episodes in the rolling window of the training curves.
WINDOW = 20


@dataclass(frozen=True)
class Curve:
    """One run's training episodes, in the order they ended (all workers merged)."""

    label: str
    steps: FloatArray  # env steps (all workers) at the end of each episode
    wall: FloatArray  # s of wall time since its worker started, at the end of each episode
    returns: FloatArray
    successes: FloatArray  # 0/1
    eval_steps: FloatArray  # EvalCallback evaluations (may be empty)
    eval_success: FloatArray
    eval_return: FloatArray


def _read_monitor(path: Path) -> list[tuple[float, float, float, float]]:
    """``(t, r, l, is_success)`` rows of one ``*.monitor.csv`` (its first line is a JSON header)."""
    with path.open(encoding="utf-8") as f:
        header = f.readline()
        if not header.startswith("#"):
            raise ValueError(f"{path}: not a Stable-Baselines3 monitor file (no '#' header line)")
        rows = []
        for row in csv.DictReader(f):
            success = str(row.get("is_success", "False")).strip().lower() in ("true", "1", "1.0")
            rows.append((float(row["t"]), float(row["r"]), float(row["l"]), 1.0 if success else 0.0))
    return rows


def load_curve(run_dir: str | Path, label: str | None = None) -> Curve:
    """The :class:`Curve` of one run folder.

    Raises:
        FileNotFoundError: the folder has no ``monitor/train_*.monitor.csv``.
    """
    run = Path(run_dir)
    files = sorted((run / "monitor").glob("train_*.monitor.csv"))
    if not files:
        raise FileNotFoundError(f"{run}: no monitor/train_*.monitor.csv (is it a hexdoor train run folder?)")
    rows = sorted(row for path in files for row in _read_monitor(path))
    arr = np.array(rows, dtype=np.float64).reshape(-1, 4)
    eval_steps = eval_success = eval_return = np.zeros(0)
    npz = run / "eval" / "evaluations.npz"
    if npz.is_file():
        with np.load(npz) as data:
            eval_steps = np.asarray(data["timesteps"], dtype=np.float64)
            eval_return = np.asarray(data["results"], dtype=np.float64).mean(axis=1)
            if "successes" in data and len(data["successes"]):
                eval_success = np.asarray(data["successes"], dtype=np.float64).mean(axis=1)
            else:
                eval_success = np.full(len(eval_steps), np.nan)
    return Curve(
        label=label or f"{run.parent.name}/{run.name}",
        steps=np.cumsum(arr[:, 2]),
        wall=arr[:, 0],
        returns=arr[:, 1],
        successes=arr[:, 3],
        eval_steps=eval_steps,
        eval_success=eval_success,
        eval_return=eval_return,
    )


def rolling_mean(values: FloatArray, window: int = WINDOW) -> FloatArray:
    """Mean of the last ``min(window, i + 1)`` values at every index ``i``."""
    if window < 1:
        raise ValueError(f"window={window} must be >= 1")
    csum = np.concatenate([[0.0], np.cumsum(values)])
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(idx - window, 0)
    return (csum[idx] - csum[lo]) / (idx - lo)


def plot_curves(curves: Sequence[Curve], out: str | Path, title: str = "", window: int = WINDOW) -> Path:
    """Success rate and return against env steps, and success rate against wall time; returns the path."""
    fig = Figure(figsize=(14, 4), dpi=110)
    ax_s, ax_r, ax_w = fig.subplots(1, 3)
    for k, curve in enumerate(curves):
        color = f"C{k}"
        if len(curve.steps):
            success = 100 * rolling_mean(curve.successes, window)
            ax_s.plot(curve.steps, success, color=color, label=curve.label)
            ax_r.plot(curve.steps, rolling_mean(curve.returns, window), color=color, label=curve.label)
            ax_w.plot(curve.wall / 60.0, success, color=color, label=curve.label)
        if len(curve.eval_steps):
            ax_s.plot(curve.eval_steps, 100 * curve.eval_success, "o", color=color, ms=4)
            ax_r.plot(curve.eval_steps, curve.eval_return, "o", color=color, ms=4)
    ax_s.set_ylabel(f"training success rate (%, last {window} episodes)")
    ax_s.set_ylim(-3, 103)
    ax_r.set_ylabel(f"training return (mean of last {window} episodes)")
    for ax in (ax_s, ax_r):
        ax.set_xlabel("env steps (all workers)")
    ax_w.set_ylabel(f"training success rate (%, last {window} episodes)")
    ax_w.set_ylim(-3, 103)
    ax_w.set_xlabel("wall time (min)")
    for ax in (ax_s, ax_r, ax_w):
        ax.grid(alpha=0.3)
    ax_s.legend(fontsize=8, loc="best")
    note = "(lines: training episodes; dots: deterministic evaluations)"
    fig.suptitle(f"{title}  {note}" if title else note)
    fig.tight_layout()
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


def plot_seed_curves(
    curves: Sequence[Curve], out: str | Path, title: str = "", window: int = WINDOW, points: int = 200
) -> Path:
    """Runs of one configuration under several seeds: success rate and return against env steps.

    Each run is a thin line (the rolling mean of its last ``window`` training episodes); the thick
    line is their mean and the band their min-max spread, at ``points`` env-step values over the
    range every run covers (from the latest first episode to the earliest last one).  Runs
    without an episode are left out.  Returns the path.
    """
    fig = Figure(figsize=(11, 4), dpi=110)
    ax_s, ax_r = fig.subplots(1, 2)
    drawn = [c for c in curves if len(c.steps)]
    series = [(100 * rolling_mean(c.successes, window), rolling_mean(c.returns, window)) for c in drawn]
    for k, (curve, (success, ret)) in enumerate(zip(drawn, series, strict=True)):
        ax_s.plot(curve.steps, success, color=f"C{k}", lw=0.8, alpha=0.6, label=curve.label)
        ax_r.plot(curve.steps, ret, color=f"C{k}", lw=0.8, alpha=0.6, label=curve.label)
    lo = max((float(c.steps[0]) for c in drawn), default=0.0)
    hi = min((float(c.steps[-1]) for c in drawn), default=-1.0)
    if drawn and hi >= lo:  # the env steps that every run covers
        grid = np.linspace(lo, hi, points)
        for ax, which in ((ax_s, 0), (ax_r, 1)):
            stack = np.array([np.interp(grid, c.steps, s[which]) for c, s in zip(drawn, series, strict=True)])
            ax.fill_between(
                grid, stack.min(axis=0), stack.max(axis=0), color="k", alpha=0.15, lw=0, label="min-max"
            )
            ax.plot(grid, stack.mean(axis=0), color="k", lw=2, label=f"mean of {len(drawn)}")
    ax_s.set_ylabel(f"training success rate (%, last {window} episodes)")
    ax_s.set_ylim(-3, 103)
    ax_r.set_ylabel(f"training return (mean of last {window} episodes)")
    for ax in (ax_s, ax_r):
        ax.set_xlabel("env steps (all workers)")
        ax.grid(alpha=0.3)
    ax_s.legend(fontsize=8, loc="best")
    fig.suptitle(title or f"{len(curves)} seeds")
    fig.tight_layout()
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


def summary_row(curve: Curve, window: int = WINDOW) -> dict[str, float | int | str]:
    """Episodes, steps and the last window's success rate and mean return of one run."""
    last = slice(-window, None)
    return {
        "run": curve.label,
        "episodes": len(curve.steps),
        "steps": int(curve.steps[-1]) if len(curve.steps) else 0,
        "success_last_window": float(curve.successes[last].mean()) if len(curve.steps) else float("nan"),
        "return_last_window": float(curve.returns[last].mean()) if len(curve.steps) else float("nan"),
        "successes_total": int(curve.successes.sum()),
    }


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m train.curves --out FIG.png RUN_DIR[=LABEL] ...``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="run folders, each optionally =LABEL")
    parser.add_argument("--out", required=True, help="PNG to write")
    parser.add_argument("--title", default="", help="figure title")
    parser.add_argument("--window", type=int, default=WINDOW, help=f"rolling window (default {WINDOW})")
    args = parser.parse_args(argv)
    curves = []
    for spec in args.runs:
        path, _, label = spec.partition("=")
        curves.append(load_curve(path, label or None))
    plot_curves(curves, args.out, args.title, args.window)
    for curve in curves:
        print(json.dumps(summary_row(curve, args.window)))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
