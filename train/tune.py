"""``hexdoor tune``: search the hyperparameters of ``hexdoor train`` with Ray Tune, Optuna and ASHA.

Examples::

    hexdoor tune --algo ppo --env HexDoorLocateHandleGuarded-v0 --samples 16 --budget 9216
    hexdoor tune --algo ppo --env HexDoorLocateHandle-v0 --samples 8 --budget 200000 \
        --address 10.0.0.5:6379 --max-concurrent 4 --seed 100
    python -m train.tune --algo ppo --env HexDoorLocateHandle-v0 --samples 2 --budget 64 \
        --hyperparams n_steps=32 batch_size=32 --max-episode-steps 16 --eval-episodes 1

The search space is ``train/hyperparams/<algo>_search.yml`` (or ``--search-space FILE``), keyed by
env id with a ``default`` entry, each parameter one of ``{loguniform: [lo, hi]}``,
``{uniform: [lo, hi]}``, ``{choice: [...]}`` or ``{randint: [lo, hi]}`` (:func:`load_search_space`).

Each trial is an ordinary :func:`train.trainer.train` run, in-process in its Ray worker: the
env's yml entry with the sampled values (and ``--hyperparams``) as overrides, ``--budget`` env
steps, ``--n-envs`` envs (default 1, a DummyVecEnv on one CPU: Ray gives each trial that many
CPUs), seed ``--seed`` + the trial's index, one evaluation at the end.  An SB3 callback reports
the training success rate (SB3's ``rollout/success_rate``: the last 100 training episodes) to
Tune every twentieth of the budget; Optuna's TPE sampler proposes the values, and ASHA
(time: env steps) stops the trials that fall behind at 10 % and 30 % of the budget.

Everything goes into ``<log-folder>/tune/<env_id>_<n>/``::

    trial_<k>/          trial k's run folder (as hexdoor train writes it; `hexdoor eval --policy`
                        loads the completed ones; a trial ASHA stopped has no model)
    best/               a copy of the best completed trial's run folder
    tune_results.json   every trial: index, seed, values, status, success rate (last and best
                        reported), return, env steps, wall time, the `hexdoor train` command
                        that reruns it alone (the same seed and values: the same run)
    tune_results.md     the trials as a table, best first
    ray/                Ray Tune's own experiment folder
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import shlex
import shutil
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from eval.report import fmt_short
from train.trainer import ALGOS, HYPERPARAMS_DIR, load_hyperparams, parse_assignments

__all__ = [
    "SEARCH_KINDS",
    "TuneJob",
    "allowed_params",
    "build_parser",
    "load_search_space",
    "main",
    "prepare",
    "run_tune",
]

#: The distributions of a search-space entry and the Ray Tune function of each.
SEARCH_KINDS = ("loguniform", "uniform", "choice", "randint")
#: The key under which the trial's index rides in its Tune config (train/tune.py's searcher adds it).
TRIAL_KEY = "trial"
#: Constructor arguments of the algorithm that are not hyperparameters.
_NOT_HYPERPARAMS = frozenset(
    {"self", "policy", "env", "seed", "device", "verbose", "tensorboard_log", "_init_setup_model"}
)
#: Entry keys that a search may not set (the budget, the trial's CPUs, the env's arguments).
_FIXED_KEYS = {"n_timesteps": "--budget", "n_envs": "--n-envs", "env_kwargs": "--env-kwargs"}
_FORMAT = "{param: {loguniform: [lo, hi]} | {uniform: [lo, hi]} | {choice: [...]} | {randint: [lo, hi]}}"


# ---------------------------------------------------------------------------
# The search space
# ---------------------------------------------------------------------------
def allowed_params(algo: str, env_id: str) -> list[str]:
    """What a search space may set: the env's yml keys and the algorithm's constructor arguments.

    Less ``n_timesteps`` (``--budget``), ``n_envs`` (``--n-envs``) and ``env_kwargs``.
    """
    from train.trainer import _algo_class

    entry = load_hyperparams(algo, env_id)
    ctor = set(inspect.signature(_algo_class(algo).__init__).parameters) - _NOT_HYPERPARAMS
    return sorted((set(entry) | ctor) - set(_FIXED_KEYS))


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _format_value(value: Any) -> str:
    """A value as ``--hyperparams key=VALUE`` writes it (:func:`parse_assignments` reads it back)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _check_bounds(kind: str, args: Any, label: str) -> list[Any]:
    if not isinstance(args, list) or len(args) != 2 or not all(_is_number(a) for a in args):
        raise ValueError(f"{label}: {kind} takes [lo, hi] (two numbers), got {args!r}")
    lo, hi = args
    if kind == "randint" and not all(isinstance(a, int) for a in args):
        raise ValueError(f"{label}: randint takes two integers [lo, hi), got {args!r}")
    if not lo < hi:
        raise ValueError(f"{label}: {kind} needs lo < hi, got {args!r}")
    if kind == "loguniform" and lo <= 0:
        raise ValueError(f"{label}: loguniform needs 0 < lo, got {args!r}")
    return [lo, hi]


