"""Built-in co-simulation scenarios (system descriptions) and what a run of one reports.

``default``: the README's main job. A Model II Set 2 vehicle with the
curve-detection controller (a) runs over straight -> cubic-parabola transition
-> 305 m left curve with 0.1 rad cant -> transition -> straight (the ``default``
route of :mod:`track_fmu.routes`) on FRA class-6 irregularities, at 80 km/h:
a cant deficiency of about 0.065 rad (~94 mm on standard gauge) on the curve.
Joint B starts locked (conventional form), unlocks on the curve and relocks
after the exit.

The communication step is :data:`DEFAULT_STEP_SIZE` (10 ms) with first-order-hold
track inputs (the track sends each input's slope over the coming step, the vehicle
integrates them as linear within it): over the default route its peaks are within
0.25 % of a 0.25 ms run (issue 9). ``step_size=1e-3`` is the former 1 ms mode and
``input_hold="zero-order"`` leaves the slopes unconnected (inputs held over a step).

This is the layer that knows the vehicle: the track takes the vehicle's
geometry (half wheelset base ``a`` and half bogie-pivot distance ``l0``, after
the overrides) and a system whose track disagrees with its vehicle is refused
(:func:`geometry_problems`); :func:`run_system` runs a system with the
per-vehicle summary (largest wheelset displacement and attack angle in mm and
mrad, the controller's mode changes and the joint-B changes), the one place
where those units appear in the co-simulation.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from bogie.cosim.build import DEFAULT_DEST
from bogie.cosim.master import Master
from bogie.cosim.system import Component, Connection, SystemDescription, component_interfaces
from bogie.units import KMH, KN, MM, MRAD
from bogie_core.contracts import TRACK, VEHICLE, by_name, choice_parameters, default_connections, resolve_choice
from bogie_core.contracts import CONTACT_CHOICES, FMI_INTEGER_MAX
from bogie_core.errors import BogieError, ParameterError, RouteError, SystemDescriptionError
from bogie_core.names import BOGIES, JOINT_B_LOCKED, LEVER_SLOTS, SLOPE_PREFIX, WHEELSETS
from track_fmu.routes import parse_route
from vehicle_fmu.parameters import parse_overrides, vehicle_parameters

DEFAULT_SPEED = 80.0 * KMH  # m/s
VEHICLE_PRESET = by_name(VEHICLE)["preset"].start  # the default vehicle preset (the vehicle contract's)
#: The default communication step [s]: the track contract's ``communication_step`` start (the SSD's and the FMUs'
#: DefaultExperiment are written from it).
DEFAULT_STEP_SIZE = by_name(TRACK)["communication_step"].start
#: The Gauss-Seidel order of the standard system. The controller steps first (the vehicle then sees the commands
#: and forces it has just computed from the vehicle's outputs at the start of the step) and the track last: the
#: track is a function of time, so stepped first it would hand the vehicle its values and slopes at the *end*
#: of the step, which a first-order hold takes as those at its start (a whole step late).
GAUSS_SEIDEL_ORDER = ("controller", "vehicle", "track")
#: Input holds of :func:`standard_system`: with the slope connections or without them.
INPUT_HOLDS = ("first-order", "zero-order")
CONTROLLER_FMUS = {
    "curve-detection": "ControllerCurveDetection.fmu",
    "always-locked": "ControllerAlwaysLocked.fmu",
    "always-free": "ControllerAlwaysFree.fmu",
    "curvature-preview": "ControllerCurvaturePreview.fmu",
}
#: the track parameters that are the vehicle's geometry (names of the vehicle parameters too) [m]
GEOMETRY = ("a", "l0")


def vehicle_geometry(preset: str, overrides: str = "") -> dict:
    """The vehicle's ``a`` and ``l0`` [m] from its preset and ``NAME=VALUE;...`` overrides (as the FMU takes them).

    Raises
    ------
    BogieError
        An unknown preset or parameter, or an invalid value (what the vehicle FMU would refuse).
    """
    params = vehicle_parameters(preset, parse_overrides(overrides))
    return {name: float(getattr(params, name)) for name in GEOMETRY}


def standard_system(fmu_dir=DEFAULT_DEST, *, name="system", route="default", irregularities="fra6", seed=1,
                    speed=DEFAULT_SPEED, conicity=0.2, preset=VEHICLE_PRESET, overrides="", controller="curve-detection",
                    start_distance=20.0, stop_time=None, step_size=DEFAULT_STEP_SIZE, algorithm="jacobi",
                    input_hold="first-order", initial_joint_b=JOINT_B_LOCKED, contact="linear", friction=None,
                    contact_overrides="", contact_substeps=None, irregularity_lead_in=0.0, track_extra=None,
                    vehicle_extra=None, controller_extra=None):
    """A track + vehicle + controller system with the contract's standard connections.

    The track gets the vehicle's ``a`` and ``l0`` (see :func:`vehicle_geometry`; when the vehicle's parameters
    are invalid they are left to the vehicle FMU to refuse).

    Parameters
    ----------
    fmu_dir : path
        Folder with the built FMUs (``bogie build-fmus``).
    controller : str
        A key of :data:`CONTROLLER_FMUS` or a path to any FMU with the controller interface.
    stop_time : float, optional
        Default: until the carbody is 30 m short of the route's end.
    step_size : float
        Communication step [s]; the track's slopes at the start time are taken over it.
    input_hold : {"first-order", "zero-order"}
        "first-order" connects the track's slope outputs to the vehicle (inputs linear within a step),
        "zero-order" leaves them unconnected (inputs held over a step).
    contact : {"linear", "nonlinear"}
        The vehicle's wheel-rail contact model (its parameter ``contact``; issue 12). "linear" sets no parameter:
        the system is exactly the one of before the choice existed.
    friction : float, optional
        Friction coefficient [-] of the nonlinear contact (default: the FMU's, 0.3).
    contact_overrides : str
        ``NAME=VALUE;...`` of the nonlinear contact's other parameters (SI units).
    contact_substeps : int, optional
        Internal steps of the nonlinear contact per communication step (default: the FMU's, 1).
    irregularity_lead_in : float
        Length [m] over which the irregularities rise from zero to full size from the leading wheelset's
        start position (the track's ``irregularity_lead_in``): the vehicle starts on the design track instead
        of off the irregular rails' centre line. 0 (default) sets no parameter: the system of before.

    Raises
    ------
    ParameterError
        An unknown ``input_hold`` or ``contact``.
    SystemDescriptionError
        A bad route (for the default stop time), or ``track_extra`` giving the track another geometry than the
        vehicle's (see :func:`geometry_problems`).
    """
    if input_hold not in INPUT_HOLDS:
        raise ParameterError([f"input_hold must be one of {', '.join(INPUT_HOLDS)}, got {input_hold!r}"])
    if contact not in CONTACT_CHOICES:
        raise ParameterError([f"contact must be one of {', '.join(CONTACT_CHOICES)}, got {contact!r}"])
    contact_values = {} if contact == "linear" else choice_parameters("contact", contact, VEHICLE)
    for key, value in (("friction", friction), ("contact_substeps", contact_substeps),
                       ("contact_overrides", contact_overrides or None)):
        if value is not None:
            contact_values[key] = value
    fmu_dir = Path(fmu_dir)
    if stop_time is None:
        try:
            length = parse_route(route).length
        except RouteError as exc:
            raise SystemDescriptionError([f"track route: {p}" for p in exc.problems]) from None
        # the first grid time t0 + n*h at or after the carbody is 30 m short of the end (on the step grid)
        stop_time = max(1, math.ceil((length - 30.0 - start_distance) / speed / step_size - 1e-9)) * step_size
    try:
        geometry = vehicle_geometry(preset, overrides)
    except BogieError:  # the vehicle FMU names it when the run starts
        geometry = {}
    ctrl_path = Path(controller) if (controller not in CONTROLLER_FMUS) else fmu_dir / CONTROLLER_FMUS[controller]
    # named choices go by their Integer parameters (route_number...): tools that cannot set Strings run the
    # exported SSP as it is; a JSON route and non-empty overrides stay strings
    track = Component("track", str(fmu_dir / "BogieTrack.fmu"), {
        **choice_parameters("route", route, TRACK), **choice_parameters("irregularities", irregularities, TRACK),
        "seed": seed, "speed": speed, "start_distance": start_distance, "communication_step": step_size, **geometry,
        **({"irregularity_lead_in": irregularity_lead_in} if irregularity_lead_in else {}),
        **(track_extra or {})}, "track")
    vehicle = Component("vehicle", str(fmu_dir / "BogieVehicle.fmu"), {
        **choice_parameters("preset", preset, VEHICLE), **({"overrides": overrides} if overrides else {}),
        "speed": speed, "conicity": conicity, "start_distance": start_distance, "initial_joint_b": initial_joint_b,
        **contact_values, **(vehicle_extra or {})}, "vehicle")
    ctrl = Component("controller", str(ctrl_path), dict(controller_extra or {}), "controller")
    conns = [Connection(*c) for c in default_connections()
             if input_hold == "first-order" or not c[3].startswith(SLOPE_PREFIX)]
    system = SystemDescription(name=name, components=(track, ctrl, vehicle), connections=tuple(conns),
                               step_size=step_size, stop_time=stop_time, start_time=0.0, algorithm=algorithm,
                               order=GAUSS_SEIDEL_ORDER if algorithm == "gauss-seidel" else None)
    problems = geometry_problems(system, {"track": "track", "vehicle": "vehicle", "controller": "controller"})
    if problems:
        raise SystemDescriptionError(problems, f"system {name!r}")
    return system


#: The run options :func:`parameter_problems` checks, with their units: the one list the CLI and
#: :func:`run_system` share (the vehicle's own parameters are checked by :func:`vehicle_fmu.parameters.
#: vehicle_parameters`, the plausibility of speed and conicity by :data:`bogie.analysis.limits.LIMITS`).
RUN_OPTIONS = {"speed": "m/s", "conicity": "1", "preset": "", "overrides": "", "seed": "1",
               "step_size": "s", "stop_time": "s", "output_interval": "s", "contact": "", "friction": "1",
               "contact_overrides": "", "contact_substeps": "1", "irregularity_lead_in": "m"}
#: the vehicle parameters of the contact model (checked by :func:`vehicle_fmu.contact_choice.contact_setting`)
CONTACT_OPTIONS = ("contact", "friction", "contact_overrides", "contact_substeps")


def parameter_problems(values: dict, labels: dict | None = None, start_time: float = 0.0) -> list:
    """Every problem of a run's options, before anything is written or any FMU is loaded (issue 10, 9 and 12).

    Parameters
    ----------
    values : dict
        Some of :data:`RUN_OPTIONS`: ``speed`` [m/s], ``conicity`` [1], ``preset`` and ``overrides`` (the
        vehicle's, as the FMU takes them), ``seed``, ``step_size``, ``stop_time``, ``output_interval`` [s],
        the contact model's ``contact`` (a name, linear or nonlinear, or the FMU's number), ``friction``,
        ``contact_overrides`` and ``contact_substeps`` (as the FMU takes them). Missing or None entries are not
        checked.
    labels : dict, optional
        How to name each option in the messages (the CLI gives ``--speed-kmh``...).
    start_time : float
        The run's start [s] (for the step grid of ``stop_time``).

    Returns
    -------
    list of str
        Every problem at once, each naming its option; empty when all hold.
    """
    from bogie.analysis.limits import LIMITS
    from bogie.cosim.system import step_grid_problems

    labels = labels or {}
    label = lambda name: labels.get(name, name)  # noqa: E731
    problems = []

    def number(name, positive=True):
        v = values.get(name)
        if v is None:
            return None
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or (positive and v <= 0):
            problems.append(f"{label(name)} must be a finite number{' > 0' if positive else ''}, got {v!r}")
            return None
        return float(v)

    speed = number("speed")
    if speed is not None:
        p = LIMITS["speed_kmh"].problem(speed / KMH, label("speed"))
        if p:
            problems.append(p)
    conicity = number("conicity")
    if conicity is not None:
        p = LIMITS["conicity"].problem(conicity, label("conicity"))
        if p:
            problems.append(p)
    if values.get("preset") is not None or values.get("overrides"):
        try:
            vehicle_parameters(values.get("preset") or VEHICLE_PRESET, parse_overrides(values.get("overrides") or ""))
        except BogieError as exc:
            problems.extend(f"{label('preset')}/{label('overrides')}: {p}" if not isinstance(exc, ParameterError)
                            else p for p in (getattr(exc, "problems", None) or [str(exc)]))
    seed = values.get("seed")
    if seed is not None:
        problems.extend(seed_problems(seed, label("seed")))
    step, stop = number("step_size"), number("stop_time")
    if stop is not None:
        p = LIMITS["stop_time"].problem(stop - start_time, label("stop_time"))
        if p:
            problems.append(p)
    if speed is not None and stop is not None:
        p = LIMITS["run_distance"].problem(speed * (stop - start_time),
                                           f"the run's distance ({label('speed')} x {label('stop_time')})")
        if p:
            problems.append(p)
    if step is not None and stop is not None:
        problems.extend(p.replace("step_size:", f"{label('step_size')}:")
                        .replace("stop_time:", f"{label('stop_time')}:")
                        for p in step_grid_problems(start_time, stop, step))
    problems.extend(_contact_problems(values, label))
    lead_in = values.get("irregularity_lead_in")
    if lead_in is not None and not (isinstance(lead_in, (int, float)) and not isinstance(lead_in, bool)
                                    and math.isfinite(lead_in) and lead_in >= 0):
        problems.append(f"{label('irregularity_lead_in')} must be a finite number >= 0 [m], got {lead_in!r}")
    interval = number("output_interval")
    if interval is not None and step is not None:
        n = interval / step
        if n < 1 - 1e-9 or abs(n - round(n)) > 1e-9 * max(1.0, n):
            problems.append(f"{label('output_interval')} = {interval!r} s must be a whole number of steps of "
                            f"{step!r} s (the rows are written every n-th step)")
    return problems


def _contact_problems(values, label) -> list:
    """The problems of the contact options among ``values`` (as the vehicle FMU would refuse them)."""
    from vehicle_fmu.contact_choice import contact_parameter_problems

    given = {k: values[k] for k in CONTACT_OPTIONS if values.get(k) is not None}
    if not given:
        return []
    if isinstance(given.get("contact"), str):
        if given["contact"] not in CONTACT_CHOICES:
            return [f"{label('contact')} must be one of {', '.join(CONTACT_CHOICES)}, got {given['contact']!r}"]
        given["contact"] = choice_parameters("contact", given["contact"], VEHICLE)["contact"]
    out = []
    for p in contact_parameter_problems(given):
        for name in CONTACT_OPTIONS:
            if p.startswith(f"parameter {name}:") and label(name) != name:
                p = f"{label(name)}:{p[len(f'parameter {name}:'):]}"
        out.append(p)
    return out


def seed_problems(seed, label="seed") -> list:
    """The problem of an irregularity seed outside the FMI Integer range 0 .. :data:`FMI_INTEGER_MAX` (a seed
    would wrap to 32 bits in the FMU and silently repeat another seed's results, issue 10 item 8)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= FMI_INTEGER_MAX:
        return [f"{label} must be an integer within 0 .. {FMI_INTEGER_MAX} (an FMI Integer), got {seed!r}"]
    return []


def system_parameter_problems(system, interfaces=None) -> list:
    """:func:`parameter_problems` of every vehicle's and track's parameters of ``system`` and of its step grid."""
    interfaces = component_interfaces(system) if interfaces is None else interfaces
    problems = []
    for c in system.components:
        interface = interfaces.get(c.name)
        if interface not in ("vehicle", "track"):
            continue
        values = {k: c.parameters[k] for k in ("speed", "conicity", "overrides", "seed") if k in c.parameters}
        if interface == "vehicle":
            values.update({k: c.parameters[k] for k in CONTACT_OPTIONS if k in c.parameters})
        if interface == "vehicle" and ("preset" in c.parameters or "preset_number" in c.parameters):
            preset, problem = resolve_choice(c.parameters, "preset", VEHICLE)
            if problem:
                problems.append(f"component {c.name!r}: {problem}")
            else:
                values["preset"] = preset
        if interface == "track":
            values.pop("overrides", None)
            if isinstance(system.stop_time, (int, float)) and isinstance(system.start_time, (int, float)):
                values["stop_time"] = system.stop_time  # the distance the track tabulates
        problems.extend(f"component {c.name!r}: {p}"
                        for p in parameter_problems(values, start_time=getattr(system, "start_time", 0.0)))
    return problems


def default_scenario(fmu_dir=DEFAULT_DEST, **changes):
    """The README's main job (see the module docstring); keyword arguments override :func:`standard_system`'s."""
    return standard_system(fmu_dir, name="default", **changes)


SCENARIOS = {"default": default_scenario}


def with_controller(system, controller_path):
    """The same system with another controller FMU in the controller's place (the swap the users do).

    The controller is the component with the controller interface (declared or matched), else the one named
    ``controller``.

    Raises
    ------
    SystemDescriptionError
        When the system has no controller.
    """
    interfaces = component_interfaces(system)
    targets = ({n for n, i in interfaces.items() if i == "controller"}
               or {c.name for c in system.components if c.name == "controller"})
    if not targets:
        raise SystemDescriptionError([f"system {system.name!r} has no controller component to replace"])
    comps = tuple(replace(c, fmu_path=str(controller_path), interface="controller") if c.name in targets else c
                  for c in system.components)
    return replace(system, components=comps)


# ----------------------------------------------------------------------------- checks and summary
def geometry_problems(system, interfaces=None) -> list:
    """Every track whose ``a`` or ``l0`` differs from the vehicle it feeds (an empty list when they agree).

    A track component (interface ``track``) connected to a vehicle component (interface ``vehicle``) must
    have the vehicle's geometry: the track's values (its parameters, else the contract's start values) against
    the vehicle's preset and overrides (:func:`vehicle_geometry`). A vehicle whose parameters are invalid is
    left to the vehicle FMU to refuse.
    """
    interfaces = component_interfaces(system) if interfaces is None else interfaces
    track_start, vehicle_start = by_name(TRACK), by_name(VEHICLE)
    pairs = {(c.start_component, c.end_component) for c in system.connections
             if interfaces.get(c.start_component) == "track" and interfaces.get(c.end_component) == "vehicle"}
    problems = []
    for track_name, vehicle_name in sorted(pairs):
        track, vehicle = system.component(track_name), system.component(vehicle_name)
        preset, problem = resolve_choice(vehicle.parameters, "preset", VEHICLE)  # preset_number > 0 first
        overrides = vehicle.parameters.get("overrides", vehicle_start["overrides"].start)
        if problem:
            continue
        try:
            want = vehicle_geometry(preset, overrides)
        except BogieError:
            continue
        for name in GEOMETRY:
            got = track.parameters.get(name, track_start[name].start)
            if got != want[name]:
                problems.append(f"component {track_name!r}: track parameter {name} = {got!r} m differs from "
                                f"{name} = {want[name]!r} m of vehicle {vehicle_name!r} (preset {preset!r}"
                                f"{f', overrides {overrides!r}' if overrides else ''}); give the track the "
                                f"vehicle's {' and '.join(GEOMETRY)}")
    return problems


def vehicle_monitor(system, interfaces) -> list:
    """The variables a run of ``system`` follows every step: per vehicle the wheelset displacements, attack
    angles, joint-B states, flange contact flags and flange forces, and with the nonlinear contact the
    derailment quotients (a vehicle FMU without the contact outputs is followed without them), per controller
    the bogie modes."""
    names = {"vehicle": [f"lateral_displacement_{w}" for w in WHEELSETS] + [f"attack_angle_{w}" for w in WHEELSETS]
             + [f"jointB_state_{s}" for s in LEVER_SLOTS] + [f"flange_contact_{w}" for w in WHEELSETS]
             + [f"flange_force_{w}" for w in WHEELSETS],
             "controller": [f"mode_{b}" for b in BOGIES]}
    out = [f"{c.name}.{n}" for c in system.components for n in names.get(interfaces.get(c.name), ())]
    # Y/Q is computed on read (the contact forces at the state): followed every step only with the nonlinear
    # contact, where it is the derailment criterion; with the linear one (no flange) it would cost a contact
    # evaluation every step for a figure the linear model cannot support
    for c in system.components:
        if interfaces.get(c.name) == "vehicle" and resolve_choice(c.parameters, "contact", VEHICLE)[0] == "nonlinear":
            out += [f"{c.name}.derailment_quotient_{w}" for w in WHEELSETS]
    return out


def vehicle_summary(summary: dict, interfaces: dict) -> dict:
    """The per-vehicle entries of a run's summary, from the master's ``max_abs`` and ``changes``.

    Parameters
    ----------
    summary : dict
        The master's summary: ``max_abs``, ``changes`` and, for the flange-contact time, ``start_time_s`` and
        ``simulated_time_s``.
    interfaces : dict
        Component name -> interface name.

    Returns
    -------
    dict
        ``max_abs_lateral_displacement_mm`` and ``max_abs_attack_angle_mrad`` (the largest over every vehicle's
        wheelsets) when a vehicle was monitored, ``mode_changes`` (controllers' ``mode_*``) and
        ``joint_b_changes`` (vehicles' ``jointB_state_*``), each a list of {time_s, variable, from, to}; with the
        vehicles' contact outputs (issue 12) ``flange_contact_time_s`` (:func:`flange_contact_time`),
        ``max_flange_force_kN`` and ``max_derailment_quotient`` (the largest of any wheelset at any communication
        point; with the linear contact the flange force is 0, the flag marks where the linear model is beyond
        its flange clearance and Y/Q is not followed: None, see :func:`vehicle_monitor`).
    """
    def belongs(entry, interface, prefix):  # "component.variable" of a component with that interface
        component, _, variable = entry.partition(".")
        return interfaces.get(component) == interface and variable.startswith(prefix)

    mx, changes = summary.get("max_abs", {}), summary.get("changes", [])
    out = {"mode_changes": [c for c in changes if belongs(c["variable"], "controller", "mode_")],
           "joint_b_changes": [c for c in changes if belongs(c["variable"], "vehicle", "jointB_state_")]}
    times = summary.get("max_abs_time_s", {})

    def largest(prefix, key, at_key, unit):  # the largest peak of the vehicles' outputs prefix*, where and when
        peaks = [(v, k) for k, v in mx.items() if belongs(k, "vehicle", prefix)]
        if not peaks:
            return False
        value, name = max(peaks)
        out[key] = value / unit
        if name in times:
            out[at_key] = {"time_s": times[name], "variable": name}
        return True

    largest("lateral_displacement_", "max_abs_lateral_displacement_mm", "max_abs_lateral_displacement_at", MM)
    largest("attack_angle_", "max_abs_attack_angle_mrad", "max_abs_attack_angle_at", MRAD)
    if largest("flange_force_", "max_flange_force_kN", "max_flange_force_at", KN):  # a vehicle with contact outputs
        start = summary.get("start_time_s", 0.0)
        out["flange_contact_time_s"] = flange_contact_time(
            [c for c in changes if belongs(c["variable"], "vehicle", "flange_contact_")], start,
            start + summary.get("simulated_time_s", 0.0))
        if not largest("derailment_quotient_", "max_derailment_quotient", "max_derailment_quotient_at", 1.0):
            out["max_derailment_quotient"] = None
    return out


def flange_contact_time(changes, start_time: float, end_time: float) -> float:
    """Time [s] with any of the flags of ``changes`` nonzero, from their changes (the master's monitor).

    Parameters
    ----------
    changes : list of dict
        {time_s, variable, from, to} of the flange-contact flags, in time order: a flag is nonzero from the
        communication point where it changes to nonzero until the one where it changes back (or ``end_time``);
        a flag whose first change is from nonzero was nonzero from ``start_time``.
    start_time, end_time : float
        The run's start and the time of its last communication point [s].

    Returns
    -------
    float
        The length of the union of those intervals [s]: the number of communication points with a wheelset in
        flange contact times the step (the last point excepted).
    """
    state, events = {}, []
    for c in changes:
        var = c["variable"]
        if var not in state:
            state[var] = c["from"] != 0
            if state[var]:
                events.append((start_time, var, True))
        on = c["to"] != 0
        if on != state[var]:
            events.append((c["time_s"], var, on))
            state[var] = on
    total, active, since = 0.0, set(), None
    for t, var, on in sorted(events, key=lambda e: e[0]):
        if on:
            if not active:
                since = t
            active.add(var)
        else:
            active.discard(var)
            if not active and since is not None:
                total += t - since
                since = None
    if active and since is not None:
        total += end_time - since
    return round(total, 9)


def input_hold(system) -> str:
    """"first-order" when a connection of ``system`` carries a slope variable
    (:data:`bogie_core.names.SLOPE_PREFIX`), else "zero-order": how the consumers see their inputs within a step."""
    return ("first-order" if any(c.end_variable.startswith(SLOPE_PREFIX) for c in system.connections)
            else "zero-order")


def run_system(system, out_dir, **master_options):
    """Check the geometry, then run ``system`` with the :class:`~bogie.cosim.master.Master` and the per-vehicle
    summary (:func:`vehicle_summary`) and its :func:`input_hold`; keyword arguments go to the master
    (``output_interval``, ``record``, ``progress``, ``overwrite``, ``outputs``).

    Returns
    -------
    RunResult

    Raises
    ------
    SystemDescriptionError
        Every problem of :func:`system_parameter_problems` (implausible speed, conicity, seed, run length...),
        :func:`geometry_problems` and :func:`~bogie.cosim.system.check_system`, before any FMU is loaded.
    ParameterError
        ``out_dir`` not empty and ``overwrite=False`` (see :class:`~bogie.cosim.master.Master`).
    CoSimulationError
        An FMU failed (the summary and the rows computed so far are written).
    """
    interfaces = component_interfaces(system)
    problems = system_parameter_problems(system, interfaces) + geometry_problems(system, interfaces)
    if problems:
        raise SystemDescriptionError(problems, f"system {system.name!r}")
    hold = input_hold(system)
    contact = contact_models(system, interfaces)
    limit = nadal_limit_of(system, interfaces)
    extra = {"input_hold": hold, **({"contact": contact} if contact is not None else {}),
             **({"nadal_limit": limit} if limit is not None else {})}
    return Master(system, out_dir, monitor=vehicle_monitor(system, interfaces),
                  summarise=lambda summary: {**vehicle_summary(summary, interfaces), **extra},
                  **master_options).run()


def nadal_limit_of(system, interfaces=None):
    """Nadal's Y/Q limit [-] of the vehicles of ``system`` with the nonlinear contact (the lowest, if their
    flange angles or friction differ; :func:`vehicle_fmu.contact.nadal_limit`); None without one.

    The parameters were checked before (:func:`system_parameter_problems`)."""
    from vehicle_fmu.contact import nadal_limit
    from vehicle_fmu.contact_choice import contact_setting

    interfaces = component_interfaces(system) if interfaces is None else interfaces
    limits = []
    for c in system.components:
        if interfaces.get(c.name) == "vehicle":
            contact, _ = contact_setting(c.parameters)
            if contact is not None:
                limits.append(nadal_limit(contact.flange_angle, contact.friction))
    return min(limits) if limits else None


def contact_models(system, interfaces=None):
    """The contact model (linear, nonlinear) of the vehicles of ``system``: one name when they share it, else
    {component: name}; None without a vehicle."""
    interfaces = component_interfaces(system) if interfaces is None else interfaces
    models = {}
    for c in system.components:
        if interfaces.get(c.name) == "vehicle":
            name, problem = resolve_choice(c.parameters, "contact", VEHICLE)
            models[c.name] = problem or name
    if not models:
        return None
    names = set(models.values())
    return names.pop() if len(names) == 1 else models
