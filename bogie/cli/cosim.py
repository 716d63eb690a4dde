"""The co-simulation commands of ``bogie``: build-fmus, run, export-ssp."""
from __future__ import annotations

import json
import sys
from contextlib import contextmanager
from pathlib import Path

from bogie.cosim.build import DEFAULT_DEST, FMU_SOURCES
from bogie.units import KMH

EXIT_RUN_FAILED = 1


def add_commands(sub):
    p = sub.add_parser("build-fmus", help="build the FMUs from the sources into fmus/",
                       description="Build the vehicle, track and four controller FMUs (pythonfmu 0.7.0, FMI 2.0 "
                                   "co-simulation) into --dest. Each FMU ships its own physics package.")
    p.add_argument("--dest", default=str(DEFAULT_DEST), help=f"output folder (default {DEFAULT_DEST})")
    p.add_argument("--only", nargs="+", choices=list(FMU_SOURCES), help="build only these FMUs")
    p.set_defaults(func=cmd_build_fmus)

    for name in ("run", "export-ssp"):
        run = name == "run"
        p = sub.add_parser(
            name, help=("co-simulate a scenario (default: the built-in one) with the fmpy master" if run else
                        "write a scenario as an SSP 1.0 file (.ssp)"),
            description=("Co-simulate track, vehicle and controller FMUs with the fixed-step fmpy master. "
                         "SCENARIO is 'default' (a Model II vehicle with the curve-detection controller over "
                         "straight -> cubic transition -> 305 m curve -> transition -> straight on FRA class-6 "
                         "irregularities, 80 km/h) or an .ssp file. Results: DIR/results.csv (streamed), "
                         "DIR/summary.json, DIR/*.png. FMUs are built into fmus/ first if missing." if run else
                         "Write SCENARIO as an SSP 1.0 archive with its FMUs, runnable by other importers (Ecos)."))
        p.add_argument("scenario", nargs="?", default="default", help="'default' or a path to an .ssp file")
        if run:
            p.add_argument("--out", default="out", metavar="DIR", help="output folder (default ./out); an existing "
                                                                          "non-empty one is refused unless --overwrite")
            p.add_argument("--overwrite", action="store_true",
                           help="replace the results of an earlier run in --out (results.csv, summary.json, the PNGs)")
            p.add_argument("--json", action="store_true", help="print the JSON summary on stdout")
            p.add_argument("--no-plots", action="store_true", help="do not write the PNG plots")
            p.add_argument("--no-progress", action="store_true", help="no progress bar")
            p.add_argument("--output-interval", type=float, default=0.01, help="CSV row interval [s] (default 0.01)")
        else:
            p.add_argument("--out", required=True, metavar="FILE.ssp", help="SSP file to write")
        p.add_argument("--controller", metavar="FMU",
                       help="controller FMU to use: curve-detection, always-locked, always-free, curvature-preview or "
                            "a path to any FMU with the controller interface")
        p.add_argument("--fmu-dir", default=str(DEFAULT_DEST), help="where the FMUs are (default fmus/)")
        p.add_argument("--vehicle", metavar="PRESET", help="vehicle preset (default model-2-set-2)")
        p.add_argument("--set", default="", metavar="NAME=VALUE;...", help="vehicle parameter overrides")
        p.add_argument("--speed-kmh", type=float, help="speed [km/h] (default 80)")
        p.add_argument("--conicity", type=float, help="conicity (default 0.2)")
        p.add_argument("--route", help="route name or JSON (default: 'default')")
        p.add_argument("--irregularities", help="none, thesis, fra1..fra6 (default fra6)")
        p.add_argument("--seed", type=int, help="irregularity seed (default 1)")
        p.add_argument("--irregularity-lead-in", type=float, metavar="M",
                       help="length [m] over which the irregularities rise from zero to full size from the leading "
                            "wheelset's start position, so that the vehicle starts on the design track (default 0: "
                            "at full size from the start)")
        p.add_argument("--stop-time", type=float, help="stop time [s] (default: end of the route)")
        p.add_argument("--step-size", type=float, help="communication step [s] (default 0.01, with first-order-hold "
                                                       "track inputs; 0.001 is the former 1 ms mode)")
        p.add_argument("--input-hold", choices=("first-order", "zero-order"),
                       help="track inputs linear within a step (the slopes connected; default) or held over it")
        p.add_argument("--algorithm", choices=("jacobi", "gauss-seidel"), help="master algorithm (default jacobi)")
        g = p.add_argument_group("contact model (issue 12)")
        g.add_argument("--contact", choices=("linear", "nonlinear"),
                       help="the vehicle's wheel-rail contact: linear = the thesis's model (conical wheels, linear "
                            "Kalker creep, no flange; default, unchanged); nonlinear = rising conicity, flange "
                            "contact, saturating creep (docs/nonlinear-contact.md). The summary gives the flange "
                            "contact time, the largest flange force and Y/Q either way")
        g.add_argument("--friction", type=float, metavar="MU",
                       help="wheel-rail friction coefficient [-] of the nonlinear contact (default 0.3). --set also "
                            "takes the nonlinear contact's other parameters: flange_stiffness, flange_angle, "
                            "conicity_rise, tread_exponent, contact_angle_term (SI; `bogie presets --contact`)")
        g.add_argument("--contact-substeps", type=int, metavar="N",
                       help="internal steps of the nonlinear contact per communication step (default 1)")
        p.set_defaults(func=cmd_run if run else cmd_export_ssp)


