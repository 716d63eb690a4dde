"""Kinematic state along a transition curve (Li, thesis, Sec. 3.5, Eq. 2-20, 2-24).

In the kinematic limit (v -> 0) the equations of motion become first-order in
the distance travelled: G' q_w' + (N + E) q = F_cant + F_creep + F_E, where G'
= G(v) v holds the creep damping of the wheelsets only and ' = d/ds. The
bogie-frame and carbody rows are algebraic (Eq. 2-24): they are solved for and
substituted, leaving an ODE in the eight wheelset coordinates.

The route geometry (curvature at each wheelset, local-frame yaw and lateral
offset of each body relative to the carbody) comes from :mod:`track_fmu`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bogie_core.errors import ModelError, ParameterError
from track_fmu.geometry import (
    CubicParabolaTransition,
    Curve,
    Route,
    Straight,
    linearised_frame_offsets,
)
from vehicle_fmu.forcing import (
    cant_deficiency_force,
    curvature_creep_force,
    frame_displacements,
)
from vehicle_fmu.state_space import discretise_foh
from vehicle_fmu.steady import wheelset_kinematics
from vehicle_fmu.topology import BODIES, make_bodies

W = np.arange(8)
O = np.arange(8, 17)


def thesis_transition_route(length: float = 100.0, y_L: float = 5.7, lead_in: float = 100.0,
                            curve_length: float = 200.0) -> Route:
    """Straight -> cubic parabola (Li, thesis, Eq. 2-6..2-9, Fig. 2.3) -> uniform curve at its end radius."""
    problems = []
    for name, value in (("length", length), ("y_L", y_L), ("lead_in", lead_in), ("curve_length", curve_length)):
        if not (np.isfinite(value) and value > 0):
            problems.append(f"transition {name} must be > 0 m, got {value!r}")
    if problems:
        raise ParameterError(problems)
    tr = CubicParabolaTransition(length=length, end_radius=None, y_L=y_L)
    return Route([Straight(lead_in), tr, Curve(curve_length, tr.end_radius_actual)])


@dataclass(frozen=True)
class TransitionResult:
    """Kinematic state along a route.

    Attributes
    ----------
    distance : ndarray (n,)
        Arc length of the carbody centre from the route start [m].
    lateral_displacement, attack_angle : ndarray (n, 4)
        Wheelsets 1..4, from the track centre [m] and radial direction [rad].
    lever_angles : ndarray (n, n_levers) [rad]
    curvature : ndarray (n, 4)
        Curvature at each wheelset [1/m].
    conicity : float
    """

    distance: np.ndarray
    lateral_displacement: np.ndarray
    attack_angle: np.ndarray
    lever_angles: np.ndarray
    curvature: np.ndarray
    conicity: float
    lever_names: tuple

    def to_dict(self, every: int = 1):
        sl = slice(None, None, every)
        return {
            "conicity": self.conicity,
            "distance_m": self.distance[sl].tolist(),
            "lateral_displacement_mm": (self.lateral_displacement[sl] * 1e3).tolist(),
            "attack_angle_mrad": (self.attack_angle[sl] * 1e3).tolist(),
            "lever_angles_mrad": {n: (self.lever_angles[sl, i] * 1e3).tolist() for i, n in enumerate(self.lever_names)},
            "max_abs_lateral_displacement_mm": float(np.abs(self.lateral_displacement).max() * 1e3),
            "max_abs_attack_angle_mrad": float(np.abs(self.attack_angle).max() * 1e3),
        }


def curve_forcing(model, route: Route, s_ref: float, cant_deficiency: float = 0.0):
    """Generalised force of the route at carbody position ``s_ref`` [m].

    Returns
    -------
    F : ndarray (17,)
        F_E + F_creep + F_cant [N, N*m].
    qbar : ndarray (17,)
        Local-frame displacements relative to the carbody frame.
    kappa_w : ndarray (4,)
        Curvature at the wheelsets [1/m].
    """
    p = model.params
    x = np.array([b.x for b in make_bodies(p).values()])
    dpsi, dy = linearised_frame_offsets(route, s_ref, x)
    qbar = frame_displacements(p, dpsi, dy)
    kappa_w = np.asarray(route.curvature(s_ref + x[:4]), float)
    F = -model.E @ qbar + curvature_creep_force(p, kappa_w) + cant_deficiency_force(p, cant_deficiency)
    return F, qbar, kappa_w


def kinematic_transition(model, conicity: float, route: Route | None = None, s_start: float | None = None,
                         s_end: float | None = None, step: float = 0.5,
                         cant_deficiency: float = 0.0) -> TransitionResult:
    """Solve the kinematic state (Eq. 2-24) along a route.

    Parameters
    ----------
    model : VehicleModel
    conicity : float
        Equivalent conicity [-].
    route : Route, optional
        Defaults to :func:`thesis_transition_route`.
    s_start, s_end : float, optional
        Carbody-centre distances [m] where the integration starts (from rest on
        the straight: q = 0) and ends. Defaults: the whole vehicle on the lead-in
        straight, and the route end less the vehicle's half length.
    step : float
        Output and integration spacing [m]; points s_start + n*step. The wheelset
        ODE is discretised exactly for forcing linear between the points
        (first-order hold), so the only error is that interpolation.
    cant_deficiency : float
        phi_d along the route [rad] (the thesis uses 0 on the transition).
    """
    if not (np.isfinite(conicity) and conicity > 0):
        raise ParameterError(f"conicity must be > 0, got {conicity!r}")
    if not step > 0:
        raise ParameterError(f"step must be > 0 m, got {step!r}")
    route = route or thesis_transition_route()
    p = model.params
    half = p.l0 + p.a
    s_start = half + 1.0 if s_start is None else s_start
    s_end = route.length - half - 1.0 if s_end is None else s_end
    if not s_end > s_start:
        raise ParameterError(f"s_end ({s_end}) must exceed s_start ({s_start})")
    K = model.N(conicity) + model.E
    Koo = K[np.ix_(O, O)]
    try:
        Koo_inv_Kow = np.linalg.solve(Koo, K[np.ix_(O, W)])
    except np.linalg.LinAlgError:
        raise ModelError("the bogie-frame/carbody block of N + E is singular: the kinematic state is undefined")
    S = K[np.ix_(W, W)] - K[np.ix_(W, O)] @ Koo_inv_Kow
    g = np.diag(model.G0)[W]

    n = int(np.floor((s_end - s_start) / step + 1e-9))
    grid = s_start + step * np.arange(n + 1)
    forcing = [curve_forcing(model, route, s, cant_deficiency) for s in grid]
    F = np.array([f[0] for f in forcing]).T  # (17, n)
    # substitute the algebraic rows: q_O = Koo^-1 (F_O - K_OW q_W)
    Koo_inv_FO = np.linalg.solve(Koo, F[O])
    f_eff = F[W] - K[np.ix_(W, O)] @ Koo_inv_FO
    # q_W' = (f_eff(s) - S q_W) / g: linear with constant matrix -> exact first-order-hold discretisation
    A = -S / g[:, None]
    B = np.diag(1.0 / g)
    Phi, Gam0, Gam1 = discretise_foh(A, B, step)
    if np.max(np.real(np.linalg.eigvals(A))) > 0:
        raise ModelError(f"the kinematic state grows without bound at conicity {conicity:g}: "
                         "the vehicle is kinematically (low-speed) unstable")
    qw = np.zeros((8, len(grid)))
    for k in range(len(grid) - 1):
        qw[:, k + 1] = Phi @ qw[:, k] + Gam0 @ f_eff[:, k] + Gam1 @ (f_eff[:, k + 1] - f_eff[:, k])
    q = np.zeros((17, len(grid)))
    q[W] = qw
    q[O] = Koo_inv_FO - Koo_inv_Kow @ qw
    qbar = np.array([f[1] for f in forcing]).T
    levers = (model.lever_gain @ (q + qbar)).T
    kappa = np.array([f[2] for f in forcing])
    kin = wheelset_kinematics(p, q, conicity, kappa.T)
    return TransitionResult(distance=grid, lateral_displacement=kin.lateral_displacement.T,
                            attack_angle=kin.attack_angle.T, lever_angles=levers, curvature=kappa,
                            conicity=float(conicity), lever_names=tuple(lv.name for lv in model.topology.levers))


__all__ = ["thesis_transition_route", "kinematic_transition", "curve_forcing", "TransitionResult", "BODIES"]
