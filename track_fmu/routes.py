"""Named routes (each defined once, here) and JSON-able route dictionaries.

Dictionary form::

    {"sections": [
        {"type": "straight", "length": 200},
        {"type": "cubic_parabola", "length": 100, "y_L": 5.7, "direction": 1},
        {"type": "curve", "length": 400, "radius": 305.3, "direction": 1, "cant": 0.1},
        {"type": "cubic_parabola", "length": 100, "y_L": 5.7, "direction": 1, "exit": true},
        {"type": "straight", "length": 300}]}

Units: lengths and radii [m], cant [rad] (outer-rail superelevation angle),
direction +1 left / -1 right.  ``cubic_parabola.length`` is the abscissa
extent L of Li, thesis, Eq. (2-6), not the arc length.
"""

from __future__ import annotations

import json
import math
from typing import Callable, Dict

from .geometry import (
    ClothoidTransition,
    CubicParabolaTransition,
    Curve,
    Route,
    RouteError,
    Straight,
    cubic_parabola_end_radius,
    route_problems,
)

__all__ = ["ROUTES", "get_route", "parse_route", "route_from_dict", "route_to_dict",
           "default_route", "thesis_transition_route", "reverse_curves_route",
           "turnout_route", "TURNOUT_RADIUS", "TURNOUT_CROSSING_ANGLE", "TURNOUT_SPEED",
           "SECTION_SCHEMA"]

#: Thesis transition (Li, thesis, §2.2): L = 100 m, y_L = 5.7 m.
THESIS_L = 100.0
THESIS_Y_L = 5.7


def default_route() -> Route:
    """Straight 200 m, cubic parabola (L = 100 m, y_L = 5.7 m, cant ramp),
    left curve at the transition's end radius (305.3 m, Li, thesis, Eq. (2-9))
    400 m with cant 0.1 rad, mirror exit transition, straight 300 m."""
    radius = cubic_parabola_end_radius(THESIS_L, THESIS_Y_L)
    return Route([
        Straight(200.0),
        CubicParabolaTransition(THESIS_L, direction=1, y_L=THESIS_Y_L),
        Curve(400.0, radius, direction=1, cant=0.1),
        CubicParabolaTransition(THESIS_L, direction=1, y_L=THESIS_Y_L, exit=True),
        Straight(300.0),
    ])


def thesis_transition_route() -> Route:
    """Straight 100 m, the thesis cubic parabola (Li, thesis, Fig. 2.3:
    L = 100 m, y_L = 5.7 m), curve 300 m at its end radius, zero cant."""
    radius = cubic_parabola_end_radius(THESIS_L, THESIS_Y_L)
    return Route([
        Straight(100.0),
        CubicParabolaTransition(THESIS_L, direction=1, y_L=THESIS_Y_L),
        Curve(300.0, radius, direction=1, cant=0.0),
    ])


def reverse_curves_route() -> Route:
    """Reverse curves: straight 100 m, clothoid 60 m into a left curve
    R = 600 m (200 m, cant 0.05 rad), clothoid out, clothoid in to a right
    curve R = 600 m (200 m, cant 0.05 rad), clothoid out, straight 200 m.
    The curvature and cant pass through zero at the inflection point."""
    r, lt, lc, cant = 600.0, 60.0, 200.0, 0.05
    return Route([
        Straight(100.0),
        ClothoidTransition(lt, r, direction=1),
        Curve(lc, r, direction=1, cant=cant),
        ClothoidTransition(lt, r, direction=1, exit=True),
        ClothoidTransition(lt, r, direction=-1),
        Curve(lc, r, direction=-1, cant=cant),
        ClothoidTransition(lt, r, direction=-1, exit=True),
        Straight(200.0),
    ])


#: Diverging radius of the turnout route [m]: the standard turnout EW 60-190-1:9 (rail UIC 60, diverging radius
#: 190 m, crossing 1:9) of Deutsche Bahn (DB Netz, Ril 800.0120; its permitted diverging speed is 40 km/h).
TURNOUT_RADIUS = 190.0
#: Crossing angle of a 1:9 crossing, atan(1/9) [rad]: the heading change of the diverging track.
TURNOUT_CROSSING_ANGLE = math.atan(1.0 / 9.0)
#: Permitted speed on the diverging track of EW 60-190-1:9 [m/s] (40 km/h).
TURNOUT_SPEED = 40.0 / 3.6


def turnout_route() -> Route:
    """A run through the diverging track of a turnout (issue 12; Li, thesis, Sec. 8.3 "switches").

    Straight 100 m, then the diverging curve of the standard turnout EW 60-190-1:9 (:data:`TURNOUT_RADIUS`
    = 190 m, left-hand) entered **without a transition** -- the curvature steps from 0 to 1/190 1/m at the
    switch's beginning, as in a turnout -- through the crossing angle atan(1/9) (arc 190 atan(1/9) = 21.0 m),
    then straight 150 m on the diverging track. No cant (turnouts have none). Idealised: the diverging track
    is one circular arc from the switch's beginning to the crossing (the EW 60-190-1:9 is a simple circular
    turnout, its curve ending in the crossing's straight), and the switch blade's entry angle, the gauge and the
    check rails are not modelled. Run at :data:`TURNOUT_SPEED` (40 km/h, the permitted diverging speed).
    """
    return Route([
        Straight(100.0),
        Curve(TURNOUT_RADIUS * TURNOUT_CROSSING_ANGLE, TURNOUT_RADIUS, direction=1, cant=0.0),
        Straight(150.0),
    ])


