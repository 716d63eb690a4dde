"""The ``bogie`` command line.

Every analysis prints a table; ``--json`` prints one JSON object on stdout
instead and ``--plot FILE.png`` writes a figure. Bad input gives one error
line naming the culprit and exit status 2.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from bogie.analysis.limits import MAX_GRID_POINTS, grid_problems, limit_problems
from bogie.analysis.curving import necessary_conicity, perfect_steering_report, steady_curving
from bogie.analysis.ride import ride_response
from bogie.analysis.stability import critical_speed, critical_speed_map, minimum_conicities, root_locus
from bogie.analysis.transition import kinematic_transition, thesis_transition_route
from bogie.cli import cosim, sweep
from bogie.studies.axes import MAX_CASES, parse_axis
from bogie.studies.executors import process_pool, terminate_pool
from bogie.units import KMH, KN, MM, MRAD, to_kmh_rounded
from bogie_core.errors import BogieError, ParameterError
from vehicle_fmu.contact import CONTACT_PARAMETER_SPECS, contact_parameters
from vehicle_fmu.assembly import LOCKED_FORMS, build_vehicle, locked_yaw_stiffnesses
from vehicle_fmu.parameters import (
    DERIVED_PARAMETERS,
    PARAMETER_SPECS,
    PRESETS,
    effective_stiffnesses,
    get_preset,
    parameter_source,
    parse_override,
    unknown_parameter_message,
    vehicle_parameters,
)

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it


# ------------------------------------------------------------------ shared options

def _vehicle_options(p, default_preset="model-1-set-2"):
    g = p.add_argument_group("vehicle")
    g.add_argument("--vehicle", default=default_preset, metavar="PRESET",
                   help=f"parameter preset: {', '.join(PRESETS)} (default {default_preset})")
    g.add_argument("--locked", action="store_true",
                   help="lock joint B of every steering lever: the conventional form of Model I/II (Sec. 7.2)")
    g.add_argument("--locked-form", choices=LOCKED_FORMS, metavar="FORM",
                   help="reading of the locked form (with --locked): levers = the explicit levers held, as the "
                        "vehicle FMU's joint B does (default); thesis = the thesis's conventional vehicle, "
                        "k_ppsi = b^2*k_w per wheelset and one k_spsi = k_ppsi/alpha per bogie (Sec. 7.2). "
                        "They differ for Model I only (two carbody rods a bogie)")
    g.add_argument("--alpha", type=float, metavar="A",
                   help="yaw-stiffness ratio k_ppsi/k_spsi of the locked form, ke kept at the preset value "
                        "(Eq. 7-2b, 7-3b; sets k_b = k_w/A, so Model I's locked levers, two carbody rods a bogie, "
                        "give k_ppsi/k_spsi = A/2 and --locked-form thesis gives A); Model I/II only")
    g.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter in SI units, e.g. --set k_py=10e6, or a derived one ("
                        + ", ".join(DERIVED_PARAMETERS) + "), e.g. --set ke1=5e7 (repeatable; "
                        "`bogie presets --show PRESET` lists names and units)")


def _conicity_option(p, default):
    p.add_argument("--conicity", type=_positive("--conicity"), nargs="+", default=default, metavar="L",
                   help=f"equivalent conicity(ies) [-] (default {' '.join(f'{c:g}' for c in default)})")


def _output_options(p):
    g = p.add_argument_group("output")
    g.add_argument("--json", action="store_true", help="print one JSON object on stdout instead of a table")
    g.add_argument("--plot", metavar="FILE.png", help="also write a PNG figure")


def _contact_options(p, what):
    g = p.add_argument_group("contact model (issue 12)")
    g.add_argument("--contact", choices=("linear", "nonlinear"), default="linear",
                   help="wheel-rail contact: linear = the thesis's model (conical wheels, linear Kalker creep, no "
                        "flange; default, unchanged); nonlinear = rising conicity, flange contact, saturating "
                        f"creep (docs/nonlinear-contact.md): {what}")
    g.add_argument("--friction", type=_positive("--friction"), metavar="MU",
                   help="wheel-rail friction coefficient [-] of the nonlinear contact (default "
                        f"{CONTACT_PARAMETER_SPECS['friction'].default:g}; same as --set friction=MU). --set also "
                        "takes the other contact parameters: " + ", ".join(CONTACT_PARAMETER_SPECS)
                        + " (SI; `bogie presets --contact` lists them)")


def _split_contact_set(args):
    """(vehicle --set items, contact overrides {name: value}) of the command line."""
    vehicle, contact = [], {}
    for text in args.set:
        name, _, value = text.partition("=")
        if "=" in text and name.strip() in CONTACT_PARAMETER_SPECS:
            try:
                contact[name.strip()] = float(value)
            except ValueError:
                raise ParameterError(f"malformed --set {text!r}: value {value.strip()!r} is not a number") from None
        else:
            vehicle.append(text)
    return vehicle, contact


def _contact(args):
    """The command's ContactParameters (None with --contact linear); every bad value named at once."""
    _, overrides = _split_contact_set(args)
    if getattr(args, "friction", None) is not None:
        if "friction" in overrides:
            raise ParameterError("--friction and --set friction=... both given; keep one")
        overrides["friction"] = args.friction
    if getattr(args, "contact", "linear") == "linear":
        if overrides:
            raise ParameterError(f"{', '.join(sorted(overrides))}: contact parameter(s) of the nonlinear contact; "
                                 "add --contact nonlinear")
        return None
    return contact_parameters(overrides)


