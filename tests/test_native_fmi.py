"""The native twins (fmi/native/fmi2_layer.c over each block's C model) as FMI tools see
them, and against the Python FMUs: the same model description, the same statuses and
messages call for call, the same numbers bit for bit.

The lifecycle and bad-input tests they share with the Python FMUs (validation, instances,
reset, states, refusals, the C host, memory) are tests/test_fmi.py's, run there on both
kinds (its `fmus` fixture).  Here: what only the twins have (sources and their rebuild,
exported symbols, the host's allocator, the serialized state's layout) and the
comparisons with the Python FMU.  A foreign or damaged state blob is also the twins'
alone: they refuse it with fmi2Error and go on, where a Python FMU fails with fmi2Fatal
(PythonFMU's fmi2DeSerializeFMUstate raises on it) and is dead after it."""

import ctypes
import math
import random
import shutil
import struct
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from fmpy import extract

from maglev_cosim.cosim.fmu import Fmu
from maglev_cosim.ems.system import INTERFACES as BLOCKS
from maglev_cosim.errors import BuildError
from tests.helpers import bits, input_sequence, run_fmu
from tests.test_fmi import WARMUP

HERE = Path(__file__).resolve().parent
BLOCK_NAMES = list(BLOCKS)


@pytest.fixture(params=BLOCK_NAMES)
def block(request, native_dir):
    if not (native_dir / f"{request.param}.fmu").exists():
        pytest.skip(f"no native {request.param} FMU (its C model is not there yet)")
    return request.param


def need(native_dir, name):
    if not (native_dir / f"{name}.fmu").exists():
        pytest.skip(f"no native {name} FMU (its C model is not there yet)")
    return native_dir / f"{name}.fmu"


def md(path):
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def serialized_state(path, name):
    """A new instance's state after setup, serialized."""
    inst = Fmu(path).instantiate(name)
    try:
        inst.setup()
        return inst.slave.serializeFMUstate(inst.slave.getFMUstate())
    finally:
        inst.free()


# ------------------------------------------------------------ the archive
def test_model_description_is_the_python_fmus_but_guid_tool_and_sources(native_dir, fmu_dir,
                                                                        block):
    native, python = md(native_dir / f"{block}.fmu"), md(fmu_dir / f"{block}.fmu")
    assert native.get("generationTool") == "maglev-cosim native twin (gcc)"
    assert native.get("guid") != python.get("guid")
    files = native.find("CoSimulation/SourceFiles")
    names = [f.get("name") for f in files]
    with zipfile.ZipFile(native_dir / f"{block}.fmu") as z:
        assert all(f"sources/{n}" in z.namelist() for n in names)
    native.find("CoSimulation").remove(files)
    for root in (native, python):
        del root.attrib["guid"], root.attrib["generationTool"]
        for el in root.iter():  # the layout's whitespace
            el.text = (el.text or "").strip() or None
            el.tail = (el.tail or "").strip() or None
    assert ET.tostring(native) == ET.tostring(python)


def test_archive_holds_binary_sources_and_documentation(native_dir, fmu_dir, block):
    with zipfile.ZipFile(native_dir / f"{block}.fmu") as z:
        names = z.namelist()
        for info in z.infolist():
            assert info.external_attr >> 16 & 0o170000 == 0o100000, info.filename
            assert info.external_attr >> 16 & 0o777 in (0o644, 0o755), info.filename
        header = z.read(f"sources/{block}_vars.h").decode()
    with zipfile.ZipFile(fmu_dir / f"{block}.fmu") as z:
        docs = sorted(n for n in z.namelist() if n.startswith("documentation/"))
    assert {n.split("/")[1] for n in names if n.startswith("binaries/")} == {"linux64"}
    assert f"binaries/linux64/{block}.so" in names
    assert {"sources/fmi2_layer.c", "sources/model.h"} <= set(names)
    assert sorted(n for n in names if n.startswith("documentation/")) == docs
    assert f'#define MODEL_GUID "{md(native_dir / f"{block}.fmu").get("guid")}"' in header


