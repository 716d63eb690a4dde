"""The lean fixed-step loop of the co-simulation master (issue 9).

What one communication step costs is mostly FMI calls (each a Python call into a pythonfmu FMU, 4-5 us fixed),
so the loop makes as few as the system allows and nothing else per step:

- **Shared buffers.** Per FMI type there is one ctypes array for the whole system. Every connection owns a slot
  in it, laid out so that each consumer's inputs are contiguous (one fmi2Set* a consumer and type) and each
  producer's outputs come in as few contiguous runs as the layout allows (one fmi2Get* a run): an output lands
  directly in its consumers' input array, nothing is copied in Python.
- **Monitors inside the exchange blocks.** The monitored signals (peaks, mode changes) are read where they are
  exchanged anyway; those that are not get slots next to their producer's exchange run, so they ride on the
  same fmi2Get* call.
- **Raw function pointers.** The FMI functions are called through fmpy's ctypes function pointers with their
  status checked here, not through its wrappers.
- **No per-step numpy copies**: the peaks are kept with in-place ufuncs on views of the buffers, integer changes
  found by comparing the buffer's bytes.
- **Results at the output interval only**, one fmi2Get* per recorded component and type, formatted with one
  ``%`` of a prepared format (12 significant digits); the file is flushed every half second of wall time (and
  when closed).

The time of step n is t0 + n h, never summed. Jacobi: every FMU steps from the same inputs; Gauss-Seidel: in
the system's order, each FMU's outputs are fetched right after its step.
"""
from __future__ import annotations

import ctypes
import itertools
import math
import time as wallclock

import numpy as np

from bogie_core.errors import CoSimulationError

TYPES = ("Real", "Integer", "Boolean")
_FMI_FATAL = 4
_FMI_WARNING = 1
_MONITOR = object()  # the pseudo-consumer of monitored outputs that no FMU consumes


def _ctype(type_):
    from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real

    return {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean}[type_]


def _vr_array(inst, names):
    from fmpy.fmi2 import fmi2ValueReference

    return (fmi2ValueReference * len(names))(*[inst.vars[n].valueReference for n in names])


def fmi_failure(inst, what, t, status):
    """The CoSimulationError of a failed FMI call (marks the instance fatal on fmi2Fatal)."""
    if status == _FMI_FATAL:
        inst.fatal = True
    said = " | ".join(inst.messages[-5:]) or "no message"
    return CoSimulationError(f"component {inst.name} failed in {what} at t = {t:.6g} s (FMI status {status}): {said}")


def _runs(layout):
    """Number of contiguous producer runs of a layout (list of (producer, ...) entries)."""
    return sum(1 for _ in itertools.groupby(e[0] for e in layout))


def _layout(blocks, max_candidates=20000):
    """Order consumer blocks and the producers inside them so that producers' runs are fewest.

    ``blocks`` is a list of (consumer, {producer: [entries]}); returns the flat list of entries
    (producer, producer_variable, consumer, consumer_variable). Small systems are searched exhaustively.
    """
    sources = [dict(by_src) for _, by_src in blocks]

    def flat(selection):
        out = []
        for (consumer, order), by_src in selection:
            for src in order:
                out.extend(by_src[src])
        return out

    n_candidates = math.factorial(len(blocks)) * math.prod(math.factorial(len(b)) for _, b in blocks)
    if n_candidates > max_candidates:  # a large system: consumers and producers in the given order
        return flat([((consumer, tuple(by_src)), by_src) for consumer, by_src in blocks])
    choices = [[(consumer, order) for order in itertools.permutations(by_src)] for consumer, by_src in blocks]
    best, best_runs = None, None
    for perm in itertools.permutations(range(len(blocks))):
        for orders in itertools.product(*[choices[i] for i in perm]):
            layout = flat(list(zip(orders, [sources[i] for i in perm])))
            r = _runs(layout)
            if best_runs is None or r < best_runs:
                best, best_runs = layout, r
    return best if best is not None else []