def _build(args):
    vehicle_set, contact_set = _split_contact_set(args)
    if contact_set and not hasattr(args, "contact"):
        raise ParameterError(f"{', '.join(sorted(contact_set))}: contact parameter(s); bogie {args.command} has no "
                             "--contact (curving, transition and stability have)")
    overrides = dict(parse_override(s) for s in vehicle_set)
    params = vehicle_parameters(args.vehicle, overrides, alpha=args.alpha)
    if args.locked and not params.vehicle_type.startswith("model"):
        raise ParameterError(f"--locked applies to Model I/II presets (they have levers); {args.vehicle!r} has none")
    if args.locked_form is not None and not args.locked:
        raise ParameterError(f"--locked-form {args.locked_form} applies to the locked form: add --locked")
    return build_vehicle(params, "locked" if args.locked else "free", args.locked_form or "levers")


def _positive(name):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"{name} must be > 0, got {text}")
        return v

    return conv


def _integer(name):
    def conv(text):
        try:
            return int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None

    return conv


def _number(name):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text}")
        return v

    return conv


def _check_plot_path(args):
    """Check --plot before any computation (nothing computed is lost to a bad path); returns the file to write.

    A folder (existing, or written with a trailing slash) gets ``COMMAND.png`` inside it; the file's folder
    must exist and be writable.
    """
    if not getattr(args, "plot", None):
        return None
    given = args.plot
    path = Path(given)
    if path.is_dir() or given.endswith(("/", os.sep)):
        path = path / f"{args.command}.png"
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ParameterError(f"--plot {given}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise ParameterError(f"--plot {given}: cannot write {path} (no write permission)")
    args.plot = str(path)
    return args.plot


_LABELS = {"conicity": "--conicity", "radius": "--radius", "cant_deficiency": "--cant-deficiency",
           "speed_kmh": "--speed-kmh", "vmax_kmh": "--vmax-kmh", "scan_step_kmh": "--scan-step-kmh",
           "tolerance_kmh": "--tolerance-kmh", "n_freq": "--n-freq", "f_min": "--f-min", "f_max": "--f-max",
           "transition_step": "--step"}


def _check_limits(args, **values):
    """Refuse (ParameterError, every problem at once) inputs outside the plausibility limits of bogie.analysis.limits."""
    problems = limit_problems(values, _LABELS)
    if args.command == "stability":
        problems += grid_problems(vmax=args.vmax_kmh, scan_step=args.scan_step_kmh,
                                  labels={"scan": "--vmax-kmh / --scan-step-kmh"})
    if args.command == "transition":
        span = args.lead_in + args.length + args.curve_length
        problems += grid_problems(span=span, step=args.step, labels={"distance": "--step"})
        if args.step > args.length / 10:
            problems.append(f"--step {args.step:g} m must be <= --length / 10 = {args.length / 10:g} m, so that "
                            "the transition is resolved")
    if args.command == "ride" and args.f_min >= args.f_max:
        problems.append(f"--f-min ({args.f_min:g}) must be below --f-max ({args.f_max:g}) [Hz]")
    if problems:
        raise ParameterError(problems)
    _check_plot_path(args)


def _describe(model):
    p = model.params
    form = ""
    if model.n_levers:
        form = ", joint B locked (conventional form)" if model.joint_b == "locked" else ", joint B free (perfect steering)"
    elif model.locked_form == "thesis":
        form = ", joint B locked (conventional form, the thesis's reading: one k_spsi a bogie)"
    return f"{p.vehicle_type}{form}"


def _emit_json(obj):
    def default(o):
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, (np.floating, np.integer)):
            return o.item()
        raise TypeError(f"not JSON serialisable: {type(o).__name__}")

    json.dump(obj, sys.stdout, indent=1, default=default)
    sys.stdout.write("\n")


def _fmt(v, spec="9.3f"):
    return " " * 9 if v is None else format(v, spec)


# ------------------------------------------------------------------ presets

_LOCKED_FORM_NOTE = {"levers": "explicit levers held, as the FMU's joint B (default)",
                     "thesis": "the thesis's conventional vehicle, --locked-form thesis"}


def _locked_forms(params) -> dict:
    """Both readings' locked-form yaw stiffnesses (Models I/II; empty for vehicles without levers)."""
    if not params.vehicle_type.startswith("model"):
        return {}
    out = {}
    for form in LOCKED_FORMS:
        try:
            out[form] = locked_yaw_stiffnesses(params, form)
        except ParameterError as exc:  # the thesis's reading needs k_bo = k_bi
            out[form] = {"error": str(exc)}
    return out


