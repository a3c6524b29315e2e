"""Evaluation harness: run a policy on a scenario suite, score it, write results, figures and video.

One episode (:func:`run_episode`) builds ``HexDoor-v0`` on a suite of
:data:`hexdoor_env.scenario.SUITES`, resets it with the episode's seed, runs the
policy to termination or truncation and returns a JSON-serialisable record
(outcome, final phase, phase timeline, estimation errors against
``env.unwrapped.ground_truth()``, peak force, timings).  When the policy sets
``stop_requested`` the harness calls ``env.unwrapped.declare_blocked()`` and
steps once more, so the env ends the episode with termination ``"blocked"``.
An exception inside an episode is caught and recorded as outcome ``"crash"``
with its traceback.

:func:`evaluate` runs ``episodes`` episodes with seeds ``seed, seed + 1, ...``
(each reproducible on its own, whatever the number of workers) in ``spawn``
worker processes, records a per-step trace of the first one (and its video if
asked), and writes into ``out_dir`` -- each file atomically (temp file in the
same directory, then ``os.replace``):

* ``results.json``: the summary (success rate with a Wilson 95 % interval,
  failures by phase and by termination, estimation errors, forces, timings,
  the paper's setting) and one record per episode;
* ``results.md``: the same as Markdown tables (:mod:`eval.report`);
* ``episode_traces.png``, ``success_by_yaw.png``, ``success_by_handle_offset.png``
  (:mod:`eval.figures`);
* ``episode_<seed>_trace.json``: the recorded episode's per-step trace;
* ``episode_<seed>.mp4`` with ``video=True``;
* ``episodes.jsonl``: one line per finished episode, appended as they arrive
  (what survives an interrupted run).

Policies come from :func:`load_policy`: ``"expert"``, ``"scripted"``, a
``"module:attribute"`` factory, or a saved Stable-Baselines3 model (``.zip``).
"""

from __future__ import annotations

import contextlib
import importlib
import json
import math
import multiprocessing
import os
import pickle
import platform
import sys
import tempfile
import time
import traceback
import zipfile
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

import hexdoor_env  # noqa: F401  (registers HexDoor-v0, selects headless rendering)
from hexdoor_env import fastpath
from hexdoor_env.versions import package_versions

#: The env :func:`evaluate` runs unless told otherwise.
DEFAULT_ENV_ID = "HexDoor-v0"
#: Phases a policy may report once it has finished or given up; the phase that preceded
#: them is the one the episode "ended in" (for a failure: the failing phase).
TERMINAL_PHASES = frozenset({"done", "stopped"})
#: Outcome of an episode that ran into ``max_episode_steps``.
TIMEOUT = "timeout"
#: Outcome of an episode whose code raised.
CRASH = "crash"
#: Rendered frame period in env steps: every 10th 20 ms step, played at 25 fps (a 5x time-lapse:
#: software rendering costs ~0.1 s a frame, and an expert episode lasts 2-3 minutes).
VIDEO_STEP_STRIDE = 10
VIDEO_FPS = 25.0
VIDEO_SIZE = (480, 360)
#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054
#: Representative feet of the paper's plots (legs 2 and 5, 1-based).
TRACE_FEET = (2, 5)
#: Yaw and handle-offset bin widths of the summary figures.
YAW_BIN_DEG = 15.0
HANDLE_OFFSET_BIN_M = 0.15

#: The setting of Chen, Gao & Pan (2017), Sec. 4-5, for the reports.
PAPER_SETTING: dict[str, Any] = {
    "reference": (
        "Chen, Gao & Pan (2017), Novel Door-opening Method for Six-legged Robots Based on Only "
        "Force Sensing, Chinese Journal of Mechanical Engineering 30, doi:10.1007/s10033-017-0172-7"
    ),
    "door_height_m": 2.025,
    "door_width_m": 1.130,
    "door": "push door, 2025 x 1130 mm, with a door closer and a latch, lever handle",
    "closer": True,
    "latch": True,
    "locked": False,
    "door_yaw_deg": [-45.0, 45.0],
    "handle_height_m": [0.99, 1.03],
    "handle_side": "either",
    "results": (
        "one qualitative demonstration on one door (Figs 11-17); no success rate, no number of "
        "trials, no timing and no accuracy figures are reported"
    ),
}