def cmd_build_fmus(args):
    from bogie.cosim.build import build_fmus

    for name, path in build_fmus(args.dest, args.only).items():
        print(f"built {path}")


def _ensure_fmus(fmu_dir):
    from bogie.cosim.build import build_fmus

    fmu_dir = Path(fmu_dir)
    missing = [n for n in FMU_SOURCES if not (fmu_dir / f"{n}.fmu").is_file()]
    if missing:
        print(f"building {', '.join(missing)} into {fmu_dir} ...", file=sys.stderr)
        build_fmus(fmu_dir, missing)


#: How the CLI names the run options in its messages (:func:`bogie.cosim.scenarios.parameter_problems`).
OPTION_LABELS = {"speed": "--speed-kmh", "conicity": "--conicity", "preset": "--vehicle", "overrides": "--set",
                 "seed": "--seed", "step_size": "--step-size", "stop_time": "--stop-time",
                 "output_interval": "--output-interval", "contact": "--contact", "friction": "--friction",
                 "contact_overrides": "--set", "contact_substeps": "--contact-substeps",
                 "irregularity_lead_in": "--irregularity-lead-in"}


def _split_set(text: str) -> tuple:
    """(vehicle overrides, contact overrides) of ``--set NAME=VALUE;...``: the items naming a parameter of the
    nonlinear contact (:data:`vehicle_fmu.contact.CONTACT_PARAMETER_SPECS`) go to the vehicle FMU's
    ``contact_overrides``, the rest to its ``overrides``."""
    from vehicle_fmu.contact import CONTACT_PARAMETER_SPECS

    vehicle, contact = [], []
    for item in text.split(";"):
        if item.strip():
            name = item.partition("=")[0].strip()
            (contact if "=" in item and name in CONTACT_PARAMETER_SPECS else vehicle).append(item.strip())
    return ";".join(vehicle), ";".join(contact)


def _contact_changes(args) -> dict:
    """The contact options of the command line (none with the default, linear contact).

    Raises
    ------
    ParameterError
        Contact parameters (``--friction``, ``--contact-substeps``, contact items of ``--set``) without
        ``--contact nonlinear``; ``--friction`` and ``--set friction=...`` both given.
    """
    from bogie_core.errors import ParameterError

    contact_set = _split_set(args.set)[1] if args.set else ""
    names = [item.partition("=")[0].strip() for item in contact_set.split(";") if item]
    given = names + [flag for flag, v in (("--friction", args.friction), ("--contact-substeps",
                                                                           args.contact_substeps)) if v is not None]
    if (args.contact or "linear") == "linear":
        if given:
            raise ParameterError(f"{', '.join(given)}: parameter(s) of the nonlinear contact; add --contact nonlinear")
        return {"contact": "linear"} if args.contact else {}
    if "friction" in names:
        if args.friction is not None:
            raise ParameterError("--friction and --set friction=... both given; keep one")
        items = [i for i in contact_set.split(";") if i.partition("=")[0].strip() == "friction"]
        try:
            friction = float(items[-1].partition("=")[2])
        except ValueError:
            raise ParameterError(f"--set: malformed {items[-1]!r}: the value is not a number") from None
        contact_set = ";".join(i for i in contact_set.split(";") if i.partition("=")[0].strip() != "friction")
    else:
        friction = args.friction
    changes = {"contact": "nonlinear"}
    for key, value in (("friction", friction), ("contact_substeps", args.contact_substeps),
                       ("contact_overrides", contact_set or None)):
        if value is not None:
            changes[key] = value
    return changes


