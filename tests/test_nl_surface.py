"""The user-facing surface of the contact-model choice in the analyses (issue 12): the contact parameters'
specification, ``--contact`` on curving / transition / stability, the studies' ``contact`` choice and the
turnout route. The physics is tested in tests/test_nonlinear.py; these tests check that the surface passes
the choice through unchanged, keeps the linear path bit-identical and names bad input."""
import json
import math

import numpy as np
import pytest

from bogie.cli import main
from bogie.studies import expand_cases, run_case, study_from_dict, validate_study
from bogie.studies.results import table_columns
from bogie_core.errors import ParameterError
from track_fmu.routes import TURNOUT_RADIUS, get_route, route_from_dict, route_to_dict
from track_fmu.track_model import TrackModel, body_offsets
from vehicle_fmu.contact import CONTACT_PARAMETER_SPECS, ContactParameters, contact_parameters


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------------------------------------------------ contact parameters

def test_contact_specification_matches_the_dataclass_and_lists_every_problem():
    # one specification: every field of ContactParameters has a spec with a unit and a source, same default
    assert set(CONTACT_PARAMETER_SPECS) == set(ContactParameters.__dataclass_fields__)
    for name, spec in CONTACT_PARAMETER_SPECS.items():
        assert spec.unit and spec.source and spec.description
        assert float(getattr(ContactParameters(), name)) == spec.default
    assert contact_parameters({"friction": 0.4, "contact_angle_term": 0}) == ContactParameters(
        friction=0.4, contact_angle_term=False)
    with pytest.raises(ParameterError) as exc:
        contact_parameters({"fricton": 0.4, "flange_stiffness": -1.0, "flange_angle": 2.0, "contact_angle_term": 3})
    text = "\n".join(exc.value.problems)
    assert len(exc.value.problems) == 4
    for part in ("unknown contact parameter 'fricton' (did you mean friction?)", "flange_stiffness must be > 0",
                 "flange_angle must be in (0, pi/2)", "contact_angle_term must be 1 or 0"):
        assert part in text, part


# ------------------------------------------------------------------------------------ command line

@pytest.mark.parametrize("argv", [
    ("curving", "--vehicle", "conventional", "--radius", "150", "300", "--conicity", "0.1"),
    ("curving", "--vehicle", "model-1-set-2", "--radius", "200", "--conicity", "0.3", "--json"),
    ("transition", "--vehicle", "model-1-set-2", "--conicity", "0.1", "--json"),
    ("stability", "--vehicle", "conventional", "--conicity", "0.1", "0.2", "--scan-step-kmh", "40",
     "--tolerance-kmh", "5"),
])
def test_contact_linear_output_equals_the_output_without_the_flag(capsys, argv):
    # issue 12: "linear is the thesis's model and stays bit-identical to today" -- exact equality of the text
    code_a, out_a, _ = run_cli(capsys, *argv)
    code_b, out_b, _ = run_cli(capsys, *argv, "--contact", "linear")
    assert code_a == code_b == 0 and out_a == out_b and out_a


def test_nonlinear_curving_r150_conventional_flanges(capsys):
    # issue 12 / docs/nonlinear-contact.md: at R = 150 m, lambda = 0.1 the conventional vehicle's leading wheelset
    # runs on its flange (the tread's pure-rolling radius within the 5 mm clearance is 278 m > 150 m), the linear
    # model leaves it ~100 mm out. Its displacement is bounded by the clearance plus the flange force over the
    # flange stiffness (14.6 MN/m), to 1e-6 mm; Y/Q stays below Nadal's limit 1.342 (gamma = 70 deg, mu = 0.3).
    code, out, _ = run_cli(capsys, "curving", "--vehicle", "conventional", "--radius", "150", "--conicity", "0.1",
                           "--contact", "nonlinear", "--json")
    assert code == 0
    d = json.loads(out)
    nl = d["nonlinear"]
    assert d["contact"] == "nonlinear" and d["lateral_displacement_mm"] == nl["linear_lateral_displacement_mm"]
    assert nl["flange_contact"][0] and nl["flange_force_kN"][0] > 1.0
    y1 = abs(nl["lateral_displacement_mm"][0])
    assert 5.0 < y1 <= 5.0 + nl["flange_force_kN"][0] * 1e3 / 14.6e6 * 1e3 + 1e-6
    assert abs(d["lateral_displacement_mm"][0]) > 50.0
    assert nl["nadal_limit"] == pytest.approx((math.tan(math.radians(70)) - 0.3) / (1 + 0.3 * math.tan(math.radians(70))),
                                              rel=1e-12)
    assert 0 < nl["max_derailment_quotient"] < nl["nadal_limit"]
    # --friction reaches the analysis: the Nadal limit at mu = 0.4
    code, out, _ = run_cli(capsys, "curving", "--vehicle", "conventional", "--radius", "150", "--conicity", "0.1",
                           "--contact", "nonlinear", "--friction", "0.4", "--json")
    t = math.tan(math.radians(70))
    assert json.loads(out)["nonlinear"]["nadal_limit"] == pytest.approx((t - 0.4) / (1 + 0.4 * t), rel=1e-12)


