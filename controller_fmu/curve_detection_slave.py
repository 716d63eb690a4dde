"""FMU ``ControllerCurveDetection``: curve detection from the bogie-carbody relative yaw.

Hysteresis (unlock/relock thresholds) and a dwell time, per bogie (Li, thesis, Sec. 7.1.3).

A thin pythonfmu 0.7.0 slave: the logic is in :mod:`controller_fmu.slave_base`,
the step function is :func:`controller_fmu.controllers.curve_detection`. Build it with
``bogie.cosim.build.build_fmu("ControllerCurveDetection", dest)``.

The script imports ``slave_base`` as a module (not the base class), so this is the
only Fmi2Slave class in its namespace: pythonfmu picks the model class as the
deepest Fmi2Slave subclass among the script's members.
"""
from controller_fmu import slave_base as _slave_base
from controller_fmu.controllers import CURVE_DETECTION as _CONTROLLER


class ControllerCurveDetection(_slave_base.ControllerSlave):
    """Controller FMU: curve detection (parameters unlock_yaw, relock_yaw, dwell_time beyond the contract)."""

    controller = _CONTROLLER
