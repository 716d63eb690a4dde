"""FMU ``ControllerAlwaysLocked``: conventional vehicle, joint B always commanded locked.

A lever that starts free gets the restoring force until the vehicle locks it.

A thin pythonfmu 0.7.0 slave: the logic is in :mod:`controller_fmu.slave_base`,
the step function is :func:`controller_fmu.controllers.always_locked`. Build it with
``bogie.cosim.build.build_fmu("ControllerAlwaysLocked", dest)``.

The script imports ``slave_base`` as a module (not the base class), so this is the
only Fmi2Slave class in its namespace: pythonfmu picks the model class as the
deepest Fmi2Slave subclass among the script's members.
"""
from controller_fmu import slave_base as _slave_base
from controller_fmu.controllers import ALWAYS_LOCKED as _CONTROLLER


class ControllerAlwaysLocked(_slave_base.ControllerSlave):
    """Controller FMU: always locked (the contract's parameters only)."""

    controller = _CONTROLLER
