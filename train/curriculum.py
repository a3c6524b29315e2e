"""A start-state curriculum for the decision-level handle search (no demonstrations, no expert).

From-scratch PPO on ``HexDoorLocateHandleGuarded-v0`` almost never reaches the turning pose by
chance: it takes a door touch, a back-off of 1-2 cm into the 29 mm door-lever gap, a sweep the
right way and a drop, in that order (in the first 52 training episodes of a plain run: none).
The curriculum starts training episodes nearer the goal and moves them back to the task's own
start as the policy succeeds, a reverse curriculum in the sense of Florensa et al. (2017):

* an *easy* start (:meth:`hexdoor_env.guarded_envs.GuardedMoveEnv.set_easy_start_prob`) has the
  handle 0.2-0.6 m away and begins after the env itself touched the door and backed off into
  the gap;
* the share of the task's own starts begins at ``start_share`` and grows by ``step`` each time
  the training success rate over the last ``window`` episodes reaches ``advance_at``, up to 1.

``staged: true`` runs the reverse curriculum one decision at a time instead, over the env's
``START_STAGES`` (at the neck, in the gap, touched, the task's own start with the handle near,
the task's own start).  At level L a share ``focus`` of the starts is stage L and the rest is
spread evenly over the stages before it (so that what was learned stays in the data); the level
advances when the success over the last ``window`` episodes that started at stage L reaches
``advance_at``.  ``level`` is the first level (a resumed run's).  ``start_share`` and ``step``
are not used then.

``entropy`` > 0 with ``entropy_from`` = L sets PPO's ``ent_coef`` to ``entropy`` from level L on
(before it the run's own ``ent_coef``).  Why: each stage adds one decision at the front of the
search, taken from a state the policy has not been trained on; a policy whose action
distribution has already narrowed may never try the one move that stage needs (a run that
stalled at the task's own start tried no door touch first in 166 starts), and an entropy bonus
from that stage on keeps trying the others while the stages before it stay learned.

Only the training envs get easy starts; evaluations (``EvalCallback``, ``hexdoor eval``) use the
task's own start.  The physics, the observation, the rewards and success never change.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from typing import Any

__all__ = ["CURRICULUM_KEYS", "entropy_at", "parse_curriculum", "stage_probs", "start_curriculum_callback"]

#: Keys of the yml's ``curriculum:`` section, with their defaults.
CURRICULUM_KEYS: dict[str, float] = {
    "start_share": 0.0,
    "step": 0.25,
    "advance_at": 0.7,
    "window": 20,
    "staged": 0.0,
    "focus": 0.6,
    "level": 0.0,
    "entropy": 0.0,
    "entropy_from": 0.0,
}


def parse_curriculum(value: Any) -> dict[str, float] | None:
    """The resolved ``curriculum:`` section (None or False: no curriculum).

    Raises:
        ValueError: an unknown key or a value out of range (named in the message).
    """
    if value is None or value is False:
        return None
    if value is True:
        value = {}
    if not isinstance(value, Mapping):
        raise ValueError(f"curriculum must be a mapping or true, got {value!r}")
    unknown = set(value) - set(CURRICULUM_KEYS)
    if unknown:
        raise ValueError(f"unknown curriculum key(s) {sorted(unknown)}; known: {sorted(CURRICULUM_KEYS)}")
    out = {**CURRICULUM_KEYS, **{k: float(v) for k, v in value.items()}}
    for key in ("start_share", "advance_at", "focus"):
        if not 0.0 <= out[key] <= 1.0:
            raise ValueError(f"curriculum {key}={out[key]!r} must be in [0, 1]")
    if not 0.0 < out["step"] <= 1.0:
        raise ValueError(f"curriculum step={out['step']!r} must be in (0, 1]")
    if out["window"] < 1 or out["window"] != int(out["window"]):
        raise ValueError(f"curriculum window={out['window']!r} must be a whole number >= 1")
    if out["level"] < 0 or out["level"] != int(out["level"]):
        raise ValueError(f"curriculum level={out['level']!r} must be a whole number >= 0")
    if out["entropy"] < 0.0:
        raise ValueError(f"curriculum entropy={out['entropy']!r} must be >= 0")
    if out["entropy_from"] < 0 or out["entropy_from"] != int(out["entropy_from"]):
        raise ValueError(f"curriculum entropy_from={out['entropy_from']!r} must be a whole number >= 0")
    if out["staged"] not in (0.0, 1.0):
        raise ValueError(f"curriculum staged={value.get('staged')!r} must be true or false")
    return out


def stage_probs(level: int, n_stages: int, focus: float) -> list[float]:
    """Start stage probabilities at curriculum ``level``: ``focus`` on it, the rest over the stages before.

    Raises:
        ValueError: ``level`` outside ``[0, n_stages)``.
    """
    if not 0 <= level < n_stages:
        raise ValueError(f"curriculum level {level!r} must be in [0, {n_stages})")
    probs = [0.0] * n_stages
    if level == 0:
        probs[0] = 1.0
        return probs
    probs[level] = focus
    for earlier in range(level):
        probs[earlier] = (1.0 - focus) / level
    return probs


def entropy_at(level: int, settings: Mapping[str, float], own: float) -> float:
    """PPO's ``ent_coef`` at curriculum ``level``: ``entropy`` from ``entropy_from`` on, else ``own``."""
    if settings["entropy"] > 0.0 and level >= int(settings["entropy_from"]):
        return float(settings["entropy"])
    return float(own)


