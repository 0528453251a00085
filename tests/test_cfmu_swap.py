"""The swap-test FMUs of tests/cfmu/build_swap.py: valid, named as their tools name things,
and the same laws as the Python blocks they stand in for."""

from __future__ import annotations

import random
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.validation import validate_fmu

from maglev_cosim.model.controller import Controller
from maglev_cosim.model.current_loop import CurrentLoop
from tests.cfmu.build_swap import (
    CONTROL_LAW_PARAMETERS,
    build_current_loop_ma,
    build_minimal_current_loop,
    build_simulink_controller,
    ssv_values,
)

FMI2_ERROR = 3
TS_CONTROLLER = 2e-4
TS_CURRENT = 5e-5
BUILDERS = {
    "CurrentLoopMinimal": build_minimal_current_loop,
    "PidSimulink": build_simulink_controller,
    "CurrentLoopMilliAmps": build_current_loop_ma,
}


@pytest.fixture(scope="session")
def swap_fmus(tmp_path_factory) -> dict[str, tuple[Path, str]]:
    """The three FMUs, built once: {model name: (the .fmu, its extracted folder)}."""
    out = tmp_path_factory.mktemp("swap_fmus")
    fmus = {}
    for name, build in BUILDERS.items():
        path = build(out)
        assert path == out / f"{name}.fmu"
        fmus[name] = (path, extract(str(path), unzipdir=str(out / name)))
    return fmus


class Slave:
    """One instance on FMPy's FMU2Slave, addressed by names, keeping its log messages.

    The logger is a plain ctypes callback (the FMUs format their messages themselves),
    not FMPy's process-wide logger proxy, which other tests' instances rely on."""

    def __init__(self, fmu: tuple[Path, str], name: str = "swap") -> None:
        path, unzip_dir = fmu
        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.messages: list[str] = []
        self._log_fn = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._log_fn
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks.componentEnvironment = None
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir,
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=name)
        self._alive = False

    def _log(self, env, instance, status, category, message) -> None:
        self.messages.append(message.decode(errors="replace"))

    def instantiate(self) -> Slave:
        self.fmu.instantiate(callbacks=self._callbacks)
        self._alive = True
        return self

    def start(self, parameters: dict[str, float], inputs: dict[str, float]) -> None:
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.set({**parameters, **inputs})
        self.fmu.exitInitializationMode()

    def set(self, values: dict[str, float]) -> None:
        self.fmu.setReal([self.vr[n] for n in values], [float(x) for x in values.values()])

    def get(self, names: list[str]) -> list[float]:
        return list(self.fmu.getReal([self.vr[n] for n in names]))

    def close(self) -> None:
        if self._alive:
            self.fmu.freeInstance()  # also unloads the library
            self._alive = False
        else:
            self.fmu.freeLibrary()


def run_slave(fmu, parameters, seq, dt, outputs):
    """Drive an FMU with one input dict per step; the outputs after each step."""
    s = Slave(fmu).instantiate()
    try:
        s.start(parameters, seq[0])
        out = []
        for k, u in enumerate(seq):
            s.set(u)
            s.fmu.doStep(k * dt, dt)
            out.append(s.get(outputs))
    finally:
        s.close()
    return out


def run_model(model, seq, dt, outputs):
    """The plain Python block driven like `run_slave`."""
    names = [v.name for v in model.interface.inputs]
    slots = [[v.name for v in model.interface.outputs].index(n) for n in outputs]
    out = []
    for k, u in enumerate(seq):
        for name, value in u.items():
            model.u[names.index(name)] = value
        model.step(k * dt, dt)
        y = model.outputs()
        out.append([y[j] for j in slots])
    return out


def max_difference(a, b):
    return max(abs(x - y) for ra, rb in zip(a, b, strict=True) for x, y in zip(ra, rb, strict=True))


def model_description(fmu) -> ET.Element:
    with zipfile.ZipFile(fmu[0]) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


