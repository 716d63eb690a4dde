"""Running one case: a case in, its figures (or ``{"error": message}``) out; picklable, never raises.

:func:`run_case` / :func:`run_cases` are the unit of work sent to a worker process (local pool or Dask).
The vehicle is built from the case's preset and its plain and derived parameters by
:func:`vehicle_fmu.parameters.vehicle_parameters` (the one home of the derived parameters).
"""
from __future__ import annotations

import atexit
import json
import os
import shutil
import signal
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path

from bogie.analysis.curving import necessary_conicity, steady_curving
from bogie.analysis.ride import POINTS, STROKES, ride_response
from bogie.analysis.stability import critical_speed
from bogie.cosim.scenarios import CONTROLLER_FMUS, default_scenario, run_system
from bogie.studies.cases import resolved_inputs
from bogie.studies.schema import CHOICES, vehicle_names
from bogie.units import KMH, KN, MG, MM, MRAD, to_kmh_rounded
from bogie_core.errors import CoSimulationError, StudyError
from vehicle_fmu.assembly import build_vehicle
from vehicle_fmu.parameters import PARAMETER_SPECS, vehicle_parameters


def _split(inputs):
    """(preset, joint_b, vehicle values, analysis inputs)."""
    vehicle = set(vehicle_names())
    veh = {k: v for k, v in inputs.items() if k in vehicle}
    rest = {k: v for k, v in inputs.items() if k not in vehicle and k not in CHOICES}
    return inputs["preset"], inputs.get("joint_b"), veh, rest


def _model(inputs):
    """(vehicle model, analysis inputs) of a case: its preset, plain and derived values, joint B and locked form."""
    preset, joint_b, veh, rest = _split(inputs)
    return build_vehicle(vehicle_parameters(preset, veh), joint_b, inputs.get("locked_form", "levers")), rest


def _run_critical_speed(spec, inputs, opts, bundle):
    model, inp = _model(inputs)
    if inputs.get("contact", "linear") == "nonlinear":
        return _run_nonlinear_critical_speed(model, inp, opts)
    # the study's options and figures are in km/h (the report edge); the analysis is in m/s
    r = critical_speed(model, float(inp["conicity"]), vmax=opts["vmax_kmh"] * KMH,
                       scan_step=opts["scan_step_kmh"] * KMH, tolerance=opts["tolerance_kmh"] * KMH,
                       classify=bool(opts["classify"]))
    out = {"critical_speed_kmh": to_kmh_rounded(r.critical_speed), "stable": r.critical_speed is None}
    if opts["classify"]:
        m = r.mode
        out.update(instability=r.instability, mode_nature=m.nature if m else None,
                   mode_bogie=m.bogie if m else None, mode_frequency_hz=m.frequency_hz if m else None)
    return out


def _run_nonlinear_critical_speed(model, inp, opts):
    """The nonlinear critical speed (stepped decelerating run) of a case with contact = nonlinear."""
    from bogie.analysis.nonlinear import nonlinear_critical_speed

    b = nonlinear_critical_speed(model, float(inp["conicity"]))
    out = {"critical_speed_kmh": to_kmh_rounded(b.nonlinear_critical_speed), "stable": b.nonlinear_critical_speed is None,
           "bifurcation": b.bifurcation, "linear_critical_speed_kmh": to_kmh_rounded(b.linear_critical_speed)}
    if opts["classify"]:
        out.update(instability=None, mode_nature=None, mode_bogie=None, mode_frequency_hz=None)
    return out


def _run_ride(spec, inputs, opts, bundle):
    model, inp = _model(inputs)
    r = ride_response(model, float(inp["speed_kmh"]) * KMH, float(inp["conicity"]), track=opts["track"],
                      f_min=opts["f_min"], f_max=opts["f_max"], n_freq=int(opts["n_freq"]))
    out = {f"weighted_rms_{p}_mg": float(r.weighted_rms[p] / MG) for p in POINTS}
    out["max_weighted_rms_mg"] = max(out.values())
    out.update({f"stroke_rms_{s}_mm": float(r.stroke_rms[s] / MM) for s in STROKES})
    return out


