"""Tests of bogie.cosim.ssp (system description <-> SSP 1.0) and bogie.verification.ecos_runner.

Uses the real track FMU (BogieTrack) and a tiny probe FMU built here (inputs and
outputs of every type, so that connections of each type can be written). The
Ecos test runs two track instances with different parameters in Ecos and
compares them with fmpy-driven runs of the same FMU (1e-12).
"""
import math
import os
import shutil
import sys
import tempfile
import textwrap
import zipfile
from dataclasses import replace
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from bogie_core.errors import SystemDescriptionError  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # bogie_core.contracts is not in the (older) editable install
    sys.path.insert(0, str(ROOT))

from bogie.cosim.ssp import (  # noqa: E402
    OSP_NS,
    PSB_NS,
    SSC_NS,
    SSD_FILE,
    SSD_NS,
    SSV_NS,
    Component,
    Connection,
    SystemDescription,
    read_ssp,
    write_ssp,
)
from bogie_core.contracts import TRACK  # noqa: E402

TRACK_OUTPUTS = [v.name for v in TRACK if v.causality == "output"]
TRACK_TYPES = {v.name: v.type for v in TRACK}

PROBE_SCRIPT = textwrap.dedent('''
    from pythonfmu import Fmi2Slave, Fmi2Causality, Fmi2Variability, Fmi2Initial, Real, Integer, Boolean, String

    C, V, I = Fmi2Causality, Fmi2Variability, Fmi2Initial


    class SspProbe(Fmi2Slave):
        """Test FMU: one input and one output of each type, parameters of each type."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.u, self.k_in, self.b_in = 0.0, 0, False
            self.gain, self.n, self.flag, self.label = 2.0, 1, False, "probe"
            self.y, self.k_out, self.b_out = 0.0, 0, False
            self.register_variable(Real("u", causality=C.input))
            self.register_variable(Integer("k_in", causality=C.input, variability=V.discrete))
            self.register_variable(Boolean("b_in", causality=C.input, variability=V.discrete))
            self.register_variable(Real("gain", causality=C.parameter, variability=V.fixed))
            self.register_variable(Integer("n", causality=C.parameter, variability=V.fixed))
            self.register_variable(Boolean("flag", causality=C.parameter, variability=V.fixed))
            self.register_variable(String("label", causality=C.parameter, variability=V.fixed))
            self.register_variable(Real("y", causality=C.output, initial=I.exact))
            self.register_variable(Integer("k_out", causality=C.output, variability=V.discrete, initial=I.exact))
            self.register_variable(Boolean("b_out", causality=C.output, variability=V.discrete, initial=I.exact))

        def do_step(self, t, h):
            self.y, self.k_out, self.b_out = self.gain * self.u, self.k_in + self.n, self.b_in != self.flag
            return True
''')


@pytest.fixture(scope="session")
def fmus(tmp_path_factory, built_fmus):
    from bogie.cosim.build import build_script_fmu

    d = tmp_path_factory.mktemp("ssp_fmus")
    track = built_fmus["BogieTrack"]
    src = d / "src"
    src.mkdir()
    (src / "ssp_probe_slave.py").write_text(PROBE_SCRIPT)   # unique module name (one interpreter, G1)
    probe = build_script_fmu(src / "ssp_probe_slave.py", d, [])
    return {"track": Path(track), "probe": Path(probe)}


def demo_system(fmus, **kw):
    comps = [
        Component("trackA", fmus["track"], {"route": "default", "seed": 3, "speed": 30.0}),
        Component("trackB", fmus["track"], {"route": '{"sections": [{"type": "straight", "length": 50}]}',
                                            "irregularities": "none", "speed": 12.5, "start_distance": 0.0}),
        Component("probe1", fmus["probe"], {"gain": 0.5, "n": 7, "flag": True, "label": 'a <"label"> & more\nline'}),
        Component("probe2", fmus["probe"], {}),
    ]
    conns = [Connection("trackA", "distance", "probe1", "u"),
             ("probe1", "y", "probe2", "u"),                      # a plain 4-tuple is accepted too
             Connection("probe1", "k_out", "probe2", "k_in"),
             Connection("probe1", "b_out", "probe2", "b_in")]
    args = dict(name="Demo", components=comps, connections=conns, step_size=0.005, stop_time=12.5,
                start_time=0.5, algorithm="gauss-seidel", order=("trackA", "probe1", "trackB", "probe2"))
    args.update(kw)
    return SystemDescription(**args)


