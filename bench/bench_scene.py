"""Raw ``mujoco.mj_step`` throughput of the hexdoor scene, next to Gymnasium's Ant-v5 model.

Run ``python -m bench.bench_scene [--json PATH]``.  Everything runs in one process pinned to one
core.  Each case is reset and stepped for the same number of steps (5 s of hexdoor time at
dt = 1 ms); the repeats of all cases are interleaved so that a slow phase of the machine hits
every case alike, and the median of the repeats is reported.

Machines vary: the CPU speed of these shared machines changes by up to about 1.7x between runs
(measured in the project's development), so only the *ratio* hexdoor / Ant measured in one run is
meaningful, never the absolute steps/s.

Besides the speed it prints what the cost is made of: nv, the mean number of constraint rows
(nefc) and contacts (ncon), the mean Newton iterations, whether the constraint Jacobian is sparse,
the same scene with ``opt.jacobian`` forced dense and sparse and with the old pyramidal friction cones
(before commit 280ca9f), and the time inside ``mj_step``
split by MuJoCo's internal timers (``data.timer``, see :func:`timer_run`), measured in a separate
pass and reported per step and as fractions of the step.
"""

from __future__ import annotations

import argparse
import copy
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any
from pathlib import Path

import mujoco
import numpy as np

from bench.output import write_result
from hexdoor_env import constants as C
from hexdoor_env.physics import HexdoorPhysics
from hexdoor_env.scene import build_scene

SIM_SECONDS = 5.0  # s of hexdoor simulated time per timed run
REPEATS = 3
HEXDOOR_CASE = "hexdoor"
ANT_CASE = "ant_v5"
PYRAMIDAL_SUFFIX = "_pyramidal"  # the friction model before 280ca9f (pyramidal cones, impratio 1)
# Timers worth printing, in the order of mj_step's pipeline; the pos_* and col_* timers are parts
# of "position" (and col_* parts of pos_collision), so fractions within a level add up.
TIMERS: tuple[str, ...] = (
    "mjTIMER_STEP",
    "mjTIMER_FORWARD",
    "mjTIMER_POSITION",
    "mjTIMER_POS_KINEMATICS",
    "mjTIMER_POS_INERTIA",
    "mjTIMER_POS_COLLISION",
    "mjTIMER_COL_BROAD",
    "mjTIMER_COL_NARROW",
    "mjTIMER_POS_MAKE",
    "mjTIMER_POS_PROJECT",
    "mjTIMER_VELOCITY",
    "mjTIMER_ACTUATION",
    "mjTIMER_CONSTRAINT",
    "mjTIMER_ADVANCE",
)


@dataclass
class Case:
    """One model to step, with the function that resets its data to the start state."""

    name: str
    model: mujoco.MjModel
    reset: Callable[[mujoco.MjData], None]
    loop_gap: Callable[[mujoco.MjData], float] | None = None
    runs: list[float] = field(default_factory=list)  # steps/s of each timed repeat

    @property
    def median(self) -> float:
        """Median steps/s of the timed repeats."""
        return float(statistics.median(self.runs))


# ---------------------------------------------------------------------------
# Models
# ---------------------------------------------------------------------------
def hexdoor_cases() -> list[Case]:
    """The default scene from ``home`` (ctrl = home lengths), in four variants.

    The Jacobian auto, dense and sparse, and the friction model before commit 280ca9f (pyramidal
    cones, impratio 1), whose feet crept under a steady sideways load: the cost of the elliptic
    cones, standing, is measured in every run.
    """
    base = build_scene()
    key = base.key(C.HOME_KEY).id
    out = []
    for suffix, jac, cone in (
        ("", None, None),
        ("_dense", mujoco.mjtJacobian.mjJAC_DENSE, None),
        ("_sparse", mujoco.mjtJacobian.mjJAC_SPARSE, None),
        (PYRAMIDAL_SUFFIX, None, mujoco.mjtCone.mjCONE_PYRAMIDAL),
    ):
        model = copy.copy(base)
        if jac is not None:
            model.opt.jacobian = jac
        if cone is not None:
            model.opt.cone = cone
            model.opt.impratio = 1.0
        physics = HexdoorPhysics(model)  # only for the id look-ups of loop_gap

        def reset(data: mujoco.MjData, model: mujoco.MjModel = model) -> None:
            mujoco.mj_resetDataKeyframe(model, data, key)
            mujoco.mj_forward(model, data)

        def gap(data: mujoco.MjData, physics: HexdoorPhysics = physics) -> float:
            physics.data = data
            return physics.loop_gap()

        out.append(Case(HEXDOOR_CASE + suffix, model, reset, gap))
    return out


