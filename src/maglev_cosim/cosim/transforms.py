"""Units and connection transformations of SSP 1.0: unit conversions of parameter values
and connections, and the affine map each Real connection applies.

Semantics (SSP 1.0, ``SystemStructureCommon.xsd`` and ``SystemStructureDescription.xsd``):

- a unit is ``ssc:BaseUnit``: SI exponents (kg m s A K mol cd rad), ``factor`` and
  ``offset`` with value_SI = factor * value + offset.  Two units convert into each
  other when their exponents are equal; otherwise they are refused.  The same unit name
  on both sides is no conversion at all (values are copied bit for bit).
- a parameter value with a ``unit`` is converted into the unit the FMU declares for
  its variable before it is set.
- a connection converts from the unit of its start to the unit of its end: output
  variable (the FMU's unit) -> start connector -> end connector -> input variable.  A
  connector without a unit has its variable's unit.  ``suppressUnitConversion="true"``
  drops the conversion between the two connectors (only that one).
- ``ssc:LinearTransformation``: target = factor * source + offset, with the source
  "already converted to the target unit", i.e. applied after the start-to-end connector
  conversion, in the end connector's unit.

A unit an SSP file writes is looked up in that file, then in the other SSP files, then
in the FMU's ``UnitDefinitions`` (units with a ``BaseUnit`` only); an FMU variable's unit
in the FMU first, then in the SSP.  A unit named by an SI base symbol alone (kg, m, s, A,
K, mol, cd, rad) or ``1`` means that unit where nothing defines it (FMUs often list
``<Unit name="s"/>`` without a BaseUnit).  A value for a variable without a unit is set
as it is when its unit is coherent SI (factor 1, offset 0), refused otherwise.

Generic: imports nothing of any model; the standard library and ``maglev_cosim.errors``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from ..errors import SspError

if TYPE_CHECKING:
    from .fmu import Fmu
    from .ssp import Component, Connection, System

BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
# a unit definition: (SI exponents without zeros, factor, offset)
UnitDef = tuple[dict[str, int], float, float]
# x -> a * x + b, or None: no change (the value is copied as it is)
Affine = tuple[float, float] | None

SI_SYMBOLS: dict[str, UnitDef] = {b: ({b: 1}, 1.0, 0.0) for b in BASE_UNITS}
SI_SYMBOLS["1"] = ({}, 1.0, 0.0)


def fmu_units(fmu: Fmu) -> dict[str, UnitDef]:
    """The units an FMU's model description defines in SI terms (with a BaseUnit)."""
    out: dict[str, UnitDef] = {}
    for u in getattr(fmu.md, "unitDefinitions", None) or []:
        b = u.baseUnit
        if u.name is None or b is None:
            continue
        exps = {k: int(getattr(b, k)) for k in BASE_UNITS if int(getattr(b, k))}
        out[u.name] = (exps, float(b.factor), float(b.offset))
    return out


def variable_unit(var: object) -> str | None:
    """An FMU variable's unit: its own, else its declared type's."""
    unit = getattr(var, "unit", None)
    if unit is None and getattr(var, "declaredType", None) is not None:
        unit = getattr(var.declaredType, "unit", None)
    return unit


def lookup(name: str, *scopes: Mapping[str, UnitDef] | None) -> UnitDef | None:
    """A unit's definition: the first scope that defines it, else an SI base symbol."""
    for scope in scopes:
        if scope and name in scope:
            return scope[name]
    return SI_SYMBOLS.get(name)


def dimension(d: UnitDef) -> str:
    exps = d[0]
    return " ".join(f"{k}^{exps[k]}" if exps[k] != 1 else k
                    for k in BASE_UNITS if exps.get(k)) or "dimensionless"


_DEFINED_IN = "the SSP's ssc:Units nor the FMU's UnitDefinitions"


def conversion(src: str | None, dst: str | None, src_def: UnitDef | None,
               dst_def: UnitDef | None, what: str, defined_in: str = _DEFINED_IN) -> Affine:
    """The affine map from values in unit `src` to values in unit `dst`; None when there
    is nothing to convert (same name, a side without a unit, or the same definition).
    Refuses undefined units and different dimensions (SspError starting with `what`)."""
    if src is None or dst is None or src == dst:
        return None
    for name, d in ((src, src_def), (dst, dst_def)):
        if d is None:
            raise SspError(f"{what}: unit {name!r} is not defined (in neither "
                           f"{defined_in}), so no conversion from {src!r} to {dst!r}")
    (e1, f1, o1), (e2, f2, o2) = src_def, dst_def  # type: ignore[misc]
    if e1 != e2:
        raise SspError(f"{what}: {src!r} is {dimension(src_def)} and {dst!r} is "
                       f"{dimension(dst_def)}: different dimensions, no conversion")
    if f1 == f2 and o1 == o2:
        return None
    # value_SI = f1 * x + o1 = f2 * y + o2
    return f1 / f2, (o1 - o2) / f2


