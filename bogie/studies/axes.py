"""The one axis parser: a list of values, or a range ``{start, stop, num [, log]}`` / ``{start, stop, step}``.

Used by the study files (``[axes]`` of :mod:`bogie.studies.schema`) and by ``bogie stability --map``. The
spacing is always explicit: a range is linear unless it says ``log = true`` (no switch by the span).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehicle_fmu.parameters import did_you_mean

#: Most points one axis (and one study) may have.
MAX_CASES = 1_000_000
AXIS_KEYS = ("values", "start", "stop", "num", "step", "log")


@dataclass(frozen=True)
class Axis:
    """One swept quantity.

    Attributes
    ----------
    name : str
        A vehicle parameter, a derived one (:data:`vehicle_fmu.parameters.DERIVED_PARAMETERS`), an analysis
        input (conicity, speed_kmh, radius, cant_deficiency, seed, controller) or preset / joint_b.
    values : tuple
        The values in sweep order (SI unit of the parameter; km/h for the study input speed_kmh).
    spacing : str
        ``"values"`` (an explicit list), ``"linear"`` or ``"log"``.
    """

    name: str
    values: tuple
    spacing: str = "values"

    @property
    def numeric(self) -> bool:
        return all(is_number(v) for v in self.values)


def is_number(v) -> bool:
    """True for an int or float that is not a bool."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def grid(start: float, stop: float, num: int, log: bool = False) -> list:
    """``num`` points from ``start`` to ``stop`` (both included): geometric when ``log``, else linear."""
    vals = np.geomspace(start, stop, num) if log else np.linspace(start, stop, num)
    return [float(v) for v in vals]


def parse_axis(name, spec, problems) -> tuple:
    """Values of one axis spec (list or table), appending every problem to ``problems``.

    Parameters
    ----------
    name : str
        The axis name (for the messages).
    spec : list or dict
        A list of values, ``{"values": [...]}``, ``{start, stop, num [, log]}`` or ``{start, stop, step}``
        (inclusive; ``log`` must be true or false and defaults to false).
    problems : list of str
        Appended to, one message per problem.

    Returns
    -------
    (values, spacing)
        ``(list, "values" | "linear" | "log")``, or ``(None, None)`` when the spec is invalid.
    """
    where = f"axis {name}"
    if isinstance(spec, (list, tuple)):
        if len(spec) == 0:
            problems.append(f"{where}: empty axis (no values)")
            return None, None
        return list(spec), "values"
    if not isinstance(spec, dict):
        problems.append(f"{where}: must be a list of values or a range table {{start, stop, num [, log]}}, "
                        f"got {spec!r}")
        return None, None
    bad = [k for k in spec if k not in AXIS_KEYS]
    for k in bad:
        problems.append(f"{where}: unknown key {k!r}{did_you_mean(k, AXIS_KEYS)}; use values, or start, stop, "
                        "num|step, log")
    if "values" in spec:
        if any(k in spec for k in ("start", "stop", "num", "step", "log")):
            problems.append(f"{where}: give either values or a range (start, stop, num|step), not both")
        if not isinstance(spec["values"], (list, tuple)):
            problems.append(f"{where}: values must be a list, got {spec['values']!r}")
            return None, None
        return parse_axis(name, spec["values"], problems)
    n0 = len(problems)
    missing = [k for k in ("start", "stop") if k not in spec]
    if missing:
        problems.append(f"{where}: bad range: missing {' and '.join(missing)} (or give values = [...])")
    start, stop = spec.get("start"), spec.get("stop")
    for k, v in (("start", start), ("stop", stop)):
        if k in spec and not (is_number(v) and math.isfinite(v)):
            problems.append(f"{where}: bad range: {k} must be a finite number, got {v!r}")
    log = spec.get("log", False)
    if not isinstance(log, bool):
        problems.append(f"{where}: bad range: log must be true or false, got {log!r}")
        log = False
    has_num, has_step = "num" in spec, "step" in spec
    if has_num == has_step:
        problems.append(f"{where}: bad range: give exactly one of num (number of points) and step")
    num, step = spec.get("num"), spec.get("step")
    if has_num and not (isinstance(num, int) and not isinstance(num, bool) and num >= 1):
        problems.append(f"{where}: bad range: num must be an integer >= 1, got {num!r}")
    if has_step and not (is_number(step) and math.isfinite(step) and step != 0):
        problems.append(f"{where}: bad range: step must be a finite non-zero number, got {step!r}")
    if has_num and isinstance(num, int) and num > MAX_CASES:
        problems.append(f"{where}: bad range: num = {num} points, more than the limit of {MAX_CASES} cases")
    if len(problems) > n0:
        return None, None
    if has_num and num >= 2 and start == stop:
        problems.append(f"{where}: bad range: start == stop ({start!r}) with num = {num}")
        return None, None
    if has_num and num == 1 and start != stop:
        problems.append(f"{where}: bad range: num = 1 needs start == stop (got {start!r} .. {stop!r})")
        return None, None
    if log:
        if start <= 0 or stop <= 0:
            problems.append(f"{where}: bad range: a log range needs start > 0 and stop > 0, got {start!r} .. {stop!r}")
            return None, None
        if has_step:
            problems.append(f"{where}: bad range: log = true works with num, not step")
            return None, None
        return grid(start, stop, num, log=True), "log"
    if has_num:
        return grid(start, stop, num), "linear"
    n = (stop - start) / step
    if n < -1e-9:
        problems.append(f"{where}: bad range: step {step!r} goes away from stop ({start!r} .. {stop!r})")
        return None, None
    n = int(math.floor(n + 1e-9))
    if n + 1 > MAX_CASES:
        problems.append(f"{where}: bad range: {n + 1} points")
        return None, None
    return [float(start + i * step) for i in range(n + 1)], "linear"