def test_the_same_sources_give_the_same_fmu(native_dir, tmp_path):
    from maglev_cosim.ems.build import NATIVE_SOURCES, specs
    from maglev_cosim.fmi.native_build import build_native_fmu
    from tests.helpers import ROOT

    need(native_dir, "CurrentLoop")
    docs = next(s.documentation for s in specs(ROOT / "fmus") if s.name == "CurrentLoop")
    again = build_native_fmu(BLOCKS["CurrentLoop"], NATIVE_SOURCES["CurrentLoop"], tmp_path,
                             docs)
    assert again.read_bytes() == (native_dir / "CurrentLoop.fmu").read_bytes()


def test_a_missing_compiler_is_a_build_error(monkeypatch, tmp_path):
    from maglev_cosim.fmi import native_build
    from maglev_cosim.model.current_loop_interface import CURRENT_LOOP

    monkeypatch.setattr(native_build.shutil, "which", lambda name: None)
    with pytest.raises(BuildError, match=r"no C compiler \(gcc\) found"):
        native_build.build_native_fmu(CURRENT_LOOP, ["current_loop.c"], tmp_path)


def test_only_the_fmi_functions_are_exported(native_dir, tmp_path):
    """Two native FMUs loaded with RTLD_GLOBAL must not share model symbols."""
    libs = []
    for name in BLOCK_NAMES:
        if (native_dir / f"{name}.fmu").exists():
            d = extract(str(native_dir / f"{name}.fmu"), str(tmp_path / name))
            libs.append(ctypes.CDLL(f"{d}/binaries/linux64/{name}.so", mode=ctypes.RTLD_GLOBAL))
    assert libs
    for lib in libs:
        assert lib.fmi2DoStep and lib.fmi2Instantiate
        for hidden in ("model_step", "model_init", "MODEL_SIZE", "sampled_step"):
            with pytest.raises(AttributeError):
                getattr(lib, hidden)


def has_fma():
    try:
        return " fma " in Path("/proc/cpuinfo").read_text().replace("\n", " ")
    except OSError:
        return False


@pytest.mark.parametrize("flags", [
    ["-O2"],
    # an importer's flags that would fuse multiply-adds: the units' pragma keeps them apart
    pytest.param(["-O2", "-mfma", "-ffp-contract=fast"],
                 marks=pytest.mark.skipif(not has_fma(), reason="no FMA on this CPU")),
])
@pytest.mark.parametrize("name", ["Plant", "CurrentLoop"])
def test_the_shipped_sources_rebuild_the_fmu_bit_for_bit(native_dir, tmp_path, name, flags):
    """What an importer does with a source FMU: compile the listed files, nothing else."""
    import fmpy

    path = need(native_dir, name)
    d = Path(extract(str(path), str(tmp_path / "fmu")))
    units = [f.get("name") for f in md(path).find("CoSimulation/SourceFiles")]
    lib = d / "binaries" / "linux64" / f"{name}.so"
    lib.unlink()
    subprocess.run(["gcc", "-shared", "-fPIC", *flags,
                    f"-I{Path(fmpy.__file__).parent / 'c-code'}", f"-I{d / 'sources'}",
                    *[str(d / "sources" / u) for u in units], "-o", str(lib), "-lm"],
                   check=True)
    seq = input_sequence(name, 200, seed=2)
    rebuilt = run_fmu_dir(d, path, name, seq)
    shipped = run_fmu(path, name, seq, BLOCKS[name].default_step, {})
    assert [bits(r) for r in rebuilt] == [bits(r) for r in shipped]


@pytest.mark.slow
def test_fmpy_builds_the_source_fmu(native_dir, tmp_path):
    from fmpy.build import build_platform_binary

    if shutil.which("cmake") is None:
        pytest.skip("FMPy's build needs cmake")
    path = need(native_dir, "Controller")
    d = Path(extract(str(path), str(tmp_path / "fmu")))
    (d / "binaries" / "linux64" / "Controller.so").unlink()
    (tmp_path / "build").mkdir()
    build_platform_binary(d, tmp_path / "build")
    seq = input_sequence("Controller", 200, seed=4)
    assert [bits(r) for r in run_fmu_dir(d, path, "Controller", seq)] == \
        [bits(r) for r in run_fmu(path, "Controller", seq, BLOCKS["Controller"].default_step, {})]


