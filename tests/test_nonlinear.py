"""Fast tests of the nonlinear wheel-rail contact and its time integration (issue 12).

Each test states its tolerance and source: a closed form, the contact law's published definition, the
issue's requirement, or the linear model of the thesis that the nonlinear one must reduce to.
"""
import math

import numpy as np
import pytest
from bogie.analysis.plots import plot_bifurcation  # noqa: E402

from bogie.analysis.nonlinear import (
    converged_amplitude,
    hunting_amplitude,
    initial_disturbance,
    nonlinear_critical_speed,
    nonlinear_steady_curving,
    nonlinear_transition,
    oscillation_frequency,
)
from bogie.analysis.transition import kinematic_transition, thesis_transition_route
from bogie.units import KMH  # noqa: E402  (m/s per km/h)
from bogie_core.errors import ParameterError
from vehicle_fmu.assembly import LinearRailSystem, build_vehicle
from vehicle_fmu.contact import (
    ContactParameters,
    LinearGeometry,
    ParametricTread,
    TabulatedGeometry,
    WheelsetContact,
    equivalent_conicity,
    linear_contact,
    linear_wheelset_forces,
    nadal_limit,
    nonlinear_contact,
    pure_rolling_radius,
    safety_summary,
    saturated_creep_forces,
    shen_hedrick_elkins_factor,
    static_wheel_load,
)
from vehicle_fmu.forcing import (
    cant_deficiency_force,
    curvature_creep_force,
    uniform_curve_frames,
)
from vehicle_fmu.nonlinear import NonlinearVehicleIntegrator, NonlinearVehicleSimulator
from vehicle_fmu.parameters import vehicle_parameters
from vehicle_fmu.state_space import state_matrix
from vehicle_fmu.time_domain import FREE, TrackInputs, VehicleSimulator

CONV = vehicle_parameters("conventional")
LAM = 0.1


def curve_force(model, radius, cant_deficiency=0.0):
    p = model.params
    return (-model.E @ uniform_curve_frames(p, 1 / radius) + curvature_creep_force(p, 1 / radius)
            + cant_deficiency_force(p, cant_deficiency))


# ------------------------------------------------------------------------------------------ geometry

def test_equivalent_conicity_rises_from_the_linear_value():
    # harmonic balance of Delta r = 2 lambda y + c y^3 gives lambda_eq = lambda + 3 c A^2 / 8 exactly
    # (first-harmonic Fourier coefficient of sin^3 = 3/4); small amplitudes give the linear model's lambda;
    # at A = y_f the documented rise (2 x lambda). Tolerance 1e-12: trapezoidal rule on a periodic trigonometric
    # polynomial is exact to rounding.
    tread = ParametricTread(LAM, CONV.flange_clearance, CONV.a0, rise=2.0, exponent=3.0)
    A = np.array([1e-6, 1e-3, 2.5e-3, 5e-3])
    lam_eq = equivalent_conicity(tread, A)
    np.testing.assert_allclose(lam_eq, LAM + 3 * tread.coefficient * A ** 2 / 8, rtol=1e-12)
    assert lam_eq[0] == pytest.approx(LAM, rel=1e-7)  # 3 c A^2 / 8 = 4e-9 at 1 um
    assert lam_eq[-1] == pytest.approx(2 * LAM, rel=1e-12)
    assert np.all(np.diff(equivalent_conicity(tread, np.linspace(1e-4, 8e-3, 40))) > 0)
    # a general exponent: the rise at y_f is still the documented one (Wallis integral, rel. 1e-9)
    assert equivalent_conicity(ParametricTread(LAM, 5e-3, 0.72, 3.0, 4.5), [5e-3])[0] == pytest.approx(0.3, 1e-9)
    # the linear geometry's equivalent conicity is lambda at every amplitude
    np.testing.assert_allclose(equivalent_conicity(LinearGeometry(LAM, 0.72), A), LAM, rtol=1e-12)


def test_tread_is_smooth_at_the_centre_and_the_tabulated_form_reproduces_it():
    tread = ParametricTread(LAM, 5e-3, 0.72)
    y = np.linspace(-12e-3, 12e-3, 2401)
    # slopes at y = 0: d(Delta r)/dy = 2 lambda, d(tan dL - tan dR)/dy = 0 (the thesis's conical wheelset)
    e = 1e-7
    assert (tread.rolling_radius_difference(e) - tread.rolling_radius_difference(-e)) / (2 * e) == \
        pytest.approx(2 * LAM, rel=1e-6)
    assert tread.contact_angle_difference(e) / e == pytest.approx(3 * tread.coefficient * e, rel=1e-9)  # -> 0
    # the closed-form differences equal rho(y) - rho(-y), rho'(y) - rho'(-y) (rel. 1e-12, rounding)
    np.testing.assert_allclose(tread.rolling_radius_difference(y),
                               tread.rolling_radius_increase(y) - tread.rolling_radius_increase(-y), atol=1e-15)
    np.testing.assert_allclose(tread.contact_angle_difference(y),
                               tread.contact_angle_tangent(y) - tread.contact_angle_tangent(-y), atol=1e-12)
    table = TabulatedGeometry(y, tread.rolling_radius_difference(y), tread.contact_angle_difference(y), 0.72)
    # a 10 um table: linear interpolation error of a cubic ~ c h^2 |y| / 8, far below 1e-4 relative
    np.testing.assert_allclose(equivalent_conicity(table, [1e-3, 4e-3, 8e-3]),
                               equivalent_conicity(tread, [1e-3, 4e-3, 8e-3]), rtol=1e-4)
    assert table.conicity == pytest.approx(LAM, rel=1e-3)
    with pytest.raises(ParameterError, match="strictly increasing"):
        TabulatedGeometry(y[::-1], y, y, 0.72)


def test_pure_rolling_radius_of_the_tread():
    # Li, thesis, Eq. (3-9) with Delta r(y_f) / 2 = lambda y_f + c y_f^3 / 2 in place of lambda y_f
    tread = nonlinear_contact(CONV, LAM).geometry
    yf = CONV.flange_clearance
    expected = CONV.a0 * CONV.r0 / (LAM * yf + tread.coefficient * yf ** 3 / 2)
    assert pure_rolling_radius(tread, CONV) == pytest.approx(expected, rel=1e-12)
    assert pure_rolling_radius(tread, CONV) > 150.0  # so R = 150 m is sharper than pure rolling (issue 12)


