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
import os
import shutil
import tempfile
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

from bogie.cosim.stepping import ExchangePlan, Recorder, SteppingLoop, fmi_failure
from bogie.cosim.system import check_system, model_description
from bogie_core.errors import CoSimulationError, ParameterError, SystemDescriptionError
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


def write_atomically(path, text: str):
    """Write ``text`` to ``path`` through a temporary file in the same folder renamed over it: a reader sees
    the old file or the whole new one, never a half-written one."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.part")
    try:
        with open(tmp, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise


def out_dir_problems(out_dir, overwrite: bool) -> list:
    """Why ``out_dir`` cannot take a run's results (empty when it can): an existing file, or an existing
    non-empty folder without ``overwrite``. Touches nothing."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        return [f"output folder {out_dir} is an existing file, not a folder"]
    if not overwrite and out_dir.is_dir() and any(out_dir.iterdir()):
        return [f"output folder {out_dir} is not empty (an earlier run's results?): choose another folder, "
                "empty it, or give --overwrite to replace its results"]
    return []


def prepare_out_dir(out_dir, overwrite: bool, files=("results.csv", "summary.json")):
    """Make ``out_dir`` ready for a run's results without losing an earlier run silently (issue 10, item 1).

    Raises
    ------
    ParameterError
        ``out_dir`` is an existing file, or an existing non-empty folder and ``overwrite`` is False.
    """
    out_dir = Path(out_dir)
    problems = out_dir_problems(out_dir, overwrite)
    if problems:
        raise ParameterError(problems)
    if out_dir.is_dir():
        for name in files:  # the earlier run's files: none may pass for this run's
            try:
                (out_dir / name).unlink()
            except FileNotFoundError:
                pass
    out_dir.mkdir(parents=True, exist_ok=True)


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
        Fetched every step: the summary gets ``max_abs`` (the largest absolute value of each monitored Real),
        ``max_abs_time_s`` (the time [s] it was first reached) and ``changes`` (time, variable, from, to of
        each monitored Integer).
    summarise : callable, optional
        ``summarise(summary) -> dict`` of further summary entries (also after a failed run), merged into the
        summary before it is written.
    progress : bool
        Show a progress bar.
    overwrite : bool
        False: an existing non-empty ``out_dir`` is refused (:class:`~bogie_core.errors.ParameterError`) after
        the system check and before anything is written. True: the files of an earlier run there
        (``results.csv``, ``summary.json`` and ``outputs``) are removed first, so none of them is mistaken for
        this run's.
    outputs : tuple of str
        Further files a run writes into ``out_dir`` afterwards (the plots), removed with ``overwrite``.

    Notes
    -----
    ``summary.json`` is written atomically (a temporary file renamed over it) and its ``status`` says what
    happened: ``completed``, ``failed`` (with ``error``) or ``interrupted`` (Ctrl-C or SIGTERM, with
    ``signal``). On every way out, a failing write (a full disk) included, the instances are terminated and
    freed, the temporary folder is removed and the summary is written; the first error is then raised.
    """

    system: object
    out_dir: Path
    output_interval: float = 0.05
    record: list | None = None
    monitor: list | None = None
    summarise: Optional[Callable] = None
    progress: bool = True
    overwrite: bool = True
    outputs: tuple = ()
    instances: dict = field(default_factory=dict, init=False)
    #: the signal that interrupted the run ("SIGINT", "SIGTERM"), None while none did
    interrupted_by: Optional[str] = field(default=None, init=False)
    _deferring: bool = field(default=False, init=False, repr=False)

    def run(self) -> RunResult:
        """Check, initialise and co-simulate; always terminates and frees every instance."""
        problems = check_system(self.system)
        if problems:
            raise SystemDescriptionError(problems, "system check failed")
        from fmpy import extract

        out_dir = Path(self.out_dir)
        csv_path = out_dir / "results.csv"
        summary_path = out_dir / "summary.json"
        prepare_out_dir(out_dir, self.overwrite, ("results.csv", "summary.json", *self.outputs))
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
        restore = self._catch_signals()
        try:
            self._instantiate(extract, tmp)
            self._initialise(t0, t0 + n_steps * h)
            columns = self._record_columns()
            order = list(sysd.evaluation_order)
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
            if self.interrupted_by is not None:  # the interrupt hit inside an FMU call, which reported it as
                summary["status"] = "interrupted"  # an error ("KeyboardInterrupt()"): it is an interrupt
                summary["signal"] = self.interrupted_by
                raise KeyboardInterrupt(self.interrupted_by) from None
            summary["status"] = "failed"
            summary["error"] = str(exc)
            raise
        except KeyboardInterrupt:
            summary["status"] = "interrupted"
            summary["signal"] = self.interrupted_by or "SIGINT"
            raise
        except OSError as exc:  # writing the results (a full disk)
            summary["status"] = "failed"
            summary["error"] = f"writing the results: {exc}"
            raise
        finally:
            self._deferring = True  # a second signal during the clean-up is recorded, not raised into it
            try:
                self._finish(summary, loop, h, started, csv_file, tmp, summary_path)
            finally:
                self._deferring = False
                restore()
        return RunResult(summary, csv_path, summary_path)

    def _finish(self, summary, loop, h, started, csv_file, tmp, summary_path):
        """The clean-up of every way out of :meth:`run`: each step runs even when an earlier one raises (a full
        disk failing the CSV's close); the first such error is raised at the end (when no other is on its way)."""
        errors = []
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
            summary.update({"max_abs": loop.monitor.peaks(), "max_abs_time_s": loop.monitor.peak_times(),
                            "changes": loop.monitor.changes})
        if self.summarise is not None:
            summary.update(self.summarise(summary))
        if csv_file is not None:
            try:
                csv_file.close()
            except OSError as exc:
                errors.append(exc)
                if summary["status"] in ("running", "completed"):
                    summary["status"] = "failed"
                summary.setdefault("error", f"writing {Path(summary_path).parent / 'results.csv'}: {exc}")
        self._free_all()
        shutil.rmtree(tmp, ignore_errors=True)
        if summary["status"] != "running" or n_done:
            try:
                write_atomically(summary_path, json.dumps(summary, indent=1))
            except OSError as exc:
                errors.append(exc)
        if errors:
            import sys

            if sys.exc_info()[0] is None:  # no other error on its way out
                raise errors[0]

    def _catch_signals(self):
        """Record SIGINT and SIGTERM (then raise KeyboardInterrupt as Python does for SIGINT) for the run's
        length; returns the function restoring the previous handlers. Only in the main thread."""
        import signal
        import threading

        if threading.current_thread() is not threading.main_thread():
            return lambda: None

        def handler(signum, frame):
            self.interrupted_by = self.interrupted_by or signal.Signals(signum).name
            if not self._deferring:
                raise KeyboardInterrupt(self.interrupted_by)

        previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}

        def restore():
            for s, h in previous.items():
                signal.signal(s, h)
        return restore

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
