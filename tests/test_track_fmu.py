"""Tests of the track FMU (track_fmu/track_slave.py, model BogieTrack).

In-process tier: the slave's output function (TrackModel.outputs) and the
Fmi2Slave object itself, against the track physics of track_fmu called
directly and against closed forms. FMU tier (@pytest.mark.fmi): the built FMU
validated by fmpy, run by fmpy against the in-process values, its state hooks,
and a bad route failing cleanly in a separate process.
"""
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

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # bogie_core.contracts is not in the (older) editable install
    sys.path.insert(0, str(ROOT))

from bogie_core.contracts import BODIES_WITH_FRAMES, TRACK  # noqa: E402
from track_fmu import (  # noqa: E402
    IrregularityField,
    get_route,
    linearised_frame_offsets,
    route_from_dict,
)
from track_fmu.track_model import (  # noqa: E402
    CHUNK_LENGTH,
    IRREGULARITY_STEP,
    TrackModel,
    body_offsets,
)
from track_fmu.track_slave import BogieTrack  # noqa: E402

OUTPUTS = [v.name for v in TRACK if v.causality == "output"]
PARAMS = {v.name: v for v in TRACK if v.causality == "parameter"}
from bogie_core.names import WHEELSETS  # noqa: E402


def curve_route(radius, direction=1, cant=0.05, length=3000.0):
    return json.dumps({"sections": [{"type": "curve", "length": length, "radius": radius,
                                     "direction": direction, "cant": cant}]})


# =========================================================================== in-process tier
@pytest.mark.parametrize("direction", [1, -1])
def test_curve_frames_are_x_over_R_and_versine(direction):
    # Uniform curve: each body's local frame is yawed x/R and shifted x^2/(2R) relative to the
    # carbody's (Li, thesis, Sec. 2.1; thesis README). The linearised form is exact there, so
    # 1e-12 relative (rounding of the Gauss-Legendre sums). Rates vanish (1e-12 absolute).
    R, v, g = 500.0, 35.0, 9.81
    m = TrackModel({"route": curve_route(R, direction), "irregularities": "none", "speed": v,
                    "start_distance": 1000.0, "g": g, "preview_distance": 15.0})
    xs = body_offsets(8.75, 1.25)
    for t in (0.0, 3.3, 10.0):
        o = m.outputs(t)
        assert o["distance"] == 1000.0 + v * t
        k = direction / R
        for b in BODIES_WITH_FRAMES:
            x = xs[b]
            assert o[f"frame_yaw_{b}"] == pytest.approx(x * k, rel=1e-12)
            assert o[f"frame_lateral_{b}"] == pytest.approx(x * x * k / 2, rel=1e-12)
            assert abs(o[f"frame_yaw_rate_{b}"]) < 1e-12
            assert abs(o[f"frame_lateral_rate_{b}"]) < 1e-12
        for w in WHEELSETS:
            assert o[f"curvature_{w}"] == pytest.approx(k, rel=1e-15)
            assert o[f"alignment_{w}"] == 0.0 and o[f"crosslevel_{w}"] == 0.0   # irregularities "none"
        assert o["curvature"] == pytest.approx(k, rel=1e-15)
        assert o["curvature_preview"] == pytest.approx(k, rel=1e-15)
        assert o["cant"] == pytest.approx(direction * 0.05, rel=1e-15)          # signed like the curvature
        # Eq. (1-2): phi_d = v^2 kappa / g - phi_r
        assert o["cant_deficiency"] == pytest.approx(v * v * k / g - direction * 0.05, rel=1e-13)


