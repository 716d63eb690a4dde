"""The contact-model choice in the vehicle FMU and the co-simulation (issue 12): the FMU parameters ``contact``,
``friction``, ``contact_overrides``, ``contact_substeps``, the flange / wheel-force outputs, ``bogie run
--contact``, the run summary's flange keys, the plots, the studies' cosim ``contact`` axis and the SSP path.

The physics of the nonlinear contact is tested in tests/test_nonlinear.py; these tests check that the FMU and
the co-simulation carry the choice through, keep the linear path bit-identical and name bad input."""
import json
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

from bogie.cli import main
from bogie.studies import study_from_dict
from bogie.cosim.plots import flange_contact_intervals, read_results
from bogie.cosim.scenarios import (
    default_scenario,
    flange_contact_time,
    parameter_problems,
    run_system,
    standard_system,
    vehicle_summary,
)
from bogie_core.contracts import VEHICLE, by_name, choice_parameters, choice_range, resolve_choice
from bogie_core.errors import ParameterError, SystemDescriptionError, UnknownNameError
from bogie_core.names import WHEELSETS
from vehicle_fmu.contact import CONTACT_PARAMETER_SPECS, ContactParameters
from vehicle_fmu.contact_choice import contact_parameter_problems, contact_setting

ROOT = Path(__file__).resolve().parent.parent
CLEARANCE = 0.005        # m, the presets' flange_clearance (vehicle_fmu/parameters.py)
FLANGE_STIFFNESS = ContactParameters().flange_stiffness  # N/m, 14.6 MN/m (Cooperrider)


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------------------------------------------------ the contract

def test_contact_choice_numbers_like_the_other_choices_and_friction_default_is_the_contact_models():
    v = by_name(VEHICLE)
    assert v["contact"].type == "Integer" and v["contact"].start == 1
    assert v["contact"].choices == ("linear", "nonlinear") and choice_range(v["contact"]) == (1, 2)
    assert choice_range(v["preset_number"]) == (0, len(v["preset_number"].choices))  # unchanged
    assert resolve_choice({}, "contact", VEHICLE) == ("linear", None)
    assert resolve_choice({"contact": 2}, "contact", VEHICLE) == ("nonlinear", None)
    assert choice_parameters("contact", "nonlinear", VEHICLE) == {"contact": 2}
    with pytest.raises(UnknownNameError, match="use one of linear, nonlinear"):
        choice_parameters("contact", "nonlinar", VEHICLE)
    assert v["friction"].start == CONTACT_PARAMETER_SPECS["friction"].default == ContactParameters().friction
    for w in WHEELSETS:  # the outputs of issue 12 with their SI units
        assert (v[f"flange_force_{w}"].unit, v[f"lateral_wheel_force_{w}"].unit, v[f"vertical_wheel_force_{w}"].unit,
                v[f"derailment_quotient_{w}"].unit) == ("N", "N", "N", "1")
        assert v[f"flange_contact_{w}"].type == "Integer" and v[f"flange_contact_{w}"].causality == "output"


def test_bad_contact_parameters_are_all_named():
    # issue 12: a bad contact number or friction is refused with a message naming the parameter, all at once
    assert contact_setting({}) == (None, 1)
    contact, substeps = contact_setting({"contact": 2, "friction": 0.4, "contact_overrides": "flange_stiffness=2e7",
                                         "contact_substeps": 3})
    assert contact == ContactParameters(friction=0.4, flange_stiffness=2e7) and substeps == 3
    problems = contact_parameter_problems({"contact": 3, "friction": -0.1, "contact_substeps": 0,
                                           "contact_overrides": "flange_stifness=1e7;flange_angle=2;friction=0.2"})
    text = "\n".join(problems)
    for part in ("parameter contact: must be an integer 1..2 (1 linear, 2 nonlinear), got 3",
                 "parameter friction: must be a finite number > 0", "parameter contact_substeps: must be an integer",
                 "unknown contact parameter 'flange_stifness' (did you mean flange_stiffness",
                 "friction has a parameter of its own", "flange_angle must be in (0, pi/2)"):
        assert part in text, (part, problems)
    assert len(problems) == 6
    # the co-simulation's up-front check says the same, in the command line's words
    assert parameter_problems({"contact": "nonlinear", "friction": 0.0}, {"friction": "--friction"}) == [
        "--friction: must be a finite number > 0 (the wheel-rail friction coefficient), got 0.0"]
    assert parameter_problems({"contact": "hertz"}) == ["contact must be one of linear, nonlinear, got 'hertz'"]