def ant_case() -> Case:
    """Gymnasium's Ant-v5 model, stepped raw from its initial pose with zero control."""
    import gymnasium  # local: only this benchmark needs gymnasium's MuJoCo assets

    env = gymnasium.make("Ant-v5")
    model = env.unwrapped.model  # type: ignore[attr-defined]
    init_qpos = np.array(env.unwrapped.init_qpos)  # type: ignore[attr-defined]
    env.close()

    def reset(data: mujoco.MjData) -> None:
        mujoco.mj_resetData(model, data)
        data.qpos[:] = init_qpos
        data.ctrl[:] = 0.0
        mujoco.mj_forward(model, data)

    return Case(ANT_CASE, model, reset)


# ---------------------------------------------------------------------------
# Measurements
# ---------------------------------------------------------------------------
def pin_to_one_core() -> int | None:
    """Pin this process to one core of its affinity set; return it (None where unsupported)."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return core


def timed_run(case: Case, steps: int) -> float:
    """Steps/s of ``steps`` bare ``mj_step`` calls from the reset state."""
    model = case.model
    data = mujoco.MjData(model)
    case.reset(data)
    step = mujoco.mj_step
    start = time.perf_counter()
    for _ in range(steps):
        step(model, data)
    return steps / (time.perf_counter() - start)


def stats_run(case: Case, steps: int) -> dict[str, float | int | bool]:
    """Untimed pass: sizes, mean nefc/ncon/Newton iterations, worst loop gap, warnings."""
    model = case.model
    data = mujoco.MjData(model)
    case.reset(data)
    nefc = ncon = niter = 0
    gap = case.loop_gap(data) if case.loop_gap else 0.0
    for _ in range(steps):
        mujoco.mj_step(model, data)
        nefc += data.nefc
        ncon += data.ncon
        niter += int(data.solver_niter[0])
        if case.loop_gap is not None:
            gap = max(gap, case.loop_gap(data))
    return {
        "nq": int(model.nq),
        "nv": int(model.nv),
        "nu": int(model.nu),
        "neq": int(model.neq),
        "ngeom": int(model.ngeom),
        "timestep_s": float(model.opt.timestep),
        "integrator": mujoco.mjtIntegrator(int(model.opt.integrator)).name.removeprefix("mjINT_"),
        "jacobian_opt": mujoco.mjtJacobian(int(model.opt.jacobian)).name,
        "jacobian_sparse": bool(mujoco.mj_isSparse(model)),
        "nefc_mean": nefc / steps,
        "ncon_mean": ncon / steps,
        "solver_iterations_mean": niter / steps,
        "max_loop_gap_m": float(gap) if case.loop_gap is not None else float("nan"),
        "warnings": int(sum(w.number for w in data.warning)),
    }


def timer_run(case: Case, steps: int) -> tuple[dict[str, dict[str, float]], str]:
    """Time per step inside ``mj_step`` by MuJoCo's timers (us/step and fraction of the step).

    mujoco 4 fills ``data.timer`` with its own clock; older versions only with a clock callback
    (``mujoco.set_mjcb_time``), for which ``time.perf_counter`` is installed then.  A Python
    callback costs a GIL round trip per timer call, which inflates the small timers (the step of
    Ant-v5 took ~1.7x longer with it), so the built-in clock is preferred.  Returns the table and
    the clock used.
    """
    model = case.model
    data = mujoco.MjData(model)
    clock = "builtin"
    for attempt in range(2):
        case.reset(data)
        for i in range(len(data.timer)):  # the mj_forward of the reset counted too: clear
            data.timer[i].duration = 0.0
            data.timer[i].number = 0
        start = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(model, data)
        wall = time.perf_counter() - start
        if attempt or data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration > 0.0:
            break
        clock = "python_perf_counter"
        mujoco.set_mjcb_time(time.perf_counter)
    mujoco.set_mjcb_time(None)
    step_total = max(data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration, 1e-12)
    out = {"wall": {"us_per_step": 1e6 * wall / steps, "fraction": wall / step_total}}
    for name in TIMERS:
        t = data.timer[getattr(mujoco.mjtTimer, name)]
        out[name.removeprefix("mjTIMER_").lower()] = {
            "us_per_step": 1e6 * t.duration / steps,
            "fraction": t.duration / step_total,
        }
    return out, clock


# ---------------------------------------------------------------------------
# Report
# ---------------------------------------------------------------------------
def print_report(result: dict[str, Any], cases: Sequence[Case]) -> None:
    """The tables on stdout."""
    stats: dict[str, dict[str, Any]] = result["stats"]
    timers: dict[str, dict[str, dict[str, float]]] = result["timers"]
    print(
        f"\nmj_step throughput, one core (cpu {result['cpu']}), {result['steps']} steps x "
        f"{result['repeats']} repeats, mujoco {result['mujoco']}"
    )
    print("(machines vary ~1.7x between runs: compare only the ratios within this run)\n")
    head = (
        f"{'case':18s} {'steps/s':>8s} {'min':>7s} {'max':>7s} {'x real':>7s} {'nv':>3s} {'dt ms':>5s} "
        f"{'integrator':>12s} {'nefc':>5s} {'ncon':>5s} {'iters':>5s} {'jacobian':>12s} {'sparse':>6s}"
    )
    print(head)
    print("-" * len(head))
    for case in cases:
        st = stats[case.name]
        realtime = case.median * st["timestep_s"]
        print(
            f"{case.name:18s} {case.median:8.0f} {min(case.runs):7.0f} {max(case.runs):7.0f} "
            f"{realtime:7.1f} {st['nv']:3d} {1e3 * st['timestep_s']:5.1f} {st['integrator']:>12s} "
            f"{st['nefc_mean']:5.1f} {st['ncon_mean']:5.1f} {st['solver_iterations_mean']:5.2f} "
            f"{st['jacobian_opt'].removeprefix('mjJAC_'):>12s} {st['jacobian_sparse']!s:>6s}"
        )
    print(
        f"\nratio hexdoor / Ant-v5 (steps/s): {result['ratio_hexdoor_over_ant']:.3f} median, "
        f"{result['ratio_hexdoor_over_ant_best']:.3f} best-of-{result['repeats']}"
    )
    print(
        f"dense / sparse Jacobian (hexdoor): {result['ratio_dense_over_sparse']:.3f} "
        f"-> faster here: {result['faster_jacobian']}"
    )
    print(
        "pyramidal cones, impratio 1 (before 280ca9f) / the model (elliptic, impratio 5), steps/s, "
        f"standing: {result['ratio_pyramidal_over_model']:.3f}"
    )
    print(f"max loop gap over {result['steps']} steps: {1e6 * result['max_loop_gap_m']:.3f} um")
    names = list(timers)
    print(f"\ntime inside mj_step by data.timer (us/step, % of mj_step; clock: {result['timer_clock']})")
    print(f"{'timer':16s}" + "".join(f"{n:>20s}" for n in names))
    for key in timers[names[0]]:
        row = f"{key:16s}"
        for n in names:
            t = timers[n][key]
            row += f"{t['us_per_step']:10.2f} {100 * t['fraction']:6.1f} % "
        print(row)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Run the benchmark, print the tables, optionally write JSON; return the result dict."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--json", type=Path, default=None, help="write the results to this JSON file")
    parser.add_argument("--seconds", type=float, default=SIM_SECONDS, help="hexdoor sim time per run (s)")
    parser.add_argument("--repeats", type=int, default=REPEATS)
    args = parser.parse_args(argv)

    core = pin_to_one_core()
    cases = [*hexdoor_cases(), ant_case()]
    steps = round(args.seconds / cases[0].model.opt.timestep)  # same step count for every case

    stats = {case.name: stats_run(case, steps) for case in cases}
    for _ in range(args.repeats):
        for case in cases:
            case.runs.append(timed_run(case, steps))
    by_name = {case.name: case for case in cases}
    timer_results = {name: timer_run(by_name[name], steps) for name in (HEXDOOR_CASE, ANT_CASE)}
    timers = {name: table for name, (table, _) in timer_results.items()}

    # Machines vary (~1.7x between runs): the absolute steps/s are not comparable across runs,
    # only the ratios below, measured in this one run, are.
    dense = by_name[HEXDOOR_CASE + "_dense"].median
    sparse = by_name[HEXDOOR_CASE + "_sparse"].median
    result: dict[str, Any] = {
        "note": "absolute steps/s vary ~1.7x between runs on these machines; compare ratios within one run",
        "machine": {"platform": platform.platform(), "python": sys.version.split()[0]},
        "mujoco": mujoco.__version__,
        "cpu": core,
        "steps": steps,
        "repeats": args.repeats,
        "steps_per_s": {c.name: {"median": c.median, "runs": c.runs} for c in cases},
        "ratio_hexdoor_over_ant": by_name[HEXDOOR_CASE].median / by_name[ANT_CASE].median,
        # best-of ratio: less sensitive to other processes stealing the core in one repeat
        "ratio_hexdoor_over_ant_best": max(by_name[HEXDOOR_CASE].runs) / max(by_name[ANT_CASE].runs),
        "ratio_dense_over_sparse": dense / sparse,
        "faster_jacobian": "dense" if dense > sparse else "sparse",
        # < 1: the old pyramidal cones are slower than the model's elliptic ones (standing)
        "ratio_pyramidal_over_model": by_name[HEXDOOR_CASE + PYRAMIDAL_SUFFIX].median
        / by_name[HEXDOOR_CASE].median,
        "max_loop_gap_m": max(
            float(stats[c.name]["max_loop_gap_m"]) for c in cases if c.name.startswith(HEXDOOR_CASE)
        ),
        "stats": stats,
        "timers": timers,
        "timer_clock": timer_results[HEXDOOR_CASE][1],
    }
    print_report(result, cases)
    write_result(args.json, result)
    return result


if __name__ == "__main__":
    main()
