"""Vehicle parameters: one specification per parameter and the thesis presets.

This module is the single place where the thesis's parameter values live
(Li, thesis, Tables 2.2, 3.3, 3.4, 3.5 and Appendix A). Every value has a unit
and a source. Names follow the thesis notation in ASCII.

Units are SI throughout: m, kg, kg*m^2, N/m (lateral/longitudinal springs),
N*m/rad (yaw and roll springs), N*s/m and N*m*s/rad (dampers), N (creep
coefficients), rad.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, field
from typing import Mapping

from bogie_core.errors import ParameterError, UnknownNameError

VEHICLE_TYPES = ("conventional", "appendix-a", "model-1", "model-2")


@dataclass(frozen=True)
class ParameterSpec:
    """Specification of one vehicle parameter.

    Attributes
    ----------
    name : str
        ASCII thesis notation, e.g. ``k_ppsi``.
    unit : str
        SI unit.
    description : str
        What the parameter is.
    constraint : str
        ``"positive"`` (> 0), ``"nonnegative"`` (>= 0) or ``"any"``.
    default : float
        Value used when a preset does not set it.
    source : str
        Where the default comes from.
    """

    name: str
    unit: str
    description: str
    constraint: str
    default: float
    source: str


_T22 = "Li, thesis, Table 2.2"
_README = "shared/thesis/README.md (established by reproducing the thesis's analytic numbers)"


def _spec(name, unit, description, constraint, default, source):
    return ParameterSpec(name, unit, description, constraint, float(default), source)


PARAMETER_SPECS: dict[str, ParameterSpec] = {
    s.name: s
    for s in [
        # geometry
        _spec("a0", "m", "half gauge (contact-point half distance)", "positive", 0.72, _README),
        _spec("r0", "m", "wheel rolling radius", "positive", 0.45, _T22),
        _spec("a", "m", "half wheelset base", "positive", 1.25, _T22),
        _spec("l0", "m", "half bogie pivot distance (carbody CG to pivot)", "positive", 8.75,
              "Li, thesis, Table 2.2 ('l') and Eq. (3-15) (l0/a = 7)"),
        _spec("l_end", "m", "half carbody length (points A and E of Fig. 5.2)", "positive", 11.5, _T22),
        _spec("b", "m", "lateral offset of the steering linkages (b1 = ... = b6)", "positive", 0.9,
              "Li, thesis, Sec. 3.1.2 and Sec. 7.3"),
        _spec("l1", "m", "lever length l1", "positive", 1.05, "Li, thesis, Sec. 3.1.2 (Model I)"),
        _spec("l2", "m", "lever length l2", "positive", 0.15, "Li, thesis, Sec. 3.1.2 (Model I)"),
        _spec("l3", "m", "lever length l3", "positive", 0.9, "Li, thesis, Sec. 3.1.2 (Model I)"),
        _spec("l4", "m", "lever length l4 (Model I only)", "positive", 0.15, "Li, thesis, Sec. 3.1.2 (Model I)"),
        _spec("e_l1", "1", "relative geometric error of l1 (0.1 = +10 %)", "any", 0.0, "Li, thesis, Sec. 3.3"),
        _spec("e_l2", "1", "relative geometric error of l2", "any", 0.0, "Li, thesis, Sec. 3.3"),
        _spec("e_l3", "1", "relative geometric error of l3", "any", 0.0, "Li, thesis, Sec. 3.3"),
        _spec("e_l4", "1", "relative geometric error of l4", "any", 0.0, "Li, thesis, Sec. 3.3"),
        _spec("d", "m", "distance from lever joint A to joint B", "positive", 0.5, "Li, thesis, Sec. 7.1.2"),
        _spec("h0", "m", "height of the carbody floor points A-E above the carbody CG", "any", 0.0,
              "Li, thesis, Sec. 5.3.1 (h0 = 0)"),
        _spec("h1", "m", "height from wheelset centre to primary spring", "any", 0.0, _T22),
        _spec("h2", "m", "height from primary spring to bogie-frame CG", "any", 0.2, _T22),
        _spec("h3", "m", "height from bogie-frame CG to secondary spring", "any", 0.4, _T22),
        _spec("h4", "m", "height from secondary spring to carbody CG", "any", 1.0, _T22),
        _spec("a1", "m", "Appendix A: k_7 attachment, inboard of the outboard wheelset centre", "positive",
              1.09375, "Li, thesis, Appendix A Eq. (11): a1 = a*l0/(a + l0)"),
        _spec("a3", "m", "Appendix A: k_11 attachment from the outboard wheelset", "positive", 1.25,
              "Li, thesis, Appendix A Eq. (12)"),
        _spec("a4", "m", "Appendix A: k_11 attachment from the inboard wheelset", "positive", 1.25,
              "Li, thesis, Appendix A Eq. (12)"),
        # inertia
        _spec("m_w", "kg", "wheelset mass", "positive", 1250, _T22),
        _spec("I_wz", "kg*m^2", "wheelset yaw inertia", "positive", 700, _T22),
        _spec("m_T", "kg", "bogie-frame mass", "positive", 2500, _T22),
        _spec("I_Tx", "kg*m^2", "bogie-frame roll inertia", "positive", 1000, _T22),
        _spec("I_Tz", "kg*m^2", "bogie-frame yaw inertia", "positive", 3500, _T22),
        _spec("m_b", "kg", "carbody mass", "positive", 25000, _T22),
        _spec("I_bx", "kg*m^2", "carbody roll inertia", "positive", 30000, _T22),
        _spec("I_bz", "kg*m^2", "carbody yaw inertia", "positive", 1.0e6, _T22),
        # contact
        _spec("f11", "N", "longitudinal creep coefficient (Kalker, linear)", "positive", 10e6, _README),
        _spec("f22", "N", "lateral creep coefficient (Kalker, linear)", "positive", 10e6, _README),
        _spec("g", "m/s^2", "gravity in the cant-deficiency force W*phi_d", "positive", 9.81,
              "physical default; the numbers of Li, thesis, Sec. 3.4 come out with g = 10"),
        # suspension (per wheelset for primary, per bogie for secondary)
        _spec("k_py", "N/m", "primary lateral stiffness per wheelset", "nonnegative", 0.0, "preset"),
        _spec("k_ppsi", "N*m/rad", "primary yaw (bending) stiffness per wheelset", "nonnegative", 0.0, "preset"),
        _spec("k_pphi", "N*m/rad", "primary roll stiffness per wheelset", "nonnegative", 0.0, "preset"),
        _spec("k_sy", "N/m", "secondary lateral stiffness per bogie", "nonnegative", 0.0, "preset"),
        _spec("k_spsi", "N*m/rad", "secondary yaw (bending) stiffness per bogie", "nonnegative", 0.0, "preset"),
        _spec("k_sphi", "N*m/rad", "secondary roll stiffness per bogie", "nonnegative", 0.0, "preset"),
        _spec("c_py", "N*s/m", "primary lateral damping per wheelset", "nonnegative", 0.0, "preset"),
        _spec("c_ppsi", "N*m*s/rad", "primary yaw damping per wheelset", "nonnegative", 0.0, "preset"),
        _spec("c_pphi", "N*m*s/rad", "primary roll damping per wheelset", "nonnegative", 0.0, "preset"),
        _spec("c_sy", "N*s/m", "secondary lateral damping per bogie", "nonnegative", 0.0, "preset"),
        _spec("c_spsi", "N*m*s/rad", "secondary yaw damping per bogie", "nonnegative", 0.0, "preset"),
        _spec("c_sphi", "N*m*s/rad", "secondary roll damping per bogie", "nonnegative", 0.0, "preset"),
        # steering linkages
        _spec("k_bo", "N/m", "Model I: carbody-side spring of the outboard linkage", "nonnegative", 0.0, "preset"),
        _spec("k_bi", "N/m", "Model I: carbody-side spring of the inboard linkage", "nonnegative", 0.0, "preset"),
        _spec("k_wo", "N/m", "Models I/II: wheelset-side spring of the outboard wheelset", "nonnegative", 0.0,
              "preset"),
        _spec("k_wi", "N/m", "Models I/II: wheelset-side spring of the inboard wheelset", "nonnegative", 0.0,
              "preset"),
        _spec("k_boi", "N/m", "Model II: carbody-side spring of the lever", "nonnegative", 0.0, "preset"),
        _spec("k_7", "N/m", "Appendix A: lateral spring outboard wheelset - carbody", "nonnegative", 0.0, "preset"),
        _spec("k_11", "N/m", "Appendix A: lateral spring between the wheelsets of a bogie", "nonnegative", 0.0,
              "preset"),
        _spec("c_7", "N*s/m", "Appendix A: damper parallel to k_7", "nonnegative", 0.0, "preset"),
        _spec("c_11", "N*s/m", "Appendix A: damper parallel to k_11", "nonnegative", 0.0, "preset"),
        # curving
        _spec("flange_clearance", "m", "lateral wheelset travel before flange contact", "positive", 0.005,
              "Li, thesis, Sec. 3.2 (5 mm)"),
        # pin device (Fig. 7.6, Eq. 7-1)
        _spec("pin_friction", "1", "friction coefficient mu of the cored pin", "nonnegative", 0.11,
              "Li, thesis, Sec. 7.1.3 (greased steel)"),
        _spec("pin_cone_angle", "rad", "cored angle alpha of the pin", "positive", math.radians(5.0),
              "Li, thesis, Sec. 7.1.3 (5 deg)"),
    ]
}

PARAMETER_NAMES = tuple(PARAMETER_SPECS)


@dataclass(frozen=True)
class Preset:
    """A named parameter set from the thesis.

    Attributes
    ----------
    name : str
        Preset name used on the command line.
    vehicle_type : str
        One of :data:`VEHICLE_TYPES`.
    description : str
        One line.
    values : mapping
        Parameter values that differ from the specification defaults.
    sources : mapping
        Source of each value in ``values``.
    """

    name: str
    vehicle_type: str
    description: str
    values: Mapping[str, float]
    sources: Mapping[str, str]


def _preset(name, vehicle_type, description, source, values, extra_sources=None):
    sources = {k: source for k in values}
    sources.update(extra_sources or {})
    return Preset(name, vehicle_type, description, dict(values), sources)


_COMMON_DAMPING = {"c_pphi": 10e3, "c_sy": 60e3, "c_sphi": 60e3}

PRESETS: dict[str, Preset] = {
    p.name: p
    for p in [
        _preset(
            "conventional", "conventional",
            "conventional bogie vehicle (primary and secondary yaw stiffness)",
            "Li, thesis, Table 3.5",
            {"k_py": 40e6, "k_ppsi": 60e6, "k_pphi": 1e6, "k_sy": 0.1e6, "k_spsi": 1e6, "k_sphi": 1e6,
             **_COMMON_DAMPING},
        ),
        _preset(
            "appendix-a", "appendix-a",
            "body-steered vehicle of Appendix A: outboard wheelsets to carbody (k_7), inter-wheelset k_11",
            "chosen default: Appendix A prints no stiffness values; k_py, k_sy, roll and damping as Model I Set 2",
            {"k_py": 5e6, "k_pphi": 1e6, "k_sy": 0.6e6, "k_sphi": 1e6, "k_7": 0.3e6, "k_11": 5e6,
             "c_pphi": 10e3, "c_sy": 85e3, "c_sphi": 60e3, "c_spsi": 1e6},
            {"k_7": "chosen default: Appendix A Fig. 7 studies k_7 over a range; 0.3 MN/m gave the highest "
                    "minimum critical speed over lambda = 0.05-0.3 in a scan of k_py, k_sy, c_sy, c_spsi, k_7",
             "k_11": "chosen default (Appendix A Fig. 7c studies k_11 over a range)",
             "k_sy": "chosen default (the Model II Set 1 value; 0.1 MN/m leaves a carbody sway mode unstable "
                     "near 10 km/h)",
             "c_sy": "Appendix A Fig. 8 (c_sy = 85 kN s/m)",
             "c_spsi": "Appendix A Sec. 3.3 (secondary yaw damping raises the critical speed; 1e6 as in "
                       "Li, thesis, Sec. 5.3)"},
        ),
        _preset(
            "model-1-set-1", "model-1", "Model I (two levers a bogie), Set 1: soft linkages",
            "Li, thesis, Table 3.3 (Set 1)",
            {"k_py": 6e6, "k_pphi": 1e6, "k_sy": 0.1e6, "k_sphi": 1e6, "k_bo": 0.4e6, "k_bi": 0.4e6,
             "k_wo": 8.5e6, "k_wi": 8.5e6, **_COMMON_DAMPING},
        ),
        _preset(
            "model-1-set-2", "model-1", "Model I (two levers a bogie), Set 2: stiff linkages",
            "Li, thesis, Table 3.3 (Set 2)",
            {"k_py": 5e6, "k_pphi": 1e6, "k_sy": 0.1e6, "k_sphi": 1e6, "k_bo": 2e6, "k_bi": 2e6,
             "k_wo": 60e6, "k_wi": 60e6, **_COMMON_DAMPING},
        ),
        _preset(
            "model-2-set-1", "model-2", "Model II (one lever a bogie), Set 1: soft linkages",
            "Li, thesis, Table 3.4 (Set 1)",
            {"k_py": 8e6, "k_pphi": 1e6, "k_sy": 0.6e6, "k_sphi": 1e6, "k_boi": 0.12e6, "k_wo": 5e6,
             "k_wi": 5e6, "l1": 0.9, "l2": 0.15, "l3": 0.15, **_COMMON_DAMPING},
            {"l1": "Li, thesis, Sec. 3.1.2 (Model II)", "l2": "Li, thesis, Sec. 3.1.2 (Model II)",
             "l3": "Li, thesis, Sec. 3.1.2 (Model II)"},
        ),
        _preset(
            "model-2-set-2", "model-2", "Model II (one lever a bogie), Set 2: stiff linkages",
            "Li, thesis, Table 3.4 (Set 2)",
            {"k_py": 15e6, "k_pphi": 1e6, "k_sy": 0.3e6, "k_sphi": 1e6, "k_boi": 0.5e6, "k_wo": 70e6,
             "k_wi": 70e6, "l1": 0.9, "l2": 0.15, "l3": 0.15, **_COMMON_DAMPING},
            {"l1": "Li, thesis, Sec. 3.1.2 (Model II)", "l2": "Li, thesis, Sec. 3.1.2 (Model II)",
             "l3": "Li, thesis, Sec. 3.1.2 (Model II)"},
        ),
    ]
}


def _field(name):
    return field(default=PARAMETER_SPECS[name].default)


VehicleParameters = dataclasses.make_dataclass(
    "VehicleParameters",
    [("vehicle_type", str, field(default="conventional"))]
    + [(name, float, _field(name)) for name in PARAMETER_NAMES],
    frozen=True,
    namespace={
        "__doc__": (
            "All parameters of one vehicle (frozen).\n\n"
            "Fields are ``vehicle_type`` (one of VEHICLE_TYPES) and every name in PARAMETER_SPECS, "
            "in SI units (see ``PARAMETER_SPECS[name].unit``). Build one with :func:`vehicle_parameters`."
        ),
        "replace": lambda self, **changes: dataclasses.replace(self, **changes),
        "as_dict": lambda self: dataclasses.asdict(self),
    },
)


VehicleParameters.__module__ = __name__  # so instances pickle (process pools, Dask)
VehicleParameters.__qualname__ = "VehicleParameters"


def validate_parameters(params) -> list[str]:
    """Return every problem of a parameter set (empty list when valid).

    Parameters
    ----------
    params : VehicleParameters

    Returns
    -------
    list of str
        One message per problem, each naming the parameter.
    """
    problems = []
    if params.vehicle_type not in VEHICLE_TYPES:
        problems.append(f"vehicle_type {params.vehicle_type!r} is not one of {', '.join(VEHICLE_TYPES)}")
    for name, spec in PARAMETER_SPECS.items():
        value = getattr(params, name)
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            problems.append(f"parameter {name} must be a finite number, got {value!r}")
        elif spec.constraint == "positive" and value <= 0:
            problems.append(f"parameter {name} must be > 0 [{spec.unit}], got {value:g}")
        elif spec.constraint == "nonnegative" and value < 0:
            problems.append(f"parameter {name} must be >= 0 [{spec.unit}], got {value:g}")
    for name in ("e_l1", "e_l2", "e_l3", "e_l4"):
        value = getattr(params, name)
        if isinstance(value, (int, float)) and math.isfinite(value) and value <= -1:
            problems.append(f"parameter {name} must be > -1 (a lever cannot shrink to zero), got {value:g}")
    return problems


def parse_override(text: str) -> tuple[str, float]:
    """Parse one ``NAME=VALUE`` override (a parameter or a derived one, SI units).

    Raises
    ------
    ParameterError
        If the text is not of the form NAME=VALUE with a numeric value.
    UnknownNameError
        If NAME is neither a parameter nor a derived parameter (:data:`DERIVED_PARAMETERS`).
    """
    if "=" not in text:
        raise ParameterError(f"malformed --set {text!r}: expected NAME=VALUE, e.g. k_py=5e6")
    name, _, value = text.partition("=")
    name = name.strip()
    if name not in PARAMETER_SPECS and name not in DERIVED_PARAMETERS:
        raise UnknownNameError(unknown_parameter_message(name))
    try:
        number = float(value)
    except ValueError:
        raise ParameterError(f"malformed --set {text!r}: value {value.strip()!r} is not a number") from None
    return name, number


def parse_overrides(text: str) -> dict[str, float]:
    """Parse the vehicle FMU's ``overrides`` string ``NAME=VALUE;NAME=VALUE;...`` (empty items ignored).

    Returns
    -------
    dict
        name -> value [SI unit of the parameter]; see :func:`parse_override` for the errors.
    """
    return dict(parse_override(item) for item in text.split(";") if item.strip())


def did_you_mean(name, known) -> str:
    """`` (did you mean a, b?)`` with the closest of ``known`` to ``name`` (difflib), or ``""``."""
    close = difflib.get_close_matches(str(name), [str(k) for k in known], n=3)
    return f" (did you mean {', '.join(close)}?)" if close else ""


def unknown_parameter_message(name, known=None):
    """The one wording of an unknown parameter name, with a difflib hint (``known``: the names to suggest)."""
    known = list(PARAMETER_NAMES) + list(DERIVED_PARAMETERS) if known is None else known
    return f"unknown parameter {name!r}{did_you_mean(name, known)}; `bogie presets --show NAME` lists them"


def get_preset(name: str) -> Preset:
    """Return the preset called ``name``.

    Raises
    ------
    UnknownNameError
        Naming the bad preset and listing the valid ones.
    """
    try:
        return PRESETS[name]
    except KeyError:
        raise UnknownNameError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}") from None


def effective_stiffnesses(params) -> dict[str, float]:
    """Effective linkage stiffnesses ke1, ke2 (and ke3) [N/m].

    Model I: Li, thesis, Eq. (3-1); Model II: Eq. (3-4); computed from the
    (error-affected) lever lengths. Other vehicle types return an empty dict.
    These closed forms are used only to report and to invert ``alpha``; the
    model itself obtains them by condensing the explicit levers.
    """
    l1, l2, l3, l4 = lever_lengths(params)
    if params.vehicle_type == "model-1":
        ke1 = _series(params.k_bo, params.k_wo, l1 ** 2, l2 ** 2)
        ke2 = _series(params.k_bi, params.k_wi, (l3 + l4) ** 2, l4 ** 2)
        return {"ke1": ke1, "ke2": ke2}
    if params.vehicle_type == "model-2":
        den = (l1 + l3) ** 2 * params.k_boi + l3 ** 2 * params.k_wi + l2 ** 2 * params.k_wo
        if den == 0:
            return {"ke1": 0.0, "ke2": 0.0, "ke3": 0.0}
        return {"ke1": params.k_boi * params.k_wo / den, "ke2": params.k_boi * params.k_wi / den,
                "ke3": params.k_wo * params.k_wi / den}
    return {}


def _series(kb, kw, arm_b2, arm_w2):
    den = arm_b2 * kb + arm_w2 * kw
    return kb * kw / den if den else 0.0


def lever_lengths(params) -> tuple[float, float, float, float]:
    """Lever lengths l1..l4 [m] including the geometric errors e_l1..e_l4 (Li, thesis, Sec. 3.3)."""
    return tuple(getattr(params, f"l{i}") * (1.0 + getattr(params, f"e_l{i}")) for i in range(1, 5))


def perfect_steering_lever_lengths(vehicle_type: str, a: float, l0: float, l1: float, l3: float):
    """Lever lengths that satisfy the perfect-steering conditions.

    Model I: Li, thesis, Eq. (3-15): l2 = a*l1/l0, l4 = a*l3/(l0 - a).
    Model II: Eq. (3-16): l3 = a*l1/(l0 - a), l2 = l3 (``l3`` argument ignored).

    Returns
    -------
    dict
        ``{"l1":..., "l2":..., "l3":..., "l4":...}`` [m].
    """
    if vehicle_type == "model-1":
        return {"l1": l1, "l2": a * l1 / l0, "l3": l3, "l4": a * l3 / (l0 - a)}
    if vehicle_type == "model-2":
        l3m = a * l1 / (l0 - a)
        return {"l1": l1, "l2": l3m, "l3": l3m, "l4": 0.0}
    raise UnknownNameError(f"vehicle type {vehicle_type!r} has no levers")


def apply_alpha(params, alpha: float):
    """Re-parameterise the linkage springs by the yaw-stiffness ratio alpha.

    Keeps the effective stiffness ke (= ke1 = ke2) at its current value and sets
    the wheelset-side and carbody-side springs so that the locked forms have
    k_ppsi = b^2 k_w and k_spsi = b^2 k_b with alpha = k_ppsi / k_spsi
    (Li, thesis, Sec. 7.2, Eq. 7-2b for Model I, Eq. 7-3b for Model II).

    Parameters
    ----------
    params : VehicleParameters
    alpha : float
        Yaw-stiffness ratio k_ppsi/k_spsi [-], > 0.

    Returns
    -------
    VehicleParameters
    """
    if not (isinstance(alpha, (int, float)) and math.isfinite(alpha) and alpha > 0):
        raise ParameterError(f"--alpha must be > 0, got {alpha!r}")
    l1, l2, l3, l4 = lever_lengths(params)
    ke = effective_stiffnesses(params).get("ke1")
    if params.vehicle_type == "model-1":
        return _linkage_springs(params, ke * (l1 ** 2 + l2 ** 2 * alpha), alpha)
    if params.vehicle_type == "model-2":
        return _linkage_springs(params, ke * ((l1 + l3) ** 2 + (l3 ** 2 + l2 ** 2) * alpha), alpha)
    raise ParameterError(f"--alpha applies to Model I and Model II presets only, not {params.vehicle_type!r}")


def _linkage_springs(params, k_w, alpha):
    """``params`` with the wheelset-side linkage springs k_w and the carbody-side ones k_w / alpha (Model I: k_bo,
    k_bi; Model II: k_boi) [N/m]."""
    if params.vehicle_type == "model-1":
        return params.replace(k_wo=k_w, k_wi=k_w, k_bo=k_w / alpha, k_bi=k_w / alpha)
    return params.replace(k_wo=k_w, k_wi=k_w, k_boi=k_w / alpha)


def vehicle_parameters(preset: str = "model-1-set-2", overrides: Mapping[str, float] | None = None,
                       alpha: float | None = None):
    """Build validated parameters from a preset, overrides and optional alpha.

    Parameters
    ----------
    preset : str
        A name in :data:`PRESETS`.
    overrides : mapping of str to float, optional
        Values replacing the preset's: parameters and derived parameters (:data:`DERIVED_PARAMETERS`,
        applied as :func:`with_values` does) [SI units of each].
    alpha : float, optional
        Yaw-stiffness ratio of the locked form (Model I/II only), see :func:`apply_alpha`; the same as
        ``overrides["alpha"]`` (give one of them).

    Returns
    -------
    VehicleParameters

    Raises
    ------
    UnknownNameError
        Unknown preset or parameter name.
    ParameterError
        Listing every invalid value at once.
    """
    p = get_preset(preset)
    overrides = dict(overrides or {})
    if alpha is not None:
        if "alpha" in overrides:
            raise ParameterError("alpha given twice (--alpha and --set alpha=...): give one")
        overrides["alpha"] = alpha
    params = VehicleParameters(vehicle_type=p.vehicle_type, **{k: float(v) for k, v in p.values.items()})
    return with_values(params, overrides)


def parameter_source(preset: str, name: str) -> str:
    """Source of parameter ``name`` in ``preset`` (preset value or specification default)."""
    p = get_preset(preset)
    return p.sources.get(name, PARAMETER_SPECS[name].source)


#: Derived vehicle quantities accepted wherever a parameter is (``--set``, ``--map``, study files, the
#: vehicle FMU's ``overrides``): name -> (unit, description). :func:`with_values` applies them.
DERIVED_PARAMETERS = {
    "ke1": ("N/m", "effective linkage stiffness ke1 (Eq. 3-1 / 3-4); set by scaling its springs"),
    "ke2": ("N/m", "effective linkage stiffness ke2 (Eq. 3-1 / 3-4); set by scaling its springs"),
    "ke3": ("N/m", "Model II inter-wheelset effective stiffness ke3 (Eq. 3-4)"),
    "ke": ("N/m", "ke1 = ke2 = ke (Models I/II)"),
    "alpha": ("-", "yaw-stiffness ratio k_ppsi/k_spsi of the locked form, ke kept (Eq. 7-2b, 7-3b)"),
    "k_ppsi_locked": ("N*m/rad", "primary yaw stiffness of the locked (conventional) form, b^2*k_w (Sec. 7.2); "
                                 "with alpha the secondary one is k_ppsi_locked/alpha (Eq. 7-2b, 7-3b; a bogie in "
                                 "the thesis's reading, twice that for Model I's locked levers); Models I/II"),
}


def parameter_unit(name: str) -> str:
    """SI unit of a parameter or derived parameter (KeyError for other names)."""
    return PARAMETER_SPECS[name].unit if name in PARAMETER_SPECS else DERIVED_PARAMETERS[name][0]


def derived_parameter_conflicts(names) -> list[str]:
    """Problems of giving these derived parameters together (empty list when they combine)."""
    names = set(names)
    problems = []
    if "ke" in names and names & {"ke1", "ke2"}:
        problems.append("ke sets ke1 = ke2: do not give it together with ke1 or ke2")
    if "k_ppsi_locked" in names and names & {"ke", "ke1", "ke2", "ke3"}:
        problems.append("k_ppsi_locked with alpha fixes the linkage springs (Eq. 7-2b/7-3b): do not give it "
                        "together with ke, ke1, ke2 or ke3")
    return problems


def set_effective_stiffnesses(params, ke1=None, ke2=None, ke3=None):
    """Set the linkage springs so that ke1, ke2 (and ke3 for Model II) take given values [N/m].

    Model I: each linkage's two springs are scaled together (their ratio kept),
    since Eq. (3-1) is homogeneous of degree one in them. Model II: Eq. (3-4) is
    inverted exactly: with D = (l1+l3)^2 k_boi + l3^2 k_wi + l2^2 k_wo one has
    k_boi^2/D = ke1 ke2/ke3, k_wo^2/D = ke1 ke3/ke2, k_wi^2/D = ke2 ke3/ke1.
    """
    cur = effective_stiffnesses(params)
    if not cur:
        raise ParameterError(f"ke1/ke2/ke3 apply to Model I and Model II only, not {params.vehicle_type!r}")
    want = {k: v for k, v in (("ke1", ke1), ("ke2", ke2), ("ke3", ke3)) if v is not None}
    bad = [f"{k} must be > 0 N/m, got {v!r}" for k, v in want.items() if not (math.isfinite(v) and v > 0)]
    if bad:
        raise ParameterError(bad)
    if params.vehicle_type == "model-1":
        if "ke3" in want:
            raise ParameterError("ke3 exists only in Model II")
        changes = {}
        if "ke1" in want:
            f = want["ke1"] / cur["ke1"]
            changes.update(k_bo=params.k_bo * f, k_wo=params.k_wo * f)
        if "ke2" in want:
            f = want["ke2"] / cur["ke2"]
            changes.update(k_bi=params.k_bi * f, k_wi=params.k_wi * f)
        return params.replace(**changes)
    e1, e2, e3 = want.get("ke1", cur["ke1"]), want.get("ke2", cur["ke2"]), want.get("ke3", cur["ke3"])
    l1, l2, l3, _ = lever_lengths(params)
    A, B, C = e1 * e2 / e3, e1 * e3 / e2, e2 * e3 / e1
    root_d = (l1 + l3) ** 2 * math.sqrt(A) + l3 ** 2 * math.sqrt(C) + l2 ** 2 * math.sqrt(B)
    return params.replace(k_boi=math.sqrt(A) * root_d, k_wo=math.sqrt(B) * root_d, k_wi=math.sqrt(C) * root_d)


def with_values(params, values: Mapping[str, float]):
    """Return ``params`` with plain and derived parameters (:data:`DERIVED_PARAMETERS`) set.

    Plain parameters are applied first; then ke (= ke1 = ke2), ke1, ke2, ke3; then either
    k_ppsi_locked (with alpha, or the current ratio of the wheelset-side to the carbody-side
    spring, as the split) or alpha alone (ke kept, :func:`apply_alpha`).

    Raises
    ------
    UnknownNameError
        A name that is neither a parameter nor a derived parameter.
    ParameterError
        Every invalid value, at once; derived parameters that do not combine.
    """
    unknown = [k for k in values if k not in PARAMETER_SPECS and k not in DERIVED_PARAMETERS]
    if unknown:
        raise UnknownNameError("; ".join(unknown_parameter_message(k) for k in unknown))
    bad = [f"parameter {k} must be a number, got {v!r}" for k, v in values.items()
           if isinstance(v, bool) or not isinstance(v, (int, float))]
    bad += derived_parameter_conflicts(values)
    if bad:
        raise ParameterError(bad)
    plain = {k: float(v) for k, v in values.items() if k in PARAMETER_SPECS}
    if plain:
        params = params.replace(**plain)
    problems = validate_parameters(params)
    if problems:
        raise ParameterError(problems)
    ke = {k: float(values[k]) for k in ("ke1", "ke2", "ke3") if k in values}
    if "ke" in values:
        ke["ke1"] = ke["ke2"] = float(values["ke"])
    if ke:
        params = set_effective_stiffnesses(params, **ke)
    if "k_ppsi_locked" in values:
        params = _set_locked_yaw_stiffness(params, float(values["k_ppsi_locked"]), values.get("alpha"))
    elif "alpha" in values:
        params = apply_alpha(params, float(values["alpha"]))
    return params


def _set_locked_yaw_stiffness(params, k_ppsi_locked, alpha=None):
    """Linkage springs giving the locked form k_ppsi = b^2 k_w = ``k_ppsi_locked`` and k_spsi = k_ppsi/alpha.

    Li, thesis, Sec. 7.2, Eq. (7-2b) (Model I) and (7-3b) (Model II); without ``alpha`` the current
    ratio of the wheelset-side to the carbody-side spring is kept.
    """
    if not (math.isfinite(k_ppsi_locked) and k_ppsi_locked > 0):
        raise ParameterError(f"k_ppsi_locked must be > 0 N*m/rad, got {k_ppsi_locked!r}")
    if alpha is not None and not (math.isfinite(alpha) and alpha > 0):
        raise ParameterError(f"alpha must be > 0, got {alpha!r}")
    k_w = k_ppsi_locked / params.b ** 2
    kb_name = {"model-1": "k_bo", "model-2": "k_boi"}.get(params.vehicle_type)
    if kb_name is None:
        raise ParameterError(f"k_ppsi_locked applies to Model I/II, not {params.vehicle_type!r}")
    if alpha is None:
        if not getattr(params, kb_name) > 0:
            raise ParameterError("k_ppsi_locked without alpha needs a carbody-side spring > 0 to keep their ratio")
        alpha = params.k_wo / getattr(params, kb_name)
    return _linkage_springs(params, k_w, alpha)
