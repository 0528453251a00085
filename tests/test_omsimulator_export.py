"""`maglev-cosim export --for omsimulator`: the package OMSimulator imports, checked
without OMSimulator (scripts/check_hosts.py runs it where it is built)."""

import re
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from maglev_cosim.cosim import ssp
from maglev_cosim.cosim.master import Simulation
from maglev_cosim.ems import cli
from maglev_cosim.ems.omsimulator import OMS_ANNOTATION, OMS_NS, decimal, for_omsimulator

NS = {**ssp.NS, "oms": OMS_NS}
DECIMAL = re.compile(r"^[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)$")  # xs:decimal: no exponent


def export(tmp_path, system_ssp, name, *more):
    rc = cli.main(["export", "lift", str(tmp_path / name), "--ssp", str(system_ssp), *more])
    assert rc == 0
    return tmp_path / name / "lift.ssp"


@pytest.fixture(scope="module")
def packages(system_ssp, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("oms")
    return (export(tmp, system_ssp, "oms", "--for", "omsimulator"),
            export(tmp, system_ssp, "libcosim"))


def ssd_text(package):
    with zipfile.ZipFile(package) as z:
        return z.read(ssp.SSD_NAME).decode()


def test_omsimulator_reads_its_own_master_and_no_component_annotation(packages):
    text = ssd_text(packages[0])
    root = ET.fromstring(text)
    system = root.find("ssd:System", NS)
    for comp in system.find("ssd:Elements", NS):  # OMSimulator refuses ssd:Annotations here
        assert comp.find("ssd:Annotations", NS) is None, comp.get("name")
    assert not system.findall(".//osp:*", NS)  # nothing of OSP's in what it parses
    first = system.find("ssd:Annotations", NS)[0]  # it reads the first annotation only
    assert first.tag == ssp.q("ssc:Annotation") and first.get("type") == OMS_ANNOTATION
    [info] = first.findall("oms:Annotations/oms:SimulationInformation", NS)
    [master] = list(info)
    assert master.tag == f"{{{OMS_NS}}}FixedStepMaster"
    assert master.get("description") == "oms-ma"
    for attr in ("stepSize", "relativeTolerance"):  # required, xs:decimal by its schema
        assert DECIMAL.match(master.get(attr)), (attr, master.get(attr))
    assert float(master.get("stepSize")) == 5e-5  # the base step: every FMU steps at it
    # it matches tags by their literal prefixes
    assert "<oms:FixedStepMaster " in text and f'xmlns:oms="{OMS_NS}"' in text
    assert "<ssd:System " in text and '<ssc:Annotation type="org.openmodelica">' in text
    exp = root.find("ssd:DefaultExperiment", NS)
    assert exp.get("stopTime") == "1.5"  # the scenario's
    # the first annotation there is not OMSimulator's, so it skips it; libcosim and
    # this project's reader take the base step from it
    assert exp.find("ssd:Annotations/ssc:Annotation", NS).get("type") == ssp.OSP_ANNOTATION


def test_it_is_the_libcosim_package_less_the_step_hints(packages):
    oms, plain = (ssp.read(p) for p in packages)  # both validate against the SSP schema
    assert [str(c) for c in oms.connections] == [str(c) for c in plain.connections]
    assert oms.base_step == plain.base_step == 5e-5
    for name, comp in plain.components.items():
        other = oms.components[name]
        assert other.parameters == comp.parameters
        assert other.connectors == comp.connectors
        assert other.step_size is None  # no hint: the base step, as OMSimulator steps
    assert plain.components["Controller"].step_size == 2e-4
    with zipfile.ZipFile(packages[0]) as a, zipfile.ZipFile(packages[1]) as b:
        names = sorted(a.namelist())
        assert names == sorted(b.namelist())
        for n in names:
            if n != ssp.SSD_NAME:  # the same FMUs and parameter sets, byte for byte
                assert a.read(n) == b.read(n), n


def test_single_rate_gives_the_multi_rate_results(packages, system_ssp):
    """The controller samples at its own Ts whatever its step: the package OMSimulator
    runs at one step gives the SSP's multi-rate results, bit for bit."""
    single = Simulation(packages[0]).run(stop_time=0.02)
    multi = Simulation(system_ssp).run(stop_time=0.02)
    for n in multi.names:
        if not n.endswith(".steps"):  # the doStep counts differ by construction
            assert np.array_equal(single[n], multi[n]), n


def test_the_archive_is_deterministic(packages, system_ssp, tmp_path):
    again = export(tmp_path, system_ssp, "again", "--for", "omsimulator")
    assert again.read_bytes() == packages[0].read_bytes()
    with zipfile.ZipFile(again) as z:
        for info in z.infolist():
            assert info.external_attr >> 16 == 0o100644 and info.date_time[0] == 1980


def test_scenarios_that_drive_inputs_are_refused(system_ssp, tmp_path, capsys):
    rc = cli.main(["export", "force-step", str(tmp_path), "--ssp", str(system_ssp),
                   "--for", "omsimulator"])
    assert rc == 2
    assert "OMSimulator reads no libcosim scenario" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_the_master_annotation_goes_first_and_notes_say_what_changes():
    root = ET.fromstring(
        f'<ssd:SystemStructureDescription xmlns:ssd="{ssp.NS["ssd"]}" '
        f'xmlns:ssc="{ssp.NS["ssc"]}" xmlns:osp="{ssp.NS["osp"]}" version="1.0" name="S">'
        '<ssd:System name="S"><ssd:Elements>'
        '<ssd:Component name="A" source="resources/A.fmu"><ssd:Annotations>'
        '<ssc:Annotation type="com.opensimulationplatform"><osp:StepSizeHint value="0.001"/>'
        '</ssc:Annotation></ssd:Annotations></ssd:Component></ssd:Elements>'
        '<ssd:Annotations><ssc:Annotation type="com.example"/></ssd:Annotations>'
        '</ssd:System></ssd:SystemStructureDescription>')
    notes = for_omsimulator(root, 1e-4, 2.0)
    anns = root.find("ssd:System/ssd:Annotations", NS)
    assert [a.get("type") for a in anns] == [OMS_ANNOTATION, "com.example"]
    assert root.find(".//ssd:Component/ssd:Annotations", NS) is None
    assert root.find("ssd:DefaultExperiment", NS).get("stopTime") == "2.0"
    assert notes == ["OMSimulator steps every component at 0.0001 s (its fixed-step master "
                     "has one step size); the package for libcosim steps A at 0.001 s"]


@pytest.mark.parametrize("x, text", [(5e-5, "0.00005"), (2e-4, "0.0002"), (1e-4, "0.0001"),
                                     (1.5, "1.5"), (1e-12, "0.000000000001")])
def test_steps_are_written_as_exact_decimals(x, text):
    assert decimal(x) == text and float(text) == x
