"""Monolithic reference simulation: the same vehicle and track physics without FMUs.

The continuous-time vehicle equations (joint B held free or locked for the
whole run) are integrated by scipy's implicit Radau method at tight tolerance,
with the track's outputs evaluated at the exact time of every function call.
(the track forcing is tabulated on a fine grid and spline-interpolated). This is what the co-simulation is checked against (Li, thesis, Eq. 2-17 with
the curve and irregularity forcing of Eq. 2-13, 2-19).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from bogie.cosim.scenarios import GEOMETRY
from bogie_core.errors import ParameterError
from track_fmu.track_model import TrackModel
from vehicle_fmu.parameters import parse_overrides, vehicle_parameters
from vehicle_fmu.time_domain import FREE, LOCKED, TrackInputs, VehicleSimulator

_BODIES = ("w1", "w2", "w3", "w4", "TL", "TR")


def _inputs_from_track(o) -> TrackInputs:
    return TrackInputs(
        curvature_w=np.array([o[f"curvature_w{i}"] for i in range(1, 5)]),
        cant_deficiency=o["cant_deficiency"],
        frame_yaw=np.array([o[f"frame_yaw_{b}"] for b in _BODIES]),
        frame_lateral=np.array([o[f"frame_lateral_{b}"] for b in _BODIES]),
        frame_yaw_rate=np.array([o[f"frame_yaw_rate_{b}"] for b in _BODIES]),
        frame_lateral_rate=np.array([o[f"frame_lateral_rate_{b}"] for b in _BODIES]),
        alignment=np.array([o[f"alignment_w{i}"] for i in range(1, 5)]),
        crosslevel=np.array([o[f"crosslevel_w{i}"] for i in range(1, 5)]),
    )


@dataclass(frozen=True)
class MonolithicResult:
    """Time histories of the reference run.

    Attributes
    ----------
    time : ndarray (n,) [s]
    lateral_displacement, attack_angle : ndarray (n, 4)
        Wheelsets 1..4 relative to the actual track centre [m] and attack angles [rad].
    q : ndarray (n, 17)
        All coordinates [m, rad].
    """

    time: np.ndarray
    lateral_displacement: np.ndarray
    attack_angle: np.ndarray
    q: np.ndarray


def simulate_monolithic(preset: str, overrides: str, speed: float, conicity: float, joint_b: str,
                        track_parameters: dict, times, rtol: float = 1e-8, atol: float = 1e-12,
                        forcing_step: float = 5e-4) -> MonolithicResult:
    """Integrate the vehicle on the track without FMUs.

    Parameters
    ----------
    preset, overrides : str
        Vehicle preset and ``NAME=VALUE;...`` overrides (as the vehicle FMU takes them).
    speed : float [m/s]
    conicity : float [-]
    joint_b : {"free", "locked"}
        Held for the whole run.
    track_parameters : dict
        Parameters of the track (as the track FMU takes them). Speed is set here, and the track's geometry
        (``a``, ``l0``) is the vehicle's, as :func:`bogie.cosim.scenarios.standard_system` gives it.
    times : array_like
        Output times [s], starting at 0.
    forcing_step : float
        Grid of the track forcing, interpolated by a cubic spline [s].

    Raises
    ------
    ParameterError
        ``track_parameters`` giving the track another ``a`` or ``l0`` than the vehicle's.
    """
    params = vehicle_parameters(preset, parse_overrides(overrides))
    geometry = {name: float(getattr(params, name)) for name in GEOMETRY}
    clashes = [f"track parameter {name} = {track_parameters[name]!r} m differs from the vehicle's {name} = "
               f"{value!r} m" for name, value in geometry.items()
               if name in track_parameters and track_parameters[name] != value]
    if clashes:
        raise ParameterError(clashes, "monolithic reference")
    times = np.asarray(times, dtype=float)
    t_end = float(times[-1])
    track = TrackModel({**track_parameters, **geometry, "speed": speed}, start_time=0.0, stop_time=t_end)
    sim = VehicleSimulator(params, speed, conicity, initial_joint_b=FREE if joint_b == "free" else LOCKED)
    cfg = sim._configuration(1e-3)  # A, B and the force patterns of this joint-B configuration
    A, B = cfg["A"], cfg["B"]
    # The generalised force is linear in the track outputs: evaluate it on a fine grid (forcing_step) in one
    # batch and interpolate it with a cubic spline inside the integrator (its error ~ (2 pi f h)^4 / 384 <
    # 1e-8 for the 15 Hz content of 1.5 m irregularity wavelengths at 80 km/h with h = 0.5 ms).
    n = int(np.ceil(t_end / forcing_step)) + 1
    grid = forcing_step * np.arange(n)
    o = track.outputs_batch(grid)
    Q = _forcing_batch(sim, cfg, o)
    spline = CubicSpline(grid, Q, axis=1)

    def rhs(t, x):
        return A @ x + B @ spline(t)

    sol = solve_ivp(rhs, (times[0], t_end), np.zeros(A.shape[0]), method="Radau", t_eval=times, rtol=rtol,
                    atol=atol, jac=A)
    if not sol.success:  # pragma: no cover
        raise RuntimeError(f"monolithic integration failed: {sol.message}")
    q = sol.y[:17].T
    align = np.column_stack([track.outputs_batch(times)[f"alignment_w{i}"] for i in range(1, 5)])
    return MonolithicResult(time=times, lateral_displacement=q[:, 0:8:2] - align, attack_angle=q[:, 1:8:2], q=q)


def _forcing_batch(sim, cfg, o) -> np.ndarray:
    """Generalised force (17, n) for track outputs ``o`` (arrays), joint B held (no restoring force)."""
    n = len(o["distance"])
    qbar = np.zeros((17, n))
    qbar_rate = np.zeros((17, n))
    for j, b in enumerate(_BODIES):
        qbar[sim._y_idx[j]] = o[f"frame_lateral_{b}"]
        qbar[sim._psi_idx[j]] = o[f"frame_yaw_{b}"]
        qbar_rate[sim._y_idx[j]] = o[f"frame_lateral_rate_{b}"]
        qbar_rate[sim._psi_idx[j]] = o[f"frame_yaw_rate_{b}"]
    kappa = np.array([o[f"curvature_w{i}"] for i in range(1, 5)])
    u = np.zeros((8, n))
    for i in range(4):
        u[2 * i] = o[f"alignment_w{i + 1}"]
        u[2 * i + 1] = o[f"crosslevel_w{i + 1}"]
    return (-cfg["E_eff"] @ qbar - sim.model.C @ qbar_rate + sim._creep_unit @ kappa
            + np.outer(sim._cant_unit, o["cant_deficiency"]) + sim._B_irr @ u)
