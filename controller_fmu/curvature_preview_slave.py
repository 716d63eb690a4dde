"""FMU ``ControllerCurvaturePreview``: map/preview controller on the track curvature ahead (hysteresis on
|curvature_preview| with a dwell distance; the trailing bogie repeats the leading bogie's switches
bogie_spacing / speed later).

The step function is :func:`controller_fmu.controllers.curvature_preview`; the FMU plumbing is
:class:`controller_fmu.slave_base.ControllerSlave` (build:
``bogie.cosim.build.build_fmu("ControllerCurvaturePreview", dest)``).
"""
from controller_fmu.controllers import CURVATURE_PREVIEW
from controller_fmu.slave_base import ControllerSlave


class ControllerCurvaturePreview(ControllerSlave):
    controller = CURVATURE_PREVIEW