def run_fmu_dir(unzip_dir, path, block, seq):
    fmu = Fmu(path, unzip_dir=unzip_dir)
    inst = fmu.instantiate("rebuilt")
    names = [v.name for v in BLOCKS[block].outputs]
    try:
        inst.setup(inputs=seq[0])
        out = []
        for k, u in enumerate(seq):
            inst.set(u)
            inst.step(k * BLOCKS[block].default_step, BLOCKS[block].default_step)
            out.append(inst.get(names))
        return out
    finally:
        inst.free()


# ------------------------------------------------- the same numbers as the Python FMU
@pytest.mark.parametrize("seed", [1, 2])
def test_stepped_by_fmpy_like_the_python_fmu_bit_for_bit(native_dir, fmu_dir, block, seed):
    dt = BLOCKS[block].default_step
    start = WARMUP[block][0]
    seq = input_sequence(block, 200, seed)
    native = run_fmu(native_dir / f"{block}.fmu", block, seq, dt, start)
    python = run_fmu(fmu_dir / f"{block}.fmu", block, seq, dt, start)
    for k, (a, b) in enumerate(zip(native, python, strict=True)):
        assert bits(a) == bits(b), k


def run_variable_steps(path, block, seed, t0):
    """Random inputs at random communication steps (fractions and multiples of the
    period, and the stop time shortening the last one), tunable changes mid-run."""
    itf = BLOCKS[block]
    rnd = random.Random(seed)
    ts = itf.default_step
    tunable = [v for v in itf.parameters if v.variability == "tunable" and v.type == "Real"]
    inst = Fmu(path).instantiate("var")
    outs = [v.name for v in itf.outputs]
    rows = []
    try:
        seq = input_sequence(block, 300, seed)
        inst.setup(start_time=t0, start_values=WARMUP[block][0], inputs=seq[0])
        t, stop = t0, t0 + 150 * ts
        for u in seq:
            dt = min(ts * rnd.choice((1, 1, 0.5, 0.25, 1 / 3, 2, 3, rnd.uniform(0.05, 4))),
                     stop - t)
            if dt <= 0:
                break
            inst.set(u)
            if tunable and rnd.random() < 0.05:
                v = rnd.choice(tunable)
                inst.set({v.name: v.start * rnd.uniform(0.5, 1.5) if v.start else 0.1})
            inst.step(t, dt)
            t += dt
            rows.append(bits(inst.get(outs)))
    finally:
        inst.free()
    return rows


@pytest.mark.parametrize("seed, t0", [(3, 0.0), (4, 0.0123), (5, 1.0)])
def test_variable_steps_start_times_and_tuning_like_the_python_fmu(native_dir, fmu_dir,
                                                                   block, seed, t0):
    native = run_variable_steps(native_dir / f"{block}.fmu", block, seed, t0)
    python = run_variable_steps(fmu_dir / f"{block}.fmu", block, seed, t0)
    assert native == python


def test_the_native_system_runs_like_the_python_system_bit_for_bit(native_ssp, system_ssp):
    import numpy as np

    from maglev_cosim.cosim.master import Simulation

    native = Simulation(native_ssp).run(stop_time=0.05)
    python = Simulation(system_ssp).run(stop_time=0.05)
    assert native.names == python.names and len(native.data) == len(python.data) > 100
    for n in python.names:
        assert np.array_equal(native[n], python[n], equal_nan=True), n