def test_linear_system_description_is_unchanged_and_nonlinear_carries_the_parameters(tmp_path):
    # contact = linear sets no vehicle parameter: the system (and its SSD) is the one of before the choice
    assert standard_system(tmp_path) == standard_system(tmp_path, contact="linear")
    assert "contact" not in standard_system(tmp_path).component("vehicle").parameters
    p = standard_system(tmp_path, contact="nonlinear", friction=0.4, contact_overrides="flange_stiffness=2e7",
                        contact_substeps=2).component("vehicle").parameters
    assert (p["contact"], p["friction"], p["contact_overrides"], p["contact_substeps"]) == (
        2, 0.4, "flange_stiffness=2e7", 2)
    with pytest.raises(ParameterError, match="contact must be one of linear, nonlinear"):
        standard_system(tmp_path, contact="Nonlinear")
    bad = default_scenario(tmp_path, contact="nonlinear", friction=-1.0)
    with pytest.raises(SystemDescriptionError, match="component 'vehicle': parameter friction: must be a finite"):
        run_system(bad, tmp_path / "never")  # before any FMU is loaded (there are none here)
    assert not (tmp_path / "never").exists()


# ------------------------------------------------------------------------------------ summary and plots

def test_flange_contact_time_is_the_union_of_the_flags_intervals():
    # w1 in contact 1.00-1.50 s, w3 1.20-2.00 s (overlap counted once): 1.00 s; w2 from the start to 0.30 s
    # (its first change is from 1); w4 from 4.0 s to the end 5.0 s
    ch = [{"time_s": 0.3, "variable": "v.flange_contact_w2", "from": 1, "to": 0},
          {"time_s": 1.0, "variable": "v.flange_contact_w1", "from": 0, "to": 1},
          {"time_s": 1.2, "variable": "v.flange_contact_w3", "from": 0, "to": 1},
          {"time_s": 1.5, "variable": "v.flange_contact_w1", "from": 1, "to": 0},
          {"time_s": 2.0, "variable": "v.flange_contact_w3", "from": 1, "to": 0},
          {"time_s": 4.0, "variable": "v.flange_contact_w4", "from": 0, "to": 1}]
    assert flange_contact_time(ch, 0.0, 5.0) == pytest.approx(0.3 + 1.0 + 1.0, abs=1e-12)
    assert flange_contact_time([], 0.0, 5.0) == 0.0
    summary = {"max_abs": {"v.flange_force_w1": 2.5e4, "v.flange_force_w2": 0.0, "v.derailment_quotient_w1": 0.9,
                           "v.derailment_quotient_w2": 1.1, "v.lateral_displacement_w1": 0.006},
               "changes": ch, "start_time_s": 0.0, "simulated_time_s": 5.0}
    out = vehicle_summary(summary, {"v": "vehicle"})
    assert out["flange_contact_time_s"] == pytest.approx(2.3, abs=1e-12)
    assert out["max_flange_force_kN"] == pytest.approx(25.0, rel=1e-15)  # SI inside, kN at the report edge
    assert out["max_derailment_quotient"] == 1.1
    # a vehicle without the contact outputs (an older FMU) gets no flange keys
    assert "flange_contact_time_s" not in vehicle_summary({"max_abs": {"v.lateral_displacement_w1": 0.006}},
                                                          {"v": "vehicle"})


def test_flange_contact_intervals_of_the_plots():
    d = {"time": np.arange(6) * 0.1, "vehicle.distance": 20.0 + np.arange(6),
         "vehicle.flange_contact_w1": np.array([0, 1, 1, 0, 0, 1]),
         "vehicle.flange_contact_w2": np.array([0, 0, 1, 1, 0, 0])}
    assert flange_contact_intervals(d) == [(21.0, 24.0), (25.0, 25.0)]
    assert flange_contact_intervals({"time": np.arange(3.0)}) == []


