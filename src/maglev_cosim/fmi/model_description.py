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

import datetime
from xml.etree.ElementTree import Element, SubElement

from ..model.declaration import INPUT, OUTPUT, PARAMETER, BlockInterface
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
    "needsExecutionTool": "true",  # a Python 3 shared library on the target machine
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
        "generationDateAndTime": datetime.datetime.now(datetime.UTC)
        .isoformat(timespec="seconds").replace("+00:00", "Z"),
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
        SubElement(sv, v.type, typ)
    ms = SubElement(root, "ModelStructure")
    outs = SubElement(ms, "Outputs")
    for v in block.outputs:
        attrs = {"index": str(index[v.name]),
                 "dependencies": " ".join(str(index[d]) for d in v.depends)}
        if v.depends:
            attrs["dependenciesKind"] = " ".join(v.dependency_kinds())
        SubElement(outs, "Unknown", attrs)
    init = SubElement(ms, "InitialUnknowns")
    for v in block.variables:
        if v.causality == OUTPUT:
            # no `dependencies`: at initialization an output may depend on any input or
            # exact parameter (the conservative reading, which is true here)
            SubElement(init, "Unknown", index=str(index[v.name]))
    return root
