"""Reconfigurable-mechanism controllers (Li, thesis, Sec. 7.1): step functions, then the four FMUs.

Fast tier: the pure step functions of ``controller_fmu.controllers`` (hysteresis and dwell, restoring
force, per-bogie decisions, the Model II unused slots, the preview controller's trailing delay).
FMU tier (``-m fmi``): the four controller FMUs built once per session, validated, checked against the
contract, and run with fmpy against the in-process step functions (bit-identical), including FMU
state save/restore and the NaN -> fmi2Discard path.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from bogie_core.errors import ParameterError  # noqa: E402

_ROOT = Path(__file__).resolve().parent.parent
if str(_ROOT) not in sys.path:  # run from any cwd (the editable install predates bogie_core.contracts)
    sys.path.insert(0, str(_ROOT))

from bogie_core.contracts import (  # noqa: E402
    COMMAND_FREE,
    COMMAND_LOCK,
    CONTROLLER,
    JOINT_B_FREE,
    JOINT_B_LOCKED,
    JOINT_B_RESTORING,
    LEVER_SLOTS,
    MODE_CONVENTIONAL,
    MODE_PERFECT_STEERING,
    MODE_RESTORING,
)
from controller_fmu.controllers import (  # noqa: E402
    ALWAYS_FREE,
    ALWAYS_LOCKED,
    CONTROLLERS,
    CURVATURE_PREVIEW,
    CURVE_DETECTION,
    OUTPUT_NAMES,
    CurvaturePreviewParams,
    CurveDetectionParams,
    RestoringParams,
    always_free,
    always_locked,
    bogie_locked,
    curve_detection,
    default_inputs,
    radius_for_yaw,
    restoring_force,
)

H = 0.01  # s


def run(controller, seq, h=H, params=None):
    """Outputs at t = h, 2h, ... for the input dicts ``seq`` (inputs at t = 0, h, ...)."""
    return controller.simulate(seq, h, params)


def ramp_up_down(peak=12e-3, t_ramp=6.0, t_hold=3.0, h=H):
    """|yaw| 0 -> peak linearly over t_ramp, hold, back to 0 over t_ramp, then 2 s of zero (sampled at i*h)."""
    n_r, n_hold = round(t_ramp / h), round(t_hold / h)
    up = [peak * i / n_r for i in range(n_r)]
    return up + [peak] * n_hold + [peak * (n_r - i) / n_r for i in range(n_r)] + [0.0] * round(2.0 / h)


def first_true(flags):
    return next(i for i, f in enumerate(flags) if f)


class FakeVehicle:
    """A minimal joint-B model to close the loop (it stands in for the vehicle FMU).

    Per slot: with command 0 the lever relaxes towards ``free_gain * relative yaw`` of its bogie; with
    command 1 it turns at force / damping until |d psi| < tol, when it locks (state 2, psi = 0).
    ``slots`` are the slots in use (Model II: L1, L3); the unused ones report 0 with psi = 0.
    Jacobi coupling: it reacts to the controller outputs of the previous communication point.
    """

    def __init__(self, slots=LEVER_SLOTS, joint_b=JOINT_B_LOCKED, free_gain=2.0, damping=2e5, d=0.5, tol=0.5e-3):
        self.slots = tuple(slots)
        self.state = {s: (joint_b if s in self.slots else JOINT_B_FREE) for s in LEVER_SLOTS}
        self.psi = {s: 0.0 for s in LEVER_SLOTS}
        self.free_gain, self.damping, self.d, self.tol = free_gain, damping, d, tol

    def inputs(self, yaw_tl, yaw_tr, curvature=0.0):
        u = {"relative_yaw_TL": yaw_tl, "relative_yaw_TR": yaw_tr, "curvature_preview": curvature}
        for s in LEVER_SLOTS:
            u[f"lever_angle_{s}"] = self.psi[s]
            u[f"jointB_state_{s}"] = self.state[s]
        return u

    def advance(self, out, yaw_tl, yaw_tr, h):
        for s in self.slots:
            yaw = yaw_tl if s in ("L1", "L2") else yaw_tr
            if out[f"jointB_command_{s}"] == COMMAND_FREE:
                self.state[s] = JOINT_B_FREE
                self.psi[s] += (self.free_gain * yaw - self.psi[s]) * min(1.0, h / 0.2)
            elif self.state[s] != JOINT_B_LOCKED:
                self.state[s] = JOINT_B_RESTORING
                self.psi[s] += out[f"restoring_force_{s}"] / self.damping * h
                if abs(self.d * self.psi[s]) < self.tol:
                    self.state[s], self.psi[s] = JOINT_B_LOCKED, 0.0


def closed_loop(controller, yaw_tl, yaw_tr, curvature=None, vehicle=None, h=H, params=None):
    """Run controller + FakeVehicle; returns (list of inputs given, list of outputs)."""
    vehicle = vehicle or FakeVehicle()
    params = controller.params_type() if params is None else params
    curvature = curvature if curvature is not None else [0.0] * len(yaw_tl)
    state, t = controller.initial_state(params), 0.0
    ins, outs = [], []
    for a, b, k in zip(yaw_tl, yaw_tr, curvature):
        u = vehicle.inputs(a, b, k)
        state, out = controller.step(params, state, u, t, h)
        ins.append(u)
        outs.append(out)
        vehicle.advance(out, a, b, h)
        t = t + h
    return ins, outs


# =============================================================================== parameters
def test_threshold_defaults_and_radii():
    p = CurveDetectionParams()
    assert (p.unlock_yaw, p.relock_yaw, p.dwell_time) == (8e-3, 4e-3, 0.5)
    assert (p.actuator_capacity, p.restoring_gain, p.d) == (30e3, 4e6, 0.5)  # the contract's defaults
    # l0 / R with l0 = 8.75 m (Sec. 7.1.3): the thresholds correspond to these radii
    assert radius_for_yaw(p.unlock_yaw) == pytest.approx(1093.75)
    assert radius_for_yaw(p.relock_yaw) == pytest.approx(2187.5)
    q = CurvaturePreviewParams()
    assert q.unlock_curvature == 1 / 1500 and q.relock_curvature == 1 / 3000
    assert q.bogie_spacing == 17.5 and q.speed == 30.0


def test_parameter_validation_reports_every_problem():
    with pytest.raises(ValueError) as err:
        CurveDetectionParams(actuator_capacity=-1.0, d=float("nan"), unlock_yaw=3e-3, relock_yaw=4e-3,
                             dwell_time=-0.1, restoring_gain="x")
    assert isinstance(err.value, ParameterError)
    msg = str(err.value)
    for name in ("actuator_capacity", "restoring_gain", "d ", "relock_yaw", "dwell_time"):
        assert name in msg
    assert len(err.value.problems) == 5
    with pytest.raises(ParameterError, match="relock_curvature.*unlock_curvature"):
        CurvaturePreviewParams(unlock_curvature=1e-4, relock_curvature=2e-4)
    with pytest.raises(ParameterError, match="speed"):
        CurvaturePreviewParams(speed=0.0)
    with pytest.raises(ParameterError, match="actuator_capacity"):
        RestoringParams(actuator_capacity=math.inf)


def test_extra_parameters_have_units_and_match_defaults():
    names = {v.name for v in CONTROLLER}
    for c in CONTROLLERS.values():
        for v in c.extra_parameters:
            assert v.name not in names and v.unit and v.causality == "parameter"
            assert getattr(c.params_type(), v.name) == v.start
    assert [v.name for v in CURVE_DETECTION.extra_parameters] == ["unlock_yaw", "relock_yaw", "dwell_time"]
    assert CURVE_DETECTION.make_params({"unlock_yaw": 0.01, "foo": 1}).unlock_yaw == 0.01


def test_invalid_inputs_are_rejected_with_names():
    p, s = CurveDetectionParams(), CURVE_DETECTION.initial_state()
    u = default_inputs()
    with pytest.raises(ParameterError, match="relative_yaw_TL"):
        curve_detection(p, s, {**u, "relative_yaw_TL": float("nan")}, 0.0, H)
    with pytest.raises(ParameterError, match="jointB_state_L3"):
        curve_detection(p, s, {**u, "jointB_state_L3": 5}, 0.0, H)
    with pytest.raises(ParameterError, match="h must"):
        always_locked(RestoringParams(), ALWAYS_LOCKED.initial_state(), u, 0.0, -H)
    missing = dict(u)
    del missing["lever_angle_L2"]
    with pytest.raises(ParameterError, match="missing input lever_angle_L2"):
        always_free(RestoringParams(), ALWAYS_FREE.initial_state(), missing, 0.0, H)


# ============================================================================ restoring force
def test_restoring_force_sign_linear_range_and_saturation():
    p = RestoringParams()
    assert restoring_force(p, 1e-3) == pytest.approx(-4e6 * 0.5 * 1e-3)   # -2 kN, opposes the angle
    assert restoring_force(p, -1e-3) == pytest.approx(2e3)
    assert restoring_force(p, 0.02) == -30e3                              # -40 kN clipped at the capacity
    assert restoring_force(p, -0.02) == 30e3
    assert restoring_force(p, 0.0) == 0.0 and math.copysign(1, restoring_force(p, 0.0)) == 1
    small = RestoringParams(actuator_capacity=1e3)
    assert restoring_force(small, 1e-3) == -1e3


def test_forces_and_modes_per_slot():
    p = RestoringParams()
    u = {**default_inputs(), "lever_angle_L1": 0.01, "lever_angle_L2": -0.002, "lever_angle_L3": 0.05,
         "jointB_state_L1": JOINT_B_RESTORING, "jointB_state_L2": JOINT_B_RESTORING,
         "jointB_state_L3": JOINT_B_LOCKED, "jointB_state_L4": JOINT_B_LOCKED}
    _, out = always_locked(p, ALWAYS_LOCKED.initial_state(), u, 0.0, H)
    assert all(out[f"jointB_command_{s}"] == COMMAND_LOCK for s in LEVER_SLOTS)
    assert out["restoring_force_L1"] == -20e3 and out["restoring_force_L2"] == pytest.approx(4e3)
    assert out["restoring_force_L3"] == 0.0  # locked: the pin holds the lever
    assert (out["mode_TL"], out["mode_TR"]) == (MODE_RESTORING, MODE_CONVENTIONAL)
    _, out = always_free(p, ALWAYS_FREE.initial_state(), u, 0.0, H)
    assert all(out[f"jointB_command_{s}"] == COMMAND_FREE and out[f"restoring_force_{s}"] == 0.0
               for s in LEVER_SLOTS)
    assert (out["mode_TL"], out["mode_TR"]) == (MODE_PERFECT_STEERING, MODE_PERFECT_STEERING)
    assert set(out) == set(OUTPUT_NAMES)


def test_bogie_locked_rule_handles_model_ii_unused_slots():
    assert bogie_locked([JOINT_B_LOCKED, JOINT_B_LOCKED])          # Model I, both levers locked
    assert not bogie_locked([JOINT_B_LOCKED, JOINT_B_RESTORING])   # Model I, one still restoring
    assert bogie_locked([JOINT_B_LOCKED, JOINT_B_FREE])            # Model II: L2/L4 unused, reported 0
    assert not bogie_locked([JOINT_B_FREE, JOINT_B_FREE])          # just commanded: vehicle still free
    assert not bogie_locked([JOINT_B_RESTORING, JOINT_B_FREE])


# ================================================================================ hysteresis
def test_curve_detection_ramp_switches_at_thresholds_after_dwell():
    p = CurveDetectionParams()
    yaw = ramp_up_down()
    n = len(yaw)
    # trailing bogie: the same signal with the opposite sign (left/right curves alike), zero here -> stays
    seq = [{"relative_yaw_TL": y, "relative_yaw_TR": 0.0} for y in yaw]
    outs = run(CURVE_DETECTION, seq)            # joint states stay at the default "locked"
    modes = [o["mode_TL"] for o in outs]
    t_out = [(i + 1) * H for i in range(n)]
    i_up = first_true([y > p.unlock_yaw for y in yaw])                     # first sample above 8 mrad
    i_down = first_true([i > i_up and y < p.relock_yaw for i, y in enumerate(yaw)])
    i_free = first_true([m == MODE_PERFECT_STEERING for m in modes])
    assert t_out[i_free] == pytest.approx(i_up * H + p.dwell_time)
    assert all(m == MODE_CONVENTIONAL for m in modes[:i_free])
    i_back = first_true([i > i_free and m != MODE_PERFECT_STEERING for i, m in enumerate(modes)])
    assert t_out[i_back] == pytest.approx(i_down * H + p.dwell_time)
    # between the thresholds (4..8 mrad) on the way down the bogie stays free: hysteresis
    assert all(m == MODE_PERFECT_STEERING for m in modes[i_free:i_back])
    assert min(yaw[i_free:i_back]) < p.unlock_yaw
    # the fake inputs say "locked" already, so restoring lasts zero steps and the mode is conventional
    assert modes[i_back] == MODE_CONVENTIONAL and outs[i_back]["jointB_command_L1"] == COMMAND_LOCK
    assert all(o["mode_TR"] == MODE_CONVENTIONAL for o in outs)


def test_short_excursions_beyond_threshold_do_not_switch():
    p = CurveDetectionParams()
    pulse = [0.0] * 10 + [9e-3] * 49 + [5e-3] * 20 + [9e-3] * 49 + [0.0] * 10   # 0.49 s bursts
    outs = run(CURVE_DETECTION, [{"relative_yaw_TL": y} for y in pulse])
    assert all(o["mode_TL"] == MODE_CONVENTIONAL for o in outs)
    held = [0.0] * 10 + [9e-3] * 50
    outs = run(CURVE_DETECTION, [{"relative_yaw_TL": -y} for y in held])     # sign does not matter
    assert outs[-1]["mode_TL"] == MODE_PERFECT_STEERING and outs[-2]["mode_TL"] == MODE_CONVENTIONAL
    # a dip below relock shorter than the dwell keeps the bogie free
    seq = [9e-3] * 60 + [1e-3] * 49 + [6e-3] * 30
    outs = run(CURVE_DETECTION, [{"relative_yaw_TL": y} for y in seq])
    assert all(o["mode_TL"] == MODE_PERFECT_STEERING for o in outs[60:])
    # dwell 0: switch on the first sample beyond the threshold
    outs = run(CURVE_DETECTION, [{"relative_yaw_TL": y} for y in [0.0, 9e-3, 6e-3, 3e-3]],
               params=CurveDetectionParams(dwell_time=0.0))
    assert [o["mode_TL"] for o in outs] == [MODE_CONVENTIONAL, MODE_PERFECT_STEERING, MODE_PERFECT_STEERING,
                                            MODE_CONVENTIONAL]


def test_closed_loop_cycle_leading_bogie_first_restoring_then_locked():
    # Model I: four levers. The trailing bogie sees the curve 17.5 m / 30 m/s = 0.583 s later.
    yaw_tl = ramp_up_down()
    lag = round(17.5 / 30.0 / H)
    yaw_tr = [0.0] * lag + yaw_tl[:-lag]
    # Model I levers turn by up to 0.04 rad (Table 7.1): a lever angle of 5x the relative yaw
    ins, outs = closed_loop(CURVE_DETECTION, yaw_tl, yaw_tr, vehicle=FakeVehicle(free_gain=5.0))
    m_tl = [o["mode_TL"] for o in outs]
    m_tr = [o["mode_TR"] for o in outs]
    free_tl, free_tr = first_true([m == 1 for m in m_tl]), first_true([m == 1 for m in m_tr])
    assert free_tr - free_tl == lag                                  # each bogie decides on its own sensor
    rest_tl = first_true([i > free_tl and m == MODE_RESTORING for i, m in enumerate(m_tl)])
    conv_tl = first_true([i > rest_tl and m == MODE_CONVENTIONAL for i, m in enumerate(m_tl)])
    assert set(m_tl[free_tl:rest_tl]) == {MODE_PERFECT_STEERING}
    assert set(m_tl[rest_tl:conv_tl]) == {MODE_RESTORING}
    assert set(m_tl[conv_tl:]) == {MODE_CONVENTIONAL}
    # while free the levers turned; while restoring the force opposes them and saturates at first
    psi_start = ins[rest_tl]["lever_angle_L1"]
    assert abs(psi_start) > 0.015
    f = [o["restoring_force_L1"] for o in outs[rest_tl:conv_tl]]
    assert f[0] == -math.copysign(30e3, psi_start)
    assert all(abs(x) <= 30e3 for x in f) and all(x * psi_start <= 0 for x in f)
    # mode conventional exactly when the vehicle reports both leading levers locked
    assert ins[conv_tl]["jointB_state_L1"] == ins[conv_tl]["jointB_state_L2"] == JOINT_B_LOCKED
    assert all(o["restoring_force_L1"] == 0.0 for o in outs[conv_tl:])
    assert m_tr[-1] == MODE_CONVENTIONAL


def test_closed_loop_model_ii_unused_slots_reach_conventional():
    yaw = ramp_up_down()
    vehicle = FakeVehicle(slots=("L1", "L3"))
    ins, outs = closed_loop(CURVE_DETECTION, yaw, yaw, vehicle=vehicle)
    assert {o["mode_TL"] for o in outs} == {MODE_CONVENTIONAL, MODE_PERFECT_STEERING, MODE_RESTORING}
    assert outs[-1]["mode_TL"] == outs[-1]["mode_TR"] == MODE_CONVENTIONAL
    assert all(o["restoring_force_L2"] == 0.0 for o in outs)            # unused slot: psi = 0
    assert ins[-1]["jointB_state_L2"] == JOINT_B_FREE


def test_curve_reentry_while_restoring_frees_again():
    p = CurveDetectionParams(dwell_time=0.1)
    vehicle = FakeVehicle(damping=2e7)   # slow restoring
    yaw = [10e-3] * 100 + [0.0] * 40 + [10e-3] * 40
    _, outs = closed_loop(CURVE_DETECTION, yaw, yaw, vehicle=vehicle, params=p)
    modes = [o["mode_TL"] for o in outs]
    assert MODE_RESTORING in modes[100:140] and MODE_CONVENTIONAL not in modes[100:]
    assert modes[-1] == MODE_PERFECT_STEERING and outs[-1]["jointB_command_L1"] == COMMAND_FREE


def test_always_locked_restores_a_lever_that_starts_free():
    vehicle = FakeVehicle(joint_b=JOINT_B_FREE)
    vehicle.psi.update(L1=0.01, L2=-0.004, L3=0.002, L4=0.0)
    ins, outs = closed_loop(ALWAYS_LOCKED, [0.0] * 300, [0.0] * 300, vehicle=vehicle)
    assert all(o[f"jointB_command_{s}"] == COMMAND_LOCK for o in outs for s in LEVER_SLOTS)
    assert outs[0]["mode_TL"] == MODE_RESTORING and outs[0]["restoring_force_L1"] == -20e3
    assert outs[0]["restoring_force_L2"] == pytest.approx(8e3)
    assert outs[-1]["mode_TL"] == outs[-1]["mode_TR"] == MODE_CONVENTIONAL
    assert all(vehicle.state[s] == JOINT_B_LOCKED for s in LEVER_SLOTS)


def test_always_free_ignores_the_track():
    _, outs = closed_loop(ALWAYS_FREE, ramp_up_down(), ramp_up_down())
    assert all(o["mode_TL"] == o["mode_TR"] == MODE_PERFECT_STEERING for o in outs)
    assert all(o[f"jointB_command_{s}"] == COMMAND_FREE and o[f"restoring_force_{s}"] == 0.0
               for o in outs for s in LEVER_SLOTS)


# =================================================================================== preview
def test_curvature_preview_hysteresis_dwell_distance_and_trailing_delay():
    p = CurvaturePreviewParams()          # dwell 5 m at 30 m/s = 1/6 s; trailing 17.5 m -> 0.5833 s
    h = 0.01
    kappa = [(-1.0 / 1000.0) * min(1.0, i / 300) for i in range(600)]            # left/right alike
    kappa += [(-1.0 / 1000.0) * max(0.0, 1 - i / 300) for i in range(600)]
    outs = run(CURVATURE_PREVIEW, [{"curvature_preview": k} for k in kappa], h=h)
    t_out = np.arange(1, len(kappa) + 1) * h
    m_tl = [o["mode_TL"] for o in outs]
    m_tr = [o["mode_TR"] for o in outs]
    i_up = first_true([abs(k) > p.unlock_curvature for k in kappa])
    i_free = first_true([m == MODE_PERFECT_STEERING for m in m_tl])
    assert t_out[i_free] == pytest.approx(i_up * h + p.dwell_distance / p.speed, abs=h)
    assert t_out[i_free] >= i_up * h + p.dwell_distance / p.speed - 1e-9
    i_tr = first_true([m == MODE_PERFECT_STEERING for m in m_tr])
    delay = p.bogie_spacing / p.speed
    assert t_out[i_tr] >= t_out[i_free] + delay - 1e-9 and t_out[i_tr] < t_out[i_free] + delay + h
    i_down = first_true([i > i_up and abs(k) < p.relock_curvature for i, k in enumerate(kappa)])
    i_back = first_true([i > i_free and m != MODE_PERFECT_STEERING for i, m in enumerate(m_tl)])
    assert i_back * h >= i_down * h + p.dwell_distance / p.speed - h
    assert t_out[i_back] == pytest.approx(i_down * h + p.dwell_distance / p.speed, abs=h)
    i_tr_back = first_true([i > i_tr and m != MODE_PERFECT_STEERING for i, m in enumerate(m_tr)])
    assert i_tr_back - i_back in (math.floor(delay / h), math.ceil(delay / h))
    # spacing 0: both bogies together
    outs0 = run(CURVATURE_PREVIEW, [{"curvature_preview": k} for k in kappa], h=h,
                params=CurvaturePreviewParams(bogie_spacing=0.0))
    assert all(o["mode_TL"] == o["mode_TR"] for o in outs0)


def test_state_dicts_round_trip_through_json():
    yaw = ramp_up_down()[:700]
    for c in CONTROLLERS.values():
        params = c.params_type()
        state, t = c.initial_state(params), 0.0
        for i, y in enumerate(yaw):
            state, _ = c.step(params, state, {**default_inputs(), "relative_yaw_TL": y,
                                              "curvature_preview": y / 8.75}, t, H)
            t += H
        back = c.state_from_dict(json.loads(json.dumps(c.state_to_dict(state))))
        assert back == state, c.name


# ================================================================================== FMU tier
def _recorded_sequence():
    """Inputs of a closed-loop run (curve_detection + FakeVehicle): yaw, curvature, angles, joint states."""
    yaw = ramp_up_down(t_ramp=1.5, t_hold=1.0, h=0.02)
    lag = 15
    yaw_tr = [0.0] * lag + yaw[:-lag]
    ins, _ = closed_loop(CURVE_DETECTION, yaw, yaw_tr, curvature=[y / 8.75 for y in yaw], h=0.02)
    return ins


@pytest.fixture(scope="session")
def controller_fmus(built_fmus):
    """The four controller FMUs (built once per session in conftest.py): {model name: path}."""
    from bogie.cosim.build import CONTROLLERS as NAMES

    return {n: str(built_fmus[n]) for n in NAMES}


class Slave:
    """fmpy FMU2Slave with name-based get/set (test helper)."""

    def __init__(self, path, name="ctrl", logging_on=True):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.md = read_model_description(path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.dir = extract(path)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(loggingOn=logging_on)

    def init(self, **params):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.set(params)
        self.fmu.exitInitializationMode()

    def set(self, values):
        for name, value in values.items():
            v = self.vars[name]
            if v.type == "Real":
                self.fmu.setReal([v.valueReference], [float(value)])
            else:
                self.fmu.setInteger([v.valueReference], [int(value)])

    def get(self, names=OUTPUT_NAMES):
        reals = [n for n in names if self.vars[n].type == "Real"]
        ints = [n for n in names if self.vars[n].type == "Integer"]
        out = dict(zip(reals, self.fmu.getReal([self.vars[n].valueReference for n in reals])))
        out.update(zip(ints, self.fmu.getInteger([self.vars[n].valueReference for n in ints])))
        return {n: out[n] for n in names}

    def run(self, seq, h, t0=0.0):
        rows, t = [], t0
        for u in seq:
            self.set(u)
            self.fmu.doStep(t, h)
            rows.append(self.get())
            t = t + h
        return rows

    def close(self):
        import shutil

        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.mark.fmi
def test_fmus_validate(controller_fmus):
    from fmpy.validation import validate_fmu

    assert set(controller_fmus) == set(CONTROLLERS)
    for name, path in controller_fmus.items():
        assert validate_fmu(path) == [], name


@pytest.mark.fmi
def test_fmus_match_the_contract(controller_fmus):
    from fmpy import read_model_description

    for name, path in controller_fmus.items():
        md = read_model_description(path)
        assert md.coSimulation.modelIdentifier == name
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
        got = {v.name: v for v in md.modelVariables}
        for v in CONTROLLER:
            assert got[v.name].causality == v.causality and got[v.name].type == v.type, (name, v.name)
        extras = CONTROLLERS[name].extra_parameters
        assert set(got) == {v.name for v in CONTROLLER} | {v.name for v in extras}
        for v in extras:
            assert got[v.name].variability == "fixed" and f"[{v.unit}]" in got[v.name].description
            assert float(got[v.name].start) == v.start
        # the outputs are calculated at initialisation (issue 8: no start declared); with the default
        # parameters and inputs they are the controller's initial outputs
        init = CONTROLLERS[name].outputs(CONTROLLERS[name].params_type(), CONTROLLERS[name].initial_state(),
                                         default_inputs())
        from fmpy import extract
        from fmpy.fmi2 import FMU2Slave

        slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=name, instanceName="c")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        for n in OUTPUT_NAMES:
            assert got[n].initial == "calculated" and got[n].start is None, (name, n)
            get = slave.getReal if got[n].type == "Real" else slave.getInteger
            assert float(get([got[n].valueReference])[0]) == init[n], (name, n)
        slave.terminate()
        slave.freeInstance()


@pytest.mark.fmi
@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_fmu_reproduces_step_function_exactly(controller_fmus, name):
    seq = _recorded_sequence()
    h = 0.02
    c = CONTROLLERS[name]
    params = c.make_params(dwell_time=0.3) if name == "ControllerCurveDetection" else c.params_type()
    expected = c.simulate(seq, h, params)
    s = Slave(controller_fmus[name])
    try:
        s.init(**({"dwell_time": 0.3} if name == "ControllerCurveDetection" else {}))
        got = s.run(seq, h)
    finally:
        s.close()
    assert got == expected   # bit-identical, Integer and Real outputs
    if name == "ControllerCurveDetection":
        modes = {r["mode_TL"] for r in got} | {r["mode_TR"] for r in got}
        assert modes == {MODE_CONVENTIONAL, MODE_PERFECT_STEERING, MODE_RESTORING}


@pytest.mark.fmi
def test_fmu_state_save_restore_and_serialize(controller_fmus):
    seq = _recorded_sequence()
    h, k = 0.02, 100            # snapshot in the middle of the first dwell/curve
    s = Slave(controller_fmus["ControllerCurveDetection"], "a")
    s2 = Slave(controller_fmus["ControllerCurveDetection"], "b")
    try:
        s.init()
        s.run(seq[:k], h)
        st = s.fmu.getFMUstate()
        blob = s.fmu.serializeFMUstate(st)
        first = s.run(seq[k:], h, t0=k * h)
        s.fmu.setFMUstate(st)
        again = s.run(seq[k:], h, t0=k * h)
        assert again == first
        s.fmu.freeFMUstate(st)
        s2.init(dwell_time=2.0, unlock_yaw=0.1)          # different parameters: the state restores them
        st2 = s2.fmu.deSerializeFMUstate(blob)
        s2.fmu.setFMUstate(st2)
        assert s2.run(seq[k:], h, t0=k * h) == first
        s2.fmu.freeFMUstate(st2)
        assert first == CURVE_DETECTION.simulate(seq, h)[k:]
    finally:
        s.close()
        s2.close()


@pytest.mark.fmi
def test_fmu_nan_input_is_discarded_and_instance_stays_usable(controller_fmus, capsys):
    from fmpy.fmi1 import FMICallException

    s = Slave(controller_fmus["ControllerCurveDetection"])
    s.init()
    s.run([{"relative_yaw_TL": 0.01}] * 3, 0.1)
    s.set({"relative_yaw_TL": float("nan")})
    with pytest.raises(FMICallException) as err:
        s.fmu.doStep(0.3, 0.1)
    assert err.value.status == 2
    with pytest.raises(FMICallException):        # still refused until a finite value is set
        s.fmu.doStep(0.3, 0.1)
    out = s.run([{"relative_yaw_TL": 0.01}] * 2, 0.1, t0=0.3)
    assert out[-1]["mode_TL"] == MODE_PERFECT_STEERING   # the dwell timer survived the refused steps
    s.set({"jointB_state_L1": 7})
    with pytest.raises(FMICallException) as err:
        s.fmu.doStep(0.5, 0.1)
    assert err.value.status == 2
    s.set({"jointB_state_L1": JOINT_B_LOCKED})
    s.fmu.doStep(0.5, 0.1)
    s.fmu.setReal([s.vars["mode_TL"].valueReference], [1.0])   # wrong type: refused, not fatal
    with pytest.raises(FMICallException) as err:
        s.fmu.doStep(0.6, 0.1)
    assert err.value.status == 2
    s.fmu.doStep(0.6, 0.1)                                      # one step only
    s.close()
    log = capsys.readouterr().out
    assert "rejected non-finite value nan for input relative_yaw_TL" in log
    assert "jointB_state_L1 must be 0 (free), 1 (restoring) or 2 (locked), got 7" in log
    assert "fmi2SetReal failed: TypeError" in log


@pytest.mark.fmi
def test_fmu_invalid_parameters_discard_every_step(controller_fmus, capsys):
    from fmpy.fmi1 import FMICallException

    s = Slave(controller_fmus["ControllerCurvaturePreview"])
    s.init(relock_curvature=1e-3, speed=-1.0)
    with pytest.raises(FMICallException) as err:
        s.fmu.doStep(0.0, 0.1)
    assert err.value.status == 2
    s.close()
    log = capsys.readouterr().out
    assert "relock_curvature" in log and "speed must be > 0" in log


@pytest.mark.fmi
def test_fmu_runs_outside_the_checkout(controller_fmus, tmp_path):
    # A separate process, foreign cwd, the checkout off sys.path: the FMU must use its shipped packages.
    script = textwrap.dedent(f"""
        import sys
        sys.path = [p for p in sys.path if p not in ("", ".", {os.fspath(_ROOT)!r})]  # the checkout itself off the path
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        path = {controller_fmus["ControllerAlwaysLocked"]!r}
        md = read_model_description(path); d = extract(path)
        vr = {{v.name: v.valueReference for v in md.modelVariables}}
        s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="x")
        s.instantiate(); s.setupExperiment(startTime=0.0); s.enterInitializationMode(); s.exitInitializationMode()
        s.setInteger([vr["jointB_state_L1"]], [1]); s.setReal([vr["lever_angle_L1"]], [0.001])
        s.doStep(0.0, 0.01)
        print(s.getReal([vr["restoring_force_L1"]])[0], s.getInteger([vr["mode_TL"]])[0])
        print(sys.modules["controller_fmu"].__file__.startswith(str(d)))
        s.terminate(); s.freeInstance()
    """)
    res = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.split()
    assert float(lines[0]) == -2000.0 and int(lines[1]) == MODE_RESTORING and lines[2] == "True"


@pytest.mark.fmi
def test_fmus_survive_many_instantiations_in_one_process(controller_fmus, tmp_path):
    # pythonfmu 0.7.0 releases a reference to the script module's namespace on every fmi2Instantiate
    # (bogie_core.slave_kit.ContractSlave.__init_subclass__); without the compensation the 2nd instantiation segfaulted.
    # A crash would kill pytest, so this runs in a subprocess.
    script = textwrap.dedent(f"""
        import gc
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        for path in {sorted(controller_fmus.values())!r}:
            md = read_model_description(path)
            d = extract(path)
            keep = []
            for i in range(25):
                s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=f"c{{i}}")
                s.instantiate(); s.setupExperiment(startTime=0.0)
                s.enterInitializationMode(); s.exitInitializationMode(); s.doStep(0.0, 0.01)
                if i % 5 == 0:
                    keep.append(s)          # some alive at the same time
                else:
                    s.terminate(); s.freeInstance()
                gc.collect()
            for s in keep:
                s.terminate(); s.freeInstance()
        print("done")
    """)
    res = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, (res.returncode, res.stderr[-2000:])
    assert res.stdout.strip().endswith("done")


@pytest.mark.fmi
def test_fmu_reset_and_foreign_state(controller_fmus, capsys):
    from fmpy.fmi1 import FMICallException

    free = Slave(controller_fmus["ControllerAlwaysFree"], "free")
    locked = Slave(controller_fmus["ControllerAlwaysLocked"], "locked")
    try:
        free.init()
        locked.init()
        u = {"lever_angle_L1": 0.01, "jointB_state_L1": JOINT_B_RESTORING}
        assert locked.run([u], 0.1)[0]["restoring_force_L1"] == -20e3
        # fmi2Reset makes a fresh Python object: back to the start values after a new initialization
        locked.fmu.reset()
        locked.init()
        assert locked.get(["restoring_force_L1", "mode_TL"]) == {"restoring_force_L1": 0.0,
                                                                 "mode_TL": MODE_CONVENTIONAL}
        assert locked.run([u], 0.1)[0]["mode_TL"] == MODE_RESTORING
        # a state serialized by another controller is refused (logged, then fmi2Discard), never fatal
        st = free.fmu.getFMUstate()
        blob = free.fmu.serializeFMUstate(st)
        free.fmu.freeFMUstate(st)
        st2 = locked.fmu.deSerializeFMUstate(blob)
        locked.fmu.setFMUstate(st2)
        locked.fmu.freeFMUstate(st2)
        with pytest.raises(FMICallException) as err:
            locked.fmu.doStep(0.2, 0.1)
        assert err.value.status == 2
        st3 = locked.fmu.deSerializeFMUstate(b"not json")
        locked.fmu.setFMUstate(st3)
        locked.fmu.freeFMUstate(st3)
    finally:
        free.close()
        locked.close()
    log = capsys.readouterr().out
    assert "FMU state of 'ControllerAlwaysFree', not 'ControllerAlwaysLocked'" in log
    assert "not a controller_fmu-state-1 FMU state" in log