def _changes(args) -> dict:
    """The scenario options given on the command line, in SI (speed in m/s)."""
    changes = {}
    if args.vehicle:
        changes["preset"] = args.vehicle
    changes.update(_contact_changes(args))
    vehicle_set = _split_set(args.set)[0] if args.set else ""
    if vehicle_set:
        changes["overrides"] = vehicle_set
    if args.speed_kmh is not None:
        changes["speed"] = args.speed_kmh * KMH
    for key in ("conicity", "route", "irregularities", "seed", "stop_time", "step_size", "algorithm", "input_hold",
                "irregularity_lead_in"):
        if getattr(args, key) is not None:
            changes[key] = getattr(args, key)
    if args.controller:
        changes["controller"] = args.controller
    return changes


def _check_options(args):
    """Refuse bad run options up front, before any file is written or FMU loaded (every problem at once).

    Raises
    ------
    ParameterError
    """
    from bogie.cosim.scenarios import DEFAULT_SPEED, DEFAULT_STEP_SIZE, parameter_problems
    from bogie_core.errors import ParameterError

    values = _changes(args)
    if getattr(args, "output_interval", None) is not None:
        values["output_interval"] = args.output_interval
    if args.scenario == "default":
        values.setdefault("step_size", DEFAULT_STEP_SIZE)
        values.setdefault("speed", DEFAULT_SPEED)
    problems = parameter_problems(values, OPTION_LABELS)
    if args.scenario.endswith(".ssp"):  # the SSP holds the system's values: an option would be silently lost
        ignored = sorted({SCENARIO_OPTION_LABELS.get(k, OPTION_LABELS.get(k, k)) for k in values
                          if k not in ("controller", "output_interval")})
        if ignored:
            problems.append(f"{', '.join(ignored)}: not applicable to an .ssp scenario, whose parameter values and "
                            "experiment are in the SSP (export another with bogie export-ssp, or edit it); only "
                            "--controller and --output-interval apply")
    if problems:
        raise ParameterError(problems)


#: The labels of the scenario options not in :data:`OPTION_LABELS` (the refusal of options for an .ssp).
SCENARIO_OPTION_LABELS = {"route": "--route", "irregularities": "--irregularities", "algorithm": "--algorithm",
                          "input_hold": "--input-hold"}


@contextmanager
def _system(args):
    """The system of ``args.scenario``, for the length of the ``with`` block: an SSP is unpacked into a temporary
    folder removed on the way out, however the block ends (issue 10, item 15)."""
    if args.scenario.endswith(".ssp"):
        import tempfile

        from bogie.cosim.scenarios import CONTROLLER_FMUS, with_controller
        from bogie.cosim.ssp import read_ssp

        with tempfile.TemporaryDirectory(prefix="bogie_ssp_") as unpacked:
            system = read_ssp(args.scenario, unpacked)
            if args.controller:
                ctrl = args.controller
                path = Path(args.fmu_dir) / CONTROLLER_FMUS[ctrl] if ctrl in CONTROLLER_FMUS else Path(ctrl)
                system = with_controller(system, path)
            yield system
        return
    yield _default_system(args)


def _default_system(args):
    from bogie.cosim.scenarios import default_scenario

    if args.scenario != "default":
        from bogie_core.errors import UnknownNameError

        raise UnknownNameError(f"unknown scenario {args.scenario!r}: use 'default' or an .ssp file")
    _ensure_fmus(args.fmu_dir)
    return default_scenario(args.fmu_dir, **_changes(args))


#: Exit statuses of an interrupted run: the shell's 128 + signal number.
EXIT_SIGNAL = {"SIGINT": 130, "SIGTERM": 143}


def _print_json(summary_path):
    """The run's summary on stdout (``--json``), also after a failed or interrupted run."""
    try:
        summary = json.loads(Path(summary_path).read_text())
    except (OSError, ValueError):
        return
    json.dump(summary, sys.stdout, indent=1)
    sys.stdout.write("\n")