def test_nonlinear_stability_coarse_reports_both_critical_speeds(capsys, tmp_path):
    # coarse settings (20 km/h steps, 10 km/h bracket): the conventional vehicle's bifurcation at lambda = 0.1
    # is supercritical (docs/nonlinear-contact.md), so its nonlinear critical speed is the linear one exactly
    plot = tmp_path / "bif.png"
    code, out, _ = run_cli(capsys, "stability", "--vehicle", "conventional", "--conicity", "0.1", "--contact",
                           "nonlinear", "--speed-step-kmh", "20", "--nonlinear-tolerance-kmh", "10", "--json",
                           "--plot", str(plot))
    assert code == 0 and plot.stat().st_size > 0
    d = json.loads(out)
    lin, nl = d["results"][0], d["nonlinear"][0]
    assert nl["linear_critical_speed_kmh"] == lin["critical_speed_kmh"]
    assert nl["bifurcation"] in ("supercritical", "subcritical")
    assert nl["nonlinear_critical_speed_kmh"] <= lin["critical_speed_kmh"]
    assert len(nl["branch"]["speed_kmh"]) == len(nl["branch"]["amplitude_mm"]) >= 1


@pytest.mark.parametrize("argv, culprit", [
    (("curving", "--set", "friction=0.4"), "friction: contact parameter(s) of the nonlinear contact; add --contact "
                                           "nonlinear"),
    (("curving", "--contact", "nonlinear", "--set", "flange_stiffness=-1", "--set", "flange_angle=2"),
     "flange_stiffness must be > 0 [N/m], got -1.0; contact parameter flange_angle must be in (0, pi/2)"),
    (("curving", "--contact", "nonlinear", "--radius", "-300"), "--radius -300"),
    (("curving", "--contact", "nonlinear", "--friction", "0.4", "--set", "friction=0.3"), "--friction and --set"),
    (("curving", "--contact", "nonlinear", "--set", "friction=abc"), "malformed --set 'friction=abc'"),
    (("ride", "--set", "friction=0.4"), "bogie ride has no --contact"),
    (("stability", "--contact", "nonlinear", "--map", "ke1", "1e6", "1e9", "3", "ke2", "1e6", "1e9", "3"),
     "--map is a linear analysis"),
])
def test_bad_contact_input_is_one_named_error_line(capsys, argv, culprit):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and culprit in err, err


def test_bad_contact_choice_is_refused_by_argparse(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["curving", "--contact", "nonlinar"])
    assert exc.value.code == 2
    assert "--contact: invalid choice: 'nonlinar'" in capsys.readouterr().err


# ------------------------------------------------------------------------------------ studies