@pytest.mark.parametrize("route_name", ["default", "reverse-curves", "thesis-transition"])
def test_outputs_equal_track_physics_called_directly(route_name):
    # Every geometric output against track_fmu's quadrature form at the bodies' positions s + x. The FMU uses
    # the tabulated FrameTable (cubic Hermite heading on a 0.05 m grid): its error is O(h^4) in the heading,
    # measured < 2e-6 relative on these routes (largest next to a curvature kink); the curvature is the interpolant's derivative (< 1e-7 1/m off,
    # largest at the kink where a cubic parabola starts). Tolerances: 5e-6 relative (+1e-9 m/rad), 1e-7 1/m.
    v, s0, a, l0, prev = 27.0, 40.0, 1.1, 9.0, 25.0
    m = TrackModel({"route": route_name, "irregularities": "none", "speed": v, "start_distance": s0,
                    "a": a, "l0": l0, "preview_distance": prev})
    route = get_route(route_name)
    xs = body_offsets(l0, a)
    x = np.array([xs[b] for b in BODIES_WITH_FRAMES])
    for t in np.linspace(0.0, (route.length - s0) / v + 2.0, 37):
        o = m.outputs(t)
        s = s0 + v * t
        assert o["distance"] == s
        dpsi, dy = linearised_frame_offsets(route, s, x)
        for i, b in enumerate(BODIES_WITH_FRAMES):
            assert o[f"frame_yaw_{b}"] == pytest.approx(dpsi[i], rel=5e-6, abs=1e-9)
            assert o[f"frame_lateral_{b}"] == pytest.approx(dy[i], rel=5e-6, abs=1e-9)
        for w in WHEELSETS:
            assert o[f"curvature_{w}"] == pytest.approx(float(route.curvature(s + xs[w])), abs=1e-7)
        assert o["curvature"] == pytest.approx(float(route.curvature(s)), abs=1e-7)
        assert o["curvature_preview"] == pytest.approx(float(route.curvature(s + l0 + a + prev)), abs=1e-7)
        assert o["cant"] == float(route.cant(s))
        assert o["cant_deficiency"] == pytest.approx(v * v * o["curvature"] / 9.81 - o["cant"], rel=1e-14, abs=1e-17)


@pytest.mark.parametrize("route_name", ["default", "reverse-curves"])
def test_rates_match_finite_differences(route_name):
    # frame_*_rate = d/dt of frame_* at ds/dt = v, against the fourth-order central difference
    # (f(-2h) - 8 f(-h) + 8 f(h) - f(2h)) / 12h with h = 2e-3 s (ds = 6 cm): truncation
    # ~ h^4 v^5 |d^5 theta/ds^5| / 30 and rounding ~ 1e-16 / h, both < 1e-11; tolerance
    # 1e-8 * max(|rate|, 1e-3) + 1e-10 (the tabulated integral Theta reaches ~100 m*rad, so its rounding
    # ~1e-14 over 12h gives ~1e-12..1e-10). Times where a body is within 4h v of a section
    # joint (where the curvature has a kink or jump) are skipped.
    v, s0, dt = 30.0, 20.0, 2e-3
    m = TrackModel({"route": route_name, "irregularities": "none", "speed": v, "start_distance": s0})
    route = get_route(route_name)
    joints = np.asarray(route.starts)
    xs = body_offsets(8.75, 1.25)
    checked = 0
    for t in np.linspace(1.0, (route.length - s0) / v, 61):
        s = s0 + v * t
        if any(np.min(np.abs(joints - (s + xs[b]))) < 4 * v * dt for b in BODIES_WITH_FRAMES) or \
                np.min(np.abs(joints - s)) < 4 * v * dt:
            continue
        o = m.outputs(t)
        f = {k: m.outputs(t + k * dt) for k in (-2, -1, 1, 2)}
        for b in BODIES_WITH_FRAMES:
            for q in ("yaw", "lateral"):
                n = f"frame_{q}_{b}"
                fd = (f[-2][n] - 8 * f[-1][n] + 8 * f[1][n] - f[2][n]) / (12 * dt)
                rate = o[f"frame_{q}_rate_{b}"]
                assert abs(fd - rate) <= 1e-8 * max(abs(rate), 1e-3) + 1e-10, (route_name, t, b, q, fd, rate)
        checked += 1
    assert checked > 40
    # and the rates are not trivially zero on this route
    rates = [abs(m.outputs(t)["frame_yaw_rate_w1"]) for t in np.linspace(1.0, (route.length - s0) / v, 61)]
    assert max(rates) > 1e-3