class ExchangePlan:
    """The shared buffers and the FMI calls of one step.

    Parameters
    ----------
    instances : dict
        Component name -> master instance (``vars``, ``fmu``, ``messages``).
    connections : sequence
        The system's connections (start/end component and variable).
    monitored : list of (component, variable)
        Outputs whose peaks (Real) or changes (Integer, Boolean) are kept.
    """

    def __init__(self, instances, connections, monitored):
        self.instances = instances
        self.buffers, self.views, self.gets, self.sets = {}, {}, {}, {}
        self.positions = {}  # (type, component, variable) -> slot of that output in the buffer
        for type_ in TYPES:
            self._plan_type(type_, connections, monitored)

    def _plan_type(self, type_, connections, monitored):
        consumers = {}
        exchanged = set()
        for con in connections:
            src = self.instances[con.start_component]
            if src.vars[con.start_variable].type != type_:
                continue
            consumers.setdefault(con.end_component, {}).setdefault(con.start_component, []).append(
                (con.start_component, con.start_variable, con.end_component, con.end_variable))
            exchanged.add((con.start_component, con.start_variable))
        extra = {}
        for comp, var in monitored:
            if self.instances[comp].vars[var].type == type_ and (comp, var) not in exchanged:
                extra.setdefault(comp, []).append((comp, var, _MONITOR, None))
        blocks = [(c, by_src) for c, by_src in consumers.items()] + ([(_MONITOR, extra)] if extra else [])
        layout = _layout(blocks)
        ctype = _ctype(type_)
        n = len(layout)
        buf = (ctype * max(n, 1))()
        self.buffers[type_] = buf
        self.views[type_] = np.ctypeslib.as_array(buf)[:n]
        for k, (src, var, _, _) in enumerate(layout):
            self.positions.setdefault((type_, src, var), k)
        # one get per contiguous run of a producer, one set per consumer (its inputs are contiguous)
        self.gets[type_] = self._runs_calls(layout, buf, ctype, f"fmi2Get{type_}", component=0, variable=1)
        self.sets[type_] = self._runs_calls(layout, buf, ctype, f"fmi2Set{type_}", component=2, variable=3)

    def _runs_calls(self, layout, buf, ctype, function, component, variable):
        """{component: [(function pointer, vr array, n, value array over the buffer)]}, one call per contiguous
        run of ``layout`` entries of one component (entry fields ``component`` and ``variable``)."""
        calls, k, size = {}, 0, ctypes.sizeof(ctype)
        for comp, group in itertools.groupby(layout, key=lambda e: e[component]):
            group = list(group)
            if comp is not _MONITOR:
                inst = self.instances[comp]
                calls.setdefault(comp, []).append((inst.fmu._functions[function],
                                                   _vr_array(inst, [e[variable] for e in group]), len(group),
                                                   (ctype * len(group)).from_buffer(buf, k * size)))
            k += len(group)
        return calls

    def calls(self, component):
        """(gets, sets) of one component: lists of (function, vr array, n, value array, what)."""
        gets = [(*g, f"fmi2Get{t}") for t in TYPES for g in self.gets[t].get(component, ())]
        sets = [(*s, f"fmi2Set{t}") for t in TYPES for s in self.sets[t].get(component, ())]
        return gets, sets

    def fetch(self, component, t):
        """The fmi2Get* calls of ``component``: its exchanged (and monitored) outputs into the buffers."""
        self._run_calls(component, self.calls(component)[0], t)

    def send(self, component, t):
        """The fmi2Set* calls of ``component``: its connected inputs from the buffers."""
        self._run_calls(component, self.calls(component)[1], t)

    def _run_calls(self, component, calls, t):
        inst = self.instances[component]
        for fn, vr, n, values, what in calls:
            status = fn(inst.fmu.component, vr, n, values)
            if status > _FMI_WARNING:
                raise fmi_failure(inst, what, t, status)

    def n_calls(self):
        """FMI get and set calls of one step (without the fmi2DoStep calls)."""
        return sum(len(v) for t in TYPES for d in (self.gets[t], self.sets[t]) for v in d.values())


