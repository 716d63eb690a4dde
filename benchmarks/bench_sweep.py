"""Benchmark of the sweep executors on a 50 x 50 critical-speed map (Model I Set 2 over ke1, ke2).

Runs the same study three times in this one process, each into a fresh folder, and prints the
wall-clock times and ratios:

1. the local process pool with 1 worker process,
2. the local process pool with 2 worker processes   (target: >= 1.7x faster than 1),
3. a Dask LocalCluster of 2 single-threaded worker processes (target: <= 1.3x the pool's time).

Each time includes starting the pool / cluster and writing the table (no plots). The three
tables must be identical. Usage::

    python benchmarks/bench_sweep.py [--n 50] [--conicity 0.1]

Exit status 1 when a target is missed.
"""
from __future__ import annotations

import argparse
import filecmp
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bogie.studies import run_study, study_from_dict  # noqa: E402  (after the checkout is on sys.path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50, help="grid points per axis (default 50)")
    ap.add_argument("--conicity", type=float, default=0.1)
    args = ap.parse_args(argv)
    study = study_from_dict({
        "name": f"bench-{args.n}x{args.n}", "analysis": "critical-speed", "preset": "model-1-set-2",
        "set": {"conicity": args.conicity},
        "axes": {"ke1": {"start": 1e6, "stop": 1e9, "num": args.n, "log": True},
                 "ke2": {"start": 1e6, "stop": 1e9, "num": args.n, "log": True}}})
    print(f"{study.n_cases} cases: critical speed of model-1-set-2 over ke1 x ke2 (log 1e6..1e9 N/m), "
          f"conicity {args.conicity}, scan 540 km/h in 10 km/h steps, bisection to 0.1 km/h; {os.cpu_count()} CPUs")
    root = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    runs = [("pool, 1 worker process", dict(executor="local", workers=1)),
            ("pool, 2 worker processes", dict(executor="local", workers=2)),
            ("Dask LocalCluster, 2 worker processes", dict(executor="dask", dask_address="local", workers=2))]
    times, tables = [], []
    for label, kw in runs:
        out = root / (label.split(",")[0].replace(" ", "_") + f"_{kw['workers']}")
        t = time.perf_counter()
        res = run_study(study, out, progress=False, plots=False, **kw)
        dt = time.perf_counter() - t
        times.append(dt)
        tables.append(res.csv_path)
        print(f"  {label:40s} {dt:7.2f} s   ({res.n_computed} cases, {res.n_failed} failed, "
              f"{1e3 * dt / res.n_cases:.2f} ms/case)")
    speedup = times[0] / times[1]
    dask_ratio = times[2] / times[1]
    same = all(filecmp.cmp(tables[0], p, shallow=False) for p in tables[1:])
    ok_speedup, ok_dask = speedup >= 1.7, dask_ratio <= 1.3
    print(f"speed-up of 2 processes over 1:        {speedup:5.2f}x  (target >= 1.7x: {'PASS' if ok_speedup else 'FAIL'})")
    print(f"Dask LocalCluster / process pool time: {dask_ratio:5.2f}x  (target <= 1.3x: {'PASS' if ok_dask else 'FAIL'})")
    print(f"tables identical: {same}")
    return 0 if (ok_speedup and ok_dask and same) else 1


if __name__ == "__main__":
    sys.exit(main())
