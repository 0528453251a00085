"""The FMUs as any FMI tool sees them: model descriptions, a C host, lifecycle, bad input.

Each test that takes `fmus` runs on both kinds of FMU: the Python FMUs (PythonFMU) and
their native C twins (the same file names, <Block>.fmu); where the two differ on purpose
the test says so for that kind.  What only the Python FMUs have (PythonFMU's exit
destructor, the shim's pooled instances, the system SSP) is tested on them alone; what
only the twins have (sources, symbols, comparisons with the Python FMU) is in
tests/test_native_fmi.py."""

import math
import os
import random
import re
import shutil
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from fmpy import extract
from fmpy.validation import validate_fmu

from maglev_cosim.cosim.fmu import Fmu
from maglev_cosim.cosim.master import Simulation
from maglev_cosim.ems.system import INTERFACES as BLOCKS
from maglev_cosim.errors import CosimError, FmuError
from maglev_cosim.model import units
from tests.helpers import bits, run_fmu

HERE = Path(__file__).resolve().parent
BLOCK_NAMES = list(BLOCKS)


@pytest.fixture(params=["python", "native"])
def kind(request):
    """Which FMUs a shared test runs on (a test may parametrize `kind` itself)."""
    return request.param


@pytest.fixture()
def fmus(request, kind):
    """The folder of that kind's FMUs: `fmu_dir` or `native_dir` (conftest.py)."""
    return request.getfixturevalue("fmu_dir" if kind == "python" else "native_dir")


def md(fmu_dir, block):
    with zipfile.ZipFile(fmu_dir / f"{block}.fmu") as z:
        return ET.fromstring(z.read("modelDescription.xml"))


# ------------------------------------------------------------ model descriptions
@pytest.mark.parametrize("block", BLOCK_NAMES)
def test_validate_fmu_finds_nothing(fmus, block):
    assert validate_fmu(str(fmus / f"{block}.fmu")) == []


@pytest.mark.parametrize("block", BLOCK_NAMES)
def test_units_descriptions_ranges_and_structure(fmus, block):
    root = md(fmus, block)
    defs = {u.get("name"): u.find("BaseUnit").attrib for u in root.find("UnitDefinitions")}
    for name, base in defs.items():
        assert {k: int(v) for k, v in base.items()} == units.base_units(name)
    *svs, time = root.find("ModelVariables").findall("ScalarVariable")
    # the independent variable, last (the FMI layer's, not the declaration's)
    assert time.attrib == {"name": "time", "valueReference": str(len(svs)),
                           "description": "Simulation time", "causality": "independent",
                           "variability": "continuous"}
    assert [(t.tag, t.attrib) for t in time] == [("Real", {"unit": "s"})] and "s" in defs
    for sv, v in zip(svs, BLOCKS[block].variables, strict=True):
        assert sv.get("description")
        typ = sv[0]
        if typ.tag == "Real":
            assert typ.get("unit") == v.unit and v.unit in defs
            if v.min is not None:
                assert float(typ.get("min")) == v.min
            if v.max is not None:
                assert float(typ.get("max")) == v.max
    ms = root.find("ModelStructure")
    outputs = [int(u.get("index")) for u in ms.find("Outputs")]
    initial = [int(u.get("index")) for u in ms.find("InitialUnknowns")]
    declared = [k + 1 for k, v in enumerate(BLOCKS[block].variables) if v.causality == "output"]
    assert outputs == declared and initial == declared
    for u in ms.find("Outputs"):
        assert u.get("dependencies")  # never empty (FMI Library: "no information")
    cs = root.find("CoSimulation").attrib
    assert cs["canGetAndSetFMUstate"] == "true" and cs["canSerializeFMUstate"] == "true"
    de = root.find("DefaultExperiment")
    assert float(de.get("stepSize")) == BLOCKS[block].default_step
    assert md(fmus, "Plant").find(".//ScalarVariable[@name='M']/Real").get("min") == "0.0"


