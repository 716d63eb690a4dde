"""The co-simulation system model and its one check, used by the master, the SSP reader and the SSP writer.

:class:`SystemDescription` is the tool-independent description of a system of FMUs: components (an FMU, its
parameter values and, optionally, the interface it implements), connections (output -> input), the step
size, start/stop time and the master algorithm. Constructing one checks its structure (no file access);
:func:`check_system` adds everything that needs the FMUs' modelDescription.xml. Both return or raise every
problem at once, each naming its culprit.

Interfaces: a component implements the ``track``, ``vehicle`` or ``controller`` contract of
:mod:`bogie_core.contracts` when it says so (``Component.interface``) or, if it says nothing, when its FMU
matches that contract best (at least half of the contract's variables with the contract's type and
causality). Either way the FMU is checked against the whole contract, whatever the instance is called.
"""
from __future__ import annotations

import math
import os
import zipfile
from dataclasses import InitVar, dataclass, field
from pathlib import Path
from typing import Optional

from bogie_core.contracts import FMI_INTEGER_MAX, INTERFACES
from bogie_core.errors import SystemDescriptionError

__all__ = ["Component", "Connection", "SystemDescription", "structure_problems", "check_system",
           "component_interfaces", "model_description", "fmu_variables", "value_problem", "ALGORITHMS",
           "SETTABLE_CAUSALITIES", "MATCH_FRACTION"]

ALGORITHMS = ("jacobi", "gauss-seidel")
#: causalities that may be given a start value (setting an output of a pythonfmu FMU is refused inside it)
SETTABLE_CAUSALITIES = ("parameter", "input")
#: share of a contract's variables an undeclared component's FMU must have to be matched to that interface
MATCH_FRACTION = 0.5
_TYPES = ("Real", "Integer", "Boolean", "String")


@dataclass(frozen=True)
class Component:
    """One FMU instance.

    Parameters
    ----------
    name : str
        Instance name (unique in the system; no ``::`` and no ``.``).
    fmu_path : str or path-like
        The FMU file (stored as ``str``).
    parameters : dict
        Start values by FMU variable name (float, int, bool or str).
    interface : {"track", "vehicle", "controller"} or None
        The contract the FMU implements; None: matched from its variables by :func:`component_interfaces`.
    """

    name: str
    fmu_path: str
    parameters: dict = field(default_factory=dict)
    interface: Optional[str] = None

    def __post_init__(self):
        object.__setattr__(self, "fmu_path", os.fspath(self.fmu_path))
        object.__setattr__(self, "parameters", dict(self.parameters))


@dataclass(frozen=True)
class Connection:
    """A connection ``start_component.start_variable -> end_component.end_variable`` (output to input)."""

    start_component: str
    start_variable: str
    end_component: str
    end_variable: str

    def __str__(self):
        return f"{self.start_component}.{self.start_variable} -> {self.end_component}.{self.end_variable}"


@dataclass(frozen=True)
class SystemDescription:
    """A co-simulation system.

    Parameters
    ----------
    name : str
    components : sequence of Component
    connections : sequence of Connection or of 4-tuples
        (e.g. :func:`bogie_core.contracts.default_connections`)
    step_size : float
        Communication step [s], > 0.
    stop_time : float
        [s], > start_time.
    start_time : float
        [s].
    algorithm : {"jacobi", "gauss-seidel"}
    order : sequence of str or None
        Gauss-Seidel evaluation order (every component once); None = the order of ``components``.
    check : bool
        Check the structure now (default). The SSP reader builds its candidate with ``check=False`` and
        reports the structure's problems with everything else it found (:func:`check_system`).

    Raises
    ------
    SystemDescriptionError
        Listing every structural problem (see :func:`structure_problems`).
    """

    name: str
    components: tuple
    connections: tuple
    step_size: float
    stop_time: float
    start_time: float = 0.0
    algorithm: str = "jacobi"
    order: Optional[tuple] = None
    check: InitVar[bool] = True

    def __post_init__(self, check):
        object.__setattr__(self, "components", tuple(self.components))
        object.__setattr__(self, "connections", tuple(
            c if isinstance(c, Connection) else Connection(*c) for c in self.connections))
        if self.order is not None:
            object.__setattr__(self, "order", tuple(self.order))
        if check:
            problems = structure_problems(self)
            if problems:
                raise SystemDescriptionError(problems, f"system {self.name!r}")

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)

    @property
    def evaluation_order(self) -> tuple:
        """Component names in Gauss-Seidel order (``order`` or declaration order)."""
        return self.order if self.order is not None else tuple(c.name for c in self.components)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


