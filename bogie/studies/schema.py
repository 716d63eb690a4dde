"""The study: its schema (analyses, inputs, figures), validation of a study file and loading.

A *study* (a TOML or JSON file, see ``docs/sweeps.md`` and ``bogie sweep --help``) names an analysis, a
base preset, fixed values and the axes to sweep. :func:`validate_study` returns every problem at once;
:func:`load_study` / :func:`study_from_dict` give a frozen :class:`Study` or raise :class:`StudyError`
listing them before anything runs.

Units: SI for vehicle parameters, metres for radii, radians for cant deficiency; the study inputs
and options named ``*_kmh`` are in km/h (the study file is a user-facing edge, like the CLI).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the tomli backport (a dependency there)
    import tomli as tomllib

from bogie.analysis.limits import LIMITS
from bogie.analysis.ride import POINTS, STROKES
from bogie.cosim.scenarios import CONTROLLER_FMUS, DEFAULT_STEP_SIZE, INPUT_HOLDS
from bogie.cosim.system import ALGORITHMS
from bogie.studies.axes import MAX_CASES, Axis, grid, is_number, parse_axis
from bogie_core.errors import StudyError
from track_fmu.routes import ROUTES
from vehicle_fmu.assembly import LOCKED_FORMS
from vehicle_fmu.parameters import (
    DERIVED_PARAMETERS,
    PARAMETER_SPECS,
    PRESETS,
    derived_parameter_conflicts,
    did_you_mean,
    unknown_parameter_message,
)

def digest(obj) -> str:
    """SHA-256 hex digest of a JSON-able object (keys sorted): the root of case ids and fingerprints."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=repr).encode()).hexdigest()


#: Folder of the built-in studies (``bogie sweep --list``).
STUDY_DIR = Path(__file__).resolve().parent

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
#: Largest seed a co-simulation case may have: the track FMU's seed is an FMI 2.0 Integer (a 32-bit
#: fmi2Integer), and a larger value would wrap silently at that boundary (seed 2**32 + 1 ran as seed 1).
from bogie_core.contracts import FMI_INTEGER_MAX  # noqa: E402  (the one definition)

#: Default per-case timeout [s] by per-case cost (the study key ``case_timeout_s`` overrides it): a case
#: that runs longer is recorded with a timeout error and the others go on.
DEFAULT_CASE_TIMEOUT_S = {"small": 300.0, "large": 3600.0}

# Study-level choices that may also be axes (categorical)
CHOICES = {
    "preset": "vehicle parameter preset",
    "joint_b": "joint B of every steering lever: free (perfect steering) or locked (conventional form)",
    "locked_form": "reading of the locked form (axis only, with joint_b = locked): levers (the explicit levers "
                   "held, as the FMU; default) or thesis (one k_spsi = k_ppsi/alpha a bogie, Sec. 7.2)",
    "contact": "wheel-rail contact model (an axis or a [set] value; critical-speed, curving and cosim): linear (the "
               "thesis's, the default) or nonlinear (rising conicity, flange contact, saturating creep; "
               "docs/nonlinear-contact.md)",
}
#: Values of the ``contact`` choice; a study without it runs the linear model and keeps its case ids.
CONTACT_MODELS = ("linear", "nonlinear")
#: Analyses that take the ``contact`` choice (cosim: the vehicle FMU's parameter ``contact``).
CONTACT_ANALYSES = ("critical-speed", "curving", "cosim")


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

    def figures(self, options: dict, contact: bool = False) -> list:
        """The figure columns for these (resolved) options; ``contact``: the study has the contact choice."""
        figs = _FIGURES[self.name](options)
        return figs + _CONTACT_FIGURES.get(self.name, []) if contact else figs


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


def _ride_figures(opts):
    return ([Figure(f"weighted_rms_{p}_mg", "float", "mg", f"ISO 2631 weighted rms at point {p} (Eq. 5-7)")
             for p in POINTS]
            + [Figure("max_weighted_rms_mg", "float", "mg", "largest weighted rms over A-E")]
            + [Figure(f"stroke_rms_{s}_mm", "float", "mm", f"rms stroke {s}") for s in STROKES])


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


