"""Issue 10, co-simulation side: nothing lost, nothing hangs, nothing silently wrong at the `bogie run` edge.

Each test reproduces an item of /work/notes/issue10.txt (``issues show 10``) and fails on the code before its fix
(515e1ce). The fast ones need no FMU: a bad option is refused before any FMU is built or loaded.
"""
import json
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import pytest

from bogie.cli import main
from bogie.cosim.system import Component, Connection, SystemDescription
from bogie_core.errors import ParameterError, SystemDescriptionError

ROOT = Path(__file__).resolve().parent.parent


def _earlier_run(folder: Path) -> dict:
    """A folder holding an earlier run's results: {name: bytes}."""
    folder.mkdir(parents=True, exist_ok=True)
    files = {"results.csv": b"time,vehicle.distance\n0,20\n0.01,20.2\n", "summary.json": b'{"status": "completed"}',
             "wheelsets.png": b"\x89PNG earlier"}
    for name, data in files.items():
        (folder / name).write_bytes(data)
    return files


def _intact(folder: Path, files: dict) -> bool:
    return sorted(p.name for p in folder.iterdir()) == sorted(files) and all(
        (folder / n).read_bytes() == data for n, data in files.items())


# ---------------------------------------------------------------------------- items 1, 9, 12: refused up front
@pytest.mark.parametrize("argv, culprit", [
    # item 12: out-of-range speed and conicity were found only inside the FMUs (exit 1, message twice)
    (["--speed-kmh", "5000"], "--speed-kmh"),
    (["--speed-kmh", "0"], "--speed-kmh"),
    (["--conicity", "0"], "--conicity"),
    (["--conicity", "nan"], "--conicity"),
    (["--vehicle", "no-such-preset"], "no-such-preset"),
    (["--set", "k_px=-1"], "k_px"),
    (["--set", "no_such_parameter=1"], "no_such_parameter"),
    # item 9: zero steps reported "completed"; stop times rounded to the grid without a word; a zero interval
    (["--step-size", "1", "--stop-time", "0.2"], "--step-size"),
    (["--stop-time", "0.205"], "--stop-time"),
    (["--step-size", "0.003", "--stop-time", "0.1"], "--stop-time"),
    (["--output-interval", "0"], "--output-interval"),
    (["--output-interval", "-1"], "--output-interval"),
    (["--output-interval", "0.015"], "--output-interval"),
    (["--step-size", "0"], "--step-size"),
    # item 8: a seed beyond the FMI Integer range wrapped to 32 bits (4294967297 ran as seed 1)
    (["--seed", "4294967297"], "--seed"),
    (["--seed", "-1"], "--seed"),
    # item 6: implausible values hung in the track's initialisation
    (["--speed-kmh", "1e9", "--stop-time", "0.2"], "--speed-kmh"),
    (["--stop-time", "1e9"], "--stop-time"),
    (["--stop-time", "20000"], "the run's distance"),  # 444 km at 80 km/h: the track tabulates all of it
])
def test_bad_run_options_refused_before_anything_is_written_or_loaded(capsys, tmp_path, argv, culprit):
    # issue 10 items 1, 6, 8, 9, 12: exit 2, one line naming the option, no FMU built or loaded (the FMU
    # folder stays empty), the earlier run's results untouched
    out, fmus = tmp_path / "base", tmp_path / "fmus"
    fmus.mkdir()
    earlier = _earlier_run(out)
    code = main(["run", "--out", str(out), "--fmu-dir", str(fmus), "--no-progress", "--no-plots", *argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert culprit in err and err.count("\n") == 1 and err.count("error:") == 1, err
    assert list(fmus.iterdir()) == []
    assert _intact(out, earlier)


def test_every_bad_option_is_named_at_once(capsys, tmp_path):
    # the validators' style: all problems in one refusal
    code = main(["run", "--out", str(tmp_path / "o"), "--fmu-dir", str(tmp_path), "--speed-kmh", "-3",
                 "--conicity", "5", "--seed", str(2 ** 40), "--output-interval", "0"])
    err = capsys.readouterr().err
    assert code == 2
    for option in ("--speed-kmh", "--conicity", "--seed", "--output-interval"):
        assert option in err, (option, err)


def test_rerun_into_a_non_empty_out_is_refused_without_overwrite(capsys, tmp_path):
    # issue 10 item 1: `bogie run --out base` a second time silently replaced base/results.csv (even when the
    # rerun then failed), next to the earlier run's PNGs
    out, fmus = tmp_path / "base", tmp_path / "fmus"
    fmus.mkdir()
    earlier = _earlier_run(out)
    code = main(["run", "--out", str(out), "--fmu-dir", str(fmus), "--no-progress", "--stop-time", "0.2"])
    err = capsys.readouterr().err
    assert code == 2 and "--overwrite" in err and str(out) in err, err
    assert _intact(out, earlier)
    assert list(fmus.iterdir()) == []  # refused before building or loading an FMU


def test_out_that_is_a_file_is_refused(capsys, tmp_path):
    # issue 10 item 7: `run --out FILE` gave a traceback
    f = tmp_path / "results.txt"
    f.write_text("mine")
    code = main(["run", "--out", str(f), "--fmu-dir", str(tmp_path), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "existing file" in err and str(f) in err, err
    assert f.read_text() == "mine"


def test_system_stop_time_off_the_step_grid_or_shorter_than_a_step_is_refused():
    # issue 10 item 9, for every system (SSP files too): the master steps t0 + n*h and rounded silently
    comps = (Component("a", "a.fmu"), Component("b", "b.fmu"))
    conns = (Connection("a", "y", "b", "u"),)
    with pytest.raises(SystemDescriptionError, match="step_size.*larger than the run"):
        SystemDescription("s", comps, conns, step_size=1.0, stop_time=0.2)
    with pytest.raises(SystemDescriptionError, match="stop_time.*not on the step grid.*0.2 s and 0.21 s"):
        SystemDescription("s", comps, conns, step_size=0.01, stop_time=0.205)
    SystemDescription("s", comps, conns, step_size=0.001, stop_time=12.345)  # 12345 steps: on the grid


@pytest.mark.fmi
def test_system_of_several_components_without_connections_is_refused(fmu_dir):
    # issue 10 item 11: an SSP with no connections ran to all-zero results with exit 0; two tracks (no inputs)
    # side by side stay a valid system
    from bogie.cosim.system import check_system

    comps = (Component("track", str(fmu_dir / "BogieTrack.fmu")),
             Component("vehicle", str(fmu_dir / "BogieVehicle.fmu")))
    problems = check_system(SystemDescription("s", comps, (), step_size=0.01, stop_time=1.0))
    assert any("no connections" in p and "'vehicle'" in p for p in problems), problems
    assert not any("'track'" in p for p in problems), problems
    tracks = (comps[0], Component("track2", str(fmu_dir / "BogieTrack.fmu")))
    assert check_system(SystemDescription("t", tracks, (), step_size=0.01, stop_time=1.0)) == []


def test_default_stop_time_is_on_the_step_grid():
    # the default stop time (carbody 30 m short of the route's end) is the next grid time, not an off-grid one
    from bogie.cosim.scenarios import standard_system

    for h in (0.01, 0.001, 0.003):
        system = standard_system("nowhere", step_size=h, speed=83.0 / 3.6)
        n = (system.stop_time - system.start_time) / h
        assert abs(n - round(n)) < 1e-9 * n


def test_fmi_integer_max_is_one_definition():
    # issue 10 item 8: the study schema and the co-simulation check the same bound
    from bogie.cosim.scenarios import seed_problems
    from bogie.studies import schema
    from bogie_core.contracts import FMI_INTEGER_MAX

    assert schema.FMI_INTEGER_MAX is FMI_INTEGER_MAX == 2 ** 31 - 1
    assert seed_problems(FMI_INTEGER_MAX) == [] and seed_problems(0) == []
    assert seed_problems(FMI_INTEGER_MAX + 1) and seed_problems(-1) and seed_problems(1.5) and seed_problems(True)


def test_library_run_refuses_implausible_component_parameters(tmp_path):
    # issue 10 item 12 for library callers and SSP files: the same checks as the CLI, before any FMU is loaded
    from bogie.cosim.scenarios import run_system, standard_system

    system = standard_system(tmp_path, speed=2000.0, conicity=3.0, seed=2 ** 33, stop_time=1.0)
    with pytest.raises(ParameterError) as exc:
        run_system(system, tmp_path / "out", progress=False)
    text = str(exc.value)
    assert "speed" in text and "conicity" in text and "seed" in text, text
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------- FMU tier
@pytest.mark.fmi
def test_overwrite_replaces_the_earlier_runs_files(fmu_dir, tmp_path, capsys):
    # issue 10 item 1: with --overwrite the earlier run's files go (none passes for the new run's)
    out = tmp_path / "base"
    _earlier_run(out)
    (out / "notes.txt").write_text("the user's own file")
    code = main(["run", "--out", str(out), "--fmu-dir", str(fmu_dir), "--no-progress", "--no-plots",
                 "--stop-time", "0.05", "--overwrite"])
    assert code == 0, capsys.readouterr().err
    assert not (out / "wheelsets.png").exists()  # the earlier run's plot: removed
    assert (out / "notes.txt").read_text() == "the user's own file"
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 6  # header + t = 0, 0.01 .. 0.05
    assert json.loads((out / "summary.json").read_text())["status"] == "completed"
    assert not list(out.glob(".*.part"))


@pytest.mark.fmi
def test_json_summary_on_stdout_when_the_run_fails(fmu_dir, tmp_path, capsys):
    # issue 10 item 16: `run --json` printed nothing on stdout when the run failed
    out = tmp_path / "o"
    code = main(["run", "--out", str(out), "--fmu-dir", str(fmu_dir), "--no-progress", "--no-plots", "--json",
                 "--route", "no-such-route", "--stop-time", "1"])
    captured = capsys.readouterr()
    assert code == 1
    summary = json.loads(captured.out)
    assert summary["status"] == "failed" and "no-such-route" in summary["error"]
    assert summary == json.loads((out / "summary.json").read_text())


class _FullDisk:
    """A text file that fails like a full disk (ENOSPC) after ``budget`` characters and on close."""

    def __init__(self, path, budget):
        self._f = open(path, "w", newline="")
        self._left = budget

    def write(self, text):
        if len(text) > self._left:
            self._f.write(text[:self._left])
            self._left = 0
            raise OSError(28, "No space left on device")
        self._left -= len(text)
        return self._f.write(text)

    def close(self):
        self._f.close()
        raise OSError(28, "No space left on device")

    def __getattr__(self, name):
        return getattr(self._f, name)


@pytest.mark.fmi
@pytest.mark.parametrize("budget", [10 ** 9, 3000])
def test_full_disk_still_frees_the_instances_and_writes_the_summary(fmu_dir, tmp_path, monkeypatch, budget):
    # issue 10 item 2: csv_file.close() raising in the master's `finally` skipped every clean-up (instances not
    # freed, no summary.json, the temporary folder leaked). budget 1e9: only the close fails; 3000: a write does
    import builtins

    import bogie.cosim.master as master_module
    from bogie.cosim.scenarios import default_scenario

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    real_open = builtins.open

    def fake_open(path, mode="r", *args, **kwargs):
        if Path(path).name == "results.csv" and "w" in mode:
            return _FullDisk(path, budget)
        return real_open(path, mode, *args, **kwargs)

    monkeypatch.setattr(master_module, "open", fake_open, raising=False)
    freed = []
    original_free = master_module.Master._free_all

    def spy(self):
        freed.append(sorted(self.instances))
        original_free(self)
        assert self.instances == {}

    monkeypatch.setattr(master_module.Master, "_free_all", spy)
    out = tmp_path / "out"
    m = master_module.Master(default_scenario(fmu_dir, stop_time=0.2), out, output_interval=0.01, progress=False)
    with pytest.raises(OSError, match="No space left"):
        m.run()
    assert freed == [["controller", "track", "vehicle"]]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "No space left" in summary["error"]
    assert list(scratch.iterdir()) == []  # no bogie_cosim_* folder left behind


_INTERRUPTING_SLAVE = '''
"""A controller that sends its own process a signal once t >= 0.1 s (issue 10 item 13 test)."""
import os
import signal
from dataclasses import replace

from controller_fmu.controllers import ALWAYS_FREE
from controller_fmu.slave_base import ControllerSlave


def _step(params, state, inputs, t, h):
    if t >= 0.1 and not os.environ.get("BOGIE_TEST_SIGNALLED"):
        os.environ["BOGIE_TEST_SIGNALLED"] = "1"
        os.kill(os.getpid(), signal.SIGINT)
        sum(range(10000))  # Python runs the handler here, inside the FMU call
    return ALWAYS_FREE.step(params, state, inputs, t, h)


class InterruptingController(ControllerSlave):
    controller = replace(ALWAYS_FREE, step=_step)
'''


@pytest.fixture(scope="module")
def interrupting_controller(tmp_path_factory):
    from bogie.cosim.build import build_script_fmu, default_experiment, fmu_variables
    from bogie.cosim.model_description import finish_fmu

    d = tmp_path_factory.mktemp("interrupting")
    script = d / "interrupting_controller_slave.py"
    script.write_text(_INTERRUPTING_SLAVE)
    path = build_script_fmu(script, d, [ROOT / "controller_fmu", ROOT / "bogie_core"])
    return finish_fmu(path, fmu_variables("ControllerAlwaysFree"), default_experiment(), "interrupting")


def _run_cli(args, **kw):
    return subprocess.Popen([sys.executable, "-c", "import sys; from bogie.cli import main; sys.exit(main())", "run",
                             "--no-progress", "--no-plots", "--json", *args],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.mark.fmi
def test_interrupt_inside_an_fmu_call_is_an_interrupt(fmu_dir, interrupting_controller, tmp_path):
    # issue 10 item 13: Ctrl-C landing inside an FMU call was reported as "component ... failed ...
    # KeyboardInterrupt()" (exit 1); it is an interrupt: exit 130, status "interrupted", clean-up done
    out = tmp_path / "o"
    proc = _run_cli(["--out", str(out), "--fmu-dir", str(fmu_dir), "--controller", str(interrupting_controller),
                     "--stop-time", "2"])
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "KeyboardInterrupt" not in stderr, stderr
    summary = json.loads(stdout)
    assert summary["status"] == "interrupted" and summary["signal"] == "SIGINT"
    assert summary == json.loads((out / "summary.json").read_text())
    assert 0.09 < summary["simulated_time_s"] < 0.2


@pytest.mark.fmi
@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_during_a_run_cleans_up_and_says_interrupted(fmu_dir, tmp_path, sig, status):
    # issue 10 item 13: after Ctrl-C summary.json said "running"; SIGTERM did no clean-up at all
    out, scratch = tmp_path / "o", tmp_path / "tmp"
    scratch.mkdir()
    proc = _run_cli(["--out", str(out), "--fmu-dir", str(fmu_dir), "--stop-time", "60", "--step-size", "0.001"],
                    env={**os.environ, "TMPDIR": str(scratch)})
    csv = out / "results.csv"
    deadline = time.monotonic() + 240
    while (time.monotonic() < deadline and proc.poll() is None
           and not (csv.exists() and csv.stat().st_size > 20000)):
        time.sleep(0.2)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == status, stderr
    summary = json.loads(stdout)
    assert summary["status"] == "interrupted" and summary["signal"] == signal.Signals(sig).name
    assert 0 < summary["steps"] < 60000
    assert json.loads((out / "summary.json").read_text()) == summary
    assert list(scratch.iterdir()) == []  # the FMUs' temporary folder removed


# ---------------------------------------------------------------------------- items 5, 7, 14: broken controller FMUs
def _broken_copy(src: Path, dest: Path, drop=(), edit_md=None) -> Path:
    """A copy of FMU ``src`` without the members ``drop`` (prefixes), its modelDescription passed through
    ``edit_md``."""
    import zipfile

    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if any(item.filename.startswith(d) for d in drop):
                continue
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml" and edit_md is not None:
                data = edit_md(data.decode()).encode()
            zout.writestr(item, data)
    return dest


def _without_variable(xml: str, name: str) -> str:
    import re

    out, n = re.subn(r'<ScalarVariable\s[^>]*name="%s".*?</ScalarVariable>' % re.escape(name), "", xml, flags=re.S)
    assert n == 1
    return out


@pytest.mark.fmi
@pytest.mark.parametrize("case, expected", [
    ("no-slave-script", r"always_free_slave.*neither in its resources"),
    ("no-linux64-binary", r"has no binaries/linux64/ControllerAlwaysFree\.so"),
    ("wrong-model-identifier", r"has no binaries/linux64/NoSuchIdentifier\.so"),
    ("fmi-1.0", r"FMI 1\.0 FMU; only FMI 2\.0"),
    ("dev-null", r"is not an FMU"),
    ("deleted-variable", r"ModelStructure refers to variable index \d+, but there are \d+ ScalarVariables"),
])
def test_broken_controller_fmu_is_refused_before_instantiation(fmu_dir, tmp_path, capsys, case, expected):
    # issue 10 items 5, 7, 14: a controller without its slave script segfaulted `bogie run`; no linux64 binary or
    # a wrong modelIdentifier gave a traceback; FMI 1.0 "int() argument must be..."; /dev/null "not found";
    # a deleted variable "list index out of range". Each: exit 2, one line naming the FMU and what is wrong.
    import re

    src = fmu_dir / "ControllerAlwaysFree.fmu"
    broken = tmp_path / f"{case}.fmu"
    if case == "no-slave-script":
        _broken_copy(src, broken, drop=("resources/always_free_slave.py",))
    elif case == "no-linux64-binary":
        _broken_copy(src, broken, drop=("binaries/linux64/",))
    elif case == "wrong-model-identifier":
        _broken_copy(src, broken, edit_md=lambda x: x.replace('modelIdentifier="ControllerAlwaysFree"',
                                                              'modelIdentifier="NoSuchIdentifier"'))
    elif case == "fmi-1.0":
        _broken_copy(src, broken, edit_md=lambda x: x.replace('fmiVersion="2.0"', 'fmiVersion="1.0"'))
    elif case == "dev-null":
        broken = Path("/dev/null")
    else:
        _broken_copy(src, broken, edit_md=lambda x: _without_variable(x, "mode_TL"))
    # in a subprocess: on the code before the fix some of these crash the host
    proc = subprocess.run([sys.executable, "-c", "import sys; from bogie.cli import main; sys.exit(main())", "run",
                           "--out", str(tmp_path / "o"), "--fmu-dir", str(fmu_dir), "--controller", str(broken),
                           "--stop-time", "0.1", "--no-progress", "--no-plots"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert re.search(expected, proc.stderr) and proc.stderr.count("\n") == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "o" / "results.csv").exists()


@pytest.mark.fmi
def test_ssp_run_and_export_leave_no_temporary_folder(fmu_dir, tmp_path, monkeypatch, capsys):
    # issue 10 item 15: every SSP run or export leaked a bogie_ssp_* temporary folder
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    ssp = tmp_path / "default.ssp"
    assert main(["export-ssp", "--out", str(ssp), "--fmu-dir", str(fmu_dir), "--stop-time", "0.05"]) == 0
    assert main(["export-ssp", str(ssp), "--out", str(tmp_path / "again.ssp"), "--fmu-dir", str(fmu_dir)]) == 0
    assert main(["run", str(ssp), "--out", str(tmp_path / "o"), "--fmu-dir", str(fmu_dir), "--no-progress",
                 "--no-plots"]) == 0
    assert main(["run", str(ssp), "--out", str(tmp_path / "o"), "--fmu-dir", str(fmu_dir), "--no-progress",
                 "--no-plots"]) == 2  # refused (not empty): the unpacked folder must go on that way out too
    capsys.readouterr()
    assert sorted(p.name for p in scratch.iterdir()) == []


# ---------------------------------------------------------------------------- item 10: the FMI phases in the kit
def _kit_slaves():
    pytest.importorskip("pythonfmu")
    from controller_fmu.always_locked_slave import ControllerAlwaysLocked
    from track_fmu.track_slave import BogieTrack
    from vehicle_fmu.vehicle_slave import BogieVehicle

    return {"vehicle": BogieVehicle, "track": BogieTrack, "controller": ControllerAlwaysLocked}


def _initialised(cls):
    s = cls(instance_name="x", resources=str(ROOT))
    s.setup_experiment(0.0, None, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


def _errors(s):
    return [m.msg for m in s.log_queue if m.status.name == "error"]


@pytest.mark.parametrize("which, setter, name, value", [
    ("vehicle", "set_real", "conicity", 0.3),
    ("vehicle", "set_real", "speed", 40.0),
    ("vehicle", "set_string", "preset", "model-1-set-2"),
    ("track", "set_real", "speed", 40.0),
    ("track", "set_integer", "seed", 7),
    ("controller", "set_real", "actuator_capacity", 1.0),
])
def test_parameter_set_after_initialisation_is_refused(which, setter, name, value):
    # issue 10 item 10: conicity, speed, preset set after initialisation returned fmi2OK and read back the new
    # value while the dynamics kept the old one. Now: not stored, named in the log, every later step refused.
    s = _initialised(_kit_slaves()[which])
    assert s.do_step(0.0, 0.01) is True
    before = s.value(name)
    getattr(s, setter)([s.vr[name]], [value])
    assert s.value(name) == before  # reads back what the dynamics use
    assert s.do_step(0.01, 0.01) is False
    assert name in _errors(s)[-1] and "after initialisation" in _errors(s)[-1]
    assert s.do_step(0.02, 0.01) is False  # latched


def test_parameters_set_before_initialisation_are_taken():
    s = _kit_slaves()["vehicle"](instance_name="x", resources=str(ROOT))
    s.set_real([s.vr["conicity"]], [0.3])
    s.setup_experiment(0.0, None, None)
    s.enter_initialization_mode()
    s.set_real([s.vr["speed"]], [25.0])  # FMI 2.0: initialisation mode takes exact/approx parameters too
    s.exit_initialization_mode()
    assert s.value("conicity") == 0.3 and s.value("speed") == 25.0
    assert s.do_step(0.0, 0.01) is True
    s.set_real([s.vr[n] for n in ("curvature_w1", "alignment_w1")], [1e-4, 0.0])  # inputs stay settable
    assert s.do_step(0.01, 0.01) is True


@pytest.mark.parametrize("which", ["vehicle", "track", "controller"])
def test_do_step_after_terminate_is_refused(which):
    # issue 10 item 10: doStep after terminate returned OK
    s = _initialised(_kit_slaves()[which])
    assert s.do_step(0.0, 0.01) is True
    s.terminate()
    assert s.do_step(0.01, 0.01) is False
    assert "after fmi2Terminate" in _errors(s)[-1]


@pytest.mark.fmi
def test_parameter_after_initialisation_through_fmpy(built_fmus):
    # the same through the FMI C API (fmpy): the set is refused, the next doStep returns fmi2Discard with the
    # message, and a doStep after fmi2Terminate is refused too
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    path = str(built_fmus["BogieVehicle"])
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    messages = []
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="v")
    s.instantiate(loggingOn=True, callbacks=None)
    try:
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.doStep(0.0, 0.01)
        s.setReal([vr["conicity"]], [0.4])
        assert s.getReal([vr["conicity"]]) == [0.2]
        with pytest.raises(FMICallException):
            s.doStep(0.01, 0.01)
    finally:
        s.terminate()
    with pytest.raises(FMICallException):
        s.doStep(0.02, 0.01)
    s.freeInstance()
    del messages


@pytest.mark.fmi
@pytest.mark.parametrize("name", ["BogieVehicle", "BogieTrack"])
def test_corrupt_serialised_state_through_fmpy_is_refused_without_a_crash(built_fmus, tmp_path, name):
    # issue 10 item 4: a corrupted serialised state raised in _fmu_state_from_bytes (fmi2Fatal) and the next FMI
    # call segfaulted the host. In a subprocess (a crash must not take pytest down).
    script = textwrap.dedent(f"""
        from fmpy import extract, read_model_description
        from fmpy.fmi1 import FMICallException
        from fmpy.fmi2 import FMU2Slave
        path = {str(built_fmus[name])!r}
        md = read_model_description(path)
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="x")
        s.instantiate(loggingOn=True)
        s.setupExperiment(startTime=0.0); s.enterInitializationMode(); s.exitInitializationMode()
        s.doStep(0.0, 0.01)
        blob = bytearray(s.serializeFMUstate(s.getFMUstate()))
        blob[len(blob) // 2:] = b"\\x00garbage" * (len(blob) // 18 + 1)
        try:
            state = s.deSerializeFMUstate(bytes(blob[:len(blob)]))
            s.setFMUstate(state)
        except FMICallException as exc:
            print("refused at restore", exc)
        try:
            s.doStep(0.01, 0.01)
            print("step ok")
        except FMICallException as exc:
            print("step refused", exc)
        s.terminate(); s.freeInstance()
        print("alive")
    """)
    res = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, (res.returncode, res.stderr[-2000:])
    assert "step refused" in res.stdout and res.stdout.strip().endswith("alive"), res.stdout


def test_export_ssp_into_a_folder_is_refused_up_front_and_leaves_nothing(tmp_path):
    """Issue 10 item 7: `export-ssp --out DIR` gave a traceback and left DIR.part; now one line, exit 2, no .part."""
    import subprocess
    import sys

    folder = tmp_path / "dir"
    folder.mkdir()
    done = subprocess.run([sys.executable, "-c", "import sys; from bogie.cli import main; sys.exit(main())",
                           "export-ssp", "--out", str(folder)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "is a folder" in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "dir.part").exists()
