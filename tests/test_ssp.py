"""The SSP: written from the declarations, read back, and refused when it cannot run."""

import re

import pytest

from maglev_cosim.cosim import ssp
from maglev_cosim.cosim.master import Simulation
from maglev_cosim.ems import ssp_writer, system
from maglev_cosim.errors import SettingsError, SspError
from tests.helpers import ROOT


def test_committed_ssp_matches_the_declarations(tmp_path):
    """ssp/ is generated (python build_fmus.py --regenerate-ssp): it must not drift."""
    ssp_writer.write_sources(tmp_path)
    for rel in ["SystemStructure.ssd"] + [f"resources/{b.parameter_set}.ssv"
                                          for b in system.BLOCKS.values()]:
        assert (ROOT / "ssp" / rel).read_bytes() == (tmp_path / rel).read_bytes(), rel


def test_system_reads_back(system_ssp):
    s = ssp.read(system_ssp)
    assert s.base_step == 5e-5 and s.stop_time == 1.5 and s.start_time == 0.0
    assert {n: c.step_size for n, c in s.components.items()} == system.STEP_SIZES
    assert len(s.connections) == len(system.CONNECTIONS) == 20
    for name, block in system.INTERFACES.items():
        comp = s.components[name]
        assert set(comp.parameters) == {v.name for v in block.parameters}
        for v in block.parameters:
            assert comp.parameters[v.name] == v.start
        for v in block.inputs + block.outputs:
            c = comp.connectors[v.name]
            assert c.kind == v.causality and c.type == v.type
            assert c.unit == (v.unit if v.type == "Real" else None)


def test_osp_conventions_in_the_text():
    text = (ROOT / "ssp" / "SystemStructure.ssd").read_text()
    assert 'version="1.0"' in text
    assert "<osp:StepSizeHint" in text and "<osp:FixedStepAlgorithm" in text
    assert 'source="./' not in text
    for prefix in ("ssd:", "ssc:", "osp:"):
        assert f"<{prefix}" in text
    ssv = (ROOT / "ssp" / "resources" / "Controller.ssv").read_text()
    assert "<ssv:Real" in ssv and "<ssc:Real" not in ssv


def edit(folder, pattern, repl, count=1):
    path = folder / "SystemStructure.ssd"
    text, n = re.subn(pattern, repl, path.read_text(), count=count, flags=re.S)
    assert n == count
    path.write_text(text)


def test_step_size_not_a_multiple_of_the_base_step(ssp_folder):
    edit(ssp_folder, r'(<ssd:Component name="Controller".*?<osp:StepSizeHint value=)"[^"]*"',
         r'\1"0.00012"')
    with pytest.raises(SspError, match=r"component Controller: step size 0.00012 s"):
        ssp.read(ssp_folder)


def test_step_override_not_a_multiple(system_ssp):
    with pytest.raises(SettingsError, match=r"component Plant: step size = 7e-05 s is not a "
                       "whole multiple of the base step 5e-05 s"):
        Simulation(system_ssp, step_sizes={"Plant": 7e-5})


def test_unknown_connector(ssp_folder):
    edit(ssp_folder, r'endConnector="gap\[3\]"', 'endConnector="gap[7]"')
    with pytest.raises(SspError, match=r"Controller has no connector 'gap\[7\]'"):
        ssp.read(ssp_folder)


def test_connection_between_mismatched_units(ssp_folder):
    edit(ssp_folder, r'(<ssd:Connector name="gap_meas\[2\]" kind="output">\s*<ssc:Real unit=)"m"',
         r'\1"V"')
    with pytest.raises(SspError,
                       match=r"Plant.gap_meas\[2\] -> Controller.gap\[2\]: unit 'V' to 'm'"):
        ssp.read(ssp_folder)


def test_missing_fmu(ssp_folder):
    (ssp_folder / "resources" / "CurrentLoop.fmu").unlink()
    with pytest.raises(SspError, match=r"component CurrentLoop: 'resources/CurrentLoop.fmu'"
                                           r" not found"):
        ssp.read(ssp_folder)


def test_dot_slash_resource_path_is_refused(ssp_folder):
    edit(ssp_folder, r'source="resources/Plant.fmu"', 'source="./resources/Plant.fmu"')
    with pytest.raises(SspError, match=r"component Plant: source './resources"):
        ssp.read(ssp_folder)


def test_schema_violation_is_reported(ssp_folder):
    edit(ssp_folder, r"<ssd:Connections>", "<ssd:Connectionz>")
    edit(ssp_folder, r"</ssd:Connections>", "</ssd:Connectionz>")
    with pytest.raises(SspError, match="not valid SSP 1.0"):
        ssp.read(ssp_folder)


def test_binding_prefix_is_prepended_and_system_bindings_apply(ssp_folder):
    ssd = ssp_folder / "SystemStructure.ssd"
    (ssp_folder / "resources" / "sys.ssv").write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
        ' version="1.0" name="initialValues"><ssv:Parameters>'
        '<ssv:Parameter name="M"><ssv:Real value="210.0"/></ssv:Parameter>'
        '</ssv:Parameters></ssv:ParameterSet>\n')
    text = ssd.read_text().replace(
        "    <ssd:Elements>",
        '    <ssd:ParameterBindings>\n      <ssd:ParameterBinding source="resources/sys.ssv" '
        'prefix="Plant." />\n    </ssd:ParameterBindings>\n    <ssd:Elements>', 1)
    ssd.write_text(text)
    s = ssp.read(ssp_folder)
    assert s.components["Plant"].parameters["M"] == 210.0
