"""The tables that ``python -m bench.bench_env`` prints from its result dict (see :mod:`bench.bench_env`)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from hexdoor_env import fastpath


def _print_head(head: str) -> None:
    """A table's header line, underlined."""
    print(head)
    print("-" * len(head))


def _with_quartiles(case: dict[str, Any], key: str, unit: str = "") -> str:
    """``case[key]`` and its quartiles (``case[key + "_quartiles"]``), e.g. ``  0.833 (0.768-0.861)``."""
    q1, q3 = case[key + "_quartiles"]
    return f"{case[key]:7.3f}{unit} ({q1:.3f}-{q3:.3f})"


def print_report(result: dict[str, Any]) -> None:
    """The tables on stdout."""
    goal = result["ratio_goal"]
    print(
        f"\nHexDoor-v0 throughput, one core (cpu {result['cpu']}), {result['env_steps']} env steps "
        f"({result['sim_seconds']:g} s simulated) x {result['repeats']} repeats, "
        f"frame_skip {result['frame_skip']}, mujoco {result['mujoco']}, "
        f"control layer: {fastpath.BACKEND_LABELS.get(result.get('control_backend', ''), '?')}"
    )
    print("(machines vary ~1.7x between runs: compare only the ratios within this run)")
    load = result["machine"]["load_average_1min"]
    if load["start"] is not None:
        print(f"(1-min load average {load['start']:.2f} at the start, {load['end']:.2f} at the end)\n")
    raw = result["raw"]["steps_per_s"]
    print(f"raw mj_step from the reset state: {raw:8.0f} steps/s = {raw * result['dt']:.1f} x real time")
    head = (
        f"{'case':8s} {'env st/s':>9s} {'min':>7s} {'max':>7s} {'sim s/s':>8s} {'phys st/s':>10s} "
        f"{'env/raw':>8s} {'goal':>5s} {'resets':>6s} {'st/s w/o resets':>16s} {'contact':>7s}"
    )
    _print_head(head)
    for name, case in result["env"].items():
        print(
            f"{name:8s} {case['env_steps_per_s']:9.1f} {case['env_steps_per_s_min']:7.1f} "
            f"{case['env_steps_per_s_max']:7.1f} {case['sim_s_per_wall_s']:8.2f} "
            f"{case['physics_steps_per_s']:10.0f} {case['ratio_env_over_raw']:8.3f} {goal:5.2f} "
            f"{case['episodes_ended']:6d} {case['env_steps_per_s_without_resets']:16.1f} "
            f"{100 * case['contact_fraction']:6.0f}%"
        )
    print(
        "\nenv/raw = env steps/s * frame_skip / raw steps/s; contact = share of steps whose observed tool "
        f"force exceeds {result['contact_force_n']:g} N"
    )
    paired = result["paired"]
    print(
        f"\npaired chunks of {paired['chunk_env_steps']} env steps: each env chunk next to the same ticks "
        "replayed by bare mj_step (bit-identical physics) and as many raw ticks; medians of the "
        "per-chunk ratios (quartiles)"
    )
    head = (
        f"{'case':8s} {'chunks':>6s} {'env tick/s':>11s} {'replay tick/s':>14s} {'raw tick/s':>11s} "
        f"{'env/replay':>20s} {'env/raw':>20s} {'goal':>5s}"
    )
    _print_head(head)
    for name, case in paired["cases"].items():
        print(
            f"{name:8s} {case['chunks']:6d} {case['env_ticks_per_s']:11.0f} "
            f"{case['replay_ticks_per_s']:14.0f} {case['raw_ticks_per_s']:11.0f} "
            f"{_with_quartiles(case, 'ratio_env_over_replay')} "
            f"{_with_quartiles(case, 'ratio_env_over_raw')} {goal:5.2f}"
        )
    print(
        "env/replay: the share of its own physics' speed the env keeps (the cost of its Python, and any "
        "slow-down of mj_step it causes); env/raw also counts that the cases' physics is dearer than the "
        "standing robot's"
    )
    if any("reference_ratio_env_over_replay" in case for case in paired["cases"].values()):
        print(
            "\nthe same chunks on a twin env running the numpy reference of the control layer (C kernels "
            "off; its physics checked bit-identical to the recording too), timed in the same rotation"
        )
        head = f"{'case':8s} {'ref tick/s':>11s} {'ref env/replay':>22s} {'C speed-up over ref':>24s}"
        _print_head(head)
        for name, case in paired["cases"].items():
            print(
                f"{name:8s} {case['reference_ticks_per_s']:11.0f} "
                f"{_with_quartiles(case, 'reference_ratio_env_over_replay')} "
                f"{_with_quartiles(case, 'speedup_over_reference', 'x'):>24s}"
            )

    print("\nper-part profile of one env step under cProfile (us per env step, % of env.step)")
    names = list(result["profile"])
    labels: list[str] = []
    for name in names:
        for label in result["profile"][name]["parts"]:
            if label not in labels:
                labels.append(label)
    print(f"{'part':44s}" + "".join(f"{n:>20s}" for n in names))
    for label in labels:
        shown = "  " + label.split("/", 1)[1] if "/" in label else label
        row = f"{shown:44s}"
        for name in names:
            part = result["profile"][name]["parts"].get(label)
            cell = f"{part['us_per_env_step']:10.0f} {100 * part['fraction_of_step']:6.1f} % " if part else ""
            row += f"{cell:20s}"
        print(row)
    profiles = [result["profile"][name] for name in names]

    def cells(label: str, cell: Callable[[dict[str, Any]], str]) -> None:
        print(f"{label:44s}" + "".join(cell(p) for p in profiles))

    def share(us: float, fraction: float) -> str:
        return f"{us:10.0f} {100 * fraction:6.1f} % "

    cells("env.step total", lambda p: share(p["us_per_env_step"], 1.0))
    cells(
        "mj_step us per call (raw: " + format(1e6 / raw, ".1f") + ")",
        lambda p: f"{p['parts']['mj_step']['us_per_call']:10.1f}{'':10s}",
    )
    cells("everything but mj_step", lambda p: share(p["overhead_us_per_env_step"], p["overhead_fraction"]))
    print("the same stream without the profiler (mj_step by MuJoCo's clock):")
    cells("  env.step", lambda p: f"{p['unprofiled']['us_per_env_step']:10.0f}{'':10s}")
    cells("  mj_step us per call", lambda p: f"{p['unprofiled']['mj_step_us_per_call']:10.1f}{'':10s}")
    cells(
        "  everything but mj_step",
        lambda p: share(p["unprofiled"]["overhead_us_per_env_step"], p["unprofiled"]["overhead_fraction"]),
    )

    vec = result["vec"]
    print(
        f"\nSB3 vector envs, random actions ({vec['cores']} cores available, {vec['vec_seconds']:g} s "
        f"simulated per env):"
    )
    for name, label in (("dummy_1", "DummyVecEnv   x1"), ("subproc_2", "SubprocVecEnv x2")):
        v = vec[name]
        print(
            f"  {label}: {v['env_steps_per_s']:7.1f} env steps/s median, "
            f"{v['env_steps_per_s_best']:7.1f} best of {len(v['env_steps_per_s_runs'])}"
        )
    print(f"  speed-up: {vec['speedup']:.2f}x median, {vec['speedup_best']:.2f}x best-of")
