"""Bodies, degrees of freedom and named force elements of the 17-DOF vehicle.

The compatibility matrix of Li, thesis, Eq. (2-18) is *derived* here from named
springs and dampers joining markers on named bodies (one row per element: the
element's deformation per unit displacement of each coordinate), never typed
in as a finished matrix.

Coordinates (Li, thesis, Eq. 2-27)::

    y_w1 psi_w1 y_w2 psi_w2 y_w3 psi_w3 y_w4 psi_w4 | y_TL psi_TL phi_TL
    y_TR psi_TR phi_TR | y_b psi_b phi_b

Wheelsets 1, 2 are the outboard and inboard wheelsets of the leading bogie,
3, 4 the inboard and outboard ones of the trailing bogie. The massless steering
levers of Models I and II add one rotation coordinate ``theta`` each (the lever
angle psi_L of Li, thesis, Sec. 7.1.2 [rad]); they are condensed out (joint B
free) or held (joint B locked) by :mod:`vehicle_fmu.assembly`.

Sign convention: x forward, y left, z up, yaw anticlockwise seen from above,
roll positive about +x. A marker at (x, z) relative to a body's centre of
gravity moves laterally by ``y + x*psi - z*phi``; a point at lateral offset e
moves longitudinally by ``-e*psi``.
"""
from __future__ import annotations

from dataclasses import dataclass

from bogie_core.errors import ModelError, ParameterError
from bogie_core.names import BOGIES, DOFS, WHEELSETS

from .parameters import lever_lengths

DOF_NAMES = DOFS  # Eq. (2-27) order
DOF_UNITS = tuple("m" if n.startswith("y") else "rad" for n in DOF_NAMES)
N_DOF = len(DOF_NAMES)
DOF_INDEX = {name: i for i, name in enumerate(DOF_NAMES)}
BODIES = WHEELSETS + BOGIES + ("b",)
LOCKED_FORMS = ("levers", "thesis")
"""The two readings of the locked (conventional) form of Models I and II (Li, thesis, Sec. 7.2).

``levers``: the explicit levers held at theta = 0 (what joint B of the vehicle FMU does); every rod
becomes a yaw spring b^2*k, so Model I (two levers, two carbody rods a bogie) has 2*b^2*k_b of
secondary yaw stiffness a bogie. ``thesis``: the thesis's conventional vehicle (Table 3.5) with
k_ppsi = b^2*k_w per wheelset and one k_spsi = b^2*k_b = k_ppsi/alpha per bogie, everything else as
the preset (:func:`thesis_locked_linkage`). The two coincide for Model II (one lever a bogie).
"""


@dataclass(frozen=True)
class Body:
    """A rigid body of the model.

    Attributes
    ----------
    name : str
        ``w1``..``w4``, ``TL``, ``TR`` or ``b``.
    x : float
        Longitudinal position of the centre of gravity relative to the carbody CG [m].
    z : float
        Height of the centre of gravity above the wheelset centres [m].
    dofs : dict
        Coordinate index of each of ``y``, ``psi``, ``phi`` the body has.
    """

    name: str
    x: float
    z: float
    dofs: dict


@dataclass(frozen=True)
class Marker:
    """A point fixed on a body, given relative to the body's CG [m]."""

    body: str
    x: float = 0.0
    z: float = 0.0


@dataclass(frozen=True)
class LateralSpring:
    """Lateral spring/damper between two markers (deformation = u_i - u_j) [m]."""

    name: str
    group: str
    marker_i: Marker
    marker_j: Marker | None
    stiffness: str
    damping: str | None = None


@dataclass(frozen=True)
class RotationalSpring:
    """Yaw or roll spring/damper between two bodies (deformation = rot_i - rot_j) [rad].

    ``body_j`` None means the track (the wheelsets, which have no roll coordinate).
    """

    name: str
    group: str
    axis: str  # "psi" or "phi"
    body_i: str
    body_j: str | None
    stiffness: str
    damping: str | None = None
    factor: float = 1.0  # element stiffness = factor * params.<stiffness> (b^2 for a rod's N/m spring)


@dataclass(frozen=True)
class Lever:
    """A massless steering lever turning about joint A on a bogie frame.

    Attributes
    ----------
    name : str
        e.g. ``lever_TL_outboard``.
    pivot_body : str
        The bogie frame carrying joint A.
    """

    name: str
    pivot_body: str


@dataclass(frozen=True)
class LeverRod:
    """Longitudinal rod (spring) from a body to a point of a lever.

    The rod is at lateral offset ``offset`` (the thesis's b) on the body and on
    the lever's joint A; its lever end is at signed distance ``arm`` from joint A
    along the lever. Deformation [m]::

        delta = -offset*psi_body - (-offset*psi_pivot + arm*theta)
    """

    name: str
    group: str
    lever: str
    body: str
    arm: float
    offset: float
    stiffness: str