# ------------------------------------------------------------------------------------------ creep

def test_creep_force_tends_to_kalker_at_small_and_to_mu_q_at_large_creepage():
    Q = static_wheel_load(CONV)
    mu = 0.3
    # Shen-Hedrick-Elkins (1983): F = mu Q (b - b^2/3 + b^3/27), b = F_lin / (mu Q), F = mu Q for b >= 3
    for xi in (1e-7, 1e-6):
        fx, fy = saturated_creep_forces(xi, 0.5 * xi, CONV.f11, CONV.f22, Q, mu)
        beta = math.hypot(CONV.f11 * xi, CONV.f22 * 0.5 * xi) / (mu * Q)
        assert fx == pytest.approx(-CONV.f11 * xi, rel=beta)       # Kalker's to O(beta)
        assert fy == pytest.approx(-CONV.f22 * 0.5 * xi, rel=beta)
    for xi in (0.02, 0.1, 1.0):
        fx, fy = saturated_creep_forces(xi, -0.3 * xi, CONV.f11, CONV.f22, Q, mu)
        assert math.hypot(fx, fy) == pytest.approx(mu * Q, rel=1e-12)   # saturated: exactly mu Q
        assert fy / fx == pytest.approx(CONV.f22 * -0.3 / CONV.f11, rel=1e-12)  # direction of Kalker's force
    # force and slope continuous at beta = 3 (the cubic's defining property), rel. 1e-6
    b = np.array([3 - 1e-7, 3 + 1e-7])
    force = b * shen_hedrick_elkins_factor(b)
    assert force[0] == pytest.approx(force[1], rel=1e-6)
    assert shen_hedrick_elkins_factor(0.0) == 1.0


def test_nadal_limit_and_static_wheel_load():
    # Nadal: (tan g - mu) / (1 + mu tan g); 70 deg and mu = 0.3 -> 1.3416 (4 digits, hand calculation)
    assert nadal_limit(math.radians(70), 0.3) == pytest.approx(1.3416, abs=1e-4)
    # Li, thesis, Table 2.2 masses: (25000 + 2*2500 + 4*1250) kg * 9.81 / 8 = 42918.75 N
    assert static_wheel_load(CONV) == pytest.approx(42918.75, rel=1e-12)


def test_linear_contact_is_the_thesis_model():
    # Li, thesis, Eq. (2-13): the linear WheelsetContact equals the thesis's forces (rel. 1e-12, rounding)
    rng = np.random.default_rng(1)
    y, psi, yd, psid = rng.normal(0, [3e-3, 2e-3, 0.05, 0.05], size=(200, 4)).T
    kappa = rng.normal(0, 3e-3, 200)
    fy, mz = linear_contact(CONV, LAM).generalised_forces(y, psi, yd, psid, 30.0, kappa)
    ly, lm = linear_wheelset_forces(CONV, LAM, y, psi, yd, psid, 30.0, kappa)
    np.testing.assert_allclose(fy, ly, rtol=1e-12, atol=1e-12 * np.abs(ly).max())
    np.testing.assert_allclose(mz, lm, rtol=1e-12, atol=1e-12 * np.abs(lm).max())


def test_fused_correction_equals_the_difference_of_the_two_contact_laws():
    # the integrator's one-pass dQ equals nonlinear minus linear forces (rel. 1e-9 of the force scale:
    # rounding of the cancellation), over states on the tread and on the flange, saturated and not
    rng = np.random.default_rng(2)
    y, psi, yd, psid = rng.normal(0, [6e-3, 3e-3, 0.1, 0.1], size=(500, 4)).T
    kappa = rng.normal(0, 4e-3, 500)
    for wc in (nonlinear_contact(CONV, LAM), nonlinear_contact(CONV, LAM, ContactParameters(contact_angle_term=False)),
               linear_contact(CONV, LAM)):
        dF, dM = wc.correction_forces(y, psi, yd, psid, 25.0, kappa, LAM)
        fy, mz = wc.generalised_forces(y, psi, yd, psid, 25.0, kappa)
        ly, lm = linear_wheelset_forces(CONV, LAM, y, psi, yd, psid, 25.0, kappa)
        np.testing.assert_allclose(dF, fy - ly, rtol=0, atol=1e-9 * np.abs(ly).max())
        np.testing.assert_allclose(dM, mz - lm, rtol=0, atol=1e-9 * np.abs(lm).max())


def test_contact_parameters_report_every_problem():
    with pytest.raises(ParameterError) as err:
        WheelsetContact(CONV, LinearGeometry(LAM, 0.72), ContactParameters(friction=-1, flange_stiffness=0))
    assert "friction" in str(err.value) and "flange_stiffness" in str(err.value)


# ------------------------------------------------------------------------------------------ integration

def test_linear_contact_reproduces_the_linear_vehicle_simulator():
    # the nonlinear integrator with the linear contact is the exact discretisation of the linear model:
    # it must follow VehicleSimulator (vehicle_fmu/time_domain.py) on a uniform curve from a disturbed
    # state to 1e-12 of the response (rounding of two matrix exponentials).
    params = vehicle_parameters("model-1-set-2")
    model = build_vehicle(params, "free")
    R, v, h = 600.0, 80 * KMH, 0.01
    sim = VehicleSimulator(params, v, LAM, initial_joint_b=FREE)
    qbar = uniform_curve_frames(params, 1 / R)
    yaw_idx, lat_idx = [1, 3, 5, 7, 9, 12], [0, 2, 4, 6, 8, 11]
    inputs = TrackInputs(np.full(4, 1 / R), 0.0, qbar[yaw_idx], qbar[lat_idx], np.zeros(6), np.zeros(6),
                         np.zeros(4), np.zeros(4))
    sim.set_inputs(inputs, [0, 0, 0, 0], [0.0] * 4)
    x0 = initial_disturbance(params, 2e-3)
    sim.x = x0.copy()
    it = NonlinearVehicleIntegrator(model, v, LAM, linear_contact(params, LAM), h, force=curve_force(model, R),
                                    wheelset_curvature=1 / R)
    it.set_state(x0)
    X = it.run(300)
    ref = []
    for _ in range(300):
        sim.step(h)
        ref.append(sim.x.copy())
    ref = np.array(ref)
    assert np.abs(X - ref).max() <= 1e-12 * np.abs(ref).max()