# ------------------------------------------------------------------------------------ the slave (no FMI host)

def _initialised_vehicle(**parameters):
    pytest.importorskip("pythonfmu")
    from vehicle_fmu.vehicle_slave import BogieVehicle

    s = BogieVehicle(instance_name="x", resources=str(ROOT))
    for name, value in parameters.items():
        s.values[s.vr[name]] = value
    s.setup_experiment(0.0, None, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


@pytest.mark.parametrize("contact", [1, 2])
def test_slave_flange_outputs_follow_the_contact_model(contact):
    # the slave's every-step flange force and flag (F = k_f max(|y| - y_f, 0), vehicle_fmu.contact) equal the
    # simulator's contact_quantities() at every step, and Y, Q, Y/Q are those of the flanging wheel; driven
    # by a 20 mm alignment step (the wheelsets are pushed through the clearance: 1e-9 relative)
    s = _initialised_vehicle(contact=contact, preset_number=6, speed=20.0)
    assert s.failure is None
    seen_contact = False
    for n in range(60):
        for w in WHEELSETS:
            s.values[s.vr[f"alignment_{w}"]] = 0.02 if n >= 5 else 0.0
        assert s.do_step(n * 0.01, 0.01), s.failure
        f = s.sim.contact_quantities()
        force = s.get_real([s.vr[f"flange_force_{w}"] for w in WHEELSETS])
        flags = s.get_integer([s.vr[f"flange_contact_{w}"] for w in WHEELSETS])
        np.testing.assert_allclose(force, f.flange, rtol=1e-9, atol=1e-6)
        assert flags == [int(b) for b in f.flange_contact]
        Y = s.get_real([s.vr[f"lateral_wheel_force_{w}"] for w in WHEELSETS])
        Q = s.get_real([s.vr[f"vertical_wheel_force_{w}"] for w in WHEELSETS])
        q = s.get_real([s.vr[f"derailment_quotient_{w}"] for w in WHEELSETS])
        # the linear contact's closed form (NonlinearVehicleSimulator.wheel_forces) against the general law:
        # rounding only (1e-12 relative)
        np.testing.assert_allclose(Y, np.maximum(f.Y_left, f.Y_right), rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(q, f.derailment_quotient, rtol=1e-12, atol=1e-14)
        assert Q == pytest.approx([f.Q] * 4, rel=1e-15) and f.Q > 4e4  # the static wheel load (~42.9 kN)
        seen_contact |= any(flags)
    assert seen_contact
    if contact == 1:  # the linear model has no flange: the flag says where it is outside its validity
        assert all(x == 0.0 for x in force)


def test_slave_refuses_a_bad_contact_number_naming_it():
    s = _initialised_vehicle(contact=0, friction=-1.0)
    assert s.failure is not None
    assert "parameter contact: must be an integer 1..2" in s.failure and "parameter friction" in s.failure
    assert s.do_step(0.0, 0.01) is False


def test_cli_contact_parameters_need_the_nonlinear_contact(capsys, tmp_path):
    # refused before any FMU is built or anything written (exit status 2, one line naming the options)
    for argv, part in ((("--friction", "0.4"), "--friction: parameter(s) of the nonlinear contact; add --contact "
                                                 "nonlinear"),
                       (("--set", "flange_stiffness=2e7"), "flange_stiffness: parameter(s) of the nonlinear contact"),
                       (("--contact", "nonlinear", "--friction", "0"), "--friction: must be a finite number > 0"),
                       (("--contact", "nonlinear", "--friction", "0.3", "--set", "friction=0.4"),
                        "--friction and --set friction=... both given"),
                       (("--irregularity-lead-in", "-5"), "--irregularity-lead-in must be a finite number >= 0")):
        code, _, err = run_cli(capsys, "run", "--out", str(tmp_path / "out"), "--fmu-dir", str(tmp_path / "fmus"),
                               *argv)
        assert code == 2 and part in err, (argv, err)
    assert not (tmp_path / "out").exists() and not (tmp_path / "fmus").exists()


def test_scenario_options_with_an_ssp_are_refused_not_lost(capsys, tmp_path):
    # an .ssp scenario carries its own parameter values and experiment: --stop-time, --route, --contact,
    # --irregularity-lead-in... would be silently ignored (they were: a 47 s run for --stop-time 3); refused up
    # front by name, exit 2, nothing written (the file need not exist: the check comes first)
    code, _, err = run_cli(capsys, "run", str(tmp_path / "system.ssp"), "--out", str(tmp_path / "out"),
                           "--stop-time", "3", "--route", "turnout", "--contact", "nonlinear",
                           "--irregularity-lead-in", "50")
    assert code == 2
    assert "--contact, --irregularity-lead-in, --route, --stop-time: not applicable to an .ssp scenario" in err
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------------ FMU tier

def _peak_y(d):
    return max(np.abs(d[f"vehicle.lateral_displacement_{w}"]).max() for w in WHEELSETS)


@pytest.mark.fmi
def test_linear_contact_is_bit_identical_to_the_parameter_unset(fmu_dir, tmp_path):
    # issue 12: contact = linear is the thesis's model, bit for bit. The default scenario (first 13 s: the
    # unlock at 9.6 s and its 15.5 mm transient at 12.5 s included) with the parameter unset and with contact = 1 set:
    # every recorded column equal (also checked against the FMUs of main before the choice existed: all 119
    # columns of the whole default run equal)
    a = run_system(default_scenario(fmu_dir, stop_time=13.0), tmp_path / "unset", output_interval=0.01,
                   progress=False)
    b = run_system(default_scenario(fmu_dir, stop_time=13.0, vehicle_extra={"contact": 1}), tmp_path / "set",
                   output_interval=0.01, progress=False)
    assert a.csv_path.read_bytes() == b.csv_path.read_bytes()
    d = read_results(a.csv_path)
    assert _peak_y(d) > 0.015  # the linear model runs beyond its 5 mm clearance (the 15.55 mm)
    assert a.summary["contact"] == "linear" and a.summary["max_flange_force_kN"] == 0.0
    assert a.summary["flange_contact_time_s"] > 0  # ... and the summary says so
    assert a.summary["max_derailment_quotient"] is None  # Y/Q followed only with the nonlinear contact
    assert "nadal_limit" not in a.summary and "max_derailment_quotient_at" not in a.summary
    at = a.summary["max_abs_lateral_displacement_at"]  # the 15.5 mm of the unlock transient, at 12.5 s
    assert at["time_s"] == pytest.approx(d["time"][np.argmax(np.abs(d[at["variable"]]))], abs=1e-9)
    assert 12.0 < at["time_s"] < 13.0


@pytest.mark.fmi
def test_nonlinear_default_scenario_stays_within_the_flange(fmu_dir, tmp_path):
    # issue 12's test on the default scenario: with the nonlinear contact |y| never exceeds the clearance plus
    # the flange force over the flange stiffness (1e-12 m); the linear model reaches 15.5 mm in the first
    # 13 s (previous test), the nonlinear one stays below the clearance (4.6 mm: the conicity rising to
    # 2 lambda at the clearance steers the wheelsets). The summary keys agree with the output columns (rows
    # at every step: the same communication points).
    res = run_system(default_scenario(fmu_dir, stop_time=13.0, contact="nonlinear"), tmp_path / "nl",
                     output_interval=0.01, progress=False)
    s, d = res.summary, read_results(res.csv_path)
    assert s["status"] == "completed" and s["contact"] == "nonlinear"
    for w in WHEELSETS:
        y, force = np.abs(d[f"vehicle.lateral_displacement_{w}"]), d[f"vehicle.flange_force_{w}"]
        assert np.all(y <= CLEARANCE + force / FLANGE_STIFFNESS + 1e-12), w
    assert _peak_y(d) < CLEARANCE
    flags = np.array([d[f"vehicle.flange_contact_{w}"] for w in WHEELSETS])
    assert s["flange_contact_time_s"] == pytest.approx(flags.any(axis=0)[:-1].sum() * 0.01, abs=1e-9)
    assert s["max_flange_force_kN"] == pytest.approx(
        max(d[f"vehicle.flange_force_{w}"].max() for w in WHEELSETS) / 1e3, rel=1e-9, abs=1e-12)
    assert s["max_derailment_quotient"] == pytest.approx(
        max(d[f"vehicle.derailment_quotient_{w}"].max() for w in WHEELSETS), rel=1e-9)
    assert s["max_abs_lateral_displacement_mm"] == pytest.approx(_peak_y(d) * 1e3, rel=1e-9)
    # where and when each maximum was reached: the first row holding that column's peak (rows at every step)
    for key, prefix in (("max_derailment_quotient_at", "derailment_quotient_"),
                        ("max_abs_lateral_displacement_at", "lateral_displacement_")):
        at = s[key]
        column = np.abs(d[at["variable"]])
        assert at["variable"].startswith("vehicle." + prefix)
        assert at["time_s"] == pytest.approx(d["time"][np.argmax(column)], abs=1e-9), key
    # Nadal's limit of the run's contact: flange angle 70 deg, mu = 0.3 -> 1.342 (docs/nonlinear-contact.md)
    assert s["nadal_limit"] == pytest.approx(1.3416, abs=1e-4)


@pytest.mark.fmi
def test_irregularity_lead_in_removes_the_start_transient(fmu_dir, tmp_path):
    # the default scenario starts wheelset 3 4.57 mm off the irregular rails' centre line, where the tread's
    # contact angle gives Y/Q = tan(57 deg) = 1.54 at t = 0 (README, "both contact models side by side"); with a
    # 50 m lead-in of the irregularities every wheelset starts on the track centre (0 m exactly) and the
    # largest Y/Q of the first 13 s comes later and stays below Nadal's limit (1.342)
    res = run_system(default_scenario(fmu_dir, stop_time=13.0, contact="nonlinear", irregularity_lead_in=50.0),
                     tmp_path / "lead", output_interval=0.01, progress=False)
    s, d = res.summary, read_results(res.csv_path)
    assert s["status"] == "completed"
    for w in WHEELSETS:
        assert d[f"vehicle.lateral_displacement_{w}"][0] == 0.0
    assert s["max_derailment_quotient_at"]["time_s"] > 1.0
    assert s["max_derailment_quotient"] < s["nadal_limit"]
    assert _peak_y(d) < CLEARANCE


@pytest.mark.fmi
def test_nonlinear_flange_holds_the_always_locked_vehicle(fmu_dir, tmp_path):
    # a run with flange contact: the always-locked vehicle at conicity 0.1 on the default route (20 s: into
    # the curve). Linear: far beyond the clearance (> 20 mm). Nonlinear: the flange holds it within the
    # clearance plus the flange spring's compression, |y| <= y_f + F / k_f (1e-12 m), and the flange force is
    # nonzero exactly where the flag is set; summary consistent with the columns as above
    kw = dict(stop_time=20.0, controller="always-locked", conicity=0.1)
    lin = read_results(run_system(default_scenario(fmu_dir, vehicle_extra={"divergence_limit": 0.5}, **kw),
                                  tmp_path / "lin", output_interval=0.01, progress=False).csv_path)
    res = run_system(default_scenario(fmu_dir, contact="nonlinear", **kw), tmp_path / "nl", output_interval=0.01,
                     progress=False)
    s, d = res.summary, read_results(res.csv_path)
    assert _peak_y(lin) > 0.02
    for w in WHEELSETS:
        y, force = np.abs(d[f"vehicle.lateral_displacement_{w}"]), d[f"vehicle.flange_force_{w}"]
        flag = d[f"vehicle.flange_contact_{w}"]
        assert np.all(y <= CLEARANCE + force / FLANGE_STIFFNESS + 1e-12), w
        np.testing.assert_array_equal(force > 0, flag == 1)
    assert CLEARANCE < _peak_y(d) < CLEARANCE + 0.003
    flags = np.array([d[f"vehicle.flange_contact_{w}"] for w in WHEELSETS])
    assert s["flange_contact_time_s"] > 1.0
    assert s["flange_contact_time_s"] == pytest.approx(flags.any(axis=0)[:-1].sum() * 0.01, abs=1e-9)
    assert s["max_flange_force_kN"] == pytest.approx(
        max(d[f"vehicle.flange_force_{w}"].max() for w in WHEELSETS) / 1e3, rel=1e-9)
    assert s["max_flange_force_kN"] > 5.0


@pytest.mark.fmi
def test_flange_outputs_zero_on_straight_track_at_small_amplitude(fmu_dir, tmp_path):
    # straight track with FRA class-6 irregularities at a fifth of their size: the wheelsets stay within the
    # clearance, so no flange force and no flag at any step with either contact model
    route = json.dumps({"sections": [{"type": "straight", "length": 300.0}]})
    for contact in ("linear", "nonlinear"):
        res = run_system(default_scenario(fmu_dir, route=route, contact=contact, stop_time=8.0,
                                          track_extra={"irregularity_scale": 0.2}),
                         tmp_path / contact, output_interval=0.01, progress=False)
        d = read_results(res.csv_path)
        assert 1e-4 < _peak_y(d) < CLEARANCE
        for w in WHEELSETS:
            assert not d[f"vehicle.flange_force_{w}"].any() and not d[f"vehicle.flange_contact_{w}"].any()
        assert res.summary["flange_contact_time_s"] == 0.0 and res.summary["max_flange_force_kN"] == 0.0


@pytest.mark.fmi
def test_fmu_refuses_a_bad_contact_number(fmu_dir, tmp_path):
    # past the up-front check (the Master directly): the FMU itself refuses contact = 3, naming the parameter
    from bogie.cosim.master import Master
    from bogie_core.errors import CoSimulationError

    from dataclasses import replace

    system = default_scenario(fmu_dir, stop_time=0.1, vehicle_extra={"contact": 3, "friction": -1.0})
    # the vehicle first in the Jacobi order: its own refusal is the first failure (not the NaN it hands on)
    system = replace(system, components=tuple(sorted(system.components, key=lambda c: c.name != "vehicle")))
    with pytest.raises(CoSimulationError) as exc:
        Master(system, tmp_path / "out", progress=False).run()
    assert "component vehicle" in str(exc.value)
    assert "parameter contact: must be an integer 1..2 (1 linear, 2 nonlinear), got 3" in str(exc.value)
    assert "parameter friction: must be a finite number > 0" in str(exc.value)


@pytest.mark.fmi
def test_model_description_declares_the_contact_choice(built_fmus):
    from xml.etree import ElementTree as ET

    with zipfile.ZipFile(built_fmus["BogieVehicle"]) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    sv = {v.get("name"): v for v in root.iterfind("ModelVariables/ScalarVariable")}
    contact = sv["contact"].find("Integer")
    assert (contact.get("min"), contact.get("max"), contact.get("start")) == ("1", "2", "1")
    assert sv["preset_number"].find("Integer").get("min") == "0"
    assert sv["friction"].find("Real").get("unit") == "1"
    assert sv["flange_force_w1"].get("initial") == "calculated"
    assert sv["flange_force_w1"].find("Real").get("unit") == "N"
    assert sv["flange_contact_w4"].get("variability") == "discrete"


@pytest.mark.fmi
def test_bogie_run_contact_nonlinear_end_to_end(fmu_dir, tmp_path, capsys):
    out = tmp_path / "out"
    code, stdout, err = run_cli(capsys, "run", "--contact", "nonlinear", "--friction", "0.35", "--stop-time", "2",
                                "--out", str(out), "--fmu-dir", str(fmu_dir), "--no-progress", "--json")
    assert code in (None, 0), err
    s = json.loads(stdout)
    assert s["status"] == "completed" and s["contact"] == "nonlinear" and s["simulated_time_s"] == pytest.approx(2.0)
    for key in ("flange_contact_time_s", "max_flange_force_kN", "max_derailment_quotient"):
        assert isinstance(s[key], float), key
    assert (out / "flange.png").is_file() and (out / "wheelsets.png").is_file()
    code, stdout, _ = run_cli(capsys, "run", "--contact", "nonlinear", "--stop-time", "0.5", "--out", str(out),
                              "--overwrite", "--fmu-dir", str(fmu_dir), "--no-progress", "--no-plots")
    assert code in (None, 0) and "nonlinear contact: flange contact" in stdout and "max Y/Q" in stdout
    assert re.search(r"max Y/Q \d+\.\d{3} \(w[1-4] at \d+\.\d\d s\)", stdout)  # which wheelset and when
    # the linear contact has no flange: the time beyond the clearance is reported as outside its validity
    code, stdout, _ = run_cli(capsys, "run", "--stop-time", "0.5", "--out", str(out), "--overwrite", "--fmu-dir",
                              str(fmu_dir), "--no-progress", "--no-plots")
    assert code in (None, 0) and "linear contact: beyond the flange clearance 0.00 s" in stdout
    assert "Y/Q" not in stdout
    assert re.search(r"max \|wheelset lateral displacement\| \d+\.\d\d mm \(w[1-4] at \d+\.\d\d s\)", stdout)


@pytest.mark.fmi
def test_export_ssp_carries_the_contact_parameters(fmu_dir, tmp_path, capsys):
    from bogie.cosim.ssp import read_ssp

    path = tmp_path / "nl.ssp"
    code, _, err = run_cli(capsys, "export-ssp", "--contact", "nonlinear", "--friction", "0.4", "--set",
                           "flange_stiffness=2e7;k_py=5e6", "--out", str(path), "--fmu-dir", str(fmu_dir))
    assert code in (None, 0), err
    system = read_ssp(path, tmp_path / "unpacked")
    p = system.component("vehicle").parameters
    assert (p["contact"], p["friction"], p["contact_overrides"], p["overrides"]) == (
        2, 0.4, "flange_stiffness=2e7", "k_py=5e6")
    # and the exported file runs with the nonlinear contact
    res = run_system(system.__class__(**{**system.__dict__, "stop_time": 0.2}), tmp_path / "run",
                     output_interval=0.01, progress=False)
    assert res.summary["status"] == "completed" and res.summary["contact"] == "nonlinear"


@pytest.mark.fmi
def test_cosim_study_contact_axis(fmu_dir, tmp_path):
    # the studies' contact axis on the co-simulation: each case runs the vehicle FMU with its contact model
    # and gets the summary's flange columns; the linear case equals a study without the axis
    from bogie.studies import run_study
    from bogie.studies.results import read_results as read_table
    from bogie.studies.results import table_columns

    base = {"analysis": "cosim", "set": {"conicity": 0.1, "controller": "always-locked"},
            "options": {"stop_time": 1.0, "start_distance": 380.0}}
    study = study_from_dict({**base, "name": "nl", "axes": {"contact": ["linear", "nonlinear"]}})
    plain = study_from_dict({**base, "name": "plain", "axes": {"seed": [1]}})
    assert {"flange_contact_time_s", "max_flange_force_kN", "max_derailment_quotient"} <= {
        c for c, _ in table_columns(study)}
    rows = read_table(run_study(study, tmp_path / "nl", executor="serial", progress=False, plots=False,
                                fmu_dir=fmu_dir).csv_path, study)
    ref = read_table(run_study(plain, tmp_path / "plain", executor="serial", progress=False, plots=False,
                               fmu_dir=fmu_dir).csv_path, plain)[0]
    lin, nl = rows
    # started centred on the 305 m curve at conicity 0.1, the locked vehicle with the linear contact runs out
    # beyond the FMU's 0.05 m divergence limit (the case fails with the FMU's message, as without the axis);
    # with the nonlinear contact the flange holds it within 10 mm (tests above: |y| <= y_f + F / k_f)
    assert lin["status"] == ref["status"] == "failed" and "unstable vehicle" in lin["error"]
    for key in ("simulated_time_s", "max_abs_lateral_displacement_mm", "max_abs_attack_angle_mrad", "mode_changes"):
        assert lin[key] == ref[key], key
    assert lin["max_abs_lateral_displacement_mm"] > 40.0
    assert lin["max_flange_force_kN"] == 0.0 and lin["flange_contact_time_s"] > 0.1
    assert lin["max_derailment_quotient"] is None  # not followed with the linear contact (vehicle_monitor)
    assert nl["status"] == "completed" and nl["error"] is None
    assert nl["max_flange_force_kN"] > 10.0 and nl["max_abs_lateral_displacement_mm"] < 10.0
    assert nl["flange_contact_time_s"] > 0.5
