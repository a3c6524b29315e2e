"""Success over a grid of scenarios: ``hexdoor sweep``.

A sweep fixes some :class:`~hexdoor_env.scenario.Scenario` fields cell by cell and draws the
rest from a suite, as ``hexdoor eval`` does::

    hexdoor sweep --policy expert --grid "door_yaw_deg=-45:45:15" --grid "ft_noise_std=0,0.5,1,2"
        --episodes-per-cell 10 --seed 0 --out out/sweep [--backend ray]

(one command line).

Each ``--grid FIELD=SPEC`` is ``LOW:HIGH:STEP`` (both ends included), ``V1,V2,...`` or one
value; ``--random FIELD=LOW:HIGH`` with ``--random-cells N`` adds N points drawn uniformly
(seeded by ``--seed``), each combined with every grid cell.  A cell is one combination; its
``--episodes-per-cell`` episodes use seeds ``seed, seed + 1, ...``, the same in every cell, so
two cells differ only in their fixed fields (the unfixed fields are the same draws: see
:meth:`ScenarioDistribution.sample`).  Every value is checked against the scenario's ranges
before any episode runs.

It writes into ``--out``:

* ``sweep.csv``: one row per cell (the fixed fields, episodes, successes, success rate and its
  Wilson 95 % interval, correct outcomes, the median simulated time of the successes, the peak
  tool force, the outcomes);
* ``sweep.json``: the settings, the cells, and one record per episode (with its ``cell``);
* ``sweep.md``: the cells as a Markdown table;
* ``results.html``: one self-contained page of the pooled success, the figures and every episode;
* ``success_map_<a>__<b>.png``: for each pair of grid fields, the success rate over their
  values (pooled over the other fields), each square labelled successes/episodes;
* ``success_vs_<field>.png``: for each grid field of two or more values, the success rate over
  it with its Wilson 95 % band;
* ``sweep_episodes.jsonl`` and ``sweep_settings.json``: the records as they arrive and the
  settings, which ``--resume`` continues from (finished episodes, and so finished cells, are
  not run again).
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import statistics
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from eval.harness import _check_backend, run_jobs, start_or_check_settings
from eval.loading import resolve_env, resolve_policy
from eval.output import atomic_path, atomic_write_json, atomic_write_text, to_jsonable
from eval.records import without_trace
from eval.report import fmt_short
from eval.stats import wilson_interval
from hexdoor_env.scenario import SUITES, Scenario

SWEEP_SETTINGS_JSON = "sweep_settings.json"
SWEEP_EPISODES_JSONL = "sweep_episodes.jsonl"
#: The most cells one sweep may have (a typo in a step should not start a million episodes).
MAX_CELLS = 10_000


@dataclass(frozen=True)
class SweepAxis:
    """One swept field: its name and its values (grid) or its range (random)."""

    field: str
    values: tuple[Any, ...] = ()
    low: float | None = None
    high: float | None = None

    @property
    def random(self) -> bool:
        """Whether the field is drawn per random cell (else it takes each of its values)."""
        return self.low is not None


def _field_name(spec: str, option: str) -> tuple[str, str]:
    name, sep, value = spec.partition("=")
    name = name.strip()
    if not sep or not name or not value.strip():
        raise ValueError(f"{option} {spec!r} must be FIELD=VALUES")
    fields = Scenario.__dataclass_fields__
    if name not in fields:
        raise ValueError(f"{option} {spec!r}: unknown scenario field {name!r}; known: {sorted(fields)}")
    return name, value.strip()


def _number(text: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError as exc:
        raise ValueError(f"{spec!r}: {text!r} is not a number") from exc
    if not math.isfinite(value):
        raise ValueError(f"{spec!r}: {text!r} is not finite")
    return value


def parse_grid(spec: str) -> SweepAxis:
    """A ``--grid FIELD=LOW:HIGH:STEP | V1,V2,... | V`` axis (values read as YAML scalars).

    Raises:
        ValueError: an unknown field, a malformed range (``STEP <= 0``, ``LOW > HIGH``), a
            repeated value, or a value outside the field's range (the message names the range).
    """
    name, text = _field_name(spec, "--grid")
    if text.count(":") == 2:
        low, high, step = (_number(part, spec) for part in text.split(":"))
        if step <= 0 or low > high:
            raise ValueError(f"--grid {spec!r}: need LOW <= HIGH and STEP > 0")
        count = math.floor((high - low) / step + 1e-9) + 1
        if count > MAX_CELLS:
            raise ValueError(f"--grid {spec!r} has {count} values (at most {MAX_CELLS})")
        values: tuple[Any, ...] = tuple(round(low + k * step, 10) for k in range(count))
    else:
        values = tuple(yaml.safe_load(part.strip()) for part in text.split(","))
    if len(set(map(repr, values))) != len(values):
        raise ValueError(f"--grid {spec!r} repeats a value")
    for value in values:
        _check(name, value, f"--grid {spec!r}")
    return SweepAxis(name, values=values)


def parse_random(spec: str) -> SweepAxis:
    """A ``--random FIELD=LOW:HIGH`` axis of a numeric field.

    Raises:
        ValueError: an unknown or non-numeric field, ``LOW > HIGH``, or ends outside its range.
    """
    name, text = _field_name(spec, "--random")
    if name not in Scenario.ranges():
        raise ValueError(f"--random {spec!r}: {name!r} is not a numeric field; use --grid for its values")
    parts = text.split(":")
    if len(parts) != 2:
        raise ValueError(f"--random {spec!r} must be FIELD=LOW:HIGH")
    low, high = (_number(part, spec) for part in parts)
    if low > high:
        raise ValueError(f"--random {spec!r}: LOW > HIGH")
    _check(name, low, f"--random {spec!r}")
    _check(name, high, f"--random {spec!r}")
    return SweepAxis(name, low=low, high=high)


def _check(name: str, value: Any, where: str) -> None:
    try:
        Scenario().replace(**{name: value})
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{where}: {exc}") from exc


def sweep_cells(
    axes: Sequence[SweepAxis], random_cells: int, seed: int, suite: str = "paper"
) -> list[dict[str, Any]]:
    """The cells: every combination of the grid values, times ``random_cells`` random points.

    Raises:
        ValueError: no axis, a field swept twice, random axes without ``random_cells >= 1`` (or
            the reverse), too many cells, or a cell the suite's rules reject.
    """
    if not axes:
        raise ValueError("a sweep needs at least one --grid or --random field")
    names = [axis.field for axis in axes]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"fields swept more than once: {twice}")
    grid = [axis for axis in axes if not axis.random]
    randoms = [axis for axis in axes if axis.random]
    if bool(randoms) != (random_cells > 0):
        raise ValueError(
            f"--random-cells={random_cells}: it must be >= 1 with --random fields and 0 without them"
        )
    rng = np.random.default_rng(seed)
    points = [
        {
            axis.field: round(float(rng.uniform(float(axis.low or 0.0), float(axis.high or 0.0))), 10)
            for axis in randoms
        }
        for _ in range(max(random_cells, 1))
    ]
    combos = list(itertools.product(*(axis.values for axis in grid)))
    if len(combos) * len(points) > MAX_CELLS:
        raise ValueError(f"{len(combos) * len(points)} cells (at most {MAX_CELLS})")
    cells = [
        dict(zip([a.field for a in grid], combo, strict=True)) | point for combo in combos for point in points
    ]
    for cell in cells:
        SUITES[suite].with_rules(fixed=cell)  # the suite's rules and the cell's together
    return cells


def _cell_key(cell: Mapping[str, Any]) -> str:
    return json.dumps(to_jsonable(dict(cell)), sort_keys=True)


def _job_key(item: Mapping[str, Any]) -> tuple[str, int]:
    """A job's or a record's identity: its cell and its seed."""
    tag = item["tag"]
    return (_cell_key(tag["fixed"]), int(item["seed"]))


def run_sweep(
    policy_spec: str,
    axes: Sequence[SweepAxis],
    episodes_per_cell: int,
    seed: int,
    out_dir: str | os.PathLike[str],
    *,
    suite: str = "paper",
    random_cells: int = 0,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    resume: bool = False,
    progress: bool = True,
    env_id: str | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    policy_kwargs: Mapping[str, Any] | None = None,
    max_steps: int | None = None,
    figures: bool = True,
) -> dict[str, Any]:
    """Run a sweep and write its table, maps and curves into ``out_dir`` (see the module docstring).

    Returns:
        The content of ``sweep.json``.

    Raises:
        ValueError: bad axes or counts, an unknown suite, policy or env, an unreachable Ray
            address, or a ``resume`` into a folder of other settings: before any episode runs.
    """
    if episodes_per_cell < 1 or workers < 1:
        raise ValueError(f"episodes_per_cell={episodes_per_cell} and workers={workers} must be >= 1")
    if suite not in SUITES:
        raise ValueError(f"unknown suite {suite!r}; known: {sorted(SUITES)}")
    cells = sweep_cells(axes, random_cells, seed, suite)
    resolve_policy(policy_spec, policy_kwargs)
    env_id, kwargs = resolve_env(policy_spec, env_id, env_kwargs)
    _check_backend(backend, address)
    settings = to_jsonable(
        {
            "policy": policy_spec,
            "suite": suite,
            "env_id": env_id,
            "env_kwargs": kwargs,
            "policy_kwargs": dict(policy_kwargs or {}),
            "max_steps": max_steps,
            "seed": seed,
            "episodes_per_cell": episodes_per_cell,
            "axes": [axis.__dict__ for axis in axes],
            "random_cells": random_cells,
        }
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    finished = _start_or_resume(out, settings, resume)
    jobs = [
        {
            "policy_spec": policy_spec,
            "suite": suite,
            "seed": seed + i,
            "max_steps": max_steps,
            "env_kwargs": dict(kwargs),
            "env_id": env_id,
            "policy_kwargs": dict(policy_kwargs or {}),
            "fixed": cell,
            "tag": {"cell": index, "fixed": cell},
        }
        for index, cell in enumerate(cells)
        for i in range(episodes_per_cell)
    ]
    records = run_jobs(
        jobs,
        out,
        f"sweep of {policy_spec} ({len(cells)} cells)",
        progress=progress,
        workers=min(workers, len(jobs)),
        backend=backend,
        address=address,
        finished=finished,
        stream_name=SWEEP_EPISODES_JSONL,
        key=_job_key,
    )
    records = sorted((without_trace(r) for r in records), key=lambda r: (r["tag"]["cell"], r["seed"]))
    rows = [
        cell_summary(index, cell, [r for r in records if r["tag"]["cell"] == index])
        for index, cell in enumerate(cells)
    ]
    document = {"settings": settings, "cells": rows, "records": records, "files": {}}
    document["files"] = _write_sweep_files(out, axes, rows, figures)
    document["files"]["html"] = _write_sweep_page(out, settings, records, document["files"])
    atomic_write_json(out / "sweep.json", document)
    return to_jsonable(document)


def _start_or_resume(out: Path, settings: Mapping[str, Any], resume: bool) -> dict[tuple[str, int], Any]:
    start_or_check_settings(out / SWEEP_SETTINGS_JSON, settings, resume)
    stream = out / SWEEP_EPISODES_JSONL
    lines = stream.read_text(encoding="utf-8").splitlines() if resume and stream.is_file() else []
    finished: dict[tuple[str, int], Any] = {}
    for line in lines:
        try:
            rec = json.loads(line)
            finished[_job_key(rec)] = rec
        except (json.JSONDecodeError, KeyError, TypeError):
            continue  # a line torn by the interrupt
    return finished


def cell_summary(index: int, cell: Mapping[str, Any], records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One row of ``sweep.csv``: the cell's fields and its episodes' success and cost."""
    n = len(records)
    successes = sum(bool(r.get("is_success")) for r in records)
    correct = sum(bool(r.get("correct_outcome")) for r in records)
    lo, hi = wilson_interval(successes, n)
    times = [
        float(r["sim_time_s"]) for r in records if r.get("is_success") and r.get("sim_time_s") is not None
    ]
    forces = [float(r["peak_tool_force_n"]) for r in records if r.get("peak_tool_force_n") is not None]
    return {
        "cell": index,
        **dict(cell),
        "episodes": n,
        "successes": successes,
        "success_rate": successes / n if n else None,
        "success_ci95_low": lo,
        "success_ci95_high": hi,
        "correct_outcomes": correct,
        "success_sim_time_median_s": statistics.median(times) if times else None,
        "peak_tool_force_max_n": max(forces) if forces else None,
        "outcomes": dict(Counter(str(r.get("outcome")) for r in records)),
    }