#: Relative tolerance of "on the step grid": (stop - start) / step within this of a whole number of steps.
GRID_TOLERANCE = 1e-9


def step_grid_problems(start_time, stop_time, step_size) -> list:
    """Problems of a fixed-step run from ``start_time`` to ``stop_time`` [s] with ``step_size`` [s].

    The master steps t_n = t0 + n*h; a stop time off that grid would be rounded without a word, and a step
    larger than the run would give zero steps and a "completed" run (issue 10, item 9). Both are refused,
    naming the nearest grid times. Non-numbers and non-positive steps are left to the caller's other checks.
    """
    if not all(_is_number(x) and math.isfinite(x) for x in (start_time, stop_time, step_size)) or step_size <= 0:
        return []
    span = stop_time - start_time
    if span <= 0:
        return []
    n = span / step_size
    if n < 1 - GRID_TOLERANCE:
        return [f"step_size: {step_size!r} s is larger than the run ({start_time!r} .. {stop_time!r} s): not one "
                "step would be taken; use a step size <= the run's length"]
    whole = round(n)
    if abs(n - whole) > GRID_TOLERANCE * max(1.0, n):
        below, above = math.floor(n), math.ceil(n)
        return [f"stop_time: {stop_time!r} s is not on the step grid t0 + n*h (h = {step_size!r} s, t0 = "
                f"{start_time!r} s): the nearest grid times are {start_time + below * step_size:.12g} s and "
                f"{start_time + above * step_size:.12g} s"]
    return []


