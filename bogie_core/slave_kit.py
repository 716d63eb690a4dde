"""The one kit of the Fmi2Slave classes (imported only inside FMUs: the only core module that needs pythonfmu).

A slave subclasses :class:`ContractSlave`, names its contract (``interface``) and writes its physics in four
hooks; everything FMI is here, once:

- **values**: every variable's value in one list indexed by value reference (the registration order of the
  contract); ``get_real``/``set_real`` and the Integer, Boolean and String pairs override pythonfmu's
  per-variable path with one list slice (contiguous value references) or one ``operator.itemgetter`` per
  distinct request, cached;
- **input rejection**: a non-finite Real is never stored; the message names the variable and every step is
  refused while one is held; a set call with a wrong type or an unknown value reference refuses the next step;
  the physics' own range checks (a :class:`~bogie_core.errors.ParameterError` raised by
  :meth:`ContractSlave.step`, naming every culprit) refuse that step only;
- **failure latch**: a set-up failure or an unexpected error in a step is kept (:meth:`ContractSlave.fail`):
  the Real outputs become NaN and every later ``do_step`` returns False with the message logged;
- **one state format**: ``{"format", "model", "values", "bad", "failure", "physics"}`` serialised as JSON
  (floats round-trip exactly; numpy arrays as base64); a corrupt or foreign serialised state is refused with
  an error message, never raised inside pythonfmu;
- **the pythonfmu 0.7.0 work-around** for the script namespace's reference count
  (:meth:`ContractSlave.__init_subclass__`). (Its double release of the library's static state at process exit
  is patched out of the binary at build time, ``bogie.cosim.fmu_binary``, which makes the exit clean in every
  host; no slave-side exit guard is needed.)

pythonfmu 0.7.0 facts handled here: parameters need an explicit variability, Integer/Boolean outputs
``discrete``; pythonfmu registers outputs ``initial=exact`` with a start and has no unit attribute (the unit also
goes into the description): the build rewrites its modelDescription.xml from the contract (outputs
``initial="calculated"`` with InitialUnknowns, units, dependencies, DefaultExperiment:
``bogie.cosim.model_description``); an
exception escaping a callback is fmi2Fatal and leaves the instance unusable, so no callback raises; a failure
can only be reported as fmi2Discard (``do_step`` returning False); log messages are printf formats (``%`` is
escaped); ``__init__`` runs at build time and on every fmi2Instantiate/fmi2Reset, so it stays cheap.
"""
from __future__ import annotations

import base64
import json
import math
import sys
from operator import itemgetter

from pythonfmu import (
    Boolean,
    Fmi2Causality,
    Fmi2Initial,
    Fmi2Slave,
    Fmi2Variability,
    Integer,
    Real,
    String,
)
from pythonfmu.enums import Fmi2Status

from bogie_core.errors import BogieError, ParameterError

__all__ = ["ContractSlave", "Slot", "keep_namespace_alive"]

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
_CAST = {"Real": float, "Integer": int, "Boolean": bool, "String": str}


class Slot:
    """Fixed positions in a value list: a slice when the value references are contiguous, else an itemgetter.

    Parameters
    ----------
    vrs : sequence of int
        Value references (indices into the slave's value list).
    """

    __slots__ = ("vrs", "n", "_slice", "_getter", "fixed")

    def __init__(self, vrs):
        self.vrs = tuple(vrs)
        self.n = len(self.vrs)
        self.fixed = ()  # names of the parameters among them (fixed after initialisation)
        first = self.vrs[0] if self.vrs else 0
        if self.vrs == tuple(range(first, first + self.n)):
            self._slice, self._getter = slice(first, first + self.n), None
        else:
            self._slice, self._getter = None, itemgetter(*self.vrs)

    def read(self, values: list) -> list:
        """The values at these positions, as a new list."""
        if self._slice is not None:
            return values[self._slice]
        return list(self._getter(values))

    def write(self, values: list, new) -> None:
        """Store ``new`` (one value per position, already checked) at these positions."""
        if self._slice is not None:
            values[self._slice] = new
        else:
            for vr, x in zip(self.vrs, new):
                values[vr] = x


