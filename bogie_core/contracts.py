"""The interface contracts of the three FMUs: every variable's name, type, causality, unit and meaning.

This is the one place where the FMU interfaces are defined. The Fmi2Slave
classes register their variables from these lists, the co-simulation master
checks FMUs against them and wires the default system from them, and the
README's interface tables are generated from them (``python -m bogie_core``).
Pure data: no numpy, no pythonfmu, no fmpy. Every FMU ships this package.

Any controller FMU that has the variables of :data:`CONTROLLER` can replace
another one.

Lever slots and the other domain names: see :mod:`bogie_core.names`.
"""
from __future__ import annotations

from dataclasses import dataclass

from bogie_core.errors import UnknownNameError

__all__ = [
    "Variable", "VEHICLE", "TRACK", "CONTROLLER", "INTERFACES", "LEVER_SLOTS", "BODIES_WITH_FRAMES",
    "JOINT_B_FREE", "JOINT_B_RESTORING", "JOINT_B_LOCKED", "COMMAND_FREE", "COMMAND_LOCK",
    "MODE_CONVENTIONAL", "MODE_PERFECT_STEERING", "MODE_RESTORING", "default_connections", "by_name",
    "interface_table_markdown", "ROUTE_CHOICES", "IRREGULARITY_CHOICES", "PRESET_CHOICES", "CHOICE_NUMBERS",
    "resolve_choice", "choice_parameters", "choice_range", "FMI_INTEGER_MAX", "CONTACT_CHOICES", "CONTACT_LINEAR",
]

from bogie_core.names import (
    BODIES_WITH_FRAMES,
    COMMAND_FREE,
    COMMAND_LOCK,
    DOFS,
    JOINT_B_FREE,
    JOINT_B_LOCKED,
    JOINT_B_RESTORING,
    LEVER_SLOTS,
    MODE_CONVENTIONAL,
    MODE_PERFECT_STEERING,
    MODE_RESTORING,
    SLOPE_PREFIX,
    VEHICLE_INPUT_SLOPES,
    VEHICLE_REAL_INPUTS,
    WHEELSETS,
)
from bogie_core.names import FLOOR_POINTS as POINTS


#: The largest FMI 2.0 Integer (fmi2Integer is a 32-bit int): Integer parameters (the track's seed) above it
#: would wrap in the FMU and silently repeat another value's results.
FMI_INTEGER_MAX = 2 ** 31 - 1


@dataclass(frozen=True)
class Variable:
    """One FMU variable.

    Attributes
    ----------
    name : str
    type : str
        ``Real``, ``Integer``, ``Boolean`` or ``String``.
    causality : str
        ``parameter``, ``input`` or ``output``.
    unit : str
        SI unit ("1" for dimensionless, "" for strings/enumerations).
    description : str
    start : object
        Start value (parameters and inputs).
    choices : tuple of str
        For an Integer choice parameter: the names its values 1, 2, ... stand for (0 = take the string
        parameter of the same choice, see :data:`CHOICE_NUMBERS`).
    """

    name: str
    type: str
    causality: str
    unit: str
    description: str
    start: object = None
    choices: tuple = ()

    @property
    def full_description(self) -> str:
        """Description with the unit, as written to modelDescription.xml (pythonfmu has no unit attribute)."""
        return f"{self.description} [{self.unit}]" if self.unit else self.description


def _p(name, type_, unit, description, start):
    return Variable(name, type_, "parameter", unit, description, start)


