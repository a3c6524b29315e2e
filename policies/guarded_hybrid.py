r"""The hybrid full task: the expert opens the door, a decision-level searcher finds the handle.

:class:`GuardedHybridPolicy` is the expert (:class:`~policies.expert.ExpertPolicy`) on
``HexDoor-v0`` with its handle search (Fig. 4, step 4) replaced by a searcher trained on
``HexDoorLocateHandleGuarded-v0``: a saved SB3 model (the run folder or its ``.zip``), or the
scripted guarded search (``model="scripted"``, :func:`policies.guarded_search.handle_search_compact`)
as a check of the hand-over itself.  The expert locates the door and aligns to it (Eqs 8-15);
then, in its ``locate_handle`` phase:

* the searcher's moves run through the same :class:`~hexdoor_env.guarded_moves.GuardedMoveController`
  as in training, in the *search frame*: the door frame the expert estimated (its ``door_rot``)
  at the body's pose where the phase begins, which is the phase env's odometry at its start;
* the searcher sees the same decision-level observation as in training
  (:class:`~hexdoor_env.guarded_moves.SearchMemory`; the 6-float tared wrench of
  ``base_observation=False``), with the expert's tare (bias and pulse threshold);
* the hand-over is a sensor-only rule: a *down* move that ends on a pulse, after a sideways
  pulse (the lever's neck) that came after a *forward* pulse (the door face).  Those three
  contacts are the expert's E', F and G of Eq. (17): the body positions at the pulses give the
  handle's estimate as the expert computes it (:meth:`ExpertPolicy._handle_found`), and the
  expert turns the handle, opens the door and walks through.  No ground truth is read.
* a drop that landed within :data:`LEVER_OFFSET_MIN` of the neck (along the lever, from the
  neck's pulse F to the drop's G) is taken again where the expert drops,
  ``ExpertParams.lever_backoff`` from the neck: the rod lifts 2 cm, slides along the lever and
  drops until a pulse, and that pulse is G.  The training env's turning pose accepts the rod
  anywhere on the lever from 22 mm off the handle axis, but the expert's turn (Eq. 18) from
  beside the neck meets its end-stop force before the lever moves (measured: ``docs/learning.md``,
  *The full task with a learned handle search*).

The searcher gets at most the registered 60 decisions and the expert's phase timeout; then the
episode ends ``handle_not_found`` as the expert's own search would.

Use it through the harness::

    hexdoor eval --policy policies.guarded_hybrid:GuardedHybridPolicy \
        --policy-kwargs model=models/NAME --suite paper --episodes 40 --out out/hybrid
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexdoor_env.door_env import OBSERVATION_SLICES
from hexdoor_env.guarded_envs import (
    DIRECTION_NAMES,
    DIRECTIONS,
    GUARDED_LOCATE_HANDLE_ID,
    MAX_DECISIONS,
    SEARCH_BOXES,
    SPEEDS,
    GuardedMoveEnv,
    decode_action,
)
from hexdoor_env.guarded_moves import (
    ARRIVE_TOLERANCE,
    GuardedMove,
    GuardedMoveController,
    MoveResult,
    SearchMemory,
    allowed_distance,
)
from policies.expert import ExpertPolicy
from policies.expert_motion import SafeStop, Script

__all__ = ["GuardedHybridPolicy", "searcher_settings"]

FloatArray = NDArray[np.float64]

_LATERAL = ("right", "left")

#: m, the least distance along the lever from the neck's pulse (F) to the drop's (G) that the
#: expert turns from; closer drops are taken again at ``ExpertParams.lever_backoff`` (module
#: docstring).  The expert's own search drops at 50 mm; the scripted searcher 48 mm.
LEVER_OFFSET_MIN = 0.035
#: m, how far the rod lifts off the lever before it slides along it.
_LIFT = 0.02


def searcher_settings(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The guarded env's settings a searcher was trained with: its defaults, then ``env_kwargs``."""
    params = inspect.signature(GuardedMoveEnv.__init__).parameters
    defaults = {k: v.default for k, v in params.items() if v.default is not inspect.Parameter.empty}
    return {**defaults, **env_kwargs}


