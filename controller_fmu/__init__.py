"""Reconfigurable-mechanism controllers of the co-simulation (Li, thesis, Sec. 7.1).

- :mod:`controller_fmu.controllers` -- the controllers as pure step functions with explicit state
  (no pythonfmu): ``curve_detection``, ``always_locked``, ``always_free``, ``curvature_preview``;
- :mod:`controller_fmu.slave_base` -- the shared pythonfmu ``Fmi2Slave`` base class;
- ``*_slave.py`` -- the four FMU slave scripts (see ``bogie.cosim.build.FMU_SOURCES``).

This package is shipped inside each controller FMU; importing it does not import pythonfmu.
"""
