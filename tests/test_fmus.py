"""The three FMUs against their plain modules, run with FMPy in this process."""

import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile

import pytest

from maglev_cosim.cosim.fmu import Fmu
from maglev_cosim.ems.build import specs
from maglev_cosim.ems.closed_loop import MODELS
from maglev_cosim.ems.system import INTERFACES as BLOCKS
from maglev_cosim.errors import BuildError, FmuError
from maglev_cosim.fmi import build
from tests.helpers import ROOT, input_sequence, run_fmu, run_module

CASES = [
    ("Plant", 5e-5, {"z0": 8e-3, "y_cg": 0.01}),
    ("Plant", 1e-3, {}),  # lands on the skids, several internal steps per step
    ("Controller", 5e-5, {}),  # four steps per sample
    ("Controller", 2e-4, {"Kp_z": 2000.0}),
    ("CurrentLoop", 5e-5, {"Kp": 100.0}),
]


@pytest.mark.parametrize("block, dt, start", CASES)
def test_fmu_is_bit_identical_to_its_module(fmu_dir, block, dt, start):
    seq = input_sequence(block, 400, seed=hash(block) % 1000)
    got = run_fmu(fmu_dir / f"{block}.fmu", block, seq, dt, start)
    want = run_module(block, seq, dt, start)
    assert got == want


@pytest.mark.parametrize("block", list(BLOCKS))
def test_fmpy_simulate_fmu_runs_each_fmu(fmu_dir, block):
    """A user's plain `fmpy.simulate_fmu`, in a process of its own, which must exit cleanly."""
    code = f"""
import fmpy
res = fmpy.simulate_fmu({str(fmu_dir / f"{block}.fmu")!r}, stop_time=0.01,
                        output_interval={BLOCKS[block].default_step!r})
print(len(res), res["steps"][-1])
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    n, steps = map(int, proc.stdout.split()[-2:])
    assert n == round(0.01 / BLOCKS[block].default_step) + 1
    assert steps == n - 1


@pytest.mark.parametrize("block", list(BLOCKS))
def test_each_fmu_runs_its_own_bundled_code(fmu_dir, block, monkeypatch):
    """The host has maglev_cosim imported; the FMU must not pick it up."""

    spec = next(s for s in specs(ROOT / "fmus") if s.name == block)
    private = build.private_name(spec)
    # sabotage the host's copy: an FMU that used it would produce nothing useful
    model = MODELS[block]
    monkeypatch.setattr(model, "step", lambda self, t, dt: None)
    seq = input_sequence(block, 50, seed=7)
    got = run_fmu(fmu_dir / f"{block}.fmu", block, seq, BLOCKS[block].default_step, {})
    monkeypatch.undo()
    assert got == run_module(block, seq, BLOCKS[block].default_step, {})
    mod = sys.modules[private]
    assert "maglev_cosim" not in mod.__name__
    assert f"{private}" in mod.__file__ and "resources" in mod.__file__
    for path in build.bundled_modules(spec.entry):
        rel = path.relative_to(build.PACKAGE).with_suffix("").parts
        name = ".".join((private,) + (rel[:-1] if rel[-1] == "__init__" else rel))
        assert name in sys.modules, name


def test_private_names_differ_between_fmus():
    all_specs = specs(ROOT / "fmus")
    assert len({build.private_name(s) for s in all_specs}) == len(all_specs) == 3


def test_each_fmu_bundles_what_its_model_imports_and_nothing_else():
    bundled = {s.name: {p.relative_to(build.PACKAGE).as_posix()
                        for p in build.bundled_modules(s.entry)}
               for s in specs(ROOT / "fmus")}
    assert "model/plant.py" in bundled["Plant"] and "model/contact.py" in bundled["Plant"]
    assert "model/design.py" not in bundled["Plant"]  # only the Controller's defaults
    assert "model/design.py" in bundled["Controller"]
    for files in bundled.values():
        assert "fmi/slave.py" in files and "errors.py" in files
        assert not any(f.startswith(("cosim/", "ems/")) or f == "fmi/build.py" for f in files)


def test_bundling_refuses_a_module_that_imports_a_third_party_package(tmp_path, monkeypatch):
    lib = tmp_path / "maglev_cosim"
    (lib / "model").mkdir(parents=True)
    for f in ("__init__.py", "errors.py", "model/__init__.py"):
        (lib / f).write_text("")
    (lib / "model" / "bad.py").write_text("import math\nimport numpy\n")
    entry = tmp_path / "entry.py"
    entry.write_text("from maglev_cosim.model import bad\n")
    monkeypatch.setattr(build, "PACKAGE", lib)
    with pytest.raises(BuildError, match=r"model/bad.py line 2 imports 'numpy'"):
        build.bundled_modules(entry)


@pytest.mark.parametrize("block", list(BLOCKS))
def test_model_description_follows_the_declaration(fmu_dir, block):
    with zipfile.ZipFile(fmu_dir / f"{block}.fmu") as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
        names = z.namelist()
    assert root.get("modelName") == block
    declared = BLOCKS[block].variables
    svs = root.find("ModelVariables").findall("ScalarVariable")
    # the declared variables in their order, then the independent variable (the FMI layer's)
    assert [sv.get("name") for sv in svs] == [v.name for v in declared] + ["time"]
    assert [sv.get("valueReference") for sv in svs] == [str(k) for k in range(len(svs))]
    for sv, v in zip(svs[:-1], declared, strict=True):
        assert sv.get("causality") == v.causality
        assert sv.get("variability") == v.variability
        assert sv.get("description") == v.description
        typ = sv[0]
        assert typ.tag == v.type
        if v.causality in ("parameter", "input"):
            assert float(typ.get("start")) == v.start
    spec = next(s for s in specs(ROOT / "fmus") if s.name == block)
    private = build.private_name(spec)
    bundled = {n.removeprefix(f"resources/{private}/") for n in names
               if n.startswith(f"resources/{private}/")}
    expected = {p.relative_to(build.PACKAGE).as_posix() for p in build.bundled_modules(spec.entry)}
    assert expected <= bundled
    assert "documentation/readme.md" in names


def test_bad_parameter_is_reported_through_the_fmu(fmu_dir):
    fmu = Fmu(fmu_dir / "Plant.fmu")
    inst = fmu.instantiate("bad", logging=True)
    try:
        with pytest.raises(FmuError) as err:
            inst.setup(start_values={"M": -5.0})
            inst.step(0.0, 5e-5)
        assert "M = -5.0" in str(err.value)
    finally:
        inst.free()
