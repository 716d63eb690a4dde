"""Benchmark of the nonlinear-contact analyses (issue 12), measured side by side in one run.

Run:  python benchmarks/bench_nonlinear.py [--vehicles conventional model-1-set-2 model-2-set-2]
                                            [--friction 0.3] [--conicity 0.1] [--no-contact-angle]
                                            [--plot out/bifurcation.png] [--json FILE]

1. Nonlinear critical speed (stepped decelerating run, bogie.analysis.nonlinear) of each vehicle at one
   friction coefficient and conicity, beside the linear critical speed and the time it takes.
   Target (issue 12): one vehicle's nonlinear critical speed in < 60 s on this machine.
2. Cost of one integration step, h = 2 ms, conventional vehicle at 300 km/h: the nonlinear integrator
   (vehicle_fmu.nonlinear) against the linear VehicleSimulator.step, as a ratio (best of 5, alternating).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bogie.analysis.nonlinear import (  # noqa: E402
    conicity_report,
    initial_disturbance,
    nonlinear_critical_speed,
)
from bogie.analysis.plots import plot_bifurcation  # noqa: E402
from bogie.analysis.stability import critical_speed  # noqa: E402
from bogie.units import KMH  # noqa: E402
from vehicle_fmu.assembly import build_vehicle  # noqa: E402
from vehicle_fmu.contact import ContactParameters, nonlinear_contact  # noqa: E402
from vehicle_fmu.nonlinear import NonlinearVehicleIntegrator  # noqa: E402
from vehicle_fmu.parameters import vehicle_parameters  # noqa: E402
from vehicle_fmu.time_domain import FREE, VehicleSimulator  # noqa: E402


def step_cost(n_steps=1000, h=2e-3, repeat=5):
    """Best-of-``repeat`` time of one step [us], linear VehicleSimulator and nonlinear integrator alternating."""
    params = vehicle_parameters("conventional")
    model = build_vehicle(params, "free")
    v = 300 * KMH
    best_lin = best_nl = float("inf")
    for _ in range(repeat):
        sim = VehicleSimulator(params, v, 0.1, initial_joint_b=FREE)
        sim.x = initial_disturbance(params, 3e-3)
        sim.step(h)  # builds the configuration cache
        t0 = time.perf_counter()
        for _ in range(n_steps):
            sim.step(h)
        best_lin = min(best_lin, (time.perf_counter() - t0) / n_steps)
        it = NonlinearVehicleIntegrator(model, v, 0.1, nonlinear_contact(params, 0.1), h, relinearise_tolerance=None)
        it.set_state(initial_disturbance(params, 3e-3))
        it.step()
        t0 = time.perf_counter()
        it.run(n_steps)
        best_nl = min(best_nl, (time.perf_counter() - t0) / n_steps)
    return {"linear_step_us": best_lin * 1e6, "nonlinear_step_us": best_nl * 1e6, "ratio": best_nl / best_lin}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vehicles", nargs="+", default=["conventional"], help="presets (default: conventional)")
    ap.add_argument("--friction", type=float, default=0.3)
    ap.add_argument("--conicity", type=float, default=0.1)
    ap.add_argument("--joint-b", default="free", choices=("free", "locked"))
    ap.add_argument("--no-contact-angle", action="store_true",
                    help="leave out the contact-angle (gravitational stiffness) term of the tread")
    ap.add_argument("--plot", metavar="PNG", help="write the bifurcation diagram")
    ap.add_argument("--json", metavar="FILE", help="also write the figures to FILE")
    args = ap.parse_args(argv)
    contact = ContactParameters(friction=args.friction, contact_angle_term=not args.no_contact_angle)
    results, figures = [], {"critical_speed": []}
    rep = conicity_report(vehicle_parameters(args.vehicles[0]), args.conicity, contact,
                          [1e-3, 2e-3, 3e-3, 4e-3, 5e-3, 6e-3])
    figures["equivalent_conicity"] = rep
    print("equivalent conicity (harmonic balance) at 1..6 mm: "
          + ", ".join(f"{v:.3f}" for v in rep["equivalent_conicity"])
          + f"; pure-rolling radius within the clearance {rep['pure_rolling_radius_m']:.0f} m")
    for preset in args.vehicles:
        model = build_vehicle(vehicle_parameters(preset), args.joint_b)
        t0 = time.perf_counter()
        lin = critical_speed(model, args.conicity)
        t_lin = time.perf_counter() - t0
        t0 = time.perf_counter()
        r = nonlinear_critical_speed(model, args.conicity, contact)
        t_nl = time.perf_counter() - t0
        results.append(r)
        v_nl = None if r.nonlinear_critical_speed is None else r.nonlinear_critical_speed / KMH
        v_lin = None if lin.critical_speed is None else round(lin.critical_speed / KMH, 1)
        entry = {"vehicle": preset, "joint_b": args.joint_b, "conicity": args.conicity, "friction": args.friction,
                 "contact_angle_term": contact.contact_angle_term,
                 "nonlinear_critical_speed_kmh": v_nl, "linear_critical_speed_kmh": v_lin,
                 "bifurcation": r.bifurcation,
                 "floor_speed_kmh": None if r.floor_speed is None else r.floor_speed / KMH,
                 "stages": len(r.stages), "nonlinear_s": t_nl, "linear_s": t_lin, "target_s": 60.0,
                 "met": t_nl < 60.0}
        figures["critical_speed"].append(entry)
        vtxt = "none (died out at the start speed)" if v_nl is None else f"{v_nl:.1f} km/h"
        floor = ("" if r.floor_speed is None
                 else f", {r.bifurcation}; amplitude floor reached at {r.floor_speed / KMH:.1f} km/h")
        print(f"{preset:15s} joint B {args.joint_b}: nonlinear critical speed {vtxt} "
              f"(linear {v_lin} km/h{floor}), {len(r.stages)} stages, {t_nl:.1f} s "
              f"(linear {t_lin * 1e3:.0f} ms); target < 60 s: {'met' if t_nl < 60 else 'NOT met'}")
        for s in r.stages:
            print(f"    {s.speed / KMH:6.1f} km/h  amplitude {s.amplitude * 1e3:6.3f} mm "
                  f"(converging to {s.converged_amplitude * 1e3:6.3f})  {s.frequency:5.2f} Hz  "
                  f"flange {s.max_flange_force / 1e3:6.1f} kN  {'persists' if s.persists else 'dies out'}")
    cost = step_cost()
    figures["step_cost"] = cost
    print(f"one step (h = 2 ms, conventional, 300 km/h): linear VehicleSimulator {cost['linear_step_us']:.0f} us, "
          f"nonlinear integrator {cost['nonlinear_step_us']:.0f} us, ratio {cost['ratio']:.1f}")
    if args.plot:
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        plot_bifurcation(results, args.plot, title=f"lambda = {args.conicity:g}, mu = {args.friction:g}")
        print(f"bifurcation diagram: {args.plot}")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
