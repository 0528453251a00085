"""modelDescription.xml of a block, generated from its declaration (standard library only).

What PythonFMU writes lacks units, InitialUnknowns and the outputs' dependencies (no
`dependencies` attribute means "depends on every input", so every feedback loop
would look algebraic to a master).  This writes them all from the block's declaration
(maglev_cosim.model): units with their SI base units, ranges, descriptions, exact start
values, the outputs' direct dependencies and their kind, complete InitialUnknowns,
the DefaultExperiment with the block's natural step, and capability flags that are
true of these FMUs.

It also declares the independent variable `time` (the FMU's communication time), which
is the FMI layer's, not the model's: it is not in the declaration, and its value
reference (`time_vr`) comes after every declared variable's, so none of theirs moves.
"""

from __future__ import annotations

from xml.etree.ElementTree import Element, SubElement

from ..model.declaration import INPUT, PARAMETER, BlockInterface
from ..model.units import base_units

LOG_CATEGORIES = {
    "logStatusWarning": "Log messages with fmi2Warning status.",
    "logStatusDiscard": "Log messages with fmi2Discard status.",
    "logStatusError": "Log messages with fmi2Error status.",
    "logStatusFatal": "Log messages with fmi2Fatal status.",
    "logAll": "Log all messages.",
}

# what these FMUs can do (each claim has a test)
CAPABILITIES = {
    # the FMU runs in-process from its own shared library; what it needs there (a Python 3
    # shared library) is a run-time dependency, not an external tool (README)
    "needsExecutionTool": "false",
    "canHandleVariableCommunicationStepSize": "true",
    "canInterpolateInputs": "false",
    "maxOutputDerivativeOrder": "0",
    "canRunAsynchronuously": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canNotUseMemoryManagementFunctions": "true",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "providesDirectionalDerivative": "false",
}


TIME_NAME = "time"


def time_vr(block: BlockInterface) -> int:
    """The value reference of `time`: right after the declared variables' (slave.py and
    native_header.py's TIME_VR use this)."""
    return len(block.variables)


def _num(x: float) -> str:
    return repr(float(x))


def build(block: BlockInterface, guid: str, generation_tool: str) -> Element:
    root = Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": block.name,
        "guid": guid,
        "description": block.description,
        "generationTool": generation_tool,
        # no generationDateAndTime: the same sources give the same FMU, byte for byte
        "variableNamingConvention": "structured",
    })
    SubElement(root, "CoSimulation", {"modelIdentifier": block.name, **CAPABILITIES})
    units = sorted({v.unit for v in block.variables if v.type == "Real"} | {"s"})
    ud = SubElement(root, "UnitDefinitions")
    for name in units:
        u = SubElement(ud, "Unit", name=name)
        SubElement(u, "BaseUnit", {k: str(e) for k, e in base_units(name).items()})
    cats = SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        SubElement(cats, "Category", name=name, description=text)
    SubElement(root, "DefaultExperiment", startTime="0.0", stepSize=_num(block.default_step))
    mv = SubElement(root, "ModelVariables")
    index = {}
    for vr, v in enumerate(block.variables):
        index[v.name] = vr + 1
        attrs = {"name": v.name, "valueReference": str(vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.causality == PARAMETER:
            attrs["initial"] = "exact"
        sv = SubElement(mv, "ScalarVariable", attrs)
        typ = {}
        if v.causality in (PARAMETER, INPUT):
            typ["start"] = str(int(v.start)) if v.type == "Integer" else _num(v.start)
        if v.type == "Real":
            typ["unit"] = v.unit
            if v.min is not None:
                typ["min"] = _num(v.min)
            if v.max is not None:
                typ["max"] = _num(v.max)
        elif v.type == "Integer":
            if v.min is not None:
                typ["min"] = str(int(v.min))
            if v.max is not None:
                typ["max"] = str(int(v.max))
        SubElement(sv, v.type, typ)
    # last in the list (its index after every declared variable's); no start value, no
    # initial (FMI 2.0 forbids both on the independent variable)
    time = SubElement(mv, "ScalarVariable", {
        "name": TIME_NAME, "valueReference": str(time_vr(block)),
        "description": "Simulation time", "causality": "independent",
        "variability": "continuous"})
    SubElement(time, "Real", unit="s")
    time_index = len(block.variables) + 1
    ms = SubElement(root, "ModelStructure")
    outs = SubElement(ms, "Outputs")
    for v in block.outputs:
        # The knowns of an output at a communication point are the inputs, the
        # continuous states and the independent variable (FMI 2.0, ModelStructure); these
        # FMUs expose no states.  An output with direct feedthrough lists its inputs; an
        # output without any (it follows the block's state alone: a continuous state, a
        # sample hold, the step count) lists `time`, through which that state changes.
        # Its list is then never empty, which FMI Library (3.0.4) would read as "no
        # information" when no output of the FMU had any dependency (PyFMI then assumes
        # full feedthrough), and it still names no input: no direct feedthrough.
        if v.depends:
            deps = [str(index[d]) for d in v.depends]
            kinds = list(v.dependency_kinds())
        else:
            deps, kinds = [str(time_index)], ["dependent"]
        SubElement(outs, "Unknown", {"index": str(index[v.name]),
                                     "dependencies": " ".join(deps),
                                     "dependenciesKind": " ".join(kinds)})
    init = SubElement(ms, "InitialUnknowns")  # outputs only: never the independent variable
    params = [index[v.name] for v in block.parameters]  # all initial="exact"
    for v in block.outputs:
        # at initialization an output follows the exact parameters and the inputs it
        # depends on then (the declaration's initial_depends)
        deps = sorted(params + [index[d] for d in v.initial_dependencies()])
        SubElement(init, "Unknown", {"index": str(index[v.name]),
                                     "dependencies": " ".join(map(str, deps)),
                                     "dependenciesKind": " ".join(["dependent"] * len(deps))})
    return root
