"""A policy for the backend tests whose worker process dies once, mid-episode (a real SIGKILL)."""

from __future__ import annotations

import os
import signal
from pathlib import Path
from typing import Any

from policies.scripted import ScriptedPolicy


class DieOncePolicy(ScriptedPolicy):
    """The scripted policy, except that on its first try it kills its own process at ``at_step``.

    The first process to get there creates the ``marker`` file and dies; every later try (the
    marker exists) runs on as the scripted policy. Without a marker it dies on every try.
    """

    def __init__(self, marker: str | None = None, at_step: int = 50, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._marker = None if marker is None else Path(marker)
        self._at_step = at_step
        self._steps = 0

    def reset(self) -> None:
        super().reset()
        self._steps = 0

    def act(self, obs: Any) -> Any:
        self._steps += 1
        if self._steps == self._at_step and (self._marker is None or not self._marker.exists()):
            if self._marker is not None:
                self._marker.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return super().act(obs)


def AlwaysDiePolicy(at_step: int = 20, **kwargs: Any) -> DieOncePolicy:
    """The scripted policy that kills its process at ``at_step`` on every try."""
    return DieOncePolicy(None, at_step, **kwargs)
