"""The per-step infos of a demonstration dataset: a fixed set of keys Minari can store.

Minari stores infos only if every step has the same keys, types and shapes, so
:class:`DemoInfoProjection` reduces each info to a fixed set (:func:`info_keys`):

* ``is_success``, ``correct_outcome`` (bool);
* ``termination`` (int): :data:`TERMINATION_CODES` (0: the episode goes on, or was truncated;
  -1: a reason not in the table);
* ``expert_phase`` (int): :data:`PHASE_CODES`, the phases of :mod:`policies.expert` (-1: any
  other, e.g. a learned policy's ``"learned"``).  ``infos["expert_phase"][k + 1]`` is the
  phase in which the policy chose ``actions[k]`` (the phase the harness reports for that
  step); ``infos["expert_phase"][0]`` is the phase it started in (after the warm start);
* ``sim_time`` (s), ``door_angle`` (rad), ``peak_tool_force`` (N, episode so far),
  ``step_peak_tool_force`` (N, this step), all float;
* the env's ``reward_*`` terms (float; their sum is the reward), which differ by env.

Infos have one row more than actions: row 0 is the reset's.  The tables are also in the
dataset's metadata (``storage.metadata["hexdoor"]``) and description.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym

__all__ = [
    "COMMON_INFO_KEYS",
    "PHASE_CODES",
    "TERMINATION_CODES",
    "UNKNOWN_CODE",
    "DemoInfoProjection",
    "info_keys",
    "phase_code",
    "termination_code",
]

#: ``info["termination"]`` -> the recorded integer (``None``: not terminated).  Fixed: a new
#: reason gets a new number at the end, the others keep theirs.
TERMINATION_CODES: Mapping[str | None, int] = {
    None: 0,
    "success": 1,
    "force_limit": 2,
    "fall": 3,
    "sim_unstable": 4,
    "blocked": 5,
    "estimate_off": 6,  # HexDoorLocateDoor-v0: a touch left the door estimate more than 2 deg off
}
#: The expert's phase (``policies.expert.PHASES``) -> the recorded integer.  Fixed like the above.
PHASE_CODES: Mapping[str, int] = {
    "locate_door": 0,
    "align": 1,
    "locate_handle": 2,
    "open_door": 3,
    "walk_through": 4,
    "done": 5,
    "stopped": 6,
    "pull_door": 7,
}
UNKNOWN_CODE = -1
#: Info keys every env has (the env's ``reward_*`` terms follow them).
COMMON_INFO_KEYS = (
    "is_success",
    "correct_outcome",
    "termination",
    "expert_phase",
    "sim_time",
    "door_angle",
    "peak_tool_force",
    "step_peak_tool_force",
)


def termination_code(reason: Any) -> int:
    """The :data:`TERMINATION_CODES` number of ``info["termination"]`` (-1: not in the table)."""
    return TERMINATION_CODES.get(None if reason is None else str(reason), UNKNOWN_CODE)


def phase_code(phase: Any) -> int:
    """The :data:`PHASE_CODES` number of a policy phase (-1: not an expert phase)."""
    return PHASE_CODES.get(str(phase), UNKNOWN_CODE)


def info_keys(reward_keys: Sequence[str]) -> tuple[str, ...]:
    """The recorded info keys: :data:`COMMON_INFO_KEYS`, then the env's reward terms (sorted)."""
    return (*COMMON_INFO_KEYS, *sorted(reward_keys))


class DemoInfoProjection(gym.Wrapper[Any, Any, Any, Any]):
    """Reduce each info to the fixed keys of :func:`info_keys` (what Minari can store).

    Args:
        env: the env (its full info is read, the projection returned).
        phase_fn: the policy's current phase (recorded as ``expert_phase``).
        after_reset: called with the first observation right after the inner ``reset``
            (where the policy is reset and warm-started), before the reset info is projected.
        spec: the spec to report (the DataCollector stores it as the dataset's ``env_spec``).
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        phase_fn: Callable[[], Any],
        *,
        after_reset: Callable[[Any], None] | None = None,
        spec: Any = None,
    ) -> None:
        super().__init__(env)
        self._phase_fn = phase_fn
        self._after_reset = after_reset
        self._demo_spec = spec
        self.reward_keys: tuple[str, ...] | None = None

    @property
    def spec(self) -> Any:  # type: ignore[override]
        """The spec given to the constructor (else the env's)."""
        return self._demo_spec if self._demo_spec is not None else self.env.spec

    def project(self, info: Mapping[str, Any]) -> dict[str, Any]:
        """The recorded subset of ``info``; raises ``KeyError`` where a key is missing."""
        if self.reward_keys is None:
            self.reward_keys = tuple(sorted(k for k in info if k.startswith("reward_")))
        out: dict[str, Any] = {
            "is_success": bool(info["is_success"]),
            "correct_outcome": bool(info["correct_outcome"]),
            "termination": termination_code(info["termination"]),
            "expert_phase": phase_code(_phase_of(self._phase_fn())),
            "sim_time": float(info["sim_time"]),
            "door_angle": float(info["door_angle"]),
            "peak_tool_force": float(info["peak_tool_force"]),
            "step_peak_tool_force": float(info["step_peak_tool_force"]),
        }
        for key in self.reward_keys:
            out[key] = float(info[key])
        return out

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the env, run ``after_reset``, return the projected info."""
        obs, info = self.env.reset(**kwargs)
        if self._after_reset is not None:
            self._after_reset(obs)
        return obs, self.project(info)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step the env; return its info projected."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self.project(info)


def _phase_of(phase: Any) -> str:
    phase = getattr(phase, "value", phase)
    return "unknown" if phase is None else str(phase)
