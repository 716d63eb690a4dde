"""The two readings of the locked (conventional) forms of Models I and II (issue 11; Li, thesis, Sec. 7.2).

``levers``: the explicit levers held at joint B (the default, what the vehicle FMU does); ``thesis``: the
thesis's conventional vehicle, k_ppsi = b^2 k_w a wheelset and one k_spsi = b^2 k_b = k_ppsi/alpha a bogie.
"""
import json
from pathlib import Path

import numpy as np
import pytest

from bogie.analysis.curving import steady_curving
from bogie.analysis.ride import ride_response
from bogie.analysis.stability import critical_speed, critical_speed_map
from bogie.cli import main
from bogie.studies import expand_cases, run_case, study_from_dict, validate_study
from bogie.units import KMH, to_kmh_rounded
from bogie.verification.validation import (
    FIG_7_15_CONICITIES,
    LOCKED_FORM_CONICITIES,
    TABLE_7_5_6_NOTES,
    THESIS_TABLE_7_5,
    THESIS_TABLE_7_6,
    fig_7_15_alpha_sensitivity,
    locked_form_critical_speeds,
    locked_form_table_rows,
    locked_forms_markdown,
)
from bogie_core.errors import ParameterError
from vehicle_fmu.assembly import LOCKED_FORMS, build_vehicle, locked_yaw_stiffnesses, nullity
from vehicle_fmu.parameters import vehicle_parameters
from vehicle_fmu.topology import DOF_INDEX as I

ROOT = Path(__file__).resolve().parent.parent


# ------------------------------------------------------------------------------- Tables 7.5 / 7.6

def test_tables_7_5_and_7_6_to_half_a_printed_unit():
    # Li, thesis, Tables 7.5 / 7.6 (Eq. 7-2b / 7-3b with ke at its Set 2 value): every entry within half a unit
    # of its printed digit, except the three listed in TABLE_7_5_6_NOTES, which are within one unit (no single
    # ke reproduces Table 7.5's alpha = 70 and 80 entries together: the thesis's rounding, see README).
    rows = locked_form_table_rows()
    assert len(rows) == len(THESIS_TABLE_7_5) + 2 * len(THESIS_TABLE_7_6)
    noted = {f"{name}, {model}, alpha = {alpha:g}" for model, name, alpha in TABLE_7_5_6_NOTES}
    for r in rows:
        if r.quantity in noted:
            assert not r.agrees and abs(r.ours - r.thesis) <= 2 * r.tolerance, r
        else:
            assert r.agrees, r


@pytest.mark.parametrize("preset, alpha", [("model-1-set-2", 20.0), ("model-1-set-2", 80.0),
                                           ("model-2-set-2", 90.0), ("model-2-set-2", 200.0)])
def test_primary_yaw_stiffness_is_the_same_in_both_readings(preset, alpha):
    # Sec. 7.2: k_ppsi = b^2 k_w a wheelset in both readings (the wheelset rods); 1e-12 = rounding.
    p = vehicle_parameters(preset, alpha=alpha)
    lv, th = locked_yaw_stiffnesses(p, "levers"), locked_yaw_stiffnesses(p, "thesis")
    for key in ("k_ppsi_outboard", "k_ppsi_inboard"):
        assert lv[key] == pytest.approx(th[key], rel=1e-12)
        assert th[key] == pytest.approx(p.b ** 2 * p.k_wo, rel=1e-12)


# ------------------------------------------------------------------------------- the two readings

@pytest.mark.parametrize("preset, alpha", [("model-2-set-2", None), ("model-2-set-2", 90.0),
                                           ("model-2-set-2", 200.0), ("model-2-set-1", None)])
def test_model_ii_readings_are_the_same_vehicle(preset, alpha):
    # Issue 11: with one lever a bogie the locked levers and the thesis's conventional form coincide: the
    # elastic and damping matrices (different topologies: lever rods vs yaw springs) agree to 1e-9 of their
    # largest entry, and so do the linkages' yaw stiffnesses.
    p = vehicle_parameters(preset, alpha=alpha)
    lv, th = build_vehicle(p, "locked", "levers"), build_vehicle(p, "locked", "thesis")
    assert lv.n_levers == 2 and th.n_levers == 0
    assert np.abs(lv.E - th.E).max() <= 1e-9 * np.abs(lv.E).max()
    assert np.abs(lv.C - th.C).max() <= 1e-9 * max(np.abs(lv.C).max(), 1.0)
    s_lv, s_th = locked_yaw_stiffnesses(p, "levers"), locked_yaw_stiffnesses(p, "thesis")
    for key in ("k_ppsi_outboard", "k_ppsi_inboard", "k_spsi"):
        assert s_th[key] == pytest.approx(s_lv[key], rel=1e-9)


