"""Per-call cost of the paper's kinematics (Eqs 2-6) and of the warm-started stance estimator.

Run ``python -m bench.bench_kinematics [--json PATH] [--calls N]``.  It prints the median time of
one call of ``inverse_kinematics`` (Eqs 2-3), ``feet_in_body`` (Eqs 4, 6) and
``body_pose_from_stance`` (Eq. 5, the reference), and of ``StanceEstimator.estimate`` (the warm
path the env uses) next to the reference in the same run, with their ratio: only the ratio is
comparable between machines.  The figures used to be asserted as wall-clock bounds in the tests;
timings belong here instead, where a loaded machine makes them slow but not wrong.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from bench.output import write_result
from hexdoor_env import kinematics as kin
from hexdoor_env.frames import rot_x, rot_y, rot_z
from hexdoor_env.geometry import DEFAULT_GEOMETRY

HOME_FEET = DEFAULT_GEOMETRY.home_feet_rcs


def _median_us(fn: Callable[[], object], calls: int, before: Callable[[int], None] | None = None) -> float:
    times = []
    for k in range(calls):
        if before is not None:
            before(k)
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e6)


def _body_pose() -> np.ndarray:
    """A body pose near home: a few degrees about each axis, centimetres off."""
    out = np.eye(4)
    out[:3, :3] = rot_z(0.02) @ rot_y(0.03) @ rot_x(0.01)
    out[:3, 3] = [0.01, 0.02, -0.03]
    return out


def run(calls: int) -> dict[str, float]:
    """The medians (us) and the estimator's ratio to the reference."""
    body = _body_pose()
    lengths = kin.inverse_kinematics(body, HOME_FEET)
    ik = _median_us(lambda: kin.inverse_kinematics(body, HOME_FEET), calls)
    fk = _median_us(lambda: kin.feet_in_body(lengths), calls)
    est = kin.StanceEstimator()
    legs = (1, 2, 3, 4, 5, 6)

    def nudge(k: int) -> None:
        lengths[0, 0] += 1e-7 * (-1) ** k  # a new configuration every call, as in a walk

    warm = _median_us(lambda: est.estimate(lengths, HOME_FEET, legs), calls, nudge)
    reference = _median_us(lambda: kin.body_pose_from_stance(lengths, HOME_FEET, legs), calls, nudge)
    return {
        "inverse_kinematics_us": ik,
        "feet_in_body_us": fk,
        "body_pose_from_stance_us": reference,
        "stance_estimator_us": warm,
        "estimator_to_reference": warm / reference,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: print the table, optionally write JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=300, help="calls per measurement (default: 300)")
    parser.add_argument("--json", type=Path, default=None, help="write the result here")
    args = parser.parse_args(argv)
    result = run(args.calls)
    print(f"{'call':<34}{'median (us)':>12}")
    for key in (
        "inverse_kinematics_us",
        "feet_in_body_us",
        "body_pose_from_stance_us",
        "stance_estimator_us",
    ):
        print(f"{key[:-3]:<34}{result[key]:>12.1f}")
    print(f"StanceEstimator / body_pose_from_stance: {result['estimator_to_reference']:.2f}")
    write_result(args.json, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