# ----------------------------------------------------------------- the packages

@pytest.mark.parametrize("name", list(BUILDERS))
def test_each_fmu_passes_fmpy_validation(swap_fmus, name):
    assert validate_fmu(str(swap_fmus[name][0])) == []
    with zipfile.ZipFile(swap_fmus[name][0]) as z:
        assert f"binaries/linux64/{name}.so" in z.namelist()


def test_minimal_current_loop_has_exactly_the_functional_interface(swap_fmus):
    root = model_description(swap_fmus["CurrentLoopMinimal"])
    got = {sv.get("name"): (sv.get("causality"), sv[0].get("unit"))
           for sv in root.iter("ScalarVariable")}
    want = {"Kp": ("parameter", "V/A"), "V_max": ("parameter", "V")}
    for base, causality, unit in (("i_ref", "input", "A"), ("i", "input", "A"),
                                  ("v", "output", "V")):
        want.update({f"{base}[{n}]": (causality, unit) for n in range(1, 5)})
    assert got == want
    starts = {sv.get("name"): float(sv[0].get("start")) for sv in root.iter("ScalarVariable")
              if sv.get("causality") == "parameter"}
    p = ssv_values("CurrentLoop")
    assert starts == {"Kp": p["Kp"], "V_max": p["V_max"]} == {"Kp": 168.0, "V_max": 150.0}


def test_simulink_controller_follows_grtfmi_conventions(swap_fmus):
    root = model_description(swap_fmus["PidSimulink"])
    cs = root.find("CoSimulation")
    assert root.get("modelName") == cs.get("modelIdentifier") == "PidSimulink"
    assert {k: cs.get(k) for k in ("canBeInstantiatedOnlyOncePerProcess",
                                   "canGetAndSetFMUstate", "canSerializeFMUstate",
                                   "canHandleVariableCommunicationStepSize")} == {
        "canBeInstantiatedOnlyOncePerProcess": "true", "canGetAndSetFMUstate": "false",
        "canSerializeFMUstate": "false", "canHandleVariableCommunicationStepSize": "false"}
    assert root.find("DefaultExperiment").get("stepSize") == "0.0002"
    units = root.find("UnitDefinitions").findall("Unit")
    assert {u.get("name") for u in units} == {"m", "rad", "A"}
    assert all(len(u) == 0 for u in units)  # names only, no BaseUnit
    svs = list(root.iter("ScalarVariable"))
    assert [int(sv.get("valueReference")) for sv in svs] == list(range(1, len(svs) + 1))
    by_causality: dict[str, list[str]] = {}
    for sv in svs:
        by_causality.setdefault(sv.get("causality"), []).append(sv.get("name"))
    assert by_causality == {
        "parameter": [f"Parameters.{p}" for p in CONTROL_LAW_PARAMETERS],
        "input": ["gap[0]", "gap[1]", "gap[2]", "gap[3]", "z_cmd", "alpha_cmd", "beta_cmd"],
        "output": ["i_ref[0]", "i_ref[1]", "i_ref[2]", "i_ref[3]"],
    }
    p = ssv_values("Controller")
    for sv in svs:
        if sv.get("causality") == "parameter":
            assert sv.get("variability") == "tunable"
            assert float(sv[0].get("start")) == p[sv.get("name").removeprefix("Parameters.")]


def test_current_loop_ma_names_and_units(swap_fmus):
    root = model_description(swap_fmus["CurrentLoopMilliAmps"])
    units = {u.get("name"): u.find("BaseUnit").attrib for u in root.iter("Unit")}
    assert units["mA"] == {"A": "1", "factor": "0.001"}
    got = {sv.get("name"): (sv[0].get("unit"), sv[0].get("start"))
           for sv in root.iter("ScalarVariable")}
    assert got["Kp"] == ("V/mA", "0.168") and got["V_max"] == ("V", "150.0")
    assert {n for n in got if n not in ("Kp", "V_max")} == {
        f"{base}_{n}_" for base in ("i_ref", "i", "v") for n in range(1, 5)}
    assert all(got[f"{b}_{n}_"][0] == "mA" for b in ("i_ref", "i") for n in range(1, 5))
    assert all(got[f"v_{n}_"][0] == "V" for n in range(1, 5))