class Monitor:
    """Peaks of the monitored Real outputs and changes of the monitored Integer/Boolean ones, from the buffers."""

    def __init__(self, plan, monitored):
        real = [(plan.positions[("Real", c, v)], f"{c}.{v}") for c, v in monitored
                if ("Real", c, v) in plan.positions]
        real.sort()
        self.real_names = [name for _, name in real]
        # the monitored values gathered from the Real buffer in one call, with their peaks and peak times
        self._view = plan.views["Real"]
        self._positions = np.array([p for p, _ in real], dtype=np.intp)
        n = len(real)
        self.peak = np.zeros(n)
        self.peak_time = np.zeros(n)  # time [s] of each peak (its first occurrence; the start for a 0 output)
        self._values, self._rising = np.empty(n), np.empty(n, dtype=bool)
        self._discrete = []  # (type, buffer, view, [(position, name)])
        for type_ in ("Integer", "Boolean"):
            items = [(plan.positions[(type_, c, v)], f"{c}.{v}") for c, v in monitored
                     if (type_, c, v) in plan.positions]
            if items:
                buf = plan.buffers[type_]
                self._discrete.append([buf, None, plan.views[type_], sorted(items)])  # None: no sample yet
        self.changes = []
        self._first = True

    def update(self, t):
        """Fold the current buffer values in (t [s]: the time of the values)."""
        values, rising = self._values, self._rising
        self._view.take(self._positions, out=values)
        np.abs(values, out=values)
        np.greater(values, self.peak, out=rising)
        if self._first:
            self.peak_time[:] = t
            self._first = False
        if rising.any():  # a new peak: keep its value and time
            self.peak[rising] = values[rising]
            self.peak_time[rising] = t
        for entry in self._discrete:
            now = bytes(entry[0])
            if now != entry[1]:
                if entry[1] is None:  # the first sample (t0): the reference of the changes
                    entry[1] = now
                else:
                    self._record_changes(entry, now, t)

    def _record_changes(self, entry, now, t):
        buf, before, view, items = entry
        old = np.frombuffer(before, dtype=view.dtype)[:len(view)]
        for pos, name in items:
            if old[pos] != view[pos]:
                self.changes.append({"time_s": round(t, 9), "variable": name, "from": int(old[pos]),
                                     "to": int(view[pos])})
        entry[1] = now

    def peaks(self) -> dict:
        """{"component.variable": peak |value|} of the monitored Real outputs."""
        return dict(zip(self.real_names, self.peak.tolist()))

    def peak_times(self) -> dict:
        """{"component.variable": time [s] at which its peak |value| was first reached}."""
        return dict(zip(self.real_names, (round(t, 9) for t in self.peak_time.tolist())))


class Recorder:
    """Rows of every recorded output at the output interval, streamed to a CSV file.

    Reals are written with 12 significant digits (``%.12g``: a third of the cost of ``repr``), integers as
    integers; the file is flushed every :attr:`FLUSH_INTERVAL` of wall time and when it is closed.
    """

    FLUSH_INTERVAL = 0.5  # [s] of wall time between flushes

    def __init__(self, instances, columns, fh):
        by = {}
        for comp, var, type_ in columns:
            by.setdefault((comp, type_), []).append(var)
        self._blocks = []
        header = ["time"]
        formats = ["%.12g"]
        for (comp, type_), names in by.items():
            inst = instances[comp]
            ctype = _ctype(type_)
            values = (ctype * len(names))()
            fn = inst.fmu._functions[f"fmi2Get{type_}"]
            self._blocks.append((inst, fn, _vr_array(inst, names), len(names), values, f"fmi2Get{type_}"))
            header += [f"{comp}.{n}" for n in names]
            formats += ["%.12g" if type_ == "Real" else "%d"] * len(names)
        self.columns = header
        self._format = ",".join(formats) + "\n"
        self._fh = fh
        fh.write(",".join(header) + "\n")
        self._flushed = wallclock.perf_counter()

    def write(self, t):
        row = [t]
        for inst, fn, vr, n, values, what in self._blocks:
            status = fn(inst.fmu.component, vr, n, values)
            if status > _FMI_WARNING:
                raise fmi_failure(inst, what, t, status)
            row += values[:]  # a slice of a ctypes array is one C-level copy; iterating it costs ~0.1 us a value
        self._fh.write(self._format % tuple(row))
        now = wallclock.perf_counter()
        if now - self._flushed > self.FLUSH_INTERVAL:
            self._fh.flush()
            self._flushed = now


