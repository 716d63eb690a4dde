"""The scenario layer (bogie.cosim.scenarios) without FMI tools: the track takes the vehicle's geometry.

Issue 7: the track FMU has its own ``a`` and ``l0``; the scenario layer must pass it the vehicle's (after the
overrides), and a system whose track disagrees with its vehicle is refused with an error naming the parameter.
"""
import numpy as np
import pytest

from bogie.cosim.scenarios import geometry_problems, standard_system, vehicle_summary
from bogie.units import KMH
from bogie.verification.monolithic import simulate_monolithic
from bogie_core.errors import ParameterError, SystemDescriptionError


def test_track_gets_the_vehicle_geometry_after_the_overrides(tmp_path):
    system = standard_system(tmp_path, overrides="a=1.3;l0=9.1", stop_time=1.0)
    track = system.component("track").parameters
    assert (track["a"], track["l0"]) == (1.3, 9.1)
    assert standard_system(tmp_path, stop_time=1.0).component("track").parameters["a"] == 1.25  # model-2-set-2


def test_a_track_with_another_geometry_is_refused_by_name(tmp_path):
    with pytest.raises(SystemDescriptionError) as err:
        standard_system(tmp_path, overrides="a=1.3", track_extra={"a": 1.25}, stop_time=1.0)
    assert "track parameter a = 1.25 m differs from a = 1.3 m of vehicle 'vehicle'" in str(err.value)
    assert len(err.value.problems) == 1


def test_monolithic_reference_gives_the_track_the_vehicle_geometry():
    # Issue 7: the monolithic reference (what the co-simulation is checked against) takes the track's a and l0
    # from the vehicle, as standard_system does: a vehicle with l0 = 7 m on the thesis transition (entering it
    # at 80 m, 2 s at 80 km/h) moves exactly as with the track given l0 = 7 m explicitly (before, the track kept
    # its own 8.75 m and the wheelsets met the curve at the wrong places); a track with another l0 is refused.
    track = {"route": "thesis-transition", "irregularities": "none", "start_distance": 80.0}
    times = np.linspace(0.0, 2.0, 201)
    got = simulate_monolithic("model-2-set-2", "l0=7.0", 80.0 * KMH, 0.2, "free", track, times)
    want = simulate_monolithic("model-2-set-2", "l0=7.0", 80.0 * KMH, 0.2, "free", {**track, "l0": 7.0}, times)
    assert np.abs(want.lateral_displacement).max() > 1e-3  # the wheelsets do move on the transition (mm)
    assert np.array_equal(got.lateral_displacement, want.lateral_displacement)
    with pytest.raises(ParameterError, match="track parameter l0 = 8.75 m differs from the vehicle's l0 = 7.0 m"):
        simulate_monolithic("model-2-set-2", "l0=7.0", 80.0 * KMH, 0.2, "free", {**track, "l0": 8.75}, times)


def test_geometry_check_follows_the_interfaces_not_the_names(tmp_path):
    from dataclasses import replace

    system = standard_system(tmp_path, stop_time=1.0)
    renamed = {"track": "rails", "vehicle": "coach", "controller": "brain"}
    comps = tuple(replace(c, name=renamed[c.name], parameters={**c.parameters, "l0": 8.0}
                          if c.name == "track" else c.parameters) for c in system.components)
    conns = [(renamed[c.start_component], c.start_variable, renamed[c.end_component], c.end_variable)
             for c in system.connections]
    bad = replace(system, components=comps, connections=conns, order=None)
    problems = geometry_problems(bad)   # interfaces declared on the components
    assert len(problems) == 1 and "component 'rails': track parameter l0 = 8.0 m" in problems[0]


def test_vehicle_summary_in_mm_and_mrad_by_interface():
    # the master reports SI maxima and integer changes by variable name; the scenario layer converts and sorts
    summary = {"max_abs": {"coach.lateral_displacement_w1": 0.004, "coach.lateral_displacement_w3": 0.006,
                           "coach.attack_angle_w2": 0.0021, "rails.curvature_w1": 0.5},
               "changes": [{"time_s": 1.0, "variable": "brain.mode_TL", "from": 0, "to": 1},
                           {"time_s": 1.2, "variable": "coach.jointB_state_L1", "from": 2, "to": 0}]}
    out = vehicle_summary(summary, {"coach": "vehicle", "brain": "controller", "rails": "track"})
    assert out["max_abs_lateral_displacement_mm"] == pytest.approx(6.0, rel=1e-15)
    assert out["max_abs_attack_angle_mrad"] == pytest.approx(2.1, rel=1e-15)
    assert [c["variable"] for c in out["mode_changes"]] == ["brain.mode_TL"]
    assert [c["variable"] for c in out["joint_b_changes"]] == ["coach.jointB_state_L1"]


@pytest.mark.fmi
def test_run_with_set_a_has_matched_geometry_and_a_mismatched_ssp_is_refused(fmu_dir, tmp_path, capsys):
    # Issue 7: `bogie run --set a=...` ran with the track's own a = 1.25 m. Now the exported system carries the
    # vehicle's a to the track, and an SSP whose track disagrees with its vehicle is refused naming the parameter
    # (exit status 2, nothing run).
    import zipfile

    from bogie.cli import main
    from bogie.cosim.ssp import SSD_FILE, read_ssp

    ssp = tmp_path / "a.ssp"
    assert main(["export-ssp", "--fmu-dir", str(fmu_dir), "--set", "a=1.3", "--stop-time", "0.2",
                 "--out", str(ssp)]) in (0, None)
    assert read_ssp(ssp, tmp_path / "x").component("track").parameters["a"] == 1.3
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.namelist():
            data = zin.read(item)
            if item == SSD_FILE:
                data = data.replace(b'name="a"><ssv:Real value="1.3"/>', b'name="a"><ssv:Real value="1.25"/>')
            zout.writestr(item, data)
    capsys.readouterr()
    assert main(["run", str(bad), "--out", str(tmp_path / "out"), "--no-progress", "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert "track parameter a = 1.25 m differs from a = 1.3 m of vehicle 'vehicle'" in err
    assert not (tmp_path / "out" / "results.csv").exists()
