"""A co-simulation system description and its SSP 1.0 (System Structure and Parameterization) form.

:class:`SystemDescription` is the tool-independent description of a system of
FMUs: components (an FMU and its parameter values), connections (output ->
input), the step size, start/stop time and the master algorithm.
:func:`write_ssp` packs it as an ``.ssp`` archive::

    SystemStructure.ssd
    resources/<fmu files>            (one file per distinct FMU, shared by its instances)

and :func:`read_ssp` reads such an archive back, validating it and reporting
*every* problem at once in one :class:`SystemDescriptionError`.

What is written (each choice checked by running the files in Ecos 0.7.2 and libcosim):

- the prefixes are exactly ``ssd:``, ``ssc:``, ``ssv:`` and ``version="1.0"``
  (Ecos matches element names literally, ignoring the namespace URIs, G-E1);
- parameters are inline ``ssd:ParameterValues`` in an ``ssv:ParameterSet``
  named :data:`PARAMETER_SET` (``"initialValues"``; Ecos applies a set only when
  ``init(parameter_set=...)`` names it, G-E2), each typed ``ssv:Real`` /
  ``ssv:Integer`` / ``ssv:Boolean`` / ``ssv:String`` from the FMU's
  modelDescription (Enumeration variables are written as Integer);
- a connector is declared for every connected variable and for every key
  result (:func:`exposed_outputs`), with the FMU variable's causality as its
  kind, its type as ``ssc:<Type>`` and the FMU variable's unit
  (:func:`connector_unit`); the units used are defined in ``ssd:Units`` with
  the base-unit exponents of the FMUs' UnitDefinitions;
- ``ssd:DefaultExperiment startTime/stopTime`` (ignored by Ecos, G-E3) with two
  annotations: ours (:data:`PSB_ANNOTATION_TYPE`: step size, algorithm,
  Gauss-Seidel order) and OSP's ``osp:FixedStepAlgorithm baseStepSize`` (read by libcosim).

Reals are written with ``repr`` (17 significant digits, exact round trip).
"""
from __future__ import annotations

import math
import os
import re
import shutil
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Optional
from xml.etree import ElementTree as ET
from xml.sax.saxutils import quoteattr

from bogie_core.errors import SystemDescriptionError

__all__ = [
    "SystemDescriptionError", "Component", "Connection", "SystemDescription", "write_ssp", "read_ssp",
    "system_problems", "SSD_FILE", "PARAMETER_SET", "ALGORITHMS",
    "SSD_NS", "SSC_NS", "SSV_NS", "OSP_NS", "PSB_NS", "OSP_ANNOTATION_TYPE", "PSB_ANNOTATION_TYPE",
    "KEY_RESULT_PREFIXES", "exposed_outputs", "fmu_units", "connector_unit", "units_lines",
]

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
#: our own annotation namespace (master settings that SSP 1.0 has no element for)
PSB_NS = "https://github.com/perfect-steering-bogie/SSP/CoSimulation"
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
PSB_ANNOTATION_TYPE = "org.perfect-steering-bogie.cosimulation"
#: the prefixes Ecos requires (it ignores namespace URIs)
REQUIRED_PREFIXES = {SSD_NS: "ssd", SSC_NS: "ssc", SSV_NS: "ssv"}

SSD_FILE = "SystemStructure.ssd"
PARAMETER_SET = "initialValues"
ALGORITHMS = ("jacobi", "gauss-seidel")
_TYPES = ("Real", "Integer", "Boolean", "String")
#: causalities that may be given a value in the parameter set (setting an output of a pythonfmu FMU
#: raises inside the FMU: fmi2Fatal)
_SETTABLE = ("parameter", "input")
_KINDS = {"input": "input", "output": "output", "parameter": "parameter",
          "calculatedParameter": "calculatedParameter"}


# ============================================================================ data model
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
    """

    name: str
    fmu_path: str
    parameters: dict = field(default_factory=dict)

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
    algorithm : {"jacobi", "gauss-seidel"}
    order : sequence of str or None
        Gauss-Seidel evaluation order (every component once); None = the
        order of ``components``.

    Raises
    ------
    SystemDescriptionError
        Listing every problem (see :func:`system_problems`).
    """

    name: str
    components: tuple
    connections: tuple
    step_size: float
    stop_time: float
    start_time: float = 0.0
    algorithm: str = "jacobi"
    order: Optional[tuple] = None

    def __post_init__(self):
        object.__setattr__(self, "components", tuple(self.components))
        object.__setattr__(self, "connections", tuple(
            c if isinstance(c, Connection) else Connection(*c) for c in self.connections))
        if self.order is not None:
            object.__setattr__(self, "order", tuple(self.order))
        problems = system_problems(self)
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


