"""An SSP folder that is a system with overrides applied, for engines that only read files.

Generic: assumes nothing about the components.  May import the standard library and
the rest of ``maglev_cosim.cosim``.
"""

from __future__ import annotations

import copy
import shutil
from pathlib import Path
from xml.etree import ElementTree as ET

from ..errors import FmuError, SspError
from .fmu import Fmu
from .ssp import NS, OSP_ANNOTATION, SSD_NAME, System, num, osp_annotation, pretty, q, read
from .transforms import connection_maps, parameters_in_fmu_units, variable_unit


def materialize(source: System | str | Path, dest: Path,
                parameters: dict[str, object] | None = None,
                step_sizes: dict[str, float] | None = None, base_step: float | None = None,
                replace: dict[str, str | Path] | None = None,
                parameter_set_name: str | None = None,
                rename: dict[str, dict[str, str]] | None = None) -> Path:
    """Write an SSP folder that is `source` with overrides applied, for engines that only
    read files: parameter values ("Component.variable") go into each component's .ssv,
    step sizes into its osp:StepSizeHint, replacements into its source, the base step
    into the osp:FixedStepAlgorithm.  `rename` ({component: {system name: FMU name}})
    writes a replacement's own names into the system: its connectors and the
    connections' ends are renamed, its parameters too, and what the FMU lacks (bindings,
    unconnected connectors) is left out, so a plain SSP tool runs it.  Returns the
    folder.

    What the engines do not read is written out: every parameter value in the unit its
    FMU declares (no unit attribute), and each connection's unit conversions and
    ssc:LinearTransformation as one ssc:LinearTransformation from the output's unit to
    the input's (connectors keep no unit that differs from their variable's, and
    suppressUnitConversion is set where the two connectors' units still differ), so an
    engine without units (libcosim, ecos) and one with them compute the same."""
    system = source if isinstance(source, System) else read(source)
    dest = Path(dest)
    (dest / "resources").mkdir(parents=True, exist_ok=True)
    top = copy.deepcopy(system.document.getroot())
    fmus: dict[str, Fmu] = {}
    rename = {k: dict(v) for k, v in (rename or {}).items()}
    for name, comp in system.components.items():
        try:
            fmus[name] = Fmu(Path((replace or {}).get(name, comp.source)))
        except FmuError as exc:
            raise SspError(f"component {name}: {exc}") from None
        if name in rename:
            fmus[name].use_names({k: v for k, v in rename[name].items() if k != v})
    params: dict[str, dict[str, object]] = {
        n: parameters_in_fmu_units(c, fmus[n], system.units)
        for n, c in system.components.items()}
    for key, value in (parameters or {}).items():
        comp, _, var = key.partition(".")
        if comp not in params:
            raise SspError(f"override {key}: no component {comp!r}")
        params[comp][var] = value
    for name, names in rename.items():  # the FMU's own names; what it lacks is left out
        params[name] = {names.get(k, k): v for k, v in params[name].items()
                        if k in fmus[name].variables}
    set_name = parameter_set_name or top.get("name") or "parameters"
    sys_binds = top.find("ssd:System/ssd:ParameterBindings", NS)
    if sys_binds is not None:  # their values are in the components' sets below
        top.find("ssd:System", NS).remove(sys_binds)
    _write_connections(system, top, fmus)
    if rename:
        _rename(system, top, fmus, rename)
    for el in top.find("ssd:System/ssd:Elements", NS):
        name = el.get("name")
        comp = system.components[name]
        fmu = Path((replace or {}).get(name, comp.source)).resolve()
        target = dest / "resources" / f"{name}.fmu"
        shutil.copy2(fmu, target)  # a copy: `source` may be a temporary extraction
        el.set("source", f"resources/{name}.fmu")
        binds = el.find("ssd:ParameterBindings", NS)
        if binds is not None:
            el.remove(binds)
        if params[name]:
            ps = ET.Element(q("ssv:ParameterSet"), version="1.0", name=set_name)
            pe = ET.SubElement(ps, q("ssv:Parameters"))
            for var, value in params[name].items():
                p = ET.SubElement(pe, q("ssv:Parameter"), name=var)
                typ = comp.parameter_types.get(_system_name(rename, name, var)) or (
                    "Boolean" if isinstance(value, bool) else
                    "Real" if isinstance(value, (int, float)) else "String")
                if typ == "Boolean":
                    text = str(bool(value)).lower()
                elif typ in ("Integer", "Enumeration"):
                    text = str(int(value))
                elif typ == "Real":
                    text = num(value)
                else:
                    text = str(value)
                ET.SubElement(p, q(f"ssv:{typ}"), value=text)
            (dest / "resources" / f"{name}.ssv").write_bytes(pretty(ps))
            binds = ET.Element(q("ssd:ParameterBindings"))
            ET.SubElement(binds, q("ssd:ParameterBinding"), source=f"resources/{name}.ssv")
            # ParameterBindings come after Connectors (and ElementGeometry)
            pos = [k for k, child in enumerate(el)
                   if child.tag in (q("ssd:Connectors"), q("ssd:ElementGeometry"))]
            el.insert(pos[-1] + 1 if pos else 0, binds)
        if name in (step_sizes or {}):
            hint = el.find(f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']"
                           "/osp:StepSizeHint", NS)
            if hint is None:
                hint = ET.SubElement(osp_annotation(el), q("osp:StepSizeHint"))
            hint.set("value", num(step_sizes[name]))
    if base_step is not None:
        exp = top.find("ssd:DefaultExperiment", NS)
        if exp is None:
            exp = ET.SubElement(top, q("ssd:DefaultExperiment"), startTime="0.0")
        fs = exp.find(f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']"
                      "/osp:Algorithm/osp:FixedStepAlgorithm", NS)
        if fs is None:
            alg = ET.SubElement(osp_annotation(exp), q("osp:Algorithm"))
            fs = ET.SubElement(alg, q("osp:FixedStepAlgorithm"))
        fs.set("baseStepSize", num(base_step))
    (dest / SSD_NAME).write_bytes(pretty(top))
    read(dest)  # what was written must be a valid, runnable system
    return dest


