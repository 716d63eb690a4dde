"""The FMUs as exchange artefacts (issue 8): non-Python hosts, complete FMI metadata, other importers.

Sources: the FMI 2.0.4 standard (modelDescription schema, sections 2.2.3 units, 2.2.7 initial/start,
2.2.8 ModelStructure dependencies and InitialUnknowns), the SSP 1.0 schema, and issue 8's list of defects.
The FMUs are built once per session (conftest.py) and post-processed by bogie.cosim.model_description.
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from bogie_core.contracts import (
    IRREGULARITY_CHOICES,
    PRESET_CHOICES,
    ROUTE_CHOICES,
    TRACK,
    VEHICLE,
    choice_parameters,
    resolve_choice,
)

from exchange_host import compile_host, host_environment, write_plan

VALGRIND_SUPPRESSIONS = Path(__file__).with_name("c_host") / "valgrind.supp"

STOP = 2.0  # s of co-simulation in the hosts (issue 8: at least 2 s)
EVERY = 50  # steps between recorded rows
KEY_RESULTS = ([f"vehicle.lateral_displacement_w{i}" for i in range(1, 5)]
               + [f"vehicle.attack_angle_w{i}" for i in range(1, 5)]
               + ["vehicle.lever_angle_L1", "vehicle.lever_angle_L3", "vehicle.jointB_state_L1",
                  "vehicle.jointB_state_L3", "controller.mode_TL", "controller.mode_TR", "track.distance",
                  "track.curvature_w1", "track.alignment_w1"])
AGREEMENT = 1e-9  # issue 8: the other hosts agree with our master within 1e-9 (SI units)


# ================================================================================ fast tier
def test_choice_numbers_follow_the_registries_of_the_fmus():
    """The Integer choice parameters number the routes, irregularity sources and presets the FMUs know."""
    from track_fmu.irregularities import SOURCES
    from track_fmu.routes import ROUTES
    from vehicle_fmu.parameters import PRESETS

    assert ROUTE_CHOICES == tuple(ROUTES)
    assert IRREGULARITY_CHOICES == ("none",) + tuple(SOURCES)
    assert PRESET_CHOICES == tuple(PRESETS)


def test_choice_number_takes_precedence_and_bad_numbers_are_named():
    from bogie_core.errors import ParameterError
    from track_fmu.routes import get_route
    from track_fmu.track_model import TrackModel

    model = TrackModel({"route": "default", "route_number": 2, "irregularities_number": 1})
    assert model.route.length == pytest.approx(get_route("thesis-transition").length, abs=1e-12)
    assert model.irregularities is None  # 1 = "none"
    with pytest.raises(ParameterError) as err:
        TrackModel({"route_number": 9, "irregularities_number": -1})
    text = str(err.value)
    assert f"route_number: must be 0..{len(ROUTE_CHOICES)}, got 9" in text and "irregularities_number: must be 0..8, got -1" in text
    assert resolve_choice({"preset": "conventional", "preset_number": 0}, "preset", VEHICLE) == ("conventional", None)
    assert choice_parameters("route", "reverse-curves", TRACK) == {"route_number": 3}
    assert choice_parameters("route", '{"sections": []}', TRACK) == {"route": '{"sections": []}'}


def test_every_dimensioned_real_of_the_contracts_has_a_unit():
    from bogie.cosim.build import FMU_SOURCES, fmu_variables
    from bogie.cosim.model_description import BASE_UNITS

    for name in FMU_SOURCES:
        for v in fmu_variables(name):
            if v.type == "Real":
                assert v.unit in BASE_UNITS, f"{name}.{v.name}: unit {v.unit!r}"


def test_track_look_ahead_is_bounded_by_stop_time_and_route():
    """Issue 8 item 3: a 0.1 s step tabulated 2000 steps (200 s, 6 km) ahead on the first step."""
    from track_fmu.track_model import TrackModel

    with_stop = TrackModel({"speed": 30.0}, 0.0, 10.0)
    assert with_stop.grid_steps_ahead(0.1, 0.1, 2000) == 100  # 0.1 .. 10.0 s
    assert with_stop.grid_steps_ahead(0.001, 0.001, 2000) == 2000
    no_stop = TrackModel({"speed": 30.0, "start_distance": 20.0})
    n = no_stop.grid_steps_ahead(0.1, 0.1, 2000)
    assert n == math.floor((no_stop.route.length - 20.0) / 30.0 / 0.1 - 1 + 1e-9) + 1  # up to the route's end
    assert no_stop.grid_steps_ahead(1e6, 0.1, 2000) == 1  # far beyond the route: one step at a time


def test_vehicle_discretisation_is_shared_by_jittered_steps():
    """Hosts step with h = t_next - t: the exp(A h) matrices must not be rebuilt for last-bit jitter."""
    from vehicle_fmu.parameters import vehicle_parameters
    from vehicle_fmu.time_domain import TrackInputs, VehicleSimulator

    sim = VehicleSimulator(vehicle_parameters("model-2-set-2"), 22.0, 0.2)
    sim.set_inputs(TrackInputs.straight(), [1, 1, 1, 1], [0.0, 0.0, 0.0, 0.0])  # per lever slot
    h = 1e-3
    for n in range(200):
        t, t_next = 7.3 + n * h, 7.3 + (n + 1) * h
        sim.step(t_next - t)
    assert len(sim._step_sizes) == 1 and len(sim._cache) <= 2  # one step size (two joint-B configurations)


def test_binary_patch_of_the_pythonfmu_library(tmp_path):
    """bogie.cosim.fmu_binary on pythonfmu 0.7.0's own export library: DT_NEEDED on libpython and the helper,
    finalizePythonInterpreter returning at once, the worker's PyEval_RestoreThread + Py_Finalize calls replaced
    by one nop (issue 8 item 2; both idempotent), and an unknown binary refused by name."""
    import subprocess as sp

    import pythonfmu

    from bogie.cosim.fmu_binary import (
        FINALIZE_SYMBOL,
        GLOBAL_PYTHON_LIBRARY,
        WORKER_FINALIZE_CALLS,
        WORKER_SYMBOL,
        _patchelf,
        dynamic_symbol_offset,
        libpython_soname,
        patch_linux_binary,
    )
    from bogie_core.errors import DependencyError

    original = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so"
    lib = tmp_path / "Model.so"
    shutil.copy(original, lib)
    patch_linux_binary(lib)
    patch_linux_binary(lib)  # idempotent
    needed = sp.run([_patchelf(), "--print-needed", str(lib)], capture_output=True, text=True, check=True).stdout
    assert libpython_soname() in needed.split() and GLOBAL_PYTHON_LIBRARY in needed.split()
    assert (tmp_path / GLOBAL_PYTHON_LIBRARY).is_file()
    data = lib.read_bytes()
    at = dynamic_symbol_offset(data, FINALIZE_SYMBOL)
    assert data[at:at + 5] == bytes.fromhex("f30f1efac3")  # endbr64; ret
    before = original.read_bytes()
    assert before[dynamic_symbol_offset(before, FINALIZE_SYMBOL) + 4] == 0x55  # pythonfmu's push %rbp
    other = tmp_path / "Other.so"
    broken = bytearray(before)
    broken[dynamic_symbol_offset(before, FINALIZE_SYMBOL) + 5] ^= 0xFF
    other.write_bytes(bytes(broken))
    with pytest.raises(DependencyError, match="Other.so: finalizePythonInterpreter is not pythonfmu 0.7.0's"):
        patch_linux_binary(other)
    # the worker: two calls (e8 rel32) in pythonfmu's binary, a ten-byte nop after the patch, nothing else changed
    calls = dynamic_symbol_offset(before, WORKER_SYMBOL) + WORKER_FINALIZE_CALLS
    assert before[calls] == 0xE8 and before[calls + 5] == 0xE8
    assert data[calls:calls + 10] == bytes.fromhex("662e0f1f840000000000")  # nopw %cs:0x0(%rax,%rax,1)
    worker = dynamic_symbol_offset(data, WORKER_SYMBOL)
    assert worker == dynamic_symbol_offset(before, WORKER_SYMBOL)
    assert data[worker:calls] == before[worker:calls] and data[calls + 10:calls + 0x100] == before[calls + 10:calls + 0x100]
    broken = bytearray(before)
    broken[calls + 1] ^= 0xFF
    other.write_bytes(bytes(broken))
    with pytest.raises(DependencyError, match="Other.so: pythonfmu::PyState::Worker is not pythonfmu 0.7.0's"):
        patch_linux_binary(other)


# ================================================================================ FMU tier
def _md_root(fmu):
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def _xsd(*parts):
    import fmpy
    from lxml import etree

    return etree.XMLSchema(etree.parse(str(Path(fmpy.__file__).parent.joinpath(*parts))))


@pytest.mark.fmi
def test_model_descriptions_are_complete_and_validate(built_fmus):
    """XSD-valid, units on every dimensioned Real, outputs calculated with InitialUnknowns and dependencies,
    DefaultExperiment of the default scenario, Integer choice parameters (FMI 2.0.4, 2.2)."""
    from fmpy.validation import validate_fmu
    from lxml import etree

    from bogie.cosim.build import default_experiment, fmu_variables

    schema = _xsd("schema", "fmi2", "fmi2ModelDescription.xsd")
    start, stop, step = default_experiment()
    for name, fmu in built_fmus.items():
        with zipfile.ZipFile(fmu) as z:
            doc = etree.fromstring(z.read("modelDescription.xml"))
            assert "documentation/index.html" in z.namelist()
        assert schema.validate(doc), f"{name}: {schema.error_log}"
        assert validate_fmu(str(fmu)) == [], name
        root = _md_root(fmu)
        defined = {u.get("name") for u in root.iterfind("UnitDefinitions/Unit")}
        contract = {v.name: v for v in fmu_variables(name)}
        scalars = root.findall("ModelVariables/ScalarVariable")
        outputs = []
        for i, sv in enumerate(scalars, 1):
            v = contract[sv.get("name")]
            typed = sv[0]
            if typed.tag == "Real":
                assert typed.get("unit") == v.unit and v.unit in defined, f"{name}.{v.name}"
            if sv.get("causality") == "output":
                assert sv.get("initial") == "calculated" and typed.get("start") is None, f"{name}.{v.name}"
                outputs.append(i)
        listed = root.findall("ModelStructure/Outputs/Unknown")
        assert [int(u.get("index")) for u in listed] == outputs
        assert all(u.get("dependencies") == "" for u in listed)
        assert [int(u.get("index")) for u in root.iterfind("ModelStructure/InitialUnknowns/Unknown")] == outputs
        exp = root.find("DefaultExperiment")
        assert (float(exp.get("startTime")), float(exp.get("stopTime")), float(exp.get("stepSize"))) == \
            (start, stop, step)
    track = {sv.get("name"): sv for sv in _md_root(built_fmus["BogieTrack"]).iterfind("ModelVariables/ScalarVariable")}
    assert track["route_number"][0].tag == "Integer" and track["route_number"][0].get("max") == str(len(ROUTE_CHOICES))
    vehicle = {sv.get("name"): sv for sv in _md_root(built_fmus["BogieVehicle"]).iterfind("ModelVariables/ScalarVariable")}
    assert vehicle["preset_number"][0].tag == "Integer"


def _instance(fmu, name):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
    slave.instantiate()
    return md, slave


def _get(slave, v):
    get = {"Real": slave.getReal, "Integer": slave.getInteger, "Boolean": slave.getBoolean,
           "String": slave.getString}[v.type]
    value = get([v.valueReference])[0]
    return value.decode() if isinstance(value, bytes) else value


@pytest.mark.fmi
def test_declared_starts_are_the_values_after_initialisation(built_fmus):
    """Issue 8 item 4: every declared start (initial exact) is what the FMU reports after initialisation,
    and every output without a start is an InitialUnknown (checked above)."""
    for name, fmu in built_fmus.items():
        md, slave = _instance(fmu, name)
        try:
            slave.setupExperiment(startTime=0.0, stopTime=1.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            wrong = []
            for v in md.modelVariables:
                if v.start is None:
                    assert v.causality == "output" and v.initial == "calculated", f"{name}.{v.name}"
                    continue
                declared = {"Real": float, "Integer": int, "Boolean": lambda s: s in ("true", "1", True),
                            "String": str}[v.type](v.start)
                if _get(slave, v) != declared:
                    wrong.append(f"{v.name}: declared {declared!r}, after initialisation {_get(slave, v)!r}")
            assert not wrong, f"{name}: {wrong}"
            # the reason they are calculated: e.g. the track's distance is start_distance, not 0
            if name == "BogieTrack":
                assert _get(slave, next(v for v in md.modelVariables if v.name == "distance")) == 20.0
        finally:
            slave.terminate()
            slave.freeInstance()


@pytest.mark.fmi
def test_outputs_do_not_depend_directly_on_inputs(built_fmus):
    """dependencies="" is declared on every output: setting inputs changes no output before the next step."""
    for name in ("BogieVehicle", "ControllerCurveDetection"):
        md, slave = _instance(built_fmus[name], name)
        try:
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            slave.doStep(0.0, 1e-3)
            outs = [v for v in md.modelVariables if v.causality == "output"]
            before = [_get(slave, v) for v in outs]
            for v in md.modelVariables:
                if v.causality == "input" and v.type == "Real":
                    slave.setReal([v.valueReference], [1e-3])
                elif v.causality == "input" and v.type == "Integer":
                    slave.setInteger([v.valueReference], [0])
            assert [_get(slave, v) for v in outs] == before, name
        finally:
            slave.terminate()
            slave.freeInstance()


def test_track_steps_with_jitter_stay_on_one_grid():
    """h = t_next - t jitters in the last bits: the track keeps its grid and batches (never keyed on the exact
    h) and reports the grid values (issue 8 item 3); the track slave's do_step is GridOutputs.at_step_end."""
    from track_fmu.track_model import GridOutputs, TrackModel

    model = TrackModel({"speed": 30.0}, 0.0, None)
    grid = GridOutputs(model)
    h = 1e-3
    batches = set()
    for n in range(300):
        t, t_next = 3.7 + n * h, 3.7 + (n + 1) * h
        names, values, t_grid = grid.at_step_end(t, t_next - t)
        batches.add((grid.cache["k0"], grid.cache["h"]))
        assert abs(t_grid - t_next) <= 1e-12
        if n % 50 == 0:  # the tabulated row is the value at that grid time, bit for bit (the slopes over the
            # grid step to the next grid time, issue 9)
            k = round(t_grid / grid.cache["h"])
            row = model.outputs_on_grid(0.0, grid.cache["h"], k, 1)
            assert values == [float(row[name][0]) for name in names]
        assert dict(zip(names, values))["distance"] == pytest.approx(20.0 + 30.0 * t_next, abs=1e-9)
    # one grid, tabulated in batches of 50, 100, 200 steps (not one batch a step, as with an exact-h key)
    steps = [step for _, step in batches]
    assert max(steps) - min(steps) <= 1e-12 * h and sorted(k0 for k0, _ in batches) == [3701, 3751, 3851]
    # a step of another size starts another grid, exact at its end
    names, values, t_grid = grid.at_step_end(4.0, 0.0004)
    assert t_grid == pytest.approx(4.0004, abs=1e-15)
    assert dict(zip(names, values))["distance"] == pytest.approx(20.0 + 30.0 * 4.0004, abs=1e-9)