# ---------------------------------------------------------------------------
# Policies
# ---------------------------------------------------------------------------
@runtime_checkable
class Policy(Protocol):
    """What the harness needs from a policy (the expert's interface)."""

    phase: str
    stop_requested: bool
    stop_reason: str | None
    estimates: dict[str, Any]

    def reset(self) -> None:
        """Start a new episode."""

    def act(self, obs: NDArray[Any]) -> NDArray[Any]:
        """One ``(6,)`` action in [-1, 1] for one observation."""


#: SB3 algorithms tried on a saved model, with the policy module that identifies each.
_SB3_ALGOS: tuple[tuple[str, str], ...] = (
    ("PPO", "stable_baselines3.common.policies"),
    ("SAC", "stable_baselines3.sac.policies"),
    ("TD3", "stable_baselines3.td3.policies"),
    ("A2C", "stable_baselines3.common.policies"),
    ("DDPG", "stable_baselines3.td3.policies"),
)
_VECNORMALIZE_FILE = "vecnormalize.pkl"
_IN_WORKER = False  # set in worker processes, which run single-threaded torch


def _file_mode() -> int:
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o666 & ~umask


_FILE_MODE = _file_mode()


def _sb3_policy_module(path: Path) -> str | None:
    """The ``__module__`` of the saved model's policy class, read from the zip's ``data`` JSON."""
    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data"))
        module = data.get("policy_class", {}).get("__module__")
        return module if isinstance(module, str) else None
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


class SB3PolicyAdapter:
    """A saved Stable-Baselines3 model behind the expert's interface.

    The algorithm is guessed from the policy class recorded in the zip
    (``stable_baselines3.sac.policies`` -> SAC, ...) and, failing that, found by
    trying PPO, SAC, TD3, A2C and DDPG in turn.  A ``vecnormalize.pkl`` in the
    model's directory is applied to every observation.  The phase is always
    ``"learned"``; a learned policy never requests a stop.

    Args:
        path: the ``.zip`` written by ``model.save``.
        device: torch device for inference.
    """

    def __init__(self, path: str | os.PathLike[str], device: str = "cpu") -> None:
        import stable_baselines3 as sb3  # heavy (torch): imported only for learned policies

        if _IN_WORKER:
            import torch

            torch.set_num_threads(1)
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"no saved model at {self.path}")
        module = _sb3_policy_module(self.path)
        names = [name for name, mod in _SB3_ALGOS if mod == module]
        names += [name for name, _ in _SB3_ALGOS if name not in names]
        errors: list[str] = []
        self.model: Any = None
        for name in names:
            try:
                self.model = getattr(sb3, name).load(str(self.path), device=device)
            except Exception as exc:  # any load error: try the next algorithm
                errors.append(f"{name}: {type(exc).__name__}: {exc}")
                continue
            self.algorithm = name
            break
        if self.model is None:
            raise ValueError(f"{self.path} is not a loadable SB3 model:\n  " + "\n  ".join(errors))
        self.vecnormalize: Any = None
        norm_path = self.path.parent / _VECNORMALIZE_FILE
        if norm_path.is_file():
            with norm_path.open("rb") as f:
                self.vecnormalize = pickle.load(f)  # a file the user points us at
            self.vecnormalize.training = False
            self.vecnormalize.norm_reward = False
        self.phase = "learned"
        self.stop_requested = False
        self.stop_reason: str | None = None
        self.estimates: dict[str, Any] = {}

    def reset(self) -> None:
        """Start a new episode (the models are feed-forward: nothing to clear)."""

    def _normalize(self, obs: NDArray[Any]) -> NDArray[Any]:
        if self.vecnormalize is None:
            return obs
        return np.asarray(self.vecnormalize.normalize_obs(obs))

    def act(self, obs: NDArray[Any]) -> NDArray[np.float64]:
        """Deterministic action ``(6,)`` for one observation."""
        batch = self._normalize(np.asarray(obs, dtype=np.float64)[None, :])
        action, _ = self.model.predict(batch, deterministic=True)
        return np.clip(np.asarray(action, dtype=np.float64).reshape(-1, 6)[0], -1.0, 1.0)

    def predict(
        self,
        observation: NDArray[Any],
        state: Any = None,
        episode_start: NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[Any], Any]:
        """SB3-style batched prediction (observations normalised like in training)."""
        obs = self._normalize(np.asarray(observation, dtype=np.float64))
        return self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)


