"""Parameter studies at scale: ``bogie sweep STUDY``.

A *study* (a TOML or JSON file, see ``docs/sweeps.md`` and ``bogie sweep --help``)
names an analysis, a base preset, fixed values and the axes to sweep. This
module turns it into cases, runs them on a local process pool or a Dask
distributed cluster, and writes one tidy table (a row per case: its case id,
its axis values, its figures and an ``error`` column) plus line/contour plots.

Pure pieces, usable on their own:

- :func:`validate_study` (dict -> list of every problem) and :func:`load_study`
  (file -> frozen :class:`Study`, or :class:`StudyError` listing every problem
  before anything runs);
- :func:`expand_cases` (the cartesian product of the axes in a deterministic
  order, each case with a stable id: a hash of all its resolved inputs);
- :func:`run_case` / :func:`run_cases` (top-level, picklable: a case in, its
  figures or ``{"error": message}`` out);
- :func:`run_study` (the executor loop: resumable, incremental CSV, progress bar,
  Parquet when pyarrow is installed, plots).

Units follow the rest of the project: SI for vehicle parameters, km/h for
speeds (``speed_kmh``), metres for radii, radians for cant deficiency.
"""
from __future__ import annotations

import csv
import difflib
import hashlib
import itertools
import json
import math
import os
import shutil
import tempfile
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from bogie.cosim.scenarios import DEFAULT_STEP_SIZE
from bogie_core.errors import StudyError

__all__ = [
    "ANALYSES", "Axis", "Study", "StudyError", "StudyError", "SweepResult", "validate_study", "study_from_dict",
    "load_study", "resolve_study", "builtin_studies", "expand_cases", "case_id", "run_case", "run_cases",
    "run_study", "table_columns", "read_results", "plot_study",
]

MAX_CASES = 1_000_000
_RESULTS = "results.csv"
_PARQUET = "results.parquet"
_STUDY_JSON = "study.json"


# ----------------------------------------------------------------------------------------- names

# Inputs of the analyses that are not vehicle parameters: name -> (unit, kind, description)
INPUTS = {
    "conicity": ("-", "positive", "equivalent conicity lambda"),
    "speed_kmh": ("km/h", "positive", "forward speed"),
    "radius": ("m", "nonzero", "curve radius, + = left-hand"),
    "cant_deficiency": ("rad", "any", "cant deficiency phi_d"),
    "seed": ("-", "seed", "irregularity seed (integer >= 0)"),
    "controller": ("", "controller", "controller FMU: a built-in name or a path to an .fmu"),
    "step_size": ("s", "positive", "co-simulation communication step"),
    "algorithm": ("", "algorithm", "co-simulation master algorithm: jacobi or gauss-seidel"),
    "input_hold": ("", "input_hold", "track inputs of the vehicle within a step: first-order (the slopes "
                                     "connected) or zero-order (held)"),
}
# Study-level choices that may also be axes (categorical)
CHOICES = {
    "preset": "vehicle parameter preset",
    "joint_b": "joint B of every steering lever: free (perfect steering) or locked (conventional form)",
}
# Vehicle quantities the sweep adds on top of vehicle_fmu.parameters.DERIVED_PARAMETERS
SWEEP_DERIVED = {
    "ke": "ke1 = ke2 = ke [N/m] (Models I/II)",
    "k_ppsi_locked": "primary yaw stiffness of the locked (conventional) form, b^2*k_w [N*m/rad] (Sec. 7.2); "
                     "with alpha the secondary one is k_ppsi_locked/alpha (Eq. 7-2b, 7-3b); Models I/II",
}


@dataclass(frozen=True)
class Figure:
    """One output column of an analysis: name, type (float/int/bool/str), unit, description."""

    name: str
    type: str
    unit: str
    description: str


@dataclass(frozen=True)
class Analysis:
    """An analysis the sweep can run.

    Attributes
    ----------
    name : str
    description : str
    inputs : dict
        Non-vehicle inputs and their defaults (see :data:`INPUTS`).
    options : dict
        name -> (default, kind, description) of the ``[options]`` table.
    default_preset : str
    plots : tuple
        Figures plotted by default.
    joint_b : bool
        Whether the study's ``joint_b`` applies.
    per_case_cost : str
        ``"small"`` (cases batched into chunks) or ``"large"`` (one case a task).
    """

    name: str
    description: str
    inputs: dict
    options: dict
    default_preset: str
    plots: tuple
    joint_b: bool = True
    per_case_cost: str = "small"

    def figures(self, options: dict) -> list:
        """The figure columns for these (resolved) options."""
        return _FIGURES[self.name](options)


def _cs_figures(opts):
    figs = [Figure("critical_speed_kmh", "float", "km/h",
                   "lowest unstable speed; empty = stable up to vmax_kmh, 0 = unstable from rest"),
            Figure("stable", "bool", "", "stable up to vmax_kmh")]
    if opts.get("classify"):
        figs += [Figure("instability", "str", "", "low-speed, dynamic-low-conicity or conventional (Sec. 4.3)"),
                 Figure("mode_nature", "str", "", "divergent or oscillatory"),
                 Figure("mode_bogie", "str", "", "leading, trailing or both"),
                 Figure("mode_frequency_hz", "float", "Hz", "frequency of the critical mode")]
    return figs


_POINTS = ("A", "B", "C", "D", "E")
_STROKES = ("PS1", "PS4", "SS_leading", "SS_trailing")


def _ride_figures(opts):
    return ([Figure(f"weighted_rms_{p}_mg", "float", "mg", f"ISO 2631 weighted rms at point {p} (Eq. 5-7)")
             for p in _POINTS]
            + [Figure("max_weighted_rms_mg", "float", "mg", "largest weighted rms over A-E")]
            + [Figure(f"stroke_rms_{s}_mm", "float", "mm", f"rms stroke {s}") for s in _STROKES])


def _curving_figures(opts):
    figs = ([Figure(f"lateral_displacement_w{i}_mm", "float", "mm", f"wheelset {i} lateral displacement")
             for i in range(1, 5)]
            + [Figure(f"attack_angle_w{i}_mrad", "float", "mrad", f"wheelset {i} attack angle") for i in range(1, 5)]
            + [Figure("max_abs_lateral_displacement_mm", "float", "mm", "largest |wheelset displacement|"),
               Figure("max_abs_attack_angle_mrad", "float", "mrad", "largest |attack angle|"),
               Figure("flange_contact", "bool", "", "a wheelset beyond the flange clearance")])
    if opts.get("necessary_conicity"):
        figs.append(Figure("necessary_conicity", "float", "-",
                           "smallest conicity within the flange clearance (Sec. 3.2); empty = none up to 2"))
    return figs


def _cosim_figures(opts):
    return [Figure("status", "str", "", "completed or failed"),
            Figure("simulated_time_s", "float", "s", "simulated time reached"),
            Figure("max_abs_lateral_displacement_mm", "float", "mm", "largest |wheelset lateral displacement|"),
            Figure("max_abs_attack_angle_mrad", "float", "mrad", "largest |wheelset attack angle|"),
            Figure("mode_changes", "int", "", "number of controller mode changes"),
            Figure("joint_b_changes", "int", "", "number of joint-B state changes"),
            Figure("first_mode_change_s", "float", "s", "time of the first mode change (empty = none)"),
            Figure("real_time_factor", "float", "-", "simulated time / wall time of the stepping loop")]


_FIGURES = {"critical-speed": _cs_figures, "ride": _ride_figures, "curving": _curving_figures,
            "cosim": _cosim_figures}

_IRREGULARITIES = ("none", "thesis") + tuple(f"fra{c}" for c in range(1, 7))
_TRACKS = ("thesis",) + tuple(f"fra{c}" for c in range(1, 7))