class SteppingLoop:
    """The fixed-step loop over initialised instances.

    Parameters
    ----------
    instances : dict
        Component name -> master instance.
    order : list of str
        Component names in the system's order (the Gauss-Seidel order).
    algorithm : {"jacobi", "gauss-seidel"}
    connections, monitored : see :class:`ExchangePlan`.

    Attributes
    ----------
    n_done : int
        Steps completed (kept when a step fails).
    loop_wall_time : float
        Wall time of the stepping itself [s].
    """

    def __init__(self, instances, order, algorithm, connections, monitored):
        self.instances = instances
        self.order = list(order)
        self.algorithm = algorithm
        self.plan = ExchangePlan(instances, connections, monitored)
        self.monitor = Monitor(self.plan, monitored)
        self.n_done = 0
        self.loop_wall_time = 0.0

    def fetch_all(self, t):
        """Every exchanged and monitored output now (after initialisation), into the buffers."""
        for name in self.order:
            self.plan.fetch(name, t)

    def run(self, t0, h, n_steps, recorder=None, every=1, progress=None):
        """Steps 1..n_steps from t0 with step h [s]; a row to ``recorder`` every ``every`` steps and at the end.

        ``progress`` is called with the steps done every 100 steps.
        """
        # per component, in order: (instance, component pointer, fmi2DoStep, gets, sets)
        steps = []
        for name in self.order:
            inst = self.instances[name]
            gets, sets = self.plan.calls(name)
            steps.append((inst, inst.fmu.component, inst.fmu._functions["fmi2DoStep"], gets, sets))
        jacobi = self.algorithm == "jacobi"
        monitor_update = self.monitor.update
        started = wallclock.perf_counter()
        try:
            for n in range(self.n_done, n_steps):
                t = t0 + n * h
                if jacobi:
                    for inst, c, _, _, sets in steps:
                        for fn, vr, k, values, what in sets:
                            status = fn(c, vr, k, values)
                            if status > _FMI_WARNING:
                                raise fmi_failure(inst, what, t, status)
                    for inst, c, do_step, _, _ in steps:
                        status = do_step(c, t, h, 1)
                        if status > _FMI_WARNING:
                            raise fmi_failure(inst, "fmi2DoStep", t, status)
                    for inst, c, _, gets, _ in steps:
                        for fn, vr, k, values, what in gets:
                            status = fn(c, vr, k, values)
                            if status > _FMI_WARNING:
                                raise fmi_failure(inst, what, t, status)
                else:
                    for inst, c, do_step, gets, sets in steps:
                        for fn, vr, k, values, what in sets:
                            status = fn(c, vr, k, values)
                            if status > _FMI_WARNING:
                                raise fmi_failure(inst, what, t, status)
                        status = do_step(c, t, h, 1)
                        if status > _FMI_WARNING:
                            raise fmi_failure(inst, "fmi2DoStep", t, status)
                        for fn, vr, k, values, what in gets:
                            status = fn(c, vr, k, values)
                            if status > _FMI_WARNING:
                                raise fmi_failure(inst, what, t, status)
                done = n + 1
                self.n_done = done
                t_new = t0 + done * h
                monitor_update(t_new)
                if recorder is not None and (done % every == 0 or done == n_steps):
                    recorder.write(t_new)
                if progress is not None and done % 100 == 0:
                    progress(done)
        finally:
            self.loop_wall_time += wallclock.perf_counter() - started
        return self.n_done
