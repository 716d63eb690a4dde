"""Complete FMI 2.0 metadata for the pythonfmu FMUs, written at build time from the one contract.

pythonfmu 0.7.0 writes no units, declares every output ``initial="exact"`` with a made-up start, lists no
``InitialUnknowns``, no output ``dependencies`` and (without a slave-side declaration) no
``DefaultExperiment``. :func:`complete_model_description` rewrites the generated ``modelDescription.xml``
from the interface contract (:mod:`bogie_core.contracts`, plus a controller's extra parameters), so that
every FMU declares:

- ``UnitDefinitions`` with the SI base-unit exponents of every unit used (:data:`BASE_UNITS`) and a few
  display units (mm, mrad, km/h...), and ``unit`` on every Real that has one ("1" for dimensionless);
- ``initial="calculated"`` and no start for every output (they are computed at initialisation: the track's
  ``distance`` is ``start_distance``, the vehicle's ``jointB_state_*`` follow ``initial_joint_b``...), each
  listed in ``ModelStructure/InitialUnknowns``;
- ``dependencies=""`` on every output: no output of these co-simulation slaves depends directly on an input;
  they change only in ``fmi2DoStep`` (a value set at a communication point acts over the next step), which
  ``tests/test_exchange.py`` checks;
- ``min``/``max`` on the Integer choice parameters (``route_number``... from 0, the vehicle's ``contact`` from 1);
- ``DefaultExperiment`` with the default scenario's start, stop time and step size.

:func:`finish_fmu` applies it to a built ``.fmu`` together with the binary fixes of
:mod:`bogie.cosim.fmu_binary`, a ``documentation/index.html`` stating what a host needs, and an entry module
that reports a missing numpy/scipy instead of failing silently.
"""
from __future__ import annotations

import html
import math
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from bogie_core.contracts import choice_range
from bogie_core.errors import ModelError

__all__ = ["BASE_UNITS", "DISPLAY_UNITS", "complete_model_description", "documentation_html", "entry_module",
           "finish_fmu", "REQUIREMENTS"]

#: SI base-unit exponents of the units in the contracts (FMI 2.0 BaseUnit attributes)
BASE_UNITS = {
    "1": {},
    "m": {"m": 1},
    "s": {"s": 1},
    "rad": {"rad": 1},
    "1/m": {"m": -1},
    "m/s": {"m": 1, "s": -1},
    "m/s^2": {"m": 1, "s": -2},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s^2": {"rad": 1, "s": -2},
    "1/(m.s)": {"m": -1, "s": -1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
}
#: display units offered for a unit: (name, factor, offset) with display = factor * value + offset
DISPLAY_UNITS = {
    "m": (("mm", 1e3, 0.0),),
    "rad": (("mrad", 1e3, 0.0), ("deg", 180.0 / math.pi, 0.0)),
    "m/s": (("km/h", 3.6, 0.0),),
    "m/s^2": (("mg", 1e3 / 9.80665, 0.0),),
    "1/m": (("1/km", 1e3, 0.0),),
    "N": (("kN", 1e-3, 0.0),),
}
#: what the host's Python needs (kept in step with pyproject.toml's dependencies)
REQUIREMENTS = ("numpy>=1.24", "scipy>=1.10")


def _real_units(variables):
    return sorted({v.unit for v in variables if v.type == "Real" and v.unit})


def _unit_definitions(units):
    root = ET.Element("UnitDefinitions")
    for name in units:
        if name not in BASE_UNITS:
            raise ModelError(f"unit {name!r} of the contract has no entry in model_description.BASE_UNITS")
        unit = ET.SubElement(root, "Unit", name=name)
        ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in BASE_UNITS[name].items()})
        for dname, factor, offset in DISPLAY_UNITS.get(name, ()):
            attrs = {"name": dname, "factor": repr(factor)}
            if offset:
                attrs["offset"] = repr(offset)
            ET.SubElement(unit, "DisplayUnit", attrs)
    return root


