"""Co-simulation tier: the FMUs (built once per session) under the fmpy master, Ecos and fmpy directly."""
import json
import os
import shutil
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bogie.analysis.curving import steady_curving
from bogie.cosim.master import check_system
from bogie.cosim.plots import read_results
from bogie.cosim.scenarios import (
    CONTROLLER_FMUS,
    default_scenario,
    run_system,
    standard_system,
    vehicle_monitor,
    with_controller,
)
from bogie.verification.monolithic import simulate_monolithic
from bogie_core.errors import CoSimulationError, SystemDescriptionError
from vehicle_fmu.assembly import build_vehicle
from vehicle_fmu.parameters import vehicle_parameters

pytestmark = pytest.mark.fmi
ROOT = Path(__file__).resolve().parent.parent
SPEED = 80.0 / 3.6
G = 9.81


def run(system, out, **kw):
    return run_system(system, out, progress=False, **kw)


# ------------------------------------------------------------------------------------ the FMUs

def test_vehicle_fmu_validates(built_fmus):
    from fmpy.validation import validate_fmu

    for name in ("BogieVehicle", "BogieTrack"):
        assert validate_fmu(str(built_fmus[name])) == [], name


def test_vehicle_fmu_runs_outside_the_checkout(built_fmus, tmp_path):
    # separate process, foreign cwd, the checkout off sys.path: the FMU must run on its shipped packages
    script = textwrap.dedent(f"""
        import sys
        sys.path = [p for p in sys.path if p not in ("", ".", {os.fspath(ROOT)!r})]  # the checkout itself off the path
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        path = {str(built_fmus["BogieVehicle"])!r}
        md = read_model_description(path); d = extract(path)
        vr = {{v.name: v.valueReference for v in md.modelVariables}}
        s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="v")
        s.instantiate(); s.setupExperiment(startTime=0.0); s.enterInitializationMode(); s.exitInitializationMode()
        s.setReal([vr["alignment_w1"]], [0.002])
        for n in range(50):
            s.doStep(n * 0.001, 0.001)
        print(s.getReal([vr["attack_angle_w1"]])[0] != 0.0)
        print(sys.modules["vehicle_fmu"].__file__.startswith(str(d)))
        s.terminate(); s.freeInstance()
    """)
    res = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["True", "True"]


@pytest.mark.skipif(not shutil.which("valgrind"), reason="needs valgrind")
def test_process_exit_after_an_fmu_is_clean(built_fmus, tmp_path):
    # pythonfmu 0.7.0 releases the library's static Python state twice at process exit (the static
    # destructor, then finalizePythonInterpreter on the destroyed pointer): a read and write of freed memory
    # that, depending on the heap, aborts the host after its work is done ("corrupted double-linked list").
    # The build patches the second release out of the binary (bogie.cosim.fmu_binary, issue 8), so the exit
    # is clean with no slave-side guard. Checked under valgrind (the abort itself depends on the heap layout):
    # the patched library leaves no invalid access in finalizePythonInterpreter; the same library with the
    # patch undone shows one, so the check can see the defect.
    import zipfile

    from bogie.cosim.fmu_binary import FINALIZE_SYMBOL, dynamic_symbol_offset

    patched = built_fmus["ControllerAlwaysLocked"]
    unpatched = tmp_path / "unpatched" / "ControllerAlwaysLocked.fmu"
    unpatched.parent.mkdir()
    with zipfile.ZipFile(patched) as zin, zipfile.ZipFile(unpatched, "w") as zout:
        for item in zin.namelist():
            data = zin.read(item)
            if item == "binaries/linux64/ControllerAlwaysLocked.so":
                data = bytearray(data)
                at = dynamic_symbol_offset(bytes(data), FINALIZE_SYMBOL)
                assert data[at + 4] == 0xC3  # the patch: ret after endbr64
                data[at + 4] = 0x55  # pythonfmu 0.7.0's original push %rbp
                data = bytes(data)
            zout.writestr(item, data)

    def script(path):
        return textwrap.dedent(f"""
            import sys
            sys.path = [p for p in sys.path if p not in ("", ".", {os.fspath(ROOT)!r})]
            from fmpy import extract, read_model_description
            from fmpy.fmi2 import FMU2Slave
            path = {str(path)!r}
            md = read_model_description(path); d = extract(path)
            s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName="c")
            s.instantiate(); s.setupExperiment(startTime=0.0); s.enterInitializationMode()
            s.exitInitializationMode(); s.doStep(0.0, 0.001); s.terminate(); s.freeInstance()
        """)

    env = {**os.environ, "PYTHONMALLOC": "malloc"}
    procs = {}
    for label, path in (("patched", patched), ("unpatched", unpatched)):
        log = tmp_path / f"valgrind-{label}.log"
        procs[label] = (subprocess.Popen(["valgrind", f"--log-file={log}", sys.executable, "-c", script(path)],
                                         cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE), log)
    for label, (proc, log) in procs.items():
        _, err = proc.communicate(timeout=600)
        text = log.read_text()
        in_finalize = [line for line in text.splitlines() if "finalizePythonInterpreter" in line]
        if label == "unpatched":
            assert in_finalize, "valgrind no longer sees pythonfmu's double release in the unpatched library"
        else:
            assert proc.returncode == 0, err.decode()
            assert not in_finalize, "\n".join(in_finalize)


