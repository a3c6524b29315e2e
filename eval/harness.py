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
``"module:attribute"`` factory, or a saved Stable-Baselines3 model (``.zip``; PPO,
SAC, ..., sb3-contrib's RecurrentPPO).  A saved model's training run folder
(``config.yml``, train/trainer.py) decides the env it is evaluated on
(:func:`resolve_env`) and the frame stacking :class:`SB3PolicyAdapter` rebuilds.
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
import re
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
import yaml
from gymnasium import spaces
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
        """One action of the env's action space for one observation (``HexDoor-v0``: ``(6,)`` in [-1, 1])."""


#: SB3 algorithms tried on a saved model: the class, the policy module that identifies it, its package.
_SB3_ALGOS: tuple[tuple[str, str, str], ...] = (
    ("PPO", "stable_baselines3.common.policies", "stable_baselines3"),
    ("SAC", "stable_baselines3.sac.policies", "stable_baselines3"),
    ("TD3", "stable_baselines3.td3.policies", "stable_baselines3"),
    ("A2C", "stable_baselines3.common.policies", "stable_baselines3"),
    ("DDPG", "stable_baselines3.td3.policies", "stable_baselines3"),
    ("DQN", "stable_baselines3.dqn.policies", "stable_baselines3"),
    ("RecurrentPPO", "sb3_contrib.common.recurrent.policies", "sb3_contrib"),
)
_VECNORMALIZE_FILE = "vecnormalize.pkl"
#: A training run's settings (train/trainer.py), next to its best model or one folder up from these.
_RUN_CONFIG_FILE = "config.yml"
_RUN_SUBFOLDERS = ("final", "checkpoints")
#: A checkpoint and its VecNormalize statistics, as CheckpointCallback names them.
_CHECKPOINT = re.compile(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps\.zip$")
#: ``env_kwargs`` of a run's config.yml that the harness sets itself (suite, horizon, rendering).
_HARNESS_ENV_KWARGS = frozenset(
    {"scenario_distribution", "max_episode_steps", "render_mode", "width", "height", "shadows"}
)
_IN_WORKER = False  # set in worker processes, which run single-threaded torch


def _file_mode() -> int:
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o666 & ~umask


_FILE_MODE = _file_mode()


def model_run_config(model_zip: str | os.PathLike[str]) -> tuple[Path | None, dict[str, Any]]:
    """The ``config.yml`` of the training run a saved model comes from, and its content.

    It is looked for next to the zip and, for the trainer's ``final/`` and ``checkpoints/``
    sub-folders, one folder up.  ``(None, {})`` when there is none.
    """
    folder = Path(model_zip).parent
    for candidate in (folder, folder.parent) if folder.name in _RUN_SUBFOLDERS else (folder,):
        path = candidate / _RUN_CONFIG_FILE
        if path.is_file():
            loaded = yaml.safe_load(path.read_text(encoding="utf-8"))
            return path, loaded if isinstance(loaded, dict) else {}
    return None, {}


def _vecnormalize_file(model_zip: Path) -> Path | None:
    """The VecNormalize statistics saved with a model: a checkpoint's own, else ``vecnormalize.pkl``."""
    m = _CHECKPOINT.match(model_zip.name)
    candidates = [model_zip.with_name(f"{m['prefix']}_vecnormalize_{m['steps']}_steps.pkl")] if m else []
    candidates.append(model_zip.with_name(_VECNORMALIZE_FILE))
    return next((c for c in candidates if c.is_file()), None)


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
    """A saved Stable-Baselines3 (or sb3-contrib) model behind the expert's interface.

    The algorithm is guessed from the policy class recorded in the zip
    (``stable_baselines3.sac.policies`` -> SAC, ``sb3_contrib.common.recurrent.policies``
    -> RecurrentPPO, ...) and, failing that, found by trying those of ``_SB3_ALGOS`` in
    turn.  The phase is always ``"learned"``; a learned policy never requests a stop.
    Each observation goes through what training put between the env and the model:

    * the VecNormalize statistics saved with the model (``vecnormalize.pkl`` in its
      folder, or a checkpoint's ``rl_model_vecnormalize_<N>_steps.pkl``);
    * then, when the run's ``config.yml`` (:func:`model_run_config`) says ``frame_stack: K``,
      the stack of the last K normalised observations, zeros before the episode's first,
      built by SB3's own ``StackedObservations`` as ``VecFrameStack`` did in training
      (train/trainer.py puts it outside VecNormalize).

    A recurrent model (RecurrentPPO) keeps its LSTM state from step to step of an episode;
    :meth:`reset` clears it, and the first :meth:`act` of an episode passes
    ``episode_start=True``, as SB3's ``evaluate_policy`` does.

    Args:
        path: the ``.zip`` written by ``model.save``.
        device: torch device for inference.

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: no algorithm loads it, or ``frame_stack`` does not fit its observation space.
    """

    def __init__(self, path: str | os.PathLike[str], device: str = "cpu") -> None:
        if _IN_WORKER:
            import torch  # heavy: imported only for learned policies

            torch.set_num_threads(1)
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"no saved model at {self.path}")
        module = _sb3_policy_module(self.path)
        order = sorted(_SB3_ALGOS, key=lambda algo: algo[1] != module)  # the guess first (stable sort)
        errors: list[str] = []
        self.model: Any = None
        for name, _, package in order:
            try:
                algo_cls = getattr(importlib.import_module(package), name)
                self.model = algo_cls.load(str(self.path), device=device)
            except Exception as exc:  # any load error: try the next algorithm
                errors.append(f"{name}: {type(exc).__name__}: {exc}")
                continue
            self.algorithm = name
            break
        if self.model is None:
            raise ValueError(f"{self.path} is not a loadable SB3 model:\n  " + "\n  ".join(errors))
        self.vecnormalize: Any = None
        norm_path = _vecnormalize_file(self.path)
        if norm_path is not None:
            with norm_path.open("rb") as f:
                self.vecnormalize = pickle.load(f)  # a file the user points us at
            self.vecnormalize.training = False
            self.vecnormalize.norm_reward = False
        self.config_path, self.config = model_run_config(self.path)
        self.frame_stack = int(self.config.get("frame_stack") or 1)
        self._stacker = self._frame_stacker()
        #: Whether the model carries a state between steps (an LSTM policy).
        self.recurrent = hasattr(self.model.policy, "lstm_hidden_state_shape")
        self.phase = "learned"
        self.stop_requested = False
        self.stop_reason: str | None = None
        self.estimates: dict[str, Any] = {}
        self.state: Any = None
        self.last_model_obs: NDArray[Any] | None = None
        self._episode_start = True

    def _frame_stacker(self) -> Any:
        """SB3's ``StackedObservations`` for one env, or None without frame stacking."""
        if self.frame_stack <= 1:
            return None
        from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

        space = self.model.observation_space
        k = self.frame_stack
        if not isinstance(space, spaces.Box) or not space.shape or space.shape[-1] % k:
            raise ValueError(
                f"{self.config_path} says frame_stack: {k}, which does not divide the last axis of "
                f"the model's observation space {space}"
            )
        # The stacked bounds are each frame's repeated k times element-wise (np.repeat); only the
        # frame's shape and dtype matter to the stacking.
        frame = spaces.Box(low=space.low[..., ::k], high=space.high[..., ::k], dtype=space.dtype)
        return StackedObservations(1, k, frame, channels_order="last")

    def reset(self) -> None:
        """Start a new episode: no LSTM state, no stacked frames."""
        self.state = None
        self.last_model_obs = None
        self._episode_start = True

    def _normalize(self, obs: NDArray[Any]) -> NDArray[Any]:
        if self.vecnormalize is None:
            return obs
        return np.asarray(self.vecnormalize.normalize_obs(obs))

    def _as_batch(self, obs: Any) -> NDArray[Any]:
        """A batch of observations, float64 where the model observes a Box (as the env gives them)."""
        if isinstance(self.model.observation_space, spaces.Box):
            return np.asarray(obs, dtype=np.float64)
        return np.asarray(obs)

    def model_observation(self, obs: NDArray[Any]) -> NDArray[Any]:
        """What the model sees for the next observation of the episode (batch of one).

        Normalised, then stacked with the episode's earlier ones: it advances the stack, so
        call it once per step (:meth:`act` does).
        """
        frame = self._normalize(self._as_batch(obs)[None, ...])
        if self._stacker is None:
            return frame
        if self._episode_start:
            stacked = self._stacker.reset(frame)
        else:
            stacked, _ = self._stacker.update(frame, np.zeros(1, dtype=bool), [{}])
        return np.array(stacked)  # a copy: the stacker keeps writing into its buffer

    def act(self, obs: NDArray[Any]) -> NDArray[Any]:
        """Deterministic action for one observation, in the shape of the model's action space.

        A Box action has the space's dtype and is clipped to the space's bounds; a Discrete,
        MultiDiscrete or MultiBinary one is an int64 array (0-d for Discrete), as the model's
        VecEnv passed it to the env in training.
        """
        model_obs = self.model_observation(obs)
        self.last_model_obs = model_obs
        episode_start = np.array([self._episode_start])
        action, self.state = self.model.predict(
            model_obs, state=self.state, episode_start=episode_start, deterministic=True
        )
        self._episode_start = False
        return self._env_action(action)

    def _env_action(self, action: Any) -> NDArray[Any]:
        space = self.model.action_space
        if isinstance(space, spaces.Box):
            return np.clip(np.asarray(action).reshape(space.shape), space.low, space.high).astype(space.dtype)
        if isinstance(space, spaces.Discrete | spaces.MultiDiscrete | spaces.MultiBinary):
            return np.asarray(action).astype(np.int64).reshape(space.shape)
        return np.asarray(action).reshape(space.shape)

    def predict(
        self,
        observation: NDArray[Any],
        state: Any = None,
        episode_start: NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[Any], Any]:
        """SB3-style batched prediction (observations normalised like in training).

        The caller keeps a recurrent model's ``state`` and ``episode_start``.  Not for
        frame-stacked models, whose stack needs the episode's history: use :meth:`act`.
        """
        if self._stacker is not None:
            raise ValueError(f"{self.path} stacks {self.frame_stack} frames: use act(), which keeps them")
        obs = self._normalize(self._as_batch(observation))
        return self.model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)