def cmd_presets(args):
    if args.contact:
        specs = CONTACT_PARAMETER_SPECS
        if args.json:
            _emit_json({"contact_parameters": {n: {"value": s.default, "unit": s.unit, "description": s.description,
                                                   "source": s.source} for n, s in specs.items()}})
            return
        print("contact parameters of --contact nonlinear (set with --set NAME=VALUE, SI; the flange clearance is "
              "the vehicle parameter flange_clearance)")
        for n, s in specs.items():
            print(f"  {n:19s} {s.default:14.6g} {s.unit:5s} {s.description}  [{s.source}]")
        return
    if args.show:
        preset = get_preset(args.show)
        params = vehicle_parameters(args.show)
        if args.json:
            _emit_json({"name": preset.name, "vehicle_type": preset.vehicle_type, "description": preset.description,
                        "parameters": {n: {"value": getattr(params, n), "unit": s.unit, "description": s.description,
                                           "source": parameter_source(args.show, n)}
                                       for n, s in PARAMETER_SPECS.items()},
                        "effective_stiffnesses": effective_stiffnesses(params),
                        "locked_forms": _locked_forms(params)})
            return
        print(f"{preset.name}: {preset.description} (type {preset.vehicle_type})")
        for n, s in PARAMETER_SPECS.items():
            print(f"  {n:17s} {getattr(params, n):14.6g} {s.unit:10s} {s.description}  [{parameter_source(args.show, n)}]")
        for k, v in effective_stiffnesses(params).items():
            print(f"  {k:17s} {v:14.6g} {'N/m':10s} derived: effective linkage stiffness (Eq. 3-1/3-4)")
        for form, st in _locked_forms(params).items():
            if "error" in st:
                print(f"  locked form {form:6s}: {st['error']}")
                continue
            print(f"  locked form {form:6s}: k_ppsi {st['k_ppsi_outboard']:.6g} (outboard), {st['k_ppsi_inboard']:.6g} "
                  f"(inboard) N*m/rad a wheelset, k_spsi {st['k_spsi']:.6g} N*m/rad a bogie, "
                  f"k_ppsi/k_spsi = {st['alpha']:.6g}  [Sec. 7.2; {_LOCKED_FORM_NOTE[form]}]")
        return
    if args.json:
        _emit_json({"presets": [{"name": p.name, "vehicle_type": p.vehicle_type, "description": p.description}
                                for p in PRESETS.values()]})
        return
    for p in PRESETS.values():
        print(f"{p.name:15s} {p.vehicle_type:13s} {p.description}")


# ------------------------------------------------------------------ curving

def _nonlinear_curving_report(r) -> dict:
    """A NonlinearCurvingResult at the report edge (mm, mrad, kN)."""
    return {"radius_m": r.radius, "conicity": r.conicity, "cant_deficiency_rad": r.cant_deficiency,
            "lateral_displacement_mm": (r.lateral_displacement / MM).tolist(),
            "attack_angle_mrad": (r.attack_angle / MRAD).tolist(),
            "linear_lateral_displacement_mm": (r.linear_lateral_displacement / MM).tolist(),
            "flange_contact": [bool(v) for v in r.flange_contact], "flange_force_kN": (r.flange_force / KN).tolist(),
            "derailment_quotient": r.derailment_quotient.tolist(),
            "max_derailment_quotient": float(r.derailment_quotient.max()), "nadal_limit": r.nadal_limit,
            "wheel_load_kN": r.Q / KN, "pure_rolling_radius_m": r.pure_rolling_radius}


def cmd_curving(args):
    _check_limits(args, radius=args.radius, conicity=args.conicity, cant_deficiency=args.cant_deficiency)
    model = _build(args)
    contact = _contact(args)
    if contact is not None:
        bad = [R for R in args.radius if R <= 0]
        if bad:
            raise ParameterError(f"--radius {bad[0]:g}: the nonlinear steady curving takes left-hand curves "
                                 "(R > 0); the vehicle is symmetric, give |R|")
    results = [steady_curving(model, R, lam, args.cant_deficiency) for R in args.radius for lam in args.conicity]
    nonlinear = None
    if contact is not None:
        from bogie.analysis.nonlinear import nonlinear_steady_curving

        nonlinear = [nonlinear_steady_curving(model, R, lam, args.cant_deficiency, contact)
                     for R in args.radius for lam in args.conicity]
    clearance = args.flange_clearance_mm * 1e-3
    lam_n = {R: necessary_conicity(model, R, args.cant_deficiency, clearance) for R in args.radius}
    ps = perfect_steering_report(model)
    if args.plot:
        from bogie.analysis.plots import plot_curving  # matplotlib: loaded only for --plot

        plot_curving([r for r in results if r.radius == args.radius[0]], args.plot,
                     f"{args.vehicle}: steady curving, R = {args.radius[0]:g} m, phi_d = {args.cant_deficiency:g}")
    if args.json:
        out = {"vehicle": args.vehicle, "form": _describe(model), "flange_clearance_mm": args.flange_clearance_mm,
               "necessary_conicity": {f"{R:g}": v for R, v in lam_n.items()}, **ps}
        if len(results) == 1:
            out.update(results[0].to_dict())
        else:
            out["results"] = [r.to_dict() for r in results]
        if nonlinear is not None:
            out["contact"] = "nonlinear"
            out["contact_parameters"] = dataclasses.asdict(contact)
            out["nonlinear"] = ([_nonlinear_curving_report(r) for r in nonlinear] if len(nonlinear) > 1
                                else _nonlinear_curving_report(nonlinear[0]))
        _emit_json(out)
        return
    print(f"steady curving: {args.vehicle} ({_describe(model)}), cant deficiency {args.cant_deficiency:g} rad")
    print(f"degeneracy P of E = {ps['nullity']}, perfect steering condition F_E = 0: "
          f"{'satisfied' if ps['perfect_steering'] else 'not satisfied'}")
    for r in results:
        print(f"\nR = {r.radius:g} m, conicity {r.conicity:g}  (pure rolling line {r.pure_rolling / MM:.3f} mm"
              f"{', FLANGE CONTACT' if r.flange_contact else ''})")
        print("  wheelset   lateral [mm]   attack [mrad]   resultant creepage [-]")
        for i in range(4):
            print(f"  {i + 1:8d}   {r.lateral_displacement[i] / MM:12.4f}   {r.attack_angle[i] / MRAD:13.5f}   "
                  f"{r.resultant_creepage[i]:.3e}")
        for name, ang, jb in zip(r.lever_names, r.lever_angles, r.joint_b_displacement):
            print(f"  lever {name:14s} angle {ang / MRAD:9.4f} mrad, joint B shift {jb / MM:8.3f} mm")
    for R, v in lam_n.items():
        txt = "none up to 2.0 (flange contact)" if v is None else f"{v:.4f}"
        print(f"\nnecessary conicity for {args.flange_clearance_mm:g} mm flange clearance on R = {R:g} m: {txt}")
    for r in nonlinear or ():
        print(f"\nnonlinear contact (mu = {contact.friction:g}): R = {r.radius:g} m, conicity {r.conicity:g}, "
              f"pure-rolling radius of the tread {r.pure_rolling_radius:.0f} m"
              f"{', FLANGE CONTACT' if r.flange_contact.any() else ', no flange contact'}")
        print("  wheelset   lateral [mm]   linear [mm]   attack [mrad]   flange force [kN]   Y/Q")
        for i in range(4):
            print(f"  {i + 1:8d}   {r.lateral_displacement[i] / MM:12.4f}   {r.linear_lateral_displacement[i] / MM:11.4f}"
                  f"   {r.attack_angle[i] / MRAD:13.5f}   {r.flange_force[i] / KN:17.3f}   {r.derailment_quotient[i]:.3f}")
        print(f"  max Y/Q {r.derailment_quotient.max():.3f} against the Nadal limit {r.nadal_limit:.3f} "
              f"(flange angle {math.degrees(contact.flange_angle):g} deg)")