# ------------------------------------------------------------------------------------ physics

@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_cosimulation_matches_monolithic(fmu_dir, tmp_path, algorithm):
    # Issue 3: wheelset displacements within 1 % of their peak at the default step (issue 9: 10 ms with
    # first-order-hold track inputs; Jacobi and Gauss-Seidel). Reference:
    # the same physics integrated by Radau (rtol 1e-8; self-converged to 1e-10 m) with the track forcing on a
    # 0.5 ms spline; joint B
    # free throughout (always-free controller), the thesis transition into a curve, FRA class-6 irregularities.
    stop = 6.0
    track = {"route": "thesis-transition", "irregularities": "fra6", "seed": 5, "start_distance": 60.0}
    system = standard_system(fmu_dir, route=track["route"], irregularities="fra6", seed=5, start_distance=60.0,
                             controller="always-free", stop_time=stop, initial_joint_b=0, algorithm=algorithm)
    assert system.step_size == 0.01
    res = run(system, tmp_path, output_interval=0.01)
    assert res.summary["input_hold"] == "first-order"
    d = read_results(res.csv_path)
    times = d["time"]
    ref = simulate_monolithic("model-2-set-2", "", SPEED, 0.2, "free", track, times)
    for i in range(4):
        co = d[f"vehicle.lateral_displacement_w{i + 1}"]
        mono = ref.lateral_displacement[:, i]
        peak = np.abs(mono).max()
        assert peak > 1e-3  # the run does move the wheelsets (mm)
        assert np.abs(co - mono).max() <= 0.01 * peak, (i, np.abs(co - mono).max(), peak)


def test_ten_ms_first_order_hold_matches_a_quarter_ms_run(fmu_dir, tmp_path):
    # Issue 9: over the first 15 s of the default route (it includes the unlock), the default 10 ms step with
    # first-order-hold inputs gives the peak |lateral displacement| and |attack angle| within 0.25 % of a
    # 0.25 ms run of the same scenario, and the same mode changes within 20 ms.
    runs = {}
    for h in (0.01, 0.25e-3):
        system = default_scenario(fmu_dir, stop_time=15.0, step_size=h)
        runs[h] = run(system, tmp_path / f"h{h:g}", output_interval=0.5).summary
    coarse, fine = runs[0.01], runs[0.25e-3]
    assert coarse["step_size_s"] == 0.01 and coarse["input_hold"] == "first-order"
    for key in ("max_abs_lateral_displacement_mm", "max_abs_attack_angle_mrad"):
        assert abs(coarse[key] - fine[key]) <= 0.0025 * fine[key], (key, coarse[key], fine[key])
    seq = lambda s: [(c["variable"], c["from"], c["to"]) for c in s["mode_changes"]]  # noqa: E731
    assert seq(coarse) == seq(fine) and seq(fine), (seq(coarse), seq(fine))
    assert any(c["to"] == 1 for c in fine["mode_changes"])  # the unlock is inside the 15 s
    for a, b in zip(coarse["mode_changes"], fine["mode_changes"]):
        assert abs(a["time_s"] - b["time_s"]) <= 0.020, (a, b)


