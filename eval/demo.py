"""The hexdoor demo: stand, check the kinematics against the physics, render the scene.

Run ``python -m eval.demo --out DIR``.  In about half a minute on two cores it

a. builds the default scene, stands the robot from the ``home`` keyframe for 2 s and reports the
   body-height drift and the largest loop-closure gap of the 12 S joints;
b. drives the body to random poses near home with the feet planted -- translations up to
   +-5 cm per GCS axis, yaw (about ``Y_R``) and pitch (about ``X_R``) up to +-5 deg -- by
   commanding ``ctrl = inverse_kinematics(T_target, feet)`` (reached along a smooth 1 s ramp,
   then held; 1.5 s per target), and reports the simulated pose error; it also compares
   ``feet_in_body(measured chain lengths)`` with the simulated foot sites in the body frame and
   the proprioceptive pose of Eq. 5 (``body_pose_from_stance``) with the true pose;
c. renders the robot in front of the door headless to ``DIR/robot_and_door.png`` (camera
   ``front``) and ``DIR/overview.png`` (camera ``overview``), 1280 x 720;
d. writes every number to ``DIR/demo.json``.

All poses are in the paper's frames (GCS/RCS, :mod:`hexdoor_env.frames`).  Rendering needs an
OpenGL backend without a display: importing :mod:`hexdoor_env` (first, here) sets ``MUJOCO_GL`` to
``egl`` unless already set, which only takes effect if nothing imported :mod:`mujoco` before.
"""

from __future__ import annotations

import os

import hexdoor_env  # noqa: F401  (first: it sets MUJOCO_GL, headless, before mujoco is imported)

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import imageio.v3 as iio
import mujoco
import numpy as np
from numpy.typing import NDArray

from hexdoor_env import constants as C
from hexdoor_env import frames
from hexdoor_env.geometry import DEFAULT_GEOMETRY
from hexdoor_env.kinematics import (
    KinematicsError,
    body_pose_from_stance,
    feet_in_body,
    inverse_kinematics,
)
from hexdoor_env.physics import HexdoorPhysics
from hexdoor_env.scene import build_scene

FloatArray = NDArray[np.float64]

STAND_SECONDS = 2.0  # s, settling from the home keyframe
TARGET_SECONDS = 2.0  # s per body target (ramp + hold)
RAMP_SECONDS = 1.0  # s, set-point ramp from the settled pose to the target (<= 0.1 m/s)
RAMP_UPDATE_STEPS = 1  # steps between IK updates along the ramp: every 1 ms, as on the robot
MAX_TRANSLATION = 0.05  # m, per GCS axis
MAX_ANGLE_DEG = 5.0  # deg, yaw and pitch
DEFAULT_TARGETS = 20
IMAGE_SIZE = (720, 1280)  # px, height x width (the model's offscreen buffer is 1280 x 720)
IMAGES: tuple[tuple[str, str], ...] = (
    (C.FRONT_CAMERA, "robot_and_door.png"),
    (C.OVERVIEW_CAMERA, "overview.png"),
)


# ---------------------------------------------------------------------------
# Small helpers
# ---------------------------------------------------------------------------
def _step(physics: HexdoorPhysics, steps: int) -> None:
    for _ in range(steps):
        mujoco.mj_step(physics.model, physics.data)


def _steps(seconds: float, physics: HexdoorPhysics) -> int:
    return round(seconds / physics.model.opt.timestep)


