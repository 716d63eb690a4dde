"""The SSP 1.0 (System Structure and Parameterization) form of a co-simulation system.

The system model (:class:`~bogie.cosim.system.SystemDescription`) and its one check
(:func:`~bogie.cosim.system.check_system`) are in :mod:`bogie.cosim.system`; this
module only reads and writes them. :func:`write_ssp` packs a system as an ``.ssp`` archive::

    SystemStructure.ssd
    resources/<fmu files>            (one file per distinct FMU, shared by its instances)

and :func:`read_ssp` reads such an archive back, validating it and reporting
*every* problem at once in one :class:`SystemDescriptionError` (the SSD's own
problems and those of :func:`~bogie.cosim.system.check_system`).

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
- a component's declared interface (``Component.interface``) as an
  ``ssd:Annotations`` entry of type :data:`PSB_ANNOTATION_TYPE`;
- ``ssd:DefaultExperiment startTime/stopTime`` (ignored by Ecos, G-E3) with two
  annotations: ours (:data:`PSB_ANNOTATION_TYPE`: step size, algorithm,
  Gauss-Seidel order) and OSP's ``osp:FixedStepAlgorithm baseStepSize`` (read by libcosim).

The SSD is built with :mod:`xml.etree.ElementTree` (escaping by the library) and
valid against the SSP 1.0 schema fmpy ships (``tests/test_ssp.py``). Reals are
written with ``repr`` (17 significant digits, exact round trip).
"""
from __future__ import annotations

import math
import os
import re
import shutil
import zipfile
from pathlib import Path, PurePosixPath
from xml.etree import ElementTree as ET

from bogie.cosim.system import (
    ALGORITHMS,
    Component,
    Connection,
    SystemDescription,
    check_system,
    fmu_variables,
    model_description,
)
from bogie_core.errors import SystemDescriptionError