# ------------------------------------------------------------------ transition

def _nonlinear_transition_report(r) -> dict:
    """A NonlinearTransitionResult at the report edge (km/h, mm, kN)."""
    d = r.to_dict()
    return {"speed_kmh": r.speed / KMH, "conicity": r.conicity,
            "max_abs_lateral_displacement_mm": [v / MM for v in d["max_abs_lateral_displacement_m"]],
            "linear_max_abs_lateral_displacement_mm": [v / MM for v in d["linear_max_abs_lateral_displacement_m"]],
            "flange_contact_distance_m": d["flange_contact_distance_m"],
            "max_flange_force_kN": d["max_flange_force_N"] / KN, "max_derailment_quotient": d["max_derailment_quotient"]}


def cmd_transition(args):
    _check_limits(args, conicity=args.conicity, cant_deficiency=args.cant_deficiency, transition_step=args.step)
    model = _build(args)
    contact = _contact(args)
    route = thesis_transition_route(args.length, args.y_l, lead_in=args.lead_in, curve_length=args.curve_length)
    results = [kinematic_transition(model, lam, route, step=args.step, cant_deficiency=args.cant_deficiency)
               for lam in args.conicity]
    nonlinear = None
    if contact is not None:
        from bogie.analysis.nonlinear import nonlinear_transition

        nonlinear = [nonlinear_transition(model, lam, route, speed=args.speed_kmh * KMH, contact=contact,
                                          cant_deficiency=args.cant_deficiency) for lam in args.conicity]
    if args.plot:
        from bogie.analysis.plots import plot_transition  # matplotlib: loaded only for --plot

        plot_transition(results, args.plot, f"{args.vehicle}: kinematic state on the cubic parabola "
                                            f"(L = {args.length:g} m, y_L = {args.y_l:g} m)")
    every = max(1, int(round(args.print_every / args.step)))
    if args.json:
        out = {"vehicle": args.vehicle, "form": _describe(model), "length_m": args.length, "y_L_m": args.y_l,
               "transition_start_m": args.lead_in, "results": [r.to_dict() for r in results]}
        if nonlinear is not None:
            out["contact"] = "nonlinear"
            out["contact_parameters"] = dataclasses.asdict(contact)
            out["nonlinear"] = [_nonlinear_transition_report(r) for r in nonlinear]
        _emit_json(out)
        return
    print(f"kinematic state along the cubic parabola: {args.vehicle} ({_describe(model)}), L = {args.length:g} m, "
          f"y_L = {args.y_l:g} m, transition starts at {args.lead_in:g} m")
    for r in results:
        print(f"\nconicity {r.conicity:g}: distance = carbody-centre position [m]")
        print("  distance   " + "  ".join(f"y_w{i} [mm]" for i in range(1, 5)) + "  "
              + "  ".join(f"psi_w{i} [mrad]" for i in range(1, 5)))
        for j in range(0, len(r.distance), every):
            ys = "  ".join(f"{v:9.3f}" for v in r.lateral_displacement[j] / MM)
            ps = "  ".join(f"{v:13.4f}" for v in r.attack_angle[j] / MRAD)
            print(f"  {r.distance[j]:8.1f}   {ys}  {ps}")
        print(f"  max |y| = {np.abs(r.lateral_displacement).max() / MM:.3f} mm, "
              f"max |attack| = {np.abs(r.attack_angle).max() / MRAD:.4f} mrad")
    for r in nonlinear or ():
        d = _nonlinear_transition_report(r)
        print(f"\nnonlinear contact (mu = {contact.friction:g}), dynamic run at {d['speed_kmh']:g} km/h, "
              f"conicity {r.conicity:g}; beside it the same run with the linear contact")
        print("  wheelset   max |y| nonlinear [mm]   max |y| linear [mm]")
        for i in range(4):
            print(f"  {i + 1:8d}   {d['max_abs_lateral_displacement_mm'][i]:22.3f}   "
                  f"{d['linear_max_abs_lateral_displacement_mm'][i]:19.3f}")
        print(f"  flange contact over {d['flange_contact_distance_m']:.1f} m, max flange force "
              f"{d['max_flange_force_kN']:.2f} kN, max Y/Q {d['max_derailment_quotient']:.3f}")