def structure_problems(system) -> list:
    """Every structural problem of a system description (no file access).

    Checks: a non-empty name; at least one component; components are :class:`Component` with unique,
    non-empty names free of ``::`` and ``.`` (Ecos identifiers are ``instance::variable``) and a known or no
    interface; parameter names are strings and values float/int/bool/str; step size finite > 0; start time
    finite; stop time finite > start time and on the step grid (:func:`step_grid_problems`); the algorithm;
    the order (each component once); connections reference known components, and no input is driven twice.
    """
    problems = []
    if not isinstance(system.name, str) or not system.name.strip():
        problems.append(f"system name: must be a non-empty string, got {system.name!r}")
    names = []
    if not system.components:
        problems.append("components: the system needs at least one component")
    for i, c in enumerate(system.components):
        if not isinstance(c, Component):
            problems.append(f"component {i}: must be a Component, got {c!r}")
            continue
        if not isinstance(c.name, str) or not c.name or "::" in c.name or "." in c.name:
            problems.append(f"component {i}: name must be a non-empty string without '::' or '.', got {c.name!r}")
        elif c.name in names:
            problems.append(f"component {c.name!r}: duplicate name")
        names.append(c.name)
        if c.interface is not None and c.interface not in INTERFACES:
            problems.append(f"component {c.name!r}: interface {c.interface!r} is not one of {', '.join(INTERFACES)}")
        for k, v in c.parameters.items():
            if not isinstance(k, str) or not k:
                problems.append(f"component {c.name!r}: parameter name must be a non-empty string, got {k!r}")
            elif not isinstance(v, (bool, int, float, str)):
                problems.append(f"component {c.name!r}: parameter {k!r} must be float, int, bool or str, "
                                f"got {type(v).__name__} {v!r}")
            elif isinstance(v, float) and not math.isfinite(v):
                problems.append(f"component {c.name!r}: parameter {k!r} must be finite, got {v!r}")
    known = set(names)
    if not (_is_number(system.step_size) and math.isfinite(system.step_size) and system.step_size > 0):
        problems.append(f"step_size: must be a finite number > 0, got {system.step_size!r}")
    start_ok = _is_number(system.start_time) and math.isfinite(system.start_time)
    if not start_ok:
        problems.append(f"start_time: must be a finite number, got {system.start_time!r}")
    if not (_is_number(system.stop_time) and math.isfinite(system.stop_time)):
        problems.append(f"stop_time: must be a finite number, got {system.stop_time!r}")
    elif start_ok and system.stop_time <= system.start_time:
        problems.append(f"stop_time: must be > start_time = {system.start_time!r}, got {system.stop_time!r}")
    elif start_ok:
        problems.extend(step_grid_problems(system.start_time, system.stop_time, system.step_size))
    if system.algorithm not in ALGORITHMS:
        problems.append(f"algorithm: must be one of {', '.join(ALGORITHMS)}, got {system.algorithm!r}")
    if system.order is not None:
        order = list(system.order)
        unknown = [n for n in order if n not in known]
        missing = [n for n in names if n not in order]
        twice = sorted({n for n in order if order.count(n) > 1})
        if unknown:
            problems.append(f"order: unknown component(s) {unknown}")
        if missing:
            problems.append(f"order: component(s) {missing} missing")
        if twice:
            problems.append(f"order: component(s) {twice} listed more than once")
    driven = {}
    for c in system.connections:
        fields = (c.start_component, c.start_variable, c.end_component, c.end_variable)
        if not all(isinstance(f, str) and f for f in fields):
            problems.append(f"connection {c}: every field must be a non-empty string")
            continue
        for comp in (c.start_component, c.end_component):
            if comp not in known:
                problems.append(f"connection {c}: unknown component {comp!r}")
        key = (c.end_component, c.end_variable)
        if key in driven:
            problems.append(f"connection {c}: input {c.end_component}.{c.end_variable} is already driven "
                            f"by {driven[key]}")
        else:
            driven[key] = c
    return problems


# ============================================================================ the FMUs
_MODEL_DESCRIPTIONS = {}  # (resolved path, size, mtime) -> fmpy ModelDescription


def model_description(fmu_path):
    """The FMU's modelDescription as fmpy reads it, cached per file version (fmpy raises on a bad file)."""
    from fmpy import read_model_description

    p = Path(fmu_path).resolve()
    st = p.stat()
    key = (str(p), st.st_size, st.st_mtime_ns)
    md = _MODEL_DESCRIPTIONS.get(key)
    if md is None:
        md = _MODEL_DESCRIPTIONS[key] = read_model_description(str(p), validate=False)
    return md


def fmu_variables(fmu_path) -> dict:
    """name -> (type, causality) of the FMU's variables (Enumeration read as Integer)."""
    return {v.name: ("Integer" if v.type == "Enumeration" else v.type, v.causality)
            for v in model_description(fmu_path).modelVariables}