def _set_entropy(model: Any, level: int, settings: Mapping[str, float], own: float | None) -> float | None:
    """Set ``model.ent_coef`` for ``level``; returns the run's own (None: not on-policy; SAC's is its own)."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    if not isinstance(model, OnPolicyAlgorithm):
        return None
    own = float(model.ent_coef) if own is None else own
    model.ent_coef = entropy_at(level, settings, own)
    return own


def start_curriculum_callback(settings: Mapping[str, float], verbose: int = 0) -> Any:
    """A ``BaseCallback`` that runs the curriculum on the training envs (built lazily: SB3 imports torch)."""
    from stable_baselines3.common.callbacks import BaseCallback

    from hexdoor_env.guarded_envs import START_STAGES

    class _Callback(BaseCallback):
        def __init__(self) -> None:
            super().__init__(verbose=verbose)
            self.staged = bool(settings["staged"])
            self.share = float(settings["start_share"])
            self.level = int(settings["level"])  # a resumed run starts where it stopped
            self.step = float(settings["step"])
            self.focus = float(settings["focus"])
            self.advance_at = float(settings["advance_at"])
            self.window = int(settings["window"])
            self.recent: deque[float] = deque(maxlen=self.window)
            # (env step, share of the task's own starts), or (env step, level) when staged
            self.stages: list[tuple[int, float]] = []
            self.own_ent_coef: float | None = None  # the run's ent_coef, before any stage's

        def _apply(self) -> None:
            if self.staged:
                probs = stage_probs(self.level, len(START_STAGES), self.focus)
                self.training_env.env_method("set_start_stage_probs", probs)
                self.stages.append((int(self.num_timesteps), float(self.level)))
                self.own_ent_coef = _set_entropy(self.model, self.level, settings, self.own_ent_coef)
                if self.verbose:
                    name = START_STAGES[self.level]
                    print(f"curriculum: level {self.level} ({name}) at step {self.num_timesteps}")
                return
            self.training_env.env_method("set_easy_start_prob", 1.0 - self.share)
            self.stages.append((int(self.num_timesteps), self.share))
            self.logger.record("curriculum/own_start_share", self.share)
            if self.verbose:
                print(f"curriculum: own starts {self.share:.2f} at step {self.num_timesteps}")

        def _on_training_start(self) -> None:
            self._apply()

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", ()):
                if "episode" not in info:
                    continue
                # An episode ended (Monitor): staged, only those that started at the current level.
                if not self.staged or int(info.get("start_stage", -1)) == self.level:
                    self.recent.append(float(bool(info.get("is_success", False))))
            full = len(self.recent) == self.window
            rate = sum(self.recent) / self.window if full else 0.0
            if self.staged:
                if self.level < len(START_STAGES) - 1 and full and rate >= self.advance_at:
                    self.level += 1
                    self.recent.clear()
                    self._apply()
                self.logger.record("curriculum/level", self.level)
                if self.own_ent_coef is not None:
                    self.logger.record(
                        "curriculum/ent_coef", entropy_at(self.level, settings, self.own_ent_coef)
                    )
                return True
            if self.share < 1.0 and full and rate >= self.advance_at:
                self.share = min(1.0, self.share + self.step)
                self.recent.clear()
                self._apply()
            self.logger.record("curriculum/own_start_share", self.share)
            return True

    return _Callback()