# ---------------------------------------------------------------------------------- choice parameters
# The choices that are strings (route, irregularities, preset) are also Integer parameters, so that tools that
# cannot set String variables (fmpy's simulate_ssp, many FMI importers) can choose them. The numbering is part of
# the interface: new names are appended, never inserted. (tests/test_exchange.py checks these lists against the
# routes, irregularity sources and presets the FMUs know.)
#: route_number 1, 2, ... (track_fmu.routes.ROUTES)
ROUTE_CHOICES = ("default", "thesis-transition", "reverse-curves", "turnout")
#: irregularities_number 1, 2, ... (track_fmu.irregularities.SOURCES after "none")
IRREGULARITY_CHOICES = ("none", "thesis", "fra1", "fra2", "fra3", "fra4", "fra5", "fra6")
#: preset_number 1, 2, ... (vehicle_fmu.parameters.PRESETS)
PRESET_CHOICES = ("conventional", "appendix-a", "model-1-set-1", "model-1-set-2", "model-2-set-1", "model-2-set-2")
#: string parameter -> its Integer choice parameter
CHOICE_NUMBERS = {"route": "route_number", "irregularities": "irregularities_number", "preset": "preset_number"}
#: the vehicle's ``contact`` 1, 2, ...: the wheel-rail contact model (vehicle_fmu.contact; issue 12). An Integer
#: choice without a String twin (a new parameter: numbered from 1 like the others, 0 is not a choice)
CONTACT_CHOICES = ("linear", "nonlinear")
CONTACT_LINEAR = 1  # the contact choice numbers: 1 linear, 2 nonlinear (CONTACT_CHOICES order)
#: Integer choice parameters that have no String parameter: name -> its choices
INTEGER_CHOICES = {"contact": CONTACT_CHOICES}


def _choice(string_name, choices, what):
    listed = ", ".join(f"{k} {n}" for k, n in enumerate(choices, 1))
    return Variable(CHOICE_NUMBERS[string_name], "Integer", "parameter", "",
                    f"{what} by number, taking precedence over {string_name} when > 0: {listed}; "
                    f"0 takes the string parameter {string_name}", 0, tuple(choices))


def choice_range(variable: Variable) -> tuple:
    """(min, max) of an Integer choice parameter: 0 (take the String twin) or 1 (no twin) .. number of choices."""
    return (1 if variable.name in INTEGER_CHOICES else 0), len(variable.choices)


def resolve_choice(values: dict, string_name: str, interface) -> tuple:
    """The chosen name of a choice: the Integer choice parameter when > 0, else the string parameter.

    For an Integer choice without a String twin (:data:`INTEGER_CHOICES`, e.g. ``contact``), ``string_name`` is
    the Integer parameter itself: its value 1, 2, ... (its start when absent from ``values``) names the choice.

    Parameters
    ----------
    values : dict
        Parameter values by name (the string parameter and, if present, its number).
    string_name : str
        A key of :data:`CHOICE_NUMBERS`.
    interface : tuple of Variable
        The FMU's contract (holds the choices).

    Returns
    -------
    (str or None, str or None)
        The chosen name, and a problem message (the name is None then).
    """
    if string_name in INTEGER_CHOICES:
        variable = by_name(interface)[string_name]
        number = values.get(string_name, variable.start)
        lo, hi = choice_range(variable)
        listed = ", ".join(f"{k} {n}" for k, n in enumerate(variable.choices, 1))
        if isinstance(number, bool) or not isinstance(number, int) or not lo <= number <= hi:
            return None, f"parameter {string_name}: must be an integer {lo}..{hi} ({listed}), got {number!r}"
        return variable.choices[number - 1], None
    number_name = CHOICE_NUMBERS[string_name]
    number = values.get(number_name, 0)
    if isinstance(number, bool) or not isinstance(number, int):
        return None, f"parameter {number_name}: must be an integer, got {number!r}"
    if number == 0:
        return values.get(string_name, by_name(interface)[string_name].start), None
    choices = by_name(interface)[number_name].choices
    if not 1 <= number <= len(choices):
        return None, f"parameter {number_name}: must be 0..{len(choices)}, got {number}"
    return choices[number - 1], None


def choice_parameters(string_name: str, value: str, interface) -> dict:
    """``{number parameter: k}`` when ``value`` is the k-th named choice, else ``{string_name: value}``.

    A system description built with this carries no String parameter for a named choice (fmpy's
    ``simulate_ssp`` and many importers cannot set Strings); a JSON route stays a string. For an Integer choice
    without a String twin (``contact``): ``{string_name: k}``.

    Raises
    ------
    UnknownNameError
        ``value`` is not a choice of an Integer choice without a String twin.
    """
    if string_name in INTEGER_CHOICES:
        choices = by_name(interface)[string_name].choices
        if value not in choices:
            raise UnknownNameError(f"unknown {string_name} {value!r}: use one of {', '.join(choices)}")
        return {string_name: choices.index(value) + 1}
    number_name = CHOICE_NUMBERS[string_name]
    choices = by_name(interface)[number_name].choices
    if value in choices:
        return {number_name: choices.index(value) + 1}
    return {string_name: value}