def _model_description_xml_problems(fmu_path) -> list:
    """What fmpy's reader would stumble on with an unhelpful message (issue 10, item 14): a missing
    modelDescription.xml, an FMI version other than 2.0 ("int() argument must be..."), a ModelStructure index
    beyond the ScalarVariables (a deleted variable: "list index out of range")."""
    import xml.etree.ElementTree as ET

    name = Path(fmu_path).name
    with zipfile.ZipFile(fmu_path) as z:
        if "modelDescription.xml" not in z.namelist():
            return [f"{name} has no modelDescription.xml: not an FMU"]
        info = z.getinfo("modelDescription.xml")
        if info.file_size > 64 * 2 ** 20:
            return [f"{name}: modelDescription.xml is {info.file_size} bytes, more than the limit of 64 MB"]
        data = z.read(info)
    if b"<!DOCTYPE" in data or b"<!ENTITY" in data:
        return [f"{name}: modelDescription.xml has a DOCTYPE/ENTITY declaration (refused: entity expansion)"]
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        return [f"{name}: modelDescription.xml is not well-formed XML: {exc}"]
    version = root.get("fmiVersion")
    if version != "2.0":
        return [f"{name} is an FMI {version} FMU; only FMI 2.0 co-simulation FMUs are supported"]
    n = len(root.findall("./ModelVariables/ScalarVariable"))
    problems = []
    for unknown in root.iterfind("./ModelStructure//Unknown"):
        refs = [unknown.get("index", "")] + (unknown.get("dependencies") or "").split()
        bad = [r for r in refs if not (r.isdigit() and 1 <= int(r) <= n)]
        if bad:
            problems.append(f"{name}: modelDescription.xml's ModelStructure refers to variable index {bad[0]}, but "
                            f"there are {n} ScalarVariables (a variable deleted or the indices not updated)")
            break
    return problems


def fmu_archive_problems(fmu_path, md) -> list:
    """Why the FMU at ``fmu_path`` (modelDescription ``md``) cannot be instantiated here (empty when it can).

    Checked before anything is loaded, since each of these crashed or confused the host at fmi2Instantiate
    (issue 10, items 5, 7 and 14): FMI version 2.0; a co-simulation FMU; a binary for this platform named
    after its ``modelIdentifier``; for a pythonfmu FMU (``resources/slavemodule.txt``) the slave script it
    names in ``resources/``.
    """
    from fmpy import platform, sharedLibraryExtension

    name = Path(fmu_path).name
    if md.fmiVersion != "2.0":
        return [f"{name} is an FMI {md.fmiVersion} FMU; only FMI 2.0 co-simulation FMUs are supported"]
    if md.coSimulation is None:
        return [f"{name} is not a co-simulation FMU"]
    identifier = md.coSimulation.modelIdentifier
    problems = []
    with zipfile.ZipFile(fmu_path) as z:
        names = set(z.namelist())
        binary = f"binaries/{platform}/{identifier}{sharedLibraryExtension}"
        if binary not in names:
            present = sorted(n for n in names if n.startswith("binaries/") and not n.endswith("/"))
            problems.append(f"{name} has no {binary} (modelIdentifier {identifier!r} on {platform}); its binaries: "
                            f"{', '.join(present) or 'none'}")
        if "resources/slavemodule.txt" in names:  # a pythonfmu FMU: its binary imports this script
            module = z.read("resources/slavemodule.txt").decode("utf-8", "replace").strip()
            problems.extend(f"{name}: {p}" for p in _slave_script_problems(z, names, module))
    return problems