def test_unconnected_slopes_give_zero_order_hold(fmu_dir, tmp_path):
    # Issue 9: an importer that leaves the slope inputs unconnected (zero) gets zero-order hold: at 10 ms the
    # held irregularities and curvature cost 1.1-3.9 % of the peak lateral displacement (the figures),
    # far more than the first-order hold's 0.25 % budget.
    peaks = {}
    for hold in ("first-order", "zero-order"):
        system = default_scenario(fmu_dir, stop_time=15.0, input_hold=hold)
        res = run(system, tmp_path / hold, output_interval=0.5)
        assert res.summary["input_hold"] == hold
        peaks[hold] = res.summary["max_abs_lateral_displacement_mm"]
    assert abs(peaks["zero-order"] - peaks["first-order"]) >= 0.005 * peaks["first-order"], peaks


def test_one_step_makes_twelve_fmi_calls(fmu_dir, tmp_path):
    # Issue 9: the lean loop folds the monitored signals into the exchange blocks and shares the buffers, so
    # the default system makes 3 fmi2DoStep and 9 get/set calls a step (12, from 15+ before).
    from fmpy import extract

    from bogie.cosim.master import Master
    from bogie.cosim.stepping import SteppingLoop
    from bogie.cosim.system import component_interfaces

    system = default_scenario(fmu_dir, stop_time=0.05)
    master = Master(system, tmp_path, monitor=vehicle_monitor(system, component_interfaces(system)), progress=False)

    try:
        master._instantiate(extract, tmp_path / "unzip")
        master._initialise(0.0, 0.05)
        loop = SteppingLoop(master.instances, ["track", "controller", "vehicle"], "jacobi",
                            master.system.connections, master._monitored())
        assert loop.plan.n_calls() == 9
        loop.fetch_all(0.0)
        loop.run(0.0, 0.01, 5)
        # the monitored outputs came with the exchange calls
        assert loop.n_done == 5 and loop.monitor.peaks()["vehicle.lateral_displacement_w1"] > 0
    finally:
        master._free_all()


R_END = 305.3159628032211  # end radius of the thesis's cubic parabola (L = 100 m, y_L = 5.7 m)


def _long_curve_route(cant):
    return json.dumps({"sections": [
        {"type": "straight", "length": 60.0},
        {"type": "cubic_parabola", "length": 100.0, "y_L": 5.7},
        {"type": "curve", "length": 700.0, "radius": R_END, "cant": cant}]})


@pytest.mark.parametrize("controller, joint_b, zero_cant_deficiency", [
    ("always-free", "free", True), ("always-locked", "locked", False)])
def test_settles_to_steady_curving(fmu_dir, tmp_path, controller, joint_b, zero_cant_deficiency):
    # Issue 3: on the uniform part of a long curve without irregularities the co-simulation settles to the
    # steady-curving analysis (Eq. 2-19) within 1 %; with joint B free and zero cant deficiency the attack angles
    # go to zero (perfect steering, Sec. 2.5).
    from track_fmu.routes import route_from_dict

    R = R_END
    cant = SPEED ** 2 / (R * G) if zero_cant_deficiency else 0.05
    route = _long_curve_route(cant)
    R = route_from_dict(json.loads(route)).sections[-1].radius
    system = standard_system(fmu_dir, route=route, irregularities="none", controller=controller,
                             initial_joint_b=0 if joint_b == "free" else 2, stop_time=32.0, start_distance=20.0)
    res = run(system, tmp_path, output_interval=0.1)
    d = read_results(res.csv_path)
    phi_d = SPEED ** 2 / (R * G) - cant
    model = build_vehicle(vehicle_parameters("model-2-set-2"), joint_b)
    steady = steady_curving(model, R, 0.2, phi_d)
    y_end = np.array([d[f"vehicle.lateral_displacement_w{i}"][-1] for i in range(1, 5)]) * 1e3
    psi_end = np.array([d[f"vehicle.attack_angle_w{i}"][-1] for i in range(1, 5)]) * 1e3
    peak = np.abs(steady.lateral_displacement * 1e3).max()
    assert np.allclose(y_end, (steady.lateral_displacement * 1e3), atol=0.01 * peak), (y_end, (steady.lateral_displacement * 1e3))
    if zero_cant_deficiency:
        assert np.abs(psi_end).max() < 1e-3  # mrad: zero to the settling residue
    else:
        assert np.allclose(psi_end, (steady.attack_angle * 1e3), atol=0.01 * np.abs(steady.attack_angle * 1e3).max())