def extracted(system, extract_dir):
    """The description as read_ssp returns it: FMUs at <extract_dir>/resources/<file>."""
    return replace(system, components=tuple(
        replace(c, fmu_path=str(Path(extract_dir).resolve() / "resources" / Path(c.fmu_path).name))
        for c in system.components))


def rezip(src, dest, edit_ssd=None, drop=()):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for item in zin.namelist():
            if item in drop:
                continue
            data = zin.read(item)
            if item == SSD_FILE and edit_ssd is not None:
                data = edit_ssd(data.decode()).encode()
            zout.writestr(item, data)
    return dest


# ================================================================================ round trip
@pytest.mark.fmi
def test_round_trip_gives_an_equal_description(fmus, tmp_path):
    system = demo_system(fmus)
    ssp = write_ssp(system, tmp_path / "demo.ssp")
    back = read_ssp(ssp, tmp_path / "x")
    assert back == extracted(system, tmp_path / "x")
    # typed values survive exactly (Real with 17 digits, Integer, Boolean, String with markup and newline)
    p1 = back.component("probe1").parameters
    assert p1 == {"gain": 0.5, "n": 7, "flag": True, "label": 'a <"label"> & more\nline'}
    assert type(p1["n"]) is int and type(p1["flag"]) is bool and type(p1["gain"]) is float
    # one archive file per distinct FMU, byte-identical after extraction
    with zipfile.ZipFile(ssp) as z:
        assert sorted(z.namelist()) == [SSD_FILE, "resources/BogieTrack.fmu", "resources/SspProbe.fmu"]
    for key, name in (("track", "BogieTrack.fmu"), ("probe", "SspProbe.fmu")):
        assert (tmp_path / "x" / "resources" / name).read_bytes() == fmus[key].read_bytes()
    # Jacobi without order, default start time
    j = demo_system(fmus, algorithm="jacobi", order=None, start_time=0.0, step_size=1e-3 / 3)
    back = read_ssp(write_ssp(j, tmp_path / "j.ssp"), tmp_path / "y")
    assert back == extracted(j, tmp_path / "y") and back.step_size == 1e-3 / 3


