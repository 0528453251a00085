"""SSP 1.0 system descriptions: read and check any, and the XML helpers to write one.

The reader is namespace-aware, validates against the SSP 1.0 schema that FMPy
ships, and accepts a folder, a ``.ssd`` or a ``.ssp`` archive.  It assumes nothing
about the components: any FMI 2.0 co-simulation FMUs.  It keeps the units of parameter
values and connectors and the connections' ssc:LinearTransformation (applied by
`transforms`), and refuses, naming the element and the file, what is not implemented:
nested systems, signal dictionaries, parameter mappings, parameter bindings of another
type or inside the component, components that are not co-simulation FMUs, connections
to the system's own connectors, mapping transformations.  Written files follow what
the OSP tools (libcosim, ecos) accept: prefixes ``ssd:``, ``ssc:``, ``ssv:`` and
``osp:`` exactly, ``version="1.0"``, a ``kind`` and a type child on every
connector, no ``./`` in resource paths, per-component step sizes as
``osp:StepSizeHint`` and the base step as ``osp:FixedStepAlgorithm baseStepSize``.
"""

from __future__ import annotations

import math
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

from ..errors import SspError
from . import transforms

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
OSP_ANNOTATION = "com.opensimulationplatform"
SSD_NAME = "SystemStructure.ssd"

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


def q(tag: str) -> str:
    """The ElementTree name of a prefixed SSP tag ("ssd:System")."""
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


def num(x: float) -> str:
    """A Real as SSP text: exact (shortest round-trip repr)."""
    return repr(float(x))


def units_element(parent: ET.Element, tag: str, units: dict[str, dict[str, int]]) -> None:
    """ssc:Units (or ssd:Units, ssv:Units) with the SI base-unit exponents of each."""
    if not units:
        return
    el = ET.SubElement(parent, q(tag))
    for name in sorted(units):
        u = ET.SubElement(el, q("ssc:Unit"), name=name)
        ET.SubElement(u, q("ssc:BaseUnit"), {k: str(v) for k, v in units[name].items()})


def osp_annotation(el: ET.Element) -> ET.Element:
    """The element's OSP ssc:Annotation, made where it has none."""
    anns = el.find("ssd:Annotations", NS)
    if anns is None:
        anns = ET.SubElement(el, q("ssd:Annotations"))
    for ann in anns.findall("ssc:Annotation", NS):
        if ann.get("type") == OSP_ANNOTATION:
            return ann
    return ET.SubElement(anns, q("ssc:Annotation"), type=OSP_ANNOTATION)