def compose(*maps: Affine) -> Affine:
    """The maps applied in order (first to last); None when each is None."""
    out: Affine = None
    for m in maps:
        if m is None:
            continue
        if out is None:
            out = m
        else:
            out = (m[0] * out[0], m[0] * out[1] + m[1])
    return out


def apply(m: Affine, x: float) -> float:
    return x if m is None else m[0] * x + m[1]


def convert_value(x: float, src_def: UnitDef, dst_def: UnitDef) -> float:
    """A value in one unit expressed in another of the same dimension, by the SSP
    formula value_SI = factor * value + offset."""
    (_, f1, o1), (_, f2, o2) = src_def, dst_def
    return ((f1 * x + o1) - o2) / f2


# ----------------------------------------------------------------------- parameters
def parameters_in_fmu_units(comp: Component, fmu: Fmu,
                            units: Mapping[str, UnitDef]) -> dict[str, object]:
    """The component's parameter values, each with a unit converted into the unit the
    FMU declares for the variable.  Raises SspError naming the component, the parameter,
    its file and both units for every value that cannot be converted."""
    out = dict(comp.parameters)
    fdefs = fmu_units(fmu)
    problems = []
    for name, pu in comp.parameter_units.items():
        v = fmu.variables.get(name)
        if v is None or v.type != "Real" or name not in out:
            continue  # a missing variable is check_ports' to report
        value = out[name]
        target = variable_unit(v)
        what = (f"component {comp.name} ({fmu.path.name}), parameter {name} = {value!r} "
                f"{pu.unit!r} ({pu.file})")
        if target == pu.unit:
            continue  # the same unit: the value as it is
        src_def = lookup(pu.unit, {pu.unit: pu.definition} if pu.definition else None,
                         units, fdefs)
        if target is None:
            # the FMU declares no unit: only a coherent SI value can be set as it is
            if src_def is None:
                problems.append(f"{what}: unit {pu.unit!r} is not defined (in neither "
                                f"{_DEFINED_IN})")
            elif src_def[1] != 1.0 or src_def[2] != 0.0:
                problems.append(f"{what}: the FMU declares no unit for {name}, so a value "
                                f"in {pu.unit!r} cannot be converted")
            continue
        try:
            if conversion(pu.unit, target, src_def, lookup(target, fdefs, units),
                          f"{what} into the FMU's unit {target!r}") is None:
                continue
        except SspError as exc:
            problems.append(str(exc))
            continue
        out[name] = convert_value(float(value), src_def, lookup(target, fdefs, units))
    if problems:
        raise SspError("; ".join(problems))
    return out


# ----------------------------------------------------------------------- connections
def connector_conversion(comp: Component, connector: str, fmu: Fmu,
                         units: Mapping[str, UnitDef], to_variable: bool) -> Affine:
    """The conversion between a component's connector and its FMU variable: connector
    to variable for an input (`to_variable`), variable to connector for an output."""
    c = comp.connectors[connector]
    v = fmu.var(connector)
    cu, vu = c.unit, variable_unit(v)
    fdefs = fmu_units(fmu)
    cdef = lookup(cu, units, fdefs) if cu else None
    vdef = lookup(vu, fdefs, units) if vu else None
    what = (f"component {comp.name} ({fmu.path.name}): {connector} has unit {vu!r}, the "
            f"connector {cu!r}")
    if to_variable:
        return conversion(cu, vu, cdef, vdef, what)
    return conversion(vu, cu, vdef, cdef, what)


def connection_map(system: System, con: Connection, fmus: Mapping[str, Fmu]) -> Affine:
    """The affine map a Real connection applies from its output's value (in the source
    FMU's unit) to its input's value (in the destination FMU's unit): the unit
    conversions and the LinearTransformation in the SSP's order."""
    src = system.components[con.start_element]
    dst = system.components[con.end_element]
    a = src.connectors[con.start_connector]
    b = dst.connectors[con.end_connector]
    if a.type != "Real" or b.type != "Real":
        return None
    sf, df = fmus[src.name], fmus[dst.name]
    out_to_start = connector_conversion(src, con.start_connector, sf, system.units, False)
    # a connector without a unit has its variable's
    su = a.unit or variable_unit(sf.var(con.start_connector))
    eu = b.unit or variable_unit(df.var(con.end_connector))
    start_to_end = None
    if not con.suppress_unit_conversion and su and eu:  # ssp.check saw written ones
        start_to_end = conversion(su, eu, lookup(su, system.units, fmu_units(sf)),
                                  lookup(eu, system.units, fmu_units(df)),
                                  f"connection {con}: unit {su!r} to {eu!r}")
    end_to_in = connector_conversion(dst, con.end_connector, df, system.units, True)
    return compose(out_to_start, start_to_end, con.linear, end_to_in)


def connection_maps(system: System, fmus: Mapping[str, Fmu],
                    connections: list[Connection] | None = None) -> dict[Connection, Affine]:
    """The map of every connection (see `connection_map`; default: all the system's)."""
    cons = system.connections if connections is None else connections
    return {con: connection_map(system, con, fmus) for con in cons}