def test_irregularities_lag_between_wheelsets():
    # Each wheelset samples the irregularity at its own distance s + x_w, so wheelset i sees
    # at t what wheelset 1 saw at t - (x_1 - x_i)/v; wheelset 4: 2 (l0 + a) / v
    # (= 0.5 s here). Same table, same distance up to 1e-14 m: 1e-12 m absolute.
    v, l0, a = 40.0, 8.75, 1.25
    m = TrackModel({"route": "default", "irregularities": "fra6", "seed": 11, "speed": v,
                    "l0": l0, "a": a, "start_distance": 20.0})
    xs = body_offsets(l0, a)
    ts = np.arange(0.5, 5.0, 0.01)
    for w in ("w2", "w3", "w4"):
        lag = (xs["w1"] - xs[w]) / v
        for t in ts:
            late, early = m.outputs(t), m.outputs(t - lag)
            assert late[f"alignment_{w}"] == pytest.approx(early["alignment_w1"], abs=1e-12)
            assert late[f"crosslevel_{w}"] == pytest.approx(early["crosslevel_w1"], abs=1e-12)
    assert 2 * (l0 + a) / v == 0.5
    series = [m.outputs(t)["alignment_w1"] for t in ts]
    assert np.std(series) > 1e-4   # a real signal, not zeros


def test_irregularities_equal_the_field_at_the_wheelset_distances():
    # Against IrregularityField directly: (i) the same table (with_grid on the same aligned
    # chunk) to 1e-15 m; (ii) the exact cosine sums within the linear-interpolation bound
    # h^2/8 sum a_k (2 pi n_k)^2 (SpectralSeries docstring). Scale factor applied linearly.
    scale, seed = 1.7, 5
    m = TrackModel({"route": "reverse-curves", "irregularities": "thesis", "seed": seed, "speed": 25.0,
                    "irregularity_scale": scale, "min_wavelength": 2.0, "max_wavelength": 200.0})
    field = IrregularityField.from_source("thesis", seed, band=(1 / 200.0, 1 / 2.0))
    xs = body_offsets(8.75, 1.25)
    bounds = [IRREGULARITY_STEP ** 2 / 8 * np.sum(ch.amplitudes * (2 * np.pi * ch.frequencies) ** 2)
              for ch in (field.alignment, field.crosslevel)]
    for t in (0.0, 1.234, 7.77, 12.0, 30.0):
        o = m.outputs(t)
        for w in WHEELSETS:
            s = 20.0 + 25.0 * t + xs[w]
            k = math.floor(s / CHUNK_LENGTH)
            chunk = field.with_grid(k * CHUNK_LENGTH, (k + 1) * CHUNK_LENGTH, IRREGULARITY_STEP)
            assert o[f"alignment_{w}"] == pytest.approx(scale * float(chunk.alignment(s)), abs=1e-15)
            assert o[f"crosslevel_{w}"] == pytest.approx(scale * float(chunk.crosslevel(s)), abs=1e-15)
            exact_a = float(field.alignment.evaluate_direct(s))
            exact_c = float(field.crosslevel.evaluate_direct(s))
            assert abs(o[f"alignment_{w}"] - scale * exact_a) <= scale * bounds[0]
            assert abs(o[f"crosslevel_{w}"] - scale * exact_c) <= scale * bounds[1]


def test_irregularity_lead_in_starts_the_vehicle_on_the_design_track():
    # issue 12 (the start transient of the nonlinear runs): with irregularity_lead_in = L the irregularities
    # rise as (1 - cos(pi xi))/2, xi = (s - s_lead0)/L, from the leading wheelset's start position s_lead0:
    # zero at every wheelset at t = 0 (exactly), the unramped values bit for bit once s >= s_lead0 + L
    # (weight exactly 1), in between the ramp's weight times them (1e-15 m); 0 is the unramped track
    v, lead_in = 20.0, 50.0
    p = {"route": "default", "irregularities": "fra6", "seed": 1, "speed": v, "start_distance": 20.0}
    full, ramped = TrackModel(p), TrackModel({**p, "irregularity_lead_in": lead_in})
    assert TrackModel({**p, "irregularity_lead_in": 0.0}).outputs(3.0) == full.outputs(3.0)
    xs = body_offsets(8.75, 1.25)
    s_lead0 = 20.0 + xs["w1"]
    o0 = ramped.outputs(0.0)
    for w in WHEELSETS:
        assert o0[f"alignment_{w}"] == 0.0 and o0[f"crosslevel_{w}"] == 0.0
    assert max(abs(full.outputs(0.0)[f"alignment_{w}"]) for w in WHEELSETS) > 1e-3  # what it removes
    for t in np.arange(0.0, 8.0, 0.05):
        a, b = full.outputs(t), ramped.outputs(t)
        for w in WHEELSETS:
            xi = min(max((20.0 + v * t + xs[w] - s_lead0) / lead_in, 0.0), 1.0)
            weight = 0.5 * (1.0 - math.cos(math.pi * xi))
            for q in ("alignment", "crosslevel"):
                if xi == 1.0:
                    assert b[f"{q}_{w}"] == a[f"{q}_{w}"]
                else:
                    assert b[f"{q}_{w}"] == pytest.approx(weight * a[f"{q}_{w}"], abs=1e-15)
    with pytest.raises(ParameterError, match=r"parameter irregularity_lead_in: must be >= 0, got -1"):
        TrackModel({**p, "irregularity_lead_in": -1.0})


