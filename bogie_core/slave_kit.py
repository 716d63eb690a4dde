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
import operator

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


def _all_finite(vals) -> bool:
    try:
        return math.isfinite(math.fsum(vals))
    except OverflowError:  # finite values whose partial sums overflow: checked one by one
        return False


def install_vectorised_access(slave, store: ContractValues, needs_refresh=None):
    """Replace pythonfmu's per-variable get/set of Real, Integer and Boolean values by vectorised ones.

    pythonfmu 0.7.0 answers every fmi2Get*/fmi2Set* with one Python call ``get_real(vrs)`` /
    ``set_real(vrs, values)`` that calls one getter or setter a variable (0.3-0.4 us each). These read and write
    ``store.values`` for all the requested value references at once through a cached ``operator.itemgetter``
    (0.05-0.08 us a variable); the checks stay: a non-finite Real is rejected exactly as by
    :meth:`ContractValues.setter` (the whole call then goes value by value), and a read of a variable for which
    ``needs_refresh(name)`` is true first runs ``store.refresh`` (lazily computed outputs, when the store has
    one). Call it after :func:`register_contract`; every variable of ``slave`` must be backed by ``store``.
    """
    names = {vr: var.name for vr, var in slave.vars.items()}
    types = {vr: type(var).__name__ for vr, var in slave.vars.items()}
    setters = {vr: var.setter for vr, var in slave.vars.items()}
    values = store.values
    get_cache, set_cache = {}, {}

    def plan_get(vrs, type_name):
        for vr in vrs:
            if types.get(vr) != type_name:
                raise TypeError(f"Variable with valueReference={vr} is not of type {type_name}!")
        keys = [names[vr] for vr in vrs]
        fetch = operator.itemgetter(*keys) if len(keys) > 1 else (lambda d, _k=keys[0]: (d[_k],))
        refresh = needs_refresh is not None and any(needs_refresh(k) for k in keys)
        return fetch, refresh

    def make_get(type_name):
        def get(vrs):
            key = (type_name, tuple(vrs))
            entry = get_cache.get(key)
            if entry is None:
                if not vrs:
                    return []
                entry = get_cache[key] = plan_get(vrs, type_name)
            fetch, refresh = entry
            if refresh and getattr(store, "refresh", None) is not None:
                run, store.refresh = store.refresh, None
                run()
            return list(fetch(values))

        return get

    def make_set(type_name, cast):
        def set_(vrs, vals):
            key = (type_name, tuple(vrs))
            keys = set_cache.get(key)
            if keys is None:
                for vr in vrs:
                    if types.get(vr) != type_name:
                        raise TypeError(f"Variable with valueReference={vr} is not of type {type_name}!")
                keys = set_cache[key] = tuple(names[vr] for vr in vrs)
            if type_name == "Real":
                if _all_finite(vals):
                    values.update(zip(keys, vals))
                    if store.bad:
                        for k in keys:
                            store.bad.pop(k, None)
                    return
                for vr, v in zip(vrs, vals):  # a non-finite value among them: one by one, rejected as usual
                    setters[vr](v)
                return
            values.update(zip(keys, map(cast, vals)))

        return set_

    slave.get_real, slave.set_real = make_get("Real"), make_set("Real", float)
    slave.get_integer, slave.set_integer = make_get("Integer"), make_set("Integer", int)
    slave.get_boolean, slave.set_boolean = make_get("Boolean"), make_set("Boolean", bool)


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