# --------------------------------------------- statuses and messages, call for call
class Raw:
    """Raw FMI calls on an instance: each returns (status, values) and the messages
    logged during it are collected per call."""

    def __init__(self, path, block):
        self.itf = BLOCKS[block]
        self.vr = {v.name: k for k, v in enumerate(self.itf.variables)}
        self.vr["time"] = len(self.itf.variables)  # the independent variable, after them
        self.inst = Fmu(path).instantiate("raw", logging=True)
        self.dll, self.c = self.inst.slave.dll, self.inst.slave.component
        self.states = {}

    def free(self):
        self.inst.failed = True  # no fmi2Terminate: a call sequence may end anywhere
        self.inst.free()

    def _vrs(self, names):
        vrs = [self.vr[n] if isinstance(n, str) else n for n in names]
        return (ctypes.c_uint * len(vrs))(*vrs), len(vrs)

    def call(self, op, *args):
        before = len(self.inst.messages)
        d, c = self.dll, self.c
        values = None
        if op == "setup":
            st = d.fmi2SetupExperiment(c, 0, ctypes.c_double(0.0), ctypes.c_double(args[0]), 0,
                                       ctypes.c_double(0.0))
        elif op == "enter":
            st = d.fmi2EnterInitializationMode(c)
        elif op == "exit":
            st = d.fmi2ExitInitializationMode(c)
        elif op == "step":
            st = d.fmi2DoStep(c, ctypes.c_double(args[0]), ctypes.c_double(args[1]), 1)
        elif op == "reset":
            st = d.fmi2Reset(c)
        elif op in ("getReal", "getInteger", "getBoolean"):
            vrs, n = self._vrs(args[0])
            ctype = ctypes.c_double if op == "getReal" else ctypes.c_int
            buf = (ctype * n)()
            st = getattr(d, f"fmi2{op[0].upper()}{op[1:]}")(c, vrs, n, buf)
            values = bits(list(buf))
        elif op in ("setReal", "setInteger", "setBoolean"):
            vrs, n = self._vrs([name for name, _ in args[0]])
            ctype = ctypes.c_double if op == "setReal" else ctypes.c_int
            buf = (ctype * n)(*[v for _, v in args[0]])
            st = getattr(d, f"fmi2{op[0].upper()}{op[1:]}")(c, vrs, n, buf)
        elif op == "getString":
            vrs, n = self._vrs(args[0])
            buf = (ctypes.c_char_p * n)()
            st = d.fmi2GetString(c, vrs, n, buf)
        elif op == "setString":
            vrs, n = self._vrs(args[0])
            st = d.fmi2SetString(c, vrs, n, (ctypes.c_char_p * n)(*[b"x"] * n))
        elif op == "getState":
            s = ctypes.c_void_p()
            st = d.fmi2GetFMUstate(c, ctypes.byref(s))
            self.states[args[0]] = s
        elif op == "setState":
            st = d.fmi2SetFMUstate(c, self.states[args[0]])
        elif op == "roundTrip":  # serialize, free, deserialize the named state
            s = self.states[args[0]]
            size = ctypes.c_size_t()
            st = d.fmi2SerializedFMUstateSize(c, s, ctypes.byref(size))
            blob = (ctypes.c_char * size.value)()
            st = max(st, d.fmi2SerializeFMUstate(c, s, blob, size))
            st = max(st, d.fmi2FreeFMUstate(c, ctypes.byref(s)))
            new = ctypes.c_void_p()
            st = max(st, d.fmi2DeSerializeFMUstate(c, blob, size, ctypes.byref(new)))
            self.states[args[0]] = new
        elif op == "lastTime":
            t = ctypes.c_double()
            st = d.fmi2GetRealStatus(c, 2, ctypes.byref(t))
            values = [t.value]
        elif op == "status":
            st = d.fmi2GetStatus(c, 0, ctypes.byref(ctypes.c_int()))
        else:
            raise ValueError(op)
        return st, values, self.inst.messages[before:]


