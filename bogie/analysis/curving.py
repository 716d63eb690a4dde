"""Steady curving analysis (Li, thesis, Ch. 3, Eq. 2-19) and the necessary conicity.

The physics is :func:`vehicle_fmu.steady.steady_curving_state`; this module
turns it into the per-wheelset table of the ``bogie curving`` command.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from bogie.units import MM, MRAD
from bogie_core.errors import ParameterError
from vehicle_fmu.assembly import nullity
from vehicle_fmu.steady import perfect_steering_residual, steady_curving_state


def pure_rolling_displacement(params, conicity: float, radius: float) -> float:
    """Lateral displacement of an unconstrained wheelset on its pure rolling line [m].

    Li, thesis, Eq. (2-16): y = -a0 r0 / (lambda R) (negative = outward for a
    left-hand curve, R > 0).
    """
    return -params.a0 * params.r0 / (conicity * radius)


def unconstrained_attack_angle(params, cant_deficiency: float) -> float:
    """Attack angle of an unconstrained wheelset under cant deficiency [rad].

    Li, thesis, Eq. (2-14): 2 f22 psi = W phi_d, W = m_w g.
    """
    return params.m_w * params.g * cant_deficiency / (2.0 * params.f22)


@dataclass(frozen=True)
class CurvingResult:
    """Steady curving on one curve at one conicity (arrays are wheelsets 1..4).

    Attributes
    ----------
    radius : float [m]
    cant_deficiency : float [rad]
    conicity : float [-]
    lateral_displacement : ndarray
        Lateral displacement of each wheelset from the track centre [m].
    attack_angle : ndarray
        Attack angle of each wheelset [rad].
    resultant_creepage : ndarray
        Resultant creepage of each wheelset [-].
    lever_angles : ndarray
        Angle of each lever [rad] (Model I: TL outboard, TL inboard, TR outboard, TR inboard; Model II: TL, TR).
    lever_names : tuple
    joint_b_displacement : ndarray
        d * psi_L, the shift of joint B [m] (Li, thesis, Table 7.1).
    pure_rolling : float
        Eq. (2-16) for comparison [m].
    flange_contact : bool
        Any wheelset beyond the flange clearance.
    F_E : ndarray (17,)
        Elastic force of the curve [N, N*m].
    """

    radius: float
    cant_deficiency: float
    conicity: float
    lateral_displacement: np.ndarray
    attack_angle: np.ndarray
    resultant_creepage: np.ndarray
    lever_angles: np.ndarray
    lever_names: tuple
    joint_b_displacement: np.ndarray
    pure_rolling: float
    flange_contact: bool
    F_E: np.ndarray

    def to_dict(self):
        """The report form (CLI JSON): displacements in mm, angles in mrad."""
        return {
            "radius_m": self.radius, "cant_deficiency_rad": self.cant_deficiency, "conicity": self.conicity,
            "lateral_displacement_mm": (self.lateral_displacement / MM).tolist(),
            "attack_angle_mrad": (self.attack_angle / MRAD).tolist(),
            "resultant_creepage": self.resultant_creepage.tolist(),
            "lever_angles_mrad": dict(zip(self.lever_names, (self.lever_angles / MRAD).tolist())),
            "joint_b_displacement_mm": dict(zip(self.lever_names, (self.joint_b_displacement / MM).tolist())),
            "pure_rolling_mm": self.pure_rolling / MM, "flange_contact": self.flange_contact,
        }


def _check_curve(radius, conicity):
    problems = []
    if not (np.isfinite(radius) and radius != 0):
        problems.append(f"radius must be a non-zero number of metres, got {radius!r}")
    if not (np.isfinite(conicity) and conicity > 0):
        problems.append(f"conicity must be > 0, got {conicity!r}")
    if problems:
        raise ParameterError(problems)


def steady_curving(model, radius: float, conicity: float, cant_deficiency: float = 0.0) -> CurvingResult:
    """Steady state of the vehicle on a uniform curve.

    Parameters
    ----------
    model : VehicleModel
    radius : float
        Curve radius [m]; positive for a left-hand curve, negative for right-hand.
    conicity : float
        Equivalent conicity [-].
    cant_deficiency : float
        phi_d [rad].
    """
    _check_curve(radius, conicity)
    s = steady_curving_state(model, conicity, 1.0 / radius, cant_deficiency)
    p = model.params
    y = s.wheelsets.lateral_displacement
    return CurvingResult(
        radius=float(radius), cant_deficiency=float(cant_deficiency), conicity=float(conicity),
        lateral_displacement=y, attack_angle=s.wheelsets.attack_angle,
        resultant_creepage=s.wheelsets.resultant_creepage, lever_angles=s.lever_angles,
        lever_names=tuple(lv.name for lv in model.topology.levers),
        joint_b_displacement=s.lever_angles * p.d,
        pure_rolling=pure_rolling_displacement(p, conicity, radius),
        flange_contact=bool(np.any(np.abs(y) > p.flange_clearance)), F_E=s.F_E,
    )


def necessary_conicity(model, radius: float, cant_deficiency: float = 0.0, flange_clearance: float | None = None,
                       lam_min: float = 1e-3, lam_max: float = 2.0, xtol: float = 1e-6):
    """Smallest conicity that keeps every wheelset within the flange clearance (lambda_n).

    Li, thesis, Sec. 3.2. The largest wheelset displacement falls as conicity
    rises; the crossing with the clearance is found by Brent's method.

    Returns
    -------
    float or None
        lambda_n [-], or None when even ``lam_max`` gives flange contact.
    """
    clearance = model.params.flange_clearance if flange_clearance is None else flange_clearance
    if not clearance > 0:
        raise ParameterError(f"flange clearance must be > 0 m, got {clearance!r}")

    def excess(lam):
        s = steady_curving_state(model, lam, 1.0 / radius, cant_deficiency)
        return float(np.max(np.abs(s.wheelsets.lateral_displacement)) - clearance)

    if excess(lam_max) > 0:
        return None
    if excess(lam_min) <= 0:
        return lam_min
    return float(brentq(excess, lam_min, lam_max, xtol=xtol))


def perfect_steering_report(model) -> dict:
    """Degeneracy of E and the perfect-steering condition F_E = 0 (Eq. 2-25, 2-26).

    Returns
    -------
    dict
        ``nullity`` (P), ``max_residual_elastic_force`` [N or N*m] on a 1000 m
        curve after the bodies' rigid lateral shift, and ``perfect_steering``.
    """
    resid = perfect_steering_residual(model, 1.0 / 1000.0)
    scale = max(float(np.abs(model.E).max()) * 1e-3, 1.0)  # force of a 1 mm / 1 mrad deformation
    return {"nullity": nullity(model.E), "max_residual_elastic_force": float(np.abs(resid).max()),
            "perfect_steering": bool(np.abs(resid).max() < 1e-9 * scale)}