def complete_model_description(xml: bytes, variables, experiment=None) -> bytes:
    """The generated modelDescription.xml with the metadata of the contract (module docstring).

    Parameters
    ----------
    xml : bytes
        modelDescription.xml as pythonfmu wrote it.
    variables : sequence of bogie_core.contracts.Variable
        Every variable of the FMU (its contract and extra parameters).
    experiment : (start_time, stop_time, step_size) in s, optional
        The DefaultExperiment.

    Returns
    -------
    bytes
        The completed modelDescription.xml (UTF-8).

    Raises
    ------
    ModelError
        If a variable of the FMU is not in ``variables`` (or differs in type or causality), naming all.
    """
    root = ET.fromstring(xml)
    contract = {v.name: v for v in variables}
    problems = []
    model_variables = root.find("ModelVariables")
    scalars = list(model_variables)
    outputs = []
    for index, sv in enumerate(scalars, start=1):
        name = sv.get("name")
        v = contract.get(name)
        typed = sv[0]
        if v is None:
            problems.append(f"variable {name} is not in the contract")
            continue
        if typed.tag != v.type or sv.get("causality") != v.causality:
            problems.append(f"variable {name} is {sv.get('causality')} {typed.tag}, the contract says "
                            f"{v.causality} {v.type}")
            continue
        if v.type == "Real" and v.unit:
            typed.set("unit", v.unit)
        if v.choices:
            lo, hi = choice_range(v)
            typed.set("min", str(lo))
            typed.set("max", str(hi))
        if v.causality == "output":
            sv.set("initial", "calculated")
            typed.attrib.pop("start", None)
            outputs.append(index)
    missing = sorted(set(contract) - {sv.get("name") for sv in scalars})
    if missing:
        problems.append(f"contract variables missing from the FMU: {', '.join(missing)}")
    if problems:
        raise ModelError("modelDescription.xml does not match the contract: " + "; ".join(problems))

    # element order of fmiModelDescription: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories,
    # DefaultExperiment, VendorAnnotations, ModelVariables, ModelStructure
    for tag in ("UnitDefinitions", "DefaultExperiment"):
        for old in root.findall(tag):
            root.remove(old)
    children = list(root)
    after = max(i for i, el in enumerate(children) if el.tag in ("ModelExchange", "CoSimulation"))
    root.insert(after + 1, _unit_definitions(_real_units(variables)))
    if experiment is not None:
        start, stop, step = (float(x) for x in experiment)
        root.insert(list(root).index(model_variables),
                    ET.Element("DefaultExperiment", startTime=repr(start), stopTime=repr(stop), stepSize=repr(step)))

    structure = root.find("ModelStructure")
    if structure is None:
        structure = ET.SubElement(root, "ModelStructure")
    for old in structure.findall("InitialUnknowns"):
        structure.remove(old)
    out_el = structure.find("Outputs")
    if out_el is None:
        out_el = ET.Element("Outputs")
        structure.insert(0, out_el)
    for unknown in list(out_el):
        out_el.remove(unknown)
    for index in outputs:
        ET.SubElement(out_el, "Unknown", index=str(index), dependencies="")
    if outputs:
        initial = ET.SubElement(structure, "InitialUnknowns")
        for index in outputs:  # computed at initialisation from the parameters and the initial inputs
            ET.SubElement(initial, "Unknown", index=str(index))
    ET.indent(root, "\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def _python_requirement():
    from bogie.cosim.fmu_binary import libpython_soname

    major, minor = sys.version_info[:2]
    return f"{major}.{minor}", libpython_soname()


def documentation_html(model_name: str, description: str, variables) -> str:
    """``documentation/index.html``: what a host needs to run the FMU, and its variables with units."""
    version, soname = _python_requirement()
    e = html.escape
    rows = "\n".join(
        f"<tr><td><code>{e(v.name)}</code></td><td>{e(v.causality)}</td><td>{e(v.type)}</td>"
        f"<td>{e(v.unit)}</td><td>{e('' if v.start is None else str(v.start))}</td><td>{e(v.description)}</td></tr>"
        for v in variables)
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{e(model_name)}</title></head><body>
<h1>{e(model_name)}</h1>
<p>{e(description)}</p>
<h2>What a host needs</h2>
<p>This is a pythonfmu 0.7.0 co-simulation FMU (FMI 2.0, <code>needsExecutionTool="true"</code>): its
library runs the Python model in <code>resources/</code> in an embedded CPython interpreter.</p>
<ul>
<li><b>Python {version}</b>, the shared library <code>{e(soname)}</code>. The Linux library
(<code>binaries/linux64/{e(model_name)}.so</code>) names it in <code>DT_NEEDED</code>; the loader finds it
through <code>LD_LIBRARY_PATH</code>, then the library's <code>RUNPATH</code> (the building machine's Python
library folder), then the system folders. Nothing has to be preloaded, and the host may load the library with
<code>RTLD_LOCAL</code>: the helper <code>libbogie_global_python.so</code> beside it makes libpython's symbols
visible to Python's extension modules. In a Python host the host's own interpreter is used; it must be
Python {version}.</li>
<li><b>{', '.join(e(r) for r in REQUIREMENTS)}</b> importable by that interpreter: installed in its
<code>site-packages</code>, or reachable through <code>PYTHONPATH</code>, e.g.
<code>PYTHONPATH=/path/to/venv/lib/python{version}/site-packages</code>. Everything else the FMU needs is in
<code>resources/</code>.</li>
<li>If numpy or scipy cannot be imported, <code>fmi2Instantiate</code> returns NULL; the reason is written to
the process's standard error and, with logging on, to the FMI logger (status fmi2Fatal).</li>
</ul>
<p>On Linux two pythonfmu 0.7.0 exit defects are patched out of <code>binaries/linux64</code> (the win64
binary is pythonfmu's, unpatched): the double release of its static state, and the interpreter's
finalisation inside <code>exit()</code>, after the extension modules' C++ statics were destroyed (it crashed
C hosts at exit). In a host that is not Python the embedded interpreter is therefore never finalised: it stays
idle until the process ends, and Python <code>atexit</code> functions do not run. It accepts any communication step size; <code>DefaultExperiment</code> gives the one of
the default scenario. Outputs are <code>initial="calculated"</code>: read them after
<code>fmi2ExitInitializationMode</code>. String choices (route, irregularities, preset) also have Integer
parameters (<code>route_number</code>, <code>irregularities_number</code>, <code>preset_number</code>) for tools
that cannot set Strings; the vehicle's wheel-rail contact model is the Integer parameter <code>contact</code>
(1 linear, the thesis's; 2 nonlinear, with <code>friction</code> and <code>contact_overrides</code>).</p>
<h2>Variables</h2>
<table border="1"><tr><th>name</th><th>causality</th><th>type</th><th>unit</th><th>start</th><th>description</th></tr>
{rows}
</table>
</body></html>
"""


def entry_module(model_name: str, script_module: str) -> str:
    """Source of the module pythonfmu imports first (named in ``slavemodule.txt``).

    It checks that the host's Python can import numpy and scipy and says which is missing (standard error
    always, the FMI logger when logging is on, as the ImportError pythonfmu reports), then imports the slave
    script, whose model class pythonfmu then finds in this module's namespace.
    """
    version, _ = _python_requirement()
    return f'''"""Entry module of the FMU {model_name}, generated by bogie.cosim.model_description at build time.