@pytest.mark.fmi
def test_written_ssd_has_what_ecos_and_libcosim_need(fmus, tmp_path):
    ssp = write_ssp(demo_system(fmus), tmp_path / "demo.ssp")
    with zipfile.ZipFile(ssp) as z:
        text = z.read(SSD_FILE).decode()
    # literal prefixes (Ecos ignores namespace URIs, NOTES G-E1) and version 1.0
    assert text.count("<ssd:SystemStructureDescription ") == 1 and 'version="1.0"' in text
    for prefix, ns in (("ssd", SSD_NS), ("ssc", SSC_NS), ("ssv", SSV_NS)):
        assert f'xmlns:{prefix}="{ns}"' in text
    root = ET.fromstring(text)
    ns = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS, "osp": OSP_NS, "psb": PSB_NS}
    comps = {c.get("name"): c for c in root.iterfind("ssd:System/ssd:Elements/ssd:Component", ns)}
    assert comps["trackA"].get("source") == "resources/BogieTrack.fmu"

    def connectors(name):
        return {c.get("name"): (c.get("kind"), c[0].tag.split("}")[1])
                for c in comps[name].iterfind("ssd:Connectors/ssd:Connector", ns)}

    assert connectors("trackA") == {"distance": ("output", "Real")}
    assert connectors("probe1") == {"u": ("input", "Real"), "y": ("output", "Real"),
                                    "k_out": ("output", "Integer"), "b_out": ("output", "Boolean")}
    assert connectors("probe2") == {"u": ("input", "Real"), "k_in": ("input", "Integer"),
                                    "b_in": ("input", "Boolean")}
    assert connectors("trackB") == {}

    def params(name):
        sets = comps[name].findall("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/"
                                   "ssv:ParameterSet", ns)
        assert [s.get("name") for s in sets] == ["initialValues"]
        return {p.get("name"): (p[0].tag.split("}")[1], p[0].get("value"))
                for p in sets[0].iterfind("ssv:Parameters/ssv:Parameter", ns)}

    assert params("trackA") == {"route": ("String", "default"), "seed": ("Integer", "3"), "speed": ("Real", "30.0")}
    assert params("probe1")["flag"] == ("Boolean", "true")
    assert not comps["probe2"].findall("ssd:ParameterBindings", ns)
    exp = root.find("ssd:DefaultExperiment", ns)
    assert (exp.get("startTime"), exp.get("stopTime")) == ("0.5", "12.5")
    osp = exp.find("ssd:Annotations/ssc:Annotation[@type='com.opensimulationplatform']/osp:Algorithm/"
                   "osp:FixedStepAlgorithm", ns)
    assert osp.get("baseStepSize") == "0.005"
    ours = exp.find("ssd:Annotations/ssc:Annotation/psb:MasterAlgorithm", ns)
    assert (ours.get("stepSize"), ours.get("algorithm")) == ("0.005", "gauss-seidel")
    assert [c.get("name") for c in ours.iterfind("psb:Order/psb:Component", ns)] == \
        ["trackA", "probe1", "trackB", "probe2"]


# =========================================================================== invalid systems
def test_system_description_lists_every_problem():
    with pytest.raises(SystemDescriptionError) as err:
        SystemDescription("S", [Component("a", "a.fmu"), Component("a", "b.fmu"), Component("x::y", "c.fmu")],
                          [("a", "y", "ghost", "u"), ("a", "y", "a", "u"), ("a", "z", "a", "u")],
                          step_size=0.0, stop_time=-1.0, algorithm="newton", order=("a", "b"))
    msg = str(err.value)
    for culprit in ("component 'a': duplicate name", "component 2: name", "unknown component 'ghost'",
                    "input a.u is already driven", "step_size", "stop_time", "algorithm", "order: unknown"):
        assert culprit in msg, culprit
    assert len(err.value.problems) >= 8
    assert isinstance(err.value, ValueError)


@pytest.mark.fmi
def test_write_ssp_lists_every_problem(fmus, tmp_path):
    system = SystemDescription(
        "Bad",
        [Component("t", fmus["track"], {"speed": "fast", "no_such_param": 1.0, "seed": 1.5, "distance": 3.0}),
         Component("p", fmus["probe"], {"flag": 1}),
         Component("gone", tmp_path / "missing.fmu", {})],
        [Connection("t", "nope", "p", "u"),            # unknown variable
         Connection("t", "distance", "p", "k_in"),     # Real -> Integer
         Connection("p", "y", "t", "curvature")],      # end is an output
        step_size=0.01, stop_time=1.0)
    with pytest.raises(SystemDescriptionError) as err:
        write_ssp(system, tmp_path / "bad.ssp")
    msg = str(err.value)
    for culprit in ("parameter 'speed'", "parameter 'no_such_param'", "parameter 'seed'", "parameter 'flag'",
                    "missing.fmu", "no variable 'nope'", "parameter 'distance' has causality 'output'", "differs from type Integer", "t.curvature has causality"):
        assert culprit in msg, culprit
    assert not (tmp_path / "bad.ssp").exists()


