"""The three FMUs against their plain modules, run with FMPy in this process."""

import random
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile

import pytest

from maglev_cosim import build
from maglev_cosim.controller import Controller
from maglev_cosim.current_loop import CurrentLoop
from maglev_cosim.fmu import Fmu, FmuError
from maglev_cosim.interface import BLOCKS
from maglev_cosim.plant import Plant

MODELS = {"Plant": Plant, "Controller": Controller, "CurrentLoop": CurrentLoop}


def input_sequence(block, n, seed):
    """Plausible, varied inputs for `block`, one dict per step."""
    rnd = random.Random(seed)
    seq = []
    for _ in range(n):
        if block == "Plant":
            u = {f"v[{k}]": rnd.uniform(0.0, 80.0) for k in range(1, 5)}
            u.update({"F_ext": rnd.uniform(-50, 50), "T_alpha": rnd.uniform(-5, 5),
                      "T_beta": rnd.uniform(-5, 5)})
            u.update({f"rail[{k}]": rnd.uniform(-1e-5, 1e-5) for k in range(1, 5)})
        elif block == "Controller":
            u = {f"gap[{k}]": 6e-3 + rnd.uniform(-1e-4, 1e-4) for k in range(1, 5)}
            u.update({"z_cmd": 5e-3, "alpha_cmd": rnd.uniform(-1e-4, 1e-4), "beta_cmd": 0.0})
        else:
            u = {f"i_ref[{k}]": rnd.uniform(0, 15) for k in range(1, 5)}
            u.update({f"i[{k}]": rnd.uniform(0, 15) for k in range(1, 5)})
        seq.append(u)
    return seq


def run_fmu(path, block, seq, dt, start_values, names=None):
    """Drive an FMU with one input dict per step; the listed outputs (default all) after
    each step."""
    fmu = Fmu(path)
    inst = fmu.instantiate(block.lower())
    names = names or [v.name for v in BLOCKS[block].outputs]
    try:
        inst.setup(start_values=start_values, inputs=seq[0])
        out = []
        for k, u in enumerate(seq):
            inst.set(u)
            inst.step(k * dt, dt)
            out.append(inst.get(names))
    finally:
        inst.free()
    return out


def run_module(block, seq, dt, start_values):
    model = MODELS[block](start_values)
    names = [v.name for v in BLOCKS[block].inputs]
    for name, value in seq[0].items():
        model.u[names.index(name)] = value
    model.reset()
    out = []
    for k, u in enumerate(seq):
        for name, value in u.items():
            model.u[names.index(name)] = value
        model.step(k * dt, dt)
        out.append(list(model.outputs()) + [k + 1])  # + the FMU's step counter
    return out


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

    spec = next(s for s in build.FMUS if s.name == block)
    private = build.private_name(spec, build.LIBRARY.parents[1] / "fmus")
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
    for name in spec.modules:
        assert f"{private}.{name}" in sys.modules


def test_private_names_differ_between_fmus():
    root = build.LIBRARY.parents[1] / "fmus"
    names = {build.private_name(s, root) for s in build.FMUS}
    assert len(names) == len(build.FMUS)


@pytest.mark.parametrize("block", list(BLOCKS))
def test_model_description_follows_the_declaration(fmu_dir, block):
    with zipfile.ZipFile(fmu_dir / f"{block}.fmu") as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
        names = z.namelist()
    assert root.get("modelName") == block
    declared = BLOCKS[block].variables
    svs = root.find("ModelVariables").findall("ScalarVariable")
    assert [sv.get("name") for sv in svs] == [v.name for v in declared]
    for sv, v in zip(svs, declared, strict=True):
        assert sv.get("causality") == v.causality
        assert sv.get("variability") == v.variability
        assert sv.get("description") == v.description
        typ = sv[0]
        assert typ.tag == v.type
        if v.causality in ("parameter", "input"):
            assert float(typ.get("start")) == v.start
    spec = next(s for s in build.FMUS if s.name == block)
    bundled = {n.split("/")[-1] for n in names if n.startswith("resources/ems_")}
    assert {f"{m}.py" for m in spec.modules} <= bundled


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
