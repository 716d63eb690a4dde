"""Report units: the one place where SI values become km/h, mm, mrad, mg and kN (and back).

Every library function of :mod:`bogie.analysis` takes and returns SI (m/s, m, rad, m/s^2). These factors
are used only at the report edge: the command line's tables and JSON, the results' ``to_dict`` report
forms and the sweep's table columns (``*_kmh``, ``*_mm``, ``*_mrad``, ``*_mg``).
"""
from __future__ import annotations

#: One km/h in m/s.
KMH = 1.0 / 3.6
#: One millimetre in m.
MM = 1e-3
#: One milliradian in rad.
MRAD = 1e-3
#: One milli-g in m/s^2 (standard gravity 9.80665 m/s^2 / 1000).
MG = 9.80665e-3
#: One kilonewton in N.
KN = 1e3


def to_kmh(speed):
    """Speed [m/s] -> [km/h] (None stays None)."""
    return None if speed is None else speed / KMH


def to_kmh_rounded(speed, digits: int = 3):
    """Speed [m/s] -> [km/h], rounded to ``digits`` decimals as the reports print it (None stays None)."""
    return None if speed is None else round(float(speed) / KMH, digits)
