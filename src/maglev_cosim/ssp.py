"""SSP 1.0 system descriptions: write ours from the declarations, read any.

The writer produces ``SystemStructure.ssd`` and one parameter set (``.ssv``) per
component, in the form the OSP tools (libcosim, ecos) accept: prefixes ``ssd:``,
``ssc:``, ``ssv:`` and ``osp:`` exactly, ``version="1.0"``, parameters as
``ssv:Real``, a ``kind`` and a type child on every connector, no ``./`` in
resource paths, per-component step sizes as ``osp:StepSizeHint`` and the base
step as ``osp:FixedStepAlgorithm baseStepSize``.

The reader is namespace-aware, validates against the SSP 1.0 schema that FMPy
ships, and accepts a folder or a ``.ssp`` archive.  It assumes nothing about the
components: any FMI 2.0 co-simulation FMUs.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

from . import interface, units

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
OSP_ANNOTATION = "com.opensimulationplatform"
SSD_NAME = "SystemStructure.ssd"

# the system of the reference: components, their parameter sets and step sizes
SYSTEM_NAME = "EMSVehicle"
# component -> file name of its parameter set.  All sets carry the one set name
# PARAMETER_SET_NAME: ecos applies the sets of one name only (init(parameter_set=...)),
# libcosim applies every binding.
PARAMETER_SETS = {"Plant": "Vehicle", "Controller": "Controller", "CurrentLoop": "CurrentLoop"}
PARAMETER_SET_NAME = "initialValues"
STEP_SIZES = {"Plant": 5e-5, "Controller": 2e-4, "CurrentLoop": 5e-5}
BASE_STEP = 5e-5
STOP_TIME = 1.5


class SspError(ValueError):
    """A system description that cannot be run: names the element and the value."""


for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


def _q(tag: str) -> str:
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


def _num(x: float) -> str:
    return repr(float(x))


# ------------------------------------------------------------------------ writer
def _units_element(parent: ET.Element, tag: str, names: set[str]) -> None:
    if not names:
        return
    el = ET.SubElement(parent, _q(tag))
    for name in sorted(names):
        u = ET.SubElement(el, _q("ssc:Unit"), name=name)
        ET.SubElement(u, _q("ssc:BaseUnit"),
                      {k: str(v) for k, v in units.base_units(name).items()})


def _osp_annotation(parent: ET.Element) -> ET.Element:
    anns = ET.SubElement(parent, _q("ssd:Annotations"))
    return ET.SubElement(anns, _q("ssc:Annotation"), type=OSP_ANNOTATION)


def _pretty(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def parameter_set(block: interface.BlockInterface, name: str = PARAMETER_SET_NAME) -> bytes:
    """The .ssv with every parameter of `block` at its start value."""
    root = ET.Element(_q("ssv:ParameterSet"), version="1.0", name=name)
    params = ET.SubElement(root, _q("ssv:Parameters"))
    used = set()
    for v in block.parameters:
        p = ET.SubElement(params, _q("ssv:Parameter"), name=v.name, description=v.description)
        if v.type == "Integer":
            ET.SubElement(p, _q("ssv:Integer"), value=str(int(v.start)))
        else:
            ET.SubElement(p, _q("ssv:Real"), value=_num(v.start), unit=v.unit)
            used.add(v.unit)
    _units_element(root, "ssv:Units", used)
    return _pretty(root)


def system_description() -> bytes:
    """SystemStructure.ssd of the EMS vehicle, from the declarations."""
    root = ET.Element(_q("ssd:SystemStructureDescription"), version="1.0", name=SYSTEM_NAME,
                      description="EMS maglev vehicle: plant, decoupled PID controller and "
                                  "current loop, multi-rate (the paper's dSPACE/DSP split)")
    system = ET.SubElement(root, _q("ssd:System"), name=SYSTEM_NAME)
    elements = ET.SubElement(system, _q("ssd:Elements"))
    used: set[str] = set()
    for name, block in interface.BLOCKS.items():
        comp = ET.SubElement(elements, _q("ssd:Component"), name=name,
                             type="application/x-fmu-sharedlibrary",
                             source=f"resources/{name}.fmu")
        conns = ET.SubElement(comp, _q("ssd:Connectors"))
        for v in block.inputs + block.outputs:
            c = ET.SubElement(conns, _q("ssd:Connector"), name=v.name, kind=v.causality)
            if v.type == "Integer":
                ET.SubElement(c, _q("ssc:Integer"))
            else:
                ET.SubElement(c, _q("ssc:Real"), unit=v.unit)
                used.add(v.unit)
        binds = ET.SubElement(comp, _q("ssd:ParameterBindings"))
        ET.SubElement(binds, _q("ssd:ParameterBinding"),
                      source=f"resources/{PARAMETER_SETS[name]}.ssv")
        ann = _osp_annotation(comp)
        ET.SubElement(ann, _q("osp:StepSizeHint"), value=_num(STEP_SIZES[name]))
    connections = ET.SubElement(system, _q("ssd:Connections"))
    for src, so, dst, di in interface.CONNECTIONS:
        ET.SubElement(connections, _q("ssd:Connection"), startElement=src, startConnector=so,
                      endElement=dst, endConnector=di)
    _units_element(root, "ssd:Units", used)
    exp = ET.SubElement(root, _q("ssd:DefaultExperiment"), startTime="0.0",
                        stopTime=_num(STOP_TIME))
    alg = ET.SubElement(_osp_annotation(exp), _q("osp:Algorithm"))
    ET.SubElement(alg, _q("osp:FixedStepAlgorithm"), baseStepSize=_num(BASE_STEP))
    return _pretty(root)


def write_sources(folder: Path) -> list[Path]:
    """Write SystemStructure.ssd and resources/*.ssv (the FMUs are added when packing)."""
    folder = Path(folder)
    (folder / "resources").mkdir(parents=True, exist_ok=True)
    out = [folder / SSD_NAME]
    out[0].write_bytes(system_description())
    for comp, set_name in PARAMETER_SETS.items():
        path = folder / "resources" / f"{set_name}.ssv"
        path.write_bytes(parameter_set(interface.BLOCKS[comp]))
        out.append(path)
    return out


def pack(source_folder: Path, fmu_dir: Path, archive: Path) -> Path:
    """build/EMSVehicle.ssp: the SSD at the root, FMUs and .ssv files under resources/."""
    source_folder, fmu_dir = Path(source_folder), Path(fmu_dir)
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as z:
        z.write(source_folder / SSD_NAME, SSD_NAME)
        for f in sorted((source_folder / "resources").glob("*.ssv")):
            z.write(f, f"resources/{f.name}")
        for comp in interface.BLOCKS:
            fmu = fmu_dir / f"{comp}.fmu"
            if not fmu.exists():
                raise SspError(f"component {comp}: FMU {fmu} not built")
            z.write(fmu, f"resources/{comp}.fmu")
    return archive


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
            ptree = ET.parse(ssv)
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
    tree = ET.parse(ssd)
    if validate:
        _validate(tree, "SystemStructureDescription.xsd", str(ssd.name))
    top = tree.getroot()
    if top.tag != _q("ssd:SystemStructureDescription"):
        raise SspError(f"{ssd.name}: root element is {top.tag}, not ssd:SystemStructureDescription")
    if top.get("version") != "1.0":
        raise SspError(f"{ssd.name}: version {top.get('version')!r} (only SSP 1.0 is supported)")
    system_el = top.find("ssd:System", NS)
    units_map: dict = {}
    _read_units(top.find("ssd:Units", NS), units_map)
    components: dict[str, Component] = {}
    elements = system_el.find("ssd:Elements", NS)
    for el in (list(elements) if elements is not None else []):
        name = el.get("name")
        what = f"component {name}"
        if el.tag != _q("ssd:Component"):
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
                    units_map, _tmp=tmp)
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


# --------------------------------------------------------------- effective copy
def materialize(source: str | Path, dest: Path, parameters: dict[str, object] | None = None,
                step_sizes: dict[str, float] | None = None, base_step: float | None = None,
                replace: dict[str, str | Path] | None = None,
                parameter_set_name: str | None = None) -> Path:
    """Write an SSP folder that is `source` with overrides applied, for engines that only
    read files: parameter values ("Component.variable") go into each component's .ssv,
    step sizes into its osp:StepSizeHint, replacements into its source, the base step
    into the osp:FixedStepAlgorithm.  Returns the folder."""
    system = read(source)
    dest = Path(dest)
    (dest / "resources").mkdir(parents=True, exist_ok=True)
    tree = ET.parse(system.root / SSD_NAME)
    top = tree.getroot()
    params: dict[str, dict[str, object]] = {n: dict(c.parameters)
                                            for n, c in system.components.items()}
    for key, value in (parameters or {}).items():
        comp, _, var = key.partition(".")
        if comp not in params:
            raise SspError(f"override {key}: no component {comp!r}")
        params[comp][var] = value
    set_name = parameter_set_name or top.get("name") or "parameters"
    sys_binds = top.find("ssd:System/ssd:ParameterBindings", NS)
    if sys_binds is not None:  # their values are in the components' sets below
        top.find("ssd:System", NS).remove(sys_binds)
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
            ps = ET.Element(_q("ssv:ParameterSet"), version="1.0", name=set_name)
            pe = ET.SubElement(ps, _q("ssv:Parameters"))
            for var, value in params[name].items():
                p = ET.SubElement(pe, _q("ssv:Parameter"), name=var)
                typ = comp.parameter_types.get(var) or (
                    "Boolean" if isinstance(value, bool) else
                    "Real" if isinstance(value, (int, float)) else "String")
                if typ == "Boolean":
                    text = str(bool(value)).lower()
                elif typ in ("Integer", "Enumeration"):
                    text = str(int(value))
                elif typ == "Real":
                    text = _num(value)
                else:
                    text = str(value)
                ET.SubElement(p, _q(f"ssv:{typ}"), value=text)
            (dest / "resources" / f"{name}.ssv").write_bytes(_pretty(ps))
            binds = ET.Element(_q("ssd:ParameterBindings"))
            ET.SubElement(binds, _q("ssd:ParameterBinding"), source=f"resources/{name}.ssv")
            # ParameterBindings come after Connectors (and ElementGeometry)
            pos = [k for k, child in enumerate(el)
                   if child.tag in (_q("ssd:Connectors"), _q("ssd:ElementGeometry"))]
            el.insert(pos[-1] + 1 if pos else 0, binds)
        if name in (step_sizes or {}):
            hint = el.find(f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']"
                           "/osp:StepSizeHint", NS)
            if hint is None:
                hint = ET.SubElement(_osp_annotation_of(el), _q("osp:StepSizeHint"))
            hint.set("value", _num(step_sizes[name]))
    if base_step is not None:
        exp = top.find("ssd:DefaultExperiment", NS)
        if exp is None:
            exp = ET.SubElement(top, _q("ssd:DefaultExperiment"), startTime="0.0")
        fs = exp.find(f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']"
                      "/osp:Algorithm/osp:FixedStepAlgorithm", NS)
        if fs is None:
            alg = ET.SubElement(_osp_annotation_of(exp), _q("osp:Algorithm"))
            fs = ET.SubElement(alg, _q("osp:FixedStepAlgorithm"))
        fs.set("baseStepSize", _num(base_step))
    (dest / SSD_NAME).write_bytes(_pretty(top))
    read(dest)  # what we wrote must be a valid, runnable system
    return dest


def _osp_annotation_of(el: ET.Element) -> ET.Element:
    anns = el.find("ssd:Annotations", NS)
    if anns is None:
        anns = ET.SubElement(el, _q("ssd:Annotations"))
    for ann in anns.findall("ssc:Annotation", NS):
        if ann.get("type") == OSP_ANNOTATION:
            return ann
    return ET.SubElement(anns, _q("ssc:Annotation"), type=OSP_ANNOTATION)