def system_problems(system) -> list:
    """Every structural problem of a system description (no file access).

    Checks: a non-empty name; at least one component; components are
    :class:`Component` with unique, non-empty names free of ``::`` and ``.``
    (Ecos identifiers are ``instance::variable``); parameter names are strings
    and values float/int/bool/str; step size finite > 0; start time finite; stop
    time finite > start time; the algorithm; the order (each component once);
    connections reference known components, and no input is driven twice.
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


# ============================================================================ FMU helpers
def _fmu_variables(fmu_path) -> dict:
    """name -> (type, causality) from the FMU's modelDescription.xml."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu_path), validate=False)
    out = {}
    for v in md.modelVariables:
        vtype = "Integer" if v.type == "Enumeration" else v.type
        out[v.name] = (vtype, v.causality)
    return out


# ------------------------------------------------------------------ units and key results (issue 8)
#: outputs every SSD declares as connectors, connected or not: the results people look at in an importer
KEY_RESULT_PREFIXES = ("lateral_displacement_", "attack_angle_", "flange_margin_", "lever_angle_")
_BASE_UNIT_EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def exposed_outputs(variables) -> list:
    """The key-result outputs among ``variables`` ({name: (type, causality)}), in the FMU's order."""
    return [n for n, (_, causality) in variables.items() if causality == "output" and n.startswith(KEY_RESULT_PREFIXES)]


def fmu_units(fmu_path) -> tuple:
    """({variable: unit}, {unit: {base unit: exponent, "factor":, "offset":}}) of an FMU's Real variables."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu_path), validate=False)
    definitions = {}
    for u in md.unitDefinitions:
        b = u.baseUnit
        definitions[u.name] = ({k: getattr(b, k) for k in _BASE_UNIT_EXPONENTS if getattr(b, k)}
                               | {"factor": b.factor, "offset": b.offset}) if b is not None else {}
    return {v.name: v.unit for v in md.modelVariables if v.type == "Real" and v.unit}, definitions


def connector_unit(units, variable) -> str:
    """`` unit="..."`` for a connector's ``ssc:Real`` of ``variable``, or "" (``units``: :func:`fmu_units`)."""
    unit = units[0].get(variable) if units else None
    return f" unit={quoteattr(unit)}" if unit else ""


def units_lines(used, units_by_fmu, indent="  ") -> list:
    """The ``ssd:Units`` element (lines) defining the units in ``used`` from the FMUs' UnitDefinitions."""
    definitions = {}
    for _, defs in units_by_fmu:
        for name, d in defs.items():
            definitions.setdefault(name, d)
    names = sorted(u for u in used if u in definitions)
    if not names:
        return []
    lines = [f"{indent}<ssd:Units>"]
    for name in names:
        d = definitions[name]
        attrs = "".join(f' {k}="{d[k]}"' for k in _BASE_UNIT_EXPONENTS if d.get(k))
        if d.get("factor", 1.0) != 1.0:
            attrs += f' factor="{float(d["factor"])!r}"'
        if d.get("offset", 0.0):
            attrs += f' offset="{float(d["offset"])!r}"'
        lines.append(f"{indent}  <ssc:Unit name={quoteattr(name)}><ssc:BaseUnit{attrs}/></ssc:Unit>")
    lines.append(f"{indent}</ssd:Units>")
    return lines


def _value_problem(vtype, value):
    """None if ``value`` can be written as an ssv value of ``vtype``, else the reason."""
    if vtype == "Real":
        if not _is_number(value):
            return f"a Real needs a float, got {type(value).__name__} {value!r}"
        if not math.isfinite(value):
            return f"a Real must be finite, got {value!r}"
    elif vtype == "Integer":
        if not isinstance(value, int) or isinstance(value, bool):
            return f"an Integer needs an int, got {type(value).__name__} {value!r}"
        if not -2**31 <= value < 2**31:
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


def _format_value(vtype, value) -> str:
    if vtype == "Real":
        return repr(float(value))
    if vtype == "Integer":
        return str(int(value))
    if vtype == "Boolean":
        return "true" if value else "false"
    return str(value)


