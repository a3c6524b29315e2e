"""Train a Stable-Baselines3 agent on a hexdoor env, rl-baselines3-zoo style.

Hyperparameters come from ``train/hyperparams/<algo>.yml``, keyed by env id
(:func:`load_hyperparams`); each run writes into ``logs/<algo>/<env>_<n>/``
(:func:`next_run_dir`)::

    config.yml            resolved hyperparameters and run settings
    command.txt           the command line
    best_model.zip        best evaluation so far (success rate, then mean reward) ...
    vecnormalize.pkl      ... and its VecNormalize statistics (eval/harness.py picks them up)
    final/model.zip       the model at the end of training ...
    final/vecnormalize.pkl  ... and its statistics
    checkpoints/rl_model_<N>_steps.zip (+ rl_model_vecnormalize_<N>_steps.pkl, replay buffer)
    eval/evaluations.npz  EvalCallback's log (timesteps, rewards, lengths, successes)
    monitor/*.monitor.csv per-episode reward, length and is_success of each worker
    progress.csv          SB3's training log (TensorBoard event files too, if tensorboard is installed)

The best model and its statistics are saved together, so a policy is never paired
with statistics from a different moment of training.  One more evaluation runs at the
end of training when the last one was earlier, so ``best_model.zip`` always exists.

The algorithms are :data:`ALGOS`: PPO, SAC and sb3-contrib's RecurrentPPO
(``recurrent_ppo``, an LSTM policy: the memory of where the tool has already searched).
``frame_stack: K`` (``--frame-stack``) feeds any of them the last K observations through
``VecFrameStack``, outside ``VecNormalize`` (:func:`_frame_stacked` says why); the
harness rebuilds the same stack from ``config.yml``.

``init`` (``--init MODEL``) starts a new run from a saved model's policy weights and its
VecNormalize statistics, e.g. a behaviour-cloned model of :mod:`train.bc`; ``critic_warmup``
(``--critic-warmup STEPS``) keeps its actor frozen while the critic fits (:mod:`train.finetune`).
"""

from __future__ import annotations

import ast
import importlib.util
import math
import platform
import re
import shlex
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

from train.curriculum import start_curriculum_callback, parse_curriculum

__all__ = [
    "ALGOS",
    "HYPERPARAMS_DIR",
    "TrainConfig",
    "TrainResult",
    "linear_schedule",
    "load_hyperparams",
    "make_env",
    "next_run_dir",
    "train",
]

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
ALGOS = ("ppo", "sac", "recurrent_ppo")  # recurrent_ppo: sb3-contrib's RecurrentPPO (MlpLstmPolicy)
#: Keys of a yml entry that are not arguments of the algorithm.
_RUN_KEYS = (
    "n_timesteps",
    "policy",
    "n_envs",
    "normalize",
    "env_kwargs",
    "max_episode_steps",
    "residual",
    "frame_stack",
    "curriculum",
)
_RESIDUAL_KEYS = ("scale", "observe_expert_action")