@pytest.fixture()
def good_ssp(fmus, tmp_path):
    system = SystemDescription(
        "Small", [Component("trackA", fmus["track"], {"speed": 20.0}), Component("probe", fmus["probe"], {"n": 2})],
        [Connection("trackA", "distance", "probe", "u")], step_size=0.01, stop_time=1.0)
    return write_ssp(system, tmp_path / "good.ssp")


@pytest.mark.fmi
def test_read_ssp_not_a_zip_no_ssd_malformed_xml(good_ssp, tmp_path):
    (tmp_path / "junk.ssp").write_text("not a zip")
    with pytest.raises(SystemDescriptionError, match="not a zip archive"):
        read_ssp(tmp_path / "junk.ssp", tmp_path / "x")
    with pytest.raises(SystemDescriptionError, match="SystemStructure.ssd missing"):
        read_ssp(rezip(good_ssp, tmp_path / "nossd.ssp", drop=(SSD_FILE,)), tmp_path / "x")
    with pytest.raises(SystemDescriptionError, match=r"malformed XML at line \d+, column \d+"):
        read_ssp(rezip(good_ssp, tmp_path / "bad.ssp", edit_ssd=lambda t: t.replace("</ssd:Elements>", "")),
                 tmp_path / "x")
    with pytest.raises(SystemDescriptionError, match="not found"):
        read_ssp(tmp_path / "nothing.ssp", tmp_path / "x")


@pytest.mark.fmi
def test_read_ssp_reports_all_problems_at_once(good_ssp, tmp_path):
    def edit(t):
        t = t.replace('endElement="probe"', 'endElement="ghost"')                      # unknown component
        t = t.replace('<ssd:Connector name="distance" kind="output"><ssc:Real unit="m"/></ssd:Connector>', "")  # no connector
        t = t.replace('stepSize="0.01"', 'stepSize="-0.01"')                           # bad step size
        t = t.replace('baseStepSize="0.01"', 'baseStepSize="abc"')                     # and its OSP twin
        t = t.replace('<ssd:Component name="probe"', '<ssd:Component name="probe2"')
        return t

    bad = rezip(good_ssp, tmp_path / "bad.ssp", edit_ssd=edit, drop=("resources/SspProbe.fmu",))
    with pytest.raises(SystemDescriptionError) as err:
        read_ssp(bad, tmp_path / "x")
    msg = str(err.value)
    for culprit in ("unknown component 'ghost'",
                    "component 'trackA' declares no connector 'distance'",
                    "FMU file 'resources/SspProbe.fmu' missing",
                    "stepSize='-0.01'", "baseStepSize='abc'"):
        assert culprit in msg, (culprit, msg)
    assert len(err.value.problems) == 5, msg
    assert str(bad) in msg
    # nothing is left extracted after a failure
    assert not list((tmp_path / "x").rglob("*.fmu"))


@pytest.mark.fmi
def test_read_ssp_checks_against_the_fmus_and_ecos_rules(good_ssp, tmp_path):
    def edit(t):
        t = t.replace('<ssd:Connector name="u" kind="input"><ssc:Real/>',
                      '<ssd:Connector name="u" kind="input"><ssc:Integer/>')           # type differs from FMU
        t = t.replace('<ssv:Parameter name="n"><ssv:Integer value="2"/>',
                      '<ssv:Parameter name="n"><ssv:Integer value="two"/>')             # unparsable value
        t = t.replace('<ssv:Parameter name="speed">', '<ssv:Parameter name="sped">')  # not an FMU variable
        t = t.replace('name="initialValues"', 'name="other"', 1)                        # set not applied
        t = t.replace('version="1.0">', 'version="2.0">', 1)
        t = t.replace("xmlns:ssc=", "xmlns:c=").replace("<ssc:", "<c:").replace("</ssc:", "</c:")
        t = t.replace('stopTime="1.0"', "")
        return t

    with pytest.raises(SystemDescriptionError) as err:
        read_ssp(rezip(good_ssp, tmp_path / "bad.ssp", edit_ssd=edit), tmp_path / "x")
    msg = str(err.value)
    for culprit in ("version='2.0'", "prefix 'c'", "parameter set 'other'", "bad Integer value 'two'",
                    "stopTime missing", "connector 'u' is declared Integer"):
        assert culprit in msg, (culprit, msg)
    # the same edits one at a time: "sped" is reported once the set name is right
    t2 = rezip(good_ssp, tmp_path / "b2.ssp",
               edit_ssd=lambda t: t.replace('<ssv:Parameter name="speed">', '<ssv:Parameter name="sped">'))
    with pytest.raises(SystemDescriptionError, match="parameter 'sped' is not a variable"):
        read_ssp(t2, tmp_path / "y")