def _write_sweep_files(
    out: Path, axes: Sequence[SweepAxis], rows: Sequence[Mapping[str, Any]], figures: bool
) -> dict[str, Any]:
    files: dict[str, Any] = {"csv": "sweep.csv", "markdown": "sweep.md", "json": "sweep.json"}
    columns = list(rows[0]) if rows else []
    with atomic_path(out / "sweep.csv") as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: json.dumps(v) if isinstance(v, dict) else v for k, v in row.items()})
    atomic_write_text(out / "sweep.md", sweep_markdown(axes, rows))
    if figures:
        from eval.sweep_figures import write_sweep_figures

        grid = [axis for axis in axes if not axis.random]
        files["figures"] = write_sweep_figures(out, grid, rows)
    return files


def _write_sweep_page(
    out: Path, settings: Mapping[str, Any], records: Sequence[Mapping[str, Any]], files: Mapping[str, Any]
) -> str:
    """``results.html`` of the sweep: its pooled success, the maps and curves, every episode."""
    from eval.html_report import write_results_html

    n = len(records)
    successes = sum(bool(r.get("is_success")) for r in records)
    correct = sum(bool(r.get("correct_outcome")) for r in records)
    page = {
        "policy": settings["policy"],
        "suite": settings["suite"],
        "env_id": settings["env_id"],
        "episodes": n,
        "success_rate": successes / n if n else None,
        "success_ci95": list(wilson_interval(successes, n)),
        "correct_outcome_rate": correct / n if n else None,
        "correct_outcome_ci95": list(wilson_interval(correct, n)),
        "outcomes": dict(Counter(str(r.get("outcome")) for r in records)),
        "records": list(records),
        "files": {k: v for k, v in files.items() if isinstance(v, str)},
    }
    return write_results_html(out, page)


def sweep_markdown(axes: Sequence[SweepAxis], rows: Sequence[Mapping[str, Any]]) -> str:
    """The cells as a Markdown table."""
    names = [axis.field for axis in axes]
    head = [
        *names,
        "episodes",
        "success (Wilson 95 %)",
        "median time of successes",
        "peak force max",
        "outcomes",
    ]
    lines = ["# Sweep", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        rate = row["success_rate"]
        success = (
            "-"
            if rate is None
            else (
                f"{row['successes']}/{row['episodes']} ({100 * row['success_ci95_low']:.0f}-"
                f"{100 * row['success_ci95_high']:.0f} %)"
            )
        )
        outcomes = ", ".join(f"{k} {v}" for k, v in sorted(row["outcomes"].items()))
        cells = [fmt_short(row[n]) for n in names]
        t, f = row["success_sim_time_median_s"], row["peak_tool_force_max_n"]
        lines.append(
            "| "
            + " | ".join(
                [
                    *cells,
                    str(row["episodes"]),
                    success,
                    "-" if t is None else f"{t:.1f} s",
                    "-" if f is None else f"{f:.0f} N",
                    outcomes,
                ]
            )
            + " |"
        )
    return "\n".join(lines) + "\n"
