"""Built-in co-simulation scenarios (system descriptions), each defined once here.

``default``: the README's main job. A Model II Set 2 vehicle with the
curve-detection controller (a) runs over straight -> cubic-parabola transition
-> 305 m left curve with 0.1 rad cant -> transition -> straight (the ``default``
route of :mod:`track_fmu.routes`) on FRA class-6 irregularities, at 80 km/h:
a cant deficiency of about 0.065 rad (~94 mm on standard gauge) on the curve.
Joint B starts locked (conventional form), unlocks on the curve and relocks
after the exit.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from bogie.cosim.build import DEFAULT_DEST
from bogie_core.contracts import JOINT_B_LOCKED, TRACK, VEHICLE, choice_parameters, default_connections

DEFAULT_SPEED = 80.0 / 3.6  # m/s
CONTROLLER_FMUS = {
    "curve-detection": "ControllerCurveDetection.fmu",
    "always-locked": "ControllerAlwaysLocked.fmu",
    "always-free": "ControllerAlwaysFree.fmu",
    "curvature-preview": "ControllerCurvaturePreview.fmu",
}


def standard_system(fmu_dir=DEFAULT_DEST, *, name="system", route="default", irregularities="fra6", seed=1,
                    speed=DEFAULT_SPEED, conicity=0.2, preset="model-2-set-2", overrides="", controller="curve-detection",
                    start_distance=20.0, stop_time=None, step_size=1e-3, algorithm="jacobi",
                    initial_joint_b=JOINT_B_LOCKED, track_extra=None, vehicle_extra=None, controller_extra=None):
    """A track + vehicle + controller system with the contract's standard connections.

    Parameters
    ----------
    fmu_dir : path
        Folder with the built FMUs (``bogie build-fmus``).
    controller : str
        A key of :data:`CONTROLLER_FMUS` or a path to any FMU with the controller interface.
    stop_time : float, optional
        Default: until the carbody is 30 m short of the route's end.
    """
    from bogie.cosim.ssp import Component, Connection, SystemDescription
    from track_fmu.routes import get_route, route_from_dict

    fmu_dir = Path(fmu_dir)
    if stop_time is None:
        import json

        r = route_from_dict(json.loads(route)) if route.lstrip().startswith("{") else get_route(route)
        stop_time = max((r.length - 30.0 - start_distance) / speed, step_size)
    ctrl_path = Path(controller) if (controller not in CONTROLLER_FMUS) else fmu_dir / CONTROLLER_FMUS[controller]
    # named choices go by their Integer parameters (route_number...): tools that cannot set Strings run the
    # exported SSP as it is; a JSON route and non-empty overrides stay strings
    track = Component("track", str(fmu_dir / "BogieTrack.fmu"), {
        **choice_parameters("route", route, TRACK), **choice_parameters("irregularities", irregularities, TRACK),
        "seed": seed, "speed": speed, "start_distance": start_distance, **(track_extra or {})})
    vehicle = Component("vehicle", str(fmu_dir / "BogieVehicle.fmu"), {
        **choice_parameters("preset", preset, VEHICLE), **({"overrides": overrides} if overrides else {}),
        "speed": speed, "conicity": conicity, "start_distance": start_distance, "initial_joint_b": initial_joint_b,
        **(vehicle_extra or {})})
    ctrl = Component("controller", str(ctrl_path), dict(controller_extra or {}))
    conns = [Connection(*c) for c in default_connections()]
    return SystemDescription(name=name, components=(track, ctrl, vehicle), connections=tuple(conns),
                             step_size=step_size, stop_time=stop_time, start_time=0.0, algorithm=algorithm,
                             order=("track", "controller", "vehicle") if algorithm == "gauss-seidel" else None)


def default_scenario(fmu_dir=DEFAULT_DEST, **changes):
    """The README's main job (see the module docstring); keyword arguments override :func:`standard_system`'s."""
    return standard_system(fmu_dir, name="default", **changes)


SCENARIOS = {"default": default_scenario}


def with_controller(system, controller_path):
    """The same system with another controller FMU (the swap the users do)."""
    comps = tuple(replace(c, fmu_path=str(controller_path)) if c.name == "controller" else c for c in system.components)
    return replace(system, components=comps)