def _i(name, unit, description, start=0.0, type_="Real"):
    return Variable(name, type_, "input", unit, description, start)


def _o(name, unit, description, type_="Real"):
    return Variable(name, type_, "output", unit, description)


_PER_SECOND = {"1/m": "1/(m.s)", "rad": "rad/s", "m": "m/s", "rad/s": "rad/s^2", "m/s": "m/s^2"}


def _slopes(variables, make):
    """The first-order-hold slope variables of ``variables`` (see :data:`bogie_core.names.VEHICLE_INPUT_SLOPES`)."""
    by = {v.name: v for v in variables}
    return [make(SLOPE_PREFIX + n, _PER_SECOND[by[n].unit],
                 f"slope of {n} over the coming communication step, (value at its end - value now) / step; "
                 "zero holds the input over the step") for n in VEHICLE_REAL_INPUTS]


# ------------------------------------------------------------------------------------------- track
TRACK = tuple(
    [
        _p("route", "String", "", "route name (default, thesis-transition, reverse-curves, turnout) or a JSON route "
           "{\"sections\": [...]}", "default"),
        _p("irregularities", "String", "", "track irregularity PSD: none, thesis (Table 2.3) or fra1..fra6", "fra6"),
        _p("seed", "Integer", "", "seed of the irregularity synthesis", 1),
        _p("irregularity_scale", "Real", "1", "factor on the synthesised irregularities", 1.0),
        _p("irregularity_lead_in", "Real", "m", "length over which the irregularities rise from zero to full size "
           "(raised cosine from the leading wheelset's position at the start time: the vehicle starts on the design "
           "track); 0: at full size from the start", 0.0),
        _p("speed", "Real", "m/s", "vehicle speed", 30.0),
        _p("start_distance", "Real", "m", "arc length of the carbody centre at t = 0", 20.0),
        _p("a", "Real", "m", "half wheelset base of the vehicle", 1.25),
        _p("l0", "Real", "m", "half bogie-pivot distance of the vehicle", 8.75),
        _p("preview_distance", "Real", "m", "look-ahead of curvature_preview from the leading wheelset", 0.0),
        _p("min_wavelength", "Real", "m", "shortest irregularity wavelength synthesised", 1.5),
        _p("max_wavelength", "Real", "m", "longest irregularity wavelength synthesised", 300.0),
        _p("g", "Real", "m/s^2", "gravity for the cant deficiency", 9.81),
        _choice("route", ROUTE_CHOICES, "route"),
        _choice("irregularities", IRREGULARITY_CHOICES, "track irregularity PSD"),
        _p("communication_step", "Real", "s", "communication step the slope outputs are taken over at the start "
           "time (after each step: over the step just made, a fixed-step host assumed)", 0.01),
        _o("distance", "m", "arc length of the carbody centre"),
        _o("curvature", "1/m", "track curvature at the carbody centre (+ = left-hand curve)"),
        _o("curvature_preview", "1/m", "track curvature preview_distance ahead of the leading wheelset"),
        _o("cant", "rad", "track cant at the carbody centre"),
        _o("cant_deficiency", "rad", "cant deficiency v^2 kappa / g - cant at the carbody centre (Eq. 1-2)"),
    ]
    + [_o(f"curvature_{w}", "1/m", f"track curvature at wheelset {w[1]}") for w in WHEELSETS]
    + [_o(f"frame_yaw_{b}", "rad", f"yaw of body {b}'s local track frame relative to the carbody's")
       for b in BODIES_WITH_FRAMES]
    + [_o(f"frame_lateral_{b}", "m", f"lateral offset of body {b}'s local track frame in the carbody's")
       for b in BODIES_WITH_FRAMES]
    + [_o(f"frame_yaw_rate_{b}", "rad/s", f"rate of frame_yaw_{b}") for b in BODIES_WITH_FRAMES]
    + [_o(f"frame_lateral_rate_{b}", "m/s", f"rate of frame_lateral_{b}") for b in BODIES_WITH_FRAMES]
    + [_o(f"alignment_{w}", "m", f"track alignment irregularity at wheelset {w[1]} (Eq. 1-3)") for w in WHEELSETS]
    + [_o(f"crosslevel_{w}", "m", f"track cross-level irregularity z_c = (z_R - z_L)/2 at wheelset {w[1]} (Eq. 1-3)")
       for w in WHEELSETS]
)
TRACK = TRACK + tuple(_slopes(TRACK, _o))