@pytest.fixture(scope="module")
def exchange_run(built_fmus, tmp_path_factory):
    """The default scenario for STOP s: exported as .ssp, read back, and run by our master."""
    from bogie.cosim.master import Master
    from bogie.cosim.scenarios import default_scenario
    from bogie.cosim.ssp import read_ssp, write_ssp

    work = tmp_path_factory.mktemp("exchange")
    fmu_dir = next(iter(built_fmus.values())).parent
    system = default_scenario(fmu_dir, stop_time=STOP)
    ssp = write_ssp(system, work / "default.ssp")
    back = read_ssp(ssp, work / "ssp")
    result = Master(back, work / "master", output_interval=EVERY * system.step_size, record=KEY_RESULTS,
                    progress=False).run()
    master = np.loadtxt(result.csv_path, delimiter=",", skiprows=1)
    return {"work": work, "ssp": ssp, "system": back, "master": master}


def _host_plan(exchange_run, stop_time=None):
    """The compiled C host and its plan for the exported system (to ``stop_time`` s if given)."""
    work = exchange_run["work"]
    exe = compile_host(work)
    plan = work / ("plan.txt" if stop_time is None else f"plan_{stop_time:g}s.txt")
    write_plan(exchange_run["system"], work / "unpacked", KEY_RESULTS, plan, EVERY, stop_time=stop_time)
    return exe, plan