def _check_spec(name: str, spec: Any, where: str) -> dict[str, list[Any]]:
    """One parameter's ``{kind: args}``, checked; see :func:`load_search_space`."""
    label = f"{where}: {name}"
    if not isinstance(spec, Mapping) or len(spec) != 1:
        raise ValueError(f"{label} must be one of {_FORMAT}, got {spec!r}")
    ((kind, args),) = spec.items()
    if kind not in SEARCH_KINDS:
        raise ValueError(f"{label}: unknown distribution {kind!r}; allowed: {', '.join(SEARCH_KINDS)}")
    if kind != "choice":
        return {kind: _check_bounds(kind, args, label)}
    if not isinstance(args, list) or not args:
        raise ValueError(f"{label}: choice takes a non-empty list of values, got {args!r}")
    for value in args:
        scalar = value is None or isinstance(value, bool | int | float | str)
        if not scalar or parse_assignments([f"x={_format_value(value)}"])["x"] != value:
            raise ValueError(
                f"{label}: choice value {value!r} is not a number, string, boolean or null that "
                "`--hyperparams` reads back as itself"
            )
    return {kind: list(args)}


def load_search_space(
    algo: str, env_id: str, path: Path | None = None
) -> tuple[dict[str, dict[str, list[Any]]], Path, str]:
    """The checked search space of ``env_id``: ``({param: {kind: args}}, file, entry key)``.

    The file (default ``train/hyperparams/<algo>_search.yml``) maps env ids, and ``default``
    for the others, to ``{param: {loguniform: [lo, hi]} | {uniform: [lo, hi]} | {choice: [...]}
    | {randint: [lo, hi]}}`` (randint: ``lo <= value < hi``); each param is one of
    :func:`allowed_params`.

    Raises:
        ValueError: an unknown algorithm, a missing or malformed file, no entry for ``env_id``
            and no ``default``, an unknown distribution or parameter, bad bounds (each message
            names the value and what is allowed).
    """
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; known: {', '.join(ALGOS)}")
    path = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}_search.yml"
    if not path.is_file():
        raise ValueError(f"no search space {path}: write one ({_FORMAT}) or give --search-space FILE")
    try:
        table = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise ValueError(f"{path} is not valid YAML: {exc}") from None
    if not isinstance(table, Mapping):
        raise ValueError(f"{path} must map env ids (and 'default') to search spaces")
    key = env_id if env_id in table else "default" if "default" in table else None
    if key is None:
        raise ValueError(f"{path} has no entry for {env_id!r} and no 'default'; entries: {sorted(table)}")
    entry = table[key]
    where = f"{path} [{key}]"
    if not isinstance(entry, Mapping) or not entry:
        raise ValueError(f"{where} must be a non-empty mapping {_FORMAT}")
    allowed = allowed_params(algo, env_id)
    unknown = [name for name in entry if name not in allowed]
    if unknown:
        fixed = ", ".join(f"{k} is {v}" for k, v in _FIXED_KEYS.items())
        raise ValueError(
            f"{where}: unknown hyperparameter(s) {unknown}: neither in the {algo}.yml entry of {env_id} "
            f"nor an argument of the algorithm ({fixed}); allowed: {', '.join(allowed)}"
        )
    return {str(name): _check_spec(str(name), spec, where) for name, spec in entry.items()}, path, key


