"""A policy for the backend tests whose worker process dies once, mid-episode (a real SIGKILL)."""

from __future__ import annotations

import os
import signal
from pathlib import Path
from typing import Any

from policies.scripted import ScriptedPolicy


class DieOncePolicy(ScriptedPolicy):
    """The scripted policy, except that on ``seed``'s first try it kills its own process.

    Which episode it is in is known from the step count reaching ``at_step`` while the marker
    file does not exist yet: the first process to get there creates the marker and dies.
    """

    def __init__(self, marker: str, at_step: int = 50, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._marker = Path(marker)
        self._at_step = at_step
        self._steps = 0

    def reset(self) -> None:
        super().reset()
        self._steps = 0

    def act(self, obs: Any) -> Any:
        self._steps += 1
        if self._steps == self._at_step and not self._marker.exists():
            self._marker.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return super().act(obs)


class AlwaysDiePolicy(ScriptedPolicy):
    """The scripted policy that kills its process at ``at_step`` on every try."""

    def __init__(self, at_step: int = 20, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._at_step = at_step
        self._steps = 0

    def reset(self) -> None:
        super().reset()
        self._steps = 0

    def act(self, obs: Any) -> Any:
        self._steps += 1
        if self._steps == self._at_step:
            os.kill(os.getpid(), signal.SIGKILL)
        return super().act(obs)