# ------------------------------------------------------------------ stability

def _map_axis(spec, what, spacing):
    """One --map axis NAME START STOP N, through the one axis parser of the studies.

    ``spacing`` is the CLI's --map-spacing: ``linear``, ``log``, or ``auto`` (the default: log for an
    axis whose ends are both > 0 and more than 50x apart, linear otherwise), decided here and passed
    to the parser as an explicit ``log``.
    """
    name, start, stop, n = spec
    try:
        start, stop, n = float(start), float(stop), int(n)
    except ValueError:
        raise ParameterError(f"--map {what} axis {spec!r}: START and STOP must be numbers and N an integer") from None
    if name not in PARAMETER_SPECS and name not in DERIVED_PARAMETERS and name != "conicity":
        raise ParameterError(f"--map {what} axis: {unknown_parameter_message(name)}")
    if n < 2:
        raise ParameterError(f"--map {what} axis {name}: N must be >= 2, got {n}")
    log = spacing == "log" or (spacing == "auto" and start > 0 and stop > 0
                               and max(start, stop) / min(start, stop) > 50)
    problems = []
    values, _ = parse_axis(name, {"start": start, "stop": stop, "num": n, "log": log}, problems)
    if problems:
        raise ParameterError([f"--map {what} {p}" for p in problems])
    return name, np.array(values)


def _bifurcation_report(r) -> dict:
    """A BifurcationResult at the report edge (km/h, mm, kN)."""
    speeds, amplitudes = r.branch()
    return {"conicity": r.conicity, "friction": r.friction,
            "nonlinear_critical_speed_kmh": to_kmh_rounded(r.nonlinear_critical_speed),
            "bifurcation": r.bifurcation, "linear_critical_speed_kmh": to_kmh_rounded(r.linear_critical_speed),
            "floor_speed_kmh": to_kmh_rounded(r.floor_speed), "speed_tolerance_kmh": r.speed_tolerance / KMH,
            "branch": {"speed_kmh": (speeds / KMH).tolist(), "amplitude_mm": (amplitudes / MM).tolist()},
            "max_flange_force_kN": max((s.max_flange_force for s in r.stages), default=0.0) / KN}


def _cmd_stability_nonlinear(args, model, contact, kw):
    from bogie.analysis.nonlinear import nonlinear_critical_speed

    results = [critical_speed(model, lam, **kw) for lam in args.conicity]
    bif = [nonlinear_critical_speed(model, lam, contact, speed_step=args.speed_step_kmh * KMH,
                                    speed_tolerance=args.nonlinear_tolerance_kmh * KMH, linear=lin)
           for lam, lin in zip(args.conicity, results)]
    if args.plot:
        from bogie.analysis.plots import plot_bifurcation  # matplotlib: loaded only for --plot

        plot_bifurcation(bif, args.plot, f"{args.vehicle} ({_describe(model)}): hunting limit cycles, "
                                         f"mu = {contact.friction:g}")
    if args.json:
        _emit_json({"vehicle": args.vehicle, "form": _describe(model), "vmax_kmh": args.vmax_kmh,
                    "results": [r.to_dict() for r in results], "contact": "nonlinear",
                    "contact_parameters": dataclasses.asdict(contact),
                    "nonlinear": [_bifurcation_report(b) for b in bif]})
        return
    print(f"critical speed of {args.vehicle} ({_describe(model)}): linear (eigenvalues, scan to {args.vmax_kmh:g} "
          f"km/h) and nonlinear (decelerating run, mu = {contact.friction:g})")
    print("  conicity   linear [km/h]   nonlinear [km/h]   bifurcation     max flange force [kN]")
    for r, b in zip(results, bif):
        d = _bifurcation_report(b)
        lin = "stable" if r.critical_speed is None else f"{to_kmh_rounded(r.critical_speed):.1f}"
        nl = "none" if b.nonlinear_critical_speed is None else f"{d['nonlinear_critical_speed_kmh']:.1f}"
        print(f"  {r.conicity:8.4f}   {lin:>13s}   {nl:>16s}   {str(b.bifurcation or '-'):14s}  "
              f"{d['max_flange_force_kN']:10.2f}")
    print("  (supercritical: the limit cycle shrinks to nothing at the linear critical speed; subcritical: it "
          "persists below it)")