def _parse_value(vtype, text):
    """Typed value from an ssv value attribute; raises ValueError."""
    if text is None:
        raise ValueError("no value attribute")
    if vtype == "Real":
        v = float(text)
        if not math.isfinite(v):
            raise ValueError(f"not finite: {text!r}")
        return v
    if vtype == "Integer":
        return int(text.strip())
    if vtype == "Boolean":
        t = text.strip()
        if t in ("true", "1"):
            return True
        if t in ("false", "0"):
            return False
        raise ValueError(f"not a Boolean: {text!r}")
    return text


def _value_type(value) -> str:
    if isinstance(value, bool):
        return "Boolean"
    if isinstance(value, int):
        return "Integer"
    if isinstance(value, float):
        return "Real"
    return "String"


# ============================================================================ writing
def write_ssp(system: SystemDescription, path) -> Path:
    """Write ``system`` as an SSP 1.0 archive.

    Parameters
    ----------
    system : SystemDescription
    path : str or path-like
        The ``.ssp`` file to write (parent folders are created).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    SystemDescriptionError
        Listing every problem: an FMU file that is missing or unreadable, a
        parameter or connected variable the FMU does not have, a parameter
        value that does not fit the variable's type, a connection whose start
        is not an output, whose end is not an input, or whose types differ.
        Nothing is written then.
    """
    path = Path(path)
    problems = []
    variables = {}  # fmu_path -> {name: (type, causality)}
    for c in system.components:
        if c.fmu_path in variables:
            continue
        if not Path(c.fmu_path).is_file():
            problems.append(f"component {c.name!r}: FMU file {c.fmu_path!r} not found")
            variables[c.fmu_path] = None
            continue
        try:
            variables[c.fmu_path] = _fmu_variables(c.fmu_path)
        except Exception as exc:
            problems.append(f"component {c.name!r}: cannot read the modelDescription of {c.fmu_path!r}: {exc}")
            variables[c.fmu_path] = None
    comp = {c.name: c for c in system.components}
    param_types = {}
    for c in system.components:
        vs = variables[c.fmu_path]
        if vs is None:
            continue
        for k, v in c.parameters.items():
            if k not in vs:
                problems.append(f"component {c.name!r}: parameter {k!r} is not a variable of {Path(c.fmu_path).name}")
                continue
            if vs[k][1] not in _SETTABLE:
                problems.append(f"component {c.name!r}: parameter {k!r} has causality {vs[k][1]!r}; only "
                                f"{' and '.join(_SETTABLE)} variables take start values")
                continue
            why = _value_problem(vs[k][0], v)
            if why:
                problems.append(f"component {c.name!r}: parameter {k!r}: {why}")
            param_types[(c.name, k)] = vs[k][0]
    connectors = {c.name: {} for c in system.components}  # name -> {variable: (type, kind)}
    for conn in system.connections:
        types = []
        for cname, var, want in ((conn.start_component, conn.start_variable, "output"),
                                 (conn.end_component, conn.end_variable, "input")):
            vs = variables[comp[cname].fmu_path]
            if vs is None:
                types.append(None)
                continue
            if var not in vs:
                problems.append(f"connection {conn}: {Path(comp[cname].fmu_path).name} (component {cname!r}) "
                                f"has no variable {var!r}")
                types.append(None)
                continue
            vtype, causality = vs[var]
            if causality != want:
                problems.append(f"connection {conn}: {cname}.{var} has causality {causality!r}, expected {want!r}")
            if vtype not in _TYPES:
                problems.append(f"connection {conn}: {cname}.{var} has unsupported type {vtype}")
            connectors[cname].setdefault(var, (vtype, _KINDS.get(causality, "inout")))
            types.append(vtype)
        if None not in types and types[0] != types[1]:
            problems.append(f"connection {conn}: type {types[0]} of {conn.start_component}.{conn.start_variable} "
                            f"differs from type {types[1]} of {conn.end_component}.{conn.end_variable}")
    if problems:
        raise SystemDescriptionError(problems, f"system {system.name!r} (writing {path})")
    for c in system.components:  # the key results, connected or not
        for var in exposed_outputs(variables[c.fmu_path]):
            connectors[c.name].setdefault(var, (variables[c.fmu_path][var][0], "output"))
    units = {fmu: fmu_units(fmu) for fmu in variables}

    # one archive file per distinct FMU; disambiguate equal base names
    sources, used = {}, set()
    for c in system.components:
        if c.fmu_path in sources:
            continue
        p = Path(c.fmu_path)
        arc, k = f"resources/{p.name}", 1
        while arc in used:
            arc = f"resources/{p.stem}_{k}{p.suffix}"
            k += 1
        used.add(arc)
        sources[c.fmu_path] = arc

    ssd = _ssd_text(system, sources, connectors, param_types, units)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(SSD_FILE, ssd)
        for fmu, arc in sources.items():
            z.write(fmu, arc)
    os.replace(tmp, path)
    return path


