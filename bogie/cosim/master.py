"""The fixed-step co-simulation master on fmpy.

The master knows the FMUs only through their modelDescription.xml, the
variable names of the connections and the interface contracts of
:mod:`bogie_core.contracts` (components named ``track``, ``vehicle`` and
``controller`` are checked against their contract before the run). It never
imports the physics.

- FMI 2 start-up: instantiate, setupExperiment, start values, enter and exit
  initialisation, first exchange of the connected outputs.
- Fixed step, time t_n = t0 + n*h (never summed); Jacobi (every FMU steps from
  the same inputs) or Gauss-Seidel (in the system's order, each FMU sees the
  outputs its predecessors have just produced).
- Only connected signals (and a few monitored ones for the summary) cross the
  FMI boundary every step, through shared ctypes buffers (the step loop is
  :mod:`bogie.cosim.stepping`); everything else is recorded at the output
  interval, streamed to CSV as the run goes, so a failed run keeps what it
  computed.
- Every failure names the component, the time and the FMU's own message, and
  every instance is terminated and freed on the way out (an instance that hit
  fmi2Fatal is left alone: pythonfmu has already torn it down).
"""
from __future__ import annotations

import json
import math
import shutil
import tempfile
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bogie.cosim.stepping import Recorder, SteppingLoop
from bogie_core.contracts import INTERFACES
from bogie_core.errors import CoSimulationError, SystemDescriptionError
from bogie_core.names import SLOPE_PREFIX

_TYPES = ("Real", "Integer", "Boolean")


# ------------------------------------------------------------------------------------- checks

def _read_md(path):
    from fmpy import read_model_description

    return read_model_description(str(path), validate=False)


def check_system(system) -> list:
    """Every problem of a system description, before anything runs.

    Checks the step size and times, that each FMU exists and is co-simulation,
    that components named after a contract (track, vehicle, controller) have
    every contract variable with the right type and causality, that every
    parameter exists, and that each connection joins an output to an input of
    the same type.

    Returns
    -------
    list of str
        Empty when the system can run.
    """
    problems = []
    if not (isinstance(system.step_size, (int, float)) and math.isfinite(system.step_size) and system.step_size > 0):
        problems.append(f"step size must be > 0 s, got {system.step_size!r}")
    if not (math.isfinite(system.stop_time) and system.stop_time > system.start_time):
        problems.append(f"stop time ({system.stop_time!r}) must be after start time ({system.start_time!r})")
    if system.algorithm not in ("jacobi", "gauss-seidel"):
        problems.append(f"algorithm must be 'jacobi' or 'gauss-seidel', got {system.algorithm!r}")
    names = [c.name for c in system.components]
    if len(set(names)) != len(names):
        problems.append(f"component names must be unique, got {names}")
    variables = {}
    for comp in system.components:
        path = Path(comp.fmu_path)
        if not path.is_file():
            problems.append(f"component {comp.name}: FMU file {path} not found")
            continue
        try:
            md = _read_md(path)
        except Exception as exc:  # malformed FMU
            problems.append(f"component {comp.name}: cannot read {path.name}: {exc}")
            continue
        if md.coSimulation is None:
            problems.append(f"component {comp.name}: {path.name} is not a co-simulation FMU")
        vars_ = {v.name: v for v in md.modelVariables}
        variables[comp.name] = vars_
        contract = INTERFACES.get(comp.name)
        if contract:
            for cv in contract:
                v = vars_.get(cv.name)
                if v is None:
                    problems.append(f"component {comp.name} ({path.name}): missing {cv.causality} {cv.name} "
                                    f"({cv.type}) of the {comp.name} interface")
                elif v.type != cv.type or v.causality != cv.causality:
                    problems.append(f"component {comp.name} ({path.name}): {cv.name} is {v.causality} {v.type}, "
                                    f"the {comp.name} interface needs {cv.causality} {cv.type}")
        for pname in comp.parameters:
            v = vars_.get(pname)
            if v is None:
                problems.append(f"component {comp.name}: parameter {pname} does not exist in {path.name}")
            elif v.causality not in ("parameter", "input"):
                problems.append(f"component {comp.name}: {pname} is a {v.causality}, not a parameter")
    order = getattr(system, "order", None)
    if order:
        unknown = [n for n in order if n not in names]
        if unknown or sorted(order) != sorted(names):
            problems.append(f"Gauss-Seidel order {list(order)} must name every component once ({names})")
    for con in system.connections:
        ends = []
        for comp_name, var_name, need in ((con.start_component, con.start_variable, "output"),
                                          (con.end_component, con.end_variable, "input")):
            if comp_name not in names:
                problems.append(f"connection {con.start_component}.{con.start_variable} -> "
                                f"{con.end_component}.{con.end_variable}: unknown component {comp_name}")
                ends.append(None)
                continue
            v = variables.get(comp_name, {}).get(var_name)
            if comp_name in variables and v is None:
                problems.append(f"connection: {comp_name} has no variable {var_name}")
            elif v is not None and v.causality != need:
                problems.append(f"connection: {comp_name}.{var_name} is a {v.causality}, must be an {need}")
            ends.append(v)
        if all(e is not None for e in ends) and ends[0].type != ends[1].type:
            problems.append(f"connection {con.start_component}.{con.start_variable} ({ends[0].type}) -> "
                            f"{con.end_component}.{con.end_variable} ({ends[1].type}): types differ")
    targets = [(c.end_component, c.end_variable) for c in system.connections]
    dup = {t for t in targets if targets.count(t) > 1}
    for t in sorted(dup):
        problems.append(f"input {t[0]}.{t[1]} is driven by more than one connection")
    return problems


