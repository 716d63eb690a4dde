"""The vehicle FMU's contact-model parameters, read once (issue 12).

The vehicle contract (:data:`bogie_core.contracts.VEHICLE`) has ``contact`` (1 linear, 2 nonlinear),
``friction`` [-], ``contact_overrides`` (``NAME=VALUE;...`` of the other
:data:`vehicle_fmu.contact.CONTACT_PARAMETER_SPECS`, SI units) and ``contact_substeps``. :func:`contact_setting`
turns them into what :class:`vehicle_fmu.nonlinear.NonlinearVehicleSimulator` takes; the slave calls it at
initialisation and the co-simulation calls it before any FMU is loaded (``bogie.cosim.scenarios``), so both
refuse the same values with the same messages. Pure Python on the physics packages (no pythonfmu).
"""
from __future__ import annotations

import math

from bogie_core.contracts import CONTACT_CHOICES, VEHICLE, by_name, resolve_choice
from bogie_core.errors import BogieError, ParameterError

from .contact import CONTACT_PARAMETER_SPECS, contact_parameters

__all__ = ["contact_setting", "parse_contact_overrides", "contact_parameter_problems"]

_START = {name: by_name(VEHICLE)[name].start for name in ("contact", "friction", "contact_overrides",
                                                           "contact_substeps")}


def parse_contact_overrides(text: str) -> dict:
    """``NAME=VALUE;...`` of the nonlinear contact's parameters (not ``friction``, a parameter of its own).

    Returns
    -------
    dict
        name -> value [SI unit of :data:`vehicle_fmu.contact.CONTACT_PARAMETER_SPECS`].

    Raises
    ------
    ParameterError
        Every malformed item, non-numeric value, unknown name (with a hint) or ``friction`` at once, each naming
        ``contact_overrides`` and the item.
    """
    values, problems = _contact_items(text)
    if problems:
        raise ParameterError(problems)
    return values


def _contact_items(text: str) -> tuple:
    """(the well-formed items {name: value}, the problems of the others) of :func:`parse_contact_overrides`."""
    from .parameters import did_you_mean

    problems, out = [], {}
    for item in str(text).split(";"):
        if not item.strip():
            continue
        name, eq, value = item.partition("=")
        name = name.strip()
        if not eq:
            problems.append(f"parameter contact_overrides: malformed item {item.strip()!r}: expected NAME=VALUE, "
                            "e.g. flange_stiffness=2e7")
            continue
        if name == "friction":
            problems.append("parameter contact_overrides: friction has a parameter of its own (friction); "
                            "set it there")
            continue
        if name not in CONTACT_PARAMETER_SPECS:
            problems.append(f"parameter contact_overrides: unknown contact parameter {name!r}"
                            f"{did_you_mean(name, CONTACT_PARAMETER_SPECS)}; known: "
                            f"{', '.join(n for n in CONTACT_PARAMETER_SPECS if n != 'friction')}")
            continue
        try:
            out[name] = float(value)
        except ValueError:
            problems.append(f"parameter contact_overrides: value {value.strip()!r} of {name} is not a number")
    return out, problems


def contact_setting(values: dict) -> tuple:
    """The contact model of the vehicle FMU's parameter ``values`` (missing ones take the contract's starts).

    Returns
    -------
    (ContactParameters or None, int)
        The nonlinear contact's parameters (None for ``contact`` = 1, linear) and the internal substeps.
        With the linear contact, ``friction`` and ``contact_overrides`` are still checked (a bad value is
        refused whichever model is chosen) but not used.

    Raises
    ------
    ParameterError
        Every problem at once, each naming its parameter.
    """
    v = {**_START, **{k: values[k] for k in _START if k in values}}
    problems = []
    model, problem = resolve_choice(v, "contact", VEHICLE)
    if problem:
        problems.append(problem)
    friction = v["friction"]
    if isinstance(friction, bool) or not isinstance(friction, (int, float)) or not (math.isfinite(friction)
                                                                                   and friction > 0):
        problems.append(f"parameter friction: must be a finite number > 0 (the wheel-rail friction coefficient), "
                        f"got {friction!r}")
        friction = None
    substeps = v["contact_substeps"]
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        problems.append(f"parameter contact_substeps: must be an integer >= 1, got {substeps!r}")
    overrides, item_problems = _contact_items(v["contact_overrides"])  # the well-formed items are still checked
    problems.extend(item_problems)
    contact = None
    try:
        contact = contact_parameters({**overrides, **({} if friction is None else {"friction": float(friction)})})
    except BogieError as exc:
        problems.extend(f"parameter contact_overrides: {p}" for p in getattr(exc, "problems", [str(exc)]))
    if problems:
        raise ParameterError(problems)
    return (contact if model == CONTACT_CHOICES[1] else None), substeps


def contact_parameter_problems(values: dict) -> list:
    """Every problem of :func:`contact_setting` (empty when the values are valid)."""
    try:
        contact_setting(values)
    except ParameterError as exc:
        return list(exc.problems)
    return []


# the default friction of the contract is the contact model's (one value, two places that must agree)
if _START["friction"] != CONTACT_PARAMETER_SPECS["friction"].default:
    raise AssertionError("vehicle contract friction start differs from vehicle_fmu.contact's default")