def _tune_space(space: Mapping[str, Mapping[str, list[Any]]]) -> dict[str, Any]:
    """Ray Tune's domains of a checked search space."""
    from ray import tune

    makers = {
        "loguniform": tune.loguniform,
        "uniform": tune.uniform,
        "randint": tune.randint,
        "choice": lambda *values: tune.choice(list(values)),
    }
    out: dict[str, Any] = {}
    for name, spec in space.items():
        ((kind, args),) = spec.items()
        out[name] = makers[kind](*args)
    return out


# ---------------------------------------------------------------------------
# The job
# ---------------------------------------------------------------------------
@dataclass
class TuneJob:
    """A checked ``hexdoor tune`` invocation (:func:`prepare`)."""

    algo: str
    env_id: str
    samples: int
    budget: int
    space: dict[str, dict[str, list[Any]]]
    space_file: Path
    space_entry: str
    seed: int = 0
    n_envs: int = 1
    hyperparams: dict[str, Any] = field(default_factory=dict)
    hyperparam_args: list[str] = field(default_factory=list)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    env_kwarg_args: list[str] = field(default_factory=list)
    max_episode_steps: int | None = None
    eval_episodes: int = 5
    log_folder: Path = Path("logs")
    address: str | None = None
    num_cpus: int | None = None
    max_concurrent: int | None = None
    time_budget_s: float | None = None
    grace_period: int = 1
    reduction_factor: float = 3.0
    verbose: int = 1
    command: list[str] = field(default_factory=list)

    @property
    def report_every(self) -> int:
        """Env steps between two reports to Tune (a twentieth of the budget)."""
        return max(1, self.budget // 20)

    def rerun_command(self, seed: int, sampled: Mapping[str, Any]) -> list[str]:
        """The ``hexdoor train`` command that reruns one trial alone (the same seed and values)."""
        cmd = ["hexdoor", "train", "--algo", self.algo, "--env", self.env_id, "--timesteps", str(self.budget)]
        cmd += ["--seed", str(seed), "--n-envs", str(self.n_envs), "--eval-freq", "0"]
        cmd += ["--eval-episodes", str(self.eval_episodes), "--save-freq", "0"]
        if self.max_episode_steps is not None:
            cmd += ["--max-episode-steps", str(self.max_episode_steps)]
        cmd += ["--log-folder", str(self.log_folder)]
        cmd += [
            "--hyperparams",
            *self.hyperparam_args,
            *(f"{k}={_format_value(v)}" for k, v in sampled.items()),
        ]
        if self.env_kwarg_args:
            cmd += ["--env-kwargs", *self.env_kwarg_args]
        return cmd


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``hexdoor tune``."""
    p = argparse.ArgumentParser(
        prog="hexdoor tune",
        description="Search hexdoor train's hyperparameters with Ray Tune (Optuna's TPE, ASHA stopping).",
    )
    p.add_argument("--algo", required=True, help=f"algorithm: {', '.join(ALGOS)} (needs <algo>_search.yml)")
    p.add_argument("--env", required=True, help="env id, e.g. HexDoorLocateHandleGuarded-v0")
    p.add_argument("--samples", type=int, required=True, help="trials (sampled configurations)")
    p.add_argument("--budget", type=int, required=True, help="env steps per trial (--timesteps)")
    p.add_argument("--address", default=None, help="a Ray cluster's HOST:PORT (default: a local Ray)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of a local Ray (default: all)")
    p.add_argument(
        "--search-space", type=Path, default=None, help="search-space YAML (default: <algo>_search.yml)"
    )
    p.add_argument("--max-concurrent", type=int, default=None, help="trials at once (default: as CPUs allow)")
    p.add_argument("--time-budget", type=float, default=None, metavar="S", help="no new trials after S s")
    p.add_argument("--seed", type=int, default=0, help="trial k's seed: S + k (default 0)")
    p.add_argument("--n-envs", type=int, default=1, help="envs (and Ray CPUs) per trial (default: 1)")
    p.add_argument("--log-folder", type=Path, default=Path("logs"), help="root of the run folders")
    p.add_argument("--hyperparams", nargs="*", default=[], metavar="KEY=VALUE", help="fixed yml overrides")
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE", help="gym.make keyword args")
    p.add_argument("--max-episode-steps", type=int, default=None, help="horizon (default: the yml's)")
    p.add_argument("--eval-episodes", type=int, default=5, help="episodes of each trial's final evaluation")
    p.add_argument(
        "--grace-period", type=int, default=None, help="ASHA's first rung in env steps (default: budget / 10)"
    )
    p.add_argument("--reduction-factor", type=float, default=3.0, help="ASHA's reduction factor (default 3)")
    p.add_argument("-v", "--verbose", type=int, default=1, help="Ray Tune's verbosity (0-3, default 1)")
    return p


def _check_counts(args: argparse.Namespace) -> None:
    for name in ("samples", "budget", "n_envs", "eval_episodes"):
        value = getattr(args, name)
        if value < 1:
            raise ValueError(f"--{name.replace('_', '-')} {value}: must be >= 1")
    for name in ("max_concurrent", "num_cpus", "grace_period", "max_episode_steps"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise ValueError(f"--{name.replace('_', '-')} {value}: must be >= 1")
    if args.reduction_factor <= 1:
        raise ValueError(f"--reduction-factor {args.reduction_factor}: must be > 1")
    if args.address not in (None, "local") and args.num_cpus is not None:
        raise ValueError("--num-cpus sizes a local Ray; a cluster at --address has its own CPUs")


def prepare(args: argparse.Namespace, argv: Sequence[str] = ()) -> TuneJob:
    """Check everything before any work starts: the algorithm, env, search space, counts, address.

    Raises:
        ValueError: a bad value (the message names it and what is allowed).
        ValueError: no Ray cluster at ``--address``.
    """
    from eval.ray_backend import check_address, require
    from train.trainer import TrainConfig, _plan

    require("ray", "optuna")
    _check_counts(args)
    if args.address is not None:
        check_address(args.address)
    space, space_file, entry_key = load_search_space(args.algo, args.env, args.search_space)
    hyperparams = parse_assignments(args.hyperparams)
    both = sorted(set(hyperparams) & set(space))
    if both:
        raise ValueError(f"{both} are both searched ({space_file}) and fixed by --hyperparams: choose one")
    env_kwargs = parse_assignments(args.env_kwargs)
    # The trainer's own checks (env id, yml entry, settings) on the fixed part of the trials.
    _plan(
        TrainConfig(
            algo=args.algo,
            env_id=args.env,
            timesteps=args.budget,
            n_envs=args.n_envs,
            hyperparams=hyperparams,
            env_kwargs=env_kwargs,
            max_episode_steps=args.max_episode_steps,
        )
    )
    return TuneJob(
        algo=args.algo,
        env_id=args.env,
        samples=args.samples,
        budget=args.budget,
        space=space,
        space_file=space_file,
        space_entry=entry_key,
        seed=args.seed,
        n_envs=args.n_envs,
        hyperparams=hyperparams,
        hyperparam_args=list(args.hyperparams),
        env_kwargs=env_kwargs,
        env_kwarg_args=list(args.env_kwargs),
        max_episode_steps=args.max_episode_steps,
        eval_episodes=args.eval_episodes,
        log_folder=args.log_folder,
        address=args.address,
        num_cpus=args.num_cpus,
        max_concurrent=args.max_concurrent,
        time_budget_s=args.time_budget,
        grace_period=args.grace_period or max(1, args.budget // 10),
        reduction_factor=args.reduction_factor,
        verbose=args.verbose,
        command=["hexdoor", "tune", *argv],
    )


# ---------------------------------------------------------------------------
# A trial (runs in a Ray worker)
# ---------------------------------------------------------------------------
def _report_callback(budget: int, every: int, start: float) -> Any:
    """An SB3 callback that reports the training success rate to Tune every ``every`` env steps.

    It stops reporting before ``budget`` env steps: the trial's last report comes after the run
    has saved its models (ASHA stops a trial that reports the budget at once).
    """
    from ray import tune
    from stable_baselines3.common.callbacks import BaseCallback

    class TuneReportCallback(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.episodes = 0
            self.last_report = 0

        def _on_step(self) -> bool:
            self.episodes += int(np.sum(self.locals.get("dones", 0)))
            steps = self.num_timesteps
            if steps - self.last_report >= every and steps < budget:
                self.last_report = steps
                tune.report(_training_metrics(self.model, self.episodes, start))
            return True

    return TuneReportCallback()


def _training_metrics(model: Any, episodes: int, start: float) -> dict[str, Any]:
    """What a trial reports to Tune: success rate, return, env steps, episodes, wall time.

    The success rate and return are SB3's ``rollout/success_rate`` and ``rollout/ep_rew_mean``
    (its last 100 training episodes); before the first episode, 0 and absent.
    """
    successes = list(model.ep_success_buffer or ())
    infos = list(model.ep_info_buffer or ())
    out: dict[str, Any] = {
        "success_rate": float(np.mean(successes)) if successes else 0.0,
        "env_steps": int(model.num_timesteps),
        "episodes": int(episodes),
        "wall_s": time.perf_counter() - start,
    }
    if infos:
        out["ep_rew_mean"] = float(np.mean([info["r"] for info in infos]))
    return out


def _plain(value: Any) -> Any:
    return value.item() if isinstance(value, np.generic) else value


def _run_trial(config: dict[str, Any], job: TuneJob, tune_dir: str) -> None:
    """Tune's function trainable: one ``hexdoor train`` run with the sampled values."""
    from ray import tune

    from train.trainer import TrainConfig, train

    start = time.perf_counter()
    index = int(config[TRIAL_KEY])
    sampled = {k: _plain(v) for k, v in config.items() if k != TRIAL_KEY}
    seed = job.seed + index
    callback = _report_callback(job.budget, job.report_every, start)
    result = train(
        TrainConfig(
            algo=job.algo,
            env_id=job.env_id,
            timesteps=job.budget,
            seed=seed,
            n_envs=job.n_envs,
            eval_freq=0,
            eval_episodes=job.eval_episodes,
            save_freq=0,
            hyperparams={**job.hyperparams, **sampled},
            env_kwargs=dict(job.env_kwargs),
            max_episode_steps=job.max_episode_steps,
            progress=False,
            command=job.rerun_command(seed, sampled),
            run_dir=Path(tune_dir) / f"trial_{index}",
            callbacks=[callback],
        )
    )
    metrics = _training_metrics(callback.model, callback.episodes, start)
    tune.report({**metrics, "finished": True, "run_dir": str(result.run_dir)})


def _indexed_optuna_search(seed: int) -> Any:
    """Optuna's TPE search through Ray Tune, numbering the trials it proposes (0, 1, ...)."""
    from ray.tune.search.optuna import OptunaSearch

    class IndexedOptunaSearch(OptunaSearch):
        """Adds the trial's index to each configuration (its seed and folder derive from it)."""

        def __init__(self, **kwargs: Any) -> None:
            super().__init__(**kwargs)
            self._next_index = 0

        def suggest(self, trial_id: str) -> dict[str, Any] | None:
            config = super().suggest(trial_id)
            if isinstance(config, dict):
                config = {**config, TRIAL_KEY: self._next_index}
                self._next_index += 1
            return config

    return IndexedOptunaSearch(seed=seed)


def _ray_dirname(trial: Any) -> str:
    """Short Ray trial folder names (the default one lists every value)."""
    return f"{trial.trainable_name}_{trial.trial_id}"


# ---------------------------------------------------------------------------
# Running and writing the results
# ---------------------------------------------------------------------------
def _fit(job: TuneJob, tune_dir: Path) -> Any:
    """Run the trials; Tune's ResultGrid."""
    from ray import tune
    from ray.tune.schedulers import ASHAScheduler

    trainable = tune.with_resources(
        tune.with_parameters(_run_trial, job=job, tune_dir=str(tune_dir)), {"cpu": job.n_envs}
    )
    scheduler = ASHAScheduler(
        time_attr="env_steps",
        max_t=job.budget,
        grace_period=min(job.grace_period, job.budget),
        reduction_factor=job.reduction_factor,
    )
    tuner = tune.Tuner(
        trainable,
        param_space=_tune_space(job.space),
        tune_config=tune.TuneConfig(
            metric="success_rate",
            mode="max",
            search_alg=_indexed_optuna_search(job.seed),
            scheduler=scheduler,
            num_samples=job.samples,
            max_concurrent_trials=job.max_concurrent,
            time_budget_s=job.time_budget_s,
            trial_dirname_creator=_ray_dirname,
        ),
        run_config=tune.RunConfig(storage_path=str(tune_dir), name="ray", verbose=job.verbose),
    )
    return tuner.fit()


def _finite(value: Any) -> float | None:
    return float(value) if _is_number(value) else None


def _trial_record(result: Any, job: TuneJob, tune_dir: Path) -> dict[str, Any]:
    """One trial of Tune's ResultGrid as tune_results.json lists it."""
    config = dict(result.config or {})
    index = int(config.pop(TRIAL_KEY, -1))
    sampled = {k: _plain(v) for k, v in config.items()}
    metrics = dict(result.metrics or {})
    frame = result.metrics_dataframe
    reported = frame["success_rate"] if frame is not None and "success_rate" in frame else []
    seed = job.seed + index
    if result.error is not None:
        status = "error"
    elif metrics.get("finished"):
        status = "completed"
    else:
        status = "stopped early"
    return {
        "trial": index,
        "seed": seed,
        "hyperparams": sampled,
        "status": status,
        "success_rate": _finite(metrics.get("success_rate")),
        "best_success_rate": _finite(max(reported)) if len(reported) else None,
        "ep_rew_mean": _finite(metrics.get("ep_rew_mean")),
        "env_steps": int(metrics.get("env_steps", 0)),
        "episodes": int(metrics.get("episodes", 0)),
        "wall_s": _finite(metrics.get("wall_s", metrics.get("time_total_s"))),
        "run_dir": str(tune_dir / f"trial_{index}"),
        "command": shlex.join(job.rerun_command(seed, sampled)),
        "error": str(result.error).strip().splitlines()[-1] if result.error is not None else None,
    }


def _rank_key(record: Mapping[str, Any]) -> tuple[float, float, float, int]:
    """Best first: completed, then the success rate, the return, the earlier trial."""
    return (
        -float(record["status"] == "completed"),
        -(record["success_rate"] if record["success_rate"] is not None else -1.0),
        -(record["ep_rew_mean"] if record["ep_rew_mean"] is not None else -math.inf),
        int(record["trial"]),
    )


def _markdown(job: TuneJob, trials: Sequence[Mapping[str, Any]], best: Mapping[str, Any] | None) -> str:
    """tune_results.md: the trials best first."""
    names = list(job.space)
    head = "rank,trial,status,success rate,best reported,return,env steps,wall s,seed".split(",")
    lines = [
        f"# hexdoor tune: {job.algo} on {job.env_id}",
        "",
        f"`{shlex.join(job.command)}`",
        "",
        f"{len(trials)} trials of {job.budget} env steps; search space {job.space_file} [{job.space_entry}]; "
        "Optuna (TPE) with ASHA on the training success rate (SB3's rollout/success_rate).",
        "",
        "| " + " | ".join(head + names) + " |",
        "|" + "---|" * (len(head) + len(names)),
    ]
    for rank, t in enumerate(trials, 1):
        cells = [rank, t["trial"], t["status"], t["success_rate"], t["best_success_rate"], t["ep_rew_mean"]]
        cells += [t["env_steps"], t["wall_s"], t["seed"], *(t["hyperparams"].get(n) for n in names)]
        lines.append("| " + " | ".join(fmt_short(c) for c in cells) + " |")
    lines.append("")
    if best is not None:
        lines += [f"Best: trial {best['trial']}, copied to `best/`. Rerun it alone:", ""]
        lines.append(f"    {best['command']}")
    else:
        lines.append("No trial completed: no best run.")
    return "\n".join(lines) + "\n"


def _write_results(
    job: TuneJob, tune_dir: Path, trials: list[dict[str, Any]], wall_s: float
) -> dict[str, Any] | None:
    """Copy the best completed trial to ``best/``; write tune_results.json and .md; the best's record."""
    trials.sort(key=_rank_key)
    best = trials[0] if trials and trials[0]["status"] == "completed" else None
    if best is not None:
        shutil.copytree(best["run_dir"], tune_dir / "best")
    summary = {
        "algo": job.algo,
        "env_id": job.env_id,
        "command": shlex.join(job.command),
        "samples": job.samples,
        "budget": job.budget,
        "seed": job.seed,
        "n_envs": job.n_envs,
        "search_space_file": str(job.space_file),
        "search_space_entry": job.space_entry,
        "search_space": job.space,
        "fixed_hyperparams": job.hyperparams,
        "env_kwargs": job.env_kwargs,
        "metric": "success_rate: SB3's rollout/success_rate (the last 100 training episodes), max",
        "search_alg": f"OptunaSearch (TPE), seed {job.seed}",
        "scheduler": {
            "name": "ASHAScheduler",
            "time_attr": "env_steps",
            "max_t": job.budget,
            "grace_period": min(job.grace_period, job.budget),
            "reduction_factor": job.reduction_factor,
        },
        "wall_s": wall_s,
        "best": {"trial": best["trial"], "run_dir": best["run_dir"], "copy": str(tune_dir / "best")}
        if best is not None
        else None,
        "trials": sorted(trials, key=lambda t: int(t["trial"])),
    }
    (tune_dir / "tune_results.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    (tune_dir / "tune_results.md").write_text(_markdown(job, trials, best), encoding="utf-8")
    return best


def run_tune(job: TuneJob) -> Path:
    """Run a checked job (:func:`prepare`) on Ray; returns ``<log-folder>/tune/<env_id>_<n>``.

    Raises:
        ValueError: no Ray cluster at ``job.address``.
    """
    from eval.ray_backend import connect
    from train.trainer import next_run_dir

    with connect(job.address, job.num_cpus):
        tune_dir = next_run_dir(job.log_folder, "tune", job.env_id).resolve()
        (tune_dir / "command.txt").write_text(shlex.join(job.command) + "\n", encoding="utf-8")
        start = time.perf_counter()
        results = _fit(job, tune_dir)
        trials = [_trial_record(result, job, tune_dir) for result in results]
    wall = time.perf_counter() - start
    best = _write_results(job, tune_dir, trials, wall)
    print(f"tune folder     {tune_dir}")
    print(f"results         {tune_dir / 'tune_results.md'} (and .json)")
    if best is None:
        print("best            - (no trial completed)")
    else:
        rate = fmt_short(best["success_rate"])
        print(f"best            trial {best['trial']}: success rate {rate}, copied to {tune_dir / 'best'}")
        print(f"rerun it with   {best['command']}")
    return tune_dir


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``hexdoor tune`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit status.

    0: at least one trial completed; 1: none did; 2: bad input or no Ray cluster at ``--address``.
    """
    args_list = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(args_list)
    try:
        job = prepare(args, args_list)
        tune_dir = run_tune(job)
    except (ValueError, RuntimeError, ImportError) as exc:
        print(f"hexdoor tune: {exc}", file=sys.stderr)
        return 2
    trials = json.loads((tune_dir / "tune_results.json").read_text(encoding="utf-8"))["trials"]
    return 0 if any(t["status"] == "completed" for t in trials) else 1


if __name__ == "__main__":
    sys.exit(main())