def rotation_angle(rot_a: FloatArray, rot_b: FloatArray) -> float:
    """Angle (rad) of the rotation taking ``rot_a`` to ``rot_b``."""
    cos = (np.trace(rot_a.T @ rot_b) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def pose_error(target: FloatArray, actual: FloatArray) -> tuple[float, float]:
    """Position error (m) and orientation error (rad) between two 4x4 poses."""
    return (
        float(np.linalg.norm(actual[:3, 3] - target[:3, 3])),
        rotation_angle(target[:3, :3], actual[:3, :3]),
    )


def feet_in_body_simulated(physics: HexdoorPhysics) -> FloatArray:
    """The simulated foot sites expressed in the RCS (the body frame of the paper), (6, 3)."""
    pose = physics.body_pose()
    return (physics.feet() - pose[:3, 3]) @ pose[:3, :3]  # rows: R^T (p - o)


def offset_pose(base: FloatArray, translation: FloatArray, yaw: float, pitch: float) -> FloatArray:
    """``base`` moved by ``translation`` (GCS) and turned by yaw about Y_R, then pitch about X_R."""
    rot = base[:3, :3] @ frames.rot_y(yaw) @ frames.rot_x(pitch)
    return frames.homogeneous(rot, base[:3, 3] + translation)


def _smoothstep(s: float) -> float:
    return s * s * (3.0 - 2.0 * s)


# ---------------------------------------------------------------------------
# (a) stand
# ---------------------------------------------------------------------------
def stand(physics: HexdoorPhysics, seconds: float = STAND_SECONDS) -> dict[str, float]:
    """Reset to ``home``, hold the home lengths for ``seconds``; drift, loop gap, foot slip."""
    model, data = physics.model, physics.data
    mujoco.mj_resetDataKeyframe(model, data, model.key(C.HOME_KEY).id)
    mujoco.mj_forward(model, data)
    z0 = physics.body_height()
    feet0 = physics.feet_world()
    worst_gap = physics.loop_gap()
    for _ in range(_steps(seconds, physics)):
        mujoco.mj_step(model, data)
        worst_gap = max(worst_gap, physics.loop_gap())
    return {
        "seconds": seconds,
        "home_body_height_m": z0,
        "body_height_m": physics.body_height(),
        "body_height_drift_mm": 1e3 * (physics.body_height() - z0),
        "body_tilt_deg": float(np.rad2deg(physics.body_tilt())),
        "max_loop_gap_mm": 1e3 * worst_gap,
        "max_foot_slip_mm": 1e3 * float(np.max(np.linalg.norm(physics.feet_world() - feet0, axis=1))),
        "warnings": int(sum(w.number for w in data.warning)),
    }


# ---------------------------------------------------------------------------
# (b) kinematics against the physics
# ---------------------------------------------------------------------------
def sample_targets(
    base: FloatArray, feet: FloatArray, n: int, rng: np.random.Generator
) -> list[dict[str, Any]]:
    """``n`` random reachable body targets near ``base`` (rejecting the few that the IK refuses)."""
    out: list[dict[str, Any]] = []
    rejected = 0
    while len(out) < n:
        translation = rng.uniform(-MAX_TRANSLATION, MAX_TRANSLATION, size=3)
        yaw, pitch = np.deg2rad(rng.uniform(-MAX_ANGLE_DEG, MAX_ANGLE_DEG, size=2))
        pose = offset_pose(base, translation, float(yaw), float(pitch))
        try:
            lengths = inverse_kinematics(pose, feet)
        except KinematicsError:
            rejected += 1
            if rejected > 100 * n:
                raise
            continue
        out.append(
            {
                "translation": translation,
                "yaw": float(yaw),
                "pitch": float(pitch),
                "pose": pose,
                "lengths": lengths,
                "rejected_before": rejected,
            }
        )
    return out


def drive_to(physics: HexdoorPhysics, base: FloatArray, feet: FloatArray, target: dict[str, Any]) -> None:
    """Ramp the set-points from ``base`` to the target along a smoothstep, then hold for the rest."""
    ramp_steps = _steps(RAMP_SECONDS, physics)
    total_steps = _steps(TARGET_SECONDS, physics)
    done = 0
    while done < ramp_steps:
        s = _smoothstep(min(1.0, (done + RAMP_UPDATE_STEPS) / ramp_steps))
        pose = offset_pose(base, s * target["translation"], s * target["yaw"], s * target["pitch"])
        physics.set_chain_length_targets(inverse_kinematics(pose, feet))
        _step(physics, RAMP_UPDATE_STEPS)
        done += RAMP_UPDATE_STEPS
    physics.set_chain_length_targets(inverse_kinematics(target["pose"], feet))
    _step(physics, total_steps - done)


def check_kinematics(physics: HexdoorPhysics, n_targets: int, seed: int) -> dict[str, Any]:
    """Part (b): IK-commanded poses vs simulated poses, FK vs simulated feet, Eq. 5 vs true pose."""
    model, data = physics.model, physics.data
    settled = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(model, data, settled, mujoco.mjtState.mjSTATE_INTEGRATION)
    base = physics.body_pose()
    feet = physics.feet()
    home_fk_err = float(
        np.max(
            np.linalg.norm(feet_in_body(physics.chain_lengths()) - feet_in_body_simulated(physics), axis=1)
        )
    )
    home_ik_lengths = inverse_kinematics(base, feet)

    rng = np.random.default_rng(seed)
    targets = sample_targets(base, feet, n_targets, rng)
    rows = []
    for k, target in enumerate(targets, start=1):
        mujoco.mj_setState(model, data, settled, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(model, data)
        drive_to(physics, base, feet, target)
        actual = physics.body_pose()
        pos_err, rot_err = pose_error(target["pose"], actual)
        lengths = physics.chain_lengths()
        fk_err = float(
            np.max(np.linalg.norm(feet_in_body(lengths) - feet_in_body_simulated(physics), axis=1))
        )
        est_pos_err, est_rot_err = pose_error(actual, body_pose_from_stance(lengths, feet, (1, 3, 5)))
        row = {
            "target": k,
            "translation_mm": (1e3 * target["translation"]).tolist(),
            "yaw_deg": float(np.rad2deg(target["yaw"])),
            "pitch_deg": float(np.rad2deg(target["pitch"])),
            "pose_error_mm": 1e3 * pos_err,
            "pose_error_deg": float(np.rad2deg(rot_err)),
            "servo_error_mm": 1e3 * float(np.max(np.abs(lengths - target["lengths"]))),
            "fk_feet_error_mm": 1e3 * fk_err,
            "stance_pose_error_mm": 1e3 * est_pos_err,
            "stance_pose_error_deg": float(np.rad2deg(est_rot_err)),
            "max_foot_slip_mm": 1e3 * float(np.max(np.linalg.norm(physics.feet() - feet, axis=1))),
            "max_loop_gap_mm": 1e3 * physics.loop_gap(),
        }
        rows.append(row)
        print(
            f"  target {k:2d}/{len(targets)}: dp = ({row['translation_mm'][0]:+5.1f}, "
            f"{row['translation_mm'][1]:+5.1f}, {row['translation_mm'][2]:+5.1f}) mm, "
            f"yaw {row['yaw_deg']:+4.1f} deg, pitch {row['pitch_deg']:+4.1f} deg -> error "
            f"{row['pose_error_mm']:6.3f} mm {row['pose_error_deg']:6.4f} deg, "
            f"FK {row['fk_feet_error_mm']:.4f} mm",
            flush=True,
        )
    mujoco.mj_setState(model, data, settled, mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_forward(model, data)

    def worst(key: str) -> float:
        return float(max(r[key] for r in rows))

    return {
        "targets": rows,
        "n_targets": len(rows),
        "n_rejected": targets[-1]["rejected_before"] if targets else 0,
        "seed": seed,
        "max_pose_error_mm": worst("pose_error_mm"),
        "max_pose_error_deg": worst("pose_error_deg"),
        "max_servo_error_mm": worst("servo_error_mm"),
        "max_fk_feet_error_mm": max(worst("fk_feet_error_mm"), 1e3 * home_fk_err),
        "home_fk_feet_error_mm": 1e3 * home_fk_err,
        "home_settled_ik_vs_home_lengths_mm": 1e3
        * float(np.max(np.abs(home_ik_lengths - DEFAULT_GEOMETRY.home_lengths))),
        "max_stance_pose_error_mm": worst("stance_pose_error_mm"),
        "max_stance_pose_error_deg": worst("stance_pose_error_deg"),
        "max_foot_slip_mm": worst("max_foot_slip_mm"),
        "max_loop_gap_mm": worst("max_loop_gap_mm"),
    }


# ---------------------------------------------------------------------------
# (c) render
# ---------------------------------------------------------------------------
def render(physics: HexdoorPhysics, out_dir: Path) -> list[str]:
    """Write one PNG per camera of :data:`IMAGES`; return the paths."""
    height, width = IMAGE_SIZE
    paths = []
    try:
        renderer = mujoco.Renderer(physics.model, height=height, width=width)
    except Exception as exc:  # the GL backend is chosen when mujoco is first imported
        raise RuntimeError(
            f"cannot create an offscreen OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}); "
            "set MUJOCO_GL=egl or osmesa before anything imports mujoco"
        ) from exc
    with renderer:
        for camera, name in IMAGES:
            renderer.update_scene(physics.data, camera=camera)
            path = out_dir / name
            iio.imwrite(path, renderer.render())
            paths.append(str(path))
    return paths


# ---------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------
def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the demo; print a summary; write ``demo.json`` and the images; return the numbers."""
    parser = argparse.ArgumentParser(description="hexdoor demo: stand, kinematics check, render")
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output directory")
    parser.add_argument("--targets", type=int, default=DEFAULT_TARGETS, help="number of body targets")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random targets")
    args = parser.parse_args(argv)
    if args.targets < 1:
        parser.error("--targets must be >= 1")
    out_dir: Path = args.out
    out_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()

    model = build_scene()
    physics = HexdoorPhysics(model)
    print(f"(a) standing {STAND_SECONDS:g} s from '{C.HOME_KEY}' ...", flush=True)
    standing = stand(physics)
    print(
        f"    body height {standing['body_height_m']:.4f} m, "
        f"drift {standing['body_height_drift_mm']:+.3f} mm, "
        f"tilt {standing['body_tilt_deg']:.4f} deg, max loop gap {standing['max_loop_gap_mm']:.4f} mm, "
        f"foot slip {standing['max_foot_slip_mm']:.4f} mm"
    )
    t_stand = time.perf_counter()

    print(
        f"(b) {args.targets} body targets near home, feet planted, {TARGET_SECONDS:g} s each ...", flush=True
    )
    kin = check_kinematics(physics, args.targets, args.seed)
    print(
        f"    max pose error {kin['max_pose_error_mm']:.3f} mm, {kin['max_pose_error_deg']:.4f} deg "
        f"(servo tracking {kin['max_servo_error_mm']:.3f} mm, foot slip {kin['max_foot_slip_mm']:.3f} mm)\n"
        f"    feet_in_body(lengths) vs simulated feet: max {kin['max_fk_feet_error_mm']:.4f} mm\n"
        f"    body_pose_from_stance (legs 1,3,5) vs true pose: max {kin['max_stance_pose_error_mm']:.4f} mm, "
        f"{kin['max_stance_pose_error_deg']:.5f} deg"
    )
    t_kin = time.perf_counter()

    print(
        f"(c) rendering {IMAGE_SIZE[1]}x{IMAGE_SIZE[0]} (MUJOCO_GL={os.environ.get('MUJOCO_GL')}) ...",
        flush=True,
    )
    images = render(physics, out_dir)
    for path in images:
        print(f"    wrote {path}")
    t_render = time.perf_counter()

    result = {
        "stand": standing,
        "kinematics": kin,
        "images": images,
        "timing_s": {
            "stand": t_stand - t_start,
            "kinematics": t_kin - t_stand,
            "render": t_render - t_kin,
            "total": t_render - t_start,
        },
        "mujoco": mujoco.__version__,
    }
    json_path = out_dir / "demo.json"
    json_path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"(d) wrote {json_path} ({t_render - t_start:.1f} s)")
    return result


if __name__ == "__main__":
    main()