ANALYSES = {a.name: a for a in [
    Analysis(
        "critical-speed", "linear critical speed by bracketing and bisection (bogie.analysis.stability.critical_speed)",
        {"conicity": 0.2},
        {"vmax_kmh": (540.0, "positive", "scan limit [km/h]"),
         "scan_step_kmh": (10.0, "positive", "bracketing grid step [km/h]"),
         "tolerance_kmh": (0.1, "positive", "bisection tolerance [km/h]"),
         "classify": (False, "bool", "also classify the instability (columns instability, mode_*)")},
        "model-1-set-2", ("critical_speed_kmh",)),
    Analysis(
        "ride", "frequency-domain ride: ISO 2631 weighted rms at A-E and stroke rms (bogie.analysis.ride.ride_response)",
        {"speed_kmh": 200.0, "conicity": 0.1},
        {"track": ("thesis", _TRACKS, "track PSD"),
         "f_min": (0.1, "positive", "lowest frequency [Hz]"),
         "f_max": (100.0, "positive", "highest frequency [Hz]"),
         "n_freq": (2000, "count", "log-spaced frequencies")},
        "model-1-set-2", ("max_weighted_rms_mg",)),
    Analysis(
        "curving", "steady curving on a uniform curve (bogie.analysis.curving.steady_curving)",
        {"radius": 200.0, "conicity": 0.3, "cant_deficiency": 0.0},
        {"necessary_conicity": (False, "bool", "also compute the necessary conicity (column necessary_conicity)")},
        "model-1-set-2", ("max_abs_lateral_displacement_mm", "max_abs_attack_angle_mrad")),
    Analysis(
        "cosim", "co-simulation of the default scenario (bogie.cosim.scenarios.default_scenario, bogie.cosim.master.Master)",
        {"speed_kmh": 80.0, "conicity": 0.2, "controller": "curve-detection", "seed": 1,
         "step_size": DEFAULT_STEP_SIZE, "algorithm": "jacobi", "input_hold": "first-order"},
        {"scenario": ("default", ("default",), "built-in scenario"),
         "stop_time": (None, "positive-or-none", "stop time [s] (default: the route's end)"),
         "start_distance": (20.0, "nonnegative", "carbody start position along the route [m]"),
         "route": ("default", "route", "route name (track_fmu.routes) or JSON"),
         "irregularities": ("fra6", _IRREGULARITIES, "irregularity source"),
         "output_interval": (0.1, "positive", "recording interval of the (discarded) run CSV [s]")},
        "model-2-set-2", ("max_abs_lateral_displacement_mm", "max_abs_attack_angle_mrad"),
        joint_b=False, per_case_cost="large"),
]}

_TOP_KEYS = ("name", "description", "analysis", "preset", "joint_b", "set", "axes", "options", "plots")
_AXIS_KEYS = ("values", "start", "stop", "num", "step", "log")


def _vehicle_names():
    from vehicle_fmu.parameters import DERIVED_PARAMETERS, PARAMETER_SPECS

    return list(PARAMETER_SPECS) + list(DERIVED_PARAMETERS) + list(SWEEP_DERIVED)


def _hint(name, known):
    close = difflib.get_close_matches(str(name), list(known), n=3)
    return f" (did you mean {', '.join(close)}?)" if close else ""


def _unknown_parameter(name, known):
    # same wording and difflib hint as vehicle_fmu.parameters._unknown_parameter_message
    return f"unknown parameter {name!r}{_hint(name, known)}; `bogie presets --show NAME` lists them"


# ----------------------------------------------------------------------------------------- the study

@dataclass(frozen=True)
class Axis:
    """One swept quantity.

    Attributes
    ----------
    name : str
        A vehicle parameter, a derived one (ke1, ke2, ke3, alpha, ke, k_ppsi_locked), an analysis
        input (conicity, speed_kmh, radius, cant_deficiency, seed, controller) or preset / joint_b.
    values : tuple
        The values in sweep order (SI unit of the parameter; km/h for speed_kmh).
    spacing : str
        ``"values"`` (an explicit list), ``"linear"`` or ``"log"``.
    """

    name: str
    values: tuple
    spacing: str = "values"

    @property
    def numeric(self) -> bool:
        return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in self.values)


@dataclass(frozen=True)
class Study:
    """A validated parameter study (frozen; build it with :func:`load_study` or :func:`study_from_dict`).

    Attributes
    ----------
    name, description : str
    analysis : str
        A key of :data:`ANALYSES`.
    preset : str
        Base vehicle preset (unless ``preset`` is an axis).
    joint_b : str or None
        ``free`` or ``locked``; None for co-simulation (the controller decides).
    axes : tuple of Axis
        In the order given; the last axis varies fastest.
    fixed : tuple of (name, value)
        The ``[set]`` table: values applied to every case.
    options : tuple of (name, value)
        The analysis options, defaults filled in.
    plots : tuple of str
        Figures to plot.
    source : str or None
        Where the study came from.
    controller_paths : tuple of (value, absolute path)
        Controller FMU paths named in the study, resolved against the study's folder.
    """

    name: str
    analysis: str
    preset: str
    joint_b: str | None
    axes: tuple
    fixed: tuple = ()
    options: tuple = ()
    plots: tuple = ()
    description: str = ""
    source: str | None = None
    controller_paths: tuple = ()

    @property
    def n_cases(self) -> int:
        return math.prod(len(a.values) for a in self.axes)

    @property
    def axis_names(self) -> list:
        return [a.name for a in self.axes]

    def spec(self) -> dict:
        """The plain, picklable dict that :func:`run_case` needs (no file paths of the client but FMU ones)."""
        return {"name": self.name, "analysis": self.analysis, "preset": self.preset, "joint_b": self.joint_b,
                "fixed": dict(self.fixed), "options": dict(self.options),
                "controller_paths": dict(self.controller_paths), "fmu_dir": None}

    def fingerprint(self) -> str:
        """Hash of everything but the axes: two studies with the same fingerprint may share an output folder."""
        d = {k: v for k, v in self.spec().items() if k not in ("name", "fmu_dir", "controller_paths")}
        return _digest(d)

    def with_num(self, num: int) -> "Study":
        """The same study with every start/stop range axis re-gridded to ``num`` points (a quick look)."""
        if not (isinstance(num, int) and num >= 2):
            raise StudyError([f"--num must be an integer >= 2, got {num!r}"], self.source)
        import numpy as np

        axes = []
        for a in self.axes:
            if a.spacing in ("linear", "log"):
                lo, hi = a.values[0], a.values[-1]
                vals = np.geomspace(lo, hi, num) if a.spacing == "log" else np.linspace(lo, hi, num)
                a = Axis(a.name, tuple(float(v) for v in vals), a.spacing)
            axes.append(a)
        return _replace(self, axes=tuple(axes))

    def to_dict(self) -> dict:
        """JSON-able description (written to the output folder as study.json)."""
        return {"name": self.name, "description": self.description, "analysis": self.analysis,
                "preset": self.preset, "joint_b": self.joint_b, "set": dict(self.fixed),
                "axes": {a.name: {"values": list(a.values), "spacing": a.spacing} for a in self.axes},
                "options": dict(self.options), "plots": list(self.plots), "source": self.source,
                "fingerprint": self.fingerprint(), "n_cases": self.n_cases}


def _replace(obj, **changes):
    import dataclasses

    return dataclasses.replace(obj, **changes)


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _range_values(name, spec, problems):
    """Values of one axis spec (list or table), appending any problem; returns (values, spacing)."""
    import numpy as np

    where = f"axis {name}"
    if isinstance(spec, (list, tuple)):
        if len(spec) == 0:
            problems.append(f"{where}: empty axis (no values)")
            return None, None
        return list(spec), "values"
    if not isinstance(spec, dict):
        problems.append(f"{where}: must be a list of values or a range table {{start, stop, num [, log]}}, "
                        f"got {spec!r}")
        return None, None
    bad = [k for k in spec if k not in _AXIS_KEYS]
    for k in bad:
        problems.append(f"{where}: unknown key {k!r}{_hint(k, _AXIS_KEYS)}; use values, or start, stop, num|step, "
                        "log")
    if "values" in spec:
        if any(k in spec for k in ("start", "stop", "num", "step", "log")):
            problems.append(f"{where}: give either values or a range (start, stop, num|step), not both")
        if not isinstance(spec["values"], (list, tuple)):
            problems.append(f"{where}: values must be a list, got {spec['values']!r}")
            return None, None
        return _range_values(name, spec["values"], problems)
    n0 = len(problems)
    missing = [k for k in ("start", "stop") if k not in spec]
    if missing:
        problems.append(f"{where}: bad range: missing {' and '.join(missing)} (or give values = [...])")
    start, stop = spec.get("start"), spec.get("stop")
    for k, v in (("start", start), ("stop", stop)):
        if k in spec and not (_is_number(v) and math.isfinite(v)):
            problems.append(f"{where}: bad range: {k} must be a finite number, got {v!r}")
    log = spec.get("log", False)
    if not isinstance(log, bool):
        problems.append(f"{where}: bad range: log must be true or false, got {log!r}")
        log = False
    has_num, has_step = "num" in spec, "step" in spec
    if has_num == has_step:
        problems.append(f"{where}: bad range: give exactly one of num (number of points) and step")
    num, step = spec.get("num"), spec.get("step")
    if has_num and not (isinstance(num, int) and not isinstance(num, bool) and num >= 1):
        problems.append(f"{where}: bad range: num must be an integer >= 1, got {num!r}")
    if has_step and not (_is_number(step) and math.isfinite(step) and step != 0):
        problems.append(f"{where}: bad range: step must be a finite non-zero number, got {step!r}")
    if len(problems) > n0:
        return None, None
    if has_num and num >= 2 and start == stop:
        problems.append(f"{where}: bad range: start == stop ({start!r}) with num = {num}")
        return None, None
    if has_num and num == 1 and start != stop:
        problems.append(f"{where}: bad range: num = 1 needs start == stop (got {start!r} .. {stop!r})")
        return None, None
    if log:
        if start <= 0 or stop <= 0:
            problems.append(f"{where}: bad range: a log range needs start > 0 and stop > 0, got {start!r} .. {stop!r}")
            return None, None
        if has_step:
            problems.append(f"{where}: bad range: log = true works with num, not step")
            return None, None
        vals = np.geomspace(start, stop, num)
        return [float(v) for v in vals], "log"
    if has_num:
        return [float(v) for v in np.linspace(start, stop, num)], "linear"
    n = (stop - start) / step
    if n < -1e-9:
        problems.append(f"{where}: bad range: step {step!r} goes away from stop ({start!r} .. {stop!r})")
        return None, None
    n = int(math.floor(n + 1e-9))
    if n + 1 > MAX_CASES:
        problems.append(f"{where}: bad range: {n + 1} points")
        return None, None
    return [float(start + i * step) for i in range(n + 1)], "linear"


