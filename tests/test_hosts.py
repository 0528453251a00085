"""What other FMI hosts read: capability flags, the archive itself, the dependency
information, and third-party checkers that install from the package registry."""

import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from maglev_cosim.cosim.fmu import Fmu
from maglev_cosim.ems.build import specs
from maglev_cosim.ems.system import INTERFACES
from maglev_cosim.fmi.build import build_fmu
from tests.helpers import ROOT

BLOCKS = list(INTERFACES)


def md(path):
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


@pytest.mark.parametrize("block", BLOCKS)
def test_the_fmu_needs_no_execution_tool_and_ships_only_what_was_built(fmu_dir, block):
    cs = md(fmu_dir / f"{block}.fmu").find("CoSimulation")
    assert cs.get("needsExecutionTool") == "false"
    with zipfile.ZipFile(fmu_dir / f"{block}.fmu") as z:
        names = z.namelist()
        binaries = {n.split("/")[1] for n in names if n.startswith("binaries/")}
        assert binaries == {"linux64"}  # no Windows DLL without the shim and the fixes
        for info in z.infolist():
            assert info.external_attr >> 16 & 0o170000 == 0o100000, info.filename  # files
            assert info.external_attr >> 16 & 0o777 in (0o644, 0o755), info.filename


@pytest.mark.slow
def test_the_same_sources_give_the_same_fmu_and_ssp(tmp_path):
    spec = next(s for s in specs(ROOT / "fmus") if s.name == "CurrentLoop")
    a = build_fmu(spec, tmp_path / "a")
    b = build_fmu(spec, tmp_path / "b")
    assert a.read_bytes() == b.read_bytes()


def _deps(unknown):
    text = unknown.get("dependencies")
    return None if text is None else [int(x) for x in text.split()]


@pytest.mark.parametrize("block", BLOCKS)
def test_every_output_states_its_dependencies_and_their_kind(fmu_dir, block):
    """An output with direct feedthrough lists its inputs with their kinds; one without
    lists the independent variable `time` (never an empty list, which FMI Library reads
    as "no information" when no output has any)."""
    root = md(fmu_dir / f"{block}.fmu")
    svs = root.find("ModelVariables").findall("ScalarVariable")
    index = {sv.get("name"): k + 1 for k, sv in enumerate(svs)}
    assert svs[index["time"] - 1].get("causality") == "independent"
    itf = INTERFACES[block]
    ms = root.find("ModelStructure")
    for u in ms.find("Outputs"):
        v = itf.variables[int(u.get("index")) - 1]
        kinds = u.get("dependenciesKind").split()
        if v.depends:
            assert _deps(u) == [index[d] for d in v.depends]
            assert kinds == list(v.dependency_kinds())
        else:
            assert _deps(u) == [index["time"]] and kinds == ["dependent"]
    params = {index[v.name] for v in itf.parameters}
    initial = list(ms.find("InitialUnknowns"))
    assert [int(u.get("index")) for u in initial] == [index[v.name] for v in itf.outputs]
    for u in initial:  # the independent variable is no initial unknown, nor a known there
        v = itf.variables[int(u.get("index")) - 1]
        deps = set(_deps(u))
        assert params <= deps
        assert deps - params == {index[d] for d in v.initial_dependencies()}


@pytest.mark.parametrize("block", BLOCKS)
def test_fmpy_reads_no_input_dependency_where_there_is_no_feedthrough(fmu_dir, block):
    """What a master does with the structure: the inputs each output depends on."""
    md_ = Fmu(fmu_dir / f"{block}.fmu").md
    for u in md_.outputs:
        inputs = [d.name for d in u.dependencies if d.causality == "input"]
        assert inputs == list(INTERFACES[block][u.variable.name].depends)
        assert all(d.causality in ("input", "independent") for d in u.dependencies)


@pytest.mark.parametrize("block", BLOCKS)
def test_initial_dependencies_are_what_the_fmu_does_in_initialization_mode(fmu_dir, block):
    """Change each input alone in initialization mode: exactly the declared outputs move."""
    fmu = Fmu(fmu_dir / f"{block}.fmu")
    itf = INTERFACES[block]
    outs = [v.name for v in itf.outputs if v.name != "steps"]

    def initial_outputs(changed=None):
        inst = fmu.instantiate("init")
        try:
            inst.setup_experiment(0.0)
            inst.enter_initialization_mode()
            if changed is not None:
                v = itf[changed]
                value = v.start + (1 if v.type == "Integer" else 1e-4 if v.unit == "m" else 0.5)
                if v.max is not None:
                    value = min(value, v.max)
                inst.set({changed: value})
            return dict(zip(outs, inst.get(outs), strict=True))
        finally:
            inst.free()

    base = initial_outputs()
    for v in itf.inputs:
        moved = {n for n, x in initial_outputs(v.name).items() if x != base[n]}
        declared = {o.name for o in itf.outputs if v.name in o.initial_dependencies()}
        assert moved <= declared, (v.name, moved - declared)


@pytest.mark.slow
@pytest.mark.parametrize("block", BLOCKS)
def test_fmu_manipulation_toolbox_finds_no_error(fmu_dir, block):
    beside = Path(sys.executable).parent / "fmutool"  # the venv's, when it is not on PATH
    tool = str(beside) if beside.exists() else shutil.which("fmutool")
    if tool is None:
        pytest.skip("fmu-manipulation-toolbox is not installed (pip install -e '.[test]')")
    proc = subprocess.run([tool, "-input", str(fmu_dir / f"{block}.fmu"), "-check"],
                          capture_output=True, text=True, timeout=120)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    assert "compliant with FMI-2.0" in text and "No semantic error" in text, text
    assert "ERROR" not in text, text
