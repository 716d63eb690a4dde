"""Kinematic state on the cubic-parabola transition (Li, thesis, Sec. 3.5, Eq. 2-24)."""
import numpy as np
import pytest

from bogie.analysis.curving import steady_curving
from bogie.units import MM, MRAD
from bogie.analysis.transition import kinematic_transition, thesis_transition_route
from bogie_core.errors import ModelError
from vehicle_fmu.assembly import build_vehicle
from vehicle_fmu.parameters import vehicle_parameters


@pytest.mark.parametrize("preset", ["model-1-set-2", "model-2-set-2", "conventional"])
def test_kinematic_state_settles_to_steady_curving(preset):
    # On the uniform curve after the transition the kinematic solution must settle to the steady state of
    # Eq. (2-19) at the parabola's end radius. The route geometry is exact planar (arc length, R(1-cos)), the
    # steady analysis uses x/R and x^2/2R; the difference is O((x/R)^2) ~ 1e-3 -> tolerance 1 % of the peak.
    model = build_vehicle(vehicle_parameters(preset))
    route = thesis_transition_route(curve_length=250.0)
    res = kinematic_transition(model, 0.3, route)
    R = route.sections[-1].radius
    steady = steady_curving(model, R, 0.3)
    y_end = res.lateral_displacement[-1] * 1e3
    peak = np.abs(steady.lateral_displacement / MM).max()
    assert np.allclose(y_end, steady.lateral_displacement / MM, atol=0.01 * peak)
    psi_end = res.attack_angle[-1] * 1e3
    assert np.allclose(psi_end, steady.attack_angle / MRAD, atol=0.01 * max(np.abs(steady.attack_angle / MRAD).max(), 0.1))


def test_perfect_steering_vehicle_aligns_better_than_conventional_on_transition():
    # Li, thesis, Sec. 3.5 and Fig. 3.14-3.16: on the transition the perfect-steering vehicles' wheelset
    # displacements and attack angles are much smaller than the conventional vehicle's (lambda = 0.3).
    route = thesis_transition_route()
    ps = kinematic_transition(build_vehicle(vehicle_parameters("model-2-set-2")), 0.3, route)
    conv = kinematic_transition(build_vehicle(vehicle_parameters("conventional")), 0.3, route)
    assert np.abs(ps.attack_angle).max() < 0.1 * np.abs(conv.attack_angle).max()
    assert np.abs(ps.lateral_displacement).max() < 0.5 * np.abs(conv.lateral_displacement).max()


def test_kinematically_unstable_vehicle_is_reported():
    # Model I Set 2 is low-speed unstable at lambda = 0.01 (Sec. 4.3.1): the kinematic state cannot settle.
    with pytest.raises(ModelError, match="kinematically"):
        kinematic_transition(build_vehicle(vehicle_parameters("model-1-set-2")), 0.01)


@pytest.mark.parametrize("preset", ["model-1-set-2", "model-2-set-2"])
def test_flange_contact_on_the_transition_at_low_conicity_only(preset):
    # Li, thesis, Sec. 3.5: "Flange contact certainly occurs in both perfect steering vehicles when the conicity
    # lambda = 0.1, whilst it can be avoided when lambda = 0.3" (5 mm flange clearance, Fig. 3.14, 3.15).
    model = build_vehicle(vehicle_parameters(preset))
    clearance = model.params.flange_clearance
    assert np.abs(kinematic_transition(model, 0.1).lateral_displacement).max() > clearance
    assert np.abs(kinematic_transition(model, 0.3).lateral_displacement).max() < clearance