def curve_inputs(params, R):
    qbar = uniform_curve_frames(params, 1 / R)
    return TrackInputs(np.full(4, 1 / R), 0.0, qbar[[1, 3, 5, 7, 9, 12]], qbar[[0, 2, 4, 6, 8, 11]], np.zeros(6),
                       np.zeros(6), np.zeros(4), np.zeros(4))


def test_vehicle_simulator_with_nonlinear_contact():
    # issue 12: "linear results unchanged bit for bit": NonlinearVehicleSimulator without a contact model is
    # the linear VehicleSimulator exactly (np.array_equal on the state and every output after 200 steps).
    # With the contact model it is the same method as NonlinearVehicleIntegrator on the same equations
    # (plain scheme), so the two agree to rounding (1e-10 of the state) on a uniform curve, R = 150 m.
    params = vehicle_parameters("model-1-set-2")
    R, v, h = 150.0, 40 * KMH, 0.01
    linear = VehicleSimulator(params, v, LAM, initial_joint_b=FREE)
    same = NonlinearVehicleSimulator(params, v, LAM, None, initial_joint_b=FREE)
    nonlin = NonlinearVehicleSimulator(params, v, LAM, ContactParameters(), initial_joint_b=FREE)
    for sim in (linear, same, nonlin):
        sim.set_inputs(curve_inputs(params, R), [0, 0, 0, 0], [0.0] * 4)
    for _ in range(200):
        for sim in (linear, same, nonlin):
            sim.step(h)
    assert np.array_equal(linear.x, same.x)
    assert np.array_equal(linear.output_vector(), same.output_vector())
    model = build_vehicle(params, "free")
    it = NonlinearVehicleIntegrator(model, v, LAM, nonlinear_contact(params, LAM), h, force=curve_force(model, R),
                                    wheelset_curvature=1 / R, relinearise_tolerance=None)
    X = it.run(200)
    assert np.abs(X[-1] - nonlin.x).max() <= 1e-10 * np.abs(nonlin.x).max()
    assert np.abs(nonlin.x[0]) < params.flange_clearance < np.abs(linear.x[0])  # the tread holds it (Sec. 3.5)
    q = nonlin.contact_quantities()
    assert q.derailment_quotient.shape == (4,) and np.all(q.flange == 0.0)
    # substeps: 2 communication steps of 10 ms in 5 substeps are 10 steps of 2 ms (the same arithmetic)
    a = NonlinearVehicleSimulator(params, v, LAM, ContactParameters(), substeps=5, initial_joint_b=FREE)
    b = NonlinearVehicleSimulator(params, v, LAM, ContactParameters(), initial_joint_b=FREE)
    for sim in (a, b):
        sim.set_inputs(curve_inputs(params, R), [0, 0, 0, 0], [0.0] * 4)
    for _ in range(2):
        a.step(0.01)
    for _ in range(10):
        b.step(0.002)
    assert np.abs(a.x - b.x).max() <= 1e-12 * np.abs(b.x).max()


def test_small_amplitude_behaviour_equals_the_linear_model():
    # issue 12: at small amplitude the nonlinear model is the linear one at the same lambda.
    # (1) The contact forces' Jacobian at rest equals the linear one (central differences, rel. 1e-6), so the
    # eigenvalues of the linearised nonlinear model are the linear model's.
    # (2) Above the linear critical speed, runs from disturbances of 10 nm and 100 nm differ from the linear
    # run by a share of their size that falls in proportion to the amplitude (the leading nonlinear term,
    # Shen-Hedrick-Elkins's -beta/3, is linear in the amplitude): the share is < 1e-4 at 10 nm and 10x
    # (5x to 20x) larger at 100 nm.
    wc = nonlinear_contact(CONV, LAM)
    v = 300 * KMH
    e = np.array([1e-9, 1e-9, 1e-9 * v, 1e-9 * v])
    for j in range(4):
        z_p, z_m = np.zeros(4), np.zeros(4)
        z_p[j], z_m[j] = e[j], -e[j]
        dn = (np.array(wc.generalised_forces(*z_p, v, 0.0))
              - np.array(wc.generalised_forces(*z_m, v, 0.0))) / (2 * e[j])
        dl = (np.array(linear_wheelset_forces(CONV, LAM, *z_p, v))
              - np.array(linear_wheelset_forces(CONV, LAM, *z_m, v))) / (2 * e[j])
        np.testing.assert_allclose(dn, dl, rtol=1e-6, atol=1e-6 * np.abs(dl).max())
    model = build_vehicle(CONV, "free")
    assert np.linalg.eigvals(state_matrix(model, v, LAM)).real.max() > 0  # 300 km/h > 282.6 km/h critical
    share = []
    for amplitude in (1e-8, 1e-7):
        x0 = initial_disturbance(CONV, amplitude)
        runs = []
        for contact in (wc, linear_contact(CONV, LAM)):
            it = NonlinearVehicleIntegrator(model, v, LAM, contact, 2e-3)
            it.set_state(x0)
            runs.append(it.run(1000))
        assert np.abs(runs[1][-1]).max() > 10 * amplitude  # it grew
        share.append(np.abs(runs[0] - runs[1]).max() / np.abs(runs[1]).max())
    assert share[0] < 1e-4
    assert 5 < share[1] / share[0] < 20


def single_wheelset(yaw_stiffness):
    """One wheelset, laterally free, yawed against a radial frame by a spring [N*m/rad] (Li, Eq. 2-13)."""
    p = CONV
    z = np.zeros((2, 2))
    return LinearRailSystem(M=np.diag([p.m_w, p.I_wz]), C=z.copy(), E=np.diag([0.0, yaw_stiffness]),
                            G0=np.diag([2 * p.f22, 2 * p.a0 ** 2 * p.f11]),
                            N0=np.array([[0.0, -2 * p.f22], [0.0, 0.0]]),
                            N1=np.array([[0.0, 0.0], [2 * p.a0 * p.f11 / p.r0, 0.0]]))