# ---------------------------------------------------------------------------
# Hyperparameters
# ---------------------------------------------------------------------------
def linear_schedule(initial: float) -> Callable[[float], float]:
    """``progress_remaining -> progress_remaining * initial`` (zoo's ``lin_<value>``)."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


def load_hyperparams(
    algo: str,
    env_id: str,
    overrides: Mapping[str, Any] | None = None,
    *,
    residual: bool = False,
    folder: Path = HYPERPARAMS_DIR,
) -> dict[str, Any]:
    """The yml entry of ``env_id`` for ``algo``, with the residual section and overrides applied.

    Args:
        algo: one of :data:`ALGOS` (``"ppo"``, ``"sac"``, ``"recurrent_ppo"``).
        env_id: the entry's key (a registered env id).
        overrides: values that replace the entry's (``--hyperparams key=value``).
        residual: merge the entry's ``residual:`` section (its keys other than ``scale`` and
            ``observe_expert_action`` override the entry).
        folder: where ``<algo>.yml`` lives.

    Returns:
        The entry as plain data (strings such as ``policy_kwargs`` not yet evaluated).

    Raises:
        ValueError: an unknown algorithm or env id (the message lists the known ones).
    """
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; known: {list(ALGOS)}")
    path = folder / f"{algo}.yml"
    table = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    if env_id not in table:
        known = [k for k in table if k != "default"]
        raise ValueError(f"{path} has no entry for {env_id!r}; known: {known}")
    entry = dict(table[env_id])
    section = dict(entry.pop("residual", None) or {})
    if residual:
        entry.update({k: v for k, v in section.items() if k not in _RESIDUAL_KEYS})
        entry["residual"] = {k: section[k] for k in _RESIDUAL_KEYS if k in section}
    entry.update(dict(overrides or {}))
    return entry


def _parse_policy_kwargs(value: Any) -> dict[str, Any]:
    """``policy_kwargs`` from the yml: a mapping or a zoo-style ``"dict(...)"`` string."""
    import torch

    if value is None:
        return {}
    if isinstance(value, str):
        # Zoo convention: a Python expression; only dict(), lists, numbers and torch.nn are in scope.
        namespace = {"dict": dict, "nn": torch.nn, "__builtins__": {}}
        value = eval(value, namespace)  # the user's own config file
    if not isinstance(value, Mapping):
        raise ValueError(f"policy_kwargs must be a mapping or a 'dict(...)' string, got {value!r}")
    out = dict(value)
    act = out.get("activation_fn")
    if isinstance(act, str):
        out["activation_fn"] = getattr(torch.nn, act.split(".")[-1])
    return out


def _parse_normalize(value: Any) -> dict[str, Any] | None:
    """VecNormalize kwargs from ``normalize`` (bool, mapping or a zoo-style dict string); None: off."""
    if isinstance(value, str):
        value = ast.literal_eval(value)
    if value is None or value is False:
        return None
    if value is True:
        return {"norm_obs": True, "norm_reward": True}
    if isinstance(value, Mapping):
        return dict(value)
    raise ValueError(f"normalize must be a bool or a mapping, got {value!r}")


def _algo_kwargs(entry: Mapping[str, Any]) -> dict[str, Any]:
    """Arguments for the algorithm's constructor from a resolved entry."""
    kwargs = {k: v for k, v in entry.items() if k not in _RUN_KEYS}
    for key in ("learning_rate", "clip_range"):
        value = kwargs.get(key)
        if isinstance(value, str) and value.startswith("lin_"):
            kwargs[key] = linear_schedule(float(value[4:]))
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = _parse_policy_kwargs(kwargs["policy_kwargs"])
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    return kwargs


def _parse_value(text: str) -> Any:
    """A ``key=value`` value: YAML scalars (numbers, bools, lists, mappings) or the plain string.

    A number Python reads as a float is a float, also where YAML 1.1 would keep a string
    (``5e-5`` without a dot).
    """
    try:
        parsed = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if isinstance(parsed, str):
        try:
            return float(parsed)
        except ValueError:
            return parsed
    return parsed


def parse_assignments(items: Sequence[str] | None) -> dict[str, Any]:
    """``["a=1", "b=lin_3e-4"]`` -> ``{"a": 1, "b": "lin_3e-4"}``.

    Raises:
        ValueError: an item without ``=``.
    """
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"expected key=value, got {item!r}")
        out[key.strip()] = _parse_value(value.strip())
    return out


