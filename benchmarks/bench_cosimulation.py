"""Benchmark of the co-simulation: the default scenario against no-op FMUs with the same interfaces.

Run:  python benchmarks/bench_cosimulation.py [--stop-time T] [--step-size H]

Both runs use the same master loop (Jacobi, connected signals exchanged every
step through preallocated ctypes arrays, CSV rows every 10 ms), the same
connections and the same number of steps, measured side by side in one run.
The no-op FMUs are built on the same slave kit (bogie_core.slave_kit) with
exactly the contracts' variables and a step that does nothing, so the ratio is
the cost of the physics over the FMI plumbing.

Targets (issue 3): >= 50x real time at a 1 ms step, and <= 1.5x the no-op wall time.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bogie.cosim.build import build_fmus  # noqa: E402
from bogie.cosim.scenarios import default_scenario, run_system  # noqa: E402

NOOP = {"vehicle": "NoopVehicle", "track": "NoopTrack", "controller": "NoopController"}


def build_noop(dest: Path) -> dict:
    from pythonfmu.builder import FmuBuilder

    from bogie.cosim.fmu_binary import patch_fmu

    here = Path(__file__).resolve().parent / "noop"
    out = {}
    for comp, model in NOOP.items():
        script = here / f"noop_{comp}_slave.py"
        out[comp] = patch_fmu(FmuBuilder.build_FMU(script, dest=dest, project_files=[ROOT / "bogie_core"]))
    return out


def timed_run(system, out_dir):
    t0 = time.perf_counter()
    res = run_system(system, out_dir, output_interval=0.01, progress=False)
    return time.perf_counter() - t0, res.summary


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stop-time", type=float, default=None, help="simulated time [s] (default: the whole route)")
    ap.add_argument("--step-size", type=float, default=1e-3, help="communication step [s] (default 0.001)")
    ap.add_argument("--json", metavar="FILE", help="also write the figures to FILE")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="bogie_bench_"))
    fmus = tmp / "fmus"
    build_fmus(fmus)
    noop = build_noop(tmp / "noop")
    system = default_scenario(fmus, step_size=args.step_size)
    if args.stop_time:
        system = replace(system, stop_time=args.stop_time)
    noop_system = replace(system, components=tuple(
        replace(c, fmu_path=str(noop[c.name]), parameters={}) for c in system.components))
    wall_noop, _ = timed_run(noop_system, tmp / "out_noop")
    wall, summary = timed_run(system, tmp / "out_real")
    sim_t = summary["simulated_time_s"]
    steps = summary["steps"]
    result = {"simulated_time_s": sim_t, "steps": steps, "step_size_s": args.step_size,
              "wall_s": wall, "wall_noop_s": wall_noop, "real_time_factor": sim_t / wall,
              "real_time_factor_noop": sim_t / wall_noop, "ratio_to_noop": wall / wall_noop,
              "us_per_step": 1e6 * wall / steps, "us_per_step_noop": 1e6 * wall_noop / steps,
              "targets": {"real_time_factor_min": 50.0, "ratio_to_noop_max": 1.5}}
    print(f"default scenario: {sim_t:.2f} s simulated, {steps} steps of {args.step_size:g} s")
    print(f"  real FMUs : {wall:7.2f} s wall  ({result['us_per_step']:.0f} us/step, "
          f"{result['real_time_factor']:.1f}x real time; target >= 50x)")
    print(f"  no-op FMUs: {wall_noop:7.2f} s wall  ({result['us_per_step_noop']:.0f} us/step, "
          f"{result['real_time_factor_noop']:.1f}x real time)")
    print(f"  ratio real / no-op: {result['ratio_to_noop']:.2f}  (target <= 1.5)")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