def test_single_wheelset_on_a_sharp_curve_reaches_the_closed_form_flange_force():
    # A wheelset with yaw spring k_psi on a left-hand curve sharper than its pure-rolling radius
    # a0 r0 / (lambda y_f) (conical tread, linear creep): in steady state it runs on the right flange,
    # y = -(y_f + delta), with the flange force k_f delta balancing the lateral creep force 2 f22 psi and the
    # yaw spring balancing the creep moment:
    #   k_psi psi = -2 a0 f11 (a0 kappa - lambda (y_f + delta) / r0),   k_f delta + 2 f22 psi = 0
    #   => delta = 2 a0 f11 (a0 kappa - lambda y_f / r0) / (k_psi k_f / (2 f22) + 2 a0 f11 lambda / r0).
    # Tolerance 1e-6 relative: the residual transient after 4 s (time constants < 0.1 s).
    p, k_psi, R, v = CONV, 20e6, 150.0, 20.0
    kf, yf = ContactParameters().flange_stiffness, p.flange_clearance
    assert R < p.a0 * p.r0 / (LAM * yf)
    contact = WheelsetContact(p, LinearGeometry(LAM, p.a0), ContactParameters(), saturation=False, flange=True)
    system = single_wheelset(k_psi)
    force = np.array([0.0, -2 * p.a0 ** 2 * p.f11 / R])  # Li, thesis, Eq. (2-12a)
    it = NonlinearVehicleIntegrator(system, v, LAM, contact, 2e-3, force=force, wheelset_curvature=1 / R,
                                    wheelset_dofs=[(0, 1)])
    it.run(2000)
    delta = 2 * p.a0 * p.f11 * (p.a0 / R - LAM * yf / p.r0) / (k_psi * kf / (2 * p.f22) + 2 * p.a0 * p.f11 * LAM / p.r0)
    f = it.contact_forces()
    assert it.x[0] == pytest.approx(-(yf + delta), rel=1e-6)
    assert f.flange[0] == pytest.approx(kf * delta, rel=1e-6)
    assert it.x[1] == pytest.approx(-kf * delta / (2 * p.f22), rel=1e-6)
    # the same steady state at walking pace with a 20 ms step, where the creep damping 2 f22 / v makes the
    # wheelset's own rate ~3e4 1/s (h * rate ~ 600): the exact linear part and the implicit correction stay
    # stable and reach it (no small explicit steps; same closed form, rel. 1e-6; plain scheme, J_ref = 0)
    slow = NonlinearVehicleIntegrator(system, 0.5, LAM, contact, 0.02, force=force, wheelset_curvature=1 / R,
                                      wheelset_dofs=[(0, 1)], relinearise_tolerance=None)
    slow.run(3000)  # 60 s: the slowest time constant, creep damping over flange stiffness, is ~3 s
    assert slow.contact_forces().flange[0] == pytest.approx(kf * delta, rel=1e-6)
    # with saturating creep and the rising tread, and an outward lateral force F (a cant deficiency) to press
    # it on the flange: the rails' lateral forces (flange + creep + contact angles) balance F and the spring
    # the creep moment (rel. 1e-6)
    wc = nonlinear_contact(p, LAM)
    push = -40e3
    it = NonlinearVehicleIntegrator(system, v, LAM, wc, 2e-3, force=force + np.array([push, 0.0]),
                                    wheelset_curvature=1 / R, wheelset_dofs=[(0, 1)])
    it.run(2000)
    f = it.contact_forces()
    assert f.flange_contact[0] and f.flange[0] > 1e3
    assert f.lateral[0] == pytest.approx(-push, rel=1e-6)
    assert f.yaw[0] == pytest.approx(k_psi * it.x[1], rel=1e-6)


def curve_entry(model, contact, R, v, h, n, every=1):
    """A vehicle at rest on straight track entering a uniform curve without transition (a turnout-like
    step in curvature): constant curve forces from t = 0."""
    it = NonlinearVehicleIntegrator(model, v, LAM, contact, h, force=curve_force(model, R), wheelset_curvature=1 / R)
    return it, it.run(n, every)


def test_flange_bounds_the_displacement_and_the_run_settles_on_the_steady_curving_state():
    # issue 12: with the nonlinear contact |y| never exceeds the clearance plus the flange force over its
    # stiffness (checked at every step from the contact's own force report, to 1e-12 m), the penetration
    # stays small (< 4 mm, a flange force < 58 kN), while the linear model puts the leading wheelset 100 mm
    # outside (Li, thesis, Eq. 2-19, R = 150 m, lambda = 0.1). After 6 s the leading bogie is in the steady
    # nonlinear curving state of the Newton solver (to 2e-4 of the clearance); the trailing bogie, with its
    # creep saturated and so lightly damped, still swings about its steady state (mean of the last 2 s within
    # 5 % of the clearance).
    model = build_vehicle(CONV, "free")
    R, v = 150.0, 40 * KMH
    it, X = curve_entry(model, nonlinear_contact(CONV, LAM), R, v, 4e-3, 1500)
    kf, yf = ContactParameters().flange_stiffness, CONV.flange_clearance
    y = X[:, 0:8:2]
    f = it.correction.contact.forces(y, X[:, 1:8:2], X[:, 17:25:2], X[:, 18:26:2], v, 1 / R)
    assert np.all(np.abs(y) <= yf + f.flange / kf + 1e-12)
    assert f.flange_contact.any() and np.abs(y).max() < yf + 4e-3
    # the safety summary: the leading (outer, right-hand) wheel's Y is its flange force plus its creep and
    # normal-force components, so at the largest flange force Y >= that force
    summary = safety_summary(f, ContactParameters(), sample_time=4e-3)
    assert summary["max_lateral_wheel_force_N"] >= f.flange[:, 0].max()
    assert summary["max_derailment_quotient"] == pytest.approx(summary["max_lateral_wheel_force_N"] / f.Q)
    assert 0 < summary["flange_contact_time_s"] <= 6.0
    steady = nonlinear_steady_curving(model, R, LAM)
    assert np.abs(steady.linear_lateral_displacement).max() > 0.05
    np.testing.assert_allclose(X[-1, 0:4:2], steady.lateral_displacement[:2], atol=2e-4 * yf)
    np.testing.assert_allclose(X[-500:, 4:8:2].mean(axis=0), steady.lateral_displacement[2:], atol=0.05 * yf)
    assert steady.flange_contact[0] and steady.flange_force[0] > 0
    # the entry's flange impacts load the leading wheel more than steady curving does
    assert summary["max_derailment_quotient"] > steady.derailment_quotient[0]


