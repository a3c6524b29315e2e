"""The demo runs end to end: it writes a valid, non-blank image and a JSON with every number."""

from __future__ import annotations

import hexdoor_env  # noqa: F401  (first: it sets MUJOCO_GL, headless, before mujoco is imported)

import json
from pathlib import Path

import imageio.v3 as iio
import numpy as np

from eval import demo

STAND_KEYS = {"body_height_drift_mm", "max_loop_gap_mm", "max_foot_slip_mm", "body_tilt_deg", "warnings"}
KINEMATICS_KEYS = {
    "targets",
    "n_targets",
    "max_pose_error_mm",
    "max_pose_error_deg",
    "max_servo_error_mm",
    "max_fk_feet_error_mm",
    "max_stance_pose_error_mm",
    "max_stance_pose_error_deg",
    "max_foot_slip_mm",
    "max_loop_gap_mm",
}


def _assert_valid_image(path: Path) -> None:
    assert path.is_file(), path
    image = iio.imread(path)
    assert image.dtype == np.uint8
    assert image.shape == (*demo.IMAGE_SIZE, 3)
    pixels = image.reshape(-1, 3)
    assert not np.all(pixels == pixels[0]), f"{path.name} is a single colour"
    assert float(image.std()) > 10.0, f"{path.name} is nearly blank"
    assert len(np.unique(pixels[::97], axis=0)) > 50, f"{path.name} has too few colours"


def test_demo_writes_images_and_numbers(tmp_path: Path) -> None:
    result = demo.main(["--out", str(tmp_path), "--targets", "3"])

    for _, name in demo.IMAGES:
        _assert_valid_image(tmp_path / name)

    saved = json.loads((tmp_path / "demo.json").read_text())
    assert STAND_KEYS <= set(saved["stand"])
    assert KINEMATICS_KEYS <= set(saved["kinematics"])
    assert saved["kinematics"]["n_targets"] == 3
    assert len(saved["kinematics"]["targets"]) == 3
    assert sorted(Path(p).name for p in saved["images"]) == sorted(name for _, name in demo.IMAGES)
    assert saved["stand"]["max_loop_gap_mm"] == result["stand"]["max_loop_gap_mm"]

    # Sanity, loose: the forward kinematics agree with the simulated feet to well below 0.1 mm,
    # the loops stay closed, and the IK-commanded poses are reached to within a centimetre.
    kin = saved["kinematics"]
    assert saved["stand"]["warnings"] == 0
    assert saved["stand"]["max_loop_gap_mm"] < 0.1
    assert kin["max_fk_feet_error_mm"] < 0.1
    assert kin["max_pose_error_mm"] < 15.0
    assert kin["max_pose_error_deg"] < 1.0