# ----------------------------------------------------------------------------------------- vehicle
VEHICLE = tuple(
    [
        _p("preset", "String", "", "parameter preset: conventional, appendix-a, model-1-set-1, model-1-set-2, "
           "model-2-set-1, model-2-set-2", "model-2-set-2"),
        _p("overrides", "String", "", "parameter overrides NAME=VALUE separated by ';' (SI units)", ""),
        _p("speed", "Real", "m/s", "vehicle speed", 30.0),
        _p("conicity", "Real", "1", "equivalent conicity", 0.2),
        _p("start_distance", "Real", "m", "distance travelled at t = 0", 20.0),
        _p("initial_joint_b", "Integer", "", "joint B at t = 0: 0 free, 2 locked", JOINT_B_LOCKED),
        _p("lock_tolerance", "Real", "m", "joint B locks once the lever is within this of neutral at joint B "
           "(cored-pin clearance, Fig. 7.6)", 0.5e-3),
        _p("divergence_limit", "Real", "m", "|wheelset lateral displacement| beyond which the run stops as unstable",
           0.05),
        _choice("preset", PRESET_CHOICES, "parameter preset"),
        Variable("contact", "Integer", "parameter", "",
                 "wheel-rail contact model: 1 linear (the thesis's: conical wheels, linear Kalker creep, no flange), "
                 "2 nonlinear (conicity rising with the lateral displacement, flange spring beyond the flange "
                 "clearance, saturating creep; docs/nonlinear-contact.md)", CONTACT_LINEAR, CONTACT_CHOICES),
        _p("friction", "Real", "1", "wheel-rail friction coefficient mu of the nonlinear contact (creep "
           "saturation, Nadal limit); > 0", 0.3),
        _p("contact_overrides", "String", "", "further parameters of the nonlinear contact NAME=VALUE separated by "
           "';' (SI units): flange_stiffness, flange_angle, conicity_rise, tread_exponent, contact_angle_term (1/0)",
           ""),
        _p("contact_substeps", "Integer", "", "internal steps per communication step of the nonlinear contact "
           "(>= 1; the linear contact takes one exact step)", 1),
    ]
    + [_i(f"curvature_{w}", "1/m", f"track curvature at wheelset {w[1]}") for w in WHEELSETS]
    + [_i("cant_deficiency", "rad", "cant deficiency acting on every body")]
    + [_i(f"frame_yaw_{b}", "rad", f"yaw of body {b}'s local track frame relative to the carbody's")
       for b in BODIES_WITH_FRAMES]
    + [_i(f"frame_lateral_{b}", "m", f"lateral offset of body {b}'s local track frame in the carbody's")
       for b in BODIES_WITH_FRAMES]
    + [_i(f"frame_yaw_rate_{b}", "rad/s", f"rate of frame_yaw_{b}") for b in BODIES_WITH_FRAMES]
    + [_i(f"frame_lateral_rate_{b}", "m/s", f"rate of frame_lateral_{b}") for b in BODIES_WITH_FRAMES]
    + [_i(f"alignment_{w}", "m", f"track alignment irregularity at wheelset {w[1]}") for w in WHEELSETS]
    + [_i(f"crosslevel_{w}", "m", f"track cross-level irregularity z_c at wheelset {w[1]}") for w in WHEELSETS]
    + [_i(f"jointB_command_{s}", "", f"joint-B command of lever {s}: 0 free, 1 restore then lock",
          COMMAND_LOCK, "Integer") for s in LEVER_SLOTS]
    + [_i(f"restoring_force_{s}", "N", f"restoring force at joint B of lever {s} (d from joint A), "
          "positive turning the lever positive") for s in LEVER_SLOTS]
    + _slopes([v for v in TRACK if v.causality == "output"], lambda n, u, d: _i(n, u, d))
    + [_o(d, "m" if d.startswith("y") else "rad", f"coordinate {d} relative to its local track frame (Eq. 2-27)")
       for d in DOFS]
    + [_o(f"lateral_displacement_{w}", "m", f"wheelset {w[1]} lateral displacement from the track centre")
       for w in WHEELSETS]
    + [_o(f"attack_angle_{w}", "rad", f"wheelset {w[1]} attack angle") for w in WHEELSETS]
    + [_o(f"creepage_{w}", "1", f"wheelset {w[1]} resultant creepage") for w in WHEELSETS]
    + [_o(f"flange_margin_{w}", "m", f"wheelset {w[1]} flange clearance minus |lateral displacement|")
       for w in WHEELSETS]
    + [_o(f"flange_force_{w}", "N", f"wheelset {w[1]} flange force, flange stiffness x (|lateral displacement| - "
          "flange clearance) beyond the clearance (0 with the linear contact, which has no flange)")
       for w in WHEELSETS]
    + [_o(f"flange_contact_{w}", "", f"wheelset {w[1]} beyond its flange clearance: 1 in flange contact, else 0 "
          "(with the linear contact: 1 where the linear model is outside its validity)", "Integer")
       for w in WHEELSETS]
    + [_o(f"lateral_wheel_force_{w}", "N", f"wheelset {w[1]} lateral force Y of its flanging wheel on the rail "
          "(the larger of the two wheels' outward forces; contact forces of the chosen contact model)")
       for w in WHEELSETS]
    + [_o(f"vertical_wheel_force_{w}", "N", f"wheelset {w[1]} vertical force Q of its flanging wheel (the static "
          "wheel load: the model has no load transfer)") for w in WHEELSETS]
    + [_o(f"derailment_quotient_{w}", "1", f"wheelset {w[1]} derailment quotient Y/Q of its flanging wheel "
          "(against the Nadal limit of the flange angle)") for w in WHEELSETS]
    + [_o(f"lever_angle_{s}", "rad", f"angle psi_L of lever {s} relative to its bogie frame") for s in LEVER_SLOTS]
    + [_o(f"jointB_state_{s}", "", f"joint B of lever {s}: 0 free, 1 restoring, 2 locked", "Integer")
       for s in LEVER_SLOTS]
    + [_o(f"jointB_force_{s}", "N", f"force at joint B of lever {s}: restoring force, or the pin force T when locked")
       for s in LEVER_SLOTS]
    + [_o(f"pin_force_in_{s}", "N", f"force to push the pin of lever {s} in, Eq. (7-1a)") for s in LEVER_SLOTS]
    + [_o(f"pin_force_out_{s}", "N", f"force to pull the pin of lever {s} out, Eq. (7-1b)") for s in LEVER_SLOTS]
    + [_o(f"acceleration_{p}", "m/s^2", f"carbody lateral acceleration at point {p} (Eq. 5-1), in the local track "
          "frame (the steady unbalanced part g*phi_d is not included)") for p in POINTS]
    + [_o(f"stroke_primary_{w}", "m", f"primary lateral stroke at wheelset {w[1]}") for w in WHEELSETS]
    + [_o("stroke_secondary_TL", "m", "secondary lateral stroke, leading bogie"),
       _o("stroke_secondary_TR", "m", "secondary lateral stroke, trailing bogie"),
       _o("relative_yaw_TL", "rad", "yaw of the leading bogie frame relative to the carbody (the controller's "
          "sensor, Sec. 7.1.3)"),
       _o("relative_yaw_TR", "rad", "yaw of the trailing bogie frame relative to the carbody"),
       _o("distance", "m", "distance travelled")]
)

