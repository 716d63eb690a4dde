"""Issue 10, analysis and study side: nothing lost, nothing hangs, nothing silently wrong.

Each test that cites an item reproduces that defect (issue 10, items 3, 6, 7, 8, 11 and 16) and failed
on commit ad2f4d1; three guards (the small-angle radius limit, a plausible run, 64-bit seeds in numpy)
passed there too and say so. Computations that a defect would start (hours, or a MemoryError) are
replaced by a spy that fails the test at once, so a regression fails fast instead of hanging.
"""
import fcntl
import json
import time

import numpy as np
import pytest

import bogie.cli as cli
from bogie.analysis.limits import LIMITS, MAX_GRID_POINTS
from bogie.studies import runners
from bogie.studies.axes import MAX_CASES
from bogie.studies.schema import FMI_INTEGER_MAX, validate_study


def run_cli(capsys, *argv):
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:  # bogie sweep's invalid-study path exits from inside (exit status 2)
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def one_error_line(err, command):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"bogie {command}:"), err
    return lines[0]


@pytest.fixture
def no_compute(monkeypatch):
    """Replace the analyses the CLI calls by a spy that fails: a refusal must come before any computation."""
    def spy(*a, **k):
        raise AssertionError("the computation started: the input should have been refused up front")

    for name in ("steady_curving", "kinematic_transition", "critical_speed", "critical_speed_map", "ride_response"):
        monkeypatch.setattr(cli, name, spy)


# ------------------------------------------------------------------ item 6 / 11: --map

def test_map_oversized_refused_like_sweeps(capsys, no_compute):
    """Issue 10 item 6: --map 1e5 x 1e5 started 1e10 cases; the sweeps' one case limit applies."""
    code, _, err = run_cli(capsys, "stability", "--map", "ke1", "1e6", "1e9", "100000", "ke2", "1e6", "1e9", "100000")
    assert code == 2
    assert str(MAX_CASES) in one_error_line(err, "stability")


def test_map_same_axis_twice_refused(capsys, no_compute):
    """Issue 10 item 11: --map ke1 ... ke1 ... silently ignored one axis."""
    code, _, err = run_cli(capsys, "stability", "--map", "ke1", "1e6", "1e9", "3", "ke1", "1e6", "1e9", "3")
    assert code == 2
    assert "ke1 twice" in one_error_line(err, "stability")


# ------------------------------------------------------------------ item 7 / 11: limits up front

@pytest.mark.parametrize("argv, culprit", [
    (["stability", "--vmax-kmh", "1e9"], "--vmax-kmh"),
    (["stability", "--scan-step-kmh", "1e-9"], "--scan-step-kmh"),
    (["ride", "--n-freq", "100000000"], "--n-freq"),
    (["transition", "--step", "1e-7"], "--step"),
    (["transition", "--step", "1e6"], "--step"),  # item 11: reported max |y| = 0 from one point
    (["curving", "--radius", "1e-300"], "--radius"),
    (["curving", "--radius", "1"], "--radius"),  # item 11: lever angles of 7.5 rad
    (["curving", "--conicity", "1e300"], "--conicity"),
])
def test_implausible_inputs_refused_up_front(capsys, no_compute, argv, culprit):
    """Issue 10 items 7 and 11: MemoryError tracebacks and small-angle results without meaning; now one line, exit 2."""
    code, _, err = run_cli(capsys, *argv)
    assert code == 2
    assert culprit in one_error_line(err, argv[0])


def test_limits_match_the_small_angle_model():
    """The radius limit keeps Model I's lever angle below 0.15 rad: it grows like 1/R, 37.5 mrad at R = 200 m
    (the CLI's curving output for model-1-set-2; issue 10 item 11 reported 7.5 rad at R = 1 m)."""
    from bogie.analysis.curving import steady_curving
    from vehicle_fmu.assembly import build_vehicle
    from vehicle_fmu.parameters import vehicle_parameters

    model = build_vehicle(vehicle_parameters("model-1-set-2"), "free", "levers")
    r_min = LIMITS["radius"].low
    angle = np.max(np.abs(steady_curving(model, r_min, 0.3, 0.0).lever_angles))
    assert angle <= 0.15 * 1.01
    assert LIMITS["n_freq"].high == MAX_GRID_POINTS


