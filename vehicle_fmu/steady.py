"""Steady state on a uniform curve (Li, thesis, Eq. 2-19): (N + E) q = F_cant + F_creep + F_E."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bogie_core.errors import ModelError, ParameterError

from .forcing import cant_deficiency_force, curvature_creep_force, uniform_curve_frames
from .topology import N_DOF


@dataclass(frozen=True)
class WheelsetKinematics:
    """Per-wheelset curving quantities, each an array of 4 (wheelsets 1..4).

    Attributes
    ----------
    lateral_displacement : ndarray
        From the track centre line, along the radial direction [m].
    attack_angle : ndarray
        Yaw relative to the radial direction [rad].
    longitudinal_creepage, lateral_creepage, resultant_creepage : ndarray
        Linear-theory creepages [-]: xi_x = lambda*y/r0 + a0*kappa (+ a0*psi'/v),
        xi_y = y'/v - psi, resultant sqrt(xi_x^2 + xi_y^2).
    flange_margin : ndarray
        flange_clearance - |lateral_displacement| [m]; negative means flange contact.
    """

    lateral_displacement: np.ndarray
    attack_angle: np.ndarray
    longitudinal_creepage: np.ndarray
    lateral_creepage: np.ndarray
    resultant_creepage: np.ndarray
    flange_margin: np.ndarray


def wheelset_kinematics(params, q, conicity, wheelset_curvature, qdot=None, speed=None) -> WheelsetKinematics:
    """Wheelset displacement, attack angle, creepages and flange margin.

    Parameters
    ----------
    q : ndarray (17,) or (17, n)
        Coordinates relative to the local frames [m, rad].
    conicity : float
    wheelset_curvature : float or ndarray (4,) or (4, n) [1/m]
    qdot, speed : optional
        Rates [m/s, rad/s] and speed [m/s] for the dynamic creepage terms.
    """
    q = np.asarray(q, float)
    y = q[0:8:2]
    psi = q[1:8:2]
    kappa = np.asarray(wheelset_curvature, float)
    if kappa.ndim == 1 and q.ndim == 2:
        kappa = kappa[:, None]
    xi_x = conicity * y / params.r0 + params.a0 * kappa
    xi_y = -psi
    if qdot is not None and speed:
        qdot = np.asarray(qdot, float)
        xi_x = xi_x + params.a0 * qdot[1:8:2] / speed
        xi_y = xi_y + qdot[0:8:2] / speed
    return WheelsetKinematics(
        lateral_displacement=y, attack_angle=psi, longitudinal_creepage=xi_x, lateral_creepage=xi_y,
        resultant_creepage=np.hypot(xi_x, xi_y), flange_margin=params.flange_clearance - np.abs(y),
    )


@dataclass(frozen=True)
class SteadyCurvingState:
    """Solution of Eq. (2-19) on one uniform curve.

    Attributes
    ----------
    q : ndarray (17,)
        Coordinates relative to the local frames [m, rad].
    qbar : ndarray (17,)
        Local-frame displacements relative to the carbody frame [m, rad].
    wheelsets : WheelsetKinematics
    lever_angles : ndarray (n_levers,)
        psi_L of each lever relative to its bogie frame [rad] (Li, thesis, Fig. 7.5).
    F_E : ndarray (17,)
        Elastic force of the curve -E qbar [N, N*m] (Eq. 2-23).
    """

    q: np.ndarray
    qbar: np.ndarray
    wheelsets: WheelsetKinematics
    lever_angles: np.ndarray
    F_E: np.ndarray


def steady_curving_state(model, conicity: float, curvature: float, cant_deficiency: float = 0.0):
    """Solve the steady state on a uniform curve.

    Parameters
    ----------
    model : VehicleModel
    conicity : float
        Equivalent conicity lambda [-], > 0.
    curvature : float
        1/R [1/m], signed (+ = left-hand curve), non-zero or zero (straight).
    cant_deficiency : float
        phi_d [rad] (Li, thesis, Sec. 3.4 sign: -0.11 inboard, +0.053 outboard).

    Returns
    -------
    SteadyCurvingState
    """
    if not (np.isfinite(conicity) and conicity > 0):
        raise ParameterError(f"conicity must be > 0, got {conicity!r}")
    p = model.params
    qbar = uniform_curve_frames(p, curvature)
    F_E = -model.E @ qbar
    F = F_E + curvature_creep_force(p, curvature) + cant_deficiency_force(p, cant_deficiency)
    K = model.N(conicity) + model.E
    try:
        q = np.linalg.solve(K, F)
    except np.linalg.LinAlgError as exc:
        raise ModelError(f"N + E is singular at conicity {conicity:g}: {exc}") from None
    levers = model.lever_gain @ (q + qbar)
    return SteadyCurvingState(q=q, qbar=qbar, wheelsets=wheelset_kinematics(p, q, conicity, curvature),
                              lever_angles=levers, F_E=F_E)


def perfect_steering_residual(model, curvature: float = 1.0 / 1000.0) -> np.ndarray:
    """Elastic force left when every body takes its radial position.

    The perfect-steering condition F_E = 0 of Li, thesis, Eq. (2-26), with the
    lateral versines: the wheelsets are held radial on the track centre, the
    bogie frames and carbody take the lateral positions of least elastic energy
    (a rigid lateral shift absorbs the versines), and the remaining generalised
    elastic force is returned [N, N*m]. Zero (to rounding) means the vehicle
    steers perfectly on any uniform curve.
    """
    qbar = uniform_curve_frames(model.params, curvature)
    free = np.array([8, 11, 14])  # lateral coordinates of TL, TR and carbody
    E = model.E
    shift = np.zeros(N_DOF)
    Eff = E[np.ix_(free, free)]
    if np.linalg.matrix_rank(Eff) == len(free):
        shift[free] = -np.linalg.solve(Eff, (E @ qbar)[free])
    return -E @ (qbar + shift)