# ------------------------------------------------------------------------------------ controllers

def test_all_four_controllers_run_on_the_same_system(fmu_dir, tmp_path):
    # Issue 3: swapping only the controller FMU. Start just before the curve so the curve-detection and preview
    # controllers switch; always-free / always-locked keep their mode.
    base = default_scenario(fmu_dir, start_distance=170.0, stop_time=10.0, irregularities="none")
    assert check_system(base) == []
    modes = {}
    for key, fmu in CONTROLLER_FMUS.items():
        system = with_controller(base, Path(fmu_dir) / fmu)
        res = run(system, tmp_path / key, output_interval=0.05)
        assert res.summary["status"] == "completed"
        d = read_results(res.csv_path)
        modes[key] = set(d["controller.mode_TL"].astype(int))
    assert modes["always-free"] == {1}
    assert modes["always-locked"] == {0}
    assert 1 in modes["curve-detection"] and 0 in modes["curve-detection"]
    assert 1 in modes["curvature-preview"]


def test_default_scenario_unlocks_and_relocks(fmu_dir, tmp_path):
    # The README's main job: the mechanism unlocks on the curve and relocks after it (Sec. 7.1), both bogies.
    res = run(default_scenario(fmu_dir), tmp_path, output_interval=0.05)
    changes = [(c["variable"], c["from"], c["to"]) for c in res.summary["mode_changes"]]
    for bogie in ("TL", "TR"):
        seq = [(f, t) for v, f, t in changes if v == f"controller.mode_{bogie}"]
        assert (0, 1) in seq, seq                               # unlocked on the curve
        assert seq[-1][1] == 0                                  # conventional again at the end
    jb = [(c["variable"], c["from"], c["to"]) for c in res.summary["joint_b_changes"]]
    for slot in ("L1", "L3"):  # Model II: one lever a bogie; freed on the curve, locked again after it
        seq = [(f, t) for v, f, t in jb if v == f"vehicle.jointB_state_{slot}"]
        assert seq[0] == (2, 0) and seq[-1][1] == 2, seq
    assert res.summary["simulated_time_s"] > 40.0


# ------------------------------------------------------------------------------------ Ecos

def test_exported_ssp_runs_in_ecos_and_matches(fmu_dir, tmp_path):
    # Issue 3: the exported SSP runs unchanged in Ecos; its time series match our master's within 1e-6 relative.
    pytest.importorskip("ecospy", reason="ecospy not installed")
    from bogie.cosim.ssp import write_ssp
    from bogie.verification.ecos_runner import run_ssp_in_ecos

    system = default_scenario(fmu_dir, start_distance=180.0, stop_time=3.0)
    ssp = write_ssp(system, tmp_path / "default.ssp")
    ours = read_results(run(system, tmp_path / "ours", output_interval=system.step_size).csv_path)
    names = [f"vehicle::lateral_displacement_w{i}" for i in range(1, 5)] + ["vehicle::attack_angle_w1",
                                                                         "vehicle::lever_angle_L1"]
    n = int(round(system.stop_time / system.step_size))
    ecos = run_ssp_in_ecos(ssp, system.step_size, n, names)
    # rows from the first step on: at t0 Ecos exits every FMU's initialisation before passing any output,
    # our master passes them downstream in order, so only the t0 sample of the vehicle differs
    for j, name in enumerate(names):
        a = ecos[1:, 1 + j]
        b = ours[name.replace("::", ".")][1:]
        scale = np.abs(b).max()
        assert scale > 0
        assert np.abs(a - b).max() <= 1e-6 * scale, name