def _slave_script_problems(z, names, module, depth=3) -> list:
    """The Python modules a pythonfmu FMU's slave script needs at import (its top-level imports, followed
    into ``resources/`` ``depth`` levels) that are neither in ``resources/`` nor importable here."""
    import ast
    import importlib.util

    def in_resources(mod):
        base = "resources/" + mod.replace(".", "/")
        return f"{base}.py" in names or f"{base}/__init__.py" in names

    problems, seen, todo = [], set(), [(module, 0, "resources/slavemodule.txt")]
    while todo:
        mod, level, needed_by = todo.pop(0)
        if mod in seen:
            continue
        seen.add(mod)
        if not in_resources(mod):
            try:
                found = importlib.util.find_spec(mod.split(".")[0]) is not None
            except (ImportError, ValueError):
                found = False
            if not found:
                problems.append(f"its slave script needs module {mod!r} (imported by {needed_by}), which is "
                                "neither in its resources/ nor installed here")
            continue
        if level >= depth:
            continue
        base = "resources/" + mod.replace(".", "/")
        path = f"{base}.py" if f"{base}.py" in names else f"{base}/__init__.py"
        try:
            tree = ast.parse(z.read(path))
        except SyntaxError as exc:
            problems.append(f"{path} is not valid Python: {exc}")
            continue
        for node in tree.body:  # what runs at import
            if isinstance(node, ast.Import):
                todo.extend((a.name, level + 1, path) for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                todo.append((node.module, level + 1, path))
    return problems


_FMU_FILES = {}  # (path as given, resolved path, size, mtime) -> (problems, variables or None) of the file


def _fmu_file(fmu_path) -> tuple:
    """(problems without the component's name, {name: (type, causality)} or None) of one FMU file; cached per
    file version, so the run's check and the interface matching before it read an archive once."""
    path = Path(fmu_path)
    if not path.exists():
        return (f"FMU file {fmu_path!r} not found",), None
    if not path.is_file() or not zipfile.is_zipfile(path):
        return (f"{fmu_path!r} is not an FMU (an FMU is a zip archive with a modelDescription.xml)",), None
    st = path.stat()
    key = (str(fmu_path), str(path.resolve()), st.st_size, st.st_mtime_ns)
    found = _FMU_FILES.get(key)
    if found is None:
        found = _FMU_FILES[key] = _read_fmu_file(path, fmu_path)
    return found


def _read_fmu_file(path, fmu_path) -> tuple:
    xml_problems = _model_description_xml_problems(path)
    if xml_problems:
        return tuple(xml_problems), None
    try:
        md = model_description(path)
    except Exception as exc:  # a malformed FMU: fmpy's message
        return (f"cannot read the modelDescription of {fmu_path!r}: {exc}",), None
    archive = fmu_archive_problems(path, md)
    return tuple(archive), (None if archive else fmu_variables(path))


def _read_fmus(system, skip=()):
    """{component name: variables or None} and the problems of the FMU files."""
    problems, variables, by_path = [], {}, {}
    for c in system.components:
        if not isinstance(c, Component) or c.name in skip:
            continue
        if c.fmu_path not in by_path:
            file_problems, by_path[c.fmu_path] = _fmu_file(c.fmu_path)
            problems.extend(f"component {c.name!r}: {p}" for p in file_problems)
        variables[c.name] = by_path[c.fmu_path]
    return variables, problems


def _match_interface(variables) -> Optional[str]:
    best, best_share = None, MATCH_FRACTION
    for name, contract in INTERFACES.items():
        share = sum(variables.get(v.name) == (v.type, v.causality) for v in contract) / len(contract)
        if share >= best_share and (best is None or share > best_share):
            best, best_share = name, share
    return best


def component_interfaces(system, variables=None) -> dict:
    """{component name: "track" | "vehicle" | "controller" | None}: declared, else matched from the FMU."""
    if variables is None:
        variables, _ = _read_fmus(system)
    return {c.name: c.interface if c.interface is not None else
            (_match_interface(variables[c.name]) if variables.get(c.name) else None)
            for c in system.components if isinstance(c, Component)}


def value_problem(vtype, value):
    """None if ``value`` can be the start value of a variable of type ``vtype``, else the reason."""
    if vtype == "Real":
        if not _is_number(value):
            return f"a Real needs a float, got {type(value).__name__} {value!r}"
        if not math.isfinite(value):
            return f"a Real must be finite, got {value!r}"
    elif vtype == "Integer":
        if not isinstance(value, int) or isinstance(value, bool):
            return f"an Integer needs an int, got {type(value).__name__} {value!r}"
        if not -FMI_INTEGER_MAX - 1 <= value <= FMI_INTEGER_MAX:
            return f"an Integer must fit in 32 bits, got {value!r}"
    elif vtype == "Boolean":
        if not isinstance(value, bool):
            return f"a Boolean needs a bool, got {type(value).__name__} {value!r}"
    elif vtype == "String":
        if not isinstance(value, str):
            return f"a String needs a str, got {type(value).__name__} {value!r}"
    else:
        return f"variables of type {vtype} are not supported"
    return None


def check_system(system, *, unreadable=()) -> list:
    """Every problem of a system description, before anything runs: the one check.

    The structure (:func:`structure_problems`), then with each FMU's modelDescription: the file exists and
    is a co-simulation FMU; a component implementing an interface (declared or matched, see
    :func:`component_interfaces`) has every contract variable with the contract's type and causality; every
    parameter is a parameter or input of the FMU and its value fits the variable's type; every connection
    joins an output to an input of the same type; a system of several components without any connection is
    refused when one of them has inputs (they would never receive a value).

    Parameters
    ----------
    system : SystemDescription
        (built with ``check=False`` if its structure may be bad).
    unreadable : collection of str
        Components whose FMU is already known to be missing (their problem reported elsewhere): not read.

    Returns
    -------
    list of str
        Empty when the system can run.
    """
    problems = structure_problems(system)
    variables, file_problems = _read_fmus(system, skip=unreadable)
    problems += file_problems
    interfaces = component_interfaces(system, variables)
    for c in system.components:
        vs = variables.get(c.name) if isinstance(c, Component) else None
        if vs is None:
            continue
        fmu = Path(c.fmu_path).name
        iface = interfaces.get(c.name)
        for cv in INTERFACES.get(iface, ()):
            got = vs.get(cv.name)
            if got is None:
                problems.append(f"component {c.name!r} ({fmu}): missing {cv.causality} {cv.name} ({cv.type}) of "
                                f"the {iface} interface")
            elif got != (cv.type, cv.causality):
                problems.append(f"component {c.name!r} ({fmu}): {cv.name} is {got[1]} {got[0]}, the {iface} "
                                f"interface needs {cv.causality} {cv.type}")
        for k, v in c.parameters.items():
            if k not in vs:
                problems.append(f"component {c.name!r}: parameter {k!r} is not a variable of {fmu}")
            elif vs[k][1] not in SETTABLE_CAUSALITIES:
                problems.append(f"component {c.name!r}: parameter {k!r} has causality {vs[k][1]!r}; only "
                                f"{' and '.join(SETTABLE_CAUSALITIES)} variables take start values")
            else:
                why = value_problem(vs[k][0], v)
                if why:
                    problems.append(f"component {c.name!r}: parameter {k!r}: {why}")
    if len(system.components) > 1 and not system.connections:  # (issue 10, item 11)
        for c in system.components:
            inputs = sorted(k for k, (_, causality) in (variables.get(getattr(c, "name", None)) or {}).items()
                            if causality == "input")
            if inputs:
                problems.append(f"connections: the system has {len(system.components)} components and no "
                                f"connections, so every input of component {c.name!r} ({len(inputs)}: "
                                f"{', '.join(inputs[:3])}{', ...' if len(inputs) > 3 else ''}) would stay at its "
                                "start value and the run would report meaningless results")
    comps = {c.name: c for c in system.components if isinstance(c, Component)}
    for conn in system.connections:
        types = []
        for cname, var, want in ((conn.start_component, conn.start_variable, "output"),
                                 (conn.end_component, conn.end_variable, "input")):
            vs = variables.get(cname)
            if vs is None:  # unknown component or unreadable FMU: reported above
                types.append(None)
                continue
            if var not in vs:
                problems.append(f"connection {conn}: {Path(comps[cname].fmu_path).name} (component {cname!r}) "
                                f"has no variable {var!r}")
                types.append(None)
                continue
            vtype, causality = vs[var]
            if causality != want:
                problems.append(f"connection {conn}: {cname}.{var} has causality {causality!r}, expected {want!r}")
            if vtype not in _TYPES:
                problems.append(f"connection {conn}: {cname}.{var} has unsupported type {vtype}")
            types.append(vtype)
        if None not in types and types[0] != types[1]:
            problems.append(f"connection {conn}: type {types[0]} of {conn.start_component}.{conn.start_variable} "
                            f"differs from type {types[1]} of {conn.end_component}.{conn.end_variable}")
    return list(dict.fromkeys(problems))
