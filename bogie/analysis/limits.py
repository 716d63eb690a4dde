"""Plausibility limits of the analysis inputs and options: the one place both the CLI and the study files check.

The analyses are linear, small-angle models (Li, thesis, Ch. 2): lever, attack and yaw angles are taken
as their own sines and tangents, and the creep forces are linear in the creepages. Inputs far outside the
range where that holds give numbers without meaning (a lever angle of 7.5 rad on R = 1 m), and grid sizes
far beyond any study exhaust the memory (``--n-freq 1e8``). Both are refused before anything runs, with
the limit and its reason named. The values are SI (a radius in m, a step in m) except the options whose
name carries a unit (``*_kmh``).

:data:`LIMITS` maps a name to a :class:`Limit`; :func:`limit_problems` returns every violated limit of a
set of values at once (as the validators do); :data:`MAX_GRID_POINTS` bounds every generated grid.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

#: Largest number of points of one generated grid (speed scan, frequencies, transition distances):
#: beyond it a single analysis needs gigabytes (--n-freq 1e8 asks for ~30 GB of transfer functions).
MAX_GRID_POINTS = 100_000


@dataclass(frozen=True)
class Limit:
    """A plausibility range of one input: ``low <= |value| <= high`` (``magnitude``) or ``low <= value <= high``.

    Attributes
    ----------
    name, unit : str
    low, high : float
        Inclusive bounds (``-inf``/``inf`` for none).
    magnitude : bool
        Bound ``|value|`` (a signed radius: + = left-hand).
    reason : str
        Why the bound exists (printed with the refusal).
    """

    name: str
    unit: str
    low: float
    high: float
    reason: str
    magnitude: bool = False

    def problem(self, value, label: str | None = None) -> str | None:
        """None when ``value`` is within the limit, else one message naming it."""
        label = label or self.name
        try:
            v = float(value)
        except (TypeError, ValueError):
            return f"{label} must be a number, got {value!r}"
        if not math.isfinite(v):
            return f"{label} must be finite, got {value!r}"
        x = abs(v) if self.magnitude else v
        if self.low <= x <= self.high:
            return None
        what = f"|{label}|" if self.magnitude else label
        rng = (f">= {self.low:g}" if self.high == math.inf else f"<= {self.high:g}" if self.low == -math.inf
               else f"within {self.low:g} .. {self.high:g}")
        unit = f" {self.unit}" if self.unit and self.unit != "-" else ""
        return f"{what} = {v:g}{unit} is outside the plausible range: {what} must be {rng}{unit} ({self.reason})"


_SMALL_ANGLE = "the small-angle linear model (Li, thesis, Ch. 2) holds only there"

#: The plausibility limits, by input/option name (CLI options map onto these names).
LIMITS = {lim.name: lim for lim in [
    Limit("conicity", "-", 1e-4, 1.0,
          "equivalent conicity of real wheel/rail pairs is 0.01-0.6; the linear rolling-radius difference "
          "2*lambda*y and " + _SMALL_ANGLE),
    Limit("radius", "m", 50.0, 1e6,
          "lever and attack angles grow like 1/R (37.5 mrad at R = 200 m for Model I); below 50 m they pass "
          "0.15 rad and " + _SMALL_ANGLE + "; above 1e6 m use a straight track", magnitude=True),
    Limit("cant_deficiency", "rad", -0.3, 0.3, "a cant deficiency beyond 0.3 rad (17 deg) is not a railway "
          "curve; " + _SMALL_ANGLE),
    Limit("speed_kmh", "km/h", 1e-3, 1000.0, "the creep-force model is linear in creepage and no railway "
          "vehicle runs above 1000 km/h"),
    Limit("vmax_kmh", "km/h", 1.0, 1000.0, "the scan limit of the critical speed; no railway vehicle runs "
          "above 1000 km/h"),
    Limit("scan_step_kmh", "km/h", 0.01, 1000.0, "the bracketing grid; finer than 0.01 km/h only costs time "
          "(the bisection refines to --tolerance-kmh)"),
    Limit("tolerance_kmh", "km/h", 1e-6, 1000.0, "bisection tolerance"),
    Limit("n_freq", "-", 2, MAX_GRID_POINTS, f"frequency points; more than {MAX_GRID_POINTS} need gigabytes "
          "and add nothing to a weighted rms"),
    Limit("f_min", "Hz", 1e-4, 1e4, "frequencies of the ride analysis"),
    Limit("f_max", "Hz", 1e-4, 1e4, "frequencies of the ride analysis"),
    Limit("stop_time", "s", 0.0, 1e5, "a co-simulated run's length: the track tabulates its irregularities "
          "over the whole run up front, and 1e5 s (28 h) is longer than any railway run"),
    Limit("run_distance", "m", 0.0, 2e4, "the distance a co-simulated run covers (speed x run time): the track "
          "tabulates its irregularities (0.05 m grid) and frames over all of it at initialisation (~0.5 ms and "
          "~4 kB a metre: 200 km took 106 s and 870 MB), and 20 km is longer than any built-in route"),
    Limit("transition_step", "m", 1e-3, 1e4, "output and integration spacing of the transition; below 1 mm "
          "the grid only costs memory"),
]}


def limit_problems(values: dict, labels: dict | None = None) -> list:
    """Every violated plausibility limit of ``values`` ({name: value}), as messages (empty when all hold).

    Parameters
    ----------
    values : dict
        Names of :data:`LIMITS` (others are ignored) to a value or a list of values.
    labels : dict, optional
        How to name each input in the messages (e.g. ``{"radius": "--radius"}``).
    """
    labels = labels or {}
    out = []
    for name, value in values.items():
        lim = LIMITS.get(name)
        if lim is None or value is None:
            continue
        for v in (value if isinstance(value, (list, tuple)) else [value]):
            p = lim.problem(v, labels.get(name, name))
            if p:
                out.append(p)
    return out


def grid_problems(vmax=None, scan_step=None, span=None, step=None, labels=None) -> list:
    """Grid-size problems: a speed scan of ``vmax/scan_step`` points or a distance grid of ``span/step`` points
    above :data:`MAX_GRID_POINTS` (the units of each pair must agree).
    """
    labels = labels or {}
    out = []
    if vmax and scan_step and vmax / scan_step > MAX_GRID_POINTS:
        out.append(f"{labels.get('scan', 'the speed scan')} has {vmax / scan_step:.3g} points "
                   f"(vmax / scan step), more than the limit of {MAX_GRID_POINTS}")
    if span and step and span / step > MAX_GRID_POINTS:
        out.append(f"{labels.get('distance', 'the distance grid')} has {span / step:.3g} points "
                   f"(length / step), more than the limit of {MAX_GRID_POINTS}")
    return out
