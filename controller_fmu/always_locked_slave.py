"""FMU ``ControllerAlwaysLocked``: conventional vehicle, joint B always commanded locked (a lever that starts
free gets the restoring force until the vehicle locks it).

The step function is :func:`controller_fmu.controllers.always_locked`; the FMU plumbing is
:class:`controller_fmu.slave_base.ControllerSlave` (build:
``bogie.cosim.build.build_fmu("ControllerAlwaysLocked", dest)``).
"""
from controller_fmu.controllers import ALWAYS_LOCKED
from controller_fmu.slave_base import ControllerSlave


class ControllerAlwaysLocked(ControllerSlave):
    controller = ALWAYS_LOCKED
