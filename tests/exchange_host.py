"""Helpers of tests/test_exchange.py: compile the plain C FMI host and run a system description in it."""
from __future__ import annotations

import os
import shutil
import subprocess
import sysconfig
import zipfile
from pathlib import Path

HOST_SOURCE = Path(__file__).with_name("c_host") / "fmi2_host.c"


def fmi_headers() -> Path:
    """The FMI 2.0 C headers that fmpy ships (fmpy/c-code)."""
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def compile_host(dest: Path) -> Path:
    """Compile tests/c_host/fmi2_host.c with the system C compiler; returns the executable."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise RuntimeError("no C compiler (cc) on this machine: apt-get install gcc")
    exe = Path(dest) / "fmi2_host"
    subprocess.run([cc, "-O1", "-Wall", "-Werror", f"-I{fmi_headers()}", str(HOST_SOURCE), "-o", str(exe), "-ldl"],
                   check=True, capture_output=True, text=True)
    return exe


def host_environment() -> dict:
    """The environment of a host process: no preload, numpy and scipy of this Python through PYTHONPATH."""
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONHOME")}
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys([sysconfig.get_paths()["purelib"],
                                                       sysconfig.get_paths()["platlib"]]))
    return env


def write_plan(system, unzip_root: Path, record, plan_path: Path, every: int, logging: bool = False,
               stop_time: float | None = None) -> list:
    """Write the host's plan for ``system`` (a SystemDescription); returns the recorded column names.

    The FMUs are unpacked under ``unzip_root``; components, parameters and connections are the
    system's (as read back from the exported SSD), in the order the master initialises them. ``stop_time``
    (s) replaces the system's stop time when given.
    """
    from fmpy import read_model_description

    lines, index, variables = [], {}, {}
    for k, comp in enumerate(system.components):
        d = Path(unzip_root) / comp.name
        with zipfile.ZipFile(comp.fmu_path) as z:
            z.extractall(d)
        md = read_model_description(comp.fmu_path, validate=False)
        index[comp.name] = k
        variables[comp.name] = {v.name: v for v in md.modelVariables}
        lines.append(f"fmu {d.resolve()} {md.coSimulation.modelIdentifier} {md.guid} {comp.name}")
    for comp in system.components:
        k = index[comp.name]
        for name, value in comp.parameters.items():
            v = variables[comp.name][name]
            kind = {"Real": "real", "Integer": "int", "Boolean": "int", "String": "string"}[v.type]
            text = repr(float(value)) if v.type == "Real" else (str(int(value)) if kind == "int" else str(value))
            if "\n" in text:
                raise ValueError(f"{comp.name}.{name}: the C host takes one-line strings only")
            lines.append(f"{kind} {k} {v.valueReference} {text}")
    for c in system.connections:
        src = variables[c.start_component][c.start_variable]
        dst = variables[c.end_component][c.end_variable]
        kind = "real" if src.type == "Real" else "int"
        lines.append(f"conn {kind} {index[c.start_component]} {src.valueReference} "
                     f"{index[c.end_component]} {dst.valueReference}")
    for item in record:
        comp, _, name = item.partition(".")
        v = variables[comp][name]
        lines.append(f"record {'real' if v.type == 'Real' else 'int'} {index[comp]} {v.valueReference}")
    stop = system.stop_time if stop_time is None else stop_time
    n_steps = int(round((stop - system.start_time) / system.step_size))
    lines.append(f"logging {int(logging)}")
    lines.append(f"run {float(system.start_time)!r} {float(system.step_size)!r} {n_steps} {every} "
                 f"{float(system.start_time + n_steps * system.step_size)!r}")
    Path(plan_path).write_text("\n".join(lines) + "\n")
    return list(record)