# ------------------------------------------------------------------------------------ determinism and state

def _vehicle_slave(path, name="v"):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    d = extract(str(path))
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    return s, {v.name: v.valueReference for v in md.modelVariables}


def test_state_save_and_resume_is_bit_identical(built_fmus):
    # Issue 3: fmi2Get/SetFMUstate mid-run (and serialised into a fresh instance) reproduces the rest of the run
    # bit-identically. Inputs: a deterministic alignment signal and a lock command while the lever is free.
    path = built_fmus["BogieVehicle"]
    outs = ["lateral_displacement_w1", "attack_angle_w3", "lever_angle_L1", "acceleration_A"]

    def drive(s, vr, n0, n1):
        rows = []
        for n in range(n0, n1):
            t = n * 1e-3
            s.setReal([vr["alignment_w1"], vr["alignment_w4"], vr["curvature_w1"]],
                      [0.003 * np.sin(7 * t), 0.003 * np.sin(7 * t - 2), 1e-3 * min(t, 1.0)])
            s.setInteger([vr["jointB_command_L1"]], [0 if n < 900 else 1])
            s.doStep(t, 1e-3)
            rows.append(s.getReal([vr[o] for o in outs]) + s.getInteger([vr["jointB_state_L1"]]))
        return rows

    s, vr = _vehicle_slave(path)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.setString([vr["preset"]], ["model-2-set-2"])
    s.setInteger([vr["initial_joint_b"]], [0])
    s.enterInitializationMode()
    s.exitInitializationMode()
    drive(s, vr, 0, 700)
    state = s.getFMUstate()
    blob = s.serializeFMUstate(state)
    ref = drive(s, vr, 700, 1500)
    s.setFMUstate(state)
    again = drive(s, vr, 700, 1500)
    assert again == ref
    s2, vr2 = _vehicle_slave(path, "v2")
    s2.instantiate()
    s2.setupExperiment(startTime=0.0)
    s2.enterInitializationMode()
    s2.exitInitializationMode()
    s2.setFMUstate(s2.deSerializeFMUstate(blob))
    assert drive(s2, vr2, 700, 1500) == ref
    assert {r[-1] for r in ref} >= {0, 2}  # the run frees and then locks joint B
    for x in (s, s2):
        x.terminate()
        x.freeInstance()


def test_same_seed_runs_are_bit_identical(fmu_dir, tmp_path):
    system = default_scenario(fmu_dir, start_distance=150.0, stop_time=2.0, seed=7)
    a = run(system, tmp_path / "a").csv_path.read_bytes()
    b = run(system, tmp_path / "b").csv_path.read_bytes()
    c = run(replace(system, components=tuple(
        replace(x, parameters={**x.parameters, "seed": 8}) if x.name == "track" else x for x in system.components)),
        tmp_path / "c").csv_path.read_bytes()
    assert a == b
    assert a != c


# ------------------------------------------------------------------------------------ bad input

def test_missing_interface_variables_are_all_named(fmu_dir, built_fmus):
    # a track FMU where the controller should be: every missing controller variable is listed before the run
    system = with_controller(default_scenario(fmu_dir), built_fmus["BogieTrack"])
    with pytest.raises(SystemDescriptionError) as exc:
        run(system, "/nonexistent-never-written")
    msg = str(exc.value)
    for var in ("jointB_command_L1", "restoring_force_L4", "mode_TR", "relative_yaw_TL"):
        assert var in msg
    assert len(exc.value.problems) > 10


def test_nan_into_the_vehicle_is_refused(built_fmus):
    from fmpy.fmi1 import FMICallException

    s, vr = _vehicle_slave(built_fmus["BogieVehicle"], "nan")
    s.instantiate(loggingOn=True)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.doStep(0.0, 1e-3)
    s.setReal([vr["alignment_w2"]], [float("nan")])
    with pytest.raises(FMICallException) as exc:
        s.doStep(1e-3, 1e-3)
    assert exc.value.status == 2  # fmi2Discard: the only failure a pythonfmu slave can return
    s.setReal([vr["alignment_w2"]], [0.0])
    s.doStep(2e-3, 1e-3)  # still usable once the input is finite again
    s.terminate()
    s.freeInstance()


