"""FMU ``ControllerCurvaturePreview``: map/preview controller on the track curvature ahead.

Hysteresis on |curvature_preview| with a dwell distance; the trailing bogie repeats the
leading bogie's switches bogie_spacing / speed later.

A thin pythonfmu 0.7.0 slave: the logic is in :mod:`controller_fmu.slave_base`,
the step function is :func:`controller_fmu.controllers.curvature_preview`. Build it with
``bogie.cosim.build.build_fmu("ControllerCurvaturePreview", dest)``.

The script imports ``slave_base`` as a module (not the base class), so this is the
only Fmi2Slave class in its namespace: pythonfmu picks the model class as the
deepest Fmi2Slave subclass among the script's members.
"""
from controller_fmu import slave_base as _slave_base
from controller_fmu.controllers import CURVATURE_PREVIEW as _CONTROLLER


class ControllerCurvaturePreview(_slave_base.ControllerSlave):
    """Controller FMU: curvature preview.

    Parameters beyond the contract: unlock_curvature, relock_curvature, dwell_distance, speed, bogie_spacing.
    """

    controller = _CONTROLLER
