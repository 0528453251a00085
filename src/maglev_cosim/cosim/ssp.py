"""SSP 1.0 system descriptions: read and check any, and the XML helpers to write one.

The reader is namespace-aware, validates against the SSP 1.0 schema that FMPy
ships, and accepts a folder, a ``.ssd`` or a ``.ssp`` archive.  It assumes nothing
about the components: any FMI 2.0 co-simulation FMUs.  Written files follow what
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


@dataclass
class Component:
    name: str
    source: Path
    connectors: dict[str, Connector]
    parameters: dict[str, float | int | bool | str] = field(default_factory=dict)
    parameter_types: dict[str, str] = field(default_factory=dict)  # ssv type of each
    step_size: float | None = None  # from osp:StepSizeHint


@dataclass(frozen=True)
class Connection:
    start_element: str
    start_connector: str
    end_element: str
    end_connector: str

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


def _parameter_set(ps: ET.Element, what: str, units_out: dict,
                   types_out: dict | None = None) -> dict[str, object]:
    out: dict[str, object] = {}
    params = ps.find("ssv:Parameters", NS)
    for p in (params.findall("ssv:Parameter", NS) if params is not None else []):
        tv = _typed_value(p, "ssv")
        if tv is None:
            raise SspError(f"{what}: parameter {p.get('name')!r} has no ssv type element "
                           "(ssv:Real, ssv:Integer, ...)")
        out[p.get("name")] = tv[1]
        if types_out is not None:
            types_out[p.get("name")] = tv[0]
    _read_units(ps.find("ssv:Units", NS), units_out)
    return out


def _resource(root: Path, source: str, what: str) -> Path:
    if source.startswith("./"):
        raise SspError(f"{what}: source {source!r}: write resource paths without './' "
                       "(libcosim and ecos do not resolve it)")
    path = (root / source).resolve()
    if not path.exists():
        raise SspError(f"{what}: {source!r} not found (looked for {path})")
    return path


def _bindings(el: ET.Element, root: Path, what: str, units_map: dict,
              validate: bool) -> dict[str, tuple[object, str]]:
    """{name: (value, type)} of an element's parameter bindings, the binding's prefix
    prepended to every name (SSP 1.0)."""
    out: dict[str, tuple[object, str]] = {}
    binds = el.find("ssd:ParameterBindings", NS)
    for b in (binds.findall("ssd:ParameterBinding", NS) if binds is not None else []):
        prefix = b.get("prefix", "")
        types: dict[str, str] = {}
        if b.get("source"):
            ssv = _resource(root, b.get("source"), what)
            ptree = _parse(ssv)
            if validate:
                _validate(ptree, "SystemStructureParameterValues.xsd", ssv.name)
            values = _parameter_set(ptree.getroot(), f"{what}, {ssv.name}", units_map, types)
        else:
            ps = b.find("ssd:ParameterValues/ssv:ParameterSet", NS)
            values = {} if ps is None else _parameter_set(ps, what, units_map, types)
        for k, v in values.items():
            out[prefix + k] = (v, types[k])
    return out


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
    units_map: dict = {}
    _read_units(top.find("ssd:Units", NS), units_map)
    components: dict[str, Component] = {}
    elements = system_el.find("ssd:Elements", NS)
    for el in (list(elements) if elements is not None else []):
        name = el.get("name")
        what = f"component {name}"
        if el.tag != q("ssd:Component"):
            raise SspError(f"{what}: element {el.tag} is not supported (only ssd:Component; "
                           "no nested systems)")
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
        for k, (v, t) in _bindings(el, root, what, units_map, validate).items():
            comp.parameters[k] = v
            comp.parameter_types[k] = t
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
        connections.append(Connection(c.get("startElement"), c.get("startConnector"),
                                      c.get("endElement"), c.get("endConnector")))
    # bindings on the system name their variables hierarchically: Component.variable
    for k, (v, t) in _bindings(system_el, root, "system", units_map, validate).items():
        comp_name, _, var = k.partition(".")
        if comp_name not in components or not var:
            raise SspError(f"system parameter binding {k!r}: no component {comp_name!r} "
                           "(names are Component.variable)")
        components[comp_name].parameters[var] = v
        components[comp_name].parameter_types[var] = t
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
            elif a.unit != b.unit and a.unit and b.unit:
                ua, ub = system.units.get(a.unit), system.units.get(b.unit)
                if ua is None or ub is None or ua != ub:
                    problems.append(f"connection {c}: unit {a.unit!r} to {b.unit!r}")
    if system.base_step is not None:
        if not system.base_step > 0:
            problems.append(f"base step size {system.base_step!r} s must be positive")
        else:
            for comp in system.components.values():
                if comp.step_size is None:
                    continue
                ratio = comp.step_size / system.base_step
                if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-9 * ratio:
                    problems.append(
                        f"component {comp.name}: step size {comp.step_size!r} s is not a whole "
                        f"multiple of the base step {system.base_step!r} s (libcosim would "
                        "round it down, ecos up)")
    if problems:
        raise SspError("; ".join(problems))
