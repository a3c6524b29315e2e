"""Packaging: the library installs and evaluates the expert without torch or Stable-Baselines3.

``pip install hexdoor`` goes into environments that bring their own (CUDA) torch, so pyproject.toml's
core dependencies leave torch and Stable-Baselines3 to the ``train`` extra, with lower bounds only;
the exact versions of the project's own environment are in constraints.txt and scripts/setup_env.sh.
The fast tests read pyproject.toml and run an expert episode with torch's imports blocked; the slow
one builds the wheel, installs it into a fresh venv without torch and runs ``hexdoor eval`` there.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
import tomllib
import zipfile
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
#: Distributions only training and saved SB3 models need.
TRAIN_ONLY = ("torch", "stable-baselines3", "sb3-contrib")
#: Their import names, blocked in the no-torch checks.
BLOCKED_MODULES = ("torch", "stable_baselines3", "sb3_contrib")


def _project() -> dict:
    with open(ROOT / "pyproject.toml", "rb") as f:
        return tomllib.load(f)["project"]


def _requirements(lines: list[str]) -> dict[str, Requirement]:
    reqs = [Requirement(line) for line in lines]
    return {canonicalize_name(r.name): r for r in reqs}


def _constraints() -> dict[str, Version]:
    pins: dict[str, Version] = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, version = line.split("==")
            pins[canonicalize_name(name)] = Version(version)
    return pins


def test_core_dependencies_leave_torch_and_sb3_to_the_train_extra() -> None:
    project = _project()
    core = _requirements(project["dependencies"])
    for name in TRAIN_ONLY:
        assert name not in core, f"{name} is a core dependency: `pip install hexdoor` would replace torch"
    for name in ("gymnasium", "mujoco", "numpy"):
        assert name in core
    # No exact pins in the library's requirements: those are constraints.txt's.
    for name, req in core.items():
        assert all(s.operator not in ("==", "===") for s in req.specifier), f"{name} is pinned: {req}"

    train = _requirements(project["optional-dependencies"]["train"])
    pins = _constraints()
    for name in ("torch", "stable-baselines3"):
        assert name in train, f"the train extra lacks {name}"
        ops = {s.operator for s in train[name].specifier}
        assert ops == {">="}, f"train extra: {train[name]} should be a lower bound (>=)"
        # The versions the project runs with satisfy the bounds.
        assert name in pins, f"constraints.txt does not pin {name}"
        assert train[name].specifier.contains(pins[name]), (train[name], pins[name])
    # The extras that train with torch/SB3 name them too.
    learn = _requirements(project["optional-dependencies"]["learn"])
    assert {"torch", "stable-baselines3", "sb3-contrib"} <= set(learn)


def test_setup_installs_the_train_extra() -> None:
    """scripts/setup_env.sh keeps installing torch==2.13.0 first, then the train extra with the pins."""
    script = (ROOT / "scripts" / "setup_env.sh").read_text()
    assert 'TORCH_SPEC="torch==2.13.0"' in script
    default = re.search(r'^EXTRAS="\$\{HEXDOOR_EXTRAS:-([^}]*)\}"', script, re.M)
    assert default is not None
    assert "train" in default.group(1).split(","), default.group(0)
    assert '-c constraints.txt -e ".[$EXTRAS]"' in script
    assert script.index('install "$TORCH_SPEC"') < script.index('-c constraints.txt -e ".[$EXTRAS]"')
    # The check that a missing `train` is added back stays.
    assert '*",train,"*' in script


_BLOCKED_RUN = textwrap.dedent(
    """
    import importlib.abc, json, sys

    BLOCKED = {blocked!r}

    class Blocker(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ImportError("blocked " + name)
            return None

    sys.meta_path.insert(0, Blocker())
    if __name__ == "__main__":
        import hexdoor_env, policies.expert, policies.guarded_search, eval.harness  # noqa: F401
        from eval.cli import main

        rc = main(["eval", "--policy", "expert", "--suite", "paper", "--episodes", "1", "--workers", "1",
                   "--max-steps", "20", "--out", sys.argv[1], "--no-figures", "--no-progress"])
        print(json.dumps([m for m in sys.modules if m.split(".")[0] in BLOCKED]))
        sys.exit(rc)
    """
)


def test_expert_eval_imports_neither_torch_nor_sb3(tmp_path: Path) -> None:
    """The core path (envs, expert, guarded search, harness, CLI) runs with torch's imports blocked."""
    script = tmp_path / "blocked_run.py"
    script.write_text(_BLOCKED_RUN.format(blocked=BLOCKED_MODULES))
    proc = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "out")],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == []
    assert json.loads((tmp_path / "out" / "results.json").read_text())["episodes"] == 1