def scenario_ops(block):
    """Call sequences that take every path of slave.py, built from the declaration."""
    itf = BLOCKS[block]
    ts = itf.default_step
    outs = [v.name for v in itf.outputs if v.type == "Real"]
    ints = [v.name for v in itf.outputs if v.type == "Integer"]
    real_in = [v.name for v in itf.inputs if v.type == "Real"]
    tunable = [v for v in itf.parameters if v.variability == "tunable" and v.type == "Real"]
    fixed = [v for v in itf.parameters if v.variability == "fixed" and v.type == "Real"]
    bounded = [v for v in itf.parameters if v.min is not None]
    int_params = [v for v in itf.parameters if v.type == "Integer"]
    start, inputs = WARMUP[block]
    setup = ([("setup", 0.0)] + [("setReal", [(k, v)]) for k, v in start.items()]
             + [("enter",), ("setReal", list(inputs.items())), ("exit",)])
    run = [("step", k * ts, ts) for k in range(5)] + [("getReal", outs), ("getInteger", ints)]
    s = {}
    s["normal"] = setup + run + [("getReal", outs), ("lastTime",), ("status",)]
    s["init mode follows inputs"] = [
        ("setup", 0.0), ("enter",), ("getReal", outs),
        ("setReal", [(n, 1e-3 * (k + 5)) for k, n in enumerate(real_in)]),
        ("getReal", outs), ("getInteger", ints), ("exit",), ("getReal", outs)]
    s["bad references and types"] = setup + [
        ("getReal", [outs[0], 10_000]), ("getInteger", [outs[0]]), ("getReal", [ints[-1]]),
        ("setReal", [(outs[0], 1.0)]), ("getBoolean", [0]), ("getString", [1]),
        ("setBoolean", [(0, 1)]), ("setString", [1]), ("step", 0.0, ts), ("reset",)] + setup + run
    s["non-finite input"] = setup + [
        ("setReal", [(real_in[0], math.nan), (real_in[-1], 0.5)]), ("getReal", real_in),
        ("setReal", [(real_in[1], -math.inf)]), ("step", 0.0, ts), ("getReal", outs)]
    s["bad steps"] = setup + [("step", 0.0, 0.0)]
    s["negative step"] = setup + [("step", 0.0, -ts)]
    s["huge step"] = setup + [("step", 0.0, 1e6), ("getReal", outs), ("lastTime",)]
    s["wrong communication point"] = setup + [("step", 0.0, ts), ("step", 3 * ts, ts),
                                              ("step", ts, ts)]
    s["close enough communication point"] = setup + [("step", 1e-12, ts),
                                                     ("step", ts * (1 + 1e-10), ts)]
    s["step before initialization"] = [("step", 0.0, ts), ("setup", 0.0), ("enter",),
                                       ("exit",), ("step", 0.0, ts)]
    s["states"] = setup + [("step", 0.0, ts), ("getState", "a"), ("step", ts, ts),
                           ("getReal", outs), ("step", 2 * ts, 1e6), ("setState", "a"),
                           ("step", ts, ts), ("getReal", outs), ("roundTrip", "a"),
                           ("setState", "a"), ("step", ts, ts), ("getReal", outs),
                           ("getInteger", ints)]
    s["state before initialization"] = [("setup", 0.0), ("getState", "b"), ("enter",),
                                        ("exit",), ("step", 0.0, ts), ("setState", "b"),
                                        ("step", 0.0, ts), ("exit",), ("step", 0.0, ts)]
    if bounded:
        v = bounded[0]
        bad = v.min - 1.0 if v.type == "Real" else int(v.min) - 1
        op = "setReal" if v.type == "Real" else "setInteger"
        s["parameter out of range"] = [("setup", 0.0), (op, [(v.name, bad)]),
                                       ("getReal" if v.type == "Real" else "getInteger",
                                        [v.name]), ("enter",), ("exit",), ("getReal", outs),
                                       ("step", 0.0, ts)]
        s["parameter not finite"] = [("setup", 0.0), ("setReal", [(p.name, math.inf)
                                                                  for p in itf.parameters
                                                                  if p.type == "Real"][:2]),
                                     ("exit",), ("step", 0.0, ts)]
    if fixed:
        s["fixed parameter during a run"] = setup + [("setReal", [(fixed[0].name, 1.5)]),
                                                     ("step", 0.0, ts)]
    if tunable:
        v = tunable[0]
        s["tunable parameter during a run"] = setup + run[:2] + [
            ("setReal", [(v.name, v.start * 1.25 if v.start else 0.5)]), ("getReal", outs),
            ("step", 2 * ts, ts), ("getReal", outs),
            ("setReal", [(v.name, (v.min if v.min is not None else -1e300) - 1.0)]),
            ("getReal", [v.name]), ("step", 3 * ts, ts)]
    for v in int_params:
        s[f"integer parameter {v.name}"] = [
            ("setup", 0.0), ("setInteger", [(v.name, int(v.max) + 1 if v.max is not None
                                             else -1)]),
            ("setReal", [(v.name, 0.0)]), ("getInteger", [v.name]), ("exit",)]
        s[f"integer parameter {v.name} in range"] = [
            ("setup", 0.0), ("setInteger", [(v.name, int(v.start))]), ("enter",), ("exit",),
            ("step", 0.0, ts), ("getInteger", ints + [v.name])]
    s["reset recovers"] = setup + [("step", 0.0, 0.0), ("reset",), ("lastTime",)] + setup + run
    s["start time"] = [("setup", 0.0123), ("enter",), ("exit",), ("step", 0.0123, ts),
                       ("getReal", outs), ("step", 0.0123 + ts, ts / 3), ("getReal", outs)]
    s["time"] = [("getReal", ["time"]), ("setup", 0.0123), ("getReal", ["time"]), ("enter",),
                 ("getReal", ["time", outs[0]]), ("exit",), ("getReal", ["time"]),
                 ("step", 0.0123, ts), ("getReal", [outs[0], "time"]),
                 ("step", 0.0123 + ts, ts / 3), ("getState", "t"), ("getReal", ["time"]),
                 ("step", 0.0123 + ts + ts / 3, ts), ("setState", "t"), ("getReal", ["time"]),
                 ("getInteger", ["time"]), ("setInteger", [("time", 1)]),
                 ("setReal", [("time", 0.5), (real_in[0], 1e-3)]), ("getReal", ["time"]),
                 ("step", 0.0123 + ts + ts / 3, ts), ("reset",), ("getReal", ["time"])]
    return s