def _check_value(name, value, ctx, problems, where, base_dir):
    """Append a problem when ``value`` is not valid for ``name``; returns the normalised value."""
    from vehicle_fmu.parameters import DERIVED_PARAMETERS, PARAMETER_SPECS, PRESETS

    if name == "preset":
        if value not in PRESETS:
            problems.append(f"{where}: unknown preset {value!r}{_hint(value, PRESETS)}; "
                            f"choose one of {', '.join(PRESETS)}")
        return value
    if name == "joint_b":
        if value not in ("free", "locked"):
            problems.append(f"{where}: joint_b must be 'free' or 'locked', got {value!r}")
        return value
    if name == "controller":
        from bogie.cosim.scenarios import CONTROLLER_FMUS

        if not isinstance(value, str):
            problems.append(f"{where}: controller must be a name or a path, got {value!r}")
        elif value not in CONTROLLER_FMUS:
            if value.endswith(".fmu"):
                path = Path(value) if Path(value).is_absolute() else Path(base_dir or ".") / value
                if not path.is_file():
                    problems.append(f"{where}: controller FMU file {value!r} not found (looked at {path})")
                else:
                    ctx["controller_paths"][value] = str(path.resolve())
            else:
                problems.append(f"{where}: unknown controller {value!r}{_hint(value, CONTROLLER_FMUS)}; use one of "
                                f"{', '.join(CONTROLLER_FMUS)} or a path to an .fmu")
        return value
    if name in ("algorithm", "input_hold"):
        allowed = ("jacobi", "gauss-seidel") if name == "algorithm" else ("first-order", "zero-order")
        if value not in allowed:
            problems.append(f"{where}: {name} must be one of {', '.join(allowed)}, got {value!r}")
        return value
    if name == "seed":
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
            problems.append(f"{where}: seed must be an integer >= 0, got {value!r}")
        return value
    if not (_is_number(value) and math.isfinite(value)):
        problems.append(f"{where}: {name} must be a finite number, got {value!r}")
        return value
    value = float(value)
    if name in INPUTS:
        unit, kind, _ = INPUTS[name]
        if kind == "positive" and value <= 0:
            problems.append(f"{where}: {name} must be > 0 [{unit}], got {value:g}")
        elif kind == "nonzero" and value == 0:
            problems.append(f"{where}: {name} must be non-zero [{unit}], got 0")
        return value
    if name in PARAMETER_SPECS:
        spec = PARAMETER_SPECS[name]
        if spec.constraint == "positive" and value <= 0:
            problems.append(f"{where}: {name} must be > 0 [{spec.unit}], got {value:g}")
        elif spec.constraint == "nonnegative" and value < 0:
            problems.append(f"{where}: {name} must be >= 0 [{spec.unit}], got {value:g}")
        if name.startswith("e_l") and value <= -1:
            problems.append(f"{where}: {name} must be > -1 (a lever cannot shrink to zero), got {value:g}")
        return value
    if name in DERIVED_PARAMETERS or name in SWEEP_DERIVED:
        if value <= 0:
            problems.append(f"{where}: {name} must be > 0, got {value:g}")
        return value
    return value


def _options(analysis, given, problems):
    out = {}
    if analysis is None:
        return out
    given = dict(given or {})
    for k in given:
        if k not in analysis.options:
            problems.append(f"options: unknown option {k!r} for analysis {analysis.name}{_hint(k, analysis.options)};"
                            f" its options are {', '.join(analysis.options)}")
    for k, (default, kind, _) in analysis.options.items():
        v = given.get(k, default)
        where = f"options: {k}"
        if isinstance(kind, tuple):
            if v not in kind:
                problems.append(f"{where} must be one of {', '.join(kind)}, got {v!r}")
        elif kind == "bool":
            if not isinstance(v, bool):
                problems.append(f"{where} must be true or false, got {v!r}")
        elif kind == "count":
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 2):
                problems.append(f"{where} must be an integer >= 2, got {v!r}")
        elif kind == "route":
            from track_fmu.routes import ROUTES

            if not isinstance(v, str) or (v not in ROUTES and not v.lstrip().startswith("{")):
                problems.append(f"{where}: unknown route {v!r}{_hint(v, ROUTES)}; use one of {', '.join(ROUTES)} "
                                "or a route as JSON")
        elif kind == "positive-or-none" and v is None:
            pass
        else:
            if not (_is_number(v) and math.isfinite(v)):
                problems.append(f"{where} must be a finite number, got {v!r}")
            elif kind.startswith("positive") and v <= 0:
                problems.append(f"{where} must be > 0, got {v!r}")
            elif kind == "nonnegative" and v < 0:
                problems.append(f"{where} must be >= 0, got {v!r}")
            else:
                v = float(v)
        out[k] = v
    if analysis.name == "ride" and _is_number(out.get("f_min")) and _is_number(out.get("f_max")) \
            and out["f_min"] >= out["f_max"]:
        problems.append(f"options: f_min ({out['f_min']:g}) must be below f_max ({out['f_max']:g}) [Hz]")
    return out