def _ssd_text(system, sources, connectors, param_types, units) -> str:
    q = quoteattr
    L = ['<?xml version="1.0" encoding="UTF-8"?>',
         f'<ssd:SystemStructureDescription xmlns:ssd="{SSD_NS}" xmlns:ssc="{SSC_NS}" xmlns:ssv="{SSV_NS}"',
         f'    xmlns:osp="{OSP_NS}" xmlns:psb="{PSB_NS}" name={q(system.name)} version="1.0">',
         f'  <ssd:System name={q(system.name)}>',
         '    <ssd:Elements>']
    for c in system.components:
        L.append(f'      <ssd:Component name={q(c.name)} type="application/x-fmu-sharedlibrary" '
                 f'source={q(sources[c.fmu_path])}>')
        if connectors[c.name]:
            L.append('        <ssd:Connectors>')
            for var, (vtype, kind) in connectors[c.name].items():
                unit = connector_unit(units[c.fmu_path], var) if vtype == "Real" else ""
                L.append(f'          <ssd:Connector name={q(var)} kind="{kind}"><ssc:{vtype}{unit}/></ssd:Connector>')
            L.append('        </ssd:Connectors>')
        if c.parameters:
            L += ['        <ssd:ParameterBindings>',
                  '          <ssd:ParameterBinding>',
                  '            <ssd:ParameterValues>',
                  f'              <ssv:ParameterSet version="1.0" name="{PARAMETER_SET}">',
                  '                <ssv:Parameters>']
            for k, v in c.parameters.items():
                vtype = param_types[(c.name, k)]
                L.append(f'                  <ssv:Parameter name={q(k)}><ssv:{vtype} '
                         f'value={q(_format_value(vtype, v))}/></ssv:Parameter>')
            L += ['                </ssv:Parameters>',
                  '              </ssv:ParameterSet>',
                  '            </ssd:ParameterValues>',
                  '          </ssd:ParameterBinding>',
                  '        </ssd:ParameterBindings>']
        L.append('      </ssd:Component>')
    L.append('    </ssd:Elements>')
    if system.connections:
        L.append('    <ssd:Connections>')
        for c in system.connections:
            L.append(f'      <ssd:Connection startElement={q(c.start_component)} startConnector={q(c.start_variable)} '
                     f'endElement={q(c.end_component)} endConnector={q(c.end_variable)}/>')
        L.append('    </ssd:Connections>')
    L.append('  </ssd:System>')
    L += units_lines({units[c.fmu_path][0].get(v) for c in system.components for v in connectors[c.name]},
                     [units[c.fmu_path] for c in system.components])
    L += [f'  <ssd:DefaultExperiment startTime="{float(system.start_time)!r}" stopTime="{float(system.stop_time)!r}">',
          '    <ssd:Annotations>',
          f'      <ssc:Annotation type="{PSB_ANNOTATION_TYPE}">',
          f'        <psb:MasterAlgorithm algorithm="{system.algorithm}" stepSize="{float(system.step_size)!r}">']
    if system.order is not None:
        L.append('          <psb:Order>')
        L += [f'            <psb:Component name={q(n)}/>' for n in system.order]
        L.append('          </psb:Order>')
    L += ['        </psb:MasterAlgorithm>',
          '      </ssc:Annotation>',
          f'      <ssc:Annotation type="{OSP_ANNOTATION_TYPE}">',
          f'        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{float(system.step_size)!r}"/></osp:Algorithm>',
          '      </ssc:Annotation>',
          '    </ssd:Annotations>',
          '  </ssd:DefaultExperiment>',
          '</ssd:SystemStructureDescription>', '']
    return "\n".join(L)


# ============================================================================ reading
def _t(ns, tag):
    return f"{{{ns}}}{tag}"