# ---------------------------------------------------------------------------
# Runs and environments
# ---------------------------------------------------------------------------
def next_run_dir(log_folder: Path, algo: str, env_id: str) -> Path:
    """``<log_folder>/<algo>/<env_id>_<n>`` with ``n`` one more than the largest existing (from 1)."""
    parent = Path(log_folder) / algo
    pattern = re.compile(rf"^{re.escape(env_id)}_(\d+)$")
    taken = [int(m.group(1)) for p in parent.glob(f"{env_id}_*") if (m := pattern.match(p.name))]
    n = max(taken, default=0) + 1
    while True:
        path = parent / f"{env_id}_{n}"
        try:
            path.mkdir(parents=True, exist_ok=False)  # atomic claim: two runs never share a folder
            return path
        except FileExistsError:
            n += 1


def _register_envs() -> None:
    import hexdoor_env  # noqa: F401  (registers HexDoor-v0)
    from hexdoor_env.phase_envs import register_phase_envs

    register_phase_envs()


def make_env(
    env_id: str,
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    max_episode_steps: int | None = None,
    residual: Mapping[str, Any] | None = None,
    monitor_file: str | None = None,
) -> Callable[[], gym.Env[Any, Any]]:
    """A picklable factory of one wrapped env (for DummyVecEnv / SubprocVecEnv workers).

    The env is ``gym.make(env_id, **env_kwargs)`` (the phase envs are registered in the
    worker), optionally inside :class:`train.residual.ResidualExpertWrapper`, inside a
    ``Monitor`` that records ``is_success``.
    """
    kwargs = dict(env_kwargs or {})
    residual_kwargs = dict(residual) if residual is not None else None

    def thunk() -> gym.Env[Any, Any]:
        from stable_baselines3.common.monitor import Monitor

        _register_envs()
        env: gym.Env[Any, Any] = gym.make(env_id, max_episode_steps=max_episode_steps, **kwargs)
        if residual_kwargs is not None:
            from train.residual import ResidualExpertWrapper

            env = ResidualExpertWrapper(env, **residual_kwargs)
        # The decision-level envs' curriculum marks easy starts; the monitor keeps them apart.
        guarded = hasattr(env.unwrapped, "set_easy_start_prob")
        marks = ("easy_start", "start_stage", "easy_reversal", "easy_spiral")
        keys = ("is_success", *marks) if guarded else ("is_success",)
        return Monitor(env, filename=monitor_file, info_keywords=keys)

    return thunk


@dataclass
class TrainConfig:
    """Everything one ``hexdoor train`` run needs (the CLI's arguments)."""

    algo: str
    env_id: str
    timesteps: int | None = None  # None: the yml's n_timesteps
    seed: int = 0
    n_envs: int | None = None  # None: the yml's n_envs
    residual: bool = False
    residual_scale: float | None = None  # None: the yml's residual.scale
    log_folder: Path = Path("logs")
    eval_freq: int = 25_000  # env steps between evaluations (<= 0: only at the end)
    eval_episodes: int = 5
    save_freq: int = 50_000  # env steps between checkpoints (<= 0: none)
    save_replay_buffer: bool = False
    resume: Path | None = None
    # --init: a new run from a saved model's policy weights and VecNormalize statistics (train/finetune.py)
    init: Path | None = None
    critic_warmup: int = 0  # with init: env steps of updates with the actor frozen (0: plain fine-tune)
    init_std: float | None = None  # with init: the action std to start from (None: the model's own)
    hyperparams: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    max_episode_steps: int | None = None  # None: as registered (or the yml's)
    # VecFrameStack of this many observations (1: none); None: the resumed run's, else the yml's, else 1
    frame_stack: int | None = None
    vec_env: str = "auto"  # "auto" (subproc when n_envs > 1), "dummy", "subproc"
    device: str = "cpu"
    threads: int = 1
    progress: bool = True
    verbose: int = 0
    command: list[str] | None = None
    # The run folder itself (created; it must not exist yet) instead of <log_folder>/<algo>/<env_id>_<n>:
    # train/tune.py's trial folders.
    run_dir: Path | None = None
    # More SB3 callbacks for learn() (train/tune.py's reports to Ray Tune); not recorded in config.yml.
    callbacks: list[Any] = field(default_factory=list)