def _validate(data, base_dir=None):
    """Every problem of a study dict, and the normalised pieces (None where invalid)."""
    from vehicle_fmu.parameters import PRESETS

    problems = []
    ctx = {"controller_paths": {}}
    if not isinstance(data, dict):
        return [f"a study must be a table (TOML) / object (JSON), got {type(data).__name__}"], None
    for k in data:
        if k not in _TOP_KEYS:
            problems.append(f"unknown key {k!r}{_hint(k, _TOP_KEYS)}; a study has {', '.join(_TOP_KEYS)}")
    name = data.get("name", "study")
    if not isinstance(name, str) or not name.strip() or any(c in name for c in "/\\"):
        problems.append(f"name must be a non-empty string without slashes, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        problems.append(f"description must be a string, got {description!r}")
    analysis = None
    aname = data.get("analysis")
    if aname is None:
        problems.append(f"missing analysis: choose one of {', '.join(ANALYSES)}")
    elif aname not in ANALYSES:
        problems.append(f"unknown analysis {aname!r}{_hint(aname, ANALYSES)}; choose one of {', '.join(ANALYSES)}")
    else:
        analysis = ANALYSES[aname]
    inputs = analysis.inputs if analysis else {k: None for a in ANALYSES.values() for k in a.inputs}
    preset = data.get("preset", analysis.default_preset if analysis else "model-1-set-2")
    _check_value("preset", preset, ctx, problems, "preset", base_dir)
    joint_b = data.get("joint_b")
    if joint_b is not None:
        if analysis is not None and not analysis.joint_b:
            problems.append(f"joint_b does not apply to analysis {aname} (the controller sets joint B)")
        else:
            _check_value("joint_b", joint_b, ctx, problems, "joint_b", base_dir)
    elif analysis is None or analysis.joint_b:
        joint_b = "free"
    vehicle = set(_vehicle_names())
    known = list(vehicle) + list(inputs) + list(CHOICES)

    def check_name(nm, where):
        if not isinstance(nm, str):
            problems.append(f"{where}: names must be strings, got {nm!r}")
            return False
        if nm in vehicle or nm in inputs:
            return True
        if nm in CHOICES:
            if nm == "joint_b" and analysis is not None and not analysis.joint_b:
                problems.append(f"{where}: joint_b does not apply to analysis {aname}")
                return False
            return True
        if nm in INPUTS or nm in ("speed", "speed_ms"):
            alt = " (it is what critical-speed computes)" if aname == "critical-speed" and "speed" in nm else ""
            problems.append(f"{where}: {nm!r} is not an input of analysis {aname}{alt}; its inputs are "
                            f"{', '.join(inputs)} and the vehicle parameters")
            return False
        problems.append(f"{where}: {_unknown_parameter(nm, known)}")
        return False

    fixed = {}
    set_table = data.get("set", {})
    if not isinstance(set_table, dict):
        problems.append(f"set must be a table of NAME = VALUE, got {set_table!r}")
        set_table = {}
    for nm, v in set_table.items():
        if nm in CHOICES:
            problems.append(f"set: give {nm} as the top-level key {nm} = ..., not in [set]")
            continue
        if check_name(nm, f"set {nm}"):
            if isinstance(v, (list, dict)):
                problems.append(f"set {nm}: a fixed value must be a single value, got {v!r} (sweep it in [axes])")
                continue
            fixed[nm] = _check_value(nm, v, ctx, problems, f"set {nm}", base_dir)
    axes = []
    axes_table = data.get("axes")
    if axes_table is None:
        problems.append("missing axes: a study sweeps at least one axis, e.g. [axes] ke1 = {start = 1e6, "
                        "stop = 1e9, num = 20, log = true}")
        axes_table = {}
    elif not isinstance(axes_table, dict):
        problems.append(f"axes must be a table of NAME = values or range, got {axes_table!r}")
        axes_table = {}
    elif not axes_table:
        problems.append("axes is empty: a study sweeps at least one axis")
    for nm, spec in axes_table.items():
        ok = check_name(nm, f"axis {nm}")
        if nm in fixed or (nm in CHOICES and nm in data):
            problems.append(f"axis {nm}: also given as a fixed value; keep one")
        values, spacing = _range_values(nm, spec, problems)
        if values is None or not ok:
            continue
        n0 = len(problems)
        values = [_check_value(nm, v, ctx, problems, f"axis {nm}", base_dir) for v in values]
        if len(problems) > n0:
            continue
        if len(set(map(repr, values))) != len(values):
            dup = sorted({repr(v) for v in values if values.count(v) > 1})
            problems.append(f"axis {nm}: duplicate values {', '.join(dup)}")
            continue
        axes.append(Axis(nm, tuple(values), spacing))
    # combinations of names
    names = set(fixed) | {a.name for a in axes}
    if "ke" in names and names & {"ke1", "ke2"}:
        problems.append("ke sets ke1 = ke2: do not give it together with ke1 or ke2")
    if "k_ppsi_locked" in names and names & {"ke", "ke1", "ke2", "ke3"}:
        problems.append("k_ppsi_locked with alpha fixes the linkage springs (Eq. 7-2b/7-3b): do not give it "
                        "together with ke, ke1, ke2 or ke3")
    presets = next((list(a.values) for a in axes if a.name == "preset"), [preset])
    types = {PRESETS[p].vehicle_type for p in presets if p in PRESETS}
    lever = {"ke", "ke1", "ke2", "ke3", "alpha", "k_ppsi_locked"} & names
    for t in sorted(types):
        if lever and not t.startswith("model"):
            problems.append(f"{', '.join(sorted(lever))} apply to Model I/II presets (they have levers), "
                            f"not to vehicle type {t!r}")
        if "ke3" in names and t == "model-1":
            problems.append("ke3 exists only in Model II, not in a model-1 preset")
    joint_vals = next((list(a.values) for a in axes if a.name == "joint_b"), [joint_b])
    if "locked" in joint_vals and any(not t.startswith("model") for t in types):
        problems.append("joint_b = locked applies to Model I/II presets (they have levers)")
    options = _options(analysis, data.get("options", {}) if isinstance(data.get("options", {}), dict) else None,
                       problems)
    if not isinstance(data.get("options", {}), dict):
        problems.append(f"options must be a table, got {data.get('options')!r}")
    if analysis is not None:
        figs = [f.name for f in analysis.figures(options)]
        plots = data.get("plots", list(analysis.plots))
        if not (isinstance(plots, list) and all(isinstance(p, str) for p in plots)):
            problems.append(f"plots must be a list of figure names, got {plots!r}")
            plots = []
        for p in plots:
            if p not in figs:
                problems.append(f"plots: unknown figure {p!r}{_hint(p, figs)}; {aname} gives {', '.join(figs)}")
    else:
        plots = []
    if axes and len(axes) == len(axes_table):
        n = math.prod(len(a.values) for a in axes)
        if n > MAX_CASES:
            problems.append(f"{n} cases is more than the limit of {MAX_CASES}")
    if problems:
        return problems, None
    study = Study(name=name, analysis=aname, preset=preset, joint_b=joint_b if analysis.joint_b else None,
                  axes=tuple(axes), fixed=tuple(fixed.items()), options=tuple(options.items()),
                  plots=tuple(plots), description=description,
                  controller_paths=tuple(sorted(ctx["controller_paths"].items())))
    return [], study


def validate_study(data, base_dir=None) -> list:
    """Every problem of a study, at once.

    Parameters
    ----------
    data : dict
        The parsed study (TOML or JSON): keys ``name``, ``description``, ``analysis``,
        ``preset``, ``joint_b``, ``set``, ``axes``, ``options``, ``plots``.
    base_dir : path, optional
        Folder that relative controller FMU paths are resolved against.

    Returns
    -------
    list of str
        One message per problem (unknown analysis, key, parameter, option or controller,
        with a difflib hint; empty axis; bad range; bad preset; values out of range...);
        empty when the study is valid.
    """
    return _validate(data, base_dir)[0]


def study_from_dict(data, source=None, base_dir=None) -> Study:
    """Build a :class:`Study` from a dict, or raise :class:`StudyError` listing every problem."""
    problems, study = _validate(data, base_dir)
    if problems:
        raise StudyError(problems, source)
    if "name" not in data and source:
        study = _replace(study, name=Path(source).stem)
    return _replace(study, source=source)


def _parse_file(path: Path):
    text = path.read_text()
    if path.suffix.lower() == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise StudyError([f"not valid JSON: {exc}"], str(path)) from None
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as tomllib
        except ModuleNotFoundError:
            raise StudyError(["reading TOML needs Python >= 3.11 or `pip install tomli`; or write the study as "
                              "JSON"], str(path)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError([f"not valid TOML: {exc}"], str(path)) from None


def load_study(path) -> Study:
    """Read and validate a study file (``.toml`` or ``.json``).

    Parameters
    ----------
    path : path
        The study file.

    Returns
    -------
    Study

    Raises
    ------
    StudyError
        Listing every problem of the file (nothing has run).
    """
    path = Path(path)
    if not path.is_file():
        raise StudyError([f"file not found: {path}"], str(path))
    if path.suffix.lower() not in (".toml", ".json"):
        raise StudyError([f"a study file is .toml or .json, got {path.name!r}"], str(path))
    return study_from_dict(_parse_file(path), source=str(path), base_dir=path.parent)


def builtin_studies() -> dict:
    """The built-in studies of :mod:`bogie.studies`: {name: path}."""
    from bogie import studies

    return studies.study_files()


def resolve_study(name_or_path) -> Study:
    """A study file path, or the name of a built-in study (``bogie sweep --list``)."""
    p = Path(name_or_path)
    if p.suffix.lower() in (".toml", ".json") or p.exists():
        return load_study(p)
    files = builtin_studies()
    if str(name_or_path) in files:
        return load_study(files[str(name_or_path)])
    raise StudyError([f"no study file {str(name_or_path)!r} and no built-in study of that name"
                      f"{_hint(name_or_path, files)}; built-in: {', '.join(files)}"], str(name_or_path))


# ----------------------------------------------------------------------------------------- cases

def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=repr).encode()).hexdigest()