def _model_path(spec: str) -> Path | None:
    """The saved model's ``.zip`` a spec names (a zip, or a folder holding one); None: not a model spec.

    Raises:
        ValueError: a directory without a model.
        FileNotFoundError: a ``.zip`` path that does not exist.
    """
    path = Path(spec)
    if spec in ("expert", "scripted") or not (spec.endswith(".zip") or path.exists()):
        return None
    if path.is_dir():
        candidates = [path / "best_model.zip", path / "model.zip", *sorted(path.glob("*.zip"))]
        found = next((c for c in candidates if c.is_file()), None)
        if found is None:
            raise ValueError(f"no SB3 model (.zip) in the directory {path}")
        path = found
    if not path.is_file():
        raise FileNotFoundError(f"no saved model at {path}")
    return path


def policy_run_config(spec: str) -> tuple[Path | None, dict[str, Any]]:
    """The run ``config.yml`` of a saved-model spec (:func:`model_run_config`); else ``(None, {})``."""
    path = _model_path(spec)
    return model_run_config(path) if path is not None else (None, {})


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
    found = _model_path(spec)
    if found is not None:
        model_zip: Path = found
        residual = model_run_config(model_zip)[1].get("residual") or {}
        if isinstance(residual, Mapping) and residual.get("enabled"):
            # A `--residual` run's model corrects the expert: train.residual.ResidualPolicy runs it.
            def residual_policy() -> Policy:
                from train.residual import ResidualPolicy

                return _checked(ResidualPolicy(model_zip), spec)

            return residual_policy
        return lambda: _checked(SB3PolicyAdapter(model_zip), spec)
    if ":" in spec:
        module_name, _, attr = spec.partition(":")
        factory = getattr(importlib.import_module(module_name), attr, None)
        if factory is None or not callable(factory):
            raise ValueError(f"{spec!r}: {module_name} has no callable {attr!r}")
        return lambda: _checked(factory(), spec)
    raise ValueError(
        f"unknown policy {spec!r}: use 'expert', 'scripted', a saved SB3 model (.zip) or 'module:Class'"
    )