@dataclass
class TrainResult:
    """What a run produced and how fast it went."""

    run_dir: Path
    model_path: Path
    best_model_path: Path | None
    timesteps: int  # env steps of this run
    total_timesteps: int  # including those of a resumed model
    wall_s: float  # learn() wall time
    eval_wall_s: float  # of which in evaluations
    n_envs: int
    tensorboard: bool

    @property
    def steps_per_s(self) -> float:
        """Env steps per second of wall time, evaluations included."""
        return self.timesteps / self.wall_s if self.wall_s > 0 else math.nan

    @property
    def train_steps_per_s(self) -> float:
        """Env steps per second of wall time outside the evaluations (the training throughput)."""
        wall = self.wall_s - self.eval_wall_s
        return self.timesteps / wall if wall > 0 else math.nan


# ---------------------------------------------------------------------------
# Callbacks
# ---------------------------------------------------------------------------
def _callbacks() -> tuple[type, type]:
    """The callback classes (built lazily: stable_baselines3 imports torch)."""
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

    class TqdmCallback(BaseCallback):
        """A plain tqdm bar over env steps (SB3's bar needs ``rich``, not a project dependency)."""

        def __init__(self, total: int) -> None:
            super().__init__()
            self.total = total
            self.bar: Any = None

        def _on_training_start(self) -> None:
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, unit="step", dynamic_ncols=True, file=sys.stderr)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    class SuccessEvalCallback(EvalCallback):
        """EvalCallback that keeps the best model by success rate (then mean reward).

        The model and its VecNormalize statistics are saved together into ``best_dir``;
        ``eval_wall_s`` accumulates the time spent evaluating.  An evaluation also runs at
        the end of training if the last one was earlier.
        """

        def __init__(self, eval_env: Any, best_dir: Path, **kwargs: Any) -> None:
            super().__init__(eval_env, best_model_save_path=None, **kwargs)
            self.best_dir = best_dir
            self.best_key: tuple[float, float] = (-math.inf, -math.inf)
            self.best_success_rate: float | None = None
            self.eval_wall_s = 0.0
            self._last_eval_step = -1

        def _evaluate_now(self) -> None:
            start = time.perf_counter()
            saved_freq, saved_calls = self.eval_freq, self.n_calls
            self.eval_freq, self.n_calls = 1, 0  # make the parent evaluate on this call
            try:
                super()._on_step()
            finally:
                self.eval_freq, self.n_calls = saved_freq, saved_calls
            self.eval_wall_s += time.perf_counter() - start
            self._last_eval_step = self.num_timesteps
            success = float(np.mean(self._is_success_buffer)) if self._is_success_buffer else -1.0
            key = (success, float(self.last_mean_reward))
            if key > self.best_key:
                self.best_key = key
                self.best_success_rate = success if success >= 0.0 else None
                self.best_dir.mkdir(parents=True, exist_ok=True)
                self.model.save(self.best_dir / "best_model.zip")
                vecnorm = self.model.get_vec_normalize_env()
                if vecnorm is not None:
                    vecnorm.save(str(self.best_dir / "vecnormalize.pkl"))
                if self.verbose >= 1:
                    print(f"new best: success {success:.2f}, mean reward {self.last_mean_reward:.2f}")

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self._evaluate_now()
            return True

        def _on_training_end(self) -> None:
            if self._last_eval_step != self.num_timesteps:
                self._evaluate_now()

    return TqdmCallback, SuccessEvalCallback