def _resolved_inputs(spec, values) -> dict:
    a = ANALYSES[spec["analysis"]]
    d = dict(a.inputs)
    d.update(spec["fixed"])
    d.update(values)
    d.setdefault("preset", spec["preset"])
    if a.joint_b:
        d.setdefault("joint_b", spec["joint_b"] or "free")
    return d


def case_id(study_or_spec, values: dict) -> str:
    """Stable id of a case: the first 12 hex digits of a SHA-256 of all its resolved inputs.

    The hash covers the analysis, preset, joint B, fixed values, options (with their
    defaults) and the case's axis values, so the same case gets the same id in any
    study file, and changing any input gives a new id.
    """
    spec = study_or_spec.spec() if isinstance(study_or_spec, Study) else study_or_spec
    key = {"analysis": spec["analysis"], "inputs": _resolved_inputs(spec, values), "options": spec["options"]}
    return _digest(key)[:12]


def expand_cases(study: Study) -> list:
    """The cases of a study: the cartesian product of its axes.

    Returns
    -------
    list of dict
        ``{"case_id": str, "index": int, "values": {axis name: value}}`` in a
        deterministic order (the first axis varies slowest, the last fastest).
    """
    spec = study.spec()
    names = study.axis_names
    out = []
    for i, combo in enumerate(itertools.product(*(a.values for a in study.axes))):
        values = dict(zip(names, combo))
        out.append({"case_id": case_id(spec, values), "index": i, "values": values})
    return out


# ----------------------------------------------------------------------------------------- running one case

def _vehicle_params(preset, values):
    """VehicleParameters of ``preset`` with plain and derived values applied."""
    from bogie_core.errors import ParameterError
    from vehicle_fmu.parameters import vehicle_parameters, with_values

    values = dict(values)
    params = vehicle_parameters(preset)
    if "ke" in values:
        ke = values.pop("ke")
        values["ke1"] = values["ke2"] = ke
    kpl = values.pop("k_ppsi_locked", None)
    alpha = values.pop("alpha", None) if kpl is not None else None
    params = with_values(params, values)
    if kpl is not None:
        k_w = float(kpl) / params.b ** 2
        if params.vehicle_type == "model-1":
            a = float(alpha) if alpha is not None else _ratio(params.k_wo, params.k_bo)
            params = params.replace(k_wo=k_w, k_wi=k_w, k_bo=k_w / a, k_bi=k_w / a)
        elif params.vehicle_type == "model-2":
            a = float(alpha) if alpha is not None else _ratio(params.k_wo, params.k_boi)
            params = params.replace(k_wo=k_w, k_wi=k_w, k_boi=k_w / a)
        else:
            raise ParameterError(f"k_ppsi_locked applies to Model I/II, not {params.vehicle_type!r}")
    return params


def _ratio(kw, kb):
    from bogie_core.errors import ParameterError

    if not kb > 0:
        raise ParameterError("k_ppsi_locked without alpha needs a carbody-side spring > 0 to keep their ratio")
    return kw / kb


def _split(inputs):
    """(preset, joint_b, vehicle values, analysis inputs)."""
    vehicle = set(_vehicle_names())
    veh = {k: v for k, v in inputs.items() if k in vehicle}
    rest = {k: v for k, v in inputs.items() if k not in vehicle and k not in CHOICES}
    return inputs["preset"], inputs.get("joint_b"), veh, rest


def _model(preset, joint_b, veh):
    from vehicle_fmu.assembly import build_vehicle

    return build_vehicle(_vehicle_params(preset, veh), joint_b)


def _run_critical_speed(spec, inputs, opts, bundle):
    from bogie.analysis.stability import critical_speed

    preset, joint_b, veh, inp = _split(inputs)
    model = _model(preset, joint_b, veh)
    r = critical_speed(model, float(inp["conicity"]), vmax_kmh=opts["vmax_kmh"], scan_step_kmh=opts["scan_step_kmh"],
                       tolerance_kmh=opts["tolerance_kmh"], classify=bool(opts["classify"]))
    out = {"critical_speed_kmh": r.critical_speed_kmh, "stable": r.critical_speed_kmh is None}
    if opts["classify"]:
        m = r.mode
        out.update(instability=r.instability, mode_nature=m.nature if m else None,
                   mode_bogie=m.bogie if m else None, mode_frequency_hz=m.frequency_hz if m else None)
    return out


def _run_ride(spec, inputs, opts, bundle):
    from bogie.analysis.ride import ride_response

    preset, joint_b, veh, inp = _split(inputs)
    model = _model(preset, joint_b, veh)
    r = ride_response(model, float(inp["speed_kmh"]), float(inp["conicity"]), track=opts["track"],
                      f_min=opts["f_min"], f_max=opts["f_max"], n_freq=int(opts["n_freq"]))
    out = {f"weighted_rms_{p}_mg": float(r.weighted_rms_mg[p]) for p in _POINTS}
    out["max_weighted_rms_mg"] = max(out.values())
    out.update({f"stroke_rms_{s}_mm": float(r.stroke_rms_mm[s]) for s in _STROKES})
    return out


def _run_curving(spec, inputs, opts, bundle):
    from bogie.analysis.curving import necessary_conicity, steady_curving

    preset, joint_b, veh, inp = _split(inputs)
    model = _model(preset, joint_b, veh)
    r = steady_curving(model, float(inp["radius"]), float(inp["conicity"]), float(inp["cant_deficiency"]))
    y, psi = r.lateral_displacement_mm, r.attack_angle_mrad
    out = {f"lateral_displacement_w{i + 1}_mm": float(y[i]) for i in range(4)}
    out.update({f"attack_angle_w{i + 1}_mrad": float(psi[i]) for i in range(4)})
    out.update(max_abs_lateral_displacement_mm=float(max(abs(y))), max_abs_attack_angle_mrad=float(max(abs(psi))),
               flange_contact=bool(r.flange_contact))
    if opts["necessary_conicity"]:
        out["necessary_conicity"] = necessary_conicity(model, float(inp["radius"]), float(inp["cant_deficiency"]))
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
        import atexit

        atexit.register(lambda: [shutil.rmtree(p, ignore_errors=True) for p in _BUNDLE_DIRS.values()])
    _BUNDLE_DIRS[key] = d
    return d


def _vehicle_overrides(preset, veh) -> str:
    """The vehicle FMU's ``overrides`` string (NAME=VALUE;...) for plain and derived values."""
    from vehicle_fmu.parameters import PARAMETER_SPECS, vehicle_parameters

    if not veh:
        return ""
    base = vehicle_parameters(preset)
    p = _vehicle_params(preset, veh)
    return ";".join(f"{n}={getattr(p, n)!r}" for n in PARAMETER_SPECS if getattr(p, n) != getattr(base, n))


def _run_cosim(spec, inputs, opts, bundle):
    from bogie.cosim.master import CoSimulationError, Master
    from bogie.cosim.scenarios import CONTROLLER_FMUS, default_scenario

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
    system = default_scenario(fmu_dir, speed=float(inp["speed_kmh"]) / 3.6, conicity=float(inp["conicity"]),
                              seed=int(inp["seed"]), controller=ctrl, preset=preset, overrides=overrides,
                              stop_time=opts["stop_time"], start_distance=opts["start_distance"],
                              step_size=float(inp["step_size"]), route=opts["route"],
                              irregularities=opts["irregularities"], algorithm=inp["algorithm"],
                              input_hold=inp["input_hold"])
    out_dir = Path(tempfile.mkdtemp(prefix="bogie_sweep_case_"))
    error = None
    try:
        try:
            summary = Master(system, out_dir, output_interval=opts["output_interval"], progress=False).run().summary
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
    if error:
        out["error"] = error
    return out


_RUNNERS = {"critical-speed": _run_critical_speed, "ride": _run_ride, "curving": _run_curving,
            "cosim": _run_cosim}


def _one_line(exc) -> str:
    msg = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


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
    try:
        inputs = _resolved_inputs(study_spec, case["values"])
        out = _RUNNERS[study_spec["analysis"]](study_spec, inputs, study_spec["options"], fmu_bundle)
        out.setdefault("error", None)
    except Exception as exc:  # one failing case must not stop the others
        out = {"error": _one_line(exc)}
    out["case_id"] = case["case_id"]
    return out