@dataclass(frozen=True)
class Topology:
    """Bodies, levers and force elements of one vehicle type."""

    vehicle_type: str
    bodies: dict
    levers: tuple
    elements: tuple

    @property
    def coordinate_names(self) -> tuple:
        """The 17 DOFs followed by the lever angles."""
        return DOF_NAMES + tuple(f"theta_{lv.name}" for lv in self.levers)


def make_bodies(params) -> dict:
    """The seven rigid bodies with their positions (Li, thesis, Fig. 2.6, Table 2.2)."""
    a, l0 = params.a, params.l0
    z_T = params.h1 + params.h2
    z_b = z_T + params.h3 + params.h4
    xs = {"w1": l0 + a, "w2": l0 - a, "w3": -l0 + a, "w4": -l0 - a}
    bodies = {w: Body(w, xs[w], 0.0, {"y": 2 * i, "psi": 2 * i + 1}) for i, w in enumerate(WHEELSETS)}
    bodies["TL"] = Body("TL", l0, z_T, {"y": 8, "psi": 9, "phi": 10})
    bodies["TR"] = Body("TR", -l0, z_T, {"y": 11, "psi": 12, "phi": 13})
    bodies["b"] = Body("b", 0.0, z_b, {"y": 14, "psi": 15, "phi": 16})
    return bodies


def _bogie_of(wheelset):
    return "TL" if wheelset in ("w1", "w2") else "TR"


def conventional_suspension(params, bodies) -> list:
    """Primary and secondary suspension of every vehicle type.

    Primary (per wheelset): lateral spring at the wheelset centre height + h1,
    yaw and roll. Secondary (per bogie): lateral spring at the pivot, at height
    h1 + h2 + h3, yaw and roll. The yaw springs are present in every vehicle
    type; the perfect-steering presets set their stiffness to zero (their
    dampers may still act, e.g. c_spsi in Li, thesis, Sec. 5.3).
    """
    elements = []
    z_prim = params.h1
    z_sec = params.h1 + params.h2 + params.h3
    for w in WHEELSETS:
        T = _bogie_of(w)
        xw, xT = bodies[w].x, bodies[T].x
        elements.append(LateralSpring(
            f"primary_lateral_{w}", "primary",
            Marker(w, 0.0, z_prim - bodies[w].z), Marker(T, xw - xT, z_prim - bodies[T].z),
            "k_py", "c_py"))
        elements.append(RotationalSpring(f"primary_yaw_{w}", "primary", "psi", w, T,
                                         "k_ppsi", "c_ppsi"))
    for T in BOGIES:
        elements.append(RotationalSpring(f"primary_roll_{T}", "primary", "phi", T, None, "k_pphi", "c_pphi"))
    for T in BOGIES:
        xT = bodies[T].x
        elements.append(LateralSpring(
            f"secondary_lateral_{T}", "secondary",
            Marker("b", xT, z_sec - bodies["b"].z), Marker(T, 0.0, z_sec - bodies[T].z),
            "k_sy", "c_sy"))
        elements.append(RotationalSpring(f"secondary_yaw_{T}", "secondary", "psi", T, "b",
                                         "k_spsi", "c_spsi"))
        elements.append(RotationalSpring(f"secondary_roll_{T}", "secondary", "phi", T, "b", "k_sphi", "c_sphi"))
    return elements


def thesis_locked_linkage(params) -> list:
    """The linkages of Model I/II in the thesis's conventional form (joint B locked, thesis reading).

    Li, thesis, Sec. 7.2: primary yaw stiffness k_ppsi_o = b^2*k_wo, k_ppsi_i = b^2*k_wi per wheelset
    and one secondary yaw stiffness k_spsi = b^2*k_b per bogie (k_b = k_bo = k_bi for Model I,
    k_boi for Model II), so alpha = k_ppsi/k_spsi = k_w/k_b (Eq. 7-2b, 7-3b). These are the springs of
    the conventional vehicle of Table 3.5 for which the thesis computes the locked forms' critical speeds;
    the levers are gone (no lever angle, no pin force). Group ``linkage``.

    Raises
    ------
    ParameterError
        Model I with k_bo != k_bi: Sec. 7.2 defines one carbody-side spring k_b, so the thesis's
        reading has no secondary yaw stiffness for two different ones.
    ModelError
        A vehicle type without levers.
    """
    vt = params.vehicle_type
    b2 = params.b ** 2
    if vt == "model-1":
        if params.k_bo != params.k_bi:
            raise ParameterError(
                f"the thesis's locked form of Model I has one carbody-side spring k_b (Sec. 7.2, "
                f"k_spsi = b^2*k_b): needs k_bo = k_bi, got k_bo = {params.k_bo:g} N/m, k_bi = {params.k_bi:g} N/m "
                f"(use --locked-form levers, or set both)")
        k_b = "k_bo"
    elif vt == "model-2":
        k_b = "k_boi"
    else:
        raise ModelError(f"vehicle type {vt!r} has no levers, hence no locked form")
    elements = []
    for T, (wo, wi) in (("TL", ("w1", "w2")), ("TR", ("w4", "w3"))):
        elements.append(RotationalSpring(f"locked_primary_yaw_{wo}", "linkage", "psi", wo, T, "k_wo", factor=b2))
        elements.append(RotationalSpring(f"locked_primary_yaw_{wi}", "linkage", "psi", wi, T, "k_wi", factor=b2))
        elements.append(RotationalSpring(f"locked_secondary_yaw_{T}", "linkage", "psi", T, "b", k_b, factor=b2))
    return elements


