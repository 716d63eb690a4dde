"""Benchmark: jittered against exact communication steps, for the track and the vehicle FMU (issue 8).

Run:  python benchmarks/bench_exchange.py [--steps N] [--step-size H]

Hosts such as fmpy-style loops and libcosim step with ``h = t_next - t``: the
step size then differs from the nominal one in its last bits from step to step.
Each FMU is run twice side by side in one process, on fresh instances, for the
same number of steps: once with the bit-identical step ``h`` at ``t0 + n h``,
once with ``t_n = t0 + n h`` and the jittered step ``t_{n+1} - t_n``; the two
runs alternate in blocks so that the machine's noise hits both alike. Also
timed: the track's first step at a 0.1 s step without a stop time (fmpy's
default step; it took 8.5 s when the look-ahead ran 2000 steps past the route).

Target (issue 8): jittered steps cost at most 1.3x exact steps per step.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bogie.cosim.build import build_fmu  # noqa: E402

T0 = 5.0  # s: a start time whose grid times have last-bit jitter at a 1 ms step
BLOCK = 250  # steps per alternating block


def _instance(path, name, stop_time):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
    slave.instantiate()
    slave.setupExperiment(startTime=T0, stopTime=stop_time)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    return slave


def side_by_side(path, steps, h):
    """Seconds per step with exact and with jittered steps (alternating blocks), and the jitter seen."""
    stop = T0 + (steps + 1) * h
    exact, jittered = _instance(path, "exact", stop), _instance(path, "jittered", stop)
    do_exact, do_jittered = exact.fmi2DoStep, jittered.fmi2DoStep
    c_exact, c_jittered = exact.component, jittered.component
    wall = {"exact": 0.0, "jittered": 0.0}
    distinct = set()
    for start in range(0, steps, BLOCK):
        block = range(start, min(start + BLOCK, steps))
        t = time.perf_counter()
        for n in block:
            do_exact(c_exact, T0 + n * h, h, 1)
        wall["exact"] += time.perf_counter() - t
        t = time.perf_counter()
        for n in block:
            t_n = T0 + n * h
            do_jittered(c_jittered, t_n, (T0 + (n + 1) * h) - t_n, 1)
        wall["jittered"] += time.perf_counter() - t
        distinct.update((T0 + (n + 1) * h) - (T0 + n * h) for n in block)
    for s in (exact, jittered):
        s.terminate()
        s.freeInstance()
    return wall["exact"] / steps, wall["jittered"] / steps, len(distinct)


def first_large_step(track_path, h=0.1):
    slave = _instance(track_path, "large", None)
    t = time.perf_counter()
    slave.doStep(currentCommunicationPoint=T0, communicationStepSize=h)
    first = time.perf_counter() - t
    slave.terminate()
    slave.freeInstance()
    return first


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=5000, help="steps per run (default 5000)")
    ap.add_argument("--step-size", type=float, default=1e-3, help="nominal step [s] (default 0.001)")
    ap.add_argument("--json", metavar="FILE", help="also write the figures to FILE")
    args = ap.parse_args(argv)
    dest = Path(tempfile.mkdtemp(prefix="bogie_bench_exchange_"))
    result = {"steps": args.steps, "step_size_s": args.step_size, "target_ratio_max": 1.3}
    for name in ("BogieTrack", "BogieVehicle"):
        path = build_fmu(name, dest)
        exact, jittered, n_sizes = side_by_side(path, args.steps, args.step_size)
        result[name] = {"us_per_step_exact": 1e6 * exact, "us_per_step_jittered": 1e6 * jittered,
                        "ratio": jittered / exact, "distinct_jittered_step_sizes": n_sizes}
        print(f"{name:13s}: exact {1e6 * exact:7.1f} us/step, jittered {1e6 * jittered:7.1f} us/step "
              f"({n_sizes} distinct step sizes): ratio {jittered / exact:.2f} (target <= 1.3)")
    first = first_large_step(dest / "BogieTrack.fmu")
    result["track_first_step_0.1s_no_stop_time_s"] = first
    print(f"track, first step of 0.1 s without a stop time: {first * 1e3:.1f} ms")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
