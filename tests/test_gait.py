"""The 3-3 gait's wait in the air while the tool is loaded (``TripodGait.plan(loaded=True)``)."""

from __future__ import annotations

import numpy as np

from hexdoor_env.body_control import MassDamper
from hexdoor_env.gait import HOVER_EASE, HOVER_PROGRESS, TripodGait

DT, TICKS = 0.001, 20
LEFT = np.array([-1.0, 0, 0, 0, 0, 0])


def _walk_until_a_swing(gait: TripodGait, body: MassDamper) -> None:
    """Walk left until a tripod lifts, and plan nothing further."""
    for _ in range(400):
        poses, velocities = body.rollout(LEFT, TICKS)
        gait.plan(body.pose, body.velocity, TICKS, DT)
        body.commit(poses[-1], velocities[-1])
        gait.advance(TICKS, DT)
        if gait.swing_tripod >= 0:
            return
    raise AssertionError("no tripod lifted in 8 s of walking")


def _step(gait: TripodGait, body: MassDamper, *, loaded: bool) -> tuple[np.ndarray, np.ndarray]:
    poses, velocities = body.rollout(np.zeros(6), TICKS)
    feet, stance = gait.plan(body.pose, body.velocity, TICKS, DT, loaded=loaded)
    body.commit(poses[-1], velocities[-1])
    gait.advance(TICKS, DT)
    return feet, stance


def test_a_loaded_swing_waits_above_the_floor_and_lands_once_unloaded() -> None:
    gait, body = TripodGait(), MassDamper()
    _walk_until_a_swing(gait, body)
    tripod, legs = gait.swing_tripod, [0, 2, 4] if gait.swing_tripod == 0 else [1, 3, 5]
    wait_at = HOVER_PROGRESS * gait.params.swing_duration
    clock = [gait.swing_elapsed]
    for k in range(100):  # 2 s loaded: far longer than the 0.6 s swing
        feet, stance = _step(gait, body, loaded=True)
        clock.append(gait.swing_elapsed)
        assert gait.swing_tripod == tripod and not stance[:, legs].any()
        if k >= 30:  # waiting: the swinging feet stay clear of the floor (17 mm at a 0.05 m lift)
            assert (feet[:, legs, 1] - gait.ground_height).min() > 0.3 * gait.swing_lift
    assert np.all(np.diff(clock) >= 0.0) and clock[-1] < wait_at
    assert wait_at - clock[-1] < 1e-6  # it came to the wait, not short of it
    landed_after = None
    for k in range(60):
        _, stance = _step(gait, body, loaded=False)
        if gait.swing_tripod < 0:
            landed_after = k + 1
            break
    assert landed_after is not None
    # The rest of the swing, 0.192 s at full speed, plus the clock's speed-up.
    rest = gait.params.swing_duration - wait_at
    assert rest / (TICKS * DT) <= landed_after <= (rest + 2 * HOVER_EASE) / (TICKS * DT) + 1


def test_the_wait_eases_the_swinging_feet_to_rest_and_back() -> None:
    gait, body = TripodGait(), MassDamper()
    _walk_until_a_swing(gait, body)
    legs = [0, 2, 4] if gait.swing_tripod == 0 else [1, 3, 5]
    paths = [_step(gait, body, loaded=True)[0][:, legs] for _ in range(30)]
    paths += [_step(gait, body, loaded=False)[0][:, legs] for _ in range(5)]
    path = np.concatenate(paths)  # (ticks, 3, 3)
    speed = np.linalg.norm(np.diff(path, axis=0), axis=2).max(axis=1) / DT  # m/s, the fastest foot
    accel = np.abs(np.diff(speed)) / DT
    assert speed[29 * TICKS] < 1e-3  # at rest in the wait
    # No jolt: the fastest foot's speed changes by at most what the ease allows, and the swing's
    # own arc changes it about as fast (an abrupt stop would change it by 0.3 m/s in one tick).
    assert accel.max() < 30.0


def test_an_unloaded_swing_plans_as_without_the_wait() -> None:
    a, b = TripodGait(), TripodGait()
    body_a, body_b = MassDamper(), MassDamper()
    for step in range(300):
        action = LEFT if step < 200 else np.zeros(6)
        for gait, body, kwargs in ((a, body_a, {}), (b, body_b, {"loaded": False})):
            poses, velocities = body.rollout(action, TICKS)
            feet, stance = gait.plan(body.pose, body.velocity, TICKS, DT, **kwargs)
            body.commit(poses[-1], velocities[-1])
            gait.advance(TICKS, DT)
            if gait is a:
                expected = (feet.tobytes(), stance.tobytes())
            else:
                assert (feet.tobytes(), stance.tobytes()) == expected
    assert a.steps_taken == b.steps_taken >= 3