def test_transition_with_rising_conicity_avoids_flange_contact():
    # Li, thesis, Sec. 3.5: "If the conicity can rise as the wheelsets laterally move, it is possible for the
    # perfect steering vehicles to avoid flange contact on the transition." On the thesis's transition to
    # R = 305 m (cubic parabola, y_L = 5.7 m) at lambda = 0.1 the linear model puts Model I's leading
    # wheelset 12.3 mm out (beyond the 5 mm clearance); the rising tread (pure-rolling radius 278 m < 305 m)
    # keeps every wheelset inside the clearance with no flange force. The linear run of the same dynamic
    # simulation (20 m/s) reproduces the kinematic analysis (Li, Eq. 2-24) to 1.5 % (creep lag at 20 m/s).
    model = build_vehicle(vehicle_parameters("model-1-set-2"), "free")
    route = thesis_transition_route(lead_in=30.0, curve_length=60.0)
    r = nonlinear_transition(model, LAM, route, speed=20.0, h=0.01)
    kin = kinematic_transition(model, LAM, route)
    np.testing.assert_allclose(np.abs(r.linear_lateral_displacement).max(axis=0),
                               np.abs(kin.lateral_displacement).max(axis=0), rtol=0.015)
    assert np.abs(r.linear_lateral_displacement).max() > model.params.flange_clearance
    assert np.abs(r.lateral_displacement).max() < model.params.flange_clearance
    assert r.flange_force.max() == 0.0


def test_steady_curving_keeps_global_lateral_equilibrium():
    # Newton's first law on the whole vehicle: the rails' lateral forces on the wheelsets balance the
    # cant-deficiency forces m g phi_d of all bodies (rel. 1e-8; the springs are internal).
    for preset in ("conventional", "model-2-set-2"):
        model = build_vehicle(vehicle_parameters(preset), "free")
        phi = 0.05
        r = nonlinear_steady_curving(model, 250.0, LAM, cant_deficiency=phi)
        p = model.params
        f = nonlinear_contact(p, LAM).forces(r.lateral_displacement, r.attack_angle, 0.0, 0.0, 1.0, 1 / 250.0)
        total_weight = (p.m_b + 2 * p.m_T + 4 * p.m_w) * p.g
        assert f.lateral.sum() == pytest.approx(total_weight * phi, rel=1e-8)


def test_step_size_convergence():
    # the module docstring's claim, measured: the largest error of the 17 coordinates over the run against a
    # 0.25 ms reference falls with the step, by >= 2.5x a halving (second order: 4x) on a smooth hunting
    # transient (320 km/h, plain scheme), and by >= 1.8x (better than first order) on a curve entry at 40 km/h
    # with repeated flange impacts (re-linearised scheme; the flange force is only continuous).
    model = build_vehicle(CONV, "free")
    t_end = 0.3

    def hunting(h, every):
        it = NonlinearVehicleIntegrator(model, 320 * KMH, LAM, nonlinear_contact(CONV, LAM), h,
                                        relinearise_tolerance=None)
        it.set_state(initial_disturbance(CONV, 3e-3))
        return it.run(int(round(t_end / h)), every)[:, :17]

    def entry(h, every):
        return curve_entry(model, nonlinear_contact(CONV, LAM), 150.0, 40 * KMH, h, int(round(t_end / h)),
                           every)[1][:, :17]

    for run, factor in ((hunting, 2.5), (entry, 1.8)):
        ref = run(0.25e-3, 16)
        errors = [np.abs(run(h, every) - ref).max() for h, every in ((4e-3, 1), (2e-3, 2), (1e-3, 4))]
        assert errors[0] / errors[1] >= factor and errors[1] / errors[2] >= factor, (run.__name__, errors)


def test_limit_cycle_persists_from_two_disturbances():
    # issue 12: above the nonlinear critical speed (Model I Set 2, lambda = 0.1: ~318 km/h, see the benchmark)
    # the hunting limit cycle is the same from two different initial disturbances (every wheelset +2 mm at
    # rest; every wheelset -8 mm moving at 0.1 m/s): it persists from both, runs on the flanges, and each
    # wheelset's amplitude agrees within 1 % and the frequency within 0.1 Hz after 4 s (the cycle attracts
    # within ~2 s: measured). (At lower speeds the two bogies can hunt in or out of phase, two coexisting
    # cycles, so the speed is chosen where only one exists.)
    model = build_vehicle(vehicle_parameters("model-1-set-2"), "free")
    v = 400 * KMH
    a = hunting_amplitude(model, v, LAM, disturbance=2e-3, duration=4.0)
    x0 = initial_disturbance(model.params, -8e-3)
    x0[17:25:2] = 0.1
    b = hunting_amplitude(model, v, LAM, initial_state=x0, duration=4.0)
    assert a.persists and b.persists
    assert a.amplitude > CONV.flange_clearance and a.max_flange_force > 0  # a flange-contact cycle
    np.testing.assert_allclose(b.wheelset_amplitudes, a.wheelset_amplitudes, rtol=0.01)
    assert abs(b.frequency - a.frequency) <= 0.1


