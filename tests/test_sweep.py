"""Parameter studies (bogie sweep): validation, expansion, executors, resumability, failures, plots, CLI."""
import csv
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the tomli backport
    import tomli as tomllib

from bogie.analysis.stability import critical_speed
from bogie.cli import main
from bogie.studies import (
    builtin_studies,
    expand_cases,
    load_study,
    read_results,
    run_case,
    run_study,
    study_from_dict,
    validate_study,
)
from bogie.studies import executors, runners
from bogie.units import KMH, to_kmh_rounded
from bogie_core.errors import StudyError
from vehicle_fmu.assembly import build_vehicle
from vehicle_fmu.parameters import effective_stiffnesses, vehicle_parameters

ROOT = Path(__file__).resolve().parent.parent

# 3 x 3 critical-speed map with a coarse scan (about 20 eigenvalue problems a case)
SMALL = {"name": "small", "analysis": "critical-speed", "preset": "model-1-set-2",
         "set": {"conicity": 0.1},
         "axes": {"ke1": {"start": 1e6, "stop": 1e9, "num": 3, "log": True},
                  "ke2": {"start": 1e6, "stop": 1e9, "num": 3, "log": True}},
         "options": {"vmax_kmh": 400, "scan_step_kmh": 40, "tolerance_kmh": 5}}


def csv_rows(path):
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


@pytest.fixture(scope="module")
def small_local(tmp_path_factory):
    """The SMALL study run once on the local process pool (2 workers)."""
    out = tmp_path_factory.mktemp("small_local")
    study = study_from_dict(SMALL)
    return study, run_study(study, out, executor="local", workers=2, progress=False)


@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    yield cluster
    cluster.close()


# ------------------------------------------------------------------------------------------- validation

def test_validation_lists_every_problem_at_once():
    bad = {"analysis": "critical-sped", "preset": "model-3", "optons": {},
           "axes": {"k_pyy": [1e6, 2e6], "ke1": [], "ke2": {"start": 0, "stop": 1e9, "num": 10, "log": True},
                    "k_sy": {"start": 1e5, "stop": 5e5, "num": 0}, "controller": ["fast-one"]}}
    problems = validate_study(bad)
    text = "\n".join(problems)
    for expected in ["unknown key 'optons' (did you mean options?)",
                     "unknown analysis 'critical-sped' (did you mean critical-speed?)",
                     "unknown preset 'model-3'",
                     "axis k_pyy: unknown parameter 'k_pyy' (did you mean k_py",
                     "axis ke1: empty axis",
                     "axis ke2: bad range: a log range needs start > 0",
                     "axis k_sy: bad range: num must be an integer >= 1",
                     "axis controller: unknown controller 'fast-one'"]:
        assert expected in text, (expected, problems)
    assert len(problems) == 8


@pytest.mark.parametrize("spec, message", [
    ({"start": 1.0, "num": 3}, "missing stop"),
    ({"start": 1.0, "stop": 2.0, "num": 2.5}, "num must be an integer"),
    ({"start": 1.0, "stop": 1.0, "num": 4}, "start == stop"),
    ({"start": -1.0, "stop": 2.0, "num": 4, "log": True}, "log range needs start > 0"),
    ({"start": 1.0, "stop": 2.0, "step": -0.5}, "goes away from stop"),
    ({"start": 1.0, "stop": 2.0, "num": 3, "step": 0.5}, "exactly one of num"),
    ({"start": 1.0, "stop": 2.0}, "exactly one of num"),
    ({"start": "a", "stop": 2.0, "num": 3}, "start must be a finite number"),
    ({"start": 1.0, "stop": 2.0, "num": 3, "spacing": "log"}, "unknown key 'spacing'"),
    ({"values": []}, "empty axis"),
    ([0.1, 0.1], "duplicate values"),
    ([0.1, -0.2], "conicity must be > 0"),
])
def test_bad_axes_are_refused(spec, message):
    study = {"analysis": "critical-speed", "axes": {"conicity": spec}}
    problems = validate_study(study)
    assert any(message in p for p in problems), problems