class ContractSlave(Fmi2Slave):
    """Base of every slave: the contract's variables backed by one value list, and the FMI plumbing.

    A subclass sets the class attributes ``interface`` (a tuple of :class:`bogie_core.contracts.Variable`) and
    ``state_format`` (the label of its serialised state), and overrides the hooks it needs:

    - :meth:`setup` (at fmi2ExitInitializationMode: read the parameters, build the physics, publish the
      initial outputs; a raised error latches the failure),
    - :meth:`step` (one communication step: read the inputs, advance, publish the outputs),
    - :meth:`physics_state` / :meth:`restore_physics_state` (what the values do not hold, JSON-able).

    Attributes
    ----------
    values : list
        Every variable's current value, indexed by value reference (never rebound).
    vr : dict
        Value reference by variable name.
    failure : str or None
        The latched failure (every step is refused while it is set).
    start_time, stop_time : float, float or None
        From fmi2SetupExperiment [s].
    """

    interface: tuple = ()
    state_format = "bogie_core-state-1"
    author = "perfect-steering-bogie project"

    # ----------------------------------------------------------------- pythonfmu 0.7.0 work-around
    def __init_subclass__(cls, **kwargs):
        """Keep one extra reference to the namespace of the script that runs this class statement.

        On every fmi2Instantiate pythonfmu 0.7.0's C++ ``findClass`` imports the slave script, takes its
        ``__dict__`` with ``PyModule_GetDict`` (a *borrowed* reference), re-executes the script with that dict
        as globals (to list its classes) and then ``Py_DECREF``\\ s it: one reference the module still needs is
        dropped per instantiation, the namespace is eventually freed while in use, and a later instantiation
        crashes (``findClass 'Objects/dictobject.c:1778: bad argument to internal function'``, then a
        segfault). The re-execution runs the script's ``class`` statement, hence this hook, with the globals
        about to be released: one reference kept per execution balances the count (cost: one list slot per
        instantiation).
        """
        super().__init_subclass__(**kwargs)
        frame = sys._getframe(1)  # the class statement's frame (ABCMeta.__new__ sits in between)
        while frame is not None and frame.f_globals.get("__name__") != cls.__module__:
            frame = frame.f_back
        if frame is not None:
            keep_namespace_alive(frame.f_globals)
        del frame

    # ------------------------------------------------------------------------------- set-up
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        interface = type(self).interface
        self.values = [(_CAST[v.type](v.start) if v.start is not None else _CAST[v.type]())
                       if v.causality in ("parameter", "input") else _CAST[v.type]() for v in interface]
        self.vr = {v.name: k for k, v in enumerate(interface)}
        self._variables = interface
        self._real_outputs = Slot([k for k, v in enumerate(interface) if v.causality == "output" and v.type == "Real"])
        self.rejected = []   # problems of set calls since the last step: the next step is refused
        self.bad = {}        # value reference -> rejected non-finite value: steps refused until replaced
        self.failure = None
        # the FMI phase: "instantiated" (parameters settable), "initialised" (after fmi2ExitInitializationMode:
        # parameters are fixed), "terminated" (after fmi2Terminate: no more steps)
        self.phase = "instantiated"
        self.start_time, self.stop_time = 0.0, None
        self._stale = False  # the lazy outputs need a refresh before they are read
        self._lazy = frozenset()
        self._reads = {t: {} for t in _TYPES}
        self._writes = {t: {} for t in _TYPES}
        values = self.values
        for k, v in enumerate(interface):
            kw = {"description": v.full_description, "getter": (lambda k=k: values[k])}
            if v.causality == "parameter":
                kw.update(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
            elif v.causality == "input":
                kw.update(causality=Fmi2Causality.input,
                          variability=Fmi2Variability.continuous if v.type == "Real" else Fmi2Variability.discrete)
            else:
                kw.update(causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                          variability=Fmi2Variability.continuous if v.type == "Real" else Fmi2Variability.discrete)
            self.register_variable(_TYPES[v.type](v.name, **kw))

    def slot(self, names) -> Slot:
        """A :class:`Slot` over the named variables (build it once, use it every step)."""
        return Slot([self.vr[n] for n in names])

    def value(self, name):
        """The current value of one variable by name."""
        return self.values[self.vr[name]]

    def parameters(self) -> dict:
        """Every parameter's current value by name."""
        return {v.name: self.values[k] for k, v in enumerate(self._variables) if v.causality == "parameter"}

    def lazy_outputs(self, names):
        """Declare outputs computed only when read (:meth:`refresh` fills them; :meth:`mark_stale` after a step)."""
        self._lazy = frozenset(self.vr[n] for n in names)
        for cache in self._reads.values():
            cache.clear()

    def mark_stale(self):
        """The lazy outputs no longer hold the current state: refresh them before they are next read."""
        self._stale = True

    # -------------------------------------------------------------------------------- hooks
    def preview(self):
        """Provisional outputs at fmi2EnterInitializationMode (default: none)."""

    def setup(self):
        """Read the parameters, build the physics and publish the initial outputs (default: nothing)."""

    def step(self, current_time: float, step_size: float):
        """Advance one communication step and publish the outputs (default: nothing)."""

    def refresh(self):
        """Fill the lazy outputs (see :meth:`lazy_outputs`)."""

    def physics_state(self):
        """What evolves beyond the variable values, JSON-able (numpy arrays allowed); default None."""
        return None

    def restore_physics_state(self, state):
        """Inverse of :meth:`physics_state` (the values, parameters included, are already restored)."""

    # ------------------------------------------------------------------------- logging, failure
    def log_error(self, message: str):
        """Log at error level (the FMI logger treats the message as a printf format)."""
        self.log(message.replace("%", "%%"), Fmi2Status.error)

    def log_info(self, message: str):
        self.log(message.replace("%", "%%"), Fmi2Status.ok)

    def fail(self, message: str):
        """Latch a failure: log it, set the Real outputs to NaN (for masters that ignore fmi2Discard) and
        refuse every later step."""
        self.failure = message
        self._stale = False
        self._real_outputs.write(self.values, [math.nan] * self._real_outputs.n)
        self.log_error(f"{self.instance_name}: {message}")

    # ----------------------------------------------------------------------------- lifecycle
    def setup_experiment(self, start_time, stop_time, tolerance):
        self.start_time = float(start_time)
        self.stop_time = None if stop_time is None else float(stop_time)

    def enter_initialization_mode(self):
        try:
            self.preview()
        except Exception as exc:  # never escape a callback (fmi2Fatal)
            self.log_error(f"{self.instance_name}: provisional outputs not computed: {exc}")

    def exit_initialization_mode(self):
        # pythonfmu 0.7.0 ignores the return value (fmi2OK unless Python raises, which is fmi2Fatal): a failure
        # is reported through the log, NaN outputs and refused steps instead
        self.phase = "initialised"
        bad_parameters = [vr for vr in self.bad if self._variables[vr].causality == "parameter"]
        if bad_parameters:
            self.fail("invalid parameters: " + "; ".join(
                f"rejected non-finite value {self.bad[vr]!r} for parameter {self._variables[vr].name}"
                for vr in bad_parameters))
            return
        try:
            self.setup()
            self.failure = None
        except ParameterError as exc:
            self.fail("invalid parameters: " + "; ".join(exc.problems))
        except BogieError as exc:  # e.g. an unknown preset or parameter name: our message
            self.fail(f"invalid parameters: {exc}")
        except Exception as exc:
            self.fail(f"initialisation failed: {exc!r}")

    def terminate(self):
        self.phase = "terminated"

    def do_step(self, current_time, step_size):
        if self.phase != "initialised":  # FMI 2.0: fmi2DoStep only in step mode
            self.log_error(f"{self.instance_name}: t={current_time:g} s: step refused: fmi2DoStep "
                           + ("after fmi2Terminate" if self.phase == "terminated"
                              else "before fmi2ExitInitializationMode"))
            return False
        if self.failure is not None:
            self.log_error(f"{self.instance_name}: t={current_time:g} s: step refused: {self.failure}")
            return False
        if self.rejected or self.bad:
            self.log_error(f"{self.instance_name}: t={current_time:g} s: step refused: "
                           + "; ".join(self._take_rejected()))
            return False
        try:
            self.step(current_time, step_size)
            return True
        except ParameterError as exc:  # the physics named bad inputs: this step only
            self.log_error(f"{self.instance_name}: t={current_time:g} s: step refused: {exc}")
            return False
        except Exception as exc:  # never escape (fmi2Fatal): latched
            self.fail(f"t={current_time:g} s: {exc}")
            return False

    def _take_rejected(self) -> list:
        """The problems of the set calls since the last step (cleared) or, if none, the values still held."""
        out = list(dict.fromkeys(self.rejected)) or [
            f"{self._variables[vr].causality} {self._variables[vr].name} holds the rejected value {x!r} until a "
            "finite one is set" for vr, x in self.bad.items()]
        self.rejected.clear()
        return out

    # ------------------------------------------------------------------- vectorised get / set
    def _reader(self, vrs, type_):
        key = tuple(vrs)
        entry = self._reads[type_].get(key)
        if entry is None:
            for vr in key:
                v = self._variables[vr] if 0 <= vr < len(self._variables) else None
                if v is None or v.type != type_:
                    raise TypeError(f"value reference {vr} is not a {type_} variable of {type(self).__name__}")
            entry = self._reads[type_][key] = (Slot(key), bool(self._lazy.intersection(key)))
        if entry[1] and self._stale:
            self._stale = False
            self.refresh()
        return entry[0]

    def get_real(self, vrs):
        return self._reader(vrs, "Real").read(self.values)

    def get_integer(self, vrs):
        return [int(x) for x in self._reader(vrs, "Integer").read(self.values)]

    def get_boolean(self, vrs):
        return [bool(x) for x in self._reader(vrs, "Boolean").read(self.values)]

    def get_string(self, vrs):
        return [str(x) for x in self._reader(vrs, "String").read(self.values)]

    def _writer(self, vrs, type_, n_values):
        """The Slot to store a set call in, or None (the call is rejected and named)."""
        key = tuple(vrs)
        slot = self._writes[type_].get(key)
        if slot is not None and slot.n == n_values:
            if self.phase != "instantiated" and slot.fixed:
                return self._refuse_fixed(type_, slot)
            return slot
        problems = []
        if len(key) != n_values:
            problems.append(f"{len(key)} value references but {n_values} values")
        for vr in key:
            v = self._variables[vr] if isinstance(vr, int) and 0 <= vr < len(self._variables) else None
            if v is None:
                problems.append(f"unknown value reference {vr!r}")
            elif v.type != type_ or v.causality not in ("parameter", "input"):
                problems.append(f"{v.name} (value reference {vr}) is a {v.type} {v.causality}, not a {type_} "
                                f"input or parameter")
        if problems:
            self.rejected.append(f"fmi2Set{type_} failed: TypeError: " + "; ".join(problems))
            return None
        slot = self._writes[type_][key] = Slot(key)
        slot.fixed = tuple(self._variables[vr].name for vr in key if self._variables[vr].causality == "parameter")
        if self.phase != "instantiated" and slot.fixed:
            return self._refuse_fixed(type_, slot)
        return slot

    def _refuse_fixed(self, type_, slot):
        """A set call of a parameter after initialisation: refused (the value is not stored, so it never reads
        back other than what the dynamics use) and every later step refused with the message (issue 10, item 10;
        the parameters are fixed: fmi2Reset and a new initialisation change them)."""
        message = (f"fmi2Set{type_} of parameter(s) {', '.join(slot.fixed)} after initialisation refused: the "
                   "parameters are fixed (variability 'fixed'); fmi2Reset and initialise again to change them")
        self.fail(message)  # logged there
        return None

    def set_real(self, vrs, values):
        slot = self._writer(vrs, "Real", len(values))
        if slot is None:
            return
        try:
            total = sum(values)
            finite = total - total == 0.0  # NaN or inf anywhere makes the sum non-finite
        except TypeError:
            finite = False
        if finite and not self.bad:
            slot.write(self.values, values)
            return
        for vr, x in zip(slot.vrs, values):  # slow path: one by one, naming every rejected value
            try:
                ok = math.isfinite(x)
            except TypeError:
                self.rejected.append(f"rejected value {x!r} for {self._variables[vr].causality} "
                                     f"{self._variables[vr].name}: not a number")
                continue
            if ok:
                self.values[vr] = float(x)
                self.bad.pop(vr, None)
            else:
                self.rejected.append(f"rejected non-finite value {x!r} for {self._variables[vr].causality} "
                                     f"{self._variables[vr].name}")
                self.bad[vr] = float(x)

    def _set_cast(self, type_, vrs, values):
        slot = self._writer(vrs, type_, len(values))
        if slot is not None:
            try:
                slot.write(self.values, [_CAST[type_](x) for x in values])
            except (TypeError, ValueError) as exc:
                self.rejected.append(f"fmi2Set{type_} failed: {exc!r}")

    def set_integer(self, vrs, values):
        self._set_cast("Integer", vrs, values)

    def set_boolean(self, vrs, values):
        self._set_cast("Boolean", vrs, values)

    def set_string(self, vrs, values):
        self._set_cast("String", vrs, values)

    # ------------------------------------------------------------------------------- FMU state
    def _get_fmu_state(self):
        if self._stale:  # make every output current before saving
            self._stale = False
            self.refresh()
        return {"format": self.state_format, "model": type(self).__name__, "values": list(self.values),
                "bad": {str(vr): x for vr, x in self.bad.items()}, "failure": self.failure,
                "start_time": self.start_time, "stop_time": self.stop_time, "physics": self.physics_state()}

    def _set_fmu_state(self, state):
        try:
            if not isinstance(state, dict) or state.get("format") != self.state_format:
                raise ValueError(f"not a {self.state_format} FMU state: {str(state)[:200]}")
            if state.get("model") != type(self).__name__:
                raise ValueError(f"FMU state of {state.get('model')!r}, not {type(self).__name__!r}")
            values = state["values"]
            if not isinstance(values, list) or len(values) != len(self.values):
                raise ValueError("FMU state variables do not match this FMU's")
            bad = {int(vr): float(x) for vr, x in state["bad"].items()}
            self.values[:] = values
            self.bad.clear()
            self.bad.update(bad)
            self.rejected.clear()
            self.start_time, self.stop_time = float(state["start_time"]), state["stop_time"]
            self.failure = state["failure"]
            self.restore_physics_state(state["physics"])
            self._stale = False  # the saved outputs were current
        except Exception as exc:  # never escape: refuse every later step instead
            self.fail(f"FMU state not restored: {exc}")

    @staticmethod
    def _fmu_state_to_bytes(state):
        return json.dumps(state, default=_encode_array).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data):
        try:
            return json.loads(bytes(data).decode("utf-8"), object_hook=_decode_array)
        except Exception as exc:  # noqa: BLE001 -- _set_fmu_state refuses it with this message
            return {"format": "invalid", "error": repr(exc)}


def _encode_array(obj):
    import numpy as np

    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        return {"__ndarray__": base64.b64encode(a.tobytes()).decode(), "dtype": str(a.dtype), "shape": a.shape}
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _decode_array(d):
    if "__ndarray__" in d:
        import numpy as np

        return np.frombuffer(base64.b64decode(d["__ndarray__"]), dtype=d["dtype"]).reshape(d["shape"]).copy()
    return d


_SCRIPT_NAMESPACES = []


def keep_namespace_alive(namespace: dict) -> None:
    """Keep one extra reference to the namespace of a module pythonfmu 0.7.0 re-executes on every
    fmi2Instantiate (see :meth:`ContractSlave.__init_subclass__`): the slave script, or the entry module the
    build puts in front of it (``bogie.cosim.model_description.entry_module``), which calls this itself."""
    _SCRIPT_NAMESPACES.append(namespace)