@pytest.mark.parametrize("alpha", [1.0, 20.0, 30.0, 80.0, 150.0])
def test_model_i_thesis_reading_secondary_yaw_is_k_ppsi_over_alpha(alpha):
    # Sec. 7.2 / issue 11: the thesis's Model I conventional form has k_spsi = k_ppsi/alpha a bogie, exactly
    # (rel 4e-16: two roundings of b^2 k_w / alpha against b^2 (k_w / alpha)); the locked levers have both
    # carbody rods, 2 k_ppsi/alpha.
    p = vehicle_parameters("model-1-set-2", alpha=alpha)
    th, lv = locked_yaw_stiffnesses(p, "thesis"), locked_yaw_stiffnesses(p, "levers")
    assert th["k_spsi"] == pytest.approx(th["k_ppsi_outboard"] / alpha, rel=4e-16, abs=0)
    assert th["k_spsi"] == p.b ** 2 * p.k_bo  # the definition, bit for bit
    assert lv["k_spsi"] == pytest.approx(2 * th["k_ppsi_outboard"] / alpha, rel=1e-12)
    # the carbody sees the same yaw spring from the trailing bogie
    E = build_vehicle(p, "locked", "thesis").group_elastic_matrix("linkage")
    assert -E[I["psi_TR"], I["psi_b"]] == th["k_spsi"]
    assert E[I["psi_b"], I["psi_b"]] == pytest.approx(2 * th["k_spsi"], rel=1e-15)


@pytest.mark.parametrize("preset", ["model-1-set-2", "model-2-set-2"])
def test_thesis_reading_is_a_conventional_vehicle(preset):
    # Li, thesis, Eq. (2-25): the degeneracy P of E is 2 for a conventional vehicle (4 for Models I/II free)
    assert nullity(build_vehicle(vehicle_parameters(preset), "locked", "thesis").E) == 2


def test_thesis_reading_of_model_i_needs_one_carbody_spring():
    # Sec. 7.2 defines one k_b (k_bo = k_bi); two different ones are refused, naming them.
    p = vehicle_parameters("model-1-set-2", {"k_bo": 3e6})
    with pytest.raises(ParameterError, match="k_bo = k_bi"):
        build_vehicle(p, "locked", "thesis")
    build_vehicle(p, "locked", "levers")  # the explicit levers have no such restriction


def test_default_is_the_explicit_levers_and_a_free_joint_ignores_the_form():
    p = vehicle_parameters("model-1-set-2")
    assert np.array_equal(build_vehicle(p, "locked").E, build_vehicle(p, "locked", "levers").E)
    assert build_vehicle(p, "locked").locked_form == "levers"
    free = build_vehicle(p, "free", "thesis")
    assert free.locked_form == "levers" and np.array_equal(free.E, build_vehicle(p, "free").E)
    with pytest.raises(ParameterError, match="locked_form"):
        build_vehicle(p, "locked", "conventional")


def test_analyses_run_on_the_thesis_reading_and_agree_for_model_ii():
    # Model II: steady curving (Eq. 2-19) and ride (Ch. 5) of the two readings agree to 1e-7 relative
    # (the same vehicle up to rounding); Model I: the thesis reading curves differently (softer k_spsi).
    p2 = vehicle_parameters("model-2-set-2")
    c = {f: steady_curving(build_vehicle(p2, "locked", f), 200.0, 0.3) for f in LOCKED_FORMS}
    assert np.allclose(c["thesis"].attack_angle, c["levers"].attack_angle, rtol=1e-7, atol=0)
    assert c["thesis"].lever_names == ()
    r = {f: ride_response(build_vehicle(p2, "locked", f), 200.0 * KMH, 0.1, n_freq=400) for f in LOCKED_FORMS}
    for k in "ABCDE":
        assert r["thesis"].weighted_rms[k] == pytest.approx(r["levers"].weighted_rms[k], rel=1e-7)
    p1 = vehicle_parameters("model-1-set-2")
    c1 = {f: steady_curving(build_vehicle(p1, "locked", f), 200.0, 0.3) for f in LOCKED_FORMS}
    assert not np.allclose(c1["thesis"].attack_angle, c1["levers"].attack_angle, rtol=1e-3)


# ------------------------------------------------------------------------------- critical speeds

def test_locked_form_critical_speeds_model_ii_readings_agree():
    # Issue 11: Model II at alpha = 140 (Table 7.8's form): both readings' critical speeds [m/s] agree within
    # the bisection tolerance (0.1 km/h) at every conicity; Model I at alpha = 30 (Table 7.7's form): the levers
    # reading is faster (its secondary yaw stiffness is twice the thesis's) by 7-12 % (measured 7.7-11.0 %).
    speeds = locked_form_critical_speeds()
    for lv, th in zip(speeds["Model II"]["levers"], speeds["Model II"]["thesis"]):
        assert lv is not None and abs(lv - th) <= 0.1 * KMH
    for lam, lv, th in zip(LOCKED_FORM_CONICITIES, speeds["Model I"]["levers"], speeds["Model I"]["thesis"]):
        if lv is None:  # stable to 540 km/h (lambda = 0.05)
            assert th is not None and th < 540.0 * KMH
            continue
        assert 1.07 <= lv / th <= 1.12, (lam, lv, th)