def _write_connections(system: System, top: ET.Element, fmus: dict[str, Fmu]) -> None:
    """Each connection's unit conversions and transformation as one
    ssc:LinearTransformation in FMU units (see `materialize`)."""
    kept = [c for c in system.connections if c.end_connector in fmus[c.end_element].variables]
    maps = connection_maps(system, fmus, kept)
    # connectors: no unit other than their variable's (a connector without a unit has
    # its variable's), so the conversions are all in the transformation
    unit_of: dict[tuple[str, str], str | None] = {}
    for el in top.find("ssd:System/ssd:Elements", NS):
        name = el.get("name")
        for c in el.findall("ssd:Connectors/ssd:Connector", NS):
            real = c.find("ssc:Real", NS)
            if real is None:
                continue
            v = fmus[name].variables.get(c.get("name"))
            vu = variable_unit(v) if v is not None else None
            if real.get("unit") and vu and real.get("unit") != vu:
                del real.attrib["unit"]
            unit_of[(name, c.get("name"))] = real.get("unit") or vu
    cons = top.find("ssd:System/ssd:Connections", NS)
    for el, con in zip(cons.findall("ssd:Connection", NS) if cons is not None else [],
                       system.connections, strict=True):
        if con not in maps:  # into an input the (replacement) FMU does not have
            cons.remove(el)
            continue
        for lt in el.findall("ssc:LinearTransformation", NS):
            el.remove(lt)
        el.attrib.pop("suppressUnitConversion", None)
        m = maps[con]
        if m is not None:  # factor and offset both written: ecos takes a missing one as 0
            el.insert(0, ET.Element(q("ssc:LinearTransformation"), factor=num(m[0]),
                                    offset=num(m[1])))
        su = unit_of.get((con.start_element, con.start_connector))
        eu = unit_of.get((con.end_element, con.end_connector))
        if su and eu and su != eu:  # converted above already, or not to be
            el.set("suppressUnitConversion", "true")


def _system_name(rename: dict[str, dict[str, str]], comp: str, fmu_name: str) -> str:
    for k, v in rename.get(comp, {}).items():
        if v == fmu_name:
            return k
    return fmu_name


def _rename(system: System, top: ET.Element, fmus: dict[str, Fmu],
            rename: dict[str, dict[str, str]]) -> None:
    """Connectors and connection ends under the FMUs' own names; connectors an FMU lacks
    dropped (only unconnected ones can be: the master checked the rest)."""
    for el in top.find("ssd:System/ssd:Elements", NS):
        name = el.get("name")
        if name not in rename:
            continue
        names = rename[name]
        conns = el.find("ssd:Connectors", NS)
        for c in list(conns.findall("ssd:Connector", NS)) if conns is not None else []:
            sys_name = c.get("name")
            if sys_name not in fmus[name].variables:
                conns.remove(c)
            else:
                c.set("name", names.get(sys_name, sys_name))
    cons = top.find("ssd:System/ssd:Connections", NS)
    for el in cons.findall("ssd:Connection", NS) if cons is not None else []:
        for end, attr in (("startElement", "startConnector"), ("endElement", "endConnector")):
            comp = el.get(end)
            if comp in rename:
                el.set(attr, rename[comp].get(el.get(attr), el.get(attr)))