@pytest.mark.parametrize("name, scenario", [(b, s) for b in BLOCK_NAMES for s in scenario_ops(b)])
def test_statuses_values_and_messages_are_the_python_fmus_call_for_call(native_dir, fmu_dir,
                                                                        name, scenario):
    need(native_dir, name)
    ops = scenario_ops(name)[scenario]
    got = {}
    for kind, path in (("native", native_dir), ("python", fmu_dir)):
        raw = Raw(path / f"{name}.fmu", name)
        try:
            got[kind] = [(op, raw.call(*op)) for op in ops]
        finally:
            raw.free()
    for (op, a), (_, b) in zip(got["native"], got["python"], strict=True):
        assert a == b, op


# ------------------------------------------------------- the twins' own state handling
def test_foreign_and_damaged_states_are_refused(native_dir, fmu_dir, block):
    inst = Fmu(native_dir / f"{block}.fmu").instantiate("foreign", logging=True)
    other = Fmu(native_dir / f"{block}.fmu").instantiate("other")
    try:
        inst.setup()
        other.setup()
        good = inst.slave.serializeFMUstate(inst.slave.getFMUstate())
        blobs = [serialized_state(fmu_dir / f"{block}.fmu", "py"), good[:-1], good + b"x",
                 b"\0" * len(good), bytes([good[0] ^ 1]) + good[1:]]
        for name in BLOCK_NAMES:  # another native FMU's state, padded to this size
            if name != block and (native_dir / f"{name}.fmu").exists():
                theirs = serialized_state(native_dir / f"{name}.fmu", "o")
                blobs.append((theirs + b"\0" * len(good))[:len(good)])
        for blob in blobs:
            with pytest.raises(Exception, match="status 3"):
                inst.slave.deSerializeFMUstate(blob)
        assert "is not a serialized state" in " ".join(inst.messages) or \
            "are not a serialized state" in " ".join(inst.messages)
        state = other.slave.getFMUstate()  # another instance's state object
        with pytest.raises(Exception, match="status 3"):
            inst.slave.setFMUstate(state)
        assert "not an FMU state of this instance" in inst.messages[-1]
        other.slave.freeFMUstate(state)
        inst.step(0.0, BLOCKS[block].default_step)  # still alive, not failed
    finally:
        inst.free()
        other.free()