def vehicle_topology(params, locked_form: str = "levers") -> Topology:
    """Build the topology of ``params.vehicle_type``.

    - ``conventional``: Li, thesis, Table 3.5 (primary and secondary yaw springs).
    - ``appendix-a``: Appendix A, Fig. 1 / Table A: lateral spring k_7 (damper c_7)
      from each outboard wheelset (a1 inboard of its centre) to the carbody, and
      the inter-wheelset lateral spring k_11 (c_11) at a3/a4 from the wheelsets.
    - ``model-1``: two levers a bogie (Fig. 3.2b, Eq. 3-2a): outboard lever with the
      carbody rod (k_bo) at arm l1 and the outboard-wheelset rod (k_wo) at -l2;
      inboard lever with the carbody rod (k_bi) at l3 + l4 and the inboard-wheelset
      rod (k_wi) at l4.
    - ``model-2``: one lever a bogie (Fig. 3.3b, Eq. 3-6a): carbody rod (k_boi) at
      l1 + l3, inboard-wheelset rod (k_wi) at l3, outboard-wheelset rod (k_wo) at -l2.

    The trailing bogie uses the same lever orientation as the leading one, which is
    what the rows of Tables 3.1 and 3.2 encode.

    ``locked_form="thesis"`` (Models I/II only; joint B locked) replaces the levers and their rods by
    the yaw springs of :func:`thesis_locked_linkage`; ``"levers"`` (default) keeps the explicit levers.
    """
    if locked_form not in LOCKED_FORMS:
        raise ParameterError(f"locked form must be one of {', '.join(LOCKED_FORMS)}, got {locked_form!r}")
    bodies = make_bodies(params)
    vt = params.vehicle_type
    elements = conventional_suspension(params, bodies)
    if locked_form == "thesis":
        return Topology(vt, bodies, (), tuple(elements + thesis_locked_linkage(params)))
    levers = []
    b = params.b
    l1, l2, l3, l4 = lever_lengths(params)
    outboard = {"TL": "w1", "TR": "w4"}
    inboard = {"TL": "w2", "TR": "w3"}
    if vt == "model-1":
        for T in BOGIES:
            lo, li = Lever(f"{T}_outboard", T), Lever(f"{T}_inboard", T)
            levers += [lo, li]
            elements += [
                LeverRod(f"rod_carbody_{lo.name}", "linkage", lo.name, "b", l1, b, "k_bo"),
                LeverRod(f"rod_wheelset_{lo.name}", "linkage", lo.name, outboard[T], -l2, b, "k_wo"),
                LeverRod(f"rod_carbody_{li.name}", "linkage", li.name, "b", l3 + l4, b, "k_bi"),
                LeverRod(f"rod_wheelset_{li.name}", "linkage", li.name, inboard[T], l4, b, "k_wi"),
            ]
    elif vt == "model-2":
        for T in BOGIES:
            lv = Lever(f"{T}", T)
            levers.append(lv)
            elements += [
                LeverRod(f"rod_carbody_{T}", "linkage", lv.name, "b", l1 + l3, b, "k_boi"),
                LeverRod(f"rod_inboard_{T}", "linkage", lv.name, inboard[T], l3, b, "k_wi"),
                LeverRod(f"rod_outboard_{T}", "linkage", lv.name, outboard[T], -l2, b, "k_wo"),
            ]
    elif vt == "appendix-a":
        z_w_in_b = -bodies["b"].z  # k_7 acts at wheelset-centre height
        for T, sign in (("TL", 1.0), ("TR", -1.0)):
            wo, wi = outboard[T], inboard[T]
            x_attach = bodies[wo].x - sign * params.a1
            elements.append(LateralSpring(
                f"k7_{wo}", "linkage", Marker(wo, -sign * params.a1, 0.0), Marker("b", x_attach, z_w_in_b),
                "k_7", "c_7"))
            elements.append(LateralSpring(
                f"k11_{T}", "linkage", Marker(wo, -sign * params.a3, 0.0), Marker(wi, sign * params.a4, 0.0),
                "k_11", "c_11"))
    elif vt != "conventional":
        raise ModelError(f"unknown vehicle type {vt!r}")
    return Topology(vt, bodies, tuple(levers), tuple(elements))
