"""FMU ``ControllerAlwaysFree``: perfect-steering vehicle, joint B always commanded free.

The step function is :func:`controller_fmu.controllers.always_free`; the FMU plumbing is
:class:`controller_fmu.slave_base.ControllerSlave` (build:
``bogie.cosim.build.build_fmu("ControllerAlwaysFree", dest)``).
"""
from controller_fmu.controllers import ALWAYS_FREE
from controller_fmu.slave_base import ControllerSlave


class ControllerAlwaysFree(ControllerSlave):
    controller = ALWAYS_FREE