def hexdoor_env_ids() -> list[str]:
    """The registered Gymnasium ids that start with ``HexDoor`` (:mod:`hexdoor_env` registers them)."""
    import gymnasium as gym

    return sorted(env_id for env_id in gym.registry if env_id.startswith("HexDoor"))


def check_env_id(env_id: str) -> str:
    """``env_id`` itself if it is a registered HexDoor env.

    Raises:
        ValueError: any other id (the message lists the registered HexDoor ids).
    """
    known = hexdoor_env_ids()
    if env_id not in known:
        raise ValueError(f"unknown env {env_id!r}; the registered HexDoor envs: {', '.join(known)}")
    return env_id


def resolve_env(
    policy_spec: str, env_id: str | None = None, env_kwargs: Mapping[str, Any] | None = None
) -> tuple[str, dict[str, Any]]:
    """The env a policy is evaluated on, and its keyword arguments.

    A saved model whose training run's ``config.yml`` records ``env_id`` is evaluated on
    that env, with the run's ``env_kwargs`` (less those the harness sets itself: the
    suite's ``scenario_distribution``, ``max_episode_steps``, rendering) under
    ``env_kwargs``.  ``env_id=None`` takes the recorded env, else :data:`DEFAULT_ENV_ID`.

    Raises:
        ValueError: ``env_id`` differs from the recorded env (the message names both), or is
            not a registered HexDoor env.
    """
    config_path, config = policy_run_config(policy_spec)
    recorded = config.get("env_id")
    if env_id is None:
        env_id = str(recorded) if recorded else DEFAULT_ENV_ID
    elif recorded and env_id != recorded:
        raise ValueError(
            f"env {env_id!r} (--env) differs from {recorded!r}, the env the model {policy_spec} was "
            f"trained on ({config_path}); leave --env out to evaluate it on {recorded!r}"
        )
    check_env_id(env_id)
    kwargs: dict[str, Any] = {}
    if recorded:
        saved = config.get("env_kwargs") or {}
        kwargs.update({k: v for k, v in dict(saved).items() if k not in _HARNESS_ENV_KWARGS})
    kwargs.update(env_kwargs or {})
    return env_id, kwargs