def test_eager_and_lazy_tabulation_give_identical_outputs():
    # stop time known (tables built at initialisation) or not (built chunk by chunk when
    # reached): bit-identical outputs, because the chunks sit on one global grid.
    p = {"route": "default", "irregularities": "fra4", "seed": 2, "speed": 50.0}
    eager = TrackModel(p, start_time=0.0, stop_time=20.0)
    lazy = TrackModel(p, start_time=0.0, stop_time=None)
    assert len(eager.irregularities.chunks) >= 5 and len(lazy.irregularities.chunks) == 1
    for t in np.linspace(0.0, 20.0, 81):
        assert eager.outputs(t) == lazy.outputs(t)
    # beyond the route (straight continuation) and before its start: still finite
    for t in (-5.0, 40.0):
        assert all(np.isfinite(list(lazy.outputs(t).values())))


def test_track_model_reports_every_bad_parameter():
    with pytest.raises(ParameterError) as err:
        TrackModel({"route": "no-such-route", "irregularities": "fra9", "speed": 0.0, "a": -1.0})
    msg = str(err.value)
    for culprit in ("parameter route", "no-such-route", "parameter irregularities", "fra9",
                    "parameter speed", "parameter a"):
        assert culprit in msg
    assert len(err.value.problems) == 4
    with pytest.raises(ParameterError, match=r"parameter route: invalid JSON"):
        TrackModel({"route": '{"sections": [ {"type": "curve"'})
    with pytest.raises(ParameterError, match=r"parameter route: section 0 \(curve\): missing keys"):
        TrackModel({"route": '{"sections": [{"type": "curve", "length": 10}]}'})
    with pytest.raises(ParameterError, match="parameter max_wavelength"):
        TrackModel({"min_wavelength": 10.0, "max_wavelength": 5.0})
    with pytest.raises(ParameterError, match="unknown parameter 'sped'"):
        TrackModel({"sped": 3.0})
    with pytest.raises(ParameterError, match="parameter seed"):
        TrackModel({"seed": -3})
    # "none" needs no seed and gives zero irregularities
    assert TrackModel({"irregularities": "none", "seed": -3}).outputs(1.0)["alignment_w4"] == 0.0