def _prefix_problems(text: str) -> list:
    problems = []
    for prefix, uri in re.findall(r'xmlns:([\w.-]+)\s*=\s*["\']([^"\']*)["\']', text):
        want = REQUIRED_PREFIXES.get(uri)
        if want is not None and prefix != want:
            problems.append(f"{SSD_FILE}: namespace {uri} uses prefix {prefix!r}; Ecos requires exactly "
                            f"'{want}:' (it matches element names literally)")
    if re.search(r'xmlns\s*=\s*["\'](' + "|".join(map(re.escape, REQUIRED_PREFIXES)) + ')["\']', text):
        problems.append(f"{SSD_FILE}: an SSP namespace is the default namespace; Ecos requires the "
                        f"prefixes ssd:/ssc:/ssv:")
    return problems


def _safe_member(name: str) -> bool:
    p = PurePosixPath(name)
    return bool(name) and not p.is_absolute() and ".." not in p.parts and "\\" not in name and ":" not in name


def _float_attr(el, attr, what, problems, required=True, positive=False):
    raw = el.get(attr) if el is not None else None
    if raw is None:
        if required:
            problems.append(f"{what}: attribute {attr} missing")
        return None
    try:
        v = float(raw)
    except ValueError:
        problems.append(f"{what}: {attr}={raw!r} is not a number")
        return None
    if not math.isfinite(v) or (positive and v <= 0):
        problems.append(f"{what}: {attr}={raw!r} must be finite{' and > 0' if positive else ''}")
        return None
    return v


def read_ssp(path, extract_dir, *, require_ecos_prefixes: bool = True) -> SystemDescription:
    """Read and validate an SSP archive written by :func:`write_ssp` (or by hand, in the same subset).

    Parameters
    ----------
    path : str or path-like
        The ``.ssp`` archive.
    extract_dir : str or path-like
        Folder the FMUs are extracted to, keeping their archive paths
        (``<extract_dir>/resources/<file>.fmu``); the components' ``fmu_path``
        point there (absolute).
    require_ecos_prefixes : bool
        Report SSP namespaces bound to other prefixes than ``ssd``/``ssc``/``ssv``
        (valid XML, but Ecos cannot read it).

    Returns
    -------
    SystemDescription

    Raises
    ------
    SystemDescriptionError
        Listing every problem found at once: not a zip archive, missing
        ``SystemStructure.ssd``, malformed XML, wrong root element, version or
        prefixes, a component without name or source, a missing FMU file,
        duplicate components, connectors without a type, parameter values that
        do not parse or do not fit the FMU, a parameter set not named
        ``initialValues``, unsupported elements (connection transformations,
        nested systems, parameter files that are missing), a connection to an
        unknown component or to an undeclared connector, a connector the FMU
        does not have or whose type differs from the FMU's, missing or bad
        start/stop time and step size, a bad algorithm or order.  The FMUs
        extracted before the error are removed again.
    """
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise SystemDescriptionError([f"SSP archive {where!r} not found"])
    try:
        zf = zipfile.ZipFile(path)
    except zipfile.BadZipFile as exc:
        raise SystemDescriptionError([f"{where}: not a zip archive ({exc})"]) from None
    with zf:
        members = set(zf.namelist())
        if SSD_FILE not in members:
            raise SystemDescriptionError([f"{SSD_FILE} missing from the archive (it holds: {sorted(members) or 'nothing'})"], where)
        raw = zf.read(SSD_FILE)
        text = raw.decode("utf-8", errors="replace")
        try:
            root = ET.fromstring(raw)
        except ET.ParseError as exc:
            line, col = exc.position
            raise SystemDescriptionError([f"{SSD_FILE}: malformed XML at line {line}, column {col + 1}: {exc}"], where) from None
        problems = _prefix_problems(text) if require_ecos_prefixes else []
        parsed = _parse_ssd(root, members, zf, problems)
        # extract the FMUs that are present, then check the SSD against their modelDescriptions
        extract_dir = Path(extract_dir).resolve()
        written = []
        try:
            for src in sorted({c["source"] for c in parsed["components"] if c["source_ok"]}):
                target = extract_dir / src
                target.parent.mkdir(parents=True, exist_ok=True)
                with zf.open(src) as fin, open(target, "wb") as fout:
                    shutil.copyfileobj(fin, fout)
                written.append(target)
            _check_against_fmus(parsed, extract_dir, problems)
            comps = [Component(c["name"], str(extract_dir / c["source"]) if c["source"] else "", c["parameters"])
                     for c in parsed["components"] if c["name"]]
            # system-level checks too (order, names, inputs driven twice ...); values already reported as
            # missing/bad get placeholders so that they are not reported twice
            start = parsed["start_time"]
            candidate = _Unchecked(parsed["name"] or "?", comps, parsed["connections"],
                                   1.0 if parsed["step_size"] is None else parsed["step_size"],
                                   start + 1.0 if parsed["stop_time"] is None else parsed["stop_time"],
                                   start, parsed["algorithm"] if parsed["algorithm"] in ALGORITHMS else "jacobi",
                                   parsed["order"])
            problems.extend(system_problems(candidate))
            problems = list(dict.fromkeys(problems))  # the same message from two checks: once
            if problems:
                raise SystemDescriptionError(problems, where)
            system = SystemDescription(parsed["name"], comps, parsed["connections"], parsed["step_size"],
                                       parsed["stop_time"], parsed["start_time"], parsed["algorithm"],
                                       parsed["order"])
        except BaseException:
            for t in written:
                t.unlink(missing_ok=True)
            raise
    return system


