"""Benchmark of the nonlinear-contact analyses (issue 12), measured side by side in one run.

Run:  python benchmarks/bench_nonlinear.py [--vehicles conventional model-1-set-2 model-2-set-2]
                                            [--friction 0.3] [--conicity 0.1] [--no-contact-angle]
                                            [--plot out/bifurcation.png] [--json FILE]

1. Nonlinear critical speed (stepped decelerating run, bogie.analysis.nonlinear) of each vehicle at one
   friction coefficient and conicity, beside the linear critical speed and the time it takes.
   Target (issue 12): one vehicle's nonlinear critical speed in < 60 s on this machine.
2. Cost of one integration step, h = 2 ms, conventional vehicle at 300 km/h: the nonlinear integrator
   (vehicle_fmu.nonlinear) against the linear VehicleSimulator.step, as a ratio (best of 5, alternating).
3. Co-simulation-like vehicle step (issue 12 target: "a nonlinear co-simulation step costs at most 2x a
   linear one"): what the vehicle FMU's step does, set_input_vector(u, commands, forces, slopes) then
   step(10 ms), with the first-order-hold inputs (values and slopes) the track FMU sends
   (track_fmu.track_model.TrackModel, FRA class-6 irregularities, seed 1, from 20 m): the default scenario's
   vehicle (Model II Set 2, lambda = 0.2, joint B free) on the default route at 80 km/h, and the
   conventional vehicle (lambda = 0.1) through the turnout (R = 190 m without transition) at 40 km/h, where
   it runs on its flanges: NonlinearVehicleSimulator with ContactParameters() against the linear
   VehicleSimulator on the same inputs, whole route, alternating, best of 5. Printed in us a step with the
   ratio, and the extra cost of the nonlinear step against the whole co-simulation step (master + track +
   vehicle + controller, ~250 us at 10 ms on this machine, from benchmarks/bench_cosimulation.py) -- the
   co-simulation-level ratio is (250 + extra) / 250.
   ``--cosim-only`` runs this section alone.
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


def route_inputs(params, speed, h, route="default", irregularities="fra6", seed=1, start_distance=20.0):
    """The track FMU's first-order-hold outputs for the vehicle on ``route``: (U, S), each (n, 37) in
    VEHICLE_REAL_INPUTS order, the values at t_k = k h and their slopes over [t_k, t_k + h], until the
    carbody is 30 m short of the route's end (the default scenario's stop time)."""
    import numpy as np

    from bogie_core.names import SLOPE_PREFIX, VEHICLE_REAL_INPUTS
    from track_fmu.routes import parse_route
    from track_fmu.track_model import TrackModel

    n = int((parse_route(route).length - 30.0 - start_distance) / speed / h)
    track = TrackModel({"route": route, "irregularities": irregularities, "seed": seed, "speed": speed,
                        "start_distance": start_distance, "communication_step": h, "a": params.a, "l0": params.l0},
                       0.0, n * h)
    out = track.outputs_on_grid(0.0, h, 0, n)
    U = np.stack([out[name] for name in VEHICLE_REAL_INPUTS], axis=1)
    S = np.stack([out[SLOPE_PREFIX + name] for name in VEHICLE_REAL_INPUTS], axis=1)
    return U, S


def cosim_step_cost(preset="model-2-set-2", speed=80 * KMH, conicity=0.2, route="default", h=0.01, repeat=5,
                    joint_b=FREE, contact=None):
    """Best-of-``repeat`` cost of one vehicle-FMU-like step [us] over ``route``: linear VehicleSimulator and
    NonlinearVehicleSimulator alternating on the same first-order-hold inputs (section 3 of the module
    docstring); also the nonlinear run's largest wheelset displacement and flange contact share."""
    import numpy as np

    from vehicle_fmu.nonlinear import NonlinearVehicleSimulator

    params = vehicle_parameters(preset)
    U, S = route_inputs(params, speed, h, route)
    command = 0 if joint_b == FREE else 1
    commands, forces = [command] * 4, [0.0] * 4
    contact = contact or ContactParameters()
    best = {"linear": float("inf"), "nonlinear": float("inf")}
    y_max = flange_steps = 0
    for _ in range(repeat):
        for name in ("linear", "nonlinear"):
            # (the linear model leaves the track on the turnout's 190 m: no divergence stop, the cost is the same)
            if name == "linear":
                sim = VehicleSimulator(params, speed, conicity, initial_joint_b=joint_b, divergence_limit=1.0)
            else:
                sim = NonlinearVehicleSimulator(params, speed, conicity, contact, initial_joint_b=joint_b,
                                                divergence_limit=1.0)
            set_inputs, step = sim.set_input_vector, sim.step
            rows = [(U[k], S[k] if S[k].any() else None) for k in range(len(U))]  # as the slave hands them
            ys = np.empty((len(U), 4))
            t0 = time.perf_counter()
            for k, (u, slopes) in enumerate(rows):
                set_inputs(u, commands, forces, slopes)
                step(h)
                ys[k] = sim.x[0:8:2]  # (a copy of 4 values, in both loops)
            best[name] = min(best[name], (time.perf_counter() - t0) / len(U))
            if name == "nonlinear":
                y_rel = ys - (U[:, 29:33] + h * S[:, 29:33])  # from the track centre: less the alignment
                y_max = float(np.abs(y_rel).max())
                flange_steps = int((np.abs(y_rel) > params.flange_clearance).any(axis=1).sum())
    return {"vehicle": preset, "route": route, "joint_b": "free" if joint_b == FREE else "locked",
            "speed_kmh": speed / KMH,
            "conicity": conicity, "steps": len(U), "linear_step_us": best["linear"] * 1e6,
            "nonlinear_step_us": best["nonlinear"] * 1e6, "ratio": best["nonlinear"] / best["linear"],
            "extra_us": (best["nonlinear"] - best["linear"]) * 1e6, "max_wheelset_displacement_mm": y_max * 1e3,
            "flange_contact_share": flange_steps / len(U)}


def print_cosim_costs(figures):
    figures["cosim_step_cost"] = []
    for case in ({}, {"preset": "conventional", "speed": 40 * KMH, "conicity": 0.1, "route": "turnout"}):
        c = cosim_step_cost(**case)
        figures["cosim_step_cost"].append(c)
        print(f"co-simulation-like vehicle step ({c['vehicle']}, joint B {c['joint_b']}, {c['speed_kmh']:.0f} km/h, "
              f"lambda {c['conicity']:g}, {c['route']} route with FOH inputs, {c['steps']} steps of 10 ms): linear "
              f"{c['linear_step_us']:.1f} us, nonlinear {c['nonlinear_step_us']:.1f} us, ratio {c['ratio']:.1f}, "
              f"extra {c['extra_us']:.0f} us a step (co-simulation step ~250 us -> x{(250 + c['extra_us']) / 250:.2f}); "
              f"nonlinear run: max |y| {c['max_wheelset_displacement_mm']:.1f} mm, "
              f"{100 * c['flange_contact_share']:.0f} % of steps with a wheelset beyond the clearance")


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
    ap.add_argument("--cosim-only", action="store_true", help="only section 3 (co-simulation-like vehicle step)")
    args = ap.parse_args(argv)
    if args.cosim_only:
        figures = {}
        print_cosim_costs(figures)
        if args.json:
            Path(args.json).write_text(json.dumps(figures, indent=2))
        return 0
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
    print_cosim_costs(figures)
    if args.plot:
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        plot_bifurcation(results, args.plot, title=f"lambda = {args.conicity:g}, mu = {args.friction:g}")
        print(f"bifurcation diagram: {args.plot}")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