# Extra columns of a study with the contact choice (empty for its linear cases)
_CONTACT_FIGURES = {
    "critical-speed": [Figure("bifurcation", "str", "", "nonlinear cases: supercritical or subcritical (the "
                              "critical_speed_kmh column holds the nonlinear critical speed)"),
                       Figure("linear_critical_speed_kmh", "float", "km/h",
                              "nonlinear cases: the linear critical speed beside it")],
    "curving": [Figure("max_flange_force_kN", "float", "kN", "nonlinear cases: largest flange force"),
                Figure("max_derailment_quotient", "float", "-", "nonlinear cases: largest Y/Q of a wheelset"),
                Figure("nadal_limit", "float", "-", "nonlinear cases: Nadal's limit of Y/Q")],
    # the vehicle FMU reports these with either contact model (linear: no flange force; the flag marks where
    # the linear model is beyond its flange clearance)
    "cosim": [Figure("flange_contact_time_s", "float", "s", "time with any wheelset beyond the flange clearance"),
              Figure("max_flange_force_kN", "float", "kN", "largest flange force of a wheelset (0 with linear "
                     "contact)"),
              Figure("max_derailment_quotient", "float", "-", "nonlinear cases: largest Y/Q of a wheelset")],
}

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
        "cosim", "co-simulation of the default scenario (bogie.cosim.scenarios.default_scenario, "
                 "bogie.cosim.scenarios.run_system)",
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

_TOP_KEYS = ("name", "description", "analysis", "preset", "joint_b", "set", "axes", "options", "plots",
             "case_timeout_s")


def vehicle_names():
    """Every name a study may set on the vehicle: the parameters and the derived parameters."""
    return list(PARAMETER_SPECS) + list(DERIVED_PARAMETERS)


# ----------------------------------------------------------------------------------------- the study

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
    case_timeout_s: float = DEFAULT_CASE_TIMEOUT_S["small"]

    @property
    def n_cases(self) -> int:
        return math.prod(len(a.values) for a in self.axes)

    @property
    def axis_names(self) -> list:
        return [a.name for a in self.axes]

    @property
    def has_contact(self) -> bool:
        """Whether the study chooses the contact model (a ``contact`` axis or [set] value)."""
        return "contact" in self.axis_names or "contact" in dict(self.fixed)

    def spec(self) -> dict:
        """The plain, picklable dict that :func:`run_case` needs (no file paths of the client but FMU ones)."""
        return {"name": self.name, "analysis": self.analysis, "preset": self.preset, "joint_b": self.joint_b,
                "fixed": dict(self.fixed), "options": dict(self.options),
                "controller_paths": dict(self.controller_paths), "fmu_dir": None,
                "case_timeout_s": self.case_timeout_s}

    def fingerprint(self) -> str:
        """Hash of everything but the axes: two studies with the same fingerprint may share an output folder."""
        d = {k: v for k, v in self.spec().items() if k not in ("name", "fmu_dir", "controller_paths", "case_timeout_s")}
        return digest(d)

    def with_num(self, num: int) -> "Study":
        """The same study with every start/stop range axis re-gridded to ``num`` points (a quick look)."""
        if not (isinstance(num, int) and num >= 2):
            raise StudyError([f"--num must be an integer >= 2, got {num!r}"], self.source)
        axes = []
        for a in self.axes:
            if a.spacing in ("linear", "log"):
                a = Axis(a.name, tuple(grid(a.values[0], a.values[-1], num, a.spacing == "log")), a.spacing)
            axes.append(a)
        n = math.prod(len(a.values) for a in axes)
        if n > MAX_CASES:
            raise StudyError([f"--num {num}: {n} cases is more than the limit of {MAX_CASES}"], self.source)
        return dataclasses.replace(self, axes=tuple(axes))

    def to_dict(self) -> dict:
        """JSON-able description (written to the output folder as study.json)."""
        return {"name": self.name, "description": self.description, "analysis": self.analysis,
                "preset": self.preset, "joint_b": self.joint_b, "set": dict(self.fixed),
                "axes": {a.name: {"values": list(a.values), "spacing": a.spacing} for a in self.axes},
                "options": dict(self.options), "plots": list(self.plots), "source": self.source,
                "case_timeout_s": self.case_timeout_s, "fingerprint": self.fingerprint(), "n_cases": self.n_cases}



