"""modelDescription.xml of a block, generated from its declaration (standard library only).

What PythonFMU writes lacks units, InitialUnknowns and the outputs' dependencies (no
`dependencies` attribute means "depends on every input", so every feedback loop
would look algebraic to a master).  This writes them all from the block's declaration
(maglev_cosim.model): units with their SI base units, ranges, descriptions, exact start
values, the outputs' direct dependencies and their kind, complete InitialUnknowns,
the DefaultExperiment with the block's natural step, and capability flags that are
true of these FMUs.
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
    units = sorted({v.unit for v in block.variables if v.type == "Real"})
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
    ms = SubElement(root, "ModelStructure")
    outs = SubElement(ms, "Outputs")
    for v in block.outputs:
        # an empty dependencies list with an (empty) dependenciesKind: "depends on no
        # input", which some readers take for "no information" without the kind
        attrs = {"index": str(index[v.name]),
                 "dependencies": " ".join(str(index[d]) for d in v.depends),
                 "dependenciesKind": " ".join(v.dependency_kinds())}
        SubElement(outs, "Unknown", attrs)
    init = SubElement(ms, "InitialUnknowns")
    params = [index[v.name] for v in block.parameters]  # all initial="exact"
    for v in block.outputs:
        # at initialization an output follows the exact parameters and the inputs it
        # depends on then (the declaration's initial_depends)
        deps = sorted(params + [index[d] for d in v.initial_dependencies()])
        SubElement(init, "Unknown", {"index": str(index[v.name]),
                                     "dependencies": " ".join(map(str, deps)),
                                     "dependenciesKind": " ".join(["dependent"] * len(deps))})
    return root