def load_policy(spec: str) -> Policy:
    """A fresh policy from a spec.

    Args:
        spec: ``"expert"`` (:class:`policies.expert.ExpertPolicy`), ``"scripted"``
            (:class:`policies.scripted.ScriptedPolicy`), a path to a saved SB3
            model (``.zip``, or a directory holding ``best_model.zip`` or
            ``model.zip``) wrapped in :class:`SB3PolicyAdapter` (a ``--residual``
            run's, per its ``config.yml``: in :class:`train.residual.ResidualPolicy`), or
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
    env_id: str | None = None,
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
        env_kwargs: further ``HexDoorEnv`` keyword arguments (picklable for workers), over a
            saved model's recorded ones (:func:`resolve_env`).
        figures: write the PNG figures.
        env_id: the env to run (see :func:`run_episode`); ``None``: the env a saved model's
            ``config.yml`` records, else :data:`DEFAULT_ENV_ID` (:func:`resolve_env`).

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
        ValueError: bad counts, an unknown suite, policy spec or env, or an env other than
            the one the saved model was trained on (before any episode runs).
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
    env_id, env_kwargs = resolve_env(policy_spec, env_id, env_kwargs)
    if max_steps is None:
        import gymnasium as gym

        max_steps = gym.spec(env_id).max_episode_steps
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