def _check_value(name, value, ctx, problems, where, base_dir, analysis=None):
    """Append a problem when ``value`` is not valid for ``name``; returns the normalised value."""
    if name in ("preset", "joint_b", "locked_form") and not isinstance(value, str):
        hint = " (to sweep it, give the list in [axes])" if isinstance(value, list) and where == name else ""
        problems.append(f"{where}: {name} must be a name (a string), got {value!r}{hint}")
        return value
    if name == "preset":
        if value not in PRESETS:
            problems.append(f"{where}: unknown preset {value!r}{did_you_mean(value, PRESETS)}; "
                            f"choose one of {', '.join(PRESETS)}")
        return value
    if name == "joint_b":
        if value not in ("free", "locked"):
            problems.append(f"{where}: joint_b must be 'free' or 'locked', got {value!r}")
        return value
    if name == "contact":
        if value not in CONTACT_MODELS:
            problems.append(f"{where}: contact must be one of {', '.join(CONTACT_MODELS)}, got {value!r}")
        return value
    if name == "locked_form":
        if value not in LOCKED_FORMS:
            problems.append(f"{where}: locked_form must be one of {', '.join(LOCKED_FORMS)}, got {value!r}")
        return value
    if name == "controller":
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
                problems.append(f"{where}: unknown controller {value!r}{did_you_mean(value, CONTROLLER_FMUS)}; use one of "
                                f"{', '.join(CONTROLLER_FMUS)} or a path to an .fmu")
        return value
    if name in ("algorithm", "input_hold"):
        allowed = ALGORITHMS if name == "algorithm" else INPUT_HOLDS
        if value not in allowed:
            problems.append(f"{where}: {name} must be one of {', '.join(allowed)}, got {value!r}")
        return value
    if name == "seed":
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
            problems.append(f"{where}: seed must be an integer >= 0, got {value!r}")
        elif value > FMI_INTEGER_MAX:
            problems.append(f"{where}: seed {value} is above {FMI_INTEGER_MAX}, the largest FMI Integer (32-bit) "
                            "the track FMU takes; it would wrap to another seed")
        return value
    if not (is_number(value) and math.isfinite(value)):
        problems.append(f"{where}: {name} must be a finite number, got {value!r}")
        return value
    value = float(value)
    if name in INPUTS:
        unit, kind, _ = INPUTS[name]
        if kind == "positive" and value <= 0:
            problems.append(f"{where}: {name} must be > 0 [{unit}], got {value:g}")
        elif kind == "nonzero" and value == 0:
            problems.append(f"{where}: {name} must be non-zero [{unit}], got 0")
        elif name in LIMITS:  # the plausibility limits of the small-angle linear model (bogie.analysis.limits)
            p = LIMITS[name].problem(value)
            if p:
                problems.append(f"{where}: {p}")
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
    if name in DERIVED_PARAMETERS:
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
            problems.append(f"options: unknown option {k!r} for analysis {analysis.name}{did_you_mean(k, analysis.options)};"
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
            elif k in LIMITS and LIMITS[k].problem(v):
                problems.append(f"options: {LIMITS[k].problem(v)}")
        elif kind == "route":
            if not isinstance(v, str) or (v not in ROUTES and not v.lstrip().startswith("{")):
                problems.append(f"{where}: unknown route {v!r}{did_you_mean(v, ROUTES)}; use one of {', '.join(ROUTES)} "
                                "or a route as JSON")
        elif kind == "positive-or-none" and v is None:
            pass
        else:
            if not (is_number(v) and math.isfinite(v)):
                problems.append(f"{where} must be a finite number, got {v!r}")
            elif kind.startswith("positive") and v <= 0:
                problems.append(f"{where} must be > 0, got {v!r}")
            elif kind == "nonnegative" and v < 0:
                problems.append(f"{where} must be >= 0, got {v!r}")
            elif k in LIMITS and LIMITS[k].problem(v):
                problems.append(f"options: {LIMITS[k].problem(v)}")
            else:
                v = float(v)
        out[k] = v
    if analysis.name == "ride" and is_number(out.get("f_min")) and is_number(out.get("f_max")) \
            and out["f_min"] >= out["f_max"]:
        problems.append(f"options: f_min ({out['f_min']:g}) must be below f_max ({out['f_max']:g}) [Hz]")
    return out


def _validate(data, base_dir=None):
    """Every problem of a study dict, and the normalised pieces (None where invalid)."""
    problems = []
    ctx = {"controller_paths": {}}
    if not isinstance(data, dict):
        return [f"a study must be a table (TOML) / object (JSON), got {type(data).__name__}"], None
    for k in data:
        if k not in _TOP_KEYS:
            problems.append(f"unknown key {k!r}{did_you_mean(k, _TOP_KEYS)}; a study has {', '.join(_TOP_KEYS)}")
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
        problems.append(f"unknown analysis {aname!r}{did_you_mean(aname, ANALYSES)}; choose one of {', '.join(ANALYSES)}")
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
    vehicle = set(vehicle_names())
    known = list(vehicle) + list(inputs) + list(CHOICES)

    def check_name(nm, where):
        if not isinstance(nm, str):
            problems.append(f"{where}: names must be strings, got {nm!r}")
            return False
        if nm in vehicle or nm in inputs:
            return True
        if nm == "contact" and analysis is not None and aname not in CONTACT_ANALYSES:
            why = " (a frequency-domain analysis of the linear model)"
            problems.append(f"{where}: the contact model is a choice of the {', '.join(CONTACT_ANALYSES[:-1])} and "
                            f"{CONTACT_ANALYSES[-1]} analyses, not of {aname}{why}")
            return False
        if nm in CHOICES:
            if nm in ("joint_b", "locked_form") and analysis is not None and not analysis.joint_b:
                problems.append(f"{where}: {nm} does not apply to analysis {aname}")
                return False
            return True
        if nm in INPUTS or nm in ("speed", "speed_ms"):
            alt = " (it is what critical-speed computes)" if aname == "critical-speed" and "speed" in nm else ""
            problems.append(f"{where}: {nm!r} is not an input of analysis {aname}{alt}; its inputs are "
                            f"{', '.join(inputs)} and the vehicle parameters")
            return False
        problems.append(f"{where}: {unknown_parameter_message(nm, known)}")
        return False

    fixed = {}
    set_table = data.get("set", {})
    if not isinstance(set_table, dict):
        problems.append(f"set must be a table of NAME = VALUE, got {set_table!r}")
        set_table = {}
    for nm, v in set_table.items():
        if nm == "locked_form":
            problems.append("set: locked_form is an axis only: give it in [axes], e.g. locked_form = [\"thesis\"]")
            continue
        if nm in CHOICES and nm != "contact":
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
        values, spacing = parse_axis(nm, spec, problems)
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
    problems += derived_parameter_conflicts(names)
    presets = next((list(a.values) for a in axes if a.name == "preset"), [preset])
    types = {PRESETS[p].vehicle_type for p in presets if isinstance(p, str) and p in PRESETS}
    lever = set(DERIVED_PARAMETERS) & names
    for t in sorted(types):
        if lever and not t.startswith("model"):
            problems.append(f"{', '.join(sorted(lever))} apply to Model I/II presets (they have levers), "
                            f"not to vehicle type {t!r}")
        if "ke3" in names and t == "model-1":
            problems.append("ke3 exists only in Model II, not in a model-1 preset")
    joint_vals = next((list(a.values) for a in axes if a.name == "joint_b"), [joint_b])
    if "locked" in joint_vals and any(not t.startswith("model") for t in types):
        problems.append("joint_b = locked applies to Model I/II presets (they have levers)")
    if any(a.name == "locked_form" for a in axes) and "locked" not in joint_vals:
        problems.append("axis locked_form needs joint_b = locked (or a joint_b axis with locked)")
    options = _options(analysis, data.get("options", {}) if isinstance(data.get("options", {}), dict) else None,
                       problems)
    if not isinstance(data.get("options", {}), dict):
        problems.append(f"options must be a table, got {data.get('options')!r}")
    if analysis is not None:
        figs = [f.name for f in analysis.figures(options, "contact" in fixed or "contact" in axes_table)]
        plots = data.get("plots", list(analysis.plots))
        if not (isinstance(plots, list) and all(isinstance(p, str) for p in plots)):
            problems.append(f"plots must be a list of figure names, got {plots!r}")
            plots = []
        for p in plots:
            if p not in figs:
                problems.append(f"plots: unknown figure {p!r}{did_you_mean(p, figs)}; {aname} gives {', '.join(figs)}")
    else:
        plots = []
    if axes and len(axes) == len(axes_table):
        n = math.prod(len(a.values) for a in axes)
        if n > MAX_CASES:
            problems.append(f"{n} cases is more than the limit of {MAX_CASES}")
    timeout = data.get("case_timeout_s")
    if timeout is None:
        timeout = DEFAULT_CASE_TIMEOUT_S[analysis.per_case_cost] if analysis else DEFAULT_CASE_TIMEOUT_S["small"]
    elif not (is_number(timeout) and math.isfinite(timeout) and timeout > 0):
        problems.append(f"case_timeout_s must be a number of seconds > 0, got {timeout!r}")
    if problems:
        return problems, None
    study = Study(name=name, analysis=aname, preset=preset, joint_b=joint_b if analysis.joint_b else None,
                  axes=tuple(axes), fixed=tuple(fixed.items()), options=tuple(options.items()),
                  plots=tuple(plots), description=description,
                  controller_paths=tuple(sorted(ctx["controller_paths"].items())), case_timeout_s=float(timeout))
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
        study = dataclasses.replace(study, name=Path(source).stem)
    return dataclasses.replace(study, source=source)


def _parse_file(path: Path):
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise StudyError([f"not UTF-8 text (byte {exc.start}): a study file is UTF-8 TOML or JSON"], str(path)) from None
    except OSError as exc:
        raise StudyError([f"cannot read the file: {exc.strerror or exc}"], str(path)) from None
    if path.suffix.lower() == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise StudyError([f"not valid JSON: {exc}"], str(path)) from None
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
    """The built-in studies (``*.toml`` of this folder): {name: path}, sorted by name (fig4-8 < fig4-10)."""
    return {p.stem: p for p in sorted(STUDY_DIR.glob("*.toml"), key=lambda p: _natural_order(p.stem))}


def _natural_order(stem):
    # fig4-8 < fig4-10 < fig7-9 < cosim-...: numeric parts compared as numbers
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", stem)]


def resolve_study(name_or_path) -> Study:
    """A study file path, or the name of a built-in study (``bogie sweep --list``)."""
    p = Path(name_or_path)
    if p.suffix.lower() in (".toml", ".json") or p.exists():
        return load_study(p)
    files = builtin_studies()
    if str(name_or_path) in files:
        return load_study(files[str(name_or_path)])
    raise StudyError([f"no study file {str(name_or_path)!r} and no built-in study of that name"
                      f"{did_you_mean(name_or_path, files)}; built-in: {', '.join(files)}"], str(name_or_path))