__all__ = [
    "SystemDescriptionError", "Component", "Connection", "SystemDescription", "write_ssp", "read_ssp",
    "SSD_FILE", "PARAMETER_SET", "ALGORITHMS",
    "SSD_NS", "SSC_NS", "SSV_NS", "OSP_NS", "PSB_NS", "OSP_ANNOTATION_TYPE", "PSB_ANNOTATION_TYPE",
    "KEY_RESULT_PREFIXES", "exposed_outputs", "fmu_units", "connector_unit",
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
#: largest SSD or parameter file read [bytes] (ours are ~0.1 MB)
MAX_XML_BYTES = 16 * 2**20
PARAMETER_SET = "initialValues"
_TYPES = ("Real", "Integer", "Boolean", "String")
_KINDS = {"input": "input", "output": "output", "parameter": "parameter",
          "calculatedParameter": "calculatedParameter"}


# ============================================================================ values
def _t(ns, tag):
    return f"{{{ns}}}{tag}"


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


# ============================================================================ units and key results (issue 8)
#: outputs every SSD declares as connectors, connected or not: the results people look at in an importer
KEY_RESULT_PREFIXES = ("lateral_displacement_", "attack_angle_", "flange_margin_", "lever_angle_")
_BASE_UNIT_EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def exposed_outputs(variables) -> list:
    """The key-result outputs among ``variables`` ({name: (type, causality)}), in the FMU's order."""
    return [n for n, (_, causality) in variables.items() if causality == "output" and n.startswith(KEY_RESULT_PREFIXES)]


def fmu_units(fmu_path) -> tuple:
    """({variable: unit}, {unit: {base unit: exponent, "factor":, "offset":}}) of an FMU's Real variables."""
    md = model_description(fmu_path)
    definitions = {}
    for u in md.unitDefinitions:
        b = u.baseUnit
        definitions[u.name] = ({k: getattr(b, k) for k in _BASE_UNIT_EXPONENTS if getattr(b, k)}
                               | {"factor": b.factor, "offset": b.offset}) if b is not None else {}
    return {v.name: v.unit for v in md.modelVariables if v.type == "Real" and v.unit}, definitions


def connector_unit(units, variable):
    """The unit of a connector's ``ssc:Real`` for ``variable``, or None (``units``: :func:`fmu_units`)."""
    return units[0].get(variable) if units else None


def _add_units(root, used, units_by_fmu):
    """Append the ``ssd:Units`` element defining the units in ``used`` from the FMUs' UnitDefinitions (none
    when no unit is used)."""
    definitions = {}
    for _, defs in units_by_fmu:
        for name, d in defs.items():
            definitions.setdefault(name, d)
    names = sorted(u for u in used if u in definitions)
    if not names:
        return
    element = ET.SubElement(root, _t(SSD_NS, "Units"))
    for name in names:
        d = definitions[name]
        attrs = {k: str(d[k]) for k in _BASE_UNIT_EXPONENTS if d.get(k)}
        if d.get("factor", 1.0) != 1.0:
            attrs["factor"] = repr(float(d["factor"]))
        if d.get("offset", 0.0):
            attrs["offset"] = repr(float(d["offset"]))
        ET.SubElement(ET.SubElement(element, _t(SSC_NS, "Unit"), name=name), _t(SSC_NS, "BaseUnit"), attrs)


# ============================================================================ writing
for _prefix, _uri in (("ssd", SSD_NS), ("ssc", SSC_NS), ("ssv", SSV_NS), ("osp", OSP_NS), ("psb", PSB_NS)):
    ET.register_namespace(_prefix, _uri)  # the literal prefixes Ecos needs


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
        Listing every problem :func:`~bogie.cosim.system.check_system` finds (an FMU file that is missing or
        unreadable, a parameter or connected variable the FMU does not have, a parameter value that does not
        fit the variable's type, a connection whose start is not an output, whose end is not an input, or
        whose types differ, an interface variable missing). Nothing is written then.
    """
    path = Path(path)
    problems = ssp_path_problems(path) + check_system(system)
    if problems:
        raise SystemDescriptionError(problems, f"system {system.name!r} (writing {path})")
    variables = {c.name: fmu_variables(c.fmu_path) for c in system.components}
    connectors = {c.name: {} for c in system.components}  # name -> {variable: (type, kind)}
    for conn in system.connections:
        for cname, var in ((conn.start_component, conn.start_variable), (conn.end_component, conn.end_variable)):
            vtype, causality = variables[cname][var]
            connectors[cname].setdefault(var, (vtype, _KINDS.get(causality, "inout")))
    for c in system.components:  # the key results, connected or not
        for var in exposed_outputs(variables[c.name]):
            connectors[c.name].setdefault(var, (variables[c.name][var][0], "output"))
    units = {fmu: fmu_units(fmu) for fmu in {c.fmu_path for c in system.components}}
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
    ssd = ssd_bytes(system, sources, connectors, variables, units)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr(SSD_FILE, ssd)
            for fmu, arc in sources.items():
                z.write(fmu, arc)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)  # no half-written archive is left behind
        raise
    return path


def ssp_path_problems(path) -> list:
    """Why ``path`` cannot take an SSP archive (empty when it can): a folder, or a ``.part`` beside it that is one."""
    path = Path(path)
    problems = []
    if path.is_dir():
        problems.append(f"{path} is a folder: give the .ssp file to write, e.g. {path / 'system.ssp'}")
    part = path.with_name(path.name + ".part")
    if part.is_dir():
        problems.append(f"{part} is a folder: the archive is written there first; remove it or choose another name")
    return problems


def ssd_bytes(system, sources, connectors, variables, units) -> bytes:
    """The SystemStructure.ssd of ``system`` (UTF-8).

    Parameters
    ----------
    system : SystemDescription
    sources : dict
        FMU path -> its path in the archive.
    connectors : dict
        Component name -> {variable: (type, kind)} of its connectors (connected variables and key results).
    variables : dict
        Component name -> {variable: (type, causality)} of its FMU.
    units : dict
        FMU path -> its :func:`fmu_units`.
    """
    def sub(parent, ns, tag, **attrib):
        return ET.SubElement(parent, _t(ns, tag), attrib)

    root = ET.Element(_t(SSD_NS, "SystemStructureDescription"), {"name": system.name, "version": "1.0"})
    elements = sub(sub(root, SSD_NS, "System", name=system.name), SSD_NS, "Elements")
    for c in system.components:
        comp = sub(elements, SSD_NS, "Component", name=c.name, type="application/x-fmu-sharedlibrary",
                   source=sources[c.fmu_path])
        if connectors[c.name]:
            declared = sub(comp, SSD_NS, "Connectors")
            for var, (vtype, kind) in connectors[c.name].items():
                unit = connector_unit(units[c.fmu_path], var) if vtype == "Real" else None
                sub(sub(declared, SSD_NS, "Connector", name=var, kind=kind), SSC_NS, vtype,
                    **({"unit": unit} if unit else {}))
        if c.parameters:
            binding = sub(sub(comp, SSD_NS, "ParameterBindings"), SSD_NS, "ParameterBinding")
            pset = sub(sub(binding, SSD_NS, "ParameterValues"), SSV_NS, "ParameterSet", version="1.0",
                       name=PARAMETER_SET)
            params = sub(pset, SSV_NS, "Parameters")
            for k, v in c.parameters.items():
                vtype = variables[c.name][k][0]
                sub(sub(params, SSV_NS, "Parameter", name=k), SSV_NS, vtype, value=_format_value(vtype, v))
        if c.interface is not None:
            note = sub(sub(comp, SSD_NS, "Annotations"), SSC_NS, "Annotation", type=PSB_ANNOTATION_TYPE)
            sub(note, PSB_NS, "Interface", name=c.interface)
    if system.connections:
        conns = sub(root.find(_t(SSD_NS, "System")), SSD_NS, "Connections")
        for c in system.connections:
            sub(conns, SSD_NS, "Connection", startElement=c.start_component, startConnector=c.start_variable,
                endElement=c.end_component, endConnector=c.end_variable)
    # SSD schema order: System, Enumerations, Units, DefaultExperiment, Annotations
    _add_units(root, {connector_unit(units[c.fmu_path], v) for c in system.components for v in connectors[c.name]},
               [units[c.fmu_path] for c in system.components])
    exp = sub(root, SSD_NS, "DefaultExperiment", startTime=repr(float(system.start_time)),
              stopTime=repr(float(system.stop_time)))
    notes = sub(exp, SSD_NS, "Annotations")
    ours = sub(sub(notes, SSC_NS, "Annotation", type=PSB_ANNOTATION_TYPE), PSB_NS, "MasterAlgorithm",
               algorithm=system.algorithm, stepSize=repr(float(system.step_size)))
    if system.order is not None:
        order = sub(ours, PSB_NS, "Order")
        for n in system.order:
            sub(order, PSB_NS, "Component", name=n)
    osp = sub(sub(notes, SSC_NS, "Annotation", type=OSP_ANNOTATION_TYPE), OSP_NS, "Algorithm")
    sub(osp, OSP_NS, "FixedStepAlgorithm", baseStepSize=repr(float(system.step_size)))
    _indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True).replace(b" />", b"/>") + b"\n"


_ONE_LINE = {_t(SSD_NS, "Connector"), _t(SSV_NS, "Parameter")}  # a connector or parameter and its type: one line


def _indent(el, level=0):
    """Two-space indentation, each connector and parameter on one line (as ``ET.indent`` would not)."""
    if len(el) and el.tag not in _ONE_LINE:
        el.text = "\n" + "  " * (level + 1)
        for child in el:
            _indent(child, level + 1)
            child.tail = "\n" + "  " * (level + 1)
        el[-1].tail = "\n" + "  " * level


# ============================================================================ reading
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


class _DocumentTypeFound(Exception):
    pass


def _parse_member(zf, name, with_text=False):
    """Parse one XML file of the archive, refusing what a hostile file could do.

    Refused: a file larger than :data:`MAX_XML_BYTES` (checked on the archive's size and again while reading,
    so a zip bomb is not inflated), and any document type declaration: no entity is ever expanded or loaded
    (billion laughs, external entities). Raises SystemDescriptionError naming the file.
    """
    from xml.parsers import expat

    info = zf.getinfo(name)
    if info.file_size > MAX_XML_BYTES:
        raise SystemDescriptionError([f"{name}: {info.file_size} bytes, more than the {MAX_XML_BYTES} allowed"])
    with zf.open(info) as fh:
        raw = fh.read(MAX_XML_BYTES + 1)
    if len(raw) > MAX_XML_BYTES:
        raise SystemDescriptionError([f"{name}: more than the {MAX_XML_BYTES} bytes allowed"])
    scan = expat.ParserCreate()

    def refuse(*_):
        raise _DocumentTypeFound

    scan.StartDoctypeDeclHandler = scan.EntityDeclHandler = refuse
    try:
        scan.Parse(raw, True)
    except _DocumentTypeFound:
        raise SystemDescriptionError([f"{name}: a document type declaration (DOCTYPE or ENTITY) is not allowed "
                                      "in an SSP file (entities could expand without bound or read files)"]) from None
    except expat.ExpatError:
        pass  # reported with its position below
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        line, col = exc.position
        raise SystemDescriptionError([f"{name}: malformed XML at line {line}, column {col + 1}: {exc}"]) from None
    return (root, raw.decode("utf-8", errors="replace")) if with_text else root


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
        start/stop time and step size, a bad algorithm or order, and every
        problem of :func:`~bogie.cosim.system.check_system` (an FMU against its
        interface contract, parameters, connections). Hostile files are refused:
        a document type declaration (no entity is expanded or loaded), an SSD or
        parameter file beyond :data:`MAX_XML_BYTES`, a source outside the
        archive. The FMUs extracted before the error are removed again.

    Notes
    -----
    The components, their connectors, inline parameter sets and the connections
    are read by fmpy (``fmpy.ssp.ssd.handle_system``) from the element tree
    parsed here; fmpy 0.3 does not read the connectors' types, the
    DefaultExperiment, annotations or elements it does not know, so those come
    from the tree directly.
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
        try:
            root, text = _parse_member(zf, SSD_FILE, with_text=True)
        except SystemDescriptionError as exc:
            raise SystemDescriptionError(exc.problems, where) from None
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
            comps = [Component(c["name"], str(extract_dir / c["source"]) if c["source"] else "", c["parameters"],
                               c["interface"]) for c in parsed["components"] if c["name"]]
            # values already reported as missing or bad get placeholders, so that they are not reported twice
            start = parsed["start_time"]
            system = SystemDescription(parsed["name"] or "?", comps, parsed["connections"],
                                       1.0 if parsed["step_size"] is None else parsed["step_size"],
                                       start + 1.0 if parsed["stop_time"] is None else parsed["stop_time"],
                                       start, parsed["algorithm"] if parsed["algorithm"] in ALGORITHMS else "jacobi",
                                       parsed["order"], check=False)
            unreadable = {c["name"] for c in parsed["components"] if not c["source_ok"]}
            problems += check_system(system, unreadable=unreadable)
            problems += _connector_problems(parsed, system, unreadable)
            problems = list(dict.fromkeys(problems))  # the same message from the SSD and the system check: once
            if problems:
                raise SystemDescriptionError(problems, where)
        except BaseException:
            for t in written:
                t.unlink(missing_ok=True)
            raise
    return system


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
    """Components and connections of the one ssd:System, read by fmpy (``fmpy.ssp.ssd.handle_system``).

    fmpy reads the components (name, source, type, connectors' names and kinds, inline parameter sets) and
    the connections; what it does not read comes from the element tree: the connectors' types, a component's
    declared interface, elements and connection children it skips. Parameter files (``source`` of a
    ParameterBinding) are read here with the same protections as the SSD and put inline first, parameter
    mappings and signal dictionaries are ignored, so fmpy never opens a file itself.
    """
    from fmpy.ssp.ssd import Component as FmpyComponent
    from fmpy.ssp.ssd import handle_system

    elements = system.find(_t(SSD_NS, "Elements"))
    for el in list(elements if elements is not None else ()):
        if el.tag != _t(SSD_NS, "Component"):
            problems.append(f"System {system.get('name')!r}: element {el.tag!r} (name {el.get('name')!r}) "
                            f"is not supported (only ssd:Component; Ecos reads no nested systems)")
            elements.remove(el)
    comp_elements = elements.findall(_t(SSD_NS, "Component")) if elements is not None else []
    for i, el in enumerate(comp_elements):
        _inline_parameter_files(el, f"component {el.get('name')!r}" if el.get("name") else f"component #{i}",
                                members, zf, problems)
    for tag in ("SignalDictionaries", "Connectors", "ParameterBindings"):  # the system's own: not supported
        for el in system.findall(_t(SSD_NS, tag)):
            system.remove(el)
    parsed = handle_system(system, filename=None)
    seen = set()
    comps = [c for c in parsed.elements if isinstance(c, FmpyComponent)]
    for i, (comp, el) in enumerate(zip(comps, comp_elements)):
        name, source = comp.name, comp.source
        label = f"component {name!r}" if name else f"component #{i}"
        if not name:
            problems.append(f"{label}: attribute name missing")
        elif name in seen:
            problems.append(f"{label}: duplicate name")
        seen.add(name)
        source_ok = False
        if not source:
            problems.append(f"{label}: attribute source (the FMU file) missing")
        elif not _safe_member(source):
            problems.append(f"{label}: source {source!r} must be a relative path inside the archive")
        elif source not in members:
            problems.append(f"{label}: FMU file {source!r} missing from the archive")
        else:
            source_ok = True
        ctype = comp.type or "application/x-fmu-sharedlibrary"
        if ctype != "application/x-fmu-sharedlibrary":
            problems.append(f"{label}: type {ctype!r} is not supported (only FMUs)")
        types = {cn.get("name"): [ch.tag.split("}")[1] for ch in cn if ch.tag.startswith("{" + SSC_NS + "}")
                                  and ch.tag.split("}")[1] in _TYPES + ("Enumeration",)]
                 for cn in el.iterfind(f"{_t(SSD_NS, 'Connectors')}/{_t(SSD_NS, 'Connector')}")}
        connectors = {}
        for cn in comp.connectors:
            if not cn.name:
                problems.append(f"{label}: a connector has no name")
                continue
            declared = types.get(cn.name) or []
            if not declared:
                problems.append(f"{label}: connector {cn.name!r} has no type (ssc:Real, ssc:Integer, ssc:Boolean "
                                f"or ssc:String)")
            vtype = ("Integer" if declared[0] == "Enumeration" else declared[0]) if declared else None
            connectors[cn.name] = (vtype, cn.kind)
        interface = None
        for ann in el.iterfind(f"{_t(SSD_NS, 'Annotations')}/{_t(SSC_NS, 'Annotation')}"):
            declared = ann.find(_t(PSB_NS, "Interface")) if ann.get("type") == PSB_ANNOTATION_TYPE else None
            if declared is not None:
                interface = declared.get("name")
        out["components"].append({"name": name, "source": source, "source_ok": source_ok, "connectors": connectors,
                                  "parameters": _parameters(comp, label, problems), "interface": interface})
    by_name = {c["name"]: c for c in out["components"] if c["name"]}
    conn_elements = system.findall(f"{_t(SSD_NS, 'Connections')}/{_t(SSD_NS, 'Connection')}")
    for con, el in zip(parsed.connections, conn_elements):
        a = {k: getattr(con, k) for k in ("startElement", "startConnector", "endElement", "endConnector")}
        label = (f"connection {a['startElement']}.{a['startConnector']} -> "
                 f"{a['endElement']}.{a['endConnector']}")
        missing = [k for k, v in a.items() if not v]
        for k in missing:
            problems.append(f"{label}: attribute {k} missing (connections to the system's own connectors "
                            f"are not supported)")
        if missing:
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
        s_, e_ = by_name.get(a["startElement"]), by_name.get(a["endElement"])
        if s_ and e_ and a["startConnector"] in s_["connectors"] and a["endConnector"] in e_["connectors"]:
            ts, te = s_["connectors"][a["startConnector"]][0], e_["connectors"][a["endConnector"]][0]
            if ts and te and ts != te:
                problems.append(f"{label}: connector types differ ({ts} -> {te})")
        out["connections"].append(Connection(a["startElement"], a["startConnector"], a["endElement"],
                                             a["endConnector"]))


def _inline_parameter_files(el, label, members, zf, problems):
    """Put each ParameterBinding's parameter file inline (read safely here); drop parameter mappings."""
    for b in el.iterfind(f"{_t(SSD_NS, 'ParameterBindings')}/{_t(SSD_NS, 'ParameterBinding')}"):
        for mapping in b.findall(_t(SSD_NS, "ParameterMapping")):
            b.remove(mapping)
        src = b.attrib.pop("source", None)
        if not src:
            continue
        if not _safe_member(src) or src not in members:
            problems.append(f"{label}: parameter file {src!r} missing from the archive")
            continue
        try:
            ps = _parse_member(zf, src)
        except SystemDescriptionError as exc:
            problems.extend(f"{label}: {p}" for p in exc.problems)
            continue
        if ps.tag != _t(SSV_NS, "ParameterSet"):
            problems.append(f"{label}: parameter file {src!r} holds {ps.tag!r}, expected ssv:ParameterSet")
            continue
        ET.SubElement(b, _t(SSD_NS, "ParameterValues")).append(ps)


def _parameters(comp, label, problems) -> dict:
    """The start values of the parameter set named :data:`PARAMETER_SET` of an fmpy component."""
    params = {}
    for binding in comp.parameterBindings:
        for ps in binding.parameterValues:
            if ps.name != PARAMETER_SET:
                problems.append(f"{label}: parameter set {ps.name!r} is not named {PARAMETER_SET!r}, the only "
                                f"set applied")
                continue
            for p in ps.parameters:
                if not p.name:
                    problems.append(f"{label}: a parameter has no name")
                    continue
                if p.type not in _TYPES + ("Enumeration",):
                    problems.append(f"{label}: parameter {p.name!r} needs an ssv:Real/Integer/Boolean/String value"
                                    + (f", found ssv:{p.type}" if p.type else ""))
                    continue
                vtype = "Integer" if p.type == "Enumeration" else p.type
                try:
                    value = _parse_value(vtype, p.value)
                except ValueError as exc:
                    problems.append(f"{label}: parameter {p.name!r}: bad {vtype} value {p.value!r} ({exc})")
                    continue
                if p.name in params:
                    problems.append(f"{label}: parameter {p.name!r} given more than once")
                params[p.name] = value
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


def _connector_problems(parsed, system, unreadable) -> list:
    """Connectors the FMU does not have or declared with another type than the FMU's variable."""
    problems = []
    for c in parsed["components"]:
        if not c["name"] or c["name"] in unreadable:
            continue
        try:
            vs = fmu_variables(system.component(c["name"]).fmu_path)
        except Exception:  # unreadable: check_system names it
            continue
        for cname, (vtype, _kind) in c["connectors"].items():
            if cname not in vs:
                problems.append(f"component {c['name']!r}: connector {cname!r} is not a variable of {c['source']}")
            elif vtype and vs[cname][0] != vtype:
                problems.append(f"component {c['name']!r}: connector {cname!r} is declared {vtype}, the FMU "
                                f"variable is {vs[cname][0]}")
    return problems