def cmd_run(args):
    from bogie.cosim.master import out_dir_problems
    from bogie.cosim.plots import PLOT_FILES
    from bogie.cosim.scenarios import run_system
    from bogie_core.errors import CoSimulationError, ParameterError

    _check_options(args)  # bad options: refused before anything is written or loaded
    out = Path(args.out)
    problems = out_dir_problems(out, args.overwrite)  # nothing of an earlier run is lost silently
    if problems:
        raise ParameterError([f"--out: {p}" for p in problems])
    try:
        with _system(args) as system:
            result = run_system(system, out, output_interval=args.output_interval, progress=not args.no_progress,
                                overwrite=args.overwrite, outputs=PLOT_FILES)
    except CoSimulationError as exc:
        if args.json:
            _print_json(out / "summary.json")
        print(f"bogie run: error: {exc}\n  (the rows computed so far are in {out / 'results.csv'}, "
              f"the summary in {out / 'summary.json'})", file=sys.stderr)
        return EXIT_RUN_FAILED
    except KeyboardInterrupt as exc:
        if args.json:
            _print_json(out / "summary.json")
        signal_name = str(exc) if str(exc) in EXIT_SIGNAL else "SIGINT"
        print(f"bogie run: interrupted ({signal_name}); the rows computed so far are in {out / 'results.csv'}, "
              f"the summary in {out / 'summary.json'}", file=sys.stderr)
        return EXIT_SIGNAL[signal_name]
    except OSError:
        if args.json:
            _print_json(out / "summary.json")
        raise
    if not args.no_plots:
        from bogie.cosim.plots import plot_run

        plot_run(result.csv_path, out, nadal_limit=result.summary.get("nadal_limit"))
    summary = result.summary
    if args.json:
        json.dump(summary, sys.stdout, indent=1)
        sys.stdout.write("\n")
        return
    print(f"co-simulated {summary['simulated_time_s']:.3f} s in {summary['wall_time_s']:.1f} s "
          f"({summary['real_time_factor']:.1f}x real time in the stepping loop), {summary['steps']} steps of "
          f"{summary['step_size_s']:g} s, {summary.get('input_hold', 'zero-order')} hold")
    def where(key):  # " (w3 at 12.470 s)" from the summary's KEY_at entry
        at = summary.get(key)
        return "" if not at else f" ({at['variable'].rsplit('_', 1)[-1]} at {at['time_s']:.2f} s)"

    if "max_abs_lateral_displacement_mm" in summary:
        print(f"max |wheelset lateral displacement| {summary['max_abs_lateral_displacement_mm']:.2f} mm"
              f"{where('max_abs_lateral_displacement_at')}, max |attack angle| "
              f"{summary['max_abs_attack_angle_mrad']:.3f} mrad{where('max_abs_attack_angle_at')}")
    if "flange_contact_time_s" in summary:
        quotient = summary["max_derailment_quotient"]
        if summary.get("contact", "linear") == "linear":  # no flange in the model: the flag marks its validity
            print(f"linear contact: beyond the flange clearance {summary['flange_contact_time_s']:.2f} s (the "
                  "linear model has no flange: outside its validity there; --contact nonlinear has one)")
        else:
            print(f"{summary['contact']} contact: flange contact {summary['flange_contact_time_s']:.2f} s (any "
                  f"wheelset beyond the flange clearance), max flange force {summary['max_flange_force_kN']:.2f} kN"
                  f"{where('max_flange_force_at') if summary['max_flange_force_kN'] > 0 else ''}, "
                  + ("Y/Q not followed" if quotient is None else
                     f"max Y/Q {quotient:.3f}{where('max_derailment_quotient_at')}"))
    for c in summary.get("mode_changes", []):
        print(f"  t = {c['time_s']:8.3f} s  {c['variable']}: {c['from']} -> {c['to']}")
    print(f"results: {result.csv_path}, {result.summary_path}" + ("" if args.no_plots else f", plots in {out}"))


def cmd_export_ssp(args):
    from bogie.cosim.ssp import ssp_path_problems, write_ssp

    _check_options(args)
    problems = ssp_path_problems(args.out)  # before the FMUs are built or anything is written
    if problems:
        from bogie_core.errors import ParameterError

        raise ParameterError([f"--out: {p}" for p in problems])
    with _system(args) as system:
        path = write_ssp(system, args.out)
    print(f"wrote {path}")