# ------------------------------------------------------------------- the slave object, in process
def make_slave(params=None, start=0.0, stop=None):
    s = BogieTrack(instance_name="track", resources=str(ROOT))
    vr = {v.name: k for k, v in s.vars.items()}
    for name, value in (params or {}).items():
        t = PARAMS[name].type
        {"Real": s.set_real, "Integer": s.set_integer, "String": s.set_string,
         "Boolean": s.set_boolean}[t]([vr[name]], [value])
    s.setup_experiment(start, stop, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s, vr


def read_outputs(s, vr):
    return dict(zip(OUTPUTS, s.get_real([vr[n] for n in OUTPUTS])))


def test_slave_registers_the_track_contract():
    s = BogieTrack(instance_name="x", resources=str(ROOT))
    assert [v.name for v in s.vars.values()] == [v.name for v in TRACK]
    assert list(s.vars) == list(range(len(TRACK)))


def test_slave_outputs_valid_at_start_and_follow_the_model():
    p = {"route": "reverse-curves", "irregularities": "fra5", "seed": 4, "speed": 33.0, "start_distance": 90.0}
    s, vr = make_slave(p, start=2.0)
    model = TrackModel(p, start_time=2.0)
    out0 = read_outputs(s, vr)
    assert out0 == model.outputs(2.0)                # valid right after initialisation, t = start
    assert out0["distance"] == 90.0 + 33.0 * 2.0
    t0, h = 2.0, 0.01
    for n in range(50):
        assert s.do_step(t0 + n * h, h) is True
    t = t0 + 50 * h  # the FMU reports on its grid t0 + k*h, never a running sum of steps
    assert read_outputs(s, vr) == model.outputs(t)
    assert read_outputs(s, vr)["distance"] == 90.0 + 33.0 * t


@pytest.mark.parametrize("params, culprit", [
    ({"route": "no-such-route"}, "no-such-route"),
    ({"route": "{not json"}, "invalid JSON"),
    ({"irregularities": "fra0"}, "parameter irregularities"),
    ({"speed": -3.0}, "parameter speed"),
    ({"speed": 0.0}, "parameter speed"),
    ({"speed": float("nan")}, "speed"),
])
def test_slave_bad_parameters_fail_cleanly(params, culprit):
    from pythonfmu.enums import Fmi2Status

    s, vr = make_slave(params)                       # exit_initialization_mode must not raise
    errors = [m.msg for m in s.log_queue if m.status == Fmi2Status.error]
    assert errors and culprit in errors[0]
    assert all(math.isnan(x) for x in read_outputs(s, vr).values())
    s.log_queue.clear()
    assert s.do_step(0.0, 0.01) is False             # -> fmi2Discard
    assert culprit in s.log_queue[-1].msg and s.log_queue[-1].status == Fmi2Status.error


def test_slave_state_save_restore_and_serialisation():
    # times on the grid n*h (the master's t0 + n*h); the restored runs must be bit-identical
    p = {"route": "default", "irregularities": "fra6", "seed": 9, "speed": 31.0}
    s, vr = make_slave(p)
    h = 0.02
    for n in range(100):
        s.do_step(n * h, h)
    state = s._get_fmu_state()
    blob = BogieTrack._fmu_state_to_bytes(state)
    ref = []
    for n in range(100, 130):
        s.do_step(n * h, h)
        ref.append(read_outputs(s, vr))
    s._set_fmu_state(state)                          # same instance
    assert read_outputs(s, vr)["distance"] == 20.0 + 31.0 * (100 * h)
    again = []
    for n in range(100, 130):
        s.do_step(n * h, h)
        again.append(read_outputs(s, vr))
    assert again == ref
    other, vr2 = make_slave({"route": "thesis-transition", "irregularities": "none", "speed": 5.0})
    other._set_fmu_state(BogieTrack._fmu_state_from_bytes(blob))
    third = []
    for n in range(100, 130):
        other.do_step(n * h, h)
        third.append(read_outputs(other, vr2))
    assert third == ref


# ================================================================================== FMU tier
@pytest.fixture(scope="session")
def track_fmu_path(built_fmus):
    return built_fmus["BogieTrack"]


def _fmpy_slave(fmu, instance="track", logger=None):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    d = extract(str(fmu))
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=instance)
    return s, {v.name: v.valueReference for v in md.modelVariables}, d


def _set_params(s, vr, params):
    for name, value in params.items():
        t = PARAMS[name].type
        if t == "Real":
            s.setReal([vr[name]], [value])
        elif t == "Integer":
            s.setInteger([vr[name]], [value])
        else:
            s.setString([vr[name]], [value])


@pytest.mark.fmi
def test_fmu_validates(track_fmu_path):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(track_fmu_path)) == []
    md = read_model_description(str(track_fmu_path))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert [v.name for v in md.modelVariables] == [v.name for v in TRACK]