# ====================================================================================== Ecos
def _ecos_or_skip():
    try:
        from bogie.verification.ecos_runner import ensure_ecos_runnable

        return ensure_ecos_runnable()
    except Exception as exc:  # DependencyError or anything else on import
        pytest.skip(f"Ecos cannot run here: {exc}")


def _fmpy_run(fmu, instances, h, n, outputs):
    """Jacobi fmpy master like Ecos': setupExperiment(0), enterInit, parameters, exitInit, t += h."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = extract(str(fmu))
    try:
        slaves = {}
        for name, params in instances.items():
            s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="BogieTrack", instanceName=name)
            s.instantiate()
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            for k, v in params.items():
                {"Real": s.setReal, "Integer": s.setInteger, "String": s.setString}[TRACK_TYPES[k]]([vr[k]], [v])
            slaves[name] = s
        for s in slaves.values():
            s.exitInitializationMode()

        def sample(t):
            return [t] + [slaves[o.split("::")[0]].getReal([vr[o.split("::")[1]]])[0] for o in outputs]

        t, rows = 0.0, [sample(0.0)]
        for _ in range(n):
            for s in slaves.values():
                s.doStep(t, h)
            t += h
            rows.append(sample(t))
        for s in slaves.values():
            s.terminate()
            s.freeInstance()
        return np.array(rows)
    finally:
        shutil.rmtree(d, ignore_errors=True)


@pytest.mark.fmi
def test_ecos_runs_two_track_instances_like_fmpy(fmus, tmp_path, monkeypatch):
    bin_dir = _ecos_or_skip()
    from bogie.verification.ecos_runner import run_ssp_in_ecos

    for exe in ("ecos", "proxyfmu"):
        if (bin_dir / exe).exists():
            assert os.access(bin_dir / exe, os.X_OK)
    instances = {
        "trackA": {"route": "default", "irregularities": "fra6", "seed": 1, "speed": 30.0},
        "trackB": {"route": "reverse-curves", "irregularities": "thesis", "seed": 7, "speed": 42.5,
                   "start_distance": 150.0, "a": 1.0, "l0": 9.0, "preview_distance": 30.0,
                   "irregularity_scale": 0.5},
    }
    system = SystemDescription("TwoTracks", [Component(n, fmus["track"], p) for n, p in instances.items()], [],
                               step_size=0.01, stop_time=2.0)
    ssp = write_ssp(system, tmp_path / "two_tracks.ssp")
    outputs = [f"{n}::{v}" for n in instances for v in TRACK_OUTPUTS]
    private = tmp_path / "tmp"
    private.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(private))   # where the runner makes its private TMPDIR
    h, n = 0.01, 200
    ecos = run_ssp_in_ecos(ssp, h, n, outputs)
    assert ecos.shape == (n + 1, 1 + len(outputs))
    assert list(private.iterdir()) == []                     # the Ecos unpack folders were removed
    ref = _fmpy_run(fmus["track"], instances, h, n, outputs)
    assert np.all(np.isfinite(ecos))
    np.testing.assert_allclose(ecos, ref, rtol=1e-12, atol=1e-12)
    # the two instances really got their own parameters (Ecos applies the set only by name)
    dist_b = ecos[:, 1 + outputs.index("trackB::distance")]
    np.testing.assert_allclose(dist_b, 150.0 + 42.5 * ecos[:, 0], rtol=1e-15)
    assert not np.allclose(ecos[:, 1 + outputs.index("trackA::alignment_w1")],
                           ecos[:, 1 + outputs.index("trackB::alignment_w1")])


def test_ecos_runner_rejects_bad_arguments_before_starting(tmp_path):
    from bogie.verification.ecos_runner import run_ssp_in_ecos

    with pytest.raises(ValueError) as err:
        run_ssp_in_ecos(tmp_path / "x.ssp", -0.01, 2.5, ["trackA.distance", "ok::x"])
    msg = str(err.value)
    assert "step_size" in msg and "n_steps" in msg and "trackA.distance" in msg and "ok::x" not in msg


# ============================================================================ SSP 1.0 schema
@pytest.mark.fmi
def test_written_ssd_is_valid_against_the_ssp_schema(fmus, tmp_path):
    # Issue 7: the SSD is built with xml.etree and valid against the SSP 1.0 schema fmpy ships
    # (fmpy/ssp/schema/SystemStructureDescription.xsd); a declared interface travels as a component annotation
    # and is read back. The schema does reject a misplaced element, so the check can fail.
    import fmpy.ssp
    from lxml import etree

    schema = etree.XMLSchema(file=str(Path(fmpy.ssp.__file__).parent / "schema" / "SystemStructureDescription.xsd"))
    system = demo_system(fmus)
    system = replace(system, components=tuple(replace(c, interface="track") if c.name == "trackA" else c
                                              for c in system.components))
    ssp = write_ssp(system, tmp_path / "demo.ssp")
    with zipfile.ZipFile(ssp) as z:
        doc = etree.fromstring(z.read(SSD_FILE))
    assert schema.validate(doc), schema.error_log
    assert read_ssp(ssp, tmp_path / "x").component("trackA").interface == "track"
    misplaced = doc.find(f"{{{SSD_NS}}}DefaultExperiment")
    doc.remove(misplaced)
    doc.insert(0, misplaced)
    assert not schema.validate(doc)


@pytest.mark.fmi
def test_read_ssp_refuses_hostile_files(good_ssp, tmp_path, monkeypatch):
    # An SSP comes from elsewhere: no entity is expanded (billion laughs) or loaded (an external entity naming a
    # local file), a source outside the archive is refused, and an oversized SSD is not inflated.
    import bogie.cosim.ssp as ssp

    secret = tmp_path / "secret.txt"
    secret.write_text("do not read")
    laughs = ('<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;">'
              '<!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;">]>\n')
    xxe = f'<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY leak SYSTEM "file://{secret}">]>\n'
    for prolog, marker in ((laughs, "&lol3;"), (xxe, "&leak;")):
        def edit(t, prolog=prolog, marker=marker):
            body = t.split("?>", 1)[1]
            return prolog + body.replace('name="Small"', f'name="Small{marker}"', 1)

        with pytest.raises(SystemDescriptionError, match="document type declaration") as err:
            read_ssp(rezip(good_ssp, tmp_path / "hostile.ssp", edit_ssd=edit), tmp_path / "x")
        assert "do not read" not in str(err.value)
    outside = rezip(good_ssp, tmp_path / "outside.ssp",
                    edit_ssd=lambda t: t.replace('source="resources/SspProbe.fmu"', 'source="../SspProbe.fmu"'))
    with pytest.raises(SystemDescriptionError, match=r"source '\.\./SspProbe\.fmu' must be a relative path"):
        read_ssp(outside, tmp_path / "x")
    assert not (tmp_path / "SspProbe.fmu").exists()
    monkeypatch.setattr(ssp, "MAX_XML_BYTES", 1000)
    with pytest.raises(SystemDescriptionError, match="more than the 1000 allowed"):
        read_ssp(good_ssp, tmp_path / "x")
    assert not list((tmp_path / "x").rglob("*.fmu"))