def test_plausible_inputs_still_run(capsys):
    """The limits leave the thesis's range alone: R = 200 m, conicity 0.3 (Sec. 3.4)."""
    code, out, err = run_cli(capsys, "curving", "--radius", "200", "--conicity", "0.3", "--json")
    assert code == 0, err
    assert json.loads(out)["radius_m"] == 200.0


# ------------------------------------------------------------------ item 7 / 11: --plot

def test_plot_into_missing_folder_refused_before_computing(capsys, no_compute, tmp_path):
    """Issue 10 item 7: --plot into a missing folder raised a traceback after the computation."""
    code, _, err = run_cli(capsys, "curving", "--plot", tmp_path / "missing" / "c.png")
    assert code == 2
    assert "does not exist" in one_error_line(err, "curving")


def test_plot_into_read_only_folder_refused_before_computing(capsys, no_compute, tmp_path):
    import os

    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip("running as a user who can write anywhere (root)")
        code, _, err = run_cli(capsys, "curving", "--plot", ro / "c.png")
        assert code == 2
        assert "cannot write" in one_error_line(err, "curving")
    finally:
        ro.chmod(0o755)


def test_plot_dir_written_inside_it(capsys, tmp_path):
    """Issue 10 item 11: --plot DIR wrote DIR.png next to the folder."""
    pytest.importorskip("matplotlib")
    d = tmp_path / "figs"
    d.mkdir()
    code, _, err = run_cli(capsys, "curving", "--plot", d, "--json")
    assert code == 0, err
    assert (d / "curving.png").is_file() and not (tmp_path / "figs.png").exists()


# ------------------------------------------------------------------ item 7: Ctrl-C in an analysis

def test_ctrl_c_in_an_analysis_exits_130_with_one_line(capsys, monkeypatch):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "steady_curving", interrupted)
    code, _, err = run_cli(capsys, "curving")
    assert code == 130
    assert "interrupted" in one_error_line(err, "curving")


# ------------------------------------------------------------------ sweeps

CURVING = {"name": "t", "analysis": "curving", "axes": {"radius": [200.0, 300.0, 400.0]}}


def write_study(tmp_path, data, name="s.json"):
    p = tmp_path / name
    p.write_text(json.dumps(data))
    return p


def sweep(capsys, study, out, *extra):
    return run_cli(capsys, "sweep", study, "--out", out, "--serial", "--no-plots", "--no-progress", *extra)


def fail_radius(monkeypatch, radius, exc=None, sleep=None):
    """Make the curving runner fail (or block) for one radius; the others run the real analysis."""
    real = runners._RUNNERS["curving"]

    def runner(spec, inputs, opts, bundle):
        if float(inputs["radius"]) == radius:
            if sleep:
                time.sleep(sleep)
            raise exc
        return real(spec, inputs, opts, bundle)

    monkeypatch.setitem(runners._RUNNERS, "curving", runner)


def csv_rows(out):
    return (out / "results.csv").read_text().splitlines()[1:]


def test_sweep_exits_1_when_a_case_failed(capsys, monkeypatch, tmp_path):
    """Issue 10 item 16: bogie sweep exited 0 when cases failed."""
    fail_radius(monkeypatch, 300.0, RuntimeError("boom"))
    code, out, err = sweep(capsys, write_study(tmp_path, CURVING), tmp_path / "o")
    assert code == 1
    assert "1 of 3" in err
    assert len(csv_rows(tmp_path / "o")) == 3