@dataclass
class _Unchecked:
    name: str
    components: list
    connections: list
    step_size: float
    stop_time: float
    start_time: float
    algorithm: str
    order: Optional[tuple]


def _parse_ssd(root, members, zf, problems) -> dict:
    out = {"name": None, "components": [], "connections": [], "step_size": None, "stop_time": None,
           "start_time": 0.0, "algorithm": "jacobi", "order": None}
    if root.tag != _t(SSD_NS, "SystemStructureDescription"):
        problems.append(f"{SSD_FILE}: root element is {root.tag!r}, expected ssd:SystemStructureDescription "
                        f"in namespace {SSD_NS}")
        return out
    if root.get("version") != "1.0":
        problems.append(f"{SSD_FILE}: version={root.get('version')!r}, expected '1.0' (Ecos reads SSP 1.0 only)")
    out["name"] = root.get("name")
    if not out["name"]:
        problems.append(f"{SSD_FILE}: the SystemStructureDescription has no name")
    systems = root.findall(_t(SSD_NS, "System"))
    if len(systems) != 1:
        problems.append(f"{SSD_FILE}: expected exactly one ssd:System, found {len(systems)}")
    if systems:
        _parse_system(systems[0], members, zf, problems, out)
    _parse_experiment(root.find(_t(SSD_NS, "DefaultExperiment")), problems, out)
    return out