def test_fig_7_15_alpha_does_not_affect_model_i_in_the_thesis_reading():
    # Li, thesis, Sec. 7.4 (Fig. 7.15): "alpha does not affect the stability of Model I if the relation in
    # Eq. (7-2b) is used". With ke held over alpha = 20..80, the thesis reading's critical speed stays within
    # 2 % at lambda = 0.2 and 0.3 (measured 1.4 %, 1.1 %); the locked levers' moves more than 5 % (6.6 %, 5.6 %).
    sens = fig_7_15_alpha_sensitivity()
    for lam in (0.2, 0.3):
        j = FIG_7_15_CONICITIES.index(lam)
        th, lv = sens["thesis"][j], sens["levers"][j]
        assert (th.max() - th.min()) / th.min() <= 0.02, (lam, th)
        assert (lv.max() - lv.min()) / lv.min() > 0.05, (lam, lv)


def test_critical_speed_map_follows_the_locked_form():
    # a --map of the thesis reading evaluates the thesis reading at every grid point (same as one by one)
    p = vehicle_parameters("model-1-set-2")
    m = critical_speed_map(p, "alpha", [20.0, 60.0], "conicity", [0.2], joint_b="locked", locked_form="thesis")
    for x, v in zip([20.0, 60.0], m.critical_speed[0]):
        one = critical_speed(build_vehicle(vehicle_parameters("model-1-set-2", alpha=x), "locked", "thesis"), 0.2,
                             classify=False).critical_speed
        assert v == one


def test_readme_locked_form_tables_are_current():
    # the README's locked-forms tables are generated: `python -m bogie.verification.validation --locked-forms`
    # (km/h there, the report edge)
    assert locked_forms_markdown().strip() in (ROOT / "README.md").read_text()


# ------------------------------------------------------------------------------- CLI and sweep

def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_locked_form_option(capsys):
    args = ("stability", "--vehicle", "model-1-set-2", "--locked", "--conicity", "0.2", "--json")
    code, out, _ = run_cli(capsys, *args, "--locked-form", "thesis")
    th = json.loads(out)
    code2, out2, _ = run_cli(capsys, *args)
    lv = json.loads(out2)
    assert code == code2 == 0 and "thesis" in th["form"] and "thesis" not in lv["form"]
    direct = {f: critical_speed(build_vehicle(vehicle_parameters("model-1-set-2"), "locked", f), 0.2)
              for f in LOCKED_FORMS}
    assert th["results"][0]["critical_speed_kmh"] == to_kmh_rounded(direct["thesis"].critical_speed)
    assert lv["results"][0]["critical_speed_kmh"] == to_kmh_rounded(direct["levers"].critical_speed)


@pytest.mark.parametrize("argv, culprit", [
    (["stability", "--vehicle", "model-1-set-2", "--locked-form", "thesis"], "--locked-form"),
    (["curving", "--locked", "--locked-form", "thesis", "--set", "k_bo=3e6"], "k_bo"),
])
def test_cli_locked_form_bad_input(capsys, argv, culprit):
    code, _, err = run_cli(capsys, *argv)
    assert code == 2 and culprit in err and err.count("\n") == 1


def test_presets_show_prints_both_forms(capsys):
    code, out, _ = run_cli(capsys, "presets", "--show", "model-1-set-2")
    lines = [line for line in out.splitlines() if "locked form" in line]
    assert code == 0 and len(lines) == 2
    assert "k_spsi 3.24e+06" in lines[0] and "levers" in lines[0]
    assert "k_spsi 1.62e+06" in lines[1] and "thesis" in lines[1]
    code, out, _ = run_cli(capsys, "presets", "--show", "model-2-set-2", "--json")
    forms = json.loads(out)["locked_forms"]
    assert forms["thesis"]["k_spsi"] == pytest.approx(forms["levers"]["k_spsi"], rel=1e-9)


def test_sweep_locked_form_axis(tmp_path):
    study = study_from_dict({"analysis": "critical-speed", "preset": "model-1-set-2", "joint_b": "locked",
                                   "set": {"conicity": 0.2}, "axes": {"locked_form": ["levers", "thesis"]}})
    spec = study.spec()
    rows = {c["values"]["locked_form"]: run_case(spec, c) for c in expand_cases(study)}
    p = vehicle_parameters("model-1-set-2")
    for form, row in rows.items():
        assert row["error"] is None
        assert row["critical_speed_kmh"] == to_kmh_rounded(critical_speed(build_vehicle(p, "locked", form), 0.2,
                                                                          classify=False).critical_speed)
    assert rows["levers"]["critical_speed_kmh"] > rows["thesis"]["critical_speed_kmh"]


@pytest.mark.parametrize("data, message", [
    ({"analysis": "critical-speed", "axes": {"locked_form": ["levers", "thesis"]}}, "needs joint_b = locked"),
    ({"analysis": "critical-speed", "joint_b": "locked", "axes": {"locked_form": ["lever"]}}, "locked_form must be"),
    ({"analysis": "critical-speed", "joint_b": "locked", "set": {"locked_form": "thesis"},
      "axes": {"conicity": [0.1]}}, "axis only"),
    ({"analysis": "cosim", "axes": {"locked_form": ["thesis"]}}, "does not apply"),
])
def test_sweep_locked_form_refused(data, message):
    problems = validate_study(data)
    assert any(message in p for p in problems), problems