def test_contact_axis_runs_both_models_and_other_ids_are_unchanged():
    # the ids of studies without the choice, computed on the code before it existed (branch merge-nl, d62c665)
    curve = study_from_dict({"analysis": "curving", "axes": {"radius": [150.0, 300.0]}, "set": {"conicity": 0.1}})
    speed = study_from_dict({"analysis": "critical-speed", "axes": {"conicity": [0.1, 0.2]}})
    assert [c["case_id"] for c in expand_cases(curve)] == ["d7371414c6dc", "5174340b3ce3"]
    assert [c["case_id"] for c in expand_cases(speed)] == ["25beb8a0ca7f", "1152ab7b489e"]
    assert "max_flange_force_kN" not in [c for c, _ in table_columns(curve)]
    study = study_from_dict({"analysis": "curving", "preset": "conventional",
                             "set": {"radius": 150.0, "conicity": 0.1}, "axes": {"contact": ["linear", "nonlinear"]}})
    lin, nl = [run_case(study.spec(), c) for c in expand_cases(study)]
    assert lin["error"] is None and nl["error"] is None
    # the linear case equals a study without the choice bit for bit; the nonlinear one flanges within the
    # clearance plus the flange spring's compression (docs/nonlinear-contact.md: 20.3 kN, -6.39 mm)
    plain = study_from_dict({"analysis": "curving", "preset": "conventional", "set": {"conicity": 0.1},
                             "axes": {"radius": [150.0]}})
    ref = run_case(plain.spec(), expand_cases(plain)[0])
    assert {k: v for k, v in lin.items() if k != "case_id"} == {k: v for k, v in ref.items() if k != "case_id"}
    assert abs(lin["lateral_displacement_w1_mm"]) > 50 and nl["flange_contact"]
    assert nl["max_flange_force_kN"] == pytest.approx(20.3, abs=0.05)
    assert nl["lateral_displacement_w1_mm"] == pytest.approx(-6.39, abs=0.005)
    assert "max_flange_force_kN" in [c for c, _ in table_columns(study)]


@pytest.mark.parametrize("spec, message", [
    ({"analysis": "cosim", "axes": {"contact": ["linear", "non-linear"]}},
     "axis contact: contact must be one of linear, nonlinear, got 'non-linear'"),
    ({"analysis": "ride", "set": {"contact": "nonlinear"}, "axes": {"speed_kmh": [100.0]}},
     "set contact: the contact model is a choice of the critical-speed, curving and cosim analyses, not of ride"),
    ({"analysis": "curving", "axes": {"contact": ["linear", "nonlinar"]}},
     "axis contact: contact must be one of linear, nonlinear, got 'nonlinar'"),
])
def test_contact_choice_refused_by_name(spec, message):
    problems = validate_study(spec)
    assert any(message in p for p in problems), problems


# ------------------------------------------------------------------------------------ turnout route

def test_turnout_route_geometry_and_track_model_outputs():
    # EW 60-190-1:9: straight, then R = 190 m without a transition through the crossing angle atan(1/9), straight
    route = get_route("turnout")
    entry, exit_ = route.starts[1], route.starts[2]
    assert entry == 100.0 and exit_ - entry == pytest.approx(190.0 * math.atan(1 / 9), rel=1e-12)
    k = np.asarray(route.curvature(np.array([entry - 1e-6, entry + 1e-6, exit_ - 1e-6, exit_ + 1e-6])))
    np.testing.assert_array_equal(k, [0.0, 1 / TURNOUT_RADIUS, 1 / TURNOUT_RADIUS, 0.0])  # the step at the entry
    assert float(route.heading(route.length)) == pytest.approx(math.atan(1 / 9), rel=1e-12)
    assert float(route.cant(entry + 10.0)) == 0.0
    assert route_from_dict(json.loads(json.dumps(route_to_dict(route)))).sections == route.sections
    # the track model at 40 km/h: every output finite along the route; the leading wheelset's curvature steps
    # from 0 to 1/190 within 0.1 m of the entry (FrameTable grid 0.05 m; 1e-12 1/m) and its frame yaws by
    # (distance past the entry)/R (0.1 m past it: 0.1/190 rad, 1e-9 rad)
    v, s0 = 40 / 3.6, 20.0
    m = TrackModel({"route": "turnout", "irregularities": "none", "speed": v, "start_distance": s0})
    x1 = body_offsets(8.75, 1.25)["w1"]
    for t in np.linspace(0.0, (route.length - s0 - 2 * x1) / v, 120):
        assert all(np.isfinite(val) for val in m.outputs(t).values() if isinstance(val, float))
    before, after = m.outputs((entry - 0.1 - x1 - s0) / v), m.outputs((entry + 0.1 - x1 - s0) / v)
    assert before["curvature_w1"] == pytest.approx(0.0, abs=1e-12)
    assert after["curvature_w1"] == pytest.approx(1 / TURNOUT_RADIUS, abs=1e-12)
    assert after["frame_yaw_w1"] == pytest.approx(0.1 / TURNOUT_RADIUS, abs=1e-9)