# --------------------------------------------------- the Simulink-style controller

A, B = 0.5, 0.35  # the controller's geometry (a_model, b_model)


def gap_sequence(n: int, seed: int) -> list[dict[str, float]]:
    """Gaps (Python names) that jump between levels every 50 ms with roll, pitch and
    noise, and commands that change with them: the loops run into their limits, the
    references into 0 and i_ref_max, and the integrators into the anti-windup."""
    rnd = random.Random(seed)
    sy, sx = (1, -1, 1, -1), (-1, -1, 1, 1)
    seq = []
    for k in range(n):
        if k % 250 == 0:
            level = rnd.choice([11e-3, 8e-3, 6e-3, 5e-3, 3e-3, 1.5e-3])
            roll, pitch = rnd.uniform(-3e-3, 3e-3), rnd.uniform(-3e-3, 3e-3)
            cmd = {"z_cmd": rnd.choice([5e-3, 4e-3, 8e-3]),
                   "alpha_cmd": rnd.uniform(-1e-3, 1e-3), "beta_cmd": rnd.uniform(-1e-3, 1e-3)}
        u = {f"gap[{j + 1}]": level + sy[j] * B * roll + sx[j] * A * pitch
             + rnd.uniform(-1e-4, 1e-4) for j in range(4)}
        u.update(cmd)
        seq.append(u)
    return seq


def to_simulink(u: dict[str, float]) -> dict[str, float]:
    """Python input names to the FMU's: gap[n] -> gap[n-1]."""
    return {(f"gap[{int(k[4]) - 1}]" if k.startswith("gap[") else k): v for k, v in u.items()}


@pytest.mark.parametrize("overrides, seed", [
    ({}, 1),
    ({}, 2),
    ({"Kp_z": 2000.0, "Ki_alpha": 8000.0, "w_ref": 25.0, "i_beta_max": 3.0, "I_bias": 6.0},
     3),
])
def test_simulink_controller_gives_the_python_control_law(swap_fmus, overrides, seed):
    seq = gap_sequence(2500, seed)  # 0.5 s at 2e-4 s
    parameters = {**ssv_values("Controller"), **overrides, "supervisor": 0, "structure": 0}
    modes = ["i_z", "i_alpha", "i_beta"]
    py = run_model(Controller(parameters), seq, TS_CONTROLLER,
                   [f"i_ref[{n}]" for n in range(1, 5)] + modes)
    want = [row[:4] for row in py]
    got = run_slave(swap_fmus["PidSimulink"], {f"Parameters.{k}": v for k, v in overrides.items()},
                    [to_simulink(u) for u in seq], TS_CONTROLLER,
                    [f"i_ref[{n}]" for n in range(4)])
    assert max_difference(got, want) <= 1e-9
    # the run went through every branch of the law: both limits of every loop, the
    # references' clip at 0 and at i_ref_max, and the linear ranges between
    i_max = parameters["i_ref_max"]
    for j, m in enumerate(modes):
        lim = parameters[f"{m}_max"]
        values = [row[4 + j] for row in py]
        assert lim in values and -lim in values and any(abs(v) < lim for v in values), m
    refs = [x for row in want for x in row]
    assert 0.0 in refs and i_max in refs and any(0.0 < x < i_max for x in refs)


