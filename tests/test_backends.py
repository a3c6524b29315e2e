"""The evaluation backends (local processes, Ray tasks), resuming a run, and ``hexdoor sweep``.

Real episodes of the scripted policy, cut at a few hundred 20 ms steps: what is compared is
the records, which are a function of the seed on either backend.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import pytest
import ray

from eval.harness import EVAL_SETTINGS_JSON, evaluate
from eval.output import EPISODES_JSONL
from eval.sweep import SWEEP_EPISODES_JSONL, parse_grid, parse_random, run_sweep, sweep_cells


STEPS = 150
# The Ray runs start worker processes that import everything: integration tests (`make test`).
BACKENDS = ["local", pytest.param("ray", marks=pytest.mark.integration)]


def _strip(record: dict[str, Any]) -> dict[str, Any]:
    """A record less what may differ between backends: wall times, the policy's spec."""
    return {k: v for k, v in record.items() if not k.startswith("wall") and k != "policy"}


@pytest.fixture(scope="module")
def local_ray() -> Any:
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def _ray_if(backend: str, request: pytest.FixtureRequest) -> None:
    """Start the module's local Ray instance for a Ray run only."""
    if backend == "ray":
        request.getfixturevalue("local_ray")


@pytest.fixture(scope="module")
def local_records(tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    out = tmp_path_factory.mktemp("local")
    results = evaluate("scripted", "paper", 4, 0, 2, out, progress=False, figures=False, max_steps=STEPS)
    return list(results["records"])


@pytest.mark.integration
def test_ray_backend_gives_the_local_records(
    local_ray: Any, local_records: list[dict[str, Any]], tmp_path: Path
) -> None:
    results = evaluate(
        "scripted", "paper", 4, 0, 2, tmp_path, progress=False, figures=False, max_steps=STEPS, backend="ray"
    )
    assert [r["seed"] for r in results["records"]] == [0, 1, 2, 3]
    assert [_strip(r) for r in results["records"]] == [_strip(r) for r in local_records]
    assert all(r["outcome"] != "crash" for r in results["records"])
    lines = (tmp_path / EPISODES_JSONL).read_text().splitlines()
    assert sorted(json.loads(line)["seed"] for line in lines) == [0, 1, 2, 3]


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_killed_worker_is_retried_and_no_episode_is_lost(
    backend: str, request: pytest.FixtureRequest, local_records: list[dict[str, Any]], tmp_path: Path
) -> None:
    _ray_if(backend, request)
    marker = tmp_path / "died"
    results = evaluate(
        "tests.dying_policy:DieOncePolicy",
        "paper",
        2,
        0,
        2,
        tmp_path / "run",
        progress=False,
        figures=False,
        max_steps=STEPS,
        backend=backend,
        policy_kwargs={"marker": str(marker)},
    )
    assert marker.is_file()  # a worker did die mid-episode (SIGKILL at step 50)
    assert int(marker.read_text()) > 0
    assert [_strip(r) for r in results["records"]] == [_strip(r) for r in local_records[:2]]


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_episode_whose_worker_dies_on_every_try_is_recorded_as_a_crash(
    backend: str, request: pytest.FixtureRequest, tmp_path: Path
) -> None:
    _ray_if(backend, request)
    results = evaluate(
        "tests.dying_policy:AlwaysDiePolicy",
        "paper",
        2,  # two, so that the local backend runs them in worker processes, not in this one
        5,
        2,
        tmp_path,
        progress=False,
        figures=False,
        max_steps=STEPS,
        backend=backend,
    )
    assert [r["seed"] for r in results["records"]] == [5, 6]
    for record in results["records"]:
        assert record["outcome"] == "crash" and not record["is_success"]
        assert "died" in record["error"]
    assert results["crashes"] == 2


def test_resume_keeps_finished_episodes_and_runs_the_rest(
    local_records: list[dict[str, Any]], tmp_path: Path
) -> None:
    evaluate("scripted", "paper", 2, 0, 1, tmp_path, progress=False, figures=False, max_steps=STEPS)
    stream = tmp_path / EPISODES_JSONL
    lines = stream.read_text().splitlines()
    marked = json.loads(lines[0])
    marked["steps"] = -7  # a value no episode has: it survives only if seed 0 is not run again
    stream.write_text("\n".join([json.dumps(marked), lines[1], '{"seed": 3, "outc']) + "\n")  # a torn line
    results = evaluate(
        "scripted", "paper", 4, 0, 2, tmp_path, progress=False, figures=False, max_steps=STEPS, resume=True
    )
    by_seed = {r["seed"]: r for r in results["records"]}
    assert sorted(by_seed) == [0, 1, 2, 3]
    assert by_seed[0]["steps"] == -7
    assert [_strip(by_seed[s]) for s in (1, 2, 3)] == [_strip(r) for r in local_records[1:]]


def test_resume_refuses_a_folder_of_other_settings(tmp_path: Path) -> None:
    evaluate("scripted", "paper", 1, 0, 1, tmp_path, progress=False, figures=False, max_steps=STEPS)
    with pytest.raises(ValueError, match=r"max_steps: 150 there, 100 now"):
        evaluate(
            "scripted", "paper", 1, 0, 1, tmp_path, progress=False, figures=False, max_steps=100, resume=True
        )
    with pytest.raises(ValueError, match=EVAL_SETTINGS_JSON):
        evaluate("scripted", "paper", 1, 0, 1, tmp_path / "new", progress=False, resume=True)


def test_an_unreachable_ray_address_fails_before_any_episode(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"cannot reach a Ray cluster at 127\.0\.0\.1:1"):
        evaluate("scripted", "paper", 2, 0, 2, tmp_path, progress=False, backend="ray", address="127.0.0.1:1")
    assert not (tmp_path / EPISODES_JSONL).exists()
    with pytest.raises(ValueError, match=r"not a number in 1-65535"):
        evaluate("scripted", "paper", 1, 0, 1, tmp_path, progress=False, backend="ray", address="host:port")
    with pytest.raises(ValueError, match=r"backend='ray'"):
        evaluate("scripted", "paper", 2, 0, 2, tmp_path, progress=False, address="127.0.0.1:6379")
    with pytest.raises(ValueError, match=r"backend='dask' must be one of"):
        evaluate("scripted", "paper", 2, 0, 2, tmp_path, progress=False, backend="dask")


# ----------------------------------------------------------------------------- sweeps
def test_grid_specs_are_parsed_and_checked_against_the_scenario_ranges() -> None:
    assert parse_grid("door_yaw_deg=-45:45:15").values == (-45.0, -30.0, -15.0, 0.0, 15.0, 30.0, 45.0)
    assert parse_grid("ft_noise_std=0,0.5,1,2").values == (0, 0.5, 1, 2)
    assert parse_grid("handle_side=left,right").values == ("left", "right")
    assert parse_grid("latch=false").values == (False,)
    with pytest.raises(ValueError, match=r"unknown scenario field 'door_colour'"):
        parse_grid("door_colour=1,2")
    with pytest.raises(ValueError, match=r"door_yaw_deg"):
        parse_grid("door_yaw_deg=0:120:30")  # beyond the field's range: the message names it
    with pytest.raises(ValueError, match=r"STEP > 0"):
        parse_grid("door_yaw_deg=-10:10:0")
    with pytest.raises(ValueError, match=r"repeats"):
        parse_grid("handle_side=left,left")
    with pytest.raises(ValueError, match=r"not a numeric field"):
        parse_random("handle_side=0:1")
    with pytest.raises(ValueError, match=r"swept more than once"):
        sweep_cells([parse_grid("door_yaw_deg=0,10"), parse_grid("door_yaw_deg=5")], 0, 0)
    with pytest.raises(ValueError, match=r"random-cells"):
        sweep_cells([parse_random("door_yaw_deg=-10:10")], 0, 0)
    cells = sweep_cells([parse_grid("handle_side=left,right"), parse_random("door_yaw_deg=-10:10")], 3, 7)
    assert len(cells) == 6 and all(-10 <= c["door_yaw_deg"] <= 10 for c in cells)
    assert cells == sweep_cells(
        [parse_grid("handle_side=left,right"), parse_random("door_yaw_deg=-10:10")], 3, 7
    )


def test_a_two_by_two_sweep_writes_its_table_and_maps_and_resumes(tmp_path: Path) -> None:
    axes = [parse_grid("door_yaw_deg=-10,10"), parse_grid("handle_side=left,right")]
    kwargs: dict[str, Any] = {"workers": 2, "progress": False, "max_steps": 60}
    doc = run_sweep("scripted", axes, 2, 0, tmp_path, **kwargs)
    rows = list(csv.DictReader((tmp_path / "sweep.csv").open()))
    assert len(rows) == 4 and {(r["door_yaw_deg"], r["handle_side"]) for r in rows} == {
        ("-10", "left"),
        ("-10", "right"),
        ("10", "left"),
        ("10", "right"),
    }
    assert all(int(r["episodes"]) == 2 for r in rows)
    files = doc["files"]["figures"]
    assert set(files) == {
        "success_vs_door_yaw_deg.png",
        "success_vs_handle_side.png",
        "success_map_door_yaw_deg__handle_side.png",
    }
    assert all((tmp_path / f).stat().st_size > 5000 for f in files)
    assert "| door_yaw_deg | handle_side |" in (tmp_path / "sweep.md").read_text()
    page = (tmp_path / "results.html").read_text()
    assert page.count("data:image/png;base64,") == 3 and page.count("<tr data-index=") == 8
    records = doc["records"]
    assert len(records) == 8
    for r in records:  # each episode ran its cell's door ...
        assert r["scenario"]["door_yaw_deg"] == r["tag"]["fixed"]["door_yaw_deg"]
        assert r["scenario"]["handle_side"] == r["tag"]["fixed"]["handle_side"]
    # ... and the fields no cell fixes are the same draws in every cell, seed for seed
    by_seed: dict[int, set[float]] = {}
    for r in records:
        by_seed.setdefault(r["seed"], set()).add(r["scenario"]["handle_height"])
    assert all(len(heights) == 1 for heights in by_seed.values())

    stream = tmp_path / SWEEP_EPISODES_JSONL
    lines = stream.read_text().splitlines()
    marked = json.loads(lines[0])
    marked["steps"] = -7
    stream.write_text("\n".join([json.dumps(marked), *lines[1:]]) + "\n")
    again = run_sweep("scripted", axes, 2, 0, tmp_path, resume=True, **kwargs)
    assert len(again["records"]) == 8
    assert sum(r["steps"] == -7 for r in again["records"]) == 1  # nothing was run again
    with pytest.raises(ValueError, match=r"other settings \(episodes_per_cell: 2 there, 3 now\)"):
        run_sweep("scripted", axes, 3, 0, tmp_path, resume=True, **kwargs)


@pytest.mark.integration
def test_a_sweep_on_ray_gives_the_local_records(local_ray: Any, tmp_path: Path) -> None:
    axes = [parse_grid("door_yaw_deg=-10,10")]
    local = run_sweep(
        "scripted", axes, 1, 0, tmp_path / "a", workers=2, progress=False, max_steps=60, figures=False
    )
    on_ray = run_sweep(
        "scripted",
        axes,
        1,
        0,
        tmp_path / "b",
        workers=2,
        progress=False,
        max_steps=60,
        figures=False,
        backend="ray",
    )
    assert [_strip(r) for r in on_ray["records"]] == [_strip(r) for r in local["records"]]


def test_the_cli_refuses_bad_sweeps_and_addresses_before_any_episode(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from eval.cli import main

    sweep = ["sweep", "--policy", "scripted", "--episodes-per-cell", "1", "--out", str(tmp_path / "s")]
    assert main([*sweep, "--grid", "door_colour=1,2"]) == 2
    assert "unknown scenario field 'door_colour'" in capsys.readouterr().err
    assert main([*sweep, "--grid", "door_yaw_deg=-90:90:45"]) == 2
    assert "door_yaw_deg" in capsys.readouterr().err
    assert main([*sweep]) == 2
    assert "at least one --grid or --random" in capsys.readouterr().err
    ev = ["eval", "--policy", "scripted", "--episodes", "1", "--out", str(tmp_path / "e")]
    assert main([*ev, "--backend", "ray", "--address", "127.0.0.1:1"]) == 2
    assert "cannot reach a Ray cluster at 127.0.0.1:1" in capsys.readouterr().err
    assert main([*ev, "--resume"]) == 2
    assert "eval_settings.json" in capsys.readouterr().err
    assert not any((tmp_path / "s").glob("*.jsonl")) and not any((tmp_path / "e").glob("*.jsonl"))


def test_the_ray_backend_keeps_one_task_per_cpu_in_flight_in_the_jobs_order() -> None:
    from eval.ray_backend import run_windowed

    jobs = [{"seed": s, "suite": "paper", "policy_spec": "scripted"} for s in range(7)]
    in_flight: list[int] = []
    submitted: list[int] = []
    peak = 0

    def submit(job: dict[str, Any]) -> int:
        nonlocal peak
        submitted.append(job["seed"])
        in_flight.append(job["seed"])
        peak = max(peak, len(in_flight))
        return int(job["seed"])

    def wait(handles: list[int]) -> list[int]:
        assert sorted(handles) == sorted(in_flight)
        done = max(handles) if len(handles) % 2 else min(handles)  # finish out of order
        in_flight.remove(done)
        return [done]

    def finished(handle: int) -> dict[str, Any] | BaseException:
        return RuntimeError("the worker died") if handle == 4 else {"seed": handle, "outcome": "success"}

    records: list[dict[str, Any]] = []
    run_windowed(jobs, submit, wait, finished, 3, records.append)
    assert submitted == list(range(7)) and peak == 3  # in order, never more than the window
    assert sorted(r["seed"] for r in records) == list(range(7))
    (lost,) = [r for r in records if r["seed"] == 4]
    assert lost["outcome"] == "crash" and "the worker died" in lost["error"]