def test_case_timeout_recorded_and_others_go_on(capsys, monkeypatch, tmp_path):
    """Issue 10 item 6: a case that blocks stalled a sweep forever; now it is an error with the timeout."""
    fail_radius(monkeypatch, 300.0, RuntimeError("never reached"), sleep=30)
    t0 = time.perf_counter()
    code, _, _ = sweep(capsys, write_study(tmp_path, {**CURVING, "case_timeout_s": 0.5}), tmp_path / "o")
    assert time.perf_counter() - t0 < 20
    assert code == 1
    from bogie.studies import read_results

    rows = {r["radius"]: r for r in read_results(tmp_path / "o")}
    assert "case_timeout_s = 0.5 s" in rows[300.0]["error"]
    assert rows[200.0]["error"] is None and rows[400.0]["error"] is None


def test_ctrl_c_in_a_sweep_keeps_finished_cases(capsys, monkeypatch, tmp_path):
    """Issue 10 item 7: Ctrl-C gave a traceback; now exit 130, one line, finished cases kept for the resume."""
    fail_radius(monkeypatch, 400.0, KeyboardInterrupt())
    code, _, err = sweep(capsys, write_study(tmp_path, CURVING), tmp_path / "o", "--chunk-size", "1")
    assert code == 130
    assert "interrupted" in one_error_line(err, "sweep")
    assert len(csv_rows(tmp_path / "o")) == 2


def test_upload_code_without_dask_refused(capsys, tmp_path):
    """Issue 10 item 16: --upload-code without --dask was ignored silently."""
    code, _, err = sweep(capsys, write_study(tmp_path, CURVING), tmp_path / "o", "--upload-code")
    assert code == 2
    assert "--upload-code" in one_error_line(err, "sweep")


def test_bad_dask_address_one_line_and_no_folder(capsys, tmp_path):
    """Issue 10 items 7 and 16: --dask foo://... gave a traceback, an unreachable scheduler an empty folder."""
    pytest.importorskip("distributed")
    out = tmp_path / "o"
    code, _, err = run_cli(capsys, "sweep", write_study(tmp_path, CURVING), "--out", out, "--dask", "foo://nowhere:1",
                           "--no-plots", "--no-progress")
    assert code == 2
    assert "foo://" in one_error_line(err, "sweep")
    assert not out.exists()


def test_sweep_out_file_refused(capsys, tmp_path):
    """Issue 10 item 7: sweep --out FILE gave a traceback."""
    f = tmp_path / "file"
    f.write_text("keep me")
    code, _, err = sweep(capsys, write_study(tmp_path, CURVING), f)
    assert code == 2
    assert "is a file" in one_error_line(err, "sweep")
    assert f.read_text() == "keep me"


def test_preset_list_refused_with_a_hint(capsys, tmp_path):
    """Issue 10 item 7: preset = ["x"] raised TypeError (unhashable list)."""
    problems = validate_study({**CURVING, "preset": ["x"]})
    assert any("preset must be a name" in p and "[axes]" in p for p in problems), problems
    code, _, err = run_cli(capsys, "sweep", write_study(tmp_path, {**CURVING, "preset": ["x"]}), "--check")
    assert code == 2 and "preset" in err


def test_non_utf8_study_file_refused(capsys, tmp_path):
    """Issue 10 item 7: a non-UTF-8 study file raised UnicodeDecodeError."""
    p = tmp_path / "s.toml"
    p.write_bytes(b'analysis = "curving"\nname = "\xff\xfe"\n')
    code, _, err = run_cli(capsys, "sweep", p, "--check")
    assert code == 2
    assert "UTF-8" in one_error_line(err, "sweep")


@pytest.mark.parametrize("garbage", [b"abc123,not-a-number" + b",x" * 10 + b"\n", b"\xff\xfe\x00garbage\n"])
def test_garbage_in_resumed_table_refused(capsys, tmp_path, garbage):
    """Issue 10 item 7: garbage in a resumed results.csv gave a traceback; now one line naming it, file untouched."""
    study = write_study(tmp_path, CURVING)
    out = tmp_path / "o"
    assert sweep(capsys, study, out)[0] == 0
    head = (out / "results.csv").read_text().splitlines()[0]
    n = len(head.split(","))
    bad = garbage if garbage.startswith(b"\xff") else b",".join((garbage.strip().split(b",") + [b"x"] * n)[:n]) + b"\n"
    with open(out / "results.csv", "ab") as fh:
        fh.write(bad)
    before = (out / "results.csv").read_bytes()
    code, _, err = sweep(capsys, study, out)
    assert code == 2
    assert "results.csv" in one_error_line(err, "sweep")
    assert (out / "results.csv").read_bytes() == before


