"""Shared Fmi2Slave logic of the four controller FMUs (needs pythonfmu; imported only by the slave scripts).

Each slave script (``*_slave.py`` in this package) is a few lines: a subclass of
:class:`ControllerSlave` that names its :class:`~controller_fmu.controllers.Controller`.
pythonfmu 0.7.0 picks the FMU's model class as the one non-abstract Fmi2Slave
subclass with the longest MRO among the script module's members, so the
scripts import this *module* (``from controller_fmu import slave_base``), not
the base class itself: the script's namespace then holds exactly one class.

What the base class does (pythonfmu facts in ``bogie_core.slave_kit``):

* registers the CONTROLLER contract and then the controller's extra parameters
  (value references in that order), all backed by one value store;
* ``__init__`` is cheap (it runs at build time, and on every instantiate/reset):
  it builds the default parameters and writes the initial outputs, which become
  the start values in modelDescription.xml;
* ``exit_initialization_mode`` reads the parameters (fixed: set them before or
  during initialization), validates them and publishes the initial outputs;
* ``do_step`` delegates to the controller's step function. It returns False
  (fmi2Discard, with an error logged) on invalid parameters, on a rejected
  non-finite input (until a finite value is set again), on invalid inputs and on
  any exception -- never letting one escape (that would be fmi2Fatal);
* the four FMU-state hooks save and restore every variable value and the
  controller state (dwell timers, decisions, pending trailing-bogie switches),
  serialised as JSON (floats round-trip exactly);
* it works around a reference-counting bug of pythonfmu 0.7.0 that otherwise
  crashes the host on the second ``fmi2Instantiate`` of the same FMU in one
  process (see :func:`_keep_script_globals_alive`).
"""
from __future__ import annotations

import json
import sys

from pythonfmu import Fmi2Slave

from bogie_core.contracts import CONTROLLER
from bogie_core.slave_kit import (
    ContractValues,
    guard_library_exit,
    install_vectorised_access,
    log_error,
    log_info,
    register_contract,
)
from controller_fmu.controllers import BOGIES, INPUT_NAMES, Controller

__all__ = ["ControllerSlave", "STATE_FORMAT"]

STATE_FORMAT = "controller_fmu-state-1"
_MODE_NAMES = {0: "conventional", 1: "perfect steering", 2: "restoring"}


_SCRIPT_GLOBALS_REFS = []


def _keep_script_globals_alive(globals_dict):
    """Compensate pythonfmu 0.7.0's over-release of the slave script's module ``__dict__``.

    On every ``fmi2Instantiate`` the C++ ``findClass()`` of pythonfmu 0.7.0 imports the
    script module, takes its ``__dict__`` with ``PyModule_GetDict`` (a *borrowed*
    reference), re-executes the script source with that dict as globals (to list its
    classes), and then calls ``Py_DECREF`` on the dict. Each instantiation so drops
    one reference the module still needs; once the count reaches zero the module's
    namespace is freed while in use, and the next instantiation fails
    (``[ctor] findClass 'Objects/dictobject.c:1778: bad argument to internal
    function'``, then a segfault). Scripts whose class defines methods are not hit in
    practice: findClass also leaks the class it re-created (through an unreleased
    MRO list), and that class's methods keep more references to the dict through
    their ``__globals__`` than are released (measured: +9 per instantiation for the
    prototype Oscillator). Our slave scripts define no functions, so nothing
    offset the release and the second instantiation crashed.

    The re-execution runs the script's ``class`` statement, hence
    ``ControllerSlave.__init_subclass__``, which calls this with the globals of the
    frame executing the class statement -- exactly the dict about to be released --
    and keeps one extra reference to it. The cost is one list slot per
    instantiation.
    """
    _SCRIPT_GLOBALS_REFS.append(globals_dict)