class GuardedHybridPolicy(ExpertPolicy):
    """The expert with a decision-level handle search (see the module docstring).

    Args:
        model: a saved model trained on ``HexDoorLocateHandleGuarded-v0`` with
            ``base_observation=False`` (run folder or ``.zip``), or ``"scripted"``.
        **expert_kwargs: as :class:`~policies.expert.ExpertPolicy`.

    Raises:
        ValueError: a model trained on another env, or with the 49-float base observation.
    """

    def __init__(self, model: str = "scripted", **expert_kwargs: Any) -> None:
        self.model_spec = str(model)
        if self.model_spec == "scripted":
            from policies.guarded_search import handle_search_compact

            self.searcher: Any = handle_search_compact()
            trained: dict[str, Any] = {"base_observation": False}
        else:
            from eval.loading import load_policy, policy_run_config

            _, config = policy_run_config(self.model_spec)
            env_id = config.get("env_id")
            if env_id != GUARDED_LOCATE_HANDLE_ID:
                raise ValueError(
                    f"model {self.model_spec!r} was trained on {env_id!r}; the hybrid needs a model "
                    f"of {GUARDED_LOCATE_HANDLE_ID!r} (its run folder's config.yml says which)"
                )
            trained = dict(config.get("env_kwargs") or {})
            self.searcher = load_policy(str(Path(self.model_spec)))
        self.settings = searcher_settings(trained)
        if self.settings["base_observation"]:
            raise ValueError(
                f"model {self.model_spec!r} observes the 49-float 50 Hz observation "
                "(base_observation=True); the hybrid runs searchers trained with base_observation=False"
            )
        box = self.settings["search_box"]
        self.search_box = SEARCH_BOXES["locate_handle"] if box == "default" else box
        super().__init__(**expert_kwargs)

    def _locate_handle(self) -> Script:
        """Phase 3 by the searcher's guarded moves; hands back on the sensor-only rule above."""
        self._set_phase("locate_handle")
        s = self.settings
        right, up, _ = self._door_axes()
        moves = GuardedMoveController(
            geometry=self.geometry,
            max_speed=self.mass_damper.max_speed,
            max_turn_rate=self.mass_damper.max_turn_rate,
            step_dt=self.step_dt,
            guard_force=float(s["guard_force"]),
            press_limit=float(s["press_limit"]),
        )
        moves.start(
            self._obs, bias=self._ft_bias, threshold=max(float(s["touch_force"]), self.touch_threshold)
        )
        moves.steps_since_landing = self._steps_since_landing
        memory = SearchMemory(int(s["contact_history"]), rotation=self.door_rot, origin=self.position)
        memory.track(moves.tip())
        self.searcher.reset()
        t0 = self.time
        pulses: list[tuple[str, MoveResult]] = []
        for decision in range(MAX_DECISIONS):
            self.estimates["learned_search_moves"] = decision
            base = self._obs[OBSERVATION_SLICES["ft_wrench"]] - moves.bias
            observation = memory.observation(base, moves.tip(), moves.threshold, self.time - t0)
            action = self.searcher.act(observation)
            move = decode_action(action, str(s["action_mode"]), float(s["max_distance"]))
            name = _direction_name(move.direction)
            result = yield from self._guarded_move(moves, memory, move)
            memory.record(move, result)
            if result.outcome != "pulse":
                continue
            pulses.append((name, result))
            found = _lever_contacts(pulses)
            if found is not None:
                side, face, neck, lever = found
                self.estimates["learned_search_moves"] = decision + 1
                lever = yield from self._onto_the_lever(moves, memory, side, neck, lever, right)
                self._handle_found(side, face, neck, lever, right, up)
                return
        raise SafeStop("handle_not_found")

    def _onto_the_lever(
        self,
        moves: GuardedMoveController,
        memory: SearchMemory,
        side: float,
        neck: FloatArray,
        lever: FloatArray,
        right: FloatArray,
    ) -> Script:
        """G, taken again at the expert's offset from the neck if the drop landed beside it.

        Returns the body position at the lever pulse the expert turns from (``lever`` itself
        when it is at least :data:`LEVER_OFFSET_MIN` along the lever from ``neck``).

        Raises:
            SafeStop: ``handle_not_found`` if neither the drop at the new place nor one back at the
                old place meets the lever.
        """
        along = float((neck - lever) @ (side * right))  # the lever runs against the sweep
        self.estimates["lever_offset_from_neck"] = along
        if along >= LEVER_OFFSET_MIN:
            return lever
        slide = self.params.lever_backoff - along
        self.estimates["lever_redrop_slide"] = slide
        along_lever = ("left", "right") if side > 0 else ("right", "left")
        lift = _LIFT
        for way in along_lever:  # along the lever; failing that, back to where it was
            yield from self._guarded_move(moves, memory, _named_move("up", lift, SPEEDS[1]))
            yield from self._guarded_move(moves, memory, _named_move(way, slide, SPEEDS[1]))
            down = _named_move("down", 3 * _LIFT, SPEEDS[0])
            drop: MoveResult = yield from self._guarded_move(moves, memory, down)
            if drop.outcome == "pulse":
                return drop.contact_position
            lift = max(drop.travelled, ARRIVE_TOLERANCE)  # back up to the height it slid at
        raise SafeStop("handle_not_found")

    def _guarded_move(self, moves: GuardedMoveController, memory: SearchMemory, move: GuardedMove) -> Script:
        """One move (direction in the search frame) as the guarded env runs it, cut at its search box."""
        settle = int(self.settings["settle_steps"])
        offset = memory.to_frame(moves.position())
        allowed = allowed_distance(self.search_box, offset, move.direction, move.distance)
        if allowed < ARRIVE_TOLERANCE:
            held: MoveResult = yield from self._drive(moves, memory, moves.hold_in_place(settle))
            return held
        cut = GuardedMove(memory.rotation @ move.direction, allowed, move.speed)
        result: MoveResult = yield from self._drive(moves, memory, moves.move(cut))
        yield from self._drive(moves, memory, moves.hold(moves.hold_target, settle, move.speed))
        return result

    def _drive(self, moves: GuardedMoveController, memory: SearchMemory, script: Any) -> Script:
        """Yield ``script``'s actions, feeding it each new observation; returns its value."""
        try:
            action = next(script)
            while True:
                yield action
                self._check_timeout()
                moves.observe(self._obs)
                memory.track(moves.tip())
                action = script.send(None)
        except StopIteration as stop:
            return stop.value


