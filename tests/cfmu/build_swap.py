"""Build three plain-C FMI 2.0 co-simulation FMUs for the swap tests: blocks that do what
the project's Controller or CurrentLoop does but present it the way other tools do.

- ``build_minimal_current_loop(out_dir)`` -> ``CurrentLoopMinimal.fmu``: exactly the
  functional interface of the current loop (``i_ref[1..4]``, ``i[1..4]`` in A,
  ``v[1..4]`` in V, parameters ``Kp`` V/A and ``V_max`` V), nothing else: no ``Ts``, no
  ``I_max``, no ``steps`` counter.  Having no I_max it does not clip ``i_ref`` to
  [0, I_max] as the Python CurrentLoop does: for references in [0, 20 A] (all the
  controller issues) the voltages are the same.
- ``build_simulink_controller(out_dir)`` -> ``PidSimulink.fmu``: the decoupled PID as
  FMI Kit for Simulink's grtfmi target would export it (see `SIMULINK`).
- ``build_current_loop_ma(out_dir)`` -> ``CurrentLoopMilliAmps.fmu``: the current loop
  with Simulink Coder's ``_n_`` flattened names and the currents in mA.

Each FMU's variables are one table (`Spec.variables`), which writes both its
modelDescription.xml and the C header ``model_vars.h`` its sources include (value
references, start values, bounds, GUID), so the two cannot drift apart.  The C is a
generic FMI layer (swap_fmi2.c, see swap_model.h) compiled with the model
(simulink_controller.c or current_loop_p.c).  Names, units, descriptions and bounds come
from the project's block declarations; the start values of the parameters from
ssp/resources/Controller.ssv and CurrentLoop.ssv.

Each ``fmi2DoStep`` is one sample: the outputs computed from the inputs held at its start
are visible after it, so stepped at the Python block's own ``Ts`` (2e-4 s for the
controller, 5e-5 s for the current loops) they give what the Python block gives.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

from maglev_cosim.model.controller_interface import CONTROLLER
from maglev_cosim.model.current_loop_interface import CURRENT_LOOP
from maglev_cosim.model.declaration import BlockInterface, Variable
from tests.cfmu.build_lag import c_code_dir

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SSV_DIR = ROOT / "ssp" / "resources"
FRAMEWORK = HERE / "swap_fmi2.c"

_SSV = "{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"
# unit -> exponents of the SI base units (and factor), for the model descriptions that
# define their units fully
BASE_UNITS = {
    "A": {"A": "1"},
    "mA": {"A": "1", "factor": "0.001"},
    "V": {"kg": "1", "m": "2", "s": "-3", "A": "-1"},
    "V/A": {"kg": "1", "m": "2", "s": "-3", "A": "-2"},
    "V/mA": {"kg": "1", "m": "2", "s": "-3", "A": "-2", "factor": "1000"},
}


@dataclass(frozen=True)
class Var:
    name: str
    causality: str  # parameter | input | output
    variability: str
    start: float  # parameters, inputs: the start value; outputs: the value before a step
    unit: str | None
    description: str
    lower: float | None = None  # parameters: values below are refused ...
    lower_open: bool = False  # ... and the bound itself too

    @property
    def c_name(self) -> str:
        """The C identifier (index V_<c_name>): ``Parameters.Kp_z`` -> ``Kp_z``,
        ``gap[0]`` -> ``gap_0``, ``i_ref_1_`` -> ``i_ref_1``."""
        return re.sub(r"\W", "_", self.name.removeprefix("Parameters.")).strip("_")


@dataclass(frozen=True)
class Spec:
    model_name: str
    model_identifier: str
    guid: str
    description: str
    generation_tool: str
    model_source: Path  # the C file of the law (with swap_fmi2.c)
    variables: tuple[Var, ...]
    default_step: float
    stop_time: float
    vr_base: int = 0  # the value reference of the first variable
    fixed_step: bool = False  # True: only default_step is accepted
    one_instance: bool = False  # canBeInstantiatedOnlyOncePerProcess
    naming: str | None = None  # variableNamingConvention (None: omitted, i.e. flat)
    base_units: bool = True  # False: UnitDefinitions name the units only
    log_categories: tuple[str, str] = ("logStatusError", "logCalls")  # (errors, calls)
    declare_log_categories: bool = True
    # True: Outputs and InitialUnknowns say dependencies="" (a one-step delay, no direct
    # feedthrough); False: the attribute is omitted (depends on everything), as grtfmi does
    declare_dependencies: bool = True

    def value_reference(self, var: Var) -> int:
        return self.vr_base + self.variables.index(var)


def ssv_values(block: str) -> dict[str, float]:
    """The parameter values of ``ssp/resources/<block>.ssv``."""
    root = ET.parse(SSV_DIR / f"{block}.ssv").getroot()
    out = {}
    for p in root.iter(f"{_SSV}Parameter"):
        value = next(iter(p))
        out[p.get("name")] = float(value.get("value"))
    return out


def _declared(itf: BlockInterface, name: str) -> Variable:
    return itf.variables[[v.name for v in itf.variables].index(name)]


def _parameter(itf: BlockInterface, values: dict[str, float], name: str, fmi_name: str,
               unit: str | None, scale: float = 1.0) -> Var:
    d = _declared(itf, name)
    return Var(fmi_name, "parameter", "tunable", values[name] / scale, unit, d.description,
               lower=None if d.min is None else d.min / scale, lower_open=d.min_exclusive)


def _port(itf: BlockInterface, name: str, fmi_name: str, unit: str | None, start: float,
          variability: str, description: str | None = None) -> Var:
    d = _declared(itf, name)
    return Var(fmi_name, d.causality, variability, start, unit, description or d.description)


# ------------------------------------------------------------------------ the specs

def minimal_current_loop_spec() -> Spec:
    p = ssv_values("CurrentLoop")
    itf = CURRENT_LOOP
    ports = [_port(itf, f"{base}[{n}]", f"{base}[{n}]", unit, 0.0,
                   "discrete" if base == "v" else "continuous")
             for base, unit in (("i_ref", "A"), ("i", "A"), ("v", "V")) for n in range(1, 5)]
    return Spec(
        model_name="CurrentLoopMinimal",
        model_identifier="CurrentLoopMinimal",
        guid="{3c9d8f1a-6b2e-4d57-a0c4-81e5f29b7d36}",
        description="Proportional coil current controller, v = clip(Kp (i_ref - i), "
                    "+/-V_max), one sample per step",
        generation_tool="tests/cfmu/build_swap.py",
        model_source=HERE / "current_loop_p.c",
        variables=(_parameter(itf, p, "Kp", "Kp", "V/A"),
                   _parameter(itf, p, "V_max", "V_max", "V"), *ports),
        default_step=p["Ts"],
        stop_time=1.5,
        naming="structured",
    )


def current_loop_ma_spec() -> Spec:
    p = ssv_values("CurrentLoop")
    itf = CURRENT_LOOP
    ports = [_port(itf, f"{base}[{n}]", f"{base}_{n}_", unit, 0.0,
                   "discrete" if base == "v" else "continuous",
                   _declared(itf, f"{base}[{n}]").description
                   + (" [mA]" if unit == "mA" else ""))
             for base, unit in (("i_ref", "mA"), ("i", "mA"), ("v", "V")) for n in range(1, 5)]
    return Spec(
        model_name="CurrentLoopMilliAmps",
        model_identifier="CurrentLoopMilliAmps",
        guid="{a7e2c5d9-1f48-4b3a-9d6e-c0b7f4812e95}",
        description="Proportional coil current controller with the currents in mA, "
                    "v = clip(Kp (i_ref - i), +/-V_max), one sample per step",
        generation_tool="tests/cfmu/build_swap.py",
        model_source=HERE / "current_loop_p.c",
        variables=(_parameter(itf, p, "Kp", "Kp", "V/mA", scale=1000.0),
                   _parameter(itf, p, "V_max", "V_max", "V"), *ports),
        default_step=p["Ts"],
        stop_time=1.5,
    )


# The Controller's parameters the control law uses (structure 0, no supervisor).
CONTROL_LAW_PARAMETERS = (
    ("a_model", "b_model", "I_bias", "i_ref_max", "w_ref")
    + tuple(f"{k}_{m}" for m in ("z", "alpha", "beta") for k in ("Kp", "Ki", "Kd", "Tf"))
    + ("i_z_max", "i_alpha_max", "i_beta_max")
)


def simulink_controller_spec() -> Spec:
    """What FMI Kit for Simulink's grtfmi target writes (grtfmi/grtfmixml.tlc and
    grtfmilib.tlc in CATIA-Systems/FMIKit-Simulink): modelName = modelIdentifier = the
    model's name; value references from 1, the tunable parameters first (named
    ``Parameters.<name>``, causality parameter, variability tunable, no unit), then the
    root inports (start="0", continuous), then the root outports (continuous, no
    initial); a vector port's elements 0-based (``gap[0]``); units on the ports only and
    defined by name alone; no variableNamingConvention (flat), no LogCategories (errors
    are logged in category "error"); ModelStructure lists the outputs with no
    dependencies attribute; one instance per process; a fixed step.

    Differences from grtfmi kept on purpose: canHandleVariableCommunicationStepSize is
    "false" and another step size is an error (grtfmi says "true" and runs whole base
    steps), and canGetAndSetFMUstate / canSerializeFMUstate are written out as "false"."""
    p = ssv_values("Controller")
    itf = CONTROLLER
    params = [_parameter(itf, p, name, f"Parameters.{name}", None)
              for name in CONTROL_LAW_PARAMETERS]
    inputs = [_port(itf, f"gap[{n}]", f"gap[{n - 1}]", "m", 0.0, "continuous")
              for n in range(1, 5)]
    inputs += [_port(itf, name, name, unit, 0.0, "continuous")
               for name, unit in (("z_cmd", "m"), ("alpha_cmd", "rad"), ("beta_cmd", "rad"))]
    outputs = [_port(itf, f"i_ref[{n}]", f"i_ref[{n - 1}]", "A", 0.0, "continuous")
               for n in range(1, 5)]
    ts = p["Ts"]
    return Spec(
        model_name="PidSimulink",
        model_identifier="PidSimulink",
        guid="{6d0b4e27-93a1-4c8f-b5d2-7e19a3c06f84}",
        description="Decoupled PID position controller (paper eqs. 10 and 11), "
                    "FMI Kit for Simulink (grtfmi) conventions",
        generation_tool=f"Simulink with FMI Kit, as mimicked by tests/cfmu/build_swap.py "
                        f"(grtfmi.tlc, FixedStepDiscrete, {ts!r} s)",
        model_source=HERE / "simulink_controller.c",
        variables=(*params, *inputs, *outputs),
        default_step=ts,
        stop_time=1.5,
        vr_base=1,
        fixed_step=True,
        one_instance=True,
        base_units=False,
        log_categories=("error", "logCalls"),
        declare_log_categories=False,
        declare_dependencies=False,
    )


# ------------------------------------------------------------- generated files

def _c_double(x: float) -> str:
    """A C literal of exactly this double (repr is the shortest round-trip form)."""
    s = repr(float(x))
    return s if any(ch in s for ch in ".eEn") else s + ".0"


def model_vars_header(spec: Spec) -> str:
    """The text of model_vars.h (see swap_model.h)."""
    lines = [
        f"/* Generated by tests/cfmu/build_swap.py for {spec.model_name} -- do not edit. */",
        "#ifndef MODEL_VARS_H",
        "#define MODEL_VARS_H",
        "",
        f'#define MODEL_NAME "{spec.model_identifier}"',
        f'#define MODEL_GUID "{spec.guid}"',
        f"#define VR_BASE {spec.vr_base}u",
    ]
    if spec.fixed_step:
        lines.append(f"#define FIXED_STEP {_c_double(spec.default_step)}")
    lines += [
        f"#define ONE_INSTANCE_PER_PROCESS {int(spec.one_instance)}",
        f'#define LOG_CAT_ERROR "{spec.log_categories[0]}"',
        f'#define LOG_CAT_CALLS "{spec.log_categories[1]}"',
        f"#define LOG_CATEGORIES_DECLARED {int(spec.declare_log_categories)}",
        "",
        "enum {",
    ]
    lines += [f"    V_{v.c_name}, /* {v.name}: value reference "
              f"{spec.value_reference(v)} */" for v in spec.variables]
    lines += ["    N_VARS", "};", "",
              "/* X(index, name, causality, start, has_min, min, min_open) */",
              "#define MODEL_VARIABLES(X) \\"]
    causality = {"parameter": "CAUSALITY_PARAMETER", "input": "CAUSALITY_INPUT",
                 "output": "CAUSALITY_OUTPUT"}
    for v in spec.variables:
        has_min = v.causality == "parameter" and v.lower is not None
        lines.append(f'    X(V_{v.c_name}, "{v.name}", {causality[v.causality]}, '
                     f"{_c_double(v.start)}, {int(has_min)}, "
                     f"{_c_double(v.lower if has_min else 0.0)}, {int(v.lower_open)}) \\")
    lines += ["", "#endif /* MODEL_VARS_H */", ""]
    return "\n".join(lines)


def model_description_xml(spec: Spec) -> str:
    """The modelDescription.xml text of `spec`."""
    attrs = {"fmiVersion": "2.0", "modelName": spec.model_name, "guid": spec.guid,
             "description": spec.description, "generationTool": spec.generation_tool}
    if spec.naming:
        attrs["variableNamingConvention"] = spec.naming
    attrs["numberOfEventIndicators"] = "0"
    root = ET.Element("fmiModelDescription", attrs)
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": spec.model_identifier,
        "canHandleVariableCommunicationStepSize": "false" if spec.fixed_step else "true",
        "canBeInstantiatedOnlyOncePerProcess": "true" if spec.one_instance else "false",
        "canGetAndSetFMUstate": "false",
        "canSerializeFMUstate": "false",
        "providesDirectionalDerivative": "false",
    })
    units = sorted({v.unit for v in spec.variables if v.unit})
    if units:
        defs = ET.SubElement(root, "UnitDefinitions")
        for unit in units:
            u = ET.SubElement(defs, "Unit", {"name": unit})
            if spec.base_units:
                ET.SubElement(u, "BaseUnit", BASE_UNITS[unit])
    if spec.declare_log_categories:
        cats = ET.SubElement(root, "LogCategories")
        for name, what in zip(spec.log_categories, ("Errors (enabled by default)",
                                                    "Every fmi2 function call (enabled by "
                                                    "loggingOn)"), strict=True):
            ET.SubElement(cats, "Category", {"name": name, "description": what})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0",
                                              "stopTime": repr(spec.stop_time),
                                              "stepSize": repr(spec.default_step)})
    mvars = ET.SubElement(root, "ModelVariables")
    for v in spec.variables:
        sv = ET.SubElement(mvars, "ScalarVariable", {
            "name": v.name, "valueReference": str(spec.value_reference(v)),
            "description": v.description, "causality": v.causality,
            "variability": v.variability})
        real = {}
        if v.causality != "output":
            real["start"] = repr(v.start)
        if v.unit:
            real["unit"] = v.unit
        ET.SubElement(sv, "Real", real)
    structure = ET.SubElement(root, "ModelStructure")
    outputs = [str(i) for i, v in enumerate(spec.variables, start=1) if v.causality == "output"]
    deps = {"dependencies": ""} if spec.declare_dependencies else {}
    for tag in ("Outputs", "InitialUnknowns"):
        el = ET.SubElement(structure, tag)
        for index in outputs:
            ET.SubElement(el, "Unknown", {"index": index, **deps})
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, "unicode") + "\n"


# ------------------------------------------------------------------- building

def build_fmu(spec: Spec, out_dir: Path) -> Path:
    """Compile `spec`'s sources and package ``out_dir/<modelName>.fmu``; return its path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    gcc = shutil.which("gcc")
    if gcc is None:
        raise RuntimeError("gcc not found on PATH")
    fmu = out_dir / f"{spec.model_name}.fmu"
    so = f"binaries/linux64/{spec.model_identifier}.so"
    with tempfile.TemporaryDirectory(prefix="swap_fmu_") as tmp:
        tmp_dir = Path(tmp)
        (tmp_dir / "model_vars.h").write_text(model_vars_header(spec))
        lib = tmp_dir / so
        lib.parent.mkdir(parents=True)
        # -ffp-contract=off: no fused multiply-adds, so the doubles are Python's
        cmd = [gcc, "-std=c99", "-shared", "-fPIC", "-O2", "-ffp-contract=off",
               "-fvisibility=hidden", "-Wall", "-Wextra", f"-I{tmp_dir}", f"-I{HERE}",
               f"-I{c_code_dir()}", str(FRAMEWORK), str(spec.model_source), "-o", str(lib),
               "-lm"]
        result = subprocess.run(cmd, capture_output=True, text=True)
        if result.returncode != 0:
            raise RuntimeError(f"compiling {spec.model_name} failed:\n{' '.join(cmd)}\n"
                               f"{result.stdout}{result.stderr}")
        partial = fmu.with_name(f".{fmu.name}.{os.getpid()}.tmp")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", model_description_xml(spec))
            zf.write(lib, so)
        partial.replace(fmu)
    return fmu


def build_minimal_current_loop(out_dir: Path) -> Path:
    """``out_dir/CurrentLoopMinimal.fmu``: the current loop's interface and nothing else."""
    return build_fmu(minimal_current_loop_spec(), out_dir)


def build_simulink_controller(out_dir: Path) -> Path:
    """``out_dir/PidSimulink.fmu``: the decoupled PID with FMI Kit for Simulink's naming,
    a fixed step of 2e-4 s and one instance per process.  Like every grtfmi inport its
    inputs start at 0, z_cmd included: a system that leaves z_cmd unconnected must set it
    (the Python Controller's z_cmd starts at 5e-3 m)."""
    return build_fmu(simulink_controller_spec(), out_dir)


def build_current_loop_ma(out_dir: Path) -> Path:
    """``out_dir/CurrentLoopMilliAmps.fmu``: the current loop with ``_n_`` names and the
    currents in mA."""
    return build_fmu(current_loop_ma_spec(), out_dir)