# ------------------------------------------------------------------------------------- runtime

def input_hold(connections) -> str:
    """"first-order" when a connection carries a slope variable (:data:`bogie_core.names.SLOPE_PREFIX`), else
    "zero-order": how the consumers see their inputs within a step."""
    return ("first-order" if any(c.end_variable.startswith(SLOPE_PREFIX) for c in connections)
            else "zero-order")


class _Block:
    """Preallocated value-reference and value arrays for one FMI type of one instance."""

    def __init__(self, ctype, vrs):
        from fmpy.fmi2 import fmi2ValueReference

        self.n = len(vrs)
        self.vr = (fmi2ValueReference * self.n)(*vrs)
        self.buf = (ctype * self.n)()
        self.np = np.ctypeslib.as_array(self.buf) if self.n else np.zeros(0)


class _Instance:
    def __init__(self, comp, unzip_dir, md, logger_messages):
        from fmpy.fmi2 import FMU2Slave

        self.name = comp.name
        self.comp = comp
        self.md = md
        self.vars = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=comp.name)
        self.messages = logger_messages
        self.instantiated = False
        self.initialized = False
        self.fatal = False

    def block(self, names, type_):
        from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real

        ctype = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean}[type_]
        return _Block(ctype, [self.vars[n].valueReference for n in names])

    def get(self, block, type_):
        if block.n:
            f = {"Real": self.fmu.fmi2GetReal, "Integer": self.fmu.fmi2GetInteger,
                 "Boolean": self.fmu.fmi2GetBoolean}[type_]
            f(self.fmu.component, block.vr, block.n, block.buf)

    def set(self, block, type_):
        if block.n:
            f = {"Real": self.fmu.fmi2SetReal, "Integer": self.fmu.fmi2SetInteger,
                 "Boolean": self.fmu.fmi2SetBoolean}[type_]
            f(self.fmu.component, block.vr, block.n, block.buf)


def _set_start_value(inst, name, value):
    v = inst.vars[name]
    vr = [v.valueReference]
    if v.type == "Real":
        inst.fmu.setReal(vr, [float(value)])
    elif v.type == "Integer":
        inst.fmu.setInteger(vr, [int(value)])
    elif v.type == "Boolean":
        inst.fmu.setBoolean(vr, [bool(value)])
    elif v.type == "String":
        inst.fmu.setString(vr, [str(value)])
    else:  # pragma: no cover
        raise SystemDescriptionError(f"component {inst.name}: parameter {name} has unsupported type {v.type}")


@dataclass
class RunResult:
    """What a run produced.

    Attributes
    ----------
    summary : dict
        The JSON summary (also written to ``summary.json``).
    csv_path, summary_path : Path
    """

    summary: dict
    csv_path: Path
    summary_path: Path


