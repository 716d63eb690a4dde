"""Benchmark of the analyses against naive baselines, measured side by side in one run.

Run:  python benchmarks/bench_analyses.py [--quick]

1. critical-speed table, lambda = 0.05 ... 0.30 (6 values), model-1-set-2:
   bracketing + bisection (batched eigenvalues) vs a fixed 1 km/h scan.
2. 50 x 50 critical-speed map over (ke1, ke2), model-1-set-2, lambda = 0.1:
   2 worker processes vs 1; the naive 1 km/h scan is timed on a 5 x 5 sub-grid
   and scaled to 2500 cases (it would take minutes in full).
3. ride spectrum with 2000 frequencies, model-2-set-2, 200 km/h, lambda = 0.1:
   batched solve vs the thesis's per-frequency explicit-inverse method.

Targets (issue 2): table < 0.5 s, map < 30 s on 2 cores, ride < 0.3 s.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bogie.analysis.ride import ride_response  # noqa: E402
from bogie.analysis.stability import critical_speed, critical_speed_map  # noqa: E402
from bogie.studies.executors import process_pool  # noqa: E402
from bogie.units import KMH  # noqa: E402
from bogie.verification.oracles import critical_speed_fixed_scan, ride_response_naive  # noqa: E402
from vehicle_fmu.assembly import build_vehicle  # noqa: E402
from vehicle_fmu.parameters import vehicle_parameters, with_values  # noqa: E402

CONICITIES = [0.05, 0.10, 0.15, 0.20, 0.25, 0.30]


def best_of(fn, repeat=3):
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="20 x 20 map instead of 50 x 50")
    ap.add_argument("--json", metavar="FILE", help="also write the figures to FILE")
    args = ap.parse_args(argv)
    results = {}

    model = build_vehicle(vehicle_parameters("model-1-set-2"))
    t_fast, table = best_of(lambda: [critical_speed(model, lam) for lam in CONICITIES])
    t_naive, naive = best_of(lambda: [critical_speed_fixed_scan(model, lam) for lam in CONICITIES], repeat=1)
    results["critical_speed_table"] = {"fast_s": t_fast, "naive_1kmh_scan_s": t_naive, "speedup": t_naive / t_fast,
                                       "target_s": 0.5,
                                       "critical_speeds_kmh": [None if r.critical_speed is None else
                                                               r.critical_speed / KMH for r in table],
                                       "naive_kmh": [None if v is None else v / KMH for v in naive]}
    print(f"critical-speed table (6 conicities): {t_fast:.3f} s   naive 1 km/h scan: {t_naive:.3f} s   "
          f"ratio {t_naive / t_fast:.1f}x   (target < 0.5 s)")

    n = 20 if args.quick else 50
    base = vehicle_parameters("model-1-set-2")
    ke = np.geomspace(1e6, 1e9, n)
    def on_pool():
        with process_pool(2, spawn=False) as pool:  # as bogie stability --map does
            return critical_speed_map(base, "ke1", ke, "ke2", ke, conicity=0.1, executor=pool)

    t2, _ = best_of(on_pool, repeat=1)
    t1, _ = best_of(lambda: critical_speed_map(base, "ke1", ke, "ke2", ke, conicity=0.1), repeat=1)
    sub = np.geomspace(1e6, 1e9, 5)

    def naive_subgrid():
        for y in sub:
            for x in sub:
                critical_speed_fixed_scan(build_vehicle(with_values(base, {"ke1": x, "ke2": y})), 0.1)

    t_sub, _ = best_of(naive_subgrid, repeat=1)
    t_naive_map = t_sub * (n * n) / 25
    results["critical_speed_map"] = {"grid": f"{n}x{n}", "two_workers_s": t2, "one_worker_s": t1,
                                     "parallel_speedup": t1 / t2, "naive_1kmh_scan_extrapolated_s": t_naive_map,
                                     "target_s": 30.0}
    print(f"critical-speed map {n}x{n}: 2 workers {t2:.2f} s, 1 worker {t1:.2f} s (x{t1 / t2:.2f}); "
          f"naive 1 km/h scan (5x5 timed, scaled) {t_naive_map:.0f} s   ratio {t_naive_map / t2:.0f}x   (target < 30 s)")

    ride_model = build_vehicle(vehicle_parameters("model-2-set-2"))
    t_ride, _ = best_of(lambda: ride_response(ride_model, 200.0 * KMH, 0.1, n_freq=2000))
    t_ride_naive, _ = best_of(lambda: ride_response_naive(ride_model, 200.0 * KMH, 0.1, n_freq=2000), repeat=1)
    results["ride_spectrum"] = {"n_freq": 2000, "batched_s": t_ride, "naive_per_frequency_s": t_ride_naive,
                                "speedup": t_ride_naive / t_ride, "target_s": 0.3}
    print(f"ride spectrum (2000 frequencies): {t_ride:.3f} s   naive per-frequency inverse: {t_ride_naive:.3f} s   "
          f"ratio {t_ride_naive / t_ride:.1f}x   (target < 0.3 s)")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return results


if __name__ == "__main__":
    main()