WARMUP = {
    "Plant": ({"z0": 8e-3}, {"v[1]": 40.0, "v[2]": 30.0, "v[3]": 35.0, "v[4]": 25.0}),
    "Controller": ({}, {f"gap[{n}]": 6e-3 + n * 1e-5 for n in range(1, 5)}),
    "CurrentLoop": ({}, {**{f"i_ref[{n}]": 3.0 + n for n in range(1, 5)},
                         **{f"i[{n}]": 2.8 + n for n in range(1, 5)}}),
}


@pytest.mark.parametrize("block", BLOCK_NAMES)
def test_declared_dependencies_are_what_the_code_does(fmus, block):
    """Change each input alone, read every output without a doStep: exactly the outputs
    declared to depend on it change."""
    itf = BLOCKS[block]
    start, inputs = WARMUP[block]
    inst = Fmu(fmus / f"{block}.fmu").instantiate("deps")
    outs = [v.name for v in itf.outputs]
    try:
        inst.setup(start_values=start, inputs=inputs)
        dt = itf.default_step
        for k in range(20):  # some state: currents flowing, samples taken
            inst.step(k * dt, dt)
        base = inst.get(outs)
        for v in itf.inputs:
            old = inst.get([v.name])[0]
            inst.set({v.name: old + (1e-4 if v.unit == "m" else 0.37)})
            after = inst.get(outs)
            changed = {o for o, a, b in zip(outs, base, after, strict=True) if a != b}
            expected = {o.name for o in itf.outputs if v.name in o.depends}
            assert changed == expected, v.name
            inst.set({v.name: old})
            assert inst.get(outs) == base
    finally:
        inst.free()


# ------------------------------------------------------------------- C host
@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is needed for the C host")
    import fmpy

    exe = tmp_path_factory.mktemp("chost") / "fmu_host"
    include = Path(fmpy.__file__).parent / "c-code"
    subprocess.run([gcc, "-O2", "-Wall", "-Wextra", "-Werror", f"-I{include}",
                    str(HERE / "chost" / "fmu_host.c"), "-o", str(exe), "-ldl"], check=True)
    return exe


