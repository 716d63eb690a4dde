"""The `bogie` command line: JSON shapes and one-line errors with exit status 2 (issue 2, 3)."""
import json

import pytest

from bogie.cli import main
from bogie.studies import read_results, run_study, study_from_dict


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_curving_json_keys(capsys):
    code, out, _ = run_cli(capsys, "curving", "--vehicle", "model-1-set-2", "--radius", "200", "--cant-deficiency",
                           "0", "--conicity", "0.324", "--json")
    d = json.loads(out)
    assert code == 0
    assert len(d["lateral_displacement_mm"]) == 4 and len(d["attack_angle_mrad"]) == 4
    # Appendix A Eq. (13) / Li, thesis Eq. (2-16): 0.324 puts the pure rolling line at the 5 mm clearance
    assert d["lateral_displacement_mm"][0] == pytest.approx(-5.0, rel=1e-9)
    assert d["necessary_conicity"]["200"] == pytest.approx(0.324, abs=1e-5)


def test_stability_json_shape(capsys):
    code, out, _ = run_cli(capsys, "stability", "--vehicle", "model-1-set-2", "--conicity", "0.05", "0.1", "0.15",
                           "--json")
    d = json.loads(out)
    assert code == 0 and [r["conicity"] for r in d["results"]] == [0.05, 0.1, 0.15]
    for r in d["results"]:
        assert {"conicity", "critical_speed_kmh", "instability"} <= set(r)
    assert d["minimum_conicities"]["xi"] == pytest.approx(0.092, abs=1e-3)  # Sec. 4.4.2


def test_stability_null_when_stable_to_the_scan_limit(capsys):
    code, out, _ = run_cli(capsys, "stability", "--vehicle", "model-2-set-2", "--locked", "--conicity", "0.05",
                           "--vmax-kmh", "200", "--json")
    assert code == 0 and json.loads(out)["results"][0]["critical_speed_kmh"] is None


def test_ride_json_keys(capsys):
    code, out, _ = run_cli(capsys, "ride", "--vehicle", "model-2-set-2", "--speed-kmh", "200", "--conicity", "0.1",
                           "--json")
    d = json.loads(out)
    assert code == 0
    assert set(d["weighted_rms_mg"]) == set("ABCDE")
    assert set(d["stroke_rms_mm"]) == {"PS1", "PS4", "SS_leading", "SS_trailing"}


def test_presets_show_units_and_sources(capsys):
    code, out, _ = run_cli(capsys, "presets", "--show", "model-2-set-2")
    assert code == 0 and "k_boi" in out and "N/m" in out and "Table 3.4" in out


@pytest.mark.parametrize("argv, culprit", [
    (["stability", "--vehicle", "model-9"], "model-9"),
    (["curving", "--set", "m_w=-1"], "m_w"),
    (["curving", "--set", "k_py=-5", "--set", "I_wz=-1"], "I_wz"),
    (["curving", "--set", "k_pyy=1"], "k_pyy"),
    (["curving", "--set", "k_py"], "k_py"),
    (["ride", "--set", "f22=abc"], "abc"),
    (["stability", "--vehicle", "conventional", "--locked"], "--locked"),
    (["stability", "--map", "k_nope", "1", "2", "3", "k_py", "1", "2", "3"], "k_nope"),
    (["run", "no-such.ssp"], "no-such.ssp"),
])
def test_bad_input_one_line_exit_2(capsys, argv, culprit):
    code, _, err = run_cli(capsys, *argv)
    assert code == 2
    assert culprit in err and "Traceback" not in err
    assert err.count("\n") == 1  # one line


@pytest.mark.parametrize("argv", [["curving", "--conicity", "0"], ["ride", "--speed-kmh", "-10"],
                                  ["curving", "--radius", "nan"]])
def test_argument_errors_exit_2(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "must be" in capsys.readouterr().err


def test_malformed_ssp_is_refused(capsys, tmp_path):
    bad = tmp_path / "bad.ssp"
    bad.write_bytes(b"this is not a zip archive")
    code, _, err = run_cli(capsys, "run", str(bad))
    assert code == 2 and "bad.ssp" in err


# ------------------------------------------------------------------ derived parameters and --map axes (issue 7)

@pytest.mark.parametrize("name, value", [("ke1", 5e7), ("ke", 5e7), ("alpha", 30.0), ("k_ppsi_locked", 48.6e6)])
def test_set_accepts_every_derived_parameter_like_the_sweep(capsys, tmp_path, name, value):
    # issue 7: `--set ke1=...` was refused although `presets --show` lists ke1; --set, --map and bogie sweep
    # accept the same names (vehicle_fmu.parameters.DERIVED_PARAMETERS) and give the same vehicle
    code, out, err = run_cli(capsys, "stability", "--vehicle", "model-1-set-2", "--set", f"{name}={value}",
                             "--conicity", "0.1", "--vmax-kmh", "400", "--json")
    assert code == 0, err
    cli_speed = json.loads(out)["results"][0]["critical_speed_kmh"]

    study = study_from_dict({"name": "one", "analysis": "critical-speed", "set": {"conicity": 0.1},
                             "axes": {name: [value]}, "options": {"vmax_kmh": 400}})
    res = run_study(study, tmp_path / "o", executor="serial", progress=False, plots=False)
    assert read_results(res.csv_path, study)[0]["critical_speed_kmh"] == cli_speed  # the same code path: equal


def test_map_accepts_a_derived_parameter_and_an_explicit_spacing(capsys):
    code, out, err = run_cli(capsys, "stability", "--vehicle", "model-1-set-2", "--conicity", "0.1", "--map", "ke",
                             "1e6", "1e9", "3", "k_py", "1e6", "201e6", "3", "--map-spacing", "linear",
                             "--vmax-kmh", "300", "--scan-step-kmh", "50", "--tolerance-kmh", "5", "--workers", "1",
                             "--json")
    assert code == 0, err
    m = json.loads(out)["map"]
    # linear as asked, though the ranges span more than 50x (the old parser switched to log by itself)
    assert m["x"] == pytest.approx([1e6, 500.5e6, 1e9]) and m["y"] == pytest.approx([1e6, 101e6, 201e6])
    code, out, _ = run_cli(capsys, "stability", "--vehicle", "model-1-set-2", "--conicity", "0.1", "--map", "ke",
                           "1e6", "1e9", "3", "k_py", "1e6", "201e6", "3", "--vmax-kmh", "300", "--scan-step-kmh",
                           "50", "--tolerance-kmh", "5", "--workers", "1", "--json")
    assert json.loads(out)["map"]["x"] == pytest.approx([1e6, 3.16227766e7, 1e9])  # auto: log above a 50x span
