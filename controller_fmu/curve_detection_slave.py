"""FMU ``ControllerCurveDetection``: curve detection from the bogie-carbody relative yaw with hysteresis and a
dwell time, per bogie (Li, thesis, Sec. 7.1.3).

The step function is :func:`controller_fmu.controllers.curve_detection`; the FMU plumbing is
:class:`controller_fmu.slave_base.ControllerSlave` (build:
``bogie.cosim.build.build_fmu("ControllerCurveDetection", dest)``).
"""
from controller_fmu.controllers import CURVE_DETECTION
from controller_fmu.slave_base import ControllerSlave


class ControllerCurveDetection(ControllerSlave):
    controller = CURVE_DETECTION
