"""Built-in co-simulation scenarios (system descriptions), each defined once here.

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
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from bogie.cosim.build import DEFAULT_DEST
from bogie_core.contracts import JOINT_B_LOCKED, default_connections
from bogie_core.errors import ParameterError
from bogie_core.names import SLOPE_PREFIX

DEFAULT_SPEED = 80.0 / 3.6  # m/s
#: The default communication step [s] (the one source: the SSD's DefaultExperiment is written from it).
DEFAULT_STEP_SIZE = 0.01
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


def standard_system(fmu_dir=DEFAULT_DEST, *, name="system", route="default", irregularities="fra6", seed=1,
                    speed=DEFAULT_SPEED, conicity=0.2, preset="model-2-set-2", overrides="", controller="curve-detection",
                    start_distance=20.0, stop_time=None, step_size=DEFAULT_STEP_SIZE, algorithm="jacobi",
                    input_hold="first-order", initial_joint_b=JOINT_B_LOCKED, track_extra=None, vehicle_extra=None,
                    controller_extra=None):
    """A track + vehicle + controller system with the contract's standard connections.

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
    """
    if input_hold not in INPUT_HOLDS:
        raise ParameterError([f"input_hold must be one of {', '.join(INPUT_HOLDS)}, got {input_hold!r}"])
    from bogie.cosim.ssp import Component, Connection, SystemDescription
    from track_fmu.routes import get_route, route_from_dict

    fmu_dir = Path(fmu_dir)
    if stop_time is None:
        import json

        r = route_from_dict(json.loads(route)) if route.lstrip().startswith("{") else get_route(route)
        stop_time = max((r.length - 30.0 - start_distance) / speed, step_size)
    ctrl_path = Path(controller) if (controller not in CONTROLLER_FMUS) else fmu_dir / CONTROLLER_FMUS[controller]
    track = Component("track", str(fmu_dir / "BogieTrack.fmu"), {
        "route": route, "irregularities": irregularities, "seed": seed, "speed": speed,
        "start_distance": start_distance, "communication_step": step_size, **(track_extra or {})})
    vehicle = Component("vehicle", str(fmu_dir / "BogieVehicle.fmu"), {
        "preset": preset, "overrides": overrides, "speed": speed, "conicity": conicity,
        "start_distance": start_distance, "initial_joint_b": initial_joint_b, **(vehicle_extra or {})})
    ctrl = Component("controller", str(ctrl_path), dict(controller_extra or {}))
    conns = [Connection(*c) for c in default_connections()
             if input_hold == "first-order" or not c[3].startswith(SLOPE_PREFIX)]
    return SystemDescription(name=name, components=(track, ctrl, vehicle), connections=tuple(conns),
                             step_size=step_size, stop_time=stop_time, start_time=0.0, algorithm=algorithm,
                             order=GAUSS_SEIDEL_ORDER if algorithm == "gauss-seidel" else None)


def default_scenario(fmu_dir=DEFAULT_DEST, **changes):
    """The README's main job (see the module docstring); keyword arguments override :func:`standard_system`'s."""
    return standard_system(fmu_dir, name="default", **changes)


SCENARIOS = {"default": default_scenario}


def with_controller(system, controller_path):
    """The same system with another controller FMU (the swap the users do)."""
    comps = tuple(replace(c, fmu_path=str(controller_path)) if c.name == "controller" else c for c in system.components)
    return replace(system, components=comps)
