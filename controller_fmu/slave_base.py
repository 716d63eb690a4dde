"""The Fmi2Slave of the four controller FMUs: a controller's step function over the CONTROLLER contract.

Each slave script (``*_slave.py`` here) is a subclass naming its :class:`~controller_fmu.controllers.Controller`;
the contract's variables are registered first, then the controller's extra parameters (value references in
that order). ``__init__`` (cheap: build time and every instantiate/reset) publishes the initial outputs of the
default parameters, which become the output start values in modelDescription.xml; ``setup`` (at
fmi2ExitInitializationMode) validates the parameters. An invalid input refuses that step only, with its name
(the controller's :func:`~controller_fmu.controllers.check_inputs`). Everything FMI is in
:mod:`bogie_core.slave_kit`.
"""
from __future__ import annotations

from bogie_core.contracts import CONTROLLER
from bogie_core.errors import ParameterError
from bogie_core.slave_kit import ContractSlave
from controller_fmu.controllers import BOGIES, INPUT_NAMES, OUTPUT_NAMES, Controller

__all__ = ["ControllerSlave"]

_MODE_NAMES = {0: "conventional", 1: "perfect steering", 2: "restoring"}


class ControllerSlave(ContractSlave):
    """Base class of the controller FMUs; a subclass sets ``controller`` (a Controller)."""

    controller: Controller = None
    state_format = "controller_fmu-state-1"

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.controller is not None:
            cls.interface = CONTROLLER + cls.controller.extra_parameters
            cls.description = cls.__dict__.get("description", cls.controller.description)

    def __init__(self, **kwargs):
        if type(self).controller is None:  # only a concrete subclass is an FMU
            raise TypeError(f"{type(self).__name__} must set the class attribute 'controller'")
        super().__init__(**kwargs)
        self.inputs, self.outputs = self.slot(INPUT_NAMES), self.slot(OUTPUT_NAMES)
        self.params = self.state = None
        try:
            self._configure()
        except ParameterError:  # reported at fmi2ExitInitializationMode if still invalid then
            pass

    def _configure(self):
        self.params = self.controller.make_params(self.parameters())
        self.state = self.controller.initial_state(self.params)
        try:
            self._publish(self.controller.outputs(self.params, self.state, self._inputs()))
        except ParameterError as exc:  # invalid initial inputs: the first do_step reports them
            self.log_error(f"{type(self).__name__}: initial outputs not computed: {exc}")

    def _inputs(self) -> dict:
        return dict(zip(INPUT_NAMES, self.inputs.read(self.values)))

    def _publish(self, outputs: dict):
        self.outputs.write(self.values, [outputs[n] for n in OUTPUT_NAMES])

    def setup(self):
        self.params = self.state = None
        self._configure()
        self.log_info(f"{type(self).__name__}: parameters {self.params}")

    def step(self, current_time, step_size):
        new_state, outputs = self.controller.step(self.params, self.state, self._inputs(), current_time, step_size)
        for b in BOGIES:
            old, new = self.value(f"mode_{b}"), outputs[f"mode_{b}"]
            if old != new:
                self.log_info(f"t={current_time + step_size}: bogie {b} mode {_MODE_NAMES.get(old, old)} -> "
                              f"{_MODE_NAMES.get(new, new)}")
        self.state = new_state
        self._publish(outputs)

    def physics_state(self):
        return None if self.state is None else self.controller.state_to_dict(self.state)

    def restore_physics_state(self, state):
        self.state = None if state is None else self.controller.state_from_dict(state)
        self.params = self.controller.make_params(self.parameters()) if self.failure is None else None