@dataclass
class Master:
    """Fixed-step master over a :class:`bogie.cosim.ssp.SystemDescription`.

    Parameters
    ----------
    system : SystemDescription
    out_dir : path
        Where ``results.csv`` and ``summary.json`` go.
    output_interval : float
        Recording interval [s]; rounded to a whole number of steps.
    record : list of "component.variable", optional
        Variables recorded in the CSV; default every Real/Integer output but the first-order-hold slopes.
    monitor : list of "component.variable", optional
        Fetched every step for the summary (maxima and mode changes); by default
        the vehicle's wheelset displacements and attack angles and the
        controller's modes, when present.
    progress : bool
        Show a progress bar.
    """

    system: object
    out_dir: Path
    output_interval: float = 0.05
    record: list | None = None
    monitor: list | None = None
    progress: bool = True
    instances: dict = field(default_factory=dict, init=False)

    def run(self) -> RunResult:
        """Check, initialise and co-simulate; always terminates and frees every instance."""
        problems = check_system(self.system)
        if problems:
            raise SystemDescriptionError(problems, "system check failed")
        from fmpy import extract

        out_dir = Path(self.out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        csv_path = out_dir / "results.csv"
        summary_path = out_dir / "summary.json"
        sysd = self.system
        h = float(sysd.step_size)
        t0 = float(sysd.start_time)
        n_steps = int(round((sysd.stop_time - t0) / h))
        every = max(1, int(round(self.output_interval / h)))
        tmp = Path(tempfile.mkdtemp(prefix="bogie_cosim_"))
        summary = {"status": "running", "algorithm": sysd.algorithm, "step_size_s": h, "start_time_s": t0,
                   "stop_time_s": t0 + n_steps * h, "components": {c.name: Path(c.fmu_path).name
                                                                 for c in sysd.components}}
        csv_file = None
        loop = None
        started = wallclock.perf_counter()
        try:
            self._instantiate(extract, tmp)
            self._initialise(t0, t0 + n_steps * h)
            record = self._plan_record()
            order = list(getattr(sysd, "order", None) or [c.name for c in sysd.components])
            loop = SteppingLoop(self.instances, order, sysd.algorithm, sysd.connections, self._monitored())
            summary["input_hold"] = input_hold(sysd.connections)
            csv_file = open(csv_path, "w", newline="")
            recorder = Recorder(self.instances, record["columns"], csv_file)
            loop.fetch_all(t0)
            recorder.write(t0)
            loop.monitor.update(t0)
            bar = self._progress_bar(n_steps)
            loop.run(t0, h, n_steps, recorder, every,
                     None if bar is None else (lambda done: bar.update(done - bar.n)))
            if bar is not None:
                bar.update(loop.n_done - bar.n)
                bar.close()
            summary["status"] = "completed"
        except SystemDescriptionError:
            raise
        except CoSimulationError as exc:
            summary["status"] = "failed"
            summary["error"] = str(exc)
            raise
        finally:
            wall = wallclock.perf_counter() - started
            n_done = loop.n_done if loop is not None else 0
            summary["simulated_time_s"] = n_done * h
            summary["steps"] = n_done
            summary["wall_time_s"] = wall
            # the stepping loop alone (start-up, FMU loading and clean-up excluded)
            loop_wall = loop.loop_wall_time if loop is not None else 0.0
            summary["loop_wall_time_s"] = loop_wall
            summary["real_time_factor"] = (n_done * h / loop_wall) if loop_wall > 0 else None
            if loop is not None:
                summary.update(self._monitor_summary(loop.monitor))
            if csv_file is not None:
                csv_file.close()
            self._free_all()
            shutil.rmtree(tmp, ignore_errors=True)
            if summary["status"] != "running" or n_done:
                summary_path.write_text(json.dumps(summary, indent=1))
        return RunResult(summary, csv_path, summary_path)

    # --------------------------------------------------------------------------- set-up
    def _instantiate(self, extract, tmp):
        from fmpy.fmi1 import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        for comp in self.system.components:
            unzip = extract(str(comp.fmu_path), unzipdir=str(tmp / comp.name))
            md = _read_md(comp.fmu_path)
            messages = []

            def logger(env, instance_name, status, category, message, _m=messages):
                # the message is a printf format; our FMUs escape '%' as '%%' and pass no arguments
                label = ["ok", "warning", "discard", "error", "fatal", "pending"][status] if status < 6 else str(status)
                _m.append(f"[{label}] {message.decode('utf-8', 'replace').replace('%%', '%')}")

            inst = _Instance(comp, unzip, md, messages)
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(logger)
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            # (no fmpy.logging.addLoggerProxy: it keeps a process-global pointer to this logger, which
            # dangles once this run's callbacks are freed and crashes a later FMU's logging)
            inst.callbacks = callbacks
            self.instances[comp.name] = inst
            try:
                inst.fmu.instantiate(callbacks=callbacks, loggingOn=True)
            except Exception as exc:
                raise CoSimulationError(f"component {comp.name}: fmi2Instantiate failed: {exc}") from None
            inst.instantiated = True

    def _initialise(self, t0, t_stop):
        """FMI 2 start-up: setupExperiment, start values, enter initialisation, then exit in component order.

        After each FMU exits initialisation its connected outputs are passed to the FMUs still in
        initialisation mode, so the initial outputs travel downstream (track -> controller -> vehicle in the
        standard system) and every FMU starts from its sources' real initial values. (The components' order,
        not the Gauss-Seidel stepping order: that one may step a source after its consumers.)
        """
        for inst in self.instances.values():
            self._call(inst, "setupExperiment", t0, lambda: inst.fmu.setupExperiment(startTime=t0, stopTime=t_stop))
            for name, value in inst.comp.parameters.items():
                self._call(inst, f"set start value of {name}", t0, lambda n=name, v=value: _set_start_value(inst, n, v))
            self._call(inst, "fmi2EnterInitializationMode", t0, inst.fmu.enterInitializationMode)
        exchange = self._plan_exchange()
        order = [c.name for c in self.system.components]
        self._get_outputs(exchange, list(self.instances.values()))  # provisional values of everyone
        for inst in self.instances.values():
            self._set_inputs(exchange, inst)
        pending = [self.instances[n] for n in order]
        while pending:
            inst = pending.pop(0)
            self._call(inst, "fmi2ExitInitializationMode", t0, inst.fmu.exitInitializationMode)
            inst.initialized = True
            self._get_outputs(exchange, [inst])
            for other in pending:
                self._set_inputs(exchange, other)

    def _plan_exchange(self):
        """Per instance and type: output blocks of connected sources, input blocks with their sources."""
        plan = {"out": {}, "in": {}}
        outputs = {}
        for con in self.system.connections:
            src = self.instances[con.start_component]
            outputs.setdefault(src.name, {}).setdefault(src.vars[con.start_variable].type, [])
            lst = outputs[src.name][src.vars[con.start_variable].type]
            if con.start_variable not in lst:
                lst.append(con.start_variable)
        for name, by_type in outputs.items():
            inst = self.instances[name]
            plan["out"][name] = {t: (names, inst.block(names, t)) for t, names in by_type.items()}
        inputs = {}
        for con in self.system.connections:
            dst = self.instances[con.end_component]
            t = dst.vars[con.end_variable].type
            inputs.setdefault(dst.name, {}).setdefault(t, []).append(con)
        for name, by_type in inputs.items():
            inst = self.instances[name]
            plan["in"][name] = {}
            for t, cons in by_type.items():
                block = inst.block([c.end_variable for c in cons], t)
                routes = {}
                for j, c in enumerate(cons):
                    src_names, _ = plan["out"][c.start_component][t]
                    routes.setdefault(c.start_component, ([], []))
                    routes[c.start_component][0].append(j)
                    routes[c.start_component][1].append(src_names.index(c.start_variable))
                plan["in"][name][t] = (block, [(s, np.array(d), np.array(i)) for s, (d, i) in routes.items()])
        return plan

    def _plan_record(self):
        columns = []
        if self.record:
            for item in self.record:
                comp, _, var = item.partition(".")
                inst = self.instances.get(comp)
                if inst is None or var not in inst.vars:
                    raise SystemDescriptionError(f"record: unknown variable {item}")
                columns.append((comp, var, inst.vars[var].type))
        else:
            for inst in self.instances.values():  # the first-order-hold slopes are not results
                for v in inst.md.modelVariables:
                    if (v.causality == "output" and v.type in ("Real", "Integer")
                            and not v.name.startswith(SLOPE_PREFIX)):
                        columns.append((inst.name, v.name, v.type))
        blocks = {}
        for comp, var, t in columns:
            blocks.setdefault(comp, {}).setdefault(t, []).append(var)
        built = {c: {t: self.instances[c].block(names, t) for t, names in by_t.items()} for c, by_t in blocks.items()}
        index = {}
        for comp, by_t in blocks.items():
            for t, names in by_t.items():
                for k, n in enumerate(names):
                    index[(comp, n)] = (t, k)
        return {"columns": columns, "blocks": built, "index": index}

    def _monitored(self):
        """The monitored outputs as (component, variable): the given ones, or by default the vehicle's
        wheelset displacements, attack angles and joint-B states and the controller's modes, when present."""
        wanted = self.monitor
        if wanted is None:
            wanted = []
            if "vehicle" in self.instances:
                veh = self.instances["vehicle"].vars
                wanted += [f"vehicle.{n}" for n in veh if n.startswith(("lateral_displacement_w", "attack_angle_w",
                                                                        "jointB_state_L"))]
            if "controller" in self.instances:
                wanted += [f"controller.{n}" for n in self.instances["controller"].vars if n.startswith("mode_")]
        out = []
        for item in wanted:
            comp, _, var = item.partition(".")
            inst = self.instances.get(comp)
            if inst is not None and var in inst.vars and inst.vars[var].type in ("Real", "Integer", "Boolean"):
                out.append((comp, var))
        return out

    def _progress_bar(self, n_steps):
        if not self.progress:
            return None
        try:
            from tqdm import tqdm
        except ImportError:  # pragma: no cover
            return None
        return tqdm(total=n_steps, unit="step", desc="co-simulation", mininterval=0.5)

    # --------------------------------------------------------------------------- stepping
    def _call(self, inst, what, t, fn):
        from fmpy.fmi1 import FMICallException

        try:
            return fn()
        except FMICallException as exc:
            if getattr(exc, "status", None) == 4:
                inst.fatal = True
            said = " | ".join(inst.messages[-5:]) or "no message"
            raise CoSimulationError(f"component {inst.name} failed in {what} at t = {t:.6g} s "
                                    f"(FMI status {getattr(exc, 'status', '?')}): {said}") from None

    def _get_outputs(self, exchange, insts):
        for inst in insts:
            for t, (_, block) in exchange["out"].get(inst.name, {}).items():
                inst.get(block, t)

    def _set_inputs(self, exchange, inst):
        for t, (block, routes) in exchange["in"].get(inst.name, {}).items():
            for src, dst_idx, src_idx in routes:
                block.np[dst_idx] = exchange["out"][src][t][1].np[src_idx]
            inst.set(block, t)

    def _monitor_summary(self, monitor):
        mx = monitor.peaks()
        out = {"max_abs": mx, "mode_changes": [c for c in monitor.changes if ".mode_" in c["variable"]],
               "joint_b_changes": [c for c in monitor.changes if ".jointB_state_" in c["variable"]]}
        lat = [v for k, v in mx.items() if ".lateral_displacement_w" in k]
        att = [v for k, v in mx.items() if ".attack_angle_w" in k]
        if lat:
            out["max_abs_lateral_displacement_mm"] = 1e3 * max(lat)
        if att:
            out["max_abs_attack_angle_mrad"] = 1e3 * max(att)
        return out

    def _free_all(self):
        for inst in self.instances.values():
            if inst.fatal:
                continue  # pythonfmu has released the instance: touching it again crashes the host
            try:
                if inst.initialized:
                    inst.fmu.terminate()
            except Exception:
                pass
            try:
                if inst.instantiated:
                    inst.fmu.freeInstance()
            except Exception:
                pass
        self.instances = {}