def _check_map_size(spec):
    """Refuse a --map naming one axis twice or with more cases than a sweep may have (the one limit MAX_CASES)."""
    problems = []
    if spec[0] == spec[4]:
        problems.append(f"--map names the axis {spec[0]} twice: give two different axes")
    try:
        n = int(spec[3]) * int(spec[7])
    except ValueError:
        n = None
    if n is not None and n > MAX_CASES:
        problems.append(f"--map asks for {spec[3]} x {spec[7]} = {n} cases, more than the limit of {MAX_CASES} "
                        "(as for sweeps)")
    if problems:
        raise ParameterError(problems)


def cmd_stability(args):
    _check_limits(args, conicity=args.conicity, vmax_kmh=args.vmax_kmh, scan_step_kmh=args.scan_step_kmh,
                  tolerance_kmh=args.tolerance_kmh)
    if args.map:
        _check_map_size(args.map)
    model = _build(args)
    contact = _contact(args)
    kw = dict(vmax=args.vmax_kmh * KMH, scan_step=args.scan_step_kmh * KMH, tolerance=args.tolerance_kmh * KMH)
    if contact is not None:
        if args.map or args.root_locus:
            raise ParameterError(f"{'--map' if args.map else '--root-locus'} is a linear analysis: drop it or "
                                 "use --contact linear")
        _cmd_stability_nonlinear(args, model, contact, kw)
        return
    if args.map:
        xname, xs = _map_axis(args.map[:4], "first", args.map_spacing)
        yname, ys = _map_axis(args.map[4:], "second", args.map_spacing)
        map_kw = dict(conicity=args.conicity[0], joint_b=model.joint_b, locked_form=model.locked_form, **kw)
        if args.workers > 1:
            pool = process_pool(args.workers, spawn=False)  # no FMU here: fork is safe and quicker
            try:
                cmap = critical_speed_map(model.params, xname, xs, yname, ys, executor=pool, **map_kw)
            except BaseException:  # Ctrl-C or an error: end the workers now, do not wait for the queued cases
                terminate_pool(pool)
                raise
            pool.shutdown()
        else:
            cmap = critical_speed_map(model.params, xname, xs, yname, ys, **map_kw)
        if args.plot:
            from bogie.analysis.plots import plot_map  # matplotlib: loaded only for --plot

            plot_map(cmap, args.plot, f"{args.vehicle} ({_describe(model)}): critical speed [km/h]")
        if args.json:
            _emit_json({"vehicle": args.vehicle, "form": _describe(model), "map": cmap.to_dict()})
            return
        print(f"critical speed [km/h] of {args.vehicle} ({_describe(model)}); rows {yname}, columns {xname}"
              + ("" if "conicity" in (xname, yname) else f", conicity {args.conicity[0]:g}") + "; '-' = stable")
        print(f"{yname:>12s} | " + " ".join(f"{x:9.3g}" for x in xs))
        for y, row in zip(ys, cmap.critical_speed):
            print(f"{y:12.4g} | " + " ".join("        -" if np.isnan(v) else f"{to_kmh_rounded(v):9.1f}" for v in row))
        return
    results = [critical_speed(model, lam, **kw) for lam in args.conicity]
    mins = minimum_conicities(model.params) if model.joint_b == "free" else {}
    locus = None
    if args.root_locus or args.plot:
        speeds = np.linspace(args.vmax_kmh / 200, args.vmax_kmh, 200) * KMH
        locus = root_locus(model, args.conicity[0], speeds)
        locus["conicity"] = args.conicity[0]
    if args.plot:
        from bogie.analysis.plots import plot_stability  # matplotlib: loaded only for --plot

        plot_stability(results, locus, args.plot, f"{args.vehicle} ({_describe(model)})")
    if args.json:
        out = {"vehicle": args.vehicle, "form": _describe(model), "vmax_kmh": args.vmax_kmh,
               "results": [r.to_dict() for r in results], "minimum_conicities": mins}
        if args.root_locus:
            out["root_locus"] = {"conicity": locus["conicity"], "speeds_kmh": locus["speeds"] / KMH,
                                 "real": locus["real"], "frequency_hz": locus["frequency_hz"]}
        _emit_json(out)
        return
    print(f"critical speed of {args.vehicle} ({_describe(model)}), scan to {args.vmax_kmh:g} km/h")
    print("  conicity   critical speed [km/h]   instability            mode")
    for r in results:
        v = "stable" if r.critical_speed is None else f"{to_kmh_rounded(r.critical_speed):.1f}"
        where = "both bogies" if (r.mode and r.mode.bogie == "both") else f"the {r.mode.bogie if r.mode else ''} bogie"
        mode = "" if r.mode is None else (f"{r.mode.nature}, critical mode in {where}"
                                          + (f", {r.mode.frequency_hz:.2f} Hz" if r.critical_speed else ""))
        print(f"  {r.conicity:8.4f}   {v:>21s}   {str(r.instability or '-'):21s}  {mode}")
    if mins:
        print(f"analytic minimum conicities: xi = {mins['xi']:.4f} ({mins['xi_equation']}), "
              f"zeta_bar = {mins['zeta_bar']:.4f} ({mins['zeta_bar_equation']})")
    if args.root_locus:
        print(f"\nroot locus at conicity {locus['conicity']:g}: largest real part [1/s] versus speed")
        for v, re in zip(locus["speeds"][::20] / KMH, locus["real"][::20]):
            print(f"  {v:7.1f} km/h  {re.max():+.4f}")