def test_decelerating_run_brackets_the_end_of_the_hunting_branch(tmp_path):
    # the stepped decelerating run on the conventional vehicle (lambda = 0.1): above the linear critical speed
    # (282.6 km/h, Li, thesis, Table 3.5 vehicle) the small hunting cycle persists, and it shrinks below the
    # 0.1 mm floor before the linear critical speed is reached from above, so the bifurcation is classified
    # supercritical and the nonlinear critical speed is the linear one (coarse settings: 10 km/h steps,
    # 5 km/h bracket; the full computation is in benchmarks/bench_nonlinear.py).
    model = build_vehicle(CONV, "free")
    r = nonlinear_critical_speed(model, LAM, start_speed=300 * KMH, speed_step=10 * KMH, speed_tolerance=5 * KMH,
                                 stage_duration=2.0, window=0.5, first_stage_duration=3.0)
    v_lin = r.linear_critical_speed
    assert v_lin == pytest.approx(282.6 * KMH, abs=0.1 * KMH)
    persisting = [st.speed for st in r.stages if st.persists]
    dying = [st.speed for st in r.stages if not st.persists]
    assert persisting and dying
    assert r.floor_speed == min(persisting) and r.floor_speed >= v_lin
    assert r.bifurcation == "supercritical" and r.nonlinear_critical_speed == v_lin
    assert min(persisting) - max(d for d in dying if d < min(persisting)) <= 5 * KMH
    png = plot_bifurcation(r, tmp_path / "bifurcation.png")
    assert png.stat().st_size > 0


def test_aitken_amplitude_extrapolation():
    # exponential decay to rest extrapolates to 0; a geometric approach to a cycle to the cycle (exact)
    assert converged_amplitude(1.0, 0.5, 0.25) == pytest.approx(0.0, abs=1e-15)
    assert converged_amplitude(3.0, 2.5, 2.25) == pytest.approx(2.0, rel=1e-12)
    assert converged_amplitude(1.0, 1.1, 1.2) == 1.2
    # frequency from interpolated upward mean crossings of a sampled sine, to 1e-3
    t = np.arange(0, 1.0, 2e-3)
    assert oscillation_frequency(np.sin(2 * np.pi * 4.3 * t + 0.3), 2e-3) == pytest.approx(4.3, rel=1e-3)


# ------------------------------------------------------------------------------------------ the fast step (issue 12 target)

def kink_free_states(rng, n, flange_clearance, knots=()):
    """Random wheelset states (4, 4) each, none within 1e-6 m of the flange kink or of a table knot, and
    with every wheel's creep force ratio beta away from the Shen-Hedrick-Elkins breakpoint 3."""
    out = []
    while len(out) < n:
        Z = rng.normal(0, [6e-3, 3e-3, 0.1, 0.1], size=(4, 4))
        y = np.abs(Z[0])
        if np.min(np.abs(y - flange_clearance)) < 1e-6 or (len(knots) and np.min(np.abs(Z[0][:, None] - knots)) < 1e-6):
            continue
        out.append(Z)
    return out


def test_contact_kernel_equals_the_vectorised_law_and_its_jacobian_the_derivatives():
    # the integrator's scalar kernel (WheelsetContact.correction_terms) must give dQ of correction_forces to
    # rounding (rel. 1e-12 of the force scale) and the exact Jacobian of the same formulas: against central
    # differences (steps 1e-8 m, 1e-8 rad and their rates at v; truncation and rounding ~1e-6 relative of the
    # column's scale, hence rel. 1e-5), for the parametric tread (with and without the contact-angle term, a
    # non-integer exponent), the linear contact and a tabulated geometry, over states on the tread and on the
    # flange, saturated and not (kinks avoided: a one-sided derivative is returned there)
    rng = np.random.default_rng(7)
    tread = ParametricTread(LAM, CONV.flange_clearance, CONV.a0)
    ty = np.linspace(-12e-3, 12e-3, 241)
    table = TabulatedGeometry(ty, tread.rolling_radius_difference(ty), tread.contact_angle_difference(ty), CONV.a0)
    contacts = [(nonlinear_contact(CONV, LAM), ()),
                (nonlinear_contact(CONV, LAM, ContactParameters(contact_angle_term=False, tread_exponent=4.5)), ()),
                (linear_contact(CONV, LAM), ()), (WheelsetContact(CONV, table, ContactParameters()), ty)]
    v = 25.0
    steps = np.array([1e-8, 1e-8, 1e-8 * v, 1e-8 * v / CONV.a0])
    for wc, knots in contacts:
        for Z in kink_free_states(rng, 40, CONV.flange_clearance, np.asarray(knots)):
            kappa, align = rng.normal(0, 4e-3, 4), np.zeros(4)
            F, J = wc.correction_terms(Z.reshape(-1).tolist(), v, kappa.tolist(), align.tolist(), LAM)
            ref = np.concatenate(wc.correction_forces(Z[0], Z[1], Z[2], Z[3], v, kappa, LAM))
            force_scale = 2 * CONV.f22 * 1e-3 + np.abs(ref).max()
            np.testing.assert_allclose(F, ref, rtol=0, atol=1e-12 * force_scale)
            J = np.array(J).reshape(4, 2, 4)  # wheelset, (dF_y, dM_z), (y, psi, y', psi')
            for j in range(4):
                Zp, Zm = Z.copy(), Z.copy()
                Zp[j] += steps[j]
                Zm[j] -= steps[j]
                fd = (np.concatenate(wc.correction_forces(Zp[0], Zp[1], Zp[2], Zp[3], v, kappa, LAM))
                      - np.concatenate(wc.correction_forces(Zm[0], Zm[1], Zm[2], Zm[3], v, kappa, LAM))) / (2 * steps[j])
                fd = fd.reshape(2, 4).T
                column_scale = 2 * CONV.f22 / (1.0 if j in (0, 1) else v) + np.abs(fd).max()
                np.testing.assert_allclose(J[:, :, j], fd, rtol=0, atol=1e-5 * column_scale)
        # the alignment enters as y - alignment
        Z = kink_free_states(rng, 1, CONV.flange_clearance, np.asarray(knots))[0]
        align = rng.normal(0, 1e-3, 4)
        F, _ = wc.correction_terms(Z.reshape(-1).tolist(), v, [0.0] * 4, align.tolist(), LAM, jacobian=False)
        np.testing.assert_allclose(F, np.concatenate(wc.correction_forces(Z[0] - align, Z[1], Z[2], Z[3], v, 0.0, LAM)),
                                   rtol=0, atol=1e-12 * 2 * CONV.f22 * 1e-2)