# -------------------------------------------------------------------------------------- controller
CONTROLLER = tuple(
    [
        _p("actuator_capacity", "Real", "N", "largest restoring force the actuator can apply at joint B", 30e3),
        _p("restoring_gain", "Real", "N/m", "restoring force per metre of joint-B displacement (d * psi_L)", 4e6),
        _p("d", "Real", "m", "distance from joint A to joint B", 0.5),
        _i("relative_yaw_TL", "rad", "leading bogie yaw relative to the carbody"),
        _i("relative_yaw_TR", "rad", "trailing bogie yaw relative to the carbody"),
        _i("curvature_preview", "1/m", "track curvature ahead (map/preview controllers)"),
    ]
    + [_i(f"lever_angle_{s}", "rad", f"angle of lever {s}") for s in LEVER_SLOTS]
    + [_i(f"jointB_state_{s}", "", f"joint-B state of lever {s} (0 free, 1 restoring, 2 locked)", JOINT_B_LOCKED,
          "Integer") for s in LEVER_SLOTS]
    + [_o(f"jointB_command_{s}", "", f"joint-B command of lever {s}: 0 free, 1 restore then lock", "Integer")
       for s in LEVER_SLOTS]
    + [_o(f"restoring_force_{s}", "N", f"restoring force at joint B of lever {s}") for s in LEVER_SLOTS]
    + [_o("mode_TL", "", "mode of the leading bogie: 0 conventional (locked), 1 perfect steering (free), 2 restoring",
          "Integer"),
       _o("mode_TR", "", "mode of the trailing bogie: 0 conventional, 1 perfect steering, 2 restoring", "Integer")]
)

