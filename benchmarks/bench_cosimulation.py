"""Benchmark of the co-simulation loop (issue 9): the default scenario against no-op FMUs, side by side.

Run:  python benchmarks/bench_cosimulation.py [--stop-time T] [--repeat N] [--json FILE] [--no-process] [--contact]

Measured in this one process, interleaved (each configuration once per round, ``--repeat`` rounds, the best
round of each kept), with the same master loop and the same connections, CSV rows every 10 ms. The no-op FMUs
are built on the same slave kit (bogie_core.slave_kit) with exactly the contracts' variables and a step that
does nothing, so the ratio is the cost of the physics over the FMI plumbing:

1. the default scenario at its communication step (10 ms, first-order-hold track inputs);
2. no-op FMUs with the same interfaces (and the same slave kit) at the same step and the same connections:
   the FMI plumbing alone;
3. the old configuration: 1 ms with zero-order hold (the slopes unconnected), and its no-op run;

then, once, the whole ``bogie run`` process (interpreter start-up, FMU loading, the run, the plots).
The loop figures are the master's ``loop_wall_time_s`` (the stepping loop with its CSV rows; start-up and
clean-up are printed separately as the run's whole wall time).

Targets (issue 9): the default loop >= 50x real time on the 2-core machine when idle, and <= 1.5x the no-op
run at the same step.

``--contact`` (issue 12) measures instead the default scenario with the linear contact, its no-op twin and the
same scenario with the vehicle's ``contact = nonlinear``, interleaved: target, a nonlinear co-simulation step
at most 2x a linear one.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bogie.cosim.build import build_fmus, build_script_fmu  # noqa: E402
from bogie.cosim.scenarios import DEFAULT_STEP_SIZE, default_scenario, run_system  # noqa: E402

NOOP = {"vehicle": "NoopVehicle", "track": "NoopTrack", "controller": "NoopController"}
OUTPUT_INTERVAL = 0.01


def build_noop(dest: Path) -> dict:
    from bogie.cosim.fmu_binary import patch_fmu

    here = Path(__file__).resolve().parent / "noop"
    out = {}
    for comp in NOOP:
        script = here / f"noop_{comp}_slave.py"
        out[comp] = patch_fmu(build_script_fmu(script, dest, [ROOT / "bogie_core"]))
    return out


def timed_run(system, out_dir):
    t0 = time.perf_counter()
    res = run_system(system, out_dir, output_interval=OUTPUT_INTERVAL, progress=False)
    return {"wall_s": time.perf_counter() - t0, "loop_s": res.summary["loop_wall_time_s"],
            "steps": res.summary["steps"], "simulated_s": res.summary["simulated_time_s"],
            "step_size_s": res.summary["step_size_s"], "input_hold": res.summary["input_hold"]}


def noop_of(system, noop):
    """``system`` with every component replaced by its no-op twin (``noop``: component name -> FMU path)."""
    return replace(system, components=tuple(replace(c, fmu_path=str(noop[c.name]), parameters={})
                                            for c in system.components))


def interleaved_best(configs, repeat, tmp):
    """Each configuration once per round, ``repeat`` rounds; the best round of each, with its real-time factor
    and cost per step [us]."""
    best = {}
    for r in range(repeat):
        for label, system in configs.items():
            m = timed_run(system, tmp / f"out_{label}_{r}")
            if label not in best or m["loop_s"] < best[label]["loop_s"]:
                best[label] = m
    for m in best.values():
        m["real_time_factor"] = m["simulated_s"] / m["loop_s"]
        m["us_per_step"] = 1e6 * m["loop_s"] / m["steps"]
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stop-time", type=float, default=None, help="simulated time [s] (default: the whole route)")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved rounds (default 3; the best is kept)")
    ap.add_argument("--json", metavar="FILE", help="also write the figures to FILE")
    ap.add_argument("--no-process", action="store_true", help="skip the whole `bogie run` process")
    ap.add_argument("--contact", action="store_true",
                    help="linear against nonlinear contact (issue 12) instead of the old 1 ms configuration")
    args = ap.parse_args(argv)
    if args.contact:
        return contact_benchmark(args)
    tmp = Path(tempfile.mkdtemp(prefix="bogie_bench_"))
    fmus = tmp / "fmus"
    build_fmus(fmus)
    noop = build_noop(tmp / "noop")
    configs = {}
    for label, changes in (("default", {}), ("old-1ms", {"step_size": 1e-3, "input_hold": "zero-order"})):
        system = default_scenario(fmus, **changes)
        if args.stop_time:
            system = replace(system, stop_time=args.stop_time)
        configs[label] = system
        configs[f"{label}-noop"] = noop_of(system, noop)
    best = interleaved_best(configs, args.repeat, tmp)
    result = {"configurations": best, "output_interval_s": OUTPUT_INTERVAL, "repeat": args.repeat,
              "ratio_to_noop": best["default"]["loop_s"] / best["default-noop"]["loop_s"],
              "ratio_to_noop_old": best["old-1ms"]["loop_s"] / best["old-1ms-noop"]["loop_s"],
              "speed_up_over_old": best["old-1ms"]["loop_s"] / best["default"]["loop_s"],
              "targets": {"real_time_factor_min": 50.0, "ratio_to_noop_max": 1.5}}
    d = best["default"]
    print(f"default scenario: {d['simulated_s']:.2f} s simulated; CSV rows every {OUTPUT_INTERVAL:g} s; "
          f"best of {args.repeat} interleaved rounds")
    print(f"  {'configuration':<34} {'steps':>7} {'loop [s]':>9} {'us/step':>8} {'x real time':>12} {'run [s]':>8}")
    names = {"default": f"default ({DEFAULT_STEP_SIZE * 1e3:g} ms, first-order hold)",
             "default-noop": f"  no-op FMUs, same step", "old-1ms": "old (1 ms, zero-order hold)",
             "old-1ms-noop": "  no-op FMUs, same step"}
    for label, m in best.items():
        print(f"  {names[label]:<34} {m['steps']:>7} {m['loop_s']:>9.3f} {m['us_per_step']:>8.1f} "
              f"{m['real_time_factor']:>12.1f} {m['wall_s']:>8.2f}")
    print(f"  default / no-op at {DEFAULT_STEP_SIZE * 1e3:g} ms: {result['ratio_to_noop']:.2f} (target <= 1.5); "
          f"old / no-op at 1 ms: {result['ratio_to_noop_old']:.2f}")
    print(f"  default loop: {d['real_time_factor']:.1f}x real time (target >= 50x); "
          f"{result['speed_up_over_old']:.1f}x faster than the old 1 ms configuration")
    if not args.no_process:
        out = tmp / "out_process"
        t0 = time.perf_counter()
        proc = subprocess.run([str(Path(sys.executable).parent / "bogie"), "run", "--out", str(out), "--json",
                               "--no-progress", "--fmu-dir", str(fmus)] +
                              (["--stop-time", str(args.stop_time)] if args.stop_time else []),
                              capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
        summary = json.loads(proc.stdout)
        result["process"] = {"wall_s": wall, "run_wall_s": summary["wall_time_s"],
                             "loop_s": summary["loop_wall_time_s"], "real_time_factor": summary["real_time_factor"],
                             "simulated_s": summary["simulated_time_s"]}
        print(f"  whole `bogie run` process (start-up, FMU loading, run, plots): {wall:.2f} s for "
              f"{summary['simulated_time_s']:.2f} s simulated ({summary['simulated_time_s'] / wall:.1f}x real time); "
              f"its master run {summary['wall_time_s']:.2f} s, its loop {summary['loop_wall_time_s']:.2f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    return result


def contact_benchmark(args):
    """Linear against nonlinear contact, side by side (see the module docstring)."""
    tmp = Path(tempfile.mkdtemp(prefix="bogie_bench_"))
    fmus = tmp / "fmus"
    build_fmus(fmus)
    noop = build_noop(tmp / "noop")
    configs = {}
    for label, changes in (("linear", {}), ("nonlinear", {"contact": "nonlinear"})):
        system = default_scenario(fmus, **changes)
        if args.stop_time:
            system = replace(system, stop_time=args.stop_time)
        configs[label] = system
    configs["linear-noop"] = noop_of(configs["linear"], noop)
    best = interleaved_best(configs, args.repeat, tmp)
    ratio = best["nonlinear"]["loop_s"] / best["linear"]["loop_s"]
    result = {"configurations": best, "output_interval_s": OUTPUT_INTERVAL, "repeat": args.repeat,
              "nonlinear_over_linear": ratio, "targets": {"nonlinear_over_linear_max": 2.0}}
    print(f"default scenario, linear against nonlinear contact: {best['linear']['simulated_s']:.2f} s simulated; "
          f"CSV rows every {OUTPUT_INTERVAL:g} s; best of {args.repeat} interleaved rounds")
    print(f"  {'configuration':<34} {'steps':>7} {'loop [s]':>9} {'us/step':>8} {'x real time':>12}")
    for label, m in best.items():
        print(f"  {label:<34} {m['steps']:>7} {m['loop_s']:>9.3f} {m['us_per_step']:>8.1f} "
              f"{m['real_time_factor']:>12.1f}")
    print(f"  nonlinear / linear step: {ratio:.2f} (target <= 2)")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