def test_instantiate_refuses_a_wrong_guid_and_model_exchange(native_dir, block):
    fmu = Fmu(native_dir / f"{block}.fmu")
    inst = fmu.instantiate("ok", logging=True)  # its logger, for the refusals' messages
    try:
        f = inst.slave.dll.fmi2Instantiate
        f.restype = ctypes.c_void_p
        cb = ctypes.byref(inst._callbacks)
        guid = fmu.md.guid.encode()
        assert f(b"x", 0, guid, b"", cb, 0, 0) is None  # fmi2ModelExchange
        assert f(b"x", 1, b"{not-this-one}", b"", cb, 0, 0) is None
        assert f(b"x", 1, None, b"", cb, 0, 0) is None
        msgs = " ".join(inst.messages)
        assert "for co-simulation only" in msgs and "GUID {not-this-one} is not" in msgs
        c = f(None, 1, guid, None, None, 0, 0)  # no callbacks at all: calloc and free
        assert c is not None
        inst.slave.dll.fmi2FreeInstance(ctypes.c_void_p(c))
    finally:
        inst.free()


# ------------------------------------------------------------------ memory
ALLOC_SCRIPT = """
import ctypes, pathlib, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackFunctions, fmi2CallbackAllocateMemoryTYPE,
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackLoggerTYPE)
path, name = sys.argv[1], sys.argv[2]
d = extract(path)
md = read_model_description(path)
f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=name)._functions
libc = ctypes.CDLL(None)
libc.calloc.restype = ctypes.c_void_p
libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]
live = {}
def alloc(n, size):
    p = libc.calloc(n, size)
    live[p] = n * size
    return p
def release(p):
    if p:
        del live[p]
        libc.free(p)
cb = fmi2CallbackFunctions()
cb.logger = fmi2CallbackLoggerTYPE(lambda *a: None)
cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(alloc)
cb.freeMemory = fmi2CallbackFreeMemoryTYPE(release)
c = f["fmi2Instantiate"](b"m", 1, md.guid.encode(), b"", ctypes.byref(cb), 0, 0)
assert c and live
f["fmi2SetupExperiment"](c, 0, 0.0, 0.0, 0, 0.0)
f["fmi2EnterInitializationMode"](c)
f["fmi2ExitInitializationMode"](c)
s1, s2 = ctypes.c_void_p(), ctypes.c_void_p()
assert f["fmi2GetFMUstate"](c, ctypes.byref(s1)) == 0
assert f["fmi2GetFMUstate"](c, ctypes.byref(s2)) == 0  # left for fmi2FreeInstance
assert f["fmi2DoStep"](c, 0.0, 5e-5, 1) == 0
assert f["fmi2FreeFMUstate"](c, ctypes.byref(s1)) == 0 and not s1.value
n = len(live)
f["fmi2FreeInstance"](c)
print(n, len(live))
"""


def test_every_allocation_goes_through_the_host_and_is_freed(native_dir, block):
    proc = subprocess.run([sys.executable, "-c", ALLOC_SCRIPT, str(native_dir / f"{block}.fmu"),
                           block], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    during, after = map(int, proc.stdout.split())
    assert during >= 3 and after == 0


def test_the_serialized_state_carries_the_guid(native_dir, block):
    blob = serialized_state(native_dir / f"{block}.fmu", "g")
    magic, = struct.unpack_from("<Q", blob)
    assert blob[8:8 + 36].decode() == md(native_dir / f"{block}.fmu").get("guid")
    assert magic == 0x4D474C5653544154
