"""The C kernels of the control layer (``hexdoor_env/_fastpath.c``) are bit-identical to the reference.

Each kernel transcribes numpy or Python-float code operation for operation, so the tests compare
bytes (``tobytes``: signed zeros included), not tolerances: the C and numpy backends must give the
same episodes.  The kernels follow the rounding of the pinned numpy (constraints.txt) on this
project's machines; a numpy whose matrix products round differently makes these tests fail, which
is the news they exist to give.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import gymnasium as gym
import numpy as np
import pytest
from numpy.typing import NDArray

import hexdoor_env  # noqa: F401  (registers HexDoor-v0)
from hexdoor_env import fastpath
from hexdoor_env import fastpath_layouts as layouts
from hexdoor_env import kinematics as kin
from hexdoor_env.body_control import MassDamper
from hexdoor_env.gait import TripodGait
from hexdoor_env.geometry import DEFAULT_GEOMETRY, NUM_LEGS
from hexdoor_env.kinematics.leg_data import _leg_data
from hexdoor_env.kinematics.stance import _GroundFit

FloatArray = NDArray[np.float64]
KERNELS = fastpath.kernels
needs_kernels = pytest.mark.skipif(
    fastpath.switched_off(),
    reason="HEXDOOR_FASTPATH=0 switches the C kernels off on purpose",
)


@pytest.fixture
def restore_backend() -> Iterator[None]:
    """Run the numpy / Python-float reference for the duration of a block (see ``_with``)."""
    yield
    fastpath.kernels = KERNELS


def _with(kernels: ModuleType | None) -> None:
    fastpath.kernels = kernels


def _rotation(axis: FloatArray, angle: float) -> FloatArray:
    k = axis / np.linalg.norm(axis)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * kx + (1.0 - np.cos(angle)) * (kx @ kx)


@needs_kernels
def test_the_kernels_are_built_and_selected() -> None:
    # `pip install -e .` (make setup) compiles them; without them every test below would compare
    # the reference with itself.
    assert KERNELS is not None, "hexdoor_env._fastpath is not built: run `make setup` (needs a C compiler)"
    assert fastpath.backend() == "c"


def test_switching_the_kernels_off_selects_numpy() -> None:
    code = "from hexdoor_env import fastpath; print(fastpath.backend(), fastpath.kernels)"
    env = {**os.environ, "HEXDOOR_FASTPATH": "0"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["numpy", "None"]


# ---------------------------------------------------------------------------
# The packed layouts: one table (hexdoor_env/fastpath_layouts.py) for C and Python
# ---------------------------------------------------------------------------
def test_the_header_is_what_the_layout_table_generates() -> None:
    # _fastpath.c includes the committed header; an edit to the table without
    # `python scripts/generate_fastpath_layouts.py --write` (or to the header by hand) fails here.
    assert layouts.HEADER.read_text() == layouts.header_text(), (
        "hexdoor_env/_fastpath_layouts.h is out of date: run scripts/generate_fastpath_layouts.py --write"
    )
    assert layouts.main(["--check"]) == 0
    assert f'"{layouts.DIGEST}"' in layouts.HEADER.read_text()
    assert '#include "_fastpath_layouts.h"' in (layouts.HEADER.parent / "_fastpath.c").read_text()
    assert layouts.LEGS == NUM_LEGS


def test_the_generator_script_checks_and_writes_the_header(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    script = layouts.HEADER.parents[1] / "scripts" / "generate_fastpath_layouts.py"
    out = subprocess.run([sys.executable, str(script), "--check"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    stale = tmp_path / "_fastpath_layouts.h"
    stale.write_text(layouts.header_text().replace("LD_HI = 90", "LD_HI = 91"))
    monkeypatch.setattr(layouts, "HEADER", stale)
    assert layouts.main(["--check"]) == 1
    assert layouts.main(["--write"]) == 0
    assert stale.read_text() == layouts.header_text()
    assert layouts.main(["--check"]) == 0


def test_the_header_keeps_the_offsets_the_kernels_were_written_for() -> None:
    assert layouts.LEG_DATA.offset("LD_HI") == 90
    assert layouts.LEG_DATA.length() == 117
    assert layouts.WARM_CONSTANTS.length() == 15
    assert layouts.STANCE_FRAME.offset("SF_ORIGIN") == 9
    assert layouts.STANCE_FRAME.length() == 12
    assert layouts.GROUND_FIT_THREE.offset("GF_GROUND") == 17
    assert layouts.GROUND_FIT_THREE.length() == 26
    assert layouts.GROUND_FIT_MANY.offset("GF_CENTRED") == 4
    assert layouts.GROUND_FIT_MANY.length(5) == 19


def test_each_packed_array_has_its_layouts_length() -> None:
    data = _leg_data(DEFAULT_GEOMETRY)
    assert data.packed.dtype == np.float64
    assert data.packed.shape == (layouts.LEG_DATA.length(),)
    estimator = kin.StanceEstimator()
    assert estimator._packed.shape == (layouts.WARM_CONSTANTS.length(),)
    feet = DEFAULT_GEOMETRY.home_feet_rcs
    for legs in [(1, 3, 5), (1, 2, 4, 5), (1, 2, 3, 4, 6), (1, 2, 3, 4, 5, 6)]:
        fit = _GroundFit(feet[[leg - 1 for leg in legs]])
        layout = layouts.GROUND_FIT_THREE if len(legs) == 3 else layouts.GROUND_FIT_MANY
        assert fit.packed.shape == (layout.length(len(legs)),)
        assert fit.packed[layout.offset("GF_N")] == len(legs)
        frames = estimator._stance(legs).packed_frames
        assert frames.dtype == np.float64 and frames.flags.c_contiguous
        assert frames.shape == (len(legs), layouts.STANCE_FRAME.length())


def test_the_stance_frames_are_packed_as_the_kernel_was_written_for() -> None:
    # Before the layout table had STANCE_FRAME, _Stance.packed_frames was packed by hand, a row per
    # stance leg: its LCS axes (row-major) then its origin; the same bytes, and the Python's frames.
    data = _leg_data(DEFAULT_GEOMETRY)
    estimator = kin.StanceEstimator()
    axes, origin = layouts.STANCE_FRAME.offset("SF_AXES"), layouts.STANCE_FRAME.offset("SF_ORIGIN")
    for legs in [(1, 3, 5), (2, 4, 6), (6, 1, 3), (1, 2, 4, 5), (1, 2, 3, 4, 6), (1, 2, 3, 4, 5, 6)]:
        stance = estimator._stance(legs)
        by_hand = np.array(
            [data.rot[leg - 1].ravel().tolist() + data.trans[leg - 1].tolist() for leg in legs]
        )
        assert stance.packed_frames.tobytes() == by_hand.tobytes()
        assert stance.packed_frames.tobytes() == np.array(stance.frames).tobytes()
        for j, leg in enumerate(legs):
            row = stance.packed_frames[j]
            assert row[axes : axes + 9].tobytes() == data.rot[leg - 1].tobytes()
            assert row[origin : origin + 3].tobytes() == data.trans[leg - 1].tobytes()


def test_layout_pack_takes_every_field_at_its_size() -> None:
    values = {field.name: [0.0] * field.size for field in layouts.GROUND_FIT_THREE.fields}
    packed = layouts.GROUND_FIT_THREE.pack({**values, "GF_D": 2.5})
    assert packed[layouts.GROUND_FIT_THREE.offset("GF_D")] == 2.5
    with pytest.raises(ValueError, match="missing"):
        layouts.GROUND_FIT_THREE.pack({k: v for k, v in values.items() if k != "GF_SIGN"})
    with pytest.raises(ValueError, match="GF_EX needs 3 values"):
        layouts.GROUND_FIT_THREE.pack({**values, "GF_EX": [0.0, 0.0]})
    with pytest.raises(ValueError, match="per-foot"):
        layouts.GROUND_FIT_MANY.pack({"GF_N": 4.0, "GF_CENTROID": [0.0] * 3, "GF_CENTRED": [0.0] * 12})


@needs_kernels
def test_a_module_built_from_another_table_is_not_used(monkeypatch: pytest.MonkeyPatch) -> None:
    assert KERNELS is not None
    assert KERNELS.LAYOUTS_DIGEST == layouts.DIGEST  # the module was built from this table
    monkeypatch.setattr(layouts, "DIGEST", "another table")
    with pytest.warns(RuntimeWarning, match="another layout table"):
        assert fastpath._load() is None


# ---------------------------------------------------------------------------
# Eq. 7
# ---------------------------------------------------------------------------
def _rollout_cases() -> Iterator[tuple[FloatArray, FloatArray, FloatArray, int]]:
    rng = np.random.default_rng(3)
    start = np.eye(4)
    turned = np.eye(4)
    turned[:3, :3] = _rotation(np.array([0.2, 1.0, -0.1]), 0.7)
    turned[:3, 3] = [0.3, 0.01, -1.2]
    axes = np.eye(6)
    for pose in (start, turned):
        for ticks in (2, 3, 20, 41):
            yield pose, np.zeros(6), rng.uniform(-1, 1, 6), ticks
            yield pose, rng.normal(0, 0.05, 6), rng.uniform(-1, 1, 6), ticks
            for axis in axes:  # one axis at a time: rotations with exact zeros in them
                yield pose, np.zeros(6), axis, ticks
                yield pose, 0.1 * axis, -axis, ticks
            yield pose, np.zeros(6), np.zeros(6), ticks  # at rest: nothing moves
            # Turns of radians per step (no robot does that) round differently in every operation.
            yield pose, rng.normal(0, 30.0, 6), rng.uniform(-1, 1, 6), ticks


@needs_kernels
def test_rollout_is_bit_identical(restore_backend: None) -> None:
    body = MassDamper()
    count = 0
    for pose, velocity, action, ticks in _rollout_cases():
        results = []
        for kernels in (KERNELS, None):
            _with(kernels)
            body.reset(pose)
            body.velocity = velocity.copy()
            results.append(body.rollout(action, ticks))
        (p_c, v_c), (p_ref, v_ref) = results
        assert p_c.tobytes() == p_ref.tobytes(), (pose, velocity, action, ticks)
        assert v_c.tobytes() == v_ref.tobytes(), (pose, velocity, action, ticks)
        count += 1
    assert count == 2 * 4 * (2 + 12 + 2)


@needs_kernels
def test_rollout_checks_its_buffers() -> None:
    assert KERNELS is not None
    body = MassDamper()
    table = body._table(5)
    poses, velocities = np.empty((5, 4, 4)), np.empty((5, 6))
    args = [body.pose, body.velocity, np.zeros(6), body._scale, table.inv_damping, table.decay]
    args += [table.rise, table.decay_sum_dt, table.ticks_dt]
    with pytest.raises(ValueError, match="action must hold 6 float64 values, got 5"):
        KERNELS.rollout(*args[:2], np.zeros(5), *args[3:], poses, velocities)
    with pytest.raises(ValueError, match="inconsistent tick counts"):
        KERNELS.rollout(*args, np.empty((4, 4, 4)), velocities)
    with pytest.raises(ValueError, match="C-contiguous float64"):
        KERNELS.rollout(*args[:2], np.zeros(6, dtype=np.float32), *args[3:], poses, velocities)


# ---------------------------------------------------------------------------
# Eqs 2-3
# ---------------------------------------------------------------------------
def _ik_inputs(rng: np.random.Generator, n: int, reach: float) -> tuple[FloatArray, FloatArray]:
    """``n`` poses around home and the home feet moved by up to ``reach`` (m): far ones are unreachable."""
    poses = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    for pose in poses:
        pose[:3, :3] = _rotation(rng.normal(size=3), rng.uniform(-0.2, 0.2))
        pose[:3, 3] = rng.uniform(-reach, reach, 3)
    feet = DEFAULT_GEOMETRY.home_feet_rcs + rng.uniform(-reach, reach, (n, 6, 3))
    return poses, feet


@needs_kernels
@pytest.mark.parametrize("reach", [0.01, 0.08, 0.3])
def test_ik_batch_is_bit_identical(restore_backend: None, reach: float) -> None:
    rng = np.random.default_rng(int(reach * 100))
    flags = []
    for n in (1, 2, 20, 33):
        poses, feet = _ik_inputs(rng, n, reach)
        _with(KERNELS)
        lengths_c, ok_c = kin.inverse_kinematics_batch(poses, feet)
        _with(None)
        lengths_ref, ok_ref = kin.inverse_kinematics_batch(poses, feet)
        assert lengths_c.tobytes() == lengths_ref.tobytes()
        assert ok_c.dtype == ok_ref.dtype and np.array_equal(ok_c, ok_ref)
        flags.extend(ok_ref.tolist())
    if reach == 0.01:
        assert all(flags)  # every tick reachable
    if reach == 0.3:
        assert not any(flags)  # the flags of unreachable ticks come from the kernel too


@needs_kernels
def test_ik_batch_hands_non_finite_input_to_the_reference(restore_backend: None) -> None:
    poses, feet = _ik_inputs(np.random.default_rng(5), 4, 0.01)
    feet[2, 3, 1] = np.nan
    poses[3, 0, 3] = np.inf
    _with(KERNELS)
    lengths_c, ok_c = kin.inverse_kinematics_batch(poses, feet)
    _with(None)
    lengths_ref, ok_ref = kin.inverse_kinematics_batch(poses, feet)
    assert ok_c.tolist() == ok_ref.tolist() == [True, True, False, False]
    assert lengths_c.tobytes() == lengths_ref.tobytes()
    assert np.isfinite(lengths_c).all()


# ---------------------------------------------------------------------------
# Eq. 5
# ---------------------------------------------------------------------------
def _stance_stream(seed: int) -> list[tuple[FloatArray, FloatArray, tuple[int, ...]]]:
    """Measured chain lengths, commanded feet and stance legs of an env run that walks and turns."""
    env = gym.make("HexDoor-v0").unwrapped
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    stream = []
    for i in range(240):
        action = rng.uniform(-1, 1, 6) if i % 80 < 40 else np.array([-1.0, 0, 0.4, 0, 0.6, 0])
        env.step(action)
        lengths = env.physics.chain_lengths()
        stream.append((lengths.copy(), env.controller.gait.feet.copy(), tuple(env._stance_legs)))
    env.close()
    return stream


@needs_kernels
def test_stance_estimate_is_bit_identical_along_a_run(restore_backend: None) -> None:
    stream = _stance_stream(4)
    results = []
    for kernels in (KERNELS, None):
        _with(kernels)
        estimator = kin.StanceEstimator()
        poses = [estimator.estimate(lengths, feet, legs).tobytes() for lengths, feet, legs in stream]
        results.append((poses, estimator._omega, estimator._rotation, estimator.fallback_legs))
    assert results[0] == results[1]
    stances = {legs for _, _, legs in stream}
    assert {(1, 3, 5), (2, 4, 6), (1, 2, 3, 4, 5, 6)} <= stances  # three feet and six
    assert 0 < results[0][3] < len(stream)  # some legs needed the quartic, most did not


@needs_kernels
@pytest.mark.parametrize("legs", [(1, 2, 4, 5), (1, 2, 3, 4, 6), (6, 1, 3)])
def test_stance_estimate_of_other_stances_is_bit_identical(
    restore_backend: None, legs: tuple[int, ...]
) -> None:
    rng = np.random.default_rng(len(legs))
    feet = DEFAULT_GEOMETRY.home_feet_rcs + rng.uniform(-0.01, 0.01, (6, 3)) * [1, 0, 1]
    results = []
    for kernels in (KERNELS, None):
        _with(kernels)
        estimator = kin.StanceEstimator()
        poses = []
        for t in np.linspace(0.0, 1.0, 25):
            pose = np.eye(4)
            pose[:3, :3] = _rotation(np.array([0.1, 1.0, 0.3]), 0.05 * np.sin(6 * t))
            pose[:3, 3] = [0.02 * t, 0.005 * np.sin(9 * t), -0.03 * t]
            lengths = kin.inverse_kinematics(pose, feet)
            poses.append(estimator.estimate(lengths, feet, legs).tobytes())
        results.append((poses, estimator._omega, estimator._rotation))
    assert results[0] == results[1]


@needs_kernels
def test_stance_estimate_raises_as_the_reference(restore_backend: None) -> None:
    feet = DEFAULT_GEOMETRY.home_feet_rcs.copy()
    lengths = kin.inverse_kinematics(np.eye(4), feet)
    collinear = feet.copy()
    collinear[[0, 2, 4], 2] = 0.0
    collinear[[0, 2, 4], 0] = [0.0, 0.1, 0.2]
    messages = []
    for kernels in (KERNELS, None):
        _with(kernels)
        estimator = kin.StanceEstimator()
        estimator.estimate(lengths, feet, (1, 3, 5))
        with pytest.raises(ValueError) as err:
            estimator.estimate(lengths, collinear, (1, 3, 5))
        messages.append((str(err.value), estimator._omega))
        with pytest.raises(ValueError, match="lengths must have shape"):
            estimator.estimate(lengths[:5], feet, (1, 3, 5))
    assert messages[0] == messages[1]


# ---------------------------------------------------------------------------
# The 3-3 gait
# ---------------------------------------------------------------------------
@needs_kernels
def test_foot_offsets_are_bit_identical(restore_backend: None) -> None:
    rng = np.random.default_rng(6)
    gait = TripodGait()
    for case in range(60):
        gait.feet = DEFAULT_GEOMETRY.home_feet_rcs + rng.uniform(-0.05, 0.05, (6, 3))
        pose = np.eye(4)
        pose[:3, :3] = _rotation(rng.normal(size=3), rng.uniform(-0.8, 0.8))
        pose[:3, 3] = rng.uniform(-0.5, 0.5, 3)
        velocity = rng.normal(0, 0.1, 6)
        if case % 3 == 0:
            velocity[3:] = 0.0  # no turn: the rotation is exactly the identity
        results = []
        for kernels in (KERNELS, None):
            _with(kernels)
            results.append((gait.offset_list(pose), gait._predicted_offsets(pose, velocity, 0.4)))
        assert results[0] == results[1]


@needs_kernels
def test_gait_plan_is_bit_identical_along_a_walk(restore_backend: None) -> None:
    actions = [np.array([-1.0, 0, 0, 0, 0, 0])] * 150 + [np.array([0.3, 0, -0.6, 0, 0.8, 0])] * 150
    actions += [np.zeros(6)] * 60  # at rest: the legs re-centre
    runs = []
    for kernels in (KERNELS, None):
        _with(kernels)
        body, gait = MassDamper(), TripodGait()
        record = []
        for step, action in enumerate(actions):
            poses, velocities = body.rollout(action, 20)
            feet, stance = gait.plan(body.pose, body.velocity, 20, 0.001, hold=step % 50 == 49)
            record += [feet.tobytes(), stance.tobytes(), repr(gait.stance_legs()).encode()]
            body.commit(poses[-1], velocities[-1])
            gait.advance(20, 0.001)
        runs.append((record, gait.steps_taken))
    assert runs[0] == runs[1]
    assert runs[0][1] >= 10  # it walked


@needs_kernels
def test_kernels_take_what_the_reference_takes(restore_backend: None) -> None:
    # A Fortran-ordered pose, float32 feet, a strided velocity: the wrappers convert them as numpy would.
    pose = np.asfortranarray(np.eye(4))
    pose[:3, :3] = _rotation(np.array([0.0, 1.0, 0.2]), 0.3)
    feet32 = (DEFAULT_GEOMETRY.home_feet_rcs + 0.01).astype(np.float32)
    velocity = np.linspace(-0.1, 0.1, 12)[::2]
    results = []
    for kernels in (KERNELS, None):
        _with(kernels)
        body, gait = MassDamper(), TripodGait()
        body.pose, body.velocity = pose, velocity
        gait.feet = feet32
        poses, _ = body.rollout(np.full(6, 0.5), 20)
        feet, stance = gait.plan(pose, velocity, 20, 0.001)
        results.append((poses.tobytes(), feet.tobytes(), stance.tobytes(), gait.offset_list(pose)))
    assert results[0] == results[1]


# ---------------------------------------------------------------------------
# The whole env
# ---------------------------------------------------------------------------
def _episode(kernels: ModuleType | None, actions: list[FloatArray], seed: int) -> list[bytes]:
    _with(kernels)
    env = gym.make("HexDoor-v0")
    obs, info = env.reset(seed=seed)
    record = [obs.tobytes(), repr(sorted(info.items())).encode()]
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        record += [obs.tobytes(), np.float64(reward).tobytes(), repr(sorted(info.items())).encode()]
        if terminated or truncated:
            obs, info = env.reset(seed=seed + 1)
            record.append(obs.tobytes())
    env.close()
    return record


@needs_kernels
@pytest.mark.parametrize(
    "stream",
    ["random", "walk_and_turn", "push"],
)
def test_episodes_are_bit_identical_on_both_backends(restore_backend: None, stream: str) -> None:
    rng = np.random.default_rng(8)
    if stream == "random":
        actions = [rng.uniform(-1, 1, 6) for _ in range(250)]
    elif stream == "walk_and_turn":
        actions = [np.array([-1.0, 0, 0, 0, 0, 0])] * 120 + [np.array([0, 0, -0.5, 0, 1.0, 0])] * 130
    else:  # into the latched door until the force limit, then again from the next scenario
        actions = [np.array([0, 0, -1.0, 0, 0, 0])] * 400
    c_run = _episode(KERNELS, actions, seed=21)
    reference_run = _episode(None, actions, seed=21)
    assert len(c_run) == len(reference_run)
    assert c_run == reference_run