@pytest.mark.parametrize("step", [1e-4, 5e-5, 4e-4, 2e-4 * (1 + 1e-6)])
def test_simulink_controller_refuses_another_step_size(swap_fmus, step):
    s = Slave(swap_fmus["PidSimulink"]).instantiate()
    try:
        s.start({}, to_simulink(gap_sequence(1, 0)[0]))
        s.fmu.doStep(0.0, TS_CONTROLLER)  # its own step is fine ...
        with pytest.raises(Exception) as err:  # ... any other is an error
            s.fmu.doStep(TS_CONTROLLER, step)
        assert getattr(err.value, "status", None) == FMI2_ERROR
        assert any("is not PidSimulink's fixed step 0.0002 s" in m
                   for m in s.messages), s.messages
    finally:
        s.close()


def test_simulink_controller_refuses_a_second_instance(swap_fmus):
    first = Slave(swap_fmus["PidSimulink"], "first").instantiate()
    second = Slave(swap_fmus["PidSimulink"], "second")
    try:
        with pytest.raises(Exception, match="Failed to instantiate"):
            second.instantiate()  # fmi2Instantiate returned NULL
        assert any("can be instantiated only once per process" in m and "'first'" in m
                   for m in second.messages), second.messages
    finally:
        second.close()
        first.close()
    # once the first is freed, a new instance can be made (the model's data are static)
    Slave(swap_fmus["PidSimulink"], "third").instantiate().close()


# ---------------------------------------------------------------- the current loops

def current_sequence(n: int, seed: int) -> list[dict[str, float]]:
    """References in [0, 20 A) (where the Python block's clip to [0, I_max] does nothing)
    and measured currents near them or anywhere: both the linear range and the voltage
    limits."""
    rnd = random.Random(seed)
    seq = []
    for _ in range(n):
        ref = [rnd.uniform(0.0, 20.0) for _ in range(4)]
        near = rnd.random() < 0.5
        u = {f"i_ref[{j + 1}]": ref[j] for j in range(4)}
        u.update({f"i[{j + 1}]": (ref[j] + rnd.uniform(-0.8, 0.8)) if near
                  else rnd.uniform(0.0, 20.0) for j in range(4)})
        seq.append(u)
    return seq


def to_milliamps(u: dict[str, float]) -> dict[str, float]:
    """``i_ref[n]`` A -> ``i_ref_n_`` mA."""
    return {k.replace("[", "_").replace("]", "_"): 1000.0 * v for k, v in u.items()}


CURRENT_CASES = [({}, TS_CURRENT), ({"Kp": 100.0, "V_max": 120.0}, TS_CURRENT),
                 ({}, 2 * TS_CURRENT)]  # a whole multiple of Ts: the same in both


@pytest.mark.parametrize("overrides, dt", CURRENT_CASES)
def test_minimal_current_loop_gives_the_python_law_bit_for_bit(swap_fmus, overrides, dt):
    seq = current_sequence(1000, seed=11)
    names = [f"v[{n}]" for n in range(1, 5)]
    want = run_model(CurrentLoop({**ssv_values("CurrentLoop"), **overrides}), seq, dt, names)
    got = run_slave(swap_fmus["CurrentLoopMinimal"], overrides, seq, dt, names)
    assert got == want
    v_max = overrides.get("V_max", 150.0)
    flat = [x for row in want for x in row]
    assert v_max in flat and -v_max in flat and any(abs(x) < v_max for x in flat)


@pytest.mark.parametrize("overrides, dt", CURRENT_CASES)
def test_milliamp_current_loop_gives_the_python_law(swap_fmus, overrides, dt):
    seq = current_sequence(1000, seed=12)
    want = run_model(CurrentLoop({**ssv_values("CurrentLoop"), **overrides}), seq, dt,
                     [f"v[{n}]" for n in range(1, 5)])
    ma = {k: v / 1000.0 if k == "Kp" else v for k, v in overrides.items()}  # V/A -> V/mA
    got = run_slave(swap_fmus["CurrentLoopMilliAmps"], ma, [to_milliamps(u) for u in seq], dt,
                    [f"v_{n}_" for n in range(1, 5)])
    assert max_difference(got, want) <= 1e-9
