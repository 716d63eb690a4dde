"""The one slave kit (bogie_core.slave_kit) in process: vectorised get/set, input rejection, state format.

Issue 7: every slave shares one kit -- the failure latch, input rejection naming the culprit, one state format
(a corrupt serialised state is refused with a message, never raised inside pythonfmu) and get/set of many
variables in one call.
"""
import math
import random
from pathlib import Path

import pytest

pytest.importorskip("pythonfmu")

from bogie_core.contracts import TRACK, VEHICLE  # noqa: E402
from controller_fmu.always_locked_slave import ControllerAlwaysLocked  # noqa: E402
from track_fmu.track_slave import BogieTrack  # noqa: E402
from vehicle_fmu.vehicle_slave import BogieVehicle  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SLAVES = (BogieVehicle, BogieTrack, ControllerAlwaysLocked)


def initialised(cls, **reals):
    s = cls(instance_name="x", resources=str(ROOT))
    s.set_real([s.vr[n] for n in reals], list(reals.values()))
    s.setup_experiment(0.0, None, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


def errors(s):
    return [m.msg for m in s.log_queue if m.status.name == "error"]


@pytest.mark.parametrize("cls", SLAVES)
def test_vectorised_get_equals_the_per_variable_values(cls):
    # one call for many variables in any order returns each variable's own value (pythonfmu's per-variable
    # getters are the reference), and a request naming a variable of another type is refused as pythonfmu does
    s = initialised(cls)
    s.do_step(0.0, 1e-3)
    reals = [k for k, v in s.vars.items() if type(v).__name__ == "Real"]
    random.Random(7).shuffle(reals)
    assert s.get_real(reals) == [float(s.vars[k].getter()) for k in reals]
    assert s.get_real(sorted(reals)[:5]) == [float(s.vars[k].getter()) for k in sorted(reals)[:5]]
    ints = [k for k, v in s.vars.items() if type(v).__name__ == "Integer"]
    assert s.get_integer(ints) == [int(s.vars[k].getter()) for k in ints]
    with pytest.raises(TypeError):
        s.get_real(ints[:1])


def test_vehicle_full_outputs_are_computed_when_read():
    # the lazy refresh: after a step the coordinates and strokes are stale until read, then current
    s = initialised(BogieVehicle)
    s.set_real([s.vr["alignment_w1"]], [0.002])
    for n in range(20):
        assert s.do_step(n * 1e-3, 1e-3)
    y = s.get_real([s.vr["y_w1"], s.vr["stroke_primary_w1"]])
    assert y == [s.sim.outputs()["y_w1"], s.sim.outputs()["stroke_primary_w1"]] and y[0] != 0.0


def test_non_finite_input_is_named_and_refused_until_replaced():
    s = initialised(BogieVehicle)
    names = ["curvature_w1", "alignment_w2", "crosslevel_w3"]
    s.set_real([s.vr[n] for n in names], [1e-4, math.nan, 0.001])
    assert s.value("curvature_w1") == 1e-4 and s.value("alignment_w2") == 0.0   # NaN never stored
    assert s.do_step(0.0, 1e-3) is False
    assert "rejected non-finite value nan for input alignment_w2" in errors(s)[-1]
    assert s.do_step(0.0, 1e-3) is False                                         # still held
    assert "alignment_w2" in errors(s)[-1]
    s.set_real([s.vr["alignment_w2"]], [0.0])
    assert s.do_step(0.0, 1e-3) is True


def test_mistyped_set_call_refuses_one_step():
    s = initialised(BogieTrack)
    s.set_real([s.vr["distance"]], [3.0])            # an output
    assert s.do_step(0.0, 0.01) is False
    assert "fmi2SetReal failed: TypeError" in errors(s)[-1] and "distance" in errors(s)[-1]
    assert s.do_step(0.0, 0.01) is True


@pytest.mark.parametrize("cls", SLAVES)
def test_corrupt_or_foreign_serialised_state_is_refused_with_a_message(cls):
    s = initialised(cls)
    for blob, why in ((b"\x00not json", "not a"), (BogieTrack._fmu_state_to_bytes({"format": "other"}), "not a"),
                      (b'{"format": "%s", "model": "Elsewhere"}' % cls.state_format.encode(), "Elsewhere")):
        state = cls._fmu_state_from_bytes(blob)     # never raises inside pythonfmu
        s._set_fmu_state(state)
        assert "FMU state not restored" in errors(s)[-1] and why in errors(s)[-1]
        assert s.do_step(0.0, 1e-3) is False          # latched
    fresh = initialised(cls)
    fresh.do_step(0.0, 1e-3)
    blob = cls._fmu_state_to_bytes(fresh._get_fmu_state())
    s._set_fmu_state(cls._fmu_state_from_bytes(blob))  # a good state clears the latch
    assert s.failure is None and s.do_step(1e-3, 1e-3) is True and fresh.do_step(1e-3, 1e-3) is True
    reals = [k for k, v in s.vars.items() if type(v).__name__ == "Real"]
    assert s.get_real(reals) == fresh.get_real(reals)   # the restored instance continues bit for bit


def test_contract_order_is_the_value_reference_order():
    for cls, contract in ((BogieVehicle, VEHICLE), (BogieTrack, TRACK)):
        s = cls(instance_name="x", resources=str(ROOT))
        assert [v.name for v in s.vars.values()] == [v.name for v in contract]


@pytest.mark.fmi
def test_many_instantiations_in_one_process(built_fmus, tmp_path):
    # pythonfmu 0.7.0 drops one reference to the slave script's namespace per fmi2Instantiate; the kit's
    # __init_subclass__ keeps one per execution of the class statement. A script defining no method (the no-op
    # benchmark FMU) has nothing else holding its namespace: with the kit's line disabled it segfaulted at the
    # 2nd instantiation (checked). In a subprocess: a crash must not take pytest down.
    import subprocess
    import sys
    import textwrap

    from bogie.cosim.build import build_script_fmu
    from bogie.cosim.fmu_binary import patch_fmu

    noop = patch_fmu(build_script_fmu(ROOT / "benchmarks" / "noop" / "noop_vehicle_slave.py", tmp_path,
                                         [ROOT / "bogie_core"]))  # exits cleanly (issue 8)
    paths = [str(noop), str(built_fmus["BogieTrack"]), str(built_fmus["BogieVehicle"])]
    script = textwrap.dedent(f"""
        import gc
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        for path in {paths!r}:
            md = read_model_description(path)
            d = extract(path)
            for i in range(20):
                s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName=f"i{{i}}")
                s.instantiate(); s.setupExperiment(startTime=0.0)
                s.enterInitializationMode(); s.exitInitializationMode(); s.doStep(0.0, 0.01)
                s.terminate(); s.freeInstance()
                gc.collect()
        print("done")
    """)
    res = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, (res.returncode, res.stderr[-2000:])
    assert res.stdout.strip().endswith("done")
