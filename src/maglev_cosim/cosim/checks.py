"""Does an FMU fit a component of a system?  Every mismatch, collected, not the first."""

from __future__ import annotations

from collections.abc import Mapping

from ..errors import SspError
from . import transforms
from .fmu import Fmu
from .ssp import Component

fmu_unit = transforms.variable_unit


def _a(word: str) -> str:
    return f"{'an' if word[:1] in 'aeiou' else 'a'} {word}"


def check_ports(comp: Component, fmu: Fmu, step_size: float,
                units: Mapping[str, transforms.UnitDef] | None = None,
                connected: set[str] | None = None, strict: bool = False,
                notes: list[str] | None = None, optional: set[str] | None = None) -> list[str]:
    """Every mismatch between a component's connectors and parameters and an FMU.  A
    connector's unit and its variable's may differ where they convert (same dimension,
    both defined in `units`, the system's, or the FMU's).

    What a replacement must have are the ports the system connects (`connected`; None:
    every connector).  A connector nothing connects, a connected input the system
    declares `optional` (its connection is then dropped) and a parameter binding the FMU
    lacks are reported in `notes` (the binding is dropped, the column absent), or as
    problems when `strict`."""
    problems = []
    what = f"component {comp.name} ({fmu.path.name})"
    notes = notes if notes is not None else []
    for c in comp.connectors.values():
        v = fmu.variables.get(c.name)
        if v is None:
            if c.kind == "input" and c.name in (optional or set()) and not strict:
                # an optional input the replacement does not take: its connection goes
                notes.append(f"{what}: no input {c.name!r} (optional): the connection into "
                             "it is dropped")
            elif connected is None or c.name in connected or strict:
                problems.append(f"{what}: no variable {c.name!r} for the connector")
            else:
                notes.append(f"{what}: no variable {c.name!r} (an unconnected connector: "
                             "it is not recorded)")
            continue
        kind = {"calculatedParameter": "parameter"}.get(c.kind, c.kind)
        if v.causality != kind:
            problems.append(f"{what}: {c.name} is {_a(v.causality)}, the connector "
                            f"{_a(c.kind)}")
        if v.type != c.type:
            problems.append(f"{what}: {c.name} is {v.type}, the connector {c.type}")
        if c.unit and fmu_unit(v) and c.unit != fmu_unit(v) and v.type == c.type:
            try:  # converted on the connection
                transforms.connector_conversion(comp, c.name, fmu, units or {},
                                                c.kind in ("input", "parameter"))
            except SspError as exc:
                problems.append(str(exc))
    for name in comp.parameters:
        v = fmu.variables.get(name)
        if v is None:
            if strict:
                problems.append(f"{what}: no parameter {name!r} for the parameter binding")
            else:
                notes.append(f"{what}: no parameter {name!r}: its binding is dropped")
        elif v.causality not in ("parameter", "input") or v.variability == "constant":
            problems.append(f"{what}: {name} is a {v.causality} ({v.variability}), "
                            "not a settable parameter")
    cs = fmu.md.coSimulation
    de = fmu.md.defaultExperiment
    if not cs.canHandleVariableCommunicationStepSize and de is not None and de.stepSize:
        fixed = float(de.stepSize)
        if abs(fixed - step_size) > 1e-12 * fixed:
            problems.append(f"{what}: takes only steps of {fixed!r} s, the system asks "
                            f"{step_size!r} s (give it its step: --step {comp.name}={fixed!r})")
    return problems