def run_cases(study_spec: dict, cases: list, fmu_bundle=None) -> list:
    """:func:`run_case` over a chunk of cases (the unit of work sent to a worker)."""
    return [run_case(study_spec, c, fmu_bundle) for c in cases]


# ----------------------------------------------------------------------------------------- the table

def table_columns(study: Study) -> list:
    """Columns of the results table as (name, type): case_id, the axes, the figures, error."""
    a = ANALYSES[study.analysis]
    cols = [("case_id", "str")]
    for ax in study.axes:
        t = "str" if not ax.numeric else ("int" if ax.name == "seed" else "float")
        cols.append((ax.name, t))
    cols += [(f.name, f.type) for f in a.figures(dict(study.options))]
    cols.append(("error", "str"))
    return cols


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    if hasattr(v, "item"):  # numpy scalars
        return _fmt(v.item())
    return str(v)


def _parse(text, typ):
    if text == "":
        return None
    if typ == "float":
        return float(text)
    if typ == "int":
        return int(text)
    if typ == "bool":
        return text == "true"
    return text


def _read_rows(path: Path, header: list):
    """Rows of an existing results.csv as lists of strings (complete rows only) or None when the header differs."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            head = next(reader)
        except StopIteration:
            return []
        if head != header:
            return None
        return [r for r in reader if len(r) == len(header)]


def read_results(path, study: Study | None = None) -> list:
    """A results table as a list of dicts (typed when the study is given, else floats where they parse).

    Parameters
    ----------
    path : path
        ``results.csv`` or the output folder holding it.
    study : Study, optional
    """
    path = Path(path)
    if path.is_dir():
        path = path / _RESULTS
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        head = next(reader)
        rows = [r for r in reader if len(r) == len(head)]
    types = dict(table_columns(study)) if study is not None else {}

    def conv(name, text):
        if name in types:
            return _parse(text, types[name])
        if text in ("true", "false"):
            return text == "true"
        try:
            return float(text) if text != "" else None
        except ValueError:
            return text

    return [{h: conv(h, t) for h, t in zip(head, r)} for r in rows]


def _write_parquet(study, rows, path) -> bool:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    types = {"float": pa.float64(), "int": pa.int64(), "bool": pa.bool_(), "str": pa.string()}
    cols = table_columns(study)
    arrays = {n: pa.array([_parse(r[i], t) for r in rows], type=types[t]) for i, (n, t) in enumerate(cols)}
    table = pa.table(arrays)
    table = table.replace_schema_metadata({"study": json.dumps(study.to_dict(), default=repr)})
    tmp = Path(str(path) + ".part")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return True


# ----------------------------------------------------------------------------------------- executors

class _LocalBackend:
    """A process pool of spawned processes (no inherited threads or FMU instances).

    At most ``workers + 1`` chunks are in flight, so a crashing worker process (which breaks
    the whole pool) takes down only those; they are then re-run case by case, one at a time.
    """

    def __init__(self, workers):
        self.workers = workers
        self.max_in_flight = workers + 1
        self.pool = None
        self.pending = set()

    def start(self, spec, bundle):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self.spec = spec
        self.pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=mp.get_context("spawn"))

    def submit(self, chunk):
        fut = self.pool.submit(run_cases, self.spec, chunk)
        self.pending.add(fut)
        return fut

    def next_done(self):
        from concurrent.futures import FIRST_COMPLETED, wait

        done, _ = wait(self.pending, return_when=FIRST_COMPLETED)
        self.pending -= done
        return list(done)

    def broken(self, exc):
        from concurrent.futures.process import BrokenProcessPool

        return isinstance(exc, BrokenProcessPool)

    def restart(self):
        self.close()
        self.start(self.spec, None)

    def close(self, cancel=False):
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=cancel)
            self.pool = None
        self.pending = set()


class _SerialBackend:
    """In this process, one chunk at a time (debugging, profiling)."""

    max_in_flight = 1

    def start(self, spec, bundle):
        self.spec, self.bundle, self.done = spec, bundle, []

    def submit(self, chunk):
        from concurrent.futures import Future

        fut = Future()
        fut.set_result(run_cases(self.spec, chunk, self.bundle))
        self.done.append(fut)
        return fut

    def next_done(self):
        done, self.done = self.done, []
        return done

    def broken(self, exc):
        return False

    def close(self, cancel=False):
        pass


def _code_archive() -> Path:
    """A zip of this project's Python packages, for Client.upload_file (workers without the project)."""
    from bogie.cosim.build import ROOT

    path = Path(tempfile.mkdtemp(prefix="bogie_code_")) / "bogie_project.zip"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for pkg in ("vehicle_fmu", "track_fmu", "controller_fmu", "bogie_core", "bogie"):
            for f in sorted((ROOT / pkg).rglob("*")):
                if f.is_file() and "__pycache__" not in f.parts and f.suffix in (".py", ".toml", ".json"):
                    zf.write(f, f.relative_to(ROOT).as_posix())
    return path


def _probe():
    """Run on a Dask worker before the cases: imports the analysis code."""
    import importlib

    importlib.import_module("bogie.analysis.stability")
    importlib.import_module("vehicle_fmu.assembly")

    return os.getpid()


class _DaskBackend:
    """A Dask distributed cluster: an address, or ``local`` for a LocalCluster of ``workers`` processes."""

    max_in_flight = 10 ** 9  # submit everything: the scheduler balances the load

    def __init__(self, address, workers, upload_code=False):
        self.address, self.workers, self.upload_code = address, workers, upload_code
        self.cluster = self.client = None

    def start(self, spec, bundle):
        try:
            import logging

            from distributed import Client, LocalCluster
        except ImportError:
            raise StudyError("--dask needs dask.distributed: pip install 'perfect-steering-bogie[dask]' "
                             "(or pip install 'dask[distributed]')") from None
        self.spec = spec
        if self.address == "local":
            import dask

            # the statistical profiler samples every worker thread each 10 ms: on a small machine that is
            # CPU the cases need; the nannies hand this configuration to their worker processes
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                            dashboard_address=None, silence_logs=logging.WARNING)
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(self.address, timeout=30)
            except OSError as exc:
                raise StudyError(f"cannot reach the Dask scheduler at {self.address!r}: {exc}") from None
        if self.upload_code:
            self.client.upload_file(str(_code_archive()))
        try:  # the workers must be able to import this project (and so unpickle run_cases)
            self.client.submit(_probe, pure=False).result(timeout=120)
        except Exception as exc:
            self.close()
            raise StudyError(f"the Dask workers at {self.address!r} cannot run the cases ({_one_line(exc)}): "
                             "install this project on them or pass --upload-code") from None
        # the FMUs go to every worker once (broadcast); each task names the scattered bundle
        self.bundle = self.client.scatter([bundle], broadcast=True)[0] if bundle is not None else None
        from distributed import as_completed

        self.completed = as_completed()

    def submit(self, chunk):
        fut = self.client.submit(run_cases, self.spec, chunk, self.bundle, pure=False)
        self.completed.add(fut)
        return fut

    def next_done(self):
        return list(self.completed.next_batch(block=True))

    def broken(self, exc):
        return False  # the scheduler retires a worker that dies and reschedules its tasks elsewhere

    def close(self, cancel=False):
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None


def _fmu_bundle(study, fmu_dir) -> dict:
    """The FMU files a co-simulation study needs, as bytes (for workers without the client's filesystem)."""
    from bogie.cosim.scenarios import CONTROLLER_FMUS

    fmu_dir = Path(fmu_dir)
    ctrls = {v for a in study.axes if a.name == "controller" for v in a.values}
    ctrls |= {dict(study.fixed).get("controller", ANALYSES["cosim"].inputs["controller"])}
    names = ["BogieVehicle.fmu", "BogieTrack.fmu"] + sorted(CONTROLLER_FMUS[c] for c in ctrls if c in CONTROLLER_FMUS)
    files = {n: (fmu_dir / n).read_bytes() for n in names}
    custom = {}
    for value, path in dict(study.controller_paths).items():
        data = Path(path).read_bytes()
        name = f"custom_{hashlib.sha256(data).hexdigest()[:10]}_{Path(path).name}"
        files[name] = data
        custom[value] = name
    h = hashlib.sha256()
    for n in sorted(files):
        h.update(n.encode())
        h.update(hashlib.sha256(files[n]).digest())
    return {"digest": h.hexdigest(), "files": files, "controllers": custom}


