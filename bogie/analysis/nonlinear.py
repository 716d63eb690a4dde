"""Analyses with the nonlinear wheel-rail contact (issue 12): steady curving, hunting limit cycles,
the nonlinear critical speed and the bifurcation diagram.

The physics is :mod:`vehicle_fmu.contact` (geometry, flange, saturating creep) and
:mod:`vehicle_fmu.nonlinear` (the implicit exponential integrator). SI units throughout (speeds in m/s);
conversions to km/h or mm belong to the CLI and the plots.

- :func:`nonlinear_steady_curving` solves the static equations of Li, thesis, Eq. (2-19) with the
  nonlinear contact forces by Newton's method: beyond the pure-rolling radius of the tread the leading
  wheelsets run on the flange, where the linear model lets them drift far outside the clearance.
- :func:`hunting_amplitude` runs the vehicle on straight, ideal track from a disturbance and measures the
  wheelset's lateral amplitude after the transient.
- :func:`nonlinear_critical_speed` is a **stepped decelerating run** (a natural-parameter continuation of the
  limit cycle): start above the linear critical speed with a large disturbance, let the hunting limit cycle
  form, then lower the speed in steps, each stage starting from the state the previous one ended in, until
  the cycle dies out; the bracket between the last persisting and the first decaying speed is refined by
  bisection (each trial restarted from the last persisting state). The lowest speed at which the cycle
  persists is the nonlinear critical speed (e.g. H. True, "On the theory of nonlinear dynamics and its
  applications in vehicle systems dynamics", Vehicle System Dynamics 31 (1999) 393-421). The linear one
  (:func:`bogie.analysis.stability.critical_speed`) is reported beside it. A cycle "persists" while the
  amplitude it converges to (Aitken-extrapolated, :class:`HuntingStage`) stays above an amplitude floor
  (0.1 mm); when that happens only above the linear critical speed the bifurcation is supercritical (the
  cycle shrinks to nothing at the linear critical speed, which is then the nonlinear one as well).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bogie.units import KMH
from bogie_core.checks import positive_problems
from bogie_core.errors import InstabilityError, ModelError, ParameterError
from vehicle_fmu.contact import (
    ContactParameters,
    nadal_limit,
    nonlinear_contact,
    pure_rolling_radius,
)
from vehicle_fmu.forcing import (
    cant_deficiency_force,
    curvature_creep_force,
    uniform_curve_frames,
)
from vehicle_fmu.nonlinear import ContactCorrection, NonlinearVehicleIntegrator
from vehicle_fmu.topology import N_DOF

from .stability import critical_speed

# ------------------------------------------------------------------------------------------ curving

@dataclass(frozen=True)
class NonlinearCurvingResult:
    """Steady curving with the nonlinear contact (arrays: wheelsets 1..4).

    Attributes
    ----------
    radius : float [m]
    conicity : float
        Small-amplitude conicity [-].
    cant_deficiency : float [rad]
    lateral_displacement, attack_angle : ndarray [m, rad]
        From the track centre line / radial direction.
    linear_lateral_displacement : ndarray [m]
        The linear model's answer (Li, thesis, Eq. 2-19) on the same curve.
    flange_force : ndarray [N]
    flange_contact : ndarray of bool
    saturation : ndarray [-]
        Shen-Hedrick-Elkins factor of each wheelset's wheels (1 = linear creep).
    Y_left, Y_right : ndarray [N]
        Lateral wheel forces on the rails, outwards positive.
    Q : float [N]
        Vertical wheel force (static).
    derailment_quotient : ndarray [-]
        max(Y)/Q of each wheelset.
    nadal_limit : float [-]
    pure_rolling_radius : float [m]
        Smallest radius the tread negotiates in pure rolling within the clearance.
    q : ndarray (17,)
        Coordinates relative to the local frames.
    newton_iterations : int
    """

    radius: float
    conicity: float
    cant_deficiency: float
    lateral_displacement: np.ndarray
    attack_angle: np.ndarray
    linear_lateral_displacement: np.ndarray
    flange_force: np.ndarray
    flange_contact: np.ndarray
    saturation: np.ndarray
    Y_left: np.ndarray
    Y_right: np.ndarray
    Q: float
    derailment_quotient: np.ndarray
    nadal_limit: float
    pure_rolling_radius: float
    q: np.ndarray = field(repr=False)
    newton_iterations: int = 0

    def to_dict(self) -> dict:
        """JSON-ready summary in SI units."""
        return {"radius_m": self.radius, "conicity": self.conicity, "cant_deficiency_rad": self.cant_deficiency,
                "lateral_displacement_m": self.lateral_displacement.tolist(),
                "attack_angle_rad": self.attack_angle.tolist(),
                "linear_lateral_displacement_m": self.linear_lateral_displacement.tolist(),
                "flange_force_N": self.flange_force.tolist(), "flange_contact": self.flange_contact.tolist(),
                "max_derailment_quotient": float(self.derailment_quotient.max()), "nadal_limit": self.nadal_limit,
                "pure_rolling_radius_m": self.pure_rolling_radius}


def _curve_force(model, curvature, cant_deficiency):
    p = model.params
    qbar = uniform_curve_frames(p, curvature)
    return -model.E @ qbar + curvature_creep_force(p, curvature) + cant_deficiency_force(p, cant_deficiency)


def nonlinear_steady_curving(model, radius: float, conicity: float, cant_deficiency: float = 0.0,
                             contact: ContactParameters | None = None, tolerance: float = 1e-9,
                             max_iterations: int = 100) -> NonlinearCurvingResult:
    """Steady state on a uniform curve with the nonlinear contact.

    Solves (N(lambda) + E) q = F_E + F_creep + F_cant + dQ(q) (Li, thesis, Eq. 2-19 plus the contact
    correction dQ = Q_nonlinear - Q_linear of :class:`vehicle_fmu.nonlinear.ContactCorrection`, with all
    rates zero) by Newton's method with backtracking, started from the linear solution with each wheelset
    clipped to the flange clearance.

    Parameters
    ----------
    model : VehicleModel
    radius : float
        R [m], > 0 (left-hand curve).
    conicity : float
        Small-amplitude conicity [-], > 0.
    cant_deficiency : float
        phi_d [rad].
    contact : ContactParameters, optional
    tolerance : float
        Newton stops when the largest wheelset-coordinate change is below tolerance * (flange clearance) [-].

    Raises
    ------
    ParameterError
        Bad radius or conicity.
    ModelError
        Newton's method does not converge.
    """
    problems = []
    if not (isinstance(radius, (int, float)) and math.isfinite(radius) and radius > 0):
        problems.append(f"radius must be > 0 m, got {radius!r}")
    if not (isinstance(conicity, (int, float)) and math.isfinite(conicity) and conicity > 0):
        problems.append(f"conicity must be > 0, got {conicity!r}")
    if problems:
        raise ParameterError(problems)
    p = model.params
    contact = contact or ContactParameters()
    wc = nonlinear_contact(p, conicity, contact)
    kappa = 1.0 / radius
    curv = np.full(4, kappa)
    align = np.zeros(4)
    corr = ContactCorrection(wc, conicity, speed=1.0)  # statics: the rate terms vanish, v is immaterial
    K = model.N(conicity) + model.E
    F = _curve_force(model, kappa, cant_deficiency)
    q_lin = np.linalg.solve(K, F)
    iy, ipsi = np.arange(0, 8, 2), np.arange(1, 8, 2)
    zeros = np.zeros(4)

    def residual(q):
        Z = np.stack((q[iy], q[ipsi], zeros, zeros))
        dQ = corr(Z, curv, align)
        R = K @ q - F
        R[iy] -= dQ[0]
        R[ipsi] -= dQ[1]
        return R

    q = q_lin.copy()
    q[iy] = np.clip(q[iy], -p.flange_clearance, p.flange_clearance)
    R = residual(q)
    scale = np.abs(F).max() + 1.0
    it = 0
    for it in range(1, max_iterations + 1):
        Z = np.stack((q[iy], q[ipsi], zeros, zeros))
        _, J = corr.value_and_jacobian(Z, curv, align)
        Jq = K.copy()
        for w in range(4):
            Jq[iy[w], iy[w]] -= J[0, 0, w]
            Jq[iy[w], ipsi[w]] -= J[0, 1, w]
            Jq[ipsi[w], iy[w]] -= J[1, 0, w]
            Jq[ipsi[w], ipsi[w]] -= J[1, 1, w]
        dq = np.linalg.solve(Jq, -R)
        step = 1.0
        norm0 = np.linalg.norm(R)
        while True:
            q_new = q + step * dq
            R_new = residual(q_new)
            if np.linalg.norm(R_new) < norm0 or step < 1e-4:
                break
            step *= 0.5
        q, R = q_new, R_new
        if np.abs(step * dq[iy]).max() <= tolerance * p.flange_clearance and np.linalg.norm(R) <= 1e-6 * scale:
            break
    else:
        raise ModelError(f"nonlinear steady curving did not converge on R = {radius:g} m at conicity "
                         f"{conicity:g} in {max_iterations} Newton iterations")
    f = wc.forces(q[iy], q[ipsi], 0.0, 0.0, 1.0, kappa)
    return NonlinearCurvingResult(
        radius=float(radius), conicity=float(conicity), cant_deficiency=float(cant_deficiency),
        lateral_displacement=q[iy].copy(), attack_angle=q[ipsi].copy(), linear_lateral_displacement=q_lin[iy].copy(),
        flange_force=f.flange, flange_contact=f.flange_contact, saturation=f.saturation, Y_left=f.Y_left,
        Y_right=f.Y_right, Q=f.Q, derailment_quotient=f.derailment_quotient,
        nadal_limit=nadal_limit(contact.flange_angle, contact.friction),
        pure_rolling_radius=pure_rolling_radius(wc.geometry, p), q=q, newton_iterations=it)


# ------------------------------------------------------------------------------------------ transition

@dataclass(frozen=True)
class NonlinearTransitionResult:
    """A run along a route with the nonlinear contact, beside the linear contact (arrays (n, 4): wheelsets).

    Attributes
    ----------
    distance : ndarray (n,)
        Carbody-centre arc length from the route start [m].
    lateral_displacement, linear_lateral_displacement : ndarray (n, 4)
        From the track centre, nonlinear and linear contact [m].
    flange_force : ndarray (n, 4) [N]
    derailment_quotient : ndarray (n, 4) [-]
    speed : float [m/s]
    conicity : float [-]
    """

    distance: np.ndarray
    lateral_displacement: np.ndarray
    linear_lateral_displacement: np.ndarray
    flange_force: np.ndarray
    derailment_quotient: np.ndarray
    speed: float
    conicity: float

    def to_dict(self) -> dict:
        return {"speed_m_s": self.speed, "conicity": self.conicity,
                "max_abs_lateral_displacement_m": np.abs(self.lateral_displacement).max(axis=0).tolist(),
                "linear_max_abs_lateral_displacement_m": np.abs(self.linear_lateral_displacement).max(axis=0).tolist(),
                "flange_contact_distance_m": float(np.count_nonzero((self.flange_force > 0).any(axis=1))
                                                   * (self.distance[1] - self.distance[0])),
                "max_flange_force_N": float(self.flange_force.max()),
                "max_derailment_quotient": float(self.derailment_quotient.max())}


def nonlinear_transition(model, conicity: float, route=None, speed: float = 20.0, h: float = 5e-3,
                         contact: ContactParameters | None = None, cant_deficiency: float = 0.0,
                         record_every: int = 10, forcing_spacing: float = 0.5) -> NonlinearTransitionResult:
    """Run the vehicle along a route (default Li, thesis, Sec. 3.5: straight, 100 m cubic parabola, curve)
    with the nonlinear contact and, beside it, the linear one.

    A dynamic run at ``speed`` from rest on the straight; the route forces of
    :func:`bogie.analysis.transition.curve_forcing` (local-frame elastic force, curving creep force, cant
    deficiency; interpolated from a 0.5 m grid) are held over each step; like the kinematic analysis of Li,
    Eq. (2-24), the run leaves out the local frames' rates. The integrator is
    :class:`vehicle_fmu.nonlinear.NonlinearVehicleIntegrator` (re-linearised); the linear run uses the same
    integrator with the linear contact (the exact discretisation of the thesis's model).

    Parameters
    ----------
    model : VehicleModel
    conicity : float
        Small-amplitude conicity [-].
    route : track_fmu.geometry.Route, optional
    speed : float
        [m/s], > 0 (low: the thesis's analysis is kinematic).
    h : float
        Step [s].
    contact : ContactParameters, optional
    cant_deficiency : float
        phi_d [rad].
    record_every : int
        Record every n-th step.
    forcing_spacing : float
        The route forces are evaluated every ``forcing_spacing`` metres and interpolated linearly [m].
    """
    from .transition import curve_forcing, thesis_transition_route

    problems = positive_problems((("conicity", conicity), ("speed", speed), ("h", h)))
    if problems:
        raise ParameterError(problems)
    route = route or thesis_transition_route()
    p = model.params
    half = p.l0 + p.a
    s0, s1 = half + 1.0, route.length - half - 1.0
    n = int((s1 - s0) / (speed * h))
    # the route's forces on a grid of forcing_spacing, linearly interpolated at each step's start
    m = int(np.ceil((s1 - s0) / forcing_spacing)) + 1
    grid = s0 + forcing_spacing * np.arange(m)
    table = [curve_forcing(model, route, s, cant_deficiency) for s in grid]
    F_grid = np.array([t[0] for t in table])
    K_grid = np.array([t[2] for t in table])
    wc = nonlinear_contact(p, conicity, contact)
    runs = {}
    from vehicle_fmu.contact import linear_contact
    for name, c in (("nonlinear", wc), ("linear", linear_contact(p, conicity))):
        it = NonlinearVehicleIntegrator(model, speed, conicity, c, h, divergence_limit=1.0)
        rec = []
        for k in range(n):
            pos = speed * k * h / forcing_spacing
            j = min(int(pos), m - 2)
            w = pos - j
            F = (1 - w) * F_grid[j] + w * F_grid[j + 1]
            kappa = (1 - w) * K_grid[j] + w * K_grid[j + 1]
            it.set_forcing(F, kappa)
            it.step()
            if (k + 1) % record_every == 0:
                rec.append((s0 + speed * (k + 1) * h, it.x.copy(), kappa))
        runs[name] = rec
    dist = np.array([r[0] for r in runs["nonlinear"]])
    X = np.array([r[1] for r in runs["nonlinear"]])
    K = np.array([r[2] for r in runs["nonlinear"]])
    XL = np.array([r[1] for r in runs["linear"]])
    nd = model.M.shape[0]
    f = wc.forces(X[:, 0:8:2], X[:, 1:8:2], X[:, nd:nd + 8:2], X[:, nd + 1:nd + 8:2], speed, K)
    return NonlinearTransitionResult(distance=dist, lateral_displacement=X[:, 0:8:2],
                                     linear_lateral_displacement=XL[:, 0:8:2], flange_force=f.flange,
                                     derailment_quotient=f.derailment_quotient, speed=float(speed),
                                     conicity=float(conicity))


# ------------------------------------------------------------------------------------------ hunting

def initial_disturbance(params, amplitude: float) -> np.ndarray:
    """State (34,) with every wheelset displaced laterally by ``amplitude`` [m] (and at rest)."""
    x = np.zeros(2 * N_DOF)
    x[0:8:2] = amplitude
    return x


@dataclass(frozen=True)
class HuntingStage:
    """One constant-speed stage of a (decelerating) hunting run.

    The amplitudes a1, a2, a3 of the monitored wheelset(s) (largest |y| over three consecutive windows at the
    end of the stage) give the amplitude the motion converges to by Aitken's delta-squared extrapolation,
    a3 - (a3 - a2)^2 / (a3 - 2 a2 + a1): zero for a motion decaying exponentially to rest, the limit-cycle
    amplitude for one converging to a cycle (used only while the amplitudes still decrease).

    Attributes
    ----------
    speed : float [m/s]
    amplitude : float
        a3, the largest |y| of the monitored wheelset(s) over the stage's last window [m].
    converged_amplitude : float
        The extrapolated amplitude [m].
    frequency : float
        Oscillation frequency of the wheelset with the largest amplitude over the last window
        (:func:`oscillation_frequency`)
        [Hz] (0 without oscillation).
    persists : bool
        converged_amplitude >= the amplitude floor.
    max_flange_force : float
        Largest flange force of any wheelset over the last window [N].
    wheelset_amplitudes : ndarray (4,)
        Largest |y| of each wheelset over the last window [m].
    """

    speed: float
    amplitude: float
    converged_amplitude: float
    frequency: float
    persists: bool
    max_flange_force: float
    wheelset_amplitudes: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))


def converged_amplitude(a1: float, a2: float, a3: float) -> float:
    """Aitken extrapolation of three successive amplitudes [m] (see :class:`HuntingStage`)."""
    if not a3 < a2:  # not decaying: the last amplitude stands
        return a3
    d1, d2 = a2 - a1, a3 - a2
    den = d2 - d1
    if not (d1 < 0 and den > 0 and abs(d2) < abs(d1)):  # no geometric convergence visible: be conservative
        return a3 * (a3 / a2) ** 8   # what is left after 8 more windows at the present decay
    return max(a3 - d2 * d2 / den, 0.0)


def _stage(model, speed, conicity, contact_model, x0, duration, window, h, wheelset, floor):
    # plain scheme (no re-linearisation): at hunting speeds the creep damping is not stiff against h and the
    # flange oscillation is resolved; second order there (tests/test_nonlinear.py)
    it = NonlinearVehicleIntegrator(model, speed, conicity, contact_model, h, relinearise_tolerance=None)
    it.set_state(x0)
    n = int(round(duration / h))
    nw = int(round(window / h))
    if not 0 < 3 * nw <= n:
        raise ParameterError(f"window {window:g} s must be at most a third of the stage duration {duration:g} s")
    try:
        X = it.run(n)
    except InstabilityError:  # left the validity of the model: counts as persisting hunting
        return HuntingStage(speed, math.inf, math.inf, 0.0, True, math.inf), None
    Y = X[:, 0:8:2] if wheelset is None else X[:, [2 * (wheelset - 1)]]
    a1, a2, a3 = (float(np.abs(Y[n - k * nw:n - (k - 1) * nw]).max()) for k in (3, 2, 1))
    biggest = int(np.argmax(np.abs(Y[-nw:]).max(axis=0)))
    freq = oscillation_frequency(Y[-nw:, biggest], h)
    over = np.abs(X[-nw:, 0:8:2]) - model.params.flange_clearance
    fmax = float(contact_model.contact.flange_stiffness * max(over.max(), 0.0)) if contact_model.flange else 0.0
    a_inf = converged_amplitude(a1, a2, a3)
    amps = np.abs(X[-nw:, 0:8:2]).max(axis=0)
    return HuntingStage(float(speed), a3, a_inf, float(freq), bool(a_inf >= floor), fmax, amps), X[-1].copy()


def oscillation_frequency(signal, h: float) -> float:
    """Frequency of an oscillating signal sampled every h [s], from its mean crossings [Hz].

    The upward crossing times are interpolated linearly between samples; the frequency is the number of
    periods between the first and the last upward crossing over the time between them (0 with fewer than
    two upward crossings).
    """
    c = np.asarray(signal, float) - np.mean(signal)
    k = np.flatnonzero((c[:-1] < 0) & (c[1:] >= 0))
    if len(k) < 2:
        return 0.0
    t = (k + c[k] / (c[k] - c[k + 1])) * h
    return (len(t) - 1) / (t[-1] - t[0])


def hunting_amplitude(model, speed: float, conicity: float, contact: ContactParameters | None = None,
                      disturbance: float = 6e-3, initial_state=None, duration: float = 4.0, window: float = 1.0,
                      h: float = 2e-3, wheelset: int | None = None, amplitude_floor: float = 1e-4) -> HuntingStage:
    """Run on straight ideal track at constant ``speed`` [m/s] from a disturbance and measure the hunting.

    Parameters
    ----------
    model : VehicleModel
    speed : float [m/s]
    conicity : float
        Small-amplitude conicity [-].
    contact : ContactParameters, optional
    disturbance : float
        Initial lateral displacement of every wheelset [m] (ignored with ``initial_state``).
    initial_state : ndarray (34,), optional
    duration, window : float
        Stage length and measuring window [s].
    h : float
        Step [s].
    wheelset : int or None
        Monitored wheelset (1..4); None: all (the largest amplitude of any wheelset counts).
    amplitude_floor : float
        Smallest (extrapolated) amplitude that counts as hunting [m].
    """
    x0 = initial_disturbance(model.params, disturbance) if initial_state is None else np.asarray(initial_state)
    wc = nonlinear_contact(model.params, conicity, contact)
    return _stage(model, speed, conicity, wc, x0, duration, window, h, wheelset, amplitude_floor)[0]


@dataclass(frozen=True)
class BifurcationResult:
    """A stepped decelerating run: limit-cycle amplitude against speed and the critical speeds.

    Attributes
    ----------
    vehicle : str
        Vehicle type.
    conicity : float [-]
    friction : float [-]
    stages : tuple of HuntingStage
        In the order run (descending speed, then the bisection trials).
    nonlinear_critical_speed : float or None
        Lowest speed at which a hunting limit cycle exists [m/s]: ``floor_speed`` when that is below the
        linear critical speed (a subcritical bifurcation: large cycles persist where the linear model is
        stable); the linear critical speed when the cycle shrinks below the amplitude floor only above it
        (a supercritical bifurcation: cycles of vanishing amplitude are born at the linear critical speed).
        None when the cycle died out already at the start speed.
    linear_critical_speed : float or None
        Of the same vehicle at the same conicity [m/s] (None = stable up to the scan's end).
    speed_tolerance : float [m/s]
    floor_speed : float or None
        Lowest speed at which the cycle's amplitude stayed above the amplitude floor (within
        ``speed_tolerance``) [m/s].
    bifurcation : str or None
        ``subcritical`` or ``supercritical`` as above.
    """

    vehicle: str
    conicity: float
    friction: float
    stages: tuple
    nonlinear_critical_speed: float | None
    linear_critical_speed: float | None
    speed_tolerance: float
    floor_speed: float | None = None
    bifurcation: str | None = None

    def branch(self):
        """(speeds [m/s], amplitudes [m]) of the stages on which the cycle persisted, by speed."""
        pts = sorted((s.speed, s.amplitude) for s in self.stages if s.persists and math.isfinite(s.amplitude))
        return np.array([p[0] for p in pts]), np.array([p[1] for p in pts])

    def to_dict(self) -> dict:
        return {"vehicle": self.vehicle, "conicity": self.conicity, "friction": self.friction,
                "nonlinear_critical_speed_m_s": self.nonlinear_critical_speed,
                "floor_speed_m_s": self.floor_speed, "bifurcation": self.bifurcation,
                "linear_critical_speed_m_s": self.linear_critical_speed,
                "speed_tolerance_m_s": self.speed_tolerance,
                "stages": [{"speed_m_s": s.speed, "amplitude_m": s.amplitude,
                            "converged_amplitude_m": s.converged_amplitude, "frequency_hz": s.frequency,
                            "persists": s.persists, "max_flange_force_N": s.max_flange_force}
                           for s in self.stages]}


def nonlinear_critical_speed(model, conicity: float, contact: ContactParameters | None = None,
                             start_speed: float | None = None, stop_speed: float = 10.0,
                             speed_step: float = 10.0 * KMH, speed_tolerance: float = 0.5 * KMH,
                             disturbance: float = 6e-3, stage_duration: float = 3.0, window: float = 0.75,
                             first_stage_duration: float = 6.0, h: float = 2e-3, wheelset: int | None = None,
                             amplitude_floor: float = 1e-4, linear=None) -> BifurcationResult:
    """Nonlinear critical speed by a stepped decelerating run (see the module docstring).

    Parameters
    ----------
    model : VehicleModel
    conicity : float
        Small-amplitude conicity [-].
    contact : ContactParameters, optional
        Friction coefficient etc.
    start_speed : float, optional
        First speed [m/s]; default 1.25 x the linear critical speed (or 150 m/s when linearly stable up to
        540 km/h).
    stop_speed : float
        Lowest speed tried [m/s].
    speed_step : float
        Deceleration step [m/s].
    speed_tolerance : float
        Width of the final bracket [m/s].
    disturbance : float
        Initial lateral displacement of every wheelset at the start speed [m].
    stage_duration, window : float
        Length of each stage and of its three measuring windows [s].
    first_stage_duration : float
        Length of the first stage (the transient from the disturbance) [s].
    h : float
        Integration step [s].
    wheelset : int or None
        Monitored wheelset (1..4); None: all (either bogie hunting counts).
    amplitude_floor : float
        Smallest extrapolated amplitude that counts as a persisting cycle [m] (:class:`HuntingStage`).
    linear : CriticalSpeedResult, optional
        The linear critical speed of ``model`` at ``conicity`` when the caller has it
        (:func:`bogie.analysis.stability.critical_speed`, e.g. with its own scan options); default computed here
        with the default options.
    """
    problems = positive_problems((("conicity", conicity), ("stop_speed", stop_speed), ("speed_step", speed_step),
                                  ("speed_tolerance", speed_tolerance), ("stage_duration", stage_duration),
                                  ("h", h)))
    if problems:
        raise ParameterError(problems)
    contact = contact or ContactParameters()
    lin = critical_speed(model, conicity, classify=False) if linear is None else linear
    v_lin = lin.critical_speed  # [m/s] or None
    if start_speed is None:
        start_speed = 1.25 * v_lin if v_lin else 150.0
    wc = nonlinear_contact(model.params, conicity, contact)
    args = (window, h, wheelset, amplitude_floor)
    stages = []
    x = initial_disturbance(model.params, disturbance)
    v = float(start_speed)
    v_hi = x_hi = None
    v_lo = None
    while v >= stop_speed - 1e-12:
        duration = first_stage_duration if not stages else stage_duration
        stage, x_end = _stage(model, v, conicity, wc, x, duration, *args)
        stages.append(stage)
        if not stage.persists:
            v_lo = v
            break
        if x_end is None:  # diverged beyond the model's validity: restart the next stage from the disturbance
            x_end = initial_disturbance(model.params, disturbance)
        v_hi, x_hi, x = v, x_end, x_end
        v -= speed_step
    if v_hi is not None and v_lo is not None:
        while v_hi - v_lo > speed_tolerance:
            mid = 0.5 * (v_hi + v_lo)
            stage, x_end = _stage(model, mid, conicity, wc, x_hi, stage_duration, *args)
            stages.append(stage)
            if stage.persists:
                v_hi, x_hi = mid, (x_end if x_end is not None else x_hi)
            else:
                v_lo = mid
    return _bifurcation_result(model, conicity, contact, stages, v_hi, v_lin, speed_tolerance)


def _bifurcation_result(model, conicity, contact, stages, v_floor, v_lin, tolerance):
    if v_floor is None:
        v_nl, kind = None, None
    elif v_lin is not None and v_floor >= v_lin - tolerance:
        v_nl, kind = v_lin, "supercritical"
    else:
        v_nl, kind = v_floor, "subcritical"
    return BifurcationResult(model.params.vehicle_type, float(conicity), contact.friction, tuple(stages),
                             None if v_nl is None else float(v_nl), v_lin, float(tolerance),
                             None if v_floor is None else float(v_floor), kind)


def conicity_report(params, conicity: float, contact: ContactParameters | None = None, amplitudes=None) -> dict:
    """Equivalent conicity of the nonlinear tread against amplitude (harmonic balance) and its geometry.

    Parameters
    ----------
    params : VehicleParameters
    conicity : float
        Small-amplitude conicity [-].
    contact : ContactParameters, optional
    amplitudes : array_like, optional
        [m]; default 0.5 mm to 10 mm in 0.5 mm steps.

    Returns
    -------
    dict
        ``amplitude_m``, ``equivalent_conicity``, ``root_contact_angle_rad`` (contact angle at the flange
        root), ``pure_rolling_radius_m`` (smallest radius in pure rolling within the clearance).
    """
    from vehicle_fmu.contact import equivalent_conicity

    tread = nonlinear_contact(params, conicity, contact).geometry
    A = np.arange(1, 21) * 0.5e-3 if amplitudes is None else np.asarray(amplitudes, float)
    return {"amplitude_m": A.tolist(), "equivalent_conicity": equivalent_conicity(tread, A).tolist(),
            "root_contact_angle_rad": math.atan(tread.root_slope),
            "pure_rolling_radius_m": pure_rolling_radius(tread, params)}


__all__ = ["BifurcationResult", "HuntingStage", "NonlinearTransitionResult", "conicity_report", "converged_amplitude",
           "nonlinear_transition", "oscillation_frequency", "NonlinearCurvingResult", "hunting_amplitude",
           "initial_disturbance", "nonlinear_critical_speed", "nonlinear_steady_curving"]