def pretty(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


# ------------------------------------------------------------------------ reader
@dataclass(frozen=True)
class Connector:
    name: str
    kind: str
    type: str  # Real | Integer | Boolean | String | Enumeration
    unit: str | None


@dataclass(frozen=True)
class ParameterUnit:
    """The unit a parameter value is written in: its name, its definition where the
    file that holds the value (or the SSD) defines it, and that file."""
    unit: str
    definition: transforms.UnitDef | None
    file: str


@dataclass
class Component:
    name: str
    source: Path
    connectors: dict[str, Connector]
    parameters: dict[str, float | int | bool | str] = field(default_factory=dict)
    parameter_types: dict[str, str] = field(default_factory=dict)  # ssv type of each
    # the unit of each value written with one (values are as written, in that unit)
    parameter_units: dict[str, ParameterUnit] = field(default_factory=dict)
    step_size: float | None = None  # from osp:StepSizeHint


@dataclass(frozen=True)
class Connection:
    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    linear: tuple[float, float] | None = None  # ssc:LinearTransformation (factor, offset)
    suppress_unit_conversion: bool = False

    def __str__(self) -> str:
        return (f"{self.start_element}.{self.start_connector} -> "
                f"{self.end_element}.{self.end_connector}")


@dataclass
class System:
    name: str
    root: Path
    components: dict[str, Component]
    connections: list[Connection]
    units: dict[str, tuple[dict[str, int], float, float]]  # name -> (exponents, factor, off)
    start_time: float = 0.0
    stop_time: float | None = None
    base_step: float | None = None
    document: ET.ElementTree | None = None  # the parsed SystemStructure.ssd
    source: Path | None = None  # what was read: folder, .ssd or .ssp
    _tmp: object = None  # keeps an extracted archive alive


def _validate(tree: ET.ElementTree, schema_file: str, what: str) -> None:
    try:
        from lxml import etree
    except ImportError:  # lxml comes with fmpy; without it, skip schema validation
        return
    import fmpy.ssp

    schema = etree.XMLSchema(file=os.path.join(os.path.dirname(fmpy.ssp.__file__), "schema",
                                               schema_file))
    doc = etree.fromstring(ET.tostring(tree.getroot()))
    if not schema.validate(doc):
        errors = "; ".join(f"line {e.line}: {e.message}" for e in schema.error_log)
        raise SspError(f"{what} is not valid SSP 1.0: {errors}")


def _parse(path: Path) -> ET.ElementTree:
    try:
        return ET.parse(path)
    except ET.ParseError as exc:
        raise SspError(f"{path.name}: not well-formed XML ({exc})") from None


def _float(el: ET.Element, attr: str, what: str) -> float:
    text = el.get(attr)
    try:
        value = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise SspError(f"{what}: {attr} = {text!r} is not a number") from None
    if not math.isfinite(value):
        raise SspError(f"{what}: {attr} = {text!r} is not finite")
    return value


def _read_units(el: ET.Element | None, out: dict) -> None:
    if el is None:
        return
    for u in el.findall("ssc:Unit", NS):
        b = u.find("ssc:BaseUnit", NS)
        exps, factor, offset = {}, 1.0, 0.0
        if b is not None:
            for k, v in b.attrib.items():
                if k == "factor":
                    factor = float(v)
                elif k == "offset":
                    offset = float(v)
                elif int(v):
                    exps[k] = int(v)
        out[u.get("name")] = (exps, factor, offset)


_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


def _typed_value(el: ET.Element, ns: str) -> tuple[str, object] | None:
    for t in _TYPES:
        v = el.find(f"{ns}:{t}", NS)
        if v is not None:
            text = v.get("value")
            if t == "Real":
                return t, float(text)  # type: ignore[arg-type]
            if t in ("Integer", "Enumeration"):
                return t, int(text)  # type: ignore[arg-type]
            if t == "Boolean":
                return t, text in ("true", "1")
            return t, text
    return None


def _parameter_set(ps: ET.Element, what: str, units_out: dict, types_out: dict,
                   units_of: dict, file: str, ssd_units: dict) -> dict[str, object]:
    """The values of an ssv:ParameterSet; their types into `types_out`, the unit of each
    value written with one into `units_of` (resolved in this set's ssv:Units, else the
    SSD's), this set's unit definitions into `units_out` where not defined before."""
    out: dict[str, object] = {}
    own: dict = {}
    _read_units(ps.find("ssv:Units", NS), own)
    params = ps.find("ssv:Parameters", NS)
    for p in (params.findall("ssv:Parameter", NS) if params is not None else []):
        tv = _typed_value(p, "ssv")
        if tv is None:
            raise SspError(f"{what}: parameter {p.get('name')!r} has no ssv type element "
                           "(ssv:Real, ssv:Integer, ...)")
        out[p.get("name")] = tv[1]
        types_out[p.get("name")] = tv[0]
        unit = p.find(f"ssv:{tv[0]}", NS).get("unit")
        if unit:
            units_of[p.get("name")] = ParameterUnit(
                unit, own.get(unit, ssd_units.get(unit)), file)
    for k, v in own.items():
        units_out.setdefault(k, v)
    return out


def _resource(root: Path, source: str, what: str) -> Path:
    if source.startswith("./"):
        raise SspError(f"{what}: source {source!r}: write resource paths without './' "
                       "(libcosim and ecos do not resolve it)")
    path = (root / source).resolve()
    if not path.exists():
        raise SspError(f"{what}: {source!r} not found (looked for {path})")
    return path


PARAMETER_SET = "application/x-ssp-parameter-set"
FMU_TYPE = "application/x-fmu-sharedlibrary"


def _bindings(el: ET.Element, root: Path, what: str, units_map: dict, ssd_units: dict,
              validate: bool, doc: str
              ) -> dict[str, tuple[object, str, ParameterUnit | None]]:
    """{name: (value, type, unit)} of an element's parameter bindings, the binding's
    prefix prepended to every name (SSP 1.0).  Refuses what is not implemented: other
    binding types, parameter mappings, sources inside the component."""
    out: dict[str, tuple[object, str, ParameterUnit | None]] = {}
    binds = el.find("ssd:ParameterBindings", NS)
    for b in (binds.findall("ssd:ParameterBinding", NS) if binds is not None else []):
        where = (f"{doc}: {what}, ssd:ParameterBinding"
                 + (f" source={b.get('source')!r}" if b.get("source") else ""))
        if b.get("type", PARAMETER_SET) != PARAMETER_SET:
            raise SspError(f"{where}: type {b.get('type')!r} is not supported (only SSV "
                           f"parameter sets, {PARAMETER_SET})")
        pm = b.find("ssd:ParameterMapping", NS)
        if pm is not None:
            src = f" {pm.get('source')!r}" if pm.get("source") else " (inline)"
            raise SspError(f"{where}: ssd:ParameterMapping{src} is not supported (parameter "
                           "mappings, .ssm, are not implemented: write the values under the "
                           "variables' own names)")
        if b.get("sourceBase", "SSD") != "SSD":
            raise SspError(f"{where}: sourceBase={b.get('sourceBase')!r} is not supported "
                           "(only sources relative to the SSD)")
        prefix = b.get("prefix", "")
        types: dict[str, str] = {}
        units_of: dict[str, ParameterUnit] = {}
        if b.get("source"):
            ssv = _resource(root, b.get("source"), what)
            ptree = _parse(ssv)
            if validate:
                _validate(ptree, "SystemStructureParameterValues.xsd", ssv.name)
            values = _parameter_set(ptree.getroot(), f"{what}, {ssv.name}", units_map, types,
                                    units_of, b.get("source"), ssd_units)
        else:
            pv = b.find("ssd:ParameterValues", NS)
            ps = None if pv is None else pv.find("ssv:ParameterSet", NS)
            if pv is not None and ps is None and len(pv):
                raise SspError(f"{where}: ssd:ParameterValues holds {_prefixed(pv[0].tag)}, "
                               "not an ssv:ParameterSet (other contents are not supported)")
            values = {} if ps is None else _parameter_set(ps, what, units_map, types,
                                                          units_of, doc, ssd_units)
        for k, v in values.items():
            out[prefix + k] = (v, types[k], units_of.get(k))
    return out


def _set_parameter(comp: Component, name: str, value: object, typ: str,
                   unit: ParameterUnit | None) -> None:
    comp.parameters[name] = value
    comp.parameter_types[name] = typ
    if unit is None:
        comp.parameter_units.pop(name, None)
    else:
        comp.parameter_units[name] = unit


_MAPPINGS = ("BooleanMappingTransformation", "IntegerMappingTransformation",
             "EnumerationMappingTransformation")


def _connection(c: ET.Element, doc: str) -> Connection:
    ends = (c.get("startElement"), c.get("startConnector"), c.get("endElement"),
            c.get("endConnector"))
    label = (f"{ends[0] or '(system)'}.{ends[1]} -> {ends[2] or '(system)'}.{ends[3]}")
    if not ends[0] or not ends[2]:
        raise SspError(f"{doc}: ssd:Connection {label}: connections to the system's own "
                       "connectors are not supported (connect components directly)")
    for m in _MAPPINGS:
        if c.find(f"ssc:{m}", NS) is not None:
            raise SspError(f"{doc}: ssd:Connection {label}: ssc:{m} is not supported (the "
                           "master connects Real variables only)")
    linear = None
    lt = c.find("ssc:LinearTransformation", NS)
    if lt is not None:
        what = f"{doc}: ssd:Connection {label}: ssc:LinearTransformation"
        linear = (_float(lt, "factor", what) if lt.get("factor") is not None else 1.0,
                  _float(lt, "offset", what) if lt.get("offset") is not None else 0.0)
    suppress = c.get("suppressUnitConversion", "false") in ("true", "1")
    return Connection(*ends, linear=linear, suppress_unit_conversion=suppress)


def read(path: str | Path, validate: bool = True) -> System:
    """Read an SSP folder (holding SystemStructure.ssd) or a .ssp archive."""
    path = Path(path)
    tmp = None
    if path.is_file() and path.suffix.lower() == ".ssp" and not zipfile.is_zipfile(path):
        raise SspError(f"{path}: not an SSP archive (not a zip file)")
    if path.is_file() and zipfile.is_zipfile(path):
        tmp = tempfile.TemporaryDirectory(prefix="ssp_")
        with zipfile.ZipFile(path) as z:
            z.extractall(tmp.name)
        root = Path(tmp.name)
    elif path.is_dir():
        root = path
    elif path.suffix == ".ssd" and path.is_file():
        root = path.parent
    else:
        raise SspError(f"SSP not found: {path} (give a folder with {SSD_NAME} or a .ssp file)")
    ssd = path if path.suffix == ".ssd" else root / SSD_NAME
    if not ssd.exists():
        raise SspError(f"{path}: no {SSD_NAME}")
    tree = _parse(ssd)
    if validate:
        _validate(tree, "SystemStructureDescription.xsd", str(ssd.name))
    top = tree.getroot()
    if top.tag != q("ssd:SystemStructureDescription"):
        raise SspError(f"{ssd.name}: root element is {top.tag}, not ssd:SystemStructureDescription")
    if top.get("version") != "1.0":
        raise SspError(f"{ssd.name}: version {top.get('version')!r} (only SSP 1.0 is supported)")
    system_el = top.find("ssd:System", NS)
    if system_el is None:
        raise SspError(f"{ssd.name}: no ssd:System element")
    doc = ssd.name
    _refuse_unsupported(system_el, doc)
    units_map: dict = {}
    _read_units(top.find("ssd:Units", NS), units_map)
    ssd_units = dict(units_map)
    components: dict[str, Component] = {}
    elements = system_el.find("ssd:Elements", NS)
    for el in (list(elements) if elements is not None else []):
        name = el.get("name")
        what = f"component {name}"
        if el.tag != q("ssd:Component"):
            raise SspError(f"{doc}: element {_prefixed(el.tag)} {name!r} in ssd:Elements is not "
                           "supported (only ssd:Component of an FMU; no nested systems or "
                           "signal dictionaries)")
        if el.get("type", FMU_TYPE) != FMU_TYPE:
            raise SspError(f"{doc}: {what}: type {el.get('type')!r} is not supported (only "
                           f"FMUs, {FMU_TYPE}; no referenced SSD or SSP)")
        if el.get("implementation", "any") == "ModelExchange":
            raise SspError(f"{doc}: {what}: implementation 'ModelExchange' is not supported "
                           "(co-simulation FMUs only)")
        source = _resource(root, el.get("source", ""), what)
        connectors = {}
        cel = el.find("ssd:Connectors", NS)
        for c in (cel.findall("ssd:Connector", NS) if cel is not None else []):
            typ, unit = None, None
            for t in _TYPES:
                te = c.find(f"ssc:{t}", NS)
                if te is not None:
                    typ, unit = t, te.get("unit")
                    break
            if typ is None:
                raise SspError(f"{what}: connector {c.get('name')!r} has no type element")
            connectors[c.get("name")] = Connector(c.get("name"), c.get("kind"), typ, unit)
        comp = Component(name, source, connectors)
        for k, (v, t, u) in _bindings(el, root, what, units_map, ssd_units, validate,
                                      doc).items():
            _set_parameter(comp, k, v, t, u)
        for ann in el.findall("ssd:Annotations/ssc:Annotation", NS):
            hint = ann.find("osp:StepSizeHint", NS)
            if ann.get("type") == OSP_ANNOTATION and hint is not None:
                comp.step_size = _float(hint, "value", f"{what}: osp:StepSizeHint")
                if comp.step_size <= 0:
                    raise SspError(f"{what}: step size {comp.step_size!r} s must be positive")
        components[name] = comp
    connections = []
    cons = system_el.find("ssd:Connections", NS)
    for c in (cons.findall("ssd:Connection", NS) if cons is not None else []):
        connections.append(_connection(c, doc))
    # bindings on the system name their variables hierarchically: Component.variable
    for k, (v, t, u) in _bindings(system_el, root, "system", units_map, ssd_units, validate,
                                  doc).items():
        comp_name, _, var = k.partition(".")
        if comp_name not in components or not var:
            raise SspError(f"system parameter binding {k!r}: no component {comp_name!r} "
                           "(names are Component.variable)")
        _set_parameter(components[comp_name], var, v, t, u)
    system = System(system_el.get("name") or top.get("name"), root, components, connections,
                    units_map, document=tree, source=path, _tmp=tmp)
    exp = top.find("ssd:DefaultExperiment", NS)
    if exp is not None:
        if exp.get("startTime"):
            system.start_time = _float(exp, "startTime", "DefaultExperiment")
        if exp.get("stopTime"):
            system.stop_time = _float(exp, "stopTime", "DefaultExperiment")
        for ann in exp.findall("ssd:Annotations/ssc:Annotation", NS):
            fs = ann.find("osp:Algorithm/osp:FixedStepAlgorithm", NS)
            if ann.get("type") == OSP_ANNOTATION and fs is not None:
                system.base_step = _float(fs, "baseStepSize", "osp:FixedStepAlgorithm")
    check(system)
    return system


def _prefixed(tag: str) -> str:
    """An ElementTree name as the prefixed SSP tag ("ssd:System")."""
    for prefix, uri in NS.items():
        if tag.startswith(f"{{{uri}}}"):
            return f"{prefix}:{tag[len(uri) + 2:]}"
    return tag


def _refuse_unsupported(system_el: ET.Element, doc: str) -> None:
    """SSP features of the system that are not implemented, refused by name."""
    name = system_el.get("name")
    if system_el.find("ssd:SignalDictionaries", NS) is not None:
        raise SspError(f"{doc}: system {name!r}: ssd:SignalDictionaries are not supported "
                       "(connect the components directly)")


def check(system: System) -> None:
    """Connections between known connectors of matching direction, type and unit; step
    sizes that are whole multiples of the base step."""
    problems = []
    for c in system.connections:
        ends = []
        for el, con, kinds in ((c.start_element, c.start_connector, ("output", "parameter",
                                                                       "calculatedParameter")),
                               (c.end_element, c.end_connector, ("input", "parameter"))):
            comp = system.components.get(el)
            if comp is None:
                problems.append(f"connection {c}: no component {el!r}")
                ends.append(None)
                continue
            conn = comp.connectors.get(con)
            if conn is None:
                problems.append(f"connection {c}: component {el} has no connector {con!r}")
            elif conn.kind not in kinds:
                problems.append(f"connection {c}: {el}.{con} is an {conn.kind}, "
                                f"not {' or '.join(kinds[:2])}")
            ends.append(conn)
        a, b = ends
        if a is not None and b is not None:
            if a.type != b.type:
                problems.append(f"connection {c}: type {a.type} to {b.type}")
            elif c.linear is not None and a.type != "Real":
                problems.append(f"connection {c}: ssc:LinearTransformation on a {a.type} "
                                "connection (it applies to Real ones)")
            elif a.unit != b.unit and a.unit and b.unit and not c.suppress_unit_conversion:
                # converted on the connection: both must be defined in the SSP, with the
                # same dimension
                try:
                    transforms.conversion(a.unit, b.unit,
                                          transforms.lookup(a.unit, system.units),
                                          transforms.lookup(b.unit, system.units),
                                          f"connection {c}: unit {a.unit!r} to {b.unit!r}",
                                          defined_in="the SSP's ssc:Units")
                except SspError as exc:
                    problems.append(str(exc))
    if system.base_step is not None:
        if not system.base_step > 0:
            problems.append(f"base step size {system.base_step!r} s must be positive")
        else:
            for comp in system.components.values():
                if comp.step_size is None:
                    continue
                ratio = comp.step_size / system.base_step
                if not math.isfinite(ratio) or ratio < 1 - 1e-9 \
                        or abs(ratio - round(ratio)) > 1e-9 * ratio:
                    problems.append(
                        f"component {comp.name}: step size {comp.step_size!r} s is not a whole "
                        f"multiple of the base step {system.base_step!r} s (libcosim would "
                        "round it down, ecos up)")
    if problems:
        raise SspError("; ".join(problems))