def _run(cmd: list[str], cwd: Path, timeout: float, env: dict[str, str]) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    tail = f"{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}"
    assert proc.returncode == 0, f"{cmd} failed ({proc.returncode}):\n{tail}"
    return proc


@pytest.mark.slow
def test_wheel_installs_and_runs_the_expert_without_torch(tmp_path: Path) -> None:
    """Build the wheel, install it into a fresh venv without torch, run an expert episode there."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    env.setdefault("MUJOCO_GL", "osmesa")

    # A copy of what the build reads, so the build writes no build/ or *.egg-info into the checkout
    # and no built module of the checkout lands in the wheel.
    src = tmp_path / "src"
    src.mkdir()
    for f in ROOT.iterdir():
        if f.is_file() and f.suffix in (".toml", ".py", ".md", ".txt", ".cfg", ".in"):
            shutil.copy2(f, src / f.name)
    for package in ("hexdoor_env", "policies", "train", "eval"):
        shutil.copytree(
            ROOT / package, src / package, ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.pyc")
        )
    dist = tmp_path / "dist"
    _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", str(src), "-w", str(dist)],
        tmp_path,
        900,
        env,
    )
    wheels = list(dist.glob("hexdoor-*.whl"))
    assert len(wheels) == 1, wheels
    wheel = wheels[0]
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        metadata = zf.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    requires = [
        line.split(":", 1)[1].strip() for line in metadata.splitlines() if line.startswith("Requires-Dist:")
    ]
    assert "hexdoor_env/assets/" in "\n".join(names)
    assert "eval/cli.py" in names and "policies/expert.py" in names
    # setup.py builds the C kernels where a compiler is found (optional: without one the env runs numpy).
    has_kernels = any(re.fullmatch(r"hexdoor_env/_fastpath\..*\.so", n) for n in names)
    if shutil.which("cc") or shutil.which("gcc"):
        assert has_kernels, "a C compiler is here but the wheel has no hexdoor_env/_fastpath module"
    # torch and SB3 are asked for only under the train extra.
    for line in requires:
        req = Requirement(line)
        if canonicalize_name(req.name) in TRAIN_ONLY:
            assert req.marker is not None and "extra" in str(req.marker), line

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], tmp_path, 300, env)
    vpy = venv / "bin" / "python"
    _run(
        [str(vpy), "-m", "pip", "install", "-q", "-c", str(ROOT / "constraints.txt"), str(wheel)],
        tmp_path,
        1800,
        env,
    )

    # torch (and SB3) stay out of the venv.
    for module in BLOCKED_MODULES:
        proc = subprocess.run(
            [str(vpy), "-c", f"import {module}"], cwd=tmp_path, env=env, capture_output=True, text=True
        )
        assert proc.returncode != 0, f"{module} is importable in the fresh venv"
    where = _run(
        [str(vpy), "-c", "import hexdoor_env.fastpath as f, eval; print(eval.__file__); print(f.backend())"],
        tmp_path,
        300,
        env,
    ).stdout.split()
    assert Path(where[0]).is_relative_to(venv), where  # the installed package, not the checkout
    assert where[1] == ("c" if has_kernels else "numpy"), where

    out = tmp_path / "eval"
    proc = _run(
        [
            str(venv / "bin" / "hexdoor"),
            "eval",
            "--policy",
            "expert",
            "--suite",
            "paper",
            "--episodes",
            "1",
            "--workers",
            "1",
            "--max-steps",
            "100",
            "--no-progress",
            "--out",
            str(out),
        ],
        tmp_path,
        900,
        env,
    )
    assert "expert on paper: 1 episodes" in proc.stdout, proc.stdout
    results = json.loads((out / "results.json").read_text())
    assert results["episodes"] == 1
    assert results["crashes"] == 0
    assert results["platform"]["versions"]["torch"] is None
    assert (out / "success_by_yaw.png").is_file()  # the figures (matplotlib) are the library's too