def _parse_system(system, members, zf, problems, out):
    elements = system.find(_t(SSD_NS, "Elements"))
    comps = elements.findall(_t(SSD_NS, "Component")) if elements is not None else []
    if elements is not None:
        for el in elements:
            if el.tag != _t(SSD_NS, "Component"):
                problems.append(f"System {system.get('name')!r}: element {el.tag!r} (name {el.get('name')!r}) "
                                f"is not supported (only ssd:Component; Ecos reads no nested systems)")
    seen = set()
    for i, el in enumerate(comps):
        name = el.get("name")
        label = f"component {name!r}" if name else f"component #{i}"
        if not name:
            problems.append(f"{label}: attribute name missing")
        elif name in seen:
            problems.append(f"{label}: duplicate name")
        seen.add(name)
        source = el.get("source")
        source_ok = False
        if not source:
            problems.append(f"{label}: attribute source (the FMU file) missing")
        elif not _safe_member(source):
            problems.append(f"{label}: source {source!r} must be a relative path inside the archive")
        elif source not in members:
            problems.append(f"{label}: FMU file {source!r} missing from the archive")
        else:
            source_ok = True
        ctype = el.get("type", "application/x-fmu-sharedlibrary")
        if ctype != "application/x-fmu-sharedlibrary":
            problems.append(f"{label}: type {ctype!r} is not supported (only FMUs)")
        connectors = {}
        for cn in el.iterfind(f"{_t(SSD_NS, 'Connectors')}/{_t(SSD_NS, 'Connector')}"):
            cname = cn.get("name")
            if not cname:
                problems.append(f"{label}: a connector has no name")
                continue
            types = [ch.tag.split("}")[1] for ch in cn if ch.tag.startswith("{" + SSC_NS + "}")
                     and ch.tag.split("}")[1] in _TYPES + ("Enumeration",)]
            if not types:
                problems.append(f"{label}: connector {cname!r} has no type (ssc:Real, ssc:Integer, ssc:Boolean "
                                f"or ssc:String)")
                vtype = None
            else:
                vtype = "Integer" if types[0] == "Enumeration" else types[0]
            connectors[cname] = (vtype, cn.get("kind"))
        params = _parse_parameters(el, label, members, zf, problems)
        out["components"].append({"name": name, "source": source, "source_ok": source_ok,
                                  "connectors": connectors, "parameters": params})
    by_name = {c["name"]: c for c in out["components"] if c["name"]}
    conns = system.find(_t(SSD_NS, "Connections"))
    for el in (conns.findall(_t(SSD_NS, "Connection")) if conns is not None else []):
        a = {k: el.get(k) for k in ("startElement", "startConnector", "endElement", "endConnector")}
        label = (f"connection {a['startElement']}.{a['startConnector']} -> "
                 f"{a['endElement']}.{a['endConnector']}")
        bad = False
        for k, v in a.items():
            if not v:
                problems.append(f"{label}: attribute {k} missing (connections to the system's own connectors "
                                f"are not supported)")
                bad = True
        if bad:
            continue
        for ch in el:
            problems.append(f"{label}: {ch.tag.split('}')[-1]} is not supported (connections are plain "
                            f"output -> input)")
        for comp_key, conn_key in (("startElement", "startConnector"), ("endElement", "endConnector")):
            comp = by_name.get(a[comp_key])
            if comp is None:
                problems.append(f"{label}: unknown component {a[comp_key]!r}")
            elif a[conn_key] not in comp["connectors"]:
                problems.append(f"{label}: component {a[comp_key]!r} declares no connector {a[conn_key]!r}")
        s, e = by_name.get(a["startElement"]), by_name.get(a["endElement"])
        if s and e and a["startConnector"] in s["connectors"] and a["endConnector"] in e["connectors"]:
            ts, te = s["connectors"][a["startConnector"]][0], e["connectors"][a["endConnector"]][0]
            if ts and te and ts != te:
                problems.append(f"{label}: connector types differ ({ts} -> {te})")
        out["connections"].append(Connection(a["startElement"], a["startConnector"], a["endElement"],
                                             a["endConnector"]))


def _parse_parameters(el, label, members, zf, problems) -> dict:
    params = {}
    for b in el.iterfind(f"{_t(SSD_NS, 'ParameterBindings')}/{_t(SSD_NS, 'ParameterBinding')}"):
        sets = []
        src = b.get("source")
        if src:
            if not _safe_member(src) or src not in members:
                problems.append(f"{label}: parameter file {src!r} missing from the archive")
            else:
                try:
                    sets.append((ET.fromstring(zf.read(src)), src))
                except ET.ParseError as exc:
                    problems.append(f"{label}: malformed XML in parameter file {src!r}: {exc}")
        for pv in b.findall(_t(SSD_NS, "ParameterValues")):
            sets += [(ps, "inline ParameterValues") for ps in pv.findall(_t(SSV_NS, "ParameterSet"))]
        for ps, origin in sets:
            if ps.tag != _t(SSV_NS, "ParameterSet"):
                problems.append(f"{label}: {origin} holds {ps.tag!r}, expected ssv:ParameterSet")
                continue
            if ps.get("name") != PARAMETER_SET:
                problems.append(f"{label}: parameter set {ps.get('name')!r} ({origin}) is not named "
                                f"{PARAMETER_SET!r}, the only set applied")
                continue
            for p in ps.iterfind(f"{_t(SSV_NS, 'Parameters')}/{_t(SSV_NS, 'Parameter')}"):
                pname = p.get("name")
                if not pname:
                    problems.append(f"{label}: a parameter ({origin}) has no name")
                    continue
                typed = [ch for ch in p if ch.tag in {_t(SSV_NS, t) for t in _TYPES + ("Enumeration",)}]
                if len(typed) != 1:
                    problems.append(f"{label}: parameter {pname!r} needs exactly one ssv:Real/Integer/Boolean/"
                                    f"String value, found {len(typed)}")
                    continue
                vtype = typed[0].tag.split("}")[1]
                vtype = "Integer" if vtype == "Enumeration" else vtype
                try:
                    value = _parse_value(vtype, typed[0].get("value"))
                except ValueError as exc:
                    problems.append(f"{label}: parameter {pname!r}: bad {vtype} value "
                                    f"{typed[0].get('value')!r} ({exc})")
                    continue
                if pname in params:
                    problems.append(f"{label}: parameter {pname!r} given more than once")
                params[pname] = value
    return params