def _ensure_fmus(study, fmu_dir):
    from bogie.cosim.build import build_fmus
    from bogie.cosim.scenarios import CONTROLLER_FMUS

    fmu_dir = Path(fmu_dir)
    ctrls = {v for a in study.axes if a.name == "controller" for v in a.values}
    ctrls |= {dict(study.fixed).get("controller", ANALYSES["cosim"].inputs["controller"])}
    need = ["BogieVehicle", "BogieTrack"] + [CONTROLLER_FMUS[c][:-4] for c in ctrls if c in CONTROLLER_FMUS]
    missing = [n for n in need if not (fmu_dir / f"{n}.fmu").is_file()]
    if missing:
        import sys

        print(f"building {', '.join(missing)} into {fmu_dir} ...", file=sys.stderr)
        saved = list(sys.path)
        try:
            build_fmus(fmu_dir, missing)
        finally:
            sys.path[:] = saved


@dataclass
class SweepResult:
    """What :func:`run_study` did.

    Attributes
    ----------
    out_dir, csv_path : Path
    parquet_path : Path or None
        None when pyarrow is not installed.
    plot_paths : list of Path
    n_cases, n_computed, n_skipped, n_failed : int
        Cases in the study; computed by this run; skipped (already in the table); with an error.
    wall_time_s : float
        Wall-clock time of the run [s].
    """

    out_dir: Path
    csv_path: Path
    parquet_path: Path | None
    plot_paths: list = field(default_factory=list)
    n_cases: int = 0
    n_computed: int = 0
    n_skipped: int = 0
    n_failed: int = 0
    n_dropped: int = 0
    wall_time_s: float = 0.0


def _auto_chunk(study, n_todo, workers):
    if ANALYSES[study.analysis].per_case_cost == "large":
        return 1
    return max(1, min(50, math.ceil(n_todo / (max(workers, 1) * 16))))


def run_study(study: Study, out_dir, executor: str = "local", dask_address: str | None = None, workers: int = 2,
              progress: bool = True, plots: bool = True, retry_failed: bool = False, restart: bool = False,
              fmu_dir=None, chunk_size: int | None = None, upload_code: bool = False) -> SweepResult:
    """Run every case of a study not yet in ``out_dir/results.csv``.

    Parameters
    ----------
    study : Study
    out_dir : path
        Output folder: ``results.csv`` (appended as cases finish, flushed each chunk; rewritten
        in case order at the end), ``results.parquet`` (when pyarrow is installed), ``study.json``
        and one PNG per plotted figure.
    executor : {"local", "dask", "serial"}
        ``local``: a process pool of ``workers`` processes; ``dask``: a Dask distributed
        cluster at ``dask_address`` (``"local"`` starts a LocalCluster of ``workers``
        single-threaded processes); ``serial``: this process.
    dask_address : str, optional
        Scheduler address such as ``tcp://host:8786``, or ``"local"``.
    workers : int
        Processes of the local pool / LocalCluster (default 2).
    progress : bool
        Show a tqdm progress bar with ETA (on stderr).
    plots : bool
        Write the line/contour plots.
    retry_failed : bool
        Also recompute the cases recorded with an error.
    restart : bool
        Discard the folder's previous results first (also needed when the folder holds
        another study's results: same axes are fine, other analysis/preset/set/options are not).
    fmu_dir : path, optional
        Where the FMUs are (co-simulation; default ``fmus/`` of the checkout; missing ones are built).
        The local pool reads them there; on Dask they are shipped as bytes, broadcast once to
        every worker and written into a folder of each worker process.
    chunk_size : int, optional
        Cases per task (default: 1 for co-simulation, else about 16 tasks per worker, <= 50 cases).
    upload_code : bool
        Dask only: also send this project's Python packages to the workers (Client.upload_file),
        for workers where the project is not installed.

    Returns
    -------
    SweepResult

    Raises
    ------
    StudyError
        Bad executor or workers, the folder holds another study's results, Dask missing or unreachable.
    """
    started = time.perf_counter()
    if executor not in ("local", "dask", "serial"):
        raise StudyError(f"executor must be 'local', 'dask' or 'serial', got {executor!r}")
    if executor == "dask" and not dask_address:
        raise StudyError("executor 'dask' needs dask_address (a scheduler address or 'local')")
    if not (isinstance(workers, int) and workers >= 1):
        raise StudyError(f"workers must be an integer >= 1, got {workers!r}")
    if chunk_size is not None and not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise StudyError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, study_path, pq_path = out_dir / _RESULTS, out_dir / _STUDY_JSON, out_dir / _PARQUET
    if restart:
        for p in [csv_path, pq_path] + sorted(out_dir.glob("*.png")):
            p.unlink(missing_ok=True)
    elif study_path.is_file() and csv_path.is_file():
        try:
            old = json.loads(study_path.read_text()).get("fingerprint")
        except (OSError, ValueError):
            old = None
        if old is not None and old != study.fingerprint():
            raise StudyError(f"{out_dir} holds results of a different study (analysis, preset, joint_b, set or "
                             "options differ): use another output folder or --restart to discard them")
    study_path.write_text(json.dumps(study.to_dict(), indent=1, default=repr))

    cols = table_columns(study)
    header = [c for c, _ in cols]
    cases = expand_cases(study)
    rows = {}
    if csv_path.is_file():
        old_rows = _read_rows(csv_path, header)
        if old_rows is None:
            raise StudyError(f"{csv_path} has other columns than this study's table: use another output folder "
                             "or --restart")
        for r in old_rows:
            if retry_failed and r[-1]:
                continue
            rows[r[0]] = r
    # rewrite what is kept (drops a half-written last line, and the failed rows when retrying them)
    _write_csv(csv_path, header, list(rows.values()))
    todo = [c for c in cases if c["case_id"] not in rows]
    n_skipped = len(cases) - len(todo)
    spec = study.spec()
    bundle = None
    if study.analysis == "cosim" and todo:
        from bogie.cosim.build import DEFAULT_DEST

        fmu_dir = Path(fmu_dir or DEFAULT_DEST).resolve()
        _ensure_fmus(study, fmu_dir)
        if executor == "dask":
            bundle = _fmu_bundle(study, fmu_dir)
        else:
            spec["fmu_dir"] = str(fmu_dir)
    n_computed = 0
    if todo:
        size = chunk_size or _auto_chunk(study, len(todo), workers)
        chunks = [todo[i:i + size] for i in range(0, len(todo), size)]
        backend = {"local": lambda: _LocalBackend(workers), "serial": _SerialBackend,
                   "dask": lambda: _DaskBackend(dask_address, workers, upload_code)}[executor]()
        n_computed = _execute(backend, spec, bundle, chunks, csv_path, header, rows, len(cases), n_skipped,
                              progress, study.name)
    # the final table: this study's cases in case order
    wanted = {c["case_id"] for c in cases}
    n_dropped = sum(1 for k in rows if k not in wanted)
    final = [rows[c["case_id"]] for c in cases if c["case_id"] in rows]
    _write_csv(csv_path, header, final)
    parquet = pq_path if _write_parquet(study, final, pq_path) else None
    plot_paths = plot_study(study, read_results(csv_path, study), out_dir) if plots else []
    n_failed = sum(1 for r in final if r[-1])
    return SweepResult(out_dir, csv_path, parquet, plot_paths, len(cases), n_computed, n_skipped, n_failed,
                       n_dropped, time.perf_counter() - started)


def _write_csv(path, header, rows):
    tmp = Path(str(path) + ".part")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    os.replace(tmp, path)