# ------------------------------------------------------------------ item 3: two studies, one folder

def test_folder_claimed_by_another_study_is_not_touched(capsys, tmp_path):
    """Issue 10 item 3: the loser's study.json replaced the winner's (the winner had no results.csv yet)."""
    out = tmp_path / "o"
    winner = {**CURVING, "set": {"conicity": 0.2}}
    assert sweep(capsys, write_study(tmp_path, winner, "w.json"), out)[0] == 0
    (out / "results.csv").unlink()  # the winner has claimed the folder and not written a row yet
    claimed = (out / "study.json").read_text()
    code, _, err = sweep(capsys, write_study(tmp_path, CURVING, "l.json"), out)
    assert code == 2
    assert "different study" in one_error_line(err, "sweep")
    assert (out / "study.json").read_text() == claimed


def test_folder_in_use_by_a_running_study_refused(capsys, tmp_path):
    """Issue 10 item 3: two studies started at once; the one that comes second is refused before it writes."""
    out = tmp_path / "o"
    out.mkdir()
    (out / "study.json").write_text('{"fingerprint": "the running study"}')
    with open(out / ".sweep.lock", "a") as lock:  # what a running study holds
        fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        code, _, err = sweep(capsys, write_study(tmp_path, CURVING), out, "--restart")
    assert code == 2
    assert "in use" in one_error_line(err, "sweep")
    assert (out / "study.json").read_text() == '{"fingerprint": "the running study"}'
    assert not (out / "results.csv").exists()


# ------------------------------------------------------------------ item 8: 64-bit seeds

def test_seed_beyond_fmi_integer_refused():
    """Issue 10 item 8: seed 4294967297 ran as seed 1 (wrapped at the FMU's 32-bit Integer); now refused by name."""
    study = {"analysis": "cosim", "axes": {"seed": [1, 4294967297]}}
    problems = validate_study(study)
    assert any("4294967297" in p and str(FMI_INTEGER_MAX) in p for p in problems), problems
    assert validate_study({"analysis": "cosim", "axes": {"seed": [1, FMI_INTEGER_MAX]}}) == []


def test_irregularity_synthesis_keeps_64_bit_seeds():
    """The library side of item 8: numpy's SeedSequence takes the whole seed, so 2**32 + 1 is not seed 1."""
    from track_fmu.irregularities import IrregularityField

    s = np.linspace(0.0, 200.0, 101)
    a = IrregularityField.from_source("fra6", 1).alignment(s)
    b = IrregularityField.from_source("fra6", 2 ** 32 + 1).alignment(s)
    c = IrregularityField.from_source("fra6", 2 ** 63 + 1).alignment(s)
    assert not np.allclose(a, b) and not np.allclose(a, c)


def test_study_option_limits_shared_with_the_cli():
    """Sweeps refuse the same implausible options as the CLI (one specification, bogie.analysis.limits)."""
    problems = validate_study({"analysis": "critical-speed", "axes": {"conicity": [0.1, 0.2]},
                               "options": {"vmax_kmh": 1e9}})
    assert any("vmax_kmh" in p and "1000" in p for p in problems), problems
    problems = validate_study({"analysis": "curving", "axes": {"radius": [1.0, 200.0]}})
    assert any("radius" in p and "50" in p for p in problems), problems
    problems = validate_study({"analysis": "curving", "axes": {"radius": {"start": 100, "stop": 200, "num": 10 ** 9}}})
    assert any(str(MAX_CASES) in p for p in problems), problems