pythonfmu imports this module (slavemodule.txt): it checks the host's Python, then loads the slave script
{script_module}. pythonfmu 0.7.0 executes this code again on every fmi2Instantiate and then releases one
reference to this module's namespace that it never took: the slave kit keeps one extra reference per
execution (bogie_core.slave_kit.keep_namespace_alive, which imports no numpy).
"""
import sys

from bogie_core.slave_kit import keep_namespace_alive

keep_namespace_alive(globals())


def _missing_dependencies():
    missing = []
    for name in ("numpy", "scipy"):
        try:
            __import__(name)
        except Exception as exc:  # ImportError, or a broken installation
            missing.append(f"{{name}} ({{type(exc).__name__}}: {{exc}})")
    return missing


_MISSING = _missing_dependencies()
if _MISSING:
    _MESSAGE = ("{model_name}: the Python " + sys.version.split()[0] + " running this FMU cannot import "
                + "; ".join(_MISSING) + ". The FMU needs Python {version} with {', '.join(REQUIREMENTS)}: "
                "install them there or put their site-packages on PYTHONPATH (documentation/index.html).")
    try:
        sys.stderr.write(_MESSAGE + "\\n")
        sys.stderr.flush()
    except Exception:
        pass
    raise ImportError(_MESSAGE)

from {script_module} import {model_name}  # noqa: E402,F401  (pythonfmu looks for the model class here)
'''


def finish_fmu(fmu_path, variables, experiment=None, description: str = "") -> Path:
    """Complete a pythonfmu-built FMU in place: metadata, documentation, entry module, Linux binary.

    Parameters
    ----------
    fmu_path : path-like
        The ``.fmu`` pythonfmu built.
    variables : sequence of Variable
        Every variable of the FMU.
    experiment : (start, stop, step), optional
        DefaultExperiment.
    description : str
        Model description for the documentation.
    """
    from bogie.cosim.fmu_binary import patch_linux_binary, repack_fmu

    fmu_path = Path(fmu_path)
    model_name = fmu_path.stem
    work = Path(tempfile.mkdtemp(prefix=f"finish_{model_name}_"))
    try:
        with zipfile.ZipFile(fmu_path) as z:
            z.extractall(work)
        md = work / "modelDescription.xml"
        md.write_bytes(complete_model_description(md.read_bytes(), variables, experiment))
        docs = work / "documentation"
        docs.mkdir(exist_ok=True)
        (docs / "index.html").write_text(documentation_html(model_name, description, variables), encoding="utf-8")
        slave_module_file = work / "resources" / "slavemodule.txt"
        script_module = slave_module_file.read_text().strip()
        entry = f"{model_name}_entry"
        if script_module != entry:
            (work / "resources" / f"{entry}.py").write_text(entry_module(model_name, script_module))
            slave_module_file.write_text(entry)
        linux = work / "binaries" / "linux64" / f"{model_name}.so"
        if linux.is_file():
            patch_linux_binary(linux)
        repack_fmu(work, fmu_path)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return fmu_path