def _run_c_host(exchange_run, runs, stop_time=None):
    """Run the compiled C host ``runs`` times on the exported system; returns [(CompletedProcess, csv path)]."""
    exe, plan = _host_plan(exchange_run, stop_time)
    env = host_environment()
    assert "LD_PRELOAD" not in env
    done = []
    for run in range(runs):
        out = exchange_run["work"] / f"host{run}.csv"
        done.append((subprocess.run([str(exe), str(plan), str(out)], env=env, capture_output=True, text=True,
                                    timeout=300), out))
    return done


@pytest.mark.fmi
def test_plain_c_host_runs_the_exported_system(exchange_run):
    """Issue 8 item 1: a C host (dlopen RTLD_LOCAL, nothing preloaded) loads track, vehicle and controller,
    wires them as the exported SSD says, agrees with our master within 1e-9 and frees every instance (the host
    prints "host: done" after its last fmi2FreeInstance), run after run."""
    master = exchange_run["master"]
    for run, (done, out) in enumerate(_run_c_host(exchange_run, 3)):
        assert done.stderr.rstrip().endswith("host: done"), f"run {run}: exit {done.returncode}\n{done.stderr[-3000:]}"
        host = np.loadtxt(out, delimiter=",", ndmin=2)
        assert host.shape == master.shape
        np.testing.assert_allclose(host, master, rtol=0, atol=AGREEMENT)
    # the run is not trivial: the vehicle moved and the track advanced
    assert np.abs(master[:, 1:5]).max() > 1e-5 and master[-1, KEY_RESULTS.index("track.distance") + 1] > 60.0