def _parse_experiment(exp, problems, out):
    if exp is None:
        problems.append(f"{SSD_FILE}: ssd:DefaultExperiment missing (it holds the start/stop time and step size)")
        return
    start = _float_attr(exp, "startTime", "DefaultExperiment", problems, required=False)
    out["start_time"] = 0.0 if start is None else start
    out["stop_time"] = _float_attr(exp, "stopTime", "DefaultExperiment", problems)
    ours = osp = None
    order_el = None
    for ann in exp.iterfind(f"{_t(SSD_NS, 'Annotations')}/{_t(SSC_NS, 'Annotation')}"):
        if ann.get("type") == PSB_ANNOTATION_TYPE:
            ours = ann.find(_t(PSB_NS, "MasterAlgorithm"))
            if ours is None:
                problems.append(f"DefaultExperiment annotation {PSB_ANNOTATION_TYPE}: psb:MasterAlgorithm missing")
            else:
                order_el = ours.find(_t(PSB_NS, "Order"))
        elif ann.get("type") == OSP_ANNOTATION_TYPE:
            osp = ann.find(f"{_t(OSP_NS, 'Algorithm')}/{_t(OSP_NS, 'FixedStepAlgorithm')}")
    h_ours = (_float_attr(ours, "stepSize", "psb:MasterAlgorithm (step size)", problems, positive=True)
              if ours is not None else None)
    h_osp = (_float_attr(osp, "baseStepSize", "osp:FixedStepAlgorithm (step size)", problems, positive=True)
             if osp is not None else None)
    if ours is None and osp is None:
        problems.append("step size missing: DefaultExperiment has neither the "
                        f"{PSB_ANNOTATION_TYPE} psb:MasterAlgorithm stepSize nor the osp:FixedStepAlgorithm "
                        "baseStepSize annotation")
    elif h_ours is not None and h_osp is not None and h_ours != h_osp:
        problems.append(f"step size: psb:MasterAlgorithm stepSize {h_ours!r} differs from "
                        f"osp:FixedStepAlgorithm baseStepSize {h_osp!r}")
    out["step_size"] = h_ours if h_ours is not None else h_osp
    if ours is not None:
        alg = ours.get("algorithm", "jacobi")
        if alg not in ALGORITHMS:
            problems.append(f"psb:MasterAlgorithm: algorithm={alg!r}, expected one of {', '.join(ALGORITHMS)}")
        out["algorithm"] = alg
    if order_el is not None:
        names = [c.get("name") for c in order_el.findall(_t(PSB_NS, "Component"))]
        if not all(names):
            problems.append("psb:Order: a component entry has no name")
        out["order"] = tuple(n for n in names if n)


def _check_against_fmus(parsed, extract_dir, problems):
    cache = {}
    for c in parsed["components"]:
        if not c["source_ok"]:
            continue
        label = f"component {c['name']!r}"
        fmu = extract_dir / c["source"]
        if c["source"] not in cache:
            try:
                cache[c["source"]] = _fmu_variables(fmu)
            except Exception as exc:
                problems.append(f"{label}: cannot read the modelDescription of {c['source']!r}: {exc}")
                cache[c["source"]] = None
        vs = cache[c["source"]]
        if vs is None:
            continue
        for cname, (vtype, _kind) in c["connectors"].items():
            if cname not in vs:
                problems.append(f"{label}: connector {cname!r} is not a variable of {c['source']}")
            elif vtype and vs[cname][0] != vtype:
                problems.append(f"{label}: connector {cname!r} is declared {vtype}, the FMU variable is "
                                f"{vs[cname][0]}")
        for pname, value in c["parameters"].items():
            if pname not in vs:
                problems.append(f"{label}: parameter {pname!r} is not a variable of {c['source']}")
            elif vs[pname][1] not in _SETTABLE:
                problems.append(f"{label}: parameter {pname!r} has causality {vs[pname][1]!r}; only "
                                f"{' and '.join(_SETTABLE)} variables take start values")
            elif _value_type(value) != vs[pname][0] and not (vs[pname][0] == "Real" and isinstance(value, int)):
                problems.append(f"{label}: parameter {pname!r} is given as {_value_type(value)}, the FMU "
                                f"variable is {vs[pname][0]}")