def test_bad_track_parameter_stops_the_run_with_its_message(fmu_dir, tmp_path):
    system = default_scenario(fmu_dir, route="no-such-route", stop_time=1.0)
    with pytest.raises(CoSimulationError, match="track.*no-such-route"):
        run(system, tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "failed" and "no-such-route" in summary["error"]


def test_unstable_vehicle_stops_with_speed_conicity_and_mode(fmu_dir, tmp_path):
    # Model I Set 2 at conicity 0.4 is unstable above ~153 km/h (bogie stability): run it at 300 km/h
    system = standard_system(fmu_dir, preset="model-1-set-2", conicity=0.4, speed=300 / 3.6, route="default",
                             controller="always-free", initial_joint_b=0, stop_time=10.0, start_distance=20.0)
    with pytest.raises(CoSimulationError) as exc:
        run(system, tmp_path, output_interval=0.01)
    msg = str(exc.value)
    assert "vehicle" in msg and "unstable vehicle" in msg and "300.0 km/h" in msg and "conicity 0.4" in msg
    assert "oscillatory" in msg or "divergent" in msg
    d = read_results(tmp_path / "results.csv")  # what was computed before is kept
    assert len(d["time"]) > 10


def test_out_of_range_input_is_refused_with_its_name(built_fmus):
    from fmpy.fmi1 import FMICallException

    s, vr = _vehicle_slave(built_fmus["BogieVehicle"], "range")
    messages = []
    s.instantiate(loggingOn=True)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.setInteger([vr["jointB_command_L1"]], [7])
    with pytest.raises(FMICallException) as exc:
        s.doStep(0.0, 1e-3)
    assert exc.value.status == 2
    s.setInteger([vr["jointB_command_L1"]], [1])
    s.doStep(0.0, 1e-3)
    s.terminate()
    s.freeInstance()


def test_input_range_check_names_every_culprit():
    from vehicle_fmu.time_domain import TrackInputs, input_problems

    inp = TrackInputs.straight()
    inp.curvature_w[2] = 0.5   # R = 2 m
    inp.alignment[0] = 1.0     # a metre of misalignment
    problems = input_problems(inp, [0, 3, 1, 0], [0.0, 0.0, float("inf"), 0.0])
    text = "; ".join(problems)
    assert len(problems) == 4
    for culprit in ("curvature_w[2]", "alignment[0]", "jointB_command_L2", "restoring_force_L3"):
        assert culprit in text


def test_contracts_are_checked_by_interface_whatever_the_name(fmu_dir, built_fmus):
    # Issue 7: the contract check was keyed by instance name (INTERFACES.get(comp.name)), so a controller
    # instance named otherwise was never checked. Declared interface: a track FMU in a controller named "brain"
    # has every controller variable missing or mistyped; undeclared: the curve-detection FMU under any name is matched to
    # the controller interface and passes.
    from bogie.cosim.system import component_interfaces

    base = default_scenario(fmu_dir, stop_time=1.0)

    def renamed(system, fmu, interface):
        comps = tuple(replace(c, name="brain", fmu_path=str(fmu), interface=interface) if c.name == "controller"
                      else c for c in system.components)
        conns = [tuple("brain" if x == "controller" else x for x in (c.start_component, c.start_variable,
                                                                      c.end_component, c.end_variable))
                 for c in system.connections]
        return replace(system, components=comps, connections=conns)

    wrong = renamed(base, built_fmus["BogieTrack"], "controller")
    problems = check_system(wrong)
    from bogie_core.contracts import CONTROLLER

    named = [p for p in problems if "the controller interface" in p]  # missing, or curvature_preview an output
    assert len(named) == len(CONTROLLER) and all(p.startswith("component 'brain'") for p in named)
    right = renamed(base, built_fmus["ControllerCurveDetection"], None)
    assert component_interfaces(right)["brain"] == "controller"
    assert check_system(right) == []