class ControllerSlave(Fmi2Slave):
    """Base class of the controller FMUs; a subclass sets ``controller`` (a Controller)."""

    controller: Controller = None
    author = "perfect-steering-bogie"

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        # the frame running the class statement (the script's module code; ABCMeta.__new__ is in between)
        frame = sys._getframe(1)
        while frame is not None and frame.f_globals.get("__name__") != cls.__module__:
            frame = frame.f_back
        if frame is not None:
            _keep_script_globals_alive(frame.f_globals)
        del frame
        if cls.controller is not None and "description" not in cls.__dict__:
            cls.description = cls.controller.description

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        guard_library_exit(self)  # pythonfmu 0.7.0 exit crash (slave_support)
        ctrl = type(self).controller
        if ctrl is None:  # only a concrete subclass is an FMU
            raise TypeError(f"{type(self).__name__} must set the class attribute 'controller'")
        self._ctrl = ctrl
        self._store = ContractValues(CONTROLLER + ctrl.extra_parameters)
        register_contract(self, CONTROLLER, self._store)
        register_contract(self, ctrl.extra_parameters, self._store)
        install_vectorised_access(self, self._store)
        # the setters stay this class's methods (they turn a failed set into a refused step) around the fast ones
        self._fast_set_real, self._fast_set_integer = self.__dict__.pop("set_real"), self.__dict__.pop("set_integer")
        self._params = None
        self._state = None
        self._config_error = None  # permanent: every do_step is refused
        self._refuse_next = False  # a set call failed: the next do_step is refused
        self._configure(log=False)

    # ----------------------------------------------------------------------------- helpers
    def _inputs(self) -> dict:
        values = self._store.values
        return {n: values[n] for n in INPUT_NAMES}

    def _publish(self, outputs: dict):
        self._store.values.update(outputs)  # in place: the getters hold this dict

    def _configure(self, log: bool):
        """Parameters from the store, initial state, initial outputs; never raises."""
        try:
            self._params = self._ctrl.make_params(self._store.values)
            self._state = self._ctrl.initial_state(self._params)
            self._config_error = None
        except Exception as exc:  # noqa: BLE001 -- ParameterError or worse
            self._params = self._state = None
            self._config_error = f"invalid parameters: {exc}"
            if log:
                log_error(self, f"{type(self).__name__}: {self._config_error}")
            return
        try:
            self._publish(self._ctrl.outputs(self._params, self._state, self._inputs()))
        except Exception as exc:  # noqa: BLE001 -- invalid initial inputs: the first do_step reports them
            if log:
                log_error(self, f"{type(self).__name__}: initial outputs not computed: {exc}")

    # --------------------------------------------------------------------------- lifecycle
    def exit_initialization_mode(self):
        try:
            self._log_rejected()
            self._configure(log=True)
            if self._config_error is None:
                log_info(self, f"{type(self).__name__}: parameters {self._params}")
        except Exception as exc:  # noqa: BLE001
            self._config_error = f"initialization failed: {exc!r}"
            log_error(self, self._config_error)

    def _log_rejected(self):
        for message in self._store.rejected:
            log_error(self, message)
        self._store.rejected.clear()

    def set_real(self, vrs, values):
        try:
            self._fast_set_real(vrs, values)
        except Exception as exc:  # noqa: BLE001 -- e.g. an unknown value reference: refuse the next step
            self._store.rejected.append(f"fmi2SetReal failed: {exc!r}")
            self._refuse_next = True

    def set_integer(self, vrs, values):
        try:
            self._fast_set_integer(vrs, values)
        except Exception as exc:  # noqa: BLE001
            self._store.rejected.append(f"fmi2SetInteger failed: {exc!r}")
            self._refuse_next = True

    def do_step(self, current_time, step_size):
        try:
            self._log_rejected()
            if self._config_error is not None:
                log_error(self, f"t={current_time}: step refused: {self._config_error}")
                return False
            if self._refuse_next:
                self._refuse_next = False
                log_error(self, f"t={current_time}: step refused after a failed set call")
                return False
            if self._store.bad:
                log_error(self, f"t={current_time}: step refused, non-finite values {self._store.bad}")
                return False
            new_state, outputs = self._ctrl.step(self._params, self._state, self._inputs(), current_time,
                                                 step_size)
            values = self._store.values
            for b in BOGIES:
                old, new = values[f"mode_{b}"], outputs[f"mode_{b}"]
                if old != new:
                    log_info(self, f"t={current_time + step_size}: bogie {b} mode {_MODE_NAMES.get(old, old)} -> "
                                   f"{_MODE_NAMES.get(new, new)}")
            self._state = new_state
            self._publish(outputs)
            return True
        except Exception as exc:  # noqa: BLE001 -- never escape: that is fmi2Fatal
            log_error(self, f"t={current_time}: step refused: {exc}")
            return False

    # ------------------------------------------------------------------------ FMU state hooks
    def _get_fmu_state(self):
        return {
            "format": STATE_FORMAT,
            "model": type(self).__name__,
            "values": dict(self._store.values),
            "bad": dict(self._store.bad),
            "state": None if self._state is None else self._ctrl.state_to_dict(self._state),
            "config_error": self._config_error,
        }

    def _set_fmu_state(self, state):
        try:
            if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
                raise ValueError(f"not a {STATE_FORMAT} FMU state: {str(state)[:200]}")
            if state.get("model") != type(self).__name__:
                raise ValueError(f"FMU state of {state.get('model')!r}, not {type(self).__name__!r}")
            values = state["values"]
            if set(values) != set(self._store.values):
                raise ValueError("FMU state variables do not match this FMU's")
            ctrl_state = None if state["state"] is None else self._ctrl.state_from_dict(state["state"])
            params = None
            config_error = state["config_error"]
            if config_error is None:
                params = self._ctrl.make_params(values)
        except Exception as exc:  # noqa: BLE001 -- never escape: refuse every later step instead
            self._config_error = f"FMU state not restored: {exc}"
            log_error(self, f"{type(self).__name__}: {self._config_error}")
            return
        self._store.values.update(values)
        self._store.bad.clear()
        self._store.bad.update(state["bad"])
        self._store.rejected.clear()
        self._state, self._params, self._config_error = ctrl_state, params, config_error

    @staticmethod
    def _fmu_state_to_bytes(state):
        return json.dumps(state).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data):
        try:
            return json.loads(bytes(data).decode("utf-8"))
        except Exception as exc:  # noqa: BLE001 -- _set_fmu_state reports it
            return {"format": "invalid", "error": repr(exc)}