def resolve_policy(spec: str) -> Callable[[], Policy]:
    """Check a policy spec and return a factory of fresh policies for it (see :func:`load_policy`).

    Cheap and free of side effects: it imports the named module (not torch) and finds a
    saved model's file, but builds no policy, so :func:`evaluate` can reject a bad spec
    before it starts any episode.

    Raises:
        ValueError: an unknown spec or a directory without a model.
        FileNotFoundError: a ``.zip`` path that does not exist.
        ImportError: the expert (or the named module) cannot be imported.
    """
    if spec == "expert":
        # Imported by name: the expert is optional here and mypy need not follow it.
        try:
            expert = importlib.import_module("policies.expert")
        except ImportError as exc:
            raise ImportError(f"cannot import the expert (policies.expert.ExpertPolicy): {exc}") from exc
        return lambda: _checked(expert.ExpertPolicy(), spec)
    if spec == "scripted":
        from policies.scripted import ScriptedPolicy

        return lambda: _checked(ScriptedPolicy(), spec)
    path = Path(spec)
    if spec.endswith(".zip") or path.exists():
        if path.is_dir():
            candidates = [path / "best_model.zip", path / "model.zip", *sorted(path.glob("*.zip"))]
            found = next((c for c in candidates if c.is_file()), None)
            if found is None:
                raise ValueError(f"no SB3 model (.zip) in the directory {path}")
            path = found
        if not path.is_file():
            raise FileNotFoundError(f"no saved model at {path}")
        return lambda: _checked(SB3PolicyAdapter(path), spec)
    if ":" in spec:
        module_name, _, attr = spec.partition(":")
        factory = getattr(importlib.import_module(module_name), attr, None)
        if factory is None or not callable(factory):
            raise ValueError(f"{spec!r}: {module_name} has no callable {attr!r}")
        return lambda: _checked(factory(), spec)
    raise ValueError(
        f"unknown policy {spec!r}: use 'expert', 'scripted', a saved SB3 model (.zip) or 'module:Class'"
    )


def load_policy(spec: str) -> Policy:
    """A fresh policy from a spec.

    Args:
        spec: ``"expert"`` (:class:`policies.expert.ExpertPolicy`), ``"scripted"``
            (:class:`policies.scripted.ScriptedPolicy`), a path to a saved SB3
            model (``.zip``, or a directory holding ``best_model.zip`` or
            ``model.zip``) wrapped in :class:`SB3PolicyAdapter`, or
            ``"package.module:attribute"`` where the attribute is a class or a
            zero-argument factory returning a policy.

    Raises:
        ValueError: an unknown spec, or an object without the policy interface.
        FileNotFoundError: a ``.zip`` path that does not exist.
        ImportError: the expert (or the named module) cannot be imported.
    """
    return resolve_policy(spec)()


def _checked(policy: Any, spec: str) -> Policy:
    missing = [name for name in ("phase", "stop_requested", "reset", "act") if not hasattr(policy, name)]
    if missing:
        raise ValueError(f"policy {spec!r} ({type(policy).__name__}) lacks {missing}")
    return policy


# ---------------------------------------------------------------------------
# JSON helpers and atomic writes
# ---------------------------------------------------------------------------
def to_jsonable(value: Any) -> Any:
    """``value`` with numpy scalars/arrays as python numbers/lists and non-finite floats as ``None``."""
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        f = float(value)
        return f if math.isfinite(f) else None
    if value is None or isinstance(value, str):
        return value
    return repr(value)