# ------------------------------------------------------------------ ride

def cmd_ride(args):
    _check_limits(args, speed_kmh=args.speed_kmh, conicity=args.conicity, n_freq=args.n_freq, f_min=args.f_min,
                  f_max=args.f_max)
    model = _build(args)
    results = [ride_response(model, v * KMH, lam, track=args.track, f_min=args.f_min, f_max=args.f_max, n_freq=args.n_freq)
               for v in args.speed_kmh for lam in args.conicity]
    if args.plot:
        from bogie.analysis.plots import plot_ride  # matplotlib: loaded only for --plot

        plot_ride(results[:1], args.plot, f"{args.vehicle} ({_describe(model)}), track {args.track}")
    if args.json:
        out = {"vehicle": args.vehicle, "form": _describe(model)}
        if len(results) == 1:
            out.update(results[0].to_dict())
        else:
            out["results"] = [r.to_dict() for r in results]
        _emit_json(out)
        return
    print(f"ride: {args.vehicle} ({_describe(model)}), track PSD {args.track}, {args.f_min:g}-{args.f_max:g} Hz")
    for r in results:
        d = r.to_dict()
        print(f"\nspeed {d['speed_kmh']:g} km/h, conicity {r.conicity:g}")
        print("  point   weighted rms [mg] (1/3 octave, Eq. 5-7)   (continuous Wd)")
        for k in "ABCDE":
            print(f"  {k:5s}   {d['weighted_rms_mg'][k]:12.3f}                        "
                  f"{d['weighted_rms_continuous_mg'][k]:10.3f}")
        print("  stroke rms [mm]: " + ", ".join(f"{k} {v:.3f}" for k, v in d["stroke_rms_mm"].items()))


# ------------------------------------------------------------------ parser