def test_names_checked_per_analysis():
    problems = validate_study({"analysis": "critical-speed",
                               "axes": {"speed_kmh": [100.0, 200.0], "seed": [1, 2], "ke3": [1e8]}})
    text = "\n".join(problems)
    assert "'speed_kmh' is not an input of analysis critical-speed (it is what critical-speed computes)" in text
    assert "'seed' is not an input of analysis critical-speed" in text
    assert "ke3 exists only in Model II" in text
    assert validate_study({"analysis": "cosim", "joint_b": "locked", "axes": {"seed": [1, 2]}}) == [
        "joint_b does not apply to analysis cosim (the controller sets joint B)"]
    assert validate_study({"analysis": "ride", "axes": {"speed_kmh": [100, 200]}, "options": {"n_freq": 1}}) == [
        "options: n_freq must be an integer >= 2, got 1"]


def test_study_file_refused_before_anything_runs(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text('analysis = "critical-speed"\npreset = "model-1-set-2"\n[axes]\nk_pyy = [1e6, 2e6]\nke1 = []\n'
                 'ke2 = { start = 1e6, stop = 0, num = 10, log = true }\n')
    with pytest.raises(StudyError) as err:
        load_study(f)
    assert len(err.value.problems) == 3
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_:
        main(["sweep", str(f), "--out", str(out)])
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 3 and all(line.startswith(f"bogie sweep: error: {f}: ") for line in lines)
    assert "k_pyy" in lines[0] and "empty axis" in lines[1] and "bad range" in lines[2]
    assert not out.exists()


def test_builtin_studies_and_docs_example_are_valid():
    files = builtin_studies()
    for name in ("fig4-8", "fig4-10", "fig4-11", "fig4-14", "fig4-15", "fig4-16", "fig7-9", "fig7-11",
                 "cosim-default"):
        s = load_study(files[name])
        assert s.n_cases > 1 and s.name == name
    doc = (ROOT / "docs" / "sweeps.md").read_text()
    example = re.search(r"```toml\n(.*?)```", doc, re.S).group(1)

    assert validate_study(tomllib.loads(example)) == []


def test_locked_form_yaw_stiffness_reproduces_table_7_5():
    # Li, thesis, Table 7.5: Model I ke = 3.37553e7 <-> alpha = 30, k_ppsi = 48.60 MN m (Eq. 7-2b)
    p = vehicle_parameters("model-1-set-2", {"alpha": 30.0, "k_ppsi_locked": 48.60e6})
    assert effective_stiffnesses(p)["ke1"] == pytest.approx(3.37553e7, rel=2e-4)
    assert p.b ** 2 * p.k_wo == pytest.approx(48.60e6) and p.k_wo / p.k_bo == pytest.approx(30.0)


# ------------------------------------------------------------------------------------------- expansion

def test_expansion_order_and_stable_ids(tmp_path):
    study = study_from_dict({"analysis": "critical-speed",
                             "axes": {"ke1": {"start": 1e6, "stop": 1e8, "num": 3, "log": True},
                                      "conicity": {"start": 0.1, "stop": 0.3, "step": 0.1}}})
    cases = expand_cases(study)
    assert [c["index"] for c in cases] == list(range(9))
    assert [c["values"]["ke1"] for c in cases[:4]] == pytest.approx([1e6, 1e6, 1e6, 1e7])
    assert [c["values"]["conicity"] for c in cases[:3]] == pytest.approx([0.1, 0.2, 0.3])
    ids = [c["case_id"] for c in cases]
    assert len(set(ids)) == 9 and all(re.fullmatch(r"[0-9a-f]{12}", i) for i in ids)
    # the same study from a JSON file (numbers written differently) gives the same ids
    f = tmp_path / "s.json"
    f.write_text(json.dumps({"analysis": "critical-speed", "preset": "model-1-set-2",
                             "options": {"vmax_kmh": 540},
                             "axes": {"ke1": {"start": 1000000, "stop": 100000000, "num": 3, "log": True},
                                      "conicity": [0.1, 0.2, 0.30000000000000004]}}))
    assert [c["case_id"] for c in expand_cases(load_study(f))] == ids
    # any change of an input changes the ids
    base = {"analysis": "critical-speed", "axes": {"ke1": [1e6], "conicity": [0.1]}}
    assert expand_cases(study_from_dict(base))[0]["case_id"] == ids[0]
    other = study_from_dict({**base, "options": {"vmax_kmh": 500}})
    assert expand_cases(other)[0]["case_id"] != ids[0]


# ------------------------------------------------------------------------------------------- executors

def test_small_map_local_pool(small_local):
    study, res = small_local
    assert (res.n_cases, res.n_computed, res.n_skipped, res.n_failed) == (9, 9, 0, 0)
    rows = read_results(res.csv_path, study)
    assert [r["case_id"] for r in rows] == [c["case_id"] for c in expand_cases(study)]
    assert all(r["error"] is None and r["critical_speed_kmh"] >= 0 and r["stable"] is False for r in rows)
    assert 0.0 in [r["critical_speed_kmh"] for r in rows]  # ke1 = 1e9, ke2 = 1e6: unstable from rest
    assert csv_rows(res.csv_path)[0] == ["case_id", "ke1", "ke2", "critical_speed_kmh", "stable", "error"]
    # the same as one direct call
    model = build_vehicle(vehicle_parameters("model-1-set-2", {"ke1": 1e9, "ke2": 1e6}))
    direct = critical_speed(model, 0.1, vmax=400 * KMH, scan_step=40 * KMH, tolerance=5 * KMH, classify=False)
    assert rows[6]["critical_speed_kmh"] == to_kmh_rounded(direct.critical_speed)
    assert [p.name for p in res.plot_paths] == ["critical_speed_kmh.png"] and res.plot_paths[0].stat().st_size
    if res.parquet_path is not None:
        import pyarrow.parquet as pq

        t = pq.read_table(res.parquet_path)
        assert t.column("critical_speed_kmh").to_pylist() == [r["critical_speed_kmh"] for r in rows]


def test_dask_cluster_table_equals_local_pool(small_local, dask_cluster, tmp_path):
    study, local = small_local
    res = run_study(study, tmp_path / "dask", executor="dask", dask_address=dask_cluster.scheduler_address,
                    progress=False, plots=False)
    assert res.n_computed == 9
    assert res.csv_path.read_bytes() == local.csv_path.read_bytes()


def test_resume_computes_only_missing_cases(small_local, tmp_path):
    study, local = small_local
    out = tmp_path / "resume"
    shutil.copytree(local.out_dir, out)
    rows = csv_rows(out / "results.csv")
    kept = [rows[0]] + rows[1:3] + rows[5:9]  # drop cases 3, 4 and 9
    with open(out / "results.csv", "w", newline="") as fh:
        csv.writer(fh).writerows(kept)
        fh.write("deadbeef0000,1e6")  # a half-written last line (interrupted run)
    res = run_study(study, out, executor="serial", progress=False, plots=False)
    assert (res.n_computed, res.n_skipped) == (3, 6)
    assert (out / "results.csv").read_bytes() == local.csv_path.read_bytes()
    again = run_study(study, out, executor="serial", progress=False, plots=False)
    assert (again.n_computed, again.n_skipped) == (0, 9)


def test_output_folder_of_another_study_is_refused(small_local, tmp_path):
    study, local = small_local
    out = tmp_path / "other"
    shutil.copytree(local.out_dir, out)
    changed = study_from_dict({**SMALL, "options": {**SMALL["options"], "tolerance_kmh": 1.0}})
    with pytest.raises(StudyError, match="different study"):
        run_study(changed, out, executor="serial", progress=False, plots=False)
    res = run_study(changed, out, executor="serial", progress=False, plots=False, restart=True)
    assert res.n_computed == 9


def test_failing_case_recorded_while_others_complete(tmp_path):
    # k_bo = k_wo = 0: the outboard levers have no stiffness -> build_vehicle raises ModelError
    study = study_from_dict({"name": "fail", "analysis": "critical-speed", "preset": "model-1-set-2",
                             "set": {"k_bo": 0.0},
                             "axes": {"k_wo": [0.0, 60e6], "conicity": [0.1, 0.2]},
                             "options": {"vmax_kmh": 400, "scan_step_kmh": 40, "tolerance_kmh": 5}})
    res = run_study(study, tmp_path, executor="local", workers=2, progress=False)
    assert (res.n_computed, res.n_failed) == (4, 2)
    rows = read_results(res.csv_path, study)
    for r in rows:
        if r["k_wo"] == 0.0:
            assert r["error"].startswith("ModelError: ") and "no stiffness" in r["error"]
            assert r["critical_speed_kmh"] is None
        else:
            assert r["error"] is None and r["critical_speed_kmh"] is not None
    # the failed cases count as done; --retry-failed recomputes (and records) them again
    again = run_study(study, tmp_path, executor="serial", progress=False, plots=False, retry_failed=True)
    assert (again.n_computed, again.n_skipped, again.n_failed) == (2, 2, 2)


def test_ride_and_curving_cases():
    # Model I Set 2 without secondary yaw damping: critical speed 316 km/h at conicity 0.1
    ride = study_from_dict({"analysis": "ride",
                            "axes": {"speed_kmh": [200.0, 400.0]}, "options": {"n_freq": 300}})
    ok, unstable = [run_case(ride.spec(), c) for c in expand_cases(ride)]
    assert ok["error"] is None and ok["max_weighted_rms_mg"] == max(ok[f"weighted_rms_{p}_mg"] for p in "ABCDE")
    assert unstable["error"].startswith("InstabilityError")  # above the critical speed
    curve = study_from_dict({"analysis": "curving", "axes": {"radius": [200.0, -400.0]},
                             "options": {"necessary_conicity": True}})
    a, b = [run_case(curve.spec(), c) for c in expand_cases(curve)]
    assert a["error"] is None and a["max_abs_lateral_displacement_mm"] > 0 and 0 < a["necessary_conicity"] < 2
    assert b["lateral_displacement_w1_mm"] * a["lateral_displacement_w1_mm"] < 0  # right-hand curve


def test_line_plot_of_a_1d_study(tmp_path):
    study = study_from_dict({"name": "line", "analysis": "curving",
                             "axes": {"conicity": [0.1, 0.2, 0.3], "radius": [300.0, 600.0]}})
    res = run_study(study, tmp_path, executor="serial", progress=False)
    assert sorted(p.name for p in res.plot_paths) == ["max_abs_attack_angle_mrad.png",
                                                      "max_abs_lateral_displacement_mm.png"]


# ------------------------------------------------------------------------------------------- CLI

def test_cli_help_documents_the_study_format(capsys):
    with pytest.raises(SystemExit) as e:
        main(["sweep", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for word in ("[axes]", "[set]", "[options]", "start", "stop", "num", "log = true", "critical-speed",
                 "cosim", "--dask", "resume", "fig7-11"):
        assert word in out, word


def test_cli_runs_a_study_file(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text('analysis = "critical-speed"\n[set]\nconicity = 0.2\n[axes]\nke1 = [1e7, 1e8]\n'
                 "[options]\nvmax_kmh = 400\nscan_step_kmh = 40\ntolerance_kmh = 5\n")
    assert main(["sweep", str(f), "--out", str(tmp_path / "o"), "--serial", "--no-progress"]) == 0
    assert "2 cases, 2 computed" in capsys.readouterr().out
    assert len(csv_rows(tmp_path / "o" / "results.csv")) == 3
    assert main(["sweep", "--list"]) == 0
    assert "fig4-14" in capsys.readouterr().out


# ------------------------------------------------------------------------------------------- co-simulation

@pytest.mark.fmi
def test_cosim_sweep_local_pool_and_dask_with_shipped_fmus(fmu_dir, dask_cluster, tmp_path):
    study = study_from_dict({"name": "cosim", "analysis": "cosim", "set": {"k_py": 14e6},
                             "axes": {"controller": ["always-locked", "always-free"]},
                             "options": {"stop_time": 1.0, "start_distance": 180.0}})
    local = run_study(study, tmp_path / "local", executor="local", workers=2, progress=False, plots=False,
                      fmu_dir=fmu_dir)
    rows = read_results(local.csv_path, study)
    assert [r["status"] for r in rows] == ["completed", "completed"] and not local.n_failed
    assert all(r["simulated_time_s"] == pytest.approx(1.0) and r["max_abs_lateral_displacement_mm"] > 0
               for r in rows)
    assert rows[0]["joint_b_changes"] == 0 and rows[1]["joint_b_changes"] > 0  # the free controller unlocks
    # on Dask the FMUs go to the workers as bytes: the task spec names no FMU folder
    res = run_study(study, tmp_path / "dask", executor="dask", dask_address=dask_cluster.scheduler_address,
                    progress=False, plots=False, fmu_dir=fmu_dir)
    # the same table but for the measured real-time factor (wall-clock timing)
    timing = ("real_time_factor",)
    assert ([{k: v for k, v in r.items() if k not in timing} for r in read_results(res.csv_path, study)]
            == [{k: v for k, v in r.items() if k not in timing} for r in rows])
    assert all(r["real_time_factor"] > 0 for r in rows)


def test_worker_crash_costs_only_the_crashing_case(tmp_path, monkeypatch):
    # a case that kills its worker process (as an FMU can) breaks the pool: the suspects are re-run one
    # at a time in a fresh pool, the crashing case is recorded, the others are computed
    mod = tmp_path / "crash_helper.py"
    mod.write_text("import os\nfrom bogie.studies import runners\n\n"
                   "def run_cases(spec, cases, bundle=None):\n"
                   "    if any(c['values']['conicity'] == 0.2 for c in cases):\n"
                   "        os._exit(3)\n"
                   "    return runners.run_cases(spec, cases, bundle)\n")
    monkeypatch.syspath_prepend(str(tmp_path))  # the spawned workers get this sys.path
    import crash_helper

    monkeypatch.setattr(runners, "run_cases", crash_helper.run_cases)
    study = study_from_dict({"name": "crash", "analysis": "critical-speed",
                             "axes": {"conicity": [0.1, 0.2, 0.3, 0.4, 0.15, 0.25]},
                             "options": {"vmax_kmh": 300, "scan_step_kmh": 50, "tolerance_kmh": 5}})
    res = run_study(study, tmp_path / "out", executor="local", workers=2, chunk_size=3, progress=False,
                    plots=False)
    rows = read_results(res.csv_path, study)
    assert (res.n_computed, res.n_failed) == (6, 1)
    bad = [r for r in rows if r["error"]]
    assert [r["conicity"] for r in bad] == [0.2] and "worker process died" in bad[0]["error"]


def test_upload_code_archive_is_importable_on_its_own(small_local, dask_cluster, tmp_path):
    # --upload-code: workers without the project get it as a zip (Client.upload_file). The zip alone must
    # import the analysis code (a separate interpreter, the zip first on sys.path), and a run with the
    # upload gives the same table as the local pool.
    archive = executors.code_archive()
    script = (f"import sys; sys.path.insert(0, {str(archive)!r}); import bogie.analysis.stability, vehicle_fmu.assembly, "
              "bogie.studies.run; print(bogie.studies.run.__file__)")
    res = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().startswith(str(archive)), res.stdout
    study, local = small_local
    up = run_study(study, tmp_path / "dask", executor="dask", dask_address=dask_cluster.scheduler_address,
                   progress=False, plots=False, upload_code=True)
    assert up.csv_path.read_bytes() == local.csv_path.read_bytes()
