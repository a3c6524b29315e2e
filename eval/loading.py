"""Policy specs: check one, load a fresh policy from it, and choose the env it is evaluated on.

A spec is ``"expert"``, ``"scripted"``, a ``"module:attribute"`` factory, or a saved
Stable-Baselines3 model (``.zip``, or a folder holding one; :class:`eval.sb3_adapter.SB3PolicyAdapter`).
A saved model's training run folder (``config.yml``, train/trainer.py) decides the env it is
evaluated on (:func:`resolve_env`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from numpy.typing import NDArray

import hexdoor_env  # noqa: F401  (registers the HexDoor envs, selects headless rendering)
from eval.sb3_adapter import SB3PolicyAdapter, model_run_config

#: The env :func:`eval.harness.evaluate` runs unless told otherwise.
DEFAULT_ENV_ID = "HexDoor-v0"
#: ``env_kwargs`` of a run's config.yml that the harness sets itself (suite, horizon, rendering).
#: ``horizon_steps`` is the decision-level envs' training cut of simulated time (90 s in the yml):
#: an evaluation runs the registered horizon, as the expert's does.
_HARNESS_ENV_KWARGS = frozenset(
    {
        "scenario_distribution",
        "max_episode_steps",
        "horizon_steps",
        "render_mode",
        "width",
        "height",
        "shadows",
    }
)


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


def resolve_policy(spec: str, policy_kwargs: Mapping[str, Any] | None = None) -> Callable[[], Policy]:
    """Check a policy spec and return a factory of fresh policies for it (see :func:`load_policy`).

    ``policy_kwargs`` are keyword arguments of a ``"module:attribute"`` spec's class or factory
    (``hexdoor eval --policy-kwargs``); other specs take none.

    Cheap and free of side effects: it imports the named module (not torch) and finds a
    saved model's file, but builds no policy, so :func:`eval.harness.evaluate` can reject a bad spec
    before it starts any episode.

    Raises:
        ValueError: an unknown spec or a directory without a model.
        FileNotFoundError: a ``.zip`` path that does not exist.
        ImportError: the expert (or the named module) cannot be imported.
    """
    kwargs = dict(policy_kwargs or {})
    if kwargs and (":" not in spec or _model_path(spec) is not None):
        raise ValueError(
            f"policy keyword arguments {sorted(kwargs)} apply to a 'module:attribute' policy, not {spec!r}"
        )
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
        return lambda: _checked(factory(**kwargs), spec)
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
    suite's ``scenario_distribution``, ``max_episode_steps``, the decision-level envs'
    training horizon ``horizon_steps``, rendering) under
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


def load_policy(spec: str, policy_kwargs: Mapping[str, Any] | None = None) -> Policy:
    """A fresh policy from a spec (``policy_kwargs``: see :func:`resolve_policy`).

    Args:
        spec: ``"expert"`` (:class:`policies.expert.ExpertPolicy`), ``"scripted"``
            (:class:`policies.scripted.ScriptedPolicy`), a path to a saved SB3
            model (``.zip``, or a directory holding ``best_model.zip`` or
            ``model.zip``) wrapped in :class:`SB3PolicyAdapter` (a ``--residual``
            run's, per its ``config.yml``: in :class:`train.residual.ResidualPolicy`), or
            ``"package.module:attribute"`` where the attribute is a class or a
            factory returning a policy, called with ``policy_kwargs``.
        policy_kwargs: keyword arguments of a ``"module:attribute"`` spec (none for the others).

    Raises:
        ValueError: an unknown spec, or an object without the policy interface.
        FileNotFoundError: a ``.zip`` path that does not exist.
        ImportError: the expert (or the named module) cannot be imported.
    """
    return resolve_policy(spec, policy_kwargs)()


def _checked(policy: Any, spec: str) -> Policy:
    missing = [name for name in ("phase", "stop_requested", "reset", "act") if not hasattr(policy, name)]
    if missing:
        raise ValueError(f"policy {spec!r} ({type(policy).__name__}) lacks {missing}")
    return policy