def _execute(backend, spec, bundle, chunks, csv_path, header, rows, n_total, n_skipped, progress, desc) -> int:
    """Run the chunks on a backend, appending each finished chunk's rows to the CSV; returns cases computed.

    A task that dies (its worker process crashed, or the task could not run) is split into single
    cases. After a crash of the local pool the suspects are re-run one at a time in a fresh pool, so
    a case that takes its worker down is recorded with that error and the others are computed.
    """
    from collections import deque

    from tqdm import tqdm

    done = 0
    values_of = {c["case_id"]: c for ch in chunks for c in ch}
    bar = tqdm(total=n_total, initial=n_skipped, unit="case", desc=desc, disable=not progress, smoothing=0.05,
               dynamic_ncols=True)
    fh = open(csv_path, "a", newline="")
    writer = csv.writer(fh)

    def record(results):
        nonlocal done
        for res in results:
            row = dict.fromkeys(header, "")
            row["case_id"] = res["case_id"]
            row.update({k: _fmt(v) for k, v in values_of[res["case_id"]]["values"].items()})
            row.update({k: _fmt(v) for k, v in res.items() if k in row and k != "case_id"})
            rows[res["case_id"]] = [row[h] for h in header]
            writer.writerow(rows[res["case_id"]])
        fh.flush()
        done += len(results)
        bar.update(len(results))

    def failed(ch, exc, alone):
        return [{"case_id": c["case_id"], "error": ("worker process died while running this case alone: "
                                                    if alone else "task failed: ") + _one_line(exc)} for c in ch]

    queue, quarantine, in_flight = deque(chunks), deque(), {}
    try:
        backend.start(spec, bundle)
        while queue or quarantine or in_flight:
            if quarantine:
                if not in_flight:
                    ch = quarantine.popleft()
                    in_flight[backend.submit(ch)] = (ch, True)
            else:
                while queue and len(in_flight) < backend.max_in_flight:
                    ch = queue.popleft()
                    in_flight[backend.submit(ch)] = (ch, False)
            broken = False
            finished = backend.next_done()
            while finished:
                for fut in finished:
                    ch, alone = in_flight.pop(fut)
                    try:
                        results = fut.result()
                    except Exception as exc:
                        if backend.broken(exc):
                            broken = True
                            if alone:
                                record(failed(ch, exc, True))
                            else:
                                quarantine.extend([c] for c in ch)
                        elif len(ch) > 1:
                            queue.extendleft([c] for c in reversed(ch))
                        else:
                            record(failed(ch, exc, False))
                        continue
                    record(results)
                # a broken pool fails every task still in it: collect them all before restarting
                finished = backend.next_done() if broken and in_flight else None
            if broken:
                backend.restart()
    except BaseException:
        backend.close(cancel=True)
        raise
    finally:
        fh.close()
        bar.close()
    backend.close()
    return done


# ----------------------------------------------------------------------------------------- plots

_REPLICATE = ("seed",)


def _label(name):
    from vehicle_fmu.parameters import PARAMETER_SPECS

    if name in PARAMETER_SPECS:
        return f"{name} [{PARAMETER_SPECS[name].unit}]"
    if name in INPUTS and INPUTS[name][0]:
        return f"{name} [{INPUTS[name][0]}]"
    units = {"ke": "N/m", "ke1": "N/m", "ke2": "N/m", "ke3": "N/m", "k_ppsi_locked": "N*m/rad", "alpha": "-"}
    return f"{name} [{units[name]}]" if name in units else name


def _use_log(axis):
    if axis.spacing != "values":
        return axis.spacing == "log"
    vals = [float(v) for v in axis.values]
    return min(vals) > 0 and max(vals) / min(vals) > 50


def plot_study(study: Study, rows: list, out_dir) -> list:
    """Line plots (1 numeric axis) or contour maps (2 numeric axes) of the study's plot figures.

    Other axes with a few values become separate lines (1-D) or panels (2-D, up to two such
    axes); a ``seed`` axis is averaged over (lines show the mean and the min-max band). For
    critical speeds, cases stable up to vmax are drawn at vmax. Studies of other shapes get no
    plot. Returns the PNG paths written (``<figure>.png``).
    """
    import numpy as np

    if study.analysis == "cosim" and any(a.name == "step_size" and len(a.values) > 1 for a in study.axes):
        from bogie.studies.convergence import plot_step_convergence

        return plot_step_convergence(study, rows, out_dir)
    numeric = [a for a in study.axes if a.numeric and a.name not in _REPLICATE and len(a.values) > 1]
    replicate = [a for a in study.axes if a.name in _REPLICATE and len(a.values) > 1]
    others = [a for a in study.axes if a not in numeric and a not in replicate and len(a.values) > 1]
    if not numeric or len(numeric) > 2 + 2:
        return []
    if len(numeric) == 1:
        x, y, group = numeric[0], None, others
        if math.prod(len(a.values) for a in group) > 12:
            return []
    else:
        x, y = numeric[0], numeric[1]
        group = numeric[2:] + others
        if len(group) > 2 or any(len(a.values) > 8 for a in group):
            return []
    plt = _plt()
    opts = dict(study.options)
    vmax = opts.get("vmax_kmh")
    paths = []
    for fig_name in study.plots:
        def val(r):
            v = r.get(fig_name)
            if fig_name == "critical_speed_kmh" and r.get("stable") and not r.get("error"):
                return float(vmax)
            return np.nan if v is None or isinstance(v, str) else float(v)

        combos = list(itertools.product(*(a.values for a in group))) or [()]
        gnames = [a.name for a in group]
        title = f"{study.name}: {fig_name}"
        if fig_name == "critical_speed_kmh":
            title += f" (stable to {vmax:g} km/h drawn at {vmax:g})"
        if y is None:
            fig, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
            for combo in combos:
                sel = [r for r in rows if all(r.get(n) == v for n, v in zip(gnames, combo))]
                xs = list(x.values)
                data = [[val(r) for r in sel if r.get(x.name) == xv] for xv in xs]
                mean = np.array([np.nanmean(d) if d and not np.all(np.isnan(d)) else np.nan for d in data])
                lab = ", ".join(f"{n}={v}" for n, v in zip(gnames, combo)) or None
                line, = ax.plot(xs, mean, marker="o", ms=3, label=lab)
                if replicate:
                    lo = np.array([np.nanmin(d) if d and not np.all(np.isnan(d)) else np.nan for d in data])
                    hi = np.array([np.nanmax(d) if d and not np.all(np.isnan(d)) else np.nan for d in data])
                    ax.fill_between(xs, lo, hi, alpha=0.2, color=line.get_color())
            if _use_log(x):
                ax.set_xscale("log")
            ax.set_xlabel(_label(x.name))
            ax.set_ylabel(fig_name)
            if replicate:
                title += f"\nlines: mean over {replicate[0].name}; bands: min to max"
            ax.grid(True, which="both", alpha=0.4)
            if combos != [()]:
                ax.legend(fontsize=7)
            ax.set_title(title, fontsize=9)
        else:
            nr = len(group[0].values) if len(group) == 2 else 1
            nc = len(group[-1].values) if group else 1
            fig, axs = plt.subplots(nr, nc, figsize=(4.2 * nc + 1.2, 3.6 * nr + 0.6), squeeze=False,
                                    layout="constrained")
            grids = []
            xi = {v: i for i, v in enumerate(x.values)}
            yi = {v: i for i, v in enumerate(y.values)}
            for combo in combos:
                acc = [[[] for _ in x.values] for _ in y.values]
                for r in rows:
                    if all(r.get(n) == v for n, v in zip(gnames, combo)) and r.get(x.name) in xi \
                            and r.get(y.name) in yi:
                        acc[yi[r[y.name]]][xi[r[x.name]]].append(val(r))
                Z = np.array([[np.nanmean(c) if c and not np.all(np.isnan(c)) else np.nan for c in row]
                              for row in acc])
                grids.append(Z)
            finite = np.concatenate([g[np.isfinite(g)] for g in grids]) if grids else np.array([])
            levels = np.linspace(finite.min(), finite.max(), 13) if finite.size and finite.max() > finite.min() \
                else None
            cs = None
            for k, (combo, Z) in enumerate(zip(combos, grids)):
                ax = axs[k // nc][k % nc]
                X, Y = np.meshgrid(np.array(x.values, float), np.array(y.values, float))
                if levels is not None and np.isfinite(Z).sum() >= 4:
                    cs = ax.contourf(X, Y, np.ma.masked_invalid(Z), levels=levels, cmap="viridis")
                    ax.contour(X, Y, np.ma.masked_invalid(Z), levels=levels, colors="k", linewidths=0.3)
                if _use_log(x):
                    ax.set_xscale("log")
                if _use_log(y):
                    ax.set_yscale("log")
                ax.set_xlabel(_label(x.name), fontsize=8)
                ax.set_ylabel(_label(y.name), fontsize=8)
                if combo:
                    ax.set_title(", ".join(f"{n}={v:g}" if isinstance(v, float) else f"{n}={v}"
                                           for n, v in zip(gnames, combo)), fontsize=8)
            if cs is not None:
                fig.colorbar(cs, ax=axs.ravel().tolist(), label=fig_name)
            fig.suptitle(title, fontsize=9)
        p = Path(out_dir) / f"{fig_name}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