EXIT_RUNS = 40  # C host runs in a row that must all exit 0 (issue 8 item 2)
EXIT_STOP = 0.1  # s simulated in those runs: start-up and exit dominate a run (~1.3 s) either way


@pytest.mark.fmi
def test_plain_c_host_exits_cleanly(exchange_run):
    """Issue 8 item 2: after its work and every fmi2FreeInstance, the C host exits with status 0, run after run,
    and valgrind sees no invalid memory access.

    Before the worker patch of bogie.cosim.fmu_binary (module docstring, 4) the host segfaulted at exit in
    about 1 run of 10 (measured 10 of 100 runs at 0.1 s and 5 of 50 at 2 s, 2026-12-16), in Py_Finalize run
    by pythonfmu's worker thread after the C++ static destructors of scipy's _uarray: EXIT_RUNS runs then all
    pass with probability 0.9**40 = 1.5 %. The valgrind run sees the defect in every run (an invalid read in
    free_keys_object of the exception type that _uarray's globals_free releases a second time), so with
    valgrind installed this test fails on the unpatched worker for certain. The suppressions
    (tests/c_host/valgrind.supp) cover one false positive of the dynamic loader only.
    """
    exe, plan = _host_plan(exchange_run, EXIT_STOP)
    env = host_environment()
    checked = None
    if shutil.which("valgrind"):  # started first: it runs for ~50 s, beside the plain runs
        log = exchange_run["work"] / "valgrind-host.log"
        checked = (subprocess.Popen(["valgrind", "--undef-value-errors=no", "--num-callers=30", f"--log-file={log}",
                                     f"--suppressions={VALGRIND_SUPPRESSIONS}", str(exe), str(plan),
                                     str(exchange_run["work"] / "valgrind-host.csv")],
                                    env={**env, "PYTHONMALLOC": "malloc"}, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.PIPE, text=True), log)
    all_exited = False
    try:
        for run in range(EXIT_RUNS):
            done = subprocess.run([str(exe), str(plan), str(exchange_run["work"] / f"exit{run}.csv")], env=env,
                                  capture_output=True, text=True, timeout=300)
            assert done.stderr.rstrip().endswith("host: done") and done.returncode == 0, \
                f"run {run} of {EXIT_RUNS}: exit {done.returncode}\n{done.stderr[-3000:]}"
        all_exited = True
    finally:
        if checked is not None and not all_exited:  # a failed run: stop valgrind too
            checked[0].kill()
            checked[0].communicate()
    if checked is not None:
        proc, log = checked
        _, err = proc.communicate(timeout=600)
        text = log.read_text()
        assert proc.returncode == 0 and err.rstrip().endswith("host: done"), f"exit {proc.returncode}\n{err[-3000:]}"
        assert "ERROR SUMMARY: 0 errors" in text, text[-6000:]