def _temp_sibling(target: Path) -> Path:
    """A new empty temp file next to ``target`` that keeps its extension (ffmpeg reads the format from it)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=f".tmp{target.suffix}")
    os.close(fd)
    os.chmod(name, _FILE_MODE)  # mkstemp makes it 0600; results are ordinary files
    return Path(name)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temp path in ``path``'s directory; on success it replaces ``path`` atomically.

    On an exception the temp file is removed and ``path`` is untouched.
    """
    target = Path(path)
    tmp = _temp_sibling(target)
    try:
        yield tmp
        os.replace(tmp, target)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically (temp file in the same directory, then ``os.replace``)."""
    with atomic_path(path) as tmp:
        with tmp.open("w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())


def atomic_write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` (made JSON-safe by :func:`to_jsonable`) as strict, indented JSON, atomically."""
    atomic_write_text(path, json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")


# ---------------------------------------------------------------------------
# Statistics
# ---------------------------------------------------------------------------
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

    The handle axis is ``door_width / 2 - HANDLE_BACKSET`` from the door centre, on the
    scenario's ``handle_side`` as the robot facing the door sees it (right = world ``-y``);
    the robot centre is at world ``y = lateral_offset``.
    """
    from hexdoor_env.scene import HANDLE_BACKSET

    sign = -1.0 if scenario["handle_side"] == "right" else 1.0
    handle_y = sign * (float(scenario["door_width"]) / 2.0 - HANDLE_BACKSET)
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


# ---------------------------------------------------------------------------
# One episode
# ---------------------------------------------------------------------------
def _phase_name(policy: Any) -> str:
    phase = getattr(policy, "phase", None)
    phase = getattr(phase, "value", phase)  # an Enum phase reads as its value
    return "unknown" if phase is None else str(phase)


def _ending_phase(timeline: Sequence[Sequence[Any]]) -> str | None:
    """The phase the episode ended in: the last one, or the one before a terminal pseudo-phase."""
    phases = [str(p) for _, p in timeline]
    for phase in reversed(phases):
        if phase not in TERMINAL_PHASES:
            return phase
    return phases[-1] if phases else None


class _VideoWriter:
    """MP4 frames from the env's ``rgb_array`` renderer, written to a temp file then moved in place."""

    def __init__(self, path: str | os.PathLike[str], fps: float) -> None:
        import imageio.v2 as imageio

        self.path = Path(path)
        self._tmp = _temp_sibling(self.path)
        try:
            self._writer = imageio.get_writer(
                str(self._tmp), format="FFMPEG", fps=fps, codec="libx264", quality=7, macro_block_size=8
            )
        except Exception:
            self._tmp.unlink(missing_ok=True)
            raise
        self.frames = 0

    def add(self, frame: NDArray[Any] | None) -> None:
        """Append one RGB frame (``None``, e.g. from a renderer without a frame, is skipped)."""
        if frame is not None:
            self._writer.append_data(np.asarray(frame))
            self.frames += 1

    def close(self) -> None:
        """Finish the file and move it into place (removed instead if it has no frame)."""
        try:
            self._writer.close()
            if self.frames:
                os.replace(self._tmp, self.path)
        finally:
            self._tmp.unlink(missing_ok=True)


def run_episode(
    policy_spec: str,
    suite: str,
    seed: int,
    *,
    record: bool = False,
    video_path: str | None = None,
    max_steps: int | None = 15000,
    env_kwargs: Mapping[str, Any] | None = None,
    policy_factory: Callable[[], Any] | None = None,
    env_id: str = DEFAULT_ENV_ID,
) -> dict[str, Any]:
    """Run one episode and return its JSON-serialisable record.

    Args:
        policy_spec: see :func:`load_policy` (recorded as given).
        suite: a key of :data:`hexdoor_env.scenario.SUITES`.
        seed: the ``reset`` seed; the episode is a function of it.
        record: also return ``trace``, a per-step list of ``sim_time``, ``phase``,
            ``tool_tip`` and ``feet`` (world, m) and ``wrench`` (obs[0:6], RCS, N and N m).
        video_path: write an MP4 of the episode here (every 2nd step rendered).
        max_steps: ``max_episode_steps`` of the env (truncation = outcome ``"timeout"``);
            ``None``: the horizon ``env_id`` is registered with.
        env_kwargs: further ``HexDoorEnv`` keyword arguments.
        policy_factory: build the policy with this instead of ``load_policy(policy_spec)``.
        env_id: ``HexDoor-v0`` or a phase env (``HexDoorLocateHandle-v0``,
            ``HexDoorLocateDoor-v0``).  Where the env starts mid-task (its
            ``expert_start_phase``), a policy with ``warm_start`` (the expert) is resumed in
            that phase with the env's ``expert_handover()`` and ``expert_overrides``.

    Returns:
        The record: ``seed``, ``suite``, ``policy``, ``scenario``, ``outcome``
        (termination reason, ``"timeout"`` or ``"crash"``), ``termination``,
        ``is_success``, ``correct_outcome``, ``final_phase`` (the phase the policy
        ended in; a terminal ``"stopped"``/``"done"`` resolves to the phase before it),
        ``policy_phase_at_end`` (raw), ``phase_timeline`` (``[sim_time, phase]`` at
        each change), ``stop_requested``, ``stop_reason``, ``estimates``,
        ``ground_truth``, ``door_yaw_error_deg``, ``door_normal_error_deg``,
        ``handle_error_mm`` (``None`` without an estimate), ``peak_tool_force_n``,
        ``peak_tool_force_by_phase_n`` (phase -> the largest tool force of its steps),
        ``door_angle_max_rad``, ``sim_time_s``, ``wall_time_s``, ``steps``,
        ``error`` (traceback of a crash, else ``None``) and, with ``record``, ``trace``.
    """
    import gymnasium as gym

    from hexdoor_env.scenario import SUITES

    t0 = time.perf_counter()
    rec: dict[str, Any] = {
        "seed": int(seed),
        "suite": suite,
        "policy": policy_spec,
        "scenario": None,
        "outcome": CRASH,
        "termination": None,
        "is_success": False,
        "correct_outcome": False,
        "final_phase": None,
        "policy_phase_at_end": None,
        "phase_timeline": [],
        "stop_requested": False,
        "stop_reason": None,
        "estimates": {},
        "ground_truth": None,
        "door_yaw_error_deg": None,
        "door_normal_error_deg": None,
        "handle_error_mm": None,
        "peak_tool_force_n": None,
        "peak_tool_force_by_phase_n": {},
        "door_angle_max_rad": None,
        "sim_time_s": 0.0,
        "wall_time_s": 0.0,
        "steps": 0,
        "error": None,
    }
    trace: list[dict[str, Any]] = []
    if record:
        rec["trace"] = trace
    timeline: list[list[Any]] = rec["phase_timeline"]
    # the largest tool force of each phase's steps (the phase the policy acted in)
    phase_peaks: dict[str, float] = rec["peak_tool_force_by_phase_n"]
    env: Any = None
    video: _VideoWriter | None = None
    policy: Any = None
    info: dict[str, Any] = {}
    try:
        if suite not in SUITES:
            raise ValueError(f"unknown suite {suite!r}; known: {sorted(SUITES)}")
        kwargs = dict(env_kwargs or {})
        if video_path is not None:
            kwargs["render_mode"] = "rgb_array"
            kwargs.setdefault("width", VIDEO_SIZE[0])
            kwargs.setdefault("height", VIDEO_SIZE[1])
            kwargs.setdefault("shadows", False)
        if max_steps is not None:
            kwargs["max_episode_steps"] = max_steps
        env = gym.make(env_id, scenario_distribution=SUITES[suite], **kwargs)
        base = env.unwrapped
        policy = policy_factory() if policy_factory is not None else load_policy(policy_spec)
        policy.reset()
        obs, info = env.reset(seed=int(seed))
        _warm_start(policy, base, obs)
        rec["scenario"] = info["scenario"]
        truth = base.ground_truth()  # before anything moves: the door shut, the handle at rest
        rec["ground_truth"] = {
            "door_yaw_deg": truth["door_yaw_deg"],
            "door_normal_start": truth["door_normal_start"],
            "handle_origin_start": truth["handle_origin_start"],
        }
        if video_path is not None:
            video = _VideoWriter(video_path, fps=VIDEO_FPS)
            video.add(env.render())
        door_max = float(info["door_angle"])
        declared = False
        steps = 0
        terminated = truncated = False
        while True:
            t_obs = float(info["sim_time"])
            action = policy.act(obs)
            phase = _phase_name(policy)
            if not timeline or timeline[-1][1] != phase:
                timeline.append([t_obs, phase])
            if record and not trace:
                trace.append(_trace_row(t_obs, phase, obs, info))
            if getattr(policy, "stop_requested", False) and not declared:
                base.declare_blocked()
                declared = True
            obs, _, terminated, truncated, info = env.step(action)
            step_peak = float(info.get("step_peak_tool_force", 0.0))
            # The step that ends a declared stop simulates nothing: no force to report for it.
            if info.get("termination") != "blocked" and step_peak > phase_peaks.get(phase, -1.0):
                phase_peaks[phase] = step_peak
            steps += 1
            rec["steps"] = steps
            rec["sim_time_s"] = float(info["sim_time"])
            door_max = max(door_max, float(info["door_angle"]))
            if record:
                trace.append(_trace_row(float(info["sim_time"]), phase, obs, info))
            if video is not None and steps % VIDEO_STEP_STRIDE == 0:
                video.add(env.render())
            if terminated or truncated:
                break
        reason = info.get("termination")
        rec["termination"] = reason
        rec["outcome"] = reason if terminated and reason is not None else TIMEOUT
        rec["is_success"] = bool(info["is_success"])
        rec["correct_outcome"] = bool(info["correct_outcome"])
        rec["door_angle_max_rad"] = door_max
        estimates = dict(getattr(policy, "estimates", None) or {})
        rec["estimates"] = to_jsonable(estimates)
        rec.update(estimation_errors(estimates, truth))
    except Exception:
        rec["outcome"] = CRASH
        rec["termination"] = CRASH
        rec["is_success"] = False
        rec["correct_outcome"] = False
        rec["error"] = traceback.format_exc()
    finally:
        if policy is not None:
            rec["policy_phase_at_end"] = _phase_name(policy)
            rec["stop_requested"] = bool(getattr(policy, "stop_requested", False))
            reason = getattr(policy, "stop_reason", None)
            rec["stop_reason"] = None if reason is None else str(reason)
        rec["final_phase"] = _ending_phase(timeline)
        if info:
            rec["peak_tool_force_n"] = float(info.get("peak_tool_force", 0.0))
            rec["sim_time_s"] = float(info.get("sim_time", rec["sim_time_s"]))
        if video is not None:
            try:
                video.close()
            except Exception:  # a video problem must not lose the episode
                rec["video_error"] = traceback.format_exc()
        if env is not None:
            with contextlib.suppress(Exception):
                env.close()
        rec["wall_time_s"] = time.perf_counter() - t0
    if video_path is not None:
        rec["video"] = str(video_path) if Path(video_path).is_file() else None
    return to_jsonable(rec)


def _warm_start(policy: Any, base: Any, obs: NDArray[Any]) -> None:
    """Resume a warm-startable policy in the phase a phase env starts in (no-op for ``HexDoor-v0``)."""
    phase = str(getattr(base, "expert_start_phase", "locate_door"))
    if phase == "locate_door" or not hasattr(policy, "warm_start"):
        return
    overrides = dict(getattr(base, "expert_overrides", None) or {})
    policy.warm_start(phase, obs, base.expert_handover(), **overrides)


def _trace_row(t: float, phase: str, obs: NDArray[Any], info: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "sim_time": t,
        "phase": phase,
        "tool_tip": np.asarray(info["tool_tip_world"], dtype=np.float64).tolist(),
        "feet": np.asarray(info["feet_world"], dtype=np.float64).tolist(),
        "wrench": np.asarray(obs[0:6], dtype=np.float64).tolist(),
    }


# ---------------------------------------------------------------------------
# Many episodes
# ---------------------------------------------------------------------------
def _worker_init() -> None:
    global _IN_WORKER
    _IN_WORKER = True


def _run_job(job: dict[str, Any]) -> dict[str, Any]:
    """Pool entry point (module level so that ``spawn`` can pickle it)."""
    try:
        return run_episode(**job)
    except Exception:  # run_episode catches everything; this is the last line of defence
        return {
            "seed": job.get("seed"),
            "suite": job.get("suite"),
            "policy": job.get("policy_spec"),
            "outcome": CRASH,
            "termination": CRASH,
            "is_success": False,
            "correct_outcome": False,
            "error": traceback.format_exc(),
        }


def summarise(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The summary statistics of a list of episode records (see :func:`evaluate`)."""
    n = len(records)
    successes = sum(bool(r.get("is_success")) for r in records)
    correct = sum(bool(r.get("correct_outcome")) for r in records)
    failed = [r for r in records if not r.get("correct_outcome")]
    sim = [float(r.get("sim_time_s") or 0.0) for r in records]
    wall = [float(r.get("wall_time_s") or 0.0) for r in records]
    return {
        "success_rate": successes / n if n else 0.0,
        "successes": successes,
        "success_ci95": list(wilson_interval(successes, n)),
        "correct_outcome_rate": correct / n if n else 0.0,
        "correct_outcomes": correct,
        "correct_outcome_ci95": list(wilson_interval(correct, n)),
        "outcomes": dict(Counter(str(r.get("outcome")) for r in records).most_common()),
        "failures": len(failed),
        "failures_by_phase": dict(Counter(str(r.get("final_phase")) for r in failed).most_common()),
        "failures_by_termination": dict(Counter(str(r.get("outcome")) for r in failed).most_common()),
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
        "sim_time_s": _stats(sim, ("median", "mean", "total")),
        # Simulated time of the successful episodes: the time to locate on the phase envs.
        "success_sim_time_s": _stats(
            [float(r.get("sim_time_s") or 0.0) for r in records if r.get("is_success")],
            ("median", "mean", "max"),
        ),
        "wall_time_s": _stats(wall, ("median", "mean", "total")),
        "steps": _stats([float(r.get("steps") or 0) for r in records], ("median", "total")),
        "realtime_factor": (sum(sim) / sum(wall)) if sum(wall) > 0 else None,
    }


def _phase_peak_stats(records: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, float | int | None]]:
    """Per phase, over the episodes that reached it: median and max of the phase's peak tool force."""
    by_phase: dict[str, list[float]] = {}
    for r in records:
        for phase, peak in (r.get("peak_tool_force_by_phase_n") or {}).items():
            by_phase.setdefault(str(phase), []).append(float(peak))
    return {phase: _stats(peaks, ("median", "max")) for phase, peaks in by_phase.items()}


def _suite_setting(suite: str) -> dict[str, Any]:
    """How the suite draws the paper's fields: each as fixed value, range or choice."""
    from hexdoor_env.scenario import SUITES, Scenario

    dist = SUITES[suite]
    default = Scenario()
    out: dict[str, Any] = {}
    for name in (
        "door_height",
        "door_width",
        "closer_stiffness",
        "latch",
        "locked",
        "door_yaw_deg",
        "handle_height",
        "handle_side",
        "door_distance",
        "lateral_offset",
        "ft_noise_std",
    ):
        if name in dist.uniform:
            out[name] = {"uniform": list(dist.uniform[name])}
        elif name in dist.choice:
            out[name] = {"choice": list(dist.choice[name])}
        elif name in dist.fixed:
            out[name] = {"fixed": dist.fixed[name]}
        else:
            out[name] = {"fixed": getattr(default, name)}
    return out


def evaluate(
    policy_spec: str,
    suite: str,
    episodes: int,
    seed: int,
    workers: int,
    out_dir: str | os.PathLike[str],
    video: bool = False,
    progress: bool = True,
    *,
    max_steps: int | None = 15000,
    env_kwargs: Mapping[str, Any] | None = None,
    figures: bool = True,
    env_id: str = DEFAULT_ENV_ID,
) -> dict[str, Any]:
    """Evaluate a policy on ``episodes`` episodes of a suite and write the results into ``out_dir``.

    Episode ``i`` uses seed ``seed + i``.  With ``workers > 1`` the episodes run in
    ``spawn`` worker processes (``imap_unordered``; results sorted by seed); with
    ``workers == 1`` in this process.  The first episode is recorded (per-step
    trace for ``episode_traces.png``) and, with ``video``, filmed to
    ``episode_<seed>.mp4``.

    Args:
        policy_spec: see :func:`load_policy`; for ``workers > 1`` it must be
            importable in a fresh process.
        suite: a key of :data:`hexdoor_env.scenario.SUITES`.
        episodes: number of episodes (>= 1).
        seed: seed of the first episode.
        workers: processes (>= 1).
        out_dir: output directory (created).
        video: film the first episode.
        progress: show a tqdm progress bar.
        max_steps: ``max_episode_steps`` of each episode (``None``: as registered).
        env_kwargs: further ``HexDoorEnv`` keyword arguments (picklable for workers).
        figures: write the PNG figures.
        env_id: the env to run (see :func:`run_episode`).

    Returns:
        The content of ``results.json``: ``episodes``, ``suite``, ``policy``, ``seed``,
        ``max_steps``, ``workers``, the :func:`summarise` fields (``success_rate``,
        ``success_ci95``, ``correct_outcome_rate``, ``correct_outcome_ci95``,
        ``failures_by_phase`` and ``failures_by_termination`` over episodes whose
        ``correct_outcome`` is false, ``door_yaw_error_deg`` / ``handle_error_mm``
        ``{mean, median, max, n}``, ``peak_tool_force_n {median, max}``,
        ``peak_tool_force_by_phase_n`` (phase -> ``{median, max, n}`` over the episodes that reached it),
        ``sim_time_s`` / ``wall_time_s {median, ...}``, ``realtime_factor``),
        ``total_wall_time_s``, ``throughput_sim_s_per_wall_s``, ``paper_setting``,
        ``suite_setting``, ``files`` and ``records`` (one per episode, no trace).

    Raises:
        ValueError: bad counts, an unknown suite or policy spec (before any episode runs).
        ImportError: the policy's module cannot be imported.
        FileNotFoundError: a saved model that does not exist.
    """
    from tqdm import tqdm

    from hexdoor_env.scenario import SUITES

    if episodes < 1:
        raise ValueError(f"episodes={episodes} must be >= 1")
    if workers < 1:
        raise ValueError(f"workers={workers} must be >= 1")
    if suite not in SUITES:
        raise ValueError(f"unknown suite {suite!r}; known: {sorted(SUITES)}")
    resolve_policy(policy_spec)  # a bad spec fails here, not once per episode
    if max_steps is None:
        import gymnasium as gym

        max_steps = gym.spec(env_id).max_episode_steps  # an unknown id fails here too
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    video_name = f"episode_{seed}.mp4"
    jobs: list[dict[str, Any]] = [
        {
            "policy_spec": policy_spec,
            "suite": suite,
            "seed": seed + i,
            "record": i == 0,
            "video_path": str(out / video_name) if (video and i == 0) else None,
            "max_steps": max_steps,
            "env_kwargs": dict(env_kwargs or {}),
            "env_id": env_id,
        }
        for i in range(episodes)
    ]
    stream = out / "episodes.jsonl"
    t0 = time.perf_counter()
    records: list[dict[str, Any]] = []
    workers = min(workers, episodes)
    bar = tqdm(total=episodes, desc=f"{policy_spec} on {suite}", unit="ep", disable=not progress)
    with stream.open("w", encoding="utf-8") as log:

        def collect(rec: dict[str, Any]) -> None:
            records.append(rec)
            light = {k: v for k, v in rec.items() if k != "trace"}
            log.write(json.dumps(light, allow_nan=False) + "\n")
            log.flush()
            ok = sum(bool(r.get("correct_outcome")) for r in records)
            bar.set_postfix_str(f"correct {ok}/{len(records)}")
            bar.update(1)

        try:
            if workers == 1:
                for job in jobs:
                    collect(_run_job(job))
            else:
                ctx = multiprocessing.get_context("spawn")
                with ctx.Pool(processes=workers, initializer=_worker_init) as pool:
                    for rec in pool.imap_unordered(_run_job, jobs, chunksize=1):
                        collect(rec)
        finally:
            bar.close()
    total_wall = time.perf_counter() - t0
    records.sort(key=lambda r: int(r["seed"]))
    recorded = next((r for r in records if "trace" in r), None)
    light_records = [{k: v for k, v in r.items() if k != "trace"} for r in records]

    summary = summarise(light_records)
    sim_total = sum(float(r.get("sim_time_s") or 0.0) for r in light_records)
    results: dict[str, Any] = {
        "episodes": episodes,
        "env_id": env_id,
        "suite": suite,
        "policy": policy_spec,
        "seed": seed,
        "seeds": [seed, seed + episodes - 1],
        "max_steps": max_steps,
        "workers": workers,
        "env_kwargs": to_jsonable(dict(env_kwargs or {})),
        "failure_definition": "an episode whose correct_outcome is false (crashes included)",
        **summary,
        "total_wall_time_s": total_wall,
        "throughput_sim_s_per_wall_s": sim_total / total_wall if total_wall > 0 else None,
        "paper_setting": PAPER_SETTING,
        "suite_setting": _suite_setting(suite),
        "platform": {
            "python": platform.python_version(),
            "machine": platform.machine(),
            "cpu_count": os.cpu_count(),
            "mujoco_gl": os.environ.get("MUJOCO_GL"),
            "argv": list(sys.argv),
            "versions": package_versions(),
            # The C kernels or the numpy reference: the same episodes, at different speeds.
            "control_backend": fastpath.backend(),
        },
        "files": {},
        "records": light_records,
    }
    files: dict[str, str] = results["files"]
    if recorded is not None:
        trace_name = f"episode_{recorded['seed']}_trace.json"
        atomic_write_json(out / trace_name, {"seed": recorded["seed"], "trace": recorded["trace"]})
        files["trace"] = trace_name
    if video and (out / video_name).is_file():
        files["video"] = video_name
    if figures:
        from eval import figures as figs

        files.update(figs.write_figures(light_records, recorded, out))
    files["results_json"] = "results.json"
    files["results_md"] = "results.md"
    files["episodes_jsonl"] = stream.name
    from eval.report import results_markdown

    atomic_write_json(out / "results.json", results)
    atomic_write_text(out / "results.md", results_markdown(results))
    return to_jsonable(results)