def _run_curving(spec, inputs, opts, bundle):
    model, inp = _model(inputs)
    if inputs.get("contact", "linear") == "nonlinear":
        return _run_nonlinear_curving(model, inp, opts)
    r = steady_curving(model, float(inp["radius"]), float(inp["conicity"]), float(inp["cant_deficiency"]))
    y, psi = r.lateral_displacement / MM, r.attack_angle / MRAD
    out = {f"lateral_displacement_w{i + 1}_mm": float(y[i]) for i in range(4)}
    out.update({f"attack_angle_w{i + 1}_mrad": float(psi[i]) for i in range(4)})
    out.update(max_abs_lateral_displacement_mm=float(max(abs(y))), max_abs_attack_angle_mrad=float(max(abs(psi))),
               flange_contact=bool(r.flange_contact))
    if opts["necessary_conicity"]:
        out["necessary_conicity"] = necessary_conicity(model, float(inp["radius"]), float(inp["cant_deficiency"]))
    return out


def _run_nonlinear_curving(model, inp, opts):
    """The nonlinear steady curving of a case with contact = nonlinear (left-hand curves, R > 0: a right-hand
    one fails the case with a ParameterError naming the radius)."""
    from bogie.analysis.nonlinear import nonlinear_steady_curving

    radius = float(inp["radius"])
    r = nonlinear_steady_curving(model, radius, float(inp["conicity"]), float(inp["cant_deficiency"]))
    y, psi = r.lateral_displacement / MM, r.attack_angle / MRAD
    out = {f"lateral_displacement_w{i + 1}_mm": float(y[i]) for i in range(4)}
    out.update({f"attack_angle_w{i + 1}_mrad": float(psi[i]) for i in range(4)})
    out.update(max_abs_lateral_displacement_mm=float(max(abs(y))), max_abs_attack_angle_mrad=float(max(abs(psi))),
               flange_contact=bool(r.flange_contact.any()), max_flange_force_kN=float(r.flange_force.max() / KN),
               max_derailment_quotient=float(r.derailment_quotient.max()), nadal_limit=float(r.nadal_limit))
    if opts["necessary_conicity"]:
        out["necessary_conicity"] = necessary_conicity(model, radius, float(inp["cant_deficiency"]))
    return out


# FMU bundles materialised in this (worker) process: digest -> folder
_BUNDLE_DIRS: dict = {}


def _materialise(bundle) -> Path:
    """Write an FMU bundle's files into a folder of this process (once per process and bundle)."""
    key = bundle["digest"]
    d = _BUNDLE_DIRS.get(key)
    if d is not None and all((d / n).is_file() for n in bundle["files"]):
        return d
    d = Path(tempfile.mkdtemp(prefix=f"bogie_sweep_fmus_{key[:10]}_"))
    for name, data in bundle["files"].items():
        tmp = d / (name + ".part")
        tmp.write_bytes(data)
        os.replace(tmp, d / name)
    if not _BUNDLE_DIRS:
        atexit.register(lambda: [shutil.rmtree(p, ignore_errors=True) for p in _BUNDLE_DIRS.values()])
    _BUNDLE_DIRS[key] = d
    return d


def _vehicle_overrides(preset, veh) -> str:
    """The vehicle FMU's ``overrides`` string (NAME=VALUE;...) for plain and derived values."""
    if not veh:
        return ""
    base = vehicle_parameters(preset)
    p = vehicle_parameters(preset, veh)
    return ";".join(f"{n}={getattr(p, n)!r}" for n in PARAMETER_SPECS if getattr(p, n) != getattr(base, n))