def _named_move(name: str, distance: float, speed: float) -> GuardedMove:
    """A move in the search frame along the discrete action's direction ``name``."""
    return GuardedMove(DIRECTIONS[DIRECTION_NAMES.index(name)].copy(), distance, speed)


def _direction_name(direction: FloatArray) -> str:
    """The name of the discrete action's direction nearest to ``direction``."""
    return DIRECTION_NAMES[int(np.argmax(DIRECTIONS @ direction))]


def _lever_contacts(
    pulses: list[tuple[str, MoveResult]],
) -> tuple[float, FloatArray, FloatArray, FloatArray] | None:
    """(side, E', F, G) body positions if the last pulse is a drop onto a lever the search has felt.

    The last pulse must end a *down* move; before it, the latest sideways pulse is the neck (F,
    ``side`` +1 for a sweep to the right), and the latest *forward* pulse before that is the door
    face (E').  None otherwise: the search goes on.
    """
    if not pulses or pulses[-1][0] != "down":
        return None
    lever = pulses[-1][1]
    for k in range(len(pulses) - 2, -1, -1):
        if pulses[k][0] in _LATERAL:
            side = 1.0 if pulses[k][0] == "right" else -1.0
            face = next((r for name, r in reversed(pulses[:k]) if name == "forward"), None)
            if face is None:
                return None
            return side, face.contact_position, pulses[k][1].contact_position, lever.contact_position
    return None