@pytest.mark.fmi
def test_fmu_run_matches_in_process_values(track_fmu_path):
    import shutil

    p = {"route": "reverse-curves", "irregularities": "fra6", "seed": 3, "speed": 37.5,
         "start_distance": 60.0, "preview_distance": 40.0}
    s, vr, d = _fmpy_slave(track_fmu_path)
    try:
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        _set_params(s, vr, p)
        s.exitInitializationMode()
        model = TrackModel(p)
        out_vrs = [vr[n] for n in OUTPUTS]
        h = 0.01
        rows_fmu, rows_ref = [s.getReal(out_vrs)], [[model.outputs(0.0)[n] for n in OUTPUTS]]
        for n in range(300):  # time t0 + n*h, never summed; the FMU reports at (n+1)*h
            s.doStep(n * h, h)
            rows_ref.append([model.outputs((n + 1) * h)[n_] for n_ in OUTPUTS])
            rows_fmu.append(s.getReal(out_vrs))
        t = 300 * h
        np.testing.assert_allclose(np.array(rows_fmu), np.array(rows_ref), rtol=1e-12, atol=1e-15)
        # the FMU's state hooks through FMI: get, serialize, de-serialize, set
        st = s.getFMUstate()
        blob = s.serializeFMUstate(st)
        tail = []
        for _ in range(20):
            s.doStep(t + len(tail) * h, h)
            tail.append(s.getReal(out_vrs))
        s.setFMUstate(s.deSerializeFMUstate(blob))
        again = []
        for _ in range(20):
            s.doStep(t + len(again) * h, h)
            again.append(s.getReal(out_vrs))
        assert again == tail
        s.freeFMUstate(st)
        s.terminate()
        s.freeInstance()
    finally:
        shutil.rmtree(d, ignore_errors=True)


_BAD_PARAMS_SCRIPT = textwrap.dedent(r'''
    import json, math, shutil, sys
    from ctypes import byref
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, defaultCallbacks
    from fmpy.logging import addLoggerProxy

    fmu, cases = sys.argv[1], json.loads(sys.argv[2])
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    results = []
    for params in cases:
        messages = []
        def log(env, inst, status, cat, msg):
            messages.append((status, msg.decode()))
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(log)
        cb.allocateMemory = defaultCallbacks.allocateMemory
        cb.freeMemory = defaultCallbacks.freeMemory
        addLoggerProxy(byref(cb))
        d = extract(fmu)
        s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="BogieTrack", instanceName="bad")
        s.instantiate(callbacks=cb, loggingOn=True)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        for k, v in params.items():
            (s.setString if isinstance(v, str) else s.setReal)([vr[k]], [v])
        s.exitInitializationMode()                    # must not raise (no fmi2Fatal)
        distance = s.getReal([vr["distance"]])[0]
        try:
            s.doStep(0.0, 0.01)
            status = 0
        except FMICallException as e:
            status = e.status
        s.terminate()
        s.freeInstance()
        shutil.rmtree(d, ignore_errors=True)
        results.append({"distance_is_nan": math.isnan(distance), "step_status": status,
                        "errors": [m for st, m in messages if st == 3]})
    mods = sys.modules.get("track_fmu")
    print(json.dumps({"results": results, "track_fmu_file": getattr(mods, "__file__", None)}))
''')


@pytest.mark.fmi
def test_fmu_bad_parameters_fail_cleanly_without_crash(track_fmu_path, tmp_path):
    # A separate process (a crash must not take pytest down, and the FMU must run from its
    # own resources, not from this checkout): bad route / JSON / source / speed -> error
    # logged naming the culprit, NaN outputs, fmi2Discard (2) from doStep, clean exit.
    cases = [{"route": "no-such-route"}, {"route": "{broken json"}, {"irregularities": "fra7"},
             {"speed": -1.0}]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, "-c", _BAD_PARAMS_SCRIPT, str(track_fmu_path), json.dumps(cases)],
                          capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    culprits = ["no-such-route", "invalid JSON", "fra7", "parameter speed"]
    for res, culprit in zip(out["results"], culprits):
        assert res["distance_is_nan"]
        assert res["step_status"] == 2
        assert any(culprit in m for m in res["errors"]), res["errors"]
    # the FMU ran its own shipped copy of track_fmu (resources/), not the checkout's
    assert out["track_fmu_file"] and not out["track_fmu_file"].startswith(str(ROOT))