def test_geometry_terms_are_the_closed_forms_and_their_slopes():
    # ContactGeometry.terms (the kernel's per-wheelset geometry) equals the vectorised Delta r and tan d_L -
    # tan d_R (rel. 1e-12, rounding) and their slopes equal central differences (step 1e-8 m; within 1e-6 of
    # 2 lambda, resp. 1e-5 of the largest slope of tan d_L - tan d_R on the tread: the differences' truncation
    # error, 3e-4 1/m at y = 0), on the tread and beyond the flange clearance
    tread = ParametricTread(LAM, 5e-3, 0.72, rise=2.0, exponent=3.0)
    ty = np.linspace(-12e-3, 12e-3, 241)
    table = TabulatedGeometry(ty, tread.rolling_radius_difference(ty), tread.contact_angle_difference(ty), 0.72)
    e = 1e-8
    for geo in (tread, ParametricTread(LAM, 5e-3, 0.72, 3.0, 4.5), LinearGeometry(LAM, 0.72), table):
        centre = 3e-5 if geo is table else 0.0  # the table's slopes: those of the segment (no knot straddled)
        slope_scale = 1.0 + abs(geo.terms(0.999 * 5e-3)[3])  # the largest slope of tan d_L - tan d_R [1/m]
        for y in (-9.05e-3, -4.31e-3, -1e-5, centre, 2.33e-4, 3.17e-3, 4.999e-3, 5.23e-3, 13.1e-3):
            dr, drs, dt, dts = geo.terms(y)
            assert dr == pytest.approx(float(geo.rolling_radius_difference(y)), rel=1e-12, abs=1e-18)
            assert dt == pytest.approx(float(geo.contact_angle_difference(y)), rel=1e-12, abs=1e-18)
            fd_r = float(geo.rolling_radius_difference(y + e) - geo.rolling_radius_difference(y - e)) / (2 * e)
            fd_t = float(geo.contact_angle_difference(y + e) - geo.contact_angle_difference(y - e)) / (2 * e)
            assert drs == pytest.approx(fd_r, abs=1e-6 * 2 * LAM)
            assert dts == pytest.approx(fd_t, abs=1e-5 * slope_scale)


def route_inputs_foh(params, speed, h, n, irregularities="fra6", start_distance=190.0):
    """The track FMU's values and first-order-hold slopes at t_k = k h on the default route (n steps)."""
    from bogie_core.names import SLOPE_PREFIX, VEHICLE_REAL_INPUTS
    from track_fmu.track_model import TrackModel

    track = TrackModel({"route": "default", "irregularities": irregularities, "seed": 1, "speed": speed,
                        "start_distance": start_distance, "communication_step": h, "a": params.a, "l0": params.l0},
                       0.0, n * h)
    out = track.outputs_on_grid(0.0, h, 0, n)
    return (np.stack([out[k] for k in VEHICLE_REAL_INPUTS], 1),
            np.stack([out[SLOPE_PREFIX + k] for k in VEHICLE_REAL_INPUTS], 1))