# ---------------------------------------------------------------------------
# Resume helpers
# ---------------------------------------------------------------------------
def _resolve_resume(path: Path) -> Path:
    """A model zip from ``--resume``: the zip itself, or a run folder's newest checkpoint / final model."""
    path = Path(path)
    if path.is_file():
        return path
    if path.is_dir():
        ckpts = sorted(
            (path / "checkpoints").glob("rl_model_*_steps.zip"),
            key=lambda p: int(re.findall(r"_(\d+)_steps", p.name)[-1]),
        )
        for candidate in (*reversed(ckpts), path / "final" / "model.zip", path / "best_model.zip"):
            if candidate.is_file():
                return candidate
        raise FileNotFoundError(f"no checkpoint or model in {path}")
    raise FileNotFoundError(f"--resume {path}: no such file or folder")


def _companion(model_zip: Path, kind: str) -> Path | None:
    """The VecNormalize (``kind="vecnormalize"``) or replay buffer file saved with a model."""
    m = re.match(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps\.zip$", model_zip.name)
    candidates = []
    if m:
        candidates.append(model_zip.with_name(f"{m['prefix']}_{kind}_{m['steps']}_steps.pkl"))
    candidates.append(model_zip.with_name(f"{kind}.pkl"))
    return next((c for c in candidates if c.is_file()), None)


# ---------------------------------------------------------------------------
# Training
# ---------------------------------------------------------------------------
def _versions() -> dict[str, str | None]:
    from hexdoor_env.versions import package_versions  # imported late, as hexdoor_env is above

    # The keys as this file's config.yml has always written them (module names, not distributions).
    return {
        "python": platform.python_version(),
        **{name.replace("-", "_"): version for name, version in package_versions().items()},
    }


def _plain(value: Any) -> Any:
    """YAML-safe copy (tuples as lists, paths and other objects as strings)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, str):
        return str(value)  # str subclasses (torch's version) are not YAML-safe
    if value is None or isinstance(value, bool | int | float):
        return value
    if isinstance(value, np.generic):
        return value.item()
    return str(value)


@dataclass
class _Plan:
    """A :class:`TrainConfig` resolved against the yml: what the run will actually use."""

    entry: dict[str, Any]
    n_envs: int
    timesteps: int
    normalize: dict[str, Any] | None
    algo_kwargs: dict[str, Any]
    env_kwargs: dict[str, Any]
    max_episode_steps: int | None
    residual: dict[str, Any] | None
    resume: Path | None
    frame_stack: int = 1
    init: Path | None = None  # --init's model zip
    curriculum: dict[str, float] | None = None  # train/curriculum.py settings (the yml's curriculum:)


def _frame_stack(config: TrainConfig, entry: Mapping[str, Any], resume: Path | None) -> int:
    """``--frame-stack``, else the resumed run's (its model expects it), else the yml's, else 1."""
    value: Any = config.frame_stack
    if value is None and resume is not None:
        from eval.harness import model_run_config

        value = model_run_config(resume)[1].get("frame_stack")
    if value is None:
        value = entry.get("frame_stack")
    k = int(value or 1)
    if k < 1:
        raise ValueError(f"frame_stack={k} must be >= 1")
    return k


def _plan(config: TrainConfig) -> _Plan:
    _register_envs()
    if config.env_id not in gym.registry:
        raise ValueError(f"unknown env id {config.env_id!r}")
    if config.vec_env not in ("auto", "dummy", "subproc"):
        raise ValueError(f"vec_env={config.vec_env!r} must be auto, dummy or subproc")
    entry = load_hyperparams(config.algo, config.env_id, config.hyperparams, residual=config.residual)
    if config.algo == "recurrent_ppo" and importlib.util.find_spec("sb3_contrib") is None:
        raise ValueError("--algo recurrent_ppo needs sb3-contrib (pip install sb3-contrib; the learn extra)")
    n_envs = int(config.n_envs or entry.get("n_envs", 1))
    timesteps = int(config.timesteps or entry.get("n_timesteps", 0))
    if n_envs < 1 or timesteps < 1:
        raise ValueError(f"need n_envs >= 1 and timesteps >= 1 (got {n_envs}, {timesteps})")
    residual: dict[str, Any] | None = None
    if config.residual:
        from train.residual import DEFAULT_SCALE

        section = dict(entry.get("residual") or {})
        residual = {"scale": DEFAULT_SCALE, "observe_expert_action": True, **section}
        if config.residual_scale is not None:
            residual["scale"] = float(config.residual_scale)
    max_steps = config.max_episode_steps or entry.get("max_episode_steps")
    resume = _resolve_resume(config.resume) if config.resume is not None else None
    frame_stack = _frame_stack(config, entry, resume)
    if config.residual and (config.algo == "recurrent_ppo" or frame_stack > 1):
        # train.residual.ResidualPolicy, which runs residual models, feeds one frame, no LSTM state.
        raise ValueError(
            "--residual takes a feed-forward model on single frames: not with recurrent_ppo or --frame-stack"
        )
    return _Plan(
        entry=entry,
        n_envs=n_envs,
        timesteps=timesteps,
        normalize=_parse_normalize(entry.get("normalize", False)),
        algo_kwargs=_algo_kwargs(entry),
        env_kwargs={**dict(entry.get("env_kwargs") or {}), **config.env_kwargs},
        max_episode_steps=int(max_steps) if max_steps else None,
        residual=residual,
        resume=resume,
        frame_stack=frame_stack,
        init=_finetune().resolve_init(config)
        if config.init is not None or config.critic_warmup or config.init_std is not None
        else None,
        curriculum=parse_curriculum(entry.get("curriculum")),
    )


def _write_run_files(run_dir: Path, config: TrainConfig, plan: _Plan, tb_note: str) -> None:
    resolved = {
        "algo": config.algo,
        "env_id": config.env_id,
        "seed": config.seed,
        "n_timesteps": plan.timesteps,
        "n_envs": plan.n_envs,
        "policy": plan.entry.get("policy", "MlpPolicy"),
        "normalize": plan.normalize,
        "hyperparams": {k: v for k, v in plan.entry.items() if k not in _RUN_KEYS},
        "env_kwargs": plan.env_kwargs,
        "max_episode_steps": plan.max_episode_steps,
        "frame_stack": plan.frame_stack,  # VecFrameStack outside VecNormalize (see _build_envs)
        "curriculum": plan.curriculum,
        "residual": {"enabled": True, **plan.residual} if plan.residual else None,
        "resumed_from": str(plan.resume) if plan.resume else None,
        "init": {"model": str(plan.init), "critic_warmup": config.critic_warmup, "std": config.init_std}
        if plan.init
        else None,
        "eval": {"freq": config.eval_freq, "episodes": config.eval_episodes},
        "checkpoints": {"freq": config.save_freq, "replay_buffer": config.save_replay_buffer},
        "vec_env": config.vec_env,
        "device": config.device,
        "threads": config.threads,
        "tensorboard": tb_note,
        "versions": _versions(),
    }
    (run_dir / "config.yml").write_text(yaml.safe_dump(_plain(resolved), sort_keys=False), encoding="utf-8")
    command = config.command if config.command is not None else sys.argv
    (run_dir / "command.txt").write_text(shlex.join(command) + "\n", encoding="utf-8")


def _frame_stacked(venv: Any, n_stack: int) -> Any:
    """``VecFrameStack(venv, n_stack)``, or ``venv`` itself for ``n_stack == 1``.

    It goes outside VecNormalize (as in rl-baselines3-zoo): VecNormalize sees and keeps the
    statistics of single observations, so ``vecnormalize.pkl`` has the env's own shape
    whatever ``frame_stack``, a resumed run loads it onto the raw VecEnv, and the harness
    normalises each observation once and then stacks it (eval/harness.py).  The zeros that
    pad the stack after a reset are then the running mean, never counted as samples.
    """
    if n_stack <= 1:
        return venv
    from stable_baselines3.common.vec_env import VecFrameStack

    return VecFrameStack(venv, n_stack)


def _build_envs(run_dir: Path, config: TrainConfig, plan: _Plan) -> tuple[Any, Any]:
    """Training and evaluation VecEnvs: VecNormalize where the yml says so, then VecFrameStack.

    Both get the same wrappers in the same order, which EvalCallback's statistics sync needs.
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

    def vec(n: int, first_rank: int, prefix: str) -> VecEnv:
        fns = [
            make_env(
                config.env_id,
                env_kwargs=plan.env_kwargs,
                max_episode_steps=plan.max_episode_steps,
                residual=plan.residual,
                monitor_file=str(run_dir / "monitor" / f"{prefix}{first_rank + i}"),
            )
            for i in range(n)
        ]
        use_subproc = config.vec_env == "subproc" or (config.vec_env == "auto" and n > 1)
        venv: VecEnv = SubprocVecEnv(fns) if use_subproc else DummyVecEnv(fns)
        venv.seed(config.seed + first_rank)
        return venv

    train_env: VecEnv = vec(plan.n_envs, 0, "train_")
    eval_env: VecEnv = vec(1, 10_000, "eval_")
    k = plan.frame_stack
    if plan.normalize is None:
        return _frame_stacked(train_env, k), _frame_stacked(eval_env, k)
    kwargs = dict(plan.normalize)
    if kwargs.get("norm_reward", True) and "gamma" in plan.algo_kwargs:
        kwargs.setdefault("gamma", plan.algo_kwargs["gamma"])
    source = plan.resume or plan.init  # --init carries its model's statistics over too
    stats = _companion(source, "vecnormalize") if source else None
    if stats is not None:
        train_env = VecNormalize.load(str(stats), train_env)
        train_env.training = True
    else:
        if source is not None:
            print(f"note: no VecNormalize statistics next to {source}: fresh ones", file=sys.stderr)
        train_env = VecNormalize(train_env, **kwargs)
    # Evaluation uses the training statistics (EvalCallback syncs them) and raw rewards.
    norm_obs = kwargs.get("norm_obs", True)
    eval_env = VecNormalize(eval_env, training=False, norm_obs=norm_obs, norm_reward=False)
    return _frame_stacked(train_env, k), _frame_stacked(eval_env, k)


def _finetune() -> Any:
    """:mod:`train.finetune` (``--init``, ``--critic-warmup``), imported when used."""
    import train.finetune

    return train.finetune


def _algo_class(algo: str) -> Any:
    """The SB3 (or sb3-contrib) class of ``algo``."""
    if algo == "recurrent_ppo":
        from sb3_contrib import RecurrentPPO

        return RecurrentPPO
    from stable_baselines3 import PPO, SAC

    return PPO if algo == "ppo" else SAC


def _build_model(config: TrainConfig, plan: _Plan, train_env: Any) -> Any:
    algo_cls = _algo_class(config.algo)
    if plan.resume is None:
        policy: Any = plan.entry.get("policy", "MlpPolicy")
        algo_kwargs = dict(plan.algo_kwargs)
        from train.mirror import MIRROR_POLICY, install

        if policy == MIRROR_POLICY:  # train/mirror.py: the env's mirror spec, symmetric statistics
            if config.algo != "ppo":
                raise ValueError(f"policy: mirror is a PPO policy, not one for {config.algo}")
            policy, algo_kwargs["policy_kwargs"] = install(train_env, algo_kwargs.get("policy_kwargs"))
        model = algo_cls(
            policy,
            train_env,
            seed=config.seed,
            device=config.device,
            verbose=config.verbose,
            **algo_kwargs,
        )
        if plan.init is not None:  # its policy weights into the fresh algorithm (train/finetune.py)
            _finetune().load_init_weights(model, plan.init, config.env_id)
            if config.init_std is not None:
                _finetune().set_action_std(model, config.init_std)
        return model
    # The saved model keeps its own hyperparameters (as zoo's --trained-agent).
    model = algo_cls.load(str(plan.resume), env=train_env, device=config.device)
    buffer = _companion(plan.resume, "replay_buffer")
    if buffer is not None and hasattr(model, "load_replay_buffer"):
        model.load_replay_buffer(str(buffer))
    return model


def train(config: TrainConfig) -> TrainResult:
    """Run one training job; see the module docstring for what it writes.

    Raises:
        ValueError: a bad algorithm, env id, hyperparameter or setting.
        FileNotFoundError: ``resume`` points at nothing.
    """
    import torch
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.utils import set_random_seed

    plan = _plan(config)
    torch.set_num_threads(max(1, config.threads))
    set_random_seed(config.seed)
    if config.run_dir is not None:
        run_dir = Path(config.run_dir)
        run_dir.mkdir(parents=True, exist_ok=False)
    else:
        run_dir = next_run_dir(config.log_folder, config.algo, config.env_id)
    (run_dir / "monitor").mkdir()
    tensorboard = importlib.util.find_spec("tensorboard") is not None
    tb_note = (
        "TensorBoard event files in the run folder"
        if tensorboard
        else "tensorboard is not installed: no TensorBoard logs (pip install -e '.[tensorboard]')"
    )
    _write_run_files(run_dir, config, plan, tb_note)
    if not tensorboard:
        print(f"note: {tb_note}", file=sys.stderr)
    train_env, eval_env = _build_envs(run_dir, config, plan)
    try:
        model = _build_model(config, plan, train_env)
        formats = ["csv"] + (["stdout"] if config.verbose else []) + (["tensorboard"] if tensorboard else [])
        model.set_logger(configure(str(run_dir), formats))
        tqdm_cls, eval_cls = _callbacks()
        n_envs = plan.n_envs
        eval_cb = eval_cls(
            eval_env,
            best_dir=run_dir,
            n_eval_episodes=config.eval_episodes,
            eval_freq=max(config.eval_freq // n_envs, 1) if config.eval_freq > 0 else 0,
            log_path=str(run_dir / "eval"),
            deterministic=True,
            verbose=config.verbose,
        )
        callbacks: list[Any] = [eval_cb, *config.callbacks]
        if config.critic_warmup > 0:
            callbacks.append(_finetune().CriticWarmupCallback(config.critic_warmup))
        if plan.curriculum is not None:
            callbacks.append(start_curriculum_callback(plan.curriculum, verbose=config.verbose))
        if config.save_freq > 0:
            callbacks.append(
                CheckpointCallback(
                    save_freq=max(config.save_freq // n_envs, 1),
                    save_path=str(run_dir / "checkpoints"),
                    name_prefix="rl_model",
                    save_vecnormalize=plan.normalize is not None,
                    save_replay_buffer=config.save_replay_buffer and config.algo == "sac",
                )
            )
        if config.progress:
            callbacks.append(tqdm_cls(plan.timesteps))
        start_steps = int(model.num_timesteps)
        start = time.perf_counter()
        model.learn(
            total_timesteps=plan.timesteps, callback=callbacks, reset_num_timesteps=plan.resume is None
        )
        wall = time.perf_counter() - start
        final_dir = run_dir / "final"
        final_dir.mkdir(exist_ok=True)
        model.save(final_dir / "model.zip")
        vecnorm = model.get_vec_normalize_env()
        if vecnorm is not None:
            vecnorm.save(str(final_dir / "vecnormalize.pkl"))
    finally:
        train_env.close()
        eval_env.close()
    best = run_dir / "best_model.zip"
    return TrainResult(
        run_dir=run_dir,
        model_path=final_dir / "model.zip",
        best_model_path=best if best.is_file() else None,
        timesteps=int(model.num_timesteps) - start_steps,
        total_timesteps=int(model.num_timesteps),
        wall_s=wall,
        eval_wall_s=float(eval_cb.eval_wall_s),
        n_envs=n_envs,
        tensorboard=tensorboard,
    )