def clean_env():
    """No LD_PRELOAD, no Python variables, a PATH whose python3 is not the build's."""
    return {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp")}


def host_script(block, n_steps, seed, instances=1, start=None):
    itf = BLOCKS[block]
    vr = {v.name: k for k, v in enumerate(itf.variables)}
    start = WARMUP[block][0] if start is None else start
    rnd = random.Random(seed)
    lines = [f"N {instances}"] + [
        f"Q {vr[k]} {int(v)}" if itf[k].type == "Integer" else f"P {vr[k]} {v!r}"
        for k, v in start.items()] + ["I"]
    lines.append("O " + " ".join(str(vr[v.name]) for v in itf.outputs if v.type == "Real"))
    seq = []
    dt = itf.default_step
    for k in range(n_steps):
        u = {}
        for v in itf.inputs:
            if block == "Plant" and v.name.startswith("v["):
                u[v.name] = rnd.uniform(0.0, 60.0)
            elif block == "Controller" and v.name.startswith("gap["):
                u[v.name] = 6e-3 + rnd.uniform(-1e-4, 1e-4)
            elif block == "CurrentLoop":
                u[v.name] = rnd.uniform(0.0, 15.0)
        seq.append(u)
        lines += [f"R {vr[n]} {x!r}" for n, x in u.items()]
        lines.append(f"S {k * dt!r} {dt!r}")
    return "\n".join(lines) + "\n", start, seq


def python_run(fmu_path, block, start, seq):
    outs = [v.name for v in BLOCKS[block].outputs if v.type == "Real"]
    return run_fmu(fmu_path, block, seq, BLOCKS[block].default_step, start, names=outs)


@pytest.mark.parametrize("block, start", [(b, None) for b in BLOCK_NAMES]
                         + [("Controller", {"structure": 1})])  # two degrees of freedom
def test_c_host_runs_each_fmu_like_the_python_fmu(fmus, kind, fmu_dir, c_host, tmp_path, block,
                                                  start):
    """Two instances in one C process, then fmi2Reset: the numbers of the Python FMU
    stepped by FMPy in this process."""
    fmu_path = fmus / f"{block}.fmu"
    unzip = extract(str(fmu_path), str(tmp_path / "fmu"))
    guid = md(fmus, block).get("guid")
    text, start, seq = host_script(block, 300, seed=11, instances=2, start=start)
    script = tmp_path / "script.txt"
    script.write_text(text + "X\n")  # and fmi2Reset at the end
    proc = subprocess.run([str(c_host), unzip, block, guid, str(script)], env=clean_env(),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    rows = {0: [], 1: []}
    for line in proc.stdout.splitlines():
        if line[:1].isdigit():
            k, *vals = line.split()
            rows[int(k)].append([float(x) for x in vals[1:]])
    want = python_run(fmu_dir / f"{block}.fmu", block, start, seq)
    assert len(rows[0]) == len(want) == 300
    for got in (rows[0], rows[1]):  # two instances in the C process, independent
        if kind == "native":  # no Python in the C process: the twin, bit for bit
            assert [bits(r) for r in got] == [bits(r) for r in want]
        else:  # the Python FMU there runs on the libpython the shim loads, not this one's
            for a, b in zip(got, want, strict=True):
                assert max(abs(x - y) for x, y in zip(a, b, strict=True)) <= 1e-12


@pytest.mark.parametrize("block, name, out, said", [
    ("Plant", "M", "z", "Plant: M = -3.0 must be > 0.0 kg"),
    ("CurrentLoop", "Kp", "v[1]", "CurrentLoop: Kp = -3.0 must be > 0.0 V/A")])
def test_c_host_sees_fmi2error_and_the_message(fmus, c_host, tmp_path, block, name, out, said):
    unzip = extract(str(fmus / f"{block}.fmu"), str(tmp_path / "fmu"))
    guid = md(fmus, block).get("guid")
    vr = {v.name: k for k, v in enumerate(BLOCKS[block].variables)}
    script = tmp_path / "s.txt"
    script.write_text(f"P {vr[name]} -3.0\nI\nO {vr[out]}\nS 0.0 5e-05\n")
    proc = subprocess.run([str(c_host), unzip, block, guid, str(script)], env=clean_env(),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert "status setReal 3" in proc.stdout
    assert f"log 3 {said}" in proc.stdout
    assert "status doStep 3" in proc.stdout


# ---------------------------------------------------------------- lifecycle
def run_steps(inst, block, n, start_time=0.0):
    dt = BLOCKS[block].default_step
    outs = [v.name for v in BLOCKS[block].outputs]
    rows = []
    for k in range(n):
        inst.step(start_time + k * dt, dt)
        rows.append(inst.get(outs))
    return rows


@pytest.mark.parametrize("block", BLOCK_NAMES)
def test_time_is_the_communication_time_and_cannot_be_set(fmus, block):
    """The independent variable `time`: the start time until the first step (also in
    initialization mode), then each step's end, also after restoring a state; setting
    it is an fmi2Error, as for an output."""
    inst = Fmu(fmus / f"{block}.fmu").instantiate("time", logging=True)
    dt, t = BLOCKS[block].default_step, 0.0123
    try:
        inst.setup_experiment(t)
        assert inst.get(["time"]) == [t]
        inst.enter_initialization_mode()
        assert inst.get(["time"]) == [t]
        inst.exit_initialization_mode()
        assert inst.get(["time"]) == [t]
        for h in (dt, dt / 3, 2 * dt, dt):  # variable steps: each communication point
            inst.step(t, h)
            t += h
            assert inst.get(["time"]) == [t]
        state = inst.slave.getFMUstate()
        inst.step(t, dt)
        assert inst.get(["time"]) == [t + dt]
        inst.slave.setFMUstate(state)
        assert inst.get(["time"]) == [t]
        inst.slave.freeFMUstate(state)
        with pytest.raises(FmuError) as err:
            inst.set({"time": 1.0})
        assert err.value.status == 3  # fmi2Error
        said = f"{block}: time is the independent variable and cannot be set (value 1.0)"
        assert any(said in m for m in inst.messages), inst.messages
        assert inst.get(["time"]) == [t]  # unchanged
    finally:
        inst.free()


@pytest.mark.parametrize("block", BLOCK_NAMES)
def test_two_instances_are_independent(fmus, block):
    fmu = Fmu(fmus / f"{block}.fmu")
    start, inputs = WARMUP[block]
    a, b = fmu.instantiate("a"), fmu.instantiate("b")
    try:
        a.setup(start_values=start, inputs=inputs)
        other = {k: v * 1.1 for k, v in inputs.items()}
        b.setup(start_values=start, inputs=other)
        ra, rb = [], []
        for k in range(40):  # interleaved
            ra += run_steps(a, block, 1, k * BLOCKS[block].default_step)
            rb += run_steps(b, block, 1, k * BLOCKS[block].default_step)
    finally:
        a.free()
        b.free()
    solo = fmu.instantiate("solo")
    try:
        solo.setup(start_values=start, inputs=inputs)
        assert run_steps(solo, block, 40) == ra
    finally:
        solo.free()
    assert ra != rb


@pytest.mark.parametrize("block", BLOCK_NAMES)
def test_reset_then_rerun_is_bit_identical(fmus, block):
    start, inputs = WARMUP[block]
    inst = Fmu(fmus / f"{block}.fmu").instantiate("r")
    try:
        inst.setup(start_values=start, inputs=inputs)
        first = run_steps(inst, block, 60)
        inst.slave.reset()
        inst.setup(start_values=start, inputs=inputs)
        assert run_steps(inst, block, 60) == first
    finally:
        inst.free()


@pytest.mark.parametrize("block", BLOCK_NAMES)
def test_fmu_state_restore_and_serialization_reproduce_the_run(fmus, block):
    start, inputs = WARMUP[block]
    dt = BLOCKS[block].default_step
    inst = Fmu(fmus / f"{block}.fmu").instantiate("s")
    try:
        inst.setup(start_values=start, inputs=inputs)
        run_steps(inst, block, 37)  # mid-sample for the controller
        state = inst.slave.getFMUstate()
        blob = inst.slave.serializeFMUstate(state)
        after = run_steps(inst, block, 50, 37 * dt)
        inst.slave.setFMUstate(state)
        assert run_steps(inst, block, 50, 37 * dt) == after
        restored = inst.slave.deSerializeFMUstate(blob)
        inst.slave.setFMUstate(restored)
        assert run_steps(inst, block, 50, 37 * dt) == after
        inst.slave.freeFMUstate(state)
        inst.slave.freeFMUstate(restored)
        assert state.value is None and restored.value is None  # FMI 2.0: freed are NULL
    finally:
        inst.free()


@pytest.mark.parametrize("block", BLOCK_NAMES)
def test_a_serialized_state_moves_to_another_instance(fmus, block):
    start, inputs = WARMUP[block]
    dt = BLOCKS[block].default_step
    fmu = Fmu(fmus / f"{block}.fmu")
    a, b = fmu.instantiate("a"), fmu.instantiate("b")
    try:
        a.setup(start_values=start, inputs=inputs)
        run_steps(a, block, 23)
        blob = a.slave.serializeFMUstate(a.slave.getFMUstate())
        b.setup()
        b.slave.setFMUstate(b.slave.deSerializeFMUstate(blob))
        assert run_steps(b, block, 30, 23 * dt) == run_steps(a, block, 30, 23 * dt)
    finally:
        a.free()
        b.free()


MEMORY_SCRIPT = textwrap.dedent("""
    import ctypes, pathlib, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, defaultCallbacks
    path, name = sys.argv[1], sys.argv[2]
    d = extract(path)
    md = read_model_description(path)
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=name)._functions
    res = pathlib.Path(d, "resources").as_uri().encode()
    def rss():
        for line in open("/proc/self/status"):
            if line.startswith("VmRSS"):
                return int(line.split()[1])
    def cycle():
        c = f["fmi2Instantiate"](b"m", 1, md.guid.encode(), res, ctypes.byref(defaultCallbacks),
                                 0, 0)
        assert c
        f["fmi2SetupExperiment"](c, 0, 0.0, 0.0, 0, 0.0)
        f["fmi2EnterInitializationMode"](c)
        f["fmi2ExitInitializationMode"](c)
        assert f["fmi2DoStep"](c, 0.0, 5e-5, 1) == 0
        f["fmi2Terminate"](c)
        f["fmi2FreeInstance"](c)
    for _ in range(500):  # the allocator's pools fill first: a leak is what goes on after
        cycle()
    r0 = rss()
    for _ in range(500):
        cycle()
    print((rss() - r0) / 500)
""")


@pytest.mark.parametrize("kind, most_kb", [
    pytest.param("python", 1.0, marks=pytest.mark.slow),  # an interpreter's allocations
    ("native", 0.05),  # i.e. nothing: RSS moves in 4 kB pages (one instance > 2 kB)
])
@pytest.mark.parametrize("block", BLOCK_NAMES)
def test_500_instantiations_leave_memory_flat(fmus, kind, most_kb, block):
    proc = subprocess.run([sys.executable, "-c", MEMORY_SCRIPT, str(fmus / f"{block}.fmu"),
                           block], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    growth_kb = float(proc.stdout.split()[-1])
    print(f"{kind} {block}: {growth_kb:.3f} kB per instantiate/free cycle")
    assert growth_kb <= most_kb


EXIT_SCRIPT = textwrap.dedent("""
    import sys
    from maglev_cosim.cosim.fmu import Fmu
    for copy in range(int(sys.argv[2])):  # each Fmu() extracts anew: a library copy each
        for name in ("Plant", "Controller", "CurrentLoop"):
            fmu = Fmu(f"{sys.argv[1]}/{name}.fmu")
            for k in range(2):
                inst = fmu.instantiate(f"{name}{k}")
                inst.setup()
                for j in range(20):
                    inst.step(j * 5e-5, 5e-5)
                inst.free()
    print("ok")
""")


def test_pythonfmu_exit_destructor_is_disarmed(fmu_dir):
    from maglev_cosim.fmi.build import elf_symbol_offset

    for block in BLOCK_NAMES:
        with zipfile.ZipFile(fmu_dir / f"{block}.fmu") as z:
            lib = z.read("binaries/linux64/pythonfmu-export.so")
        off = elf_symbol_offset(lib, "finalizePythonInterpreter")
        assert lib[off:off + 5] == bytes.fromhex("f30f1efac3")  # endbr64; ret


@pytest.mark.slow
@pytest.mark.parametrize("copies, runs", [(1, 50), (4, 15)])
def test_processes_that_load_run_and_free_the_fmus_exit_cleanly(fmu_dir, copies, runs):
    for run in range(runs):
        proc = subprocess.run([sys.executable, "-c", EXIT_SCRIPT, str(fmu_dir), str(copies)],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0 and proc.stdout.strip() == "ok", (run, proc.stderr)
        assert "corrupted" not in proc.stderr and "double free" not in proc.stderr


# ---------------------------------------------------------------- bad input
def refused(fmu_dir, block, start=None, inputs=None, steps=((0.0, None),), match=""):
    """Run until a call fails; return (status, message); the test process survives."""
    inst = Fmu(fmu_dir / f"{block}.fmu").instantiate("bad", logging=True)
    try:
        with pytest.raises(FmuError) as err:
            inst.setup(start_values=start or {})
            inst.set(inputs or {})
            for t, dt in steps:
                inst.step(t, dt if dt is not None else BLOCKS[block].default_step)
        assert re.search(match, " ".join(inst.messages)), inst.messages
        return err.value.status
    finally:
        inst.free()


@pytest.mark.parametrize("block, name, value, match", [
    ("Plant", "M", 0.0, r"Plant: M = 0.0 must be > 0.0 kg"),
    ("Plant", "M", -200.0, r"Plant: M = -200.0 must be > 0.0 kg"),
    ("Plant", "A", 0.0, r"Plant: A = 0.0 must be > 0.0 m2"),
    ("Plant", "J_alpha", math.nan, r"Plant: J_alpha = nan is not finite"),
    ("Plant", "R", math.inf, r"Plant: R = inf is not finite"),
    ("Controller", "Kp_z", -1.0, r"Controller: Kp_z = -1.0 must be >= 0.0"),
    ("Controller", "Ts", 0.0, r"Controller: Ts = 0.0 must be > 0.0 s"),
    ("CurrentLoop", "Kp", -168.0, r"CurrentLoop: Kp = -168.0 must be > 0.0 V/A"),
    ("CurrentLoop", "V_max", math.nan, r"CurrentLoop: V_max = nan is not finite"),
    ("Controller", "structure", 2, r"Controller: structure = 2 must be <= 1"),
])
def test_parameter_out_of_range_is_fmi2error(fmus, block, name, value, match):
    assert refused(fmus, block, start={name: value}, match=match) == 3


def test_catcher_not_below_landing_gap_is_fmi2error(fmus):
    status = refused(fmus, "Plant", start={"gap_min": 0.02},
                     match=r"Plant: gap_min = 0.02 must be below gap_land = 0.011 m")
    assert status == 3


@pytest.mark.parametrize("block, name", [("Plant", "v[2]"), ("Plant", "rail[4]"),
                                         ("Controller", "gap[1]"), ("CurrentLoop", "i[3]")])
def test_non_finite_input_is_fmi2error(fmus, block, name):
    status = refused(fmus, block, inputs={name: math.nan},
                     match=rf"{block}: input {re.escape(name)} = nan is not finite")
    assert status == 3


@pytest.mark.parametrize("block", BLOCK_NAMES)
def test_step_size_not_positive_is_fmi2error(fmus, block):
    for dt in (0.0, -5e-5):
        assert refused(fmus, block, steps=((0.0, dt),),
                       match=rf"{block}: step size {dt!r} s must be positive") == 3


@pytest.mark.parametrize("block", BLOCK_NAMES)
def test_do_step_at_the_wrong_communication_point_is_fmi2error(fmus, block):
    dt = BLOCKS[block].default_step
    status = refused(fmus, block, steps=((0.0, dt), (3 * dt, dt)),
                     match=rf"{block}: doStep at t = {3 * dt!r} s, but the FMU is at t = "
                           rf"{dt!r} s")
    assert status == 3


@pytest.mark.parametrize("block, name, value", [("Plant", "M", 150.0),
                                                ("CurrentLoop", "Ts", 1e-4)])
def test_fixed_parameter_cannot_change_during_a_run(fmus, block, name, value):
    inst = Fmu(fmus / f"{block}.fmu").instantiate("fixed", logging=True)
    try:
        inst.setup()
        with pytest.raises(FmuError) as err:
            inst.set({name: value})
        assert err.value.status == 3
        assert f"{block}: {name} = {value!r} is a fixed parameter" in " ".join(inst.messages)
    finally:
        inst.free()


def test_orchestrator_names_component_variable_and_value(system_ssp):
    with pytest.raises(CosimError, match=r"component Controller: Kp_alpha = -5.0 refused.*"
                                         r"Kp_alpha = -5.0 must be >= 0.0"):
        Simulation(system_ssp, parameters={"Controller.Kp_alpha": -5.0}).run(stop_time=0.01)
    with pytest.raises(CosimError, match=r"component Plant: .*rail\[2\] = inf"):
        Simulation(system_ssp, parameters={"Plant.rail[2]": math.inf}).run(stop_time=0.01)


@pytest.mark.parametrize("block", BLOCK_NAMES)
def test_step_too_large_is_refused_quickly(fmus, block):
    status = refused(fmus, block, steps=((0.0, 1e6),), match=rf"{block}: step size 1000000.0")
    assert status == 3


@pytest.mark.parametrize("block", BLOCK_NAMES)
def test_do_step_before_initialization_is_fmi2error(fmus, block):
    inst = Fmu(fmus / f"{block}.fmu").instantiate("early", logging=True)
    try:
        with pytest.raises(FmuError) as err:
            inst.step(0.0, BLOCKS[block].default_step)
        assert err.value.status == 3
        assert "doStep before fmi2ExitInitializationMode" in " ".join(inst.messages)
    finally:
        inst.free()


# ------------------------------------------------- regressions from review
@pytest.mark.parametrize("block, start, inputs", [
    ("Plant", {"z0": 8e-3}, {"v[1]": 30.0}), *[(b, *WARMUP[b]) for b in BLOCK_NAMES]])
def test_set_fmu_state_recovers_from_an_error(fmus, block, start, inputs):
    dt = BLOCKS[block].default_step
    inst = Fmu(fmus / f"{block}.fmu").instantiate("recover", logging=True)
    try:
        inst.setup(start_values=start, inputs=inputs)
        run_steps(inst, block, 10)
        state = inst.slave.getFMUstate()
        want = run_steps(inst, block, 10, 10 * dt)
        inst.slave.setFMUstate(state)
        with pytest.raises(FmuError):
            inst.step(10 * dt, 1e6)  # refused: too large
        with pytest.raises(FmuError, match="not stepping after an error"):
            inst.step(10 * dt, dt)
        inst.slave.setFMUstate(state)
        inst.failed = False
        assert run_steps(inst, block, 10, 10 * dt) == want
        inst.slave.freeFMUstate(state)
        assert state.value is None  # FMI 2.0: freed states are NULL
    finally:
        inst.free()


def test_boolean_and_string_calls_are_errors_not_fatal(fmus):
    inst = Fmu(fmus / "CurrentLoop.fmu").instantiate("types", logging=True)
    try:
        inst.setup()
        for call in (lambda: inst.slave.getBoolean([0]), lambda: inst.slave.getString([1]),
                     lambda: inst.slave.setBoolean([0], [True]),
                     lambda: inst.slave.setString([1], ["x"])):
            with pytest.raises(Exception, match="status 3"):
                call()
        assert "CurrentLoop: value reference 0 is not a Boolean variable" in inst.messages
        # still alive: get works, and a reset clears the error
        inst.slave.reset()
        inst.setup()
        assert inst.get(["v[1]"]) == [0.0]
        inst.failed = False
    finally:
        inst.free()


@pytest.mark.parametrize("block, inputs", [
    ("Controller", {f"gap[{n}]": 6e-3 for n in range(1, 5)}),
    ("CurrentLoop", {f"i_ref[{n}]": 3.0 for n in range(1, 5)})])
def test_sampled_block_starts_at_the_start_time(fmus, block, inputs):
    def run(t0):
        inst = Fmu(fmus / f"{block}.fmu").instantiate(f"t{t0}")
        try:
            inst.setup(start_time=t0, inputs=inputs)
            return run_steps(inst, block, 12, t0)
        finally:
            inst.free()

    assert run(1.0) == run(0.0)


def test_outputs_in_initialization_mode_follow_the_inputs(fmus):
    inst = Fmu(fmus / "Controller.fmu").instantiate("initmode")
    try:
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        inst.set({f"gap[{n}]": 5e-3 for n in range(1, 5)})
        assert inst.get(["z_est"]) == [5e-3]
        inst.slave.exitInitializationMode()
        assert inst.get(["z_est"]) == [5e-3]
    finally:
        inst.free()


def test_a_pooled_instance_starts_fresh(fmu_dir):
    fmu = Fmu(fmu_dir / "CurrentLoop.fmu")
    a = fmu.instantiate("first")
    a.setup(start_values={"Kp": 100.0}, inputs={"i_ref[1]": 1.0})
    run_steps(a, "CurrentLoop", 100)
    a.free()
    b = fmu.instantiate("second")  # the shim hands out the freed one, reset
    try:
        from fmpy.fmi2 import fmi2LastSuccessfulTime

        assert b.slave.getRealStatus(fmi2LastSuccessfulTime) == 0.0
        assert b.get(["Kp", "i_ref[1]", "v[1]", "steps"]) == [168.0, 0.0, 0.0, 0]
    finally:
        b.free()
