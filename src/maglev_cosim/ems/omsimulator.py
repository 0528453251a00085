"""The system as OMSimulator reads it: `maglev-cosim export NAME DIR --for omsimulator`.

OMSimulator imports SSP 1.0 packages, but its import code (src/OMSimulatorLib:
Model.cpp, System.cpp, ComponentFMUCS.cpp; read at v3.0.0.post111, and tried) reads
less than the standard allows:

- It creates a system only from its own annotation.  An ssd:System without an
  `org.openmodelica` ssc:Annotation holding `oms:SimulationInformation` has no system
  type: "[NewSystem] internal error", "Unable to add System", then it aborts.  With
  `oms:FixedStepMaster description="oms-ma"` the system is a weakly coupled (WC) one
  that steps every FMU with the master's one `stepSize`.
- It refuses any ssd:Annotations on a component ("Wrong xml schema detected.
  Unexpected tag ssd:Annotations"), so the OSP step-size hints are left out of the
  components.  Without them this project's reader steps every component at the base
  step too, like OMSimulator.
- It reads only the first ssc:Annotation of ssd:DefaultExperiment, and only if it is
  an org.openmodelica one: the OSP base step stays there, for libcosim and this
  project's reader (the same step as the OMSimulator master's).
- It matches tags by their literal prefixes (`ssd:`, `ssc:`, `oms:`), which are the
  ones written here.

What OMSimulator does with it: its WC master ("oms-ma") steps every FMU from t to
t + stepSize (t accumulated by addition), then sets every input from the outputs
(a Jacobi scheme, as this project's default master).  The controller FMU samples at its
own period (its parameter Ts) whatever its step, so the single-rate run gives the same
results as the multi-rate one.  It reads the .ssv parameter sets and takes its stop
time from its command line (`--stopTime`, 1 s when not given) or, through its API,
from the DefaultExperiment, whose stopTime is the scenario's.
"""

from __future__ import annotations

import tempfile
import zipfile
from decimal import Decimal
from pathlib import Path
from xml.etree import ElementTree as ET

from ..cosim.ssp import NS, OSP_ANNOTATION, SSD_NAME, num, pretty, q
from ..errors import UserError

OMS_NS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
OMS_ANNOTATION = "org.openmodelica"
OMS_MASTER = "oms-ma"  # the fixed-step master of a WC system
RELATIVE_TOLERANCE = 1e-4  # OMSimulator's default; a CS master does not use it

ET.register_namespace("oms", OMS_NS)


def decimal(x: float) -> str:
    """A float as exact xs:decimal text (no exponent: the oms schema types steps so)."""
    return format(Decimal(num(x)), "f")


def for_omsimulator(root: ET.Element, step: float, stop_time: float | None) -> list[str]:
    """Make an SSD tree (the root element) what OMSimulator imports, in place: no
    component annotations, the system's org.openmodelica annotation (its fixed-step
    master at `step`) first among the system's annotations, the DefaultExperiment's
    stopTime `stop_time`.  Returns notes on what OMSimulator will do differently."""
    notes = []
    system = root.find("ssd:System", NS)
    dropped = {}
    for el in system.find("ssd:Elements", NS):
        for anns in el.findall("ssd:Annotations", NS):
            steps = [float(h.get("value")) for h in anns.iterfind(
                f"ssc:Annotation[@type='{OSP_ANNOTATION}']/osp:StepSizeHint", NS)]
            if steps and steps[0] != step:
                dropped[el.get("name")] = steps[0]
            el.remove(anns)
    if dropped:
        notes.append(f"OMSimulator steps every component at {step:g} s (its fixed-step "
                     "master has one step size); the package for libcosim steps "
                     + ", ".join(f"{n} at {s:g} s" for n, s in dropped.items()))
    transformed = [c for c in system.iterfind("ssd:Connections/ssd:Connection", NS)
                   if c.find("ssc:LinearTransformation", NS) is not None]
    if transformed:
        notes.append(f"{len(transformed)} connection(s) carry an ssc:LinearTransformation, "
                     "which OMSimulator 3.0 ignores (later versions apply it)")
    anns = system.find("ssd:Annotations", NS)
    if anns is None:  # the last child of a system, by the schema's sequence
        anns = ET.SubElement(system, q("ssd:Annotations"))
    ann = ET.Element(q("ssc:Annotation"), type=OMS_ANNOTATION)
    info = ET.SubElement(ET.SubElement(ann, f"{{{OMS_NS}}}Annotations"),
                         f"{{{OMS_NS}}}SimulationInformation")
    ET.SubElement(info, f"{{{OMS_NS}}}FixedStepMaster", description=OMS_MASTER,
                  stepSize=decimal(step), relativeTolerance=decimal(RELATIVE_TOLERANCE))
    anns.insert(0, ann)  # OMSimulator reads the first ssc:Annotation only
    exp = root.find("ssd:DefaultExperiment", NS)
    if stop_time is not None:
        if exp is None:
            exp = ET.SubElement(root, q("ssd:DefaultExperiment"), startTime="0.0")
        exp.set("stopTime", num(stop_time))
    return notes


def export(sim: object, dest: Path, name: str, stop_time: float | None, parameters: dict,
           events: list, signals: list, description: str = "") -> tuple[Path, list[str]]:
    """`dest/name.ssp` for OMSimulator: the package `export_package` writes for libcosim
    (overrides in the .ssv sets, the FMUs inside), made what OMSimulator imports.  The
    archive is deterministic (sorted entries, fixed dates, regular-file modes).  Events
    and input signals are refused: OMSimulator reads no libcosim scenario.  Returns the
    archive and the notes."""
    from ..cosim.engines import export_package

    if events or signals:
        raise UserError(f"--for omsimulator: scenario {name} drives inputs ({len(events)} "
                        f"event(s), {len(signals)} signal(s)); OMSimulator reads no libcosim "
                        "scenario, so only scenarios without events or signals are exported "
                        "for it")
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="oms_export_") as tmp:
        folder = Path(tmp) / "system"
        export_package(sim, Path(tmp) / "package", name, stop_time, parameters, {}, [], [],
                       description, folder=folder)
        ssd = folder / SSD_NAME
        tree = ET.parse(ssd)
        notes = for_omsimulator(tree.getroot(), sim.base_step,
                                stop_time if stop_time is not None else sim.system.stop_time)
        ssd.write_bytes(pretty(tree.getroot()))
        archive = dest / f"{name}.ssp"
        with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(folder.rglob("*")):
                if f.is_file():
                    info = zipfile.ZipInfo(f.relative_to(folder).as_posix(), (1980, 1, 1, 0, 0, 0))
                    info.external_attr = 0o100644 << 16
                    info.compress_type = zipfile.ZIP_DEFLATED
                    z.writestr(info, f.read_bytes())
    return archive, notes