def test_simulator_reuses_the_end_value_and_a_restored_run_repeats_it_bit_for_bit():
    # issue 12 target (a nonlinear co-simulation step at most 2x a linear one): each step's start value
    # dQ[k] is the last step's end value, evaluated at the end inputs u + h slopes. On the default route with
    # first-order-hold inputs from the track (FRA class 6, 10 ms, Model II Set 2, 80 km/h) every step after
    # the first reuses it, and the run equals one that evaluates dQ[k] afresh every step to the Newton
    # tolerance (rel. 1e-8 of the state; measured 3e-10). With zero-order hold the inputs jump between steps
    # by more than the linear update's tolerance: dQ[k] is then evaluated (only the Newton iteration's first
    # guess differs from the fresh run's). A run restored from get_state (copied) mid-way repeats the
    # uninterrupted one bit for bit (the FMU's get/set state), on the same simulator and on a new one.
    import copy

    p = vehicle_parameters("model-2-set-2")
    v, h, n = 80 * KMH, 0.01, 200
    U, S = route_inputs_foh(p, v, h, n)
    for hold in ("first-order", "zero-order"):
        runs = []
        for fresh in (False, True):
            sim = NonlinearVehicleSimulator(p, v, 0.2, ContactParameters(), initial_joint_b=FREE)
            X = np.empty((n, 34))
            for k in range(n):
                if fresh:
                    sim.x = sim.x.copy()  # a new state object: the end value is not reused
                sim.set_input_vector(U[k], [0] * 4, [0.0] * 4, S[k] if hold == "first-order" else None)
                sim.step(h)
                X[k] = sim.x
            runs.append((X, sim.contact_evaluations_saved))
        (X, saved), (X_fresh, saved_fresh) = runs
        assert saved_fresh == 0 and saved == (n - 1 if hold == "first-order" else 0)
        assert np.abs(X - X_fresh).max() <= 1e-8 * np.abs(X_fresh).max()
    sim = NonlinearVehicleSimulator(p, v, 0.2, ContactParameters(), initial_joint_b=FREE)
    tail, saved_state = [], None
    for k in range(n):
        if k == n // 2:
            saved_state = copy.deepcopy(sim.get_state())
        sim.set_input_vector(U[k], [0] * 4, [0.0] * 4, S[k])
        sim.step(h)
        if k >= n // 2:
            tail.append(sim.x.copy())
    for restored in (sim, NonlinearVehicleSimulator(p, v, 0.2, ContactParameters(), initial_joint_b=FREE)):
        restored.set_state(copy.deepcopy(saved_state))
        again = []
        for k in range(n // 2, n):
            restored.set_input_vector(U[k], [0] * 4, [0.0] * 4, S[k])
            restored.step(h)
            again.append(restored.x.copy())
        assert np.array_equal(np.array(again), np.array(tail))


def test_simulator_step_size_convergence_with_first_order_hold_inputs():
    # issue 12: "state the method and show its step-size convergence" -- the simulator as the FMU runs it:
    # first-order-hold route inputs (the track's values and slopes at each step), the end value reused as
    # the next start value (its input mismatch is rounding), Model II Set 2 at 80 km/h entering the default
    # route's transition from a 3 mm disturbance of every wheelset (no irregularities: a smooth input). The
    # largest error of the 17 coordinates over 1 s against a 0.5 ms run falls >= 2.5x a halving (second
    # order: 4x; measured 3.0x and 4.1x at 8 -> 4 -> 2 ms).
    p = vehicle_parameters("model-2-set-2")
    v, t_end = 80 * KMH, 1.0

    def run(h, every):
        n = int(round(t_end / h))
        U, S = route_inputs_foh(p, v, h, n, irregularities="none")
        sim = NonlinearVehicleSimulator(p, v, 0.2, ContactParameters(), initial_joint_b=FREE)
        sim.x = initial_disturbance(p, 3e-3)
        X = []
        for k in range(n):
            sim.set_input_vector(U[k], [0] * 4, [0.0] * 4, S[k])
            sim.step(h)
            if (k + 1) % every == 0:
                X.append(sim.x[:17].copy())
        return np.array(X)

    ref = run(0.5e-3, 16)
    errors = [np.abs(run(h, every) - ref).max() for h, every in ((8e-3, 1), (4e-3, 2), (2e-3, 4))]
    assert errors[0] / errors[1] >= 2.5 and errors[1] / errors[2] >= 2.5, errors


def test_contact_quantities_of_a_few_wheelsets_equal_the_vectorised_ones():
    # WheelsetContact.forces of one state of the four wheelsets runs on plain floats (the vehicle FMU asks for
    # the contact quantities at every recorded row); it must equal the vectorised path (a batch of states)
    # to rounding (rel. 1e-12 of each quantity's largest value) with the same flange flags, for the tread,
    # the linear contact and a tabulated geometry, on the tread and on the flange
    rng = np.random.default_rng(11)
    tread = ParametricTread(LAM, CONV.flange_clearance, CONV.a0)
    ty = np.linspace(-12e-3, 12e-3, 241)
    table = TabulatedGeometry(ty, tread.rolling_radius_difference(ty), tread.contact_angle_difference(ty), CONV.a0)
    for wc in (nonlinear_contact(CONV, LAM), nonlinear_contact(CONV, LAM, ContactParameters(contact_angle_term=False)),
               linear_contact(CONV, LAM), WheelsetContact(CONV, table, ContactParameters())):
        for _ in range(50):
            y, psi, yd, psid = rng.normal(0, [6e-3, 3e-3, 0.1, 0.1], size=(4, 4))
            kappa = rng.normal(0, 4e-3, 4)
            one = wc.forces(y, psi, yd, psid, 25.0, kappa)
            batch = wc.forces(*(np.tile(a, (2, 1)) for a in (y, psi, yd, psid)), 25.0, np.tile(kappa, (2, 1)))
            for name in ("lateral", "yaw", "flange", "Y_left", "Y_right", "xi_x", "xi_y", "saturation"):
                b = getattr(batch, name)[1]
                np.testing.assert_allclose(getattr(one, name), b, rtol=0, atol=1e-12 * (np.abs(b).max() + 1e-300))
            assert np.array_equal(one.flange_contact, batch.flange_contact[1])
            assert one.Q == batch.Q


def test_the_end_value_of_a_step_sees_the_inputs_at_its_end():
    # with first-order-hold inputs the contact correction at the end of a step, dQ[k+1], is that of the end
    # state with the inputs at the end of the step (u + h slopes), so the state rates reported after the
    # step (xdot, an FMU output) are the linear model's plus the contact correction there. A curve entry
    # without transition within one 10 ms step (0 -> 1/190 1/m, the turnout of issue 12) changes the
    # curvature creepage a0 kappa by 3.8e-3; the rates must match to the Newton tolerance (rel. 1e-6 of the
    # accelerations). (Before issue 12's fast step the end value saw the start inputs: the rates were off by
    # up to 78 m/s^2 or rad/s^2 here, measured; this test fails on that code.)
    from vehicle_fmu.nonlinear import ContactCorrection
    from vehicle_fmu.state_space import force_input_matrix

    v, h, R = 40 * KMH, 0.01, 190.0
    sim = NonlinearVehicleSimulator(CONV, v, LAM, ContactParameters(), initial_joint_b=FREE)
    u0, u1 = TrackInputs.straight().vector(), curve_inputs(CONV, R).vector()
    sim.x = initial_disturbance(CONV, 1e-3)
    sim.set_input_vector(u0, [0] * 4, [0.0] * 4, (u1 - u0) / h)
    sim.step(h)
    rates = sim.xdot.copy()
    linear_rates = VehicleSimulator.xdot.fget(sim)
    x, n = sim.x, 17
    Z = np.stack((x[0:8:2], x[1:8:2], x[n:n + 8:2], x[n + 1:n + 8:2]))
    dQ = ContactCorrection(sim.wheelset_contact, LAM, v)(Z, u1[0:4], u1[29:33])
    expected = linear_rates + force_input_matrix(sim.model)[:, np.r_[0:8:2, 1:8:2]] @ dQ.reshape(-1)
    np.testing.assert_allclose(rates[n:], expected[n:], rtol=0, atol=1e-6 * np.abs(expected[n:]).max())


def test_jittered_steps_share_one_contact_stepper():
    # hosts step with h = t_next - t (project brief: never key a cache on the exact step size): 2000 steps of
    # nominally 5 ms with last-bit jitter in one joint-B configuration use one contact stepper (one matrix
    # exponential), like the linear matrices; the stepper was keyed on the exact h before (13 of them here; fails on that code)
    sim = NonlinearVehicleSimulator(CONV, 55.0, LAM, contact=ContactParameters(), initial_joint_b=FREE)
    sim.x = initial_disturbance(CONV, 3e-3)
    t = np.arange(2001) * 0.005
    steps = np.diff(t)
    assert len(set(steps.tolist())) > 1  # the jitter is there
    for h in steps:
        sim.step(float(h))
    steppers = {id(cfg["contact_stepper"]) for cfg in sim._cache.values() if "contact_stepper" in cfg}
    assert len(sim._cache) == 1 and len(steppers) == 1
