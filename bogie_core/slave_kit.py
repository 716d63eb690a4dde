"""Helpers shared by the Fmi2Slave classes (imported only inside FMUs: needs pythonfmu).

pythonfmu 0.7.0 facts handled here (see the README's FMI notes):

- outputs need ``initial=exact`` (no InitialUnknowns otherwise), parameters an
  explicit variability, Integer/Boolean outputs ``discrete``; there is no unit
  attribute, so the unit goes into the description;
- any exception escaping a callback is fmi2Fatal and leaves the instance
  unusable, so setters never raise: a non-finite input is rejected, logged,
  and the next ``do_step`` returns False (fmi2Discard, the only failure status
  a pythonfmu slave can give);
- log messages are printf formats: ``%`` must be escaped.
"""
from __future__ import annotations

import math

from pythonfmu import (
    Boolean,
    Fmi2Causality,
    Fmi2Initial,
    Fmi2Variability,
    Integer,
    Real,
    String,
)
from pythonfmu.enums import Fmi2Status

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
_CAST = {"Real": float, "Integer": int, "Boolean": bool, "String": str}


class ContractValues:
    """Values of one FMU's contract variables, with input validation.

    Attributes
    ----------
    values : dict
        Current value of every variable by name.
    rejected : list of str
        Messages about rejected (non-finite) inputs since the last step.
    bad : dict
        Real variables whose last set value was rejected, with that value (cleared by the next finite one).
    """

    def __init__(self, interface):
        self.values = {}
        for v in interface:
            if v.causality in ("parameter", "input"):
                self.values[v.name] = _CAST[v.type](v.start) if v.start is not None else _CAST[v.type]()
            else:
                self.values[v.name] = _CAST[v.type]()
        self.rejected = []
        self.bad = {}

    def setter(self, var):
        name, values = var.name, self.values
        if var.type != "Real":
            cast = _CAST[var.type]

            def set_value(value):
                values[name] = cast(value)

            return set_value
        bad, rejected = self.bad, self.rejected

        def set_real(value):
            if math.isfinite(value):
                values[name] = float(value)
                if bad:
                    bad.pop(name, None)
            else:
                rejected.append(f"rejected non-finite value {value!r} for input {name}")
                bad[name] = float(value)

        return set_real

    def getter(self, var):
        name = var.name
        values = self.values
        return lambda: values[name]


def register_contract(slave, interface, store: ContractValues):
    """Register every variable of ``interface`` on ``slave``, bound to ``store``."""
    for v in interface:
        kwargs = {"description": v.full_description, "getter": store.getter(v)}
        if v.causality == "parameter":
            kwargs.update(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                          setter=store.setter(v))
        elif v.causality == "input":
            kwargs.update(causality=Fmi2Causality.input, setter=store.setter(v),
                          variability=Fmi2Variability.continuous if v.type == "Real" else Fmi2Variability.discrete)
        else:
            kwargs.update(causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                          variability=Fmi2Variability.continuous if v.type == "Real" else Fmi2Variability.discrete)
        slave.register_variable(_TYPES[v.type](v.name, **kwargs))


def log_error(slave, message: str):
    """Log at error level (the FMI logger treats the message as a printf format)."""
    slave.log(message.replace("%", "%%"), Fmi2Status.error)


def log_info(slave, message: str):
    slave.log(message.replace("%", "%%"), Fmi2Status.ok)


_SCRIPT_NAMESPACES = []


def keep_script_namespace_alive(namespace: dict):
    """Work around a pythonfmu 0.7.0 reference-count bug; call ``keep_script_namespace_alive(globals())``.

    On every fmi2Instantiate pythonfmu's C++ ``findClass`` re-executes the slave script and then releases one
    reference to the script's module namespace that it never took. Once the FMU's instances are freed the
    namespace can be deallocated while still in use, and a later instantiation in the same process crashes
    (seen: a segmentation fault after a few runs of the same FMU). Keeping one extra reference per execution
    balances the count; the cost is one list slot per instantiation.
    """
    _SCRIPT_NAMESPACES.append(namespace)



_LIBRARIES_TO_RELEASE = {}  # resolved library path -> ctypes handle of an FMU library this process instantiated


def guard_library_exit(slave):
    """Work around a pythonfmu 0.7.0 crash at process exit (Linux); call it from the slave's ``__init__``.

    The FMU library keeps its Python state in a static ``std::shared_ptr``. At process exit the C++ static
    destructors run first and release it, then the library's ``__attribute__((destructor))``
    (``finalizePythonInterpreter``) assigns ``nullptr`` to the already destroyed pointer and releases its
    freed control block a second time (valgrind: "invalid read of size 4 ... 8 bytes inside a block of size
    128 free'd"). Depending on the heap that is harmless or aborts the host ("corrupted double-linked list")
    after all its work is done. The library is never unloaded before exit (its GNU-unique symbols make
    ``dlclose`` a no-op), so every host process that instantiated it is exposed, whichever importer it uses.

    When the interpreter belongs to the host (a Python program: fmpy, ecospy, libcosimpy...), this registers
    the library once and, at interpreter exit (``atexit``, while everything is still alive), calls the
    library's exported ``finalizePythonInterpreter`` itself: the state is released once and the pointer is
    null, so both exit-time destructors find nothing to do. pythonfmu's state only starts and stops an
    interpreter of its own, which a Python host does not need. In a host that is not a Python program
    (pythonfmu started the interpreter; ``sys.orig_argv`` is empty) nothing is done: there the release must
    stay with the library. Nothing is done at build time (no library beside the resources) or off Linux.
    """
    import sys

    if not sys.platform.startswith("linux") or not getattr(slave, "resources", None):
        return
    if not getattr(sys, "orig_argv", None):  # interpreter started by pythonfmu itself
        return
    from pathlib import Path

    model_identifier = getattr(slave, "modelName", None) or type(slave).__name__
    library = Path(slave.resources).parent / "binaries" / "linux64" / f"{model_identifier}.so"
    try:
        key = str(library.resolve(strict=True))
    except OSError:
        return
    if key in _LIBRARIES_TO_RELEASE:
        return
    try:
        import atexit
        import ctypes

        handle = ctypes.CDLL(key)  # the library the host loaded: same handle, same statics
        handle.finalizePythonInterpreter.restype = None
        handle.finalizePythonInterpreter.argtypes = []
    except (OSError, AttributeError):  # another pythonfmu build: leave it alone
        return
    if not _LIBRARIES_TO_RELEASE:
        atexit.register(_release_pythonfmu_states)
    _LIBRARIES_TO_RELEASE[key] = handle


def _release_pythonfmu_states():
    for handle in _LIBRARIES_TO_RELEASE.values():
        handle.finalizePythonInterpreter()
    _LIBRARIES_TO_RELEASE.clear()
