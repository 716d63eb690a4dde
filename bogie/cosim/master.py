"""The fixed-step co-simulation master on fmpy.

The master knows FMI and variable names only: the FMUs through their
modelDescription.xml, the system through :mod:`bogie.cosim.system` (whose one
check, :func:`~bogie.cosim.system.check_system`, runs before anything starts:
every FMU against its interface contract, every parameter and connection). It
never imports the physics; what a run of the standard system reports (maxima in
mm and mrad, mode changes) is the scenario layer's
(:func:`bogie.cosim.scenarios.run_system`), passed in as ``monitor`` and
``summarise``.

- FMI 2 start-up: instantiate, setupExperiment, start values, enter and exit
  initialisation, first exchange of the connected outputs.
- Fixed step, time t_n = t0 + n*h (never summed); Jacobi (every FMU steps from
  the same inputs) or Gauss-Seidel (in the system's order, each FMU sees the
  outputs its predecessors have just produced).
- Only connected signals (and the monitored ones, riding on the same calls)
  cross the FMI boundary every step, through shared ctypes buffers (the step
  loop is :mod:`bogie.cosim.stepping`); everything else is recorded at the
  output interval, streamed to CSV as the run goes, so a failed run keeps what
  it computed.
- Every failure names the component, the time and the FMU's own message, and
  every instance is terminated and freed on the way out (an instance that hit
  fmi2Fatal is left alone: pythonfmu has already torn it down).
"""
from __future__ import annotations

import json
import shutil
import tempfile
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

from bogie.cosim.stepping import ExchangePlan, Recorder, SteppingLoop, fmi_failure
from bogie.cosim.system import check_system, model_description
from bogie_core.errors import CoSimulationError, SystemDescriptionError
from bogie_core.names import SLOPE_PREFIX

__all__ = ["Master", "RunResult", "check_system", "CoSimulationError"]


# ------------------------------------------------------------------------------------- runtime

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
    """Fixed-step master over a :class:`bogie.cosim.system.SystemDescription`.

    Parameters
    ----------
    system : SystemDescription
    out_dir : path
        Where ``results.csv`` and ``summary.json`` go.
    output_interval : float
        Recording interval [s]; rounded to a whole number of steps.
    record : list of "component.variable", optional
        Variables recorded in the CSV; default every Real/Integer output but the first-order-hold slopes
        (:data:`bogie_core.names.SLOPE_PREFIX`).
    monitor : list of "component.variable", optional
        Fetched every step: the summary gets ``max_abs`` (the largest absolute value of each monitored Real) and
        ``changes`` (time, variable, from, to of each monitored Integer).
    summarise : callable, optional
        ``summarise(summary) -> dict`` of further summary entries (also after a failed run), merged into the
        summary before it is written.
    progress : bool
        Show a progress bar.
    """

    system: object
    out_dir: Path
    output_interval: float = 0.05
    record: list | None = None
    monitor: list | None = None
    summarise: Optional[Callable] = None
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
            columns = self._record_columns()
            order = list(getattr(sysd, "order", None) or [c.name for c in sysd.components])
            loop = SteppingLoop(self.instances, order, sysd.algorithm, sysd.connections, self._monitored())
            csv_file = open(csv_path, "w", newline="")
            recorder = Recorder(self.instances, columns, csv_file)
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
                summary.update({"max_abs": loop.monitor.peaks(), "changes": loop.monitor.changes})
            if self.summarise is not None:
                summary.update(self.summarise(summary))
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
            md = model_description(comp.fmu_path)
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
        plan = ExchangePlan(self.instances, self.system.connections, [])  # the connected signals only
        names = [c.name for c in self.system.components]
        for name in names:  # provisional values of everyone
            plan.fetch(name, t0)
        for name in names:
            plan.send(name, t0)
        pending = list(names)
        while pending:
            inst = self.instances[pending.pop(0)]
            self._call(inst, "fmi2ExitInitializationMode", t0, inst.fmu.exitInitializationMode)
            inst.initialized = True
            plan.fetch(inst.name, t0)
            for other in pending:
                plan.send(other, t0)

    def _record_columns(self):
        """The recorded outputs as (component, variable, type): the given ones, or every Real and Integer
        output but the first-order-hold slopes (rates for the hold, not results)."""
        columns = []
        if self.record:
            for item in self.record:
                comp, _, var = item.partition(".")
                inst = self.instances.get(comp)
                if inst is None or var not in inst.vars:
                    raise SystemDescriptionError(f"record: unknown variable {item}")
                columns.append((comp, var, inst.vars[var].type))
        else:
            for inst in self.instances.values():
                for v in inst.md.modelVariables:
                    if (v.causality == "output" and v.type in ("Real", "Integer")
                            and not v.name.startswith(SLOPE_PREFIX)):
                        columns.append((inst.name, v.name, v.type))
        return columns

    def _monitored(self):
        """The monitored outputs as (component, variable), those of ``monitor`` that the system has."""
        out = []
        for item in self.monitor or []:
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
            raise fmi_failure(inst, what, t, getattr(exc, "status", "?")) from None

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