def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="bogie",
        description="Lateral dynamics of perfect-steering bogie vehicles (W. Li's thesis): analyses, FMUs and "
                    "co-simulation. Units are SI unless an option name says otherwise.")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("presets", help="list the parameter presets, or --show one with units and sources")
    p.add_argument("--show", metavar="PRESET", help="print every parameter of PRESET with unit and source")
    p.add_argument("--contact", action="store_true",
                   help="print the nonlinear contact's parameters with unit, default and source")
    p.add_argument("--json", action="store_true", help="JSON output")
    p.set_defaults(func=cmd_presets)

    p = sub.add_parser("curving", help="steady state on a uniform curve (Eq. 2-19)",
                       description="Per-wheelset lateral displacement from the track centre, attack angle and "
                                   "resultant creepage, lever angles, and the necessary conicity for a flange "
                                   "clearance, on uniform curves (Li, thesis, Ch. 3). JSON: a single case puts "
                                   "lateral_displacement_mm and attack_angle_mrad (wheelsets 1-4) at the top "
                                   "level; several cases go to 'results'.")
    _vehicle_options(p)
    p.add_argument("--radius", type=_number("--radius"), nargs="+", default=[200.0], metavar="R",
                   help="curve radius [m], + = left-hand (default 200)")
    p.add_argument("--cant-deficiency", type=_number("--cant-deficiency"), default=0.0, metavar="PHI",
                   help="cant deficiency phi_d [rad] (Sec. 3.4: -0.11 inboard, 0.053 outboard; default 0)")
    _conicity_option(p, [0.3])
    p.add_argument("--flange-clearance-mm", type=_positive("--flange-clearance-mm"), default=5.0,
                   help="flange clearance for the necessary conicity [mm] (default 5)")
    _contact_options(p, "the nonlinear steady state (flange contact, flange force, Y/Q against Nadal) beside "
                        "the linear one; left-hand curves (R > 0)")
    _output_options(p)
    p.set_defaults(func=cmd_curving)

    p = sub.add_parser("transition", help="kinematic state along the cubic-parabola transition (Eq. 2-24)",
                       description="Wheelset lateral displacement and attack angle versus distance in the "
                                   "kinematic state (v -> 0) through straight -> cubic parabola (Eq. 2-6..2-9) "
                                   "-> uniform curve at the parabola's end radius (Li, thesis, Sec. 3.5).")
    _vehicle_options(p)
    _conicity_option(p, [0.1, 0.3])
    p.add_argument("--length", type=_positive("--length"), default=100.0, help="transition length L [m] (default 100)")
    p.add_argument("--y-l", type=_positive("--y-l"), default=5.7, help="end offset y_L [m] (default 5.7, R ~ 305 m)")
    p.add_argument("--lead-in", type=_positive("--lead-in"), default=100.0, help="straight before it [m] (default 100)")
    p.add_argument("--curve-length", type=_positive("--curve-length"), default=150.0,
                   help="uniform curve after it [m] (default 150)")
    p.add_argument("--cant-deficiency", type=_number("--cant-deficiency"), default=0.0, help="phi_d [rad] (default 0)")
    p.add_argument("--step", type=_positive("--step"), default=0.5, help="output spacing [m] (default 0.5)")
    p.add_argument("--print-every", type=_positive("--print-every"), default=10.0,
                   help="table row spacing [m] (default 10)")
    _contact_options(p, "also a dynamic run along the route with the rising conicity beside the same run with the "
                        "linear contact (Sec. 3.5's conjecture), at --speed-kmh")
    p.add_argument("--speed-kmh", type=_positive("--speed-kmh"), default=72.0,
                   help="speed of the nonlinear dynamic run [km/h] (default 72 = 20 m/s; --contact nonlinear only)")
    _output_options(p)
    p.set_defaults(func=cmd_transition)

    p = sub.add_parser("stability", help="eigenvalues, critical speed, instability class, maps, minimum conicities",
                       description="Critical speed versus conicity by bracketing and bisection to --tolerance-kmh, "
                                   "with the instability class of Sec. 4.3 (low-speed / dynamic-low-conicity / "
                                   "conventional; divergent or oscillatory; leading, trailing or both bogies); "
                                   "root-locus data; two-parameter maps (--map) over any parameter, ke1/ke2/ke3/"
                                   "alpha or conicity; the analytic minimum conicities of Sec. 4.4.2. JSON: "
                                   "'results' holds conicity, critical_speed_kmh (null = stable to --vmax-kmh, "
                                   "0 = unstable from rest) and instability.")
    _vehicle_options(p)
    _conicity_option(p, [0.05, 0.1, 0.15, 0.2, 0.25, 0.3])
    p.add_argument("--vmax-kmh", type=_positive("--vmax-kmh"), default=540.0, help="scan limit [km/h] (default 540)")
    p.add_argument("--scan-step-kmh", type=_positive("--scan-step-kmh"), default=10.0,
                   help="bracketing grid [km/h] (default 10)")
    p.add_argument("--tolerance-kmh", type=_positive("--tolerance-kmh"), default=0.1,
                   help="bisection tolerance [km/h] (default 0.1)")
    p.add_argument("--root-locus", action="store_true", help="also output eigenvalues versus speed (first conicity)")
    p.add_argument("--map", nargs=8, metavar=("X", "X0", "X1", "NX", "Y", "Y0", "Y1", "NY"),
                   help="critical-speed map over two parameters, e.g. --map ke1 1e6 1e9 50 ke2 1e6 1e9 50 "
                        "(spacing: --map-spacing)")
    p.add_argument("--map-spacing", choices=("auto", "linear", "log"), default="auto",
                   help="spacing of the --map axes: linear, log, or auto (default: log for an axis whose ends "
                        "are > 0 and more than 50x apart, else linear)")
    p.add_argument("--workers", type=int, default=2, help="processes for --map (default 2)")
    _contact_options(p, "also the nonlinear critical speed (lowest speed of a persisting hunting limit cycle, "
                        "from a stepped decelerating run) and its bifurcation class; --plot draws the bifurcation "
                        "diagram. Some 10-30 s per conicity")
    p.add_argument("--speed-step-kmh", type=_positive("--speed-step-kmh"), default=10.0,
                   help="deceleration step of the nonlinear run [km/h] (default 10)")
    p.add_argument("--nonlinear-tolerance-kmh", type=_positive("--nonlinear-tolerance-kmh"), default=0.5,
                   help="final bracket of the nonlinear critical speed [km/h] (default 0.5)")
    _output_options(p)
    p.set_defaults(func=cmd_stability)

    p = sub.add_parser("ride", help="frequency-domain ride: PSDs, ISO 2631 weighted rms, strokes (Ch. 5)",
                       description="Lateral acceleration PSDs at points A-E (Eq. 5-1) and primary/secondary "
                                   "strokes (Eq. 5-4, 5-5) from the track PSDs (Eq. 2-35..2-42); ISO 2631 "
                                   "weighted rms per one-third-octave band (Table 5.1, Eq. 5-7) and with the "
                                   "continuous Wd filter. Note: Sec. 5.3 adds c_spsi = 1e6 to Model I "
                                   "(--set c_spsi=1e6).")
    _vehicle_options(p)
    p.add_argument("--speed-kmh", type=_positive("--speed-kmh"), nargs="+", default=[200.0], metavar="V",
                   help="speed(s) [km/h] (default 200)")
    _conicity_option(p, [0.1])
    p.add_argument("--track", default="thesis", help="track PSD: thesis (Table 2.3) or fra1..fra6 (default thesis)")
    p.add_argument("--f-min", type=_positive("--f-min"), default=0.1, help="lowest frequency [Hz] (default 0.1)")
    p.add_argument("--f-max", type=_positive("--f-max"), default=100.0, help="highest frequency [Hz] (default 100)")
    p.add_argument("--n-freq", type=_integer("--n-freq"), default=2000, help="frequency points (default 2000)")
    _output_options(p)
    p.set_defaults(func=cmd_ride)

    cosim.add_commands(sub)
    sweep.add_commands(sub)
    return ap


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status = args.func(args)
    except KeyboardInterrupt:  # Ctrl-C: one line, the shell's status for SIGINT (a sweep keeps its finished cases)
        print(f"bogie {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # e.g. `bogie ... | head`
        return 0
    except OSError as exc:  # a file that cannot be written or read (full disk, permissions): one line
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"bogie {args.command}: error:{where} {exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BogieError as exc:  # the deliberate bad-input errors (bogie_core.errors); anything else is a bug
        problems = getattr(exc, "problems", None)
        msg = "; ".join(problems) if problems else (str(exc) or type(exc).__name__)
        msg = " ".join(part.strip() for part in msg.splitlines() if part.strip())  # one line
        print(f"bogie {args.command}: error: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return status or 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