INTERFACES = {"track": TRACK, "vehicle": VEHICLE, "controller": CONTROLLER}


def by_name(interface) -> dict:
    """Map variable name -> Variable."""
    return {v.name: v for v in interface}


def default_connections():
    """The connections of the standard track-vehicle-controller system.

    Returns
    -------
    list of (source_component, source_variable, target_component, target_variable)
    """
    vehicle_inputs = {v.name for v in VEHICLE if v.causality == "input"}
    conns = [("track", v.name, "vehicle", v.name) for v in TRACK
             if v.causality == "output" and v.name in vehicle_inputs]
    conns.append(("track", "curvature_preview", "controller", "curvature_preview"))
    for name in ("relative_yaw_TL", "relative_yaw_TR"):
        conns.append(("vehicle", name, "controller", name))
    for s in LEVER_SLOTS:
        conns.append(("vehicle", f"lever_angle_{s}", "controller", f"lever_angle_{s}"))
        conns.append(("vehicle", f"jointB_state_{s}", "controller", f"jointB_state_{s}"))
        conns.append(("controller", f"jointB_command_{s}", "vehicle", f"jointB_command_{s}"))
        conns.append(("controller", f"restoring_force_{s}", "vehicle", f"restoring_force_{s}"))
    return conns


def interface_table_markdown() -> str:
    """Markdown tables of the three interfaces (for the README)."""
    lines = []
    for fmu, interface in INTERFACES.items():
        lines += [f"### {fmu}", "", "| variable | causality | type | unit | description |", "|---|---|---|---|---|"]
        for v in interface:
            lines.append(f"| `{v.name}` | {v.causality} | {v.type} | {v.unit} | {v.description} |")
        lines.append("")
    return "\n".join(lines)


def _check_vehicle_input_order():
    real_inputs = tuple(v.name for v in VEHICLE if v.causality == "input" and v.type == "Real")
    names = real_inputs[:len(VEHICLE_REAL_INPUTS)]
    if names != VEHICLE_REAL_INPUTS:  # the vehicle's (37,) input vector is read in this order
        raise AssertionError(f"vehicle contract inputs {names} differ from names.VEHICLE_REAL_INPUTS")
    slopes = tuple(n for n in real_inputs if n.startswith(SLOPE_PREFIX))
    if slopes != VEHICLE_INPUT_SLOPES:  # the (37,) slope vector is read in this order
        raise AssertionError(f"vehicle contract slope inputs {slopes} differ from names.VEHICLE_INPUT_SLOPES")


_check_vehicle_input_order()