@pytest.mark.fmi
def test_missing_numpy_is_reported_with_logging_off(exchange_run, tmp_path):
    """Issue 8 item 10: fmi2Instantiate fails with a message naming the missing dependency."""
    exe = compile_host(tmp_path)
    fake = tmp_path / "site"
    (fake / "numpy").mkdir(parents=True)
    (fake / "numpy" / "__init__.py").write_text("raise ImportError('numpy is hidden by this test')\n")
    plan = tmp_path / "plan.txt"
    write_plan(exchange_run["system"], tmp_path / "unpacked", KEY_RESULTS, plan, EVERY)
    env = host_environment()
    env["PYTHONPATH"] = str(fake) + os.pathsep + env["PYTHONPATH"]
    done = subprocess.run([str(exe), str(plan), str(tmp_path / "out.csv")], env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode != 0
    assert "cannot import numpy (ImportError: numpy is hidden by this test)" in done.stderr
    assert "PYTHONPATH" in done.stderr and "fmi2Instantiate failed" in done.stderr
    # with logging on, the same reason reaches the host's FMI logger (status 4 = fmi2Fatal)
    plan.write_text(plan.read_text().replace("logging 0", "logging 1"))
    done = subprocess.run([str(exe), str(plan), str(tmp_path / "out.csv")], env=env, capture_output=True, text=True,
                          timeout=300)
    logged = [line for line in done.stderr.splitlines() if line.startswith("[track status 4")]
    assert done.returncode != 0 and logged, done.stderr[-2000:]
    after = done.stderr.split(logged[0], 1)[1].lstrip()  # pythonfmu's message goes on with the exception
    assert after.startswith("ImportError('BogieTrack: the Python") and "cannot import numpy" in after.splitlines()[0]


@pytest.mark.fmi
def test_exported_ssd_validates_and_declares_units_and_key_results(exchange_run):
    from lxml import etree

    from bogie.cosim.ssp import SSD_FILE, SSC_NS, SSD_NS

    with zipfile.ZipFile(exchange_run["ssp"]) as z:
        text = z.read(SSD_FILE)
    schema = _xsd("ssp", "schema", "SystemStructureDescription.xsd")
    assert schema.validate(etree.fromstring(text)), schema.error_log
    root = ET.fromstring(text)
    ns = {"ssd": SSD_NS, "ssc": SSC_NS}
    units = {u.get("name") for u in root.iterfind("ssd:Units/ssc:Unit", ns)}
    vehicle = next(c for c in root.iterfind("ssd:System/ssd:Elements/ssd:Component", ns) if c.get("name") == "vehicle")
    connectors = {c.get("name"): c[0] for c in vehicle.iterfind("ssd:Connectors/ssd:Connector", ns)}
    for name in ([f"lateral_displacement_w{i}" for i in range(1, 5)] + [f"attack_angle_w{i}" for i in range(1, 5)]
                 + [f"flange_margin_w{i}" for i in range(1, 5)] + [f"lever_angle_L{i}" for i in range(1, 5)]):
        assert name in connectors, name
    for name, typed in connectors.items():
        if typed.tag == f"{{{SSC_NS}}}Real":
            assert typed.get("unit") in units, name
    assert connectors["lateral_displacement_w1"].get("unit") == "m"
    assert connectors["attack_angle_w1"].get("unit") == "rad"
    # no String parameter left for the named choices (fmpy's simulate_ssp cannot set Strings)
    assert b"ssv:String" not in text


@pytest.mark.fmi
def test_libcosim_runs_the_exported_ssp_and_agrees(exchange_run):
    from fmpy import read_model_description
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    system = exchange_run["system"]
    execution = CosimExecution.from_ssp_file(str(exchange_run["ssp"]))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {(i.name.decode() if isinstance(i.name, bytes) else i.name): i.index for i in execution.slave_infos()}
    variables = {c.name: {v.name: v for v in read_model_description(c.fmu_path).modelVariables}
                 for c in system.components}
    rows = []
    n_rows = int(round(STOP / system.step_size)) // EVERY
    for _ in range(n_rows):
        assert execution.step(EVERY)
        row = []
        for item in KEY_RESULTS:
            comp, _, name = item.partition(".")
            v = variables[comp][name]
            get = observer.last_real_values if v.type == "Real" else observer.last_integer_values
            row.append(get(index[comp], [v.valueReference])[0])
        rows.append(row)
    master = exchange_run["master"][1:, 1:]
    np.testing.assert_allclose(np.array(rows, dtype=float), master, rtol=0, atol=AGREEMENT)


@pytest.mark.fmi
def test_fmpy_simulate_ssp_runs_the_exported_ssp_as_it_is(exchange_run):
    """Issue 8 item 8: fmpy's simulate_ssp with the SSD's own parameter values (no parameter set by hand)."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    ssd = read_ssd(str(exchange_run["ssp"]))
    parameters = ParameterSet(name="from the SSD")
    for component in ssd.system.elements:
        for binding in component.parameterBindings:
            for values in binding.parameterValues:
                for p in values.parameters:
                    parameters.parameters.append(Parameter(name=f"{component.name}.{p.name}", type=p.type,
                                                           value=p.value))
    assert parameters.parameters and not any(p.type == "String" for p in parameters.parameters)
    h = exchange_run["system"].step_size
    ssp = str(exchange_run["ssp"])
    result = simulate_ssp(ssp, stop_time=0.2, step_size=h, parameter_set=parameters)
    assert len(result) == round(0.2 / h) and np.all(np.isfinite(result["vehicle.lateral_displacement_w1"]))
    # the SSD's values took effect: with the FMUs' own defaults (30 m/s, not 80 km/h) the response differs
    defaults = simulate_ssp(ssp, stop_time=0.2, step_size=h)
    assert np.abs(result["vehicle.lateral_displacement_w1"] - defaults["vehicle.lateral_displacement_w1"]).max() > 1e-7