#: name -> function returning a fresh Route.
ROUTES: Dict[str, Callable[[], Route]] = {
    "default": default_route,
    "thesis-transition": thesis_transition_route,
    "reverse-curves": reverse_curves_route,
    "turnout": turnout_route,
}


def get_route(name: str) -> Route:
    """Route by name.

    Parameters
    ----------
    name : str
        Key of :data:`ROUTES`.

    Returns
    -------
    route : Route

    Raises
    ------
    RouteError
        For an unknown name (the message lists the known ones).
    """
    try:
        return ROUTES[name]()
    except (KeyError, TypeError):
        raise RouteError(f"unknown route {name!r}; known routes: "
                         f"{', '.join(sorted(ROUTES))}") from None


#: type -> (class, required keys, optional keys)
SECTION_SCHEMA = {
    "straight": (Straight, ("length",), ()),
    "curve": (Curve, ("length", "radius"), ("direction", "cant")),
    "clothoid": (ClothoidTransition, ("length", "end_radius"), ("direction", "exit")),
    "cubic_parabola": (CubicParabolaTransition, ("length",),
                       ("end_radius", "direction", "y_L", "exit")),
}


def route_from_dict(d) -> Route:
    """Build and validate a route from its dictionary form.

    Every problem is collected (unknown/missing keys, bad values in any
    section, route-level joints) and reported in one :class:`RouteError`,
    each message naming its section as ``"section i (type): ..."``.

    Parameters
    ----------
    d : dict
        ``{"sections": [{"type": ..., ...}, ...]}`` (see the module notes).

    Returns
    -------
    route : Route

    Raises
    ------
    RouteError
        Listing all problems.
    """
    if not isinstance(d, dict):
        raise RouteError(f"route must be a dict with key 'sections', got {type(d).__name__}")
    problems = []
    extra = sorted(set(d) - {"sections"})
    if extra:
        problems.append(f"route: unknown keys {extra}")
    raw = d.get("sections")
    if not isinstance(raw, (list, tuple)):
        problems.append(f"route: 'sections' must be a list, got {raw!r}")
        raise RouteError(problems)
    sections = []
    for i, sd in enumerate(raw):
        if not isinstance(sd, dict):
            problems.append(f"section {i}: must be a dict, got {sd!r}")
            sections.append(None)
            continue
        kind = sd.get("type")
        if kind not in SECTION_SCHEMA:
            problems.append(f"section {i} ({kind}): unknown type {kind!r}; expected one "
                            f"of {', '.join(SECTION_SCHEMA)}")
            sections.append(None)
            continue
        klass, required, optional = SECTION_SCHEMA[kind]
        bad = False
        missing = [k for k in required if k not in sd]
        if missing:
            problems.append(f"section {i} ({kind}): missing keys {missing}")
            bad = True
        unknown = sorted(set(sd) - set(required) - set(optional) - {"type"})
        if unknown:
            problems.append(f"section {i} ({kind}): unknown keys {unknown}")
            bad = True
        if bad:
            sections.append(None)
            continue
        kwargs = {k: sd[k] for k in required + optional if k in sd}
        try:
            sections.append(klass(**kwargs))
        except RouteError as err:
            problems.extend(f"section {i} ({kind}): {p.split(': ', 1)[1]}"
                            for p in err.problems)
            sections.append(None)
    problems.extend(route_problems(sections) if sections else
                    ["route needs at least one section, got none"])
    if problems:
        raise RouteError(problems)
    return Route(sections)


def route_to_dict(route: Route) -> dict:
    """JSON-able dictionary form of a route (inverse of :func:`route_from_dict`).

    Parameters
    ----------
    route : Route

    Returns
    -------
    d : dict
        ``{"sections": [...]}`` with the sections' constructor arguments
        (lengths [m], radii [m], cant [rad]).
    """
    return {"sections": [sec.to_dict() for sec in route.sections]}


def parse_route(spec) -> Route:
    """Route from a name of :data:`ROUTES` or a JSON ``{"sections": [...]}`` text (the track FMU's ``route``).

    Raises
    ------
    RouteError
        Naming every problem: not a string, invalid JSON (with its position), bad sections, unknown name.
    """
    if not isinstance(spec, str):
        raise RouteError(f"must be a string, got {spec!r}")
    text = spec.strip()
    if text.startswith("{") or text.startswith("["):
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            short = text if len(text) <= 80 else text[:80] + "..."
            raise RouteError(f"invalid JSON ({exc.msg} at line {exc.lineno} column {exc.colno}): {short}") from None
        return route_from_dict(d)
    if text in ROUTES:
        return get_route(text)
    raise RouteError(f"unknown route {spec!r}; known routes: {', '.join(sorted(ROUTES))}, or a JSON route "
                     "{\"sections\": [...]}")