def _run_cosim(spec, inputs, opts, bundle):
    preset, _, veh, inp = _split(inputs)
    overrides = _vehicle_overrides(preset, veh)
    ctrl = inp["controller"]
    if bundle is not None:
        fmu_dir = _materialise(bundle)
        if ctrl not in CONTROLLER_FMUS:
            ctrl = str(fmu_dir / bundle["controllers"][ctrl])
    else:
        if not spec.get("fmu_dir"):
            raise StudyError("co-simulation case without FMUs: give fmu_dir in the spec or an FMU bundle")
        fmu_dir = Path(spec["fmu_dir"])
        if ctrl not in CONTROLLER_FMUS:
            ctrl = spec["controller_paths"].get(ctrl, ctrl)
    system = default_scenario(fmu_dir, speed=float(inp["speed_kmh"]) * KMH, conicity=float(inp["conicity"]),
                              seed=int(inp["seed"]), controller=ctrl, preset=preset, overrides=overrides,
                              stop_time=opts["stop_time"], start_distance=opts["start_distance"],
                              step_size=float(inp["step_size"]), route=opts["route"],
                              irregularities=opts["irregularities"], algorithm=inp["algorithm"],
                              input_hold=inp["input_hold"], contact=inputs.get("contact", "linear"))
    out_dir = Path(tempfile.mkdtemp(prefix="bogie_sweep_case_"))
    error = None
    try:
        try:
            summary = run_system(system, out_dir, output_interval=opts["output_interval"], progress=False).summary
        except CoSimulationError as exc:
            error = f"CoSimulationError: {exc}"
            sp = out_dir / "summary.json"
            summary = json.loads(sp.read_text()) if sp.is_file() else {"status": "failed"}
    finally:
        shutil.rmtree(out_dir, ignore_errors=True)
    changes = summary.get("mode_changes", [])
    out = {"status": summary.get("status"), "simulated_time_s": summary.get("simulated_time_s"),
           "max_abs_lateral_displacement_mm": summary.get("max_abs_lateral_displacement_mm"),
           "max_abs_attack_angle_mrad": summary.get("max_abs_attack_angle_mrad"),
           "mode_changes": len(changes), "joint_b_changes": len(summary.get("joint_b_changes", [])),
           "first_mode_change_s": min((c["time_s"] for c in changes), default=None),
           "real_time_factor": summary.get("real_time_factor")}
    if "contact" in inputs:  # the columns of a study with the contact choice
        out.update({k: summary.get(k) for k in ("flange_contact_time_s", "max_flange_force_kN",
                                                "max_derailment_quotient")})
    if error:
        out["error"] = error
    return out


_RUNNERS = {"critical-speed": _run_critical_speed, "ride": _run_ride, "curving": _run_curving,
            "cosim": _run_cosim}


def one_line(exc) -> str:
    msg = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


@contextmanager
def _time_limit(seconds, state):
    """Raise TimeoutError in this thread after ``seconds`` and set ``state["expired"]``.

    Uses SIGALRM, so it applies where the case runs in a process's main thread (the local pool's
    workers, --serial); a Dask worker runs tasks in threads, where it is a no-op.
    """
    usable = (seconds and hasattr(signal, "setitimer")
              and threading.current_thread() is threading.main_thread())
    if not usable:
        yield
        return

    def on_alarm(signum, frame):
        state["expired"] = True
        raise TimeoutError(f"case did not finish within case_timeout_s = {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, float(seconds))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def run_case(study_spec: dict, case: dict, fmu_bundle=None) -> dict:
    """Run one case; never raises for a failing case.

    Parameters
    ----------
    study_spec : dict
        :meth:`Study.spec` (plus ``fmu_dir`` for co-simulation on a shared filesystem).
    case : dict
        One element of :func:`expand_cases`.
    fmu_bundle : dict, optional
        ``{"digest", "files": {name: bytes}, "controllers": {value: name}}``: the FMUs shipped
        with the task (Dask); written once per worker process into its own folder.

    Returns
    -------
    dict
        ``case_id``, the analysis's figures and ``error`` (None, or ``"ErrorType: message"``
        on one line when the case failed).
    """
    timeout = study_spec.get("case_timeout_s")
    state = {"expired": False}
    out = None
    try:
        with _time_limit(timeout, state):
            try:
                inputs = resolved_inputs(study_spec, case["values"])
                out = _RUNNERS[study_spec["analysis"]](study_spec, inputs, study_spec["options"], fmu_bundle)
                out.setdefault("error", None)
            except Exception as exc:  # one failing case must not stop the others
                out = {"error": one_line(exc)}
    except TimeoutError:  # the alarm went off between the case's end and the timer's reset
        state["expired"] = True
    if state["expired"]:  # whatever the timeout became on its way out (an FMU error, a CoSimulationError)
        out = {"error": f"TimeoutError: case did not finish within case_timeout_s = {timeout:g} s"}
    out["case_id"] = case["case_id"]
    return out


def run_cases(study_spec: dict, cases: list, fmu_bundle=None) -> list:
    """:func:`run_case` over a chunk of cases (the unit of work sent to a worker)."""
    return [run_case(study_spec, c, fmu_bundle) for c in cases]
